"""Running a report: the sections in worker processes (or inline), their progress on one line, the result put in place.

How a report is written (atomic as a whole, index last):
- leftovers of earlier runs that were killed (`.staging-<pid>`, `.old-<pid>` in OUT, `.tmp-<pid>-*` in the cache) whose
  process is gone are removed;
- every section writes into a staging folder `OUT/.staging-<pid>/`; the sections run in `workers` processes of our own
  (spawned, one BLAS thread each), longest chain first; a section taken from the cache is copied in instead;
- each section's failure (an exception of any type, or its worker ending) is that section's alone: it crosses the
  process boundary as its type name and message, the other sections complete, the index lists it, and the run ends with
  a SolveError naming it. A failed write of the output (disk full, a file-size limit) ends the run at once instead;
- timings.json, report.md and index.html are written into staging too, then publish.swap_in replaces the previous
  report's own entries by the new ones (index last): OUT holds the previous report or the new one, never a mix;
- Ctrl-C or SIGTERM (handled like Ctrl-C while a report runs, unless the caller installed its own handler) ends the
  workers and removes the staging folder. Workers ignore SIGINT from their first instruction (spawned while the parent
  ignores it, a disposition exec keeps), so a Ctrl-C to the process group prints nothing from them, and a worker ends
  itself when the parent dies.

Every JSON a section writes records the design it is about (key `design`, or `design_label` beside a `design` of its own).
"""

from __future__ import annotations

import contextlib
import errno
import json
import multiprocessing as mp
import multiprocessing.connection
import os
import shutil
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.errors import InputError, OutputError, SolveError
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs.io import check_output_dir, ensure_dir, json_text, remove_dead, run_name, write_text
from tsdtm_drake.outputs.report import cache as section_cache
from tsdtm_drake.outputs.report.display import Display, InlineReporter, PipeReporter
from tsdtm_drake.outputs.report.options import ReportOptions, design_label
from tsdtm_drake.outputs.report.publish import ASIDE, previous_outputs, swap_in, write_index
from tsdtm_drake.outputs.report.registry import ReportSection, ready, registry, report_data, schedule, select, work_order
from tsdtm_drake.outputs.report.section import Section

STAGING = ".staging-"  # the folder the sections write into (io.run_name: .staging-<pid>)

OUTPUT_ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS)


# ---- one section ------------------------------------------------------------------------------------------------
def stamp_design(sec: Section) -> list[Path]:
    """Record the design in every JSON file the section wrote (the file's own, else the section's; a list becomes
    {"design": ..., "rows": [...]}). Only a file whose text changes is rewritten, atomically (io.write_text); returns
    those."""
    out = []
    for p in sec.paths():
        if Path(p).suffix != ".json":
            continue
        design = sec.design_of(p, sec.design)
        old = Path(p).read_text(encoding="utf-8")
        obj = json.loads(old)
        if isinstance(obj, dict):
            key = "design_label" if "design" in obj and obj["design"] != design else "design"
            obj = {key: design, **{k: v for k, v in obj.items() if k != key}}
        else:
            obj = {"design": design, "rows": obj}
        new = json_text(obj, indent=2) + "\n"  # write_json's text
        if new != old:
            out.append(write_text(p, new))
    return out


def _is_output_failure(exc: BaseException) -> bool:
    """A failed write of the report's files (not the section's own fault)."""
    if isinstance(exc, OutputError):
        return True
    return isinstance(exc, OSError) and exc.errno in OUTPUT_ERRNOS


def run_section(entry: ReportSection, staging: Path, opts: ReportOptions, reporter: progress.Reporter) -> tuple:
    """("done", name, Section, wall s, CPU s) or ("failed", name, {type, message, output}): plain values that cross a
    process boundary whatever the exception was."""
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        with progress.using(reporter):
            sec = entry.run(staging, opts)
        sec.design = sec.design or design_label(opts.spec)
        stamp_design(sec)
    except Exception as exc:  # the section's failure, not the run's
        return ("failed", entry.name, {"type": type(exc).__name__, "message": str(exc), "output": _is_output_failure(exc)})
    return ("done", entry.name, sec, time.perf_counter() - w0, time.process_time() - c0)


# ---- worker processes -------------------------------------------------------------------------------------------
def _die_with_parent(lifeline) -> None:
    """Block on the lifeline (the parent holds its other end): EOF means the parent is gone, so is this worker."""
    try:
        lifeline.recv()
    except (EOFError, OSError):
        pass
    os._exit(1)


