"""The reduced screening plant of the reliability study (reliability/reduced.py; data/reliability.json plants.reduced):
agreement with the full plant at zero scatter, the fault outcomes, its quasi-static tension against virtual work, and
serial against a LocalCluster."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import Fault, draw_sample


@pytest.fixture(scope="module")
def one_unit() -> Mechanism:
    return Mechanism(RingSpec(units=1))


@pytest.fixture(scope="module")
def ring() -> Mechanism:
    return Mechanism(RingSpec(units=12))


def _run(mech, sample, **kw):
    from tsdtm_drake.reliability.runner import simulate_sample

    return simulate_sample(mech, sample, plant="reduced", **kw)


def test_zero_scatter_on_the_reduced_plant_is_the_full_plants_lock_up(one_unit):
    """Both plants run the same supervisor at the same step h = 10 ms, and both engage a latch at the first step at which
    its fold is inside its window: the engagement is quantised to the step, the reduced plant snaps the ring straight over
    the next step as the full plant's weld snaps its chord (one step each), so the lock-up times differ by at most 2 h
    (measured: 0 s on one unit without the routing's friction, 61.88 s; 0.01 s with it). Up to the full plant's lock-up
    step its tension is the quasi-static spring balance near lock-up, through the routing's capstan e^{mu theta}, plus
    the approach's dynamics on either plant (the path's own tension, before the load model); 1 %: the explicit cable's lag of one step
    there is (dT/dt) h ~ 0.3 N/s x 10 ms, 1e-4 of 27 N, and the full plant's closures are near-rigid (measured 0.03 %).
    In its lock-up step the full plant's chord can cross straight (its fold changes sign: the engagement's phase within
    the step), and the drum reels into a chord that stops: that step's tension rises by at most k v h (k = EA / U the
    cable's stiffness, v the reel speed at lock-up), which the rigid path, snapped straight at its engagement, does not
    have (measured: 0.63 N, where k v h = 8.8 N)."""
    from tsdtm_drake.reliability.plant import build_sample
    from tsdtm_drake.reliability.reduced import simulate_reduced
    from tsdtm_drake.reliability.runner import simulate_sample

    s = draw_sample(1, 0, 2, 1, scatter=False)
    full, hist = simulate_sample(one_unit, s, series=True)
    red, _ = _run(one_unit, s)
    h = 0.01
    assert full["outcome"] == red["outcome"] == "locked"
    assert abs(red["time_s"] - full["time_s"]) <= 2 * h + 1e-9, (red["time_s"], full["time_s"])
    t, T = hist["tension_time"], hist["tension_N"]
    before = float(T[t < full["time_s"] - 0.5 * h].max())
    path = simulate_reduced(one_unit, s).peak_tension  # the path's own tension, before the load model
    assert abs(path - before) < 0.01 * before, (path, before)
    dep = build_sample(one_unit, s)
    c, plan = dep.config, dep.plan
    k = c.cable.axial_stiffness / (plan.deployed_length + c.cable.routing_length)  # the shortest free length: k's largest
    v_lock = min(c.sequence.speed, float(plan.profile[1][0]))  # the reel's speed cap at the deployed end
    assert 0.0 <= full["peak_tension_N"] - before <= k * v_lock * h, (full["peak_tension_N"], before, k * v_lock * h)
    # the load model's lock-up rise on the path's tension is the same one-step rise, calibrated on this nominal unit
    assert 0.0 <= red["peak_tension_N"] - path <= k * v_lock * h, (red["peak_tension_N"], path, k * v_lock * h)
    # the load model (reliability/loads.py) at zero imbalance: the nominal unit's joint reaction, measured on the full plant
    from tsdtm_drake.reliability.loads import load_gains

    assert red["peak_joint_force_N"] == pytest.approx(load_gains(one_unit.spec).joint_base_N, rel=1e-12)
    assert math.isfinite(red["peak_latch_load_N"])


@pytest.mark.parametrize("units", [1, 12])
def test_a_failed_latch_never_locks_on_the_reduced_plant(units, one_unit, ring):
    mech = one_unit if units == 1 else ring
    n_h = 2 * units
    s = draw_sample(3, 0, n_h, units, faults=(Fault.parse("latch-fails"),))
    row, _ = _run(mech, s)
    target = s.fault("latch-fails")[1]
    assert row["outcome"] not in ("locked", "error"), row
    assert not math.isfinite(row["time_s"])
    from tsdtm_drake.deployment.path import unit_hinges

    hs = unit_hinges(mech)
    assert (row["unit"], row["hinge"]) == (hs[target].unit, hs[target].node)


def _virtual_work_tension(mech, sample, fold: float) -> float:
    """The cable tension that holds the sample's springs (per-hinge factors, relaxation, case) at the configuration
    whose largest fold is `fold`, by virtual work on the closed-loop geometry: sum_i tau_i dfold_i/dtheta over the ring's
    hinges / (N dl/dtheta), tau_i = k (1 + delta_i) (free - fold_i)."""
    from tsdtm_drake.deployment.loop import unit_cable_rate
    from tsdtm_drake.deployment.path import solve_fold, unit_hinges
    from tsdtm_drake.multibody.hinges import fold_angles_from_geometry, fold_rates_from_geometry
    from tsdtm_drake.reliability.plant import sample_config

    cfg = sample_config(mech, sample, plant="full")
    ucfg, rates = solve_fold(mech, fold)
    hs = unit_hinges(mech)
    folds = fold_angles_from_geometry(mech, mech.poses(ucfg), hs)
    dfold = fold_rates_from_geometry(mech, mech.body_velocities(ucfg, rates), hs)
    k = cfg.springs.stiffness * sample.values("spring_torque_factor")
    work = float(np.sum(k * (cfg.springs.free_angle - folds) * dfold))
    return work / (mech.n_units * unit_cable_rate(mech, ucfg, rates))


@pytest.mark.parametrize("units", [1, 12])
def test_a_stalled_motor_is_a_stall_held_at_the_virtual_work_tension(units, one_unit, ring):
    """motor-stall:0.5 with the spring scatter on: the reduced plant ends `stalled` (not timed out), with the winch at
    its torque limit, the cables at tau_max / (r N), at the configuration where the sample's springs, by virtual work on
    the geometry (not the reduced model's tables), need that tension. The stall window is lengthened to 120 s: with
    the data's 10 s the check fires while the ring swings back from its overshoot past X (the full plant's as well),
    not at rest. After 120 s with less than stall_progress (1 mm) of progress the ring creeps at v < 1e-5 m/s of
    cable (1e-3 of v_r), so the Coulomb terms it still sees are tanh(v / reg) ~ 1e-3 of their 0.075 N m per hinge
    against a 14-28 N m balance per hinge, and the fit of the tables is 1e-6 (ell') to 1e-13 (m, V') relative: 2e-3
    relative holds. The routing's guides are frictionless here: at creep speeds its regularised capstan is a damper
    mu theta T / v_r along the cable (~100 N s/m) against the springs' small stiffness along it, which keeps the ring
    creeping by more than the 1 mm in 120 s (the study's own 10 s window still ends such a sample stalled). With the
    guides frictionless and the unit's pulley straight (theta 0) the slip regularisation v_r acts on no force; it is set
    to 1e-6 m/s so that the stall rule's creep bound (v_r x the window, reliability/stall.py) stays below the 1 mm
    that brings the ring to rest."""
    import copy

    from tsdtm_drake.config import load_reliability

    mech = one_unit if units == 1 else ring
    s = draw_sample(3, 0, 2 * units, units, faults=(Fault.parse("motor-stall:0.5"),))
    s = replace(s, inputs={k: (0.0 if k.startswith("guide_mu[") else v) for k, v in s.inputs.items()})
    data = copy.deepcopy(load_reliability())
    data["outcomes"]["stall_window_s"] = 120.0  # the data's 10 s ends the run in the ring's first swing back
    data["regularisation"]["slip_reg_m_s"] = 1e-6  # no force depends on it here (above)
    row, series = _run(mech, s, series=True, data=data)
    from tsdtm_drake.reliability.plant import sample_config

    cfg = sample_config(mech, s, plant="full")
    assert row["outcome"] == "stalled" and row["phase"] == "deploy", row
    assert "of" in row["message"]
    t_sat = cfg.winch.torque_limit / (cfg.winch.reel_radius * units)
    tension = float(series["tension_N"][-1])
    # the saturated drum: tau_max / r = N T + (J / r^2) dw/dt; its creep's inertia is a fraction of a per cent
    assert abs(tension - t_sat) < 5e-3 * t_sat, (tension, t_sat)
    vw = _virtual_work_tension(mech, s, float(series["fold_rad"][-1]))
    assert abs(vw - tension) < 2e-3 * tension, (vw, tension)


@pytest.mark.parametrize("index", [4, 9])
def test_a_stalled_motor_with_the_routing_guides_creeping_is_a_stall_converged_in_the_regularisation(index, ring):
    """motor-stall:0.5 on the 12-unit ring with every input as the study (seed 1) draws it, the routing guides' friction
    included, and the data's stall window: samples 4 and 9 crept on at the torque limit (their guides' regularised
    capstan losing its friction as the slip falls) faster than 1 mm in 10 s until the time bound (timed out). They end
    stalled, long before the bound, at half the regularisation as well; the two stall points differ by less than the
    difference of the two runs' creep bounds, (v_r - v_r / 2) x the stall window, along the cable."""
    from tsdtm_drake.config import load_reliability
    from tsdtm_drake.deployment.diagram import unit_cable_length
    from tsdtm_drake.reliability.plant import sample_config
    from tsdtm_drake.reliability.reduced import simulate_reduced

    d = load_reliability()
    s = draw_sample(1, index, 24, 12, faults=(Fault.parse("motor-stall:0.5"),))
    assert min(v for k, v in s.inputs.items() if k.startswith("guide_mu[")) > 0.0  # the routing's capstan is on
    seq = sample_config(ring, s, plant="full").sequence
    l0, l1 = (unit_cable_length(ring, ring.unit.config(x)) for x in (0.0, 1.0))
    bound = seq.max_time_factor * (l0 - l1) / seq.speed + seq.max_time_margin  # the time bound's floor: the stroke at the top speed
    runs = [simulate_reduced(ring, s, data=d, series=True, regularisation=reg) for reg in (1.0, 0.5)]
    for run in runs:
        assert run.outcome == "stalled" and run.phase == "deploy", (run.outcome, run.end_time)
        assert run.stall_torque >= d["outcomes"]["torque_limit_fraction"] * run.motor_torque_limit
        assert run.end_time < 0.5 * bound  # ended by the detection, long before the time bound
    gap = abs(runs[0].series["cable_length_m"][-1] - runs[1].series["cable_length_m"][-1])
    assert gap < 0.5 * float(d["regularisation"]["slip_reg_m_s"]) * float(d["outcomes"]["stall_window_s"]), gap


