"""Time and frequency grids, the Youla basis range and the decay guard of a design: from the plant, or Table 1.

Every grid of the design package has a default that follows the plant's own time scales (``docs/method.md`` §12.2
for the grids of the Q design, §13.1 for the fit grid of the PI reduction, §13.4 for the check):

* the **time scales** are the magnitudes of the plant's poles (for a sampled model, of the poles of its
  continuous-time equivalent, ``ln(z) / dt``): the slowest ``w_slow`` and the fastest ``w_fast`` [rad/s]; a known
  dead time ``theta`` (the model file's ``io_delay``, which is not inside the model; for a sampled model every pole
  at ``z = 0`` adds one sample) counts as a time constant too, and so does the frequency ``w_c`` at which the
  uncertainty bound ``|l|`` first reaches 1 (no controller can be robustly faster than that);
* the **band** is ``[w_lo, w_hi]`` with ``w_lo = min(w_slow, w_c)`` and ``w_hi = max(w_fast, w_c, 1/theta)``;
  for a sampled model every frequency is limited to ``pi / dt``;
* **steps** run over ``t_final = 10 (1/w_lo + theta)`` (ten slowest time constants plus the dead time, rounded up
  to two significant digits) with the step ``h = 1 / (5 w_hi)`` (a fifth of the fastest time constant; Table 1
  has about the same ratio), at least 201 and at most 4001 points; the checks use a grid 10 times finer;
* **Youla basis** poles log-spaced on ``[w_lo, 10 w_hi]`` (every basis lag settles within the step horizon, so
  the ISE determines its coefficient; at most ``pi / dt``), 16 functions, near-integrator pole ``eps = 1e-3 w_lo``;
* **design and fit frequencies** on ``[w_lo / 10, 10 w_hi]`` (15 points per decade, 50 to 200 points);
* **dense robust-stability check** on ``[w_lo / 1000, 1000 w_hi]`` (250 points per decade, 2000 to 4000 points);
  when the largest ``sigma_max(T)|l|`` falls on an end of it, the design and the check extend the grid there (2
  decades at a time, up to 3 times, never beyond ``pi / dt``), and the check says so if it stays at the end;
* **decay guard** of the PI refinement ``max Re(poles) <= -0.01 w_lo``; the refinement also evaluates ``|u|`` over
  its first 20 steps on a 10 times finer grid (a PI's input peaks there, between the samples of the step grid).

A plant ``k`` times faster gets every frequency ``k`` times higher and every time ``k`` times shorter.
:data:`PAPER_TABLE1` holds the pilot column study's values instead (Table 1: 0..30000 s on 3001 points, 50
frequencies on 1e-4..0.1 rad/s, basis on 1e-6..0.1 rad/s, dense check 2000 points on 1e-6..10 rad/s, decay guard
1e-6 rad/s); pass ``preset="paper"`` to use them.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import control

from sysid._lti import is_discrete
from sysid._util import check_finite_array, check_int, check_positive, describe

__all__ = ["DesignGrids", "PAPER_TABLE1", "design_grids", "plant_time_scales", "resolve_grids"]

#: limits of the plant-derived grids
N_T_MIN, N_T_MAX = 201, 4001


@dataclass(frozen=True)
class DesignGrids:
    """The grids of a design: set-point steps, design / fit frequencies, dense check, Youla basis range, decay guard.

    Build one with :func:`design_grids` (from the plant's time scales) or use :data:`PAPER_TABLE1`; pass it as
    ``preset=`` to :func:`design.qparam_design`, :func:`design.reduce_pi` or :func:`design.check`.  Arguments given
    explicitly to those functions (``time_grid``, ``freq_grid``, ``omega``, ``dense_omega``, ``basis``,
    ``min_decay``) take precedence.

    Attributes
    ----------
    t_final, n_t : float, int
        Steps on ``np.linspace(0, t_final, n_t)`` [s]; the checks use ``check_factor`` times finer.
    omega : (lo, hi, n)
        Design frequencies of the robust-stability constraint and fit frequencies of the PI [rad/s], log-spaced.
    dense : (lo, hi, n)
        Dense robust-stability check grid [rad/s], log-spaced.
    w_min, w_max, eps, nb : Youla basis (``docs/method.md`` §12.1): poles on ``[w_min, w_max]``, ``1/(s + eps)``.
    min_decay : float
        The PI refinement keeps ``max Re(closed-loop poles) <= -min_decay`` [rad/s].
    head_factor : int
        The PI refinement evaluates ``|u|`` over the first 20 steps also on a grid this many times finer (where a
        PI's input peaks); 1 evaluates the step grid only, as the column study's procedure (Table 1 preset) does.
    omega_limit : float or None
        Upper frequency limit ``pi / dt`` of a sampled plant (None for continuous time).
    source : str
        Where the values come from (``"plant"`` or ``"paper"``).
    time_scales : dict or None
        The plant's time scales the values were derived from (:func:`plant_time_scales`).
    notes : tuple of str
        Anything the user should know about the grids (e.g. a time grid limited in size).
    """

    t_final: float
    n_t: int
    omega: tuple
    dense: tuple
    w_min: float
    w_max: float
    eps: float
    nb: int = 16
    check_factor: int = 10
    min_decay: float = 1e-6
    head_factor: int = 10
    omega_limit: float | None = None
    source: str = "plant"
    time_scales: dict | None = field(default=None, compare=False)
    notes: tuple = ()

    # ---- arrays -------------------------------------------------------------------------------------------------
    def time_grid(self) -> np.ndarray:
        """Design / refinement step grid ``0..t_final`` on ``n_t`` points."""
        return np.linspace(0.0, float(self.t_final), int(self.n_t))

    def check_time_grid(self) -> np.ndarray:
        """The grid ``check_factor`` times finer (reported checks)."""
        return np.linspace(0.0, float(self.t_final), (int(self.n_t) - 1) * int(self.check_factor) + 1)

    def freq_grid(self) -> np.ndarray:
        lo, hi, n = self.omega
        return np.logspace(np.log10(lo), np.log10(hi), int(n))

    def dense_omega(self) -> np.ndarray:
        lo, hi, n = self.dense
        return np.logspace(np.log10(lo), np.log10(hi), int(n))

    def basis(self) -> dict:
        return {"nb": int(self.nb), "w_min": float(self.w_min), "w_max": float(self.w_max), "eps": float(self.eps)}

    # ---- changes --------------------------------------------------------------------------------------------------
    def same_as(self, other: "DesignGrids", rtol: float = 1e-9) -> bool:
        """Equal values (to *rtol*) of every grid, basis and guard field."""
        a, b = self.as_dict(), other.as_dict()
        for k in ("t_final", "n_t", "check_factor", "min_decay", "head_factor", "omega_limit"):
            x, y = a[k], b[k]
            if (x is None) != (y is None) or (x is not None and not math.isclose(x, y, rel_tol=rtol)):
                return False
        pairs = list(zip(a["omega"], b["omega"])) + list(zip(a["dense"], b["dense"])) + \
            [(a["basis"][k], b["basis"][k]) for k in a["basis"]]
        return all(math.isclose(x, y, rel_tol=rtol) for x, y in pairs)

    def replace(self, **changes) -> "DesignGrids":
        """A copy with *changes* (``None`` values are ignored).  A new ``t_final`` without ``n_t`` keeps the step.

        ``omega`` / ``dense`` may be given as ``(lo, hi, n)`` with ``None`` entries, which keep the current value.
        """
        changes = {k: v for k, v in changes.items() if v is not None}
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"DesignGrids has no field(s) {sorted(unknown)}")
        if "t_final" in changes and "n_t" not in changes:
            h = self.t_final / (self.n_t - 1)
            changes["n_t"] = max(2, int(math.ceil(changes["t_final"] / h * (1 - 1e-12))) + 1)
        for key in ("omega", "dense"):
            if key in changes:
                old = getattr(self, key)
                new = tuple(o if v is None else v for o, v in zip(old, changes[key]))
                changes[key] = new
        out = dataclasses.replace(self, **changes)
        _validate(out)
        return out

    # ---- reports --------------------------------------------------------------------------------------------------
    def as_dict(self) -> dict:
        d = {"source": self.source, "t_final": float(self.t_final), "n_t": int(self.n_t),
             "check_factor": int(self.check_factor), "omega": [float(self.omega[0]), float(self.omega[1]),
                                                               int(self.omega[2])],
             "dense": [float(self.dense[0]), float(self.dense[1]), int(self.dense[2])],
             "basis": self.basis(), "min_decay": float(self.min_decay), "head_factor": int(self.head_factor),
             "omega_limit": None if self.omega_limit is None else float(self.omega_limit),
             "notes": list(self.notes)}
        if self.time_scales is not None:
            d["time_scales"] = {k: (None if v is None else float(v)) for k, v in self.time_scales.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "DesignGrids":
        """Inverse of :meth:`as_dict` (e.g. the grids stored in a controller file's ``meta.design``)."""
        try:
            b = d["basis"]
            out = cls(t_final=float(d["t_final"]), n_t=int(d["n_t"]), omega=tuple(d["omega"]),
                      dense=tuple(d["dense"]), w_min=float(b["w_min"]), w_max=float(b["w_max"]),
                      eps=float(b["eps"]), nb=int(b["nb"]), check_factor=int(d.get("check_factor", 10)),
                      min_decay=float(d["min_decay"]), head_factor=int(d.get("head_factor", 10)),
                      omega_limit=d.get("omega_limit"),
                      source=str(d.get("source", "plant")), time_scales=d.get("time_scales"),
                      notes=tuple(d.get("notes", ())))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a description of design grids ({exc!r})") from None
        _validate(out)
        return out

    def describe(self) -> str:
        ts = self.time_scales
        if self.source == "paper":
            head = "the column study's Table 1 (preset 'paper')"
        elif ts:
            parts = [f"slowest pole {ts['omega_slow']:.3g} rad/s", f"fastest {ts['omega_fast']:.3g} rad/s"] \
                if ts.get("omega_slow") is not None else ["no plant poles"]
            if ts.get("dead_time"):
                parts.append(f"dead time {ts['dead_time']:.3g} s")
            if ts.get("omega_weight") is not None:
                parts.append(f"|l| = 1 at {ts['omega_weight']:.3g} rad/s")
            if ts.get("omega_limit") is not None:
                parts.append(f"limit pi/dt = {ts['omega_limit']:.3g} rad/s")
            head = "the plant (" + ", ".join(parts) + ")"
        else:
            head = self.source
        h = self.t_final / (self.n_t - 1)
        text = (f"grids from {head}: steps 0..{self.t_final:.4g} s on {self.n_t} points (h = {h:.3g} s), "
                f"design frequencies {int(self.omega[2])} on [{self.omega[0]:.3g}, {self.omega[1]:.3g}] rad/s, "
                f"dense check {int(self.dense[2])} on [{self.dense[0]:.3g}, {self.dense[1]:.3g}] rad/s")
        for n in self.notes:
            text += f"; {n}"
        return text


def _validate(g: DesignGrids) -> None:
    check_positive("t_final", g.t_final)
    check_int("n_t", g.n_t, minimum=2)
    check_int("check_factor", g.check_factor, minimum=1)
    check_int("head_factor", g.head_factor, minimum=1)
    check_int("basis nb", g.nb, minimum=3)
    for name in ("omega", "dense"):
        v = getattr(g, name)
        if len(v) != 3:
            raise ValueError(f"{name} must be (lo, hi, n), got {describe(v)}")
        lo, hi, n = v
        check_positive(f"{name} lower end", lo)
        check_positive(f"{name} upper end", hi)
        check_int(f"{name} points", n, minimum=1)
        if hi < lo:
            raise ValueError(f"{name} upper end must be >= its lower end, got [{lo}, {hi}] rad/s")
    for name in ("w_min", "w_max", "eps"):
        check_positive(f"basis {name}", getattr(g, name))
    if g.w_max < g.w_min:
        raise ValueError(f"basis w_max must be >= w_min, got {g.w_max} < {g.w_min}")


#: the pilot column study's Table 1 (paper section 4.4): steps 0..30000 s on 3001 points (checks on 30001), 50
#: design frequencies on [1e-4, 0.1] rad/s, dense check 2000 points on [1e-6, 10] rad/s, basis w on [1e-6, 0.1]
#: rad/s (nb = 16, eps = 1e-9), PI decay guard 1e-6 rad/s
PAPER_TABLE1 = DesignGrids(t_final=30000.0, n_t=3001, omega=(1e-4, 0.1, 50), dense=(1e-6, 10.0, 2000),
                           w_min=1e-6, w_max=0.1, eps=1e-9, nb=16, check_factor=10, min_decay=1e-6,
                           head_factor=1, omega_limit=None, source="paper")


def _dead_time(dead_time) -> float:
    if dead_time is None:
        return 0.0
    d = check_finite_array("dead_time", dead_time)
    if np.any(d < 0):
        raise ValueError(f"dead_time must be >= 0 s, got {d.tolist()!r}")
    return float(np.max(d)) if d.size else 0.0


def _weight_crossover(W, lo_hint, hi_hint):
    """Lowest frequency where ``|l|`` rises to 1 (None if it never does, or is >= 1 everywhere on the scan)."""
    if W is None:
        return None
    # a scan aligned on decades (100 points per decade) over the plant's band +- 8 decades, then a root in log w
    a = math.floor(math.log10(lo_hint)) - 8
    b = math.ceil(math.log10(hi_hint)) + 8
    w = np.logspace(a, b, 100 * (b - a) + 1)
    m = W(w)
    above = np.flatnonzero(m >= 1.0)
    if above.size == 0 or above[0] == 0:
        return None
    k = int(above[0])
    x0, x1 = math.log(w[k - 1]), math.log(w[k])
    f = lambda x: math.log(max(float(W(np.array([math.exp(x)]))[0]), 1e-300))  # noqa: E731
    try:
        import scipy.optimize

        return float(math.exp(scipy.optimize.brentq(f, x0, x1, xtol=1e-12)))
    except ValueError:  # pragma: no cover - the scan brackets the root by construction
        return float(w[k])


def plant_time_scales(plant, weight=None, *, dead_time=None) -> dict:
    """The time scales the default grids are derived from (module notes; ``docs/method.md`` §12.2).

    Parameters
    ----------
    plant : python-control StateSpace or TransferFunction
        Continuous or sampled model.
    weight : optional
        Uncertainty bound ``l`` (anything :func:`design.check` accepts); gives ``omega_weight``, the lowest
        frequency where ``|l|`` reaches 1.
    dead_time : float or array, optional
        Known dead times [s] that are not inside the model (e.g. a model file's ``io_delay``); the largest counts.

    Returns
    -------
    dict
        ``omega_slow``, ``omega_fast`` (smallest / largest pole magnitude [rad/s], None for a static plant),
        ``dead_time`` [s], ``omega_weight`` [rad/s] or None, ``omega_limit`` (``pi / dt`` or None),
        ``omega_lo``, ``omega_hi`` (the band) and ``dt``.
    """
    from ._lti import as_weight, to_statespace

    if not isinstance(plant, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f"plant must be a python-control StateSpace or TransferFunction, got {describe(plant)}")
    ss = to_statespace(plant)
    theta = _dead_time(dead_time)
    A = np.asarray(ss.A, dtype=float)
    lam = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    dt = None
    limit = None
    if is_discrete(plant):
        if plant.dt is True:
            raise ValueError("plant has an unspecified sample time (dt=True); give it a numeric dt")
        dt = float(plant.dt)
        limit = math.pi / dt
        at0 = np.abs(lam) < 1e-12
        theta += float(np.sum(at0)) * dt          # dead-time samples: at most this much delay
        lam = np.log(lam[~at0].astype(complex)) / dt
    mag = np.abs(lam)
    mag = mag[mag > 1e-300]
    w_slow = float(mag.min()) if mag.size else None
    w_fast = float(mag.max()) if mag.size else None
    if limit is not None and w_fast is not None:
        w_fast = min(w_fast, limit)
        w_slow = min(w_slow, w_fast)
    hints = [v for v in (w_slow, w_fast, (1.0 / theta) if theta > 0 else None, limit) if v]
    W = as_weight(weight)
    w_c = _weight_crossover(W, min(hints), max(hints)) if (W is not None and hints) else None
    if W is not None and not hints:
        w_c = _weight_crossover(W, 1e-6, 1e6)
    lo_c = [v for v in (w_slow, w_c) if v]
    hi_c = [v for v in (w_fast, w_c, (1.0 / theta) if theta > 0 else None) if v]
    if not lo_c:
        lo_c = hi_c
    if not hi_c:
        raise ValueError("no time scale can be derived: the plant has no dynamics (no poles away from s = 0, no "
                         "dead time) and the weight never reaches |l| = 1; pass the grids (time_grid, freq_grid, "
                         "...) or preset='paper'")
    w_lo, w_hi = min(lo_c), max(hi_c)
    if limit is not None:
        w_hi = min(w_hi, limit)
        w_lo = min(w_lo, w_hi)
    return {"omega_slow": w_slow, "omega_fast": w_fast, "dead_time": theta, "omega_weight": w_c,
            "omega_limit": limit, "omega_lo": w_lo, "omega_hi": w_hi, "dt": dt}


def _round_up_2(x: float) -> float:
    """*x* rounded up to two significant digits."""
    e = math.floor(math.log10(x)) - 1
    m = 10.0 ** e
    return math.ceil(x / m * (1 - 1e-12)) * m


def _points(lo, hi, per_decade, n_min, n_max) -> int:
    dec = math.log10(hi / lo) if hi > lo else 0.0
    return int(min(max(math.ceil(per_decade * dec * (1 - 1e-12)), n_min), n_max))


def design_grids(plant, weight=None, *, dead_time=None) -> DesignGrids:
    """Default grids, basis range and decay guard derived from the plant's time scales (see the module notes).

    Parameters
    ----------
    plant : python-control StateSpace or TransferFunction
        The plant (continuous or sampled; physical or scaled units, the time scales are the same).
    weight : optional
        Uncertainty bound ``l``; its crossover ``|l| = 1`` joins the time scales.
    dead_time : float or array, optional
        Known dead times [s] not inside the model (a model file's ``io_delay``).

    Returns
    -------
    DesignGrids

    Notes
    -----
    With ``[w_lo, w_hi]`` the band of :func:`plant_time_scales` and ``theta`` the dead time: steps over
    ``10 (1/w_lo + theta)`` s (two significant digits, rounded up) with the step ``1 / (5 w_hi)``, 201..4001
    points; basis on ``[w_lo, 10 w_hi]``, ``eps = 1e-3 w_lo``; design frequencies on ``[w_lo/10, 10 w_hi]``;
    dense check on ``[w_lo/1000, 1000 w_hi]``; decay guard ``0.01 w_lo``; everything at most ``pi / dt`` for a
    sampled plant.  ``docs/method.md`` §12.2 and §13.1 describe where each grid is used; :data:`PAPER_TABLE1`
    has the column study's values.
    """
    ts = plant_time_scales(plant, weight, dead_time=dead_time)
    lo, hi, theta, limit = ts["omega_lo"], ts["omega_hi"], ts["dead_time"], ts["omega_limit"]

    def cap(w):
        return w if limit is None else min(w, limit)

    notes = []
    t_final = _round_up_2(10.0 * (1.0 / lo + theta))
    w_max = cap(10.0 * hi)
    w_min = min(lo, w_max)
    h = 1.0 / (5.0 * hi)
    n_t = int(math.ceil(t_final / h * (1 - 1e-12))) + 1
    if n_t > N_T_MAX:
        notes.append(f"time grid limited to {N_T_MAX} points (step {t_final / (N_T_MAX - 1):.3g} s, coarser than "
                     f"a fifth of the fastest time constant, {h:.3g} s; pass time_grid to refine it)")
    n_t = int(min(max(n_t, N_T_MIN), N_T_MAX))
    o_lo, o_hi = lo / 10.0, cap(10.0 * hi)
    d_lo, d_hi = lo / 1000.0, cap(1000.0 * hi)
    if limit is not None and o_hi <= o_lo:
        o_lo = o_hi / 10.0
    if limit is not None and d_hi <= d_lo:
        d_lo = d_hi / 1000.0
    return DesignGrids(t_final=t_final, n_t=n_t, omega=(o_lo, o_hi, _points(o_lo, o_hi, 15, 50, 200)),
                       dense=(d_lo, d_hi, _points(d_lo, d_hi, 250, 2000, 4000)), w_min=w_min, w_max=w_max,
                       eps=1e-3 * lo, nb=16, check_factor=10, min_decay=0.01 * lo, omega_limit=limit,
                       source="plant", time_scales=ts, notes=tuple(notes))


def resolve_grids(preset, plant, weight=None) -> DesignGrids:
    """``preset`` as :class:`DesignGrids`: None or ``"plant"`` derive from *plant* (and *weight*), ``"paper"`` is
    :data:`PAPER_TABLE1`, a :class:`DesignGrids` is used as given."""
    if preset is None or (isinstance(preset, str) and preset == "plant"):
        return design_grids(plant, weight)
    if isinstance(preset, str) and preset == "paper":
        return PAPER_TABLE1
    if isinstance(preset, DesignGrids):
        return preset
    raise ValueError(f"preset must be None, 'plant', 'paper' or a design.DesignGrids, got {describe(preset)}")
