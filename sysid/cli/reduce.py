"""``sysid reduce MODEL.json --orders auto -o reduced.json [--plot bode.png]``: model reduction.

Reads a model file (:func:`sysid.load_model`, physical units), keeps the dead time of every element apart (the
file's ``io_delay`` and the dead-time states inside a sampled model), fits low-order continuous-time elements to
the frequency response of the delay-free part with :func:`sysid.reduce_model` (no error weight unless ``--weight``
asks for one), prints the result in the form of paper eq. (19) with the dead times, and writes the reduced model
with :func:`sysid.save_model`.  The reduced file acts on the same signals as the model it came from: it keeps the
operating point, the scaling and the preprocessing history, and stores the dead times as its ``io_delay``; the fit
figures go to its ``meta.reduction``.  See ``docs/method.md`` §9.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import OutputSet, add_output_args, echo, parse_floats, reading


def _ints(text: str, what: str, shape) -> object:
    """"3" -> 3; "3,2,2,3" -> array of the model's shape (row by row); "auto" stays."""
    if text == "auto":
        return "auto"
    try:
        vals = [int(s) for s in text.split(",")]
    except ValueError:
        raise ValueError(f"{what} must be an integer, 'auto' or n_outputs*n_inputs comma-separated integers "
                         f"(row by row), got {text!r}") from None
    if len(vals) == 1:
        return vals[0]
    if len(vals) != shape[0] * shape[1]:
        raise ValueError(f"{what} needs 1 or {shape[0] * shape[1]} integers (n_outputs*n_inputs, row by row), got "
                         f"{len(vals)}")
    return np.reshape(vals, shape)


def register(sub) -> None:
    from .._freqfit import AUTO_TOL

    p = sub.add_parser("reduce", help="reduce a model to low-order elements with dead times",
                       description="Fit low-order continuous-time elements, each with its dead time, to a model's "
                                   "frequency response (Sanathanan-Koerner + Levenberg-Marquardt, stability "
                                   "enforced; docs/method.md section 9) and write the reduced model.")
    p.add_argument("model", help="model file (sysid.model/1 JSON, as written by save_model)")
    p.add_argument("--orders", required=True,
                   help="denominator degree: one integer, n_outputs*n_inputs integers row by row, or 'auto' (the "
                        "smallest order per element whose weighted relative error is <= --tol)")
    p.add_argument("--num-orders", help="numerator degrees, same format as --orders (default: orders - 1, or "
                                        "orders for an element with a direct term)")
    p.add_argument("--weight", choices=["none", "paper"], default="none",
                   help="error weight: none (default: every frequency of the grid counts alike) or the "
                        "distillation-column study's GW(s) (paper), which emphasises 1e-3..1e-2 rad/s")
    p.add_argument("--dead-times", choices=["separate", "fit"], default="separate",
                   help="separate (default): keep each element's dead time apart and reduce the rest; fit: leave "
                        "the dead-time states of a sampled model to the rational fit")
    p.add_argument("--omega-min", type=float, help="lowest frequency of the grid [rad/s] (default: from the model)")
    p.add_argument("--omega-max", type=float, help="highest frequency of the grid [rad/s] (default: from the model)")
    p.add_argument("--n-omega", type=int, default=200,
                   help="number of log-spaced frequencies of the grid (default 200)")
    p.add_argument("--fixed-zeros", help="comma-separated zeros [rad/s] held in every element, e.g. 0.0105")
    p.add_argument("--common-denominator", action="store_true", help="one denominator per output")
    p.add_argument("--d2c", choices=["auto", "zoh", "response"], default="auto",
                   help="sampled models: exact ZOH continuous equivalent (zoh), the response at exp(j w dt) "
                        "(response), or zoh where it exists (auto, default)")
    p.add_argument("--max-order", type=int, default=8,
                   help="largest order tried by --orders auto (default 8; no element goes above its own order)")
    p.add_argument("--tol", type=float, default=AUTO_TOL,
                   help=f"--orders auto keeps the smallest order with weighted relative error <= tol "
                        f"(default {AUTO_TOL:g})")
    p.add_argument("--plot", help="write a Bode plot of model versus reduced model (PNG, PDF, SVG)")
    add_output_args(p, help="reduced model file (JSON)")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._modelio import load_model

    with OutputSet(force=args.force, inputs=[args.model]) as out:
        out.add(args.output, "-o")
        out.add(args.plot, "--plot", figure=True)
        with reading(args.model, "model file"):
            model, info = load_model(args.model, info=True)
        res = _reduce(args, model, info)
        echo(res.summary())
        _save(args, res, info, out.temp(args.output))
        if args.plot:
            axes = res.plot()
            out.save_figure(args.plot, axes.flat[0].figure)
    echo(f"reduced model written to {args.output}" + (f", Bode plot to {args.plot}" if args.plot else ""))
    return 0