@pytest.mark.slow
def test_a_stalled_motor_with_the_routing_guides_is_a_stall_on_both_plants_of_three_units():
    """motor-stall:0.5 on the 3-unit ring (sample 0 of seed 1, every input drawn, the guides' friction on; ~50 CPU s on
    the full plant): both plants end stalled while the cable still creeps, by more than the 1 mm in the last stall
    window that the earlier rule waited for (on the old code the reduced plant crept on to 646 s), and the two plants'
    stalls come within one stall window of each other (the rule's resolution: it fires as the window's mean slip
    falls below v_r)."""
    from tsdtm_drake.config import load_reliability

    det = load_reliability()["outcomes"]
    mech = Mechanism(RingSpec(units=3))
    s = draw_sample(1, 0, 6, 3, faults=(Fault.parse("motor-stall:0.5"),))
    rows = {}
    for plant in ("full", "reduced"):
        row, series = _run(mech, s, series=True) if plant == "reduced" else _full(mech, s)
        assert row["outcome"] == "stalled" and row["phase"] == "deploy", (plant, row)
        t, length = np.asarray(series["time"]), np.asarray(series["cable_length_m"])
        crept = float(np.interp(t[-1] - float(det["stall_window_s"]), t, length) - length[-1])
        assert crept > float(det["stall_progress_m"]), (plant, crept)
        rows[plant] = row
    assert abs(rows["full"]["end_time_s"] - rows["reduced"]["end_time_s"]) < float(det["stall_window_s"]), rows


