"""`tsdtm optimize-design`: design optimisation of the ring (tsdtm_drake/optimize/design/)."""

from __future__ import annotations

import math
import sys

from tsdtm_drake.cli.contract import OUT, PROG, _family, _family_option, _finite_float, _int, _print_json, load_catalog
from tsdtm_drake.errors import InputError

INFEASIBLE_LINE = "no design meets the requirements"  # the exit-3 line of an infeasible problem


def _count(value: int | None, option: str, low: int) -> None:
    if value is not None and value < low:
        raise InputError(option, f"must be an integer >= {low}, got {value}")


def _positive(value: float | None, option: str, unit: str) -> None:
    if value is not None and not value > 0:
        raise InputError(option, f"must be > 0 {unit}, got {value:g}")


def _no_design(text: str, status: dict, as_json: bool) -> None:
    """An infeasible problem: the status object (--json) or nothing on stdout, one line on stderr, exit 3."""
    if as_json:
        _print_json(status)
    print(f"{PROG}: {INFEASIBLE_LINE}: {text}", file=sys.stderr)
    raise SystemExit(3)


DESIGN_FILES = ("design.json", "design_table.md", "design_table.csv", "design_convergence.png", "design_pareto.png", "design_pareto.json",
                "design_pareto.csv", "design_optimum.sdf", "design_optimum_modes.html",
                "design_reliability.png")  # what `optimize-design -o` owns in its folder


def _design_problem(args, cfg, kind: str, units: list[int], mats: list[str]) -> dict:
    """What optimize-design was asked (SI): the problem, the candidate units and materials, the requirements and the models;
    with the optimum's own `design` (a Pareto point's, per point) it records the design design.json is about."""
    from tsdtm_drake.outputs.io import strict

    return strict({"problem": args.problem, "kind": kind, "method": args.method, "units": list(units), "materials": list(mats),
                   "f_min_hz": cfg.requirements.f_min_hz if args.f_min is None else args.f_min, "mass_budget_kg": args.mass_budget,
                   "boundary": cfg.requirements.boundary if args.boundary is None else args.boundary, "fix_geometry": args.fix_geometry,
                   "segments": args.segments, "refine_segments": args.refine_segments, "verify_segments": args.verify_segments,
                   "space": args.space if args.method == "surrogate" else None})


