"""The double-ring truss (model/families/double_ring.py) deployed by the project's deployment machinery: its Drake plant
(multibody/double_ring.py, with a SAP weld latch at every scissor pivot), the RopeActuator's cables on one winch
(deployment/rope.py), the pivot springs and dampers as a force system (multibody/double_ring.PivotSprings) and the
DeploymentSupervisor (deployment/supervisor.py), in one Diagram simulated by run.simulate: the supervisor's events and
the latch monitor run through the Simulator, as for the planar families.

Cables (data/units/spatial/double_ring.json "cable"): one per bay, on the outer vertical at the bay's first corner, from
the top hub OT down to the bottom hub OB, all on one drum; the module (--units 1, one bay) has one. A cable's length is
the outer ring's height L_o sin(theta), so reeling in deploys. Everything the sequence needs from the geometry
(`drive_plan`) is exact in the closed form: the cable length and its theta-derivative, the pivots' openings and theirs,
the structure's mass along the cables (the plant's mass matrix on the closed form's exact velocity), and from them
the quasi-static tension (virtual work of the pivot springs), the reel profile (post-speed cap on the hubs' exact
speeds relative to the welded base hub, and profile.with_lock_up_approach at the pivots' closing rate) and the cable
response table (rope.CableResponse: the implicit cable and the explicit cable's step limit).

Sized for the design, from the family's data: the pivot springs' preload stowed (`spring_torques`: the quasi-static
tension covers tension_margin x the reel's acceleration force on the mass along each cable), the soft start
(`soft_start_time`: the S-curve's residual on the structure's mode on its cables within soft_start_residual), and the
winch's tension feed-forward (`family_config`: the family's "winch" keys over deployment.json's).

Sequence (supervisor.py): reel in along the profile; each pivot's latch (a weld at its deployed opening) engages when
its opening is within the latch window of deployed or has passed it; lock-up when all are engaged; slack, hold and, for
a cycle, retension, release and pay out while the pivot springs fold the ring back to stowed. The outcome is a value:
'locked' (or 'stowed' for a cycle), 'stalled' (the winch at its torque limit, its drum all but still, for `stall_s` on end) or 'timeout'.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from pydrake.multibody.plant import ExternallyAppliedSpatialForceMultiplexer
from pydrake.systems.framework import DiagramBuilder, EventStatus, TriggerType
from pydrake.systems.primitives import VectorLogSink
from scipy.optimize import brentq

from tsdtm_drake.config import load_deployment
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import DeploymentPlan, explicit_step_limit, on_steps
from tsdtm_drake.deployment.profile import with_lock_up_approach
from tsdtm_drake.deployment.result import Deployment
from tsdtm_drake.deployment.rope import CableParams, CableResponse, CableRoute, RopeActuator, WinchParams
from tsdtm_drake.deployment.run import simulate
from tsdtm_drake.deployment.supervisor import DeploymentSupervisor, SupervisorTargets
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.multibody.double_ring import DoubleRingModel, PivotGauge, PivotSprings

PROFILE_SAMPLES = 81  # theta points of the reel profile and the response table (as profile.speed_profile's)


@dataclass(frozen=True)
class Drive:
    """The cables' layout and the closed form's numbers along the stroke (theta from deployed to stowed)."""

    ends: tuple[tuple[str, str], ...]  # per cable (hub it starts on, hub it is anchored on)
    theta: np.ndarray  # rad, deployed -> stowed
    length: np.ndarray  # m, one cable's length (all are equal in the closed form)
    dl: np.ndarray  # d length / d theta
    spring_free: np.ndarray  # per pivot, the opening at which its spring is free (the stowed one), rad
    spring_k: np.ndarray  # per pivot, N m/rad
    damping: float  # N m s/rad per pivot
    energy_rate: np.ndarray  # dE/dtheta of the pivot springs, J/rad
    damping_theta: np.ndarray  # sum c (d opening / d theta)^2, N m s/rad
    mass_theta: np.ndarray  # 2 KE / theta'^2 of the whole structure (the plant's mass matrix), kg m^2
    hub_rate: np.ndarray  # max over hubs of |d p / d theta| relative to the base hub, m/rad
    fold_rate: np.ndarray  # max over pivots of |d opening / d theta|
    torque_at_lock: float = math.nan  # N m per pivot, the springs' (spring_torques)
    torque_stowed: float = math.nan  # N m per pivot, their preload stowed

    @property
    def cables(self) -> int:
        return len(self.ends)

    def tension(self) -> np.ndarray:
        """Quasi-static tension per cable holding the pivot springs, by virtual work: T = -dE/dl / cables."""
        return -self.energy_rate / self.dl / self.cables + 0.0  # + 0.0: no negative zero where the springs are free

    def response(self) -> CableResponse:
        """The structure's yield along the cable length, ascending (rope.CableResponse)."""
        order = np.argsort(self.length)
        return CableResponse(self.length[order], (self.dl**2 / self.mass_theta)[order], (self.cables * self.tension())[order],
                             (self.damping_theta / self.dl**2)[order])


