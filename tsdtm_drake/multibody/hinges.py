"""Chord-hinge torsion springs and latches, added to the plant before Finalize.

A hinge spring acts between the two chord links at a chord hinge (E, F) about the
unit normal. Its fold angle delta is 0 when the chord is straight (lock) and positive
towards the outward fold. The spring pushes towards positive delta with torque
k (delta_free - delta), i.e. potential 1/2 k (delta_free - delta)^2, delta_free < pi so
it still pushes when stowed. It is a drake LinearBushingRollPitchYaw with yaw stiffness
only, its C frame turned by delta_free so that the bushing's yaw is delta - delta_free:
a C++ force element, cheap in the SAP loop and valid in continuous AutoDiff plants.

The latch is a constraint between the same two links, switched on by the deployment driver
at lock-up: a SAP weld built straight (the deployed reference), or a compliant pawl, a pair of
SAP distance constraints between points on the two links whose lengths change with the fold and
whose forces form a couple about the hinge axis (see `add_latch_springs`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import itemgetter, methodcaller

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import FixedOffsetFrame, LinearBushingRollPitchYaw

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism


@dataclass(frozen=True)
class Hinge:
    """A chord hinge of one unit: its two links, the node, and the outward-fold sign about the axis."""

    unit: int
    node: str
    body_a: str
    body_b: str
    far_a: np.ndarray  # direction from the hinge along A, in A's frame
    far_b: np.ndarray
    axis: np.ndarray  # world
    sign: float


def hinge_links(mech: Mechanism, node: str) -> tuple[str, str, str, str]:
    links = [k for k, v in mech.unit.active_links.items() if node in v["nodes"]]
    if len(links) != 2:
        raise InputError("variant", f"chord hinge {node} needs exactly two links; "
                         f"'{mech.spec.variant}' cannot be deployed by the chord cable")
    far = [next(m for m in (mech.unit.active_links[k]["nodes"][0], mech.unit.active_links[k]["nodes"][-1]) if m != node)
           for k in links]
    return links[0], links[1], far[0], far[1]


def _fold(R_a: np.ndarray, R_b: np.ndarray, h: Hinge) -> float:
    da, mb = R_a @ h.far_a, -(R_b @ h.far_b)
    return h.sign * math.atan2(float(h.axis @ np.cross(mb, da)), float(mb @ da))


def hinges(mech: Mechanism, nodes: list[str]) -> list[Hinge]:
    stowed = mech.poses(0.0)
    out = []
    loc = mech.unit.local_nodes
    for i in range(mech.n_units):
        for node in nodes:
            la, lb, fa, fb = hinge_links(mech, node)
            da = np.r_[loc[la][fa] - loc[la][node], 0.0]
            db = np.r_[loc[lb][fb] - loc[lb][node], 0.0]
            h = Hinge(i, node, mech.link_body(i, la), mech.link_body(i, lb), da / np.linalg.norm(da), db / np.linalg.norm(db),
                      mech.unit_normal(i), 1.0)
            sign = 1.0 if _fold(stowed[h.body_a].R, stowed[h.body_b].R, h) > 0 else -1.0
            out.append(Hinge(h.unit, h.node, h.body_a, h.body_b, h.far_a, h.far_b, h.axis, sign))
    return out


_AS_MATRIX34 = methodcaller("GetAsMatrix34")


class FoldGauge:
    """Fold angles of many hinges at once from the plant's body poses: the per-step latch check and the logs' folds."""

    def __init__(self, hs: list[Hinge], body_index: dict[str, int]):
        names = sorted({h.body_a for h in hs} | {h.body_b for h in hs})
        slot = {n: k for k, n in enumerate(names)}
        self.bodies = [body_index[n] for n in names]
        self._pick = itemgetter(*self.bodies) if len(self.bodies) > 1 else (lambda seq: (seq[self.bodies[0]],))
        self.a = np.array([slot[h.body_a] for h in hs], dtype=int)
        self.b = np.array([slot[h.body_b] for h in hs], dtype=int)
        self.far_a = np.array([h.far_a for h in hs]).reshape(-1, 3, 1)
        self.far_b = np.array([h.far_b for h in hs]).reshape(-1, 3, 1)
        self.axis = np.array([h.axis for h in hs]).reshape(-1, 3)
        self.sign = np.array([h.sign for h in hs])

    def __call__(self, poses) -> np.ndarray:
        """Signed fold angles (rad), one per hinge, from a list of body poses (the plant's body_poses port)."""
        R = np.array(list(map(_AS_MATRIX34, self._pick(poses))))[:, :, :3]  # one call per body, any scalar type
        da = (R[self.a] @ self.far_a)[:, :, 0]
        mb = -(R[self.b] @ self.far_b)[:, :, 0]
        n = self.axis
        # axis . (mb x da), written out: np.cross costs more than the rest of the call on these small arrays
        triple = (n[:, 0] * (mb[:, 1] * da[:, 2] - mb[:, 2] * da[:, 1]) + n[:, 1] * (mb[:, 2] * da[:, 0] - mb[:, 0] * da[:, 2])
                  + n[:, 2] * (mb[:, 0] * da[:, 1] - mb[:, 1] * da[:, 0]))
        return self.sign * np.arctan2(triple, (mb * da).sum(axis=1))


def fold_angles(poses, body_index: dict[str, int], hs: list[Hinge]) -> np.ndarray:
    """Fold angles (rad) of the hinges from the plant's body poses."""
    return FoldGauge(hs, body_index)(poses)


def fold_angles_from_geometry(mech: Mechanism, poses, hs: list[Hinge]) -> np.ndarray:
    return np.array([_fold(poses[h.body_a].R, poses[h.body_b].R, h) for h in hs])


def fold_rates_from_geometry(mech: Mechanism, velocities: dict[str, tuple[np.ndarray, np.ndarray]], hs: list[Hinge]) -> np.ndarray:
    """d(fold)/dtheta of each hinge from the bodies' angular velocities per unit theta rate (Mechanism.body_velocities):
    the fold is the angle from B's direction to A's about the hinge axis, so its rate is (w_A - w_B) . axis."""
    return np.array([h.sign * float(h.axis @ (velocities[h.body_a][0] - velocities[h.body_b][0])) for h in hs])


def _hinge_frame(mech: Mechanism, h: Hinge, body: str, ref=None) -> RigidTransform:
    """Frame at the hinge point in `body` with z along the hinge axis and x along A's direction (reference)."""
    ref = mech.poses(mech.ref) if ref is None else ref
    link = mech.bodies[body].link
    p = np.r_[mech.unit.local_nodes[link][h.node], 0.0]
    za = ref[h.body_a].R.T @ h.axis
    xa = h.far_a
    R_AF = np.column_stack([xa, np.cross(za, xa), za])
    R_BF = ref[body].R.T @ ref[h.body_a].R @ R_AF
    return RigidTransform(RotationMatrix(R_BF), p)


def add_hinge_springs(plant, instance, mech: Mechanism, hs: list[Hinge], stiffness: float, free_angle: float,
                      damping: float = 0.0) -> list:
    """Yaw-only bushings (spring + viscous hinge friction) at the chord hinges; returns the force elements."""
    if not (stiffness >= 0 and 0 < free_angle < math.pi):
        raise InputError("springs", "need stiffness >= 0 and 0 < free angle < 180 deg")
    out = []
    ref = mech.poses(mech.ref)  # once: placing the ring's bodies is the slow part
    for h in hs:
        A = plant.GetBodyByName(h.body_a, instance)
        B = plant.GetBodyByName(h.body_b, instance)
        X_AF = _hinge_frame(mech, h, h.body_a, ref)
        X_BF = _hinge_frame(mech, h, h.body_b, ref)
        # C turned so the bushing's yaw (C relative to A about z) is delta - delta_free
        X_BC = X_BF.multiply(RigidTransform(RotationMatrix.MakeZRotation(h.sign * free_angle)))
        fa = plant.AddFrame(FixedOffsetFrame(f"spring_{h.body_a}_{h.node}_A", A.body_frame(), X_AF))
        fc = plant.AddFrame(FixedOffsetFrame(f"spring_{h.body_b}_{h.node}_C", B.body_frame(), X_BC))
        out.append(plant.AddForceElement(LinearBushingRollPitchYaw(fa, fc, [0, 0, stiffness], [0, 0, damping], [0, 0, 0], [0, 0, 0])))
    return out


def add_latch_welds(plant, instance, mech: Mechanism, hs: list[Hinge], fold: float = 0.0) -> list:
    """Weld constraints that lock each chord hinge at `fold` (rad, signed as the fold gauge; 0: straight); the driver
    activates them at lock-up."""
    ids = []
    ref = mech.poses(mech.ref)
    for h in hs:
        X_AP = _hinge_frame(mech, h, h.body_a, ref)
        # at fold f, A's hinge frame is B's turned by sign * f about the hinge axis (the fold rate is sign * axis . (w_A - w_B))
        X_BQ = _hinge_frame(mech, h, h.body_b, ref) @ RigidTransform(RotationMatrix.MakeZRotation(h.sign * fold))
        ids.append(plant.AddWeldConstraint(plant.GetBodyByName(h.body_a, instance), X_AP,
                                           plant.GetBodyByName(h.body_b, instance), X_BQ))
    return ids


@dataclass(frozen=True)
class LatchSpring:
    """A compliant latch: two SAP distance constraints between points P_i on A and Q_i on B, free length `distance` at the
    straight chord. In the hinge frame (z the axis, x along A) P_1 = rho y, Q_1 = -rho x and P_2 = -rho y, Q_2 = rho x,
    rho = sqrt(2) `lever`: at fold phi both lengths are rho sqrt(2 + 2 sin(+-phi)), so d(length)/d(fold) = lever at
    straight, and their forces are equal and opposite: a couple about the hinge axis, no load on the hinge pin. A spring
    k along each is a rotational stiffness 2 k lever^2 (bilateral: it resists folding and over-centre travel)."""

    constraints: tuple  # two MultibodyConstraintIds
    body_a: int  # BodyIndex as int
    p_AP: tuple[np.ndarray, np.ndarray]
    body_b: int
    p_BQ: tuple[np.ndarray, np.ndarray]
    distance: float
    lever: float


def add_latch_springs(plant, instance, mech: Mechanism, hs: list[Hinge], lever: float) -> list[LatchSpring]:
    """Compliant distance-constraint pairs at the chord hinges (stiffness and damping are set in the context later, from
    the plant's inertia along each hinge); the driver activates them at lock-up."""
    if not lever > 0:
        raise InputError("latch.pawl_radius_m", f"must be > 0, got {lever}")
    out = []
    ref = mech.poses(mech.ref)
    rho = math.sqrt(2.0) * lever
    for h in hs:
        A, B = plant.GetBodyByName(h.body_a, instance), plant.GetBodyByName(h.body_b, instance)
        X_AF, X_BF = _hinge_frame(mech, h, h.body_a, ref), _hinge_frame(mech, h, h.body_b, ref)
        p_AP = tuple(X_AF.multiply(np.array([0.0, s * rho, 0.0])) for s in (1.0, -1.0))
        p_BQ = tuple(X_BF.multiply(np.array([-s * rho, 0.0, 0.0])) for s in (1.0, -1.0))
        ids = tuple(plant.AddDistanceConstraint(A, p, B, q, 2.0 * lever) for p, q in zip(p_AP, p_BQ, strict=True))
        out.append(LatchSpring(ids, int(A.index()), p_AP, int(B.index()), p_BQ, 2.0 * lever, lever))
    return out
