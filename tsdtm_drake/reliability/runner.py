"""Run one sample to its outcome: a value (a row of samples.csv), never an exception.

The sample's Diagram (reliability/plant.py) is simulated by deployment.run.simulate (stowed start, the latch
monitor, the lock-up window if on, the supervisor's sequence to lock-up and the hold; with `cycle` the stow as well).
Its `watch` checks the run every `check_period` simulated seconds (data/reliability.json `outcomes`) and ends it
early on:

- stalled: deploying, over the last `stall_window` the motor torque stayed within `torque_limit_fraction` of its limit
  (the winch can pull no harder) and the shortest cable shortened by less than `stall_progress` or by less than the
  slip regularisation v_r times the window, the creep of a ring its guides would hold (reliability/stall.py);
- closure-failure: a loop-closure pin is open by more than `closure_residual`.

Otherwise the run ends locked (the sequence done; with `cycle`, stowed again) or timed-out (the deployment's time
bound passed). A run that raises is the outcome `error` with its message. Each outcome names a unit and hinge: the
last latch to engage (locked) or the open hinge furthest from straight (otherwise), or the fault's target.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.systems.framework import EventStatus

from tsdtm_drake.config import load_reliability
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.metrics import joint_force_magnitudes, peak_latch_load
from tsdtm_drake.deployment.result import Deployment
from tsdtm_drake.deployment.run import Simulated, simulate
from tsdtm_drake.deployment.supervisor import Phase
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.reliability.geometry import clearance_covariates, has_offsets
from tsdtm_drake.reliability.inputs import Sample
from tsdtm_drake.reliability.stall import StallRule

OUTCOMES = ("locked", "stalled", "timed-out", "closure-failure", "error")
RESULT_COLUMNS = ("index", "case", "faults", "outcome", "unit", "hinge", "phase", "time_s", "end_time_s", "cycle_time_s", "peak_tension_N",
                  "peak_latch_load_N", "peak_joint_force_N", "peak_motor_torque_Nm", "latch_spread_s", "message")


def _watch(stuck: int | None, det: dict, verdict: dict, slip_reg: float):
    """The study's checks, as deployment.run.simulate's `watch`: one check per Diagram of the run, sharing the stall
    history across a lock-up window's handovers; slip_reg the run's slip regularisation (m/s, the stall rule's creep)."""
    period = float(det["check_period_s"])
    rule: list[StallRule] = []  # one rule for the run, made with the first Diagram's winch
    last = [-math.inf]

    def watch(dep: Deployment, simulator, root):
        parts, sup = dep.parts, dep.supervisor
        sctx = sup.GetMyContextFromRoot(root)
        pctx = parts.plant.GetMyMutableContextFromRoot(root)
        sys_ctx = parts.system.GetMyContextFromRoot(root)
        length_port, torque_port, poses_port = parts.port("cable_length"), parts.port("motor_torque"), parts.port("body_poses")
        if not rule:
            rule.append(StallRule(det, dep.config.winch.torque_limit, slip_reg))
        stall = rule[0]

        def check(context) -> EventStatus | None:
            if stuck is not None:  # latch-sticks: the stuck pawl stays in once the supervisor released the latches
                st = sup.decision(sctx)
                if not st.latched[stuck] and math.isfinite(st.latch_times[stuck]):
                    ids = dep.latch_ids[stuck]
                    for cid in ids if isinstance(ids, tuple) else (ids,):
                        if not parts.plant.GetConstraintActiveStatus(pctx, cid):
                            parts.plant.SetConstraintActiveStatus(pctx, cid, True)
            t = context.get_time()
            if t - last[0] < period - 1e-12:
                return None
            last[0] = t
            if dep.rp.closure_residual_from_poses(poses_port.Eval(sys_ctx)) > det["closure_residual_m"]:
                verdict["outcome"] = "closure-failure"
                return EventStatus.ReachedTermination(sup, "closure failure")
            if sup.state(sctx).phase != Phase.DEPLOY:
                stall.clear()
                return None
            shortest = float(np.min(length_port.Eval(sys_ctx)))
            if stall.update(t, shortest, float(torque_port.Eval(sys_ctx)[0])):
                verdict["outcome"] = "stalled"
                verdict["motor_torque_Nm"] = stall.torque
                return EventStatus.ReachedTermination(sup, "stalled at the winch's torque limit")
            return None

        return check

    return watch


def _peaks(sim: Simulated) -> dict:
    """The run's peak loads as deployment/metrics.py defines them (the latch's while engaged, up to the release), on
    however much of the run there is (a run ended early has no lock-up); NaN where a latch never engaged."""
    out = {}
    logs = {name: sim.log(name) for name in ("tension", "joint_force", "motor_torque", "latch_force") if name in sim.dep.loggers}
    logs = {name: (t, data) for name, (t, data) in logs.items() if t.size}
    if "tension" in logs:
        out["peak_tension_N"] = float(np.max(logs["tension"][1]))
    if "joint_force" in logs:
        out["peak_joint_force_N"] = float(np.max(joint_force_magnitudes(logs["joint_force"][1].T)))
    if "motor_torque" in logs:
        out["peak_motor_torque_Nm"] = float(np.max(np.abs(logs["motor_torque"][1])))
    if "latch_force" in logs:
        t, data = logs["latch_force"]
        load = peak_latch_load(t, data.T, sim.final.latch_times, dict(sim.final.events).get("release", math.inf))
        out["peak_latch_load_N"] = math.nan if load is None else load
    return out


def _series(sim: Simulated) -> dict[str, np.ndarray]:
    """A compact time history for the figures: time, mean cable length, largest fold, tension (largest cable)."""
    dep = sim.dep
    (ts, st), (_, ln), (tt, tl) = sim.log("state"), sim.log("cable_length"), sim.log("tension")
    plant, parts = dep.rp.plant, dep.parts
    ctx = plant.CreateDefaultContext()
    folds = []
    for x in st.T:
        plant.SetPositionsAndVelocities(ctx, x)
        folds.append(float(np.max(np.abs(parts.gauge(plant.get_body_poses_output_port().Eval(ctx))))))
    return {"time": ts, "fold_rad": np.array(folds), "cable_length_m": ln.mean(axis=0),
            "tension_time": tt, "tension_N": tl.max(axis=0)}


def error_row(sample: Sample, message: str) -> dict:
    """The row of a sample whose run raised (or whose worker was lost): outcome `error`, its message, its inputs."""
    row = {c: math.nan for c in RESULT_COLUMNS}
    row.update(index=sample.index, case=sample.case, faults=sample.fault_label, outcome="error", unit="", hinge="", phase="",
               message=message[:300])
    row.update(sample.inputs)
    return row


def simulate_sample(mech: Mechanism, sample: Sample, cycle: bool = False, data: dict | None = None, meshcat=None, visual_radius: float = 0.0,
                    series: bool = False, regularisation: float = 1.0, friction: bool = True, plant: str | None = None,
                    time_step: float | None = None, base: DeploymentConfig | None = None) -> tuple[dict, dict | None]:
    """(row, series): the sample's outcome and results (RESULT_COLUMNS, then its inputs), and with `series` its time
    history, on data/reliability.json's plant `plant` (None: study.plant; `time_step` overrides its coarse step; `base` the
    deployment configuration the sample's is built on, None: data/deployment.json's). Never raises for a failed run: the
    exception is the outcome `error`."""
    from tsdtm_drake.reliability.plant import build_sample, plant_options

    d = load_reliability() if data is None else data
    det = d["outcomes"]
    row: dict = {"index": sample.index, "case": sample.case, "faults": sample.fault_label, "outcome": "error", "unit": "", "hinge": "",
                 "phase": "", "time_s": math.nan, "end_time_s": math.nan, "cycle_time_s": math.nan, "peak_tension_N": math.nan,
                 "peak_latch_load_N": math.nan, "peak_joint_force_N": math.nan, "peak_motor_torque_Nm": math.nan, "latch_spread_s": math.nan,
                 "message": ""}
    hist = None
    dep = None
    if plant_options(plant, d).get("model") == "reduced":  # the 1-DoF screening plant (reliability/reduced.py)
        try:
            from tsdtm_drake.reliability.reduced import reduced_row

            fields, hist = reduced_row(mech, sample, cycle, d, plant or d["study"]["plant"], series)
            if fields["outcome"] == "locked":  # the load model (reliability/loads.py): the path has no internal loads
                from tsdtm_drake.reliability.loads import design_gains, sample_loads

                gains = design_gains(mech.spec)
                if gains is None:
                    fields["message"] = "no loads: the load model's calibration runs of the design's unit did not lock"
                else:
                    fields.update(sample_loads(mech, sample, fields["peak_tension_N"], gains, d))
            row.update(fields)
        except Exception as e:  # noqa: BLE001 - a sample that raises is an outcome, not a crash of the study
            row.update(outcome="error", message=f"{type(e).__name__}: {e}"[:300])
        row.update(sample.inputs)
        return row, hist
    try:
        dep = build_sample(mech, sample, base, meshcat=meshcat, visual_radius=visual_radius, data=d, regularisation=regularisation,
                           friction=friction, plant=plant, time_step=time_step)
        parts = dep.parts
        if has_offsets(sample, d):
            row.update(clearance_covariates(dep.mech, sample, d))  # the pin errors' covariates, from the rebuilt geometry
        sticks = sample.fault("latch-sticks")
        verdict: dict = {}
        sim = simulate(dep, cycle, progress=False, watch=_watch(None if sticks is None else sticks[1], det, verdict,
                                                                  regularisation * float(d["regularisation"]["slip_reg_m_s"])))
        root, final = sim.root, sim.final
        events = dict(final.events)
        done = final.phase == Phase.DONE
        outcome = verdict.get("outcome") or ("locked" if done else "timed-out")
        row.update(outcome=outcome, phase=final.phase.name.lower(), end_time_s=root.get_time(), time_s=events.get("lockup", math.nan),
                   cycle_time_s=events.get("stowed", math.nan))
        times = np.array(final.latch_times)
        if np.isfinite(times).any():
            row["latch_spread_s"] = float(np.nanmax(times) - np.nanmin(times))
        hs = parts.hinges
        if outcome == "locked":
            k = int(np.nanargmax(times))
        else:
            poses = parts.port("body_poses").Eval(parts.system.GetMyContextFromRoot(root))
            folds = np.abs(np.array(final.folds)) if final.folds else np.abs(parts.gauge(poses))
            open_ = [i for i in range(len(hs)) if not final.latched[i]] or list(range(len(hs)))
            k = max(open_, key=lambda i: folds[i])
            if sticks is not None and outcome != "locked":
                k = sticks[1]
        row.update(unit=hs[k].unit, hinge=hs[k].node)
        row.update(_peaks(sim))
        if "motor_torque_Nm" in verdict:
            row["message"] = f"motor at {verdict['motor_torque_Nm']:.4g} N m of {dep.config.winch.torque_limit:.4g}"
        if series:
            hist = _series(sim)
    except Exception as e:  # noqa: BLE001 - a sample that raises is an outcome, not a crash of the study
        row.update(outcome="error", message=f"{type(e).__name__}: {e}"[:300])
    row.update(sample.inputs)
    return row, hist


def run_sample_task(spec, sample: Sample, cycle: bool = False, plant: str | None = None) -> tuple[dict, float]:
    """The work of one sample on a worker: the mechanism rebuilt from the design value; (row, CPU seconds)."""
    cpu0 = time.process_time()
    row, _ = simulate_sample(Mechanism(spec), sample, cycle, plant=plant)
    return row, time.process_time() - cpu0
