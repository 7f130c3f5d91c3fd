"""Model files: :func:`save_model` and :func:`load_model` (format ``sysid.model/1``).

A model file is one JSON document that carries a linear model together with what a later step needs to use it
correctly: signal names and units, the preprocessing history of the data it was fitted on, the scaling that was
undone, and the delays that were removed from the data by a shift (they are not inside ``A, B, C, D``).

The model stored maps the data's **own (physical) input units to its output units** (the convention of the paper's
eq. (19); ``docs/method.md`` §1, convention B).  An estimator fits ``Gs`` on scaled data ``ys = L (y - y0)``,
``us = R^-1 (u - u0)`` (eq. (18) convention, recorded in the history by ``sysid.scale``); the file then holds
``G = L^-1 Gs R^-1`` (:func:`sysid._data.history_scaling`), and ``L``, ``R`` so that ``Gs = L G R`` can be
recovered (:func:`load_model` with ``scaled=True``).  Mean removal, filters and shifts do not change ``G``.

Keys of the document (all present; arrays as nested lists, row-major):

``format``         ``"sysid.model/1"``
``kind``           ``"ss"`` or ``"tf"`` (a transfer function also stores ``num``/``den``, and loads as one)
``dt``             sample time [s]; ``0`` for a continuous-time model
``A, B, C, D``     physical-unit state-space matrices; ``n_states`` gives the order (so that 0 states round-trip)
``inputs``, ``outputs``, ``input_units``, ``output_units``
``history``        the preprocessing steps of the fitted data, oldest first, as recorded by :class:`sysid.IOData`
``scaling``        ``{"output_scale": L, "input_scale": R, "y_offset": y0, "u_offset": u0}``
``io_delay``       ``(n_outputs, n_inputs)`` dead times [s] applied to the data as a shift before fitting, and so
                   *not* inside the matrices (total delay of ``G_ij`` = its own dynamics + ``io_delay[i][j]``)
``io_delay_samples`` the same in samples for a sampled model (``null`` for continuous time)
``internal_delay_samples`` (optional) dead times the estimator built into ``A, B, C, D`` as shift-register
                   states, in samples, for information (they are part of the model)
``name``, ``meta`` free text (any characters; :func:`load_model` turns it into a valid python-control system
                   name) and a JSON object (e.g. fit figures, ``meta.reduction`` of a reduced model)
``created_by``     ``"sysid <version>"``

This mirrors what MATLAB keeps in an ``idss`` object (``InputName``, ``InputUnit``, ``IODelay``, ``Ts``) and what
python-control keeps in an LTI object (``dt``, signal labels), written in a language-neutral file.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import control
import numpy as np

from ._data import history_scaling, jsonable
from ._errors import DataError
from ._lti import as_statespace, freqresp, is_discrete, signal_name, system_name
from ._util import describe

__all__ = ["save_model", "load_model", "add_io_delay"]

FORMAT = "sysid.model/1"
_REQUIRED = ("format", "dt", "A", "B", "C", "D", "inputs", "outputs", "input_units", "output_units", "history")


# ---------------------------------------------------------------------------------------------- helpers
def _model_of(obj):
    """(model, info) from a python-control model or an estimation result exposing ``.model``."""
    if isinstance(obj, (control.StateSpace, control.TransferFunction)):
        return obj, None
    model = getattr(obj, "model", None)
    if isinstance(model, (control.StateSpace, control.TransferFunction)):
        return model, obj
    raise TypeError("result_or_model must be a python-control StateSpace/TransferFunction or an estimation result "
                    f"with a .model attribute, got {type(obj).__name__}")


def _dt_of(model) -> float:
    if not is_discrete(model):
        return 0.0
    if model.dt is True:
        raise ValueError("model has an unspecified sample time (dt=True); give it a numeric dt before saving")
    return float(model.dt)


def _str_list(arg: str, value, n: int) -> list[str]:
    if value is None:
        return [""] * n
    if isinstance(value, str):
        value = [value] * n
    value = ["" if v is None else str(v) for v in value]
    if len(value) != n:
        raise ValueError(f"{arg} must give {n} entries, got {len(value)}: {value!r}")
    return value


def _delay_matrix(arg: str, value, n_y: int, n_u: int) -> np.ndarray:
    """Broadcast a delay spec (scalar, per-input vector, or (n_y, n_u) matrix) to an (n_y, n_u) float matrix."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{arg} must be numeric (seconds), got {describe(value)}") from None
    if arr.ndim == 0:
        arr = np.full((n_y, n_u), float(arr))
    elif arr.ndim == 1 and arr.shape[0] == n_u:
        arr = np.tile(arr, (n_y, 1))
    elif arr.shape != (n_y, n_u):
        raise ValueError(f"{arg} must be a scalar, a vector of {n_u} (one per input) or an ({n_y}, {n_u}) "
                         f"matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{arg} must hold finite delays >= 0, got {arr.tolist()!r}")
    return arr


