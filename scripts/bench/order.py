#!/usr/bin/env python
"""Benchmark of GOBF order selection (issue 5): a scan over ten orders against single fits.

On a simulated 2x2 plant of known order (two poles per input, GBN inputs, 5 % output noise, N = 3000) this times
``select_order(data, orders=range(1, 11))`` and single automatic fits ``estimate_obf(data)`` and fixed-order fits
``estimate_obf(data, n_poles=n)``, in the same process with one BLAS thread (medians of ``--repeat`` runs), and
prints the ratio scan / single fit (target of issue 5: about 3 or less) and the order each criterion picks.
JSON to ``out/bench/order.json`` (``--json PATH``).

Measured (2 shared cores, load about 2, one BLAS thread, 5 repeats): scan 0.46 s; automatic fit 0.06 s (ratio
8.2); fixed-order fit n_poles=2 0.05 s (ratio 8.8); n_poles=10 0.26 s (ratio 1.7).  Every criterion picks 2.

    python scripts/bench/order.py [--n 3000] [--repeat 3] [--json PATH]
"""
import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse
import json
import sys
import time
from pathlib import Path

import control
import numpy as np

import sysid


def make_data(n, seed=1):
    A = np.diag([0.9, 0.6, 0.8, 0.5])
    B = np.array([[1, 0], [1, 0], [0, 1], [0, 1.0]])
    C = np.array([[0.1, 0.3, 0.2, -0.4], [-0.2, 0.5, 0.1, 0.3]])
    G = control.ss(A, B, C, 0, 1.0)
    rng = np.random.default_rng(seed)
    u = sysid.gbn(n, 2, p_switch=0.2, rng=rng)
    y0 = sysid._lti.simulate(G, u)
    y = y0 + 0.05 * y0.std(axis=0) * rng.standard_normal(y0.shape)
    return sysid.IOData(y=y, u=u, dt=1.0)


def median_time(fn, repeat):
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), ts, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default="out/bench/order.json")
    a = ap.parse_args()
    data = make_data(a.n)
    print(f"loadavg {open('/proc/loadavg').read().split()[:3]}, BLAS threads {os.environ['OPENBLAS_NUM_THREADS']}")
    t_scan, ts_scan, sel = median_time(lambda: sysid.select_order(data, orders=range(1, 11)), a.repeat)
    t_auto, ts_auto, res = median_time(lambda: sysid.estimate_obf(data), a.repeat)
    t_fix, ts_fix, _ = median_time(lambda: sysid.estimate_obf(data, n_poles=2), a.repeat)
    t_top, ts_top, _ = median_time(lambda: sysid.estimate_obf(data, n_poles=10), a.repeat)
    t = sel.table
    picks = {c: int(t["order"][int(np.argmin(t[c]))]) for c in ("foe", "aic", "aicc", "bic", "mdl")}
    out = {"benchmark": "order", "n_samples": a.n, "true_order": 2, "scan_orders": list(range(1, 11)),
           "scan_time_s": t_scan, "auto_fit_time_s": t_auto, "fixed_order_fit_time_s": t_fix,
           "ratio_scan_to_auto_fit": t_scan / t_auto, "ratio_scan_to_fixed_fit": t_scan / t_fix,
           "fixed_order10_fit_time_s": t_top, "ratio_scan_to_order10_fit": t_scan / t_top,
           "picks": picks, "auto_fit_orders": res.n_poles, "times": {"scan": ts_scan, "auto": ts_auto,
                                                                      "fixed": ts_fix,
                                                                      "order10": ts_top},
           "loadavg": open("/proc/loadavg").read().split()[:3]}
    print(f"scan of 10 orders: {t_scan:.2f} s; single automatic fit {t_auto:.2f} s (ratio {t_scan / t_auto:.2f}); "
          f"fixed-order fit n_poles=2 {t_fix:.2f} s (ratio {t_scan / t_fix:.2f}), n_poles=10 {t_top:.2f} s "
          f"(ratio {t_scan / t_top:.2f})")
    print(f"orders picked (true 2): {picks}; automatic fit chose {res.n_poles}")
    path = Path(a.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
