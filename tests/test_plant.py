"""Plant invariants: counts from the topology file, closure on the plant, mass, symmetry."""

import math

import numpy as np
import pytest

from tsdtm_drake.config import load_catalog
from tsdtm_drake.model.mechanism import BodyKey, Mechanism, RingSpec
from tsdtm_drake.multibody.plant import load_plant

S = [0.0, 0.25, 0.6, 1.0]


def expected_counts(units: int, variant: str) -> dict:
    """Counts derived from the topology file alone."""
    topo = load_catalog().topology("tsdtm")
    removed = set(topo["variants"][variant]["remove_groups"])
    links = {k: v for k, v in topo["links"].items() if v.get("group") not in removed}
    at: dict[str, int] = {}
    for link in links.values():
        for n in link["nodes"]:
            at[n] = at.get(n, 0) + 1
    posts = 2 if units == 1 else units
    post_nodes = {topo["posts"][side][kind] for side in ("left", "right") for kind in ("pin", "collar")}
    # each unit pin joins k links; the four outer hinges also join a post or a collar
    joints_per_unit = sum(k - 1 for k in at.values()) + len(post_nodes)
    bodies = units * len(links) + 2 * posts  # posts + collars
    one_dof_joints = units * joints_per_unit + posts  # + slides
    moving = bodies - 1  # base post welded
    return {"bodies": bodies, "links": len(links), "closures": one_dof_joints - moving, "tree_joints": moving}


@pytest.mark.parametrize("units", [1, 3, 12])
@pytest.mark.parametrize("variant", ["with-links", "without-links"])
@pytest.mark.parametrize("tree", ["forest", "single"])
def test_counts_match_topology(units, variant, tree):
    exp = expected_counts(units, variant)
    rp = load_plant(Mechanism(RingSpec(units=units, variant=variant)), tree=tree)
    # the forest roots every post but the base in a floating tree: a 6-DoF joint instead of a pin, one more closure
    floating = (2 if units == 1 else units) - 1 if tree == "forest" else 0
    assert len(rp.tree.floating) == floating
    assert rp.plant.num_bodies() - 1 == exp["bodies"]  # minus the world body
    assert rp.plant.num_joints() == exp["tree_joints"] + 1  # plus the base weld
    assert rp.plant.num_velocities() == rp.plant.num_positions() == exp["tree_joints"] + 5 * floating
    assert len(rp.tree.closures) == exp["closures"] + floating
    assert rp.plant.num_constraints() == 2 * (exp["closures"] + floating)  # two balls per closing hinge


def test_bushing_flavour_counts(ring_mech):
    rp = load_plant(ring_mech, "bushing")
    assert rp.plant.time_step() == 0.0
    assert rp.plant.num_constraints() == 0
    assert rp.plant.num_force_elements() == len(rp.tree.closures) + 1  # + gravity element


@pytest.mark.parametrize("s", S)
def test_closure_residual_on_ring_plant(ring_plant, s):
    ctx = ring_plant.plant.CreateDefaultContext()
    ring_plant.plant.SetPositions(ctx, ring_plant.q_from_geometry(s))
    # the geometry's closure solve stops below linkage.CLOSURE_TOL = 1e-11 m (Newton: quadratically, so usually far below)
    # and the SDF text rounds to a 1e-12 m / rad grid; 1e-9 m is the closure accuracy promised to users (CLOSURE_TOL's note)
    assert ring_plant.closure_residual(ctx) < 1e-9


@pytest.mark.parametrize("closure", ["constraint", "bushing"])
def test_closure_residual_on_unit_plant(unit_mech, closure):
    rp = load_plant(unit_mech, closure)
    ctx = rp.plant.CreateDefaultContext()
    for s in S:
        rp.plant.SetPositions(ctx, rp.q_from_geometry(s))
        assert rp.closure_residual(ctx) < 1e-9


def test_closure_residual_detects_a_wrong_configuration(unit_plant):
    ctx = unit_plant.plant.CreateDefaultContext()
    q = unit_plant.q_from_geometry(0.5)
    q[3] += 1e-3
    unit_plant.plant.SetPositions(ctx, q)
    assert unit_plant.closure_residual(ctx) > 1e-5


def test_total_mass_is_links_plus_hinges(ring_mech, ring_plant):
    cat = load_catalog()
    d = cat.defaults
    mat, sec = cat.material(d.material), cat.section(d.section)
    lam = mat.density * sec.area
    unit = ring_mech.unit
    link_mass = 12 * lam * sum(unit.link_lengths[k] for k in unit.active_links)
    hinge_mass = 12 * len(unit.active_nodes) * d.hinge_mass
    post_len = ring_mech.post_drop + 2 * d.post_margin
    posts = 12 * (lam * post_len + d.collar_mass)
    ctx = ring_plant.plant.CreateDefaultContext()
    assert ring_plant.plant.CalcTotalMass(ctx) == pytest.approx(link_mass + hinge_mass + posts, rel=1e-12)


def test_ring_is_cyclically_symmetric_on_the_plant(ring_mech, ring_plant):
    """Unit i's bodies are unit 0's rotated by 2 pi i / N about the ring axis (positions from the plant)."""
    plant = ring_plant.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, ring_plant.q_from_geometry(0.3))
    centre = np.mean([plant.EvalBodyPoseInWorld(ctx, ring_plant.body(BodyKey("post", j).name)).translation() for j in range(12)], axis=0)
    for k in ring_mech.unit.active_links:
        p0 = plant.EvalBodyPoseInWorld(ctx, ring_plant.body(BodyKey("link", 0, k).name)).translation() - centre
        for i in (1, 5, 11):
            a = 2 * math.pi * i / 12
            Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            pi = plant.EvalBodyPoseInWorld(ctx, ring_plant.body(BodyKey("link", 0, k).turned(i, 12).name)).translation() - centre
            assert np.linalg.norm(Rz @ p0 - pi) < 1e-9


def test_sap_plant_holds_closures_at_rest(unit_mech):
    """The discrete SAP plant keeps the ball-constraint closures shut over a short undisturbed run."""
    from pydrake.systems.analysis import Simulator

    rp = load_plant(unit_mech, "constraint")
    sim = Simulator(rp.plant)
    ctx = sim.get_mutable_context()
    rp.plant.SetPositions(ctx, rp.q_from_geometry(0.5))
    sim.AdvanceTo(0.05)
    assert rp.closure_residual(ctx) < 1e-6