def _history_delays(history: list[dict], inputs: list[str], outputs: list[str], dt: float | None) -> np.ndarray:
    """Dead times [s] removed from the data by ``shift`` steps of the history, as an (n_y, n_u) matrix.

    A shift advances an output by ``d`` samples (``y_i(t) -> y_i(t + d)``) or delays an input; both remove ``d``
    samples of dead time from every transfer to that output or from that input.  Accepted step layouts
    (``"step": "shift"``): ``"delays_samples"`` with ``"dt"`` (as written by :func:`sysid.shift`), ``"io_delays"``
    (an (n_y, n_u) matrix), ``"output_delays"`` / ``"input_delays"``
    (per-channel vectors or ``{name: d}``), or ``"delays"`` (a per-output vector / mapping).  Values are in samples
    unless the step says ``"unit": "s"``; the step's own ``"dt"`` (else the model's) converts them to seconds.
    """
    n_y, n_u = len(outputs), len(inputs)
    total = np.zeros((n_y, n_u))

    def vec(v, names, what):
        if isinstance(v, dict):
            out = np.zeros(len(names))
            for key, d in v.items():
                if key not in names:
                    raise DataError(f"history shift step names unknown {what} channel {key!r}; the model has "
                                    f"{names!r}")
                out[names.index(key)] = float(d)
            return out
        arr = np.array(v, dtype=float).reshape(-1)
        if arr.size == 1:
            arr = np.full(len(names), float(arr[0]))
        if arr.size != len(names):
            raise DataError(f"history shift step gives {arr.size} {what} delays, the model has {len(names)} "
                            f"{what}s")
        return arr

    for h in history:
        if h.get("step") != "shift":
            continue
        step_dt = h.get("dt", dt)
        unit = h.get("unit", "samples")
        if unit in ("s", "seconds"):
            factor = 1.0
        else:
            if step_dt is None or step_dt == 0:
                raise DataError("a shift step in samples cannot be converted to seconds without a sample time")
            factor = float(step_dt)
        if "delays_samples" in h:  # sysid.shift: d_ij = output_advance_i + input_delay_j, in samples
            m = np.array(h["delays_samples"], dtype=float)
            if m.shape != (n_y, n_u):
                raise DataError(f"history shift step has delays_samples of shape {m.shape}, expected {(n_y, n_u)}")
            if not step_dt:
                raise DataError("a shift step in samples cannot be converted to seconds without a sample time")
            total += float(step_dt) * m
            continue
        if "io_delays" in h:
            m = np.array(h["io_delays"], dtype=float)
            if m.shape != (n_y, n_u):
                raise DataError(f"history shift step has io_delays of shape {m.shape}, expected {(n_y, n_u)}")
            total += factor * m
        if "output_delays" in h:
            total += factor * vec(h["output_delays"], outputs, "output")[:, None]
        if "input_delays" in h:
            total += factor * vec(h["input_delays"], inputs, "input")[None, :]
        if "delays" in h and not any(k in h for k in ("io_delays", "output_delays", "input_delays")):
            d = h["delays"]
            arr = None if isinstance(d, dict) else np.array(d, dtype=float)
            if arr is not None and arr.shape == (n_y, n_u):
                total += factor * arr
            else:
                total += factor * vec(d, outputs, "output")[:, None]
    return total


def _auto_meta(result, meta):
    """The caller's *meta*, completed (never overridden) with what an estimation result reports about itself."""
    from ._freqfit import ReductionResult

    out = {}
    if result is not None:
        out["estimator"] = type(result).__name__
        for key in ("fit_percent", "n_poles", "n_params", "poles"):
            val = getattr(result, key, None)
            if val is not None and not callable(val):
                out[key] = val
        if isinstance(result, ReductionResult):
            out["reduction"] = result.to_dict()
    out.update(meta or {})
    return _json_meta(out)


