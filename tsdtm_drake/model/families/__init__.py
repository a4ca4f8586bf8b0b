"""Per-family geometry in closed form, where a ring family needs one.

A ring family is data (tsdtm_drake/data/units/NAME.json with a "family" block, listed by config.families). A family
on the scissor lattice (tsdtm, double_scissor) needs no code: model/linkage.py places its nodes from their lattice
coordinates. A family whose geometry has a closed form of its own keeps it in tsdtm_drake/model/families/NAME.py;
`closed_form(name)` returns that module, or None for a lattice family. A spatial family (its bars in several planes,
data/units/spatial/NAME.json, which the planar catalog does not read) is only such a module: double_ring.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType


def closed_form(name: str) -> ModuleType | None:
    """The module tsdtm_drake.model.families.NAME if the family has one, else None (the generic lattice path)."""
    module = f"{__name__}.{name}"
    if not name.isidentifier() or importlib.util.find_spec(module) is None:
        return None
    return importlib.import_module(module)
