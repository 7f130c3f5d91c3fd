"""``sysid uncertainty MODEL.json DATA.csv --delay-max 170 [--noise-bound A] -o weight.json [--mat w.mat]
[--plot w.png]``: an output-multiplicative uncertainty weight ``l_Delta`` for any design tool.

Steps (the paper's section 4.4; ``docs/method.md`` §10-11):

1. the model (:func:`sysid.load_model`, in the *scaled* units it was fitted in, with its stored dead time for a
   sampled model) and the log (:func:`sysid.read_csv`; the model's signal names are the default columns),
   brought to the model's units: when the model file records the preprocessing of its estimation data, that
   chain is repeated (:func:`sysid.apply_history`: delays, operating point, eq. (18) scaling, highpass prefilter);
   otherwise the offsets and scalings of the model file are applied (``ys = L (y - y_off)``,
   ``us = R^-1 (u - u_off)``);
2. the invalidation part ``l_m(omega)`` on the record (at most ``--max-samples`` leading samples; the noise
   bound estimated from the first differences of the model's residual unless ``--noise-bound``/``--noise-rel``
   give it, :func:`sysid.estimate_noise_bound`; the model's initial state estimated when the record does not start
   at rest, ``--x0``): ``--method constant`` (default) is the certified ``gamma_min`` of
   :func:`sysid.invalidate` at every frequency; ``bands`` the band-wise invalidation and ``smith-doyle`` the
   frequency-domain estimate of :func:`sysid.frequency_bounds`;
3. the delay part ``l_theta(omega) = 2 sin(omega theta_max / 2)`` (:func:`sysid.delay_bound`);
4. ``l_Delta`` = :func:`sysid.combine_uncertainty` (``--rule product``, the exact worst case, by default);
5. a stable minimum-phase cover :func:`sysid.fit_weight` of order ``--order``, written with
   :func:`sysid.save_weight` (JSON ``sysid.weight/1``; ``--mat`` MATLAB; ``--csv`` magnitudes; every file carries
   ``Ts``, the channels, the structure, the loop it refers to and the provenance, docs/weight-files.md) and drawn
   in the style of Fig. 5 with ``--plot``.
"""
from __future__ import annotations

import numpy as np

from ._common import add_data_args, add_output_args, refuse_existing, save_figure, split_names


def register(sub) -> None:
    p = sub.add_parser("uncertainty", help="uncertainty weight from model invalidation and an uncertain delay",
                       description="Build the output-multiplicative uncertainty weight l_Delta from Poolla "
                                   "invalidation of the data and Lundstrom's delay bound, fit a rational cover "
                                   "and write it for a design tool.")
    p.add_argument("model", help="model file (sysid.model/1 JSON)")
    add_data_args(p, required_channels=False)
    p.add_argument("--delay-max", type=float, help="largest uncertain delay theta_max [s] (> 0); omit for none")
    p.add_argument("--noise-bound", type=float, default=None,
                   help="bound on ||d||_2 over the record, in the model's (scaled) units (default: estimated from "
                        "the first differences of the model's residual, and printed)")
    p.add_argument("--noise-rel", type=float, default=None,
                   help="noise bound as a fraction of ||y||_2 (scaled units); exclusive with --noise-bound")
    p.add_argument("--x0", choices=["auto", "estimate", "zero"], default="auto",
                   help="initial state of the model on the record: estimated when the record does not start at "
                        "rest (auto, default), always estimated, or at rest")
    p.add_argument("--method", choices=["constant", "bands", "smith-doyle"], default="constant",
                   help="invalidation part: certified constant gamma_min (default), band-wise, or Smith-Doyle")
    p.add_argument("--rule", choices=["sum", "product"], default="product",
                   help="superposition l_m + l_theta (sum) or (1+l_m)(1+l_theta)-1 (product, default)")
    p.add_argument("--order", type=int, default=3, help="order of the fitted weight (default 3)")
    p.add_argument("--omega-min", type=float, default=None,
                   help="lowest frequency [rad/s] (default: a tenth of the lower of 2 pi / record length and the "
                        "model's slowest pole)")
    p.add_argument("--omega-max", type=float, default=None,
                   help="highest frequency [rad/s] (default: the Nyquist frequency pi / dt)")
    p.add_argument("--n-omega", type=int, default=200, help="log-spaced frequencies (default 200)")
    p.add_argument("--max-samples", type=int, default=2000,
                   help="the time-domain invalidation uses at most this many leading samples (its cost grows with "
                        "the square of the record length; default 2000)")
    p.add_argument("--max-iter", type=int, default=20000, help="iteration limit of the invalidation solver")
    add_output_args(p, help="weight file (.json)")
    p.add_argument("--mat", help="also write MATLAB .mat (num, den, Ts and A, B, C, D, with the metadata; "
                                 "docs/weight-files.md)")
    p.add_argument("--csv", help="also write the magnitudes as CSV")
    p.add_argument("--plot", help="also draw the weight and its parts (Fig. 5 style) to this image")
    p.set_defaults(func=run)


_REPLAYED = ("shift", "remove_means", "detrend", "scale", "highpass", "decimate", "resample")


