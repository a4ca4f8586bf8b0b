"""The report's sections: one registry entry each (name, function, cost, the option groups it uses, what it reads).

Adding a capability to the report is one entry::

    SECTIONS.append(ReportSection("materials", section_materials, cost="minutes", uses=("design",)))

`uses` names the option groups of ReportOptions the section depends on (its cache key). The run-time estimates come
from one place, data/report.json `estimate_s` (CPU seconds per section on the default ring): the order of the work
(longest chain first), the progress line's ETA and the `--help` estimate (`estimate_wall_s`) all read it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from tsdtm_drake.config import data_root
from tsdtm_drake.errors import InputError
from tsdtm_drake.outputs.report.options import ReportOptions
from tsdtm_drake.outputs.report.section import Section
from tsdtm_drake.outputs.report.sections.basic import section_figures, section_geometry, section_mobility, section_models, section_recording
from tsdtm_drake.outputs.report.sections.deployment import section_deployment, section_unit_deployment
from tsdtm_drake.outputs.report.sections.design import section_design
from tsdtm_drake.outputs.report.sections.families import section_families
from tsdtm_drake.outputs.report.sections.materials import section_materials
from tsdtm_drake.outputs.report.sections.modal import section_modal
from tsdtm_drake.outputs.report.sections.reliability import section_reliability
from tsdtm_drake.outputs.report.sections.trajopt import section_trajopt
from tsdtm_drake.outputs.report.sections.uncertainty import section_uncertainty


@cache
def report_data() -> dict:
    """data/report.json: default workers and the per-section estimates."""
    return json.loads((data_root() / "report.json").read_text(encoding="utf-8"))


@dataclass(frozen=True)
class ReportSection:
    """One registry entry: `run(out, opts) -> Section`; cost 'seconds' | 'minutes'; the option groups it `uses`;
    `after`: sections whose files this one reads (run first when selected, part of its cache key)."""

    name: str
    run: Callable[[Path, ReportOptions], Section]
    cost: str = "seconds"
    uses: tuple[str, ...] = ("design",)
    after: tuple[str, ...] = ()
    estimate_s: float | None = None  # None: data/report.json
    any_family: bool = False  # runs on a design of any ring family (--family); False: the TSDTM's only

    @property
    def estimate(self) -> float:
        """CPU seconds on the default ring (data/report.json unless the entry gives its own)."""
        if self.estimate_s is not None:
            return float(self.estimate_s)
        d = report_data()
        return float(d["estimate_s"].get(self.name, d["unknown_estimate_s"]))


SECTIONS: list[ReportSection] = [
    ReportSection("geometry", section_geometry, "seconds", ("design",)),
    ReportSection("mobility", section_mobility, "seconds", ("design",), any_family=True),
    ReportSection("models", section_models, "seconds", ("design",), any_family=True),
    ReportSection("figures", section_figures, "seconds", ("design",), any_family=True),
    ReportSection("recording", section_recording, "seconds", ("design",), any_family=True),
    ReportSection("modal", section_modal, "minutes", ("design", "modal", "recordings")),
    ReportSection("unit_deployment", section_unit_deployment, "minutes", ("design", "deployment", "recordings"), any_family=True),
    ReportSection("deployment", section_deployment, "minutes", ("design", "deployment", "recordings")),
    ReportSection("materials", section_materials, "minutes", ("design",), after=("unit_deployment",)),
    ReportSection("trajopt", section_trajopt, "seconds", ("design",), after=("unit_deployment",)),
    ReportSection("design", section_design, "minutes", ("design",)),
    ReportSection("reliability", section_reliability, "minutes", ("design",)),
    ReportSection("uncertainty", section_uncertainty, "minutes", ("design",)),
    ReportSection("families", section_families, "minutes", ("design", "modal", "deployment"), any_family=True),
]


def registry() -> dict[str, ReportSection]:
    """SECTIONS by name."""
    return {s.name: s for s in SECTIONS}


def select(only: str | list[str] | None) -> list[ReportSection]:
    """The sections to run, in registry order: all, or those named in `only` ('modal,deployment')."""
    reg = registry()
    if not only:
        return list(reg.values())
    names = [n.strip() for n in (only.split(",") if isinstance(only, str) else only) if n.strip()]
    unknown = [n for n in names if n not in reg]
    if unknown or not names:
        raise InputError("--only", f"unknown section(s) {', '.join(unknown) or '(none given)'} (known: {', '.join(reg)})")
    return [reg[n] for n in reg if n in names]


def for_family(only: str | list[str] | None, family: str, default_family: str) -> str | list[str] | None:
    """The sections a report on a design of `family` runs: `only` as given for the default family; for another, those
    marked any_family (all of them when `only` is None), refusing a section that runs on the TSDTM only."""
    if family == default_family:
        return only
    chosen = select(only)
    bad = [e.name for e in chosen if not e.any_family]
    if only and bad:
        ok = ", ".join(e.name for e in SECTIONS if e.any_family)
        raise InputError("--only", f"section(s) {', '.join(bad)} run on the {default_family} only, not with --family {family} (these do: {ok})")
    return [e.name for e in chosen if e.any_family]


def work_order(entries: list[ReportSection]) -> list[ReportSection]:
    """Longest chain first (a section's estimate plus the longest chain of the selected sections that wait for it):
    on few workers the shortest makespan, and a section others read starts early."""
    names = {e.name for e in entries}

    @cache
    def chain(name: str) -> float:
        waiting = [e for e in entries if name in e.after]
        return next(e for e in entries if e.name == name).estimate + max((chain(e.name) for e in waiting), default=0.0)

    return sorted(entries, key=lambda e: (-chain(e.name), e.name)) if names else []


def ready(e: ReportSection, done: set[str], names: set[str]) -> bool:
    """All the selected sections e reads have finished."""
    return all(d not in names or d in done for d in e.after)


def schedule(entries: list[ReportSection], workers: int, estimates: dict[str, float] | None = None) -> float:
    """The makespan, in estimated seconds, of the runner's schedule (work_order, a free worker takes the first ready
    section) on `workers`, each paying data/report.json startup_s once."""
    est = {e.name: e.estimate for e in entries} | (estimates or {})
    names, left, done = {e.name for e in entries}, work_order(entries), set()
    free = [float(report_data()["startup_s"])] * max(1, min(workers, len(entries) or 1))
    finish: dict[str, float] = {}
    while left:
        free.sort()
        t = free[0]
        for name in [n for n, f in finish.items() if f <= t]:
            done.add(name)
        nxt = next((e for e in left if ready(e, done, names)), None)
        if nxt is None:  # wait for the next section to finish
            free[0] = min((f for n, f in finish.items() if n not in done), default=t)
            if free[0] == t:
                nxt = left[0]  # a dependency that cannot be met: run in order
            else:
                continue
        left.remove(nxt)
        finish[nxt.name] = t + est[nxt.name]
        free[0] = finish[nxt.name]
    return max(finish.values(), default=0.0)


def estimate_wall_s(only: str | list[str] | None = None, workers: int | None = None) -> float:
    """Estimated wall seconds of a report on the default ring (the --help text and the README table)."""
    return schedule(select(only), int(report_data()["workers"]) if workers is None else workers)
