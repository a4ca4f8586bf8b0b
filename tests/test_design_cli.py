"""`tsdtm optimize-design` under faults: every input checked up front naming itself, -o checked before the work and
written atomically, a ring that cannot fit the fairing named as such (exit 3), Ctrl-C inside the SNOPT solve, progress."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run

ROOT = Path(__file__).resolve().parent.parent



BAD = [
    (["--refine-segments", "-1"], "--refine-segments"), (["--verify-segments", "-1"], "--verify-segments"),
    (["--segments", "0"], "--segments"), (["--samples", "2", "--method", "surrogate"], "--samples"),
    (["--f-min", "0"], "--f-min"), (["--f-min", "-0.1"], "--f-min"), (["--mass-budget", "-5", "--problem", "max-aperture"], "--mass-budget"),
    (["--problem", "max-aperture"], "--mass-budget"), (["--units", "2"], "--units"), (["--units-range", "5:3"], "--units-range"),
    (["--f-sweep", "0.1,-1", "--problem", "pareto"], "--f-sweep"), (["-o", ""], "--output"), (["-o", "  "], "--output"),
    (["--segments", "x"], "--segments"),
]


@pytest.mark.parametrize("argv,param", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_naming_its_own_option_before_any_work(argv, param, tmp_path, monkeypatch, capsys, no_solve):
    """(`--refine-segments -1` was blamed on --segments, after the k = 4 SQP; `-o ""` exited 0 writing nothing.)"""
    monkeypatch.chdir(tmp_path)
    assert run(["optimize-design", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"tsdtm: error: {param}: ")
    assert list(tmp_path.iterdir()) == []


def test_output_under_a_file_is_refused_before_the_optimisation(tmp_path, capsys, no_solve):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert run(["optimize-design", "--units", "20", "-o", str(blocker / "d")]) == 2
    assert capsys.readouterr().err.startswith("tsdtm: error: --output: ")


def _feasible_solution(info: int = 1):
    from types import SimpleNamespace

    from tsdtm_drake.optimize.design.sqp import SNOPT_INFO, Solution, outcome

    r = SimpleNamespace(mass=131.75, freq=np.array([0.1001, 0.1001, 0.12]), envelope=np.array([3.4, 5.9, 1.0]), euler_margin=np.ones(5),
                        shell_margin=np.ones(5))
    v = np.r_[25.0, np.radians(40.0), np.tile([0.03, 0.0005], 5)]
    sol = Solution("min-mass", 20, v, r, "SNOPT", SNOPT_INFO[info], info, 50, 300, 100.0, ["f1 >= f_min"], [
        {"eval": i + 1, "mass_kg": 140.0 - i, "f1_hz": 0.1, "segments": 4} for i in range(5)], material="M55J/954-6", max_violation=2e-6)
    sol.status = outcome(sol)
    return sol


def test_ctrl_c_while_writing_leaves_no_output(tmp_path, monkeypatch, capsys):
    """Ctrl-C after some of the files are written (inside the optimum's SDF step): exit 130, one line, and no output
    directory, neither the final one nor a partial one (the set was written in a hidden temporary directory)."""
    from tsdtm_drake.optimize.design import sweeps
    from tsdtm_drake.outputs import design as out_design

    best = _feasible_solution()
    monkeypatch.setattr(sweeps, "best_over_materials", lambda mats, units, make, route: (best, {mats[0]: {20: best}}))

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(out_design, "write_optimum_model", interrupted)
    monkeypatch.setattr("tsdtm_drake.optimize.design.paper.paper_designs", lambda segments=None, config=None: [])
    assert run(["optimize-design", "--units", "20", "-o", str(tmp_path / "d")]) == 130
    assert capsys.readouterr().err.strip() == "tsdtm: interrupted"
    assert list(tmp_path.iterdir()) == []


def test_unproven_optimum_says_what_it_means_in_the_json_and_the_human_output(tmp_path, monkeypatch, capsys):
    """SNOPT's 'current point cannot be improved' (info 41) with every requirement met: exit 0, status 'feasible' and a
    note that the point is not proven a local minimum, in the JSON and in the human output."""
    import json

    from tsdtm_drake.optimize.design import sweeps

    best = _feasible_solution(41)
    monkeypatch.setattr(sweeps, "best_over_materials", lambda mats, units, make, route: (best, {mats[0]: {20: best}}))
    monkeypatch.setattr("tsdtm_drake.optimize.design.paper.paper_designs", lambda segments=None, config=None: [])
    for extra in ([], ["--json"]):
        assert run(["optimize-design", "--units", "20", *extra]) == 0
        shown = json.loads(capsys.readouterr().out)
        assert shown["status"] == "feasible" and shown["solver_status"] == "current point cannot be improved"
        assert "not proven a local minimum" in shown["status_note"] and "meets every requirement" in shown["status_note"]


@pytest.mark.parametrize("units", [6, 12])
def test_a_ring_that_cannot_fit_the_fairing_names_the_fairing_and_the_smallest_n_that_fits(units, tmp_path, capsys):
    """(It was refused with an error about `--requirements`, an option that does not exist, exit 2.) Exit 3, one line:
    the fairing requirement, the stowed height against the fairing's, and the smallest N that fits (18 at 25 m / 40 deg:
    N = 16 stows 7.38 m, N = 20 5.92 m); nothing written."""
    assert run(["optimize-design", "--units", str(units), "-o", str(tmp_path / "d")]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--requirements" not in err
    assert err.startswith(f"tsdtm: no design meets the requirements: 'stowed height <= fairing' cannot be met with N = {units}: ")
    assert "> fairing 6.7 m" in err and err.endswith("the smallest N that fits is 18")
    assert list(tmp_path.iterdir()) == []


def _terminal_sigint() -> None:
    """In the child: SIGINT as a terminal's process has it (a background job starts with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_inside_the_snopt_solve_is_one_line_exit_130_and_progress_has_an_eta(tmp_path):
    """The default N = 20 route, stderr on a pseudo-terminal: the SQP's live progress line (drawn from inside SNOPT's cost
    callback at each model evaluation, with an ETA) is awaited, then SIGINT: the interrupt reaches Drake's C++ solver
    loop as an exception of the callback; the command ends with `tsdtm: interrupted` and exit 130, no traceback, and
    nothing on disk. The SQP takes minutes after its first evaluation, so the signal lands inside the solve."""
    import pty

    master, slave = pty.openpty()
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "tsdtm_drake.cli", "optimize-design", "--units", "20", "-o", str(out)], stdout=subprocess.PIPE,
                            stderr=slave, stdin=subprocess.DEVNULL, env=env, cwd=tmp_path, preexec_fn=_terminal_sigint)
    os.close(slave)
    text, deadline = "", time.monotonic() + 300  # a bound on a loaded machine, not a synchronisation
    try:
        while "evaluations" not in text and time.monotonic() < deadline and proc.poll() is None:
            if select.select([master], [], [], 1.0)[0]:
                text += os.read(master, 4096).decode(errors="replace")
        assert "SQP, geometry and sizing, N = 20, k = 4" in text and "evaluations" in text, text
        assert proc.poll() is None, "the SQP ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        stdout, _ = proc.communicate(timeout=120)
        while select.select([master], [], [], 0.5)[0]:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            text += chunk.decode(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    lines = [ln.split("\r")[-1].replace("\x1b[2K", "").strip() for ln in text.replace("\r\n", "\n").split("\n")]
    lines = [ln for ln in lines if ln]
    assert proc.returncode == 130 and stdout == b""
    assert lines[-1] == "tsdtm: interrupted" and "Traceback" not in text and "RuntimeError" not in text
    assert all(ln.startswith("SQP, ") for ln in lines[:-1])  # the progress line(s), then the one line
    assert "ETA" in text
    assert list(tmp_path.iterdir()) == []


def test_a_reused_output_folder_gets_this_runs_files_only_and_the_json_records_the_design(tmp_path, monkeypatch, capsys):
    """Into a folder of an earlier run: the files optimize-design writes are replaced, those of its own it did not write
    this time (a Pareto sweep's, a recording after --no-recording) are removed, anything else stays; design.json records
    the optimum's design and what was asked."""
    import json

    from tsdtm_drake.optimize.design import sweeps
    from tsdtm_drake.outputs import design as out_design

    best = _feasible_solution()
    monkeypatch.setattr(sweeps, "best_over_materials", lambda mats, units, make, route: (best, {mats[0]: {20: best}}))
    monkeypatch.setattr("tsdtm_drake.optimize.design.paper.paper_designs", lambda segments=None, config=None: [])
    def sdf_only(out, design, v, record=True):  # the optimum's SDF without building its model
        return [out_design.write_text(out / "design_optimum.sdf", "<sdf/>")]

    monkeypatch.setattr(out_design, "write_optimum_model", sdf_only)
    out = tmp_path / "d"
    out.mkdir()
    stale = {"design.json": "{}", "design_pareto.csv": "old", "design_pareto.png": "old", "design_optimum_modes.html": "old"}
    for name, text in stale.items():
        (out / name).write_text(text)
    (out / "notes.txt").write_text("mine")
    assert run(["optimize-design", "--units", "20", "--no-recording", "-o", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert names.isdisjoint({"design_pareto.csv", "design_pareto.png", "design_optimum_modes.html"})
    assert {"design.json", "design_optimum.sdf", "design_convergence.png", "notes.txt"} <= names
    assert (out / "notes.txt").read_text() == "mine"
    d = json.loads((out / "design.json").read_text())
    assert d["design"] == best.design() and d["design_problem"]["units"] == [20] and d["design_problem"]["problem"] == "min-mass"
    assert d["design_problem"]["materials"] == [best.material]
