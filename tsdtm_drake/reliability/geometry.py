"""A sample's perturbed geometry: the pin-position errors from pin clearance, built into the design and solved.

The sample's per-lug offsets (data/reliability.json `pin_offset_m`, reliability/inputs.py) become the design's
`pin_errors` (model/linkage.UnitSpec): each link's bore at each pin moved in the link's frame. The unit's closure is
then solved on the perturbed links (the least-squares pose, as the loops are over-constrained), the Mechanism and its
plant are rebuilt from that spec on the worker, and every unit of the ring is built with the same errors. A sample
whose offsets are all zero keeps the design as it is (the nominal geometry, to the bit).
"""

from __future__ import annotations

from dataclasses import replace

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


def sample_pin_errors(spec: RingSpec, sample: Sample, data: dict | None = None) -> tuple[tuple[str, str, float, float], ...]:
    """The sample's offsets as the design's pin_errors ((link, node, dx, dy), lug order); () when it has none or all are
    zero."""
    name = _offset_name(data)
    if name is None:
        return ()
    xs, ys = (sample.values(c) for c in lug_names(name))
    if not xs.size or not (xs.any() or ys.any()):
        return ()
    lugs = UnitLinkage(spec.unit_spec).lugs()
    if xs.size != len(lugs):
        raise ValueError(f"the sample has {xs.size} lug offsets, the design's unit {len(lugs)} lugs")
    return tuple((k, n, float(x), float(y)) for (k, n), x, y in zip(lugs, xs, ys, strict=True))


def sample_mechanism(mech: Mechanism, sample: Sample, data: dict | None = None) -> Mechanism:
    """The mechanism the sample runs on: `mech` rebuilt with the sample's pin errors (mech itself without any)."""
    errors = sample_pin_errors(mech.spec, sample, data)
    return mech if not errors else Mechanism(replace(mech.spec, pin_errors=errors))


def clearance_covariates(mech: Mechanism) -> dict[str, float]:
    """inputs.LUG_COVARIATES of a (perturbed) mechanism: its deployed chord less the nominal one (m) and the largest
    least-squares residual of its unit's closure at stowed and deployed (m)."""
    unit, nominal = mech.unit, mech.unit.nominal
    chord = mech.chord_of(mech.ref) - _chord(nominal, mech.ref.theta)
    residual = max(mech.ref.residual, unit.config(0.0).residual)
    return {"clearance_chord_m": float(chord), "clearance_residual_m": float(residual)}


def _chord(unit: UnitLinkage, theta: float) -> float:
    posts = unit.topo.posts
    cfg = unit.solve(theta)
    return float(cfg.nodes[posts["right"]["pin"]][0] - cfg.nodes[posts["left"]["pin"]][0] + 2 * unit.post_offset)
