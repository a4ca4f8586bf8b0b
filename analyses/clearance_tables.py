"""The reduced plant on a sample's perturbed geometry: its first-order clearance tables (what the reduced plant runs on,
reliability/reduced._clearance_tables), tables rebuilt from the solved least-squares closure, the design's nominal
tables (the offsets ignored), and optionally the full plant.

    python analyses/clearance_tables.py [--units 1] [--seed 3] [--indices 0,1,2] [--full]

For each sample (as the study draws it, with its per-lug offsets) prints one JSON line per run: the reduced plant on the
nominal tables, on its first-order clearance tables, on tables rebuilt from the sample's solved perturbed closure
(reliability/geometry.sample_mechanism: the coordinate s, the scissor angle, the folds and their rates, the cable runs
and length from its least-squares closure, ~20 CPU s; m and c the nominal's at the same s, V' the nominal's plus the
hinge springs' change; they end where the closure solves, doubling the end fold: a chord too short to straighten snaps
through its dead centre, and every latch engages at their end), and with --full the full plant: outcome, lock-up time,
each latch's time, the last latch's unit and hinge, peak tension, the tables' end fold and the CPU seconds of the
tables and of the run (docs/reliability.md, 'Pin clearance on the reduced plant').
"""

import argparse
import json
import math
import time

import numpy as np

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.loop import unit_cable_length, unit_cable_rate
from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, path_unit, solve_fold, stowed_fold, unit_hinges
from tsdtm_drake.errors import SolveError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.reduced import PathTable, ReducedModel
from tsdtm_drake.reliability.geometry import lug_count, sample_mechanism
from tsdtm_drake.reliability.inputs import draw_sample
from tsdtm_drake.reliability.reduced import PathExtras, _design_tables, _path_extras, simulate_reduced
from tsdtm_drake.reliability.runner import simulate_sample


def perturbed_model(model: ReducedModel, extras: PathExtras, mech: Mechanism, spring: tuple[float, float], end_fold: float) -> ReducedModel:
    """The reduced model of `mech` (a perturbed geometry) on the nominal `model`: its own s = stowed fold - largest fold,
    scissor angle, cable length and rate at its own Chebyshev-Lobatto nodes from its solved closure; m and c the
    nominal's at the same s; V' the nominal's plus the change of the springs' k (fold - free) dfold/ds over the ring's
    hinges (spring = (k, free)). The tables end at end_fold (rad), doubled until the perturbed closure solves there (a
    chord too short to straighten snaps through its dead centre: the largest fold jumps)."""
    one = path_unit(mech)
    hs = path_hinges(one)
    f0 = stowed_fold(mech)
    t0 = model.table
    while True:
        try:
            solve_fold(mech, end_fold, mech.unit.deployed_theta - 1e-9)
            break
        except SolveError:
            end_fold *= 2.0
            if end_fold > 0.5 * f0:
                raise
    s_end = f0 - end_fold
    n = t0.s.size
    x = 0.5 * s_end * (1 - np.cos(np.pi * np.arange(n) / (n - 1)))
    k, free = spring
    H = extras.n_hinge_types
    theta, dv, ell, dell = [], [], [], []
    for si, th in zip(x, np.interp(x, t0.s, t0.theta), strict=True):
        cfg, rates = solve_fold(mech, f0 - si, th)
        folds, dfold = fold_and_rate(one, cfg, rates, hs)
        dth = -1.0 / float(dfold[int(np.argmax(folds))])
        theta.append(cfg.theta)
        dv.append(mech.n_units * k * float((folds - free) @ (dfold * dth)))
        ell.append(unit_cable_length(mech, cfg))
        dell.append(unit_cable_rate(mech, cfg, rates) * dth)
    nominal_dv = mech.n_units * k * np.array([float((e[:H] - free) @ e[H:2 * H]) for e in map(extras.values, x)])
    table = PathTable(x, np.array(theta), model.m(x), model.dV(x) + np.array(dv) - nominal_dv, model.c(x), np.array(ell),
                      np.array(dell), model.post(x), t0.J, t0.q)
    return ReducedModel(mech, table, model.cables, s_end, f0, model.hardware, model.degree)


def summary(label: str, row: dict, extra: dict) -> dict:
    return {"run": label, **{k: row[k] for k in ("outcome", "time_s", "unit", "hinge", "peak_tension_N", "latch_spread_s") if k in row}, **extra}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=1)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--indices", default="0")
    ap.add_argument("--full", action="store_true", help="run the full plant too")
    a = ap.parse_args()
    mech = Mechanism(RingSpec(units=a.units))
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    end = 0.001  # data/reliability.json plants.reduced path_end_fold_deg
    model, extras, _ = _design_tables(mech.spec, end)
    springs = DeploymentConfig.load().for_unit(mech.unit.topo).springs
    hs = unit_hinges(mech)
    for i in (int(v) for v in a.indices.split(",")):
        s = draw_sample(a.seed, i, n_h, mech.n_units, n_lugs=lug_count(mech.spec))
        for label in ("nominal tables", "first-order tables", "rebuilt tables"):
            c0 = time.process_time()
            tables, info = (mech, model, extras) if label == "nominal tables" else None, {}
            if label == "rebuilt tables":
                pm = sample_mechanism(mech, s)
                model_p = perturbed_model(model, extras, pm, (springs.stiffness, springs.free_angle), math.radians(end))
                tables = (pm, model_p, _path_extras(model_p, pm))
                info = {"end_fold_deg": math.degrees(model_p.fold_stowed - model_p.s_end), "tables_cpu_s": time.process_time() - c0,
                        "d_ell_stowed_m": float(model_p.ell(0.0) - model.ell(0.0))}
            c1 = time.process_time()
            run = simulate_reduced(mech, s, tables=tables)
            k = int(np.nanargmax(run.latch_times)) if np.isfinite(run.latch_times).any() else 0
            row = {"outcome": run.outcome, "time_s": run.events.get("lockup", math.nan), "unit": hs[k].unit, "hinge": hs[k].node,
                   "peak_tension_N": run.peak_tension, "latch_times_s": [float(t) for t in run.latch_times]}
            print(json.dumps(summary(label, row, {"index": i, **info, "run_cpu_s": time.process_time() - c1})), flush=True)
        if a.full:
            c0 = time.process_time()
            row, _ = simulate_sample(mech, s)
            print(json.dumps(summary("full plant", row, {"index": i, "cpu_s": time.process_time() - c0})), flush=True)


if __name__ == "__main__":
    main()
