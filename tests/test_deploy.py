"""Rope-driven deployment: energy, tension, closure, lock-up and hold, the stow half, the post-speed cap, kinematics,
AutoDiff. One unit for the cycle; the 3-unit ring's synchronised lock-up is in test_deploy_ring.py."""

import json
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import add_deployment, equilibrium_tension
from tsdtm_drake.deployment.metrics import kinematic_check
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.deployment import write_outputs


@pytest.fixture(scope="module")
def unit():
    return Mechanism(RingSpec(units=1))


@pytest.fixture(scope="module")
def config():
    return DeploymentConfig.load()


@pytest.fixture(scope="module")
def run(unit):
    """The full cycle: deploy, lock, hold, re-tension, release, stow; the kinematic cross-check on every 4th sample
    (the CLI and report use all: measured 0.071 % / 0.33 %)."""
    dep = build_deployment(unit)
    res = run_deployment(dep, cycle=True, progress=False, kinematics=False)
    kinematic_check(dep, res, stride=4)
    return dep, res


@pytest.fixture(scope="module")
def undamped(unit):
    dep = build_deployment(unit, speed=0.1, cable_damping=0.0, hinge_damping=0.0)
    return dep, run_deployment(dep, progress=False, kinematics=False)


def test_energy_balance_undamped(undamped):
    """Work done by the cable on the structure = change of kinetic + spring energy, before lock-up.

    Measured +0.03 % (python analyses/deploy_checks.py); the remainder is SAP's regularised-constraint dissipation.
    """
    _, res = undamped
    S, t = res.series, res.series["time"]
    m = t < res.events["lockup"] - 0.2
    work = S["cable_work"][m][-1, 0] - S["cable_work"][m][0, 0]
    energy = S["kinetic_energy"][m] + S["spring_energy"][m]
    assert S["kinetic_energy"][m].max() > 0.2  # the start-up transient makes it more than quasi-static
    # Not a numerics-derived bound: the imbalance is 3.1e-4 / 6.6e-4 / 3.9e-4 at 10 / 5 / 2.5 ms, so it does not
    # converge in the step and its source is not isolated; 0.2 % is the acceptance bound of the energy check.
    assert work == pytest.approx(energy[-1] - energy[0], rel=0.002)


def test_cable_stays_taut_while_moving(run):
    """The hinge springs keep the cable in tension throughout the motion, out and back (a cable only pulls, so
    what can fail is a slack cable: zero tension)."""
    dep, res = run
    S, t = res.series, res.series["time"]
    out = (t > 1.0) & (t < res.events["lockup"])
    back = (t > res.events["release"] + 0.5) & (t < res.events["stowed"])
    assert S["tension"][out].min() > 5.0
    assert S["tension"][back].min() > 5.0


def test_slack_cable_carries_no_tension(unit, config):
    builder = DiagramBuilder()
    parts = add_deployment(builder, unit, config)
    builder.Connect(builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(), parts.winch_command)
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    plant, pctx = parts.plant, parts.plant.GetMyMutableContextFromRoot(root)
    sub = parts.system.GetMyContextFromRoot(root)
    plant.SetPositions(pctx, parts.rp.q_from_geometry(0.5))  # path much shorter than the free length
    assert parts.port("tension").Eval(sub)[0] == 0.0
    plant.SetPositions(pctx, parts.rp.q_from_geometry(0.0))
    assert parts.port("tension").Eval(sub)[0] == pytest.approx(parts.plan.stowed_tension, rel=1e-9)


def test_closure_holds_throughout(run):
    """Small against what the latches resolve: a closure error d on the shortest link tilts it by d / L, which must stay
    below the latch's engage angle (0.05 deg: 1.9e-3 m on the 2.2 m links of the default unit); measured 1.3e-6 m."""
    dep, res = run
    shortest = min(dep.mech.unit.link_lengths[k] for k in dep.mech.unit.active_links)
    assert res.summary["max_closure_residual_m"] < dep.config.latch.engage_angle * shortest


def test_locks_and_holds_without_the_motor(run):
    dep, res = run
    S, t = res.series, res.series["time"]
    hold = (t > res.events["hold"] + 0.5) & (t <= res.events["hold_end"])
    assert hold.sum() > 40
    assert S["tension"][hold].max() == 0.0  # cable slack, motor stopped: only the latches hold the ring
    assert np.abs(S["fold"][hold]).max() < dep.config.latch.engage_angle
    assert res.summary["hold_drift_rad"] < 1e-6


