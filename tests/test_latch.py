"""The compliant chord-hinge latch (deployment.json latch.model = "compliant"): its ring-down against the plant's inertia
along the hinge, its energy balance, and the lock-up loads' convergence with the plant step (docs/deployment.md, 'The
latch'). One unit throughout."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import add_deployment
from tsdtm_drake.deployment.latch import (
    LatchLoads,
    closure_jacobian,
    fold_jacobian,
    hinge_inertia,
    latch_frequency,
    resolving_step,
)
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

RESOLVE = 0.02  # omega h of the ring-down run: SAP's step is first order, its frequency error ~ (omega h)^2 / 3 = 1.3e-4
# omega h of the energy run: SAP's step (backward Euler) damps with a numerical damping ratio ~ omega h / 2, against the
# latch's 0.05; at 0.005 that is 5 % of the latch's dissipation, ~1 % of the energy exchanged (measured 1.3 %; 4.7 % at 0.02)
RESOLVE_ENERGY = 0.005


@pytest.fixture(scope="module")
def mech():
    return Mechanism(RingSpec(units=1))


def _ring_down(mech, duration_periods: float, rate: float, resolve: float | None = None, step: float | None = None,
               closure: str = "ball"):
    """The latched unit at lock-up (chords straight, cable slack, the hinge springs' 27.5 N m loading the latches),
    released with both folds moving at `rate` rad/s, logged every step at a step that resolves the latch (omega h =
    resolve) or at `step`; the loops closed by SAP balls or compliant pins (`closure`)."""
    cfg = DeploymentConfig.load().with_latch("compliant").with_closure(closure)
    b = DiagramBuilder()
    probe = add_deployment(DiagramBuilder(), mech, cfg)  # for the latch frequency from the plant
    omega = float(latch_frequency(cfg.latch.rotational_stiffness, probe.rp, list(probe.hinges)).max())
    h = resolving_step(omega, resolve) if step is None else step
    parts = add_deployment(b, mech, cfg, time_step=h)
    loads = b.AddSystem(LatchLoads(list(parts.hinges), parts.body_index, list(parts.latch_springs), cfg.latch.rotational_stiffness,
                                   parts.latch_damping))
    b.Connect(parts.port("body_poses"), loads.GetInputPort("body_poses"))
    b.Connect(parts.port("body_spatial_velocities"), loads.GetInputPort("body_spatial_velocities"))
    logs = {}
    for name, port in (("state", parts.port("state")), ("force", loads.GetOutputPort("latch_force")), ("rate", loads.GetOutputPort("fold_rate"))):
        logs[name] = b.AddSystem(VectorLogSink(port.size(), h))
        b.Connect(port, logs[name].get_input_port())
    sim = Simulator(b.Build())
    root = sim.get_mutable_context()
    parts.winch_command.FixValue(parts.system.GetMyMutableContextFromRoot(root), [0.0])  # the cable is slack at deployed
    parts.set_stowed(root)
    plant, rp = parts.plant, parts.rp
    pctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(pctx, rp.q_from_geometry(1.0))
    N = scipy.linalg.null_space(closure_jacobian(rp, pctx), rcond=1e-9)
    a = np.linalg.lstsq(fold_jacobian(rp, list(parts.hinges), pctx) @ N, np.full(len(parts.hinges), rate), rcond=None)[0]
    plant.SetVelocities(pctx, N @ a)
    for ids in parts.latches:
        for cid in ids:
            plant.SetConstraintActiveStatus(pctx, cid, True)
    sim.AdvanceTo(duration_periods * 2 * math.pi / omega)
    out = {k: (v.FindLog(root).sample_times(), v.FindLog(root).data().T) for k, v in logs.items()}
    return parts, cfg, omega, h, out


def test_ring_down_frequency_matches_plant_inertia(mech):
    """The latched hinge rings down at sqrt(k / I_eff) sqrt(1 - zeta^2), I_eff = 1 / (J M_N^-1 J^T) from the plant along the hinge at
    lock-up: the fold rate's zero crossings over the first four periods (5 % is the issue's bound; measured 0.3 %)."""
    parts, cfg, omega, h, logs = _ring_down(mech, 4.0, 0.047, RESOLVE)
    inertia = hinge_inertia(parts.rp, list(parts.hinges))
    expect = math.sqrt(cfg.latch.rotational_stiffness / inertia[0]) * math.sqrt(1 - cfg.latch.damping_ratio**2)
    t, rate = logs["rate"]
    r = rate[:, 0]
    k = np.nonzero(np.sign(r[1:]) != np.sign(r[:-1]))[0]
    tz = t[k] - r[k] * (t[k + 1] - t[k]) / (r[k + 1] - r[k])  # linear interpolation of each crossing
    assert len(tz) >= 6
    measured = math.pi / float(np.mean(np.diff(tz)))
    assert measured == pytest.approx(expect, rel=0.05)


def _energies(parts, cfg, logs):
    """Per logged step: kinetic, hinge-spring and latch elastic energy (J), and the latch and hinge dampers' power (W)."""
    plant = parts.plant
    ctx = plant.CreateDefaultContext()
    springs = list(parts.latch_springs)
    k = [0.5 * cfg.latch.rotational_stiffness / s.lever**2 for s in springs]  # each constraint of a pair
    c = [0.5 * float(cd) / s.lever**2 for s, cd in zip(springs, parts.latch_damping, strict=True)]
    t, X = logs["state"]
    ke, es, el, power = [], [], [], []
    for n, x in enumerate(X):
        plant.SetPositionsAndVelocities(ctx, x)
        poses = plant.get_body_poses_output_port().Eval(ctx)
        vels = plant.get_body_spatial_velocities_output_port().Eval(ctx)
        ke.append(plant.CalcKineticEnergy(ctx))
        es.append(float(parts.spring_energy(parts.gauge(poses))))
        elastic = dissipation = 0.0
        for s, ks, cs in zip(springs, k, c, strict=True):
            Xa, Xb = poses[s.body_a], poses[s.body_b]
            for p, q in zip(s.p_AP, s.p_BQ, strict=True):
                dv = Xb.multiply(q) - Xa.multiply(p)
                v_rel = (vels[s.body_b].Shift(Xb.rotation().multiply(q)).translational()
                         - vels[s.body_a].Shift(Xa.rotation().multiply(p)).translational())
                d = float(np.linalg.norm(dv))
                elastic += 0.5 * ks * (d - s.distance) ** 2
                dissipation += cs * (float(dv @ v_rel) / d) ** 2
        el.append(elastic)
        power.append(dissipation + cfg.springs.damping * float(np.sum(logs["rate"][1][n] ** 2)))
    return t, np.array(ke), np.array(es), np.array(el), np.array(power)


