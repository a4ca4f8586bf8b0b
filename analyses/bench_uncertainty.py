"""Benchmark of `tsdtm uncertainty` (issue 22, Performance): CPU and wall time of the polynomial chaos and of a Monte Carlo.

    PYTHONPATH=. python analyses/bench_uncertainty.py [--design docs/data/design_default_optimum.json] [--segments 16] [--workers 2]
                                         [--mc-samples 2000] [--skip-pce] [--skip-mc]

On the default optimum (20 units) at k = 16: one structural evaluation with its exact gradient (the model at p, the
eigensolve, the 14 input derivatives), the chaos (its rounds, at most 200 evaluations; target <= 3 min on 2 cores) and
a Monte Carlo of --mc-samples (target <= 30 min for 2,000 on 2 cores) on --workers Dask workers. CPU time counts this
process and the workers' (their evaluations and each worker's one model build). On a shared machine the wall time depends on
the load: the CPU time and the CPU per evaluation are what compare; the load average is printed beside them.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from tsdtm_drake.uncertainty import mc, pce
from tsdtm_drake.uncertainty.inputs import load_inputs
from tsdtm_drake.uncertainty.run import model_at, read_design_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="docs/data/design_default_optimum.json")
    parser.add_argument("--segments", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--mc-samples", type=int, default=2000)
    parser.add_argument("--f-min", type=float, default=0.1)
    parser.add_argument("--skip-pce", action="store_true")
    parser.add_argument("--skip-mc", action="store_true")
    args = parser.parse_args()

    spec, v, boundary, _ = read_design_dir(args.design)
    t0, c0 = time.perf_counter(), time.process_time()
    model = model_at(spec, v, load_inputs(), args.segments, boundary)
    print(f"N = {spec.units}, k = {args.segments}: {model.model.n_dof} DoF; model build (nominal, no-fitting-mass and angle +- h models) "
          f"{time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU")
    model.reference()
    p = model.inputs.from_normal(np.random.default_rng(0).standard_normal((3, len(model.inputs.random_index))))
    from threadpoolctl import threadpool_limits

    c0, t0 = time.process_time(), time.perf_counter()
    with threadpool_limits(1):  # as in a Dask worker
        for row in p:
            model.sample(row)
    print(f"one evaluation with its exact gradient ({len(model.inputs.names)} inputs): {(time.process_time() - c0) / len(p):.2f} s CPU, "
          f"{(time.perf_counter() - t0) / len(p):.2f} s wall (mean of {len(p)}; load average {os.getloadavg()[0]:.1f})")
    if not args.skip_pce:
        r = pce.run(model, 1, args.f_min, workers=args.workers).summary
        print(f"polynomial chaos: {r['model_evaluations']} evaluations, {r['wall_time_s']:.0f} s wall, {r['cpu_time_s']:.0f} s CPU "
              f"({r['worker_cpu_s'] / r['model_evaluations']:.2f} s CPU per evaluation; load average {os.getloadavg()[0]:.1f}; target 180 s wall "
              f"on 2 cores); f1 mean {r['f1_mean_hz']:.6f} Hz, std {r['f1_std_hz']:.3g} Hz, P(f1 < {args.f_min:g}) {r['p_below_f_min']:.3f}")
    if not args.skip_mc:
        r, _ = mc.run(model, args.mc_samples, 2, args.f_min, workers=args.workers)
        per = r["worker_cpu_s"] / args.mc_samples
        print(f"Monte Carlo: {args.mc_samples} samples, {r['wall_time_s']:.0f} s wall, {r['cpu_time_s']:.0f} s CPU ({per:.2f} s CPU per "
              f"sample: 2,000 samples = {2000 * per / 60:.1f} CPU min, {2000 * per / 60 / args.workers:.1f} min on {args.workers} free cores; "
              f"target 30 min; load average {os.getloadavg()[0]:.1f}); f1 mean {r['f1_mean_hz']:.6f} Hz, std {r['f1_std_hz']:.3g} Hz, "
              f"P(f1 < {args.f_min:g}) {r['p_below_f_min']:.3f} {r['p_below_f_min_ci95']}")


if __name__ == "__main__":
    main()