def _full(mech, sample):
    from tsdtm_drake.reliability.runner import simulate_sample

    return simulate_sample(mech, sample, plant="full", series=True)


def test_the_reduced_plant_runs_the_same_samples_serial_and_on_a_local_cluster(tmp_path):
    from tsdtm_drake.outputs.reliability import StudyFiles
    from tsdtm_drake.reliability.study import SAMPLES_CSV, StudyPlan, run_study

    plan = StudyPlan({"units": 1}, 3, 4, plant="reduced")
    run_study(plan, StudyFiles(tmp_path / "serial"), workers=0)
    run_study(plan, StudyFiles(tmp_path / "cluster"), workers=1)
    a, b = ((tmp_path / d / SAMPLES_CSV).read_bytes() for d in ("serial", "cluster"))
    assert a == b
    from tsdtm_drake.reliability.study import read_rows

    assert [r["outcome"] for r in read_rows(a.decode())] == ["locked"] * 3
    assert b"reduced" not in a.split(b"\n", 1)[0]  # the plant is the study's, not a column


def _clearance_sample(mech, scale: float = 1.0):
    """Sample 0 of seed 3 as the study draws it (its per-lug pin offsets on), the offsets scaled by `scale`."""
    from tsdtm_drake.reliability.geometry import lug_count

    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    s = draw_sample(3, 0, n_h, mech.n_units, n_lugs=lug_count(mech.spec))
    return replace(s, inputs={k: (scale * v if k.startswith("pin_offset_") else v) for k, v in s.inputs.items()})


