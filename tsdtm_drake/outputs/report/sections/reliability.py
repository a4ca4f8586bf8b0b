"""The `tsdtm report` section of the deployment reliability study: a SMALL study (data/reliability.json `study`:
report_samples samples of a report_units-unit ring, serial in the section's worker), its P(lock-up) with the
Clopper-Pearson interval, the outcomes, percentiles and figures. A 200-sample 12-unit study is `tsdtm reliability`
(hours on 2 cores: docs/reliability.md)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from tsdtm_drake.config import load_reliability
from tsdtm_drake.outputs.io import ensure_dir, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label, name_of
from tsdtm_drake.outputs.report.section import Section


def _pair(p: dict) -> str:
    return " / ".join("n/a" if p[k] is None else f"{p[k]:.1f}" for k in ("p50", "p99"))


def section_reliability(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.reliability import StudyFiles, figures
    from tsdtm_drake.reliability.runner import simulate_sample
    from tsdtm_drake.reliability.study import StudyPlan, read_rows, run_study, sample_of

    st = load_reliability()["study"]
    d = ensure_dir(out / "reliability")
    for name in ("samples.csv", "study.json", "pending.json"):  # a fresh study each report (the cache keeps finished sections)
        (d / name).unlink(missing_ok=True)
    spec = replace(opts.spec, units=int(st["report_units"]))
    n = int(st["report_samples"])
    design = {"aperture": spec.aperture, "units": spec.units, "variant": spec.variant, "material": name_of(spec.material),
              "section": name_of(spec.section), "collars": spec.collars, "deployed_angle_deg": spec.deployed_angle_deg,
              "stowed_angle_deg": spec.stowed_angle_deg}
    plan = StudyPlan(design, n, int(st["seed"]))
    store = StudyFiles(d)
    summary = run_study(plan, store, workers=0)
    mech = Mechanism(plan.spec())
    rows = read_rows((d / "samples.csv").read_text(encoding="utf-8"))
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    failed = [r for r in rows if r["outcome"] != "locked"]
    worst = failed[0] if failed else max(rows, key=lambda r: float(r["time_s"]))
    w = simulate_sample(mech, sample_of(plan, int(worst["index"]), n_h, mech.n_units), series=True)
    nom = simulate_sample(mech, sample_of(replace(plan, scatter=False), 0, n_h, mech.n_units), series=True)
    files = figures(rows, summary, d, w, nom)
    store.write_summary(summary)
    lo, hi = summary["p_lockup_ci95"]
    t = summary["time_s"]
    md = [f"### Reliability, {n} samples of a {spec.units}-unit ring ({design_label(spec)}): a small study", "",
          "| quantity | value |", "|---|---:|",
          f"| samples / locked | {summary['samples']} / {summary['lockups']} |",
          f"| P(lock-up), 95 % Clopper-Pearson interval | {summary['p_lockup']:.3f} [{lo:.3f}, {hi:.3f}] |",
          "| lock-up time p5 / p50 / p95 (s) | " + " / ".join("n/a" if t[k] is None else f"{t[k]:.2f}" for k in ("p5", "p50", "p95")) + " |",
          f"| peak cable tension p50 / p99 (N) | {_pair(summary['peak_tension_N'])} |",
          f"| peak joint force p50 / p99 (N) | {_pair(summary['peak_joint_force_N'])} |",
          f"| outcomes | {', '.join(f'{k} {v}' for k, v in summary['outcomes'].items())} |"]
    table = write_text(d / "reliability.md", "\n".join(md) + "\n")
    sec = Section(f"Deployment reliability (small study: {n} samples, {spec.units} unit)",
                  f"A small Monte Carlo by default ({n} samples of a {spec.units}-unit ring, seed {plan.seed}; data/reliability.json "
                  "`study`): pin, pulley and routing-guide friction, spring, latch, cable and motor scatter (no fault). The interval is wide at this "
                  "sample count; `tsdtm reliability --units 12 --samples 200` is the study itself (docs/reliability.md). The pin "
                  "clearance (pin offsets, solved into each sample's geometry) and a spring imbalance raise the peak joint force, which "
                  "is not converged in the plant step: it grows as the step shrinks (docs/reliability.md, 'Loads on the reduced plant' "
                  "and 'Pin clearance on the reduced plant'), so read it as this plant's, not as a sizing load.",
                  design=design_label(spec))
    sec.tables.append(table)
    sec.figure(files["histograms"], "Histograms of the lock-up time and the peak loads over the samples.", table)
    sec.figure(files["p_lockup"], "P(lock-up) against the number of samples, with its 95 % Clopper-Pearson interval.", table)
    sec.figure(files["sensitivity"], "Spearman rank correlation of the lock-up time and peak loads with each input.", table)
    sec.figure(files["worst_vs_nominal"], "The worst sample (latest lock-up, or the first failure) beside the nominal one.", table)
    sec.files += [d / "samples.csv", d / "summary.json"]
    return sec
