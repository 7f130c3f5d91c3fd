"""Order selection: held-out data by default, Zhu's Final Output Error (FOE) and the classical criteria beside it.

Without validation data, :func:`select_order` holds out the trailing third of the record, fits every candidate
structure and order on the rest, and keeps the one whose free-run simulation fits the held-out part best
(initial state estimated there; :mod:`sysid.estimation._auto`, docs/method.md §8); the model returned is that
candidate refitted on the whole record.  The in-sample criteria below remain available (``criterion="foe"``, the
paper's choice) and are reported in the table beside the held-out fit.

For the in-sample criteria, "order" is the number of basis poles per input channel of the GOBF model of :func:`sysid.estimate_obf` (the
same number for every input; the basis is repeated ``n_repeat`` times on top).  The scan is nested: the poles of
order ``n + 1`` start from those of order ``n`` plus one new real pole per input (the one whose basis function,
appended to that input's Takenaka-Malmquist cascade, lowers the output error most: a rank-one update), refined by
variable projection; each order's starts (the screening start and a balanced-truncation start) are refined to a
loose tolerance before the best is kept.  The previous order's poles are reused: on the 2x2 plant of
``scripts/bench/order.py`` (N = 3000) a scan over orders 1-10 costs 1.7 times one fixed-order fit at order 10 and
8 times one automatic fit (which stops at order 4 on that plant).

Criteria (per output ``i``, ``N`` samples in the cost, ``V_i`` the mean squared output error of the refined model
of that order on the estimation data, ``var_i`` the variance of output ``i``):

* ``n_params``: the real parameters of the model, ``sum_i p_i`` with ``p_i = n_inputs * order * n_repeat +
  n_nuis + n_inputs * order / n_outputs`` (output ``i``'s coefficients, the nuisance coefficients of a recorded
  prefilter transient, and its share of the pole parameters, which all outputs share).
* ``dof``: the effective degrees of freedom ``sum_i d_i`` that FOE counts.  A pole is not an ordinary
  parameter: it is *searched* over the time scales the record resolves so as to fit the data, and a searched pole
  with its coefficients removes more noise than its parameter count says (Davies 1987; Ye 1998, generalised
  degrees of freedom).  Each pole added to input ``j`` at order ``k`` is therefore counted by the fit it can
  extract from pure noise: ``s_kj = E[max_xi sum_i Z_i(xi)^2]``, where ``Z_i(xi)`` is the normalised correlation of
  white noise on output ``i`` with the candidate basis function of pole ``xi`` (appended to the order ``k - 1``
  cascade and projected off the order ``k - 1`` regressors), the maximum taken over 40 real poles spread
  log-uniformly over the rates the scan searches.  ``Z`` is Gaussian with the correlation matrix of the projected
  candidates, so ``s_kj`` is a Monte Carlo mean over ``n_draws`` draws of a 40-vector per output (``rng``; no
  N-sample noise is generated).  For a pole fixed in advance ``s_kj = n_outputs`` (its coefficients); the pole
  search adds ``s_kj - n_outputs``.  Then
  ``d_i = n_inputs * order * n_repeat + n_nuis + sum_{k <= order} sum_j (s_kj - n_outputs) / n_outputs``:
  the coefficients, the nuisance coefficients and output ``i``'s share of the search.  Measured: ``s_kj`` about
  2.5 for SISO models (a pole worth 1.5 parameters beside its coefficient) and 4.2 for 2x2 models.
* ``foe`` (Zhu 2001; method note section 4): ``sum_i (1 + d_i/N)/(1 - d_i/N) V_i / var_i``, the FPE penalty on
  the output (simulation) error with ``d_i`` above.
* ``fpe`` (Akaike 1970; Ljung 1999, eq. 16.33): the same penalty with the plain count ``p_i`` (for the GOBF model,
  an output-error structure, prediction error and simulation error coincide, so FPE and FOE differ only in d).
* ``aic = sum_i N log V_i + 2 p_i``; ``aicc = aic + sum_i 2 p_i (p_i + 1) / (N - p_i - 1)``;
  ``bic = sum_i N log V_i + p_i log N``; ``mdl = sum_i V_i / var_i (1 + p_i log N / N)`` (Rissanen).
* ``loss = sum_i V_i / var_i``; ``validation_loss`` the same with the simulation error on validation data (zero
  initial state) when given.

Outputs are normalised by their variances so that outputs in different units weigh alike (the method note takes
FOE "on scaled data").

Measured with ``scripts/bench/foe_study.py --seeds 10`` (8 plants, SISO and 2x2, first to third order per
channel, real and complex poles, 10 seeds each, N = 3000 GBN samples, 5 % output noise, orders 1-6): FOE picks
the true order in 75/80 cases (at least 8/10 on every plant; it never under-fits), FPE and AIC with the plain
count in 67/80, AICc 68/80, BIC and MDL 80/80, the validation loss on an independent record of the same length
58/80.  FOE keeps the non-zero over-fitting rate of every FPE-type criterion (about 6 % here); BIC/MDL are
consistent and pick the true order more often on simulated data of exactly finite order.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .._data import as_experiments
from .._util import check_choice, check_int, check_positive, describe
from ._auto import (AUTO_STRUCTURES, Candidate, delay_variants, key, per_input_candidates, refined_candidates,
                    refit, subspace_candidates)
from ._holdout import holdout_fit, simulation_fit, split_folds, split_holdout
from ._lsq import _prepare, feedthrough_rows
from ._obf import OBFResult, _final_fit, refit_coefficients
from ._poles import _groups_from_poles, _poles_from_groups
from ._regularise import REGULARIZATIONS
from ._search import _add_all_and_refine, _add_pole, _initial_weights, _search_dof
from ._structure import per_input_spec
from ._varpro import _refine_poles, _vp_residual

__all__ = ["select_order", "OrderSelection"]

_IN_SAMPLE = ("foe", "fpe", "aic", "aicc", "bic", "mdl")
_HELD_OUT = ("holdout", "cv", "validation")
_CRITERIA = _HELD_OUT + _IN_SAMPLE
_STRUCTURES = ("auto",) + AUTO_STRUCTURES


class OrderWarning(UserWarning):
    """The order chosen deserves a second look (top of the scan, poor or negative held-out fit)."""


@dataclass(frozen=True, eq=False)
class OrderSelection:
    """Result of :func:`select_order`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per candidate.  Held-out criteria (``"holdout"``, ``"validation"``): ``structure, order,
        feedthrough, delays, horizon, n_states, dof, loss, foe, aic, fit`` (mean held-out fit %), ``fit[<output>]``,
        ``chosen``; ``loss``, ``dof``, ``foe``, ``aic`` are those of the fit on the estimation part (``dof``: the
        effective parameters per output plus its share of the poles).  In-sample criteria: one row per order,
        ``order, n_params, dof, loss, foe, fpe, aic, aicc, bic, mdl`` (and ``validation_loss``), plus per-output
        ``foe[<output>]`` and ``loss[<output>]`` columns; ``n_params`` is the real parameter count, ``dof`` the
        effective degrees of freedom FOE counts (module documentation).
    criterion : str
        The criterion that picked :attr:`best_order`.
    structure : str
        Structure of the model returned (``"per_input"``, ``"shared"`` or ``"subspace"``).
    best_order : int
        Order of the model returned (poles per input for ``"per_input"``, states for the others).
    best_order_per_output : dict
        ``{output: order}`` best for that output alone (same structure).
    results : dict
        ``{order: result}`` of the chosen structure (and feedthrough and dead times): in-sample criteria and
        ``"validation"``: fitted on all the estimation data; ``"holdout"``: fitted on the estimation part only.
    final : result or None
        ``"holdout"``: the chosen candidate refitted on the whole record (what :attr:`result` returns).
    notes : list of str
        Warnings about the choice (also issued as :class:`OrderWarning` and printed by :meth:`summary`).
    """

    table: pd.DataFrame
    criterion: str
    best_order: int
    best_order_per_output: dict
    results: dict
    outputs: list
    structure: str = "per_input"
    final: object = None
    notes: list = field(default_factory=list)

    @property
    def result(self):
        """The model's estimation result (:attr:`final` when the record was split, else ``results[best_order]``)."""
        return self.final if self.final is not None else self.results[self.best_order]

    @property
    def model(self):
        """The model (python-control ``StateSpace``)."""
        return self.result.model

    def to_dataframe(self) -> pd.DataFrame:
        return self.table.copy()

    def summary(self) -> str:
        held = self.criterion in _HELD_OUT
        if held:
            cols = [c for c in ("structure", "refined", "order", "feedthrough", "delays", "horizon", "n_states", "dof",
                                "foe", "fit", "chosen") if c in self.table.columns]
            where = "validation data" if self.criterion == "validation" else "held-out parts of the record"
            head = (f"Order selection on the {where} (free-run simulation fit %, initial state estimated); order = "
                    "poles per input (per_input) or states (shared, subspace)")
        else:
            cols = [c for c in ("order", "n_params", "dof", "loss", "foe", "aic", "bic", "mdl", "validation_loss")
                    if c in self.table.columns]
            head = f"GOBF order selection ({self.criterion}); order = basis poles per input channel"
        lines = [head, self.table[cols].to_string(index=False, float_format=lambda v: f"{v:.5g}"),
                 f"best order: {self.best_order} ({self.structure}); per output: {self.best_order_per_output}"]
        return "\n".join(lines + [f"Note: {n}" for n in self.notes])

    def __str__(self) -> str:
        return self.summary()

    def plot(self, ax=None):
        """Held-out fit (held-out criteria) or the criteria (each divided by its first value, log scale) versus
        order, with the order returned marked; returns the axis."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 3.5))
        t = self.table
        if self.criterion in _HELD_OUT:
            drawn = []
            for (s, fd), g in t.groupby(["structure", "feedthrough"]):
                g = g.groupby("order")["fit"].max()
                ax.plot(g.index, g.values, marker="o", lw=1.2, label=f"{s}" + (" + feedthrough" if fd else ""))
                drawn.append(g.values)
            ax.set_ylabel("held-out fit [%]")
            v = np.concatenate(drawn)
            lo = np.nanmin(np.where(np.isfinite(v), v, np.nan))
            ax.set_ylim(max(lo, -100.0) - 5, 100)
        else:
            for col in ("loss", "foe", "mdl", "validation_loss"):
                if col in t.columns:
                    ax.semilogy(t["order"], t[col], marker="o", lw=1.2, label=col)
            ax.set_ylabel("normalised loss / criterion [-]")
        ax.axvline(self.best_order, color="0.3", ls="--", lw=0.8,
                   label=f"order used ({self.structure}, {self.criterion})")
        ax.set_xlabel("order (poles per input or states) [-]")
        ax.legend(fontsize=8)
        return ax


# ---------------------------------------------------------------------------------------------- the nested scan
def _nested_scan(prob, order_list, weights, min_rate, *, max_iter, rng=None, n_draws=500, pole_starts=None):
    """Poles of every order ``1..max(order_list)`` (nested: each order starts from the previous one); with *rng*
    also the pole-search degrees of freedom of every step (module documentation).  *pole_starts* (optional): a
    function of the order giving per-input starting poles (from a subspace model,
    :func:`sysid.estimation._auto.subspace_pole_starts`); at every order that start is refined beside the nested
    one and the poles with the lower output-error cost are kept (and nested further)."""
    n_u = prob.n_inputs
    top = max(order_list)
    rates = np.geomspace(max(min_rate * 1.5, 1e-6), 2.0, 9)
    dof_rates = np.geomspace(max(min_rate * 1.5, 1e-6), 2.0, 40)
    layout, alpha = [[] for _ in range(n_u)], np.zeros(0)
    poles_at, iters_at, search_dof = {}, {}, {}
    for n in range(1, top + 1):
        if rng is not None:
            # noise fit of the pole search of this step (from the order n - 1 model), before the poles are added
            search_dof[n] = _search_dof(prob, layout, alpha, weights, dof_rates, rng, n_draws)
        if n == 1:
            layout, alpha = _first_poles(prob, weights, rates)
            alpha, _, _, info = _refine_poles(prob, layout, alpha, weights, max_iter=max_iter, tol=1e-7,
                                              min_rate=min_rate)
        else:
            # every start refined to (loose) convergence before the best is kept: a start cut short after two
            # iterations can lose to one in a local minimum (a real pole + complex pair plant)
            layout, alpha, _, _, info = _add_all_and_refine(prob, layout, alpha, weights, rates, min_rate=min_rate,
                                                            max_iter=max_iter, start_iter=max(6 * max_iter, 30),
                                                            start_tol=1e-3)
        if pole_starts is not None:
            layout, alpha, info = _better_start(prob, layout, alpha, info, pole_starts(n), weights, min_rate,
                                                max(6 * max_iter, 30))
        if n in order_list:
            starts = np.cumsum([0] + [sum(k) for k in layout])
            poles_at[n] = [_poles_from_groups(k, alpha[a:b]) for k, a, b in zip(layout, starts[:-1], starts[1:])]
            iters_at[n] = int(info["n_iter"])
    return poles_at, iters_at, search_dof


def _better_start(prob, layout, alpha, info, poles, weights, min_rate, n_iter):
    """The nested poles ``(layout, alpha)`` or those refined from *poles* (per input), whichever has the lower
    output-error cost."""
    if poles is None:
        return layout, alpha, info
    lay2, al2 = [], []
    for p in poles:
        k, a = _groups_from_poles(p)
        lay2.append(k)
        al2.append(a)
    try:
        al2, _, _, info2 = _refine_poles(prob, lay2, np.concatenate(al2), weights, max_iter=n_iter, tol=1e-7,
                                         min_rate=min_rate)
    except (np.linalg.LinAlgError, ValueError):
        return layout, alpha, info
    r1, _, _, _ = _vp_residual(prob, layout, alpha, weights, jacobian=False)
    r2, _, _, _ = _vp_residual(prob, lay2, al2, weights, jacobian=False)
    if np.isfinite(r2 @ r2) and r2 @ r2 < r1 @ r1:
        info2 = dict(info2, n_iter=int(info.get("n_iter", 0)) + int(info2["n_iter"]))
        return lay2, al2, info2
    return layout, alpha, info


def _first_poles(prob, weights, rates):
    """One pole per input, input by input on the rate grid (inputs without a pole yet get a provisional one)."""
    n_u = prob.n_inputs
    layout, alpha = [[] for _ in range(n_u)], np.zeros(0)
    for j in range(n_u):
        best = None
        for c in rates:
            lay, al = _add_pole(layout, alpha, j, c)
            lay2, al2 = lay, al
            for jj in range(j + 1, n_u):
                lay2, al2 = _add_pole(lay2, al2, jj, 0.05)
            r, _, _, _ = _vp_residual(prob, lay2, al2, weights, jacobian=False)
            if best is None or r @ r < best[0]:
                best = (float(r @ r), lay, al)
        layout, alpha = best[1], best[2]
    return layout, alpha


# ---------------------------------------------------------------------------------------------- in-sample criteria
def _in_sample(exps, order_list, criterion, val, D_arg, *, n_repeat, transient, regularization, max_iter,
               min_rate_arg, rng, n_draws, x0):
    prob, D, tinfo = _prepare(exps, D_arg, transient)
    ref = exps[0]
    n_y, n_u = ref.n_outputs, ref.n_inputs
    N = int(prob.keep.sum())
    n_nuis = prob.nuisance.shape[1]
    top = order_list[-1]
    d_top = n_u * top * n_repeat + n_nuis + n_u * top / n_y
    if d_top >= N:
        raise ValueError(f"order {top} needs {d_top:.0f} parameters per output but the data hold only {N} samples "
                         f"in the cost (at least {int(np.ceil(d_top)) + 1} are needed); scan lower orders or give "
                         "more data")
    min_rate = 3.0 / max(len(u) for u in prob.us) if min_rate_arg is None else min_rate_arg
    weights = _initial_weights(prob)
    poles_at, iters_at, search_dof = _nested_scan(prob, order_list, weights, min_rate, max_iter=max_iter, rng=rng,
                                                  n_draws=n_draws)
    rows, results = [], {}
    var = np.maximum(np.var(prob.Y[prob.sel], axis=0), 1e-300)
    for n in order_list:
        search = dict(stages=[], picked=0, n_iter=iters_at[n], final_iterations=iters_at[n],
                      status="select_order", criterion=criterion)
        res = _final_fit(exps, prob, per_input_spec(poles_at[n], n_repeat), D, tinfo, weights, search, True,
                         regularization, n_repeat=n_repeat, poles_one=poles_at[n])
        results[n] = res
        rows.append(_criteria_row(res, prob, n, N, var, search_dof, n_repeat, ref.outputs, val, x0))
    table = pd.DataFrame(rows)
    col = "validation_loss" if criterion == "validation" else criterion
    best = int(table["order"][int(np.argmin(table[col].to_numpy()))])
    per_out = {name: int(table["order"][int(np.argmin(np.asarray(table[f"{criterion}[{name}]"])))])
               for name in ref.outputs}
    return table, best, per_out, results


def _criteria_row(res, prob, n, N, var, search_dof, n_repeat, outputs, val, x0):
    n_y, n_u = prob.n_outputs, prob.n_inputs
    n_nuis = prob.nuisance.shape[1]
    V = np.mean(res.residuals[prob.sel] ** 2, axis=0)
    d = n_u * n * n_repeat + n_nuis + n_u * n / n_y                    # plain count per output
    coef = res.dof if res.regularization != "none" else np.full(n_y, n_u * n * n_repeat + n_nuis)
    d_eff = coef + sum(float(np.sum(search_dof[k] - n_y)) for k in range(1, n + 1)) / n_y
    pen = (1 + d / N) / (1 - d / N)
    pen_eff = np.where(d_eff < N, (1 + d_eff / N) / (1 - np.minimum(d_eff, N - 1e-9) / N), np.inf)
    lv = N * np.log(V)
    row = {"order": n, "n_params": float(n_y * d), "dof": float(np.sum(d_eff)), "loss": float(np.sum(V / var)),
           "foe": float(np.sum(pen_eff * V / var)), "fpe": float(np.sum(pen * V / var)),
           "aic": float(np.sum(lv + 2 * d)),
           "aicc": float(np.sum(lv + 2 * d + (2 * d * (d + 1) / (N - d - 1) if N - d - 1 > 0 else np.inf))),
           "bic": float(np.sum(lv + d * np.log(N))), "mdl": float(np.sum(V / var * (1 + d * np.log(N) / N)))}
    per = {"foe": pen_eff * V / var, "fpe": pen * V / var, "aic": lv + 2 * d,
           "aicc": lv + 2 * d + (2 * d * (d + 1) / (N - d - 1) if N - d - 1 > 0 else np.inf),
           "bic": lv + d * np.log(N), "mdl": V / var * (1 + d * np.log(N) / N)}
    for i, name in enumerate(outputs):
        row[f"loss[{name}]"] = float(V[i] / var[i])
        for k, v in per.items():
            row[f"{k}[{name}]"] = float(np.broadcast_to(v, (n_y,))[i])
    if val is not None:
        _, vl = simulation_fit(res.model, val, x0=x0)
        row["validation_loss"] = float(np.sum(vl))
        for i, name in enumerate(outputs):
            row[f"validation_loss[{name}]"] = float(vl[i])
    return row


# ---------------------------------------------------------------------------------------------- held-out criteria
def _held_out(est, hold, order_list, structures, D_arg, feedthrough, *, n_repeat, transient, regularization,
              max_iter, min_rate_arg, refine=False, pole_init="grid"):
    ref = est[0]
    n_y, n_u = ref.n_outputs, ref.n_inputs
    fd_opts = [False, True] if isinstance(feedthrough, str) else [feedthrough]
    min_rate = 3.0 / max(e.n_samples for e in est) if min_rate_arg is None else min_rate_arg

    def scan(prob, orders, weights, mr, pole_starts=None):
        return _nested_scan(prob, orders, weights, mr, max_iter=max_iter, pole_starts=pole_starts)

    cands = []
    for label, D in delay_variants(est, D_arg, n_y, n_u):
        if "per_input" in structures:
            ok = [n for n in order_list if n_u * n * n_repeat + 1 < min(e.n_samples for e in est) // 2]
            if ok:
                for c in per_input_candidates(est, hold, ok, D, fd_opts, n_repeat=n_repeat, transient=transient,
                                              regularization=regularization, max_iter=max_iter, min_rate=min_rate,
                                              scan=scan, pole_init=pole_init):
                    c["delay_label"] = label
                    cands.append(c)
        if {"shared", "subspace"} & set(structures):
            for c in subspace_candidates(est, hold, order_list, D, fd_opts, regularization=regularization,
                                         transient=transient, structures=structures):
                c["delay_label"] = label
                cands.append(c)
    if "shared" in structures and refine:
        cands += refined_candidates(cands, est, hold, regularization=regularization, transient=transient,
                                    max_iter=max_iter)
    if not cands:
        raise ValueError(f"no candidate model could be fitted: the estimation part holds "
                         f"{min(e.n_samples for e in est)} samples; scan lower orders or give more data")
    return cands, min_rate


def _held_out_table(cands, outputs, chosen):
    rows = []
    for k, c in enumerate(cands):
        res = c["result"]
        n_y = len(outputs)
        keep = getattr(res, "keep", None)
        r = res.residuals[keep] if keep is not None else res.residuals
        meas = res.measured[keep] if keep is not None else res.measured
        V = np.maximum(np.mean(r ** 2, axis=0), 1e-300)
        var = np.maximum(np.var(meas, axis=0), 1e-300)
        N = len(r)
        if isinstance(res, OBFResult):
            n_pole = sum(len(p) for p in res.poles) if c["structure"] == "per_input" else len(res.poles[0])
            d = np.asarray(res.dof, float) + n_pole / n_y
        else:
            d = (np.full(n_y, res.order * (len(res.inputs) + n_y) / n_y)
                 + len(res.inputs) * feedthrough_rows(res.feedthrough, res.outputs))
        pen = np.where(d < N, (1 + d / N) / (1 - np.minimum(d, N - 1e-9) / N), np.inf)
        row = dict(structure=c["structure"], refined=bool(c.get("refined", False)), order=c["order"],
                   feedthrough=c["feedthrough"],
                   delays=c.get("delay_label", "given"), horizon=c["horizon"] if c["horizon"] else np.nan,
                   n_states=int(res.model.nstates), dof=float(np.mean(d)), loss=float(np.sum(V / var)),
                   foe=float(np.sum(pen * V / var)), aic=float(np.sum(N * np.log(V) + 2 * d)),
                   fit=float(np.mean(c["fit"])))
        for i, name in enumerate(outputs):
            row[f"fit[{name}]"] = float(c["fit"][i])
        row["chosen"] = k == chosen
        rows.append(row)
    return pd.DataFrame(rows)


def _pick(cands):
    scores = [float(np.mean(c["fit"])) if np.all(np.isfinite(c["fit"])) else -np.inf for c in cands]
    return int(np.argmax(scores))


def _same_variant(a, b):
    return (a["structure"] == b["structure"] and a["feedthrough"] == b["feedthrough"]
            and a.get("delay_label") == b.get("delay_label") and a["horizon"] == b["horizon"]
            and a.get("refined", False) == b.get("refined", False))


def _diagnose(cands, k, order_list, criterion):
    """Warnings about the chosen candidate *k* (top of the scan, negative held-out fit, a simpler model better)."""
    c = cands[k]
    notes = []
    where = "validation data" if criterion == "validation" else "held-out part of the record"
    same = [x for x in cands if _same_variant(x, c)]
    if c["order"] == max(x["order"] for x in same) and len({x["order"] for x in same}) > 1 \
            and c["order"] >= max(order_list):
        notes.append(f"the order chosen ({c['order']}) is the largest scanned: the fit may keep improving with "
                     "higher orders (scan more, orders=...)")
    fit = float(np.mean(c["fit"]))
    if not np.isfinite(fit) or fit < 0:
        notes.append(f"the model's simulation fit on the {where} is negative ({fit:.1f} %): it explains less than "
                     "the output means; check the data (delays, drift, excitation) before using it")
    simplest = min(same, key=lambda x: x["order"])
    if np.mean(simplest["fit"]) > fit:
        notes.append(f"the simplest model scanned (order {simplest['order']}) fits the {where} better "
                     f"({np.mean(simplest['fit']):.1f} % against {fit:.1f} %)")
    return notes


def _warn(notes):
    for n in notes:
        warnings.warn(n, OrderWarning, stacklevel=3)


# ---------------------------------------------------------------------------------------------- public
def select_order(data, orders=range(1, 11), *, criterion: str = "holdout", structure: str = "auto",
                 validation=None, holdout: float = 1 / 3, x0: str = "estimate", delays="auto",
                 feedthrough="auto", n_repeat: int = 1, transient="auto", regularization: str = "tc",
                 folds: int = 3, refine: bool = False, pole_init: str = "grid", max_iter: int = 5,
                 max_time_constant: float | None = None,
                 rng=0, n_draws: int = 500) -> OrderSelection:
    """Choose model structure and order: on held-out data by default, or by FOE (Zhu 2001) or a classical
    criterion.

    Parameters
    ----------
    data : IOData or list of IOData
        Estimation data (remove means or trends first).
    orders : iterable of int
        Orders to scan (>= 1): poles per input channel for ``"per_input"`` models, states for ``"shared"`` and
        ``"subspace"`` models.  Default 1..10.
    criterion : {"holdout", "cv", "validation", "foe", "fpe", "aic", "aicc", "bic", "mdl"}
        ``"holdout"`` (default without *validation*): every candidate is fitted on the leading part of each
        experiment and scored by its free-run simulation fit on the trailing *holdout* part; the best is refitted
        on all the data.  ``"cv"``: blocked cross-validation, every one of *folds* contiguous blocks held out in
        turn and the losses averaged (about *folds* times the work).  ``"validation"`` (default with *validation*): fitted on *data*, scored on *validation*.
        The others: in-sample criteria of the nested per-input pole scan on all the data (module documentation;
        ``"foe"`` is the paper's choice).
    structure : {"auto", "per_input", "shared", "subspace"}
        Candidate structures for the held-out criteria (``"auto"``: all three; :mod:`sysid.estimation._auto`).
        The in-sample criteria scan ``"per_input"`` models.
    validation : IOData or list of IOData, optional
        Validation data with the same channels and ``dt``, preprocessed like *data* (e.g. with
        :func:`sysid.apply_history` of the estimation data's history).
    holdout : float
        ``criterion="holdout"``: fraction of each experiment held out (default 1/3).
    folds : int
        ``criterion="cv"``: number of contiguous blocks of each experiment, each held out in turn (default 3).
    refine : bool
        Also try the best three shared-basis candidates with their poles and input matrix refined for the output
        error (:mod:`sysid.estimation._shared`; default ``False``: on the shipped real records the refined models
        won the held-out comparison more often than they validated better).
    pole_init : {"grid", "subspace"}
        Start of the per-input pole scan at every order: ``"grid"`` (default) the previous order's poles plus one
        new real pole screened on a grid of rates; ``"subspace"`` also the poles of a CVA subspace model's
        per-input balanced truncations, keeping whichever refines to the lower output-error cost
        (:func:`sysid.estimation._auto.subspace_pole_starts`).  ``"subspace"`` finds lower costs, but on the
        shipped MIMO records its models won the held-out comparison without validating better, so it is not the
        default (docs/method.md §8).
    x0 : {"estimate", "zero"}
        Initial state of the simulations on held-out or validation data: estimated by least squares (default; a
        record that does not start at rest is judged fairly) or zero.
    delays : "auto", None, int or array_like
        Dead times in samples.  ``"auto"`` (default): candidates without dead times and with those
        :func:`sysid.estimate_delays` finds (held-out criteria; the in-sample criteria then use none).
    feedthrough : "auto", bool, sequence of bool or sequence of str
        Direct feedthrough: ``"auto"`` (default) tries none and every output (held-out criteria; in-sample
        criteria: none); otherwise as in :func:`sysid.estimate_obf` (all, none, or per output).
    n_repeat, transient, max_time_constant, regularization
        As in :func:`sysid.estimate_obf`.
    max_iter : int
        Levenberg-Marquardt iterations of the pole refinement at each order.
    rng : None, int or numpy.random.Generator
        Randomness of the Monte Carlo estimate of the pole-search degrees of freedom that FOE counts (module
        documentation); default 0, so that the table is reproducible.
    n_draws : int
        Monte Carlo draws of that estimate (its standard error is about 0.1 degree of freedom per pole at 500).

    Returns
    -------
    OrderSelection

    Warns
    -----
    OrderWarning
        When the order chosen is the largest scanned, its held-out (or validation) fit is negative, or the
        simplest model scanned fits the held-out data better (also in :attr:`OrderSelection.notes`).

    Raises
    ------
    DataError
        When the record is too short to hold out a part (the message names the samples needed).

    References
    ----------
    Y. Zhu, *Multivariable System Identification for Process Control*, Pergamon 2001 (FOE); H. Akaike, "Statistical
    predictor identification", Ann. Inst. Stat. Math. 22:203-217, 1970; L. Ljung, *System Identification*, 2nd
    ed., 1999, sections 16.4-16.5 (cross-validation).
    """
    exps = as_experiments(data)
    if validation is not None and criterion == "holdout":
        criterion = "validation"
    check_choice("criterion", criterion, set(_CRITERIA))
    check_choice("structure", structure, set(_STRUCTURES))
    check_choice("x0", x0, {"estimate", "zero"})
    check_choice("pole_init", pole_init, {"grid", "subspace"})
    check_choice("regularization", regularization, set(REGULARIZATIONS))
    if isinstance(feedthrough, str) and feedthrough == "auto":
        feedthrough = "auto"
    else:
        try:
            feedthrough = feedthrough_rows(feedthrough, exps[0].outputs)
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"{exc} (or 'auto')") from None
    n_repeat = check_int("n_repeat", n_repeat, minimum=1)
    max_iter = check_int("max_iter", max_iter, minimum=0)
    n_draws = check_int("n_draws", n_draws, minimum=10)
    order_list = _orders(orders)
    ref = exps[0]
    val = None if validation is None else as_experiments(validation, name="validation", like=ref)
    if criterion == "validation" and val is None:
        raise ValueError("criterion='validation' needs validation data")
    min_rate = None if max_time_constant is None else ref.dt / check_positive("max_time_constant",
                                                                               max_time_constant)
    if criterion in _IN_SAMPLE:
        D_arg = None if isinstance(delays, str) and delays == "auto" else delays
        if structure not in ("auto", "per_input"):
            raise ValueError(f"criterion={criterion!r} scans per-input GOBF models; structure={structure!r} needs "
                             "criterion='holdout' or 'validation'")
        if not isinstance(feedthrough, str) and np.any(feedthrough):
            raise ValueError(f"criterion={criterion!r} scans models without feedthrough; use criterion='holdout'")
        table, best, per_out, results = _in_sample(
            exps, order_list, criterion, val, D_arg, n_repeat=n_repeat, transient=transient,
            regularization=regularization, max_iter=max_iter, min_rate_arg=min_rate,
            rng=np.random.default_rng(rng), n_draws=n_draws, x0=x0)
        notes = _in_sample_notes(exps, results, best, order_list, holdout, x0)
        _warn(notes)
        return OrderSelection(table=table, criterion=criterion, best_order=best, best_order_per_output=per_out,
                              results=results, outputs=list(ref.outputs), structure="per_input", notes=notes)
    structures = AUTO_STRUCTURES if structure == "auto" else (structure,)
    opts = dict(n_repeat=n_repeat, transient=transient, regularization=regularization, max_iter=max_iter,
                min_rate_arg=min_rate, refine=bool(refine), pole_init=pole_init)
    min_samples = max(20, 4 * max(order_list))
    if criterion == "holdout":
        est, tails = split_holdout(exps, holdout, min_samples=min_samples)
        cands, mr = _held_out(est, ("tails", tails), order_list, structures, delays, feedthrough, **opts)
    elif criterion == "cv":
        folds = check_int("folds", folds, minimum=2)
        cands, mr = _cross_validated(split_folds(exps, folds, min_samples=min_samples), order_list, structures,
                                     delays, feedthrough, **opts)
        tails = None
    else:
        cands, mr = _held_out(exps, ("records", val, x0), order_list, structures, delays, feedthrough, **opts)
    final, notes = None, []
    if criterion == "validation":
        k = _pick(cands)
    else:
        k, final, notes = _refit_stable(cands, exps, tails, n_repeat=n_repeat, transient=transient,
                                        regularization=regularization, max_iter=max_iter, min_rate=mr,
                                        top=max(order_list))
    chosen = cands[k]
    notes = _diagnose(cands, k, order_list, criterion) + notes
    same = [c for c in cands if _same_variant(c, chosen)]
    results = {c["order"]: c["result"] for c in same}
    per_out = {name: int(max(same, key=lambda c: c["fit"][i])["order"]) for i, name in enumerate(ref.outputs)}
    if notes and final is not None and hasattr(final, "with_notes"):
        final = final.with_notes(notes)
    _warn(notes)
    return OrderSelection(table=_held_out_table(cands, ref.outputs, k), criterion=criterion,
                          best_order=int(chosen["order"]), best_order_per_output=per_out, results=results,
                          outputs=list(ref.outputs), structure=chosen["structure"], final=final, notes=notes)


def _response_change(m1, m2, n_samples: int) -> float:
    """Relative H2 distance of two sampled models' frequency responses over the band a record of *n_samples*
    resolves, ``pi / (N dt)`` to ``pi / dt`` (100 log-spaced points)."""
    from .._lti import freqresp

    dt = float(m1.dt)
    w = np.logspace(np.log10(np.pi / (dt * max(n_samples, 2))), np.log10(np.pi / dt), 100)
    G1, G2 = freqresp(m1, w), freqresp(m2, w)
    return float(np.sqrt(np.sum(np.abs(G1 - G2) ** 2) / max(np.sum(np.abs(G1) ** 2), 1e-300)))


_MAX_CHANGE = 1.0          # refit accepted when its response moves by less than the response itself
_MAX_TRIES = 5


def _refit_stable(cands, exps, tails, **kw):
    """Refit the best candidates on the whole record, in order of their held-out fit, and keep the first whose
    refit is consistent with its fit on the leading part: its frequency response changes by less than the response
    itself (:func:`_response_change` below 1), and, with a trailing hold-out, it fits the held-out part (which it
    has now seen) at least as well less one point.  An estimate that moves by more than itself when the rest of the
    record is added does not estimate the plant (subspace estimates of nonlinear plants can)."""
    order = sorted(range(len(cands)), key=lambda i: -float(np.mean(cands[i]["fit"]))
                   if np.all(np.isfinite(cands[i]["fit"])) else np.inf)
    n_all = sum(e.n_samples for e in exps)
    notes = []
    for k in order[:_MAX_TRIES]:
        c = cands[k]
        try:
            final = refit(c, exps, **kw)
        except Exception as exc:          # a refit that fails is reported and the next candidate tried
            notes.append(f"refitting {c['structure']} order {c['order']} on the whole record failed ({exc}); the "
                         "next candidate was used")
            continue
        change = _response_change(c["result"].model, final.model, n_all)
        tail_ok = True
        if tails is not None:
            fit_final = float(np.mean(holdout_fit(final.model, tails)[0]))
            tail_ok = np.isfinite(fit_final) and fit_final >= float(np.mean(c["fit"])) - 1.0
        if np.isfinite(change) and change < _MAX_CHANGE and tail_ok:
            if k != order[0]:
                notes.append(f"the best candidates on held-out data changed by more than their own response when "
                             f"refitted on the whole record; {c['structure']} order {c['order']} was the first to "
                             "refit consistently")
            return k, final, notes
    k = order[0]
    notes.append("no candidate refitted consistently on the whole record; the best one fitted on the leading part "
                 "of the record is returned")
    return k, cands[k]["result"], notes


def _cross_validated(folds, order_list, structures, delays, feedthrough, **opts):
    """Candidates of every fold, matched by structure, order, feedthrough, dead-time variant and horizon rank;
    their held-out losses averaged (a candidate missing in a fold is dropped)."""
    per_fold = []
    mr = None
    for est, pieces in folds:
        cands, mr_f = _held_out(est, ("tails", pieces), order_list, structures, delays, feedthrough, **opts)
        mr = mr_f if mr is None else min(mr, mr_f)
        per_fold.append({key(c): c for c in cands})
    common = [k for k in per_fold[0] if all(k in f for f in per_fold[1:])]
    out = []
    for k in common:
        loss = np.mean([f[k]["loss"] for f in per_fold], axis=0)
        c = Candidate(per_fold[0][k])
        c["loss"] = loss
        c["fit"] = 100.0 * (1.0 - np.sqrt(loss))
        out.append(c)
    return out, mr


def _orders(orders) -> list[int]:
    try:
        order_list = sorted({check_int("orders", o, minimum=1) for o in orders})
    except TypeError:
        raise TypeError(f"orders must be an iterable of integers, got {describe(orders)}") from None
    if not order_list:
        raise ValueError("orders must hold at least one order, got an empty range")
    return order_list


def _in_sample_notes(exps, results, best, order_list, holdout, x0):
    """In-sample criteria: the held-out check of the order chosen (coefficients refitted on the leading part with
    each order's poles, scored on the trailing part)."""
    notes = []
    if best == max(order_list) and len(order_list) > 1:
        notes.append(f"the order chosen ({best}) is the largest scanned: the criterion may keep falling with higher "
                     "orders (scan more, orders=...)")
    try:
        est, tails = split_holdout(exps, holdout, min_samples=max(20, 4 * max(order_list)))
    except Exception:
        return notes
    fits = {}
    for n, res in results.items():
        try:
            sub = refit_coefficients(res, est)
            fits[n] = float(np.mean(holdout_fit(sub.model, tails, x0=x0)[0]))
        except Exception:
            continue
    if best in fits:
        lower = [n for n in fits if n < best and fits[n] > fits[best] + 3.0]
        if not np.isfinite(fits[best]) or fits[best] < 0:
            notes.append(f"with the poles of order {best}, the model fitted on the leading part of the record "
                         f"simulates the trailing part with a negative fit ({fits[best]:.1f} %); choose the order on "
                         "held-out data (criterion='holdout')")
        if lower:
            n = max(lower, key=lambda m: fits[m])
            notes.append(f"a lower order does clearly better on the trailing part of the record (order {n}: "
                         f"{fits[n]:.1f} % against {fits[best]:.1f} % for order {best}); consider "
                         "criterion='holdout'")
    return notes
