"""The double-ring pantograph truss (data/units/spatial/double_ring.json, model/families/double_ring.py): closure over the
stroke, the inner ring's proportion, numerical mobility and the storage envelope, for the module and for rings."""

import math

import numpy as np
import pytest

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.families import closed_form
from tsdtm_drake.model.families.double_ring import DoubleRing, load_data

RINGS = ((1, 12), (12, 12), (1, 3), (3, 3), (6, 6))  # (units, ring bays): the module and rings


def _stroke(dr: DoubleRing, k: int = 9) -> np.ndarray:
    return np.linspace(dr.deployed_angle, dr.stowed_angle, k)


def test_closed_form_hook_finds_the_module():
    assert closed_form("double_ring").DoubleRing is DoubleRing
    assert closed_form("tsdtm") is None


@pytest.mark.parametrize(("units", "n"), RINGS)
def test_closure_residual_over_the_stroke(units, n):
    """Bar lengths, scissor pivots and hinge planes hold from deployed to stowed (the promise is 1e-9 m; measured
    <= 2.2e-14 m on the 25 m rings, round-off of ~10 m coordinates)."""
    dr = DoubleRing(aperture=25.0, ring_units=n, units=units)
    assert max(dr.residual(float(t)) for t in _stroke(dr)) <= 1e-9


def test_the_inner_ring_proportion_is_necessary():
    """The radial bars keep their length only with L_i = L_o (1 - s) / (1 + s): 2 % off, the closure fails by
    centimetres (measured 0.047 m at the stowed end on the 25 m / 12-bay ring)."""
    dr = DoubleRing(aperture=25.0, units=1)
    dr.lengths["inner"] *= 1.02
    dr.__dict__.pop("deployed", None)
    dr.__dict__.pop("bar_lengths", None)
    dr.__dict__.pop("pivot_fractions", None)
    assert dr.residual(dr.deployed_angle) <= 1e-9  # the deployed reference defines the bars
    assert dr.residual(dr.stowed_angle) > 1e-2


def test_dimensions():
    """The aperture is the outer hub circle deployed; the radial bars are L_o / (1 + s) long and pivot (1 - s) / 2 from
    their inner end; the bay scissors cross at their mid-points; every bar keeps the angle theta."""
    dr = DoubleRing(aperture=25.0)
    s = math.sin(math.pi / dr.ring_units)
    p = dr.deployed
    assert 2 * math.hypot(*p["OT00"][:2]) == pytest.approx(25.0, rel=1e-14)
    for b in dr.bars:
        ref = dr.lengths["radial" if b.plane == "radial" else b.group.split("_")[0]]
        assert dr.bar_lengths[b.name] == pytest.approx(ref, rel=1e-13), b.name
        frac = (1 - s) / 2 if b.plane == "radial" else 0.5
        assert dr.pivot_fractions[b.name] == pytest.approx(frac, abs=1e-13), b.name
        d = p[b.hubs[1]] - p[b.hubs[0]]
        assert abs(d[2]) / np.linalg.norm(d) == pytest.approx(math.sin(dr.deployed_angle), abs=1e-14)


@pytest.mark.parametrize(("units", "n"), RINGS + ((24, 24),))
def test_numerical_mobility_is_the_stated_one(units, n):
    """The rank of the joints' velocity constraints gives the file's mobility (1), with a clean gap (measured: the last
    kept singular value >= 7.5e-4 of the largest, the first dropped <= 2.7e-16), and the closed form's exact
    d/dtheta is that motion (|J V| / |V| measured <= 5.6e-16)."""
    fam = load_data()["family"]["mobility"]
    dr = DoubleRing(aperture=25.0, ring_units=n, units=units)
    m = dr.mobility()
    assert m.numerical == int(fam["module" if units == 1 else "ring"])
    assert m.grubler < m.numerical  # the pantographs are overconstrained: Gruebler's count does not give the mobility
    assert m.singular_values_near_gap[-3] > 1e-6 and m.singular_values_near_gap[-2] < 1e-12
    assert m.tangent_residual < 1e-12


