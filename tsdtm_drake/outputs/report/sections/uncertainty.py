"""The uncertainty section: f1's distribution at the report's design by polynomial chaos on a small, stated budget.

The report's ring at its baseline sections (the design of the other sections), the packaged inputs
(data/uncertainty.json), a chaos design of `report_samples` points on the k = `report_segments` model (uncertainty.json
`defaults`), evaluated in the section's own process (the report already runs sections in parallel workers).
`tsdtm uncertainty` runs the full method (its rounds up to 200 evaluations, k = 16)."""

from __future__ import annotations

from pathlib import Path

from tsdtm_drake.outputs.io import ensure_dir
from tsdtm_drake.outputs.report.options import ReportOptions, design_label
from tsdtm_drake.outputs.report.section import Section


def section_uncertainty(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.config import load_uncertainty
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.outputs.uncertainty import write_uncertainty_outputs
    from tsdtm_drake.uncertainty.inputs import load_inputs
    from tsdtm_drake.uncertainty.run import analyse, design_at_spec, model_at

    d = ensure_dir(out / "uncertainty")
    dflt = load_uncertainty()["defaults"]
    cfg = load_design_config()
    k = cfg.segments.optimise if dflt.get("report_segments") is None else int(dflt["report_segments"])
    n = int(dflt["report_samples"])
    f_min = cfg.requirements.f_min_hz
    _, v = design_at_spec(opts.spec, k)
    an = analyse(model_at(opts.spec, v, load_inputs(), k), "pce", int(dflt["seed"]), f_min, samples=n)
    files = write_uncertainty_outputs(d, an)
    r = an.result
    top = sorted(r["sobol_total"].items(), key=lambda kv: -kv[1])[:3]
    sec = Section("Frequency under uncertainty", design=design_label(opts.spec))
    sec.summary = (f"Polynomial chaos of f1 on a small budget ({r['model_evaluations']} model evaluations on the k = {k} model, baseline "
                   f"sections; `tsdtm uncertainty` runs up to 200 on k = 16): mean {r['f1_mean_hz']:.5f} Hz, std {r['f1_std_hz']:.3g} Hz "
                   f"({100 * r['f1_std_hz'] / r['f1_mean_hz']:.2f} %), 1 % point {r['f1_p1_hz']:.5f} Hz, P(f1 < {f_min:g} Hz) = "
                   f"{r['p_below_f_min']:.3g}; leave-one-out Q2 {min(r['q2_loo']):.4f}. Largest total Sobol indices: "
                   + ", ".join(f"{a.replace('_', ' ')} {b:.2f}" for a, b in top) + ". Inputs: data/uncertainty.json (docs/uncertainty.md).")
    sec.figure(Path(files["histogram_png"]), "f1 of the chaos design's model evaluations, the chaos density over them, f_min marked.")
    if "sobol_png" in files:
        sec.figure(Path(files["sobol_png"]), "First-order and total Sobol indices of f1 from the expansion.")
    sec.files += [Path(files["json"]), Path(files["csv"])]
    return sec