def _reduce(args, model, info):
    from .._freqfit import default_grid, reduce_model

    shape = (model.noutputs, model.ninputs)
    orders = _ints(args.orders, "--orders", shape)
    num_orders = None if args.num_orders is None else _ints(args.num_orders, "--num-orders", shape)
    if isinstance(num_orders, str):
        raise ValueError("--num-orders cannot be 'auto'")
    if args.max_order < 1:
        raise ValueError(f"--max-order must be >= 1, got {args.max_order}")
    if not args.tol > 0:
        raise ValueError(f"--tol must be > 0, got {args.tol}")
    if args.n_omega < 2:
        raise ValueError(f"--n-omega must be >= 2, got {args.n_omega}")
    omega = None if args.n_omega == 200 else default_grid(model, args.n_omega)
    if args.omega_min is not None or args.omega_max is not None:
        if args.omega_min is None or args.omega_max is None:
            raise ValueError("give both --omega-min and --omega-max (or neither, for the grid from the model)")
        if not 0 < args.omega_min < args.omega_max:
            raise ValueError(f"need 0 < --omega-min < --omega-max, got {args.omega_min} and {args.omega_max}")
        omega = np.geomspace(args.omega_min, args.omega_max, args.n_omega)
    fixed = None if args.fixed_zeros is None else parse_floats(args.fixed_zeros, "--fixed-zeros")
    dead_times = args.dead_times
    internal = info.get("internal_delay_samples")
    if dead_times == "separate" and internal is not None and model.dt:
        dead_times = np.asarray(internal, dtype=float).reshape(shape)   # the estimator's own record
    res = reduce_model(model, orders, weight=None if args.weight == "none" else "paper", omega=omega,
                       d2c=args.d2c, dead_times=dead_times, io_delay=info["io_delay"], num_orders=num_orders,
                       common_denominator=args.common_denominator, fixed_zeros=fixed, max_order=args.max_order,
                       tol=args.tol)
    return res


def _save(args, res, info, path) -> None:
    from .._lti import system_name
    from .._modelio import save_model

    fixed = None if args.fixed_zeros is None else parse_floats(args.fixed_zeros, "--fixed-zeros")
    meta = {"reduction": {"source": str(args.model), **res.to_dict(), "fixed_zeros": fixed,
                          "tol": args.tol if args.orders == "auto" else None}}
    source_meta = info.get("meta")
    if isinstance(source_meta, dict) and source_meta:
        meta["source_meta"] = source_meta
    name = f"{info['name'].strip() if system_name(info['name']) else Path(args.model).stem} (reduced)"
    save_model(path, res.model, history=list(info["history"]) + [res.history[-1]],
               input_units=info["input_units"], output_units=info["output_units"], io_delay=res.io_delay,
               name=name, meta=meta, physical=True,
               scaling={"output_scale": info["output_scale"], "input_scale": info["input_scale"],
                        "y_offset": info["y_offset"], "u_offset": info["u_offset"]}, force=True)
