"""The reliability-based optimum of the default ring (P(f1 >= f_min) >= target under data/uncertainty.json's inputs) against
a deterministic optimum (--design, default docs/data/design_default_optimum.json), both checked by a Monte Carlo on the converged model.

    nice python analyses/design_reliability.py [--design docs/data/design_default_optimum.json] [--target 0.99] [--samples 2000]
        [--seed 0] [--out docs]

Writes OUT/data/design_reliability_default.json and OUT/figures/design_reliability.png (docs/design.md,
Reliability-based design). The members are re-sized on the k = refine model at the deterministic optimum's geometry
(optimize/design/rbdo.py), starting from its sizing.
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from tsdtm_drake import progress
from tsdtm_drake.optimize.design.model import VARIABLES, RingDesign
from tsdtm_drake.optimize.design.rbdo import solve_reliability
from tsdtm_drake.optimize.design.sqp import Problem
from tsdtm_drake.outputs.design_reliability import reliability_figure
from tsdtm_drake.outputs.io import json_text, strict
from tsdtm_drake.uncertainty.design_reliability import mc_check, scatter_of
from tsdtm_drake.uncertainty.inputs import load_inputs

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--target", type=float, default=0.99)
parser.add_argument("--samples", type=int, default=2000)
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--out", default="docs")
parser.add_argument("--design", default="docs/data/design_default_optimum.json", help="the deterministic optimum (optimize-design JSON)")
args = parser.parse_args()
out = Path(args.out)
det = json.loads(Path(args.design).read_text())
dd = det["design"]
v_det = np.array([math.radians(dd["deployed_angle_deg"]) if n == "deployed_angle_rad" else dd[n] for n in VARIABLES])
inputs = load_inputs()
scatter, angle_std = scatter_of(inputs)
with progress.using(progress.Reporter()):
    design = RingDesign(dd["units"], None, material_name=dd["material"])
    design = RingDesign(dd["units"], design.config.segments.refine, material_name=dd["material"])
    f_min = design.config.requirements.f_min_hz
    problem = Problem(f_min=f_min, fix_geometry=True, reliability=args.target, scatter=scatter, angle_std=angle_std)
    t0 = time.perf_counter()
    sol = solve_reliability(design, problem, v_det)
    t_sqp = time.perf_counter() - t0
    print(f"reliability-based optimum: {sol.status}, {sol.responses.mass:.3f} kg ({t_sqp:.0f} s)", flush=True)
    mc_rel = mc_check(design, sol.v, inputs, f_min, args.samples, args.seed)
    mc_det = mc_check(design, v_det, inputs, f_min, args.samples, args.seed, check_samples=1)
res = {"_about": "analyses/design_reliability.py: reliability-based optimum of the default ring against the deterministic one "
                 f"({args.design}), Monte Carlo on the converged model (docs/design.md, Reliability-based design)",
       "command": (f"nice python analyses/design_reliability.py --design {args.design} --target {args.target:g} --samples {args.samples} "
                   f"--seed {args.seed}"),
       "reliability_target": args.target, "f_min_hz": f_min,
       "deterministic": {"mass_kg": det["mass_kg"], "frequency_hz": det["frequency_hz"], "mc": mc_det},
       "reliability_based": {**sol.as_dict(), "solve_wall_time_s": t_sqp, "mc": mc_rel},
       "mass_penalty_kg": sol.responses.mass - det["mass_kg"], "mass_penalty_rel": sol.responses.mass / det["mass_kg"] - 1}
(out / "data").mkdir(parents=True, exist_ok=True)
(out / "data" / "design_reliability_default.json").write_text(json_text(strict(res), indent=1))
reliability_figure({"mass_kg": det["mass_kg"], "mc": mc_det}, {"mass_kg": sol.responses.mass, "mc": mc_rel}, f_min,
                   out / "figures" / "design_reliability.png", args.target)
for name, mc in (("deterministic", mc_det), ("reliability-based", mc_rel)):
    print(f"{name}: P(f1 >= f_min) = {mc['p_meets_f_min']:.4f} {mc['p_meets_f_min_ci95']}, f1 mean {mc['f1_mean_hz']:.5f} Hz, "
          f"std {mc['f1_std_hz']:.5f} Hz (first order {mc['first_order']})")
print(f"mass penalty {res['mass_penalty_kg']:+.3f} kg ({100 * res['mass_penalty_rel']:+.2f} %)")
