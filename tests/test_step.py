"""The plant step per design (deployment/step.py): the mass along the cables from the mechanism against the plant's,
the explicit cable's damped stability limit, the data's step kept where it suffices, and the small unit that crossed
the dead centre at the data's step deploying on the closed loop at its own."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import add_deployment, cable_response, effective_mass, explicit_step_limit
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.deployment.step import choose_step, explicit_stability_limit, lock_up_fold_rate, mass_along_cable
from tsdtm_drake.model.mechanism import Mechanism, RingSpec


@pytest.fixture(scope="module")
def config():
    return DeploymentConfig.load()


def _unit_of(ring: int, aperture: float, angle_deg: float) -> Mechanism:
    return Mechanism(RingSpec(units=1, ring_units=ring, aperture=aperture, deployed_angle=math.radians(angle_deg)))


SMALL = (24, 10.0, 40.0)  # one unit of the 24-unit ring at 10 m, 40 deg: past the dead centre (theta 105 deg of 100) at 10 ms


@pytest.mark.parametrize("mech", [_unit_of(*SMALL), Mechanism(RingSpec(units=3, aperture=6.0))], ids=["unit-24-10m", "ring-3-6m"])
def test_mass_along_the_cable_from_the_mechanism_is_the_plants_and_largest_omega_at_lock_up(mech, config):
    """Two routes to 2 KE / l'^2: the mechanism's bodies (step.py, no plant) and the plant's spatial inertias
    (diagram.effective_mass), at lock-up and mid-stroke; and the cable's omega at lock-up is the largest over the
    implicit rope's response table (explicit_step_limit's max over the stroke). Both exact maps of the same closed loop:
    agreement to rounding (measured 3e-14 and 1e-13)."""
    rp = add_deployment(DiagramBuilder(), mech, config, time_step=1e-3).rp
    for s in (1.0, 0.3):
        assert mass_along_cable(mech, s) == pytest.approx(effective_mass(mech, rp, s), rel=1e-9)
    c = config.cable
    undamped = explicit_step_limit(cable_response(mech, rp, config), c.axial_stiffness, c.routing_length, mech.n_units)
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


@pytest.mark.xfail(strict=True, reason="not done: the reel profile caps the post speed, not the chords' fold rate at lock-up "
                                       "(0.19 rad/s here against trajopt.json's 0.05 rad/s)")
def test_grid_design_locks_up_below_the_lock_up_speed_limit(small_cycle):
    from tsdtm_drake.config import load_trajopt

    assert small_cycle["engage_speed_rad_s"] <= load_trajopt()["limits"]["lockup_speed_rad_s"]
