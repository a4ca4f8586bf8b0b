"""The 3D mechanism: N unit linkages on a regular polygon with posts and collars.

Bodies carry mass properties from material and section; pins name the bodies
they join and the hinge axis. Poses for any deployment fraction come from the
planar closure solve placed on the polygon; `anchor="base"` keeps the base post
(welded to the spacecraft) where it is in the deployed reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import NamedTuple

import numpy as np

from tsdtm_drake.config import Catalog, DesignLimits, FrozenDict, Material, Topology, TubeSection, bounded, load_catalog, validate
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.linkage import UnitConfig, UnitLinkage, UnitRates, UnitSpec

# The closure solve's tolerance is absolute (linkage.CLOSURE_TOL = 1e-11 m): beyond 1 km it nears double
# round-off of the coordinates, below 1 mm nothing a tube can be made of fits. Buildability is checked on
# the Mechanism (links against the tube).
APERTURE_RANGE_M = (1e-3, 1e3)


@dataclass(frozen=True)
class RingSpec:
    """One design, as an immutable value: every field SI (angles in radians) and resolved.

    Fields left None take the package data's defaults (tsdtm_drake/data/defaults.json) and names are
    looked up there; `RingSpec.from_catalog(catalog, ...)` resolves against another data folder and
    `RingSpec.from_degrees(...)` takes the angles in degrees. Every bound is declared on its field and
    checked once, here (the unit's own parameters on `unit_spec`, built here)."""

    aperture: float = bounded(parameter="aperture", lo=APERTURE_RANGE_M[0], hi=APERTURE_RANGE_M[1], lo_open=False, hi_open=False,
                              unit="m")  # deployed ring diameter, m
    units: int = bounded(parameter="units", lo=3, lo_open=False, integer=True, also=(1,))  # 1 = a single unit
    variant: str | None = None
    material: Material | str | None = None
    section: TubeSection | str | None = None
    deployed_angle: float | None = None  # rad, L1 to the horizontal links when deployed
    stowed_angle: float | None = None  # rad, same angle on the folded branch when stowed
    topology: Topology | str | None = None
    hinge_mass: float = bounded(parameter="hinge-mass", lo=0.0, lo_open=False, unit="kg")  # per hinge node
    collar_mass: float = bounded(parameter="collar-mass", lo=0.0, lo_open=False, unit="kg")
    post_offset_ratio: float | None = None  # lug offset / chord; None = the topology file's value
    collars: str = bounded(parameter="collars", choices=("shared", "per-unit"))  # shared: one collar per post carries both units
    pin_length: float = bounded(parameter="pin-length", lo=0.0, unit="m")  # a closing hinge's two ball constraints this far apart
    post_margin: float = bounded(parameter="post-margin", lo=0.0, unit="m")  # post length beyond the collar stroke, each end
    ring_units: int | None = None  # units of the ring a single unit is cut from (= units for a ring)
    # pin-position errors of the unit, (link, node, dx, dy) m in the link's frame (linkage.UnitSpec.pin_errors): every unit
    # of the ring is built with them; () is the nominal geometry
    pin_errors: tuple[tuple[str, str, float, float], ...] = ()
    unit_spec: UnitSpec = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        cat = None  # the package data, read (once per process) only if something is left to it
        for f in fields(self):
            if f.name in ("post_offset_ratio", "unit_spec", "ring_units") or getattr(self, f.name) is not None:
                continue
            cat = cat or load_catalog()
            object.__setattr__(self, f.name, getattr(cat.defaults, f.name))
        for name in ("topology", "material", "section"):
            if isinstance(getattr(self, name), str):
                cat = cat or load_catalog()
                object.__setattr__(self, name, getattr(cat, name)(getattr(self, name)))
        validate(self)
        if self.units >= 3:
            object.__setattr__(self, "ring_units", self.units)
        elif self.ring_units is None:
            object.__setattr__(self, "ring_units", (cat or load_catalog()).defaults.units)
        elif isinstance(self.ring_units, bool) or not isinstance(self.ring_units, int) or self.ring_units < 3:
            raise InputError("ring-units", f"must be an integer >= 3, got {self.ring_units}")
        object.__setattr__(self, "unit_spec", UnitSpec(chord=self.chord, deployed_angle=self.deployed_angle, stowed_angle=self.stowed_angle,
                                                       topology=self.topology, variant=self.variant, post_offset_ratio=self.post_offset_ratio,
                                                       pin_errors=tuple(self.pin_errors)))

    @classmethod
    def from_catalog(cls, catalog: Catalog, **kw) -> RingSpec:
        """A spec whose defaults and names come from `catalog` (another data folder) instead of the package's."""
        for f in fields(cls):
            if f.init and hasattr(catalog.defaults, f.name) and kw.get(f.name) is None:
                kw[f.name] = getattr(catalog.defaults, f.name)
        if kw["units"] == 1 and kw.get("ring_units") is None:
            kw["ring_units"] = catalog.defaults.units
        for name in ("topology", "material", "section"):
            if isinstance(kw[name], str):
                kw[name] = getattr(catalog, name)(kw[name])
        return cls(**kw)

    @classmethod
    def from_degrees(cls, deployed_angle_deg: float | None = None, stowed_angle_deg: float | None = None, **kw) -> RingSpec:
        """The user-facing edge: angles in degrees."""
        return cls(deployed_angle=None if deployed_angle_deg is None else math.radians(deployed_angle_deg),
                   stowed_angle=None if stowed_angle_deg is None else math.radians(stowed_angle_deg), **kw)

    @property
    def deployed_angle_deg(self) -> float:
        return math.degrees(self.deployed_angle)

    @property
    def stowed_angle_deg(self) -> float:
        return math.degrees(self.stowed_angle)

    @property
    def chord(self) -> float:
        return self.aperture * math.sin(math.pi / self.ring_units)


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors, np.cross's arithmetic without its per-call overhead (every link body of every pose)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class BodyKey(NamedTuple):
    """Typed identity of a mechanism body: kind (link | post | collar), its unit or post index, and the link
    name (links) or collar side (per-unit collars: 'a' right, 'b' left; None for a shared collar)."""

    kind: str
    index: int
    part: str | None = None

    @property
    def name(self) -> str:
        """The body's name in SDF and plant (u03_L4, post07, collar07, collar07a)."""
        if self.kind == "link":
            return f"u{self.index:02d}_{self.part}"
        return f"{self.kind}{self.index:02d}{self.part or ''}"

    def turned(self, r: int, n: int) -> BodyKey:
        """The corresponding body of the sector r steps further round an n-unit ring."""
        return self._replace(index=(self.index + r) % n)


@dataclass(frozen=True)
class Body:
    name: str
    key: BodyKey
    length: float
    mass: float
    com: np.ndarray  # in body frame
    inertia: np.ndarray  # 3x3 about COM, body axes
    radius: float

    @property
    def kind(self) -> str:
        return self.key.kind

    @property
    def unit(self) -> int | None:
        """The unit a link belongs to (None for posts and collars)."""
        return self.key.index if self.key.kind == "link" else None

    @property
    def link(self) -> str | None:
        return self.key.part if self.key.kind == "link" else None


@dataclass(frozen=True)
class Pin:
    name: str
    kind: str  # revolute | prismatic
    bodies: tuple[str, ...]
    unit: int | None
    node: str | None
    axis: np.ndarray  # world in the deployed reference; constant for every configuration, but a slide between links turns with them


@dataclass(frozen=True)
class Pose:
    R: np.ndarray
    p: np.ndarray
    psi: float = 0.0  # in-plane rotation about the unit normal since the reference


def tube_inertia(m: float, length: float, ro: float, ri: float, axis: int = 0) -> np.ndarray:
    """Rotational inertia about the centre of mass of a uniform tube along body axis `axis` (0 = x)."""
    d = np.full(3, m * (3 * (ro**2 + ri**2) + length**2) / 12.0)
    d[axis] = 0.5 * m * (ro**2 + ri**2)
    return np.diag(d)


def composite_inertia(pts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia about it of (mass, com, inertia about own com) parts (parallel axis)."""
    m = sum(p[0] for p in pts)
    c = sum(p[0] * p[1] for p in pts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, ii in pts:
        d = ci - c
        inertia += ii + mi * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def frame_from_axis(axis: np.ndarray, index: int) -> np.ndarray:
    """A rotation matrix whose column `index` is the unit vector along `axis` (numpy; also the frame the SDF and the
    mobility Jacobian use, since its one threshold, |u_z| = 0.9, never sits on the ring's structured axes).

    The next column is perpendicular to the world z axis (to world x for a near-vertical axis), so frames
    built on a ring turn with it: sector i's frames are sector 0's turned about z, which the structural
    model's cyclic-symmetry assembly relies on (Drake's choice, by the smallest component, is not)."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(t, u)
    v /= np.linalg.norm(v)
    out = np.empty((3, 3))
    out[:, index], out[:, (index + 1) % 3], out[:, (index + 2) % 3] = u, v, np.cross(u, v)
    return out


def check_buildable(unit: UnitLinkage, sec: TubeSection) -> None:
    """Refuse a design whose shortest link is no longer than the tube is wide (no room for a hinge at each end)."""
    name, length = min(((k, unit.link_lengths[k]) for k in unit.active_links), key=lambda kv: kv[1])
    if not length > sec.outer_diameter:
        raise InputError("aperture", f"cannot be built: link {name} would be {1e3 * length:.3g} mm long, not longer than the "
                         f"{1e3 * sec.outer_diameter:.3g} mm tube ({sec.name}); raise --aperture, lower --units or pick a thinner --section")


def design_warnings(spec: RingSpec, limits: DesignLimits) -> list[str]:
    """One line per physically doubtful property of a design (refuses one that cannot be built).

    Measured on the deployed lattice, so no closure solve is needed."""
    unit = UnitLinkage(spec.unit_spec)
    sec = spec.section
    check_buildable(unit, sec)
    out = []
    lengths = {k: unit.link_lengths[k] for k in unit.active_links}
    longest, shortest = max(lengths, key=lengths.get), min(lengths, key=lengths.get)
    slender = lengths[longest] / sec.radius_of_gyration
    if slender > limits.max_slenderness:
        out.append(f"link slenderness L/r of {longest} is {slender:.0f}, above the limit {limits.max_slenderness:g} "
                   f"({lengths[longest]:.4g} m on the {1e3 * sec.outer_diameter:g} mm tube)")
    ld = lengths[shortest] / sec.outer_diameter
    if ld < limits.min_length_to_diameter:
        out.append(f"link {shortest} is {ld:.3g} tube diameters long, below the limit {limits.min_length_to_diameter:g} "
                   f"({1e3 * lengths[shortest]:.3g} mm on the {1e3 * sec.outer_diameter:g} mm tube)")
    ys = [p[1] for p in unit.deployed_nodes.values()]
    height = max(ys) - min(ys)
    if height / spec.aperture > limits.max_height_to_aperture:
        out.append(f"deployed height / aperture is {height / spec.aperture:.3g}, above the limit {limits.max_height_to_aperture:g} "
                   f"({height:.4g} m tall for a {spec.aperture:g} m aperture)")
    return out


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass
class Mechanism:
    """The ring's bodies and pins for one design; every data value comes in through `spec`."""

    spec: RingSpec
    unit: UnitLinkage = field(init=False)
    mat: Material = field(init=False)
    sec: TubeSection = field(init=False)

    def __post_init__(self) -> None:
        spec = self.spec
        self.mat, self.sec = spec.material, spec.section
        self.hinge_mass, self.collar_mass = float(spec.hinge_mass), float(spec.collar_mass)
        self.pin_length, self.post_margin = float(spec.pin_length), float(spec.post_margin)
        self.unit = UnitLinkage(spec.unit_spec)
        # posts.sliding_collars false: the outer bottom hinges are pinned to the posts themselves (no collar bodies)
        self.sliding_collars = bool(self.unit.topo.posts.get("sliding_collars", True))
        check_buildable(self.unit, self.sec)
        self.ref = self.unit.config(1.0)

    # ---- layout ----------------------------------------------------------
    @property
    def n_units(self) -> int:
        return self.spec.units

    @property
    def n_posts(self) -> int:
        return self.n_units if self.n_units >= 3 else 2

    def unit_frame(self, i: int, chord: float) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (columns e1 chord, e2, e3 up) and origin of unit i at a given chord."""
        if self.n_units == 1:
            return np.eye(3), np.zeros(3)
        n = self.n_units
        alpha = 2 * math.pi * i / n + math.pi / n
        rm = 0.5 * chord / math.tan(math.pi / n)
        e1 = np.array([-math.sin(alpha), math.cos(alpha), 0.0])
        e3 = np.array([0.0, 0.0, 1.0])
        e2 = np.cross(e3, e1)
        return np.column_stack([e1, e2, e3]), np.array([rm * math.cos(alpha), rm * math.sin(alpha), 0.0])

    def unit_normal(self, i: int) -> np.ndarray:
        """Hinge axis of unit i: in-plane counter-clockwise rotation is positive about it."""
        R, _ = self.unit_frame(i, self.spec.chord)
        return np.cross(R[:, 0], R[:, 2])

    @property
    def ring_units(self) -> int:
        return self.spec.ring_units

    def collar_key(self, i: int, side: str) -> BodyKey:
        """The collar that unit i's outer bottom hinge on that side rides."""
        j = self.post_of(i, side)
        if self.spec.collars == "shared" or self.n_units == 1:
            return BodyKey("collar", j)
        return BodyKey("collar", j, "a" if side == "right" else "b")

    def collar_of(self, i: int, side: str) -> str:
        return self.collar_key(i, side).name

    def collars_on(self, j: int) -> list[str]:
        if not self.sliding_collars:
            return []
        if self.spec.collars == "shared" or self.n_units == 1:
            return [BodyKey("collar", j).name]
        return [BodyKey("collar", j, "a").name, BodyKey("collar", j, "b").name]

    def post_of(self, i: int, side: str) -> int:
        if self.n_units == 1:
            return 0 if side == "left" else 1
        return (i if side == "left" else i + 1) % self.n_units

    @staticmethod
    def post_body(j: int) -> str:
        return BodyKey("post", j).name

    @cached_property
    def post_drop(self) -> float:
        """Largest pin-to-collar distance over the stroke (sets post length)."""
        posts = self.unit.topo.posts["left"]
        s0 = self.unit.config(0.0)
        return float(max(abs(c.nodes[posts["pin"]][1] - c.nodes[posts["collar"]][1]) for c in (s0, self.ref)))

    # ---- bodies and pins ----------------------------------------------------
    @cached_property
    def bodies(self) -> dict[str, Body]:
        out: dict[str, Body] = {}
        ro, ri = self.sec.outer_diameter / 2, self.sec.inner_diameter / 2
        lam = self.mat.require("density").density * self.sec.area
        share = {n: len(ls) for n, ls in self.unit.node_links.items()}
        for i in range(self.n_units):
            for k in self.unit.active_links:
                length = self.unit.link_lengths[k]
                m_t = lam * length
                pts = [(m_t, np.array([length / 2, 0, 0]), tube_inertia(m_t, length, ro, ri))]
                for n in self.unit.active_links[k]["nodes"]:
                    pts.append((self.hinge_mass / share[n], np.r_[self.unit.local_nodes[k][n], 0.0], np.zeros((3, 3))))
                m, c, inertia = composite_inertia(pts)
                key = BodyKey("link", i, k)
                out[key.name] = Body(key.name, key, length, m, c, inertia, ro)
        plen = self.post_drop + 2 * self.post_margin
        for j in range(self.n_posts):
            m_p = lam * plen
            key = BodyKey("post", j)
            out[key.name] = Body(key.name, key, plen, m_p, np.array([0, 0, self.post_margin - plen / 2]),
                                 tube_inertia(m_p, plen, ro, ri, axis=2), ro)
            rc, hc = 1.5 * ro, 0.06
            names = self.collars_on(j)
            mc = self.collar_mass / max(len(names), 1)
            Ic = np.diag([mc * (3 * rc**2 + hc**2) / 12] * 2 + [0.5 * mc * rc**2])
            for c in names:
                out[c] = Body(c, self.key_of(c), hc, mc, np.zeros(3), Ic, rc)
        return out

    @cached_property
    def keys(self) -> dict[str, BodyKey]:
        """Body name -> typed key, built once (for names met in a parsed plant)."""
        out = {}
        for i in range(self.n_units):
            for k in self.unit.active_links:
                key = BodyKey("link", i, k)
                out[key.name] = key
        for j in range(self.n_posts):
            out[BodyKey("post", j).name] = BodyKey("post", j)
            for side in ((None,) if self.spec.collars == "shared" or self.n_units == 1 else ("a", "b")) if self.sliding_collars else ():
                out[BodyKey("collar", j, side).name] = BodyKey("collar", j, side)
        return out

    def key_of(self, name: str) -> BodyKey:
        return self.keys[name]

    def node_point(self, i: int, node: str) -> tuple[str, np.ndarray]:
        """A body carrying unit i's node (the first link listing it) and the node in that body's frame."""
        link = self.unit.node_links[node][0]
        return self.link_body(i, link), np.r_[self.unit.local_nodes[link][node], 0.0]

    @staticmethod
    def link_body(i: int, k: str) -> str:
        return BodyKey("link", i, k).name

    @cached_property
    def pins(self) -> list[Pin]:
        out = []
        posts = self.unit.topo.posts
        for i in range(self.n_units):
            axis = self.unit_normal(i)
            for n, ls in self.unit.node_links.items():
                bodies = [self.link_body(i, k) for k in ls]
                for side in ("left", "right"):
                    j = self.post_of(i, side)
                    if n == posts[side]["pin"]:
                        bodies.append(self.post_body(j))
                    elif n == posts[side]["collar"]:
                        bodies.append(self.collar_of(i, side) if self.sliding_collars else self.post_body(j))
                if len(bodies) > 1 and self.unit.topo["nodes"][n].get("slide"):  # a telescoping strut's two halves
                    out.append(Pin(f"u{i:02d}_{n}", "prismatic", tuple(bodies), i, n, self._centred_reference[bodies[0]].R[:, 0].copy()))
                elif len(bodies) > 1:
                    out.append(Pin(f"u{i:02d}_{n}", "revolute", tuple(bodies), i, n, axis))
        for j in range(self.n_posts):
            for c in self.collars_on(j):
                out.append(Pin(f"slide_{c}", "prismatic", (self.post_body(j), c), None, None, np.array([0.0, 0, 1])))
        return out

    @property
    def base_body(self) -> str:
        return self.post_body(0)

    @property
    def total_mass(self) -> float:
        return sum(b.mass for b in self.bodies.values())

    # ---- configurations -------------------------------------------------------
    def chord_of(self, cfg: UnitConfig) -> float:
        posts = self.unit.topo.posts
        return cfg.nodes[posts["right"]["pin"]][0] - cfg.nodes[posts["left"]["pin"]][0] + 2 * self.unit.post_offset

    def poses(self, s: float | UnitConfig, anchor: str = "base") -> dict[str, Pose]:
        """World poses of every body at deployment fraction s (or a solved config).

        The deployed reference (s = 1) is solved once and shared: its poses are read-only."""
        if anchor not in ("base", "centred"):
            raise InputError("anchor", f"must be 'base' or 'centred', got '{anchor}'")
        if not isinstance(s, UnitConfig) and float(s) == 1.0:
            return self._reference(anchor)
        cfg = s if isinstance(s, UnitConfig) else self.unit.config(float(s))
        return self._anchored(self._poses(cfg), anchor)

    def _anchored(self, out: dict[str, Pose], anchor: str) -> dict[str, Pose]:
        if anchor == "centred":
            return out
        shift = self._centred_reference[self.base_body].p - out[self.base_body].p
        return {k: Pose(v.R, v.p + shift, v.psi) for k, v in out.items()}

    @cached_property
    def _centred_reference(self) -> dict[str, Pose]:
        return self._poses(self.ref)

    def _reference(self, anchor: str) -> dict[str, Pose]:
        return self._references[anchor]

    @cached_property
    def _references(self) -> dict[str, dict[str, Pose]]:
        out = {}
        for anchor in ("base", "centred"):
            src = self._anchored(self._centred_reference, anchor)
            out[anchor] = FrozenDict({k: Pose(_frozen(v.R.copy()), _frozen(v.p.copy()), v.psi) for k, v in src.items()})
        return out

    def _poses(self, cfg: UnitConfig) -> dict[str, Pose]:
        out: dict[str, Pose] = {}
        chord = self.chord_of(cfg)
        posts = self.unit.topo.posts
        e = self.unit.post_offset
        for i in range(self.n_units):
            R, o = self.unit_frame(i, chord)
            nrm = np.cross(R[:, 0], R[:, 2])
            for k in self.unit.active_links:
                x, y, psi = cfg.poses[k]
                d = math.cos(psi) * R[:, 0] + math.sin(psi) * R[:, 2]
                Rb = np.column_stack([d, _cross3(nrm, d), nrm])
                dpsi = psi - self.ref.poses[k][2]
                out[self.link_body(i, k)] = Pose(Rb, o + x * R[:, 0] + y * R[:, 2], dpsi)
            for side, sgn in (("left", -1.0), ("right", 1.0)):
                j = self.post_of(i, side)
                pin = cfg.nodes[posts[side]["pin"]]
                col = cfg.nodes[posts[side]["collar"]]
                axis_xy = o + (pin[0] + sgn * e) * R[:, 0]
                out[self.post_body(j)] = Pose(np.eye(3), axis_xy + pin[1] * R[:, 2])
                if self.sliding_collars:
                    out[self.collar_of(i, side)] = Pose(np.eye(3), axis_xy + col[1] * R[:, 2])
        return out

    def body_velocities(self, cfg: UnitConfig, rates: UnitRates | None = None, anchor: str = "base") -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World (angular, linear) velocity of every body frame per unit scissor-angle rate: exact d/dtheta of poses().

        The same placement as _poses differentiated: a link's in-plane (x, y, psi) rates on its unit's plane, whose
        origin moves radially as the chord grows; posts and collars ride the lug axis. anchor="base" subtracts the
        base post's velocity (it is held by the spacecraft), as poses() subtracts its displacement."""
        rates = self.unit.tangent(cfg) if rates is None else rates
        posts = self.unit.topo["posts"]
        chord = self.chord_of(cfg)
        dchord = rates.nodes[posts["right"]["pin"]][0] - rates.nodes[posts["left"]["pin"]][0]
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for i in range(self.n_units):
            R, o = self.unit_frame(i, chord)
            do = o / chord * dchord if self.n_units > 1 else np.zeros(3)  # origin radius is proportional to the chord
            nrm = np.cross(R[:, 0], R[:, 2])
            for k in self.unit.active_links:
                dx, dy, dpsi = rates.poses[k]
                out[self.link_body(i, k)] = (dpsi * nrm, do + dx * R[:, 0] + dy * R[:, 2])
            for side in ("left", "right"):
                j = self.post_of(i, side)
                dpin, dcol = rates.nodes[posts[side]["pin"]], rates.nodes[posts[side]["collar"]]
                out[self.post_body(j)] = (np.zeros(3), do + dpin[0] * R[:, 0] + dpin[1] * R[:, 2])
                if self.sliding_collars:
                    out[self.collar_of(i, side)] = (np.zeros(3), do + dpin[0] * R[:, 0] + dcol[1] * R[:, 2])  # on the lug axis
        if anchor == "base":
            shift = out[self.base_body][1]
            out = {name: (w, v - shift) for name, (w, v) in out.items()}
        elif anchor != "centred":
            raise InputError("anchor", f"must be 'base' or 'centred', got '{anchor}'")
        return out

    def pin_point(self, pin: Pin, poses: dict[str, Pose]) -> np.ndarray:
        """World position of a revolute pin's node (taken on its first body)."""
        b = pin.bodies[0]
        return poses[b].p + poses[b].R @ self.local_point(pin, b)

    @cached_property
    def _local_points(self) -> dict[tuple[str, str], np.ndarray]:
        """Pin point in each body's frame, fixed by the deployed reference: the first body's point, where the others'
        frames are at the reference. With pin errors (spec.pin_errors) the reference is the least-squares closure, so the
        plant's pin frames close it exactly and carry the least-squares residual elsewhere on the stroke (a few um for a
        clearance fit, linkage.UnitLinkage.solve) as a small violation the constraints pull closed."""
        ref = self._centred_reference
        out = {}
        for pin in self.pins:
            if pin.kind != "revolute":
                continue
            k = pin.bodies[0]
            link = self.bodies[k].link  # a revolute pin's first body is always a link
            p_w = ref[k].p + ref[k].R @ np.r_[self.unit.local_nodes[link][pin.node], 0.0]
            for b in pin.bodies:
                out[(pin.name, b)] = ref[b].R.T @ (p_w - ref[b].p)
        return out

    def local_point(self, pin: Pin, body: str) -> np.ndarray:
        return self._local_points[(pin.name, body)]