def _json_meta(value, where: str = "meta"):
    """*value* as plain JSON (dicts with string keys, lists, str, int, float, bool, None): numpy values converted,
    non-finite numbers stored as null; anything else is refused (a model file never holds a Python repr)."""
    if isinstance(value, dict):
        return {str(k): _json_meta(v, f"{where}[{k!r}]") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_meta(v, f"{where}[{k}]") for k, v in enumerate(value)]
    value = jsonable(value)
    if isinstance(value, (dict, list)):
        return _json_meta(value, where)
    if value is None or isinstance(value, (str, bool, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    raise TypeError(f"{where} must be JSON data (dict, list, str, number, bool or None), got "
                    f"{type(value).__name__}")


def _scaling_override(scaling, n_y: int, n_u: int, defaults):
    """``(L, R, y0, u0)`` from a *scaling* dict (keys as in the file's ``scaling``), missing keys from *defaults*."""
    L, R, y0, u0 = defaults
    if scaling is None:
        return L, R, y0, u0
    if not isinstance(scaling, dict):
        raise TypeError(f"scaling must be a dict with output_scale, input_scale, y_offset, u_offset, got "
                        f"{describe(scaling)}")
    unknown = set(scaling) - {"output_scale", "input_scale", "y_offset", "u_offset", "convention"}
    if unknown:
        raise ValueError(f"scaling has unknown keys {sorted(unknown)!r}; expected output_scale, input_scale, "
                         f"y_offset, u_offset")
    out = []
    for key, default, shape in (("output_scale", L, (n_y, n_y)), ("input_scale", R, (n_u, n_u)),
                                ("y_offset", y0, (n_y,)), ("u_offset", u0, (n_u,))):
        v = scaling.get(key)
        if v is None:
            out.append(default)
            continue
        arr = np.array(v, dtype=float)
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"scaling[{key!r}] must be a finite array of shape {shape}, got {describe(v)}")
        out.append(arr)
    for key, m in (("output_scale", out[0]), ("input_scale", out[1])):
        if abs(np.linalg.det(m)) == 0:
            raise ValueError(f"scaling[{key!r}] must be invertible")
    return tuple(out)


def _physical_units(given, from_result, history: list[dict], kind: str):
    """Units of the physical channels: *given* if any; else those recorded by the first ``scale`` step (the
    units before scaling, keys ``input_units``/``output_units``); else the result's own units when no scaling
    happened; else unknown (``""``), because the result's units are then those of the scaled signals."""
    if given is not None:
        return given
    scales = [h for h in history if h.get("step") == "scale"]
    if not scales:
        return from_result
    recorded = scales[0].get(f"{kind}_units")
    if recorded is not None:
        return recorded
    return None


def _finite_matrix(doc: dict, key: str, shape: tuple[int, int], path) -> np.ndarray:
    raw = doc[key]
    try:
        arr = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{path}: {key} must be a numeric matrix, got {describe(raw)}") from None
    if arr.size == 0:
        arr = arr.reshape(shape) if arr.size == shape[0] * shape[1] else arr
    if arr.shape != shape:
        raise DataError(f"{path}: {key} has shape {arr.shape}, expected {shape} from n_states, inputs and outputs")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(b) for b in np.argwhere(~np.isfinite(arr))[0])
        raise DataError(f"{path}: {key} must be finite, got {arr[bad]!r} at index {bad}")
    return arr


