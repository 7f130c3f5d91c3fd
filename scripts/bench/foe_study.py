#!/usr/bin/env python
"""Study of GOBF order selection (issue 5): how often each criterion picks the true order.

Plants of known GOBF order (number of poles per input channel), SISO and 2x2 MIMO, first to third order per
channel, real and complex poles, time constants from 3 to 30 samples.  For every plant and seed: GBN inputs
(``sysid.gbn`` with the plant's settling time ``T_98`` and Zhu's rule ``E[T_sw] = T_98 / 3``), N = 3000 samples,
white output noise at 5 % of each noise-free output's standard deviation, an independent validation record of
the same length; ``sysid.select_order(data, orders=range(1, 7), validation=val)``.  Printed and written to JSON
(``out/bench/foe_study.json``, ``--json PATH``): the order each criterion picks per case (foe, fpe, aic, aicc, bic,
mdl, validation loss) and the hit rate of each (picks equal to the true order / cases), with the table of every
scan.

    python scripts/bench/foe_study.py [--seeds 5] [--n 3000] [--noise 0.05] [--plants a,b,...] [--json PATH]

Measured (2 shared cores, one BLAS thread): default, 40 cases: FOE 36/40, FPE/AIC/AICc 31/40, BIC/MDL 40/40,
validation loss 30/40; ``--seeds 10``, 80 cases: FOE 75/80 (at least 8/10 per plant), FPE/AIC 67/80, AICc 68/80,
BIC/MDL 80/80, validation loss 58/80; ``--n 1000 --noise 0.2 --seeds 4``, 32 cases: FOE 29/32, FPE 27/32, BIC
31/32.  No criterion under-fits in any of these runs.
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
from sysid._lti import simulate

CRITERIA = ("foe", "fpe", "aic", "aicc", "bic", "mdl", "validation_loss")


def _tf(num, den):
    return control.tf(num, den, 1.0)


def plants():
    """name -> (discrete StateSpace with dt = 1 s, true GOBF order = poles per input)."""
    out = {}
    out["siso1_fast"] = (control.ss(_tf([0.3], [1, -0.7])), 1)                    # tau 2.8 samples
    out["siso1_slow"] = (control.ss(_tf([0.05], [1, -0.97])), 1)                  # tau 33 samples
    out["siso2_complex"] = (control.ss(_tf([0.1, 0.05], [1, -1.5, 0.7])), 2)      # |p| 0.84, damped oscillation
    out["siso2_real"] = (control.ss(_tf([0.05], [1, -0.95]) * _tf([1.0, -0.3], [1, -0.6])), 2)  # taus 19.5, 2
    out["siso3"] = (control.ss(_tf([0.2], [1, -0.8]) * _tf([0.3, 0.1], [1, -1.2, 0.5])), 3)   # real + complex
    # 2x2, one pole per input (shared by both outputs of that input's column)
    A = np.diag([0.9, 0.75])
    B = np.eye(2)
    C = np.array([[0.1, 0.25], [-0.15, 0.2]])
    out["mimo_o1"] = (control.ss(A, B, C, 0, 1.0), 1)
    # 2x2, two real poles per input
    A = np.diag([0.9, 0.6, 0.8, 0.5])
    B = np.array([[1, 0], [1, 0], [0, 1], [0, 1.0]])
    C = np.array([[0.1, 0.3, 0.2, -0.4], [-0.2, 0.5, 0.1, 0.3]])
    out["mimo_o2_real"] = (control.ss(A, B, C, 0, 1.0), 2)
    # 2x2, a complex pair on input 1 and two real poles (slow and fast) on input 2
    Ac = np.array([[1.4, -0.6], [1.0, 0.0]])          # poles 0.7 +- 0.33j
    A = scipy_block(Ac, np.diag([0.95, 0.7]))
    B = np.array([[1, 0], [0, 0], [0, 1], [0, 1.0]])
    C = np.array([[0.1, 0.05, 0.04, -0.2], [-0.05, 0.1, 0.03, 0.25]])
    out["mimo_o2_mixed"] = (control.ss(A, B, C, 0, 1.0), 2)
    return out


def scipy_block(*mats):
    import scipy.linalg

    return scipy.linalg.block_diag(*mats)


def settling_time(G) -> float:
    """T_98 = 4 / (slowest decay rate) [s] of a discrete model with dt = 1 s."""
    p = np.linalg.eigvals(np.asarray(G.A))
    rate = np.min(-np.log(np.abs(p)))
    return 4.0 / rate


def make_case(G, seed, n, noise):
    rng = np.random.default_rng(seed)
    ts = settling_time(G)

    def record():
        u = sysid.gbn(n, G.ninputs, settling_time=ts, rule="zhu", rng=rng)
        y0 = simulate(G, u)
        y = y0 + noise * y0.std(axis=0) * rng.standard_normal(y0.shape)
        return sysid.IOData(y=y, u=u, dt=1.0)

    return record(), record()


def picks_of(table):
    out = {}
    for c in CRITERIA:
        if c in table.columns:
            out[c] = int(table["order"][int(np.argmin(table[c].to_numpy()))])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--noise", type=float, default=0.05)
    ap.add_argument("--max-order", type=int, default=6)
    ap.add_argument("--plants", default=None, help="comma-separated subset of the plant names")
    ap.add_argument("--json", default="out/bench/foe_study.json")
    a = ap.parse_args()
    all_plants = plants()
    names = list(all_plants) if a.plants is None else a.plants.split(",")
    cases = []
    hits = {c: 0 for c in CRITERIA}
    over = {c: 0 for c in CRITERIA}
    under = {c: 0 for c in CRITERIA}
    t0 = time.perf_counter()
    for name in names:
        G, order = all_plants[name]
        for seed in range(a.seeds):
            est, val = make_case(G, hash_seed(name, seed), a.n, a.noise)
            t1 = time.perf_counter()
            sel = sysid.select_order(est, orders=range(1, a.max_order + 1), validation=val)
            dt_scan = time.perf_counter() - t1
            pk = picks_of(sel.table)
            for c, v in pk.items():
                hits[c] += int(v == order)
                over[c] += int(v > order)
                under[c] += int(v < order)
            cases.append(dict(plant=name, seed=seed, true_order=order, picks=pk, scan_time_s=dt_scan,
                              table=sel.table.to_dict(orient="list")))
            print(f"{name:15s} seed {seed}: true {order}; " + " ".join(f"{c}={v}" for c, v in pk.items()),
                  flush=True)
    n_cases = len(cases)
    rate = {c: hits[c] / n_cases for c in CRITERIA}
    print(f"\n{n_cases} cases ({len(names)} plants x {a.seeds} seeds), N = {a.n}, noise {100 * a.noise:g} %, "
          f"orders 1..{a.max_order}; {time.perf_counter() - t0:.1f} s")
    for c in CRITERIA:
        print(f"  {c:16s} hits {hits[c]:3d}/{n_cases} ({100 * rate[c]:5.1f} %)  over {over[c]:3d}  under {under[c]:3d}")
    per_plant = {}
    for name in names:
        cs = [c for c in cases if c["plant"] == name]
        per_plant[name] = {k: sum(int(c["picks"][k] == c["true_order"]) for c in cs) for k in CRITERIA}
    out = {"benchmark": "foe_study", "n_samples": a.n, "noise_fraction": a.noise, "seeds": a.seeds,
           "orders": list(range(1, a.max_order + 1)), "plants": names, "n_cases": n_cases, "hits": hits,
           "hit_rate": rate, "over": over, "under": under, "hits_per_plant": per_plant, "cases": cases}
    path = Path(a.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(sysid._data.jsonable(out), indent=1) + "\n")
    print(f"written {path}")
    return 0


def hash_seed(name: str, seed: int) -> int:
    """A reproducible seed per (plant, seed) (independent of the plant's position in the list)."""
    return int(np.random.SeedSequence([seed, *name.encode()]).generate_state(1)[0])


if __name__ == "__main__":
    sys.exit(main())
