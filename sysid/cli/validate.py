"""``sysid validate MODEL.json [MODEL2.json ...] DATA.csv``: simulation fit and residual tests of saved models on a
plant log (several models are also compared side by side).

The model file (:func:`sysid.save_model`) is in physical units; the log is read with :func:`sysid.read_csv`.  By
default the columns are the model's own input and output names; ``--inputs``/``--outputs`` name other columns, in
the model's channel order.  Before comparing, each channel's mean is removed (``--detrend means``; or the
operating point stored in the model file with ``--detrend offsets``, or nothing), the dead times the model file
records as removed by a shift are put back into the model (exact ``z^-d`` states), and with ``--prefilter`` the
highpass prefilter recorded in the model's history is applied to every signal (an LTI model is unchanged by the
same filter on inputs and outputs).  Prints the fit per output and the residual tests; ``--json`` writes both,
``--plot`` draws measured against simulated outputs (paper Fig. 4 style).
"""
from __future__ import annotations

import numpy as np

from ._common import (OutputSet, add_data_args, add_output_args, check_sample_time, echo, load_data, reading,
                      sampled_with_dead_times, split_names, working_on)

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser("validate", help="fit and residual tests of a saved model on a data log",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", metavar="model",
                   help="model file(s) written by sysid (sysid.model/1 JSON); several are compared side by side")
    add_data_args(p, positional="data", required_channels=False)
    p.add_argument("--detrend", choices=["means", "offsets", "none"], default="means",
                   help="remove each channel's mean (default), the model file's operating point, or nothing")
    p.add_argument("--prefilter", action="store_true",
                   help="apply the highpass prefilter recorded in the model's history to all signals")
    p.add_argument("--x0", choices=["zero", "estimate"], default="zero",
                   help="initial state: zero (default) or least-squares estimate (as MATLAB's compare)")
    p.add_argument("--lags", type=int, default=25, help="largest lag of the residual tests (default 25)")
    p.add_argument("--level", type=float, default=0.99, help="confidence level of bands and tests (default 0.99)")
    p.add_argument("--time-unit", choices=["s", "min", "h"], default="s", help="time axis of the plot")
    p.add_argument("--plot", help="figure of measured vs simulated outputs (png, pdf, svg)")
    p.add_argument("--json", help="report file (JSON)")
    add_output_args(p, required=False, help="same as --json")
    p.set_defaults(func=run)


def _prepare(args):
    """(model sampled at the data's dt with delays, data in the model's channel order and units, info)."""
    from .._lti import is_discrete
    from .._modelio import load_model

    with reading(args.model, "model file"):
        model, info = load_model(args.model, as_ss=True, info=True)
    m_in, m_out = list(model.input_labels), list(model.output_labels)
    user_in, user_out = split_names(args.user_inputs), split_names(args.user_outputs)
    for arg, given, names in (("--inputs", user_in, m_in), ("--outputs", user_out, m_out)):
        if given is not None and len(given) != len(names):
            raise ValueError(f"{arg} must name {len(names)} columns (the model's {names!r}, in that order), got "
                             f"{len(given)}: {given!r}")
    args.inputs = ",".join(user_in or m_in)
    args.outputs = ",".join(user_out or m_out)
    args.dt = args.user_dt
    if args.time is None and args.dt is None and is_discrete(model):
        args.dt = float(model.dt)
    from .._errors import DataError

    try:
        data = load_data(args)
    except DataError as exc:
        raise DataError(f"model file {args.model} and log {args.data} do not match: {exc}") from None
    check_sample_time(model, data, args.model, args.data)
    data = data.replace(inputs=m_in, outputs=m_out)  # user columns map to the model's channels by position
    if args.detrend == "means":
        from .._preprocess import remove_means

        data = remove_means(data)
    elif args.detrend == "offsets":
        y0, u0 = np.asarray(info["y_offset"]), np.asarray(info["u_offset"])
        data = data.replace(y=data.y - y0, u=data.u - u0,
                            step={"step": "remove_means", "kind": "constant", "y_offset": y0.tolist(),
                                  "u_offset": u0.tolist(), "source": "model file operating point"})
    if args.prefilter:
        from .._preprocess import highpass

        steps = [h for h in info["history"] if h.get("step") == "highpass"]
        if not steps:
            raise ValueError(f"--prefilter: the model's history records no highpass step "
                             f"(steps: {[h.get('step') for h in info['history']]!r})")
        for h in steps:
            data = highpass(data, zero=h["zero"], pole=h["pole"], order=h["order"])
    ss = sampled_with_dead_times(model, info["io_delay"], data.dt, args.model)
    return ss, data, info


def run(args) -> int:
    report_path = args.json or args.output
    if args.json and args.output and args.json != args.output:
        raise ValueError(f"give the report file once (--json or -o), got {args.json!r} and {args.output!r}")
    with OutputSet(force=args.force, inputs=[*args.models, args.data]) as out:   # all outputs checked first
        out.add(report_path, "--json" if args.json else "-o")
        out.add(args.plot, "--plot", figure=True)
        reports, compared = _validate_all(args)
        if report_path:
            from .._data import jsonable

            report = reports[0] if len(reports) == 1 else {"data": str(args.data), "models": reports}
            out.write_json(report_path, jsonable(report))
        if args.plot:
            import matplotlib

            matplotlib.use("Agg")
            if len(compared) == 1:
                axes = next(iter(compared.values())).plot(time_unit=args.time_unit)
            else:
                from .._validation import CompareSet

                axes = CompareSet(compared).plot(time_unit=args.time_unit)
            out.save_figure(args.plot, np.atleast_1d(axes)[0].figure)
    for path in (report_path, args.plot):
        if path:
            echo(f"wrote {path}")
    return 0


def _validate_all(args):
    """Each model file on the log: (JSON-ready reports, comparisons by model file)."""
    from .._validation import compare, residual_tests

    args.user_inputs, args.user_outputs, args.user_dt = args.inputs, args.outputs, args.dt
    reports, compared = [], {}
    for path in args.models:
        args.model = path
        ss, data, info = _prepare(args)
        with working_on(args.data):
            cmp = compare(ss, data, x0=args.x0)
            res = residual_tests(ss, data, lags=args.lags, level=args.level, x0=args.x0)
        echo(f"model {path} on {args.data}: {data.n_samples} samples, dt = {data.dt:g} s, detrend: "
             f"{args.detrend}{', prefiltered' if args.prefilter else ''}", flush=True)
        echo(cmp.summary())
        echo(res.summary(), flush=True)
        compared[str(path)] = cmp
        reports.append({
            "model": str(path), "data": str(args.data), "n_samples": data.n_samples, "dt": data.dt,
            "detrend": args.detrend, "prefilter": bool(args.prefilter), "x0": args.x0,
            "io_delay": info["io_delay"],
            "fit_percent": dict(zip(cmp.outputs, cmp.fit_percent)),
            "rmse": dict(zip(cmp.outputs, cmp.rmse)),
            "residual_tests": {"lags": res.lags, "level": res.level, "passed": res.passed,
                               "tests": res.to_dataframe().to_dict(orient="records")},
        })
    if len(compared) > 1:
        from .._validation import CompareSet

        echo(CompareSet(compared).summary())
    return reports, compared
