"""Load generated SDF into a MultibodyPlant and map geometry to plant coordinates."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, DiscreteContactApproximation, MultibodyPlant
from pydrake.multibody.tree import RpyFloatingJoint
from pydrake.systems.framework import DiagramBuilder

from tsdtm_drake.model.linkage import UnitConfig
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.sdf import ClosureStiffness, generate_sdf, tree_for
from tsdtm_drake.multibody.topology_graph import SpanningTree

DEFAULT_TIME_STEP = 1e-3  # s, discrete SAP plant


@dataclass
class RingPlant:
    """A finalized plant plus the bookkeeping that ties it to the mechanism."""

    mech: Mechanism
    closure: str
    plant: MultibodyPlant
    tree: SpanningTree
    sdf: str
    scene_graph: object = None
    builder: DiagramBuilder | None = None
    model_instance: object = None
    extra: object = None  # whatever the pre_finalize hook returned

    def body(self, name: str):
        return self.plant.GetBodyByName(name, self.model_instance)

    @cached_property
    def body_index(self) -> dict[str, int]:
        """Mechanism body name -> plant BodyIndex (as int), built once after parsing."""
        return {name: int(self.body(name).index()) for name in self.mech.bodies}

    def q_from_geometry(self, s: float | UnitConfig) -> np.ndarray:
        """Plant positions for deployment fraction s (or a solved unit configuration), from the closure solve."""
        poses = self.mech.poses(s, anchor="base")
        q = np.zeros(self.plant.num_positions())
        for root in self.tree.floating:
            joint = self.plant.GetJointByName(floating_joint_name(root), self.model_instance)
            i0 = joint.position_start()
            q[i0 : i0 + 3] = RollPitchYaw(RotationMatrix(poses[root].R)).vector()
            q[i0 + 3 : i0 + 6] = poses[root].p
        for j in self.tree.joints:
            joint = self.plant.GetJointByName(f"j_{j.child}", self.model_instance)
            if j.pin.kind == "revolute":
                val = poses[j.child].psi - poses[j.parent].psi
            else:
                val = float(self._slide_axis(j, poses) @ (poses[j.child].p - poses[j.parent].p)) - self._slide_reference[j.child]
            q[joint.position_start()] = val
        return q

    def _slide_axis(self, j, poses) -> np.ndarray:
        """A prismatic joint's axis in the world at `poses`: fixed in its parent (a post's never turns; a telescoping
        strut's sleeve does)."""
        if self.mech.bodies[j.parent].kind == "post":
            return j.pin.axis
        return poses[j.parent].R @ (self.mech.poses(1.0)[j.parent].R.T @ j.pin.axis)

    @cached_property
    def _slide_reference(self) -> dict[str, float]:
        """Each prismatic joint's parent-to-child offset along its axis in the deployed reference (q = 0 there)."""
        ref = self.mech.poses(self.mech.ref, anchor="base")
        return {j.child: float(j.pin.axis @ (ref[j.child].p - ref[j.parent].p)) for j in self.tree.joints if j.pin.kind != "revolute"}

    def v_from_geometry(self, vel: dict[str, tuple[np.ndarray, np.ndarray]], poses=None) -> np.ndarray:
        """Plant generalized velocities for body (angular, linear) world velocities (Mechanism.body_velocities):
        q_from_geometry differentiated joint by joint, so exact wherever the body velocities are. A slide on a turning
        parent (a telescoping strut) needs the bodies' `poses` too: its axis turns, and both bodies' origins lie on it,
        so the slide rate is the turned axis times the velocity difference."""
        v = np.zeros(self.plant.num_velocities())
        for root in self.tree.floating:  # RpyFloatingJoint from world: v = [w_WB, v_WBo], as q_from_geometry sets its pose
            i0 = self.plant.GetJointByName(floating_joint_name(root), self.model_instance).velocity_start()
            v[i0 : i0 + 3], v[i0 + 3 : i0 + 6] = vel[root][0], vel[root][1]
        for j in self.tree.joints:
            joint = self.plant.GetJointByName(f"j_{j.child}", self.model_instance)
            k = 0 if j.pin.kind == "revolute" else 1  # psi rate about the pin axis, or slide rate along it
            axis = j.pin.axis
            if k == 1 and self.mech.bodies[j.parent].kind != "post":
                if poses is None:
                    raise ValueError(f"v_from_geometry: the slide {j.pin.name} turns with {j.parent}; pass the bodies' poses")
                axis = self._slide_axis(j, poses)
            v[joint.velocity_start()] = float(axis @ (vel[j.child][k] - vel[j.parent][k]))
        return v

    @cached_property
    def closure_local(self) -> list[tuple[int, np.ndarray, int, np.ndarray]]:
        """(body A index, 3x2 points in A, body B index, 3x2 points in B) for each closing hinge: the pin's two
        points half a pin length either side of its centre, along its axis."""
        half = self.mech.pin_length / 2
        ref = self.mech.poses(1.0)
        out = []
        for c in self.tree.closures:
            pa, pb = self.mech.local_point(c.pin, c.body_a), self.mech.local_point(c.pin, c.body_b)
            na, nb = ref[c.body_a].R.T @ c.pin.axis, ref[c.body_b].R.T @ c.pin.axis
            out.append((self.body_index[c.body_a], np.column_stack([pa - half * na, pa + half * na]),
                        self.body_index[c.body_b], np.column_stack([pb - half * nb, pb + half * nb])))
        return out

    @cached_property
    def _closure_arrays(self) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """closure_local stacked: the bodies it reads, and per closing hinge the slots of A and B in that list and
        their (3, 2) local points."""
        bodies = sorted({i for ia, _, ib, _ in self.closure_local for i in (ia, ib)})
        slot = {b: k for k, b in enumerate(bodies)}
        a = np.array([slot[ia] for ia, _, _, _ in self.closure_local], dtype=int)
        b = np.array([slot[ib] for _, _, ib, _ in self.closure_local], dtype=int)
        pa = np.array([x for _, x, _, _ in self.closure_local]).reshape(-1, 3, 2)
        pb = np.array([x for _, _, _, x in self.closure_local]).reshape(-1, 3, 2)
        return bodies, a, b, pa, pb

    def closure_points_from_poses(self, poses) -> tuple[np.ndarray, np.ndarray]:
        """World positions of both sides of each closing pin from the plant's body poses: two (n, 3) arrays, the
        pins' two points along the axis in turn (A side, B side)."""
        bodies, a, b, pa, pb = self._closure_arrays
        if not len(a):
            return np.zeros((0, 3)), np.zeros((0, 3))
        X = np.array([poses[i].GetAsMatrix34() for i in bodies])
        wa = X[a, :, :3] @ pa + X[a, :, 3:]
        wb = X[b, :, :3] @ pb + X[b, :, 3:]
        return wa.transpose(0, 2, 1).reshape(-1, 3), wb.transpose(0, 2, 1).reshape(-1, 3)

    def closure_residual_from_poses(self, poses) -> float:
        """Largest pin mismatch (m) over the closing hinges, from the plant's body poses."""
        wa, wb = self.closure_points_from_poses(poses)
        return float(np.max(np.linalg.norm(wa - wb, axis=1))) if len(wa) else 0.0

    def closure_residual(self, context) -> float:
        return self.closure_residual_from_poses(self.plant.get_body_poses_output_port().Eval(context))


