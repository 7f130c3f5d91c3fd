#!/usr/bin/env python
"""Reproduce the paper's column study end to end: plant-test log -> validated PI controller.

Stages (one progress line each, with its time):

1. load the identification and validation logs (``sysid.read_csv``);
2. preprocessing: delay compensation (``estimate_delays``, ``shift``), mean removal, scaling with eq. (18),
   the highpass prefilter GF (section 4.3);
3. GOBF estimation with FOE order selection (``select_order``, ``estimate_obf``);
4. reduction with the weight GW to eq. (19)'s form (``reduce_model``), compared with eq. (19);
5. invalidation on the data (Poolla et al. 1994, ``invalidate``, ``frequency_bounds``) plus the 170 s delay bound;
6. ``l_Delta`` and its fitted rational weight (``combine_uncertainty``, ``fit_weight``);
7. Q-parametrisation design with Table 1's parameters (``design.qparam_design``);
8. PI controller (``design.reduce_pi``): reduced from K0, or tuned in closed loop where the reduction misses a
   specification (``pi.method`` in the report: ``"reduced"`` or ``"tuned"``);
9. checks of K0, the PI and the paper's PI (eq. 22) on the identified model, all evaluated the same way
   (``design.check``, scaled loop, convention B of ``docs/method.md`` §1);
10. closed-loop simulation on the surrogate plant (setpoint change and heat-flow step, section 4.5 / Fig. 9);
11. figures, ``report.md`` and ``report.json`` (all times in seconds).

Everything is written to ``DIR`` (default ``out/column/``) whole or not at all: the run builds a temporary
directory beside it and renames it at the end; a failed run leaves any previous ``DIR`` untouched and prints one
line naming the stage that failed (exit code 1; 2 for bad command-line values).

Usage::

    python scripts/reproduce_column.py [--out DIR] [--quick] [--data CSV] [--validation CSV]
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT / "datasets" / "column_identification.csv"
DEFAULT_VALIDATION = ROOT / "datasets" / "column_validation.csv"
INPUTS = ["reflux_ratio", "acetic_acid_feed"]
OUTPUTS = ["x_MeAc", "x_H2O"]
#: frequencies [rad/s] at which |l_Delta| is reported
WEIGHT_AT = (1e-4, 1e-3, 1e-2)
#: a multiplicative bound above this says "no model" (+20 dB); the data bound is capped there (beyond the band the
#: GBN excites, the Smith-Doyle ratio is noise over a vanishing model output)
L_CEILING = 10.0
#: the rational weight is fitted up to this frequency [rad/s] (above the closed-loop bandwidth, below Nyquist)
W_FIT_MAX = 0.05
#: below the informed band the data bound grows as 1/omega up to this level (kept below 1 so that integral action
#: stays admissible: a bound >= 1 at DC would say no controller with integral action is robustly stable)
L_LOW_CEILING = 0.8
#: orders of the fitted shape W_m and of the rational weight l_Delta (complex pole-zero pairs allowed)
SHAPE_ORDER, WEIGHT_ORDER = 6, 5
#: the band of the relH2 comparison with eq. (19) [rad/s], 50 log-spaced points
RELH2_BAND = (1e-4, 1e-2, 50)


class StageError(Exception):
    """A stage failed; carries the stage name and the original exception."""

    def __init__(self, stage, exc):
        super().__init__(f"{type(exc).__name__}: {exc}")
        self.stage, self.exc = stage, exc


def _generator():
    """The surrogate column of ``scripts/make_column_dataset.py`` (loaded as a module)."""
    name = "make_column_dataset"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / "make_column_dataset.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def _need(module, name, where):
    """``module.name`` or a clear error saying which part of the toolbox is missing."""
    obj = getattr(module, name, None)
    if obj is None:
        raise RuntimeError(f"{module.__name__}.{name} is not available (expected in {where}); this stage cannot run")
    return obj


# ------------------------------------------------------------------------------------------------ helpers
def _sandwich(G, Lm, Rm):
    """``Lm G Rm`` for constant matrices; a TransferFunction stays a TransferFunction when both are diagonal."""
    import control

    Lm, Rm = np.asarray(Lm, dtype=float), np.asarray(Rm, dtype=float)
    if isinstance(G, control.TransferFunction) and np.allclose(Lm, np.diag(np.diag(Lm))) \
            and np.allclose(Rm, np.diag(np.diag(Rm))):
        ny, nu = G.noutputs, G.ninputs
        num = [[np.atleast_1d(np.squeeze(G.num[i][j])) * Lm[i, i] * Rm[j, j] for j in range(nu)] for i in range(ny)]
        den = [[np.atleast_1d(np.squeeze(G.den[i][j])) for j in range(nu)] for i in range(ny)]
        return control.tf(num, den, G.dt, inputs=G.input_labels, outputs=G.output_labels)
    S = control.ss(G)
    return control.ss(S.A, S.B @ Rm, Lm @ S.C, Lm @ S.D @ Rm, S.dt, inputs=S.input_labels,
                      outputs=S.output_labels)


def _scaled(G, L, R):
    """``Gs = L G R`` for a python-control model (eq. 18)."""
    return _sandwich(G, L, R)


def _freq(G, omega):
    from sysid._lti import freqresp

    return freqresp(G, omega)


def _rel_h2(G_hat, G_ref, omega):
    """``sqrt(sum_w ||G_hat - G_ref||_F^2 / sum_w ||G_ref||_F^2)`` on *omega* (relative H2-type error)."""
    A, B = _freq(G_hat, omega), _freq(G_ref, omega)
    return float(np.sqrt(np.sum(np.abs(A - B) ** 2) / np.sum(np.abs(B) ** 2)))


def _rel_error_output_mult(G_true, G_model, omega):
    """``sigma_max((G_true - G_model) G_model^-1)(j w)``: the output-multiplicative error of *G_model*."""
    A, B = _freq(G_true, omega), _freq(G_model, omega)
    out = np.empty(len(omega))
    for k in range(len(omega)):
        E = (A[k] - B[k]) @ np.linalg.pinv(B[k])
        out[k] = np.linalg.svd(E, compute_uv=False)[0]
    return out


def _mag(weight, omega):
    return np.abs(_freq(weight, omega)[:, 0, 0])


def _band(mask, omega):
    """The widest contiguous frequency band where *mask* holds, as (lo, hi) or None."""
    best, cur = None, None
    for k, ok in enumerate(mask):
        if ok:
            cur = (cur[0], k) if cur else (k, k)
            if best is None or cur[1] - cur[0] > best[1] - best[0]:
                best = cur
        else:
            cur = None
    return None if best is None else (float(omega[best[0]]), float(omega[best[1]]))


def _pi_gains(K):
    """(kp, ki) matrices of a PI ``kp + ki/s`` per element (python-control TransferFunction)."""
    gen = _generator()
    return gen._discrete_pi(K)


def _unscale_controller(Ks, L, R):
    """``K = R Ks L`` (inverse of ``Ks = R^-1 K L^-1``, eq. 18)."""
    return _sandwich(Ks, R, L)


# ------------------------------------------------------------------------------------------------ stages
def stage_load(ctx):
    import sysid

    def read(path, what):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{what} log {str(path)!r} not found")
        return sysid.read_csv(path, inputs=INPUTS, outputs=OUTPUTS, time="time")

    ctx["data"] = read(ctx["args"].data, "identification")
    ctx["val"] = read(ctx["args"].validation, "validation")
    d = ctx["data"]
    for dd, what in ((d, "identification"), (ctx["val"], "validation")):
        if dd.input_units != ["-", "mol/s"] or dd.output_units != ["mol/mol", "mol/mol"]:
            raise ValueError(f"{what} log: expected units [-], [mol/s] for the inputs and [mol/mol] for the outputs "
                             f"(eq. 19 is in these physical units), got {dd.input_units} / {dd.output_units}")
    if ctx["val"].dt != d.dt:
        raise ValueError(f"validation log has dt = {ctx['val'].dt:g} s, identification log {d.dt:g} s")
    return (f"{d.n_samples} + {ctx['val'].n_samples} samples at dt = {d.dt:g} s "
            f"({d.n_samples * d.dt:g} s + {ctx['val'].n_samples * d.dt:g} s)")


def stage_preprocess(ctx):
    import sysid

    data, val = ctx["data"], ctx["val"]
    est = sysid.estimate_delays(sysid.remove_means(data))
    d = np.asarray(est.delays, dtype=int)
    # one transport delay for the whole column (the surrogate's and the paper's case): the median of the channel
    # estimates (rounded down); the spread of the true delay is left to the 170 s delay weight
    common = int(np.floor(np.median(d)))
    ctx["delays_estimated"] = d.tolist()
    ctx["delay_samples"] = common
    L, R = sysid.paper.scaling()
    ctx["L"], ctx["R"] = L, R
    q = ctx["quick"]

    def chain(x):
        x = sysid.shift(x, common) if common else x
        x = sysid.remove_means(x)
        x = sysid.scale(x, output_scale=L, input_scale=R)
        return sysid.highpass(x)

    ctx["data_f"] = chain(data)
    ctx["val_f"] = chain(val)
    ctx["data_shifted"] = sysid.shift(data, common) if common else data
    return (f"delays per channel {d.tolist()} samples -> common delay {common} samples ({common * data.dt:g} s); "
            f"means removed, eq. (18) scaling, GF highpass{' (quick)' if q else ''}")


def stage_estimate(ctx):
    import sysid

    select_order = _need(sysid, "select_order", "sysid/_order.py")
    orders = range(1, 4) if ctx["quick"] else range(1, 9)
    # modes slower than the prefilter's corner (1/3.162e-4 s) are what GF removes: the data cannot resolve them
    # (and the 10 h record is shorter than one period at 1e-4 rad/s), so the pole search stops there
    tmax = 1.0 / 3.162e-4
    res = select_order(ctx["data_f"], orders=orders, criterion="foe", validation=ctx["val_f"],
                       max_time_constant=tmax)
    ctx["order_result"] = res
    table = res.table
    ctx["order_foe"] = int(res.best_order)
    ctx["order_validation"] = int(table["order"][int(np.argmin(table["validation_loss"].to_numpy()))])
    # FOE assumes the residual is white noise; on this plant it is not (drift, nonlinearity, varying delay) and
    # FOE keeps falling over the scan; the separate validation run decides (docs/method.md §8, hold-out)
    used = ctx["order_foe"] if ctx["order_foe"] == ctx["order_validation"] else ctx["order_validation"]
    ctx["model_order"] = used
    ctx["gobf_result"] = res.results[used]
    ctx["gobf"] = res.results[used].model
    ctx["order_rule"] = ("FOE and validation agree" if ctx["order_foe"] == used else
                         f"FOE picks {ctx['order_foe']} (its minimum on the scan), the validation run "
                         f"{ctx['order_validation']}; the validation order is used")
    compare = _need(sysid, "compare", "sysid/_validation.py")
    cmp = compare(ctx["gobf"], ctx["val_f"])
    ctx["val_fit"] = [float(v) for v in np.atleast_1d(cmp.fit_percent)]
    return (f"orders {orders.start}..{orders.stop - 1}: FOE -> {ctx['order_foe']}, validation -> "
            f"{ctx['order_validation']}; using {used}; validation fit "
            f"{', '.join(f'{v:.1f}' for v in ctx['val_fit'])} %")


def stage_reduce(ctx):
    import sysid

    reduce_model = _need(sysid, "reduce_model", "sysid/_freqfit.py")
    gobf = ctx["gobf"]
    G_hi = gobf
    dt = float(G_hi.dt)
    omega = np.logspace(-5, np.log10(0.9 * np.pi / dt), 200)
    red = reduce_model(G_hi, 3, weight="paper", omega=omega)       # eq. (19)'s form: 3rd-order elements
    ctx["reduction"] = red
    Gs = red.model                                  # scaled units (the data were scaled)
    L, R = ctx["L"], ctx["R"]
    import control

    G = _sandwich(Gs, np.linalg.inv(L), np.linalg.inv(R))
    ctx["Gs"], ctx["G"] = Gs, G
    w = np.logspace(np.log10(RELH2_BAND[0]), np.log10(RELH2_BAND[1]), RELH2_BAND[2])
    G19 = sysid.paper.plant()
    ctx["relH2_scaled"] = _rel_h2(Gs, _scaled(G19, L, R), w)
    ctx["relH2_physical"] = _rel_h2(G, G19, w)
    ctx["relH2_gobf_scaled"] = _rel_h2(G_hi, _scaled(G19, L, R), w)
    return (f"3rd-order elements with GW: relH2 vs eq. (19) over 1e-4..1e-2 rad/s = {ctx['relH2_scaled']:.3f} "
            f"(scaled), {ctx['relH2_physical']:.3f} (physical); GOBF model {ctx['relH2_gobf_scaled']:.3f}")


def _noise_estimate(residual):
    """White-noise level ``||d||_2`` of a residual record from its first differences (model error is smooth at
    the sample rate, sensor noise is not): ``sigma_i = std(diff(r_i)) / sqrt(2)``, ``alpha = sqrt(N sum sigma_i^2)``."""
    r = np.asarray(residual, dtype=float)
    sig = np.std(np.diff(r, axis=0), axis=0) / np.sqrt(2.0)
    return float(np.sqrt(r.shape[0] * np.sum(sig ** 2))), sig


def stage_invalidate(ctx):
    import control
    import sysid
    from sysid._lti import simulate

    invalidate = _need(sysid, "invalidate", "sysid/_invalidation.py")
    frequency_bounds = _need(sysid, "frequency_bounds", "sysid/_invalidation.py")
    fit_weight = _need(sysid, "fit_weight", "sysid/_weights.py")
    data = ctx["data_f"]
    Gs_ss = control.ss(ctx["Gs"])
    res = data.y - simulate(control.sample_system(Gs_ss, data.dt, method="zoh"), data.u)
    alpha, sig = _noise_estimate(res)
    ctx["noise_bound"], ctx["noise_sigma"] = alpha, sig.tolist()
    # (b) frequency-dependent bound from the data (Smith-Doyle form on the whole record) and from the GOBF
    # estimate's own confidence regions (which carry the low frequencies the data barely excite)
    w = np.logspace(-5, np.log10(0.8 * np.pi / data.dt), 60)
    sd = frequency_bounds(Gs_ss, data, omega=w, method="smith-doyle", noise_bound=alpha)
    cf = frequency_bounds(Gs_ss, omega=w, method="confidence", estimate=ctx["gobf_result"])
    ctx["fb_sd"], ctx["fb_conf"] = sd, cf
    band = _informed_band(data)
    l_sd, l_cf = _fill_low(w, sd.bound), _fill_low(w, cf.bound)
    l_est = np.minimum(_envelope(w, _fill_low(w, np.maximum(l_sd, l_cf), band[0])), L_CEILING)
    ctx["omega_w"], ctx["l_sd"], ctx["l_cf"], ctx["l_est"] = w, l_sd, l_cf, l_est
    ctx["informed_band"] = band
    fit = w <= W_FIT_MAX
    shape = fit_weight(w[fit], l_est[fit], order=SHAPE_ORDER)
    ctx["shape"] = shape.weight
    ctx["shape_overbound"] = float(shape.overbound)
    # (a) time-domain invalidation (Poolla et al. 1994) of the reduced model on the record with that shape:
    # gamma_min <= 1 certifies that the data do not invalidate the model with uncertainty |W_m| (docs/method.md
    # §10, with the shape from (b)); decimated to <= 400 samples for the solver
    dec = 1 if data.n_samples <= 400 else int(np.ceil(data.n_samples / 400))
    d_inv = sysid.decimate(data, dec) if dec > 1 else data
    r_inv = d_inv.y - simulate(control.sample_system(Gs_ss, d_inv.dt, method="zoh"), d_inv.u)
    r_norm = float(np.linalg.norm(r_inv))
    a_est, _ = _noise_estimate(r_inv)
    # the ADMM needs the more iterations the smaller the noise bound; the estimated sensor-noise level first,
    # a larger bound (reported) only when no certificate comes within the iteration budget
    tries = [a_est, 0.8 * r_norm]
    kw = dict(tol=1e-3, max_iter=4000)
    failures = []
    inv = None
    for a_inv in tries:
        try:
            inv = invalidate(Gs_ss, d_inv, structure="output-multiplicative", weight=ctx["shape"],
                             noise_bound=a_inv, **kw)
            break
        except sysid.SolverError as exc:
            failures.append(f"noise bound {a_inv:.3g}: {exc}")
    if inv is None:
        raise sysid.SolverError("Poolla invalidation gave no certificate: " + "; ".join(failures))
    ctx["inv_failures"] = failures
    ctx["inv_alpha_estimated"] = a_est
    ctx["inv_residual_norm"] = r_norm
    ctx["invalidation"] = inv
    ctx["gamma_min"] = float(inv.gamma_min)
    ctx["gamma_lower"] = float(inv.gamma_lower)
    ctx["inv_samples"], ctx["inv_dt"], ctx["inv_alpha"] = d_inv.n_samples, d_inv.dt, a_inv
    return (f"gamma_min = {ctx['gamma_min']:.3g} for the data-bound shape W_m (certified bracket "
            f"[{ctx['gamma_lower']:.3g}, {ctx['gamma_min']:.3g}], {d_inv.n_samples} samples at {d_inv.dt:g} s, "
            f"noise bound {a_inv:.3g}); Smith-Doyle and confidence bounds on {w.size} frequencies")


def _informed_band(data):
    """The band [rad/s] where the filtered record carries information: from the higher of its lowest resolved
    frequency ``2 pi / T`` and the GF prefilter's corner, to the Nyquist frequency ``pi / dt``."""
    T = data.n_samples * data.dt
    return max(2 * np.pi / T, GF_CORNER), np.pi / data.dt


