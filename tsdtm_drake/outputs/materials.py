"""Figures of the materials study: Ashby/Pareto chart, SVM decision boundary, thermal deformed shape, GA-SQP-NN fit."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tsdtm_drake.config import Material
from tsdtm_drake.outputs.io import save_figure

SPEC_LABEL = "specific modulus E/rho (MJ/kg)"  # the same axis, log scale, on both material charts
CTE_UNIT = "1e-6 /K"


def _place_labels(ax, points: list[tuple[float, float, str]], fontsize: float, avoid=()) -> None:
    """Name every point without overlaps: for each (from the top down) the first of a ring of offsets, growing, where
    the label's box overlaps no marker, no label placed before and nothing in `avoid` (display boxes, e.g. the
    legend) and stays inside the axes; a label moved away from its point gets a thin leader line."""
    import math

    from matplotlib.transforms import Bbox

    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    px_per_pt = fig.dpi / 72.0
    taken = [*avoid]
    pix = [ax.transData.transform((x, y)) for x, y, _ in points]
    taken += [Bbox.from_bounds(px - 4 * px_per_pt, py - 4 * px_per_pt, 8 * px_per_pt, 8 * px_per_pt) for px, py in pix]
    order = sorted(range(len(points)), key=lambda i: (-pix[i][1], pix[i][0]))
    for i in order:
        x, y, text = points[i]
        chosen = None
        for radius in (4, 9, 15, 22, 30, 40, 52):  # points
            for deg in (30, 150, -30, -150, 0, 180, 90, -90):
                dx, dy = radius * math.cos(math.radians(deg)), radius * math.sin(math.radians(deg))
                kw = dict(xytext=(dx, dy), textcoords="offset points", fontsize=fontsize,
                          ha="left" if dx > 1 else ("right" if dx < -1 else "center"),
                          va="bottom" if dy > 1 else ("top" if dy < -1 else "center"))
                t = ax.annotate(text, (x, y), **kw)
                box = t.get_window_extent(renderer)
                t.remove()
                if frame.contains(box.x0, box.y0) and frame.contains(box.x1, box.y1) and not any(box.overlaps(b) for b in taken):
                    chosen = (kw, box, radius)
                    break
            if chosen:
                break
        if chosen is None:  # crowded beyond every offset: at the first, overlapping
            kw = dict(xytext=(4, 2), textcoords="offset points", fontsize=fontsize)
            chosen = (kw, None, 4)
        kw, box, radius = chosen
        if radius > 4:  # moved away from its point: a thin leader line to it
            kw["arrowprops"] = dict(arrowstyle="-", lw=0.6, color="0.3", shrinkA=0, shrinkB=3)
        ax.annotate(text, (x, y), **kw)
        if box is not None:
            taken.append(box)


def ashby_plot(rows: list[Material], table: list[dict], path: str | Path, selected: str | None = None) -> Path:
    """Specific modulus against |CTE| (log-log), Pareto front (max E/rho, min |CTE|) joined, the label rule's lines."""
    from tsdtm_drake.optimize.design.materials import CTE_MAX, SPECIFIC_MODULUS_MIN

    by = {r["name"]: r for r in table}
    fig, ax = plt.subplots(figsize=(9.0, 6.4))
    pts = [(m, by[m.name]["E/rho"], abs(m.cte)) for m in rows if by[m.name]["E/rho"] is not None and m.cte is not None]
    classes = sorted({m.material_class for m, _, _ in pts})
    cmap = plt.get_cmap("tab20")
    for i, c in enumerate(classes):
        sel = [(x, max(y, 1e-8)) for m, x, y in pts if m.material_class == c]
        ax.scatter([s[0] / 1e6 for s in sel], [s[1] * 1e6 for s in sel], color=cmap(i % 20), label=c, s=30, zorder=3)
    front = sorted((x, y) for m, x, y in pts if by[m.name]["pareto_E/rho_vs_CTE"])
    if front:
        ax.plot([f[0] / 1e6 for f in front], [max(f[1], 1e-8) * 1e6 for f in front], "k--", lw=1, label="Pareto front", zorder=2)
    if selected:
        for m, x, y in pts:
            if m.name == selected:
                ax.scatter([x / 1e6], [max(y, 1e-8) * 1e6], s=160, facecolors="none", edgecolors="r", zorder=4, label=f"selected: {selected}")
    ax.axvline(SPECIFIC_MODULUS_MIN / 1e6, color="b", ls=":", lw=1, label=f"rule: E/rho = {SPECIFIC_MODULUS_MIN / 1e6:g} MJ/kg")
    ax.axhline(CTE_MAX * 1e6, color="b", ls="--", lw=0.8, label=f"rule: |CTE| = {CTE_MAX:g} /K")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(SPEC_LABEL)
    ax.set_ylabel(f"|CTE| ({CTE_UNIT}), log scale")
    ax.set_title("Candidates: stiffness per mass vs thermal expansion (* = paper's rows); suitable: right of the dotted line, "
                 "below the dashed one", fontsize=9)
    ax.grid(True, which="both", lw=0.3)
    ax.margins(x=0.12, y=0.12)
    leg = ax.legend(fontsize=6, loc="lower left", ncol=2)
    fig.canvas.draw()
    _place_labels(ax, [(x / 1e6, max(y, 1e-8) * 1e6, m.name + ("*" if m.paper_row else "")) for m, x, y in pts], 6,
                  avoid=[leg.get_window_extent(fig.canvas.get_renderer())])
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def svm_boundary_plot(rows: list[Material], path: str | Path, spec_min: float, cte_max: float) -> Path:
    """An RBF SVC trained on the two label features (log10 E/rho, CTE), its decision boundary and the rule's lines, on
    the Ashby chart's axis for E/rho (MJ/kg, log). The title gives the accuracy the same way as `tsdtm materials` does
    (stratified 5-fold CV, same seed) for both this two-feature SVC and the selection's four-feature SVM."""
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from tsdtm_drake.optimize.design.materials import suitable, train_svm

    data = [(np.log10(m.youngs_modulus / m.density), m.cte * 1e6, suitable(m), m.name) for m in rows
            if None not in (m.youngs_modulus, m.density, m.cte)]
    x = np.array([[d[0], d[1]] for d in data])
    y = np.array([int(d[2]) for d in data])
    _, rep = train_svm(rows)  # the selection's SVM: what `tsdtm materials` prints
    clf = make_pipeline(StandardScaler(), SVC(kernel="rbf", C=10.0, gamma="scale"))
    cv = cross_val_score(clf, x, y, cv=StratifiedKFold(rep.cv_folds, shuffle=True, random_state=0))
    clf.fit(x, y)
    gx, gy = np.meshgrid(np.linspace(x[:, 0].min() - 0.2, x[:, 0].max() + 0.2, 300), np.linspace(x[:, 1].min() - 2, x[:, 1].max() + 2, 300))
    z = clf.decision_function(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    mj = 10 ** gx / 1e6  # the Ashby chart's axis
    fig, ax = plt.subplots(figsize=(9.0, 6.4))
    ax.contourf(mj, gy, z > 0, levels=[-0.5, 0.5, 1.5], colors=["#f3d6d6", "#d6ecd6"], alpha=0.8)
    ax.contour(mj, gy, z, levels=[0], colors="k", linewidths=1)
    for lab, mk, col in ((1, "o", "g"), (0, "x", "r")):
        s = y == lab
        ax.scatter(10 ** x[s, 0] / 1e6, x[s, 1], marker=mk, c=col, label="suitable (rule)" if lab else "unsuitable (rule)", zorder=3)
    ax.axvline(spec_min / 1e6, color="b", ls=":", lw=1, label=f"rule: E/rho = {spec_min / 1e6:g} MJ/kg")
    for sgn in (-1, 1):
        ax.axhline(sgn * cte_max * 1e6, color="b", ls="--", lw=0.8, label=f"rule: |CTE| = {cte_max:g} /K" if sgn > 0 else None)
    ax.plot([], [], "k-", lw=1, label="SVC boundary (two features)")
    ax.set_xscale("log")
    ax.set_xlabel(SPEC_LABEL)
    ax.set_ylabel(f"CTE ({CTE_UNIT}), signed")
    ax.set_title(f"SVC (RBF) on the two label features, drawn: {rep.cv_folds}-fold CV accuracy {cv.mean():.3f} +- {cv.std():.3f} "
                 f"(training {clf.score(x, y):.3f})\nthe selection's SVM (four features, `tsdtm materials`): {rep.cv_folds}-fold CV "
                 f"accuracy {rep.cv_accuracy:.3f} +- {rep.cv_accuracy_std:.3f}", fontsize=9)
    leg = ax.legend(fontsize=7, loc="upper right")
    fig.canvas.draw()
    _place_labels(ax, [(10 ** d[0] / 1e6, d[1], d[3]) for d in data], 5.5, avoid=[leg.get_window_extent(fig.canvas.get_renderer())])
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def deformed_shape_plot(sol, path: str | Path, scale: float | None = None) -> tuple[Path, float]:
    """Top view of the undeformed and exaggerated deformed frame (scale in the title), and the top-ring residuals around the ring."""
    from tsdtm_drake.structure.thermal import fit_residuals

    pts, disp = sol.node_points, sol.node_displacements
    size = np.ptp(np.array(list(pts.values()))[:, 0])
    dmax = max(float(np.max(np.abs(np.array(list(disp.values()))))), 1e-30)
    scale = float(scale if scale is not None else 10 ** np.floor(np.log10(0.05 * size / dmax)))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.8))
    for a, b in sol.members:
        p, q = pts[a], pts[b]
        ax.plot([p[0], q[0]], [p[1], q[1]], color="0.8", lw=0.5)
        pd, qd = p + scale * disp[a], q + scale * disp[b]
        ax.plot([pd[0], qd[0]], [pd[1], qd[1]], color="C3", lw=0.6)
    ax.set_aspect("equal")
    ax.set_title(f"top view: grey undeformed, red deformed x {scale:g}", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    _, res_r, res_z = fit_residuals(sol.top_points, sol.top_displacements)
    theta = np.degrees(np.arctan2(sol.top_points[:, 1], sol.top_points[:, 0])) % 360
    order = np.argsort(theta)
    bx.plot(theta[order], 1e6 * res_r[order], "o-", ms=3, lw=0.8, label="radial, about the best-fit circle")
    bx.plot(theta[order], 1e6 * res_z[order], "s-", ms=3, lw=0.8, label="out of plane, about the best-fit plane")
    bx.axhline(0, color="k", lw=0.5)
    bx.set_xlabel("angle around the ring (deg)")
    bx.set_ylabel("top-ring displacement residual (um)")
    bx.set_title("top-ring nodes (A, B, E of every unit)", fontsize=9)
    bx.legend(fontsize=7)
    r = sol.result
    fig.suptitle(f"{r.material}, {r.case}, {r.boundary}: displacements exaggerated {scale:g} times in the left panel; "
                 f"top-ring rms radial {r.rms_radial_m * 1e6:.2f} um, out of plane {r.rms_out_of_plane_m * 1e6:.2f} um", fontsize=8)
    try:
        return save_figure(fig, path), scale
    finally:
        plt.close(fig)


# The unit's kinematic channels (outputs/deployment.py's kinematics_unit0.csv): what each is and its unit.
CHANNELS = {"v_A_m_s": ("linear velocity of A", "m/s"), "w_L1_rad_s": ("angular velocity of L1", "rad/s"),
            "a_A_m_s2": ("linear acceleration of A", "m/s^2"), "alpha_L1_rad_s2": ("angular acceleration of L1", "rad/s^2")}


def _channel_axis_label(name: str) -> str:
    """The y label of a channel: a kinematics column by its quantity and unit, or a 'QUANTITY, UNIT' title split."""
    if name in CHANNELS:
        q, unit = CHANNELS[name]
        return f"{q} ({unit})"
    if ", " in name:
        q, unit = name.rsplit(", ", 1)
        return f"{q.split(') ', 1)[-1]} ({unit})"
    return name


def kinematic_fit_plot(curves: dict, path: str | Path) -> Path:
    """Fig. 7-style: each channel's plant curve, the GA-SQP-NN and the MLPRegressor fits, held-out times marked; each
    panel's y axis names its quantity and unit."""
    names = list(curves)
    fig, axes = plt.subplots(2, (len(names) + 1) // 2, figsize=(11, 7.4), squeeze=False)
    for ax, n in zip(axes.ravel(), names, strict=False):
        c = curves[n]
        ax.plot(c["t"], c["y"], "k-", lw=1.2, label="plant (Drake)")
        ax.plot(c["t"], c["ga_sqp"], "C0--", lw=1, label=f"GA-SQP-NN (held-out rms {c['ga_sqp_rms']:.3g})")
        ax.plot(c["t"], c["mlp"], "C1:", lw=1.2, label=f"MLPRegressor lbfgs (held-out rms {c['mlp_rms']:.3g})")
        te = c["test_mask"]
        ax.plot(np.asarray(c["t"])[te], np.asarray(c["y"])[te], "k.", ms=2, label="held-out samples")
        ax.set_title(f"{CHANNELS[n][0]} ({n})" if n in CHANNELS else n, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(_channel_axis_label(n), fontsize=8)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    fig.suptitle("One unit's deployment curves (paper Fig. 7): the plant against the GA-SQP-NN and MLPRegressor fits, "
                 "every 4th sample held out", fontsize=10)
    fig.tight_layout()
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)
