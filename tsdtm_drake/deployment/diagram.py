"""The rope-driven deployment plant as a builder helper: plant (+ SceneGraph), hinge springs, latches and the
RopeActuator, added to the caller's DiagramBuilder as one subsystem whose input is the winch command.

`add_deployment` works with the discrete SAP plant (ball-constraint closures, latches as SAP welds or compliant pawls,
`latch.model`) and with a
continuous-time plant (bushing closures, ``time_step=0``; no latches), so a supervisor, a trajectory optimiser or
Linearize can drive the same parts. Loggers and Meshcat are the caller's (`add_standard_loggers` adds the usual
ones). The geometry-derived numbers the sequence needs (stroke, speed profile, soft-start ramp, equilibrium
tensions) are in `DeploymentPlan`, from exact derivatives of the closed loop (UnitLinkage.tangent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForceMultiplexer
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, LeafSystem, OutputPort, TriggerType
from pydrake.systems.primitives import VectorLogSink

from tsdtm_drake.deployment.cable_path import body_points
from tsdtm_drake.deployment.closure import add_compliant_closures, closure_damping, set_closure_params, without_balls
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.latch import LatchLoads, hinge_inertia, latch_damping, set_latch_params
from tsdtm_drake.deployment.loop import closed_loop, mass_along_cable, require_cable, springs_along_cable, two_kinetic_energy, unit_cable_length
from tsdtm_drake.deployment.path import solve_fold, stowed_fold, unit_hinges
from tsdtm_drake.deployment.profile import speed_profile
from tsdtm_drake.deployment.rope import CableParams, CableResponse, CableRoute, RopeActuator, WinchParams
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.couplers import add_couplers, couplings
from tsdtm_drake.multibody.hinges import (
    FoldGauge,
    Hinge,
    LatchSpring,
    add_hinge_springs,
    add_latch_springs,
    add_latch_welds,
)
from tsdtm_drake.multibody.plant import RingPlant, load_plant
from tsdtm_drake.multibody.sdf import generate_sdf, tree_for

# sub-diagram ports the caller may connect or log (plant and rope outputs under one name each)
PLANT_OUTPUTS = {"state": "get_state_output_port", "generalized_acceleration": "get_generalized_acceleration_output_port",
                 "body_poses": "get_body_poses_output_port", "body_spatial_velocities": "get_body_spatial_velocities_output_port",
                 "reaction_forces": "get_reaction_forces_output_port"}
ROPE_OUTPUTS = ("tension", "cable_length", "paid_out_length", "winch_state", "motor_torque", "cable_work")


def equilibrium_tension(mech: Mechanism, cfg: DeploymentConfig, s: float = 0.0) -> float:
    """Quasi-static cable tension holding the hinge springs, by virtual work on the closed-loop geometry:
    T = -dE/dl = sum k (free - fold) dfold/dtheta / (dl/dtheta), with the exact tangent of the closure solve.

    At the dead centre (s = 1) both rates diverge like (theta_d - theta)^-1/2 while their ratio stays finite: it is
    taken loop.DEAD_CENTRE_OFFSET rad short of it, where it has converged to ~1e-5 relative."""
    return springs_along_cable(mech, cfg, *closed_loop(mech, s))[0]


def length_at_fold(mech: Mechanism, fold: float) -> float:
    """Cable length (per unit) of the closed-loop geometry where the largest chord fold is `fold` (rad); the stowed
    length if the stowed fold is already below it."""
    if fold >= stowed_fold(mech):
        return unit_cable_length(mech, mech.unit.config(0.0))
    return unit_cable_length(mech, solve_fold(mech, fold)[0])


def cable_response(mech: Mechanism, cfg: DeploymentConfig, samples: int = 61) -> CableResponse:
    """The structure's yield to its cables along the per-unit cable length (latches open), for the implicit rope:
    the inverse mass along l (2 KE / l'^2 from the mechanism's bodies, loop.two_kinetic_energy), the hinge springs' force N T_eq and the hinge
    dampers' N sum c (dfold/dl)^2, on a grid of the deployment fraction that crowds towards lock-up (where the
    mass along l falls fastest)."""
    rows = []
    for s in np.sin(0.5 * np.pi * np.linspace(0.0, 1.0, samples)):
        ucfg, rates = closed_loop(mech, float(s))
        force, dfold, dl = springs_along_cable(mech, cfg, ucfg, rates)
        rows.append((unit_cable_length(mech, ucfg), dl * dl / two_kinetic_energy(mech, ucfg, rates),
                     mech.n_units * force, mech.n_units * float(np.sum(cfg.springs.damping * dfold**2))))
    table = np.array(sorted(rows))
    return CableResponse(*table.T)


def explicit_step_limit(response: CableResponse, axial_stiffness: float, routing_length: float, cables: int) -> float:
    """The largest plant step at which the explicit cable force is stable: omega h < 2, omega^2 the cables' stiffness
    over the structure's mass along them (all cables move together: N EA/U / m_l), at its largest along the stroke."""
    stiffness = axial_stiffness / (response.length + routing_length)
    return 2.0 / math.sqrt(float(np.max(cables * stiffness * response.inv_mass)))


