"""Loads and metrics of a deployment run, computed afterwards from the logs and the supervisor's event times.

Nothing here runs during the simulation: the state is logged at the log period, tensions and joint reactions
at the load log period (every step by default: peaks and the lock-up shock are transients of a few steps).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.tree import BodyIndex

from tsdtm_drake.deployment.kinematics import unit_kinematics
from tsdtm_drake.deployment.result import Deployment, DeploymentResult
from tsdtm_drake.deployment.supervisor import SupervisorState

LOAD_LOGS = ("tension", "joint_force", "fold_rate", "latch_force")  # logged at the load log period (every step by default)


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time y falls to `level`, linearly interpolated between samples (nan if it never does)."""
    below = np.nonzero(y <= level)[0]
    if len(below) == 0:
        return math.nan
    k = int(below[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (y[k - 1] - level) / (y[k - 1] - y[k]))


def joint_force_magnitudes(rows: np.ndarray) -> np.ndarray:
    """|F| per sample and joint from the joint_force log's rows (a row per sample: x, y, z per joint)."""
    return np.linalg.norm(rows.reshape(len(rows), -1, 3), axis=2)


def peak_latch_load(load_time: np.ndarray, latch_force: np.ndarray, latch_times, release: float = math.inf) -> float | None:
    """The largest |pawl force| of a latch while it was engaged (after its latch time, up to the release; a row of
    `latch_force` per sample, a column per latch), over the latches that engaged; None if none did."""
    loads = []
    for i, t_on in enumerate(latch_times):
        on = (load_time > t_on) & (load_time <= release)
        if math.isfinite(t_on) and on.any():
            loads.append(float(np.max(np.abs(latch_force[on, i]))))
    return max(loads) if loads else None


def _logs(dep: Deployment, root, logs: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> dict[str, np.ndarray]:
    """The loggers' series from `root`, or from `logs` (name: (times, rows), a run's merged logs)."""
    out = {}
    for name, log in dep.loggers.items():
        if logs is None:
            data = log.FindLog(root)
            times, rows = data.sample_times(), data.data().T
        else:
            times, rows = logs[name]
        out["load_time" if name in LOAD_LOGS else "time"] = times
        out[name] = rows
    return out


def _replay(dep: Deployment, states: np.ndarray) -> dict[str, np.ndarray]:
    """Fold angles, energies, closure residual and fastest post speed recomputed from logged plant states."""
    rp, parts = dep.rp, dep.parts
    plant = rp.plant
    ctx = plant.CreateDefaultContext()
    posts = [plant.get_body(BodyIndex(parts.body_index[n])) for n, b in dep.mech.bodies.items() if b.kind == "post"]
    folds, ke, residual, post_speed = [], [], [], []
    poses_port = plant.get_body_poses_output_port()
    for x in states:
        plant.SetPositionsAndVelocities(ctx, x)
        poses = poses_port.Eval(ctx)
        folds.append(parts.gauge(poses))
        ke.append(plant.CalcKineticEnergy(ctx))
        residual.append(rp.closure_residual_from_poses(poses))
        vels = [plant.EvalBodySpatialVelocityInWorld(ctx, b).translational() for b in posts]  # the posts' only
        post_speed.append(float(np.max(np.linalg.norm(vels, axis=1))))
    folds = np.array(folds)
    return {"fold": folds, "spring_energy": parts.spring_energy(folds), "kinetic_energy": np.array(ke),
            "closure_residual": np.array(residual), "post_speed": np.array(post_speed)}


def metrics(dep: Deployment, root, final: SupervisorState, cycle: bool, logs: dict | None = None) -> DeploymentResult:
    """Series and summary of a finished run (from the loggers in `root`, or the merged `logs` of a multi-rate run)."""
    S = _logs(dep, root, logs)
    S.update(_replay(dep, S["state"]))
    S["q"] = S["state"][:, : dep.rp.plant.num_positions()]
    t, tl = S["time"], S["load_time"]
    S["tension_load"] = S["tension"]
    S["tension"] = np.column_stack([np.interp(t, tl, col) for col in S["tension_load"].T])  # on the log's time base
    events = dict(final.events)
    lock = events["lockup"]
    a, seq, plan = dep.config.analysis, dep.config.sequence, dep.plan
    summary = {
        "deploy_time_s": lock,
        "intermediate_time_s": _crossing(t, np.mean(S["cable_length"], axis=1), 0.5 * (plan.stowed_length + plan.deployed_length)),
        "cycle_time_s": events.get("stowed", math.nan),
        "peak_tension_N": float(np.max(S["tension_load"])),
        "peak_tension_deploy_N": float(np.max(S["tension_load"][tl <= lock])),
        "min_tension_N": float(np.min(S["tension_load"])),
        "latch_spread_s": float(np.nanmax(final.latch_times) - np.nanmin(final.latch_times)),
        "lockup_cable_shock_N": lockup_cable_shock(tl, S["tension_load"], final, plan.lock_tension, a.lockup_window),
    }
    if "joint_force" in S:
        f = S["joint_force"].reshape(len(tl), -1, 3)
        mag = np.linalg.norm(f, axis=2)
        S["max_joint_force"] = mag.max(axis=1)
        S["joint_force_time"] = tl
        summary["peak_joint_force_N"] = float(mag.max())
        summary["lockup_shock_N"] = lockup_shock(tl, f, final, a.lockup_window)
    summary.update(latch_metrics(dep, S, final))
    hold = (t >= events.get("hold", math.inf)) & (t <= events.get("hold_end", -math.inf))
    if hold.any():
        q_hold = S["q"][hold]
        summary["hold_drift_rad"] = float(np.max(np.abs(q_hold - q_hold[0])))
    summary["max_closure_residual_m"] = float(np.max(S["closure_residual"]))
    moving = (t <= lock) | (t >= events.get("release", math.inf))
    summary["peak_post_speed_m_s"] = float(np.max(S["post_speed"][moving]))
    if "release" in events:
        after = (tl >= events["release"]) & (tl <= events["release"] + a.lockup_window)
        summary["release_peak_tension_N"] = float(np.max(S["tension_load"][after]))
    summary.update({
        "speed_m_s": seq.speed,
        "cable_stroke_m": plan.stroke,
        "profile_stroke_time_s": plan.profile_stroke_time,
        "constant_speed_stroke_time_s": plan.stroke / seq.speed,
        "units": dep.mech.n_units,
        "equilibrium_tension_stowed_N": plan.stowed_tension,
        "equilibrium_tension_lock_N": plan.lock_tension,
        "start_ramp_s": plan.start_ramp,
        "stowed_effective_mass_per_cable_kg": plan.stowed_effective_mass,
        "cycle": cycle,
    })
    return DeploymentResult(summary, S, events)


def _first_engagement(final: SupervisorState) -> float:
    times = np.array(final.latch_times, dtype=float)
    return float(np.nanmin(times)) if np.isfinite(times).any() else math.nan


def lockup_shock(tl: np.ndarray, f: np.ndarray, final: SupervisorState, window: float) -> float:
    """The lock-up shock (N): the largest change of a joint reaction (f: samples x joints x 3, at the times tl) from its
    value at the last step before the first latch engaged (the approach's load) over the steps from that engagement to
    `window` s after lock-up. 0 if no step falls in that window."""
    first = _first_engagement(final)
    before = np.nonzero(tl < first - 1e-9 * max(1.0, first))[0]
    on = (tl >= first - 1e-9 * max(1.0, first)) & (tl < dict(final.events)["lockup"] + window)
    if not on.any() or not len(before):
        return 0.0
    return float(np.max(np.linalg.norm(f[on] - f[before[-1]], axis=2)))


def lockup_cable_shock(tl: np.ndarray, tension: np.ndarray, final: SupervisorState, quasi_static: float, window: float) -> float:
    """The lock-up shock in the cables (N): the largest rise of a cable's tension (samples x cables) over the quasi-static
    tension at lock (`quasi_static`: the hinge springs' equilibrium by virtual work, plan.lock_tension) while the latches
    engage and ring down with the drum stopped, from the first engagement to the end of the motor's stop dwell (the
    "slack" event, at most `window` s after lock-up). The slack pay-out that follows moves the springs' torque from the
    cables to the latches, a quasi-static change of the loads, not a lock-up transient. 0 if the tension stays below."""
    events = dict(final.events)
    first = _first_engagement(final)
    on = (tl >= first - 1e-9 * max(1.0, first)) & (tl < min(events["lockup"] + window, events.get("slack", math.inf)))
    return max(0.0, float(np.max(tension[on])) - quasi_static) if on.any() else 0.0


def latch_metrics(dep: Deployment, S: dict[str, np.ndarray], final: SupervisorState) -> dict:
    """engage_speed_rad_s: the largest |fold rate| of a hinge at the step its latch engaged (the state the engagement rule
    saw); peak_latch_load_N: the largest force in a compliant latch while it was engaged (None for the rigid weld, whose
    constraint force the plant does not report)."""
    if "fold_rate" not in S:
        return {}
    tl = S["load_time"]
    release = dict(final.events).get("release", math.inf)
    speeds = [abs(float(S["fold_rate"][int(np.argmin(np.abs(tl - t_on))), i])) for i, t_on in enumerate(final.latch_times)
              if math.isfinite(t_on)]
    load = peak_latch_load(tl, S["latch_force"], final.latch_times, release) if "latch_force" in S else None
    out = {"engage_speed_rad_s": max(speeds, default=math.nan), "peak_latch_load_N": load, "latch_model": dep.config.latch.model}
    hold_end = dict(final.events).get("hold_end", math.nan)
    if dep.parts.latch_springs and math.isfinite(hold_end):
        # the held fold against the springs' torque over k_theta: 1 where SAP applies the latch's stiffness, above 1 where
        # its near-rigid cap (beta = 0.1 for distance constraints) softens the latch at this step and the load is not the force
        k = int(np.argmin(np.abs(S["time"] - hold_end)))
        fold = np.abs(S["fold"][k])
        sp = dep.config.springs
        out["latch_hold_deflection_ratio"] = float(np.max(fold * dep.config.latch.rotational_stiffness / (sp.stiffness * (sp.free_angle - fold))))
    return out


def kinematic_check(dep: Deployment, res: DeploymentResult, stride: int = 1, unit: int = 0) -> None:
    """The paper's Fig. 7 cross-check of `unit` (simulation against the closed-loop geometry, about the topology's driver
    node: kinematics.py) into the result:
    from the start ramp + kinematics_delay to lock-up, away from the dead centre (the unit's own largest chord fold
    above kinematics_fold: the singularity is the unit's, and another unit may still be folded when it has latched),
    on every stride-th log sample, each read at the midpoint of the plant step that ended at it (kinematics.py:
    the logged velocity is the step's secant; the window's fine step opens below window.open_fold, within the dead-centre
    band left out here, so every sample compared is the coarse step's). kinematic_samples_off_path counts the samples
    past the dead centre, where the simulated unit has left the closed loop (no geometry to compare: see kinematics.py);
    0 on a sound run."""
    S, t, a = res.series, res.series["time"], dep.config.analysis
    own = [k for k, h in enumerate(dep.parts.hinges) if h.unit == unit]
    fold = np.max(np.abs(S["fold"][:, own]), axis=1)
    mask = (t > dep.config.sequence.ramp + a.kinematics_delay) & (t < res.events["lockup"]) & (fold > a.kinematics_fold)
    if stride > 1:
        keep = np.zeros_like(mask)
        keep[np.nonzero(mask)[0][::stride]] = True
        mask = keep
    kin = unit_kinematics(dep.rp, t[mask], S["state"][mask], unit=unit, vdots=S["vdot"][mask],
                          step=dep.rp.plant.time_step() or None)
    # second derivatives diverge like (theta_d - theta)^-3/2 at the dead centre: accelerations are compared further from it
    res.acc_where = fold[mask] > a.kinematics_fold_acc
    res.kinematics = kin
    res.summary["kinematic_velocity_agreement"] = kin.velocity_agreement()
    res.summary["kinematic_acceleration_agreement"] = kin.acceleration_agreement(where=res.acc_where)
    res.summary["kinematic_samples_off_path"] = int(np.count_nonzero(kin.off_path))
