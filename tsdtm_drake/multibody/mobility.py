"""Mobility: counting formulas beside the numerical rank of the loop-closure Jacobian.

Each closing hinge contributes five rows (three translations, two rotations
normal to the hinge axis), built from the plant's own frame Jacobians. The
mobility is nv - rank, with rank counted as singular values above
``tol * sigma_max``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from tsdtm_drake.config import load_catalog
from tsdtm_drake.model.mechanism import frame_from_axis
from tsdtm_drake.multibody.plant import RingPlant


@dataclass
class MobilityReport:
    bodies: int  # moving bodies (the base post is ground)
    joints: int  # one-DoF joints, tree and closing, each pin between k bodies counted k-1 times
    closures: int  # closing hinges
    grubler: int  # planar Gruebler for a single unit, spatial Kutzbach-Gruebler for a ring
    grubler_formula: str
    numerical: int
    tolerance: float
    deployment_fraction: float
    singular_values_near_gap: list[float]
    redundant_constraints: int

    def as_dict(self) -> dict:
        return asdict(self)


def closure_jacobian(rp: RingPlant, context) -> np.ndarray:
    plant = rp.plant
    world = plant.world_frame()
    ref = rp.mech.poses(1.0)
    rows = []
    for c in rp.tree.closures:
        fa, fb = rp.body(c.body_a).body_frame(), rp.body(c.body_b).body_frame()
        pa, pb = rp.mech.local_point(c.pin, c.body_a), rp.mech.local_point(c.pin, c.body_b)
        Ja = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, fa, pa, world, world)
        Jb = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, fb, pb, world, world)
        d = Ja - Jb
        Ra = plant.EvalBodyPoseInWorld(context, rp.body(c.body_a)).rotation().matrix()
        axis = Ra @ (ref[c.body_a].R.T @ c.pin.axis)
        perp = frame_from_axis(axis, 2)  # columns 0, 1: the hinge's two bending directions (chosen without a near-tie)
        n1, n2 = perp[:, 0], perp[:, 1]
        rows.append(d[3:, :])
        rows.append(np.vstack([n1 @ d[:3, :], n2 @ d[:3, :]]))
    return np.vstack(rows) if rows else np.zeros((0, plant.num_velocities()))


def mobility(rp: RingPlant, s: float | None = None, tol: float | None = None) -> MobilityReport:
    """Mobility at deployment fraction s (default away from the locked, singular deployed state)."""
    d = load_catalog().defaults
    s = d.mobility_fraction if s is None else s
    tol = d.mobility_rank_tolerance if tol is None else tol
    plant = rp.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, rp.q_from_geometry(s))
    J = closure_jacobian(rp, ctx)
    nv = plant.num_velocities()
    sv = np.linalg.svd(J, compute_uv=False) if J.size else np.zeros(0)
    rank = int(np.sum(sv > tol * (sv[0] if sv.size else 1.0)))
    lo = max(rank - 2, 0)
    mech = rp.mech
    n_moving = len(mech.bodies) - 1
    joints = sum(len(p.bodies) - 1 for p in mech.pins)
    if mech.n_units == 1:
        grubler = 3 * n_moving - 2 * joints
        formula = f"planar: 3(n-1) - 2j = 3*{n_moving} - 2*{joints}"
    else:
        grubler = 6 * n_moving - 5 * joints
        formula = f"spatial: 6(n-1) - 5j = 6*{n_moving} - 5*{joints}"
    return MobilityReport(
        bodies=n_moving,
        joints=joints,
        closures=len(rp.tree.closures),
        grubler=grubler,
        grubler_formula=formula,
        numerical=nv - rank,
        tolerance=tol,
        deployment_fraction=s,
        singular_values_near_gap=[float(x) for x in sv[lo : rank + 2]],
        redundant_constraints=J.shape[0] - rank,
    )
