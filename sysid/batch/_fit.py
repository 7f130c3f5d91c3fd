"""Identification of many plant logs: :func:`fit_many` and its task, one pure function per log.

Each log goes through the chain of ``sysid fit`` (docs/batch.md): read (:func:`sysid.read_csv`), preprocessing
(means or a linear trend removed, the optional highpass prefilter of docs/method.md §3, decimation), the automatic
path :func:`sysid.select_order` or a fixed order, and optionally :func:`sysid.uncertainty_weight`.  The task
catches every error of its log and returns it as the row's one-line ``reason``: one bad log never stops the rest.

With an output folder, each log's results go to ``<out>/<log>-<key12>/`` (``model.json``, ``weight.json`` and, last,
``result.json``, each written whole or not at all); the key is the SHA-256 of the log's bytes (or of the data's
arrays), the checked configuration and the package version.  A rerun with ``resume=True`` takes the finished logs
from there instead of fitting them again, so a killed batch continues where it stopped.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from .._data import IOData
from .._util import atomic_write
from ._config import config_digest, load_config
from ._engine import open_client

__all__ = ["fit_many", "fit_task", "source_key", "model_digest", "RESULT_FILE", "SUMMARY_FILE"]

RESULT_FILE = "result.json"
SUMMARY_FILE = "summary.csv"
_CHUNK = 1 << 20


# ---------------------------------------------------------------------------------------------------- the task

def _read(source, c: dict) -> IOData:
    if isinstance(source, IOData):
        data = source.select(c["inputs"], c["outputs"])
        if c["dt"] is not None and not np.isclose(data.dt, c["dt"], rtol=1e-9, atol=0):
            raise ValueError(f"the data's sample time {data.dt:g} s differs from config dt = {c['dt']:g} s")
        return data
    from .._io import read_csv

    kw = dict(inputs=c["inputs"], outputs=c["outputs"], time=c["time"], dt=c["dt"], delimiter=c["delimiter"],
              header="infer" if c["header"] else None, dayfirst=c["dayfirst"], nan_policy=c["nan_policy"])
    if c["max_gap"] is not None:
        kw["max_gap"] = c["max_gap"]
    if c["resample"] is not None:
        kw["resample"] = c["resample"]
    return read_csv(source, **kw)


def _preprocess(data: IOData, p: dict) -> IOData:
    from .._preprocess import decimate, detrend, highpass, remove_means

    if p["detrend"] == "means":
        data = remove_means(data)
    elif p["detrend"] == "linear":
        data = detrend(data, "linear")
    hp = p["highpass"]
    if hp == "paper":
        data = highpass(data)
    elif isinstance(hp, dict):
        data = highpass(data, zero=hp["zero"], pole=hp["pole"], order=hp["order"])
    if p["decimate"] is not None:
        data = decimate(data, p["decimate"])
    return data


def _estimate(data: IOData, c: dict):
    """``(result, structure, order, notes)`` by the automatic path or at the configured fixed order."""
    from ..estimation import estimate_obf, estimate_subspace, select_order

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if c["order"] == "auto":
            sel = select_order(data, c["orders"], criterion=c["criterion"], structure=c["structure"],
                               delays=c["delays"], feedthrough=c["feedthrough"], n_repeat=c["repeat"],
                               regularization=c["regularization"])
            res, structure, order = sel.result, sel.structure, sel.best_order
            notes = list(sel.notes)
        else:
            fd = False if c["feedthrough"] == "auto" else c["feedthrough"]
            d = None if c["delays"] == "auto" else c["delays"]
            order = c["order"]
            structure = "per_input" if c["structure"] == "auto" else c["structure"]
            if structure == "subspace":
                if isinstance(order, list):
                    raise ValueError("config key 'order': a subspace model takes one order (its number of states)")
                res = estimate_subspace(data, order, feedthrough=fd, delays=d)
            else:
                res = estimate_obf(data, n_poles=order, structure=structure, delays=d, feedthrough=fd,
                                   n_repeat=c["repeat"], regularization=c["regularization"])
            notes = list(getattr(res, "notes", []))
    for w in caught:
        text = str(w.message).strip().splitlines()[0] if str(w.message).strip() else type(w.message).__name__
        if text not in notes:
            notes.append(text)
    return res, structure, order, notes


def model_digest(model) -> str:
    """SHA-256 of a state-space model's ``A, B, C, D`` and ``dt`` (bit for bit)."""
    import control

    ss = model if isinstance(model, control.StateSpace) else control.ss(model)
    h = hashlib.sha256()
    for m in (ss.A, ss.B, ss.C, ss.D):
        a = np.ascontiguousarray(np.asarray(m, dtype=float))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(repr(float(ss.dt if ss.dt is not None else 0.0)).encode())
    return h.hexdigest()