def _fill_low(w, b, w_lo=None):
    """Fill NaN (no information) inside the informed band by log-log interpolation and below its first informed
    frequency with the largest informed value there; below *w_lo* (the informed band's lower edge) the bound
    then grows as ``b(w_lo) w_lo / w`` up to ``L_LOW_CEILING``: a bound must not stay flat where the data say
    nothing."""
    b = np.array(b, dtype=float)
    ok = np.isfinite(b)
    if not ok.any():
        raise ValueError("the frequency-dependent bound has no information at any frequency")
    first = np.flatnonzero(ok)[0]
    b[:first] = np.nanmax(b[first:first + 5])
    ok = np.isfinite(b)
    b[~ok] = np.exp(np.interp(np.log(w[~ok]), np.log(w[ok]), np.log(np.maximum(b[ok], 1e-12))))
    if w_lo is not None:
        at = float(np.exp(np.interp(np.log(w_lo), np.log(w), np.log(np.maximum(b, 1e-12)))))
        low = w < w_lo
        b[low] = np.maximum(b[low], np.minimum(L_LOW_CEILING, at * w_lo / w[low]))
    return b


def _envelope(w, b, half_width=0.15):
    """A smooth upper envelope: the running maximum over +-*half_width* decades, averaged in log over the same
    window, and never below *b* itself.  A rational weight of low order cannot follow (and need not follow) the
    bin-to-bin scatter of a data bound, nor the steps of a running maximum, but it must cover every sample."""
    lw = np.log10(w)
    stair = np.array([np.max(b[np.abs(lw - x) <= half_width]) for x in lw])
    smooth = np.exp([np.mean(np.log(np.maximum(stair[np.abs(lw - x) <= half_width], 1e-300))) for x in lw])
    return np.maximum(smooth, b)


