"""Friction and spring-torque errors the nominal deployment plant leaves out, as one LeafSystem of applied spatial forces.

- Pin friction at the chord hinges: a regularised Coulomb torque -tau_c tanh(omega / omega_r) about each hinge axis
  (omega the fold rate; the viscous part is the hinge bushing's damping, `springs.damping`). The regularisation
  omega_r is stated in data/reliability.json; tests/test_reliability.py shows the results converged in it.
- Hinge-spring torque error: delta_i k (free - fold_i) about hinge i (delta = factor - 1: a spring's scatter about the
  nominal bushing, -1 for a broken spring), so every hinge keeps the nominal bushing and only the error is added here.
- Capstan friction at the cable's pulleys on the structure: the rope (rope.py) carries one tension per cable, the one
  at its winch end (the route's last point). Over pulley j with wrap angle theta_j (the angle between the runs) the
  run on the anchor side carries T e^{-mu_j theta_j s}, s = tanh(v_j / v_r) and v_j the cable's slip towards the winch
  (reeling in: the anchor side loses tension; paying out it gains). Only the difference from the rope's uniform
  tension is applied here, at the ends of each run on the anchor side of a pulley.

A fold torque tau acts as +tau sign axis on link A and -tau sign axis on link B (its power is tau times the fold rate,
sign axis . (w_A - w_B)). The forces are explicit in the plant step; the regularisations keep their gains
(tau_c / omega_r against the hinge's inertia, mu theta T / v_r against the mass along the cable) within what the step
resolves while the motion is slow (docs/reliability.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from tsdtm_drake.deployment.rope import CableRoute
from tsdtm_drake.multibody.hinges import FoldGauge, Hinge


@dataclass(frozen=True)
class FrictionParams:
    """Per hinge: Coulomb torque (N m) and spring-torque error delta (factor - 1); per cable and pulley (interior route
    point): friction coefficient; the two regularisations; the hinge springs' stiffness and free angle (rad)."""

    coulomb: np.ndarray  # (hinges,) N m
    spring_delta: np.ndarray  # (hinges,)
    pulley_mu: np.ndarray  # (cables, pulleys per cable)
    omega_reg: float  # rad/s
    slip_reg: float  # m/s
    spring_stiffness: float  # N m/rad
    free_angle: float  # rad

    def __post_init__(self) -> None:
        if not (self.omega_reg > 0 and self.slip_reg > 0 and math.isfinite(self.omega_reg) and math.isfinite(self.slip_reg)):
            raise ValueError("friction regularisations must be finite and > 0")


class DeploymentFriction(LeafSystem):
    """Inputs body_poses, body_spatial_velocities, tension (the rope's, per cable); output spatial_forces."""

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
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._vels = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        self._tension = self.DeclareVectorInputPort("tension", len(self.routes))
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._calc)

    def fold_torques(self, poses, vels) -> np.ndarray:
        """Torque about each hinge in its fold direction: Coulomb friction plus the spring-torque error, N m."""
        p = self.params
        rate = np.array([float(a @ (vels[i].rotational() - vels[j].rotational())) for a, i, j in zip(self.axis, self.ia, self.ib, strict=True)])
        fold = self.gauge(poses)
        return -p.coulomb * np.tanh(rate / p.omega_reg) + p.spring_delta * p.spring_stiffness * (p.free_angle - fold)

    def run_tension_changes(self, poses, vels, tensions) -> list[list[tuple[int, float]]]:
        """Per cable: (run index, tension of that run minus the rope's) for each run on the anchor side of a pulley."""
        out = []
        mu_all = self.params.pulley_mu
        for k, route in enumerate(self.routes):
            pts, pv = [], []
            for b, p_B in route.points:
                X, V = poses[b], vels[b]
                r = X.rotation().multiply(np.asarray(p_B))
                pts.append(X.translation() + r)
                pv.append(V.translational() + np.cross(V.rotational(), r))
            runs = [(pts[i + 1] - pts[i]) for i in range(len(pts) - 1)]
            lengths = [float(np.linalg.norm(d)) for d in runs]
            units = [d / n for d, n in zip(runs, lengths, strict=True)]
            rates = [float(u @ (pv[i + 1] - pv[i])) for i, u in enumerate(units)]
            T, changes = float(tensions[k]), []
            for j in range(len(runs) - 1, 0, -1):  # pulley between run j-1 (anchor side) and run j (winch side)
                wrap = math.acos(max(-1.0, min(1.0, float(units[j - 1] @ units[j]))))
                slip = -sum(rates[:j])  # the cable on the anchor side shortens as it slides towards the winch
                T = T * math.exp(-mu_all[k, j - 1] * wrap * math.tanh(slip / self.params.slip_reg))
                changes.append((j - 1, T - float(tensions[k])))
            out.append(changes)
        return out

    def _calc(self, context, output):
        poses, vels = self._poses.Eval(context), self._vels.Eval(context)
        torques = self.fold_torques(poses, vels)
        forces = []
        zero = np.zeros(3)
        for tau, a, ia, ib in zip(torques, self.axis, self.ia, self.ib, strict=True):
            for body, t in ((ia, tau * a), (ib, -tau * a)):
                F = ExternallyAppliedSpatialForce()
                F.body_index = BodyIndex(int(body))
                F.p_BoBq_B = zero
                F.F_Bq_W = SpatialForce(t, zero)
                forces.append(F)
        if self.routes and self.params.pulley_mu.size and np.any(self.params.pulley_mu):
            tensions = self._tension.Eval(context)
            for route, changes in zip(self.routes, self.run_tension_changes(poses, vels, tensions), strict=True):
                for run, dT in changes:
                    (ba, pa), (bb, pb) = route.points[run], route.points[run + 1]
                    d = poses[bb].multiply(np.asarray(pb)) - poses[ba].multiply(np.asarray(pa))
                    u = d / np.linalg.norm(d)
                    for body, p_B, f in ((ba, pa, dT * u), (bb, pb, -dT * u)):  # a run pulls its ends together
                        F = ExternallyAppliedSpatialForce()
                        F.body_index = BodyIndex(int(body))
                        F.p_BoBq_B = np.asarray(p_B, dtype=float)
                        F.F_Bq_W = SpatialForce(zero, f)
                        forces.append(F)
        output.set_value(forces)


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
