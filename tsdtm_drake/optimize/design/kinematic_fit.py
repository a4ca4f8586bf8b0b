"""The paper's GA-SQP-NN kinematic fit (its Table 5), against scikit-learn's MLPRegressor.

A one-hidden-layer tanh network y(t) = sum_k w2_k tanh(w1_k t + b1_k) + b2 is fitted to one deployment
curve (time -> a node speed, link rate, ...) from the plant. GA stage: scipy differential_evolution over
the weights in a box (the paper's MATLAB `ga`; DE is scipy's population-based global search); SQP stage:
scipy SLSQP from the GA's best (the paper's `fmincon` SQP) with the exact gradient of the mean squared
error. Inputs and outputs are scaled to [-1, 1] and unit RMS. Every `holdout_every`-th sample is held out
(interpolation in time) and the RMS error there, in the curve's units, is the score.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import differential_evolution, minimize


def _unpack(w: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    return w[:h], w[h:2 * h], w[2 * h:3 * h], float(w[3 * h])


def nn_eval(w: np.ndarray, x: np.ndarray, h: int) -> np.ndarray:
    w1, b1, w2, b2 = _unpack(w, h)
    return np.tanh(np.outer(x, w1) + b1) @ w2 + b2


def _mse_and_grad(w: np.ndarray, x: np.ndarray, y: np.ndarray, h: int) -> tuple[float, np.ndarray]:
    w1, b1, w2, b2 = _unpack(w, h)
    z = np.tanh(np.outer(x, w1) + b1)  # (n, h)
    r = z @ w2 + b2 - y
    n = len(x)
    dz = (1 - z**2) * w2  # d yhat / d pre-activation
    g = np.concatenate([2 / n * (r @ (dz * x[:, None])), 2 / n * (r @ dz), 2 / n * (r @ z), [2 / n * r.sum()]])
    return float(r @ r / n), g


@dataclass
class FitReport:
    hidden: int
    n_params: int
    n_train: int
    n_test: int
    ga_rms_train: float
    ga_sqp_rms_train: float
    ga_sqp_rms_test: float
    mlp_rms_train: float
    mlp_rms_test: float
    ga_s: float
    sqp_s: float
    mlp_s: float
    ga_nfev: int
    sqp_nit: int
    sqp_status: str
    curve_rms: float  # RMS of the curve itself, for scale

    def as_dict(self) -> dict:
        return asdict(self)


def fit_curve(t: np.ndarray, y: np.ndarray, hidden: int = 6, holdout_every: int = 4, seed: int = 0, bound: float = 6.0,
              ga_popsize: int = 15, ga_maxiter: int = 200, sqp_maxiter: int = 2000,
              mlp_maxiter: int = 5000) -> tuple[FitReport, dict]:
    """GA-SQP-NN and MLPRegressor (lbfgs) on one curve; (report, predictions on all t)."""
    from sklearn.neural_network import MLPRegressor

    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.shape != y.shape or t.ndim != 1 or len(t) < 2 * holdout_every:
        raise ValueError("need 1-D t and y of equal length, at least 2 * holdout_every samples")
    x = 2 * (t - t.min()) / np.ptp(t) - 1
    mu, sd = y.mean(), y.std() or 1.0
    ys = (y - mu) / sd
    test = np.zeros(len(t), bool)
    test[holdout_every // 2::holdout_every] = True
    xtr, ytr = x[~test], ys[~test]
    h = hidden
    t0 = time.perf_counter()
    ga = differential_evolution(lambda w: _mse_and_grad(w, xtr, ytr, h)[0], [(-bound, bound)] * (3 * h + 1), popsize=ga_popsize,
                                maxiter=ga_maxiter, tol=1e-10, seed=seed, polish=False)
    t1 = time.perf_counter()
    sqp = minimize(_mse_and_grad, ga.x, args=(xtr, ytr, h), jac=True, method="SLSQP", options={"maxiter": sqp_maxiter, "ftol": 1e-14})
    t2 = time.perf_counter()
    mlp = MLPRegressor(hidden_layer_sizes=(h,), activation="tanh", solver="lbfgs", max_iter=mlp_maxiter, tol=1e-10, random_state=seed)
    mlp.fit(xtr[:, None], ytr)
    t3 = time.perf_counter()
    pred_ga, pred_sqp = nn_eval(ga.x, x, h) * sd + mu, nn_eval(sqp.x, x, h) * sd + mu
    pred_mlp = mlp.predict(x[:, None]) * sd + mu

    def rms(p: np.ndarray, mask: np.ndarray) -> float:
        return float(np.sqrt(np.mean((p[mask] - y[mask]) ** 2)))

    rep = FitReport(h, 3 * h + 1, int((~test).sum()), int(test.sum()), rms(pred_ga, ~test), rms(pred_sqp, ~test), rms(pred_sqp, test),
                    rms(pred_mlp, ~test), rms(pred_mlp, test), t1 - t0, t2 - t1, t3 - t2, int(ga.nfev), int(sqp.nit), str(sqp.message),
                    float(np.sqrt(np.mean(y**2))))
    return rep, {"t": t, "y": y, "ga": pred_ga, "ga_sqp": pred_sqp, "mlp": pred_mlp, "test_mask": test}
