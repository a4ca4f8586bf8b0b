"""`--family` for a spatial family (data/units/spatial/NAME.json: the double-ring truss): geometry, sdf, mobility, animate,
modal, deploy (the module or the ring, --cycle); `report` runs its sections (outputs/report/sections/spatial.py).

A spatial family's bars lie in several planes, so it is not a planar Mechanism: these commands run on its closed form
(model/families/NAME.py), its Drake plant (multibody/NAME.py) and its structural models (structure/NAME.py). Its angles
are its own (bars to the ring's plane, from its file); --deployed-angle / --stowed-angle, the scissor lattice's, are
refused when given. Every other command refuses the family (contract._family).
"""

from __future__ import annotations

import math

from tsdtm_drake.cli.contract import OUT, _print_json, load_catalog
from tsdtm_drake.errors import InputError


def spatial_ring(args):
    """The DoubleRing the model options name, or None when --family is a planar family."""
    name = getattr(args, "family", None)
    cat = load_catalog()
    if name not in cat.spatial:
        return None
    from tsdtm_drake.model.families.double_ring import DoubleRing

    d = cat.defaults
    for opt, value, default in (("--deployed-angle", args.deployed_angle, d.deployed_angle), ("--stowed-angle", args.stowed_angle, d.stowed_angle)):
        if value != round(math.degrees(default), 12):
            raise InputError(opt, f"the {name} family's angles are its own (bars to the ring's plane, data/units/spatial/{name}.json); "
                                  "the scissor lattice's angle does not apply")
    if args.units != 1 and args.units < 3:
        raise InputError("--units", f"must be 1 (the smallest closed module) or a ring of >= 3 bays, got {args.units}")
    return DoubleRing(aperture=args.aperture, ring_units=d.units if args.units == 1 else args.units, units=1 if args.units == 1 else None,
                      material=args.material, section=args.section, variant=args.variant)


def _stroke(dr, s: float) -> float:
    """theta at deployment fraction s (0 stowed, 1 deployed): DoubleRing.theta_at."""
    return dr.theta_at(s)


def geometry(args, dr) -> None:
    steps = [_stroke(dr, k / 10) for k in range(11)]
    d = {"family": args.family, "units": dr.units, "ring_units": dr.ring_units, "bar_lengths_m": dr.lengths,
         "deployed_angle_deg": math.degrees(dr.deployed_angle), "stowed_angle_deg": math.degrees(dr.stowed_angle),
         "max_closure_residual_m": max(dr.residual(t) for t in steps)} | dr.storage().as_dict() | {"total_mass_kg": dr.total_mass}
    if args.json:
        _print_json(d)
        return
    print("bar lengths (m): " + ", ".join(f"{k}={v:.4f}" for k, v in d.pop("bar_lengths_m").items()))
    for k, v in d.items():
        print(f"{k:>26}: {v:.6g}" if isinstance(v, float) else f"{k:>26}: {v}")


def sdf(args, dr) -> None:
    from tsdtm_drake.multibody.double_ring import DoubleRingModel
    from tsdtm_drake.outputs.io import check_output_file, write_text

    if args.segments is not None:
        raise InputError("--segments", f"the structural SDF is not written for the spatial {args.family} family (tsdtm modal runs its model)")
    if args.closure != "constraint":
        raise InputError("--closure", f"the spatial {args.family} family's closures are drake:ball_constraint pairs only")
    check_output_file(args.output, OUT)
    text = DoubleRingModel(dr).sdf()
    path = write_text(args.output, text, OUT)
    print(f"wrote {path} ({len(text)} bytes, closure=constraint)")


def mobility(args, dr) -> None:
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    if not 0 <= args.at <= 1:
        raise InputError("--at", f"must lie in [0, 1], got {args.at:g}")
    theta = _stroke(dr, args.at)
    model = DoubleRingModel(dr)
    rep = dr.mobility(theta)
    d = {"bodies": rep.bodies, "joints": rep.joints, "grubler": rep.grubler, "numerical": rep.numerical,
         "numerical_plant": model.mobility(model.plant(), theta)} | rep.as_dict() | {"deployment_fraction": args.at}
    if args.json:
        _print_json(d)
        return
    for k, v in d.items():
        print(f"{k:>26}: {v}")