def test_a_chord_that_passes_straight_within_a_step_latches():
    """One unit of the 20-unit ring at 40 deg closes fast near lock-up: its chords pass straight inside one 10 ms step.
    The latch engages on the fold's sign change, and the ring holds straight on the latches at the deployed cable
    length. (The previous check, |fold| < 0.05 deg only, missed it: the chord folded back to 179.5 deg against the
    winch's 2 kN stall with the cable at 0.79 m of its 2.17 m.)"""
    mech = Mechanism(RingSpec(units=1, ring_units=20, deployed_angle=math.radians(40.0)))
    dep = build_deployment(mech)
    res = run_deployment(dep, progress=False, kinematics=False)
    S, t = res.series, res.series["time"]
    hold = (t > res.events["hold"] + 0.5) & (t <= res.events["hold_end"])
    assert "lockup" in res.events and hold.sum() > 40
    assert np.abs(S["fold"][hold]).max() < dep.config.latch.engage_angle
    assert S["cable_length"][hold].min() > 0.99 * dep.plan.deployed_length


def test_latch_check_skipped_only_far_from_straight(run):
    """The supervisor reads the folds only once the shortest cable is shorter than the geometry's length at the watch
    fold (30 deg; the latches engage at 0.05 deg). The simulated folds at that cable length agree with the closed-loop
    geometry's (measured 30.07 deg just before it, 29.93 deg after, one unit): the skipped part never had a chord near
    straight, and the check ran for the whole approach to lock-up."""
    dep, res = run
    S, t = res.series, res.series["time"]
    deploy = t < res.events["lockup"]
    skipped = deploy & (S["cable_length"].min(axis=1) > dep.plan.watch_length)
    checked = deploy & ~skipped
    fold = np.abs(S["fold"]).max(axis=1)
    watch = dep.config.latch.watch_angle
    assert skipped.any() and checked.sum() > 100
    assert fold[skipped].min() > 0.99 * watch and fold[checked].max() < 1.01 * watch


def test_stow_half_of_the_cycle(run):
    """Stowed length reached after the release, and no snatch when the latches let go: the re-tension brings the
    cable to the spring-equilibrium tension at lock first, so the peak after the release stays within 10 % of it
    (measured 2 %; the reel-in overshoots the target by up to one step of tension rise, 2.2 N, i.e. 9 %)."""
    dep, res = run
    S = res.series
    assert res.events["lockup"] < res.events["release"] < res.events["stowed"]
    end = np.mean(S["cable_length"][-1])
    assert end == pytest.approx(dep.plan.stowed_length, abs=2e-3)
    assert np.degrees(np.abs(S["fold"][-1])).min() > 10.0  # the chords are folded again
    assert res.summary["release_peak_tension_N"] < 1.10 * dep.plan.lock_tension
    assert res.summary["release_peak_tension_N"] > 0.9 * dep.plan.lock_tension  # re-tensioned before the release


def test_post_speed_cap_holds(run):
    """No post moves faster than max_post_speed while the ring moves (the cap binds: measured 0.247 of 0.25 m/s)."""
    dep, res = run
    vmax = dep.config.sequence.max_post_speed
    assert res.summary["peak_post_speed_m_s"] < 1.02 * vmax
    assert res.summary["peak_post_speed_m_s"] > 0.9 * vmax


