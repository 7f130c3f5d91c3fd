"""Uncertainty weights: superposition of bounds, rational covers, and export for any design tool.

* :func:`combine_uncertainty` superposes multiplicative bounds (``docs/method.md`` §11.2): ``rule="product"``
  (default) gives the exact worst case ``(1 + l_m)(1 + l_theta) - 1`` of ``(I + Delta_theta)(I + Delta_m)``,
  ``rule="sum"`` the paper's superposition ``l_m + l_theta``.  :func:`fill_uninformed` fills the frequencies
  where a data bound has no information (NaN) by interpolation in ``log omega``.
* :func:`fit_weight` fits a stable, minimum-phase rational ``W(s)`` with ``|W(j omega_i)| >= l_i`` at every sample
  and the smallest worst-case over-bound ``max_i |W(j omega_i)| / l_i - 1`` it can find (a log-Chebyshev fit, the
  job of MATLAB's ``ucover``/``fitmagfrd``).  Where ``ucover`` fits ``|W|^2`` by an LP and then takes a spectral
  factor, this fit parametrises ``W`` directly by factors with left half-plane roots, real ``(1 + s/z_i)`` and
  second-order sections ``1 + 2 zeta s/omega_0 + s^2/omega_0^2`` (complex pairs): the weight is stable and
  minimum-phase by construction, the log-magnitude is a smooth function of ``log z, log omega_0, log zeta`` (no
  ill-conditioned polynomial
  coefficients over twelve decades of frequency), and the minimax problem is solved by a sequential linear
  programme with a trust region (HiGHS through :func:`scipy.optimize.linprog`) from several starts.  The cover
  is then enforced exactly on the samples by the gain ``k``.  A bound with one column per channel gives a
  diagonal weight, each element fitted on its own column.
* :func:`save_weight` writes JSON (format ``"sysid.weight/1"``: zpk, tf, state space and the sampled magnitude),
  MATLAB ``.mat`` (``num, den, Ts`` for ``tf(num, den, Ts)`` and ``A, B, C, D`` for ``ss(A, B, C, D, Ts)``) or
  CSV of ``|l(j omega)|``, each with the weight's metadata: sample time, units, the plant channels it applies
  to, the uncertainty structure (output-multiplicative, additive or input-multiplicative; scalar, diagonal or
  full), the loop it refers to (scaled with ``L, R``, or physical) and its provenance.  :func:`load_weight`
  reads JSON and ``.mat`` back as a python-control ``TransferFunction``, :func:`load_weight_samples` the sampled
  magnitude of any of the three.  The file layout is described in ``docs/weight-files.md``.

References
----------
Skogestad & Postlethwaite, *Multivariable Feedback Control*, 2nd ed. 2005, §7.4 (weights covering uncertainty
regions) and §8.5; MathWorks Robust Control Toolbox, ``ucover`` documentation (cover of a response set).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.io
import scipy.optimize
import control

from ._data import jsonable
from ._errors import DataError
from ._lti import as_statespace, freqresp, is_discrete
from ._util import atomic_path, atomic_write, check_choice, check_finite_array, check_int, describe

__all__ = ["combine_uncertainty", "fill_uninformed", "fit_weight", "WeightFit", "save_weight", "load_weight",
           "load_weight_samples", "weight_response", "plot_weight", "check_weight", "WEIGHT_FORMAT"]

WEIGHT_FORMAT = "sysid.weight/1"

# --------------------------------------------------------------------------------------------------- bounds
def fill_uninformed(omega, bound, *, informed=None, growth: float = 0.0, ceiling: float | None = None) -> np.ndarray:
    """Fill the NaN samples of a sampled bound from its informed neighbours, in ``log omega``.

    ``frequency_bounds(...).bound`` is NaN where the record carries no information (e.g. below its lowest DFT
    frequency).  Each NaN sample is replaced by linear interpolation in ``log omega`` between the nearest informed
    samples on either side; beyond the first or last informed frequency the nearest informed value is held
    (this is ``np.interp(log(omega), log(omega_informed), bound_informed)``).  Informed samples are kept as they
    are.

    Parameters
    ----------
    omega : array_like, shape (n,)
        Frequencies [rad/s], > 0, distinct (any order).
    bound : array_like, shape (n,) or (n, ...)
        Sampled bound, NaN where uninformed; a multi-dimensional bound (frequency first) is filled element by
        element.
    informed : (float, float), optional
        The band ``(omega_lo, omega_hi)`` [rad/s] where the record carries information (e.g.
        ``UncertaintyWeight.informed_band``).  Outside it the bound is not data-based, and with *growth* > 0 it
        grows away from the band.
    growth : float, default 0
        Outside *informed*, the bound is raised to at least ``b(omega_lo) (omega_lo / omega) ** growth`` below the
        band and ``b(omega_hi) (omega / omega_hi) ** growth`` above it (``growth = 1``: 20 dB per decade).  0
        holds the band-edge value (the behaviour without *informed*).
    ceiling : float, optional
        Largest value the growth reaches (e.g. 0.9 below the band keeps integral action admissible); samples
        already above it are kept.

    Returns
    -------
    ndarray
        A new array of the shape of *bound* without NaN.

    Raises
    ------
    ValueError
        *omega* not positive and distinct, shapes that disagree, an infinite entry, or an element with no
        informed sample at all (nothing to hold).
    """
    w = check_finite_array("omega", omega, ndim=1)
    if np.any(w <= 0):
        raise ValueError(f"omega must be > 0 rad/s, got minimum {w.min()!r}")
    if np.unique(w).size != w.size:
        raise ValueError("omega must hold distinct frequencies")
    try:
        b = np.array(bound, dtype=float, copy=True)
    except (TypeError, ValueError):
        raise TypeError(f"bound must be numeric, got {describe(bound)}") from None
    if b.ndim == 0 or b.shape[0] != w.size:
        raise ValueError(f"bound must have one sample per frequency along its first axis ({w.size}), got shape "
                         f"{b.shape}")
    if np.any(np.isinf(b)):
        raise ValueError("bound must be finite or NaN (uninformed), got an infinite entry")
    flat = b.reshape(w.size, -1)
    order = np.argsort(w)
    logw = np.log(w[order])
    for c in range(flat.shape[1]):
        col = flat[order, c]
        ok = ~np.isnan(col)
        if not ok.any():
            where = "" if flat.shape[1] == 1 else f" (element {np.unravel_index(c, b.shape[1:])})"
            raise ValueError(f"bound{where} is NaN at every frequency: the data give no information on this "
                             f"grid, so there is no informed value to hold")
        if ok.all():
            continue
        col[~ok] = np.interp(logw[~ok], logw[ok], col[ok])
        flat[order, c] = col
    if informed is not None and growth:
        flat = _grow_outside(w, flat, informed, growth, ceiling)
    return flat.reshape(b.shape)


def check_band(informed) -> tuple[float, float]:
    """*informed* as a frequency band ``(omega_lo, omega_hi)`` [rad/s] with ``0 < omega_lo < omega_hi``."""
    try:
        lo, hi = (float(x) for x in informed)
    except (TypeError, ValueError):
        raise TypeError(f"informed must be a pair (omega_lo, omega_hi) in rad/s, got {describe(informed)}") from None
    if not 0 < lo < hi:
        raise ValueError(f"informed must satisfy 0 < omega_lo < omega_hi, got ({lo!r}, {hi!r})")
    return lo, hi


def _grow_outside(w, flat, informed, growth, ceiling):
    """Raise the columns of *flat* ``(n, k)`` outside the band *informed* by a power law from its edges."""
    lo, hi = check_band(informed)
    if not (math.isfinite(growth) and growth >= 0):
        raise ValueError(f"growth must be a finite number >= 0, got {growth!r}")
    cap = math.inf if ceiling is None else float(ceiling)
    if not cap > 0:
        raise ValueError(f"ceiling must be > 0, got {ceiling!r}")
    order = np.argsort(w)
    logw = np.log(w[order])
    out = flat.copy()
    for edge, side in ((lo, w < lo), (hi, w > hi)):
        if not side.any():
            continue
        for c in range(flat.shape[1]):
            at = float(np.interp(math.log(edge), logw, flat[order, c]))
            ratio = (edge / w[side]) if edge == lo else (w[side] / edge)
            out[side, c] = np.maximum(flat[side, c], np.minimum(cap, at * ratio ** growth))
    return out


def combine_uncertainty(*bounds, rule: str = "product", omega=None, fill: str | None = None) -> np.ndarray:
    """Superpose multiplicative uncertainty bounds sampled on one frequency grid.

    Parameters
    ----------
    *bounds : array_like or LTI
        Non-negative magnitudes on a common grid (same shape, frequency first), or LTI weights (then *omega* is
        required).
    rule : {"product", "sum"}
        ``"product"`` (default): ``prod_k (1 + l_k) - 1``; ``"sum"``: ``sum_k l_k``.
    omega : array_like, optional
        Frequencies [rad/s] of the grid: where LTI arguments are evaluated, and needed by ``fill="nearest"``.
    fill : {None, "nearest"}
        What to do with NaN samples (frequencies where a data bound has no information, as returned by
        :func:`sysid.frequency_bounds`).  ``None`` (default): raise ``ValueError``.  ``"nearest"``: fill each
        bound with :func:`fill_uninformed` (linear interpolation in ``log omega`` between the nearest informed
        samples, the nearest informed value held beyond them) before combining; a bound that is NaN everywhere
        still raises.

    Returns
    -------
    ndarray
        The combined bound (a new array).

    Notes
    -----
    Why ``"product"`` is the default: if the true plant is ``(I + Delta_2)(I + Delta_1) G`` with
    ``||Delta_k(j omega)|| <= l_k(omega)``, the combined relative error ``Delta_1 + Delta_2 + Delta_2 Delta_1`` is
    bounded, exactly in the worst case, by ``(1 + l_1)(1 + l_2) - 1 = l_1 + l_2 + l_1 l_2``.  The sum
    ``l_1 + l_2`` drops the cross term and so under-bounds the error where both parts are large (e.g. a delay
    bound near 2 at high frequency), which a robust-stability test must not do.  ``"sum"`` is right when the
    errors enter additively, or when the data part was computed with the nominal delay in place so that it
    already contains the cross term; it is the paper's superposition (``docs/method.md`` §11.2).  The
    ``sysid uncertainty`` command uses the same default.
    """
    check_choice("rule", rule, ("sum", "product"))
    if fill is not None and fill != "nearest":
        raise ValueError(f"fill must be None or 'nearest', got {describe(fill)}")
    if not bounds:
        raise ValueError("combine_uncertainty needs at least one bound")
    w = None if omega is None else check_finite_array("omega", omega, ndim=1)
    arrs = []
    for k, b in enumerate(bounds):
        if isinstance(b, (control.StateSpace, control.TransferFunction)):
            if w is None:
                raise ValueError(f"bounds[{k}] is an LTI weight: pass omega to evaluate it")
            a = np.abs(freqresp(b, w))
            a = a[:, 0, 0] if a.shape[1:] == (1, 1) else np.linalg.norm(a, ord=2, axis=(1, 2))
        else:
            try:
                a = np.array(b, dtype=float, copy=True)
            except (TypeError, ValueError):
                raise TypeError(f"bounds[{k}] must be numeric or an LTI weight, got {describe(b)}") from None
            nan = np.isnan(a)
            if nan.any():
                if fill is None:
                    raise ValueError(
                        f"bounds[{k}] is NaN (no information from the data) at {int(nan.sum())} of {a.size} "
                        f"samples; pass fill='nearest' (and omega) to fill them from the nearest informed "
                        f"frequencies in log omega, or fill them first with sysid.fill_uninformed")
                if w is None:
                    raise ValueError(f"bounds[{k}] has NaN samples: fill='nearest' needs omega, the frequencies "
                                     f"of the grid")
                a = fill_uninformed(w, a)
            a = check_finite_array(f"bounds[{k}]", a)
        if np.any(a < 0):
            raise ValueError(f"bounds[{k}] must be >= 0 (magnitudes), got minimum {a.min()!r}")
        if arrs and a.shape != arrs[0].shape:
            raise ValueError(f"bounds[{k}] has shape {a.shape}, expected {arrs[0].shape} as bounds[0]")
        arrs.append(a)
    if rule == "sum":
        return np.sum(arrs, axis=0)
    return np.prod([1.0 + a for a in arrs], axis=0) - 1.0


def check_weight(weight, name: str = "weight") -> control.TransferFunction:
    """Return *weight* as a ``TransferFunction`` after checking that every element is stable (poles in the open
    left half-plane) and has no zero in the open right half-plane (a zero at ``s = 0``, as in the delay weight,
    is allowed), else ``ValueError`` naming the offending element and root."""
    if not isinstance(weight, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f"{name} must be a python-control StateSpace or TransferFunction, got "
                        f"{type(weight).__name__}")
    tf = weight if isinstance(weight, control.TransferFunction) else control.ss2tf(weight)
    disc = is_discrete(tf)
    for i in range(tf.noutputs):
        for j in range(tf.ninputs):
            num = np.trim_zeros(np.asarray(tf.num[i][j], float), "f")
            den = np.asarray(tf.den[i][j], float)
            if num.size == 0:
                continue
            for kind, poly in (("pole", den), ("zero", num)):
                r = np.roots(poly)
                if kind == "pole":
                    bad = r[np.abs(r) >= 1] if disc else r[r.real >= 0]
                else:  # zeros on the boundary (e.g. the delay weight's s = 0) are allowed
                    bad = r[np.abs(r) > 1] if disc else r[r.real > 0]
                if bad.size:
                    where = ("outside the unit circle" if disc else "in the right half-plane") if kind == "zero" \
                        else ("on or outside the unit circle" if disc else "in the closed right half-plane")
                    what = "unstable" if kind == "pole" else "non-minimum-phase"
                    raise ValueError(f"{name}[{i},{j}] is {what}: {kind} {complex(bad[0]):.6g} {where}; a "
                                     f"weight must be stable and minimum-phase")
    return tf


def weight_response(weight, omega) -> np.ndarray:
    """``|W(j omega)|`` per element, shape ``(n_omega, n_out, n_in)``."""
    return np.abs(freqresp(weight, check_finite_array("omega", omega, ndim=1)))


# --------------------------------------------------------------------------------------------------- fit
_ZETA = (0.05, 50.0)      # damping range of a second-order section (below 1: a complex pair; above: two real roots)


def _sections(theta, logw, spec):
    """Log-magnitude ``log|W(j omega)/k|`` of the factored weight and its Jacobian in *theta*.

    ``spec = (nrz, nqz, nrp, nqp)``: real zeros, second-order zero sections, real poles, second-order pole
    sections.  *theta* holds ``log z`` per real factor ``1 + s/z`` and ``(log omega_0, log zeta)`` per section
    ``1 + 2 zeta s/omega_0 + s^2/omega_0^2``, zeros first.
    """
    nrz, nqz, nrp, nqp = spec
    f = np.zeros(logw.size)
    J = np.zeros((logw.size, theta.size))
    k = 0
    for sign, nr, nq in ((1.0, nrz, nqz), (-1.0, nrp, nqp)):
        for _ in range(nr):
            u = logw - theta[k]
            f += sign * 0.5 * np.logaddexp(0.0, 2 * u)
            J[:, k] = -sign * 0.5 * (1 + np.tanh(u))
            k += 1
        for _ in range(nq):
            x2 = np.exp(2 * (logw - theta[k]))
            z2 = np.exp(2 * theta[k + 1])
            Q = (1 - x2) ** 2 + 4 * z2 * x2
            f += sign * 0.5 * np.log(Q)
            J[:, k] = -sign * 0.5 * (-4 * x2 * (1 - x2) + 8 * z2 * x2) / Q
            J[:, k + 1] = sign * 4 * z2 * x2 / Q
            k += 2
    return f, J


def _slp(theta0, lw, lm, spec, bounds):
    """Sequential LP with a trust region on the log-Chebyshev spread ``max r - min r``, ``r = log|W/k| - log l``
    (HiGHS via :func:`scipy.optimize.linprog`); returns ``(spread, theta)``."""
    th = np.clip(np.asarray(theta0, float), bounds[:, 0], bounds[:, 1])
    f, J = _sections(th, lw, spec)
    r = f - lm
    val = r.max() - r.min()
    radius = 1.0
    m_, nv = lw.size, th.size
    for _ in range(100):
        # variables [delta (nv), c, t]; rows: -(r + J d + c) <= 0 ; (r + J d + c) - t <= 0
        A = np.vstack([np.hstack([-J, -np.ones((m_, 1)), np.zeros((m_, 1))]),
                       np.hstack([J, np.ones((m_, 1)), -np.ones((m_, 1))])])
        bvec = np.concatenate([r, -r])
        bnds = [(max(-radius, lo_ - t_), min(radius, hi_ - t_)) for t_, (lo_, hi_) in zip(th, bounds)]
        res = scipy.optimize.linprog(np.r_[np.zeros(nv + 1), 1.0], A_ub=A, b_ub=bvec,
                                     bounds=bnds + [(None, None), (0, None)], method="highs")
        if res.status != 0:
            break
        cand = th + res.x[:nv]
        fc, Jc = _sections(cand, lw, spec)
        rc = fc - lm
        vc = rc.max() - rc.min()
        pred = val - res.x[-1]
        if vc < val - 1e-12:
            if (val - vc) / max(pred, 1e-300) > 0.75:
                radius = min(2 * radius, 4.0)
            th, r, val, J = cand, rc, vc, Jc
        else:
            radius /= 4
        if radius < 1e-7 or pred < 1e-10:
            break
    return val, th


def _pair_up(logs, leftover):
    """Real corners (sorted logs) -> ``[real..., (log omega_0, log zeta)...]`` with the same factors: neighbours
    are paired, ``(1 + s/a)(1 + s/b) = 1 + 2 zeta s/omega_0 + s^2/omega_0^2`` with ``omega_0 = sqrt(ab)`` and
    ``zeta = cosh(log(b/a)/2)``; with an odd count, the smallest (*leftover* 0) or largest (-1) stays real."""
    logs = list(np.sort(logs))
    real = [logs.pop(leftover)] if len(logs) % 2 else []
    quad = []
    for a, b in zip(logs[0::2], logs[1::2]):
        quad += [0.5 * (a + b), math.log(math.cosh(0.5 * (b - a)))]
    return real + quad


def _roots(theta, spec):
    """Zeros and poles [rad/s, s-plane] of the factored weight."""
    nrz, nqz, nrp, nqp = spec
    out, k = [], 0
    for nr, nq in ((nrz, nqz), (nrp, nqp)):
        r = []
        for _ in range(nr):
            r.append(complex(-math.exp(theta[k])))
            k += 1
        for _ in range(nq):
            w0, zeta = math.exp(theta[k]), math.exp(theta[k + 1])
            disc = np.sqrt(complex(zeta * zeta - 1.0))
            r += [w0 * (-zeta + disc), w0 * (-zeta - disc)]
            k += 2
        out.append(np.array(r, complex))
    return out


def _from_roots(gain, roots):
    """Real polynomial ``gain * prod (1 - s/r)`` (``gain`` = its value at s = 0)."""
    poly = np.array([1.0])
    for r in roots:
        poly = np.polymul(poly, [-1.0 / r, 1.0])
    return gain * np.real(poly)


def _cancel(z, p, tol=1e-6):
    """Drop zero/pole pairs that coincide (relative distance < tol): the fit did not need them."""
    zs, ps = list(z), list(p)
    for zi in list(zs):
        close = [pj for pj in ps if abs(zi - pj) < tol * abs(pj)]
        if close:
            zs.remove(zi)
            ps.remove(close[0])
    return np.array(zs, complex), np.array(ps, complex)


def _side(centres, n, zeta):
    """Start values of one side (zeros or poles): ``n % 2`` real corners, then sections of damping *zeta*."""
    return list(centres[:n % 2]) + [v for c in centres[n % 2:] for v in (c, math.log(zeta))]


def _specs(n, complex_pairs):
    """The factorisations tried at order n: all real, and (n >= 2) second-order sections with one real factor
    left for an odd order."""
    out = [(n, 0, n, 0)]
    if complex_pairs and n >= 2:
        out.append((n % 2, n // 2, n % 2, n // 2))
    return out


def _fit_siso(w, m, n, n_starts, rng, complex_pairs):
    """The log-Chebyshev fit of one magnitude (sorted frequencies): ``(W, zeros, poles, gain, ratio)``."""
    logw, logm = np.log(w), np.log(m)
    lo, hi = logw[0] - 3.0, logw[-1] + 3.0
    sub = np.unique(np.linspace(0, w.size - 1, min(w.size, 120)).astype(int))
    spec, theta = (0, 0, 0, 0), np.zeros(0)
    if n > 0:
        best = None
        real, quad = _specs(n, complex_pairs)[0], (_specs(n, complex_pairs) + [None])[1]
        rb = np.array([(lo, hi)] * (2 * n))
        starts = []
        for s in range(n_starts):
            # zeros and poles interleaved over the grid, shifted per start
            pos = np.linspace(logw[0], logw[-1], 2 * n + 2)[1:-1] + (s - n_starts / 2) * 0.5 / n_starts
            starts.append(np.concatenate([pos[0::2], pos[1::2]]))
            starts.append(np.concatenate([pos[1::2], pos[0::2]]))
        if rng is not None:
            gen = np.random.default_rng(rng)
            starts += [gen.uniform(logw[0], logw[-1], 2 * n) for _ in range(n_starts)]
        for th0 in starts:                   # every start on a subsample, the best one polished on all samples
            cand = _slp(th0, logw[sub], logm[sub], real, rb)
            if best is None or cand[0] < best[0]:
                best = cand
        best = min(best, _slp(best[1], logw, logm, real, rb), key=lambda c: c[0]) + (real,)
        if quad is not None:
            # second-order sections, from the real fit (neighbouring corners paired) and from damped starts
            qb = np.array(([(lo, hi)] * (n % 2) + [(lo, hi), tuple(np.log(_ZETA))] * (n // 2)) * 2)
            qstarts = [np.r_[_pair_up(best[1][:n], e), _pair_up(best[1][n:], e)] for e in (0, -1)]
            cnt = n % 2 + n // 2
            pos = np.linspace(logw[0], logw[-1], 2 * cnt + 2)[1:-1]
            for zeta in (0.3, 0.7):
                for zc, pc in ((pos[0::2], pos[1::2]), (pos[1::2], pos[0::2])):
                    qstarts.append(np.r_[[_side(c, n, zeta) for c in (zc, pc)]].reshape(-1))
            qbest = None
            for th0 in qstarts:
                cand = _slp(th0, logw[sub], logm[sub], quad, qb)
                if qbest is None or cand[0] < qbest[0]:
                    qbest = cand
            qbest = min(qbest, _slp(qbest[1], logw, logm, quad, qb), key=lambda c: c[0]) + (quad,)
            if qbest[0] < best[0]:
                best = qbest
        _, theta, spec = best
    f, _ = _sections(theta, logw, spec)
    k = float(np.exp(-np.min(f - logm)))
    z, p = _cancel(*_roots(theta, spec))
    W = control.tf(_from_roots(k, z), _from_roots(1.0, p))
    mag = np.abs(freqresp(W, w)[:, 0, 0])
    ratio = mag / m
    if ratio.min() < 1.0:  # rounding in the polynomial form: lift the gain to cover exactly
        W = W * float(1.0 / ratio.min())
        k /= ratio.min()
        ratio = np.abs(freqresp(W, w)[:, 0, 0]) / m
    return W, z, p, k, ratio


@dataclass(frozen=True)
class WeightFit:
    """Result of :func:`fit_weight`: the weight and how it covers its samples.

    Attributes
    ----------
    weight : control.TransferFunction
        SISO, or a square diagonal transfer matrix ``diag(w_1, ..., w_c)`` when one bound per channel was fitted.
    omega : ndarray, shape (n,)
        The sample frequencies [rad/s].
    magnitude : ndarray, shape (n,) or (n, c)
        The bound covered (one column per channel).
    order : int
        Number of poles of the weight (the largest over the channels).
    overbound : float
        ``max_i |W(j omega_i)| / l_i - 1`` over the samples (and the channels): how far the cover lies above the
        bound at its worst sample.
    min_ratio : float
        ``min_i |W(j omega_i)| / l_i``; at least 1 (the cover is enforced on the samples).
    zeros, poles : ndarray
        Zeros and poles of the weight [rad/s, s-plane], all with negative real part (complex pairs allowed); for
        a diagonal weight, one array per channel.
    gain : float
        ``W(0)`` (per channel: a tuple).
    channels : tuple of WeightFit
        The per-channel fits of a diagonal weight (empty for a SISO fit).
    """

    weight: control.TransferFunction
    omega: np.ndarray
    magnitude: np.ndarray
    order: int
    overbound: float
    min_ratio: float
    zeros: np.ndarray = field(repr=False)
    poles: np.ndarray = field(repr=False)
    gain: float = 1.0
    channels: tuple = field(default=(), repr=False)

    @property
    def covers(self) -> bool:
        return self.min_ratio >= 1.0 - 1e-12

    @property
    def ratio(self) -> np.ndarray:
        """``|W(j omega_i)| / l_i`` per sample (and channel)."""
        return self._mag() / self.magnitude

    def _mag(self):
        mag = weight_response(self.weight, self.omega)
        if self.magnitude.ndim == 1:
            return mag[:, 0, 0]
        return np.stack([mag[:, c, c] for c in range(mag.shape[1])], axis=1)

    def summary(self) -> str:
        if self.channels:
            head = (f"diagonal weight of {len(self.channels)} channels fitted on {self.omega.size} samples: covers = "
                    f"{self.covers}, over-bound {100 * self.overbound:.2f} % (worst channel)")
            return "\n".join([head] + [f"  channel {c + 1}: " + f.summary().replace("\n", "\n  ")
                                       for c, f in enumerate(self.channels)])

        def roots(r):
            return ", ".join(f"{x.real:.6g}" if abs(x.imag) < 1e-12 * abs(x) else f"{x.real:.6g}{x.imag:+.6g}j"
                             for x in r) or "none"

        return (f"weight of order {self.order} fitted on {self.omega.size} samples "
                f"({self.omega.min():.3g}..{self.omega.max():.3g} rad/s): covers = {self.covers} "
                f"(min ratio {self.min_ratio:.6f}), over-bound {100 * self.overbound:.2f} % "
                f"(max |W|/l - 1 on the samples)\n"
                f"  W(0) = {self.gain:.6g}, zeros [rad/s]: {roots(self.zeros)}; poles [rad/s]: {roots(self.poles)}")

    def to_dataframe(self) -> pd.DataFrame:
        mag = self._mag()
        if self.magnitude.ndim == 1:
            return pd.DataFrame({"omega": self.omega, "bound": self.magnitude, "weight": mag,
                                 "ratio": mag / self.magnitude})
        cols = {"omega": self.omega}
        for c in range(mag.shape[1]):
            cols.update({f"bound_{c + 1}": self.magnitude[:, c], f"weight_{c + 1}": mag[:, c],
                         f"ratio_{c + 1}": mag[:, c] / self.magnitude[:, c]})
        return pd.DataFrame(cols)

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        mag = self._mag().reshape(self.omega.size, -1)
        bound = self.magnitude.reshape(self.omega.size, -1)
        lines = []
        for c in range(mag.shape[1]):
            tag = "" if mag.shape[1] == 1 else f" {c + 1}"
            lines += ax.loglog(self.omega, bound[:, c], ".", ms=3, label=f"samples{tag}")
            lines += ax.loglog(self.omega, mag[:, c], "-", label=f"|W{tag}(jw)|, order {self.order}")
        ax.set_xlabel("frequency [rad/s]")
        ax.set_ylabel("magnitude [abs]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        return lines


def fit_weight(omega, magnitude, order: int = 2, *, n_starts: int = 4, rng=None,
               complex_pairs: bool = True) -> WeightFit:
    """Stable, minimum-phase rational weight whose magnitude covers *magnitude* at every *omega*.

    Parameters
    ----------
    omega : array_like, shape (n,)
        Frequencies [rad/s], > 0.
    magnitude : array_like, shape (n,) or (n, c)
        Bound to cover, > 0 (e.g. a combined ``l_Delta``).  With *c* columns (one bound per channel), each column
        is fitted on its own and the result is the diagonal weight ``diag(w_1, ..., w_c)`` (the ``"diagonal"``
        form of a weight file).
    order : int
        Number of poles (and zeros) of each weight, 0..8.
    n_starts : int
        Shifts of the deterministic log-spaced starts; each shift gives two starts (zeros first or poles first),
        plus *n_starts* *rng*-drawn ones when *rng* is given.
    complex_pairs : bool, default True
        Also try second-order sections ``1 + 2 zeta s/omega_0 + s^2/omega_0^2`` (complex pole and zero pairs,
        ``0.05 <= zeta``; ``zeta > 1`` is two real roots), started from the real fit with neighbouring corners
        paired and from damped log-spaced starts; the better of the two fits is returned.  ``False``: real poles
        and zeros only.

    Returns
    -------
    WeightFit
        ``weight`` (continuous ``TransferFunction``), ``overbound`` = ``max_i |W(j omega_i)|/l_i - 1`` on the
        samples (worst channel), ``min_ratio`` >= 1 (cover enforced on the samples), ``ratio`` per sample.

    Notes
    -----
    Log-Chebyshev criterion: minimise ``max_i log(|W_i|/l_i) - min_i log(|W_i|/l_i)`` over the logarithms of the
    corner frequencies (and dampings); the gain then sets the minimum ratio to one, so the reported over-bound is
    ``exp(spread) - 1``.  Every factor has its roots in the open left half-plane for any parameter value, so the
    weight is stable and minimum-phase by construction.  See the module docstring for why the factored form
    replaces ``ucover``'s LP on ``|W|^2`` plus spectral factorisation.
    """
    w = check_finite_array("omega", omega, ndim=1)
    try:
        m = np.array(magnitude, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"magnitude must be numeric, got {describe(magnitude)}") from None
    if m.ndim not in (1, 2):
        raise ValueError(f"magnitude must have shape (n,) or (n, channels), got shape {m.shape}")
    m = check_finite_array("magnitude", m)
    if w.size != m.shape[0]:
        raise ValueError(f"omega and magnitude must have equal length, got {w.size} and {m.shape[0]}")
    if w.size < 2:
        raise ValueError("fit_weight needs at least 2 samples")
    if np.any(w <= 0):
        raise ValueError("omega must be > 0 rad/s")
    if np.any(m <= 0):
        raise ValueError(f"magnitude must be > 0 at every frequency, got minimum {m.min()!r}")
    order = check_int("order", order, minimum=0)
    if order > 8:
        raise ValueError(f"order must be <= 8, got {order}")
    n_starts = check_int("n_starts", n_starts, minimum=1)
    if not isinstance(complex_pairs, (bool, np.bool_)):
        raise TypeError(f"complex_pairs must be True or False, got {describe(complex_pairs)}")
    if m.ndim == 2 and m.shape[1] > 1:
        fits = [fit_weight(w, m[:, c], order, n_starts=n_starts, rng=rng, complex_pairs=complex_pairs)
                for c in range(m.shape[1])]
        nc = len(fits)
        num = [[fits[i].weight.num[0][0] if i == j else np.array([0.0]) for j in range(nc)] for i in range(nc)]
        den = [[fits[i].weight.den[0][0] if i == j else np.array([1.0]) for j in range(nc)] for i in range(nc)]
        return WeightFit(weight=control.tf(num, den, name=f"weight_diag{nc}"), omega=w.copy(), magnitude=m,
                         order=max(f.order for f in fits), overbound=max(f.overbound for f in fits),
                         min_ratio=min(f.min_ratio for f in fits), zeros=[f.zeros for f in fits],
                         poles=[f.poles for f in fits], gain=tuple(f.gain for f in fits), channels=tuple(fits))
    m = m.reshape(-1)
    idx = np.argsort(w)
    W, z, p, k, ratio = _fit_siso(w[idx], m[idx], order, n_starts, rng, bool(complex_pairs))
    W = control.tf(W.num, W.den, name=f"weight_order{p.size}")
    return WeightFit(weight=W, omega=w.copy(), magnitude=m.copy(), order=int(p.size),
                     overbound=float(ratio.max() - 1.0), min_ratio=float(ratio.min()), zeros=z, poles=p, gain=k)


# --------------------------------------------------------------------------------------------------- export
_STRUCTURES = ("output-multiplicative", "additive", "input-multiplicative")
_FORMS = ("scalar", "diagonal", "elementwise")
_LOOPS = ("scaled", "physical", "unspecified")
_OMEGA_UNIT = "rad/s"
_TIME_UNIT = "s"
_MAT_TEXT = ("weight_format", "name", "time_unit", "omega_unit", "structure", "form", "perturbation", "loop",
             "provenance", "created_by")


def _default_omega(dt: float = 0.0, weight=None):
    """400 log-spaced frequencies [rad/s]: two decades beyond the weight's slowest and fastest corner (its poles
    and zeros; 1e-6..1 rad/s for a constant weight), at most the Nyquist frequency of a sampled weight."""
    lo, hi = -6.0, 0.0
    if weight is not None:
        corners = []
        tf = weight if isinstance(weight, control.TransferFunction) else control.tf(weight)
        roots = [r for i in range(tf.noutputs) for j in range(tf.ninputs)
                 for r in (np.roots(tf.den[i][j]), np.roots(tf.num[i][j]))]
        for p in roots:
            p = np.asarray(p, complex)
            p = p[np.isfinite(p) & (np.abs(p) > 0)]
            if dt > 0:
                p = np.log(np.abs(p)) / dt
            corners.append(np.abs(p[np.abs(p) > 0]))
        c = np.concatenate(corners) if corners else np.zeros(0)
        if c.size:
            lo, hi = math.log10(c.min()) - 2.0, math.log10(c.max()) + 2.0
    if dt > 0:
        top = math.pi / dt
        if top <= 10 ** lo:
            raise ValueError(f"the sample time Ts = {dt:g} s leaves no frequency above {10 ** lo:.3g} rad/s below "
                             "the Nyquist frequency; pass omega")
        hi = min(hi, math.log10(top))
    return np.logspace(lo, hi, 400)


def _elements(tf):
    out = []
    for i in range(tf.noutputs):
        row = []
        for j in range(tf.ninputs):
            num = np.trim_zeros(np.asarray(tf.num[i][j], float), "f")
            num = num if num.size else np.array([0.0])
            den = np.asarray(tf.den[i][j], float)
            z = np.roots(num) if num.size > 1 else np.zeros(0)
            pl = np.roots(den) if den.size > 1 else np.zeros(0)
            gain = float(num[0] / den[0]) if num[0] != 0 else 0.0
            row.append({"num": num, "den": den, "zeros": [[float(c.real), float(c.imag)] for c in z],
                        "poles": [[float(c.real), float(c.imag)] for c in pl], "gain": gain})
        out.append(row)
    return out


def _is_diagonal(tf) -> bool:
    if tf.noutputs != tf.ninputs:
        return False
    return all(not np.any(np.asarray(tf.num[i][j], float)) for i in range(tf.noutputs)
               for j in range(tf.ninputs) if i != j)


def _perturbation(structure: str, form: str) -> str:
    """One line saying what the weight bounds, for a reader of the file."""
    if form == "elementwise":
        err = {"output-multiplicative": "E = (Gp - G) G^-1", "additive": "E = Gp - G",
               "input-multiplicative": "E = G^-1 (Gp - G)"}[structure]
        return f"|E_ij(j omega)| <= |W_ij(j omega)| for every element, {err}"
    w = "W = w I (w scalar)" if form == "scalar" else "W = diag(w_1, ..., w_n)"
    model = {"output-multiplicative": "Gp = (I + W Delta) G", "additive": "Gp = G + W Delta",
             "input-multiplicative": "Gp = G (I + W Delta)"}[structure]
    return f"{model}, {w}, Delta any stable (full complex) perturbation with ||Delta||_inf <= 1"


def _square(name: str, value) -> np.ndarray:
    m = check_finite_array(name, value)
    if m.ndim == 0:
        m = m.reshape(1, 1)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] == 0:
        raise ValueError(f"{name} must be a square matrix, got shape {m.shape}")
    if np.linalg.matrix_rank(m) < m.shape[0]:
        raise ValueError(f"{name} must be invertible (a scaling), got {m.tolist()!r}")
    return m


def _paths_to_text(value):
    """Provenance often names files: keep them as text (``str(path)``)."""
    if isinstance(value, dict):
        return {k: _paths_to_text(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_paths_to_text(v) for v in value]
    return str(value) if isinstance(value, os.PathLike) else value


def _weight_meta(tf, dt, *, name, structure, form, channels, loop, output_scale, input_scale, provenance) -> dict:
    """Check the metadata arguments of :func:`save_weight` and return them as the common file header."""
    from . import __version__

    if not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty string, got {describe(name)}")
    check_choice("structure", structure, _STRUCTURES)
    diag = _is_diagonal(tf)
    shape = (tf.noutputs, tf.ninputs)
    if form is None:
        form = "scalar" if shape == (1, 1) else ("diagonal" if diag else "elementwise")
    check_choice("form", form, _FORMS)
    if form == "scalar" and shape != (1, 1):
        raise ValueError(f"form='scalar' needs a SISO weight (l I), got a {shape[0]}x{shape[1]} weight")
    if form == "diagonal" and not diag:
        raise ValueError(f"form='diagonal' needs a square weight with zero off-diagonal elements, got a "
                         f"{shape[0]}x{shape[1]} weight" + ("" if shape[0] != shape[1] else " with a nonzero "
                                                            "off-diagonal element"))
    if form == "elementwise" and structure != "additive" and shape[0] != shape[1]:
        raise ValueError(f"an elementwise {structure} weight must be square, got {shape[0]}x{shape[1]}")
    if channels is not None:
        if isinstance(channels, str):
            channels = [channels]
        channels = list(channels)
        if not channels or not all(isinstance(c, str) and c for c in channels):
            raise TypeError(f"channels must be a non-empty list of non-empty strings, got {describe(channels)}")
        if len(set(channels)) != len(channels):
            raise ValueError(f"channels must be distinct, got {channels!r}")
        if form != "scalar" and len(channels) != tf.noutputs:
            raise ValueError(f"a {form} weight with {tf.noutputs} outputs needs {tf.noutputs} channel names (one "
                             f"per element of the diagonal / row), got {len(channels)}: {channels!r}")
    if loop is None:
        loop = "scaled" if (output_scale is not None or input_scale is not None) else "unspecified"
    check_choice("loop", loop, _LOOPS)
    L = R = None
    if loop == "scaled":
        if output_scale is None or input_scale is None:
            raise ValueError("loop='scaled' needs output_scale (L) and input_scale (R) of the scaled plant "
                             "Gs = L G R, e.g. from sysid.load_model(..., info=True)")
        L, R = _square("output_scale", output_scale), _square("input_scale", input_scale)
        side = R if structure == "input-multiplicative" else L
        what = "input_scale" if structure == "input-multiplicative" else "output_scale"
        if channels is not None and side.shape[0] != len(channels):
            raise ValueError(f"{what} is {side.shape[0]}x{side.shape[0]} but channels names {len(channels)} "
                             f"channels: {channels!r}")
        if form != "scalar" and side.shape[0] != tf.noutputs:
            raise ValueError(f"{what} is {side.shape[0]}x{side.shape[0]}, the {form} weight has {tf.noutputs} "
                             f"channels")
    elif output_scale is not None or input_scale is not None:
        raise ValueError(f"output_scale/input_scale describe the scaled loop; with loop={loop!r} leave them out "
                         f"(or pass loop='scaled')")
    if provenance is None:
        provenance = {}
    if not isinstance(provenance, dict):
        raise TypeError(f"provenance must be a dict (JSON object), got {describe(provenance)}")
    provenance = jsonable(_paths_to_text(provenance))
    try:
        json.dumps(provenance, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"provenance must hold JSON values only (strings, finite numbers, booleans, None, lists "
                         f"and dicts of them): {exc}") from None
    return {"format": WEIGHT_FORMAT, "name": name, "Ts": float(dt), "time_unit": _TIME_UNIT,
            "omega_unit": _OMEGA_UNIT, "structure": structure, "form": form,
            "perturbation": _perturbation(structure, form), "channels": channels, "loop": loop,
            "output_scale": L, "input_scale": R, "provenance": provenance, "created_by": f"sysid {__version__}"}


def _csv_columns(meta: dict, n_out: int, n_in: int) -> list[str]:
    name, form, ch = meta["name"], meta["form"], meta["channels"]
    if form == "scalar":
        return [f"|{name}|"]
    if form == "diagonal":
        return [f"|{name}[{ch[i]}]|" if ch else f"|{name}[{i + 1},{i + 1}]|" for i in range(n_out)] + ["sigma_max"]
    return [f"|{name}[{i + 1},{j + 1}]|" for i in range(n_out) for j in range(n_in)] + ["sigma_max"]


_CSV_KEYS = ("format", "name", "Ts", "time_unit", "omega_unit", "structure", "form", "perturbation", "channels",
             "loop", "output_scale", "input_scale", "n_outputs", "n_inputs", "provenance", "created_by")


def save_weight(path, weight, *, omega=None, bounds=None, force: bool = False, name: str = "l_Delta",
                structure: str = "output-multiplicative", form: str | None = None, channels=None,
                loop: str | None = None, output_scale=None, input_scale=None, provenance=None) -> Path:
    """Write *weight* for a design tool, with what it means; the format follows the suffix of *path*.

    * ``.json``: format ``"sysid.weight/1"``: the metadata below, ``zpk``, ``tf``, ``ss`` (``A, B, C, D``), the
      sampled ``magnitude`` and the optional ``bounds``; read back with :func:`load_weight`;
    * ``.mat`` (MATLAB, level 5): ``num, den, Ts`` (``W = tf(num, den, Ts)``), ``A, B, C, D``
      (``W = ss(A, B, C, D, Ts)``), ``omega``, ``mag``, ``sigma_max`` and the metadata as variables (the format
      as ``weight_format``, the provenance as JSON text); read back with :func:`load_weight`;
    * ``.csv``: ``# key: value`` header lines with the metadata (values in JSON), then columns
      ``omega [rad/s]`` and ``|l(j omega)|`` per element (plus ``sigma_max`` for a matrix weight); read back
      with :func:`load_weight_samples`.

    Every field is described in ``docs/weight-files.md``.  The file is written whole or not at all (a temporary
    file beside it, renamed on success), and an existing file is kept unless ``force=True``.

    Parameters
    ----------
    path : str or Path
        Output file, ``.json``, ``.mat`` or ``.csv``.
    weight : control.TransferFunction or StateSpace
        Stable and minimum-phase (checked: otherwise ``ValueError``); continuous (``dt = 0``) or sampled with a
        numeric ``dt`` (stored as ``Ts`` [s]).  SISO for a scalar weight, square diagonal for one weight per
        channel, any shape for element-wise bounds.
    omega : array_like, optional
        Frequencies [rad/s] of the sampled magnitude (default 400 points over 1e-6..1 rad/s, for a sampled weight
        up to its Nyquist frequency ``pi / Ts`` at most).
    bounds : dict of array_like, optional
        Sampled bounds on *omega* to store alongside in the JSON file (e.g. ``{"l_m": ..., "l_theta": ...}``).
    force : bool, default False
        Overwrite an existing file (otherwise ``FileExistsError``).
    name : str, default "l_Delta"
        Name of the weight (the python-control system name, and the CSV column label).
    structure : {"output-multiplicative", "additive", "input-multiplicative"}
        How the weight enters the plant: ``Gp = (I + W Delta) G`` (default, the toolbox's convention,
        ``docs/method.md`` §1.4), ``Gp = G + W Delta`` or ``Gp = G (I + W Delta)``, ``||Delta||_inf <= 1``.
    form : {"scalar", "diagonal", "elementwise"}, optional
        ``"scalar"``: one SISO weight for all channels (``W = w I``); ``"diagonal"``: one weight per channel
        (``W = diag(w_i)``); ``"elementwise"``: bounds on each element of the relative error (the paper's matrix
        of element bounds).  Default: ``"scalar"`` for a SISO weight, ``"diagonal"`` for a square one with zero
        off-diagonal elements, else ``"elementwise"``.
    channels : sequence of str, optional
        Names of the plant channels the weight applies to: its outputs (output-multiplicative, additive) or
        inputs (input-multiplicative); all of them for a scalar weight, one per diagonal element (in order)
        otherwise.  Default: not recorded (``null``: by position).
    loop : {"scaled", "physical", "unspecified"}, optional
        The loop the weight refers to: ``"scaled"`` (the plant ``Gs = L G R`` of the model file's scaling, with
        *output_scale* ``L`` and *input_scale* ``R``) or ``"physical"`` (``G`` in the data's own units).
        Default: ``"scaled"`` when the scales are given, else ``"unspecified"``.
    output_scale, input_scale : array_like, optional
        ``L`` and ``R`` of the scaled loop (``ys = L y``, ``us = R^-1 u``; ``load_model(..., info=True)`` gives
        them as ``output_scale`` and ``input_scale``); only with ``loop="scaled"``.
    provenance : dict, optional
        JSON-ready record of where the weight comes from (model file, data file, method, noise bound,
        ``gamma_min``, ...), stored as given.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    tf = check_weight(weight)
    if tf.dt is True:
        raise ValueError("the weight has an unspecified sample time (dt=True); give it a numeric dt before saving")
    dt = float(tf.dt) if is_discrete(tf) else 0.0
    path = Path(path)
    suffix = path.suffix.lower()
    check_choice("file suffix", suffix, (".json", ".mat", ".csv"))
    if not isinstance(force, (bool, np.bool_)):
        raise TypeError(f"force must be True or False, got {describe(force)}")
    meta = _weight_meta(tf, dt, name=name, structure=structure, form=form, channels=channels, loop=loop,
                        output_scale=output_scale, input_scale=input_scale, provenance=provenance)
    w = _default_omega(dt, tf) if omega is None else check_finite_array("omega", omega, ndim=1)
    if w.size == 0 or np.any(w < 0):
        raise ValueError("omega must hold frequencies >= 0 rad/s")
    if dt > 0 and np.any(w > math.pi / dt * (1 + 1e-12)):
        raise ValueError(f"omega must not exceed the Nyquist frequency pi/Ts = {math.pi / dt:.6g} rad/s of the "
                         f"sampled weight, got {w.max():.6g} rad/s")
    resp = freqresp(tf, w)
    mag = np.abs(resp)
    smax = np.linalg.norm(resp, ord=2, axis=(1, 2))
    ss = as_statespace(tf)
    els = _elements(tf)
    if suffix == ".json":
        doc = dict(meta)
        doc.update({"dt": dt, "n_outputs": tf.noutputs, "n_inputs": tf.ninputs,
                    "inputs": list(tf.input_labels), "outputs": list(tf.output_labels),
                    "zpk": [[{"zeros": e["zeros"], "poles": e["poles"], "gain": e["gain"]} for e in row]
                            for row in els],
                    "tf": [[{"num": e["num"], "den": e["den"]} for e in row] for row in els],
                    "ss": {"A": ss.A, "B": ss.B, "C": ss.C, "D": ss.D},
                    "magnitude": {"omega": w, "abs": mag, "sigma_max": smax}})
        if bounds is not None:
            if not isinstance(bounds, dict):
                raise TypeError(f"bounds must be a dict of sampled bounds, got {describe(bounds)}")
            doc["bounds"] = {}
            for k, b in bounds.items():
                arr = check_finite_array(f"bounds[{k!r}]", b)
                if arr.ndim == 0 or arr.shape[0] != w.size:
                    raise ValueError(f"bounds[{k!r}] must hold one sample per frequency of omega ({w.size}), got "
                                     f"shape {arr.shape}")
                doc["bounds"][str(k)] = arr
        return atomic_write(path, json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n", force=force)
    if suffix == ".mat":
        num = np.empty((tf.noutputs, tf.ninputs), dtype=object)
        den = np.empty((tf.noutputs, tf.ninputs), dtype=object)
        for i, row in enumerate(els):
            for j, e in enumerate(row):
                num[i, j] = e["num"][None, :]
                den[i, j] = e["den"][None, :]

        def cellstr(names):
            c = np.empty((1, len(names)) if names else (0, 0), dtype=object)
            for k, s in enumerate(names or []):
                c[0, k] = s
            return c

        empty = np.zeros((0, 0))
        mat = {"weight_format": meta["format"], "name": meta["name"], "Ts": dt, "time_unit": meta["time_unit"],
               "omega_unit": meta["omega_unit"], "structure": meta["structure"], "form": meta["form"],
               "perturbation": meta["perturbation"], "channels": cellstr(meta["channels"]), "loop": meta["loop"],
               "L": empty if meta["output_scale"] is None else meta["output_scale"],
               "R": empty if meta["input_scale"] is None else meta["input_scale"],
               "provenance": json.dumps(meta["provenance"], allow_nan=False), "created_by": meta["created_by"],
               "num": num, "den": den,
               "A": np.asarray(ss.A, float).reshape(ss.nstates, ss.nstates),
               "B": np.asarray(ss.B, float).reshape(ss.nstates, ss.ninputs),
               "C": np.asarray(ss.C, float).reshape(ss.noutputs, ss.nstates),
               "D": np.asarray(ss.D, float).reshape(ss.noutputs, ss.ninputs),
               "InputName": cellstr(list(tf.input_labels)), "OutputName": cellstr(list(tf.output_labels)),
               "omega": w[:, None], "mag": mag, "sigma_max": smax[:, None]}
        with atomic_path(path, force=force) as tmp:
            scipy.io.savemat(tmp, mat, format="5", oned_as="column")
        return path
    header = dict(meta, n_outputs=tf.noutputs, n_inputs=tf.ninputs)
    lines = [f"# {k}: {json.dumps(jsonable(header[k]), allow_nan=False)}" for k in _CSV_KEYS]
    cols = {f"omega [{_OMEGA_UNIT}]": w}
    labels = _csv_columns(meta, tf.noutputs, tf.ninputs)
    if meta["form"] == "scalar":
        values = [mag[:, 0, 0]]
    elif meta["form"] == "diagonal":
        values = [mag[:, i, i] for i in range(tf.noutputs)] + [smax]
    else:
        values = [mag[:, i, j] for i in range(tf.noutputs) for j in range(tf.ninputs)] + [smax]
    cols.update(zip(labels, values))
    table = pd.DataFrame(cols).to_csv(index=False, float_format="%.10g", lineterminator="\n")
    return atomic_write(path, "\n".join(lines) + "\n" + table, force=force)


# --------------------------------------------------------------------------------------------------- read
def _check_format(fmt, path) -> None:
    if fmt is None:
        raise DataError(f"{path}: not a weight file: no format entry; expected format {WEIGHT_FORMAT!r}")
    if not isinstance(fmt, str) or not fmt.startswith("sysid.weight/"):
        hint = "; it is a model file (read it with sysid.load_model)" if (
            isinstance(fmt, str) and fmt.startswith("sysid.model/")) else ""
        raise DataError(f"{path}: not a weight file: expected format {WEIGHT_FORMAT!r}, got {fmt!r}{hint}")
    if fmt != WEIGHT_FORMAT:
        version = fmt.split("/", 1)[1]
        newer = version.isdigit() and int(version) > int(WEIGHT_FORMAT.split("/")[1])
        raise DataError(f"{path}: unsupported weight file version {fmt!r}; this sysid reads {WEIGHT_FORMAT!r}"
                        + (" (the file was written by a newer sysid: update sysid to read it)" if newer else ""))


def _meta_from(get, path, n_out: int, n_in: int, tf_form: str) -> dict:
    """Validate the metadata fields (a getter ``key -> value or None``) common to every file format."""
    ts = get("Ts")
    if ts is None:
        ts = 0.0
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not math.isfinite(ts) or ts < 0:
        raise DataError(f"{path}: Ts must be a finite number >= 0 (0 = continuous time), got {describe(ts)}")
    for key, unit in (("omega_unit", _OMEGA_UNIT), ("time_unit", _TIME_UNIT)):
        got = get(key)
        if got is not None and got != unit:
            raise DataError(f"{path}: {key} must be {unit!r}, got {got!r}")
    out = {"format": WEIGHT_FORMAT, "name": str(get("name") or "weight"), "Ts": float(ts),
           "time_unit": _TIME_UNIT, "omega_unit": _OMEGA_UNIT}
    for key, choices in (("structure", _STRUCTURES), ("form", _FORMS), ("loop", _LOOPS)):
        v = get(key)
        if v is not None and v not in choices:
            raise DataError(f"{path}: {key} must be one of {list(choices)!r}, got {v!r}")
        out[key] = v
    if out["form"] is None:  # a file written before the form was recorded
        out["form"] = tf_form
    if out["loop"] is None:
        out["loop"] = "unspecified"
    out["perturbation"] = get("perturbation")
    ch = get("channels")
    if ch is not None:
        if not isinstance(ch, list) or not ch or not all(isinstance(c, str) for c in ch):
            raise DataError(f"{path}: channels must be a non-empty list of strings or null, got {describe(ch)}")
        if out["form"] != "scalar" and len(ch) != n_out:
            raise DataError(f"{path}: channels names {len(ch)} channels, the {out['form']} weight has {n_out}")
    out["channels"] = ch
    for key in ("output_scale", "input_scale"):
        v = get(key)
        if v is None or np.size(v) == 0:
            out[key] = None
            continue
        try:
            m = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise DataError(f"{path}: {key} must be a numeric matrix, got {describe(v)}") from None
        if m.ndim != 2 or m.shape[0] != m.shape[1] or not np.all(np.isfinite(m)):
            raise DataError(f"{path}: {key} must be a finite square matrix, got {describe(v)}")
        out[key] = m
    if out["loop"] == "scaled" and (out["output_scale"] is None or out["input_scale"] is None):
        raise DataError(f"{path}: loop is 'scaled' but output_scale (L) and input_scale (R) are missing")
    prov = get("provenance")
    if prov is None:
        prov = {}
    if not isinstance(prov, dict):
        raise DataError(f"{path}: provenance must be a JSON object, got {describe(prov)}")
    out["provenance"] = prov
    out["created_by"] = get("created_by")
    return out


def _coeffs(raw, path, what):
    try:
        c = np.array(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DataError(f"{path}: {what} must be a list of numbers, got {describe(raw)}") from None
    if c.size == 0 or not np.all(np.isfinite(c)):
        raise DataError(f"{path}: {what} must be a non-empty list of finite numbers, got {describe(raw)}")
    return c


def _tf_from(num, den, dt, path, name, inputs, outputs):
    if any(not np.any(d) for row in den for d in row):
        raise DataError(f"{path}: a denominator of the weight is identically zero")
    kw = {}
    if inputs and len(inputs) == len(num[0]) and len(set(inputs)) == len(inputs):
        kw["inputs"] = list(inputs)
    if outputs and len(outputs) == len(num) and len(set(outputs)) == len(outputs):
        kw["outputs"] = list(outputs)
    tf = control.tf(num, den, dt, name=str(name), **kw)
    try:
        return check_weight(tf, name=f"weight in {Path(path).name}")
    except ValueError as exc:
        raise DataError(f"{path}: {exc}") from None


def _settle_form(meta: dict, tf, path) -> None:
    """Infer the form of a file that predates it; otherwise check that the stored weight has that form."""
    shape = (tf.noutputs, tf.ninputs)
    if meta["form"] is None:
        meta["form"] = "scalar" if shape == (1, 1) else ("diagonal" if _is_diagonal(tf) else "elementwise")
    elif (meta["form"] == "scalar" and shape != (1, 1)) or (meta["form"] == "diagonal" and not _is_diagonal(tf)):
        raise DataError(f"{path}: form is {meta['form']!r} but the stored weight is a {shape[0]}x{shape[1]} "
                        f"transfer matrix" + (" with nonzero off-diagonal elements" if meta["form"] == "diagonal"
                                              else ""))


def _check_same(tf, ss, path, dt):
    omega = (np.array([0.013, 0.31, 1.7]) / dt) if dt > 0 else np.array([1e-5, 1e-3, 0.1, 2.9])
    g_tf, g_ss = freqresp(tf, omega), freqresp(ss, omega)
    scale = max(float(np.max(np.abs(g_tf))), 1e-300)
    if not np.allclose(g_ss, g_tf, rtol=1e-6, atol=1e-8 * scale):
        raise DataError(f"{path}: the stored transfer function and state space describe different systems (max "
                        f"response difference {np.max(np.abs(g_ss - g_tf)):.3g})")


def _samples(path, omega, mag, smax, n_out, n_in):
    try:
        w = np.array(omega, dtype=float).reshape(-1)
        a = np.array(mag, dtype=float).reshape(w.size, n_out, n_in)
        s = None if smax is None else np.array(smax, dtype=float).reshape(w.size)
    except (TypeError, ValueError):
        raise DataError(f"{path}: the sampled magnitude must hold one {n_out}x{n_in} matrix per frequency") from None
    return w, a, s


def _read_json(path):
    text = path.read_text(encoding="utf-8")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not a JSON weight file ({exc.msg} at line {exc.lineno}, column {exc.colno}); "
                        f"expected format {WEIGHT_FORMAT!r}") from None
    if not isinstance(doc, dict):
        raise DataError(f"{path}: not a weight file: expected a JSON object with format {WEIGHT_FORMAT!r}, got a "
                        f"JSON {type(doc).__name__}")
    _check_format(doc.get("format"), path)
    sec = doc.get("tf")
    if not (isinstance(sec, list) and sec and all(isinstance(r, list) and r and len(r) == len(sec[0])
                                                   and all(isinstance(e, dict) for e in r) for r in sec)):
        raise DataError(f"{path}: missing or malformed 'tf' section in a {WEIGHT_FORMAT} file: expected a "
                        f"non-empty matrix (list of rows) of {{'num': [...], 'den': [...]}} entries, got "
                        f"{describe(sec)}")
    try:
        num = [[_coeffs(e["num"], path, f"tf[{i}][{j}].num") for j, e in enumerate(r)] for i, r in enumerate(sec)]
        den = [[_coeffs(e["den"], path, f"tf[{i}][{j}].den") for j, e in enumerate(r)] for i, r in enumerate(sec)]
    except KeyError as exc:
        raise DataError(f"{path}: malformed 'tf' section: an entry has no {exc.args[0]!r}") from None
    n_out, n_in = len(num), len(num[0])
    for key, n in (("n_outputs", n_out), ("n_inputs", n_in)):
        if key in doc and doc[key] != n:
            raise DataError(f"{path}: {key} is {doc[key]!r} but the 'tf' section has {n}")
    ts, dt = doc.get("Ts"), doc.get("dt")
    if ts is not None and dt is not None and ts != dt:
        raise DataError(f"{path}: Ts = {ts!r} and dt = {dt!r} disagree")
    doc_ts = dict(doc, Ts=ts if ts is not None else dt)
    diag_form = "scalar" if (n_out, n_in) == (1, 1) else None
    meta = _meta_from(doc_ts.get, path, n_out, n_in, diag_form)
    tf = _tf_from(num, den, meta["Ts"], path, meta["name"], doc.get("inputs"), doc.get("outputs"))
    _settle_form(meta, tf, path)
    if "ss" in doc:
        try:
            A, B, C, D = (np.array(doc["ss"][k], dtype=float) for k in "ABCD")
            n = A.shape[0] if A.ndim == 2 else 0
            ss = control.ss(A.reshape(n, n), B.reshape(n, n_in), C.reshape(n_out, n), D.reshape(n_out, n_in),
                            meta["Ts"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{path}: malformed 'ss' section ({exc})") from None
        _check_same(tf, ss, path, meta["Ts"])
    mg = doc.get("magnitude")
    if isinstance(mg, dict) and "omega" in mg and "abs" in mg:
        w, a, s = _samples(path, mg["omega"], mg["abs"], mg.get("sigma_max"), n_out, n_in)
    else:
        w = a = s = None
    bounds = doc.get("bounds")
    if bounds is not None:
        if not isinstance(bounds, dict):
            raise DataError(f"{path}: bounds must be a JSON object of sampled bounds, got {describe(bounds)}")
        bounds = {str(k): np.array(v, dtype=float) for k, v in bounds.items()}
    meta.update(omega=w, magnitude=a, sigma_max=s, bounds=bounds, inputs=list(tf.input_labels),
                outputs=list(tf.output_labels))
    return tf, meta


def _mat_text(m, key, path):
    if key not in m:
        return None
    v = m[key]
    if isinstance(v, np.ndarray) and v.dtype.kind == "U":
        return "".join(str(x) for x in v.reshape(-1))
    raise DataError(f"{path}: {key} must be text, got {describe(v)}")


def _mat_cellstr(m, key, path):
    v = m.get(key)
    if v is None or np.size(v) == 0:
        return None
    if not (isinstance(v, np.ndarray) and v.dtype == object):
        raise DataError(f"{path}: {key} must be a cell array of text, got {describe(v)}")
    out = []
    for e in v.reshape(-1, order="F"):
        if not (isinstance(e, np.ndarray) and e.dtype.kind == "U"):
            raise DataError(f"{path}: {key} must be a cell array of text, got an entry {describe(e)}")
        out.append("".join(str(x) for x in e.reshape(-1)))
    return out


def _read_mat(path):
    try:
        m = scipy.io.loadmat(str(path))
    except OSError:  # the file cannot be read (missing, permissions): not a question of its content
        raise
    except Exception as exc:  # scipy's reader fails in many ways on a file that is not MATLAB level 4/5
        raise DataError(f"{path}: not a MATLAB .mat weight file ({exc})") from None
    if "weight_format" not in m:
        raise DataError(f"{path}: not a weight file: no 'weight_format' variable; expected one holding "
                        f"{WEIGHT_FORMAT!r} (files written by sysid versions without metadata lack it: read them "
                        f"with scipy.io.loadmat)")
    _check_format(_mat_text(m, "weight_format", path), path)
    for key in ("num", "den", "Ts"):
        if key not in m:
            raise DataError(f"{path}: missing variable {key!r} in a {WEIGHT_FORMAT} .mat file")

    def cells(key):
        v = m[key]
        if v.dtype != object:
            return [[_coeffs(v, path, key)]]
        return [[_coeffs(v[i, j], path, f"{key}{{{i + 1},{j + 1}}}") for j in range(v.shape[1])]
                for i in range(v.shape[0])]

    num, den = cells("num"), cells("den")
    if len(num) != len(den) or len(num[0]) != len(den[0]):
        raise DataError(f"{path}: num and den have different sizes")
    n_out, n_in = len(num), len(num[0])
    ts = m["Ts"]
    if ts.size != 1:
        raise DataError(f"{path}: Ts must be a scalar, got {describe(ts)}")
    raw = {k: _mat_text(m, k, path) for k in _MAT_TEXT}
    prov = raw.pop("provenance")
    try:
        raw["provenance"] = None if not prov else json.loads(prov)
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: provenance must be JSON text ({exc.msg})") from None
    raw["Ts"] = float(ts.reshape(-1)[0])
    raw["channels"] = _mat_cellstr(m, "channels", path)
    raw["output_scale"], raw["input_scale"] = m.get("L"), m.get("R")
    meta = _meta_from(raw.get, path, n_out, n_in, "scalar" if (n_out, n_in) == (1, 1) else None)
    tf = _tf_from(num, den, meta["Ts"], path, meta["name"], _mat_cellstr(m, "InputName", path),
                  _mat_cellstr(m, "OutputName", path))
    _settle_form(meta, tf, path)
    if all(k in m for k in "ABCD"):
        try:
            n = m["A"].shape[0]
            ss = control.ss(m["A"].reshape(n, n), m["B"].reshape(n, n_in), m["C"].reshape(n_out, n),
                            m["D"].reshape(n_out, n_in), meta["Ts"])
        except ValueError as exc:
            raise DataError(f"{path}: malformed A, B, C, D ({exc})") from None
        _check_same(tf, ss, path, meta["Ts"])
    w = a = s = None
    if "omega" in m and "mag" in m:
        w, a, s = _samples(path, m["omega"], m["mag"], m.get("sigma_max"), n_out, n_in)
    meta.update(omega=w, magnitude=a, sigma_max=s, bounds=None, inputs=list(tf.input_labels),
                outputs=list(tf.output_labels))
    return tf, meta


def _read_csv(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    head = {}
    k = 0
    while k < len(lines) and lines[k].startswith("#"):
        key, sep, value = lines[k][1:].strip().partition(":")
        if sep:
            try:
                head[key.strip()] = json.loads(value)
            except json.JSONDecodeError:
                raise DataError(f"{path}: header line {k + 1} ({lines[k]!r}) must be '# key: <JSON value>'") \
                    from None
        k += 1
    if "format" not in head:
        raise DataError(f"{path}: not a weight file: no '# format: \"{WEIGHT_FORMAT}\"' header line (files written "
                        f"by sysid versions without metadata lack it: read them with pandas.read_csv)")
    _check_format(head["format"], path)
    n_out, n_in = head.get("n_outputs"), head.get("n_inputs")
    if not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in (n_out, n_in)):
        raise DataError(f"{path}: the header must give n_outputs and n_inputs (positive integers)")
    meta = _meta_from(head.get, path, n_out, n_in, None)
    if meta["form"] is None:
        raise DataError(f"{path}: the header must give form ({list(_FORMS)!r})")
    from io import StringIO

    try:
        table = pd.read_csv(StringIO("\n".join(lines[k:])))
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise DataError(f"{path}: unreadable table ({exc})") from None
    expected = [f"omega [{_OMEGA_UNIT}]"] + _csv_columns(meta, n_out, n_in)
    if list(table.columns) != expected:
        raise DataError(f"{path}: expected the columns {expected!r}, got {list(table.columns)!r}")
    try:
        vals = table.to_numpy(dtype=float)
    except ValueError:
        raise DataError(f"{path}: the table must hold numbers only") from None
    if not np.all(np.isfinite(vals)):
        raise DataError(f"{path}: the table must hold finite numbers only")
    w = vals[:, 0]
    mag = np.zeros((w.size, n_out, n_in))
    smax = None
    if meta["form"] == "scalar":
        mag[:, 0, 0] = vals[:, 1]
        smax = vals[:, 1].copy()
    elif meta["form"] == "diagonal":
        for i in range(n_out):
            mag[:, i, i] = vals[:, 1 + i]
        smax = vals[:, -1]
    else:
        mag[:] = vals[:, 1:1 + n_out * n_in].reshape(w.size, n_out, n_in)
        smax = vals[:, -1]
    meta.update(omega=w, magnitude=mag, sigma_max=smax, bounds=None, inputs=None, outputs=None)
    return None, meta


def _read_any(path):
    path = Path(path)
    suffix = path.suffix.lower()
    check_choice("weight file suffix", suffix, (".json", ".mat", ".csv"))
    if not path.is_file():
        raise FileNotFoundError(f"weight file {str(path)!r} does not exist")
    return {".json": _read_json, ".mat": _read_mat, ".csv": _read_csv}[suffix](path)


def load_weight(path, *, info: bool = False):
    """Read a weight written by :func:`save_weight` (``.json`` or ``.mat``) as a python-control object.

    Parameters
    ----------
    path : str or Path
        A ``sysid.weight/1`` file, JSON or MATLAB ``.mat`` (a ``.csv`` holds only sampled magnitudes: read it with
        :func:`load_weight_samples`).
    info : bool, default False
        Also return a dict with the metadata: ``format``, ``name``, ``Ts`` [s] (0 = continuous),
        ``time_unit`` (``"s"``), ``omega_unit`` (``"rad/s"``), ``structure`` (``"output-multiplicative"``,
        ``"additive"``, ``"input-multiplicative"``; ``None`` in files that predate it), ``form`` (``"scalar"``,
        ``"diagonal"``, ``"elementwise"``), ``perturbation`` (one line of text), ``channels`` (plant channel names
        or ``None``), ``loop`` (``"scaled"``, ``"physical"``, ``"unspecified"``), ``output_scale`` (L) and
        ``input_scale`` (R) of a scaled loop (else ``None``), ``provenance`` (dict), ``created_by``, the
        sampled ``omega``, ``magnitude`` (``(n_omega, n_out, n_in)``) and ``sigma_max``, ``bounds`` (JSON only,
        else ``None``), and the weight's own ``inputs``/``outputs`` labels.

    Returns
    -------
    weight : control.TransferFunction
        With ``dt = Ts``: SISO for a scalar weight, a square diagonal transfer matrix for a diagonal one.
    info : dict
        Only when ``info=True``.

    Raises
    ------
    sysid.DataError
        Not a weight file (another format, or a foreign JSON / .mat), a newer version of the format, missing or
        malformed entries, forms that disagree, or a weight that is not stable and minimum-phase.
    FileNotFoundError
        The file does not exist.
    """
    if not isinstance(info, (bool, np.bool_)):
        raise TypeError(f"info must be True or False, got {describe(info)}")
    if Path(path).suffix.lower() == ".csv":
        raise DataError(f"{path}: a CSV weight file holds only sampled magnitudes |l(j omega)|, no rational weight; "
                        f"read it with sysid.load_weight_samples, or use the .json or .mat file")
    tf, meta = _read_any(path)
    return (tf, meta) if info else tf


def load_weight_samples(path):
    """Sampled magnitude and metadata of a weight file of any format (``.json``, ``.mat`` or ``.csv``).

    Returns
    -------
    omega : ndarray, shape (n,)
        Frequencies [rad/s].
    magnitude : ndarray, shape (n, n_out, n_in)
        ``|W_ij(j omega)|`` (zero off the diagonal of a diagonal weight).
    info : dict
        The metadata, as :func:`load_weight` with ``info=True`` gives it.

    Raises
    ------
    sysid.DataError
        As :func:`load_weight`; also when a JSON or .mat file holds no sampled magnitude.
    """
    _, meta = _read_any(path)
    if meta["omega"] is None:
        raise DataError(f"{path}: the file holds no sampled magnitude")
    return meta["omega"], meta["magnitude"], meta


def plot_weight(weight, omega=None, *, bounds=None, ax=None, title=None):
    """Fig. 5 style: element magnitudes of *weight* and their induced 2-norm, plus sampled *bounds*.

    *bounds* is a dict ``label -> magnitudes on omega`` (e.g. the invalidation and delay parts).  Returns the
    lines drawn.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots()
    w = _default_omega(weight=weight) if omega is None else check_finite_array("omega", omega, ndim=1)
    resp = freqresp(weight, w)
    lines = []
    if resp.shape[1:] != (1, 1):
        for i in range(resp.shape[1]):
            for j in range(resp.shape[2]):
                lines += ax.loglog(w, np.abs(resp[:, i, j]), lw=1, label=f"|l[{i + 1},{j + 1}]|")
        lines += ax.loglog(w, np.linalg.norm(resp, ord=2, axis=(1, 2)), "k-", lw=2, label="induced 2-norm")
    else:
        lines += ax.loglog(w, np.abs(resp[:, 0, 0]), "k-", lw=2, label="|l_Delta(jw)| (fitted weight)")
    for label, b in (bounds or {}).items():
        lines += ax.loglog(w, np.asarray(b, float), "--", lw=1, label=str(label))
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("relative magnitude [-]")
    ax.set_title(title or "output-multiplicative uncertainty weight")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return lines
