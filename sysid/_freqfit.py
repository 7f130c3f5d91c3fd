"""Rational fitting of frequency responses and model reduction by weighted frequency-response approximation.

The distillation-column study this toolbox started from reduces its high-order GOBF model by fitting a low-order
continuous-time transfer matrix to the model's frequency response under the weight
``GW(s) = 0.005 (s + 1.581e-4) / ((s + 0.005)(s + 1.581e-3))`` (its section 4.3), which gives its eq. (19).  This
module does that fit for any frequency response (MATLAB's ``tfest`` on FRD data, the ``fitfrd`` python-control
lacks), for any plant:

* :func:`fit_frequency_response` -- ``min sum_k w_k^2 |H(j w_k) - N(j w_k)/D(j w_k)|^2`` per element (or per output
  with a denominator shared by the elements of that output), returning :class:`FrequencyFitResult`.
* :func:`reduce_model` -- take a (discrete or continuous, high-order, SISO or MIMO) python-control model or
  estimation result, keep the dead time of each element apart, evaluate the delay-free part on a grid derived
  from the model and fit it; returns :class:`ReductionResult`, with the low-order model, its dead times
  (``io_delay``) and its factors in the layout of eq. (19) (:data:`sysid.paper.EQ19`).  No weight is applied
  unless asked for (``weight="paper"`` is the column study's ``GW``).

Algorithm (``docs/method.md`` §9):

1. **Scaled variable.**  Everything is computed in ``x = s / omega0`` with ``omega0`` the geometric centre of the
   grid; a monomial basis in ``s`` over 1e-5..1 rad/s is hopeless in double precision, one in ``x`` is not,
   because the Sanathanan--Koerner weighting by the previous denominator turns the columns ``x^i / D(x)`` into
   band-pass functions that peak in different bands.  Coefficients are mapped back to ``s`` exactly (a diagonal
   scaling), and the reported factors are computed from the roots in ``x``.
2. **Sanathanan--Koerner iterations** (Sanathanan & Koerner 1963): the linear least-squares problem
   ``min sum_k |w_k (N(x_k) - H_k D(x_k)) / D_prev(x_k)|^2`` with ``D`` monic, started from real poles spread
   log-uniformly over the grid (as in vector fitting, Gustavsen & Semlyen 1999), iterated until the relative change
   falls below 1e-10 or for 50 iterations, keeping the best iterate of the true criterion.  Unstable poles are then reflected into the left half plane (which leaves
   ``|D(j w)|`` unchanged) and the numerator is re-fitted.
3. **Levenberg--Marquardt** (:func:`scipy.optimize.least_squares`, MINPACK) on the true weighted criterion, with
   the denominator parametrised as a product of quadratic (and one linear) factors ``x^2 + e^a x + e^b``; positive
   coefficients make every factor Hurwitz, so stability holds by construction (``stable=True``).  The Jacobian is
   analytic.
4. Fixed zeros (for instance the right-half-plane zero at +0.0105 shared by all elements of eq. (19)) enter as a
   fixed factor of the numerator.
5. Dead times (:func:`reduce_model`): a sampled model holds the dead time of an element as shift-register states,
   i.e. leading zero samples of its impulse response.  They are separated exactly (``z^d G(z)`` realised as
   ``(A, A^d B, C, C A^(d-1) B)``, then a minimal realisation), the delay-free part is reduced, and the dead time
   is carried in the result (``io_delay`` [s]); a low-order rational function cannot represent a dead time, and
   fitting one with it would spend the order on approximating ``exp(-theta s)``.
6. Sampled models (:func:`reduce_model`): by default the (delay-free) model is first mapped to the continuous-time model whose
   zero-order-hold sampling it is (matrix logarithm, exact), and that model's response is fitted.  Fitting the
   response at ``z = exp(j omega dt)`` directly (``d2c="response"``) is offered, but a low-order rational function
   of ``s`` cannot follow the half-sample lag of the hold: measured on eq. (19) sampled at 60 s, 3rd-order
   elements reach a weighted relative error of 0.026 that way against 7e-14 through the ZOH inverse, and relH2
   against the sampled plant (50 points, 1e-4..0.05 rad/s) of 0.016 instead of 2e-9.  ``d2c="auto"`` falls back
   to the direct fit, per element, when no ZOH preimage exists (a pole on the closed negative real axis); the
   result records which was used.

Measured (tests/test_freqfit*.py, scripts/bench/reduction.py): eq. (19) from its noise-free response (200 points,
1e-5..1 rad/s) to 1e-15 relative in every coefficient, in about 35 ms for the 2x2 case on one core; eq. (19) padded
with 4 nearly cancelling pole-zero pairs per element (relative offset 1e-5) back to 3rd order with weighted relative
error 1.9e-6; GOBF models estimated from simulated records of eq. (19) (random binary inputs, 10 % output noise)
reduced to 3rd-order elements with relH2 0.55-0.85 times that of the high-order model (the reduction removes
estimation noise).

References
----------
C. K. Sanathanan and J. Koerner, "Transfer function synthesis as a ratio of two complex polynomials", IEEE Trans.
Automatic Control 8(1):56-58, 1963.
B. Gustavsen and A. Semlyen, "Rational approximation of frequency domain responses by vector fitting", IEEE Trans.
Power Delivery 14(3):1052-1061, 1999 (starting poles, pole flipping).
S. Engell, *Optimale lineare Regelung*, Springer 1988 (model reduction by frequency-response approximation).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.optimize

import control

from ._errors import IllConditionedWarning, SolverError
from ._lti import (advance, as_statespace, element, freqresp, is_discrete, leading_zero_samples, pole_rates,
                   minimal_realization, signal_name, system_name)
from ._util import check_choice, check_finite_array, check_int, check_positive, describe

__all__ = ["fit_frequency_response", "reduce_model", "FrequencyFitResult", "ReductionResult"]


# --------------------------------------------------------------------------------------------------- validation

def _check_omega(omega) -> np.ndarray:
    omega = check_finite_array("omega", omega, ndim=1)
    if omega.size == 0:
        raise ValueError("omega must hold at least one frequency, got an empty array")
    if np.any(omega < 0):
        raise ValueError(f"omega must be >= 0 rad/s, got {omega[omega < 0][0]!r}")
    d = np.diff(omega)
    if np.any(d == 0):
        k = int(np.flatnonzero(d == 0)[0])
        raise ValueError(f"omega must not repeat a frequency, got {omega[k]!r} at indices {k} and {k + 1}")
    if np.any(d < 0):
        k = int(np.flatnonzero(d < 0)[0])
        raise ValueError(f"omega must be sorted increasing, got {omega[k]!r} before {omega[k + 1]!r} "
                         f"(indices {k}, {k + 1})")
    if not np.any(omega > 0):
        raise ValueError("omega must contain a frequency > 0")
    return omega


def _check_response(response, n_w: int) -> np.ndarray:
    try:
        H = np.array(response, dtype=complex, copy=True)
    except (TypeError, ValueError):
        raise TypeError(f"response must be a complex array, got {describe(response)}") from None
    if H.ndim == 1:
        H = H[:, None, None]
    if H.ndim != 3:
        raise ValueError(f"response must have shape (n_omega,) or (n_omega, n_outputs, n_inputs), got {H.shape}")
    if H.shape[0] != n_w:
        raise ValueError(f"response must have one row per frequency ({n_w}), got {H.shape[0]}")
    if H.shape[1] == 0 or H.shape[2] == 0:
        raise ValueError(f"response must have at least one output and one input, got shape {H.shape}")
    bad = ~np.isfinite(H)
    if np.any(bad):
        k, i, j = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"response must be finite, got {H[k, i, j]!r} at frequency index {k} "
                         f"(omega element ({i}, {j}))")
    return H


def _weight_magnitude(weight, omega: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """|weight| on the grid as an array (n_omega, n_outputs, n_inputs)."""
    n_w = omega.size
    if weight is None:
        W = np.ones(n_w)
    elif isinstance(weight, str):
        if weight != "paper":
            raise ValueError(f"weight must be 'paper', None, a SISO python-control model or an array, got {weight!r}")
        from .paper import reduction_weight
        W = np.abs(freqresp(reduction_weight(), omega)[:, 0, 0])
    elif isinstance(weight, (control.TransferFunction, control.StateSpace, control.FrequencyResponseData)):
        if weight.ninputs != 1 or weight.noutputs != 1:
            raise ValueError(f"weight must be a SISO model, got {weight.noutputs} outputs x {weight.ninputs} inputs")
        W = np.abs(freqresp(weight, omega)[:, 0, 0])
    else:
        W = check_finite_array("weight", weight)
        if np.iscomplexobj(W):
            W = np.abs(W)
        if W.shape not in ((n_w,), (n_w,) + shape):
            raise ValueError(f"weight array must have shape ({n_w},) or {(n_w,) + shape}, got {W.shape}")
        if np.any(W < 0):
            raise ValueError("weight array must be >= 0 (it multiplies the error magnitude)")
    if not np.all(np.isfinite(W)):
        raise ValueError("weight must be finite on the frequency grid (a weight pole lies on it)")
    if W.ndim == 1:
        W = np.broadcast_to(W[:, None, None], (n_w,) + shape)
    W = np.array(W, dtype=float)
    return W


def _per_element(name: str, value, shape, *, minimum: int | None = 0) -> np.ndarray:
    """An int, or an array of ints of shape (n_outputs, n_inputs), as an int array of that shape."""
    arr = np.array(value, dtype=object)
    if arr.ndim == 0:
        v = check_int(name, value, minimum=minimum)
        return np.full(shape, v, dtype=int)
    if arr.shape != shape:
        raise ValueError(f"{name} must be an integer or an array of shape {shape} (one per element), got shape "
                         f"{arr.shape}")
    out = np.empty(shape, dtype=int)
    for idx in np.ndindex(shape):
        out[idx] = check_int(f"{name}[{idx[0]}][{idx[1]}]", arr[idx], minimum=minimum)
    return out


def _fixed_zeros(fixed_zeros, shape) -> dict:
    """``{(i, j): complex array of zeros}`` from a sequence (all elements) or a dict per element."""
    def one(name, zs):
        z = np.atleast_1d(np.array(zs, dtype=complex))
        if z.ndim != 1:
            raise ValueError(f"{name} must be a 1-D sequence of zeros [rad/s], got shape {z.shape}")
        if not np.all(np.isfinite(z)):
            raise ValueError(f"{name} must be finite, got {zs!r}")
        cplx = z[np.abs(z.imag) > 0]
        if not np.allclose(np.sort_complex(cplx), np.sort_complex(cplx.conj()), rtol=1e-12, atol=0):
            raise ValueError(f"{name}: complex zeros must come in conjugate pairs, got {zs!r}")
        return z

    out = {idx: np.zeros(0, dtype=complex) for idx in np.ndindex(shape)}
    if fixed_zeros is None:
        return out
    if isinstance(fixed_zeros, dict):
        for key, zs in fixed_zeros.items():
            if not (isinstance(key, tuple) and len(key) == 2 and tuple(key) in out):
                raise ValueError(f"fixed_zeros keys must be element indices (i, j) within {shape}, got {key!r}")
            out[tuple(key)] = one(f"fixed_zeros[{key}]", zs)
        return out
    z = one("fixed_zeros", fixed_zeros)
    return {idx: z for idx in out}


# --------------------------------------------------------------------------------------------------- the core fit

def _poly_from_roots(roots) -> np.ndarray:
    """Real monic polynomial (descending powers) from roots given with their conjugates."""
    c = np.poly(np.asarray(roots, dtype=complex)) if len(roots) else np.array([1.0])
    return np.real(c)


def _ascending(p_desc) -> np.ndarray:
    return np.asarray(p_desc, dtype=float)[::-1]


def _pair_roots(roots, n: int):
    """Split *n* roots (closed under conjugation) into (quadratic (a, c) pairs, linear g or None) with
    ``x^2 + a x + c = (x - r1)(x - r2)`` and ``x + g = x - r``."""
    roots = np.asarray(roots, dtype=complex)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(roots)))) if roots.size else 0.0
    cplx = roots[roots.imag > tol]
    real = np.sort(roots[np.abs(roots.imag) <= tol].real)
    quads = [(-2.0 * r.real, abs(r) ** 2) for r in cplx]
    # pair neighbouring real roots; an odd one out becomes the linear factor
    lin = None
    if real.size % 2:
        lin = -real[-1]
        real = real[:-1]
    for k in range(0, real.size, 2):
        r1, r2 = real[k], real[k + 1]
        quads.append((-(r1 + r2), r1 * r2))
    if 2 * len(quads) + (lin is not None) != n:   # pragma: no cover - roots of a real polynomial pair up
        raise SolverError(f"denominator roots are not closed under conjugation: {roots!r}")
    return quads, lin


def _reflect(roots) -> np.ndarray:
    """Mirror right-half-plane roots into the left half plane; nudge roots on the axis slightly into it."""
    r = np.asarray(roots, dtype=complex).copy()
    r = np.where(r.real > 0, -r.conj(), r)
    scale = np.maximum(np.abs(r), 1e-12)
    on_axis = r.real > -1e-10 * scale
    r[on_axis] = -1e-10 * scale[on_axis] + 1j * r[on_axis].imag
    return r


class _Unit:
    """One fitting problem: elements sharing a denominator (one element unless ``common_denominator``)."""

    def __init__(self, x, H, W, n, m, F):
        self.x = x                      # (n_w,) complex, scaled j omega / omega0
        self.H = H                      # (n_w, n_e)
        self.W = W                      # (n_w, n_e)
        self.n = int(n)                 # denominator degree
        self.m = [int(v) for v in m]    # numerator degree per element, fixed factor excluded
        self.F = [np.polyval(f, x) for f in F]   # fixed factor values per element
        self.Fc = F                     # fixed factor coefficients (descending, in x)
        self.n_e = H.shape[1]
        self.V = x[:, None] ** np.arange(max(self.n, max(self.m)) + 1)[None, :]
        self.norm2 = float(np.sum((W * np.abs(H)) ** 2))

    # -- linear pieces ------------------------------------------------------------------------------------
    def numerators_for(self, den_roots):
        """Least-squares numerators for a fixed denominator; returns (list of ascending coefficients, D values)."""
        D = np.prod(self.x[:, None] - np.asarray(den_roots)[None, :], axis=1) if len(den_roots) else \
            np.ones_like(self.x)
        nums = []
        for e in range(self.n_e):
            A = (self.W[:, e] * self.F[e] / D)[:, None] * self.V[:, :self.m[e] + 1]
            b = self.W[:, e] * self.H[:, e]
            nums.append(_real_lstsq(A, b)[0])
        return nums, D

    def sk_step(self, prev_roots):
        """One Sanathanan--Koerner step; returns (denominator roots, rank deficiency flag)."""
        Dp = np.prod(self.x[:, None] - np.asarray(prev_roots)[None, :], axis=1)
        n = self.n
        rows_A, rows_b = [], []
        n_num = sum(mm + 1 for mm in self.m)
        off = 0
        for e in range(self.n_e):
            s = self.W[:, e] / Dp
            A = np.zeros((self.x.size, n_num + n), dtype=complex)
            A[:, off:off + self.m[e] + 1] = (s * self.F[e])[:, None] * self.V[:, :self.m[e] + 1]
            A[:, n_num:] = -(s * self.H[:, e])[:, None] * self.V[:, :n]
            off += self.m[e] + 1
            rows_A.append(A)
            rows_b.append(s * self.H[:, e] * self.V[:, n])
        theta, deficient = _real_lstsq(np.vstack(rows_A), np.concatenate(rows_b))
        d = np.concatenate([theta[n_num:], [1.0]])        # ascending, monic
        return np.roots(d[::-1]), deficient

    def cost(self, nums, D):
        r = 0.0
        for e in range(self.n_e):
            G = self.F[e] * np.polyval(nums[e][::-1], self.x) / D
            r += float(np.sum((self.W[:, e] * np.abs(self.H[:, e] - G)) ** 2))
        return r

    # -- nonlinear refinement -----------------------------------------------------------------------------
    def _unpack(self, theta, stable):
        n_num = sum(mm + 1 for mm in self.m)
        nums, off = [], 0
        for mm in self.m:
            nums.append(theta[off:off + mm + 1])
            off += mm + 1
        f = theta[n_num:]
        return nums, f

    def _den(self, f, stable):
        """D(x) and d log D / d f_k for the factor parameters f."""
        x = self.x
        nq = self.n // 2
        D = np.ones_like(x)
        dlog = []
        for q in range(nq):
            a, c = f[2 * q], f[2 * q + 1]
            if stable:
                a, c = np.exp(a), np.exp(c)
            Q = x * x + a * x + c
            D = D * Q
            dlog.append((a if stable else 1.0) * x / Q)
            dlog.append((c if stable else 1.0) / Q)
        if self.n % 2:
            g = np.exp(f[-1]) if stable else f[-1]
            L = x + g
            D = D * L
            dlog.append((g if stable else 1.0) / L)
        return D, dlog

    def residual(self, theta, stable):
        nums, f = self._unpack(theta, stable)
        D, _ = self._den(f, stable)
        out = []
        for e in range(self.n_e):
            G = self.F[e] * np.polyval(nums[e][::-1], self.x) / D
            out.append(self.W[:, e] * (self.H[:, e] - G))
        r = np.concatenate(out)
        return np.concatenate([r.real, r.imag])

    def jacobian(self, theta, stable):
        nums, f = self._unpack(theta, stable)
        D, dlog = self._den(f, stable)
        n_num = sum(mm + 1 for mm in self.m)
        n_w = self.x.size
        J = np.zeros((n_w * self.n_e, theta.size), dtype=complex)
        off = 0
        for e in range(self.n_e):
            rows = slice(e * n_w, (e + 1) * n_w)
            base = self.W[:, e] * self.F[e] / D
            J[rows, off:off + self.m[e] + 1] = -base[:, None] * self.V[:, :self.m[e] + 1]
            G = base * np.polyval(nums[e][::-1], self.x)
            for k, dl in enumerate(dlog):
                J[rows, n_num + k] = G * dl
            off += self.m[e] + 1
        return np.vstack([J.real, J.imag])

    def pack(self, nums, roots, stable):
        quads, lin = _pair_roots(roots, self.n)
        f = []
        for a, c in quads:
            f += [np.log(a), np.log(c)] if stable else [a, c]
        if lin is not None:
            f.append(np.log(lin) if stable else lin)
        return np.concatenate([np.concatenate(nums), np.array(f, dtype=float)])

    def roots_of(self, f, stable):
        roots = []
        nq = self.n // 2
        for q in range(nq):
            a, c = f[2 * q], f[2 * q + 1]
            if stable:
                a, c = np.exp(a), np.exp(c)
            roots.extend(np.roots([1.0, a, c]))
        if self.n % 2:
            g = np.exp(f[-1]) if stable else f[-1]
            roots.append(-g)
        return np.array(roots, dtype=complex)


def _real_lstsq(A, b):
    """Least squares over real unknowns for complex equations ``A theta = b`` with column scaling.

    Returns ``(theta, rank_deficient)``.
    """
    Ar = np.vstack([A.real, A.imag])
    br = np.concatenate([b.real, b.imag])
    if Ar.shape[1] == 0:
        return np.zeros(0), False
    scale = np.linalg.norm(Ar, axis=0)
    scale[scale == 0] = 1.0
    sol, _, rank, sv = np.linalg.lstsq(Ar / scale, br, rcond=None)
    deficient = rank < Ar.shape[1] or (sv.size and sv[-1] < 1e-13 * sv[0])
    return sol / scale, bool(deficient)


def _fit_unit(unit: _Unit, *, stable: bool, sk_iterations: int, refine: bool, x_lo: float, x_hi: float):
    """Fit one unit; returns a dict with roots (in x), numerators (ascending, fixed factor excluded), cost, info."""
    n = unit.n
    info = {"sk_iterations": 0, "lm_nfev": 0, "lm_status": None, "rank_deficient": False}
    if unit.norm2 == 0.0:                       # identically zero element(s)
        return {"roots": np.zeros(0) if n == 0 else _reflect(-np.geomspace(x_lo, x_hi, n)),
                "nums": [np.zeros(mm + 1) for mm in unit.m], "cost": 0.0, **info}
    if n == 0:
        nums, D = unit.numerators_for([])
        return {"roots": np.zeros(0, dtype=complex), "nums": nums, "cost": unit.cost(nums, D), **info}

    roots = -np.geomspace(x_lo, x_hi, n).astype(complex)
    best = None
    prev_cost = np.inf
    for it in range(1, sk_iterations + 1):
        new_roots, deficient = unit.sk_step(roots)
        info["rank_deficient"] |= deficient
        if not np.all(np.isfinite(new_roots)):
            break
        roots = new_roots
        cand = _reflect(roots) if stable else roots
        nums, D = unit.numerators_for(cand)
        c = unit.cost(nums, D)
        info["sk_iterations"] = it
        if best is None or c < best["cost"]:
            best = {"roots": cand, "nums": nums, "cost": c}
        if c <= 1e-26 * unit.norm2 or (np.isfinite(prev_cost) and abs(prev_cost - c) <= 1e-10 * prev_cost):
            break
        prev_cost = c
    if best is None:
        raise SolverError("Sanathanan-Koerner iteration produced no finite denominator (the data may be all zero "
                          "at the chosen orders)")
    if refine:
        theta0 = unit.pack(best["nums"], best["roots"], stable)
        if not np.all(np.isfinite(theta0)):
            theta0 = None
        if theta0 is not None and theta0.size:
            try:
                sol = scipy.optimize.least_squares(
                    unit.residual, theta0, jac=unit.jacobian, args=(stable,), method="lm", x_scale="jac",
                    ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=200 * (theta0.size + 1))
            except (ValueError, np.linalg.LinAlgError) as exc:   # pragma: no cover - defensive
                sol = None
                info["lm_status"] = f"failed: {exc}"
            if sol is not None:
                info["lm_nfev"] = int(sol.nfev)
                info["lm_status"] = str(sol.message)
                nums, f = unit._unpack(sol.x, stable)
                lm_roots = unit.roots_of(f, stable)
                D = np.prod(unit.x[:, None] - lm_roots[None, :], axis=1)
                c = unit.cost([np.asarray(v) for v in nums], D)
                if np.isfinite(c) and c <= best["cost"]:
                    best = {"roots": lm_roots, "nums": [np.asarray(v) for v in nums], "cost": c}
    return {**best, **info}


# --------------------------------------------------------------------------------------------------- results

def _factors_from(gain: float, zeros, poles):
    """The eq. (19) layout: (gain, zeros, denominator factors in s, descending powers)."""
    zeros = np.asarray(zeros, dtype=complex)
    poles = np.asarray(poles, dtype=complex)

    def split(r):
        tol = 1e-9 * max(1.0, float(np.max(np.abs(r)))) if r.size else 0
        real = np.sort(r[np.abs(r.imag) <= tol].real)[::-1]
        cplx = r[r.imag > tol]
        return real, cplx[np.argsort(-np.abs(cplx))]

    zr, zc = split(zeros)
    zlist = sorted([float(v) for v in zr] + [complex(v) for v in zc] + [complex(v.conjugate()) for v in zc],
                   key=lambda v: -abs(v))
    pr, pc = split(poles)
    real_f = sorted([[1.0, float(-v)] for v in pr], key=lambda f: -abs(f[1]))
    cplx_f = [[1.0, float(-2 * v.real), float(abs(v) ** 2)] for v in pc]
    return float(gain), zlist, real_f + cplx_f


@dataclass(repr=False)
class FrequencyFitResult:
    """Result of :func:`fit_frequency_response`.

    Attributes
    ----------
    model : control.TransferFunction
        Continuous-time fit (``dt = 0``), one rational function per element.
    omega : ndarray (n_omega,)
        The frequency grid [rad/s].
    response : ndarray (n_omega, n_outputs, n_inputs)
        The fitted data.
    weight : ndarray (n_omega, n_outputs, n_inputs)
        ``|w|`` on the grid.
    fitted : ndarray (n_omega, n_outputs, n_inputs)
        The model's response on the grid.
    orders, num_orders : ndarray of int (n_outputs, n_inputs)
        Denominator and numerator degree per element (the numerator degree includes fixed zeros).
    rel_error : ndarray (n_outputs, n_inputs)
        Weighted relative error ``||w (H - G)|| / ||w H||`` over the grid, per element.
    abs_error : ndarray (n_outputs, n_inputs)
        ``||w (H - G)||`` per element (the square root of that element's share of the criterion).
    factors : dict
        ``(i, j) -> (gain, zeros, denominator factors)`` in the layout of :data:`sysid.paper.EQ19`:
        ``G_ij(s) = gain * prod(s - z) / prod(factor(s))``; real poles ``p`` as ``[1, -p]``, complex pairs as
        ``[1, 2 zeta w_n, w_n^2]``.
    order_scan : dict
        With ``orders="auto"``: ``(i, j)`` (or ``(i, None)`` with a common denominator) -> list of
        ``(order, rel_error)`` tried.
    info : dict
        Per fitted unit: Sanathanan--Koerner iterations, Levenberg--Marquardt evaluations and message.
    """

    model: control.TransferFunction
    omega: np.ndarray
    response: np.ndarray
    weight: np.ndarray
    fitted: np.ndarray
    orders: np.ndarray
    num_orders: np.ndarray
    rel_error: np.ndarray
    abs_error: np.ndarray
    factors: dict
    common_denominator: bool = False
    stable: bool = True
    omega0: float = 1.0
    order_scan: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    # (StateSpace attributes pickle through the reducer registered in sysid._lti)

    @property
    def max_rel_error(self) -> float:
        """Largest weighted relative error over the elements."""
        return float(np.max(self.rel_error))

    @property
    def criterion(self) -> float:
        """The weighted criterion ``sum_k sum_ij w^2 |H - G|^2``."""
        return float(np.sum(self.abs_error ** 2))

    def _labels(self):
        return list(self.model.input_labels), list(self.model.output_labels)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per element: orders, gain, zeros, poles (rad/s) and weighted errors."""
        inputs, outputs = self._labels()
        rows = []
        for (i, j), (gain, zeros, facs) in sorted(self.factors.items()):
            poles = np.concatenate([np.roots(f) for f in facs]) if facs else np.zeros(0)
            rows.append({"output": outputs[i], "input": inputs[j], "order": int(self.orders[i, j]),
                         "num_order": int(self.num_orders[i, j]), "gain": gain, "zeros": list(zeros),
                         "poles": list(poles), "den_factors": facs,
                         "rel_error": float(self.rel_error[i, j]), "abs_error": float(self.abs_error[i, j])})
        return pd.DataFrame(rows)

    def summary(self) -> str:
        """A text report: settings and, per element, the eq. (19)-form factors and the weighted errors."""
        inputs, outputs = self._labels()
        lines = [f"Frequency-response fit: {len(outputs)} output(s) x {len(inputs)} input(s), "
                 f"{self.omega.size} frequencies {self.omega[0]:.3g}..{self.omega[-1]:.3g} rad/s",
                 f"  common denominator: {self.common_denominator}; stability enforced: {self.stable}; "
                 f"max weighted relative error {self.max_rel_error:.3g}"]
        for (i, j), (gain, zeros, facs) in sorted(self.factors.items()):
            zs = " ".join(_fmt_zero(z) for z in zeros)
            ds = " ".join("(" + " + ".join(_fmt_factor(f)) + ")" for f in facs)
            lines.append(f"  {outputs[i]} <- {inputs[j]}: order {self.orders[i, j]}/{self.num_orders[i, j]}"
                         f"{self._element_note(i, j)}, rel. error {self.rel_error[i, j]:.3g}")
            lines.append(f"      {gain:.6g} {zs} / {ds or '1'}{self._formula_suffix(i, j)}")
        return "\n".join(lines)

    def _element_note(self, i, j) -> str:
        return ""

    def _formula_suffix(self, i, j) -> str:
        return ""

    def __repr__(self) -> str:
        return (f"<{type(self).__name__}: {self.model.noutputs}x{self.model.ninputs}, orders "
                f"{self.orders.tolist()}, max rel. error {self.max_rel_error:.3g}>")

    def _curve_labels(self, i, j):
        """Legend names of the two responses drawn per element: the data and the fitted model."""
        return "data", f"fit (order {self.orders[i, j]})"

    def plot(self, ax=None):
        """Bode plot of data versus fit per element, with ``|w|`` on a secondary axis of each magnitude plot.

        Magnitudes are absolute values (``[abs]``, in the units of the response: output unit per input unit),
        phases in degrees, frequencies in rad/s; the legend names both responses.

        Parameters
        ----------
        ax : array of matplotlib Axes, shape (2 n_outputs, n_inputs), optional
            Magnitude axes on even rows, phase axes on odd rows.  A new figure is made when omitted.

        Returns
        -------
        ndarray of Axes
            The axes drawn on (shape ``(2 n_outputs, n_inputs)``).
        """
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter

        ny, nu = self.orders.shape
        if ax is None:
            fig, ax = plt.subplots(2 * ny, nu, figsize=(5.5 * nu, 4.4 * ny), sharex=True, squeeze=False)
            fig.subplots_adjust(hspace=0.25, wspace=0.3)
        ax = np.asarray(ax, dtype=object).reshape(-1)
        if ax.size != 2 * ny * nu:
            raise ValueError(f"ax must hold {2 * ny * nu} axes (2 per element: magnitude, phase), got {ax.size}")
        ax = ax.reshape(2 * ny, nu)
        inputs, outputs = self._labels()
        w = self.omega
        for i in range(ny):
            for j in range(nu):
                am, ap = ax[2 * i, j], ax[2 * i + 1, j]
                lab_data, lab_fit = self._curve_labels(i, j)
                am.loglog(w, np.abs(self.response[:, i, j]), "k-", lw=2, alpha=0.5, label=lab_data)
                am.loglog(w, np.abs(self.fitted[:, i, j]), "C1--", label=lab_fit)
                aw = am.twinx()
                aw.loglog(w, self.weight[:, i, j], "C2:", label="|weight|")
                aw.yaxis.set_minor_formatter(NullFormatter())
                aw.tick_params(axis="y", colors="C2", labelsize=7)
                if j == nu - 1:
                    aw.set_ylabel("|w| [abs]", color="C2")
                am.set_title(f"{outputs[i]} <- {inputs[j]}", fontsize=9)
                ap.semilogx(w, np.degrees(np.unwrap(np.angle(self.response[:, i, j]))), "k-", lw=2, alpha=0.5)
                ap.semilogx(w, np.degrees(np.unwrap(np.angle(self.fitted[:, i, j]))), "C1--")
                if j == 0:
                    ap.set_ylabel("phase [deg]")
                    am.set_ylabel("|G| [abs]")
                if i == ny - 1:
                    ap.set_xlabel("frequency [rad/s]")
                if i == 0 and j == 0 or self._curve_labels(i, j) != self._curve_labels(0, 0):
                    lines = am.get_lines() + aw.get_lines()
                    am.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="lower left")
        return ax


