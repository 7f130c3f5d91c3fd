#!/usr/bin/env python
"""Benchmark of the design package (issue 8): the Table-1 Q-parametrisation design and its PI reduction.

Set-up: the paper's eq. (19) plant in physical units, scaling eq. (18) (convention B of method.md §0), a delay-only
output-multiplicative weight (Lundström's 3rd-order weight for theta_max = 170 s), Table-1 grids.  Each run times
``design.qparam_design`` (the "whole design" of the target: maps, solves, constraint refinement, K0 realisation and
its closed-loop check) and, separately, ``design.reduce_pi`` (fit, Enns analysis, certification, refinement,
checks).  Medians of ``--repeat`` runs with one BLAS thread; the ratio of the design time to a baseline run in the
same process (an unconstrained least-squares ISE fit on the same maps, i.e. the cost of the maps alone).

Printed and written to JSON (default ``out/bench/design.json``): the figures of K0 (order, stability, integral
action, the largest real part of the closed-loop poles against the decay rate 1e-6 rad/s, the set-point error at
1e6 s and at the horizon of the slowest mode, the continuous-time peak |u|, rs_index on w = 0 and a grid reaching a
hundred times below the slowest closed-loop pole, ISE against 5 % above 671.3), of the PI (with its method,
"reduced" or "tuned") and of the paper's printed PI (eq. 22) evaluated the same way, and the targets with pass/fail.

    python scripts/bench/design.py [--repeat 3] [--json PATH] [--method sdp|cuts]
"""
import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

# this script is called design.py: drop its own folder from the path so that ``import design`` is the package
_here = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _here]

import sysid  # noqa: E402
import design  # noqa: E402

TARGET_DESIGN_SECONDS = 30.0


def run_design(method):
    return design.qparam_design(sysid.paper.plant(), weight=sysid.delay_weight(sysid.paper.DELAY_MAX, 3),
                                scaling=sysid.paper.scaling(), method=method, preset="paper")


def run_baseline():
    # same plant, same grids, no constraints at all (u_max huge, no weight): the maps + one QP
    return design.qparam_design(sysid.paper.plant(), scaling=sysid.paper.scaling(), u_max=1e9, preset="paper")


def _error_at(check, t):
    """``max |e_ik(t)|`` of a closed-loop check at one time [s], exactly (:meth:`design.CheckResult.step_at`)."""
    y, _ = check.step_at([t])
    return float(np.max(np.abs(np.eye(y.shape[1]) - y[0])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default="out/bench/design.json")
    ap.add_argument("--method", default="sdp", choices=["sdp", "cuts"])
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", UserWarning)

    other = "cuts" if args.method == "sdp" else "sdp"
    t_design, t_pi, t_base, t_other = [], [], [], []
    k0 = pi = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        base = run_baseline()
        t_base.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        k0 = run_design(args.method)
        t_design.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        k0_other = run_design(other)
        t_other.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        pi = design.reduce_pi(sysid.paper.plant(), k0, weight=sysid.delay_weight(sysid.paper.DELAY_MAX, 3),
                              reference=sysid.paper.pi_controller(), preset="paper")
        t_pi.append(time.perf_counter() - t0)

    med_d, med_pi, med_b, med_o = (statistics.median(v) for v in (t_design, t_pi, t_base, t_other))
    ck, cp_, cr = pi.check_K0, pi.check, pi.reference_check
    e_1e6 = {name: _error_at(c, 1e6) for name, c in (("K0", ck), ("PI", cp_))}
    targets = {
        "K0 stabilises the plant": bool(k0.stable),
        "K0 status == optimal": k0.status == "optimal",
        "K0 integral action": bool(k0.integral_action),
        "K0 every closed-loop pole <= -1e-6 rad/s": bool(ck.max_real_pole <= -1e-6 * (1 - 1e-9)),
        "K0 |e| <= 1e-3 at t = 1e6 s": bool(e_1e6["K0"] <= 1e-3),
        "K0 continuous peak |u| <= 2 + 1e-6": bool(ck.u_peak <= 2 + 1e-6),
        "K0 rs_index < 1 on [0, inf)": bool(k0.rs_index < 1),
        "K0 ISE <= 1.05 x 671.3": bool(ck.ise <= 1.05 * 671.3),
        "K0 order == 72": k0.order == 72,
        "whole design <= 30 s (median)": bool(med_d <= TARGET_DESIGN_SECONDS),
        "PI stabilises the plant": bool(cp_.stable),
        "PI every closed-loop pole <= -1e-6 rad/s": bool(cp_.max_real_pole <= -1e-6),
        "PI |e| <= 1e-3 at t = 1e6 s": bool(e_1e6["PI"] <= 1e-3),
        "PI continuous peak |u| <= 2 + 1e-6": bool(cp_.u_peak <= 2 + 1e-6),
        "PI rs_index < 1": bool(cp_.rs_index < 1),
        "PI ISE <= 1.5 x K0 ISE": bool(cp_.ise <= 1.5 * ck.ise),
    }
    out = {
        "benchmark": "design (issue 8)", "method": args.method, "repeat": args.repeat,
        "threads": os.environ.get("OMP_NUM_THREADS"),
        "time_design_s": {"median": med_d, "runs": t_design},
        "time_reduce_pi_s": {"median": med_pi, "runs": t_pi},
        "time_baseline_unconstrained_s": {"median": med_b, "runs": t_base},
        "ratio_design_to_baseline": med_d / med_b,
        f"time_design_{other}_s": {"median": med_o, "runs": t_other},
        f"K0_{other}": {"ise": k0_other.ise, "u_peak_fine": k0_other.u_peak_fine, "rs_index": k0_other.rs_index,
                        "n_solves": k0_other.n_solves, "n_cuts": k0_other.n_cuts, "stable": k0_other.stable},
        "K0": k0.as_dict(),
        "K0_check": ck.as_dict(),
        "PI": pi.as_dict(),
        "paper_PI_eq22_check": cr.as_dict(),
        "error_at_1e6_s": e_1e6, "PI_method": pi.method,
        "targets": targets,
        "all_targets_met": all(targets.values()),
    }
    print(k0.summary())
    print()
    print(pi.summary())
    print()
    print(f"design time median {med_d:.2f} s over {args.repeat} runs ({', '.join(f'{v:.1f}' for v in t_design)}); "
          f"reduce_pi median {med_pi:.2f} s; baseline (unconstrained) {med_b:.2f} s; ratio {med_d / med_b:.2f}")
    print(f"method {other}: median {med_o:.2f} s, ISE {k0_other.ise:.2f}, {k0_other.n_solves} solves, "
          f"{k0_other.n_cuts} cuts, rs_index {k0_other.rs_index:.4f}, u_peak_fine {k0_other.u_peak_fine:.4f}")
    for k, v in targets.items():
        print(f"  [{'ok' if v else 'FAIL'}] {k}")
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    from sysid._data import jsonable
    from sysid._util import atomic_write
    atomic_write(path, json.dumps(jsonable(out), indent=1) + "\n")
    print(f"wrote {path}")
    return 0 if out["all_targets_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
