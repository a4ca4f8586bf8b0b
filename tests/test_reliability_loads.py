"""The reduced plant's load model (reliability/loads.py): each locked reduced sample's peak latch load, joint reaction and
tension against the multibody plant on one-unit samples outside the validation set, within the validated error bounds of
data/reliability.json plants.reduced.load_model (docs/reliability.md, 'Loads on the reduced plant'); and the replay of a
reduced-plant study on its own plant."""

from __future__ import annotations

import json
import math

import pytest

from tsdtm_drake.config import load_reliability
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import draw_sample


@pytest.fixture(scope="module")
def one_unit() -> Mechanism:
    return Mechanism(RingSpec(units=1))


LOCKUP_REL = 0.03  # tests/test_latch.py's lock-up convergence bound


def _bounds() -> dict:
    return {k: float(v) for k, v in load_reliability()["plants"]["reduced"]["load_model"]["error_bound"].items() if not k.startswith("_")}


def test_the_latch_load_is_the_held_spring_torque_plus_the_pay_out_overshoot(one_unit):
    """Physics of the model, independent of any validation: the largest spring torque at lock over the pawl radius bounds
    the latch load from below, and the pay-out overshoot (measured by the plant on the nominal unit) is a small positive
    fraction of it; zero imbalance leaves the nominal joint reaction and no lock-up tension rise."""
    from tsdtm_drake.reliability.loads import hinge_torques, load_gains, sample_loads

    g = load_gains(one_unit.spec)
    assert 0.0 < g.latch_overshoot_N < 0.05 * g.torque_at_lock_N_m / g.pawl_radius_m
    s = draw_sample(5, 0, 2, 1)
    tau = hinge_torques(one_unit, s)
    loads = sample_loads(one_unit, s, 25.0, g)
    assert loads["peak_latch_load_N"] > tau.max() / g.pawl_radius_m
    nominal = draw_sample(5, 0, 2, 1, scatter=False)
    flat = sample_loads(one_unit, nominal, 25.0, g)
    assert flat["peak_joint_force_N"] == pytest.approx(g.joint_base_N, rel=1e-12)
    assert flat["peak_tension_N"] == pytest.approx(25.0 + g.tension_base_N, rel=1e-12)


@pytest.mark.slow
def test_the_calibration_probes_loads_are_converged_in_the_step(one_unit):
    """The calibration's probe with spring imbalance (one hinge's spring one sd strong) on the calibration plant (the
    compliant-latch lock-up plant with the pins at their pin-lug stiffness, loads.calibration_config): its peak tension,
    latch load and joint reaction at the design's step within LOCKUP_REL of the run at a quarter of its coarse step and of
    the run with a quarter of the window's fine step (omega h / 4). LOCKUP_REL is test_latch's lock-up convergence bound
    (3 %: the window's first-order step at omega h 0.2 has a numerical damping ratio ~0.1; the nominal unit's loads move
    0.04-2.5 % under these refinements). On SAP's ball closures (calibration_plant closure_model 'ball') it fails: probe 1's
    joint reaction reads 312, 614 and 360 N at the design's step, omega h / 4 and a quarter of the coarse step, the chords'
    toggle force held by the balls' regularisation (docs/reliability.md, 'What carries the probe's peak')."""
    from dataclasses import replace

    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.reliability.loads import calibration_runs, load_gains

    g = load_gains(one_unit.spec)
    ref = g.runs["probe 1"]
    base = DeploymentConfig.load()
    fine = replace(base, window=replace(base.window, omega_h=base.window.omega_h / 4))
    for h, b in ((g.compliant_step_s / 4, base), (g.compliant_step_s, fine)):
        run = calibration_runs(one_unit.spec, time_step=h, base=b, names=("probe 1",))[0]["probe 1"]
        for key in ("peak_tension_N", "peak_latch_load_N", "peak_joint_force_N"):
            assert run[key] == pytest.approx(ref[key], rel=LOCKUP_REL), (h, b.window.omega_h, key)


@pytest.mark.parametrize("probes", [[0.5, 2.0], [0.0, 1.0], [1.0, 1.0, 2.0]])
def test_the_probes_without_a_distinct_positive_one_sd_probe_are_refused(probes):
    """load_model.probes_sd is data: without the 1 sd probe (the joint reaction's gain), with k = 0 (the nominal run) or a
    repeated k, the calibration refuses it naming the key, before any run."""
    import copy

    from tsdtm_drake.errors import InputError
    from tsdtm_drake.reliability.loads import calibration_names

    d = copy.deepcopy(load_reliability())
    d["plants"]["reduced"]["load_model"]["probes_sd"] = probes
    with pytest.raises(InputError, match="load_model.probes_sd"):
        calibration_names(d)


