"""First-order propagation from the exact gradient: one evaluation at the nominal inputs and its gradient.

Linearised in the standard normals z of the inputs (p = T(z), inputs.py) at z = 0, the median point: each mode's
frequency is f_i + g_i . z with g_i = (d f_i / d p) dT/dz, a normal variable of standard deviation |g_i|. f1 is the
minimum of the modes that can be the lowest; for the two lowest, jointly normal with correlation g_a . g_b / (|g_a| |g_b|),
the moments of the minimum are Clark's (1961) exact formulas, P(f1 < f_min) = 1 - P(both >= f_min) the bivariate normal
CDF and the percentiles its inverse. So a crossing at the nominal point (the optimiser's f1 = f2) is handled: two
modes of different gradients lower the mean of the minimum by up to theta phi(0). Sobol indices of the linearisation: the
variance shares of the gradient of f1, the two modes' gradients weighted by the probability each is the lower (a
linear model has no interactions: first = total).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy import optimize, stats

from tsdtm_drake.uncertainty.structural import UncertainStructure


def branch_statistics(model: UncertainStructure) -> tuple[np.ndarray, np.ndarray]:
    """(nominal frequency, first-order standard deviation) of every reference mode (Hz)."""
    g = standard_gradients(model)
    return model.reference().f_hz, np.sqrt(np.sum(g**2, axis=1))


def standard_gradients(model: UncertainStructure) -> np.ndarray:
    """d f_i / d z (modes x random inputs) at z = 0."""
    ref = model.reference()
    ridx = model.inputs.random_index
    slope = np.array([model.inputs.inputs[j].slope_at_nominal for j in ridx])
    return ref.dfdp[:, ridx] * slope[None, :]


def _min_of_two(mu_a: float, mu_b: float, sa: float, sb: float, rho: float) -> tuple[float, float, float]:
    """Clark's mean and standard deviation of min(A, B) for jointly normal A, B, and theta (the std of A - B)."""
    theta2 = sa**2 + sb**2 - 2 * rho * sa * sb
    if theta2 <= 1e-24 * max(sa, sb, 1e-300) ** 2:
        lo = min(mu_a, mu_b)
        return lo, sa if mu_a <= mu_b else sb, 0.0
    theta = math.sqrt(theta2)
    a = (mu_b - mu_a) / theta  # min(A, B) = -max(-A, -B)
    cdf, pdf = stats.norm.cdf(a), stats.norm.pdf(a)
    m1 = mu_a * cdf + mu_b * (1 - cdf) - theta * pdf
    m2 = (mu_a**2 + sa**2) * cdf + (mu_b**2 + sb**2) * (1 - cdf) - (mu_a + mu_b) * theta * pdf
    return m1, math.sqrt(max(m2 - m1**2, 0.0)), theta


def run(model: UncertainStructure, f_min: float) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    ref = model.reference()
    f = ref.f_hz
    g = standard_gradients(model)
    sd = np.sqrt(np.sum(g**2, axis=1))
    order = np.argsort(f)
    a, b = int(order[0]), int(order[1]) if len(order) > 1 else int(order[0])
    names, ridx = model.inputs.names, model.inputs.random_index
    if a != b and sd[a] > 0 and sd[b] > 0:
        rho = float(g[a] @ g[b] / (sd[a] * sd[b]))
        mean, std, theta = _min_of_two(f[a], f[b], sd[a], sd[b], rho)
        cov = np.array([[sd[a] ** 2, rho * sd[a] * sd[b]], [rho * sd[a] * sd[b], sd[b] ** 2]])
        bvn = stats.multivariate_normal(mean=[f[a], f[b]], cov=cov, allow_singular=True)

        def below(x: float) -> float:  # P(min < x) = P(A < x) + P(B < x) - P(A < x, B < x)
            return float(stats.norm.cdf(x, f[a], sd[a]) + stats.norm.cdf(x, f[b], sd[b]) - bvn.cdf([x, x]))

        w_a = float(stats.norm.cdf((f[b] - f[a]) / theta)) if theta > 0 else 1.0
        grad = w_a * g[a] + (1 - w_a) * g[b]
    else:
        mean, std, theta = float(f[a]), float(sd[a]), 0.0

        def below(x: float) -> float:
            return float(stats.norm.cdf(x, f[a], sd[a])) if sd[a] > 0 else float(f[a] < x)

        grad = g[a]
    if std > 0:
        span = (mean - 12 * std, mean + 12 * std)
        p1, p5 = (optimize.brentq(lambda x, q=q: below(x) - q, *span, xtol=1e-12 * abs(mean)) for q in (0.01, 0.05))
    else:
        p1 = p5 = mean
    var = float(grad @ grad)
    shares = np.zeros(len(names))
    if var > 0:
        shares[ridx] = grad**2 / var
    sobol = dict(zip(names, shares.tolist(), strict=True)) if var > 0 else None
    return {"method": "first-order", "f1_mean_hz": float(mean), "f1_std_hz": float(std), "f1_p1_hz": float(p1), "f1_p5_hz": float(p5),
            "p_below_f_min": below(f_min), "f_min_hz": f_min, "sobol_first": sobol, "sobol_total": sobol,
            "sobol_method": "variance shares of the linearised f1 (first = total)", "model_evaluations": 1,
            "nominal_f_hz": f.tolist(), "nominal_f_std_hz": sd.tolist(), "min_of_modes": [a + 1, b + 1], "crossing_theta_hz": theta,
            "wall_time_s": time.perf_counter() - t0, "cpu_time_s": time.process_time() - c0}
