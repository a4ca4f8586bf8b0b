"""Typed, immutable views of the plain data files shipped in the package (tsdtm_drake/data/).

Every file is read once into frozen dataclasses (`Catalog`: defaults, unit topologies, materials,
sections, the paper's printed values) that callers receive and pass on explicitly; nothing handed
out can be mutated, so one caller cannot change what a later Mechanism sees. Files are read
through importlib.resources, so an installed wheel works; `load_catalog(data_dir)` (a folder laid
out like tsdtm_drake/data/) lets a user point at a copy they have edited.

`Bound` is the declarative validation used by every spec: a field's metadata names the user-facing
parameter and its admissible range, and `validate` checks them in field order.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from functools import cache, cached_property
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from tsdtm_drake.errors import InputError


# ---- immutable JSON ------------------------------------------------------------------------
class FrozenDict(dict):
    """A dict that refuses mutation: JSON data handed out by reference cannot be changed through it.

    A dict subclass (not a MappingProxy) so that json.dumps and `isinstance(x, dict)` keep working."""

    def _refuse(self, *_a, **_k):
        raise TypeError("configuration data is immutable; copy it (e.g. thaw(x)) to change it")

    __setitem__ = __delitem__ = __ior__ = _refuse  # type: ignore[assignment]
    clear = pop = popitem = setdefault = update = _refuse  # type: ignore[assignment]

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items(), key=lambda kv: kv[0])))

    def __reduce__(self):  # picklable for worker processes
        return (FrozenDict, (dict(self),))


def freeze(obj: Any) -> Any:
    """Deep-immutable copy of parsed JSON: dicts -> FrozenDict, lists -> tuples."""
    if isinstance(obj, dict):
        return FrozenDict({k: freeze(v) for k, v in obj.items()})
    if isinstance(obj, (list, tuple)):
        return tuple(freeze(v) for v in obj)
    return obj


def thaw(obj: Any) -> Any:
    """Plain, mutable deep copy of frozen data (for a caller that wants to edit a copy)."""
    if isinstance(obj, dict):
        return {k: thaw(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [thaw(v) for v in obj]
    return obj


# ---- declarative validation ---------------------------------------------------------------
@dataclass(frozen=True)
class Bound:
    """Admissible values of one spec field, checked by `validate` (field metadata key "bound")."""

    parameter: str  # the user-facing name an error blames (a CLI option without the dashes)
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = True  # lo itself excluded
    hi_open: bool = True
    below: str | None = None  # name of a field this one must be smaller than
    integer: bool = False
    also: tuple = ()  # isolated admissible values outside [lo, hi] (units == 1)
    choices: tuple[str, ...] = ()
    display: float = 1.0  # factor to the unit shown in messages (rad -> deg)
    unit: str = ""

    def _show(self, x: float) -> str:
        return f"{x * self.display:g}{(' ' + self.unit) if self.unit else ''}"

    def check(self, value: Any, owner: Any) -> None:
        if self.choices:
            if value not in self.choices:
                raise InputError(self.parameter, f"must be one of {', '.join(self.choices)}, got '{value}'")
            return
        if self.integer:
            if isinstance(value, bool) or not isinstance(value, int):
                raise InputError(self.parameter, f"must be an integer, got {value!r}")
            if value in self.also:
                return
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(self.parameter, f"must be a finite number, got {value!r}")
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            raise InputError(self.parameter, self._range_text(value))
        if self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi)):
            raise InputError(self.parameter, self._range_text(value))
        if self.below is not None:
            other = getattr(owner, self.below)
            if not value < other:
                other_name = _bound_of(owner, self.below).parameter.replace("-", " ")
                raise InputError(self.parameter, f"must be smaller than the {other_name} ({self._show(other)}), got {self._show(value)}")

    def _range_text(self, value: float) -> str:
        u = f" {self.unit}" if self.unit else ""
        lo, hi = (None if x is None else f"{x * self.display:g}" for x in (self.lo, self.hi))
        if lo is not None and hi is not None:
            rng = f"lie in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}{u}"
        elif lo is not None:
            rng = f"be {'>' if self.lo_open else '>='} {lo}{u}"
        else:
            rng = f"be {'<' if self.hi_open else '<='} {hi}{u}"
        extra = "".join(f", or {a}" for a in self.also)
        return f"must {rng}{extra}, got {self._show(value)}"


def bounded(default: Any = None, **kw) -> Any:
    """A dataclass field with a `Bound` (see `validate`)."""
    return field(default=default, metadata={"bound": Bound(**kw)})


def _bound_of(obj: Any, name: str) -> Bound:
    return next(f.metadata["bound"] for f in fields(obj) if f.name == name)


def validate(obj: Any) -> None:
    """Check every field that declares a Bound, in declaration order (the first violation is raised)."""
    for f in fields(obj):
        b = f.metadata.get("bound")
        if b is not None:
            b.check(getattr(obj, f.name), obj)


# ---- materials and sections -----------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """One row of materials.csv; a blank cell is None (see `require`)."""

    name: str
    youngs_modulus: float | None  # Pa
    density: float | None  # kg/m^3
    poisson_ratio: float | None
    cte: float | None  # 1/K
    tensile_strength: float | None  # Pa
    max_temperature_c: float | None
    min_temperature_c: float | None = None
    thermal_conductivity: float | None = None  # W/(m K)
    yield_strength: float | None = None  # Pa
    laminate: str = ""  # what the values refer to (UD 0 deg, fabric, isotropic, ...)
    material_class: str = ""
    source: str = ""
    paper_row: bool = False  # one of the paper's seven rows
    verified: str = ""  # yes / partly / no: checked against the documents in verified_against
    verified_against: str = ""

    def require(self, *fields: str) -> Material:
        """Raise InputError naming the material and the first blank one of `fields`."""
        for f in fields:
            if getattr(self, f) is None:
                raise InputError("material", f"'{self.name}' has no {_MATERIAL_COLUMNS[f]} in materials.csv (blank), which this analysis needs")
        return self

    @property
    def shear_modulus(self) -> float:
        self.require("youngs_modulus", "poisson_ratio")
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


# dataclass field -> materials.csv column (units in the column name); a blank cell is None
_MATERIAL_COLUMNS = {
    "youngs_modulus": "youngs_modulus_Pa", "density": "density_kg_m3", "poisson_ratio": "poisson_ratio", "cte": "cte_per_K",
    "tensile_strength": "tensile_strength_Pa", "max_temperature_c": "max_temperature_C", "min_temperature_c": "min_temperature_C",
    "thermal_conductivity": "thermal_conductivity_W_mK", "yield_strength": "yield_strength_Pa",
}


def _material_from_row(row: Mapping[str, str]) -> Material:
    num = {k: (float(row[c]) if (row.get(c) or "").strip() else None) for k, c in _MATERIAL_COLUMNS.items()}
    return Material(name=row["name"], laminate=row.get("laminate") or "", material_class=row.get("class") or "",
                    source=row.get("source") or "", paper_row=(row.get("paper_row") or "0").strip() == "1",
                    verified=(row.get("verified") or "").strip(), verified_against=row.get("verified_against") or "", **num)


@dataclass(frozen=True)
class TubeSection:
    name: str
    outer_diameter: float = bounded(parameter="section", lo=0.0, unit="m")  # m
    wall: float = bounded(parameter="section", lo=0.0, unit="m")  # m

    def __post_init__(self) -> None:
        validate(self)
        if self.wall > self.outer_diameter / 2:
            raise InputError("section", f"{self.name}: need wall <= OD/2")

    @property
    def inner_diameter(self) -> float:
        return self.outer_diameter - 2 * self.wall

    @property
    def area(self) -> float:
        return math.pi / 4 * (self.outer_diameter**2 - self.inner_diameter**2)

    @property
    def second_moment(self) -> float:
        return math.pi / 64 * (self.outer_diameter**4 - self.inner_diameter**4)

    @property
    def polar_moment(self) -> float:
        return 2.0 * self.second_moment

    @property
    def radius_of_gyration(self) -> float:
        return math.sqrt(self.second_moment / self.area)


# ---- unit topology ------------------------------------------------------------------------
@dataclass(frozen=True)
class Topology:
    """One unit topology file (tsdtm_drake/data/units/NAME.json), deep-immutable.

    The typed fields are what the model reads; `topo["key"]` still reaches any entry of the file."""

    name: str
    nodes: Mapping[str, Mapping]
    links: Mapping[str, Mapping]
    posts: Mapping[str, Any]
    driver: Mapping[str, Any]
    fold_angle: Mapping[str, Any]
    variants: Mapping[str, Mapping]
    raw: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_json(cls, name: str, data: dict) -> Topology:
        raw = freeze(data)
        missing = [k for k in ("nodes", "links", "posts", "driver", "fold_angle", "variants") if k not in raw]
        if missing:
            raise InputError("unit", f"topology '{name}' lacks {', '.join(missing)}")
        return cls(name, raw["nodes"], raw["links"], raw["posts"], raw["driver"], raw["fold_angle"], raw["variants"], raw)

    def __getitem__(self, key: str) -> Any:
        return self.raw[key]

    def __contains__(self, key: str) -> bool:
        return key in self.raw

    def get(self, key: str, default: Any = None) -> Any:
        return self.raw.get(key, default)


@dataclass(frozen=True)
class Family:
    """A ring family: a unit topology file that carries a top-level "family" block (data/units/NAME.json).

    The block names the family (label, description), cites its geometry source (`_about`), states its mobility and
    whether the design optimiser can size it; a family whose geometry needs a closed form has it in
    tsdtm_drake/model/families/NAME.py (lattice families need none)."""

    name: str
    label: str
    description: str
    about: str
    mobility: Mapping[str, Any]
    sizable: bool
    sizable_why: str
    topology: Topology = field(repr=False)

    @classmethod
    def from_topology(cls, topo: Topology) -> Family:
        f = topo["family"]
        missing = [k for k in ("label", "description", "_about", "mobility", "optimizer") if k not in f]
        if missing:
            raise InputError("family", f"'{topo.name}': the family block lacks {', '.join(missing)}")
        opt = f["optimizer"]
        return cls(topo.name, str(f["label"]), str(f["description"]), str(f["_about"]), f["mobility"], bool(opt["sizable"]),
                   str(opt.get("why", "")), topo)


# ---- defaults -----------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignLimits:
    """Warning thresholds for physically doubtful designs (defaults.json "design_limits")."""

    max_slenderness: float  # link length / radius of gyration of the tube section
    min_length_to_diameter: float  # shortest link / tube outer diameter
    max_height_to_aperture: float  # deployed ring height / aperture


@dataclass(frozen=True)
class Defaults:
    """tsdtm_drake/data/defaults.json, SI (angles in radians)."""

    aperture: float  # m
    units: int
    topology: str
    variant: str
    material: str
    section: str
    collars: str  # shared | per-unit
    deployed_angle: float  # rad
    stowed_angle: float  # rad
    hinge_mass: float  # kg per hinge node
    collar_mass: float  # kg per post
    pin_length: float  # m
    post_margin: float  # m
    closure_force_stiffness: float  # N/m
    closure_torque_stiffness: float  # N m/rad
    mobility_rank_tolerance: float
    mobility_fraction: float  # deployment fraction the mobility is evaluated at by default
    modes: int  # elastic modes a modal run reports by default
    limits: DesignLimits

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Defaults:
        c, lim = d["closure_joint_stiffness"], d["design_limits"]
        return cls(
            aperture=float(d["aperture_m"]), units=int(d["units"]), topology=str(d["unit"]), variant=str(d["variant"]),
            material=str(d["material"]), section=str(d["section"]), collars=str(d["collars"]),
            deployed_angle=math.radians(float(d["deployed_angle_deg"])), stowed_angle=math.radians(float(d["stowed_angle_deg"])),
            hinge_mass=float(d["hinge_mass_kg"]), collar_mass=float(d["collar_mass_kg"]), pin_length=float(d["pin_length_m"]),
            post_margin=float(d["post_length_margin_m"]), closure_force_stiffness=float(c["force_N_per_m"]),
            closure_torque_stiffness=float(c["torque_Nm_per_rad"]), mobility_rank_tolerance=float(d["mobility_rank_tolerance"]),
            mobility_fraction=float(d["mobility_fraction"]), modes=int(d["modes"]),
            limits=DesignLimits(max_slenderness=float(lim["max_slenderness"]),
                                min_length_to_diameter=float(lim["min_link_length_to_tube_diameter"]),
                                max_height_to_aperture=float(lim["max_height_to_aperture"])),
        )


# ---- the catalog --------------------------------------------------------------------------
def _known(names: Iterable[str]) -> str:
    return ", ".join(names)


@dataclass(frozen=True)
class Catalog:
    """Every data file of one data folder, read once."""

    defaults: Defaults
    materials: Mapping[str, Material]
    sections: Mapping[str, TubeSection]
    topologies: Mapping[str, Topology]
    paper: Mapping[str, Any]
    spatial: Mapping[str, Mapping[str, Any]] = field(default_factory=FrozenDict)  # data/units/spatial/NAME.json, not planar units

    def material(self, name: str) -> Material:
        """A database row by name, case-insensitive; an unknown name lists the close matches."""
        import difflib

        by_lower = {k.lower(): v for k, v in self.materials.items()}
        low = name.lower()
        if low in by_lower:
            return by_lower[low]
        close = [v.name for k, v in by_lower.items() if low and low in k]  # 'm55j' -> every M55J row
        close += [by_lower[k].name for k in difflib.get_close_matches(low, list(by_lower), n=4, cutoff=0.5) if by_lower[k].name not in close]
        hint = f"did you mean: {', '.join(close)}?" if close else f"known: {_known(self.materials)}"
        raise InputError("material", f"unknown material '{name}' ({hint})")

    def section(self, name: str) -> TubeSection:
        if name not in self.sections:
            raise InputError("section", f"unknown section '{name}' (known: {_known(self.sections)})")
        return self.sections[name]

    def topology(self, name: str) -> Topology:
        if name not in self.topologies:
            raise InputError("unit", f"unknown unit topology '{name}' (known: {_known(sorted(self.topologies))})")
        return self.topologies[name]

    @cached_property
    def families(self) -> Mapping[str, Family]:
        """Every unit topology with a "family" block, by name, sorted (the canonical order of tables and figures)."""
        return FrozenDict({k: Family.from_topology(self.topologies[k]) for k in sorted(self.topologies) if "family" in self.topologies[k]})

    def family(self, name: str) -> Family:
        fams = self.families
        if name not in fams:
            raise InputError("family", f"unknown family '{name}' (known: {_known(fams)})")
        return fams[name]


def data_root() -> Traversable:
    """The package's data folder (inside a wheel or a source checkout alike)."""
    return resources.files("tsdtm_drake") / "data"


