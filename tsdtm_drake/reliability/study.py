"""The Monte Carlo study: samples run serially or on Dask, samples.csv appended in index order as they finish, the summary.

Every sample is drawn from (seed, index) alone (reliability/inputs.py) and run from the design value on whichever
process gets it (runner.run_sample_task; nothing of pydrake is pickled), and a row's text is the same whichever
process ran it: serial, LocalCluster and distributed runs write the same samples.csv, byte for byte. Rows are
written in index order (a sample that finishes before an earlier one waits in memory); an interrupt keeps every row
written and puts the finished rows that were still waiting into pending.json, which `resume` reads back, so a
resumed study's samples.csv is the uninterrupted one's. study.json records what the study is (design, seed,
faults, scatter, case, cycle): a resume of a different study is refused.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import asdict, dataclass
from typing import Protocol

from tsdtm_drake import progress
from tsdtm_drake.distributed import dask_client
from tsdtm_drake.errors import InputError
from tsdtm_drake.reliability.inputs import Fault, Sample, draw_sample, input_names, sensitivity_names
from tsdtm_drake.reliability.runner import RESULT_COLUMNS
from tsdtm_drake.reliability.stats import clopper_pearson, summarise

SAMPLES_CSV, STUDY_JSON, PENDING_JSON, SUMMARY_JSON = "samples.csv", "study.json", "pending.json", "summary.json"


@dataclass(frozen=True)
class StudyPlan:
    design: dict  # the model options that rebuild the RingSpec (RingSpec.from_degrees keywords)
    samples: int
    seed: int
    faults: tuple[str, ...] = ()
    scatter: bool = True
    case: str = "nominal"
    cycle: bool = False
    plant: str = "full"  # data/reliability.json `plants`

    def identity(self) -> dict:
        """What must match for a resume (the sample count may grow); the 'full' plant is left out, as in the studies written
        before there was a choice of plant."""
        d = asdict(self)
        d.pop("samples")
        d["faults"] = list(self.faults)
        if d["plant"] == "full":
            d.pop("plant")
        return d

    def spec(self):
        from tsdtm_drake.model.mechanism import RingSpec

        return RingSpec.from_degrees(**self.design)


def sample_of(plan: StudyPlan, index: int, n_hinges: int, n_cables: int) -> Sample:
    """Sample `index` of the plan, with a pin offset per lug of the design's unit."""
    from tsdtm_drake.reliability.geometry import lug_count

    return draw_sample(plan.seed, index, n_hinges, n_cables, plan.scatter, tuple(Fault.parse(f) for f in plan.faults), plan.case,
                       n_lugs=lug_count(plan.spec()))


def cell(v) -> str:
    """A CSV cell: floats by repr (round-trips exactly), nan and None empty."""
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return str(v)


