"""Files from a deployment run: time series CSV, kinematics CSV, plots, recording, summary.json."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tsdtm_drake.config import paper_values
from tsdtm_drake.deployment.kinematics import UnitKinematics
from tsdtm_drake.deployment.run import Deployment, DeploymentResult
from tsdtm_drake.outputs.io import ensure_dir, save_figure, write_csv, write_json, write_text

TABLE3_KEYS = ("intermediate_time_s", "deploy_time_s", "cycle_time_s")


def paper_table3(family: str = "tsdtm") -> dict[str, float]:
    """The paper's Table 3 times for the triple scissor (quoted, from tsdtm_drake/data/reference/paper_values.json), or
    for another family the quoted row of its kind (data/reference/family_comparison.json; its printed values only, none
    if the paper has no row of that kind)."""
    if family == "tsdtm":
        return {k: float(paper_values()["table3_deployment_s"][k]) for k in TABLE3_KEYS}
    return {k: float(v) for k, v in _quoted_row(family).items() if k in TABLE3_KEYS and v is not None}


def _quoted_row(family: str) -> dict:
    import json

    from tsdtm_drake.config import data_root

    rows = json.loads((data_root() / "reference" / "family_comparison.json").read_text(encoding="utf-8"))["table3"]
    return next((r for r in rows if r["family"] == family), {})


def timeseries_rows(res: DeploymentResult) -> list[dict]:
    S = res.series
    rows = []
    for k, t in enumerate(S["time"]):
        rows.append({
            "time_s": round(float(t), 6),
            "cable_length_mean_m": float(np.mean(S["cable_length"][k])),
            "tension_min_N": float(np.min(S["tension"][k])), "tension_mean_N": float(np.mean(S["tension"][k])),
            "tension_max_N": float(np.max(S["tension"][k])), "paid_out_m": float(S["paid_out"][k, 0]),
            "drum_speed_m_s": float(S["winch"][k, 1]), "motor_torque_Nm": float(S["motor_torque"][k, 0]),
            "fold_max_deg": float(np.degrees(np.max(np.abs(S["fold"][k])))),
            "spring_energy_J": float(S["spring_energy"][k]), "kinetic_energy_J": float(S["kinetic_energy"][k]),
            "cable_work_J": float(S["cable_work"][k, 0]),
        })
    return rows


EVENT_LABELS = {"lockup": "lock-up", "hold_end": "hold end", "release": "release", "stowed": "stowed"}


def _event_marks(res: DeploymentResult, merge_s: float) -> list[tuple[float, str]]:
    """The labelled events (EVENT_LABELS; the phase starts that coincide with them are left out), those closer than
    merge_s joined into one label, in time order."""
    marks = sorted((t, EVENT_LABELS[n]) for n, t in res.events.items() if n in EVENT_LABELS and math.isfinite(t))
    out: list[tuple[float, str]] = []
    for t, text in marks:
        if out and t - out[-1][0] < merge_s:
            out[-1] = (out[-1][0], out[-1][1] + " / " + text)
        else:
            out.append((t, text))
    return out


def _events(axes, res: DeploymentResult, label_ax=None) -> None:
    """Event lines on every panel; their labels above `label_ax` (outside the plotting area, so they never sit under a
    legend), staggered in height where neighbours are closer than ~8 % of the time axis."""
    t_end = float(res.series["time"][-1]) if len(res.series["time"]) else 1.0
    marks = _event_marks(res, 0.01 * t_end)
    for ax in axes:
        for t, _ in marks:
            ax.axvline(t, color="0.45", lw=0.8, ls=":")
    if label_ax is None:
        return
    level, last = 0, -math.inf
    for t, text in marks:
        level = level + 1 if t - last < 0.08 * t_end else 0
        last = t
        label_ax.annotate(f"{text} {t:.1f} s", xy=(t, 1.0), xycoords=("data", "axes fraction"), xytext=(0, 3 + 11 * level),
                          textcoords="offset points", ha="center", va="bottom", fontsize=7.5, color="0.25",
                          arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.6})


def _legend(ax, *axes, **kw) -> None:
    """One legend naming the curves of ax and its twins."""
    handles = [h for a in (ax, *axes) for h in a.get_legend_handles_labels()[0]]
    labels = [lab for a in (ax, *axes) for lab in a.get_legend_handles_labels()[1]]
    ax.legend(handles, labels, fontsize=8, **kw)


TORQUE_CAPTION = ("motor torque: dots = the torque the motor applied in the last 10 ms step, sampled at the 50 ms log; "
                  "line = the torque holding the cables, r x total tension")


def figure_names(topo: dict | None) -> dict:
    """The figures' names for a unit topology: the cable's route from its `cable.path` (the TSDTM's "E-O-F"), and the
    topology's optional `figures` block {"cable", "fold", "kinematics_nodes", "kinematics_links"}; without one, the
    TSDTM's (chord folds, nodes A E J P, links L1 L3 L7 L11)."""
    topo = topo or {}
    path = topo.get("cable", {}).get("path", ["E", "O", "F"])
    route = "-".join(p if isinstance(p, str) else f"{p['node']}+{p.get('beyond_m', 0.0):g} m on {p['link']}" for p in path)
    fig = topo.get("figures", {})
    return {"cable": fig.get("cable", f"cable path length {route}"), "fold": fig.get("fold", "chord fold"),
            "kinematics_nodes": tuple(fig.get("kinematics_nodes", ("A", "E", "J", "P"))),
            "kinematics_links": tuple(fig.get("kinematics_links", ("L1", "L3", "L7", "L11")))}


def history_figure(res: DeploymentResult, path: Path, drum_radius: float | None = None, names: dict | None = None) -> Path:
    """The deployment's history; `names` (figure_names) label the cable and the folds (None: the TSDTM's)."""
    names = figure_names(None) if names is None else names
    S, t = res.series, res.series["time"]
    fig, ax = plt.subplots(4, 1, figsize=(10, 11.5), sharex=True, layout="constrained")
    ax[0].plot(t, np.mean(S["cable_length"], axis=1), label=f"{names['cable']} (mean over units)")
    ax[0].set_ylabel("length [m]")
    ax0b = ax[0].twinx()
    ax0b.plot(t, np.degrees(np.max(np.abs(S["fold"]), axis=1)), color="C3", label=f"largest {names['fold']} angle (right axis)")
    ax0b.set_ylabel(f"{names['fold']} [deg]", color="C3")
    _legend(ax[0], ax0b, loc="center right")
    ax[1].fill_between(t, np.min(S["tension"], axis=1), np.max(S["tension"], axis=1), alpha=0.3, label="min-max over cables")
    ax[1].plot(t, np.mean(S["tension"], axis=1), label="mean tension")
    ax[1].set_ylabel("cable tension [N]")
    ax[1].legend(fontsize=8, loc="upper left")
    ax[2].plot(S["joint_force_time"], S["max_joint_force"], color="C2", label="largest joint reaction force")
    ax[2].set_ylabel("largest joint reaction [N]")
    ax[2].legend(fontsize=8, loc="upper left")
    ax[3].plot(t, S["winch"][:, 1], label="drum surface speed (left axis)")
    ax3b = ax[3].twinx()
    ax3b.plot(t, S["motor_torque"][:, 0], ".", ms=2.5, color="C1", alpha=0.6, label="motor torque applied, last step (right)")
    if drum_radius is not None and "tension_load" in S:
        ax3b.plot(S["load_time"], drum_radius * np.sum(S["tension_load"], axis=1), color="C1", lw=1.2,
                  label="motor torque holding the cables, r x total tension (right)")
    ax3b.set_ylabel("motor torque [N m]", color="C1")
    ax[3].set_ylabel("drum speed [m/s]")
    ax[3].set_xlabel("time [s]")
    _legend(ax[3], ax3b, loc="lower left")
    for a in ax:
        a.grid(alpha=0.3)
    _events(list(ax), res, label_ax=ax[0])
    s = res.summary
    fig.suptitle(f"Rope-driven deployment, {s['units']} unit(s), {s['speed_m_s']:g} m/s: lock-up at {s['deploy_time_s']:.1f} s")
    save_figure(fig, path)
    plt.close(fig)
    return path


def energy_figure(res: DeploymentResult, path: Path) -> Path:
    S, t = res.series, res.series["time"]
    fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
    w = S["cable_work"][:, 0] - S["cable_work"][0, 0]
    e = S["spring_energy"] + S["kinetic_energy"] - S["spring_energy"][0] - S["kinetic_energy"][0]
    ax.plot(t, w, label="work done by the cables on the structure")
    ax.plot(t, e, "--", label="kinetic + spring energy (change)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("energy [J]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center left")
    _events([ax], res, label_ax=ax)
    s = res.summary
    gap = float(np.max(np.abs(w - e))) if len(t) else math.nan
    fig.suptitle(f"Energy balance of the deployment, {s['units']} unit(s), {s['speed_m_s']:g} m/s\ncable work against the change "
                 f"in kinetic + spring energy; largest difference {gap:.3g} J", fontsize=10)
    save_figure(fig, path)
    plt.close(fig)
    return path


def _relative_residual(sim: np.ndarray, geo: np.ndarray, floor: float = 0.05) -> np.ndarray:
    """|sim - geo| / |sim| in %, NaN where |sim| is below floor x its largest value (the agreement metric's own rule)."""
    mag, err = (np.linalg.norm(sim, axis=-1), np.linalg.norm(sim - geo, axis=-1)) if sim.ndim > 1 else (np.abs(sim), np.abs(sim - geo))
    out = 100 * err / np.where(mag > 0, mag, np.inf)
    return np.where(mag > floor * mag.max(), out, np.nan)


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Time spans where mask is true (between sample midpoints)."""
    if not mask.any():
        return []
    edges = np.r_[t[0], 0.5 * (t[1:] + t[:-1]), t[-1]]
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = edges[i]
        if not m and start is not None:
            out.append((start, edges[i]))
            start = None
    if start is not None:
        out.append((start, edges[-1]))
    return out


def kinematics_figure(k: UnitKinematics, path: Path, nodes=("A", "E", "J", "P"), acc_where: np.ndarray | None = None,
                      window: str = "", links=("L1", "L3", "L7", "L11")) -> Path:
    """Paper Fig. 7 cross-check: simulation (solid) over geometry (dashed) per channel (the `nodes` and `links` the unit
    has), each with a residual panel |sim - geo| / |sim| below, on the samples the agreement is computed on;
    accelerations not compared are shaded."""
    fig, ax = plt.subplots(4, 2, figsize=(12, 11), sharex=True, layout="constrained", height_ratios=[2.2, 1, 2.2, 1])
    links = [x for x in links if x in k.links]
    acc_ok = np.ones(len(k.time), bool) if acc_where is None else np.asarray(acc_where, bool)
    off = k.off_path
    for n in [x for x in nodes if x in k.nodes]:
        j = k.nodes.index(n)
        line, = ax[0, 0].plot(k.time, np.linalg.norm(k.v_sim[:, j], axis=1), lw=1.6, label=f"{n} simulation")
        c = line.get_color()
        ax[0, 0].plot(k.time, np.linalg.norm(k.v_geo[:, j], axis=1), "--", color="k", lw=0.8)
        ax[1, 0].plot(k.time, _relative_residual(k.v_sim[:, j], k.v_geo[:, j]), color=c, lw=1)
        ax[2, 0].plot(k.time, np.linalg.norm(k.a_sim[:, j], axis=1), color=c, lw=1.6, label=f"{n} simulation")
        ax[2, 0].plot(k.time, np.linalg.norm(k.a_geo[:, j], axis=1), "--", color="k", lw=0.8)
        ax[3, 0].plot(k.time, np.where(acc_ok, _relative_residual(k.a_sim[:, j], k.a_geo[:, j]), np.nan), color=c, lw=1)
    for link in links:
        j = k.links.index(link)
        line, = ax[0, 1].plot(k.time, k.w_sim[:, j], lw=1.6, label=f"{link} simulation")
        c = line.get_color()
        ax[0, 1].plot(k.time, k.w_geo[:, j], "--", color="k", lw=0.8)
        ax[1, 1].plot(k.time, _relative_residual(k.w_sim[:, j], k.w_geo[:, j]), color=c, lw=1)
        ax[2, 1].plot(k.time, k.alpha_sim[:, j], color=c, lw=1.6, label=f"{link} simulation")
        ax[2, 1].plot(k.time, k.alpha_geo[:, j], "--", color="k", lw=0.8)
        ax[3, 1].plot(k.time, np.where(acc_ok, _relative_residual(k.alpha_sim[:, j], k.alpha_geo[:, j]), np.nan), color=c, lw=1)
    titles = [[f"(a) linear velocity relative to {k.pivot} [m/s]", "(b) angular velocity [rad/s]"],
              ["residual of (a): |sim - geo| / |sim| [%]", "residual of (b): |sim - geo| / |sim| [%]"],
              [f"(c) linear acceleration relative to {k.pivot} [m/s^2]", "(d) angular acceleration [rad/s^2]"],
              ["residual of (c) [%]", "residual of (d) [%]"]]  # where |sim| > 5 % of its largest value, as the metric
    for r in range(4):
        for c in range(2):
            a = ax[r, c]
            a.set_title(titles[r][c], fontsize=10)
            a.grid(alpha=0.3)
            if r % 2:
                a.axhline(1.0, color="0.3", lw=0.8, ls="-.")
                a.set_yscale("log")
                a.set_ylim(1e-3, 5.0)
            if r >= 2:
                for t0, t1 in _spans(k.time, ~acc_ok):
                    a.axvspan(t0, t1, color="0.88", zorder=0)
            if r == 3:
                a.set_xlabel("time [s]")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    extra = [Line2D([], [], color="k", ls="--", lw=0.8, label="geometry (exact closed-loop tangent)"),
             Line2D([], [], color="0.3", ls="-.", lw=0.8, label="1 % (residual panels)"), Patch(color="0.88", label="accelerations not compared")]
    for a in (ax[0, 0], ax[0, 1]):
        h, lab = a.get_legend_handles_labels()
        a.legend(h + extra[:1], lab + [extra[0].get_label()], fontsize=7, ncol=2)
    fig.legend(handles=extra, loc="outside lower center", ncol=3, fontsize=8)
    fig.suptitle(f"Unit kinematics during deployment (paper Fig. 7): simulation vs closed-loop geometry; velocities within "
                 f"{100 * k.velocity_agreement():.2f} %, accelerations within {100 * k.acceleration_agreement(where=acc_where):.2f} %"
                 + (f"\n{window}" if window else "")
                 + (f"\n{int(off.sum())} sample(s) past the dead centre (theta > theta_d): off the closed loop, not compared" if off.any() else ""),
                 fontsize=10)
    save_figure(fig, path)
    plt.close(fig)
    return path


def comparison_rows(summary: dict, family: str = "tsdtm") -> list[dict]:
    out = []
    for key, paper in paper_table3(family).items():
        ours = summary.get(key, math.nan)
        out.append({"quantity": key, "paper_table3": paper, "ours": round(ours, 3),
                    "deviation_pct": round(100 * (ours - paper) / paper, 2) if math.isfinite(ours) else None})
    return out


def write_outputs(dep: Deployment, res: DeploymentResult, out_dir: str | Path, recording: bool = True, design: dict | None = None) -> dict[str, Path]:
    """Write what the run computed (series, kinematic cross-check, summary): nothing is computed here. `design` (the
    RingSpec as data, outputs.io.design_record) goes into summary.json."""
    out = ensure_dir(out_dir, "-o/--output")
    files: dict[str, Path] = {}
    files["timeseries"] = write_csv(out / "timeseries.csv", timeseries_rows(res))
    names = figure_names(dep.mech.unit.topo)
    if res.kinematics is not None:
        files["kinematics"] = write_csv(out / "kinematics_unit0.csv", res.kinematics.rows())
        a, seq = dep.config.analysis, dep.config.sequence
        window = (f"compared from {seq.ramp + a.kinematics_delay:g} s (start ramp {seq.ramp:g} s + {a.kinematics_delay:g} s: the start-up "
                  f"transient is left out) to lock-up, where unit 0's largest {names['fold']} > {math.degrees(a.kinematics_fold):g} deg; "
                  "accelerations "
                  f"where it is > {math.degrees(a.kinematics_fold_acc):g} deg (shaded: not compared)")
        files["kinematics_png"] = kinematics_figure(res.kinematics, out / "kinematics_unit0.png", names["kinematics_nodes"],
                                                    res.acc_where, window, names["kinematics_links"])
    files["history_png"] = history_figure(res, out / "deployment_history.png", dep.config.winch.reel_radius, names)
    files["energy_png"] = energy_figure(res, out / "energy.png")
    summary = dict(res.summary)
    summary["events_s"] = res.events
    family = dep.mech.unit.topo.get("name", "tsdtm")
    quoted = paper_values()["table3_deployment_s"] if family == "tsdtm" else _quoted_row(family)
    summary["paper_table3"] = {"values_quoted_not_computed": quoted}  # the paper's row of this family's kind
    summary["comparison"] = comparison_rows(summary, family)
    if design is not None:
        summary["design"] = design
    if recording and dep.meshcat is not None:
        files["recording"] = write_text(out / "deployment.html", dep.meshcat.StaticHtml())
    files["summary"] = write_json(out / "summary.json", summary)
    return files
