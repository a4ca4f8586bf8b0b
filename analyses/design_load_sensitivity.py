"""Sensitivity of the min-mass sizing to the deployment load case (docs/design.md, Load case).

    python analyses/design_load_sensitivity.py [--units 20] [--aperture 25] [--angle 40] [--f-min 0.1]
                                               [--cases 28.5:68.1 42.6:104.2 361:104.2]

Each case TENSION:SHOCK (N) replaces design.json's load_case (tension_model fixed), and the members are sized at the fixed geometry by
the default route (k = 4, then k = 16). Prints mass, f1 on k = 16, the smallest margins and what is active.
"""

import argparse
import math

from tsdtm_drake.optimize.design.config import load_design_config
from tsdtm_drake.optimize.design.model import RingDesign
from tsdtm_drake.optimize.design.refine import solve_refined
from tsdtm_drake.optimize.design.sizing import SIZED_GROUPS
from tsdtm_drake.optimize.design.sqp import Problem

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--units", type=int, default=20)
parser.add_argument("--aperture", type=float, default=25.0)
parser.add_argument("--angle", type=float, default=40.0, help="deployed angle, deg")
parser.add_argument("--f-min", type=float, default=0.1)
parser.add_argument("--cases", nargs="+", default=["28.5:68.1", "42.6:104.2", "361:104.2"])
args = parser.parse_args()

for case in args.cases:
    tension, shock = (float(x) for x in case.split(":"))
    cfg = load_design_config().with_(load_case={"tension_model": "fixed", "lock_up_model": "fixed", "peak_cable_tension_N": tension,
                                                  "lock_up_shock_N": shock})
    d = RingDesign(args.units, 4, config=cfg)
    v0 = d.baseline()
    v0[0], v0[1] = args.aperture, math.radians(args.angle)
    s = solve_refined(d, Problem(f_min=args.f_min, fix_geometry=True), 16, 16, v0=v0)
    tubes = ", ".join(f"{1e3 * s.v[2 + 2 * i]:.1f} x {1e3 * s.v[3 + 2 * i]:.2f}" for i in range(len(SIZED_GROUPS)))
    print(f"tension {tension:g} N, shock {shock:g} N: {s.responses.mass:.2f} kg, f1 {min(s.verified['frequencies_hz']):.5f} Hz converged, "
          f"max_violation {s.max_violation:.1e}; Euler margins {dict(zip(SIZED_GROUPS, s.responses.euler_margin.round(3).tolist(), strict=True))}; "
          f"tubes {tubes} mm; active: {', '.join(s.active)}", flush=True)
