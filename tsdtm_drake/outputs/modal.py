"""What a modal analysis writes: mode tables (with the FE cross-check computed by structure.studies), a PNG sheet,
a Meshcat recording of mode shapes and the study plots."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Line3DCollection
from scipy.spatial.transform import Rotation

from tsdtm_drake.config import palette
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.outputs.io import save_figure, write_text
from tsdtm_drake.structure.elements import link_groups
from tsdtm_drake.structure.modal import ModalProblem, ModalResult
from tsdtm_drake.structure.studies import ConvergenceStudy, FECheck, FrequencyCase, SizeTable

RECORDING_SEGMENTS = 4  # mode-shape recording model: ~1k bodies keeps the HTML near 10 MB
SECONDS_PER_MODE = 4.0
FRAMES_PER_CYCLE = 6


def sheet_colours(mech: Mechanism) -> dict[str, tuple]:
    """Colour per drawn segment group from the shared palette (data/palette.json): link groups, then posts (collars are not drawn)."""
    pal = palette()
    return {g: pal.get(g, pal["_fallback"]) for g in link_groups(mech)} | {"post": pal["post"]}


def modes_rows(result: ModalResult, fe: FECheck | None = None) -> list[dict]:
    """One CSV row per elastic mode: frequency, FE frequency, effective mass and energy fractions, description."""
    rows = []
    for i, f in enumerate(result.frequencies_hz):
        row = {"mode": i + 1, "frequency_hz": f}
        if fe and i < len(fe.fe_frequencies_hz):
            row |= {"fe_frequency_hz": fe.fe_frequencies_hz[i], "relative_difference": fe.relative_difference[i]}
        row |= {f"meff_{k}": v for k, v in result.effective_mass_fractions[i].items()}
        row |= {f"ke_{k}": v for k, v in result.energy_fractions[i].items()}
        rows.append(row | {"description": result.descriptions[i]})
    return rows


def modes_markdown(result: ModalResult, fe: FECheck | None = None, title: str = "Elastic modes") -> str:
    head = "| mode | f (Hz) |" + (" FE f (Hz) | Drake - FE |" if fe else "") + " description |"
    sep = "|---:|---:|" + ("---:|---:|" if fe else "") + "---|"
    rows = [f"### {title}", "", f"{result.boundary}, k = {result.segments}, {result.n_dof} DoF, mass {result.total_mass_kg:.2f} kg", "", head, sep]
    for i, (f, d) in enumerate(zip(result.frequencies_hz, result.descriptions, strict=True)):
        extra = ""
        if fe and i < len(fe.fe_frequencies_hz):
            extra = f" {fe.fe_frequencies_hz[i]:.4f} | {100 * fe.relative_difference[i]:+.2f} % |"
        rows.append(f"| {i + 1} | {f:.4f} |{extra} {d} |")
    if result.rigid_body_hz:
        rows += ["", "Rigid-body modes (free-free, reported apart): " + ", ".join(f"{f:.1e} Hz" for f in result.rigid_body_hz)]
    return "\n".join(rows) + "\n"


def _segment_lines(problem: ModalProblem, shape: np.ndarray | None, scale: float) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """World end points of each segment's tube axis, displaced by scale * shape (rigid per body)."""
    st, spl = problem.structure, problem.spl
    drawn = sheet_colours(problem.mech)
    out = []
    for n, seg in st.segments.items():
        if seg.group not in drawn:
            continue
        e = np.zeros(3)
        e[seg.axis] = np.sign(seg.com[seg.axis]) or 1.0
        a = seg.pose.p
        b = a + seg.pose.R @ (seg.length * e)
        if shape is not None and n in spl.v_start:
            i0 = spl.v_start[n]
            w, v = shape[i0:i0 + 3] * scale, shape[i0 + 3:i0 + 6] * scale
            a, b = a + v, b + v + np.cross(w, b - a)
        out.append((a, b, seg.group))
    return out


def _shape_scale(problem: ModalProblem, shape: np.ndarray, fraction: float) -> float:
    """Scale that makes the largest body-origin displacement `fraction` of the ring's span."""
    spl = problem.spl
    disp = max(float(np.linalg.norm(shape[i0 + 3:i0 + 6])) for i0 in spl.v_start.values())
    span = problem.mech.spec.aperture if problem.mech.n_units >= 3 else problem.mech.spec.chord
    return fraction * span / max(disp, 1e-300)


