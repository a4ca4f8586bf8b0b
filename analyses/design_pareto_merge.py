"""Merge the Pareto points of several `design_study.py` runs (one per N or per f_min range) into one CSV and one plot.

    python analyses/design_pareto_merge.py RUN_DIR_OR_CSV_OR_LOG ... [-o docs]

Each input is a run's design_pareto.csv (or its directory), or the log of a run stopped before it wrote the CSV (its
`pareto {...}` lines). Rows are keyed by (N, f_min); a later input replaces an earlier one. Writes
data/design_pareto.csv and figures/design_pareto.png under -o through outputs/. A point is on a curve only when it
meets f_min on the verification model (an open marker at the f1 it reaches there); an infeasible f_min is kept as a
row with the best f1 reached on the verification model (a dotted line in the plot); an N whose fixed geometry does not fit
the fairing is named in the plot.
"""

import argparse
import ast
import csv
import re
from pathlib import Path

from tsdtm_drake.outputs.design import pareto_figure
from tsdtm_drake.outputs.io import write_csv


def read_rows(src: Path) -> list[dict]:
    if src.is_dir():
        src = src / "design_pareto.csv"
    if src.suffix == ".csv":
        with src.open() as fh:
            return [{k: v for k, v in r.items() if v != ""} for r in csv.DictReader(fh)]
    lines = [line[len("pareto "):] for line in src.read_text().splitlines() if line.startswith("pareto {")]
    return [ast.literal_eval(re.sub(r"np\.float64\(([^)]*)\)", r"\1", line)) for line in lines]  # numpy scalars print as np.float64(x)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("inputs", nargs="+", type=Path)
    parser.add_argument("-o", "--output", default="docs")
    args = parser.parse_args()
    merged: dict[tuple[int, float], dict] = {}
    for src in args.inputs:
        for r in read_rows(src):
            merged[(int(r["units"]), float(r["f_min_hz"]))] = r
    rows = [merged[k] for k in sorted(merged)]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    curves: dict[int, list[tuple[float, float]]] = {}
    limits: dict[int, float] = {}
    achieved: dict[int, list[tuple[float, float]]] = {}
    notes: dict[int, str] = {}
    ks = sorted({k[len("f1_k"):-len("_hz")] for k in keys if re.fullmatch(r"f1_k\d+_hz", k)})
    for r in rows:
        n, f = int(r["units"]), float(r["f_min_hz"])
        if str(r.get("meets_f_min_verified")) == "True":
            curves.setdefault(n, []).append((f, float(r["mass_kg"])))
            achieved.setdefault(n, []).append((min(float(r[f"f1_k{k}_hz"]) for k in ks), float(r["mass_kg"])))
        elif m := re.search(r"best f1 reached ([0-9.eE+-]+) Hz", str(r.get("infeasible", ""))):
            limits[n] = max(limits.get(n, 0.0), float(m.group(1)))
        elif m := re.search(r"infeasible at any sizing: (.*?) \(", str(r.get("infeasible", ""))):
            notes[n] = f"N = {n}: {m.group(1)}, infeasible at any f_min"
    out = Path(args.output)
    geo = {(float(r["aperture_m"]), float(r["deployed_angle_deg"])) for r in rows}
    title = "; ".join(f"D = {a:g} m, angle {b:g} deg fixed" for a, b in sorted(geo)) + f", each point verified on k = {', '.join(ks)}"
    print(write_csv(out / "data" / "design_pareto.csv", [{k: r.get(k) for k in keys} for r in rows]))
    print(pareto_figure(curves, out / "figures" / "design_pareto.png", limits, title, achieved, [notes[n] for n in sorted(notes)]))
    for r in rows:
        show = ("units", "f_min_hz", "mass_kg", *(f"f1_k{k}_hz" for k in ks), "corrections", "active", "infeasible")
        print({k: r[k] for k in show if r.get(k) is not None})


if __name__ == "__main__":
    main()
