"""Full-coordinate DirectCollocation of one unit (issue 9 section 3, second check): the cut tree's closure rows, the
eliminated closure forces against the reduced model and their exact Jacobian, the program at the lifted reduced path,
and one solve at 15 knots (marked slow: ~5 s CPU; analyses/trajopt_full_coordinate.py runs it at any knot count)."""

from __future__ import annotations

import numpy as np
import pytest

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.full_coordinate import build_problem, independent_rows, path_velocity
from tsdtm_drake.optimize.trajectory.reduced import reduced_model


@pytest.fixture(scope="module")
def model():
    return reduced_model(Mechanism(RingSpec(units=1)))


@pytest.fixture(scope="module")
def problem(model):
    return build_problem(model.mech)


def _derivatives_two_ways(sys_d, nx: int, z0: np.ndarray, seed: np.ndarray):
    """A system's x' at z0 = [x, u]: AutoDiff value and derivatives along seed, and the double value and central
    differences along seed."""
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue

    sys_ad = sys_d.ToAutoDiffXd()
    ctx, ctx_d = sys_ad.CreateDefaultContext(), sys_d.CreateDefaultContext()

    def f(z):
        ctx_d.SetContinuousState(z[:nx])
        sys_d.get_input_port(0).FixValue(ctx_d, z[nx:])
        return sys_d.EvalTimeDerivatives(ctx_d).CopyToVector()

    z = np.array([AutoDiffXd(v, seed[i]) for i, v in enumerate(z0)])
    ctx.SetContinuousState(z[:nx])
    sys_ad.get_input_port(0).FixValue(ctx, z[nx:])
    fa = sys_ad.EvalTimeDerivatives(ctx).CopyToVector()
    h = 1e-6
    fd = np.column_stack([(f(z0 + h * e) - f(z0 - h * e)) / (2 * h) for e in np.eye(len(z0))]) @ seed
    return ExtractValue(fa)[:, 0], ExtractGradient(fa), f(z0), fd


def test_closure_rows_rank_and_tangent(model, problem):
    """20 in-plane closure rows of rank 16 (17 tree coordinates, mobility 1) at the generic pose and at the path's
    ends; the kept rows stay independent, and the closed loop's exact tangent is in their null space."""
    kin = problem.kin
    assert problem.n_rows == 20 and len(problem.rows) == 16 and problem.nq == 17
    for s in (0.0, 0.37 * model.s_end, model.s_end):
        q, J = path_velocity(model, problem.rp, s)
        kin.set_q(q)
        phi, Jc = kin.closure()
        assert np.abs(phi).max() < 1e-9  # the closure solve's poses close the cut pins
        sv_all, sv = np.linalg.svd(Jc, compute_uv=False), np.linalg.svd(Jc[problem.rows], compute_uv=False)
        assert sv_all[16] < 1e-12 * sv_all[0]  # rank 16 exactly
        # the kept rows lose little against all 20 (measured 0.80-0.94); near lock-up both are small, the toggle's own
        assert sv[-1] > 0.6 * sv_all[15]
        assert np.abs(Jc @ J).max() < 1e-8 * np.abs(Jc).max() * np.abs(J).max()
        assert kin.cable()[1] @ J == pytest.approx(float(model.dell(s)), rel=1e-6)  # dl/ds two ways
        assert kin.fold_rates() @ J == pytest.approx([-1.0, -1.0], rel=1e-6)  # s = fold closed
    rows, n = independent_rows(kin, path_velocity(model, problem.rp, 0.8 * model.s_end)[0])
    assert n == 20 and len(rows) == 16


def test_ring_is_refused(model):
    with pytest.raises(InputError, match="units"):
        build_problem(Mechanism(RingSpec(units=3)))


def test_program_at_the_lifted_path_meets_closure_and_lockup(model):
    """The full-coordinate program built on the reduced path lifted to the tree (closure solve at each knot): the
    closure rows, the lock-up fold and speed, the limits hold there (measured 3e-12); only the collocation defects
    (the two models' different interpolation, and the guessed closure forces) remain for the solver."""
    from collections import defaultdict

    from tsdtm_drake.optimize.trajectory.collocation import limits
    from tsdtm_drake.optimize.trajectory.full_coordinate import full_program

    dc, _ = full_program(model, limits(model), knots=5)
    prog = dc.prog()
    x = prog.GetInitialGuess(prog.decision_variables())
    worst = defaultdict(float)
    for b in prog.GetAllConstraints():
        val = np.atleast_1d(prog.EvalBinding(b, x))
        lo, hi = b.evaluator().lower_bound(), b.evaluator().upper_bound()
        name = b.evaluator().get_description().split(" for segment")[0]
        worst[name] = max(worst[name], float(np.max(np.maximum(lo - val, val - hi), initial=0.0)))
    assert {"closure", "reel_speed", "direction", "lockup_fold", "lockup_speed", "collocation constraint"} <= set(worst)
    for name in ("closure", "lockup_fold", "lockup_speed", "reel_speed", "direction"):
        assert worst[name] < 1e-9, name
    assert 0 < worst["collocation constraint"] < np.inf


