"""LTI plumbing of the design package: argument checks, scaling, closed loops, step and frequency responses.

Conventions (``docs/method.md`` §1): negative feedback ``u = K (r - y)``; ``S = (I + G K)^-1``, ``T = G K (I + G K)^-1``
(output sensitivities).  Scaling ``ys = L y``, ``us = R^-1 u`` (paper eq. 18), so that the scaled loop is
``Gs = L G R`` and ``Ks = R^-1 K L^-1``; ``Gs Ks = L (G K) L^-1`` is a similarity transform of ``G K``, so closed-loop
poles do not depend on the scaling, while ``|u_s|``, the ISE and ``sigma_max(T) |l|`` do.  Every number the design
package reports is in the units of the loop it was evaluated on ("scaled" when a ``scaling`` was given).

Time runs along rows: a step response is ``(n_samples, n_outputs, n_references)``; frequency responses are
``(n_omega, n_outputs, n_inputs)`` as in :func:`sysid._lti.freqresp`.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import control

from sysid._lti import as_statespace, freqresp, is_discrete
from sysid._util import check_finite_array, describe

__all__: list[str] = []   # private helpers; the public names live in the other modules

#: the column study's dense grid of the robust-stability check (Table 1 preset): 2000 points on [1e-6, 10] rad/s;
#: the default grids derive from the plant (``design._grids``)
DENSE_OMEGA = (1e-6, 10.0, 2000)


def check_continuous_model(name: str, sys, *, square: bool = False) -> control.StateSpace:
    """Return *sys* (python-control tf or ss, continuous time) as a float ``StateSpace``; raise otherwise."""
    if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f"{name} must be a python-control StateSpace or TransferFunction, got {describe(sys)}")
    if is_discrete(sys):
        raise ValueError(f"{name} must be a continuous-time model (dt = 0), got dt = {sys.dt!r}")
    ss = to_statespace(sys)
    for m, label in ((ss.A, "A"), (ss.B, "B"), (ss.C, "C"), (ss.D, "D")):
        if not np.all(np.isfinite(np.asarray(m, dtype=float))):
            raise ValueError(f"{name} has non-finite entries in its {label} matrix")
    if square and ss.ninputs != ss.noutputs:
        raise ValueError(f"{name} must be square, got {ss.noutputs} outputs x {ss.ninputs} inputs")
    return ss


def unwrap_result(name: str, sys):
    """An estimation or reduction result (an object with a python-control ``.model``) as its model; refused when
    it carries dead times outside that model (a reduction result's ``io_delay``), which a design must not drop
    silently.  Anything else is returned as given."""
    if isinstance(sys, (control.StateSpace, control.TransferFunction)) or \
            not isinstance(getattr(sys, "model", None), (control.StateSpace, control.TransferFunction)):
        return sys
    delay = getattr(sys, "io_delay", None)
    delay = np.asarray(0.0 if delay is None else delay, float)
    if np.any(delay != 0):
        raise ValueError(f"{name}: the reduction result carries dead times {delay.tolist()} s outside its model; "
                         f"pass a model that holds them (e.g. each element multiplied by a control.pade "
                         f"approximation, as 'sysid design' does), or {name}.model to design without them")
    return sys.model


def check_plant(name: str, sys, *, square: bool = False):
    """The plant as a continuous-time float ``StateSpace`` and its sample time: ``(G, dt)``.

    A continuous model is checked and returned (``dt = None``).  A sampled model is replaced by its exact
    continuous-time equivalent (inverse of the zero-order hold, ``docs/method.md`` §1.1), which the design and the
    checks work on; ``dt`` is returned so that the frequency grids stop at ``pi / dt``.  A sampled model without
    such an equivalent (poles at ``z = 0``, e.g. dead-time samples, or on the negative real axis) is refused.
    """
    sys = unwrap_result(name, sys)
    if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f"{name} must be a python-control StateSpace or TransferFunction (or an estimation result), "
                        f"got {describe(sys)}")
    if not is_discrete(sys):
        return check_continuous_model(name, sys, square=square), None
    if sys.dt is True:
        raise ValueError(f"{name} has an unspecified sample time (dt=True); give it a numeric dt")
    dt = float(sys.dt)
    ss = as_statespace(sys)
    A = np.asarray(ss.A, dtype=float)
    ev = np.linalg.eigvals(A) if A.size else np.zeros(0)
    bad = ev[(np.abs(ev.imag) <= 1e-9 * np.maximum(1.0, np.abs(ev))) & (ev.real <= 1e-12)]
    if bad.size:
        raise ValueError(f"{name} is a sampled model (dt = {dt:g} s) with {bad.size} pole(s) at z = 0 or on the "
                         f"negative real axis (e.g. dead-time samples), so it has no continuous-time equivalent; "
                         f"the design works in continuous time: reduce it to a continuous model first "
                         f"(sysid.reduce_model, or 'sysid reduce')")
    # exact inverse of the ZOH: [[Ac, Bc], [0, 0]] = logm([[Ad, Bd], [0, I]]) / dt (Franklin, Powell & Workman
    # 1998, §6.3); C and D are unchanged
    Bd = np.asarray(ss.B, dtype=float)
    n, m = Bd.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, Bd, np.eye(m)
    Lm = scipy.linalg.logm(M) / dt
    if np.iscomplexobj(Lm):
        if np.max(np.abs(Lm.imag)) > 1e-8 * max(1.0, np.max(np.abs(Lm.real))):
            raise ValueError(f"{name} is a sampled model (dt = {dt:g} s) whose matrix logarithm is not real, so it has "
                             f"no continuous-time equivalent; reduce it to a continuous model first "
                             f"(sysid.reduce_model, or 'sysid reduce')")
        Lm = Lm.real
    Gc = control.ss(Lm[:n, :n], Lm[:n, n:], np.asarray(ss.C, dtype=float), np.asarray(ss.D, dtype=float),
                    inputs=list(ss.input_labels), outputs=list(ss.output_labels))
    return check_continuous_model(name, Gc, square=square), dt


def entrywise_statespace(sys) -> control.StateSpace:
    """Realise a transfer matrix entry by entry (block-diagonal, each entry its own states).

    This is the realisation the paper counts when it calls K0 "of 72nd order" (``docs/method.md`` §12: 3+3+3+3 plant
    states for eq. 19).  A ``StateSpace`` is returned unchanged.
    """
    if isinstance(sys, control.StateSpace):
        return sys
    return as_statespace(sys)


def to_statespace(sys) -> control.StateSpace:
    """StateSpace of *sys*; transfer matrices are realised minimally (slycot) when possible, else entrywise."""
    if isinstance(sys, control.StateSpace):
        return sys
    try:
        ss = control.tf2ss(sys)
    except Exception:  # pragma: no cover - slycot missing or failed; the entrywise form is exact anyway
        ss = entrywise_statespace(sys)
    return control.ss(ss.A, ss.B, ss.C, ss.D, inputs=list(sys.input_labels), outputs=list(sys.output_labels))


def _one_scaling(label: str, M, n: int, what: str) -> np.ndarray:
    M = check_finite_array(f"scaling {label}", M)
    if M.ndim == 0:
        M = M.reshape(1, 1)
    elif M.ndim == 1:
        M = np.diag(M)
    if M.shape != (n, n):
        raise ValueError(f"scaling {label} must be {n}x{n} (or a vector of {n} diagonal entries), one row and column "
                         f"per plant {what} (the plant has {n} {what}{'s' if n != 1 else ''}), got shape "
                         f"{tuple(M.shape)}")
    if np.linalg.cond(M) > 1e12:
        raise ValueError(f"scaling {label} must be invertible, got condition number {np.linalg.cond(M):.3g}")
    return M


def check_scaling(scaling, n_y: int, n_u: int):
    """``(L, R)`` as float arrays (``None`` -> identities); L is ``n_y x n_y``, R is ``n_u x n_u``, both invertible.

    A vector is read as the diagonal, a scalar as a 1x1 matrix.  A scaling of other dimensions is an error: it
    is never broadcast or truncated.
    """
    if scaling is None:
        return np.eye(n_y), np.eye(n_u)
    try:
        L, R = scaling
    except (TypeError, ValueError):
        raise TypeError(f"scaling must be a pair (L, R) of matrices (eq. 18: ys = L y, us = R^-1 u), "
                        f"got {describe(scaling)}") from None
    return _one_scaling("L", L, n_y, "output"), _one_scaling("R", R, n_u, "input")


def scale_plant(G: control.StateSpace, L, R) -> control.StateSpace:
    """``Gs = L G R``."""
    return control.ss(G.A, G.B @ R, L @ G.C, L @ G.D @ R)


def scale_controller(K: control.StateSpace, L, R, name: str = "controller") -> control.StateSpace:
    """``Ks = R^-1 K L^-1``; *K* must map the ``L.shape[0]`` errors to the ``R.shape[0]`` inputs."""
    if K.ninputs != L.shape[0] or K.noutputs != R.shape[0]:
        raise ValueError(f"{name} must be {R.shape[0]}x{L.shape[0]} (plant inputs x plant outputs) for the loop "
                         f"u = K (r - y), got {K.noutputs}x{K.ninputs}")
    Ri = np.linalg.inv(R)
    Li = np.linalg.inv(L)
    return control.ss(K.A, K.B @ Li, Ri @ K.C, Ri @ K.D @ Li)


def unscale_controller(Ks: control.StateSpace, L, R) -> control.StateSpace:
    """``K = R Ks L`` (inverse of :func:`scale_controller`)."""
    return control.ss(Ks.A, Ks.B @ L, R @ Ks.C, R @ Ks.D @ L)


def _mats(sys):
    return tuple(np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))


def closed_loop(G: control.StateSpace, K: control.StateSpace):
    """State-space matrices of the loop ``u = K (r - y)``, ``y = G u`` driven by the reference r.

    Returns ``(A, B, Cy, Dy, Cu, Du)`` with state ``[x_G; x_K]``: ``y = Cy x + Dy r``, ``u = Cu x + Du r``.
    Raises ``ValueError`` if the loop is not well posed (``I + D_K D_G`` singular).
    """
    Ag, Bg, Cg, Dg = _mats(G)
    Ak, Bk, Ck, Dk = _mats(K)
    ny, nu = Cg.shape[0], Bg.shape[1]
    if Bk.shape[1] != ny or Ck.shape[0] != nu:
        raise ValueError(f"controller must map the plant's {ny} outputs to its {nu} inputs, got a "
                         f"{Ck.shape[0]}x{Bk.shape[1]} controller")
    W = np.eye(nu) + Dk @ Dg
    if np.linalg.cond(W) > 1e12:
        raise ValueError("the feedback loop is not well posed: I + D_K D_G is singular")
    F = np.linalg.inv(W)
    ng, nk = Ag.shape[0], Ak.shape[0]
    Cu = F @ np.hstack([-Dk @ Cg, Ck])
    Du = F @ Dk
    Cy = np.hstack([Cg, np.zeros((ny, nk))]) + Dg @ Cu
    Dy = Dg @ Du
    A = scipy.linalg.block_diag(Ag, Ak)
    A = A + np.vstack([Bg, np.zeros((nk, nu))]) @ Cu - np.vstack([np.zeros((ng, ny)), Bk]) @ Cy
    B = np.vstack([Bg @ Du, Bk @ (np.eye(ny) - Dy)])
    return A, B, Cy, Dy, Cu, Du


def zoh(A, B, h):
    """Exact zero-order-hold discretisation ``(Phi, Gamma)`` (Van Loan block exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * h
    M[:n, n:] = B * h
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def check_time_grid(time_grid) -> tuple[np.ndarray, float]:
    """A uniform time grid starting at 0: returns ``(t, h)``."""
    t = check_finite_array("time_grid", time_grid, ndim=1)
    if t.size < 2:
        raise ValueError(f"time_grid must have at least 2 points, got {t.size}")
    if t[0] != 0:
        raise ValueError(f"time_grid must start at 0 (step applied at t = 0), got t[0] = {t[0]!r}")
    d = np.diff(t)
    h = (t[-1] - t[0]) / (t.size - 1)
    if np.any(d <= 0) or np.max(np.abs(d - h)) > 1e-9 * max(h, 1.0) * 1e3:
        raise ValueError("time_grid must be uniformly spaced and increasing")
    return t, float(h)


def step_states(A, B, n_samples: int, h: float, *, block: int = 64) -> np.ndarray:
    """States ``x(t_n)``, ``t_n = n h``, for unit steps in each input from zero state: ``(n_samples, n, m)``.

    Exact for a step (ZOH of a constant input is exact).  The recursion ``x_{n+1} = Phi x_n + Gamma`` is run in
    blocks of *block* samples with the stacked powers ``Phi^k`` (one batched product per block, same arithmetic).
    """
    Phi, Gam = zoh(A, B, h)
    n, m = B.shape
    X = np.empty((n_samples, n, m))
    if n == 0:
        return X
    block = max(1, min(block, n_samples))
    P = np.empty((block, n, n))      # Phi^k
    Sg = np.empty((block, n, m))     # sum_{i<k} Phi^i Gamma
    P[0] = np.eye(n)
    Sg[0] = 0.0
    for k in range(1, block):
        P[k] = Phi @ P[k - 1]
        Sg[k] = Phi @ Sg[k - 1] + Gam
    PB = Phi @ P[-1]
    SB = Phi @ Sg[-1] + Gam
    x = np.zeros((n, m))
    for start in range(0, n_samples, block):
        stop = min(start + block, n_samples)
        X[start:stop] = (P[:stop - start] @ x) + Sg[:stop - start]
        x = PB @ x + SB
    return X


def closed_loop_steps(G, K, t):
    """Unit reference steps of the loop: ``(y, u, e)``, each ``(n_samples, n_channels, n_references)``."""
    t, h = check_time_grid(t)
    A, B, Cy, Dy, Cu, Du = closed_loop(G, K)
    X = step_states(A, B, t.size, h)
    y = np.einsum("ij,njk->nik", Cy, X) + Dy[None]
    u = np.einsum("ij,njk->nik", Cu, X) + Du[None]
    # at t = 0 exactly the state is 0: y(0) = Dy, u(0) = Du (the values just after the step, u(0+))
    e = np.eye(Cy.shape[0])[None] - y
    return y, u, e


def foh_matrix(n: int, h: float):
    """Tridiagonal M with ``e^T M e`` = the exact integral of the square of the piecewise-linear interpolant.

    ``docs/method.md`` §12: ``M_00 = M_NN = h/3``, ``M_nn = 2h/3``, ``M_{n,n+-1} = h/6``.
    Returned as ``(diag, offdiag)``.
    """
    dg = np.full(n, 2 * h / 3)
    dg[0] = dg[-1] = h / 3
    return dg, np.full(n - 1, h / 6)


def foh_ise(e, h: float) -> float:
    """``int e(t)^2 dt`` of the piecewise-linear interpolant of samples *e* (1-D) at spacing *h*."""
    e = np.asarray(e, dtype=float)
    dg, od = foh_matrix(e.size, h)
    return float(np.sum(dg * e * e) + 2 * np.sum(od * e[:-1] * e[1:]))


def coupling_matrix(n: int, coupling_weight: float) -> np.ndarray:
    """``c_ik``: 1 on the diagonal (set-point tracking), *coupling_weight* off it (paper section 4.4)."""
    c = np.full((n, n), float(coupling_weight))
    np.fill_diagonal(c, 1.0)
    return c


def _mul2(A, B):
    """Stacked 2x2 complex products (much faster than ``@`` on tiny matrices)."""
    out = np.empty(np.broadcast_shapes(A.shape, B.shape), dtype=np.result_type(A, B))
    out[:, 0, 0] = A[:, 0, 0] * B[:, 0, 0] + A[:, 0, 1] * B[:, 1, 0]
    out[:, 0, 1] = A[:, 0, 0] * B[:, 0, 1] + A[:, 0, 1] * B[:, 1, 1]
    out[:, 1, 0] = A[:, 1, 0] * B[:, 0, 0] + A[:, 1, 1] * B[:, 1, 0]
    out[:, 1, 1] = A[:, 1, 0] * B[:, 0, 1] + A[:, 1, 1] * B[:, 1, 1]
    return out


def loop_freq(Gf, Kf):
    """``(S, T, KS)`` from frequency responses ``Gf`` (n_w, ny, nu) and ``Kf`` (n_w, nu, ny)."""
    ny = Gf.shape[1]
    if Gf.shape[1:] == (2, 2) and Kf.shape[1:] == (2, 2):
        L = _mul2(Gf, Kf)
        a, b, c, d = 1 + L[:, 0, 0], L[:, 0, 1], L[:, 1, 0], 1 + L[:, 1, 1]
        det = a * d - b * c
        S = np.empty_like(L)
        S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1] = d / det, -b / det, -c / det, a / det
        return S, _mul2(L, S), _mul2(Kf, S)
    L = Gf @ Kf
    S = np.linalg.inv(np.eye(ny)[None] + L)
    T = L @ S
    return S, T, Kf @ S


def sigma_max(M) -> np.ndarray:
    """Largest singular value of each matrix in the stack *M* (n_w, p, q); closed form for 2x2."""
    M = np.asarray(M)
    if M.shape[1:] == (2, 2):
        f = np.sum(np.abs(M) ** 2, axis=(1, 2))
        d = np.abs(M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0])
        return np.sqrt(0.5 * (f + np.sqrt(np.maximum(f * f - 4 * d * d, 0.0))))
    return np.linalg.svd(M, compute_uv=False)[:, 0]


