"""The paper's material selection reproduced: thermal filter, SVM on documented labels, score; indices and Pareto.

    python analyses/materials_selection.py [-o out/materials] [--docs]

Runs the pipeline on the paper's seven rows and on the whole database (strict: a blank max service
temperature fails the filter; what-if: it passes), prints the tables and writes the Ashby/Pareto and SVM
decision-boundary figures (--docs: into docs/figures, and the selection CSV into docs/data).
"""

import argparse
from pathlib import Path

from tsdtm_drake.config import materials
from tsdtm_drake.optimize.design.materials import CTE_MAX, SPECIFIC_MODULUS_MIN, index_table, select
from tsdtm_drake.outputs.io import ensure_dir, write_csv
from tsdtm_drake.outputs.materials import ashby_plot, svm_boundary_plot

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="out/materials")
parser.add_argument("--docs", action="store_true")
args = parser.parse_args()
out = ensure_dir(args.output)
rows = list(materials().values())
runs = {"paper rows": select([m for m in rows if m.paper_row]), "database, strict": select(rows),
        "database, blank max passes": select(rows, unknown_passes=True)}
for label, s in runs.items():
    sv = s.svm
    print(f"{label}: selected {s.selected}; SVM {sv.n_train} rows ({sv.n_suitable} suitable), {sv.cv_folds}-fold CV accuracy "
          f"{sv.cv_accuracy:.3f} +- {sv.cv_accuracy_std:.3f}")
    for r in s.rows:
        if r["score"] is not None:
            print(f"    {r['name']:<22} score {r['score']:.3f}")
table = index_table(rows)
print("Pareto (max E/rho, min |CTE|):", [r["name"] for r in table if r["pareto_E/rho_vs_CTE"]])
for key in ("E/rho", "E^0.5/rho", "E^(1/3)/rho", "k/|CTE|"):
    best = sorted((r for r in table if r[key] is not None), key=lambda r: -r[key])[:3]
    print(f"top {key}: " + ", ".join(f"{r['name']} ({r[key]:.3g})" for r in best))
sel = [{"name": r["name"], "paper_row": r["paper_row"], "verified": r["verified"], "passes_thermal_filter": r["passes_thermal_filter"],
        "filter_reason": r["filter_reason"],
        "label_suitable": r["label_suitable"], "svm_suitable": r["svm_suitable"], "score_strict": r["score"],
        "score_blank_max_passes": w["score"], **{k: t[k] for k in ("E/rho", "E^0.5/rho", "E^(1/3)/rho", "1/|CTE|", "k/|CTE|", "pareto_E/rho_vs_CTE")}}
       for r, w, t in zip(runs["database, strict"].rows, runs["database, blank max passes"].rows, table, strict=True)]
write_csv(out / "materials_selection.csv", sel)
fig_dir = Path("docs/figures") if args.docs else out
ashby_plot(rows, table, fig_dir / "materials_ashby.png", runs["database, strict"].selected)
svm_boundary_plot(rows, fig_dir / "materials_svm.png", SPECIFIC_MODULUS_MIN, CTE_MAX)
if args.docs:
    write_csv(Path("docs/data/materials_selection.csv"), sel)
print(f"wrote {out / 'materials_selection.csv'}")
