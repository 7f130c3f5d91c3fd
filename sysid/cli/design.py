"""``sysid design qparam|pi``: robust controller design from a model file and an uncertainty weight.

* ``sysid design qparam reduced.json --weight weight.json -o k0.json`` -- the best controller under the
  specifications (:func:`design.qparam_design`, paper section 2 and Table 1): FOH ISE to unit set-point steps,
  ``|u| <= u_max`` on the whole time grid, robust stability ``max sigma(T)|l| < 1``.
* ``sysid design pi reduced.json --k0 k0.json --weight weight.json -o pi.json`` -- the PI controller that behaves
  like K0 (:func:`design.reduce_pi`, paper section 3), optionally evaluated beside another controller
  (``--reference``: a model file, or ``paper`` for the column study's printed PI).

Models are read with :func:`sysid.load_model` (physical units); the plant may be SISO or MIMO, continuous or
sampled (a sampled model is designed on its continuous-time equivalent, with every frequency below ``pi / dt``).
The specifications hold on the scaled loop ``Gs = L G R`` with the file's own scaling ``(L, R)`` (eq. 18;
``docs/method.md`` §1, convention B), or ``--scaling none``, or ``--scaling paper`` (the column's 2x2 scaling; an
error for any other plant size).  Dead times stored in the model file (``io_delay``) are included as Padé
approximations (``--dead-time pade``, default) or left out (``--dead-time ignore``, e.g. when the weight covers
them).  Controllers are written with :func:`sysid.save_model` in physical units (errors -> inputs); the figures of
the design, with the grids used, go to the file's ``meta.design`` and are printed.  The weight is a
``sysid.weight/1`` file (:func:`sysid.load_weight`) or ``--delay-weight THETA`` (Lundström's 3rd-order weight for
a delay up to THETA seconds); both together are superposed by ``l = l_file + l_delay``.

Grids (``docs/method.md`` §12.2, §13.1; :func:`design.design_grids`): by default they follow the plant's time
scales; ``--preset paper`` gives the column study's Table 1 values; the grid options override single values.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import OutputSet, add_output_args, echo, reading

_GRID_RULE = (
    "Default grids follow the plant (--preset plant). Let w_lo be the smaller of the plant's slowest pole "
    "magnitude and the frequency where |l| reaches 1, and w_hi the largest of its fastest pole magnitude, 1/(dead "
    "time) and that frequency (all at most pi/dt for a sampled model). Then the set-point steps run over 10 (1/w_lo + dead time) s with a step of 1/(5 w_hi) (201 to 4001 "
    "points; the reported checks use a grid 10 times finer), the Youla basis poles lie on [w_lo, 10 w_hi], the "
    "design and fit frequencies on [w_lo/10, 10 w_hi] and the dense robust-stability check on [w_lo/1000, "
    "1000 w_hi] (extended when its largest value falls on an end). --preset paper uses the column study's "
    "Table 1 instead: 0..30000 s on 3001 points, 50 frequencies on [1e-4, 0.1] rad/s, basis poles on "
    "[1e-6, 0.1] rad/s, dense check on [1e-6, 10] rad/s. The grids used are printed and stored in the output "
    "file.")


def _common_args(p):
    p.add_argument("model", help="plant model file (sysid.model/1 JSON, physical units; SISO or MIMO, continuous "
                                 "or sampled)")
    p.add_argument("--weight", help="uncertainty weight file l_Delta (sysid.weight/1 JSON)")
    p.add_argument("--delay-weight", type=float, metavar="THETA",
                   help="add Lundström's 3rd-order weight for an uncertain delay up to THETA seconds")
    p.add_argument("--scaling", choices=["file", "paper", "none"], default="file",
                   help="loop scaling (eq. 18): the model file's L, R (default; none if the file has none), "
                        "the column study's 2x2 scaling (2x2 plants only), or none")
    p.add_argument("--dead-time", choices=["pade", "ignore"], default="pade",
                   help="dead times stored in the model file (io_delay): include them as Padé approximations "
                        "(default) or leave them out of the design model (cover them with the weight instead)")
    p.add_argument("--pade-order", type=int, default=3, help="order of each Padé approximation (default 3)")
    p.add_argument("--preset", choices=["plant", "paper"],
                   help="where the default grids come from: the plant's time scales (default) or the column "
                        "study's Table 1")
    p.add_argument("--u-max", type=float, default=2.0, help="bound on |u| for unit set-point steps (default 2)")
    p.add_argument("--coupling-weight", type=float, default=0.5, help="ISE weight of the coupling (default 0.5)")
    p.add_argument("--margin", type=float, default=0.02, help="design for sigma(T)|l| <= 1 - margin")
    p.add_argument("--t-final", type=float, help="horizon of the set-point steps [s] (default: from the grids)")
    p.add_argument("--n-t", type=int, help="points of the step-response time grid (default: from the grids)")
    p.add_argument("--omega-min", type=float, help="lowest design / fit frequency [rad/s] (default: from the grids)")
    p.add_argument("--omega-max", type=float, help="highest design / fit frequency [rad/s] (default: from the grids)")
    p.add_argument("--n-omega", type=int, help="number of design / fit frequencies (default: from the grids)")
    p.add_argument("--plot", help="write the set-point step responses (paper Fig. 7 style; PNG, PDF, SVG)")
    add_output_args(p, help="controller model file (JSON, sysid.model/1)")


def register(sub) -> None:
    p = sub.add_parser("design", help="robust controller design (Q-parametrisation, PI reduction)",
                       description="Robust controller design from a model and an uncertainty weight: the best "
                                   "controller under the specifications (qparam) and the PI that behaves like it "
                                   "(pi).")
    s = p.add_subparsers(dest="design_command", metavar="STEP")
    s.required = True
    q = s.add_parser("qparam", help="multiobjective design with a finite-dimensional Youla parameter (stable plant)",
                     description="The best controller under the specifications: ISE of unit set-point steps, "
                                 "|u| <= u_max, robust stability sigma(T)|l| < 1 (stable plants).",
                     epilog=_GRID_RULE)
    _common_args(q)
    q.add_argument("--method", choices=["sdp", "cuts"], default="sdp",
                   help="robust stability as exact SDP constraints or the paper's sequence of QPs with cuts")
    q.add_argument("--nb", type=int, help="basis functions per Q element (default 16, as in Table 1)")
    q.add_argument("--w-min", type=float, help="slowest basis pole [rad/s] (default: from the grids)")
    q.add_argument("--w-max", type=float, help="fastest basis pole [rad/s] (default: from the grids)")
    q.add_argument("--eps", type=float, help="pole of the near-integrator 1/(s+eps) (default: from the grids)")
    q.add_argument("--integral-action", action="store_true", help="impose Q(0) = G(0)^-1 (S(0) = 0)")
    q.add_argument("--solver", help="cvxpy solver (default CLARABEL)")
    q.set_defaults(func=run_qparam)
    r = s.add_parser("pi", help="PI controller by frequency-response approximation of K0",
                     description="The PI controller K(s) = Kp + Ki/s that behaves like K0 in the closed loop.",
                     epilog=_GRID_RULE + " Without --preset, the grids stored in the K0 file (by 'sysid "
                                         "design qparam') are used, with any grid options applied.")
    _common_args(r)
    r.add_argument("--k0", required=True, help="the high-order controller file (from 'sysid design qparam')")
    r.add_argument("--weights", choices=["paper", "none"], default="paper",
                   help="fit weights Wu = S0 G, Wy = S0 (paper eq. 15) or none")
    r.add_argument("--stability", choices=["enns", "direct", "none"], default="enns",
                   help="Enns' condition where a PI can meet it (default), direct certification only, or none")
    r.add_argument("--refine", choices=["auto", "yes", "no"], default="auto",
                   help="refine the PI on the closed-loop criteria (auto: when Enns or a specification fails)")
    r.add_argument("--reference",
                   help="controller evaluated the same way for comparison: a model file, 'paper' (the column "
                        "study's PI, eq. 22; 2x2 plants only) or 'none' (default: 'paper' with --preset paper, "
                        "else none)")
    r.set_defaults(func=run_pi)


def _outputs(args) -> OutputSet:
    """The run's outputs, checked before any work (the input files are the model, weight, K0 and reference)."""
    reference = getattr(args, "reference", None)
    inputs = [args.model, getattr(args, "weight", None), getattr(args, "k0", None),
              reference if reference and reference.lower() not in ("paper", "none") else None]
    if args.weight and Path(args.weight).suffix.lower() not in (".json", ".mat"):
        raise ValueError(f"--weight {args.weight!r}: a weight file ends in .json or .mat (sysid.weight/1)")
    out = OutputSet(force=args.force, inputs=inputs)
    try:
        out.add(args.output, "-o")
        out.add(args.plot, "--plot", figure=True)
    except BaseException:
        out.discard()
        raise
    return out