def test_eliminated_closure_forces_reproduce_the_reduced_model(model, problem):
    """The closure forces eliminated inside the system: on the path (q(s), v = J s') under tension T the tree's
    v' is the reduced model's J s'' + (dJ/ds) s'^2 (two models), so the closures hold at acceleration level."""
    from tsdtm_drake.optimize.trajectory.full_coordinate import eliminated_derivatives, path_curvature

    kin = problem.kin
    for s, sd, T in ((0.2 * model.s_end, 0.1, 14.0), (0.7 * model.s_end, 0.07, 20.0)):
        q, J = path_velocity(model, problem.rp, s)
        vd = eliminated_derivatives(kin, problem.rows, 1.0, np.r_[q, J * sd], T)[problem.nq:]
        expect = J * float(model.accel(s, sd, T)) + path_curvature(kin, problem.rows, q, J) * sd**2
        np.testing.assert_allclose(vd, expect, atol=1e-3 * np.abs(expect).max())


@pytest.mark.parametrize("projected", [False, True])
def test_eliminated_dynamics_jacobian_is_exact(model, problem, projected):
    """EliminatedDynamics' AutoDiff derivatives (the linear solves differentiated by hand; with the projected form's
    slacks, their columns [G; 0], [0; G] and G's dependence on q) equal central differences."""
    from tsdtm_drake.optimize.trajectory.full_coordinate import EliminatedDynamics

    q, J = path_velocity(model, problem.rp, 0.4 * model.s_end)
    rng = np.random.default_rng(2)
    nr = len(problem.rows)
    slack = 0.01 * rng.normal(size=2 * nr) if projected else np.zeros(0)
    z0 = np.r_[q + 1e-3 * rng.normal(size=problem.nq), J * 0.05 + 1e-3 * rng.normal(size=problem.nq), 12.0, slack]
    _, grad, _, fd = _derivatives_two_ways(EliminatedDynamics(problem, 1.0, projected), 2 * problem.nq, z0, np.eye(len(z0)))
    np.testing.assert_allclose(grad, fd, atol=1e-6 * np.abs(fd).max())


SOLVE_KNOTS = 15  # 11 also converges (+0.07 %, 1.4 / 3.2 mm off the loop); 21: -0.11 %, 0.20 / 0.68 mm, 3x the CPU


@pytest.mark.slow
def test_full_coordinate_solution_closes_and_matches_the_reduced_time(model, problem):
    """The full-coordinate DirectCollocation solved (one unit, 15 knots, ~5 s CPU): SNOPT succeeds, every constraint of
    the program holds, the plant's cut pins stay closed at the knots and between them (interval midpoints of the cubic
    Hermite state), the minimum time is the reduced DC's at the same knots and limits, and the limits hold densely."""
    from tsdtm_drake.optimize.trajectory.collocation import limits, min_time
    from tsdtm_drake.optimize.trajectory.full_coordinate import min_time_full

    lim = limits(model)
    red = min_time(model, lim, knots=SOLVE_KNOTS)
    r = min_time_full(model, lim, knots=SOLVE_KNOTS, initial=red, problem=problem, options={"Major iterations limit": 300})
    assert r.success and r.knots == SOLVE_KNOTS
    # SNOPT reports success only with every constraint within its Major feasibility tolerance (its default, 1e-6: no
    # option here sets it); measured 3.6e-11 (1.5e-8 at 21 knots)
    assert r.max_constraint_violation <= 1e-6
    # Baumgarte-stabilised closures: the collocation drifts off the loop by its discretisation error only
    # Acceptance bounds, not derived: the closures are Baumgarte-stabilised, not constraints at the knots, so SNOPT's
    # feasibility does not bound them, and the Hermite interpolation error through the closure Jacobian (0.15 mm
    # signed, 7.8 mm component-wise) neither matches nor bounds the 1.72 mm between knots; 11-41 knots are not
    # in the asymptotic regime (observed orders 1.9, 2.6), so a convergence-order check does not hold either.
    assert r.closure_residual_knots < 4e-4  # measured 0.25 mm
    assert r.closure_residual_midpoints < 2.5e-3  # measured 1.72 mm
    assert r.duration == pytest.approx(red.duration, rel=2.5e-3)  # measured -0.10 %
    stroke = float(model.ell(0.0) - model.ell(model.s_end))
    assert r.duration > stroke / lim.reel_speed  # the winch's speed alone takes this long
    v = r.max_violation_between_knots
    assert v["min_tension"] <= 1e-9 and v["max_tension"] <= 1e-9  # first-order hold: exact between knots
    # the reel-speed limit at the knots and the collocation points: measured 3.6 % over it between them (with it at the
    # knots only, 21 knots: 230 % over, 5.5 / 14.7 mm off the loop and 2 % under the reduced time; 15 knots: no return in 10 CPU min)
    assert v["reel_speed"] < 0.05 * lim.reel_speed
    assert r.inputs.value(0.0)[0, 0] == pytest.approx(model.equilibrium_tension(0.0), rel=1e-6)  # continuous start
