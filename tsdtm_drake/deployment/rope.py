"""RopeActuator: elastic deployment cables routed over pulley points and reeled by one winch.

Every cable k runs through pulley points (body, p_B) fixed on links; its geometric
length l_k(q) is the sum of the straight runs between them, plus a constant routing
length back to the winch. The winch drum (one groove per cable) has surface position
p (reeled in) and surface speed w; cable k's free length is U_k = U0_k - p, its
stretch e_k = l_k + routing - U_k and its tension T_k = max(0, EA/U_k e_k + c_k de_k/dt):
a cable only pulls. Forces are equal and opposite at the ends of each run (a frictionless
pulley receives the sum of its two runs).

The winch is speed-commanded: tau = clip(K (w_cmd - w)/r + f r sum_k T_k, +-tau_max) with
w_cmd limited to +-r omega_max, and (J / r^2) dw/dt = tau / r - sum_k T_k. The second term is the cables' torque on
the drum fed forward (f = ``tension_feedforward``, 0 to 1; the rope knows its tensions, as a winch's load cell does):
with f = 0 the proportional loop droops behind its command by (1 - f) sum_k T_k r^2 / K at steady state, with f = 1
not at all (the drum then lags a ramp of the command only by its acceleration, (J / r^2) dw_cmd/dt r^2 / K).
With ``time_step = 0`` the winch state is continuous (for Linearize and
DirectCollocation); otherwise it is updated semi-implicitly at that period. A third state
integrates the power -sum_k T_k dl_k/dt the cables put into the structure (for energy checks).

With ``response`` (a discrete rope only) the tension is implicit in the plant's step: the tension applied over
the step is the one at its end, T = EA/U (e + h de') + c de', with de' the stretch rate the step ends with. The
structure's yield to the cables comes from `CableResponse` (the closed-loop mechanism has mobility 1, so along the
per-unit cable length l: l'' = -sum_k T_k / m_l + (F_s - c_l l') / m_l, with m_l the structure's mass along l, F_s
its spring force and c_l its damping, all tabulated from the plant and the geometry); each cable is taken to move its
own unit's share m_l / N (exact for the ring's collective motion, and an over-estimate of the yield, which is stable,
for the units' relative motion), so the tension is one division per cable. An explicit cable force is
stable only while omega h < 2, omega = sqrt(N EA / U / m_l) (166 rad/s near lock-up: 1.7 at 10 ms, 3.3 at 20 ms;
`diagram.explicit_step_limit`);
the implicit one has no such limit. While a latch is engaged the structure does not yield (mobility 0): the rope's
``locked`` parameter (set by the latch monitor with the plant's weld constraints) switches back to the explicit
force, which is then stable (the drum is the only compliant side, and its speed loop is implicit). The ``take_up``
parameter (per cable, added to the stretch; 0 unless set) lets a lock-up window's handover from a coarse implicit step
carry the tension rather than the stretch (`take_up`).

All cables are evaluated together (arrays over pulley points and runs), once per context through
one cache entry (`CableKinematics`). Scalar-convertible (double and AutoDiffXd) through TemplateSystem.
"""

from __future__ import annotations

from dataclasses import dataclass
from operator import itemgetter

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform_
from pydrake.multibody.math import SpatialForce_, SpatialVelocity_
from pydrake.multibody.plant import ExternallyAppliedSpatialForce_
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem


@dataclass(frozen=True)
class CableRoute:
    """Pulley points of one cable, in order: (body index, point in body frame)."""

    points: tuple[tuple[int, tuple[float, float, float]], ...]
    routing_length: float  # constant length from the last pulley back to the winch, m


@dataclass(frozen=True)
class WinchParams:
    reel_radius: float  # m
    inertia: float  # kg m^2 (drum + reflected rotor)
    torque_limit: float  # N m
    speed_limit: float  # rad/s
    speed_gain: float  # N m s (speed loop)
    tension_feedforward: float = 0.0  # share of the cables' torque on the drum added to the motor's (0: none, 1: all)


@dataclass(frozen=True)
class CableParams:
    EA: float  # N
    damping_ratio: float