def test_the_tension_rise_below_the_first_probe_is_the_plants(one_unit):
    """Two methods at an imbalance below every calibration probe (hinge 0's spring 1/16 sd strong, where the rise is
    steepest): the reduced sample's peak tension against the calibration plant's, within the validated tension bound.
    The model interpolates the rise between the probes (data/reliability.json load_model.probes_sd); a power law through 0,
    1 and 2 sd reads the rise 5.6x the plant's here (3.74 against 0.66 N above the nominal unit's), +11 %
    on the tension, outside the bound."""
    from tsdtm_drake.deployment.path import unit_hinges
    from tsdtm_drake.reliability.loads import calibration_plant, probe_sample
    from tsdtm_drake.reliability.runner import simulate_sample

    s = probe_sample(len(unit_hinges(one_unit)), 1.0 / 16.0)
    red, _ = simulate_sample(one_unit, s, plant="reduced")
    base, step = calibration_plant(one_unit)
    comp, _ = simulate_sample(one_unit, s, plant="windowed", time_step=step, base=base)
    assert red["outcome"] == comp["outcome"] == "locked"
    err = (red["peak_tension_N"] - comp["peak_tension_N"]) / comp["peak_tension_N"]
    print(f"1/16 sd probe: reduced {red['peak_tension_N']:.6g} N, calibration plant {comp['peak_tension_N']:.6g} N, {100 * err:+.2f} %")
    assert abs(err) <= _bounds()["peak_tension_N"]


@pytest.mark.parametrize("index", [0, 1])
def test_the_reduced_plants_loads_are_the_multibody_plants_within_the_validated_bounds(one_unit, index):
    """Seed 2 (the validation used seed 1): the reduced sample's tension, latch load and joint reaction against the
    calibration plant the model is calibrated on (the windowed plant at the design's step with the calibration plant's
    closures, loads.calibration_config), each within its bound. On the code before the load model the reduced plant's
    loads are NaN; on the model calibrated on the full plant's weld (G_J 82.4 N per N m) the joint reaction reads
    ~0.6x, on the balls' plant (G_J 226.5) ~1.6x the calibration plant's (G_J 147.5), outside its bound."""
    from tsdtm_drake.reliability.loads import calibration_plant
    from tsdtm_drake.reliability.runner import simulate_sample

    s = draw_sample(2, index, 2, 1)
    red, _ = simulate_sample(one_unit, s, plant="reduced")
    base, step = calibration_plant(one_unit)
    comp, _ = simulate_sample(one_unit, s, plant="windowed", time_step=step, base=base)
    assert red["outcome"] == comp["outcome"] == "locked"
    b = _bounds()
    for key in ("peak_tension_N", "peak_joint_force_N", "peak_latch_load_N"):
        err = (red[key] - comp[key]) / comp[key]
        print(f"seed 2 sample {index} {key}: reduced {red[key]:.6g}, calibration plant {comp[key]:.6g}, error {100 * err:+.2f} %")
        assert math.isfinite(err) and abs(err) <= b[key], (key, red[key], comp[key], b[key])


def test_a_reduced_study_replays_on_the_reduced_plant(tmp_path, capsys):
    """`tsdtm deploy --replay-sample` on a reduced-plant study re-runs the sample on that plant (its row to the byte,
    loads included) and says so; its recording is the ring posed along the path."""
    from cli_helpers import run

    study = tmp_path / "study"
    assert run(["reliability", "--units", "1", "--samples", "1", "--seed", "9", "--workers", "0", "--plant", "reduced", "--no-figures",
                "-o", str(study)]) == 0
    capsys.readouterr()
    assert run(["deploy", "--replay-sample", f"{study}:0", "--no-recording", "-o", str(tmp_path / "replay")]) == 0
    out = capsys.readouterr().out
    assert "reduced" in out and "the same row" in out
    replay = json.loads((tmp_path / "replay" / "sample.json").read_text())
    assert replay["plant"] == "reduced" and replay["matches_samples_csv"] is True
    assert float(replay["row"]["peak_latch_load_N"]) > 0 and float(replay["row"]["peak_joint_force_N"]) > 0


def test_the_path_recording_poses_the_ring_along_the_path(one_unit, tmp_path):
    """The recording of a reduced sample: one keyframe per frame, from the stowed fold to straight."""
    from tsdtm_drake.outputs.reliability import path_recording
    from tsdtm_drake.reliability.runner import simulate_sample

    row, hist = simulate_sample(one_unit, draw_sample(9, 0, 2, 1), plant="reduced", series=True)
    assert hist["fold_rad"][0] > 1.0 and abs(hist["fold_rad"][-1]) < 1e-9
    html = path_recording(one_unit, hist, "test", frames=5)
    assert html.lstrip().startswith("<") and "reduced plant" in html
