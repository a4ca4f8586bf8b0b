"""The deployment reliability study (issue 21) on one unit: statistics, sampling, outcomes, friction, Dask and resume."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import Fault, draw_sample
from tsdtm_drake.reliability.stats import clopper_pearson
from tsdtm_drake.reliability.study import SAMPLES_CSV, StudyPlan, read_rows, run_study

ROOT = Path(__file__).resolve().parent.parent
ONE_UNIT = {"units": 1}


def _files(folder):
    from tsdtm_drake.outputs.reliability import StudyFiles

    return StudyFiles(folder)


@pytest.fixture(scope="module")
def one_unit() -> Mechanism:
    return Mechanism(RingSpec(units=1))


# ---- statistics and sampling (no simulation) ------------------------------------------------------------------------
@pytest.mark.parametrize("k,n", [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (197, 200), (1, 1000), (500, 1000)])
def test_clopper_pearson_matches_scipy_binomtest(k, n):
    from scipy.stats import binomtest

    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    lo, hi = clopper_pearson(k, n)
    # both are beta quantiles; scipy's own may come from a root find on the binomial tails (xtol ~1e-12)
    assert lo == pytest.approx(ref.low, abs=1e-10) and hi == pytest.approx(ref.high, abs=1e-10)


def test_a_sample_depends_on_the_seed_and_its_index_only_and_a_fault_leaves_its_scatter():
    a = draw_sample(7, 5, 2, 1)
    assert a == draw_sample(7, 5, 2, 1)
    assert a.inputs != draw_sample(7, 6, 2, 1).inputs and a.inputs != draw_sample(8, 5, 2, 1).inputs
    faulty = draw_sample(7, 5, 2, 1, faults=(Fault.parse("spring-broken"),))
    assert faulty.inputs == a.inputs and faulty.faults[0][0] == "spring-broken"
    nominal = draw_sample(7, 5, 2, 1, scatter=False)
    assert nominal.inputs["spring_relaxation"] == 0.0 and nominal.inputs["motor_torque_factor"] == 1.0
    assert nominal.inputs["latch_window_rad[0]"] == pytest.approx(math.radians(0.05), rel=1e-15)


def test_the_cold_and_hot_cases_take_the_thermal_soaks():
    from tsdtm_drake.config import load_reliability, load_thermal
    from tsdtm_drake.reliability.inputs import case_factors

    th, c = load_thermal(), load_reliability()["cases"]
    for case, soak in (("cold", "soak-cold"), ("hot", "soak-hot")):
        f = case_factors(case)
        dT = th["cases"][soak]["T_C"] - th["assembly_C"]
        assert f["temperature_C"] == th["cases"][soak]["T_C"]
        assert f["spring"] == pytest.approx(1 + c["spring_torque_per_K"] * dT, rel=1e-15)
    cold, hot = case_factors("cold"), case_factors("hot")
    assert cold["spring"] > 1 > hot["spring"] and cold["coulomb"] > 1 > hot["coulomb"] and cold["viscous"] > 1
    assert case_factors("nominal")["spring"] == 1.0


def test_fault_names_and_arguments_are_checked():
    from tsdtm_drake.errors import InputError

    assert Fault.parse("motor-stall:0.6").arg == 0.6 and Fault.parse("pulley-snag:20@0.1").probability == 0.1
    for bad in ("latch-snaps", "motor-stall:1.5", "pulley-snag:0.5", "latch-fails:3", "spring-broken@2"):
        with pytest.raises(InputError):
            Fault.parse(bad)


# ---- the friction system's forces ------------------------------------------------------------------------------------
def test_a_broken_spring_error_cancels_the_hinge_bushing_exactly(one_unit):
    """The spring-torque error delta = -1 on every hinge, mapped to body torques, is minus the hinge bushings' generalized
    force at an arbitrary pose: the fold-torque convention is the bushing's (no friction at zero velocity)."""
    from pydrake.multibody.tree import MultibodyForces
    from pydrake.systems.framework import DiagramBuilder

    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.diagram import add_deployment
    from tsdtm_drake.deployment.friction import FrictionParams, add_friction

    cfg = DeploymentConfig.load()
    params = FrictionParams(np.full(2, 0.3), np.full(2, -1.0), np.zeros((1, 1)), 0.01, 0.01, cfg.springs.stiffness, cfg.springs.free_angle)
    builder = DiagramBuilder()
    parts = add_deployment(builder, one_unit, cfg, extra_forces=add_friction(params))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    plant = parts.plant
    pctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(pctx, parts.rp.q_from_geometry(0.37))
    fric = parts.system.GetSubsystemByName("friction")
    fctx = fric.GetMyContextFromRoot(root)
    applied = fric.GetOutputPort("spatial_forces").Eval(fctx)
    mine = MultibodyForces(plant)
    for F in applied:
        plant.get_body(F.body_index).AddInForce(pctx, F.p_BoBq_B, F.F_Bq_W, plant.world_frame(), mine)
    bushings = MultibodyForces(plant)
    plant.CalcForceElementsContribution(pctx, bushings)
    g_mine, g_bush = plant.CalcGeneralizedForces(pctx, mine), plant.CalcGeneralizedForces(pctx, bushings)
    assert np.linalg.norm(g_bush) > 1.0
    # the fold from the poses and the bushing's yaw agree to the closure's ~1e-11 m over ~0.3 m links
    assert np.linalg.norm(g_mine + g_bush) < 1e-8 * np.linalg.norm(g_bush)


