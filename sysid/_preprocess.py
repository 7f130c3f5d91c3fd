"""Preprocessing steps: each takes an :class:`~sysid.IOData` and returns a new one with the step in its history.

The paper's chain (section 4.3; ``docs/method.md`` §3): delay compensation (:func:`shift`, :func:`estimate_delays`),
mean removal (:func:`remove_means`), scaling with eq. (18) (:func:`scale`), and the drift-removal prefilter
``GF(s) = ((s + 3.162e-5)/(s + 3.162e-4))^4`` applied to every input and output alike (:func:`highpass`).
:func:`detrend`, :func:`decimate` and :func:`resample` complete the set.  All steps act on each segment of a log
with gaps separately (filters restart at each segment), and none modifies its argument.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import scipy.linalg
import scipy.signal

from ._data import IOData
from ._errors import DataError
from ._util import check_choice, check_int, check_positive

__all__ = ["shift", "estimate_delays", "DelayEstimate", "remove_means", "detrend", "scale", "highpass",
           "highpass_filter", "decimate", "resample", "apply_history"]


def _check_data(data) -> IOData:
    if not isinstance(data, IOData):
        raise TypeError(f"data must be an IOData, got {type(data).__name__}")
    return data


def _per_segment(data: IOData, fn, *, step: dict, min_len: int = 1, dt=None, time_shift=0.0) -> IOData:
    """Apply ``fn(y, u) -> (y', u')`` to every segment and reassemble (segments shorter than *min_len* raise)."""
    ys, us, segs = [], [], []
    pos = 0
    for a, b, t0 in data.segments:
        if b - a < min_len:
            raise DataError(f"{step['step']}: segment starting at t = {t0:g} s has {b - a} samples, needs at "
                            f"least {min_len}")
        y, u = fn(np.array(data.y[a:b]), np.array(data.u[a:b]))
        ys.append(y)
        us.append(u)
        segs.append((pos, pos + len(y), t0 + time_shift))
        pos += len(y)
    return data.replace(y=np.vstack(ys), u=np.vstack(us), t0=segs[0][2], segments=segs, step=step,
                        **({} if dt is None else {"dt": dt}))


# ---------------------------------------------------------------------------------------------- delays
def _delay_matrix(data: IOData, delays, unit: str) -> np.ndarray:
    d = np.asarray(delays, dtype=float)
    if d.ndim == 0:
        d = np.full((data.n_outputs, data.n_inputs), float(d))
    elif d.shape != (data.n_outputs, data.n_inputs):
        raise ValueError(f"delays must be a scalar or an array of shape (n_outputs, n_inputs) = "
                         f"({data.n_outputs}, {data.n_inputs}), got shape {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError(f"delays must be finite and >= 0, got {d.tolist()}")
    if unit == "seconds":
        d = d / data.dt
    r = np.round(d)
    if np.any(np.abs(d - r) > 1e-6):
        raise ValueError(f"delays must be whole numbers of samples (dt = {data.dt:g} s), got {d.tolist()} samples; "
                         "fractional delays are left to the uncertainty weight")
    return r.astype(int)


def shift(data: IOData, delays, *, unit: str = "samples") -> IOData:
    """Compensate input–output delays by shifting whole samples.

    Parameters
    ----------
    data : IOData
    delays : int or array_like, shape (n_outputs, n_inputs)
        Dead time ``d_ij`` from input j to output i, in samples (or seconds with ``unit="seconds"``).
    unit : {"samples", "seconds"}

    Returns
    -------
    IOData
        ``y_i(t) -> y_i(t + r_i)`` and ``u_j(t) -> u_j(t - c_j)`` with ``d_ij = r_i + c_j`` (``c_j = min_i d_ij``),
        trimmed to the samples where every shifted signal is known (``max r + max c`` fewer per segment).

    Raises
    ------
    ValueError
        When the delays are not of the form ``r_i + c_j`` (then no shift of whole signals removes them: give them
        per channel to the estimator instead, e.g. ``estimate_obf(data, delays=...)``), or are negative/fractional.

    Notes
    -----
    ``docs/method.md`` §3, delays: if all delays of an output are equal, shift that output; the remaining uncertainty of
    the delay is covered by the delay weight (:func:`sysid.delay_weight`).
    """
    data = _check_data(data)
    check_choice("unit", unit, {"samples", "seconds"})
    d = _delay_matrix(data, delays, unit)
    c = d.min(axis=0)
    r_all = d - c[None, :]
    if np.any(r_all != r_all[:, :1]):
        raise ValueError(f"delays {d.tolist()} (samples) are not of the form r_i + c_j, so shifting whole signals "
                         "cannot remove them; pass them per channel to the estimator (delays=...) instead")
    r = r_all[:, 0]
    rmax, cmax = int(r.max()), int(c.max())
    trim = rmax + cmax

    def fn(y, u):
        n = len(y)
        m = n - trim
        ys = np.column_stack([y[cmax + r[i]: cmax + r[i] + m, i] for i in range(y.shape[1])])
        us = np.column_stack([u[cmax - c[j]: cmax - c[j] + m, j] for j in range(u.shape[1])])
        return ys, us

    step = {"step": "shift", "delays_samples": d.tolist(), "output_advance": r.tolist(), "input_delay": c.tolist(),
            "dt": data.dt, "trimmed_samples_per_segment": trim}
    return _per_segment(data, fn, step=step, min_len=trim + 1, time_shift=cmax * data.dt)


class DelayEstimate:
    """Dead times per input–output channel found by :func:`estimate_delays`.

    Attributes
    ----------
    delays : ndarray of int, shape (n_outputs, n_inputs)
        Delay in samples.
    seconds : ndarray, shape (n_outputs, n_inputs)
    impulse : ndarray, shape (n_lags, n_outputs, n_inputs)
        The impulse-response (or prewhitened cross-correlation) estimate the delays were read from.
    threshold : ndarray, shape (n_lags, n_outputs, n_inputs)
        The significance level each coefficient was compared with.
    """

    def __init__(self, delays, dt, impulse, threshold, method, inputs, outputs):
        self.delays = np.asarray(delays, dtype=int)
        self.dt = float(dt)
        self.seconds = self.delays * self.dt
        self.impulse = impulse
        self.threshold = threshold
        self.method = method
        self.inputs, self.outputs = list(inputs), list(outputs)

    def to_dataframe(self):
        import pandas as pd

        rows = [dict(output=o, input=i, delay_samples=int(self.delays[a, b]), delay_s=float(self.seconds[a, b]))
                for a, o in enumerate(self.outputs) for b, i in enumerate(self.inputs)]
        return pd.DataFrame(rows)

    def summary(self) -> str:
        lines = [f"Delays estimated by {self.method} (dt = {self.dt:g} s):"]
        for a, o in enumerate(self.outputs):
            for b, i in enumerate(self.inputs):
                lines.append(f"  {i} -> {o}: {self.delays[a, b]} samples ({self.seconds[a, b]:g} s)")
        rows = ";".join(",".join(str(int(v)) for v in r) for r in np.asarray(self.delays))
        lines.append(f"  as a delay matrix (outputs x inputs, samples) for sysid fit/preprocess: --delays \"{rows}\"")
        return "\n".join(lines)

    __str__ = summary

    def __repr__(self):
        return f"<DelayEstimate {self.method}: {self.delays.tolist()} samples>"

    def plot(self, ax=None):
        """Impulse-response estimate per channel with its significance band and the delay found (vertical line);
        returns the axes."""
        import matplotlib.pyplot as plt

        ny, nu = len(self.outputs), len(self.inputs)
        if ax is None:
            _, ax = plt.subplots(ny, nu, squeeze=False, figsize=(3.2 * nu, 2.4 * ny))
        ax = np.atleast_2d(ax)
        lags = np.arange(self.impulse.shape[0])
        for a in range(ny):
            for b in range(nu):
                h = ax[a, b]
                h.stem(lags, self.impulse[:, a, b])
                h.plot(lags, self.threshold[:, a, b], "r--", lw=0.8)
                h.plot(lags, -self.threshold[:, a, b], "r--", lw=0.8)
                h.axvline(self.delays[a, b], color="k", lw=0.8)
                h.set_title(f"{self.inputs[b]} -> {self.outputs[a]}: {self.delays[a, b]} samples", fontsize=8)
                if a == ny - 1:
                    h.set_xlabel(f"lag [samples of {self.dt:g} s]")
                if b == 0:
                    h.set_ylabel("ARX coefficient [abs]" if self.method == "arx" else "correlation [-]")
        return ax


def _lagged(x: np.ndarray, lags: range) -> np.ndarray:
    n = len(x)
    return np.column_stack([np.concatenate([np.zeros(k), x[: n - k]]) for k in lags])


_BLOCK_ROWS = 1 << 15


def _lag_rows(x: np.ndarray, lags, a: int, b: int) -> np.ndarray:
    """Rows ``a..b-1`` of the lagged matrix ``[x(t - k) for k in lags]`` (zero before the start); ``a >= max lag``."""
    return np.column_stack([x[a - k:b - k] for k in lags])


def _arx_triangle(segs, i: int, y_mean: float, u_mean: np.ndarray, na: int, n_lags: int):
    """The triangular factor of ``[X t]`` for output *i*'s MISO ARX regression over every segment, accumulated by
    blocks of rows (memory of one block, whatever the record's length); its last column holds ``Q^T t`` and, in
    its last entry, the residual norm.  None when no segment is long enough."""
    R = None
    start = max(na, n_lags - 1)
    for d in segs:
        y = d.y[:, i] - y_mean
        u = d.u - u_mean
        if len(y) <= start + 1:
            continue
        for a in range(start, len(y), _BLOCK_ROWS):
            b = min(a + _BLOCK_ROWS, len(y))
            cols = [_lag_rows(y, range(1, na + 1), a, b)] if na else []
            cols += [_lag_rows(u[:, jj], range(0, n_lags), a, b) for jj in range(u.shape[1])]
            block = np.hstack(cols + [y[a:b, None]])
            R = scipy.linalg.qr(block if R is None else np.vstack([R, block]), mode="r")[0][:block.shape[1]]
    return R


def estimate_delays(data: IOData, *, max_delay: int | None = None, n_lags: int | None = None, method: str = "arx",
                    level: float = 0.99, na: int = 4) -> DelayEstimate:
    """Estimate the dead time of every input–output channel.

    Parameters
    ----------
    data : IOData
        Mean-free or not (means are removed here).
    max_delay : int, optional
        Largest delay looked for, in samples (default ``min(30, N // 20)``).
    n_lags : int, optional
        Impulse-response length estimated (default ``max_delay + 10``).
    method : {"arx", "xcorr"}
        ``"arx"``: MISO ARX model ``A(q) y_i = sum_j B_ij(q) u_j`` with ``na`` poles and ``n_lags`` input
        coefficients per input starting at lag 0, by least squares; the delay is the first lag whose ``b``
        coefficient is significant at ``level`` (its t-statistic against the normal quantile) — the approach of
        MATLAB's ``delayest``/``impulseest``.  ``"xcorr"``: cross-correlation of prewhitened signals (an AR model of
        each input filters both input and output, Box & Jenkins 1976 §11.2); the delay is the first lag whose
        correlation exceeds the ``level`` band ``z/sqrt(N)``.
    level : float
        Significance level (default 0.99).
    na : int
        Number of output lags in the ARX model (``method="arx"``) or the AR order of the prewhitening filter.

    Returns
    -------
    DelayEstimate
    """
    from scipy.stats import norm

    data = _check_data(data)
    check_choice("method", method, {"arx", "xcorr"})
    if not 0.5 < float(level) < 1:
        raise ValueError(f"level must lie in (0.5, 1), got {level!r}")
    na = check_int("na", na, minimum=0)
    segs = data.split_segments()
    n_tot = data.n_samples
    if max_delay is None:
        max_delay = int(min(30, max(1, n_tot // 20)))
    max_delay = check_int("max_delay", max_delay, minimum=0)
    n_lags = max_delay + 10 if n_lags is None else check_int("n_lags", n_lags, minimum=max_delay + 1)
    z = norm.ppf(0.5 + float(level) / 2)
    ny, nu = data.n_outputs, data.n_inputs
    imp = np.zeros((n_lags, ny, nu))
    thr = np.zeros((n_lags, ny, nu))
    for j in range(nu):
        if np.ptp(data.u[:, j]) == 0:
            raise DataError(f"input {data.inputs[j]!r} is constant: it does not excite the plant, so no delay can be "
                            "estimated")
    if method == "arx":
        p = na + nu * n_lags
        if n_tot - n_lags < 2 * p:
            raise DataError(f"estimate_delays needs more samples: {n_tot} for {p} ARX parameters per output")
        for i in range(ny):
            R_aug = _arx_triangle(segs, i, data.y[:, i].mean(), data.u.mean(axis=0), na, n_lags)
            if R_aug is None or R_aug.shape[0] < p + 1:
                raise DataError(f"estimate_delays needs more samples per segment for {p} ARX parameters per output")
            R, qt = R_aug[:p, :p], R_aug[:p, p]
            n_rows = sum(max(0, d.n_samples - max(na, n_lags - 1)) for d in segs if d.n_samples > max(na, n_lags - 1) + 1)
            theta = scipy.linalg.solve_triangular(R, qt)
            sigma2 = float(R_aug[p, p]) ** 2 / max(1, n_rows - p)
            Rinv = scipy.linalg.solve_triangular(R, np.eye(p))
            se = np.sqrt(sigma2 * np.sum(Rinv ** 2, axis=1))
            b = theta[na:].reshape(nu, n_lags).T
            sb = se[na:].reshape(nu, n_lags).T
            imp[:, i, :] = b
            thr[:, i, :] = z * sb
    else:
        for j in range(nu):
            u = data.u[:, j] - data.u[:, j].mean()
            # AR(na) prewhitening filter of the input, least squares
            if na:
                X = _lagged(u, range(1, na + 1))[na:]
                a, *_ = np.linalg.lstsq(X, u[na:], rcond=None)
                filt = np.concatenate([[1.0], -a])
            else:
                filt = np.array([1.0])
            uw = scipy.signal.lfilter(filt, [1.0], u)[na:]
            for i in range(ny):
                yw = scipy.signal.lfilter(filt, [1.0], data.y[:, i] - data.y[:, i].mean())[na:]
                n = len(uw)
                r = np.array([np.dot(yw[k:], uw[: n - k]) for k in range(n_lags)])
                r /= np.sqrt(np.dot(uw, uw) * np.dot(yw, yw))
                imp[:, i, j] = r
                thr[:, i, j] = z / np.sqrt(n)
    delays = np.zeros((ny, nu), dtype=int)
    for i in range(ny):
        for j in range(nu):
            sig = np.abs(imp[: max_delay + 1, i, j]) > thr[: max_delay + 1, i, j]
            if sig.any():
                delays[i, j] = int(np.argmax(sig))
            else:  # nothing significant within max_delay: the largest coefficient there
                delays[i, j] = int(np.argmax(np.abs(imp[: max_delay + 1, i, j]) / thr[: max_delay + 1, i, j]))
    return DelayEstimate(delays, data.dt, imp, thr, method, data.inputs, data.outputs)


# ---------------------------------------------------------------------------------------------- offsets, scaling
def remove_means(data: IOData) -> IOData:
    """Subtract the mean of every channel (over all segments); the means are recorded (``y_offset``, ``u_offset``)."""
    data = _check_data(data)
    my = data.y.mean(axis=0)
    mu = data.u.mean(axis=0)
    step = {"step": "remove_means", "kind": "constant", "y_offset": my.tolist(), "u_offset": mu.tolist()}
    return data.replace(y=data.y - my, u=data.u - mu, step=step)


def detrend(data: IOData, kind: str = "linear") -> IOData:
    """Remove a constant or a straight line (least squares in time) from every channel, like MATLAB's detrend.

    The removed trend is recorded like MATLAB's ``TrendInfo``: offsets at ``t = t0`` and slopes per second.
    """
    data = _check_data(data)
    check_choice("kind", kind, {"constant", "linear"})
    if kind == "constant":
        out = remove_means(data)
        h = out.history
        h[-1]["step"] = "detrend"
        return out.replace(history=h)
    t = data.time - data.t0
    X = np.column_stack([np.ones_like(t), t])
    cy, *_ = np.linalg.lstsq(X, data.y, rcond=None)
    cu, *_ = np.linalg.lstsq(X, data.u, rcond=None)
    step = {"step": "detrend", "kind": "linear", "y_offset": cy[0].tolist(), "y_slope": cy[1].tolist(),
            "u_offset": cu[0].tolist(), "u_slope": cu[1].tolist(), "t_ref": data.t0}
    return data.replace(y=data.y - X @ cy, u=data.u - X @ cu, step=step)


def _scale_matrix(name, value, n):
    if value is None:
        return np.eye(n)
    m = np.asarray(value, dtype=float)
    if m.ndim == 0:
        m = np.eye(n) * float(m)
    elif m.ndim == 1:
        m = np.diag(m)
    if m.shape != (n, n) or not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be a scalar, a vector of {n} or an {n}x{n} finite matrix, got shape "
                         f"{np.shape(value)}")
    if abs(np.linalg.det(m)) < 1e-300 or np.linalg.cond(m) > 1e12:
        raise ValueError(f"{name} must be invertible, got {m.tolist()}")
    return m


def scale(data: IOData, output_scale=None, input_scale=None) -> IOData:
    """Scale signals with the paper's convention (eq. 18): ``ys = L y``, ``us = R^-1 u``.

    Parameters
    ----------
    output_scale : array_like, optional
        ``L``: scalar, vector (diagonal) or matrix (n_outputs x n_outputs).
    input_scale : array_like, optional
        ``R``: scalar, vector (diagonal) or matrix (n_inputs x n_inputs).  Note the inverse: ``R`` holds the
        input *ranges* (the paper's ``R = diag(0.05, 0.005)``).

    A model fitted on the scaled data maps ``us -> ys``: ``Gs = L G R``, so ``G = L^-1 Gs R^-1``
    (:func:`sysid.history_scaling` recovers ``L`` and ``R`` from the history).
    """
    data = _check_data(data)
    L = _scale_matrix("output_scale", output_scale, data.n_outputs)
    R = _scale_matrix("input_scale", input_scale, data.n_inputs)
    ys = data.y @ L.T
    us = np.linalg.solve(R, data.u.T).T
    step = {"step": "scale", "output_scale": L.tolist(), "input_scale": R.tolist(),
            "convention": "ys = L y, us = R^-1 u", "input_units": data.input_units,
            "output_units": data.output_units}
    return data.replace(y=ys, u=us, step=step,
                        output_units=["scaled" for _ in data.outputs], input_units=["scaled" for _ in data.inputs])


# ---------------------------------------------------------------------------------------------- filters
def highpass_filter(dt: float, *, zero: float = 3.162e-5, pole: float = 3.162e-4, order: int = 4,
                    attenuation: float | None = None):
    """The drift-removal lag–lead filter ``GF(s) = ((s + zero)/(s + pole))^order``, discretised at *dt*.

    Returns ``(sos, info)``: second-order sections for :func:`scipy.signal.sosfilt` and a dict with the
    continuous zeros/poles, the discretisation and the step-response settling times.  With *attenuation*
    (``|GF(0)|``, e.g. 1e-4), ``zero = pole * attenuation**(1/order)``.  Discretisation: bilinear (Tustin) with
    the corners pre-warped, so ``GF`` is exact at its corner frequencies; for ``omega dt << 1`` it agrees with the
    matched-pole-zero map (``docs/method.md`` §3).  Second-order sections, because four coincident poles near ``z = 1``
    are badly conditioned as one polynomial.
    """
    dt = check_positive("dt", dt)
    pole = check_positive("pole", pole)
    order = check_int("order", order, minimum=1)
    if attenuation is not None:
        att = check_positive("attenuation", attenuation)
        if att >= 1:
            raise ValueError(f"attenuation must be < 1 (|GF(0)| of a highpass shelf), got {attenuation!r}")
        zero = pole * att ** (1.0 / order)
    zero = check_positive("zero", zero)
    if zero >= pole:
        raise ValueError(f"zero must lie below pole for a highpass shelf, got zero={zero:g}, pole={pole:g} rad/s")
    if pole * dt >= np.pi:
        raise ValueError(f"pole {pole:g} rad/s lies above the Nyquist frequency {np.pi / dt:g} rad/s of dt = {dt:g}")
    fs = 1.0 / dt

    def warp(w):  # pre-warped analogue frequency whose bilinear image is exactly w
        return 2 * fs * np.tan(w * dt / 2)

    z_c = -np.full(order, warp(zero))
    p_c = -np.full(order, warp(pole))
    k_c = 1.0
    zd, pd_, kd = scipy.signal.bilinear_zpk(z_c, p_c, k_c, fs)
    sos = scipy.signal.zpk2sos(zd, pd_, kd)
    # settling of the step response towards GF(0) = (zero/pole)^order
    t = np.arange(0, 60.0 / zero if zero * dt < 1e-6 else 200.0 / zero, dt)
    t = t[: 2_000_000]
    step = scipy.signal.sosfilt(sos, np.ones_like(t))
    final = (zero / pole) ** order
    settle = {}
    for tol in (0.1, 0.01, 0.001):
        out = np.flatnonzero(np.abs(step - final) >= tol)
        settle[f"{tol:g}"] = float(t[out[-1] + 1]) if out.size and out[-1] + 1 < len(t) else (0.0 if not out.size
                                                                                           else float("inf"))
    info = {"zero": float(zero), "pole": float(pole), "order": int(order), "dc_gain": float(final),
            "discretisation": "bilinear, prewarped at the corners", "dt": dt,
            "sos": sos.tolist(), "settling_time": settle}
    return sos, info


def highpass(data: IOData, *, zero: float = 3.162e-5, pole: float = 3.162e-4, order: int = 4,
             attenuation: float | None = None, discard: float = 0.0) -> IOData:
    """Apply the drift-removal prefilter ``GF(s) = ((s + zero)/(s + pole))^order`` to every input and output.

    Defaults are the paper's ``GF(s) = ((s + 3.162e-5)/(s + 3.162e-4))^4`` (section 4.3): ``|GF| = 0.01`` at
    1e-4 rad/s and 0.83 at 1e-3 rad/s, ``|GF(0)| = 1e-4``.  The same causal filter acts on all signals, so for an LTI
    plant ``y_F = G u_F + GF v`` and the model is unchanged while drift is suppressed (Ljung 1999, §14.4).

    Parameters
    ----------
    zero, pole, order, attenuation
        The filter; see :func:`highpass_filter`.
    discard : float
        Seconds dropped from the start of each segment after filtering (default 0: keep everything).

    Notes
    -----
    The filter starts from zero state in each segment, which is exact after mean removal apart from the plant's
    initial-condition response and any residual offset ``c`` entering as ``GF c 1(t)``; that transient decays on
    the scale of ``settling_time`` recorded in the history (for the paper's filter about 1.8e4 s to 1 %,
    ``docs/method.md`` §3).  The estimator handles it (nuisance regressors of the filter's free-response modes
    ``t^k exp(-pole t)``, k < order), or drop it here with ``discard``.  Do not use zero-phase (``filtfilt``)
    filtering for this step: it squares ``|GF|`` and removes the lead phase; it is not what the paper does.
    """
    data = _check_data(data)
    sos, info = highpass_filter(data.dt, zero=zero, pole=pole, order=order, attenuation=attenuation)
    discard = float(discard)
    if not np.isfinite(discard) or discard < 0:
        raise ValueError(f"discard must be >= 0 seconds, got {discard!r}")
    n_drop = int(np.ceil(discard / data.dt - 1e-9))

    def fn(y, u):
        yf = scipy.signal.sosfilt(sos, y, axis=0)
        uf = scipy.signal.sosfilt(sos, u, axis=0)
        return yf[n_drop:], uf[n_drop:]

    step = {"step": "highpass", **info, "discarded_samples_per_segment": n_drop,
            "initial_state": "zero at each segment start"}
    return _per_segment(data, fn, step=step, min_len=n_drop + 1, time_shift=n_drop * data.dt)


def decimate(data: IOData, factor: int, *, ftype: str = "iir", order: int | None = None) -> IOData:
    """Keep every *factor*-th sample after an anti-aliasing lowpass (:func:`scipy.signal.decimate`, zero phase).

    The same filter acts on inputs and outputs.  ``ftype="iir"`` is an order-8 Chebyshev I filter,
    ``"fir"`` a Hamming-window FIR of order ``20 * factor``.
    """
    data = _check_data(data)
    factor = check_int("factor", factor, minimum=1)
    check_choice("ftype", ftype, {"iir", "fir"})
    if factor == 1:
        return data.replace(step={"step": "decimate", "factor": 1})
    n = 8 if (order is None and ftype == "iir") else (20 * factor if order is None else check_int("order", order,
                                                                                                   minimum=1))
    padlen_need = 3 * (n + 1) + 1 if ftype == "iir" else n + 1

    def fn(y, u):
        if len(y) < max(padlen_need, 2 * factor):
            raise DataError(f"decimate: a segment of {len(y)} samples is too short for factor {factor}")
        yd = scipy.signal.decimate(y, factor, n=n, ftype=ftype, axis=0, zero_phase=True)
        ud = scipy.signal.decimate(u, factor, n=n, ftype=ftype, axis=0, zero_phase=True)
        return yd, ud

    step = {"step": "decimate", "factor": factor, "ftype": ftype, "order": n, "zero_phase": True,
            "dt_before": data.dt}
    return _per_segment(data, fn, step=step, dt=data.dt * factor)


def resample(data: IOData, dt: float, *, max_denominator: int = 100) -> IOData:
    """Change the sample time to *dt* by polyphase filtering (:func:`scipy.signal.resample_poly`, with its
    Kaiser-window anti-aliasing filter).  The ratio ``dt_old/dt`` is approximated by a fraction with denominator at
    most *max_denominator*; the exact ratio used is recorded."""
    data = _check_data(data)
    new_dt = check_positive("dt", dt)
    frac = Fraction(data.dt / new_dt).limit_denominator(check_int("max_denominator", max_denominator, minimum=1))
    up, down = frac.numerator, frac.denominator
    if up == 0:
        raise ValueError(f"dt = {new_dt:g} s is too coarse for the data's dt = {data.dt:g} s")
    actual = data.dt * down / up

    def fn(y, u):
        return (scipy.signal.resample_poly(y, up, down, axis=0, padtype="line"),
                scipy.signal.resample_poly(u, up, down, axis=0, padtype="line"))

    step = {"step": "resample", "up": up, "down": down, "dt_before": data.dt, "dt": actual}
    return _per_segment(data, fn, step=step, dt=actual)


# ---------------------------------------------------------------------------------------------- replay
_REPLAYED = ("shift", "remove_means", "detrend", "scale", "highpass", "decimate", "resample")
_NOT_DATA_STEPS = ("read_csv",)


def apply_history(data: IOData, history, *, refit_offsets: bool = False) -> IOData:
    """Apply the preprocessing steps recorded in *history* to other data (e.g. a validation run).

    Each recorded step is repeated with its recorded parameters: the same delays (``shift``), the same offsets
    (``remove_means`` and constant ``detrend``: the *estimation* data's operating point, unless
    ``refit_offsets=True`` recomputes them on *data*), the same scaling, highpass filter, decimation and resampling.
    A linear ``detrend`` is refitted on *data* (a trend in time belongs to its own record).  ``read_csv`` steps and
    entries of estimators (``"estimate_..."`` and other steps that do not transform data) are skipped.

    Parameters
    ----------
    data : IOData
        Data with the same channels as those the history was recorded on.
    history : list of dict
        ``IOData.history`` of the preprocessed estimation data, or a model file's ``history``.

    Returns
    -------
    IOData
        The preprocessed copy, with every replayed step appended to its history (``"replayed": True``).
    """
    data = _check_data(data)
    out = data
    for k, h in enumerate(history):
        if not isinstance(h, dict) or "step" not in h:
            raise ValueError(f"history[{k}] must be a dict with a 'step' key, got {h!r}")
        step = h["step"]
        if step not in _REPLAYED:
            continue
        if step == "shift":
            out = shift(out, h["delays_samples"])
        elif step in ("remove_means", "detrend") and h.get("kind", "constant") == "constant":
            if refit_offsets:
                out = remove_means(out)
            else:
                yo = np.asarray(h["y_offset"], float)
                uo = np.asarray(h["u_offset"], float)
                if yo.shape != (out.n_outputs,) or uo.shape != (out.n_inputs,):
                    raise ValueError(f"history[{k}] ({step}) has offsets for {yo.size} outputs and {uo.size} "
                                     f"inputs; the data have {out.n_outputs} and {out.n_inputs}")
                out = out.replace(y=out.y - yo, u=out.u - uo, step={**h, "replayed": True})
                continue
        elif step == "detrend":
            out = detrend(out, kind="linear")
        elif step == "scale":
            out = scale(out, output_scale=h["output_scale"], input_scale=h["input_scale"])
        elif step == "highpass":
            out = highpass(out, zero=h["zero"], pole=h["pole"], order=h["order"],
                           discard=h.get("discarded_samples_per_segment", 0) * out.dt)
        elif step == "decimate":
            out = decimate(out, h["factor"], ftype=h.get("ftype", "iir"), order=h.get("order"))
        elif step == "resample":
            out = resample(out, h["dt"])
        hist = out.history
        hist[-1]["replayed"] = True
        out = out.replace(history=hist)
    return out
