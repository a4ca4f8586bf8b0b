"""The report's progress: one line for all running sections (progress.py stages sent by the workers) and its ETA."""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from tsdtm_drake import progress


class PipeReporter(progress.Reporter):
    """In a worker: stage updates go to the parent as ("progress", section, line, eta s, final), at most every 0.5 s."""

    def __init__(self, send: Callable[[tuple], None], section: str) -> None:
        super().__init__(live=False)
        self.send, self.section, self._last = send, section, 0.0

    def show(self, st: progress.Stage, final: bool) -> None:
        now = time.perf_counter()
        if final or now - self._last >= 0.5:
            self._last = now
            self.send(("progress", self.section, st.line(), st.eta, final))

    def message(self, text: str) -> None:
        self.send(("progress", self.section, text, math.nan, True))


@dataclass
class _Running:
    start: float
    line: str = ""
    eta: float = math.nan


@dataclass
class Display:
    """The parent's view of the sections: a live line on a terminal (the running sections and the report's ETA), one line
    per finished section and a status line every heartbeat_s otherwise. The ETA is the registry's estimates (data),
    scaled by how fast the finished sections ran against theirs, and a running section's own stage ETA where longer."""

    reporter: progress.Reporter
    estimates: dict[str, float]
    workers: int
    running: dict[str, _Running] = field(default_factory=dict)
    pending: set[str] = field(default_factory=set)
    finished: int = 0
    ran: list[tuple[float, float]] = field(default_factory=list)  # (wall s, estimate s) of the sections run so far
    _beat: float = field(default_factory=time.perf_counter)
    _drawn: float = 0.0

    def __post_init__(self) -> None:
        self.pending = set(self.estimates)

    @property
    def n(self) -> int:
        return len(self.estimates)

    def speed(self) -> float:
        """Measured wall per estimated second (1 until a section has run)."""
        est = sum(e for _, e in self.ran)
        return sum(w for w, _ in self.ran) / est if est > 0 else 1.0

    def start(self, name: str) -> None:
        self.pending.discard(name)
        self.running[name] = _Running(time.perf_counter())

    def stage(self, name: str, line: str, eta: float) -> None:
        if name in self.running:
            r = self.running[name]
            r.line, r.eta = line, eta
        self.draw()

    def done(self, name: str, text: str, wall: float | None = None) -> None:
        self.pending.discard(name)
        self.running.pop(name, None)
        if wall is not None:
            self.ran.append((wall, self.estimates.get(name, 0.0)))
        self.finished += 1
        self.reporter.message(f"[{self.finished}/{self.n}] {text}")
        self.draw(force=True)

    def eta(self) -> tuple[float, bool]:
        """(remaining wall seconds, whether a running section is past its estimate with no ETA of its own: a lower bound)."""
        now, f = time.perf_counter(), self.speed()
        left, over = [], False
        for name, r in self.running.items():
            expected = f * self.estimates.get(name, 0.0) - (now - r.start)
            stage = r.eta if math.isfinite(r.eta) else 0.0
            over |= expected <= 0 and not math.isfinite(r.eta)
            left.append(max(expected, stage, 0.0))
        work = sum(left) + f * sum(self.estimates.get(n, 0.0) for n in self.pending)
        return max(max(left, default=0.0), work / max(1, self.workers)), over

    def line(self) -> str:
        now = time.perf_counter()
        parts = [(r.line if r.line.startswith(n) else f"{n}: {r.line}") if r.line else
                 f"{n}: {progress.fmt_seconds(now - r.start)} (estimate {progress.fmt_seconds(self.speed() * self.estimates.get(n, 0.0))})"
                 for n, r in self.running.items()]  # each part names its section (unit_deployment's stage is "deployment cycle")
        eta, over = self.eta()
        return " | ".join(parts) + f" | report ETA {'>' if over else '~'}{progress.fmt_seconds(eta)}"

    def draw(self, force: bool = False) -> None:
        """Terminal: redraw the live line (at most every min_interval_s). Log: the line at most every heartbeat_s."""
        if not self.running:
            return
        now = time.perf_counter()
        if not self.reporter.live:
            if now - self._beat >= self.reporter.heartbeat_s:
                self._beat = now
                self.reporter.message("  running: " + self.line())
            return
        if not force and now - self._drawn < self.reporter.min_interval_s:
            return
        self._drawn = now
        width = shutil.get_terminal_size((160, 20)).columns - 1
        self.reporter.stream.write("\r\x1b[2K" + f"[{self.finished}/{self.n}] {self.line()}"[:width])
        self.reporter.stream.flush()


class InlineReporter(progress.Reporter):
    """One worker (inline): stage lines go straight to the display."""

    def __init__(self, display: Display, section: str) -> None:
        super().__init__(stream=display.reporter.stream, live=display.reporter.live)
        self.display, self.section = display, section

    def show(self, st: progress.Stage, final: bool) -> None:
        self.display.stage(self.section, st.line(), st.eta)

    def message(self, text: str) -> None:
        self.display.stage(self.section, text, math.nan)