def mode_sheet(problem: ModalProblem, result: ModalResult, path: str | Path, n: int = 6, fraction: float = 0.08) -> Path:
    """PNG: the first n mode shapes, deformed (colour) over undeformed (grey), oblique view."""
    n = min(n, result.shapes.shape[1])
    cols = 3 if n > 4 else n
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(5.6 * cols, 3.5 * rows + 0.4))
    base = _segment_lines(problem, None, 0.0)
    pts = np.array([p for a, b, _ in base for p in (a, b)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.12 * float(np.max(hi - lo))
    lo, hi = lo - pad, hi + pad
    clamp = [seg.pose.p for nme, seg in problem.structure.segments.items() if nme in problem.structure.welded]
    colours = sheet_colours(problem.mech)
    for j in range(n):
        ax = fig.add_subplot(rows, cols, j + 1, projection="3d", proj_type="ortho")
        shape = result.shapes[:, j]
        ax.add_collection3d(Line3DCollection([np.c_[a, b].T for a, b, _ in base], colors="0.82", linewidths=0.6))
        moved = _segment_lines(problem, shape, _shape_scale(problem, shape, fraction))
        ax.add_collection3d(Line3DCollection([np.c_[a, b].T for a, b, _ in moved], colors=[colours[g] for *_, g in moved], linewidths=1.0))
        for c in clamp:
            ax.scatter(*c, color="k", s=30, marker="s")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo), zoom=1.45)
        ax.view_init(elev=30, azim=-62)
        ax.set_axis_off()
        ax.set_title(f"mode {j + 1}: {result.frequencies_hz[j]:.4f} Hz\n{result.descriptions[j].split(';')[0]}", fontsize=9)
    drawn = {g for *_, g in base}  # a variant without some links gets no legend entry for them
    handles = [Line2D([], [], color=c, lw=3, label=g.replace("_", " ")) for g, c in colours.items() if g in drawn]
    handles += [Line2D([], [], color="0.82", lw=2, label="undeformed")]
    if clamp:  # a free-free ring has no clamped post
        handles += [Line2D([], [], color="k", marker="s", ls="none", label="clamped base post")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9, frameon=False)
    fig.subplots_adjust(bottom=0.08)
    fig.suptitle(f"{problem.mech.spec.aperture:g} m, {problem.mech.n_units} unit(s), {problem.mech.spec.variant}, "
                 f"{result.boundary}, k = {result.segments}: mode shapes (largest displacement drawn at {100 * fraction:.0f} % of the span; "
                 f"grey undeformed{'; black square: clamped base post' if clamp else ''})", fontsize=10)
    return _save(fig, path)


def record_modes(mech: Mechanism, path: str | Path, n: int = 6, boundary: str = "cantilever", stiffness=None,
                 segments: int = RECORDING_SEGMENTS, fraction: float = 0.10, structure=None, title: str | None = None) -> dict:
    """Self-contained Meshcat HTML: mode j oscillates (two cycles) during [SECONDS_PER_MODE (j-1), SECONDS_PER_MODE j) s.

    Solved on its own model with `segments` per tube, so the file stays small (or on `structure`, e.g. a design
    optimum with per-group sections); returns its frequencies.
    """
    from pydrake.geometry import MeshcatVisualizerParams, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    from tsdtm_drake.outputs.animate import frame_camera, label_recording, prepare_meshcat, visual_radius

    meshcat = prepare_meshcat(mech)
    params = MeshcatVisualizerParams(default_color=Rgba(0.7, 0.7, 0.7, 1.0))
    params.publish_period = SECONDS_PER_MODE / (2 * FRAMES_PER_CYCLE)
    problem = ModalProblem(mech, segments, boundary, stiffness, structure=structure, visualizer=(meshcat, params),
                           visual_radius=visual_radius(mech))
    segments, boundary = problem.structure.segments_per_tube, problem.boundary
    result = problem.solve(n, describe_modes=False)
    vis, plant, ctx, root = problem.visualizer, problem.spl.plant, problem.context, problem.root_context
    bodies = {nme: plant.GetBodyByName(nme) for nme in problem.spl.free}
    rest = {nme: b.EvalPoseInWorld(ctx) for nme, b in bodies.items()}
    frame_camera(meshcat, mech, np.array([x.translation() for x in rest.values()]))
    vis.StartRecording(set_transforms_while_recording=False)
    frames = 2 * FRAMES_PER_CYCLE
    for j in range(n):
        shape = result.shapes[:, j]
        scale = _shape_scale(problem, shape, fraction)
        for f in range(frames + 1):
            amp = scale * math.sin(2 * math.pi * f / FRAMES_PER_CYCLE)
            for nme, b in bodies.items():
                i0 = problem.spl.v_start[nme]
                w, v = shape[i0:i0 + 3] * amp, shape[i0 + 3:i0 + 6] * amp
                x0 = rest[nme]
                r = Rotation.from_rotvec(w).as_matrix()
                plant.SetFreeBodyPose(ctx, b, RigidTransform(RotationMatrix(r @ x0.rotation().matrix()), x0.translation() + v))
            root.SetTime(SECONDS_PER_MODE * j + SECONDS_PER_MODE * f / frames * (1 - 1e-6))
            problem.diagram.ForcedPublish(root)
    vis.StopRecording()
    vis.PublishRecording()
    title = (f"{title or f'{mech.spec.aperture:g} m / {mech.n_units} unit(s), {mech.spec.variant}'}, {boundary}: mode shapes "
             f"(k = {segments} model, largest displacement {100 * fraction:.0f} % of the span)")
    phases = [(SECONDS_PER_MODE * j, SECONDS_PER_MODE * (j + 1), f"mode {j + 1}: {f:.4f} Hz") for j, f in enumerate(result.frequencies_hz[:n])]
    out = write_text(path, label_recording(meshcat.StaticHtml(), title, phases, SECONDS_PER_MODE * n), "output")
    return {"path": str(out), "bytes": out.stat().st_size, "segments": segments, "frequencies_hz": result.frequencies_hz,
            "seconds_per_mode": SECONDS_PER_MODE}


