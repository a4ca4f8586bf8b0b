"""The deterministic and the reliability-based optimum side by side: mass, and f1's Monte Carlo distribution against f_min."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tsdtm_drake.outputs.io import save_figure


def reliability_figure(det: dict, rel: dict, f_min: float, path: str | Path, target: float) -> Path:
    """det, rel: {"mass_kg", "mc": mc_check's result (f1_hz, p_meets_f_min, p_meets_f_min_ci95)} of each optimum."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9.5, 3.8), gridspec_kw={"width_ratios": [1, 2.4]})
    names = ["deterministic", f"reliability-based\n(P >= {target:g})"]
    masses = [det["mass_kg"], rel["mass_kg"]]
    bars = ax[0].bar(names, masses, color=["C0", "C1"], width=0.6)
    for b, m in zip(bars, masses, strict=True):
        ax[0].annotate(f"{m:.2f} kg", (b.get_x() + b.get_width() / 2, m), ha="center", va="bottom", fontsize=8)
    ax[0].set_ylabel("mass (kg)")
    ax[0].set_ylim(0, max(masses) * 1.15)
    ax[0].set_title(f"mass penalty {masses[1] - masses[0]:+.2f} kg ({100 * (masses[1] / masses[0] - 1):+.1f} %)", fontsize=9)
    f_all = np.r_[det["mc"]["f1_hz"], rel["mc"]["f1_hz"]]
    bins = np.linspace(f_all.min(), f_all.max(), 60)
    for d, c, name in ((det, "C0", "deterministic"), (rel, "C1", "reliability-based")):
        mc = d["mc"]
        lo, hi = mc["p_meets_f_min_ci95"]
        ax[1].hist(mc["f1_hz"], bins=bins, color=c, alpha=0.55, density=True,
                   label=f"{name}: P(f1 >= f_min) = {mc['p_meets_f_min']:.4f} [{lo:.4f}, {hi:.4f}]")
    ax[1].axvline(f_min, color="C3", ls=":", lw=1.5, label=f"f_min = {f_min:g} Hz")
    n = len(rel["mc"]["f1_hz"])
    ax[1].set_xlabel(f"converged f1 (Hz), Monte Carlo of {n} samples of the uncertain inputs")
    ax[1].set_ylabel("density (1/Hz)")
    ax[1].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, frameon=False)  # below: covers no bar
    fig.tight_layout()
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)