def add_io_delay(model, delay_samples) -> control.StateSpace:
    """Append integer input-output delays ``z^-d_ij`` to a sampled model, exactly, as extra states.

    Parameters
    ----------
    model : control.StateSpace or control.TransferFunction
        Sampled model (``dt > 0``).
    delay_samples : int or array_like of int, shape (n_outputs, n_inputs) or (n_inputs,)
        Delay of each transfer ``G_ij`` in samples (MATLAB's ``IODelay``).

    Returns
    -------
    control.StateSpace
        ``G_ij(z) z^-d_ij`` with the signal names of *model*.  When the delays are the same for every output
        (input delays) the states of *model* are shared; otherwise each output gets its own copy of the
        dynamics (order ``n_outputs * n + sum of delays``).
    """
    if not is_discrete(model):
        raise ValueError("add_io_delay needs a sampled model (dt > 0); discretise first, or use a Pade "
                         "approximation (control.pade) for a continuous model")
    ss = as_statespace(model)
    n_y, n_u = ss.noutputs, ss.ninputs
    d = _delay_matrix("delay_samples", delay_samples, n_y, n_u)
    if not np.allclose(d, np.round(d)):
        raise ValueError(f"delay_samples must be whole numbers of samples, got {d.tolist()!r}")
    d = np.round(d).astype(int)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    if not d.any():
        return ss
    rows = [list(range(n_y))] if np.all(d == d[0]) else [[i] for i in range(n_y)]
    blocks = []
    for out_idx in rows:
        dj = d[out_idx[0]]
        # delay line per input: shift register of length dj[j]; state order [x; line_1; ...; line_nu]
        n = A.shape[0]
        n_line = int(dj.sum())
        nt = n + n_line
        At = np.zeros((nt, nt))
        Bt = np.zeros((nt, n_u))
        At[:n, :n] = A
        Dsel = np.zeros((n_u, n_u))  # direct part of the delayed input (d_j = 0)
        pos = n
        sel = np.zeros((n_u, nt))
        for j in range(n_u):
            if dj[j] == 0:
                Dsel[j, j] = 1.0
                continue
            # line states s_1 .. s_d with s_1(t+1) = u_j(t), s_k(t+1) = s_{k-1}(t): s_d(t) = u_j(t - d)
            Bt[pos, j] = 1.0
            for k in range(1, dj[j]):
                At[pos + k, pos + k - 1] = 1.0
            sel[j, pos + dj[j] - 1] = 1.0
            pos += dj[j]
        # delayed input vector ud = sel x + Dsel u drives the original dynamics
        At[:n, :] += B @ sel
        Bt[:n, :] += B @ Dsel
        Ct = np.zeros((len(out_idx), nt))
        Ct[:, :n] = C[out_idx]
        Ct += D[out_idx] @ sel
        Dt = D[out_idx] @ Dsel
        blocks.append((At, Bt, Ct, Dt))
    if len(blocks) == 1:
        At, Bt, Ct, Dt = blocks[0]
    else:
        import scipy.linalg

        At = scipy.linalg.block_diag(*[b[0] for b in blocks])
        Bt = np.vstack([b[1] for b in blocks])
        Ct = scipy.linalg.block_diag(*[b[2] for b in blocks])
        Dt = np.vstack([b[3] for b in blocks])
    return control.ss(At, Bt, Ct, Dt, ss.dt, inputs=list(ss.input_labels), outputs=list(ss.output_labels),
                      name=ss.name)


