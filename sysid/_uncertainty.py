"""An uncertainty weight for any robust-design tool, from a model and a record (the paper's section 4.4;
docs/method.md §10-11).

:func:`uncertainty_weight` is the whole chain the ``sysid uncertainty`` command runs, as one call: the
invalidation part ``l_m(omega)`` of the model on the record, the uncertain-delay part ``l_theta(omega)``, their
combination ``l_Delta`` and a stable minimum-phase rational cover of it.  The methods for ``l_m``:

* ``"shaped"`` (default): the frequency-dependent data bound (Smith-Doyle form of :func:`sysid.frequency_bounds`,
  with the estimated noise bound) is made an envelope that does not fall with frequency (a dip between DFT bins is
  not a frequency where the model is good) and is capped at 10 ("no model"); a rational shape ``W_m`` is fitted
  over it, and the certified ``gamma_min`` of the time-domain invalidation with that shape
  (:func:`sysid.invalidate`, ``weight=W_m``) scales it: ``l_m = max(envelope, gamma_min |W_m|)`` inside the
  informed band (:func:`informed_band`; outside it the data say nothing and ``l_m`` is the envelope, held or
  grown by the ``uninformed`` rule, a stated assumption carried in ``informed_band``).  This is the
  column reproduction's construction (docs/method.md §10.3, §14); ``gamma_min <= 1`` says the record does not
  invalidate the model with uncertainty ``|W_m|``;
* ``"constant"``: the certified ``gamma_min`` with a constant shape at every frequency (one number: the worst
  frequency decides it);
* ``"bands"``, ``"smith-doyle"``: the band-wise certified or the frequency-domain bound of
  :func:`sysid.frequency_bounds`, uninformed frequencies holding the nearest informed value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ._data import IOData, as_experiments
from ._lti import freqresp, pole_rates
from ._util import check_choice, check_int, check_positive

__all__ = ["uncertainty_weight", "UncertaintyWeight", "weight_grid", "informed_band"]

_METHODS = ("shaped", "constant", "bands", "smith-doyle")
_CAP = 10.0            # the data bound is capped here: "no model"
_FLOOR = 1e-3          # the cover is fitted to at least this fraction of the bound's peak
_LOW_CEILING = 0.9     # below the informed band l_m grows as 1/omega up to this level (integral action stays
                       # admissible: a bound >= 1 at DC would rule it out)
_UNINFORMED = ("grow", "hold")


def informed_band(data: IOData, bounds=None) -> tuple[float, float]:
    """The band ``(omega_lo, omega_hi)`` [rad/s] where a record carries information about the model error: from
    the higher of its lowest DFT frequency ``2 pi / (N dt)`` and the lowest frequency where *bounds* (a
    :class:`sysid.FrequencyBounds`) is informed (not NaN), to the lower of the Nyquist frequency ``pi / dt`` and
    the highest informed frequency.  A record that was highpass-filtered carries little information below the
    filter's corner as well: pass the band explicitly then (``docs/method.md`` §11.3)."""
    dt = float(data.dt)
    lo, hi = 2 * math.pi / (data.n_samples * dt), math.pi / dt
    if bounds is not None:
        ok = np.isfinite(np.asarray(bounds.bound, float).reshape(len(bounds.omega), -1)).all(axis=1)
        if ok.any():
            w_ok = np.asarray(bounds.omega, float)[ok]
            lo, hi = max(lo, float(w_ok.min())), min(hi, float(w_ok.max()))
    return lo, hi


