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

from dataclasses import dataclass

import math

import numpy as np
import control

from ._util import check_finite_array, check_nonnegative, check_positive

__all__ = ["delay_bound", "delay_weight", "delay_cover", "DelayCover"]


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
    # python-control forbids '.' in system names: 12.5 s -> "12p5"
    return control.tf(num, den, name=f"delay_weight_{th:g}s_order{order}".replace(".", "p"))


@dataclass(frozen=True)
class DelayCover:
    """How a delay weight covers the exact bound on a frequency grid (ratios ``|w(j omega)| / l_theta(omega)``).

    ``min_ratio < 1`` means the weight *under*-bounds (does not cover) by ``underbound = 1 - min_ratio``;
    ``overbound = max_ratio - 1`` is the conservatism.
    """

    theta_max: float
    order: int
    min_ratio: float
    max_ratio: float
    omega_min_ratio: float
    omega_max_ratio: float
    n_omega: int

    @property
    def covers(self) -> bool:
        return self.min_ratio >= 1.0 - 1e-9

    @property
    def underbound(self) -> float:
        return max(0.0, 1.0 - self.min_ratio)

    @property
    def overbound(self) -> float:
        return max(0.0, self.max_ratio - 1.0)

    def summary(self) -> str:
        verdict = "covers" if self.covers else f"UNDER-bounds by {100 * self.underbound:.1f} %"
        return (f"delay weight order {self.order}, theta_max = {self.theta_max:g} s: {verdict} the exact bound on "
                f"{self.n_omega} frequencies; ratio |w|/l in [{self.min_ratio:.4f} (omega = "
                f"{self.omega_min_ratio:.3g}), {self.max_ratio:.4f} (omega = {self.omega_max_ratio:.3g})] rad/s")


def delay_cover(theta_max, order: int = 3, omega=None, *, gain_uncertainty: float = 0.0) -> DelayCover:
    """Measure how :func:`delay_weight` covers :func:`delay_bound` (default grid: 1e4 log-spaced points with
    ``omega theta_max`` from 1e-4 to 1e2, i.e. from far below the delay's corner to far above it).

    Since ``l_theta`` is non-decreasing in ``theta``, covering the bound for ``theta_max`` covers every
    ``|exp(-j omega theta) - 1|`` with ``theta <= theta_max``.  Order 1 reports its known under-bound of about
    18 % (ratio 0.823 near ``omega theta_max = 2.57``); order 3 covers with about 2 % over-bound.
    """
    from ._lti import freqresp

    th = check_positive("theta_max", theta_max)
    w = (np.logspace(math.log10(1e-4 / th), math.log10(1e2 / th), 10000) if omega is None
         else check_finite_array("omega", omega, ndim=1))
    if np.any(w <= 0):
        raise ValueError("omega must be > 0 rad/s")
    W = delay_weight(th, order, gain_uncertainty=gain_uncertainty)
    mag = np.abs(freqresp(W, w)[:, 0, 0])
    ratio = mag / delay_bound(w, th)
    i, j = int(np.argmin(ratio)), int(np.argmax(ratio))
    return DelayCover(theta_max=th, order=int(order), min_ratio=float(ratio[i]), max_ratio=float(ratio[j]),
                      omega_min_ratio=float(w[i]), omega_max_ratio=float(w[j]), n_omega=int(w.size))