# ---------------------------------------------------------------------------------------------- save
def save_model(path, result_or_model, *, history=None, input_units=None, output_units=None, io_delay=None,
               name=None, meta=None, physical: bool = False, scaling=None, force: bool = True) -> Path:
    """Write a model file (JSON, format ``sysid.model/1``) atomically.

    Parameters
    ----------
    path : str or Path
        Output file; written whole or not at all (a temporary file renamed on success).
    result_or_model : estimation result or control.StateSpace or control.TransferFunction
        An estimation result (anything with ``.model`` plus ``.history``, ``.input_units``, ``.output_units``,
        e.g. from :func:`sysid.estimate_obf`, or a :class:`sysid.ReductionResult`, whose dead times ``io_delay``
        are stored and whose fit figures go to ``meta.reduction``) or a bare python-control model, sampled or
        continuous.
        The model is taken to act on the signals of the data it was fitted on, i.e. *after* the preprocessing in
        its history; the scaling recorded there is undone, so the file maps physical input units to physical
        output units: ``G = L^-1 Gs R^-1`` (eq. (18) convention).
    history : list of dict, optional
        Preprocessing history of the data a *bare* model acts on (``IOData.history``); default: none (the model
        is already in physical units).  For a result it is taken from ``result.history``.
    input_units, output_units : sequence of str, optional
        Units of the physical channels.  Default for a result: the units recorded by the history's first
        ``scale`` step (units before scaling), else the result's own units if the data were not scaled, else
        unknown (``""``): the units of scaled signals are not physical units.
    io_delay : float or array_like, optional
        Dead times [s] (scalar, per input, or (n_outputs, n_inputs)) that are *not* inside the model.  Default: the
        delays applied to the data by ``shift`` steps of the history (plus ``result.io_delay`` if the result has
        one).  Given explicitly, it replaces that default.
    name : str, optional
        Model name, free text (default: the python-control name, unless it is a generic ``sys[N]``).
    meta : dict, optional
        Extra information (fit figures, data file, ...), stored under ``"meta"`` as a JSON object: numpy values
        are converted, non-finite numbers stored as null; other objects raise TypeError.
    physical : bool, default False
        The model already maps physical units (e.g. a reduced model of one loaded with :func:`load_model`): the
        history is recorded, with its scaling so that ``load_model(scaled=True)`` still returns ``L G R``, but
        nothing is undone.
    scaling : dict, optional
        ``{"output_scale": L, "input_scale": R, "y_offset": y0, "u_offset": u0}`` (any subset; e.g. the values
        :func:`load_model` reports with ``info=True``) in place of what the history records: the operating point
        and scaling of the signals the model acts on.
    force : bool, default True
        Overwrite an existing file (``False``: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path
        The file written.

    Notes
    -----
    The transfer-function structure (``num``/``den``) is kept when the model is a ``TransferFunction`` and the
    recorded scaling is diagonal (then ``G_ij = Gs_ij / (L_ii R_jj)``); otherwise only the state space is stored.

    References
    ----------
    Paper eq. (18) (scaling) and eq. (19) (the model in physical units); ``docs/method.md`` §1.
    """
    from . import __version__
    from ._util import atomic_path

    model, result = _model_of(result_or_model)
    if result is not None:
        if history is not None:
            raise TypeError("history is taken from the estimation result; pass it only with a bare model")
        history = list(getattr(result, "history", None) or [])
    history = [] if history is None else list(history)
    for k, h in enumerate(history):
        if not isinstance(h, dict) or "step" not in h:
            raise TypeError(f"history[{k}] must be a dict with a 'step' key, got {describe(h)}")
    if result is not None:
        input_units = _physical_units(input_units, getattr(result, "input_units", None), history, "input")
        output_units = _physical_units(output_units, getattr(result, "output_units", None), history, "output")
    if meta is not None and not isinstance(meta, dict):
        raise TypeError(f"meta must be a dict, got {type(meta).__name__}")
    meta = _auto_meta(result, meta)

    dt = _dt_of(model)
    ss = as_statespace(model)
    n_y, n_u = ss.noutputs, ss.ninputs
    inputs, outputs = list(ss.input_labels), list(ss.output_labels)
    A, B, C, D = (np.asarray(m, dtype=float).reshape(s) for m, s in
                  ((ss.A, (ss.nstates, ss.nstates)), (ss.B, (ss.nstates, n_u)), (ss.C, (n_y, ss.nstates)),
                   (ss.D, (n_y, n_u))))
    for key, m in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(m)):
            raise ValueError(f"model matrix {key} must be finite, got non-finite entries")

    L, R, y0, u0 = _scaling_override(scaling, n_y, n_u, history_scaling(history, n_u, n_y))
    Linv = np.linalg.inv(L)
    Rinv = np.linalg.inv(R)
    if not isinstance(physical, (bool, np.bool_)):
        raise TypeError(f"physical must be True or False, got {describe(physical)}")
    Bp, Cp, Dp = (B, C, D) if physical else (B @ Rinv, Linv @ C, Linv @ D @ Rinv)

    if io_delay is None:
        delay = _history_delays(history, inputs, outputs, dt if dt > 0 else None)
        extra = getattr(result, "io_delay", None) if result is not None else None
        if extra is not None:
            delay = delay + _delay_matrix("result.io_delay", extra, n_y, n_u)
    else:
        delay = _delay_matrix("io_delay", io_delay, n_y, n_u)
    delay_samples = None
    if dt > 0:
        ds = delay / dt
        if not np.allclose(ds, np.round(ds), atol=1e-6):
            raise ValueError(f"io_delay must be whole multiples of dt = {dt} s for a sampled model, got "
                             f"{delay.tolist()!r} s")
        delay_samples = np.round(ds).astype(int)

    doc: dict[str, Any] = {
        "format": FORMAT,
        "kind": "ss",
        "name": str(name) if name is not None else (system_name(ss.name) or ""),
        "dt": dt,
        "n_states": int(A.shape[0]),
        "A": A, "B": Bp, "C": Cp, "D": Dp,
        "inputs": inputs, "outputs": outputs,
        "input_units": _str_list("input_units", input_units, n_u),
        "output_units": _str_list("output_units", output_units, n_y),
        "history": history,
        "scaling": {"output_scale": L, "input_scale": R, "y_offset": y0, "u_offset": u0,
                    "convention": "ys = L (y - y_offset), us = R^-1 (u - u_offset); scaled model Gs = L G R"},
        "io_delay": delay,
        "io_delay_samples": delay_samples,
        "delay_note": "io_delay: dead times removed from the data by a shift before fitting; not inside A, B, C, D",
        "meta": meta,
        "created_by": f"sysid {__version__}",
    }
    internal = getattr(result, "delays", None) if result is not None else None
    if internal is not None and np.size(internal) == n_y * n_u:
        # dead times the estimator built into the model (shift-register states): part of A, B, C, D already
        doc["internal_delay_samples"] = np.asarray(internal, dtype=float).reshape(n_y, n_u)
    if isinstance(model, control.TransferFunction):
        diag = np.allclose(L, np.diag(np.diag(L))) and np.allclose(R, np.diag(np.diag(R)))
        if diag:
            lr = np.ones((n_y, n_u)) if physical else np.outer(1.0 / np.diag(L), 1.0 / np.diag(R))
            num = [[(np.asarray(model.num[i][j], float) * lr[i, j]).tolist() for j in range(n_u)]
                   for i in range(n_y)]
            den = [[np.asarray(model.den[i][j], float).tolist() for j in range(n_u)] for i in range(n_y)]
            if all(np.all(np.isfinite(c)) for row in num + den for c in row):
                doc["kind"] = "tf"
                doc["num"], doc["den"] = num, den
    text = json.dumps(jsonable(doc), indent=1, allow_nan=False)
    with atomic_path(path, force=force) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
    return Path(path)