def floating_joint_name(root: str) -> str:
    return f"float_{root}"


def load_plant(
    mech: Mechanism,
    closure: str = "constraint",
    time_step: float | None = None,
    stiffness: ClosureStiffness | None = None,
    with_scene_graph: bool = False,
    gravity: bool = False,
    sdf_text: str | None = None,
    pre_finalize=None,
    tree: SpanningTree | str | None = None,
    visual_radius: float = 0.0,
) -> RingPlant:
    """Parse the mechanism's SDF into a finalized plant.

    ``constraint`` closures need a discrete SAP plant (default step 1 ms);
    ``bushing`` closures give a continuous-time plant unless a step is given.
    ``tree``: ``forest`` (default for a ring with constraints) | ``single`` (default for one unit and
    for bushings), or a decomposition; ``sdf_text`` must have been generated with the same one. Each floating root
    gets an explicit roll-pitch-yaw floating joint (``float_<root>``) so that nq = nv (posts stay
    upright, far from the pitch singularity).
    """
    tree = tree_for(mech, closure, tree)
    sdf = generate_sdf(mech, closure, stiffness, tree, visual_radius) if sdf_text is None else sdf_text
    if time_step is None:
        time_step = DEFAULT_TIME_STEP if closure == "constraint" else 0.0
    builder = None
    scene_graph = None
    if with_scene_graph:
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    else:
        plant = MultibodyPlant(time_step)
    if time_step > 0:
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
        # live output ports: a sampled port would feed cable and latch logic kinematics one step old
        plant.SetUseSampledOutputPorts(False)
    (instance,) = Parser(plant).AddModelsFromString(sdf, "sdf")
    ref = mech.poses(1.0)
    for root in tree.floating:
        joint = plant.AddJoint(RpyFloatingJoint(floating_joint_name(root), plant.world_frame(), plant.GetBodyByName(root, instance).body_frame()))
        joint.set_default_angles(RollPitchYaw(RotationMatrix(ref[root].R)).vector())
        joint.set_default_translation(ref[root].p)
    if not gravity:
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    extra = pre_finalize(plant, instance) if pre_finalize is not None else None
    plant.Finalize()
    return RingPlant(mech, closure, plant, tree, sdf, scene_graph, builder, instance, extra)
