"""The report under faults: a bad cache entry, a reused output folder, a failing or crashing section, a failed write,
SIGTERM and an early Ctrl-C. Small designs and quick sections only (seconds each)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tsdtm_drake import progress
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs import report
from tsdtm_drake.outputs.report import cache as report_cache
from tsdtm_drake.outputs.report.section import Section

report_registry = sys.modules["tsdtm_drake.outputs.report.registry"]  # the module (the package's `registry` is its function)
ROOT = Path(__file__).resolve().parent.parent
OPTS = report.ReportOptions(spec=RingSpec(units=3, aperture=12.0))
QUIET = progress.Silent()


def _tree(out: Path) -> dict[str, bytes]:
    """Every file under out (hidden ones too) by relative path."""
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def _entries(cache: Path) -> list[Path]:
    return [p for p in cache.iterdir() if not p.name.startswith(".")]


# ---- the cache ------------------------------------------------------------------------------------------------
def test_a_corrupted_cache_entry_is_recomputed_and_replaced(tmp_path: Path):
    """A cached file changed on disk (here: truncated JSON) fails its content hash: the section is recomputed, the
    published JSON is valid, and the entry is replaced by a good one (the next run takes it from the cache)."""
    out, cache = tmp_path / "out", tmp_path / "cache"
    report.run_report(out, OPTS, only="geometry", cache_dir=cache, workers=1, reporter=QUIET)
    good = _tree(out / "geometry")
    (entry,) = _entries(cache)
    cached = next((entry / "files" / "geometry").glob("*.json"))
    cached.write_text(cached.read_text()[:40])
    report.run_report(out, OPTS, only="geometry", cache_dir=cache, workers=1, reporter=QUIET)
    assert json.loads((out / "timings.json").read_text())["sections"]["geometry"]["source"] == "run"
    for p in (out / "geometry").glob("*.json"):
        json.loads(p.read_text())
    assert _tree(out / "geometry") == good
    report.run_report(out, OPTS, only="geometry", cache_dir=cache, workers=1, reporter=QUIET)
    assert json.loads((out / "timings.json").read_text())["sections"]["geometry"]["source"] == "cache"


def _forge(entry: Path, section: dict, files: dict[str, bytes]) -> None:
    """A cache entry as an attacker would write it: consistent hashes and digest, hostile paths."""
    for rel, data in files.items():
        p = entry / "files" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    hashes = {rel: hashlib.sha256(data).hexdigest() for rel, data in files.items()}
    digest = report_cache._digest(section, hashes)
    (entry / "section.json").write_text(json.dumps({"format": report_cache.FORMAT, "section": section, "files": hashes, "digest": digest}))


@pytest.mark.parametrize("hostile", ["../../escaped.txt", "/tmp/tsdtm-escaped-{pid}.txt", "geometry/../../escaped.txt"])
def test_a_cache_entry_cannot_make_the_report_write_outside_its_folder(tmp_path: Path, hostile: str):
    hostile = hostile.format(pid=os.getpid())
    out, cache = tmp_path / "a" / "out", tmp_path / "cache"
    key = report.cache_key(report.registry()["geometry"], OPTS)
    cache.mkdir()
    _forge(cache / key, {"title": "forged", "files": [hostile]}, {hostile.lstrip("/"): b"pwned\n"})
    report.run_report(out, OPTS, only="geometry", cache_dir=cache, workers=1, reporter=QUIET)
    assert json.loads((out / "timings.json").read_text())["sections"]["geometry"]["source"] == "run"
    assert not (tmp_path / "escaped.txt").exists() and not (tmp_path / "a" / "escaped.txt").exists()
    assert not Path(f"/tmp/tsdtm-escaped-{os.getpid()}.txt").exists()
    assert "forged" not in (out / "index.html").read_text()


def test_a_cache_entry_with_a_link_is_not_followed(tmp_path: Path):
    """A file of the entry that is a symbolic link (to anything readable) is a miss, with hashes that match."""
    out, cache = tmp_path / "out", tmp_path / "cache"
    secret = tmp_path / "secret.txt"
    secret.write_text("not for the report\n")
    key = report.cache_key(report.registry()["geometry"], OPTS)
    cache.mkdir()
    _forge(cache / key, {"title": "linked", "files": ["geometry/x.txt"]}, {"geometry/x.txt": secret.read_bytes()})
    (cache / key / "files" / "geometry" / "x.txt").unlink()
    (cache / key / "files" / "geometry" / "x.txt").symlink_to(secret)
    report.run_report(out, OPTS, only="geometry", cache_dir=cache, workers=1, reporter=QUIET)
    assert not (out / "geometry" / "x.txt").exists() and "linked" not in (out / "index.html").read_text()


@pytest.mark.parametrize("index", ["{not json", "[]", '{"format": 2}', "null"])
def test_a_corrupted_cache_index_is_a_miss_not_a_traceback(tmp_path: Path, index: str):
    out, cache = tmp_path / "out", tmp_path / "cache"
    report.run_report(out, OPTS, only="models", cache_dir=cache, workers=1, reporter=QUIET)
    (entry,) = _entries(cache)
    (entry / "section.json").write_text(index)
    report.run_report(out, OPTS, only="models", cache_dir=cache, workers=1, reporter=QUIET)
    assert json.loads((out / "timings.json").read_text())["sections"]["models"]["source"] == "run"
    assert json.loads((entry / "section.json").read_text())["format"] == report_cache.FORMAT  # replaced


# ---- a reused output folder -----------------------------------------------------------------------------------
def test_a_reused_output_folder_holds_only_the_new_report(tmp_path: Path):
    """A second report into the same folder replaces the first's own files (a section it does not run is gone, no file
    of the earlier design stays), keeps files that are not the report's, and every JSON names its design."""
    out = tmp_path / "out"
    report.run_report(out, OPTS, only="geometry,models", workers=1, reporter=QUIET)
    (out / "notes.txt").write_text("mine\n")
    other = report.ReportOptions(spec=RingSpec(units=4, aperture=12.0))
    report.run_report(out, other, only="geometry", workers=1, reporter=QUIET)
    assert sorted(p.name for p in out.iterdir()) == ["geometry", "index.html", "notes.txt", "report.md", "timings.json"]
    jsons = list(out.rglob("*.json"))
    assert jsons and not list((out / "geometry").glob("*_3u*"))
    for p in jsons:
        assert "12 m / 4 units" in json.loads(p.read_text())["design"], p


