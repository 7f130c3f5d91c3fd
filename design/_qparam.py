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
design grid until it holds there too; the input between the samples (maxima located on the exact derivative of the
analytic basis) adds its instants to the actuator rows until the continuous-time ``|u|`` holds the bound.

Steady state (on by default, ``integral_action=True``): ``G(0) Q(0) = I`` (offset-free set-point tracking), every
closed-loop pole at or left of ``-decay_rate`` (basis functions slower than it are not used), and the set-point error
within ``settle_tol`` beyond the time grid until the slowest mode allowed has decayed (where the ISE does not look).

Stages of :func:`qparam_design`: inputs (validation, grids, scaled plant), basis (affine maps, least-squares ISE,
actuator rows), constraints (named groups), solve (the working-set refinement, :class:`_Solve`), realise (Q, K0),
check (:func:`design.check` on the realised loop).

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
                   unscale_controller, weight_at_dc, zoh)
from ._spec import LoopSpec, as_spec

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

    def step_derivative(self, t) -> np.ndarray:
        """Time derivatives of the step responses (the impulse responses after t = 0), shape ``(len(t), nb)``."""
        t = np.asarray(t, dtype=float)
        out = np.empty((t.size, self.nb))
        out[:, 0] = np.exp(-self.eps * t)
        out[:, 1] = 0.0
        w = self.poles[1:]
        out[:, 2:] = w[None, :] * np.exp(-np.outer(t, w))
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


def _augmented(Ag, Bg, basis: QBasis):
    """One system per plant column: states ``[x_q (nq); x_G copy for each basis function l (nb * ng)]``, driven by
    a unit step, whose copy l is ``G_col q_l`` (``(Aa, Ba)``)."""
    nb = basis.nb
    a, b, c, d = basis.realisation()
    nq, ng = a.shape[0], Ag.shape[0]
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
    return Aa, Ba


def _sigma_from_states(X, Cg, nq, ng, nb):
    """``(n_t, n_y, nb)`` outputs of the nb plant copies from augmented states X (n_t, n)."""
    return np.stack([X[:, nq + l * ng:nq + (l + 1) * ng] @ Cg.T for l in range(nb)], axis=2)


def sigma_at(Gs_cols, Gs, basis: QBasis, times) -> np.ndarray:
    """Step responses of ``G_ij q_l`` at arbitrary times (exact: zero-order hold over each whole time), shape
    ``(n_times, n_y, n_u, nb)``; used for the set-point error far beyond the design's time grid."""
    times = np.asarray(times, dtype=float)
    nq = basis.realisation()[0].shape[0]
    sig = np.zeros((times.size, Gs.noutputs, Gs.ninputs, basis.nb))
    for j, (Ag, Bg, Cg) in enumerate(Gs_cols):
        Aa, Ba = _augmented(Ag, Bg, basis)
        X = np.stack([zoh(Aa, Ba, float(tk))[1][:, 0] for tk in times])
        sig[:, :, j, :] = _sigma_from_states(X, Cg, nq, Ag.shape[0], basis.nb)
    Dg = np.asarray(Gs.D, dtype=float)
    if np.any(Dg):
        sig += Dg[None, :, :, None] * basis.step(times)[:, None, None, :]
    return sig


def affine_maps(Gs_cols, Gs, basis: QBasis, t, omega, h) -> AffineMaps:
    """Build :class:`AffineMaps` for the scaled plant (its column realisations) on time grid *t*, frequencies *omega*."""
    nb = basis.nb
    nq = basis.realisation()[0].shape[0]
    ny = Gs.noutputs
    nu = Gs.ninputs
    sigma = np.zeros((t.size, ny, nu, nb))
    for j, (Ag, Bg, Cg) in enumerate(Gs_cols):
        Aa, Ba = _augmented(Ag, Bg, basis)
        X = step_states(Aa, Ba, t.size, h)[:, :, 0]   # (n_t, n)
        sigma[:, :, j, :] = _sigma_from_states(X, Cg, nq, Ag.shape[0], nb)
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
    u_peak_continuous, t_u_peak : float
        ``max |u(t)|`` of the continuous-time input (the analytic basis: the maxima between samples located by root
        finding on the exact derivative, over the grid and beyond it to the slowest mode's decay), and where.
    integral_action, decay_rate, spec : the steady-state requirements and specifications used;
        :attr:`max_real_pole` is the largest real part of the closed-loop poles [rad/s].
    status, solver, method, n_solves, n_cuts, solve_time, time : diagnostics of the optimisation; ``status`` is
        ``"optimal"`` (an inaccurate solve is re-solved with other settings or raised as a
        :class:`sysid.SolverError` with its status, never accepted).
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
    u_peak_continuous: float | None = None
    t_u_peak: float | None = None
    integral_action: bool = False
    decay_rate: float = 0.0
    spec: LoopSpec | None = None

    @property
    def max_real_pole(self) -> float:
        """Largest real part of the closed-loop poles [rad/s] (every one is ``<= -decay_rate``)."""
        return float(self.check.spectral_abscissa)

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
            "u_peak_continuous": self.u_peak_continuous, "t_u_peak": self.t_u_peak,
            "integral_action": self.integral_action, "decay_rate": self.decay_rate,
            "max_real_pole": self.max_real_pole, "t_horizon": self.check.t_horizon,
            "e_horizon": self.check.e_horizon, "ise_horizon": self.check.ise_horizon,
            "spec": None if self.spec is None else self.spec.as_dict(),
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
            f"  peak |u| = {self.u_peak:.4g} on the design grid, {self.u_peak_fine:.4g} on the finer grid, "
            + ("" if self.u_peak_continuous is None else
               f"{self.u_peak_continuous:.7g} continuous-time maximum (at t = {self.t_u_peak:.4g} s) ")
            + f"(bound {self.u_max:g})",
            f"  robust stability max sigma(T)|l| = {rs}",
            f"  closed loop stable: {self.stable} (max Re pole {self.check.spectral_abscissa:.3g} rad/s, decay rate "
            f"required {self.decay_rate:.3g} rad/s; argument check {self.check.n_unstable_nyquist} RHP poles); "
            f"integral action (G(0) Q(0) = I): {'yes' if self.integral_action else 'no'}",
        ] + ([] if self.dt is None else [f"  sampled plant (dt = {self.dt:g} s): designed on its continuous-time "
                                         f"equivalent (inverse zero-order hold)"])
          + ([] if self.grids is None else [f"  {self.grids.describe()}"])
          + [f"  note: {n}" for n in self.solver_notes]
          + [f"  note: {n}" for n in self.check.notes])

    @property
    def solver_notes(self) -> list:
        """Numerical trouble of the solver that a later formulation or a larger ridge recovered from (never
        silent)."""
        notes = [f"every formulation failed numerically with ridge {h['ridge_raised_from']:g} (status "
                 f"{h['status']!r}); the design was solved again with the ridge raised to {h['ridge']:g} "
                 f"(docs/method.md §12.4)" for h in self.history if "ridge_raised_from" in h]
        failed = [h for h in self.history if "formulation" in h]
        if not failed:
            return notes
        forms = sorted({h["formulation"] for h in failed})
        n_failed = len({h["solve"] for h in failed})
        return notes + [f"{n_failed} of {self.n_solves} solves failed numerically with {self.solver} in the "
                        f"{' / '.join(forms)} formulation(s) and were re-solved with another formulation "
                        f"(second-order-cone objective, or without chordal decomposition); history has the solver "
                        f"statuses"]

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


