"""``sysid batch fit LOGS... --config campaign.toml --out results/``: identify a fleet of plant logs on Dask.

Every log goes through the chain of ``sysid fit`` (and, with an ``[uncertainty]`` table, ``sysid uncertainty``) as
the configuration says (docs/batch.md); the logs run in parallel on an embedded local Dask cluster (``--workers N``,
bound to the loopback interface unless ``--host`` says otherwise) or on an existing cluster (``--scheduler
tcp://host:8786``, whose workers must see the logs and the output folder).  Each log's model, weight and row are
written whole into ``OUT/<log>-<key>/``; ``OUT/summary.csv`` holds the table printed at the end.  A log that fails
gives an error row and the batch goes on; ``--resume`` continues a stopped batch without refitting what is
finished.  Exit code 0 when every log succeeded, 1 when some failed (their reasons are in the table).
"""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["register"]

_DESCRIPTION = __doc__.split("\n\n")[0].strip("`").replace("``", "")


def register(subparsers) -> None:
    p = subparsers.add_parser("batch", help="identify many logs in parallel (Dask)",
                              description="Batch identification of many plant logs on Dask.")
    sub = p.add_subparsers(dest="batch_command", metavar="ACTION")
    f = sub.add_parser("fit", help="fit a model (and optionally an uncertainty weight) to every log",
                       description=__doc__.split("\n\n")[1])
    f.add_argument("logs", nargs="+", help="plant logs (CSV)")
    f.add_argument("--config", required=True, help="campaign configuration (TOML; docs/batch.md)")
    f.add_argument("--out", required=True, help="output folder (created if missing)")
    where = f.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786), or 'serial' to "
                                           "run in this process")
    where.add_argument("--workers", type=int, help="worker processes of the local cluster (default: the cores)")
    f.add_argument("--host", default="127.0.0.1",
                   help="interface the local cluster binds to (default 127.0.0.1, the loopback)")
    f.add_argument("--timeout", type=float, default=10.0,
                   help="seconds the scheduler has to answer (default 10)")
    f.add_argument("--resume", action="store_true",
                   help="continue an earlier run in OUT: logs finished there are not fitted again")
    f.add_argument("--force", action="store_true",
                   help="run although OUT holds results of an earlier run (they are replaced log by log)")
    f.add_argument("--no-progress", action="store_true", help="no progress bar")
    f.set_defaults(func=run_fit)
    p.set_defaults(func=lambda args: _no_action(p))


def _no_action(p) -> int:
    p.print_help(sys.stderr)
    return 2


def _holds_results(out: Path) -> bool:
    from ..batch._fit import RESULT_FILE, SUMMARY_FILE

    if not out.is_dir():
        return False
    if (out / SUMMARY_FILE).exists():
        return True
    return any((d / RESULT_FILE).exists() for d in out.iterdir() if d.is_dir())


def _precheck(args) -> None:
    from ._common import check_inputs

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if not args.timeout > 0:
        raise ValueError(f"--timeout must be > 0 s, got {args.timeout}")
    check_inputs(args.config, *args.logs)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {args.out!r} exists and is not a folder")
    if not out.exists() and not out.parent.is_dir():
        raise FileNotFoundError(f"--out: the folder {str(out.parent)!r} that should hold {out.name!r} does not exist")
    if _holds_results(out) and not (args.resume or args.force):
        raise FileExistsError(f"--out {args.out!r} holds the results of an earlier run; pass --resume to continue it "
                              "or --force to redo it")
    for p in args.logs:
        if Path(p).resolve().parent == out.resolve():
            raise ValueError(f"log {p!r} lies inside the output folder {args.out!r}; keep logs and results apart")


def _table_text(df) -> str:
    import pandas as pd

    from ._common import printable

    cols = [c for c in ("log", "status", "structure", "order", "fit_mean", "gamma_min", "t_total") if c in df]
    show = df[cols].copy()
    for c in ("fit_mean", "gamma_min", "t_total"):
        if c in show:
            show[c] = pd.to_numeric(show[c], errors="coerce").map(lambda v: "" if v != v else f"{v:.3g}")
    show["reason"] = df["reason"].fillna("").map(lambda r: printable(r if len(r) <= 70 else r[:67] + "..."))
    show["log"] = show["log"].map(printable)
    show = show.rename(columns={"fit_mean": "fit %", "t_total": "time [s]"})
    return show.fillna("").to_string(index=False)


def run_fit(args) -> int:
    from ..batch import fit_many, load_config

    _precheck(args)
    config = load_config(args.config)  # before any cluster starts: a bad key fails at once
    client = args.scheduler
    n = len(args.logs)
    print(f"{n} log{'s' if n != 1 else ''} to fit, results in {args.out}", flush=True)
    progress = None if args.no_progress or client == "serial" else "dask"
    if client == "serial" and not args.no_progress:
        count = [0]

        def progress(row):
            count[0] += 1
            print(f"[{count[0]}/{n}] {row['log']}: {row['status']} {row.get('reason') or ''}".rstrip(), flush=True)

    df = fit_many(args.logs, config, client=client, out=args.out, resume=args.resume, workers=args.workers,
                  host=args.host, timeout=args.timeout, progress=progress, say=lambda text: print(text, flush=True))
    print(_table_text(df))
    n_err = int((df["status"] != "ok").sum())
    n_res = int(df["resumed"].sum())
    print(f"{n - n_err} of {n} logs fitted" + (f" ({n_res} taken from the earlier run)" if n_res else "")
          + (f", {n_err} failed" if n_err else "") + f"; summary written to {Path(args.out) / 'summary.csv'}")
    return 1 if n_err else 0

