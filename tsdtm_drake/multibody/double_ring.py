"""The double-ring truss (model/families/double_ring.py) as SDFormat and a Drake plant (with the scissor pivots' latch
welds, their opening gauge and their springs and dampers as a force system), and its mobility from the plant.

Bodies: every bar (a tube, and half its scissor pivot's hinge mass as a point mass there) and every hub (its hinge mass
with a small sphere's inertia, so that it is a proper body): the total is DoubleRing.total_mass. The base hub (the outer
ring's top hub at corner 0) is welded to the world; a spanning tree (breadth first from it, bodies and revolutes in the
data's order) carries revolute joints, and every other revolute closes a loop as two ``drake:ball_constraint`` a pin
length apart along its axis (the planar families' ``constraint`` closures, multibody/sdf.py). The text is written on
multibody/sdf.py's grid.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import DiscreteContactApproximation, ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from tsdtm_drake.config import load_catalog
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.model.mechanism import composite_inertia, frame_from_axis, tube_inertia
from tsdtm_drake.multibody.plant import DEFAULT_TIME_STEP
from tsdtm_drake.multibody.sdf import COLOURS, fmt, inertial_text, pose_text

HUB_RADIUS_RATIO = 1.5  # a hub's inertia: a sphere of this many tube radii (the planar families' collar radius)


@dataclass(frozen=True)
class Revolute:
    name: str
    a: str  # body
    b: str
    point: np.ndarray  # world, deployed
    axis: np.ndarray


@dataclass
class DoubleRingModel:
    """Bodies, revolutes and the spanning tree of one double ring; poses at any theta from the closed form."""

    ring: DoubleRing

    @property
    def base(self) -> str:
        return self.ring.hub("OT", self.ring.corners[0])

    @cached_property
    def revolutes(self) -> list[Revolute]:
        dr, p = self.ring, self.ring.deployed
        out = [Revolute(f"{b.name}@{h}", h, b.name, p[h], dr.axis(b)) for b in dr.bars for h in b.hubs]
        for a in dr.bars:
            b = dr.partners.get(a.name)
            if b is not None and a.name < b.name:
                out.append(Revolute(a.pivot, a.name, b.name, dr.pivot_point(a, p), dr.axis(a)))
        return out

    @cached_property
    def tree(self) -> tuple[list[tuple[str, str, Revolute]], list[Revolute]]:
        """(parent, child, revolute) of the tree in breadth-first order from the base, and the closing revolutes."""
        seen, joints, used = {self.base}, [], set()
        queue = deque([self.base])
        while queue:
            body = queue.popleft()
            for r in self.revolutes:
                if body in (r.a, r.b):
                    other = r.b if r.a == body else r.a
                    if other not in seen:
                        seen.add(other)
                        used.add(r.name)
                        joints.append((body, other, r))
                        queue.append(other)
        return joints, [r for r in self.revolutes if r.name not in used]

    def turn(self, body: str, theta: float) -> float:
        """A body's rotation about its hinge axis since the deployed reference (a hub does not turn)."""
        bar = next((b for b in self.ring.bars if b.name == body), None)
        if bar is None:
            return 0.0
        pd, p = self.ring.deployed, self.ring.positions(theta)
        d0, d1 = pd[bar.hubs[1]] - pd[bar.hubs[0]], p[bar.hubs[1]] - p[bar.hubs[0]]
        n = self.ring.axis(bar)
        return math.atan2(float(n @ np.cross(d0, d1)), float(d0 @ d1))

    def frame(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        """The body's reference frame (R, p): a bar's x along it from its first hub, z its hinge axis; a hub's the world's."""
        dr = self.ring
        bar = next((b for b in dr.bars if b.name == body), None)
        if bar is None:
            return np.eye(3), dr.deployed[body].copy()
        p0, p1 = dr.deployed[bar.hubs[0]], dr.deployed[bar.hubs[1]]
        x = (p1 - p0) / np.linalg.norm(p1 - p0)
        z = dr.axis(bar)
        return np.column_stack([x, np.cross(z, x), z]), p0.copy()

    def inertial(self, body: str) -> tuple[float, np.ndarray, np.ndarray]:
        dr = self.ring
        sec, ro = dr.section, dr.section.outer_diameter / 2
        bar = next((b for b in dr.bars if b.name == body), None)
        if bar is None:
            m, rh = dr.hinge_mass, HUB_RADIUS_RATIO * ro
            return m, np.zeros(3), np.eye(3) * 0.4 * m * rh**2
        length = dr.bar_lengths[body]
        m_t = dr.material.require("density").density * sec.area * length
        pts = [(m_t, np.array([length / 2, 0.0, 0.0]), tube_inertia(m_t, length, ro, sec.inner_diameter / 2))]
        R, p = self.frame(body)
        for r in self.revolutes:
            if body in (r.a, r.b) and r.name == bar.pivot:  # a scissor pivot: half its hinge mass on each bar
                pts.append((dr.hinge_mass / 2, R.T @ (r.point - p), np.zeros((3, 3))))
        return composite_inertia(pts)

    @cached_property
    def bodies(self) -> list[str]:
        return [b.name for b in self.ring.bars] + self.ring.hubs

    def local(self, body: str, point: np.ndarray) -> np.ndarray:
        R, p = self.frame(body)
        return R.T @ (point - p)

    def sdf(self, visual_radius: float = 0.0) -> str:
        """The model's SDFormat. ``visual_radius`` > 0 (a recording): every tube drawn at least this thick and every hub as
        a sphere of 1.5 times it, so that a 25 m ring's 20 mm tubes show; masses, inertias and joints are unchanged."""
        dr = self.ring
        pin_half = load_catalog().defaults.pin_length / 2
        out = ['<?xml version="1.0"?>', "<!-- generated by tsdtm_drake.multibody.double_ring; do not edit -->",
               '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">', f'<model name="double_ring_{dr.units}of{dr.ring_units}">']
        groups = {b.name: b.group for b in dr.bars}
        for body in self.bodies:
            R, p = self.frame(body)
            m, com, inertia = self.inertial(body)
            out.append(f'  <link name="{body}">')
            out.append(f"    <pose>{pose_text(R, p)}</pose>")
            out.append(f"    {inertial_text(m, com, inertia)}")
            if body in groups:
                length = dr.bar_lengths[body]
                out.append(f'    <visual name="v"><pose>{fmt(length / 2)} 0 0 0 {fmt(math.pi / 2)} 0</pose><geometry><cylinder>'
                           f"<radius>{max(dr.section.outer_diameter / 2, visual_radius):.6g}</radius><length>{fmt(length)}</length></cylinder>"
                           f"</geometry><material><diffuse>{COLOURS[dr.data['colours'][groups[body]]]}</diffuse></material></visual>")
            elif visual_radius > 0:
                out.append(f'    <visual name="v"><geometry><sphere><radius>{HUB_RADIUS_RATIO * visual_radius:.6g}</radius></sphere>'
                           "</geometry></visual>")
            out.append("  </link>")
        out.append(f'  <joint name="weld_base" type="fixed"><parent>world</parent><child>{self.base}</child></joint>')
        joints, closures = self.tree
        for parent, child, r in joints:
            out.append(f'  <joint name="j_{child}" type="revolute"><parent>{parent}</parent><child>{child}</child>'
                       f'<pose relative_to="{child}">{fmt(self.local(child, r.point))} 0 0 0</pose>'
                       f'<axis><xyz expressed_in="__model__">{fmt(r.axis)}</xyz></axis></joint>')
        for r in closures:
            for sgn in (-1.0, 1.0):
                q = r.point + sgn * pin_half * r.axis
                out.append("  <drake:ball_constraint>"
                           f"<drake:ball_constraint_body_A>{r.a}</drake:ball_constraint_body_A>"
                           f"<drake:ball_constraint_body_B>{r.b}</drake:ball_constraint_body_B>"
                           f"<drake:ball_constraint_p_AP>{fmt(self.local(r.a, q))}</drake:ball_constraint_p_AP>"
                           f"<drake:ball_constraint_p_BQ>{fmt(self.local(r.b, q))}</drake:ball_constraint_p_BQ>"
                           "</drake:ball_constraint>")
        out += ["</model>", "</sdf>"]
        return "\n".join(out) + "\n"

    def plant(self, time_step: float = DEFAULT_TIME_STEP) -> MultibodyPlant:
        """The SDF parsed into a finalized discrete (SAP) plant without gravity."""
        return self.latched_plant(time_step, latches=False)[0]

    def latched_plant(self, time_step: float = DEFAULT_TIME_STEP, latches: bool = True) -> tuple[MultibodyPlant, list]:
        """The plant and, with `latches`, one SAP weld per scissor pivot (`pivots`' order) at the pair's deployed relative
        pose: the latches (a supervisor engages them by their status in the context; deactivate them for a start)."""
        plant = MultibodyPlant(time_step)
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
        Parser(plant).AddModelsFromString(self.sdf(), "sdf")
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
        ids = []
        for a, b, r in self.pivots if latches else ():
            X_WP = RigidTransform(RotationMatrix(self.frame(a)[0]), r.point)  # the pivot, in bar a's deployed orientation
            X_AP, X_BQ = (RigidTransform(RotationMatrix(self.frame(n)[0]), self.frame(n)[1]).inverse() @ X_WP for n in (a, b))
            ids.append(plant.AddWeldConstraint(plant.GetBodyByName(a), X_AP, plant.GetBodyByName(b), X_BQ))
        plant.Finalize()
        return plant, ids

    @cached_property
    def pivots(self) -> list[tuple[str, str, Revolute]]:
        """The scissor pivots: (bar a, bar b, revolute), a < b by name, in the revolutes' order."""
        bars = {b.name for b in self.ring.bars}
        return [(r.a, r.b, r) for r in self.revolutes if r.a in bars and r.b in bars]

    def turn_rate(self, body: str, theta: float) -> float:
        """d turn / d theta of a body (a bar's rate of turn about its hinge axis, exact; 0 for a hub)."""
        bar = next((b for b in self.ring.bars if b.name == body), None)
        if bar is None:
            return 0.0
        dr = self.ring
        d = dr.hub_position(bar.hubs[1], theta) - dr.hub_position(bar.hubs[0], theta)
        dd = dr.hub_position(bar.hubs[1], theta, rate=1) - dr.hub_position(bar.hubs[0], theta, rate=1)
        return float(dr.axis(bar) @ np.cross(d, dd)) / float(d @ d)

    def opening(self, theta: float, rate: int = 0) -> np.ndarray:
        """Each scissor pivot's relative turn (bar b's turn less bar a's, rad, 0 deployed) at theta, or (rate 1) its exact
        d/dtheta, in `pivots`' order."""
        f = self.turn_rate if rate else self.turn
        return np.array([f(b, theta) - f(a, theta) for a, b, _ in self.pivots])

    def qdot(self, plant: MultibodyPlant, theta: float) -> np.ndarray:
        """d q / d theta of the closed form (the tree revolutes' exact rates): the plant's velocity per unit theta rate."""
        v = np.zeros(plant.num_velocities())
        for parent, child, _ in self.tree[0]:
            v[plant.GetJointByName(f"j_{child}").velocity_start()] = self.turn_rate(child, theta) - self.turn_rate(parent, theta)
        return v

    def q(self, plant: MultibodyPlant, theta: float) -> np.ndarray:
        """Plant positions of the closed form at theta: each tree revolute's angle is the child's turn less the parent's. A body
        the tree does not reach from the base (without the radial pantographs: the inner ring) floats; its pose is the closed
        form's, translated as the tree's bodies are, so that the base hub stays at its deployed position."""
        from pydrake.common.eigen_geometry import AngleAxis
        from pydrake.math import RigidTransform, RotationMatrix

        q = np.zeros(plant.num_positions())
        for parent, child, _ in self.tree[0]:
            joint = plant.GetJointByName(f"j_{child}")
            q[joint.position_start()] = self.turn(child, theta) - self.turn(parent, theta)
        floating = [plant.get_body(i) for i in plant.GetFloatingBaseBodies()]
        if floating:
            ctx = plant.CreateDefaultContext()
            pos = self.ring.positions(theta)
            shift = self.ring.deployed[self.base] - pos[self.base]
            bars = {b.name: b for b in self.ring.bars}
            for body in floating:
                R, _ = self.frame(body.name())
                bar = bars.get(body.name())
                if bar is None:
                    X = RigidTransform(pos[body.name()] + shift)
                else:
                    turn = RotationMatrix(AngleAxis(self.turn(body.name(), theta), self.ring.axis(bar)))
                    X = RigidTransform(turn @ RotationMatrix(R), pos[bar.hubs[0]] + shift)
                plant.SetFreeBodyPose(ctx, body, X)
            free = np.zeros(plant.num_positions(), dtype=bool)
            for body in floating:
                free[body.floating_positions_start(): body.floating_positions_start() + 7] = True
            q[free] = plant.GetPositions(ctx)[free]
        return q

    def closure_residual(self, plant: MultibodyPlant, context) -> float:
        """Largest mismatch of a closing revolute's two ball points in the plant's poses, m."""
        pin_half = load_catalog().defaults.pin_length / 2
        worst = 0.0
        for r in self.tree[1]:
            Xa = plant.GetBodyByName(r.a).EvalPoseInWorld(context)
            Xb = plant.GetBodyByName(r.b).EvalPoseInWorld(context)
            for sgn in (-1.0, 1.0):
                q = r.point + sgn * pin_half * r.axis
                worst = max(worst, float(np.linalg.norm(Xa.multiply(self.local(r.a, q)) - Xb.multiply(self.local(r.b, q)))))
        return worst

    def mobility(self, plant: MultibodyPlant, theta: float | None = None, tol: float | None = None) -> int:
        """nv less the rank of the closing revolutes' constraints (five rows each, from the plant's frame Jacobians), the
        base welded: multibody/mobility.py's count on this plant."""
        dr = self.ring
        theta = 0.5 * (dr.deployed_angle + dr.stowed_angle) if theta is None else theta
        tol = load_catalog().defaults.mobility_rank_tolerance if tol is None else tol
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, self.q(plant, theta))
        world, rows = plant.world_frame(), []
        for r in self.tree[1]:
            fa, fb = plant.GetBodyByName(r.a).body_frame(), plant.GetBodyByName(r.b).body_frame()
            Xa = plant.GetBodyByName(r.a).EvalPoseInWorld(ctx)
            p_w = Xa.multiply(self.local(r.a, r.point))
            pb = plant.GetBodyByName(r.b).EvalPoseInWorld(ctx).inverse().multiply(p_w)
            ja = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, fa, self.local(r.a, r.point), world, world)
            jb = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, fb, pb, world, world)
            d = ja - jb
            axis = Xa.rotation().matrix() @ (self.frame(r.a)[0].T @ r.axis)
            perp = frame_from_axis(axis, 2)
            rows += [d[3:, :], np.vstack([perp[:, 0] @ d[:3, :], perp[:, 1] @ d[:3, :]])]
        jac = np.vstack(rows)
        sv = np.linalg.svd(jac, compute_uv=False)
        return plant.num_velocities() - int(np.sum(sv > tol * sv[0]))


