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
   at rest, ``--x0``), by :func:`sysid.uncertainty_weight`: ``--method shaped`` (default) is the data bound's
   envelope with its shape scaled by the certified ``gamma_min`` of :func:`sysid.invalidate` for that shape;
   ``constant`` the certified ``gamma_min`` at every frequency; ``bands`` the band-wise invalidation and
   ``smith-doyle`` the frequency-domain estimate of :func:`sysid.frequency_bounds`;
3. the delay part ``l_theta(omega) = 2 sin(omega theta_max / 2)`` (:func:`sysid.delay_bound`);
4. ``l_Delta`` = :func:`sysid.combine_uncertainty` (``--rule product``, the exact worst case, by default);
5. a stable minimum-phase cover :func:`sysid.fit_weight` of order ``--order``, written with
   :func:`sysid.save_weight` (JSON ``sysid.weight/1``; ``--mat`` MATLAB; ``--csv`` magnitudes; every file carries
   ``Ts``, the channels, the structure, the loop it refers to and the provenance, docs/weight-files.md) and drawn
   in the style of Fig. 5 with ``--plot``.
"""
from __future__ import annotations

import numpy as np

from ._common import (OutputSet, add_data_args, add_output_args, check_sample_time, echo, read_log, reading,
                      sampled_with_dead_times, split_names, working_on)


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
    p.add_argument("--method", choices=["shaped", "constant", "bands", "smith-doyle"], default="shaped",
                   help="invalidation part: the data bound's shape scaled by its certified gamma_min (default), "
                        "a certified constant gamma_min, band-wise, or Smith-Doyle (sysid.uncertainty_weight)")
    p.add_argument("--rule", choices=["sum", "product"], default="product",
                   help="superposition l_m + l_theta (sum) or (1+l_m)(1+l_theta)-1 (product, default)")
    p.add_argument("--order", type=int, default=3, help="order of the fitted weight (default 3)")
    p.add_argument("--omega-min", type=float, default=None,
                   help="lowest frequency [rad/s] (default: a tenth of the lower of 2 pi / record length and the "
                        "model's slowest pole; sysid.weight_grid)")
    p.add_argument("--omega-max", type=float, default=None,
                   help="highest frequency [rad/s] (default: the Nyquist frequency pi / dt)")
    p.add_argument("--n-omega", type=int, default=200, help="log-spaced frequencies (default 200)")
    p.add_argument("--max-samples", type=int, default=2000,
                   help="the time-domain invalidation uses at most this many leading samples (its cost grows with "
                        "the square of the record length; default 2000)")
    p.add_argument("--informed", type=float, nargs=2, metavar=("LO", "HI"),
                   help="band [rad/s] where the record carries information (default: from the record's length, "
                        "its highpass prefilter and the Nyquist frequency)")
    p.add_argument("--uninformed", choices=["hold", "grow"], default="hold",
                   help="the bound outside the informed band: hold the band-edge value (default) or grow as "
                        "1/omega (a stated assumption either way; docs/weight-files.md)")
    p.add_argument("--tol", type=float, default=1e-3, help="relative tolerance of the invalidation solver (default 1e-3)")
    p.add_argument("--max-iter", type=int, default=20000, help="iteration limit of the invalidation solver")
    add_output_args(p, help="weight file (.json)")
    p.add_argument("--mat", help="also write MATLAB .mat (num, den, Ts and A, B, C, D, with the metadata; "
                                 "docs/weight-files.md)")
    p.add_argument("--csv", help="also write the magnitudes as CSV")
    p.add_argument("--plot", help="also draw the weight and its parts (Fig. 5 style) to this image")
    p.set_defaults(func=run)


_REPLAYED = ("shift", "remove_means", "detrend", "scale", "highpass", "decimate", "resample")


def _scaled_data(args, model, info):
    inputs = split_names(args.inputs) or list(model.input_labels)
    outputs = split_names(args.outputs) or list(model.output_labels)
    kw = dict(inputs=inputs, outputs=outputs, time=args.time, dt=args.dt, delimiter=args.delimiter,
              header=None if args.no_header else "infer", dayfirst=True if args.dayfirst else None,
              nan_policy=args.nan_policy)
    if args.max_gap is not None:
        kw["max_gap"] = args.max_gap
    if args.resample is not None:
        kw["resample"] = args.resample
    data = read_log(args.data, **kw)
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


def _check_pair(args, model, data):
    """The model file and the log must describe the same channels and sample time."""
    if model.ninputs != data.n_inputs or model.noutputs != data.n_outputs:
        raise ValueError(f"model file {args.model} has {model.ninputs} inputs and {model.noutputs} outputs but the "
                         f"log {args.data} gives {data.n_inputs} inputs {data.inputs} and {data.n_outputs} outputs "
                         f"{data.outputs}")
    check_sample_time(model, data, args.model, args.data)


def _say(text: str) -> None:
    echo(text, flush=True)


def run(args):
    if args.delay_max is not None and not args.delay_max > 0:
        raise ValueError(f"--delay-max must be > 0 s, got {args.delay_max}")
    if args.noise_bound is not None and args.noise_rel is not None:
        raise ValueError("give either --noise-bound or --noise-rel, not both")
    for name in ("noise_bound", "noise_rel"):
        val = getattr(args, name)
        if val is not None and not val >= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {val}")
    if args.informed is not None and not (0 < args.informed[0] < args.informed[1]):
        raise ValueError(f"--informed must be two frequencies 0 < LO < HI [rad/s], got {args.informed[0]:g} "
                         f"{args.informed[1]:g}")
    if args.max_samples < 50:
        raise ValueError(f"--max-samples must be >= 50, got {args.max_samples}")
    with OutputSet(force=args.force, inputs=[args.model, args.data]) as out:   # all outputs checked first
        out.add(args.output, "-o", suffixes=(".json", ".mat", ".csv"))
        out.add(args.mat, "--mat", suffixes=(".mat",))
        out.add(args.csv, "--csv", suffixes=(".csv",))
        out.add(args.plot, "--plot", figure=True)
        _work(args, out)
    for path in (args.output, args.mat, args.csv, args.plot):
        if path:
            _say(f"wrote {path}")
    return 0


def _work(args, out) -> None:
    import sysid

    from .._lti import is_discrete

    with reading(args.model, "model file"):
        model, info = sysid.load_model(args.model, scaled=True, info=True)
    replays_shift = any(h.get("step") == "shift" for h in info.get("history") or [])
    io_delay = info.get("io_delay")
    if is_discrete(model) and not replays_shift and io_delay is not None and np.any(np.asarray(io_delay) != 0):
        with reading(args.model, "model file"):
            model, info = sysid.load_model(args.model, scaled=True, with_delay=True, info=True)
    data = _scaled_data(args, model, info)
    if not is_discrete(model) and not replays_shift and io_delay is not None and np.any(np.asarray(io_delay) != 0):
        # a continuous model with dead times (a reduced model): sampled at the log's dt with the dead times as
        # exact shift registers
        model = sampled_with_dead_times(model, io_delay, float(data.dt), args.model)
        _say(f"the model's dead times {np.asarray(io_delay).tolist()} s are included as shift registers")
    _check_pair(args, model, data)
    omega = None
    if args.omega_min is not None or args.omega_max is not None or args.n_omega != 200:
        omega = sysid.weight_grid(model, data, args.n_omega, args.omega_min, args.omega_max)
    if args.noise_bound is not None:
        alpha, how = args.noise_bound, "given"
    elif args.noise_rel is not None:
        alpha, how = "estimate", f"{args.noise_rel:g} x ||y||_2"
    else:
        alpha, how = "estimate", "estimated from the first differences of the model's residual"
    with working_on(args.data):
        res = sysid.uncertainty_weight(model, data, delay_max=args.delay_max, method=args.method,
                                       noise_bound=alpha, noise_rel=args.noise_rel, x0=args.x0, rule=args.rule,
                                       order=args.order, omega=omega, max_samples=args.max_samples, tol=args.tol,
                                       max_iter=args.max_iter, uninformed=args.uninformed,
                                       informed=None if args.informed is None else tuple(args.informed),
                                       progress=_say)
    _say(res.summary())
    provenance = {"command": "sysid uncertainty", "model_file": str(args.model), "data_file": str(args.data),
                  **res.provenance(), "noise_bound_source": how, "x0_option": args.x0}
    meta = dict(structure="output-multiplicative", channels=list(model.output_labels), loop="scaled",
                output_scale=info["output_scale"], input_scale=info["input_scale"], provenance=provenance)
    sysid.save_weight(out.temp(args.output), res.weight, omega=res.omega, bounds=res.parts, force=True, **meta)
    for path in (args.mat, args.csv):
        if path:
            sysid.save_weight(out.temp(path), res.weight, omega=res.omega, force=True, **meta)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        ax = res.plot()
        out.save_figure(args.plot, ax.figure)
