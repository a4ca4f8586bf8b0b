"""The single-ring (peripheral) truss family, data/units/single_ring.json: closure, storage, mass, plant, mobility, modal.

The bay's geometry has a closed form: with the upper knee E at the origin, half-longeron l, bay height h and the knee
angle theta, B = l(-sin t, cos t), A = l(sin t, cos t) (t = theta / 2), C = B - (0, h), D = A - (0, h) and
F = (0, 2 l cos t - h). The closure solve (Gauss-Newton on the pin equations) is checked against it.
"""

import math

import numpy as np
import pytest

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.envelope import storage
from tsdtm_drake.model.linkage import CLOSURE_TOL
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.mobility import mobility
from tsdtm_drake.multibody.plant import load_plant
from tsdtm_drake.structure.modal import ModalProblem
from tsdtm_drake.structure.studies import fe_check

VARIANTS = ("with-links", "without-links")  # with the telescoping diagonals (sleeve and rod on a slide) | without


def _spec(units: int = 24, variant: str = "with-links", **kw) -> RingSpec:
    return RingSpec(aperture=25.0, units=units, topology="single_ring", variant=variant, **kw)


def _closed_form(half: float, h: float, theta: float) -> dict[str, np.ndarray]:
    s, c = math.sin(theta / 2), math.cos(theta / 2)
    b, a = np.array([-half * s, half * c]), np.array([half * s, half * c])
    return {"E": np.zeros(2), "A": a, "B": b, "C": b - [0, h], "D": a - [0, h], "F": np.array([0.0, 2 * half * c - h])}


@pytest.mark.parametrize("variant", VARIANTS)
def test_closure_over_the_stroke_matches_the_closed_form(variant):
    """Residual below the promised 1e-9 m over the stroke, nodes on the closed form (measured: residual <= 9e-15 m,
    nodes within 1.6e-15 m; the bound is the solve's own tolerance, CLOSURE_TOL = 1e-11 m)."""
    unit = Mechanism(_spec(variant=variant)).unit
    half, h = unit.link_lengths["LT_R"], unit.link_lengths["V_L"]
    assert half == pytest.approx(unit.spec.chord / 2 - unit.post_offset, rel=1e-14)  # the bay spans the chord less the two lugs
    assert h == pytest.approx(2 * half * math.tan(unit.spec.deployed_angle), rel=1e-14)  # the lattice rectangle's height
    for s in np.linspace(0.0, 1.0, 11):
        cfg = unit.config(float(s))
        assert cfg.residual <= 1e-9
        ref = _closed_form(half, h, cfg.theta)
        for n, p in ref.items():
            assert np.max(np.abs(cfg.nodes[n] - p)) <= CLOSURE_TOL, (s, n)
        # the verticals stay parallel to the ring axis, the lower knee mirrors the upper one
        assert cfg.poses["V_L"][2] == pytest.approx(-math.pi / 2, abs=1e-12)
        assert cfg.nodes["F"][1] < cfg.nodes["E"][1]  # the inward-folding knees never cross


def test_stowed_angle_and_deployed_state():
    """theta_stowed = 2 x the stowed angle (the half-longerons' tilt from the vertical), found by brentq (xtol 1e-13);
    deployed: the knee straight (theta = pi) and the longerons horizontal."""
    unit = Mechanism(_spec()).unit
    assert unit.stowed_theta == pytest.approx(2 * unit.spec.stowed_angle, abs=1e-12)
    assert unit.deployed_theta == math.pi
    ref = unit.config(1.0)
    for k in ("LT_R", "LB_L"):
        assert math.remainder(ref.poses[k][2], math.pi) == pytest.approx(0.0, abs=1e-15)


