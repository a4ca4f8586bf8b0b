"""The report: its sections produce their files, the index links only files that exist, the cache reuses a section."""

import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from tsdtm_drake import progress
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs import report


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.links += [a[k] for k in ("href", "src") if k in a]
        if "id" in a:
            self.ids.add(a["id"])


def _check_index(out: Path) -> _Links:
    p = _Links()
    p.feed((out / "index.html").read_text())
    assert p.links
    for link in p.links:
        if link.startswith("#"):
            assert link[1:] in p.ids, link
        else:
            assert (out / link).is_file() and (out / link).stat().st_size > 0, link
    return p


def test_deployment_section_on_one_unit(tmp_path: Path):
    sec = report.section_deployment(tmp_path, report.ReportOptions(spec=RingSpec(units=1)))
    assert sec.tables and sec.images and sec.recordings
    text = Path(sec.tables[0]).read_text()
    assert "paper (SolidWorks)" in text and "kinematic cross-check" in text and "25 m / 1 unit" in text
    for p in sec.images + sec.recordings + sec.files:
        assert Path(p).stat().st_size > 0
    html = report.index_html(tmp_path, [sec], {"sections": {}}, RingSpec(units=1))
    assert "deployment_history.png" in html and "deployment.html" in html and "<figcaption>" in html


def test_modal_section_on_a_small_ring_without_the_default_cases(tmp_path: Path):
    """A 3-unit ring, only without-links and only free-free: the 1-DoF comparison (with links, cantilevered)
    must still be computed (the old section bound it inside the variant/boundary loop: NameError here),
    titles follow the spec, and no paper value is shown for a ring the paper did not analyse."""
    from tsdtm_drake.structure.studies import ModalStudyPlan, modal_study

    plan = ModalStudyPlan(spec=RingSpec(units=3), variants=("without-links",), boundaries=("free",), n_modes=3, segments=1,
                          convergence_ks=(1, 2), apertures=(25.0,), hinge_values=(1e4,), sections=(), check_fe=False)
    study = modal_study(plan)
    assert study.toy.multibody_f1_hz > 0 and study.toy_variant == "without-links"
    sec = report.write_modal_section(study, tmp_path, recording=False)
    for p in sec.tables + sec.images + sec.files:
        assert Path(p).stat().st_size > 0
    text = "\n".join(Path(t).read_text() for t in sec.tables)
    assert "25 m / 3 units, without-links, free" in text and "12 units" not in text
    assert "1-DoF energy model" in text and "What would give the paper's" not in text
    html = report.index_html(tmp_path, [sec], {"sections": {}}, RingSpec(units=3))
    assert "one_dof_model.json" in html and "modes_without-links_free.csv" in html
    assert sec.designs["modes_without-links_free.json"].startswith("25 m / 3 units, without-links,")  # recorded in that JSON


def test_report_on_a_small_design_links_resolve_and_the_cache_reuses_sections(tmp_path: Path):
    """3 units, cheap sections, two worker processes: every href/src of the index is a file that exists (or an anchor
    on the page); every title names the design; a second run with the cache takes every section from it, faster,
    with byte-identical files; another design misses the cache."""
    opts = report.ReportOptions(spec=RingSpec(units=3, aperture=12.0))
    out, cache = tmp_path / "out", tmp_path / "cache"
    quiet = progress.Silent()
    report.run_report(out, opts, only="geometry,models,recording", cache_dir=cache, workers=2, reporter=quiet)
    links = _check_index(out)
    assert any(link.endswith(".sdf") for link in links.links) and any(link.endswith(".md") or link.endswith(".csv") for link in links.links)
    assert any(link.endswith(".html") and link.startswith("recordings/") for link in links.links)
    html = (out / "index.html").read_text()
    assert "Aamir" in html and "Deployment Dynamics and Optimization" in html and "12 m / 3 units" in html
    assert all("12 m / 3 units" in h for h in re.findall(r"<h2 id='s\d[^>]*>(.*?)</h2>", html))
    assert not list(out.glob(".staging-*"))
    first = json.loads((out / "timings.json").read_text())
    files = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.parent != out}
    assert {v["source"] for v in first["sections"].values()} == {"run"}

    report.run_report(out, opts, only="geometry,models,recording", cache_dir=cache, workers=2, reporter=quiet)
    second = json.loads((out / "timings.json").read_text())
    assert {v["source"] for v in second["sections"].values()} == {"cache"}
    assert second["total_wall_s"] < first["total_wall_s"]
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.parent != out} == files
    _check_index(out)

    entry = report.registry()["geometry"]
    other = report.ReportOptions(spec=RingSpec(units=4, aperture=12.0))
    assert report.cache_key(entry, other) != report.cache_key(entry, opts)
    # an option group the section does not use leaves its key alone
    assert report.cache_key(entry, report.ReportOptions(spec=opts.spec, modes=3)) == report.cache_key(entry, opts)


