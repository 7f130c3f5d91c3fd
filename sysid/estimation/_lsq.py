"""The least-squares problem of a GOBF fit: experiments, delays, nuisance columns, rows in the cost; QR or Gram
solves that never form an inverse (docs/method.md §4)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from .._data import IOData
from .._errors import DataError
from .._util import check_choice, check_int, describe
from ._basis import _channel_regressors


# ============================================================================================== the LS problem
def _shift(X: np.ndarray, d: int) -> np.ndarray:
    if d == 0:
        return X
    out = np.zeros_like(X)
    if d < len(X):
        out[d:] = X[:-d]
    return out


@dataclass
class _Problem:
    """The data of an estimation, arranged once: experiments' inputs, stacked outputs, delays, nuisance columns."""

    us: list            # per experiment (N_e, n_u)
    Y: np.ndarray       # (N_tot, n_y) stacked
    delays: np.ndarray  # (n_y, n_u) int
    nuisance: np.ndarray  # (N_tot, n_nuis) columns added to every output's regression (not part of the model)
    keep: np.ndarray    # boolean (N_tot,) rows in the cost (False: discarded transient)
    feed: bool = False  # direct feedthrough: one column per input (delayed like its basis) after the basis columns
    out_groups: list = field(default_factory=list)   # list of (output indices, delay row)
    feed_rows: np.ndarray | None = None   # (n_y,) bool: outputs with direct terms (None: all when feed, else none)

    def __post_init__(self):
        n_y = self.Y.shape[1]
        self.feed_rows = np.full(n_y, bool(self.feed)) if self.feed_rows is None else np.asarray(self.feed_rows, bool)
        self.feed = bool(np.any(self.feed_rows))
        rows = {}
        for i, row in enumerate(map(tuple, self.delays)):
            rows.setdefault((row, bool(self.feed_rows[i])), []).append(i)
        # outputs sharing a design: the same dead times and the same direct terms
        self.out_groups = [(idx, np.array(row, int)) for (row, _), idx in rows.items()]
        self.group_feed = [f for (_, f) in rows]
        self.bounds = np.cumsum([0] + [len(u) for u in self.us])
        # row selector of the cost: a slice (a view, no copies) when every row counts
        self.sel = slice(None) if bool(np.all(self.keep)) else np.flatnonzero(self.keep)
        self.Ysel = self.Y[self.sel]

    @property
    def n_inputs(self):
        return self.us[0].shape[1]

    @property
    def n_outputs(self):
        return self.Y.shape[1]

    @property
    def n_feed(self) -> int:
        """Feedthrough columns (model part, after the basis columns)."""
        return self.n_inputs if self.feed else 0

    def n_extra(self) -> int:
        """Columns after the basis: feedthrough, then nuisance."""
        return self.n_feed + self.nuisance.shape[1]

    def group_columns(self, g: int, n_basis: int) -> np.ndarray:
        """Positions of output group *g*'s design columns in the full layout ``[basis | feedthrough | nuisance]``
        (a group without direct terms has no feedthrough columns)."""
        full = np.arange(n_basis + self.n_extra())
        if self.group_feed[g] or not self.feed:
            return full
        return np.r_[full[:n_basis], full[n_basis + self.n_feed:]]


def _base_regressors(prob: _Problem, sections_per_input):
    """Per experiment, per input: basis states driven by that input, zero initial state."""
    return [[_channel_regressors(u[:, j], sections_per_input[j]) for j in range(u.shape[1])] for u in prob.us]


def _design(prob: _Problem, base, delay_row, feed: bool | None = None):
    """Stacked regressor matrix for outputs sharing *delay_row*, columns input-major, then feedthrough (when *feed*;
    default ``prob.feed``) and nuisance columns."""
    feed = prob.feed if feed is None else feed
    blocks = []
    for e, per_in in enumerate(base):
        cols = [_shift(X, int(delay_row[j])) for j, X in enumerate(per_in)]
        if feed:
            cols += [_shift(prob.us[e][:, [j]], int(delay_row[j])) for j in range(prob.n_inputs)]
        blocks.append(np.hstack(cols))
    Phi = np.vstack(blocks) if len(blocks) > 1 else blocks[0]
    if prob.nuisance.shape[1]:
        Phi = np.hstack([Phi, prob.nuisance])
    return Phi