def test_quasi_static_tension_matches_virtual_work(unit, run):
    """Simulated tension mid-deployment against the spring torques mapped through the closed-loop geometry."""
    from tsdtm_drake.optimize.trajectory.reduced import reduced_model

    dep, res = run
    S, t = res.series, res.series["time"]
    # what the quasi-static balance leaves out is the motion's own terms along the fold s (the reduced model's m, m', c):
    # |T - T_eq| <= (|m s''| + |m'| s'^2 / 2 + |c s'|) / (N |dl/ds|), s', s'' from the logged fold (deploying half only: the
    # stow half passes the same cable lengths). Allowance 0.9 % / 2.4 %, measured +0.44 % / +0.34 %
    red = reduced_model(unit)
    s_fold = red.fold_stowed - np.abs(S["fold"]).max(axis=1)
    sd = np.gradient(s_fold, t)
    sdd = np.gradient(sd, t)
    for frac in (0.3, 0.6):
        k = np.argmin(np.where(t < res.events["lockup"], np.abs(S["cable_length"][:, 0] - (dep.plan.stowed_length - frac * dep.plan.stroke)), np.inf))
        assert t[k] > 8.0
        th = _scissor_angle(dep, S["q"][k])
        s = (th - unit.unit.stowed_theta) / (unit.unit.deployed_theta - unit.unit.stowed_theta)
        x = float(s_fold[k])
        terms = abs(float(red.m(x)) * sdd[k]) + 0.5 * abs(float(red.dm(x))) * sd[k] ** 2 + abs(float(red.c(x)) * sd[k])
        allow = terms / (red.cables * abs(float(red.dell(x))))
        assert abs(S["tension"][k, 0] - equilibrium_tension(unit, dep.config, s)) <= allow


def test_equilibrium_tension_against_finite_differences(unit, config):
    """The exact-tangent virtual work against a central difference of spring energy over cable length."""
    from tsdtm_drake.deployment.diagram import unit_cable_length, unit_hinges
    from tsdtm_drake.multibody.hinges import fold_angles_from_geometry

    unit0 = [h for h in unit_hinges(unit) if h.unit == 0]
    k, free = config.springs.stiffness, config.springs.free_angle

    def energy_and_length(theta):
        cfg = unit.unit.solve(theta)
        folds = fold_angles_from_geometry(unit, unit.poses(cfg), unit0)
        return float(np.sum(0.5 * k * (free - folds) ** 2)), unit_cable_length(unit, cfg)

    for s in (0.0, 0.5, 0.95):
        th, h = unit.unit.theta_at(s), 1e-6
        (ep, lp), (em, lm) = energy_and_length(th + h), energy_and_length(th - h)
        assert equilibrium_tension(unit, config, s) == pytest.approx(-(ep - em) / (lp - lm), rel=1e-6)


def _scissor_angle(dep, q) -> float:
    plant = dep.rp.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    a, b = (plant.EvalBodyPoseInWorld(ctx, dep.rp.body(f"u00_{k}")).rotation().matrix()[:, 0] for k in ("L1", "L2"))
    return math.acos(float(np.clip(a @ b, -1, 1)))


def test_kinematic_cross_check(run, unit):
    """Velocities and accelerations from the plant against the exact tangent and curvature of the closed loop.

    What differs is the plant's time stepping, so the disagreement vanishes with the step. SAP's update
    q_n+1 = q_n + h N(q_n) v_n+1 makes the logged velocity the secant over the step: at the step's midpoint, where the
    check reads each sample (kinematics.step_midpoints), it is the motion's rate to O(h^2) (the midpoint rule), so at
    half the step (deployment only, the same check) the velocity agreement's observed order rounds to 2 (measured
    0.0709 % -> 0.0181 %, order 1.97; read at the step's end, as the old check did, it is the secant's O(h) lag behind
    the tangent there: 0.700 % -> 0.334 %, order 1.07). An order near 2 also says the h -> 0 limit is ~0 (a model
    difference would leave a floor: order -> 0). The logged vdot is first order at the midpoint; it converges at
    least as fast (measured 0.333 % -> 0.080 %)."""
    dep, res = run
    assert len(res.kinematics.time) > 200
    h = dep.rp.plant.time_step()
    fine = build_deployment(unit, time_step=h / 2)
    half = run_deployment(fine, progress=False, kinematics=False)
    kinematic_check(fine, half, stride=4)
    for key in ("kinematic_velocity_agreement", "kinematic_acceleration_agreement"):
        order = math.log(res.summary[key] / half.summary[key]) / math.log(2.0)
        assert round(order) == 2 if key == "kinematic_velocity_agreement" else round(order) >= 1, (key, order)


