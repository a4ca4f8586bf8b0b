"""The spanning forest (one tree per post) against the single tree: same mechanism, same motion, same accuracy."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.hinges import add_hinge_springs, hinges
from tsdtm_drake.multibody.mobility import mobility
from tsdtm_drake.multibody.plant import load_plant
from tsdtm_drake.multibody.topology_graph import post_distances, spanning_forest


def _released(mech: Mechanism, tree: str, dt: float, window: float) -> tuple[np.ndarray, float]:
    """(body positions, closure residual) after the hinge springs alone have moved the mechanism from 60 % deployed for `window` s."""
    sp = DeploymentConfig.load().springs
    hs = hinges(mech, mech.unit.topo["chord_hinges"]["nodes"])
    def springs(plant, inst):
        return add_hinge_springs(plant, inst, mech, hs, sp.stiffness, sp.free_angle, sp.damping)

    rp = load_plant(mech, time_step=dt, tree=tree, pre_finalize=springs)
    sim = Simulator(rp.plant)
    ctx = sim.get_mutable_context()
    rp.plant.SetPositions(ctx, rp.q_from_geometry(0.6))
    sim.AdvanceTo(window)
    poses = rp.plant.get_body_poses_output_port().Eval(ctx)
    return np.array([poses[int(rp.body(n).index())].translation() for n in mech.bodies]), rp.closure_residual(ctx)


def _order(e_coarse: float, e_fine: float, h_coarse: float, h_fine: float) -> float:
    return math.log(e_coarse / e_fine) / math.log(h_coarse / h_fine)


@pytest.mark.parametrize("units", [1, 3])
def test_forest_follows_the_single_tree(units):
    """Both trees converge at first order (SAP's step) to the same motion, and agree with each other within either's
    time-stepping error; their closure residuals are SAP's near-rigid constraint compliance, a (beta h / 2 pi)^2 for a
    closure acceleration a: second order in h.

    Orders are observed from steps of 10 and 5 ms against a 2 ms reference (errors e(h) = c (h - h0) to first order)
    and classified: the nearest integer must be the scheme's (measured 1.00 / 1.00 for the motion, 1.98 / 2.00 for the
    residual). Forest against single tree: measured 0.006 (one unit) and 4e-4 (three) of the single tree's error."""
    mech = Mechanism(RingSpec(units=units))
    h0, h1, h2 = 2e-3, 5e-3, 1e-2
    ref, _ = _released(mech, "single", h0, 0.5)
    for tree in ("single", "forest"):
        (x1, r1), (x2, r2) = _released(mech, tree, h1, 0.5), _released(mech, tree, h2, 0.5)
        assert round(_order(np.abs(x2 - ref).max(), np.abs(x1 - ref).max(), h2 - h0, h1 - h0)) == 1  # to the single tree's limit
        assert round(_order(r2, r1, h2, h1)) == 2
        if tree == "single":
            single, err = x2, np.abs(x2 - ref).max()
    assert np.abs(x2 - single).max() < err  # forest - single at 10 ms, within the time-stepping error


def test_links_join_their_nearest_post():
    mech = Mechanism(RingSpec(units=4))
    tree = spanning_forest(mech)
    root = tree.root_of()
    dist = post_distances(mech)
    for name, b in mech.bodies.items():
        if b.kind == "link":
            assert dist[root[name]][name] == min(d.get(name, 99) for d in dist.values())
        elif b.kind == "collar":
            assert dist[root[name]][name] == 0
    # one tree per post: the base welded, the others floating; every collar slides on its own post
    assert set(tree.floating) == {f"post{j:02d}" for j in range(1, 4)}
    assert all(j.pin.kind == "prismatic" for j in tree.joints if mech.bodies[j.child].kind == "collar")


@pytest.mark.parametrize("tree", ["forest", "single"])
def test_both_trees_have_one_dof(tree):
    for units in (1, 4):
        rp = load_plant(Mechanism(RingSpec(units=units)), tree=tree)
        assert mobility(rp, 0.37).numerical == 1
        ctx = rp.plant.CreateDefaultContext()
        rp.plant.SetPositions(ctx, rp.q_from_geometry(0.3))
        assert rp.closure_residual(ctx) < 1e-9
