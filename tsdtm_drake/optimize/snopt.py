"""Solver calls shared by the optimisers.

- `solve_interruptibly`: a Ctrl-C (or SIGTERM turned into KeyboardInterrupt by the CLI) inside a Python cost or
  constraint reaches Drake's C++ solver loop, which rethrows it as a RuntimeError; here it becomes a KeyboardInterrupt
  again, so that the caller's interrupt contract (one line, exit 130) holds during a solve.
- `solve_counted`: a SNOPT solve that also returns the major-iteration count, which Drake's binding does not expose
  (SnoptSolverDetails has info, F, Fmul, xmul and solve time only): it is read from SNOPT's own print file, written to a
  temporary directory that is removed before the call returns."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

_MAJOR = re.compile(r"No\. of major iterations\s+(\d+)")


def _interrupted_in_callback(err: RuntimeError) -> bool:
    """Drake's solvers report a Python exception raised in a callback as `RuntimeError('... KeyboardInterrupt ...')`."""
    return "KeyboardInterrupt" in str(err)


def solve_interruptibly(solver, prog, initial_guess=None, options=None):
    """solver.Solve(prog, initial_guess, options), with an interrupt inside a callback raised as KeyboardInterrupt."""
    try:
        return solver.Solve(prog, initial_guess, options)
    except RuntimeError as err:
        if _interrupted_in_callback(err):
            raise KeyboardInterrupt from None
        raise


def solve_counted(prog, options=None, initial_guess=None):
    """SnoptSolver().Solve(prog, initial_guess, options) -> (result, major iterations or None)."""
    from pydrake.solvers import CommonSolverOption, SnoptSolver, SolverOptions

    opts = SolverOptions() if options is None else options
    with tempfile.TemporaryDirectory(prefix="tsdtm-snopt-") as tmp:
        path = Path(tmp) / "snopt.out"
        opts.SetOption(CommonSolverOption.kPrintFileName, str(path))
        result = solve_interruptibly(SnoptSolver(), prog, initial_guess, opts)
        text = path.read_text(errors="replace") if path.exists() else ""
    found = _MAJOR.findall(text)
    return result, (int(found[-1]) if found else None)
