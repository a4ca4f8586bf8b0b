"""The command line's contract, shared by every command: exit codes, the one-line error and its suggestion, the
argument parser in that style, the option types and checks the commands share, and the SIGINT / SIGTERM handlers
(EPILOG in tsdtm_drake/cli/parser.py states it)."""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys

from tsdtm_drake.errors import InputError

PROG = "tsdtm"
OUT = "--output"
EXIT_INPUT, EXIT_SOLVE, EXIT_OUTPUT, EXIT_SIGINT, EXIT_SIGTERM = 2, 3, 4, 128 + signal.SIGINT, 128 + signal.SIGTERM


def load_catalog():
    from tsdtm_drake.config import load_catalog as load

    return load()


def load_deployment():
    from tsdtm_drake.config import load_deployment as load

    return load()


def _say_error(param: str | None, message: str) -> None:
    print(f"{PROG}: error: {param + ': ' if param else ''}{message}", file=sys.stderr)


def _suggest(word: str, candidates) -> str:
    """'; did you mean X?' for the closest candidate, or ''."""
    import difflib

    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""


class _Parser(argparse.ArgumentParser):
    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unrecognised option is blamed on itself with the closest option of the command given."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            sub = self
            for action in self._actions:
                if isinstance(action, argparse._SubParsersAction) and getattr(ns, action.dest, None) in action.choices:
                    sub = action.choices[getattr(ns, action.dest)]
            word = extras[0].split("=", 1)[0]
            options = [o for a in sub._actions for o in a.option_strings if o.startswith("--")]
            what = "unrecognized option" if word.startswith("-") else "unexpected argument"
            _say_error(word, what + (_suggest(word, options) if word.startswith("-") else ""))
            self.exit(EXIT_INPUT)
        return ns

    def error(self, message: str):
        """argparse's errors in our style: one line, the option first (`argument --x: msg` -> `--x: msg`), a close
        match offered for an invalid choice."""
        m = re.match(r"argument ([^:]+): (.*)", message)
        if m:
            param = m[1].split("/")[-1] if m[1].startswith("-") else m[1]
            text = m[2]
            c = re.match(r"invalid choice: '([^']*)' \(choose from (.*)\)", text)
            if c:
                text += _suggest(c[1], [x.strip().strip("'") for x in c[2].split(",")])
            _say_error(param, text)
        else:
            m = re.match(r"the following arguments are required: (.*)", message)
            _say_error(m[1].split(",")[0].split("/")[-1], "required") if m else _say_error(None, message)
        self.exit(EXIT_INPUT)


def _finite_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: '{text}'") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be finite, got '{text}'")
    return x


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: '{text}'") from None


def _family_option(p: argparse.ArgumentParser, help_extra: str = "", spatial: bool = False) -> None:
    """--family NAME: the ring family (a unit topology file with a "family" block); the help lists the data's families, and
    with `spatial` (a command that runs them, cli/spatial.py) the spatial ones (data/units/spatial/NAME.json)."""
    cat = load_catalog()
    names = " | ".join(cat.families)
    extra = f"; spatial: {' | '.join(cat.spatial)} (tsdtm_drake/data/units/spatial/NAME.json)" if spatial and cat.spatial else ""
    p.add_argument("--family", default=cat.defaults.topology, metavar="NAME",
                   help=f"ring family: {names} (tsdtm_drake/data/units/NAME.json; default %(default)s){extra}{help_extra}")


def _family(args):
    """The family the options name (bad input names --family; a spatial family is refused: cli/spatial.py runs it)."""
    cat = load_catalog()
    name = getattr(args, "family", None) or cat.defaults.topology
    if name in cat.spatial:
        label = cat.spatial[name]["family"]["label"]
        raise InputError("--family", f"the {label} ({name}) is a spatial family: geometry, sdf, mobility, animate, modal, deploy and report "
                                     "run on it, this command does not (docs/double_ring.md)")
    return cat.family(name)


def _model_options(p: argparse.ArgumentParser, units_help: str = "number of units N (>= 3), or 1 for a single unit",
                   family: bool = False, spatial: bool = False) -> None:
    cat = load_catalog()
    d = cat.defaults
    if family:
        _family_option(p, spatial=spatial)
    p.add_argument("--aperture", type=_finite_float, default=d.aperture, help="deployed ring diameter D, m (default %(default)s)")
    p.add_argument("--units", type=_int, default=d.units, help=f"{units_help} (default %(default)s)")
    p.add_argument("--variant", default=d.variant, help=f"{' | '.join(cat.topology(d.topology).variants)} (default %(default)s)")
    p.add_argument("--material", default=d.material, help=f"{' | '.join(cat.materials)} (tsdtm_drake/data/materials.csv; default %(default)s)")
    p.add_argument("--section", default=d.section, help=f"{' | '.join(cat.sections)} (tsdtm_drake/data/sections.json; default %(default)s)")
    p.add_argument("--collars", default=d.collars, help="shared (one collar per post, synchronises neighbours) | per-unit (default %(default)s)")
    p.add_argument("--deployed-angle", type=_finite_float, default=round(math.degrees(d.deployed_angle), 12),
                   help="deployed angle between L1 and the horizontal links, deg (default %(default)s)")
    p.add_argument("--stowed-angle", type=_finite_float, default=round(math.degrees(d.stowed_angle), 12),
                   help="stowed angle between L1 and the horizontal links, deg (default %(default)s)")