_REFINE = {"iterative_refinement_reltol": 1e-15, "iterative_refinement_abstol": 1e-15,
           "iterative_refinement_max_iter": 50, "max_iter": 2000}
#: settings of the further attempts when a solve ends "optimal_inaccurate" (the same tolerances: more iterations,
#: tighter iterative refinement of the KKT solves, then without Ruiz equilibration), tried in turn
RETRY_OPTIONS = {"CLARABEL": [_REFINE, {**_REFINE, "equilibrate_enable": False}],
                 "SCS": [{"max_iters": 200000, "eps_abs": 1e-9, "eps_rel": 1e-9}],
                 "OSQP": [{"max_iter": 200000, "eps_abs": 1e-9, "eps_rel": 1e-9}]}


def _solve(problem, solver, solver_opts):
    """Solve *problem*; an ``optimal_inaccurate`` end is solved again with the settings of :data:`RETRY_OPTIONS`
    and its status returned as it is if none helps (callers never accept it as optimal)."""
    import cvxpy as cp

    import warnings

    attempts = [dict(solver_opts)] + [{**retry, **solver_opts} for retry in RETRY_OPTIONS.get(solver, [])]
    for opts in attempts:
        try:
            with warnings.catch_warnings():
                # the status is examined below: an inaccurate solution is retried or reported, never accepted
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                problem.solve(solver=solver, **opts)
        except cp.error.SolverError as exc:
            return f"solver_error: {exc}"
        if problem.status != "optimal_inaccurate":
            break
    return problem.status


def _u_extrema(x_jk, bas: QBasis, t):
    """Local maxima of ``|u(t)| = |s(t) x_jk|`` over the whole interval of *t* (analytic basis): the samples and the
    roots of the exact derivative between samples where it changes sign.  Returns ``(times, values)``."""
    import scipy.optimize

    u = bas.step(t) @ x_jk
    du = bas.step_derivative(t) @ x_jk
    times, vals = [float(t[int(np.argmax(np.abs(u)))])], [float(np.max(np.abs(u)))]
    sgn = np.sign(du)
    for n in np.flatnonzero(sgn[:-1] * sgn[1:] < 0):
        f = lambda tau, n=n: float(bas.step_derivative(np.array([tau]))[0] @ x_jk)  # noqa: E731
        try:
            tk = scipy.optimize.brentq(f, t[n], t[n + 1], xtol=1e-12 * max(t[n + 1], 1.0), maxiter=200)
        except ValueError:
            continue
        times.append(tk)
        vals.append(abs(float(bas.step(np.array([tk]))[0] @ x_jk)))
    return np.asarray(times), np.asarray(vals)


def _u_scan_grid(t_fine, bas: QBasis, decay: float) -> np.ndarray:
    """The design's fine grid followed by a log-spaced tail to the time where the slowest basis mode kept
    (rate >= *decay*, at least ``w_min``) has decayed to 1e-6: where ``u(t)`` of the analytic basis is scanned."""
    slow = max(decay, bas.w_min) if decay > 0 else bas.eps
    t_far = max(t_fine[-1], np.log(1e6) / slow)
    if t_far <= t_fine[-1]:
        return t_fine
    return np.concatenate([t_fine, np.geomspace(t_fine[-1], t_far, 4001)[1:]])


#: times the start of the settled-error requirement is doubled when the plant cannot settle that soon
SETTLE_DOUBLINGS = 12


class _SettleInfeasible(SolverError):
    """The specifications are infeasible only together with the settled-error group starting at ``t_on``."""

    def __init__(self, message, t_on):
        super().__init__(message)
        self.t_on = float(t_on)


def _check_stable_plant(G):
    poles = np.linalg.eigvals(np.asarray(G.A, dtype=float)) if G.nstates else np.zeros(0)
    bad = poles[poles.real >= 0]
    if bad.size:
        listed = ", ".join(f"{p.real + 0.0:.4g}{p.imag:+.4g}j" if p.imag else f"{p.real + 0.0:.4g}" for p in bad[:10])
        raise ValueError(f"qparam_design needs a stable plant (the Q-parametrisation K = Q (I - G Q)^-1 is "
                         f"complete only for a stable G), but plant has {bad.size} pole(s) with Re >= 0: {listed} "
                         f"rad/s{' ...' if bad.size > 10 else ''}; use a coprime-factor (observer-based) Youla "
                         "parametrisation instead")


def check_weight_admits_rs(W, grids, who: str) -> None:
    """Refuse a weight that is >= 1 at every frequency: no controller is robustly stable with it (at the highest
    frequencies ``T -> 0`` for a strictly proper loop, but a bound ``|l| >= 1`` everywhere rules out ``S -> I``
    and ``T -> I`` alike: ``sigma_max(T) + sigma_max(S) >= 1`` at every frequency, ``T(0) = I`` for
    offset-free tracking)."""
    if W is None:
        return
    lo = min(grids.dense[0], grids.omega[0]) * 1e-4
    hi = max(grids.dense[1], grids.omega[1]) * 1e4
    m = W(np.geomspace(lo, hi, 2001))
    m0 = weight_at_dc(W)
    if np.min(m) >= 1.0 and m0 >= 1.0:
        raise ValueError(f"weight must be below 1 somewhere: |l| >= 1 at every frequency scanned ({lo:.3g} to "
                         f"{hi:.3g} rad/s and w = 0; smallest value {min(float(np.min(m)), m0):.4g}), so no controller "
                         f"can be robustly stable with it ({who} needs sigma_max(T) |l| < 1, and T(0) = I for "
                         "offset-free tracking)")


