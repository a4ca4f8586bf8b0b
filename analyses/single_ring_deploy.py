"""The single-ring truss deployed as a whole ring (docs/single_ring.md): every bay's knee and corner gears, the cable
through every diagonal on one winch, to lock-up and (``--cycle``) stowed again. A run that does not lock up or stow is
written as an outcome with its status: the simulated end state (largest knee fold, latched knees, the cable tensions
and the motor torque against its limit), not an exception.

    PYTHONPATH=$PWD python analyses/single_ring_deploy.py --units 12 [--aperture 25] [--cycle] [--time-step 0.01] -o /tmp/sr12.json
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from tsdtm_drake.deployment.metrics import kinematic_check, metrics
from tsdtm_drake.deployment.run import build_deployment, simulate
from tsdtm_drake.deployment.supervisor import Phase
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

KEYS = ("intermediate_time_s", "deploy_time_s", "cycle_time_s", "peak_tension_N", "peak_tension_deploy_N",
        "max_closure_residual_m", "equilibrium_tension_lock_N", "equilibrium_tension_stowed_N", "cable_stroke_m",
        "engage_speed_rad_s")


def end_state(dep, root) -> dict:
    """What the simulation ended in: folds, latches, tensions, motor torque (against the winch's limit)."""
    parts = dep.parts
    sys_ctx = parts.system.GetMyContextFromRoot(root)
    folds = np.abs(parts.gauge(parts.port("body_poses").Eval(sys_ctx)))
    plant = parts.plant
    pctx = plant.GetMyContextFromRoot(root)
    latched = [bool(plant.GetConstraintActiveStatus(pctx, c)) for c in dep.latch_ids]
    tension = np.asarray(parts.port("tension").Eval(sys_ctx), float)
    return {"time_s": root.get_time(), "largest_fold_deg": math.degrees(float(np.max(folds))),
            "knees_latched": int(sum(latched)), "knees": len(latched),
            "tension_min_N": float(np.min(tension)), "tension_max_N": float(np.max(tension)),
            "winch_line_pull_limit_N": dep.config.winch.torque_limit / dep.config.winch.reel_radius}


def topology(knee_torque: float | None):
    """The single ring's topology, or a copy whose knee springs give `knee_torque` N m at lock in place of the data's
    sizing rule (chord_hinges.spring_sizing, which sizes them to the bay; the winch stays sized to the cables)."""
    if knee_torque is None:
        return "single_ring"
    from tsdtm_drake.config import Topology, data_root

    raw = json.loads((data_root() / "units" / "single_ring.json").read_text(encoding="utf-8"))
    raw["chord_hinges"]["springs"]["torque_at_lock_Nm"] = float(knee_torque)
    raw["chord_hinges"].pop("spring_sizing", None)
    return Topology.from_json("single_ring", raw)


def run(units: int, aperture: float, cycle: bool, kinematics: bool, time_step: float | None = None,
        knee_torque: float | None = None) -> dict:
    mech = Mechanism(RingSpec(aperture=aperture, units=units, topology=topology(knee_torque)))
    t0 = time.process_time()
    dep = build_deployment(mech, time_step=time_step)
    sim = simulate(dep, cycle, progress=True)
    final = sim.final
    events = dict(final.events)
    out = {"units": units, "aperture_m": aperture, "cycle": cycle,
           "knee_torque_at_lock_Nm": dep.config.springs.torque_at_lock, "time_step_s": dep.parts.plant.time_step(),
           "winch_torque_limit_Nm": dep.config.winch.torque_limit, "soft_start_s": dep.parts.plan.start_ramp,
           "max_time_s": sim.max_time, "events_s": events, "end": end_state(dep, sim.root)}
    if "lockup" not in events:
        out["status"] = f"no lock-up within {sim.max_time:.0f} s (largest knee fold {out['end']['largest_fold_deg']:.3f} deg)"
    elif cycle and final.phase != Phase.DONE:
        out["status"] = f"locked up at {events['lockup']:.1f} s; not stowed again within {sim.max_time:.0f} s (phase {final.phase.name})"
    else:
        out["status"] = "locked up" + (" and stowed again" if cycle else "")
        res = metrics(dep, sim.root, final, cycle, logs=sim.logs())
        if kinematics:
            kinematic_check(dep, res)
        out.update({k: res.summary.get(k) for k in KEYS + ("kinematic_velocity_agreement",
                                                           "kinematic_acceleration_agreement", "kinematic_samples_off_path")})
    if "lockup" in events and out.get("max_closure_residual_m") is None:
        res = metrics(dep, sim.root, final, False, logs=sim.logs()) if not cycle else None
        if res is not None:
            out.update({k: res.summary.get(k) for k in KEYS})
    out["cpu_s"] = time.process_time() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=12)
    ap.add_argument("--aperture", type=float, default=25.0)
    ap.add_argument("--cycle", action="store_true")
    ap.add_argument("--kinematics", action="store_true")
    ap.add_argument("--time-step", type=float, default=None, help="plant step, s (default: the topology's, 1 ms)")
    ap.add_argument("--knee-torque", type=float, default=None, help="knee spring torque at lock, N m (default: the data's, sized to the bay)")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    out = run(a.units, a.aperture, a.cycle, a.kinematics, a.time_step, a.knee_torque)
    text = json.dumps(out, indent=1, default=str)
    print(text)
    with open(a.output, "w", encoding="utf-8") as f:
        f.write(text + "\n")


if __name__ == "__main__":
    main()
