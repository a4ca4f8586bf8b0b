"""The materials section: the paper's selection pipeline on our database, indices, thermal distortion, kinematic fit."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from tsdtm_drake.model import compare
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.outputs.io import ensure_dir, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label
from tsdtm_drake.outputs.report.section import Section

DATABASE = "the material database (tsdtm_drake/data/materials.csv), no design"


def yes_no(x) -> str:
    """A table cell for a flag: yes / no, and — where it does not apply (None)."""
    return "—" if x is None else ("yes" if x else "no")


def section_materials(out: Path, opts: ReportOptions) -> Section:
    """Material selection (the paper's pipeline), indices, thermal distortion of the report's ring, GA-SQP-NN fit of the unit run."""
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
    md = ["### Selection (thermal filter -> SVM -> score) from the material database", "",
          "| material | paper row | filter | SVM suitable | score | E/rho (MJ/kg) |",
          "|---|---|---|---|---:|---:|"]
    for r, t in zip(full.rows, table, strict=True):
        sc = "—" if r["score"] is None else f"{r['score']:.3f}"
        er = "—" if t["E/rho"] is None else f"{t['E/rho'] / 1e6:.1f}"
        md.append(f"| {r['name']} | {yes_no(r['paper_row'])} | {yes_no(r['passes_thermal_filter'])} | {yes_no(r['svm_suitable'])} | {sc} | {er} |")
    sv = full.svm
    md += ["", f"Selected: **{full.selected}** (database), **{paper.selected}** (paper's rows only); SVM {sv.cv_folds}-fold CV accuracy "
           f"{sv.cv_accuracy:.3f} on {sv.n_train} labelled rows (labels: docs/materials.md)."]
    mech = Mechanism(opts.spec)
    md += ["", f"### Thermal distortion, {mech.mat.name}, {compare.ring_label(opts.spec)} (top-ring nodes, um)", "",
           "| case | support | radius change | rms radial | rms out of plane | max out of plane |", "|---|---|---:|---:|---:|---:|"]
    sec = Section("Materials and thermal distortion", "The paper's material pipeline on our sourced database, performance indices and the "
                  "Pareto front, LEO thermal distortion of the ring, and the paper's GA-SQP-NN kinematic fit (docs/materials.md).",
                  design=design_label(opts.spec))
    table_md = d / "materials.md"
    tm = ThermalModel(mech)
    for case, b in (("soak-cold", "free"), ("soak-hot", "free"), ("gradient", "free"), ("gradient", "cantilever")):
        sol = tm.solve(case, b)
        r = sol.result
        md.append(f"| {case} | {b} | {r.radius_change_m * 1e6:.1f} | {r.rms_radial_m * 1e6:.2f} | {r.rms_out_of_plane_m * 1e6:.2f} | "
                  f"{r.max_out_of_plane_m * 1e6:.2f} |")
        if case == "gradient" and b == "free":
            path, scale = deformed_shape_plot(sol, d / "thermal_gradient.png")
            sec.figure(path, f"Thermal distortion under the LEO through-thickness gradient, free-free: the ring from above, displacements "
                       f"exaggerated {scale:g} times (left), and the top-ring nodes' radial and out-of-plane residuals around the ring "
                       "(right).", table_md)
    sec.figure(ashby_plot(rows, table, d / "ashby_pareto.png", full.selected),
               "Candidate materials: specific modulus E/rho against |CTE|, the Pareto front of the two and the selected material.",
               table_md, design=DATABASE)
    sec.figure(svm_boundary_plot(rows, d / "svm_boundary.png", SPECIFIC_MODULUS_MIN, CTE_MAX),
               "The SVM's decision boundary (RBF kernel) in log specific modulus and CTE, with the rule's labels and thresholds.",
               table_md, design=DATABASE)
    kin = out / "deployment_unit" / "kinematics_unit0.csv"
    if kin.is_file():
        from tsdtm_drake.optimize.design.kinematic_fit import fit_curve

        with kin.open(encoding="utf-8") as f:
            data = list(csv.DictReader(f))
        t = np.array([float(r["time_s"]) for r in data])
        curves = {}
        md += ["", f"### GA-SQP-NN vs MLPRegressor on the unit's curves (held-out RMS), {design_label(replace(opts.spec, units=1))}", "",
               "| channel | GA-SQP-NN | MLP (lbfgs) | fit s GA+SQP / MLP |", "|---|---:|---:|---:|"]
        for col in ("v_A_m_s", "w_L1_rad_s", "a_A_m_s2", "alpha_L1_rad_s2"):
            rep, pred = fit_curve(t, np.array([float(r[col]) for r in data]))
            curves[col] = pred | {"ga_sqp_rms": rep.ga_sqp_rms_test, "mlp_rms": rep.mlp_rms_test}
            md.append(f"| {col} | {rep.ga_sqp_rms_test:.3g} | {rep.mlp_rms_test:.3g} | {rep.ga_s + rep.sqp_s:.1f} / {rep.mlp_s:.1f} |")
        sec.figure(kinematic_fit_plot(curves, d / "kinematic_fit.png"),
                   "GA-SQP-NN and scikit-learn's MLPRegressor fitted to the unit deployment's curves against time (velocity and "
                   "acceleration of point A, angular rate and acceleration of link L1), beside the plant's curves and the held-out "
                   "samples.", table_md,
                   design=design_label(replace(opts.spec, units=1)))
    sec.tables.append(write_text(table_md, "\n".join(md) + "\n"))
    return sec
