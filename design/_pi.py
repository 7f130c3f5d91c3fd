"""PI controller by frequency-response approximation of a high-order controller K0 (paper section 3).

With ``Delta K = K - K0`` and ``S0 = (I + G K0)^-1``, the closed-loop error is exactly
``T - T0 = S G Delta K S0`` (paper eq. 13); with ``S ~ S0`` it is affine in K, and for ``K(p) = K_p + K_i / s``
(8 real parameters for 2x2) the fit ``sum_k ||Wu (K(p) - K0) Wy||_F^2`` with ``Wu = S0 G``, ``Wy = S0`` (eqs. 14-15)
is a real linear least-squares problem through ``vec(Wu X Wy) = (Wy^T kron Wu) vec(X)``.

Enns' condition ``||S0 G Delta K||_inf < 1`` (eq. 16; Enns 1984; Zhou, Doyle & Glover 1996, ch. 19) guarantees that K
stabilises G when K and K0 have the same number of closed right-half-plane poles.  It is only sufficient, and it is
not always attainable by a PI: the smallest Enns index any PI reaches on the grid is computed exactly (a convex
program in the 8 parameters) and, where it is below ``1 - enns_margin``, the fit is solved with the condition as a
constraint.  Where it is not (``docs/method.md`` §13.3), the result says so with the
index, stability is certified directly (closed-loop poles and the multivariable argument check of :func:`design.check`),
and the 8 parameters are refined on the closed-loop criteria (ISE subject to ``|u| <= u_max``,
``sigma_max(T)|l| <= 1 - margin`` and a minimum decay rate) starting from the approximation.

Caveat (``docs/method.md`` §13): the PI has integrators at s = 0 while K0 of :func:`design.qparam_design` has
near-integrators at ``-eps``; the pole-count premise of Enns' lemma then fails, and below ``eps`` the index grows
without bound.  The index is computed on the fit grid and reported also on the dense grid, where the low-frequency
growth shows.

Grids (``docs/method.md`` §13.1): by default the fit grid, the refinement's time grid, the check grids and the decay
guard follow the plant's time scales (:func:`design.design_grids`), or those of the :class:`design.QParamResult`
passed as K0; ``preset="paper"`` gives the column study's values (50 points on [1e-4, 0.1] rad/s, 0..30000 s on
3001 / 30001 points, dense check on [1e-6, 10] rad/s, decay guard 1e-6 rad/s).
"""
from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.optimize
import control

from sysid._errors import SolverError
from sysid._lti import freqresp
from sysid._util import check_choice, check_nonnegative, check_positive, describe

from ._check import CheckResult, evaluate_loop, loop_units, plot_steps
from ._grids import DesignGrids, resolve_grids
from ._lti import (as_weight, check_continuous_model, check_omega, check_plant, check_scaling, closed_loop,
                   coupling_matrix, foh_matrix, loop_freq, scale_controller, scale_plant, sigma_max, step_states)
from ._lti import check_time_grid as _check_tgrid
from ._qparam import _solve, check_weight_admits_rs
from ._spec import as_spec

__all__ = ["reduce_pi", "PIResult", "pi_statespace"]


def pi_statespace(kp, ki) -> control.StateSpace:
    """``K(s) = K_p + K_i / s`` with one integrator per controller input (n_y states)."""
    kp = np.atleast_2d(np.asarray(kp, dtype=float))
    ki = np.atleast_2d(np.asarray(ki, dtype=float))
    ny = kp.shape[1]
    return control.ss(np.zeros((ny, ny)), np.eye(ny), ki, kp)


def pi_transfer_function(kp, ki, *, inputs=None, outputs=None, name="PI") -> control.TransferFunction:
    """Eq. (22) form ``K_ij(s) = (kp_ij s + ki_ij) / s``."""
    nu, ny = kp.shape
    nums = [[[float(kp[i, j]), float(ki[i, j])] for j in range(ny)] for i in range(nu)]
    dens = [[[1.0, 0.0] for _ in range(ny)] for _ in range(nu)]
    kw = {}
    if inputs is not None:
        kw["inputs"] = inputs
    if outputs is not None:
        kw["outputs"] = outputs
    return control.tf(nums, dens, name=name, **kw)


