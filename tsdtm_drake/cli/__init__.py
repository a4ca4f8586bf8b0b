"""The `tsdtm` command line: geometry, sdf, mobility, animate, deploy, modal, optimize-deployment, optimize-design,
report, materials, thermal, uncertainty.

Contract (EPILOG in `parser`, README "Exit status"): bad input is one line `tsdtm: error: --PARAM: what` on stderr
and exit 2 (argparse's own errors included, a misspelled option or command with a suggestion), every input
check before any warning; a failed solve, or an optimisation where no design meets the requirements, exit 3;
a result that could not be written (disk full, a file-size limit) exit 4; Ctrl-C one line `tsdtm: interrupted`
and exit 130, SIGTERM `tsdtm: terminated` and exit 143, from the first instruction of main on. Nothing is
created on disk before there are results, and a result directory appears whole or not at all. Defaults come
from the package data (tsdtm_drake/data/), never from literals here.

The package's parts: `contract` (exit codes, the error line, the parser class, shared option types and checks,
the signal handlers), `parser` (build_parser, EPILOG) and one module per command group: `model` (geometry, sdf,
mobility, animate), `deploy`, `modal`, `optimize_deployment`, `optimize_design`, `report`, `materials` (materials,
thermal), `uncertainty`; `main` is here. Every module imports only the standard library at the top (and the package's version and
error types), so that an interrupt while the package loads is handled too.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from collections.abc import Sequence

from tsdtm_drake.cli.contract import (
    EXIT_INPUT,
    EXIT_OUTPUT,
    EXIT_SOLVE,
    _deferred_since,
    _handler_pid,
    _install_signal_handlers,
    _interrupted,
    _option,
    _pending_warnings,
    _say_error,
    _signals_seen,
    _with_suggestion,
)
from tsdtm_drake.cli.parser import build_parser
from tsdtm_drake.errors import InputError, OutputError, SolveError

__all__ = ["build_parser", "main"]


def _run(argv: Sequence[str] | None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")  # headless: figures are only ever written to files
    args = None
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help, --version, argparse's errors (already printed, one line)
            return int(e.code or 0)
        if args.command is None:
            parser.print_help(sys.stderr)
            return EXIT_INPUT
        args.func(args)
    except InputError as e:  # one line only: the design's warnings of a refused run are not printed
        _say_error(_option(e.parameter), _with_suggestion(str(e).split(": ", 1)[1]))
        return EXIT_INPUT
    except SolveError as e:
        _say_error(None, f"solve failed: {e}")
        return EXIT_SOLVE
    except OutputError as e:
        _say_error(_option(e.parameter), str(e).split(": ", 1)[1])
        return EXIT_OUTPUT
    if _deferred_since:  # a signal that came while a module loaded, not raised before the run ended: still an interrupt
        raise KeyboardInterrupt(signal.Signals(_signals_seen[-1]).name)
    _pending_warnings(args)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """The `tsdtm` command (also `python -m tsdtm_drake.cli`): the exit status of EPILOG. The signal handlers go in
    first, so an interrupt while the package and Drake load is one line too. Called with an argv (in-process use,
    the tests) the previous handlers are restored on return; called as the program (argv None: the console script,
    `python -m`), Ctrl-C and SIGTERM are ignored once the exit status is decided, so that the interpreter's
    shutdown keeps it (a signal then would end the process with no line after a complete run)."""
    old = _install_signal_handlers()
    _signals_seen.clear()
    try:
        try:
            return _run(argv)
        except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM anywhere in the run
            return _interrupted(e)
    except KeyboardInterrupt as e:  # a second one while the first was being reported
        return _interrupted(e)
    finally:
        if signal.SIGALRM in old:
            signal.setitimer(signal.ITIMER_REAL, 0)
        for s, h in old.items():
            signal.signal(s, signal.SIG_IGN if argv is None and s != signal.SIGALRM else h)
        _handler_pid.pop()
        _deferred_since.clear()
        if argv is None:  # the program ends here: the interpreter's shutdown then does not traverse every object left
            gc.freeze()  # (a collection over the plant, the figures' objects: ~0.4 CPU s after a deployment run)
