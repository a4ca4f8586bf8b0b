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
    creeping by more than the 1 mm in 120 s (the study's own 10 s window still ends such a sample stalled)."""
    import copy

    from tsdtm_drake.config import load_reliability

    mech = one_unit if units == 1 else ring
    s = draw_sample(3, 0, 2 * units, units, faults=(Fault.parse("motor-stall:0.5"),))
    s = replace(s, inputs={k: (0.0 if k.startswith("guide_mu[") else v) for k, v in s.inputs.items()})
    data = copy.deepcopy(load_reliability())
    data["outcomes"]["stall_window_s"] = 120.0  # the data's 10 s ends the run in the ring's first swing back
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