def test_unknown_section_names_the_parameter():
    with pytest.raises(InputError, match="--only.*nope"):
        report.select("geometry,nope")


def test_progress_eta_from_the_rate_so_far():
    st = progress.Stage("sweep", total=10)
    st.started -= 4.0  # 4 s in, 2 of 10 done: 16 s to go
    st.update(2)
    assert st.eta == pytest.approx(16.0, rel=0.01)
    assert "2/10" in st.line() and "ETA 16 s" in st.line()


def _terminal_sigint() -> None:
    """In the child: SIGINT as a terminal's process has it. A shell's background job (`cmd &`, nohup) starts with
    SIGINT ignored, which the child would inherit, and Python then installs no KeyboardInterrupt handler."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_a_report_leaves_nothing(tmp_path: Path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while a report's workers run: one line
    'tsdtm: interrupted', exit 130, no traceback from the parent or a worker, and no output folder (the run made it).

    Waits on observable state, not on a clock, so a loaded machine only makes it slower: both spawned workers have
    finished their start-up (they ignore SIGINT from then on, /proc/PID/status SigIgn) and the mobility worker is
    inside its section (it has made its folder in the staging folder); the modal section takes minutes after that."""
    import os
    import signal
    import subprocess
    import sys
    import time

    if not Path("/proc/self/status").is_file():
        pytest.skip("reads worker state from /proc (Linux)")
    out = tmp_path / "rep"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    proc = subprocess.Popen([sys.executable, "-m", "tsdtm_drake.cli", "report", "--units", "3", "--only", "modal,mobility", "--workers", "2",
                             "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
                            start_new_session=True, preexec_fn=_terminal_sigint)

    def workers_ignoring_sigint() -> int:
        n = 0
        for status in Path("/proc").glob("[0-9]*/status"):
            try:
                fields = dict(line.split(":\t", 1) for line in status.read_text().splitlines() if ":\t" in line)
                cmd = (status.parent / "cmdline").read_bytes()
            except OSError:  # the process ended meanwhile
                continue
            if int(fields.get("PPid", "0")) == proc.pid and b"spawn_main" in cmd and int(fields.get("SigIgn", "0"), 16) & (1 << (signal.SIGINT - 1)):
                n += 1
        return n

    deadline = time.monotonic() + 600  # a bound for a stuck run only; the wait ends when the state is reached
    while proc.poll() is None and time.monotonic() < deadline:
        if workers_ignoring_sigint() == 2 and any(out.glob(".staging-*/mobility")):
            break
        time.sleep(0.05)  # polling interval of the state above, not a synchronisation
    assert proc.poll() is None, f"the report ended before it could be interrupted: {proc.communicate()[1]}"
    assert workers_ignoring_sigint() == 2 and any(out.glob(".staging-*/mobility")), "the workers never started"
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "tsdtm: interrupted"
    assert "Traceback" not in stderr + stdout and "Error" not in stderr, stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []
