"""Generalised orthonormal basis function (GOBF) estimation of MIMO output-error models.

The model of output ``i`` is linear in its coefficients for a fixed pole set per input channel,

.. math:: y_i(t) = \\sum_j L_{ij}^T \\, V_j(q)\\, u_j(t - d_{ij}) + e_i(t),

where ``V_j(z) = (zI - A_j)^{-1} B_j`` are the states of the balanced (orthonormal) realisation of the inner
function built from the poles of input ``j`` (Heuberger, Van den Hof, Bosgra 1995; Van den Hof, Heuberger, Bokor
1995; docs/method.md §4).  With ``structure="shared"`` one multi-input basis, whose state all inputs share, takes the
place of the per-input bases (:mod:`sysid.estimation._structure`; docs/method.md §5).  The regressors depend on the inputs only, so the least
squares estimate is an output-error estimate: consistent under open-loop data for coloured noise, with prediction
error equal to simulation error.

Building blocks, in the order they are used:

* the inner function is a cascade of balanced first-order sections (real poles) and second-order sections
  (complex pairs); the cascade keeps ``[[A, B], [C, D]]`` orthogonal and never forms the inner function as one
  polynomial (ill-conditioned for clustered poles near ``z = 1``, docs/method.md §4);
* regressors are computed section by section with :func:`scipy.signal.lfilter` (compiled loops), never with a
  Python loop over samples;
* coefficients by regularised least squares (an empirical-Bayes TC-kernel prior, :mod:`sysid.estimation._regularise`,
  docs/method.md §6) or plain least squares by Householder QR; covariances come from triangular factors and
  Cholesky solves, ``(Phi^T Phi)^{-1}`` is never formed;
* automatic poles: a stage-wise search that starts from one pole per input and appends the real pole whose basis
  function lowers the output error most (a rank-one screening), refining every pole after each addition by a
  variable-projection Levenberg-Marquardt minimisation of the output-error cost over the pole locations of every
  input channel (Golub and Pereyra 1973; Kaufman 1975 Jacobian); :func:`sysid.select_order`'s nested scan also
  starts from the balanced truncation of a fit with dense real poles (docs/method.md §5).  Poles are parameterised as
  ``xi = exp(s dt)`` with second-order sections ``s^2 + c1 s + c0`` and ``c1, c0 > 0`` on a log scale, so every
  iterate is stable, complex pairs stay conjugate and real pairs may turn complex (and back) smoothly.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd
import scipy.linalg

from .._data import as_experiments, jsonable
from .._errors import DataError, IllConditionedWarning
from .._util import check_bool, check_choice, check_int, check_positive, describe
from ._basis import _canonical_poles
from ._lsq import _prepare, _subproblem, feedthrough_label, feedthrough_rows
from ._polecov import PoleUncertainty, estimate_pole_uncertainty, response_gradient
from ._poles import _poles_from_groups
from ._regularise import REGULARIZATIONS, TCPrior, impulse_length, regularised_fit
from ._result import EstimationResult, FrequencyResponse, check_level, check_omega, default_omega
from ._search import _criterion_value, _grow_poles, _initial_weights, _prune_round
from ._structure import (STRUCTURES, designs, impulses, model_ss, n_basis, per_input_spec,
                         responses, shared_spec, slowest_rate, spec_poles)
from ._varpro import _refine_poles

__all__ = ["estimate_obf", "OBFResult"]


def _parse_poles(poles, n_u: int, dt: float, domain: str) -> list[np.ndarray]:
    seq = list(poles) if isinstance(poles, (list, tuple)) else None
    if seq is not None and seq and all(isinstance(p, (list, tuple, np.ndarray)) for p in seq):
        if len(seq) != n_u:
            raise ValueError(f"poles given per input must be a list of {n_u} pole sets (one per input), got "
                             f"{len(seq)}")
        return [_canonical_poles(p, f"poles[{j}]", dt=dt, domain=domain) for j, p in enumerate(seq)]
    p = _canonical_poles(poles, "poles", dt=dt, domain=domain)
    return [p.copy() for _ in range(n_u)]


def _parse_n_poles(n_poles, n_u: int):
    if n_poles is None:
        return None
    npl = np.array(n_poles).ravel()
    if npl.size == 1:
        npl = np.repeat(npl, n_u)
    if npl.size != n_u:
        raise ValueError(f"n_poles must be one integer or one per input ({n_u}), got {describe(n_poles)}")
    return [check_int("n_poles", int(v) if float(v).is_integer() else v, minimum=1) for v in npl]


def _shared_basis(data_exps, basis, n_states, delays, feedthrough):
    """The multi-input basis of ``structure="shared"``: from *basis* (a model or an ``(A, B)`` pair) or from a
    subspace model of *n_states* states (CVA; its order by AIC when ``None``)."""
    from ._subspace import estimate_subspace

    if basis is not None:
        if isinstance(basis, (control.StateSpace, control.TransferFunction)):
            from .._lti import as_statespace

            ss = as_statespace(basis)
            A, B = np.asarray(ss.A, float), np.asarray(ss.B, float)
        else:
            try:
                A, B = (np.asarray(m, float) for m in basis)
            except (TypeError, ValueError):
                raise TypeError(f"basis must be a python-control model or an (A, B) pair, got {describe(basis)}") \
                    from None
        n_u = data_exps[0].n_inputs
        if A.ndim != 2 or A.shape[0] != A.shape[1] or B.shape != (A.shape[0], n_u):
            raise ValueError(f"basis must have a square A and B with {n_u} columns (one per input), got A "
                             f"{A.shape} and B {B.shape}")
        if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
            raise ValueError("basis: A must be stable (every eigenvalue strictly inside the unit circle)")
        return shared_spec(A, B), {}
    sub = estimate_subspace(data_exps, n_states, delays=delays, feedthrough=feedthrough)
    own = sub._delay_free_model()                       # the subspace model's own states, without dead times
    return shared_spec(own.A, own.B), {"initial_basis": f"subspace (CVA) model of order {sub.order}",
                               "subspace_order_choice": sub.order_choice}


def estimate_obf(data, *, poles=None, n_poles=None, structure: str = "per_input", basis=None, n_repeat: int = 1,
                 delays=None, domain: str = "z", feedthrough: bool = False, regularization: str = "tc",
                 criterion: str = "aic", n_poles_max: int | None = None, transient="auto",
                 max_iter: int = 50, search_samples: int = 5000,
                 max_time_constant: float | None = None) -> "OBFResult":
    """Estimate a MIMO output-error model with generalised orthonormal basis functions (GOBF).

    For output ``i`` the model is ``y_i(t) = sum_j L_ij^T V_j(q) u_j(t - d_ij) + D_ij u_j(t - d_ij) + e_i(t)``
    with ``V_j`` the orthonormal basis functions of the poles of input ``j`` (see :func:`obf_basis`), repeated
    *n_repeat* times, and ``D = 0`` unless *feedthrough*.  With ``structure="shared"`` a single multi-input
    orthonormal basis whose state all inputs share replaces the per-input bases (a state-space-like structure:
    ``n`` poles are ``n`` states).  The coefficients are the regularised (default) or plain least-squares
    output-error estimate; the poles are given or chosen automatically.

    Parameters
    ----------
    data : IOData or list of IOData
        Estimation data (several experiments are stacked, each filtered from zero initial state).  The data's
        preprocessing history is copied into the result; when it records a ``highpass`` prefilter, the filter's
        free-response modes are added as nuisance regressors per output and experiment (docs/method.md §3).
    poles : sequence, or list of sequences (one per input), optional
        Fixed basis poles (``structure="per_input"``): discrete (``|xi| < 1``), or continuous-time in rad/s with
        ``domain="s"``.  A single sequence is used for every input.  Default: automatic (below).
    n_poles : int or sequence of int, optional
        Number of poles: per input channel for ``"per_input"`` (one value for all inputs or one per input), in all
        (the number of states) for ``"shared"``.  Default: chosen by *criterion*.
    structure : {"per_input", "shared"}
        Poles per input channel (default), or one basis shared by all inputs, built from a subspace model of
        *n_poles* states (:func:`sysid.estimate_subspace`, CVA) in input-normal form, or from *basis*.
    basis : control.StateSpace or (A, B), optional
        ``structure="shared"`` only: the basis generator (its ``A, B``; brought to input-normal form).
    n_repeat : int
        Number of repetitions of the basis (the inner function is applied ``n_repeat`` times), default 1;
        ``"per_input"`` only.
    delays : int or array_like, optional
        Dead times in samples: a scalar, one per input, or an ``(n_outputs, n_inputs)`` array (``"shared"``: the
        same for every output).  Default 0.  The model contains them (shift-register states).
    domain : {"z", "s"}
        Whether given *poles* are discrete or continuous-time (rad/s).
    feedthrough : bool, sequence of bool or sequence of str
        Estimate direct terms ``D``: ``True`` for every output, ``False`` (default) for none, or per output (one
        bool per output, or the names of the outputs that have them; the other rows of ``D`` are zero).
    regularization : {"tc", "none"}
        ``"tc"`` (default): the coefficients are the posterior mean under the prior a TC kernel on the impulse
        responses induces on them, with its scale per input and decay per output chosen by marginal likelihood
        (empirical Bayes; docs/method.md §6); their covariance is the posterior covariance and the effective
        number of parameters (:attr:`OBFResult.dof`) the trace of the hat matrix.  ``"none"``: plain least squares
        (covariance ``sigma^2 (R^T R)^-1``).  The pole search itself always uses plain least squares.
    criterion : {"aic", "bic", "foe", "fpe"}
        Automatic order: information criterion on the weighted output-error cost over the stage-wise pole search
        (d counts the coefficients and one parameter per pole; for ``"foe"`` each pole is counted by the noise fit
        of its search instead, as in :func:`sysid.select_order`).  Default ``"aic"``: it under-models less often
        than BIC, and under-modelling costs more accuracy than one spare pole.  ``"shared"`` uses the subspace
        estimator's AIC order.
    n_poles_max : int, optional
        Automatic order: largest number of poles per input tried (default ``min(10, ...)`` limited by the data).
    transient : {"auto", "none"} or int
        ``"auto"``: nuisance regressors for a recorded highpass prefilter; ``"none"``; or a number of samples
        dropped from the cost at the start of each experiment.
    max_iter : int
        Iterations of the final pole refinement.
    max_time_constant : float, optional
        Automatic poles: the slowest time constant [s] the search may use.  Default: a third of the longest
        experiment (a mode that does not settle within the record cannot be told from drift, and poles pushed
        towards z = 1 make the low-frequency gain arbitrary: docs/method.md §5).
    search_samples : int
        Automatic poles on long records (more than 1.25 times this): the stage-wise search and the choice of the
        order run on the leading *search_samples* samples; the poles picked are then refined on all the data.
        Default 5000 (fewer leading samples were measured to under-model an input now and then on a 2 x 2
        process plant at N = 20000; this costs about 15 % more search time than 4000).

    Returns
    -------
    OBFResult

    Warns
    -----
    IllConditionedWarning
        When an input is (nearly) collinear with the others or the regressors are ill-conditioned.

    Notes
    -----
    On real plant records the automatic order (an information criterion on the estimation data) can over-fit:
    :func:`sysid.select_order` chooses structure and order on held-out data and is the automatic path of
    ``sysid fit``.

    Automatic poles (Van den Hof, Heuberger, Bokor 1995, section 6, made robust): a first output-error fit with
    twelve real poles spread over the time scales the record resolves sets the output weights (inverse residual
    standard deviations); then a stage-wise search starts from one pole per input and repeatedly appends the
    (input, real pole) whose new basis function lowers the weighted output-error cost most (a rank-one update,
    because appending a pole to a Takenaka-Malmquist cascade keeps the existing functions), and after each
    addition refines all poles by Levenberg-Marquardt on the variable-projection cost (Golub and Pereyra 1973;
    Kaufman's Jacobian).  Real poles of an input are grouped in pairs that may become complex.  The stage with the
    best criterion is kept; then a backward step (not for ``"foe"`` or fixed *n_poles*) drops, per input, the pole
    or pair whose absence raises the cost least, refines, and keeps the smaller model when the criterion on all
    the data prefers it (the forward path may give an input a spare pole while another input's poles are still
    unresolved).  The result is refined to convergence.  The search refuses poles slower than
    *max_time_constant* (docs/method.md §5).

    Confidence regions: with automatic poles (``"per_input"``, ``n_repeat=1``), :attr:`OBFResult.cov_poles` holds
    the covariance of the poles found and :meth:`OBFResult.frequency_response` adds their share to that of the
    coefficients (delta method; docs/method.md §4.5).  With given poles, a shared basis or ``n_repeat > 1`` the
    regions are conditional on the poles.

    References
    ----------
    P. M. J. Van den Hof, P. S. C. Heuberger, J. Bokor, "System identification with generalized orthonormal basis
    functions", Automatica 31(12):1821-1834, 1995.  P. S. C. Heuberger, P. M. J. Van den Hof, O. H. Bosgra, "A
    generalized orthonormal basis for linear dynamical systems", IEEE TAC 40(3):451-465, 1995.  G. H. Golub,
    V. Pereyra, "The differentiation of pseudo-inverses and nonlinear least squares problems whose variables
    separate", SIAM J. Numer. Anal. 10(2):413-432, 1973.  T. Chen, L. Ljung, "Regularized system identification
    using orthonormal basis functions", ECC 2015.  L. Ljung, System Identification, 2nd ed., 1999, sections 4.2 and
    7.3 (output-error models).
    """
    exps = as_experiments(data)
    check_choice("domain", domain, {"z", "s"})
    check_choice("criterion", criterion, {"bic", "aic", "foe", "fpe"})
    check_choice("structure", structure, set(STRUCTURES))
    check_choice("regularization", regularization, set(REGULARIZATIONS))
    feedthrough = feedthrough_rows(feedthrough, exps[0].outputs)
    n_repeat = check_int("n_repeat", n_repeat, minimum=1)
    max_iter = check_int("max_iter", max_iter, minimum=0)
    search_samples = check_int("search_samples", search_samples, minimum=10)
    ref = exps[0]
    n_u, dt = ref.n_inputs, ref.dt
    prob, D, tinfo = _prepare(exps, delays, transient, feedthrough)
    if poles is not None and n_poles is not None:
        raise ValueError("give either poles (fixed) or n_poles (automatic poles), not both")
    if structure == "shared":
        if poles is not None:
            raise ValueError("structure='shared' takes its basis from basis=(A, B) or a subspace model of n_poles "
                             "states, not from poles; poles shared by inputs with a basis each: pass one pole "
                             "sequence with structure='per_input'")
        if n_repeat != 1:
            raise ValueError(f"n_repeat must be 1 with structure='shared', got {n_repeat}")
        if basis is not None and n_poles is not None:
            raise ValueError("give either basis or n_poles with structure='shared', not both")
        npl = None if n_poles is None else check_int("n_poles", n_poles, minimum=1)
        spec, search_info = _shared_basis(exps, basis, npl, D, feedthrough)
        _check_size(prob, n_basis(spec, n_u))
        return _final_fit(exps, prob, spec, D, tinfo, np.ones(ref.n_outputs), search_info, basis is None,
                          regularization, n_repeat=1)
    if basis is not None:
        raise ValueError("basis is for structure='shared'; with structure='per_input' give poles")
    fixed_orders = _parse_n_poles(n_poles, n_u)
    weights = np.ones(ref.n_outputs)
    search_info = {}
    if poles is None:
        poles_in, weights, search_info = _search_poles(prob, fixed_orders, n_repeat, criterion, n_poles_max,
                                                       max_iter, search_samples, max_time_constant, dt)
    else:
        poles_in = _parse_poles(poles, n_u, dt, domain)
        _check_size(prob, n_repeat * sum(len(p) for p in poles_in))
    res = _final_fit(exps, prob, per_input_spec(poles_in, n_repeat), D, tinfo, weights, search_info,
                     poles is None, regularization, n_repeat=n_repeat, poles_one=poles_in)
    if poles is None and fixed_orders is None and "first_poles" in search_info:
        res = _simplest_guard(res, exps, search_info.pop("first_poles"))
    return res


def refit_coefficients(res: "OBFResult", exps, spec: dict | None = None) -> "OBFResult":
    """The coefficients of *res* (same poles or basis, or those of *spec*; same feedthrough, delays and
    regularisation) refitted on *exps*."""
    prob, D, tinfo = _prepare(exps, res.delays, "none" if not res.nuisance_params.size else "auto",
                              res.feedthrough_outputs if res.feedthrough_outputs is not None
                              else res.feedthrough_params is not None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        return _final_fit(exps, prob, res._spec if spec is None else spec, D, tinfo, res.weights, {}, False,
                          res.regularization, n_repeat=res.n_repeat)


def _simplest_guard(res: "OBFResult", exps, first_poles) -> "OBFResult":
    """Automatic order on the estimation data: compare, on the held-out last third of the record, the model chosen
    with the simplest one of the search (its first stage), both with their coefficients refitted on the first two
    thirds; warn when the simplest does better (the criterion over-fitted)."""
    from ._holdout import holdout_fit, split_holdout

    try:
        est, tails = split_holdout(exps, 1 / 3, min_samples=max(20, 4 * max(res.n_poles)))
        chosen = float(np.mean(holdout_fit(refit_coefficients(res, est).model, tails)[0]))
        simple = refit_coefficients(res, est, per_input_spec(first_poles, res.n_repeat))
        simplest = float(np.mean(holdout_fit(simple.model, tails)[0]))
    except (DataError, ValueError, np.linalg.LinAlgError):
        return res
    if not (chosen >= simplest):
        note = (f"the order chosen by {res.search.get('criterion')} ({res.n_poles} poles per input) simulates the "
                f"last third of the record worse ({chosen:.1f} %) than the simplest model of the search (one pole "
                f"per input: {simplest:.1f} %), both fitted on the first two thirds: it over-fits; choose structure "
                "and order on held-out data (sysid.select_order)")
        warnings.warn(note, OverfitWarning, stacklevel=3)
        return res.with_notes([note])
    return res


class OverfitWarning(UserWarning):
    """A model chosen by an in-sample criterion simulates held-out data worse than a simpler one."""


def _check_size(prob, n_cols):
    n_keep = int(prob.keep.sum())
    need = n_cols + prob.n_extra()
    if need >= n_keep:
        raise DataError(f"too few samples: {n_keep} samples in the cost for {need} parameters per output; "
                        f"at least {need + 1} are needed: use fewer poles or more data")


def _search_poles(prob, fixed_orders, n_repeat, criterion, n_poles_max, max_iter, search_samples,
                  max_time_constant, dt):
    """The automatic per-input pole search (see :func:`estimate_obf`): poles per input, output weights, record."""
    n_u = prob.n_inputs
    n_keep = int(prob.keep.sum())
    extra = prob.n_extra()
    cap = max(1, int((n_keep // 3 - extra) // max(n_u, 1)))
    n_max = min(10, cap) if n_poles_max is None else check_int("n_poles_max", n_poles_max, minimum=1)
    if fixed_orders is not None:
        _check_size(prob, n_repeat * sum(fixed_orders))
    _check_size(prob, n_repeat * n_u)
    n_long = max(len(u) for u in prob.us)
    min_rate = 3.0 / n_long if max_time_constant is None else \
        dt / check_positive("max_time_constant", max_time_constant)
    weights = _initial_weights(prob)
    # stage-wise search on the leading part of long records, then refinement on all the data
    sub = prob if n_keep <= 1.25 * search_samples else _subproblem(prob, search_samples)
    stages = _grow_poles(sub, weights, n_max=[n_max] * n_u, fixed_orders=fixed_orders, min_rate=min_rate,
                         criterion=criterion)
    crits = [_criterion_value(sub, s, weights, criterion) for s in stages]
    pick = len(stages) - 1 if fixed_orders is not None else int(np.argmin(crits))
    layout, alpha0 = stages[pick]["layout"], stages[pick]["alpha"]
    n_sub_iter, pruned = 0, []
    if fixed_orders is None and criterion != "foe":
        layout, alpha0, n_prune_iter, pruned = _prune_round(prob, sub, layout, alpha0, weights, criterion,
                                                            min_rate=min_rate)
        n_sub_iter += n_prune_iter
    if sub is not prob:   # converge on the cheap leading part first, then polish on all the data
        alpha0, _, _, info0 = _refine_poles(sub, layout, alpha0, weights, max_iter=max_iter, tol=1e-8,
                                            min_rate=min_rate)
        n_sub_iter += int(info0["n_iter"])
    alpha, _, _, info = _refine_poles(prob, layout, alpha0, weights, max_iter=max_iter, tol=1e-7,
                                      min_rate=min_rate)
    ends = np.cumsum([sum(k) for k in layout])
    poles_in = [_poles_from_groups(k, alpha[a:b]) for k, a, b in zip(layout, np.r_[0, ends[:-1]], ends)]
    search_info = dict(
        stages=[dict(orders=[sum(k) for k in s["layout"]], cost=s["cost"], criterion=c, n_iter=s["n_iter"],
                     **({"search_excess_dof": s["search_excess"]} if "search_excess" in s else {}))
                for s, c in zip(stages, crits)],
        picked=pick, pruned_inputs=pruned,
        n_iter=int(info["n_iter"] + n_sub_iter + sum(s["n_iter"] for s in stages)),
        search_samples=int(sub.keep.sum()), final_iterations=int(info["n_iter"]), status=info["status"],
        criterion=criterion,
        first_poles=[_poles_from_groups(k, stages[0]["alpha"][a:b]) for k, a, b in
                     zip(stages[0]["layout"], np.r_[0, np.cumsum([sum(k) for k in stages[0]["layout"]])[:-1]],
                         np.cumsum([sum(k) for k in stages[0]["layout"]]))])
    return poles_in, weights, search_info


# ---------------------------------------------------------------------------------------------- coefficients
def _coefficients(prob, spec, regularization):
    """Coefficients of every output for the basis *spec*: ``theta`` ``(n_y, p_model + n_nuis)``, covariance of the
    model part ``(n_y, p_model, p_model)``, noise variance, effective parameters, residuals, hyperparameters."""
    n_y, n_u = prob.n_outputs, prob.n_inputs
    p_model = n_basis(spec, n_u) + prob.n_feed
    n_nuis = prob.nuisance.shape[1]
    keep = prob.sel
    n_keep = int(prob.keep.sum())
    theta = np.zeros((n_y, p_model + n_nuis))
    cov = np.zeros((n_y, p_model, p_model))
    sigma2, dof = np.zeros(n_y), np.zeros(n_y)
    resid = np.zeros_like(prob.Y)
    hyper = [None] * n_y
    priors = {}
    nb = n_basis(spec, n_u)
    for g, (idx, Phi) in enumerate(designs(prob, spec)):
        cols = prob.group_columns(g, nb)
        feed_g = len(cols) == p_model + n_nuis and prob.feed
        pm = nb + (prob.n_feed if feed_g else 0)         # this group's model columns
        if regularization == "tc" and feed_g not in priors:
            U = np.vstack(prob.us)
            priors[feed_g] = TCPrior(impulses(spec, n_u, feed_g, impulse_length(slowest_rate(spec), n_keep)),
                                     1.0 / np.maximum(np.mean(U ** 2, axis=0), 1e-300))
        prior = priors.get(feed_g)
        mcols = cols[:pm]
        Pk = Phi[keep]
        _warn_conditioning(Pk[:, :pm], regularization)
        if regularization == "none":
            Q, R = scipy.linalg.qr(Pk, mode="economic", check_finite=False)
            Rinv_T = scipy.linalg.solve_triangular(R, np.eye(R.shape[0]), trans="T")[:, :pm]
        for i in idx:
            y = prob.Ysel[:, i]
            if regularization == "none":
                c = Q.T @ y
                theta[i, cols] = scipy.linalg.solve_triangular(R, c)
                r = y - Q @ c
                sigma2[i] = float(r @ r) / max(n_keep - Pk.shape[1], 1)
                cov[i][np.ix_(mcols, mcols)] = sigma2[i] * (Rinv_T.T @ Rinv_T)
                dof[i] = Pk.shape[1]
            else:
                post = regularised_fit(Pk[:, :pm], y, prior, Pk[:, pm:] if n_nuis else None)
                theta[i, mcols], theta[i, p_model:] = post.theta, post.eta
                r = y - Pk @ theta[i, cols]
                sigma2[i] = float(r @ r) / max(n_keep - post.dof, 1)
                cov[i][np.ix_(mcols, mcols)] = post.cov * (sigma2[i] / post.sigma2)
                dof[i] = post.dof
                hyper[i] = post.hyper
            resid[keep, i] = r
    return theta, cov, sigma2, dof, resid, hyper


def _warn_conditioning(Pk, regularization):
    if Pk.shape[1] == 0:
        return
    s = np.linalg.svd(Pk / np.maximum(np.linalg.norm(Pk, axis=0), 1e-300), compute_uv=False)
    cond = s[0] / max(s[-1], 1e-300)
    if cond > 1e8:
        what = ("the prior holds the coefficients, but their uncertainty is large"
                if regularization == "tc" else "the coefficients and their covariance are unreliable")
        warnings.warn(f"the GOBF regressors are ill-conditioned (condition number {cond:.1e} after column "
                      "scaling): poles nearly coincide, lie too close to z = 1 for the record length, or the inputs "
                      f"do not excite them; {what}", IllConditionedWarning, stacklevel=4)


def _final_fit(exps, prob, spec, D, tinfo, weights, search_info, auto, regularization, *, n_repeat,
               poles_one=None):
    ref = exps[0]
    n_u, dt = ref.n_inputs, ref.dt
    theta, cov, sigma2, dof, resid_all, hyper = _coefficients(prob, spec, regularization)
    poles_in = spec_poles(spec, n_u) if poles_one is None else [np.asarray(p, complex) for p in poles_one]
    pole_unc, notes = None, []
    if auto and spec["kind"] == "per_input" and n_repeat > 1:
        notes.append("the poles were searched for one basis repetition, so their uncertainty is not propagated to "
                     f"this model of {n_repeat} repetitions: its confidence regions are conditional on the poles "
                     "and optimistic (docs/method.md §4.5)")
    elif auto and spec["kind"] == "per_input":
        try:
            pole_unc = estimate_pole_uncertainty(prob, spec, theta, sigma2)
        except (np.linalg.LinAlgError, ValueError) as exc:
            notes.append(f"the uncertainty of the searched poles could not be computed ({exc}); the confidence "
                         "regions are conditional on the poles and optimistic")
    nb = n_basis(spec, n_u)
    p_model = nb + prob.n_feed
    feed = theta[:, nb:p_model].copy() if prob.feed else None
    model = model_ss(spec, theta[:, :nb], feed, D, dt, ref.inputs, ref.outputs)
    keep = prob.keep
    yhat = prob.Y - resid_all
    yhat_model = yhat - prob.nuisance @ theta[:, p_model:].T if prob.nuisance.shape[1] else yhat.copy()
    Yk = prob.Y[keep]
    fitp = 100.0 * (1.0 - np.linalg.norm(resid_all[keep], axis=0) /
                    np.maximum(np.linalg.norm(Yk - Yk.mean(axis=0), axis=0), 1e-300))
    step = {"step": "estimate_obf", "structure": spec["kind"],
            "poles_real": [np.real(p).tolist() for p in poles_in],
            "poles_imag": [np.imag(p).tolist() for p in poles_in], "n_repeat": n_repeat,
            "delays_samples": D.tolist(), "feedthrough": feedthrough_label(prob.feed_rows, ref.outputs),
            "regularization": regularization,
            "automatic_poles": bool(auto), **tinfo, "n_experiments": len(exps), "n_samples": int(keep.sum())}
    if auto and "criterion" in search_info:
        step.update(n_iter=search_info["n_iter"], criterion=search_info["criterion"],
                    orders=[len(p) for p in poles_in])
    return OBFResult(model=model, poles=[p.copy() for p in poles_in], n_repeat=n_repeat, delays=D,
                     params=theta[:, :nb].copy(), cov_params=cov, noise_variance=sigma2, residuals=resid_all,
                     fitted=yhat_model, measured=prob.Y.copy(), keep=keep.copy(), fit_percent=fitp,
                     dt=dt, inputs=list(ref.inputs), outputs=list(ref.outputs), input_units=list(ref.input_units),
                     output_units=list(ref.output_units), history=ref.history + [jsonable(step)],
                     search=search_info, nuisance_params=theta[:, p_model:].copy(), weights=weights,
                     experiment_bounds=prob.bounds.copy(), structure=spec["kind"], feedthrough_params=feed,
                     regularization=regularization, dof=dof, hyperparameters=hyper,
                     feedthrough_outputs=prob.feed_rows.copy(), notes=notes, _spec=spec, _pole_unc=pole_unc)


# ---------------------------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False, kw_only=True)
class OBFResult(EstimationResult):
    """Result of :func:`estimate_obf`.

    Attributes
    ----------
    model : control.StateSpace
        Discrete model (``dt``, named inputs and outputs) of the *preprocessed* data the fit used (see
        :attr:`history`; :func:`sysid.save_model` undoes recorded scaling).
    poles : list of ndarray
        Discrete basis poles per input channel (one repetition; ``"shared"``: the same poles for every input).
    structure : {"per_input", "shared"}
        Model structure (:func:`estimate_obf`).
    params : ndarray (n_outputs, n_basis)
        Basis coefficients per output: ``"per_input"`` input-major (all basis functions of input 0, then input 1,
        ...), ``"shared"`` the output matrix ``C`` of the shared basis.
    feedthrough_params : ndarray (n_outputs, n_inputs) or None
        Direct terms ``D`` (``None`` without feedthrough; rows of outputs without direct terms are zero).
    feedthrough_outputs : ndarray (n_outputs,) of bool
        Which outputs have direct terms.
    cov_params : ndarray (n_outputs, p, p)
        Covariance of each output's model coefficients ``[params | feedthrough_params]`` (conditional on the
        poles; posterior covariance when regularised).  With searched poles, :attr:`cov_poles` holds the poles'
        covariance and :meth:`frequency_response` combines both (docs/method.md §4.5).
    noise_variance : ndarray (n_outputs,)
        Residual variance per output (corrected by the effective number of parameters).
    dof : ndarray (n_outputs,)
        Effective number of parameters per output (trace of the hat matrix; the plain count without
        regularisation), nuisance columns included.
    hyperparameters : list of dict or None
        Per output, the prior's scale per input, decay and noise variance chosen by marginal likelihood.
    residuals : ndarray (n_samples, n_outputs)
        Output errors on the estimation data (experiments stacked; zero on rows not in the cost).
    fit_percent : ndarray (n_outputs,)
        ``100 (1 - |y - y_hat| / |y - mean y|)`` on the estimation data (MATLAB's NRMSE fit).
    search : dict
        Automatic poles: the stages of the pole search (orders, cost, criterion, iterations), the stage picked,
        the inputs that lost a pole in the backward step (``pruned_inputs``), the total number of
        Levenberg-Marquardt iterations and the final status; ``"shared"``: where the basis came from.  Empty for
        fixed poles.
    notes : list of str
        Warnings the estimate deserves (also in :meth:`summary`).
    """

    poles: list
    n_repeat: int
    delays: np.ndarray
    params: np.ndarray
    cov_params: np.ndarray
    noise_variance: np.ndarray
    keep: np.ndarray
    search: dict
    nuisance_params: np.ndarray
    weights: np.ndarray
    experiment_bounds: np.ndarray
    structure: str = "per_input"
    feedthrough_params: np.ndarray | None = None
    feedthrough_outputs: np.ndarray | None = None
    regularization: str = "none"
    dof: np.ndarray | None = None
    hyperparameters: list | None = None
    _spec: dict = field(default_factory=dict)
    _pole_unc: PoleUncertainty | None = None

    def with_notes(self, notes) -> "OBFResult":
        """A copy with *notes* added (warnings found after the fit, e.g. on held-out data)."""
        import dataclasses

        return dataclasses.replace(self, notes=list(self.notes) + [n for n in notes if n not in self.notes])

    # ---------------------------------------------------------------------------------------------- derived
    @property
    def n_poles(self) -> list[int]:
        """Number of basis poles per input channel (one repetition)."""
        return [len(p) for p in self.poles]

    @property
    def n_states(self) -> int:
        """States of the model without the dead-time shift registers."""
        return int(self.model.nstates - sum(int(self.delays[:, j].max()) for j in range(len(self.inputs))))

    @property
    def n_params(self) -> int:
        """Estimated real coefficients per output (model part: basis and feedthrough; nuisance excluded)."""
        return int(self.params.shape[1] + (0 if self.feedthrough_params is None else self.feedthrough_params.shape[1]))

    def _feed_text(self) -> str:
        if self.feedthrough_params is None:
            return ""
        rows = self.feedthrough_outputs
        if rows is None or np.all(rows):
            return "; direct feedthrough"
        return "; direct feedthrough on " + ", ".join(o for o, r in zip(self.outputs, rows) if r)

    @property
    def cov_poles(self) -> np.ndarray | None:
        """Covariance of the searched poles, as the ``z^-1`` denominator coefficients of their groups (per input,
        each complex pair and each pair of real poles ``1 + a1 q^-1 + a0 q^-2``, an odd real pole ``1 + a1 q^-1``;
        input-major, ``(a1, a0)`` per group); ``None`` for poles given by the caller, a shared basis or a repeated
        basis (``n_repeat > 1``), whose regions are conditional on the poles (docs/method.md §4.5)."""
        return None if self._pole_unc is None else self._pole_unc.cov.copy()

    @property
    def n_iterations(self) -> int:
        return int(self.search.get("n_iter", 0))

    def continuous_poles(self) -> list[np.ndarray]:
        """Basis poles per input in rad/s (``log(xi) / dt``)."""
        return [np.log(p.astype(complex)) / self.dt for p in self.poles]

    def frequency_response(self, omega=None, *, level: float = 0.95,
                           pole_uncertainty: bool = True) -> FrequencyResponse:
        """Frequency response at *omega* [rad/s] (default :func:`default_omega` of the model) with pointwise
        ``level`` confidence regions.

        ``G_ij(e^{j omega dt}) = (L_ij^T V_j(e^{j omega dt}) + D_ij) e^{-j omega d_ij dt}`` is linear in the
        coefficients, so for given poles ``Cov(Re G, Im G) = [Re v, Im v]^T Cov(theta_i) [Re v, Im v]`` exactly.
        When the poles were searched (:attr:`cov_poles` is not ``None``) and *pole_uncertainty* is true (default),
        the poles' share is added by the delta method: ``g^T Cov(a) g`` with ``g`` the derivative of the response
        of the coefficient fit with respect to the pole coordinates (docs/method.md §4.5).  With
        ``pole_uncertainty=False`` the regions are conditional on the poles.
        """
        from scipy.stats import norm

        omega = default_omega(self.model) if omega is None else check_omega(omega)
        level = check_level(level)
        n_y, n_u = len(self.outputs), len(self.inputs)
        z = np.exp(1j * omega * self.dt)
        V = responses(self._spec, n_u, self.feedthrough_params is not None, z)
        coef = self.params if self.feedthrough_params is None else np.hstack([self.params,
                                                                              self.feedthrough_params])
        nb = self.params.shape[1]
        pu = self._pole_unc if check_bool("pole_uncertainty", pole_uncertainty) else None
        G = np.zeros((len(omega), n_y, n_u), complex)
        C = np.zeros((len(omega), n_y, n_u, 2, 2))
        for i in range(n_y):
            for j in range(n_u):
                v = V[j] * np.exp(-1j * omega * self.dt * self.delays[i, j])[:, None]
                if pu is not None:
                    g = response_gradient(pu, i, j, v, z, v[:, :nb] @ coef[i, :nb])
                    M = np.stack([g.real, g.imag], axis=-1)
                    C[:, i, j] = np.einsum("kna,nm,kmb->kab", M, pu.cov, M)
                nz = np.flatnonzero(np.any(v != 0, axis=0))
                v = v[:, nz]
                G[:, i, j] = v @ coef[i, nz]
                M = np.stack([v.real, v.imag], axis=-1)          # (n_omega, n, 2)
                C[:, i, j] += np.einsum("kna,nm,kmb->kab", M, self.cov_params[i][np.ix_(nz, nz)], M)
        mag = np.abs(G)
        u = np.stack([G.real, G.imag], axis=-1) / np.maximum(mag, 1e-300)[..., None]
        var_mag = np.einsum("...a,...ab,...b->...", u, C, u)
        zq = norm.ppf(0.5 + level / 2)
        sd = np.sqrt(np.maximum(var_mag, 0))
        return FrequencyResponse(omega, G, C, level, np.maximum(mag - zq * sd, 0.0), mag + zq * sd,
                                 list(self.inputs), list(self.outputs))

    def _delay_free_model(self) -> control.StateSpace:
        return model_ss(self._spec, self.params, self.feedthrough_params, np.zeros_like(self.delays), self.dt,
                        self.inputs, self.outputs)

    # ---------------------------------------------------------------------------------------------- reports
    def to_dataframe(self) -> pd.DataFrame:
        """One row per output: fit %, residual standard deviation, coefficients and effective parameters."""
        return pd.DataFrame({"output": self.outputs, "fit_percent": self.fit_percent,
                             "noise_std": np.sqrt(self.noise_variance),
                             "n_params": [self.n_params] * len(self.outputs),
                             "dof": self.dof if self.dof is not None else [np.nan] * len(self.outputs)})

    def poles_table(self) -> pd.DataFrame:
        """One row per (input, pole): discrete pole, continuous pole [rad/s], time constant [s]."""
        rows = []
        for name, p, s in zip(self.inputs, self.poles, self.continuous_poles()):
            for pk, sk in zip(p, s):
                rows.append(dict(input=name, pole=complex(pk), s=complex(sk),
                                 time_constant=float(-1.0 / sk.real) if sk.real < 0 else np.inf))
        return pd.DataFrame(rows)

    def summary(self) -> str:
        how = {"tc": "regularised (TC prior, marginal likelihood)", "none": "least squares"}[self.regularization]
        shape = (f"one basis of {len(self.poles[0])} poles shared by all inputs" if self.structure == "shared"
                 else f"poles per input {self.n_poles}, basis repeated {self.n_repeat}x")
        lines = [f"GOBF output-error model: {len(self.inputs)} inputs, {len(self.outputs)} outputs, dt = "
                 f"{self.dt:g} s, {self.n_params} coefficients per output ({shape}; {how}"
                 + self._feed_text() + ")"]
        if self.search.get("criterion"):
            lines.append(f"Poles chosen automatically ({self.search['criterion']}): {len(self.search['stages'])} "
                         f"stages, {self.search['n_iter']} Levenberg-Marquardt iterations, final "
                         f"{self.search['status']}")
        elif self.search.get("initial_basis"):
            lines.append(f"Basis from the {self.search['initial_basis']}")
        else:
            lines.append("Poles fixed by the caller")
        pole_rows = [(self.inputs[0] if self.structure != "shared" else "all inputs", self.poles[0],
                      self.continuous_poles()[0])]
        if self.structure != "shared":
            pole_rows = list(zip(self.inputs, self.poles, self.continuous_poles()))
        for name, p, s in pole_rows:
            lines.append(f"  poles of {name}: " + ", ".join(f"{complex(q):.6g}" for q in p))
            lines.append("    (rad/s)       " + ", ".join(f"{complex(q):.4g}" for q in s))
        if np.any(self.delays):
            lines.append(f"Delays [samples]: {self.delays.tolist()}")
        for i, (name, f, s2) in enumerate(zip(self.outputs, self.fit_percent, self.noise_variance)):
            extra = f"   effective parameters {self.dof[i]:.1f}" if self.dof is not None else ""
            lines.append(f"  fit {name}: {f:6.2f} %   residual std {np.sqrt(s2):.4g}{extra}")
        return "\n".join(lines + self._notes_lines())

