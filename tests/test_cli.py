"""The CLI: JSON contract, one-line errors with exit 2 that leave nothing behind, atomic result sets, Ctrl-C.

Everything runs in-process through cli.main(argv) except the Ctrl-C check, which needs a real signal."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run, strict_loads

from tsdtm_drake import __version__
from tsdtm_drake.cli import main
from tsdtm_drake.config import load_catalog
from tsdtm_drake.outputs.io import json_text, result_dir, write_json

GEOMETRY_KEYS = {"link_lengths_m", "stretched_length_m", "deployed_height_m", "stowed_height_m", "deployed_diameter_m",
                 "stowed_diameter_m", "deployed_volume_m3", "stowed_volume_m3", "storage_ratio_diameter",
                 "storage_ratio_height", "storage_ratio_volume", "deployed_angle_deg", "stowed_angle_deg"}





def test_geometry_json(capsys):
    assert main(["geometry", "--aperture", "25", "--units", "12", "--json"]) == 0
    out = capsys.readouterr()
    d = strict_loads(out.out)
    assert out.err == ""  # the default design draws no warning
    assert GEOMETRY_KEYS <= set(d)
    assert set(d["link_lengths_m"]) == {f"L{i}" for i in range(1, 15)}
    assert d["deployed_angle_deg"] == pytest.approx(50.0) and d["stowed_angle_deg"] == pytest.approx(12.54)


def test_mobility_json(capsys):
    assert main(["mobility", "--aperture", "25", "--units", "1", "--json"]) == 0
    d = strict_loads(capsys.readouterr().out)
    assert {"bodies", "joints", "closures", "grubler", "numerical"} <= set(d)
    assert d["numerical"] == 1


def test_modal_outputs_are_strict_json(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["modal", "--units", "1", "--segments", "1", "--modes", "3", "--no-recording", "--json", "-o", str(out)]) == 0
    printed = strict_loads(capsys.readouterr().out)
    stored = strict_loads((out / "modes.json").read_text())
    assert stored["files"] == printed["files"] and Path(stored["files"]["csv"]).is_file()
    assert sorted(p.name for p in out.iterdir()) == ["mode_shapes.png", "modes.csv", "modes.json", "modes.md"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # the temporary directory is gone


def test_json_writers_turn_non_finite_numbers_into_null(tmp_path):
    obj = {"cycle_time_s": math.nan, "x": [math.inf, 1.5, -math.inf], "np": np.float64("nan"), "arr": np.array([1.0, np.nan])}
    expect = {"cycle_time_s": None, "x": [None, 1.5, None], "np": None, "arr": [1.0, None]}
    assert strict_loads(json_text(obj)) == expect
    assert strict_loads(write_json(tmp_path / "s.json", obj).read_text()) == expect
    with pytest.raises(ValueError):
        strict_loads(json.dumps(obj["x"]))  # what json.dumps alone writes is not strict JSON: the check can fail


# Each case: exit 2, one stderr line blaming the parameter, and not a single new file or directory.
BAD = [
    (["geometry", "--aperture", "0"], "--aperture"), (["geometry", "--aperture", "-3"], "--aperture"),
    (["geometry", "--aperture", "nan"], "--aperture"), (["geometry", "--aperture", "inf"], "--aperture"),
    (["geometry", "--aperture", "1e300"], "--aperture"), (["geometry", "--aperture", "1e-300"], "--aperture"),
    (["geometry", "--aperture", "0.05"], "--aperture"), (["geometry", "--units", "1000"], "--aperture"),
    (["geometry", "--units", "2"], "--units"), (["geometry", "--units", "0"], "--units"), (["geometry", "--units", "x"], "--units"),
    (["geometry", "--stowed-angle", "50"], "--stowed-angle"), (["geometry", "--deployed-angle", "0"], "--deployed-angle"),
    (["geometry", "--deployed-angle", "90"], "--deployed-angle"), (["geometry", "--variant", "nope"], "--variant"),
    (["geometry", "--material", "unobtainium"], "--material"), (["geometry", "--section", "nope"], "--section"),
    (["geometry", "--collars", "glued"], "--collars"), (["geometry", "--bogus"], None),
    (["mobility", "--units", "1", "--at", "1.5"], "--at"),
    (["sdf", "--units", "1", "-o", ""], "--output"), (["sdf", "--units", "1"], "--output"),
    (["sdf", "--units", "1", "--segments", "0", "-o", "d/x.sdf"], "--segments"),
    (["animate", "--aperture", "-5", "-o", "d/x.html"], "--aperture"), (["animate", "--units", "1", "-o", ""], "--output"),
    (["modal", "--units", "1", "--segments", "0", "-o", "d"], "--segments"), (["modal", "--units", "1", "--modes", "0", "-o", "d"], "--modes"),
    (["modal", "--units", "1", "--hinge-stiffness", "-1", "-o", "d"], "--hinge-stiffness"),
    (["deploy", "--units", "1", "-o", ""], "--output"), (["deploy", "--units", "1", "--speed", "0", "-o", "d"], "--speed"),
    (["deploy", "--units", "1", "--speed", "-0.1", "-o", "d"], "--speed"),
    (["deploy", "--units", "1", "--variant", "without-links", "-o", "d"], "--variant"),
    (["deploy", "--units", "1", "--time-step", "0", "-o", "d"], "--time-step"),
    (["deploy", "--units", "1", "--time-step", "0.03", "--no-recording", "-o", "d"], "--time-step"),  # explicit cable: unstable
    (["deploy", "--units", "1", "--cable-force", "stiff", "-o", "d"], "--cable-force"),
    (["thermal", "--aperture", "-5", "-o", "d"], "--aperture"), (["thermal", "--units", "1", "-o", ""], "--output"),
    (["materials", "--segments", "0", "-o", "d"], "--segments"),
    (["report", "-o", ""], "--output"), (["nonsense"], None),
    (["optimize-deployment", "--units", "1", "--max-tension", "10", "-o", "d"], "--max-tension"),  # below the springs' need
    (["optimize-deployment", "--units", "3", "--full-coordinate", "-o", "d"], "--full-coordinate"),  # one unit only
    (["optimize-design", "--materials", "unobtainium", "-o", "d"], "--materials"),
    (["optimize-design", "--materials", "IM7/8552 UD", "-o", "d"], "--materials"),
]


@pytest.mark.filterwarnings("error::RuntimeWarning")  # no numpy overflow / invalid-value warning may leak either
@pytest.mark.parametrize("argv,param", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_one_line_exit_2_nothing_written(argv, param, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("tsdtm: error: ") and "Traceback" not in err
    if param is not None:
        assert err.startswith(f"tsdtm: error: {param}: ")
    assert list(tmp_path.iterdir()) == []


def test_output_under_a_file_is_refused_before_the_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for argv in (["sdf", "--units", "3", "-o", str(blocker / "x.sdf")], ["animate", "--units", "3", "-o", str(blocker / "a.html")],
                 ["modal", "--units", "1", "-o", str(blocker / "d")], ["deploy", "--units", "1", "-o", str(blocker)]):
        assert run(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("tsdtm: error: --output: ") and len(err.splitlines()) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_failed_run_keeps_existing_output(tmp_path, capsys):
    target = tmp_path / "ring.sdf"
    target.write_text("precious")
    assert run(["sdf", "--variant", "nope", "-o", str(target)]) == 2
    assert target.read_text() == "precious"


def test_result_dir_appears_whole_or_not_at_all(tmp_path):
    new = tmp_path / "a" / "b"
    with pytest.raises(KeyboardInterrupt), result_dir(new) as tmp:
        (tmp / "timeseries.csv").write_text("t\n")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []  # neither the set, nor the temporary directory, nor the parents made for it
    old = tmp_path / "old"
    old.mkdir()
    (old / "summary.json").write_text("{}")
    (old / "notes.txt").write_text("mine")
    with result_dir(old) as tmp:
        (tmp / "summary.json").write_text('{"new": 1}')
    assert json.loads((old / "summary.json").read_text()) == {"new": 1} and (old / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]


def test_design_warnings_name_quantity_and_limit(capsys):
    assert main(["geometry", "--deployed-angle", "89.9"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    lim = load_catalog().defaults.limits
    assert all(line.startswith("tsdtm: warning: ") for line in err) and len(err) == 2
    assert "slenderness" in err[0] and f"{lim.max_slenderness:g}" in err[0]
    assert "height / aperture" in err[1] and f"{lim.max_height_to_aperture:g}" in err[1]
    assert main(["geometry", "--aperture", "1.5", "--units", "12"]) == 0  # 0.1 m links on 40 mm tubes: buildable, but stubby
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tube diameters" in err[0] and f"{lim.min_length_to_diameter:g}" in err[0]


def test_bare_command_prints_usage_version_and_help(capsys):
    assert run([]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: tsdtm") and "deploy" in err
    assert run(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"tsdtm {__version__}"
    assert run(["--help"]) == 0
    text = capsys.readouterr().out
    cat = load_catalog()
    assert all(name in text for name in [*cat.materials, *cat.sections]) and "long" in text
    for sub in ("geometry", "sdf", "mobility", "animate", "deploy", "modal", "report"):
        assert run([sub, "--help"]) == 0
        text = capsys.readouterr().out
        assert text.startswith(f"usage: tsdtm {sub}")
    assert "summary.json" in run_help("deploy") and "modes.csv" in run_help("modal") and "index.html" in run_help("report")


def run_help(sub: str) -> str:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        run([sub, "--help"])
    return " ".join(buf.getvalue().split())


def test_defaults_come_from_the_data(capsys):
    d = load_catalog().defaults
    assert run(["mobility", "--help"]) == 0
    assert f"(default {d.mobility_fraction:g})" in " ".join(capsys.readouterr().out.split())
    assert run(["modal", "--help"]) == 0
    assert f"(default {d.modes})" in " ".join(capsys.readouterr().out.split())


def _parsed(path):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(path))
    plant.Finalize()
    return plant


def test_sdf_writes_parseable_model(tmp_path):
    out = tmp_path / "new" / "u.sdf"
    assert main(["sdf", "--units", "1", "--closure", "bushing", "-o", str(out)]) == 0
    assert _parsed(out).num_positions() == 17


def test_sdf_structural_model_is_a_free_body_tree(tmp_path):
    """--segments writes the structural model: no joints but one weld, every body floating, continuous-time."""
    out = tmp_path / "s.sdf"
    assert main(["sdf", "--units", "1", "--segments", "2", "-o", str(out)]) == 0
    plant = _parsed(out)
    n_free = plant.num_bodies() - 2  # world and the welded base post
    assert plant.num_velocities() == 6 * n_free and plant.num_positions() == 7 * n_free


def _terminal_sigint() -> None:
    """In the child: SIGINT as a terminal's process has it. A shell's background job (`cmd &`, nohup) starts with
    SIGINT ignored, which the child would inherit, and Python then installs no KeyboardInterrupt handler."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_deployment(tmp_path):
    """SIGINT inside the simulation of `tsdtm deploy`: one line, exit 130, no result directory and no partial one.

    Its stderr is a terminal (a pseudo-terminal), as for a user who presses Ctrl-C, so the progress bar is live: the
    signal is sent once the bar shows simulated time advancing, an observable state rather than a guess at how long
    the imports and the plant build take on a loaded machine."""
    import pty
    import re
    import threading

    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "tsdtm_drake.cli", "deploy", "--units", "1", "--cycle", "--no-recording", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=slave, text=True, env=env, cwd=tmp_path, preexec_fn=_terminal_sigint)
    os.close(slave)
    chunks: list[bytes] = []
    moving = threading.Event()
    advancing = re.compile(rb"deployment cycle: \[[# ]*\] ([0-9.]+)/")

    def read() -> None:  # drain the terminal (a full one would block the child) and watch the bar
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed its end
                return
            if not data:
                return
            chunks.append(data)
            if any(float(m) > 0 for m in advancing.findall(b"".join(chunks)[-4096:])):
                moving.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + 600  # a bound for a stuck run only; the wait ends when the bar moves
    while not moving.wait(0.1) and proc.poll() is None and time.monotonic() < deadline:
        pass
    assert proc.poll() is None, "the deployment finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=120)
    reader.join(timeout=10)
    os.close(master)
    assert proc.returncode == 130
    text = b"".join(chunks).decode()
    lines = [seg for seg in re.split(r"\r\x1b\[2K|\r?\n", text) if seg.strip()]
    # the live bar's redraws, then exactly one line of our own
    assert lines[-1] == "tsdtm: interrupted" and all(seg.startswith("deployment cycle: ") for seg in lines[:-1]), text
    assert "Traceback" not in text and stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_pareto_cli_sizes_on_the_verification_model_and_writes_its_files(tmp_path, monkeypatch, capsys):
    """`optimize-design --problem pareto` takes the min-mass route of design.json (members sized on the refine k, checked
    on the verify k) for every point, and writes the sweep's CSV and plot; the sweep itself is stood in for (minutes)."""
    from tsdtm_drake.optimize.design import sweeps
    from tsdtm_drake.optimize.design.config import load_design_config

    seen = {}

    def fake_sweep(units, f_list, make, route, geometry=None, on_point=None):
        seen.update(units=units, f=f_list, verify=route.verify_segments, refine=route.refine_segments, geometry=geometry)
        rows = [{"units": units[0], "f_min_hz": f, "geometry": "free", "infeasible": "infeasible: best f1 reached 0.2 Hz"} for f in f_list]
        for r in rows:
            on_point(r, None)
        return rows, {units[0]: []}

    monkeypatch.setattr(sweeps, "pareto_sweep", fake_sweep)
    assert run(["optimize-design", "--problem", "pareto", "--units", "20", "--f-sweep", "0.1,0.3", "-o", str(tmp_path / "p")]) == 0
    seg = load_design_config().segments
    assert seen == {"units": [20], "f": [0.1, 0.3], "verify": seg.verify, "refine": seg.refine, "geometry": None}
    assert {p.name for p in (tmp_path / "p").iterdir()} == {"design.json", "design_pareto.csv", "design_pareto.png"}
    assert capsys.readouterr().out.count("infeasible") == 2
    assert run(["optimize-design", "--problem", "pareto", "--f-sweep", "0.1,x", "-o", str(tmp_path / "q")]) == 2


