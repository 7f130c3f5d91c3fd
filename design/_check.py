"""One-report check of a closed loop: stability, step responses, ISE, |u| peak, robust stability, margins.

Used for every controller the package produces and for the paper's printed PI (eq. 22) alike, so that numbers
are always compared "evaluated the same way".
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import control

from sysid._lti import freqresp
from sysid._util import check_nonnegative, check_positive
from sysid._delay import delay_weight

from ._grids import resolve_grids
from ._lti import (as_weight, check_continuous_model, check_omega, check_plant, check_scaling, check_time_grid,
                   closed_loop, coupling_matrix, extend_grid, horizon, located_peak, loop_dc, loop_freq,
                   peak_remainder_bound, scale_controller, scale_plant, sigma_max, step_states, tail_states,
                   weight_at_dc)
from ._spec import as_spec

__all__ = ["check", "CheckResult", "nyquist_count"]

#: reference-check time grid of the column study (column_paper_numbers.json "how": 0..30000 s on 30001 points);
#: the default grid derives from the plant (``preset="paper"`` gives this one)
DEFAULT_T = (30000.0, 30001)

#: times the robust-stability grid is extended (by 2 decades each) when the largest sigma(T)|l| is at one end
MAX_GRID_EXTENSIONS = 3


@dataclass(eq=False)
class CheckResult:
    """Closed-loop report of :func:`check`; every number is in the units of the evaluated loop (:attr:`units`).

    Attributes
    ----------
    stable : bool
        All closed-loop poles in the open left half plane (``spectral_abscissa < 0``) *and* the argument check
        on the dense grid counts no right-half-plane pole.
    poles : ndarray
        Closed-loop eigenvalues (rad/s), slowest first.
    spectral_abscissa : float
        ``max Re(poles)``.
    n_unstable_nyquist : int
        Closed-loop right-half-plane poles counted by the multivariable argument principle from
        ``det(I + G K)(j w)`` on a dense grid (:func:`nyquist_count`); -1 if the count was not an integer.
    t, y, u, e : ndarray
        Time grid [s] and unit set-point step responses, arrays ``(n_samples, n_channels, n_references)``.
    u_peak : float
        ``max |u(t)|`` of the continuous-time input over ``[0, t_horizon]``, all channels and references: the
        samples, plus every extremum between samples located by root finding on the exact derivative
        (:func:`design._lti.located_peak`), and the steady state ``u(inf)`` in closed form (then
        :attr:`t_u_peak` is inf); for an unstable loop the largest sample.
    ise : float
        ``sum_ik c_ik int e_ik^2 dt`` by the trapezoidal rule, ``c_ii = 1``, ``c_ik = coupling_weight``.
    ise_matrix : ndarray
        Unweighted ``int e_ik^2 dt`` per (output i, reference k).
    omega, sigma_T, sigma_S, weight_mag : ndarray
        The dense grid and ``sigma_max(T)``, ``sigma_max(S)``, ``|l(j w)|`` on it.
    rs_index : float or None
        ``max_w sigma_max(T(j w)) |l(j w)|``; robust stability for output-multiplicative uncertainty needs < 1.
    peak_S, peak_T : float
        ``max_w sigma_max(S)``, ``max_w sigma_max(T)`` (and ``omega_peak_S``, ``omega_peak_T``).
    delay_tolerated : float or None
        Largest ``theta_max`` [s] for which Lundström's 3rd-order delay weight alone keeps ``rs_index < 1``.
    rs_at_grid_edge : bool
        The largest ``sigma_max(T)|l|`` lies at an end of the frequency grid even after extending it (or at
        ``pi / dt`` of a sampled plant): the true maximum may be larger (see :attr:`notes`).
    notes : list of str
        What the user should know about the figures (grid extended, maximum at a grid end, ...).
    t_horizon : float or None
        End [s] of the step responses checked beyond the time grid: the slowest closed-loop mode has decayed to
        ``settle_tol`` there, ``max(t_end, ln(1 / settle_tol) / sigma)`` with ``sigma = -max Re(poles)`` (None for
        a loop that is not stable).  :attr:`u_peak` covers ``[0, t_horizon]``.
    e_horizon : float or None
        ``max |e_ik(t_horizon)|``, the set-point error left at the horizon (0 for exact offset-free tracking).
    ise_horizon : float or None
        The ISE over ``[0, t_horizon]`` (:attr:`ise` is over the time grid only, as the paper's reference check).
    u_peak_grid, u_peak_bound, t_u_peak : float or None
        ``max |u|`` at the samples of the time grid; an upper bound of ``max |u(t)|`` on the whole time grid
        interval (end values plus the chord remainder, :func:`design._lti.peak_remainder_bound`); where the peak is.
    sigma_S_dc, sigma_T_dc, rs_dc : float or None
        ``sigma_max(S(0))``, ``sigma_max(T(0))`` and ``sigma_max(T(0)) |l(0)|`` in closed form (``T(0) = Dy - Cy
        A^-1 B`` of the closed loop); :attr:`rs_index` is the larger of the grid's maximum and ``rs_dc``
        (``omega_rs = 0`` when it is the DC value).
    """

    stable: bool
    poles: np.ndarray
    spectral_abscissa: float
    n_unstable_nyquist: int
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    e: np.ndarray
    u_peak: float
    ise: float
    ise_matrix: np.ndarray
    coupling_weight: float
    omega: np.ndarray
    sigma_T: np.ndarray
    sigma_S: np.ndarray
    weight_mag: np.ndarray | None
    rs_index: float | None
    omega_rs: float | None
    peak_S: float
    omega_peak_S: float
    peak_T: float
    omega_peak_T: float
    delay_tolerated: float | None
    units: str
    name: str = "controller"
    extra: dict = field(default_factory=dict)
    rs_at_grid_edge: bool = False
    notes: list = field(default_factory=list)
    t_horizon: float | None = None
    e_horizon: float | None = None
    ise_horizon: float | None = None
    u_peak_grid: float | None = None
    u_peak_bound: float | None = None
    t_u_peak: float | None = None
    sigma_S_dc: float | None = None
    sigma_T_dc: float | None = None
    rs_dc: float | None = None
    settle_tol: float = 1e-3
    loop: tuple | None = field(default=None, repr=False)

    def step_at(self, times):
        """Exact unit set-point step responses at arbitrary *times* [s] (no grid): ``(y, u)``, each
        ``(n_times, n_channels, n_references)``; from the closed loop's state space (zero-order hold over each whole
        time, exact for a step)."""
        from ._lti import zoh

        A, B, Cy, Dy, Cu, Du = self.loop
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if np.any(times < 0) or not np.all(np.isfinite(times)):
            raise ValueError(f"times must be finite and >= 0 s, got {times.tolist()!r}")
        X = np.stack([zoh(A, B, float(tk))[1] for tk in times]) if A.size else np.zeros((times.size, 0, B.shape[1]))
        y = np.einsum("ij,njk->nik", Cy, X) + Dy[None]
        u = np.einsum("ij,njk->nik", Cu, X) + Du[None]
        return y, u

    @property
    def max_real_pole(self) -> float:
        """``max Re(poles)`` [rad/s] (the same as :attr:`spectral_abscissa`)."""
        return float(self.spectral_abscissa)

    def as_dict(self) -> dict:
        """The scalar figures as a plain dict (JSON-ready)."""
        slow = self.poles[:6]
        return {
            "name": self.name, "units": self.units, "stable": bool(self.stable),
            "spectral_abscissa": float(self.spectral_abscissa), "n_unstable_nyquist": int(self.n_unstable_nyquist),
            "slowest_poles": [[float(p.real), float(p.imag)] for p in slow],
            "u_peak": float(self.u_peak), "ise": float(self.ise),
            "ise_matrix": self.ise_matrix.tolist(), "coupling_weight": self.coupling_weight,
            "rs_index": None if self.rs_index is None else float(self.rs_index),
            "omega_rs": None if self.omega_rs is None else float(self.omega_rs),
            "peak_S": float(self.peak_S), "omega_peak_S": float(self.omega_peak_S),
            "peak_T": float(self.peak_T), "omega_peak_T": float(self.omega_peak_T),
            "delay_tolerated": None if self.delay_tolerated is None else float(self.delay_tolerated),
            "t_final": float(self.t[-1]), "n_t": int(self.t.size),
            "omega_range": [float(self.omega[0]), float(self.omega[-1])], "n_omega": int(self.omega.size),
            "rs_at_grid_edge": bool(self.rs_at_grid_edge), "notes": list(self.notes),
            "max_real_pole": float(self.spectral_abscissa), "t_horizon": _opt(self.t_horizon),
            "e_horizon": _opt(self.e_horizon), "ise_horizon": _opt(self.ise_horizon),
            "u_peak_grid": _opt(self.u_peak_grid), "u_peak_bound": _opt(self.u_peak_bound),
            "t_u_peak": _opt(self.t_u_peak), "sigma_S_dc": _opt(self.sigma_S_dc),
            "sigma_T_dc": _opt(self.sigma_T_dc), "rs_dc": _opt(self.rs_dc), "settle_tol": float(self.settle_tol),
        }

    def summary(self) -> str:
        d = self.as_dict()
        p = self.poles[:4]
        poles = ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" if abs(z.imag) > 0 else f"{z.real:.3g}" for z in p)
        lines = [
            f"Closed-loop check of {self.name} ({self.units})",
            f"  stable: {self.stable} (max Re pole {self.spectral_abscissa:.3g} rad/s; argument check: "
            f"{self.n_unstable_nyquist} RHP poles); slowest poles: {poles}",
            f"  unit set-point steps on 0..{self.t[-1]:g} s ({self.t.size} points): peak |u| = {self.u_peak:.4g}, "
            f"ISE = {self.ise:.5g} (coupling weight {self.coupling_weight:g})",
            f"  max sigma(S) = {self.peak_S:.3g} at {self.omega_peak_S:.3g} rad/s; max sigma(T) = {self.peak_T:.3g} "
            f"at {self.omega_peak_T:.3g} rad/s",
        ]
        if self.t_horizon is not None:
            lines.append(f"  beyond the grid, to the horizon {self.t_horizon:.3g} s of the slowest mode: |e| = "
                         f"{self.e_horizon:.3g} at the horizon, ISE = {self.ise_horizon:.5g}, continuous peak |u| = "
                         f"{self.u_peak:.7g} at t = {self.t_u_peak:.4g} s")
            lines.append(f"  at DC (closed form): sigma(S(0)) = {self.sigma_S_dc:.3g}, sigma(T(0)) = "
                         f"{self.sigma_T_dc:.3g}" + ("" if self.rs_dc is None else
                                                     f", sigma(T(0))|l(0)| = {self.rs_dc:.3g}"))
        if self.rs_index is not None:
            lines.append(f"  robust stability: max sigma(T)|l| = {self.rs_index:.4g} at {self.omega_rs:.3g} rad/s "
                         f"({'< 1: robustly stable' if self.rs_index < 1 else '>= 1: NOT certified'}) on "
                         + ("w = 0 and " if self.rs_dc is not None else "")
                         + f"{self.omega.size} points [{self.omega[0]:.3g}, {self.omega[-1]:.3g}] rad/s")
        if self.delay_tolerated is not None:
            lines.append(f"  largest delay tolerated (Lundström 3rd-order weight alone): {d['delay_tolerated']:.4g} s")
        for n in self.notes:
            lines.append(f"  note: {n}")
        return "\n".join(lines)

    def to_dataframe(self) -> pd.DataFrame:
        """Step responses, one row per time sample: columns ``y{i}_r{k}``, ``u{j}_r{k}``."""
        return steps_dataframe(self.t, self.y, self.u)

    def plot(self, ax=None, *, label=None, **kw):
        """Step responses in the paper's Fig. 7 layout: a grid (outputs + inputs) x references; returns the axes.

        Axes are labelled ``[-]`` when the loop was evaluated scaled (eq. 18), else in the plant's units."""
        kw.setdefault("units", loop_units(self.units))
        return plot_steps([(self.t, self.y, self.u, label or self.name)], ax=ax, **kw)