def stage_weight(ctx):
    import sysid

    combine = _need(sysid, "combine_uncertainty", "sysid/_weights.py")
    fit_weight = _need(sysid, "fit_weight", "sysid/_weights.py")
    w = ctx["omega_w"]
    # the invalidation part: the data bound, and inside the informed band never below gamma_min |W_m|, the level
    # the time-domain invalidation certifies consistent with the record (levels below gamma_lower |W_m| are
    # invalidated); outside the band the record, hence the invalidation, says nothing
    lo, hi = ctx["informed_band"]
    certified = np.where((w >= lo) & (w <= hi), ctx["gamma_min"] * _mag(ctx["shape"], w), 0.0)
    l_m = np.maximum(ctx["l_est"], certified)
    ctx["l_m_certified"] = certified
    ctx["l_m_raised_by_invalidation"] = int(np.sum(certified > ctx["l_est"]))
    l_theta = sysid.delay_bound(w, sysid.paper.DELAY_MAX)
    l_delta = combine(l_m, l_theta, rule="sum")
    fit = w <= W_FIT_MAX
    wf = fit_weight(w[fit], l_delta[fit], order=WEIGHT_ORDER)
    W = wf.weight
    ctx["l_m"], ctx["l_theta"], ctx["l_delta"] = l_m, l_theta, l_delta
    ctx["weight"] = W
    ctx["weight_fit"] = wf
    at = {f"{x:g}": float(_mag(W, np.array([x]))[0]) for x in WEIGHT_AT}
    ctx["weight_at"] = at
    ctx["weight_overbound"] = float(wf.overbound)
    return ("|l_Delta| = " + ", ".join(f"{v:.3g} at {k} rad/s" for k, v in at.items())
            + f" (order-{wf.order} fit, over-bound {wf.overbound:.0%}; informed band "
            f"{_f(ctx['informed_band'][0])}..{_f(ctx['informed_band'][1])} rad/s)")


def stage_qparam(ctx):
    import design

    qparam = _need(design, "qparam_design", "design/")
    kw = {}
    if ctx["quick"]:       # coarser step-response grid and dense robust-stability grid (Table 1 otherwise)
        kw = dict(time_grid=np.linspace(0, 30000.0, 601), dense_omega=np.logspace(-6, 1, 500),
                  basis=dict(nb=10), freq_grid=np.logspace(-4, -1, 30))
    # the paper's Table 1 grids and basis, explicitly (the package's defaults follow the plant's time scales)
    res = qparam(ctx["G"], weight=ctx["weight"], scaling=(ctx["L"], ctx["R"]), preset=design.PAPER_TABLE1, **kw)
    ctx["k0"] = res
    return (f"K0 order {res.order} (minimal {res.order_minimal}), ISE {res.ise:.4g}, continuous peak |u_s| "
            f"{res.u_peak_continuous:.7g}, rs_index {res.rs_index:.3g} on [0, inf), max Re pole "
            f"{res.max_real_pole:.3g} rad/s (integral action, decay rate {res.decay_rate:g} rad/s)")