def cable_ends(dr: DoubleRing) -> tuple[tuple[str, str], ...]:
    """One cable per bay j from the data's `from` hub to its `to` hub, corners offset by j (the module: its one bay)."""
    spec = dr.data["cable"]
    (n0, j0), (n1, j1) = spec["from"], spec["to"]
    return tuple((dr.hub(n0, j0 + j), dr.hub(n1, j1 + j)) for j in dr.bays)


def drive(dr: DoubleRing, model: DoubleRingModel, plant, sizing: DeploymentConfig | None = None) -> Drive:
    """The closed form's numbers the run needs (exact derivatives; the plant only for its mass matrix), with the pivot
    springs sized for this design (`spring_torques`) on the reel profile of `sizing` (None: deployment.json's)."""
    ends = cable_ends(dr)
    springs = dr.data["cable"]["springs"]
    free = model.opening(dr.stowed_angle)
    c = float(springs["damping_Nms_per_rad"])
    ctx = plant.CreateDefaultContext()
    base = model.base
    rows, df_rows = [], []
    for th in np.linspace(dr.deployed_angle, dr.stowed_angle, PROFILE_SAMPLES):
        th = float(th)
        a, b = ends[0]
        d = dr.hub_position(a, th) - dr.hub_position(b, th)
        length = float(np.linalg.norm(d))
        dl = float(d @ (dr.hub_position(a, th, 1) - dr.hub_position(b, th, 1))) / length
        f, df = model.opening(th), model.opening(th, 1)
        plant.SetPositions(ctx, model.q(plant, th))
        v = model.qdot(plant, th)
        m = float(v @ plant.CalcMassMatrix(ctx) @ v)
        p0 = dr.hub_position(base, th, 1)
        hub = max(float(np.linalg.norm(dr.hub_position(h, th, 1) - p0)) for h in dr.hubs)
        rows.append((th, length, dl, float(np.sum(c * df**2)), m, hub, float(np.max(np.abs(df)))))
        df_rows.append((f, df))
    t = np.array(rows).T
    share = np.array([f / free for f, _ in df_rows])  # per theta and pivot: the opening's share of the stroke, 0 deployed, 1 stowed
    rate = np.array([df for _, df in df_rows])
    # dE/dtheta per N m of torque, with the torque magnitude |tau| = tau_lock (1 - share) + tau_stowed share opposing the opening
    unit = np.sign(free)
    per_lock, per_stowed = -np.sum(unit * (1.0 - share) * rate, axis=1), -np.sum(unit * share * rate, axis=1)
    kin = Drive(ends, t[0], t[1], t[2], free, np.zeros_like(free), c, np.zeros_like(t[0]), t[3], t[4], t[5], t[6])
    tau_lock, tau_stowed = spring_torques(dr, kin, per_lock, per_stowed, DeploymentConfig.load() if sizing is None else sizing)
    # the linear spring through both torques: k (f_free - f) sign(f) with k = (tau_lock - tau_stowed) / |f_stowed|
    k = (tau_lock - tau_stowed) / np.abs(free)
    spring_free = free * tau_lock / (tau_lock - tau_stowed)
    return replace(kin, spring_free=spring_free, spring_k=k, energy_rate=tau_lock * per_lock + tau_stowed * per_stowed,
                   torque_at_lock=tau_lock, torque_stowed=tau_stowed)