# ---------------------------------------------------------------------------------------------- load
def _read_doc(path) -> dict:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not a JSON model file (not UTF-8 text: byte at offset {exc.start} cannot be "
                        f"decoded)") from None
    try:
        doc = json.loads(text, parse_constant=lambda c: float(c))
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not a JSON model file ({exc.msg} at line {exc.lineno}, column {exc.colno})") \
            from None
    except RecursionError:
        raise DataError(f"{path}: not a model file (its JSON is nested too deeply to be read)") from None
    if not isinstance(doc, dict):
        raise DataError(f"{path}: a model file must hold a JSON object, got {type(doc).__name__}")
    fmt = doc.get("format")
    if fmt is None:
        raise DataError(f"{path}: missing key 'format'; expected {FORMAT!r}")
    if not isinstance(fmt, str) or not fmt.startswith("sysid.model/"):
        raise DataError(f"{path}: format must be {FORMAT!r}, got {fmt!r}")
    if fmt != FORMAT:
        raise DataError(f"{path}: unsupported model file version {fmt!r}; this sysid reads {FORMAT!r}")
    missing = [k for k in _REQUIRED if k not in doc]
    if missing:
        raise DataError(f"{path}: missing key(s) {missing!r} in a {FORMAT} file")
    return doc


def _names_from(doc: dict, key: str, path) -> list[str]:
    v = doc[key]
    if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
        raise DataError(f"{path}: {key} must be a list of strings, got {describe(v)}")
    return v