def test_the_friction_forces_are_the_coulomb_and_capstan_forces_to_the_bit(one_unit):
    """DeploymentFriction's forces (made once, set per step, scalar cross products: deployment/friction.py) equal the
    same forces computed the plain way (np.cross, np.linalg.norm, a new record per force) bit for bit, at a random
    state (stowed, the cable at its pretension, random velocities) with Coulomb friction, spring errors, pulley friction and
    the routing's capstan (deployment/routing.py): the study's samples stay the same."""
    from pydrake.multibody.math import SpatialForce

    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.reliability.plant import build_sample

    cfg = DeploymentConfig.load()
    rng = np.random.default_rng(5)
    s = draw_sample(3, 0, 2, 1)
    dep = build_sample(one_unit, s, base=cfg)
    root = dep.diagram.CreateDefaultContext()
    dep.parts.set_stowed(root)
    plant = dep.parts.plant
    pctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetVelocities(pctx, rng.normal(scale=0.05, size=plant.num_velocities()))
    fric = dep.parts.system.GetSubsystemByName("friction")
    fctx = fric.GetMyContextFromRoot(root)
    poses, vels = fric.GetInputPort("body_poses").Eval(fctx), fric.GetInputPort("body_spatial_velocities").Eval(fctx)
    tensions = fric.GetInputPort("tension").Eval(fctx)
    assert np.all(tensions > 0) and np.any(fric.params.pulley_mu > 0)
    got = fric.GetOutputPort("spatial_forces").Eval(fctx)
    # the plain way
    p = fric.params
    rate = np.array([float(a @ (vels[i].rotational() - vels[j].rotational())) for a, i, j in zip(fric.axis, fric.ia, fric.ib, strict=True)])
    tau = -p.coulomb * np.tanh(rate / p.omega_reg) + p.spring_delta * p.spring_stiffness * (p.free_angle - fric.gauge(poses))
    want = []
    for t, a, ia, ib in zip(tau, fric.axis, fric.ia, fric.ib, strict=True):
        want += [(int(ia), np.zeros(3), SpatialForce(t * a, np.zeros(3))), (int(ib), np.zeros(3), SpatialForce(-t * a, np.zeros(3)))]
    assert p.routing and np.all(p.guide_mu > 0)  # the routing's capstan is on
    for k, route in enumerate(fric.routes):
        pts = [poses[b].translation() + poses[b].rotation().multiply(np.asarray(q)) for b, q in route.points]
        pv = [vels[b].translational() + np.cross(vels[b].rotational(), poses[b].rotation().multiply(np.asarray(q))) for b, q in route.points]
        units = [(pts[i + 1] - pts[i]) / np.linalg.norm(pts[i + 1] - pts[i]) for i in range(len(pts) - 1)]
        rates = [float(u @ (pv[i + 1] - pv[i])) for i, u in enumerate(units)]
        T = float(tensions[k])
        r = p.routing[k]  # the routing: its post guides' turns, then the exit guide's from the last run
        exit_turn = math.acos(max(-1.0, min(1.0, float(units[-1] @ np.asarray(r.exit_direction)))))
        mu_theta = sum(p.guide_mu[g] * t for g, t in zip(r.guides[1:], r.turns[1:], strict=True)) + p.guide_mu[r.guides[0]] * exit_turn
        T = T * math.exp(-mu_theta * math.tanh(-sum(rates) / p.slip_reg))
        (ba, qa), (bb, qb) = route.points[-2], route.points[-1]
        d = poses[bb].multiply(np.asarray(qb)) - poses[ba].multiply(np.asarray(qa))
        u, dT = d / np.linalg.norm(d), T - float(tensions[k])
        want += [(ba, np.asarray(qa), SpatialForce(np.zeros(3), dT * u)), (bb, np.asarray(qb), SpatialForce(np.zeros(3), -dT * u))]
        for j in range(len(units) - 1, 0, -1):
            wrap = math.acos(max(-1.0, min(1.0, float(units[j - 1] @ units[j]))))
            T = T * math.exp(-p.pulley_mu[k, j - 1] * wrap * math.tanh(-sum(rates[:j]) / p.slip_reg))
            dT = T - float(tensions[k])
            (ba, qa), (bb, qb) = route.points[j - 1], route.points[j]
            d = poses[bb].multiply(np.asarray(qb)) - poses[ba].multiply(np.asarray(qa))
            u = d / np.linalg.norm(d)
            want += [(ba, np.asarray(qa), SpatialForce(np.zeros(3), dT * u)), (bb, np.asarray(qb), SpatialForce(np.zeros(3), -dT * u))]
    assert len(got) == len(want)
    for F, (body, point, force) in zip(got, want, strict=True):
        assert int(F.body_index) == body
        assert np.array_equal(F.p_BoBq_B, point)
        assert np.array_equal(F.F_Bq_W.get_coeffs(), force.get_coeffs())


