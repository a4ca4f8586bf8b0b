"""Helpers shared by the CLI tests: strict JSON and the CLI's exit code in-process."""

from __future__ import annotations

import json

from tsdtm_drake.cli import main


def _refuse_constant(c):
    raise ValueError(f"non-standard JSON constant {c}")


def strict_loads(text: str):
    """json.loads that rejects NaN / Infinity, as strict parsers do."""
    return json.loads(text, parse_constant=_refuse_constant)


def run(argv: list[str]) -> int:
    """Exit code of the CLI, whether it returns or exits."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code or 0)
