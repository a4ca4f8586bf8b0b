"""Files from a minimum-time deployment: summary JSON, profile CSV, plots (optimal motion; optimised against
replayed tension and speed; Pareto sweeps), the Meshcat recording of the replay."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tsdtm_drake.config import load_deployment, paper_values
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.optimize.trajectory.collocation import Limits, reel_speed_limit
from tsdtm_drake.optimize.trajectory.replay import Run
from tsdtm_drake.optimize.trajectory.study import MinTimeStudy
from tsdtm_drake.outputs.io import save_figure, write_csv, write_json, write_text


def table3_rows(units: int, baseline: float | None, optimal: float, toppra: float | None, replay: float | None) -> list[dict]:
    """The Table 3 analogue: the paper's printed deployment time beside ours (never as computed)."""
    paper = paper_values()["table3_deployment_s"]["deploy_time_s"]
    return [{"units": units, "paper_table3_s": paper, "paper_note": "printed in the paper, triple-scissor ring; not computed here",
             "today_profile_s": baseline, "optimised_s": optimal, "toppra_s": toppra, "replay_s": replay}]


def profile_figure(series: dict, path: Path, title: str, lim: Limits | None = None, stow: bool = False) -> Path:
    """The optimised motion over time (Profile.sample's series) with the limits it rides: the bound on the winch's
    speed command (reel speed plus the speed loop's droop) beside the reel speed, the winch's own speed limit, the
    tension band and, if set, the post-speed cap. `lim`: the profile's limits (default: the data's speed bound)."""
    import matplotlib.pyplot as plt

    hardware = load_deployment()
    w = DeploymentConfig.from_dict(hardware).winch
    bound = reel_speed_limit(hardware) if lim is None else lim.reel_speed
    sign = -1.0 if stow else 1.0
    fig, ax = plt.subplots(4, 1, figsize=(7, 8.5), sharex=True)
    t = series["time"]
    ax[0].plot(t, series["s"])
    ax[0].set_ylabel("fold closed s (rad)")
    ax[1].plot(t, series["reel_speed"], label="reel speed")
    ax[1].plot(t, series["command_speed"], ls="--", lw=1.0, label="speed command (reel + droop)")
    ax[1].axhline(sign * bound, color="C3", lw=1.0, label=f"limit on the command, {bound:.3g} m/s")
    ax[1].axhline(sign * w.reel_radius * w.speed_limit, color="C3", ls=":", lw=1.0,
                  label=f"winch speed limit r ω_max, {w.reel_radius * w.speed_limit:.3g} m/s")
    ax[1].set_ylabel("reel speed (m/s)")
    ax[2].plot(t, series["tension"], label="tension")
    if lim is not None:
        ax[2].axhline(lim.min_tension, color="C3", lw=1.0, label=f"min tension {lim.min_tension:g} N")
    ax[2].set_ylabel("tension per cable (N)")
    ax[3].plot(t, series["post_speed"], label="fastest post")
    if lim is not None and lim.max_post_speed is not None:
        ax[3].axhline(lim.max_post_speed, color="C3", lw=1.0, label=f"post-speed cap {lim.max_post_speed:g} m/s")
    ax[3].set_ylabel("fastest post (m/s)")
    lo, hi = ax[1].get_ylim()
    ax[1].set_ylim(min(lo, 1.15 * sign * w.reel_radius * w.speed_limit), max(hi, 1.15 * sign * w.reel_radius * w.speed_limit))
    for a in ax:
        a.grid(alpha=0.3)
        if len(a.get_legend_handles_labels()[0]) > 1:
            a.legend(fontsize=8, loc="lower center" if a is ax[1] else "best")
    ax[0].set_title(title)
    ax[-1].set_xlabel("time (s)")
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def replay_figure(series: dict, run: Run, path: Path, title: str) -> Path:
    """Optimised (reduced model) against replayed (full SAP Diagram) tension, reel speed and closing speed."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    ax[0].plot(series["time"], series["tension"], label="optimised")
    ax[0].plot(run.load_time, run.tension, label="replay, min over cables", alpha=0.8)
    if not np.allclose(run.tension, run.tension_max):
        ax[0].plot(run.load_time, run.tension_max, label="replay, max over cables", alpha=0.6)
    ax[0].set_ylabel("tension per cable (N)")
    ax[1].plot(series["time"], series["reel_speed"], label="optimised (inextensible cable)")
    ax[1].plot(run.time, run.reel_speed, label="replay drum speed", alpha=0.8)
    ax[1].set_ylabel("reel speed (m/s)")
    ax[2].plot(series["time"], series["sd"], label="optimised")
    ax[2].plot(run.time, run.sd, label="replay", alpha=0.8)
    ax[2].set_ylabel("hinge closing speed (rad/s)")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        if math.isfinite(run.lockup_time):
            a.axvline(run.lockup_time, color="k", ls=":", lw=0.8)
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="best")
    ax[0].set_title(title)
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def pareto_figure(rows: list[dict], key: str, label: str, baseline: float | None, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    x = [r[key] for r in rows]
    ax.plot(x, [r["optimal_time_s"] for r in rows], "o-", label="minimum time (DirectCollocation)")
    if any(r.get("toppra_time_s") is not None for r in rows):
        ax.plot(x, [r.get("toppra_time_s") for r in rows], "x--", label="TOPP-RA")
    if baseline is not None:
        ax.axhline(baseline, color="k", ls=":", label="the driver's profile")
    ax.set_xlabel(label)
    ax.set_ylabel("deployment time (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def write_outputs(out: Path, study: MinTimeStudy) -> dict[str, str]:
    """Every file of a study under `out` (the caller's result_dir); summary.json names them relative to `out`."""
    summary, model, profile, run, series = study.summary, study.model, study.profile, study.run, study.series
    what = "minimum-time stow" if profile.stow else "minimum-time deployment"
    title = f"{what}, {model.cables} unit{'s' if model.cables > 1 else ''}"
    files = {
        "profile_csv": write_csv(out / "profile.csv", [dict(zip(series, vals, strict=True)) for vals in zip(*series.values(), strict=True)]),
        "profile_png": profile_figure(series, out / "profile.png", title, profile.limits, profile.stow),
        "table3_csv": write_csv(out / "table3.csv", table3_rows(model.cables, summary.get("baseline_lockup_time_s"), profile.duration,
                                                                summary.get("toppra_time_s"), summary.get("replay_lockup_time_s"))),
    }
    if run is not None:
        files["replay_png"] = replay_figure(series, run, out / "replay.png", f"{title}: replay in the full SAP Diagram")
        files["replay_csv"] = write_csv(out / "replay.csv", [{"time": a, "s": b, "sd": c, "reel_speed": d} for a, b, c, d in
                                                             zip(run.time, run.s, run.sd, run.reel_speed, strict=True)])
        files["replay_tension_csv"] = write_csv(out / "replay_tension.csv", [{"time": a, "tension_min": b, "tension_max": c} for a, b, c in
                                                                             zip(run.load_time, run.tension, run.tension_max, strict=True)])
    if study.meshcat is not None and run is not None:
        from tsdtm_drake.outputs.animate import label_recording

        lock, end = run.lockup_time, run.simulated_s
        phases = [(0.0, lock, "deploying: the optimised winch command"), (lock, end + 1.0, "locked (winch stopped)")]
        head = f"{summary['aperture_m']:g} m / {summary['units']} unit(s): {what} replayed in the full SAP Diagram, lock-up at {lock:.2f} s"
        files["recording"] = write_text(out / "replay.html", label_recording(study.meshcat.StaticHtml(), head, phases, end))
    files = {k: Path(v).name for k, v in files.items()}
    write_json(out / "summary.json", summary | {"files": files})
    return files
