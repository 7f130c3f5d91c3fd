#!/usr/bin/env python
"""Benchmark of batch identification on Dask (sysid.batch.fit_many): speed-up on two workers, per-task overhead,
and bit-for-bit agreement with the serial API.

Recipe: 32 logs of the estimation benchmark (scripts/bench/estimation.py: the paper's eq. (19) plant ZOH-sampled
at 60 s, two +-1 random binary inputs held 5 samples, 10 % white output noise), N = 20000 samples each, seeds
0..31, written as CSV files.  Each log is read, its means removed and a GOBF model fitted with two poles per input
(``order = 2``; ``--auto`` uses the automatic path instead).  In one process:

* the serial API (read_csv, remove_means, estimate_obf per log, one after the other) -- the reference models;
* fit_many on its embedded local cluster with 1 worker, then with 2 workers (started before the clock starts);

each ``--repeat`` times (median).  Printed and written to JSON (default ``out/bench/batch.json``): wall times, the
speed-up of 2 workers over 1 (target >= 1.7 on a 2-core machine), the per-task overhead (wall time of the 1-worker
batch minus the sum of its tasks' own times, per task) and whether every model equals the serial API's bit for bit.

    python scripts/bench/batch.py [--logs 32] [--n 20000] [--repeat 3] [--auto] [--json PATH]
"""
import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse
import contextlib
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import control
import numpy as np

import sysid
from sysid.batch import fit_many, load_config, model_digest, open_client

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _provenance import provenance, write_result  # noqa: E402

TARGET_SPEEDUP = 1.7


def write_logs(folder: Path, n_logs: int, N: int) -> list[str]:
    Gd = control.sample_system(control.ss(sysid.paper.plant()), 60.0, method="zoh")
    paths = []
    for seed in range(n_logs):
        rng = np.random.default_rng(seed)
        u = np.repeat(rng.choice([-1.0, 1.0], size=(-(-N // 5), 2)), 5, axis=0)[:N]
        y0 = sysid._lti.simulate(Gd, u)
        y = y0 + rng.standard_normal(y0.shape) * (0.10 * y0.std(axis=0))
        p = folder / f"log{seed:02d}.csv"
        sysid.write_csv(p, sysid.IOData(y=y, u=u, dt=60.0, inputs=["u1", "u2"], outputs=["y1", "y2"]))
        paths.append(str(p))
    return paths


def serial_api(paths, config) -> tuple[float, list[str]]:
    """The reference: the public functions called one log after the other in this process."""
    t0 = time.perf_counter()
    digests = []
    for p in paths:
        data = sysid.remove_means(sysid.read_csv(p, inputs=config["inputs"], outputs=config["outputs"], time="time"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if config["order"] == "auto":
                res = sysid.select_order(data, config["orders"], criterion=config["criterion"]).result
            else:
                res = sysid.estimate_obf(data, n_poles=config["order"])
        digests.append(model_digest(res.model))
    return time.perf_counter() - t0, digests


def batch(paths, config, client) -> tuple[float, object]:
    t0 = time.perf_counter()
    df = fit_many(paths, config, client=client)
    return time.perf_counter() - t0, df


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", type=int, default=32)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--auto", action="store_true", help="automatic path (criterion aic, orders 1-4) per log")
    ap.add_argument("--json", default="out/bench/batch.json")
    args = ap.parse_args(argv)
    config = load_config({"inputs": ["u1", "u2"], "outputs": ["y1", "y2"], "time": "time",
                          **({"order": "auto", "criterion": "aic", "orders": "1-4"} if args.auto else {"order": 2})})
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_logs(Path(tmp), args.logs, args.n)
        size = sum(os.path.getsize(p) for p in paths)
        print(f"{args.logs} logs of {args.n} samples ({size / 1e6:.0f} MB), "
              f"{'automatic path' if args.auto else 'order 2'}; {args.repeat} repetitions", flush=True)
        t_serial, t1, t2, overhead, same = [], [], [], [], True
        ref = None
        with contextlib.ExitStack() as stack:
            # the embedded clusters fit_many starts by default (sysid.batch.open_client), started before the clock
            clients = {w: stack.enter_context(open_client(None, workers=w)) for w in (1, 2)}
            for w, c in clients.items():
                fit_many(paths[:w], config, client=c)                   # workers import the package: not timed
            for k in range(args.repeat):
                ts, digests = serial_api(paths, config)
                t_serial.append(ts)
                ref = ref or digests
                same &= digests == ref
                for w, times in ((1, t1), (2, t2)):
                    tw, df = batch(paths, config, clients[w])
                    times.append(tw)
                    ok = bool((df["status"] == "ok").all())
                    same &= ok and list(df["model_hash"]) == ref
                    if w == 1:
                        overhead.append((tw - float(df["t_total"].sum())) / len(paths))
                print(f"  run {k + 1}: serial API {ts:.2f} s, 1 worker {t1[-1]:.2f} s, 2 workers {t2[-1]:.2f} s",
                      flush=True)
    med = {name: statistics.median(v) for name, v in (("serial_api", t_serial), ("workers_1", t1), ("workers_2", t2))}
    speedup = med["workers_1"] / med["workers_2"]
    result = {"logs": args.logs, "n": args.n, "repeat": args.repeat, "path": "auto" if args.auto else "order 2",
              "median_s": med, "runs_s": {"serial_api": t_serial, "workers_1": t1, "workers_2": t2},
              "speedup_2_over_1": speedup, "speedup_target": TARGET_SPEEDUP,
              "batch_1_worker_over_serial_api": med["workers_1"] / med["serial_api"],
              "overhead_per_task_s": statistics.median(overhead), "identical_models": bool(same),
              "cores": os.cpu_count(), **provenance()}
    print(f"median: serial API {med['serial_api']:.2f} s, 1 worker {med['workers_1']:.2f} s "
          f"({result['batch_1_worker_over_serial_api']:.2f}x the serial API), 2 workers {med['workers_2']:.2f} s")
    print(f"speed-up 2 workers / 1 worker: {speedup:.2f} (target >= {TARGET_SPEEDUP}) "
          f"{'met' if speedup >= TARGET_SPEEDUP else 'NOT met'}")
    print(f"per-task overhead (1 worker): {1e3 * result['overhead_per_task_s']:.1f} ms")
    print(f"models identical to the serial API, bit for bit: {same}")
    write_result(args.json, result)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