def test_outputs_only_write(run, tmp_path):
    """write_outputs adds nothing to the result; the file holds the run's summary plus the quoted paper values."""
    dep, res = run
    before = dict(res.summary)
    files = write_outputs(dep, res, tmp_path, recording=False)
    assert res.summary == before
    summary = json.loads(files["summary"].read_text())
    for key in ("simulated_time_s", "wall_time_s", "steps", "kinematic_velocity_agreement", "lockup_shock_N"):
        assert summary[key] == pytest.approx(before[key])
    assert summary["steps"] == round(summary["simulated_time_s"] / dep.rp.plant.time_step())  # one per plant step
    assert summary["simulated_time_s"] == pytest.approx(res.events["stowed"])
    assert files["timeseries"].stat().st_size > 0 and files["history_png"].stat().st_size > 0
    assert files["kinematics"].stat().st_size > 0


def test_rope_actuator_autodiff_matches_finite_differences(unit):
    """The actuator converts to AutoDiffXd; d(tension)/dq from AutoDiff equals central differences."""
    from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff

    from tsdtm_drake.deployment.rope import CableParams, CableRoute, RopeActuator, WinchParams
    from tsdtm_drake.multibody.plant import load_plant

    rp = load_plant(unit, "bushing")
    route = CableRoute(tuple((int(rp.body(f"u00_{k}").index()), tuple(np.r_[unit.unit.local_nodes[k][n], 0.0]))
                             for k, n in (("L3", "E"), ("L1", "O"), ("L5", "F"))), 15.0)
    rope = RopeActuator([route], CableParams(1.77e5, 0.0), WinchParams(0.05, 0.05, 100.0, 4.0, 500.0), [20.0], 0.0)
    rope_ad = rope.ToAutoDiffXd()
    plant_ad = rp.plant.ToAutoDiffXd()
    q0 = rp.q_from_geometry(0.3)
    ctx_ad = plant_ad.CreateDefaultContext()
    q_ad = InitializeAutoDiff(q0).flatten()
    plant_ad.SetPositions(ctx_ad, q_ad)
    rctx = rope_ad.CreateDefaultContext()
    rope_ad.GetInputPort("body_poses").FixValue(rctx, plant_ad.get_body_poses_output_port().Eval(ctx_ad))
    rope_ad.GetInputPort("body_spatial_velocities").FixValue(rctx, plant_ad.get_body_spatial_velocities_output_port().Eval(ctx_ad))
    rope_ad.GetInputPort("speed_command").FixValue(rctx, [AutoDiffXd(0.0)])
    T = rope_ad.GetOutputPort("tension").Eval(rctx)[0]
    grad = T.derivatives()

    ctx = rp.plant.CreateDefaultContext()
    rctx_d = rope.CreateDefaultContext()
    rope.GetInputPort("speed_command").FixValue(rctx_d, [0.0])

    def tension(q):
        rp.plant.SetPositions(ctx, q)
        rope.GetInputPort("body_poses").FixValue(rctx_d, rp.plant.get_body_poses_output_port().Eval(ctx))
        rope.GetInputPort("body_spatial_velocities").FixValue(rctx_d, rp.plant.get_body_spatial_velocities_output_port().Eval(ctx))
        return rope.GetOutputPort("tension").Eval(rctx_d)[0]

    assert T.value() == pytest.approx(tension(q0), rel=1e-12) and T.value() > 0
    h = 1e-6
    fd = np.array([(tension(q0 + h * e) - tension(q0 - h * e)) / (2 * h) for e in np.eye(len(q0))])
    assert np.max(np.abs(fd)) > 1.0  # the tension depends on the configuration
    assert np.max(np.abs(grad - fd)) < 1e-4 * max(1.0, np.max(np.abs(fd)))


