"""The reliability-based design route: min-mass s.t. P(f_i >= f_min) >= target (mu - beta sigma, optimize/design/reliability.py)
and every deterministic constraint, sized at the deterministic optimum's geometry on the refine model and made to hold on the
converged model.

The SQP runs on the k = refine model (design.json segments.refine) with a requirement q on f - beta_b sigma of the lowest
pair's two failure branches (sqp.with_reliability), each branch's row scaled by the ratio rho_a = f_a,converged /
f_a,SQP-model of the pair's mode it lies nearer to (model.verify: Richardson of k and 2 k;
`pair_ratios`): the pair's two modes converge differently in k, one ratio for f1 would over- or under-state one branch.
The scatter moves f by a few per cent, the discretisation error by ~0.4 %, so rho is nearly the same for every sample
(the Monte Carlo check, on per-sample converged values, measures what is left). q = f_min (1 + margin) stays, rho is
re-measured at each SQP's optimum and the SQP repeated with it (a fixed point in rho) until min_b rho_b m_b is in
[f_min, f_min (1 + overshoot)] (segments.verify_margin, verify_overshoot), at most defaults.max_corrections SQPs. A failed or infeasible SQP is its
Solution's status, never an exception.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tsdtm_drake.optimize.design.model import RingDesign, verify
from tsdtm_drake.optimize.design.reliability import branch_axis
from tsdtm_drake.optimize.design.sqp import Problem, Solution, solve


def discretisation_ratio(ver: dict, f_model: np.ndarray | None = None) -> float:
    """rho = converged f1 / f1 of a model: the lowest of `f_model` (the SQP model's frequencies at the verified design), or
    None: of the verification's base k (model.verify's result)."""
    f = ver["frequencies_by_k_hz"][str(ver["segments"])] if f_model is None else f_model
    return float(min(ver["frequencies_hz"]) / min(f))


def pair_ratios(ver: dict, f_model: np.ndarray) -> tuple[float, float]:
    """(rho_1, rho_2): converged / SQP-model frequency of the lowest pair's two modes, each in its order (the pair's modes
    converge differently in k: at the default ring's optimum one by 0.4 % from k = 16, the other by < 0.01 %)."""
    conv, f = np.asarray(ver["frequencies_hz"], float), np.asarray(f_model, float)
    return float(conv[0] / f[0]), float(conv[1] / f[1])


def converged_margin(rel: dict, ratios: tuple[float, float]) -> float:
    """min over the pair's branches of rho_mode(b) m_b: the converged model's reliability margin (Hz)."""
    return float(min(ratios[branch_axis(t)] * m for m, t in zip(rel["branch_margin_hz"], rel["branch_theta_rad"], strict=True)))


def solve_reliability(design: RingDesign, problem: Problem, v0: np.ndarray, verify_segments: int | None = None,
                      max_corrections: int | None = None) -> Solution:
    """The reliability-based optimum of `problem` (reliability set, fix_geometry) on `design` from v0 (module docstring).

    `verified` holds the last step's verification, `reliability` the first-order moments at the optimum with the ratios
    rho and the converged margin min_b rho_b m_b; `reliability["corrections"]` every step."""
    cfg = design.config
    k = cfg.segments.verify if verify_segments is None else verify_segments
    n_max = cfg.defaults.max_corrections if max_corrections is None else max_corrections
    f_req = problem.f_required(design)
    margin, over = cfg.segments.verify_margin, cfg.segments.verify_overshoot
    ver = verify(design, v0, k) if k else None
    rho = pair_ratios(ver, design.responses(v0, with_grad=False).freq) if ver else (1.0, 1.0)
    q = f_req * (1 + margin)
    v, steps, sol = np.asarray(v0, float), [], None
    total_s, total_ev = 0.0, 0
    for _ in range(n_max + 1):
        trial = solve(design, replace(problem, f_min=q, pair_ratio=rho), v0=v)
        total_s += trial.solve_time_s
        total_ev += trial.evaluations
        if trial.infeasible:
            steps.append({"requirement_sqp_hz": q, "pair_ratio": list(rho), "status": trial.status, "message": trial.message})
            sol = trial if sol is None else sol  # an infeasible first step is the result; later, the last feasible step
            break
        sol, v = trial, trial.v
        ver = verify(design, v, k) if k else None
        rho = pair_ratios(ver, trial.responses.freq) if ver else (1.0, 1.0)
        m_conv = converged_margin(trial.reliability, rho)
        ok = f_req <= m_conv <= f_req * (1 + over)
        steps.append({"requirement_sqp_hz": q, "mass_kg": trial.responses.mass, "branch_margin_sqp_hz": trial.reliability["branch_margin_hz"],
                      "pair_ratio": list(rho), "margin_converged_hz": m_conv, "status": trial.status, "within_tolerance": ok})
        if ok or len(steps) > n_max:
            break
    sol.solve_time_s, sol.evaluations = total_s, total_ev
    if not sol.infeasible:
        sol.verified = {**(ver or {}), "f_min_hz": f_req, "meets_f_min": bool(ver is None or min(ver["frequencies_hz"]) >= f_req)}
        rel = sol.reliability
        rel.update({"pair_ratio_converged": list(rho), "margin_converged_hz": converged_margin(rel, rho),
                    "f_mean_converged_hz": [rho[0] * rel["f_mean_hz"][0], rho[1] * rel["f_mean_hz"][1]],
                    "f_std_converged_hz": [rho[0] * rel["f_std_hz"][0], rho[1] * rel["f_std_hz"][1]]})
    sol.reliability["corrections"] = steps
    sol.reliability["within_tolerance"] = bool(steps and steps[-1].get("within_tolerance"))
    return sol