def spring_torques(dr: DoubleRing, kin: Drive, per_lock: np.ndarray, per_stowed: np.ndarray, cfg: DeploymentConfig) -> tuple[float, float]:
    """The pivot springs' torque at lock and stowed (N m, per pivot), by the family's rule (data "cable"."springs"): the
    data's torque at lock, and the least stowed torque (preload) with which the quasi-static tension at every point of the
    reel profile is `tension_margin` times the force the reel's acceleration there takes from the structure's mass along
    each cable, m_l v |dv/dl| (the tension the cable loses where the ring does not follow the reel at once: its slow mode
    on the cable, ~8 s stowed on the 25 m / 12-bay ring, is lightly damped). At most the torque at lock (a spring that
    stiffens towards stowed is not built): where the rule asks more, the torque at lock is raised to twice the constant
    torque that would just do, and the preload taken for it (below it, since at that torque a constant spring suffices)."""
    sp = dr.data["cable"]["springs"]
    tau_lock, margin = float(sp["torque_at_lock_Nm"]), float(sp["tension_margin"])
    lengths, speeds = reel_profile(kin, cfg)
    order = np.argsort(kin.length)
    length = kin.length[order]
    m_l = (kin.mass_theta / kin.dl**2 / kin.cables)[order]
    v = np.interp(length, lengths, speeds)
    need = margin * m_l * v * np.abs(np.gradient(v, length))  # N per cable
    per_n_m = -1.0 / kin.dl[order] / kin.cables  # tension per unit dE/dtheta
    a, b = per_n_m * per_stowed[order], per_n_m * per_lock[order]  # tension per N m stowed / at lock
    ok = a > 0

    def preload(lock: float) -> float:
        return max(0.0, float(np.max(np.where(ok, (need - lock * b) / np.where(ok, a, 1.0), 0.0))))

    tau_stowed = preload(tau_lock)
    if tau_stowed >= tau_lock:  # twice the constant torque that would just do: then the preload is below it
        tau_lock = 2.0 * float(np.max(need / (a + b)))
        tau_stowed = preload(tau_lock)
    return tau_lock, tau_stowed


def reel_profile(dv: Drive, cfg: DeploymentConfig) -> tuple[np.ndarray, np.ndarray]:
    """The reel speed along the cable length (ascending): the hubs' post-speed cap, then the lock-up approach."""
    seq = cfg.sequence
    cap = np.minimum(seq.speed, seq.max_post_speed * np.abs(dv.dl) / dv.hub_rate)
    order = np.argsort(dv.length)
    lengths, cap = dv.length[order], cap[order]
    v_lock = (1.0 - seq.lockup_approach_margin) * seq.lockup_speed / float(dv.fold_rate[0] / abs(dv.dl[0]))
    return with_lock_up_approach(lengths, cap, v_lock, seq.ramp)


def s_curve_residual(a: float) -> float:
    """An upper bound on the residual velocity oscillation, as a fraction of the final speed, that the S-curve speed
    ramp v0 (3x^2 - 2x^3), x = t / T, leaves on an undamped oscillator of frequency omega, a = omega T: the ramp's
    acceleration transform |F(a)| = |int_0^1 6x(1 - x) e^(-iax) dx| = |-6 (1 + e^(-ia)) / a^2 - 12i (1 - e^(-ia)) / a^3|
    (by parts) <= 12 / a^2 + 24 / a^3."""
    return 12.0 / a**2 + 24.0 / a**3


def soft_start_time(omega: float, residual: float) -> float:
    """The shortest S-curve soft start (s) whose residual bound (`s_curve_residual`) on a mode of omega (rad/s) is
    `residual` (the bound falls monotonically in a)."""
    a = brentq(lambda x: s_curve_residual(x) - residual, 1e-3, 1e6, xtol=1e-12)
    return a / omega