def _scaled_data(args, model, info):
    from .._io import read_csv

    inputs = split_names(args.inputs) or list(model.input_labels)
    outputs = split_names(args.outputs) or list(model.output_labels)
    kw = dict(inputs=inputs, outputs=outputs, time=args.time, dt=args.dt, delimiter=args.delimiter,
              header=None if args.no_header else "infer", dayfirst=True if args.dayfirst else None,
              nan_policy=args.nan_policy)
    if args.max_gap is not None:
        kw["max_gap"] = args.max_gap
    if args.resample is not None:
        kw["resample"] = args.resample
    data = read_csv(args.data, **kw)
    history = info.get("history") or []
    if any(h.get("step") in _REPLAYED for h in history):
        # the model file records its data's preprocessing: repeat it (delays, operating point, eq. 18 scaling,
        # highpass prefilter) so the model is invalidated on data treated as its estimation data were
        from .._preprocess import apply_history

        return apply_history(data, history)
    L = np.asarray(info.get("output_scale") if info.get("output_scale") is not None else np.eye(data.n_outputs))
    R = np.asarray(info.get("input_scale") if info.get("input_scale") is not None else np.eye(data.n_inputs))
    yoff = np.asarray(info.get("y_offset") if info.get("y_offset") is not None else np.zeros(data.n_outputs))
    uoff = np.asarray(info.get("u_offset") if info.get("u_offset") is not None else np.zeros(data.n_inputs))
    ys = (np.asarray(data.y) - yoff) @ L.T
    us = np.linalg.solve(R, (np.asarray(data.u) - uoff).T).T
    return data.replace(y=ys, u=us, step={"step": "uncertainty_cli_scaling", "output_scale": L.tolist(),
                                          "input_scale": R.tolist(), "y_offset": yoff.tolist(),
                                          "u_offset": uoff.tolist()})


def _grid(args, model, data):
    """Frequencies of the weight: from the record (length, dt) and the model's slowest pole unless given."""
    import math

    from .._lti import is_discrete

    dt = float(data.dt)
    T = data.n_samples * dt
    w_lo = 2 * math.pi / T
    p = np.asarray(model.poles(), complex)
    if p.size:
        rates = np.abs(np.log(np.maximum(np.abs(p), 1e-300)) / dt) if is_discrete(model) else np.abs(p)
        rates = rates[rates > 0]
        if rates.size:
            w_lo = min(w_lo, float(rates.min()))
    lo = args.omega_min if args.omega_min is not None else 0.1 * w_lo
    hi = args.omega_max if args.omega_max is not None else math.pi / dt
    if not (0 < lo < hi):
        raise ValueError(f"need 0 < --omega-min < --omega-max, got {lo:g} and {hi:g}")
    return np.logspace(np.log10(lo), np.log10(hi), args.n_omega)


def _check_pair(args, model, data):
    """The model file and the log must describe the same channels and sample time."""
    from .._lti import is_discrete

    if model.ninputs != data.n_inputs or model.noutputs != data.n_outputs:
        raise ValueError(f"model file {args.model} has {model.ninputs} inputs and {model.noutputs} outputs but the "
                         f"log {args.data} gives {data.n_inputs} inputs {data.inputs} and {data.n_outputs} outputs "
                         f"{data.outputs}")
    if is_discrete(model) and model.dt is not True and abs(float(model.dt) - float(data.dt)) > 1e-9 * float(data.dt):
        raise ValueError(f"model file {args.model} is sampled at dt = {float(model.dt):g} s but the log {args.data} "
                         f"has dt = {float(data.dt):g} s (after its preprocessing); resample the log (--resample) or "
                         "refit the model")


def _say(text: str) -> None:
    print(text, flush=True)


