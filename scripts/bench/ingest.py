#!/usr/bin/env python
"""Ingestion of large logs: ``sysid info``, ``sysid.read_csv`` and ``sysid fit`` on a long 2x2 log, a wide log.

Generated in a temporary directory (removed at the end):

* the long log: ``--rows`` rows (default 10^7) of ISO timestamps at 1 s and two inputs (random binary) and two
  outputs (a first-order 2x2 plant plus noise), fixed-point numbers with 4 decimals (52 bytes a row);
* the wide log: ``--columns`` columns (default 40 000) of numbers, ``--wide-rows`` rows;
* a 10 MiB file of one line without line end.

Each measurement runs in its own child process; its wall time and peak RSS (``ru_maxrss`` from ``os.wait4`` of
that child) are recorded.  Baseline in the same run: ``pandas.read_csv(path)`` with pandas' defaults on the same
files (it keeps the timestamps as text; ``parse_dates`` is timed too, for information).  Targets: on the long log
peak RSS <= 3x the file size for ``sysid info`` and ``sysid fit`` and ``sysid info`` <= 10 s, the read <= 2x the
baseline's time; the wide log read in <= 2 s; the one-line file answered (any exit code) in a few seconds.

``sysid fit`` runs the default automatic path unless ``--fit-args`` says otherwise; ``--skip-fit`` leaves it out.
Its time and memory are mostly the estimator's (the read alone is measured separately as ``read_csv``); its
address space is capped (``--fit-memory-gb``, default 8) so that it fails with MemoryError rather than exhaust a
shared machine: on 10^7 rows the delay estimation of the automatic path builds dense lagged regressors and their
QR factors (tens of GB).

    .venv/bin/python scripts/bench/ingest.py [--rows 10000000] [--columns 40000] [--skip-fit] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _provenance import provenance  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


# ------------------------------------------------------------------------------------------------ the files
def _fixed(v: np.ndarray, decimals: int = 4) -> np.ndarray:
    """Text of |v| < 10 as a (n, decimals + 3) byte matrix: sign, digit, point, decimals."""
    v = np.clip(v, -9.9999, 9.9999)
    q = np.rint(np.abs(v) * 10 ** decimals).astype(np.int64)
    out = np.empty((len(v), decimals + 3), np.uint8)
    out[:, 0] = np.where(v < 0, ord("-"), ord("+"))
    out[:, 2] = ord(".")
    for k in range(decimals, -1, -1):  # digits from the last decimal up
        out[:, 1 if k == 0 else 2 + k] = q % 10 + ord("0")
        q //= 10
    return out


def write_long_log(path: Path, n: int, seed: int = 0) -> None:
    """ISO timestamps at 1 s, u1, u2 (random binary), y1, y2 (first-order 2x2 plant plus noise)."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    start = np.datetime64("2024-01-01T00:00:00")
    plant = [(0.02, 0.98, 0), (0.01, 0.99, 1), (-0.01, 0.99, 0), (0.03, 0.97, 1)]  # (gain, pole, input)
    state = [np.zeros(1) for _ in plant]
    with open(path, "wb") as f:
        f.write(b"time,u1 [%],u2 [%],y1 [degC],y2 [bar]\n")
        for a in range(0, n, 1_000_000):
            m = min(1_000_000, n - a)
            u = np.where(rng.random((m, 2)) < 0.5, -1.0, 1.0)
            resp = []
            for k, (g, p, i) in enumerate(plant):
                r, state[k] = signal.lfilter([g], [1, -p], u[:, i], zi=state[k])
                resp.append(r)
            y1 = resp[0] + resp[1] + 0.01 * rng.standard_normal(m)
            y2 = resp[2] + resp[3] + 0.01 * rng.standard_normal(m)
            stamps = np.datetime_as_string(start + np.arange(a, a + m).astype("timedelta64[s]"), unit="s")
            comma = np.full((m, 1), ord(","), np.uint8)
            parts = [stamps.astype("S19").view(np.uint8).reshape(m, 19)]
            for col in (u[:, 0], u[:, 1], y1, y2):
                parts += [comma, _fixed(col)]
            parts.append(np.full((m, 1), ord("\n"), np.uint8))
            f.write(np.hstack(parts).tobytes())


