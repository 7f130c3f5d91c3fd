"""Generalised orthonormal basis function (GOBF) estimation of MIMO output-error models.

The model of output ``i`` is linear in its coefficients for a fixed pole set per input channel,

.. math:: y_i(t) = \\sum_j L_{ij}^T \\, V_j(q)\\, u_j(t - d_{ij}) + e_i(t),

where ``V_j(z) = (zI - A_j)^{-1} B_j`` are the states of the balanced (orthonormal) realisation of the inner
function built from the poles of input ``j`` (Heuberger, Van den Hof, Bosgra 1995; Van den Hof, Heuberger, Bokor
1995; method note ``../shared/docs/method.md`` section 3).  The regressors depend on the inputs only, so the least
squares estimate is an output-error estimate: consistent under open-loop data for coloured noise, with prediction
error equal to simulation error.

Building blocks, in the order they are used:

* the inner function is a cascade of balanced first-order sections (real poles) and second-order sections
  (complex pairs); the cascade keeps ``[[A, B], [C, D]]`` orthogonal and never forms the inner function as one
  polynomial (ill-conditioned for clustered poles near ``z = 1``, method note section 3);
* regressors are computed section by section with :func:`scipy.signal.lfilter` (compiled loops), never with a
  Python loop over samples;
* least squares by Householder QR (:func:`numpy.linalg.qr`); the parameter covariance comes from the triangular
  factor by triangular solves; ``(Phi^T Phi)^{-1}`` is never formed;
* automatic poles: a fixed-denominator output-error fit with a dense set of real poles spread over the plant's
  time scales, reduced per input channel by square-root balanced truncation (discrete Gramians), whose poles start
  a variable-projection Gauss-Newton / Levenberg-Marquardt minimisation of the output-error cost over the pole
  locations of every input channel (Golub and Pereyra 1973; Kaufman 1975 Jacobian).  Poles are parameterised as
  ``xi = exp(s dt)`` with second-order sections ``s^2 + c1 s + c0`` and ``c1, c0 > 0`` on a log scale, so every
  iterate is stable, complex pairs stay conjugate and real pairs may turn complex (and back) smoothly.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal

from ._data import IOData, as_experiments, jsonable
from ._errors import DataError, IllConditionedWarning, SolverError
from ._util import check_choice, check_int, describe

__all__ = ["obf_basis", "estimate_obf", "OBFResult", "OBFFrequencyResponse"]


# ============================================================================================== poles and sections
def _canonical_poles(poles, name: str = "poles", *, dt: float | None = None, domain: str = "z") -> np.ndarray:
    """Validate a pole set; return discrete poles (complex array), conjugate pairs complete, |xi| < 1."""
    check_choice("domain", domain, {"z", "s"})
    try:
        p = np.array(poles, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of numbers, got {describe(poles)}") from None
    if p.size == 0:
        raise ValueError(f"{name} must hold at least one pole, got an empty set")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite, got {p.tolist()!r}")
    if domain == "s":
        if dt is None:
            raise ValueError("continuous-time poles (domain='s') need the sample time dt")
        if np.any(p.real >= 0):
            raise ValueError(f"{name}: continuous-time poles must have negative real part (stable), got "
                             f"{p[p.real >= 0].tolist()!r}")
        p = np.exp(p * float(dt))
    mag = np.abs(p)
    if np.any(mag >= 1.0):
        raise ValueError(f"{name}: discrete poles must lie strictly inside the unit circle (|xi| < 1), got "
                         f"{p[mag >= 1].tolist()!r}; pass domain='s' for continuous-time poles in rad/s")
    tol = 1e-10
    real = p[np.abs(p.imag) <= tol * np.maximum(1.0, mag)].real
    upper = p[p.imag > tol * np.maximum(1.0, mag)]
    lower = p[p.imag < -tol * np.maximum(1.0, mag)]
    if len(upper) != len(lower) or not np.allclose(np.sort_complex(upper), np.sort_complex(lower.conj()),
                                                   rtol=1e-8, atol=1e-12):
        raise ValueError(f"{name}: complex poles must come in conjugate pairs, got {p.tolist()!r}")
    out = list(real.astype(complex))
    for q in np.sort_complex(upper):
        out += [q, q.conjugate()]
    return np.array(out, dtype=complex)


@dataclass(frozen=True)
class _Section:
    """One balanced all-pass section: first order (real pole) or second order (complex pair).

    ``A, B, C, D`` is the balanced realisation (``[[A, B], [C, D]]`` orthogonal).  The states are computed from the
    companion-form states ``xc`` (one ``lfilter`` call) as ``x = T^{-1} xc``; ``Cc`` maps ``xc`` to the all-pass
    output: ``w_out = Cc xc + D w_in``.
    """

    order: int
    den: np.ndarray          # z^{-1} polynomial [1, a1(, a0)]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    T: np.ndarray            # x = T^{-1} xc
    Cc: np.ndarray           # w_out = Cc @ xc + D w_in


def _section_real(xi: float) -> _Section:
    s = np.sqrt(1.0 - xi * xi)
    return _Section(1, np.array([1.0, -xi]), np.array([[xi]]), np.array([[s]]), np.array([[s]]), -xi,
                    np.array([[1.0 / s]]), np.array([s * s]))


def _section_pair(xi: complex) -> _Section:
    a1 = -2.0 * xi.real
    a0 = abs(xi) ** 2
    Ac = np.array([[-a1, -a0], [1.0, 0.0]])
    Bc = np.array([[1.0], [0.0]])
    Cc = np.array([a1 * (1.0 - a0), 1.0 - a0 * a0])
    # Gramian of the companion form (A P A^T - P + B B^T = 0) in closed form: the states are x1(t) and x1(t-1) of
    # the AR(2) recursion x1(t+1) = -a1 x1(t) - a0 x1(t-1) + w(t), so P = [[g0, g1], [g1, g0]] with the
    # stationary variance g0 and lag-one covariance g1 of that recursion for unit white w.
    g0 = (1.0 + a0) / ((1.0 - a0) * ((1.0 + a0) ** 2 - a1 * a1))
    g1 = -a1 * g0 / (1.0 + a0)
    r22 = g0 - g1 * g1 / g0
    if not (g0 > 0 and r22 > 0 and np.isfinite(g0)):
        raise ValueError(f"the complex pole pair {xi!r} is too close to the real axis and the unit circle to build "
                         "a balanced section; give it as two real poles")
    T = np.array([[np.sqrt(g0), 0.0], [g1 / np.sqrt(g0), np.sqrt(r22)]])
    A = scipy.linalg.solve_triangular(T, Ac @ T, lower=True)
    B = scipy.linalg.solve_triangular(T, Bc, lower=True)
    C = (Cc @ T)[None, :]
    return _Section(2, np.array([1.0, a1, a0]), A, B, C, a0, T, Cc)


def _sections(poles: np.ndarray) -> list[_Section]:
    """Sections in the order of *poles* (canonical: real poles as given, then conjugate pairs)."""
    out = []
    k = 0
    while k < len(poles):
        p = poles[k]
        if p.imag == 0.0:
            out.append(_section_real(float(p.real)))
            k += 1
        else:
            out.append(_section_pair(complex(p.real, abs(p.imag))))
            k += 2
    return out


def _cascade_ss(sections: list[_Section]):
    """State-space (A, B, C, D) of the cascade of the sections (first section driven by the input)."""
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for s in sections:
        n0, m = A.shape[0], s.order
        An = np.zeros((n0 + m, n0 + m))
        An[:n0, :n0] = A
        An[n0:, :n0] = s.B @ C
        An[n0:, n0:] = s.A
        Bn = np.vstack([B, s.B @ D])
        Cn = np.hstack([s.D * C, s.C])
        Dn = s.D * D
        A, B, C, D = An, Bn, Cn, Dn
    return A, B, C, D


def obf_basis(poles, dt=True, *, domain: str = "z") -> control.StateSpace:
    """Balanced realisation of the inner (all-pass) function of a pole set.

    The inner function is :math:`G_b(z) = \\prod_k (1 - \\bar\\xi_k z)/(z - \\xi_k)` (method note section 3).  Its
    realisation is built as a cascade of balanced first-order sections
    ``(xi, sqrt(1 - xi^2), sqrt(1 - xi^2), -xi)`` for real poles and second-order sections balanced by the
    Cholesky factor of their Gramian for complex pairs, so that ``[[A, B], [C, D]]`` is orthogonal
    (Heuberger, Van den Hof, Bosgra 1995, Prop. 2-3).  The states ``(zI - A)^{-1} B`` are the orthonormal basis
    functions: Takenaka-Malmquist functions for distinct real poles (Ninness and Gustafsson 1997, eq. 9),
    Laguerre functions for one repeated real pole, Kautz functions for a repeated complex pair.

    Parameters
    ----------
    poles : sequence of complex
        Discrete poles ``xi`` (``|xi| < 1``), or continuous-time poles in rad/s with ``domain="s"``.  Complex poles
        must come in conjugate pairs.  Order matters (it is the order of the basis functions).
    dt : float or True
        Sample time of the returned model (``True``: unspecified).  Needed with ``domain="s"``.
    domain : {"z", "s"}
        Whether *poles* are discrete or continuous-time.

    Returns
    -------
    control.StateSpace
        Discrete, one input ``u``, one output ``allpass``, states ``x1..xn``.

    References
    ----------
    P. S. C. Heuberger, P. M. J. Van den Hof, O. H. Bosgra, "A generalized orthonormal basis for linear dynamical
    systems", IEEE TAC 40(3):451-465, 1995.  B. Ninness, F. Gustafsson, "A unifying construction of orthonormal
    bases for system identification", IEEE TAC 42(4):515-521, 1997.

    Examples
    --------
    >>> import numpy as np, sysid
    >>> G = sysid.obf_basis([0.9, 0.5 + 0.3j, 0.5 - 0.3j], dt=1.0)
    >>> M = np.block([[G.A, G.B], [G.C, G.D]])
    >>> bool(np.allclose(M.T @ M, np.eye(4)))
    True
    """
    if dt is not True:
        from ._util import check_positive
        dt = check_positive("dt", dt)
    p = _canonical_poles(poles, dt=None if dt is True else dt, domain=domain)
    A, B, C, D = _cascade_ss(_sections(p))
    return control.ss(A, B, C, D, dt, inputs=["u"], outputs=["allpass"],
                      states=[f"x{k + 1}" for k in range(A.shape[0])])


def _channel_regressors(u: np.ndarray, sections: list[_Section], *, allpass_out: bool = False, out=None):
    """Basis states driven by the signal *u* (1-D, zero initial state), shape (len(u), n_states), written into
    *out* when given; with *allpass_out* also the output of the inner function (the signal that drives the next
    section)."""
    n_states = sum(s.order for s in sections)
    X = np.empty((len(u), n_states)) if out is None else out
    w = u
    k = 0
    for s in sections:
        if s.order == 1:
            xc = scipy.signal.lfilter([0.0, 1.0], s.den, w)
            np.multiply(xc, s.B[0, 0], out=X[:, k])
            w = s.Cc[0] * xc + s.D * w
            k += 1
        else:
            xc1 = scipy.signal.lfilter([0.0, 1.0], s.den, w)
            t = s.T
            x1 = X[:, k]
            x2 = X[:, k + 1]
            np.divide(xc1, t[0, 0], out=x1)
            x2[0] = 0.0
            x2[1:] = xc1[:-1]                     # xc2 = xc1 delayed by one sample
            w_new = s.Cc[0] * xc1 + s.D * w
            w_new[1:] += s.Cc[1] * xc1[:-1]
            x2 -= t[1, 0] * x1
            x2 /= t[1, 1]
            w = w_new
            k += 2
    return (X, w) if allpass_out else X


# ============================================================================================== pole parameters
# Internal coordinates for the automatic pole search.  A "group" is a first-order factor (one real pole
# xi = exp(-c)) or a second-order factor (xi = exp(s) with s^2 + c1 s + c0, c1, c0 > 0; s in units of 1/sample);
# the free parameters are log c (or log c1, log c0).  Every value of the parameters is a stable pole set with
# conjugate pairs, and two real poles can merge into a complex pair (and split again) smoothly.
_LOG_C_MIN = np.log(1e-7)
_LOG_C_MAX = np.log(20.0)


def _cosh_sqrt(x: float) -> tuple[float, float]:
    """``C(x) = cosh(sqrt(x))`` and ``C'(x) = sinh(sqrt(x)) / (2 sqrt(x))`` for real x of either sign."""
    if abs(x) < 1e-10:
        return 1.0 + x / 2.0, 0.5 + x / 12.0
    if x > 0:
        r = np.sqrt(x)
        return float(np.cosh(r)), float(np.sinh(r) / (2 * r))
    r = np.sqrt(-x)
    return float(np.cos(r)), float(np.sin(r) / (2 * r))


