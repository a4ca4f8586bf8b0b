"""Structural model of the deployed ring: rigid segments joined by 6-DoF linear bushings.

Every link and post is discretised by the rigid finite element method with k elements
(`segments`): each element's flexibility is lumped into one 6-DoF coupling at its centre, so a
tube becomes k + 1 rigid bodies (half elements at both ends, whole elements between); k = 1 is
the rigid link (one body, no coupling). Each body is free; *every* connection is a bushing
(Drake's LinearBushingRollPitchYaw):

* beam couplings at element centres, frame x along the tube: torque stiffness (GJ/l, EI/l, EI/l),
  force stiffness (EA/l, rigid, rigid), l = L/k. The k springs in series give the tube's exact
  axial, torsional and uniform-bending compliance; Euler-Bernoulli has no shear. Putting half
  elements at the ends (rather than k equal segments with k - 1 springs) keeps the end flexibility
  that a pin or clamp loads, so frequencies converge as O(1/k^2), and with k a power of two every
  link pin (ends, quarter and mid points) sits at a body's centre. A post's flexible span is the
  part between its hinge and its collar; the rest is rigid (0.1 m above the hinge and the stub below the
  deployed collar, 0.865 m on the default ring: no pin, only its own mass);
* hinges (revolute pins), frame z along the hinge axis: rigid in translation and the two off-axis
  rotations, `hinge_torsion` about the axis (the latched hinge); at a pin of three bodies the
  others are sprung to the first (a star, as in the FE check);
* collar slides: locked by the same "rigid" springs as a pin (`force` / `torque`, or `collar_force` /
  `collar_torque` when set apart), or `collar_slide` N/m along the post axis;
* boundary "cantilever": the base post is one rigid body welded to the world (or, with an
  `interface` stiffness, joined by a bushing to a fixed spacecraft body); "free": nothing.

Because every body floats and all forces are bushings, the mass matrix is block-diagonal and the
stiffness sparse (see modal.py). Data defaults: tsdtm_drake/data/structure.json.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from tsdtm_drake.config import Material, TubeSection
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, Pose, composite_inertia, frame_from_axis, tube_inertia
from tsdtm_drake.structure.config import StructureConfig, load_structure_config

BOUNDARIES = ("cantilever", "free")
PIN_CENTRES = ("first", "post")
SPACECRAFT = "spacecraft"


def default_segments(config: StructureConfig | None = None) -> int:
    """Elements per tube when none is given (tsdtm_drake/data/structure.json unless `config`)."""
    return (load_structure_config() if config is None else config).segments


@dataclass(frozen=True)
class JointStiffness:
    """Documented joint stiffnesses of the deployed ring (tsdtm_drake/data/structure.json)."""

    hinge_torsion: float  # N m/rad about a hinge axis (latched hinge)
    force: float  # N/m, "rigid" translations of a pin (and, unless set apart below, of a collar lock and segment shear)
    torque: float  # N m/rad, "rigid" off-axis rotations of a pin (and, unless set apart, of a collar lock)
    collar_slide: float | None = None  # N/m along the post; None = locked (rigid)
    interface: tuple[float, float] | None = None  # (N/m, N m/rad) base post to spacecraft; None = clamped
    collar_force: float | None = None  # N/m, a collar lock's translations; None = `force`
    collar_torque: float | None = None  # N m/rad, a collar lock's rotations; None = `torque`
    shear: float | None = None  # N/m, shear terms of the segment couplings inside a tube; None = `force`

    @property
    def collar_force_N_per_m(self) -> float:
        return self.force if self.collar_force is None else self.collar_force

    @property
    def collar_torque_Nm_per_rad(self) -> float:
        return self.torque if self.collar_torque is None else self.collar_torque

    @property
    def shear_N_per_m(self) -> float:
        return self.force if self.shear is None else self.shear

    @classmethod
    def default(cls, config: StructureConfig | None = None, **over) -> JointStiffness:
        """The configured stiffnesses; keyword overrides (None keeps the default, except collar_slide and interface)."""
        c = load_structure_config() if config is None else config
        kw = dict(hinge_torsion=c.hinge_torsion, force=c.joint_force, torque=c.joint_torque, collar_slide=c.collar_slide,
                  interface=c.interface)
        kw.update({k: v for k, v in over.items() if v is not None or k in ("collar_slide", "interface", "collar_force", "collar_torque", "shear")})
        out = cls(**kw)
        for name in ("hinge_torsion", "force", "torque", "collar_force", "collar_torque", "shear"):
            v = getattr(out, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise InputError(name.replace("_", "-"), f"must be a finite number >= 0, got {v}")
        return out


HINGE_CONDITIONING = 1.0 / math.sqrt(np.finfo(float).eps)  # 6.7e7: the widest spread of rotational stiffnesses kept


def hinge_torsion_range(st: Structure) -> tuple[float, float]:
    """(lowest, highest) hinge stiffness, N m/rad, this structural model resolves: the hinge may be no softer than
    1 / HINGE_CONDITIONING of the stiffest other rotational spring and no stiffer than HINGE_CONDITIONING times the
    softest (the tubes' element springs GJ/l and EI/l, the "rigid" off-axis pin and collar springs, the interface).

    Why: K's eigenvalues come out of the shift-invert solve with an error of about eps times the spread of the
    stiffnesses in K relative to each mode's own. Within a spread of 1/sqrt(eps) a frequency keeps about 8 digits; a
    hinge outside it either sits in the round-off of the rigid springs (a softer one makes a near-mechanism whose
    eigenvalues turn negative, 0 is a mechanism) or makes the tube springs round-off beside it (a stiffer one: the
    frequencies drift, then turn negative; measured on a 3-unit ring at k = 2: 2e-4 relative at 1e16 N m/rad,
    negative at 1e20 and at 1e-8). The hinge's own springs are left out of the spread: they are what is chosen."""
    others = [float(x) for c in st.couplings for i, x in enumerate(c.torque_stiffness) if not (c.kind == "hinge" and i == 2) and x > 0]
    if not others:  # a model without tubes or other springs: nothing to be resolved against
        return 0.0, math.inf
    return max(others) / HINGE_CONDITIONING, min(others) * HINGE_CONDITIONING


def link_groups(mech: Mechanism) -> tuple[str, ...]:
    """The topology's link groups in file order (also those a variant removes, so tables keep their columns)."""
    return tuple(dict.fromkeys(link["group"] for link in mech.unit.topo["links"].values()))


@dataclass(frozen=True)
class Segment:
    name: str
    body: str  # the mechanism body it is cut from
    group: str  # a link group of the topology (link_groups), post or collar
    unit: int | None
    pose: Pose  # world pose of the segment frame (deployed)
    length: float
    mass: float
    com: np.ndarray  # segment frame
    inertia: np.ndarray  # about the COM, segment axes
    radius: float
    axis: int  # index of the tube axis in the segment frame (0 = x for links, 2 = z for posts)


@dataclass(frozen=True)
class Coupling:
    name: str
    kind: str  # beam | hinge | slide | interface
    body_a: str
    body_b: str
    R: np.ndarray  # world orientation of the bushing frames (A = C at the deployed state)
    p: np.ndarray  # world position
    torque_stiffness: np.ndarray  # (3,) about the bushing frame axes
    force_stiffness: np.ndarray  # (3,)


@dataclass
class Structure:
    mech: Mechanism | None
    segments_per_tube: int
    boundary: str
    stiffness: JointStiffness
    mat: Material | None = None
    sec: TubeSection | None = None
    segments: dict[str, Segment] = field(default_factory=dict)
    couplings: list[Coupling] = field(default_factory=list)
    welded: list[str] = field(default_factory=list)  # bodies welded to the world
    ring_axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))  # cyclic-symmetry axis (world)
    pin_centre: str = "first"  # which body of a three-body pin the others are sprung to (pin_centre_order)

    @property
    def total_mass(self) -> float:
        return sum(s.mass for s in self.segments.values() if s.name != SPACECRAFT)

    @property
    def groups(self) -> tuple[str, ...]:
        """Segment groups in a fixed order: the topology's link groups, then posts and collars (or as found, without a mechanism)."""
        if self.mech is None:
            return tuple(dict.fromkeys(s.group for s in self.segments.values()))
        return link_groups(self.mech) + ("post", "collar")

    @cached_property
    def neighbours(self) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {n: set() for n in self.segments}
        for c in self.couplings:
            out[c.body_a].add(c.body_b)
            out[c.body_b].add(c.body_a)
        return out


