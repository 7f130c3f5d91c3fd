"""Options and helpers shared by the sub-commands: data loading, output files, plots, error conventions.

Conventions every command follows (and :mod:`sysid.cli` relies on):

* usage errors (an option value that cannot work) raise ``ValueError``/``TypeError`` and exit with 2;
* data errors (a file that cannot be read or used: unreadable, malformed, values that overflow, ...) raise
  :class:`sysid.DataError` naming the file and exit with 1; :func:`reading` turns what a file reader raises into
  such an error, :func:`working_on` does the same for numerical failures caused by a log's values;
* outputs are written as one transaction through :class:`OutputSet`: every output path is checked before any work,
  results go to temporaries beside them, renamed together at the end, or none at all;
* text that came from a file is shown through :func:`printable` / :func:`echo`, so escape sequences and control
  characters are shown escaped instead of acting on the terminal.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import shutil
from pathlib import Path

import numpy as np

from .._errors import DataError
from .._util import (TEMP_MARKER, atomic_path, atomic_write, check_output_target, keep_mode,
                     remove_stale_temporaries)

__all__ = ["add_data_args", "load_data", "read_log", "add_output_args", "write_text_output", "write_json_output",
           "save_figure", "split_names", "refuse_existing", "check_inputs", "parse_delays", "parse_floats",
           "parse_orders", "parse_feedthrough", "load_validation", "add_structure_args", "selection_report",
           "read_for_selection", "run_selection", "OutputSet", "printable", "echo", "reading", "working_on",
           "check_delays", "figure_formats", "delay_hint", "check_magnitudes"]


# ---------------------------------------------------------------------------------------------- terminal text
def printable(text, *, multiline: bool = False) -> str:
    """*text* with every non-printable character (terminal escape sequences, control and format characters)
    shown escaped as in ``repr`` (``"\\x1b[31m"``), so that names and messages from files cannot act on the
    terminal.  With *multiline*, newlines are kept (and tabs, which summaries use for alignment)."""
    text = str(text)
    if text.isprintable():
        return text
    keep = "\n\t" if multiline else ""
    return "".join(ch if ch.isprintable() or ch in keep else repr(ch)[1:-1] for ch in text)


def echo(*parts, sep: str = " ", flush: bool = False) -> None:
    """``print`` for the commands: text from files is made :func:`printable` (newlines kept)."""
    print(printable(sep.join(str(p) for p in parts), multiline=True), flush=flush)


# ---------------------------------------------------------------------------------------------- error classes
_FILE_CONTENT_ERRORS = (ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError, OverflowError,
                        csv.Error, MemoryError)


def _named(path, what: str, exc: BaseException) -> str:
    msg = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, RecursionError):
        msg = f"nested too deeply to be read ({msg})"
    elif isinstance(exc, MemoryError):
        msg = "too large to be read into memory"
    elif isinstance(exc, UnicodeDecodeError):
        msg = f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start} cannot be decoded)"
    elif isinstance(exc, KeyError):
        msg = f"missing entry {msg}"
    path = str(path)
    return msg if path in msg else f"{what} {path}: {msg}"


def _raise_named(path, what: str, exc: DataError):
    """Re-raise the data error *exc* (being handled), with the file's name when its message lacks it."""
    msg = _named(path, what, exc)
    if msg == str(exc):
        raise exc
    raise DataError(msg) from None


@contextlib.contextmanager
def reading(path, what: str = "file", *, usage_errors: bool = False):
    """Run a file reader: what it raises becomes a :class:`sysid.DataError` that names the file (exit code 1).

    For readers whose only arguments are the file (model and weight files), every ``ValueError``,
    ``TypeError``, ``KeyError``, JSON nesting bomb (``RecursionError``), decoding error, ... is about the file's
    content.  With *usage_errors* (a reader that also takes options from the command line, such as
    :func:`sysid.read_csv`), a plain ``ValueError``/``TypeError`` is a usage error and passes unchanged; its
    :class:`sysid.DataError`, decoding and parser errors are still named.
    """
    try:
        yield
    except OSError:
        raise
    except DataError as exc:
        _raise_named(path, what, exc)
    except UnicodeDecodeError as exc:
        raise DataError(_named(path, what, exc)) from None
    except (ValueError, TypeError) as exc:
        if usage_errors:
            raise
        raise DataError(_named(path, what, exc)) from None
    except _FILE_CONTENT_ERRORS as exc:
        raise DataError(_named(path, what, exc)) from None


def _non_finite_message(exc: BaseException) -> bool:
    text = str(exc).lower()
    return any(w in text for w in ("infs or nans", "inf or nan", "non-finite", "not finite", "must be finite",
                                   "overflow"))


