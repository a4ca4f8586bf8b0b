"""A sample's perturbed geometry: the pin-position errors from pin clearance, built into the design and solved.

The sample's per-lug offsets (data/reliability.json `pin_offset_m`, reliability/inputs.py) become the design's
`pin_errors` (model/linkage.UnitSpec): each link's bore at each pin moved in the link's frame. The unit's loops are
over-constrained, so part of the offsets (their component on UnitLinkage.misfit_basis: 12 combinations of 76 on the
TSDTM) cannot be taken by rigid links; that part is taken up in the pins' play (a pin shifts in its bore) and the
geometry is built from the rest. Its closure is then solved on the perturbed links (the least-squares pose, which for
the remaining errors closes to second order in them), the Mechanism and its plant are rebuilt from that spec on the
worker, and every unit of the ring is built with the same errors. A sample whose offsets are all zero keeps the design
as it is (the nominal geometry, to the bit).
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from tsdtm_drake.config import load_reliability
from tsdtm_drake.model.linkage import UnitLinkage
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import Sample, lug_names


def lug_count(spec: RingSpec) -> int:
    """How many lugs (bores at a pin) the design's unit has: the per-lug input's count."""
    return len(UnitLinkage(spec.unit_spec).lugs())


def _offset_name(data: dict | None = None) -> str | None:
    d = load_reliability() if data is None else data
    return next((name for name, spec in d["inputs"].items() if spec["per"] == "lug"), None)


def has_offsets(sample: Sample, data: dict | None = None) -> bool:
    """Whether the sample carries per-lug pin offsets (drawn with the design's lug count)."""
    name = _offset_name(data)
    return name is not None and f"{lug_names(name)[0]}[0]" in sample.inputs


def _offsets(spec: RingSpec, sample: Sample, data: dict | None) -> tuple[list[tuple[str, str]], np.ndarray, dict] | None:
    """(lugs, the sample's offsets (n_lugs, 2), the input's data), or None when it has none or all are zero."""
    d = load_reliability() if data is None else data
    name = _offset_name(d)
    if name is None:
        return None
    xs, ys = (sample.values(c) for c in lug_names(name))
    if not xs.size or not (xs.any() or ys.any()):
        return None
    lugs = UnitLinkage(spec.unit_spec).lugs()
    if xs.size != len(lugs):
        raise ValueError(f"the sample has {xs.size} lug offsets, the design's unit {len(lugs)} lugs")
    return lugs, np.column_stack([xs, ys]), d["inputs"][name]


@lru_cache(maxsize=8)
def _misfit_basis(unit_spec, points: int, rank_tol: float) -> np.ndarray:
    return UnitLinkage(unit_spec).misfit_basis(points, rank_tol)


def split_offsets(spec: RingSpec, sample: Sample, data: dict | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(built, play), each (n_lugs, 2): the sample's offsets split into the part the geometry is built with (orthogonal to
    the unit's misfit basis) and the part taken up in the pins' play; None without offsets."""
    got = _offsets(spec, sample, data)
    if got is None:
        return None
    _, e, inp = got
    q = _misfit_basis(spec.unit_spec, int(inp["play_points"]), float(inp["play_rank_tol"]))
    # rounded to `split_grid_m` (1e-15 m): the SVD's last bits can differ between processes (BLAS threading), and a
    # serial, local and distributed study must build the same geometry to the bit
    grid = float(inp["split_grid_m"])
    play = np.round((q @ (q.T @ e.ravel())).reshape(e.shape) / grid) * grid
    return e - play, play


def sample_pin_errors(spec: RingSpec, sample: Sample, data: dict | None = None) -> tuple[tuple[str, str, float, float], ...]:
    """The design's pin_errors of the sample ((link, node, dx, dy), lug order): the built part of its offsets; () when it
    has none or all are zero."""
    split = split_offsets(spec, sample, data)
    if split is None:
        return ()
    lugs = UnitLinkage(spec.unit_spec).lugs()
    return tuple((k, n, float(x), float(y)) for (k, n), (x, y) in zip(lugs, split[0], strict=True))


def sample_mechanism(mech: Mechanism, sample: Sample, data: dict | None = None) -> Mechanism:
    """The mechanism the sample runs on: `mech` rebuilt with the sample's pin errors (mech itself without any)."""
    errors = sample_pin_errors(mech.spec, sample, data)
    return mech if not errors else Mechanism(replace(mech.spec, pin_errors=errors))


def clearance_covariates(mech: Mechanism, sample: Sample, data: dict | None = None) -> dict[str, float]:
    """inputs.LUG_COVARIATES of the sample on its (perturbed) mechanism: the deployed chord less the nominal one (m), the
    largest least-squares residual of the unit's closure at stowed and deployed (m) and the largest offset of one lug
    taken up in the play (m)."""
    unit, nominal = mech.unit, mech.unit.nominal
    chord = mech.chord_of(mech.ref) - _chord(nominal, mech.ref.theta)
    residual = max(mech.ref.residual, unit.config(0.0).residual)
    split = split_offsets(mech.spec, sample, data)
    play = 0.0 if split is None else float(np.max(np.linalg.norm(split[1], axis=1)))
    return {"clearance_chord_m": float(chord), "clearance_residual_m": float(residual), "clearance_play_m": play}


def _chord(unit: UnitLinkage, theta: float) -> float:
    posts = unit.topo.posts
    cfg = unit.solve(theta)
    return float(cfg.nodes[posts["right"]["pin"]][0] - cfg.nodes[posts["left"]["pin"]][0] + 2 * unit.post_offset)