@dataclass(repr=False)
class ReductionResult(FrequencyFitResult):
    """Result of :func:`reduce_model`: a :class:`FrequencyFitResult` plus the model that was reduced, the dead
    times kept outside the reduced model, and what a model file needs to keep (``docs/method.md`` §9.3).

    The reduced element ``(i, j)`` is ``model[i, j](s) exp(-io_delay[i, j] s)``: ``model`` is the rational,
    delay-free part, and the reduced model acts on the same signals (same operating point, scaling and
    preprocessing ``history``) as the model it came from.

    Attributes
    ----------
    original : control.StateSpace, control.TransferFunction or control.FrequencyResponseData
        The model that was reduced (unchanged; the ``.model`` of an estimation result).
    original_order : int
        Its number of states (state space) or the largest element denominator degree (transfer function); dead-time
        shift registers included.
    element_orders : ndarray of int (n_outputs, n_inputs)
        Order of each element of the original without its dead time (states of a minimal realisation): the largest
        order an element can be reduced to.
    d2c : str
        How a sampled model was fitted: ``"zoh"`` (exact ZOH continuous equivalent), ``"response"`` (its response
        at ``exp(j omega dt)``), ``"mixed"`` (per element, see ``d2c_elements``); ``"continuous"`` otherwise.
    d2c_elements : ndarray of str (n_outputs, n_inputs)
        The same per element.
    io_delay : ndarray (n_outputs, n_inputs)
        Dead time [s] of each reduced element, not inside ``model``: the dead time separated from the original
        (``dead_time_samples * dt``) plus the dead times given outside it (``io_delay`` of :func:`reduce_model`,
        ``io_delay`` of a reduced result).  :func:`sysid.save_model` stores it as the file's ``io_delay``.
    dead_time_samples : ndarray of int (n_outputs, n_inputs)
        The part of ``io_delay`` that was inside the sampled original, in samples (zeros for a continuous one).
    dt : float
        Sample time of the original [s] (0 for a continuous one).
    history, input_units, output_units
        Those of the estimation result that was reduced (empty / None for a bare model), the history with the
        reduction appended; ``sysid.save_model(path, res)`` writes them, so a reduced file keeps the operating
        point.  For a model read with ``load_model(path, info=True)``, save the reduced model as ``sysid reduce``
        does: ``save_model(out, res.model, history=info["history"], io_delay=res.io_delay, physical=True,
        scaling=...)`` with the operating point and scaling from *info*.
    weight_kind : str
        The error weight used: ``"none"``, ``"paper"``, ``"model"`` or ``"array"``.
    """

    original: object = None
    original_order: int = 0
    d2c: str = "continuous"
    element_orders: np.ndarray | None = None
    d2c_elements: np.ndarray | None = None
    io_delay: np.ndarray | None = None
    dead_time_samples: np.ndarray | None = None
    dt: float = 0.0
    history: list = field(default_factory=list)
    input_units: list | None = None
    output_units: list | None = None
    weight_kind: str = "none"

    def __post_init__(self):
        shape = self.orders.shape
        if self.io_delay is None:
            self.io_delay = np.zeros(shape)
        if self.dead_time_samples is None:
            self.dead_time_samples = np.zeros(shape, dtype=int)
        if self.d2c_elements is None:
            self.d2c_elements = np.full(shape, self.d2c, dtype=object)

    @property
    def has_dead_time(self) -> bool:
        """True when some reduced element has a dead time (``io_delay > 0``)."""
        return bool(np.any(self.io_delay > 0))

    def to_discrete(self, dt=None) -> control.StateSpace:
        """The reduced model sampled with a zero-order hold at *dt* (default: the original's), with its dead times
        as exact shift registers (:func:`sysid.add_io_delay`): the model to simulate against sampled data.

        Raises ValueError when a dead time is not a whole number of samples of *dt* (then approximate it, e.g.
        with ``control.pade``, on :attr:`model`).
        """
        from ._modelio import add_io_delay

        if dt is None:
            if not self.dt:
                raise ValueError("the original model is continuous: give the sample time dt [s]")
            dt = self.dt
        dt = check_positive("dt", dt)
        d = self.io_delay / dt
        if not np.allclose(d, np.round(d), rtol=0, atol=1e-6):
            raise ValueError(f"the dead times {self.io_delay.tolist()} s are not whole multiples of dt = {dt:g} s; "
                             f"approximate them on .model instead (e.g. control.pade)")
        ss = control.sample_system(as_statespace(self.model), dt, method="zoh")
        ss = control.ss(ss.A, ss.B, ss.C, ss.D, dt, inputs=list(self.model.input_labels),
                        outputs=list(self.model.output_labels))
        return add_io_delay(ss, np.round(d).astype(int))

    def to_dict(self) -> dict:
        """The reduction as a JSON-ready dict (what ``sysid reduce`` stores in the model file's ``meta``)."""
        from ._data import jsonable

        inputs, outputs = self._labels()
        return jsonable({
            "weight": self.weight_kind, "d2c": self.d2c,
            "omega_min": float(self.omega[0]), "omega_max": float(self.omega[-1]), "n_omega": int(self.omega.size),
            "original_order": int(self.original_order), "element_orders": self.element_orders,
            "orders": self.orders, "num_orders": self.num_orders, "rel_error": self.rel_error,
            "common_denominator": bool(self.common_denominator), "io_delay": self.io_delay,
            "dead_time_samples": self.dead_time_samples,
            "factors": [{"output": outputs[i], "input": inputs[j], "gain": g, "zeros": list(z), "den_factors": f,
                         "io_delay": float(self.io_delay[i, j])}
                        for (i, j), (g, z, f) in sorted(self.factors.items())],
        })

    def to_dataframe(self) -> pd.DataFrame:
        """One row per element: orders, gain, zeros, poles (rad/s), dead time [s] and weighted errors."""
        df = super().to_dataframe()
        df.insert(df.columns.get_loc("gain"), "dead_time", [float(self.io_delay[i, j])
                                                            for (i, j) in sorted(self.factors)])
        return df

    def _curve_labels(self, i, j):
        """Legend names: the model that was reduced and the reduced model, each with its order."""
        if isinstance(self.original, control.FrequencyResponseData):
            first = "model (frequency response)"
        else:
            kind = ", sampled" if is_discrete(self.original) else ""
            first = f"model (order {self.original_order}{kind})"
        if self.dead_time_samples[i, j]:
            first += ", dead time removed"
        return first, f"reduced model (order {self.orders[i, j]})"

    def _element_note(self, i, j) -> str:
        d = float(self.io_delay[i, j])
        if d <= 0:
            return ""
        k = int(self.dead_time_samples[i, j])
        return f", dead time {d:.6g} s" + (f" ({k} samples inside the model)" if k else "")

    def _formula_suffix(self, i, j) -> str:
        d = float(self.io_delay[i, j])
        return f" * exp(-{d:.6g} s)" if d > 0 else ""

    def summary(self) -> str:
        if is_discrete(self.original):
            how = {"zoh": "its exact ZOH continuous equivalent", "response": "its response at exp(j w dt)",
                   "mixed": "its exact ZOH continuous equivalent where one exists, else its response at "
                            "exp(j w dt)"}[self.d2c]
            kind = f"a discrete (dt = {self.dt:g} s; fitted through {how})"
        else:
            kind = "a continuous"
        what = ("frequency-response data" if isinstance(self.original, control.FrequencyResponseData) else
                f"model of order {self.original_order}")
        head = f"Model reduction of {kind} {what} to continuous elements of orders {self.orders.tolist()}"
        if np.any(self.dead_time_samples):
            head += ("\n  dead times kept outside the rational part [s]: "
                     f"{np.round(self.io_delay, 12).tolist()} (docs/method.md §9.3)")
        elif self.has_dead_time:
            head += f"\n  dead times outside the model [s]: {np.round(self.io_delay, 12).tolist()}"
        if self.d2c == "mixed":
            inputs, outputs = self._labels()
            head += "\n  fitted through the response at exp(j w dt) (no ZOH equivalent): " + ", ".join(
                f"{outputs[i]} <- {inputs[j]}" for i, j in np.argwhere(self.d2c_elements == "response"))
        return head + "\n" + super().summary()


