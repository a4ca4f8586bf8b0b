"""Friction and spring-torque errors the nominal deployment plant leaves out, as one LeafSystem of applied spatial forces.

- Pin friction at the chord hinges: a regularised Coulomb torque -tau_c tanh(omega / omega_r) about each hinge axis
  (omega the fold rate; the viscous part is the hinge bushing's damping, `springs.damping`). The regularisation
  omega_r is stated in data/reliability.json; tests/test_reliability.py shows the results converged in it.
- Hinge-spring torque error: delta_i k (free - fold_i) about hinge i (delta = factor - 1: a spring's scatter about the
  nominal bushing, -1 for a broken spring), so every hinge keeps the nominal bushing and only the error is added here.
- Capstan friction along each cable, from the winch to its anchor: the rope (rope.py) carries one tension per cable, the
  one at its winch end. Over the guides of its routing (deployment/routing.py; with `routing` given) the cable's slip
  is the whole structural path's shortening v = -dl/dt, and the cable leaves the structure (its last run) with
  T e^{-(sum_g mu_g theta_g) s}, s = tanh(v / v_r), theta_g the turn at guide g (the exit guide's the angle between the
  last run and its exit direction, at every step; a post guide's fixed). Then over pulley j on the structure with wrap
  angle theta_j (the angle between the runs) the run on its anchor side carries the tension of its winch side times
  e^{-mu_j theta_j s}, s = tanh(v_j / v_r) and v_j the cable's slip there towards the winch (reeling in: the anchor
  side loses tension; paying out it gains). Only the difference from the rope's uniform tension is applied here, at
  the ends of each run whose tension differs (the last run with a routing, and each run on the anchor side of a
  pulley). The rope's stretch law stays the one tension's (the winch end's, from the cable's whole stretch).

A fold torque tau acts as +tau sign axis on link A and -tau sign axis on link B (its power is tau times the fold rate,
sign axis . (w_A - w_B)). The forces are explicit in the plant step; the regularisations keep their gains
(tau_c / omega_r against the hinge's inertia, mu theta T / v_r against the mass along the cable) within what the step
resolves while the motion is slow (docs/reliability.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from tsdtm_drake.deployment.rope import CableRoute
from tsdtm_drake.deployment.routing import CableRouting, exit_turn
from tsdtm_drake.multibody.hinges import FoldGauge, Hinge


@dataclass(frozen=True)
class FrictionParams:
    """Per hinge: Coulomb torque (N m) and spring-torque error delta (factor - 1); per cable and pulley (interior route
    point): friction coefficient; the two regularisations; the hinge springs' stiffness and free angle (rad); per
    routing guide its friction coefficient, and each cable's routing (none: no routing friction)."""

    coulomb: np.ndarray  # (hinges,) N m
    spring_delta: np.ndarray  # (hinges,)
    pulley_mu: np.ndarray  # (cables, pulleys per cable)
    omega_reg: float  # rad/s
    slip_reg: float  # m/s
    spring_stiffness: float  # N m/rad
    free_angle: float  # rad
    guide_mu: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (guides,)
    routing: tuple[CableRouting, ...] = ()  # per cable, or () for none

    def __post_init__(self) -> None:
        if self.routing and max(g for r in self.routing for g in r.guides) >= len(self.guide_mu):
            raise ValueError(f"guide_mu: {len(self.guide_mu)} guides, the routing names more")
        if not (self.omega_reg > 0 and self.slip_reg > 0 and math.isfinite(self.omega_reg) and math.isfinite(self.slip_reg)):
            raise ValueError("friction regularisations must be finite and > 0")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product with np.cross's products and differences in its order (the same bits, without its ~30 us of
    axis handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class DeploymentFriction(LeafSystem):
    """Inputs body_poses, body_spatial_velocities, tension (the rope's, per cable); output spatial_forces.

    Evaluated every plant step: the ExternallyAppliedSpatialForce records (their bodies and points fixed) are made once
    and only their forces are set per step."""

    def __init__(self, hs: list[Hinge], body_index: dict[str, int], routes: list[CableRoute], params: FrictionParams):
        super().__init__()
        self.params = params
        self.gauge = FoldGauge(hs, body_index)
        self.ia = np.array([body_index[h.body_a] for h in hs], dtype=int)
        self.ib = np.array([body_index[h.body_b] for h in hs], dtype=int)
        self.axis = np.array([h.sign * h.axis for h in hs]).reshape(-1, 3)
        self.routes = list(routes)
        n_p = max((len(r.points) - 2 for r in self.routes), default=0)
        if params.pulley_mu.shape != (len(self.routes), n_p):
            raise ValueError(f"pulley_mu: shape {params.pulley_mu.shape}, routes need {(len(self.routes), n_p)}")
        self._points = [[(int(b), np.asarray(p_B, dtype=float)) for b, p_B in r.points] for r in self.routes]
        if params.routing and len(params.routing) != len(self.routes):
            raise ValueError(f"routing: {len(params.routing)} cables, the rope has {len(self.routes)}")
        self._routing = bool(params.routing and np.any(params.guide_mu))
        self._pulleys = bool(self.routes and params.pulley_mu.size and np.any(params.pulley_mu)) or self._routing
        # per cable: the routing's post guides' sum mu theta (fixed), the exit guide's mu and its exit direction
        self._fixed_wrap = [r.fixed_wrap(params.guide_mu) for r in params.routing] if self._routing else []
        self._exit = ([(float(params.guide_mu[r.guides[0]]), np.asarray(r.exit_direction, dtype=float)) for r in params.routing]
                      if self._routing else [])
        zero = np.zeros(3)
        self._zero = zero
        self._hinge_bodies = sorted(set(self.ia.tolist()) | set(self.ib.tolist()))
        self._hinge_forces = [_force(int(body), zero) for ia, ib in zip(self.ia, self.ib, strict=True) for body in (ia, ib)]
        # per cable, per run on the anchor side of a pulley (in run_tension_changes' order): the forces at its two ends
        first = len(self._points[0]) - 1 if self._routing else len(self._points[0]) - 2 if self._points else 0
        self._run_forces = [[(_force(pts[j - 1][0], pts[j - 1][1]), _force(pts[j][0], pts[j][1])) for j in range(first, 0, -1)]
                            for pts in self._points] if self._pulleys else []
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._vels = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        self._tension = self.DeclareVectorInputPort("tension", len(self.routes))
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._calc)

    def fold_torques(self, poses, vels) -> np.ndarray:
        """Torque about each hinge in its fold direction: Coulomb friction plus the spring-torque error, N m."""
        p = self.params
        w = {i: vels[i].rotational() for i in self._hinge_bodies}
        rate = np.array([float(a @ (w[i] - w[j])) for a, i, j in zip(self.axis, self.ia, self.ib, strict=True)])
        fold = self.gauge(poses)
        return -p.coulomb * np.tanh(rate / p.omega_reg) + p.spring_delta * p.spring_stiffness * (p.free_angle - fold)

    def run_tension_changes(self, poses, vels, tensions) -> list[list[tuple[int, float]]]:
        """Per cable: (run index, tension of that run minus the rope's) for the last run (with a routing) and each run on
        the anchor side of a pulley, from the winch end towards the anchor."""
        return self._tension_changes(poses, vels, tensions)[0]

    def routing_factors(self, poses, vels) -> np.ndarray:
        """Per cable: the routing's capstan factor, the tension leaving the structure over the winch's (1 without a
        routing)."""
        if not self._routing:
            return np.ones(len(self.routes))
        changes = self._tension_changes(poses, vels, np.ones(len(self.routes)))[0]
        return np.array([1.0 + c[0][1] for c in changes])

    def _tension_changes(self, poses, vels, tensions) -> tuple[list[list[tuple[int, float]]], list[list[np.ndarray]]]:
        """run_tension_changes and, per cable, the unit vector of each run (from its route point towards the next)."""
        out, directions = [], []
        mu_all = self.params.pulley_mu
        reg = self.params.slip_reg
        for k, points in enumerate(self._points):
            pts, pv = [], []
            for b, p_B in points:
                X, V = poses[b], vels[b]
                r = X.rotation().multiply(p_B)
                pts.append(X.translation() + r)  # the bits of X.multiply(p_B)
                pv.append(V.translational() + _cross(V.rotational(), r))
            runs = [(pts[i + 1] - pts[i]) for i in range(len(pts) - 1)]
            units = [d / math.sqrt(float(d.dot(d))) for d in runs]  # np.linalg.norm of a vector is sqrt(x.dot(x))
            rates = [float(u @ (pv[i + 1] - pv[i])) for i, u in enumerate(units)]
            T0 = float(tensions[k])
            T, changes = T0, []
            if self._routing:
                mu_exit, exit_dir = self._exit[k]
                wrap = self._fixed_wrap[k] + mu_exit * exit_turn(units[-1], exit_dir)
                T = T0 * math.exp(-wrap * math.tanh(-sum(rates) / reg))
                changes.append((len(runs) - 1, T - T0))
            for j in range(len(runs) - 1, 0, -1):  # pulley between run j-1 (anchor side) and run j (winch side)
                wrap = math.acos(max(-1.0, min(1.0, float(units[j - 1] @ units[j]))))
                slip = -sum(rates[:j])  # the cable on the anchor side shortens as it slides towards the winch
                T = T * math.exp(-mu_all[k, j - 1] * wrap * math.tanh(slip / reg))
                changes.append((j - 1, T - T0))
            out.append(changes)
            directions.append(units)
        return out, directions

    def _calc(self, context, output):
        poses, vels = self._poses.Eval(context), self._vels.Eval(context)
        torques = self.fold_torques(poses, vels)
        zero = self._zero
        forces = []
        hinge_forces = self._hinge_forces
        for k, (tau, a) in enumerate(zip(torques, self.axis, strict=True)):
            t = tau * a
            Fa, Fb = hinge_forces[2 * k], hinge_forces[2 * k + 1]
            Fa.F_Bq_W = SpatialForce(t, zero)
            Fb.F_Bq_W = SpatialForce(-t, zero)
            forces += (Fa, Fb)
        if self._pulleys:
            changes, directions = self._tension_changes(poses, vels, self._tension.Eval(context))
            for run_forces, cable, units in zip(self._run_forces, changes, directions, strict=True):
                for (Fa, Fb), (run, dT) in zip(run_forces, cable, strict=True):
                    u = units[run]
                    Fa.F_Bq_W = SpatialForce(zero, dT * u)  # a run pulls its ends together
                    Fb.F_Bq_W = SpatialForce(zero, -dT * u)
                    forces += (Fa, Fb)
        output.set_value(forces)


def _force(body: int, p_B: np.ndarray) -> ExternallyAppliedSpatialForce:
    F = ExternallyAppliedSpatialForce()
    F.body_index = BodyIndex(int(body))
    F.p_BoBq_B = np.asarray(p_B, dtype=float)
    return F


def add_friction(params: FrictionParams):
    """An `extra_forces` hook for diagram.add_deployment: adds DeploymentFriction to the plant's builder, wired to the
    plant's poses and velocities and the rope's tension; returns its spatial-force output."""

    def hook(inner: DiagramBuilder, rp, hs: list[Hinge], rope) -> list[OutputPort]:
        sys = inner.AddNamedSystem("friction", DeploymentFriction(hs, rp.body_index, list(rope.routes), params))
        inner.Connect(rp.plant.get_body_poses_output_port(), sys.GetInputPort("body_poses"))
        inner.Connect(rp.plant.get_body_spatial_velocities_output_port(), sys.GetInputPort("body_spatial_velocities"))
        inner.Connect(rope.GetOutputPort("tension"), sys.GetInputPort("tension"))
        return [sys.GetOutputPort("spatial_forces")]

    return hook