def _folder(data_dir: Path | None) -> Traversable:
    return data_root() if data_dir is None else Path(data_dir)


def _json(path: Traversable) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def read_user_json(path: Path, param: str) -> Any:
    """A JSON file the user named with `param`: its value, or bad input naming `param` (unreadable, not JSON)."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise InputError(param, f"cannot read '{path}': {e.strerror or e}") from None
    except json.JSONDecodeError as e:
        raise InputError(param, f"'{path}' is not JSON: {e}") from None


def _read_catalog(root: Traversable) -> Catalog:
    with (root / "materials.csv").open("r", encoding="utf-8") as f:
        mats = FrozenDict({row["name"]: _material_from_row(row) for row in csv.DictReader(f)})
    secs = FrozenDict({name: TubeSection(name=name, outer_diameter=float(s["outer_diameter_m"]), wall=float(s["wall_thickness_m"]))
                       for name, s in _json(root / "sections.json").items()})
    units = root / "units"
    topos = FrozenDict({p.name.removesuffix(".json"): Topology.from_json(p.name.removesuffix(".json"), _json(p))
                        for p in units.iterdir() if p.name.endswith(".json")})
    spatial = units / "spatial"
    spat = FrozenDict({p.name.removesuffix(".json"): freeze(_json(p)) for p in spatial.iterdir() if p.name.endswith(".json")}
                      if spatial.is_dir() else {})
    return Catalog(defaults=Defaults.from_json(_json(root / "defaults.json")), materials=mats, sections=secs, topologies=topos,
                   paper=freeze(_json(root / "reference" / "paper_values.json")), spatial=spat)


@cache
def _catalog(data_dir: Path | None) -> Catalog:
    return _read_catalog(_folder(data_dir))


def load_catalog(data_dir: str | Path | None = None) -> Catalog:
    """The data of a folder (default: the package's), read once per process; immutable, so shared safely."""
    return _catalog(None if data_dir is None else Path(data_dir).resolve())


# ---- thin readers kept for callers ---------------------------------------------------------
def load_topology(name: str, data_dir: Path | None = None) -> Topology:
    return load_catalog(data_dir).topology(name)


def families(data_dir: Path | None = None) -> Mapping[str, Family]:
    """The ring families of a data folder (default: the package's), sorted by name."""
    return load_catalog(data_dir).families


def family_names(data_dir: Path | None = None) -> tuple[str, ...]:
    return tuple(families(data_dir))


def materials(data_dir: Path | None = None) -> Mapping[str, Material]:
    return load_catalog(data_dir).materials


def material(name: str, data_dir: Path | None = None) -> Material:
    return load_catalog(data_dir).material(name)


def section(name: str, data_dir: Path | None = None) -> TubeSection:
    return load_catalog(data_dir).section(name)


def paper_values(data_dir: Path | None = None) -> Mapping[str, Any]:
    """The paper's printed numbers, kept as data so outputs can show them beside ours (immutable)."""
    return load_catalog(data_dir).paper


def load_deployment(data_dir: Path | None = None) -> dict:
    """Deployment hardware and simulation defaults (cable, winch, springs, latch): a fresh copy per call."""
    return _json(_folder(data_dir) / "deployment.json")


def load_structure(data_dir: Path | None = None) -> dict:
    """Structural-model defaults (segments per tube, joint stiffnesses): a fresh copy per call."""
    return _json(_folder(data_dir) / "structure.json")


@cache
def palette(data_dir: Path | None = None) -> dict[str, tuple[float, float, float]]:
    """RGB (0..1) per link group, plus posts and collars: the one palette of figures, mode sheets, SDF and recordings."""
    d = _json(_folder(data_dir) / "palette.json")
    return {g: tuple(float(c) for c in rgb) for g, rgb in d["groups"].items()} | {"_fallback": tuple(d["fallback"])}


class SdfColours(Mapping[str, str]):
    """palette() as SDF <diffuse> strings ('r g b 1'), read on first use (no file is read at import)."""

    def _table(self) -> dict[str, str]:
        return {g: " ".join(f"{c:.2f}" for c in rgb) + " 1" for g, rgb in palette().items() if not g.startswith("_")}

    def __getitem__(self, group: str) -> str:
        return self._table()[group]

    def __iter__(self) -> Iterator[str]:
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())


def load_design(data_dir: Path | None = None) -> dict:
    """Design-optimisation requirements, bounds and solver settings (tsdtm_drake/data/design.json): a fresh copy per call."""
    return _json(_folder(data_dir) / "design.json")


def load_uncertainty(data_dir: Path | None = None) -> dict:
    """Uncertain structural inputs and their distributions (tsdtm_drake/data/uncertainty.json): a fresh copy per call."""
    return _json(_folder(data_dir) / "uncertainty.json")


def load_trajopt(data_dir: Path | None = None) -> dict:
    """Minimum-time deployment limits and solver defaults (tsdtm_drake/data/trajopt.json): a fresh copy per call."""
    return _json(_folder(data_dir) / "trajopt.json")


def load_reliability(data_dir: Path | None = None) -> dict:
    """Deployment-reliability inputs, faults, cases and outcome detection (tsdtm_drake/data/reliability.json): a fresh copy per call."""
    return _json(_folder(data_dir) / "reliability.json")


def load_thermal(data_dir: Path | None = None) -> dict:
    """The thermal load cases (tsdtm_drake/data/thermal.json): a fresh copy per call."""
    return _json(_folder(data_dir) / "thermal.json")
