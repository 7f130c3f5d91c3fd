"""Structure and order chosen on held-out data: the automatic identification path (docs/method.md §8).

Candidates, each fitted on the estimation part and scored by its free-run simulation fit on the held-out part
(initial state estimated there, :mod:`sysid.estimation._holdout`):

* ``per_input`` -- GOBF models with poles per input channel, orders from the nested pole scan of
  :func:`sysid.select_order` (the number of poles per input), coefficients regularised;
* ``shared`` -- GOBF models whose basis, shared by all inputs, is the input-normal ``(A, B)`` of a subspace model
  of ``n`` states (``C`` and ``D`` re-estimated, regularised, for the output error);
* ``subspace`` -- the subspace (CVA) models themselves (:func:`sysid.estimate_subspace`);

each with and without direct feedthrough, with and without the dead times :func:`sysid.estimate_delays` finds,
and the subspace-based ones at up to three horizons.  The candidate with the best mean held-out fit is refitted on all the
data with the same structure, order, feedthrough, dead times and horizon.
"""
from __future__ import annotations

import numpy as np

from .._data import IOData
from ._holdout import holdout_fit, simulation_fit
from ._lsq import _prepare, feedthrough_label, feedthrough_rows
from ._obf import _final_fit
from ._poles import _groups_from_poles, _poles_from_groups
from ._search import _initial_weights
from ._structure import per_input_spec, shared_spec
from ._subspace import (_check_excited, _decompose, _delayed_inputs, _result as _subspace_result, _fit_order,
                        _order_table, default_horizon)
from ._varpro import _refine_poles

__all__ = []

AUTO_STRUCTURES = ("per_input", "shared", "subspace")


class Candidate(dict):
    """One candidate: ``structure, order, feedthrough, delays (n_y x n_u), horizon, result, fit, loss``."""


def delay_variants(exps, delays, n_y: int, n_u: int):
    """The dead-time patterns to try: the given one, or (``"auto"``) none and the estimated one."""
    if isinstance(delays, str):
        if delays != "auto":
            raise ValueError(f"delays must be 'auto', None, an integer or an array of samples, got {delays!r}")
        from .._preprocess import estimate_delays

        try:
            est = np.asarray(estimate_delays(exps[0] if len(exps) == 1 else _joined(exps)).delays, int)
        except Exception:       # too short a record for the ARX test: no dead times
            est = np.zeros((n_y, n_u), int)
        out = [("none", np.zeros((n_y, n_u), int))]
        if np.any(est):
            out.append(("estimated", est))
        return out
    from ._lsq import _parse_delays

    return [("given", _parse_delays(delays, n_y, n_u))]


def _joined(exps):
    return max(exps, key=lambda e: e.n_samples)


# ---------------------------------------------------------------------------------------------- candidates
def per_input_candidates(est, hold, order_list, D, feedthrough_opts, *, n_repeat, transient, regularization,
                         max_iter, min_rate, scan, pole_init="grid"):
    """Nested per-input pole scan on *est* (with ``pole_init="subspace"`` also started from subspace poles); every
    order fitted (regularised) and scored on *hold*.  Feedthrough variants reuse the poles of the scan."""
    prob, D, tinfo = _prepare(est, D, transient, False)
    weights = _initial_weights(prob)
    poles_at, _, _ = scan(prob, order_list, weights, min_rate,
                          pole_starts=(subspace_pole_starts(est, D, weights, max(order_list))
                                       if pole_init == "subspace" else None))
    out = []
    for fd in feedthrough_opts:
        prob_fd = prob if not np.any(fd) else _prepare(est, D, transient, fd)[0]
        for n in order_list:
            res = _final_fit(est, prob_fd, per_input_spec(poles_at[n], n_repeat), D, tinfo, weights, {}, True,
                             regularization, n_repeat=n_repeat, poles_one=poles_at[n])
            out.append(_scored("per_input", n, fd, D, None, res, hold))
    return out