def _fmt_zero(z) -> str:
    z = complex(z)
    if z.imag == 0:
        return f"(s {'-' if z.real >= 0 else '+'} {abs(z.real):.6g})"
    return f"(s - {_fmt(z)})"


def _fmt(z) -> str:
    z = complex(z)
    return f"{z.real:.6g}" if z.imag == 0 else f"({z.real:.6g}{z.imag:+.6g}j)"


def _fmt_factor(f) -> list[str]:
    deg = len(f) - 1
    terms = []
    for k, c in enumerate(f):
        p = deg - k
        terms.append(("s^2" if p == 2 else "s" if p == 1 else f"{c:.6g}") if c == 1 and p > 0 else
                     f"{c:.6g}" + ("" if p == 0 else " s" if p == 1 else f" s^{p}"))
    return terms


# --------------------------------------------------------------------------------------------------- public API

def fit_frequency_response(omega, response, *, orders, num_orders=None, weight=None, common_denominator=False,
                           stable=True, fixed_zeros=None, max_order=8, tol=1e-3, sk_iterations=50,
                           refine=True, biproper=None, inputs=None, outputs=None,
                           name=None) -> FrequencyFitResult:
    """Fit a continuous-time rational transfer matrix to frequency-response data.

    Minimises ``sum_k w_k^2 |H_ij(j omega_k) - N_ij(j omega_k) / D_ij(j omega_k)|^2`` for every element (or, with
    ``common_denominator``, the sum over the elements of one output with ``D_i`` shared): Sanathanan--Koerner
    iterations in the scaled variable ``s / omega0``, then Levenberg--Marquardt on the true criterion
    (``docs/method.md`` §9.1-9.2).

    Parameters
    ----------
    omega : array_like (n_omega,)
        Frequencies [rad/s], >= 0, strictly increasing.
    response : array_like, complex, (n_omega,) or (n_omega, n_outputs, n_inputs)
        ``H(j omega)``; finite.
    orders : int, array of int (n_outputs, n_inputs), or "auto"
        Denominator degree per element (per output with ``common_denominator``, where every element of a row must
        then have the same order).  ``"auto"`` scans 1..``max_order`` (0 only where ``max_order`` is 0) and keeps
        the smallest order whose weighted relative error is <= *tol* (the least error when none is).
    num_orders : int or array of int, optional
        Numerator degree per element, fixed zeros included; default ``orders - 1`` (strictly proper, as eq. (19)),
        or ``orders`` where *biproper* is set.  Must not exceed *orders* (improper fits are refused).
    weight : None, "paper", SISO python-control model, or array (n_omega,) / (n_omega, n_outputs, n_inputs)
        Error weight ``w``; a model is used through ``|w(j omega)|``; "paper" is the paper's ``GW``
        (:func:`sysid.paper.reduction_weight`); None is 1.
    common_denominator : bool
        One denominator per output (row), shared by that output's elements.
    stable : bool
        Enforce stable poles (reflection after SK, Hurwitz factor parametrisation in the refinement).
    fixed_zeros : sequence of complex, or dict ``{(i, j): sequence}``, optional
        Zeros [rad/s] held fixed (roots of the numerator, e.g. ``[0.0105]`` for eq. (19)); a sequence applies to
        every element.  Complex zeros must come with their conjugates.
    max_order : int or array of int (n_outputs, n_inputs)
        Largest order tried by ``orders="auto"``, for all elements or per element (with ``common_denominator``
        the largest of an output's elements applies to that output).
    tol : float
        Acceptance level of ``orders="auto"`` (default 1e-3, for noise-free responses; :func:`reduce_model`
        defaults to :data:`AUTO_TOL`).
    sk_iterations : int
        Most Sanathanan--Koerner iterations.
    refine : bool
        Run the Levenberg--Marquardt refinement (default True).
    biproper : bool or array of bool (n_outputs, n_inputs), optional
        Elements whose default numerator degree (and that of the ``orders="auto"`` scan) is ``orders`` instead of
        ``orders - 1``: elements with a direct term.
    inputs, outputs, name : optional
        Signal names and model name of the result's ``TransferFunction`` (any text: a ``"."``, which
        python-control refuses in names, becomes ``"_"``).

    Returns
    -------
    FrequencyFitResult

    Raises
    ------
    ValueError
        Non-finite response or weight, unsorted/duplicate/negative frequencies, fewer frequencies than free
        parameters in a fit, orders that cannot be met (negative, numerator above denominator, more fixed zeros
        than the numerator degree, unequal orders within a row with a common denominator).
    TypeError
        Non-numeric arguments.

    Warns
    -----
    IllConditionedWarning
        When the linear least-squares problems are rank deficient (orders above what the data determine).

    References
    ----------
    Sanathanan & Koerner, IEEE TAC 8(1):56-58, 1963; ``docs/method.md`` §9; the paper's section 4.3 (reduction with GW).

    Examples
    --------
    >>> import numpy as np, control
    >>> g = control.tf([1.0, 2.0], [1.0, 3.0, 2.5])
    >>> w = np.logspace(-2, 2, 60)
    >>> res = fit_frequency_response(w, g(1j * w), orders=2)
    >>> bool(np.allclose(res.model.den[0][0], [1.0, 3.0, 2.5]))
    True
    """
    omega = _check_omega(omega)
    H = _check_response(response, omega.size)
    n_w, ny, nu = H.shape
    shape = (ny, nu)
    W = _weight_magnitude(weight, omega, shape)
    stable = bool(stable)
    common = bool(common_denominator)
    sk_iterations = check_int("sk_iterations", sk_iterations, minimum=1)
    tol = check_positive("tol", tol)
    Z = _fixed_zeros(fixed_zeros, shape)
    n_fixed = np.array([[Z[(i, j)].size for j in range(nu)] for i in range(ny)])
    if biproper is None:
        bip = np.zeros(shape, dtype=int)
    else:
        bip = np.array(biproper, dtype=object)
        if bip.ndim == 0:
            bip = np.full(shape, bip.item(), dtype=object)
        if bip.shape != shape or not all(isinstance(v, (bool, np.bool_)) for v in bip.ravel()):
            raise ValueError(f"biproper must be True/False or an array of them of shape {shape}, got "
                             f"{describe(biproper)}")
        bip = bip.astype(bool).astype(int)

    auto = isinstance(orders, str)
    if auto:
        if orders != "auto":
            raise ValueError(f"orders must be an integer, an array of integers or 'auto', got {orders!r}")
        if num_orders is not None:
            raise ValueError("num_orders cannot be given with orders='auto' (the scan uses orders - 1, or orders "
                             "where biproper is set)")
        cap = _per_element("max_order", max_order, shape, minimum=0)
        if np.ndim(np.array(max_order, dtype=object)) == 0 and cap.flat[0] < 1:
            raise ValueError(f"max_order must be >= 1, got {max_order!r}")
        if common:
            cap = np.repeat(cap.max(axis=1, keepdims=True), nu, axis=1)
            n_fixed_row = np.repeat(n_fixed.max(axis=1, keepdims=True), nu, axis=1)
        else:
            n_fixed_row = n_fixed
        candidates = {}
        for idx in np.ndindex(shape):
            lo = int(n_fixed_row[idx]) + 1 if n_fixed_row[idx] else (1 if cap[idx] >= 1 else 0)
            candidates[idx] = list(range(lo, int(cap[idx]) + 1))
            if not candidates[idx]:
                raise ValueError(f"orders='auto' with max_order={int(cap[idx])} for element {idx} cannot hold "
                                 f"{int(n_fixed_row[idx])} fixed zeros in a strictly proper fit")
    else:
        n_arr = _per_element("orders", orders, shape, minimum=0)
        m_arr = n_arr - 1 + bip if num_orders is None else _per_element("num_orders", num_orders, shape,
                                                                          minimum=0)
        if num_orders is None:
            m_arr = np.maximum(m_arr, 0)
        if np.any(m_arr > n_arr):
            i, j = np.argwhere(m_arr > n_arr)[0]
            raise ValueError(f"num_orders[{i}][{j}] = {m_arr[i, j]} exceeds orders[{i}][{j}] = {n_arr[i, j]}: "
                             f"improper fits are not supported")
        if np.any(n_fixed > m_arr):
            i, j = np.argwhere(n_fixed > m_arr)[0]
            raise ValueError(f"element ({i}, {j}) has {n_fixed[i, j]} fixed zeros but numerator degree "
                             f"{m_arr[i, j]}: the orders cannot hold the fixed zeros")
        if common:
            for i in range(ny):
                if len(set(n_arr[i].tolist())) != 1:
                    raise ValueError(f"with common_denominator=True every element of output {i} needs the same "
                                     f"order, got {n_arr[i].tolist()}")

    pos = omega[omega > 0]
    omega0 = float(np.sqrt(pos[0] * pos[-1]))
    x = 1j * omega / omega0
    x_lo, x_hi = pos[0] / omega0, pos[-1] / omega0
    Fpoly = {k: _poly_from_roots(v / omega0) for k, v in Z.items()}   # fixed factor in x, descending

    units = [[(i, j)] for i in range(ny) for j in range(nu)] if not common else \
        [[(i, j) for j in range(nu)] for i in range(ny)]

    def run(unit_idx, n, m):
        """Fit one unit with denominator degree n and numerator degrees m (fixed zeros included)."""
        free = [m[k] - n_fixed[idx] for k, idx in enumerate(unit_idx)]
        n_par = sum(f + 1 for f in free) + n
        n_pts = n_w * len(unit_idx) if common else n_w
        if n_pts < n_par:
            where = f"output {unit_idx[0][0]}" if common else f"element {unit_idx[0]}"
            raise ValueError(f"{where}: fewer frequency points ({n_pts}) than free parameters ({n_par}) at order "
                             f"{n}; use more frequencies or lower orders")
        cols = [idx[1] for idx in unit_idx]
        i = unit_idx[0][0]
        unit = _Unit(x, H[:, i, cols], W[:, i, cols], n, free, [Fpoly[idx] for idx in unit_idx])
        res = _fit_unit(unit, stable=stable, sk_iterations=sk_iterations, refine=refine, x_lo=x_lo, x_hi=x_hi)
        res["unit"] = unit
        return res

    n_out = np.zeros(shape, dtype=int)
    m_out = np.zeros(shape, dtype=int)
    fits = {}
    scan = {}
    for unit_idx in units:
        if auto:
            tried, chosen = [], None
            for n in candidates[unit_idx[0]]:
                res = run(unit_idx, n, [max(n - 1 + bip[idx], 0) for idx in unit_idx])
                rel = float(np.sqrt(res["cost"] / res["unit"].norm2)) if res["unit"].norm2 > 0 else 0.0
                tried.append((n, rel))
                if chosen is None or rel < chosen[1]:
                    chosen = (n, rel, res)
                if rel <= tol:
                    chosen = (n, rel, res)
                    break
            key = unit_idx[0] if not common else (unit_idx[0][0], None)
            scan[key] = tried
            n_sel, res = chosen[0], chosen[2]
            m_sel = [max(n_sel - 1 + bip[idx], 0) for idx in unit_idx]
        else:
            n_sel = int(n_arr[unit_idx[0]])
            m_sel = [int(m_arr[idx]) for idx in unit_idx]
            res = run(unit_idx, n_sel, m_sel)
        for k, idx in enumerate(unit_idx):
            n_out[idx], m_out[idx] = n_sel, m_sel[k]
        fits[tuple(unit_idx)] = res

    # assemble the model in s
    nums = [[None] * nu for _ in range(ny)]
    dens = [[None] * nu for _ in range(ny)]
    factors = {}
    info = {}
    rank_def = []
    for unit_idx, res in fits.items():
        unit = res["unit"]
        roots_x = np.asarray(res["roots"], dtype=complex)
        poles = roots_x * omega0
        info[unit_idx if common else unit_idx[0]] = {k: res[k] for k in ("sk_iterations", "lm_nfev", "lm_status",
                                                                          "rank_deficient")}
        if res["rank_deficient"]:
            rank_def.append(unit_idx)
        for k, idx in enumerate(unit_idx):
            n = unit.n
            b = np.asarray(res["nums"][k], dtype=float)               # ascending, in x, free part
            full_x = np.polymul(unit.Fc[k], b[::-1])                  # descending, in x
            m = full_x.size - 1
            # N(x)/D(x) with D monic in x: multiply through by omega0^n to get D monic in s
            num_s = np.array([c * omega0 ** (n - (m - p)) for p, c in enumerate(full_x)])
            den_s = _poly_from_roots(poles)
            if not np.any(num_s != 0):
                num_s = np.array([0.0])
            nums[idx[0]][idx[1]] = num_s
            dens[idx[0]][idx[1]] = den_s
            free_zeros = np.roots(b[::-1]) * omega0 if np.any(b != 0) and b.size > 1 else np.zeros(0)
            lead = np.trim_zeros(num_s, "f")
            gain = float(lead[0]) if lead.size else 0.0
            zeros = np.concatenate([Z[idx], free_zeros]) if gain != 0 else np.zeros(0)
            factors[idx] = _factors_from(gain, zeros, poles)
    if rank_def:
        warnings.warn(f"rank-deficient least squares in the fit of {rank_def}: the orders exceed what the data "
                      f"determine (near pole-zero cancellations); the result is one of many equivalent fits",
                      IllConditionedWarning, stacklevel=2)
    kw = {}
    if inputs is not None:
        kw["inputs"] = [signal_name(v) for v in inputs]
    if outputs is not None:
        kw["outputs"] = [signal_name(v) for v in outputs]
    if system_name(name) is not None:
        kw["name"] = system_name(name)
    model = control.tf(nums, dens, **kw)
    fitted = freqresp(model, omega)
    err = np.sqrt(np.sum((W * np.abs(H - fitted)) ** 2, axis=0))
    ref = np.sqrt(np.sum((W * np.abs(H)) ** 2, axis=0))
    rel = np.where(ref > 0, err / np.where(ref > 0, ref, 1.0), 0.0)
    return FrequencyFitResult(model=model, omega=omega, response=H, weight=W, fitted=fitted, orders=n_out,
                              num_orders=m_out, rel_error=rel, abs_error=err, factors=factors,
                              common_denominator=common, stable=stable, omega0=omega0, order_scan=scan, info=info)


