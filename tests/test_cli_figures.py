"""What the figures written by the CLI must show (issue 19): a title on energy.png, y labels on kinematic_fit.png,
the two materials charts on one axis for E/rho with no label over another, and the SVM accuracy as the CLI prints it.

Each figure function is run on its real inputs (the materials database) or on a small synthetic series, with the
figure kept (save_figure captured) so that its artists can be inspected."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest


@pytest.fixture
def kept(monkeypatch, tmp_path):
    """The matplotlib figures the outputs modules save, kept open for inspection."""
    import matplotlib.pyplot as plt

    from tsdtm_drake.outputs import deployment, materials

    figs = []

    def keep(fig, path, dpi: int = 130):
        fig.canvas.draw()
        figs.append(fig)
        return path

    for mod in (deployment, materials):
        monkeypatch.setattr(mod, "save_figure", keep)
    real_close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: None)
    yield figs
    for f in figs:
        real_close(f)


def _label_boxes(ax):
    """Each label's text box (an annotation's own window extent also holds its leader line)."""
    from matplotlib.text import Text

    r = ax.figure.canvas.get_renderer()
    return [(t.get_text(), Text.get_window_extent(t, r)) for t in ax.texts if t.get_text()]


def test_materials_charts_share_the_axis_and_no_label_covers_another(kept, tmp_path):
    from tsdtm_drake.config import materials
    from tsdtm_drake.optimize.design.materials import CTE_MAX, SPECIFIC_MODULUS_MIN, index_table, select, train_svm
    from tsdtm_drake.outputs.materials import ashby_plot, svm_boundary_plot

    rows = list(materials().values())
    ashby_plot(rows, index_table(rows), tmp_path / "a.png", select(rows).selected)
    svm_boundary_plot(rows, tmp_path / "s.png", SPECIFIC_MODULUS_MIN, CTE_MAX)
    (a,), (s,) = kept[0].axes, kept[1].axes
    assert a.get_xlabel() == s.get_xlabel() == "specific modulus E/rho (MJ/kg)" and a.get_xscale() == s.get_xscale() == "log"
    assert "1e-6 /K" in a.get_ylabel() and "1e-6 /K" in s.get_ylabel()
    for ax in (a, s):
        boxes = _label_boxes(ax)
        assert len(boxes) >= 25  # every material with E, rho and CTE is named
        overlaps = [(p, q) for i, (p, b) in enumerate(boxes) for q, c in boxes[i + 1:] if b.overlaps(c)]
        assert overlaps == []
    _, rep = train_svm(rows)
    assert f"{rep.cv_folds}-fold CV accuracy {rep.cv_accuracy:.3f} +- {rep.cv_accuracy_std:.3f}" in s.get_title()  # as `tsdtm materials`


def test_kinematic_fit_panels_name_their_quantity_and_unit(kept, tmp_path):
    from tsdtm_drake.outputs.materials import CHANNELS, kinematic_fit_plot

    t = np.linspace(0.0, 1.0, 20)
    curve = {"t": t, "y": t, "ga_sqp": t, "mlp": t, "test_mask": np.arange(20) % 4 == 0, "ga_sqp_rms": 0.0, "mlp_rms": 0.0}
    kinematic_fit_plot(dict.fromkeys(CHANNELS, curve), tmp_path / "k.png")
    axes = [ax for ax in kept[0].axes if ax.get_visible()]
    assert [ax.get_ylabel() for ax in axes] == [f"{q} ({u})" for q, u in CHANNELS.values()]
    assert kept[0]._suptitle is not None


def test_energy_figure_has_a_title(kept, tmp_path):
    from tsdtm_drake.outputs.deployment import energy_figure

    t = np.linspace(0.0, 10.0, 50)
    res = SimpleNamespace(series={"time": t, "cable_work": np.c_[t ** 2], "spring_energy": 0.9 * t ** 2, "kinetic_energy": 0 * t},
                          summary={"units": 1, "speed_m_s": 0.1}, events={})
    energy_figure(res, tmp_path / "e.png")
    title = kept[0]._suptitle.get_text()
    assert "Energy balance" in title and "largest difference 10 J" in title  # max |t^2 - 0.9 t^2| = 0.1 * 100
