"""A reliability sample on a screening plant (windowed or reduced) against the same sample on a reference plant.

    python analyses/reliability_plant_check.py [--units 1] [--samples 0 1 2] [--seed 1] [--plants windowed|reduced ...]
                                               [--steps 0.04 0.02] [--reference 0.01|full|compliant] [--full]
                                               [--fault NAME[:ARG]] [--case nominal|cold|hot] [--cache FILE]

For each sample index (drawn with --seed, scatter on, without the pin offsets, with --fault and --case as the study draws
them) runs reliability.runner.simulate_sample on each plant of --plants (the windowed plant at each coarse step of
--steps; the reduced plant at its own step) and on the reference (--reference full: the full plant, deployment.json's;
--reference compliant: the load model's calibration plant, i.e. the windowed plant at the design's own plant step with
the calibration plant's closures (reliability/loads.calibration_config), the reference of the reduced plant's latch and
joint loads; a number: the
windowed plant at that coarse step), and prints per sample the outcome, the unit and hinge, the lock-up
time, the peak cable tension, latch load, joint force and motor torque, the latch spread, the process CPU s and each
figure's relative difference from the reference run. With --cache FILE the reference rows are read from (and new ones
appended to) FILE as JSON lines keyed by (units, seed, sample, fault, case, reference), so a costly reference sample runs
once. After the table: the misclassification count (outcome differs from the reference) with its Clopper-Pearson 95 %
upper bound, the largest lock-up-time difference, and each peak load's relative difference (range and largest |.|)
over the samples both runs locked (docs/reliability.md, 'The reduced plant' and 'Loads on the reduced plant').
--from-cache FILE... [--calibration FILE]: no new reference runs; every cached row is compared with the reduced plant, with
the error statistics per reference plant and (case, fault) group (the load model on the calibration rows of FILE, else
calibrated in the process).
--calibration-convergence [--units N]: the load model's calibration runs (reliability/loads.calibration_runs: the design's
unit nominal and with one spring one and two sd strong, on the calibration plant) at the design's plant step,
then the probe one sd strong at a quarter of that coarse step and with the window's fine step a quarter (omega h / 4), each
load's relative difference from the design step's run; the design step's rows go to out/calibration.json (for --from-cache
--calibration).
"""

import argparse
import json
import math
import time
from pathlib import Path

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import Fault, draw_sample
from tsdtm_drake.reliability.runner import simulate_sample
from tsdtm_drake.reliability.stats import clopper_pearson

FIGURES = ("time_s", "peak_tension_N", "peak_latch_load_N", "peak_joint_force_N", "peak_motor_torque_Nm", "latch_spread_s")


def _key(units: int, seed: int, index: int, fault: str, case: str) -> str:
    return f"{units}/{seed}/{index}/{fault}/{case}"


def _cached(path: Path | None) -> dict:
    if path is None or not path.exists():
        return {}
    rows = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            d = json.loads(line)
            rows[d["key"]] = d
    return rows


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _reduced(mech: Mechanism, s, gains) -> dict:
    """The reduced plant's row of sample `s`, its loads on `gains` (None: the design's own calibration, load_gains)."""
    if gains is None:
        return simulate_sample(mech, s, plant="reduced")[0]
    from tsdtm_drake.config import load_reliability
    from tsdtm_drake.reliability.loads import sample_loads
    from tsdtm_drake.reliability.reduced import reduced_row

    d = load_reliability()
    row, _ = reduced_row(mech, s, False, d, "reduced", False)
    if row["outcome"] == "locked":
        row.update(sample_loads(mech, s, row["peak_tension_N"], gains, d))
    return row


