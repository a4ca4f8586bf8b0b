"""The shared solver layer: an interrupt inside a solver callback stays an interrupt."""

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