def weight_grid(model, data: IOData, n_omega: int = 200, omega_min: float | None = None,
                omega_max: float | None = None) -> np.ndarray:
    """Frequencies of a weight: from a tenth of the lower of ``2 pi / (N dt)`` (the record's lowest DFT frequency)
    and the model's slowest pole, to the Nyquist frequency ``pi / dt``; *n_omega* log-spaced points."""
    dt = float(data.dt)
    w_lo = 2 * math.pi / (data.n_samples * dt)
    rates = pole_rates(model)
    if rates.size:
        w_lo = min(w_lo, float(rates.min()))
    lo = 0.1 * w_lo if omega_min is None else check_positive("omega_min", omega_min)
    hi = math.pi / dt if omega_max is None else check_positive("omega_max", omega_max)
    if not lo < hi:
        raise ValueError(f"omega_min must be below omega_max, got {lo:g} and {hi:g} rad/s")
    return np.logspace(np.log10(lo), np.log10(hi), check_int("n_omega", n_omega, minimum=2))


@dataclass(frozen=True)
class UncertaintyWeight:
    """Result of :func:`uncertainty_weight`.

    Attributes
    ----------
    weight : control.TransferFunction
        The rational cover of ``l_Delta`` (stable, minimum phase; output-multiplicative).
    omega : ndarray
        Frequencies [rad/s] of the sampled parts.
    parts : dict
        ``{"l_m", "l_theta" (with a delay), "l_Delta"}`` sampled on *omega*.
    method, rule : str
    noise_bound : float
        The noise bound used (output units of the model).
    noise_bound_source : str
        ``"estimated"`` (from the residual's first differences), ``"given"`` or ``"relative"``.
    invalidation : InvalidationResult or None
        The certified time-domain result (``"shaped"`` and ``"constant"``).
    bounds : FrequencyBounds or None
        The frequency-domain bound (``"shaped"``, ``"bands"``, ``"smith-doyle"``).
    shape : control.TransferFunction or None
        ``W_m`` of the ``"shaped"`` method.
    fit : WeightFit
        The cover's fit (order, over-bound).
    n_samples : int
        Samples of the time-domain invalidation.
    informed_band : (float, float) or None
        ``(omega_lo, omega_hi)`` [rad/s], where the record carries information (:func:`informed_band`).
        Outside it ``l_m`` is not a data-based bound: it holds the band-edge value below the band with
        ``uninformed="hold"`` (default), or grows as ``1/omega`` (up to 0.9) with ``"grow"``.  A design should treat the weight
        outside this band as a stated assumption (``docs/weight-files.md``, provenance ``informed_band_rad_s``).
    uninformed : str
        ``"grow"`` or ``"hold"``.
    notes : list of str
    """

    weight: object
    omega: np.ndarray
    parts: dict
    method: str
    rule: str
    noise_bound: float
    noise_bound_source: str
    invalidation: object
    bounds: object
    shape: object
    fit: object
    n_samples: int
    delay_max: float | None = None
    informed_band: tuple | None = None
    uninformed: str = "hold"
    notes: list = field(default_factory=list)

    @property
    def gamma_min(self) -> float | None:
        return None if self.invalidation is None else float(self.invalidation.gamma_min)

    def provenance(self) -> dict:
        """What produced the weight (JSON-ready; :func:`sysid.save_weight` ``provenance=``)."""
        inv = self.invalidation
        return {"method": self.method, "rule": self.rule, "noise_bound": float(self.noise_bound),
                "noise_bound_source": self.noise_bound_source, "n_samples_invalidated": int(self.n_samples),
                "gamma_min": None if inv is None else float(inv.gamma_min),
                "gamma_lower": None if inv is None else float(inv.gamma_lower),
                "initial_state": None if inv is None else inv.x0, "delay_max_s": self.delay_max,
                "order": int(self.fit.order), "overbound": float(self.fit.overbound),
                "informed_band_rad_s": None if self.informed_band is None else [float(x) for x in self.informed_band],
                "uninformed": self.uninformed}

    def summary(self) -> str:
        mag = np.abs(_resp(self.weight, self.omega))
        below = self.omega[mag < 1.0]
        lines = [f"Uncertainty weight (output-multiplicative, {self.method} invalidation part"
                 + (f", delay up to {self.delay_max:g} s, rule {self.rule}" if self.delay_max else "") + ")",
                 f"  noise bound ||d||_2 <= {self.noise_bound:.4g} ({self.noise_bound_source})"]
        if self.invalidation is not None:
            inv = self.invalidation
            lines.append(f"  gamma_min = {inv.gamma_min:.4g} (certified; lower bound {inv.gamma_lower:.4g}) on "
                         f"{self.n_samples} samples" + (", with the shape W_m" if self.shape is not None else ""))
        if self.informed_band is not None:
            lo, hi = self.informed_band
            lines.append(f"  informed band {lo:.3g}..{hi:.3g} rad/s; outside it l_m "
                         + ("grows as 1/omega (up to 0.9) below the band: a stated assumption, not data"
                            if self.uninformed == "grow" else "holds the band-edge value: a stated assumption, "
                                                             "not data"))
        lines.append("  " + self.fit.summary().replace("\n", "\n  "))
        if below.size:
            lines.append(f"  |W| < 1 from {below.min():.3g} to {below.max():.3g} rad/s (the band a robust "
                         "controller can use)")
        else:
            lines.append("  |W| >= 1 at every frequency: no controller is robustly stable with integral action "
                         "against this weight")
        return "\n".join(lines + [f"Note: {n}" for n in self.notes])

    def __str__(self) -> str:
        return self.summary()

    def to_dataframe(self) -> pd.DataFrame:
        df = pd.DataFrame({"omega": self.omega, **{k: np.asarray(v, float) for k, v in self.parts.items()}})
        df["weight"] = np.abs(_resp(self.weight, self.omega))
        return df

    def plot(self, ax=None):
        """The weight and its parts (the paper's Fig. 5 style); returns the axis."""
        import matplotlib.pyplot as plt

        from ._weights import plot_weight

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4.5))
        plot_weight(self.weight, self.omega, bounds=self.parts, ax=ax,
                    title=f"l_Delta: invalidation ({self.method})"
                          + (f" + delay {self.delay_max:g} s, {self.rule}" if self.delay_max else ""))
        return ax


