"""Options and helpers shared by the sub-commands (data loading, output files, plots)."""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from .._errors import DataError
from .._util import atomic_path, atomic_write, check_output_target

__all__ = ["add_data_args", "load_data", "add_output_args", "write_text_output", "write_json_output",
           "save_figure", "split_names", "refuse_existing", "check_inputs", "parse_delays", "parse_floats", "parse_orders",
           "parse_feedthrough", "load_validation", "add_structure_args", "selection_report", "read_for_selection",
           "run_selection"]


def split_names(text: str | None) -> list[str] | None:
    """``"a,b, c"`` -> ``["a", "b", "c"]``; None stays None."""
    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise ValueError(f"expected a comma-separated list of channel names, got {text!r}")
    return names


def add_data_args(p: argparse.ArgumentParser, *, positional: str = "data", required_channels: bool = True) -> None:
    """Options to read a plant log with :func:`sysid.read_csv`."""
    p.add_argument(positional, help="plant log (CSV or whitespace-separated text)")
    p.add_argument("--inputs", required=required_channels, help="comma-separated input columns")
    p.add_argument("--outputs", required=required_channels, help="comma-separated output columns")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--time", help="time column (seconds or timestamps)")
    g.add_argument("--dt", type=float, help="sample time in seconds when there is no time column")
    p.add_argument("--delimiter", help="column delimiter (default: sniffed)")
    p.add_argument("--no-header", action="store_true", help="the file has no header row (columns c1, c2, ...)")
    p.add_argument("--dayfirst", action="store_true", help="timestamps are day-first (dd/mm/yyyy)")
    p.add_argument("--nan-policy", choices=["raise", "interpolate", "split"], default="raise",
                   help="what to do with missing cells (default: raise)")
    p.add_argument("--max-gap", type=float, help="time gaps longer than this [s] split the log into segments")
    p.add_argument("--resample", type=float, help="resample an irregular log to this sample time [s]")


def load_data(args, *, path_attr: str = "data"):
    """Read the log named on the command line with the options of :func:`add_data_args`."""
    from .._io import read_csv

    kw = dict(inputs=split_names(args.inputs), outputs=split_names(args.outputs), time=args.time, dt=args.dt,
              delimiter=args.delimiter, header=None if args.no_header else "infer",
              dayfirst=True if args.dayfirst else None, nan_policy=args.nan_policy)
    if args.max_gap is not None:
        kw["max_gap"] = args.max_gap
    if args.resample is not None:
        kw["resample"] = args.resample
    return read_csv(getattr(args, path_attr), **kw)


def add_output_args(p: argparse.ArgumentParser, *, required: bool = True, help: str = "output file") -> None:
    p.add_argument("-o", "--output", required=required, help=help)
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")


def write_text_output(path, text: str, *, force: bool) -> Path:
    """Write *text* whole or not at all; refuse to overwrite unless *force*."""
    return atomic_write(path, text, force=force)


def write_json_output(path, obj, *, force: bool) -> Path:
    return atomic_write(path, json.dumps(obj, indent=1, sort_keys=False) + "\n", force=force)