def subspace_pole_starts(est, D, weights, top: int):
    """Starting poles for the per-input scan from CVA subspace models of the estimation data: for ``n`` poles per
    input, the subspace model of ``n * n_inputs`` states (the default horizon for ``top * n_inputs`` states, at
    most ``horizon * n_outputs - 1``; input dead times removed),
    and for each input the poles of the square-root balanced truncation of its column (outputs weighted by
    *weights*) to ``n`` states.  Returns a function of ``n`` (``None`` where no start can be formed)."""
    from ._search import _balanced_truncation

    n_y, n_u = est[0].n_outputs, est[0].n_inputs
    d_in = np.min(np.asarray(D, int), axis=0)
    try:
        us, ys, _ = _delayed_inputs(est, d_in)
        n_short = min(len(u) for u in us)
        h = default_horizon(n_short, n_u, n_y, top * n_u)
        if n_short - 2 * h + 1 < 2 * h * (n_u + n_y):
            return None
        dec = _decompose(us, ys, h, "cva")
    except (np.linalg.LinAlgError, ValueError):
        return None
    models = {}

    def starts(n):
        m = min(n * n_u, h * n_y - 1)
        if m < n:
            return None
        try:
            if m not in models:
                models[m] = _fit_order(us, ys, dec, m, False)
            f = models[m]
            out = []
            for j in range(n_u):
                Ar, _, _, _ = _balanced_truncation(f["A"], f["B"][:, [j]], f["C"] * weights[:, None], n)
                out.append(np.linalg.eigvals(Ar))
            return out
        except (np.linalg.LinAlgError, ValueError):
            return None
    return starts


def subspace_candidates(est, hold, order_list, D, feedthrough_opts, *, regularization, transient, structures):
    """Subspace decompositions of *est* at up to three horizons; per order the subspace model (``"subspace"``) and the GOBF
    model on its input-normal basis (``"shared"``), with and without feedthrough, scored on *hold*."""
    n_y, n_u = est[0].n_outputs, est[0].n_inputs
    d_in = np.min(np.asarray(D, int), axis=0)         # states shared by all outputs: the common dead time per input
    us, ys, _ = _delayed_inputs(est, d_in)
    _check_excited(us, est[0].inputs)
    n_short = min(len(u) for u in us)
    top = max(order_list)
    Dm = np.tile(d_in, (n_y, 1))
    out = []
    seen = set()
    for rank, h in enumerate(horizons_for(n_short, n_u, n_y, top)):
        if h in seen or n_short - 2 * h + 1 < 2 * h * (n_u + n_y):
            continue
        seen.add(h)
        dec = _decompose(us, ys, h, "cva")
        for n in order_list:
            if n > h * n_y - 1:
                continue
            for fd in feedthrough_opts:
                if "subspace" in structures:
                    f = _fit_order(us, ys, dec, n, fd)
                    table = _order_table({n: f}, us, ys, fd, dec)
                    res = _subspace_result(est, us, ys, 0, d_in, dec, f, n, "cva", fd, table, "given")
                    out.append(_scored("subspace", n, fd, Dm, rank, res, hold))
                if "shared" in structures:
                    f0 = _fit_order(us, ys, dec, n, False)
                    A, B = f0["A"], f0["B"]
                    prob, _, tinfo = _prepare(est, Dm, transient, fd)
                    res = _final_fit(est, prob, shared_spec(A, B), Dm, tinfo, np.ones(n_y),
                                     {"initial_basis": f"subspace (CVA) model of order {n}, horizon {h}"}, True,
                                     regularization, n_repeat=1)
                    out.append(_scored("shared", n, fd, Dm, rank, res, hold))
    return out