def test_lockup_energy_is_dissipated_or_left(mech):
    """Released at the engagement speed of a one-unit deployment (0.047 rad/s, `engage_speed_rad_s`), the latched unit's
    energy at the start equals what the latch and hinge dampers dissipated plus what is left (kinetic, hinge springs, latch
    elastic) over six periods, within 2 % of the energy exchanged through the latch (measured 1.3 % at RESOLVE_ENERGY).
    The energy is mostly the hinge springs' work into the latch's static deflection (0.07 J against 0.0016 J kinetic)."""
    parts, cfg, omega, h, logs = _ring_down(mech, 6.0, -0.047, RESOLVE_ENERGY)
    t, ke, es, el, power = _energies(parts, cfg, logs)
    dissipated = np.concatenate([[0.0], np.cumsum(h * power[1:])])  # each step's damper power at its end state (implicit)
    total = ke + es + el + dissipated
    exchanged = float(np.max(ke + el))  # the energy that went through the latch
    assert dissipated[-1] > 0.2 * exchanged  # the dampers took a share (zeta = 0.05 over six periods; measured 29 %)
    assert float(np.max(np.abs(total - total[0]))) < 0.02 * exchanged


def _deploy(mech, latch: str, step: float | None = None):
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    return run_deployment(build_deployment(mech, DeploymentConfig.load().with_latch(latch), time_step=step), progress=False,
                          kinematics=False)


@pytest.fixture(scope="module")
def compliant_run(mech):
    return _deploy(mech, "compliant")


def test_summary_reports_latch_step_cable_and_cpu(mech, compliant_run):
    """The new summary keys, and the engagement speed against the closed-loop geometry: the fold rate per metre of cable at
    the dead centre (exact tangent) times the reel speed at lock (measured 0.047 rad/s, 0.23 % apart at the 10 ms step:
    the fold's rate is read at the step the latch engaged, up to one step of closing before straight)."""
    from tsdtm_drake.deployment.loop import closed_loop, springs_along_cable

    s = compliant_run.summary
    cfg = DeploymentConfig.load()
    assert s["time_step_s"] == cfg.time_step and s["cable_force"] == cfg.cable.force_model and s["latch_model"] == "compliant"
    assert 0 < s["cpu_time_s"] < 10 * s["wall_time_s"]
    dfold = springs_along_cable(mech, cfg, *closed_loop(mech, 1.0))[1]
    assert s["engage_speed_rad_s"] == pytest.approx(float(np.max(np.abs(dfold))) * cfg.sequence.speed, rel=0.01)
    # the latch holds at least the hinge springs' torque at lock on its lever arm once the cable is slack
    assert s["peak_latch_load_N"] >= cfg.springs.torque_at_lock / cfg.latch.pawl_radius
    # at the 10 ms default SAP's near-rigid cap softens the latch: its held fold is 4.37 x torque / k_theta (1.001 at 5 ms)
    assert s["latch_hold_deflection_ratio"] > 2.0


