"""The ring's reduced (1-DoF) deployment dynamics along its closed-loop path, from the plant.

With shared collars the ring has mobility 1, so the motion is one coordinate along a fixed path q(s). The
coordinate here is s = delta_stowed - delta: how far the chord hinges have closed (rad), so ds/dt is the
hinges' closing speed, the latch's lock-up speed. The scissor angle is a poor coordinate near lock-up: the
chord hinge is a toggle, its fold grows like sqrt(theta_d - theta) and every rate along theta blows up there,
while along delta the poses stay smooth. Lagrange on the path gives

    m(s) s'' + 1/2 m'(s) s'^2 + V'(s) + c(s) s' = -N T l'(s)

with m = J^T M(q) J from the plant's CalcMassMatrix and the exact tangent J = dq/ds (UnitLinkage.tangent and
Mechanism.body_velocities, divided by d delta/d theta), V' = J^T tau_id(q, 0, 0) and c = -J^T tau_damp(J)
from the plant's inverse dynamics (its hinge-spring bushings, and gravity if on), l the per-unit cable path
and N the number of cables. The tables are fitted by Chebyshev series (smooth, with exact derivatives of the
fit) and evaluated by Clenshaw's recurrence, which is plain arithmetic, so the same code runs on float and
AutoDiffXd for the templated LeafSystems below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.polynomial import chebyshev as C
from pydrake.autodiffutils import AutoDiffXd
from pydrake.multibody.tree import MultibodyForces
from pydrake.symbolic import Expression, Variable
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from tsdtm_drake.config import load_deployment
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.loop import unit_cable_length, unit_cable_rate
from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, path_unit, solve_fold, stowed_fold, unit_hinges
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.hinges import add_hinge_springs
from tsdtm_drake.multibody.plant import RingPlant, load_plant


@dataclass
class Cheb:
    """A Chebyshev series on [a, b]; callable on floats, numpy arrays and AutoDiffXd alike."""

    coef: np.ndarray
    a: float
    b: float

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, degree: int, a: float, b: float) -> Cheb:
        return cls(C.chebfit((2 * np.asarray(x) - (a + b)) / (b - a), y, degree), a, b)

    def __call__(self, x):
        if isinstance(x, (Variable, Expression)):  # Horner in the mapped variable: a tree linear in the degree
            t, out = (2 * x - (self.a + self.b)) / (self.b - self.a), 0.0
            for ck in self._monomial[::-1]:
                out = out * t + ck
            return out
        if isinstance(x, AutoDiffXd):  # chain rule on float evaluations: exact, and ~50x cheaper than AutoDiff Clenshaw
            v = x.value()
            return AutoDiffXd(self._clenshaw(v), self._slope._clenshaw(v) * x.derivatives())
        return self._clenshaw(x)

    def _clenshaw(self, x):
        t = (2 * x - (self.a + self.b)) / (self.b - self.a)
        b1, b2 = 0.0 * t, 0.0 * t
        for ck in self.coef[:0:-1]:
            b1, b2 = 2 * t * b1 - b2 + ck, b1
        return t * b1 - b2 + self.coef[0]

    @cached_property
    def _monomial(self) -> np.ndarray:
        return C.cheb2poly(self.coef)

    @cached_property
    def _slope(self) -> Cheb:
        return self.deriv()

    def deriv(self) -> Cheb:
        return Cheb(C.chebder(self.coef) * 2 / (self.b - self.a), self.a, self.b)


@dataclass
class PathTable:
    """Quantities along the path at the nodes s (rad of fold closed), per unit rate of s."""

    s: np.ndarray
    theta: np.ndarray
    m: np.ndarray  # kg m^2/rad^2, J^T M J
    dV: np.ndarray  # N m/rad, J^T tau_id(q, 0, 0)
    c: np.ndarray  # N m s/rad^2
    ell: np.ndarray  # per-unit cable path, m
    dell: np.ndarray  # m/rad
    post: np.ndarray  # fastest post speed per unit ds/dt, m/rad
    J: np.ndarray  # dq/ds at the nodes (rows)
    q: np.ndarray


@dataclass
class ReducedModel:
    """Fitted reduced dynamics of one mechanism; every function is generic over the scalar type."""

    mech: Mechanism
    table: PathTable
    cables: int
    s_end: float  # s at which the latches engage
    fold_stowed: float
    hardware: dict = field(repr=False)
    degree: int = 24

    def __post_init__(self) -> None:
        t, a, b, d = self.table, 0.0, self.s_end, self.degree
        self.m = Cheb.fit(t.s, t.m, d, a, b)
        self.dm = self.m.deriv()
        self.dV = Cheb.fit(t.s, t.dV, d, a, b)
        self.c = Cheb.fit(t.s, t.c, d, a, b)
        self.ell = Cheb.fit(t.s, t.ell, d, a, b)
        self.dell = self.ell.deriv()
        self.d2ell = self.dell.deriv()
        self.post = Cheb.fit(t.s, t.post, d, a, b)

    @cached_property
    def _d2(self) -> dict[str, Cheb]:
        return {"m": self.dm.deriv(), "dV": self.dV.deriv(), "c": self.c.deriv(), "ell": self.d2ell.deriv(), "post": self.post.deriv()}

    def partials(self, s: float, sd: float, tension: float) -> dict[str, tuple[float, np.ndarray]]:
        """Value and exact gradient wrt (s, s', T) of s'', reel speed, motor torque and post speed (floats): the
        chain rule written out, so the optimiser's constraints cost a few Chebyshev evaluations, not AutoDiff."""
        d2 = self._d2
        m, dm, d2m = self.m(s), self.dm(s), d2["m"](s)
        dV, d2V, c, dc = self.dV(s), d2["dV"](s), self.c(s), d2["c"](s)
        l1, l2, l3 = self.dell(s), self.d2ell(s), d2["ell"](s)
        n = self.cables
        a = (-n * tension * l1 - 0.5 * dm * sd * sd - dV - c * sd) / m
        ga = np.array([(-n * tension * l2 - 0.5 * d2m * sd * sd - d2V - dc * sd - a * dm) / m, (-dm * sd - c) / m, -n * l1 / m])
        ra = -l2 * sd * sd - l1 * a
        gra = np.array([-l3 * sd * sd - l2 * a, -2 * l2 * sd, 0.0]) - l1 * ga
        w = self.winch
        r, mref = w.reel_radius, w.inertia / w.reel_radius**2
        tau = r * (n * tension + mref * ra)
        gtau = r * (np.array([0.0, 0.0, n]) + mref * gra)
        p = self.post(s)
        droop = self.droop
        return {"accel": (a, ga), "reel_speed": (-l1 * sd, np.array([-l2 * sd, -l1, 0.0])), "motor_torque": (tau, gtau),
                "command_speed": (-l1 * sd + droop * tension, np.array([-l2 * sd, -l1, droop])),
                "post_speed": (p * sd, np.array([d2["post"](s) * sd, p, 0.0]))}

    @cached_property
    def winch(self):
        """The winch as the full Diagram reads it (DeploymentConfig from the same deployment data)."""
        return DeploymentConfig.from_dict(self.hardware).winch

    @property
    def droop(self) -> float:
        """The speed loop's droop, m/s of drum speed per N of per-cable tension: the P loop tau = K (w_cmd - w) / r
        holds the drum's load r N T only at w = w_cmd - r^2 N T / K (9 mm/s for 12 cables at 150 N, ~5 % of the
        speed limit; integrated over a few seconds it is more cable than the stretch the tension needs)."""
        return self.winch.reel_radius**2 * self.cables / self.winch.speed_gain

    def accel(self, s, sd, tension):
        """s'' for per-cable tension T."""
        return (-self.cables * tension * self.dell(s) - 0.5 * self.dm(s) * sd * sd - self.dV(s) - self.c(s) * sd) / self.m(s)

    def tension(self, s, sd, sdd):
        """Per-cable tension that produces s'' (inverse dynamics on the path)."""
        return (self.m(s) * sdd + 0.5 * self.dm(s) * sd * sd + self.dV(s) + self.c(s) * sd) / (-self.cables * self.dell(s))

    def reel_speed(self, s, sd):
        """Drum surface speed (reel-in positive) with an inextensible cable, m/s."""
        return -self.dell(s) * sd

    def reel_accel(self, s, sd, sdd):
        return -self.d2ell(s) * sd * sd - self.dell(s) * sdd

    def command_speed(self, s, sd, tension):
        """The speed command that makes the drum run at the reel speed under this load (reel speed + droop), m/s."""
        return self.reel_speed(s, sd) + self.droop * tension

    def motor_torque(self, s, sd, tension):
        """Winch torque for this tension and the drum acceleration it causes (drum and rotor inertia)."""
        r = self.winch.reel_radius
        return r * (self.cables * tension + self.winch.inertia / r**2 * self.reel_accel(s, sd, self.accel(s, sd, tension)))

    def equilibrium_tension(self, s: float) -> float:
        return float(self.dV(s) / (-self.cables * self.dell(s)))

    def theta(self, s: float) -> float:
        return float(np.interp(s, self.table.s, self.table.theta))

    def q(self, s: float, rp: RingPlant) -> np.ndarray:
        """Plant positions at path coordinate s (closure solve at the scissor angle of that fold)."""
        cfg, _ = solve_fold(self.mech, self.fold_stowed - s, self.theta(s))
        return rp.q_from_geometry(cfg)


def _dynamics_plant(mech: Mechanism, params: dict, gravity: bool) -> RingPlant:
    """The deployment plant's tree with the hinge springs and dampers (the latches and closures do not enter)."""
    cfg = DeploymentConfig.from_dict(params)  # the deployment's spring law and step, read as the deployment reads them
    sp = cfg.springs
    hs = unit_hinges(mech)

    def pre_finalize(plant, inst):
        add_hinge_springs(plant, inst, mech, hs, sp.stiffness, sp.free_angle, sp.damping)

    return load_plant(mech, "constraint", time_step=cfg.time_step, gravity=gravity, pre_finalize=pre_finalize)


def _inverse_dynamics(plant, ctx, vdot: np.ndarray) -> np.ndarray:
    """Generalized force for vdot with the plant's own force elements (hinge springs and dampers, gravity) applied."""
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, forces)
    return plant.CalcInverseDynamics(ctx, vdot, forces)


