"""The compliant chord-hinge latch: its inertia along the hinge from the plant, its stiffness and damping set in the
plant's context, the step it needs, and a logger-side system that reports its load and the hinges' fold rates.

A latch is a pair of SAP compliant distance constraints acting as a couple (`multibody.hinges.add_latch_springs`):
implicit inside the SAP step, switched with the constraints' active status like the weld. SAP caps a distance
constraint's stiffness at what the step resolves (near-rigid parameter 0.1, fixed in Drake 1.51): above the cap the
latch acts softer than its data (`latch_hold_deflection_ratio` in the metrics shows it). Its rotational stiffness about the hinge axis is
k_theta = k_pawl r^2 (data: deployment.json `latch`); its damping follows from a damping ratio and the plant's
inertia along the hinge at lock-up, I_eff = 1 / (J_f N (N^T M N)^-1 N^T J_f^T), J_f the fold rate's Jacobian and N a
basis of the velocities the closure constraints allow (the chord straight: the dead centre, where each hinge folds
independently of the other to first order).
"""

from __future__ import annotations

import math
from operator import itemgetter

import numpy as np
import scipy.linalg
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import DistanceConstraintParams
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from tsdtm_drake.multibody.hinges import Hinge, LatchSpring
from tsdtm_drake.multibody.plant import RingPlant


def closure_jacobian(rp: RingPlant, ctx) -> np.ndarray:
    """Rows: the relative translational velocity of both points of every closing pin (the ball constraints), nv columns."""
    plant, W = rp.plant, rp.plant.world_frame()
    rows = []
    for ia, pa, ib, pb in rp.closure_local:
        fa, fb = plant.get_body(BodyIndex(ia)).body_frame(), plant.get_body(BodyIndex(ib)).body_frame()
        for k in range(pa.shape[1]):
            rows.append(plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, fa, pa[:, k], W, W)
                        - plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, fb, pb[:, k], W, W))
    return np.vstack(rows) if rows else np.zeros((0, plant.num_velocities()))


def fold_jacobian(rp: RingPlant, hs: list[Hinge], ctx) -> np.ndarray:
    """d(fold)/dv of each hinge: sign * axis . (w_A - w_B)."""
    plant, W = rp.plant, rp.plant.world_frame()

    def jw(name: str) -> np.ndarray:
        return plant.CalcJacobianAngularVelocity(ctx, JacobianWrtVariable.kV, rp.body(name).body_frame(), W, W)

    return np.array([h.sign * h.axis @ (jw(h.body_a) - jw(h.body_b)) for h in hs])


def hinge_inverse_inertia(rp: RingPlant, hs: list[Hinge], q: np.ndarray, rcond: float = 1e-9) -> np.ndarray:
    """J_f N (N^T M N)^-1 N^T J_f^T at positions q: the inverse mass matrix along the hinges' folds on the velocities the
    closures allow (N from the SVD of the closure Jacobian; rcond relative to its largest singular value)."""
    plant = rp.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    N = scipy.linalg.null_space(closure_jacobian(rp, ctx), rcond=rcond)
    Jn = fold_jacobian(rp, hs, ctx) @ N
    return Jn @ np.linalg.solve(N.T @ plant.CalcMassMatrix(ctx) @ N, Jn.T)


def hinge_inertia(rp: RingPlant, hs: list[Hinge]) -> np.ndarray:
    """I_eff of each hinge (kg m^2) at lock-up, the chords straight (the closed loop's dead centre)."""
    return 1.0 / np.diag(hinge_inverse_inertia(rp, hs, rp.q_from_geometry(1.0)))


def latch_damping(stiffness: float, inertia: np.ndarray, damping_ratio: float) -> np.ndarray:
    """c_theta = 2 zeta sqrt(k_theta I_eff), N m s/rad, per hinge."""
    return 2.0 * damping_ratio * np.sqrt(stiffness * np.asarray(inertia))


def set_latch_params(plant, ctx, springs: list[LatchSpring], stiffness: float, damping: np.ndarray) -> None:
    """Rotational stiffness (N m/rad) and damping (N m s/rad, per hinge) into the distance-constraint pairs in `ctx`: each
    of a pair carries half, along the constraint divided by the lever arm squared."""
    for s, c in zip(springs, np.broadcast_to(damping, (len(springs),)), strict=True):
        for cid, p, q in zip(s.constraints, s.p_AP, s.p_BQ, strict=True):
            plant.SetDistanceConstraintParams(ctx, cid, DistanceConstraintParams(
                BodyIndex(s.body_a), p, BodyIndex(s.body_b), q, s.distance, 0.5 * stiffness / s.lever**2, 0.5 * float(c) / s.lever**2))


def pawl_forces(s: LatchSpring, k: float, c: float, X, V) -> float:
    """The pawl force of one latch, the couple about the hinge over the lever arm: the sum of its pair's forces
    k (d - d0) + c d' (each constraint's k and c), from the body poses X and spatial velocities V."""
    Xa, Xb = X[s.body_a], X[s.body_b]
    total = 0.0
    for p, q in zip(s.p_AP, s.p_BQ, strict=True):
        d_vec = Xb.multiply(q) - Xa.multiply(p)
        v_rel = V[s.body_b].Shift(Xb.rotation().multiply(q)).translational() - V[s.body_a].Shift(Xa.rotation().multiply(p)).translational()
        d = float(np.linalg.norm(d_vec))
        total += k * (d - s.distance) + c * float(d_vec @ v_rel) / d
    return total