class Weight:
    """A SISO magnitude bound ``|l(j w)|`` from a python-control model or frequency samples (picklable).

    Frequency samples are interpolated linearly in log-log coordinates and held constant beyond their range
    (the range is reported, so a check outside it can be flagged).
    """

    def __init__(self, weight):
        self.model = None
        self.omega = None
        self.mag = None
        if isinstance(weight, (control.StateSpace, control.TransferFunction)):
            if weight.ninputs != 1 or weight.noutputs != 1:
                raise ValueError(f"weight must be SISO (a scalar bound l_Delta), got "
                                 f"{weight.noutputs}x{weight.ninputs}")
            if is_discrete(weight):
                raise ValueError(f"weight must be a continuous-time model, got dt = {weight.dt!r}")
            self.model = weight
        elif isinstance(weight, control.FrequencyResponseData):
            if weight.ninputs != 1 or weight.noutputs != 1:
                raise ValueError("weight must be SISO (a scalar bound l_Delta)")
            self._set_samples(np.asarray(weight.omega, dtype=float),
                              np.abs(np.asarray(weight.fresp, dtype=complex)).reshape(-1))
        elif isinstance(weight, dict) and "omega" in weight and ("magnitude" in weight or "mag" in weight):
            self._set_samples(weight["omega"], weight.get("magnitude", weight.get("mag")))
        elif isinstance(weight, (tuple, list)) and len(weight) == 2:
            self._set_samples(*weight)
        else:
            raise TypeError("weight must be None, a SISO python-control model of l_Delta, a "
                            "FrequencyResponseData, or frequency samples (omega, magnitude); got "
                            f"{describe(weight)}")

    def _set_samples(self, omega, mag):
        w = check_finite_array("weight omega", omega, ndim=1)
        m = check_finite_array("weight magnitude", mag, ndim=1)
        if w.size != m.size or w.size < 2:
            raise ValueError(f"weight samples need matching omega and magnitude arrays with >= 2 points, got "
                             f"{w.size} and {m.size}")
        if np.any(w <= 0) or np.any(np.diff(w) <= 0):
            raise ValueError("weight omega must be > 0 and strictly increasing")
        if np.any(m < 0):
            raise ValueError("weight magnitude must be >= 0")
        self.omega, self.mag = w, m

    def __call__(self, omega) -> np.ndarray:
        omega = np.asarray(omega, dtype=float)
        if self.model is not None:
            return np.abs(freqresp(self.model, omega)[:, 0, 0])
        lw = np.log(self.omega)
        lm = np.log(np.maximum(self.mag, 1e-300))
        return np.exp(np.interp(np.log(omega), lw, lm))

    def describe(self) -> str:
        if self.model is not None:
            return f"rational weight of order {to_statespace(self.model).nstates}"
        return f"sampled weight, {self.omega.size} points on [{self.omega[0]:.3g}, {self.omega[-1]:.3g}] rad/s"


