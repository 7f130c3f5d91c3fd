#!/usr/bin/env python
"""Speed of the default uncertainty weight (``sysid.uncertainty_weight``, what ``sysid uncertainty`` runs) on a
1000-sample SISO record: the DaISy dryer shipped in ``datasets/``, its means removed, with the automatic model of
``sysid.select_order`` fitted on the same record.

Timed: the default weight (method "shaped": Smith-Doyle envelope, shape fit, certified invalidation with that
shape, the initial state admitted when the record does not start at rest, the cover), median of ``--repeat`` runs,
and as a baseline the model's free-run simulation on the record (``sysid._lti.simulate``) in the same process;
the ratio is printed.  Target: <= 10 s.  Prints the figures and writes JSON (default
``out/bench/uncertainty.json``).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench/uncertainty.py [--repeat 5]
"""
from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse
import statistics
import time
import warnings

import numpy as np

import sysid
from _provenance import provenance, write_result

TARGET_S = 10.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default="out/bench/uncertainty.json")
    args = ap.parse_args(argv)
    data = sysid.remove_means(sysid.datasets.load("dryer"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = sysid.select_order(data).model
    times, base = [], []
    res = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        sysid._lti.simulate(model, np.asarray(data.u))
        base.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        res = sysid.uncertainty_weight(model, data)
        times.append(time.perf_counter() - t0)
    med, bmed = statistics.median(times), statistics.median(base)
    print(res.summary())
    print(f"dryer, {data.n_samples} samples: uncertainty_weight median {med:.2f} s over {args.repeat} runs "
          f"(min {min(times):.2f}, max {max(times):.2f}); simulation baseline {1e3 * bmed:.2f} ms, ratio "
          f"x{med / bmed:.0f}; target <= {TARGET_S:g} s: {'met' if med <= TARGET_S else 'NOT met'}")
    out = {"record": "dryer", "n_samples": data.n_samples, "median_s": med, "times_s": times,
           "baseline_median_s": bmed, "ratio": med / bmed, "target_s": TARGET_S, "met": med <= TARGET_S,
           "gamma_min": res.gamma_min, "noise_bound": res.noise_bound, "provenance": provenance()}
    write_result(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
