"""Benchmark of :func:`sysid.fit_frequency_response` / :func:`sysid.reduce_model` on the 2x2 eq. (19) case.

Target (issue 6): the 2x2 eq. (19) fit "well under a second".  Cases, each the median of --repeat runs:

* ``eq19``: fit 3rd-order elements to eq. (19)'s own response, 200 points 1e-5..1 rad/s, weight GW;
* ``padded``: reduce eq. (19) padded with 4 nearly cancelling pole-zero pairs per element (7th-order elements)
  back to 3rd order, same grid and weight;
* ``zoh``: reduce eq. (19) sampled with ZOH at 60 s (a 12-state discrete model) through its exact ZOH inverse;
* ``baseline``: evaluating eq. (19)'s response on the grid (``sysid._lti.freqresp``), to normalise machine speed.

Prints the figures and writes JSON (default ``out/bench/reduction.json``).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench/reduction.py [--repeat 7] [--json PATH]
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
import control  # noqa: E402


def padded_plant(delta: float = 1e-5) -> control.TransferFunction:
    from sysid import paper

    pads = np.array([2e-4, 1.5e-3, 0.03, 0.2])
    nums, dens = [[None, None], [None, None]], [[None, None], [None, None]]
    for (i, j), (k, z, facs) in paper.EQ19.items():
        num, den = paper._element(k, z, facs)
        for q, p in enumerate(pads * (1 + 0.1 * (i + 2 * j))):
            num = np.polymul(num, [1.0, p * (1 + delta * (-1) ** q)])
            den = np.polymul(den, [1.0, p])
        nums[i][j], dens[i][j] = num, den
    return control.tf(nums, dens, inputs=paper.INPUTS, outputs=paper.OUTPUTS)


def zoh_plant(dt: float = 60.0) -> control.StateSpace:
    """Eq. (19) sampled with a zero-order hold (exact block realisation, 12 states)."""
    from sysid import paper
    from sysid._lti import as_statespace

    return control.sample_system(as_statespace(paper.plant()), dt, method="zoh")


def timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", default="out/bench/reduction.json", help="JSON output (default %(default)s)")
    a = ap.parse_args(argv)

    import sysid
    from sysid import paper
    from sysid._lti import freqresp

    omega = np.logspace(-5, 0, 200)
    G = paper.plant()
    H = freqresp(G, omega)
    P = padded_plant()
    Gd = zoh_plant()
    sysid.fit_frequency_response(omega, H, orders=3, weight="paper")          # warm-up (imports, caches)

    cases = {
        "baseline": lambda: freqresp(G, omega),
        "eq19": lambda: sysid.fit_frequency_response(omega, H, orders=3, weight="paper"),
        "padded": lambda: sysid.reduce_model(P, 3, omega=omega, weight="paper"),
        "zoh": lambda: sysid.reduce_model(Gd, 3),
    }
    results = {}
    for name, fn in cases.items():
        med, times, out = timed(fn, a.repeat)
        rec = {"median_s": med, "times_s": times}
        if name != "baseline":
            rec["max_rel_error"] = out.max_rel_error
        results[name] = rec
    base = results["baseline"]["median_s"]
    for name, rec in results.items():
        rec["ratio_to_baseline"] = rec["median_s"] / base
    print(f"sysid reduction benchmark (median of {a.repeat}; OMP/BLAS threads = {os.environ['OMP_NUM_THREADS']})")
    for name, rec in results.items():
        err = f"  max weighted rel. error {rec['max_rel_error']:.2e}" if "max_rel_error" in rec else ""
        print(f"  {name:9s} {rec['median_s'] * 1e3:9.2f} ms  ({rec['ratio_to_baseline']:7.1f} x baseline){err}")
    target = results["eq19"]["median_s"]
    verdict = "met" if target < 1.0 else "NOT met"
    print(f"target: 2x2 eq. (19) fit well under 1 s -> {target * 1e3:.1f} ms ({verdict})")
    out = {"benchmark": "reduction", "repeat": a.repeat, "target_s": 1.0, "target_met": bool(target < 1.0),
           "loadavg": open("/proc/loadavg").read().split()[:3] if Path("/proc/loadavg").exists() else None,
           "results": results}
    path = Path(a.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    from sysid._util import atomic_write
    atomic_write(path, json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
