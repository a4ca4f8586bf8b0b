"""The `tsdtm report` section of the minimum-time deployment: one unit's optimised profile (reduced-model
DirectCollocation, checked by TOPP-RA) beside the deployment driver's profile and the paper's printed time.

The driver's lock-up time and peak tension are read from the unit_deployment section's summary.json when it ran in the
same report (registry `after`), never recomputed here: the section stays under a minute of CPU (reduced model
~2 s, DirectCollocation at 61 knots, TOPP-RA ~2 s). The replay in the full SAP Diagram is not run here
(`tsdtm optimize-deployment` does it).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from tsdtm_drake.config import paper_values
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.outputs.io import ensure_dir, write_csv, write_json, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label
from tsdtm_drake.outputs.report.section import Section

REPORT_KNOTS = None  # the data default (61): with the continuous start 41 knots are +3.4 % over TOPP-RA, 61 about +1.2 %


def section_trajopt(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.optimize.trajectory.collocation import limits, min_time
    from tsdtm_drake.optimize.trajectory.reduced import reduced_model
    from tsdtm_drake.optimize.trajectory.toppra_check import toppra_min_time
    from tsdtm_drake.outputs.trajopt import profile_figure

    d = ensure_dir(out / "trajopt")
    spec = replace(opts.spec, units=1)
    model = reduced_model(Mechanism(spec))
    lim = limits(model)
    prof = min_time(model, lim, knots=REPORT_KNOTS)
    top = toppra_min_time(model, lim)
    series = prof.sample(model)
    peak = float(series["tension"].max())
    today_file = out / "deployment_unit" / "summary.json"
    today = json.loads(today_file.read_text(encoding="utf-8")) if today_file.is_file() else None
    paper = paper_values()["table3_deployment_s"]["deploy_time_s"]

    def cell(x, fmt="{:.1f}"):
        return "not run in this report" if x is None else fmt.format(x)

    md = [f"### Deployment time, one unit ({design_label(spec)})", "",
          "| | paper Table 3 (printed, triple-scissor ring; not computed) | the driver's profile (SAP simulation) | optimised (DirectCollocation) "
          "| TOPP-RA |",
          "|---|---:|---:|---:|---:|",
          f"| stowed to lock-up (s) | {paper:g} | {cell(today and today['deploy_time_s'])} | {prof.duration:.2f} | {top.duration:.2f} |",
          f"| peak cable tension deploying (N) | — | {cell(today and today['peak_tension_deploy_N'])} | {peak:.1f} | — |",
          "", "| limit | value |", "|---|---:|",
          f"| tension per cable (N) | {lim.min_tension:g} .. {lim.max_tension:g} |", f"| reel speed (m/s) | {lim.reel_speed:g} |",
          f"| motor torque (N m) | {lim.motor_torque:g} |", f"| chord-hinge closing speed at lock-up (rad/s) | {lim.lockup_speed:g} |",
          f"| post speed (m/s) | {'off' if lim.max_post_speed is None else f'{lim.max_post_speed:g}'} |",
          "", f"Solver: {prof.status}, {prof.knots} knots, {prof.solve_time:.1f} s; DirectCollocation over TOPP-RA "
          f"{100 * (prof.duration / top.duration - 1):+.2f} %; largest reel-speed excess between knots "
          f"{prof.max_violation['reel_speed']:.2g} m/s."]
    table = write_text(d / "trajopt.md", "\n".join(md) + "\n")
    rows = [dict(zip(series, vals, strict=True)) for vals in zip(*series.values(), strict=True)]
    summary = {"units": 1, "optimal_time_s": prof.duration, "toppra_time_s": top.duration, "solver_status": prof.status,
               "solve_time_s": prof.solve_time, "knots": prof.knots, "optimal_peak_tension_N": peak,
               "baseline_lockup_time_s": today and today["deploy_time_s"], "paper_table3_deploy_time_s_quoted": paper,
               "max_violation_between_knots": prof.max_violation}
    sec = Section("Minimum-time deployment (one unit)",
                  "How fast one unit can deploy with this winch, cable taut and a bounded lock-up: DirectCollocation on the "
                  "reduced (mobility-1) model from the plant, checked by TOPP-RA (docs/trajopt.md). The paper's 53 s is its "
                  "printed SolidWorks timing of the ring, shown beside ours.", design=design_label(spec))
    sec.tables.append(table)
    sec.figure(profile_figure(series, d / "profile.png", "one unit: minimum-time deployment"),
               "Optimised motion: fold closed s, reel speed (at its 0.2 m/s limit most of the way), cable tension, fastest post.", table)
    sec.files += [write_csv(d / "profile.csv", rows), write_json(d / "summary.json", summary)]
    return sec