def _windowed(step: float, window: bool = True) -> DeploymentConfig:
    cfg = DeploymentConfig.load().with_latch("compliant").with_window(window)
    return replace(cfg, cable=replace(cfg.cable, force_model="implicit"), time_step=step)


def test_fine_step_divides_the_coarse_step_and_resolves_the_lockup_modes(mech):
    """The window's fine step: a whole divisor of the coarse step, the largest with omega h <= window.omega_h for the
    fastest lock-up mode from the plant (latch 170 rad/s, cable on the structure 166 rad/s for one unit)."""
    from tsdtm_drake.deployment.window import fine_step, lockup_omega

    cfg = _windowed(0.04)
    parts = add_deployment(DiagramBuilder(), mech, cfg)
    omega = lockup_omega(parts)
    assert set(omega) == {"latch", "cable"} and 100 < min(omega.values())
    w = max(omega.values())
    for coarse in (0.01, 0.02, 0.04):
        h = fine_step(coarse, w, cfg.window.omega_h)
        n = round(coarse / h)
        assert coarse == pytest.approx(n * h, rel=1e-12)
        assert w * h <= cfg.window.omega_h * (1 + 1e-12) < w * coarse / (n - 1)


def test_the_window_resolves_compliant_closures_only_where_asked(mech):
    """With compliant pins the lock-up modes include the closures' stiffest (closure.closure_frequency, two orders above
    the latch's), so the fine step resolves it; with window.resolve_closures false (the load model's calibration plant)
    the fine step is the balls' plant's, from the latch and the cables only."""
    from tsdtm_drake.deployment.window import lockup_omega

    balls = lockup_omega(add_deployment(DiagramBuilder(), mech, _windowed(0.01)))
    cfg = _windowed(0.01).with_closure("compliant")
    resolved = lockup_omega(add_deployment(DiagramBuilder(), mech, cfg))
    assert set(resolved) == {"latch", "cable", "closure"}
    assert resolved["closure"] > 100 * max(balls.values())
    cfg = replace(cfg, window=replace(cfg.window, resolve_closures=False))
    left = lockup_omega(add_deployment(DiagramBuilder(), mech, cfg))
    assert set(left) == set(balls) == {"latch", "cable"}
    for key, w in balls.items():
        assert left[key] == pytest.approx(w, rel=1e-9), key


def test_handover_to_an_identical_diagram_changes_nothing(mech):
    """The window's handover (run._handover: state and parameters across, each plant's own constraint ids, closures
    projected on entry) between two Diagrams built with the same step gives the run without a handover: times to the
    step, loads within the projection's change of the state (the pins' SAP mismatch, ~1e-6 m at 10 ms, moves the joint
    reactions by that over the step squared; measured 4e-5 relative)."""
    from tsdtm_drake.deployment.run import _build, build_deployment, run_deployment

    cfg = _windowed(0.01, window=False)
    plain = run_deployment(build_deployment(mech, cfg), progress=False, kinematics=False).summary
    dep = build_deployment(mech, cfg)
    dep.fine = _build(mech, cfg, False, cfg.time_step, None, None, 0.0, False)
    switched = run_deployment(dep, progress=False, kinematics=False).summary
    assert switched["fine_step_s"] == cfg.time_step and plain["fine_step_s"] is None
    assert switched["deploy_time_s"] == pytest.approx(plain["deploy_time_s"], abs=1e-9)
    assert switched["steps"] == plain["steps"]
    for key in ("peak_tension_N", "peak_latch_load_N", "engage_speed_rad_s"):
        assert switched[key] == pytest.approx(plain[key], rel=1e-3), key


def test_compliant_pawl_engages_at_its_stop(mech):
    """The compliant pawl engages when its chord reaches straight (latch.compliant_engage_angle_deg = 0: the fold's sign
    change), so the pair of distance constraints switches on with the force of at most one fine step of travel past
    straight and its damper, (k_theta |rate| h + c_theta |rate|) / r (measured 59 / 57 N against that bound's 67 N; the
    rate changes by < 1 % within a step), not k_theta 0.05 deg / r = 733 N pulling the chord the last 0.05 deg (the weld's
    window, measured 683 / 684 N; the pawl only bears against over-centre travel). That force step made the lock-up shock
    grow as the window's fine step shrank."""
    from tsdtm_drake.deployment.run import build_deployment, simulate

    cfg = _windowed(0.01)
    assert cfg.latch.engage_window == 0.0 < cfg.latch.engage_angle
    dep = build_deployment(mech, cfg)
    sim = simulate(dep)
    h = dep.fine.parts.plant.time_step()
    t, force = sim.log("latch_force")
    _, rate = sim.log("fold_rate")
    k_theta, r = cfg.latch.rotational_stiffness, cfg.latch.pawl_radius
    damping = dep.parts.latch_damping
    for i, t_on in enumerate(sim.final.latch_times):
        k = int(np.argmin(np.abs(t - t_on)))
        assert abs(t[k] - t_on) < 1e-9 * t_on  # engaged on a logged step of the fine Diagram
        w = abs(float(rate[i, k]))
        assert abs(float(force[i, k])) <= (k_theta * w * h + damping[i] * w) / r, i
        assert abs(float(force[i, k])) < 0.1 * k_theta * cfg.latch.engage_angle / r


