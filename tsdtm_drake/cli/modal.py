"""`tsdtm modal`: natural frequencies and mode shapes of the deployed ring."""

from __future__ import annotations

from tsdtm_drake.cli import spatial
from tsdtm_drake.cli.contract import OUT, _check_model_size, _print_json, _spec, _warn
from tsdtm_drake.errors import InputError

MODAL_FILES = ("modes.json", "modes.csv", "modes.md", "mode_shapes.png", "mode_shapes.html")  # what `modal -o` owns in its folder


def cmd_modal(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir, write_csv, write_json, write_text
    from tsdtm_drake.outputs.modal import mode_sheet, modes_markdown, modes_rows, record_modes
    from tsdtm_drake.structure.elements import JointStiffness, build_structure, hinge_torsion_range
    from tsdtm_drake.structure.modal import ModalProblem, check_mode_count
    from tsdtm_drake.structure.studies import fe_check

    if (dr := spatial.spatial_ring(args)) is not None:
        return spatial.modal(args, dr)
    spec = _spec(args)
    check_mode_count(args.modes)  # before the plant is built
    if args.hinge_stiffness is not None and not args.hinge_stiffness > 0:
        raise InputError("--hinge-stiffness", f"must be > 0 N m/rad (0 is a free hinge: the ring is a mechanism), got {args.hinge_stiffness:g}")
    if args.output is not None:
        check_output_dir(args.output, OUT)
    mech = Mechanism(spec)
    _check_model_size(mech, args.segments)
    js = JointStiffness.default(hinge_torsion=args.hinge_stiffness)
    structure = build_structure(mech, args.segments, args.boundary, js)  # seconds at most; the plant and K are the long part
    lo, hi = hinge_torsion_range(structure)
    if not lo <= js.hinge_torsion <= hi:
        raise InputError("--hinge-stiffness", f"{js.hinge_torsion:g} N m/rad is outside [{lo:.3g}, {hi:.3g}], the range this model "
                                              f"(k = {structure.segments_per_tube}) resolves: within 1/sqrt(eps) = 6.7e7 of its other "
                                              "rotational springs (docs/modal.md)")
    _warn(args)
    problem = ModalProblem(mech, args.segments, args.boundary, js, structure=structure)
    res = problem.solve(args.modes)
    d = res.as_dict() | {"hinge_stiffness_Nm_per_rad": js.hinge_torsion, "hinge_stiffness_range_Nm_per_rad": [lo, hi],
                         "design": design_record(spec)}
    fe = fe_check(problem, res) if args.check_fe else None
    if fe:
        d.update(fe.as_dict())
    if args.output is not None:
        from pathlib import Path

        out = Path(args.output)
        with result_dir(out, OUT, owns=MODAL_FILES) as tmp:
            n = min(6, args.modes)
            write_csv(tmp / "modes.csv", modes_rows(res, fe))
            write_text(tmp / "modes.md", modes_markdown(res, fe))
            mode_sheet(problem, res, tmp / "mode_shapes.png", n=n)
            d["files"] = {k: str(out / f) for k, f in (("json", "modes.json"), ("csv", "modes.csv"), ("markdown", "modes.md"),
                                                       ("mode_shapes_png", "mode_shapes.png"))}
            if not args.no_recording:
                rec = record_modes(mech, tmp / "mode_shapes.html", n=n, boundary=args.boundary, stiffness=js)
                d["files"]["mode_shapes_html"] = str(out / "mode_shapes.html")
                d["recording_segments"] = rec["segments"]
            write_json(tmp / "modes.json", d)
    if args.json:
        _print_json(d)
        return
    print(modes_markdown(res, fe), end="")
    t = res.timings_s
    print(f"plant {t['plant']:.2f} s, M {t['mass']:.2f} s, K {t['stiffness']:.2f} s ({res.stiffness_info['directions']} AutoDiff directions), "
          f"eigensolve {t['eigen']:.2f} s")
    if fe:
        print(f"FE (PyNite frame) max |Drake - FE| over the first {fe.compared_modes} modes: {100 * fe.max_relative_difference:.2f} %")
    if args.output is not None:
        print(f"wrote {d['files']['json']}")