def _dims(n: int, what: str) -> str:
    return f"{n} {what}{'s' if n != 1 else ''}"


def _plant_and_scaling(args):
    """The plant as stored, its file information and the scaling (checked against the plant's dimensions)."""
    from .. import paper
    from .._modelio import load_model

    with reading(args.model, "model file"):
        plant, info = load_model(args.model, info=True)
    ny, nu = plant.noutputs, plant.ninputs
    if args.scaling == "paper":
        L, R = paper.scaling()
        if L.shape[0] != ny or R.shape[0] != nu:
            raise ValueError(f"--scaling paper is the column study's scaling for {_dims(L.shape[0], 'output')} and "
                             f"{_dims(R.shape[0], 'input')} (eq. 18), but the plant in {args.model} has "
                             f"{_dims(ny, 'output')} and {_dims(nu, 'input')}; use --scaling file or --scaling none")
        scaling = (L, R)
    elif args.scaling == "none":
        scaling = None
    else:
        L, R = info.get("output_scale"), info.get("input_scale")
        if L is None or R is None:
            scaling = None
        else:
            L, R = np.atleast_2d(np.asarray(L, float)), np.atleast_2d(np.asarray(R, float))
            if L.shape != (ny, ny) or R.shape != (nu, nu):
                raise ValueError(f"the scaling stored in {args.model} (L {L.shape[0]}x{L.shape[1]}, R "
                                 f"{R.shape[0]}x{R.shape[1]}) does not match its plant ({_dims(ny, 'output')}, "
                                 f"{_dims(nu, 'input')}: expected L {ny}x{ny} and R {nu}x{nu}); use "
                                 f"--scaling none or fix the file")
            scaling = (L, R)
    return plant, info, scaling


