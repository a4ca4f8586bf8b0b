"""A 3-unit ring deploys dynamically to lock-up: shared collars and posts, one drum, synchronised latches."""

import math

import numpy as np
import pytest

from tsdtm_drake.deployment.diagram import unit_cable_length
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

# a 6 m ring (the small end of the design range; units about the size of the 25 m / 12-unit ring's) at the winch's
# speed limit, 0.2 m/s: the post-speed cap binds near stowed either way; lock-up after ~30 s instead of ~145 s at 25 m
APERTURE, SPEED = 6.0, 0.2


def _data_step() -> float:
    from tsdtm_drake.deployment.config import DeploymentConfig

    return DeploymentConfig.load().time_step


@pytest.fixture(scope="module")
def ring():
    # at the data's step, where the lock-up prediction below was measured (this ring's own step at 0.2 m/s is 7.48 ms, the
    # dead-centre limit: deployment/step.py; the prediction's 6.5 ms of unmodelled lag then exceeds the tighter window)
    dep = build_deployment(Mechanism(RingSpec(units=3, aperture=APERTURE)), speed=SPEED, time_step=_data_step())
    return dep, run_deployment(dep, progress=False, kinematics=False)


def test_ring_locks_with_synchronised_latches(ring):
    dep, res = ring
    assert len(dep.parts.latches) == 6
    assert res.summary["latch_spread_s"] < 0.5 * dep.rp.plant.time_step()  # all six in the same step (measured)
    S, t = res.series, res.series["time"]
    hold = (t > res.events["hold"] + 0.5) & (t <= res.events["hold_end"])
    assert hold.any() and np.abs(S["fold"][hold]).max() < dep.config.latch.engage_angle


def test_ring_units_fold_together(ring):
    """Every unit's chords fold alike all the way (one drum, equal cables, cyclic symmetry).

    Folds: within the latch's engage angle of each other at every sample, so that the chords latch together (0.05 deg;
    measured 0.0027 deg). Tensions: equal cables paid out by one drum differ only by their path lengths, so at every
    sample the spread is at most EA dL / L (the rope's hysteresis, 1 % damping, adds to each alike); measured 0.54 of it."""
    dep, res = ring
    S, t = res.series, res.series["time"]
    moving = (t > 2.0) & (t < res.events["lockup"])
    fold = np.abs(S["fold"][moving])
    assert fold.max() > math.radians(30)
    assert np.max(fold.max(axis=1) - fold.min(axis=1)) < dep.config.latch.engage_angle
    tension, path = S["tension"][moving], S["cable_length"][moving]
    stretch_spread = dep.config.cable.axial_stiffness * (path.max(axis=1) - path.min(axis=1)) / path.mean(axis=1)
    assert np.all(tension.max(axis=1) - tension.min(axis=1) <= stretch_spread)


def _profile_time(plan) -> float:
    """The stroke's time at the reel-speed cap, exactly for a cap piecewise linear in the cable length:
    sum dl ln(v1 / v0) / (v1 - v0) (profile_stroke_time is its trapezoid, sum dl / mean v)."""
    lp, vp = plan.profile
    dl, v0, v1 = np.diff(lp), vp[:-1], vp[1:]
    same = np.isclose(v0, v1)
    return float(np.sum(np.where(same, dl / v0, dl * np.log(v1 / np.where(same, 2 * v1, v0)) / np.where(same, 1.0, v1 - v0))))


def test_ring_post_speed_cap_and_closure(ring):
    dep, res = ring
    cfg, plan, S, t = dep.config, dep.plan, res.series, res.series["time"]
    # the cap is set from secants of the post travel over the cable length on 81 samples; between them the local ratio
    # dp/dl is higher, and the cable's stretch rate adds to the reel's: the post speed the cap allows is at most the cap
    # times the local dp/dl (2000 samples) plus the largest stretch rate times dp/dl. Allowance 0.273 m/s (1.09 cap),
    # measured 0.248 m/s (0.991 cap)
    posts = [n for n, b in dep.mech.bodies.items() if b.kind == "post"]
    cfgs = [dep.mech.unit.config(x) for x in np.linspace(0.0, 1.0, 2001)]
    length = np.array([unit_cable_length(dep.mech, c) for c in cfgs])
    poses = [dep.mech.poses(c) for c in cfgs]
    dp = np.array([max(float(np.linalg.norm(b[p].p - a[p].p)) for p in posts) for a, b in zip(poses, poses[1:], strict=False)])
    ratio = dp / np.abs(np.diff(length))
    cap = np.array([plan.speed_cap(x) for x in 0.5 * (length[1:] + length[:-1])])
    moving = (t > 0) & (t <= res.events["lockup"])
    stretch = S["tension"][moving].mean(axis=1) * (S["cable_length"][moving].mean(axis=1) + cfg.cable.routing_length) / cfg.cable.axial_stiffness
    stretch_rate = float(np.max(np.abs(np.diff(stretch) / np.diff(t[moving]))))
    assert res.summary["peak_post_speed_m_s"] <= float(np.max(cap * ratio)) + stretch_rate * float(ratio.max())
    # a closure error d on the shortest link tilts it by d / L, below the latch's engage angle (0.05 deg); measured 2.7e-6 m
    shortest = min(dep.mech.unit.link_lengths[k] for k in dep.mech.unit.active_links)
    assert res.summary["max_closure_residual_m"] < dep.config.latch.engage_angle * shortest
    # lock-up: the profile's time, plus half the S-curve soft start (it runs at S(t / r) of the cap: r / 2 lost), plus the
    # speed loop's deficit (the drum runs sum T r^2 / K behind its command), plus the extra stretch at lock over the last
    # reel speed; within one plant step and the latch's engage window crossed at the closing fold rate. Predicted
    # 27.713 + 2.000 + 0.061 + 0.010 = 29.783 s within 10 + 7.5 ms (closing at 0.116 rad/s), measured 29.80 s (+16.5 ms:
    # signed, the window is 7.5 ms early / 10 ms late, so 6.5 ms is left to what the prediction omits, SAP's first-order step)
    moving = (t > 0) & (t <= res.events["lockup"])
    v = np.minimum(cfg.sequence.speed, np.array([plan.speed_cap(x) for x in S["cable_length"][moving][:, 0]]))
    deficit = float(np.trapezoid(S["tension"][moving].sum(axis=1) * cfg.winch.reel_radius**2 / cfg.winch.speed_gain / v, t[moving]))
    extra_stretch = (plan.lock_tension * (plan.deployed_length + cfg.cable.routing_length)
                     - plan.stowed_tension * (plan.stowed_length + cfg.cable.routing_length)) / cfg.cable.axial_stiffness
    predicted = _profile_time(plan) + plan.start_ramp / 2 + deficit + extra_stretch / plan.profile[1][0]
    before = np.flatnonzero(S["load_time"] < res.events["lockup"])[-1]  # the last load sample (every step) before lock-up
    closing = float(np.min(np.abs(S["fold_rate"][before])))  # rad/s, the slowest chord's closing rate (measured 0.1)
    assert abs(res.events["lockup"] - predicted) <= dep.rp.plant.time_step() + cfg.latch.engage_angle / closing


