"""The design model of the double-ring truss (model/families/double_ring.py): `RingDesign`'s responses on its spatial bodies.

The same design vector, constraints and SQP as the planar families (optimize/design/model.py, sqp.py, refine.py):
v = [D, deployed angle, od_1, wall_1, ...] for the member groups of the unit file's family.optimizer.groups
(data/units/spatial/double_ring.json: outer_ring, inner_ring, radial; each a bar group of its `bars`). What differs is
the structural model under it:

* the deployed, cantilevered ring of structure/double_ring.build_structure (rigid finite elements, k per bar, the hubs
  as stars of hinge springs, the base corner's four hubs welded), cut into the affine K and M of sizing.affine_structure,
  so the frequencies' sizing gradient is the exact eigenvalue sensitivity phi^T (dK - lambda dM) phi on that model;
* the mass is the tubes and one hinge mass per hub and per pivot (the welded base hubs' placeholder bodies are no mass of
  the ring: `fixed_mass` is the hinge masses the bars carry);
* each group's column is its longest bar, pin to pin (effective length factor of design.json, K = 1: the full bar, as
  the planar scissor links), for Euler and shell buckling;
* the stowed and deployed envelope is the closed form's (DoubleRing.envelope, the baseline tube's radius);
* the deployment loads are a fixed case (the unit file's `tension_model: fixed`, `peak_cable_tension_N`, and
  `lock_up_model: fixed`, design.json's lock_up_shock_N): a per-design deployment run of the ring costs 60-120 CPU s.

Only the cantilevered boundary is built (structure/double_ring.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from tsdtm_drake.config import Material, TubeSection
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.optimize.design.config import DesignConfig, load_design_config
from tsdtm_drake.optimize.design.loads import DeploymentLoads
from tsdtm_drake.optimize.design.model import Geometry, RingDesign, containing, family_config, variables_of
from tsdtm_drake.optimize.design.sizing import AffineStructure, GroupSizing, affine_structure
from tsdtm_drake.structure.double_ring import build_structure

FAMILY = "double_ring"


@dataclass(frozen=True)
class SpatialFamily:
    """The unit file of a spatial family as the design model reads it: its name and its raw blocks (`get`, as Topology's)."""

    name: str
    raw: dict = field(repr=False, compare=False, hash=False)

    def get(self, key: str, default=None):
        return self.raw.get(key, default)


@dataclass(frozen=True)
class DoubleRingSpec:
    """The double ring a design model sizes: N bays, aperture (m), deployed angle (rad), material and tube section."""

    units: int
    aperture: float
    deployed_angle: float
    material: Material
    section: TubeSection
    topology: SpatialFamily

    @property
    def deployed_angle_deg(self) -> float:
        return math.degrees(self.deployed_angle)

    @classmethod
    def of(cls, units: int, aperture: float | None = None, deployed_angle: float | None = None, material: str | Material | None = None,
           section: str | TubeSection | None = None) -> DoubleRingSpec:
        """None: defaults.json's aperture, material and section, the unit file's deployed angle."""
        dr = DoubleRing(aperture=aperture, ring_units=units, deployed_angle=deployed_angle, material=material, section=section)
        return cls(dr.ring_units, float(dr.aperture), float(dr.deployed_angle), dr.material, dr.section, SpatialFamily(FAMILY, dr.data))


def sized_groups(data: dict) -> tuple[str, ...]:
    """The groups the unit file's family.optimizer.groups names, in design-vector order; each must be a group of its bars."""
    block = data.get("family", {}).get("optimizer", {}).get("groups")
    if not block:
        raise InputError("family", f"'{data.get('name')}': the unit file has no family.optimizer.groups block (the groups it sizes)")
    groups = tuple(g for g in block if not g.startswith("_"))
    known = {b["group"] for b in data["bars"].values()}
    unknown = [g for g in groups if g not in known]
    if unknown or len(set(groups)) != len(groups) or set(groups) != known:
        raise InputError("family", f"'{data.get('name')}': family.optimizer.groups must name each of its bar groups once "
                                   f"({', '.join(sorted(known))}), got {', '.join(groups)}")
    return groups


class DoubleRingDesign(RingDesign):
    """RingDesign on the double ring's spatial bodies (module docstring); the SQP, refinement and verification use it as is."""

    def __init__(self, units: int, segments: int | None = None, boundary: str | None = None, material_name: str | None = None,
                 config: DesignConfig | None = None, spec: DoubleRingSpec | None = None) -> None:
        config = load_design_config() if config is None else config
        self.segments = config.segments.optimise if segments is None else segments
        self.boundary = config.requirements.boundary if boundary is None else boundary
        if self.boundary != "cantilever":
            raise InputError("boundary", f"the double ring's structural model is cantilevered at its base corner (structure/double_ring.py), "
                                         f"got '{self.boundary}'")
        self.spec = DoubleRingSpec.of(units, material=material_name) if spec is None else spec
        self.units = self.spec.units
        self.groups = sized_groups(self.spec.topology.raw)
        self.variables = variables_of(self.groups)
        self.config = family_config(config, self.spec.topology)
        self.mat = self.spec.material
        self._reset()

    def resegmented(self, segments: int) -> DoubleRingDesign:
        return DoubleRingDesign(self.units, segments, self.boundary, None, self.config, self.spec)

    def baseline(self) -> np.ndarray:
        sec = self.spec.section
        return np.r_[self.spec.aperture, self.spec.deployed_angle, GroupSizing.uniform(sec.outer_diameter, sec.wall, self.mat, len(self.groups)).x]

    def ring(self, aperture: float, angle: float, units: int | None = None) -> DoubleRing:
        """The deployed double ring at D = aperture, deployed angle `angle` (rad), baseline tubes."""
        return DoubleRing(aperture=float(aperture), ring_units=self.units if units is None else units, deployed_angle=float(angle),
                          material=self.mat, section=self.spec.section, data=self.spec.topology.raw)

    def _build_geometry(self, aperture: float, angle: float, k: int) -> Geometry:
        t0 = time.perf_counter()
        dr = self.ring(aperture, angle)
        hs, ds, _ = dr.envelope(dr.stowed_angle)
        hd, dd, _ = dr.envelope(dr.deployed_angle)
        return Geometry(aperture, angle, ring_model(dr, k, self.groups), ds, hs, hd, dd, time.perf_counter() - t0)

    def stowed_bundle(self, units: int, aperture: float, angle: float) -> tuple[float, float]:
        dr = self.ring(aperture, angle, units)
        h, d, _ = dr.envelope(dr.stowed_angle)
        return float(d), float(h)

    def deployment_loads(self, aperture: float, angle: float) -> DeploymentLoads:
        """The fixed load case of the unit file (module docstring): its peak cable tension plus design.json's lock-up shock."""
        lc = self.config.load_case
        if lc.tension_model != "fixed" or lc.lock_up_model != "fixed":
            raise InputError("family", "the double ring's deployment loads are a fixed case (its unit file's tension_model and lock_up_model "
                                       "'fixed'): the per-design reduced models are the planar Mechanism's")
        return DeploymentLoads(self.units, float(aperture), math.degrees(angle), "fixed", math.nan, math.nan, lc.peak_cable_tension_N,
                               lc.lock_up_shock_N, math.nan, "not used: fixed load case")

    def _load_model(self, v: np.ndarray, geo: Geometry) -> AffineStructure:
        return geo.model


def ring_model(dr: DoubleRing, segments: int, groups: tuple[str, ...]) -> AffineStructure:
    """The affine K and M of the deployed, cantilevered double ring (k elements per bar) in the per-group constants, with the ring's
    own fixed mass (the hinge masses; the welded base hubs' placeholder bodies excluded) and each group's longest bar as its column."""
    st = build_structure(dr, segments)
    am = affine_structure(st, groups)
    free_mass = sum(s.mass for n, s in st.segments.items() if n not in st.welded)
    rho_a0 = dr.material.density * dr.section.area
    longest = np.array([max(dr.bar_lengths[b.name] for b in dr.bars if b.group == g) for g in groups])
    return replace(am, fixed_mass=free_mass - rho_a0 * float(am.group_length.sum()), group_max_length=longest)


def double_ring_design(units: int, aperture: float | None = None, deployed_angle: float | None = None, segments: int | None = None,
                       material: str | None = None, section: str | None = None, config: DesignConfig | None = None) -> DoubleRingDesign:
    """The design model of one double ring, with design.json's aperture and angle bounds (and its aperture requirement) widened to
    contain its geometry, as model.design_for_spec does for a report's ring: a sizing at a fixed geometry outside them (a 5 m ring)
    is that geometry's."""
    cfg = load_design_config() if config is None else config
    spec = DoubleRingSpec.of(units, aperture, deployed_angle, material, section)
    return DoubleRingDesign(units, segments, config=containing(cfg, spec.aperture, spec.deployed_angle_deg), spec=spec)