def _model_order(model) -> int:
    if isinstance(model, control.StateSpace):
        return int(model.nstates)
    return int(max(len(np.trim_zeros(np.atleast_1d(model.den[i][j]), "f")) - 1
                   for i in range(model.noutputs) for j in range(model.ninputs)))


def _element_orders(model) -> np.ndarray | None:
    """Denominator degree of each element for a transfer function (None for state space: no per-element order)."""
    if not isinstance(model, control.TransferFunction):
        return None
    return np.array([[len(np.trim_zeros(np.atleast_1d(model.den[i][j]), "f")) - 1 for j in range(model.ninputs)]
                     for i in range(model.noutputs)])


def default_grid(model, n_points: int = 200) -> np.ndarray:
    """A log-spaced grid covering the model's poles: 0.1 x the slowest to 10 x the fastest pole (capped at the
    Nyquist frequency ``pi/dt`` of a sampled model), at most 7 decades wide."""
    mag = pole_rates(model)
    hi = np.pi / (1.0 if model.dt is True else float(model.dt)) if is_discrete(model) else None
    if mag.size == 0:
        lo_m, hi_m = 1e-3, 1e3
    else:
        lo_m, hi_m = mag.min() / 10, mag.max() * 10
    if hi is None:
        hi = hi_m
    hi = min(hi, hi_m) if not is_discrete(model) else hi
    lo = max(min(lo_m, hi / 100), hi * 1e-7)
    return np.geomspace(lo, hi, n_points)