def _from_cache(paths: list[Path], calibration: Path | None = None) -> None:
    """Every cached reference row of `paths` against the reduced plant, in one process (the load model calibrates once per
    design; with `calibration`, a JSON {"step_s", "rows"} of reliability/loads.calibration_runs' rows, on those for every
    design instead): per row the figures and relative differences, then per reference and group (case, fault) and over all locked
    rows the misclassification count and each load's error statistics (mean, sd, range, mean +- 3 sd)."""
    import statistics

    gains = None
    if calibration is not None:
        from tsdtm_drake.reliability.loads import gains_from_runs

        cal = json.loads(calibration.read_text(encoding="utf-8"))
        gains = gains_from_runs(cal["rows"], float(cal["step_s"]))
        print(f"load gains from {calibration}: {gains.as_dict()}")
    mechs: dict[int, Mechanism] = {}
    groups: dict[tuple[str, str], list[tuple[dict, dict]]] = {}
    for path in paths:
        for key, d in _cached(path).items():
            units, seed, index, fault, case = key.split("/")[:5]
            ref_name = key[key.index("/compliant") + 1:] if "/compliant" in key else "full"
            scatter = "/scatter0" not in key
            mech = mechs.setdefault(int(units), Mechanism(RingSpec(units=int(units))))
            n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
            s = draw_sample(int(seed), int(index), n_h, mech.n_units, scatter=scatter, faults=(Fault.parse(fault),) if fault else (), case=case)
            row = _reduced(mech, s, gains)
            ref = {k: (math.nan if v is None else v) for k, v in d["row"].items()}
            groups.setdefault((ref_name, f"{units} unit(s), {case}, {fault or 'no fault'}"), []).append((ref, row))
            cells = []
            for f in FIGURES:
                v, r = _float(row[f]), _float(ref[f])
                rel = f" ({100 * (v - r) / abs(r):+.2f} %)" if math.isfinite(v) and math.isfinite(r) and r else ""
                cells.append(f"{r:.5g} -> {v:.5g}{rel}")
            print(f"{key:>28} {ref['outcome']:>15} -> {row['outcome']:<15} " + " | ".join(cells), flush=True)
    every: dict[str, list[tuple[dict, dict]]] = {}
    for (ref_name, _group), pairs in sorted(groups.items()):
        every.setdefault(ref_name, []).extend(pairs)
    for (ref_name, group), pairs in [*sorted(groups.items()), *(((k, "all"), v) for k, v in every.items())]:
        wrong = sum(1 for r, x in pairs if (r["outcome"] == "locked") != (x["outcome"] == "locked"))
        names = sum(1 for r, x in pairs if r["outcome"] != x["outcome"])
        _, hi = clopper_pearson(wrong, len(pairs))
        print(f"[{ref_name}] {group}: {len(pairs)} samples, lock-up misclassified {wrong} (95 % upper bound {hi:.3f}), outcome name "
              f"differs {names}")
        both = [(r, x) for r, x in pairs if r["outcome"] == x["outcome"] == "locked"]
        for f in ("peak_tension_N", "peak_latch_load_N", "peak_joint_force_N"):
            rel = [(_float(x[f]) - _float(r[f])) / _float(r[f]) for r, x in both]
            rel = [v for v in rel if math.isfinite(v)]
            if len(rel) >= 2:
                m, sd = statistics.fmean(rel), statistics.stdev(rel)
                print(f"    {f}: n {len(rel)}, mean {100 * m:+.2f} %, sd {100 * sd:.2f} %, range {100 * min(rel):+.2f} to {100 * max(rel):+.2f} %, "
                      f"mean +- 3 sd [{100 * (m - 3 * sd):+.2f}, {100 * (m + 3 * sd):+.2f}] %, within 5 % on {sum(abs(v) <= 0.05 for v in rel)}")