def as_weight(weight):
    """None or a :class:`Weight`."""
    if weight is None or isinstance(weight, Weight):
        return weight
    return Weight(weight)


def check_omega(name: str, omega, default) -> np.ndarray:
    """A positive increasing frequency grid (default ``np.logspace`` of *default* = (lo, hi, n))."""
    if omega is None:
        lo, hi, n = default
        return np.logspace(np.log10(lo), np.log10(hi), n)
    w = check_finite_array(name, omega, ndim=1)
    if w.size < 1 or np.any(w <= 0) or np.any(np.diff(w) <= 0):
        raise ValueError(f"{name} must be a non-empty increasing array of frequencies > 0 rad/s")
    return w


def extend_grid(omega, side: str, *, decades: float = 2.0, limit=None):
    """*omega* (log-spaced) extended by *decades* at its ``"low"`` or ``"high"`` end at the same density.

    Returns ``(new_omega, n_added)``; nothing is added above *limit* (``pi / dt`` of a sampled plant).
    """
    w = np.asarray(omega, dtype=float)
    if w.size < 2:
        per_dec = 250.0
    else:
        per_dec = max((w.size - 1) / max(np.log10(w[-1] / w[0]), 1e-12), 10.0)
    n = max(int(np.ceil(per_dec * decades)), 1)
    if side == "low":
        new = w[0] * 10.0 ** (-decades * np.arange(n, 0, -1) / n)
        return np.concatenate([new, w]), n
    hi = w[-1] * 10.0 ** decades
    if limit is not None:
        hi = min(hi, float(limit))
    if hi <= w[-1] * (1 + 1e-12):
        return w, 0
    k = max(int(np.ceil(per_dec * np.log10(hi / w[-1]))), 1)
    new = w[-1] * (hi / w[-1]) ** (np.arange(1, k + 1) / k)
    return np.concatenate([w, new]), k


