"""The deployment loads per design (optimize/design/loads.py): the reduced model against the deployment runs, its
dependence on the geometry, and the SQP's use of it."""

from __future__ import annotations

import math

import pytest

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.loads import reduced_loads

# (N, deployed angle deg) at 25 m. The suite runs the design optimiser's default ring; the three validated rings of
# docs/design.md, Loads per design (N = 12 at 50 deg, 20 and 24 at 40 deg): python analyses/design_loads.py (minutes each)
IN_SUITE = ((20, 40.0),)


def _loads(units: int, angle: float, aperture: float = 25.0):
    return reduced_loads(RingSpec(units=units, aperture=aperture, deployed_angle=math.radians(angle)), "per-design", 0.0, 0.0)


def test_tension_at_lock_scales_with_one_over_d_and_not_with_the_angle():
    """The closed loop is similar in D at fixed N and angle, so the tension at lock (spring torque over fold per metre of
    cable) is exactly proportional to 1 / D: d T / d D = -T / D (rounding: the closure solve's 1e-11). Across the angle
    bounds (40 to 60 deg) it moves by less than 1e-5 relative (measured 1.1e-6 from 40 to 50 deg): the chord is straight
    at lock whatever the angle, and the fold's rate per metre of cable there is the chord's."""
    a, b = _loads(20, 40.0, 25.0), _loads(20, 40.0, 32.0)
    assert a.lock_tension_N * 25.0 == pytest.approx(b.lock_tension_N * 32.0, rel=1e-9)
    for angle in (50.0, 60.0):
        assert _loads(20, angle).lock_tension_N == pytest.approx(a.lock_tension_N, rel=1e-5)


def test_one_units_cycle_lies_between_the_tension_at_lock_and_the_reduced_bound():
    """One unit of the 24-unit ring, its whole cycle at its own step: the peak tension (the re-tension before stowing)
    is above the quasi-static tension at lock and below the reduced model's (two steps of reeling past the target at
    the re-tension speed): measured 51.06 < 52.14 < 54.20 N. The step is the one the model takes."""
    cfg = DeploymentConfig.load()
    loads = _loads(24, 40.0)
    unit = Mechanism(RingSpec(units=1, ring_units=24, deployed_angle=math.radians(40.0)))
    s = run_deployment(build_deployment(unit, cfg), cycle=True, progress=False, kinematics=False).summary
    assert s["time_step_s"] == pytest.approx(loads.time_step_s, rel=1e-12)
    assert s["equilibrium_tension_lock_N"] == pytest.approx(loads.lock_tension_N, rel=1e-12)
    assert loads.lock_tension_N < s["peak_tension_N"] <= loads.peak_cable_tension_N


@pytest.mark.slow
@pytest.mark.parametrize("units, angle", IN_SUITE, ids=[f"N{n}-{a:g}deg" for n, a in IN_SUITE])
def test_reduced_peak_tension_is_the_full_rings_within_5_percent(units, angle):
    """The whole ring's cycle (deploy, hold, re-tension, stow) at its own step against the reduced model: the acceptance of
    issue 20 is 5 % (measured +3.5 % / -0.4 % / +2.4 % for N = 12 at 50 deg, 20 and 24 at 40 deg; all three in
    analyses/design_loads.py)."""
    loads = _loads(units, angle)
    mech = Mechanism(RingSpec(units=units, deployed_angle=math.radians(angle)))
    s = run_deployment(build_deployment(mech, DeploymentConfig.load()), cycle=True, progress=False, kinematics=False).summary
    # the reduced model takes the step from one unit's cut of the ring, the run from the whole ring: the same cable mass
    # at lock up to the closed-loop solves' tolerance (1.1e-7 relative measured for N = 20); the step enters the load
    # only through the 2 k v h overshoot (7 % of it), so 1e-6 here is < 1e-7 of the load against the 5 % acceptance
    assert s["time_step_s"] == pytest.approx(loads.time_step_s, rel=1e-6)
    assert loads.peak_cable_tension_N == pytest.approx(s["peak_tension_N"], rel=0.05)
