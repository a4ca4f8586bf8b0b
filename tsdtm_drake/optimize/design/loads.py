"""The deployment loads of one design (D, deployed angle, N): a reduced model of its deployment cycle, validated against
the full deployment run (analyses/design_loads.py, docs/design.md "Loads per design").

* **peak cable tension over the cycle** = the quasi-static spring-equilibrium tension at lock (virtual work on the
  closed loop at the dead centre, `diagram.equilibrium_tension`: the largest along the stroke, the springs' torque and
  the fold per metre of cable both largest there) plus the re-tension overshoot. Before the latches are released the
  winch reels the slack back in at retension_speed_fraction x speed against the latched ring and stops once every cable
  carries the tension at lock; the supervisor reads the tension at the plant's steps and the stop takes effect one
  step after it is seen, so the cable is reeled at most two steps past the target: 2 k_c v h, k_c = EA / (l + U) the
  cable's stiffness at lock and h the design's own plant step (deployment/step.choose_step).
* **lock-up shock**: design.json's load_case figure, not per design. With the rigid latch the shock is a one-step
  impulse (larger at a smaller step, docs/deployment.md) and its value follows no reduced quantity: the 12-unit ring's
  unit has the same mass along its cable and the same fold rate at lock at 40 and 50 deg (0.318 kg, 0.0468 rad/s)
  and 20.8 N against 12.2 N of shock.

Everything is evaluated on the unit cut from the ring (as deployment/path.path_unit), which has the ring's mass along
each cable, tension at lock and plant step: with shared collars every unit moves alike. The loads depend on the
geometry and N only (the deployment model's baseline tubes, as `tsdtm deploy` of that geometry), not on the sizing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import equilibrium_tension, unit_cable_length
from tsdtm_drake.deployment.step import choose_step
from tsdtm_drake.model.mechanism import Mechanism, RingSpec


@dataclass(frozen=True)
class DeploymentLoads:
    """The deployment loads of one geometry (module docstring); every member takes tension + shock in compression."""

    units: int
    aperture_m: float
    deployed_angle_deg: float
    model: str  # "per-design" (the reduced model) | "fixed" (design.json's tension)
    lock_tension_N: float  # quasi-static, at lock
    retension_overshoot_N: float  # 2 k_c v h
    peak_cable_tension_N: float
    lock_up_shock_N: float  # design.json's
    time_step_s: float  # the design's plant step the overshoot is taken at
    step_binding: str

    @property
    def deployment_N(self) -> float:
        return self.peak_cable_tension_N + self.lock_up_shock_N

    def as_dict(self) -> dict:
        return {"model": self.model, "units": self.units, "aperture_m": self.aperture_m, "deployed_angle_deg": self.deployed_angle_deg,
                "peak_cable_tension_N": self.peak_cable_tension_N, "lock_tension_N": self.lock_tension_N,
                "retension_overshoot_N": self.retension_overshoot_N, "lock_up_shock_N": self.lock_up_shock_N,
                "lock_up_shock_source": "design.json load_case (not per design)", "deployment_N": self.deployment_N,
                "time_step_s": self.time_step_s, "step_binding": self.step_binding}


def reduced_loads(spec: RingSpec, tension_model: str, fixed_tension: float, shock: float,
                  dep: DeploymentConfig | None = None) -> DeploymentLoads:
    """The deployment loads of `spec`'s geometry: the reduced model (tension_model "per-design") or the fixed tension."""
    dep = DeploymentConfig.load() if dep is None else dep
    return _reduced(spec, tension_model, float(fixed_tension), float(shock), dep)


@lru_cache(maxsize=256)
def _reduced(spec: RingSpec, tension_model: str, fixed_tension: float, shock: float, dep: DeploymentConfig) -> DeploymentLoads:
    unit = Mechanism(replace(spec, units=1, ring_units=spec.units))  # path_unit's cut, without building the ring
    step = choose_step(unit, dep)
    t_lock = equilibrium_tension(unit, dep, 1.0)
    c, seq = dep.cable, dep.sequence
    k_cable = c.axial_stiffness / (unit_cable_length(unit, unit.unit.config(1.0)) + c.routing_length)
    over = 2.0 * k_cable * seq.retension_speed_fraction * seq.speed * step.time_step
    peak = t_lock + over if tension_model == "per-design" else fixed_tension
    return DeploymentLoads(spec.units, spec.aperture, math.degrees(spec.deployed_angle), tension_model, t_lock, over, peak, shock,
                           step.time_step, step.binding)


def design_loads(spec: RingSpec, aperture: float, angle: float, load_case, dep: DeploymentConfig | None = None) -> DeploymentLoads:
    """reduced_loads of `spec` at D = aperture (m) and deployed angle `angle` (rad), with design.json's load case."""
    return reduced_loads(replace(spec, aperture=float(aperture), deployed_angle=float(angle)), load_case.tension_model,
                         load_case.peak_cable_tension_N, load_case.lock_up_shock_N, dep)
