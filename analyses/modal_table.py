"""The paper's modal table and 1-DoF model against ours: f1 for 6, 15, 25, 30 m with and without links, f ~ D^alpha.

    python analyses/modal_table.py [-o out/modal_table] [--segments K]

Cantilevered at the base post, default unit count, section and joints (tsdtm_drake/data/structure.json). Prints
ours beside the paper's ANSYS values with the deviation, the fitted exponents alpha (ours, paper)
and the paper's energy formula with its own inputs (paper_values.json) and with our deployment mode's stiffness and mass.
"""

import argparse
import sys

from tsdtm_drake import progress
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.io import ensure_dir, write_csv, write_json, write_text
from tsdtm_drake.outputs.modal import plot_sizes
from tsdtm_drake.structure.modal import ModalProblem
from tsdtm_drake.structure.paper_model import compare_toy
from tsdtm_drake.structure.studies import size_table

progress.install(progress.Reporter(sys.stdout))  # the studies' steps, one line each

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="out/modal_table")
parser.add_argument("--segments", type=int, default=None)
args = parser.parse_args()
out = ensure_dir(args.output)

table = size_table(segments=args.segments)
write_csv(out / "modal_sizes.csv", table.csv_rows())
write_json(out / "modal_alpha.json", table.fit_dicts())
write_text(out / "modal_sizes.md", table.markdown())
plot_sizes(table, out / "modal_sizes.png")
print(table.markdown())

p = ModalProblem(Mechanism(RingSpec()), args.segments)
toy = compare_toy(p, p.solve(1, describe_modes=False).frequencies_hz[0])
write_json(out / "one_dof_model.json", toy.as_dict())
write_text(out / "one_dof_model.md", toy.markdown())
print(toy.markdown())
print(f"wrote {out}")
