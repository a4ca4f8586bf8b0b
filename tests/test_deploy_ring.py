"""A 3-unit ring deploys dynamically to lock-up: shared collars and posts, one drum, synchronised latches."""

import math

import numpy as np
import pytest

from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

# a 6 m ring (the small end of the design range; units about the size of the 25 m / 12-unit ring's) at the winch's
# speed limit, 0.2 m/s: the post-speed cap binds near stowed either way; lock-up after ~30 s instead of ~145 s at 25 m
APERTURE, SPEED = 6.0, 0.2


@pytest.fixture(scope="module")
def ring():
    dep = build_deployment(Mechanism(RingSpec(units=3, aperture=APERTURE)), speed=SPEED)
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


def test_ring_post_speed_cap_and_closure(ring):
    dep, res = ring
    assert res.summary["peak_post_speed_m_s"] < 1.02 * dep.config.sequence.max_post_speed
    # a closure error d on the shortest link tilts it by d / L, below the latch's engage angle (0.05 deg); measured 2.7e-6 m
    shortest = min(dep.mech.unit.link_lengths[k] for k in dep.mech.unit.active_links)
    assert res.summary["max_closure_residual_m"] < dep.config.latch.engage_angle * shortest
    assert res.events["lockup"] < 1.2 * dep.plan.profile_stroke_time  # measured 29.8 s against a 27.7 s profile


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
