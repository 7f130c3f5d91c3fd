#!/usr/bin/env python
"""Benchmark of GOBF estimation with automatic poles (issue 4) on the peer-benchmark recipe.

Recipe (re-created here, nothing imported from the shared folder): the paper's eq. (19) plant ZOH-discretised at
dt = 60 s; two independent +-1 random binary inputs held 5 samples; white output noise at 10 % of each noise-free
output's standard deviation; seed = N (as the peer benchmark).  Error: relH2 = sqrt(sum ||G_hat - G||_F^2 /
sum ||G||_F^2) over 50 log-spaced omega in [1e-4, 0.05] rad/s against the true discrete response.

Printed and written to JSON (default ``out/bench/estimation.json``): relH2, the chosen poles per input, time
(median of ``--repeat`` runs, one BLAS thread), peak traced memory (tracemalloc, separate run), the time ratio to a
plain numpy least-squares MIMO ARX(4) in the same process, and with ``--big N`` the peak RSS of one estimation on
N samples in a child process (memory linearity; N = 1e6 must stay under 1 GB).  With ``--seeds K`` relH2 is also
measured on K realisations (seeds N, N + 1, ..., N + K - 1; the first is the peer benchmark's) and their median
reported: one realisation says little about an estimator whose error is at the statistical limit.

    python scripts/bench/estimation.py [--ns 2000,20000] [--repeat 3] [--seeds 1] [--big 1000000] [--json PATH]
"""
import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse
import json
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import control
import numpy as np

import sysid

W = np.logspace(-4, np.log10(0.05), 50)
TARGETS = {2000: 0.010, 20000: 0.003}


def true_model():
    return control.sample_system(control.ss(sysid.paper.plant()), 60.0, method="zoh")


def make_data(N, seed, Gd):
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-1.0, 1.0], size=(-(-N // 5), 2)), 5, axis=0)[:N]
    y0 = sysid._lti.simulate(Gd, u)
    y = y0 + rng.standard_normal(y0.shape) * (0.10 * y0.std(axis=0))
    return u, y


def numpy_arx4(u, y):
    """Reference: full-polynomial MIMO ARX, na = nb = 4, one plain lstsq (as the peer benchmark)."""
    na = nb = 4
    N = len(y)
    n0 = max(na, nb)
    Phi = np.hstack([y[n0 - k:N - k] for k in range(1, na + 1)] + [u[n0 - k:N - k] for k in range(1, nb + 1)])
    return np.linalg.lstsq(Phi, y[n0:], rcond=None)[0]


def rel_h2(model, G_true):
    G = sysid._lti.freqresp(model, W)
    return float(np.sqrt(np.sum(np.abs(G - G_true) ** 2) / np.sum(np.abs(G_true) ** 2)))


def run_once(u, y):
    data = sysid.IOData(y=y, u=u, dt=60.0, inputs=["u1", "u2"], outputs=["y1", "y2"])
    return sysid.estimate_obf(data)


def big_child(N):
    """Entry of the child process: one estimation on N samples, print peak RSS [MB]."""
    import resource

    Gd = true_model()
    u, y = make_data(N, N, Gd)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    res = run_once(u, y)
    t = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"N": N, "peak_rss_mb": peak, "rss_before_mb": base, "time_s": t,
                      "relH2": rel_h2(res.model, sysid._lti.freqresp(Gd, W)), "n_poles": res.n_poles}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ns", default="2000,20000")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=1, help="realisations for the relH2 median (seeds N, N+1, ...)")
    ap.add_argument("--big", type=int, default=0, help="also measure peak RSS at this N in a child process")
    ap.add_argument("--json", default="out/bench/estimation.json")
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        big_child(a.child)
        return 0
    Gd = true_model()
    G_true = sysid._lti.freqresp(Gd, W)
    print(f"loadavg {open('/proc/loadavg').read().split()[:3]}, BLAS threads {os.environ['OPENBLAS_NUM_THREADS']}")
    rows = []
    for N in [int(v) for v in a.ns.split(",")]:
        u, y = make_data(N, N, Gd)
        times, res = [], None
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            res = run_once(u, y)
            times.append(time.perf_counter() - t0)
        arx = []
        for _ in range(max(5, a.repeat)):
            t0 = time.perf_counter()
            numpy_arx4(u, y)
            arx.append(time.perf_counter() - t0)
        tracemalloc.start()
        run_once(u, y)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        t_med, arx_med = float(np.median(times)), float(np.median(arx))
        row = {"N": N, "relH2": rel_h2(res.model, G_true), "target_relH2": TARGETS.get(N),
               "time_s": t_med, "times_s": times, "arx4_time_s": arx_med, "ratio_to_arx4": t_med / arx_med,
               "peak_traced_mb": peak / 2**20, "n_poles": res.n_poles, "iterations": res.n_iterations,
               "poles": [[[float(p.real), float(p.imag)] for p in ps] for ps in res.poles],
               "fit_percent": res.fit_percent.tolist()}
        if a.seeds > 1:
            errs = [row["relH2"]]
            for seed in range(N + 1, N + a.seeds):
                u_s, y_s = make_data(N, seed, Gd)
                errs.append(rel_h2(run_once(u_s, y_s).model, G_true))
            row.update(relH2_seeds=errs, relH2_median=float(np.median(errs)),
                       relH2_quartiles=[float(np.percentile(errs, 25)), float(np.percentile(errs, 75))])
            print(f"N={N:6d}  relH2 over {a.seeds} seeds: median {row['relH2_median']:.4f}, quartiles "
                  f"{row['relH2_quartiles'][0]:.4f}-{row['relH2_quartiles'][1]:.4f} (target {TARGETS.get(N)})",
                  flush=True)
        rows.append(row)
        print(f"N={N:6d}  relH2={row['relH2']:.4f} (target {row['target_relH2']})  time={t_med:.3f} s "
              f"(x{row['ratio_to_arx4']:.0f} numpy ARX(4) = {arx_med * 1e3:.1f} ms)  peak traced "
              f"{row['peak_traced_mb']:.1f} MB  poles/input {res.n_poles}  LM iterations {res.n_iterations}",
              flush=True)
    big = None
    if a.big:
        out = subprocess.run([sys.executable, __file__, "--child", str(a.big)], capture_output=True, text=True,
                             check=True, env=dict(os.environ))
        big = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"N={big['N']}: peak RSS {big['peak_rss_mb']:.0f} MB (process before estimation "
              f"{big['rss_before_mb']:.0f} MB), time {big['time_s']:.1f} s, relH2 {big['relH2']:.4f}")
    path = Path(a.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": "estimation", "results": rows, "big": big,
                                "loadavg": open("/proc/loadavg").read().split()[:3]}, indent=1) + "\n")
    print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
