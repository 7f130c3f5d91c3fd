"""``sysid info FILE ...``: what a plant log holds (columns, units, ranges, missing cells, sampling)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("info", help="print what a log holds", description="Print the columns, units, numeric "
                       "ranges, missing cells and sampling of one or more plant logs.")
    p.add_argument("files", nargs="+", help="plant logs (CSV or whitespace-separated text)")
    p.add_argument("--time", help="time column (default: a column named like time/date/stamp)")
    p.add_argument("--delimiter", help="column delimiter (default: sniffed)")
    p.add_argument("--no-header", action="store_true", help="the files have no header row")
    p.add_argument("--dayfirst", action="store_true", help="timestamps are day-first")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._io import inspect_csv
    from ._common import check_inputs, echo, reading

    check_inputs(*args.files)
    for k, f in enumerate(args.files):
        with reading(f, "log", usage_errors=True):
            info = inspect_csv(f, time=args.time, delimiter=args.delimiter,
                               header=None if args.no_header else "infer", dayfirst=True if args.dayfirst else None)
        if k:
            echo()
        echo(info.summary())
    return 0