def pin_centre_order(mech: Mechanism, bodies: tuple[str, ...], centre: str) -> tuple[str, ...]:
    """A pin's bodies with its centre first: the first listed ("first", the star of the FE check) or, with "post", the post or
    collar the pin passes through (a clevis: every link sprung to the post's lug), else the first listed."""
    if centre not in PIN_CENTRES:
        raise InputError("pin-centre", f"must be one of {', '.join(PIN_CENTRES)}, got '{centre}'")
    if centre == "post":
        hub = next((b for b in bodies if mech.bodies[b].kind in ("post", "collar")), None)
        if hub is not None:
            return (hub, *(b for b in bodies if b != hub))
    return tuple(bodies)


def build_structure(mech: Mechanism, segments: int | None = None, boundary: str = "cantilever",
                    stiffness: JointStiffness | None = None, config: StructureConfig | None = None,
                    pin_centre: str = "first") -> Structure:
    """Cut the deployed mechanism into segments and couplings (see module docstring); defaults from `config`.

    `pin_centre`: which body of a pin of three the others are sprung to (pin_centre_order)."""
    k = default_segments(config) if segments is None else segments
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise InputError("segments", f"must be an integer >= 1, got {segments}")
    if boundary not in BOUNDARIES:
        raise InputError("boundary", f"must be one of {', '.join(BOUNDARIES)}, got '{boundary}'")
    js = JointStiffness.default(config) if stiffness is None else stiffness
    mech.mat.require("youngs_modulus", "density", "poisson_ratio")
    st = Structure(mech, k, boundary, js, mech.mat, mech.sec, pin_centre=pin_centre)
    poses = mech.poses(1.0, anchor="base")
    share = {n: len(ls) for n, ls in mech.unit.node_links.items()}
    cut: dict[str, TubeCut] = {}
    for name, b in mech.bodies.items():
        pose = poses[name]
        if b.kind == "link":
            link = mech.unit.active_links[b.link]
            nodes = [(np.r_[mech.unit.local_nodes[b.link][n], 0.0], mech.hinge_mass / share[n]) for n in link["nodes"]]
            cut[name] = add_tube(st, name, b.unit, pose, link["group"], b.length, b.radius, 0, 0.0, 1.0, k, nodes)
        elif b.kind == "post":
            top = b.com[2] + b.length / 2  # post frame: origin at the hinge height, tube from +margin down
            levels = [top] + [top - (poses[c].p[2] - pose.p[2]) for c in mech.collars_on(b.key.index)]
            if len(levels) == 1:  # no collars (posts.sliding_collars false): flexible from the top down to the lowest pin on the post
                levels += [top - (mech.pin_point(p, poses)[2] - pose.p[2]) for p in mech.pins if p.kind == "revolute" and name in p.bodies]
            nseg = 1 if (boundary == "cantilever" and name == mech.base_body) else k
            cut[name] = add_tube(st, name, None, pose, "post", b.length, b.radius, 2, top, -1.0, nseg, [],
                                 span=(min(levels), max(levels)))
        else:
            st.segments[name] = Segment(name, name, "collar", None, pose, b.length, b.mass, b.com.copy(), b.inertia.copy(), b.radius, 2)
            cut[name] = TubeCut(name, np.zeros(0), 0.0, 1.0, 2)

    collar3 = np.full(3, js.collar_torque_Nm_per_rad)
    for pin in mech.pins:
        if pin.kind == "revolute":
            p_w = mech.pin_point(pin, poses)
            rc = frame_from_axis(pin.axis, 2)
            segs = [cut[b].segment_at(mech.local_point(pin, b)) for b in pin_centre_order(mech, pin.bodies, pin_centre)]
            for b in segs[1:]:
                st.couplings.append(Coupling(f"{pin.name}-{b}", "hinge", segs[0], b, rc, p_w,
                                             np.array([js.torque, js.torque, js.hinge_torsion]), np.full(3, js.force)))
        else:
            post, collar = pin.bodies  # or a telescoping strut's sleeve and rod, at their slide node
            if pin.node is None:
                p_w, seg_b = poses[collar].p, collar
            else:
                p_w = poses[post].p + poses[post].R @ np.r_[mech.unit.local_nodes[mech.bodies[post].link][pin.node], 0.0]
                seg_b = cut[collar].segment_at(poses[collar].R.T @ (p_w - poses[collar].p))
            p_local = poses[post].R.T @ (p_w - poses[post].p)
            kc = js.collar_force_N_per_m
            axial = kc if js.collar_slide is None else js.collar_slide
            st.couplings.append(Coupling(pin.name, "slide", cut[post].segment_at(p_local), seg_b, frame_from_axis(pin.axis, 2), p_w,
                                         collar3.copy(), np.array([kc, kc, axial])))
    if boundary == "cantilever":
        base = mech.base_body
        if js.interface is None:
            st.welded.append(base)
        else:
            pose = poses[base]
            st.segments[SPACECRAFT] = Segment(SPACECRAFT, SPACECRAFT, "spacecraft", None, Pose(np.eye(3), pose.p.copy()), 0.1, 1.0,
                                              np.zeros(3), np.eye(3) * 1e-2, 0.05, 2)
            st.welded.append(SPACECRAFT)
            kf, kt = js.interface
            st.couplings.append(Coupling("interface", "interface", SPACECRAFT, base, np.eye(3), pose.p.copy(),
                                         np.full(3, kt), np.full(3, kf)))
    return st


