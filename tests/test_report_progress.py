"""The report's progress: one source for its run-time estimates, and an ETA that moves."""

from __future__ import annotations

import io
import math
import re
import subprocess
import sys
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.outputs.report import estimate_wall_s, registry, select
from tsdtm_drake.outputs.report.display import Display
from tsdtm_drake.outputs.report.registry import report_data, schedule

ROOT = Path(__file__).resolve().parent.parent


def _display(estimates: dict[str, float], workers: int) -> Display:
    return Display(progress.Reporter(io.StringIO(), live=False), estimates, workers)


def test_the_eta_follows_the_machines_speed_and_the_sections_own_progress():
    d = _display({"a": 10.0, "b": 100.0, "c": 100.0}, workers=1)
    d.start("a")
    d.running["a"].start -= 20.0  # a took twice its estimate
    d.done("a", "a: done", wall=20.0)
    assert d.speed() == 2.0
    eta, over = d.eta()
    assert math.isclose(eta, 400.0, rel_tol=1e-3) and not over  # b and c, each 100 s estimated, at half the speed
    d.start("b")
    d.running["b"].start -= 150.0  # 150 s into its (scaled) 200 s
    eta, _ = d.eta()
    assert math.isclose(eta, 250.0, rel_tol=1e-3)
    d.running["b"].start -= 100.0  # now past its scaled estimate, with no ETA of its own: the ETA is a lower bound
    eta, over = d.eta()
    assert over and math.isclose(eta, 200.0, rel_tol=1e-3) and "report ETA >" in d.line()
    d.stage("b", "modal: [####    ] 10/20 solve, 4 min 10 s, ETA 4 min 10 s", 250.0)  # its own stage knows better
    eta, over = d.eta()
    assert not over and math.isclose(eta, 450.0, rel_tol=1e-3) and "report ETA ~7 min 30 s" in d.line()


def test_the_eta_shares_the_work_among_the_workers():
    d = _display({"a": 100.0, "b": 100.0, "c": 100.0, "d": 100.0}, workers=2)
    assert math.isclose(d.eta()[0], 200.0, rel_tol=1e-9)
    d.start("a")
    d.running["a"].start -= 50.0
    assert math.isclose(d.eta()[0], (50.0 + 300.0) / 2, rel_tol=1e-3)


def test_one_source_for_the_reports_run_time_estimate():
    """--help states the estimate that the run's first line and ETA use: data/report.json through the runner's schedule;
    the schedule on one worker is the sum of the estimates (plus one start-up), and more workers never take longer."""
    entries = select(None)
    total = sum(e.estimate for e in entries)
    assert math.isclose(schedule(entries, 1), total + report_data()["startup_s"], rel_tol=1e-12)
    assert schedule(entries, 3) <= schedule(entries, 2) <= schedule(entries, 1)
    assert set(report_data()["estimate_s"]) == set(registry())
    text = progress.fmt_seconds(estimate_wall_s())
    help_text = subprocess.run([sys.executable, "-m", "tsdtm_drake.cli", "report", "--help"], capture_output=True, text=True, cwd=ROOT,
                               check=True).stdout
    assert f"about {text} wall" in re.sub(r"\s+", " ", help_text)
