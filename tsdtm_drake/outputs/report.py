"""`tsdtm report`: every capability run on one design, written as tables, figures and recordings with an index.

Sections are a registry (SECTIONS) of `ReportSection(name, run, cost, uses, estimate_s)`; `run(out, opts) -> Section`
writes its files under `out` and returns what it wrote. Adding a capability to the report is one entry::

    SECTIONS.append(ReportSection("materials", section_materials, cost="seconds", uses=("design",), estimate_s=10))

`uses` names the option groups of ReportOptions the section depends on (its cache key); `estimate_s` is its CPU time on
the default ring, measured here, used to order the work (longest first) and for the overall ETA until a previous run's
timings are known.

How a report is written (atomic per section, index last):
- every section writes into a staging folder `OUT/.staging-<pid>/`; sections run in parallel worker processes
  (concurrent.futures, `workers`), each returning a picklable Section;
- when all have run, each section's top-level folders are moved into OUT (replacing the previous run's folder of the
  same name), then timings.json, report.md and index.html are written (each file atomically), index last;
- an interrupted or failed run leaves OUT as it was (the staging folder is removed); a failed section is listed in the
  index and the run ends with a SolveError naming it.

Cache (`cache_dir`): a section's files and its Section are stored under `cache_dir/<key>/`, where key = sha256 of the
section name, the option groups it uses, the package version, the bytes of every file under tsdtm_drake/data/ and of
every .py file of the package. Any change to one of those makes a new key (old entries are never reused, delete the
folder to reclaim space).
"""

from __future__ import annotations

import hashlib
import html
import inspect
import json
import math
import multiprocessing as mp
import os
import queue
import shutil
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model import compare
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.io import ensure_dir, sigint_deferred, write_csv, write_json, write_text
from tsdtm_drake.outputs.trajopt_section import section_trajopt

CITATION = ("Mamoon Aamir, Mariyam Sattar, Naveed Ur Rehman Junejo, Aqsa Zafar Abbasi: \"Deployment Dynamics and Optimization of "
            "Novel Space Antenna Deployable Mechanism\" (Institute of Space Technology, Islamabad; The University of Lahore). "
            "The text we worked from names no journal, venue or year.")


@dataclass
class Section:
    title: str
    summary: str = ""  # Markdown-ish text shown above the artefacts
    tables: list[Path] = field(default_factory=list)  # Markdown tables, shown inline
    files: list[Path] = field(default_factory=list)  # CSV/JSON/SDF, linked
    images: list[Path] = field(default_factory=list)  # PNG, shown
    recordings: list[Path] = field(default_factory=list)  # HTML, linked
    captions: dict[str, str] = field(default_factory=dict)  # image/recording file name -> caption
    after: dict[str, str] = field(default_factory=dict)  # image file name -> the table file name it belongs under

    def figure(self, path: Path, caption: str, table: Path | None = None) -> Path:
        """Add an image with its caption, shown under `table` (else at the end of the section)."""
        self.images.append(Path(path))
        self.captions[Path(path).name] = caption
        if table is not None:
            self.after[Path(path).name] = Path(table).name
        return Path(path)

    def recording(self, path: Path, caption: str) -> Path:
        self.recordings.append(Path(path))
        self.captions[Path(path).name] = caption
        return Path(path)

    def paths(self) -> list[Path]:
        return [*self.tables, *self.files, *self.images, *self.recordings]

    def relative_to(self, root: Path) -> Section:
        def rel(ps: list[Path]) -> list[Path]:
            return [Path(os.path.relpath(Path(p).resolve(), root.resolve())) for p in ps]

        return replace(self, tables=rel(self.tables), files=rel(self.files), images=rel(self.images), recordings=rel(self.recordings))

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: [str(p) for p in v] if isinstance(v, list) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Section:
        lists = ("tables", "files", "images", "recordings")
        return cls(**{k: [Path(p) for p in v] if k in lists else v for k, v in d.items()})


@dataclass(frozen=True)
class ReportOptions:
    """Everything a report depends on, by group: the design, the modal study, the deployment runs, recordings."""

    spec: RingSpec = field(default_factory=RingSpec)
    segments: int | None = None  # modal: elements per tube (None: data/structure.json)
    modes: int = 10  # modal: elastic modes per case
    speed: float | None = None  # deployment: winch speed, m/s (None: data/deployment.json)
    recordings: bool = True  # Meshcat HTML recordings

    def group(self, name: str) -> dict:
        groups = {"design": asdict(self.spec), "modal": {"segments": self.segments, "modes": self.modes},
                  "deployment": {"speed": self.speed}, "recordings": {"recordings": self.recordings}}
        if name not in groups:
            raise InputError("uses", f"unknown option group '{name}' (known: {', '.join(groups)})")
        return groups[name]


def _name(x) -> str:
    """A resolved Material / TubeSection / Topology by its name (a plain string as it is)."""
    return str(getattr(x, "name", x))


def design_label(spec: RingSpec) -> str:
    """'25 m / 12 units, with-links, M55J/954-6, cfrp_tube_40x1.5': which design a title or table is about."""
    return f"{compare.ring_label(spec)}, {spec.variant}, {_name(spec.material)}, {_name(spec.section)}"


def design_rows(spec: RingSpec) -> list[tuple[str, str]]:
    """The design's parameters (user units) and its main derived sizes, for the top of the index."""
    from tsdtm_drake.model.envelope import storage

    s = storage(spec)
    return [("aperture D (deployed ring diameter)", f"{spec.aperture:g} m"), ("units N", f"{spec.units}"),
            ("variant", spec.variant), ("material", _name(spec.material)), ("tube section", _name(spec.section)),
            ("deployed angle", f"{math.degrees(spec.deployed_angle):.4g} deg"), ("stowed angle", f"{math.degrees(spec.stowed_angle):.4g} deg"),
            ("collars", spec.collars), ("unit topology", _name(spec.topology)),
            ("stretched length (chord)", f"{s.stretched_length_m:.3f} m"), ("deployed height", f"{s.deployed_height_m:.3f} m"),
            ("stowed height / diameter", f"{s.stowed_height_m:.3f} m / {s.stowed_diameter_m:.3f} m"),
            ("ring mass", f"{s.total_mass_kg:.1f} kg")]


