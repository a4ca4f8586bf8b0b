"""Lock-up loads per design: the design optimiser's (optimize/design/loads.lock_up_loads, a compliant-latch run of the
unit cut from the ring) against the whole ring's compliant-latch run (docs/design.md, Loads per design).

    python analyses/design_lockup_loads.py [--designs 12:50 20:40 24:40] [--aperture 25] [--omega-h 0.05] [--unit-only]

Each design N:ANGLE (deg) at D = aperture: the cut unit's run as the optimiser makes it (compliant pawl at its stop,
implicit cable, lock-up window at deployment.json's omega_h; stowed to lock-up and the hold) and, unless --unit-only,
the whole ring's run in the same configuration at the window's fine-step resolution --omega-h (0.05 by default: the
ring's joint reaction converges below omega h 0.05, docs/deployment.md). Per load (peak latch load, cable lock-up
shock, peak joint reaction; the joint reactions' shock listed, not used) the unit's value, the ring's and the error.
One line per design, then a Markdown table.
"""

import argparse
import math
import time
from dataclasses import replace

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.loads import lock_up_config, lock_up_loads

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--designs", nargs="+", default=["12:50", "20:40", "24:40"])
parser.add_argument("--aperture", type=float, default=25.0)
parser.add_argument("--omega-h", type=float, default=0.05)
parser.add_argument("--unit-only", action="store_true")
args = parser.parse_args()

cfg = DeploymentConfig.load()
KEYS = (("peak_latch_load_N", "peak_latch_load_N"), ("cable_shock_N", "lockup_cable_shock_N"), ("joint_reaction_N", "peak_joint_force_N"),
        ("joint_shock_N", "lockup_shock_N"))
rows = []
for d in args.designs:
    n, angle = int(d.split(":")[0]), float(d.split(":")[1])
    spec = RingSpec(units=n, aperture=args.aperture, deployed_angle=math.radians(angle))
    unit = lock_up_loads(spec, cfg)
    row = {"design": f"N = {n}, {angle:g} deg", "unit": unit}
    if not args.unit_only:
        ring_cfg = lock_up_config(cfg)
        ring_cfg = replace(ring_cfg, window=replace(ring_cfg.window, omega_h=args.omega_h))
        cpu0 = time.process_time()
        s = run_deployment(build_deployment(Mechanism(spec), ring_cfg), progress=False, kinematics=False).summary
        extra = ("engage_speed_rad_s", "max_closure_residual_m", "time_step_s", "fine_step_s")
        row["ring"] = {k: s[k] for _, k in KEYS} | {k: s.get(k) for k in extra} | {"cpu_s": time.process_time() - cpu0}
        row["error"] = {a: getattr(unit, a) / s[k] - 1.0 for a, k in KEYS}
    rows.append(row)
    print(row["design"], unit.as_dict(), row.get("ring"), row.get("error"), flush=True)

print(f"\n| design ({args.aperture:g} m) | load | unit (optimiser) | whole ring (omega h {args.omega_h:g}) | unit - ring |")
print("|---|---|---:|---:|---:|")
for r in rows:
    for a, k in KEYS:
        ring = f"{r['ring'][k]:.3f} | {100 * r['error'][a]:+.1f} %" if "ring" in r else "— | —"
        print(f"| {r['design']} | {k}{' (not used)' if a == 'joint_shock_N' else ''} | {getattr(r['unit'], a):.3f} | {ring} |")
