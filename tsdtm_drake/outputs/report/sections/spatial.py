"""The report's sections for a spatial family (the double-ring truss, data/units/spatial/double_ring.json): the report design is a
DoubleRing (ReportOptions.spec), and each registry section either runs on the double ring's own models (SPATIAL: its closed form,
its Drake plant, its structural models and its module's deployment) or is shown with the reason it does not apply
(NOT_APPLICABLE), as the section's status, not a failure."""

from __future__ import annotations

import math
from dataclasses import replace
from functools import partial
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.outputs.io import ensure_dir, write_json, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label, name_of
from tsdtm_drake.outputs.report.section import Section

FRACTIONS = (0.37, 1.0)  # the mobility section's deployment fractions (the planar section's)
VARIANTS = ("with-links", "without-links")  # without-links: without the radial pantographs


def _ring(opts: ReportOptions) -> DoubleRing:
    if not isinstance(opts.spec, DoubleRing):
        raise TypeError("a spatial section needs a DoubleRing design (ReportOptions.spec)")
    return opts.spec


def _with(dr: DoubleRing, **kw) -> DoubleRing:
    """The same design with other units (1 or the ring's) or variant."""
    base = {"aperture": dr.aperture, "ring_units": dr.ring_units, "units": dr.units, "deployed_angle": dr.deployed_angle,
            "stowed_angle": dr.stowed_angle, "material": dr.material, "section": dr.section, "hinge_mass": dr.hinge_mass,
            "variant": dr.variant}
    return DoubleRing(**(base | kw))


def _ring_part(dr: DoubleRing) -> str:
    return design_label(dr).split(",")[0]


def section_geometry(out: Path, opts: ReportOptions) -> Section:
    dr = _ring(opts)
    d = ensure_dir(out / "geometry")
    steps = [dr.theta_at(k / 10) for k in range(11)]
    st = dr.storage()
    g = {"units": dr.units, "ring_units": dr.ring_units, "bar_lengths_m": dr.lengths, "deployed_angle_deg": math.degrees(dr.deployed_angle),
         "stowed_angle_deg": math.degrees(dr.stowed_angle), "max_closure_residual_m": max(dr.residual(t) for t in steps)}
    g |= st.as_dict() | {"total_mass_kg": dr.total_mass}
    sec = Section("Geometry and storage (the double ring's closed form)", design=design_label(dr))
    sec.files.append(write_json(d / f"double_ring_{dr.aperture:g}m_{dr.units}u.json", g))
    md = [f"### Geometry and storage, {_ring_part(dr)}", "", "| quantity | value |", "|---|---:|"]
    md += [f"| {k} bar length (m) | {v:.4f} |" for k, v in dr.lengths.items()]
    md += [f"| {k} | {v:.6g} |" for k, v in g.items() if isinstance(v, float)]
    sec.tables.append(write_text(d / "geometry.md", "\n".join(md) + "\n"))
    sec.summary = (f"{_ring_part(dr)}: outer / inner / radial bars {dr.lengths['outer']:.3f} / {dr.lengths['inner']:.3f} / "
                   f"{dr.lengths['radial']:.3f} m, every bar at {math.degrees(dr.deployed_angle):g} deg deployed and "
                   f"{math.degrees(dr.stowed_angle):g} deg stowed; the ring stows to {st.stowed_diameter_m:.3f} m x {st.stowed_height_m:.3f} m "
                   f"(storage ratios D {st.storage_ratio_diameter:.3f}, H {st.storage_ratio_height:.3f}, V {st.storage_ratio_volume:.2f}; "
                   "a module is measured in its ring); mass "
                   f"{dr.total_mass:.2f} kg. The paper's Tables 1, 2, 5 and 6 are the TSDTM's, so they are not compared here "
                   "(docs/double_ring.md).")
    return sec