def _slow_basis(bas: QBasis, decay: float) -> np.ndarray:
    """Indices of the basis functions whose pole is slower than *decay* [rad/s]: their coefficients are fixed at 0,
    since for a stable plant the closed-loop poles are those of G and of Q (``T = G Q``)."""
    p = np.concatenate([[bas.eps, np.inf], bas.poles[1:]])     # element 1 (the constant) has no pole
    return np.flatnonzero(p < decay * (1 - 1e-12))


#: samples (log-spaced) of the settled-error constraint beyond the design's time grid
TAIL_POINTS = 16
def tail_horizon(t_final: float, decay: float, settle_tol: float) -> float:
    """End of the tail: where the slowest mode allowed (rate *decay*) has decayed to *settle_tol* (at least twice
    the time grid); inf without a decay rate."""
    if decay <= 0:
        return np.inf
    return float(max(np.log(1.0 / settle_tol) / decay, 2.0 * t_final))


def _y_rows_at(cols, Gs, bas, times, nu, ny, *, transient=False):
    """``(n, ny, ny, nx)`` rows with ``y_ik(t_n) = rows[n, i, k] @ x`` at arbitrary times; with *transient* the
    rows of ``y_ik(t_n) - y_ik(inf)`` (``y(inf) = G(0) Q(0)``), which decay with t instead of tending to the same
    constant for every basis function (far better conditioned beyond the time grid)."""
    sig = sigma_at(cols, Gs, bas, times)                    # (n, ny, nu, nb)
    if transient:
        G0 = freqresp(Gs, np.array([0.0]))[0].real
        q0 = bas.freq(np.array([0.0]))[0].real
        sig = sig - G0[None, :, :, None] * q0[None, None, None, :]
    rows = np.zeros((times.size, ny, ny, nu, ny, bas.nb))
    for k in range(ny):
        rows[:, :, k, :, k, :] = sig
    return rows.reshape(times.size, ny, ny, nu * ny * bas.nb)


def _steady_state_groups(z, Dsc, bas: QBasis, Gs, cols, nu, ny, integral_action, decay, settle_tol,
                         t_final, settle_from) -> dict:
    """Constraint groups of the steady state: ``G(0) Q(0) = I`` (integral action), zero coefficients of the basis
    functions slower than *decay*, and (with integral action) ``|e_ik(t)| <= settle_tol`` from *settle_from* (at
    least the end of the time grid *t_final*) until the slowest mode allowed has decayed to *settle_tol*
    (:func:`tail_horizon`), on :data:`TAIL_POINTS` log-spaced samples: the error cannot grow again beyond the
    grid, where the ISE does not see it."""
    nb = bas.nb
    nx = nu * ny * nb
    groups = {}
    if integral_action:
        G0 = freqresp(Gs, np.array([0.0]))[0].real
        sv = np.linalg.svd(G0, compute_uv=False)
        if ny > nu or sv[-1] <= 1e-12 * sv[0]:
            raise ValueError(f"integral_action=True needs a plant gain G(0) of full row rank (n_y <= n_u), got "
                             f"{ny}x{nu} with singular values {np.array2string(sv, precision=3)}; pass "
                             "integral_action=False for a design without offset-free tracking")
        q0 = bas.freq(np.array([0.0]))[0].real
        # (G(0) Q(0))_ik = sum_j G0_ij q0 . x_jk = delta_ik
        A0 = np.zeros((ny, ny, nx))
        for i in range(ny):
            for k in range(ny):
                for j in range(nu):
                    A0[i, k, (j * ny + k) * nb:(j * ny + k + 1) * nb] = G0[i, j] * q0
        A0 = A0.reshape(ny * ny, nx)
        groups["integral action G(0) Q(0) = I"] = [(A0 * Dsc[None, :]) @ z == np.eye(ny).ravel()]
    slow = _slow_basis(bas, decay)
    if slow.size:
        idx = np.array([(jk * nb + l) for jk in range(nu * ny) for l in slow])
        groups[f"decay rate: basis poles slower than {decay:g} rad/s unused"] = [z[idx] == 0]
    if decay > 0 and integral_action:
        t_end = tail_horizon(t_final, decay, settle_tol)
        t_on = max(settle_from, t_final)
        t_tail = np.geomspace(t_on, max(t_end, 2 * t_on), TAIL_POINTS)
        # e(t) = -(y(t) - y(inf)) under G(0) Q(0) = I
        Yt = _y_rows_at(cols, Gs, bas, t_tail, nu, ny, transient=True).reshape(t_tail.size * ny * ny, nx) * \
            Dsc[None, :]
        target = np.zeros(t_tail.size * ny * ny)
        # rows normalised (their sizes span decades over the tail), so that the solver sees comparable constraints
        nrm = np.maximum(np.linalg.norm(Yt, axis=1), 1e-300)
        Yn, tn, bn = Yt / nrm[:, None], target / nrm, settle_tol / nrm
        groups[f"settled error |e| <= {settle_tol:g} for t >= {t_on:.3g} s"] = [
            Yn @ z - tn <= bn, tn - Yn @ z <= bn]
    return groups


@dataclass(eq=False)
class _Inputs:
    """Stage 0 of :func:`qparam_design`: the validated arguments, the grids and the scaled plant realisations."""

    plant: object
    G: control.StateSpace
    dt: float | None
    ny: int
    nu: int
    L: np.ndarray
    R: np.ndarray
    scaling: object
    W: object
    grids: DesignGrids
    omega_limit: float | None
    bas: QBasis
    spec: LoopSpec
    u_max: float
    cw: float
    margin: float
    decay: float
    integral_action: bool
    ridge: float
    method: str
    refine_factor: int
    max_rounds: int
    max_cut_iterations: int
    solver: str
    solver_opts: dict
    t: np.ndarray
    h: float
    omega_d: np.ndarray
    dense: np.ndarray
    units: str
    explicit: bool
    settle_from: float
    Gs_entry: control.StateSpace = None
    Gs_min: control.StateSpace = None
    cols: list = None


