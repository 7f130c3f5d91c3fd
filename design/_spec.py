"""The closed-loop specifications of a design, stated once: :class:`LoopSpec`.

:func:`design.qparam_design`, :func:`design.reduce_pi` and :func:`design.check` all take ``spec=`` (and keep their
keyword arguments ``u_max=``, ``coupling_weight=``, ``margin=``, ... which, when given, override the spec's value).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sysid._util import check_nonnegative, check_positive, describe

__all__ = ["LoopSpec"]


@dataclass(frozen=True, eq=False)
class LoopSpec:
    """Closed-loop specifications shared by the design, the PI reduction and the check.

    Attributes
    ----------
    u_max : float
        ``|u_j(t)| <= u_max`` for every unit set-point step, on the whole continuous-time signal (scaled units with
        a scaling; paper eq. 21).
    coupling_weight : float
        Weight of the off-diagonal (coupling) squared errors in the ISE (paper section 4.4: 1/2).
    margin : float
        Robust stability with a margin: ``sigma_max(T) |l| <= 1 - margin`` (0 <= margin < 1).
    time_grid : array or None
        Uniform grid from 0 [s] of the set-point steps of the design (None: from the grids / preset).
    check_omega : array or None
        Dense frequency grid [rad/s] of the robust-stability check (None: from the grids / preset).
    decay_rate : float or None
        Every closed-loop pole has ``Re(p) <= -decay_rate`` [rad/s] (None: the grids' decay guard, Table 1:
        1e-6 rad/s; ``docs/method.md`` §12.2).
    settle_tol : float
        The set-point error must be within ``settle_tol`` of the unit step once the slowest mode allowed by
        *decay_rate* has had one time constant, ``t >= 1 / decay_rate``; the check's step horizon runs until the
        slowest closed-loop mode has decayed to this fraction, ``ln(1 / settle_tol) / decay``.
    """

    u_max: float = 2.0
    coupling_weight: float = 0.5
    margin: float = 0.02
    time_grid: object = None
    check_omega: object = None
    decay_rate: float | None = None
    settle_tol: float = 1e-3

    def __post_init__(self):
        check_positive("u_max", self.u_max)
        check_nonnegative("coupling_weight", self.coupling_weight)
        check_nonnegative("margin", self.margin)
        if self.margin >= 1:
            raise ValueError(f"margin must be < 1, got {self.margin}")
        if self.decay_rate is not None:
            check_nonnegative("decay_rate", self.decay_rate)
        check_positive("settle_tol", self.settle_tol)
        if self.settle_tol >= 1:
            raise ValueError(f"settle_tol must be < 1 (a fraction of the unit step), got {self.settle_tol}")

    def replace(self, **changes) -> "LoopSpec":
        """A copy with *changes*; ``None`` values are ignored (so keyword arguments left at None keep the spec's)."""
        changes = {k: v for k, v in changes.items() if v is not None}
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        def arr(v):
            return None if v is None else [float(np.min(v)), float(np.max(v)), int(np.size(v))]

        return {"u_max": float(self.u_max), "coupling_weight": float(self.coupling_weight),
                "margin": float(self.margin), "time_grid": arr(self.time_grid), "check_omega": arr(self.check_omega),
                "decay_rate": None if self.decay_rate is None else float(self.decay_rate),
                "settle_tol": float(self.settle_tol)}


def as_spec(spec, **overrides) -> LoopSpec:
    """*spec* (None or a :class:`LoopSpec`) with the keyword arguments that were given (not None) applied."""
    if spec is None:
        spec = LoopSpec()
    elif not isinstance(spec, LoopSpec):
        raise TypeError(f"spec must be None or a design.LoopSpec, got {describe(spec)}")
    return spec.replace(**overrides)
