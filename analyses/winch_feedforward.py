"""The default TSDTM ring's full cycle with the winch's tension feed-forward set to F (deployment.json
winch.tension_feedforward; the default is 0): where the fastest post is (phase, post), the drum's droop there
((sum T) r^2 / K) and the summary's times and loads (docs/double_ring.md, 'Winch, springs and soft start').

    PYTHONPATH=$PWD python analyses/winch_feedforward.py --feedforward 1 -o /tmp/ff1.json
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

KEYS = ("intermediate_time_s", "deploy_time_s", "cycle_time_s", "peak_tension_N", "peak_tension_deploy_N", "peak_joint_force_N",
        "engage_speed_rad_s", "lockup_cable_shock_N", "peak_post_speed_m_s", "cpu_time_s")


def fastest_post(dep, res, phase: np.ndarray) -> dict:
    """The fastest post over the samples in `phase`: its speed, time, name, and the drum's speed and droop there."""
    plant, S = dep.rp.plant, res.series
    posts = [n for n, b in dep.mech.bodies.items() if b.kind == "post"]
    index = [dep.parts.body_index[n] for n in posts]
    ctx = plant.CreateDefaultContext()
    best = (-1.0, 0, 0)
    for k in np.nonzero(phase)[0]:
        plant.SetPositionsAndVelocities(ctx, S["state"][k])
        vel = plant.get_body_spatial_velocities_output_port().Eval(ctx)
        speeds = [float(np.linalg.norm(vel[i].translational())) for i in index]
        if max(speeds) > best[0]:
            best = (max(speeds), int(k), int(np.argmax(speeds)))
    speed, k, p = best
    w = dep.config.winch
    total = float(np.sum(S["tension"][k]))
    return {"speed_m_s": speed, "time_s": float(S["time"][k]), "post": posts[p], "drum_speed_m_s": float(S["winch"][k, 1]),
            "total_tension_N": total, "droop_m_s": total * w.reel_radius**2 / w.speed_gain}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--feedforward", type=float, default=0.0)
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args()
    cfg = DeploymentConfig.load()
    cfg = replace(cfg, winch=replace(cfg.winch, tension_feedforward=args.feedforward))
    mech = Mechanism(RingSpec())
    dep = build_deployment(mech, cfg)
    res = run_deployment(dep, cycle=True, kinematics=False)
    t, ev = res.series["time"], res.events
    out = {"tension_feedforward": args.feedforward, "summary": {k: res.summary[k] for k in KEYS}, "events": ev,
           "deploying": fastest_post(dep, res, t <= ev["lockup"]), "stowing": fastest_post(dep, res, t >= ev["release"])}
    with open(args.output, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
