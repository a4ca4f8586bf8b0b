"""Double-ring pantograph truss (Cambridge Deployable Mesh Reflector type) in closed form.

Data: tsdtm_drake/data/units/spatial/double_ring.json. N bays round the axis, corner j at azimuth a_j = 2 pi j / N,
s = sin(pi / N). Every bar makes the angle theta with the ring's plane. A ring of bar length L has its hubs at radius
R = L cos(theta) / (2 s) and heights +-L sin(theta) / 2: a bay's two bars are the diagonals of the rectangle of its
four hubs (chord 2 R s = L cos(theta), height L sin(theta)), crossing at their mid-points.

The radial pair at corner j joins the inner ring's bottom (top) hub to the outer ring's top (bottom) hub: its bars
span R_o - R_i radially and (L_o + L_i) sin(theta) / 2 vertically, so their length is constant over the stroke iff
(L_o - L_i) / (2 s) = (L_o + L_i) / 2, i.e. L_i = L_o (1 - s) / (1 + s); they are then L_o / (1 + s) long, at the
angle theta too, and cross at (1 - s) / 2 of their length from the inner end (where h_i / (h_i + h_o) puts it).

The outer ring's deployed hub circle is the aperture: L_o = aperture s / cos(theta_deployed).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from tsdtm_drake.config import Material, TubeSection, data_root, load_catalog
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.envelope import tubes_envelope

DATA = ("units", "spatial", "double_ring.json")


def load_data() -> dict:
    """The double ring's unit file (a fresh copy)."""
    path = data_root()
    for part in DATA:
        path = path / part
    return json.loads(path.read_text(encoding="utf-8"))


@dataclass(frozen=True)
class Bar:
    name: str  # e.g. "OA03": bar OA of bay 3, "RA03": radial bar RA at corner 3
    hubs: tuple[str, str]  # hub names at its two ends
    plane: str  # bay | radial
    index: int  # the bay or corner number
    pivot: str  # pivot name (shared with its scissor partner)
    group: str


@dataclass(frozen=True)
class MobilityResult:
    numerical: int  # nullity of the joints' velocity constraints less the 6 rigid-body motions
    bodies: int  # bars and hubs, free-floating
    joints: int  # revolute joints (bar ends on hubs, scissor pivots)
    grubler: int  # spatial Kutzbach-Gruebler: 6 (n - 1) - 5 j, n counting ground as one of the bodies
    tolerance: float
    singular_values_near_gap: list[float]  # the smallest singular values, relative to the largest
    tangent_residual: float  # |J V| / |V| of the closed form's exact d/dtheta

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DoubleRingStorage:
    deployed_height_m: float
    stowed_height_m: float
    deployed_diameter_m: float
    stowed_diameter_m: float
    deployed_volume_m3: float
    stowed_volume_m3: float
    storage_ratio_diameter: float
    storage_ratio_height: float
    storage_ratio_volume: float

    def as_dict(self) -> dict:
        return asdict(self)


def _normal_of_bay(j: float, n: int) -> np.ndarray:
    b = 2 * math.pi * (j + 0.5) / n
    return np.array([math.cos(b), math.sin(b), 0.0])