def _spec(args):
    """The design from the model options (degrees only here), checked once; one that cannot be built is refused."""
    from tsdtm_drake.model.mechanism import RingSpec, design_warnings

    topology = _family(args).topology if getattr(args, "family", None) is not None else None
    spec = RingSpec.from_degrees(args.deployed_angle, args.stowed_angle, aperture=args.aperture, units=args.units, variant=args.variant,
                                 material=args.material, section=args.section, collars=args.collars, topology=topology)
    args.warnings = design_warnings(spec, load_catalog().defaults.limits)
    return spec


def _warn(args) -> None:
    """The design's warnings, one line each, once every input check has passed (an error stays one line). A long
    command calls it before its long part, once all its checks are done; main prints those not printed yet at the
    end of a run that succeeded (the quick commands leave them to main: a check inside the library comes first)."""
    for w in getattr(args, "warnings", ()):
        print(f"{PROG}: warning: {w}", file=sys.stderr)
    args.warned = True


def _print_json(obj) -> None:
    from tsdtm_drake.outputs.io import json_text

    print(json_text(obj))


def _check_model_size(mech, segments: int | None, option: str = "--segments") -> None:
    """Refuse a structural model larger than data/structure.json's max_dof before it is built (building one is the
    slow part): 6 DoF per rigid body, k + 1 bodies per tube (links and posts) and one per collar."""
    from tsdtm_drake.config import load_structure

    data = load_structure()
    k = int(data["segments"]) if segments is None else segments
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        return  # the model's own check names it
    tubes = sum(1 for b in mech.bodies.values() if b.kind in ("link", "post"))
    collars = sum(1 for b in mech.bodies.values() if b.kind == "collar")
    dof = 6 * (tubes * (k + 1) + collars)
    if dof > data["max_dof"]:
        k_max = max(1, (data["max_dof"] // 6 - collars) // tubes - 1)
        raise InputError(option, f"k = {k} makes a structural model of about {dof:.3g} degrees of freedom, more than the {data['max_dof']:g} "
                                 f"this machine is given (max_dof in data/structure.json); k <= {k_max} fits for this design")


_signals_seen: list[int] = []
_handler_pid: list[int] = []  # the process whose main installed the handlers


_IMPORTING = "<frozen importlib._bootstrap"
_RETRY_S, _DEFER_MAX_S = 0.02, 2.0  # while a module loads: look again every 20 ms, raise anyway after 2 s


def _importing(frame) -> bool:
    """Whether this frame runs inside an import (a module's code, or a native module's initialisation, on the stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith(_IMPORTING):
            return True
        frame = frame.f_back
    return False


def _on_signal(signum, frame) -> None:
    """Ctrl-C and SIGTERM raise KeyboardInterrupt at once (what Drake's solver callbacks and every cleanup already
    handle), so every `finally` of the run (staging directories) runs; which one came decides the exit status.

    Not inside an import: an exception raised while a native module initialises (pydrake's run Python code as they
    load) comes out as `ImportError: initialization failed`, or is swallowed and ends the process by SIGINT after
    the run, so the interrupt waits until the import has finished (looked at again every 20 ms, for at most 2 s).
    A forked worker that inherited the handler ends as the signal's default does, without a traceback of its own."""
    import time

    if _handler_pid and os.getpid() != _handler_pid[-1]:
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    _signals_seen.append(signum)
    _deferred_since.append(time.monotonic())
    _raise_when_imported(frame)


def _raise_when_imported(frame) -> None:
    import time

    if _importing(frame) and time.monotonic() - _deferred_since[0] < _DEFER_MAX_S:
        signal.signal(signal.SIGALRM, lambda _s, f: _raise_when_imported(f))
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
        return
    signal.setitimer(signal.ITIMER_REAL, 0)
    _deferred_since.clear()
    raise KeyboardInterrupt(signal.Signals(_signals_seen[-1]).name)


_deferred_since: list[float] = []


def _install_signal_handlers() -> dict:
    """Our handler for SIGINT and SIGTERM (one that was inherited as ignored stays ignored: nohup, a background job);
    returns the previous ones."""
    old = {}
    _handler_pid.append(os.getpid())
    if _threading_main():
        for s in (signal.SIGINT, signal.SIGTERM):
            h = signal.getsignal(s)
            if h is not signal.SIG_IGN:
                old[s] = signal.signal(s, _on_signal)
        if old:
            old[signal.SIGALRM] = signal.getsignal(signal.SIGALRM)  # _raise_when_imported's timer
    return old


def _threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _interrupted(e: BaseException) -> int:
    term = bool(_signals_seen) and _signals_seen[-1] == signal.SIGTERM
    print(f"{PROG}: {'terminated' if term else 'interrupted'}", file=sys.stderr)
    return EXIT_SIGTERM if term else EXIT_SIGINT


def _option(parameter: str) -> str:
    """The option an error names: "-o/--output" -> "--output" (one spelling per option), a library name as its option."""
    param = parameter.split("/")[-1]
    return param if param.startswith("-") or ":" in param else "--" + param.replace("_", "-")


def _with_suggestion(message: str) -> str:
    """A library's 'unknown X 'name' (known: a, b)' or 'must be one of a, b, got 'name'' with the closest name offered."""
    m = re.search(r"unknown [\w ]+ '([^']*)' \(known: ([^)]*)\)", message) or re.search(r"must be one of (.*), got '([^']*)'", message)
    if m is None or "did you mean" in message:
        return message
    word, known = (m[1], m[2]) if message[m.start():].startswith("unknown") else (m[2], m[1])
    return message + _suggest(word, [k.strip() for k in known.split(",")])


def _pending_warnings(args) -> None:
    """The design's warnings of a run that succeeded, if the command has not printed them yet (a failed run prints its
    one error line only)."""
    if args is not None and not getattr(args, "warned", False):
        _warn(args)