def test_the_plant_of_a_sample_is_data_and_an_unknown_plant_is_refused(one_unit):
    """data/reliability.json `plants`: 'full' is the deployment's plant (weld, explicit cable, no window: what every
    earlier study ran on), 'windowed' the compliant latch and implicit cable on a coarse step with the lock-up window;
    any other name is an InputError naming --plant."""
    from tsdtm_drake.config import load_reliability
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.reliability.plant import build_sample, plant_options

    cfg, data = DeploymentConfig.load(), load_reliability()
    s = draw_sample(1, 0, 2, 1)
    full = build_sample(one_unit, s, plant="full")
    assert full.fine is None and full.config.latch.model == cfg.latch.model and full.config.cable.force_model == cfg.cable.force_model
    assert full.parts.plant.time_step() == cfg.time_step
    opts = plant_options("windowed")
    win = build_sample(one_unit, s, plant="windowed")
    assert win.config.latch.model == opts["latch_model"] and win.config.cable.force_model == opts["cable_force"]
    assert win.parts.plant.time_step() == opts["time_step_s"]
    assert win.fine is not None and win.fine.parts.plant.time_step() < opts["time_step_s"]
    assert plant_options() == plant_options(data["study"]["plant"])
    with pytest.raises(InputError, match="--plant"):
        plant_options("coarse")


def test_a_study_on_another_plant_is_not_resumed(tmp_path):
    """The plant is part of a study's identity; the full plant's identity is the one studies had before there was a
    choice, so their folders still resume."""
    from tsdtm_drake.errors import InputError

    plan = StudyPlan(ONE_UNIT, 1, 2)
    assert "plant" not in plan.identity() and replace(plan, plant="windowed").identity()["plant"] == "windowed"
    store = _files(tmp_path)
    store.start({"identity": plan.identity(), "plan": {}, "columns": [], "design": None}, "index\n")
    with pytest.raises(InputError, match="--resume"):
        run_study(replace(plan, plant="windowed"), store, workers=0, resume=True)


# ---- outcomes (one-unit runs: ~5 CPU s each) -------------------------------------------------------------------------
def test_zero_scatter_is_the_nominal_deployment(tmp_path):
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    ref = run_deployment(build_deployment(Mechanism(RingSpec(units=1))), progress=False, kinematics=False).summary["deploy_time_s"]
    summary = run_study(StudyPlan(ONE_UNIT, 2, 11, scatter=False), _files(tmp_path), workers=0)
    times = [float(r["time_s"]) for r in read_rows((tmp_path / SAMPLES_CSV).read_text())]
    assert summary["lockups"] == 2
    # the nominal inputs add the median Coulomb pin friction and pulley friction to the deploy plant: the lock-up comes at
    # the winch's profile, within a few steps (0.06 s of 61.9 s measured)
    assert abs(np.mean(times) - ref) < 0.005 * ref
    assert np.ptp(times) < 0.001 * np.mean(times)


