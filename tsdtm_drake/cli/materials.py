"""`tsdtm materials` and `tsdtm thermal`: the materials database and the ring's thermal distortion."""

from __future__ import annotations

from tsdtm_drake.cli.contract import OUT, _check_model_size, _finite_float, _model_options, _print_json, _spec
from tsdtm_drake.errors import InputError


def _ring_results(name: str, args) -> dict:
    """Ring mass for one database row; with --ring also f1 (Drake structural model) and the free-ring thermal distortion."""
    from tsdtm_drake.model.mechanism import Mechanism, RingSpec

    keys = ["ring_mass_kg"] + (["f1_hz"] + [f"{c}_{q}" for c in ("soak-cold", "gradient") for q in ("radius_change_m", "rms_out_of_plane_m")]
                               if args.ring else [])
    out: dict = dict.fromkeys(keys) | {"ring_error": ""}  # same keys on every row (CSV)
    try:
        mech = Mechanism(RingSpec(material=name))
        out["ring_mass_kg"] = mech.total_mass
        if args.ring:
            from tsdtm_drake.structure.modal import ModalProblem
            from tsdtm_drake.structure.thermal import ThermalModel

            out["f1_hz"] = ModalProblem(mech, args.segments).solve(1, describe_modes=False).frequencies_hz[0]
            tm = ThermalModel(mech)
            for case in ("soak-cold", "gradient"):
                r = tm.solve(case, "free").result
                out[f"{case}_radius_change_m"], out[f"{case}_rms_out_of_plane_m"] = r.radius_change_m, r.rms_out_of_plane_m
    except InputError as e:  # a blank property this analysis needs: reported per row, not fatal for the table
        out["ring_error"] = str(e).split(": ", 1)[1]
    return out


MATERIALS_FILES = ("materials.json", "materials.csv", "ashby_pareto.png", "svm_boundary.png")  # what `materials -o` owns
THERMAL_FILES = ("thermal.json", "thermal_deformed.png")  # what `thermal -o` owns


def cmd_materials(args) -> None:
    from tsdtm_drake.config import materials
    from tsdtm_drake.model.mechanism import RingSpec
    from tsdtm_drake.optimize.design.materials import CTE_MAX, SPECIFIC_MODULUS_MIN, as_dict, index_table, select
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir, write_csv, write_json

    if args.segments is not None and args.segments < 1:
        raise InputError("--segments", f"must be >= 1, got {args.segments}")
    if args.ring:
        from tsdtm_drake.model.mechanism import Mechanism

        _check_model_size(Mechanism(RingSpec()), args.segments)
    rows = list(materials().values())
    out = check_output_dir(args.output, OUT) if args.output is not None else None
    full, paper, lenient = select(rows), select([m for m in rows if m.paper_row]), select(rows, unknown_passes=True)
    indices = index_table(rows)
    idx = {r["name"]: r for r in indices}
    d = as_dict(full)
    for r in d["materials"]:
        r.update({k: v for k, v in idx[r["name"]].items() if k not in ("name", "class")}, **_ring_results(r["name"], args))
    d["ring_design"] = design_record(RingSpec()) | {"material": "each row's own (ring_mass_kg and, with --ring, f1 and thermal)"}
    d.update(selected_from_paper_rows=paper.selected, svm_paper_rows=as_dict(paper)["svm"],
             selected_if_unknown_max_temperature_passes=lenient.selected,
             label_rule={"specific_modulus_min_m2_s2": SPECIFIC_MODULUS_MIN, "abs_cte_max_per_K": CTE_MAX})
    if out is not None:
        from tsdtm_drake.outputs.materials import ashby_plot, svm_boundary_plot

        with result_dir(out, OUT, owns=MATERIALS_FILES) as tmp:
            write_csv(tmp / "materials.csv", d["materials"])
            ashby_plot(rows, indices, tmp / "ashby_pareto.png", full.selected)
            svm_boundary_plot(rows, tmp / "svm_boundary.png", SPECIFIC_MODULUS_MIN, CTE_MAX)
            d["files"] = {k: str(out / f) for k, f in (("json", "materials.json"), ("csv", "materials.csv"), ("ashby_png", "ashby_pareto.png"),
                                                       ("svm_png", "svm_boundary.png"))}
            write_json(tmp / "materials.json", d)
    if args.json:
        _print_json(d)
        return
    print(f"{'material':<24} {'filter':<6} {'svm':<5} {'score':>6} {'E/rho MJ/kg':>11} {'ring kg':>8}" + ("   f1 Hz" if args.ring else ""))
    for r in d["materials"]:
        sc = "" if r["score"] is None else f"{r['score']:.3f}"
        er = "" if r["E/rho"] is None else f"{r['E/rho'] / 1e6:.1f}"
        mass = "-" if r["ring_mass_kg"] is None else f"{r['ring_mass_kg']:.1f}"
        f1 = f"  {r['f1_hz']:.4f}" if r.get("f1_hz") is not None else ""
        print(f"{r['name']:<24} {str(r['passes_thermal_filter']):<6} {str(r['svm_suitable']):<5} {sc:>6} {er:>11} {mass:>8}{f1}")
    sv = d["svm"]
    print(f"SVM: {sv['n_train']} labelled rows, {sv['cv_folds']}-fold CV accuracy {sv['cv_accuracy']:.3f} +- {sv['cv_accuracy_std']:.3f}")
    print(f"selected: {d['selected']}; from the paper's rows: {d['selected_from_paper_rows']}; "
          f"if a blank max temperature passed: {d['selected_if_unknown_max_temperature_passes']}")


