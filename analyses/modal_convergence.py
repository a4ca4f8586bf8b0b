"""Convergence of the Drake structural model in the number of elements per tube k (the paper's Table 4 / Fig. 6 analogue).

    python analyses/modal_convergence.py [-o out/modal_convergence] [--ks 1 2 4 8 16 32]

For the default ring with and without links and for a single unit (cantilevered), prints the
first six frequencies for each k and the largest change from the previous k, writes CSV/Markdown and
a plot, and says which k first changed the first six by less than 1 % (the default in tsdtm_drake/data/structure.json).
"""

import argparse
import sys
from dataclasses import replace

from tsdtm_drake import progress
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs.io import ensure_dir, write_csv, write_text
from tsdtm_drake.outputs.modal import plot_convergence
from tsdtm_drake.structure.studies import ConvergenceStudy, convergence

progress.install(progress.Reporter(sys.stdout))  # the studies' steps, one line each

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="out/modal_convergence")
parser.add_argument("--ks", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
args = parser.parse_args()
out = ensure_dir(args.output)

spec = RingSpec()
study = ConvergenceStudy(())
for s in (spec, replace(spec, variant="without-links"), replace(spec, units=1)):
    sub = convergence(s, args.ks)
    print(f"-> {s.variant}, {s.units} unit(s): first k with < 1 % change: {sub.converged_segments(s.variant, s.units)}")
    study = study + sub
write_csv(out / "convergence.csv", study.csv_rows())
write_text(out / "convergence.md", study.markdown(wall=True))
plot_convergence(study, out / "convergence.png")
print(study.markdown(wall=True))
print(f"wrote {out}")
