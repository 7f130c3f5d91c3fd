#!/usr/bin/env python
"""Monte Carlo coverage of the 95 % confidence bounds of GOBF frequency responses, with poles given and poles
searched (docs/method.md §4.5).

Cases (each ``--runs`` noise and input realisations, default 100):

* ``siso``: ``G(z) = (0.05 z + 0.02) / ((z - 0.95)(z - 0.7))``, dt = 1 s, N = 400, white Gaussian input, white
  output noise at 30 % of the noise-free output's standard deviation;
* ``mimo``: a 2 x 2 plant whose input 1 acts through the poles {0.95, 0.7} and input 2 through
  {0.9 +- 0.2j, 0.5}, N = 600, the same input and noise recipe;
* ``column``: the paper's eq. (19) plant ZOH-sampled at 60 s, N = 2000, two +-1 random binary inputs held 5
  samples, output noise at 10 % (the recipe of ``scripts/bench/estimation.py``); the model structure only
  approximates it, so only ``automatic`` is run, on 15 frequencies from 1e-4 to 0.05 rad/s;

the first two each estimated by ``sysid.estimate_obf`` with the true poles given (``fixed``: default regularised fit;
``fixed_ls``: ``regularization="none"``), with the poles searched at the true number per input (``searched``,
``searched_ls``) and with poles and order searched (``automatic``, the default AIC order).  Searched cases are also scored with
``frequency_response(pole_uncertainty=False)``, the regions conditional on the poles.

Coverage is pointwise: the fraction of (frequency, element, realisation) triples whose true ``|G|`` lies within
``[lower, upper]`` (the 95 % magnitude bounds that feed the ``"confidence"`` uncertainty bound), on 15 log-spaced
frequencies from 0.01 rad/s to 3 rad/s (near Nyquist), averaged over the grid.  Also printed: the same for the 95 %
ellipse of ``(Re G, Im G)`` (``contains``), the simultaneous coverage (the fraction of realisations whose whole
curve lies within the bounds; pointwise bounds are not built for it, so it is lower), the standard error of the
pointwise coverage over realisations, and the variance ratio: the Monte Carlo mean of ``|G_hat - G|^2`` over the
mean predicted ``E|G_hat - G|^2`` (trace of the 2 x 2 covariance), median over the grid.  Target: pointwise
coverage 90-98 % with searched poles (``searched``, ``searched_ls``, ``automatic``).

Runs go through ``sysid.batch.monte_carlo`` (``--client serial``, the default, runs them in this process;
``--client dask`` on a local Dask cluster; run ``k`` draws the same random numbers either way).  Prints the figures and writes JSON (default
``out/bench/coverage.json``).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench/coverage.py [--runs 100] [--cases siso,mimo,column]
"""
from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse
import functools
import time
import warnings

import control
import numpy as np
from _provenance import provenance, write_result

import sysid
from sysid.batch import monte_carlo

W = np.logspace(-2, np.log10(3.0), 15)
W_COLUMN = np.logspace(-4, np.log10(0.05), 15)
LEVEL = 0.95
TARGET = (0.90, 0.98)
REL_NOISE = 0.3
# estimator settings per variant: keyword arguments of estimate_obf (the true poles are added for "fixed*", the true
# number of poles for "searched*")
VARIANTS = {"fixed": {}, "fixed_ls": {"regularization": "none"}, "searched": {},
            "searched_ls": {"regularization": "none"}, "automatic": {}}
SEARCHED = ("searched", "searched_ls", "automatic")          # the variants the target is about


def plant(case: str):
    """The true discrete plant, its poles per input, the record length, the frequency grid [rad/s] and the
    relative output noise of a case."""
    if case == "siso":
        P = [np.array([0.95, 0.7])]
        return control.ss(control.tf([0.05, 0.02], np.poly(P[0]).real, 1.0)), P, 400, W, REL_NOISE
    if case == "mimo":
        P = [np.array([0.95, 0.7]), np.array([0.9 + 0.2j, 0.9 - 0.2j, 0.5])]
        num = [[[0.05, 0.02], [0.02, 0.01, 0.03]], [[-0.1, 0.08], [0.04, -0.01, 0.0]]]
        den = [[np.poly(P[0]).real, np.poly(P[1]).real]] * 2
        return control.ss(control.tf(num, den, 1.0)), P, 600, W, REL_NOISE
    # the paper's eq. (19) column, ZOH at 60 s (the estimation benchmark's recipe at N = 2000): a process plant the
    # model structure approximates (automatic poles and order only)
    G = control.sample_system(control.ss(sysid.paper.plant()), 60.0, method="zoh")
    return G, None, 2000, W_COLUMN, 0.10