def test_tangent_matches_finite_differences():
    """Exact d/dtheta (closure links and the telescoping diagonal's halves, posed from the nodes) against a central difference
    (h = 1e-5 rad: truncation ~h^2 ~ 1e-10, round-off ~1e-16 / h ~ 1e-11; measured 2.5e-11;
    second derivative: round-off ~eps |x| / h^2 ~ 1e-5, measured 1.6e-5)."""
    unit = Mechanism(_spec()).unit
    theta, d = 0.5 * (unit.stowed_theta + unit.deployed_theta), 1e-5
    cfg = unit.solve(theta)
    rates = unit.tangent(cfg)
    hi, lo = unit.solve(theta + d), unit.solve(theta - d)
    for k in list(unit.active_links) + ["V_L", "V_R"]:
        fd = (hi.poses[k] - lo.poses[k]) / (2 * d)
        assert np.max(np.abs(rates.poses[k] - fd)) < 1e-8, k
        fd2 = (hi.poses[k] - 2 * cfg.poses[k] + lo.poses[k]) / d**2
        assert np.max(np.abs(rates.poses2[k] - fd2)) < 1e-4, k


@pytest.mark.parametrize("variant", VARIANTS)
def test_storage_envelope_closed_form(variant):
    """Stowed and deployed diameter: the post axes at the ring's vertices plus the tube radius; the height does not
    change (the bay's height is its verticals'), so the height ratio is 1."""
    spec = _spec(variant=variant)
    mech = Mechanism(spec)
    st = storage(spec)
    unit, ro, n = mech.unit, spec.section.outer_diameter / 2, spec.ring_units
    half = unit.link_lengths["LT_R"]
    for s, diameter in ((0.0, st.stowed_diameter_m), (1.0, st.deployed_diameter_m)):
        chord = 2 * half * math.sin(unit.theta_at(s) / 2) + 2 * unit.post_offset
        assert diameter == pytest.approx(2 * (chord / (2 * math.sin(math.pi / n)) + ro), rel=1e-12)
    assert st.deployed_diameter_m == pytest.approx(spec.aperture + 2 * ro, rel=1e-12)
    assert st.storage_ratio_height == pytest.approx(1.0, rel=1e-12)
    assert st.deployed_height_m == pytest.approx(unit.link_lengths["V_L"] + 2 * spec.post_margin, rel=1e-12)


@pytest.mark.parametrize("variant", VARIANTS)
def test_mass_is_tubes_plus_hinges(variant):
    """Mass two ways: the bodies' sum against tube length x rho A plus one hinge mass per node per bay (no collars; the
    diagonal's slide node carries one, its lock fitting)."""
    spec = _spec(units=12, variant=variant)
    mech = Mechanism(spec)
    lam = spec.material.density * spec.section.area
    unit = mech.unit
    tubes = sum(unit.link_lengths[k] for k in unit.active_links) + unit.link_lengths["V_L"] + 2 * spec.post_margin
    expected = spec.units * (lam * tubes + len(unit.node_links) * spec.hinge_mass)
    assert mech.total_mass == pytest.approx(expected, rel=1e-12)
    assert not any(b.kind == "collar" for b in mech.bodies.values())
    assert len([b for b in mech.bodies.values() if b.kind == "link"]) == spec.units * (6 if variant == "with-links" else 4)
    assert len(unit.node_links) == (7 if variant == "with-links" else 6)


@pytest.mark.parametrize("variant", VARIANTS)
def test_plant_builds_and_closes(variant):
    """The ring parses into a MultibodyPlant whose closures hold at the solved geometry over the stroke (measured
    <= 2e-12 m), the diagonal's rod on its slide in the sleeve; the plant's body poses are the mechanism's."""
    mech = Mechanism(_spec(units=6, variant=variant))
    rp = load_plant(mech)
    ctx = rp.plant.CreateDefaultContext()
    for s in (0.0, 0.37, 1.0):
        rp.plant.SetPositions(ctx, rp.q_from_geometry(s))
        assert rp.closure_residual(ctx) <= 1e-9, s
        poses = mech.poses(s, anchor="base")
        for name in ("u03_LD_i", "u03_LB_L", "post04") if variant == "with-links" else ("u03_LB_L", "post04"):
            X = rp.plant.EvalBodyPoseInWorld(ctx, rp.body(name))
            assert np.max(np.abs(X.translation() - poses[name].p)) <= 1e-9, (s, name)
            assert np.max(np.abs(X.rotation().matrix() - poses[name].R)) <= 1e-12, (s, name)