def section_mobility(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    dr = _ring(opts)
    d = ensure_dir(out / "mobility")
    rows = []
    cases = [(u, v) for u in dict.fromkeys((1, dr.units)) for v in VARIANTS]
    with progress.current().stage("mobility", total=len(FRACTIONS) * len(cases), unit="rank") as st:
        for units, variant in cases:
            ring = _with(dr, units=units, variant=variant)
            model = DoubleRingModel(ring)
            plant = model.plant()
            for s in FRACTIONS:
                r = ring.mobility(ring.theta_at(s))
                rows.append({"units": units, "variant": variant, "deployment_fraction": s, "bodies": r.bodies, "joints": r.joints,
                             "grubler": r.grubler, "numerical": r.numerical, "numerical_plant": model.mobility(plant, ring.theta_at(s)),
                             "tangent_residual": r.tangent_residual})
                st.advance(note=f"{units} unit(s) {variant} s={s}")
    md = [f"### Mobility, {_ring_part(dr)}", "", "| units | variant | s | bodies | revolutes | Gruebler (spatial) | numerical, joints | "
          "numerical, plant |", "|---:|---|---:|---:|---:|---:|---:|---:|"]
    md += [f"| {r['units']} | {r['variant']} | {r['deployment_fraction']} | {r['bodies']} | {r['joints']} | {r['grubler']} | "
           f"{r['numerical']} | {r['numerical_plant']} |" for r in rows]
    sec = Section("Mobility", "Numerical mobility two ways: the rank of the joints' twist Jacobian on the closed form (less the 6 "
                  "rigid-body motions), and nv less the rank of the Drake plant's closure Jacobian (base hub welded), both at "
                  "tolerance 1e-9 relative. without-links is without the radial pantographs: the two rings move apart (in the plant the "
                  "inner ring, with no path to the welded base, floats). The spatial "
                  "Gruebler count 6(n - 1) - 5j is beside them (docs/double_ring.md).", design=design_label(dr))
    sec.files.append(write_json(d / "mobility.json", rows))
    sec.tables.append(write_text(d / "mobility.md", "\n".join(md) + "\n"))
    return sec


def section_models(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    dr = _ring(opts)
    d = ensure_dir(out / "models")
    sec = Section("SDF models", "Generated SDFormat of this design (with and without the radial pantographs); its closures are "
                  "drake:ball_constraint pairs only (no bushing flavour).", design=design_label(dr))
    for variant in VARIANTS:
        ring = _with(dr, variant=variant)
        suffix = "" if variant == "with-links" else f"_{variant}"
        sec.files.append(write_text(d / f"double_ring_{ring.units}of{ring.ring_units}{suffix}.sdf", DoubleRingModel(ring).sdf()))
        sec.designs[sec.files[-1].name] = design_label(ring)
    return sec


def section_recording(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.outputs.animate import record_double_ring_sweep

    dr = _ring(opts)
    d = ensure_dir(out / "recordings")
    info = record_double_ring_sweep(dr, d / f"kinematic_sweep_{dr.aperture:g}m_{dr.units}u.html")
    sec = Section("Recordings", f"Kinematic sweep stowed -> deployed -> stowed ({info['frames']} frames: the Drake plant posed by the "
                  "closed form, base hub welded, no dynamics). Open the HTML and press play in the Animations menu.", design=design_label(dr))
    sec.recording(Path(info["path"]), f"Kinematic sweep of the {_ring_part(dr)} over {info['duration_s']:g} s: deployment fraction "
                  "s = (1 - cos 2 pi t/T)/2, stowed at 0 and T, deployed at T/2.")
    return sec


def section_modal(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.structure.double_ring import drake_modes, fe_modes
    from tsdtm_drake.structure.elements import JointStiffness

    dr = _ring(opts)
    d = ensure_dir(out / "modal")
    js = JointStiffness.default()
    cases = []
    with progress.current().stage("modal", total=2 * len(VARIANTS), unit="solve") as st:
        for variant in VARIANTS:
            ring = _with(dr, variant=variant)
            res = drake_modes(ring, opts.modes, opts.segments, js)
            st.advance(note=f"{variant}: Drake")
            fe = fe_modes(ring, opts.modes, hinge_torsion=js.hinge_torsion)
            st.advance(note=f"{variant}: FE")
            cases.append({"variant": variant, "frequencies_hz": res.frequencies_hz, "fe_frequencies_hz": fe.frequencies_hz,
                          "total_mass_kg": float(res.total_mass_kg), "fe_total_mass_kg": float(fe.total_mass_kg), "dof": res.dof,
                          "max_relative_difference": max(abs(a / b - 1) for a, b in zip(res.frequencies_hz, fe.frequencies_hz, strict=True))})
    k = "data/structure.json's k" if opts.segments is None else f"k = {opts.segments}"
    md = [f"### Modes of the deployed {_ring_part(dr)}, cantilevered at corner 0: Drake vs FE", "",
          "| mode | " + " | ".join(f"{c['variant']} Drake (Hz) | FE (Hz)" for c in cases) + " |", "|---:|" + "---:|---:|" * len(cases)]
    md += [f"| {i + 1} | " + " | ".join(f"{c['frequencies_hz'][i]:.5g} | {c['fe_frequencies_hz'][i]:.5g}" for c in cases) + " |"
           for i in range(opts.modes)]
    md += ["", "| variant | largest Drake / FE difference over the modes |", "|---|---:|"]
    md += [f"| {c['variant']} | {100 * c['max_relative_difference']:.2f} % |" for c in cases]
    sec = Section(f"Modal analysis of the deployed ring (Drake structural plant, {k}; PyNite frame FE check)",
                  "The double ring's structural models (structure/double_ring.py): the deployed frame cantilevered at corner 0 (its "
                  "four hubs clamped), latched hinges (data/structure.json), every hub the star of its bars; the Drake model against the "
                  "independent PyNite frame. without-links is without the radial pantographs. The planar section's convergence, "
                  "size and sensitivity studies and its mode sheets are the TSDTM's and are not run here (docs/double_ring.md).",
                  design=design_label(dr))
    sec.files.append(write_json(d / "modes.json", {"hinge_stiffness_Nm_per_rad": js.hinge_torsion, "segments": opts.segments, "cases": cases}))
    sec.tables.append(write_text(d / "modes.md", "\n".join(md) + "\n"))
    return sec


def section_unit_deployment(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.deployment.double_ring import deploy_module

    dr = _ring(opts)
    d = ensure_dir(out / "unit_deployment")
    module = _with(dr, units=1)
    s = {"units": 1, "ring_units": module.ring_units, "aperture_m": module.aperture} | deploy_module(module, opts.speed, None).as_dict()
    md = [f"### One module reeled to lock-up, {_ring_part(module)}", "", "| quantity | value |", "|---|---:|"]
    md += [f"| {k} | {v:.6g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in s.items()]
    sec = Section("Rope-driven deployment of one module (deployment/double_ring.py)",
                  "One module of the ring (one bay of each ring and the radial pair at both of its corners) reeled by the cable on the "
                  "base corner's outer vertical from stowed to lock-up (every scissor pivot latched at the deployed angle), through the "
                  "deployment Diagram (the project's rope actuator and winch, the pivot springs, the supervisor); "
                  "no stow again, so no cycle time (the families section runs the whole ring's cycle). A run that does not lock "
                  "is its status. The paper's Table 3 double ring truss (5 m / 18 units) is quoted in docs/double_ring.md, not "
                  "compared here.", design=design_label(module))
    sec.files.append(write_json(d / "summary.json", s))
    sec.tables.append(write_text(d / "unit_deployment.md", "\n".join(md) + "\n"))
    return sec


def section_families(out: Path, opts: ReportOptions) -> Section:
    """The planar registry's families and the double ring at the report design's aperture, material, section, N and speed."""
    from tsdtm_drake.config import families
    from tsdtm_drake.outputs.family_compare import CompareCase
    from tsdtm_drake.outputs.report.sections.families import compare_section

    dr = _ring(opts)
    names = (*families(), "double_ring")
    case = CompareCase(aperture=dr.aperture, units=dict.fromkeys(names, dr.ring_units), material=name_of(dr.material),
                       section=name_of(dr.section), speed=opts.speed, segments=opts.segments, names=names)
    label = f"{dr.aperture:g} m / {dr.ring_units} units, {name_of(dr.material)}, {name_of(dr.section)}, every family and the double ring"
    intro = (f"The ring families ({', '.join(names)}) at the same aperture, material, tube section, winch and reel speed "
             f"(`tsdtm compare --families {','.join(names)}`): mass and stowed envelope of the ring, f1 of the cantilevered ring "
             "with and without the links")
    return compare_section(out, case, label, intro, "One unit of each family, deployed and stowed, to one scale.")


def section_design(out: Path, opts: ReportOptions) -> Section:
    """The min-mass member sizing of the report design's ring (its aperture, bays, deployed angle, material and section) on the
    double ring's own design model (optimize/design/double_ring.py), the planar design section's route (sections/design.py)."""
    from tsdtm_drake.optimize.design.double_ring import double_ring_design
    from tsdtm_drake.outputs.report.sections.design import sizing_section

    dr = _with(_ring(opts), units=None, variant="with-links")

    def make(cfg=None):
        return double_ring_design(dr.ring_units, dr.aperture, dr.deployed_angle, material=dr.material.name, section=dr.section.name, config=cfg)

    return sizing_section(out, make(), [], design_label(dr), dr.ring_units, dr.aperture, dr.deployed_angle, dr.material, make)


SPATIAL = {"geometry": section_geometry, "mobility": section_mobility, "models": section_models, "recording": section_recording,
           "modal": section_modal, "unit_deployment": section_unit_deployment, "families": section_families, "design": section_design}

NOT_APPLICABLE = {
    "figures": "the geometry figures draw the planar unit in its plane and the ring of posts; the double ring's shape over the stroke "
               "is in the Recordings section",
    "deployment": "the whole ring's rope-driven cycle is not modelled for the double ring: one module is reeled to lock-up (the "
                  "module's deployment section), with no stow again",
    "materials": "the material study sizes and deploys the TSDTM's ring and unit",
    "trajopt": "the minimum-time deployment is the TSDTM unit's reduced model (one fold coordinate with its posts and collar)",
    "reliability": "the reliability study samples the TSDTM unit's deployment (latches, chords, cable path)",
    "uncertainty": "the frequency-uncertainty study is built on the TSDTM's design model",
}


def reason(name: str) -> str:
    """Why the registry section `name` does not run on the double ring."""
    return NOT_APPLICABLE[name]


def not_applicable(out: Path, opts: ReportOptions, name: str) -> Section:
    """The status of a registry section that does not apply to the spatial design: its reason, no files."""
    return Section(f"{name}: not run for the double ring", f"Status: not applicable. {reason(name)}.", design=design_label(_ring(opts)))


def spatial_only(only: str | None) -> None:
    """Refuse a --only that names a section the double ring does not run (as for_family does for a planar family's)."""
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.outputs.report.registry import select

    bad = [e.name for e in select(only)] if only else []
    bad = [n for n in bad if n not in SPATIAL]
    if bad:
        raise InputError("--only", f"section(s) {', '.join(bad)} do not run on the double ring (these do: {', '.join(SPATIAL)})")


def spatial_entries(entries: list) -> list:
    """The registry entries for a spatial design: each runs its SPATIAL function or states why it does not apply (no files, so
    nothing of another section is read first)."""
    out = []
    for e in entries:
        run = SPATIAL[e.name] if e.name in SPATIAL else partial(not_applicable, name=e.name)
        out.append(replace(e, run=run, after=(), estimate_s=None if e.name in SPATIAL else 0.0))
    return out