def tabulate(mech: Mechanism, rp: RingPlant, params: dict, nodes: int = 25) -> tuple[PathTable, float, float]:
    """Evaluate m, V', c, l, l', post speed on Chebyshev nodes of s in [0, s_end] (s_end: latch engagement)."""
    one = path_unit(mech)
    hs = path_hinges(one)
    f0 = stowed_fold(mech)
    s_end = f0 - math.radians(float(params["latch"]["engage_angle_deg"]))
    x = 0.5 * s_end * (1 - np.cos(np.pi * np.arange(nodes) / (nodes - 1)))  # Chebyshev-Lobatto nodes
    plant, ctx = rp.plant, rp.plant.CreateDefaultContext()
    unit = mech.unit
    posts = [n for n, b in mech.bodies.items() if b.kind == "post" and n != mech.base_body]
    zero = np.zeros(plant.num_velocities())
    out = {k: [] for k in ("theta", "m", "dV", "c", "ell", "dell", "post", "J", "q")}
    th, dth, prev = unit.stowed_theta, 0.0, 0.0
    for si in x:
        cfg, rates = solve_fold(mech, f0 - si, th + dth * (si - prev))  # predictor along the exact tangent
        th, prev = cfg.theta, si
        folds, dfold = fold_and_rate(one, cfg, rates, hs)
        dth = -1.0 / float(dfold[int(np.argmax(folds))])  # d theta / ds, s = f0 - delta
        vel = mech.body_velocities(cfg, rates)
        J = rp.v_from_geometry(vel) * dth
        q = rp.q_from_geometry(cfg)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, zero)
        M = plant.CalcMassMatrix(ctx)
        tau0 = _inverse_dynamics(plant, ctx, zero)
        plant.SetVelocities(ctx, J)
        # with v = J: tau_id = C(q, J) J - tau_static - tau_damp(J); the bias term removes C J
        tau_v = _inverse_dynamics(plant, ctx, zero) - plant.CalcBiasTerm(ctx)
        length, dlen = unit_cable_length(mech, cfg), unit_cable_rate(mech, cfg, rates)
        out["theta"].append(th)
        out["m"].append(J @ M @ J)
        out["dV"].append(J @ tau0)
        out["c"].append(J @ (tau_v - tau0))
        out["ell"].append(length)
        out["dell"].append(dlen * dth)
        out["post"].append(max((float(np.linalg.norm(vel[p][1])) * abs(dth) for p in posts), default=0.0))
        out["J"].append(J)
        out["q"].append(q)
    table = PathTable(x, *(np.array(out[k]) for k in ("theta", "m", "dV", "c", "ell", "dell", "post", "J", "q")))
    return table, s_end, f0