def simulate(rng, *, case: str):
    """One realisation: white Gaussian inputs (the column: +-1 random binary inputs held 5 samples), white output
    noise at a fixed fraction of each noise-free output's standard deviation."""
    G, _, N, _, rel = plant(case)
    if case == "column":
        u = np.repeat(rng.choice([-1.0, 1.0], size=(-(-N // 5), G.ninputs)), 5, axis=0)[:N]
    else:
        u = rng.standard_normal((N, G.ninputs))
    y0 = sysid._lti.simulate(G, u)
    y = y0 + rel * y0.std(axis=0) * rng.standard_normal(y0.shape)
    return sysid.IOData(y=y, u=u, dt=float(G.dt))


def estimate(data, *, case: str, variant: str):
    """Fit one realisation and score its bounds against the truth: per pole treatment, the (n_omega, n_y, n_u)
    indicators of |G| inside the magnitude bounds and of G inside the ellipse, the squared error and the predicted
    E|G_hat - G|^2."""
    G, P, _, w, _ = plant(case)
    kw = dict(VARIANTS[variant])
    if variant.startswith("fixed"):
        kw["poles"] = P
    elif variant != "automatic":
        kw["n_poles"] = [len(p) for p in P]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sysid.estimate_obf(data, **kw)
    G_true = sysid._lti.freqresp(G, w)
    out = {"n_poles": res.n_poles}
    for name, pu in (("with_poles", True), ("conditional", False)):
        if pu is False and variant.startswith("fixed"):
            continue
        fr = res.frequency_response(w, level=LEVEL, pole_uncertainty=pu)
        mag = np.abs(G_true)
        out[name] = dict(inside=(mag >= fr.lower) & (mag <= fr.upper), ellipse=fr.contains(G_true),
                         err2=np.abs(fr.response - G_true) ** 2, var=fr.std ** 2)
    return out


def summarise(runs, key):
    rows = [r[key] for r in runs if r is not None and key in r]
    inside = np.array([r["inside"] for r in rows], float)            # (n_runs, n_omega, n_y, n_u)
    ellipse = np.array([r["ellipse"] for r in rows], float)
    per_run = inside.reshape(len(rows), -1).mean(axis=1)
    ratio = np.mean([r["err2"] for r in rows], axis=0) / np.maximum(np.mean([r["var"] for r in rows], axis=0),
                                                                     1e-300)
    return dict(n_runs=len(rows), pointwise=float(inside.mean()), pointwise_se=float(per_run.std(ddof=1) /
                                                                                        np.sqrt(len(rows))),
                ellipse=float(ellipse.mean()), simultaneous=float(np.mean(per_run == 1.0)),
                variance_ratio_median=float(np.median(ratio)), variance_ratio_range=[float(ratio.min()),
                                                                                     float(ratio.max())])


def _orders_text(orders) -> str:
    return " ".join(orders) if len(orders) <= 4 else f"{len(orders)} different orders, e.g. {' '.join(orders[:3])}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--cases", default="siso,mimo,column")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--client", default="serial", help="'serial' (in-process), 'dask' (a local cluster) or the "
                    "address of a Dask scheduler")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="out/bench/coverage.json")
    args = ap.parse_args(argv)
    client = None if args.client == "dask" else args.client
    how = f"sysid.batch.monte_carlo, client {args.client}"
    out = {"level": LEVEL, "target": list(TARGET), "omega": {"siso": W.tolist(), "mimo": W.tolist(),
                                                             "column": W_COLUMN.tolist()},
           "runs": args.runs, "runner": how,
           "coverage_definition": "pointwise: fraction of (frequency, element, realisation) with lower <= |G| <= "
                                  "upper, averaged over the frequency grid", "cases": {}}
    print(f"95 % bounds, {args.runs} realisations per case, runner: {how}")
    print(f"{'case':6s} {'variant':12s} {'regions':12s} {'pointwise':>10s} {'+-se':>6s} {'ellipse':>8s} "
          f"{'simult.':>8s} {'var ratio':>10s}  orders")
    for case in args.cases.split(","):
        for variant in args.variants.split(","):
            if case == "column" and variant != "automatic":
                continue            # no true pole set in the model class
            t0 = time.perf_counter()
            mc = monte_carlo(functools.partial(simulate, case=case), functools.partial(estimate, case=case,
                                                                                 variant=variant),
                        args.runs, client=client, seed=args.seed)
            runs = list(mc.results)
            orders = sorted({str(r["n_poles"]) for r in runs if r is not None})
            failed = [(k, e) for k, e in enumerate(mc.errors) if e]
            entry = {"time_s": time.perf_counter() - t0, "failed_runs": [f"run {k}: {e}" for k, e in failed],
                     "orders": orders}
            for key in ("with_poles", "conditional"):
                if any(r is not None and key in r for r in runs):
                    s = summarise(runs, key)
                    entry[key] = s
                    print(f"{case:6s} {variant:12s} {key:12s} {100 * s['pointwise']:9.1f}% {100 * s['pointwise_se']:5.1f}"
                          f" {100 * s['ellipse']:7.1f}% {100 * s['simultaneous']:7.1f}% "
                          f"{s['variance_ratio_median']:10.2f}  {_orders_text(orders) if key == 'with_poles' else ''}")
            if variant in SEARCHED:
                p = entry["with_poles"]["pointwise"]
                entry["target_met"] = bool(TARGET[0] <= p <= TARGET[1])
            if failed:
                print(f"  {len(failed)} runs failed, e.g. run {failed[0][0]}: {failed[0][1]}")
            out["cases"][f"{case}/{variant}"] = entry
    met = [e["target_met"] for e in out["cases"].values() if "target_met" in e]
    out["target_met"] = bool(met) and all(met) if met else None
    print(f"target: pointwise coverage {100 * TARGET[0]:.0f}-{100 * TARGET[1]:.0f} % with searched poles: "
          f"{'not measured' if not met else 'met' if out['target_met'] else 'NOT met'}")
    out["provenance"] = provenance()
    write_result(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