def test_docs_deployment_table_one_unit_column_is_this_run(run):
    """docs/deployment.md's Results table, one-unit column: each number as printed equals this code's full cycle (the same run
    the CLI and the report make), to the digits printed."""
    from pathlib import Path

    dep, res = run
    s = res.summary
    ours = {"intermediate (s)": s["intermediate_time_s"], "lock-up (s)": s["deploy_time_s"], "full cycle (s)": s["cycle_time_s"],
            "peak cable tension, deploying (N)": s["peak_tension_deploy_N"], "peak cable tension, whole cycle (N)": s["peak_tension_N"],
            "peak joint reaction (N)": s["peak_joint_force_N"], "lock-up shock (N)": s["lockup_shock_N"], "soft-start ramp (s)": s["start_ramp_s"]}
    md = (Path(__file__).resolve().parent.parent / "docs" / "deployment.md").read_text().splitlines()
    i = next(k for k, line in enumerate(md) if line.startswith("| | paper (Table 3, SolidWorks) | one unit |"))
    rows = {}
    for line in md[i + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells[2]
    for name, value in ours.items():
        printed = rows[name]
        digits = len(printed.split(".")[1]) if "." in printed else 0
        assert float(printed) == pytest.approx(value, abs=0.51 * 10**-digits), (name, printed, value)


def test_motor_torque_output_is_the_torque_the_drum_felt(unit):
    """Discrete rope: the motor_torque port reports the torque of the last update, so the drum's momentum balance
    over each step, m (w1 - w0) / h = tau / r - sum T, holds with the logged torque even while the command changes
    between steps (re-evaluating the speed loop on the newer command breaks it by K/r per unit of command change)."""
    from pydrake.systems.analysis import Simulator

    from tsdtm_drake.deployment.rope import CableParams, CableRoute, RopeActuator, WinchParams
    from tsdtm_drake.multibody.plant import load_plant

    rp = load_plant(unit, "bushing")
    route = CableRoute(tuple((int(rp.body(f"u00_{k}").index()), tuple(np.r_[unit.unit.local_nodes[k][n], 0.0]))
                             for k, n in (("L3", "E"), ("L1", "O"), ("L5", "F"))), 15.0)
    winch = WinchParams(reel_radius=0.05, inertia=0.05, torque_limit=100.0, speed_limit=4.0, speed_gain=500.0)
    h = 0.01
    ctx = rp.plant.CreateDefaultContext()
    rp.plant.SetPositions(ctx, rp.q_from_geometry(0.3))
    probe = RopeActuator([route], CableParams(1.77e5, 0.0), winch, [1e3], h)
    pctx = probe.CreateDefaultContext()
    probe.GetInputPort("body_poses").FixValue(pctx, rp.plant.get_body_poses_output_port().Eval(ctx))
    probe.GetInputPort("body_spatial_velocities").FixValue(pctx, rp.plant.get_body_spatial_velocities_output_port().Eval(ctx))
    path = probe.GetOutputPort("cable_length").Eval(pctx)[0] + route.routing_length
    rope = RopeActuator([route], CableParams(1.77e5, 0.0), winch, [path - 1e-3], h)  # 1 mm of stretch: ~9 N
    sim = Simulator(rope)
    rctx = sim.get_mutable_context()
    rope.GetInputPort("body_poses").FixValue(rctx, rp.plant.get_body_poses_output_port().Eval(ctx))
    rope.GetInputPort("body_spatial_velocities").FixValue(rctx, rp.plant.get_body_spatial_velocities_output_port().Eval(ctx))
    m, r = winch.inertia / winch.reel_radius**2, winch.reel_radius
    worst, moved = 0.0, 0.0
    for k in range(12):
        cmd = 0.002 * k  # a ramp: the command moves 2 mm/s between steps
        rope.GetInputPort("speed_command").FixValue(rctx, [cmd])
        w0, total = rope.rope_state(rctx).drum_speed, float(np.sum(rope.GetOutputPort("tension").Eval(rctx)))
        sim.AdvanceTo((k + 1) * h)
        rope.GetInputPort("speed_command").FixValue(rctx, [cmd + 0.002])  # the next step's command, not yet acted on
        w1 = rope.rope_state(rctx).drum_speed
        tau = rope.GetOutputPort("motor_torque").Eval(rctx)[0]
        worst = max(worst, abs(m * (w1 - w0) / h - (tau / r - total)))
        moved = max(moved, abs(tau))
    assert moved > 0.3  # the cables (~9 N on the 50 mm drum) and the ramp do load the motor
    assert worst < 1e-9 * max(1.0, moved / r)


def _one_step_tensions(unit, config, force_model: str, h: float = 0.04, s: float = 0.9, v: float = 0.05):
    """The tension the rope applies over one plant step and the tension at the step's end (EA/U e1 + c de/dt from
    the plant's new pose and the drum's new position), from the closed-loop pose at s with the cable at its
    equilibrium stretch, the structure at rest and the drum reeling in at v."""
    from dataclasses import replace

    from pydrake.systems.analysis import Simulator

    cfg = replace(config, cable=replace(config.cable, force_model=force_model))
    builder = DiagramBuilder()
    parts = add_deployment(builder, unit, cfg, time_step=h)
    builder.Connect(builder.AddSystem(ConstantVectorSource([v])).get_output_port(), parts.winch_command)
    sim = Simulator(builder.Build())
    root = sim.get_mutable_context()
    plant, pctx = parts.plant, parts.plant.GetMyMutableContextFromRoot(root)
    for cid in parts.latches:
        plant.SetConstraintActiveStatus(pctx, cid, False)
    plant.SetPositions(pctx, parts.rp.q_from_geometry(s))
    sub, rope = parts.system.GetMyContextFromRoot(root), parts.rope
    rctx = rope.GetMyMutableContextFromRoot(root)
    EA, routing, u0 = cfg.cable.axial_stiffness, cfg.cable.routing_length, rope.initial_free_length[0]
    l0 = parts.port("cable_length").Eval(sub)[0]
    free = (l0 + routing) / (1 + equilibrium_tension(unit, cfg, s) / EA)
    x = rctx.get_discrete_state(0).get_value().copy()
    x[0], x[1] = u0 - free, v
    rctx.SetDiscreteState(0, x)
    applied = parts.port("tension").Eval(sub)[0]
    e0 = l0 + routing - free
    sim.AdvanceTo(h)
    free1 = u0 - rope.rope_state(rctx).drum_position
    e1 = parts.port("cable_length").Eval(sub)[0] + routing - free1
    m_ref = cfg.winch.inertia / cfg.winch.reel_radius**2
    c = 2 * cfg.cable.damping_ratio * math.sqrt(EA / free1 * m_ref)
    return applied, EA / free1 * e1 + c * (e1 - e0) / h


def test_implicit_cable_applies_the_end_of_step_tension(unit, config):
    """At a 40 ms step (omega h ~ 7 near lock-up) the implicit rope's tension is the one the plant's step ends with
    (measured 0.17 %); the explicit rope's start-of-step tension misses it by 19 % even at 10 ms (the drum reels
    0.5 mm in the step and the structure yields only part of it) and is refused above 12 ms."""
    applied, end = _one_step_tensions(unit, config, "implicit")
    # Acceptance bound, not derived: the response table's linearisation over the step is the candidate source of the
    # 0.17 %; the explicit rope's 19 % miss below is what the check separates it from.
    assert applied == pytest.approx(end, rel=0.01)
    applied, end = _one_step_tensions(unit, config, "explicit", h=0.01)  # the largest step it is allowed (< 12 ms)
    assert abs(applied - end) > 0.1 * end


def test_implicit_cable_at_a_large_step_keeps_the_deployment_times(unit, config, run):
    """Deployed by the implicit rope at 40 ms (the explicit one does not lock beyond ~15 ms), the lock-up and
    intermediate times are the 10 ms run's within 0.5 % (measured +0.06 % / +0.1 %) and the deploying peak tension
    within its rate at lock-up over the lock-up shift and a step (measured +0.04 %); logging on whole steps, the
    simulator takes no steps between the plant's."""
    from dataclasses import replace

    cfg = replace(config, cable=replace(config.cable, force_model="implicit"))
    big_step = 0.04
    big = run_deployment(build_deployment(unit, cfg, time_step=big_step), progress=False, kinematics=False).summary
    ref = run[1].summary
    # Acceptance bound, not derived: lock-up shifts by exactly one 40 ms step (61.88 / 61.90 / 61.92 s at 10 / 20 /
    # 40 ms) but the intermediate time shows an observed order of 0.3 (33.0295 / 33.0448 / 33.0637 s), so no step
    # error model covers both; 0.5 % is the agreement the implicit cable is accepted on.
    assert big["deploy_time_s"] == pytest.approx(ref["deploy_time_s"], rel=0.005)
    assert big["intermediate_time_s"] == pytest.approx(ref["intermediate_time_s"], rel=0.005)
    # The deploying peak is the tension at lock-up, still rising: the runs read it at their lock-ups, which lie
    # |d deploy_time| apart, each on its own step grid (one 40 ms step more), so they differ by at most the tension's
    # largest rate over the last second before lock-up times that: 0.9 N/s x 80 ms = 0.07 N (0.28 %). Measured 0.011 N.
    S = run[1].series
    tl, T = S["load_time"], np.asarray(S["tension_load"]).reshape(len(S["load_time"]), -1).max(axis=1)
    near = (tl > run[1].events["lockup"] - 1.0) & (tl <= run[1].events["lockup"])
    rate = float(np.max(np.abs(np.diff(T[near]) / np.diff(tl[near]))))
    shift = abs(big["deploy_time_s"] - ref["deploy_time_s"]) + big_step
    assert abs(big["peak_tension_deploy_N"] - ref["peak_tension_deploy_N"]) <= rate * shift
    assert big["simulator_steps"] <= big["steps"] + 1


def test_deployment_modules_import_each_other_without_a_circle():
    """Every import inside tsdtm_drake/deployment (also those inside functions) points one way: run builds on metrics,
    both on the shared types of result.py (metrics once imported run back, for those types)."""
    import ast
    from pathlib import Path

    pkg = Path(__file__).resolve().parent.parent / "tsdtm_drake" / "deployment"
    graph = {}
    for path in pkg.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tsdtm_drake.deployment."):
                deps.add(node.module.split(".")[2])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[2] for a in node.names if a.name.startswith("tsdtm_drake.deployment.")}
        graph[path.stem] = deps - {path.stem}
    assert "metrics" in graph["run"] and "result" in graph["metrics"]

    def reaches(a, b, seen=()):
        return any(d == b or (d not in seen and reaches(d, b, (*seen, d))) for d in graph.get(a, ()))

    circles = sorted(m for m in graph if reaches(m, m))
    assert circles == [], f"import circles through {circles}"