def _inputs_stage(plant, *, settle_from, weight, basis, time_grid, freq_grid, u_max, coupling_weight, solver,
                  scaling, method, margin, integral_action, ridge, dense_omega, refine_factor, max_rounds,
                  max_cut_iterations, solver_options, preset, decay_rate, spec) -> _Inputs:
    """Check every argument, resolve the grids and the basis, realise the scaled plant (entrywise for a transfer
    matrix, per column for the affine maps)."""
    import cvxpy as cp

    from ._lti import unwrap_result

    plant = unwrap_result("plant", plant)
    spec = as_spec(spec, u_max=u_max, coupling_weight=coupling_weight, margin=margin, time_grid=time_grid,
                   check_omega=dense_omega, decay_rate=decay_rate)
    time_grid, dense_omega = spec.time_grid, spec.check_omega
    explicit = any(v is not None for v in (basis, time_grid, freq_grid, dense_omega))
    G, dt = check_plant("plant", plant)
    _check_stable_plant(G)
    ny, nu = G.noutputs, G.ninputs
    L, R = check_scaling(scaling, ny, nu)
    W = as_weight(weight)
    grids = resolve_grids(preset, plant, W)
    check_weight_admits_rs(W, grids, "qparam_design")
    if integral_action not in (True, False):
        raise ValueError(f"integral_action must be True or False, got {describe(integral_action)}")
    solver = solver or "CLARABEL"
    if solver not in cp.installed_solvers():
        raise ValueError(f"solver must be one of {cp.installed_solvers()}, got {solver!r}")
    t, h = check_time_grid(grids.time_grid() if time_grid is None else time_grid)
    S = _Inputs(
        plant=plant, G=G, dt=dt, ny=ny, nu=nu, L=L, R=R, scaling=scaling, W=W, grids=grids,
        omega_limit=grids.omega_limit if dt is None else np.pi / dt, bas=_as_basis(basis, grids), spec=spec,
        u_max=check_positive("u_max", spec.u_max), cw=check_nonnegative("coupling_weight", spec.coupling_weight),
        margin=check_nonnegative("margin", spec.margin),
        decay=check_nonnegative("decay_rate", grids.min_decay if spec.decay_rate is None else spec.decay_rate),
        integral_action=bool(integral_action), ridge=check_nonnegative("ridge", ridge),
        method=check_choice("method", method, {"sdp", "cuts"}),
        refine_factor=check_int("refine_factor", refine_factor, minimum=1),
        max_rounds=check_int("max_rounds", max_rounds, minimum=1), max_cut_iterations=max_cut_iterations,
        solver=solver, solver_opts=dict(solver_options or {}), t=t, h=h,
        omega_d=grids.freq_grid() if freq_grid is None else check_omega("freq_grid", freq_grid, None),
        dense=grids.dense_omega() if dense_omega is None else check_omega("dense_omega", dense_omega, None),
        units="as given" if scaling is None else "scaled loop Gs = L G R (eq. 18); controller returned unscaled",
        explicit=explicit, settle_from=float(settle_from))
    # entrywise realisation of a continuous transfer matrix (the paper's count of states); a sampled plant was
    # replaced by its continuous-time equivalent G
    plant_c = plant if dt is None else G
    G_entry = entrywise_statespace(plant_c) if isinstance(plant_c, control.TransferFunction) else G
    S.Gs_entry = scale_plant(G_entry, L, R)
    S.Gs_min = scale_plant(G, L, R)
    S.cols = _column_realisations(plant_c, S.Gs_entry, L, R)
    return S


@dataclass(eq=False)
class _Basis:
    """Stage 1: the affine maps on the grids, the QR-reduced least-squares ISE and the actuator rows."""

    maps: AffineMaps
    c: np.ndarray            # coupling weights c_ik
    Dsc: np.ndarray          # column scaling, x = Dsc * z
    slow_idx: np.ndarray     # basis functions slower than the decay rate (unused)
    R11: np.ndarray
    r1: np.ndarray
    rho: float               # ridge
    t_fine: np.ndarray       # the grid refine_factor times finer
    Upool: np.ndarray        # actuator rows on t_fine, (n_t_fine * n_u * n_y, n_x)
    active0: np.ndarray      # initial working set of actuator rows
    t_scan: np.ndarray       # where the continuous-time |u| is examined

    def x_of(self, zv):
        return self.Dsc * zv


def _basis_stage(S: _Inputs) -> _Basis:
    """The affine closed-loop maps (paper eqs. 9-10) and the ISE as a least-squares problem in the scaled
    coefficients (QR-reduced to a square factor, ``docs/method.md`` §12.4)."""
    ny, nu, t, bas = S.ny, S.nu, S.t, S.bas
    maps = affine_maps(S.cols, S.Gs_min, bas, t, S.omega_d, S.h)
    nx = maps.n_x
    c = coupling_matrix(ny, S.cw)
    fd, fu = _bidiag_sqrt(t.size, S.h)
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
    Dsc = 1.0 / colnorm
    _, Rr = np.linalg.qr(np.column_stack([P * Dsc[None, :], a_vec]), mode="reduced")
    R11, r1 = Rr[:nx, :nx], Rr[:nx, nx]
    rho = S.ridge * np.linalg.svd(R11, compute_uv=False)[0]
    # actuator bound: candidate rows on the grid refine_factor times finer (it contains the design grid; the
    # analytic basis step responses give u exactly there).  Solved by an active set: a working set of rows, and
    # every row that the solution violates is added, until no row of the full grid is violated -- the solution
    # is then optimal for the problem with all rows (the others are inactive).
    rf = S.refine_factor
    t_fine = np.linspace(0.0, t[-1], (t.size - 1) * rf + 1)
    Upool = (maps.u_rows(bas.step(t_fine)) * Dsc[None, None, None, :]).reshape(-1, nx)
    start = np.zeros(t_fine.size, bool)
    start[::rf * 10] = True
    start[:rf * 20:rf] = True
    return _Basis(maps=maps, c=c, Dsc=Dsc, slow_idx=_slow_basis(bas, S.decay), R11=R11, r1=r1, rho=float(rho),
                  t_fine=t_fine, Upool=Upool, active0=np.flatnonzero(np.repeat(start, nu * ny)),
                  t_scan=_u_scan_grid(t_fine, bas, S.decay))