@dataclass(frozen=True)
class CableResponse:
    """How the closed-loop structure yields to its cables while every latch is open, tabulated along the per-unit
    cable length (ascending): l'' = inv_mass (spring_force - damping l' - sum_k T_k)."""

    length: np.ndarray  # m, per-unit cable path length, ascending
    inv_mass: np.ndarray  # 1/kg: one over the whole structure's mass along l (2 KE / l'^2)
    spring_force: np.ndarray  # N: the hinge springs' force along l, all units (lengthening the cables)
    damping: np.ndarray  # N s/m: the hinge dampers' along l, all units

    def at(self, length: float) -> tuple[float, float, float]:
        x = self.length
        return (float(np.interp(length, x, self.inv_mass)), float(np.interp(length, x, self.spring_force)),
                float(np.interp(length, x, self.damping)))


@dataclass(frozen=True)
class RopeState:
    """The actuator's state by name. The discrete version also keeps last step's lengths, tensions and motor
    torque, so the work is that of the force it actually applied (held over the step) along the displacement the
    plant made, and the torque output is the one the motor applied, not the speed loop re-evaluated between steps."""

    drum_position: object  # p, m reeled in
    drum_speed: object  # w, m/s surface speed
    work: object  # J done by the cables on the structure
    last_lengths: np.ndarray | None = None
    last_tensions: np.ndarray | None = None
    last_torque: object = None

    @staticmethod
    def size(n_cables: int, discrete: bool) -> int:
        return 4 + 2 * n_cables if discrete else 3

    @classmethod
    def from_vector(cls, x: np.ndarray, n_cables: int) -> RopeState:
        if len(x) == 3:
            return cls(x[0], x[1], x[2])
        return cls(x[0], x[1], x[2], x[3 : 3 + n_cables], x[3 + n_cables : 3 + 2 * n_cables], x[3 + 2 * n_cables])

    def to_vector(self) -> np.ndarray:
        head = [self.drum_position, self.drum_speed, self.work]
        if self.last_lengths is None:
            return np.array(head)
        return np.concatenate([np.array(head), self.last_lengths, self.last_tensions, np.array([self.last_torque])])


@dataclass(frozen=True)
class CableKinematics:
    """Everything the outputs and the update need, computed once per context."""

    lengths: np.ndarray  # (cables,) geometric path length, m
    tensions: np.ndarray  # (cables,) N
    run_forces: np.ndarray  # (runs, 3) tension times the run's unit vector, world
    power: object  # W into the structure, -sum T dl/dt

    def __deepcopy__(self, memo) -> CableKinematics:
        return self  # never mutated: the cache may share it instead of copying the arrays each step


_I1, _I2 = [1, 2, 0], [2, 0, 1]


def _cross(a, b):
    """Row-wise cross product of (n, 3) arrays; also on AutoDiffXd object arrays (np.cross is slow on them)."""
    return a[:, _I1] * b[:, _I2] - a[:, _I2] * b[:, _I1]


def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


def _picker(index: np.ndarray):
    """seq -> the tuple of seq's items at `index` (one C call, where a comprehension makes one lookup per item)."""
    get = itemgetter(*(int(i) for i in index))
    return get if len(index) > 1 else (lambda seq: (get(seq),))


class _Layout:
    """Index arrays of the routes: pulley points, runs between consecutive points, and which cable a run is on."""

    def __init__(self, routes: tuple[CableRoute, ...]):
        self.point_body = np.array([b for r in routes for b, _ in r.points], dtype=int)
        self.p_B = np.array([p for r in routes for _, p in r.points], dtype=float)
        starts = np.cumsum([0] + [len(r.points) for r in routes])
        a = [starts[k] + i for k, r in enumerate(routes) for i in range(len(r.points) - 1)]
        self.run_a = np.array(a, dtype=int)
        self.run_b = self.run_a + 1
        self.run_cable = np.array([k for k, r in enumerate(routes) for _ in range(len(r.points) - 1)], dtype=int)
        n_runs, n_pts = len(a), len(self.point_body)
        self.sum_runs = np.zeros((len(routes), n_runs))  # cable <- its runs
        self.sum_runs[self.run_cable, np.arange(n_runs)] = 1.0
        # point <- runs ending (+) and starting (-) there: a run pulls its start towards its end and vice versa
        self.point_runs = np.zeros((n_pts, n_runs))
        self.point_runs[self.run_a, np.arange(n_runs)] += 1.0
        self.point_runs[self.run_b, np.arange(n_runs)] -= 1.0
        self.bodies, self.point_slot = np.unique(self.point_body, return_inverse=True)
        self.reorder = not np.array_equal(self.point_slot, np.arange(n_pts))  # body rows are not already one per point, in order
        self.routing = np.array([r.routing_length for r in routes])


