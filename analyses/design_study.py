"""Design optimisation studies (issue 10): the paper's designs in our model, min-mass over N, max-aperture, Pareto.

    python analyses/design_study.py [-o out/design] [--units 20 24] [--segments 4] [--refine-segments 16] [--verify-segments 16]
                                    [--pareto-units 20 24 28] [--pareto-f 0.05 0.1 0.15 0.2 0.3] [--mass-budget 200]
                                    [--skip min-mass max-aperture pareto]

Writes design_table.md/.csv, design.json, design_convergence.png, design_pareto.png/.json/.csv through
outputs/design.py. Every min-mass and Pareto optimum is re-sized on the refine-k model and checked on the verify-k
model; max-aperture is corrected until it meets f_min there
(optimize/design/refine.solve_refined, correct_to_verified). The Pareto points size the members at a fixed geometry (--aperture,
--angle: the min-mass geometry, both at their bounds) to keep the sweep to minutes per point.
"""

import argparse
import json
import math

from tsdtm_drake.optimize.design.model import RingDesign
from tsdtm_drake.optimize.design.paper import paper_designs, solution_row
from tsdtm_drake.optimize.design.refine import Route
from tsdtm_drake.optimize.design.sqp import Problem
from tsdtm_drake.optimize.design.sweeps import best_over_units, pareto_sweep
from tsdtm_drake.outputs.design import write_design_outputs, write_pareto
from tsdtm_drake.outputs.io import write_csv, write_json

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="out/design")
parser.add_argument("--units", type=int, nargs="+", default=[20, 24])
parser.add_argument("--segments", type=int, default=4)
parser.add_argument("--verify-segments", type=int, default=16)
parser.add_argument("--refine-segments", type=int, default=16, help="min-mass and Pareto: re-size on this k (0: correct the k = 4 SQP instead)")
parser.add_argument("--max-corrections", type=int, default=5)
parser.add_argument("--pareto-units", type=int, nargs="+", default=[20, 24, 28])
parser.add_argument("--pareto-f", type=float, nargs="+", default=[0.05, 0.1, 0.15, 0.2, 0.3])
parser.add_argument("--aperture", type=float, default=25.0)
parser.add_argument("--angle", type=float, default=40.0, help="deployed angle of the Pareto sizing, deg")
parser.add_argument("--mass-budget", type=float, default=200.0)
parser.add_argument("--max-aperture-units", type=int, default=20)
parser.add_argument("--skip", nargs="*", default=[], choices=["min-mass", "max-aperture", "pareto"])
args = parser.parse_args()

rows = paper_designs(args.segments)
for r in rows:
    print(f"{r['design']}: D = {r['aperture_m']} m, our f1 {r['frequency_hz']:.4f} Hz (paper {r['paper_frequency_hz']} Hz), "
          f"mass {r['mass_kg']:.1f} kg, stowed {r['stowed_diameter_m']:.2f} x {r['stowed_height_m']:.2f} m, our L1 {r['L1_m']:.2f} m "
          f"(paper {r['paper_L1_m']} m)", flush=True)


def verified_text(s) -> str:
    v = s.verified
    return (f"verified f1 {min(v['frequencies_hz']):.5f} Hz converged from k = {v['segments']} "
            f"({'meets' if v['meets_f_min'] else 'MISSES'} f_min after "
            f"{len(v['corrections']) - 1} correction(s))") if v else "not verified"


result, best = {}, None
if "min-mass" not in args.skip:
    route = Route(Problem(), args.refine_segments or None, args.verify_segments, args.max_corrections)
    best, per_n = best_over_units(args.units, lambda n: RingDesign(n, args.segments), route)
    for n, s in per_n.items():
        print(f"min-mass N = {n}: " + (s.message if s.infeasible else f"{s.responses.mass:.2f} kg, D {s.v[0]:.2f} m, angle "
                                        f"{math.degrees(s.v[1]):.1f} deg, {s.solver_status}, {s.evaluations} evaluations, "
                                        f"{s.solve_time_s:.0f} s, {verified_text(s)}; active: {', '.join(s.active)}"), flush=True)
    result["min_mass"] = best.as_dict() if best else None
    result["per_units"] = {str(n): s.as_dict() for n, s in per_n.items()}
    if best:
        rows.append(solution_row(f"min-mass optimum (N = {best.units})", best))
if "max-aperture" not in args.skip:
    d = RingDesign(args.max_aperture_units, args.segments)
    ma = Route(Problem("max-aperture", mass_budget=args.mass_budget), None, args.verify_segments, args.max_corrections).solve(d)
    result["max_aperture"] = ma.as_dict()
    if ma.infeasible:
        print(f"max-aperture: {ma.message}", flush=True)
    else:
        rows.append(solution_row(f"max-aperture, {args.mass_budget:g} kg (N = {args.max_aperture_units})", ma))
        print(f"max-aperture within {args.mass_budget} kg, N = {args.max_aperture_units}: D = {ma.v[0]:.3f} m, angle "
              f"{math.degrees(ma.v[1]):.1f} deg, mass {ma.responses.mass:.2f} kg, {ma.solver_status}, {ma.solve_time_s:.0f} s, "
              f"{verified_text(ma)}; active: {', '.join(ma.active)}", flush=True)
pareto: dict[int, list[tuple[float, float]]] = {}
pareto_rows: list[dict] = []


def write_pareto_csv():
    keys = list(dict.fromkeys(k for r in pareto_rows for k in r))
    return write_csv(f"{args.output}/design_pareto.csv", [{k: r.get(k) for k in keys} for r in pareto_rows])


def on_point(row: dict, s) -> None:
    """Print and keep every point as it ends: a stopped sweep keeps the points it finished."""
    pareto_rows.append(row)
    print(f"pareto {row}", flush=True)
    write_pareto_csv()
    if s is not None:
        write_json(f"{args.output}/pareto_N{row['units']}_f{row['f_min_hz']:g}.json", s.as_dict())


if "pareto" not in args.skip:
    route = Route(Problem(), args.refine_segments or None, args.verify_segments, args.max_corrections)
    _, pareto = pareto_sweep(args.pareto_units, args.pareto_f, lambda n: RingDesign(n, args.segments), route,
                             (args.aperture, math.radians(args.angle)), on_point)
    result["pareto"] = {str(k): v for k, v in pareto.items()}
out = write_design_outputs(args.output, result, rows, best.history if best else None)
if pareto_rows:
    out += write_pareto(pareto_rows, f"{args.output}/design_pareto.csv", f"{args.output}/design_pareto.png")
print("wrote", ", ".join(str(p) for p in out))
print(json.dumps({k: (v["mass_kg"] if isinstance(v, dict) and "mass_kg" in v else None) for k, v in result.items()}))