def _constraints_stage(S: _Inputs, B: _Basis, z) -> dict:
    """The constraint groups by name: the actuator bound (filled from the working set at each solve), integral
    action, the decay rate and the settled error (:func:`_steady_state_groups`); robust stability is added by the
    solve stage, frequency by frequency."""
    groups = {"actuator |u| <= u_max": []}
    groups.update(_steady_state_groups(z, B.Dsc, S.bas, S.Gs_min, S.cols, S.nu, S.ny, S.integral_action, S.decay,
                                       S.spec.settle_tol, float(S.t[-1]), S.settle_from))
    return groups


class _Solve:
    """Stage 3: the convex programme, solved again as the working sets grow (actuator instants, design
    frequencies, cutting planes) until no specification is violated on the fine time grid, between its samples
    and on the dense frequency grid."""

    def __init__(self, S: _Inputs, B: _Basis, z, groups):
        import cvxpy as cp

        self.S, self.B, self.z, self.groups = S, B, z, groups
        nx = B.maps.n_x
        # quadratic form (not sum_squares): Clarabel's KKT system stays solvable at cond(R11) ~ 1e14 (measured)
        H = B.R11.T @ B.R11 + B.rho ** 2 * np.eye(nx)
        H = 0.5 * (H + H.T)
        self.objective = cp.quad_form(z, cp.psd_wrap(H)) - 2 * (B.R11.T @ B.r1) @ z
        # the same objective up to the constant r1^T r1, as a second-order cone (fallback formulation)
        self.objective_soc = (cp.sum_squares(B.R11 @ z - B.r1) + B.rho ** 2 * cp.sum_squares(z)
                              - float(B.r1 @ B.r1))
        self.omega_set = S.omega_d.copy()
        self.dense = S.dense
        self.active = B.active0
        self.u_extra = []                    # exact rows s(t*) at located maxima between the fine samples
        self.rs_cons = []
        self.no_chordal = False              # the formulation without chordal decomposition was needed
        self.cuts = []                       # (row vector, bound)
        self.n_solves = 0
        self.solve_time = 0.0
        self.status = "not solved"
        self.history = []
        self.n_extensions = 0                # of the dense grid (2 decades each), over the whole design

    # ---- robust stability rows -----------------------------------------------------------------------------
    def rs_bound(self, w):
        return (1.0 - self.S.margin) / np.maximum(self.S.W(w), 1e-300)

    def t_real(self, w):
        S = self.S
        return _t_rows(freqresp(S.Gs_min, w), S.bas.freq(w), S.nu, S.ny, S.bas.nb) * self.B.Dsc[None, None, None, :]

    def build_rs_sdp(self, ws):
        import cvxpy as cp

        ny, nx, z = self.S.ny, self.B.maps.n_x, self.z
        # real embedding E = [[Re T, -Im T], [Im T, Re T]] (sigma_max(E) = sigma_max(T)), one affine 2n x 2n
        # expression per frequency built from a single matrix product (fast to compile)
        Tr = self.t_real(ws)                              # (n_w, ny, ny, nx) complex
        bnd = self.rs_bound(ws)
        if ny == 1:
            # SISO: sigma_max(T) = |T|, an exact second-order cone (the 2x2 embedding has a repeated
            # singular value, which interior-point SDP solvers handle badly)
            Tn = Tr[:, 0, 0, :] / bnd[:, None]
            ri = np.stack([Tn.real, Tn.imag], axis=1)     # (n_w, 2, nx)
            return [cp.norm(ri[m] @ z, 2) <= 1.0 for m in range(ws.size)]
        Em = np.zeros((ws.size, 2 * ny, 2 * ny, nx))
        Em[:, :ny, :ny] = Tr.real
        Em[:, :ny, ny:] = -Tr.imag
        Em[:, ny:, :ny] = Tr.imag
        Em[:, ny:, ny:] = Tr.real
        Em /= bnd[:, None, None, None]                    # normalised: sigma_max(E / c_m) <= 1
        big = Em.reshape(ws.size * 4 * ny * ny, nx) @ z
        n2 = 4 * ny * ny
        return [cp.sigma_max(cp.reshape(big[m * n2:(m + 1) * n2], (2 * ny, 2 * ny), order="C")) <= 1.0
                for m in range(ws.size)]

    # ---- one solve -------------------------------------------------------------------------------------------
    def solve_once(self):
        import cvxpy as cp

        S, B, z = self.S, self.B, self.z
        rows = B.Upool[self.active] if not self.u_extra else np.vstack([B.Upool[self.active],
                                                                         np.asarray(self.u_extra)])
        Ux = sp.csr_matrix(rows)            # only the nb coefficients of Q_jk enter u_jk: sparse rows
        self.groups["actuator |u| <= u_max"] = [Ux @ z <= S.u_max, -(Ux @ z) <= S.u_max]
        cons = [con for g in self.groups.values() for con in g] + self.rs_cons
        if self.cuts:
            cons.append(np.vstack([cr for cr, _ in self.cuts]) @ z <= np.array([b for _, b in self.cuts]))
        t0 = time.perf_counter()
        # formulations tried in turn when the interior-point solver hits a numerical error or ends inaccurate
        # (cond(H) up to 1/ridge^2): the quadratic form, then the second-order-cone epigraph of the same
        # objective, then (CLARABEL with MIMO sigma_max cones) the quadratic form without Clarabel's chordal
        # decomposition (see _no_chordal_options); once that was needed it is tried first in the later solves
        forms = [("quad_form", self.objective, S.solver_opts), ("soc", self.objective_soc, S.solver_opts)]
        nc_opts = (_no_chordal_options(S.solver, S.solver_opts, self.rs_cons)
                   if S.W is not None and S.ny > 1 else None)
        if nc_opts is not None:
            nc = ("quad_form without chordal decomposition", self.objective, nc_opts)
            forms = [nc] + forms if self.no_chordal else forms + [nc]
        for form, obj, opts in forms:
            prob = cp.Problem(cp.Minimize(obj), cons)
            st = _solve(prob, S.solver, opts)
            if not st.startswith("solver_error") and st != "optimal_inaccurate":
                if opts is nc_opts:
                    self.no_chordal = True
                break
            self.history.append({"solve": self.n_solves, "formulation": form, "status": st})
        self.solve_time += time.perf_counter() - t0
        stats = prob.solver_stats
        self.history.append({"solve": self.n_solves, "status": st, "wall": time.perf_counter() - t0,
                             "solver_time": None if stats is None else stats.solve_time,
                             "iterations": None if stats is None else stats.num_iters})
        self.n_solves += 1
        self.status = st
        if st in ("infeasible", "infeasible_inaccurate"):
            self.infeasible(st)
        if st != "optimal" or z.value is None:
            forms_tried = "quadratic form, second-order cone" + (", without chordal decomposition"
                                                                  if S.ny > 1 else "")
            raise _NumericalFailure(f"qparam_design: solver {S.solver} returned status {st!r} in every formulation "
                              f"({forms_tried}; an inaccurate end was solved again with tighter KKT refinement "
                              f"and without equilibration); pass another solver= (installed: "
                              f"{', '.join(cp.installed_solvers())}) or solver_options=", status=st)
        zv = np.asarray(z.value, dtype=float).copy()
        for jk in range(S.nu * S.ny):
            zv[jk * S.bas.nb + B.slow_idx] = 0.0       # unused basis functions: exactly zero, not 1e-12
        return prob, zv

    def infeasible(self, st):
        """Raise the infeasibility, naming the constraint groups whose removal makes the rest feasible."""
        import cvxpy as cp

        S, groups = self.S, self.groups
        names_all = list(groups) + (["robust stability"] if S.W is not None else [])
        culprit = []
        for g in names_all:                   # drop one group at a time
            cons = [con for gg, lst in groups.items() if gg != g for con in lst]
            if g != "robust stability":
                cons += self.rs_cons
            if _solve(cp.Problem(cp.Minimize(0), cons), S.solver, S.solver_opts) in ("optimal",
                                                                                        "optimal_inaccurate"):
                culprit.append(g)
        names = ", ".join(culprit) if culprit else "the combination of " + ", ".join(names_all)
        msg = (f"qparam_design: the specifications are infeasible (solver {S.solver} status {st!r}); removing any "
               f"one of these constraint groups makes them feasible: {names}")
        if any(g.startswith("settled error") for g in culprit):
            raise _SettleInfeasible(msg, max(S.settle_from, float(S.t[-1])))
        raise SolverError(msg)

    # ---- the refinement rounds -------------------------------------------------------------------------------
    def solve_with_cuts(self, rnd):
        """One exact solve (``"sdp"``) or the cutting-plane sequence of QPs (``"cuts"``)."""
        S = self.S
        use_cuts = S.W is not None and S.method == "cuts"
        for it in range(S.max_cut_iterations if use_cuts else 1):
            prob, zv = self.solve_once()
            if not use_cuts:
                return zv
            Tr = self.t_real(self.omega_set)
            bnd = self.rs_bound(self.omega_set)
            Usv, ssv, Vh = np.linalg.svd(Tr @ zv)
            viol = np.flatnonzero(ssv[:, 0] > bnd * (1 + 1e-6))
            self.history.append({"round": rnd, "iteration": it, "max_rs_ratio": float(np.max(ssv[:, 0] / bnd)),
                                 "n_violations": int(viol.size), "objective": float(prob.value)})
            if viol.size == 0:
                return zv
            for m in viol:
                row = np.einsum("i,ikx,k->x", Usv[m, :, 0].conj(), Tr[m], Vh[m, 0, :].conj()).real
                self.cuts.append((row, bnd[m]))
        raise SolverError(f"qparam_design: the cutting-plane sequence did not converge in "
                          f"{S.max_cut_iterations} QPs (last status {self.status!r})")

    def add_actuator_rows(self, zv):
        """Rows of the fine-grid instants and of the continuous-time maxima where |u| exceeds the bound; returns
        ``(changed, u_peak_fine, u_peak_continuous)``."""
        S, B = self.S, self.B
        nu, ny, nb = S.nu, S.ny, S.bas.nb
        changed = False
        uf = (B.Upool @ zv).reshape(B.t_fine.size, nu * ny)
        au = np.abs(uf)
        over = au > S.u_max * (1 + 1e-6)
        if over.any():
            # per channel: the local maxima of |u| above the bound (and their neighbours) join the working set
            pk = over.copy()
            pk[1:] &= au[1:] >= au[:-1]
            pk[:-1] &= au[:-1] >= au[1:]
            n_idx, ch = np.nonzero(pk)
            new = [np.clip(n_idx + dn, 0, B.t_fine.size - 1) * (nu * ny) + ch for dn in (-1, 0, 1)]
            self.active = np.union1d(self.active, np.concatenate(new))
            changed = True
        # the continuous-time input (fine grid and its tail): every located maximum above the bound adds its row
        Xc = B.x_of(zv).reshape(nu, ny, nb)
        u_cont = 0.0
        for j in range(nu):
            for k in range(ny):
                tk, vk = _u_extrema(Xc[j, k], S.bas, B.t_scan)
                u_cont = max(u_cont, float(np.max(vk)))
                for tt in tk[vk > S.u_max * (1 + 1e-7)]:
                    row = np.zeros(B.maps.n_x)
                    blk = slice((j * ny + k) * nb, (j * ny + k + 1) * nb)
                    row[blk] = S.bas.step(np.array([tt]))[0] * B.Dsc[blk]
                    self.u_extra.append(row)
                    changed = True
        return changed, float(np.max(au)), u_cont

    def add_frequencies(self, zv) -> bool:
        """Robust stability on the dense grid (extended where its largest value falls on an end of it): the local
        maxima of the violation join the design frequencies."""
        S = self.S
        if S.W is None:
            return False

        def ratio_on(dense):
            return sigma_max(self.t_real(dense) @ zv) * S.W(dense) / (1.0 - S.margin)

        ratio = ratio_on(self.dense)
        while self.n_extensions < 3:
            kmax = int(np.argmax(ratio))
            if 0 < kmax < self.dense.size - 1:
                break
            self.dense, n_new = extend_grid(self.dense, "low" if kmax == 0 else "high", limit=S.omega_limit)
            if n_new == 0:
                break
            self.n_extensions += 1
            ratio = ratio_on(self.dense)
        badw = np.flatnonzero(ratio > 1 + 1e-3)
        if not badw.size:
            return False
        # add the local maxima of the violation (one per numerically flat stretch, see _violation_peaks)
        new_w = np.setdiff1d(self.dense[_violation_peaks(ratio, badw)], self.omega_set)
        if not new_w.size:
            return False
        self.omega_set = np.sort(np.concatenate([self.omega_set, new_w]))
        if S.method == "sdp":
            self.rs_cons = self.rs_cons + self.build_rs_sdp(new_w)
        return True

    def run(self) -> np.ndarray:
        """The rounds; returns the scaled coefficients z of the last solve."""
        S = self.S
        if S.W is not None and S.method == "sdp":
            self.rs_cons = self.build_rs_sdp(self.omega_set)
        for rnd in range(S.max_rounds):
            zv = self.solve_with_cuts(rnd)
            changed_u, u_fine, u_cont = self.add_actuator_rows(zv)
            changed_w = self.add_frequencies(zv)
            self.history.append({"round": rnd, "u_peak_fine": u_fine, "u_peak_continuous": u_cont,
                                 "n_active_u": int(self.active.size) + len(self.u_extra),
                                 "n_design_frequencies": int(self.omega_set.size)})
            if not (changed_u or changed_w):
                return zv
        self.status = f"{self.status}; NOT converged in max_rounds = {S.max_rounds} (see u_peak_fine and rs_index)"
        import warnings
        warnings.warn(f"qparam_design: the constraint refinement did not converge in {S.max_rounds} rounds; the "
                      "reported u_peak_fine / rs_index show how far the result is from the specifications",
                      RuntimeWarning, stacklevel=4)
        return zv