def cmd_optimize_design(args) -> None:
    """Exit 0 with a design, 2 for bad input, 3 when no design meets the requirements (one line naming the binding one)."""
    from tsdtm_drake import progress
    from tsdtm_drake.optimize.design import sweeps
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.refine import Route
    from tsdtm_drake.optimize.design.sqp import Problem
    from tsdtm_drake.outputs.io import check_output_dir, result_dir

    fam, new_design = _sized_family(args)
    default_family = fam.name == load_catalog().defaults.topology
    if not default_family and (args.method != "model" or args.reliability is not None):
        raise InputError("--family", f"the {fam.label} ({fam.name}) is sized by --method model without --reliability: the surrogate "
                                     "and the reliability-based design are set up for the TSDTM's groups and inputs")
    cfg = load_design_config()
    # every input is checked before the optimisation, each naming its own option; nothing is written until the end
    units = sweeps.parse_units(args.units, args.units_range, cfg.defaults.units)
    _positive(args.f_min, "--f-min", "Hz")
    _positive(args.mass_budget, "--mass-budget", "kg")
    _count(args.segments, "--segments", 1)
    _count(args.refine_segments, "--refine-segments", 0)
    _count(args.verify_segments, "--verify-segments", 0)
    _count(args.samples, "--samples", 4)
    reliability = _reliability_inputs(args)
    f_list = _f_sweep(args.f_sweep) if args.problem == "pareto" else None
    kind = "min-mass" if args.problem == "pareto" else args.problem
    problem = Problem(kind, args.f_min, args.mass_budget, args.fix_geometry)
    mats = sweeps.candidate_materials(args.materials, load_catalog().defaults.material)
    if args.output is not None:
        check_output_dir(args.output, OUT)
    if args.method == "surrogate":
        from tsdtm_drake.optimize.design import surrogate

        with progress.using(progress.Reporter()):
            out = surrogate.run(units[0], f_min=args.f_min, samples=args.samples, scheduler=args.scheduler, segments=args.segments,
                                verify_segments=args.verify_segments, show_progress=not args.json, space=args.space)
        result, rows, history, pareto, best = out["result"], out["rows"], out["history"], None, None
    elif args.problem == "pareto":
        route = Route.from_config(cfg, problem, args.refine_segments, args.verify_segments, cfg.defaults.pareto_max_corrections)
        geometry = (tuple(new_design(units[0]).baseline()[:2])
                    if args.fix_geometry else None)
        result = {"problem": "pareto", "geometry": "fixed" if geometry else "free", "verify_segments": route.verify_segments, "points": []}
        with progress.using(progress.Reporter()), \
                progress.current().stage("Pareto points", total=len(units) * len(f_list), unit="point") as st:
            def on_point(row: dict, s) -> None:
                result["points"].append({**row, **(s.as_dict() if s is not None else {})})
                st.advance(note=f"N = {row['units']}, f_min {row['f_min_hz']:g} Hz: " +
                           (f"{row['mass_kg']:.2f} kg" if "mass_kg" in row else "infeasible"))

            pareto_rows, pareto = sweeps.pareto_sweep(units, f_list, new_design,
                                                      route, geometry=geometry, on_point=on_point)
        rows, history, best = [], None, None
    else:
        from tsdtm_drake.optimize.design.paper import paper_designs, solution_row

        def make(n, mat):
            return new_design(n, mat)

        route = Route.from_config(cfg, problem, args.refine_segments, args.verify_segments)
        with progress.using(progress.Reporter()):
            best, per_mat = sweeps.best_over_materials(mats, units, make, route)
        per = {m: {str(n): s.as_dict() for n, s in per_n.items()} for m, per_n in per_mat.items()}
        if best is None:
            cands = [(m, n, s) for m, per_n in per_mat.items() for n, s in per_n.items()]
            if len(cands) == 1:  # one candidate: its own line, naming the binding requirement first
                text, status = cands[0][2].message, cands[0][2].as_dict()
            else:
                text = "; ".join(f"{m + ', ' if len(mats) > 1 else ''}N = {n}: {s.message}" for m, n, s in cands)
                status = {"problem": kind, "status": "infeasible", "message": text, "per_material" if len(mats) > 1 else "per_units":
                          per if len(mats) > 1 else per[mats[0]]}
            _no_design(text, status, args.json)
        result = best.as_dict()
        result["per_units"] = per[best.material]
        if len(mats) > 1:
            result["per_material"] = per
        rows = (paper_designs(args.segments) if default_family else []) + [solution_row("optimum", best)]
        history, pareto = best.history, None
        if reliability is not None:
            with progress.using(progress.Reporter()):
                best, result, figure = _reliability_design(args, cfg, route, best, result, reliability)
            rows.append(solution_row(f"reliability-based optimum (P >= {args.reliability:g})", best))
            history = best.history
    result["design_problem"] = _design_problem(args, cfg, kind, units, mats)
    if args.output is not None:
        from tsdtm_drake.outputs.design import write_design_outputs, write_optimum_model, write_pareto

        f_req = cfg.requirements.f_min_hz if args.f_min is None else args.f_min
        title = (f"SQP convergence: {args.problem}, N = {best.units}, {best.material}" if best is not None else None)
        with result_dir(args.output, OUT, owns=DESIGN_FILES) as tmp:
            write_design_outputs(tmp, result, rows, history, pareto if args.problem != "pareto" else None, f_min=f_req, title=title)
            if args.problem == "pareto":
                write_pareto(pareto_rows, tmp / "design_pareto.csv", tmp / "design_pareto.png")
            if reliability is not None:
                from tsdtm_drake.outputs.design_reliability import reliability_figure

                reliability_figure(*figure, tmp / "design_reliability.png", args.reliability)
            if best is not None:
                spatial = fam.name in load_catalog().spatial  # its mode recording needs the planar Mechanism: the SDF only
                write_optimum_model(tmp, new_design(best.units, best.material), best.v, record=not (args.no_recording or spatial))
    if args.json:
        _print_json(result)
    elif args.problem == "pareto":
        for p in result["points"]:
            k = p.get("verified_segments")
            got = (f"{p['mass_kg']:.2f} kg, converged f1 {p['verified_frequency_hz']:.5f} Hz (from k = {k})" if "mass_kg" in p
                   else p.get("infeasible", ""))
            print(f"N = {p['units']}, f_min {p['f_min_hz']:g} Hz: " + got)
    else:
        from tsdtm_drake.outputs.io import json_text

        keys = ("problem", "status", "status_note", "design", "frequency_hz", "mass_kg", "solver_status", "active_constraints")
        print(json_text({k: result.get(k) for k in keys if k in result}, indent=1))