def write_wide_log(path: Path, n_columns: int, n_rows: int, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    with open(path, "w") as f:
        f.write(",".join(["time"] + [f"s{k}" for k in range(1, n_columns)]) + "\n")
        for r in range(n_rows):
            f.write(",".join([str(r)] + [f"{v:.4f}" for v in rng.standard_normal(n_columns - 1)]) + "\n")


# ------------------------------------------------------------------------------------------------ measuring
def measure(name: str, cmd: list[str], workdir: Path, timeout: float, memory_limit: float | None = None) -> dict:
    """Wall time, peak RSS and exit code of *cmd* run as a child process (its address space capped at
    *memory_limit* bytes if given, so that a run needing more fails with MemoryError instead of starving the
    machine)."""
    out = workdir / f"{name}.out"

    def cap():
        if memory_limit:
            resource.setrlimit(resource.RLIMIT_AS, (int(memory_limit), int(memory_limit)))

    with open(out, "wb") as fh:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=workdir, preexec_fn=cap)
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() - t0 > timeout:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.02)
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    text = out.read_text(errors="replace")
    res = dict(seconds=wall, peak_rss_mb=usage.ru_maxrss / 1024, exit_code=proc.returncode,
               timed_out=wall > timeout, last_lines=text.strip().splitlines()[-3:])
    print(f"  {name:28s} {wall:8.2f} s  {res['peak_rss_mb']:8.0f} MB  exit {proc.returncode}"
          + ("  TIMED OUT" if res["timed_out"] else ""), flush=True)
    return res


def python(code: str, *args) -> list[str]:
    return [PY, "-c", code, *map(str, args)]


def sysid_cli(*args) -> list[str]:
    return [PY, "-m", "sysid.cli", *map(str, args)]


PANDAS = "import sys, pandas as pd; df = pd.read_csv(sys.argv[1]); print(df.shape)"
PANDAS_DATES = "import sys, pandas as pd; df = pd.read_csv(sys.argv[1], parse_dates=['time']); print(df.shape)"
READ = ("import sys, time, sysid; t = time.perf_counter(); d = sysid.read_csv(sys.argv[1], "
        "inputs=sys.argv[2].split(','), outputs=sys.argv[3].split(','), time='time'); "
        "print(d.n_samples, d.dt); print(f'read_csv {time.perf_counter() - t:.3f} s')")