def _realise_stage(S: _Inputs, X, dense):
    """Q and K0 as state space: ``(Q, K0 scaled and minimal, K0 unscaled and named, the paper's order)``."""
    Qss = _q_statespace(X, S.bas)
    Ks = _k0_statespace(Qss, S.Gs_min)
    try:
        Ks_min = control.minreal(Ks, tol=1e-9, verbose=False)
        # keep the reduction only if it leaves the frequency response intact
        wt = np.geomspace(dense[0] / 100, dense[-1], 200)
        err = np.max(np.abs(freqresp(Ks_min, wt) - freqresp(Ks, wt))) / max(np.max(np.abs(freqresp(Ks, wt))), 1e-300)
        if not (err < 1e-6):
            Ks_min = Ks
    except Exception:  # pragma: no cover - slycot failure: keep the structured realisation
        Ks_min = Ks
    order_paper = S.nu * S.ny * S.bas.n_dynamic + S.Gs_entry.nstates
    K = unscale_controller(Ks_min, S.L, S.R)
    K = control.ss(K.A, K.B, K.C, K.D, inputs=[f"e_{o}" for o in S.G.output_labels],
                   outputs=list(S.G.input_labels), name="K0")
    return Qss, Ks_min, K, order_paper


def _check_stage(S: _Inputs, B: _Basis, sol: _Solve, zv, Ks_min) -> dict:
    """The figures of the result: design-grid steps and FOH ISE, the actuator peaks (samples, fine grid,
    continuous time), the closed-loop check of the realised K0 and the robust-stability index on [0, inf)."""
    ny, nu, bas, t = S.ny, S.nu, S.bas, S.t
    x = B.x_of(zv)
    X = x.reshape(nu, ny, bas.nb)
    u_d, y_d = B.maps.u(x), B.maps.y(x)
    e_d = np.eye(ny)[None] - y_d
    dg, od = foh_matrix(t.size, S.h)
    ise = sum(B.c[i, k] * float(np.sum(dg * e_d[:, i, k] ** 2) + 2 * np.sum(od * e_d[:-1, i, k] * e_d[1:, i, k]))
              for i in range(ny) for k in range(ny))
    u_peak_cont, t_u_peak = 0.0, 0.0
    for j in range(nu):
        for k in range(ny):
            tk, vk = _u_extrema(X[j, k], bas, B.t_scan)
            if vk.max() > u_peak_cont:
                u_peak_cont, t_u_peak = float(vk.max()), float(tk[int(np.argmax(vk))])
    chk = evaluate_loop(S.Gs_min, Ks_min, weight=S.W, t=B.t_fine, omega=sol.dense, coupling_weight=S.cw, name="K0",
                        units=S.units, delay_margin=True, omega_limit=S.omega_limit, settle_tol=S.spec.settle_tol)
    dense = chk.omega                        # extended by the check (below the slowest pole, at an end)
    rs = wrs = rs_des = None
    if S.W is not None:
        v = sigma_max(sol.t_real(dense) @ zv) * S.W(dense)
        km = int(np.argmax(v))
        rs, wrs = float(v[km]), float(dense[km])
        if chk.rs_dc is not None and chk.rs_dc > rs:
            rs, wrs = float(chk.rs_dc), 0.0
        rs_des = float(np.max(sigma_max(sol.t_real(sol.omega_set) @ zv) * S.W(sol.omega_set)))
    return dict(X=X, u=u_d, y=y_d, e=e_d, ise=float(ise), u_peak=float(np.max(np.abs(u_d))),
                u_peak_fine=float(np.max(np.abs(B.Upool @ zv))), u_peak_continuous=u_peak_cont, t_u_peak=t_u_peak,
                check=chk, dense=dense, rs_index=rs, omega_rs=wrs, rs_index_design=rs_des)