def test_latches_less_than_a_step_apart_engage_in_one_step():
    """The compliant pawls' group rule (supervisor.group_engagement): in a step where a pawl passes its stop (its fold
    changed sign), every open pawl that the next step would carry past its own stop at the last step's travel engages
    with it, so two hinges passing straight less than a step apart engage together whatever the grid's phase (the
    12-unit ring's u*_L3/L4 and u*_L5/L6, ~50 us apart: a 1.1 ms step split them into two sets). A pawl more than a
    step of travel short, one that never engages and a step with no pawl at its stop are left as they are."""
    from tsdtm_drake.deployment.supervisor import group_engagement

    travel = 1e-4  # rad per step (the ring's 0.046 rad/s over 2 ms)
    prev = (0.4 * travel, 1.2 * travel, 2.5 * travel, 3.0 * travel, 1.1 * travel)
    folds = tuple(p - travel for p in prev)  # the first passed its stop in this step; the second and fifth are within a step
    was = (False,) * 5
    now = (True, False, False, False, False)  # the stop rule: the sign change of the first
    engages = (True, True, True, True, False)
    grouped = group_engagement(was, now, folds, prev, engages)
    assert grouped == (True, True, False, False, False)
    for f, p, on in zip(folds, prev, grouped, strict=True):  # each engaged pawl within one step of travel of its stop
        assert not on or abs(f) <= abs(f - p) * (1 + 1e-12)
    assert group_engagement(was, was, folds, prev, engages) == was  # no pawl at its stop: nothing engages early
    assert group_engagement(now, now, folds, prev, engages) == now  # engaged before this step: the group was formed then


def test_logged_reactions_at_engagement_are_the_solve_the_step_uses(mech):
    """The joint reactions logged at each step where latches engage are those of the SAP solve that step uses, with the
    latches engaged: the every-step loggers publish from the run's monitor after the latch monitor (diagram.StepLogs),
    and the reactions evaluated there (after it, in a watch) agree to rounding (the same cached solve). A periodic publish
    fires before the monitor and logged the solve of the latch status before the engagement, which no step used: one
    unit's weld 1.7 N off at lock-up, the 12-unit ring's compliant latches at omega h = 0.2 74 N against 22.8 N taken."""
    from tsdtm_drake.deployment.run import build_deployment, simulate

    dep = build_deployment(mech, DeploymentConfig.load().with_latch("weld"))
    taken = {}

    def watch(d, sim, root):
        port, ctx, sup = d.parts.port("reaction_forces"), d.parts.system.GetMyContextFromRoot(root), d.supervisor
        sctx = sup.GetMyContextFromRoot(root)
        seen = [0]

        def check(context):
            n = sum(sup.decision(sctx).latched)
            if n != seen[0]:  # the latch monitor engaged latches after this step
                taken[context.get_time()] = np.array([f.translational() for f in port.Eval(ctx)]).ravel()
                seen[0] = n
            return None

        return check

    sim = simulate(dep, watch=watch)
    t, rows = sim.log("joint_force")
    assert taken
    for t_on, forces in taken.items():
        k = int(np.argmin(np.abs(t - t_on)))
        assert abs(t[k] - t_on) < 1e-9 * t_on
        assert rows[:, k] == pytest.approx(forces, rel=1e-9, abs=1e-9 * float(np.max(np.abs(forces))))


