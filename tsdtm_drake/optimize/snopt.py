"""SNOPT solves that also return the major-iteration count, which Drake's binding does not expose (SnoptSolverDetails
has info, F, Fmul, xmul and solve time only): it is read from SNOPT's own print file, written to a temporary
directory that is removed before the call returns."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

_MAJOR = re.compile(r"No\. of major iterations\s+(\d+)")


def solve_counted(prog, options=None, initial_guess=None):
    """SnoptSolver().Solve(prog, initial_guess, options) -> (result, major iterations or None)."""
    from pydrake.solvers import CommonSolverOption, SnoptSolver, SolverOptions

    opts = SolverOptions() if options is None else options
    with tempfile.TemporaryDirectory(prefix="tsdtm-snopt-") as tmp:
        path = Path(tmp) / "snopt.out"
        opts.SetOption(CommonSolverOption.kPrintFileName, str(path))
        result = SnoptSolver().Solve(prog, initial_guess, opts)
        text = path.read_text(errors="replace") if path.exists() else ""
    found = _MAJOR.findall(text)
    return result, (int(found[-1]) if found else None)