def horizons_for(n_short: int, n_u: int, n_y: int, top: int) -> list[int]:
    """The horizons tried, by rank: the default (:func:`sysid.estimation._subspace.default_horizon`), half of it,
    and twice it where the record holds at least twice as many windows as the data matrix has rows (a slow plant
    needs a long horizon)."""
    h1 = default_horizon(n_short, n_u, n_y, top)
    out = [h1, max(-(-(top + 1) // n_y), h1 // 2)]
    if n_short + 1 >= 2 * h1 * (4 * (n_u + n_y) + 2):
        out.append(2 * h1)
    return out


def _scored(structure, order, fd, D, horizon, res, hold):
    """*hold*: ``("tails", pairs)`` of :func:`split_holdout` or ``("records", experiments, x0)``."""
    if hold[0] == "tails":
        fit, loss = holdout_fit(res.model, hold[1])
    else:
        fit, loss = simulation_fit(res.model, hold[1], x0=hold[2])
    label = feedthrough_label(feedthrough_rows(fd, res.outputs), res.outputs)
    return Candidate(structure=structure, order=int(order), feedthrough=label if isinstance(label, bool)
                     else tuple(label), delays=np.array(D),
                     horizon=horizon, result=res, fit=fit, loss=loss)


def key(c: Candidate) -> tuple:
    """What identifies a candidate across folds."""
    return (c["structure"], c["order"], c["feedthrough"], c.get("delay_label"), c["horizon"], c.get("refined", False))


N_REFINED = 3          # shared-basis candidates refined for the output error (the best ones on held-out data)


def refined_candidates(cands, est, hold, *, regularization, transient, max_iter):
    """The *N_REFINED* best shared-basis candidates with their poles and input matrix refined for the output error
    on *est* (:func:`sysid.estimation._shared.refine_shared`), scored on *hold*."""
    from ._shared import refine_shared

    shared = sorted((c for c in cands if c["structure"] == "shared"), key=lambda c: -float(np.mean(c["fit"]))
                    if np.all(np.isfinite(c["fit"])) else np.inf)
    out = []
    for c in shared[:N_REFINED]:
        res = c["result"]
        prob, D, tinfo = _prepare(est, c["delays"], transient, c["feedthrough"])
        w = 1.0 / np.maximum(np.sqrt(res.noise_variance), 1e-300)
        try:
            A, B, info = refine_shared(prob, res._spec["A"], res._spec["B"], w, max_iter=max(max_iter, 10))
            r2 = _final_fit(est, prob, shared_spec(A, B), D, tinfo, w,
                            {"initial_basis": res.search.get("initial_basis", "subspace model")
                             + ", refined for the output error", "n_iter": info["n_iter"]}, True, regularization,
                            n_repeat=1)
        except (np.linalg.LinAlgError, ValueError):
            continue
        nc = _scored("shared", c["order"], c["feedthrough"], D, c["horizon"], r2, hold)
        nc["delay_label"] = c.get("delay_label")
        nc["refined"] = True
        out.append(nc)
    return out


# ---------------------------------------------------------------------------------------------- refit
def refit(cand: Candidate, exps: list[IOData], *, n_repeat, transient, regularization, max_iter, min_rate,
          top: int):
    """The candidate's structure, order, feedthrough, dead times (re-estimated on *exps* when they were estimated)
    and horizon (the same rank of :func:`horizons_for`) fitted on *exps*."""
    from ._subspace import estimate_subspace

    s = cand["structure"]
    D = cand["delays"]
    n_y, n_u = exps[0].n_outputs, exps[0].n_inputs
    if cand.get("delay_label") == "estimated":
        D = dict(delay_variants(exps, "auto", n_y, n_u)).get("estimated", D)
    if s in ("subspace", "shared"):
        D = np.tile(np.min(D, axis=0), (n_y, 1))
        n_short = min(e.n_samples for e in exps) - int(D.max())
        hs = horizons_for(n_short, n_u, n_y, top)
        h = hs[min(cand["horizon"], len(hs) - 1)]
    if s == "subspace":
        return estimate_subspace(exps, cand["order"], method="cva", horizon=h, feedthrough=cand["feedthrough"],
                                 delays=D)
    if s == "shared" and cand.get("refined"):
        from ._shared import refine_shared

        res = cand["result"]
        prob, D, tinfo = _prepare(exps, D, transient, cand["feedthrough"])
        w = 1.0 / np.maximum(np.sqrt(res.noise_variance), 1e-300)
        A, B, info = refine_shared(prob, res._spec["A"], res._spec["B"], w, max_iter=max(max_iter, 10))
        return _final_fit(exps, prob, shared_spec(A, B), D, tinfo, w,
                          {"initial_basis": f"subspace (CVA) model of order {cand['order']}, refined for the output "
                                            "error", "n_iter": info["n_iter"]}, True, regularization, n_repeat=1)
    if s == "shared":
        own = estimate_subspace(exps, cand["order"], method="cva", horizon=h, delays=D)._delay_free_model()
        prob, D, tinfo = _prepare(exps, D, transient, cand["feedthrough"])
        return _final_fit(exps, prob, shared_spec(own.A, own.B), D, tinfo, np.ones(exps[0].n_outputs),
                          {"initial_basis": f"subspace (CVA) model of order {cand['order']}, horizon {h}"}, True,
                          regularization, n_repeat=1)
    # per input: the estimation part's poles, refined on all the data
    res = cand["result"]
    prob, D, tinfo = _prepare(exps, D, transient, cand["feedthrough"])
    weights = _initial_weights(prob)
    layout, alphas = [], []
    for p in res.poles:
        k, a = _groups_from_poles(p)
        layout.append(k)
        alphas.append(a)
    alpha, _, _, info = _refine_poles(prob, layout, np.concatenate(alphas), weights, max_iter=max(max_iter, 10),
                                      tol=1e-7, min_rate=min_rate)
    ends = np.cumsum([sum(k) for k in layout])
    poles = [_poles_from_groups(k, alpha[a:b]) for k, a, b in zip(layout, np.r_[0, ends[:-1]], ends)]
    search = dict(stages=[], picked=0, n_iter=int(info["n_iter"]), final_iterations=int(info["n_iter"]),
                  status=info["status"], criterion="holdout")
    return _final_fit(exps, prob, per_input_spec(poles, n_repeat), D, tinfo, weights, search, True, regularization,
                      n_repeat=n_repeat, poles_one=poles)
