"""``sysid preprocess DATA --inputs ... --outputs ... [steps] -o clean.csv``: apply preprocessing steps.

The steps run in the paper's order (``docs/method.md`` §3): shift, detrend / remove means, scale, highpass, decimate.
The history of what was done is written beside the CSV as JSON (``--history``).
"""
from __future__ import annotations

import numpy as np

from ._common import (OutputSet, add_data_args, add_output_args, check_delays, echo, load_data, parse_delays,
                      parse_floats, working_on)


def register(sub) -> None:
    p = sub.add_parser("preprocess", help="clean and filter a log, write a CSV",
                       description="Read a plant log, apply preprocessing steps, write the cleaned CSV.")
    add_data_args(p)
    p.add_argument("--shift", "--delays", dest="shift",
                   help="delays in samples: one number, one per input (d1,d2), or an outputs x inputs matrix with "
                        "rows separated by ';' (d11,d12;d21,d22), as sysid fit --delays")
    p.add_argument("--estimate-delays", action="store_true", help="estimate the delays and shift by them")
    p.add_argument("--detrend", choices=["none", "constant", "linear"], default="constant",
                   help="trend removed (default: constant, i.e. the means)")
    p.add_argument("--output-scale", help="L of eq. (18), diagonal: ys = L y (comma-separated)")
    p.add_argument("--input-scale", help="R of eq. (18), diagonal: us = R^-1 u (comma-separated)")
    p.add_argument("--highpass", choices=["none", "paper"], default="none",
                   help="apply the paper's drift filter GF(s) = ((s+3.162e-5)/(s+3.162e-4))^4")
    p.add_argument("--highpass-pole", type=float, help="pole of a general highpass shelf [rad/s]")
    p.add_argument("--highpass-zero", type=float, help="zero of a general highpass shelf [rad/s]")
    p.add_argument("--highpass-order", type=int, default=4)
    p.add_argument("--decimate", type=int, help="keep every k-th sample after anti-aliasing")
    p.add_argument("--history", help="write the preprocessing history as JSON to this file")
    add_output_args(p, help="cleaned CSV")
    p.set_defaults(func=run)


def run(args) -> int:
    with OutputSet(force=args.force, inputs=[args.data]) as out:
        out.add(args.output, "-o")
        out.add(args.history, "--history")
        data = _preprocess(args, load_data(args))
        from .._io import write_csv

        write_csv(out.temp(args.output), data, force=True)
        if args.history:
            out.write_json(args.history, data.history)
    echo(data.summary())
    echo(f"wrote {args.output}" + (f" and {args.history}" if args.history else ""))
    return 0


def _shift_matrix(args, data):
    d = np.asarray(parse_delays(args.shift), int)
    if d.ndim == 1 and d.size == data.n_outputs * data.n_inputs and d.size != data.n_inputs:
        d = d.reshape(data.n_outputs, data.n_inputs)          # n_outputs * n_inputs values, row by row
    if d.ndim == 1:
        if d.size != data.n_inputs:
            raise ValueError(f"--shift: give one delay, one per input ({data.n_inputs}) or an outputs x inputs "
                             f"matrix ({data.n_outputs}x{data.n_inputs}), got {d.size} values")
        d = np.tile(d, (data.n_outputs, 1))
    if d.shape not in ((), (data.n_outputs, data.n_inputs)):
        raise ValueError(f"--shift: the delay matrix must be {data.n_outputs}x{data.n_inputs} (outputs x "
                         f"inputs), got {d.shape[0]}x{d.shape[1]}")
    check_delays(d, data, args.data, "--shift")
    return d


def _preprocess(args, data):
    """The steps asked for, in the paper's order."""
    from .. import _preprocess as pp

    if args.shift and args.estimate_delays:
        raise ValueError("give --shift or --estimate-delays, not both")
    with working_on(args.data):
        if args.estimate_delays:
            est = pp.estimate_delays(data)
            echo(est.summary())
            data = pp.shift(data, est.delays)
        elif args.shift:
            data = pp.shift(data, _shift_matrix(args, data))
        if args.detrend != "none":
            data = pp.detrend(data, kind=args.detrend)
        if args.output_scale or args.input_scale:
            L = parse_floats(args.output_scale, "--output-scale") if args.output_scale else None
            R = parse_floats(args.input_scale, "--input-scale") if args.input_scale else None
            data = pp.scale(data, output_scale=L, input_scale=R)
        if args.highpass == "paper" or args.highpass_pole is not None:
            kw = {}
            if args.highpass_pole is not None:
                kw = dict(pole=args.highpass_pole, order=args.highpass_order)
                if args.highpass_zero is not None:
                    kw["zero"] = args.highpass_zero
                else:
                    raise ValueError("--highpass-pole needs --highpass-zero")
            data = pp.highpass(data, **kw)
        if args.decimate:
            data = pp.decimate(data, args.decimate)
    return data
