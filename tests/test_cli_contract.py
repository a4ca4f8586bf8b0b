"""The CLI's contract under faults (README "Exit status", the epilog of `tsdtm --help`), table-driven.

Bad input: exit 2, exactly one stderr line `tsdtm: error: --OPTION: ...` naming the right option, nothing on stdout,
nothing written in the working directory (and no design warning before the error). A write that fails: exit 4, one
line, no temporary file left. Ctrl-C and SIGTERM: one line, 130 and 143, also while the package loads, and the
run's staging directory gone. Strict JSON with the design in every JSON written. A reused output folder: the
command's own files replaced, nobody else's touched.

Most cases run in-process through cli.main(argv); the signal and file-size cases need a process of their own."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from cli_helpers import run, strict_loads

from tsdtm_drake.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
LONG = "a" * 300  # one path component longer than any file system's NAME_MAX (255 bytes)





def everything_under(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _dangling(tmp: Path) -> str:
    (tmp / "gone").symlink_to(tmp / "nowhere")
    return "gone"


# (argv, the option the one line must name, a phrase it must carry). "WARN" adds --deployed-angle 89.9, a design that
# draws two warnings when it runs: a refused run must print the error line only. "LINK" is a dangling symbolic link,
# "FIFO" a named pipe (a special file, as /dev/null is).
BAD = [
    # physically meaningless: a free hinge (a mechanism) and one beyond what the model resolves
    (["modal", "--units", "1", "--segments", "1", "--hinge-stiffness", "0", "-o", "m"], "--hinge-stiffness", "mechanism"),
    (["modal", "--units", "1", "--segments", "1", "--hinge-stiffness", "1e300", "-o", "m"], "--hinge-stiffness", "outside"),
    (["modal", "--units", "1", "--segments", "1", "--hinge-stiffness", "1e-3", "-o", "m"], "--hinge-stiffness", "outside"),
    (["modal", "WARN", "--units", "1", "--segments", "1", "--hinge-stiffness", "1e300"], "--hinge-stiffness", "outside"),
    # runs that would never end
    (["deploy", "--units", "1", "--speed", "1e-300", "--no-recording", "-o", "d"], "--speed", "plant steps"),
    (["deploy", "--units", "1", "--time-step", "1e-9", "--no-recording", "-o", "d"], "--time-step", "plant steps"),
    (["deploy", "--units", "1", "--time-step", "1e-300", "--no-recording", "-o", "d"], "--time-step", "plant steps"),
    (["deploy", "WARN", "--units", "1", "--speed", "1e-300", "--no-recording", "-o", "d"], "--speed", "plant steps"),
    (["modal", "--units", "1", "--segments", "100000", "-o", "m"], "--segments", "degrees of freedom"),  # a model too big to build
    (["sdf", "--segments", "5000", "-o", "s.sdf"], "--segments", "degrees of freedom"),
    (["materials", "--ring", "--segments", "100000", "-o", "m"], "--segments", "degrees of freedom"),
    # misspellings: the closest option, choice or command
    (["geometry", "--apertre", "5"], "--apertre", "did you mean --aperture?"),
    (["modal", "--units", "1", "--hinge-stifness", "5"], "--hinge-stifness", "did you mean --hinge-stiffness?"),
    (["modl", "--units", "1"], "COMMAND", "did you mean modal?"),
    (["deploy", "--cable-force", "implict", "-o", "d"], "--cable-force", "did you mean implicit?"),
    (["geometry", "stray"], "stray", "unexpected argument"),
    (["geometry", "--variant", "wthout-links"], "--variant", "did you mean without-links?"),
    (["geometry", "--section", "cfrp_tube_40x1"], "--section", "did you mean cfrp_tube_40x1.5?"),
    (["geometry", "--collars", "shard"], "--collars", "did you mean shared?"),
    # paths refused up front (not as a traceback after the run)
    (["modal", "--units", "1", "--segments", "1", "-o", "LINK"], "--output", "symbolic link"),
    (["deploy", "--units", "1", "--no-recording", "-o", "LINK"], "--output", "symbolic link"),
    (["thermal", "-o", "LINK"], "--output", "symbolic link"),
    (["materials", "-o", "LINK"], "--output", "symbolic link"),
    (["sdf", "--units", "1", "-o", "LINK"], "--output", "symbolic link"),
    (["sdf", "--units", "1", "-o", f"{LONG}/u.sdf"], "--output", "bytes long"),
    (["sdf", "--units", "1", "-o", f"d/{LONG}.sdf"], "--output", "bytes long"),
    (["modal", "--units", "1", "--segments", "1", "-o", LONG], "--output", "bytes long"),
    (["animate", "--units", "1", "-o", f"{LONG}.html"], "--output", "bytes long"),
    (["sdf", "--units", "1", "-o", "x\0.sdf"], "--output", "NUL"),
    (["sdf", "--units", "1", "-o", "FIFO"], "--output", "not a regular file"),  # a special file is not replaced (/dev/null was)
    # one line for one bad input, blaming the option that is wrong
    (["mobility", "WARN", "--units", "1", "--at", "1.5"], "--at", "[0, 1]"),
    (["modal", "WARN", "--units", "1", "--modes", "0"], "--modes", ""),
    (["sdf", "WARN", "--units", "1", "-o", ""], "--output", "empty"),
    (["thermal", "--scale", "0", "-o", "t"], "--scale", "> 0"),
    (["reliability", "--units", "1", "--fault", "latch-snaps", "-o", "d"], "--fault", "did you mean latch-fails?"),
    (["reliability", "--units", "1", "--fault", "motor-stall:2", "-o", "d"], "--fault", "(0, 1)"),
    (["reliability", "WARN", "--units", "1", "--samples", "0", "-o", "d"], "--samples", ">= 1"),
    (["reliability", "WARN", "--units", "1", "--resume", "-o", "d"], "--resume", "no study"),
    (["reliability", "--units", "1", "-o", "LINK"], "--output", "symbolic link"),
    (["deploy", "--replay-sample", "nowhere:3", "-o", "d"], "--replay-sample", "no study"),
]


def _argv(argv: list[str], tmp: Path) -> list[str]:
    out = []
    for a in argv:
        if a == "WARN":
            out += ["--deployed-angle", "89.9"]
        elif a == "FIFO":
            os.mkfifo(tmp / "fifo")
            out.append("fifo")
        else:
            out.append(_dangling(tmp) if a == "LINK" else a)
    return out


@pytest.mark.parametrize("argv,param,phrase", BAD, ids=[" ".join(a)[:60] for a, _, _ in BAD])
def test_bad_input_is_one_line_naming_the_option_and_writes_nothing(argv, param, phrase, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = _argv(argv, tmp_path)
    before = everything_under(tmp_path)
    assert run(argv) == 2
    out = capsys.readouterr()
    lines = out.err.splitlines()
    assert len(lines) == 1, out.err
    assert lines[0].startswith(f"tsdtm: error: {param}: ") and phrase in lines[0], lines[0]
    assert out.out == ""
    assert everything_under(tmp_path) == before


def test_a_warned_design_that_runs_still_warns(capsys):
    """The other side of 'no warning before an error': the same design, accepted, prints its two warnings."""
    assert run(["geometry", "--deployed-angle", "89.9", "--units", "1", "--json"]) == 0
    out = capsys.readouterr()
    strict_loads(out.out)
    assert [line.split(":")[1] for line in out.err.splitlines()] == [" warning", " warning"]


def test_hinge_stiffness_range_is_where_the_model_is_right(capsys):
    """Accepted at both ends of the range: frequencies positive, and the physics of each end. Soft end: the two hinge
    modes of the cantilevered unit go as sqrt(k_h) (x100 in k_h -> x10 in f), up to their coupling to the "rigid"
    1e7 N m/rad off-axis springs, of order k_h / 1e7 = 1.5e-6 at 100 x the lower bound (measured 3e-7; rel 1e-5).
    Stiff end: the hinges are rigid, f no longer moves with k_h; what is left is the round-off the bound admits,
    eps x the 1/sqrt(eps) spread = sqrt(eps) = 1.5e-8 relative in lambda (measured 3e-9 in f; rel 1e-7)."""
    from tsdtm_drake.model.mechanism import Mechanism, RingSpec
    from tsdtm_drake.structure.elements import build_structure, hinge_torsion_range

    lo, hi = hinge_torsion_range(build_structure(Mechanism(RingSpec(units=1)), 1))
    f = {}
    for kh in (lo, 100 * lo, hi / 100, hi):
        assert run(["modal", "--units", "1", "--segments", "1", "--modes", "4", "--hinge-stiffness", repr(kh), "--json"]) == 0
        d = strict_loads(capsys.readouterr().out)
        f[kh] = d["frequencies_hz"]
        assert all(x > 0 for x in f[kh]) and d["hinge_stiffness_range_Nm_per_rad"] == [lo, hi]
    assert [b / a for a, b in zip(f[lo][:2], f[100 * lo][:2], strict=True)] == pytest.approx([10.0, 10.0], rel=1e-5)
    assert f[hi] == pytest.approx(f[hi / 100], rel=1e-7)
    assert run(["modal", "--units", "1", "--segments", "1", "--hinge-stiffness", repr(hi * 1.01)]) == 2
    assert capsys.readouterr().err.startswith("tsdtm: error: --hinge-stiffness: ")


# ---- strict JSON, the design in every JSON, a reused folder ---------------------------------------------------------
JSON_RUNS = [
    ["geometry", "--units", "1", "--json"],
    ["mobility", "--units", "1", "--json"],
    ["modal", "--units", "1", "--segments", "1", "--modes", "3", "--no-recording", "--json", "-o", "out"],
    ["thermal", "--json", "-o", "out"],
    ["materials", "--json", "-o", "out"],
    ["reliability", "--units", "1", "--samples", "1", "--workers", "0", "--no-figures", "--json", "-o", "out"],
]


@pytest.mark.parametrize("argv", JSON_RUNS, ids=[a[0] for a in JSON_RUNS])
def test_stdout_and_every_json_file_are_strict_and_record_the_design(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert run(argv) == 0
    strict_loads(capsys.readouterr().out)
    for f in tmp_path.rglob("*.json"):
        d = strict_loads(f.read_text())
        rec = d.get("design", d.get("ring_design"))
        assert rec is not None, f
        assert rec["aperture"] > 0 and rec["section"]["outer_diameter"] > 0 and 0 < rec["deployed_angle"] < 1.6  # SI: m, rad
    assert not [p for p in tmp_path.rglob(".*")]  # no temporary file or directory left


REUSED = [  # (argv, a file of this command's that an earlier run left and this run does not write)
    (["modal", "--units", "1", "--segments", "1", "--modes", "3", "--no-recording", "-o", "out"], "mode_shapes.html"),
    (["thermal", "-o", "out"], "thermal.json"),
    (["materials", "-o", "out"], "svm_boundary.png"),
]


@pytest.mark.parametrize("argv,own", REUSED, ids=[a[0] for a, _ in REUSED])
def test_a_reused_folder_gets_this_run_s_files_and_keeps_others(argv, own, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / own).write_text("stale, from an earlier run")
    (out / "notes.txt").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "keep.txt").write_text("mine too")
    assert run(argv) == 0
    capsys.readouterr()
    assert (out / "notes.txt").read_text() == "mine" and (out / "sub" / "keep.txt").read_text() == "mine too"
    if own.endswith(".html"):  # not written by a --no-recording run: the earlier run's is removed, not left to mislead
        assert not (out / own).exists()
    else:
        assert (out / own).read_bytes() != b"stale, from an earlier run"
    assert not [p for p in tmp_path.rglob(".*")]


# ---- failed writes -----------------------------------------------------------------------------------------------
def test_disk_full_is_one_line_exit_4_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    """ENOSPC on the first file written into the result set: exit 4, one line naming --output, no partial directory,
    no temporary file, and an earlier result in the folder untouched."""
    monkeypatch.chdir(tmp_path)
    real = os.fdopen

    class Full:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fdopen", lambda fd, mode="r", *a, **k: Full(real(fd, mode, *a, **k)))
    out = tmp_path / "out"
    out.mkdir()
    (out / "modes.json").write_text('{"earlier": true}')
    for argv in (["modal", "--units", "1", "--segments", "1", "--modes", "3", "--no-recording", "-o", "out"],
                 ["sdf", "--units", "1", "-o", "new/u.sdf"]):
        assert run(argv) == 4
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith("tsdtm: error: --output: cannot write") and "No space left" in err[0], err
    assert everything_under(tmp_path) == ["out", "out/modes.json"] and (out / "modes.json").read_text() == '{"earlier": true}'


def test_file_size_limit_is_one_line_exit_4_and_leaves_nothing(tmp_path):
    """RLIMIT_FSIZE below the SDF's size (a real EFBIG from the kernel; Python ignores SIGXFSZ): exit 4, one line."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    p = subprocess.run([sys.executable, "-m", "tsdtm_drake.cli", "sdf", "-o", "ring.sdf"], capture_output=True, text=True, env=env,
                       cwd=tmp_path, preexec_fn=limit, timeout=300)
    assert p.returncode == 4, p.stderr
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("tsdtm: error: --output: cannot write") and "too large" in p.stderr
    assert list(tmp_path.iterdir()) == []