def cmd_thermal(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir, write_json
    from tsdtm_drake.structure.thermal import thermal_distortion

    spec = _spec(args)
    if args.scale is not None and not args.scale > 0:
        raise InputError("--scale", f"must be > 0 (the deformed shape's exaggeration), got {args.scale:g}")
    out = check_output_dir(args.output, OUT) if args.output is not None else None
    sol = thermal_distortion(Mechanism(spec), args.case, args.boundary)
    d = sol.result.as_dict()
    if out is not None:
        from tsdtm_drake.outputs.materials import deformed_shape_plot

        with result_dir(out, OUT, owns=THERMAL_FILES) as tmp:
            _, scale = deformed_shape_plot(sol, tmp / "thermal_deformed.png", args.scale)
            d["files"] = {"json": str(out / "thermal.json"), "deformed_png": str(out / "thermal_deformed.png")}
            d["figure_scale"] = scale
            write_json(tmp / "thermal.json", d | {"design": design_record(spec)})
    if args.json:
        _print_json(d | {"design": design_record(spec)})
        return
    for k, v in d.items():
        print(f"{k:>22}: {v:.4g}" if isinstance(v, float) else f"{k:>22}: {v}")


def _add_materials_parsers(sub) -> None:
    mt = sub.add_parser("materials", help="materials database: thermal filter, SVM label, paper score, indices, Pareto; selected material")
    mt.add_argument("--ring", action="store_true", help="also f1 and free-ring thermal distortion per material (slow: a structural model each)")
    mt.add_argument("--segments", type=int, default=4, help="with --ring: rigid-finite-element elements per tube for f1 (default %(default)s)")
    mt.add_argument("--json", action="store_true", help="one JSON object on stdout")
    mt.add_argument("-o", "--output", default=None, help="output directory (materials.json/.csv, ashby_pareto.png, svm_boundary.png)")
    mt.set_defaults(func=cmd_materials)

    th = sub.add_parser("thermal", help="LEO thermal distortion of the deployed ring (PyNite frame, member initial strain)")
    _model_options(th)
    th.add_argument("--case", default="soak-cold", choices=["soak-cold", "soak-hot", "gradient"], help="load case (tsdtm_drake/data/thermal.json)")
    th.add_argument("--boundary", default="cantilever", choices=["cantilever", "free"],
                    help="cantilever: base post clamped; free: statically determinate 3-2-1 support (a uniform soak is stress-free)")
    th.add_argument("--scale", type=_finite_float, default=None, help="deformed-shape exaggeration (default: a power of ten)")
    th.add_argument("--json", action="store_true", help="one JSON object on stdout")
    th.add_argument("-o", "--output", default=None, help="output directory (thermal.json, thermal_deformed.png)")
    th.set_defaults(func=cmd_thermal)
