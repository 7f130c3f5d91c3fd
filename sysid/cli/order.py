"""``sysid order DATA.csv --inputs ... --outputs ...``: choose model structure and order (held-out data, FOE, ...).

"Order" is the number of basis poles per input channel for GOBF models with poles per input, the number of states
for the others (:func:`sysid.select_order`).  Each channel's mean is removed first (``--detrend none`` keeps the
signals).  By default the last third of the record is held out; ``--validation VAL.csv`` (same columns,
preprocessed like the estimation data) chooses on a separate record; ``--criterion foe`` is the paper's
criterion.  Prints the table of candidates and the best order; ``--plot`` draws the fit or the criteria against
the order, ``--json`` writes the table, ``-o`` saves the model chosen (:func:`sysid.save_model`).
"""
from __future__ import annotations

from ._common import (OutputSet, add_data_args, add_structure_args, echo, read_for_selection, run_selection,
                      selection_report)

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser("order", help="model structure and order selection (held-out data, FOE, AIC, ...)",
                              description=__doc__.split("\n\n")[0])
    add_data_args(p)
    p.add_argument("--orders", default="1-10", help="orders to scan: 'A-B' or 'n1,n2,...' (default 1-10)")
    add_structure_args(p)
    p.add_argument("--plot", help="figure of the held-out fit or the criteria versus order (png, pdf, svg)")
    p.add_argument("--json", help="write the table and the best order (JSON)")
    p.add_argument("-o", "--output", help="save the model chosen (JSON, sysid.model/1)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run)


def run(args) -> int:
    with OutputSet(force=args.force, inputs=[args.data, args.validation]) as out:
        out.add(args.json, "--json")
        out.add(args.output, "-o")
        out.add(args.plot, "--plot", figure=True)
        raw, data, orders, delays, feedthrough = read_for_selection(args, out)
        sel = run_selection(args, raw, data, orders, delays, feedthrough)
        echo(sel.summary())
        if args.json:
            out.write_json(args.json, selection_report(sel))
        if args.output:
            from .._modelio import save_model

            save_model(out.temp(args.output), sel.result, force=True)
        if args.plot:
            import matplotlib

            matplotlib.use("Agg")
            ax = sel.plot()
            out.save_figure(args.plot, ax.figure)
    if args.json:
        echo(f"table written to {args.json}")
    if args.output:
        echo(f"model of order {sel.best_order} written to {args.output}")
    if args.plot:
        echo(f"figure written to {args.plot}")
    return 0