def _tangent_at(j: int, n: int) -> np.ndarray:
    a = 2 * math.pi * j / n
    return np.array([-math.sin(a), math.cos(a), 0.0])


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _perp(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors normal to the (horizontal) unit axis n and to each other."""
    e1 = np.array([0.0, 0.0, 1.0])
    e2 = np.cross(n, e1)
    return e1, e2 / np.linalg.norm(e2)


@dataclass
class DoubleRing:
    """The module (units = 1) or the ring (units = ring_units) at one aperture; SI, angles in radians.

    None takes the package's data: aperture, ring units, material, section and hinge mass from defaults.json,
    the angles from the unit file."""

    aperture: float | None = None
    ring_units: int | None = None
    units: int | None = None  # 1 = the smallest closed module; None = the ring
    deployed_angle: float | None = None
    stowed_angle: float | None = None
    material: Material | str | None = None
    section: TubeSection | str | None = None
    hinge_mass: float | None = None
    variant: str = "with-links"
    data: dict = field(default_factory=load_data, repr=False)

    def __post_init__(self) -> None:
        cat = load_catalog()
        d = cat.defaults
        self.aperture = float(d.aperture if self.aperture is None else self.aperture)
        self.ring_units = int(d.units if self.ring_units is None else self.ring_units)
        self.units = self.ring_units if self.units is None else int(self.units)
        self.deployed_angle = math.radians(self.data["deployed_angle_deg"]) if self.deployed_angle is None else float(self.deployed_angle)
        self.stowed_angle = math.radians(self.data["stowed_angle_deg"]) if self.stowed_angle is None else float(self.stowed_angle)
        if not isinstance(self.material, Material):
            self.material = cat.material(d.material if self.material is None else self.material)
        if not isinstance(self.section, TubeSection):
            self.section = cat.section(d.section if self.section is None else self.section)
        self.hinge_mass = float(d.hinge_mass if self.hinge_mass is None else self.hinge_mass)
        if self.variant not in self.data["variants"]:
            raise InputError("variant", f"unknown variant '{self.variant}' (known: {', '.join(self.data['variants'])})")
        if not self.aperture > 0:
            raise InputError("aperture", f"must be > 0, got {self.aperture}")
        if self.ring_units < 3:
            raise InputError("units", f"a ring needs at least 3 bays, got {self.ring_units}")
        if self.units not in (1, self.ring_units):
            raise InputError("units", f"must be 1 (the module) or the ring's {self.ring_units}, got {self.units}")
        if not 0 < self.deployed_angle < self.stowed_angle < math.pi / 2:
            raise InputError("stowed-angle", "need 0 < deployed angle < stowed angle < 90 deg (bars to the ring's plane)")

    # ---- dimensions ---------------------------------------------------------
    @property
    def s(self) -> float:
        return math.sin(math.pi / self.ring_units)

    @cached_property
    def lengths(self) -> dict[str, float]:
        """Bar length per ring ('outer', 'inner') and of the radial bars ('radial')."""
        lo = self.aperture * self.s / math.cos(self.deployed_angle)
        return {"outer": lo, "inner": lo * (1 - self.s) / (1 + self.s), "radial": lo / (1 + self.s)}

    @cached_property
    def bays(self) -> list[int]:
        return list(self.data["module"]["bays"]) if self.units == 1 else list(range(self.ring_units))

    @cached_property
    def corners(self) -> list[int]:
        return list(self.data["module"]["corners"]) if self.units == 1 else list(range(self.ring_units))

    def hub(self, node: str, corner: int) -> str:
        return f"{node}{corner % self.ring_units:02d}"

    @cached_property
    def hubs(self) -> list[str]:
        return [self.hub(n, j) for j in self.corners for n in self.data["nodes"]]

    @cached_property
    def bars(self) -> list[Bar]:
        out = []
        removed = set(self.data["variants"][self.variant]["remove_groups"])
        for k, b in self.data["bars"].items():
            if b["group"] in removed:
                continue
            for j in (self.bays if b["plane"] == "bay" else self.corners):
                hubs = tuple(self.hub(n, j + off) for n, off in b["ends"])
                out.append(Bar(f"{k}{j:02d}", hubs, b["plane"], j, f"{b['pivot']}{j:02d}", b["group"]))
        return out

    @cached_property
    def partners(self) -> dict[str, Bar]:
        """Each bar's scissor partner (the other bar with its pivot); a bar without a partner is absent."""
        out = {}
        for a in self.bars:
            for b in self.bars:
                if b is not a and b.pivot == a.pivot:
                    out[a.name] = b
        return out

    def axis(self, bar: Bar) -> np.ndarray:
        """The bar's hinge axis (its plane's normal), fixed in the world over the stroke."""
        return _normal_of_bay(bar.index, self.ring_units) if bar.plane == "bay" else _tangent_at(bar.index, self.ring_units)

    # ---- configuration --------------------------------------------------------
    def theta_at(self, s: float) -> float:
        """The bars' angle at deployment fraction s (0 stowed, 1 deployed), linear in theta as the planar families' theta_at."""
        return self.stowed_angle + s * (self.deployed_angle - self.stowed_angle)

    def hub_position(self, hub: str, theta: float, rate: int = 0) -> np.ndarray:
        """A hub's position at theta (rate 1: its exact d/dtheta)."""
        node, j = hub[:2], int(hub[2:])
        d = self.data["nodes"][node]
        length = self.lengths[d["ring"]]
        a = 2 * math.pi * j / self.ring_units
        if rate == 0:
            r, z = length * math.cos(theta) / (2 * self.s), d["level"] * length * math.sin(theta) / 2
        else:
            r, z = -length * math.sin(theta) / (2 * self.s), d["level"] * length * math.cos(theta) / 2
        return np.array([r * math.cos(a), r * math.sin(a), z])

    def positions(self, theta: float) -> dict[str, np.ndarray]:
        return {h: self.hub_position(h, theta) for h in self.hubs}

    @cached_property
    def deployed(self) -> dict[str, np.ndarray]:
        return self.positions(self.deployed_angle)

    @cached_property
    def bar_lengths(self) -> dict[str, float]:
        """Every bar's length, from the deployed hubs (the bodies' fixed dimension)."""
        p = self.deployed
        return {b.name: float(np.linalg.norm(p[b.hubs[1]] - p[b.hubs[0]])) for b in self.bars}

    @cached_property
    def pivot_fractions(self) -> dict[str, float]:
        """Where each bar meets its scissor partner, as a fraction of its length from its first hub (the deployed crossing)."""
        p = self.deployed
        out = {}
        for a in self.bars:
            b = self.partners.get(a.name)
            if b is None:
                continue
            da, db = p[a.hubs[1]] - p[a.hubs[0]], p[b.hubs[1]] - p[b.hubs[0]]
            t = np.linalg.lstsq(np.column_stack([da, -db]), p[b.hubs[0]] - p[a.hubs[0]], rcond=None)[0]
            out[a.name] = float(t[0])
        return out

    def pivot_point(self, bar: Bar, pos: dict[str, np.ndarray]) -> np.ndarray:
        p0, p1 = pos[bar.hubs[0]], pos[bar.hubs[1]]
        return p0 + self.pivot_fractions[bar.name] * (p1 - p0)

    def residual(self, theta: float) -> float:
        """Largest joint mismatch at theta, m: each bar's length against its deployed one, the two bars' pivot points of
        every scissor, and a bar's end off its hinge plane (its direction along the fixed axis, times its length)."""
        pos = self.positions(theta)
        worst = 0.0
        for b in self.bars:
            d = pos[b.hubs[1]] - pos[b.hubs[0]]
            worst = max(worst, abs(float(np.linalg.norm(d)) - self.bar_lengths[b.name]), abs(float(d @ self.axis(b))))
            partner = self.partners.get(b.name)
            if partner is not None:
                worst = max(worst, float(np.linalg.norm(self.pivot_point(b, pos) - self.pivot_point(partner, pos))))
        return worst

    # ---- mobility ---------------------------------------------------------------
    def _joints(self, pos: dict[str, np.ndarray]) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(body a, body b, point, axis) of every revolute: each bar end on its hub, each scissor pivot once."""
        out = []
        for b in self.bars:
            for h in b.hubs:
                out.append((b.name, h, pos[h], self.axis(b)))
            partner = self.partners.get(b.name)
            if partner is not None and b.name < partner.name:
                out.append((b.name, partner.name, self.pivot_point(b, pos), self.axis(b)))
        return out

    def constraint_jacobian(self, theta: float) -> tuple[np.ndarray, list[str]]:
        """Rows: five per revolute (relative velocity of the joint point, relative rotation about the two directions normal
        to the axis); columns: each body's twist (omega, v at the world origin)."""
        pos = self.positions(theta)
        bodies = [b.name for b in self.bars] + self.hubs
        col = {k: 6 * i for i, k in enumerate(bodies)}
        joints = self._joints(pos)
        jac = np.zeros((5 * len(joints), 6 * len(bodies)))
        for m, (a, b, p, n) in enumerate(joints):
            e1, e2 = _perp(n)
            for body, sign in ((a, 1.0), (b, -1.0)):
                c = col[body]
                jac[5 * m : 5 * m + 3, c : c + 3] = -sign * _skew(p)  # v(p) = v_O + omega x p = v_O - [p]x omega
                jac[5 * m : 5 * m + 3, c + 3 : c + 6] = sign * np.eye(3)
                jac[5 * m + 3, c : c + 3] = sign * e1
                jac[5 * m + 4, c : c + 3] = sign * e2
        return jac, bodies

    def closed_form_twists(self, theta: float) -> np.ndarray:
        """Every body's exact twist d/dtheta of the closed form: a bar turns in its fixed plane, a hub translates."""
        pos = self.positions(theta)
        vel = {h: self.hub_position(h, theta, rate=1) for h in self.hubs}
        out = []
        for b in self.bars:
            n = self.axis(b)
            d, dd = pos[b.hubs[1]] - pos[b.hubs[0]], vel[b.hubs[1]] - vel[b.hubs[0]]
            w = float(n @ np.cross(d, dd)) / float(d @ d)  # the bar's rate of turn about n
            omega = w * n
            out.append(np.r_[omega, vel[b.hubs[0]] - np.cross(omega, pos[b.hubs[0]])])
        out += [np.r_[np.zeros(3), vel[h]] for h in self.hubs]
        return np.concatenate(out)

    def mobility(self, theta: float | None = None, tol: float | None = None) -> MobilityResult:
        """Numerical mobility at theta (default: midway along the stroke) by the rank of the joints' velocity constraints."""
        theta = 0.5 * (self.deployed_angle + self.stowed_angle) if theta is None else theta
        tol = load_catalog().defaults.mobility_rank_tolerance if tol is None else tol
        jac, bodies = self.constraint_jacobian(theta)
        sv = np.linalg.svd(jac, compute_uv=False)
        rank = int(np.sum(sv > tol * sv[0]))
        v = self.closed_form_twists(theta)
        n_j = jac.shape[0] // 5
        return MobilityResult(numerical=jac.shape[1] - rank - 6, bodies=len(bodies), joints=n_j, grubler=6 * (len(bodies) - 1) - 5 * n_j,
                              tolerance=tol, singular_values_near_gap=[float(x / sv[0]) for x in sv[max(rank - 2, 0) : rank + 2]],
                              tangent_residual=float(np.linalg.norm(jac @ v) / np.linalg.norm(v)))

    # ---- envelope and mass ------------------------------------------------------------
    def envelope(self, theta: float) -> tuple[float, float, float]:
        """(height, diameter, volume) of the ring's tubes at theta: every bar's surface, by model/envelope.tubes_envelope as for
        the planar families (hubs as points; the volume the N-gon prism inscribed in the diameter)."""
        ring = self if self.units == self.ring_units else DoubleRing(self.aperture, self.ring_units, None, self.deployed_angle, self.stowed_angle,
                                                                      self.material, self.section, self.hinge_mass, self.variant, self.data)
        pos, r = ring.positions(theta), self.section.outer_diameter / 2
        env = tubes_envelope(((pos[b.hubs[0]], pos[b.hubs[1]], r) for b in ring.bars), self.ring_units)
        return float(env.height), env.diameter, env.volume

    def storage(self) -> DoubleRingStorage:
        """Stowed and deployed envelope of the ring (a module is measured in its ring) and the deployed / stowed ratios."""
        (hd, dd, vd), (hs, ds, vs) = self.envelope(self.deployed_angle), self.envelope(self.stowed_angle)
        return DoubleRingStorage(hd, hs, dd, ds, vd, vs, dd / ds, hd / hs, vd / vs)

    @property
    def total_mass(self) -> float:
        """Tubes (density x area x length) and one hinge mass per hub and per scissor pivot."""
        lam = self.material.require("density").density * self.section.area
        pivots = {b.pivot for b in self.bars}
        return lam * sum(self.bar_lengths.values()) + self.hinge_mass * (len(self.hubs) + len(pivots))
