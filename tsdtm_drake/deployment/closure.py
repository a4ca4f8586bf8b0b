"""Compliant loop closures for the discrete deployment plant (deployment.json `closure`, model "compliant").

The SDF closes each loop with two SAP ball constraints a pin length apart along the hinge axis (multibody/sdf.py), which
SAP treats as near-rigid: their regularised stiffness grows as 1 / h^2. Here each of those pin points is held instead by
three SAP compliant distance constraints of length `offset` from the point on body A to three points on body B, along
orthogonal axes: to first order a spring of the pin-lug stiffness k in each direction, with the hinge axis free (the two
points on it), implicit in the SAP step like the ball. Their damping is a damping ratio of the stiffest closure mode,
c = 2 zeta sqrt(k m), m = 1 / lambda_max(J M^-1 J^T) on the plant's mass matrix at lock-up.
"""

from __future__ import annotations

import math
import re

import numpy as np
from pydrake.multibody.plant import DistanceConstraintParams
from pydrake.multibody.tree import BodyIndex

from tsdtm_drake.deployment.config import ClosureConfig
from tsdtm_drake.deployment.latch import closure_jacobian
from tsdtm_drake.model.mechanism import Mechanism, frame_from_axis
from tsdtm_drake.multibody.plant import RingPlant
from tsdtm_drake.multibody.topology_graph import SpanningTree

_BALL = re.compile(r"\s*<drake:ball_constraint>.*?</drake:ball_constraint>", re.S)


def without_balls(sdf: str) -> str:
    """The SDF text with its ball constraints removed (the compliant closures replace them)."""
    return _BALL.sub("", sdf)


def add_compliant_closures(plant, instance, mech: Mechanism, tree: SpanningTree, cfg: ClosureConfig) -> list:
    """Three distance constraints per pin point (two per closing hinge, as the balls), before Finalize: from the point on A
    to the point plus `offset` along each axis of a frame on B (the hinge axis and two normals). Stiffness and damping
    are set in the context (`set_closure_params`). Returns the constraints as (id, body A, p_AP, body B, p_BQ)."""
    half = mech.pin_length / 2
    ref = mech.poses(1.0)
    out = []
    for c in tree.closures:
        A, B = plant.GetBodyByName(c.body_a, instance), plant.GetBodyByName(c.body_b, instance)
        pa, pb = mech.local_point(c.pin, c.body_a), mech.local_point(c.pin, c.body_b)
        na, nb = ref[c.body_a].R.T @ c.pin.axis, ref[c.body_b].R.T @ c.pin.axis
        axes_b = ref[c.body_b].R.T @ frame_from_axis(c.pin.axis, 2)  # columns: world frame about the axis, in B
        for sgn in (-1.0, 1.0):
            p, q = pa + sgn * half * na, pb + sgn * half * nb
            for k in range(3):
                qk = q + cfg.offset * axes_b[:, k]
                cid = plant.AddDistanceConstraint(A, p, B, qk, cfg.offset)
                out.append((cid, int(A.index()), p, int(B.index()), qk))
    return out


def closure_inverse_mass(rp: RingPlant, q: np.ndarray) -> float:
    """lambda_max(J M^-1 J^T) at positions q (1/kg), J the pins' relative translational velocities (latch.closure_jacobian)."""
    plant = rp.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    J = closure_jacobian(rp, ctx)
    if not len(J):
        return 0.0
    return float(np.linalg.eigvalsh(J @ np.linalg.solve(plant.CalcMassMatrix(ctx), J.T)).max())


def closure_frequency(rp: RingPlant, cfg: ClosureConfig) -> float:
    """The stiffest closure mode's angular frequency (rad/s) at lock-up, sqrt(k lambda_max(J M^-1 J^T)): an upper bound of
    the compliant pins' modes (the rest of the plant only adds mass to them)."""
    return math.sqrt(cfg.stiffness * closure_inverse_mass(rp, rp.q_from_geometry(1.0)))


def closure_damping(rp: RingPlant, cfg: ClosureConfig) -> float:
    """c = 2 zeta sqrt(k m) of each distance constraint, m = 1 / lambda_max(J M^-1 J^T) at lock-up (N s/m)."""
    return 2.0 * cfg.damping_ratio * math.sqrt(cfg.stiffness / closure_inverse_mass(rp, rp.q_from_geometry(1.0)))


def set_closure_params(plant, ctx, constraints: list, cfg: ClosureConfig, damping: float) -> None:
    """Stiffness and damping of every compliant closure constraint into `ctx`."""
    for cid, ia, p, ib, q in constraints:
        plant.SetDistanceConstraintParams(ctx, cid, DistanceConstraintParams(BodyIndex(ia), p, BodyIndex(ib), q, cfg.offset,
                                                                             cfg.stiffness, damping))