@TemplateSystem.define("RopeActuator_")
def RopeActuator_(T):
    class Impl(LeafSystem_[T]):
        """Deployment cables and winch. Ports: inputs body_poses, body_spatial_velocities,
        speed_command (reel-in surface speed, m/s); outputs spatial_forces, tension,
        cable_length, paid_out_length, winch_state, motor_torque, cable_work."""

        def _construct(self, routes, cable, winch, initial_free_length, time_step=0.0, response=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if response is not None and not time_step > 0:
                raise ValueError("an implicit cable (response) needs a discrete rope (time_step > 0)")
            self.response = response
            # the table is read at float lengths: scalar-converted copies (AutoDiffXd, symbolic) keep the explicit force
            self._implicit = response is not None and T is float
            self.routes = tuple(routes)
            self.cable = cable
            self.winch = winch
            self.initial_free_length = np.asarray(initial_free_length, dtype=float)
            self.time_step = float(time_step)
            self._layout = _Layout(self.routes)
            self._spatial_force = SpatialForce_[T]  # template lookups once
            self._pose_rows, self._velocity_rows = RigidTransform_[T].GetAsMatrix34, SpatialVelocity_[T].get_coeffs
            self._pick = _picker(self._layout.bodies)
            # The force objects are built once (body and point are fixed) and only their force is set each step:
            # constructing them and their attributes costs more than the rest of the rope. The list is a scratch
            # buffer, never a result: `set_value` copies it into the output's C++ vector.
            self._forces = []
            for b, p_B in zip(self._layout.point_body, self._layout.p_B, strict=True):
                F = ExternallyAppliedSpatialForce_[T]()
                F.body_index = BodyIndex(int(b))
                F.p_BoBq_B = p_B
                self._forces.append(F)
            n = len(self.routes)
            self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform_[T]()]))
            self._vels = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity_[T]()]))
            self._cmd = self.DeclareVectorInputPort("speed_command", 1)
            # 1 while a latch is engaged (the structure does not yield: explicit cable force); the latch monitor sets it
            self._locked = self.DeclareNumericParameter(BasicVector_[T]([0.0])) if response is not None else None
            # per cable, length added to its stretch (m): 0 but where a lock-up window's handover sets it (`take_up`)
            self._take_up = self.DeclareNumericParameter(BasicVector_[T](np.zeros(n))) if response is not None else None
            size = RopeState.size(n, self.time_step > 0)
            if self.time_step > 0:
                self._state = self.DeclareDiscreteState(size)
                self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, 0.0, self._update)
            else:
                self._state = self.DeclareContinuousState(size)
            # the cable forces do not depend on the command (only the winch's update does): no feedthrough from it,
            # so a supervisor may read the cable outputs and drive the command
            state_and_kinematics = {self.input_port_ticket(self._poses.get_index()), self.input_port_ticket(self._vels.get_index()),
                                    self.all_state_ticket(), self.all_parameters_ticket()}
            self._cache = self.DeclareCacheEntry(
                "cable_kinematics", ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_cache),
                prerequisites_of_calc=state_and_kinematics)
            cache = {self._cache.ticket()}
            state = {self.all_state_ticket()}
            self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce_[T]()]),
                                           self._calc_forces, prerequisites_of_calc=cache)
            self.DeclareVectorOutputPort("tension", n, self._calc_tension, prerequisites_of_calc=cache)
            self.DeclareVectorOutputPort("cable_length", n, self._calc_length, prerequisites_of_calc=cache)
            self.DeclareVectorOutputPort("paid_out_length", 1, self._calc_paid_out, prerequisites_of_calc=state)
            self.DeclareVectorOutputPort("winch_state", 2, self._calc_state_out, prerequisites_of_calc=state)
            self.DeclareVectorOutputPort("motor_torque", 1, self._calc_torque)
            self.DeclareVectorOutputPort("cable_work", 1, self._calc_work, prerequisites_of_calc=state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.routes, other.cable, other.winch, other.initial_free_length, other.time_step,
                            other.response, converter=converter)

        @property
        def force_model(self) -> str:
            """"implicit" (the tension at the end of each plant step) or "explicit" (at its start)."""
            return "implicit" if self._implicit else "explicit"

        def set_locked(self, context, locked: bool) -> None:
            """Tell an implicit rope whether a latch holds the structure (no-op for an explicit one)."""
            if self._locked is not None:
                context.get_mutable_numeric_parameter(self._locked).SetAtIndex(0, 1.0 if locked else 0.0)

        def take_up(self, context, tensions) -> None:
            """Set the per-cable take-up (an implicit rope's parameter, added to the stretch) at which this rope's
            tensions in `context` are `tensions` (N; where a target is 0 and the cable is slack, the take-up stays).
            The implicit step's stretch is not the cable's: its tension follows the response table's yield, and where
            other forces act on the structure (deployment/friction.py) the stretch absorbs the difference, ~ (1 + (k h
            + c) h / m_u) times the table's error over k (6.5 mm for 1.3 N at 40 ms, against 2.4 mm of true stretch).
            A lock-up window's handover to a finer step carries the tension, not that stretch."""
            if self._take_up is None:
                return
            target = np.asarray(tensions, dtype=float)
            param = context.get_mutable_numeric_parameter(self._take_up)
            offset = param.get_value().copy()
            raw, slope = self._raw_tensions(context)
            move = (target > 0) | (raw > 0)
            offset[move] += (target[move] - raw[move]) / slope[move]
            param.SetFromVector(offset)

        def _raw_tensions(self, context) -> tuple[np.ndarray, np.ndarray]:
            """The unclipped tensions in `context` and their derivative in the stretch (N/m), per cable."""
            return self._compute(context, raw=True)

        def rope_state(self, context) -> RopeState:
            if self.time_step > 0:
                x = context.get_discrete_state(self._state).get_value()
            else:
                x = context.get_continuous_state_vector().CopyToVector()
            return RopeState.from_vector(x, len(self.routes))

        # ---- kinematics, once per context ------------------------------------
        def _calc_cache(self, context, value):
            value.set_value(self._compute(context))

        def kinematics(self, context) -> CableKinematics:
            return self._cache.Eval(context)

        def _compute(self, context, raw: bool = False):
            L = self._layout
            poses, vels = self._poses.Eval(context), self._vels.Eval(context)
            # one call per body ([R | p] and [w, v]), mapped over the bodies: a comprehension costs 2.5x as much here
            X = np.array(list(map(self._pose_rows, self._pick(poses))))
            V = np.array(list(map(self._velocity_rows, self._pick(vels))))
            if L.reorder:
                X, V = X[L.point_slot], V[L.point_slot]
            r = (X[:, :, :3] @ L.p_B[:, :, None])[:, :, 0]
            pts, pvel = X[:, :, 3] + r, V[:, 3:] + _cross(V[:, :3], r)
            d = pts[L.run_b] - pts[L.run_a]
            norm = np.sqrt((d * d).sum(axis=1))
            u = d / norm[:, None]
            lengths = L.sum_runs @ norm
            dl = L.sum_runs @ (u * (pvel[L.run_b] - pvel[L.run_a])).sum(axis=1)  # dl/dt of each cable
            st = self.rope_state(context)
            free = self.initial_free_length - st.drum_position
            stiff = self.cable.EA / free
            rate = dl + st.drum_speed
            m_ref = self.winch.inertia / self.winch.reel_radius**2
            c = 2.0 * self.cable.damping_ratio * np.sqrt(stiff * m_ref)
            stretch = lengths + L.routing - free
            if self._take_up is not None:
                stretch = stretch + context.get_numeric_parameter(self._take_up).get_value()
            implicit = self._implicit and context.get_numeric_parameter(self._locked).GetAtIndex(0) < 0.5
            if implicit:
                tensions, slope = self._implicit_tensions(stiff, c, stretch, rate, lengths, dl)
            else:
                tensions, slope = stiff * stretch + c * rate, stiff
            if raw:
                return tensions, slope
            tensions = np.where(tensions > 0, tensions, 0.0 if implicit else 0.0 * tensions)
            return CableKinematics(lengths, tensions, tensions[L.run_cable][:, None] * u, -(tensions * dl).sum())

        def _implicit_tensions(self, stiff, c, stretch, rate, lengths, dl) -> tuple[np.ndarray, np.ndarray]:
            """The tensions at the end of the step, cable by cable: T = k e + (k h + c) de', with de' = rate + h (a_s -
            T / m_u) and m_u the unit's share of the structure's mass along its cable. All cables together see the
            whole mass (the ring's collective motion, exact); a cable alone is taken to move its unit alone. Near the
            dead centre the units do decouple, and a single-unit yield shared over the ring (rank one) under-estimates
            what one cable sees there by N and goes unstable; over-estimating a mode's yield stays stable. Unclipped, with
            their derivative in the stretch."""
            h, n = self.time_step, len(lengths)
            inv_m, force, damping = self.response.at(float(np.mean(lengths)))
            inv_unit = n * inv_m  # 1 / (m_l / N)
            a_other = inv_unit * (force - damping * dl) / n  # per cable: its unit's springs and dampers
            gain = stiff * h + c
            den = 1.0 + gain * h * inv_unit
            return (stiff * stretch + gain * (rate + h * a_other)) / den, stiff / den

        def _command(self, context):
            """Commanded drum surface speed, within the motor's speed limit."""
            v = self.winch.reel_radius * self.winch.speed_limit
            return _clip(self._cmd.Eval(context)[0], -v, v)

        def _torque(self, context, w, total):
            """The motor torque at drum speed w under a total cable tension `total` (speed loop plus feed-forward)."""
            r = self.winch.reel_radius
            tau = self.winch.speed_gain * (self._command(context) - w) / r + self.winch.tension_feedforward * r * total
            return _clip(tau, -self.winch.torque_limit, self.winch.torque_limit)

        # ---- dynamics ------------------------------------------------------
        def DoCalcTimeDerivatives(self, context, derivatives):
            st = self.rope_state(context)
            k = self.kinematics(context)
            r, J = self.winch.reel_radius, self.winch.inertia
            total = np.sum(k.tensions)
            wdot = (self._torque(context, st.drum_speed, total) / r - total) * r**2 / J
            derivatives.get_mutable_vector().SetFromVector(np.array([st.drum_speed, wdot, k.power]))

        def _update(self, context, discrete_state):
            st = self.rope_state(context)
            k = self.kinematics(context)
            work = st.work - np.sum(st.last_tensions * (k.lengths - st.last_lengths))
            r, J, h = self.winch.reel_radius, self.winch.inertia, self.time_step
            m = J / r**2
            cmd = self._command(context)
            total = np.sum(k.tensions)
            # speed loop treated implicitly (it is the stiff part), the feed-forward with the load it cancels (both the
            # tensions at the step's start); saturation checked on the result
            gain, ff = self.winch.speed_gain / r**2, self.winch.tension_feedforward
            w_new = (m * st.drum_speed + h * (gain * cmd - (1.0 - ff) * total)) / (m + h * gain)
            tau = self.winch.speed_gain * (cmd - w_new) / r + ff * r * total
            if tau > self.winch.torque_limit or tau < -self.winch.torque_limit:
                tau = _clip(tau, -self.winch.torque_limit, self.winch.torque_limit)
                w_new = st.drum_speed + h * (tau / r - total) / m
            new = RopeState(st.drum_position + h * w_new, w_new, work, k.lengths, k.tensions, tau)
            discrete_state.get_mutable_vector(self._state).SetFromVector(new.to_vector())

        # ---- outputs -------------------------------------------------------
        def _calc_forces(self, context, output):
            L, k = self._layout, self.kinematics(context)
            f = L.point_runs @ k.run_forces
            zero, make = np.zeros(3) * k.tensions[0], self._spatial_force
            for F, f_i in zip(self._forces, f, strict=True):
                F.F_Bq_W = make(zero, f_i)
            output.set_value(self._forces)

        def _calc_tension(self, context, output):
            output.SetFromVector(self.kinematics(context).tensions)

        def _calc_length(self, context, output):
            output.SetFromVector(self.kinematics(context).lengths)

        def _calc_paid_out(self, context, output):
            output.SetFromVector(np.array([self.initial_free_length[0] - self.rope_state(context).drum_position]))

        def _calc_state_out(self, context, output):
            st = self.rope_state(context)
            output.SetFromVector(np.array([st.drum_position, st.drum_speed]))

        def _calc_torque(self, context, output):
            st = self.rope_state(context)
            # discrete: the torque of the last step (the command the loop saw then, the drum speed it reached);
            # re-evaluating the loop between steps mixes a newer command with an older speed (10 N m per mm/s)
            tau = st.last_torque if self.time_step > 0 else self._torque(context, st.drum_speed, np.sum(self.kinematics(context).tensions))
            output.SetFromVector(np.array([tau]))

        def _calc_work(self, context, output):
            output.SetFromVector(np.array([self.rope_state(context).work]))

    return Impl


RopeActuator = RopeActuator_[None]