@dataclass(frozen=True)
class DeploymentPlan:
    """What the sequence needs from the closed-loop geometry, computed once per mechanism and configuration."""

    stowed_length: float  # per-unit cable path length stowed, m
    deployed_length: float
    profile: tuple[np.ndarray, np.ndarray]  # (cable length, reel-speed cap) ascending length
    stowed_tension: float  # N, spring-equilibrium tension stowed
    lock_tension: float  # N, at lock
    stowed_effective_mass: float  # kg per cable
    start_ramp: float  # s, soft start from stowed
    watch_length: float  # m, per-unit cable length from which the latch check runs (fold at cfg.latch.watch_angle)

    @property
    def stroke(self) -> float:
        return self.stowed_length - self.deployed_length

    @property
    def profile_stroke_time(self) -> float:
        lp, vp = self.profile
        return float(np.sum(np.diff(lp) / (0.5 * (vp[1:] + vp[:-1]))))

    def speed_cap(self, length: float) -> float:
        return float(np.interp(length, *self.profile))


def plan_deployment(mech: Mechanism, cfg: DeploymentConfig, profile: tuple[np.ndarray, np.ndarray] | None = None) -> DeploymentPlan:
    """The run's plan; `profile`: speed_profile(mech, cfg, cfg.sequence.speed) if the caller has it (None: computed)."""
    seq = cfg.sequence
    l_stowed, l_deployed = unit_cable_length(mech, mech.unit.config(0.0)), unit_cable_length(mech, mech.unit.config(1.0))
    profile = speed_profile(mech, cfg, seq.speed) if profile is None else profile
    t0 = equilibrium_tension(mech, cfg, 0.0)
    m_eff = mass_along_cable(mech, 0.0)
    v0 = float(np.interp(l_stowed, *profile))
    # S-curve peak acceleration is 1.5 v / ramp; keep m_eff * a below a fraction of the pretension
    start_ramp = max(seq.ramp, 1.5 * v0 * m_eff / (seq.ramp_force_fraction * t0))
    return DeploymentPlan(l_stowed, l_deployed, profile, t0, equilibrium_tension(mech, cfg, 1.0), m_eff, start_ramp,
                          length_at_fold(mech, cfg.latch.watch_angle))


class JointReactions(LeafSystem):
    """The plant's joint reaction forces (translational parts, world-aligned per joint frame) as one vector, for logging."""

    def __init__(self, n_joints: int):
        super().__init__()
        self.n = n_joints
        self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()] * n_joints))
        self.DeclareVectorOutputPort("forces", 3 * n_joints, self._calc)

    def _calc(self, context, output):
        forces = self.get_input_port().Eval(context)
        output.SetFromVector(np.array(list(map(SpatialForce.translational, forces))).ravel())