# ---- the 25 m / 12-unit ring with the implicit cable at four times the default step (docs/deployment.md) ------------
IMPLICIT_STEP = 0.04  # s: the step the implicit cable allows (README, `tsdtm deploy --cable-force implicit --time-step 0.04`)


@pytest.fixture(scope="module")
def ring12():
    """The default ring to lock-up and hold, by the default explicit cable at its 10 ms step and by the implicit cable at
    40 ms (~35 s and ~12 s of CPU, measured)."""
    from dataclasses import replace

    from tsdtm_drake.deployment.config import DeploymentConfig

    mech, cfg = Mechanism(RingSpec()), DeploymentConfig.load()
    ref = build_deployment(mech, cfg)
    implicit = build_deployment(mech, replace(cfg, cable=replace(cfg.cable, force_model="implicit")), time_step=IMPLICIT_STEP)
    return [(dep, run_deployment(dep, progress=False, kinematics=False)) for dep in (ref, implicit)]


@pytest.mark.slow
def test_twelve_unit_ring_locks_and_holds_with_the_implicit_cable(ring12):
    (ref, _), (dep, res) = ring12
    h = dep.rp.plant.time_step()
    assert h == IMPLICIT_STEP > 3 * ref.rp.plant.time_step()  # beyond the explicit cable's limit (12 ms)
    assert "lockup" in res.events and len(dep.parts.latches) == 24
    assert res.summary["latch_spread_s"] < 0.5 * h  # all 24 latches in the same step
    S, t = res.series, res.series["time"]
    hold = (t > res.events["hold"] + 0.5) & (t <= res.events["hold_end"])
    assert hold.any() and S["tension"][hold].max() == 0.0  # slack cable, motor stopped: the latches alone hold the ring
    assert np.abs(S["fold"][hold]).max() < dep.config.latch.engage_angle
    # the closures stay small against what the latches resolve: a closure error d on the shortest link tilts it by d / L,
    # which must stay below the engage angle (0.05 deg: 1.4e-3 m on the 1.66 m links); measured 2.5e-5 m
    shortest = min(dep.mech.unit.link_lengths[k] for k in dep.mech.unit.active_links)
    assert res.summary["max_closure_residual_m"] < dep.config.latch.engage_angle * shortest


@pytest.mark.slow
def test_twelve_unit_ring_implicit_cable_agrees_with_the_explicit_default(ring12):
    """Times: the discrete winch acts on its command one step late and SAP's step is first order, so each run lags the
    commanded motion by at most ~2 steps, the same way: the two differ by <= 2 (h - h0) (measured 0.048 s at the
    intermediate point, interpolated between logs); lock-up is detected at the end of a step in each run, one more
    step each, h + h0 (measured 0.06 s in all). Closure residual: SAP's near-rigid constraint compliance scales with
    h^2, so the residual's observed order log(r / r0) / log(h / h0) is 2 (measured 1.99)."""
    (ref, r0), (dep, res) = ring12
    h, h0 = dep.rp.plant.time_step(), ref.rp.plant.time_step()
    lag = 2 * (h - h0)
    assert abs(res.summary["intermediate_time_s"] - r0.summary["intermediate_time_s"]) <= lag
    assert abs(res.events["lockup"] - r0.events["lockup"]) <= lag + h + h0 + 1e-9
    order = math.log(res.summary["max_closure_residual_m"] / r0.summary["max_closure_residual_m"]) / math.log(h / h0)
    assert order == pytest.approx(2.0, abs=0.25)
