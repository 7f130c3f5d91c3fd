"""The plant-log data container :class:`IOData`.

Data flow of the toolbox: CSV -> :class:`IOData` (names, units, ``dt``, history) -> preprocessing steps that return
new :class:`IOData` -> estimators -> uncertainty -> design.  An :class:`IOData` validates at construction and is
immutable afterwards: every operation returns a new object, and the ``history`` records every preprocessing step
with its parameters (offsets, scaling matrices, filter coefficients, shifts), so that a model fitted later knows
what its data went through and can undo the scaling (:func:`history_scaling`).

Multi-experiment data are a plain ``list`` of :class:`IOData` with the same channels and ``dt``
(:func:`as_experiments` checks it); a log with gaps is one :class:`IOData` whose :attr:`IOData.segments` mark the
contiguous pieces, and :meth:`IOData.split_segments` turns it into such a list.
"""
from __future__ import annotations

import copy
import json
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from ._errors import DataError
from ._util import check_positive, describe

__all__ = ["IOData", "as_experiments", "history_scaling", "jsonable"]


def jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays (and nested containers of them) to plain JSON-ready Python objects."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": value.real.tolist(), "imag": value.imag.tolist()}
        return value.tolist()
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, complex):
        return {"real": value.real, "imag": value.imag}
    if isinstance(value, pd.Timestamp):
        return value.isoformat()
    return value


def _names(arg: str, names, n: int, prefix: str) -> tuple[str, ...]:
    if names is None:
        return tuple(f"{prefix}{k + 1}" for k in range(n))
    if isinstance(names, str):
        names = [names]
    names = tuple(str(s).strip() for s in names)
    if len(names) != n:
        raise ValueError(f"{arg} must name {n} channels, got {len(names)}: {list(names)!r}")
    if any(not s for s in names):
        raise ValueError(f"{arg} must not contain empty names, got {list(names)!r}")
    return names


def _units(arg: str, units, n: int) -> tuple[str, ...]:
    if units is None:
        return ("",) * n
    if isinstance(units, str):
        units = [units] * n
    units = tuple("" if s is None else str(s) for s in units)
    if len(units) != n:
        raise ValueError(f"{arg} must give {n} units, got {len(units)}: {list(units)!r}")
    return units


