"""Pareto sweeps of the minimum deployment time (issue 9 section 5): the reduced model's DirectCollocation, checked
with TOPP-RA, against the cable-tension limit and against the lock-up closing-speed limit, for one unit and the
12-unit ring, with today's profile (its lock-up time, peak tension and closing speed at lock-up) marked.

    PYTHONPATH=. python analyses/trajopt_pareto.py [--units 1 12] [--knots 41] [--no-today] [--out out/trajopt_pareto]

Every other limit stays at its default (tsdtm_drake/data/trajopt.json). Today's profile is the full SAP deployment
simulation (minutes for the ring); --no-today leaves the marker out.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.collocation import limits, min_time, with_limits
from tsdtm_drake.optimize.trajectory.reduced import reduced_model
from tsdtm_drake.optimize.trajectory.toppra_check import toppra_min_time
from tsdtm_drake.outputs.io import ensure_dir
from tsdtm_drake.outputs.pareto import write_pareto

TENSION_FACTORS = (1.02, 1.1, 1.3, 1.7, 2.5, 4.0, 8.0)  # times the springs' lock-up tension, capped at the winch's rating
LOCKUP_SPEEDS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)  # rad/s


def today(mech: Mechanism) -> dict:
    """Today's hand-made profile in the full SAP Diagram: lock-up time, peak tension deploying, closing speed at lock-up."""
    res = run_deployment(build_deployment(mech), progress=False, kinematics=False)
    t, fold = res.series["time"], res.series["fold"]
    lock = res.events["lockup"]
    rate = -np.gradient(fold, t, axis=0).max(axis=1)  # fastest hinge closing, from the logged folds
    before = (t <= lock) & (t >= lock - 0.5)
    return {"deploy_time_s": res.summary["deploy_time_s"], "peak_tension_deploy_N": res.summary["peak_tension_deploy_N"],
            "lockup_speed_rad_s": float(rate[before].max()) if before.any() else None}


def point(model, lim, knots: int, sweep: str, value: float) -> dict:
    row = {"units": model.cables, "sweep": sweep, sweep: value, "max_tension_N": lim.max_tension, "lockup_speed_rad_s": lim.lockup_speed}
    try:
        prof = min_time(model, lim, knots=knots)
        peak = float(prof.sample(model)["tension"].max())
        row |= {"optimal_time_s": prof.duration, "status": prof.status, "solve_s": prof.solve_time, "peak_tension_N": peak,
                "reel_speed_excess_m_s": prof.max_violation["reel_speed"]}
    except SolveError as e:
        row |= {"optimal_time_s": None, "status": str(e), "solve_s": None, "peak_tension_N": None, "reel_speed_excess_m_s": None}
    try:
        top = toppra_min_time(model, lim)
        row["toppra_time_s"] = top.duration
    except SolveError:
        row["toppra_time_s"] = None
    dc, tp = row["optimal_time_s"], row["toppra_time_s"]
    row["dc_over_toppra_pct"] = None if dc is None or tp is None else 100 * (dc / tp - 1)
    print(f"  {model.cables:2d} units {sweep} = {value:8.4g}: DC {dc if dc is None else round(dc, 3)} s, TOPP-RA "
          f"{tp if tp is None else round(tp, 3)} s ({row['status']})", flush=True)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--units", type=int, nargs="+", default=[1, 12])
    p.add_argument("--knots", type=int, default=41)
    p.add_argument("--no-today", action="store_true")
    p.add_argument("--out", default="out/trajopt_pareto")
    a = p.parse_args()
    out = ensure_dir(a.out)
    rows, marks = [], {}
    for units in a.units:
        mech = Mechanism(RingSpec(units=units))
        t0 = time.perf_counter()
        model = reduced_model(mech)
        base = limits(model)
        lock_t = max(model.equilibrium_tension(s) for s in np.linspace(0.0, model.s_end, 400))
        print(f"{units} unit(s): reduced model {time.perf_counter() - t0:.1f} s; spring tension at lock-up {lock_t:.2f} N, "
              f"default T_max {base.max_tension:.1f} N", flush=True)
        for f in TENSION_FACTORS:
            tmax = min(f * lock_t, base.max_tension)
            try:
                lim = limits(model, max_tension=tmax)
            except InputError as e:
                print(f"  T_max {tmax:.2f} N refused: {e}")
                continue
            rows.append(point(model, lim, a.knots, "max_tension_N", tmax))
        for v in LOCKUP_SPEEDS:
            rows.append(point(model, with_limits(base, lockup_speed=v), a.knots, "lockup_speed_rad_s", v))
        if not a.no_today:
            t0 = time.perf_counter()
            marks[units] = today(mech)
            print(f"  today's profile: {marks[units]} ({time.perf_counter() - t0:.0f} s wall)", flush=True)
        write_pareto(out, rows, marks)  # after each ring, so a long run leaves what it has
    for k, v in write_pareto(out, rows, marks).items():
        print(f"wrote {k}: {v}")


if __name__ == "__main__":
    main()