def _sized_family(args):
    """(the family, units -> its design model) of --family: a planar family the optimiser can size (RingDesign) or the spatial double
    ring (optimize/design/double_ring.py); one that cannot be sized is refused naming --family."""
    from types import SimpleNamespace

    from tsdtm_drake.optimize.design.model import RingDesign

    cat = load_catalog()
    name = getattr(args, "family", None) or cat.defaults.topology
    if name in cat.spatial:
        from tsdtm_drake.optimize.design.double_ring import FAMILY, double_ring_design

        if name != FAMILY:
            raise InputError("--family", f"no design model for the spatial family '{name}'")
        block = cat.spatial[name]["family"]
        opt = block["optimizer"]
        fam = SimpleNamespace(name=name, label=block["label"], sizable=bool(opt["sizable"]), sizable_why=opt.get("why", ""))
        if (args.boundary or "cantilever") != "cantilever":
            raise InputError("--boundary", f"the {fam.label}'s structural model is cantilevered at its base corner (structure/double_ring.py)")

        def new_design(n: int, mat: str | None = None):
            return double_ring_design(n, segments=args.segments, material=mat)
    else:
        fam = _family(args)

        def new_design(n: int, mat: str | None = None):
            return RingDesign(n, args.segments, boundary=args.boundary, material_name=mat, family=fam.name)
    if not fam.sizable:
        raise InputError("--family", f"the design optimiser cannot size the {fam.label} ({fam.name}): {fam.sizable_why}")
    return fam, new_design


def _reliability_inputs(args):
    """--reliability P: checked (0 < P < 1, min-mass on the model) with the uncertain inputs (data/uncertainty.json) before any
    work; None without it."""
    if args.reliability is None:
        if args.reliability_samples is not None:
            raise InputError("--reliability-samples", "needs --reliability")
        return None
    if not 0.0 < args.reliability < 1.0:
        raise InputError("--reliability", f"must be a probability strictly between 0 and 1, got {args.reliability:g}")
    if args.problem != "min-mass" or args.method != "model":
        raise InputError("--reliability", "needs --problem min-mass and --method model")
    if (args.boundary or "cantilever") != "cantilever":
        raise InputError("--reliability", "is implemented for the cantilevered ring (--boundary cantilever)")
    _count(args.reliability_samples, "--reliability-samples", 100)
    from tsdtm_drake.uncertainty.design_reliability import scatter_of
    from tsdtm_drake.uncertainty.inputs import load_inputs

    inputs = load_inputs()
    return inputs, *scatter_of(inputs)


def _reliability_design(args, cfg, route, det, det_result: dict, reliability):
    """The reliability-based optimum from the deterministic one `det` (optimize/design/rbdo.py) and its Monte Carlo check:
    (its Solution, the result, the figure's data). An infeasible one is exit 3 like a deterministic one."""
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.optimize.design.rbdo import solve_reliability
    from tsdtm_drake.optimize.design.sqp import Problem
    from tsdtm_drake.uncertainty.design_reliability import mc_check

    inputs, scatter, angle_std = reliability
    k = route.refine_segments or (cfg.segments.optimise if args.segments is None else args.segments)
    k_ver = route.verify_segments or k
    design = RingDesign(det.units, k, boundary=args.boundary, material_name=det.material)
    f_req = cfg.requirements.f_min_hz if args.f_min is None else args.f_min
    problem = Problem("min-mass", args.f_min, fix_geometry=True, reliability=args.reliability, scatter=scatter, angle_std=angle_std)
    sol = solve_reliability(design, problem, det.v, verify_segments=k_ver)
    if sol.infeasible:
        _no_design(sol.message, sol.as_dict(), args.json)
    rc = cfg.reliability
    n = rc.mc_samples if args.reliability_samples is None else args.reliability_samples
    mc = mc_check(design, sol.v, inputs, f_req, n, rc.seed, rc.check_samples, k_ver, show_progress=not args.json)
    figure = None
    if args.output is not None:  # the deterministic optimum's distribution beside it (same samples)
        mc_det = mc_check(design, det.v, inputs, f_req, n, rc.seed, 0, k_ver, show_progress=not args.json)
        figure = ({"mass_kg": det.responses.mass, "mc": mc_det}, {"mass_kg": sol.responses.mass, "mc": mc}, f_req)
    m_det = det.responses.mass
    lo, hi = mc["p_meets_f_min_ci95"]
    result = {**sol.as_dict(), "reliability_target": args.reliability, "p_meets_f_min": mc["p_meets_f_min"], "p_meets_f_min_ci95": [lo, hi],
              "meets_reliability": hi >= args.reliability, "f1_mean_hz": mc["f1_mean_hz"], "f1_std_hz": mc["f1_std_hz"],
              "f1_first_order": mc["first_order"], "mass_penalty_kg": sol.responses.mass - m_det, "mass_penalty_rel": sol.responses.mass / m_det - 1,
              "deterministic": {k_: det_result[k_] for k_ in ("status", "design", "mass_kg", "frequency_hz") if k_ in det_result},
              "reliability_mc": {k_: v for k_, v in mc.items() if k_ != "f1_hz"}}
    result["per_units"] = det_result.get("per_units")
    return sol, result, figure


