"""Minimum-time deployment: the reduced model against the plant and the full SAP Diagram, DirectCollocation against
TOPP-RA, limits between knots, infeasible limits, and the optimum replayed in the full SAP Diagram."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.autodiffutils import InitializeAutoDiff
from pydrake.trajectories import PiecewisePolynomial

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.collocation import limits, min_time
from tsdtm_drake.optimize.trajectory.reduced import ReducedDeployment, reduced_model
from tsdtm_drake.optimize.trajectory.replay import simulate_full, simulate_reduced
from tsdtm_drake.optimize.trajectory.toppra_check import toppra_min_time


@pytest.fixture(scope="module")
def unit():
    return Mechanism(RingSpec(units=1))


@pytest.fixture(scope="module")
def model(unit):
    return reduced_model(unit)


@pytest.fixture(scope="module")
def equal_terms(model):
    """The problem TOPP-RA solves too: the tension may step at t = 0."""
    return min_time(model, replace(limits(model), continuous_start=False))  # 61 knots (data): 41 give +1.6 % over TOPP-RA, 61 +0.9 %


@pytest.fixture(scope="module")
def deploy(model, equal_terms):
    """The replayed problem: the tension starts at the stowed spring-equilibrium tension."""
    return min_time(model, limits(model), initial=equal_terms)


def test_mass_is_JtMJ_recomputed_at_random_s(model):
    """m(s) from the fit against J^T M J with J by central differences of the closure solve along s."""
    plant, ctx = model.plant.plant, model.plant.plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    h = 1e-5
    for s in rng.uniform(0.05, 0.95, 4) * model.s_end:
        J = (model.q(s + h, model.plant) - model.q(s - h, model.plant)) / (2 * h)
        plant.SetPositions(ctx, model.q(s, model.plant))
        m = J @ plant.CalcMassMatrix(ctx) @ J
        assert model.m(s) == pytest.approx(m, rel=1e-6)
        assert model.dell(s) == pytest.approx((float(model.ell(s + h)) - float(model.ell(s - h))) / (2 * h), rel=1e-6)


def test_spring_and_damping_terms_are_the_hinge_springs(model):
    """V'(s) from the plant's inverse dynamics equals the springs' k (free - delta) per hinge; c is the hinge damping."""
    sp = model.hardware["springs"]
    free = math.radians(sp["free_angle_deg"])
    k = sp["torque_at_lock_Nm"] / free
    n_h = 2 * model.cables  # two chord hinges per unit, each with dδ/ds = -1
    for s in np.linspace(0.0, model.s_end, 7):
        delta = model.fold_stowed - s
        assert model.dV(s) == pytest.approx(n_h * k * (free - delta), rel=1e-6)
        assert model.c(s) == pytest.approx(n_h * model.hardware["springs"]["damping_Nms_per_rad"], rel=1e-6)