def row_text(row: dict, columns: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([cell(row.get(c)) for c in columns])
    return buf.getvalue()


def read_rows(text: str) -> list[dict]:
    """The complete rows of a samples.csv's text (a last line cut short by a kill is dropped)."""
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


class StudyStore(Protocol):
    """Where a study's files go (outputs/reliability.StudyFiles writes them in a folder): samples.csv appended row by
    row, study.json, pending.json."""

    def read(self) -> tuple[dict | None, str | None, list[dict]]:
        """(study.json, samples.csv's text, pending rows); None where a file is missing."""

    def start(self, study: dict, header: str) -> None: ...

    def append(self, text: str) -> None: ...

    def rewrite(self, text: str) -> None: ...

    def save_pending(self, rows: list[dict]) -> None: ...

    def clear_pending(self) -> None: ...


def _dims(spec) -> tuple[int, int]:
    from tsdtm_drake.model.mechanism import Mechanism

    mech = Mechanism(spec)
    return len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units, mech.n_units


def _executor(todo: list[Sample], spec, cycle: bool, workers: int, scheduler: str | None, plant: str = "full"):
    """Yield (sample index, row, CPU s) as samples finish: in-process (workers 0, no scheduler) or on Dask."""
    from tsdtm_drake.reliability.runner import run_sample_task

    if workers == 0 and scheduler is None:
        for s in todo:
            row, cpu = run_sample_task(spec, s, cycle, plant)
            yield s.index, row, cpu
        return
    from dask.distributed import as_completed

    with dask_client(workers, scheduler, param="--scheduler") as client:
        futures = {client.submit(run_sample_task, spec, s, cycle, plant, pure=False): s for s in todo}
        for fut in as_completed(futures):
            s = futures[fut]
            try:
                row, cpu = fut.result()
            except Exception as e:  # noqa: BLE001 - a worker lost: the sample is an outcome
                from tsdtm_drake.reliability.runner import error_row

                row, cpu = error_row(s, f"{type(e).__name__}: {e}"), math.nan
            yield s.index, row, cpu


def run_study(plan: StudyPlan, store: StudyStore, workers: int = 0, scheduler: str | None = None, resume: bool = False,
              design_record: dict | None = None, on_ready=None) -> dict:
    """Run (or continue) the study into `store`; returns the summary. `design_record` goes into study.json and the summary;
    `on_ready()` is called once the study is checked, before the first sample runs (the CLI's warnings)."""
    spec = plan.spec()
    n_h, n_c = _dims(spec)
    from tsdtm_drake.reliability.geometry import lug_count

    columns = [*RESULT_COLUMNS, *input_names(n_h, n_c, n_lugs=lug_count(spec))]
    study, text, pending = store.read()
    done: dict[int, dict] = {}
    started = text is not None
    if resume:
        if study is None:
            raise InputError("--resume", f"no study to resume here ({STUDY_JSON} missing)")
        if study["identity"] != json.loads(json.dumps(plan.identity())):
            raise InputError("--resume", "the folder holds a different study (design, seed, faults, scatter, case or cycle differ)")
        if study.get("columns", columns) != columns:  # e.g. a study written before the pin-clearance columns
            raise InputError("--resume", f"the folder's {SAMPLES_CSV} has other columns than this version writes: start a new study")
        rows = read_rows(text or "")
        done = {int(r["index"]): r for r in rows}
        if sorted(done) != list(range(len(done))):
            raise InputError("--resume", f"{SAMPLES_CSV} does not hold samples 0..{len(done) - 1} in order")
        written = len(done)
        for r in pending:
            done.setdefault(int(r["index"]), {c: str(r.get(c, "")) for c in columns})
        if text and not text.endswith("\n"):  # a kill cut the last line short: rewrite the file from its complete rows
            store.rewrite(",".join(columns) + "\n" + "".join(row_text(done[i], columns) for i in range(written)))
    else:
        if study is not None or text is not None:
            raise InputError("--output", "the folder holds a study already: continue it with --resume, or choose another folder")
        written = 0
    todo = [sample_of(plan, i, n_h, n_c) for i in range(plan.samples) if i not in done]
    if on_ready is not None:
        on_ready()
    wall0 = time.perf_counter()
    cpu_total = 0.0
    finished = 0

    def flush() -> None:
        nonlocal written, started
        chunk = ""
        while written in done and written < plan.samples:
            chunk += row_text(done[written], columns)
            written += 1
        if chunk:
            if not started:
                store.start({"identity": plan.identity(), "plan": asdict(plan), "columns": columns, "design": design_record},
                            ",".join(columns) + "\n")
                started = True
            store.append(chunk)

    try:
        with progress.current().stage("reliability samples", total=plan.samples, unit="samples") as st:
            flush()
            st.update(len(done))
            for index, row, cpu in _executor(todo, spec, plan.cycle, workers, scheduler, plan.plant):
                done[index] = {c: cell(row.get(c)) for c in columns}
                cpu_total += cpu if math.isfinite(cpu) else 0.0
                finished += 1
                flush()
                k = sum(1 for r in done.values() if r["outcome"] == "locked")
                lo, hi = clopper_pearson(k, len(done))
                st.update(len(done), note=f"P(lock-up) {k / len(done):.3f} [{lo:.3f}, {hi:.3f}]")
    except BaseException:
        waiting = [done[i] for i in sorted(done) if i >= written]
        if waiting:
            store.save_pending(waiting)
        raise
    store.clear_pending()
    rows = read_rows(store.read()[1] or "")[: plan.samples]
    summary = summarise(rows, sensitivity_names(columns[len(RESULT_COLUMNS):]))
    summary.update({"seed": plan.seed, "faults": list(plan.faults), "scatter": plan.scatter, "case": plan.case, "cycle": plan.cycle,
                    "study_design": plan.design, "design": design_record, "wall_time_s": time.perf_counter() - wall0, "cpu_time_s": cpu_total,
                    "plant": plan.plant, "samples_run_now": finished, "scheduler": scheduler or ("LocalCluster" if workers else "serial"),
                    "workers": workers})
    return summary
