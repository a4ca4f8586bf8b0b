"""The deployment loads per design (optimize/design/loads.py): the reduced model against the deployment runs, its
dependence on the geometry, and the SQP's use of it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.loads import lock_up_config, lock_up_loads, reduced_loads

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


# ---- lock-up loads per design (loads.lock_up_loads: a compliant-latch run of the cut unit) ----

def _lock_up(units: int, angle: float, aperture: float = 25.0):
    return lock_up_loads(RingSpec(units=units, aperture=aperture, deployed_angle=math.radians(angle)))


def _compliant_run(mech: Mechanism, omega_h: float) -> dict:
    cfg = lock_up_config(DeploymentConfig.load())
    cfg = replace(cfg, window=replace(cfg.window, omega_h=omega_h))
    return run_deployment(build_deployment(mech, cfg), progress=False, kinematics=False).summary


def test_lock_up_loads_are_a_finer_compliant_runs_within_the_convergence_bound():
    """The optimiser's lock-up loads of the default ring's unit (N = 20, 40 deg; omega h 0.2, the window's default)
    against a full compliant-latch deployment of the same unit at a 4x finer window step (omega h 0.05). One unit's
    latch load and joint reaction move by at most 0.16 % and 1.5 % across omega h 0.2-0.0125 (docs/deployment.md): the
    bound is 3 %, the issue's convergence acceptance. The cable shock is the least converged of the three at 0.2
    (measured -5.9 % here, -0.2 % on the whole 12-unit ring; bound 10 %). What the sizing takes is the member load
    max(peak tension + cable shock, joint reaction): here the first (47.0 N against 40.7 N), whose tension is the same
    reduced model in both, so it moves by the shock's change times the shock's share of it (2.3 %): under 0.23 %
    within the bound on the shock; bound 1 %."""
    loads = reduced_loads(RingSpec(units=20, aperture=25.0, deployed_angle=math.radians(40.0)), "per-design", 0.0, 0.0,
                          lock_up_model="per-design")
    lock = loads.lock_up
    assert lock.status == "locked"
    s = _compliant_run(Mechanism(RingSpec(units=1, ring_units=20, deployed_angle=math.radians(40.0))), 0.05)
    assert lock.peak_latch_load_N == pytest.approx(s["peak_latch_load_N"], rel=0.03)
    assert lock.joint_reaction_N == pytest.approx(s["peak_joint_force_N"], rel=0.03)
    assert lock.cable_shock_N == pytest.approx(s["lockup_cable_shock_N"], rel=0.10)
    fine = max(loads.peak_cable_tension_N + s["lockup_cable_shock_N"], s["peak_joint_force_N"])
    assert loads.deployment_N == pytest.approx(fine, rel=0.01)


@pytest.mark.slow
def test_lock_up_loads_of_the_cut_unit_are_a_small_rings():
    """The cut unit stands in for the ring (the ring's mass along each cable, tension at lock and step): against the
    whole 3-unit 6 m ring's compliant-latch run at omega h 0.05, within the issue's 5 % on each load the sizing takes
    (measured +0.7 % latch, -3.5 % cable shock, -0.7 % joint). The ring is run at 0.05, not at the window's 0.2: its
    three cables' shock moves by 16 % between 0.2 and 0.05 (1.53 / 1.77 N), the unit's is the converged one."""
    loads = lock_up_loads(RingSpec(units=3, aperture=6.0))
    assert loads.status == "locked"
    s = _compliant_run(Mechanism(RingSpec(units=3, aperture=6.0)), 0.05)
    assert loads.peak_latch_load_N == pytest.approx(s["peak_latch_load_N"], rel=0.05)
    assert loads.cable_shock_N == pytest.approx(s["lockup_cable_shock_N"], rel=0.05)
    assert loads.joint_reaction_N == pytest.approx(s["peak_joint_force_N"], rel=0.05)


def test_lock_up_loads_follow_the_springs_and_the_cable():
    """At fixed D and angle a ring of more units has shorter chords: the same springs' torque at lock drives a larger
    fold per metre of cable, so the tension at lock and the pins' reaction at lock-up grow with N (12, 20, 24 at 25 m,
    40 deg), and at fixed N they fall with D (the loop is similar in D: the tension goes as 1 / D). The peak latch load
    is the springs' torque at lock over the pawl radius (the same springs and pawl on every design) once the slack is
    paid out, plus that pay-out's overshoot: above the held load and within 2 % of it on every design (measured
    0.2-0.9 %)."""
    runs = [_lock_up(n, 40.0) for n in (12, 20, 24)]
    large = _lock_up(20, 40.0, 32.0)
    for r in (*runs, large):
        assert r.status == "locked"
        assert r.held_latch_load_N <= r.peak_latch_load_N <= 1.02 * r.held_latch_load_N
    joints = [r.joint_reaction_N for r in runs]
    assert joints[0] < joints[1] < joints[2]
    assert large.joint_reaction_N < runs[1].joint_reaction_N
    tensions = [_loads(n, 40.0).lock_tension_N for n in (12, 20, 24)]
    assert tensions[0] < tensions[1] < tensions[2]


def test_the_sizing_carries_the_designs_lock_up_loads():
    """optimize-design's member forces and JSON `loads`: every member carries max(peak tension + cable lock-up shock,
    peak joint reaction) of the design's own lock-up run, not design.json's fixed shock (the old loads had no lock-up
    run and tension + 68.1 N)."""
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    cfg = load_design_config().with_(requirements={"aperture_min_m": 6.0}, bounds={"aperture_m": (6.0, 8.0)}, fairing={"height_m": 50.0})
    design = RingDesign(3, 2, spec=RingSpec(aperture=6.0, units=3), config=cfg)
    sol = solve(design, Problem(f_min=0.3, fix_geometry=True))
    loads = sol.as_dict()["loads"]
    lock = loads["lock_up"]
    assert lock["status"] == "locked" and loads["lock_up_source"].startswith("per-design")
    expected = max(loads["peak_cable_tension_N"] + lock["cable_shock_N"], lock["joint_reaction_N"])
    assert loads["deployment_N"] == pytest.approx(expected, rel=1e-12)
    assert abs(expected - (loads["peak_cable_tension_N"] + cfg.load_case.lock_up_shock_N)) > 1.0
    fixed = RingDesign(3, 2, spec=RingSpec(aperture=6.0, units=3), config=cfg.with_(load_case={"lock_up_model": "fixed"}))
    v = sol.v
    delta = design.member_forces(v) - fixed.member_forces(v)
    assert delta == pytest.approx(np.full(len(delta), expected - (loads["peak_cable_tension_N"] + cfg.load_case.lock_up_shock_N)), abs=1e-9)
