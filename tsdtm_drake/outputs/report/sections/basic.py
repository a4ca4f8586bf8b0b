"""The quick sections (seconds): geometry and storage, mobility, SDF models, geometry figures, the kinematic recording."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.model import compare
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.outputs.io import ensure_dir, write_csv, write_json, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label
from tsdtm_drake.outputs.report.section import Section


def section_geometry(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.model.envelope import storage

    spec = opts.spec
    d = ensure_dir(out / "geometry")
    sec = Section("Geometry and storage (paper Tables 1, 2, 5, 6)", design=design_label(spec))
    s = storage(spec)
    sec.files.append(write_json(d / f"geometry_{spec.aperture:g}m_{spec.units}u.json", s.as_dict()))
    for t in compare.paper_tables(spec):
        sec.files.append(write_csv(d / f"{t.stem}.csv", t.csv_rows()))
        sec.tables.append(write_text(d / f"{t.stem}.md", t.markdown()))
    sec.summary = (
        f"{compare.ring_label(spec)}: stretched length {s.stretched_length_m:.3f} m, deployed height {s.deployed_height_m:.3f} m, "
        f"stowed height {s.stowed_height_m:.3f} m, stowed diameter {s.stowed_diameter_m:.3f} m, "
        f"storage ratios D {s.storage_ratio_diameter:.3f}, H {s.storage_ratio_height:.3f}, V {s.storage_ratio_volume:.2f}; "
        f"ring mass {s.total_mass_kg:.1f} kg. Ours are measured on the solved linkage (tube surfaces included); "
        "see docs/geometry.md for why each deviation arises."
    )
    return sec


def section_mobility(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.multibody.mobility import mobility
    from tsdtm_drake.multibody.plant import load_plant

    d = ensure_dir(out / "mobility")
    rows = []
    cases = [(u, v) for u in dict.fromkeys((1, opts.spec.units)) for v in ("with-links", "without-links")]
    with progress.current().stage("mobility", total=2 * len(cases), unit="rank") as st:
        for units, variant in cases:
            rp = load_plant(Mechanism(replace(opts.spec, units=units, variant=variant)))
            for s in (0.37, 1.0):
                r = mobility(rp, s)
                rows.append({"units": units, "variant": variant, "deployment_fraction": s, "bodies": r.bodies,
                             "joints": r.joints, "closures": r.closures, "grubler": r.grubler,
                             "numerical": r.numerical, "redundant_constraints": r.redundant_constraints})
                st.advance(note=f"{units} unit(s) {variant} s={s}")
    md = [f"### Mobility, {opts.spec.aperture:g} m ring cut into {opts.spec.units} units", "",
          "| units | variant | s | bodies | joints | closures | Gruebler | numerical |", "|---:|---|---:|---:|---:|---:|---:|---:|"]
    md += [f"| {r['units']} | {r['variant']} | {r['deployment_fraction']} | {r['bodies']} | {r['joints']} | "
           f"{r['closures']} | {r['grubler']} | {r['numerical']} |" for r in rows]
    sec = Section("Mobility", "Numerical mobility = nullity of the loop-closure Jacobian of the plant (tolerance 1e-9 "
                  "relative). s = 1 is the locked, singular deployed state. Paper: 3(18-1) - 2*26 printed as 1 (it is -1).",
                  design=design_label(opts.spec))
    sec.files.append(write_csv(d / "mobility.csv", rows))
    sec.tables.append(write_text(d / "mobility.md", "\n".join(md) + "\n"))
    return sec


def section_models(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.multibody.sdf import generate_sdf, model_name

    d = ensure_dir(out / "models")
    sec = Section("SDF models", "Generated SDFormat of this design (both variants, both closure flavours).", design=design_label(opts.spec))
    for variant in ("with-links", "without-links"):
        mech = Mechanism(replace(opts.spec, variant=variant))
        for closure in ("constraint", "bushing"):
            sec.files.append(write_text(d / f"{model_name(mech)}_{closure}.sdf", generate_sdf(mech, closure)))
    return sec


GEOMETRY_CAPTIONS = {  # file -> (caption, the variant it shows)
    "unit_states.png": ("One unit in its plane at stowed, half-deployed and deployed states; link names at their central segment.",
                        "with-links"),
    "ring_top.png": ("The ring from above, deployed and stowed (different scales); numbered posts, dotted post circle.", "with-links"),
    "ring_perspective.png": ("The ring in perspective, deployed and half-deployed, at the same scale.", "with-links"),
    "without_links.png": ("One unit of the without-links variant, stowed and deployed.", "without-links"),
}


def section_figures(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.outputs.figures import geometry_figures

    sec = Section("Figures", "Link groups are coloured alike in every figure, mode sheet, SDF visual and recording "
                  "(tsdtm_drake/data/palette.json).", design=design_label(opts.spec))
    for p in geometry_figures(ensure_dir(out / "figures"), opts.spec):
        caption, variant = GEOMETRY_CAPTIONS.get(Path(p).name, (Path(p).stem.replace("_", " "), opts.spec.variant))
        sec.figure(p, caption, design=design_label(replace(opts.spec, variant=variant)))
    return sec


def section_recording(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.outputs.animate import record_sweep

    spec = opts.spec
    d = ensure_dir(out / "recordings")
    info = record_sweep(Mechanism(spec), d / f"kinematic_sweep_{spec.aperture:g}m_{spec.units}u.html")
    sec = Section("Recordings", f"Kinematic sweep stowed -> deployed -> stowed ({info['frames']} frames, "
                  "positions from the closure solve, no dynamics). Open the HTML and press play in the Animations menu.",
                  design=design_label(spec))
    sec.recording(Path(info["path"]), f"Kinematic sweep of the {compare.ring_label(spec)} ring over {info['duration_s']:g} s: "
                  "deployment fraction s = (1 - cos 2 pi t/T)/2, stowed at 0 and T, deployed at T/2.")
    return sec