def test_the_first_order_closure_is_the_solved_least_squares_one_to_second_order(one_unit):
    """UnitLinkage.first_order (one Gauss-Newton step from the nominal pose: the implicit-function theorem's dz/de e)
    against the solved least-squares closure of the same perturbed unit: folds and cable length differ by O(e^2), so
    doubling the offsets quadruples the difference (measured 4.0 at every point; 10 %: the third-order term, e / L ~
    1e-5 relative, and the solve's tolerance, ~1e-11 m, are far below), while the first-order change itself doubles.
    At a largest fold of 2.2 deg (the tables' clearance_fold_min_deg is 2) the difference is below 2 % of the change
    (measured 0.9 %); towards the dead centre it grows like 1 / fold (2.7 % at 1.25 deg)."""
    from tsdtm_drake.deployment.loop import unit_cable_length
    from tsdtm_drake.deployment.path import fold_and_rate, path_hinges
    from tsdtm_drake.reliability.geometry import sample_mechanism

    nu, hs = one_unit.unit, path_hinges(one_unit)

    def state(mech, cfg):
        return np.r_[fold_and_rate(mech, cfg, mech.unit.tangent(cfg), path_hinges(mech))[0], unit_cable_length(mech, cfg)]

    errs, changes = {}, {}
    for scale in (1.0, 2.0):
        pm = sample_mechanism(one_unit, _clearance_sample(one_unit, scale))
        for d in (0.6, 3e-3, 3e-4):  # half stroke; largest folds 6.9 and 2.2 deg
            th = nu.deployed_theta - d
            nominal = np.r_[fold_and_rate(one_unit, nu.solve(th), nu.tangent(nu.solve(th)), hs)[0], unit_cable_length(one_unit, nu.solve(th))]
            solved, first = state(pm, pm.unit.solve(th)), state(pm, pm.unit.first_order(th))
            errs[scale, d], changes[scale, d] = np.abs(first - solved), np.abs(solved - nominal)
    for d in (0.6, 3e-3, 3e-4):
        k = int(np.argmax(changes[1.0, d]))  # the largest change: clear of round-off
        assert changes[1.0, d][k] > 1e-6
        assert errs[1.0, d][k] < 0.02 * changes[1.0, d][k], (d, errs[1.0, d], changes[1.0, d])
        assert errs[2.0, d][k] / errs[1.0, d][k] == pytest.approx(4.0, rel=0.1), d
        assert changes[2.0, d][k] / changes[1.0, d][k] == pytest.approx(2.0, rel=0.05), d