def _d2c_zoh(model) -> control.StateSpace:
    """The continuous-time model whose zero-order-hold sampling is the sampled *model* (exact inverse of ZOH).

    ``[[A_c, B_c], [0, 0]] = logm([[A_d, B_d], [0, I]]) / dt`` (Franklin, Powell & Workman, *Digital Control of
    Dynamic Systems*, 3rd ed., §6.3: ZOH equivalent ``A_d = e^{A_c dt}``, ``B_d = int_0^dt e^{A_c t} dt B_c``);
    ``C``, ``D`` are unchanged.  Defined (real) only when no eigenvalue of ``A_d`` lies on the closed negative real
    axis; ValueError otherwise.
    """
    import scipy.linalg

    from ._lti import as_statespace

    ss = as_statespace(model)
    dt = 1.0 if ss.dt is True else float(ss.dt)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    n, m = B.shape
    if n == 0:
        return control.ss(A, B, C, D, inputs=list(ss.input_labels), outputs=list(ss.output_labels))
    ev = np.linalg.eigvals(A)
    bad = ev[(np.abs(ev.imag) <= 1e-9 * np.maximum(1.0, np.abs(ev))) & (ev.real <= 1e-12)]
    if bad.size:
        raise ValueError(f"the sampled model has poles on the negative real axis or at 0 ({bad.real[:3]!r}...), "
                         f"which no ZOH-sampled continuous model has; use d2c='response' to fit its response "
                         f"at z = exp(j omega dt) directly")
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, B, np.eye(m)
    L = scipy.linalg.logm(M) / dt
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-8 * max(1.0, np.max(np.abs(L.real))):
            raise ValueError("the matrix logarithm of the sampled model is not real; use d2c='response'")
        L = L.real
    return control.ss(L[:n, :n], L[:n, n:], C, D, inputs=list(ss.input_labels), outputs=list(ss.output_labels))


