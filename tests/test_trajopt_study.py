"""End to end: `optimize_deployment` on one unit, the library call behind `tsdtm optimize-deployment --units 1`
(no recording): the profile meets its limits on a dense check of its interpolation, TOPP-RA agrees with the
collocation within what the knot count allows, and the replay in the full SAP Diagram locks (~14 s CPU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.study import optimize_deployment

POST_CAP = 0.5  # m/s: binds (the uncapped optimum's fastest post peaks at 0.85 m/s), so every kind of limit is exercised
DENSE = 20001  # samples of the interpolated profile, 10x the solver's own dense check


@pytest.fixture(scope="module")
def study():
    return optimize_deployment(Mechanism(RingSpec(units=1)), max_post_speed=POST_CAP)


def _interpolation_allowance(t: np.ndarray, g: np.ndarray, spacing: float) -> float:
    """How far a function held <= B at points `spacing` apart can rise above B between them: (spacing^2 / 8) max|g''|
    (the error of its linear interpolant), g'' by second differences of the dense samples."""
    d2 = np.diff(g, 2) / np.diff(t)[:-1] ** 2
    return spacing**2 / 8.0 * float(np.max(np.abs(d2)))


def test_profile_meets_its_limits_between_knots(study):
    prof, model, lim = study.profile, study.model, study.profile.limits
    assert prof.success and prof.status.startswith("SNOPT info 1") and lim.max_post_speed == POST_CAP
    x = prof.sample(model, DENSE)
    t = x["time"]
    # tension: first-order hold between knots, so the band holds exactly (simple bounds, which SNOPT keeps)
    assert x["tension"].min() >= lim.min_tension - 1e-9 and x["tension"].max() <= lim.max_tension + 1e-9
    # lock-up: the last knot at the latches' engagement, closing no faster than the lock-up speed (a simple bound)
    end = prof.state.value(prof.duration)[:, 0]
    assert end[0] == pytest.approx(model.s_end, abs=1e-9) and -1e-9 <= end[1] <= lim.lockup_speed + 1e-9
    assert np.all(x["sd"] >= -1e-9)  # the deploying direction, knots and collocation points, and so between them
    # post speed: held at the knots and at each interval's collocation point (h/2 apart, h = T/(knots-1)); between
    # them the cubic-Hermite state lets it rise by at most the interpolation allowance (measured 0.00093 m/s over
    # the cap against an allowance of 0.0196 m/s; SNOPT's feasibility tolerance 1e-6 on top)
    h = prof.duration / (prof.knots - 1)
    allow = _interpolation_allowance(t, x["post_speed"], h / 2)
    excess = float(x["post_speed"].max() - lim.max_post_speed)
    assert excess <= allow + 1e-6 * lim.max_post_speed, (excess, allow)
    assert excess > -0.01 * lim.max_post_speed  # and the cap binds: the optimum rides it


def test_toppra_agrees_with_the_collocation_within_one_knot_step(study):
    """TOPP-RA is the global optimum of the same path and limits (the tension may step at t = 0). The collocation on
    its terms cannot step it: its first-order-hold tension ramps over the first step and the deceleration into lock-up
    is resolved to a step, so it is slower by at most about one knot step h = T/(knots - 1) (measured 0.50 h), and
    faster only by what it gains between knots, where it exceeds the reel-speed limit by a fraction eps (<= eps T)."""
    s = study.summary
    check = study.equal_terms
    t_dc, t_top = s["collocation_equal_terms_time_s"], s["toppra_time_s"]
    assert check is not None and t_dc == check.duration
    h = t_dc / (check.knots - 1)
    eps = max(0.0, check.max_violation["reel_speed"]) / check.limits.reel_speed
    assert -eps * t_top <= t_dc - t_top <= h, (t_dc, t_top, h, eps)
    # the replayed problem starts at the spring balance instead: it pays for that ramp too, but no more than a step
    assert t_dc < s["optimal_time_s"] <= t_dc + h  # measured 0.71 h


def test_replay_locks_and_follows_the_profile(study):
    """The optimised drum command through the full SAP Diagram (elastic cable, winch, latches): the latches engage,
    within the issue's 2 % of the optimum's time, the cable never slack, the loops closed."""
    s, run = study.summary, study.run
    assert run is not None and math.isfinite(run.lockup_time)
    assert s["replay_lockup_time_s"] == pytest.approx(s["optimal_time_s"], rel=0.02)  # the bound
    # derived: the replay locks off the optimum's time by what the optimum leaves out, the latch engaging within
    # engage_angle of the straight chord (engage / s'(T) early), the cable's extra stretch at lock (dT U / EA more reel,
    # late by it over the reel speed) and the event's plant step: allowance 43 ms, measured +18 ms (+0.06 %)
    prof, model, cfg = study.profile, study.model, DeploymentConfig.load()
    sd = float(prof.state.value(prof.duration)[1, 0])
    stretch = [float(prof.tension.value(t)[0, 0]) * (float(model.ell(x)) + cfg.cable.routing_length) / cfg.cable.axial_stiffness
               for t, x in ((0.0, 0.0), (prof.duration, model.s_end))]
    allow = cfg.latch.engage_angle / sd + abs(stretch[1] - stretch[0]) / (sd * abs(float(model.dell(model.s_end)))) + cfg.time_step
    assert abs(s["replay_lockup_time_s"] - s["optimal_time_s"]) <= allow, allow
    assert s["replay_min_tension_N"] > 0.0  # measured 8.4 N (T_min 1 N; the cap keeps the tension off it)
    assert abs(s["replay_peak_tension_error_percent"]) < 5.0  # the bound; measured -0.17 %
    assert s["replay_max_closure_residual_m"] < 1e-4
    assert s["baseline_lockup_time_s"] > s["replay_lockup_time_s"]  # the driver's profile is slower
