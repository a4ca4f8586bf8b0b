"""Lock-up loads against the plant step, rigid weld and compliant latch (docs/deployment.md, 'The latch').

    python analyses/latch_convergence.py [--units 1] [--steps 0.04 0.02 0.01 0.005 0.0025] [--latches weld compliant]
                                         [--cable-force implicit] [--rotational-stiffness K] [--window] [--omega-h W ...]
                                         [--closure ball|compliant] [--resolve-closures 0|1] [--group]
                                         [--engage-angle-deg A] [--json out.json]

Each run is `run_deployment` from stowed to lock-up and hold. Printed per latch model and step: the lock-up shock (joint reactions), the cable's,
the peak latch load (compliant only: the weld's constraint force is not reported by the plant), the peak joint reaction,
the engagement speed, the latch load held at the end of the hold, the largest closure residual and CPU s, and each
load's change against the finest step of that latch model. With --window the steps are the coarse steps of the
lock-up window (deployment/window.py: a fine step from the plant around engagement and release); --omega-h runs each
step at each of these fine-step resolutions (window.omega_h), the finest last. --closure picks the loop closures
(deployment.json closure.model), --resolve-closures 0 leaves compliant pins' mode out of the window's fine step
(window.resolve_closures), --group engages together the compliant pawls one step cannot order (latch.group_engagement);
--engage-angle-deg overrides the latch's engagement window (default: the model's,
latch.engage_window: the weld's 0.05 deg, the compliant pawl's 0, at its stop).
"""

import argparse
import json
import math
import time
from dataclasses import replace

import numpy as np

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--units", type=int, default=1)
parser.add_argument("--steps", type=float, nargs="+", default=[0.04, 0.02, 0.01, 0.005, 0.0025])
parser.add_argument("--latches", nargs="+", default=["weld", "compliant"], choices=["weld", "compliant"])
parser.add_argument("--cable-force", default="implicit", choices=["implicit", "explicit"])
parser.add_argument("--rotational-stiffness", type=float, default=None,
                    help="compliant latch k_theta, N m/rad (default: deployment.json's pawl stiffness x radius^2)")
parser.add_argument("--window", action="store_true", help="the multi-rate lock-up window on (the steps are its coarse steps)")
parser.add_argument("--omega-h", type=float, nargs="+", default=None, help="the window's fine-step resolutions (default: the data's)")
parser.add_argument("--closure", default=None, choices=["ball", "compliant"], help="loop closures (default: deployment.json's)")
parser.add_argument("--resolve-closures", type=int, default=None, choices=[0, 1],
                    help="window.resolve_closures (default: deployment.json's)")
parser.add_argument("--group", action="store_true", help="latch.group_engagement on (the compliant pawl)")
parser.add_argument("--engage-angle-deg", type=float, default=None, help="the latches' engagement window (default: the model's)")
parser.add_argument("--json", default=None, help="also write the rows to this file")
args = parser.parse_args()

LOADS = {"lockup_shock_N": "shock N", "lockup_cable_shock_N": "cable shock N", "peak_latch_load_N": "latch N", "peak_joint_force_N": "joint N",
         "hold_latch_load_N": "held latch N", "engage_speed_rad_s": "engage rad/s", "over_centre_deg": "over-centre deg"}
mech = Mechanism(RingSpec(units=args.units))
base = DeploymentConfig.load()
base = replace(base, cable=replace(base.cable, force_model=args.cable_force))
if args.rotational_stiffness is not None:
    base = replace(base, latch=replace(base.latch, pawl_stiffness=args.rotational_stiffness / base.latch.pawl_radius**2))
if args.closure is not None:
    base = base.with_closure(args.closure)
if args.resolve_closures is not None:
    base = replace(base, window=replace(base.window, resolve_closures=bool(args.resolve_closures)))
if args.group:
    base = replace(base, latch=replace(base.latch, group_engagement=True))
engage = None if args.engage_angle_deg is None else math.radians(args.engage_angle_deg)
resolutions = sorted(args.omega_h or [base.window.omega_h], reverse=True)
rows = []
print(f"{args.units}-unit ring, {args.cable_force} cable, {base.closure.model} closures, to lock-up and hold")
for latch in args.latches:
    out = []
    for step, omega_h in ((h, w) for h in sorted(args.steps, reverse=True) for w in resolutions):
        cfg = replace(base.with_latch(latch), window=replace(base.window, omega_h=omega_h))
        dep = build_deployment(mech, cfg, time_step=step, window=args.window, engage_angle=engage)
        res = run_deployment(dep, progress=False, kinematics=False)
        s = dict(res.summary)
        force = res.series["latch_force"]
        s["hold_latch_load_N"] = float(abs(force[-1]).max()) if latch == "compliant" else None
        if latch == "compliant":  # over-centre excursion: the pawl force against its held sign, as a fold (F r / k_theta)
            on = res.series["load_time"] >= min(t for t in res.events.values())
            against = np.max(np.maximum(0.0, -np.sign(force[-1]) * force[on]))
            s["over_centre_deg"] = float(np.degrees(against * dep.config.latch.pawl_radius / dep.config.latch.rotational_stiffness))
        row = {"latch": latch, "time_step_s": step, "omega_h": omega_h, "fine_step_s": s.get("fine_step_s"), **{k: s.get(k) for k in LOADS},
               "max_closure_residual_m": s["max_closure_residual_m"], "cpu_time_s": s["cpu_time_s"]}
        out.append(row)
        print(f"  {latch} {1e3 * step:5.2f} ms, omega h {omega_h:g}: "
              + ", ".join(f"{label} {row[k]:.4g}" for k, label in LOADS.items() if row[k] is not None)
              + f", closure {row['max_closure_residual_m']:.2g} m, {row['cpu_time_s']:.1f} s CPU", flush=True)
    fine = out[-1]
    for row in out:
        row["change_vs_finest_pct"] = {k: 100 * (row[k] / fine[k] - 1) for k in LOADS if row[k] is not None and fine[k]}
        print(f"  {latch} {1e3 * row['time_step_s']:5.2f} ms, omega h {row['omega_h']:g} vs {1e3 * fine['time_step_s']:.2f} ms, "
              f"{fine['omega_h']:g}: "
              + ", ".join(f"{LOADS[k]} {v:+.1f} %" for k, v in row["change_vs_finest_pct"].items()))
    rows += out
if args.json:
    with open(args.json, "w", encoding="utf-8") as f:
        json.dump({"units": args.units, "cable_force": args.cable_force, "measured": time.strftime("%Y-%m-%d %H:%M"), "rows": rows}, f, indent=1)
