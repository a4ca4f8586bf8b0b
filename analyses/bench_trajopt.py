"""Benchmark of the minimum-time deployment pieces (issue 9 section 6): reduced-model build of the ring, the
DirectCollocation solve, TOPP-RA, and the replay beside today's deployment simulation, timed in one run.

The replay and today's deployment driver (`run_deployment`, kinematic cross-check off: the replay has none) run the
same Diagram (`add_deployment`, the supervisor, the standard loggers); only the winch command's source differs.
Both are timed interleaved in this one process (`--rounds`, the order alternating each round), as CPU seconds per
simulated second of the run (simulation and metrics; the Diagram's build is timed apart and not included), and
compared as a ratio: on a shared machine only a ratio measured in one run means anything.

    PYTHONPATH=. python analyses/bench_trajopt.py [--units 12 1] [--rounds 1] [--no-replay]
"""

from __future__ import annotations

import argparse
import time

from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.collocation import limits, min_time
from tsdtm_drake.optimize.trajectory.reduced import reduced_model
from tsdtm_drake.optimize.trajectory.replay import build_replay, simulate_full
from tsdtm_drake.optimize.trajectory.toppra_check import toppra_min_time


def _cpu(f):
    """(result, CPU seconds) of f()."""
    c = time.process_time()
    out = f()
    return out, time.process_time() - c


def bench(units: int, rounds: int, replay: bool) -> None:
    mech = Mechanism(RingSpec(units=units))
    print(f"--- {units} unit(s)")
    # wall and CPU seconds both: on a shared machine the wall time is mostly other processes' (compare CPU to the targets)
    t = time.perf_counter()
    model, c = _cpu(lambda: reduced_model(mech))
    print(f"reduced model build: {time.perf_counter() - t:.2f} s wall, {c:.2f} s CPU (target < 10 s)")
    lim = limits(model)
    prof, c = _cpu(lambda: min_time(model, lim))
    print(f"DirectCollocation: {prof.solve_time:.2f} s wall, {c:.2f} s CPU, {prof.knots} knots, {prof.status}, "
          f"T = {prof.duration:.3f} s (target < 10 s)")
    top, c = _cpu(lambda: toppra_min_time(model, lim))
    print(f"TOPP-RA: {top.solve_time:.2f} s wall, {c:.2f} s CPU ({top.iterations} damping iterations), "
          f"T = {top.duration:.3f} s (target < 1 s)")
    if not replay:
        return
    command = prof.reel_command(model)
    _, c_build_base = _cpu(lambda: build_deployment(mech))
    _, c_build_replay = _cpu(lambda: build_replay(mech, command))
    print(f"Diagram build: deployment driver {c_build_base:.2f} s CPU, replay {c_build_replay:.2f} s CPU")

    def today():
        dep = build_deployment(mech)
        s, c = _cpu(lambda: run_deployment(dep, progress=False, kinematics=False).summary)
        return s["simulated_time_s"], s["wall_time_s"], c

    def optimised():
        run, c = _cpu(lambda: simulate_full(mech, command, model.fold_stowed))
        return run.simulated_s, run.wall_s, c - c_build_replay

    ratios = []
    for k in range(rounds):
        res = {}
        for name in (("today", "replay") if k % 2 == 0 else ("replay", "today")):
            res[name] = (today if name == "today" else optimised)()
            sim, wall, c = res[name]
            print(f"  round {k + 1} {name:>6}: {sim:6.1f} s simulated, {c:6.1f} s CPU ({c / sim:.3f} CPU s per simulated s), "
                  f"simulator {wall:6.1f} s wall ({sim / wall:.2f}x real time)")
        ratios.append((res["replay"][2] / res["replay"][0]) / (res["today"][2] / res["today"][0]))
        print(f"  round {k + 1}: replay / today's deployment, CPU per simulated second: {ratios[-1]:.3f}")
    print(f"replay / today's deployment (CPU per simulated s), {rounds} round(s): " + ", ".join(f"{r:.3f}" for r in ratios))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--units", type=int, nargs="+", default=[12])
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--no-replay", action="store_true")
    a = p.parse_args()
    for n in a.units:
        bench(n, a.rounds, not a.no_replay)


if __name__ == "__main__":
    main()
