"""The plant step per design (deployment/step.py): the mass along the cables from the mechanism against the plant's,
the explicit cable's damped stability limit, the data's step kept where it suffices, and the small unit that crossed
the dead centre at the data's step deploying on the closed loop at its own."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from tsdtm_drake.config import load_trajopt
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import add_deployment, cable_response, explicit_step_limit
from tsdtm_drake.deployment.loop import closed_loop, mass_along_cable, unit_cable_length, unit_cable_rate
from tsdtm_drake.deployment.path import solve_fold
from tsdtm_drake.deployment.profile import lock_up_fold_per_length, lock_up_reel_speed, speed_profile
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.deployment.step import choose_step, dead_centre_window, explicit_stability_limit, lock_up_fold_rate
from tsdtm_drake.model.mechanism import Mechanism, RingSpec


@pytest.fixture(scope="module")
def config():
    return DeploymentConfig.load()


def _unit_of(ring: int, aperture: float, angle_deg: float) -> Mechanism:
    return Mechanism(RingSpec(units=1, ring_units=ring, aperture=aperture, deployed_angle=math.radians(angle_deg)))


SMALL = (24, 10.0, 40.0)  # one unit of the 24-unit ring at 10 m, 40 deg: past the dead centre (theta 105 deg of 100) at 10 ms


def _plant_mass_along_cable(mech: Mechanism, rp, s: float) -> float:
    """2 KE / (dl/dt)^2 / units from the plant's spatial inertias (the check's second route): the closed loop's exact body
    velocities on the plant's bodies at the plant's poses."""
    ucfg, rates = closed_loop(mech, s)
    plant = rp.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, rp.q_from_geometry(ucfg))
    two_ke = 0.0
    for name, (w, v) in mech.body_velocities(ucfg, rates).items():
        body = rp.body(name)
        M = body.CalcSpatialInertiaInBodyFrame(ctx).ReExpress(plant.EvalBodyPoseInWorld(ctx, body).rotation())  # about Bo, in world
        V = np.r_[w, v]
        two_ke += float(V @ M.CopyToFullMatrix6() @ V)
    return two_ke / unit_cable_rate(mech, ucfg, rates) ** 2 / mech.n_units


@pytest.mark.parametrize("mech", [_unit_of(*SMALL), Mechanism(RingSpec(units=3, aperture=6.0))], ids=["unit-24-10m", "ring-3-6m"])
def test_mass_along_the_cable_from_the_mechanism_is_the_plants_and_largest_omega_at_lock_up(mech, config):
    """Two routes to 2 KE / l'^2: the mechanism's bodies (loop.mass_along_cable, no plant) and the plant's spatial
    inertias, at lock-up and mid-stroke; and the cable's omega at lock-up is the largest over the implicit rope's
    response table (explicit_step_limit's max over the stroke). Both exact maps of the same closed loop: agreement to
    rounding (measured 3e-14 and 1e-13)."""
    rp = add_deployment(DiagramBuilder(), mech, config, time_step=1e-3).rp
    for s in (1.0, 0.3):
        assert mass_along_cable(mech, s) == pytest.approx(_plant_mass_along_cable(mech, rp, s), rel=1e-9)
    c = config.cable
    undamped = explicit_step_limit(cable_response(mech, config), c.axial_stiffness, c.routing_length, mech.n_units)
    assert 2.0 / choose_step(mech, config).omega == pytest.approx(undamped, rel=1e-9)


@pytest.mark.parametrize("zeta", [0.0, 0.08, 0.13, 0.5])
def test_explicit_stability_limit_is_where_the_semi_implicit_step_turns_unstable(zeta):
    """The spectral radius of the semi-implicit Euler step of x'' + 2 zeta omega x' + omega^2 x = 0 with the force at the
    step's start is <= 1 just below the limit and > 1 just above it (0.1 % either side)."""
    omega = 200.0

    def radius(h: float) -> float:
        a = np.array([[1.0 - h * h * omega**2, h * (1.0 - 2.0 * zeta * omega * h)], [-h * omega**2, 1.0 - 2.0 * zeta * omega * h]])
        return float(np.max(np.abs(np.linalg.eigvals(a))))

    h = explicit_stability_limit(omega, zeta)
    assert radius(0.999 * h) <= 1.0 + 1e-12
    assert radius(1.001 * h) > 1.0


@pytest.mark.parametrize("angle", [40.0, 50.0])
def test_the_data_step_stays_for_the_12_unit_ring(angle, config):
    """The data's step was validated on the 12-unit 25 m ring: it is that ring's step (its figures do not move)."""
    c = choose_step(Mechanism(RingSpec(units=12, deployed_angle=math.radians(angle))), config)
    assert (c.time_step, c.binding) == (config.time_step, "data")
    assert c.time_step < config.cable.explicit_step_fraction * c.stability_limit


def test_a_small_unit_deploys_on_the_closed_loop_at_its_own_step(config):
    """One unit of the 24-unit ring at 10 m / 40 deg: at the data's 10 ms step the explicit cable is unstable (the old
    code ran it: the chord through the dead centre to theta 105 deg against 100, mm of closure residual); at the step
    chosen from its plant it stays on the closed loop (closure residual <= 1e-5 m, the ball constraints' SAP
    compliance at this step: measured 2.8e-6 m), the kinematic cross-check sees no sample off the path, the deploying
    peak tension is the quasi-static tension at lock plus what the chord's fold rate drives through the last window
    (measured +3.0 %; bound 10 %, the 404 N run was 3.2x) and the fastest post keeps within the cap plus one step's
    speed change (measured 0.212 m/s, cap 0.25)."""
    mech = _unit_of(*SMALL)
    choice = choose_step(mech, config)
    assert choice.time_step < config.time_step and choice.binding == "dead centre"
    assert choice.time_step == pytest.approx(config.latch.engage_angle / lock_up_fold_rate(mech, config), rel=1e-12)
    dep = build_deployment(mech, config)
    assert dep.rp.plant.time_step() == pytest.approx(choice.time_step, rel=1e-12)
    s = run_deployment(dep, progress=False).summary
    assert s["max_closure_residual_m"] <= 1e-5
    assert s["kinematic_samples_off_path"] == 0
    assert s["peak_tension_deploy_N"] == pytest.approx(s["equilibrium_tension_lock_N"], rel=0.10)
    assert s["peak_post_speed_m_s"] <= config.sequence.max_post_speed
    assert s["kinematic_velocity_agreement"] < 0.05  # the 12-unit ring's unit at 10 ms: 0.7 %; measured 1.8 %


def test_the_dead_centre_limit_uses_the_active_latch_models_window(config):
    """The dead-centre step is the active latch model's engagement window over the fold rate at lock-up: the weld's
    engage_angle; the compliant pawl's window where it has one; and where it engages at its stop (window 0, the
    default) the pawl's deflection under the springs' torque at lock, torque / k_theta (0.075 deg), not the weld's
    0.05 deg (the old code divided the weld's window for every model). Exact arithmetic on the same fold rate."""
    mech = _unit_of(*SMALL)
    rate = lock_up_fold_rate(mech, config)
    weld, pawl = config.with_latch("weld"), config.with_latch("compliant")
    assert pawl.latch.engage_window == 0.0
    held = config.springs.torque_at_lock / config.latch.rotational_stiffness
    assert choose_step(mech, weld).dead_centre_limit == pytest.approx(config.latch.engage_angle / rate, rel=1e-12)
    assert dead_centre_window(pawl) == pytest.approx(held, rel=1e-12)
    assert choose_step(mech, pawl).dead_centre_limit == pytest.approx(held / rate, rel=1e-12)
    assert held != pytest.approx(config.latch.engage_angle, rel=0.1)
    windowed = replace(pawl, latch=replace(pawl.latch, compliant_engage_angle=math.radians(0.02)))
    assert choose_step(mech, windowed).dead_centre_limit == pytest.approx(math.radians(0.02) / rate, rel=1e-12)


def test_the_lock_up_speed_limit_is_the_minimum_time_problems(config):
    """One bound in two files: the reel profile's lock-up approach (deployment.json) and the minimum-time problem's
    default (trajopt.json) limit the same pawl's engagement speed."""
    assert config.sequence.lockup_speed == load_trajopt()["limits"]["lockup_speed_rad_s"]


@pytest.mark.parametrize("design", [(12, 6.0, 40.0), SMALL], ids=["unit-12-6m", "unit-24-10m"])
def test_reel_profile_brings_the_chords_to_straight_at_the_lock_up_speed_limit(design, config):
    """Where the commanded speed would close the chords faster than the limit (0.191 and 0.232 rad/s at 0.1 m/s), the
    profile reaches the deployed length at v_lock, the limit less the approach's margin over the closed loop's
    |dfold/dl| at the dead centre; that
    rate is the secant of fold over cable length from straight to a 0.1 deg fold (first order: measured 5.1e-4 apart,
    halving with the fold). Over the approach the profile decelerates with the ramp time as its time constant
    (|dv/dl| <= 1 / ramp_s) and beyond it is the post cap's profile."""
    mech = _unit_of(*design)
    seq = config.sequence
    lp, vp = speed_profile(mech, config, seq.speed)
    g = lock_up_fold_per_length(mech, config)
    l0 = unit_cable_length(mech, mech.unit.config(1.0))
    fold = math.radians(0.1)
    assert fold / (unit_cable_length(mech, solve_fold(mech, fold)[0]) - l0) == pytest.approx(g, rel=1e-3)
    assert seq.speed * g > seq.lockup_speed
    aim = (1 - seq.lockup_approach_margin) * seq.lockup_speed
    assert lp[0] == pytest.approx(l0, abs=1e-12) and vp[0] * g == pytest.approx(aim, rel=1e-12)
    v_lock = lock_up_reel_speed(mech, config)
    approach = lp <= l0 + (seq.speed - v_lock) * seq.ramp
    assert np.all(np.diff(vp[approach]) / np.diff(lp[approach]) <= (1 + 1e-9) / seq.ramp)
    unbound = speed_profile(mech, replace(config, sequence=replace(seq, lockup_speed=math.inf)), seq.speed)
    assert np.interp(lp[~approach], *unbound) == pytest.approx(vp[~approach], rel=1e-12)


def test_the_default_ring_reaches_lock_up_at_the_commanded_speed(config):
    """The 12-unit 25 m ring's chords close at 0.047 rad/s at 0.1 m/s, within the limit less the approach's margin
    (0.0475 rad/s): its profile keeps the commanded speed to lock-up (its figures do not move)."""
    mech = Mechanism(RingSpec(units=12))
    seq = config.sequence
    assert lock_up_fold_rate(mech, config) < (1 - seq.lockup_approach_margin) * seq.lockup_speed
    lp, vp = speed_profile(mech, config, config.sequence.speed)
    assert vp[0] == config.sequence.speed and len(lp) == 81


@pytest.fixture(scope="module")
def small_cycle(config):
    """The full cycle of one unit of the 12-unit ring at 6 m / 40 deg (analyses/design_grid.py's smallest design), at its
    own step (4.47 ms, dead centre)."""
    mech = Mechanism(RingSpec(units=1, aperture=6.0, deployed_angle=math.radians(40.0)))
    return run_deployment(build_deployment(mech, config), cycle=True, progress=False).summary


def test_grid_design_cycle_is_on_the_closed_loop_within_the_post_cap_and_cross_check(small_cycle, config):
    """Issue 20 §2b on the grid's smallest design: closure residual <= 1e-5 m (measured 3.1e-6), the posts within the
    reel profile's cap (0.247 of 0.25 m/s), the velocity cross-check within 5 % (2.0 %), deploying and stowing."""
    s = small_cycle
    assert math.isfinite(s["cycle_time_s"])
    assert s["max_closure_residual_m"] <= 1e-5
    assert s["peak_post_speed_m_s"] <= config.sequence.max_post_speed
    assert s["kinematic_velocity_agreement"] < 0.05


def test_grid_design_locks_up_below_the_lock_up_speed_limit(small_cycle, config):
    """The same design's chords engage at most at the lock-up speed limit: the reel profile's lock-up approach slows the
    reel to 0.0244 m/s at lock-up (0.191 rad/s at the full 0.1 m/s before)."""
    assert small_cycle["engage_speed_rad_s"] <= config.sequence.lockup_speed
