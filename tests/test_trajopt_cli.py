"""`tsdtm optimize-deployment` under faults: every limit option range-checked on its own and blamed by name (one line,
exit 2, nothing written), the plain range checks made before the reduced model is built, and Ctrl-C inside the SNOPT
solve: one line `tsdtm: interrupted`, exit 130, nothing left behind."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import run

REPO = Path(__file__).resolve().parent.parent



OD = ["optimize-deployment", "--units", "1", "--no-recording", "-o", "out"]
BAD = [
    (["--min-tension", "1e300"], "--min-tension"),  # above the winch's rating: was blamed on --max-tension
    (["--min-tension", "0"], "--min-tension"),
    (["--min-tension", "-3"], "--min-tension"),
    (["--min-tension", "nan"], "--min-tension"),
    (["--max-tension", "-5"], "--max-tension"),
    (["--max-tension", "1e300"], "--max-tension"),  # above the winch's rating
    (["--min-tension", "50", "--max-tension", "40"], "--max-tension"),  # both given: the maximum is out of place
    (["--min-tension", "3000", "--max-tension", "1000"], "--min-tension"),  # ... unless the minimum is out of range on its own
    (["--lockup-speed", "0"], "--lockup-speed"),
    (["--lockup-speed", "-1e-300"], "--lockup-speed"),
    (["--lockup-speed", "inf"], "--lockup-speed"),
    (["--max-post-speed", "-1"], "--max-post-speed"),
    (["--max-post-speed", "0"], "--max-post-speed"),
]
NEEDS_THE_MODEL = [
    (["--max-tension", "10"], "--max-tension"),  # below the springs' lock-up balance (25.7 N)
    (["--max-post-speed", "1e-300"], "--max-post-speed"),  # a motion longer than the collocation can represent: refused, not run
]


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("extra,param", BAD + NEEDS_THE_MODEL, ids=[" ".join(a) for a, _ in BAD + NEEDS_THE_MODEL])
def test_each_limit_option_is_blamed_by_name(extra, param, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert run(OD + extra) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"tsdtm: error: {param}: "), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra,param", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_plain_range_checks_come_before_the_model_build(extra, param, tmp_path, monkeypatch, capsys):
    """A limit out of its own range needs no model of the motion: refused before the reduced model's plant is built."""
    from tsdtm_drake.optimize.trajectory import study

    def no_build(*_a, **_k):
        raise AssertionError("the reduced model was built before the limits were checked")

    monkeypatch.setattr(study, "reduced_model", no_build)
    monkeypatch.chdir(tmp_path)
    assert run(OD + extra) == 2
    assert capsys.readouterr().err.startswith(f"tsdtm: error: {param}: ")


def test_empty_output_is_refused_before_the_work(tmp_path, monkeypatch, capsys):
    from tsdtm_drake.optimize.trajectory import study

    monkeypatch.setattr(study, "optimize_deployment", lambda *a, **k: pytest.fail("ran before -o was checked"))
    monkeypatch.chdir(tmp_path)
    assert run(["optimize-deployment", "--units", "1", "-o", ""]) == 2
    assert capsys.readouterr().err.strip().startswith("tsdtm: error: --output: ")
    assert list(tmp_path.iterdir()) == []


def _terminal_sigint() -> None:
    """In the child: SIGINT as a terminal's process has it (a shell's background job starts with it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _plain(text: str) -> list[str]:
    """A terminal's stream as lines: ANSI codes dropped, carriage-return redraws split."""
    return [ln.strip() for ln in re.split(r"[\r\n]+", re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text)) if ln.strip()]


def test_ctrl_c_inside_the_snopt_solve(tmp_path):
    """SIGINT while SNOPT runs the first DirectCollocation: exit 130, the last line `tsdtm: interrupted`, no traceback,
    no output folder and no SNOPT print file left. stderr is a terminal (a pty), so the solve's progress line is live:
    it is drawn from inside the solver's evaluation callback, so once it is read the process is inside the solve; the
    solve's own end line (with its SNOPT status) must never appear, which shows the signal landed inside it."""
    import pty

    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    master, slave = pty.openpty()
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(tmp))
    proc = subprocess.Popen([sys.executable, "-m", "tsdtm_drake.cli", "optimize-deployment", "--units", "1", "--no-replay",
                             "--no-recording", "-o", str(work / "out")], stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL,
                            cwd=work, env=env, preexec_fn=_terminal_sigint)
    os.close(slave)
    seen, sent = "", False
    deadline = time.monotonic() + 300.0  # generous: imports and the model build on a loaded machine
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 1.0)
            if ready:
                try:
                    chunk = os.read(master, 4096).decode(errors="replace")
                except OSError:  # the child closed the terminal
                    break
                if not chunk:
                    break
                seen += chunk
                if not sent and re.search(r"DirectCollocation, deploy, \d+ knots: \d+ evaluation", seen):
                    proc.send_signal(signal.SIGINT)
                    sent = True
            elif proc.poll() is not None:
                break
        stdout = proc.communicate(timeout=120)[0].decode()
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    assert sent, f"no progress line from inside the solve:\n{seen}"
    lines = _plain(seen)
    assert proc.returncode == 130, seen
    assert lines[-1] == "tsdtm: interrupted" and stdout == ""
    assert "Traceback" not in seen and "Error" not in seen, seen
    assert "SNOPT info" not in seen, "the solve had ended before the signal arrived"
    assert list(work.iterdir()) == [] and list(tmp.iterdir()) == []


def test_a_reused_output_folder_gets_this_runs_files_only_and_the_summary_records_the_design(tmp_path, monkeypatch, capsys):
    """Into a folder of an earlier run: optimize-deployment's own files of that run which this one does not write (a
    replay's, after --no-replay) are removed, the rest replaced, anything else kept; summary.json records the design."""
    import json
    from types import SimpleNamespace

    from tsdtm_drake.optimize.trajectory import study
    from tsdtm_drake.outputs import io, trajopt

    def fake_write(out, st):  # what write_outputs does without a replay: the profile files and summary.json naming them
        files = {"profile_csv": io.write_csv(out / "profile.csv", [{"time": 0.0}]).name}
        io.write_json(out / "summary.json", st.summary | {"files": files})
        return files

    monkeypatch.setattr(study, "optimize_deployment", lambda *a, **k: SimpleNamespace(summary={"units": 1}))
    monkeypatch.setattr(trajopt, "write_outputs", fake_write)
    out = tmp_path / "out"
    out.mkdir()
    for name in ("summary.json", "profile.csv", "replay.png", "replay.csv", "replay_tension.csv", "replay.html"):
        (out / name).write_text("old")
    (out / "notes.txt").write_text("mine")
    assert run(["optimize-deployment", "--units", "1", "--no-recording", "--no-replay", "--aperture", "20", "--json", "-o", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"summary.json", "profile.csv", "notes.txt"}
    d = json.loads((out / "summary.json").read_text())
    assert d["design"]["units"] == 1 and d["design"]["aperture"] == 20.0 and (out / "notes.txt").read_text() == "mine"