@dataclass(frozen=True)
class DeploymentParts:
    """Handles to what add_deployment added: the subsystem, its named ports, and the parts inside."""

    mech: Mechanism
    config: DeploymentConfig
    plan: DeploymentPlan
    system: Diagram  # plant + SceneGraph + rope + springs/latches, one subsystem of the caller's builder
    rp: RingPlant
    rope: RopeActuator
    hinges: tuple[Hinge, ...]
    latches: tuple  # per hinge, a SAP weld's constraint id or a compliant latch's pair of ids (empty for a continuous plant)
    body_index: dict[str, int]
    gauge: FoldGauge
    latch_springs: tuple[LatchSpring, ...] = ()  # the compliant latches (empty for welds)
    latch_damping: np.ndarray | None = None  # N m s/rad per hinge, compliant latches: from the plant's inertia along the hinge
    hold_welds: tuple = ()  # compliant latches in a lock-up window: per hinge a weld at the latch's static fold (held_fold)
    closures: tuple = ()  # compliant loop closures (closure.model "compliant"): (id, body A, p_AP, body B, p_BQ) per constraint
    closure_damping: float = 0.0  # N s/m of each compliant closure constraint

    @property
    def plant(self):
        return self.rp.plant

    @property
    def winch_command(self) -> InputPort:
        return self.system.GetInputPort("winch_command")

    def port(self, name: str) -> OutputPort:
        return self.system.GetOutputPort(name)

    def plant_context(self, root):
        return self.rp.plant.GetMyContextFromRoot(root)

    def set_stowed(self, root) -> None:
        """Stowed configuration with the latches open (the cable's free length was set for stowed)."""
        pctx = self.rp.plant.GetMyMutableContextFromRoot(root)
        self.rp.plant.SetPositions(pctx, self.rp.q_from_geometry(0.0))
        for ids in self.latches + self.hold_welds:
            for cid in ids if isinstance(ids, tuple) else (ids,):
                self.rp.plant.SetConstraintActiveStatus(pctx, cid, False)
        if self.latch_springs:
            set_latch_params(self.rp.plant, pctx, list(self.latch_springs), self.config.latch.rotational_stiffness, self.latch_damping)
        if self.closures:
            set_closure_params(self.rp.plant, pctx, list(self.closures), self.config.closure, self.closure_damping)

    def spring_energy(self, fold: np.ndarray) -> np.ndarray:
        sp = self.config.springs
        return np.sum(0.5 * sp.stiffness * (sp.free_angle - np.asarray(fold)) ** 2, axis=-1)


