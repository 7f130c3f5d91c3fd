"""Subspace identification of MIMO state-space models: N4SID, MOESP and CVA (docs/method.md §7).

With ``i`` block rows of past and future data, the block Hankel matrices of future inputs ``Uf``, past inputs and
outputs ``Wp = [Up; Yp]`` and future outputs ``Yf`` are compressed by one QR factorisation of their transpose (an LQ
factorisation ``[Uf; Wp; Yf] = L Q^T``; only ``L`` is kept, accumulated over blocks of columns, so memory does not
grow with the record).  The oblique projection of ``Yf`` along ``Uf`` on ``Wp`` is ``O = L32 L22^+ Wp``; a weighted
SVD ``W1 O W2`` gives the extended observability matrix ``Gamma = W1^-1 U1 S1^(1/2)`` of order ``n``
(Van Overschee and De Moor 1996, Theorem 4.2 and Table 4.1):

* N4SID: ``W1 = I``, ``W2 = I``;
* MOESP: ``W1 = I``, ``W2 = Pi_Uf^perp`` (then ``O W2 = L32 Q2^T``, the SVD of ``L32``);
* CVA (Larimore 1990): ``W1 = (Yf Pi_Uf^perp Yf^T)^(-1/2)``, ``W2 = Pi_Uf^perp``.

The state sequence ``X = Gamma^+ O`` (one column per window) then gives ``A, B, C, D`` by least squares on
``[x(t+1); y(t)] = [A, B; C, D] [x(t); u(t)]`` (Van Overschee and De Moor 1996, section 4.3.1), with ``D = 0``
unless ``feedthrough`` is asked for.  An unstable estimate has its unstable poles reflected into the unit disc and
``B`` (and ``D``) re-estimated by output-error least squares for fixed ``A, C``.

References
----------
P. Van Overschee, B. De Moor, "N4SID: subspace algorithms for the identification of combined deterministic-
stochastic systems", Automatica 30(1):75-93, 1994; *Subspace Identification for Linear Systems*, Kluwer, 1996.
M. Verhaegen, P. Dewilde, "Subspace model identification", Int. J. Control 56(5):1187-1210, 1992 (MOESP).
W. E. Larimore, "Canonical variate analysis in identification, filtering and adaptive control", IEEE CDC 1990.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import pandas as pd
import scipy.linalg

from .._data import as_experiments, jsonable
from .._errors import DataError
from .._util import check_choice, check_int
from ._lsq import _parse_delays, feedthrough_label, feedthrough_rows
from ._result import EstimationResult
from ._ssfilter import ss_free, ss_states

__all__ = ["estimate_subspace", "SubspaceResult"]

_METHODS = ("cva", "moesp", "n4sid")
_CHUNK = 20000


# ---------------------------------------------------------------------------------------------- data matrices
def _windows(x: np.ndarray, i: int, start: int, stop: int) -> np.ndarray:
    """Rows ``t = start..stop-1``: ``[x(t), x(t+1), ..., x(t+2i-1)]`` flattened time-major, shape
    ``(stop - start, 2 i n_x)``."""
    w = np.lib.stride_tricks.sliding_window_view(x[start:stop + 2 * i - 1], 2 * i, axis=0)   # (rows, n_x, 2i)
    return np.ascontiguousarray(np.swapaxes(w, 1, 2)).reshape(w.shape[0], -1)


def _blocks(us, ys, i):
    """Per experiment and block of windows: ``(Uf, Up, Yp, Yf)`` rows (time along rows)."""
    m = us[0].shape[1]
    l = ys[0].shape[1]
    for u, y in zip(us, ys):
        j = len(u) - 2 * i + 1
        for a in range(0, j, _CHUNK):
            b = min(a + _CHUNK, j)
            U = _windows(u, i, a, b)
            Y = _windows(y, i, a, b)
            yield U[:, i * m:], U[:, :i * m], Y[:, :i * l], Y[:, i * l:]


def _lq_factor(us, ys, i) -> tuple[np.ndarray, int]:
    """Lower-triangular ``L`` of ``[Uf; Up; Yp; Yf] / sqrt(j) = L Q^T`` (accumulated QR of the transposed blocks)
    and the number of windows ``j``."""
    R = None
    j = 0
    for Uf, Up, Yp, Yf in _blocks(us, ys, i):
        Z = np.hstack([Uf, Up, Yp, Yf])
        j += Z.shape[0]
        Z = Z if R is None else np.vstack([R, Z])
        R = scipy.linalg.qr(Z, mode="r", check_finite=False)[0][:Z.shape[1]]
    r = R.shape[1]
    if R.shape[0] < r:
        R = np.vstack([R, np.zeros((r - R.shape[0], r))])
    return R.T / np.sqrt(max(j, 1)), j


@dataclass
class _Decomposition:
    """The weighted SVD of one horizon: everything an order needs."""

    horizon: int
    U: np.ndarray          # left singular vectors
    s: np.ndarray          # singular values
    W1inv: np.ndarray      # inverse of the left weight
    P: np.ndarray          # L32 L22^+: O = P Wp
    n_inputs: int
    n_outputs: int


def _decompose(us, ys, i: int, method: str) -> _Decomposition:
    m, l = us[0].shape[1], ys[0].shape[1]
    L, _ = _lq_factor(us, ys, i)
    a, b = i * m, i * m + i * (m + l)
    L21, L22 = L[a:b, :a], L[a:b, a:b]
    L32, L33 = L[b:, a:b], L[b:, b:]
    P = L32 @ np.linalg.pinv(L22, rcond=1e-10)
    if method == "n4sid":
        M = np.hstack([P @ L21, P @ L22])
        W1inv = np.eye(i * l)
    elif method == "moesp":
        M = L32
        W1inv = np.eye(i * l)
    else:
        S = L32 @ L32.T + L33 @ L33.T
        w, V = np.linalg.eigh(0.5 * (S + S.T))
        w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-300))
        M = (V / np.sqrt(w)) @ V.T @ L32
        W1inv = (V * np.sqrt(w)) @ V.T
    U, s, _ = np.linalg.svd(M, full_matrices=False)
    return _Decomposition(i, U, s, W1inv, P, m, l)


def _abcd(us, ys, dec: _Decomposition, n: int, feedthrough: bool):
    """``A, B, C, D`` of order *n* by least squares on the estimated state sequence."""
    i, m, l = dec.horizon, dec.n_inputs, dec.n_outputs
    G = dec.W1inv @ (dec.U[:, :n] * np.sqrt(dec.s[:n]))
    Mx = np.linalg.pinv(G) @ dec.P                        # x(t + i) = Mx [Up; Yp](t)
    nz = n + m
    Gzz = np.zeros((nz, nz))
    Gwz = np.zeros((n + l, nz))
    for u, y in zip(us, ys):
        j = len(u) - 2 * i + 1
        if j < 2:
            continue
        X = np.vstack([_windows(u, i, a, min(a + _CHUNK, j))[:, :i * m] @ Mx[:, :i * m].T
                       + _windows(y, i, a, min(a + _CHUNK, j))[:, :i * l] @ Mx[:, i * m:].T
                       for a in range(0, j, _CHUNK)])
        Z = np.hstack([X[:-1], u[i:i + j - 1]])
        W = np.hstack([X[1:], y[i:i + j - 1]])
        Gzz += Z.T @ Z
        Gwz += W.T @ Z
    scale = np.sqrt(np.maximum(np.diag(Gzz), 1e-300))
    Gs = Gzz / np.outer(scale, scale)
    Th = np.zeros((n + l, nz))
    # state equation with the inputs; output equation with or without them
    Th[:n] = np.linalg.lstsq(Gs, (Gwz[:n] / scale).T, rcond=1e-12)[0].T / scale
    rows = _rows(feedthrough, l)
    if np.any(rows):
        r = n + np.flatnonzero(rows)
        Th[r] = np.linalg.lstsq(Gs, (Gwz[r] / scale).T, rcond=1e-12)[0].T / scale
    if not np.all(rows):
        r = n + np.flatnonzero(~rows)
        sx = scale[:n]
        Th[r, :n] = np.linalg.lstsq(Gs[:n, :n], (Gwz[r, :n] / sx).T, rcond=1e-12)[0].T / sx
    return Th[:n, :n], Th[:n, n:], Th[n:, :n], Th[n:, n:]


def _rows(feedthrough, n_outputs: int) -> np.ndarray:
    """Outputs with direct terms: *feedthrough* (a bool or one bool per output) as an ``(n_outputs,)`` mask."""
    return np.broadcast_to(np.asarray(feedthrough, bool), (n_outputs,)).copy()


# ---------------------------------------------------------------------------------------------- output-error B, D
def _stabilised(A: np.ndarray, radius: float = 0.9999) -> np.ndarray:
    """*A* with every eigenvalue outside the unit disc reflected inside (``1 / conj``) and clipped to *radius*."""
    ev, V = np.linalg.eig(A)
    bad = np.abs(ev) >= radius
    if not np.any(bad):
        return A
    ev2 = np.where(np.abs(ev) >= 1.0, 1.0 / np.conj(ev), ev)
    ev2 = np.where(np.abs(ev2) >= radius, radius * ev2 / np.abs(ev2), ev2)
    return np.real(V @ np.diag(ev2) @ np.linalg.inv(V))


def oe_input_matrices(A, C, us, ys, *, feedthrough: bool, x0: bool = True):
    """``B`` (and ``D``) minimising the simulated output error for fixed ``A, C`` (linear least squares; one
    initial state per experiment estimated with them when *x0*).  The regressor of ``B[k, j]`` on output ``i`` is
    ``C_i (qI - A)^-1 e_k u_j``: the state of ``(A^T, C_i^T)`` driven by ``u_j``."""
    n, l, m = A.shape[0], C.shape[0], us[0].shape[1]
    n_e = len(us)
    fr = np.flatnonzero(_rows(feedthrough, l))           # outputs with direct terms
    nf = len(fr)
    p = n * m + nf * m + (n * n_e if x0 else 0)
    rows = []
    rhs = []
    for e, (u, y) in enumerate(zip(us, ys)):
        N = len(u)
        Phi = np.zeros((N, l, p))
        for i in range(l):
            for j in range(m):
                Phi[:, i, j * n:(j + 1) * n] = ss_states(A.T, C[i][:, None], u[:, [j]])
        k = n * m
        if nf:
            for j in range(m):
                Phi[:, fr, k + j * nf + np.arange(nf)] = u[:, [j]]
            k += nf * m
        if x0:
            Phi[:, :, k + e * n:k + (e + 1) * n] = ss_free(A, C, N)
        rows.append(Phi.reshape(N * l, p))
        rhs.append(y.reshape(N * l))
    th = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    B = th[:n * m].reshape(m, n).T
    D = np.zeros((l, m))
    if nf:
        D[fr] = th[n * m:n * m + nf * m].reshape(m, nf).T
    return B, D


# ---------------------------------------------------------------------------------------------- helpers
def _delayed_inputs(exps, d_in: np.ndarray):
    """Inputs shifted by their dead times and the samples kept (the first ``max(d)`` of each experiment are
    dropped: their delayed inputs are unknown)."""
    dmax = int(d_in.max()) if d_in.size else 0
    us, ys = [], []
    for e in exps:
        u = np.array(e.u, dtype=float)
        y = np.array(e.y, dtype=float)
        us_e = np.zeros_like(u)
        for j, d in enumerate(d_in):
            us_e[d:, j] = u[:len(u) - d, j] if d else u[:, j]
        us.append(us_e[dmax:])
        ys.append(y[dmax:])
    return us, ys, dmax


def input_delays(delays, n_y: int, n_u: int) -> np.ndarray:
    """Dead times per input (samples) from the estimators' ``delays`` argument; an ``(n_outputs, n_inputs)``
    pattern must be constant down each column (a state-space model with shared states holds input delays only)."""
    D = _parse_delays(delays, n_y, n_u)
    if np.any(D != D[:1]):
        raise ValueError(f"delays: a model with states shared by all outputs holds one dead time per input, got "
                         f"the pattern {D.tolist()} (samples); remove the common part per output with "
                         "sysid.shift, or estimate per-input-pole GOBF models (sysid.estimate_obf), which take any "
                         "(n_outputs, n_inputs) pattern")
    return D[0].copy()


def with_input_delays(A, B, C, D, d_in):
    """State-space matrices with a shift register of ``d_in[j]`` samples in front of input ``j``."""
    n, m = B.shape
    regs = [int(d) for d in d_in]
    nr = sum(regs)
    if nr == 0:
        return A, B, C, D, []
    At = np.zeros((nr + n, nr + n))
    Bt = np.zeros((nr + n, m))
    Ct = np.hstack([np.zeros((C.shape[0], nr)), C])
    Dt = np.array(D, float)
    At[nr:, nr:] = A
    pos = 0
    names = []
    for j, L in enumerate(regs):
        if L == 0:
            Bt[nr:, j] = B[:, j]
            continue
        Bt[pos, j] = 1.0
        for k in range(1, L):
            At[pos + k, pos + k - 1] = 1.0
        At[nr:, pos + L - 1] = B[:, j]
        if np.any(Dt[:, j]):
            # the feedthrough of a delayed input acts through the register's last state
            Ct[:, pos + L - 1] += Dt[:, j]
            Dt[:, j] = 0.0
        names += [(j, k) for k in range(L)]
        pos += L
    return At, Bt, Ct, Dt, names


def default_horizon(n_samples: int, n_inputs: int, n_outputs: int, max_order: int) -> int:
    """Block rows of past and future: 20, or fewer when the record is short, but enough for *max_order*."""
    cap = max(1, (n_samples - 1) // (2 * (n_inputs + n_outputs) + 2))
    need = -(-(max_order + 1) // n_outputs)
    return int(max(need, min(20, cap)))


# ---------------------------------------------------------------------------------------------- public
def estimate_subspace(data, order=None, *, method: str = "cva", horizon: int | None = None,
                      feedthrough: bool = False, delays=None, max_order: int | None = None,
                      criterion: str = "aic") -> "SubspaceResult":
    """Estimate a discrete MIMO state-space model by subspace identification (N4SID, MOESP or CVA).

    What MATLAB users call ``n4sid``: the model ``x(t+1) = A x(t) + B u(t)``, ``y(t) = C x(t) + D u(t)``
    (output-error form; the noise model is not returned) from the weighted SVD of an oblique projection of block
    Hankel matrices (module documentation; docs/method.md §7).

    Parameters
    ----------
    data : IOData or list of IOData
        Estimation data (several experiments contribute their own Hankel columns).  Remove means first.
    order : int, optional
        Number of states.  Default: chosen by *criterion* among ``1..max_order``.
    method : {"cva", "moesp", "n4sid"}
        Weighting of the SVD (module documentation).  Default ``"cva"``.
    horizon : int, optional
        Block rows ``i`` of past and future data.  Default: 20, fewer on short records
        (:func:`default_horizon`), at least ``ceil((max_order + 1) / n_outputs)``.
    feedthrough : bool, sequence of bool or sequence of str
        Estimate direct terms ``D``: ``True`` for every output, ``False`` (default: ``D = 0``), or per output (one
        bool per output, or the names of the outputs that have them; the other rows of ``D`` are zero).
    delays : int or array_like, optional
        Dead time of each input in samples (a scalar, one per input, or an ``(n_outputs, n_inputs)`` array with
        equal rows); the model holds them as shift-register states.
    max_order : int, optional
        Largest order considered when *order* is not given (default ``min(12, i n_outputs - 1)``).
    criterion : {"aic", "svd"}
        Order choice when *order* is not given: ``"aic"`` minimises ``sum_i N log V_i + 2 d`` with ``V_i`` the mean
        squared simulation error of output ``i`` on the estimation data (initial states estimated) and
        ``d = n (n_inputs + n_outputs) + n_outputs n_inputs`` (with feedthrough); ``"svd"`` takes the largest
        gap in the logarithm of the singular values.  On real plant records prefer held-out data:
        :func:`sysid.select_order` does that by default.

    Returns
    -------
    SubspaceResult

    References
    ----------
    P. Van Overschee, B. De Moor, *Subspace Identification for Linear Systems*, Kluwer, 1996, Theorem 4.2 and
    section 4.3.1; W. E. Larimore, "Canonical variate analysis in identification, filtering and adaptive control",
    IEEE CDC 1990.

    Examples
    --------
    >>> import numpy as np, control, sysid
    >>> G = control.ss([[0.9, 0.2], [0.0, 0.7]], [[1.0], [0.5]], [[1.0, 0.0]], [[0.0]], 1.0)
    >>> u = np.random.default_rng(0).standard_normal((500, 1))
    >>> res = sysid.estimate_subspace(sysid.IOData(y=sysid._lti.simulate(G, u), u=u, dt=1.0), order=2)
    >>> bool(np.allclose(np.sort(res.model.poles().real), [0.7, 0.9], atol=1e-6))
    True
    """
    exps = as_experiments(data)
    check_choice("method", method, set(_METHODS))
    check_choice("criterion", criterion, {"aic", "svd"})
    ref = exps[0]
    n_y, n_u = ref.n_outputs, ref.n_inputs
    feedthrough = feedthrough_rows(feedthrough, ref.outputs)
    d_in = input_delays(delays, n_y, n_u)
    us, ys, dmax = _delayed_inputs(exps, d_in)
    _check_excited(us, ref.inputs)
    n_short = min(len(u) for u in us)
    top = 12 if max_order is None else check_int("max_order", max_order, minimum=1)
    if order is not None:
        order = check_int("order", order, minimum=1)
        top = order
    i = default_horizon(n_short, n_u, n_y, top) if horizon is None else check_int("horizon", horizon, minimum=1)
    if max_order is None and order is None:
        top = max(1, min(top, i * n_y - 1))
    if top > i * n_y - 1:
        raise ValueError(f"order {top} needs a horizon of at least {-(-(top + 1) // n_y)} block rows with {n_y} "
                         f"outputs, got horizon={i}")
    need = 2 * i + 2 * i * (n_u + n_y)
    if sum(len(u) - 2 * i + 1 for u in us if len(u) >= 2 * i) < 2 * i * (n_u + n_y) or n_short < 2 * i + 1:
        raise DataError(f"too few samples for subspace identification with horizon {i}: the experiments need at "
                        f"least {need} samples (got {[len(u) + dmax for u in us]}); give a smaller horizon or "
                        "more data")
    dec = _decompose(us, ys, i, method)
    orders = [order] if order is not None else list(range(1, top + 1))
    fits = {n: _fit_order(us, ys, dec, n, feedthrough) for n in orders}
    table = _order_table(fits, us, ys, feedthrough, dec)
    if order is None:
        col = "aic" if criterion == "aic" else "svd_gap"
        pick = int(table["order"][int(np.argmin(table[col]) if col == "aic" else np.argmax(table[col]))])
    else:
        pick = order
    res = _result(exps, us, ys, dmax, d_in, dec, fits[pick], pick, method, feedthrough, table,
                  criterion if order is None else "given")
    if order is None:
        res = _order_notes(res, exps, pick, top, method, i, feedthrough, d_in)
    return res


def _order_notes(res, exps, pick, top, method, horizon, feedthrough, d_in):
    """The in-sample order choice checked: the top of the range, and the simulation fit on the held-out last third
    of the record (both models fitted on the first two thirds) against the first order."""
    import dataclasses
    import warnings

    from ._holdout import holdout_fit, split_holdout
    from ._order import OrderWarning

    notes = []
    if pick == top and top > 1:
        notes.append(f"the order chosen ({pick}) is the largest considered: the criterion may keep falling with "
                     "higher orders (max_order=...), and on real records it often over-fits; choose the order on "
                     "held-out data (sysid.select_order)")
    try:
        est, tails = split_holdout(exps, 1 / 3, min_samples=max(20, 4 * pick))
        fits = {}
        for n in sorted({1, pick}):
            m = estimate_subspace(est, n, method=method, horizon=horizon, feedthrough=feedthrough, delays=d_in)
            fits[n] = float(np.mean(holdout_fit(m.model, tails)[0]))
        if pick != 1 and fits[1] > fits[pick]:
            notes.append(f"order {pick} simulates the last third of the record worse ({fits[pick]:.1f} %) than order "
                         f"1 ({fits[1]:.1f} %), both fitted on the first two thirds: it over-fits")
    except (DataError, ValueError, np.linalg.LinAlgError):
        pass
    for n in notes:
        warnings.warn(n, OrderWarning, stacklevel=3)
    return dataclasses.replace(res, notes=list(res.notes) + notes) if notes else res


def _check_excited(us, names):
    from ._lsq import check_inputs

    check_inputs(np.vstack(us), names, stacklevel=5)


def _fit_order(us, ys, dec, n, feedthrough):
    A, B, C, D = _abcd(us, ys, dec, n, feedthrough)
    stabilised = False
    if not np.all(np.isfinite(A)) or np.max(np.abs(np.linalg.eigvals(A))) >= 0.9999:
        A = _stabilised(np.nan_to_num(A))
        B, D = oe_input_matrices(A, C, us, ys, feedthrough=feedthrough)
        stabilised = True
    return dict(A=A, B=B, C=C, D=D, stabilised=stabilised)


def _simulate_x0(A, B, C, D, u, y):
    """Simulated output from the least-squares initial state, and that state."""
    y0 = ss_states(A, B, u) @ C.T + u @ D.T
    if A.shape[0] == 0:
        return y0, np.zeros(0)
    O = ss_free(A, C, len(u))
    x0 = np.linalg.lstsq(O.reshape(-1, A.shape[0]), (y - y0).ravel(), rcond=None)[0]
    return y0 + O @ x0, x0


def _order_table(fits, us, ys, feedthrough, dec):
    rows = []
    l, m = ys[0].shape[1], us[0].shape[1]
    N = sum(len(y) for y in ys)
    logs = np.log(np.maximum(dec.s, 1e-300))
    for n, f in fits.items():
        err = np.zeros(l)
        for u, y in zip(us, ys):
            yh, _ = _simulate_x0(f["A"], f["B"], f["C"], f["D"], u, y)
            err += np.sum((y - yh) ** 2, axis=0)
        V = np.maximum(err / N, 1e-300)
        d = n * (m + l) + int(np.sum(_rows(feedthrough, l))) * m
        gap = float(logs[n - 1] - logs[n]) if n < len(logs) else 0.0
        rows.append(dict(order=n, singular_value=float(dec.s[n - 1]), svd_gap=gap, n_params=d,
                         loss=float(np.sum(V / np.maximum(np.var(np.vstack(ys), axis=0), 1e-300))),
                         aic=float(N * np.sum(np.log(V)) + 2 * d), stabilised=bool(f["stabilised"])))
    return pd.DataFrame(rows)


def _result(exps, us, ys, dmax, d_in, dec, f, n, method, feedthrough, table, how):
    ref = exps[0]
    A, B, C, D = f["A"], f["B"], f["C"], f["D"]
    fitted, measured, x0s = [], [], []
    for u, y in zip(us, ys):
        yh, x0 = _simulate_x0(A, B, C, D, u, y)
        fitted.append(yh)
        measured.append(y)
        x0s.append(x0)
    fitted = np.vstack(fitted)
    measured = np.vstack(measured)
    resid = measured - fitted
    fitp = 100.0 * (1.0 - np.linalg.norm(resid, axis=0) /
                    np.maximum(np.linalg.norm(measured - measured.mean(axis=0), axis=0), 1e-300))
    At, Bt, Ct, Dt, regs = with_input_delays(A, B, C, D, d_in)
    states = [f"{ref.inputs[j]}_delay{k + 1}" for j, k in regs] + [f"x{k + 1}" for k in range(n)]
    model = control.ss(At, Bt, Ct, Dt, ref.dt, inputs=list(ref.inputs), outputs=list(ref.outputs), states=states)
    notes = []
    if f["stabilised"]:
        notes.append("the subspace estimate was unstable: its unstable poles were reflected into the unit disc and "
                     "B (and D) re-estimated by output-error least squares")
    step = {"step": "estimate_subspace", "method": method, "order": int(n), "horizon": int(dec.horizon),
            "feedthrough": feedthrough_label(_rows(feedthrough, ref.n_outputs), ref.outputs),
            "delays_samples": [int(d) for d in d_in], "order_choice": how,
            "n_experiments": len(exps), "n_samples": int(measured.shape[0])}
    return SubspaceResult(model=model, order=int(n), method=method, horizon=int(dec.horizon),
                          singular_values=dec.s.copy(),
                          feedthrough=feedthrough_label(_rows(feedthrough, ref.n_outputs), ref.outputs),
                          delays=np.tile(np.asarray(d_in, int), (ref.n_outputs, 1)),
                          order_table=table, order_choice=how, fit_percent=fitp, residuals=resid, fitted=fitted,
                          measured=measured, x0=x0s, dt=ref.dt, inputs=list(ref.inputs), outputs=list(ref.outputs),
                          input_units=list(ref.input_units), output_units=list(ref.output_units),
                          history=ref.history + [jsonable(step)], notes=notes)


@dataclass(frozen=True, eq=False, kw_only=True)
class SubspaceResult(EstimationResult):
    """Result of :func:`estimate_subspace`.

    Attributes
    ----------
    model : control.StateSpace
        Discrete model of the data the fit used (``dt``, named signals; input dead times as shift registers).
    order : int
        Number of states (without the shift registers).
    method, horizon
        As given (or chosen).
    feedthrough : bool or list of str
        ``True``/``False`` when every output has (or none has) direct terms, else the names of the outputs that do.
    singular_values : ndarray
        Singular values of the weighted projection (their drop suggests the order).
    delays : ndarray (n_outputs, n_inputs)
        Dead times [samples] inside the model (one per input, the same for every output).
    order_table : pandas.DataFrame
        Per order considered: singular value, log gap, parameters, normalised loss, AIC.
    fit_percent, residuals, fitted, measured
        On the estimation data, simulated from the least-squares initial state of each experiment (``x0``).
    notes : list of str
        Warnings about the estimate (also in :meth:`summary`).
    """

    order: int
    method: str
    horizon: int
    singular_values: np.ndarray
    feedthrough: bool | list
    delays: np.ndarray
    order_table: pd.DataFrame
    order_choice: str
    x0: list

    def _delay_free_model(self) -> control.StateSpace:
        n_reg = self.model.nstates - self.order
        A, B = np.asarray(self.model.A, float), np.asarray(self.model.B, float)
        C, D = np.asarray(self.model.C, float), np.asarray(self.model.D, float)
        Bn = B[n_reg:].copy()
        Cn = C[:, n_reg:]
        Dn = D.copy()
        pos = 0
        for j, d in enumerate(self.delays[0]):
            if d:
                Bn[:, j] = A[n_reg:, pos + int(d) - 1]
                Dn[:, j] += C[:, pos + int(d) - 1]
                pos += int(d)
        return control.ss(A[n_reg:, n_reg:], Bn, Cn, Dn, self.dt, inputs=list(self.inputs),
                          outputs=list(self.outputs))

    def summary(self) -> str:
        lines = [f"Subspace state-space model ({self.method.upper()}): {len(self.inputs)} inputs, "
                 f"{len(self.outputs)} outputs, dt = {self.dt:g} s, order {self.order} "
                 f"({self.order_choice}), horizon {self.horizon}, "
                 + _feed_text(self.feedthrough),
                 "  singular values: " + ", ".join(f"{v:.4g}" for v in self.singular_values[:max(self.order + 3,
                                                                                                  6)])]
        if np.any(self.delays):
            lines.append(f"  input dead times [samples]: {self.delays[0].tolist()}")
        for name, f in zip(self.outputs, self.fit_percent):
            lines.append(f"  fit {name}: {f:6.2f} % (estimation data, initial state estimated)")
        return "\n".join(lines + self._notes_lines())


def _feed_text(feedthrough) -> str:
    if isinstance(feedthrough, list):
        return "direct feedthrough on " + ", ".join(feedthrough)
    return ("with" if feedthrough else "no") + " direct feedthrough"
