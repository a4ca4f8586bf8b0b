"""The deployment loads of one design (D, deployed angle, N): a reduced model of its deployment cycle, validated against
the full deployment run (analyses/design_loads.py, docs/design.md "Loads per design").

* **peak cable tension over the cycle** = the quasi-static spring-equilibrium tension at lock (virtual work on the
  closed loop at the dead centre, `diagram.equilibrium_tension`: the largest along the stroke, the springs' torque and
  the fold per metre of cable both largest there) plus the re-tension overshoot. Before the latches are released the
  winch reels the slack back in at retension_speed_fraction x speed against the latched ring and stops once every cable
  carries the tension at lock; the supervisor reads the tension at the plant's steps and the stop takes effect one
  step after it is seen, so the cable is reeled at most two steps past the target: 2 k_c v h, k_c = EA / (l + U) the
  cable's stiffness at lock and h the design's own plant step (deployment/step.choose_step).
* **lock-up loads** (load_case.lock_up_model "per-design"): a deployment run of the design with the compliant pawl
  (deployment.json latch.model "compliant", engaging at its stop; implicit cable; the lock-up window on at its
  omega_h), from stowed to lock-up and the hold (`lock_up_loads`, 5-12 CPU s). Of its loads, the ones that converge with
  the plant step are taken (docs/design.md, Loads per design): the peak latch load (the pawl's force: the hinge
  springs' torque at lock over the pawl radius once the cable's slack is paid out, plus that pay-out's overshoot), the
  lock-up shock in the cable (`lockup_cable_shock_N`: the tension's rise over the tension at lock while the latches
  engage and ring down) and the peak joint reaction (at lock-up). The joint reactions' own lock-up shock
  (`lockup_shock_N`) is not taken: on the ring it does not converge (the two sets of latches of a ring engage one
  fine step apart at omega h 0.2, and at 0.05 its peak falls in the slack pay-out, docs/deployment.md). With the rigid
  weld (the default deployment) no lock-up load converges, so design.json's lock_up_shock_N stays the "fixed" model.
* **what the members carry**: max(peak cable tension + cable lock-up shock, peak joint reaction), in compression on
  every member (the cable's largest pull, conservatively on every member as before; and a pinned member's axial force
  is at most the reaction at its pins). The latch load is a couple inside the hinge (the pawl against its notch,
  reacting the springs' torque): no member's axial force, reported and not sized against. With lock_up_model "fixed",
  peak cable tension + design.json's lock_up_shock_N.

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
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.deployment.step import choose_step
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

LOCK_UP_MODELS = ("per-design", "fixed")


@dataclass(frozen=True)
class LockUpLoads:
    """The lock-up loads of one geometry from a compliant-latch deployment run of its cut unit (module docstring)."""

    status: str  # "locked" | "failed: <why>" (not locked, or refused: the loads are NaN and the fixed shock is used)
    peak_latch_load_N: float
    cable_shock_N: float  # lockup_cable_shock_N
    joint_reaction_N: float  # peak_joint_force_N, stowed to the end of the hold
    joint_shock_N: float  # lockup_shock_N: reported, not used (not converged on the ring)
    engage_speed_rad_s: float
    held_latch_load_N: float  # the springs' torque at lock over the pawl radius: the quasi-static latch load
    time_step_s: float
    fine_step_s: float
    cpu_time_s: float

    def as_dict(self) -> dict:
        return {"status": self.status, "peak_latch_load_N": self.peak_latch_load_N, "cable_shock_N": self.cable_shock_N,
                "joint_reaction_N": self.joint_reaction_N, "joint_shock_N_not_used": self.joint_shock_N,
                "engage_speed_rad_s": self.engage_speed_rad_s, "held_latch_load_N": self.held_latch_load_N,
                "time_step_s": self.time_step_s, "fine_step_s": self.fine_step_s, "cpu_time_s": self.cpu_time_s,
                "run": "one unit cut from the ring, compliant latch, implicit cable, lock-up window on, stowed to lock-up and hold"}


def lock_up_config(dep: DeploymentConfig) -> DeploymentConfig:
    """The deployment configuration of the lock-up run: dep with the compliant latch, the implicit cable and the window."""
    dep = dep.with_latch("compliant").with_window(True)
    return replace(dep, cable=replace(dep.cable, force_model="implicit"))


def lock_up_loads(spec: RingSpec, dep: DeploymentConfig | None = None) -> LockUpLoads:
    """The lock-up loads of `spec`'s geometry (D, deployed angle, N): a compliant-latch run of its cut unit (cached)."""
    dep = DeploymentConfig.load() if dep is None else dep
    return _lock_up(replace(spec, aperture=round(float(spec.aperture), 12), deployed_angle=round(float(spec.deployed_angle), 12)), dep)