def _reduced_name(model) -> str | None:
    base = system_name(getattr(model, "name", None))
    return f"{base}_reduced" if base else None


_LTI = (control.StateSpace, control.TransferFunction, control.FrequencyResponseData)


def _source(obj):
    """(python-control model, estimation result or None) from a model or anything with a ``.model`` attribute."""
    if isinstance(obj, _LTI):
        return obj, None
    model = getattr(obj, "model", None)
    if isinstance(model, _LTI):
        return model, obj
    raise TypeError(f"model must be a python-control StateSpace, TransferFunction or FrequencyResponseData, or an "
                    f"estimation result with a .model attribute (OBFResult, SubspaceResult, ARXResult, "
                    f"ReductionResult), got {type(obj).__name__}")


def _weight_kind(weight) -> str:
    if weight is None:
        return "none"
    if isinstance(weight, str):
        return weight
    if isinstance(weight, _LTI):
        return "model"
    return "array"


def _external_delay(io_delay, result, shape) -> np.ndarray:
    """Dead times [s] outside the model: the *io_delay* argument plus a result's own ``io_delay``."""
    from ._modelio import _delay_matrix

    total = np.zeros(shape)
    if io_delay is not None:
        total = total + _delay_matrix("io_delay", io_delay, *shape)
    extra = getattr(result, "io_delay", None) if result is not None else None
    if extra is not None:
        total = total + _delay_matrix("io_delay of the result", extra, *shape)
    return total


