"""The rope-driven deployment sections: the ring's full cycle and one unit's (SAP plant, several minutes for a ring)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from tsdtm_drake.model import compare
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.io import ensure_dir, write_text
from tsdtm_drake.outputs.report.options import ReportOptions, design_label
from tsdtm_drake.outputs.report.section import Section

TORQUE_NOTE = (
    "Reading the motor torque: the winch's speed loop is stiff (500 N m s on a 50 mm drum: 10 N m per 1 mm/s of speed error) and acts "
    "once per 10 ms step on that step's command. The dots are the torque the motor applied in the last step (the rope's state), "
    "sampled every 50 ms; the line is the torque that holds the cables, r x total tension. The difference is the torque that "
    "accelerates the drum (soft start, post-speed cap, the stop at release) (docs/deployment.md, 'Reading the motor torque').")


def section_deployment(out: Path, opts: ReportOptions, units: int | None = None, subdir: str = "deployment") -> Section:
    """Rope-driven full cycle (several minutes for a ring: the SAP ring runs at about 0.5x real time on a quiet core)."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment
    from tsdtm_drake.outputs.animate import prepare_meshcat, visual_radius
    from tsdtm_drake.outputs.deployment import comparison_rows, write_outputs

    d = ensure_dir(out / subdir)
    spec = opts.spec if units is None else replace(opts.spec, units=units)
    mech = Mechanism(spec)
    dep = build_deployment(mech, speed=opts.speed, meshcat=prepare_meshcat(mech) if opts.recordings else None,
                           visual_radius=visual_radius(mech) if opts.recordings else 0.0)
    # the installed reporter (the report's per-section line) shows simulated/total time, phase and ETA
    res = run_deployment(dep, cycle=True, progress=None)
    end = float(max(res.events.values(), default=0.0))  # the last event (stowed) ends the cycle
    files = write_outputs(dep, res, d, recording=opts.recordings)
    rows = comparison_rows(res.summary)
    md = [f"### Deployment times (paper Table 3), {design_label(spec)}", "", "| quantity | paper (SolidWorks) | ours | deviation |",
          "|---|---:|---:|---:|"]
    md += [f"| {r['quantity']} | {r['paper_table3']:g} | {r['ours']:.1f} | {r['deviation_pct']:+.1f} % |" for r in rows]
    s = res.summary
    md += ["", f"### Loads, {design_label(spec)}", "", "| quantity | value |", "|---|---:|",
           f"| peak cable tension (N) | {s['peak_tension_N']:.1f} |", f"| peak joint reaction (N) | {s['peak_joint_force_N']:.1f} |",
           f"| lock-up shock: largest change of a joint reaction within 1 s of latching (N) | {s['lockup_shock_N']:.1f} |",
           f"| largest closure residual (m) | {s['max_closure_residual_m']:.2e} |",
           f"| drift while held by the latches, motor stopped (rad) | {s['hold_drift_rad']:.1e} |",
           f"| kinematic cross-check, velocities (sim vs geometry) | {100 * s['kinematic_velocity_agreement']:.2f} % |",
           f"| kinematic cross-check, accelerations (sim vs geometry) | {100 * s['kinematic_acceleration_agreement']:.2f} % |"]
    sec = Section(f"Rope-driven deployment ({compare.ring_label(spec)}, full cycle)",
                  f"Winch at {s['speed_m_s']:g} m/s, capped so no post moves faster than "
                  f"{dep.config.sequence.max_post_speed:g} m/s; {s['realtime_factor']:.2f}x real time. "
                  "Paper values are SolidWorks kinematic timings, quoted; see docs/deployment.md for the assumptions. " + TORQUE_NOTE,
                  design=design_label(spec))
    table = write_text(d / "deployment.md", "\n".join(md) + "\n")
    sec.tables.append(table)
    sec.figure(files["history_png"], "Deployment history: cable tension, motor torque, fold angles and joint reactions against "
               "time; vertical lines mark lock-up, the end of the hold and the release.", table)
    sec.figure(files["kinematics_png"], "Kinematic cross-check: post velocities and accelerations of the simulation beside the "
               "closed-loop geometry's, along the same deployment fraction.", table)
    sec.figure(files["energy_png"], "Energy: kinetic, spring and the work done by the winch.", table)
    sec.files += [files["summary"], files["timeseries"], files["kinematics"]]
    if "recording" in files:
        _label_deployment_recording(Path(files["recording"]), spec, res.events, end)
        sec.recording(files["recording"], f"Meshcat recording of the simulated cycle of the {compare.ring_label(spec)} design "
                      "(deploy, lock-up, hold, release, stow), in simulated time.")
    return sec


def _label_deployment_recording(path: Path, spec: RingSpec, events: dict, end: float) -> None:
    """Caption the deployment recording with the phase playing and the simulated time (events from the run)."""
    from tsdtm_drake.outputs.animate import label_recording

    marks = [(0.0, "deploying: winch reeling in"), (events.get("lockup"), "locked: motor stopped, slack paid out, held by the latches"),
             (events.get("hold_end"), "re-tensioning the cable before release"), (events.get("release"), "released: stowing, winch paying out"),
             (events.get("stowed"), "stowed")]
    marks = [(t, text) for t, text in marks if t is not None]
    phases = [(t0, t1, text) for (t0, text), (t1, _) in zip(marks, [*marks[1:], (end + 1e-9, "")], strict=True)]
    title = f"{design_label(spec)}: rope-driven deployment cycle (SAP plant), simulated time"
    write_text(path, label_recording(path.read_text(encoding="utf-8"), title, phases, end))


def section_unit_deployment(out: Path, opts: ReportOptions) -> Section:
    """One unit between two posts: the paper's kinematic analysis (Fig. 7) is done on a single unit too."""
    return section_deployment(out, opts, units=1, subdir="deployment_unit")
