"""``sysid gbn``: a GBN test schedule for a plant test, written as CSV (and optionally plotted).

Example (the paper's column: two inputs, 60 s sampling, settling time 8000 s)::

    sysid gbn --inputs 2 --samples 720 --dt 60 --settling-time 8000 \\
        --levels 2.45,2.55 0.095,0.105 --names reflux_ratio,acetic_acid_feed --units -,mol/s \\
        --seed 1 --start 2004-09-09T08:00 -o plan.csv --plot plan.png

The CSV has a first column ``time`` (ISO timestamps ``2004-09-09T08:00:00`` with ``--start``, else seconds from 0)
and one column per input headed ``name [unit]``; :func:`sysid.read_csv` reads it back (``time="time"``).
Levels that start with a minus sign must be attached with ``=``: ``--levels=-1,1`` or, one pair per input,
``--levels=-0.05,0.05;-0.005,0.005``.
"""
from __future__ import annotations

import numpy as np

from ._common import OutputSet, add_output_args, echo, split_names

__all__ = ["register", "run", "parse_levels"]


def parse_levels(items, n_inputs: int):
    """``["lo,hi", ...]`` (or ``"lo,hi;lo,hi"``) -> a pair or a list of pairs for :func:`sysid.gbn`."""
    if items is None:
        return (-1.0, 1.0)
    pairs = []
    for item in items:
        for part in str(item).split(";"):
            part = part.strip()
            if not part:
                continue
            fields = [f.strip() for f in part.split(",")]
            if len(fields) != 2:
                raise ValueError(f"--levels expects LO,HI pairs, got {part!r}")
            try:
                pairs.append((float(fields[0]), float(fields[1])))
            except ValueError:
                raise ValueError(f"--levels expects numbers LO,HI, got {part!r}") from None
    if not pairs:
        raise ValueError("--levels expects at least one LO,HI pair")
    if len(pairs) == 1:
        return pairs[0]
    if len(pairs) != n_inputs:
        raise ValueError(f"--levels gives {len(pairs)} pairs for {n_inputs} inputs: give one pair for all "
                         f"inputs or one per input")
    return pairs


def register(sub) -> None:
    from .._signals import GBN_RULES

    p = sub.add_parser("gbn", help="write a GBN test schedule (CSV)",
                       description="Generalised binary noise test schedule (Tulleken 1990) for a plant test: "
                       "independent GBN per input, switching designed from a settling time (Zhu: "
                       "E[T_sw] = T98/3), a mean switching time or a switching probability; every realisation "
                       "is checked and redrawn (sysid.gbn).  Levels with a leading minus sign: --levels=-1,1.")
    p.add_argument("--inputs", type=int, default=1, help="number of inputs (default 1)")
    p.add_argument("--samples", type=int, required=True, help="length of the test in samples")
    p.add_argument("--dt", type=float, default=1.0, help="sample time [s] (default 1)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--settling-time", type=float, help="process settling time T98 [s] (design rule: --rule)")
    g.add_argument("--mean-switch-time", type=float, help="mean switching time E[T_sw] [s]")
    g.add_argument("--p-switch", type=float, help="switching probability per sample, in (0, 1]")
    p.add_argument("--rule", choices=sorted(GBN_RULES), help="design rule with --settling-time (default zhu)")
    p.add_argument("--levels", nargs="+", metavar="LO,HI",
                   help="levels in physical units: one LO,HI pair for all inputs or one per input "
                   "(default -1,1)")
    p.add_argument("--min-hold", type=int, default=1, help="minimum run length in samples (default 1)")
    p.add_argument("--seed", type=int, help="random seed (the same seed gives the same schedule)")
    p.add_argument("--start", help="start time (ISO, e.g. 2004-09-09T08:00): timestamps instead of seconds")
    p.add_argument("--names", help="comma-separated input names (default u1,u2,...; not starting with =, +, - "
                                    "or @, which spreadsheets read as formulas)")
    p.add_argument("--units", help="comma-separated input units (default none; empty entries for none)")
    p.add_argument("--no-check", action="store_true", help="do not check and redraw realisations")
    p.add_argument("--max-tries", type=int, default=100, help="draws per input before giving up (default 100)")
    p.add_argument("--plot", help="also draw signals and spectra (theory against Welch) to this image file")
    add_output_args(p, help="schedule CSV to write")
    p.set_defaults(func=run)