def test_lockup_loads_do_not_depend_on_the_coarse_step(mech):
    """With the lock-up window (a fine step around engagement from the plant's lock-up modes, the coarse step elsewhere)
    peak latch load, lock-up shock and peak joint reaction within 3 % (issue 20's bound) between the default 10 ms coarse
    step and a 4x finer 2.5 ms one; the times within the coarse step, the deploying tension and the engagement speed within
    0.1 %. Measured: shock 4.312 / 4.207 N (+2.5 %), latch 1114.37 / 1114.80 N (-0.04 %), joint 22.48 / 22.34 N (+0.6 %).
    The shock's spread over coarse steps is the engagement's phase within the fine step (up to one fine step of travel past
    straight, k_theta |rate| h = 1.1 N m at 1.1 ms): 40 ms reads 4.109 N (-3.3 % against 10 ms). Without the window the
    compliant latch's loads at 40 ms are 1.5e5 N (SAP's cap)."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    runs = [run_deployment(build_deployment(mech, _windowed(h)), progress=False, kinematics=False).summary for h in (0.01, 0.0025)]
    coarse, fine = runs
    assert coarse["fine_step_s"] < 0.0012 and fine["fine_step_s"] < 0.0012
    for key in ("peak_latch_load_N", "lockup_shock_N", "peak_joint_force_N"):
        assert coarse[key] == pytest.approx(fine[key], rel=0.03), key
    for key in ("deploy_time_s", "intermediate_time_s"):  # the discrete winch acts on its command a step late
        assert coarse[key] == pytest.approx(fine[key], abs=0.01 * (1 + 1e-9)), key
    for key in ("peak_tension_deploy_N", "engage_speed_rad_s"):
        assert coarse[key] == pytest.approx(fine[key], rel=1e-3), key
    # the compliant latch is resolved where it is loaded: its held fold is the springs' over k_theta (not SAP's cap)
    assert coarse["latch_hold_deflection_ratio"] == pytest.approx(1.0, abs=0.03)


@pytest.mark.slow
def test_lockup_loads_converge_with_the_fine_step(mech):
    """Peak latch load, lock-up shock and peak joint reaction within 3 % between the window's fine step at omega h = 0.05
    and a 4x finer one (10 ms coarse step). Measured: shock 4.272 / 4.195 N (+1.8 %), latch 1115.37 / 1116.11 N (-0.07 %),
    joint 22.37 / 22.15 N (+1.0 %). With the pawl engaged 0.05 deg short of its stop (the weld's window) the shock and joint
    reaction grew as the step shrank (15.2 / 39.0 N and 20.8 / 34.3 N), a force step resolved ever faster."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    runs = []
    for omega_h in (0.05, 0.0125):
        cfg = _windowed(0.01)
        cfg = replace(cfg, window=replace(cfg.window, omega_h=omega_h))
        runs.append(run_deployment(build_deployment(mech, cfg), progress=False, kinematics=False).summary)
    for key in ("peak_latch_load_N", "lockup_shock_N", "peak_joint_force_N"):
        assert runs[0][key] == pytest.approx(runs[1][key], rel=0.03), key


@pytest.fixture(scope="module")
def ring_fine_steps() -> list[dict]:
    """The 12-unit ring to lock-up and hold (compliant pawl grouped, latch.group_engagement; window on, implicit cable,
    10 ms coarse step) at the window's omega h and a 4x finer one: the two runs' summaries."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    ring = Mechanism(RingSpec(units=12))
    runs = []
    for factor in (1.0, 0.25):
        cfg = _windowed(0.01)
        cfg = replace(cfg, window=replace(cfg.window, omega_h=factor * cfg.window.omega_h), latch=replace(cfg.latch, group_engagement=True))
        runs.append(run_deployment(build_deployment(ring, cfg), progress=False, kinematics=False).summary)
    return runs


@pytest.mark.slow
def test_ring_lockup_loads_converge_with_the_fine_step(ring_fine_steps):
    """The 12-unit ring, pawls engaged at their stop and grouped (latch.group_engagement on): all 24 latches engage in
    one step at both fine steps (the two chord hinges of a unit pass straight ~50 us apart, less than either step), and
    the peak latch load and peak joint reaction agree within 3 % between the window's omega h and a 4x finer one.
    Measured at omega h 0.2 / 0.05: latch 1101.57 / 1112.85 N (-1.0 %), joint 21.673 / 21.745 N (-0.3 %); 115 / 156 CPU s.
    Engaged only at its own stop the ring split its latches into two sets a 1.1 ms step apart at omega h 0.2 (the grid's
    phase against the 50 us gap): latch 1106.39 N, joint 38.53 N."""
    for run in ring_fine_steps:
        assert run["latch_spread_s"] < 0.5 * run["fine_step_s"]
    for key in ("peak_latch_load_N", "peak_joint_force_N"):
        assert ring_fine_steps[0][key] == pytest.approx(ring_fine_steps[1][key], rel=0.03), key


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="open (issue 20): the 12-unit ring's lock-up shock (the largest change of a joint reaction "
                   "within lockup_window_s = 1 s of lock-up; at omega h 0.05 it is the slack pay-out at the window's end) reads "
                   "6.762 N at omega h 0.2 against 7.356 N at 0.05 (-8.1 %), the cable's lock-up shock 1.771 / 2.288 N; at 0.0125 "
                   "11.88 N and 2.451 N: the balls' regularisation and the step's first-order damping, docs/deployment.md, "
                   "'The 12-unit ring, engaged at the stop'")
def test_ring_lockup_shock_converges_with_the_fine_step(ring_fine_steps):
    """The same runs: the lock-up shock within 3 % between the two fine steps (measured 6.762 / 7.356 N; with the pawls
    engaged only at their own stop 39.28 / 7.356 N)."""
    assert ring_fine_steps[0]["lockup_shock_N"] == pytest.approx(ring_fine_steps[1]["lockup_shock_N"], rel=0.03)


@pytest.mark.slow
def test_ring_down_frequency_matches_the_rings_plant_inertia():
    """The 12-unit ring's latched hinges ring at sqrt(k_theta / I_eff) sqrt(1 - zeta^2), I_eff from the ring's plant,
    released with the cable slack as in test_ring_down_frequency_matches_plant_inertia: every one of the 24 hinges within
    5 % (the issue's bound; measured 169.59-169.60 rad/s against 169.99, 0.24 %; 17 CPU s). Not from the deployment
    runs: there the drum is stopped on a taut cable and the latch rings with the cable mode (236 rad/s measured on a
    3-unit ring of the same bay), not at sqrt(k_theta / I_eff)."""
    ring = Mechanism(RingSpec(units=12))
    parts, cfg, omega, h, logs = _ring_down(ring, 4.0, 0.047, RESOLVE)
    inertia = hinge_inertia(parts.rp, list(parts.hinges))
    expect = np.sqrt(cfg.latch.rotational_stiffness / inertia) * math.sqrt(1 - cfg.latch.damping_ratio**2)
    t, rate = logs["rate"]
    assert rate.shape[1] == 24
    for i in range(rate.shape[1]):
        r = rate[:, i]
        k = np.nonzero(np.sign(r[1:]) != np.sign(r[:-1]))[0]
        tz = t[k] - r[k] * (t[k + 1] - t[k]) / (r[k + 1] - r[k])
        assert len(tz) >= 6, i
        assert math.pi / float(np.mean(np.diff(tz))) == pytest.approx(expect[i], rel=0.05), i


@pytest.mark.slow
def test_ring_lockup_energy_is_dissipated_or_left():
    """The 12-unit ring's latched hinges released as in test_lockup_energy_is_dissipated_or_left (every fold at the
    engagement speed, cable slack, RESOLVE_ENERGY): the energy at the start equals what the latch and hinge dampers
    dissipated plus what is left, within 2 % of the energy exchanged through the latches. Measured: 1.28 % of the
    1.468 J exchanged (0.019 J kinetic at the start, the rest the springs' work into the 24 latches' static deflection), the
    dampers took 29 %; 69 CPU s. Not from the deployment runs: there the drum's work and the taut cable take part."""
    ring = Mechanism(RingSpec(units=12))
    parts, cfg, omega, h, logs = _ring_down(ring, 6.0, -0.047, RESOLVE_ENERGY)
    t, ke, es, el, power = _energies(parts, cfg, logs)
    dissipated = np.concatenate([[0.0], np.cumsum(h * power[1:])])
    total = ke + es + el + dissipated
    exchanged = float(np.max(ke + el))
    assert dissipated[-1] > 0.2 * exchanged
    assert float(np.max(np.abs(total - total[0]))) < 0.02 * exchanged


def test_latch_holds_the_springs_torque_on_its_lever_arm(mech):
    """At rest the pair of distance constraints is a couple about the hinge: each latch carries the hinge spring's torque
    at lock over the pawl radius (27.5 N m / 25 mm = 1100 N), the fold is that torque over k_theta, and the hinge pin
    carries none of it (closure residual ~1e-9 m). At the 5 ms step SAP applies the latch's own stiffness (measured
    1098.8 / 1100.2 N, 0.0749 / 0.0751 deg against 0.0750 deg). A single distance constraint (pawl force through the pin)
    read 1155 / 2233 N at 5 ms; at 10 ms SAP's near-rigid limit for distance constraints (beta = 0.1, fixed) softens the
    latch to about a quarter (3.0 / 4.8 kN at 0.21 / 0.33 deg), see docs/deployment.md."""
    parts, cfg, omega, h, logs = _ring_down(mech, 55.0, 0.0, step=0.005)  # ~2 s: the ring-down (zeta = 0.05) has decayed
    assert logs["state"][0][-1] > 1.9
    torque = cfg.springs.stiffness * cfg.springs.free_angle  # at the straight chord
    ctx = parts.plant.CreateDefaultContext()
    parts.plant.SetPositionsAndVelocities(ctx, logs["state"][1][-1])
    fold = parts.gauge(parts.plant.get_body_poses_output_port().Eval(ctx))
    force = np.abs(logs["force"][1][-1])
    # The pair's mean holds the springs' torque at the held fold, k (free - fold) (0.04 % under the straight chord's),
    # to the lever geometry's second-order terms (the couple's arm ~ cos fold, the pair's stretch ~ sin fold, the gauge's
    # angle: each fold^2 / 2 or less, 2 fold^2 = 3.4e-6 in all). The 2.5 ms step moves these by 4e-8: no SAP term.
    # Measured 1.3e-6 (force) and 2.0e-6 (fold) relative.
    held = cfg.springs.stiffness * (cfg.springs.free_angle - fold.mean())
    second_order = 2 * float(np.max(fold)) ** 2
    assert float(force.mean()) * cfg.latch.pawl_radius == pytest.approx(held, rel=second_order)
    assert float(fold.mean()) * cfg.latch.rotational_stiffness == pytest.approx(held, rel=second_order)
    # Each latch: the torque change (fold / free) plus a split between the two of first order in the fold (the loop of
    # one unit closes on itself, so the pair of latched hinges is statically indeterminate; not derived here, bounded by
    # the fold in rad, 1.3e-3). Measured 1.1e-3 (force) and 1.4e-3 (fold) relative, step-independent to 1.5e-5.
    each = float(np.max(fold)) / cfg.springs.free_angle + float(np.max(fold))
    assert force == pytest.approx(np.full(2, torque / cfg.latch.pawl_radius), rel=each)
    assert fold == pytest.approx(np.full(2, torque / cfg.latch.rotational_stiffness), rel=each)
    assert parts.rp.closure_residual(ctx) < 1e-7


@pytest.mark.parametrize("s", [0.5, 0.95])
def test_hinge_inertia_matches_the_kinetic_energy_along_the_path(mech, s):
    """Two methods for the inertia along a hinge off the dead centre (mobility 1): the plant's mass matrix on the closures'
    null space, 1 / (J_f M_N^-1 J_f^T), against 2 KE / fold rate^2 of the closed loop's exact tangent (Mechanism.body_velocities
    and the mechanism's bodies' mass properties, loop.two_kinetic_energy). Agreement to rounding (measured 3e-15 relative; 1e-6
    leaves room for the null space's conditioning); the dead centre is where the null space grows to two (one per hinge)."""
    from tsdtm_drake.deployment.latch import hinge_inverse_inertia
    from tsdtm_drake.deployment.loop import two_kinetic_energy
    from tsdtm_drake.multibody.hinges import fold_rates_from_geometry

    parts = add_deployment(DiagramBuilder(), mech, DeploymentConfig.load().with_latch("compliant"))
    hs = list(parts.hinges)
    ucfg = mech.unit.config(s)
    rates = mech.unit.tangent(ucfg)
    dfold = fold_rates_from_geometry(mech, mech.body_velocities(ucfg, rates), hs)
    two_ke = two_kinetic_energy(mech, ucfg, rates)
    plant_inertia = 1.0 / np.diag(hinge_inverse_inertia(parts.rp, hs, parts.rp.q_from_geometry(ucfg)))
    assert plant_inertia == pytest.approx(two_ke / dfold**2, rel=1e-6)


@pytest.fixture(scope="module")
def held(mech):
    """The latched unit held at rest (the hold test's run, 5 ms), closed by SAP balls and by compliant pins."""
    out = {}
    for closure in ("ball", "compliant"):
        parts, cfg, omega, h, logs = _ring_down(mech, 55.0, 0.0, step=0.005, closure=closure)
        ctx = parts.plant.CreateDefaultContext()
        parts.plant.SetPositionsAndVelocities(ctx, logs["state"][1][-1])
        out[closure] = (parts, cfg, np.abs(logs["force"][1][-1]), parts.rp.closure_residual(ctx))
    return out


def test_compliant_closures_keep_the_held_loads(held):
    """Compliant pins (deployment.json closure, model "compliant": three distance constraints per pin point with the pin-lug
    stiffness) in place of SAP's balls leave the latched unit's statics as they were: the latch's couple puts no load on
    the pins, so the pins' mismatch stays below what the largest force in the unit (the pawl's 1100 N) would stretch a pin
    by, F / k = 4.6e-6 m (measured 9.7e-10 m; the balls 1.8e-9 m), and the held pawl loads agree to the fold change those
    mismatches could cause, k_theta (r_ball + r_pin) / (pin_length / 2) over the springs' torque (1.1e-4; measured 6.6e-6)."""
    parts, cfg, force, residual = held["compliant"]
    ball_parts, _, ball_force, ball_residual = held["ball"]
    assert len(parts.closures) == 3 * 2 * len(parts.rp.tree.closures) and not ball_parts.closures
    assert ball_parts.plant.num_constraints() + len(parts.closures) - 2 * len(parts.rp.tree.closures) == parts.plant.num_constraints()
    assert residual < cfg.springs.torque_at_lock / cfg.latch.pawl_radius / cfg.closure.stiffness
    rel = cfg.latch.rotational_stiffness * (residual + ball_residual) / (parts.mech.pin_length / 2) / cfg.springs.torque_at_lock
    assert force == pytest.approx(ball_force, rel=rel)


def test_compliant_closure_rings_at_its_stiffness_on_the_plant_mass(mech):
    """The stiffest compliant-pin mode rings at sqrt(k lambda_max(J M^-1 J^T)) sqrt(1 - zeta^2) (closure.closure_frequency,
    J the pins' relative velocities, M the plant's mass matrix at lock-up): kicked along that mode (v = M^-1 J^T u) at a step
    of omega h = RESOLVE, the pins' mismatch along u crosses zero at that frequency (5 %, the issue's bound for the latch;
    measured -0.14 %). 5.6e4 rad/s for the default unit: a fine step of 3.6 us at omega h = 0.2, which is why the lock-up
    window keeps SAP's balls (docs/deployment.md)."""
    from tsdtm_drake.deployment.closure import closure_frequency

    cfg = DeploymentConfig.load().with_latch("weld").with_closure("compliant")
    probe = add_deployment(DiagramBuilder(), mech, cfg)
    omega = closure_frequency(probe.rp, cfg.closure)
    h = resolving_step(omega, RESOLVE)
    b = DiagramBuilder()
    parts = add_deployment(b, mech, cfg, time_step=h)
    log = b.AddSystem(VectorLogSink(parts.port("state").size(), h))
    b.Connect(parts.port("state"), log.get_input_port())
    sim = Simulator(b.Build())
    root = sim.get_mutable_context()
    parts.winch_command.FixValue(parts.system.GetMyMutableContextFromRoot(root), [0.0])
    parts.set_stowed(root)
    plant, rp = parts.plant, parts.rp
    pctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(pctx, rp.q_from_geometry(1.0))
    J = closure_jacobian(rp, pctx)
    Minv_Jt = np.linalg.solve(plant.CalcMassMatrix(pctx), J.T)
    lam, U = np.linalg.eigh(J @ Minv_Jt)
    u = U[:, -1]
    assert math.sqrt(cfg.closure.stiffness * lam[-1]) == pytest.approx(omega, rel=1e-9)
    plant.SetVelocities(pctx, Minv_Jt @ u * (1e-7 * omega / lam[-1]))  # 1e-7 m of pin mismatch along u at its peak
    sim.AdvanceTo(4.0 * 2 * math.pi / omega)
    ctx = plant.CreateDefaultContext()
    times, X = log.FindLog(root).sample_times(), log.FindLog(root).data().T
    along = []
    for x in X:
        plant.SetPositionsAndVelocities(ctx, x)
        wa, wb = rp.closure_points_from_poses(plant.get_body_poses_output_port().Eval(ctx))
        along.append(float(u @ (wa - wb).ravel()))
    y = np.array(along)
    k = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))[0]
    tz = times[k] - y[k] * (times[k + 1] - times[k]) / (y[k + 1] - y[k])
    assert len(tz) >= 6
    measured = math.pi / float(np.mean(np.diff(tz)))
    assert measured == pytest.approx(omega * math.sqrt(1 - cfg.closure.damping_ratio**2), rel=0.05)