def _opt(x):
    return None if x is None else float(x)


def steps_dataframe(t, y, u) -> pd.DataFrame:
    """Set-point step responses as a table, one row per time sample: columns ``t``, ``y{i}_r{k}``, ``u{j}_r{k}``
    (output i / input j for a unit step on reference k); *y* is (n_t, n_y, n_r), *u* is (n_t, n_u, n_r)."""
    cols = {"t": t}
    for k in range(y.shape[2]):
        for i in range(y.shape[1]):
            cols[f"y{i + 1}_r{k + 1}"] = y[:, i, k]
        for j in range(u.shape[1]):
            cols[f"u{j + 1}_r{k + 1}"] = u[:, j, k]
    return pd.DataFrame(cols)


def loop_units(units: str) -> str | None:
    """Unit of every signal of a loop described by a result's ``units`` text: ``"-"`` for a scaled loop (eq. 18
    makes every signal dimensionless), None for a loop evaluated as given (the plant's own units)."""
    return None if units == "as given" else "-"


def plot_steps(curves, ax=None, *, units=None, **line_kw):
    """Draw step responses ``[(t, y, u, label), ...]`` on a ``(ny + nu) x nr`` grid of axes (created if None).

    *units* labels the signal axes: one unit for all (``"-"`` for a scaled loop), a pair ``(output_units,
    input_units)`` of lists, or None for "output units" / "input units" (the plant's own).
    """
    import matplotlib.pyplot as plt

    t0, y0, u0, _ = curves[0]
    ny, nr = y0.shape[1], y0.shape[2]
    nu = u0.shape[1]
    if units is None:
        y_units, u_units = ["output units"] * ny, ["input units"] * nu
    elif isinstance(units, str):
        y_units, u_units = [units] * ny, [units] * nu
    else:
        y_units, u_units = (list(x) for x in units)
        if len(y_units) != ny or len(u_units) != nu:
            raise ValueError(f"units must give {ny} output and {nu} input units, got {len(y_units)} and "
                             f"{len(u_units)}")
    if ax is None:
        _, ax = plt.subplots(ny + nu, nr, sharex=True, figsize=(4 * nr, 1.8 * (ny + nu)), squeeze=False)
    ax = np.asarray(ax).reshape(ny + nu, nr)
    for t, y, u, label in curves:
        for k in range(nr):
            for i in range(ny):
                ax[i, k].plot(t, y[:, i, k], label=label, **line_kw)
                ax[i, k].set_ylabel(f"y{i + 1}, r{k + 1} step [{y_units[i]}]")
            for j in range(nu):
                ax[ny + j, k].plot(t, u[:, j, k], label=label, **line_kw)
                ax[ny + j, k].set_ylabel(f"u{j + 1}, r{k + 1} step [{u_units[j]}]")
    for k in range(nr):
        ax[-1, k].set_xlabel("time [s]")
    ax[0, 0].legend(fontsize="small")
    return ax


