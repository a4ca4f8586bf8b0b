"""A reliability study's files: the folder store the study appends to (samples.csv, study.json, pending.json), the
summary, and the figures (histograms, P(lock-up) against the number of samples, sensitivities, worst beside nominal).

samples.csv grows as samples finish (each append is one write, flushed to disk, with Ctrl-C held back for it); the
other files are written atomically (outputs.io)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from tsdtm_drake.outputs.io import ensure_dir, save_figure, sigint_deferred, write_json, write_text
from tsdtm_drake.reliability.stats import LOADS, running_p
from tsdtm_drake.reliability.study import PENDING_JSON, SAMPLES_CSV, STUDY_JSON, SUMMARY_JSON

FIGURES = ("histograms.png", "p_lockup.png", "sensitivity.png", "worst_vs_nominal.png")
OWNS = (SAMPLES_CSV, STUDY_JSON, PENDING_JSON, SUMMARY_JSON, *FIGURES)


class StudyFiles:
    """reliability.study.StudyStore in a folder (made at the first row)."""

    def __init__(self, folder: str | Path, parameter: str = "--output"):
        self.folder, self.parameter = Path(folder), parameter

    def _path(self, name: str) -> Path:
        return self.folder / name

    def read(self) -> tuple[dict | None, str | None, list[dict]]:
        def text(name):
            p = self._path(name)
            return p.read_text(encoding="utf-8") if p.is_file() else None

        study, pending = text(STUDY_JSON), text(PENDING_JSON)
        return (json.loads(study) if study else None, text(SAMPLES_CSV), json.loads(pending) if pending else [])

    def start(self, study: dict, header: str) -> None:
        ensure_dir(self.folder, self.parameter)
        write_json(self._path(STUDY_JSON), study, self.parameter)
        write_text(self._path(SAMPLES_CSV), header, self.parameter)

    def append(self, text: str) -> None:
        try:
            with sigint_deferred(), open(self._path(SAMPLES_CSV), "a", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            from tsdtm_drake.errors import OutputError

            raise OutputError(self.parameter, f"cannot append to '{self._path(SAMPLES_CSV)}': {e.strerror or e}") from None

    def rewrite(self, text: str) -> None:
        write_text(self._path(SAMPLES_CSV), text, self.parameter)

    def save_pending(self, rows: list[dict]) -> None:
        if self.folder.is_dir():
            write_json(self._path(PENDING_JSON), rows, self.parameter)

    def clear_pending(self) -> None:
        p = self._path(PENDING_JSON)
        if p.exists():
            p.unlink()

    def write_summary(self, summary: dict) -> Path:
        return write_json(self._path(SUMMARY_JSON), summary, self.parameter)


def _floats(rows, key):
    out = []
    for r in rows:
        try:
            out.append(float(r[key]))
        except (KeyError, TypeError, ValueError):
            out.append(np.nan)
    return np.array(out)


def _load(x: float, fmt: str) -> str:
    """A load in newtons for a figure's note; a dash where the sample has none (NaN: it did not lock)."""
    return f"{x:{fmt}} N" if math.isfinite(x) else "—"


def _no_loads(key: str, summary: dict) -> str:
    """Why a load panel is empty: the reduced plant's load model gives no loads for a sample that did not lock; the rigid
    weld has no latch load."""
    if key in ("peak_latch_load_N", "peak_joint_force_N") and summary.get("plant") == "reduced":
        return "none: no sample locked\n(reduced plant's load model)"
    return "none recorded\n(rigid weld latch)" if key == "peak_latch_load_N" else "none"


