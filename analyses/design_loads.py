"""Loads per design: the reduced model of optimize/design/loads.py against the full deployment cycle (docs/design.md,
Loads per design).

    python analyses/design_loads.py [--designs 12:50 20:40 24:40] [--aperture 25] [--reduced-only]

Each design N:ANGLE (deg) at D = aperture: the reduced peak cable tension (tension at lock + the re-tension overshoot at
the design's own step) and, unless --reduced-only, the whole ring's cycle at that step (deploy, hold, re-tension, stow;
minutes of CPU each for 20 or more units): its peak tension over the cycle and while deploying, lock-up shock, peak joint
reaction, closure residual and velocity cross-check, and the reduced model's error on the peak tension. One line per
design, then a Markdown table.
"""

import argparse
import math
import time

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.loads import reduced_loads

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--designs", nargs="+", default=["12:50", "20:40", "24:40"])
parser.add_argument("--aperture", type=float, default=25.0)
parser.add_argument("--reduced-only", action="store_true")
args = parser.parse_args()

cfg = DeploymentConfig.load()
rows = []
for d in args.designs:
    n, angle = int(d.split(":")[0]), float(d.split(":")[1])
    spec = RingSpec(units=n, aperture=args.aperture, deployed_angle=math.radians(angle))
    red = reduced_loads(spec, "per-design", 0.0, 0.0, cfg)
    row = {"design": f"N = {n}, {angle:g} deg", "step_ms": 1e3 * red.time_step_s, "binding": red.step_binding, "lock": red.lock_tension_N,
           "over": red.retension_overshoot_N, "reduced": red.peak_cable_tension_N}
    if not args.reduced_only:
        cpu0 = time.process_time()
        s = run_deployment(build_deployment(Mechanism(spec), cfg), cycle=True, progress=False).summary
        row.update({"full": s["peak_tension_N"], "deploying": s["peak_tension_deploy_N"], "shock": s["lockup_shock_N"],
                    "joint": s["peak_joint_force_N"], "residual": s["max_closure_residual_m"], "velocity": s["kinematic_velocity_agreement"],
                    "full_step_ms": 1e3 * s["time_step_s"], "cpu_s": time.process_time() - cpu0})
        row["error"] = row["reduced"] / row["full"] - 1.0
    rows.append(row)
    print(row, flush=True)

print("\n| design (25 m) | plant step (ms) | tension at lock (N) | + re-tension (N) | reduced peak (N) | full cycle peak (N) | error | "
      "deploying peak (N) | lock-up shock (N) | peak joint reaction (N) | closure residual (m) | velocity cross-check |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for r in rows:
    full = (f"{r['full']:.2f} | {100 * r['error']:+.1f} % | {r['deploying']:.2f} | {r['shock']:.2f} | {r['joint']:.2f} | {r['residual']:.1e} | "
            f"{100 * r['velocity']:.2f} %") if "full" in r else "— | — | — | — | — | — | —"
    print(f"| {r['design']} | {r['step_ms']:.2f} ({r['binding']}) | {r['lock']:.2f} | {r['over']:.2f} | {r['reduced']:.2f} | {full} |")