def test_without_the_radial_pantographs_the_rings_move_apart():
    """The same rank on weakened rings of 6 bays, so the count is not fixed by construction: without the radial pairs
    the two rings are separate mechanisms (1 + 1 + the inner ring's 6 rigid motions = 8); with one radial bar per
    corner and no scissor the inner ring's angle is free of the outer's (2). Measured gaps as above."""
    assert DoubleRing(aperture=25.0, ring_units=6, variant="without-links").mobility().numerical == 8
    data = load_data()
    data["bars"].pop("RC")
    assert DoubleRing(aperture=25.0, ring_units=6, data=data).mobility().numerical == 2


def test_storage_envelope_closed_form():
    """Deployed and stowed diameter: the outer hub circle plus the tube's horizontal reach; height: the outer ring's
    L_o sin(theta) plus the tube's vertical reach at its bars' tilt; volume ratios from the 12-gon prism."""
    dr = DoubleRing(aperture=25.0)
    st = dr.storage()
    ro, lo = dr.section.outer_diameter / 2, dr.lengths["outer"]
    for theta, h, d in ((dr.deployed_angle, st.deployed_height_m, st.deployed_diameter_m),
                        (dr.stowed_angle, st.stowed_height_m, st.stowed_diameter_m)):
        assert h == pytest.approx(lo * math.sin(theta) + 2 * ro * math.cos(theta), rel=1e-12)
        assert d / 2 > lo * math.cos(theta) / (2 * math.sin(math.pi / 12))
        assert d / 2 <= lo * math.cos(theta) / (2 * math.sin(math.pi / 12)) + ro + 1e-12
    assert st.storage_ratio_diameter == pytest.approx(st.deployed_diameter_m / st.stowed_diameter_m, rel=1e-15)
    assert st.storage_ratio_height < 1  # a pantograph ring grows taller as it stows
    assert st.storage_ratio_volume == pytest.approx(st.storage_ratio_diameter**2 * st.storage_ratio_height, rel=1e-12)


def test_mass_is_tubes_plus_hinges():
    """Per bay: two bars of each ring and two radial bars, four hubs and three pivots."""
    dr = DoubleRing(aperture=25.0)
    lam = dr.material.density * dr.section.area
    per_bay = 2 * (dr.lengths["outer"] + dr.lengths["inner"] + dr.lengths["radial"])
    assert dr.total_mass == pytest.approx(dr.ring_units * (lam * per_bay + 7 * dr.hinge_mass), rel=1e-12)


def test_bad_input_names_the_parameter():
    for kw, param in (({"units": 5}, "units"), ({"ring_units": 2}, "units"), ({"aperture": -1.0}, "aperture"),
                      ({"stowed_angle": 0.1}, "stowed-angle")):
        with pytest.raises(InputError) as e:
            DoubleRing(**kw)
        assert e.value.parameter == param


@pytest.mark.parametrize("variant", ["with-links", "without-links"])
def test_modal_agrees_with_the_fe_frame(variant):
    """The module cantilevered at its base corner (four hubs clamped), hinges latched: the Drake structural model (rigid
    finite elements, k = data/structure.json's 32) and the PyNite frame (two independent models) agree on the first four
    modes. Measured: 0.42 % with the radial pantographs (the third mode), 0.08 % without; the k = 32 model converges as
    O(1/k^2) (docs/modal.md), so 1 %. Mass: the Drake model's is the closed form's (measured 2e-15); PyNite's, read
    back from its assembled mass matrix, 3.7e-9 above it."""
    from tsdtm_drake.structure.double_ring import drake_modes, fe_modes

    dr = DoubleRing(aperture=25.0, units=1, variant=variant)
    a, b = drake_modes(dr, 4), fe_modes(dr, 4)
    assert max(abs(x / y - 1) for x, y in zip(a.frequencies_hz, b.frequencies_hz, strict=True)) < 0.01
    assert np.all(np.diff(a.frequencies_hz) >= 0) and a.frequencies_hz[0] > 0
    assert a.total_mass_kg == pytest.approx(dr.total_mass, rel=1e-12)
    assert b.total_mass_kg == pytest.approx(dr.total_mass, rel=1e-8)


def test_the_radial_pantographs_stiffen_the_module():
    """Without the radial pairs each ring is a cantilevered scissor bay on its own: f1 falls (measured 2.03 -> 1.31 Hz)."""
    from tsdtm_drake.structure.double_ring import drake_modes

    with_links = drake_modes(DoubleRing(aperture=25.0, units=1), 1).frequencies_hz[0]
    without = drake_modes(DoubleRing(aperture=25.0, units=1, variant="without-links"), 1).frequencies_hz[0]
    assert without < with_links