def _group_poles(kind: int, alpha: np.ndarray) -> np.ndarray:
    if kind == 1:
        return np.array([np.exp(-np.exp(alpha[0]))], dtype=complex)
    c1, c0 = np.exp(alpha[0]), np.exp(alpha[1])
    disc = c1 * c1 / 4.0 - c0
    if disc >= 0:
        r = np.sqrt(disc)
        return np.exp(np.array([-c1 / 2 + r, -c1 / 2 - r], dtype=complex))
    r = np.sqrt(-disc)
    return np.exp(np.array([complex(-c1 / 2, r), complex(-c1 / 2, -r)]))


def _group_den_and_grad(kind: int, alpha: np.ndarray):
    """z^{-1} denominator of the group and d(den coefficients)/d(alpha), shape (kind, kind)."""
    if kind == 1:
        c = np.exp(alpha[0])
        xi = np.exp(-c)
        return np.array([1.0, -xi]), np.array([[c * xi]])          # d(-xi)/d alpha = c xi
    c1, c0 = np.exp(alpha[0]), np.exp(alpha[1])
    x = c1 * c1 / 4.0 - c0
    C, S = _cosh_sqrt(x)
    e = np.exp(-c1 / 2.0)
    a1 = -2.0 * e * C
    a0 = e * e
    da1_dc1 = e * (C - c1 * S)
    da1_dc0 = 2.0 * e * S
    da0_dc1 = -a0
    grad = np.array([[da1_dc1 * c1, da1_dc0 * c0], [da0_dc1 * c1, 0.0]])   # rows: a1, a0; cols: alpha1, alpha0
    return np.array([1.0, a1, a0]), grad


def _groups_from_poles(poles: np.ndarray) -> tuple[list[int], np.ndarray]:
    """Group kinds and parameters for a discrete pole set (complex pairs -> second-order groups, real poles paired
    by speed).  Negative real poles (not reachable in this parameterisation) are reflected to |xi|."""
    poles = np.asarray(poles, dtype=complex)
    s_real = []
    kinds, alphas = [], []
    tiny = np.exp(-np.exp(_LOG_C_MAX))
    for p in poles:
        if abs(p.imag) > 1e-12:
            if p.imag > 0:
                s = np.log(p)
                c1, c0 = -2.0 * s.real, abs(s) ** 2
                kinds.append(2)
                alphas += [np.log(max(c1, 1e-7)), np.log(max(c0, 1e-14))]
        else:
            s_real.append(-np.log(min(max(abs(p.real), tiny), 1 - 1e-12)))
    s_real = sorted(s_real)
    while len(s_real) >= 2:
        ca, cb = s_real.pop(0), s_real.pop(0)
        kinds.append(2)
        alphas += [np.log(ca + cb), np.log(ca * cb)]
    if s_real:
        kinds.append(1)
        alphas.append(np.log(s_real[0]))
    return kinds, np.clip(np.array(alphas, dtype=float), 2 * _LOG_C_MIN, _LOG_C_MAX)


def _poles_from_groups(kinds: list[int], alpha: np.ndarray) -> np.ndarray:
    out, k = [], 0
    for kind in kinds:
        out.append(_group_poles(kind, alpha[k:k + kind]))
        k += kind
    p = np.concatenate(out) if out else np.zeros(0, complex)
    return _canonical_poles(p) if len(p) else p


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
    out_groups: list = field(default_factory=list)   # list of (output indices, delay row)

    def __post_init__(self):
        rows = {}
        for i, row in enumerate(map(tuple, self.delays)):
            rows.setdefault(row, []).append(i)
        self.out_groups = [(idx, np.array(row, int)) for row, idx in rows.items()]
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


def _base_regressors(prob: _Problem, sections_per_input):
    """Per experiment, per input: basis states driven by that input, zero initial state."""
    return [[_channel_regressors(u[:, j], sections_per_input[j]) for j in range(u.shape[1])] for u in prob.us]


def _design(prob: _Problem, base, delay_row):
    """Stacked regressor matrix for outputs sharing *delay_row*, columns input-major, then nuisance columns."""
    blocks = []
    for e, per_in in enumerate(base):
        blocks.append(np.hstack([_shift(X, int(delay_row[j])) for j, X in enumerate(per_in)]))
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
    ncol = sum(sum(s.order for s in secs) for secs in sections_per_input) + prob.nuisance.shape[1]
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
        if prob.nuisance.shape[1]:
            Phi1[:, c0[-1]:] = prob.nuisance
        base = None
    else:
        base = _base_regressors(prob, sections_per_input)
    theta = np.zeros((n_y, ncol))
    resid = np.zeros_like(prob.Y)
    Rs, Phis = [], []
    keep = prob.sel
    used = "qr"
    for idx, row in prob.out_groups:
        Phi = Phi1 if base is None else _design(prob, base, row)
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
        theta[idx] = th.T
        resid[:, idx] = r
        Rs.append(R)
        Phis.append(Phi if keep_phi else None)
        del Phi, Pk
    return _Fit(theta, resid, Rs, Phis, used)


# ============================================================================================== variable projection
def _layout_sections(layout, alpha):
    """Sections per input channel from the group layout ``[[kinds of input 0], [kinds of input 1], ...]``
    (built group by group: the parameterisation guarantees stable poles and conjugate pairs)."""
    secs, k = [], 0
    for kinds in layout:
        ss = []
        for kind in kinds:
            p = _group_poles(kind, alpha[k:k + kind])
            if kind == 1 or p[0].imag == 0.0:
                ss += [_section_real(float(q.real)) for q in p]
            else:
                ss.append(_section_pair(complex(p[0].real, abs(p[0].imag))))
            k += kind
        secs.append(ss)
    return secs


def _vp_residual(prob: _Problem, layout, alpha, weights, *, jacobian: bool, fit: "_Fit | None" = None,
                 secs=None):
    """Weighted output-error residual ``r`` of the projected (separable) problem and, optionally, the Gauss-Newton
    normal equations ``(J^T J, J^T r)`` of its Kaufman Jacobian ``J = -(I - P_Phi) d(Phi theta)/d alpha``.

    Returns ``(r, (H, g) or None, fit, sections)``.  J itself is never stored whole (memory linear in N with a
    small constant: one (N, n_params, n_outputs) block per output group).  A *fit* (with its *secs*) already
    computed at *alpha* is reused instead of solving the least-squares problem again."""
    if fit is None:
        secs = _layout_sections(layout, alpha)
        fit = _ls(prob, secs, method="gram")
    keep = prob.sel
    r = (fit.resid[keep] * weights).T.ravel()
    if not jacobian:
        return r, None, fit, secs
    nk = int(prob.keep.sum())
    n_par = len(alpha)
    H = np.zeros((n_par, n_par))
    gvec = np.zeros(n_par)
    col0 = np.cumsum([0] + [sum(s.order for s in ss) for ss in secs])
    bounds = list(zip(prob.bounds[:-1], prob.bounds[1:]))
    for g, (idx, row) in enumerate(prob.out_groups):
        Phi = fit.Phi[g]
        D = np.zeros((len(idx), len(prob.Y), n_par))     # per output: d yhat / d alpha, contiguous blocks
        pk = 0
        for j, kinds in enumerate(layout):
            cols = slice(col0[j], col0[j + 1])
            # contribution of input j to each output of the group: (N_tot, len(idx))
            yj = Phi[:, cols] @ fit.theta[idx][:, cols].T
            for kind in kinds:
                den, grad = _group_den_and_grad(kind, alpha[pk:pk + kind])
                for a, b in bounds:
                    v = scipy.signal.lfilter([1.0], den, yj[a:b], axis=0)
                    # d yhat / d den[m] = -q^{-m} v  (m = 1..kind), per experiment
                    for m in range(1, kind + 1):
                        for q in range(kind):
                            if grad[m - 1, q] != 0.0:
                                for o in range(len(idx)):
                                    D[o, a + m:b, pk + q] -= grad[m - 1, q] * v[:b - a - m, o]
                pk += kind
            del yj
        for o, i in enumerate(idx):
            Jo = fit.project_out(g, keep, D[o][keep])
            Jo *= -weights[i]
            ro = fit.resid[keep, i] * weights[i]
            H += Jo.T @ Jo
            gvec += Jo.T @ ro
        del D
    return r, (H, gvec), fit, secs