def _channel_headers(args) -> list[str]:
    n = args.inputs
    names = split_names(args.names) if args.names is not None else [f"u{k + 1}" for k in range(n)]
    if len(names) != n:
        raise ValueError(f"--names gives {len(names)} names for {n} inputs")
    if len(set(names)) != n or "time" in names:
        raise ValueError(f"--names must be distinct and not 'time', got {names!r}")
    for nm in names:
        if any(c in nm for c in ",[]\"\n"):
            raise ValueError(f"--names entries must not contain commas, brackets or quotes, got {nm!r}")
        if nm[0] in "=+-@" or not nm.isprintable():
            raise ValueError(f"--names entries must be printable and not start with =, +, - or @ (a spreadsheet "
                             f"would read the CSV header as a formula), got {nm!r}")
    if args.units is None:
        units = [""] * n
    else:
        units = [u.strip() for u in args.units.split(",")]
        if len(units) != n:
            raise ValueError(f"--units gives {len(units)} units for {n} inputs (use empty entries for none)")
        for un in units:
            if any(c in un for c in ",[]\"\n"):
                raise ValueError(f"--units entries must not contain commas, brackets or quotes, got {un!r}")
    return [f"{nm} [{un}]" if un else nm for nm, un in zip(names, units)]


def _time_column(n: int, dt: float, start: str | None):
    import pandas as pd

    if start is None:
        return np.arange(n) * dt
    try:
        t0 = pd.Timestamp(start)
    except (ValueError, TypeError):
        raise ValueError(f"--start must be an ISO timestamp like 2004-09-09T08:00, got {start!r}") from None
    if t0 is pd.NaT:
        raise ValueError(f"--start must be an ISO timestamp like 2004-09-09T08:00, got {start!r}")
    stamps = t0 + pd.to_timedelta(np.arange(n) * dt, unit="s")
    whole = float(dt).is_integer() and t0.microsecond == 0 and t0.nanosecond == 0
    fmt = "%Y-%m-%dT%H:%M:%S" if whole else "%Y-%m-%dT%H:%M:%S.%f"
    if stamps.tz is not None:
        fmt += "%z"
    return stamps.strftime(fmt)


def _plot(u, design, levels, headers, args, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import scipy.signal

    from .._signals import gbn_spectrum

    n, m = u.shape
    fig, axes = plt.subplots(m + 1, 1, figsize=(8, 2.2 * m + 3.5))
    t = np.arange(n) * args.dt
    scale = 3600.0 if t[-1] > 4 * 3600 else 1.0
    for j in range(m):
        axes[j].step(t / scale, u[:, j], where="post", color=f"C{j}")
        axes[j].set_ylabel(headers[j] if headers[j].endswith("]") else f"{headers[j]} [level units]")
    axes[m - 1].set_xlabel("time [h]" if scale > 1 else "time [s]")
    axes[0].set_title(design.summary(), fontsize=8)
    nper = int(min(n, 256))
    for j in range(m):
        lo, hi = levels[j]
        f, pxx = scipy.signal.welch(u[:, j] - 0.5 * (lo + hi), fs=1.0 / args.dt, nperseg=nper)
        w = 2 * np.pi * f[1:]
        axes[m].loglog(w, pxx[1:] / 2.0, color=f"C{j}", alpha=0.6, label=f"{headers[j]}: Welch")
        axes[m].loglog(w, gbn_spectrum(w, design.p_switch, args.dt, 0.5 * (hi - lo), min_hold=design.min_hold),
                       color=f"C{j}", ls="--", label=f"{headers[j]}: theory")
    axes[m].set_xlabel("frequency [rad/s]")
    axes[m].set_ylabel("spectrum, two-sided [unit^2 s/rad]")
    axes[m].legend(fontsize=8)
    fig.tight_layout()
    out.save_figure(args.plot, fig)


def run(args) -> int:
    import pandas as pd

    from .._signals import _levels, gbn, gbn_design
    from .._util import check_int

    with OutputSet(force=args.force) as out:
        out.add(args.output, "-o")
        out.add(args.plot, "--plot", figure=True)  # all outputs checked before any work
        n_inputs = check_int("--inputs", args.inputs, minimum=1)
        check_int("--samples", args.samples, minimum=1)
        headers = _channel_headers(args)
        levels = parse_levels(args.levels, n_inputs)
        design = gbn_design(p_switch=args.p_switch, mean_switch_time=args.mean_switch_time,
                            settling_time=args.settling_time, dt=args.dt, min_hold=args.min_hold, rule=args.rule)
        time_col = _time_column(args.samples, args.dt, args.start)
        u = gbn(args.samples, n_inputs, p_switch=design.p_switch, dt=args.dt, levels=levels,
                min_hold=args.min_hold, rng=args.seed, check=not args.no_check, max_tries=args.max_tries)
        frame = pd.DataFrame(u, columns=headers)
        frame.insert(0, "time", time_col)
        frame.to_csv(out.temp(args.output), index=False)
        if args.plot is not None:
            _plot(u, design, _levels(levels, n_inputs), headers, args, out)
    echo(design.summary())
    for j in range(n_inputs):
        n_sw = int(np.count_nonzero(np.diff(u[:, j]) != 0))
        echo(f"  {headers[j]}: {n_sw} switches (expected {design.expected_switches(args.samples):.1f}), "
             f"mean run {args.samples / (n_sw + 1) * args.dt:.6g} s")
    echo(f"wrote {args.output}" + (f" and {args.plot}" if args.plot else ""))
    return 0