@dataclass
class _Fit:
    theta: np.ndarray          # (n_y, n_cols) incl. nuisance
    resid: np.ndarray          # (N_tot, n_y) on kept rows (others zero)
    R: list                    # per output group: upper-triangular factor (QR) or Cholesky factor of the Gram matrix
    Phi: list                  # per output group: full design (all rows)
    method: str = "qr"

    def project_out(self, g: int, keep: np.ndarray, d: np.ndarray) -> np.ndarray:
        """``(I - P_Phi) d`` for the kept rows of output group *g* (d: (n_kept, k))."""
        Pk = self.Phi[g][keep]
        R = self.R[g]
        z = scipy.linalg.solve_triangular(R, scipy.linalg.solve_triangular(R, Pk.T @ d, trans="T"))
        step = 8192                                            # rows per block: bounded temporary memory
        for a in range(0, Pk.shape[0], step):
            d[a:a + step] -= Pk[a:a + step] @ z
        return d


def _ls(prob: _Problem, sections_per_input, *, method: str = "qr", keep_phi: bool = True) -> _Fit:
    """Least squares per output group.  ``method="qr"``: Householder QR (final estimates, covariance);
    ``"gram"``: Cholesky of the Gram matrix, used inside the pole search only (falls back to QR when the Gram
    matrix is badly conditioned).  Neither forms an inverse."""
    n_y = prob.n_outputs
    ncol = sum(sum(s.order for s in secs) for secs in sections_per_input) + prob.n_extra()
    if len(prob.out_groups) == 1:
        # one delay pattern: write the regressors straight into the design matrix (no intermediate copies)
        row = prob.out_groups[0][1]
        Phi1 = np.zeros((len(prob.Y), ncol), order="F")
        c0 = np.cumsum([0] + [sum(s.order for s in ss) for ss in sections_per_input])
        for (a, b), u in zip(zip(prob.bounds[:-1], prob.bounds[1:]), prob.us):
            for j in range(u.shape[1]):
                d = int(row[j])
                if d == 0:
                    _channel_regressors(u[:, j], sections_per_input[j], out=Phi1[a:b, c0[j]:c0[j + 1]])
                elif d < b - a:
                    Phi1[a + d:b, c0[j]:c0[j + 1]] = _channel_regressors(u[:b - a - d, j], sections_per_input[j])
                if prob.feed and d < b - a:
                    Phi1[a + d:b, c0[-1] + j] = u[:b - a - d, j]
        if prob.nuisance.shape[1]:
            Phi1[:, c0[-1] + prob.n_feed:] = prob.nuisance
        base = None
    else:
        base = _base_regressors(prob, sections_per_input)
    theta = np.zeros((n_y, ncol))
    resid = np.zeros_like(prob.Y)
    Rs, Phis = [], []
    keep = prob.sel
    used = "qr"
    nb = ncol - prob.n_extra()
    for g, (idx, row) in enumerate(prob.out_groups):
        Phi = Phi1 if base is None else _design(prob, base, row, prob.group_feed[g])
        cols = prob.group_columns(g, nb)
        Pk = Phi[keep]
        Yk = prob.Ysel[:, idx]
        R = None
        if method == "gram":
            G = Pk.T @ Pk
            try:
                R = scipy.linalg.cholesky(G, lower=False, check_finite=False)
                dg = np.abs(np.diag(R))
                if dg.min() <= 1e-6 * dg.max():
                    R = None
            except np.linalg.LinAlgError:
                R = None
            if R is not None:
                used = "gram"
                c = scipy.linalg.solve_triangular(R, Pk.T @ Yk, trans="T")
                th = scipy.linalg.solve_triangular(R, c)
                r = np.zeros((len(prob.Y), len(idx)))
                r[keep] = Yk - Pk @ th
        if R is None:
            # the final fit does not keep the design matrix: let QR overwrite it
            Q, R = scipy.linalg.qr(Pk, mode="economic", check_finite=False, overwrite_a=not keep_phi)
            c = Q.T @ Yk
            th = scipy.linalg.solve_triangular(R, c)
            r = np.zeros((len(prob.Y), len(idx)))
            r[keep] = Yk - Q @ c
        theta[np.ix_(idx, cols)] = th.T
        resid[:, idx] = r
        Rs.append(R)
        Phis.append(Phi if keep_phi else None)
        del Phi, Pk
    return _Fit(theta, resid, Rs, Phis, used)