def _poles_at_zero(E) -> int:
    """Number of poles of the sampled minimal realisation *E* at ``z = 0`` (dead-time states)."""
    if E.nstates == 0:
        return 0
    return int(np.sum(np.abs(np.linalg.eigvals(np.asarray(E.A, dtype=float))) <= 1e-9))


def _delay_free_elements(ss, result, dead_times, labels):
    """Dead time [samples] inside each element of the sampled *ss* and the element without it (minimal
    realisation): ``(d, {(i, j): StateSpace})``.

    ``"separate"``: the estimator's own record (``result.delays``) when there is one; else read from the impulse
    response.  An element whose first ``k >= 1`` samples are zero has ``k - 1`` samples of dead time (a sampled
    strictly proper element starts one sample late: the hold), or ``k`` when that leaves fewer poles at ``z = 0``
    in the rest (a direct term behind the dead time); one that starts at once has none.  An array is checked
    against the impulse response.
    """
    shape = (ss.noutputs, ss.ninputs)
    lead = leading_zero_samples(ss)

    def part(idx, k):
        return minimal_realization(advance(element(ss, *idx), k))

    if isinstance(dead_times, str) and dead_times == "fit":
        d = np.zeros(shape, dtype=int)
    elif isinstance(dead_times, str):
        given = getattr(result, "delays", None) if result is not None else None
        if given is not None and np.shape(given) == shape:
            d = np.round(np.asarray(given, dtype=float)).astype(int)
            what = "the estimation result's dead times"
        else:
            d = np.maximum(lead - 1, 0)
            parts = {}
            for idx in np.ndindex(shape):
                parts[idx] = part(idx, d[idx])
                if lead[idx] >= 1 and _poles_at_zero(parts[idx]):
                    alt = part(idx, lead[idx])
                    if _poles_at_zero(alt) < _poles_at_zero(parts[idx]):
                        d[idx], parts[idx] = lead[idx], alt
            return d, parts
    else:
        d = _per_element("dead_times", dead_times, shape, minimum=0)
        what = "dead_times"
    if np.any(d > lead):
        i, j = (int(v) for v in np.argwhere(d > lead)[0])
        inputs, outputs = labels
        raise ValueError(f"{what} give {d[i, j]} samples for {outputs[i]} <- {inputs[j]}, but its impulse response "
                         f"is non-zero at sample {lead[i, j]}: not a dead time of {d[i, j]} samples")
    return d, {idx: part(idx, d[idx]) for idx in np.ndindex(shape)}


def _reduce_frd(model, result, orders, *, weight, omega, d2c, dead_times, ext, **kw) -> ReductionResult:
    """reduce_model for measured frequency-response data: fit on the data's own frequencies."""
    if omega is not None:
        raise ValueError("omega cannot be given for FrequencyResponseData: the fit uses the data's own frequencies "
                         "(no interpolation)")
    if is_discrete(model) and d2c == "zoh":
        raise ValueError("d2c='zoh' needs a state-space or transfer-function model; frequency-response data of a "
                         "sampled system can only be fitted directly (d2c='response')")
    if not isinstance(dead_times, str):
        raise ValueError("dead_times cannot be given for FrequencyResponseData (its dead time is part of the data); "
                         "reduce a state-space or transfer-function model instead")
    w = np.asarray(model.omega, dtype=float)
    H = np.moveaxis(np.asarray(model.frdata), -1, 0)
    fit = fit_frequency_response(w, H, orders=orders, weight=weight, inputs=list(model.input_labels),
                                 outputs=list(model.output_labels), name=_reduced_name(model), **kw)
    shape = fit.orders.shape
    used = "response" if is_discrete(model) else "continuous"
    dt = 0.0 if not is_discrete(model) else (1.0 if model.dt is True else float(model.dt))
    return ReductionResult(**{f: getattr(fit, f) for f in fit.__dataclass_fields__}, original=model,
                           original_order=0, d2c=used, element_orders=np.zeros(shape, dtype=int),
                           io_delay=ext, dt=dt, weight_kind=_weight_kind(weight),
                           **_carried(result, fit, used, np.zeros(shape, dtype=int), dt))


def _carried(result, fit, used, d, dt) -> dict:
    """History (with the reduction appended) and units of the estimation result that was reduced."""
    history = list(getattr(result, "history", None) or []) if result is not None else []
    history.append({"step": "reduce_model", "orders": fit.orders.tolist(), "num_orders": fit.num_orders.tolist(),
                    "d2c": used, "dead_time_s": (d * dt).tolist(),
                    "omega": [float(fit.omega[0]), float(fit.omega[-1]), int(fit.omega.size)]})
    units = {}
    for key in ("input_units", "output_units"):
        v = getattr(result, key, None) if result is not None else None
        units[key] = None if v is None else [str(u) for u in v]
    return {"history": history, **units}


#: default acceptance level of orders="auto" in reduce_model: weighted relative error of 2 %
AUTO_TOL = 0.02


