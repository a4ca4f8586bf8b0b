"""The kinematic cross-check reads a discrete plant's logged state at the midpoint of the step that ended at it."""

import numpy as np
from pydrake.systems.analysis import Simulator

from tsdtm_drake.deployment.kinematics import step_midpoints
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.plant import load_plant


def test_step_midpoints_invert_the_sap_update_with_floating_posts():
    """A SAP step of the 3-unit ring (posts on rpy floating joints, N(q) != I) from a state with arbitrary velocities:
    the recovered midpoint is (q_n + q_n+1) / 2 and its velocity maps to the step's secant (q_n+1 - q_n) / h.

    Each fixed-point pass shrinks q_n's error by rho ~ h |dN/dq| |v| (rpy rates: |dN/dq| ~ 1 / cos(pitch)^2); three
    passes from q_n+1 (error h |q_dot|) leave rho^3 h |q_dot|: with |v| <= 0.3 and pitch within 0.3 rad, rho <= 3.3e-3,
    3.6e-8 * h |q_dot|, so 1e-6 h |q_dot| bounds it with room for the rounding of the maps."""
    rp = load_plant(Mechanism(RingSpec(units=3)), "constraint", time_step=0.01)
    plant, h = rp.plant, rp.plant.time_step()
    sim = Simulator(plant)
    ctx = sim.get_mutable_context()
    rng = np.random.default_rng(3)
    q0 = rp.q_from_geometry(0.5)
    plant.SetPositions(ctx, q0)
    plant.SetVelocities(ctx, rng.uniform(-0.3, 0.3, plant.num_velocities()))
    assert any(plant.get_joint(j).type_name() == "rpy_floating" for j in plant.GetJointIndices())
    sim.AdvanceTo(h)
    x1 = plant.GetPositionsAndVelocities(ctx)
    q1 = x1[: plant.num_positions()]
    qdot = (q1 - q0) / h
    mid = step_midpoints(plant, x1[None, :], h)[0]
    qm, vm = mid[: plant.num_positions()], mid[plant.num_positions():]
    scale = h * np.max(np.abs(qdot))
    assert np.max(np.abs(qm - 0.5 * (q0 + q1))) < 1e-6 * scale
    c = plant.CreateDefaultContext()
    plant.SetPositions(c, qm)
    assert np.max(np.abs(plant.MapVelocityToQDot(c, vm) - qdot)) < 1e-6 * np.max(np.abs(qdot))
