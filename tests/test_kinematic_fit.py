"""GA-SQP-NN (optimize/design/kinematic_fit.py): exact gradient, and the SQP stage refines the GA's weights."""

import numpy as np
import pytest
from scipy.optimize import check_grad

from tsdtm_drake.optimize.design.kinematic_fit import _mse_and_grad, fit_curve


def test_mse_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    x, y, w = np.linspace(-1, 1, 30), np.sin(2 * np.linspace(-1, 1, 30)), rng.normal(size=19)
    g = _mse_and_grad(w, x, y, 6)[1]
    assert check_grad(lambda v: _mse_and_grad(v, x, y, 6)[0], lambda v: _mse_and_grad(v, x, y, 6)[1], w) < 1e-5 * np.linalg.norm(g)


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_ga_sqp_fits_a_decaying_oscillation_on_held_out_times():
    t = np.linspace(0.0, 5.0, 48)
    y = np.exp(-t) * np.sin(3 * t)
    rep, pred = fit_curve(t, y, hidden=5, ga_popsize=8, ga_maxiter=15, sqp_maxiter=400, mlp_maxiter=50)
    assert rep.ga_sqp_rms_train < rep.ga_rms_train  # SQP starts from the GA's best and descends (measured 0.0012 vs 0.16)
    # On the held-out times, better than the piecewise-linear interpolant of the same training samples (a second-order
    # method: error <= h^2 / 8 max|y''|); measured 0.0016 against its 0.014
    test = pred["test_mask"]
    linear = np.interp(t[test], t[~test], y[~test])
    assert rep.ga_sqp_rms_test < np.sqrt(np.mean((linear - y[test]) ** 2))
    assert pred["test_mask"].sum() == rep.n_test == 12