def nyquist_count(G, K, poles_cl=None, *, points_per_decade: int = 100) -> int:
    """Number of closed-loop right-half-plane poles by the multivariable argument principle.

    ``det(I + G K)(s) = det(I + D) chi_cl(s) / chi_ol(s)`` with ``chi`` the characteristic polynomials of the
    closed and open loop.  The phase of ``chi_cl(j w) = chi_ol(j w) det(I + G K)(j w) / det(I + D)`` is followed
    on a dense log grid (refined until no step exceeds pi/4), and for a real polynomial of degree n without roots on
    the axis its increase from ``w = 0+`` to ``w = inf`` is ``(pi/2)(n - 2 n_rhp)`` (Zhou, Doyle & Glover 1996,
    §5.4 generalised Nyquist theorem; Skogestad & Postlethwaite 2005, §4.9).  The loop's own frequency responses
    carry the count; the open-loop poles enter only through ``chi_ol``.  Returns -1 if the count is not an integer
    (a pole on or extremely near the axis).
    """
    Ag, Bg, Cg, Dg = (np.asarray(m, dtype=float) for m in (G.A, G.B, G.C, G.D))
    Ak = np.asarray(K.A, dtype=float)
    lam_ol = np.concatenate([np.linalg.eigvals(Ag) if Ag.size else [], np.linalg.eigvals(Ak) if Ak.size else []])
    if poles_cl is None:
        poles_cl = np.linalg.eigvals(closed_loop(G, K)[0])
    n = len(poles_cl)
    mags = np.abs(np.concatenate([lam_ol, poles_cl]))
    # poles numerically at s = 0 (an integrator realised as +-1e-14) count as at 0: the grid starts above them,
    # where their phase is pi/2 as for an exact integrator
    mags = mags[mags > 1e-10 * (mags.max() if mags.size else 1.0)]
    lo = 1e-3 * (mags.min() if mags.size else 1.0)
    hi = 1e3 * (mags.max() if mags.size else 1.0)
    D = np.asarray(Dg, float) @ np.asarray(K.D, float)
    det0 = np.linalg.det(np.eye(D.shape[0]) + D)
    nd = max(int(np.ceil(np.log10(hi / lo))), 1)
    for ppd in (points_per_decade, 4 * points_per_decade, 16 * points_per_decade):
        w = np.logspace(np.log10(lo), np.log10(hi), nd * ppd + 1)
        Gf = freqresp(G, w)
        Kf = freqresp(K, w)
        dets = np.linalg.det(np.eye(Gf.shape[1])[None] + Gf @ Kf) / det0
        phase = np.sum(np.angle(1j * w[:, None] - lam_ol[None, :]), axis=1) if lam_ol.size else np.zeros(w.size)
        total = phase + np.angle(dets)
        unw = np.unwrap(total)
        if np.max(np.abs(np.diff(unw))) < np.pi / 4:
            break
    # the grid ends leave out at most ~1e-3 rad per root (lo, hi are 1e3 beyond every pole): rounding absorbs it
    delta = unw[-1] - unw[0]
    cnt = (n - 2 * delta / np.pi) / 2
    r = np.rint(cnt)
    if abs(cnt - r) > 0.25:
        return -1
    return int(r)


