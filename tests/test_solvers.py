"""The shared solver layer: one solve helper for SNOPT and IPOPT (status, iterations, options), and an interrupt inside a
solver callback stays an interrupt."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from tsdtm_drake.optimize.snopt import solve_counted


def test_ctrl_c_inside_a_snopt_callback_is_a_keyboard_interrupt():
    """Drake rethrows a callback's KeyboardInterrupt as RuntimeError; the CLI's exit-130 contract needs it back.
    The SIGINT is raised from inside the fifth cost evaluation, so it always lands in a callback (no timing)."""
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    calls = []

    def cost(z):
        calls.append(1)
        if len(calls) == 5:
            signal.raise_signal(signal.SIGINT)
        return (z[0] - 1.0) ** 2 + (z[1] - 2.0) ** 2 + 1e-3 * np.sin(30 * z[0])

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        prog.AddCost(cost, x)
        with pytest.raises(KeyboardInterrupt):
            solve_counted(prog, initial_guess=np.zeros(2))
    finally:
        signal.signal(signal.SIGINT, old)
    assert len(calls) >= 5


def _quadratic_program():
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    prog.AddCost(lambda z: (z[0] - 1.0) ** 2 + 10.0 * (z[1] - z[0] ** 2) ** 2, x)  # Rosenbrock-like, optimum (1, 1)
    prog.AddConstraint(lambda z: np.array([z[0] + z[1]]), [-np.inf], [1.5], x)  # binds: the optimum moves onto it
    return prog, x


@pytest.mark.parametrize("name", ["snopt", "ipopt"])
def test_solve_reports_solver_status_and_evaluations(name):
    """One solve helper for both solvers: the solver used, its status text, SNOPT's major iterations from its print
    file, the evaluation callback called; the optimum is on the constraint (KKT by hand: grad f = -mu grad g)."""
    from tsdtm_drake.optimize.snopt import solve

    prog, x = _quadratic_program()
    seen = []
    s = solve(prog, name, on_evaluation=seen.append, initial_guess=np.zeros(2))
    assert s.success and s.solver == name and seen
    assert s.status == (f"SNOPT info {s.result.get_solver_details().info} (kSolutionFound)" if name == "snopt"
                        else f"IPOPT status {s.result.get_solver_details().status} (kSolutionFound)")
    assert (s.major_iterations is not None and s.major_iterations > 0) if name == "snopt" else s.major_iterations is None
    z = s.result.GetSolution(x)
    assert z.sum() == pytest.approx(1.5, abs=1e-6)  # active (the unconstrained optimum has z0 + z1 = 2)
    grad = np.array([2 * (z[0] - 1) - 40 * z[0] * (z[1] - z[0] ** 2), 20 * (z[1] - z[0] ** 2)])
    assert grad[0] == pytest.approx(grad[1], abs=1e-5)  # parallel to grad g = (1, 1): stationary on the constraint


def test_solve_options_reach_the_solver_and_unknown_solvers_are_refused():
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.optimize.snopt import solve

    prog, _ = _quadratic_program()
    s = solve(prog, "snopt", options={"Major iterations limit": 1}, initial_guess=np.zeros(2))
    assert not s.success and s.major_iterations == 1 and "kIterationLimit" in s.status
    with pytest.raises(InputError, match="solver"):
        solve(prog, "cplex")


def test_ctrl_c_inside_a_solve_is_a_keyboard_interrupt(tmp_path, monkeypatch):
    """The same contract through `solve`, and no print file left behind (its temporary directory, here under tmp_path)."""
    import tempfile

    from tsdtm_drake.optimize.snopt import solve

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    prog, _ = _quadratic_program()
    calls = []

    def count(_x):
        calls.append(1)
        if len(calls) == 3:
            signal.raise_signal(signal.SIGINT)

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            solve(prog, "snopt", on_evaluation=count, initial_guess=np.zeros(2))
    finally:
        signal.signal(signal.SIGINT, old)
    assert len(calls) >= 3
    assert list(tmp_path.iterdir()) == []
