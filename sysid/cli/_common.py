"""Options and helpers shared by the sub-commands (data loading, output files, plots)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .._util import atomic_path, atomic_write

__all__ = ["add_data_args", "load_data", "add_output_args", "write_text_output", "write_json_output",
           "save_figure", "split_names", "refuse_existing", "parse_delays", "parse_floats"]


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


def refuse_existing(*paths, force: bool) -> None:
    """Before any work: refuse outputs that exist unless *force* (None entries are options not given)."""
    if force:
        return
    for path in paths:
        if path and Path(path).exists():
            raise FileExistsError(f"output {str(path)!r} exists; pass --force to overwrite it")


def parse_delays(text: str | None):
    """``--delays 3`` -> 3, ``--delays 3,0`` -> [3, 0] (samples); None stays None."""
    if text is None:
        return None
    try:
        delays = [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--delays must be integers (samples), got {text!r}") from None
    return delays[0] if len(delays) == 1 else delays


def parse_floats(text: str, what: str) -> list[float]:
    """``"1,2.5"`` -> ``[1.0, 2.5]``; the error names the option *what*."""
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{what} must be comma-separated numbers, got {text!r}") from None
