"""The effect of the pin-clearance geometry on one reliability sample: the sample as the study draws it, and the same
sample with its pin offsets set to zero (every other input and the plant unchanged).

    python analyses/clearance_effect.py [--units 1] [--seed 3] [--index 0] [--plant full|windowed] [--runs clearance,zero]

Prints, for both runs, the outcome, the lock-up time, the peak loads, the latch spread, the clearance covariates (the
deployed chord's change and the least-squares closure residual of the perturbed unit) and the process CPU seconds, and
the peak constraint (joint) force over the first 0.5 s, where the plant's ball constraints take what is left of the
closure's least-squares residual (docs/reliability.md, 'Pin clearance').
"""

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from tsdtm_drake.deployment.run import simulate
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.geometry import lug_count
from tsdtm_drake.reliability.inputs import draw_sample
from tsdtm_drake.reliability.plant import build_sample
from tsdtm_drake.reliability.runner import simulate_sample

KEYS = ("outcome", "time_s", "peak_tension_N", "peak_latch_load_N", "peak_joint_force_N", "peak_motor_torque_Nm", "latch_spread_s",
        "clearance_chord_m", "clearance_residual_m")


def start_joint_force(mech: Mechanism, sample, plant: str | None) -> float:
    """The largest joint (constraint) force over the first 0.5 s of the run (N)."""
    sim = simulate(build_sample(mech, sample, plant=plant), False, progress=False, max_time=0.5)
    t, data = sim.log("joint_force")
    return float(np.max(np.linalg.norm(data.T.reshape(data.shape[1], -1, 3), axis=2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=1)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--plant", default=None)
    ap.add_argument("--runs", default="clearance,zero", help="which of the two runs (comma-separated)")
    a = ap.parse_args()
    mech = Mechanism(RingSpec(units=a.units))
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    s = draw_sample(a.seed, a.index, n_h, mech.n_units, n_lugs=lug_count(mech.spec))
    zero = replace(s, inputs={k: (0.0 if k.startswith("pin_offset_") else v) for k, v in s.inputs.items()})
    runs = [(label, smp) for key, label, smp in (("clearance", "clearance", s), ("zero", "zero offsets", zero)) if key in a.runs.split(",")]
    out = {}
    for label, smp in runs:
        c0 = time.process_time()
        row, _ = simulate_sample(mech, smp, plant=a.plant)
        out[label] = {k: row.get(k) for k in KEYS} | {"cpu_s": time.process_time() - c0, "message": row["message"]}
        print(label, json.dumps(out[label]), flush=True)
    for label, smp in runs:
        print(f"{label}: peak joint force over the first 0.5 s {start_joint_force(mech, smp, a.plant):.4g} N", flush=True)


if __name__ == "__main__":
    main()