def _infeasible_solution(units: int, binding: str, message: str):
    from types import SimpleNamespace

    from tsdtm_drake.optimize.design.sqp import Solution, mark_infeasible

    r = SimpleNamespace(mass=1.0, freq=np.array([0.2, 0.2, 0.3]), envelope=np.array([3.0, 6.0, 1.0]), euler_margin=np.zeros(5),
                        shell_margin=np.zeros(5))
    sol = Solution("min-mass", units, np.r_[25.0, 0.7, np.full(10, 0.01)], r, "SNOPT", "nonlinear infeasibilities minimized", 13, 9, 9, 1.0,
                   [], [], material="M55J/954-6")
    return mark_infeasible(sol, binding, message)


def test_infeasible_design_is_exit_3_one_line_naming_the_binding_requirement(tmp_path, monkeypatch, capsys):
    """One candidate (one material, one N) whose f_min cannot be met: exit 3 ("no design meets the requirements"), one line
    naming the binding requirement and the best f1 reached; with --json the status object on stdout; nothing written.
    With several candidates the line lists each one."""
    from tsdtm_drake.optimize.design import sweeps

    msg = "'f1 >= f_min' cannot be met on the k = 16 model within the bounds (best f1 reached 0.215 Hz on k = 16)"
    monkeypatch.setattr(sweeps, "best_over_materials",
                        lambda mats, units, make, route: (None, {m: {n: _infeasible_solution(n, "f1 >= f_min", msg) for n in units} for m in mats}))
    assert run(["optimize-design", "--units", "20", "--f-min", "0.3", "-o", str(tmp_path / "d")]) == 3
    out = capsys.readouterr()
    assert out.out == "" and out.err == f"tsdtm: no design meets the requirements: {msg}\n"
    assert run(["optimize-design", "--units", "20", "--f-min", "0.3", "--json", "-o", str(tmp_path / "d")]) == 3
    out = capsys.readouterr()
    status = strict_loads(out.out)
    assert status["status"] == "infeasible" and status["binding_requirement"] == "f1 >= f_min" and status["message"] == msg
    assert status["point"] == "least-infeasible" and status["design"]["units"] == 20 and len(out.err.splitlines()) == 1
    assert run(["optimize-design", "--units-range", "20:24:4", "--f-min", "0.3", "-o", str(tmp_path / "d")]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"N = 20: {msg}" in err and f"N = 24: {msg}" in err
    assert not (tmp_path / "d").exists()