@pytest.mark.parametrize(("units", "n"), ((1, 12), (3, 3), (6, 6)))
def test_plant_builds_closes_and_has_the_stated_mobility(units, n):
    """The SDF (a tree from the welded base hub, the other revolutes as pairs of ball constraints) parses into a Drake plant
    whose closures hold at the closed form's poses over the stroke (measured <= 1.9e-11 m: the SDF's 1e-12 grid on ~10 m
    coordinates), whose mass is the closed form's, and whose closure Jacobian has the file's mobility: the same count
    as the hand-built twist Jacobian, from Drake's kinematics."""
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    dr = DoubleRing(aperture=25.0, ring_units=n, units=units)
    model = DoubleRingModel(dr)
    plant = model.plant()
    ctx = plant.CreateDefaultContext()
    for t in _stroke(dr, 5):
        plant.SetPositions(ctx, model.q(plant, float(t)))
        assert model.closure_residual(plant, ctx) <= 1e-9
    assert plant.CalcTotalMass(ctx) == pytest.approx(dr.total_mass, rel=1e-11)
    assert model.mobility(plant) == int(load_data()["family"]["mobility"]["module" if units == 1 else "ring"])
    assert model.sdf() == DoubleRingModel(DoubleRing(aperture=25.0, ring_units=n, units=units)).sdf()  # canonical text


def test_cli_runs_the_spatial_family(capsys, tmp_path):
    """geometry, mobility, sdf and modal take --family double_ring; the numbers are the library's."""
    from tests.cli_helpers import run, strict_loads
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    assert run(["geometry", "--family", "double_ring", "--units", "1", "--json"]) == 0
    g = strict_loads(capsys.readouterr().out)
    dr = DoubleRing(aperture=25.0, units=1)
    assert g["max_closure_residual_m"] <= 1e-9 and g["storage_ratio_diameter"] == dr.storage().storage_ratio_diameter
    assert run(["mobility", "--family", "double_ring", "--units", "1", "--json"]) == 0
    m = strict_loads(capsys.readouterr().out)
    assert m["numerical"] == m["numerical_plant"] == 1
    out = tmp_path / "dr.sdf"
    assert run(["sdf", "--family", "double_ring", "--units", "1", "-o", str(out)]) == 0
    assert out.read_text() == DoubleRingModel(dr).sdf()
    assert capsys.readouterr().out.startswith(f"wrote {out}")
    assert run(["modal", "--family", "double_ring", "--units", "1", "--modes", "2", "--json", "-o", str(tmp_path / "modal")]) == 0
    d = strict_loads(capsys.readouterr().out)
    assert len(d["frequencies_hz"]) == 2 and (tmp_path / "modal" / "modes.json").is_file()


