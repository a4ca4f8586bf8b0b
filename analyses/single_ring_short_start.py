"""Diagnostic, not the data's figures: the single ring of N bays at 25 m with its soft start shortened (deployment.json's
ramp_force_fraction replaced by FRACTION; 50 gives the 4 s minimum ramp), reeled to lock-up at 10 ms, printing the
events, the end state, the knee folds and the cable tensions (docs/single_ring.md).

    PYTHONPATH=$PWD python analyses/single_ring_short_start.py N FRACTION
"""
import json
import sys
import time
from dataclasses import replace

import numpy as np

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, simulate
from tsdtm_drake.model.mechanism import Mechanism, RingSpec


def main() -> None:
    sys.path.insert(0, "analyses")
    from single_ring_deploy import end_state

    n, frac = int(sys.argv[1]), float(sys.argv[2])
    cfg = DeploymentConfig.load()
    cfg = replace(cfg, sequence=replace(cfg.sequence, ramp_force_fraction=frac))
    mech = Mechanism(RingSpec(aperture=25, units=n, topology="single_ring"))
    t0 = time.process_time()
    dep = build_deployment(mech, cfg, time_step=0.01)
    print("soft start", dep.parts.plan.start_ramp, flush=True)
    sim = simulate(dep, False, progress=False)
    es = end_state(dep, sim.root)
    parts = dep.parts
    ctx = parts.system.GetMyContextFromRoot(sim.root)
    folds = np.degrees(parts.gauge(parts.port("body_poses").Eval(ctx)))
    print(json.dumps({"events": dict(sim.final.events), "end": es, "folds_deg": folds.tolist(),
                      "tensions": np.asarray(parts.port("tension").Eval(ctx)).tolist(), "cpu": time.process_time() - t0}, default=str))


if __name__ == "__main__":
    main()
