"""Progress of long stages with an ETA: simulated / total time for simulations, step k of n for sweeps.

Base module (any stage may import it; nothing happens at import). Library code asks for the active reporter and
opens a stage on it::

    from tsdtm_drake import progress

    with progress.current().stage("hinge sweep", total=7, unit="solve") as st:
        for k in values:
            ...
            st.advance(note=f"k_h = {k:.0e}")

Code deep inside a study that should not know who shows its steps calls `progress.note("k_h = 1e4: f1 0.1 Hz")`:
one step of the innermost stage open on the current reporter, with that note (the stage's estimated total grows
if needed), or a message line when no stage is open.

The default reporter is silent, so library calls print nothing unless a caller installs one (the CLI and the
report do, with `using`). On a terminal the stage is one live line redrawn in place; otherwise one line per stage
when it ends (plus, for a stage still running, a line every `heartbeat_s`, so a log shows it has not hung).
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TextIO


def fmt_seconds(s: float) -> str:
    """'42 s', '3 min 05 s', '1 h 02 min'."""
    if s != s or s < 0:  # NaN or negative: unknown
        return "?"
    s = round(s)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


@dataclass
class Stage:
    """One running stage: `done` of `total` (None: unknown; an estimate grows to `done` if done passes it) in `unit`s;
    ETA from the rate so far."""

    name: str
    total: float | None = None
    unit: str = "step"
    done: float = 0.0
    note: str = ""
    started: float = field(default_factory=time.perf_counter)
    _sink: Callable[[Stage, bool], None] | None = None

    def update(self, done: float, total: float | None = None, note: str | None = None) -> None:
        """done so far (and the total, where it is known better now). A total that was an estimate grows with done:
        the line never shows more done than the total."""
        self.done = float(done)
        if total is not None:
            self.total = float(total)
        if self.total is not None and self.done > self.total:
            self.total = self.done
        if note is not None:
            self.note = note
        if self._sink is not None:
            self._sink(self, False)

    def advance(self, by: float = 1.0, note: str | None = None) -> None:
        self.update(self.done + by, note=note)

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    @property
    def fraction(self) -> float | None:
        if not self.total:
            return None
        return min(1.0, max(0.0, self.done / self.total))

    @property
    def eta(self) -> float:
        """Remaining wall seconds at the rate so far (NaN until something is done)."""
        f = self.fraction
        if f is None or f <= 0:
            return float("nan")
        return self.elapsed * (1.0 - f) / f

    def line(self, width: int = 24) -> str:
        f = self.fraction
        unit = f" {self.unit}" if self.unit else ""
        if f is None:
            count = f"{self.done:g}{unit}"
            bar = ""
        else:
            count = f"{self.done:.4g}/{self.total:.4g}{unit}"
            bar = "[" + "#" * int(width * f) + " " * (width - int(width * f)) + "] "
        eta = f", ETA {fmt_seconds(self.eta)}" if f is not None and f < 1 else ""
        note = f"  {self.note}" if self.note else ""
        return f"{self.name}: {bar}{count}, {fmt_seconds(self.elapsed)}{eta}{note}"


class Reporter:
    """Writes stages to `stream` (default stderr): live on a terminal, one line per stage otherwise."""

    def __init__(self, stream: TextIO | None = None, live: bool | None = None, min_interval_s: float = 0.25,
                 heartbeat_s: float = 30.0) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.live = bool(getattr(self.stream, "isatty", lambda: False)()) if live is None else live
        self.min_interval_s, self.heartbeat_s = min_interval_s, heartbeat_s
        self._last_draw = 0.0
        self._last_beat: dict[int, float] = {}
        self.open_stages: list[Stage] = []  # innermost last

    @contextlib.contextmanager
    def stage(self, name: str, total: float | None = None, unit: str = "step") -> Iterator[Stage]:
        st = Stage(name, total, unit, _sink=self.show)
        self.open_stages.append(st)
        try:
            yield st
        except BaseException:  # a failed or interrupted stage is not "done": end a live line, say nothing else
            self._last_beat.pop(id(st), None)
            if self.live:
                self.stream.write("\n")
                self.stream.flush()
            raise
        finally:
            self.open_stages.remove(st)
        self.show(st, True)

    def show(self, st: Stage, final: bool) -> None:
        now = time.perf_counter()
        if self.live:
            if final or now - self._last_draw >= self.min_interval_s:
                self._last_draw = now
                self.stream.write("\r\x1b[2K" + st.line() + ("\n" if final else ""))
                self.stream.flush()
            return
        key = id(st)
        if final:
            self._last_beat.pop(key, None)
            self.stream.write(f"{st.name}: done in {fmt_seconds(st.elapsed)}" + (f" ({st.note})" if st.note else "") + "\n")
            self.stream.flush()
        elif now - self._last_beat.setdefault(key, st.started) >= self.heartbeat_s:
            self._last_beat[key] = now
            self.stream.write(st.line() + "\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        """A one-off line (e.g. a summary), never overwritten by a live bar."""
        self.stream.write(("\r\x1b[2K" if self.live else "") + text + "\n")
        self.stream.flush()


class Silent(Reporter):
    """The default: stages are tracked (so callers may read them) but nothing is written."""

    def __init__(self) -> None:
        super().__init__(stream=sys.stderr, live=False)

    def show(self, st: Stage, final: bool) -> None:
        pass

    def message(self, text: str) -> None:
        pass


_active: list[Reporter] = []


def current() -> Reporter:
    """The reporter installed by the innermost `using`, else a silent one."""
    return _active[-1] if _active else Silent()


def note(text: str) -> None:
    """One step of the current reporter's innermost open stage, noted `text`; a message line when none is open."""
    rep = current()
    if rep.open_stages:
        rep.open_stages[-1].advance(note=text)  # an estimated total grows with what is done (Stage.update)
    else:
        rep.message(text)


def install(reporter: Reporter) -> Reporter:
    """`reporter` for the rest of the process (a script's top level; library code uses `using`)."""
    _active.append(reporter)
    return reporter


@contextlib.contextmanager
def using(reporter: Reporter) -> Iterator[Reporter]:
    _active.append(reporter)
    try:
        yield reporter
    finally:
        _active.remove(reporter)