#: the relative ridge of a second attempt when every formulation of a solve failed numerically (docs/method.md §12.4)
RIDGE_RESCUE = 1e-3


class _NumericalFailure(SolverError):
    """Every formulation of a solve ended without an optimal status (numerical trouble, not infeasibility)."""

    def __init__(self, message, status=None):
        super().__init__(message)
        self.status = status


def _qparam_design(plant, *, settle_from=0.0, **kw) -> QParamResult:
    """One design with the settled-error constraint from *settle_from* [s] (see :func:`qparam_design`): the
    stages inputs, basis, constraints, solve, realise and check."""
    import cvxpy as cp

    t_start = time.perf_counter()
    S = _inputs_stage(plant, settle_from=settle_from, **kw)
    B = _basis_stage(S)
    z = cp.Variable(B.maps.n_x)
    sol = _Solve(S, B, z, _constraints_stage(S, B, z))
    zv = sol.run()
    X = B.x_of(zv).reshape(S.nu, S.ny, S.bas.nb)
    Qss, Ks_min, K, order_paper = _realise_stage(S, X, sol.dense)
    f = _check_stage(S, B, sol, zv, Ks_min)
    return QParamResult(
        controller=K, controller_scaled=control.ss(Ks_min.A, Ks_min.B, Ks_min.C, Ks_min.D, name="K0_scaled"),
        Q=Qss, x=f["X"], basis=S.bas, order=order_paper, order_minimal=int(Ks_min.nstates), ise=f["ise"],
        u_peak=f["u_peak"], u_peak_fine=f["u_peak_fine"], rs_index=f["rs_index"], rs_index_design=f["rs_index_design"],
        omega_rs=f["omega_rs"], t=S.t, y=f["y"], u=f["u"], e=f["e"], freq_grid=sol.omega_set, check=f["check"],
        units=S.units, u_max=S.u_max, margin=S.margin, status=sol.status, solver=S.solver, method=S.method,
        n_solves=sol.n_solves, n_cuts=len(sol.cuts), solve_time=sol.solve_time, time=time.perf_counter() - t_start,
        scaling=None if S.scaling is None else (S.L, S.R), history=sol.history,
        grids=_grids_used(S.grids, S.t, S.omega_d, f["dense"], S.bas, S.explicit).replace(min_decay=S.decay),
        dt=S.dt, u_peak_continuous=f["u_peak_continuous"], t_u_peak=f["t_u_peak"],
        integral_action=S.integral_action, decay_rate=float(S.decay), spec=S.spec.replace(decay_rate=S.decay))


