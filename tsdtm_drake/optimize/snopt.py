"""Solver calls shared by the optimisers.

- `solve_interruptibly`: a Ctrl-C (or SIGTERM turned into KeyboardInterrupt by the CLI) inside a Python cost or
  constraint reaches Drake's C++ solver loop, which rethrows it as a RuntimeError; here it becomes a KeyboardInterrupt
  again, so that the caller's interrupt contract (one line, exit 130) holds during a solve.
- `solve`: the nonlinear solve of the optimisers, SNOPT or IPOPT by name (IPOPT when SNOPT is not available), solver
  options by name, an optional callback at every evaluation the solver makes, returning a `Solved` value: the result,
  the solver used, its status text and (SNOPT) the major-iteration count.
- `solve_counted`: a SNOPT solve that also returns the major-iteration count, which Drake's binding does not expose
  (SnoptSolverDetails has info, F, Fmul, xmul and solve time only): it is read from SNOPT's own print file, written to a
  temporary directory that is removed before the call returns (or to the caller's print file, kept)."""

from __future__ import annotations

import re
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tsdtm_drake.errors import InputError

_MAJOR = re.compile(r"No\. of major iterations\s+(\d+)")
SOLVERS = ("snopt", "ipopt")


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


def _snopt_counted(solver, prog, initial_guess, opts, print_file: str | None):
    """SNOPT's solve with its print file (a temporary one unless `print_file`) -> (result, major iterations or None)."""
    from pydrake.solvers import CommonSolverOption

    with tempfile.TemporaryDirectory(prefix="tsdtm-snopt-") as tmp:
        path = Path(tmp) / "snopt.out" if print_file is None else Path(print_file)
        opts.SetOption(CommonSolverOption.kPrintFileName, str(path))
        result = solve_interruptibly(solver, prog, initial_guess, opts)
        text = path.read_text(errors="replace") if path.exists() else ""
    found = _MAJOR.findall(text)
    return result, (int(found[-1]) if found else None)


def solve_counted(prog, options=None, initial_guess=None):
    """SnoptSolver().Solve(prog, initial_guess, options) -> (result, major iterations or None)."""
    from pydrake.solvers import SnoptSolver, SolverOptions

    return _snopt_counted(SnoptSolver(), prog, initial_guess, SolverOptions() if options is None else options, None)


@dataclass(frozen=True)
class Solved:
    """One solve: Drake's result, the solver that ran ("snopt" | "ipopt"), its status text
    ("SNOPT info 1 (kSolutionFound)", "IPOPT status 0 (kSolutionFound)") and SNOPT's major iterations (None: IPOPT, or
    not reported)."""

    result: object  # pydrake.solvers.MathematicalProgramResult
    solver: str
    status: str
    major_iterations: int | None

    @property
    def success(self) -> bool:
        return bool(self.result.is_success())


def solve(prog, solver: str = "snopt", options: Mapping[str, object] | None = None, print_file: str | None = None,
          on_evaluation: Callable[[np.ndarray], None] | None = None, initial_guess=None) -> Solved:
    """Solve prog with SNOPT or IPOPT (`solver`; IPOPT if SNOPT is not available here), Ctrl-C staying an interrupt.

    `options`: solver options by name (e.g. {"Major iterations limit": 300}); `print_file`: the solver's log (SNOPT's
    print file, IPOPT's output_file); `on_evaluation(x)`: called with the decision variables at every evaluation the
    solver makes (a Drake visualization callback: it adds nothing to the problem)."""
    from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

    if solver not in SOLVERS:
        raise InputError("solver", f"one of {', '.join(SOLVERS)}, got {solver!r}")
    opt = SnoptSolver() if solver == "snopt" else IpoptSolver()
    if not opt.available():
        opt, solver = IpoptSolver(), "ipopt"
    opts = SolverOptions()
    for key, value in (options or {}).items():
        opts.SetOption(opt.solver_id(), key, value)
    if on_evaluation is not None:
        prog.AddVisualizationCallback(on_evaluation, prog.decision_variables())
    majors = None
    if solver == "snopt":
        result, majors = _snopt_counted(opt, prog, initial_guess, opts, print_file)
    else:
        if print_file is not None:
            opts.SetOption(opt.solver_id(), "output_file", str(print_file))
        result = solve_interruptibly(opt, prog, initial_guess, opts)
    details = result.get_solver_details()
    code = f"SNOPT info {details.info}" if solver == "snopt" else f"IPOPT status {details.status}"
    return Solved(result, solver, f"{code} ({result.get_solution_result().name})", majors)