@pytest.mark.parametrize("variant", VARIANTS)
def test_one_bay_mobility_is_the_planar_count(variant):
    """One bay between two posts: numerical mobility = planar Gruebler = 3, the six-bar loop's (the right post's planar
    motion); the telescoping diagonal (two bodies, two pins, one slide) adds none. The family file states it."""
    m = mobility(load_plant(Mechanism(_spec(units=1, variant=variant))))
    assert m.numerical == m.grubler == 3, m
    assert m.numerical == Mechanism(_spec(units=1)).unit.topo["family"]["mobility"]["unit"]


@pytest.mark.parametrize("units", [3, 4, 6])
def test_ring_mobility(units):
    """The ring as built (no synchronising joints, no collars): 3N - 5 with or without the diagonals (each bay's six-bar
    loop leaves its two posts three planar freedoms; closing the ring of posts removes five). Measured the same for
    N = 12 and 24 at s = 0.37 and 0.8; the spatial Kutzbach count is meaningless here (the bays' planar loops are
    over-constrained in space). The family file states the 3-bay ring's."""
    for variant in VARIANTS:
        m = mobility(load_plant(Mechanism(_spec(units=units, variant=variant))))
        assert m.numerical == 3 * units - 5, (variant, m)
    if units == 3:
        assert 3 * units - 5 == Mechanism(_spec(units=3)).unit.topo["family"]["mobility"]["ring"]


def test_modal_against_fe():
    """Drake structural plant against the independent PyNite frame on a 4-bay free-free ring at k = 8, the TSDTM's
    headline check, the diagonals' slides locked in both (measured: 0.28 % over six modes at k = 8, 1.4 % at k = 4,
    converging from above as for the TSDTM)."""
    p = ModalProblem(Mechanism(_spec(units=4)), 8, "free")
    r = p.solve(6, describe_modes=False)
    fe = fe_check(p, r)
    assert fe.max_relative_difference < 0.01
    assert fe.fe_total_mass_kg == pytest.approx(r.total_mass_kg, rel=1e-9)