def latch_frequency(stiffness: float, rp: RingPlant, hs: list[Hinge]) -> np.ndarray:
    """Undamped angular frequencies (rad/s) of the latched hinges at lock-up: sqrt of the eigenvalues of
    k_theta J_f M_N^-1 J_f^T (the latches' stiffness on the plant's inverse inertia along the folds)."""
    lam = np.linalg.eigvalsh(stiffness * hinge_inverse_inertia(rp, hs, rp.q_from_geometry(1.0)))
    return np.sqrt(np.maximum(lam, 0.0))


def resolving_step(omega: float, fraction: float) -> float:
    """The plant step at which a latch of angular frequency omega is resolved: omega h = fraction."""
    return fraction / omega if omega > 0 else math.inf


class LatchLoads(LeafSystem):
    """From the plant's body poses and spatial velocities: each hinge's fold rate (rad/s) and, for compliant latches, the
    pawl force it would carry if engaged (`pawl_forces`, N), for logging every step (engaged or not: the metrics mask by
    the latch times)."""

    def __init__(self, hs: list[Hinge], body_index: dict[str, int], springs: list[LatchSpring] | None,
                 stiffness: float = 0.0, damping: np.ndarray | None = None):
        super().__init__()
        self.hs = hs
        self.ia = [body_index[h.body_a] for h in hs]
        self.ib = [body_index[h.body_b] for h in hs]
        # the fold rate, every step (the hot path): the bodies' angular velocities read once each, one product for all
        self._rate_bodies = sorted(set(self.ia) | set(self.ib))
        slot = {i: k for k, i in enumerate(self._rate_bodies)}
        self._ja, self._jb = [slot[i] for i in self.ia], [slot[i] for i in self.ib]
        self._signed_axes = np.array([h.sign * np.asarray(h.axis, dtype=float) for h in hs]).reshape(len(hs), 3)
        self.springs = springs or []
        self.k = [0.5 * stiffness / s.lever**2 for s in self.springs]  # each constraint of a pair
        self.c = [] if damping is None else [0.5 * float(c) / s.lever**2 for s, c in zip(self.springs, np.broadcast_to(damping, (len(self.springs),)),
                                                                                           strict=True)]
        # per constraint (two per latch, in order): bodies, points, free length, k and c; the forces in one array pass
        sp = self.springs
        self._ca = np.array([s.body_a for s in sp for _ in s.p_AP], dtype=int)
        self._cb = np.array([s.body_b for s in sp for _ in s.p_BQ], dtype=int)
        self._p = np.array([p for s in sp for p in s.p_AP], dtype=float).reshape(-1, 3)
        self._q = np.array([q for s in sp for q in s.p_BQ], dtype=float).reshape(-1, 3)
        self._d0 = np.array([s.distance for s in sp for _ in s.p_AP])
        self._ck = np.array([k for s, k in zip(sp, self.k, strict=True) for _ in s.p_AP])
        self._cc = np.array([c for s, c in zip(sp, self.c, strict=True) for _ in s.p_AP]) if self.c else np.zeros(len(self._d0))
        self._bodies, self._slot = np.unique(np.concatenate([self._ca, self._cb]), return_inverse=True)
        self._pick = itemgetter(*(int(b) for b in self._bodies)) if len(self._bodies) > 1 else None
        n = len(hs)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._vels = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        self.DeclareVectorOutputPort("fold_rate", n, self._calc_rate)
        self.DeclareVectorOutputPort("latch_force", n, self._calc_force)

    def _calc_rate(self, context, output):
        V = self._vels.Eval(context)
        w = np.array([V[i].rotational() for i in self._rate_bodies]).reshape(-1, 3)
        output.SetFromVector(np.einsum("ij,ij->i", self._signed_axes, w[self._ja] - w[self._jb]))

    def _calc_force(self, context, output):
        if not self.springs:
            output.SetFromVector(np.full(len(self.hs), np.nan))
            return
        output.SetFromVector(self.pawl_forces(self._poses.Eval(context), self._vels.Eval(context)))

    def pawl_forces(self, X, V) -> np.ndarray:
        """`pawl_forces` of every latch from the body poses X and spatial velocities V, in one array pass (a latch's
        pair summed in its order; the same sums to rounding)."""
        bodies = self._pick(X) if self._pick is not None else (X[int(self._bodies[0])],)
        vels = self._pick(V) if self._pick is not None else (V[int(self._bodies[0])],)
        M = np.array([x.GetAsMatrix34() for x in bodies])[self._slot]
        W = np.array([v.get_coeffs() for v in vels])[self._slot]
        n = len(self._d0)
        Ma, Mb, Wa, Wb = M[:n], M[n:], W[:n], W[n:]
        ra, rb = (Ma[:, :, :3] @ self._p[:, :, None])[:, :, 0], (Mb[:, :, :3] @ self._q[:, :, None])[:, :, 0]
        d_vec = (Mb[:, :, 3] + rb) - (Ma[:, :, 3] + ra)
        v_rel = (Wb[:, 3:] + np.cross(Wb[:, :3], rb)) - (Wa[:, 3:] + np.cross(Wa[:, :3], ra))
        d = np.sqrt((d_vec * d_vec).sum(axis=1))
        f = self._ck * (d - self._d0) + self._cc * (d_vec * v_rel).sum(axis=1) / d
        return f[0::2] + f[1::2]
