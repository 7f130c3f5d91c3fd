"""Model validation: simulation fit (:func:`compare`) and residual tests (:func:`residual_tests`).

The two standard checks of an identified model, in the sense of MATLAB's ``compare`` and ``resid`` (Ljung 1999,
*System Identification*, 2nd ed., §16.6):

* :func:`compare` simulates the model on measured inputs and reports the fit per output,
  ``fit = 100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` (MATLAB's NRMSE fit), with a plot of measured against
  simulated outputs in the style of the paper's Fig. 4.
* :func:`residual_tests` takes the residual ``e = y - y_sim`` and tests it for whiteness (autocorrelation,
  Ljung–Box) and for independence from the past inputs (residual–input cross-correlation), with 99 % bands.

Both accept any python-control model (``StateSpace``/``TransferFunction``, sampled or continuous; a continuous model
is discretised with a zero-order hold at the data's ``dt``) or an estimation result exposing ``.model``; and one
:class:`~sysid.IOData` or a list of experiments.  Channels are matched by name when the model carries names (not
python-control's default ``u[0], u[1], ...``, ``y[0], ...``) and the data's names are not IOData's default
``u1, u2, ...``, ``y1, ...``; otherwise by position.  A name missing on either side, a different channel count or
a sampled model with another ``dt`` raises ``ValueError``.

**Output-error models.**  The models of this toolbox (GOBF) are output-error models: their one-step predictor is
the simulation, so the residual *is* the simulation error.  Its whiteness test then tests the (absent) noise model:
coloured process noise makes it fail even when ``G`` is exact.  The cross-correlation test tests the dynamics
``G`` and is the one that matters for an output-error model; both are reported.
"""
from __future__ import annotations

from typing import Sequence

import control
import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal
import scipy.stats

from ._data import IOData, as_experiments
from ._lti import as_statespace, io_names, is_discrete, simulate
from ._util import check_choice, check_int, describe

__all__ = ["compare", "residual_tests", "CompareResult", "CompareSet", "ResidualTestResult"]

_TIME_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0}
_X0_ROWS = 20_000  # samples used to estimate an initial state


# ---------------------------------------------------------------------------------------------- shared preparation
def _model_of(model):
    if isinstance(model, (control.StateSpace, control.TransferFunction)):
        return model
    inner = getattr(model, "model", None)
    if isinstance(inner, (control.StateSpace, control.TransferFunction)):
        return inner
    raise TypeError("model must be a python-control StateSpace/TransferFunction or a result with a .model "
                    f"attribute, got {type(model).__name__}")


def _discrete_for(model, dt: float) -> control.StateSpace:
    """State space of *model* sampled at *dt* (ZOH for a continuous model; a sampled one must match *dt*)."""
    ss = as_statespace(model)
    if is_discrete(ss):
        if ss.dt is True:
            return control.ss(ss.A, ss.B, ss.C, ss.D, dt, inputs=list(ss.input_labels),
                              outputs=list(ss.output_labels))
        if abs(float(ss.dt) - dt) > 1e-9 * dt:
            raise ValueError(f"model has dt = {float(ss.dt):g} s but the data have dt = {dt:g} s; resample the data "
                             "(sysid.resample/decimate) or re-sample the model")
        return ss
    return control.sample_system(ss, dt, method="zoh")


def _match_channels(model_ss, exp: IOData, arg: str = "data"):
    """Indices (input columns, output columns) of the data in the model's channel order."""
    m_in, m_out = io_names(model_ss)
    model_default = (m_in == [f"u[{k}]" for k in range(len(m_in))]
                     and m_out == [f"y[{k}]" for k in range(len(m_out))])
    data_default = (exp.inputs == [f"u{k + 1}" for k in range(exp.n_inputs)]
                    and exp.outputs == [f"y{k + 1}" for k in range(exp.n_outputs)])
    by_name = not (model_default or data_default)
    result = []
    for kind, mnames, dnames in (("input", m_in, exp.inputs), ("output", m_out, exp.outputs)):
        if by_name:
            missing = [s for s in mnames if s not in dnames]
            extra = [s for s in dnames if s not in mnames]
            if missing or extra:
                raise ValueError(f"{arg}: the model's {kind}s {mnames!r} do not match the data's {kind}s "
                                 f"{dnames!r} (missing in the data: {missing!r}; not in the model: {extra!r}); "
                                 "select or rename channels (IOData.select / replace)")
            result.append([dnames.index(s) for s in mnames])
        else:
            if len(mnames) != len(dnames):
                raise ValueError(f"{arg}: the model has {len(mnames)} {kind}s but the data have {len(dnames)} "
                                 f"({dnames!r}); channels are matched by position when names are default")
            result.append(list(range(len(dnames))))
    return result[0], result[1]


def _observability_stack(A: np.ndarray, C: np.ndarray, n_samples: int) -> np.ndarray:
    """Rows ``C A^k``, k = 0..n_samples-1, stacked as (n_samples, n_outputs, n_states)."""
    n_y, n = C.shape
    out = np.empty((n_samples, n_y, n))
    M = C.copy()
    for k in range(n_samples):
        out[k] = M
        M = M @ A
    return out


