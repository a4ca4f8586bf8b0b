"""The candidate default (compliant pawl, lock-up window, implicit cable) against the plant step (docs/deployment.md,
'Choosing the default step').

    python analyses/default_step_study.py --units 1 --steps 0.04 0.01 [--cycle] [--out DIR]
    python analyses/default_step_study.py --compare DIR/a.json DIR/b.json

Each run is `run_deployment` from stowed to lock-up and hold (with --cycle, stowed again) with the candidate's
configuration at that coarse SAP step (the window's fine step follows from the plant, window.py); its summary.json
figures, process CPU s and simulated s per CPU s are written to DIR/u{units}_{step ms}ms[_cycle].json. --compare
prints every numeric figure of the first file against the second (the reference) and flags changes above 1 %.
"""

import argparse
import json
import math
import os
import time
from dataclasses import replace

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import held_fold
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

# figures of the design and its plan, not of the simulation (the same at every step), and the run's own bookkeeping
NOT_SIMULATED = {"speed_m_s", "cable_stroke_m", "profile_stroke_time_s", "constant_speed_stroke_time_s", "units",
                 "equilibrium_tension_stowed_N", "equilibrium_tension_lock_N", "start_ramp_s",
                 "stowed_effective_mass_per_cable_kg", "cycle", "wall_time_s", "steps", "simulator_steps",
                 "realtime_factor", "cpu_time_s", "time_step_s", "fine_step_s", "cable_force", "latch_model",
                 "simulated_time_s", "process_cpu_s", "build_cpu_s"}


def candidate(base: DeploymentConfig) -> DeploymentConfig:
    """The candidate default: compliant pawl, lock-up window on, implicit cable."""
    return replace(base.with_latch("compliant").with_window(True), cable=replace(base.cable, force_model="implicit"))


def run(units: int, step: float, cycle: bool, kinematics: bool) -> dict:
    mech = Mechanism(RingSpec(units=units))
    c0 = time.process_time()
    dep = build_deployment(mech, candidate(DeploymentConfig.load()), time_step=step)
    c1 = time.process_time()
    s = dict(run_deployment(dep, cycle=cycle, progress=False, kinematics=kinematics).summary)
    s["process_cpu_s"] = time.process_time() - c1
    s["build_cpu_s"] = c1 - c0
    return s


def compare(path: str, ref_path: str) -> None:
    """Every simulated figure of `path` against `ref_path`: relative change, hold_drift_rad against the held fold."""
    held = held_fold(candidate(DeploymentConfig.load()))
    with open(path) as f:
        s = json.load(f)
    with open(ref_path) as f:
        r = json.load(f)
    print(f"{path} against {ref_path}")
    for key in sorted(s):
        a, b = s[key], r.get(key)
        if key in NOT_SIMULATED or not isinstance(a, int | float) or isinstance(a, bool) or not isinstance(b, int | float):
            continue
        change = (a / b - 1) if b and math.isfinite(b) else math.nan
        if key == "hold_drift_rad":  # a drift of ~0 against ~0: compared with the latch's held fold instead
            change = (a - b) / held
        flag = " FAIL" if abs(change) > 0.01 and not key.startswith("kinematic") and key != "max_closure_residual_m" else ""
        print(f"  {key:40s} {a:12.5g} {b:12.5g} {100 * change:+8.2f} %{flag}")
    print(f"  CPU s {s['process_cpu_s']:.1f} against {r['process_cpu_s']:.1f}; simulated s per CPU s "
          f"{s['simulated_time_s'] / s['process_cpu_s']:.2f} against {r['simulated_time_s'] / r['process_cpu_s']:.2f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--units", type=int, default=1)
    parser.add_argument("--steps", type=float, nargs="*", default=[])
    parser.add_argument("--cycle", action="store_true")
    parser.add_argument("--kinematics", action="store_true", help="also the kinematic cross-check (one unit's)")
    parser.add_argument("--out", default="step_study")
    parser.add_argument("--compare", nargs=2, metavar=("RUN", "REFERENCE"))
    args = parser.parse_args()
    if args.compare:
        compare(*args.compare)
    os.makedirs(args.out, exist_ok=True)
    for step in args.steps:
        s = run(args.units, step, args.cycle, args.kinematics)
        name = os.path.join(args.out, f"u{args.units}_{step * 1e3:g}ms{'_cycle' if args.cycle else ''}.json")
        with open(name, "w") as f:
            json.dump(s, f, indent=1)
        print(f"{name}: {s['process_cpu_s']:.1f} CPU s (build {s['build_cpu_s']:.1f}), "
              f"{s['simulated_time_s'] / s['process_cpu_s']:.2f} simulated s per CPU s, steps {s['steps']}", flush=True)