def test_a_sample_that_raises_is_an_outcome(one_unit):
    from tsdtm_drake.reliability.runner import RESULT_COLUMNS, simulate_sample

    s = draw_sample(3, 0, 2, 1)
    broken = replace(s, inputs={k: v for k, v in s.inputs.items() if k != "cable_stiffness_factor"})
    row, _ = simulate_sample(one_unit, broken)
    assert row["outcome"] == "error" and "cable_stiffness_factor" in row["message"] and set(RESULT_COLUMNS) <= set(row)


def test_a_failed_latch_never_reports_lock_up(one_unit):
    from tsdtm_drake.reliability.runner import simulate_sample

    s = draw_sample(3, 0, 2, 1, faults=(Fault.parse("latch-fails"),))
    row, _ = simulate_sample(one_unit, s)
    target = s.fault("latch-fails")[1]
    assert row["outcome"] not in ("locked", "error"), row
    assert not math.isfinite(row["time_s"])
    assert row["hinge"] == ("E", "F")[target] and row["unit"] == 0


def test_a_stalled_motor_is_a_stall_not_a_timeout(one_unit):
    from tsdtm_drake.deployment.diagram import unit_cable_length
    from tsdtm_drake.reliability.plant import build_sample
    from tsdtm_drake.reliability.runner import simulate_sample

    s = draw_sample(3, 0, 2, 1, scatter=False, faults=(Fault.parse("motor-stall:0.5"),))
    row, series = simulate_sample(one_unit, s, series=True)
    dep = build_sample(one_unit, s)
    seq = dep.config.sequence
    assert row["outcome"] == "stalled", row
    assert "of" in row["message"] and row["phase"] == "deploy"
    bound = seq.max_time_factor * dep.plan.profile_stroke_time + seq.max_time_margin
    assert row["end_time_s"] < 0.5 * bound  # ended by the detection, long before the time bound
    # stalled where the motor's capability holds the springs: half of the stroke, to the tension's dynamic part
    l0, l1 = (unit_cable_length(one_unit, one_unit.unit.config(x)) for x in (0.0, 1.0))
    reeled = (l0 - series["cable_length_m"][-1]) / (l0 - l1)
    assert abs(reeled - 0.5) < 0.05, reeled