def _simulate_all(model, data, x0):
    """Per experiment: (measured IOData in model channel order, y, y_sim, x0 used); plus the sampled model."""
    exps = as_experiments(data)
    dt = exps[0].dt
    ss = _discrete_for(_model_of(model), dt)
    ii, oo = _match_channels(ss, exps[0])
    n = ss.nstates
    if isinstance(x0, str):
        check_choice("x0", x0, {"zero", "estimate"})
        x0_mode = x0
    else:
        x0_mode = "given"
        try:
            if x0 is None:
                raise TypeError
            x0_arr = np.array(x0, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"x0 must be 'zero', 'estimate' or a numeric array, got {describe(x0)}") from None
        if x0_arr.shape not in ((n,), (len(exps), n)):
            raise ValueError(f"x0 must be 'zero', 'estimate' or an array of shape ({n},) (or ({len(exps)}, {n}) for "
                             f"one initial state per experiment), got {describe(x0)}")
        if not np.all(np.isfinite(x0_arr)):
            raise ValueError("x0 must be finite")
        x0_arr = np.broadcast_to(x0_arr, (len(exps), n))
    A = np.asarray(ss.A, float).reshape(n, n)
    C = np.asarray(ss.C, float).reshape(ss.noutputs, n)
    out = []
    for k, e in enumerate(exps):
        meas = e.select(inputs=ii, outputs=oo)
        y, u = meas.y, meas.u
        xk = np.zeros(n) if x0_mode == "zero" else (x0_arr[k] if x0_mode == "given" else None)
        if xk is None:
            y_forced = simulate(ss, u)
            if n:
                m = min(len(y), _X0_ROWS)  # the free response is fitted on the first m samples (memory bound)
                O = _observability_stack(A, C, m).reshape(-1, n)
                xk, *_ = np.linalg.lstsq(O, (y[:m] - y_forced[:m]).reshape(-1), rcond=None)
                ysim = simulate(ss, u, x0=xk)
            else:
                xk, ysim = np.zeros(0), y_forced
        else:
            ysim = simulate(ss, u, x0=xk) if n else simulate(ss, u)
        out.append((meas, np.asarray(y), ysim, np.asarray(xk, float)))
    return out, ss, x0_mode


def _fit(y: np.ndarray, ysim: np.ndarray) -> np.ndarray:
    """MATLAB's NRMSE fit in percent per column; NaN for a constant measured output."""
    num = np.linalg.norm(y - ysim, axis=0)
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / np.where(den > 0, den, 1.0)), np.nan)