def _plant_scissor_angle(rp, q) -> float:
    """The unit-0 scissor angle L1-L2 of plant positions q (as unit_kinematics measures it, unsigned)."""
    ctx = rp.plant.CreateDefaultContext()
    rp.plant.SetPositions(ctx, q)
    a, b = (rp.plant.EvalBodyPoseInWorld(ctx, rp.body(f"u00_{k}")).rotation().matrix()[:, 0] for k in ("L1", "L2"))
    return math.acos(float(np.clip(a @ b, -1, 1)))


def test_kinematics_past_the_dead_centre_is_off_path_not_a_failed_solve(unit_mech, unit_plant):
    """A simulated state whose scissor angle is past the dead centre (closures yielded: one unit of the 24-unit ring at
    40 deg and 10 m at the 10 ms step reaches 105 deg against 100) has no closed-loop counterpart: it is counted off the
    path with NaN geometry, and the on-path samples still agree with the exact tangent (the closure solve's 1e-11 m)."""
    from tsdtm_drake.deployment.kinematics import unit_kinematics

    rp, unit = unit_plant, unit_mech.unit
    theta_dot = 0.02  # rad/s
    states = []
    for s in (0.4, 0.7):
        cfg = unit.config(s)
        v = rp.v_from_geometry(unit_mech.body_velocities(cfg)) * theta_dot
        states.append(np.concatenate([rp.q_from_geometry(cfg), v]))
    # deployed, with the scissor opened 1e-6 rad further at the pivot joint of L1 (whichever sign opens it)
    q1 = rp.q_from_geometry(1.0)
    i = rp.plant.GetJointByName("j_u00_L1", rp.model_instance).position_start()
    past = max((q1 + d * np.eye(len(q1))[i] for d in (1e-6, -1e-6)), key=lambda q: _plant_scissor_angle(rp, q))
    assert _plant_scissor_angle(rp, past) > unit.deployed_theta + 5e-7
    states.append(np.concatenate([past, np.zeros(rp.plant.num_velocities())]))
    k = unit_kinematics(rp, np.array([10.0, 11.0, 12.0]), np.array(states))  # the old code: SolveError at theta = 80.0001 deg
    assert list(k.off_path) == [False, False, True]
    assert np.isnan(k.v_geo[2]).all() and np.isnan(k.w_geo[2]).all() and not np.isnan(k.v_geo[:2]).any()
    assert k.velocity_agreement() < 1e-7  # two exact velocity maps on the closed loop; measured 6.2e-13