def save_figure(fig, path, *, force: bool = True) -> Path:
    """Save a matplotlib figure atomically (the format follows the file name) and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path, force=force) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format=Path(path).suffix.lstrip(".") or "png")
    plt.close(fig)
    return Path(path)


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_inputs(*paths) -> None:
    """Refuse inputs that exist but are not regular files (a FIFO, device or directory); None entries are options
    not given.  Missing files are left to the readers, which name them."""
    for path in paths:
        if path is None or path == "":
            continue
        path = str(path)
        if os.path.exists(path) and not os.path.isfile(path):
            kind = "a directory" if os.path.isdir(path) else "not a regular file"
            raise DataError(f"input {path!r} is {kind}; give a file to read")


def refuse_existing(*paths, force: bool, inputs=()) -> None:
    """Before any work: check the outputs *paths* (None entries are options not given) against the *inputs*.

    Refuses, with or without *force*: an output that is one of the inputs (the same file, by resolved path or
    identity), two outputs naming the same file, an output whose directory does not exist, an existing output that is not a regular file, and an
    input that is not a regular file.  Without *force*, an existing output is refused too.
    """
    inputs = [str(p) for p in inputs if p is not None and p != ""]
    check_inputs(*inputs)
    outputs = [str(p) for p in paths if p is not None and p != ""]
    for k, path in enumerate(outputs):
        for other in outputs[:k]:
            if os.path.realpath(path) == os.path.realpath(other):
                raise FileExistsError(f"two outputs of this command name the same file {path!r}; give each its own "
                                      "file")
    for path in outputs:
        for src in inputs:
            if _same_file(path, src):
                raise FileExistsError(f"output {path!r} is also an input ({src!r}); write the result to another "
                                      "file (--force does not change this)")
        try:
            check_output_target(path, force=force)
        except FileExistsError as exc:
            if "force=True" in str(exc):
                raise FileExistsError(f"output {path!r} exists; pass --force to overwrite it") from None
            raise


def check_sample_time(model, data, model_file, log_file) -> None:
    """A sampled model and the log it is compared with must share ``dt``: one line naming both files."""
    from .._lti import is_discrete

    if is_discrete(model) and model.dt is not True and abs(float(model.dt) - float(data.dt)) > 1e-9 * float(data.dt):
        raise ValueError(f"model file {model_file} is sampled at dt = {float(model.dt):g} s but the log {log_file} "
                         f"has dt = {float(data.dt):g} s (after its preprocessing); resample the log (--resample) or "
                         "refit the model")


def sampled_with_dead_times(model, io_delay, dt: float, model_file):
    """*model* sampled at *dt* (zero-order hold, when continuous) with the model file's dead times *io_delay*
    [s] as exact shift registers (they must be whole multiples of *dt*)."""
    import control

    from .._lti import as_statespace, is_discrete
    from .._modelio import add_io_delay

    ss = as_statespace(model)
    if not is_discrete(ss):
        ss = control.sample_system(ss, dt, method="zoh")
    delay = np.asarray(0.0 if io_delay is None else io_delay, float)
    if np.any(delay > 0):
        d = delay / dt
        if not np.allclose(d, np.round(d), atol=1e-6):
            raise ValueError(f"model file {model_file}: its dead times {delay.tolist()} s are not whole multiples of "
                             f"the log's dt = {dt:g} s")
        ss = add_io_delay(ss, np.round(d).astype(int))
    return ss


def parse_delays(text: str | None, *, allow_auto: bool = False):
    """``--delays 3`` -> 3, ``--delays 3,0`` -> [3, 0] (one per input), ``--delays "3,0;1,2"`` -> [[3, 0], [1, 2]]
    (an outputs x inputs matrix, rows separated by ``;``), ``auto`` / ``none`` (when *allow_auto*); None stays
    None."""
    if text is None:
        return None
    t = text.strip().lower()
    if allow_auto and t in ("auto", "none"):
        return "auto" if t == "auto" else None
    try:
        rows = [[int(v) for v in r.split(",")] for r in text.split(";")]
    except ValueError:
        raise ValueError("--delays must be integers (samples): one value, one per input (d1,d2,...) or an outputs x "
                         "inputs matrix with rows separated by ';' (d11,d12;d21,d22)"
                         + (", or 'auto' / 'none'" if allow_auto else "") + f", got {text!r}") from None
    if len(rows) > 1:
        if len({len(r) for r in rows}) != 1:
            raise ValueError(f"--delays: every row of the matrix needs the same number of values, got {text!r}")
        return rows
    return rows[0][0] if len(rows[0]) == 1 else rows[0]


def parse_orders(text: str) -> list[int]:
    """``--orders 1-10`` or ``--orders 1,2,4`` -> a list of orders."""
    try:
        if "-" in text and "," not in text:
            a, b = (int(v) for v in text.split("-"))
            out = list(range(a, b + 1))
        else:
            out = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--orders must be a range 'A-B' or a list 'n1,n2,...', got {text!r}") from None
    if not out:
        raise ValueError(f"--orders gives an empty order range: {text!r}")
    return out


def parse_feedthrough(text: str):
    """``auto``, ``yes``, ``no``, or a comma-separated list of the outputs with direct terms."""
    t = text.strip().lower()
    if t in ("auto", "yes", "no"):
        return "auto" if t == "auto" else t == "yes"
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise ValueError(f"--feedthrough must be 'auto', 'yes', 'no' or a list of output names, got {text!r}")
    return names


def load_validation(args, data_raw, data):
    """The validation log named by ``--validation``, preprocessed like the estimation data: the steps recorded in
    *data*'s history after reading (:func:`sysid.apply_history`; the estimation data's operating point)."""
    from .._preprocess import apply_history

    val = load_data(args, path_attr="validation")
    return apply_history(val, data.history[len(data_raw.history):])


def add_structure_args(p: argparse.ArgumentParser, *, default_criterion: str = "holdout") -> None:
    """Options of the automatic path (:func:`sysid.select_order`) shared by ``fit`` and ``order``."""
    p.add_argument("--structure", default="auto", choices=["auto", "per_input", "shared", "subspace"],
                   help="model structures to choose from: poles per input, a basis shared by all inputs, subspace "
                        "state space, or all of them (default auto)")
    p.add_argument("--criterion", default=default_criterion,
                   choices=["holdout", "cv", "validation", "foe", "fpe", "aic", "aicc", "bic", "mdl"],
                   help=f"what chooses the order (default {default_criterion}: the fit on the held-out last third of "
                        "the record; 'validation' with --validation; 'foe' is the paper's criterion)")
    p.add_argument("--validation", help="validation log with the same columns (preprocessed like the estimation "
                                        "data; implies --criterion validation)")
    p.add_argument("--delays", default="auto",
                   help="dead times in samples: 'auto' (default: without and with estimated ones), 'none', one "
                        "value, one per input (d1,d2,...), or an outputs x inputs matrix (d11,d12;d21,d22)")
    p.add_argument("--feedthrough", default="auto",
                   help="direct feedthrough: auto (default: both tried), yes, no, or the outputs that have it "
                        "('y1,y3')")
    p.add_argument("--regularization", default="tc", choices=["tc", "none"],
                   help="GOBF coefficients: regularised (default) or plain least squares")
    p.add_argument("--detrend", choices=["means", "none"], default="means",
                   help="remove each channel's mean first (default) or use the signals as they are")


def parse_floats(text: str, what: str) -> list[float]:
    """``"1,2.5"`` -> ``[1.0, 2.5]``; the error names the option *what*."""
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{what} must be comma-separated numbers, got {text!r}") from None


def read_for_selection(args):
    """The options of :func:`add_structure_args` parsed and the log read (means removed unless ``--detrend
    none``): ``(raw, data, orders, delays, feedthrough)``; refuses existing outputs before any work."""
    from .._preprocess import remove_means

    orders = parse_orders(args.orders)
    delays = parse_delays(args.delays, allow_auto=True)
    feedthrough = parse_feedthrough(args.feedthrough)
    refuse_existing(getattr(args, "output", None), args.plot, args.json, force=args.force,
                    inputs=[args.data, args.validation])
    raw = load_data(args)
    return raw, (remove_means(raw) if args.detrend == "means" else raw), orders, delays, feedthrough


def run_selection(args, raw, data, orders, delays, feedthrough, *, n_repeat: int = 1):
    """:func:`sysid.select_order` with the command line's options (a ``--validation`` log preprocessed like the
    estimation log; its warnings are in the result's notes, which the commands print)."""
    import warnings

    from ..estimation import select_order

    val = load_validation(args, raw, data) if args.validation else None
    criterion = "validation" if val is not None and args.criterion == "holdout" else args.criterion
    where = {"holdout": "the held-out last third of the log", "cv": "cross-validation folds",
             "validation": "the validation log"}.get(criterion, f"the {criterion} criterion")
    print(f"choosing structure and order on {where} ({data.n_samples} samples, {data.n_inputs} inputs, "
          f"{data.n_outputs} outputs) ...", flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return select_order(data, orders, criterion=criterion, structure=args.structure, validation=val,
                            delays=delays, feedthrough=feedthrough, n_repeat=n_repeat,
                            regularization=args.regularization)


def selection_report(sel) -> dict:
    """JSON-ready summary of an order selection (the table, the choice, the notes)."""
    import numpy as np

    table = sel.table.replace([np.inf, -np.inf], np.nan)
    return {"criterion": sel.criterion, "structure": sel.structure, "best_order": sel.best_order,
            "best_order_per_output": sel.best_order_per_output, "notes": list(sel.notes),
            "table": {k: [None if (isinstance(v, float) and v != v) else v for v in vals]
                      for k, vals in table.to_dict(orient="list").items()}}