def _slowest_rate(layout, alpha) -> float:
    """min over all poles of -log|xi| (per-sample decay rate of the slowest pole)."""
    rates, k = [], 0
    for kinds in layout:
        for kind in kinds:
            p = _group_poles(kind, alpha[k:k + kind])
            rates.append(np.min(-np.log(np.abs(p))))
            k += kind
    return float(min(rates)) if rates else np.inf


def _refine_poles(prob: _Problem, layout, alpha0, weights, *, max_iter: int = 50, tol: float = 1e-7,
                  min_rate: float = 0.0, abs_tol: float = 0.01):
    """Levenberg-Marquardt on the variable-projection output-error cost over the pole parameters.

    Safeguards: steps are limited to a factor e in each rate, the scaled Marquardt damping grows until the cost
    decreases, and a step that would put a pole slower than *min_rate* (per sample; i.e. too close to z = 1 for
    the record to resolve) is refused like a cost increase.
    """
    alpha = np.array(alpha0, float)
    lo, hi = 2 * _LOG_C_MIN, 2 * _LOG_C_MAX
    r, (H, g), fit, secs = _vp_residual(prob, layout, alpha, weights, jacobian=True)
    fit = None          # not kept while trial points are evaluated (memory)
    cost = float(r @ r)
    lam = 1e-3
    n_iter = 0
    status = "max_iter"
    history = [cost]
    for n_iter in range(1, max_iter + 1):
        dscale = np.sqrt(np.diag(H)).copy()
        dscale[dscale == 0] = 1.0
        Hs = H / np.outer(dscale, dscale)
        gs = g / dscale
        accepted = False
        for _ in range(12):
            # scaled Marquardt step: (Hs + lam I) z = -gs, step = z / dscale
            w_, V_ = np.linalg.eigh(Hs)
            z = -(V_ @ ((V_.T @ gs) / (np.clip(w_, 0.0, None) + lam)))
            step = z / dscale
            big = np.max(np.abs(step))
            if big > 1.0:
                step *= 1.0 / big
            trial = np.clip(alpha + step, lo, hi)
            if _slowest_rate(layout, trial) < min_rate:
                lam *= 4.0
                continue
            rt, _, fit_t, secs_t = _vp_residual(prob, layout, trial, weights, jacobian=False)
            ct = float(rt @ rt)
            if np.isfinite(ct) and ct < cost:
                accepted = True
                break
            fit_t = secs_t = None      # one fit held at a time (memory)
            lam *= 4.0
        if not accepted:
            status = "converged (no decrease)"
            break
        rel = (cost - ct) / cost
        cost_before = cost
        alpha = trial
        cost = ct
        history.append(cost)
        lam = max(lam / 3.0, 1e-9)
        if rel < tol or (cost_before - ct) < abs_tol:
            # (the weighted cost is in units of the output noise variance: a decrease below abs_tol moves the
            # poles by a negligible fraction of their standard error)
            status = "converged"
            break
        # the accepted trial's fit gives the Jacobian (no second least-squares solve at the same poles)
        r, (H, g), _, _ = _vp_residual(prob, layout, alpha, weights, jacobian=True, fit=fit_t, secs=secs_t)
        fit_t = secs_t = None
    return alpha, None, _layout_sections(layout, alpha), dict(n_iter=n_iter, status=status, cost=history)


# ============================================================================================== initial poles
def _sqrt_psd(M: np.ndarray) -> np.ndarray:
    """A factor F with F F^T = M for a symmetric positive semi-definite M (eigenvalue route, robust)."""
    s, U = np.linalg.eigh(0.5 * (M + M.T))
    return U * np.sqrt(np.clip(s, 0.0, None))


def _balanced_truncation(A, B, C, order: int | None = None):
    """Square-root balanced truncation of a stable discrete model from its Gramians (Laub et al. 1987).

    Returns (Ar, Br, Cr, hsv).  Works for poles close to z = 1 where slycot's ab09md declines.
    """
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    Qg = scipy.linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    Lp, Lq = _sqrt_psd(P), _sqrt_psd(Qg)
    U, hsv, Vt = np.linalg.svd(Lq.T @ Lp)
    if order is None:
        return None, None, None, hsv
    r = int(order)
    s = np.sqrt(hsv[:r])
    Tr = Lp @ Vt[:r].T / s
    Tl = (U[:, :r].T @ Lq.T) / s[:, None]
    return Tl @ A @ Tr, Tl @ B, C @ Tr, hsv


def _dense_poles(n_samples: int, n: int = 12, c_min: float | None = None) -> np.ndarray:
    """Real poles spread geometrically over the time scales a record of *n_samples* can resolve:
    rates c = -log(xi) (per sample) from 2 / n_samples (slow; or *c_min*) to 1.5 (fast)."""
    c_min = min(2.0 / max(n_samples, 10) if c_min is None else c_min, 0.05)
    return np.exp(-np.geomspace(c_min, 1.5, n))


def _truncated_poles(fit: _Fit, secs, weights, orders, col_offset: int = 0):
    """Per input channel: poles of the square-root balanced truncation of the SIMO column model to ``orders[j]``,
    output-weighted by *weights*.  Returns list of pole arrays and the HSVs."""
    out, hsvs = [], []
    k = col_offset
    for j, ss in enumerate(secs):
        A, B, _, _ = _cascade_ss(ss)
        n = A.shape[0]
        Cj = fit.theta[:, k:k + n] * weights[:, None]
        k += n
        r = int(orders[j])
        Ar, _, _, hsv = _balanced_truncation(A, B, Cj, r)
        hsvs.append(hsv)
        out.append(np.linalg.eigvals(Ar) if r > 0 else np.zeros(0, complex))
    return out, hsvs


def _add_pole(layout, alpha, j: int, rate: float):
    """Layout and parameters with one real pole of rate *rate* added to input *j* (merged with a first-order
    group of that input into a second-order group, so that the pair may become complex)."""
    new_layout = [list(k) for k in layout]
    starts = np.cumsum([0] + [sum(k) for k in layout])
    a_in = list(alpha[starts[j]:starts[j + 1]])
    kinds = new_layout[j]
    if 1 in kinds:
        pos = kinds.index(1)
        off = sum(kinds[:pos])
        c_old = np.exp(a_in[off])
        kinds[pos] = 2
        a_in[off:off + 1] = [np.log(c_old + rate), np.log(c_old * rate)]
    else:
        kinds.append(1)
        a_in.append(np.log(rate))
    new_alpha = np.concatenate([alpha[:starts[j]], a_in, alpha[starts[j + 1]:]])
    return new_layout, new_alpha


def _grow_poles(prob: _Problem, weights, *, n_max, fixed_orders=None, min_rate, criterion="bic",
                n_grid: int = 9, patience: int = 2, max_iter: int = 4, n_start: int = 1, rng=0,
                n_draws: int = 300):
    """Stage-wise pole search: start with one pole per input, then repeatedly add the (input, rate) that lowers
    the projected output-error cost most (grid over rates), refining all poles by variable projection after each
    addition.  Returns the list of stage results (layout, alpha, fit, cost, orders).

    With ``criterion="foe"`` (automatic order) every stage also records ``search_excess``, the summed
    pole-search degrees of freedom beyond the coefficients (:func:`_search_dof`, as :func:`sysid.select_order`
    counts them), which :func:`_criterion_value` adds in place of one parameter per pole."""
    n_u = prob.n_inputs
    n_y = prob.n_outputs
    n_max = list(n_max)
    target = None if fixed_orders is None else list(fixed_orders)
    rates = np.geomspace(max(min_rate * 1.5, 1e-6), 2.0, n_grid)
    foe = criterion == "foe" and target is None
    if foe:
        gen = np.random.default_rng(rng)
        dof_rates = np.geomspace(max(min_rate * 1.5, 1e-6), 2.0, 40)
        excess = float(np.sum(_search_dof(prob, [[] for _ in range(n_u)], np.zeros(0), weights, dof_rates, gen,
                                          n_draws) - n_y))
    # stage 1: one pole per input, chosen input by input on the rate grid
    layout = [[] for _ in range(n_u)]
    alpha = np.zeros(0)
    stages = []

    def cost_of(lay, al):
        r, _, _, _ = _vp_residual(prob, lay, al, weights, jacobian=False)
        return float(r @ r)

    for j in range(n_u):
        if target is not None and target[j] == 0:
            continue
        best = None
        for c in rates:
            lay, al = _add_pole(layout, alpha, j, c)
            # inputs not yet given a pole get a provisional mid-range pole so the LS sees every input
            lay2, al2 = lay, al
            for jj in range(j + 1, n_u):
                if not lay2[jj]:
                    lay2, al2 = _add_pole(lay2, al2, jj, 0.05)
            cst = cost_of(lay2, al2)
            if best is None or cst < best[0]:
                best = (cst, lay, al)
        layout, alpha = best[1], best[2]
    alpha, fit, secs, info = _refine_poles(prob, layout, alpha, weights, max_iter=max_iter, tol=1e-6,
                                           min_rate=min_rate)
    stages.append(dict(layout=layout, alpha=alpha, cost=info["cost"][-1], n_iter=info["n_iter"]))
    if foe:
        stages[-1]["search_excess"] = excess
    best_crit, since_best = None, 0
    while True:
        orders = [sum(k) for k in layout]
        if target is not None and orders == target:
            # fixed orders: the greedy path may end in a local minimum; try swapping each input's weakest pole
            layout, alpha, c2 = _swap_round(prob, layout, alpha, weights, rates, min_rate=min_rate,
                                            max_iter=max(max_iter, 10), cost=stages[-1]["cost"])
            if c2 < stages[-1]["cost"]:
                stages.append(dict(layout=layout, alpha=alpha, cost=c2, n_iter=0))
            break
        cand = [j for j in range(n_u) if orders[j] < (n_max[j] if target is None else target[j])]
        if not cand:
            break
        s_prev = _search_dof(prob, layout, alpha, weights, dof_rates, gen, n_draws) if foe else None
        layout, alpha, fit, secs, info = _add_and_refine(prob, layout, alpha, weights, cand, rates,
                                                         min_rate=min_rate, max_iter=max_iter, n_start=n_start,
                                                         truncation_start=n_start > 1)
        stages.append(dict(layout=layout, alpha=alpha, cost=info["cost"][-1], n_iter=info["n_iter"]))
        if foe:
            grown = [j for j in range(n_u) if sum(layout[j]) > orders[j]]
            excess += float(sum(s_prev[j] - n_y for j in grown))
            stages[-1]["search_excess"] = excess
        if target is None:
            crit = _criterion_value(prob, stages[-1], weights, criterion)
            if best_crit is None:
                best_crit = _criterion_value(prob, stages[0], weights, criterion)
            if crit < best_crit:
                best_crit, since_best = crit, 0
            else:
                since_best += 1
                if since_best >= patience:
                    break
    return stages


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
    return _Problem(us, prob.Y[:pos], prob.delays, nuis, prob.keep[:pos])