def _with_pade(G, delay, order: int):
    """``G_ij(s) * pade(delay_ij)`` element by element (a continuous transfer matrix)."""
    import control

    Gt = G if isinstance(G, control.TransferFunction) else control.tf(G)
    ny, nu = Gt.noutputs, Gt.ninputs
    nums = [[None] * nu for _ in range(ny)]
    dens = [[None] * nu for _ in range(ny)]
    for i in range(ny):
        for j in range(nu):
            g = control.tf(Gt.num[i][j], Gt.den[i][j])
            if not isinstance(G, control.TransferFunction):
                g = control.minreal(g, verbose=False)
            if delay[i, j] > 0:
                g = g * control.tf(*control.pade(float(delay[i, j]), order))
            nums[i][j] = np.atleast_1d(np.asarray(g.num[0][0], float))
            dens[i][j] = np.atleast_1d(np.asarray(g.den[0][0], float))
    return control.tf(nums, dens, inputs=list(G.input_labels), outputs=list(G.output_labels), name=G.name)


def _design_plant(args, plant, info, weight):
    """(design model, plant-derived grids, notes): continuous model with the file's dead times per --dead-time."""
    import design
    from design._lti import check_plant

    if args.pade_order < 1:
        raise ValueError(f"--pade-order must be >= 1, got {args.pade_order}")
    delay = np.asarray(info.get("io_delay") if info.get("io_delay") is not None else
                       np.zeros((plant.noutputs, plant.ninputs)), float)
    has_delay = bool(np.any(delay > 0))
    notes = []
    G = plant
    if plant.isdtime(strict=True):
        G, _ = check_plant("plant", plant)
        notes.append(f"the plant is sampled (dt = {float(plant.dt):g} s): designed on its continuous-time "
                     f"equivalent, frequencies up to pi/dt = {np.pi / float(plant.dt):.4g} rad/s")
    if has_delay and args.dead_time == "pade":
        G = _with_pade(G, delay, args.pade_order)
        notes.append(f"the file's dead times (up to {delay.max():.4g} s) are included as order-{args.pade_order} "
                     f"Padé approximations (--dead-time ignore leaves them out)")
    elif has_delay:
        notes.append(f"the file's dead times (up to {delay.max():.4g} s) are NOT in the design model "
                     f"(--dead-time ignore); make sure the weight covers them (e.g. --delay-weight)")
    grids = design.design_grids(plant, weight, dead_time=delay if has_delay else None)
    return G, grids, notes


def _grids(args, plant_grids, stored=None, *, basis=False):
    """The grids of this run: the preset (or the K0 file's), with the grid options applied."""
    import design

    options = [args.t_final, args.n_t, args.omega_min, args.omega_max, args.n_omega]
    if basis:
        options += [args.nb, args.w_min, args.w_max, args.eps]
    if args.preset == "paper":
        g = design.PAPER_TABLE1
    elif args.preset is None and stored is not None:
        g = stored
    else:
        g = plant_grids
    if plant_grids.omega_limit is not None and g.omega_limit is None:
        g = g.replace(omega_limit=plant_grids.omega_limit)
    if all(v is None for v in options):
        return g
    changes = dict(t_final=args.t_final, n_t=args.n_t, omega=(args.omega_min, args.omega_max, args.n_omega))
    if basis:
        changes.update(nb=args.nb, w_min=args.w_min, w_max=args.w_max, eps=args.eps)
    return g.replace(**changes)