@dataclass(eq=False)
class PIResult:
    """Result of :func:`reduce_pi`; numbers refer to the scaled loop when a scaling was given (:attr:`units`).

    Attributes
    ----------
    controller : control.TransferFunction
        The PI in the units of the plant as passed, eq. (22) form ``K_ij = kp_ij (s + a_ij) / s``.
    kp, ki, a : ndarray
        Unscaled gains (``a = ki / kp``, the PI zeros [rad/s]); ``kp_scaled``, ``ki_scaled`` for the scaled loop.
    enns_index : float
        ``max_w sigma_max(S0 G (K - K0))`` of the returned PI on :attr:`enns_omega`.
    enns_index_fit : float
        The same for the frequency-response fit (before any refinement).
    enns_index_min : float or None
        The smallest index any PI reaches on the grid (None if not computed, ``stability != "enns"``).
    enns_met : bool
        Whether the returned PI satisfies Enns' condition (``enns_index < 1``).
    stage : str
        ``"enns-constrained fit"``, ``"fit"`` or ``"refined"`` (what produced :attr:`controller`).
    method : str
        ``"reduced"`` (an approximation of K0) or ``"tuned"`` (refined on the closed-loop criteria; property).
    fit_cost : float
        ``sum_k ||Wu (K - K0) Wy||_F^2`` of the returned PI on :attr:`omega` (``fit_cost_fit`` for the fit).
    check, check_fit, check_K0, reference_check : CheckResult
        :func:`design.check`-style reports (same grids, same units) of the returned PI, of the fit, of K0 and of the
        optional reference controller (e.g. the paper's eq. 22).
    grids : DesignGrids
        The grids used (fit frequencies, time grids, dense check, decay guard).
    poles, ise, u_peak, rs_index : shortcuts into :attr:`check`.
    """

    controller: control.TransferFunction
    kp: np.ndarray
    ki: np.ndarray
    kp_scaled: np.ndarray
    ki_scaled: np.ndarray
    enns_index: float
    enns_index_fit: float
    enns_index_min: float | None
    enns_met: bool
    enns_omega: np.ndarray
    stage: str
    fit_cost: float
    fit_cost_fit: float
    omega: np.ndarray
    check: CheckResult
    check_fit: CheckResult
    check_K0: CheckResult | None
    reference_check: CheckResult | None
    units: str
    weights: str
    stability: str
    u_max: float
    margin: float
    time: float
    refine_info: dict = field(default_factory=dict)
    grids: DesignGrids | None = None

    @property
    def a(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.ki / self.kp

    @property
    def method(self) -> str:
        """``"reduced"`` when the PI is the frequency-response approximation of K0 (with or without Enns'
        constraint), ``"tuned"`` when its 8 parameters were refined on the closed-loop criteria (ISE, ``|u|``,
        robust stability, decay rate): then it is a closed-loop tuning started from the approximation, not a
        reduction of K0."""
        return "tuned" if self.stage == "refined" else "reduced"

    @property
    def poles(self) -> np.ndarray:
        return self.check.poles

    @property
    def ise(self) -> float:
        return self.check.ise

    @property
    def u_peak(self) -> float:
        return self.check.u_peak

    @property
    def rs_index(self):
        return self.check.rs_index

    @property
    def stable(self) -> bool:
        return self.check.stable

    def as_dict(self) -> dict:
        d = {
            "units": self.units, "method": self.method, "stage": self.stage, "weights": self.weights,
            "stability": self.stability, "max_real_pole": float(self.check.spectral_abscissa),
            "kp": self.kp.tolist(), "ki": self.ki.tolist(), "a": self.a.tolist(),
            "kp_scaled": self.kp_scaled.tolist(), "ki_scaled": self.ki_scaled.tolist(),
            "enns_index": self.enns_index, "enns_index_fit": self.enns_index_fit,
            "enns_index_min": self.enns_index_min, "enns_met": self.enns_met,
            "enns_omega_range": [float(self.enns_omega[0]), float(self.enns_omega[-1])],
            "fit_cost": self.fit_cost, "fit_cost_fit": self.fit_cost_fit, "time": self.time,
            "check": self.check.as_dict(), "check_fit": self.check_fit.as_dict(),
            "refine": self.refine_info,
            "grids": None if self.grids is None else self.grids.as_dict(),
        }
        if self.check_K0 is not None:
            d["check_K0"] = self.check_K0.as_dict()
            d["ise_ratio_to_K0"] = self.check.ise / self.check_K0.ise
        if self.reference_check is not None:
            d["reference_check"] = self.reference_check.as_dict()
        return d

    def summary(self) -> str:
        def row(c: CheckResult, enns):
            rs = "-" if c.rs_index is None else f"{c.rs_index:.3f}"
            en = "-" if enns is None else f"{enns:.3g}"
            return (f"  {c.name:<22s} {str(c.stable):<6s} {c.spectral_abscissa:>10.3g} {c.u_peak:>7.3f} "
                    f"{c.ise:>9.1f} {rs:>7s} {en:>7s}")

        kp = np.array2string(self.kp, precision=4, suppress_small=False)
        a = np.array2string(self.a, precision=4)
        lines = [
            (f"PI tuned in closed loop (method 'tuned': SLSQP on ISE, |u|, robust stability and decay rate, started "
             f"from the approximation of K0; not a reduction of K0) ({self.units})" if self.method == "tuned" else
             f"PI reduced from K0 (method 'reduced': frequency-response approximation, eqs. 13-16) ({self.units})"),
            f"  weights {self.weights!r}, stability {self.stability!r}; result from: {self.stage}",
            f"  K_ij(s) = kp_ij (s + a_ij)/s, unscaled: kp = {kp.replace(chr(10), '')}, a = {a.replace(chr(10), '')}",
            f"  Enns index max sigma(S0 G (K - K0)) on [{self.enns_omega[0]:.3g}, {self.enns_omega[-1]:.3g}] rad/s: "
            f"fit {self.enns_index_fit:.3g}, returned PI {self.enns_index:.3g}"
            + ("" if self.enns_index_min is None else f", smallest reachable by a PI {self.enns_index_min:.3g}")
            + (" -> condition met" if self.enns_met else " -> condition NOT met; stability certified directly"),
            self._premise_line(),
            f"  {'controller':<22s} {'stable':<6s} {'max Re p':>10s} {'|u|pk':>7s} {'ISE':>9s} {'rs':>7s} {'Enns':>7s}",
        ]
        if self.check_K0 is not None:
            lines.append(row(self.check_K0, None))
        lines.append(row(self.check_fit, self.enns_index_fit))
        lines.append(row(self.check, self.enns_index))
        if self.reference_check is not None:
            lines.append(row(self.reference_check, self.refine_info.get("reference_enns_index")))
        if self.check_K0 is not None:
            lines.append(f"  ISE ratio to K0: {self.check.ise / self.check_K0.ise:.3f}")
        if self.grids is not None:
            lines.append(f"  {self.grids.describe()}")
        for n in self.refine_info.get("solver_notes", []):
            lines.append(f"  note (solver): {n}")
        seen = set()
        for c in (self.check_K0, self.check_fit, self.check, self.reference_check):
            for n in ([] if c is None else c.notes):
                if (c.name, n) not in seen:
                    seen.add((c.name, n))
                    lines.append(f"  note ({c.name}): {n}")
        return "\n".join(lines)

    def _premise_line(self) -> str:
        p = self.refine_info.get("enns_premise")
        if not p:
            return "  (Enns premise not evaluated)"
        return (f"  Enns' lemma premise (same number of closed-RHP controller poles): K0 has "
                f"{p['K0_closed_rhp_poles']}, the PI {p['PI_closed_rhp_poles']} (integrators) -> "
                + ("holds" if p["same_count"] else "does NOT hold, so the index is a heuristic here; "
                   "stability is certified directly"))

    def to_dataframe(self) -> pd.DataFrame:
        """One row per controller evaluated (K0, fit, returned PI, reference) with the check's figures."""
        rows = []
        for c, en in ((self.check_K0, None), (self.check_fit, self.enns_index_fit), (self.check, self.enns_index),
                      (self.reference_check, self.refine_info.get("reference_enns_index"))):
            if c is None:
                continue
            d = c.as_dict()
            rows.append({"controller": c.name, "stable": d["stable"], "spectral_abscissa": d["spectral_abscissa"],
                         "u_peak": d["u_peak"], "ise": d["ise"], "rs_index": d["rs_index"],
                         "peak_S": d["peak_S"], "delay_tolerated": d["delay_tolerated"], "enns_index": en})
        return pd.DataFrame(rows)

    def plot(self, ax=None, **kw):
        """Paper Fig. 7 style: set-point steps of K0, the returned PI and the reference (if any)."""
        curves = []
        for c in (self.check_K0, self.check, self.reference_check):
            if c is not None:
                curves.append((c.t, c.y, c.u, c.name))
        kw.setdefault("units", loop_units(self.check.units))
        return plot_steps(curves, ax=ax, **kw)


def _kron_stack(Wu, Wy):
    nw = Wu.shape[0]
    return np.stack([np.kron(Wy[w].T, Wu[w]) for w in range(nw)])


def _vecF(X):
    """Column-major vec of each matrix in a stack (n_w, p, q) -> (n_w, p*q)."""
    return np.swapaxes(X, 1, 2).reshape(X.shape[0], -1)


def _unvecF(v, p, q):
    return v.reshape(q, p).T


def reduce_pi(plant, K0, *, omega=None, weights="paper", stability="enns", scaling=None, weight=None,
              u_max=None, coupling_weight=None, margin=None, enns_margin=0.02, enns_omega=None, refine="auto",
              time_grid=None, check_time_grid=None, dense_omega=None, min_decay=None, reference=None,
              solver=None, max_refine_iterations=200, preset=None, spec=None) -> PIResult:
    """PI controller ``K_p + K_i/s`` per element approximating K0 in the closed loop (paper eqs. 13-16).

    Parameters
    ----------
    plant : python-control model
        The (stable or not) plant the loop is closed around, SISO or MIMO, physical units with *scaling*; a
        sampled plant is replaced by its continuous-time equivalent (inverse zero-order hold).
    K0 : python-control model or QParamResult
        The high-order continuous-time controller (unscaled, same units as *plant*, n_u x n_y).  A
        :class:`design.QParamResult` supplies its controller, and its scaling and grids (design time grid, finer
        check grid, design frequencies, dense grid, decay guard) where they are not given.
    omega : array, optional
        Fit frequencies [rad/s].  Default: the design frequencies of the grids (*preset*): from the plant,
        ``[w_lo / 10, 10 w_hi]`` around the band of its poles, dead time and weight crossover
        (:func:`design.design_grids`); Table 1: the paper's 50 log-spaced points on [1e-4, 0.1].
    weights : {"paper", "none"}
        ``"paper"``: ``Wu = S0 G``, ``Wy = S0`` (eq. 15); ``"none"``: plain ``||K - K0||_F`` fit.
    stability : {"enns", "direct", "none"}
        ``"enns"``: impose ``max sigma(S0 G Delta K) <= 1 - enns_margin`` on the grid when a PI can meet it;
        ``"direct"``: unconstrained fit, stability certified directly; ``"none"``: unconstrained fit, no refinement.
    scaling : (L, R) or None
        Eq. (18), ``L`` n_y x n_y and ``R`` n_u x n_u (other dimensions are an error); specifications and reported
        numbers refer to the scaled loop.
    weight : optional
        Uncertainty bound ``l_Delta`` for the robust-stability index (see :func:`design.check`).
    u_max, coupling_weight, margin : float
        Closed-loop specifications of the refinement: ``|u| <= u_max``, ISE coupling weight,
        ``sigma_max(T)|l| <= 1 - margin``.
    enns_omega : array, optional
        Grid of the Enns index (default: the fit grid *omega*); the index on the dense grid is reported too
        (``refine_info["enns_index_dense"]``).
    refine : {"auto", True, False}
        Refine the 8 parameters on the closed-loop criteria: "auto" when Enns' condition is not met or the fit
        misses a specification (stability, ``u_max``, robust stability).
    time_grid : array, optional
        Grid of the refinement's step responses (FOH ISE).  Default from the plant: ten slowest time constants plus
        the dead time, step a fifth of the fastest; Table 1: 0..30000 s, 3001 points.
    check_time_grid : array, optional
        Grid of the reported checks (trapezoidal ISE), by default 10 times finer than *time_grid*'s default
        (Table 1: 0..30000 s, 30001 points, the paper's reference).
    dense_omega : array, optional
        Dense robust-stability grid of the refinement and the checks.  Default from the plant: 1000 times below
        and above its band; Table 1: 2000 points on [1e-6, 10] rad/s.  Extended (and reported) where the largest
        ``sigma_max(T)|l|`` of K0 lies at an end of it.
    min_decay : float, optional
        Refinement constraint ``max Re(poles) <= -min_decay`` [rad/s].  Default from the plant: ``0.01 w_lo``;
        Table 1: 1e-6.
    reference : python-control model, optional
        Another n_u x n_y controller (e.g. :func:`sysid.paper.pi_controller` for the column) evaluated the same
        way for comparison.
    preset : None, "plant", "paper" or design.DesignGrids
        Where the defaults of the grids and of *min_decay* come from: the plant (default; or the grids of a
        :class:`design.QParamResult` given as K0), the column study's Table 1 ("paper"), or given grids.

    Returns
    -------
    PIResult

    References
    ----------
    Paper section 3, eqs. (13)-(16); Engell (1988); Enns (1984); Zhou, Doyle & Glover (1996) ch. 19;
    ``docs/method.md`` §13.
    """
    from ._lti import unwrap_result

    plant = unwrap_result("plant", plant)
    import cvxpy as cp

    t_start = time.perf_counter()
    from ._qparam import QParamResult

    if spec is None and isinstance(K0, QParamResult) and K0.spec is not None:
        # the design's specifications, stated once (its time grid comes with K0 below, as K0.t)
        spec = dataclasses.replace(K0.spec, time_grid=None)
    spec = as_spec(spec, u_max=u_max, coupling_weight=coupling_weight, margin=margin, check_omega=dense_omega,
                   decay_rate=min_decay, time_grid=time_grid)
    dense_omega, min_decay, time_grid = spec.check_omega, spec.decay_rate, spec.time_grid
    explicit = any(v is not None for v in (omega, time_grid, check_time_grid, dense_omega, min_decay))
    if isinstance(K0, QParamResult):
        # the design's own grids and scaling, unless given
        if scaling is None:
            scaling = K0.scaling
        if time_grid is None:
            time_grid = K0.t
        if check_time_grid is None:
            check_time_grid = K0.check.t
        if preset is None and K0.grids is not None:
            preset = K0.grids
        K0 = K0.controller
    G, dt = check_plant("plant", plant)
    K0m = check_continuous_model("K0", K0)
    ny, nu = G.noutputs, G.ninputs
    if K0m.ninputs != ny or K0m.noutputs != nu:
        raise ValueError(f"K0 must be {nu}x{ny} (plant inputs x plant outputs), got {K0m.noutputs}x{K0m.ninputs}")
    L, R = check_scaling(scaling, ny, nu)
    Kr = None
    if reference is not None:
        Kr = check_continuous_model("reference", reference)
        if Kr.ninputs != ny or Kr.noutputs != nu:
            raise ValueError(f"reference must be {nu}x{ny} (plant inputs x plant outputs) like K0, got "
                             f"{Kr.noutputs}x{Kr.ninputs}")
    weights = check_choice("weights", weights, {"paper", "none"})
    stability = check_choice("stability", stability, {"enns", "direct", "none"})
    if refine not in ("auto", True, False):
        raise ValueError(f"refine must be 'auto', True or False, got {describe(refine)}")
    u_max = check_positive("u_max", spec.u_max)
    cw = check_nonnegative("coupling_weight", spec.coupling_weight)
    margin = check_nonnegative("margin", spec.margin)
    enns_margin = check_nonnegative("enns_margin", enns_margin)
    W = as_weight(weight)
    grids = resolve_grids(preset, plant, W)
    check_weight_admits_rs(W, grids, "reduce_pi")
    omega_limit = grids.omega_limit if dt is None else np.pi / dt
    min_decay = check_nonnegative("min_decay", grids.min_decay if min_decay is None else min_decay)
    w_fit = grids.freq_grid() if omega is None else check_omega("omega", omega, None)
    w_enns = w_fit.copy() if enns_omega is None else check_omega("enns_omega", enns_omega, None)
    w_dense = grids.dense_omega() if dense_omega is None else check_omega("dense_omega", dense_omega, None)
    t_ref, h_ref = _check_tgrid(grids.time_grid() if time_grid is None else time_grid)
    t_chk = grids.check_time_grid() if check_time_grid is None else check_time_grid
    units = "as given" if scaling is None else "scaled loop Gs = L G R, Ks = R^-1 K L^-1 (eq. 18)"
    solver = solver or "CLARABEL"

    Gs = scale_plant(G, L, R)
    K0s = scale_controller(K0m, L, R, "K0")
    # K0's check first: its dense grid (extended if K0's largest sigma(T)|l| is at an end) serves every later step
    check_K0 = evaluate_loop(Gs, K0s, name="K0", weight=W, t=t_chk, omega=w_dense, coupling_weight=cw, units=units,
                             omega_limit=omega_limit, settle_tol=spec.settle_tol)
    w_dense = check_K0.omega

    # ---- frequency data ---------------------------------------------------------------------------------------
    def fr(w):
        Gf = freqresp(Gs, w)
        K0f = freqresp(K0s, w)
        S0, _, _ = loop_freq(Gf, K0f)
        return Gf, K0f, S0

    Gf, K0f, S0 = fr(w_fit)
    if weights == "paper":
        Wu, Wy = S0 @ Gf, S0
    else:
        Wu = np.broadcast_to(np.eye(ny), (w_fit.size, ny, ny)).astype(complex)
        Wy = np.broadcast_to(np.eye(ny), (w_fit.size, ny, ny)).astype(complex)
    M = _kron_stack(Wu, Wy)                                   # (n_w, ny*ny, nu*ny)
    s = 1j * w_fit
    A_fit = np.concatenate([M, M / s[:, None, None]], axis=2)  # columns: vec(Kp), vec(Ki) (column-major)
    b_fit = np.einsum("wij,wj->wi", M, _vecF(K0f))
    # parameter scaling: Ki enters with 1/omega; scale its columns to the grid's geometric centre
    wc = float(np.sqrt(w_fit[0] * w_fit[-1]))
    psc = np.concatenate([np.ones(nu * ny), np.full(nu * ny, wc)])
    Ar = np.vstack([A_fit.real.reshape(-1, 2 * nu * ny), A_fit.imag.reshape(-1, 2 * nu * ny)]) * psc[None, :]
    br = np.concatenate([b_fit.real.ravel(), b_fit.imag.ravel()])

    def params_to_k(theta):
        v = theta * psc
        kp = _unvecF(v[:nu * ny], nu, ny)
        ki = _unvecF(v[nu * ny:], nu, ny)
        return kp, ki

    def k_to_params(kp, ki):
        return np.concatenate([_vecF(kp[None])[0], _vecF(ki[None])[0]]) / psc

    def fit_cost(theta):
        return float(np.sum((Ar @ theta - br) ** 2))

    # Enns operator on its grid: S0 G (Kp + Ki/s - K0)
    Ge, K0e, S0e = fr(w_enns)
    SG = S0e @ Ge
    se = 1j * w_enns

    def enns(kp, ki):
        dK = kp[None] + ki[None] / se[:, None, None] - K0e
        return float(np.max(sigma_max(SG @ dK)))

    # premise of Enns' lemma: K and K0 with the same number of closed right-half-plane poles (``docs/method.md`` §13)
    k0_poles = np.linalg.eigvals(np.asarray(K0s.A, dtype=float)) if K0s.nstates else np.zeros(0)
    n_rhp_k0 = int(np.sum(k0_poles.real >= 0))
    premise = {"K0_closed_rhp_poles": n_rhp_k0, "PI_closed_rhp_poles": ny,
               "K0_rhp_poles": [[float(p.real), float(p.imag)] for p in k0_poles[k0_poles.real >= 0]],
               "same_count": n_rhp_k0 == ny}

    theta_fit = np.linalg.lstsq(Ar, br, rcond=None)[0]
    enns_fit = enns(*params_to_k(theta_fit))
    enns_min = None
    th_min_start = None
    stage = "fit"
    theta = theta_fit
    info = {"fit_unconstrained_enns_index": enns_fit, "enns_premise": premise}

    if stability == "enns":
        # exact convex programme in the 8 parameters: sigma_max of the real embedding at each grid point,
        # on a subset of the Enns grid, refined by adding the worst dense points
        sub = np.unique(np.linspace(0, w_enns.size - 1, min(w_enns.size, 200)).astype(int))
        th = cp.Variable(theta.size)
        gam = cp.Variable()

        # S0 G (Kp + Ki/s - K0) = SG (sum_p theta_p psc_p E_p) - SG K0, E_p the unit matrix of parameter p
        n_th = theta.size
        Ep = np.zeros((n_th, nu, ny))
        for p in range(n_th):
            col, row = divmod(p % (nu * ny), nu)
            Ep[p, row, col] = psc[p]
        kp_part = np.einsum("wij,pjk->wikp", SG, Ep[:nu * ny])                    # (n_w, ny, ny, 4)
        ki_part = np.einsum("wij,pjk->wikp", SG / se[:, None, None], Ep[nu * ny:])
        Bth = np.concatenate([kp_part, ki_part], axis=3)                          # (n_w, ny, ny, n_th)
        base = -SG @ K0e

        def enns_cons(idx, bound):
            Em = np.zeros((idx.size, 2 * ny, 2 * ny, n_th))
            E0 = np.zeros((idx.size, 2 * ny, 2 * ny))
            B_, b_ = Bth[idx], base[idx]
            Em[:, :ny, :ny], Em[:, :ny, ny:], Em[:, ny:, :ny], Em[:, ny:, ny:] = B_.real, -B_.imag, B_.imag, B_.real
            E0[:, :ny, :ny], E0[:, :ny, ny:], E0[:, ny:, :ny], E0[:, ny:, ny:] = b_.real, -b_.imag, b_.imag, b_.real
            n2 = 4 * ny * ny
            big = Em.reshape(idx.size * n2, n_th) @ th + E0.ravel()
            return [cp.sigma_max(cp.reshape(big[m * n2:(m + 1) * n2], (2 * ny, 2 * ny), order="C")) <= bound
                    for m in range(idx.size)]

        idx = sub
        for _ in range(6):
            pr = cp.Problem(cp.Minimize(gam), enns_cons(idx, gam))
            _solve_checked(pr, solver, "the Enns-index programme", info)
            th_min = np.asarray(th.value, float)
            th_min_start = th_min
            kp_, ki_ = params_to_k(th_min)
            dK = kp_[None] + ki_[None] / se[:, None, None] - K0e
            vals = sigma_max(SG @ dK)
            worst = int(np.argmax(vals))
            if vals[worst] <= float(gam.value) * (1 + 1e-4) or worst in idx:
                break
            idx = np.union1d(idx, [worst])
        enns_min = float(np.max(vals))
        info["enns_min_parameters_kp_scaled"] = kp_.tolist()
        if enns_min < 1 - enns_margin:
            bound = 1 - enns_margin
            for _ in range(6):
                pr = cp.Problem(cp.Minimize(cp.sum_squares(Ar @ th - br)), enns_cons(idx, bound))
                _solve_checked(pr, solver, "the Enns-constrained fit", info)
                theta_c = np.asarray(th.value, float)
                kp_, ki_ = params_to_k(theta_c)
                dK = kp_[None] + ki_[None] / se[:, None, None] - K0e
                vals = sigma_max(SG @ dK)
                worst = int(np.argmax(vals))
                if vals[worst] < 1 or worst in idx:
                    break
                idx = np.union1d(idx, [worst])
            theta = theta_c
            stage = "enns-constrained fit"

    kp_s, ki_s = params_to_k(theta)
    chk_kw = dict(weight=W, t=t_chk, omega=w_dense, coupling_weight=cw, units=units, omega_limit=omega_limit,
                  settle_tol=spec.settle_tol)
    check_fit = evaluate_loop(Gs, pi_statespace(kp_s, ki_s), name=f"PI ({stage})", **chk_kw)
    enns_stage = enns(kp_s, ki_s)
    fit_cost_stage = fit_cost(theta)

    def meets(c: CheckResult) -> bool:
        ok = c.stable and c.spectral_abscissa <= -min_decay and c.u_peak <= u_max * (1 + 1e-6)
        if W is not None:
            ok = ok and c.rs_index < 1 - margin * 0.5
        return bool(ok)

    do_refine = refine is True or (refine == "auto" and stability != "none"
                                   and (not (enns_stage < 1) or not meets(check_fit)))
    def merit(c: CheckResult):
        # prefer: all specifications met, then closed-loop stable, then the smaller ISE
        return (meets(c), c.stable and c.spectral_abscissa < 0, -c.ise if np.isfinite(c.ise) else -np.inf)

    final = check_fit
    if do_refine:
        # starts: the approximation itself, then (only if that refinement misses a specification) the PI of
        # smallest Enns index
        starts = [("fit", theta)]
        if th_min_start is not None:
            starts.append(("smallest Enns index", th_min_start))
        info["refine_runs"] = []
        best = (merit(check_fit), theta, "fit" if stage == "fit" else stage, check_fit)
        for label, th0 in starts:
            theta_r, rinfo = _refine(Gs, th0, params_to_k, W, t_ref, h_ref, w_dense, u_max, cw, margin, min_decay,
                                     max_refine_iterations, grids.head_factor)
            rinfo["start"] = label
            info["refine_runs"].append(rinfo)
            kp_r, ki_r = params_to_k(theta_r)
            chk_r = evaluate_loop(Gs, pi_statespace(kp_r, ki_r), name="PI (tuned)", **chk_kw)
            if merit(chk_r) > best[0]:
                best = (merit(chk_r), theta_r, "refined", chk_r)
            if meets(chk_r):
                break
        _, theta, stage, final = best
        kp_s, ki_s = params_to_k(theta)
        if stage != "refined":
            info["refinement_rejected"] = True
    if not meets(final):
        warnings.warn("reduce_pi: the returned PI does not meet every specification (see summary())",
                      RuntimeWarning, stacklevel=2)
    kp_u = R @ kp_s @ L
    ki_u = R @ ki_s @ L
    K = pi_transfer_function(kp_u, ki_u, inputs=[f"e_{o}" for o in G.output_labels],
                             outputs=list(G.input_labels), name="PI")
    enns_final = enns(kp_s, ki_s)
    # the same index on the dense grid (it grows without bound below the fit band: see the module notes)
    Gd_, K0d_, S0d_ = fr(w_dense)
    SGd = S0d_ @ Gd_
    info["enns_index_dense"] = float(np.max(sigma_max(
        SGd @ (kp_s[None] + ki_s[None] / (1j * w_dense)[:, None, None] - K0d_))))
    info["enns_dense_omega_range"] = [float(w_dense[0]), float(w_dense[-1])]
    ref_chk = None
    if reference is not None:
        Krs = scale_controller(Kr, L, R, "reference")
        ref_chk = evaluate_loop(Gs, Krs, name=getattr(reference, "name", None) or "reference", **chk_kw)
        Krf = freqresp(Krs, w_enns)
        info["reference_enns_index"] = float(np.max(sigma_max(SG @ (Krf - K0e))))
        info["reference_enns_index_dense"] = float(np.max(sigma_max(SGd @ (freqresp(Krs, w_dense) - K0d_))))
    return PIResult(controller=K, kp=kp_u, ki=ki_u, kp_scaled=kp_s, ki_scaled=ki_s, enns_index=enns_final,
                    enns_index_fit=enns_stage, enns_index_min=enns_min, enns_met=bool(enns_final < 1),
                    enns_omega=w_enns, stage=stage, fit_cost=fit_cost(theta), fit_cost_fit=fit_cost_stage,
                    omega=w_fit, check=final, check_fit=check_fit, check_K0=check_K0, reference_check=ref_chk,
                    units=units, weights=weights, stability=stability, u_max=u_max, margin=margin,
                    time=time.perf_counter() - t_start, refine_info=info,
                    grids=_grids_used(grids, t_ref, w_fit, w_dense, min_decay, explicit))


def _solve_checked(problem, solver, what: str, info: dict) -> str:
    """Solve a convex programme of the reduction with *solver*, then SCS where *solver* ends other than
    ``"optimal"``.  An end that is still not optimal but has a solution is recorded in ``info["solver_notes"]``
    with its status (the PI it gives is evaluated exactly afterwards, so its figures hold; only its optimality is
    in doubt); no solution at all is a :class:`sysid.SolverError` naming the statuses."""
    import cvxpy as cp

    tried = []
    for sv in dict.fromkeys([solver, "SCS"]):
        if sv not in cp.installed_solvers():
            continue
        st = _solve(problem, sv, {})
        tried.append(f"{sv}: {st}")
        if st == "optimal":
            return st
    if problem.variables()[0].value is None or not str(problem.status).startswith("optimal"):
        raise SolverError(f"reduce_pi: {what} failed ({'; '.join(tried)})")
    info.setdefault("solver_notes", []).append(
        f"{what} ended '{problem.status}' ({'; '.join(tried)}): its result is used, and evaluated exactly, but it "
        "may not be the optimum")
    return problem.status


def _grids_used(grids: DesignGrids, t, w_fit, w_dense, min_decay, explicit: bool) -> DesignGrids:
    out = grids.replace(t_final=float(t[-1]), n_t=int(t.size), min_decay=float(min_decay),
                        omega=(float(w_fit[0]), float(w_fit[-1]), int(w_fit.size)),
                        dense=(float(w_dense[0]), float(w_dense[-1]), int(w_dense.size)))
    if explicit and not out.same_as(grids) and "some values given explicitly" not in out.notes:
        out = dataclasses.replace(out, notes=out.notes + ("some values given explicitly",))
    return out


def _refine(Gs, theta0, params_to_k, W, t, h, w_dense, u_max, cw, margin, min_decay, max_iter, head_factor=1):
    """SLSQP on the 8 PI parameters: min FOH ISE s.t. |u| <= u_max, rs <= 1 - margin, max Re(pole) <= -min_decay."""
    ny = Gs.noutputs
    Gf = freqresp(Gs, w_dense)
    wmag = W(w_dense) if W is not None else None
    c = coupling_matrix(ny, cw)
    dg, od = foh_matrix(t.size, h)
    u_guard = 1e-3
    n_head = min(t.size - 1, 20) * head_factor + 1
    cache = {}

    def evaluate(theta):
        key = theta.tobytes()
        if key in cache:
            return cache[key]
        kp, ki = params_to_k(theta)
        K = pi_statespace(kp, ki)
        A, B, Cy, Dy, Cu, Du = closed_loop(Gs, K)
        sa = float(np.max(np.linalg.eigvals(A).real))
        if sa >= 0:
            # unstable: the finite-horizon figures are meaningless; keep the constraint informative
            out = (1e6 * (1 + sa), -1e3, -1e3, -sa - min_decay)
            cache[key] = out
            return out
        X = step_states(A, B, t.size, h)
        y = np.einsum("ij,njk->nik", Cy, X) + Dy[None]
        u = np.einsum("ij,njk->nik", Cu, X) + Du[None]
        e = np.eye(ny)[None] - y
        ise = float(np.sum(c * (np.einsum("n,nik->ik", dg, e * e) + 2 * np.einsum("n,nik->ik", od, e[:-1] * e[1:]))))
        upk = float(np.max(np.abs(u)))
        if head_factor > 1:
            # the PI's input peaks early (u(0+) = kp, then the integral term): the first samples are also
            # evaluated on a finer grid, as the reported check is
            Xh = step_states(A, B, n_head, h / head_factor)
            upk = max(upk, float(np.max(np.abs(np.einsum("ij,njk->nik", Cu, Xh) + Du[None]))))
        upk *= 1 + u_guard                               # guard: the report re-checks on a finer grid
        if wmag is not None:
            Kf = kp[None] + ki[None] / (1j * w_dense)[:, None, None]
            _, T, _ = loop_freq(Gf, Kf)
            rs = float(np.max(sigma_max(T) * wmag))
            g_rs = (1 - margin) - rs
        else:
            g_rs = 1.0
        out = (ise, u_max - upk, g_rs, -sa - min_decay)
        cache[key] = out
        return out

    f0 = evaluate(theta0)
    # objective scaled by its starting value; the decay slack by 1/min_decay (1e6 for Table 1's 1e-6 rad/s)
    scale = abs(f0[0]) if 0 < abs(f0[0]) < 1e5 else (1.0 if f0[0] == 0 else 1e3)
    dscale = 1.0 / min_decay if min_decay > 0 else 1e6
    cons = [{"type": "ineq", "fun": lambda th, k=k: evaluate(th)[k] * (dscale if k == 3 else 1.0)} for k in (1, 2, 3)]
    res = scipy.optimize.minimize(lambda th: evaluate(th)[0] / scale, theta0, method="SLSQP", constraints=cons,
                                  options={"maxiter": max_iter, "ftol": 1e-7})
    theta = np.asarray(res.x, float)
    fin = evaluate(theta)
    info = {"refine_method": "SLSQP", "refine_success": bool(res.success), "refine_message": str(res.message),
            "refine_iterations": int(res.nit), "refine_evaluations": len(cache),
            "refine_ise_foh": fin[0], "refine_constraints": {"u_max_minus_u_peak": fin[1], "rs_slack": fin[2],
                                                              "decay_slack": fin[3]}}
    return theta, info