def figures(rows: list[dict], summary: dict, folder: str | Path, worst: tuple[dict, dict] | None = None,
            nominal: tuple[dict, dict] | None = None) -> dict[str, Path]:
    """The study's figures from its rows and summary; `worst` and `nominal`: (row, series) of two re-run samples."""
    import matplotlib.pyplot as plt

    folder = Path(folder)
    files = {}
    locked = [r for r in rows if r["outcome"] == "locked"]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.2))
    for ax, key, label in zip(axes, ("time_s", *LOADS), ("lock-up time (s)", "peak cable tension (N)", "peak latch load (N)",
                                                           "peak joint force (N)"), strict=True):
        x = _floats(locked if key == "time_s" else rows, key)
        x = x[np.isfinite(x)]
        if len(x):
            ax.hist(x, bins=max(5, min(40, len(x) // 3)), color="0.4")
        else:
            ax.text(0.5, 0.5, _no_loads(key, summary), ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(label)
    axes[0].set_ylabel("samples")
    fig.suptitle(f"{summary['samples']} samples, {summary['lockups']} locked")
    files["histograms"] = save_figure(fig, folder / "histograms.png")
    plt.close(fig)

    n, p, lo, hi = running_p(rows)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.fill_between(n, lo, hi, color="0.85", label="95 % Clopper-Pearson interval")
    ax.plot(n, p, "k-", label="P(lock-up)")
    ax.set_xlabel("samples")
    ax.set_ylabel("P(lock-up)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="lower right")
    files["p_lockup"] = save_figure(fig, folder / "p_lockup.png")
    plt.close(fig)

    sens = summary["sensitivity"]
    outputs = [k for k in ("time_s", *LOADS) if k in sens]
    names = sorted({name for k in outputs for name, v in sens[k].items() if v is not None})
    fig, ax = plt.subplots(figsize=(8, max(2.5, 0.3 * len(names) + 1)))
    if names:
        y = np.arange(len(names))
        width = 0.8 / max(1, len(outputs))
        for j, k in enumerate(outputs):
            ax.barh(y + j * width, [sens[k].get(name) or 0.0 for name in names], height=width, label=k)
        ax.set_yticks(y + 0.4 - width / 2, names)
        ax.axvline(0, color="k", lw=0.5)
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no input varies over the locked samples", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("Spearman rank correlation")
    files["sensitivity"] = save_figure(fig, folder / "sensitivity.png")
    plt.close(fig)

    if worst is not None and nominal is not None:
        fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        reduced = summary.get("plant") == "reduced"
        notes = []
        for (row, s), style, what in ((nominal, "k-", "nominal"), (worst, "r-", f"sample {worst[0]['index']} ({worst[0]['outcome']})")):
            if s is None:
                continue
            axes[0].plot(s["time"], np.degrees(s["fold_rad"]), style, label=what)
            axes[1].plot(s["tension_time"], s["tension_N"], style, lw=0.8)
            loads = [_floats([row], k)[0] for k in LOADS]
            if reduced and np.isfinite(loads[0]):  # the path's series; the load model's peaks (reliability/loads.py) beside it
                axes[1].axhline(loads[0], color=style[0], ls="--", lw=0.8)
                notes.append(f"{what}: peak tension {_load(loads[0], '.1f')}, latch {_load(loads[1], '.0f')}, joint {_load(loads[2], '.0f')}")
        if notes:
            axes[1].text(0.02, 0.9, "load model (dashed: its peak tension)\n" + "\n".join(notes), transform=axes[1].transAxes,
                         va="top", fontsize=7)
        axes[0].set_ylabel("largest chord fold (deg)")
        axes[1].set_ylabel("largest cable tension (N)")
        axes[1].set_xlabel("time (s)")
        axes[0].legend()
        files["worst_vs_nominal"] = save_figure(fig, folder / "worst_vs_nominal.png")
        plt.close(fig)
    return files


def path_recording(mech, series: dict, title: str, frames: int = 121) -> str:
    """A reduced-plant sample's Meshcat recording (self-contained HTML): the ring posed along its closed-loop path at the
    sample's fold history (series 'time', 'fold_rad' of reliability/reduced.py), `frames` keyframes evenly spaced over the
    run; each pose is the closure solve at that fold (deployment/path.solve_fold), so the units move alike, as on the path."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba

    from tsdtm_drake.deployment.path import solve_fold
    from tsdtm_drake.multibody.plant import load_plant
    from tsdtm_drake.outputs.animate import label_recording, prepare_meshcat, tube_ends, visual_radius

    t, fold = np.asarray(series["time"], dtype=float), np.asarray(series["fold_rad"], dtype=float)
    rp = load_plant(mech, closure="constraint", with_scene_graph=True, visual_radius=visual_radius(mech))
    meshcat = prepare_meshcat(None, np.vstack([tube_ends(mech, 0.0), tube_ends(mech, 1.0)]))
    times = np.linspace(t[0], t[-1], frames)
    period = (times[-1] - times[0]) / (frames - 1)
    params = MeshcatVisualizerParams(default_color=Rgba(0.7, 0.7, 0.7, 1.0))
    params.publish_period = period
    visualizer = MeshcatVisualizer.AddToBuilder(rp.builder, rp.scene_graph, meshcat, params)
    diagram = rp.builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = rp.plant.GetMyMutableContextFromRoot(context)
    visualizer.StartRecording(set_transforms_while_recording=False)
    guess = None
    for k, tk in enumerate(times):
        f = float(np.interp(tk, t, fold))
        if f <= 1e-9:  # straight: the deployed pose
            cfg = mech.unit.config(1.0)
        else:
            cfg, _ = solve_fold(mech, f, guess)
            guess = cfg.theta
        rp.plant.SetPositions(plant_context, rp.q_from_geometry(cfg))
        context.SetTime((k + 0.25) * period)  # keyframe k (animate.record_positions: a quarter frame past t_k)
        diagram.ForcedPublish(context)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    duration = float(times[-1] - times[0])
    return label_recording(meshcat.StaticHtml(), title, [(0.0, duration, "reduced plant: posed along the closed-loop path")], duration)