@lru_cache(maxsize=64)
def _lock_up(spec: RingSpec, dep: DeploymentConfig) -> LockUpLoads:
    cfg = lock_up_config(dep)
    unit = Mechanism(replace(spec, units=1, ring_units=spec.units))
    held = dep.springs.torque_at_lock / dep.latch.pawl_radius
    try:
        built = build_deployment(unit, cfg)
        s = run_deployment(built, progress=False, kinematics=False).summary
    except (SolveError, InputError) as err:  # a geometry the deployment cannot run (a result of the candidate, not a bug)
        nan = math.nan
        return LockUpLoads(f"failed: {err}", nan, nan, nan, nan, nan, held, nan, nan, nan)
    return LockUpLoads("locked", float(s["peak_latch_load_N"]), float(s["lockup_cable_shock_N"]), float(s["peak_joint_force_N"]),
                       float(s["lockup_shock_N"]), float(s["engage_speed_rad_s"]), held, float(s["time_step_s"]),
                       float(s.get("fine_step_s") or math.nan), float(s["cpu_time_s"]))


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
    lock_up_shock_N: float  # design.json's: the "fixed" lock-up model's shock on top of the tension
    time_step_s: float  # the design's plant step the overshoot is taken at
    step_binding: str
    lock_up: LockUpLoads | None = None  # the per-design lock-up loads (None: lock_up_model "fixed")

    @property
    def lock_up_source(self) -> str:
        if self.lock_up is None:
            return "fixed: design.json load_case.lock_up_shock_N on top of the peak tension"
        if self.lock_up.status != "locked":
            return f"fixed: design.json load_case.lock_up_shock_N (the design's lock-up run {self.lock_up.status})"
        return "per-design: the design's compliant-latch lock-up run (lock_up_loads)"

    @property
    def deployment_N(self) -> float:
        """The compression every member carries from the deployment (module docstring)."""
        if self.lock_up is None or self.lock_up.status != "locked":
            return self.peak_cable_tension_N + self.lock_up_shock_N
        return max(self.peak_cable_tension_N + self.lock_up.cable_shock_N, self.lock_up.joint_reaction_N)

    def as_dict(self) -> dict:
        out = {"model": self.model, "units": self.units, "aperture_m": self.aperture_m, "deployed_angle_deg": self.deployed_angle_deg,
               "peak_cable_tension_N": self.peak_cable_tension_N, "lock_tension_N": self.lock_tension_N,
               "retension_overshoot_N": self.retension_overshoot_N, "lock_up_source": self.lock_up_source,
               "deployment_N": self.deployment_N, "time_step_s": self.time_step_s, "step_binding": self.step_binding}
        if self.lock_up is None or self.lock_up.status != "locked":
            out["lock_up_shock_N"] = self.lock_up_shock_N
        if self.lock_up is not None:
            out["lock_up"] = self.lock_up.as_dict()
        return out


def reduced_loads(spec: RingSpec, tension_model: str, fixed_tension: float, shock: float,
                  dep: DeploymentConfig | None = None, lock_up_model: str = "fixed") -> DeploymentLoads:
    """The deployment loads of `spec`'s geometry: the reduced model (tension_model "per-design") or the fixed tension, with
    the lock-up loads of the design's compliant-latch run (lock_up_model "per-design") or the fixed shock."""
    if lock_up_model not in LOCK_UP_MODELS:
        raise ValueError(f"lock_up_model must be one of {LOCK_UP_MODELS}, got {lock_up_model!r}")
    dep = DeploymentConfig.load() if dep is None else dep
    loads = _reduced(spec, tension_model, float(fixed_tension), float(shock), dep)
    if lock_up_model == "per-design":
        loads = replace(loads, lock_up=lock_up_loads(spec, dep))
    return loads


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
                         load_case.peak_cable_tension_N, load_case.lock_up_shock_N, dep, load_case.lock_up_model)