def _best_new_pole(prob: _Problem, layout, alpha, weights, cand, rates, *, top: int | None = None):
    """(input, rate) of the real pole whose basis function, appended to the cascade of that input, lowers the
    weighted projected cost most.  Appending a pole keeps the existing basis functions (Takenaka-Malmquist
    cascade), so each candidate is a rank-one update: decrease = sum_i w_i^2 (r_i^T phi)^2 / |phi|^2 with phi the
    new column projected on the orthogonal complement of the current regressors."""
    secs = _layout_sections(layout, alpha)
    fit = _ls(prob, secs, method="gram")
    keep = prob.sel
    best = (-np.inf, cand[0], rates[0])
    scored = []
    for j in cand:
        ends = [_channel_regressors(u[:, j], secs[j], allpass_out=True)[1] for u in prob.us]
        cols = []
        for c in rates:
            xi = np.exp(-c)
            sec = _section_real(xi)
            cols.append(np.concatenate([_channel_regressors(w, [sec]) for w in ends]))
        X = np.column_stack([c_[:, 0] for c_ in cols])          # (N_tot, n_rates), no delay
        gain = np.zeros(len(rates))
        for g, (idx, row) in enumerate(prob.out_groups):
            Xd = np.vstack([_shift(X[a:b], int(row[j])) for a, b in zip(prob.bounds[:-1], prob.bounds[1:])])
            Xp = fit.project_out(g, keep, Xd[keep])
            nrm = np.sum(Xp * Xp, axis=0)
            nrm[nrm <= 0] = np.inf
            rk = fit.resid[keep][:, idx] * weights[idx]
            gain += np.sum((rk.T @ Xp) ** 2, axis=0) / nrm
        k = int(np.argmax(gain))
        if gain[k] > best[0]:
            best = (gain[k], j, rates[k])
        scored += [(float(gv), j, float(c)) for gv, c in zip(gain, rates)]
    if top is not None:
        scored.sort(key=lambda t: -t[0])
        return [(j, c) for _, j, c in scored[:top]]
    return best[1], best[2]


def _search_dof(prob, layout, alpha, weights, rates, rng, n_draws: int) -> np.ndarray:
    """Per input ``j``: ``E[max_xi sum_i Z_i(xi)^2]``, the noise fit of the best new real pole ``xi`` (over *rates*)
    appended to input ``j``'s cascade, with its coefficients (:mod:`sysid._order` documentation).

    ``Z_i(xi) = e_i^T phi(xi) / |phi(xi)|`` for white unit noise ``e_i`` on output ``i`` and ``phi(xi)`` the candidate
    regressor projected off the current model's regressors; ``Z_i`` over the grid is Gaussian with the correlation
    matrix ``C`` of the projected candidates, drawn as ``F g`` with ``F F^T = C`` (independent per output)."""
    secs = _layout_sections(layout, alpha) if len(alpha) else [[] for _ in layout]
    n_cols = sum(s_.order for ss in secs for s_ in ss) + prob.nuisance.shape[1]
    fit = _ls(prob, secs, method="gram") if n_cols else None
    keep = prob.sel
    out = np.zeros(len(layout))
    bounds = list(zip(prob.bounds[:-1], prob.bounds[1:]))
    for j in range(len(layout)):
        ends = [(_channel_regressors(u[:, j], secs[j], allpass_out=True)[1] if secs[j] else u[:, j])
                for u in prob.us]
        X = np.column_stack([np.concatenate([_channel_regressors(w, [_section_real(float(np.exp(-c)))])[:, 0]
                                             for w in ends]) for c in rates])
        acc = np.zeros((len(rates), n_draws))
        for g, (idx, row) in enumerate(prob.out_groups):
            Xd = np.vstack([_shift(X[a:b], int(row[j])) for a, b in bounds])[keep]
            Xp = fit.project_out(g, keep, Xd) if fit is not None else Xd
            nrm = np.sqrt(np.sum(Xp * Xp, axis=0))
            ok = nrm > 1e-12 * max(float(nrm.max()), 1e-300)
            Xn = Xp[:, ok] / nrm[ok]
            F = _sqrt_psd(Xn.T @ Xn)
            for _ in idx:
                z = F @ rng.standard_normal((F.shape[1], n_draws))
                acc[ok] += z * z
        out[j] = float(np.mean(np.max(acc, axis=0)))
    return out


def _add_and_refine(prob: _Problem, layout, alpha, weights, cand, rates, *, min_rate, max_iter, n_start=3,
                    tol=1e-6, truncation_start: bool = True):
    """Add one pole (to one of the inputs in *cand*) and refine all poles, from several starts: the *n_start*
    best (input, rate) candidates of the rank-one screening, each either merged with a first-order group of that
    input (so that the pair may turn complex) or as a group of its own; the start with the lowest cost after a
    few iterations is refined further.  Guards against the local minima of a single greedy start."""
    starts = []
    for j, c in _best_new_pole(prob, layout, alpha, weights, cand, rates, top=n_start):
        starts.append(_add_pole(layout, alpha, j, c))
        if n_start > 1 and 1 in layout[j]:
            lay = [list(k) for k in layout]
            pos = np.cumsum([0] + [sum(k) for k in layout])
            lay[j] = lay[j] + [1]
            al = np.concatenate([alpha[:pos[j + 1]], [np.log(c)], alpha[pos[j + 1]:]])
            starts.append((lay, al))
    # one more start per candidate input: balanced truncation (to one more pole) of that input's column in a fit
    # whose basis is its current poles followed by a dense set of real poles
    secs = _layout_sections(layout, alpha)
    n_keep = int(prob.keep.sum())
    pos = np.cumsum([0] + [sum(k) for k in layout])
    for j in (cand if truncation_start else []):
        cur = _poles_from_groups(layout[j], alpha[pos[j]:pos[j + 1]]) if layout[j] else np.zeros(0, complex)
        secs_j = list(secs)
        secs_j[j] = _sections(np.concatenate([cur, _dense_poles(n_keep, 10, c_min=1.5 * min_rate)]))
        try:
            fit_d = _ls(prob, secs_j, method="gram")
            Pj, _ = _truncated_poles(fit_d, [secs_j[j]], weights, [len(cur) + 1], col_offset=int(sum(
                sum(s_.order for s_ in ss) for ss in secs_j[:j])))
            pj = Pj[0]
            mag = np.abs(pj)
            slow = -np.log(np.maximum(mag, 1e-300)) < 1.5 * min_rate
            pj = np.where(slow, pj / np.maximum(mag, 1e-300) * np.exp(-1.5 * min_rate), pj)
            kinds, al_j = _groups_from_poles(pj)
            if _slowest_rate([kinds], al_j) >= min_rate:
                lay = [list(k) for k in layout]
                lay[j] = kinds
                starts.append((lay, np.concatenate([alpha[:pos[j]], al_j, alpha[pos[j + 1]:]])))
        except (np.linalg.LinAlgError, ValueError):
            pass
    best = None
    n_iter = 0
    if len(starts) == 1:
        best = (None, starts[0][0], starts[0][1])
        starts = []
    for lay, al in starts:
        a2, _, _, info = _refine_poles(prob, lay, al, weights, max_iter=3, tol=tol, min_rate=min_rate)
        n_iter += info["n_iter"]
        if best is None or info["cost"][-1] < best[0]:
            best = (info["cost"][-1], lay, a2)
    alpha2, fit, secs, info = _refine_poles(prob, best[1], best[2], weights, max_iter=max_iter, tol=tol,
                                            min_rate=min_rate)
    info = dict(info, n_iter=info["n_iter"] + n_iter)
    return best[1], alpha2, fit, secs, info