def _worker_main(conn, lifeline, blas_threads: int) -> None:
    """A worker: run the sections the parent sends until it sends None."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent alone handles Ctrl-C (it reaches the whole process group)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    threading.Thread(target=_die_with_parent, args=(lifeline,), daemon=True).start()
    # The sections run in parallel processes, one per core: a multi-threaded BLAS in each oversubscribes the cores, and
    # OpenBLAS's spinning threads then slow the sparse eigensolves several-fold.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(blas_threads)
    from threadpoolctl import threadpool_limits

    threadpool_limits(blas_threads)
    os.environ.setdefault("MPLBACKEND", "Agg")
    lock = threading.Lock()

    def send(msg: tuple) -> None:
        with lock:
            conn.send(msg)

    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        entry, staging, opts = task
        send(run_section(entry, staging, opts, PipeReporter(send, entry.name)))


@contextlib.contextmanager
def _sigint_ignored_by_the_child() -> Iterator[None]:
    """SIGINT ignored while a worker is spawned: an ignored disposition survives exec, so the new interpreter installs no
    KeyboardInterrupt handler and a Ctrl-C while it unpickles its task (importing the package) prints no traceback. A
    blocked mask would not do: multiprocessing's spawn (_posixsubprocess) starts the child, and leaves the parent, with
    an empty mask. A Ctrl-C to the parent within those milliseconds is lost (the next one is not)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@dataclass
class _Worker:
    proc: mp.process.BaseProcess
    conn: multiprocessing.connection.Connection
    lifeline: multiprocessing.connection.Connection
    task: str | None = None

    @classmethod
    def start(cls, ctx, blas_threads: int, pool: list[_Worker]) -> _Worker:
        """Start a worker and add it to pool (before a Ctrl-C held back meanwhile is delivered: the pool ends it)."""
        conn, child = ctx.Pipe()
        life_r, life_w = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_worker_main, args=(child, life_r, blas_threads), daemon=True, name="tsdtm-report-worker")
        with _sigint_ignored_by_the_child():
            proc.start()
            child.close()
            life_r.close()
            pool.append(cls(proc, conn, life_w))
        return pool[-1]

    def end(self, now: bool) -> None:
        """Stop the process (at once, or after its current task) and close the pipes."""
        if not now and self.proc.is_alive():
            with contextlib.suppress(OSError):
                self.conn.send(None)
            self.proc.join(10)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        for c in (self.conn, self.lifeline):
            c.close()


# ---- the run ----------------------------------------------------------------------------------------------------
class _Outcomes:
    """What the sections gave: results (Section, wall, CPU, 'run' | 'cache') and failures (message), by name."""

    def __init__(self, display: Display) -> None:
        self.display = display
        self.results: dict[str, tuple[Section, float, float, str]] = {}
        self.failures: dict[str, str] = {}

    def take(self, msg: tuple) -> None:
        kind, name = msg[0], msg[1]
        if kind == "done":
            sec, wall, cpu = msg[2:]
            self.results[name] = (sec, wall, cpu, "run")
            self.display.done(name, f"{name}: done in {progress.fmt_seconds(wall)} (CPU {progress.fmt_seconds(cpu)})", wall)
            return
        err = msg[2]
        if err["output"]:  # the output cannot take the report: end the run, nothing is published
            raise OutputError("-o/--output", err["message"].split(": ", 1)[-1])
        self.failures[name] = f"{err['type']}: {err['message']}"
        self.display.done(name, f"{name}: FAILED ({self.failures[name]})")