def _calibration_convergence(units: int) -> None:
    """The calibration runs at the design's step, then the probe with spring imbalance (probe 1) at a quarter of its coarse
    step and at a quarter of the window's fine step, each printed as it ends."""
    from dataclasses import replace

    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.reliability.loads import calibration_names, calibration_runs

    spec = RingSpec(units=units)
    base = DeploymentConfig.load()
    fine = replace(base, window=replace(base.window, omega_h=base.window.omega_h / 4))
    ref: dict = {}
    step = None
    names = calibration_names()
    runs = [(name, None, base) for name in names] + [("probe 1", 0.25, base), ("probe 1", 1.0, fine)]
    for name, factor, b in runs:
        c0 = time.process_time()
        rows, h = calibration_runs(spec, time_step=None if factor is None else factor * step, base=b, names=(name,))
        step = h if step is None else step
        r = rows[name]
        cells = []
        for f in ("time_s", "peak_tension_N", "path_tension_N", "peak_latch_load_N", "peak_joint_force_N"):
            rel = "" if factor is None else f" ({100 * (r[f] - ref[name][f]) / ref[name][f]:+.2f} %)"
            cells.append(f"{f} {r[f]:.6g}{rel}")
        if factor is None:
            ref[name] = r
            if len(ref) == len(names):
                Path("out").mkdir(exist_ok=True)
                Path("out/calibration.json").write_text(json.dumps({"step_s": step, "rows": ref}, indent=1), encoding="utf-8")
        print(f"{name:>8}, coarse {h * 1e3:g} ms, omega h {b.window.omega_h:g}: " + ", ".join(cells)
              + f" ({time.process_time() - c0:.1f} CPU s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=1)
    ap.add_argument("--samples", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--plants", nargs="+", default=["windowed"], help="the screening plants (windowed, reduced)")
    ap.add_argument("--steps", type=float, nargs="+", default=[0.04, 0.02], help="the windowed plant's coarse steps (s)")
    ap.add_argument("--reference", default="0.01", help="the windowed plant's coarse step (s) of the reference run, 'full' or 'compliant'")
    ap.add_argument("--full", action="store_true", help="also the full plant (deployment.json's)")
    ap.add_argument("--fault", default="", help="a fault every sample has (NAME[:ARG])")
    ap.add_argument("--case", default="nominal")
    ap.add_argument("--cycle", action="store_true")
    ap.add_argument("--scatter", type=int, choices=[0, 1], default=1)
    ap.add_argument("--cache", type=Path, default=None, help="JSON lines of reference rows (read, and appended to)")
    ap.add_argument("--reference-only", action="store_true", help="run (and cache) the reference rows only")
    ap.add_argument("--from-cache", type=Path, nargs="+", default=None,
                    help="compare every cached reference row of these files with the reduced plant, then the error statistics")
    ap.add_argument("--calibration", type=Path, default=None,
                    help="with --from-cache: the load model's calibration rows (JSON {step_s, rows}, as --calibration-convergence writes)")
    ap.add_argument("--calibration-convergence", action="store_true",
                    help="the load model's calibration runs at the design's step and at a quarter of its coarse and fine steps")
    a = ap.parse_args()
    if a.calibration_convergence:
        _calibration_convergence(a.units)
        return
    if a.from_cache:
        _from_cache(a.from_cache, a.calibration)
        return
    mech = Mechanism(RingSpec(units=a.units))
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    faults = (Fault.parse(a.fault),) if a.fault else ()
    full_ref = a.reference in ("full", "compliant")  # a cached reference run
    ref_plant, ref_step, suffix, ref_base = "full", None, "", None
    if a.reference == "compliant":
        from tsdtm_drake.reliability.loads import calibration_plant

        ref_base, ref_step = calibration_plant(mech)
        closure = ref_base.closure.model
        ref_plant, suffix = "windowed", "/compliant" + ("" if closure == "ball" else f"/{closure}-closures")
    cache = _cached(a.cache) if full_ref else {}
    ref_label = ("the full plant" if a.reference == "full" else f"the calibration plant ({suffix[1:]}) at {ref_step * 1e3:g} ms" if full_ref
                 else f"the windowed plant at a {float(a.reference) * 1e3:g} ms coarse step")
    print(f"{a.units} unit(s), seed {a.seed}, fault {a.fault or 'none'}, case {a.case}; relative difference from {ref_label}")
    print(f"{'sample':>6} {'run':>14} {'outcome':>15} {'unit/hinge':>10} " + " ".join(f"{f:>22}" for f in FIGURES) + f" {'CPU s':>7}")
    compared: list[tuple[dict, dict]] = []
    for i in a.samples:
        s = draw_sample(a.seed, i, n_h, mech.n_units, scatter=bool(a.scatter), faults=faults, case=a.case)
        runs = [(a.reference, ref_plant, ref_step)] if full_ref else []
        if not a.reference_only:
            for plant in a.plants:
                if plant == "windowed":
                    runs += [(f"windowed {h * 1e3:g} ms", "windowed", h) for h in ([] if full_ref else [float(a.reference)]) + a.steps]
                else:
                    runs.append((plant, plant, None))
        if a.full and not full_ref:
            runs.append(("full", "full", None))
        ref = None
        for label, plant, h in runs:
            key = _key(a.units, a.seed, i, a.fault, a.case) + ("/cycle" if a.cycle else "") + ("" if a.scatter else "/scatter0") + suffix
            is_ref = full_ref and label == a.reference
            if is_ref and key in cache:
                row, cpu = cache[key]["row"], cache[key]["cpu_s"]
            else:
                c0 = time.process_time()
                row, _ = simulate_sample(mech, s, cycle=a.cycle, plant=plant, time_step=h, base=ref_base if is_ref else None)
                cpu = time.process_time() - c0
                if is_ref and a.cache is not None:
                    with a.cache.open("a", encoding="utf-8") as f:
                        f.write(json.dumps({"key": key, "row": {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                                                                for k, v in row.items()}, "cpu_s": cpu}) + "\n")
            if ref is None:
                ref = row
            else:
                compared.append((ref, row))
            cells = []
            for f in FIGURES:
                v, r = _float(row[f]), _float(ref[f])
                rel = "" if row is ref or not (math.isfinite(v) and math.isfinite(r) and r) else f" ({100 * (v - r) / abs(r):+.2f} %)"
                cells.append(f"{v:.5g}{rel}")
            print(f"{i:>6} {label:>14} {row['outcome']:>15} {str(row['unit']) + '/' + str(row['hinge']):>10} "
                  + " ".join(f"{c:>22}" for c in cells) + f" {cpu:>7.1f}", flush=True)
    if compared:
        wrong = sum(1 for r, x in compared if r["outcome"] != x["outcome"])
        _, hi = clopper_pearson(wrong, len(compared))
        dt = [_float(x["time_s"]) - _float(r["time_s"]) for r, x in compared]
        dT = [(_float(x["peak_tension_N"]) - _float(r["peak_tension_N"])) / _float(r["peak_tension_N"]) for r, x in compared]
        dt, dT = [v for v in dt if math.isfinite(v)], [v for v in dT if math.isfinite(v)]
        print(f"misclassified {wrong} of {len(compared)} (Clopper-Pearson 95 % upper bound {hi:.3f})")
        if dt:
            print(f"lock-up time difference: {min(dt):+.4f} to {max(dt):+.4f} s")
        if dT:
            print(f"peak tension difference: {100 * min(dT):+.2f} to {100 * max(dT):+.2f} %")
        both = [(r, x) for r, x in compared if r["outcome"] == x["outcome"] == "locked"]
        for f in ("peak_tension_N", "peak_latch_load_N", "peak_joint_force_N"):
            rel = [(_float(x[f]) - _float(r[f])) / _float(r[f]) for r, x in both]
            rel = [v for v in rel if math.isfinite(v)]
            if rel:
                big = max(rel, key=abs)
                print(f"{f} on {len(rel)} locked samples: {100 * min(rel):+.2f} to {100 * max(rel):+.2f} %, largest |.| {100 * abs(big):.2f} %, "
                      f"within 5 % on {sum(abs(v) <= 0.05 for v in rel)} of {len(rel)}")


if __name__ == "__main__":
    main()
