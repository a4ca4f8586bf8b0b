"""The reliability-based design route: min-mass s.t. P(f_i >= f_min) >= target (mu - beta sigma, optimize/design/reliability.py)
and every deterministic constraint, sized at the deterministic optimum's geometry on the refine model and made to hold on the
converged model.

The SQP runs on the k = refine model (design.json segments.refine) with a requirement q on mu - beta sigma of its lowest
modes. The converged model's margin is taken as the SQP model's times the ratio rho = f1_converged / f1_SQP-model of the
nominal design (model.verify: Richardson of k and 2 k): the scatter moves f1 by a few per cent, the discretisation error by
~0.4 %, so rho is nearly the same for every sample (the Monte Carlo check measures its spread). q is stepped by the fixed
point q -> q f_min (1 + margin) / (rho (mu - beta sigma)) until rho (mu - beta sigma) is in [f_min, f_min (1 + overshoot)]
(segments.verify_margin, verify_overshoot), at most defaults.max_corrections SQPs. A failed or infeasible SQP is its
Solution's status, never an exception.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tsdtm_drake.optimize.design.model import RingDesign, verify
from tsdtm_drake.optimize.design.sqp import Problem, Solution, solve


def discretisation_ratio(ver: dict, f_model: np.ndarray | None = None) -> float:
    """rho = converged f1 / f1 of a model: the lowest of `f_model` (the SQP model's frequencies at the verified design), or
    None: of the verification's base k (model.verify's result)."""
    f = ver["frequencies_by_k_hz"][str(ver["segments"])] if f_model is None else f_model
    return float(min(ver["frequencies_hz"]) / min(f))


def solve_reliability(design: RingDesign, problem: Problem, v0: np.ndarray, verify_segments: int | None = None,
                      max_corrections: int | None = None) -> Solution:
    """The reliability-based optimum of `problem` (reliability set, fix_geometry) on `design` from v0 (module docstring).

    `verified` holds the last step's verification, `reliability` the first-order moments at the optimum with the ratio rho
    and the converged margin rho (mu - beta sigma); `reliability["corrections"]` every step."""
    cfg = design.config
    k = cfg.segments.verify if verify_segments is None else verify_segments
    n_max = cfg.defaults.max_corrections if max_corrections is None else max_corrections
    f_req = problem.f_required(design)
    margin, over = cfg.segments.verify_margin, cfg.segments.verify_overshoot
    ver = verify(design, v0, k) if k else None
    rho = discretisation_ratio(ver, design.responses(v0, with_grad=False).freq) if ver else 1.0
    q = f_req * (1 + margin) / rho
    v, steps, sol = np.asarray(v0, float), [], None
    total_s, total_ev = 0.0, 0
    for _ in range(n_max + 1):
        trial = solve(design, replace(problem, f_min=q), v0=v)
        total_s += trial.solve_time_s
        total_ev += trial.evaluations
        if trial.infeasible:
            steps.append({"requirement_sqp_hz": q, "status": trial.status, "message": trial.message})
            sol = trial if sol is None else sol  # an infeasible first step is the result; later, the last feasible step
            break
        sol, v = trial, trial.v
        ver = verify(design, v, k) if k else None
        rho = discretisation_ratio(ver, trial.responses.freq) if ver else 1.0
        m_k = float(trial.reliability["margin_hz"])
        m_conv = rho * m_k
        ok = f_req <= m_conv <= f_req * (1 + over)
        steps.append({"requirement_sqp_hz": q, "mass_kg": trial.responses.mass, "margin_sqp_hz": m_k, "ratio": rho,
                      "margin_converged_hz": m_conv, "status": trial.status, "within_tolerance": ok})
        if ok or len(steps) > n_max:
            break
        q = q * f_req * (1 + margin) / m_conv
    sol.solve_time_s, sol.evaluations = total_s, total_ev
    if not sol.infeasible:
        sol.verified = {**(ver or {}), "f_min_hz": f_req, "meets_f_min": bool(ver is None or min(ver["frequencies_hz"]) >= f_req)}
        rel = sol.reliability
        rel.update({"ratio": rho, "margin_converged_hz": rho * float(rel["margin_hz"]), "f1_mean_converged_hz": rho * rel["f_mean_hz"][0],
                    "f1_std_converged_hz": rho * rel["f_std_hz"][0]})
    sol.reliability["corrections"] = steps
    sol.reliability["within_tolerance"] = bool(steps and steps[-1].get("within_tolerance"))
    return sol