def test_cli_other_commands_refuse_the_spatial_family(capsys, tmp_path):
    """The scissor lattice's angles are refused for it: one line naming the option, exit 2, nothing written; the help lists it
    where it runs (animate and report: tests/test_double_ring_cli.py; optimize-design: tests/test_design_double_ring.py)."""
    from tests.cli_helpers import run

    for argv in (["geometry", "--family", "double_ring", "--stowed-angle", "20"],):
        assert run(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and ("--family" in err[0] or "--stowed-angle" in err[0]), (argv, err)
    assert not any(tmp_path.iterdir())
    for cmd, listed in (("geometry", True), ("modal", True), ("deploy", True), ("animate", True), ("optimize-design", True)):
        assert run([cmd, "--help"]) == 0
        assert ("double_ring" in capsys.readouterr().out) is listed, cmd


def test_one_module_deploys_to_lockup(tmp_path, capsys):
    """`tsdtm deploy --family double_ring --units 1`: the module reeled by its cable locks up (every bar at 45 deg) on a
    taut cable, i.e. no sooner than the reel pays in the stroke (ramp included: stroke / v + ramp / 2), and passes the
    half stroke no sooner than the reel does; the tension stays within the winch's torque limit over its reel radius
    (2000 N; measured peak 20.9 N) and the closures stay closed (SAP's ball constraints; measured 7.2e-7 m at 10 ms, the
    planar families' bound 1e-4 m)."""
    import json

    from tests.cli_helpers import run
    from tsdtm_drake.config import load_deployment

    assert run(["deploy", "--family", "double_ring", "--units", "1", "-o", str(tmp_path / "d")]) == 0
    capsys.readouterr()
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    dep = load_deployment()
    ramp, v = dep["simulation"]["ramp_s"], s["speed_m_s"]
    assert s["status"] == "locked" and s["final_angle_deg"] == pytest.approx(45.0, abs=0.01)
    assert s["deploy_time_s"] >= s["cable_stroke_m"] / v + ramp / 2
    assert s["intermediate_time_s"] >= 0.5 * s["cable_stroke_m"] / v + ramp / 2
    assert 0 < s["peak_tension_N"] < dep["winch"]["torque_limit_Nm"] / dep["winch"]["reel_radius_m"]
    assert s["max_closure_residual_m"] < 1e-4


def test_deploy_refuses_what_the_run_does_not_model(capsys, tmp_path):
    from tests.cli_helpers import run

    for argv, opt in ((["--units", "2"], "--units"), (["--units", "1", "--gravity"], "--gravity"),
                      (["--units", "1", "--cable-force", "implicit"], "--cable-force"), (["--units", "1", "--speed", "0"], "--speed")):
        assert run(["deploy", "--family", "double_ring", *argv, "-o", str(tmp_path / "d")]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and opt in err[0], (argv, err)
    assert not any(tmp_path.iterdir())


def _module_drive(aperture: float = 25.0):
    from tsdtm_drake.deployment.double_ring import drive
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    dr = DoubleRing(aperture=aperture, units=1)
    model = DoubleRingModel(dr)
    return dr, model, drive(dr, model, model.plant())


def test_quasi_static_tension_is_the_pivot_springs_virtual_work():
    """Two methods: the drive's tension T = -(dE/dtheta) / (dl/dtheta) from the exact opening rates (multibody/double_ring
    .opening(rate=1)) against central differences of the springs' energy E = sum k (f - f_free)^2 / 2 and of the cable
    length; dl/dtheta against the closed form L_o cos(theta) (the cable is the outer vertical, l = L_o sin(theta)). The
    differences' truncation error is O(delta^2) (delta = 1e-5 rad: ~1e-10 relative), their round-off ~1e-16 / delta."""
    dr, model, dv = _module_drive()
    np.testing.assert_allclose(dv.dl, dr.lengths["outer"] * np.cos(dv.theta), rtol=1e-12)
    np.testing.assert_allclose(dv.length, dr.lengths["outer"] * np.sin(dv.theta), rtol=1e-13)

    def energy(th: float) -> float:
        return float(np.sum(0.5 * dv.spring_k * (model.opening(th) - dv.spring_free) ** 2))

    a, b = dv.ends[0]

    def length(th: float) -> float:
        return float(np.linalg.norm(dr.hub_position(a, th) - dr.hub_position(b, th)))

    d = 1e-5
    for k in range(1, len(dv.theta) - 1, 8):
        th = float(dv.theta[k])
        fd = -(energy(th + d) - energy(th - d)) / (length(th + d) - length(th - d))
        assert dv.tension()[k] == pytest.approx(fd, rel=1e-8, abs=1e-9)
        df = (model.opening(th + d) - model.opening(th - d)) / (2 * d)
        np.testing.assert_allclose(model.opening(th, rate=1), df, rtol=1e-8, atol=1e-9)
    assert dv.tension()[-1] > 0 and dv.tension()[0] > 0  # the springs are preloaded stowed and resist the opening
    # the linear spring through the sized torques: |k (f - free)| is the torque at lock deployed (f = 0), the preload stowed
    np.testing.assert_allclose(np.abs(dv.spring_k * dv.spring_free), dv.torque_at_lock, rtol=1e-12)
    np.testing.assert_allclose(np.abs(dv.spring_k * (model.opening(dr.stowed_angle) - dv.spring_free)), dv.torque_stowed, rtol=1e-9)


@pytest.mark.parametrize("aperture, ring_units, units", [(25.0, 12, 1), (25.0, 12, 12), (5.0, 18, 18)])
def test_pivot_springs_are_sized_so_the_tension_covers_the_reels_inertial_force(aperture, ring_units, units):
    """The family's rule (deployment/double_ring.spring_torques): on the reel profile, the springs' quasi-static tension
    is at least tension_margin x m_l v |dv/dl| everywhere (m_l the structure's mass along one cable, from the plant's mass
    matrix), with equality where the preload binds (the least preload); checked against the tension recomputed from
    the springs' k and free opening by central differences of their energy (truncation ~1e-10 relative at 1e-5 rad)."""
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.double_ring import drive, reel_profile
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    dr = DoubleRing(aperture=aperture, ring_units=ring_units, units=units)
    model = DoubleRingModel(dr)
    dv = drive(dr, model, model.plant())
    margin = float(dr.data["cable"]["springs"]["tension_margin"])
    lengths, speeds = reel_profile(dv, DeploymentConfig.load())
    order = np.argsort(dv.length)
    length = dv.length[order]
    m_l = (dv.mass_theta / dv.dl**2 / dv.cables)[order]
    v = np.interp(length, lengths, speeds)
    need = margin * m_l * v * np.abs(np.gradient(v, length))
    a, b = dv.ends[0]

    def energy(th: float) -> float:
        return float(np.sum(0.5 * dv.spring_k * (model.opening(th) - dv.spring_free) ** 2))

    def cable(th: float) -> float:
        return float(np.linalg.norm(dr.hub_position(a, th) - dr.hub_position(b, th)))

    d = 1e-5
    fd = np.array([-(energy(th + d) - energy(th - d)) / (cable(th + d) - cable(th - d)) / dv.cables for th in dv.theta[1:-1]])
    np.testing.assert_allclose(dv.tension()[1:-1], fd, rtol=1e-7)
    tension = dv.tension()[order]
    assert np.all(tension >= need * (1 - 1e-9))
    assert 0 < dv.torque_stowed < dv.torque_at_lock == float(dr.data["cable"]["springs"]["torque_at_lock_Nm"])
    assert float(np.min(tension - need)) == pytest.approx(0.0, abs=1e-9 * float(np.max(tension)))


def test_module_deploys_through_the_diagram_and_its_tension_is_the_springs():
    """The module's Diagram (RopeActuator, PivotSprings, a weld latch per pivot, the DeploymentSupervisor) run by
    run.simulate: it locks up (every latch engaged, the supervisor's lock-up event), no sooner than the reel profile's
    stroke time and no later than that plus the soft start. While the reel runs at its full speed v the logged cable
    tension is Lagrange's along the cable (mobility 1, the structure's mass m_l(l) along it from the plant's mass matrix):
    T = T_eq + c_l v - m_l'(l) v^2 / 2, T_eq the pivot springs' virtual work and c_l their dampers along the cable."""
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.double_ring import build
    from tsdtm_drake.deployment.rope import RopeActuator
    from tsdtm_drake.deployment.run import simulate
    from tsdtm_drake.deployment.supervisor import DeploymentSupervisor
    from tsdtm_drake.multibody.double_ring import PivotSprings

    dr = DoubleRing(aperture=25.0, units=1)
    cfg = DeploymentConfig.load()
    dep = build(dr, cfg)
    kinds = {type(s) for s in dep.diagram.GetSystems()}
    assert {PivotSprings, DeploymentSupervisor} <= kinds and any(isinstance(s, RopeActuator) for s in dep.diagram.GetSystems())
    sim = simulate(dep, False, False)
    ev = dict(sim.final.events)
    plan = dep.plan
    assert all(sim.final.latched) and len(sim.final.latched) == 4
    assert plan.profile_stroke_time <= ev["lockup"] <= plan.profile_stroke_time + plan.start_ramp
    t, tens = (lambda lg: (lg.sample_times(), lg.data()[0]))(dep.loggers["tension"].FindLog(sim.root))
    tc, lengths = (lambda lg: (lg.sample_times(), lg.data()[0]))(dep.loggers["cable_length"].FindLog(sim.root))
    dv = dep.parts.drive
    rate = np.gradient(lengths, tc)
    full = (np.abs(rate + cfg.sequence.speed) < 1e-3 * cfg.sequence.speed) & (tc < ev["lockup"])  # the reel at its full speed
    assert full.sum() > 50
    th = np.arcsin(lengths[full] / dr.lengths["outer"])
    m_l = dv.mass_theta / dv.dl**2  # the structure's mass along the cable (one cable), kg
    dm = np.gradient(m_l, dv.length)
    v = -rate[full]
    quasi = (np.interp(th, dv.theta, dv.tension()) + np.interp(th, dv.theta, dv.damping_theta / dv.dl**2) * v
             - 0.5 * np.interp(th, dv.theta, dm) * v**2)
    logged = np.interp(tc[full], t, tens)
    # the cable's own mode (~0.5 s, lightly damped) rides on it by up to 7 %: over the window's ~30 periods its mean is
    # ~7 % / 30; measured 0.05 % (without the 1/2 m_l' v^2 term 0.6 %)
    assert abs(float(np.mean(logged - quasi))) <= 5e-3 * float(np.mean(quasi))


def test_a_low_winch_torque_limit_stalls_where_the_springs_balance_the_line_pull():
    """With a 0.2 N m limit (4 N of line pull on the 50 mm drum, under the 12.4 N the springs need at lock) the winch
    stalls short of lock-up: an outcome with status 'stalled', not an exception, and not lock-up. The ring then stands
    where the springs' quasi-static tension equals the line pull, and the cable carries it: within the dampers' force
    at the stall's speed bound (c_l x STALL_SPEED_FRACTION x v) and 1 % for the plant's following of the closed form.
    The springs are the unpreloaded ones (tension_margin 0): the sized preload needs 17.6 N stowed, so 4 N would not
    lift the ring off stowed at all."""
    from tsdtm_drake.deployment.double_ring import STALL_SPEED_FRACTION, deploy, drive
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    data = load_data()
    data["cable"]["springs"]["tension_margin"] = 0.0  # no preload: springs free stowed, so the ring can leave stowed
    dr = DoubleRing(aperture=25.0, units=1, data=data)
    model = DoubleRingModel(dr)
    dv = drive(dr, model, model.plant())
    assert dv.torque_stowed == 0.0
    res = deploy(dr, torque_limit=0.2, stall_s=20.0)
    assert res.status == "stalled" and math.isnan(res.deploy_time_s) and "lockup" not in res.summary["events"]
    th = math.radians(res.final_angle_deg)
    assert dr.deployed_angle < th < dr.stowed_angle
    pull = 0.2 / 0.05
    tol = float(np.interp(th, dv.theta, dv.damping_theta / dv.dl**2)) * STALL_SPEED_FRACTION * res.speed_m_s + 0.01 * pull
    assert res.final_tension_N == pytest.approx(pull, abs=tol)
    assert float(np.interp(th, dv.theta, dv.tension())) == pytest.approx(res.final_tension_N, abs=tol)


@pytest.mark.slow
def test_the_ring_deploys_and_stows_again(tmp_path, capsys):
    """`tsdtm deploy --family double_ring --units 12 --cycle` (25 m, one cable per bay on one winch): every pivot's latch
    engages at one step (mobility 1), the ring is held, released and folded back to stowed by its springs; lock-up after
    the half stroke and the cycle after lock-up, the closures closed and the tension within the winch's line pull.
    About two minutes of CPU (20,803 plant steps of 10 ms)."""
    import json

    from tests.cli_helpers import run
    from tsdtm_drake.config import load_deployment

    assert run(["deploy", "--family", "double_ring", "--units", "12", "--cycle", "-o", str(tmp_path / "d")]) == 0
    capsys.readouterr()
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    dep = load_deployment()
    assert s["status"] == "stowed" and s["cables"] == 12 and s["latches"] == 36 and s["latch_spread_s"] == 0.0
    # the winch does not droop (the family's tension feed-forward): lock-up is the reel profile's time plus what the
    # S-curve soft start loses (half of it) and the cables' stretch at lock over the last reel speed, within the start
    assert s["tension_feedforward"] == 1.0
    assert s["profile_stroke_time_s"] <= s["deploy_time_s"] <= s["profile_stroke_time_s"] + s["start_ramp_s"]
    assert s["slack_fraction_deploy"] == 0.0  # the sized springs keep the cables taut (0.094 unpreloaded, on the old loop)
    assert s["intermediate_time_s"] < s["deploy_time_s"] < s["cycle_time_s"]
    # the supervisor ends the stow within stowed_tolerance of the stowed length, dl/dtheta = L_o cos(theta) short of it; the
    # ring coasts on after the stop (measured 0.068 deg short, against 0.072 deg for the tolerance): twice it
    dr = DoubleRing(aperture=25.0)
    short = dep["simulation"]["stowed_tolerance_m"] / (dr.lengths["outer"] * math.cos(dr.stowed_angle))
    assert 0 <= load_data()["stowed_angle_deg"] - s["final_angle_deg"] < math.degrees(2 * short)
    assert 0 < s["peak_tension_N"] < dep["winch"]["torque_limit_Nm"] / dep["winch"]["reel_radius_m"]
    assert s["max_closure_residual_m"] < 1e-4


def test_compare_row_when_named(capsys, tmp_path):
    """`tsdtm compare --families double_ring` gives its row from its own models (closed-form mass and storage, the
    Drake structural f1 with and without the radial pantographs), the paper's quoted values beside, and the figures;
    the default comparison (the planar registry) does not include it."""
    import json

    from tests.cli_helpers import run
    from tsdtm_drake.structure.double_ring import drake_modes

    out = tmp_path / "c"
    assert run(["compare", "--families", "double_ring", "--units-per-family", "double_ring=6", "--no-deploy", "--json", "-o", str(out)]) == 0
    capsys.readouterr()
    res = json.loads((out / "compare.json").read_text())
    (row,) = res["rows"]
    dr = DoubleRing(aperture=25.0, ring_units=6)
    assert row["family"] == "double_ring" and row["units"] == 6 and row["links"] == 36
    assert row["mass_kg"] == pytest.approx(dr.total_mass, rel=1e-12)
    assert row["storage_ratio_volume"] == pytest.approx(dr.storage().storage_ratio_volume, rel=1e-12)
    assert row["f1_hz"] == pytest.approx(drake_modes(dr, 1).frequencies_hz[0], rel=1e-9)
    assert row["f1_without_links_hz"] < row["f1_hz"]
    assert row["deploy_time_s"] is None and row["deployment_status"].startswith("not run")
    assert "quoted" in res["paper"]["label"].lower()
    md = (out / "compare.md").read_text()
    assert "| Double ring truss | 5 | 18 | 60 / 102 / — | — / — / — |" in md
    assert (out / "shapes.png").stat().st_size > 0 and (out / "bars.png").stat().st_size > 0
    from tsdtm_drake.config import families

    assert "double_ring" not in families()


def test_compare_row_deploys_the_whole_ring(monkeypatch, tmp_path):
    """The double ring's compare row takes its deployment columns from its whole ring's cycle (deploy on the row's ring,
    cycle=True, the common speed) and labels that basis (deployment_units = its bays; the quoted table's cell says whole
    ring). The run itself is replaced by a recorder (its physics: the tests above)."""
    from tsdtm_drake.deployment import double_ring as dep_dr
    from tsdtm_drake.outputs.family_compare import CompareCase, compare_families, markdown

    calls = []

    def fake(dr, cycle=False, speed=None, **kw):
        calls.append((dr.units, dr.ring_units, cycle, speed))
        return dep_dr.RingDeployment("stowed", {"intermediate_time_s": 1.5, "deploy_time_s": 2.5, "cycle_time_s": 4.5,
                                                "peak_tension_N": 7.0, "cables": dr.ring_units})

    monkeypatch.setattr(dep_dr, "deploy", fake)
    case = CompareCase(aperture=5.0, units={"double_ring": 6}, speed=0.05, names=("double_ring",))
    res = compare_families(case)
    (row,) = res["rows"]
    assert calls == [(6, 6, True, 0.05)]
    assert (row["intermediate_time_s"], row["deploy_time_s"], row["cycle_time_s"], row["peak_tension_N"]) == (1.5, 2.5, 4.5, 7.0)
    assert row["deployment_units"] == 6 and "whole ring, 6 cables on one winch" in row["deployment_status"]
    assert "| Double ring truss | 5 | 18 | 60 / 102 / — | 1.5 / 2.5 / 4.5 (whole ring, 6 units) |" in markdown(res)
    assert "double-ring truss" in res["deployment_basis"] and "whole ring" in res["deployment_basis"]


def test_a_ring_deploys_under_the_hub_speed_cap_on_taut_cables():
    """The 3-bay ring at 25 m (21.6 m bars; each cable sees 2,160 kg of the ring stowed) reeled to lock-up with the
    family's winch (tension fed forward: no droop) and its sized springs: every cable carries tension on every plant
    step of the deployment, and no hub outruns the post-speed cap by more than the numerics allow. The quasi-static hub
    speed is the reel profile's speed times the closed form's hub rate over the cable's, which the profile caps at its
    81 samples; the allowance is its largest value on 2001 points (between samples the ratio is not linear in the
    length), times 1 + soft_start_residual (what the soft start may leave ringing on the structure's mode on its
    cables, `s_curve_residual`), plus the largest stretch rate of the cables (T (l + routing) / EA, logged every step)
    times the largest hub ratio. On the proportional loop alone with the unpreloaded springs this ring bounced on
    slack cable through most of its deployment (docs/double_ring.md). About 20 CPU s."""
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.double_ring import build, reel_profile
    from tsdtm_drake.deployment.run import simulate

    dr = DoubleRing(aperture=25.0, ring_units=3, units=3)
    cfg = DeploymentConfig.load()
    dep = build(dr, cfg)
    assert dep.parts.rope.winch.tension_feedforward == 1.0 and dep.parts.drive.torque_stowed > 0
    sim = simulate(dep, False, False)
    ev = dict(sim.final.events)
    assert all(sim.final.latched) and "lockup" in ev
    lock = ev["lockup"]
    tl, tens = (lambda lg: (lg.sample_times(), lg.data()))(dep.loggers["tension"].FindLog(sim.root))
    deploying = tl <= lock
    assert float(np.min(tens[:, deploying])) > 0.0  # every cable, every step, from stowed to lock-up
    ts, xs = (lambda lg: (lg.sample_times(), lg.data()))(dep.loggers["state"].FindLog(sim.root))
    plant = dep.parts.plant
    ctx = plant.CreateDefaultContext()
    hubs = [int(plant.GetBodyByName(h).index()) for h in dr.hubs]
    peak = 0.0
    for k in np.nonzero(ts <= lock)[0]:
        plant.SetPositionsAndVelocities(ctx, xs[:, k])
        vel = plant.get_body_spatial_velocities_output_port().Eval(ctx)
        peak = max(peak, max(float(np.linalg.norm(vel[i].translational())) for i in hubs))
    base, lo = dep.parts.model.base, dr.lengths["outer"]
    th = np.linspace(dr.deployed_angle, dr.stowed_angle, 2001)
    ratio = np.array([max(float(np.linalg.norm(dr.hub_position(h, x, 1) - dr.hub_position(base, x, 1))) for h in dr.hubs)
                      / abs(lo * math.cos(x)) for x in th])
    quasi = float(np.max(np.interp(lo * np.sin(th), *reel_profile(dep.parts.drive, cfg)) * ratio))
    tc, lengths = (lambda lg: (lg.sample_times(), lg.data()))(dep.loggers["cable_length"].FindLog(sim.root))
    free = np.interp(tl, tc, np.mean(lengths, axis=0)) + cfg.cable.routing_length
    stretch = tens[:, deploying] * free[deploying] / cfg.cable.axial_stiffness
    stretch_rate = float(np.max(np.abs(np.diff(stretch, axis=1)) / np.diff(tl[deploying])))
    allowance = quasi * (1 + float(dr.data["cable"]["soft_start_residual"])) + stretch_rate * float(ratio.max())
    assert cfg.sequence.max_post_speed <= quasi < 1.01 * cfg.sequence.max_post_speed
    assert peak <= allowance


def test_a_preload_above_the_torque_at_lock_raises_the_torque_at_lock():
    """Where the rule asks a preload above the data's torque at lock (here tension_margin 20 on the 25 m module: 10 x
    the 1.75 N m it needs at 2), the springs are not built stiffening towards stowed: the torque at lock is raised to
    twice the constant torque that would just do, and the preload, below it, still covers the margin everywhere."""
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.double_ring import drive, reel_profile
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    data = load_data()
    data["cable"]["springs"]["tension_margin"] = 20.0
    dr = DoubleRing(aperture=25.0, units=1, data=data)
    model = DoubleRingModel(dr)
    dv = drive(dr, model, model.plant())
    assert dv.torque_at_lock > float(data["cable"]["springs"]["torque_at_lock_Nm"]) and 0 < dv.torque_stowed < dv.torque_at_lock
    lengths, speeds = reel_profile(dv, DeploymentConfig.load())
    order = np.argsort(dv.length)
    v = np.interp(dv.length[order], lengths, speeds)
    need = 20.0 * (dv.mass_theta / dv.dl**2 / dv.cables)[order] * v * np.abs(np.gradient(v, dv.length[order]))
    assert np.all(dv.tension()[order] >= need * (1 - 1e-9))
