"""The design section: the paper's two designs through our model and a min-mass member sizing of the report's design.

The sizing is the `tsdtm optimize-design` route without its geometry stage: the five member groups sized at the report's
aperture and deployed angle (where the geometry-free SQP ends: both at their bounds), on the k-element model first and
then re-sized on the verify-k model (data/design.json `segments`). The per-material table of
analyses/design_materials.py is not recomputed here (hours of SNOPT); the summary names its command.
"""

from __future__ import annotations

from pathlib import Path

from tsdtm_drake.outputs.io import ensure_dir
from tsdtm_drake.outputs.report.options import ReportOptions, design_label, name_of
from tsdtm_drake.outputs.report.section import Section


def section_design(out: Path, opts: ReportOptions) -> Section:
    """Design optimisation of opts.spec (units, aperture, deployed angle, material): the paper's designs beside ours."""
    from tsdtm_drake.optimize.design.model import design_for_spec
    from tsdtm_drake.optimize.design.paper import paper_designs

    spec = opts.spec
    return sizing_section(out, design_for_spec(spec), paper_designs(None), design_label(spec), spec.units, spec.aperture,
                          spec.deployed_angle, spec.material, lambda cfg: design_for_spec(spec, config=cfg))


def sizing_section(out: Path, design, rows: list, label: str, units: int, aperture: float, angle: float, material,
                   with_config) -> Section:
    """The min-mass member sizing of `design` (a RingDesign of the report's ring; `with_config(cfg)` the same ring on another
    DesignConfig) at its baseline geometry, on the verify-k model, as `rows` + its row, its outputs in out/design."""
    import math

    from tsdtm_drake.optimize.design.model import fairing_misfit, verification_label
    from tsdtm_drake.optimize.design.paper import solution_row
    from tsdtm_drake.optimize.design.refine import solve_refined
    from tsdtm_drake.optimize.design.sqp import Problem
    from tsdtm_drake.outputs.design import write_design_outputs, write_optimum_model

    d = ensure_dir(out / "design")
    paper = bool(rows)
    cfg = design.config
    kv = cfg.segments.verify
    v0 = design.baseline()
    f_min = cfg.requirements.f_min_hz
    where = f"N = {units}, {aperture:g} m, {math.degrees(angle):.4g} deg, {name_of(material)}"
    misfit = fairing_misfit(design, v0[0], v0[1])
    waived = ""
    if misfit:  # the envelope is the geometry's, which the sizing keeps: size the members for the rest, and say so
        waived = (f" This geometry does not fit the fairing ({'; '.join(misfit)}; {cfg.fairing.name}), whatever the members: "
                  "they are sized here without the fairing requirement (`tsdtm optimize-design` chooses N and the geometry).")
        geo = design.geometry(v0[0], v0[1])  # a fairing twice the bundle (plus margin): the requirement never binds here
        margin = cfg.fairing.stowed_margin_m
        roomy = {"diameter_m": 2.0 * geo.stowed_diameter + margin, "height_m": 2.0 * geo.stowed_height + margin}
        design = with_config(cfg.with_(fairing=roomy))
    sec = Section("Design optimisation", "", design=label)
    sol = solve_refined(design, Problem(fix_geometry=True), kv, kv, v0=v0)
    result, history, files = sol.as_dict(), None, []
    if sol.infeasible:  # no sizing meets the requirements at this design: the section says which
        summary = f"Minimum mass, {where}: no design meets the requirements: {sol.message}."
    else:
        ver = sol.verified
        rows.append(solution_row(f"min-mass sizing ({where})", sol))
        history = sol.history
        f1v, co = ver["frequencies_hz"][0], ver.get("coarse", {})
        coarse = (f"; the k = {co['segments']} stage, its start, {co['mass_kg']:.1f} kg" if co else "")
        summary = (f"Minimum mass with f1..f{cfg.requirements.modes_constrained} >= {f_min:g} Hz, members sized at {where} on the "
                   f"k = {ver['sqp_segments']} model: {sol.responses.mass:.1f} kg, converged f1 {f1v:.4f} Hz ({verification_label(ver)}; "
                   f"{'meets' if ver['meets_f_min'] else 'MISSES'} f_min{coarse}). SNOPT: {sol.solver_status}, {sol.iterations} major "
                   f"iterations, {sol.evaluations} evaluations, {sol.solve_time_s:.0f} s. Active: {', '.join(sol.active)}.")
        files = write_optimum_model(d, design, sol.v, record=False)
    title = f"SQP convergence: min-mass sizing, {where}"
    files = write_design_outputs(d, result, rows, history, f_min=f_min, title=title) + files
    sec.summary = summary + waived + (" Paper values only beside ours (docs/design.md). The per-material minimum mass is not recomputed "
                                      "by the report: `python analyses/design_materials.py`." if paper else "")
    sec.tables.append(d / "design_table.md")
    for f in files:
        if f.suffix == ".png":
            sec.figure(f, f"SQP convergence of the min-mass sizing ({where}): mass and f1 per model evaluation.")
        elif f.suffix in (".json", ".csv", ".sdf"):
            sec.files.append(f)
    return sec
