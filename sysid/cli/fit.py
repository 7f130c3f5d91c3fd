"""``sysid fit DATA.csv --inputs ... --outputs ... -o model.json``: a model from a plant log, automatically.

Reads the log (:func:`sysid.read_csv`), removes each channel's mean (``--detrend none`` keeps the signals as they
are) and, with no ``--order``, runs the automatic path :func:`sysid.select_order`: GOBF models with poles per
input, GOBF models on a basis shared by all inputs and subspace models, with and without feedthrough and estimated
dead times, fitted on the first two thirds of the record and compared on the last third; the best is refitted on
the whole record.  ``--order N`` fixes the order instead (:func:`sysid.estimate_obf` or, with ``--structure
subspace``, :func:`sysid.estimate_subspace`).  Writes the model file (:func:`sysid.save_model`, physical units, the
operating point in the history); prints the fit, the structure and any warning about the choice; ``--plot`` draws
measured against simulated outputs in the style of the paper's Fig. 4.
"""
from __future__ import annotations

from ._common import (OutputSet, add_data_args, add_output_args, add_structure_args, delay_hint, echo,
                      read_for_selection, run_selection, selection_report, working_on)

__all__ = ["register"]


def _order(text: str):
    if text == "auto":
        return None
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--order must be 'auto', an integer or one integer per input, got {text!r}") from None
    if any(v < 1 for v in values):
        raise ValueError(f"--order values must be >= 1, got {text!r}")
    return values[0] if len(values) == 1 else values


def register(subparsers) -> None:
    p = subparsers.add_parser("fit", help="estimate a model from a plant log and save it",
                              description=__doc__.split("\n\n")[0])
    add_data_args(p)
    p.add_argument("--order", default="auto",
                   help="'auto' (default: chosen on held-out data), or N: poles per input (per_input; one value per "
                        "input N1,N2,... allowed) or states (shared, subspace)")
    p.add_argument("--orders", default="1-10", help="orders the automatic path scans: 'A-B' or 'n1,n2,...' "
                                                    "(default 1-10)")
    add_structure_args(p)
    p.add_argument("--repeat", type=int, default=1, help="repetitions of the GOBF basis (default 1)")
    p.add_argument("--plot", help="figure of measured vs simulated outputs (png, pdf, svg)")
    p.add_argument("--json", help="also write the fit summary (JSON)")
    add_output_args(p, help="model file to write (JSON, sysid.model/1)")
    p.set_defaults(func=run)


def _fixed(data, order, args, delays, feedthrough):
    from ..estimation import estimate_obf, estimate_subspace

    fd = False if feedthrough == "auto" else feedthrough
    d = None if delays == "auto" else delays
    if args.structure == "subspace":
        if isinstance(order, list):
            raise ValueError("--order: a subspace model takes one order (its number of states)")
        return estimate_subspace(data, order, feedthrough=fd, delays=d)
    structure = "per_input" if args.structure == "auto" else args.structure
    return estimate_obf(data, n_poles=order, structure=structure, delays=d, feedthrough=fd, n_repeat=args.repeat,
                        regularization=args.regularization)


def run(args) -> int:
    from .._modelio import save_model

    order = _order(args.order)
    with OutputSet(force=args.force, inputs=[args.data, args.validation]) as out:
        out.add(args.output, "-o")
        out.add(args.json, "--json")
        out.add(args.plot, "--plot", figure=True)
        raw, data, orders, delays, feedthrough = read_for_selection(args, out)
        report = None
        if order is None:
            sel = run_selection(args, raw, data, orders, delays, feedthrough, n_repeat=args.repeat)
            res = sel.result
            report = selection_report(sel)
            echo(f"automatic path ({sel.criterion}): {sel.structure} model of order {sel.best_order}")
        else:
            with working_on(args.data, hint=delay_hint(args)):
                res = _fixed(data, order, args, delays, feedthrough)
        echo(res.summary())
        if report is not None and report["notes"] and not getattr(res, "notes", None):
            echo("\n".join(f"Note: {n}" for n in report["notes"]))
        save_model(out.temp(args.output), res, force=True)
        if args.json:
            summary = {"outputs": res.outputs, "fit_percent": res.fit_percent.tolist(),
                       "n_states": int(res.model.nstates), "notes": list(getattr(res, "notes", []))}
            if hasattr(res, "poles"):
                summary.update(n_poles=res.n_poles, poles_real=[p.real.tolist() for p in res.poles],
                               poles_imag=[p.imag.tolist() for p in res.poles], n_params_per_output=res.n_params,
                               iterations=res.n_iterations, structure=res.structure)
            if report is not None:
                summary["selection"] = report
            out.write_json(args.json, summary)
        if args.plot:
            import matplotlib

            matplotlib.use("Agg")
            axes = res.plot()
            out.save_figure(args.plot, axes[0].figure)
    echo(f"model written to {args.output}")
    if args.json:
        echo(f"summary written to {args.json}")
    if args.plot:
        echo(f"figure written to {args.plot}")
    return 0
