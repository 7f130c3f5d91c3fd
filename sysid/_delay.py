"""Uncertain transport delay as output-multiplicative uncertainty (Lundström's weights).

A delay ``theta`` in ``[0, theta_max]`` multiplies the plant by ``exp(-j w theta)``; as multiplicative error
``exp(-j w theta) - 1`` it is bounded by ``l_theta(w) = 2 sin(w theta_max / 2)`` for ``w theta_max < pi`` and by 2
beyond (Skogestad & Postlethwaite, *Multivariable Feedback Control*, 2nd ed. 2005, §7.4.3, eqs. (7.26)-(7.27), after
Lundström 1994).  The rational weights of that section:

* order 1: ``w_I(s) = ((1 + r_k/2) theta_max s + r_k) / ((theta_max/2) s + 1)``, which *under*-bounds the exact bound
  by up to about 18 % (minimum ratio 0.823 near ``w theta_max = 2.57``, for ``r_k = 0``);
* order 3: ``w_I(s) (s^2 (theta_max/2.363)^2 + 2*0.838 (theta_max/2.363) s + 1) /
  (s^2 (theta_max/2.363)^2 + 2*0.685 (theta_max/2.363) s + 1)``, which covers it everywhere for ``r_k = 0``.

The paper (section 4.4) uses ``theta_max = 170 s``.
"""
from __future__ import annotations

import numpy as np
import control

from ._util import check_finite_array, check_nonnegative, check_positive

__all__ = ["delay_bound", "delay_weight"]


def delay_bound(omega, theta_max) -> np.ndarray:
    """Exact bound ``max_{0<=theta<=theta_max} |exp(-j omega theta) - 1|`` at each *omega* [rad/s].

    Equals ``2 sin(omega theta_max / 2)`` for ``omega theta_max < pi`` and 2 beyond.
    """
    theta_max = check_positive("theta_max", theta_max)
    omega = check_finite_array("omega", omega)
    if np.any(omega < 0):
        raise ValueError("omega must be >= 0 rad/s")
    x = omega * theta_max
    return np.where(x < np.pi, 2.0 * np.sin(np.minimum(x, np.pi) / 2.0), 2.0)


def delay_weight(theta_max, order: int = 3, *, gain_uncertainty: float = 0.0) -> control.TransferFunction:
    """Lundström's rational weight for an uncertain delay up to *theta_max* seconds.

    Parameters
    ----------
    theta_max : float
        Largest delay [s], > 0.
    order : {1, 3}
        1: the first-order weight (under-bounds the exact bound by up to ~18 % when ``gain_uncertainty = 0``);
        3: Lundström's third-order weight, which covers the exact bound at every frequency.
    gain_uncertainty : float
        Relative gain uncertainty ``r_k`` >= 0 combined with the delay (0 for a pure delay).

    Returns
    -------
    control.TransferFunction
        Continuous-time SISO weight ``w(s)`` with ``|w(j w)| >= |exp(-j w theta) - 1|`` (order 3).

    References
    ----------
    Skogestad & Postlethwaite (2005), §7.4.3, eqs. (7.26)-(7.27); Lundström (1994), PhD thesis, NTH Trondheim.
    """
    th = check_positive("theta_max", theta_max)
    rk = check_nonnegative("gain_uncertainty", gain_uncertainty)
    if order not in (1, 3):
        raise ValueError(f"order must be 1 or 3, got {order!r}")
    num = np.array([(1 + rk / 2) * th, rk])
    den = np.array([th / 2, 1.0])
    if order == 3:
        a = th / 2.363
        num = np.polymul(num, [a * a, 2 * 0.838 * a, 1.0])
        den = np.polymul(den, [a * a, 2 * 0.685 * a, 1.0])
    return control.tf(num, den, name=f"delay_weight_{th:g}s_order{order}")