def _delay_tolerated(sigma_T, omega, *, lo=None, hi=None) -> float:
    """Largest theta with ``max sigma_T |w_theta| < 1`` (Lundström 3rd-order weight), by bisection in log theta.

    The bracket follows the grid: ``[1e-2 / omega_max, 1e1 / omega_min]`` s (at least [1e-3, 1e6] s), beyond which
    the weight is flat on the whole grid.
    """
    w1 = delay_weight(1.0, 3)   # w(s; theta) = w(s theta; 1) for a pure delay (r_k = 0)
    omega = np.asarray(omega, dtype=float)
    lo = min(1e-3, 1e-2 / omega[-1]) if lo is None else lo
    hi = max(1e6, 1e1 / omega[0]) if hi is None else hi

    def f(theta):
        return float(np.max(sigma_T * np.abs(freqresp(w1, omega * theta)[:, 0, 0])))

    if f(hi) < 1:
        return float(hi)
    if f(lo) >= 1:
        return 0.0
    a, b = np.log(lo), np.log(hi)
    for _ in range(60):
        m = 0.5 * (a + b)
        if f(np.exp(m)) < 1:
            a = m
        else:
            b = m
    return float(np.exp(a))


def loop_sigmas(Gs, Ks, omega):
    """``(sigma_max(T), sigma_max(S))`` of the loop on *omega*."""
    S, T, _ = loop_freq(freqresp(Gs, omega), freqresp(Ks, omega))
    return sigma_max(T), sigma_max(S)


