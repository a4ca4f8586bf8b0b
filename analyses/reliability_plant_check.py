"""A reliability sample on the windowed plant against the same sample at a 10 ms coarse step, and on the full plant.

    python analyses/reliability_plant_check.py [--units 1] [--samples 0 1 2] [--seed 1] [--steps 0.04 0.02] [--reference 0.01|full]
                                               [--full]

For each sample index (drawn with --seed, scatter on, as the study draws it) runs reliability.runner.simulate_sample on the
windowed plant (data/reliability.json plants.windowed: compliant latch, implicit cable, lock-up window) at each coarse step
of --steps and at the --reference coarse step, and with --full on the full plant (deployment.json's, the study's
default), and prints per sample the outcome, the unit and hinge, the lock-up time, the peak cable tension, latch load,
joint force and motor torque, the latch spread, the process CPU s and each figure's relative difference from the
reference run (--reference full: the full plant is the reference, and the windowed plant runs at --steps only). The
windowed plant may replace the reference for a study only where every figure agrees
(docs/reliability.md, 'The windowed plant').
"""

import argparse
import math
import time

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import draw_sample
from tsdtm_drake.reliability.runner import simulate_sample

FIGURES = ("time_s", "peak_tension_N", "peak_latch_load_N", "peak_joint_force_N", "peak_motor_torque_Nm", "latch_spread_s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=1)
    ap.add_argument("--samples", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=float, nargs="+", default=[0.04, 0.02])
    ap.add_argument("--reference", default="0.01", help="the windowed plant's coarse step (s) of the reference run, or 'full'")
    ap.add_argument("--full", action="store_true", help="also the full plant (deployment.json's)")
    a = ap.parse_args()
    mech = Mechanism(RingSpec(units=a.units))
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    full_ref = a.reference == "full"
    ref_label = "the full plant" if full_ref else f"the windowed plant at a {float(a.reference) * 1e3:g} ms coarse step"
    print(f"{a.units} unit(s), seed {a.seed}; relative difference from {ref_label}")
    print(f"{'sample':>6} {'run':>14} {'outcome':>8} {'unit/hinge':>10} " + " ".join(f"{f:>22}" for f in FIGURES) + f" {'CPU s':>7}")
    for i in a.samples:
        s = draw_sample(a.seed, i, n_h, mech.n_units, scatter=True)
        runs = [("full", "full", None)] if full_ref else []
        runs += [(f"windowed {h * 1e3:g} ms", "windowed", h) for h in ([] if full_ref else [float(a.reference)]) + a.steps]
        if a.full and not full_ref:
            runs.append(("full", "full", None))
        ref = None
        for label, plant, h in runs:
            c0 = time.process_time()
            row, _ = simulate_sample(mech, s, plant=plant, time_step=h)
            cpu = time.process_time() - c0
            ref = row if ref is None else ref
            cells = []
            for f in FIGURES:
                v, r = float(row[f]), float(ref[f])
                rel = "" if row is ref or not (math.isfinite(v) and math.isfinite(r) and r) else f" ({100 * (v - r) / abs(r):+.2f} %)"
                cells.append(f"{v:.5g}{rel}")
            print(f"{i:>6} {label:>14} {row['outcome']:>8} {str(row['unit']) + '/' + str(row['hinge']):>10} "
                  + " ".join(f"{c:>22}" for c in cells) + f" {cpu:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