def test_system_is_autodiff_and_partials_are_exact(model):
    sys_ad = ReducedDeployment(model).ToAutoDiffXd()
    ctx = sys_ad.CreateDefaultContext()
    z = np.array([1.3, 0.2, 30.0])
    zz = InitializeAutoDiff(z)[:, 0]
    ctx.SetContinuousState(zz[:2])
    sys_ad.get_input_port(0).FixValue(ctx, zz[2:])
    acc = sys_ad.EvalTimeDerivatives(ctx).CopyToVector()[1]
    h = 1e-6
    fd = [(model.accel(*(z + h * e)) - model.accel(*(z - h * e))) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(acc.derivatives(), fd, rtol=1e-6)
    for q, f in (("reel_speed", lambda a: model.reel_speed(a[0], a[1])), ("motor_torque", lambda a: model.motor_torque(*a)),
                 ("command_speed", lambda a: model.command_speed(*a))):
        val, grad = model.partials(*z)[q]
        assert val == pytest.approx(f(z))
        np.testing.assert_allclose(grad, [(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(3)], rtol=1e-5, atol=1e-9)


def test_collocation_limits_hold_between_knots_and_at_lockup(model, deploy):
    lim = deploy.limits
    v = deploy.max_violation
    assert deploy.success
    assert v["min_tension"] <= 1e-9 and v["max_tension"] <= 1e-9
    # the reel speed and motor torque are held at the knots and each interval's collocation point (h/2 apart); between
    # them they rise by at most the linear-interpolation allowance of their dense samples, plus SNOPT's feasibility
    # tolerance (its default 1e-6). Measured: reel speed 1.2e-3 m/s over its limit (allowance 1.2e-2), torque 85 N m under.
    x = deploy.sample(model, 20001)
    h = deploy.duration / (deploy.knots - 1)
    for key in ("reel_speed", "motor_torque"):
        bound = getattr(lim, key)
        assert v[key] <= _interpolation_allowance(x["time"], x[key], h / 2) + 1e-6 * bound, key
    assert v["direction"] <= 1e-6  # SNOPT's feasibility tolerance
    end = deploy.state.value(deploy.duration)[:, 0]
    assert end[0] == pytest.approx(model.s_end) and 0.0 <= end[1] <= lim.lockup_speed + 1e-9
    # the reel-speed limit is what sets the time here: the stroke at 0.2 m/s takes at least this long
    stroke = float(model.ell(0.0) - model.ell(model.s_end))
    assert deploy.duration > stroke / lim.reel_speed


def test_collocation_is_within_one_percent_of_toppra(model, equal_terms, deploy):
    top = toppra_min_time(model, equal_terms.limits)
    assert equal_terms.duration == pytest.approx(top.duration, rel=0.01)  # the requirement; measured +0.9 %
    # TOPP-RA is the global optimum of the same path and limits: the collocation is slower by at most about one knot
    # step h (its first-order-hold tension ramps over the first step; the deceleration into lock-up is resolved to a
    # step) and faster only by what it gains exceeding the reel-speed limit between knots, a fraction eps of the time
    h = equal_terms.duration / (equal_terms.knots - 1)
    eps = max(0.0, equal_terms.max_violation["reel_speed"]) / equal_terms.limits.reel_speed
    assert -eps * top.duration <= equal_terms.duration - top.duration <= h  # measured +0.51 h (eps 0.35 %)
    # the continuous start costs time (a ramp of one knot step instead of a step) but holds T(0) at rest
    assert deploy.tension.value(0.0)[0, 0] == pytest.approx(model.equilibrium_tension(0.0), rel=1e-6)
    assert equal_terms.duration < deploy.duration <= equal_terms.duration + h  # measured +0.37 s (0.74 h)


def _interpolation_allowance(t: np.ndarray, g: np.ndarray, spacing: float) -> float:
    """How far a function held <= B at points `spacing` apart can rise above B between them: (spacing^2 / 8) max|g''|
    (the error of its linear interpolant), g'' by second differences of the dense samples."""
    d2 = np.diff(g, 2) / np.diff(t)[:-1] ** 2
    return spacing**2 / 8.0 * float(np.max(np.abs(d2)))


def _s_curve(v: float, ramp: float) -> PiecewisePolynomial:
    tt = np.linspace(0.0, ramp, 9)
    vv = v * (3 * (tt / ramp) ** 2 - 2 * (tt / ramp) ** 3)
    return PiecewisePolynomial.CubicShapePreserving(np.r_[tt, 200.0], np.r_[vv, v].reshape(1, -1), True)


def test_reduced_model_matches_the_full_sap_simulation(unit, model):
    """Same winch command (today's S-curve start to 0.1 m/s) through the full SAP Diagram and the reduced model with
    the elastic cable and winch, over the first 6 s (to lock-up, 59.68 s vs 59.69 s: analyses/ or docs/trajopt.md)."""
    horizon = 6.0
    cmd = _s_curve(0.1, 4.0)
    red = simulate_reduced(model, cmd, horizon=horizon)
    full = simulate_full(unit, cmd, model.fold_stowed, horizon=horizon)
    assert math.isnan(full.lockup_time) and math.isnan(red.lockup_time)
    travelled = float(full.s.max())
    assert travelled > 0.1 * model.s_end
    # The gap is SAP's first-order step error: the full run at 5, 10 and 20 ms (each log interpolated onto the 10 ms one)
    # gives the order of the gap, and Richardson's 2 s(h) - s(2h) the h -> 0 limit, which the reduced model meets to
    # better than the finest run's own step error |s(h/2) - s(h)|. The O(h^2) term and the reduced model's own error
    # (both within |red - limit|, 7 % of that step error) shift the observed order by less than log2(1.1) = 0.14; the
    # 10 ms gap is its step error |s(h) - s(2h)| plus that remainder, bounded by the finest step error.
    # Measured: gap 0.128 % of the travel against 0.125 % + 0.063 %; orders 0.99 / 0.97; |red - limit| 0.0045 %.
    cfg = DeploymentConfig.load()
    runs = {h: full if h == cfg.time_step else simulate_full(unit, cmd, model.fold_stowed, horizon=horizon, config=replace(cfg, time_step=h))
            for h in (cfg.time_step / 2, cfg.time_step, 2 * cfg.time_step)}
    t = full.time
    s_h = {h: np.interp(t, r.time, r.s) for h, r in runs.items()}
    gap = {h: float(np.max(np.abs(np.interp(t, red.time, red.s) - v))) for h, v in s_h.items()}
    fine, mid, coarse = sorted(runs)
    for a, b in ((fine, mid), (mid, coarse)):
        assert abs(math.log2(gap[b] / gap[a]) - 1.0) < math.log2(1.1), (a, b, gap)
    limit = 2 * s_h[mid] - s_h[coarse]
    step_error = {h: float(np.max(np.abs(s_h[h] - s_h[b]))) for h, b in ((fine, mid), (mid, coarse))}
    assert float(np.max(np.abs(np.interp(t, red.time, red.s) - limit))) < step_error[fine]
    assert float(np.max(np.abs(np.interp(t, red.time, red.s) - full.s))) < step_error[mid] + step_error[fine]
    dT = np.abs(np.interp(full.load_time, red.time, red.tension) - full.tension)
    assert dT.max() < 0.015 * full.tension.max()  # measured 0.66 % (issue: 3 %); its order from the three steps, 0.8, is not clean


def test_reduced_model_follows_todays_profile(unit, model):
    """The driver's profile (the supervisor's stretched S-curve start and post-speed cap) drives the full SAP Diagram; its
    command, logged every step, drives the reduced model open-loop. Over the first 6 s s(t) agrees within 0.1 % of the
    travel: the full run's s is read from the state at every step (the 50 ms log put some samples a step ahead, 0.24 %)."""
    horizon = 6.0
    full = simulate_full(unit, None, model.fold_stowed, horizon=horizon)
    assert full.command.shape == full.load_time.shape and 0.0 < full.command.max() < 0.1  # still in the soft start
    cmd = PiecewisePolynomial.ZeroOrderHold(full.load_time, full.command.reshape(1, -1))
    red = simulate_reduced(model, cmd, horizon=horizon)
    travelled = float(full.s.max())
    assert travelled > 0.05 * model.s_end
    ds = np.abs(np.interp(full.time, red.time, red.s) - full.s)
    # Acceptance bound (the issue asks 1 %; 0.1 % held here), not derived: the command comes from the closed-loop
    # supervisor, so a run at another step replays another command and no step-error estimate separates the two.
    assert ds.max() < 1e-3 * travelled  # measured 0.035 % (issue: 1 %)
    dT = np.abs(np.interp(full.load_time, red.time, red.tension) - full.tension)
    assert dT.max() < 0.005 * full.tension.max()  # measured 0.13 % (issue: 3 %)


def test_reduced_winch_saturates_like_the_full_winch(unit, model):
    """With the motor's torque limit at 25 N per cable (below the 73 N a hard start asks for) the reduced model holds the
    tension at that limit with the drum behind its command, and follows the full SAP Diagram (whose winch clips the torque)
    within 2.4 % of the travel over 3 s; the same model without the limit is 47 % off."""
    hw = copy.deepcopy(model.hardware)
    t_lim = 25.0
    hw["winch"]["torque_limit_Nm"] = t_lim * hw["winch"]["reel_radius_m"] * model.cables
    limited = replace(model, hardware=hw)
    cmd = _s_curve(0.05, 0.5)
    red = simulate_reduced(limited, cmd, horizon=3.0)
    full = simulate_full(unit, cmd, model.fold_stowed, horizon=3.0, config=DeploymentConfig.from_dict(hw))
    assert red.tension.max() <= t_lim * (1 + 1e-9)
    at_limit = red.tension >= t_lim * (1 - 1e-9)
    assert at_limit.sum() > 50  # saturated over 0.26-2.45 s (log every 10 ms), with gaps where the cable went slack
    lag = np.array([cmd.value(t)[0, 0] for t in red.time[at_limit]]) - red.reel_speed[at_limit]
    assert lag.max() > 0.02 and lag.min() > 0.0  # the drum falls behind its command (by up to 36 mm/s)
    ds = np.abs(np.interp(full.time, red.time, red.s) - full.s)
    # A model-difference bound, not step error: the gap is 2.30 / 2.41 / 2.65 % at 5 / 10 / 20 ms with a Richardson
    # limit of 2.16 % (the quasi-static winch and the torque clip of the reduced model); 3.5 % is its acceptance.
    assert ds.max() < 0.035 * full.s.max()  # measured 2.4 %


def _lockup_allowance(model, profile) -> float:
    """How far a replay's lock-up may fall from the optimum's time T: the latch's engage window crossed at the optimum's
    closing speed s'(T), the cable's extra stretch at lock over the reel speed, and one plant step."""
    cfg = DeploymentConfig.load()
    t_end = profile.duration
    sd = float(profile.state.value(t_end)[1, 0])
    stretch = [float(profile.tension.value(t)[0, 0]) * (float(model.ell(s)) + cfg.cable.routing_length) / cfg.cable.axial_stiffness
               for t, s in ((0.0, 0.0), (t_end, model.s_end))]
    reel = sd * abs(float(model.dell(model.s_end)))
    return cfg.latch.engage_angle / sd + abs(stretch[1] - stretch[0]) / reel + cfg.time_step


def test_replay_of_one_unit_meets_the_optimum(unit, model, deploy):
    """The optimised drum command through the full SAP Diagram (elastic cable, winch, latches): lock-up within 2 %,
    peak tension within 5 %, the cable never slack (issue bounds; tolerances here nearer what was measured)."""
    run = simulate_full(unit, deploy.reel_command(model), model.fold_stowed)
    opt_peak = float(deploy.sample(model, 2000)["tension"].max())
    dep = run.deploying()
    # the replay locks off the optimum's time by what the optimum leaves out: the latch engages within engage_angle of
    # the straight chord (engage / s'(T) early), the elastic cable stretches by dT U / EA more at lock than stowed (that
    # much more reel, late by it over the reel speed), and the event falls on a plant step: 17.5 + 15.7 + 10 ms = 43 ms
    # (0.14 %). Measured +9.2 ms (+0.03 %).
    assert abs(run.lockup_time - deploy.duration) <= _lockup_allowance(model, deploy)
    # Model-difference bounds: the replay's step error is about 0.02 % (+0.28 % / +0.30 % at 5 / 10 ms); the rest is
    # the reduced model against the SAP plant, accepted within 2 % (peak) and above 0.5 N (slack-free, 0.87 N).
    assert float(run.tension_max[dep].max()) == pytest.approx(opt_peak, rel=0.02)  # measured +0.3 %
    # the optimum rides T_min = 1 N; measured 0.87 N (0.33 N with a cubic through speed samples, 0 with the collocation's
    # cubic path instead of the motion under the tension)
    assert float(run.tension[dep].min()) > 0.5
    assert 0.0 < run.lockup_shock_N < 100.0 and run.max_closure_residual_m < 1e-4


def test_infeasible_limits_name_the_limit(model):
    with pytest.raises(InputError, match="max-tension") as e:
        limits(model, max_tension=10.0)  # below the springs' lock-up tension (25.7 N)
    assert "springs" in str(e.value)
    with pytest.raises(InputError, match="min-tension"):
        limits(model, min_tension=0.0)
    with pytest.raises(InputError, match="min-tension"):
        limits(model, min_tension=9.0, stow=True)  # above the stowed spring-equilibrium tension (8.6 N)
    assert math.isfinite(limits(model).max_tension)


def test_ring_mass_per_cable_is_the_plants_kinetic_energy():
    """A ring's reduced m(s) (J^T M J, J through the plant's joints incl. the floating posts) against the effective mass
    per cable from the bodies' exact velocities (deployment.loop.mass_along_cable, no joint map): two routes to one number.
    Without the posts' floating joints in RingPlant.v_from_geometry the ring had 1/60 of its mass per cable."""
    from tsdtm_drake.deployment.loop import mass_along_cable
    from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, path_unit

    ring = Mechanism(RingSpec(units=3, aperture=8.0))
    red = reduced_model(ring, nodes=5)
    t = red.table  # node 0 is s = 0 (stowed); the tabulated values, not the (coarse) fits
    assert t.s[0] == 0.0
    per_cable = float(t.m[0] / (ring.n_units * t.dell[0] ** 2))
    em = mass_along_cable(ring, 0.0)
    # The routes pose the ring apart: the table's solve_fold stops within 1e-10 rad of the stowed fold (its tolerance,
    # deployment/path.py), mass_along_cable takes the stowed scissor angle (brentq, xtol 1e-13). That scissor-angle offset,
    # 1e-10 / |dfold/dtheta|, times the mass's slope d ln m / dtheta (one-sided difference, 1e-5 of the stroke), plus the
    # rounding of the two sums over the plant's velocities (nv eps): 8e-10 here. Measured 1e-16 (both land on one pose).
    unit = ring.unit
    stroke = unit.deployed_theta - unit.stowed_theta
    cfg0 = unit.config(0.0)
    one = path_unit(ring)
    folds, dfold = fold_and_rate(one, cfg0, unit.tangent(cfg0), path_hinges(one))
    slope = abs(mass_along_cable(ring, 1e-5) / em - 1) / (1e-5 * stroke)  # measured 11.8 per rad
    bound = slope * (1e-10 / abs(float(dfold[int(np.argmax(folds))])) + 1e-13) + red.plant.plant.num_velocities() * np.finfo(float).eps
    assert per_cable == pytest.approx(em, rel=bound)