def _add_all_and_refine(prob: _Problem, layout, alpha, weights, rates, *, min_rate, max_iter, tol=1e-7,
                        truncation_start: bool = True, start_iter: int = 2,
                        start_tol: float | None = None):
    """One more pole for *every* input, then refinement of all poles; two starts: the best new pole per input from
    the rank-one screening, and the balanced truncation (to one more pole per input) of a fit whose bases are the
    current poles followed by dense real poles.  Used by the nested order scan of :func:`sysid.select_order`."""
    n_u = len(layout)
    starts = []
    lay, al = layout, alpha
    picks = [_best_new_pole(prob, layout, alpha, weights, [j], rates) for j in range(n_u)]
    for j, c in picks:
        lay, al = _add_pole(lay, al, j, c)
    starts.append((lay, al))
    if truncation_start:
        n_keep = int(prob.keep.sum())
        pos = np.cumsum([0] + [sum(k) for k in layout])
        cur = [_poles_from_groups(layout[j], alpha[pos[j]:pos[j + 1]]) if layout[j] else np.zeros(0, complex)
               for j in range(n_u)]
        secs_d = [_sections(np.concatenate([cur[j], _dense_poles(n_keep, 10, c_min=1.5 * min_rate)]))
                  for j in range(n_u)]
        try:
            fit_d = _ls(prob, secs_d, method="gram")
            Pj, _ = _truncated_poles(fit_d, secs_d, weights, [len(c) + 1 for c in cur])
            lay_t, al_t = [], []
            for pj in Pj:
                mag = np.abs(pj)
                slow = -np.log(np.maximum(mag, 1e-300)) < 1.5 * min_rate
                pj = np.where(slow, pj / np.maximum(mag, 1e-300) * np.exp(-1.5 * min_rate), pj)
                k, a = _groups_from_poles(pj)
                lay_t.append(k)
                al_t.append(a)
            al_t = np.concatenate(al_t)
            if _slowest_rate(lay_t, al_t) >= min_rate:
                starts.append((lay_t, al_t))
        except (np.linalg.LinAlgError, ValueError):
            pass
    best, n_iter = None, 0
    for lay, al in starts:
        a2, _, _, info = _refine_poles(prob, lay, al, weights, max_iter=start_iter,
                                       tol=tol if start_tol is None else start_tol, min_rate=min_rate)
        n_iter += info["n_iter"]
        if best is None or info["cost"][-1] < best[0]:
            best = (info["cost"][-1], lay, a2)
    alpha2, fit, secs, info = _refine_poles(prob, best[1], best[2], weights, max_iter=max_iter, tol=tol,
                                            min_rate=min_rate)
    return best[1], alpha2, fit, secs, dict(info, n_iter=info["n_iter"] + n_iter)


def _drop_pole(prob: _Problem, layout, alpha, weights, j: int):
    """Layout and parameters with the real pole or complex pair of input *j* removed whose absence raises the
    projected cost least."""
    pos = np.cumsum([0] + [sum(k) for k in layout])
    p = _poles_from_groups(layout[j], alpha[pos[j]:pos[j + 1]])
    cands, k = [], 0
    while k < len(p):
        if p[k].imag != 0.0:
            cands.append([k, k + 1])
            k += 2
        else:
            cands.append([k])
            k += 1
    best = None
    for c in cands:
        rest = np.delete(p, c)
        if rest.size == 0:
            continue
        kinds, a_j = _groups_from_poles(rest)
        lay = [list(x) for x in layout]
        lay[j] = kinds
        al = np.concatenate([alpha[:pos[j]], a_j, alpha[pos[j + 1]:]])
        r, _, _, _ = _vp_residual(prob, lay, al, weights, jacobian=False)
        if best is None or r @ r < best[0]:
            best = (float(r @ r), lay, al)
    return (layout, alpha) if best is None else (best[1], best[2])


def _swap_round(prob: _Problem, layout, alpha, weights, rates, *, min_rate, max_iter, cost):
    """One escape attempt from a local minimum per input: drop its least useful pole (or pair), add poles back
    by the rank-one screening until the order is restored, refine; keep the result if the cost is lower."""
    for j in range(len(layout)):
        target = sum(layout[j])
        if target < 2:
            continue
        lay, al = _drop_pole(prob, layout, alpha, weights, j)
        while sum(lay[j]) < target:
            jj, c = _best_new_pole(prob, lay, al, weights, [j], rates)
            lay, al = _add_pole(lay, al, j, c)
        al, _, _, info = _refine_poles(prob, lay, al, weights, max_iter=max_iter, tol=1e-7, min_rate=min_rate)
        if info["cost"][-1] < cost:
            layout, alpha, cost = lay, al, info["cost"][-1]
    return layout, alpha, cost


def _prune_round(prob: _Problem, sub: _Problem, layout, alpha, weights, criterion: str, *, min_rate,
                 max_iter: int = 10):
    """Backward step after the forward (stage-wise) search: per input, drop the real pole or pair whose absence
    raises the cost least, refine all poles on *sub* and keep the smaller model when the information criterion
    says so.  The greedy path adds a pole to one input while another input's poles are still unresolved and never
    removes it; the drop corrects that.  When *sub* is a leading part of *prob* the decision is made on all the
    data (cost of both models at their *sub*-refined poles), because a pole the leading part cannot resolve may
    be needed on the whole record.  Returns ``(layout, alpha, n_iter, dropped)``."""
    def crit(pb, lay, al):
        r, _, _, _ = _vp_residual(pb, lay, al, weights, jacobian=False)
        return _criterion_value(pb, dict(layout=lay, cost=float(r @ r)), weights, criterion)

    judge = prob
    best = crit(judge, layout, alpha)
    n_iter, dropped = 0, []
    for j in range(len(layout)):
        if sum(layout[j]) < 2:
            continue
        lay, al = _drop_pole(sub, layout, alpha, weights, j)
        al, _, _, info = _refine_poles(sub, lay, al, weights, max_iter=max_iter, tol=1e-6, min_rate=min_rate)
        n_iter += int(info["n_iter"])
        c = crit(judge, lay, al)
        if c < best:
            layout, alpha, best = lay, al, c
            dropped.append(j)
    return layout, alpha, n_iter, dropped


def _n_model_params(prob: _Problem, layout) -> int:
    """Real parameters of the model: coefficients (n_outputs x total basis size) plus one per pole."""
    n_b = sum(sum(k) for k in layout)
    return prob.n_outputs * n_b + n_b


def _criterion_value(prob: _Problem, stage, weights, criterion: str) -> float:
    """Information criterion of a stage on the weighted OE cost (N_eff = kept samples x outputs)."""
    n = int(prob.keep.sum()) * prob.n_outputs
    d = _n_model_params(prob, stage["layout"]) + prob.n_outputs * prob.nuisance.shape[1]
    if criterion == "foe" and "search_excess" in stage:
        # the poles counted by their search degrees of freedom instead of one parameter each
        d += stage["search_excess"] - sum(sum(k) for k in stage["layout"])
    v = stage["cost"] / n
    if criterion == "bic":
        return n * np.log(v) + d * np.log(n)
    if criterion == "aic":
        return n * np.log(v) + 2 * d
    if criterion in ("foe", "fpe"):
        if d >= n:
            return np.inf
        return n * np.log(v * (1 + d / n) / (1 - d / n))
    raise ValueError(f"criterion must be one of ['aic', 'bic', 'foe', 'fpe'], got {criterion!r}")


# ============================================================================================== public estimator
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


def _parse_poles(poles, n_u: int, dt: float, domain: str) -> list[np.ndarray]:
    seq = list(poles) if isinstance(poles, (list, tuple)) else None
    if seq is not None and seq and all(isinstance(p, (list, tuple, np.ndarray)) for p in seq):
        if len(seq) != n_u:
            raise ValueError(f"poles given per input must be a list of {n_u} pole sets (one per input), got "
                             f"{len(seq)}")
        return [_canonical_poles(p, f"poles[{j}]", dt=dt, domain=domain) for j, p in enumerate(seq)]
    p = _canonical_poles(poles, "poles", dt=dt, domain=domain)
    return [p.copy() for _ in range(n_u)]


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


def _model_ss(poles_per_input, theta_model, delays, dt, inputs, outputs, n_repeat):
    """Discrete StateSpace of the GOBF model: per input a shift register (if delayed) and one basis generator
    per distinct delay of that input."""
    n_y, n_u = delays.shape
    blocks_A, blocks = [], []  # each block: (A, Bu (n x n_u), Bs from register states, C (n_y x n))
    offs = np.cumsum([0] + [len(p) * n_repeat for p in poles_per_input])
    names = []
    As, Bs_u, Cs = [], [], []
    reg = []   # (input j, length)
    # layout: registers first, then generators
    reg_len = [int(delays[:, j].max()) for j in range(n_u)]
    n_reg = sum(reg_len)
    reg_off = np.cumsum([0] + reg_len)
    gens = []
    for j in range(n_u):
        A, B, _, _ = _cascade_ss(_sections(np.tile(poles_per_input[j], n_repeat)))
        for d in sorted(set(delays[:, j].tolist())):
            gens.append((j, d, A, B))
    n_gen = sum(g[2].shape[0] for g in gens)
    n = n_reg + n_gen
    At = np.zeros((n, n))
    Bt = np.zeros((n, n_u))
    Ct = np.zeros((n_y, n))
    for j in range(n_u):
        L = reg_len[j]
        if L:
            o = reg_off[j]
            Bt[o, j] = 1.0
            for k in range(1, L):
                At[o + k, o + k - 1] = 1.0
            names += [f"{inputs[j]}_delay{k + 1}" for k in range(L)]
    pos = n_reg
    for (j, d, A, B) in gens:
        m = A.shape[0]
        At[pos:pos + m, pos:pos + m] = A
        if d == 0:
            Bt[pos:pos + m, j] = B[:, 0]
        else:
            At[pos:pos + m, reg_off[j] + d - 1] = B[:, 0]
        for i in range(n_y):
            if delays[i, j] == d:
                Ct[i, pos:pos + m] = theta_model[i, offs[j]:offs[j + 1]]
        names += [f"{inputs[j]}_obf{k + 1}" + (f"_d{d}" if d else "") for k in range(m)]
        pos += m
    return control.ss(At, Bt, Ct, np.zeros((n_y, n_u)), dt, inputs=list(inputs), outputs=list(outputs),
                      states=names)


def _prepare(exps, delays, transient):
    """Check the experiments and arrange the estimation problem (delays, nuisance columns, rows in the cost)."""
    ref = exps[0]
    n_y, n_u = ref.n_outputs, ref.n_inputs
    D = _parse_delays(delays, n_y, n_u)
    us = [np.array(e.u, dtype=float) for e in exps]
    Y = np.vstack([np.array(e.y, dtype=float) for e in exps])
    U = np.vstack(us)
    for j in range(n_u):
        if not np.any(U[:, j] != U[0, j]) or np.ptp(U[:, j]) <= 1e-12 * max(np.max(np.abs(U[:, j])), 1e-300):
            raise DataError(f"input {ref.inputs[j]!r} is not excited (constant {U[0, j]:g} over all "
                            f"{len(U)} samples); remove it (data.select) or give data with excitation")
    nuis, keep, tinfo = _nuisance_columns(exps, transient)
    return _Problem(us, Y, D, nuis, keep), D, tinfo


