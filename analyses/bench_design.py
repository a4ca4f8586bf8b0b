"""Benchmark of the design optimisation (issue 10 section 7), one run, every stage timed in the same process.

    python analyses/bench_design.py [--units 20] [--segments 4] [--verify-segments 16] [--samples 8] [--repeat 3] [--sqp]

Stages: one sizing evaluation (sparse sum + eigensolve) and its exact gradient, one geometry rebuild,
the SQP on the model (with --sqp; target < 5 min), sampling throughput with 1 and 2 local Dask
workers (the speed-up; the two runs interleaved on the same samples), MLP training time and the SQP on
the surrogate (target < 10 s). On a shared 2-core machine compare only the ratios printed by one run.
"""

import argparse
import time

import numpy as np

from tsdtm_drake.optimize.design.model import RingDesign
from tsdtm_drake.optimize.design.refine import solve_refined
from tsdtm_drake.optimize.design.sizing import eigen
from tsdtm_drake.optimize.design.sqp import Problem, solve
from tsdtm_drake.optimize.design.surrogate import OUTPUTS, MLPSurrogate, evaluate_dask, sample_designs, solve_on_surrogate
from tsdtm_drake.structure.modal import solve_eigen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--units", type=int, default=20)
    parser.add_argument("--segments", type=int, default=4)
    parser.add_argument("--verify-segments", type=int, default=16)
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--sqp", action="store_true", help="also run the SQP on the model (minutes)")
    args = parser.parse_args()

    d = RingDesign(args.units, args.segments)
    v = d.baseline()
    for k in dict.fromkeys((args.segments, args.verify_segments)):  # the SQP's k and the verification k the members are sized on
        dk = d if k == args.segments else RingDesign(args.units, k)
        t0 = time.perf_counter()
        geo = dk.geometry(v[0], v[1])
        t_geo = time.perf_counter() - t0
        sz = dk.sizing(v)
        t_eval = t_grad = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            ck, cm, _, _ = sz.constants()
            km, mm = geo.model.stiffness(ck), geo.model.mass(cm)
            solve_eigen(km, mm, 3, "cantilever")
            t1 = time.perf_counter()
            eigen(geo.model, sz, 3)
            t2 = time.perf_counter()
            t_eval, t_grad = min(t_eval, t1 - t0), min(t_grad, t2 - t1)
        print(f"N = {args.units}, k = {k}: {geo.model.n_dof} DoF, {geo.model.G.shape[0]} springs")
        print(f"  geometry rebuild (mechanism + structure + affine pieces + envelope) {t_geo:.2f} s")
        print(f"  sizing evaluation (sum + eigensolve, 3 modes) {t_eval:.3f} s | with exact gradient (12 variables) {t_grad:.3f} s "
              f"({f'the gradient adds {t_grad - t_eval:.3f} s' if t_grad > t_eval else 'the gradient costs less than the timing noise'}; "
              f"central differences would need {2 * 10} eigensolves)")
    t0 = time.perf_counter()
    d.responses(v)
    print(f"full responses, first call: 4 neighbour rebuilds for the geometry differences {time.perf_counter() - t0:.2f} s")
    best = {"pencil": float("inf"), "eigen-fd": float("inf")}
    for _ in range(args.repeat):  # interleaved, the neighbours cached: the geometry columns without / with 4 eigensolves
        for m in best:
            d.geometry_method = m
            t0 = time.perf_counter()
            d.responses(v)
            best[m] = min(best[m], time.perf_counter() - t0)
    d.geometry_method = "pencil"
    print(f"full responses (geometry cached): geometry columns from G', k', M' {best['pencil']:.3f} s | from eigenvalue differences "
          f"{best['eigen-fd']:.3f} s ({best['eigen-fd'] / best['pencil']:.2f}x)")

    if args.sqp:
        s = solve(RingDesign(args.units, args.segments))
        print(f"SQP on the model, geometry free: {s.solver_status}, {s.evaluations} evaluations, {s.solve_time_s:.1f} s (target < 300 s), "
              f"mass {s.responses.mass:.2f} kg, f1 {s.responses.freq[0]:.5f} Hz")
        s = solve(RingDesign(args.units, args.segments), Problem(fix_geometry=True))
        print(f"SQP on the model, sizing only: {s.solver_status}, {s.evaluations} evaluations, {s.solve_time_s:.1f} s")
        s = solve_refined(RingDesign(args.units, args.segments), Problem(), args.verify_segments, args.verify_segments)
        print(f"the default min-mass route (geometry free at k = {args.segments}, members re-sized at k = {args.verify_segments}): "
              f"{s.solver_status}, {s.iterations} major iterations, {s.evaluations} evaluations, {s.solve_time_s:.1f} s (target < 300 s), "
              f"mass {s.responses.mass:.2f} kg, f1 at k = {args.verify_segments} {s.verified['frequencies_hz'][0]:.5f} Hz")

    x = sample_designs(d, args.samples, 0)
    res = {}
    for w in (1, 2):
        out, info = evaluate_dask(x, args.units, args.segments, workers=w, show_progress=False)
        res[w] = (out, info)
        print(f"Dask LocalCluster {w} worker(s): {args.samples} samples in {info['wall_s']:.1f} s "
              f"({args.samples / info['wall_s']:.2f} samples/s, cluster start-up included)")
    print(f"speed-up 2 vs 1 worker: {res[1][1]['wall_s'] / res[2][1]['wall_s']:.2f}x")
    ok = [r for r in res[2][0] if r.get("ok")]
    y = np.array([[r[k] for k in OUTPUTS] for r in ok])
    xs = x[[i for i, r in enumerate(res[2][0]) if r.get("ok")]]
    t0 = time.perf_counter()
    sur = MLPSurrogate.fit(xs, y)
    t_train = time.perf_counter() - t0
    v_opt, info = solve_on_surrogate(sur, d, 0.1, xs[int(np.argmin(y[:, 1]))])
    print(f"MLP training ({len(xs)} samples) {t_train:.2f} s | SQP on the surrogate {info['solve_time_s']:.2f} s (target < 10 s), "
          f"info {info['solver_info']}")


if __name__ == "__main__":  # Dask's worker processes re-import this module
    main()