def test_latch_loads_logger_gives_each_pawls_force():
    """LatchLoads.pawl_forces (all latches in one array pass, logged every step) against `pawl_forces` latch by latch on
    a 3-unit ring's compliant latches, off the stowed state with arbitrary velocities. The same sums in another order:
    k (d - d0) cancels from lengths of d0 and c d' from the points' speeds, so they agree to a few eps of those
    summands (measured 9e-14 of the largest force)."""
    from tsdtm_drake.deployment.latch import LatchLoads, pawl_forces

    mech = Mechanism(RingSpec(units=3))
    cfg = DeploymentConfig.load().with_latch("compliant")
    builder = DiagramBuilder()
    parts = add_deployment(builder, mech, cfg, time_step=cfg.time_step)
    plant, springs = parts.plant, list(parts.latch_springs)
    loads = LatchLoads(list(parts.hinges), parts.body_index, springs, cfg.latch.rotational_stiffness, parts.latch_damping)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, parts.rp.q_from_geometry(0.97))
    plant.SetVelocities(ctx, np.random.default_rng(0).normal(size=plant.num_velocities()))
    X, V = plant.get_body_poses_output_port().Eval(ctx), plant.get_body_spatial_velocities_output_port().Eval(ctx)
    each = np.array([pawl_forces(s, k, c, X, V) for s, k, c in zip(springs, loads.k, loads.c, strict=True)])
    def speed(b, p_B):  # of a pawl's point, m/s
        return float(np.linalg.norm(V[b].Shift(X[b].rotation().multiply(p_B)).translational()))

    # the summands' size: k d0, and c times the points' speeds whose difference is d' (the random velocities make it
    # the larger, ~1e6 N against forces of ~4e5 N)
    scale = max(k * s.distance + c * (speed(s.body_a, p) + speed(s.body_b, q))
                for s, k, c in zip(springs, loads.k, loads.c, strict=True) for p, q in zip(s.p_AP, s.p_BQ, strict=True))
    assert len(each) == len(parts.hinges) and np.max(np.abs(each)) > 0
    np.testing.assert_allclose(loads.pawl_forces(X, V), each, rtol=0, atol=64 * np.finfo(float).eps * scale)
