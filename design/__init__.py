"""design: robust low-order controllers from a sysid model and its uncertainty weight.

The second step of the paper (robust low-order PI design for a pilot reactive distillation column): first the best
controller achievable under the specifications, then the PI controller that behaves like it.

* :func:`qparam_design` -> :class:`QParamResult` -- multiobjective design with a finite-dimensional Youla
  parameter for a *stable* plant (paper section 2, Table 1; ``docs/method.md`` §12): FOH ISE to unit set-point steps,
  ``|u(t)| <= u_max`` on the whole time grid, robust stability ``max_w sigma_max(T) |l_Delta| < 1``; K0 as a
  python-control ``StateSpace``.
* :func:`reduce_pi` -> :class:`PIResult` -- PI controller ``K_p + K_i / s`` by frequency-response approximation of
  K0 with ``Wu = S0 G``, ``Wy = S0`` (paper eqs. 13-16; ``docs/method.md`` §13), Enns' sufficient stability condition
  where the PI structure can meet it, otherwise direct certification and refinement on the closed-loop criteria.
* :func:`check` -> :class:`CheckResult` -- one report of a closed loop: poles and a multivariable argument check,
  set-point steps, ISE, peak |u|, ``sigma_max(T) |l|`` on a dense grid, sensitivity peaks, largest delay tolerated.
* :class:`LoopSpec` -- the closed-loop specifications stated once (``u_max``, coupling weight, margin, time grid,
  check grid, decay rate, settling tolerance), taken by ``spec=`` of all three functions above.
* :func:`design_grids` -> :class:`DesignGrids` -- the default grids (set-point steps, design and fit frequencies,
  dense check, Youla basis range, decay guard), derived from the plant's time scales: its slowest and fastest poles,
  its dead time, the frequency where the uncertainty bound reaches 1, and ``pi / dt`` for a sampled plant
  (``docs/method.md`` §12.2, §13.1).  :data:`PAPER_TABLE1` holds the column study's Table 1 values instead; every
  function takes ``preset="paper"`` for them.

Plants may be SISO or MIMO, transfer functions or state space, continuous or sampled (a sampled plant is replaced by
its exact continuous-time equivalent, the inverse of the zero-order hold); controllers are continuous-time.

Units (``docs/method.md`` §1, convention B): plant and controllers are passed and returned in the same (physical) units;
with ``scaling=(L, R)`` (paper eq. 18, :func:`sysid.paper.scaling`) every specification and every reported number
refers to the scaled loop ``Gs = L G R``, ``Ks = R^-1 K L^-1``.  Without a scaling the loop is used as given.
"""
from __future__ import annotations

from ._check import CheckResult, check, nyquist_count
from ._grids import PAPER_TABLE1, DesignGrids, design_grids, plant_time_scales
from ._qparam import QBasis, QParamResult, qparam_design
from ._pi import PIResult, pi_statespace, reduce_pi
from ._spec import LoopSpec

__all__ = ["qparam_design", "QParamResult", "QBasis", "reduce_pi", "PIResult", "pi_statespace", "check",
           "CheckResult", "nyquist_count", "design_grids", "plant_time_scales", "DesignGrids", "PAPER_TABLE1",
           "LoopSpec"]