def _initial_weights(prob: _Problem) -> np.ndarray:
    """Output weights of the pole search: inverse residual standard deviation of a first output-error fit with
    real poles spread over the record's time scales (so that outputs of different size count alike)."""
    n_keep = int(prob.keep.sum())
    n_u = prob.n_inputs
    n_dense = min(12, max(1, (n_keep - 1 - prob.nuisance.shape[1]) // (2 * n_u)))
    dense = [_sections(_canonical_poles(_dense_poles(n_keep, n_dense)))] * n_u
    f0 = _ls(prob, dense, method="gram")
    sd = np.sqrt(np.sum(f0.resid[prob.sel] ** 2, axis=0) / max(n_keep - 1, 1))
    return 1.0 / np.maximum(sd, 1e-300 + 1e-12 * np.abs(prob.Y).max(axis=0))


def estimate_obf(data, *, poles=None, n_poles=None, n_repeat: int = 1, delays=None, domain: str = "z",
                 criterion: str = "aic", n_poles_max: int | None = None, transient="auto",
                 max_iter: int = 50, search_samples: int = 5000,
                 max_time_constant: float | None = None) -> "OBFResult":
    """Estimate a MIMO output-error model with generalised orthonormal basis functions (GOBF).

    For output ``i`` the model is ``y_i(t) = sum_j L_ij^T V_j(q) u_j(t - d_ij) + e_i(t)`` with ``V_j`` the
    orthonormal basis functions of the poles of input ``j`` (see :func:`obf_basis`), repeated *n_repeat* times.
    The coefficients ``L_ij`` are the least-squares (output-error) estimate, by QR; the poles are given or chosen
    automatically.

    Parameters
    ----------
    data : IOData or list of IOData
        Estimation data (several experiments are stacked, each filtered from zero initial state).  The data's
        preprocessing history is copied into the result; when it records a ``highpass`` prefilter, the filter's
        free-response modes are added as nuisance regressors per output and experiment (method note section 2).
    poles : sequence, or list of sequences (one per input), optional
        Fixed basis poles: discrete (``|xi| < 1``), or continuous-time in rad/s with ``domain="s"``.  A single
        sequence is used for every input.  Default: automatic (below).
    n_poles : int or sequence of int, optional
        Automatic poles only: number of poles per input channel (the GOBF "order"; one value for all inputs or
        one per input).  Default: chosen by *criterion*.
    n_repeat : int
        Number of repetitions of the basis (the inner function is applied ``n_repeat`` times), default 1.
    delays : int or array_like, optional
        Dead times in samples: a scalar, one per input, or an ``(n_outputs, n_inputs)`` array.  Default 0.  The model
        contains them (shift-register states).
    domain : {"z", "s"}
        Whether given *poles* are discrete or continuous-time (rad/s).
    criterion : {"aic", "bic", "foe", "fpe"}
        Automatic order: information criterion on the weighted output-error cost over the stage-wise pole search
        (d counts the coefficients and one parameter per pole; for ``"foe"`` each pole is counted by the noise fit
        of its search instead, as in :func:`sysid.select_order`).  Default ``"aic"``: on the benchmark plant it
        under-models less often than BIC, and under-modelling costs more accuracy than one spare pole.
    n_poles_max : int, optional
        Automatic order: largest number of poles per input tried (default ``min(10, ...)`` limited by the data).
    transient : {"auto", "none"} or int
        ``"auto"``: nuisance regressors for a recorded highpass prefilter; ``"none"``; or a number of samples
        dropped from the cost at the start of each experiment.
    max_iter : int
        Iterations of the final pole refinement.
    max_time_constant : float, optional
        Automatic poles: the slowest time constant [s] the search may use.  Default: a third of the longest
        experiment (a mode that does not settle within the record cannot be told from drift, and poles pushed
        towards z = 1 make the low-frequency gain arbitrary: method note section 3).
    search_samples : int
        Automatic poles on long records (more than 1.25 times this): the stage-wise search and the choice of the
        order run on the leading *search_samples* samples; the poles picked are then refined on all the data.
        Default 5000: on the benchmark recipe at N = 20000 (``scripts/bench/estimation.py``) 4000 leading
        samples sometimes under-model an input or stop in a local minimum (relH2 0.0053 and 0.0061 on 2 of 9
        seeds), 5000 did not on 21 seeds (median relH2 over seeds 20000-20008: 0.0032 -> 0.0030; over 21 seeds
        0.0027 -> 0.0026; both before the backward step of the Notes), for about 15 % more search time.

    Returns
    -------
    OBFResult

    Notes
    -----
    On real plant records the automatic order (an information criterion on the estimation data) can over-fit:
    pick the order on separate validation data with :func:`sysid.select_order` (``criterion="validation"``)
    and pass it as *n_poles*.

    Automatic poles (Van den Hof, Heuberger, Bokor 1995, section 6, made robust): a first output-error fit with
    twelve real poles spread over the time scales the record resolves sets the output weights (inverse residual
    standard deviations); then a stage-wise search starts from one pole per input and repeatedly appends the
    (input, real pole) whose new basis function lowers the weighted output-error cost most (a rank-one update,
    because appending a pole to a Takenaka-Malmquist cascade keeps the existing functions), and after each
    addition refines all poles by Levenberg-Marquardt on the variable-projection cost (Golub and Pereyra 1973;
    Kaufman's Jacobian).  Real poles of an input are grouped in pairs that may become complex.  The stage with the
    best criterion is kept; then a backward step (not for ``"foe"`` or fixed *n_poles*) drops, per input, the pole
    or pair whose absence raises the cost least, refines, and keeps the smaller model when the criterion on all
    the data prefers it (the forward path may give an input a spare pole while another input's poles are still
    unresolved).  The result is refined to convergence.  The search refuses poles slower than
    *max_time_constant*.  On the benchmark recipe (``scripts/bench/estimation.py --seeds 9``) the backward step
    took the median relH2 at N = 20000 from 0.0030 to 0.0025 (21 seeds: 0.0026 to 0.0025, no seed above
    0.0037) and at N = 2000 from 0.0091 to 0.0089.

    The covariance of the coefficients is ``sigma_i^2 (R^T R)^{-1}`` from the QR factor of the regressors
    (applied by triangular solves), conditional on the poles and assuming white output noise.

    References
    ----------
    P. M. J. Van den Hof, P. S. C. Heuberger, J. Bokor, "System identification with generalized orthonormal basis
    functions", Automatica 31(12):1821-1834, 1995.  G. H. Golub, V. Pereyra, "The differentiation of pseudo-inverses
    and nonlinear least squares problems whose variables separate", SIAM J. Numer. Anal. 10(2):413-432, 1973.
    L. Ljung, System Identification, 2nd ed., 1999, sections 4.2 and 7.3 (output-error models).
    """
    exps = as_experiments(data)
    check_choice("domain", domain, {"z", "s"})
    check_choice("criterion", criterion, {"bic", "aic", "foe", "fpe"})
    n_repeat = check_int("n_repeat", n_repeat, minimum=1)
    max_iter = check_int("max_iter", max_iter, minimum=0)
    search_samples = check_int("search_samples", search_samples, minimum=10)
    ref = exps[0]
    n_y, n_u, dt = ref.n_outputs, ref.n_inputs, ref.dt
    prob, D, tinfo = _prepare(exps, delays, transient)
    nuis, keep = prob.nuisance, prob.keep
    n_keep = int(keep.sum())
    Y = prob.Y
    us = prob.us

    auto = poles is None
    if not auto and n_poles is not None:
        raise ValueError("give either poles (fixed) or n_poles (automatic poles), not both")
    if auto and n_poles is not None:
        npl = np.array(n_poles).ravel()
        if npl.size == 1:
            npl = np.repeat(npl, n_u)
        if npl.size != n_u:
            raise ValueError(f"n_poles must be one integer or one per input ({n_u}), got {describe(n_poles)}")
        fixed_orders = [check_int("n_poles", int(v) if float(v).is_integer() else v, minimum=1) for v in npl]
    else:
        fixed_orders = None

    def need(n_b_total):
        return n_b_total * n_repeat + nuis.shape[1]

    search_info = {}
    weights = np.ones(n_y)
    if auto:
        cap = max(1, int((n_keep // 3 - nuis.shape[1]) // max(n_u, 1)))
        if n_poles_max is None:
            n_max = min(10, cap)
        else:
            n_max = check_int("n_poles_max", n_poles_max, minimum=1)
        if fixed_orders is not None and need(sum(fixed_orders)) >= n_keep:
            raise DataError(f"too few samples: {n_keep} samples in the cost for {need(sum(fixed_orders))} "
                            "parameters per output; use fewer poles or more data")
        if need(n_u) >= n_keep:
            raise DataError(f"too few samples: {n_keep} samples in the cost cannot fit even one pole per input "
                            f"({need(n_u)} parameters per output)")
        n_long = max(len(u) for u in us)
        if max_time_constant is None:
            min_rate = 3.0 / n_long
        else:
            from ._util import check_positive
            min_rate = dt / check_positive("max_time_constant", max_time_constant)
        weights = _initial_weights(prob)
        # stage-wise search on the leading part of long records, then refinement (and, if it pays, more
        # poles) on all the data
        sub = prob if n_keep <= 1.25 * search_samples else _subproblem(prob, search_samples)
        stages = _grow_poles(sub, weights, n_max=[n_max] * n_u, fixed_orders=fixed_orders, min_rate=min_rate,
                             criterion=criterion)
        crits = [_criterion_value(sub, s, weights, criterion) for s in stages]
        pick = len(stages) - 1 if fixed_orders is not None else int(np.argmin(crits))
        st = stages[pick]
        layout = st["layout"]
        alpha0 = st["alpha"]
        n_sub_iter = 0
        pruned = []
        if fixed_orders is None and criterion != "foe":
            layout, alpha0, n_prune_iter, pruned = _prune_round(prob, sub, layout, alpha0, weights, criterion,
                                                                min_rate=min_rate)
            n_sub_iter += n_prune_iter
        if sub is not prob:   # converge on the cheap leading part first, then polish on all the data
            alpha0, _, _, info0 = _refine_poles(sub, layout, alpha0, weights, max_iter=max_iter, tol=1e-8,
                                                min_rate=min_rate)
            n_sub_iter += int(info0["n_iter"])
        alpha, fit, secs, info = _refine_poles(prob, layout, alpha0, weights, max_iter=max_iter,
                                               tol=1e-7, min_rate=min_rate)
        n_iter_total = int(info["n_iter"] + n_sub_iter + sum(s["n_iter"] for s in stages))
        poles_in = [_poles_from_groups(k, alpha[a:b]) for k, a, b in
                    zip(layout, np.cumsum([0] + [sum(k) for k in layout])[:-1],
                        np.cumsum([sum(k) for k in layout]))]
        search_info = dict(
            stages=[dict(orders=[sum(k) for k in s["layout"]], cost=s["cost"], criterion=c, n_iter=s["n_iter"],
                         **({"search_excess_dof": s["search_excess"]} if "search_excess" in s else {}))
                    for s, c in zip(stages, crits)],
            picked=pick, pruned_inputs=pruned, n_iter=n_iter_total, search_samples=int(sub.keep.sum()),
            final_iterations=int(info["n_iter"]), status=info["status"], criterion=criterion)
    else:
        poles_in = _parse_poles(poles, n_u, dt, domain)
        if need(sum(len(p) for p in poles_in)) >= n_keep:
            raise DataError(f"too few samples: {n_keep} samples in the cost for "
                            f"{need(sum(len(p) for p in poles_in))} parameters per output")
    return _final_fit(exps, prob, poles_in, n_repeat, D, tinfo, weights, search_info, auto)


def _final_fit(exps, prob, poles_in, n_repeat, D, tinfo, weights, search_info, auto):
    ref = exps[0]
    n_y, n_u, dt = ref.n_outputs, ref.n_inputs, ref.dt
    secs = [_sections(np.tile(p, n_repeat)) for p in poles_in]
    fit = _ls(prob, secs, method="qr", keep_phi=False)
    keep = prob.keep
    n_keep = int(keep.sum())
    n_model = sum(sum(s.order for s in ss) for ss in secs)
    cov = np.zeros((n_y, n_model, n_model))
    sigma2 = np.zeros(n_y)
    p_tot = fit.theta.shape[1]
    for g, (idx, row) in enumerate(prob.out_groups):
        R = fit.R[g]
        dg = np.abs(np.diag(R))
        cond = dg.max() / max(dg.min(), 1e-300)
        if cond > 1e8:
            warnings.warn(f"the GOBF regressors are ill-conditioned (diagonal ratio of the QR factor {cond:.1e}): "
                          "poles nearly coincide, lie too close to z = 1 for the record length, or the input does "
                          "not excite them; the coefficients and their covariance are unreliable",
                          IllConditionedWarning, stacklevel=3)
        Rinv_T = scipy.linalg.solve_triangular(R, np.eye(R.shape[0]), trans="T")  # R^{-T}: p x p, triangular solve
        for i in idx:
            s2 = float(fit.resid[keep, i] @ fit.resid[keep, i]) / max(n_keep - p_tot, 1)
            sigma2[i] = s2
            # cov = s2 (R^T R)^{-1} = s2 (R^{-1})(R^{-1})^T; take the model block
            Ri = Rinv_T[:, :n_model]
            cov[i] = s2 * (Ri.T @ Ri)
    theta_model = fit.theta[:, :n_model]
    model = _model_ss(poles_in, theta_model, D, dt, ref.inputs, ref.outputs, n_repeat)
    # simulated (= predicted) output on the estimation data, per experiment
    yhat = prob.Y - fit.resid
    yhat_model = yhat.copy()
    if prob.nuisance.shape[1]:
        yhat_model = yhat - prob.nuisance @ fit.theta[:, n_model:].T
    Yk = prob.Y[keep]
    resid = fit.resid[keep]
    fitp = 100.0 * (1.0 - np.linalg.norm(resid, axis=0) /
                    np.maximum(np.linalg.norm(Yk - Yk.mean(axis=0), axis=0), 1e-300))
    step = {"step": "estimate_obf", "poles_real": [np.real(p).tolist() for p in poles_in],
            "poles_imag": [np.imag(p).tolist() for p in poles_in], "n_repeat": n_repeat,
            "delays_samples": D.tolist(), "automatic_poles": bool(auto), **tinfo,
            "n_experiments": len(exps), "n_samples": int(n_keep)}
    if auto:
        step.update(n_iter=search_info["n_iter"], criterion=search_info["criterion"],
                    orders=[len(p) for p in poles_in])
    history = ref.history + [jsonable(step)]
    return OBFResult(model=model, poles=[p.copy() for p in poles_in], n_repeat=n_repeat, delays=D,
                     params=theta_model, cov_params=cov, noise_variance=sigma2, residuals=fit.resid,
                     fitted=yhat_model, measured=prob.Y.copy(), keep=keep.copy(), fit_percent=fitp,
                     dt=dt, inputs=ref.inputs, outputs=ref.outputs, input_units=ref.input_units,
                     output_units=ref.output_units, history=history, search=search_info,
                     nuisance_params=fit.theta[:, n_model:].copy(), weights=weights,
                     experiment_bounds=prob.bounds.copy(), _secs_poles=[np.tile(p, n_repeat) for p in poles_in])


@dataclass(frozen=True)
class OBFFrequencyResponse:
    """Frequency response of a GOBF model with pointwise confidence regions.

    Attributes
    ----------
    omega : ndarray (n_omega,)
        Frequencies [rad/s].
    response : ndarray complex (n_omega, n_outputs, n_inputs)
    cov : ndarray (n_omega, n_outputs, n_inputs, 2, 2)
        Covariance of ``(Re G, Im G)`` (delta method, exact for fixed poles: G is linear in the coefficients).
    level : float
        Confidence level of :attr:`lower` / :attr:`upper` and :meth:`contains`.
    lower, upper : ndarray (n_omega, n_outputs, n_inputs)
        Pointwise bounds on ``|G|``: ``|G| -/+ z std(|G|)`` (normal quantile z; delta method).
    """

    omega: np.ndarray
    response: np.ndarray
    cov: np.ndarray
    level: float
    lower: np.ndarray
    upper: np.ndarray
    inputs: list
    outputs: list

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def std(self) -> np.ndarray:
        """sqrt(E|G_hat - G|^2) per point (trace of the 2x2 covariance)."""
        return np.sqrt(self.cov[..., 0, 0] + self.cov[..., 1, 1])

    def contains(self, G) -> np.ndarray:
        """Boolean (n_omega, n_outputs, n_inputs): is *G* (complex, same shape) inside the ``level`` confidence
        ellipse of the complex estimate (chi-square with 2 degrees of freedom)?"""
        from scipy.stats import chi2

        G = np.asarray(G, dtype=complex)
        if G.shape != self.response.shape:
            raise ValueError(f"G must have shape {self.response.shape}, got {G.shape}")
        d = G - self.response
        v = np.stack([d.real, d.imag], axis=-1)
        c = self.cov + 1e-300 * np.eye(2)
        sol = np.linalg.solve(c, v[..., None])[..., 0]
        return np.sum(v * sol, axis=-1) <= chi2.ppf(self.level, 2)

    def to_dataframe(self) -> pd.DataFrame:
        rows = []
        for i, yo in enumerate(self.outputs):
            for j, ui in enumerate(self.inputs):
                for k, w in enumerate(self.omega):
                    g = self.response[k, i, j]
                    rows.append(dict(output=yo, input=ui, omega=w, real=g.real, imag=g.imag, magnitude=abs(g),
                                     phase_deg=np.degrees(np.angle(g)), std=self.std[k, i, j],
                                     lower=self.lower[k, i, j], upper=self.upper[k, i, j]))
        return pd.DataFrame(rows)

    def plot(self, ax=None):
        """Magnitude with the confidence band, one axis per (output, input); returns the axes array."""
        import matplotlib.pyplot as plt

        n_y, n_u = len(self.outputs), len(self.inputs)
        if ax is None:
            _, ax = plt.subplots(n_y, n_u, figsize=(4 * n_u, 3 * n_y), squeeze=False, sharex=True)
        ax = np.asarray(ax, dtype=object).reshape(n_y, n_u)
        for i in range(n_y):
            for j in range(n_u):
                a = ax[i, j]
                a.loglog(self.omega, self.magnitude[:, i, j], lw=1.2)
                a.fill_between(self.omega, np.maximum(self.lower[:, i, j], 1e-300), self.upper[:, i, j],
                               alpha=0.3, lw=0)
                a.set_title(f"{self.inputs[j]} -> {self.outputs[i]}", fontsize=9)
                if i == n_y - 1:
                    a.set_xlabel("omega [rad/s]")
        return ax


@dataclass(frozen=True, eq=False)
class OBFResult:
    """Result of :func:`estimate_obf`.

    Attributes
    ----------
    model : control.StateSpace
        Discrete model (``dt``, named inputs and outputs) of the *preprocessed* data the fit used (see
        :attr:`history`; :func:`sysid.save_model` undoes recorded scaling).
    poles : list of ndarray
        Discrete basis poles per input channel (one repetition).
    params : ndarray (n_outputs, n_basis)
        Coefficients ``L_ij`` per output, input-major (all basis functions of input 0, then input 1, ...).
    cov_params : ndarray (n_outputs, n_basis, n_basis)
        Covariance of each output's coefficients (conditional on the poles; white output noise).
    noise_variance : ndarray (n_outputs,)
        Residual variance per output (degrees-of-freedom corrected).
    residuals : ndarray (n_samples, n_outputs)
        Output errors on the estimation data (experiments stacked; zero on rows not in the cost).
    fit_percent : ndarray (n_outputs,)
        ``100 (1 - |y - y_hat| / |y - mean y|)`` on the estimation data (MATLAB's NRMSE fit).
    search : dict
        Automatic poles: the stages of the pole search (orders, cost, criterion, iterations), the stage picked,
        the inputs that lost a pole in the backward step (``pruned_inputs``), the total number of Levenberg-Marquardt iterations and the final status.  Empty for fixed poles.
    """

    model: control.StateSpace
    poles: list
    n_repeat: int
    delays: np.ndarray
    params: np.ndarray
    cov_params: np.ndarray
    noise_variance: np.ndarray
    residuals: np.ndarray
    fitted: np.ndarray
    measured: np.ndarray
    keep: np.ndarray
    fit_percent: np.ndarray
    dt: float
    inputs: list
    outputs: list
    input_units: list
    output_units: list
    history: list
    search: dict
    nuisance_params: np.ndarray
    weights: np.ndarray
    experiment_bounds: np.ndarray
    _secs_poles: list

    def __reduce__(self):
        # python-control models hold a lambda and do not pickle; rebuild the model from its matrices (Dask)
        import dataclasses

        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        m = fields.pop("model")
        spec = (np.asarray(m.A), np.asarray(m.B), np.asarray(m.C), np.asarray(m.D), m.dt, list(m.input_labels),
                list(m.output_labels), list(m.state_labels))
        return (_rebuild_result, (spec, fields))

    # ---------------------------------------------------------------------------------------------- derived
    @property
    def n_poles(self) -> list[int]:
        """Number of basis poles per input channel (one repetition)."""
        return [len(p) for p in self.poles]

    @property
    def n_params(self) -> int:
        """Estimated real coefficients per output (model part; nuisance excluded)."""
        return int(self.params.shape[1])

    @property
    def n_iterations(self) -> int:
        return int(self.search.get("n_iter", 0))

    def continuous_poles(self) -> list[np.ndarray]:
        """Basis poles per input in rad/s (``log(xi) / dt``)."""
        return [np.log(p.astype(complex)) / self.dt for p in self.poles]

    def _basis_response(self, omega):
        z = np.exp(1j * np.asarray(omega) * self.dt)
        out = []
        for p in self._secs_poles:
            A, B, _, _ = _cascade_ss(_sections(p))
            n = A.shape[0]
            V = np.empty((len(z), n), complex)
            T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
            Bt = Z.conj().T @ B[:, 0]
            for k, zk in enumerate(z):
                V[k] = Z @ scipy.linalg.solve_triangular(zk * np.eye(n) - T, Bt)
            out.append(V)
        return out

    def frequency_response(self, omega, *, level: float = 0.95) -> OBFFrequencyResponse:
        """Frequency response at *omega* [rad/s] with pointwise ``level`` confidence regions.

        ``G_ij(e^{j omega dt}) = L_ij^T V_j(e^{j omega dt}) e^{-j omega d_ij dt}`` is linear in the coefficients,
        so ``Cov(Re G, Im G) = [Re v, Im v]^T Cov(L_i) [Re v, Im v]`` exactly (for fixed poles).
        """
        from scipy.stats import norm

        omega = np.asarray(omega, dtype=float).ravel()
        if omega.size == 0 or not np.all(np.isfinite(omega)) or np.any(omega < 0):
            raise ValueError(f"omega must be a non-empty array of finite frequencies >= 0 [rad/s], got "
                             f"{describe(omega)}")
        level = float(level)
        if not 0 < level < 1:
            raise ValueError(f"level must lie strictly between 0 and 1, got {level!r}")
        V = self._basis_response(omega)
        n_y, n_u = len(self.outputs), len(self.inputs)
        offs = np.cumsum([0] + [v.shape[1] for v in V])
        G = np.zeros((len(omega), n_y, n_u), complex)
        C = np.zeros((len(omega), n_y, n_u, 2, 2))
        for i in range(n_y):
            for j in range(n_u):
                sl = slice(offs[j], offs[j + 1])
                ph = np.exp(-1j * omega * self.dt * self.delays[i, j])
                v = V[j] * ph[:, None]
                G[:, i, j] = v @ self.params[i, sl]
                S = self.cov_params[i][sl, sl]
                M = np.stack([v.real, v.imag], axis=-1)          # (n_omega, n, 2)
                C[:, i, j] = np.einsum("kna,nm,kmb->kab", M, S, M)
        mag = np.abs(G)
        u = np.stack([G.real, G.imag], axis=-1) / np.maximum(mag, 1e-300)[..., None]
        var_mag = np.einsum("...a,...ab,...b->...", u, C, u)
        zq = norm.ppf(0.5 + level / 2)
        sd = np.sqrt(np.maximum(var_mag, 0))
        return OBFFrequencyResponse(omega, G, C, level, np.maximum(mag - zq * sd, 0.0), mag + zq * sd,
                                    list(self.inputs), list(self.outputs))

    def to_continuous(self, *, delays: str = "raise") -> control.StateSpace:
        """Continuous-time model by inverting the zero-order-hold discretisation (matrix logarithm).

        ``[[A, B], [0, I]] = expm([[Ac, Bc], [0, 0]] dt)``; ``C, D`` are unchanged.  Needs every pole off the
        closed negative real axis.  With dead times in the model, ``delays="omit"`` converts the delay-free part
        (the dead times are in :attr:`delays` [samples]); the default raises.
        """
        check_choice("delays", delays, {"raise", "omit"})
        if np.any(self.delays > 0) and delays == "raise":
            raise ValueError(f"the model has dead times {self.delays.tolist()} samples, which a rational "
                             "continuous model cannot hold; call to_continuous(delays='omit') and add them "
                             "(e.g. as a Pade approximation)")
        m = _model_ss(self.poles, self.params, np.zeros_like(self.delays), self.dt, self.inputs, self.outputs,
                      self.n_repeat)
        A, B, C, Dm = (np.asarray(x, float) for x in (m.A, m.B, m.C, m.D))
        ev = np.linalg.eigvals(A)
        bad = ev[(np.abs(ev.imag) < 1e-12) & (ev.real <= 0)]
        if bad.size:
            raise ValueError(f"poles {bad.tolist()} on the non-positive real axis have no continuous-time ZOH "
                             "equivalent")
        n, k = A.shape[0], B.shape[1]
        M = np.zeros((n + k, n + k))
        M[:n, :n], M[:n, n:], M[n:, n:] = A, B, np.eye(k)
        Lg = scipy.linalg.logm(M) / self.dt
        if np.max(np.abs(np.imag(Lg))) > 1e-8 * max(1.0, np.max(np.abs(Lg))):
            raise SolverError("the matrix logarithm of the ZOH model is not real; the model has no continuous-time "
                              "ZOH equivalent")
        Lg = np.real(Lg)
        return control.ss(Lg[:n, :n], Lg[:n, n:], C, Dm, 0, inputs=list(self.inputs), outputs=list(self.outputs))

    # ---------------------------------------------------------------------------------------------- reports
    def to_dataframe(self) -> pd.DataFrame:
        """One row per output: fit %, residual standard deviation, coefficients estimated."""
        return pd.DataFrame({"output": self.outputs, "fit_percent": self.fit_percent,
                             "noise_std": np.sqrt(self.noise_variance),
                             "n_params": [self.n_params] * len(self.outputs)})

    def poles_table(self) -> pd.DataFrame:
        """One row per (input, pole): discrete pole, continuous pole [rad/s], time constant [s]."""
        rows = []
        for name, p, s in zip(self.inputs, self.poles, self.continuous_poles()):
            for pk, sk in zip(p, s):
                rows.append(dict(input=name, pole=complex(pk), s=complex(sk),
                                 time_constant=float(-1.0 / sk.real) if sk.real < 0 else np.inf))
        return pd.DataFrame(rows)

    def summary(self) -> str:
        lines = [f"GOBF output-error model: {len(self.inputs)} inputs, {len(self.outputs)} outputs, dt = "
                 f"{self.dt:g} s, {self.n_params} coefficients per output "
                 f"(poles per input {self.n_poles}, basis repeated {self.n_repeat}x)"]
        if self.search:
            lines.append(f"Poles chosen automatically ({self.search['criterion']}): {len(self.search['stages'])} "
                         f"stages, {self.search['n_iter']} Levenberg-Marquardt iterations, final "
                         f"{self.search['status']}")
        else:
            lines.append("Poles fixed by the caller")
        for name, p, s in zip(self.inputs, self.poles, self.continuous_poles()):
            lines.append(f"  poles of {name}: " + ", ".join(f"{complex(q):.6g}" for q in p))
            lines.append("    (rad/s)       " + ", ".join(f"{complex(q):.4g}" for q in s))
        if np.any(self.delays):
            lines.append(f"Delays [samples]: {self.delays.tolist()}")
        for name, f, s2 in zip(self.outputs, self.fit_percent, self.noise_variance):
            lines.append(f"  fit {name}: {f:6.2f} %   residual std {np.sqrt(s2):.4g}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def plot(self, ax=None):
        """Measured versus simulated outputs on the estimation data (paper Fig. 4 style); returns the axes."""
        import matplotlib.pyplot as plt

        n_y = len(self.outputs)
        if ax is None:
            _, ax = plt.subplots(n_y, 1, figsize=(8, 2.2 * n_y), sharex=True, squeeze=False)
            ax = ax[:, 0]
        ax = list(np.atleast_1d(ax))
        if len(ax) != n_y:
            raise ValueError(f"ax must hold {n_y} axes (one per output), got {len(ax)}")
        t = np.arange(len(self.measured)) * self.dt
        for i, a in enumerate(ax):
            a.plot(t, self.measured[:, i], lw=0.8, color="0.5", label="measured")
            a.plot(t, self.fitted[:, i], lw=1.0, label=f"simulated (fit {self.fit_percent[i]:.1f} %)")
            unit = self.output_units[i]
            a.set_ylabel(f"{self.outputs[i]} [{unit}]" if unit else self.outputs[i])
            a.legend(loc="best", fontsize=8)
        ax[-1].set_xlabel("time [s]")
        return ax


def _rebuild_result(spec, fields):
    A, B, C, D, dt, inputs, outputs, states = spec
    model = control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, states=states)
    return OBFResult(model=model, **fields)
