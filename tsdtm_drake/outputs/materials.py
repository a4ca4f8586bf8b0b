"""Figures of the materials study: Ashby/Pareto chart, SVM decision boundary, thermal deformed shape, GA-SQP-NN fit."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tsdtm_drake.config import Material
from tsdtm_drake.outputs.io import save_figure


def ashby_plot(rows: list[Material], table: list[dict], path: str | Path, selected: str | None = None) -> Path:
    """Specific modulus against |CTE| (log-log), Pareto front (max E/rho, min |CTE|) joined."""
    by = {r["name"]: r for r in table}
    fig, ax = plt.subplots(figsize=(7.4, 5.2))
    pts = [(m, by[m.name]["E/rho"], abs(m.cte)) for m in rows if by[m.name]["E/rho"] is not None and m.cte is not None]
    classes = sorted({m.material_class for m, _, _ in pts})
    cmap = plt.get_cmap("tab20")
    for i, c in enumerate(classes):
        sel = [(x, max(y, 1e-8)) for m, x, y in pts if m.material_class == c]
        ax.scatter([s[0] / 1e6 for s in sel], [s[1] * 1e6 for s in sel], color=cmap(i % 20), label=c, s=30, zorder=3)
    for m, x, y in pts:
        ax.annotate(m.name + ("*" if m.paper_row else ""), (x / 1e6, max(y, 1e-8) * 1e6), fontsize=6, xytext=(3, 2), textcoords="offset points")
    front = sorted((x, y) for m, x, y in pts if by[m.name]["pareto_E/rho_vs_CTE"])
    if front:
        ax.plot([f[0] / 1e6 for f in front], [max(f[1], 1e-8) * 1e6 for f in front], "k--", lw=1, label="Pareto front", zorder=2)
    if selected:
        for m, x, y in pts:
            if m.name == selected:
                ax.scatter([x / 1e6], [max(y, 1e-8) * 1e6], s=160, facecolors="none", edgecolors="r", zorder=4, label=f"selected: {selected}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("specific modulus E/rho (MJ/kg)")
    ax.set_ylabel("|CTE| (1e-6 /K)")
    ax.set_title("Candidates: stiffness per mass vs thermal expansion (* = paper's rows)", fontsize=9)
    ax.legend(fontsize=6, loc="lower left", ncol=2)
    ax.grid(True, which="both", lw=0.3)
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def svm_boundary_plot(rows: list[Material], path: str | Path, spec_min: float, cte_max: float) -> Path:
    """An RBF SVC trained on the two label features (log10 E/rho, CTE), its decision boundary and the rule's lines."""
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from tsdtm_drake.optimize.design.materials import suitable

    data = [(np.log10(m.youngs_modulus / m.density), m.cte * 1e6, suitable(m), m.name) for m in rows
            if None not in (m.youngs_modulus, m.density, m.cte)]
    x = np.array([[d[0], d[1]] for d in data])
    y = np.array([int(d[2]) for d in data])
    clf = make_pipeline(StandardScaler(), SVC(kernel="rbf", C=10.0, gamma="scale")).fit(x, y)
    gx, gy = np.meshgrid(np.linspace(x[:, 0].min() - 0.2, x[:, 0].max() + 0.2, 300), np.linspace(x[:, 1].min() - 2, x[:, 1].max() + 2, 300))
    z = clf.decision_function(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    ax.contourf(gx, gy, z > 0, levels=[-0.5, 0.5, 1.5], colors=["#f3d6d6", "#d6ecd6"], alpha=0.8)
    ax.contour(gx, gy, z, levels=[0], colors="k", linewidths=1)
    for lab, mk, col in ((1, "o", "g"), (0, "x", "r")):
        s = y == lab
        ax.scatter(x[s, 0], x[s, 1], marker=mk, c=col, label="suitable (rule)" if lab else "unsuitable (rule)", zorder=3)
    for d in data:
        ax.annotate(d[3], (d[0], d[1]), fontsize=5.5, xytext=(3, 2), textcoords="offset points")
    ax.axvline(np.log10(spec_min), color="b", ls=":", lw=1, label="rule: E/rho = 50 MJ/kg")
    for s in (-1, 1):
        ax.axhline(s * cte_max * 1e6, color="b", ls="--", lw=0.8)
    ax.set_xlabel("log10 specific modulus E/rho (m^2/s^2)")
    ax.set_ylabel("CTE (1e-6 /K)")
    ax.set_title(f"SVC (RBF) decision boundary in two features; training accuracy {clf.score(x, y):.2f}", fontsize=9)
    ax.legend(fontsize=7)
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


def kinematic_fit_plot(curves: dict, path: str | Path) -> Path:
    """Fig. 7-style: each channel's plant curve, the GA-SQP-NN and the MLPRegressor fits, held-out times marked."""
    names = list(curves)
    fig, axes = plt.subplots(2, (len(names) + 1) // 2, figsize=(11, 7), squeeze=False)
    for ax, n in zip(axes.ravel(), names, strict=False):
        c = curves[n]
        ax.plot(c["t"], c["y"], "k-", lw=1.2, label="plant (Drake)")
        ax.plot(c["t"], c["ga_sqp"], "C0--", lw=1, label=f"GA-SQP-NN (held-out rms {c['ga_sqp_rms']:.3g})")
        ax.plot(c["t"], c["mlp"], "C1:", lw=1.2, label=f"MLPRegressor lbfgs (held-out rms {c['mlp_rms']:.3g})")
        te = c["test_mask"]
        ax.plot(np.asarray(c["t"])[te], np.asarray(c["y"])[te], "k.", ms=2, label="held-out samples")
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    fig.tight_layout()
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)