def add_deployment(builder: DiagramBuilder, mech: Mechanism, cfg: DeploymentConfig, time_step: float | None = None,
                   gravity: bool = False, name: str = "deployment_plant", tree: str | None = None,
                   visual_radius: float = 0.0, hold_welds: bool = False, extra_forces=None, profile=None,
                   like: DeploymentParts | None = None) -> DeploymentParts:
    """Add the deployment plant (starting geometry stowed) to `builder`; its input port "winch_command" is the
    reel-in surface speed, m/s. ``time_step=0`` gives the continuous-time plant (bushing closures, no latches).
    ``tree`` picks the kinematic tree decomposition ("single" | "forest"; None = the plant's default for the closure).
    ``visual_radius``: tubes drawn at least this thick (recordings only; the dynamics keep the true radius).
    ``hold_welds`` (compliant latches): also a weld per hinge at the latch's static fold (`held_fold`), for the coarse
    step of the lock-up window (window.py) to hold a rung-down latch with.
    ``extra_forces(inner_builder, rp, hinges, rope)``: adds systems to the plant's builder and returns output ports of
    applied spatial forces, summed with the rope's into the plant (e.g. deployment.friction.add_friction).
    ``time_step`` None: the data's step (run.build_deployment chooses the design's own, deployment/step.py).
    ``profile``: the reel's speed profile if the caller has computed it (plan_deployment).
    ``like``: the parts of a plant built from the same mechanism and configuration but for its step (the lock-up
    window's other Diagram): its plan, cable response and latch damping are taken over, not recomputed (they depend on
    the geometry and the bodies only; most of a 12-unit plant's build)."""
    require_cable(mech)
    dt = cfg.time_step if time_step is None else float(time_step)
    if not (math.isfinite(dt) and dt >= 0):
        raise InputError("time_step", f"must be >= 0, got {dt}")
    if dt == 0 and couplings(mech):
        raise InputError("time_step", "this topology's couplers are SAP constraints: they need a discrete plant (time_step > 0)")
    hs = unit_hinges(mech)
    sp = cfg.springs
    closure = "constraint" if dt > 0 else "bushing"
    compliant = dt > 0 and cfg.closure.model == "compliant"
    spanning = tree_for(mech, closure, tree) if compliant else tree  # the compliant closures' SDF is the balls' without them
    sdf = without_balls(generate_sdf(mech, closure, None, spanning, visual_radius)) if compliant else None
    pins: list = []

    def pre_finalize(plant, inst):
        add_hinge_springs(plant, inst, mech, hs, sp.stiffness, sp.free_angle, sp.damping)
        if dt == 0:
            return []
        if compliant:
            pins.extend(add_compliant_closures(plant, inst, mech, spanning, cfg.closure))
        add_couplers(plant, mech)  # the topology's synchronising gears, if any (SAP constraints, always active)
        if cfg.latch.model == "compliant":
            springs = add_latch_springs(plant, inst, mech, hs, cfg.latch.pawl_radius)
            return springs + (add_latch_welds(plant, inst, mech, hs, held_fold(cfg)) if hold_welds else [])
        return add_latch_welds(plant, inst, mech, hs)

    rp = load_plant(mech, closure, time_step=dt, with_scene_graph=True, gravity=gravity, pre_finalize=pre_finalize,
                    tree=spanning, visual_radius=visual_radius, sdf_text=sdf)
    inner: DiagramBuilder = rp.builder
    plant = rp.plant

    # cables: one per unit along the topology's path, all on one drum, free length set for stowed equilibrium
    routes = []
    for i in range(mech.n_units):
        pts = [(int(rp.body(body).index()), tuple(float(x) for x in p_B)) for body, p_B in body_points(mech, i)]
        routes.append(CableRoute(tuple(pts), cfg.cable.routing_length))
    plan = plan_deployment(mech, cfg, profile) if like is None else like.plan
    c, w = cfg.cable, cfg.winch
    free0 = (plan.stowed_length + c.routing_length) / (1 + plan.stowed_tension / c.axial_stiffness)
    winch = WinchParams(w.reel_radius, w.inertia, w.torque_limit, w.speed_limit, w.speed_gain, w.tension_feedforward)
    # the implicit tension needs the structure's yield along the cables, tabulated without gravity (whose force
    # along the cables the table does not carry): with gravity the force stays explicit. An explicit force beyond the
    # data's (known stable) step is checked against its stability limit, which needs the same table.
    implicit = c.force_model == "implicit" and not gravity
    response = None
    if dt > 0 and (implicit or dt > cfg.time_step):
        response = cable_response(mech, cfg) if like is None or like.rope.response is None else like.rope.response
    if response is not None and not implicit:
        limit = explicit_step_limit(response, c.axial_stiffness, c.routing_length, mech.n_units)
        if dt > limit:
            why = "with --gravity the cable force is explicit" if gravity else "the explicit cable force"
            raise InputError("time_step", f"{dt:g} s: {why} is stable only below {limit:.4f} s for this ring "
                                          f"(omega h < 2 on the structure's mass along the cables); use the implicit cable")
        response = None
    rope = inner.AddNamedSystem("rope", RopeActuator(routes, CableParams(c.axial_stiffness, c.damping_ratio), winch,
                                                     [free0] * len(routes), dt, response))
    inner.Connect(plant.get_body_poses_output_port(), rope.GetInputPort("body_poses"))
    inner.Connect(plant.get_body_spatial_velocities_output_port(), rope.GetInputPort("body_spatial_velocities"))
    extra = [] if extra_forces is None else list(extra_forces(inner, rp, hs, rope))
    if extra:
        mux = inner.AddNamedSystem("applied_forces", ExternallyAppliedSpatialForceMultiplexer(1 + len(extra)))
        for k, port in enumerate([rope.GetOutputPort("spatial_forces"), *extra]):
            inner.Connect(port, mux.get_input_port(k))
        inner.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    else:
        inner.Connect(rope.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    inner.ExportInput(rope.GetInputPort("speed_command"), "winch_command")
    for port_name, getter in PLANT_OUTPUTS.items():
        inner.ExportOutput(getattr(plant, getter)(), port_name)
    for port_name in ROPE_OUTPUTS:
        inner.ExportOutput(rope.GetOutputPort(port_name), port_name)
    inner.ExportOutput(rp.scene_graph.get_query_output_port(), "query_object")
    system = builder.AddNamedSystem(name, inner.Build())
    body_index = rp.body_index
    springs = tuple(s for s in rp.extra if isinstance(s, LatchSpring))
    latches = tuple(s.constraints for s in springs) if springs else tuple(rp.extra)
    welds = tuple(x for x in rp.extra if not isinstance(x, LatchSpring)) if springs else ()
    damping = None
    if springs:
        damping = like.latch_damping if like is not None and like.latch_damping is not None else \
            latch_damping(cfg.latch.rotational_stiffness, hinge_inertia(rp, hs), cfg.latch.damping_ratio)
    return DeploymentParts(mech, cfg, plan, system, rp, rope, tuple(hs), latches, body_index, FoldGauge(hs, body_index), springs, damping,
                           welds, tuple(pins), closure_damping(rp, cfg.closure) if pins else 0.0)


def held_fold(cfg: DeploymentConfig) -> float:
    """The compliant latch's static fold (rad) under the hinge spring alone (cable slack): k_theta f = k (free - f)."""
    sp = cfg.springs
    return sp.stiffness * sp.free_angle / (cfg.latch.rotational_stiffness + sp.stiffness)


def on_steps(period: float, step: float) -> float:
    """`period` rounded to a whole number of plant steps (at least one; a continuous plant keeps it): an event between
    two steps of a discrete plant makes the simulator stop there as well, which costs what a step costs."""
    return step * max(1, round(period / step)) if step > 0 else period


STEP_LOGS = ("tension", "joint_force", "fold_rate", "latch_force")  # logged every plant step on a discrete plant (StepLogs)


def add_standard_loggers(builder: DiagramBuilder, parts: DeploymentParts) -> dict[str, VectorLogSink]:
    """Loggers of the signals the metrics are computed from: state, energies and winch at the log period; tensions
    and joint reactions (peaks, lock-up shock) every plant step (a continuous plant: at the load log period). On a
    discrete plant the every-step loggers (STEP_LOGS) publish when the run's monitor tells them to (`StepLogs`), after the
    latch monitor has applied the latch decision, not on a periodic event: the reaction forces are live output ports, a
    SAP solve from the context's state and parameters, and a periodic publish fires before the monitor, so at a step
    where latches engage it logged the solve of a latch status that no step used (docs/deployment.md, 'The lock-up window')."""
    a = parts.config.analysis
    loggers = {}
    signals = [(n, parts.port(p), a.log_period) for n, p in (("state", "state"), ("vdot", "generalized_acceleration"),
                                                             ("cable_length", "cable_length"), ("paid_out", "paid_out_length"),
                                                             ("winch", "winch_state"), ("motor_torque", "motor_torque"),
                                                             ("cable_work", "cable_work"))]
    if parts.latches:  # reaction forces are the SAP solve's; a continuous plant has none to report
        reactions = builder.AddNamedSystem("joint_reactions", JointReactions(parts.plant.num_joints()))
        builder.Connect(parts.port("reaction_forces"), reactions.get_input_port())
        signals.append(("joint_force", reactions.get_output_port(), a.load_log_period))
        loads = builder.AddNamedSystem("latch_loads", LatchLoads(list(parts.hinges), parts.body_index, list(parts.latch_springs),
                                                                 parts.config.latch.rotational_stiffness, parts.latch_damping))
        builder.Connect(parts.port("body_poses"), loads.GetInputPort("body_poses"))
        builder.Connect(parts.port("body_spatial_velocities"), loads.GetInputPort("body_spatial_velocities"))
        signals.append(("fold_rate", loads.GetOutputPort("fold_rate"), a.load_log_period))
        if parts.latch_springs:  # the weld's constraint force is not reported by the plant
            signals.append(("latch_force", loads.GetOutputPort("latch_force"), a.load_log_period))
    signals.append(("tension", parts.port("tension"), a.load_log_period))
    step = parts.plant.time_step()
    for n, port, period in signals:
        if step > 0 and n in STEP_LOGS:  # every plant step, published by the run's monitor (StepLogs)
            log = builder.AddNamedSystem(f"log_{n}", VectorLogSink(port.size(), {TriggerType.kForced}, 0.0))
        else:
            log = builder.AddNamedSystem(f"log_{n}", VectorLogSink(port.size(), on_steps(period, step)))
        builder.Connect(port, log.get_input_port())
        loggers[n] = log
    return loggers


class StepLogs:
    """Publishes a discrete plant's every-step loggers (STEP_LOGS) in `root`: call it from the Simulator's monitor after
    the latch monitor, with the context's time; it logs once per plant step k (the first monitor call at a time within
    1e-9 relative of k h; the simulator's extra steps at log times a rounding error off the grid are skipped), so each
    sample is the state at k h and the SAP solve of the step from it, with the latch status that step uses."""

    def __init__(self, loggers: dict[str, VectorLogSink], root, step: float):
        self.step = step
        self.logs = [(log, log.GetMyContextFromRoot(root)) for n, log in loggers.items() if n in STEP_LOGS] if step > 0 else []
        self.last: int | None = None

    def __call__(self, t: float) -> None:
        if not self.logs:
            return
        k = round(t / self.step)
        if k == self.last or abs(t - k * self.step) > 1e-9 * max(self.step, abs(t)):
            return
        self.last = k
        for log, ctx in self.logs:
            log.ForcedPublish(ctx)