def spectral_abscissa(A) -> float:
    return float(np.max(np.linalg.eigvals(A).real)) if A.size else -np.inf



def horizon(poles, t_end: float, settle_tol: float) -> float:
    """Step horizon set by the slowest closed-loop mode: ``max(t_end, ln(1 / settle_tol) / sigma)`` with
    ``sigma = -max Re(poles)`` (inf for a loop that is not asymptotically stable)."""
    if len(poles) == 0:
        return float(t_end)
    sigma = -float(np.max(np.real(poles)))
    if sigma <= 0:
        return np.inf
    return float(max(t_end, np.log(1.0 / settle_tol) / sigma))


def tail_states(A, B, x0, t0: float, t_end: float, *, per_doubling: int = 64):
    """Exact states of a unit-step response beyond *t0* up to *t_end*, from ``x(t0) = x0`` (n, m).

    The tail is cut into doubling segments ``[t, 2 t]`` (the last one ends at *t_end*), each sampled uniformly
    with *per_doubling* steps and propagated by its own zero-order hold (exact for a step).  Returns
    ``(t, X)`` without the point *t0*: times (n_tail,) and states (n_tail, n, m).
    """
    times, states = [], []
    x = np.array(x0, dtype=float)
    t = float(t0)
    while t < t_end * (1 - 1e-12):
        stop = min(2.0 * t, t_end)
        h = (stop - t) / per_doubling
        Phi, Gam = zoh(A, B, h)
        for i in range(1, per_doubling + 1):
            x = Phi @ x + Gam
            times.append(t + i * h)
            states.append(x.copy())
        t = stop
    if not times:
        return np.zeros(0), np.zeros((0,) + np.shape(x0))
    return np.asarray(times), np.asarray(states)