def stage_pi(ctx):
    import design
    import sysid

    reduce_pi = _need(design, "reduce_pi", "design/")
    kw = {}
    if ctx["quick"]:
        kw = dict(check_time_grid=np.linspace(0, 30000.0, 3001), dense_omega=np.logspace(-6, 1, 500),
                  max_refine_iterations=30)
    res = reduce_pi(ctx["G"], ctx["k0"], weight=ctx["weight"], scaling=(ctx["L"], ctx["R"]),
                    reference=sysid.paper.pi_controller(), preset=design.PAPER_TABLE1, **kw)
    ctx["pi_result"] = res
    ctx["K_pi"] = res.controller
    ctx["Ks_pi"] = _sandwich(res.controller, np.linalg.inv(ctx["R"]), np.linalg.inv(ctx["L"]))
    ctx["kp"], ctx["ki"] = np.asarray(res.kp), np.asarray(res.ki)
    a = np.asarray(res.a)
    return (f"PI ({res.method}: {res.stage}) kp = [{', '.join(f'{v:.4g}' for v in ctx['kp'].ravel())}], a = "
            f"[{', '.join(f'{v:.3g}' for v in a.ravel())}] rad/s; Enns index {float(res.enns_index):.3g}")


def stage_check(ctx):
    import design
    import sysid

    pi = ctx["pi_result"]
    ctx["check_k0"], ctx["check_pi"], ctx["check_paper"] = pi.check_K0, pi.check, pi.reference_check
    t = np.linspace(0, 30000.0, 3001 if ctx["quick"] else 30001)
    ctx["check_paper_eq19"] = design.check(sysid.paper.plant(), sysid.paper.pi_controller(), ctx["weight"],
                                           scaling=(ctx["L"], ctx["R"]), time_grid=t,
                                           preset=design.PAPER_TABLE1, name="paper PI on eq. (19)")
    c, k0 = ctx["check_pi"], ctx["check_k0"]
    return (f"PI on identified model: stable {c.stable}, ISE {c.ise:.4g} ({c.ise / k0.ise:.2f} x K0 {k0.ise:.4g}), "
            f"peak |u_s| {c.u_peak:.3g}, rs_index {c.rs_index:.3g}; paper PI: ISE {ctx['check_paper'].ise:.4g}, "
            f"rs_index {ctx['check_paper'].rs_index:.3g}")


def stage_closed_loop(ctx):
    import sysid

    gen = _generator()
    ctx["cl_pi"] = gen.simulate_closed_loop(ctx["K_pi"])
    ctx["cl_paper"] = gen.simulate_closed_loop(sysid.paper.pi_controller())
    c = ctx["cl_pi"]
    return (f"PI on the surrogate: stable {c.stable}, peak |u_s| {c.u_s_peak_setpoint:.3g} (setpoint phase), "
            f"{c.u_s_peak:.3g} (whole run); paper PI: stable {ctx['cl_paper'].stable}, "
            f"{ctx['cl_paper'].u_s_peak_setpoint:.3g}")