# ---- Ctrl-C and SIGTERM ---------------------------------------------------------------------------------------------
# A child that sends itself the signal at a chosen point of the run, then runs `python -m tsdtm_drake.cli ARGV` exactly
# as the console script does (runpy, __main__). The point is an observable event, not a sleep: the first import of a
# module (so during the package's and Drake's loading), or the return of a function patched to signal after it.
CHILD = textwrap.dedent("""
    import importlib.abc, os, runpy, signal, sys
    when, what, sig = sys.argv[1], sys.argv[2], getattr(signal, sys.argv[3])
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # as a terminal's process has it (a background job inherits it ignored)
    if when == "import":
        class Hook(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == what:
                    sys.meta_path.remove(self)
                    os.kill(os.getpid(), sig)
                return None
        sys.meta_path.insert(0, Hook())
    else:
        import importlib
        mod, fn = what.rsplit(".", 1)
        m = importlib.import_module(mod)
        real = getattr(m, fn)
        def patched(*a, **k):
            out = real(*a, **k)
            os.kill(os.getpid(), sig)
            return out
        setattr(m, fn, patched)
    sys.argv = ["tsdtm", *sys.argv[4:]]
    runpy.run_module("tsdtm_drake.cli", run_name="__main__", alter_sys=True)
""")

