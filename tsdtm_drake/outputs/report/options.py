"""What a report depends on (ReportOptions, by option group) and how a title names the design it is about."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from tsdtm_drake.errors import InputError
from tsdtm_drake.model import compare
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.model.mechanism import RingSpec


@dataclass(frozen=True)
class ReportOptions:
    """Everything a report depends on, by group: the design, the modal study, the deployment runs, recordings. The design is a
    planar family's RingSpec or the double-ring truss (a DoubleRing: its sections are sections/spatial.py's)."""

    spec: RingSpec | DoubleRing = field(default_factory=RingSpec)
    segments: int | None = None  # modal: elements per tube (None: data/structure.json)
    modes: int = 10  # modal: elastic modes per case
    speed: float | None = None  # deployment: winch speed, m/s (None: data/deployment.json)
    recordings: bool = True  # Meshcat HTML recordings

    def group(self, name: str) -> dict:
        groups = {"design": asdict(self.spec), "modal": {"segments": self.segments, "modes": self.modes},
                  "deployment": {"speed": self.speed}, "recordings": {"recordings": self.recordings}}
        if name not in groups:
            raise InputError("uses", f"unknown option group '{name}' (known: {', '.join(groups)})")
        return groups[name]


def name_of(x) -> str:
    """A resolved Material / TubeSection / Topology by its name (a plain string as it is)."""
    return str(getattr(x, "name", x))


def design_label(spec: RingSpec) -> str:
    """'25 m / 12 units, with-links, M55J/954-6, cfrp_tube_40x1.5': which design a title or table is about."""
    from tsdtm_drake.config import load_catalog

    if isinstance(spec, DoubleRing):
        what = "one module" if spec.units == 1 else "the ring"
        return (f"{spec.aperture:g} m / {spec.ring_units} bays ({what}), {spec.variant}, {name_of(spec.material)}, {name_of(spec.section)}, "
                "double_ring family")
    family = name_of(spec.topology)
    named = "" if family == load_catalog().defaults.topology else f", {family} family"  # another ring family than the default's
    return f"{compare.ring_label(spec)}, {spec.variant}, {name_of(spec.material)}, {name_of(spec.section)}{named}"


def ring_part(label: str) -> str:
    """'25 m / 12 units' of a design label (what a heading must name to be about that design)."""
    return label.split(",")[0]


def design_rows(spec: RingSpec) -> list[tuple[str, str]]:
    """The design's parameters (user units) and its main derived sizes, for the top of the index."""
    from tsdtm_drake.model.envelope import storage

    if isinstance(spec, DoubleRing):
        st, lengths = spec.storage(), spec.lengths
        return [("aperture D (outer hub circle, deployed)", f"{spec.aperture:g} m"), ("bays N", f"{spec.ring_units}"),
                ("units", "1 (one module)" if spec.units == 1 else f"{spec.units} (the ring)"), ("variant", spec.variant),
                ("material", name_of(spec.material)), ("tube section", name_of(spec.section)),
                ("deployed angle (bars to the ring's plane)", f"{math.degrees(spec.deployed_angle):.4g} deg"),
                ("stowed angle", f"{math.degrees(spec.stowed_angle):.4g} deg"), ("family", "double_ring (data/units/spatial/double_ring.json)"),
                ("bars outer / inner / radial", " / ".join(f"{lengths[k]:.3f}" for k in ("outer", "inner", "radial")) + " m"),
                ("deployed height", f"{st.deployed_height_m:.3f} m"),
                ("stowed height / diameter (the ring)", f"{st.stowed_height_m:.3f} m / {st.stowed_diameter_m:.3f} m"),
                ("mass", f"{spec.total_mass:.2f} kg")]
    s = storage(spec)
    return [("aperture D (deployed ring diameter)", f"{spec.aperture:g} m"), ("units N", f"{spec.units}"),
            ("variant", spec.variant), ("material", name_of(spec.material)), ("tube section", name_of(spec.section)),
            ("deployed angle", f"{math.degrees(spec.deployed_angle):.4g} deg"), ("stowed angle", f"{math.degrees(spec.stowed_angle):.4g} deg"),
            ("collars", spec.collars), ("unit topology", name_of(spec.topology)),
            ("stretched length (chord)", f"{s.stretched_length_m:.3f} m"), ("deployed height", f"{s.deployed_height_m:.3f} m"),
            ("stowed height / diameter", f"{s.stowed_height_m:.3f} m / {s.stowed_diameter_m:.3f} m"),
            ("ring mass", f"{s.total_mass_kg:.1f} kg")]