def one_line(exc: BaseException) -> str:
    """``"Type: first line of the message"`` (the reason of an error row)."""
    text = str(exc).strip()
    first = text.splitlines()[0] if text else ""
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def _source_text(source) -> str:
    return str(source) if not isinstance(source, IOData) else f"<IOData {source.name or ''}>".replace(" >", ">")


def _uncertainty(res, data, u: dict):
    from .._uncertainty import uncertainty_weight

    kw = {k: u[k] for k in ("delay_max", "method", "noise_bound", "noise_rel", "x0", "rule", "order", "max_samples",
                            "tol", "max_iter", "uninformed")}
    kw["informed"] = None if u["informed"] is None else tuple(u["informed"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return uncertainty_weight(res, data, **kw)


def _weight_columns(uw, freqs) -> dict:
    from .._weights import weight_response

    if not freqs:
        return {}
    mag = np.abs(np.asarray(weight_response(uw.weight, np.asarray(freqs, dtype=float)))).reshape(len(freqs), -1)
    return {f"l_delta@{f:g}": float(np.max(m)) for f, m in zip(freqs, mag)}


def _write_entry(entry: Path, res, uw, data: IOData, row: dict) -> None:
    """The model (and weight) files of one log; on any failure none of them remain."""
    from .._data import history_scaling
    from .._modelio import save_model
    from .._weights import save_weight

    entry.mkdir(parents=True, exist_ok=True)
    written = []
    try:
        if uw is not None:
            L, R, _, _ = history_scaling(data.history, data.n_inputs, data.n_outputs)
            prov = {"command": "sysid.batch.fit_many", "log": row["source"], "key": row["key"], **uw.provenance()}
            written.append(entry / "weight.json")
            save_weight(written[-1], uw.weight, omega=uw.omega, bounds=uw.parts, force=True,
                        structure="output-multiplicative", channels=list(res.outputs), loop="scaled",
                        output_scale=L, input_scale=R, provenance=prov)
        written.append(entry / "model.json")
        save_model(written[-1], res, force=True)
    except BaseException:
        for p in written:
            p.unlink(missing_ok=True)
        raise
    row["model_path"] = str(entry / "model.json")
    row["weight_path"] = str(entry / "weight.json") if uw is not None else None


def fit_task(source, config: dict, label: str, key: str, entry: str | None) -> dict:
    """Identify one log (a path or an :class:`IOData`) with the checked *config*; returns the summary row.

    Pure: the result depends only on the arguments; with *entry* (a folder) the model, the weight and the row are
    written there, ``result.json`` last.  Any error of this log becomes ``status="error"`` with a one-line reason.
    """
    t0 = time.perf_counter()
    row = {"log": label, "source": _source_text(source),
           "key": key, "status": "error", "reason": "", "structure": None, "order": None, "n_states": None,
           "fit_mean": None, "gamma_min": None, "n_samples": None, "notes": "", "model_hash": None,
           "model_path": None, "weight_path": None, "t_read": None, "t_fit": None, "t_uncertainty": None,
           "t_total": None, "worker": f"{socket.gethostname()}:{os.getpid()}", "resumed": False}
    stage = "reading"
    try:
        raw = _read(source, config)
        data = _preprocess(raw, config["preprocessing"])
        row["n_samples"] = int(data.n_samples)
        t1 = time.perf_counter()
        row["t_read"] = t1 - t0
        stage = "estimation"
        res, structure, order, notes = _estimate(data, config)
        t2 = time.perf_counter()
        row["t_fit"] = t2 - t1
        fits = np.asarray(res.fit_percent, dtype=float)
        row.update(structure=structure, order=json.dumps(order) if isinstance(order, list) else int(order),
                   n_states=int(res.model.nstates), fit_mean=float(np.mean(fits)),
                   notes=" | ".join(notes), model_hash=model_digest(res.model))
        row.update({f"fit_{name}": float(f) for name, f in zip(res.outputs, fits)})
        uw = None
        if config["uncertainty"] is not None:
            stage = "uncertainty"
            uw = _uncertainty(res, data, config["uncertainty"])
            row["gamma_min"] = uw.gamma_min
            row.update(_weight_columns(uw, config["uncertainty"]["frequencies"]))
            row["t_uncertainty"] = time.perf_counter() - t2
        if entry is not None:
            stage = "writing"
            _write_entry(Path(entry), res, uw, data, row)
        row["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 -- one bad log must not stop the batch: it becomes an error row
        row["reason"] = f"{stage}: {one_line(exc)}"
    row["t_total"] = time.perf_counter() - t0
    if entry is not None:
        try:
            Path(entry).mkdir(parents=True, exist_ok=True)
            atomic_write(Path(entry) / RESULT_FILE, json.dumps(row, indent=1, default=_jsonable))
        except OSError as exc:
            if row["status"] == "ok":
                row.update(status="error", reason=f"writing: {one_line(exc)}")
    return row


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


# ------------------------------------------------------------------------------------------------ the batch

def source_key(source, config: dict) -> str:
    """The content key of one log under *config*: SHA-256 of the log's bytes (or an :class:`IOData`'s arrays,
    names, ``dt`` and history), the configuration's digest and the package version."""
    from .. import __version__

    h = hashlib.sha256()
    if isinstance(source, IOData):
        for a in (source.y, source.u):
            h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
        h.update(json.dumps([source.inputs, source.outputs, float(source.dt), source.segments],
                            default=str).encode())
        h.update(json.dumps(source.history, sort_keys=True, default=str).encode())
    else:
        with open(source, "rb") as fh:
            while chunk := fh.read(_CHUNK):
                h.update(chunk)
    h.update(config_digest(config).encode())
    h.update(__version__.encode())
    return h.hexdigest()


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _labels(sources) -> list[str]:
    out, seen = [], {}
    for i, s in enumerate(sources):
        if isinstance(s, IOData):
            base = s.name or f"data{i + 1}"
        else:
            base = Path(s).stem or f"log{i + 1}"
        base = _SAFE.sub("_", str(base)).strip("._") or f"log{i + 1}"
        n = seen.get(base, 0) + 1
        seen[base] = n
        out.append(base if n == 1 else f"{base}_{n}")
    return out


def _check_sources(sources) -> list:
    if isinstance(sources, (str, Path, IOData)):
        sources = [sources]
    try:
        sources = list(sources)
    except TypeError:
        raise TypeError(f"sources must be a list of CSV paths or IOData, got {type(sources).__name__}") from None
    if not sources:
        raise ValueError("sources must name at least one log, got an empty list")
    out = []
    for i, s in enumerate(sources):
        if isinstance(s, IOData):
            out.append(s)
        elif isinstance(s, (str, Path)):
            p = Path(s)
            if not p.exists():
                raise FileNotFoundError(f"sources[{i}]: log {str(p)!r} does not exist")
            if not p.is_file():
                raise ValueError(f"sources[{i}]: {str(p)!r} is not a regular file")
            out.append(str(p.resolve()))
        else:
            raise TypeError(f"sources[{i}] must be a CSV path or an IOData, got {type(s).__name__}")
    return out


def _check_out(out) -> Path | None:
    if out is None:
        return None
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"out: {str(out)!r} exists and is not a folder")
    probe = out
    while not probe.exists():            # the folder is created only once the work can start
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionError(f"out: folder {str(probe)!r} is not writable")
    return out


def _finished(entry: Path, key: str) -> dict | None:
    """The row of a finished log in *entry*, or None (absent, failed, another key, or its files gone)."""
    try:
        row = json.loads((entry / RESULT_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or row.get("status") != "ok" or row.get("key") != key:
        return None
    for k in ("model_path", "weight_path"):
        if row.get(k) and not Path(row[k]).is_file():
            return None
    return row


def _worker_failure(label, source, key, exc) -> dict:
    return {"log": label, "source": _source_text(source), "key": key,
            "status": "error", "reason": f"worker: {one_line(exc)}", "resumed": False}


def _run(client, todo, config, progress):
    """Run the tasks in *todo* (``(index, source, label, key, entry)``); yield ``(index, row)`` as they finish."""
    if client is None:
        for i, src, label, key, entry in todo:
            row = fit_task(src, config, label, key, entry)
            if callable(progress):
                progress(row)
            yield i, row
        return
    import distributed

    futures = {}
    for i, src, label, key, entry in todo:
        f = client.submit(fit_task, src, config, label, key, entry, key=f"sysid-fit-{label}-{key[:16]}", pure=False,
                          retries=0)
        futures[f] = (i, src, label, key)
    if progress == "dask":
        with client.as_current():
            distributed.progress(list(futures), notebook=False)
        print(flush=True)
    for f in distributed.as_completed(list(futures), loop=client.loop):
        i, src, label, key = futures[f]
        try:
            row = f.result()
        except Exception as exc:  # noqa: BLE001 -- a worker that died or could not run the task
            row = _worker_failure(label, src, key, exc)
        if callable(progress):
            progress(row)
        yield i, row


def fit_many(sources, config, *, client=None, out=None, resume: bool = False, workers: int | None = None,
             host: str = "127.0.0.1", timeout: float = 10.0, progress=None, say=None) -> pd.DataFrame:
    """Identify a fleet of plant logs on Dask: one row per log, whatever happens to the others.

    Parameters
    ----------
    sources : list of str, Path or IOData
        CSV logs (paths; read on the workers, which must see them) or data already in memory.
    config : dict or str or Path
        The campaign configuration or a TOML file holding it (:mod:`sysid.batch._config`, docs/batch.md):
        channels, reading options, preprocessing, order range and criterion, optional uncertainty.
    client : None, str, distributed.Client or "serial"
        Where the tasks run (:mod:`sysid.batch._engine`): an embedded local cluster (default), a scheduler address,
        a client, or this process.
    out : str or Path, optional
        Output folder (created if needed): per log ``<log>-<key12>/`` with ``model.json``, ``weight.json`` (with
        uncertainty) and ``result.json``, and ``summary.csv`` for the whole batch.  Without it nothing is written.
    resume : bool
        Take logs already finished in *out* under the same key (same bytes, configuration and version) from there
        instead of fitting them again (their rows have ``resumed=True``).  Logs that failed are tried again.
    workers : int, optional
        Worker processes of the embedded local cluster (default: the machine's cores).
    host : str
        Interface the embedded local cluster binds to (default the loopback, ``"127.0.0.1"``).
    timeout : float
        Seconds a scheduler given by address has to answer (default 10).
    progress : None, callable or "dask"
        Called with each finished row, or ``"dask"`` for Dask's text progress bar.
    say : callable, optional
        Receives one line about the cluster (e.g. ``print``).

    Returns
    -------
    pandas.DataFrame
        One row per source, in order: ``log``, ``status`` (``"ok"`` / ``"error"``), ``reason`` (the error in one
        line), ``structure``, ``order``, ``n_states``, ``fit_<output>`` [%] and ``fit_mean``, ``gamma_min`` and
        ``l_delta@<omega>`` with uncertainty, ``t_read``, ``t_fit``, ``t_uncertainty``, ``t_total`` [s],
        ``model_path``, ``weight_path``, ``key``, ``model_hash`` (SHA-256 of ``A, B, C, D``), ``notes``,
        ``worker``, ``resumed``.
    """
    config = load_config(config)
    sources = _check_sources(sources)
    if not isinstance(resume, bool):
        raise TypeError(f"resume must be True or False, got {resume!r}")
    outdir = _check_out(out)
    if resume and outdir is None:
        raise ValueError("resume=True needs the output folder out of the run to resume")
    labels = _labels(sources)
    keys = [source_key(s, config) for s in sources]
    entries = [None if outdir is None else outdir / f"{lab}-{k[:12]}" for lab, k in zip(labels, keys)]
    rows: list = [None] * len(sources)
    todo = []
    for i, (src, lab, k, e) in enumerate(zip(sources, labels, keys, entries)):
        done = _finished(e, k) if resume else None
        if done is not None:
            done.update(log=lab, resumed=True)
            rows[i] = done
        else:
            todo.append((i, src, lab, k, None if e is None else str(e)))
    if todo:
        with open_client(client, workers=workers, host=host, timeout=timeout, say=say) as c:
            if outdir is not None:
                outdir.mkdir(parents=True, exist_ok=True)
            for i, row in _run(c, todo, config, progress):
                rows[i] = row
    table = _table(rows, config)
    if outdir is not None:
        outdir.mkdir(parents=True, exist_ok=True)
        atomic_write(outdir / SUMMARY_FILE, table.to_csv(index=False))
    return table


_FIRST = ["log", "status", "reason", "structure", "order", "n_states"]
_LAST = ["gamma_min", "n_samples", "t_read", "t_fit", "t_uncertainty", "t_total", "model_path", "weight_path", "key",
         "model_hash", "notes", "source", "worker", "resumed"]


def _table(rows, config) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    fit_cols = [f"fit_{o}" for o in config["outputs"] if isinstance(o, str)]
    fit_cols += sorted(c for c in df.columns if c.startswith("fit_") and c not in fit_cols and c != "fit_mean")
    w_cols = [c for c in df.columns if c.startswith("l_delta@")]
    cols = _FIRST + fit_cols + ["fit_mean"] + w_cols + _LAST
    for c in cols:
        if c not in df.columns:
            df[c] = None
    df = df[cols + [c for c in df.columns if c not in cols]]
    df["resumed"] = df["resumed"].fillna(False).astype(bool)
    for c in ("order", "n_states", "n_samples"):  # integers stay integers beside the error rows' blanks
        df[c] = pd.Series([None if v is None or (isinstance(v, float) and v != v) else
                           int(v) if isinstance(v, (int, float, np.integer, np.floating)) else v for v in df[c]],
                          index=df.index, dtype=object)
    df["reason"] = df["reason"].fillna("")
    return df