# ---- study plots -------------------------------------------------------------------
def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


def plot_convergence(study: ConvergenceStudy, path: str | Path, n: int = 6) -> Path:
    """Frequencies against k (log2), one panel per variant/case, each mode normalised by its finest-k value."""
    groups: dict[str, list] = {}
    for r in study.rows:
        groups.setdefault(f"{r.variant}, {r.units} unit(s)", []).append(r)
    fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.0), squeeze=False)
    for ax, (label, sub) in zip(axes[0], groups.items(), strict=True):
        ks = [r.segments for r in sub]
        for i in range(min(n, *(len(r.frequencies_hz) for r in sub))):
            f = np.array([r.frequencies_hz[i] for r in sub])
            ax.plot(ks, f / f[-1], "o-", ms=3, label=f"mode {i + 1} ({f[-1]:.4g} Hz at k = {ks[-1]})")
        ax.axhspan(1 - study.tol, 1 + study.tol, color="0.9", zorder=0)
        ax.set_xscale("log", base=2)
        ax.set_xticks(ks, [str(k) for k in ks])
        ax.set_ylim(0.95, 1.15)
        ax.set_xlabel("elements per tube k")
        ax.set_ylabel("f / f(finest k)")
        ax.set_title(label, fontsize=10)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Convergence of the rigid-finite-element structural model (band: +-{100 * study.tol:g} %); k = 1 (rigid links) is off scale",
                 fontsize=10)
    return _save(fig, path)


def plot_hinge_sweep(rows: list[FrequencyCase], path: str | Path, paper: dict[str, float] | None = None, label: str = "") -> Path:
    """f1 against the latched-hinge stiffness per variant; the paper's value of the same ring as a dashed line."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for i, variant in enumerate(dict.fromkeys(r.variant for r in rows)):
        sub = [r for r in rows if r.variant == variant]
        colour = f"C{i}"
        ax.plot([dict(r.columns)["hinge_stiffness_Nm_per_rad"] for r in sub], [r.frequencies_hz[0] for r in sub], "o-", color=colour,
                label=f"ours, {variant}")
        if paper and variant in paper:
            ax.axhline(paper[variant], color=colour, ls="--", lw=1, label=f"paper (ANSYS), {variant}: {paper[variant]} Hz")
    ax.set_xscale("log")
    ax.set_xlabel("latched-hinge stiffness about every hinge axis (N m/rad)")
    ax.set_ylabel("first natural frequency (Hz)")
    ax.set_title(f"{label}, cantilevered at the base post" if label else "cantilevered at the base post", fontsize=10)
    ax.set_ylim(0.0, 1.6 * max([r.frequencies_hz[0] for r in rows] + list((paper or {}).values())))  # room for the legend above the lines
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path)


def plot_sizes(table: SizeTable, path: str | Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    alpha = {f.variant: f for f in table.fits}
    for i, variant in enumerate(dict.fromkeys(r.variant for r in table.rows)):
        sub = [r for r in table.rows if r.variant == variant]
        colour = f"C{i}"
        fit = f" (alpha {alpha[variant].alpha_ours:.2f})" if variant in alpha else ""
        ax.plot([r.aperture_m for r in sub], [r.f1_hz for r in sub], "o-", color=colour, label=f"ours, {variant}{fit}")
        have = [r for r in sub if r.paper_f1_hz]
        if have:
            a = alpha[variant].alpha_paper if variant in alpha else None
            ax.plot([r.aperture_m for r in have], [r.paper_f1_hz for r in have], "s--", color=colour, mfc="none",
                    label=f"paper ANSYS, {variant}" + (f" (alpha {a:.2f})" if a is not None else ""))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("aperture D (m)")
    ax.set_ylabel("first natural frequency (Hz)")
    ax.set_title(f"f1 against aperture, {table.units} units, f ~ D^alpha", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)