def _subproblem(prob: _Problem, n_rows: int) -> _Problem:
    """The leading *n_rows* samples of the stacked experiments as a problem of its own."""
    us, pos = [], 0
    for u in prob.us:
        take = min(len(u), n_rows - pos)
        if take <= 0:
            break
        us.append(u[:take])
        pos += take
    nuis = prob.nuisance[:pos]
    if nuis.shape[1]:
        nuis = nuis[:, np.any(nuis != 0, axis=0)]
    return _Problem(us, prob.Y[:pos], prob.delays, nuis, prob.keep[:pos], prob.feed,
                    feed_rows=prob.feed_rows)




def _parse_delays(delays, n_y: int, n_u: int) -> np.ndarray:
    if delays is None:
        return np.zeros((n_y, n_u), int)
    try:
        d = np.array(delays, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"delays must be an integer or an array of integers (samples), got {describe(delays)}") \
            from None
    if d.ndim == 0:
        d = np.full((n_y, n_u), float(d))
    elif d.ndim == 1 and d.size == n_u:
        d = np.tile(d, (n_y, 1))
    elif d.shape != (n_y, n_u):
        raise ValueError(f"delays must be a scalar, one per input ({n_u}) or an (n_outputs, n_inputs) = "
                         f"({n_y}, {n_u}) array of samples, got shape {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d < 0) or np.any(d != np.round(d)):
        raise ValueError(f"delays must be non-negative integers (samples), got {d.tolist()!r}")
    return d.astype(int)




def _nuisance_columns(exps: list[IOData], transient) -> tuple[np.ndarray, np.ndarray, dict]:
    """Nuisance regressors (free responses of a recorded highpass prefilter, one block per experiment) and the
    rows kept in the cost."""
    n_tot = sum(e.n_samples for e in exps)
    keep = np.ones(n_tot, bool)
    info = {"transient": "none"}
    if isinstance(transient, (int, np.integer)) and not isinstance(transient, bool):
        k = check_int("transient", transient, minimum=0)
        pos = 0
        for e in exps:
            keep[pos:pos + min(k, e.n_samples)] = False
            pos += e.n_samples
        info = {"transient": "discard", "discarded_samples_per_experiment": k}
        return np.zeros((n_tot, 0)), keep, info
    check_choice("transient", transient, {"auto", "none"})
    if transient == "none":
        return np.zeros((n_tot, 0)), keep, info
    sos = None
    for h in exps[0].history:
        if h.get("step") == "highpass" and "sos" in h:
            sos = np.asarray(h["sos"], float)
    if sos is None:
        return np.zeros((n_tot, 0)), keep, info
    # free responses of the filter's poles: impulses at k = 0..order-1 through the all-pole cascade 1/den
    den_only = sos.copy()
    den_only[:, :3] = [1.0, 0.0, 0.0]
    order = int(sum(2 if abs(s[5]) > 0 else (1 if abs(s[4]) > 0 else 0) for s in sos))
    cols = []
    pos = 0
    for e in exps:
        n = e.n_samples
        for k in range(order):
            imp = np.zeros(n)
            if k < n:
                imp[k] = 1.0
            c = np.zeros(n_tot)
            c[pos:pos + n] = scipy.signal.sosfilt(den_only, imp)
            cols.append(c / max(np.linalg.norm(c), 1e-300))
        pos += n
    info = {"transient": "nuisance", "n_nuisance_per_experiment": order,
            "modes": "free response of the recorded highpass filter poles"}
    return np.column_stack(cols), keep, info




COLLINEAR = 30.0        # condition number of the RMS-scaled inputs above which they are called collinear


def check_inputs(U: np.ndarray, names, *, stacklevel: int = 4) -> None:
    """A constant input raises ``DataError``; inputs that are nearly linear combinations of each other warn
    (``IllConditionedWarning``, naming them): their separate effects cannot be told apart, and an unregularised
    fit may give large gains that cancel."""
    import warnings

    from .._errors import IllConditionedWarning

    for j in range(U.shape[1]):
        if not np.any(U[:, j] != U[0, j]) or np.ptp(U[:, j]) <= 1e-12 * max(np.max(np.abs(U[:, j])), 1e-300):
            raise DataError(f"input {names[j]!r} is not excited (constant {U[0, j]:g} over all {len(U)} samples); "
                            "remove it (data.select) or give data with excitation")
    if U.shape[1] < 2:
        return
    Z = U - U.mean(axis=0)
    Z = Z / np.maximum(np.sqrt(np.mean(Z ** 2, axis=0)), 1e-300)
    _, sv, Vt = np.linalg.svd(Z, full_matrices=False)
    cond = sv[0] / max(sv[-1], 1e-300)
    if cond > COLLINEAR:
        v = Vt[-1]
        order = np.argsort(-np.abs(v))
        involved = [names[k] for k in order if abs(v[k]) > 0.2 * abs(v[order[0]])]
        warnings.warn(f"inputs {', '.join(repr(n) for n in involved)} are nearly collinear (condition number "
                      f"{cond:.0f} of the scaled inputs): the data cannot separate their effects; excite them "
                      f"independently, or remove {involved[0]!r} (data.select)", IllConditionedWarning,
                      stacklevel=stacklevel)


def feedthrough_rows(feedthrough, outputs, name: str = "feedthrough") -> np.ndarray:
    """The outputs with direct terms as an ``(n_outputs,)`` boolean mask, from ``True``/``False`` (all or none), one
    bool per output, or the names of the outputs that have them."""
    n_y = len(outputs)
    if isinstance(feedthrough, (bool, np.bool_)):
        return np.full(n_y, bool(feedthrough))
    if isinstance(feedthrough, str):
        feedthrough = [feedthrough]
    try:
        items = list(feedthrough)
    except TypeError:
        raise TypeError(f"{name} must be True, False, one bool per output or a list of output names, got "
                        f"{describe(feedthrough)}") from None
    if items and all(isinstance(v, (bool, np.bool_)) for v in items):
        if len(items) != n_y:
            raise ValueError(f"{name} must hold one bool per output ({n_y}: {', '.join(map(repr, outputs))}), got "
                             f"{len(items)}")
        return np.array(items, bool)
    unknown = [v for v in items if v not in outputs]
    if unknown or not all(isinstance(v, str) for v in items):
        raise ValueError(f"{name} must name outputs among {', '.join(map(repr, outputs))}, got {unknown or items!r}")
    return np.array([o in items for o in outputs], bool)


def feedthrough_label(rows: np.ndarray, outputs):
    """``True``/``False`` when every output has (or none has) direct terms, else the names of those that do."""
    rows = np.asarray(rows, bool)
    if np.all(rows) or not np.any(rows):
        return bool(rows[0]) if rows.size else False
    return [o for o, r in zip(outputs, rows) if r]


def _prepare(exps, delays, transient, feedthrough=False):
    """Check the experiments and arrange the estimation problem (delays, nuisance columns, rows in the cost).
    *feedthrough*: bool, or the ``(n_outputs,)`` mask of :func:`feedthrough_rows`."""
    ref = exps[0]
    n_y, n_u = ref.n_outputs, ref.n_inputs
    rows = feedthrough_rows(feedthrough, ref.outputs)
    D = _parse_delays(delays, n_y, n_u)
    us = [np.array(e.u, dtype=float) for e in exps]
    Y = np.vstack([np.array(e.y, dtype=float) for e in exps])
    check_inputs(np.vstack(us), ref.inputs)
    nuis, keep, tinfo = _nuisance_columns(exps, transient)
    return _Problem(us, Y, D, nuis, keep, bool(np.any(rows)), feed_rows=rows), D, tinfo


