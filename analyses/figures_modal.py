"""Figures for docs/modal.md: mode-shape sheet, convergence, f1 against aperture, hinge-stiffness sweep.

    python analyses/figures_modal.py [-o docs/figures]

Default ring cantilevered at the default k (tsdtm_drake/data/structure.json); a few minutes.
"""

import argparse
import sys
from dataclasses import replace

from tsdtm_drake import progress
from tsdtm_drake.model.compare import ring_label
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.io import ensure_dir
from tsdtm_drake.outputs.modal import mode_sheet, plot_convergence, plot_hinge_sweep, plot_sizes
from tsdtm_drake.structure.modal import ModalProblem
from tsdtm_drake.structure.studies import VARIANTS, ConvergenceStudy, convergence, hinge_sweep, paper_f1, size_table

progress.install(progress.Reporter(sys.stdout))  # the studies' steps, one line each

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="docs/figures")
args = parser.parse_args()
out = ensure_dir(args.output)

spec = RingSpec()
p = ModalProblem(Mechanism(spec))
print("wrote", mode_sheet(p, p.solve(6), out / "modal_mode_shapes.png"))
conv = sum((convergence(replace(spec, variant=v)) for v in VARIANTS), ConvergenceStudy(()))
print("wrote", plot_convergence(conv, out / "modal_convergence.png"))
print("wrote", plot_sizes(size_table(spec=spec), out / "modal_sizes.png"))
sweep = [r for v in VARIANTS for r in hinge_sweep(replace(spec, variant=v))]
paper = {v: f for v in VARIANTS if (f := paper_f1(v, spec.aperture, spec.units)) is not None}
print("wrote", plot_hinge_sweep(sweep, out / "modal_hinge_sweep.png", paper, ring_label(spec)))