def _parse(path) -> dict:
    """Read and validate a model file; returns a dict of numpy arrays and metadata."""
    doc = _read_doc(path)
    inputs = [signal_name(v) for v in _names_from(doc, "inputs", path)]
    outputs = [signal_name(v) for v in _names_from(doc, "outputs", path)]
    n_u, n_y = len(inputs), len(outputs)
    if n_u == 0 or n_y == 0:
        raise DataError(f"{path}: a model needs at least one input and one output, got {n_u} and {n_y}")
    if len(set(inputs + outputs)) != n_u + n_y:
        raise DataError(f"{path}: signal names must be unique, got inputs {inputs!r} and outputs {outputs!r}")
    input_units = _names_from(doc, "input_units", path)
    output_units = _names_from(doc, "output_units", path)
    if len(input_units) != n_u or len(output_units) != n_y:
        raise DataError(f"{path}: input_units/output_units must have {n_u}/{n_y} entries, got "
                        f"{len(input_units)}/{len(output_units)}")
    dt = doc["dt"]
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt < 0:
        raise DataError(f"{path}: dt must be a finite number >= 0 (0 = continuous time), got {describe(dt)}")
    dt = float(dt)
    if "n_states" in doc:
        n = doc["n_states"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise DataError(f"{path}: n_states must be an integer >= 0, got {describe(n)}")
    else:
        n = len(doc["A"]) if isinstance(doc["A"], list) else -1
    A = _finite_matrix(doc, "A", (n, n), path)
    B = _finite_matrix(doc, "B", (n, n_u), path)
    C = _finite_matrix(doc, "C", (n_y, n), path)
    D = _finite_matrix(doc, "D", (n_y, n_u), path)
    history = doc["history"]
    if not isinstance(history, list) or not all(isinstance(h, dict) and "step" in h for h in history):
        raise DataError(f"{path}: history must be a list of objects with a 'step' key")
    sc = doc.get("scaling")
    if sc is None:
        L, R, y0, u0 = history_scaling(history, n_u, n_y)
    else:
        if not isinstance(sc, dict) or any(k not in sc for k in ("output_scale", "input_scale")):
            raise DataError(f"{path}: scaling must hold output_scale and input_scale")
        L = _finite_matrix(sc, "output_scale", (n_y, n_y), path)
        R = _finite_matrix(sc, "input_scale", (n_u, n_u), path)
        y0 = _finite_matrix({"y_offset": [sc.get("y_offset", [0.0] * n_y)]}, "y_offset", (1, n_y), path)[0]
        u0 = _finite_matrix({"u_offset": [sc.get("u_offset", [0.0] * n_u)]}, "u_offset", (1, n_u), path)[0]
    delay = doc.get("io_delay")
    delay = np.zeros((n_y, n_u)) if delay is None else _finite_matrix(doc, "io_delay", (n_y, n_u), path)
    if np.any(delay < 0):
        raise DataError(f"{path}: io_delay must be >= 0, got {delay.tolist()!r}")
    kind = doc.get("kind", "ss")
    if kind not in ("ss", "tf"):
        raise DataError(f"{path}: kind must be 'ss' or 'tf', got {kind!r}")
    num = den = None
    if kind == "tf":
        num, den = doc.get("num"), doc.get("den")
        if num is None or den is None:
            raise DataError(f"{path}: a 'tf' model file needs num and den")
        ok = (isinstance(num, list) and isinstance(den, list) and len(num) == n_y and len(den) == n_y
              and all(isinstance(r, list) and len(r) == n_u for r in num + den))
        if not ok:
            raise DataError(f"{path}: num and den must be {n_y} x {n_u} nested lists of coefficient lists")
        try:
            num = [[np.array(c, dtype=float).reshape(-1) for c in row] for row in num]
            den = [[np.array(c, dtype=float).reshape(-1) for c in row] for row in den]
        except (TypeError, ValueError):
            raise DataError(f"{path}: num and den must hold numeric coefficient lists") from None
        if not all(np.all(np.isfinite(c)) and c.size for row in num + den for c in row):
            raise DataError(f"{path}: num and den must hold finite, non-empty coefficient lists")
        if any(not np.any(c != 0) for row in den for c in row):
            raise DataError(f"{path}: a denominator is identically zero")
    meta = _read_meta(doc.get("meta"))
    internal = doc.get("internal_delay_samples")
    if internal is not None:
        try:
            internal = np.array(internal, dtype=float).reshape(n_y, n_u)
        except (TypeError, ValueError):
            raise DataError(f"{path}: internal_delay_samples must be an ({n_y}, {n_u}) matrix of samples, got "
                            f"{describe(internal)}") from None
        if not np.all(np.isfinite(internal)) or np.any(internal < 0):
            raise DataError(f"{path}: internal_delay_samples must hold finite delays >= 0, got "
                            f"{internal.tolist()!r}")
    return dict(internal_delay_samples=internal, dt=dt, A=A, B=B, C=C, D=D, inputs=inputs, outputs=outputs,
                input_units=input_units,
                output_units=output_units, history=history, L=L, R=R, y_offset=y0, u_offset=u0, io_delay=delay,
                kind=kind, num=num, den=den, name="" if doc.get("name") is None else str(doc.get("name")),
                meta=meta)


def _read_meta(meta) -> dict:
    """A file's ``meta`` as a dict: a JSON object as is; text holding a JSON object parsed; other text or values
    (written by other tools) kept under ``"text"`` / ``"value"``."""
    if meta is None:
        return {}
    if isinstance(meta, dict):
        return meta
    if isinstance(meta, str):
        try:
            parsed = json.loads(meta)
        except ValueError:
            parsed = None
        return parsed if isinstance(parsed, dict) else {"text": meta}
    return {"value": meta}


def load_model(path, *, scaled: bool = False, as_ss: bool = False, with_delay: bool = False, info: bool = False):
    """Read a model file written by :func:`save_model`.

    Parameters
    ----------
    path : str or Path
        A ``sysid.model/1`` JSON file.
    scaled : bool, default False
        Return the model in the preprocessed (scaled) units it was fitted in, ``Gs = L G R``, instead of the
        physical one.
    as_ss : bool, default False
        Return a ``StateSpace`` even when the file stores a transfer function.
    with_delay : bool, default False
        Include the stored ``io_delay`` (removed from the data by a shift before fitting) as exact extra states
        ``z^-d`` (sampled models only; for a continuous model use a Pade approximation, ``control.pade``).
    info : bool, default False
        Also return a dict with ``history``, ``input_units``, ``output_units``, ``io_delay`` [s],
        ``output_scale`` (L), ``input_scale`` (R), ``y_offset``, ``u_offset``, ``name``, ``meta``, ``kind`` and
        ``internal_delay_samples`` (dead times the estimator built into A, B, C, D, for information; or None).

    Returns
    -------
    model : control.StateSpace or control.TransferFunction
        With ``dt`` (0 for continuous time), the stored signal names and the stored name as its system name.
        Names are made valid for python-control, which refuses a ``"."`` in them (it becomes ``"_"``); a generic
        or empty name leaves python-control's own.  ``info["name"]`` is the name as stored.
    info : dict
        Only when ``info=True``.  ``meta`` is always a dict (a file from another tool with a text ``meta`` gives
        ``{"text": ...}``).

    Raises
    ------
    sysid.DataError
        Not JSON, another format or version, missing keys, non-finite entries, inconsistent shapes, or a
        transfer function that disagrees with the stored state space.
    OSError
        The file cannot be read.
    """
    for arg, val in (("scaled", scaled), ("as_ss", as_ss), ("with_delay", with_delay), ("info", info)):
        if not isinstance(val, (bool, np.bool_)):
            raise TypeError(f"{arg} must be True or False, got {describe(val)}")
    p = _parse(path)
    dt = p["dt"]
    names = dict(inputs=p["inputs"], outputs=p["outputs"], name=system_name(p["name"]))
    A, B, C, D = p["A"], p["B"], p["C"], p["D"]
    L, R = p["L"], p["R"]
    if p["kind"] == "tf":  # the two stored forms must describe the same system, whichever is returned
        _check_forms_agree(path, p, names)
    if scaled:
        B, C, D = B @ R, L @ C, L @ D @ R
    ss = control.ss(A, B, C, D, dt, **names)
    model = ss
    if p["kind"] == "tf" and not as_ss:
        num, den = p["num"], p["den"]
        if scaled:
            if not (np.allclose(L, np.diag(np.diag(L))) and np.allclose(R, np.diag(np.diag(R)))):
                raise DataError(f"{path}: a tf with non-diagonal scaling cannot be returned scaled; use as_ss=True")
            lr = np.outer(np.diag(L), np.diag(R))
            num = [[c * lr[i, j] for j, c in enumerate(row)] for i, row in enumerate(num)]
        model = control.tf(num, den, dt, **names)
    if with_delay and np.any(p["io_delay"] > 0):
        if dt == 0:
            raise ValueError(f"{path}: with_delay needs a sampled model; this one is continuous (use control.pade "
                             f"on io_delay = {p['io_delay'].tolist()} s)")
        model = add_io_delay(model, p["io_delay"] / dt)
    if not info:
        return model
    extra = dict(history=p["history"], input_units=p["input_units"], output_units=p["output_units"],
                 io_delay=p["io_delay"], output_scale=L, input_scale=R, y_offset=p["y_offset"],
                 u_offset=p["u_offset"], name=p["name"], meta=p["meta"], kind=p["kind"],
                 internal_delay_samples=p["internal_delay_samples"])
    return model, extra


def _check_forms_agree(path, p: dict, names: dict) -> None:
    """A ``tf`` file stores num/den beside A, B, C, D (physical units): refuse it when they describe different
    systems (compared at a few frequencies, :func:`_check_freqs`)."""
    dt = p["dt"]
    ss = control.ss(p["A"], p["B"], p["C"], p["D"], dt, **names)
    tf = control.tf(p["num"], p["den"], dt, **names)
    omega = _check_freqs(dt, p["A"])
    with np.errstate(all="ignore"):
        g_ss, g_tf = freqresp(ss, omega), freqresp(tf, omega)
    ok = np.isfinite(g_ss) & np.isfinite(g_tf)  # skip a frequency that happens to sit on a pole
    scale = max(float(np.max(np.abs(g_ss[ok]), initial=0.0)), 1e-300)
    if not np.allclose(g_ss[ok], g_tf[ok], rtol=1e-6, atol=1e-8 * scale):
        raise DataError(f"{path}: the stored num/den and A, B, C, D describe different systems "
                        f"(max response difference {np.max(np.abs(g_ss[ok] - g_tf[ok])):.3g})")


def _check_freqs(dt: float, A) -> np.ndarray:
    """A few frequencies at which the stored forms are compared: away from the ends of the unit circle for a
    sampled model; spread over the decades of the poles of a continuous one."""
    if dt > 0:
        return np.array([0.013, 0.31, 1.7]) / dt
    mag = np.abs(np.linalg.eigvals(A)) if np.size(A) else np.zeros(0)
    mag = mag[mag > 0]
    if mag.size == 0:
        return np.array([0.013, 0.31, 1.7, 23.0])
    return np.geomspace(mag.min() / 3.1, mag.max() * 2.9, 5)
