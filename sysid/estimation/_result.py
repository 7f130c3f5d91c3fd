"""What every estimator returns: frequency responses with confidence regions and the shared result protocol.

Every estimation result (:class:`sysid.OBFResult`, :class:`sysid.SubspaceResult`, :class:`sysid.ARXResult`) has

* ``model`` -- a discrete python-control ``StateSpace`` with ``dt`` and the data's signal names;
* ``fit_percent`` -- ``100 (1 - |y - y_hat| / |y - mean y|)`` per output on the estimation data;
* ``residuals``, ``fitted``, ``measured`` -- ``(n_samples, n_outputs)`` arrays on the estimation data (experiments
  stacked);
* ``frequency_response(omega=None, level=0.95)`` -- a :class:`FrequencyResponse` (default grid from the model's
  time scales and the Nyquist frequency), with confidence regions where the estimator provides a covariance;
* ``summary()``, ``to_dataframe()``, ``plot(ax=None)`` and ``notes`` (warnings the estimate deserves, also in
  ``summary()``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd

from .._util import describe

__all__ = ["FrequencyResponse", "OBFFrequencyResponse", "EstimationResult", "default_omega"]


def default_omega(model, n: int = 200) -> np.ndarray:
    """Log-spaced grid [rad/s] from a decade below the slowest pole of the sampled *model* to its Nyquist
    frequency ``pi / dt``."""
    dt = float(model.dt)
    p = np.asarray(model.poles(), dtype=complex) if model.nstates else np.zeros(0)
    rates = np.abs(np.log(np.maximum(np.abs(p), 1e-300) + 0j)) / dt if p.size else np.zeros(0)
    rates = rates[rates > 0]
    nyq = np.pi / dt
    lo = 0.1 * float(rates.min()) if rates.size else 1e-3 * nyq
    lo = min(max(lo, 1e-6 * nyq), 0.01 * nyq)
    return np.logspace(np.log10(lo), np.log10(nyq), n)


def check_omega(omega) -> np.ndarray:
    omega = np.asarray(omega, dtype=float).ravel()
    if omega.size == 0 or not np.all(np.isfinite(omega)) or np.any(omega < 0):
        raise ValueError(f"omega must be a non-empty array of finite frequencies >= 0 [rad/s], got "
                         f"{describe(omega)}")
    return omega


def check_level(level) -> float:
    level = float(level)
    if not 0 < level < 1:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level!r}")
    return level


@dataclass(frozen=True)
class FrequencyResponse:
    """Frequency response of an estimated model, with pointwise confidence regions where the estimator provides a
    covariance (``cov`` is ``None`` otherwise, and ``lower``/``upper`` equal the magnitude).

    Attributes
    ----------
    omega : ndarray (n_omega,)
        Frequencies [rad/s].
    response : ndarray complex (n_omega, n_outputs, n_inputs)
    cov : ndarray (n_omega, n_outputs, n_inputs, 2, 2) or None
        Covariance of ``(Re G, Im G)`` (exact for given poles: G is linear in the coefficients; for a GOBF model with
        searched poles it includes their share by the delta method, docs/method.md §4.5).
    level : float
        Confidence level of :attr:`lower` / :attr:`upper` and :meth:`contains`.
    lower, upper : ndarray (n_omega, n_outputs, n_inputs)
        Pointwise bounds on ``|G|``: ``|G| -/+ z std(|G|)`` (normal quantile z; delta method).
    """

    omega: np.ndarray
    response: np.ndarray
    cov: np.ndarray
    level: float
    lower: np.ndarray
    upper: np.ndarray
    inputs: list
    outputs: list

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def std(self) -> np.ndarray:
        """sqrt(E|G_hat - G|^2) per point (trace of the 2x2 covariance); NaN without a covariance."""
        if self.cov is None:
            return np.full(self.response.shape, np.nan)
        return np.sqrt(np.maximum(self.cov[..., 0, 0] + self.cov[..., 1, 1], 0.0))

    def contains(self, G) -> np.ndarray:
        """Boolean (n_omega, n_outputs, n_inputs): is *G* (complex, same shape) inside the ``level`` confidence
        ellipse of the complex estimate (chi-square with 2 degrees of freedom)?"""
        from scipy.stats import chi2

        if self.cov is None:
            raise ValueError("this frequency response has no covariance (the estimator gives none), so it has no "
                             "confidence region; use a GOBF estimate (sysid.estimate_obf)")
        G = np.asarray(G, dtype=complex)
        if G.shape != self.response.shape:
            raise ValueError(f"G must have shape {self.response.shape}, got {G.shape}")
        d = G - self.response
        v = np.stack([d.real, d.imag], axis=-1)
        c = self.cov + 1e-300 * np.eye(2)
        sol = np.linalg.solve(c, v[..., None])[..., 0]
        return np.sum(v * sol, axis=-1) <= chi2.ppf(self.level, 2)

    def to_dataframe(self) -> pd.DataFrame:
        rows = []
        for i, yo in enumerate(self.outputs):
            for j, ui in enumerate(self.inputs):
                for k, w in enumerate(self.omega):
                    g = self.response[k, i, j]
                    rows.append(dict(output=yo, input=ui, omega=w, real=g.real, imag=g.imag, magnitude=abs(g),
                                     phase_deg=np.degrees(np.angle(g)), std=self.std[k, i, j],
                                     lower=self.lower[k, i, j], upper=self.upper[k, i, j]))
        return pd.DataFrame(rows)

    def plot(self, ax=None):
        """Magnitude with the confidence band, one axis per (output, input); returns the axes array."""
        import matplotlib.pyplot as plt

        n_y, n_u = len(self.outputs), len(self.inputs)
        if ax is None:
            _, ax = plt.subplots(n_y, n_u, figsize=(4 * n_u, 3 * n_y), squeeze=False, sharex=True)
        ax = np.asarray(ax, dtype=object).reshape(n_y, n_u)
        for i in range(n_y):
            for j in range(n_u):
                a = ax[i, j]
                a.loglog(self.omega, self.magnitude[:, i, j], lw=1.2, label="model")
                if self.cov is not None:
                    a.fill_between(self.omega, np.maximum(self.lower[:, i, j], 1e-300), self.upper[:, i, j],
                                   alpha=0.3, lw=0, label=f"{100 * self.level:g} % confidence")
                a.set_title(f"{self.inputs[j]} -> {self.outputs[i]}", fontsize=9)
                if j == 0:
                    a.set_ylabel("|G| [output unit / input unit]")
                if i == n_y - 1:
                    a.set_xlabel("omega [rad/s]")
        return ax




OBFFrequencyResponse = FrequencyResponse


def model_response(model, omega, inputs, outputs, level: float = 0.95) -> FrequencyResponse:
    """The :class:`FrequencyResponse` of *model* without a covariance."""
    from .._lti import freqresp

    G = freqresp(model, omega)
    mag = np.abs(G)
    return FrequencyResponse(omega, G, None, level, mag.copy(), mag.copy(), list(inputs), list(outputs))


@dataclass(frozen=True, eq=False, kw_only=True)
class EstimationResult:
    """What every estimation result holds and does (the protocol of the module documentation); the estimators'
    results (:class:`sysid.OBFResult`, :class:`sysid.SubspaceResult`, :class:`sysid.ARXResult`) add their own
    fields.

    Attributes
    ----------
    model : control.StateSpace
        Discrete model of the data the fit used (``dt``, named signals).
    fit_percent : ndarray (n_outputs,)
        ``100 (1 - |y - y_hat| / |y - mean y|)`` on the estimation data.
    residuals, fitted, measured : ndarray (n_samples, n_outputs)
        On the estimation data (experiments stacked).
    dt, inputs, outputs, input_units, output_units, history
        Of the estimation data (history with the estimator's step appended).
    notes : list of str
        Warnings the estimate deserves (also in ``summary()``).
    """

    model: control.StateSpace
    fit_percent: np.ndarray
    residuals: np.ndarray
    fitted: np.ndarray
    measured: np.ndarray
    dt: float
    inputs: list
    outputs: list
    input_units: list
    output_units: list
    history: list
    notes: list = field(default_factory=list)

    def frequency_response(self, omega=None, *, level: float = 0.95) -> FrequencyResponse:
        """Frequency response at *omega* [rad/s] (default :func:`default_omega` of the model)."""
        omega = default_omega(self.model) if omega is None else check_omega(omega)
        return model_response(self.model, omega, self.inputs, self.outputs, check_level(level))

    def to_continuous(self, *, delays: str = "raise"):
        """Continuous-time model by inverting the zero-order-hold discretisation (matrix logarithm).

        ``[[A, B], [0, I]] = expm([[Ac, Bc], [0, 0]] dt)``; ``C, D`` are unchanged.  Needs every pole off the
        closed negative real axis.  With dead times in the model (``delays`` [samples]), ``delays="omit"``
        converts the delay-free part; the default raises.
        """
        import scipy.linalg

        from .._errors import SolverError
        from .._util import check_choice

        check_choice("delays", delays, {"raise", "omit"})
        d = np.asarray(getattr(self, "delays", np.zeros(1)))
        if np.any(d > 0) and delays == "raise":
            raise ValueError(f"the model has dead times {d.tolist()} samples, which a rational continuous model "
                             "cannot hold; call to_continuous(delays='omit') and add them (e.g. as a Pade "
                             "approximation)")
        m = self._delay_free_model()
        A, B, C, Dm = (np.asarray(x, float) for x in (m.A, m.B, m.C, m.D))
        ev = np.linalg.eigvals(A)
        bad = ev[(np.abs(ev.imag) < 1e-12) & (ev.real <= 0)]
        if bad.size:
            raise ValueError(f"poles {bad.tolist()} on the non-positive real axis have no continuous-time ZOH "
                             "equivalent")
        n, k = A.shape[0], B.shape[1]
        M = np.zeros((n + k, n + k))
        M[:n, :n], M[:n, n:], M[n:, n:] = A, B, np.eye(k)
        Lg = scipy.linalg.logm(M) / self.dt
        if np.max(np.abs(np.imag(Lg))) > 1e-8 * max(1.0, np.max(np.abs(Lg))):
            raise SolverError("the matrix logarithm of the ZOH model is not real; the model has no continuous-time "
                              "ZOH equivalent")
        Lg = np.real(Lg)
        return control.ss(Lg[:n, :n], Lg[:n, n:], C, Dm, 0, inputs=list(self.inputs), outputs=list(self.outputs))

    def _delay_free_model(self):
        return self.model

    def __reduce__(self):
        # python-control 0.10 models hold a lambda and do not pickle: rebuild the model from its matrices (Dask)
        import dataclasses

        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return (_rebuild_result, (type(self), model_spec(fields.pop("model")), fields))

    def to_dataframe(self) -> pd.DataFrame:
        """One row per output: fit % and residual standard deviation on the estimation data."""
        return pd.DataFrame({"output": self.outputs, "fit_percent": self.fit_percent,
                             "residual_std": np.std(self.residuals, axis=0)})

    def _notes_lines(self) -> list[str]:
        return [f"Note: {n}" for n in getattr(self, "notes", ())]

    def __str__(self) -> str:
        return self.summary()

    def plot(self, ax=None):
        """Measured versus simulated outputs on the estimation data (paper Fig. 4 style); returns the axes."""
        import matplotlib.pyplot as plt

        n_y = len(self.outputs)
        if ax is None:
            _, ax = plt.subplots(n_y, 1, figsize=(8, 2.2 * n_y), sharex=True, squeeze=False)
            ax = ax[:, 0]
        ax = list(np.atleast_1d(ax))
        if len(ax) != n_y:
            raise ValueError(f"ax must hold {n_y} axes (one per output), got {len(ax)}")
        t = np.arange(len(self.measured)) * self.dt
        for i, a in enumerate(ax):
            a.plot(t, self.measured[:, i], lw=0.8, color="0.5", label="measured")
            a.plot(t, self.fitted[:, i], lw=1.0, label=f"simulated (fit {self.fit_percent[i]:.1f} %)")
            unit = self.output_units[i]
            a.set_ylabel(f"{self.outputs[i]} [{unit}]" if unit else self.outputs[i])
            a.legend(loc="best", fontsize=8)
        ax[-1].set_xlabel("time [s]")
        return ax


def _rebuild_result(cls, spec, fields):
    return cls(model=rebuild_model(spec), **fields)


def rebuild_model(spec):
    import control

    A, B, C, D, dt, inputs, outputs, states = spec
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, states=states)


def model_spec(m):
    return (np.asarray(m.A), np.asarray(m.B), np.asarray(m.C), np.asarray(m.D), m.dt, list(m.input_labels),
            list(m.output_labels), list(m.state_labels))