def cover_rs_peak(Gs, Ks, weight, omega, *, omega_limit=None, max_extensions=MAX_GRID_EXTENSIONS):
    """``sigma_max(T)``, ``sigma_max(S)`` and ``|l|`` on *omega*, extended where the largest ``sigma_max(T)|l|`` is
    at an end of the grid (2 decades at a time, at most *max_extensions* times, never above *omega_limit*).

    Returns ``(omega, sT, sS, wmag, at_edge, notes)``; ``at_edge`` is True when the largest value is still at an
    end of the (extended) grid.
    """
    omega = np.asarray(omega, dtype=float)
    sT, sS = loop_sigmas(Gs, Ks, omega)
    if weight is None:
        return omega, sT, sS, None, False, []
    wmag = weight(omega)
    extended = False
    capped = False
    for _ in range(max_extensions):
        v = sT * wmag
        k = int(np.argmax(v))
        if omega.size < 3 or 0 < k < omega.size - 1:
            break
        side = "low" if k == 0 else "high"
        new, n = extend_grid(omega, side, limit=omega_limit)
        if n == 0:
            capped = True
            break
        part = new[:n] if side == "low" else new[-n:]
        pT, pS = loop_sigmas(Gs, Ks, part)
        pw = weight(part)
        if side == "low":
            sT, sS, wmag = np.concatenate([pT, sT]), np.concatenate([pS, sS]), np.concatenate([pw, wmag])
        else:
            sT, sS, wmag = np.concatenate([sT, pT]), np.concatenate([sS, pS]), np.concatenate([wmag, pw])
        omega = new
        extended = True
    v = sT * wmag
    k = int(np.argmax(v))
    notes = []
    at_edge = omega.size > 1 and k in (0, omega.size - 1)
    if at_edge:
        end = "lower" if k == 0 else "upper"
        why = (" (pi/dt of the sampled plant: the model says nothing beyond it)" if capped or (
            omega_limit is not None and k == omega.size - 1 and omega[-1] >= omega_limit * (1 - 1e-9)) else "")
        notes.append(f"the largest sigma(T)|l| = {v[k]:.4g} lies at the {end} end of the frequency grid, "
                     f"{omega[k]:.3g} rad/s{why}; it may be larger beyond (pass a wider omega)")
    elif extended:
        notes.append(f"frequency grid extended to [{omega[0]:.3g}, {omega[-1]:.3g}] rad/s ({omega.size} points) "
                     f"so that it contains the largest sigma(T)|l|")
    return omega, sT, sS, wmag, at_edge, notes


