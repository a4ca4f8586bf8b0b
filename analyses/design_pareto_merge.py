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

from tsdtm_drake.outputs.design import write_pareto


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
    for path in write_pareto(rows, Path(args.output) / "data" / "design_pareto.csv", Path(args.output) / "figures" / "design_pareto.png"):
        print(path)
    for r in rows:
        show = ("units", "f_min_hz", "mass_kg", *(k for k in r if re.fullmatch(r"f1_k\d+_hz", k)), "corrections", "active", "infeasible")
        print({k: r[k] for k in show if r.get(k) is not None})


if __name__ == "__main__":
    main()
