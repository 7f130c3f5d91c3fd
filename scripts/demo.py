#!/usr/bin/env python
"""`make demo`: the toolbox on the shipped column plant test, from the CSV log to a validated PI controller.

First the quick look an engineer takes at a plant log: load it with :func:`sysid.read_csv`, run the paper's
preprocessing chain (mean removal, eq. (18) scaling, highpass prefilter GF) and print what it holds.  Then the full
column reproduction (``scripts/reproduce_column.py``, all stages, about 3 minutes) into ``out/column/``.

Usage::

    python scripts/demo.py [--out DIR] [--summary-only]
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "datasets" / "column_identification.csv"


def preprocess_summary(path=LOG):
    """Load the log, apply the paper's preprocessing, and return a printable summary."""
    import sysid

    data = sysid.read_csv(path, inputs=["reflux_ratio", "acetic_acid_feed"], outputs=["x_MeAc", "x_H2O"],
                          time="time")
    L, R = sysid.paper.scaling()
    pre = sysid.highpass(sysid.scale(sysid.remove_means(data), output_scale=L, input_scale=R))
    lines = [f"Plant log {path.name}", data.summary(), "",
             "Channel statistics (physical units):"]
    for name, unit, x in zip(data.inputs + data.outputs, data.input_units + data.output_units,
                             np.hstack([data.u, data.y]).T):
        lines.append(f"  {name:<18s} [{unit:>7s}]  mean {x.mean():8.4f}  std {x.std():7.4f}  "
                     f"range {x.min():.4f} .. {x.max():.4f}")
    lines += ["", "After remove_means -> scale (eq. 18) -> highpass GF:", pre.summary(),
              "  scaled, filtered std: " + ", ".join(f"{n} {s:.3f}" for n, s in
                                                    zip(pre.inputs + pre.outputs,
                                                        np.hstack([pre.u, pre.y]).std(axis=0)))]
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(ROOT / "out" / "column"), help="output directory of the reproduction")
    p.add_argument("--summary-only", action="store_true", help="only load, preprocess and summarise the log")
    args = p.parse_args(argv)
    print(preprocess_summary())
    if args.summary_only:
        return 0
    print("\nColumn reproduction (scripts/reproduce_column.py, full run):")
    spec = importlib.util.spec_from_file_location("reproduce_column", ROOT / "scripts" / "reproduce_column.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["reproduce_column"] = mod
    spec.loader.exec_module(mod)
    return mod.main(["--out", args.out])


if __name__ == "__main__":
    sys.exit(main())