def animate(args, dr) -> None:
    """The kinematic sweep stowed -> deployed -> stowed of the module or ring, on its plant posed by its closed form (one HTML)."""
    from tsdtm_drake.outputs.animate import record_double_ring_sweep
    from tsdtm_drake.outputs.io import check_output_file

    check_output_file(args.output, OUT)
    info = record_double_ring_sweep(dr, args.output)
    print(f"wrote {info['path']} ({info['bytes']} bytes, {info['frames']} frames)")


def modal(args, dr) -> None:
    from tsdtm_drake.outputs.io import check_output_dir, result_dir, write_json
    from tsdtm_drake.structure.double_ring import drake_modes, fe_modes
    from tsdtm_drake.structure.elements import JointStiffness
    from tsdtm_drake.structure.modal import check_mode_count

    n = check_mode_count(args.modes)
    if args.boundary != "cantilever":
        raise InputError("--boundary", f"the spatial {args.family} family's model is cantilevered at its base corner only")
    if args.hinge_stiffness is not None and not args.hinge_stiffness > 0:
        raise InputError("--hinge-stiffness", f"must be > 0 N m/rad (0 is a free hinge: the ring is a mechanism), got {args.hinge_stiffness:g}")
    if args.segments is not None and (isinstance(args.segments, bool) or args.segments < 1):
        raise InputError("--segments", f"must be an integer >= 1, got {args.segments}")
    if args.output is not None:
        check_output_dir(args.output, OUT)
    js = JointStiffness.default(hinge_torsion=args.hinge_stiffness)
    res = drake_modes(dr, n, args.segments, js)
    d = {"family": args.family, "units": dr.units, "ring_units": dr.ring_units, "aperture_m": dr.aperture, "variant": dr.variant,
         "frequencies_hz": res.frequencies_hz, "total_mass_kg": float(res.total_mass_kg), "dof": res.dof,
         "hinge_stiffness_Nm_per_rad": js.hinge_torsion}
    if args.check_fe:
        fe = fe_modes(dr, n, hinge_torsion=js.hinge_torsion)
        d |= {"fe_frequencies_hz": fe.frequencies_hz, "fe_total_mass_kg": fe.total_mass_kg,
              "max_relative_difference": max(abs(a / b - 1) for a, b in zip(res.frequencies_hz, fe.frequencies_hz, strict=True))}
    if args.output is not None:
        from pathlib import Path

        with result_dir(Path(args.output), OUT, owns=("modes.json",)) as tmp:
            write_json(tmp / "modes.json", d)
    if args.json:
        _print_json(d)
        return
    for i, f in enumerate(res.frequencies_hz, 1):
        fe_txt = f"   FE {d['fe_frequencies_hz'][i - 1]:.6g} Hz" if args.check_fe else ""
        print(f"mode {i}: {f:.6g} Hz{fe_txt}")
    if args.check_fe:
        print(f"FE (PyNite frame) max |Drake - FE| over the first {n} modes: {100 * d['max_relative_difference']:.2f} %")
    if args.output is not None:
        print(f"wrote {Path(args.output) / 'modes.json'}")


def deploy(args, dr) -> None:
    """The module (--units 1) or the ring (--units N) reeled to lock-up, and with --cycle stowed again, through the
    deployment Diagram (deployment/double_ring.py): summary.json in -o DIR, the summary on stdout. A run that does not
    lock (stalled, timeout) is its status, as for the planar families."""
    from pathlib import Path

    from tsdtm_drake.deployment.double_ring import deploy as run_deploy
    from tsdtm_drake.outputs.io import check_output_dir, result_dir, write_json

    for opt, given in (("--gravity", args.gravity), ("--cable-force", args.cable_force is not None)):
        if given:
            raise InputError(opt, f"not modelled for the spatial {args.family} family (deployment/double_ring.py)")
    if args.speed is not None and not args.speed > 0:
        raise InputError("--speed", f"must be > 0 m/s, got {args.speed:g}")
    if args.time_step is not None and not args.time_step > 0:
        raise InputError("--time-step", f"must be > 0 s, got {args.time_step:g}")
    out = check_output_dir(args.output, OUT)
    res = run_deploy(dr, args.cycle, args.speed, args.time_step, progress=None)
    d = {"family": args.family, "units": dr.units, "ring_units": dr.ring_units, "aperture_m": dr.aperture} | res.as_dict()
    with result_dir(Path(out), OUT, owns=("summary.json",)) as tmp:
        write_json(tmp / "summary.json", d)
    for k, v in d.items():
        print(f"{k:>26}: {v:.6g}" if isinstance(v, float) else f"{k:>26}: {v}")
    print(f"wrote {Path(out) / 'summary.json'}")
