"""The modal section: deployed-ring modes on the Drake structural plant, the FE check, convergence, sizes, sensitivity."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.io import ensure_dir, write_csv, write_json, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label, name_of
from tsdtm_drake.outputs.report.section import Section


def _label(spec: RingSpec, variants: tuple[str, ...], apertures: tuple[float, ...] | None = None) -> str:
    """A design label for a study over several variants (and apertures): '25 m / 12 units, with-links and without-links, ...'."""
    ring = design_label(spec).split(",")[0]
    if apertures is not None:
        ring = f"D = {', '.join(f'{a:g}' for a in apertures)} m / {spec.units} units"
    return f"{ring}, {' and '.join(variants)}, {name_of(spec.material)}, {name_of(spec.section)}"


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
    with progress.current().stage("modal", total=_modal_steps(plan), unit="solve"):  # the study's progress.note steps
        study = modal_study(plan)
    return write_modal_section(study, out, opts.recordings if recording is None else recording)


def write_modal_section(study, out: Path, recording: bool = True) -> Section:
    """Write a computed structure.studies.ModalStudy: tables, CSV/JSON, mode sheets, study plots, optionally the Meshcat recording."""
    from tsdtm_drake.outputs.modal import mode_sheet, modes_markdown, modes_rows, plot_convergence, plot_hinge_sweep, plot_sizes, record_modes

    d = ensure_dir(out / "modal")
    spec, k = study.plan.spec, study.segments
    sec = Section(f"Modal analysis of the deployed ring (Drake structural plant, k = {k})", design=_label(spec, study.plan.variants))
    summary = study.summary()
    for c in study.cases:
        tag = f"{c.variant}_{c.boundary}"
        title = f"{study.label}, {c.variant}, {c.boundary}" + (": Drake vs FE" if c.fe else "")
        table = write_text(d / f"modes_{tag}.md", modes_markdown(c.result, c.fe, title))
        sec.tables.append(table)
        sec.files += [write_csv(d / f"modes_{tag}.csv", modes_rows(c.result, c.fe)),
                      write_json(d / f"modes_{tag}.json", c.result.as_dict() | (c.fe.as_dict() if c.fe else {}))]
        sec.designs[f"modes_{tag}.json"] = design_label(replace(spec, variant=c.variant))
        if c.boundary == "cantilever":
            sec.figure(mode_sheet(c.problem, c.result, d / f"mode_shapes_{tag}.png"),
                       f"First mode shapes of the {study.label} ring, {c.variant}, cantilevered: deformed (palette colours) over "
                       "undeformed (grey), oblique view; frequency and description above each panel.", table,
                       design=design_label(replace(spec, variant=c.variant)))
    if recording:
        v = study.toy_variant
        rec = record_modes(Mechanism(replace(spec, variant=v)), d / f"mode_shapes_{v}_cantilever.html")
        sec.recording(Path(rec["path"]), f"Mode shapes of the {study.label} ring ({v}, cantilevered) on its own k = {rec['segments']} "
                      f"model: mode j plays during [{rec['seconds_per_mode']:g}(j-1), {rec['seconds_per_mode']:g} j) s; "
                      + ", ".join(f"mode {j + 1} {f:.4f} Hz" for j, f in enumerate(rec["frequencies_hz"])) + ".",
                      design=design_label(replace(spec, variant=v)))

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
               "beside the paper's values where it gives them.", table, design=_label(spec, study.plan.variants, study.plan.apertures))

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