def test_a_samples_reduced_tables_are_its_perturbed_geometrys(one_unit):
    """The reduced plant's tables for a sample with pin offsets (sample_tables) against the solved least-squares
    closure of its perturbed unit at the same largest fold: the cable length and each hinge's fold agree within 2 % of
    their change, the first order's error (the previous test: below 2 % at folds of 2 deg and more) plus the fit of the
    tables between their nodes (the change grows like 1 / fold towards the dead centre; at 20 deg and more their
    degree-48 series follow it). The nominal tables (what the reduced plant ran on before: the offsets ignored) miss
    the whole change. Without offsets the design's tables are returned as they are (bit-identical runs)."""
    from tsdtm_drake.config import load_reliability
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.loop import unit_cable_length
    from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, solve_fold
    from tsdtm_drake.reliability.reduced import _design_tables, sample_tables

    d = load_reliability()
    opts = d["plants"]["reduced"]
    model, extras, _ = _design_tables(one_unit.spec, float(opts["path_end_fold_deg"]))
    base = DeploymentConfig.load()
    s = _clearance_sample(one_unit)
    pm, pmodel, pextras = sample_tables(one_unit, s, model, extras, base, d, float(opts["clearance_fold_min_deg"]))
    assert pm is not one_unit and pmodel is not model
    H = pextras.n_hinge_types
    for fold_deg in (120.0, 40.0, 20.0):  # above clearance_fold_min_deg (10): the fit follows the change
        f = math.radians(fold_deg)
        cfg, rates = solve_fold(pm, f)  # the solved least-squares closure
        folds = fold_and_rate(pm, cfg, rates, path_hinges(pm))[0]
        solved = np.r_[folds, unit_cable_length(pm, cfg)]
        table = np.r_[pextras.values(pmodel.fold_stowed - f)[:H], float(pmodel.ell(pmodel.fold_stowed - f))]
        nominal = np.r_[extras.values(model.fold_stowed - f)[:H], float(model.ell(model.fold_stowed - f))]
        change = np.abs(solved - nominal)
        assert change.max() > 1e-6, fold_deg  # the offsets' first-order effect (1e-5 m of cable, 1e-4 rad of fold)
        assert np.all(np.abs(table - solved) <= 0.02 * change.max() + 1e-12), (fold_deg, table - solved, change)
    zero = replace(s, inputs={k: (0.0 if k.startswith("pin_offset_") else v) for k, v in s.inputs.items()})
    assert sample_tables(one_unit, zero, model, extras, base, d, 2.0) == (one_unit, model, extras)


@pytest.mark.slow
def test_a_clearance_samples_lock_up_is_the_full_plants_on_the_reduced_plant(one_unit):
    """Sample 0 of seed 3 with its pin offsets (the full plant ~15 CPU s): both plants lock, within 2 steps of each other
    (each engages a latch at the first step its fold is inside its window and snaps over the next: the zero-scatter
    test's 2 h), and both reel to the design's speed profile, so the offsets' geometry alone moves the full plant's
    lock-up by less than those 2 steps (with the profile planned on the perturbed geometry it moved 61.94 -> 62.62 s:
    the rigid closure's fold rate at the dead centre is not smooth in the offsets)."""
    from tsdtm_drake.reliability.runner import simulate_sample

    s = _clearance_sample(one_unit)
    zero_s = replace(s, inputs={k: (0.0 if k.startswith("pin_offset_") else v) for k, v in s.inputs.items()})
    full, _ = simulate_sample(one_unit, s)
    full_zero, _ = simulate_sample(one_unit, zero_s)
    red, _ = _run(one_unit, s)
    h = 0.01
    assert full["outcome"] == red["outcome"] == full_zero["outcome"] == "locked"
    assert abs(red["time_s"] - full["time_s"]) <= 2 * h + 1e-9, (red["time_s"], full["time_s"])
    assert abs(full["time_s"] - full_zero["time_s"]) <= 2 * h + 1e-9, (full["time_s"], full_zero["time_s"])  # the design's profile
