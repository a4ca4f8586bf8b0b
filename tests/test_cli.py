"""The CLI: JSON contract, one-line errors with non-zero exit, atomic output."""

import json
import subprocess
import sys

import pytest

from tsdtm_drake.cli import main

GEOMETRY_KEYS = {"link_lengths_m", "stretched_length_m", "deployed_height_m", "stowed_height_m", "deployed_diameter_m",
                 "stowed_diameter_m", "deployed_volume_m3", "stowed_volume_m3", "storage_ratio_diameter",
                 "storage_ratio_height", "storage_ratio_volume", "deployed_angle_deg", "stowed_angle_deg"}


def test_geometry_json(capsys):
    assert main(["geometry", "--aperture", "25", "--units", "12", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert GEOMETRY_KEYS <= set(d)
    assert set(d["link_lengths_m"]) == {f"L{i}" for i in range(1, 15)}
    assert d["deployed_angle_deg"] == pytest.approx(50.0) and d["stowed_angle_deg"] == pytest.approx(12.54)
    assert d["storage_ratio_volume"] == pytest.approx(d["deployed_volume_m3"] / d["stowed_volume_m3"])


def test_mobility_json(capsys):
    assert main(["mobility", "--aperture", "25", "--units", "1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {"bodies", "joints", "closures", "grubler", "numerical"} <= set(d)
    assert d["numerical"] == 1


def run(argv: list[str]) -> int:
    """Exit code of the CLI, whether it returns or exits (argparse type errors exit)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


@pytest.mark.parametrize("args,param", [
    (["--aperture", "0"], "--aperture"), (["--aperture", "-3"], "--aperture"), (["--aperture", "nan"], "--aperture"),
    (["--aperture", "inf"], "--aperture"), (["--units", "2"], "--units"), (["--units", "0"], "--units"),
    (["--stowed-angle", "50"], "--stowed-angle"), (["--variant", "nope"], "--variant"),
    (["--material", "unobtainium"], "--material"), (["--deployed-angle", "90"], "--deployed-angle"),
])
def test_bad_input_one_line_nonzero(args, param, capsys):
    assert run(["geometry", *args]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and param in err and "Traceback" not in err


def test_failed_run_keeps_existing_output(tmp_path, capsys):
    target = tmp_path / "ring.sdf"
    target.write_text("precious")
    assert run(["sdf", "--variant", "nope", "-o", str(target)]) == 2
    assert target.read_text() == "precious"


def test_unwritable_output_path(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert run(["sdf", "--units", "3", "-o", str(blocker / "x.sdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--output" in err and len(err.splitlines()) == 1


def test_entry_point_help_on_every_subcommand():
    for sub in ("geometry", "sdf", "mobility", "animate", "deploy", "modal", "report"):
        r = subprocess.run([sys.executable, "-m", "tsdtm_drake.cli", sub, "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and "usage" in r.stdout


def _parsed(path):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(path))
    plant.Finalize()
    return plant


def test_sdf_writes_parseable_model(tmp_path):
    out = tmp_path / "u.sdf"
    assert main(["sdf", "--units", "1", "--closure", "bushing", "-o", str(out)]) == 0
    assert _parsed(out).num_positions() == 17


def test_sdf_structural_model_is_a_free_body_tree(tmp_path):
    """--segments writes the structural model: no joints but one weld, every body floating, continuous-time."""
    out = tmp_path / "s.sdf"
    assert main(["sdf", "--units", "1", "--segments", "2", "-o", str(out)]) == 0
    plant = _parsed(out)
    n_free = plant.num_bodies() - 2  # world and the welded base post
    assert plant.num_velocities() == 6 * n_free and plant.num_positions() == 7 * n_free
    assert main(["sdf", "--units", "1", "--segments", "0", "-o", str(out)]) == 2


@pytest.mark.parametrize("args,param", [(["--speed", "0"], "--speed"), (["--speed", "-0.1"], "--speed"),
                                        (["--variant", "without-links"], "--variant")])
def test_deploy_bad_input(args, param, tmp_path, capsys):
    assert run(["deploy", "--units", "1", *args, "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and param in err


def test_animate_checks_the_output_path_first(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert run(["animate", "--units", "3", "-o", str(blocker / "a.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--output" in err and len(err.splitlines()) == 1