def _extend_below(omega, w_lo):
    """*omega* with log-spaced points (same density) prepended down to *w_lo* (unchanged if it already reaches it)."""
    if omega[0] <= w_lo:
        return omega
    per_dec = max((omega.size - 1) / max(np.log10(omega[-1] / omega[0]), 1e-12), 10.0) if omega.size > 1 else 250.0
    n = max(int(np.ceil(per_dec * np.log10(omega[0] / w_lo))), 1)
    return np.concatenate([np.geomspace(w_lo, omega[0], n + 1)[:-1], omega])


def _extend_above(Gs, Ks, weight, omega, sT, sS, wmag, omega_limit, max_extensions=MAX_GRID_EXTENSIONS):
    """Extend the grid upward (2 decades at a time) while ``sigma_max(T)|l|`` at its upper end is not yet below
    1 % of its largest value (the loop has not rolled off under the weight) and *omega_limit* is not reached."""
    for _ in range(max_extensions):
        v = sT * wmag
        if v[-1] < 1e-2 * max(float(np.max(v)), 1e-300):
            break
        new, n = extend_grid(omega, "high", limit=omega_limit)
        if n == 0:
            break
        part = new[-n:]
        pT, pS = loop_sigmas(Gs, Ks, part)
        sT, sS, wmag = np.concatenate([sT, pT]), np.concatenate([sS, pS]), np.concatenate([wmag, weight(part)])
        omega = new
    return omega, sT, sS, wmag


def _steps_to_horizon(A, B, Cy, Dy, Cu, Du, t, h, settle_tol, poles, c):
    """Unit steps on the grid and, for a stable loop, exactly beyond it to the horizon of the slowest mode."""
    X = step_states(A, B, t.size, h)
    y = np.einsum("ij,njk->nik", Cy, X) + Dy[None]
    u = np.einsum("ij,njk->nik", Cu, X) + Du[None]
    e = np.eye(Cy.shape[0])[None] - y
    out = {"y": y, "u": u, "e": e}
    t_h = horizon(poles, t[-1], settle_tol)
    if not np.isfinite(t_h):
        return out
    tt, XT = tail_states(A, B, X[-1], t[-1], t_h)
    eT = np.eye(Cy.shape[0])[None] - (np.einsum("ij,njk->nik", Cy, XT) + Dy[None]) if tt.size else e[-1:]
    t_all = np.concatenate([t, tt])
    X_all = np.concatenate([X, XT]) if tt.size else X
    e_all = np.concatenate([e, eT]) if tt.size else e
    peak, t_pk, _ = located_peak(A, B, Cu, Du, t_all, X_all)
    # beyond the horizon the input tends to its steady state u(inf) = Du - Cu A^-1 B (closed form)
    u_inf = float(np.max(np.abs(Du - Cu @ np.linalg.solve(A, B)))) if A.size else float(np.max(np.abs(Du)))
    if u_inf > peak:
        peak, t_pk = u_inf, np.inf
    bound = float(np.max(np.abs(u))) + peak_remainder_bound(A, B, Cu, X, h)
    ise_tail = float(np.sum(c * np.trapezoid(e_all[t.size - 1:] ** 2, t_all[t.size - 1:], axis=0))) if tt.size \
        else 0.0
    out.update(t_horizon=float(t_all[-1]), e_horizon=float(np.max(np.abs(e_all[-1]))), u_peak=float(peak),
               t_u_peak=float(t_pk), u_peak_bound=bound, ise_tail=ise_tail)
    return out


