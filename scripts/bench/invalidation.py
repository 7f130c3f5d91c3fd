"""Benchmark of :func:`sysid.invalidate`: a 2x2 output-multiplicative invalidation of N = 3000 samples.

Target (issue 7): <= 30 s and <= 4 GB.  Data: the paper's plant eq. (19) sampled at 60 s, independent GBN inputs
(E[T_sw] = 2700 s), a known full-block Delta = 0.3 * allpass * rotation behind the model, noise with
||d||_2 = 1e-3 ||y||_2; the noise bound equals that norm.  Prints the figures, writes JSON (median of --repeat
runs; peak resident memory from the OS).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench/invalidation.py [--n 3000] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import control  # noqa: E402
import scipy.signal  # noqa: E402


def gbn(n, p_sw, rng):
    flips = rng.random(n) < p_sw
    flips[0] = False
    sign = np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0)
    return sign * (1.0 if rng.random() < 0.5 else -1.0)


def make_case(n: int, seed: int = 1, gain: float = 0.3):
    from sysid import IOData, paper
    from sysid._lti import simulate

    rng = np.random.default_rng(seed)
    dt = 60.0
    L, R = paper.scaling()
    Gs = control.sample_system(control.ss(paper.plant()), dt, method="zoh")
    Gs = control.ss(np.asarray(Gs.A), np.asarray(Gs.B) @ R, L @ np.asarray(Gs.C), L @ np.asarray(Gs.D) @ R, dt)
    u = np.column_stack([gbn(n, dt / 2700.0, rng) for _ in range(2)])
    yG = simulate(Gs, u)
    a = 0.8
    ap = np.column_stack([scipy.signal.lfilter([-a, 1.0], [1.0, -a], yG[:, j]) for j in range(2)])
    c, s = np.cos(0.7), np.sin(0.7)
    y = yG + gain * ap @ np.array([[c, -s], [s, c]]).T
    e = rng.standard_normal(y.shape)
    alpha = 1e-3 * np.linalg.norm(y)
    y = y + e * (alpha / np.linalg.norm(e))
    return Gs, IOData(y, u, dt), alpha


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default="out/bench/invalidation.json")
    args = ap.parse_args(argv)
    from sysid import invalidate

    G, data, alpha = make_case(args.n)
    # machine-speed baseline in the same process: Cholesky factor + 700 two-column solves of a 3000x3000 SPD
    # matrix (the dominant linear algebra of one run)
    import scipy.linalg.lapack as lapack

    rng = np.random.default_rng(0)
    A = rng.standard_normal((3000, 3000)) / 55.0
    M = np.asfortranarray(np.eye(3000) + A @ A.T)
    b = np.asfortranarray(rng.standard_normal((3000, 2)))
    base = []
    for _ in range(3):
        t = time.perf_counter()
        fac, _info = lapack.dpotrf(M, lower=1)
        for _k in range(700):
            lapack.dpotrs(fac, b, lower=1)
        base.append(time.perf_counter() - t)
    times, res = [], None
    for _ in range(args.repeat):
        t = time.perf_counter()
        res = invalidate(G, data, noise_bound=alpha)
        times.append(time.perf_counter() - t)
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2  # Linux: kB
    out = {"n_samples": args.n, "n_outputs": 2, "structure": "output-multiplicative", "true_gain": 0.3,
           "gamma_min": res.gamma_min, "gamma_lower": res.gamma_lower, "iterations": res.iterations,
           "n_fft": res.n_fft, "seconds_median": statistics.median(times), "seconds_all": times,
           "peak_rss_gb": peak_gb, "baseline_seconds": statistics.median(base),
           "ratio_to_baseline": statistics.median(times) / statistics.median(base), "target_seconds": 30.0, "target_gb": 4.0,
           "met": statistics.median(times) <= 30.0 and peak_gb <= 4.0}
    print(res.summary())
    print(f"median time {out['seconds_median']:.2f} s over {args.repeat} runs (target <= 30 s); "
          f"peak RSS {peak_gb:.2f} GB (target <= 4 GB); {out['ratio_to_baseline']:.2f} x the linear-algebra "
          f"baseline ({out['baseline_seconds']:.2f} s)")
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