@contextlib.contextmanager
def working_on(path, what: str = "log", *, hint: str = ""):
    """Run the numerical work on the data of *path*: a failure that the data's values caused (overflow, non-finite
    intermediate results, a singular problem) becomes a :class:`sysid.DataError` naming the file, with *hint*
    (what to change) appended; a :class:`sysid.DataError` that does not name the file gets its name.  Other
    errors (usage errors among them) pass unchanged."""
    from numpy.linalg import LinAlgError

    try:
        yield
    except (LinAlgError, FloatingPointError, OverflowError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise DataError(f"{what} {path}: the computation failed on its data ({msg}){hint}") from None
    except DataError as exc:
        _raise_named(path, what, exc)
    except ValueError as exc:
        if not _non_finite_message(exc):
            raise
        msg = " ".join(str(exc).split())
        raise DataError(f"{what} {path}: the computation on its data gave non-finite values ({msg}); check the "
                        f"log for values that are too large{hint}") from None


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


def check_magnitudes(data, path) -> None:
    """Refuse a log whose values are so large that sums of products of samples overflow (|x| sqrt(n) beyond
    sqrt of the largest float): the message names the file, the channel and the sample."""
    n = max(int(data.n_samples), 1)
    limit = float(np.sqrt(np.finfo(float).max / n))
    for kind, arr, names in (("output", data.y, data.outputs), ("input", data.u, data.inputs)):
        arr = np.asarray(arr, float)
        if arr.size == 0:
            continue
        big = np.abs(arr) > limit
        if big.any():
            k, j = (int(v) for v in np.argwhere(big)[0])
            raise DataError(f"log {path}: {kind} column {printable(names[j])!r} holds {arr[k, j]:.6g} at sample "
                            f"{k + 1} of {n}; values beyond {limit:.3g} overflow in the computations (sums of "
                            f"products of {n} samples); rescale the column")


def read_log(path, **kw):
    """:func:`sysid.read_csv` of *path* with the file named in every data error, values checked against
    overflow (:func:`check_magnitudes`)."""
    from .._io import read_csv

    with reading(path, "log", usage_errors=True):
        data = read_csv(path, **kw)
    check_magnitudes(data, path)
    return data


def load_data(args, *, path_attr: str = "data"):
    """Read the log named on the command line with the options of :func:`add_data_args`."""
    kw = dict(inputs=split_names(args.inputs), outputs=split_names(args.outputs), time=args.time, dt=args.dt,
              delimiter=args.delimiter, header=None if args.no_header else "infer",
              dayfirst=True if args.dayfirst else None, nan_policy=args.nan_policy)
    if args.max_gap is not None:
        kw["max_gap"] = args.max_gap
    if args.resample is not None:
        kw["resample"] = args.resample
    return read_log(getattr(args, path_attr), **kw)


def add_output_args(p: argparse.ArgumentParser, *, required: bool = True, help: str = "output file") -> None:
    p.add_argument("-o", "--output", required=required, help=help)
    p.add_argument("--force", action="store_true", help="overwrite existing output files")


def write_text_output(path, text: str, *, force: bool) -> Path:
    """Write *text* whole or not at all; refuse to overwrite unless *force*."""
    return atomic_write(path, text, force=force)


def _json_text(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=False) + "\n"


def write_json_output(path, obj, *, force: bool) -> Path:
    return atomic_write(path, _json_text(obj), force=force)


def _figure_format(path) -> str:
    return Path(path).suffix.lstrip(".").lower() or "png"


def save_figure(fig, path, *, force: bool = True) -> Path:
    """Save a matplotlib figure atomically (the format follows the file name, png without a suffix) and close
    it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, dpi=120, bbox_inches="tight", format=_figure_format(path))
    finally:
        plt.close(fig)
    return Path(path)


def figure_formats() -> list[str]:
    """The file formats matplotlib can write here (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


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


def _check_output(path: str, *, force: bool, inputs, others, option: str = "") -> None:
    """One output against the inputs and the outputs before it (see :func:`refuse_existing`)."""
    label = f"{option} " if option else ""
    for other in others:
        if os.path.realpath(path) == os.path.realpath(other) or _same_file(path, other):
            raise FileExistsError(f"two outputs of this command name the same file {path!r}; give each its own "
                                  "file")
    for src in inputs:
        if _same_file(path, src):
            raise FileExistsError(f"output {label}{path!r} is also an input ({src!r}); write the result to another "
                                  "file (--force does not change this)")
    try:
        check_output_target(path, force=force)
    except FileExistsError as exc:
        if "force=True" in str(exc):
            raise FileExistsError(f"output {label}{path!r} exists; pass --force to overwrite it") from None
        raise
    directory = os.path.dirname(path) or "."
    if not os.access(directory, os.W_OK | os.X_OK):
        raise PermissionError(f"output directory {directory!r} is not writable (output {label}{path!r})")


def refuse_existing(*paths, force: bool, inputs=()) -> None:
    """Before any work: check the outputs *paths* (None entries are options not given) against the *inputs*.

    Refuses, with or without *force*: an output that is one of the inputs (the same file, by resolved path or
    identity), two outputs naming the same file, an output whose directory does not exist or is not writable, an
    existing output that is not a regular file, and an input that is not a regular file.  Without *force*, an
    existing output is refused too.  :class:`OutputSet` makes these checks and writes the outputs as a set.
    """
    inputs = [str(p) for p in inputs if p is not None and p != ""]
    check_inputs(*inputs)
    outputs = [str(p) for p in paths if p is not None and p != ""]
    for k, path in enumerate(outputs):
        _check_output(path, force=force, inputs=inputs, others=outputs[:k])


class OutputSet:
    """The output files of one run, written as a transaction: all of them or none.

    ``add`` checks an output before any work (see :func:`refuse_existing`; plus its format: *suffixes*, or the
    formats matplotlib writes for a *figure*) and creates its temporary ``.<name>.sysid-tmp-<pid><suffix>`` beside
    it (removing stale ones of processes no longer running); writers write to :meth:`temp` (or use
    :meth:`write_text`, :meth:`write_json`, :meth:`save_figure`).  Leaving the ``with`` block normally renames every
    temporary onto its output (a new file gets the mode the umask gives, an overwritten one keeps its mode); an
    error, Ctrl-C or SIGTERM inside the block, or while renaming, removes the temporaries and restores the files
    already replaced, so no output of the run remains::

        with OutputSet(force=args.force, inputs=[args.data]) as out:
            out.add(args.output, "-o")
            out.add(args.plot, "--plot", figure=True)
            ...                                    # the work
            save_model(out.temp(args.output), result, force=True)
            out.save_figure(args.plot, fig)
        echo(f"wrote {args.output}")
    """

    def __init__(self, *, force: bool = False, inputs=()):
        self.force = bool(force)
        self.inputs = [str(p) for p in inputs if p is not None and p != ""]
        check_inputs(*self.inputs)
        self._temps: dict[str, Path] = {}
        self._options: dict[str, str] = {}
        self._closed = False

    # -- registration
    def add(self, path, option: str = "-o", *, suffixes=None, figure: bool = False) -> Path | None:
        """Check the output *path* (given by *option*) and reserve its temporary; None (option not given) is
        ignored.  Returns the temporary."""
        if path is None or path == "":
            return None
        if self._closed:
            raise RuntimeError("this OutputSet is already committed or discarded")
        path = str(path)
        if figure:
            fmt = _figure_format(path)
            formats = figure_formats()
            if fmt not in formats:
                raise ValueError(f"{option} {path!r}: matplotlib cannot write .{fmt} files; use one of "
                                 + ", ".join(f".{f}" for f in formats))
        if suffixes is not None:
            suffix = Path(path).suffix.lower()
            if suffix not in suffixes:
                raise ValueError(f"{option} {path!r}: the file name must end in "
                                 + " or ".join(suffixes) + f", got {suffix or 'no suffix'!r}")
        _check_output(path, force=self.force, inputs=self.inputs, others=list(self._temps), option=option)
        remove_stale_temporaries(path)
        self._temps[path] = self._reserve(Path(path))
        self._options[path] = option
        return self._temps[path]

    @staticmethod
    def _reserve(path: Path, extra: str = "") -> Path:
        base = path.with_name(f".{path.name}{TEMP_MARKER}{os.getpid()}")
        for k in range(1000):
            tmp = base.with_name(base.name + (f".{k}" if k else "") + extra + path.suffix)
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                continue
            os.close(fd)
            return tmp
        raise FileExistsError(f"cannot create a temporary file beside {str(path)!r}")  # pragma: no cover

    @property
    def paths(self) -> list[str]:
        """The outputs registered, in order."""
        return list(self._temps)

    def temp(self, path) -> Path:
        """The temporary a writer writes the output *path* to (registered with :meth:`add`)."""
        try:
            return self._temps[str(path)]
        except KeyError:
            raise KeyError(f"output {str(path)!r} was not registered with OutputSet.add") from None

    # -- writers
    def write_text(self, path, text: str | bytes) -> Path:
        tmp = self.temp(path)
        if isinstance(text, bytes):
            tmp.write_bytes(text)
        else:
            tmp.write_text(text, encoding="utf-8")
        return tmp

    def write_json(self, path, obj) -> Path:
        return self.write_text(path, _json_text(obj))

    def save_figure(self, path, fig) -> Path:
        """Save a matplotlib figure to the output *path* (format from its name, png without a suffix); closes it."""
        import matplotlib.pyplot as plt

        tmp = self.temp(path)
        try:
            fig.savefig(tmp, dpi=120, bbox_inches="tight", format=_figure_format(path))
        finally:
            plt.close(fig)
        return tmp

    # -- the end
    def discard(self) -> None:
        """Remove every temporary; no output of this run is written."""
        self._closed = True
        for tmp in self._temps.values():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def commit(self) -> list[Path]:
        """Rename every temporary onto its output; on any failure (or signal) undo the renames already made."""
        if self._closed:
            raise RuntimeError("this OutputSet is already committed or discarded")
        done: list[tuple[str, Path | None]] = []
        backups: list[Path] = []
        try:
            for path, tmp in self._temps.items():
                check_output_target(path, force=self.force)  # still absent, or (with --force) a regular file
                backup = None
                if keep_mode(tmp, path):
                    backup = self._reserve(Path(path), ".bak")
                    backups.append(backup)
                    try:
                        os.unlink(backup)
                        os.link(path, backup)      # the old file stays reachable until the set is written
                    except OSError:
                        try:                       # a file system without hard links: a copy instead
                            shutil.copy2(path, backup)
                        except OSError:
                            backup = None
                os.replace(tmp, path)
                done.append((path, backup))
        except BaseException:
            for path, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is not None:
                        os.replace(backup, path)
                    else:
                        os.unlink(path)
            self.discard()
            for b in backups:
                with contextlib.suppress(FileNotFoundError):
                    b.unlink()
            raise
        self._closed = True
        for b in backups:
            with contextlib.suppress(FileNotFoundError):
                b.unlink()
        return [Path(p) for p in self._temps]

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._closed:
            return False
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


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
    from .._util import parse_order_range

    return parse_order_range(text, "--orders")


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


def check_delays(delays, data, path, option: str = "--delays") -> None:
    """Refuse dead times (in samples; a number, a list or a matrix as :func:`parse_delays` gives them) that are
    not shorter than the longest segment of the log *path*: a usage error naming the option and the record."""
    if delays is None or isinstance(delays, str):
        return
    d = np.asarray(delays, dtype=float)
    if d.size == 0:
        return
    if np.any(d < 0):
        raise ValueError(f"{option}: dead times must be >= 0 samples, got {np.asarray(delays).tolist()}")
    segments = getattr(data, "segments", None) or [(0, data.n_samples)]
    n = max(int(seg[1]) - int(seg[0]) for seg in segments)
    if d.max() >= n:
        raise ValueError(f"{option}: a dead time of {int(d.max())} samples is longer than the record of {path} "
                         f"({n} samples{' in its longest segment' if len(segments) > 1 else ''}); give a "
                         f"shorter delay")


def read_for_selection(args, outputs: OutputSet | None = None):
    """The options of :func:`add_structure_args` parsed and the log read (means removed unless ``--detrend
    none``): ``(raw, data, orders, delays, feedthrough)``.  Without *outputs* (the command's :class:`OutputSet`,
    which has checked them), the outputs are checked here before any work."""
    from .._preprocess import remove_means

    orders = parse_orders(args.orders)
    delays = parse_delays(args.delays, allow_auto=True)
    feedthrough = parse_feedthrough(args.feedthrough)
    if outputs is None:
        refuse_existing(getattr(args, "output", None), args.plot, args.json, force=args.force,
                        inputs=[args.data, args.validation])
    raw = load_data(args)
    check_delays(delays, raw, args.data)
    return raw, (remove_means(raw) if args.detrend == "means" else raw), orders, delays, feedthrough


def delay_hint(args) -> str:
    """What to change when an estimation with the command line's ``--delays`` fails on the log (for
    :func:`working_on`); empty without explicit delays."""
    d = getattr(args, "delays", None)
    if d is not None and str(d).strip().lower() not in ("auto", "none"):
        return f"; with --delays {d} too few samples may remain: give a shorter delay or a lower order"
    return ""


def run_selection(args, raw, data, orders, delays, feedthrough, *, n_repeat: int = 1):
    """:func:`sysid.select_order` with the command line's options (a ``--validation`` log preprocessed like the
    estimation log; its warnings are in the result's notes, which the commands print)."""
    import warnings

    from ..estimation import select_order

    val = load_validation(args, raw, data) if args.validation else None
    criterion = "validation" if val is not None and args.criterion == "holdout" else args.criterion
    where = {"holdout": "the held-out last third of the log", "cv": "cross-validation folds",
             "validation": "the validation log"}.get(criterion, f"the {criterion} criterion")
    echo(f"choosing structure and order on {where} ({data.n_samples} samples, {data.n_inputs} inputs, "
         f"{data.n_outputs} outputs) ...", flush=True)
    with warnings.catch_warnings(), working_on(args.data, hint=delay_hint(args)):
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