def evaluate_loop(Gs, Ks, *, weight=None, t=None, omega=None, coupling_weight=0.5, name="controller",
                  units="as given", delay_margin=True, nyquist=True, omega_limit=None, warn=True,
                  settle_tol=1e-3) -> CheckResult:
    """Core of :func:`check` on an already scaled loop (``Gs``, ``Ks`` StateSpace)."""
    t, h = check_time_grid(t)
    A, B, Cy, Dy, Cu, Du = closed_loop(Gs, Ks)
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    poles = poles[np.argsort(-poles.real)]
    sa = float(poles.real.max()) if poles.size else -np.inf
    ncount = nyquist_count(Gs, Ks, poles) if nyquist else -1
    stable = bool(sa < 0 and (ncount == 0 or not nyquist))
    c = coupling_matrix(Cy.shape[0], coupling_weight)
    with np.errstate(over="ignore", invalid="ignore"):      # an unstable loop's steps grow without bound
        st = _steps_to_horizon(A, B, Cy, Dy, Cu, Du, t, h, settle_tol, poles if sa < 0 else [1.0], c)
        y, u, e = st["y"], st["u"], st["e"]
        ise_m = np.trapezoid(e ** 2, t, axis=0)
    ise = float(np.sum(c * ise_m))
    u_grid = float(np.max(np.abs(u)))
    u_peak = st.get("u_peak", u_grid)
    omega = np.asarray(omega, dtype=float)
    dc = {}
    notes = []
    if sa < 0:
        # down to the slowest closed-loop mode (a hundred times below it) and, in closed form, to DC
        slow = float(np.min(np.abs(poles))) if poles.size else omega[0]
        if slow > 0 and omega[0] > slow / 100:
            omega = _extend_below(omega, slow / 100)
            notes.append(f"frequency grid extended down to {omega[0]:.3g} rad/s, a hundred times below the "
                         f"slowest closed-loop pole ({slow:.3g} rad/s); DC evaluated in closed form")
        T0, S0 = loop_dc(A, B, Cy, Dy)
        dc = {"sigma_T_dc": float(sigma_max(T0[None])[0]), "sigma_S_dc": float(sigma_max(S0[None])[0])}
        if weight is not None:
            dc["rs_dc"] = dc["sigma_T_dc"] * weight_at_dc(weight)
    omega, sT, sS, wmag, at_edge, more = cover_rs_peak(Gs, Ks, weight, omega, omega_limit=omega_limit)
    notes += more
    rs = wrs = None
    if weight is not None:
        omega, sT, sS, wmag = _extend_above(Gs, Ks, weight, omega, sT, sS, wmag, omega_limit)
        v = sT * wmag
        k = int(np.argmax(v))
        rs, wrs = float(v[k]), float(omega[k])
        if dc.get("rs_dc") is not None and dc["rs_dc"] > rs:
            rs, wrs = dc["rs_dc"], 0.0
            at_edge = False
        if at_edge and warn:
            warnings.warn(f"{name}: {notes[-1]}", RuntimeWarning, stacklevel=3)
    dtol = _delay_tolerated(sT, omega) if (delay_margin and stable) else None
    kS, kT = int(np.argmax(sS)), int(np.argmax(sT))
    return CheckResult(stable=stable, poles=poles, spectral_abscissa=sa, n_unstable_nyquist=ncount, t=t, y=y, u=u,
                       e=e, u_peak=float(u_peak), ise=ise, ise_matrix=ise_m, coupling_weight=float(coupling_weight),
                       omega=omega, sigma_T=sT, sigma_S=sS, weight_mag=wmag, rs_index=rs, omega_rs=wrs,
                       peak_S=float(sS[kS]), omega_peak_S=float(omega[kS]), peak_T=float(sT[kT]),
                       omega_peak_T=float(omega[kT]), delay_tolerated=dtol, units=units, name=name,
                       rs_at_grid_edge=bool(at_edge), notes=notes, t_horizon=st.get("t_horizon"),
                       e_horizon=st.get("e_horizon"),
                       ise_horizon=None if "ise_tail" not in st else ise + st["ise_tail"], u_peak_grid=u_grid,
                       u_peak_bound=st.get("u_peak_bound"), t_u_peak=st.get("t_u_peak"),
                       sigma_S_dc=dc.get("sigma_S_dc"), sigma_T_dc=dc.get("sigma_T_dc"), rs_dc=dc.get("rs_dc"),
                       settle_tol=float(settle_tol), loop=(A, B, Cy, Dy, Cu, Du))


