"""The reliability-based optimum of the default ring (P(f1 >= f_min) >= target under data/uncertainty.json's inputs) against
a deterministic optimum (--design, default docs/data/design_default_optimum.json), both checked by a Monte Carlo on the
converged model (each sample's modes extrapolated from the reduced k = 32 and 64 models).

    nice -n 5 python analyses/design_reliability.py [--design docs/data/design_default_optimum.json] [--target 0.99]
        [--samples 2000] [--seed 0] [--out docs] [--solution FILE]

Writes OUT/data/design_reliability_optimum.json (the SQP's solution, the two Monte Carlos' summaries, the mass penalty),
OUT/data/design_reliability_f1.csv (every sample's converged f1 at both optima) and OUT/figures/design_reliability.png
(docs/design.md, Reliability-based design). The members are re-sized on the k = refine model at the deterministic
optimum's geometry (optimize/design/rbdo.py, the route of `tsdtm optimize-design --reliability`), starting from its
sizing. --solution FILE: the SQP stage's result of an earlier run of this script (its `reliability_based.v`, timings),
so only the Monte Carlos are run.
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
from tsdtm_drake.outputs.io import json_text, strict, write_csv
from tsdtm_drake.uncertainty.design_reliability import mc_check, scatter_of
from tsdtm_drake.uncertainty.inputs import load_inputs

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--target", type=float, default=0.99)
parser.add_argument("--samples", type=int, default=2000)
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--out", default="docs")
parser.add_argument("--design", default="docs/data/design_default_optimum.json", help="the deterministic optimum (optimize-design JSON)")
parser.add_argument("--solution", default=None, help="reuse the SQP stage of an earlier run (this script's JSON)")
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
    if args.solution is None:
        problem = Problem(f_min=f_min, fix_geometry=True, reliability=args.target, scatter=scatter, angle_std=angle_std)
        t0, c0 = time.perf_counter(), time.process_time()
        sol = solve_reliability(design, problem, v_det)
        rb = {**sol.as_dict(), "v": sol.v.tolist(), "solve_wall_time_s": time.perf_counter() - t0, "solve_cpu_time_s": time.process_time() - c0}
    else:
        rb = json.loads(Path(args.solution).read_text())["reliability_based"]
    print(f"reliability-based optimum: {rb['status']}, {rb['mass_kg']:.3f} kg ({rb['solve_wall_time_s']:.0f} s wall)", flush=True)
    if rb["status"] == "infeasible":
        raise SystemExit(f"the reliability-based SQP ended infeasible: {rb.get('status_note')}")
    v_rel = np.asarray(rb["v"], float)
    mc_rel = mc_check(design, v_rel, inputs, f_min, args.samples, args.seed)
    mc_det = mc_check(design, v_det, inputs, f_min, args.samples, args.seed, check_samples=1)
penalty = rb["mass_kg"] - det["mass_kg"]
res = {"_about": "analyses/design_reliability.py: reliability-based optimum of the default ring against the deterministic one "
                 f"({args.design}), each checked by a Monte Carlo on the converged model (docs/design.md, Reliability-based design)",
       "command": (f"nice -n 5 python analyses/design_reliability.py --design {args.design} --target {args.target:g} --samples {args.samples} "
                   f"--seed {args.seed}"),
       "reliability_target": args.target, "f_min_hz": f_min,
       "mass_kg": rb["mass_kg"], "p_meets_f_min": mc_rel["p_meets_f_min"], "p_meets_f_min_ci95": mc_rel["p_meets_f_min_ci95"],
       "meets_reliability": mc_rel["p_meets_f_min_ci95"][1] >= args.target,
       "f1_mean_hz": mc_rel["f1_mean_hz"], "f1_std_hz": mc_rel["f1_std_hz"], "f1_p1_hz": mc_rel["f1_p1_hz"],
       "mass_penalty_kg": penalty, "mass_penalty_rel": rb["mass_kg"] / det["mass_kg"] - 1,
       "deterministic": {"source": args.design, "mass_kg": det["mass_kg"], "frequency_hz": det["frequency_hz"],
                         "mc": {k: v for k, v in mc_det.items() if k != "f1_hz"}},
       "reliability_based": {**rb, "mc": {k: v for k, v in mc_rel.items() if k != "f1_hz"}}}
(out / "data").mkdir(parents=True, exist_ok=True)
(out / "data" / "design_reliability_optimum.json").write_text(json_text(strict(res), indent=1))
write_csv(out / "data" / "design_reliability_f1.csv", [{"sample": i, "f1_deterministic_hz": a, "f1_reliability_based_hz": b}
                                                       for i, (a, b) in enumerate(zip(mc_det["f1_hz"], mc_rel["f1_hz"], strict=True))])
reliability_figure({"mass_kg": det["mass_kg"], "mc": mc_det}, {"mass_kg": rb["mass_kg"], "mc": mc_rel}, f_min,
                   out / "figures" / "design_reliability.png", args.target)
for name, mc in (("deterministic", mc_det), ("reliability-based", mc_rel)):
    print(f"{name}: P(f1 >= f_min) = {mc['p_meets_f_min']:.4f} {mc['p_meets_f_min_ci95']}, f1 mean {mc['f1_mean_hz']:.5f} Hz, "
          f"std {mc['f1_std_hz']:.5f} Hz (first order {mc['first_order']}), k = 64 above the converged f1 by "
          f"{mc['fine_model_excess_rel']}, MC {mc['wall_time_s']:.0f} s wall / {mc['cpu_time_s']:.0f} s CPU")
print(f"mass penalty {penalty:+.3f} kg ({100 * res['mass_penalty_rel']:+.2f} %)")