def _weight(args):
    import control

    from .._delay import delay_weight

    parts = []
    if args.weight:
        from .._weights import load_weight

        with reading(args.weight, "weight file"):
            parts.append(load_weight(args.weight))
    if args.delay_weight is not None:
        parts.append(delay_weight(args.delay_weight, 3))
    if not parts:
        return None
    w = parts[0]
    for extra in parts[1:]:
        w = control.parallel(w, extra)
    return w


def _save(path, args, controller, plant_info, meta):
    from .._data import jsonable
    from .._modelio import save_model

    in_units = list(plant_info.get("output_units") or [])
    out_units = list(plant_info.get("input_units") or [])
    kw = {}
    if len(in_units) == controller.ninputs:
        kw["input_units"] = in_units
    if len(out_units) == controller.noutputs:
        kw["output_units"] = out_units
    save_model(path, controller, meta={"design": jsonable(meta)}, force=True, **kw)


def run_qparam(args) -> int:
    with _outputs(args) as out:
        _qparam(args, out)
    echo(f"wrote {args.output}" + (f" and {args.plot}" if args.plot else ""))
    return 0


def _qparam(args, out) -> None:
    import design

    plant, info, scaling = _plant_and_scaling(args)
    W = _weight(args)
    G, plant_grids, notes = _design_plant(args, plant, info, W)
    grids = _grids(args, plant_grids, basis=True)
    for n in notes:
        echo(f"note: {n}")
    echo(f"designing K0 for the {G.noutputs}x{G.ninputs} plant {args.model} (a convex programme; this can take a "
         "while) ...", flush=True)
    res = design.qparam_design(
        G, weight=W, scaling=scaling, u_max=args.u_max, coupling_weight=args.coupling_weight,
        margin=args.margin, method=args.method, solver=args.solver, integral_action=args.integral_action,
        preset=grids)
    echo(res.summary())
    if args.plot:
        ax = res.plot()
        out.save_figure(args.plot, ax.flat[0].figure)
    meta = res.as_dict()
    meta["check"] = res.check.as_dict()
    meta["plant_file"] = str(args.model)
    meta["notes"] = notes
    _save(out.temp(args.output), args, res.controller, info, meta)


def run_pi(args) -> int:
    with _outputs(args) as out:
        _pi(args, out)
    echo(f"wrote {args.output}" + (f" and {args.plot}" if args.plot else ""))
    return 0


def _pi(args, out) -> None:
    import design

    from .. import paper
    from .._modelio import load_model

    plant, info, scaling = _plant_and_scaling(args)
    W = _weight(args)
    G, plant_grids, notes = _design_plant(args, plant, info, W)
    with reading(args.k0, "controller file (--k0)"):
        K0, k0_info = load_model(args.k0, info=True)
    stored = None
    g_meta = ((k0_info.get("meta") or {}).get("design") or {}).get("grids")
    if g_meta:
        try:
            stored = design.DesignGrids.from_dict(g_meta)
        except ValueError:
            stored = None
    grids = _grids(args, plant_grids, stored)
    reference = args.reference if args.reference is not None else ("paper" if args.preset == "paper" else "none")
    ref = None
    if reference == "paper":
        ref = paper.pi_controller()
        if ref.ninputs != plant.noutputs or ref.noutputs != plant.ninputs:
            raise ValueError(f"--reference paper is the column study's {ref.noutputs}x{ref.ninputs} PI (eq. 22), "
                             f"but the plant in {args.model} has {_dims(plant.noutputs, 'output')} and "
                             f"{_dims(plant.ninputs, 'input')}; pass a controller file of matching size or "
                             f"--reference none")
    elif reference != "none":
        with reading(reference, "controller file (--reference)"):
            ref = load_model(reference)
    refine = {"auto": "auto", "yes": True, "no": False}[args.refine]
    for n in notes:
        echo(f"note: {n}")
    echo(f"reducing K0 to a PI controller for the {G.noutputs}x{G.ninputs} plant {args.model} ...", flush=True)
    res = design.reduce_pi(G, K0, weight=W, scaling=scaling, weights=args.weights,
                           stability=args.stability, refine=refine, u_max=args.u_max,
                           coupling_weight=args.coupling_weight, margin=args.margin, reference=ref,
                           preset=grids)
    echo(res.summary())
    if args.plot:
        ax = res.plot()
        out.save_figure(args.plot, ax.flat[0].figure)
    meta = res.as_dict()
    meta["plant_file"] = str(args.model)
    meta["k0_file"] = str(args.k0)
    meta["notes"] = notes
    _save(out.temp(args.output), args, res.controller, info, meta)
