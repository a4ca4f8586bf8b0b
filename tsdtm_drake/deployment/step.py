"""The bulk plant step of a deployment run, chosen from the design (docs/deployment.md, "The plant step per design").

The stiffest mode the step must carry is the cables' axial stiffness on the structure's mass along them: with the
explicit cable force (the tension and the rope's damping at the step's start) it is stable only while
omega h < 2 (sqrt(1 + zeta^2) - zeta), omega^2 = EA / (l + U) / m_l over the mass m_l along each cable and zeta the
rope's damping on it (`explicit_stability_limit`; `diagram.explicit_step_limit`, which refuses a given step, is its
undamped 2 / omega). That mass shrinks with the unit: 0.32 kg per unit for the 12-unit 25 m ring, 0.20 kg for the
24-unit one, 0.12 kg for the 24-unit 10 m ring; its limit (10.7 ms at 40 deg, 7.8 ms, 5.8 ms) falls below the data's
10 ms step, where such a design's cable tension rings up (one unit of the 24-unit ring at 40 deg: 444 N against
51 N quasi-static, its chord through the dead centre, 2.8 mm closure residual). So the step is not one constant: it
is the data's step (deployment.json simulation.time_step_s) or, where that is too coarse for the design,
cable.explicit_step_fraction of the limit.

The second limit is the dead centre: the latch engages when a chord hinge is within the active latch model's
engagement window of straight (latch.engage_window: the weld's engage_angle) or its fold changed sign since the last
step (supervisor.py). A chord that moves more than that window in one step crosses straight between two steps, past the
closed loop's dead centre, where the closures yield (one unit of the 24-unit ring at 40 deg, 10 m: 1.5 windows per step
at 5.6 ms, 1.8 mm closure residual and 860 N joint reaction; 1.0 at 3.8 ms: 2.8e-6 m, 119 N). The compliant pawl's
window is 0 (it engages at its stop, on the sign change: latch.compliant_engage_angle), so it always engages past
straight, by at most one step's fold; there the travel allowed per step is the pawl's own deflection under the load it
holds, the springs' torque at lock over k_theta (0.075 deg for the default pawl), so that the engagement step's
over-centre travel does not load the pawl beyond its held load (`dead_centre_window`). The step is at most that window
over the fold rate at lock-up at the commanded speed under the post cap (`lock_up_fold_rate`; with the weld's window:
18.6 ms for the 12-unit 25 m ring, 9.4 ms for the 24-unit one, 3.8 ms for the
24-unit 10 m ring). The reel profile's lock-up approach (profile.py) brings the chords to straight more slowly still
where that rate exceeds the lock-up speed limit, but the step keeps this limit: over the slower rate the explicit
cable's limit binds instead, and at 0.95 of it those small units leave the closed loop near lock-up (one unit of the
12-unit ring at 6 m, 40 deg, at 5.81 ms: 4.8e-4 m closure residual, 285 N peak tension against 107 N at lock; at its
4.47 ms dead-centre step: 2.9e-6 m, 108 N). What the linear cable analysis misses there is not derived (not done).

omega is largest at lock-up: the mass along the cables falls towards it (the chord links alone move the cable there)
and the stiffness rises as the cable shortens. It is computed at lock-up from the mechanism's bodies (their mass
properties and exact velocities along the closed loop), before any plant is built: `cable_frequency`. The run's
builder (run.build_deployment) takes the step from here when none is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.loop import closed_loop, mass_along_cable, require_cable, unit_cable_length, unit_cable_rate
from tsdtm_drake.deployment.profile import lock_up_fold_per_length
from tsdtm_drake.model.mechanism import Mechanism


def cable_frequency(mech: Mechanism, cfg: DeploymentConfig) -> tuple[float, float]:
    """(omega in rad/s, damping ratio) of the cables on the structure's mass along them at lock-up, where omega is largest
    (module docstring): omega^2 = EA / (l + U) / m_l, l one unit's cable path length there and U the routing length; the
    rope's damping c = 2 zeta_c sqrt(k m_drum) (rope.py, m_drum the drum's reflected mass) on that mass is the ratio
    zeta = c / (2 sqrt(k m_l)) = zeta_c sqrt(m_drum / m_l)."""
    c, w = cfg.cable, cfg.winch
    length = unit_cable_length(mech, closed_loop(mech, 1.0)[0])
    m_l = mass_along_cable(mech, 1.0)
    return math.sqrt(c.axial_stiffness / (length + c.routing_length) / m_l), c.damping_ratio * math.sqrt(w.inertia / w.reel_radius**2 / m_l)


def explicit_stability_limit(omega: float, zeta: float) -> float:
    """The largest step at which an explicit spring-damper (omega, zeta) on the plant's semi-implicit Euler step is
    stable: v+ = v - h (omega^2 x + 2 zeta omega v), x+ = x + h v+ has the characteristic polynomial
    z^2 - (2 - 2 zeta omega h - (omega h)^2) z + (1 - 2 zeta omega h), whose roots stay in the unit disc while
    (omega h)^2 + 4 zeta (omega h) < 4: omega h < 2 (sqrt(1 + zeta^2) - zeta) (2 undamped)."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega


def lock_up_fold_rate(mech: Mechanism, cfg: DeploymentConfig) -> float:
    """The chord hinges' largest fold rate (rad/s) at lock-up at the commanded reel speed under the post cap,
    min(speed, max_post_speed dl/dp) from the exact rates, times |dfold/dl| of the closed loop at the dead centre (finite
    there: both rates diverge like (theta_d - theta)^-1/2). The reel profile's lock-up approach (profile.py) slows the
    reel further where this exceeds sequence.lockup_speed; the dead-centre step limit keeps this rate (module docstring)."""
    ucfg, rates = closed_loop(mech, 1.0)
    dl = unit_cable_rate(mech, ucfg, rates)
    vel = mech.body_velocities(ucfg, rates)
    dp = max(float(np.linalg.norm(vel[n][1])) for n, b in mech.bodies.items() if b.kind == "post")
    seq = cfg.sequence
    speed = min(seq.speed, seq.max_post_speed * abs(dl) / dp) if dp > 0 else seq.speed
    return speed * lock_up_fold_per_length(mech, cfg)


def dead_centre_window(cfg: DeploymentConfig) -> float:
    """The fold (rad) a chord may move in one step at lock-up (module docstring): the active latch model's engagement
    window (latch.engage_window), or, where that is 0 (the compliant pawl engaging at its stop), the pawl's deflection
    under the springs' torque at lock, torque_at_lock / k_theta."""
    window = cfg.latch.engage_window
    return window if window > 0.0 else cfg.springs.torque_at_lock / cfg.latch.rotational_stiffness


@dataclass(frozen=True)
class StepChoice:
    """The plant step of a run and why."""

    time_step: float  # s
    binding: str  # "data" (deployment.json's step) | "explicit cable" | "dead centre" (module docstring) | "topology" (cable.time_step_s)
    omega: float  # rad/s, the cables on the structure's mass along them at lock-up
    zeta: float  # the rope's damping ratio on that mass
    stability_limit: float  # s, the explicit cable's (inf for the implicit one)
    dead_centre_limit: float  # s, the latch's dead-centre window (dead_centre_window) over the fold rate at lock-up

    def as_dict(self) -> dict:
        return {"time_step_s": self.time_step, "binding": self.binding, "cable_omega_rad_s": self.omega, "cable_zeta": self.zeta,
                "explicit_stability_limit_s": self.stability_limit, "dead_centre_limit_s": self.dead_centre_limit}


def choose_step(mech: Mechanism, cfg: DeploymentConfig, explicit: bool | None = None) -> StepChoice:
    """The bulk plant step for this design: the smallest of deployment.json's step, cable.explicit_step_fraction of the
    explicit cable's stability limit (explicit cable only) and the dead-centre limit. `explicit` None: the
    configuration's cable force model (a gravity run's cable is explicit whatever the model: pass True)."""
    require_cable(mech)  # a topology without a deployment cable is refused before its cable is measured
    explicit = cfg.cable.force_model == "explicit" if explicit is None else explicit
    omega, zeta = cable_frequency(mech, cfg)
    limit = explicit_stability_limit(omega, zeta) if explicit else math.inf
    dead_centre = dead_centre_window(cfg) / lock_up_fold_rate(mech, cfg)
    candidates = [(cfg.time_step, "data"), (cfg.cable.explicit_step_fraction * limit, "explicit cable"), (dead_centre, "dead centre")]
    h, binding = min(candidates, key=lambda c: c[0])  # ties: the data's step, listed first
    own = mech.unit.topo["cable"].get("time_step_s")  # a topology that names its own step instead (docs/single_ring.md)
    if own is not None:  # still within the explicit cable's stability limit
        h, binding = min([(float(own), "topology"), candidates[1]], key=lambda c: c[0])
    return StepChoice(h, binding, omega, zeta, limit, dead_centre)
