"""Per-material minimum-mass design (issues 10 and 11): the members sized for each material at one geometry.

    python analyses/design_materials.py [--materials "M55J/954-6,T300/epoxy UD,..."|all-suitable] [--units 20]
                                        [--aperture 25] [--angle 40] [--segments 4] [--refine-segments 16] [--verify-segments 16]
                                        [-o docs/data/design_materials.csv]

Sizing only (the five groups' outer diameter and wall) at a fixed aperture and deployed angle (default the
geometry optimum of the M55J run: 25 m, 40 deg, both at their bounds), SNOPT at k elements per tube,
re-sized on the refine-k model and checked on the verify-k one (optimize/design/refine.solve_refined). One row per material:
mass, frequencies at both k, active constraints, tubes, solver status and time; infeasible materials say why.
"""

import argparse
import math

from tsdtm_drake.config import material
from tsdtm_drake.optimize.design.materials import thermal_filter
from tsdtm_drake.optimize.design.model import RingDesign
from tsdtm_drake.optimize.design.refine import solve_refined
from tsdtm_drake.optimize.design.sizing import SIZED_GROUPS
from tsdtm_drake.optimize.design.sqp import Problem
from tsdtm_drake.optimize.design.sweeps import candidate_materials
from tsdtm_drake.outputs.io import write_csv

DEFAULT = "M55J/954-6,T300/epoxy UD,Cyanate Ester,Be-S-65,Al-7075-T7351,Ti-6Al-4V"  # M40J/epoxy UD: no E in materials.csv

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--materials", default=DEFAULT)
parser.add_argument("--units", type=int, default=20)
parser.add_argument("--aperture", type=float, default=25.0)
parser.add_argument("--angle", type=float, default=40.0, help="deployed angle, deg")
parser.add_argument("--segments", type=int, default=4)
parser.add_argument("--verify-segments", type=int, default=16)
parser.add_argument("--refine-segments", type=int, default=16, help="size the members on this k (0: correct the k = 4 SQP instead)")
parser.add_argument("--f-min", type=float, default=None)
parser.add_argument("-o", "--output", default="docs/data/design_materials.csv")
args = parser.parse_args()

rows = []
for name in candidate_materials(args.materials, DEFAULT.split(",")[0]):
    m = material(name)
    d = RingDesign(args.units, args.segments, material_name=name)
    v0 = d.baseline()
    v0[0], v0[1] = args.aperture, math.radians(args.angle)
    row = {"material": name, "E_GPa": m.youngs_modulus / 1e9, "density_kg_m3": m.density,
           "specific_modulus_1e6_m2_s2": round(m.youngs_modulus / m.density / 1e6, 2),
           "passes_thermal_filter": thermal_filter(m)[0], "units": args.units, "aperture_m": args.aperture, "deployed_angle_deg": args.angle}
    sol = solve_refined(d, Problem(f_min=args.f_min, fix_geometry=True), args.refine_segments or None, args.verify_segments, v0=v0)
    if sol.infeasible:
        row.update({"mass_kg": None, "solver_status": sol.message})
    else:
        ver = sol.verified
        coarse = ver.get("coarse", {"segments": args.segments, "frequencies_hz": sol.responses.freq.tolist()})
        row.update({"mass_kg": round(sol.responses.mass, 2), f"f1_k{coarse['segments']}_hz_coarse_stage": round(coarse["frequencies_hz"][0], 5),
                    "sized_on_k": ver["sqp_segments"],
                    f"f1_k{args.verify_segments}_hz": round(min(ver["frequencies_by_k_hz"][str(ver["segments"])]), 5),
                    "f1_converged_hz": round(min(ver["frequencies_hz"]), 5), "meets_f_min_verified": ver["meets_f_min"],
                    "corrections": len(ver["corrections"]) - 1, "solver_status": sol.solver_status, "evaluations": sol.evaluations,
                    "time_s": round(sol.solve_time_s, 1), "active_constraints": "; ".join(sol.active)})
        row.update({f"{g}_od_x_wall_mm": f"{1e3 * sol.v[2 + 2 * i]:.1f} x {1e3 * sol.v[3 + 2 * i]:.2f}" for i, g in enumerate(SIZED_GROUPS)})
    rows.append(row)
    print({k: row.get(k) for k in ("material", "mass_kg", f"f1_k{args.verify_segments}_hz", "meets_f_min_verified", "solver_status", "time_s",
                                    "active_constraints")}, flush=True)
keys = list(dict.fromkeys(k for r in rows for k in r))
print("wrote", write_csv(args.output, [{k: r.get(k) for k in keys} for r in rows]))
feasible = [r for r in rows if r.get("mass_kg") is not None]
if feasible:
    best = min(feasible, key=lambda r: r["mass_kg"])
    order = ", ".join(r["material"] for r in sorted(feasible, key=lambda r: r["mass_kg"]))
    print(f"lightest: {best['material']} {best['mass_kg']} kg; order: {order}")