# ---- sections --------------------------------------------------------------------------------------------------
def section_geometry(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.model.envelope import storage

    spec = opts.spec
    d = ensure_dir(out / "geometry")
    sec = Section("Geometry and storage (paper Tables 1, 2, 5, 6)")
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
                  "relative). s = 1 is the locked, singular deployed state. Paper: 3(18-1) - 2*26 printed as 1 (it is -1).")
    sec.files.append(write_csv(d / "mobility.csv", rows))
    sec.tables.append(write_text(d / "mobility.md", "\n".join(md) + "\n"))
    return sec


def section_models(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.multibody.sdf import generate_sdf, model_name

    d = ensure_dir(out / "models")
    sec = Section("SDF models", "Generated SDFormat of this design (both variants, both closure flavours).")
    for variant in ("with-links", "without-links"):
        mech = Mechanism(replace(opts.spec, variant=variant))
        for closure in ("constraint", "bushing"):
            sec.files.append(write_text(d / f"{model_name(mech)}_{closure}.sdf", generate_sdf(mech, closure)))
    return sec


GEOMETRY_CAPTIONS = {
    "unit_states.png": "One unit in its plane at stowed, half-deployed and deployed states; link names at their central segment.",
    "ring_top.png": "The ring from above, deployed and stowed (different scales); numbered posts, dotted post circle.",
    "ring_perspective.png": "The ring in perspective, deployed and half-deployed, at the same scale.",
    "without_links.png": "One unit of the without-links variant, stowed and deployed.",
}


def section_figures(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.outputs.figures import geometry_figures

    sec = Section("Figures", "Link groups are coloured alike in every figure, mode sheet, SDF visual and recording "
                  "(tsdtm_drake/data/palette.json).")
    for p in geometry_figures(ensure_dir(out / "figures"), opts.spec):
        sec.figure(p, GEOMETRY_CAPTIONS.get(Path(p).name, Path(p).stem.replace("_", " ")))
    return sec


def section_recording(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.outputs.animate import record_sweep

    spec = opts.spec
    d = ensure_dir(out / "recordings")
    info = record_sweep(Mechanism(spec), d / f"kinematic_sweep_{spec.aperture:g}m_{spec.units}u.html")
    sec = Section("Recordings", f"Kinematic sweep stowed -> deployed -> stowed ({info['frames']} frames, "
                  "positions from the closure solve, no dynamics). Open the HTML and press play in the Animations menu.")
    sec.recording(Path(info["path"]), f"Kinematic sweep of the {compare.ring_label(spec)} ring over {info['duration_s']:g} s: "
                  "deployment fraction s = (1 - cos 2 pi t/T)/2, stowed at 0 and T, deployed at T/2.")
    return sec


TORQUE_NOTE = (
    "Reading the motor torque: the winch's speed loop is stiff (500 N m s on a 50 mm drum: 10 N m per 1 mm/s of speed error) and acts "
    "once per 10 ms step on that step's command. The dots are the torque the motor applied in the last step (the rope's state), "
    "sampled every 50 ms; the line is the torque that holds the cables, r x total tension. The difference is the torque that "
    "accelerates the drum (soft start, post-speed cap, the stop at release) (docs/deployment.md, 'Reading the motor torque').")


def section_deployment(out: Path, opts: ReportOptions, units: int | None = None, subdir: str = "deployment") -> Section:
    """Rope-driven full cycle (several minutes for a ring: the SAP ring runs at about 0.5x real time on a quiet core)."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment
    from tsdtm_drake.outputs.animate import prepare_meshcat, visual_radius
    from tsdtm_drake.outputs.deployment import comparison_rows, write_outputs

    d = ensure_dir(out / subdir)
    spec = opts.spec if units is None else replace(opts.spec, units=units)
    mech = Mechanism(spec)
    dep = build_deployment(mech, speed=opts.speed, meshcat=prepare_meshcat(mech) if opts.recordings else None,
                           visual_radius=visual_radius(mech) if opts.recordings else 0.0)
    # the installed reporter (the report's per-section line) shows simulated/total time, phase and ETA
    res = run_deployment(dep, cycle=True, progress=None)
    end = float(res.summary.get("simulated_s", max(res.events.values(), default=0.0)))
    files = write_outputs(dep, res, d, recording=opts.recordings)
    rows = comparison_rows(res.summary)
    md = [f"### Deployment times (paper Table 3), {design_label(spec)}", "", "| quantity | paper (SolidWorks) | ours | deviation |",
          "|---|---:|---:|---:|"]
    md += [f"| {r['quantity']} | {r['paper_table3']:g} | {r['ours']:.1f} | {r['deviation_pct']:+.1f} % |" for r in rows]
    s = res.summary
    md += ["", f"### Loads, {design_label(spec)}", "", "| quantity | value |", "|---|---:|",
           f"| peak cable tension (N) | {s['peak_tension_N']:.1f} |", f"| peak joint reaction (N) | {s['peak_joint_force_N']:.1f} |",
           f"| lock-up shock: largest change of a joint reaction within 1 s of latching (N) | {s['lockup_shock_N']:.1f} |",
           f"| largest closure residual (m) | {s['max_closure_residual_m']:.2e} |",
           f"| drift while held by the latches, motor stopped (rad) | {s['hold_drift_rad']:.1e} |",
           f"| kinematic cross-check, velocities (sim vs geometry) | {100 * s['kinematic_velocity_agreement']:.2f} % |",
           f"| kinematic cross-check, accelerations (sim vs geometry) | {100 * s['kinematic_acceleration_agreement']:.2f} % |"]
    sec = Section(f"Rope-driven deployment ({compare.ring_label(spec)}, full cycle)",
                  f"Winch at {s['speed_m_s']:g} m/s, capped so no post moves faster than "
                  f"{dep.config.sequence.max_post_speed:g} m/s; {s['realtime_factor']:.2f}x real time. "
                  "Paper values are SolidWorks kinematic timings, quoted; see docs/deployment.md for the assumptions. " + TORQUE_NOTE)
    table = write_text(d / "deployment.md", "\n".join(md) + "\n")
    sec.tables.append(table)
    sec.figure(files["history_png"], "Deployment history: cable tension, motor torque, fold angles and joint reactions against "
               "time; vertical lines mark lock-up, the end of the hold and the release.", table)
    sec.figure(files["kinematics_png"], "Kinematic cross-check: post velocities and accelerations of the simulation beside the "
               "closed-loop geometry's, along the same deployment fraction.", table)
    sec.figure(files["energy_png"], "Energy: kinetic, spring and the work done by the winch.", table)
    sec.files += [files["summary"], files["timeseries"], files["kinematics"]]
    if "recording" in files:
        _label_deployment_recording(Path(files["recording"]), spec, res.events, end)
        sec.recording(files["recording"], f"Meshcat recording of the simulated cycle of the {compare.ring_label(spec)} design "
                      "(deploy, lock-up, hold, release, stow), in simulated time.")
    return sec


def _label_deployment_recording(path: Path, spec: RingSpec, events: dict, end: float) -> None:
    """Caption the deployment recording with the phase playing and the simulated time (events from the run)."""
    from tsdtm_drake.outputs.animate import label_recording

    marks = [(0.0, "deploying: winch reeling in"), (events.get("lockup"), "locked: motor stopped, slack paid out, held by the latches"),
             (events.get("hold_end"), "re-tensioning the cable before release"), (events.get("release"), "released: stowing, winch paying out"),
             (events.get("stowed"), "stowed")]
    marks = [(t, text) for t, text in marks if t is not None]
    phases = [(t0, t1, text) for (t0, text), (t1, _) in zip(marks, [*marks[1:], (end + 1e-9, "")], strict=True)]
    title = f"{design_label(spec)}: rope-driven deployment cycle (SAP plant), simulated time"
    write_text(path, label_recording(path.read_text(encoding="utf-8"), title, phases, end))


def section_unit_deployment(out: Path, opts: ReportOptions) -> Section:
    """One unit between two posts: the paper's kinematic analysis (Fig. 7) is done on a single unit too."""
    return section_deployment(out, opts, units=1, subdir="deployment_unit")


def _modal_steps(plan) -> int:
    """How many progress messages modal_study sends for this plan (cases, convergence, sizes, sensitivity); an estimate."""
    nv = len(plan.variants)
    return nv * (len(plan.boundaries) + len(plan.convergence_ks) + len(plan.apertures) + len(plan.hinge_values)
                 + len(plan.sections) + 13) + 1


def section_modal(out: Path, opts: ReportOptions | None = None, plan=None, recording: bool | None = None) -> Section:
    """Deployed-ring modes on the Drake structural plant, the FE check, convergence, the paper's tables, sensitivity.

    `plan` (structure.studies.ModalStudyPlan) chooses the ring and the study sizes; the default is the report's for opts.
    """
    from tsdtm_drake.structure.studies import ModalStudyPlan, modal_study

    opts = ReportOptions() if opts is None else opts
    plan = ModalStudyPlan(spec=opts.spec, segments=opts.segments, n_modes=opts.modes) if plan is None else plan
    with progress.current().stage("modal", total=_modal_steps(plan), unit="solve") as st:
        def say(text: str) -> None:
            st.total = max(st.total or 0, st.done + 1)
            st.advance(note=text)

        study = modal_study(plan, progress=say)
    return write_modal_section(study, out, opts.recordings if recording is None else recording)


def write_modal_section(study, out: Path, recording: bool = True) -> Section:
    """Write a computed structure.studies.ModalStudy: tables, CSV/JSON, mode sheets, study plots, optionally the Meshcat recording."""
    from tsdtm_drake.outputs.modal import mode_sheet, modes_markdown, modes_rows, plot_convergence, plot_hinge_sweep, plot_sizes, record_modes

    d = ensure_dir(out / "modal")
    spec, k = study.plan.spec, study.segments
    sec = Section(f"Modal analysis of the deployed ring (Drake structural plant, k = {k})")
    summary = study.summary()
    for c in study.cases:
        tag = f"{c.variant}_{c.boundary}"
        title = f"{study.label}, {c.variant}, {c.boundary}" + (": Drake vs FE" if c.fe else "")
        table = write_text(d / f"modes_{tag}.md", modes_markdown(c.result, c.fe, title))
        sec.tables.append(table)
        sec.files += [write_csv(d / f"modes_{tag}.csv", modes_rows(c.result, c.fe)),
                      write_json(d / f"modes_{tag}.json", c.result.as_dict() | (c.fe.as_dict() if c.fe else {}))]
        if c.boundary == "cantilever":
            sec.figure(mode_sheet(c.problem, c.result, d / f"mode_shapes_{tag}.png"),
                       f"First mode shapes of the {study.label} ring, {c.variant}, cantilevered: deformed (palette colours) over "
                       "undeformed (grey), oblique view; frequency and description above each panel.", table)
    if recording:
        v = study.toy_variant
        rec = record_modes(Mechanism(replace(spec, variant=v)), d / f"mode_shapes_{v}_cantilever.html")
        sec.recording(Path(rec["path"]), f"Mode shapes of the {study.label} ring ({v}, cantilevered) on its own k = {rec['segments']} "
                      f"model: mode j plays during [{rec['seconds_per_mode']:g}(j-1), {rec['seconds_per_mode']:g} j) s; "
                      + ", ".join(f"mode {j + 1} {f:.4f} Hz" for j, f in enumerate(rec["frequencies_hz"])) + ".")

    conv = study.convergence
    table = write_text(d / "convergence.md", conv.markdown(
        f"Convergence in elements per tube k, {study.label} (cantilever; the analogue of the paper's Table 4 / Fig. 6)"))
    sec.tables.append(table)
    sec.files.append(write_csv(d / "convergence.csv", conv.csv_rows()))
    sec.figure(plot_convergence(conv, d / "convergence.png"), "Frequencies against elements per tube k, relative to the finest k; "
               "the grey band is the convergence tolerance.", table)

    sizes = study.sizes
    table = write_text(d / "sizes.md", sizes.markdown())
    sec.tables.append(table)
    sec.files += [write_csv(d / "sizes.csv", sizes.csv_rows()), write_json(d / "alpha.json", sizes.fit_dicts())]
    sec.figure(plot_sizes(sizes, d / "sizes.png"), "First frequency against aperture (ours, with the fitted power law f ~ D^alpha) "
               "beside the paper's values where it gives them.", table)

    sec.tables.append(write_text(d / "one_dof_model.md", study.toy.markdown()))
    sec.files.append(write_json(d / "one_dof_model.json", study.toy.as_dict()))

    sens = study.sensitivity
    table = write_text(d / "sensitivity.md", sens.markdown())
    sec.tables.append(table)
    soft = sens.softenings.rows if sens.softenings is not None else ()
    for stem, rows in (("hinge_sweep", sens.hinge), ("section_sweep", sens.sections), ("joint_choices", sens.choices),
                       ("softenings_against_k", soft)):
        if rows:
            sec.files.append(write_csv(d / f"{stem}.csv", [r.as_dict() for r in rows]))
    if sens.matches:
        sec.files.append(write_json(d / "match_paper.json", [m.as_dict() for m in sens.matches]))
    if sens.hinge:
        sec.figure(plot_hinge_sweep(list(sens.hinge), d / "hinge_sweep.png", sens.paper_f1(), study.label),
                   f"First frequency of the {study.label} ring against the latched-hinge stiffness, both variants, beside the paper's.", table)

    sec.tables.append(write_text(d / "other_antennas.md", study.other_antennas_markdown()))
    sec.summary = ("; ".join(summary) + ". Paper values are ANSYS/analytical numbers quoted beside ours; docs/modal.md explains every "
                   "modelling choice and deviation.")
    return sec


def section_materials(out: Path) -> Section:
    """Material selection (the paper's pipeline), indices, thermal distortion of the default ring, GA-SQP-NN fit of the unit run."""
    import csv

    import numpy as np

    from tsdtm_drake.config import materials
    from tsdtm_drake.optimize.design.materials import CTE_MAX, SPECIFIC_MODULUS_MIN, index_table, select
    from tsdtm_drake.outputs.materials import ashby_plot, deformed_shape_plot, kinematic_fit_plot, svm_boundary_plot
    from tsdtm_drake.structure.thermal import ThermalModel

    d = ensure_dir(out / "materials")
    rows = list(materials().values())
    full, paper = select(rows), select([m for m in rows if m.paper_row])
    table = index_table(rows)
    md = ["### Selection (thermal filter -> SVM -> score)", "", "| material | paper row | filter | SVM suitable | score | E/rho (MJ/kg) |",
          "|---|---|---|---|---:|---:|"]
    for r, t in zip(full.rows, table, strict=True):
        sc = "" if r["score"] is None else f"{r['score']:.3f}"
        er = "" if t["E/rho"] is None else f"{t['E/rho'] / 1e6:.1f}"
        md.append(f"| {r['name']} | {'yes' if r['paper_row'] else ''} | {r['passes_thermal_filter']} | {r['svm_suitable']} | {sc} | {er} |")
    sv = full.svm
    md += ["", f"Selected: **{full.selected}** (database), **{paper.selected}** (paper's rows only); SVM {sv.cv_folds}-fold CV accuracy "
           f"{sv.cv_accuracy:.3f} on {sv.n_train} labelled rows (labels: docs/materials.md)."]
    mech = Mechanism(RingSpec())
    md += ["", f"### Thermal distortion, {mech.mat.name}, 25 m / 12 units (top-ring nodes, um)", "",
           "| case | support | radius change | rms radial | rms out of plane | max out of plane |", "|---|---|---:|---:|---:|---:|"]
    sec = Section("Materials and thermal distortion", "The paper's material pipeline on our sourced database, performance indices and the "
                  "Pareto front, LEO thermal distortion of the default ring, and the paper's GA-SQP-NN kinematic fit (docs/materials.md).")
    tm = ThermalModel(mech)
    for case, b in (("soak-cold", "free"), ("soak-hot", "free"), ("gradient", "free"), ("gradient", "cantilever")):
        sol = tm.solve(case, b)
        r = sol.result
        md.append(f"| {case} | {b} | {r.radius_change_m * 1e6:.1f} | {r.rms_radial_m * 1e6:.2f} | {r.rms_out_of_plane_m * 1e6:.2f} | "
                  f"{r.max_out_of_plane_m * 1e6:.2f} |")
        if case == "gradient" and b == "free":
            sec.images.append(deformed_shape_plot(sol, d / "thermal_gradient.png")[0])
    sec.images += [ashby_plot(rows, table, d / "ashby_pareto.png", full.selected),
                   svm_boundary_plot(rows, d / "svm_boundary.png", SPECIFIC_MODULUS_MIN, CTE_MAX)]
    kin = out / "deployment_unit" / "kinematics_unit0.csv"
    if kin.is_file():
        from tsdtm_drake.optimize.design.kinematic_fit import fit_curve

        with kin.open(encoding="utf-8") as f:
            data = list(csv.DictReader(f))
        t = np.array([float(r["time_s"]) for r in data])
        curves = {}
        md += ["", "### GA-SQP-NN vs MLPRegressor on the unit's curves (held-out RMS)", "",
               "| channel | GA-SQP-NN | MLP (lbfgs) | fit s GA+SQP / MLP |", "|---|---:|---:|---:|"]
        for col in ("v_A_m_s", "w_L1_rad_s", "a_A_m_s2", "alpha_L1_rad_s2"):
            rep, pred = fit_curve(t, np.array([float(r[col]) for r in data]))
            curves[col] = pred | {"ga_sqp_rms": rep.ga_sqp_rms_test, "mlp_rms": rep.mlp_rms_test}
            md.append(f"| {col} | {rep.ga_sqp_rms_test:.3g} | {rep.mlp_rms_test:.3g} | {rep.ga_s + rep.sqp_s:.1f} / {rep.mlp_s:.1f} |")
        sec.images.append(kinematic_fit_plot(curves, d / "kinematic_fit.png"))
    sec.tables.append(write_text(d / "materials.md", "\n".join(md) + "\n"))
    return sec


@dataclass(frozen=True)
class ReportSection:
    """One registry entry: `run(out, opts) -> Section`; cost 'seconds' | 'minutes'; the option groups it `uses`;
    `estimate_s` its CPU seconds on the default ring (measured on this project's 2-core machine)."""

    name: str
    run: Callable[..., Section]
    cost: str = "seconds"
    uses: tuple[str, ...] = ("design",)
    estimate_s: float = 10.0
    after: tuple[str, ...] = ()  # sections whose files this one reads: run first when selected, part of its cache key

    def __call__(self, out: Path, opts: ReportOptions) -> Section:
        if len(inspect.signature(self.run).parameters) == 1:  # a plain (out) -> Section, as older sections were written
            return self.run(out)
        return self.run(out, opts)


def section_design(out: Path) -> Section:
    """Design optimisation: the paper's designs in our model and a min-mass member sizing (outputs/design.report_section)."""
    from tsdtm_drake.outputs.design import report_section

    return report_section(out)


SECTIONS: list[ReportSection] = [
    ReportSection("geometry", section_geometry, "seconds", ("design",), 5),
    ReportSection("mobility", section_mobility, "seconds", ("design",), 4),
    ReportSection("models", section_models, "seconds", ("design",), 1),
    ReportSection("figures", section_figures, "seconds", ("design",), 6),
    ReportSection("recording", section_recording, "seconds", ("design",), 3),
    ReportSection("modal", section_modal, "minutes", ("design", "modal", "recordings"), 270),
    ReportSection("unit_deployment", section_unit_deployment, "minutes", ("design", "deployment", "recordings"), 60),
    ReportSection("deployment", section_deployment, "minutes", ("design", "deployment", "recordings"), 360),
    ReportSection("materials", section_materials, "minutes", ("design",), 60, after=("unit_deployment",)),
    ReportSection("trajopt", section_trajopt, "seconds", ("design",), 15, after=("unit_deployment",)),
    ReportSection("design", section_design, "minutes", ("design",), 150),
]


def registry() -> dict[str, ReportSection]:
    """SECTIONS by name; a bare callable appended to SECTIONS becomes an entry named after it."""
    out = {}
    for s in SECTIONS:
        entry = s if isinstance(s, ReportSection) else ReportSection(s.__name__.removeprefix("section_"), s)
        out[entry.name] = entry
    return out


def select(only: str | list[str] | None) -> list[ReportSection]:
    """The sections to run, in registry order: all, or those named in `only` ('modal,deployment')."""
    reg = registry()
    if not only:
        return list(reg.values())
    names = [n.strip() for n in (only.split(",") if isinstance(only, str) else only) if n.strip()]
    unknown = [n for n in names if n not in reg]
    if unknown or not names:
        raise InputError("--only", f"unknown section(s) {', '.join(unknown) or '(none given)'} (known: {', '.join(reg)})")
    return [reg[n] for n in reg if n in names]


# ---- cache ------------------------------------------------------------------------------------------------------
def _tree_digest(root: Path, pattern: str) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob(pattern)):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def cache_key(entry: ReportSection, opts: ReportOptions) -> str:
    """sha256 of the section name, the option groups it uses, the package version, the data files and the package's code."""
    import tsdtm_drake

    pkg = Path(tsdtm_drake.__file__).parent
    payload = {"section": entry.name, "options": {g: opts.group(g) for g in entry.uses}, "version": tsdtm_drake.__version__,
               "data": _tree_digest(pkg / "data", "*"), "code": _tree_digest(pkg, "*.py"),
               "after": {n: cache_key(registry()[n], opts) for n in entry.after if n in registry()}}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _cache_load(cache: Path, key: str, staging: Path) -> Section | None:
    entry = cache / key
    meta = entry / "section.json"
    if not meta.is_file():
        return None
    sec = Section.from_dict(json.loads(meta.read_text(encoding="utf-8")))
    for rel in sec.paths():
        src, dst = entry / "files" / rel, staging / rel
        if not src.is_file():
            return None  # an incomplete entry (deleted by hand): recompute
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    return replace(sec, tables=[staging / p for p in sec.tables], files=[staging / p for p in sec.files],
                   images=[staging / p for p in sec.images], recordings=[staging / p for p in sec.recordings])


def _cache_store(cache: Path, key: str, staging: Path, sec: Section) -> None:
    """Copy a section's files into cache/<key>/ (built beside it, renamed into place: a reader never sees half an entry)."""
    if (cache / key).exists():
        return
    tmp = ensure_dir(cache, "--cache") / f".tmp-{key}-{os.getpid()}"
    rel = sec.relative_to(staging)
    for p in rel.paths():
        (tmp / "files" / p).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(staging / p, tmp / "files" / p)
    write_json(tmp / "section.json", rel.as_dict())
    try:
        os.rename(tmp, cache / key)
    except OSError:  # another run stored the same key first
        shutil.rmtree(tmp, ignore_errors=True)


# ---- running ----------------------------------------------------------------------------------------------------
class _QueueReporter(progress.Reporter):
    """In a worker: stage updates go to the parent's display as (section, line, final), at most every 0.5 s."""

    def __init__(self, q, section: str) -> None:
        super().__init__(live=False)
        self.q, self.section, self._last = q, section, 0.0

    def show(self, st: progress.Stage, final: bool) -> None:
        now = time.perf_counter()
        if final or now - self._last >= 0.5:
            self._last = now
            self.q.put((self.section, st.line(), final))

    def message(self, text: str) -> None:
        self.q.put((self.section, text, True))


_worker_queue = None


def _init_worker(q, blas_threads: int = 1) -> None:
    global _worker_queue
    _worker_queue = q
    # The sections run in parallel processes, one per core: a multi-threaded BLAS in each oversubscribes the cores, and
    # OpenBLAS's spinning threads then slow the sparse eigensolves several-fold (the design section's k = 16 sizing had
    # not finished after 9 min 44 s, 3 BLAS threads on 2 busy cores; about 2 min alone). Libraries loaded later read the
    # variables; those loaded already are limited.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(blas_threads)
    from threadpoolctl import threadpool_limits

    threadpool_limits(blas_threads)
    # Ctrl-C reaches the whole process group: the parent alone handles it (and ends the workers), so no worker prints a traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("MPLBACKEND", "Agg")


def _run_one(entry: ReportSection, staging: Path, opts: ReportOptions) -> tuple[Section, float, float]:
    """Run a section (in a worker or inline); returns the Section and its wall and CPU seconds."""
    w0, c0 = time.perf_counter(), time.process_time()
    rep = _QueueReporter(_worker_queue, entry.name) if _worker_queue is not None else progress.current()
    with progress.using(rep):
        sec = entry(staging, opts)
    return sec, time.perf_counter() - w0, time.process_time() - c0


@dataclass
class _Display:
    """The parent's view of the running sections: live line on a terminal, one line per finished section otherwise."""

    reporter: progress.Reporter
    n: int
    estimates: dict[str, float]
    workers: int
    running: dict[str, tuple[float, str]] = field(default_factory=dict)  # name -> (start, latest stage line)
    finished: int = 0
    _beat: float = field(default_factory=time.perf_counter)

    def start(self, name: str) -> None:
        self.running[name] = (time.perf_counter(), "")

    def stage(self, name: str, line: str, final: bool) -> None:
        if name in self.running:
            self.running[name] = (self.running[name][0], line)
        self.draw()

    def done(self, name: str, text: str) -> None:
        self.running.pop(name, None)
        self.finished += 1
        self.reporter.message(f"[{self.finished}/{self.n}] {text}")
        self.draw()

    def eta(self, pending: list[str]) -> float:
        """Remaining seconds if the estimates hold: pending work shared by the workers, running work's remainder."""
        now = time.perf_counter()
        left = [max(0.0, self.estimates.get(n, 10.0) - (now - t0)) for n, (t0, _) in self.running.items()]
        return (sum(left) + sum(self.estimates.get(n, 10.0) for n in pending)) / max(1, self.workers) if left or pending else 0.0

    def draw(self, pending: list[str] | None = None) -> None:
        """Terminal: redraw the live line. Log: a line with every running section at most every heartbeat_s."""
        if not self.running:
            return
        now = time.perf_counter()
        if not self.reporter.live and now - self._beat < self.reporter.heartbeat_s:
            return
        self._beat = now
        parts = [line or f"{n}: {progress.fmt_seconds(now - t0)} (usually ~{progress.fmt_seconds(self.estimates.get(n, 10))})"
                 for n, (t0, line) in self.running.items()]
        eta = f" | report ETA ~{progress.fmt_seconds(self.eta(pending or []))}" if pending is not None else ""
        if not self.reporter.live:
            self.reporter.message("  running: " + " | ".join(parts) + eta)
            return
        width = shutil.get_terminal_size((160, 20)).columns - 1
        self.reporter.stream.write("\r\x1b[2K" + (" | ".join(parts) + eta)[:width])
        self.reporter.stream.flush()


def _previous_estimates(out: Path) -> dict[str, float]:
    """Section wall times of the previous report in `out` (better than the registry's numbers on this machine)."""
    try:
        d = json.loads((out / "timings.json").read_text(encoding="utf-8"))
        return {k: float(v["wall_s"]) for k, v in d.get("sections", {}).items() if v.get("source") == "run"}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def _remove_stale_staging(out: Path) -> None:
    """Staging folders left by a killed run (SIGKILL/SIGTERM skip the clean-up) whose process is gone."""
    for p in out.glob(".staging-*"):
        try:
            os.kill(int(p.name.removeprefix(".staging-")), 0)
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except (ValueError, PermissionError):
            continue


def run_report(out_dir: str | Path = "out", opts: ReportOptions | None = None, only: str | list[str] | None = None,
               cache_dir: str | Path | None = None, workers: int = 2, reporter: progress.Reporter | None = None,
               show_progress: bool = True) -> Path:
    """Run the selected sections on opts' design and write OUT/index.html (see the module docstring for how)."""
    opts = ReportOptions() if opts is None else opts
    entries = select(only)
    created = not Path(out_dir).exists()
    out = ensure_dir(out_dir, "-o/--output").resolve()
    cache = ensure_dir(cache_dir, "--cache").resolve() if cache_dir is not None else None
    rep = reporter if reporter is not None else (progress.Reporter() if show_progress else progress.Silent())
    design = design_label(opts.spec)
    estimates = {e.name: e.estimate_s for e in entries} | _previous_estimates(out)
    _remove_stale_staging(out)
    staging = out / f".staging-{os.getpid()}"
    staging.mkdir()
    results: dict[str, tuple[Section, float, float, str]] = {}
    failures: dict[str, str] = {}
    t_start = time.perf_counter()
    display = _Display(rep, len(entries), estimates, workers)
    rep.message(f"tsdtm report: {design}; {len(entries)} section(s), {workers} worker(s), output {out}")
    try:
        todo = []
        for e in entries:
            hit = _cache_load(cache, cache_key(e, opts), staging) if cache is not None else None
            if hit is not None:
                results[e.name] = (hit, 0.0, 0.0, "cache")
                display.done(e.name, f"{e.name}: from the cache")
            else:
                todo.append(e)
        todo.sort(key=lambda e: -estimates.get(e.name, 10.0))  # longest first: the shortest makespan on few workers
        _execute(todo, staging, opts, workers, display, results, failures)
        if cache is not None:
            for name, (sec, *_rest, src) in results.items():
                if src == "run":
                    _cache_store(cache, cache_key(registry()[name], opts), staging, sec)
        with sigint_deferred():  # a Ctrl-C now waits for the index: OUT is either the previous report or the new one
            index = _publish(out, staging, entries, results, failures, opts, time.perf_counter() - t_start)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # the run made OUT and wrote nothing into it: leave no empty folder
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    total = time.perf_counter() - t_start
    rep.message("section times (wall / CPU): " + ", ".join(
        f"{n} {progress.fmt_seconds(r[1])} / {progress.fmt_seconds(r[2])}" + (" (cache)" if r[3] == "cache" else "")
        for n, r in results.items()) + f"; total {progress.fmt_seconds(total)}")
    if failures:
        raise SolveError(f"report written to {index} without section(s) " + "; ".join(f"{n}: {m}" for n, m in failures.items()))
    return index


def _execute(todo: list[ReportSection], staging: Path, opts: ReportOptions, workers: int, display: _Display,
             results: dict, failures: dict) -> None:
    def finished(e: ReportSection, get: Callable[[], tuple[Section, float, float]]) -> None:
        try:
            sec, wall, cpu = get()
        except Exception as exc:  # one failed section must not lose the others: it is listed and the run ends in an error
            failures[e.name] = f"{type(exc).__name__}: {exc}"
            display.done(e.name, f"{e.name}: FAILED ({exc})")
            return
        results[e.name] = (sec, wall, cpu, "run")
        display.done(e.name, f"{e.name}: done in {progress.fmt_seconds(wall)} (CPU {progress.fmt_seconds(cpu)})")

    names = {e.name for e in todo}

    def ready(e: ReportSection, done: set[str]) -> bool:
        return all(d not in names or d in done for d in e.after)

    if workers <= 1 or len(todo) <= 1:
        done_names: set[str] = set()
        left = list(todo)
        while left:
            e = next((x for x in left if ready(x, done_names)), left[0])
            left.remove(e)
            display.start(e.name)
            with progress.using(_InlineReporter(display, e.name)):
                finished(e, lambda e=e: _run_one(e, staging, opts))
            done_names.add(e.name)
        return
    ctx = mp.get_context("spawn")  # fork would copy pydrake's and Meshcat's threads; spawned workers start clean
    q = ctx.Queue()
    stop = threading.Event()
    pending = [e.name for e in todo]

    def pump() -> None:
        while not stop.is_set():
            try:
                name, line, final = q.get(timeout=0.25)
            except queue.Empty:
                display.draw(pending)
                continue
            display.stage(name, line, final)

    listener = threading.Thread(target=pump, daemon=True)
    listener.start()
    n = min(workers, len(todo))
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker, initargs=(q, max(1, (os.cpu_count() or 1) // n)))
    try:
        futures: dict = {}
        waiting, done_names = list(todo), set()
        while waiting or futures:
            # submit only as many as there are free workers, so `running` is what runs and a dependent waits its turn
            while len(futures) < n and (nxt := next((e for e in waiting if ready(e, done_names)), None)) is not None:
                waiting.remove(nxt)
                pending.remove(nxt.name)
                display.start(nxt.name)
                futures[pool.submit(_run_one, nxt, staging, opts)] = nxt
            if not futures:  # a dependency cycle or a failed dependency: run the rest anyway, in order
                done_names |= {e.name for e in waiting}
                continue
            done, _ = wait(futures, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                e = futures.pop(f)
                finished(e, f.result)
                done_names.add(e.name)
    except BaseException:  # interrupted (or the display failed): end the running sections now, the staging folder goes
        for proc in list(getattr(pool, "_processes", {}).values()):  # no public API ends running workers
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        stop.set()
        listener.join()
    pool.shutdown()


class _InlineReporter(progress.Reporter):
    """Inline (one worker): stage lines go straight to the display."""

    def __init__(self, display: _Display, section: str) -> None:
        super().__init__(stream=display.reporter.stream, live=display.reporter.live)
        self.display, self.section = display, section

    def show(self, st: progress.Stage, final: bool) -> None:
        now = time.perf_counter()
        if final or now - self._last_draw >= (self.min_interval_s if self.live else self.heartbeat_s):
            self._last_draw = now
            self.display.stage(self.section, st.line(), final)


# ---- publishing -------------------------------------------------------------------------------------------------
def _publish(out: Path, staging: Path, entries: list[ReportSection], results: dict, failures: dict, opts: ReportOptions,
             total_s: float) -> Path:
    """Move the sections' folders from staging into out (each replacing its predecessor), then write the index last."""
    for item in sorted(staging.iterdir()):
        dst = out / item.name
        old = out / f".old-{item.name}-{os.getpid()}"
        if dst.exists():
            os.rename(dst, old)
        os.rename(item, dst)
        if old.exists():
            shutil.rmtree(old) if old.is_dir() else old.unlink()
    sections = [(e, results[e.name][0].relative_to(staging), results[e.name]) for e in entries if e.name in results]
    timings = {"design": design_label(opts.spec), "total_wall_s": total_s,
               "sections": {e.name: {"wall_s": r[1], "cpu_s": r[2], "source": r[3], "cost": e.cost} for e, _, r in sections},
               "failed": failures}
    write_json(out / "timings.json", timings)
    md = [f"# tsdtm-drake report: {design_label(opts.spec)}", "", f"Paper: {CITATION}", ""]
    for _, sec, _ in sections:
        md += [f"## {sec.title}: {design_label(opts.spec)}", "", sec.summary, ""] + [(out / t).read_text() for t in sec.tables]
    write_text(out / "report.md", "\n".join(md))
    return write_text(out / "index.html", _index_html(out, [s for _, s, _ in sections], timings, opts.spec, failures))


def _anchor(i: int, title: str) -> str:
    return f"s{i}-" + "".join(c if c.isalnum() else "-" for c in title.lower())[:40]


def _index_html(out: Path, sections: list[Section], timings: dict, spec: RingSpec | None = None, failures: dict | None = None) -> str:
    """The index: design parameters, citation, table of contents, then per section its tables, each followed by its figures."""
    spec = RingSpec() if spec is None else spec
    design = design_label(spec)

    def rel(p: Path) -> str:
        p = Path(p)
        return html.escape((p if not p.is_absolute() else Path(os.path.relpath(p.resolve(), out.resolve()))).as_posix(), quote=True)

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>tsdtm-drake report: " + html.escape(design) + "</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
             "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:2px 6px;font-size:90%}"
             "figure{margin:.6em 0}figcaption{font-size:90%;color:#333}img{max-width:100%;border:1px solid #ddd}"
             ".rec{background:#f3f6fa;padding:.4em;border-left:3px solid #2673cc}</style></head><body>",
             f"<h1>tsdtm-drake report: {html.escape(design)}</h1>",
             f"<p><b>Paper:</b> {html.escape(CITATION)}</p>",
             "<p>Paper values are shown beside ours, never in place of them.</p>",
             "<h2 id='design'>Design</h2><table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                                                           for k, v in design_rows(spec)) + "</table>",
             "<h2>Contents</h2><ol>"]
    parts += [f"<li><a href='#{_anchor(i, s.title)}'>{html.escape(s.title)}</a></li>" for i, s in enumerate(sections)]
    parts += ["<li><a href='#timings'>Timings</a></li></ol>"]
    fig_no = 0

    def figure(img: Path, sec: Section) -> str:
        nonlocal fig_no
        fig_no += 1
        cap = sec.captions.get(Path(img).name, Path(img).stem.replace("_", " "))
        return (f"<figure><img src='{rel(img)}' alt='{html.escape(cap, quote=True)}'><figcaption>Figure {fig_no}. "
                f"{html.escape(cap)} ({html.escape(design)})</figcaption></figure>")

    for i, sec in enumerate(sections):
        parts.append(f"<h2 id='{_anchor(i, sec.title)}'>{html.escape(sec.title)}: {html.escape(design)}</h2><p>{html.escape(sec.summary)}</p>")
        placed = set()
        for t in sec.tables:
            parts.append(_md_table_to_html((out / t if not Path(t).is_absolute() else Path(t)).read_text(), spec))
            for img in sec.images:
                if sec.after.get(Path(img).name) == Path(t).name:
                    parts.append(figure(img, sec))
                    placed.add(Path(img).name)
        parts += [figure(img, sec) for img in sec.images if Path(img).name not in placed]
        for r in sec.recordings:
            cap = sec.captions.get(Path(r).name, "Meshcat recording")
            parts.append(f"<p class='rec'>Recording (Meshcat, self-contained HTML; press play in its Animations menu): "
                         f"<a href='{rel(r)}'>{rel(r)}</a>. {html.escape(cap)}</p>")
        if sec.files:
            parts.append("<p>Files: " + ", ".join(f"<a href='{rel(f)}'>{rel(f)}</a>" for f in sec.files) + "</p>")
    for name, msg in (failures or {}).items():
        parts.append(f"<h2>{html.escape(name)}: failed</h2><p>{html.escape(msg)}</p>")
    rows = timings.get("sections", {}) if isinstance(timings.get("sections"), dict) else {}
    parts.append("<h2 id='timings'>Timings</h2><table><tr><th>section</th><th>wall</th><th>CPU</th><th>from</th></tr>" + "".join(
        f"<tr><td>{html.escape(k)}</td><td>{v['wall_s']:.1f} s</td><td>{v['cpu_s']:.1f} s</td><td>{v['source']}</td></tr>"
        for k, v in rows.items()) + "</table>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _md_table_to_html(md: str, spec: RingSpec | None = None) -> str:
    """Markdown headings and tables to HTML; a heading that does not name the ring gets the design appended."""
    label = compare.ring_label(spec) if spec is not None else None
    out, in_table = [], False
    for line in md.splitlines():
        if line.startswith("### "):
            head = line[4:]
            if label and label not in head:
                head += f" ({design_label(spec)})"
            out.append(f"<h3>{html.escape(head)}</h3>")
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-: "):
                continue
            tag = "th" if not in_table else "td"
            if not in_table:
                out.append("<table>")
                in_table = True
            out.append("<tr>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in cells) + "</tr>")
        elif in_table:
            out.append("</table>")
            in_table = False
            if line.strip():
                out.append(f"<p>{html.escape(line)}</p>")
        elif line.strip():
            out.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        out.append("</table>")
    return "\n".join(out)