def add_tube(st: Structure, name: str, unit: int | None, pose: Pose, group: str, length: float, radius: float, axis: int,
             start: float, sign: float, elements: int, nodes: list[tuple[np.ndarray, float]],
             span: tuple[float, float] | None = None) -> TubeCut:
    """Cut a straight tube into rigid bodies joined by beam couplings (rigid finite element method).

    The tube runs along body axis `axis` at coordinate start + sign * t, t in [0, length]. Its flexible
    `span` (default the whole tube; for posts, pin to collar) is split into `elements` elements of
    length l; each element's flexibility (EA/l, EI/l, EI/l, GJ/l) is one bushing at its centre, so the
    bodies are the pieces between element centres: two half elements at the span ends (plus any
    overhang beyond the span) and whole elements between. elements = 1 keeps the tube one rigid body.
    Point masses `nodes` (body-frame point, kg) go to the body holding them.
    """
    mat, sec, js = st.mat, st.sec, st.stiffness
    ro, ri = sec.outer_diameter / 2, sec.inner_diameter / 2
    lam = mat.density * sec.area
    ea, ei, gj = mat.youngs_modulus * sec.area, mat.youngs_modulus * sec.second_moment, mat.shear_modulus * sec.polar_moment
    t0, t1 = (0.0, length) if span is None else span
    ell = (t1 - t0) / elements
    cuts = np.array([t0 + (j + 0.5) * ell for j in range(elements)]) if elements > 1 else np.zeros(0)
    ends = np.r_[0.0, cuts, length]
    e = np.zeros(3)
    e[axis] = sign
    cut = TubeCut(name, cuts, start, sign, axis)
    for j in range(len(ends) - 1):
        a, b = ends[j], ends[j + 1]
        origin = np.zeros(3)
        origin[axis] = start + sign * a
        pts = [(lam * (b - a), 0.5 * (b - a) * e, tube_inertia(lam * (b - a), b - a, ro, ri, axis))]
        for p_local, mass in nodes:
            if cut.index(p_local) == j and mass > 0:
                pts.append((mass, p_local - origin, np.zeros((3, 3))))
        m, c, inertia = composite_inertia(pts)
        seg = cut.segment(j)
        st.segments[seg] = Segment(seg, name, group, unit, Pose(pose.R, pose.p + pose.R @ origin), b - a, m, c, inertia, radius, axis)
    rc = frame_from_axis(pose.R @ e, 0)
    for j, t in enumerate(cuts):
        origin = np.zeros(3)
        origin[axis] = start + sign * t
        st.couplings.append(Coupling(f"{name}-beam{j + 1}", "beam", cut.segment(j), cut.segment(j + 1), rc, pose.p + pose.R @ origin,
                                     np.array([gj, ei, ei]) / ell, np.array([ea / ell, js.shear_N_per_m, js.shear_N_per_m])))
    return cut