def _logged_state(rp, q_mid, v_mid, h: float) -> np.ndarray:
    """The state [q_n+1, v_n+1] a SAP step of `h` logs when its midpoint state is (q_mid, v_mid): q_n+1 - q_n = h q_dot,
    q_dot = N(q_mid) v_mid, q_n+1 = q_mid + h q_dot / 2, and v_n+1 from q_dot = N(q_n) v_n+1."""
    plant = rp.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q_mid)
    qdot = plant.MapVelocityToQDot(ctx, v_mid)
    plant.SetPositions(ctx, q_mid - 0.5 * h * qdot)
    return np.concatenate([q_mid + 0.5 * h * qdot, plant.MapQDotToVelocity(ctx, qdot)])


def test_kinematic_window_uses_the_checked_units_own_fold():
    """The dead-centre window is the checked unit's: samples where unit 0 is near straight are left out even while
    another unit is still folded (the old rule, the largest fold over all units, kept them)."""
    from tsdtm_drake.deployment.result import DeploymentResult

    mech = Mechanism(RingSpec(units=3))
    dep = build_deployment(mech)
    rp, cfg = dep.rp, dep.config
    t0 = cfg.sequence.ramp + cfg.analysis.kinematics_delay
    times = t0 + np.arange(1.0, 7.0)
    fracs = np.linspace(0.3, 0.8, len(times))
    states = []
    for s in fracs:  # the discrete plant's logged states whose steps have their midpoints on the closed loop
        c = mech.unit.config(s)
        states.append(_logged_state(rp, rp.q_from_geometry(c), rp.v_from_geometry(mech.body_velocities(c)) * 0.02,
                                    rp.plant.time_step()))
    units = np.array([h.unit for h in dep.parts.hinges])
    fold = np.full((len(times), len(units)), 2 * cfg.analysis.kinematics_fold_acc)
    near = np.array([False, True, False, True, False, False])  # unit 0 within the dead-centre band, the others folded
    fold[np.ix_(near, units == 0)] = 0.5 * cfg.analysis.kinematics_fold
    vdot = np.full((len(times), rp.plant.num_velocities()), 1e-3)  # any: the accelerations are not what is checked here
    series = {"time": times, "state": np.array(states), "vdot": vdot, "fold": fold}
    res = DeploymentResult({}, series, {"lockup": times[-1] + 1.0})
    kinematic_check(dep, res)
    assert np.array_equal(res.kinematics.time, times[~near] - 0.5 * rp.plant.time_step())  # read at the steps' midpoints
    assert res.summary["kinematic_samples_off_path"] == 0
    assert res.summary["kinematic_velocity_agreement"] < 1e-7  # geometry states: exact agreement (measured 7e-13)