def test_one_bay_deploys_to_lockup():
    """One bay reeled in by the cable in its diagonal (knee and corner gears as couplers, the knees' springs folding
    towards stowed) locks up with both knees latched, the closures closed (SAP's compliant constraints at the topology's
    10 ms step: the residual goes as the step squared, 9.2e-7 m at 2.5 ms and 1.5e-5 m at 10 ms over this bay's cycle,
    4.7e-6 m to lock-up; bound 1e-4 m, the 3-bay ring's), the cable in tension, no faster than the reel covers the stroke,
    and the knees latched under the lock-up speed limit: the reel's stationary approach (deployment/profile.py) holds
    their quasi-static closing speed through the cable's stretch; without it they latched at 0.58 rad/s (measured now
    0.024 rad/s; lock-up 77.7 s, peak tension 358 N; ~8 CPU s)."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    dep = build_deployment(Mechanism(_spec(units=1)))
    s = run_deployment(dep, progress=False, kinematics=False).summary
    plant = dep.parts.plant
    ctx = plant.GetMyContextFromRoot(dep.last_root)
    assert len(dep.latch_ids) == 2 and all(plant.GetConstraintActiveStatus(ctx, c) for c in dep.latch_ids)
    assert math.isfinite(s["deploy_time_s"]) and s["deploy_time_s"] >= s["cable_stroke_m"] / s["speed_m_s"]
    assert s["intermediate_time_s"] < s["deploy_time_s"]
    assert s["max_closure_residual_m"] <= 1e-4
    assert s["peak_tension_N"] > 0 and s["equilibrium_tension_stowed_N"] > 0
    assert s["engage_speed_rad_s"] <= dep.config.sequence.lockup_speed


def test_couplers_give_one_bay_mobility_one():
    """The knee gear (E/F) and the corner gear (B/C) as coupler rows on the plant's tree joints: one bay between two posts
    goes from 3 to 1 (measured at s = 0.3 and 0.6, the smallest kept singular value ~0.4 against ~4e-13 dropped); the
    closed-loop geometry satisfies both gears (q1 = -q0 to the closure's ~1e-11)."""
    from tsdtm_drake.multibody.couplers import coupler_rows, couplings, pin_joint
    from tsdtm_drake.multibody.mobility import closure_jacobian

    mech = Mechanism(_spec(units=1))
    rp = load_plant(mech, "constraint", time_step=1e-3)
    ctx = rp.plant.CreateDefaultContext()
    for s in (0.0, 0.3, 0.6, 1.0):
        q = rp.q_from_geometry(s)
        rp.plant.SetPositions(ctx, q)
        J = np.vstack([closure_jacobian(rp, ctx), coupler_rows(rp.plant, mech)])
        sv = np.linalg.svd(J, compute_uv=False)
        if 0 < s < 1:
            assert rp.plant.num_velocities() - int(np.sum(sv > 1e-9 * sv[0])) == 1, (s, sv)
        for c in couplings(mech):
            j0, j1 = (pin_joint(rp.plant, mech, 0, n) for n in c["pins"])
            assert q[j1.position_start()] == pytest.approx(c["gear_ratio"] * q[j0.position_start()] + c["offset"], abs=1e-9)


def test_cable_shortens_through_the_diagonal():
    """The cable's run in the diagonal (sleeve mouth to the rod's inner end) is the overlap plus the bearing overlap:
    2 L_half + beyond - |CA|, falling to `beyond` deployed; its exact rate matches a central difference (measured 4e-10)."""
    from tsdtm_drake.deployment.loop import unit_cable_length, unit_cable_rate

    mech = Mechanism(_spec(units=1))
    unit = mech.unit
    beyond = unit.topo["cable"]["path"][1]["beyond_m"]
    halves = unit.link_lengths["LD_o"] + unit.link_lengths["LD_i"]
    lengths = []
    for th in np.linspace(unit.stowed_theta, unit.deployed_theta - 1e-3, 7):
        cfg = unit.solve(th)
        lengths.append(unit_cable_length(mech, cfg))
        assert lengths[-1] == pytest.approx(halves + beyond - np.linalg.norm(cfg.nodes["A"] - cfg.nodes["C"]), abs=1e-9)
        h = 1e-6
        fd = (unit_cable_length(mech, unit.solve(th + h)) - unit_cable_length(mech, unit.solve(th - h))) / (2 * h)
        assert unit_cable_rate(mech, cfg, unit.tangent(cfg)) == pytest.approx(fd, abs=1e-6)
    assert np.all(np.diff(lengths) < 0)
    assert unit_cable_length(mech, unit.solve(unit.deployed_theta)) == pytest.approx(beyond, abs=1e-9)


def test_a_unit_without_a_cable_is_refused():
    """A topology with no cable block is bad input for the deployment, naming the topology (here the single ring's with
    its cable removed for the test)."""
    import json

    from tsdtm_drake.config import Topology, data_root
    from tsdtm_drake.deployment.run import build_deployment

    raw = json.loads((data_root() / "units" / "single_ring.json").read_text())
    del raw["cable"]
    mech = Mechanism(RingSpec(aperture=25.0, units=1, topology=Topology.from_json("single_ring", raw)))
    with pytest.raises(InputError, match="single_ring"):
        build_deployment(mech)


def test_kinematics_about_the_driver_node_near_the_straight_knee():
    """The kinematic cross-check is about the topology's driver node (E here, no node O): on geometry states of one bay,
    up to 1e-4 rad short of the straight knee (theta = pi, where arctan2 wraps), the plant's velocities agree with the
    closure's exact tangent (two exact velocity maps; measured ~1e-12) and theta is the driver angle, none off the path.
    The old check looked for a node O (KeyError)."""
    from tsdtm_drake.deployment.kinematics import unit_kinematics

    mech = Mechanism(_spec(units=1))
    rp, unit = load_plant(mech), mech.unit
    theta_dot = 0.02  # rad/s
    thetas = [unit.stowed_theta + 0.3 * (unit.deployed_theta - unit.stowed_theta), unit.deployed_theta - 1e-4]
    states = []
    for th in thetas:
        cfg = unit.solve(th)
        v = rp.v_from_geometry(mech.body_velocities(cfg), poses=mech.poses(cfg)) * theta_dot
        states.append(np.concatenate([rp.q_from_geometry(cfg), v]))
    k = unit_kinematics(rp, np.array([1.0, 2.0]), np.array(states))
    assert k.pivot == "E" and "E" not in k.nodes and not k.off_path.any()
    assert np.allclose(k.theta, thetas, rtol=0, atol=1e-9)  # the closure solve's tolerance
    assert np.allclose(k.theta_dot, theta_dot, rtol=1e-9)
    assert k.velocity_agreement() < 1e-7


@pytest.mark.parametrize("units", [3, 12])
def test_every_bays_gear_pins_are_tree_joints_of_the_ring(units):
    """The deployment plant's forest keeps each synchronising gear's pins (E/F, B/C) tree joints in every bay: the
    links on a geared pin share one tree (the bay hangs from its left post and is cut at its right post's A and D), so
    the couplers can act on the ring. The old forest cut every knee E (LT_L to the left post, LT_R to the right)."""
    from tsdtm_drake.multibody.couplers import add_couplers, couplings, pin_joint
    from tsdtm_drake.multibody.topology_graph import decompose

    mech = Mechanism(_spec(units=units))
    tree = decompose(mech, "forest")
    geared = {n for c in couplings(mech) for n in c["pins"]}
    assert not [c for c in tree.closures if c.pin.node in geared]
    assert {c.pin.node for c in tree.closures} == {"A", "D"}
    rp = load_plant(mech, "constraint", time_step=1e-3)
    for i in range(units):
        for n in geared:
            assert pin_joint(rp.plant, mech, i, n).num_velocities() == 1
    # and the couplers are accepted by a plant under construction (one per bay and gear)
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from tsdtm_drake.multibody.sdf import generate_sdf

    plant = MultibodyPlant(1e-3)
    Parser(plant).AddModelsFromString(generate_sdf(mech, "constraint"), "sdf")
    assert len(add_couplers(plant, mech)) == 2 * units


@pytest.mark.parametrize("units", [3, 4, 6])
def test_coupled_ring_mobility_is_n_minus_2(units):
    """The ring plant with every bay's knee and corner gears: mobility N - 2 (1 for 3 bays), measured at s = 0.3 and 0.6
    on the closure Jacobian stacked with the couplers' rows. Why: with the gears each bay keeps one freedom (its fold,
    its posts parallel), so the posts are the corners of a polygon whose angles are fixed by the posts (2 pi / N) and
    whose N sides vary; closing it removes two. The cable (one per bay, all reeled alike) drives those freedoms; it is
    a force, not a constraint. Singular-value gap measured: kept >= 0.06, dropped <= 7e-13 (ratio to the largest >= 1e-3
    against <= 1e-14), so the rank cut at 1e-9 of the largest sits in a gap of ten orders."""
    from tsdtm_drake.multibody.couplers import coupler_rows
    from tsdtm_drake.multibody.mobility import closure_jacobian

    mech = Mechanism(_spec(units=units))
    rp = load_plant(mech, "constraint", time_step=1e-3)
    ctx = rp.plant.CreateDefaultContext()
    for s in (0.3, 0.6):
        rp.plant.SetPositions(ctx, rp.q_from_geometry(s))
        J0 = closure_jacobian(rp, ctx)
        J = np.vstack([J0, coupler_rows(rp.plant, mech)])
        sv = np.linalg.svd(J, compute_uv=False)
        rank = int(np.sum(sv > 1e-9 * sv[0]))
        assert rp.plant.num_velocities() - rank == units - 2, (s, sv[-8:])
        assert sv[rank - 1] > 1e-5 * sv[0] and (rank == len(sv) or sv[rank] < 1e-11 * sv[0]), (s, sv[rank - 1: rank + 1])
        sv0 = np.linalg.svd(J0, compute_uv=False)
        assert rp.plant.num_velocities() - int(np.sum(sv0 > 1e-9 * sv0[0])) == 3 * units - 5  # without the gears, as before


def test_deployment_figures_name_the_single_rings_parts():
    """The deployment figures' names come from the topology: the single ring's cable run in its diagonals and its knee
    folds, its Fig. 7 channels its own nodes and links (all of them in the unit); the TSDTM keeps "E-O-F", chord folds
    and its A E J P / L1 L3 L7 L11 (its default figures' labels unchanged). The old history figure wrote "E-O-F" for
    every family."""
    from tsdtm_drake.config import families
    from tsdtm_drake.outputs.deployment import figure_names

    sr = figure_names(Mechanism(_spec(units=1)).unit.topo)
    assert "E-O-F" not in sr["cable"] and "M" in sr["cable"] and sr["fold"] == "knee fold"
    unit = Mechanism(_spec(units=1)).unit
    assert set(sr["kinematics_nodes"]) <= set(unit.active_nodes) - {unit.topo["driver"]["node"]}
    assert set(sr["kinematics_links"]) <= set(unit.active_links)
    ts = figure_names(families()["tsdtm"].topology)
    assert ts == {"cable": "cable path length E-O-F", "fold": "chord fold", "kinematics_nodes": ("A", "E", "J", "P"),
                  "kinematics_links": ("L1", "L3", "L7", "L11")}


def _five_metre_bay(winch_fraction: float | None = None) -> Mechanism:
    """One bay of the 5 m / 12-bay ring; with `winch_fraction`, its winch sized to that fraction of the cable's share
    in place of the data's `winch_sizing.lock_tension_fraction` (above 1: a winch too weak for the springs)."""
    import json

    from tsdtm_drake.config import Topology, data_root

    topo = "single_ring"
    if winch_fraction is not None:
        raw = json.loads((data_root() / "units" / "single_ring.json").read_text())
        raw["winch_sizing"]["lock_tension_fraction"] = winch_fraction
        topo = Topology.from_json("single_ring", raw)
    return Mechanism(RingSpec(aperture=5.0, units=1, topology=topo))


def _static_tension(mech: Mechanism, fold: float, springs) -> float:
    """The cable tension that holds both knees' springs (`springs`, a SpringConfig) at a knee fold (rad), by virtual
    work on the closed loop: 2 tau(fold) / |dL/dtheta|, with the exact tangent (theta = pi - fold at both knees)."""
    from tsdtm_drake.deployment.loop import unit_cable_rate

    unit = mech.unit
    cfg = unit.solve(unit.deployed_theta - fold)
    return 2 * springs.stiffness * (springs.free_angle - fold) / abs(unit_cable_rate(mech, cfg, unit.tangent(cfg)))


@pytest.mark.parametrize(("aperture", "units"), [(25.0, 1), (5.0, 1), (7.5, 3), (25.0, 3), (25.0, 12), (25.0, 24)])
def test_knee_springs_and_winch_are_sized_to_the_design(aperture, units):
    """The topology's sizing rules (deployment/sizing.py): the knee springs' torque at lock gives the data's lock tension
    T* at the latch's engage fold in every design, and the winch's stall pull shared over the cables is T* over the
    data's fraction. Checked by the test's own virtual work on the closed loop (both knees, exact tangent); the solve
    holds the fold to 1e-10 rad of the 8.7e-4 rad engage fold and T goes as 1/fold, so 1e-6 relative. Without the rules
    the 24-bay ring's 0.5 N m springs need 2229 N there against the 2000 N winch's 83.3 N per cable, and it stalled."""
    import json

    from tsdtm_drake.config import data_root
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.sizing import for_design

    raw = json.loads((data_root() / "units" / "single_ring.json").read_text())
    target, fraction = raw["chord_hinges"]["spring_sizing"]["lock_tension_N"], raw["winch_sizing"]["lock_tension_fraction"]
    mech = Mechanism(RingSpec(aperture=aperture, units=units, topology="single_ring"))
    cfg = for_design(mech, DeploymentConfig.load())
    engage = math.radians(raw["cable"]["lock_fold_deg"])
    assert engage == pytest.approx(cfg.latch.engage_window, rel=1e-15)
    assert _static_tension(mech, engage, cfg.springs) == pytest.approx(target, rel=1e-6)
    share = cfg.winch.torque_limit / cfg.winch.reel_radius / mech.n_units
    assert share == pytest.approx(target / fraction, rel=1e-6)
    base = DeploymentConfig.load().winch  # the speed loop scaled with the torque: the same droop at the same load fraction
    assert cfg.winch.speed_gain / base.speed_gain == pytest.approx(cfg.winch.torque_limit / base.torque_limit, rel=1e-12)
    assert for_design(mech, cfg) == cfg  # idempotent: the springs come from the topology each time
    unsized = DeploymentConfig.load().for_unit(mech.unit.topo)
    assert cfg.springs.free_angle == unsized.springs.free_angle and cfg.springs.damping == unsized.springs.damping


@pytest.mark.slow
def test_a_winch_too_weak_for_the_springs_stalls_where_it_holds_them():
    """The 5 m bay, springs sized to the bay (1124.3 N at the engage fold) but a winch whose stall pull is half that
    (`lock_tension_fraction` 2): the run does not lock up, an outcome, not an error. The reel stalls at the winch's
    torque limit and the knees stand still at the fold where that tension holds their springs through the diagonal,
    whose length is stationary at straight knees (~0.1 deg: T goes as 1/fold). Bounds: the speed loop's droop (1 mm/s
    against 0.1 m/s, 1e-2) on the tension, and the same on the balance. ~30 CPU s."""
    from tsdtm_drake.deployment.run import build_deployment, simulate

    mech = _five_metre_bay(2.0)
    dep = build_deployment(mech)
    sim = simulate(dep, progress=False, max_time=60.0)
    assert "lockup" not in dict(sim.final.events)
    parts = dep.parts
    ctx = parts.system.GetMyContextFromRoot(sim.root)
    fold = float(np.max(np.abs(parts.gauge(parts.port("body_poses").Eval(ctx)))))
    tension = float(np.min(parts.port("tension").Eval(ctx)))
    pull = dep.config.winch.torque_limit / dep.config.winch.reel_radius
    assert tension == pytest.approx(pull, rel=1e-2)
    assert _static_tension(mech, fold, dep.config.springs) == pytest.approx(tension, rel=1e-2)
    assert fold > dep.config.latch.engage_window  # short of the latch
    assert _static_tension(mech, dep.config.latch.engage_window, dep.config.springs) == pytest.approx(2 * pull, rel=1e-6)


def test_five_metre_bay_locks_up_with_knee_springs_sized_to_the_bay():
    """With the data's sizing rules the 5 m bay's knee springs are 0.1 N m at lock (1124.3 N at the engage fold; the
    25 m bay's 0.5 N m needed 5621 N there and stalled against the 2000 N winch), and it locks up, both knees latched,
    the closures closed (bound 1e-4 m at the topology's 10 ms step, as the 25 m bay's), the knees engaging under the
    lock-up speed limit (the stationary diagonal's approach, deployment/profile.py). Measured: lock-up 27.1 s, the knees
    latched at 0.043 rad/s, residual 4.2e-5 m, peak tension 998 N (docs/single_ring.md); ~15 CPU s."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    mech = _five_metre_bay()
    dep = build_deployment(mech)
    pull = dep.config.winch.torque_limit / dep.config.winch.reel_radius
    assert _static_tension(mech, dep.config.latch.engage_window, dep.config.springs) < pull
    s = run_deployment(dep, progress=False, kinematics=False).summary
    plant = dep.parts.plant
    ctx = plant.GetMyContextFromRoot(dep.last_root)
    assert all(plant.GetConstraintActiveStatus(ctx, c) for c in dep.latch_ids)
    assert s["deploy_time_s"] >= s["cable_stroke_m"] / s["speed_m_s"]
    assert s["max_closure_residual_m"] <= 1e-4
    assert s["engage_speed_rad_s"] <= dep.config.sequence.lockup_speed


def test_compare_deploy_ring_names_a_planar_family_of_the_comparison(capsys, tmp_path):
    """`compare --deploy-ring` (the whole ring's deployment columns for the named families) refuses a family that is not
    a planar family of the comparison, in one line naming the option, nothing written."""
    from tests.cli_helpers import run

    for argv in (["--deploy-ring", "nope"], ["--families", "tsdtm", "--deploy-ring", "single_ring"],
                 ["--families", "single_ring,double_ring", "--deploy-ring", "double_ring"]):
        assert run(["compare", *argv, "-o", str(tmp_path / "c")]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--deploy-ring" in err[0], (argv, err)
    assert not (tmp_path / "c").exists()


def test_three_bay_ring_deploys_to_lockup():
    """The whole 3-bay ring (7.5 m: bays 6.5 m wide, near the 25 m / 12-bay ring's 6.3 m), every bay's knee and corner
    gears as couplers, one cable in every diagonal on the one winch (sized for its 3 cables, the springs to the bays),
    reeled to lock-up: every knee latched under the lock-up speed limit (the stationary diagonal's approach), the
    closures closed (at 10 ms; measured 4.0e-5 m over the cycle and under 1e-5 m to lock-up, bound 1e-4 m), no faster
    than the reel covers the stroke, no cable above its share of the winch, and the Fig. 7 cross-check about the knee E
    of bay 0 within the velocity cross-check's 5 % (measured 0.14 % velocities, 0.25 % accelerations, no sample off
    the path). Measured: lock-up 82.6 s (intermediate 60.7 s), knees latched at 0.024 rad/s, peak tension 353 N,
    ~15 CPU s. Before the approach the knees latched at 0.58 rad/s."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    mech = Mechanism(RingSpec(aperture=7.5, units=3, topology="single_ring"))
    dep = build_deployment(mech, time_step=0.01)
    res = run_deployment(dep, progress=False)
    s = res.summary
    plant = dep.parts.plant
    ctx = plant.GetMyContextFromRoot(dep.last_root)
    assert len(dep.latch_ids) == 6 and all(plant.GetConstraintActiveStatus(ctx, c) for c in dep.latch_ids)
    assert s["deploy_time_s"] >= s["cable_stroke_m"] / s["speed_m_s"] and s["intermediate_time_s"] < s["deploy_time_s"]
    assert s["max_closure_residual_m"] <= 1e-4
    assert s["kinematic_velocity_agreement"] < 0.05 and s["kinematic_samples_off_path"] == 0
    assert s["engage_speed_rad_s"] <= dep.config.sequence.lockup_speed
    assert 0 < s["peak_tension_N"] <= dep.config.winch.torque_limit / dep.config.winch.reel_radius / 3


def test_retension_target_is_capped_by_the_winchs_share():
    """Before the release every cable is re-tensioned to the spring-equilibrium tension at lock, unless the winch's
    stall pull shared over the cables (x retension_winch_fraction) is lower: 1120 N per cable at lock on 3 cables of
    deployment.json's 2000 N winch (a 667 N share) re-tensions to 600 N (the old target was never reached and the cycle
    waited to its time bound). One bay (1 cable, 1800 N) keeps its lock tension. The single ring's own winch is sized
    for its cables (winch_sizing), so its cap does not bind."""
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.run import retension_target

    cfg = DeploymentConfig.load()
    pull = cfg.winch.torque_limit / cfg.winch.reel_radius
    f = cfg.sequence.retension_winch_fraction
    assert 0 < f < 1
    assert retension_target(1120.0, cfg, 3) == pytest.approx(f * pull / 3, rel=1e-15)
    assert retension_target(1124.0, cfg, 1) == 1124.0
    assert retension_target(26.3, cfg, 12) == 26.3  # the TSDTM's: not capped


def test_deploy_summary_compares_with_the_quoted_row_of_its_own_kind():
    """A single-ring deployment's summary sets it beside the paper's single ring truss row (quoted, 25 m / 24 units,
    no cycle time printed), not the triple scissor's; the TSDTM keeps its own row."""
    import json

    from tsdtm_drake.config import data_root, paper_values
    from tsdtm_drake.outputs.deployment import comparison_rows, paper_table3

    rows = json.loads((data_root() / "reference" / "family_comparison.json").read_text())["table3"]
    quoted = next(r for r in rows if r["family"] == "single_ring")
    assert paper_table3("single_ring") == {k: quoted[k] for k in ("intermediate_time_s", "deploy_time_s")}
    assert paper_table3() == {k: float(v) for k, v in paper_values()["table3_deployment_s"].items()
                              if k in ("intermediate_time_s", "deploy_time_s", "cycle_time_s")}
    out = comparison_rows({"intermediate_time_s": 60.0, "deploy_time_s": 70.0}, "single_ring")
    assert [r["quantity"] for r in out] == ["intermediate_time_s", "deploy_time_s"]
    assert out[1]["paper_table3"] == quoted["deploy_time_s"] and out[1]["deviation_pct"] == pytest.approx(100 * (70 / 140 - 1))