def _resp(weight, omega):
    r = freqresp(weight, np.asarray(omega, float))
    return r[:, 0, 0] if r.shape[1:] == (1, 1) else np.linalg.norm(r, ord=2, axis=(1, 2))


def _envelope(omega, bound):
    """Filled (nearest informed value), non-decreasing in frequency and capped at 10."""
    from ._weights import fill_uninformed

    b = fill_uninformed(omega, bound)
    return np.maximum.accumulate(np.minimum(b, _CAP))


def _cover(omega, l, order):
    from ._weights import fit_weight

    peak = float(np.max(l))
    floor = _FLOOR * peak if peak > 0 else 1e-12
    return fit_weight(omega, np.maximum(l, floor), order), int(np.sum(l < floor)), floor


def uncertainty_weight(model, data, *, delay_max: float | None = None, method: str = "shaped",
                       noise_bound="estimate", noise_rel: float | None = None, x0: str = "auto",
                       rule: str = "product", order: int = 3,
                       omega=None, max_samples: int = 2000, tol: float = 1e-3, max_iter: int = 20000,
                       informed=None, uninformed: str = "hold", progress=None) -> UncertaintyWeight:
    """Output-multiplicative uncertainty weight ``l_Delta(s)`` of *model* from the record *data* (module
    documentation; the paper's section 4.4).

    Parameters
    ----------
    model : LTI or estimation result
        Nominal model in the units of *data* (sampled at its ``dt`` or continuous; a result contributes its
        ``.model``).
    data : IOData
        The record (its longest segment is used); the time-domain invalidation uses at most *max_samples* leading
        samples (its cost grows with the square of the length).
    delay_max : float, optional
        Largest uncertain delay ``theta_max`` [s]: adds ``l_theta = 2 sin(omega theta_max / 2)``
        (:func:`sysid.delay_bound`, capped at 2).
    method : {"shaped", "constant", "bands", "smith-doyle"}
        The invalidation part (module documentation).  Default ``"shaped"``.
    noise_bound : float or "estimate"
        ``||d||_2`` over the invalidated samples; default estimated from the first differences of the model's
        residual (:func:`sysid.estimate_noise_bound`).
    noise_rel : float, optional
        The noise bound as a fraction of ``||y||_2`` over the invalidated samples (instead of *noise_bound*).
    x0 : {"auto", "estimate", "zero"}
        Initial state of the model on the record (:func:`sysid.invalidate`).
    rule : {"product", "sum"}
        :func:`sysid.combine_uncertainty` of ``l_m`` and ``l_theta``.
    order : int
        Order of the rational cover (default 3; zero-pole pairs that cancel are removed).
    omega : array_like, optional
        Frequencies [rad/s]; default :func:`weight_grid`.
    tol, max_iter
        Relative tolerance and iteration limit of the invalidation solver (:func:`sysid.invalidate`; the default
        1e-3 here, as in the column reproduction, puts ``gamma_min`` within about 0.1 % of the converged value on
        the all-pass case of docs/method.md §10.2 at a fraction of the time).
    informed : (float, float), optional
        The band [rad/s] where the record carries information; default :func:`informed_band` of the record and
        the frequency-domain bound (give it for a highpass-filtered record: its lower edge is the filter's
        corner).
    uninformed : {"hold", "grow"}
        ``l_m`` below the informed band (methods ``"shaped"``, ``"bands"``, ``"smith-doyle"``): ``"hold"``
        (default) keeps the band-edge value; ``"grow"`` raises it as ``l_m(omega_lo) omega_lo / omega``, up to
        0.9.  Either way it is an assumption, not data: ``informed_band``, the summary and the provenance of a
        saved weight say where the data end.  With ``"shaped"`` the certified ``gamma_min |W_m|`` enters ``l_m``
        inside the informed band only.
    progress : callable, optional
        Called with a line of text before each step that can take time (e.g. ``print``).

    Returns
    -------
    UncertaintyWeight
        ``.weight`` (python-control), the sampled parts, the invalidation result, ``summary()``,
        ``to_dataframe()``, ``plot()``, ``provenance()``.
    """
    from ._delay import delay_bound
    from ._invalidation import estimate_noise_bound, frequency_bounds, invalidate
    from ._weights import check_band, combine_uncertainty, fill_uninformed

    check_choice("method", method, _METHODS)
    check_choice("rule", rule, ("product", "sum"))
    check_choice("uninformed", uninformed, _UNINFORMED)
    import control

    if not isinstance(model, control.LTI) and isinstance(getattr(model, "model", None), control.LTI):
        model = model.model                  # an estimation or reduction result: its model
    order = check_int("order", order, minimum=0)
    max_samples = check_int("max_samples", max_samples, minimum=50)
    say = progress or (lambda text: None)
    exps = as_experiments(data)
    d = max((s for e in exps for s in e.split_segments()), key=lambda s: s.n_samples)
    notes = []
    if sum(e.n_samples for e in exps) > d.n_samples:
        notes.append(f"the longest contiguous segment ({d.n_samples} samples) was used")
    w = weight_grid(model, d) if omega is None else np.asarray(omega, float)
    inv_data = d if d.n_samples <= max_samples else d[:max_samples]
    if inv_data is not d:
        notes.append(f"the time-domain invalidation used the first {inv_data.n_samples} of {d.n_samples} samples")
    if noise_rel is not None:
        if not (isinstance(noise_bound, str) and noise_bound == "estimate"):
            raise ValueError("give either noise_bound or noise_rel, not both")
        if not noise_rel >= 0:
            raise ValueError(f"noise_rel must be >= 0, got {noise_rel!r}")
        alpha, source = float(noise_rel) * float(np.linalg.norm(inv_data.y)), "relative"
    elif isinstance(noise_bound, str):
        check_choice("noise_bound", noise_bound, ("estimate",))
        alpha, source = estimate_noise_bound(model, inv_data, x0=x0), "estimated"
    else:
        alpha, source = float(noise_bound), "given"
        if not alpha >= 0:
            raise ValueError(f"noise_bound must be >= 0 or 'estimate', got {noise_bound!r}")
    inv, fb, shape = None, None, None
    if method in ("shaped", "smith-doyle", "bands"):
        say(f"frequency-domain bound ({'smith-doyle' if method == 'shaped' else method}) on {w.size} frequencies ...")
        # the data bound on the invalidated samples, whose noise norm alpha is
        fb = frequency_bounds(model, inv_data, omega=w, method="smith-doyle" if method == "shaped" else method,
                              noise_bound=alpha, x0=x0, tol=tol, max_iter=max_iter)
        n_nan = int(np.sum(np.isnan(fb.bound)))
        if n_nan:
            notes.append(f"{n_nan} frequencies outside the record's band hold the nearest bound")
    band = None
    if fb is not None:
        band = informed_band(inv_data, fb) if informed is None else check_band(informed)
    if method == "shaped":
        env = _grow(w, _envelope(w, fb.bound), band, uninformed)
        sh, _, _ = _cover(w, env, order)
        shape = sh.weight
        say(f"time-domain invalidation of {inv_data.n_samples} samples with the shape W_m ...")
        inv = invalidate(model, inv_data, weight=shape, noise_bound=alpha, x0=x0, tol=tol, max_iter=max_iter)
        # the invalidation speaks for the informed band only: outside it the shape W_m is an artefact of the fit
        inside = (w >= band[0]) & (w <= band[1])
        l_m = np.where(inside, np.maximum(env, inv.gamma_min * np.abs(_resp(shape, w))), env)
    elif method == "constant":
        say(f"time-domain invalidation of {inv_data.n_samples} samples ...")
        inv = invalidate(model, inv_data, noise_bound=alpha, x0=x0, tol=tol, max_iter=max_iter)
        l_m = np.full(w.size, inv.gamma_min)
    else:
        l_m = _grow(w, fill_uninformed(w, fb.bound), band, uninformed)
    if inv is not None:
        notes += list(inv.notes)
    parts = {"l_m": l_m}
    if delay_max is not None:
        check_positive("delay_max", delay_max)
        parts["l_theta"] = delay_bound(w, delay_max)
        l_d = combine_uncertainty(l_m, parts["l_theta"], rule=rule)
    else:
        l_d = np.asarray(l_m, float).copy()
    parts["l_Delta"] = l_d
    say(f"fitting a stable minimum-phase weight of order {order} ...")
    fit, n_floor, floor = _cover(w, l_d, order)
    if n_floor:
        notes.append(f"{n_floor} frequencies below 1e-3 of the bound's peak were raised to {floor:.3g} for the cover")
    return UncertaintyWeight(weight=fit.weight, omega=w, parts=parts, method=method, rule=rule, noise_bound=alpha,
                             noise_bound_source=source, invalidation=inv, bounds=fb, shape=shape, fit=fit,
                             n_samples=inv_data.n_samples, delay_max=delay_max, informed_band=band,
                             uninformed=uninformed, notes=notes)


def _grow(omega, l_m, band, uninformed):
    """``l_m`` raised as ``1/omega`` below the informed band, up to 0.9 (``uninformed="grow"``)."""
    if band is None or uninformed == "hold" or not np.any(omega < band[0]):
        return l_m
    from ._weights import fill_uninformed

    return fill_uninformed(omega, l_m, informed=(band[0], max(band[1], float(np.max(omega)) * 2)), growth=1.0,
                           ceiling=_LOW_CEILING)
