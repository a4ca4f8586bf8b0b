"""First natural frequency against hinge stiffness, tube section and the joint modelling choices; what would give the paper's value.

    python analyses/modal_sensitivity.py [-o out/modal_sensitivity] [--segments K]

Default ring, cantilevered. One structural model per case, shared (structure.studies.ModelBank): hinge
stiffness and the joint choices change only bushing constants in its context; sections, the spacecraft
interface and the post-centred pins are models of their own. The three softenings of a "realistic" clevis
(pins, collar locks, segment shear) are solved one at a time, also at k = 8 and 16 (softenings_against_k.csv).
The matching step asks which hinge stiffness,
and which factor on the tubes' bending stiffness, would put f1 at the paper's value for this ring
(tsdtm_drake/data/reference/paper_values.json).
"""

import argparse
import sys

from tsdtm_drake import progress
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs.io import ensure_dir, write_csv, write_json, write_text
from tsdtm_drake.outputs.modal import plot_hinge_sweep
from tsdtm_drake.structure.studies import sensitivity

progress.install(progress.Reporter(sys.stdout))  # the studies' steps, one line each

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="out/modal_sensitivity")
parser.add_argument("--segments", type=int, default=None)
args = parser.parse_args()
out = ensure_dir(args.output)

study = sensitivity(RingSpec(), segments=args.segments)
write_csv(out / "hinge_sweep.csv", [r.as_dict() for r in study.hinge])
write_csv(out / "section_sweep.csv", [r.as_dict() for r in study.sections])
write_csv(out / "joint_choices.csv", [r.as_dict() for r in study.choices])
write_csv(out / "softenings_against_k.csv", study.softenings.csv_rows())
write_json(out / "match_paper.json", [m.as_dict() for m in study.matches])
write_text(out / "sensitivity.md", study.markdown())
plot_hinge_sweep(list(study.hinge), out / "hinge_sweep.png", study.paper_f1(), study.label)
print(study.markdown())
print(f"wrote {out}")