def _sign_change_intervals(dV):
    """``(n, i, k)`` of the intervals ``[t_n, t_{n+1}]`` on which the derivative samples *dV* change sign."""
    s = np.sign(dV)
    return np.argwhere(s[:-1] * s[1:] < 0)


def located_peak(A, B, C, D, t, X, *, max_refine: int = 400):
    """``max |C x(t) + D|`` of unit-step responses over the whole interval ``[t_0, t_end]``, not just the samples.

    *t* (n,) increasing, *X* (n, n_x, m) the exact states at *t* (``x' = A x + B`` for each step).  The output's
    derivative ``C (A x + B)`` is exact at the samples; wherever it changes sign between two samples the extremum
    inside is located by root finding on the exact derivative (``x(t_n + tau)`` by the zero-order hold from the
    sample).  Returns ``(peak, t_peak, (i, k))``.  An interval whose derivative changes sign twice is seen by its
    end values only; :func:`peak_remainder_bound` bounds what that can hide on a uniform grid.
    """
    import scipy.optimize

    V = np.einsum("ij,njk->nik", C, X) + D[None]
    dX = np.einsum("ij,njk->nik", A, X) + B[None]
    dV = np.einsum("ij,njk->nik", C, dX)
    aV = np.abs(V)
    n0, i0, k0 = np.unravel_index(int(np.argmax(aV)), aV.shape)
    best = (float(aV[n0, i0, k0]), float(t[n0]), (int(i0), int(k0)))
    cand = _sign_change_intervals(dV)
    if cand.size == 0:
        return best
    # largest end values first; an interior extremum exceeds its end values by at most about h |u'|
    h = np.diff(t)
    reach = np.maximum(aV[cand[:, 0], cand[:, 1], cand[:, 2]], aV[cand[:, 0] + 1, cand[:, 1], cand[:, 2]]) + \
        h[cand[:, 0]] * np.maximum(np.abs(dV[cand[:, 0], cand[:, 1], cand[:, 2]]),
                                   np.abs(dV[cand[:, 0] + 1, cand[:, 1], cand[:, 2]]))
    order = np.argsort(-reach)
    for idx in order[:max_refine]:
        n, i, k = (int(v) for v in cand[idx])
        if reach[idx] <= best[0]:
            break
        x0 = X[n, :, k]
        Bk = B[:, [k]]

        def state(tau, x0=x0, Bk=Bk):
            Phi, Gam = zoh(A, Bk, tau)
            return Phi @ x0 + Gam[:, 0]

        def deriv(tau, i=i, Bk=Bk):
            return float(C[i] @ (A @ state(tau) + Bk[:, 0]))

        try:
            tau = scipy.optimize.brentq(deriv, 0.0, h[n], xtol=1e-12 * max(h[n], 1.0), maxiter=100)
        except ValueError:
            continue
        val = abs(float(C[i] @ state(tau) + D[i, k]))
        if val > best[0]:
            best = (val, float(t[n] + tau), (i, k))
    return best