SIGNALLED = [  # (when, where, signal, argv, exit status, line)
    ("import", "tsdtm_drake.config", "SIGINT", ["geometry"], 130, "tsdtm: interrupted"),
    ("import", "pydrake", "SIGINT", ["mobility", "--units", "1"], 130, "tsdtm: interrupted"),
    ("import", "pydrake", "SIGTERM", ["mobility", "--units", "1"], 143, "tsdtm: terminated"),
    # while pydrake.common's native module initialises (it imports these from C++): raised there, the interrupt came
    # out as `ImportError: initialization failed` or ended the process by SIGINT after the run; it waits for the import
    ("import", "pydrake.common.cpp_template", "SIGINT", ["mobility", "--units", "1"], 130, "tsdtm: interrupted"),
    ("import", "pydrake.common.cpp_template", "SIGTERM", ["mobility", "--units", "1"], 143, "tsdtm: terminated"),
    ("call", "tsdtm_drake.outputs.modal.mode_sheet", "SIGTERM", ["modal", "--units", "1", "--segments", "1", "--no-recording", "-o", "out/m"],
     143, "tsdtm: terminated"),
    ("call", "tsdtm_drake.outputs.modal.mode_sheet", "SIGINT", ["modal", "--units", "1", "--segments", "1", "--no-recording", "-o", "out/m"],
     130, "tsdtm: interrupted"),
]