def _execute(todo: list[ReportSection], staging: Path, opts: ReportOptions, workers: int, outcomes: _Outcomes) -> None:
    names, done, waiting = {e.name for e in todo}, set(), list(todo)
    display = outcomes.display

    def take_next(busy: bool) -> ReportSection | None:
        nxt = next((e for e in waiting if ready(e, done, names)), None)
        if nxt is None and waiting and not busy:  # what it waits for failed or is not coming: run it anyway
            nxt = waiting[0]
        if nxt is not None:
            waiting.remove(nxt)
            display.start(nxt.name)
        return nxt

    if workers <= 1 or len(todo) <= 1:
        while (e := take_next(False)) is not None:
            outcomes.take(run_section(e, staging, opts, InlineReporter(display, e.name)))
            done.add(e.name)
        return
    ctx = mp.get_context("spawn")  # fork would copy pydrake's and Meshcat's threads; spawned workers start clean
    n = min(workers, len(todo))
    blas = max(1, (os.cpu_count() or 1) // n)
    pool: list[_Worker] = []
    try:
        while waiting or any(w.task for w in pool):
            for w in [w for w in pool if w.task is None and not w.proc.is_alive()]:  # ended between two sections
                pool.remove(w)
                w.end(now=True)
            for w in [*[w for w in pool if w.task is None], *[None] * (n - len(pool))]:
                nxt = take_next(any(x.task for x in pool))
                if nxt is None:
                    break
                if w is None:
                    w = _Worker.start(ctx, blas, pool)
                w.conn.send((nxt, staging, opts))
                w.task = nxt.name
            busy = [w for w in pool if w.task]
            multiprocessing.connection.wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.25)
            for w in busy:
                with contextlib.suppress(EOFError, OSError):
                    while w.task and w.conn.poll():
                        msg = w.conn.recv()
                        if msg[0] == "progress":
                            display.stage(msg[1], msg[2], msg[3])
                        else:
                            done.add(w.task)
                            w.task = None
                            outcomes.take(msg)
                if w.task and not w.proc.is_alive():  # it died without an answer (killed, out of memory, a crash)
                    done.add(w.task)
                    outcomes.take(("failed", w.task, {"type": "WorkerExit", "output": False,
                                                      "message": f"the worker process ended with exit code {w.proc.exitcode}"}))
                    w.task = None
                    pool.remove(w)
                    w.end(now=True)
            display.draw()
    except BaseException:  # interrupted, or the output failed: end the running sections now (the staging folder goes)
        for w in pool:
            w.end(now=True)
        raise
    for w in pool:
        w.end(now=False)


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt while the report runs, so it ends the workers and cleans up as Ctrl-C does
    (only where the caller, e.g. the CLI's main, has not installed a handler of its own)."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def remove_leftovers(out: Path) -> None:
    """Staging and set-aside folders of earlier runs (killed before their clean-up) whose process is gone."""
    remove_dead(out, (STAGING, ASIDE))


def run_report(out_dir: str | Path = "out", opts: ReportOptions | None = None, only: str | list[str] | None = None,
               cache_dir: str | Path | None = None, workers: int | None = None, reporter: progress.Reporter | None = None,
               show_progress: bool = True) -> Path:
    """Run the selected sections on opts' design and write OUT/index.html (see the module docstring for how)."""
    opts = ReportOptions() if opts is None else opts
    entries = select(only)
    if not isinstance(opts.spec, RingSpec):  # a spatial family's design: its own sections, and the reason for the others
        from tsdtm_drake.outputs.report.sections.spatial import spatial_entries

        entries = spatial_entries(entries)
    workers = int(report_data()["workers"]) if workers is None else workers
    if workers < 1:
        raise InputError("--workers", f"must be >= 1, got {workers}")
    check_output_dir(out_dir, "-o/--output")
    created = not Path(out_dir).exists()
    out = ensure_dir(out_dir, "-o/--output").resolve()
    try:
        with _sigterm_as_interrupt():
            cache = ensure_dir(cache_dir, "--cache").resolve() if cache_dir is not None else None
            return _run(out, cache, entries, opts, workers, reporter if reporter is not None else
                        (progress.Reporter() if show_progress else progress.Silent()))
    except BaseException:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # the run made OUT and wrote nothing into it: leave no empty folder
        raise


def _run(out: Path, cache: Path | None, entries: list[ReportSection], opts: ReportOptions, workers: int, rep: progress.Reporter) -> Path:
    remove_leftovers(out)
    if cache is not None:
        section_cache.remove_leftovers(cache)
    staging = out / run_name(STAGING)
    staging.mkdir()
    t_start = time.perf_counter()
    try:
        display = Display(rep, {e.name: e.estimate for e in entries}, workers)
        outcomes = _Outcomes(display)
        rep.message(f"tsdtm report: {design_label(opts.spec)}; {len(entries)} section(s), {workers} worker(s), about "
                    f"{progress.fmt_seconds(schedule(entries, workers))} on a quiet machine; output {out}")
        todo = []
        for e in work_order(entries):
            hit = section_cache.load(cache, section_cache.cache_key(e, opts), staging) if cache is not None else None
            if hit is None:
                todo.append(e)
                continue
            outcomes.results[e.name] = (hit, 0.0, 0.0, "cache")
            display.start(e.name)
            display.done(e.name, f"{e.name}: from the cache")
        _execute(todo, staging, opts, workers, outcomes)
        results, failures = outcomes.results, outcomes.failures
        if cache is not None:
            for name, (sec, *_rest, src) in results.items():
                if src == "run":
                    section_cache.store(cache, section_cache.cache_key(registry()[name], opts), staging, sec)
        sections = [results[e.name][0].relative_to(staging) for e in entries if e.name in results]
        new = sorted({Path(p).parts[0] for s in sections for p in s.paths()})
        timings = {"design": design_label(opts.spec), "total_wall_s": time.perf_counter() - t_start,
                   "sections": {e.name: {"wall_s": results[e.name][1], "cpu_s": results[e.name][2], "source": results[e.name][3],
                                         "cost": e.cost, "estimate_s": e.estimate} for e in entries if e.name in results},
                   "failed": failures, "outputs": new}
        for d in [p for p in staging.iterdir() if p.name not in new]:  # a section's stray folder is not published
            shutil.rmtree(d) if d.is_dir() else d.unlink()
        write_index(staging, sections, timings, opts.spec, failures)
        try:
            index = swap_in(out, staging, previous_outputs(out))
        except OSError as e:
            raise OutputError("-o/--output", f"cannot put the report in place in '{out}': {e.strerror or e}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    total = time.perf_counter() - t_start
    rep.message("section times (wall / CPU): " + ", ".join(
        f"{n} {progress.fmt_seconds(r[1])} / {progress.fmt_seconds(r[2])}" + (" (cache)" if r[3] == "cache" else "")
        for n, r in results.items()) + f"; total {progress.fmt_seconds(total)}")
    if failures:
        raise SolveError(f"report written to {index} without section(s) " + "; ".join(f"{n}: {m}" for n, m in failures.items()))
    return index
