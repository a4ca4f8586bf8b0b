"""A reliability sample on a screening plant (windowed or reduced) against the same sample on a reference plant.

    python analyses/reliability_plant_check.py [--units 1] [--samples 0 1 2] [--seed 1] [--plants windowed|reduced ...]
                                               [--steps 0.04 0.02] [--reference 0.01|full] [--full]
                                               [--fault NAME[:ARG]] [--case nominal|cold|hot] [--cache FILE]

For each sample index (drawn with --seed, scatter on, without the pin offsets, with --fault and --case as the study draws
them) runs reliability.runner.simulate_sample on each plant of --plants (the windowed plant at each coarse step of
--steps; the reduced plant at its own step) and on the reference (--reference full: the full plant, deployment.json's;
a number: the windowed plant at that coarse step), and prints per sample the outcome, the unit and hinge, the lock-up
time, the peak cable tension, latch load, joint force and motor torque, the latch spread, the process CPU s and each
figure's relative difference from the reference run. With --cache FILE the reference rows are read from (and new ones
appended to) FILE as JSON lines keyed by (units, seed, sample, fault, case), so a costly full-plant sample runs once.
After the table: the misclassification count (outcome differs from the reference) with its Clopper-Pearson 95 % upper
bound, and the largest lock-up-time and peak-tension differences (docs/reliability.md, 'The reduced plant').
"""

import argparse
import json
import math
import time
from pathlib import Path

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import Fault, draw_sample
from tsdtm_drake.reliability.runner import simulate_sample
from tsdtm_drake.reliability.stats import clopper_pearson

FIGURES = ("time_s", "peak_tension_N", "peak_latch_load_N", "peak_joint_force_N", "peak_motor_torque_Nm", "latch_spread_s")


def _key(units: int, seed: int, index: int, fault: str, case: str) -> str:
    return f"{units}/{seed}/{index}/{fault}/{case}"


def _cached(path: Path | None) -> dict:
    if path is None or not path.exists():
        return {}
    rows = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            d = json.loads(line)
            rows[d["key"]] = d
    return rows


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=1)
    ap.add_argument("--samples", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--plants", nargs="+", default=["windowed"], help="the screening plants (windowed, reduced)")
    ap.add_argument("--steps", type=float, nargs="+", default=[0.04, 0.02], help="the windowed plant's coarse steps (s)")
    ap.add_argument("--reference", default="0.01", help="the windowed plant's coarse step (s) of the reference run, or 'full'")
    ap.add_argument("--full", action="store_true", help="also the full plant (deployment.json's)")
    ap.add_argument("--fault", default="", help="a fault every sample has (NAME[:ARG])")
    ap.add_argument("--case", default="nominal")
    ap.add_argument("--cycle", action="store_true")
    ap.add_argument("--scatter", type=int, choices=[0, 1], default=1)
    ap.add_argument("--cache", type=Path, default=None, help="JSON lines of reference rows (read, and appended to)")
    ap.add_argument("--reference-only", action="store_true", help="run (and cache) the reference rows only")
    a = ap.parse_args()
    mech = Mechanism(RingSpec(units=a.units))
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    faults = (Fault.parse(a.fault),) if a.fault else ()
    full_ref = a.reference == "full"
    cache = _cached(a.cache) if full_ref else {}
    ref_label = "the full plant" if full_ref else f"the windowed plant at a {float(a.reference) * 1e3:g} ms coarse step"
    print(f"{a.units} unit(s), seed {a.seed}, fault {a.fault or 'none'}, case {a.case}; relative difference from {ref_label}")
    print(f"{'sample':>6} {'run':>14} {'outcome':>15} {'unit/hinge':>10} " + " ".join(f"{f:>22}" for f in FIGURES) + f" {'CPU s':>7}")
    compared: list[tuple[dict, dict]] = []
    for i in a.samples:
        s = draw_sample(a.seed, i, n_h, mech.n_units, scatter=bool(a.scatter), faults=faults, case=a.case)
        runs = [("full", "full", None)] if full_ref else []
        if not a.reference_only:
            for plant in a.plants:
                if plant == "windowed":
                    runs += [(f"windowed {h * 1e3:g} ms", "windowed", h) for h in ([] if full_ref else [float(a.reference)]) + a.steps]
                else:
                    runs.append((plant, plant, None))
        if a.full and not full_ref:
            runs.append(("full", "full", None))
        ref = None
        for label, plant, h in runs:
            key = _key(a.units, a.seed, i, a.fault, a.case) + ("/cycle" if a.cycle else "") + ("" if a.scatter else "/scatter0")
            if label == "full" and full_ref and key in cache:
                row, cpu = cache[key]["row"], cache[key]["cpu_s"]
            else:
                c0 = time.process_time()
                row, _ = simulate_sample(mech, s, cycle=a.cycle, plant=plant, time_step=h)
                cpu = time.process_time() - c0
                if label == "full" and full_ref and a.cache is not None:
                    with a.cache.open("a", encoding="utf-8") as f:
                        f.write(json.dumps({"key": key, "row": {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                                                                for k, v in row.items()}, "cpu_s": cpu}) + "\n")
            if ref is None:
                ref = row
            else:
                compared.append((ref, row))
            cells = []
            for f in FIGURES:
                v, r = _float(row[f]), _float(ref[f])
                rel = "" if row is ref or not (math.isfinite(v) and math.isfinite(r) and r) else f" ({100 * (v - r) / abs(r):+.2f} %)"
                cells.append(f"{v:.5g}{rel}")
            print(f"{i:>6} {label:>14} {row['outcome']:>15} {str(row['unit']) + '/' + str(row['hinge']):>10} "
                  + " ".join(f"{c:>22}" for c in cells) + f" {cpu:>7.1f}", flush=True)
    if compared:
        wrong = sum(1 for r, x in compared if r["outcome"] != x["outcome"])
        _, hi = clopper_pearson(wrong, len(compared))
        dt = [_float(x["time_s"]) - _float(r["time_s"]) for r, x in compared]
        dT = [(_float(x["peak_tension_N"]) - _float(r["peak_tension_N"])) / _float(r["peak_tension_N"]) for r, x in compared]
        dt, dT = [v for v in dt if math.isfinite(v)], [v for v in dT if math.isfinite(v)]
        print(f"misclassified {wrong} of {len(compared)} (Clopper-Pearson 95 % upper bound {hi:.3f})")
        if dt:
            print(f"lock-up time difference: {min(dt):+.4f} to {max(dt):+.4f} s")
        if dT:
            print(f"peak tension difference: {100 * min(dT):+.2f} to {100 * max(dT):+.2f} %")


if __name__ == "__main__":
    main()
