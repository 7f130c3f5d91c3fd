"""``sysid reduce MODEL.json --orders 3 --weight paper -o reduced.json [--plot bode.png]``: model reduction.

Reads a model file (:func:`sysid.load_model`, physical units), fits low-order continuous-time elements to its
frequency response with :func:`sysid.reduce_model` (the paper's weight ``GW`` by default, section 4.3), prints the
result in the form of eq. (19) and writes the reduced model with :func:`sysid.save_model`.  The dead times stored
in the input file (``io_delay``) are outside the model and are carried over unchanged; the fit figures go to the
file's ``meta.reduction``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import add_output_args, parse_floats, save_figure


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
    p = sub.add_parser("reduce", help="reduce a model by weighted frequency-response fitting",
                       description="Fit low-order continuous-time elements to a model's frequency response "
                                   "(Sanathanan-Koerner + Levenberg-Marquardt, stability enforced) and write "
                                   "the reduced model.")
    p.add_argument("model", help="model file (sysid.model/1 JSON, as written by save_model)")
    p.add_argument("--orders", required=True,
                   help="denominator degree: one integer, n_outputs*n_inputs integers row by row, or 'auto'")
    p.add_argument("--num-orders", help="numerator degrees (default: orders - 1), same format as --orders")
    p.add_argument("--weight", choices=["paper", "none"], default="paper",
                   help="error weight: the paper's GW(s) (default) or none")
    p.add_argument("--omega-min", type=float, help="lowest frequency of the grid [rad/s]")
    p.add_argument("--omega-max", type=float, help="highest frequency of the grid [rad/s]")
    p.add_argument("--n-omega", type=int, default=200, help="number of log-spaced frequencies (default 200)")
    p.add_argument("--fixed-zeros", help="comma-separated zeros [rad/s] held in every element, e.g. 0.0105")
    p.add_argument("--common-denominator", action="store_true", help="one denominator per output")
    p.add_argument("--d2c", choices=["auto", "zoh", "response"], default="auto",
                   help="sampled models: exact ZOH continuous equivalent (zoh), the response at exp(j w dt) "
                        "(response), or zoh when it exists (auto, default)")
    p.add_argument("--max-order", type=int, default=8, help="largest order tried by --orders auto")
    p.add_argument("--tol", type=float, default=1e-3,
                   help="--orders auto keeps the smallest order with weighted relative error <= tol")
    p.add_argument("--plot", help="write a Bode plot of model versus reduced model (PNG, PDF, SVG)")
    add_output_args(p, help="reduced model file (JSON)")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._data import jsonable
    from .._freqfit import reduce_model
    from .._modelio import load_model, save_model

    if not args.force:
        for target in [args.output] + ([args.plot] if args.plot else []):
            if Path(target).exists():
                raise FileExistsError(f"output {target!r} exists; pass --force to overwrite it")
    model, info = load_model(args.model, info=True)
    shape = (model.noutputs, model.ninputs)
    orders = _ints(args.orders, "--orders", shape)
    num_orders = None if args.num_orders is None else _ints(args.num_orders, "--num-orders", shape)
    if isinstance(num_orders, str):
        raise ValueError("--num-orders cannot be 'auto'")
    omega = None
    if args.omega_min is not None or args.omega_max is not None:
        if args.omega_min is None or args.omega_max is None:
            raise ValueError("give both --omega-min and --omega-max (or neither, for the default grid)")
        if not 0 < args.omega_min < args.omega_max:
            raise ValueError(f"need 0 < --omega-min < --omega-max, got {args.omega_min} and {args.omega_max}")
        if args.n_omega < 2:
            raise ValueError(f"--n-omega must be >= 2, got {args.n_omega}")
        omega = np.geomspace(args.omega_min, args.omega_max, args.n_omega)
    fixed = None if args.fixed_zeros is None else parse_floats(args.fixed_zeros, "--fixed-zeros")
    res = reduce_model(model, orders, weight=None if args.weight == "none" else "paper", omega=omega,
                       d2c=args.d2c, num_orders=num_orders, common_denominator=args.common_denominator,
                       fixed_zeros=fixed, max_order=args.max_order, tol=args.tol)
    print(res.summary())
    meta = {"reduction": {
        "source": str(args.model), "weight": args.weight, "d2c": res.d2c,
        "omega_min": float(res.omega[0]), "omega_max": float(res.omega[-1]), "n_omega": int(res.omega.size),
        "orders": res.orders, "num_orders": res.num_orders, "rel_error": res.rel_error,
        "common_denominator": res.common_denominator, "fixed_zeros": fixed,
        "factors": [{"output": int(i), "input": int(j), "gain": g, "zeros": z, "den_factors": f}
                    for (i, j), (g, z, f) in sorted(res.factors.items())],
    }}
    save_model(args.output, res.model, input_units=info["input_units"], output_units=info["output_units"],
               io_delay=info["io_delay"], name=res.model.name, meta=jsonable(meta), force=True)
    if args.plot:
        axes = res.plot()
        save_figure(axes.flat[0].figure, args.plot, force=True)
    return 0