def check(plant, controller, weight=None, *, scaling=None, time_grid=None, omega=None, coupling_weight=None,
          name=None, preset=None, spec=None) -> CheckResult:
    """Closed-loop report of *controller* on *plant*: stability, set-point steps, ISE, peak |u|, robustness.

    Parameters
    ----------
    plant : control.StateSpace or control.TransferFunction
        SISO or MIMO, continuous time or sampled (a sampled plant is replaced by its exact continuous-time
        equivalent, the inverse of the zero-order hold, and the frequency grid stops at ``pi / dt``).
    controller : control.StateSpace or control.TransferFunction
        Continuous-time controller in the *same* units as *plant*; the loop is ``u = K (r - y)``.
    weight : None, SISO python-control model, FrequencyResponseData or (omega, magnitude)
        Output-multiplicative uncertainty bound ``l_Delta``; gives :attr:`CheckResult.rs_index`.
    scaling : (L, R) or None
        Paper eq. (18): ``ys = L y``, ``us = R^-1 u``, with ``L`` n_y x n_y and ``R`` n_u x n_u (other dimensions are
        an error).  With a scaling the loop is evaluated on ``Gs = L G R``, ``Ks = R^-1 K L^-1`` (``docs/method.md``
        §1, convention B: *plant* and *controller* printed unscaled, specifications on the scaled loop); None
        evaluates the loop as given.
    time_grid : array, optional
        Uniform grid from 0 [s] for the unit set-point steps.  Default: from the plant's time scales (ten slowest
        time constants plus the dead time, step a fiftieth of the fastest; :func:`design.design_grids`), or
        0..30000 s on 30001 points with ``preset="paper"``.
    omega : array, optional
        Dense frequency grid [rad/s].  Default: 1000 times below and above the plant's band, or 2000 points on
        [1e-6, 10] with ``preset="paper"``.  If the largest ``sigma_max(T)|l|`` falls on an end of the grid, the
        grid is extended there (2 decades at a time, up to 3 times); if it is still at the end, the result says
        so (:attr:`CheckResult.rs_at_grid_edge`, a note and a ``RuntimeWarning``).
    coupling_weight : float, optional
        Weight of the off-diagonal (coupling) squared errors in the ISE (paper section 4.4: 1/2; default the
        spec's, 0.5).
    spec : design.LoopSpec, optional
        The closed-loop specifications (coupling weight, check grid ``check_omega``, ``settle_tol`` of the step
        horizon); the keyword arguments given override it.
    preset : None, "plant", "paper" or design.DesignGrids
        Where the default grids come from (``docs/method.md`` §13.4): the plant and the weight (default), the
        column study's Table 1, or given grids.

    Returns
    -------
    CheckResult

    Notes
    -----
    ISE by the trapezoidal rule on the samples (the paper's reference check); the design itself uses the exact
    integral of the piecewise-linear interpolant (:func:`design.qparam_design`).  Step responses are exact at the
    samples (ZOH discretisation of the closed loop is exact for a step).  For a stable loop the steps are followed
    beyond the grid until the slowest closed-loop mode has decayed to ``settle_tol`` (:attr:`CheckResult.t_horizon`,
    the error left there, the ISE to it), and the peak ``|u|`` is that of the continuous-time input over that whole
    interval.  The robust-stability index covers ``w = 0`` (closed form) and a grid reaching a hundred times below
    the slowest closed-loop pole and, upward, until ``sigma_max(T)|l|`` has rolled off to 1 % of its largest value
    (or ``pi / dt``).

    References
    ----------
    ``docs/method.md`` §13.4; Skogestad & Postlethwaite (2005), §8.5 (robust stability with output multiplicative
    uncertainty: ``sigma_max(T) |l| < 1``).

    Examples
    --------
    >>> import numpy as np, sysid, design
    >>> r = design.check(sysid.paper.plant(), sysid.paper.pi_controller(), sysid.delay_weight(170, 3),
    ...                  scaling=sysid.paper.scaling(), time_grid=np.linspace(0, 30000, 3001), preset="paper")
    >>> r.stable, round(r.rs_index, 2)
    (True, 0.68)
    """
    from ._lti import unwrap_result

    plant = unwrap_result("plant", plant)
    G, dt = check_plant("plant", plant)
    K = check_continuous_model("controller", controller)
    if K.ninputs != G.noutputs or K.noutputs != G.ninputs:
        raise ValueError(f"controller must be {G.ninputs}x{G.noutputs} (plant inputs x plant outputs) for "
                         f"the loop u = K (r - y), got {K.noutputs}x{K.ninputs}")
    L, R = check_scaling(scaling, G.noutputs, G.ninputs)
    spec = as_spec(spec, coupling_weight=coupling_weight)
    cw = check_nonnegative("coupling_weight", spec.coupling_weight)
    if omega is None:
        omega = spec.check_omega
    W = as_weight(weight)
    grids = None
    if time_grid is None or omega is None:
        grids = resolve_grids(preset, plant, W)
    t = grids.check_time_grid() if time_grid is None else time_grid
    omega = grids.dense_omega() if omega is None else check_omega("omega", omega, None)
    limit = (None if grids is None else grids.omega_limit) if dt is None else np.pi / dt
    units = "as given" if scaling is None else "scaled loop Gs = L G R, Ks = R^-1 K L^-1 (eq. 18)"
    return evaluate_loop(scale_plant(G, L, R), scale_controller(K, L, R), weight=W, t=t,
                         omega=omega, coupling_weight=cw, units=units, omega_limit=limit, settle_tol=spec.settle_tol,
                         name=name or getattr(controller, "name", None) or "controller")