WRITE = ("import sys; sys.path.insert(0, sys.argv[1]); import ingest; from pathlib import Path; "
         "ingest.write_long_log(Path(sys.argv[2]), int(sys.argv[3])); "
         "ingest.write_wide_log(Path(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6]))")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=10_000_000)
    ap.add_argument("--columns", type=int, default=40_000)
    ap.add_argument("--wide-rows", type=int, default=20)
    ap.add_argument("--fit-args", default="", help="extra options for sysid fit (default: the automatic path)")
    ap.add_argument("--skip-fit", action="store_true")
    ap.add_argument("--fit-memory-gb", type=float, default=8.0,
                    help="address-space cap of the sysid fit child [GB] (default 8; 0: none)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per child process [s]")
    ap.add_argument("--json", default="out/bench/ingest.json")
    args = ap.parse_args(argv)
    env_path = str(ROOT)
    os.environ["PYTHONPATH"] = env_path + os.pathsep + os.environ.get("PYTHONPATH", "")
    res: dict = {"rows": args.rows, "columns": args.columns, "wide_rows": args.wide_rows,
                 "provenance": provenance()}
    with tempfile.TemporaryDirectory(prefix="sysid-ingest-") as tmp:
        work = Path(tmp)
        long_log, wide_log, one_line = work / "long.csv", work / "wide.csv", work / "oneline.csv"
        t = time.perf_counter()
        # written by a child: a child forked from a large parent would report the parent's pages as its peak RSS
        subprocess.run([PY, "-c", WRITE, *map(str, (Path(__file__).resolve().parent, long_log, args.rows, wide_log,
                                                    args.columns, args.wide_rows))], check=True)
        with open(one_line, "wb") as f:
            f.write(b"1," * (5 << 20))
        size = long_log.stat().st_size
        print(f"long log: {args.rows} rows, {size / 1e6:.0f} MB; wide log: {args.columns} columns x "
              f"{args.wide_rows} rows, {wide_log.stat().st_size / 1e6:.1f} MB; written in "
              f"{time.perf_counter() - t:.0f} s", flush=True)
        res["long_log_bytes"] = size
        runs = {
            "pandas_read_csv": python(PANDAS, long_log),
            "pandas_read_csv_parse_dates": python(PANDAS_DATES, long_log),
            "sysid_info": sysid_cli("info", long_log),
            "sysid_read_csv": python(READ, long_log, "u1,u2", "y1,y2"),
        }
        if not args.skip_fit:
            runs["sysid_fit"] = sysid_cli("fit", long_log, "--inputs", "u1,u2", "--outputs", "y1,y2", "--time", "time",
                                          "-o", work / "model.json", *shlex.split(args.fit_args))
        runs.update({
            "wide_pandas_read_csv": python(PANDAS, wide_log),
            "wide_sysid_read_csv": python(READ, wide_log, "s1", "s2"),
            "wide_sysid_info": sysid_cli("info", wide_log),
            "one_line_sysid_info": sysid_cli("info", one_line),
        })
        print("child process                   wall      peak RSS")
        cap = args.fit_memory_gb * 2 ** 30 or None
        res["runs"] = {name: measure(name, cmd, work, args.timeout, cap if name == "sysid_fit" else None)
                       for name, cmd in runs.items()}
    r = res["runs"]
    for name in ("sysid_read_csv", "wide_sysid_read_csv"):  # the read alone, without starting Python and importing
        inner = [ln for ln in r[name]["last_lines"] if ln.startswith("read_csv ")]
        r[name]["read_call_seconds"] = float(inner[0].split()[1]) if inner else None
    base = r["pandas_read_csv"]["seconds"]
    figures = {
        "info_seconds": r["sysid_info"]["seconds"],
        "info_rss_over_file": r["sysid_info"]["peak_rss_mb"] * 2 ** 20 / size,
        "read_rss_over_file": r["sysid_read_csv"]["peak_rss_mb"] * 2 ** 20 / size,
        "info_over_pandas": r["sysid_info"]["seconds"] / base,
        "read_over_pandas": r["sysid_read_csv"]["seconds"] / base,
        "wide_read_seconds": r["wide_sysid_read_csv"]["seconds"],
    }
    if "sysid_fit" in r:
        figures["fit_seconds"] = r["sysid_fit"]["seconds"]
        figures["fit_rss_over_file"] = r["sysid_fit"]["peak_rss_mb"] * 2 ** 20 / size
    res["figures"] = figures
    print(f"sysid info: {figures['info_seconds']:.1f} s (target <= 10), peak RSS {figures['info_rss_over_file']:.2f}x "
          f"the file (target <= 3), {figures['info_over_pandas']:.2f}x pandas' read_csv time")
    print(f"sysid.read_csv: {figures['read_over_pandas']:.2f}x pandas' read_csv time (target <= 2), peak RSS "
          f"{figures['read_rss_over_file']:.2f}x the file")
    if "fit_seconds" in figures:
        print(f"sysid fit: {figures['fit_seconds']:.1f} s, peak RSS {figures['fit_rss_over_file']:.2f}x the file")
    figures["wide_read_call_seconds"] = r["wide_sysid_read_csv"]["read_call_seconds"]
    print(f"wide log ({args.columns} columns): sysid.read_csv {figures['wide_read_seconds']:.2f} s with Python's "
          f"start and imports, {figures['wide_read_call_seconds']:.2f} s for the call (target <= 2); sysid info "
          f"{r['wide_sysid_info']['seconds']:.2f} s")
    print(f"one-line 10 MiB file: sysid info answered in {r['one_line_sysid_info']['seconds']:.2f} s with exit "
          f"code {r['one_line_sysid_info']['exit_code']}")
    from sysid._util import atomic_write

    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps(res, indent=1, default=str) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