class PivotGauge:
    """The scissor pivots' openings (rad, bar b's turn less bar a's since the deployed reference: 0 deployed) from the
    plant's body poses, every pivot at once; `sign` is one per pivot (the supervisor's latch count)."""

    def __init__(self, model: DoubleRingModel, plant: MultibodyPlant):
        piv = model.pivots
        self.a = [int(plant.GetBodyByName(a).index()) for a, _, _ in piv]
        self.b = [int(plant.GetBodyByName(b).index()) for _, b, _ in piv]
        # M = R_a^T R_b (R_b0^T R_a0) is the rotation by the opening about bar a's z (its hinge axis)
        self.C = np.array([model.frame(b)[0].T @ model.frame(a)[0] for a, b, _ in piv])
        self.sign = np.ones(len(piv))

    def rotations(self, poses) -> tuple[np.ndarray, np.ndarray]:
        Ra = np.array([poses[i].rotation().matrix() for i in self.a])
        Rb = np.array([poses[i].rotation().matrix() for i in self.b])
        return Ra, Rb

    def __call__(self, poses) -> np.ndarray:
        Ra, Rb = self.rotations(poses)
        M = np.transpose(Ra, (0, 2, 1)) @ Rb @ self.C
        return np.arctan2(M[:, 1, 0], M[:, 0, 0])


class PivotSprings(LeafSystem):
    """Torsion springs and viscous dampers at the scissor pivots, as applied spatial forces: on bar b about the pivot's
    axis tau = -k (f - free) - c df/dt (f the opening, PivotGauge), -tau on bar a. Ports: inputs body_poses,
    body_spatial_velocities; output spatial_forces."""

    def __init__(self, gauge: PivotGauge, stiffness: np.ndarray, free: np.ndarray, damping: float):
        super().__init__()
        self.gauge = gauge
        self.k, self.free, self.c = np.asarray(stiffness, float), np.asarray(free, float), float(damping)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._vels = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        self._forces = []
        for i in (*gauge.b, *gauge.a):
            F = ExternallyAppliedSpatialForce()
            F.body_index = BodyIndex(i)
            F.p_BoBq_B = np.zeros(3)
            self._forces.append(F)
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._calc)

    def torques(self, poses, vels) -> tuple[np.ndarray, np.ndarray]:
        """(tau on bar b per pivot, N m; the pivots' axes in the world)."""
        g = self.gauge
        f = g(poses)
        n = g.rotations(poses)[0][:, :, 2]
        w = np.array([vels[i].rotational() for i in g.b]) - np.array([vels[i].rotational() for i in g.a])
        return -self.k * (f - self.free) - self.c * np.sum(w * n, axis=1), n

    def _calc(self, context, output):
        tau, n = self.torques(self._poses.Eval(context), self._vels.Eval(context))
        m = len(tau)
        for k, F in enumerate(self._forces):
            sgn = 1.0 if k < m else -1.0
            F.F_Bq_W = SpatialForce(sgn * tau[k % m] * n[k % m], np.zeros(3))
        output.set_value(self._forces)