def drive_plan(dr: DoubleRing, model: DoubleRingModel, dv: Drive, cfg: DeploymentConfig) -> DeploymentPlan:
    """The supervisor's numbers (diagram.DeploymentPlan) from the closed form: the reel profile (the hubs' post-speed cap,
    then the lock-up approach at the pivots' closing rate), the quasi-static tensions, the stowed mass per cable, the
    soft start and the length from which the latches are watched."""
    seq = cfg.sequence
    profile = reel_profile(dv, cfg)
    tension = dv.tension()
    m_eff = float(dv.mass_theta[-1] / dv.dl[-1] ** 2 / dv.cables)
    t0 = float(tension[-1])
    v0 = float(np.interp(dv.length[-1], *profile))
    # the soft start as the planar plan's (m_eff a below a fraction of the stowed pretension; springs free at stowed
    # give no pretension to protect), and long enough that it leaves the structure's mode on its cables stowed ringing by
    # at most the family's soft_start_residual of the reel speed (`soft_start_time`)
    start = seq.ramp if t0 <= 0 else max(seq.ramp, 1.5 * v0 * m_eff / (seq.ramp_force_fraction * t0))
    omega = math.sqrt(cfg.cable.axial_stiffness / (float(dv.length[-1]) + cfg.cable.routing_length) / m_eff)
    start = max(start, soft_start_time(omega, float(dr.data["cable"]["soft_start_residual"])))
    watch = math.inf
    opening = lambda th: float(np.max(np.abs(model.opening(th)))) - cfg.latch.watch_angle  # noqa: E731
    if opening(dr.stowed_angle) > 0:
        th = brentq(opening, dr.deployed_angle, dr.stowed_angle, xtol=1e-12)
        a, b = dv.ends[0]
        watch = float(np.linalg.norm(dr.hub_position(a, th) - dr.hub_position(b, th)))
    return DeploymentPlan(float(dv.length[-1]), float(dv.length[0]), profile, t0, float(tension[0]), m_eff, start, watch)


@dataclass
class DoubleRingParts:
    """Handles to the double ring's deployment Diagram (what run.simulate reads of a DeploymentParts)."""

    ring: DoubleRing
    model: DoubleRingModel
    config: DeploymentConfig
    plan: DeploymentPlan
    drive: Drive
    plant: object
    rope: RopeActuator
    springs: PivotSprings
    gauge: PivotGauge
    latches: tuple
    system: object = None  # the Diagram (set once built)
    ports: dict = field(default_factory=dict)

    def port(self, name: str):
        return self.ports[name]

    def set_stowed(self, root) -> None:
        """The closed form's stowed configuration at rest, every latch open."""
        pctx = self.plant.GetMyMutableContextFromRoot(root)
        self.plant.SetPositions(pctx, self.model.q(self.plant, self.ring.stowed_angle))
        self.plant.SetVelocities(pctx, np.zeros(self.plant.num_velocities()))
        for cid in self.latches:
            self.plant.SetConstraintActiveStatus(pctx, cid, False)


def choose_time_step(cfg: DeploymentConfig, dv: Drive) -> float:
    """The data's plant step, or the explicit cable's stable fraction of its limit where that is smaller (step.py's
    rule: explicit_step_fraction x diagram.explicit_step_limit on this structure's mass along the cables)."""
    if cfg.cable.force_model == "implicit":
        return cfg.time_step
    limit = explicit_step_limit(dv.response(), cfg.cable.axial_stiffness, cfg.cable.routing_length, dv.cables)
    return min(cfg.time_step, cfg.cable.explicit_step_fraction * limit)


def family_config(dr: DoubleRing, cfg: DeploymentConfig) -> DeploymentConfig:
    """`cfg` with the family's winch settings (data "winch": the deployment.json winch keys it names) in place."""
    own = {k: v for k, v in dr.data.get("winch", {}).items() if not k.endswith("about")}
    return replace(cfg, winch=replace(cfg.winch, **own))


