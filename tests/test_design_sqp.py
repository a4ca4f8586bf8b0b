"""The ring SQP's optimum satisfies the KKT conditions (Drake's dual solution); the refinement's bracketing step is
Brent's method; the outcome of a solve is a status; the surrogate route runs end to end on a small ring."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sqp_helpers import resolve_kkt

from tsdtm_drake.model.mechanism import RingSpec


def _small_ring(segments: int = 3):
    """A 3-unit 6 m ring under a tall fairing (a three-unit ring stows tall): one SQP in seconds."""
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.model import RingDesign

    # the fixed tension and shock: the SQP's own tests keep the problem they were measured on (the per-design load model
    # moves this ring's tension from 28.5 to 35.6 N, and its sizing SQP then ends short of SNOPT's optimality test, status
    # feasible)
    cfg = load_design_config().with_(requirements={"aperture_min_m": 6.0}, bounds={"aperture_m": (6.0, 8.0)}, fairing={"height_m": 50.0},
                                     load_case={"tension_model": "fixed", "lock_up_model": "fixed"})
    return RingDesign(3, segments, spec=RingSpec(aperture=6.0, units=3), config=cfg)


@pytest.mark.parametrize("fix_geometry", [True, False], ids=["sizing", "geometry-free"])
def test_ring_sqp_optimum_satisfies_kkt_through_drakes_dual_solution(fix_geometry):
    """At the optimum of min-mass (f1..f3 >= 0.5 Hz, fairing, buckling, bounds, D/t): with the multipliers Drake returns
    (MathematicalProgramResult.GetDualSolution: the nonlinear constraints, the D/t rows, the bounding box),

    * stationarity: grad f - J^T lambda - A^T nu - mu = 0 with the exact sizing gradients (J, grad f as SNOPT saw them),
    * primal feasibility: g >= 0, D/t rows <= 0,
    * dual feasibility: lambda >= 0, nu <= 0, mu >= 0 at a lower bound, <= 0 at an upper bound, 0 between,
    * complementary slackness: lambda_i g_i = 0,

    each to SNOPT's own tolerances (design.json snopt): its optimality test bounds the reduced gradient and the
    complementarity relative to the multipliers' size, max(1, |pi|_inf) r_opt; its feasibility test the violation of
    a row scaled to O(1) relative to (1 + |z|_inf) r_feas. The program is re-solved at the returned optimum with the
    member forces linearised there (solve's fixed point moved them by < FORCE_TOL after its last run): SNOPT then
    stops at once. Measured: stationarity 1.4e-10 (sizing) / 1.4e-9 (geometry free), complementarity 6e-10 / 1.5e-9,
    min g -3e-8 / -9e-8, against 1.2e-6, 1.2e-6 and 2e-7."""
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _small_ring()
    problem = Problem(f_min=0.5, fix_geometry=fix_geometry)
    sol = solve(d, problem)
    assert sol.status == "optimal" and sol.loads_converged
    v = sol.v
    lo, hi = d.bounds()
    if fix_geometry:
        lo[:2] = hi[:2] = v[:2]
    scale = np.abs(v)
    k = resolve_kkt(d, problem, v, lo, hi, not fix_geometry, sol.responses.mass)
    z, resid, g, lam, mu, nus, lin_rows = k.z, k.resid, k.g, k.lam, k.mu, k.nus, k.lin_rows
    r_opt, r_feas = d.config.snopt.major_optimality_tolerance, d.config.snopt.major_feasibility_tolerance
    pi = k.pi
    assert np.abs(resid).max() <= r_opt * pi
    assert g.min() >= -r_feas * (1 + np.abs(z).max()) and max(lin_rows) <= r_feas * (1 + np.abs(z).max())
    assert lam.min() >= -r_opt * pi and max(nus) <= r_opt * pi
    at_lo, at_hi = np.isclose(z, lo / scale, rtol=1e-9), np.isclose(z, hi / scale, rtol=1e-9)
    assert np.all(mu[at_lo & ~at_hi] >= -r_opt * pi) and np.all(mu[at_hi & ~at_lo] <= r_opt * pi)
    assert np.abs(mu[~at_lo & ~at_hi]).max(initial=0.0) <= r_opt * pi
    assert np.abs(lam * g).max() <= r_opt * pi and np.abs(nus * lin_rows).max() <= r_opt * pi
    # not a vacuous optimum: the frequency requirement binds with a positive multiplier, as a min-mass optimum must
    assert g[0] <= r_feas * 10 and lam[0] > 1e3 * r_opt * pi


def test_brent_step_retraces_scipys_brentq_and_converges_on_its_root():
    """Driven one new abscissa at a time, brent_step asks for exactly the points scipy.optimize.brentq evaluates, in order,
    and stops (None) at brentq's root."""
    from scipy.optimize import brentq

    from tsdtm_drake.optimize.design.refine import brent_step

    def f(x):
        return x**3 - 2 * x - 5

    seen = []
    root = brentq(lambda x: seen.append(x) or f(x), 2.0, 3.0, xtol=1e-10)
    known = {2.0: f(2.0), 3.0: f(3.0)}
    asked = []
    while (x := brent_step(known, 2.0, 3.0, 1e-10)) is not None:
        asked.append(x)
        known[x] = f(x)
    assert asked == seen[2:]  # brentq evaluates the two ends first
    assert abs(f(root)) < 1e-9 and root in known


def test_brent_step_on_a_jump_bisects_down_to_it():
    """A function that jumps across 0 at x = 0.3 (the SQP moving to another local design): Brent's bisection safeguard
    closes in on the jump; the bracket then holds it within xtol."""
    from tsdtm_drake.optimize.design.refine import brent_step

    def f(x):
        return -1.0 - x if x < 0.3 else 1.0 + x

    known = {0.0: f(0.0), 1.0: f(1.0)}
    n = 0
    while (x := brent_step(known, 0.0, 1.0, 1e-6)) is not None:
        known[x] = f(x)
        n += 1
    below = max(x for x, y in known.items() if y < 0)
    above = min(x for x, y in known.items() if y > 0)
    assert below < 0.3 <= above and above - below <= 2e-6 and n < 60


def test_extrapolate_assumes_proportional_then_the_secant():
    from tsdtm_drake.optimize.design.refine import extrapolate

    assert extrapolate([(0.0, -0.2)]) == pytest.approx(0.2)  # slope 1 from one point
    assert extrapolate([(0.0, -0.2), (0.2, -0.1)]) == pytest.approx(0.4)  # the secant, slope 0.5
    assert extrapolate([(0.0, -0.2), (0.2, -0.19)]) == pytest.approx(0.2 + 0.19 / 0.3)  # slope clipped to 0.3


def test_status_says_what_an_unproven_optimum_means():
    """SNOPT's 'current point cannot be improved' (info 41) at a feasible point is status 'feasible', not 'optimal', and the
    note says the point meets the requirements but is not proven a local minimum."""
    from types import SimpleNamespace

    from tsdtm_drake.optimize.design.sqp import SNOPT_INFO, Solution, outcome

    r = SimpleNamespace(mass=1.0, freq=np.array([0.1]), envelope=np.zeros(3), euler_margin=np.zeros(5), shell_margin=np.zeros(5))
    sol = Solution("min-mass", 20, np.zeros(12), r, "SNOPT", SNOPT_INFO[41], 41, 10, 10, 1.0, [], [], max_violation=3e-6)
    sol.status = outcome(sol)
    assert sol.status == "feasible"
    note = sol.as_dict()["status_note"]
    assert "current point cannot be improved" in note and "not proven a local minimum" in note and "meets every requirement" in note
    sol.feasible, sol.worst, sol.max_violation = False, "f1 >= f_min", 6e-4  # a little short, below INFEASIBLE_TOL
    note = sol.status_note()
    assert "the point is within tolerance of the requirements but is not proven" in note and "misses by 0.0006" in note
    sol.feasible, sol.max_violation = True, 3e-6
    sol.info, sol.solver_status = 1, SNOPT_INFO[1]
    assert outcome(sol) == "optimal"
    sol.max_violation, sol.feasible = 2e-2, False
    assert outcome(sol) == "infeasible"


def test_surrogate_route_runs_on_a_small_ring():
    """surrogate.run end to end on the 3-unit ring (16 Sobol samples through two Dask worker processes, which import the
    sample task from tsdtm_drake.optimize.design.surrogate; MLP, SNOPT on it, two infill rounds): every sample is
    evaluated, the reported model f1 and mass at the surrogate optimum are the model's at that design, and the design
    lies inside the bounds and the D/t limit."""
    from tsdtm_drake.optimize.design import surrogate
    from tsdtm_drake.optimize.design.model import VARIABLES

    d = _small_ring(2)
    cfg = d.config.with_(surrogate={"samples": 16, "folds": 3, "hidden_layers": (8,), "infill_rounds": 2, "infill_batch": 4})
    out = surrogate.run(3, f_min=0.5, segments=2, show_progress=False, compare=False, config=cfg)
    res = out["result"]
    assert res["samples"] == 16 and res["failed_samples"] == [] and res["sampling"]["workers"] == 2
    per_round = 1 + max(4, cfg.surrogate.infill_batch - 1)  # the optimum itself and a Sobol batch around it
    assert len(out["samples"]) == res["samples_total"] == 16 + per_round * (len(res["infill"]) - 1)
    v = np.array([res["design"][k] if k != "deployed_angle_rad" else math.radians(res["design"]["deployed_angle_deg"]) for k in VARIABLES])
    check = surrogate.evaluate_sample(v, 3, 2, config=cfg)
    assert check["ok"] and check["f1_hz"] == pytest.approx(res["model_frequency_hz"], rel=1e-9)
    assert check["mass_kg"] == pytest.approx(res["mass_kg"], rel=1e-12)
    assert res["relative_error"] == pytest.approx(abs(res["surrogate_frequency_hz"] - res["model_frequency_hz"]) / res["model_frequency_hz"])
    lo, hi = d.bounds()
    assert np.all(v >= lo * (1 - 1e-9)) and np.all(v <= hi * (1 + 1e-9))
    assert np.all(v[2::2] / v[3::2] <= cfg.manufacturing.d_over_t_max * (1 + 1e-9))
    assert res["feasible_on_model"] == (res["model_frequency_hz"] >= 0.5 * (1 - 1e-6))
