"""Files of the minimum-time Pareto sweeps (analyses/trajopt_pareto.py): the CSV of every point and one figure per
swept limit, the deployment driver's profile marked where it sits."""

from __future__ import annotations

from pathlib import Path

from tsdtm_drake.outputs.io import save_figure, write_csv

SWEEP_LABELS = {"max_tension_N": "tension limit per cable T_max (N)", "lockup_speed_rad_s": "lock-up closing-speed limit (rad/s)"}
TODAY_X = {"max_tension_N": "peak_tension_deploy_N", "lockup_speed_rad_s": "lockup_speed_rad_s"}


def pareto_plot(rows: list[dict], sweep: str, today: dict[int, dict], path: Path) -> Path:
    """Minimum deployment time against one limit, one curve per ring (DirectCollocation solid, TOPP-RA crosses);
    the driver's profile as a star at (its peak tension or lock-up closing speed, its lock-up time)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for k, units in enumerate(sorted({r["units"] for r in rows if r["sweep"] == sweep})):
        pts = sorted((r for r in rows if r["sweep"] == sweep and r["units"] == units), key=lambda r: r[sweep])
        col = f"C{k}"
        ok = [r for r in pts if r["optimal_time_s"] is not None]
        ax.plot([r[sweep] for r in ok], [r["optimal_time_s"] for r in ok], "o-", color=col, label=f"{units} unit(s): DirectCollocation")
        top = [r for r in pts if r["toppra_time_s"] is not None]
        ax.plot([r[sweep] for r in top], [r["toppra_time_s"] for r in top], "x", color=col, ms=8, label=f"{units} unit(s): TOPP-RA")
        t = today.get(units)
        if t is not None and t.get(TODAY_X[sweep]) is not None:
            ax.plot([t[TODAY_X[sweep]]], [t["deploy_time_s"]], "*", color=col, ms=14, mec="k",
                    label=f"{units} unit(s): the driver's profile ({t['deploy_time_s']:.1f} s)")
    ax.set_xscale("log")
    ax.set_xlabel(SWEEP_LABELS[sweep])
    ax.set_ylabel("deployment time, stowed to lock-up (s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def write_pareto(out: Path, rows: list[dict], today: dict[int, dict]) -> dict[str, Path]:
    files = {"csv": write_csv(out / "trajopt_pareto.csv", rows)}
    for sweep in SWEEP_LABELS:
        if any(r["sweep"] == sweep for r in rows):
            files[sweep] = pareto_plot(rows, sweep, today, out / f"pareto_{sweep.split('_')[0]}_{sweep.split('_')[1]}.png")
    if today:
        files["today_csv"] = write_csv(out / "trajopt_pareto_today.csv", [{"units": u} | t for u, t in sorted(today.items())])
    return files