def reduce_model(model, orders, *, weight=None, omega=None, d2c="auto", dead_times="separate", io_delay=None,
                 num_orders=None, common_denominator=False, stable=True, fixed_zeros=None, max_order=8,
                 tol=AUTO_TOL, refine=True) -> ReductionResult:
    """Reduce a model to low-order continuous-time elements with dead times, by weighted frequency-response
    fitting (``docs/method.md`` §9).

    The dead time of each element of a sampled model (shift-register states, i.e. leading zero samples of its
    impulse response) is separated first and kept outside the fit: element ``(i, j)`` of the result is
    ``res.model[i, j](s) * exp(-res.io_delay[i, j] s)``, so a first- or second-order element plus dead time
    (FOPDT, SOPDT) is reachable.  The delay-free part is mapped to the continuous model whose ZOH sampling it is
    (exact) and evaluated on *omega*; a continuous model is evaluated at ``s = j omega``.  That response is fitted
    with :func:`fit_frequency_response`.

    Parameters
    ----------
    model : python-control model or estimation result
        ``StateSpace``, ``TransferFunction`` or ``FrequencyResponseData``, continuous or sampled, SISO or MIMO, any
        order; or an estimation result with a ``.model`` (:class:`sysid.OBFResult`, :class:`sysid.SubspaceResult`,
        :class:`sysid.ARXResult`, :class:`ReductionResult`), whose dead times, history and units are used and
        carried over.  Not modified.  Frequency-response data are fitted on their own frequencies (*omega* must
        be None).
    orders : int, array of int (n_outputs, n_inputs), or "auto"
        Denominator degree of each reduced element.  An element cannot be "reduced" to more than its own order
        without its dead time (``res.element_orders``).  ``"auto"`` scans 1..min(*max_order*, that order) per
        element and keeps the smallest order whose weighted relative error is <= *tol* (the least error if none
        is).
    weight : None (default), "paper", SISO python-control model, or array
        Error weight ``|w(j omega)|``; None weighs every frequency of the grid alike.  ``"paper"`` is the
        distillation-column study's ``GW(s)`` (:func:`sysid.paper.reduction_weight`), which emphasises that
        plant's crossover decade around 1e-3 rad/s; choose a weight for the band that matters for your plant.
    omega : array_like, optional
        Frequency grid [rad/s]; default :func:`default_grid`: 200 log-spaced points from the model's time
        constants (0.1 x the slowest to 10 x the fastest pole), up to the Nyquist frequency ``pi/dt`` of a
        sampled model.
    d2c : {"auto", "zoh", "response"}
        Sampled models: fit the exact ZOH continuous equivalent of the delay-free part (``"zoh"``), or its
        response at ``z = exp(j omega dt)`` (``"response"``), or the first where it exists, per element
        (``"auto"``).
    dead_times : "separate" (default), "fit", or array of int (n_outputs, n_inputs)
        ``"separate"``: the dead time [samples] inside a sampled model is taken from the estimation result
        (``result.delays``) or read from the impulse response (an element whose first ``k >= 1`` samples are zero
        has ``k - 1`` samples of dead time: a sampled strictly proper element starts one sample late) and kept out
        of the fit.  ``"fit"`` leaves it inside, for the rational fit to approximate (e.g. by right-half-plane
        zeros).  An array gives the dead times inside the model in samples (e.g. a model file's
        ``internal_delay_samples``).
    io_delay : float or array_like, optional
        Dead times [s] outside *model* (e.g. a model file's ``io_delay``), added to ``res.io_delay``.
    num_orders : int or array of int, optional
        Numerator degree per element; default ``orders - 1`` (strictly proper), or ``orders`` for an element whose
        delay-free part has a direct term (e.g. a feedthrough behind a dead time).
    common_denominator, stable, fixed_zeros, refine
        As in :func:`fit_frequency_response`.
    max_order : int or array of int
        Largest order tried by ``orders="auto"`` (default 8; each element also stops at its own order).
    tol : float
        Acceptance level of ``orders="auto"`` (default :data:`AUTO_TOL` = 0.02: the weighted relative error
        ``||w (H - G)|| / ||w H||`` of 2 %, well below the uncertainty of a model estimated from plant data).

    Returns
    -------
    ReductionResult
        ``.model`` is a continuous ``TransferFunction`` with the model's signal names, without dead times;
        ``.io_delay`` holds them [s]; ``.factors`` holds gain, zeros and denominator factors per element in the
        layout of :data:`sysid.paper.EQ19`; ``.history``, ``.input_units``, ``.output_units`` come from an
        estimation result, so that :func:`sysid.save_model` writes a file on the same signals (operating point,
        scaling) as the model that was reduced.

    Examples
    --------
    >>> import control, sysid
    >>> plant = control.tf([2.0], [50.0, 1.0])                        # 2 / (50 s + 1), with a 30 s dead time:
    >>> Gd = sysid.add_io_delay(control.sample_system(plant, 10.0), 3)
    >>> res = sysid.reduce_model(Gd, "auto")
    >>> res.orders.tolist(), res.io_delay.tolist()
    ([[1]], [[30.0]])
    """
    lti, result = _source(model)
    check_choice("d2c", d2c, {"auto", "zoh", "response"})
    if isinstance(dead_times, str):
        check_choice("dead_times", dead_times, {"separate", "fit"})
    ny, nu = lti.noutputs, lti.ninputs
    shape = (ny, nu)
    ext = _external_delay(io_delay, result, shape)
    fit_kw = dict(num_orders=num_orders, common_denominator=common_denominator, stable=stable,
                  fixed_zeros=fixed_zeros, tol=tol, refine=refine)
    if isinstance(lti, control.FrequencyResponseData):
        return _reduce_frd(lti, result, orders, weight=weight, omega=omega, d2c=d2c, dead_times=dead_times,
                           ext=ext, max_order=max_order, **fit_kw)
    total = _model_order(lti)
    discrete = is_discrete(lti)
    dt = (1.0 if lti.dt is True else float(lti.dt)) if discrete else 0.0
    labels = (list(lti.input_labels), list(lti.output_labels))
    if not discrete and not isinstance(dead_times, str):
        raise ValueError("dead_times in samples need a sampled model; a continuous rational model has no dead "
                         "time inside it (give dead times outside it with io_delay [s])")

    # the delay-free elements (minimal realisations) and their orders
    ss = as_statespace(lti)
    if discrete:
        d, elements = _delay_free_elements(ss, result, dead_times, labels)
    else:
        d = np.zeros(shape, dtype=int)
        elements = None if isinstance(lti, control.TransferFunction) else \
            {idx: minimal_realization(element(ss, *idx)) for idx in np.ndindex(shape)}
    if elements is None:
        limit = _element_orders(lti)                     # a continuous element's order is its denominator's
    else:
        limit = np.array([[elements[(i, j)].nstates for j in range(nu)] for i in range(ny)])
    direct = np.abs(np.asarray(ss.D, dtype=float)) if elements is None else \
        np.array([[abs(float(np.asarray(elements[(i, j)].D)[0, 0])) for j in range(nu)] for i in range(ny)])
    if not isinstance(orders, str):
        n_arr = _per_element("orders", orders, shape, minimum=0)
        if np.any(n_arr > limit):
            i, j = np.argwhere(n_arr > limit)[0]
            extra = " without its dead time" if d[i, j] else ""
            raise ValueError(f"orders[{i}][{j}] = {n_arr[i, j]} exceeds the order {limit[i, j]} of that element of "
                             f"the model{extra}: nothing to reduce")
    else:
        max_order = np.minimum(_per_element("max_order", max_order, shape, minimum=1), limit)

    if omega is None:
        omega = default_grid(lti)
    omega = _check_omega(omega)
    if discrete and omega[-1] > np.pi / dt * (1 + 1e-12):
        raise ValueError(f"omega must stay at or below the Nyquist frequency pi/dt = {np.pi / dt:.6g} rad/s of "
                         f"the sampled model, got {omega[-1]:.6g}")

    used = np.full(shape, "continuous" if not discrete else "response", dtype=object)
    H = None
    if not discrete:
        H = freqresp(lti, omega)
    elif not np.any(d) and d2c in ("auto", "zoh"):
        try:                                    # the whole model at once, when it has a ZOH equivalent
            H = freqresp(_d2c_zoh(lti), omega)
            used[:] = "zoh"
        except ValueError:
            H = None
    elif not np.any(d):
        H = freqresp(lti, omega)
    if H is None:                               # element by element, without dead times
        H = np.empty((omega.size, ny, nu), dtype=complex)
        for (i, j), E in elements.items():
            target = E
            if d2c in ("auto", "zoh"):
                try:
                    target, used[i, j] = _d2c_zoh(E), "zoh"
                except ValueError as exc:
                    if d2c == "zoh":
                        raise ValueError(f"{labels[1][i]} <- {labels[0][j]}: {exc}") from None
            H[:, i, j] = freqresp(target, omega)[:, 0, 0]
    if not np.all(np.isfinite(H)):
        k = int(np.argwhere(~np.isfinite(H))[0][0])
        raise ValueError(f"the model's frequency response is not finite at omega = {omega[k]:.6g} rad/s "
                         f"(a pole on the grid)")
    # elements with a direct term (e.g. a feedthrough behind a dead time) get a numerator of the denominator's
    # degree by default: a strictly proper fit would spend a pole far outside the grid on it
    peak = np.max(np.abs(H), axis=0)
    biproper = direct > 1e-8 * np.where(peak > 0, peak, np.inf)
    fit = fit_frequency_response(omega, H, orders=orders, weight=weight, max_order=max_order, biproper=biproper,
                                 inputs=labels[0], outputs=labels[1], name=_reduced_name(lti), **fit_kw)
    kinds = set(used.ravel().tolist())
    used_all = kinds.pop() if len(kinds) == 1 else "mixed"
    return ReductionResult(**{f: getattr(fit, f) for f in fit.__dataclass_fields__}, original=lti,
                           original_order=total, d2c=used_all, element_orders=limit, d2c_elements=used,
                           io_delay=d * dt + ext, dead_time_samples=d, dt=dt, weight_kind=_weight_kind(weight),
                           **_carried(result, fit, used_all, d, dt))
