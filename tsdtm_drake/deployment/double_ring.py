"""One double-ring module deployed by its cable (data/units/spatial/double_ring.json "cable") on the Drake plant of
multibody/double_ring.py, to lock-up.

The discrete SAP plant (closing revolutes as ball-constraint pairs) starts at rest in the stowed closed form. The
winch reels the cable in at the data's speed (deployment.json simulation.speed_m_s, reached over ramp_s, linear);
the rope is an axial spring EA / (span + routing length) with damping 2 zeta sqrt(k m) on the module's mass,
pulling only when taut. Its tension is computed from the state at the start of each plant step (deployment.json's
explicit cable force) and applied at the two hubs along the span (the top hub is the base, welded). Lock-up: the
outer ring's height reaches its deployed value (every bar at the deployed angle), where the latches would engage; the
run then stops (the limit switch). The intermediate time is the half-stroke crossing, as for the planar families.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator

from tsdtm_drake.config import load_deployment
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.multibody.double_ring import DoubleRingModel


@dataclass(frozen=True)
class ModuleDeployment:
    status: str  # locked | timeout
    deploy_time_s: float  # lock-up (nan if not reached)
    intermediate_time_s: float  # the cable at half its stroke
    cable_stroke_m: float
    speed_m_s: float
    peak_tension_N: float
    max_closure_residual_m: float  # the closing revolutes' ball points, over the run
    final_angle_deg: float  # the outer bars' angle to the ring's plane when the run stopped
    steps: int

    def as_dict(self) -> dict:
        return asdict(self)


def deploy_module(dr: DoubleRing | None = None, speed: float | None = None, time_step: float | None = None) -> ModuleDeployment:
    """Reel one module (units = 1) from stowed to lock-up; a run that does not lock within the data's time limit is a
    'timeout' outcome, not an exception."""
    dr = DoubleRing(units=1) if dr is None else dr
    dep = load_deployment()
    sim, cab = dep["simulation"], dep["cable"]
    spec = dr.data["cable"]
    v = float(sim["speed_m_s"] if speed is None else speed)
    h = float(spec["time_step_s"] if time_step is None else time_step)
    model = DoubleRingModel(dr)
    plant = model.plant(h)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, model.q(plant, dr.stowed_angle))
    top, bottom = (dr.hub(n, j) for n, j in (spec["from"], spec["to"]))
    b_top, b_bot = plant.GetBodyByName(top), plant.GetBodyByName(bottom)
    span = {t: float(np.linalg.norm(dr.hub_position(top, t) - dr.hub_position(bottom, t))) for t in (dr.stowed_angle, dr.deployed_angle)}
    l0, l_dep = span[dr.stowed_angle], span[dr.deployed_angle]
    stroke = l0 - l_dep
    ea, routing = float(cab["axial_stiffness_EA_N"]), float(cab["routing_length_m"])
    mass = dr.total_mass
    ramp = float(sim["ramp_s"])
    t_max = float(sim["max_time_factor"]) * (stroke / v + ramp) + float(sim["max_time_margin_s"])

    def reeled(t: float) -> float:  # cable reeled in by time t: linear speed ramp over `ramp`, then v
        return 0.5 * v * t * t / ramp if t < ramp else v * (t - 0.5 * ramp)

    springs = spec["springs"]
    pivots = [(a, dr.partners[a.name]) for a in dr.bars if a.name in dr.partners and a.name < dr.partners[a.name].name]
    phi_s = {a.name: model.turn(b.name, dr.stowed_angle) - model.turn(a.name, dr.stowed_angle) for a, b in pivots}
    phi_d = {a.name: model.turn(b.name, dr.deployed_angle) - model.turn(a.name, dr.deployed_angle) for a, b in pivots}
    k_pivot = {n: float(springs["torque_at_lock_Nm"]) / abs(phi_d[n] - phi_s[n]) for n in phi_s}
    c_pivot = float(springs["damping_Nms_per_rad"])
    ref_x = {b.name: model.frame(b.name)[0][:, 0] for b in dr.bars}

    def turn(bar) -> float:  # the bar's rotation about its hinge axis since the deployed reference, from the plant
        x = plant.GetBodyByName(bar.name).EvalPoseInWorld(ctx).rotation().matrix()[:, 0]
        n = dr.axis(bar)
        return math.atan2(float(n @ np.cross(ref_x[bar.name], x)), float(ref_x[bar.name] @ x))

    def spring_forces() -> list[ExternallyAppliedSpatialForce]:
        out = []
        for a, b in pivots:
            n = dr.axis(a)
            phi = turn(b) - turn(a)
            rate = float((plant.GetBodyByName(b.name).EvalSpatialVelocityInWorld(ctx).rotational()
                          - plant.GetBodyByName(a.name).EvalSpatialVelocityInWorld(ctx).rotational()) @ n)
            tau = -(k_pivot[a.name] * (phi - phi_s[a.name]) + c_pivot * rate)  # on b about n: back toward stowed
            for body, sgn in ((b, 1.0), (a, -1.0)):
                f = ExternallyAppliedSpatialForce()
                f.body_index = plant.GetBodyByName(body.name).index()
                f.p_BoBq_B = np.zeros(3)
                f.F_Bq_W = SpatialForce(sgn * tau * n, np.zeros(3))
                out.append(f)
        return out

    simulator = Simulator(plant, ctx)
    port = plant.get_applied_spatial_force_input_port()
    peak, resid, t_half, t_lock = 0.0, 0.0, math.nan, math.nan
    steps, t = 0, 0.0
    while t < t_max:
        X_t, X_b = b_top.EvalPoseInWorld(ctx), b_bot.EvalPoseInWorld(ctx)
        d = X_t.translation() - X_b.translation()  # from the anchor on the bottom hub up to the top hub
        length = float(np.linalg.norm(d))
        u = d / length
        vel = b_bot.EvalSpatialVelocityInWorld(ctx).translational() - b_top.EvalSpatialVelocityInWorld(ctx).translational()
        k = ea / (length + routing)
        c = 2.0 * float(cab["damping_ratio"]) * math.sqrt(k * mass)
        rate = -float(vel @ u)  # d(length)/dt
        stretch = length - (l0 - reeled(t))
        reel_rate = v * min(t / ramp, 1.0)
        tension = max(0.0, k * stretch + c * (rate + reel_rate)) if stretch > 0 else 0.0
        peak = max(peak, tension)
        if math.isnan(t_half) and length <= l0 - 0.5 * stroke:
            t_half = t
        if length <= l_dep:
            t_lock = t
            break
        f = ExternallyAppliedSpatialForce()
        f.body_index = b_bot.index()
        f.p_BoBq_B = np.zeros(3)
        f.F_Bq_W = SpatialForce(np.zeros(3), tension * u)
        port.FixValue(ctx, [f, *spring_forces()])
        t = (steps + 1) * h
        simulator.AdvanceTo(t)
        steps += 1
        if steps % 100 == 0:
            resid = max(resid, model.closure_residual(plant, ctx))
    resid = max(resid, model.closure_residual(plant, ctx))
    H = float(X_t.translation()[2] - X_b.translation()[2])
    angle = math.degrees(math.asin(max(-1.0, min(1.0, H / dr.lengths["outer"]))))
    return ModuleDeployment("locked" if math.isfinite(t_lock) else "timeout", t_lock, t_half, stroke, v, peak, resid, angle, steps)
