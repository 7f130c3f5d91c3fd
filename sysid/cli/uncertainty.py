"""``sysid uncertainty MODEL.json DATA.csv --delay-max 170 [--noise-bound A] -o weight.json [--mat w.mat]
[--plot w.png]``: an output-multiplicative uncertainty weight ``l_Delta`` for any design tool.

Steps (the paper's section 4.4; ``docs/method.md`` §10-11):

1. the model (:func:`sysid.load_model`, in the *scaled* units it was fitted in, with its stored dead time for a
   sampled model) and the log (:func:`sysid.read_csv`; the model's signal names are the default columns),
   brought to the model's units: when the model file records the preprocessing of its estimation data, that
   chain is repeated (:func:`sysid.apply_history`: delays, operating point, eq. (18) scaling, highpass prefilter);
   otherwise the offsets and scalings of the model file are applied (``ys = L (y - y_off)``,
   ``us = R^-1 (u - u_off)``);
2. the invalidation part ``l_m(omega)``: ``--method constant`` (default) is the certified ``gamma_min`` of
   :func:`sysid.invalidate` at every frequency; ``bands`` the band-wise invalidation and ``smith-doyle`` the
   frequency-domain estimate of :func:`sysid.frequency_bounds`;
3. the delay part ``l_theta(omega) = 2 sin(omega theta_max / 2)`` (:func:`sysid.delay_bound`);
4. ``l_Delta`` = :func:`sysid.combine_uncertainty` (``--rule product``, the exact worst case, by default);
5. a stable minimum-phase cover :func:`sysid.fit_weight` of order ``--order``, written with
   :func:`sysid.save_weight` (JSON ``sysid.weight/1``; ``--mat`` MATLAB; ``--csv`` magnitudes) and drawn in the
   style of Fig. 5 with ``--plot``.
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
                   help="bound on ||d||_2 over the record, in the model's (scaled) units (default 0)")
    p.add_argument("--noise-rel", type=float, default=None,
                   help="noise bound as a fraction of ||y||_2 (scaled units); exclusive with --noise-bound")
    p.add_argument("--method", choices=["constant", "bands", "smith-doyle"], default="constant",
                   help="invalidation part: certified constant gamma_min (default), band-wise, or Smith-Doyle")
    p.add_argument("--rule", choices=["sum", "product"], default="product",
                   help="superposition l_m + l_theta (sum) or (1+l_m)(1+l_theta)-1 (product, default)")
    p.add_argument("--order", type=int, default=3, help="order of the fitted weight (default 3)")
    p.add_argument("--omega-min", type=float, default=1e-6, help="lowest frequency [rad/s] (default 1e-6)")
    p.add_argument("--omega-max", type=float, default=1.0, help="highest frequency [rad/s] (default 1)")
    p.add_argument("--n-omega", type=int, default=200, help="log-spaced frequencies (default 200)")
    p.add_argument("--max-iter", type=int, default=20000, help="iteration limit of the invalidation solver")
    add_output_args(p, help="weight file (.json)")
    p.add_argument("--mat", help="also write MATLAB .mat (A,B,C,D and num,den)")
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
    if not (0 < args.omega_min < args.omega_max):
        raise ValueError(f"need 0 < --omega-min < --omega-max, got {args.omega_min} and {args.omega_max}")
    refuse_existing(args.output, args.mat, args.csv, args.plot, force=args.force)  # before the work
    model, info = sysid.load_model(args.model, scaled=True, info=True)
    replays_shift = any(h.get("step") == "shift" for h in info.get("history") or [])
    io_delay = info.get("io_delay")
    if is_discrete(model) and not replays_shift and io_delay is not None and np.any(np.asarray(io_delay) != 0):
        model, info = sysid.load_model(args.model, scaled=True, with_delay=True, info=True)
    data = _scaled_data(args, model, info)
    alpha = args.noise_bound if args.noise_bound is not None else (
        args.noise_rel * float(np.linalg.norm(data.y)) if args.noise_rel is not None else 0.0)
    omega = np.logspace(np.log10(args.omega_min), np.log10(args.omega_max), args.n_omega)
    if args.method == "constant":
        res = sysid.invalidate(model, data, noise_bound=alpha, max_iter=args.max_iter)
        print(res.summary())
        l_m = np.full(omega.size, res.gamma_min)
    else:
        fb = sysid.frequency_bounds(model, data, omega=omega, method=args.method, noise_bound=alpha,
                                    max_iter=args.max_iter)
        print(fb.summary())
        l_m = fb.bound
        if not np.all(np.isfinite(l_m)):
            ok = np.isfinite(l_m)
            if not ok.any():
                raise ValueError("the data give no frequency information on the requested grid")
            # outside the record's frequencies: hold the nearest informed value (stated in the output)
            l_m = np.interp(np.log(omega), np.log(omega[ok]), l_m[ok])
            print(f"note: {np.sum(~ok)} frequencies outside the record's band hold the nearest bound")
    parts = {"l_m": l_m}
    if args.delay_max is not None:
        l_th = sysid.delay_bound(omega, args.delay_max)
        parts["l_theta"] = l_th
        l_d = sysid.combine_uncertainty(l_m, l_th, rule=args.rule)
    else:
        l_d = l_m.copy()
    parts["l_Delta"] = l_d
    fit = sysid.fit_weight(omega, np.maximum(l_d, 1e-12), args.order)
    print(fit.summary())
    sysid.save_weight(args.output, fit.weight, omega=omega, bounds=parts, force=args.force)
    print(f"wrote {args.output}")
    if args.mat:
        sysid.save_weight(args.mat, fit.weight, omega=omega, force=args.force)
        print(f"wrote {args.mat}")
    if args.csv:
        sysid.save_weight(args.csv, fit.weight, omega=omega, force=args.force)
        print(f"wrote {args.csv}")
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