# ---------------------------------------------------------------------------------------------- compare
class CompareResult:
    """Outcome of :func:`compare`: fit per output, simulated outputs, and the Fig.-4 style plot.

    Attributes
    ----------
    fit_percent : ndarray, shape (n_outputs,)
        ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` per output, pooled over the experiments
        (sums of squares added, each experiment about its own mean).  100 is a perfect fit; it can be negative.
    fit_per_experiment : ndarray, shape (n_experiments, n_outputs)
    rmse : ndarray, shape (n_outputs,)
        Root-mean-square simulation error, in the output units.
    simulated : IOData or list of IOData
        Simulated outputs with the measured inputs (one per experiment; a list when a list was given or the
        log has gaps, whose segments are simulated as separate experiments).
    measured : IOData or list of IOData
        The data in the model's channel order.
    x0 : list of ndarray
        Initial state used per experiment (of the sampled model :attr:`model`).
    x0_method : str
        ``"zero"``, ``"estimate"`` or ``"given"``.
    model : control.StateSpace
        The sampled model that was simulated.
    """

    def __init__(self, measured, simulated, fit_percent, fit_per_experiment, rmse, x0, x0_method, model,
                 was_list):
        self._was_list = was_list
        self.measured = measured if was_list else measured[0]
        self.simulated = simulated if was_list else simulated[0]
        self.fit_percent = fit_percent
        self.fit_per_experiment = fit_per_experiment
        self.rmse = rmse
        self.x0 = x0
        self.x0_method = x0_method
        self.model = model

    @property
    def outputs(self) -> list[str]:
        return self._meas_list()[0].outputs

    @property
    def output_units(self) -> list[str]:
        return self._meas_list()[0].output_units

    def _meas_list(self):
        return self.measured if self._was_list else [self.measured]

    def _sim_list(self):
        return self.simulated if self._was_list else [self.simulated]

    def to_dataframe(self) -> pd.DataFrame:
        """One row per (experiment, output) plus the pooled rows (experiment ``"all"``)."""
        rows = []
        meas = self._meas_list()
        for k, m in enumerate(meas):
            e = m.y - self._sim_list()[k].y
            for i, (nm, un) in enumerate(zip(m.outputs, m.output_units)):
                rows.append(dict(experiment=m.name or str(k), output=nm, unit=un, n_samples=m.n_samples,
                                 fit_percent=self.fit_per_experiment[k, i],
                                 rmse=float(np.sqrt(np.mean(e[:, i] ** 2)))))
        if len(meas) > 1:
            for i, (nm, un) in enumerate(zip(self.outputs, self.output_units)):
                rows.append(dict(experiment="all", output=nm, unit=un, n_samples=sum(m.n_samples for m in meas),
                                 fit_percent=self.fit_percent[i], rmse=self.rmse[i]))
        return pd.DataFrame(rows)

    def summary(self) -> str:
        meas = self._meas_list()
        n = sum(m.n_samples for m in meas)
        lines = [f"Simulation fit (100 (1 - NRMSE)), {len(meas)} experiment(s), {n} samples, "
                 f"dt = {meas[0].dt:g} s, initial state: {self.x0_method}"]
        w = max(len(s) for s in self.outputs + ["output"])
        lines.append(f"  {'output':<{w}}  {'fit [%]':>8}  {'rmse':>11}  unit")
        for i, (nm, un) in enumerate(zip(self.outputs, self.output_units)):
            lines.append(f"  {nm:<{w}}  {self.fit_percent[i]:8.2f}  {self.rmse[i]:11.4g}  {un}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        fits = ", ".join(f"{nm}: {f:.1f} %" for nm, f in zip(self.outputs, self.fit_percent))
        return f"<CompareResult {fits}>"

    def plot(self, ax=None, *, time_unit: str = "s"):
        """Measured ("data") and simulated ("sim") outputs against time, one axis per output (paper Fig. 4).

        Parameters
        ----------
        ax : matplotlib Axes or sequence of Axes, optional
            One axis per output; new figure when None.
        time_unit : {"s", "min", "h"}
            Unit of the time axis (the paper's Fig. 4 uses hours).

        Returns
        -------
        list of matplotlib Axes
        """
        import matplotlib.pyplot as plt

        check_choice("time_unit", time_unit, set(_TIME_UNITS))
        n_y = len(self.outputs)
        if ax is None:
            _, axes = plt.subplots(n_y, 1, sharex=True, figsize=(8, 2.2 * n_y), squeeze=False, layout="constrained")
            axes = list(axes[:, 0])
        else:
            axes = list(np.atleast_1d(ax))
            if len(axes) != n_y:
                raise ValueError(f"ax must hold {n_y} axes (one per output), got {len(axes)}")
        scale = _TIME_UNITS[time_unit]
        for k, (m, s) in enumerate(zip(self._meas_list(), self._sim_list())):
            t = m.time / scale
            for i, a in enumerate(axes):
                a.plot(t, m.y[:, i], color="0.35", lw=0.8, label="data" if k == 0 else None)
                a.plot(t, s.y[:, i], color="C3", lw=1.0, ls="--", label="sim" if k == 0 else None)
        for i, a in enumerate(axes):
            un = self.output_units[i]
            a.set_ylabel(f"{self.outputs[i]} [{un}]" if un else self.outputs[i])
            a.set_title(f"{self.outputs[i]}: fit {self.fit_percent[i]:.1f} %", fontsize=9, loc="left")
            a.legend(loc="best", fontsize=8)
        axes[-1].set_xlabel(f"time [{time_unit}]")
        return axes


class CompareSet:
    """Outcome of :func:`compare` with several models: one :class:`CompareResult` per model, side by side.

    Attributes
    ----------
    results : dict
        ``{name: CompareResult}`` in the order given.
    """

    def __init__(self, results: dict):
        self.results = dict(results)

    @property
    def fit_percent(self) -> pd.DataFrame:
        """Fit % per model (rows) and output (columns)."""
        first = next(iter(self.results.values()))
        return pd.DataFrame([r.fit_percent for r in self.results.values()], index=list(self.results),
                            columns=first.outputs)

    def to_dataframe(self) -> pd.DataFrame:
        frames = []
        for name, r in self.results.items():
            df = r.to_dataframe()
            df.insert(0, "model", name)
            frames.append(df)
        return pd.concat(frames, ignore_index=True)

    def summary(self) -> str:
        first = next(iter(self.results.values()))
        lines = [f"Simulation fit (100 (1 - NRMSE)) of {len(self.results)} models, initial state: "
                 f"{first.x0_method}", self.fit_percent.to_string(float_format=lambda v: f"{v:.2f}")]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def plot(self, ax=None, *, time_unit: str = "s"):
        """Measured outputs and every model's simulation (first experiment), one axis per output."""
        import matplotlib.pyplot as plt

        first = next(iter(self.results.values()))
        meas = first._meas_list()[0]
        n_y = meas.n_outputs
        scale = {"s": 1.0, "min": 60.0, "h": 3600.0}[time_unit]
        if ax is None:
            _, ax = plt.subplots(n_y, 1, figsize=(8, 2.4 * n_y), sharex=True, squeeze=False)
            ax = ax[:, 0]
        ax = np.atleast_1d(ax)
        t = meas.time / scale
        for i in range(n_y):
            ax[i].plot(t, meas.y[:, i], color="k", lw=1.0, label="measured")
            for name, r in self.results.items():
                ax[i].plot(t, r._sim_list()[0].y[:, i], lw=1.0, label=f"{name} ({r.fit_percent[i]:.1f} %)")
            unit = meas.output_units[i]
            ax[i].set_ylabel(f"{meas.outputs[i]} [{unit or '-'}]")
            ax[i].legend(fontsize=8)
        ax[-1].set_xlabel(f"time [{time_unit}]")
        return ax


def _model_name(m, k: int) -> str:
    name = getattr(getattr(m, "model", m), "name", "") or ""
    return name if name and not name.startswith("sys[") else f"model {k + 1}"


def compare(model, data, *, x0="zero"):
    """Simulate *model* on the inputs of *data* and measure the fit per output (MATLAB's ``compare``).

    Parameters
    ----------
    model : control.StateSpace, control.TransferFunction or estimation result; or a list or dict of them
        Sampled (its ``dt`` must equal the data's) or continuous (discretised with a zero-order hold at the
        data's ``dt``).  A result (e.g. of :func:`sysid.estimate_obf`) contributes its ``.model``.  Several
        models (a list, or a dict ``{name: model}``) are compared side by side on the same data: the result is
        a :class:`CompareSet`.
    data : IOData or list of IOData
        Validation data in the units of the model (e.g. the same preprocessing as the estimation data, or a model
        loaded in physical units with :func:`sysid.load_model` and physical deviations).
    x0 : {"zero", "estimate"} or array_like, default "zero"
        Initial state.  ``"zero"`` (the default here) assumes the record starts at rest, so the fit measures the
        model alone; ``"estimate"`` fits the initial state by least squares per experiment, as MATLAB's
        ``compare`` does by default, which removes the start-up transient but flatters short records (fitted on
        the first 20000 samples of each experiment at most).  An array
        gives the state of the sampled model (one row per experiment allowed).

    Returns
    -------
    CompareResult
        ``.fit_percent`` (per output), ``.simulated``, ``summary()``, ``to_dataframe()``, ``plot(ax=None)``.

    Raises
    ------
    ValueError
        Channels that do not match by name (or count, for default names); a sampled model with another ``dt``.

    Notes
    -----
    ``fit = 100 (1 - ||y - y_sim||_2 / ||y - mean(y)||_2)`` per output (MATLAB ``compare``/``goodnessOfFit``
    with ``"NRMSE"``).  For several experiments the pooled fit adds the squared errors and the squared deviations
    of each experiment about its own mean.

    References
    ----------
    L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999, §16.6 (model validation).
    Paper, Fig. 4 (measured vs simulated outputs).
    """
    if isinstance(model, dict) or isinstance(model, (list, tuple)):
        items = list(model.items()) if isinstance(model, dict) else [(_model_name(m, k), m)
                                                                      for k, m in enumerate(model)]
        if not items:
            raise ValueError("model: give at least one model, got an empty collection")
        names = [n for n, _ in items]
        if len(set(names)) != len(names):
            items = [(f"{n} ({k + 1})", m) for k, (n, m) in enumerate(items)]
        return CompareSet({str(n): compare(m, data, x0=x0) for n, m in items})
    runs, ss, x0_mode = _simulate_all(model, data, x0)
    was_list = isinstance(data, (list, tuple)) or len(runs) > 1  # a log with gaps gives one run per segment
    measured, simulated, fits, x0s = [], [], [], []
    num2 = 0.0
    den2 = 0.0
    for meas, y, ysim, xk in runs:
        measured.append(meas)
        simulated.append(meas.replace(y=ysim, name=(meas.name + " (sim)") if meas.name else "sim",
                                      step={"step": "compare", "x0": x0_mode}))
        fits.append(_fit(y, ysim))
        num2 = num2 + np.sum((y - ysim) ** 2, axis=0)
        den2 = den2 + np.sum((y - y.mean(axis=0)) ** 2, axis=0)
        x0s.append(xk)
    n_total = sum(m.n_samples for m in measured)
    with np.errstate(divide="ignore", invalid="ignore"):
        pooled = np.where(den2 > 0, 100.0 * (1.0 - np.sqrt(num2) / np.sqrt(np.where(den2 > 0, den2, 1.0))), np.nan)
    rmse = np.sqrt(num2 / n_total)
    return CompareResult(measured, simulated, np.asarray(pooled, float), np.vstack(fits), np.asarray(rmse, float),
                         x0s, x0_mode, ss, was_list)


# ---------------------------------------------------------------------------------------------- residual tests
def _xcov(a_list: Sequence[np.ndarray], b_list: Sequence[np.ndarray], maxlag: int) -> np.ndarray:
    """``r[k + maxlag] = (1/N) sum_t a(t + k) b(t)`` for k = -maxlag..maxlag, pooled over experiments (N total)."""
    n_total = sum(len(a) for a in a_list)
    r = np.zeros(2 * maxlag + 1)
    for a, b in zip(a_list, b_list):
        n = len(a)
        full = scipy.signal.correlate(a, b, mode="full")  # full[n - 1 + k] = sum_t a(t + k) b(t)
        k = np.arange(-maxlag, maxlag + 1)
        ok = np.abs(k) < n
        r[ok] += full[n - 1 + k[ok]]
    return r / n_total


class ResidualTestResult:
    """Outcome of :func:`residual_tests` (MATLAB's ``resid``): correlations, bands, statistics, verdicts.

    Attributes
    ----------
    lags : int
        Largest lag tested.
    level : float
        Confidence level of bands and tests (a test passes when its p-value is >= ``1 - level``).
    n_samples : int
        Samples used (all experiments).
    residuals : IOData or list of IOData
        ``e = y - y_sim`` per experiment, in the model's output order (inputs kept).
    lag_axis : ndarray, shape (2 lags + 1,)
        ``-lags..lags``; :attr:`autocorr` uses the non-negative half.
    autocorr : ndarray, shape (lags + 1, n_outputs)
        Normalised residual autocorrelation ``rho_e(k)``, k = 0..lags (``rho_e(0) = 1``).
    autocorr_band : float
        Half-width of the ``level`` band for ``rho_e(k)``, k >= 1, under whiteness: ``z / sqrt(N)``.
    crosscorr : ndarray, shape (2 lags + 1, n_outputs, n_inputs)
        Normalised ``rho_eu(k) = R_eu(k) / sqrt(R_e(0) R_u(0))`` with ``R_eu(k) = E e(t + k) u(t)``: positive
        lags are the residual *after* the input (unmodelled dynamics); negative lags hint at feedback.
    crosscorr_band : ndarray, shape (n_outputs, n_inputs)
        Half-width ``z sqrt(P / N)``, ``P = sum_m rho_e(m) rho_u(m)`` (Ljung 1999 eq. (16.53)): the band under
        independence of residual and input, valid for coloured residuals and inputs.
    whiteness_stat, whiteness_pvalue : ndarray, shape (n_outputs,)
        Ljung–Box Q over lags 1..lags and its p-value (``statsmodels.stats.diagnostic.acorr_ljungbox``).
    whiteness_passed : ndarray of bool, shape (n_outputs,)
    independence_stat, independence_pvalue : ndarray, shape (n_outputs, n_inputs)
        ``N R^2`` of the regression of the AR-whitened residual on the equally filtered input at lags 0..lags;
        chi-squared with ``lags + 1`` degrees of freedom under independence.
    prewhitening_order : ndarray of int, shape (n_outputs,)
        AR order (by AIC) of the whitening filter of each residual used by the independence test.
    independence_passed : ndarray of bool, shape (n_outputs, n_inputs)
    ljung_box : pandas.DataFrame
        statsmodels' table (``lb_stat``, ``lb_pvalue``) for lags 1..lags, one column block per output.
    """

    def __init__(self, **kw):
        for k, v in kw.items():
            setattr(self, k, v)

    @property
    def passed(self) -> bool:
        """All whiteness and independence tests passed."""
        return bool(np.all(self.whiteness_passed) and np.all(self.independence_passed))

    @property
    def autocorr_outside(self) -> np.ndarray:
        """Number of lags 1..lags where ``|rho_e(k)|`` exceeds the band, per output."""
        return np.sum(np.abs(self.autocorr[1:]) > self.autocorr_band, axis=0)

    @property
    def crosscorr_outside(self) -> np.ndarray:
        """Number of lags 0..lags where ``|rho_eu(k)|`` exceeds the band, per (output, input)."""
        pos = self.crosscorr[self.lags:]
        return np.sum(np.abs(pos) > self.crosscorr_band[None], axis=0)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per test: test, output, input, statistic, dof, p-value, lags outside the band, passed."""
        rows = []
        out_w = self.autocorr_outside
        for i, nm in enumerate(self.outputs):
            rows.append(dict(test="whiteness", output=nm, input="", statistic=self.whiteness_stat[i],
                             dof=self.lags, pvalue=self.whiteness_pvalue[i], outside_band=int(out_w[i]),
                             level=self.level, passed=bool(self.whiteness_passed[i])))
        out_x = self.crosscorr_outside
        for i, nm in enumerate(self.outputs):
            for j, inp in enumerate(self.inputs):
                rows.append(dict(test="independence", output=nm, input=inp, statistic=self.independence_stat[i, j],
                                 dof=self.lags + 1, pvalue=self.independence_pvalue[i, j],
                                 outside_band=int(out_x[i, j]), level=self.level,
                                 passed=bool(self.independence_passed[i, j])))
        return pd.DataFrame(rows)

    def summary(self) -> str:
        lines = [f"Residual tests (simulation error), N = {self.n_samples}, lags = {self.lags}, "
                 f"level = {100 * self.level:g} %: {'PASSED' if self.passed else 'FAILED'}",
                 "  whiteness (Ljung-Box; for an output-error model this tests the noise model):"]
        w = max(len(s) for s in self.outputs + self.inputs)
        for i, nm in enumerate(self.outputs):
            lines.append(f"    {nm:<{w}}  Q = {self.whiteness_stat[i]:9.2f}  p = {self.whiteness_pvalue[i]:.3g}  "
                         f"{int(self.autocorr_outside[i]):2d}/{self.lags} lags outside  "
                         f"{'pass' if self.whiteness_passed[i] else 'FAIL'}")
        lines.append("  independence of past inputs (cross-correlation; tests the dynamics G):")
        disagree = False
        for i, nm in enumerate(self.outputs):
            for j, inp in enumerate(self.inputs):
                n_out = int(self.crosscorr_outside[i, j])
                ok = bool(self.independence_passed[i, j])
                flag = ""
                if (n_out == 0) != ok:
                    flag = "  *"
                    disagree = True
                lines.append(f"    {nm:<{w}} <- {inp:<{w}}  chi2 = {self.independence_stat[i, j]:9.2f}  "
                             f"p = {self.independence_pvalue[i, j]:.3g}  "
                             f"{n_out:2d}/{self.lags + 1} lags outside  {'pass' if ok else 'FAIL'}{flag}")
        p_min = 1.0 - self.level
        lines.append(f"  verdicts: each test passes when its p-value is >= {p_min:.3g}; the lags outside the bands are "
                     "a per-lag visual check.")
        if disagree:
            lines.append("  * the joint chi2 test and the per-lag count disagree: the chi2 test (on the residual and "
                         "input whitened by the residual's AR model, all lags together) decides; the per-lag bands "
                         "test each raw correlation alone, so many small correlations can fail jointly with none "
                         "outside its band, and one lag outside its band can be within chance for the joint test")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"<ResidualTestResult {'passed' if self.passed else 'failed'}: whiteness "
                f"{int(np.sum(self.whiteness_passed))}/{self.whiteness_passed.size}, independence "
                f"{int(np.sum(self.independence_passed))}/{self.independence_passed.size}>")

    def plot(self, ax=None):
        """MATLAB ``resid`` layout: per output a row with the residual autocorrelation and the cross-correlation
        with each input, bands dashed.  *ax*: an (n_outputs, 1 + n_inputs) array of axes, or None.

        Returns
        -------
        ndarray of matplotlib Axes, shape (n_outputs, 1 + n_inputs)
        """
        import matplotlib.pyplot as plt

        n_y, n_u = len(self.outputs), len(self.inputs)
        if ax is None:
            _, axes = plt.subplots(n_y, 1 + n_u, figsize=(3.2 * (1 + n_u), 2.2 * n_y), squeeze=False,
                                   layout="constrained")
        else:
            axes = np.asarray(ax, dtype=object).reshape(-1)
            if axes.size != n_y * (1 + n_u):
                raise ValueError(f"ax must hold {n_y * (1 + n_u)} axes (n_outputs x (1 + n_inputs)), got {axes.size}")
            axes = axes.reshape(n_y, 1 + n_u)
        k_pos = np.arange(self.lags + 1)
        for i in range(n_y):
            a = axes[i, 0]
            a.vlines(k_pos, 0, self.autocorr[:, i], color="C0")
            a.plot(k_pos, self.autocorr[:, i], "o", color="C0", ms=2.5)
            for s in (1, -1):
                a.axhline(s * self.autocorr_band, color="C3", ls="--", lw=0.8)
            a.axhline(0, color="k", lw=0.5)
            a.set_title(f"autocorr. e_{self.outputs[i]}", fontsize=9)
            a.set_ylabel("correlation [-]")
            for j in range(n_u):
                b = axes[i, 1 + j]
                b.vlines(self.lag_axis, 0, self.crosscorr[:, i, j], color="C0")
                b.plot(self.lag_axis, self.crosscorr[:, i, j], "o", color="C0", ms=2.5)
                for s in (1, -1):
                    b.axhline(s * self.crosscorr_band[i, j], color="C3", ls="--", lw=0.8)
                b.axhline(0, color="k", lw=0.5)
                b.set_title(f"cross-corr. e_{self.outputs[i]}, {self.inputs[j]}", fontsize=9)
        for a in axes[-1]:
            a.set_xlabel("lag [samples]")
        return axes


def residual_tests(model, data, lags: int = 25, *, level: float = 0.99, x0="zero",
                   horizon: int | None = None) -> ResidualTestResult:
    """Whiteness and input-independence tests of the simulation residual (MATLAB's ``resid``).

    Parameters
    ----------
    model : control.StateSpace, control.TransferFunction or estimation result
        As for :func:`compare`.
    data : IOData or list of IOData
        Preferably validation data not used for the fit.
    lags : int, default 25
        Largest lag of the correlations and of both tests.
    level : float, default 0.99
        Confidence level of the bands; each test passes when its p-value is >= ``1 - level``.
    x0 : {"zero", "estimate"} or array_like, default "zero"
        Initial state, as for :func:`compare`.
    horizon : int, optional
        Truncation ``M`` of the sums ``sum_{|m| <= M} rho_e(m) rho_u(m + d)`` that give the covariance of the
        cross-correlations under independence; default ``min(N // 4, max(4 lags, 100))``.

    Returns
    -------
    ResidualTestResult
        Correlations, bands, statistics, p-values and ``passed`` verdicts; ``summary()``, ``to_dataframe()``,
        ``plot(ax=None)``.

    Notes
    -----
    Residuals and inputs are taken about their means (per experiment), correlations are pooled over experiments
    (products within an experiment only, divided by the total sample count N).

    * **Whiteness** per output: the Ljung–Box statistic ``Q = N (N + 2) sum_{k=1}^{lags} rho_e(k)^2 / (N - k)``,
      chi-squared with ``lags`` degrees of freedom, from statsmodels (on the concatenated residual for several
      experiments).  Band: ``+-z/sqrt(N)``, ``z`` the two-sided normal quantile of ``level`` (2.576 at 99 %).
    * **Independence** of residual ``e_i`` and input ``u_j``: under independence, ``sqrt(N) rho_eu(k)`` is
      asymptotically normal with variance ``P = sum_m rho_e(m) rho_u(m)`` (Ljung 1999, eqs. (16.52)–(16.53)),
      which gives the band ``+-z sqrt(P/N)`` (sums truncated at ``|m| <= horizon``), valid for a coloured residual
      (an output-error model under coloured noise) and a coloured input (GBN).  The test over lags 0..lags is
      Ljung's ``N r^T P^-1 r`` (eq. (16.54)) in regression form: the residual is whitened by an AR filter
      ``A_i(q)`` (order by AIC, at most ``lags``), the same filter is applied to the input, and ``N R^2`` of the
      regression of the whitened residual on the filtered input at lags 0..lags is chi-squared with ``lags + 1``
      degrees of freedom.  (Inverting the plug-in covariance of the raw correlations instead over-rejects badly for
      held inputs, whose spectrum has zeros: 5 % rejections at a 1 % level in a Monte-Carlo check.)

    For an output-error model (GOBF) the residual is the simulation error: the whiteness test then tests whether
    the output noise is white (a noise-model question, not one of G), while the independence test tests the
    dynamics G.  Under-modelled dynamics show up in both.

    References
    ----------
    L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999, §16.6.
    G. M. Ljung and G. E. P. Box, "On a measure of lack of fit in time series models", Biometrika 65(2), 1978.
    """
    from statsmodels.stats.diagnostic import acorr_ljungbox

    lags = check_int("lags", lags, minimum=1)
    try:
        level = float(level)
    except (TypeError, ValueError):
        raise TypeError(f"level must be a number in (0, 1), got {describe(level)}") from None
    if not 0 < level < 1:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level!r}")
    runs, ss, x0_mode = _simulate_all(model, data, x0)
    was_list = isinstance(data, (list, tuple)) or len(runs) > 1
    n_total = sum(len(y) for _, y, _, _ in runs)
    if n_total <= lags + 1:
        raise ValueError(f"lags must be smaller than the number of samples - 1 = {n_total - 1}, got {lags}")
    if horizon is None:
        horizon = min(n_total // 4, max(4 * lags, 100))
    horizon = check_int("horizon", horizon, minimum=0)
    n_y, n_u = ss.noutputs, ss.ninputs
    es = [y - ys - (y - ys).mean(axis=0) for _, y, ys, _ in runs]
    us = [m.u - m.u.mean(axis=0) for m, _, _, _ in runs]
    z = float(scipy.stats.norm.ppf(0.5 + level / 2))
    maxlag = lags + horizon

    # autocorrelations up to lags + horizon (the covariance sums need the longer range)
    rho_e = np.empty((maxlag + 1, n_y))
    for i in range(n_y):
        r = _xcov([e[:, i] for e in es], [e[:, i] for e in es], maxlag)[maxlag:]
        rho_e[:, i] = r / r[0] if r[0] > 0 else np.where(np.arange(maxlag + 1) == 0, 1.0, 0.0)
    rho_u = np.empty((horizon + lags + 1, n_u))
    for j in range(n_u):
        r = _xcov([u[:, j] for u in us], [u[:, j] for u in us], maxlag)[maxlag:]
        if r[0] <= 0:
            raise ValueError(f"input {ss.input_labels[j]!r} is constant in the data; its cross-correlation with "
                             "the residual is undefined")
        rho_u[:, j] = r / r[0]
    var_e = np.array([sum(float(e[:, i] @ e[:, i]) for e in es) / n_total for i in range(n_y)])
    var_u = np.array([sum(float(u[:, j] @ u[:, j]) for u in us) / n_total for j in range(n_u)])

    # prewhitening filter A_i(q) of each residual (AR order by AIC), applied to the residual and to the inputs
    ar_orders = np.zeros(n_y, dtype=int)
    e_white = []
    u_white = []
    filters = [_ar_whitener([e[:, i] for e in es], min(lags, max(n_total // 10, 0))) for i in range(n_y)]
    for e, u in zip(es, us):
        ew = np.empty((len(e), n_y))
        uw = np.empty((len(e), n_y, n_u))
        for i, f in enumerate(filters):
            ew[:, i] = scipy.signal.lfilter(f, [1.0], e[:, i])
            uw[:, i, :] = scipy.signal.lfilter(f, [1.0], u, axis=0)
        p = max(len(f) - 1 for f in filters)
        e_white.append(ew[p:])
        u_white.append(uw[p:])
    ar_orders[:] = [len(f) - 1 for f in filters]
    cross = np.zeros((2 * lags + 1, n_y, n_u))
    band_x = np.zeros((n_y, n_u))
    stat_x = np.zeros((n_y, n_u))
    p_x = np.ones((n_y, n_u))
    m = np.arange(-horizon, horizon + 1)
    for i in range(n_y):
        for j in range(n_u):
            r = _xcov([e[:, i] for e in es], [u[:, j] for u in us], lags)
            scale = np.sqrt(var_e[i] * var_u[j])
            cross[:, i, j] = r / scale if scale > 0 else 0.0
            # band: c(0) = sum_{|m|<=M} rho_e(m) rho_u(m)  (Ljung 1999, eq. (16.53))
            c0 = float(rho_u[np.abs(m), j] @ rho_e[np.abs(m), i])
            band_x[i, j] = z * np.sqrt(max(c0, 0.0) / n_total)
            if var_e[i] > 0:
                stat_x[i, j] = _independence_stat([f[:, i] for f in e_white], [g[:, i, j] for g in u_white], lags)
                p_x[i, j] = float(scipy.stats.chi2.sf(stat_x[i, j], lags + 1))
    if np.all(var_e == 0):
        stat_x[:] = 0.0
        p_x[:] = 1.0

    # whiteness: statsmodels' Ljung-Box on the (concatenated) residual
    e_cat = np.vstack(es)
    lb_frames = []
    stat_w = np.zeros(n_y)
    p_w = np.ones(n_y)
    outputs = list(ss.output_labels)
    for i in range(n_y):
        if var_e[i] == 0:
            lb = pd.DataFrame({"lb_stat": np.zeros(lags), "lb_pvalue": np.ones(lags)}, index=np.arange(1, lags + 1))
        else:
            lb = acorr_ljungbox(e_cat[:, i], lags=lags, return_df=True)
        stat_w[i] = float(lb["lb_stat"].iloc[-1])
        p_w[i] = float(lb["lb_pvalue"].iloc[-1])
        lb.columns = pd.MultiIndex.from_product([[outputs[i]], list(lb.columns)])
        lb_frames.append(lb)
    alpha = 1.0 - level
    residual_data = [meas.replace(y=e_raw, name=(meas.name + " (residual)") if meas.name else "residual",
                                  step={"step": "residual", "x0": x0_mode})
                     for (meas, y, ys, _), e_raw in zip(runs, [y - ys for _, y, ys, _ in runs])]
    return ResidualTestResult(
        lags=lags, level=level, n_samples=n_total, horizon=horizon, outputs=outputs,
        inputs=list(ss.input_labels), residuals=residual_data if was_list else residual_data[0],
        lag_axis=np.arange(-lags, lags + 1), autocorr=rho_e[:lags + 1].copy(), autocorr_band=z / np.sqrt(n_total),
        crosscorr=cross, crosscorr_band=band_x, whiteness_stat=stat_w, whiteness_pvalue=p_w,
        whiteness_passed=p_w >= alpha, independence_stat=stat_x, independence_pvalue=p_x,
        independence_passed=p_x >= alpha, prewhitening_order=ar_orders,
        ljung_box=pd.concat(lb_frames, axis=1), x0_method=x0_mode, model=ss)


def _lagged(x: np.ndarray, lags, start: int) -> np.ndarray:
    n = len(x)
    return np.column_stack([x[start - k:n - k] for k in lags])


def _ar_whitener(series: Sequence[np.ndarray], p_max: int) -> np.ndarray:
    """Coefficients ``[1, -a_1, ..., -a_p]`` of the AR whitening filter of the pooled *series*, order by AIC.

    Least squares on the rows ``t >= p_max`` of every experiment (the same rows for every candidate order, so that
    the AIC values compare), Akaike's criterion ``N log sigma^2 + 2 p``.  One QR factorisation of the lag matrix
    gives the residual of every nested order.
    """
    rows = [x for x in series if len(x) > p_max + 1]
    if not rows or p_max < 1:
        return np.ones(1)
    Y = np.concatenate([x[p_max:] for x in rows])
    X = np.vstack([_lagged(x, range(1, p_max + 1), p_max) for x in rows])
    n = len(Y)
    Q, R = scipy.linalg.qr(X, mode="economic")
    qy = Q.T @ Y
    diag = np.abs(np.diag(R))
    ok = diag > 1e-10 * max(diag.max(), 1e-300)
    usable = int(np.argmin(ok)) if not ok.all() else p_max  # nested orders up to the first dependent lag
    rss = float(Y @ Y) - np.concatenate([[0.0], np.cumsum(qy[:usable] ** 2)])
    aic = n * np.log(np.maximum(rss, 1e-300 * max(float(Y @ Y), 1e-300)) / n) + 2 * np.arange(usable + 1)
    p = int(np.argmin(aic))
    if p == 0:
        return np.ones(1)
    a = scipy.linalg.solve_triangular(R[:p, :p], qy[:p])
    return np.r_[1.0, -a]


def _independence_stat(e_list: Sequence[np.ndarray], u_list: Sequence[np.ndarray], lags: int) -> float:
    """``N R^2`` of the regression of the whitened residual on ``u(t), ..., u(t - lags)`` (chi2, lags + 1 d.o.f.).

    This is Ljung's statistic ``N r^T P^-1 r`` (1999, eq. (16.54)) with the covariance ``P`` formed from the same
    sample as ``r``, after the residual has been whitened, so it is bounded by N and does not blow up in directions
    where the input has (almost) no power, as a plug-in inverse of the theoretical covariance does for held inputs.
    """
    X = [_lagged(u, range(0, lags + 1), lags) for u, e in zip(u_list, e_list) if len(e) > lags + 1]
    Y = [e[lags:] for e in e_list if len(e) > lags + 1]
    if not X:
        return 0.0
    X, Y = np.vstack(X), np.concatenate(Y)
    yy = float(Y @ Y)
    if yy <= 0:
        return 0.0
    Q, R = scipy.linalg.qr(X, mode="economic", pivoting=False)
    diag = np.abs(np.diag(R))
    if np.all(diag > 1e-10 * max(diag.max(), 1e-300)):
        proj = float(np.sum((Q.T @ Y) ** 2))
    else:  # (nearly) collinear lags: least squares with rank determination
        b, *_ = np.linalg.lstsq(X, Y, rcond=None)
        fit = X @ b
        proj = float(fit @ fit)
    return len(Y) * proj / yy