def test_the_stall_rule_tells_a_creep_below_the_slip_regularisation_from_progress():
    """At the torque limit through the window, a cable shortening slower than the slip regularisation v_r (where the
    guides' regularised capstan carries under tanh(1) of its Coulomb friction) is a stall, one faster is progress; off
    the limit at one check of the window, neither is; with v_r -> 0 the rule is the data's 1 mm in 10 s."""
    from tsdtm_drake.config import load_reliability
    from tsdtm_drake.reliability.stall import StallRule

    det = load_reliability()["outcomes"]
    period, window, limit, v_r = float(det["check_period_s"]), float(det["stall_window_s"]), 8.0, 0.01
    checks = round(window / period) + 1  # the first check at which the window is full

    def verdicts(speed: float, slip_reg: float, dip: int | None = None) -> list[bool]:
        rule = StallRule(det, limit, slip_reg)
        return [rule.update(k * period, 8.0 - speed * k * period, 0.5 * limit if k == dip else limit) for k in range(checks + 5)]

    for speed, stalled in ((0.9 * v_r, True), (1.1 * v_r, False)):
        out = verdicts(speed, v_r)
        assert not any(out[:checks - 1]) and all(x == stalled for x in out[checks - 1:]), (speed, out)
    assert not any(verdicts(0.5 * v_r, v_r, dip=checks // 2)[:checks + checks // 2 - 1])  # the dip stays in the window
    progress = float(det["stall_progress_m"]) / window  # the data's bound on its own
    assert verdicts(0.9 * progress, 0.0)[-1] and not verdicts(1.1 * progress, 0.0)[-1]


def test_friction_regularisation_is_converged(one_unit):
    """Halving both regularisations (hinge fold rate, pulley slip) of a sample with 4x the median friction moves its lock-up
    by less than one plant step and its peak tension by less than 1 %."""
    from tsdtm_drake.reliability.runner import simulate_sample

    s = draw_sample(5, 0, 2, 1)
    s = replace(s, inputs={**s.inputs, "pin_coulomb_Nm[0]": 0.3, "pin_coulomb_Nm[1]": 0.3, "pulley_mu[0]": 0.12})
    a, _ = simulate_sample(one_unit, s)
    b, _ = simulate_sample(one_unit, s, regularisation=0.5)
    assert a["outcome"] == b["outcome"] == "locked"
    assert abs(a["time_s"] - b["time_s"]) <= 0.01 + 1e-9
    assert abs(a["peak_tension_N"] - b["peak_tension_N"]) < 0.01 * a["peak_tension_N"]


# ---- the study: serial, distributed, resume ------------------------------------------------------------------------
PLAN = StudyPlan(ONE_UNIT, 2, 4)


@pytest.fixture(scope="module")
def serial_csv(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("serial")
    run_study(PLAN, _files(out), workers=0)
    return (out / SAMPLES_CSV).read_bytes()


class _InterruptAfter:
    """A store that raises KeyboardInterrupt (a Ctrl-C) once `n` rows are on disk."""

    def __init__(self, inner, n: int):
        self.inner, self.n, self.rows = inner, n, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def append(self, text: str) -> None:
        self.inner.append(text)
        self.rows += text.count("\n")
        if self.rows >= self.n:
            raise KeyboardInterrupt


def test_resume_after_an_interrupt_gives_the_uninterrupted_file(serial_csv, tmp_path):
    with pytest.raises(KeyboardInterrupt):
        run_study(PLAN, _InterruptAfter(_files(tmp_path), 1), workers=0)
    assert len(read_rows((tmp_path / SAMPLES_CSV).read_text())) == 1
    summary = run_study(PLAN, _files(tmp_path), workers=0, resume=True)
    assert summary["samples_run_now"] == 1
    assert (tmp_path / SAMPLES_CSV).read_bytes() == serial_csv


def test_serial_and_distributed_write_the_same_samples_csv(serial_csv, tmp_path):
    """A real `dask scheduler` and `dask worker` (two processes, one thread each) on localhost."""
    from dask.distributed import Client

    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(sched_file),
                                       "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], env=env, cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(scheduler_file=str(sched_file), timeout=120) as client:
            client.wait_for_workers(2, timeout=120)
            address = client.scheduler.address
        out = tmp_path / "distributed"
        summary = run_study(PLAN, _files(out), scheduler=address)
        assert summary["scheduler"] == address
        assert (out / SAMPLES_CSV).read_bytes() == serial_csv
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=60)


@pytest.mark.slow
def test_local_cluster_writes_the_same_samples_csv(serial_csv, tmp_path):
    run_study(PLAN, _files(tmp_path), workers=2)
    assert (tmp_path / SAMPLES_CSV).read_bytes() == serial_csv


def test_the_cli_study_and_the_replay_of_a_sample_agree(tmp_path, capsys):
    """`tsdtm reliability` writes its files and a strict summary; `tsdtm deploy --replay-sample DIR:0` re-runs sample 0 to
    the same row, byte for byte."""
    import json

    from cli_helpers import run, strict_loads

    study = tmp_path / "study"
    assert run(["reliability", "--units", "1", "--samples", "1", "--seed", "9", "--workers", "0", "--no-figures", "--json",
                "-o", str(study)]) == 0
    summary = strict_loads(capsys.readouterr().out)
    assert summary["samples"] == 1 and set(summary["outcomes"]) <= {"locked", "stalled", "timed-out", "closure-failure", "error"}
    assert summary == json.loads((study / "summary.json").read_text())
    assert run(["deploy", "--replay-sample", f"{study}:0", "--no-recording", "-o", str(tmp_path / "replay")]) == 0
    capsys.readouterr()
    replay = json.loads((tmp_path / "replay" / "sample.json").read_text())
    assert replay["matches_samples_csv"] is True
    assert replay["row"] == read_rows((study / SAMPLES_CSV).read_text())[0]


def test_a_samples_peak_latch_load_is_the_deployments_engaged_latch_load():
    """A sample's peaks are deployment/metrics.py's: the latch load counts a latch only while engaged, from its latch
    time to the release (the pawl force logged after the release is what the pawl would carry, not a load; the old
    runner counted it, 100 N here), and a latch that never engaged counts for nothing."""
    from types import SimpleNamespace

    from tsdtm_drake.reliability.runner import _peaks

    t = np.arange(6.0)
    latch = np.array([[9.0, 9.0, 5.0, 7.0, 100.0, 100.0], [50.0, 50.0, 50.0, 50.0, 50.0, 50.0]])  # a row per latch
    joints = np.zeros((6, 6))
    joints[:, 2] = [3.0, 0.0, 4.0, 0.0, 0.0, 0.0]
    joints[:, 3] = [4.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # joint 0's (3, 4, 0) N at t = 0: |F| = 5 N
    logs = {"latch_force": (t, latch), "joint_force": (t, joints)}
    sim = SimpleNamespace(dep=SimpleNamespace(loggers=logs), log=lambda name: logs[name],
                          final=SimpleNamespace(latch_times=[1.0, math.nan], events=[("lockup", 1.0), ("release", 3.0)]))
    out = _peaks(sim)
    assert out["peak_latch_load_N"] == 7.0  # latch 0 over t in (1, 3]; latch 1 never engaged
    assert out["peak_joint_force_N"] == 5.0


def test_the_sampled_latch_window_is_the_one_the_plants_latch_model_reads(one_unit):
    """The full plant's weld engages within the sampled window (latch_window_deg scatters the weld's engage_angle); the
    windowed plant's compliant pawl engages at its stop (compliant_engage_angle, 0), scattered relative to that: the old
    build passed the weld's ~0.05 deg to the compliant pawl too, which then engaged short of straight."""
    from tsdtm_drake.reliability.plant import build_sample

    s = draw_sample(1, 0, 2, 1)
    full, win = build_sample(one_unit, s, plant="full"), build_sample(one_unit, s, plant="windowed")
    assert win.config.latch.model == "compliant"  # data/reliability.json plants.windowed
    if full.config.latch.model == "weld":  # deployment.json's latch
        assert np.array_equal(full.supervisor._windows, s.values("latch_window_rad"))
    assert np.array_equal(win.supervisor._windows, [win.config.latch.engage_window] * 2) and win.config.latch.engage_window == 0.0


def test_the_windowed_plant_carries_the_cable_tension_into_the_lock_up_window(one_unit):
    """The windowed plant's implicit cable at its 40 ms coarse step takes its tension from the response table, which
    leaves out the friction system's forces, so its stretch is not the cable's (sample 0: -4.1 mm at 23 N, where the
    cable's own is +2.4 mm). The handover into the fine step carries the tension (rope.take_up), so while deploying the
    cable keeps pulling against the springs through the window's opening: it stays taut from the end of the soft start
    to lock-up, the first fine step's tension is the last coarse step's (the first fine step moves it by k h de' at
    most: 9.7e3 N/m x 1.1 ms x ~0.1 m/s ~ 1 N; measured 0.02 N), and the window opens once. Before the take-up the
    tension fell to 0 N at the opening (61.52 s) and snapped back to 61 N, and the window opened twice."""
    from tsdtm_drake.deployment.run import simulate
    from tsdtm_drake.reliability.plant import build_sample

    n_h = len(one_unit.unit.topo["chord_hinges"]["nodes"])
    dep = build_sample(one_unit, draw_sample(1, 0, n_h, 1, scatter=True), plant="windowed")
    sim = simulate(dep, progress=False)
    lockup = dict(sim.final.events)["lockup"]
    t, T = sim.log("tension")
    fine = dep.fine.loggers["tension"].FindLog(sim.roots[1]).sample_times()
    opens = [fine[0], *fine[1:][np.diff(fine) > 1.5 * dep.fine.parts.plant.time_step()]]
    assert len(opens) == 1 and opens[0] < lockup
    deploying = (t > dep.plan.start_ramp) & (t < lockup)
    assert np.min(T[:, deploying]) > 0  # measured 8.9 N, near stowed
    k = int(np.searchsorted(t, opens[0]))
    assert abs(T[0, k + 1] - T[0, k - 1]) < 1.0