# ---- a failing or crashing section ----------------------------------------------------------------------------
def section_bad_input(out: Path, opts) -> Section:
    raise InputError("--frobnicate", "must be > 0, got -1")


def section_failed_solve(out: Path, opts) -> Section:
    raise SolveError("the closure did not converge")


def section_crash(out: Path, opts) -> Section:
    os._exit(9)  # a worker that dies (a segfault, the OOM killer) without an answer


@pytest.mark.parametrize("workers", [1, 2])
def test_an_error_in_one_section_is_that_sections_failure_only(tmp_path: Path, monkeypatch, workers: int):
    """InputError and SolveError (exceptions that ProcessPoolExecutor could not unpickle: one broke the pool) cross the
    process boundary by type and message; the other sections complete and are published; the run ends in a SolveError."""
    extra = [report_registry.ReportSection("bad_input", section_bad_input, estimate_s=1),
             report_registry.ReportSection("failed_solve", section_failed_solve, estimate_s=1)]
    monkeypatch.setattr(report_registry, "SECTIONS", [*report_registry.SECTIONS, *extra])
    out = tmp_path / "out"
    with pytest.raises(SolveError) as err:
        report.run_report(out, OPTS, only="bad_input,geometry,failed_solve,models", workers=workers, reporter=QUIET)
    assert "bad_input: InputError: --frobnicate: must be > 0" in str(err.value)
    assert "failed_solve: SolveError: the closure did not converge" in str(err.value)
    timings = json.loads((out / "timings.json").read_text())
    assert set(timings["sections"]) == {"geometry", "models"} and set(timings["failed"]) == {"bad_input", "failed_solve"}
    assert (out / "geometry").is_dir() and (out / "models").is_dir()


def test_a_worker_that_dies_fails_its_section_only(tmp_path: Path, monkeypatch):
    monkeypatch.setattr(report_registry, "SECTIONS", [*report_registry.SECTIONS,
                                                      report_registry.ReportSection("crash", section_crash, estimate_s=100)])
    out = tmp_path / "out"
    with pytest.raises(SolveError, match="crash: WorkerExit: the worker process ended with exit code 9"):
        report.run_report(out, OPTS, only="crash,geometry,models,mobility", workers=2, reporter=QUIET)
    assert set(json.loads((out / "timings.json").read_text())["sections"]) == {"geometry", "models", "mobility"}


# ---- a failed write -------------------------------------------------------------------------------------------
def _cli(args: list[str], **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "tsdtm_drake.cli", "report", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, **kw)


def _file_size_limit(limit: int):
    def set_limit() -> None:
        import resource

        signal.signal(signal.SIGINT, signal.SIG_DFL)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # Python ignores SIGXFSZ: a write past it is EFBIG

    return set_limit