def test_deploy_computes_the_reel_profile_sizing_and_step_once(monkeypatch, tmp_path):
    """`tsdtm deploy` sizes the design (sizing.for_design), chooses its plant step (step.choose_step) and computes the
    reel's speed profile once each: the run-size check's are the build's (the old command sized and chose the step in
    the check and again in build_deployment). The command is stopped where the simulation would start."""
    from tsdtm_drake.cli.deploy import cmd_deploy
    from tsdtm_drake.cli.parser import build_parser
    from tsdtm_drake.deployment import diagram, run, sizing, step
    from tsdtm_drake.deployment import profile as reel

    calls: dict[str, int] = {}
    built = []

    def counted(name, inner):
        def f(*a, **k):
            calls[name] = calls.get(name, 0) + 1
            return inner(*a, **k)
        return f

    for name, modules in (("speed_profile", (reel, diagram, run)), ("for_design", (sizing, run)), ("choose_step", (step, run))):
        wrapped = counted(name, getattr(modules[0], name))
        for module in modules:
            monkeypatch.setattr(module, name, wrapped)

    class Stop(Exception):
        pass

    def stop(dep, **_):
        built.append(dep)
        raise Stop

    monkeypatch.setattr(run, "run_deployment", stop)
    args = build_parser().parse_args(["deploy", "--units", "1", "--no-recording", "-o", str(tmp_path / "out")])
    with pytest.raises(Stop):
        cmd_deploy(args)
    assert calls == {"speed_profile": 1, "for_design": 1, "choose_step": 1}
    dep = built[0]
    assert dep.parts.plant.time_step() == step.choose_step(dep.mech, dep.config, True).time_step
    assert dep.config == sizing.for_design(dep.mech, DeploymentConfig.load())  # the sized config, as build_deployment sizes it
