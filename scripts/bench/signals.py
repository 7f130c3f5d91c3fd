"""Benchmark of the test-signal generators: :func:`sysid.gbn` (with and without the realisation check),
:func:`sysid.prbs`, :func:`sysid.rbs` and :func:`sysid.multisine` on 2e5 x 2 samples.

No target in issue 3 (the figures there are statistical, tested in tests/test_signals.py); this records the cost.
Baseline in the same process: a plain vectorised Bernoulli-switch GBN (``cumsum(rng.random(n) < p) % 2``) without
checks.  Median of --repeat runs, single-threaded BLAS.

    .venv/bin/python scripts/bench/signals.py [--n 200000] [--repeat 7] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402


def baseline_gbn(n, n_inputs, p, rng):
    flips = rng.random((n, n_inputs)) < p
    flips[0] = False
    start = rng.integers(0, 2, size=n_inputs)
    return np.where((np.cumsum(flips, axis=0) + start) % 2 == 0, -1.0, 1.0)


def median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None) -> int:
    import sysid

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", default="out/bench/signals.json")
    args = ap.parse_args(argv)
    n, p = args.n, 0.0225
    cases = {
        "baseline_bernoulli_gbn": lambda: baseline_gbn(n, 2, p, np.random.default_rng(1)),
        "gbn_checked": lambda: sysid.gbn(n, 2, p_switch=p, rng=1),
        "gbn_unchecked": lambda: sysid.gbn(n, 2, p_switch=p, rng=1, check=False),
        "gbn_min_hold_5": lambda: sysid.gbn(n, 2, p_switch=p, min_hold=5, rng=1),
        "gbn_plant_test_720": lambda: sysid.gbn(720, 2, settling_time=8000, dt=60, rng=1),
        "prbs": lambda: sysid.prbs(n, 2),
        "rbs": lambda: sysid.rbs(n, 2, rng=1),
        "multisine": lambda: sysid.multisine(n, 2, band=(1e-3, 1.0)),
    }
    res = {name: median_time(fn, args.repeat) for name, fn in cases.items()}
    base = res["baseline_bernoulli_gbn"]
    print(f"n = {n} samples x 2 inputs, median of {args.repeat} runs")
    for name, t in res.items():
        print(f"  {name:24s} {t * 1e3:9.2f} ms   ratio to baseline {t / base:6.2f}")
    out = {"n_samples": n, "n_inputs": 2, "p_switch": p, "repeat": args.repeat,
           "seconds": res, "ratio_to_baseline": {k: v / base for k, v in res.items()}}
    from sysid._util import atomic_write

    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