def reduced_model(mech: Mechanism, gravity: bool = False, nodes: int = 25, degree: int = 24, params: dict | None = None) -> ReducedModel:
    """Tabulate and fit the reduced model of a mechanism from its deployment plant."""
    if "cable" not in mech.unit.topo or "chord_hinges" not in mech.unit.topo:
        raise InputError("unit", f"topology '{mech.spec.topology}' defines no deployment cable or chord hinges")
    params = load_deployment() if params is None else params
    rp = _dynamics_plant(mech, params, gravity)
    table, s_end, f0 = tabulate(mech, rp, params, nodes)
    model = ReducedModel(mech, table, mech.n_units, s_end, f0, params, min(degree, nodes - 1))
    model.plant = rp
    return model


def lift(value: float, grad: np.ndarray, args) -> AutoDiffXd:
    """An AutoDiffXd of value whose derivatives follow from d value/d args (chain rule); args may lack derivatives."""
    ders = [g * x.derivatives() for g, x in zip(grad, args, strict=True) if x.derivatives().size]
    return AutoDiffXd(value, sum(ders[1:], ders[0]) if ders else np.zeros(0))


# ---- systems ---------------------------------------------------------------------------------------------------
@TemplateSystem.define("ReducedDeployment_")
def ReducedDeployment_(T):
    class Impl(LeafSystem_[T]):
        """The reduced dynamics with the per-cable tension as input. State [s, s']; input `tension` (N);
        output `state`. For DirectCollocation (double and AutoDiffXd)."""

        def _construct(self, model: ReducedModel, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.model = model
            self.DeclareVectorInputPort("tension", 1)
            self.DeclareContinuousState(1, 1, 0)
            self.DeclareVectorOutputPort("state", 2, self._out)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            s, sd = context.get_continuous_state_vector().CopyToVector()
            u = self.get_input_port(0).Eval(context)[0]
            if isinstance(s, AutoDiffXd):  # chain rule in floats (exact): Python AutoDiff arithmetic is the slow part
                a, g = self.model.partials(s.value(), sd.value(), u.value())["accel"]
                acc = lift(a, g, (s, sd, u))
            else:
                acc = self.model.accel(s, sd, u)
            derivatives.get_mutable_vector().SetFromVector(np.array([sd, acc]))

        def _out(self, context, output: BasicVector_):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    return Impl


ReducedDeployment = ReducedDeployment_[None]


def _relu(x):
    return x if x > 0 else 0.0 * x


def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


@TemplateSystem.define("ReducedWinchDeployment_", T_list=[float, AutoDiffXd])  # branches (slack cable): no symbolic
def ReducedWinchDeployment_(T):
    class Impl(LeafSystem_[T]):
        """The reduced dynamics driven like the full Diagram: elastic cables (one per unit, the RopeActuator's
        law) on a speed-commanded winch. State [s, s', p] (p: drum surface position); input `speed_command`
        (m/s reel-in); outputs `state` [s, s', p, w] (w: drum speed) and `tension` (per cable).

        The winch's speed loop (tau = K (w_cmd - w) / r on a drum of inertia J) has its pole at K/J = 1e4 1/s,
        four decades above every other rate here; as a state it made the system stiff and the integration
        crawl. It is taken at its quasi-static limit (the drum's inertia, 20 kg at the surface, against the cables'
        pull): the drum runs at the command less the loop's droop under the cable load, w = w_cmd - r^2 N T / K,
        while that torque r N T is within the motor's limit; beyond it the motor saturates, as the full winch's
        clip does: the cables then carry tau_max / (r N) each and the drum runs at whatever speed keeps them there
        (slower than commanded; the stretch relaxes to that tension at EA/U / c, ~1e3 1/s, where the error-controlled
        integrator takes small steps, only while saturated)."""

        def _construct(self, model: ReducedModel, free_length0: float, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.model = model
            self.free_length0 = float(free_length0)
            self.DeclareVectorInputPort("speed_command", 1)
            self.DeclareContinuousState(3)
            self.DeclareVectorOutputPort("state", 4, self._out)
            self.DeclareVectorOutputPort("tension", 1, self._out_tension)
            h = model.hardware
            self.EA, self.zeta, self.routing = h["cable"]["axial_stiffness_EA_N"], h["cable"]["damping_ratio"], h["cable"]["routing_length_m"]
            w = model.winch
            self.r, self.J = w.reel_radius, w.inertia
            self.v_max = w.reel_radius * w.speed_limit
            self.t_sat = w.torque_limit / (w.reel_radius * model.cables)  # per-cable tension at the motor's torque limit

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.free_length0, converter=converter)

        def _tension_and_speed(self, context):
            s, sd, p = context.get_continuous_state_vector().CopyToVector()
            cmd = _clip(self.get_input_port(0).Eval(context)[0], -self.v_max, self.v_max)
            free = self.free_length0 - p
            stiff = self.EA / free
            c = 2.0 * self.zeta * np.sqrt(stiff * self.J / self.r**2)
            droop = self.model.droop  # m/s of drum speed per N of cable tension
            stretch, rate = self.model.ell(s) + self.routing - free, self.model.dell(s) * sd
            # T = k e + c (l' s' + w) with w = cmd - droop T: linear in T while the cable pulls
            raw = (stiff * stretch + c * (rate + cmd)) / (1.0 + c * droop)
            if raw > self.t_sat:  # the loop asks for more than tau_max: the motor holds the tension at its limit
                return self.t_sat + 0.0 * raw, (self.t_sat - stiff * stretch) / c - rate
            tension = _relu(raw)
            return tension, cmd - droop * tension

        def DoCalcTimeDerivatives(self, context, derivatives):
            s, sd, _ = context.get_continuous_state_vector().CopyToVector()
            tension, w = self._tension_and_speed(context)
            derivatives.get_mutable_vector().SetFromVector(np.array([sd, self.model.accel(s, sd, tension), w]))

        def _out(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(np.r_[x, self._tension_and_speed(context)[1]])

        def _out_tension(self, context, output):
            output.SetFromVector(np.array([self._tension_and_speed(context)[0]]))

    return Impl


ReducedWinchDeployment = ReducedWinchDeployment_[None]


def initial_free_length(model: ReducedModel) -> float:
    """Cable free length at stowed that carries the spring-equilibrium tension (as the full Diagram starts)."""
    c = model.hardware["cable"]
    t0 = model.equilibrium_tension(0.0)
    return (float(model.ell(0.0)) + c["routing_length_m"]) / (1 + t0 / c["axial_stiffness_EA_N"])