def run(args):
    import sysid
    from .._lti import is_discrete

    if args.delay_max is not None and not args.delay_max > 0:
        raise ValueError(f"--delay-max must be > 0 s, got {args.delay_max}")
    if args.noise_bound is not None and args.noise_rel is not None:
        raise ValueError("give either --noise-bound or --noise-rel, not both")
    for name in ("noise_bound", "noise_rel"):
        val = getattr(args, name)
        if val is not None and not val >= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {val}")
    if args.max_samples < 50:
        raise ValueError(f"--max-samples must be >= 50, got {args.max_samples}")
    refuse_existing(args.output, args.mat, args.csv, args.plot, force=args.force)  # before the work
    model, info = sysid.load_model(args.model, scaled=True, info=True)
    replays_shift = any(h.get("step") == "shift" for h in info.get("history") or [])
    io_delay = info.get("io_delay")
    if is_discrete(model) and not replays_shift and io_delay is not None and np.any(np.asarray(io_delay) != 0):
        model, info = sysid.load_model(args.model, scaled=True, with_delay=True, info=True)
    data = _scaled_data(args, model, info)
    if not is_discrete(model) and not replays_shift and io_delay is not None and np.any(np.asarray(io_delay) != 0):
        # a continuous model with dead times (a reduced model): sampled at the log's dt with the dead times as
        # exact shift registers
        import control

        from .._modelio import add_io_delay

        d = np.asarray(io_delay, float) / float(data.dt)
        if not np.allclose(d, np.round(d), atol=1e-6):
            raise ValueError(f"model file {args.model}: its dead times {np.asarray(io_delay).tolist()} s are not whole "
                             f"multiples of the log's dt = {float(data.dt):g} s")
        model = add_io_delay(control.sample_system(control.ss(model), float(data.dt), method="zoh"),
                             np.round(d).astype(int))
        _say(f"the model's dead times {np.asarray(io_delay).tolist()} s are included as shift registers")
    _check_pair(args, model, data)
    omega = _grid(args, model, data)
    segs = data.split_segments()
    if len(segs) > 1:
        data = max(segs, key=lambda d: d.n_samples)
        _say(f"the log has {len(segs)} segments: the longest ({data.n_samples} samples) is used")
    inv_data = data if data.n_samples <= args.max_samples else data[:args.max_samples]
    if inv_data is not data:
        _say(f"invalidation on the first {inv_data.n_samples} of {data.n_samples} samples (--max-samples)")
    if args.noise_bound is not None:
        alpha, how = args.noise_bound, "given"
    elif args.noise_rel is not None:
        alpha, how = args.noise_rel * float(np.linalg.norm(inv_data.y)), f"{args.noise_rel:g} x ||y||_2"
    else:
        alpha = sysid.estimate_noise_bound(model, inv_data, x0=args.x0)
        how = "estimated from the first differences of the model's residual"
    _say(f"noise bound ||d||_2 <= {alpha:.4g} ({how}); {args.method} invalidation of {inv_data.n_samples} samples, "
         f"{data.n_outputs}x{data.n_inputs} ...")
    if args.method == "constant":
        res = sysid.invalidate(model, inv_data, noise_bound=alpha, x0=args.x0, max_iter=args.max_iter)
        _say(res.summary())
        l_m = np.full(omega.size, res.gamma_min)
    else:
        fb = sysid.frequency_bounds(model, inv_data, omega=omega, method=args.method, noise_bound=alpha,
                                    x0=args.x0, max_iter=args.max_iter)
        _say(fb.summary())
        n_uninformed = int(np.sum(np.isnan(fb.bound)))
        # outside the record's frequencies: hold the nearest informed value (raises if none is informed)
        l_m = sysid.fill_uninformed(omega, fb.bound)
        if n_uninformed:
            _say(f"note: {n_uninformed} frequencies outside the record's band hold the nearest bound")
    parts = {"l_m": l_m}
    if args.delay_max is not None:
        l_th = sysid.delay_bound(omega, args.delay_max)
        parts["l_theta"] = l_th
        l_d = sysid.combine_uncertainty(l_m, l_th, rule=args.rule)
    else:
        l_d = l_m.copy()
    parts["l_Delta"] = l_d
    _say(f"fitting a stable minimum-phase weight of order {args.order} on {omega.size} frequencies ...")
    # where the noise explains the whole residual the bound is 0; the cover is fitted to at least 1e-3 of the
    # bound's peak (a larger bound is still covered), so the fit is not asked for an infinite dynamic range
    floor = 1e-3 * float(np.max(l_d)) if np.max(l_d) > 0 else 1e-12
    if np.any(l_d < floor):
        _say(f"note: {int(np.sum(l_d < floor))} frequencies below 1e-3 of the peak bound are raised to {floor:.3g} "
             "for the fit")
    fit = sysid.fit_weight(omega, np.maximum(l_d, floor), args.order)
    _say(fit.summary())
    provenance = {"command": "sysid uncertainty", "model_file": str(args.model), "data_file": str(args.data),
                  "method": args.method, "noise_bound": float(alpha), "noise_bound_source": how,
                  "x0": args.x0, "n_samples_invalidated": int(inv_data.n_samples),
                  "gamma_min": float(res.gamma_min) if args.method == "constant" else None,
                  "gamma_lower": float(res.gamma_lower) if args.method == "constant" else None,
                  "delay_max_s": args.delay_max, "rule": args.rule, "order": args.order,
                  "overbound": float(fit.overbound)}
    meta = dict(structure="output-multiplicative", channels=list(model.output_labels), loop="scaled",
                output_scale=info["output_scale"], input_scale=info["input_scale"], provenance=provenance)
    sysid.save_weight(args.output, fit.weight, omega=omega, bounds=parts, force=args.force, **meta)
    _say(f"wrote {args.output}")
    if args.mat:
        sysid.save_weight(args.mat, fit.weight, omega=omega, force=args.force, **meta)
        _say(f"wrote {args.mat}")
    if args.csv:
        sysid.save_weight(args.csv, fit.weight, omega=omega, force=args.force, **meta)
        _say(f"wrote {args.csv}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        sysid.plot_weight(fit.weight, omega, bounds=parts, ax=ax,
                          title=f"l_Delta: invalidation ({args.method}) + delay {args.delay_max or 0:g} s, "
                                f"{args.rule}")
        save_figure(fig, args.plot, force=args.force)
        print(f"wrote {args.plot}")
    return 0
