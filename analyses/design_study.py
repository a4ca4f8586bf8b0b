"""Design optimisation studies (issue 10): the paper's designs in our model, min-mass over N, max-aperture, Pareto.

    python analyses/design_study.py [-o out/design] [--units 20 24] [--segments 4] [--verify-segments 16]
                                    [--pareto-units 20 24 28] [--pareto-f 0.05 0.1 0.15 0.2 0.3] [--mass-budget 200]
                                    [--skip min-mass max-aperture pareto]

Writes design_table.md/.csv, design.json, design_convergence.png, design_pareto.png/.json/.csv through
outputs/design.py. Every optimum is corrected until it meets f_min on the verify-k model
(optimize/design.correct_to_verified). The Pareto points size the members at a fixed geometry (--aperture,
--angle: the min-mass geometry, both at their bounds) to keep the sweep to minutes per point.
"""

import argparse
import json
import math

from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.design import RingDesign, best_over_units, paper_designs, solution_row, solve_refined
from tsdtm_drake.outputs.design import write_design_outputs
from tsdtm_drake.outputs.io import write_csv, write_json

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("-o", "--output", default="out/design")
parser.add_argument("--units", type=int, nargs="+", default=[20, 24])
parser.add_argument("--segments", type=int, default=4)
parser.add_argument("--verify-segments", type=int, default=16)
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
    return (f"verified f1 {v['frequencies_hz'][0]:.5f} Hz at k = {v['segments']} ({'meets' if v['meets_f_min'] else 'MISSES'} f_min after "
            f"{len(v['corrections']) - 1} correction(s))") if v else "not verified"


result, best = {}, None
if "min-mass" not in args.skip:
    best, per_n = best_over_units(args.units, lambda n: RingDesign(n, args.segments), verify_segments=args.verify_segments,
                                  max_corrections=args.max_corrections)
    for n, s in per_n.items():
        print(f"min-mass N = {n}: " + (s if isinstance(s, str) else f"{s.responses.mass:.2f} kg, D {s.v[0]:.2f} m, angle "
                                        f"{math.degrees(s.v[1]):.1f} deg, {s.status}, {s.evaluations} evaluations, {s.solve_time_s:.0f} s, "
                                        f"{verified_text(s)}; active: {', '.join(s.active)}"), flush=True)
    result["min_mass"] = best.as_dict() if best else None
    result["per_units"] = {str(n): (s if isinstance(s, str) else s.as_dict()) for n, s in per_n.items()}
    if best:
        rows.append(solution_row(f"min-mass optimum (N = {best.units})", best))
if "max-aperture" not in args.skip:
    d = RingDesign(args.max_aperture_units, args.segments)
    try:
        ma = solve_refined(d, verify_segments=args.verify_segments, max_corrections=args.max_corrections, problem="max-aperture",
                           mass_budget=args.mass_budget)
        result["max_aperture"] = ma.as_dict()
        rows.append(solution_row(f"max-aperture, {args.mass_budget:g} kg (N = {args.max_aperture_units})", ma))
        print(f"max-aperture within {args.mass_budget} kg, N = {args.max_aperture_units}: D = {ma.v[0]:.3f} m, angle "
              f"{math.degrees(ma.v[1]):.1f} deg, mass {ma.responses.mass:.2f} kg, {ma.status}, {ma.solve_time_s:.0f} s, {verified_text(ma)}; "
              f"active: {', '.join(ma.active)}", flush=True)
    except InputError as e:
        result["max_aperture"] = {"infeasible": str(e)}
        print(f"max-aperture: {e}", flush=True)
pareto: dict[int, list[tuple[float, float]]] = {}
pareto_rows = []


def step_text(c: dict) -> str:
    """One correction step; a step whose SQP was infeasible on the coarse model has no mass."""
    got = f"{c['mass_kg']:.2f} kg, f1 {min(c['frequencies_verified_hz']):.5g} Hz" if "mass_kg" in c else "infeasible on the SQP model"
    return f"{c['requirement_sqp_hz']:.5g} Hz -> {got}"


def write_pareto_csv():
    keys = list(dict.fromkeys(k for r in pareto_rows for k in r))
    return write_csv(f"{args.output}/design_pareto.csv", [{k: r.get(k) for k in keys} for r in pareto_rows])


if "pareto" not in args.skip:
    for n in args.pareto_units:
        pareto[n] = []
        d = RingDesign(n, args.segments)
        v0 = d.baseline()
        v0[0], v0[1] = args.aperture, math.radians(args.angle)
        # The geometry is fixed, so the stowed bundle is too (the envelope does not depend on the sizing): a ring that does
        # not fit the fairing is infeasible at every f_min, found without an SQP.
        geo, fa = d.geometry(v0[0], v0[1]), d.data["fairing"]
        misfit = [f"stowed {what} {x:.2f} m > fairing {float(fa[key]) - float(fa['stowed_margin_m']):g} m"
                  for what, key, x in (("diameter", "diameter_m", geo.stowed_diameter), ("height", "height_m", geo.stowed_height))
                  if x > float(fa[key]) - float(fa["stowed_margin_m"])]
        for f in args.pareto_f:
            row = {"units": n, "f_min_hz": f, "aperture_m": args.aperture, "deployed_angle_deg": args.angle}
            if misfit:
                row["infeasible"] = f"infeasible at any sizing: {'; '.join(misfit)} ({args.aperture:g} m, {args.angle:g} deg)"
                pareto_rows.append(row)
                print(f"pareto {row}", flush=True)
                continue
            try:
                s = solve_refined(d, verify_segments=args.verify_segments, max_corrections=args.max_corrections, f_min=f, v0=v0, fix_geometry=True)
                row.update({"mass_kg": round(float(s.responses.mass), 3), f"f1_k{args.verify_segments}_hz": s.verified["frequencies_hz"][0],
                            "meets_f_min_verified": s.verified["meets_f_min"], "within_tolerance": s.verified["within_tolerance"],
                            "corrections": len(s.verified["corrections"]) - 1, "stop": s.verified["stop"],
                            "max_violation": s.max_violation, "load_errors": " ".join(f"{x:.2g}" for x in s.load_errors),
                            "euler_margin_min": round(float(s.responses.euler_margin.min()), 6),
                            "status": s.status, "time_s": round(s.solve_time_s, 1), "active": "; ".join(s.active),
                            "requirement_sqp_hz": round(float(s.verified["requirement_sqp_hz"]), 6),
                            "steps": "; ".join(step_text(c) for c in s.verified["corrections"])})
                if s.verified["meets_f_min"]:
                    pareto[n].append((f, s.responses.mass))
                v0 = s.v  # warm start the next f_min
            except InputError as e:
                row["infeasible"] = str(e)
            pareto_rows.append(row)
            print(f"pareto {row}", flush=True)
            write_pareto_csv()  # after every point: a stopped sweep keeps the points it finished
            if "mass_kg" in row:
                write_json(f"{args.output}/pareto_N{n}_f{f:g}.json", s.as_dict())
    result["pareto"] = {str(k): v for k, v in pareto.items()}
out = write_design_outputs(args.output, result, rows, best.history if best else None, pareto or None)
if pareto_rows:
    out.append(write_pareto_csv())
print("wrote", ", ".join(str(p) for p in out))
print(json.dumps({k: (v["mass_kg"] if isinstance(v, dict) and "mass_kg" in v else None) for k, v in result.items()}))
