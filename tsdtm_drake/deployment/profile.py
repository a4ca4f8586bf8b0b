"""The reel profile: the winch's speed cap along the stroke, a function of the per-unit cable length that the supervisor
follows while deploying and stowing (docs/deployment.md, "Motion profile" and "The lock-up approach").

Two limits (three for a stationary cable), all from the closed-loop geometry and the data (deployment.json simulation):

* the post-speed cap: no post (of the whole ring, relative to post 0 at the spacecraft) faster than max_post_speed_m_s;
* the lock-up approach: the chords close at most at lockup_speed_rad_s when their latches engage. The fold rate there
  is the reel speed times the closed loop's |dfold/dl| at the dead centre (finite: both rates diverge like
  (theta_d - theta)^-1/2), so the reel speed at lock-up is at most v_lock = (1 - m) lockup_speed / |dfold/dl|, m the
  data's lockup_approach_margin (the simulated chords follow the geometry's velocities within the velocity
  cross-check's bound; aimed at the limit itself a chord closed 2.2 % above it). Where the
  commanded speed is faster the profile decelerates to v_lock over the last (speed - v_lock) ramp_s of cable,
  v <= v_lock + (l - l_lock) / ramp_s: the speed falls with the sequence's ramp time as its time constant (deceleration
  v / ramp_s, below the 1.5 v / ramp_s peak of a ramp_s S-curve from v to rest), so the cables' tension changes by the
  structure's mass along them times that, a fraction of a newton.
* the stationary cable's approach, for a topology whose cable length is stationary at the dead centre
  (`cable.lock_fold_deg`, the single ring's diagonal): |dfold/dl| diverges there, so v_lock would be 0. The folds then
  follow the reel through the cable's stretch against the springs, which stays finite: the cap holds that quasi-static
  closing speed to (1 - m) lockup_speed + fold / ramp_s (stationary_approach). Without it the reel ran into the dead
  centre at full speed and the single ring's knees latched at 0.58 rad/s (docs/single_ring.md).
"""

from __future__ import annotations

import math

import numpy as np

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.loop import closed_loop, springs_along_cable, unit_cable_length
from tsdtm_drake.deployment.path import solve_fold, stowed_fold
from tsdtm_drake.model.mechanism import Mechanism

APPROACH_SAMPLES = 16  # profile points over the lock-up approach (the cap is linear in l there: points only bound its interpolation)
STATIONARY_SAMPLES = 96  # folds of the stationary cable's approach, geometric from the lock fold to stowed


def lock_up_fold_per_length(mech: Mechanism, cfg: DeploymentConfig) -> float:
    """The chords' largest |dfold/dl| at lock-up (rad per m of one unit's cable), the exact tangent DEAD_CENTRE_OFFSET short
    of the dead centre (loop.closed_loop)."""
    return float(np.max(np.abs(springs_along_cable(mech, cfg, *closed_loop(mech, 1.0))[1])))


def lock_up_reel_speed(mech: Mechanism, cfg: DeploymentConfig) -> float:
    """v_lock (m/s): the reel speed at which the chords reach straight at the lock-up speed limit less the approach's
    margin (module docstring)."""
    seq = cfg.sequence
    return (1.0 - seq.lockup_approach_margin) * seq.lockup_speed / lock_up_fold_per_length(mech, cfg)


def speed_profile(mech: Mechanism, cfg: DeploymentConfig, speed: float, samples: int = 81) -> tuple[np.ndarray, np.ndarray]:
    """(per-unit cable length ascending, reel-speed cap): `speed`, limited so no post moves faster than max_post_speed and
    the chords engage at most at the lock-up speed limit (module docstring).

    The post cap is sampled on a grid of the stroke (a motion profile the winch follows, piecewise linear), not a
    derivative; the lock-up approach adds APPROACH_SAMPLES points where it binds."""
    vmax = cfg.sequence.max_post_speed
    posts = [name for name, b in mech.bodies.items() if b.kind == "post"]
    cfgs = [mech.unit.config(x) for x in np.linspace(0.0, 1.0, samples)]
    lengths = np.array([unit_cable_length(mech, c) for c in cfgs])
    poses = [mech.poses(c) for c in cfgs]
    cap = []
    for k in range(samples):
        a, b = (k - 1, k) if k else (0, 1)  # backward difference (forward at the stowed end)
        dl = abs(lengths[b] - lengths[a])
        dp = max(float(np.linalg.norm(poses[b][p].p - poses[a][p].p)) for p in posts)
        cap.append(min(speed, vmax * dl / dp) if dp > 0 else speed)
    order = np.argsort(lengths)
    lengths, cap = lengths[order], np.array(cap)[order]
    if mech.unit.topo["cable"].get("lock_fold_deg") is not None:
        # a cable whose length is stationary at the dead centre (the single ring's diagonal, docs/single_ring.md): the
        # reel sets the closing speed through the cable's stretch against the springs, not through the geometry alone
        return with_stationary_lock_up_approach(lengths, cap, *stationary_approach(mech, cfg))
    return with_lock_up_approach(lengths, cap, lock_up_reel_speed(mech, cfg), cfg.sequence.ramp)