def build(dr: DoubleRing, cfg: DeploymentConfig, time_step: float | None = None) -> Deployment:
    """The Diagram: plant (latch welds), rope, pivot springs, supervisor and loggers, started stowed by simulate. The
    family's winch settings (`family_config`) apply."""
    cfg = family_config(dr, cfg)
    model = DoubleRingModel(dr)
    probe = model.plant(cfg.time_step)
    dv = drive(dr, model, probe)
    h = choose_time_step(cfg, dv) if time_step is None else float(time_step)
    if not (math.isfinite(h) and h > 0):
        raise InputError("time_step", f"must be > 0 s, got {h:g}")
    plan = drive_plan(dr, model, dv, cfg)
    c, w = cfg.cable, cfg.winch
    response = dv.response()
    implicit = c.force_model == "implicit"
    if not implicit:
        limit = explicit_step_limit(response, c.axial_stiffness, c.routing_length, dv.cables)
        if h > limit:
            raise InputError("time_step", f"{h:g} s: the explicit cable force is stable only below {limit:.4f} s for this ring "
                                          "(omega h < 2 on the structure's mass along the cables)")
    builder = DiagramBuilder()
    plant, latches = model.latched_plant(h)
    builder.AddNamedSystem("plant", plant)
    routes = tuple(CableRoute(tuple((int(plant.GetBodyByName(hub).index()), (0.0, 0.0, 0.0)) for hub in pair), c.routing_length)
                   for pair in dv.ends)  # a hub's frame is the world's at its deployed position: the cable ends at its origin
    free0 = (plan.stowed_length + c.routing_length) / (1 + plan.stowed_tension / c.axial_stiffness)
    winch = WinchParams(w.reel_radius, w.inertia, w.torque_limit, w.speed_limit, w.speed_gain, w.tension_feedforward)
    rope = builder.AddNamedSystem("rope", RopeActuator(routes, CableParams(c.axial_stiffness, c.damping_ratio), winch,
                                                        [free0] * len(routes), h, response if implicit else None))
    gauge = PivotGauge(model, plant)
    springs = builder.AddNamedSystem("pivot_springs", PivotSprings(gauge, dv.spring_k, dv.spring_free, dv.damping))
    for sys in (rope, springs):
        builder.Connect(plant.get_body_poses_output_port(), sys.GetInputPort("body_poses"))
        builder.Connect(plant.get_body_spatial_velocities_output_port(), sys.GetInputPort("body_spatial_velocities"))
    mux = builder.AddNamedSystem("applied_forces", ExternallyAppliedSpatialForceMultiplexer(2))
    builder.Connect(rope.GetOutputPort("spatial_forces"), mux.get_input_port(0))
    builder.Connect(springs.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    targets = SupervisorTargets(plan.profile, plan.start_ramp, plan.lock_tension, plan.stowed_length, plan.watch_length)
    sup = builder.AddNamedSystem("supervisor", DeploymentSupervisor(cfg.sequence, targets, gauge, cfg.latch.engage_window, dv.cables, h))
    ports = {"body_poses": plant.get_body_poses_output_port(), "state": plant.get_state_output_port(),
             **{n: rope.GetOutputPort(n) for n in ("tension", "cable_length", "paid_out_length", "winch_state", "motor_torque")}}
    for name in ("body_poses", "cable_length", "tension", "paid_out_length"):
        builder.Connect(ports[name], sup.GetInputPort(name))
    builder.Connect(sup.GetOutputPort("winch_command"), rope.GetInputPort("speed_command"))
    loggers = {}
    for name, size in (("state", plant.num_multibody_states()), ("cable_length", dv.cables), ("winch", 2), ("motor_torque", 1)):
        loggers[name] = builder.AddNamedSystem(f"log_{name}", VectorLogSink(size, on_steps(cfg.analysis.log_period, h)))
    loggers["tension"] = builder.AddNamedSystem("log_tension", VectorLogSink(dv.cables, {TriggerType.kForced}, 0.0))  # every step (StepLogs)
    for name, log in loggers.items():
        builder.Connect(ports["winch_state" if name == "winch" else name], log.get_input_port())
    parts = DoubleRingParts(dr, model, cfg, plan, dv, plant, rope, springs, gauge, tuple(latches), ports=ports)
    diagram = builder.Build()
    parts.system = diagram
    return Deployment(parts, diagram, sup, loggers)


@dataclass(frozen=True)
class RingDeployment:
    """A double-ring deployment's outcome: status 'locked' / 'stowed' (a cycle done) / 'stalled' / 'timeout', and the
    summary (the planar deploy's keys where they apply)."""

    status: str
    summary: dict

    def __getattr__(self, name: str):
        try:
            return self.__dict__["summary"][name]
        except KeyError:
            raise AttributeError(name) from None

    def as_dict(self) -> dict:
        return {"status": self.status} | asdict(self)["summary"]


STALL_SPEED_FRACTION = 0.01  # a drum slower than this fraction of the commanded speed, at the torque limit, is stalled


def _stall_watch(limit: float, speed: float, hold: float, fired: list):
    """run.simulate's watch: end the run once the motor has stood at its torque limit with the drum turning slower than
    STALL_SPEED_FRACTION of the commanded reel speed for `hold` s on end (a stall)."""

    def make(d, _sim, root):
        rope = d.parts.rope
        rctx = rope.GetMyContextFromRoot(root)
        since = [math.nan]

        def check(context):
            t = context.get_time()
            tau = abs(float(rope.GetOutputPort("motor_torque").Eval(rctx)[0]))
            w = abs(float(rope.GetOutputPort("winch_state").Eval(rctx)[1]))
            if tau < limit * (1 - 1e-9) or w >= STALL_SPEED_FRACTION * speed:
                since[0] = math.nan
                return None
            if math.isnan(since[0]):
                since[0] = t
            elif t - since[0] >= hold:
                fired.append(t)
                return EventStatus.ReachedTermination(rope, "winch stalled at its torque limit")
            return None

        return check

    return make


def _crossing(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """The first time x falls to `level` (linear between samples); nan if it does not."""
    below = np.nonzero(x <= level)[0]
    if not len(below):
        return math.nan
    k = int(below[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (x[k - 1] - level) / (x[k - 1] - x[k]))


def _replay(dep: Deployment, t: np.ndarray, x: np.ndarray, stride: int) -> tuple[float, float, np.ndarray]:
    """From logged plant states (every `stride`-th sample and the last): the largest closure residual (m), the fastest hub
    (m/s; the base hub is welded to the spacecraft) and the pivots' largest opening rate per sample (rad/s)."""
    parts = dep.parts
    plant, model = parts.plant, parts.model
    ctx = plant.CreateDefaultContext()
    hubs = [int(plant.GetBodyByName(h).index()) for h in parts.ring.hubs]
    idx = sorted(set(range(0, len(t), stride)) | {len(t) - 1})
    resid, speed, rate = 0.0, 0.0, np.full(len(t), math.nan)
    for k in idx:
        plant.SetPositionsAndVelocities(ctx, x[:, k])
        resid = max(resid, model.closure_residual(plant, ctx))
        vel = plant.get_body_spatial_velocities_output_port().Eval(ctx)
        speed = max(speed, max(float(np.linalg.norm(vel[i].translational())) for i in hubs))
        g = parts.gauge
        n = g.rotations(plant.get_body_poses_output_port().Eval(ctx))[0][:, :, 2]
        w = np.array([vel[i].rotational() for i in g.b]) - np.array([vel[i].rotational() for i in g.a])
        rate[k] = float(np.max(np.abs(np.sum(w * n, axis=1))))
    return resid, speed, rate


def deploy(dr: DoubleRing, cycle: bool = False, speed: float | None = None, time_step: float | None = None,
           torque_limit: float | None = None, stall_s: float | None = None, config: DeploymentConfig | None = None,
           progress: bool | None = False, replay_samples: int = 400) -> RingDeployment:
    """Reel the module (units = 1) or the ring from stowed to lock-up and hold (cycle: and stow again). `torque_limit`
    (N m): the winch's, in place of the data's; `stall_s`: how long the motor may stand at its limit before the run
    is a stall (None: the sequence's ramp time). Not locking (or stowing) within the sequence's time bound is
    'timeout'. Both are outcomes, not exceptions."""
    cfg = DeploymentConfig.load() if config is None else config
    if speed is not None:
        if not (math.isfinite(speed) and speed > 0):
            raise InputError("speed", f"must be > 0 m/s, got {speed:g}")
        cfg = cfg.with_speed(speed)
    if torque_limit is not None:
        if not (math.isfinite(torque_limit) and torque_limit > 0):
            raise InputError("torque_limit", f"must be > 0 N m, got {torque_limit:g}")
        cfg = replace(cfg, winch=replace(cfg.winch, torque_limit=float(torque_limit)))
    dep = build(dr, cfg, time_step)
    plan, seq = dep.parts.plan, cfg.sequence
    h = dep.parts.plant.time_step()
    bound = (2 if cycle else 1) * (seq.max_time_factor * plan.profile_stroke_time + seq.max_time_margin)
    limit = int(load_deployment()["run_limits"]["max_plant_steps"])
    if bound / h > limit:
        raise InputError("time_step" if time_step is not None else "speed",
                         f"the run's bound of {bound:.0f} s at {h:g} s is {bound / h:.3g} plant steps, over run_limits.max_plant_steps {limit}")
    fired: list = []
    sim = simulate(dep, cycle, progress, watch=_stall_watch(cfg.winch.torque_limit, seq.speed, seq.ramp if stall_s is None else stall_s, fired))
    root, final = sim.root, sim.final
    events = dict(final.events)
    logs = {n: (lg.FindLog(root).sample_times(), lg.FindLog(root).data()) for n, lg in dep.loggers.items()}
    t, lengths = logs["cable_length"]
    tl, tens = logs["tension"]
    lock = events.get("lockup", math.nan)
    stowed = events.get("stowed", math.nan)
    if fired:
        status = "stalled"
    elif math.isnan(lock) or (cycle and math.isnan(stowed)):
        status = "timeout"
    else:
        status = "stowed" if cycle else "locked"
    ts, xs = logs["state"]
    resid, hub_speed, rates = _replay(dep, ts, xs, max(1, len(ts) // replay_samples))
    before = np.nonzero((ts <= lock) & np.isfinite(rates))[0] if math.isfinite(lock) else []
    latch_times = np.array(final.latch_times, dtype=float)
    summary = {
        "deploy_time_s": lock,
        "intermediate_time_s": _crossing(t, np.mean(lengths, axis=0), 0.5 * (plan.stowed_length + plan.deployed_length)),
        "cycle_time_s": stowed,
        "peak_tension_N": float(np.max(tens)) if tens.size else math.nan,
        "peak_tension_deploy_N": float(np.max(tens[:, tl <= lock])) if math.isfinite(lock) else (float(np.max(tens)) if tens.size else math.nan),
        "min_tension_N": float(np.min(tens)) + 0.0 if tens.size else math.nan,
        # the share of the deployment's steps (after the start ramp) on which every cable was slack: the ring ahead of its reel
        "slack_fraction_deploy": _slack_share(tl, tens, plan.start_ramp, lock),
        "latch_spread_s": float(np.nanmax(latch_times) - np.nanmin(latch_times)) if np.isfinite(latch_times).any() else math.nan,
        "engage_speed_rad_s": float(rates[before[-1]]) if len(before) else math.nan,
        "max_closure_residual_m": resid,
        "peak_post_speed_m_s": hub_speed,
        "final_angle_deg": math.degrees(_angle(dr, float(np.mean(dep.parts.port("cable_length").Eval(dep.parts.rope.GetMyContextFromRoot(root)))))),
        "final_tension_N": float(np.mean(tens[:, -1])) + 0.0 if tens.size else math.nan,
    }
    if "release" in events:
        after = (tl >= events["release"]) & (tl <= events["release"] + cfg.analysis.lockup_window)
        summary["release_peak_tension_N"] = float(np.max(tens[:, after]))
    summary |= {
        "speed_m_s": seq.speed, "cable_stroke_m": plan.stroke, "profile_stroke_time_s": plan.profile_stroke_time,
        "constant_speed_stroke_time_s": plan.stroke / seq.speed, "units": dr.units, "ring_units": dr.ring_units,
        "cables": dep.parts.drive.cables, "latches": len(dep.parts.latches),
        "equilibrium_tension_stowed_N": plan.stowed_tension, "equilibrium_tension_lock_N": plan.lock_tension,
        "start_ramp_s": plan.start_ramp, "stowed_effective_mass_per_cable_kg": plan.stowed_effective_mass, "cycle": cycle,
        "torque_limit_Nm": cfg.winch.torque_limit, "tension_feedforward": dep.parts.config.winch.tension_feedforward,
        "spring_torque_at_lock_Nm": dep.parts.drive.torque_at_lock, "spring_torque_stowed_Nm": dep.parts.drive.torque_stowed,
        "events": events,
        "simulated_time_s": root.get_time(), "wall_time_s": sim.wall, "cpu_time_s": sim.cpu, "steps": sim.steps,
        "time_step_s": h, "cable_force": dep.parts.rope.force_model,
    }
    return RingDeployment(status, summary)


def _slack_share(t: np.ndarray, tensions: np.ndarray, start: float, lock: float) -> float:
    """Of the tension samples after the soft start and up to lock-up (or the end), the share with every cable slack."""
    end = lock if math.isfinite(lock) else math.inf
    sel = (t > start) & (t <= end)
    return float(np.mean(np.all(tensions[:, sel] <= 0.0, axis=0))) if sel.any() else math.nan


def _angle(dr: DoubleRing, length: float) -> float:
    """The bars' angle to the ring's plane at a cable length (the outer ring's height L_o sin theta)."""
    return math.asin(max(-1.0, min(1.0, length / dr.lengths["outer"])))


def deploy_module(dr: DoubleRing | None = None, speed: float | None = None, time_step: float | None = None, **kw) -> RingDeployment:
    """One module (units = 1) reeled to lock-up (`deploy`)."""
    dr = DoubleRing(units=1) if dr is None else dr
    return deploy(dr, False, speed, time_step, **kw)