@pytest.mark.parametrize(("only", "limit", "workers"), [("geometry,figures", 100_000, "1"), ("geometry,figures", 100_000, "2"),
                                                      ("geometry", 30_000, "2")])
def test_a_failed_write_leaves_the_previous_report_and_no_temporary_file(tmp_path: Path, only: str, limit: int, workers: str):
    """A file-size limit (as a full disk): a figure exceeds it (in a section), or only the index (44 kB; while the report
    is put together). One line, exit 4 (a failed write), the previous report byte for byte, and nothing else in the
    folder (no staging folder, no temporary file)."""
    out = tmp_path / "out"
    report.run_report(out, OPTS, only="geometry", workers=1, reporter=QUIET)
    before = _tree(out)
    assert max(len(b) for p, b in before.items() if p.startswith("geometry/")) < limit  # the sections' tables fit
    proc = _cli(["--units", "3", "--aperture", "12", "--only", only, "--workers", workers, "--quiet", "-o", str(out)],
                preexec_fn=_file_size_limit(limit), cwd=tmp_path)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 4, stderr
    assert len(stderr.strip().splitlines()) == 1 and stderr.startswith("tsdtm: error: --output: cannot write"), stderr
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


# ---- signals --------------------------------------------------------------------------------------------------
def _session_processes(sid: int) -> list[int]:
    """The processes of a session (the report and its workers run in one of their own)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] != "Z":
                pids.append(int(d.name))
    return pids


def _workers_of(pid: int) -> list[int]:
    """Spawned worker processes whose parent is pid."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                cmd = (d / "cmdline").read_bytes()
            except OSError:
                continue
            if ppid == pid and b"spawn_main" in cmd:
                out.append(int(d.name))
    return out


def _wait(cond, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, f"timed out waiting for {what}"
        time.sleep(0.05)


def _importing(pid: int) -> bool:
    """The process has loaded numpy: it is inside its imports (Python's own start-up is over, its SIGINT handler set)."""
    try:
        return "numpy" in (Path("/proc") / str(pid) / "maps").read_text()
    except OSError:
        return False


def _start_report(tmp_path: Path, out: Path) -> subprocess.Popen:
    """The modal section of a 3-unit ring (a minute) beside mobility: two workers busy for long enough; returns once
    both workers are importing the package."""
    proc = _cli(["--units", "3", "--only", "modal,mobility", "--quiet", "-o", str(out)], cwd=tmp_path, start_new_session=True,
                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _wait(lambda: sum(map(_importing, _workers_of(proc.pid))) >= 2 or proc.poll() is not None, 120, "two worker processes importing")
    assert proc.poll() is None, proc.communicate()
    return proc


@pytest.mark.parametrize("moment", ["starting", "running"])
def test_sigterm_ends_the_workers_and_leaves_nothing(tmp_path: Path, moment: str):
    """SIGTERM to the report alone (as `kill PID` sends it), while its workers start or run: one line, no traceback, no
    process of the report left (no orphaned worker), no staging folder, no output folder (the run made it)."""
    out = tmp_path / "rep"
    proc = _start_report(tmp_path, out)
    if moment == "running":
        _wait(lambda: any((out / f".staging-{proc.pid}").glob("*")) or proc.poll() is not None, 120, "a section writing")
    os.kill(proc.pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr  # main() maps SIGTERM to its own status and line
    assert stderr.strip().splitlines() == ["tsdtm: terminated"] and "Traceback" not in stdout, stderr
    _wait(lambda: not _session_processes(proc.pid), 30, "the workers to end")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_ctrl_c_while_the_workers_start_prints_no_worker_traceback(tmp_path: Path):
    """Ctrl-C to the whole process group as soon as the workers exist (they are still importing): the one line only."""
    out = tmp_path / "rep"
    proc = _start_report(tmp_path, out)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["tsdtm: interrupted"], stderr
    _wait(lambda: not _session_processes(proc.pid), 30, "the workers to end")
    assert not out.exists()


def test_leftovers_of_a_killed_run_are_removed(tmp_path: Path):
    dead = subprocess.Popen(["true"])
    dead.wait()
    out, cache = tmp_path / "out", tmp_path / "cache"
    for d in (out / f".staging-{dead.pid}" / "modal", out / f".old-{dead.pid}" / "geometry", cache / f".tmp-{dead.pid}-abc" / "files"):
        d.mkdir(parents=True)
        (d / "x.csv").write_text("1\n")
    live = out / f".staging-{os.getpid()}x"  # not a run's name: left alone
    live.mkdir()
    report.run_report(out, OPTS, only="models", cache_dir=cache, workers=1, reporter=QUIET)
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [live.name]
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]