def peak_remainder_bound(A, B, C, X, h: float) -> float:
    """Upper bound on how far ``|C x(t) + D|`` can rise above the larger end value of any interval of a uniform grid.

    On ``[t_n, t_n + h]`` the output deviates from its chord by at most ``h^2 / 8 max |y''|``, and
    ``y'' = C A x'(t)``, ``x'(t_n + tau) = e^{A tau} x'(t_n)``, ``||e^{A tau}|| <= e^{mu(A) tau}`` with ``mu`` the
    logarithmic norm (largest eigenvalue of ``(A + A^T) / 2``).  So the bound is
    ``h^2 / 8 max_i ||C_i A|| max_n ||x'(t_n)|| e^{max(mu, 0) h}``.
    """
    if X.shape[0] == 0 or A.size == 0:
        return 0.0
    mu = float(np.max(np.linalg.eigvalsh(0.5 * (A + A.T))))
    dX = np.einsum("ij,njk->nik", A, X) + B[None]
    nx = float(np.max(np.linalg.norm(dX, axis=1)))
    ca = float(np.max(np.linalg.norm(C @ A, axis=1)))
    with np.errstate(over="ignore"):
        return float(h * h / 8.0 * ca * nx * np.exp(max(mu, 0.0) * h))


def loop_dc(A, B, Cy, Dy):
    """``T(0)`` and ``S(0) = I - T(0)`` of a stable closed loop in closed form: ``T(0) = Dy - Cy A^-1 B``."""
    T0 = Dy - Cy @ np.linalg.solve(A, B) if A.size else Dy.copy()
    return T0, np.eye(T0.shape[0]) - T0


def weight_at_dc(W) -> float:
    """``|l(0)|`` of a :class:`Weight`: the model's gain at s = 0, or the lowest sample of a sampled bound (held
    constant below its range)."""
    if W.model is not None:
        ss = to_statespace(W.model)
        A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
        if A.size and np.min(np.abs(np.linalg.eigvals(A))) < 1e-300:
            return np.inf
        return float(abs((D - C @ np.linalg.solve(A, B))[0, 0])) if A.size else float(abs(D[0, 0]))
    return float(W.mag[0])
