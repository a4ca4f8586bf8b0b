"""Figures and files of an uncertainty analysis (tsdtm_drake/uncertainty/run.py): the f1 histogram with a density over it
and f_min marked, the Sobol indices as bars, the result JSON and the evaluated f1 values."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tsdtm_drake.outputs.io import save_figure, write_csv, write_json

UNCERTAINTY_FILES = ("uncertainty.json", "f1_samples.csv", "f1_histogram.png", "sobol.png")


def histogram_figure(an, path: Path, title: str | None = None) -> Path:
    """f1 of the model evaluations as a histogram (density scale), the chaos metamodel's density over it (a Monte Carlo's:
    the chaos fitted to its first <= 200 samples, with the first-order normal too), f_min and the mean marked."""
    import matplotlib.pyplot as plt
    from scipy import stats

    r = an.result
    f_min = r["f_min_hz"]
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    f1 = np.asarray(an.f1_samples_hz)
    lo = min(float(np.min(f1)), f_min) if f1.size else f_min
    hi = max(float(np.max(f1)), f_min) if f1.size else f_min
    if an.f1_density_hz is not None:
        lo, hi = min(lo, float(np.percentile(an.f1_density_hz, 0.05))), max(hi, float(np.percentile(an.f1_density_hz, 99.95)))
    pad = 0.05 * (hi - lo) or 1e-3 * abs(f_min)
    x = np.linspace(lo - pad, hi + pad, 400)
    if f1.size > 1 and np.ptp(f1) > 0:
        what = {"mc": "Monte Carlo samples", "pce": "chaos experimental design (model evaluations)"}.get(r["method"], "model evaluations")
        ax.hist(f1, bins=min(60, max(8, int(np.sqrt(f1.size)))), density=True, color="0.75", edgecolor="0.55", label=f"{what}, n = {f1.size}")
    if an.f1_density_hz is not None and np.ptp(an.f1_density_hz) > 0:
        kde = stats.gaussian_kde(an.f1_density_hz[:20000])
        ch = r.get("chaos_of_the_samples")
        src = f", fitted to the first {ch['evaluations']} samples" if ch else ""
        ax.plot(x, kde(x), color="C0", lw=1.8, label=f"polynomial chaos density ({an.f1_density_hz.size} metamodel points{src})")
    fo = an.first_order
    if r["method"] != "pce" and fo["f1_std_hz"] > 0:
        ax.plot(x, stats.norm.pdf(x, fo["f1_mean_hz"], fo["f1_std_hz"]), color="C2", lw=1.4, ls="--", label="first order (normal)")
    ax.axvline(f_min, color="C3", lw=1.4, ls=":", label=f"f_min = {f_min:g} Hz")
    ax.axvline(r["f1_mean_hz"], color="C1", lw=1.0, label=f"mean f1 = {r['f1_mean_hz']:.5f} Hz")
    ax.set_xlabel("f1 (Hz)")
    ax.set_ylabel("probability density (1/Hz)")
    p = r["p_below_f_min"]
    ax.set_title(title or f"f1 under uncertainty ({r['method']}): P(f1 < f_min) = {p:.3g}", fontsize=10)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=7, frameon=False, loc="lower center", ncol=2)  # below: covers no bar
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def sobol_figure(result: dict, path: Path, title: str | None = None) -> Path | None:
    """First-order and total Sobol indices per input as horizontal bars, largest total first (None without indices)."""
    import matplotlib.pyplot as plt

    first, total = result.get("sobol_first"), result.get("sobol_total")
    if not first:
        return None
    names = sorted(first, key=lambda n: -(total or first)[n])
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(6.4, 0.28 * len(names) + 1.2))
    ax.barh(y - 0.2, [first[n] for n in names], height=0.38, color="C0", label="first order")
    if total:
        ax.barh(y + 0.2, [total[n] for n in names], height=0.38, color="C1", label="total")
    ax.set_yticks(y, [n.replace("_", " ") for n in names], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("Sobol index of f1")
    ax.set_title(title or f"what drives f1 ({result['method']}: {result.get('sobol_method', '')})", fontsize=8)
    ax.legend(fontsize=8, frameon=False, loc="lower right")
    fig.tight_layout()
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def write_uncertainty_outputs(out_dir: Path, an, final_dir: Path | None = None) -> dict[str, str]:
    """uncertainty.json, f1_samples.csv and the figures into out_dir (a result_dir's temporary folder); the paths as they
    will be under `final_dir`."""
    final = Path(out_dir) if final_dir is None else Path(final_dir)
    files = {"json": "uncertainty.json", "csv": "f1_samples.csv", "histogram_png": "f1_histogram.png"}
    write_csv(out_dir / "f1_samples.csv", [{"evaluation": i, "f1_hz": float(f)} for i, f in enumerate(an.f1_samples_hz)])
    histogram_figure(an, out_dir / "f1_histogram.png")
    if sobol_figure(an.result, out_dir / "sobol.png") is not None:
        files["sobol_png"] = "sobol.png"
    paths = {k: str(final / f) for k, f in files.items()}
    an.result["files"] = paths
    write_json(out_dir / "uncertainty.json", an.result)
    return paths