def _frozen(name: str, value, n_rows: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be numeric, got {describe(value)}") from None
    if np.iscomplexobj(arr):
        raise TypeError(f"{name} must be real, got complex values ({describe(arr)}); pass the real part, the "
                        f"magnitude or the two parts as separate channels")
    try:
        arr = np.asarray(arr, dtype=float)  # no copy yet: the caller's array is only read
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be numeric, got {describe(value)}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (n_samples, n_channels), got shape {arr.shape}")
    if n_rows is not None and arr.shape[0] != n_rows:
        raise ValueError(f"y and u must have the same number of samples, got {n_rows} (y) and {arr.shape[0]} (u)")
    if arr.shape[1] == 0:
        raise ValueError(f"{name} must have at least one channel, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise DataError(f"{name} must be finite, got {arr[r, c]!r} at sample {r}, channel {c} "
                        f"({int(bad.sum())} non-finite values); choose a nan_policy when reading the log")
    del bad
    # one copy, into an immutable bytes object, so no view of it can ever be made writeable again
    return np.frombuffer(arr.tobytes(order="C"), dtype=float).reshape(arr.shape)


class IOData:
    """Sampled input/output record of a plant test (the analogue of MATLAB's ``iddata``).

    Parameters
    ----------
    y : array_like, shape (n_samples, n_outputs)
        Measured outputs (1-D means one output).  Copied.
    u : array_like, shape (n_samples, n_inputs)
        Inputs (1-D means one input).  Copied.
    dt : float
        Sample time in seconds, > 0.
    t0 : float, optional
        Time of the first sample in seconds (default 0).
    inputs, outputs : sequence of str, optional
        Channel names, unique across inputs and outputs (default ``u1..``, ``y1..``).
    input_units, output_units : sequence of str, optional
        Units per channel (``""`` when unknown).
    name : str, optional
        Name of the experiment.
    history : sequence of dict, optional
        Preprocessing steps already applied, oldest first; each a JSON-ready dict with at least ``"step"``.
    segments : sequence of (start, stop, t0), optional
        Contiguous pieces of a log with gaps: sample ranges ``[start, stop)`` covering ``0..n_samples`` in order,
        with the time of each piece's first sample.  Default: one segment.
    start_time : str or pandas.Timestamp, optional
        Absolute time of ``t0 = 0`` for timestamped logs (kept for reports and written back to CSV).

    Notes
    -----
    Time runs along rows; arrays returned by :attr:`y` and :attr:`u` are read-only views, and nothing the caller
    passed in is kept.  Every method returns a new object.
    """

    __slots__ = ("_y", "_u", "_dt", "_t0", "_inputs", "_outputs", "_input_units", "_output_units", "_name",
                 "_history", "_segments", "_start_time")

    def __init__(self, y, u, dt, *, t0=0.0, inputs=None, outputs=None, input_units=None, output_units=None,
                 name="", history=(), segments=None, start_time=None):
        y_arr = _frozen("y", y)
        u_arr = _frozen("u", u, n_rows=y_arr.shape[0])
        if y_arr.shape[0] < 1:
            raise DataError("y and u must hold at least one sample, got 0")
        self._y, self._u = y_arr, u_arr
        self._dt = check_positive("dt", dt)
        t0 = float(t0)
        if not np.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        self._t0 = t0
        self._outputs = _names("outputs", outputs, y_arr.shape[1], "y")
        self._inputs = _names("inputs", inputs, u_arr.shape[1], "u")
        allnames = self._inputs + self._outputs
        dup = sorted({s for s in allnames if allnames.count(s) > 1})
        if dup:
            raise ValueError(f"channel names must be unique across inputs and outputs, got duplicates {dup!r}")
        self._input_units = _units("input_units", input_units, u_arr.shape[1])
        self._output_units = _units("output_units", output_units, y_arr.shape[1])
        self._name = str(name)
        self._history = tuple(jsonable(copy.deepcopy(dict(h))) for h in history)
        for h in self._history:
            if "step" not in h:
                raise ValueError(f"history entries must be dicts with a 'step' key, got {describe(h)}")
        n = y_arr.shape[0]
        if segments is None:
            segs = ((0, n, t0),)
        else:
            segs = tuple((int(a), int(b), float(t)) for a, b, t in segments)
            pos = 0
            for a, b, t in segs:
                if a != pos or b <= a:
                    raise ValueError(f"segments must cover samples 0..{n} in order without overlap, got {segs!r}")
                pos = b
            if pos != n:
                raise ValueError(f"segments must end at n_samples = {n}, got {segs!r}")
            if abs(segs[0][2] - t0) > 1e-9 * max(1.0, abs(t0)):
                raise ValueError(f"the first segment must start at t0 = {t0}, got {segs[0][2]}")
        self._segments = segs
        self._start_time = None if start_time is None else pd.Timestamp(start_time)

    # ------------------------------------------------------------------ read-only attributes
    @property
    def y(self) -> np.ndarray:
        """Outputs, read-only view of shape (n_samples, n_outputs)."""
        return self._y.view()

    @property
    def u(self) -> np.ndarray:
        """Inputs, read-only view of shape (n_samples, n_inputs)."""
        return self._u.view()

    @property
    def dt(self) -> float:
        """Sample time [s]."""
        return self._dt

    @property
    def t0(self) -> float:
        """Time of the first sample [s]."""
        return self._t0

    @property
    def inputs(self) -> list[str]:
        return list(self._inputs)

    @property
    def outputs(self) -> list[str]:
        return list(self._outputs)

    @property
    def input_units(self) -> list[str]:
        return list(self._input_units)

    @property
    def output_units(self) -> list[str]:
        return list(self._output_units)

    @property
    def name(self) -> str:
        return self._name

    @property
    def history(self) -> list[dict]:
        """Preprocessing steps applied so far (deep copies; oldest first)."""
        return copy.deepcopy(list(self._history))

    @property
    def segments(self) -> list[tuple[int, int, float]]:
        """Contiguous pieces ``(start, stop, t0)`` of the record (one unless the log had gaps)."""
        return list(self._segments)

    @property
    def start_time(self):
        """Absolute time (pandas Timestamp) of ``t = 0`` for timestamped logs, else None."""
        return self._start_time

    @property
    def n_samples(self) -> int:
        return self._y.shape[0]

    @property
    def n_inputs(self) -> int:
        return self._u.shape[1]

    @property
    def n_outputs(self) -> int:
        return self._y.shape[1]

    @property
    def time(self) -> np.ndarray:
        """Sample times [s], shape (n_samples,), honouring segment start times."""
        t = np.empty(self.n_samples)
        for a, b, t0 in self._segments:
            t[a:b] = t0 + self._dt * np.arange(b - a)
        return t

    # ------------------------------------------------------------------ construction helpers
    def replace(self, *, step: dict | None = None, **changes) -> "IOData":
        """A new :class:`IOData` with *changes* applied and, if given, *step* appended to the history."""
        kw = dict(y=self._y, u=self._u, dt=self._dt, t0=self._t0, inputs=self._inputs, outputs=self._outputs,
                  input_units=self._input_units, output_units=self._output_units, name=self._name,
                  history=self._history, segments=self._segments, start_time=self._start_time)
        unknown = set(changes) - set(kw)
        if unknown:
            raise TypeError(f"replace() got unexpected keyword arguments {sorted(unknown)!r}")
        kw.update(changes)
        if step is not None:
            kw["history"] = tuple(kw["history"]) + (step,)
        if ("y" in changes or "u" in changes) and "segments" not in changes:
            n = np.shape(kw["y"])[0]
            if n != self.n_samples:
                kw["segments"] = None
        return IOData(kw.pop("y"), kw.pop("u"), kw.pop("dt"), **kw)

    @classmethod
    def from_dataframe(cls, df: pd.DataFrame, inputs: Sequence[str], outputs: Sequence[str], *, time=None,
                       dt=None, units: dict | None = None, name: str = "") -> "IOData":
        """Build from a DataFrame.

        Parameters
        ----------
        df : pandas.DataFrame
            One column per signal (numeric).
        inputs, outputs : sequence of str
            Column names of the inputs and outputs.
        time : str, optional
            Column with the time in seconds (numeric) or timestamps; ``dt`` is then its median step and must be
            uniform within 1 % (use :func:`sysid.read_csv` for messy logs: jitter, gaps, resampling).
        dt : float, optional
            Sample time when there is no time column.
        units : dict, optional
            ``{column: unit}`` (default: ``df.attrs["units"]``, which :meth:`to_dataframe` writes).

        Without *time* and *dt*, the ``dt`` that :meth:`to_dataframe` stores in ``df.attrs`` is used (and the index
        as the time), so ``IOData.from_dataframe(d.to_dataframe(), d.inputs, d.outputs)`` gives ``d`` back with its
        units.
        """
        if not isinstance(df, pd.DataFrame):
            raise TypeError(f"df must be a pandas DataFrame, got {type(df).__name__}")
        inputs = [inputs] if isinstance(inputs, str) else list(inputs)
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        if not inputs:
            raise ValueError("inputs must name at least one column, got []")
        if not outputs:
            raise ValueError("outputs must name at least one column, got []")
        both = sorted(set(inputs) & set(outputs))
        if both:
            raise ValueError(f"a column cannot be both input and output, got {both!r} in inputs and outputs")
        for arg, cols in (("inputs", inputs), ("outputs", outputs), ("time", [] if time is None else [time])):
            missing = [c for c in cols if c not in df.columns]
            if missing:
                raise DataError(f"{arg}: unknown column(s) {missing!r}; the table has {list(map(str, df.columns))!r}")
        t0 = 0.0
        if time is None and dt is None and df.attrs.get("dt") is not None:
            dt = float(df.attrs["dt"])
            if len(df.index) and pd.api.types.is_numeric_dtype(df.index):
                t0 = float(df.index[0])
        if (time is None) == (dt is None):
            raise ValueError("give exactly one of time (a column) and dt (seconds), got "
                             f"time={time!r}, dt={dt!r}")
        units = {**dict(df.attrs.get("units") or {}), **dict(units or {})}
        start_time = None
        if time is not None:
            col = df[time]
            if pd.api.types.is_numeric_dtype(col):
                t = col.to_numpy(dtype=float)
            else:
                ts = pd.to_datetime(col)
                start_time = ts.iloc[0]
                t = (ts - start_time).dt.total_seconds().to_numpy()
            steps = np.diff(t)
            if len(steps) == 0:
                raise DataError(f"time column {time!r} holds a single sample; cannot infer dt")
            dt = float(np.median(steps))
            if dt <= 0 or np.any(steps <= 0):
                raise DataError(f"time column {time!r} must increase strictly, found a step of {steps.min()!r}")
            if np.max(np.abs(steps - dt)) > 0.01 * dt:
                raise DataError(f"time column {time!r} is not uniformly sampled (steps from {steps.min()} to "
                                f"{steps.max()}); use sysid.read_csv(..., resample=...)")
            t0 = float(t[0]) if start_time is None else 0.0

        def block(cols):
            cplx = [c for c in cols if pd.api.types.is_complex_dtype(df[c])]
            if cplx:
                raise TypeError(f"columns {cplx!r} must be real, got complex values; pass the real part, the "
                                f"magnitude or the two parts as separate columns")
            vals = df[cols].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
            return vals

        return cls(block(outputs), block(inputs), dt, t0=t0, inputs=inputs, outputs=outputs,
                   input_units=[units.get(c, "") for c in inputs], output_units=[units.get(c, "") for c in outputs],
                   name=name, start_time=start_time)

    def to_dataframe(self, *, units_in_names: bool = False) -> pd.DataFrame:
        """Time-indexed DataFrame, inputs then outputs; units in ``df.attrs["units"]`` (or ``name [unit]``)."""
        cols = {}
        units = {}
        for arr, names, us in ((self._u, self._inputs, self._input_units), (self._y, self._outputs,
                                                                            self._output_units)):
            for k, (nm, un) in enumerate(zip(names, us)):
                key = f"{nm} [{un}]" if (units_in_names and un) else nm
                cols[key] = arr[:, k].copy()
                units[nm] = un
        df = pd.DataFrame(cols, index=pd.Index(self.time, name="time [s]" if units_in_names else "time"))
        df.attrs["units"] = units
        df.attrs["dt"] = self._dt
        df.attrs["history"] = self.history
        return df

    # ------------------------------------------------------------------ selection and splitting
    def __len__(self) -> int:
        return self.n_samples

    def __getitem__(self, key) -> "IOData":
        """Slice by sample range: ``data[100:500]`` (step 1 only; use :func:`sysid.decimate` to down-sample)."""
        if not isinstance(key, slice):
            raise TypeError(f"IOData indices must be sample slices like data[100:500], got {describe(key)}")
        start, stop, step = key.indices(self.n_samples)
        if step != 1:
            raise ValueError(f"slice step must be 1 (use sysid.decimate to down-sample), got {step}")
        if stop <= start:
            raise ValueError(f"slice [{key.start}:{key.stop}] selects no samples of {self.n_samples}")
        return self._take(start, stop)

    def _take(self, start: int, stop: int) -> "IOData":
        segs = []
        for a, b, t0 in self._segments:
            lo, hi = max(a, start), min(b, stop)
            if hi > lo:
                segs.append((lo - start, hi - start, t0 + (lo - a) * self._dt))
        return self.replace(y=self._y[start:stop], u=self._u[start:stop], t0=segs[0][2], segments=segs)

    def time_slice(self, t_start=None, t_stop=None) -> "IOData":
        """Samples with ``t_start <= t < t_stop`` (seconds, same clock as :attr:`time`)."""
        t = self.time
        lo = 0 if t_start is None else int(np.searchsorted(t, float(t_start) - 1e-9 * self._dt, side="left"))
        hi = self.n_samples if t_stop is None else int(np.searchsorted(t, float(t_stop) - 1e-9 * self._dt,
                                                                       side="left"))
        if hi <= lo:
            raise ValueError(f"time range [{t_start}, {t_stop}) holds no samples; the record covers "
                             f"{t[0]}..{t[-1]} s")
        return self._take(lo, hi)

    def select(self, inputs=None, outputs=None) -> "IOData":
        """Keep the named (or indexed) channels, in the order given."""
        def pick(arg, sel, names):
            if sel is None:
                return list(range(len(names)))
            sel = [sel] if isinstance(sel, (str, int, np.integer)) else list(sel)
            idx = []
            for s in sel:
                if isinstance(s, (int, np.integer)):
                    if not 0 <= s < len(names):
                        raise ValueError(f"{arg}: index {s} out of range for {len(names)} channels")
                    idx.append(int(s))
                elif s in names:
                    idx.append(names.index(s))
                else:
                    raise ValueError(f"{arg}: unknown channel {s!r}; the data have {list(names)!r}")
            if not idx:
                raise ValueError(f"{arg} must select at least one channel, got []")
            return idx

        ii = pick("inputs", inputs, self._inputs)
        oo = pick("outputs", outputs, self._outputs)
        return self.replace(y=self._y[:, oo], u=self._u[:, ii], inputs=[self._inputs[k] for k in ii],
                            outputs=[self._outputs[k] for k in oo],
                            input_units=[self._input_units[k] for k in ii],
                            output_units=[self._output_units[k] for k in oo])

    def split(self, fraction: float = 0.5) -> tuple["IOData", "IOData"]:
        """(estimation, validation): the first *fraction* of the samples and the rest."""
        f = float(fraction)
        if not 0 < f < 1:
            raise ValueError(f"fraction must lie strictly between 0 and 1, got {fraction!r}")
        k = int(round(f * self.n_samples))
        if k < 1 or k >= self.n_samples:
            raise ValueError(f"fraction {fraction!r} of {self.n_samples} samples leaves one part empty")
        return self._take(0, k), self._take(k, self.n_samples)

    def split_segments(self, min_samples: int = 1) -> list["IOData"]:
        """The contiguous pieces as separate experiments (a list), dropping pieces shorter than *min_samples*."""
        out = [self._take(a, b) for a, b, _ in self._segments if b - a >= min_samples]
        if not out:
            raise DataError(f"no segment has at least {min_samples} samples (lengths "
                            f"{[b - a for a, b, _ in self._segments]})")
        return out

    # ------------------------------------------------------------------ display
    def summary(self) -> str:
        """Multi-line description in the spirit of MATLAB's ``iddata`` display."""
        lines = [f"Time-domain data set{(' ' + repr(self._name)) if self._name else ''} with {self.n_samples} "
                 f"samples, dt = {self._dt:g} s" + (f", starting {self._start_time}" if self._start_time is not None
                                                   else "")]
        if len(self._segments) > 1:
            lines.append(f"{len(self._segments)} segments of {[b - a for a, b, _ in self._segments]} samples")
        w = max(len(s) for s in self._inputs + self._outputs)
        lines.append("Outputs" + " " * max(1, w - 3) + "Unit")
        for nm, un in zip(self._outputs, self._output_units):
            lines.append(f"  {nm:<{w}}  {un}")
        lines.append("Inputs" + " " * max(1, w - 2) + "Unit")
        for nm, un in zip(self._inputs, self._input_units):
            lines.append(f"  {nm:<{w}}  {un}")
        if self._history:
            lines.append("History: " + " -> ".join(h["step"] for h in self._history))
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"<IOData {self._name!r}: {self.n_samples} samples, dt={self._dt:g} s, " \
               f"inputs={list(self._inputs)}, outputs={list(self._outputs)}, {len(self._history)} steps>"

    def __str__(self) -> str:
        return self.summary()

    def __eq__(self, other) -> bool:
        if not isinstance(other, IOData):
            return NotImplemented
        return (self._dt == other._dt and self._t0 == other._t0 and self._inputs == other._inputs
                and self._outputs == other._outputs and self._input_units == other._input_units
                and self._output_units == other._output_units and self._segments == other._segments
                and np.array_equal(self._y, other._y) and np.array_equal(self._u, other._u)
                and json.dumps(self._history, sort_keys=True) == json.dumps(other._history, sort_keys=True))

    __hash__ = None  # mutable-looking equality; not hashable

    def __reduce__(self):
        return (_rebuild, (self._y, self._u, self._dt, dict(
            t0=self._t0, inputs=self._inputs, outputs=self._outputs, input_units=self._input_units,
            output_units=self._output_units, name=self._name, history=self._history, segments=self._segments,
            start_time=self._start_time)))

    def plot(self, ax=None):
        """Plot outputs and inputs against time (one axis per channel when *ax* is None); returns the axes."""
        import matplotlib.pyplot as plt

        n = self.n_outputs + self.n_inputs
        if ax is None:
            _, axes = plt.subplots(n, 1, sharex=True, figsize=(8, 1.8 * n), squeeze=False)
            axes = list(axes[:, 0])
        else:
            axes = list(np.atleast_1d(ax))
            if len(axes) != n:
                raise ValueError(f"ax must hold {n} axes (one per channel), got {len(axes)}")
        t = self.time
        series = [(self._y[:, k], nm, un) for k, (nm, un) in enumerate(zip(self._outputs, self._output_units))]
        series += [(self._u[:, k], nm, un) for k, (nm, un) in enumerate(zip(self._inputs, self._input_units))]
        for a, (v, nm, un) in zip(axes, series):
            a.plot(t, v, lw=0.8)
            a.set_ylabel(f"{nm} [{un}]" if un else nm)
        axes[-1].set_xlabel("time [s]")
        return axes


def _rebuild(y, u, dt, kw):
    return IOData(y, u, dt, **kw)


def as_experiments(data, *, name: str = "data", like: IOData | None = None) -> list[IOData]:
    """Normalise one :class:`IOData` or a list of them to a list of experiments with equal channels and ``dt``.

    Segments of a log with gaps become separate experiments.  With *like* (e.g. the estimation data when *data* are
    validation data) every experiment must also have the channels and ``dt`` of *like*.
    """
    if isinstance(data, IOData):
        items = [data]
    elif isinstance(data, (list, tuple)):
        items = list(data)
        if not items:
            raise ValueError(f"{name} must hold at least one experiment, got an empty list")
    else:
        raise TypeError(f"{name} must be an IOData or a list of IOData, got {type(data).__name__}")
    out: list[IOData] = []
    for k, d in enumerate(items):
        if not isinstance(d, IOData):
            raise TypeError(f"{name}[{k}] must be an IOData, got {type(d).__name__}")
        ref, where = (items[0], f"{name}[0]") if like is None else (like, "the estimation data")
        if d.inputs != ref.inputs or d.outputs != ref.outputs:
            raise ValueError(f"{name}[{k}] has channels {d.inputs} -> {d.outputs}, expected {ref.inputs} -> "
                             f"{ref.outputs} as in {where}")
        if abs(d.dt - ref.dt) > 1e-9 * ref.dt:
            raise ValueError(f"{name}[{k}] has dt = {d.dt} s, expected {ref.dt} s as in {where}")
        out.extend(d.split_segments() if len(d.segments) > 1 else [d])
    return out


def history_scaling(history: Iterable[dict], n_inputs: int, n_outputs: int):
    """Cumulative affine map from physical to preprocessed signals recorded in *history*.

    Returns ``(L, R, y_offset, u_offset)`` such that the preprocessed signals are
    ``ys = L (y - y_offset)`` and ``us = R^-1 (u - u_offset)`` (eq. 18 convention), with filters and shifts
    (which commute with a constant linear map) ignored.  A model ``Gs`` fitted to the preprocessed data maps
    physical deviations by ``G = L^-1 Gs R^-1``.
    """
    L = np.eye(n_outputs)
    Rinv = np.eye(n_inputs)
    yoff = np.zeros(n_outputs)
    uoff = np.zeros(n_inputs)
    for h in history:
        step = h.get("step")
        if step in ("remove_means", "detrend") and h.get("kind", "constant") == "constant":
            # ys = L (y - yoff) - m  =>  yoff' = yoff + L^-1 m
            yoff = yoff + np.linalg.solve(L, np.asarray(h["y_offset"], float))
            uoff = uoff + np.linalg.solve(Rinv, np.asarray(h["u_offset"], float))
        elif step == "scale":
            Lk = np.asarray(h["output_scale"], float)
            Rk = np.asarray(h["input_scale"], float)
            L = Lk @ L
            Rinv = np.linalg.solve(Rk, Rinv)
    return L, np.linalg.inv(Rinv), yoff, uoff