# ------------------------------------------------------------------------------------------------ outputs
def _fig_identification(ctx, path):
    import control
    import matplotlib.pyplot as plt

    from sysid._lti import simulate

    data = ctx["data_shifted"]
    d = ctx["data"]
    Gd = control.sample_system(control.ss(ctx["G"]), data.dt, method="zoh")
    u0 = data.u.mean(axis=0)
    ysim = simulate(Gd, data.u - u0) + data.y.mean(axis=0)
    fig, axs = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for i in range(2):
        ax = axs[0, i]
        ax.plot(data.time, data.y[:, i], lw=0.8, label="data")
        ax.plot(data.time, ysim[:, i], lw=1.0, label="sim (reduced model)")
        ax.set_ylabel(f"{OUTPUTS[i]} [{d.output_units[i]}]")
        ax.legend(fontsize=8)
        axs[1, i].plot(d.time, d.u[:, i], lw=0.8, drawstyle="steps-post")
        axs[1, i].set_ylabel(f"{INPUTS[i]} [{d.input_units[i]}]")
        axs[1, i].set_xlabel("time [s]")
    fig.suptitle("Identification data and simulated reduced model (cf. paper Fig. 4)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_uncertainty(ctx, path):
    import matplotlib.pyplot as plt

    w = ctx["omega_w"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    lo, hi = ctx["informed_band"]
    ax.axvspan(w[0], lo, color="0.9", lw=0, label="outside the informed band (l_m: stated growth, not data)")
    if hi < w[-1]:
        ax.axvspan(hi, w[-1], color="0.9", lw=0)
    ax.loglog(w, ctx["l_m"], label="data bound l_m (Smith-Doyle, confidence, Poolla)")
    ax.loglog(w, np.maximum(ctx["l_m_certified"], 1e-12), "g-.", lw=1,
              label=f"gamma_min |W_m| (consistent level, gamma_min = {ctx['gamma_min']:.3g})")
    ax.loglog(w, ctx["l_theta"], label="delay bound 2 sin(w 170 s / 2)")
    ax.loglog(w, ctx["l_delta"], "k", lw=2, label="l_Delta = l_m + l_theta")
    ax.loglog(w, _mag(ctx["weight"], w), "r--",
              label=f"fitted weight (order {ctx['weight_fit'].order}, over-bound {ctx['weight_overbound']:.0%})")
    import sysid

    e = _rel_error_output_mult(_scaled(sysid.paper.plant(), ctx["L"], ctx["R"]), ctx["Gs"], w)
    ax.loglog(w, e, ":", label="sigma((G19 - G) G^-1): eq. (19) vs identified")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("relative (multiplicative) magnitude [-]")
    ax.set_ylim(1e-3, 10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Output-multiplicative uncertainty (cf. paper Fig. 5)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_order(ctx, path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    res = ctx["order_result"]
    res.plot(ax=ax)
    used, best = ctx["model_order"], ctx["order_foe"]
    # the plot marks the order the criterion returns (FOE's best); the order used here may differ (the validation
    # run decides), so that mark is named for what it is and the order used gets its own
    for ln in ax.get_lines():
        if str(ln.get_label()).startswith(("best (", "order used (")):
            ln.set_label(f"FOE best: {best}")
    if used == best:
        ax.axvline(used, color="k", lw=1.5, alpha=0.6, label=f"order used: {used} (= FOE best)")
    else:
        ax.axvline(used, color="k", lw=1.5, alpha=0.6, label=f"order used: {used} (validation run)")
    ax.legend(fontsize=8)
    ax.set_xticks(list(res.table["order"]))
    ax.set_xlabel("GOBF order (basis poles per input) [-]")
    ax.set_ylabel("normalised loss / criterion [-]")
    ax.set_title(f"Order scan: FOE best {best}, order used {used}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_steps(ctx, path):
    import matplotlib.pyplot as plt

    from design._check import plot_steps

    pi_label = f"PI ({ctx['pi_result'].method} in this run)"
    curves = [(c.t, c.y, c.u, name) for c, name in ((ctx["check_k0"], "K0"), (ctx["check_pi"], pi_label),
                                                     (ctx["check_paper"], "paper PI (eq. 22)"))]
    axs = plot_steps(curves, units="-")
    fig = np.asarray(axs).flat[0].figure
    fig.set_size_inches(11, 10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.suptitle("Closed-loop unit set-point steps on the identified model, scaled (cf. paper Fig. 7)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_bode(ctx, path):
    import matplotlib.pyplot as plt

    w = np.logspace(-6, -1, 150)
    K0 = _freq(ctx["k0"].controller, w)
    Kp = _freq(ctx["K_pi"], w)
    d = ctx["data"]
    fig, axs = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for i in range(2):
        for j in range(2):
            ax = axs[i, j]
            ax.loglog(w, np.abs(K0[:, i, j]), label=f"K0 (Q design, order {int(ctx['k0'].order)})")
            ax.loglog(w, np.abs(Kp[:, i, j]), "--", label=("PI (tuned in closed loop)"
                                                            if ctx["pi_result"].method == "tuned"
                                                            else "PI (reduced from K0)"))
            # K_ij maps the error of output j to input i
            ax.set_title(f"K{i + 1}{j + 1}: e_{OUTPUTS[j]} -> {INPUTS[i]} (unscaled)", fontsize=9)
            num = "1" if d.input_units[i] in ("-", "") else f"({d.input_units[i]})"
            ax.set_ylabel(f"|K{i + 1}{j + 1}| [{num}/({d.output_units[j]})]")
            ax.grid(True, which="both", alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    for ax in axs[1]:
        ax.set_xlabel("frequency [rad/s]")
    fig.suptitle("PI versus K0, magnitude")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_closed_loop(ctx, path):
    import matplotlib.pyplot as plt

    gen = _generator()
    d = ctx["data"]
    fig, axs = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    for res, lab in ((ctx["cl_pi"], f"PI ({ctx['pi_result'].method} in this run)"),
                     (ctx["cl_paper"], "paper PI (eq. 22)")):
        for i in range(2):
            axs[i].plot(res.t, res.y[:, i], lw=0.8, label=lab)
        for j in range(2):
            axs[2 + j].plot(res.t, res.u[:, j], lw=0.8, label=lab, drawstyle="steps-post")
    res = ctx["cl_pi"]
    for i in range(2):
        axs[i].plot(res.t, res.r[:, i], "k--", lw=0.8, label="setpoint")
        axs[i].set_ylabel(f"{OUTPUTS[i]} [{d.output_units[i]}]")
    for j in range(2):
        lo, hi = gen.U0[j] - 2 * gen.AMPLITUDE[j], gen.U0[j] + 2 * gen.AMPLITUDE[j]
        axs[2 + j].axhline(lo, color="r", lw=0.5, label="actuator bound |u_s| = 2")
        axs[2 + j].axhline(hi, color="r", lw=0.5)
        axs[2 + j].set_ylabel(f"{INPUTS[j]} [{d.input_units[j]}]")
    axs[4].plot(res.t, res.q, lw=0.8)
    axs[4].set_ylabel("heat flow [kW]")
    axs[4].set_xlabel("time [s]")
    axs[0].legend(fontsize=8)
    axs[2].legend(fontsize=8)
    fig.suptitle("Surrogate column: setpoint change and heat-flow disturbance (cf. paper Fig. 9)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


FIGURES = [("fig4_identification.png", _fig_identification), ("order_scan.png", _fig_order),
           ("fig5_uncertainty.png", _fig_uncertainty), ("fig7_steps.png", _fig_steps),
           ("pi_vs_k0_bode.png", _fig_bode), ("fig9_closed_loop.png", _fig_closed_loop)]


def _report_dict(ctx):
    import sysid

    w = ctx["omega_w"]
    e = _rel_error_output_mult(_scaled(sysid.paper.plant(), ctx["L"], ctx["R"]), ctx["Gs"], w)
    within = e <= _mag(ctx["weight"], w)
    band = _band(within, w)
    asked = (w >= 1e-4) & (w <= 1e-2)
    lw = _mag(ctx["weight"], w)
    outside = [float(x) for x in w[asked & ~within]]
    ck0, cpi, cpp = ctx["check_k0"], ctx["check_pi"], ctx["check_paper"]
    kp_paper, ki_paper = _pi_gains(sysid.paper.pi_controller())
    rep = {
        "data": {"identification": str(ctx["args"].data), "validation": str(ctx["args"].validation),
                 "n_samples": ctx["data"].n_samples, "dt": ctx["data"].dt,
                 "delays_estimated_samples": ctx["delays_estimated"], "delay_compensated_s":
                     ctx["delay_samples"] * ctx["data"].dt},
        "model": {"order": ctx["model_order"], "order_foe": ctx["order_foe"],
                  "order_validation": ctx["order_validation"], "order_rule": ctx["order_rule"],
                  "order_meaning": "GOBF basis poles per input channel", "relH2_vs_eq19": ctx["relH2_scaled"],
                  "relH2_vs_eq19_physical": ctx["relH2_physical"], "relH2_gobf_vs_eq19": ctx["relH2_gobf_scaled"],
                  "relH2_band_rad_s": [RELH2_BAND[0], RELH2_BAND[1]], "relH2_units": "scaled (eq. 18)",
                  "validation_fit_percent": ctx.get("val_fit"),
                  "eq19_within_l_delta_band_rad_s": band,
                  "eq19_within_l_delta_on_1e-4_1e-2": bool(np.all(within[asked])),
                  "eq19_outside_l_delta_rad_s": outside,
                  "eq19_error_over_l_delta_max": float(np.max(e[asked] / lw[asked])),
                  "record_length_s": float(ctx["data"].n_samples * ctx["data"].dt)},
        "uncertainty": {"gamma_min": ctx["gamma_min"], "gamma_lower": ctx["gamma_lower"],
                        "weight_at": ctx["weight_at"], "delay_max_s": sysid.paper.DELAY_MAX, "rule": "sum",
                        "invalidation": {"structure": "output-multiplicative",
                                         "weight_shape": f"W_m: order-{SHAPE_ORDER} fit of the data bound",
                                         "shape_overbound": ctx["shape_overbound"],
                                         "n_samples": ctx["inv_samples"], "dt": ctx["inv_dt"],
                                         "noise_bound": ctx["inv_alpha"],
                                         "noise_bound_estimated": ctx["inv_alpha_estimated"],
                                         "residual_norm": ctx["inv_residual_norm"],
                                         "failed_attempts": ctx["inv_failures"]},
                        "l_m": "max(data bound, gamma_min |W_m|); data bound = smooth upper envelope (running "
                               "maximum over +-0.15 decade, averaged in log, never below a sample) of max(Smith-Doyle "
                               "bound on the record, GOBF 95 % confidence bound), grown as 1/omega below the informed "
                               f"band up to {L_LOW_CEILING:g}, capped at {L_CEILING:g}",
                        "informed_band_rad_s": [float(x) for x in ctx["informed_band"]],
                        "informed_band_meaning": "from max(2 pi / record length, GF corner) to the Nyquist frequency; "
                                                 "outside it l_m is not a data-based bound but a stated growth rule",
                        "l_m_raised_by_invalidation": ctx["l_m_raised_by_invalidation"],
                        "weight_order": int(ctx["weight_fit"].order), "weight_overbound": ctx["weight_overbound"],
                        "weight_overbound_meaning": "max over the fit band's samples of |W(jw)| / l_Delta(w) - 1 "
                                                    "(|W| >= l_Delta at every sample)",
                        "weight_fit_band_rad_s": [float(ctx["omega_w"][0]), W_FIT_MAX],
                        "weight_zpk": {"zeros": np.roots(np.squeeze(ctx["weight"].num[0][0])).tolist(),
                                       "poles": np.roots(np.squeeze(ctx["weight"].den[0][0])).tolist(),
                                       "gain_at_0": float(_mag(ctx["weight"], np.array([1e-12]))[0])}},
        "k0": {"order": int(ctx["k0"].order), "ise": float(ck0.ise), "u_peak": float(ck0.u_peak),
               "rs_index": float(ck0.rs_index), "stable": bool(ck0.stable),
               "design_ise": float(ctx["k0"].ise), "max_real_pole": float(ck0.spectral_abscissa),
               "decay_rate": float(ctx["k0"].decay_rate), "integral_action": bool(ctx["k0"].integral_action),
               "u_peak_continuous": float(ck0.u_peak), "t_horizon": ck0.t_horizon, "e_horizon": ck0.e_horizon,
               "ise_horizon": ck0.ise_horizon, "rs_dc": ck0.rs_dc, "status": str(ctx["k0"].status)},
        "pi": {"kp": ctx["kp"].tolist(), "ki": ctx["ki"].tolist(), "a": (ctx["ki"] / ctx["kp"]).tolist(),
               "ise": float(cpi.ise), "u_peak": float(cpi.u_peak), "rs_index": float(cpi.rs_index),
               "omega_rs": float(cpi.omega_rs), "l_delta_at_omega_rs": float(_mag(ctx["weight"],
                                                                                 np.array([cpi.omega_rs]))[0]),
               "enns_index": float(ctx["pi_result"].enns_index), "stage": str(ctx["pi_result"].stage),
               "method": str(ctx["pi_result"].method), "max_real_pole": float(cpi.spectral_abscissa),
               "e_horizon": cpi.e_horizon,
               "stable": bool(cpi.stable),
               "ise_ratio_to_k0": float(cpi.ise / ck0.ise),
               "stable_on_surrogate": bool(ctx["cl_pi"].stable), "surrogate": ctx["cl_pi"].to_dict()},
        "paper_pi": {"kp": kp_paper.tolist(), "ki": ki_paper.tolist(), "ise": float(cpp.ise),
                     "u_peak": float(cpp.u_peak), "rs_index": float(cpp.rs_index), "stable": bool(cpp.stable),
                     "on_eq19": ctx["check_paper_eq19"].as_dict(),
                     "stable_on_surrogate": bool(ctx["cl_paper"].stable), "surrogate": ctx["cl_paper"].to_dict()},
        "units": "ISE, u_peak and rs_index on the scaled loop Gs = L G R, Ks = R^-1 K L^-1 (docs/method.md §1, "
                 "convention B); kp, ki unscaled (eq. 22 layout kp (s + a)/s, ki = kp a); times in seconds",
        "quick": bool(ctx["quick"]),
        "timings": ctx["timings"],
    }
    rep["targets"] = _targets(rep)
    return rep


#: the GF prefilter's corner [rad/s] (section 4.3): below it the filtered record carries little information
GF_CORNER = 3.162e-4
#: relH2 (scaled, 1e-4..1e-2 rad/s) below which the identified model counts as agreeing with eq. (19)
RELH2_AGREES = 0.3
#: ISE of the PI relative to K0 below which its nominal performance counts as "similar" (the paper's Fig. 7)
ISE_RATIO_AGREES = 1.5


def _f(x):
    """A frequency [rad/s] for the report: two significant digits, ``2.5e-4`` rather than ``0.00025``."""
    x = float(x)
    if x == 0 or 1e-2 <= abs(x) < 1e3:
        return f"{x:.2g}"
    m, e = f"{x:.1e}".split("e")
    return f"{float(m):g}e{int(e)}"


def _ranges(freqs):
    """``"a..b rad/s"`` text of a sorted list of grid frequencies (consecutive runs are not resolved: one range)."""
    return f"{_f(freqs[0])}..{_f(freqs[-1])} rad/s" if len(freqs) > 1 else f"{_f(freqs[0])} rad/s"


def _eq19_reason(rep):
    """Why the eq. (19) row is met, and which part of the band rests on data."""
    lo, hi = rep["uncertainty"]["informed_band_rad_s"]
    return (f"met; the record informs {_f(lo)}..{_f(hi)} rad/s (2 pi / {rep['model']['record_length_s']:g} s and the "
            f"GF corner {_f(GF_CORNER)} rad/s below, Nyquist above); below {_f(lo)} rad/s l_Delta covers eq. (19) "
            f"through the stated growth rule (b(w_lo) w_lo / w up to {L_LOW_CEILING:g}), not through data")


def _targets(rep):
    """The checks of this run against the paper: what the paper reports or requires, what this run gives, whether
    they agree, and for a disagreement one sentence saying why.

    Each entry has ``check`` (what is checked), ``paper``, ``this_run`` (text), ``value`` (the number or flag),
    ``met`` (True, False or None) and ``why`` (None unless ``met`` is False).  ``run_time_s`` is not a check
    against the paper (``paper`` is None); the report lists it with the timings.
    """
    m, pi, k0 = rep["model"], rep["pi"], rep["k0"]
    out = {}

    rel = m["relH2_vs_eq19"]
    ok = bool(rel < RELH2_AGREES)
    out["model_close_to_eq19"] = {
        "check": f"identified model against eq. (19): relH2 over 1e-4..1e-2 rad/s, scaled (agrees below "
                 f"{RELH2_AGREES:g})",
        "paper": "eq. (19)", "this_run": f"relH2 = {rel:.3g}", "value": rel, "met": ok,
        "why": None if ok else (f"the reduced model differs from eq. (19) by {rel:.0%} (relH2) in the crossover "
                                f"band, and the GOBF model before reduction by {m['relH2_gobf_vs_eq19']:.0%}, so the "
                                "difference comes from the estimate, not from the reduction"
                                if m["relH2_gobf_vs_eq19"] >= RELH2_AGREES else
                                f"the reduced model differs from eq. (19) by {rel:.0%} (relH2) in the crossover "
                                f"band while the GOBF model before reduction differs by only "
                                f"{m['relH2_gobf_vs_eq19']:.0%}, so the reduction to 3rd-order elements loses it")}

    band = m["eq19_within_l_delta_band_rad_s"]
    ok = bool(m["eq19_within_l_delta_on_1e-4_1e-2"])
    why = None
    if not ok:
        outside = m["eq19_outside_l_delta_rad_s"]
        low = [x for x in outside if x < GF_CORNER]
        if low and len(low) == len(outside):
            edge = band[0] if band and band[0] > max(low) else max(low)
            why = (f"below {_f(edge)} rad/s eq. (19) departs from this run's model by more than l_Delta (up to "
                   f"{m['eq19_error_over_l_delta_max']:.2g} times it), because the {m['record_length_s']:g} s record "
                   f"(lowest resolved frequency {_f(2 * np.pi / m['record_length_s'])} rad/s) and the GF prefilter "
                   f"(corner {_f(GF_CORNER)} rad/s) carry almost no information there: l_Delta there rests on the "
                   "GOBF confidence region and on the stated growth of the data bound below the informed band")
        else:
            why = (f"on {_ranges(outside)} the relative error of eq. (19) exceeds this run's l_Delta (up to "
                   f"{m['eq19_error_over_l_delta_max']:.2g} times it), so the data bound there is smaller than "
                   "the difference between the two models")
    out["eq19_within_l_delta"] = {
        "check": "eq. (19) inside this run's model with its uncertainty l_Delta, on 1e-4..1e-2 rad/s",
        "paper": "eq. (19) with l_Delta of Fig. 5",
        "this_run": (f"inside on {_f(band[0])}..{_f(band[1])} rad/s" if band else "inside nowhere"),
        "value": band, "band_asked_rad_s": [1e-4, 1e-2], "met": ok, "why": why,
        "reason": why if not ok else _eq19_reason(rep)}

    ok = bool(pi["stable_on_surrogate"])
    out["pi_stabilises_surrogate"] = {
        "check": "the PI stabilises the column in the setpoint-change and heat-flow scenario (section 4.5)",
        "paper": "stable at the pilot plant (Fig. 9)",
        "this_run": "stable on the surrogate column" if ok else "not stable on the surrogate column",
        "value": ok, "met": ok,
        "why": None if ok else (
            "the simulated loop diverges although the PI is robustly stable for this run's l_Delta, so the "
            "surrogate's delay variation and nonlinearity lie outside that uncertainty set"
            if pi["rs_index"] < 1 else
            f"the PI is not robustly stable for this run's l_Delta (max sigma(T) abs(l_Delta) = {pi['rs_index']:.3g}), "
            "so nothing guarantees stability on a plant that differs from the identified model")}

    u_cl, u_model = pi["surrogate"]["u_s_peak_setpoint"], pi["u_peak"]
    ok = bool(u_cl <= 2.0 and u_model <= 2.0 + 1e-6)
    where = [w for w, v in (("the identified model", u_model), ("the surrogate", u_cl)) if v > 2.0 + 1e-6]
    out["u_s_peak_setpoint_le_2"] = {
        "check": "actuator bound: peak abs(u_s) <= 2 (eq. 21, Table 1) for the PI",
        "paper": "met (Fig. 7)",
        "this_run": f"{u_model:.3g} (unit steps, identified model), {u_cl:.3g} (surrogate, setpoint phase)",
        "value": u_cl, "value_model": u_model, "met": ok,
        "why": None if ok else (
            "the PI's scaled inputs exceed 2 on the surrogate only, because the bound is enforced for unit "
            "set-point steps on the identified model, and the surrogate adds a heat-flow disturbance, a varying "
            "delay and a nonlinearity" if where == ["the surrogate"] else
            f"the PI ({pi['method']}, stage '{pi['stage']}') does not keep the scaled inputs of the "
            f"identified model's unit steps within 2, so it violates the actuator bound on {' and '.join(where)}")}

    ok = bool(pi["rs_index"] < 1.0)
    out["rs_index_lt_1"] = {
        "check": "robust stability of the PI: max over w of sigma(T) abs(l_Delta) < 1 (eq. 20), with this run's "
                 "l_Delta",
        "paper": "met (Fig. 8)", "this_run": f"{pi['rs_index']:.3g}", "value": pi["rs_index"], "met": ok,
        "why": None if ok else (f"at {_f(pi['omega_rs'])} rad/s this run's abs(l_Delta) is "
                                f"{pi['l_delta_at_omega_rs']:.3g} and the PI's sigma(T) exceeds its inverse, so "
                                "the PI is not certified for the uncertainty the data show")}

    r = pi["ise_ratio_to_k0"]
    ok = bool(r <= ISE_RATIO_AGREES)
    out["ise_within_1.5_k0"] = {
        "check": f"nominal performance of the PI similar to K0's: ISE <= {ISE_RATIO_AGREES:g} ISE(K0)",
        "paper": "similar (Fig. 7)", "this_run": f"ISE = {r:.3g} ISE(K0)", "value": r, "met": ok,
        "why": None if ok else (f"under the actuator and robustness constraints a PI (8 parameters, Enns index "
                                f"{pi['enns_index']:.3g}) follows the order-{k0['order']} K0 only this closely")}

    out["k0_steady_state"] = _k0_target(k0)
    for key in DESIGN_TARGETS:
        if key in out:
            out[key]["reason"] = out[key].get("why")

    total = rep["timings"].get("total")
    limit = 30.0 if rep["quick"] else 180.0
    out["run_time_s"] = {"check": "total run time [s]", "paper": None, "this_run": None if total is None else
                         f"{total:.1f} s", "value": total, "limit": limit,
                         "met": None if total is None else bool(total <= limit), "why": None}
    return out


#: the rows of the targets table that concern the design (K0 and the PI)
DESIGN_TARGETS = ("k0_steady_state", "pi_stabilises_surrogate", "u_s_peak_setpoint_le_2", "rs_index_lt_1",
                  "ise_within_1.5_k0")


def _k0_target(k0):
    """K0's steady state and actuator bound: every closed-loop pole at or left of the decay rate, the set-point error
    settled at the horizon of the slowest mode, the continuous-time peak of the scaled inputs within 2."""
    tol = 1e-9 * max(k0["decay_rate"], 1e-300)
    checks = {"max_real_pole": k0["max_real_pole"] <= -k0["decay_rate"] + tol,
              "e_horizon": k0["e_horizon"] is not None and k0["e_horizon"] <= 1e-3,
              "u_peak": k0["u_peak_continuous"] <= 2.0 + 1e-6, "integral_action": k0["integral_action"]}
    ok = bool(all(checks.values()))
    failed = [k for k, v in checks.items() if not v]
    return {"check": "K0: integral action, every closed-loop pole <= -decay rate, |e| <= 1e-3 at the horizon of the "
                     "slowest mode, continuous-time peak abs(u_s) <= 2",
            "paper": "set-point tracking with abs(u_s) <= 2 (Table 1)",
            "this_run": (f"max Re pole {k0['max_real_pole']:.3g} rad/s (decay rate {k0['decay_rate']:.3g}), |e| = "
                         f"{k0['e_horizon']:.2g} at {k0['t_horizon']:.3g} s, peak abs(u_s) = "
                         f"{k0['u_peak_continuous']:.7g}"),
            "value": k0["max_real_pole"], "met": ok,
            "why": None if ok else f"not met: {', '.join(failed)} (figures in report.json k0)",
            "reason": None if ok else f"not met: {', '.join(failed)} (figures in report.json k0)"}


def _report_md(rep):
    m, u, k0, pi, pp = rep["model"], rep["uncertainty"], rep["k0"], rep["pi"], rep["paper_pi"]
    band = m["eq19_within_l_delta_band_rad_s"]
    tg = rep["targets"]
    checks = {k: v for k, v in tg.items() if v.get("paper") is not None}

    def agrees(v):
        if v["met"] is None:
            return "-"
        return "yes" if v["met"] else f"no: {v['why']}."

    def shown(path):
        path = Path(path)
        try:
            return str(path.resolve().relative_to(ROOT))
        except ValueError:
            return str(path)

    run = rep["timings"].get("total")
    rt = tg.get("run_time_s", {})
    lines = [
        "# Column reproduction report",
        "",
        "All times in this report and its figures are in seconds (s), frequencies in rad/s." +
        (" Quick run: reduced grids and order scan (for the test suite)." if rep["quick"] else ""),
        "",
        "Checks of this run against the paper: each row states what the paper reports or requires, what this run "
        "gives, and whether the two agree; every disagreement says why.",
        "",
        "| Check | paper | this run | agrees? |", "|---|---|---|---|",
    ] + ["| " + " | ".join(str(c).replace("|", "\\|") for c in (v["check"], v["paper"], v["this_run"], agrees(v)))
         + " |" for v in checks.values()] + [
        "",
        f"Data: `{shown(rep['data']['identification'])}` ({rep['data']['n_samples']} samples, "
        f"dt = {rep['data']['dt']:g} s); validation `{shown(rep['data']['validation'])}`. Estimated delays "
        f"{rep['data']['delays_estimated_samples']} samples (of {rep['data']['dt']:g} s), compensated "
        f"{rep['data']['delay_compensated_s']:g} s.",
        "",
        "## Model",
        "",
        "![identification](fig4_identification.png)",
        "",
        "| quantity | value |", "|---|---|",
        f"| GOBF order used (basis poles per input) | {m['order']} |",
        f"| order picked by FOE / by the validation run | {m['order_foe']} / {m['order_validation']} |",
        f"| validation fit (filtered, scaled data) | "
        f"{', '.join('%.1f %%' % v for v in m['validation_fit_percent'])} |",
        f"| relH2 vs eq. (19), 1e-4..1e-2 rad/s, scaled | {m['relH2_vs_eq19']:.4f} |",
        f"| same, physical units | {m['relH2_vs_eq19_physical']:.4f} |",
        f"| relH2 of the GOBF model vs eq. (19) | {m['relH2_gobf_vs_eq19']:.4f} |",
        f"| eq. (19) inside the model's l_Delta | "
        f"{f'{_f(band[0])}..{_f(band[1])} rad/s' if band else 'nowhere'} |",
        "",
        f"Order choice: {m['order_rule']}.",
        "",
        "![order scan](order_scan.png)",
        "",
        "## Uncertainty",
        "",
        "![uncertainty](fig5_uncertainty.png)",
        "",
        "| quantity | value |", "|---|---|",
        f"| gamma_min for the shape W_m (Poolla invalidation, certified bracket) | "
        f"[{u['gamma_lower']:.4g}, {u['gamma_min']:.4g}] |",
        f"| invalidation record | {u['invalidation']['n_samples']} samples at {u['invalidation']['dt']:g} s |",
        f"| noise bound used / estimated (differences of the residual) | "
        f"{u['invalidation']['noise_bound']:.3g} / {u['invalidation']['noise_bound_estimated']:.3g} |",
        f"| fitted weight: order, over-bound | {u['weight_order']}, {u['weight_overbound']:.0%} |",
    ] + [f"| abs(l_Delta) at {k} rad/s | {v:.4g} |" for k, v in u["weight_at"].items()] + [
        "",
        f"l_m: {u['l_m']}; l_Delta = l_m + 2 sin(w 170 s / 2) (superposition, docs/method.md §11).",
    ] + ([f"Invalidation attempts without certificate: {'; '.join(u['invalidation']['failed_attempts'])}."]
         if u["invalidation"]["failed_attempts"] else []) + [
        "",
        "## Controllers (scaled loop on the identified model)",
        "",
        "![steps](fig7_steps.png)",
        "",
        "| | K0 | PI (this run) | paper PI (eq. 22) |",
        "|---|---|---|---|",
        f"| order | {k0['order']} | 2 | 2 |",
        f"| stable | {k0['stable']} | {pi['stable']} | {pp['stable']} |",
        f"| ISE | {k0['ise']:.4g} | {pi['ise']:.4g} | {pp['ise']:.4g} |",
        f"| peak abs(u_s) | {k0['u_peak']:.3g} | {pi['u_peak']:.3g} | {pp['u_peak']:.3g} |",
        f"| rs_index | {k0['rs_index']:.3g} | {pi['rs_index']:.3g} | {pp['rs_index']:.3g} |",
        f"| Enns index | | {pi['enns_index']:.3g} | |",
        f"| ISE / ISE(K0) | 1 | {pi['ise_ratio_to_k0']:.3g} | {pp['ise'] / k0['ise']:.3g} |",
        f"| stable on the surrogate | | {pi['stable_on_surrogate']} | {pp['stable_on_surrogate']} |",
        f"| peak abs(u_s), surrogate setpoint phase | | {pi['surrogate']['u_s_peak_setpoint']:.3g} | "
        f"{pp['surrogate']['u_s_peak_setpoint']:.3g} |",
        "",
        "PI gains, unscaled (`K_ij = kp_ij + ki_ij / s`):",
        "",
        "| | kp (this run) | ki (this run) | kp (eq. 22) | ki (eq. 22) |",
        "|---|---|---|---|---|",
    ] + [f"| K{i + 1}{j + 1} | {pi['kp'][i][j]:.4g} | {pi['ki'][i][j]:.4g} | {pp['kp'][i][j]:.4g} | "
         f"{pp['ki'][i][j]:.4g} |" for i in range(2) for j in range(2)] + [
        "",
        "![PI vs K0](pi_vs_k0_bode.png)",
        "",
        "## Closed loop on the surrogate column (setpoint change, heat-flow step)",
        "",
        "![closed loop](fig9_closed_loop.png)",
        "",
        f"Units: {rep['units']}.",
        "",
        "## Timings",
        "",
    ] + ([f"Total run time {run:.1f} s ({'within' if rt.get('met') else 'over'} the {rt.get('limit', 0):g} s "
          f"budget of a {'quick' if rep['quick'] else 'full'} run).", ""] if run is not None else []) + [
        "| stage | time [s] |", "|---|---|",
    ] + [f"| {k} | {v:.2f} |" for k, v in rep["timings"].items()]
    return "\n".join(lines) + "\n"


def stage_report(ctx):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: F401

    tmp = ctx["tmp"]
    for fname, fn in FIGURES:
        fn(ctx, tmp / fname)
    rep = _report_dict(ctx)
    ctx["report"] = rep
    from sysid import jsonable, save_model, save_weight

    save_model(tmp / "model_gobf.json", ctx["gobf_result"])
    save_model(tmp / "model_reduced.json", ctx["G"], input_units=ctx["data"].input_units,
               output_units=ctx["data"].output_units, name="reduced (eq. 19 form), physical units")
    save_weight(tmp / "l_delta.json", ctx["weight"], omega=ctx["omega_w"])
    (tmp / "report.json").write_text(json.dumps(jsonable(rep), indent=1) + "\n", encoding="utf-8")
    (tmp / "report.md").write_text(_report_md(rep), encoding="utf-8")
    return f"{len(FIGURES)} figures, report.md, report.json, model_gobf.json, model_reduced.json, l_delta.json"


STAGES = [("load", stage_load), ("preprocess", stage_preprocess), ("estimate", stage_estimate),
          ("reduce", stage_reduce), ("invalidate", stage_invalidate), ("weight", stage_weight),
          ("qparam", stage_qparam), ("pi", stage_pi), ("check", stage_check), ("closed_loop", stage_closed_loop),
          ("report", stage_report)]


def run(args, *, out=print):
    """Run all stages into a temporary directory and rename it onto ``args.out``; returns the report dict."""
    dest = Path(args.out)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.partial.", dir=dest.parent))
    ctx = {"args": args, "quick": bool(args.quick), "tmp": tmp, "timings": {}, "warnings": {}}
    t_all = time.perf_counter()
    try:
        for k, (name, fn) in enumerate(STAGES, 1):
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    msg = fn(ctx)
            except Exception as exc:  # noqa: BLE001 - reported with the stage's name
                raise StageError(name, exc) from exc
            ctx["timings"][name] = time.perf_counter() - t0
            out(f"[{k:2d}/{len(STAGES)}] {name:<11s} {ctx['timings'][name]:6.1f} s  {msg}")
            if caught:   # one line per stage, the messages are kept in report.json
                kinds = sorted({w.category.__name__ for w in caught})
                ctx["warnings"][name] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
                out(f"{'':22s}({len(caught)} warning(s): {', '.join(kinds)}; see report.json 'warnings')")
            sys.stdout.flush()
        ctx["timings"]["total"] = time.perf_counter() - t_all
        # the report carries the total: rewrite it now that it is known
        rep = ctx["report"]
        rep["timings"] = ctx["timings"]
        rep["warnings"] = ctx["warnings"]
        rep["targets"] = _targets(rep)
        from sysid import jsonable

        (tmp / "report.json").write_text(json.dumps(jsonable(rep), indent=1) + "\n", encoding="utf-8")
        (tmp / "report.md").write_text(_report_md(rep), encoding="utf-8")
        old = None
        if dest.exists():
            old = dest.parent / f".{dest.name}.old.{os.getpid()}"
            os.replace(dest, old)
        os.replace(tmp, dest)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    out(f"done in {ctx['timings']['total']:.1f} s: {dest}/report.md, report.json and {len(FIGURES)} figures")
    return ctx["report"]


def main(argv=None):
    p = argparse.ArgumentParser(description="Reproduce the paper's column study end to end, from the plant-test "
                                             "log to a validated PI controller.")
    p.add_argument("--out", default=str(ROOT / "out" / "column"), help="output directory (default out/column/)")
    p.add_argument("--quick", action="store_true", help="reduced grids and order scan (for the test suite)")
    p.add_argument("--data", default=str(DEFAULT_DATA), help="identification log (CSV)")
    p.add_argument("--validation", default=str(DEFAULT_VALIDATION), help="validation log (CSV)")
    p.add_argument("--debug", action="store_true", help="show the traceback of a failure")
    args = p.parse_args(argv)
    try:
        run(args)
    except StageError as err:
        if args.debug:
            traceback.print_exception(err.exc)
        print(f"reproduce_column: stage '{err.stage}' failed: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