def stationary_approach(mech: Mechanism, cfg: DeploymentConfig, samples: int = STATIONARY_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """(per-unit cable path length ascending, reel-speed cap) for a cable whose length is stationary at the dead centre:
    the quasi-static closing speed of the folds held at (1 - m) lockup_speed_rad_s (module docstring).

    At a fold delta the cable holds the springs with the virtual-work tension T(delta) (loop.springs_along_cable) on
    its stretch, T = EA (l + R - U) / U (rope.py; l the path length, R the routing, U the free length), so the reel
    has wound in -U(delta) = -EA (l + R) / (EA + T). The fold's rate per metre of reel is 1 / |dU/ddelta|: the
    geometry's |dl/ddelta| where the fold is large, the stretch's |dT/ddelta| / k near the dead centre (there |dl/ddelta|
    goes to 0 and T grows as 1/delta), finite everywhere, largest between. The cap v <= ((1 - m) w_lock + delta / ramp_s) |dU/ddelta|
    (the closing speed falls to the limit with the ramp time as its time constant, as the reel's does in
    with_lock_up_approach) is taken on each interval of a geometric grid of the fold from the lock fold (`cable.lock_fold_deg`) to stowed,
    sampled (a motion profile the winch follows, piecewise linear) as the post cap is."""
    seq, c = cfg.sequence, cfg.cable
    lock = math.radians(float(mech.unit.topo["cable"]["lock_fold_deg"]))
    folds = np.geomspace(lock, stowed_fold(mech), samples)
    lengths, free = [], []
    for d in folds:
        ucfg, rates = solve_fold(mech, float(d))
        tension = springs_along_cable(mech, cfg, ucfg, rates)[0]
        length = unit_cable_length(mech, ucfg)
        lengths.append(length)
        free.append(c.axial_stiffness * (length + c.routing_length) / (c.axial_stiffness + tension))
    lengths, free = np.array(lengths), np.array(free)
    per_fold = np.abs(np.diff(free)) / np.diff(folds)  # m of reel per rad of fold on each interval
    # the folds' closing speed falls to the limit with the sequence's ramp time as its time constant (as
    # with_lock_up_approach's reel speed): w <= (1 - m) w_lock + delta / ramp_s, delta the interval's smaller fold
    cap = ((1.0 - seq.lockup_approach_margin) * seq.lockup_speed + folds[:-1] / seq.ramp) * per_fold
    # each interval's cap at both its ends: the smaller where two meet
    return lengths, np.minimum(np.append(cap, np.inf), np.insert(cap, 0, np.inf))


def with_stationary_lock_up_approach(lengths: np.ndarray, cap: np.ndarray, l_app: np.ndarray, v_app: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reel profile (lengths ascending, cap) capped by the stationary cable's approach (stationary_approach) where
    that is lower, on the union of both grids; the approach's grid ends at the lock fold, where the profile keeps it."""
    merged = np.union1d(lengths, l_app)
    return merged, np.minimum(np.interp(merged, lengths, cap), np.interp(merged, l_app, v_app))


def with_lock_up_approach(lengths: np.ndarray, cap: np.ndarray, v_lock: float, ramp: float) -> tuple[np.ndarray, np.ndarray]:
    """A reel profile (lengths ascending from lock-up at lengths[0], cap) that decelerates to `v_lock` at lock-up:
    v <= v_lock + (l - l_lock) / ramp, with APPROACH_SAMPLES points where that binds (module docstring)."""
    if v_lock >= float(np.max(cap)):  # the approach never binds: the post cap's profile as it is
        return lengths, cap
    l_lock = float(lengths[0])
    extra = l_lock + (float(np.max(cap)) - v_lock) * ramp * np.linspace(0.0, 1.0, APPROACH_SAMPLES + 1)[1:]
    merged = np.union1d(lengths, extra[extra < lengths[-1]])
    return merged, np.minimum(np.interp(merged, lengths, cap), v_lock + (merged - l_lock) / ramp)