@pytest.mark.parametrize("when,where,sig,argv,code,line", SIGNALLED, ids=[f"{s} at {w}" for _, w, s, *_ in SIGNALLED])
def test_signals_are_one_line_and_leave_nothing(when, where, sig, argv, code, line, tmp_path):
    """One line, 130 / 143, nothing on stdout and nothing left in the folder: the run's staging directory (it exists when
    the signal comes inside the result set) is removed, and so is an earlier killed run's leftover beside the target
    (its process is gone), while a live run's is kept."""
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".m.partial-999999999-abcdefgh"  # above any pid_max: that process cannot exist
    dead.mkdir()
    (dead / "modes.csv").write_text("half")
    live = out / f".m.partial-{os.getpid()}-abcdefgh"  # this test process: alive
    live.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-c", CHILD, when, where, sig, *argv], capture_output=True, text=True, env=env, cwd=tmp_path,
                       timeout=300)
    assert (p.returncode, p.stderr, p.stdout) == (code, line + "\n", "")
    left = sorted(x.name for x in out.iterdir())
    assert left == ([live.name] if argv[0] == "modal" else sorted([dead.name, live.name]))


def test_the_handlers_are_restored_after_main(capsys):
    """main installs its SIGINT / SIGTERM handlers for the run only: a caller's (here pytest's) are back afterwards."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert run(["geometry", "--units", "1"]) == 0
    capsys.readouterr()
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_the_program_freezes_what_is_left_for_the_shutdown_and_in_process_use_does_not():
    """Run as the program (argv None), main ends by gc.freeze(): the interpreter's shutdown then does not traverse the
    objects a run leaves (~0.4 CPU s after `tsdtm deploy`, docs/deployment.md). Called with an argv (the tests, a
    caller's process) nothing is frozen, so a caller's garbage is still collected."""
    import gc

    code = ("import gc, sys; sys.argv = ['tsdtm', 'geometry', '--help']; from tsdtm_drake.cli import main; rc = main(); "
            "print(rc, gc.get_freeze_count() > 0)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert p.stdout.strip().splitlines()[-1] == "0 True", p.stderr
    frozen = gc.get_freeze_count()
    assert main(["geometry", "--help"]) == 0
    assert gc.get_freeze_count() == frozen


def test_an_interrupt_while_loading_is_caught_in_process(monkeypatch, capsys):
    """A KeyboardInterrupt from the first thing main does (building the parser reads the package data) is the one line."""
    import tsdtm_drake.cli as cli  # main's module: the name it calls build_parser by

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["geometry"]) == 130
    assert capsys.readouterr().err == "tsdtm: interrupted\n"


def test_every_cli_module_imports_only_the_standard_library_at_the_top():
    """So that an interrupt while `tsdtm` starts is inside main, where it is handled: importing every module of the cli
    package loads no package module but the version, the error types and the cli package itself (no Drake, no NumPy)."""
    cli_modules = sorted(f"tsdtm_drake.cli.{f.stem}" for f in (ROOT / "tsdtm_drake" / "cli").glob("*.py") if f.stem != "__init__")
    assert len(cli_modules) > 1, cli_modules
    code = (f"import importlib, sys; [importlib.import_module(m) for m in {cli_modules!r}]; "
            "print(sorted(m for m in sys.modules if m.startswith(('tsdtm_drake', 'pydrake', 'numpy'))))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert p.stdout.strip() == str(sorted(["tsdtm_drake", "tsdtm_drake.cli", "tsdtm_drake.errors", *cli_modules])), p.stderr


# ---- help (issue 19, section 6) ---------------------------------------------------------------------------------------
def _subparsers():
    import argparse

    p = build_parser()
    (action,) = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    return p, action.choices


def test_every_command_is_in_the_top_help_and_every_option_in_its_own(capsys):
    parser, subs = _subparsers()
    assert run(["--help"]) == 0
    top = capsys.readouterr().out
    assert set(subs) == {"geometry", "sdf", "mobility", "animate", "deploy", "modal", "optimize-deployment", "report", "materials",
                         "thermal", "optimize-design", "reliability", "uncertainty", "compare"}
    assert all(f"    {name} " in top or f"    {name}\n" in top for name in subs)
    for name, sub in subs.items():
        assert run([name, "--help"]) == 0, name
        text = capsys.readouterr().out
        assert text.startswith(f"usage: tsdtm {name}")
        for a in sub._actions:
            assert all(o in text for o in a.option_strings), (name, a.option_strings)
            assert a.help is None or a.help == "==SUPPRESS==" or a.option_strings == ["-h", "--help"] or a.help.strip(), (name, a.dest)


def test_a_recording_command_prints_nothing_on_stderr(tmp_path):
    """Drake announces its Meshcat server on stderr (`INFO:drake:Meshcat listening for connections at ...`); nobody is
    meant to connect to it, so a recording command's stderr stays empty (a new process: the server is made once)."""
    p = subprocess.run([sys.executable, "-m", "tsdtm_drake.cli", "animate", "--units", "1", "-o", "a.html"], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), cwd=tmp_path, timeout=300)
    assert p.returncode == 0 and p.stderr == "" and (tmp_path / "a.html").is_file()


def test_leftovers_of_killed_runs_are_removed_by_the_next_run(tmp_path, monkeypatch, capsys):
    """A run killed outright (SIGKILL: no cleanup) leaves `.NAME.partial-PID-*`; the next run writing there removes
    those whose process is gone, beside a single file, beside a new folder and inside an existing one, and keeps a
    live run's and everything else."""
    monkeypatch.chdir(tmp_path)
    dead, live = "partial-999999999-abcdefgh", f"partial-{os.getpid()}-abcdefgh"
    (tmp_path / f".u.sdf.{dead}").write_text("half")
    (tmp_path / f".u.sdf.{live}").write_text("busy")
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / f".m.{dead}").mkdir()
    (tmp_path / f".m.{dead}").mkdir()
    (tmp_path / ".other.partial-1-x").write_text("not a leftover of these targets")
    assert run(["sdf", "--units", "1", "-o", "u.sdf"]) == 0
    assert run(["modal", "--units", "1", "--segments", "1", "--modes", "2", "--no-recording", "-o", "m"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.partial-1-x", f".u.sdf.{live}", "m", "u.sdf"]
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["mode_shapes.png", "modes.csv", "modes.json", "modes.md"]