def qparam_design(plant, *, weight=None, basis=None, time_grid=None, freq_grid=None, u_max=None,
                  coupling_weight=None, solver=None, scaling=None, method="sdp", margin=None,
                  integral_action=True, ridge=1e-6, dense_omega=None, refine_factor=10, max_rounds=40,
                  max_cut_iterations=60, solver_options=None, preset=None, decay_rate=None,
                  spec=None) -> QParamResult:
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
    u_max : float, optional
        Bound on ``|u_j(t)|`` for every unit set-point step, on the whole continuous-time signal (scaled units with
        a scaling; default the spec's, 2).
    coupling_weight : float, optional
        Weight ``c_ik`` (i != k) of the coupling errors in the ISE (paper section 4.4: 1/2 of set-point tracking).
    solver : str, optional
        cvxpy solver (default CLARABEL).
    scaling : (L, R) or None
        Eq. (18): the specifications hold on ``Gs = L G R``; :attr:`QParamResult.controller` is returned unscaled.
    method : {"sdp", "cuts"}
        Robust stability as exact ``sigma_max`` constraints, or the paper's sequence of QPs with cutting planes.
    margin : float, optional
        Design for ``sigma_max(T) |l| <= 1 - margin`` (default the spec's, 0.02).
    integral_action : bool
        ``G(0) Q(0) = I`` (``S(0) = 0``: exact offset-free tracking of set-point steps; ``Q(0) = G(0)^-1`` for a
        square plant), and the set-point error is then kept within ``spec.settle_tol`` beyond the time grid.  On by
        default: the design's objective is set-point tracking (the ISE of unit set-point steps, paper section 2),
        which the paper requires to hold in steady state; without it the slowest basis coefficient is free and the
        error can drift away after the time grid, where the ISE does not see it.  ``False`` designs without a
        steady-state requirement (e.g. a plant gain that is not of full row rank).
    decay_rate : float, optional
        Every closed-loop pole ``Re(p) <= -decay_rate`` [rad/s] (default the grids' decay guard: Table 1 1e-6
        rad/s, from the plant ``0.01 w_lo``): basis functions with slower poles are not used (for a stable plant the
        closed-loop poles are those of G and of Q).
    spec : design.LoopSpec, optional
        The closed-loop specifications stated once (``u_max``, coupling weight, margin, time grid, check grid,
        decay rate, settling tolerance); keyword arguments given explicitly override it.  The result keeps it
        (:attr:`QParamResult.spec`) and :func:`design.reduce_pi` takes it from there.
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
    kw = dict(weight=weight, basis=basis, time_grid=time_grid, freq_grid=freq_grid, u_max=u_max,
              coupling_weight=coupling_weight, solver=solver, scaling=scaling, method=method, margin=margin,
              integral_action=integral_action, ridge=ridge, dense_omega=dense_omega, refine_factor=refine_factor,
              max_rounds=max_rounds, max_cut_iterations=max_cut_iterations, solver_options=solver_options,
              preset=preset, decay_rate=decay_rate, spec=spec)
    settle_from = 0.0
    rescued = None
    for _ in range(SETTLE_DOUBLINGS + 2):
        try:
            res = _qparam_design(plant, settle_from=settle_from, **kw)
        except _SettleInfeasible as exc:
            # the plant cannot settle to settle_tol by then under the other specifications: require it later
            settle_from = 2.0 * exc.t_on
            last = exc
            continue
        except _NumericalFailure as exc:
            if rescued is not None:
                raise SolverError(f"{exc}; also with the ridge raised to {RIDGE_RESCUE:g}") from None
            if not kw["ridge"] < RIDGE_RESCUE:
                raise
            # every formulation failed numerically: the directions the ISE does not see are regularised more
            rescued = {"ridge_raised_from": float(kw["ridge"]), "ridge": RIDGE_RESCUE, "status": exc.status}
            kw = dict(kw, ridge=RIDGE_RESCUE)
            continue
        if rescued is not None:
            res = dataclasses.replace(res, history=[rescued] + list(res.history))
        return res
    raise SolverError(f"qparam_design: the specifications are infeasible with the settled-error requirement even "
                      f"from t = {last.t_on:.3g} s on ({last}); raise spec settle_tol or pass integral_action=False")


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
    # a basis state no output uses (a coefficient fixed at 0 by the decay rate) is dropped: A is diagonal, so
    # this is exact, and the unused mode does not appear among the closed-loop poles
    keep = np.flatnonzero(np.any(C != 0, axis=0))
    return control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D, name="Q")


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
