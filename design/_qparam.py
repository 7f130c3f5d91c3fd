"""Multiobjective controller design with a finite-dimensional Youla (Q) parameter for a stable plant.

Paper section 2 (eqs. 3-12) and Table 1; ``docs/method.md`` §12.  For a stable plant G every stabilising controller of
the loop ``u = K (r - y)`` is ``K = Q (I - G Q)^-1`` with a stable Q, and then ``T = G Q``, ``K S = Q`` (r -> u),
``S = I - G Q`` are affine in Q (Zhou, Doyle & Glover 1996, §12.1, stable-plant corollary; Boyd & Barratt 1991,
ch. 7 and §15 "Ritz approximation").  With ``Q_jk(s) = sum_l x_jkl q_l(s)`` and the basis of Table 1,
``q = [1/(s+eps), 1, w_1/(s+w_1), ..., w_{nb-2}/(s+w_{nb-2})]`` (w log-spaced on [w_min, w_max], nb = 16), the
closed loop on a time grid and a frequency grid is affine in the ``n_u n_y nb`` coefficients x (paper eqs. 9-10; 64
for 2x2, 16 for SISO):

* ``u_jk(t_n) = sum_l x_jkl s_l(t_n)`` with s_l the step response of q_l (analytic);
* ``y_ik(t_n) = sum_j sum_l x_jkl sigma_ijl(t_n)``, sigma_ijl the step response of ``G_ij q_l`` (exact at the
  samples: ZOH discretisation is exact for a step);
* ``T(j w_m) = sum x_jkl G(j w_m)[:, j] q_l(j w_m) e_k^T``.

The ISE of the piecewise-linear interpolant of the errors is ``e^T M e`` with the tridiagonal FOH matrix M, the
actuator bound is ``|U x| <= u_max`` on every sample of the grid (and re-checked on a 10x finer grid, where the
analytic basis gives u exactly), and robust stability ``sigma_max(T(j w_m)) |l(j w_m)| <= 1 - margin`` is either
imposed exactly (``method="sdp"``: real 2n x 2n embedding, ``cvxpy.sigma_max``) or by the paper's sequence of QPs
with Kelley cutting planes ``Re(u_1^H T(x) v_1) <= c_m`` (``method="cuts"``; Völker & Engell 2004/2005).  After each
solve the robust-stability index is evaluated on a dense grid and the worst dense frequencies are added to the
design grid until it holds there too.

Grids and basis range (``docs/method.md`` §12.2): by default they follow the plant's time scales
(:func:`design.design_grids`: steps over ten slowest time constants plus the dead time, basis poles and design
frequencies around the band of the plant's poles and the weight's crossover, everything below ``pi / dt`` for a
sampled plant); ``preset="paper"`` gives the column study's Table 1 (:data:`design.PAPER_TABLE1`).

Numerical pitfalls handled (``docs/method.md`` §12.4): the slow basis functions are near-identical ramps on a long
horizon (condition number ~1e14 for Table 1), so the least-squares part is QR-reduced to a square factor, the columns
are scaled, and a small ridge (relative 1e-6 of the largest singular value) regularises the directions the ISE does
not see.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.linalg
import scipy.sparse as sp
import control

from sysid._errors import SolverError
from sysid._lti import freqresp
from sysid._util import check_choice, check_int, check_nonnegative, check_positive, describe

from ._check import CheckResult, evaluate_loop, loop_units, plot_steps, steps_dataframe
from ._grids import DesignGrids, resolve_grids
from ._lti import (as_weight, check_omega, check_plant, check_scaling, check_time_grid, coupling_matrix,
                   entrywise_statespace, extend_grid, foh_matrix, scale_plant, sigma_max, step_states,
                   unscale_controller)

__all__ = ["qparam_design", "QParamResult", "QBasis"]


@dataclass(frozen=True)
class QBasis:
    """The Youla basis ``[1/(s+eps), 1, w_1/(s+w_1), ..., w_{nb-2}/(s+w_{nb-2})]`` (paper Table 1).

    The class defaults are Table 1's values; :func:`design.qparam_design` fills the values not given from its
    grids (by default derived from the plant, :func:`design.design_grids`).  Table 1 prints the last element as
    "w_{nb-1}/(s+w_{nb-2})"; read as a typo for ``w_{nb-2}/(s+w_{nb-2})`` (``docs/method.md`` §12).  ``eps`` is not
    stated in the paper; 1e-9 gives near-integral action.
    """

    nb: int = 16
    w_min: float = 1e-6
    w_max: float = 0.1
    eps: float = 1e-9

    @property
    def poles(self) -> np.ndarray:
        """Poles ``-p`` of the dynamic functions: ``p = [eps, w_1, ..., w_{nb-2}]``."""
        return np.concatenate([[self.eps], np.logspace(np.log10(self.w_min), np.log10(self.w_max), self.nb - 2)])

    @property
    def n_dynamic(self) -> int:
        return self.nb - 1

    def describe(self) -> str:
        return (f"[1/(s+{self.eps:g}), 1, w_i/(s+w_i)], w_i log-spaced on [{self.w_min:g}, {self.w_max:g}] rad/s, "
                f"nb = {self.nb}")

    def step(self, t) -> np.ndarray:
        """Step responses ``s_l(t)``, shape ``(len(t), nb)`` (analytic)."""
        t = np.asarray(t, dtype=float)
        out = np.empty((t.size, self.nb))
        out[:, 0] = -np.expm1(-self.eps * t) / self.eps
        out[:, 1] = 1.0
        w = self.poles[1:]
        out[:, 2:] = -np.expm1(-np.outer(t, w))
        return out

    def freq(self, omega) -> np.ndarray:
        """Frequency responses ``q_l(j w)``, shape ``(len(omega), nb)``."""
        s = 1j * np.asarray(omega, dtype=float)
        out = np.empty((s.size, self.nb), dtype=complex)
        out[:, 0] = 1.0 / (s + self.eps)
        out[:, 1] = 1.0
        w = self.poles[1:]
        out[:, 2:] = w[None, :] / (s[:, None] + w[None, :])
        return out

    def realisation(self):
        """``(a, b, c, d)`` of the column ``[q_0; ...; q_{nb-1}]`` driven by one input: ``q = c (sI - a)^-1 b + d``.

        States: one per dynamic function (``a = -diag(p)``, ``b = p`` except ``b_0 = 1``).
        """
        p = self.poles
        a = -np.diag(p)
        b = p.copy()
        b[0] = 1.0
        c = np.zeros((self.nb, p.size))
        c[0, 0] = 1.0
        c[2:, 1:] = np.eye(p.size - 1)
        d = np.zeros(self.nb)
        d[1] = 1.0
        return a, b, c, d


def _as_basis(basis, grids: DesignGrids | None = None) -> QBasis:
    """*basis* as a :class:`QBasis`; the values a dict leaves out (all of them for None) come from *grids*."""
    base = grids.basis() if grids is not None else {}
    if basis is None:
        b = QBasis(**base)
    elif isinstance(basis, QBasis):
        b = basis
    elif isinstance(basis, dict):
        unknown = set(basis) - {"nb", "w_min", "w_max", "eps"}
        if unknown:
            raise TypeError(f"basis got unknown keys {sorted(unknown)}; expected nb, w_min, w_max, eps")
        b = QBasis(**{**base, **basis})
    else:
        raise TypeError(f"basis must be None, a design.QBasis or a dict(nb=, w_min=, w_max=, eps=), got "
                        f"{describe(basis)}")
    check_int("basis nb", b.nb, minimum=3)
    check_positive("basis w_min", b.w_min)
    check_positive("basis w_max", b.w_max)
    check_positive("basis eps", b.eps)
    if b.w_max < b.w_min:
        raise ValueError(f"basis w_max must be >= w_min, got {b.w_max} < {b.w_min}")
    return b


@dataclass(eq=False)
class AffineMaps:
    """The affine closed-loop maps of the Q-parametrisation (paper eqs. 9-10) on given grids.

    Variables ``x`` are ordered ``x[j, k, l]`` (element ``Q_jk`` maps reference k to plant input j; basis function
    l), flattened C-style.  ``U[n, j, k, :] @ x`` is ``u_jk(t_n)``; ``Y[n, i, k, :] @ x`` is ``y_ik(t_n)``; the error is
    ``e_ik = delta_ik - y_ik``; ``TF[m, i, k, :] @ x`` is ``T_ik(j w_m)``.
    """

    t: np.ndarray
    omega: np.ndarray
    basis: QBasis
    n_u: int
    n_y: int
    s: np.ndarray            # (n_t, nb) basis step responses
    sigma: np.ndarray        # (n_t, n_y, n_u, nb): step response of G_ij q_l
    Gf: np.ndarray           # (n_w, n_y, n_u)
    qf: np.ndarray           # (n_w, nb)

    @property
    def n_x(self) -> int:
        return self.n_u * self.n_y * self.basis.nb

    def u_rows(self, s=None) -> np.ndarray:
        """``(n_t, n_u, n_y, n_x)`` with ``u_jk(t_n) = rows[n, j, k] @ x``; *s* overrides the basis steps."""
        s = self.s if s is None else s
        nu, ny, nb = self.n_u, self.n_y, self.basis.nb
        rows = np.zeros((s.shape[0], nu, ny, nu, ny, nb))
        for j in range(nu):
            for k in range(ny):
                rows[:, j, k, j, k, :] = s
        return rows.reshape(s.shape[0], nu, ny, self.n_x)

    def y_rows(self) -> np.ndarray:
        """``(n_t, n_y, n_y, n_x)`` with ``y_ik(t_n) = rows[n, i, k] @ x``."""
        nu, ny, nb = self.n_u, self.n_y, self.basis.nb
        nt = self.t.size
        rows = np.zeros((nt, ny, ny, nu, ny, nb))
        for k in range(ny):
            rows[:, :, k, :, k, :] = self.sigma
        return rows.reshape(nt, ny, ny, self.n_x)

    def t_rows(self, omega=None) -> np.ndarray:
        """``(n_w, n_y, n_y, n_x)`` complex with ``T_ik(j w_m) = rows[m, i, k] @ x``."""
        if omega is None:
            Gf, qf = self.Gf, self.qf
        else:
            Gf, qf = None, self.basis.freq(omega)
        return _t_rows(Gf, qf, self.n_u, self.n_y, self.basis.nb)

    def u(self, x) -> np.ndarray:
        return np.einsum("njkx,x->njk", self.u_rows(), np.ravel(x))

    def y(self, x) -> np.ndarray:
        return np.einsum("nikx,x->nik", self.y_rows(), np.ravel(x))


def _t_rows(Gf, qf, nu, ny, nb):
    nw = Gf.shape[0]
    rows = np.zeros((nw, ny, ny, nu, ny, nb), dtype=complex)
    for k in range(ny):
        rows[:, :, k, :, k, :] = Gf[:, :, :, None] * qf[:, None, None, :]
    return rows.reshape(nw, ny, ny, nu * ny * nb)


def _column_realisations(plant_tf, Gs_entry, L, R):
    """Per plant input j, a (A, B, C) realisation of the scaled column ``Gs[:, j]`` (entrywise when possible)."""
    nu = Gs_entry.ninputs
    A, B, C = (np.asarray(m, dtype=float) for m in (Gs_entry.A, Gs_entry.B, Gs_entry.C))
    cols = []
    for j in range(nu):
        if isinstance(plant_tf, control.TransferFunction):
            # entrywise blocks are block-diagonal; the states of column j are those driven by input j
            idx = np.flatnonzero(np.any(B[:, [j]] != 0, axis=1))
            # a block belongs to one column: include all states of blocks touched by input j
            touched = np.zeros(A.shape[0], bool)
            touched[idx] = True
            blk = _blocks(A)
            for bl in blk:
                if touched[bl].any():
                    touched[bl] = True
            idx = np.flatnonzero(touched)
        else:
            idx = np.arange(A.shape[0])
        cols.append((A[np.ix_(idx, idx)], B[idx, j], C[:, idx]))
    return cols


def _blocks(A):
    """Index groups of the connected components of the sparsity graph of A (its diagonal blocks)."""
    n = A.shape[0]
    if n == 0:
        return []
    g = sp.csr_matrix((np.abs(A) + np.abs(A.T)) > 0)
    ncomp, lab = sp.csgraph.connected_components(g, directed=False)
    return [np.flatnonzero(lab == c) for c in range(ncomp)]


def affine_maps(Gs_cols, Gs, basis: QBasis, t, omega, h) -> AffineMaps:
    """Build :class:`AffineMaps` for the scaled plant (its column realisations) on time grid *t*, frequencies *omega*."""
    nb = basis.nb
    a, b, c, d = basis.realisation()
    nq = a.shape[0]
    ny = Gs.noutputs
    nu = Gs.ninputs
    sigma = np.zeros((t.size, ny, nu, nb))
    for j, (Ag, Bg, Cg) in enumerate(Gs_cols):
        ng = Ag.shape[0]
        # one augmented system per column: states [x_q (nq); x_G copy for each basis function l (nb * ng)]
        n = nq + nb * ng
        Aa = np.zeros((n, n))
        Ba = np.zeros((n, 1))
        Aa[:nq, :nq] = a
        Ba[:nq, 0] = b
        for l in range(nb):
            sl = slice(nq + l * ng, nq + (l + 1) * ng)
            Aa[sl, sl] = Ag
            Aa[sl, :nq] = np.outer(Bg, c[l])        # G driven by q_l's output c_l x_q + d_l r
            Ba[sl, 0] = Bg * d[l]
        X = step_states(Aa, Ba, t.size, h)[:, :, 0]   # (n_t, n)
        for l in range(nb):
            sl = slice(nq + l * ng, nq + (l + 1) * ng)
            sigma[:, :, j, l] = X[:, sl] @ Cg.T
        # a direct feedthrough of G (rare for process models) adds D_ij s_l(t)
    Dg = np.asarray(Gs.D, dtype=float)
    s = basis.step(t)
    if np.any(Dg):
        sigma += Dg[None, :, :, None] * s[:, None, None, :]
    Gf = freqresp(Gs, omega)
    return AffineMaps(t=t, omega=omega, basis=basis, n_u=nu, n_y=ny, s=s, sigma=sigma, Gf=Gf, qf=basis.freq(omega))


def _bidiag_sqrt(n, h):
    """Upper-bidiagonal F with ``F^T F = M`` (FOH matrix), as (diag, superdiag)."""
    dg, od = foh_matrix(n, h)
    ab = np.zeros((2, n))
    ab[0, 1:] = od
    ab[1] = dg
    cb = scipy.linalg.cholesky_banded(ab, lower=False)
    return cb[1], cb[0, 1:]


def _apply_F(fd, fu, V):
    out = fd[:, None] * V
    out[:-1] += fu[:, None] * V[1:]
    return out


@dataclass(eq=False)
class QParamResult:
    """Result of :func:`qparam_design`.  Numbers refer to the scaled loop when a scaling was given (:attr:`units`).

    Attributes
    ----------
    controller : control.StateSpace
        K0 in the units of the plant as passed (unscaled: ``K = R Ks L``), realised as ``Q (I - G Q)^-1`` with the
        minimal plant realisation and Q's states shared per reference (then ``control.minreal``).
    controller_scaled : control.StateSpace
        ``Ks``, the controller of the scaled loop.
    Q : control.StateSpace
        The Youla parameter of the scaled loop (``K S`` from reference to scaled input).
    x : ndarray
        Coefficients ``x[j, k, l]`` (shape ``(n_u, n_y, nb)``).
    order : int
        The order as the paper counts it: every Q element with its own ``nb - 1`` states plus the entrywise plant
        realisation (72 for Table 1 and eq. 19).
    order_minimal : int
        States of :attr:`controller` after minimal realisation.
    ise : float
        FOH ISE on the design time grid (coupling weighted), from the affine maps.
    u_peak : float
        ``max |u(t)|`` on the design grid; ``u_peak_fine`` on the grid ``refine_factor`` times finer.
    rs_index : float or None
        ``max sigma_max(T) |l|`` on the dense grid (``rs_index_design``: on the design frequencies).
    t, y, u, e : ndarray
        Design-grid set-point step responses ``(n_t, n_channels, n_references)``.
    check : CheckResult
        :func:`design.check`-style report of K0 on the plant (closed-loop poles, argument check, finer grid).
    grids : DesignGrids
        The grids and basis range used (from the plant or a preset); :func:`design.reduce_pi` takes its defaults
        from them when given this result.
    dt : float or None
        Sample time of a sampled plant (designed on its continuous-time equivalent), else None.
    status, solver, method, n_solves, n_cuts, solve_time, time : diagnostics of the optimisation.
    """

    controller: control.StateSpace
    controller_scaled: control.StateSpace
    Q: control.StateSpace
    x: np.ndarray
    basis: QBasis
    order: int
    order_minimal: int
    ise: float
    u_peak: float
    u_peak_fine: float
    rs_index: float | None
    rs_index_design: float | None
    omega_rs: float | None
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    e: np.ndarray
    freq_grid: np.ndarray
    check: CheckResult
    units: str
    u_max: float
    margin: float
    status: str
    solver: str
    method: str
    n_solves: int
    n_cuts: int
    solve_time: float
    time: float
    scaling: tuple
    history: list = field(default_factory=list)
    grids: DesignGrids | None = None
    dt: float | None = None

    @property
    def stable(self) -> bool:
        return bool(self.check.stable)

    def as_dict(self) -> dict:
        return {
            "units": self.units, "basis": self.basis.describe(), "order": self.order,
            "order_minimal": self.order_minimal, "ise": self.ise, "ise_check_trapezoid": self.check.ise,
            "u_peak": self.u_peak, "u_peak_fine": self.u_peak_fine, "u_max": self.u_max,
            "rs_index": self.rs_index, "rs_index_design": self.rs_index_design, "omega_rs": self.omega_rs,
            "margin": self.margin, "stable": self.stable, "spectral_abscissa": self.check.spectral_abscissa,
            "n_unstable_nyquist": self.check.n_unstable_nyquist, "status": self.status, "solver": self.solver,
            "method": self.method, "n_solves": self.n_solves, "n_cuts": self.n_cuts,
            "n_design_frequencies": int(self.freq_grid.size), "solve_time": self.solve_time, "time": self.time,
            "x": self.x.tolist(),
            "grids": None if self.grids is None else self.grids.as_dict(),
            "plant_dt": self.dt,
            "check_notes": list(self.check.notes),
            "solver_notes": self.solver_notes,
        }

    def summary(self) -> str:
        rs = "n/a (no weight)" if self.rs_index is None else (
            f"{self.rs_index:.4g} on the dense grid at {self.omega_rs:.3g} rad/s "
            f"({self.rs_index_design:.4g} on the {self.freq_grid.size} design frequencies)")
        return "\n".join([
            f"Q-parametrisation design ({self.units})",
            f"  basis {self.basis.describe()}; {self.x.size} coefficients",
            f"  K0 order {self.order} (paper's count), {self.order_minimal} after minimal realisation",
            f"  {self.method} with {self.solver}: status {self.status}, {self.n_solves} solves, {self.n_cuts} cuts, "
            f"{self.solve_time:.2f} s solver, {self.time:.2f} s total",
            f"  ISE (FOH, coupling weighted) = {self.ise:.5g}; trapezoid on the check grid = {self.check.ise:.5g}",
            f"  peak |u| = {self.u_peak:.4g} on the design grid, {self.u_peak_fine:.4g} on the finer grid "
            f"(bound {self.u_max:g})",
            f"  robust stability max sigma(T)|l| = {rs}",
            f"  closed loop stable: {self.stable} (max Re pole {self.check.spectral_abscissa:.3g} rad/s, "
            f"argument check {self.check.n_unstable_nyquist} RHP poles)",
        ] + ([] if self.dt is None else [f"  sampled plant (dt = {self.dt:g} s): designed on its continuous-time "
                                         f"equivalent (inverse zero-order hold)"])
          + ([] if self.grids is None else [f"  {self.grids.describe()}"])
          + [f"  note: {n}" for n in self.solver_notes]
          + [f"  note: {n}" for n in self.check.notes])

    @property
    def solver_notes(self) -> list:
        """Numerical trouble of the solver that a later formulation recovered from (never silent)."""
        failed = [h for h in self.history if "formulation" in h]
        if not failed:
            return []
        forms = sorted({h["formulation"] for h in failed})
        n_failed = len({h["solve"] for h in failed})
        return [f"{n_failed} of {self.n_solves} solves failed numerically with {self.solver} in the "
                f"{' / '.join(forms)} formulation(s) and were re-solved with another formulation (second-order-"
                f"cone objective, or without chordal decomposition); history has the solver statuses"]

    def to_dataframe(self) -> pd.DataFrame:
        """Design-grid step responses, one row per sample."""
        return steps_dataframe(self.t, self.y, self.u)

    def plot(self, ax=None, *, others=(), **kw):
        """Paper Fig. 7 style: set-point step responses of K0 (and of *others*: CheckResult/PIResult) on one grid."""
        curves = [(self.t, self.y, self.u, "K0 (ocp)")]
        for o in others:
            c = getattr(o, "check", o)
            curves.append((c.t, c.y, c.u, c.name))
        kw.setdefault("units", loop_units(self.units))
        return plot_steps(curves, ax=ax, **kw)


def _violation_peaks(ratio, badw, flat_rtol=1e-6):
    """Indices of the local maxima of *ratio* among the violating indices *badw*, one per flat stretch.

    A local maximum is ``ratio[m] >= both neighbours``.  Where the ratio is flat to *flat_rtol* over a stretch of
    the grid (e.g. ``sigma_max(T)|l|`` far above the plant's band of a biproper plant, where ``T -> D Q(inf)`` is
    constant), round-off makes nearly every point of the stretch such a "maximum"; these give identical
    constraints, and a hundred copies of one ``sigma_max`` cone make the interior-point KKT system singular
    (CLARABEL ``NumericalError`` on a reduced 3x3 evaporator model).  So consecutive maxima joined by a stretch
    flat to *flat_rtol* count once (the largest; the first of equal ones).  Distinct peaks, separated by a dip
    larger than *flat_rtol*, are all kept, as before.
    """
    ratio = np.asarray(ratio, dtype=float)
    n = ratio.size
    loc = [int(m) for m in badw if (m == 0 or ratio[m] >= ratio[m - 1]) and
           (m == n - 1 or ratio[m] >= ratio[m + 1])]
    out = []
    for m in loc:
        if out:
            prev = out[-1]
            seg = ratio[prev:m + 1]
            top = max(ratio[prev], ratio[m])
            if np.min(seg) >= top * (1.0 - flat_rtol):
                if ratio[m] > ratio[prev]:
                    out[-1] = m
                continue
        out.append(m)
    return out


def _no_chordal_options(solver, solver_opts, rs_cons):
    """*solver_opts* with CLARABEL's chordal decomposition switched off, or None where that is no other option.

    ``sigma_max(E) <= 1`` reaches the solver as the PSD cone ``[[I, E], [E^T, I]]`` (``4 n_y`` square), whose
    identity blocks are structurally sparse, so Clarabel splits every cone into two overlapping cliques (78 cones
    -> 156 plus coupling variables on the reduced 3x3 evaporator model).  With the many directions the ISE does
    not see (up to 93 of 144 eigenvalues of the Hessian below 1e-6 of the largest: near-identical basis functions
    on a time grid that does not resolve them, weak plant directions) the decomposed KKT system failed at the
    first iteration (``NumericalError`` at step 0) in both objective formulations, while the undecomposed cones
    (small and dense: nothing to gain from the decomposition) solve.  None when the user set the option, for
    another solver or without sigma_max cones.
    """
    if solver != "CLARABEL" or not rs_cons or "chordal_decomposition_enable" in solver_opts:
        return None
    return {**solver_opts, "chordal_decomposition_enable": False}


def _solve(problem, solver, solver_opts):
    import cvxpy as cp

    import warnings

    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            problem.solve(solver=solver, **solver_opts)
    except cp.error.SolverError as exc:
        return f"solver_error: {exc}"
    return problem.status


def qparam_design(plant, *, weight=None, basis=None, time_grid=None, freq_grid=None, u_max=2.0,
                  coupling_weight=0.5, solver=None, scaling=None, method="sdp", margin=0.02,
                  integral_action=False, ridge=1e-6, dense_omega=None, refine_factor=10, max_rounds=40,
                  max_cut_iterations=60, solver_options=None, preset=None) -> QParamResult:
    """Best controller under ISE, actuator and robust-stability specifications (finite-dimensional Youla design).

    Parameters
    ----------
    plant : control.TransferFunction or control.StateSpace
        *Stable* plant (n_y x n_u; SISO or MIMO), continuous time, or sampled (then replaced by its exact
        continuous-time equivalent, the inverse of the zero-order hold, with every frequency below ``pi / dt``).
        In physical units when *scaling* is given.
    weight : None, SISO python-control model, FrequencyResponseData or (omega, magnitude)
        Output-multiplicative uncertainty bound ``l_Delta`` (e.g. :func:`sysid.delay_weight`); None: no
        robust-stability constraint.
    basis : None, QBasis or dict
        The Youla basis (``docs/method.md`` §12.1); the values a dict leaves out come from the grids (*preset*):
        from the plant, poles log-spaced on ``[w_lo, 10 w_hi]`` with ``nb = 16`` and ``eps = 1e-3 w_lo``
        (``[w_lo, w_hi]``: the band of the plant's poles, dead time and weight crossover, see
        :func:`design.design_grids`); Table 1: ``w`` on [1e-6, 0.1] rad/s, ``eps = 1e-9``.
    time_grid : array, optional
        Uniform grid from 0 for the unit set-point steps.  Default from the plant: ``10 (1/w_lo + theta)`` s with a
        step of ``1 / (5 w_hi)`` (201 to 4001 points); Table 1: 0..30000 s on 3001 points.
    freq_grid : array, optional
        Design frequencies for robust stability.  Default from the plant: ``[w_lo / 10, 10 w_hi]``, 15 points per
        decade (50 to 200); Table 1: 50 log-spaced on [1e-4, 0.1] rad/s.
    u_max : float
        Bound on ``|u_j(t)|`` for every unit set-point step, on every sample (scaled units with a scaling).
    coupling_weight : float
        Weight ``c_ik`` (i != k) of the coupling errors in the ISE (paper section 4.4: 1/2 of set-point tracking).
    solver : str, optional
        cvxpy solver (default CLARABEL).
    scaling : (L, R) or None
        Eq. (18): the specifications hold on ``Gs = L G R``; :attr:`QParamResult.controller` is returned unscaled.
    method : {"sdp", "cuts"}
        Robust stability as exact ``sigma_max`` constraints, or the paper's sequence of QPs with cutting planes.
    margin : float
        Design for ``sigma_max(T) |l| <= 1 - margin``.
    integral_action : bool
        Add ``Q(0) = G(0)^-1`` (``S(0) = 0``, exact offset-free tracking); may make the specifications infeasible.
    ridge : float
        Relative Tikhonov term on the column-scaled coefficients (see the module notes).
    dense_omega : array, optional
        Dense grid of the robust-stability check after each solve.  Default from the plant:
        ``[w_lo / 1000, 1000 w_hi]``, 250 points per decade (2000 to 4000); Table 1: 2000 points on [1e-6, 10]
        rad/s.  Where the largest ``sigma_max(T)|l|`` falls on an end of it, it is extended there (2 decades at a
        time, up to 3 times); the check of K0 says so if the largest value stays at an end.
    refine_factor : int
        The actuator bound is re-checked on a grid this many times finer; violating instants are added.
    max_rounds : int
        Rounds of adding dense-grid frequencies / fine-grid instants that violate the specifications.
    solver_options : dict, optional
        Passed to ``cvxpy.Problem.solve``.
    preset : None, "plant", "paper" or design.DesignGrids
        Where the defaults of *time_grid*, *freq_grid*, *dense_omega* and *basis* come from: the plant's time
        scales (None or "plant", :func:`design.design_grids`), the column study's Table 1 ("paper",
        :data:`design.PAPER_TABLE1`), or given grids.  The grids used are in :attr:`QParamResult.grids`.

    Returns
    -------
    QParamResult

    Raises
    ------
    ValueError
        Unstable plant (this form of the Q-parametrisation needs a stable plant), a scaling that does not match the
        plant's dimensions, a sampled plant without a continuous-time equivalent, bad grids or options.
    SolverError
        Infeasible specifications (the message names the constraint group and the solver status) or a failed solve.

    References
    ----------
    Paper sections 2.2-2.4, Table 1; Zhou, Doyle & Glover (1996) §12.1; Boyd & Barratt (1991) ch. 7, 15;
    Kelley (1960) cutting planes; ``docs/method.md`` §12.
    """
    from ._lti import unwrap_result

    plant = unwrap_result("plant", plant)
    import cvxpy as cp

    t_start = time.perf_counter()
    explicit = any(v is not None for v in (basis, time_grid, freq_grid, dense_omega))
    G, dt = check_plant("plant", plant)
    poles = np.linalg.eigvals(np.asarray(G.A, dtype=float)) if G.nstates else np.zeros(0)
    if poles.size and poles.real.max() >= 0:
        bad = poles[poles.real >= 0]
        raise ValueError("qparam_design needs a stable plant: the Q-parametrisation in the form K = Q (I - G Q)^-1 "
                         f"is complete only for stable G, but the plant has {bad.size} pole(s) with Re >= 0, e.g. "
                         f"{bad[0]:.4g}; use a coprime-factor (observer-based) Youla parametrisation instead")
    ny, nu = G.noutputs, G.ninputs
    L, R = check_scaling(scaling, ny, nu)
    W = as_weight(weight)
    grids = resolve_grids(preset, plant, W)
    omega_limit = grids.omega_limit if dt is None else np.pi / dt
    bas = _as_basis(basis, grids)
    u_max = check_positive("u_max", u_max)
    cw = check_nonnegative("coupling_weight", coupling_weight)
    margin = check_nonnegative("margin", margin)
    if margin >= 1:
        raise ValueError(f"margin must be < 1, got {margin}")
    ridge = check_nonnegative("ridge", ridge)
    method = check_choice("method", method, {"sdp", "cuts"})
    refine_factor = check_int("refine_factor", refine_factor, minimum=1)
    max_rounds = check_int("max_rounds", max_rounds, minimum=1)
    solver = solver or "CLARABEL"
    if solver not in cp.installed_solvers():
        raise ValueError(f"solver must be one of {cp.installed_solvers()}, got {solver!r}")
    solver_opts = dict(solver_options or {})
    if time_grid is None:
        time_grid = grids.time_grid()
    t, h = check_time_grid(time_grid)
    omega_d = grids.freq_grid() if freq_grid is None else check_omega("freq_grid", freq_grid, None)
    dense = grids.dense_omega() if dense_omega is None else check_omega("dense_omega", dense_omega, None)
    units = "as given" if scaling is None else "scaled loop Gs = L G R (eq. 18); controller returned unscaled"

    # ---- plant realisations (scaled) ------------------------------------------------------------------------
    # entrywise realisation of a continuous transfer matrix (the paper's count of states); a sampled plant was
    # replaced by its continuous-time equivalent G
    plant_c = plant if dt is None else G
    G_entry = entrywise_statespace(plant_c) if isinstance(plant_c, control.TransferFunction) else G
    Gs_entry = scale_plant(G_entry, L, R)
    Gs_min = scale_plant(G, L, R)
    cols = _column_realisations(plant_c, Gs_entry, L, R)

    # ---- affine maps ----------------------------------------------------------------------------------------
    maps = affine_maps(cols, Gs_min, bas, t, omega_d, h)
    nx = maps.n_x
    c = coupling_matrix(ny, cw)
    fd, fu = _bidiag_sqrt(t.size, h)
    Yr = maps.y_rows()                       # (nt, ny, ny, nx)
    blocks, rhs = [], []
    for i in range(ny):
        for k in range(ny):
            if c[i, k] == 0:
                continue
            wgt = np.sqrt(c[i, k])
            blocks.append(wgt * _apply_F(fd, fu, Yr[:, i, k, :]))
            rhs.append(wgt * _apply_F(fd, fu, np.full((t.size, 1), float(i == k)))[:, 0])
    P = np.vstack(blocks)
    a_vec = np.concatenate(rhs)
    colnorm = np.linalg.norm(P, axis=0)
    colnorm[colnorm == 0] = 1.0
    Dsc = 1.0 / colnorm                      # x = Dsc * z
    Qr, Rr = np.linalg.qr(np.column_stack([P * Dsc[None, :], a_vec]), mode="reduced")
    R11, r1 = Rr[:nx, :nx], Rr[:nx, nx]
    sv = np.linalg.svd(R11, compute_uv=False)
    rho = ridge * sv[0]
    # actuator bound: candidate rows on the grid refine_factor times finer (it contains the design grid; the
    # analytic basis step responses give u exactly there).  Solved by an active set: a working set of rows, and
    # every row that the solution violates is added, until no row of the full grid is violated -- the solution
    # is then optimal for the problem with all rows (the others are inactive).
    t_fine = np.linspace(0.0, t[-1], (t.size - 1) * refine_factor + 1)
    Ufine = maps.u_rows(bas.step(t_fine)) * Dsc[None, None, None, :]      # (nt_f, nu, ny, nx)
    nt_f = t_fine.size
    Upool = Ufine.reshape(-1, nx)
    start = np.zeros(nt_f, bool)
    start[::refine_factor * 10] = True
    start[:refine_factor * 20:refine_factor] = True
    active = np.flatnonzero(np.repeat(start, nu * ny))

    z = cp.Variable(nx)
    # quadratic form (not sum_squares): Clarabel's KKT system stays solvable at cond(R11) ~ 1e14 (measured)
    H = R11.T @ R11 + rho ** 2 * np.eye(nx)
    H = 0.5 * (H + H.T)
    objective = cp.quad_form(z, cp.psd_wrap(H)) - 2 * (R11.T @ r1) @ z
    # the same objective up to the constant r1^T r1, as a second-order cone (fallback formulation)
    objective_soc = cp.sum_squares(R11 @ z - r1) + rho ** 2 * cp.sum_squares(z) - float(r1 @ r1)
    groups = {}

    groups["actuator |u| <= u_max"] = []     # filled from the active set at each solve

    if integral_action:
        G0 = freqresp(Gs_min, np.array([0.0]))[0]
        if np.linalg.cond(G0) > 1e12:
            raise ValueError("integral_action needs an invertible plant gain G(0)")
        Q0 = np.linalg.inv(G0)               # Q(0) = G(0)^-1  <=>  S(0) = 0
        q0 = bas.freq(np.array([0.0]))[0].real
        A0 = np.zeros((nu * ny, nx))
        for j in range(nu):
            for k in range(ny):
                A0[j * ny + k, (j * ny + k) * bas.nb:(j * ny + k + 1) * bas.nb] = q0
        groups["integral action Q(0) = G(0)^-1"] = [(A0 * Dsc[None, :]) @ z == Q0.ravel()]

    omega_set = omega_d.copy()

    def rs_bound(w):
        return (1.0 - margin) / np.maximum(W(w), 1e-300)

    def t_real(w):
        Tr = _t_rows(freqresp(Gs_min, w), bas.freq(w), nu, ny, bas.nb) * Dsc[None, None, None, :]
        return Tr

    rs_cons = []
    sticky = {"no_chordal": False}           # the formulation without chordal decomposition was needed
    cuts = []                                # (row vector, bound)
    n_solves = 0
    solve_time = 0.0
    status = "not solved"
    history = []

    def build_rs_sdp(ws):
        # real embedding E = [[Re T, -Im T], [Im T, Re T]] (sigma_max(E) = sigma_max(T)), one affine 2n x 2n
        # expression per frequency built from a single matrix product (fast to compile)
        Tr = t_real(ws)                                   # (n_w, ny, ny, nx) complex
        bnd = rs_bound(ws)
        Em = np.zeros((ws.size, 2 * ny, 2 * ny, nx))
        Em[:, :ny, :ny] = Tr.real
        Em[:, :ny, ny:] = -Tr.imag
        Em[:, ny:, :ny] = Tr.imag
        Em[:, ny:, ny:] = Tr.real
        if ny == 1:
            # SISO: sigma_max(T) = |T|, an exact second-order cone (the 2x2 embedding has a repeated
            # singular value, which interior-point SDP solvers handle badly)
            Tn = Tr[:, 0, 0, :] / bnd[:, None]
            ri = np.stack([Tn.real, Tn.imag], axis=1)     # (n_w, 2, nx)
            return [cp.norm(ri[m] @ z, 2) <= 1.0 for m in range(ws.size)]
        Em /= bnd[:, None, None, None]                    # normalised: sigma_max(E / c_m) <= 1
        big = Em.reshape(ws.size * 4 * ny * ny, nx) @ z
        cons = []
        n2 = 4 * ny * ny
        for m in range(ws.size):
            E = cp.reshape(big[m * n2:(m + 1) * n2], (2 * ny, 2 * ny), order="C")
            cons.append(cp.sigma_max(E) <= 1.0)
        return cons

    def solve_once():
        nonlocal n_solves, solve_time, status
        Ux = sp.csr_matrix(Upool[active])   # only the nb coefficients of Q_jk enter u_jk: sparse rows
        groups["actuator |u| <= u_max"] = [Ux @ z <= u_max, -(Ux @ z) <= u_max]
        cons = [con for g in groups.values() for con in g]
        cons += rs_cons
        if cuts:
            Cm = np.vstack([cr for cr, _ in cuts])
            cb = np.array([b for _, b in cuts])
            cons.append(Cm @ z <= cb)
        t0 = time.perf_counter()
        # formulations tried in turn when the interior-point solver hits a numerical error (cond(H) up to
        # 1/ridge^2): the quadratic form, then the second-order-cone epigraph of the same objective, then (CLARABEL
        # with MIMO sigma_max cones) the quadratic form without Clarabel's chordal decomposition (see
        # _no_chordal_options); once that was needed it is tried first in the later solves of this design
        forms = [("quad_form", objective, solver_opts), ("soc", objective_soc, solver_opts)]
        nc_opts = _no_chordal_options(solver, solver_opts, rs_cons) if W is not None and ny > 1 else None
        if nc_opts is not None:
            nc = ("quad_form without chordal decomposition", objective, nc_opts)
            forms = [nc] + forms if sticky["no_chordal"] else forms + [nc]
        for form, obj, opts in forms:
            prob = cp.Problem(cp.Minimize(obj), cons)
            st = _solve(prob, solver, opts)
            if not st.startswith("solver_error"):
                if opts is nc_opts:
                    sticky["no_chordal"] = True
                break
            history.append({"solve": n_solves, "formulation": form, "status": st})
        solve_time += time.perf_counter() - t0
        stats = prob.solver_stats
        history.append({"solve": n_solves, "status": st, "wall": time.perf_counter() - t0,
                        "solver_time": None if stats is None else stats.solve_time,
                        "iterations": None if stats is None else stats.num_iters})
        n_solves += 1
        status = st
        return prob, st

    def infeasible(st):
        group_names = list(groups)
        culprit = []
        if W is not None:
            group_names.append("robust stability")
        # find which constraint groups conflict: drop one group at a time
        for g in list(groups) + (["robust stability"] if W is not None else []):
            cons = [con for gg, lst in groups.items() if gg != g for con in lst]
            if g != "robust stability":
                cons += rs_cons
            pr = cp.Problem(cp.Minimize(0), cons)
            st2 = _solve(pr, solver, solver_opts)
            if st2 in ("optimal", "optimal_inaccurate"):
                culprit.append(g)
        names = ", ".join(culprit) if culprit else "the combination of " + ", ".join(group_names)
        raise SolverError(f"qparam_design: the specifications are infeasible (solver {solver} status {st!r}); "
                          f"removing any one of these constraint groups makes them feasible: {names}")

    def x_of(zv):
        return Dsc * zv

    if W is not None and method == "sdp":
        rs_cons = build_rs_sdp(omega_set)
    zv = None
    converged = False
    n_extensions = 0                         # of the dense grid (2 decades each), over the whole design
    for rnd in range(max_rounds):
        # inner loop: cutting planes for robust stability (method "cuts") or one exact solve ("sdp")
        for it in range(max_cut_iterations if (W is not None and method == "cuts") else 1):
            prob, st = solve_once()
            if st in ("infeasible", "infeasible_inaccurate"):
                infeasible(st)
            if st not in ("optimal", "optimal_inaccurate") or z.value is None:
                raise SolverError(f"qparam_design: solver {solver} returned status {st!r}")
            zv = np.asarray(z.value, dtype=float).copy()
            if W is None or method == "sdp":
                break
            Tr = t_real(omega_set)
            bnd = rs_bound(omega_set)
            Tv = Tr @ zv                                  # (n_w, ny, ny) complex
            Usv, ssv, Vh = np.linalg.svd(Tv)
            viol = np.flatnonzero(ssv[:, 0] > bnd * (1 + 1e-6))
            history.append({"round": rnd, "iteration": it, "max_rs_ratio": float(np.max(ssv[:, 0] / bnd)),
                            "n_violations": int(viol.size), "objective": float(prob.value)})
            if viol.size == 0:
                break
            for m in viol:
                u1 = Usv[m, :, 0]
                v1 = Vh[m, 0, :].conj()
                row = np.einsum("i,ikx,k->x", u1.conj(), Tr[m], v1).real
                cuts.append((row, bnd[m]))
        else:
            raise SolverError(f"qparam_design: the cutting-plane sequence did not converge in "
                              f"{max_cut_iterations} QPs (last status {status!r})")
        changed = False
        # actuator bound between the samples: the analytic basis gives u exactly on a finer grid
        uf = (Upool @ zv).reshape(nt_f, nu * ny)
        over = np.abs(uf) > u_max * (1 + 1e-6)
        if over.any():
            # per channel: the local maxima of |u| above the bound (and their neighbours) join the working set
            au = np.abs(uf)
            pk = over.copy()
            pk[1:] &= au[1:] >= au[:-1]
            pk[:-1] &= au[:-1] >= au[1:]
            n_idx, ch = np.nonzero(pk)
            new = []
            for dn in (-1, 0, 1):
                nn = np.clip(n_idx + dn, 0, nt_f - 1)
                new.append(nn * (nu * ny) + ch)
            active = np.union1d(active, np.concatenate(new))
            changed = True
        # robust stability on the dense grid (extended where its largest value falls on an end of it)
        if W is not None:
            Td = t_real(dense) @ zv
            ratio = sigma_max(Td) * W(dense) / (1.0 - margin)
            while n_extensions < 3:
                kmax = int(np.argmax(ratio))
                if 0 < kmax < dense.size - 1:
                    break
                dense, n_new = extend_grid(dense, "low" if kmax == 0 else "high", limit=omega_limit)
                if n_new == 0:
                    break
                n_extensions += 1
                Td = t_real(dense) @ zv
                ratio = sigma_max(Td) * W(dense) / (1.0 - margin)
            badw = np.flatnonzero(ratio > 1 + 1e-3)
            if badw.size:
                # add the local maxima of the violation (one per numerically flat stretch, see _violation_peaks)
                loc = _violation_peaks(ratio, badw)
                new_w = np.setdiff1d(dense[loc], omega_set)
                if new_w.size:
                    omega_set = np.sort(np.concatenate([omega_set, new_w]))
                    if method == "sdp":
                        rs_cons = rs_cons + build_rs_sdp(new_w)
                    changed = True
        history.append({"round": rnd, "u_peak_fine": float(np.max(np.abs(uf))), "n_active_u": int(active.size),
                        "n_design_frequencies": int(omega_set.size)})
        if not changed:
            converged = True
            break
    if not converged:
        status = f"{status}; NOT converged in max_rounds = {max_rounds} (see u_peak_fine and rs_index)"
        import warnings
        warnings.warn(f"qparam_design: the constraint refinement did not converge in {max_rounds} rounds; the "
                      "reported u_peak_fine / rs_index show how far the result is from the specifications",
                      RuntimeWarning, stacklevel=2)

    x = x_of(zv)
    X = x.reshape(nu, ny, bas.nb)
    u_d = maps.u(x)
    y_d = maps.y(x)
    e_d = np.eye(ny)[None] - y_d
    ise = 0.0
    for i in range(ny):
        for k in range(ny):
            dg, od = foh_matrix(t.size, h)
            ev = e_d[:, i, k]
            ise += c[i, k] * float(np.sum(dg * ev * ev) + 2 * np.sum(od * ev[:-1] * ev[1:]))
    u_peak = float(np.max(np.abs(u_d)))
    u_peak_fine = float(np.max(np.abs(Upool @ zv)))

    # ---- realisations of Q and K0 ---------------------------------------------------------------------------
    Qss = _q_statespace(X, bas)
    Ks = _k0_statespace(Qss, Gs_min)
    try:
        Ks_min = control.minreal(Ks, tol=1e-9, verbose=False)
        # keep the reduction only if it leaves the frequency response intact
        wt = np.geomspace(dense[0] / 100, dense[-1], 200)
        err = np.max(np.abs(freqresp(Ks_min, wt) - freqresp(Ks, wt))) / max(np.max(np.abs(freqresp(Ks, wt))), 1e-300)
        if not (err < 1e-6):
            Ks_min = Ks
    except Exception:  # pragma: no cover - slycot failure: keep the structured realisation
        Ks_min = Ks
    order_paper = nu * ny * bas.n_dynamic + Gs_entry.nstates
    K = unscale_controller(Ks_min, L, R)
    K = control.ss(K.A, K.B, K.C, K.D, inputs=[f"e_{o}" for o in G.output_labels], outputs=list(G.input_labels),
                   name="K0")
    Ks_named = control.ss(Ks_min.A, Ks_min.B, Ks_min.C, Ks_min.D, name="K0_scaled")
    chk = evaluate_loop(Gs_min, Ks_min, weight=W, t=t_fine, omega=dense, coupling_weight=cw, name="K0",
                        units=units, delay_margin=True, omega_limit=omega_limit)
    dense = chk.omega                        # extended by the check if the largest sigma(T)|l| was at an end
    if W is not None:
        Td = t_real(dense) @ zv
        v = sigma_max(Td) * W(dense)
        km = int(np.argmax(v))
        rs, wrs = float(v[km]), float(dense[km])
        Tdes = t_real(omega_set) @ zv
        rs_des = float(np.max(sigma_max(Tdes) * W(omega_set)))
    else:
        rs = wrs = rs_des = None
    return QParamResult(controller=K, controller_scaled=Ks_named, Q=Qss, x=X, basis=bas, order=order_paper,
                        order_minimal=int(Ks_min.nstates), ise=float(ise), u_peak=u_peak, u_peak_fine=u_peak_fine,
                        rs_index=rs, rs_index_design=rs_des, omega_rs=wrs, t=t, y=y_d, u=u_d, e=e_d,
                        freq_grid=omega_set, check=chk, units=units, u_max=u_max, margin=margin, status=status,
                        solver=solver, method=method, n_solves=n_solves, n_cuts=len(cuts), solve_time=solve_time,
                        time=time.perf_counter() - t_start,
                        scaling=None if scaling is None else (L, R), history=history,
                        grids=_grids_used(grids, t, omega_d, dense, bas, explicit), dt=dt)


def _grids_used(grids: DesignGrids, t, omega_d, dense, bas: QBasis, explicit: bool) -> DesignGrids:
    """*grids* with the values actually used (explicit arguments, extended dense grid), for reports and the PI."""
    t_final, n_t = float(t[-1]), int(t.size)
    same_t = np.allclose(t, np.linspace(0.0, t_final, n_t), rtol=0, atol=1e-9 * max(t_final, 1.0))
    changes = {"w_min": bas.w_min, "w_max": bas.w_max, "eps": bas.eps, "nb": bas.nb,
               "omega": (float(omega_d[0]), float(omega_d[-1]), int(omega_d.size)),
               "dense": (float(dense[0]), float(dense[-1]), int(dense.size))}
    if same_t:
        changes.update(t_final=t_final, n_t=n_t)
    out = grids.replace(**changes)
    if explicit and not out.same_as(grids):
        out = dataclasses.replace(out, notes=out.notes + ("some values given explicitly",))
    return out


def _q_statespace(X, bas: QBasis) -> control.StateSpace:
    """Q with the basis states shared per Q input k (n_y * (nb - 1) states)."""
    nu, ny, nb = X.shape
    a, b, c, d = bas.realisation()
    nq = a.shape[0]
    A = np.kron(np.eye(ny), a)
    B = np.kron(np.eye(ny), b[:, None])
    C = np.zeros((nu, ny * nq))
    D = np.zeros((nu, ny))
    for j in range(nu):
        for k in range(ny):
            C[j, k * nq:(k + 1) * nq] = X[j, k] @ c
            D[j, k] = X[j, k] @ d
    return control.ss(A, B, C, D, name="Q")


def _k0_statespace(Qss, G) -> control.StateSpace:
    """``K0 = Q (I - G Q)^-1`` as the internal-model loop ``u = Q (e + G u)``; states ``[x_G; x_Q]``."""
    Aq, Bq, Cq, Dq = (np.asarray(m, dtype=float) for m in (Qss.A, Qss.B, Qss.C, Qss.D))
    Ag, Bg, Cg, Dg = (np.asarray(m, dtype=float) for m in (G.A, G.B, G.C, G.D))
    nu = Cq.shape[0]
    W = np.eye(nu) - Dq @ Dg
    F = np.linalg.inv(W)
    # u = F (Cq xq + Dq Cg xg + Dq e);   w = e + Cg xg + Dg u
    Cu = F @ np.hstack([Dq @ Cg, Cq])
    Du = F @ Dq
    ng = Ag.shape[0]
    nq = Aq.shape[0]
    Cw = np.hstack([Cg, np.zeros((Cg.shape[0], nq))]) + Dg @ Cu
    Dw = np.eye(Cg.shape[0]) + Dg @ Du
    # x_G' = Ag xg + Bg u ; x_Q' = Aq xq + Bq w
    A = np.zeros((ng + nq, ng + nq))
    A[:ng, :ng] = Ag
    A[ng:, ng:] = Aq
    A[:ng] += Bg @ Cu
    A[ng:] += Bq @ Cw
    B = np.vstack([Bg @ Du, Bq @ Dw])
    return control.ss(A, B, Cu, Du)