def _f_sweep(text: str | None) -> list[float]:
    """--f-sweep: comma-separated frequencies (Hz); None: design.json's defaults.f_sweep_hz."""
    if text is None:
        from tsdtm_drake.optimize.design.config import load_design_config

        return list(load_design_config().defaults.f_sweep_hz)
    try:
        f = [float(x) for x in text.split(",")]
    except ValueError:
        raise InputError("--f-sweep", f"must be comma-separated frequencies in Hz, got '{text}'") from None
    if not f or not all(math.isfinite(x) and x > 0 for x in f):
        raise InputError("--f-sweep", f"every frequency must be finite and > 0 Hz, got '{text}'")
    return f


def _add_optimize_design(sub) -> None:
    o = sub.add_parser("optimize-design", help="SQP (SNOPT) design optimisation of the ring on the structural model, or via a neural surrogate",
                       epilog=f"exit status: 0 a design, 2 bad input (one line naming the option), 3 {INFEASIBLE_LINE} (one line naming "
                              "the binding requirement; with --json the status object on stdout), 130 interrupted. Defaults: "
                              "tsdtm_drake/data/design.json.")
    _family_option(o, help_extra="; only a family the optimiser can size", spatial=True)
    o.add_argument("--problem", default="min-mass", choices=["min-mass", "max-aperture", "pareto"])
    o.add_argument("--f-min", type=_finite_float, default=None, help="required first frequency, Hz (default: tsdtm_drake/data/design.json)")
    o.add_argument("--f-sweep", default=None, help="pareto: comma-separated f_min values, Hz (default: design.json)")
    o.add_argument("--mass-budget", type=_finite_float, default=None, help="max-aperture: mass budget, kg")
    o.add_argument("--units", type=_int, default=None, help="number of units N (default: design.json)")
    o.add_argument("--units-range", default=None, help="A:B[:STEP]: solve each N, report the best")
    o.add_argument("--method", default="model", choices=["model", "surrogate"])
    o.add_argument("--samples", type=_int, default=None, help="surrogate: design samples (default: design.json)")
    o.add_argument("--space", default=None, choices=["tied", "full"],
                   help="surrogate: tied (aperture, angle, one section for every group) or full (12 variables); default design.json")
    o.add_argument("--scheduler", default=None, help="surrogate: address of an existing Dask scheduler (default: a LocalCluster)")
    o.add_argument("--segments", type=_int, default=None, help="elements per tube during the SQP (default: design.json)")
    o.add_argument("--refine-segments", type=_int, default=None, help="re-size the optimum on this finer k (default: design.json; 0 = no)")
    o.add_argument("--verify-segments", type=_int, default=None, help="re-evaluate the optimum at this k (default: design.json; 0 = no)")
    o.add_argument("--boundary", default=None, choices=["cantilever", "free"], help="support of the frequency requirement (default: design.json)")
    o.add_argument("--fix-geometry", action="store_true", help="size the members only (aperture and angle at their baseline)")
    o.add_argument("--materials", "--material", dest="materials", default=None, metavar="A,B,...|all-suitable",
                   help="tube materials to try (one min-mass per material, the lightest wins; default: tsdtm_drake/data/defaults.json's); "
                        "all-suitable: the materials.csv rows with E, density and Poisson's ratio that pass the thermal filter")
    o.add_argument("--reliability", type=_finite_float, default=None, metavar="P",
                   help="reliability-based min-mass: P(f1 >= f_min) >= P (0 < P < 1) under tsdtm_drake/data/uncertainty.json's inputs, "
                        "as f1 - beta sigma >= f_min (first order), re-sizing the deterministic optimum; checked by a Monte Carlo")
    o.add_argument("--reliability-samples", type=_int, default=None, metavar="N",
                   help="--reliability: Monte Carlo samples of the check (default: design.json reliability.mc_samples)")
    o.add_argument("--no-recording", action="store_true", help="with -o: write the optimum's SDF but not its mode recording (HTML)")
    o.add_argument("--json", action="store_true", help="one JSON object on stdout")
    o.add_argument("-o", "--output", default=None, help="output directory")
    o.set_defaults(func=cmd_optimize_design)
