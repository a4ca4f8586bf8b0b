"""The deployment's figures against the plant step, explicit and implicit cable (docs/deployment.md, Performance).

    python analyses/deploy_step_study.py [--units 1] [--runs explicit:0.01 implicit:0.02 implicit:0.04] [--cycle]

Each run is `run_deployment` from stowed to lock-up and hold (with --cycle, stowed again) at that cable force model
and SAP step; printed: lock-up and intermediate times, the deploying and whole-run peak tension, the peak joint
reaction, the lock-up shock, the largest closure residual, plant and simulator steps, CPU s and simulated s per CPU s,
and each figure's change against the first run. The explicit cable is refused above its stability limit (12 ms).
"""

import argparse
import time
from dataclasses import replace

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--units", type=int, default=1)
parser.add_argument("--runs", nargs="+", default=["explicit:0.01", "implicit:0.01", "implicit:0.02", "implicit:0.04"],
                    help="MODEL:STEP_S, the first is the reference")
parser.add_argument("--cycle", action="store_true")
args = parser.parse_args()

FIGURES = {"deploy_time_s": "lock-up s", "intermediate_time_s": "intermediate s", "cycle_time_s": "cycle s",
           "peak_tension_deploy_N": "peak T deploying N", "peak_tension_N": "peak T N", "peak_joint_force_N": "peak joint N",
           "lockup_shock_N": "shock N", "max_closure_residual_m": "closure m"}
mech = Mechanism(RingSpec(units=args.units))
base = DeploymentConfig.load()
ref = None
print(f"{args.units}-unit ring, {'cycle' if args.cycle else 'to lock-up and hold'}")
for run in args.runs:
    model, step = run.split(":")
    cfg = replace(base, cable=replace(base.cable, force_model=model))
    c0 = time.process_time()
    dep = build_deployment(mech, cfg, time_step=float(step))
    c1 = time.process_time()
    s = run_deployment(dep, cycle=args.cycle, progress=False, kinematics=False).summary
    cpu = time.process_time() - c1
    ref = s if ref is None else ref
    parts = []
    for key, label in FIGURES.items():
        if key == "cycle_time_s" and not args.cycle:
            continue
        change = "" if s is ref or not ref[key] else f" ({100 * (s[key] / ref[key] - 1):+.2f} %)"
        parts.append(f"{label} {s[key]:.4g}{change}")
    print(f"{run}: " + ", ".join(parts))
    print(f"    steps {s['steps']} (simulator {s['simulator_steps']}), build {c1 - c0:.1f} s, run {cpu:.1f} s CPU, "
          f"{1e3 * cpu / s['steps']:.2f} ms per step, {s['simulated_time_s'] / cpu:.2f} simulated s per CPU s", flush=True)