@dataclass(frozen=True)
class TubeCut:
    """Where a tube was cut: which body holds a point."""

    name: str
    cuts: np.ndarray  # axis parameter t of each cut
    start: float
    sign: float
    axis: int

    def segment(self, j: int) -> str:
        return self.name if self.cuts.size == 0 else f"{self.name}_s{j}"

    def index(self, p_local: np.ndarray) -> int:
        """Body holding a point; a point on a cut (within 1 nm, whatever the round-off) goes to the body after it."""
        t = self.sign * (p_local[self.axis] - self.start)
        return int(np.searchsorted(self.cuts, t + 1e-9, side="right"))

    def segment_at(self, p_local: np.ndarray) -> str:
        return self.segment(self.index(p_local))


def cantilever_tube(mat: Material, sec: TubeSection, length: float, segments: int,
                    stiffness: JointStiffness | None = None) -> Structure:
    """One straight tube along world x, clamped at x = 0: its first (half-element) body welded to the world."""
    js = JointStiffness.default() if stiffness is None else stiffness
    st = Structure(None, segments, "cantilever", js, mat, sec)
    cut = add_tube(st, "tube", None, Pose(np.eye(3), np.zeros(3)), "tube", length, sec.outer_diameter / 2, 0, 0.0, 1.0, segments, [])
    st.welded.append(cut.segment(0))
    return st


def rotated(st: Structure, R: np.ndarray, offset: np.ndarray | None = None) -> Structure:
    """The same structure turned by R and shifted by offset as a whole (for invariance checks)."""
    R = np.asarray(R, float)
    t = np.zeros(3) if offset is None else np.asarray(offset, float)
    out = Structure(st.mech, st.segments_per_tube, st.boundary, st.stiffness, st.mat, st.sec, welded=list(st.welded), pin_centre=st.pin_centre,
                    ring_axis=R @ st.ring_axis)
    out.segments = {n: replace(seg, pose=Pose(R @ seg.pose.R, R @ seg.pose.p + t)) for n, seg in st.segments.items()}
    out.couplings = [replace(c, R=R @ c.R, p=R @ c.p + t) for c in st.couplings]
    return out
