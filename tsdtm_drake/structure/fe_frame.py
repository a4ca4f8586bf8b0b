"""Independent finite-element frame model of the deployed ring for modal analysis (PyNite).

The model is built from `Mechanism` geometry only (deployed poses, pins, material, section,
lumped masses); it shares no code with the Drake plant. Modelling rules:

* Links: each link is straight; its topology nodes (pin points) cut it into pieces and every
  piece is `elements_per_segment` PyNite frame members (3D Euler-Bernoulli, consistent mass)
  with the tube section (A, I, I, J = polar moment) and material of `mech`.
* Posts: a vertical tube on the post axis with stations at its top, bottom, pin height and collar
  height, each piece subdivided likewise. The hinge lug (pin point `post_offset` off the axis)
  is a rigid massless arm.
* Collars: a point mass on the post axis at the collar height with rigid massless arms to their
  pin points. The collar-post slide (prismatic pin) is locked (collar node = post node) when
  `interface_stiffness` is None; otherwise a short connector parallel to the post axis (on rigid
  arms, just off the axis) carries an axial spring of `interface_stiffness` N/m (0 = free slide,
  an axial end release), all else rigid.
* Hinges (revolute pins), `hinge_stiffness=None`: every body at the pin shares one FE node
  (rigid joint). Otherwise one FE node per body at the pin point. The first body of the pin is the
  reference; a rigid arm of length `CONNECTOR_LENGTH` along the hinge axis n runs from its node
  to an auxiliary node X = P + l n, and every other body's node is joined to X by a connector
  member along n whose torsion GJ/l equals `hinge_stiffness` (N m/rad; the latched hinge) while
  its axial, shear and bending terms are rigid, so translations and the two other rotations are
  tied. PyNite's `Spring3D` is axial only and `def_support_spring` only goes to ground, so it has
  no node-to-node rotational spring: the torsion of a short member on the hinge axis is that
  spring. At a pin of k > 2 bodies each non-reference body is sprung to the reference one.
  `hinge_stiffness=0` releases the torsion (free hinge; mechanism modes then come out at 0 Hz).
* Rigid members (arms, lugs, the stiff terms of connectors) are massless, with A, I, J scaled by
  their length so that EA/l, EI/l, GJ/l are `RIGID_RATIO` times those of 1 m of tube: stiff against
  the tubes, yet mild enough for the sparse LU (relative to truly rigid joints the frequencies are
  ~1e-4 low; LU round-off is ~1e-6).
* Mass: tube mass rho*A*L from `FEModel3D.add_member_self_weight` in load case "Mass" (PyNite
  turns self-weight in the mass combo into the consistent beam mass matrix); hinge masses
  (`mech.hinge_mass` per link node, split equally among the links meeting there, as `Mechanism`
  does) and collar masses as nodal loads FZ in the same case, which PyNite turns into
  translational lumped mass with gravity = 1. The FE mass is measured from PyNite's assembled
  mass matrix (rigid translation) and compared with `mech.total_mass`.
* Boundary "cantilever": every FE node of the base post (`mech.base_body`) fixed in all 6 DoF. "free": no supports; the 6
  rigid-body modes are returned separately and excluded from the elastic list.
* Solver: cantilever uses `FEModel3D.analyze_modal` (shift-invert `eigsh` at sigma = 0).
  PyNite hardcodes sigma = 0, which is singular for a free structure, so "free" assembles
  PyNite's own `FEModel3D.Ke` and `FEModel3D.M` and solves with scipy `eigsh` at a negative shift.

PyNite splits a physical member at every model node lying on its line. Hinge nodes of different
bodies coincide, so each member is oriented such that coincident nodes sit at its i-end (where
PyNite's test gives t = 0 exactly and skips them); after the solve every member is checked to be
unsplit, and a split raises. Hence with separate hinge nodes every piece needs
`elements_per_segment >= 2` (one element would have coincident nodes at both ends); the rigid
mode (`hinge_stiffness=None`) also accepts 1.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse.linalg as sla
from Pynite import Analysis as _pn_analysis
from Pynite import FEModel3D

from tsdtm_drake.config import Material, TubeSection
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism

CONNECTOR_LENGTH = 0.05  # m: virtual arm length of hinge/slide connectors (X is massless; longer = milder shear terms)
RIGID_RATIO = 1e4  # a rigid member of any length is this much stiffer (axial, bending, torsion) than 1 m of tube
MASS_CASE = "Mass"
TUBE, RIGID = "tube", "rigid"
BOUNDARIES = ("cantilever", "free")


@dataclass
class FrameModel:
    """What `build_frame` made: counts, supports and the mass bookkeeping."""

    n_nodes: int = 0
    n_tube_members: int = 0
    n_rigid_members: int = 0
    n_hinge_springs: int = 0
    n_slide_springs: int = 0
    supported_nodes: list[str] = field(default_factory=list)
    tube_mass_kg: float = 0.0
    lumped_mass_kg: float = 0.0
    expected_mass_kg: float = 0.0
    hinge_stiffness: float | None = None
    interface_stiffness: float | None = None
    boundary: str = "cantilever"
    elements_per_segment: int = 2


class FrameBuilder:
    """Thin layer over FEModel3D: named nodes, member chains, section sets, mass loads."""

    def __init__(self, model: FEModel3D | None = None, rotate_z: float = 0.0) -> None:
        self.model = FEModel3D() if model is None else model
        c, s = math.cos(rotate_z), math.sin(rotate_z)
        self.rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # applied to coordinates given to PyNite
        self.pos: dict[str, np.ndarray] = {}  # unrotated
        self._at: dict[tuple[float, float, float], list[str]] = {}  # exact coordinates -> node names
        self.owner: dict[str, str] = {}  # node -> body it belongs to (for supports)
        self.frame = FrameModel()

    # ---- properties ---------------------------------------------------------
    def tube_properties(self, mat: Material, sec: TubeSection) -> None:
        """Tube material/section, and the massless rigid connector set derived from them."""
        mat.require("youngs_modulus", "density", "poisson_ratio")
        m, nu = self.model, mat.poisson_ratio
        m.add_material(TUBE, mat.youngs_modulus, mat.shear_modulus, nu, mat.density)
        m.add_material(RIGID, mat.youngs_modulus, mat.shear_modulus, nu, 0.0)
        m.add_section(TUBE, sec.area, sec.second_moment, sec.second_moment, sec.polar_moment)
        self.E, self.G, self.sec = mat.youngs_modulus, mat.shear_modulus, sec

    def rigid_section(self, length: float, torsion: float | None = None, axial: float | None = None) -> str:
        """Section of a rigid member of this length, optionally with torsion GJ/l (N m/rad) or axial EA/l (N/m).

        Scaling A, I, J with the length keeps EA/l, EI/l, GJ/l at RIGID_RATIO times those of a 1 m
        tube: stiff enough everywhere, yet short members do not blow up the condition number.
        """
        name = f"{RIGID}:{length:.9g}:{torsion}:{axial}"
        if name not in self.model.sections:
            f, s = RIGID_RATIO * length, self.sec
            a = f * s.area if axial is None else axial * length / self.E
            j = f * s.polar_moment if torsion is None else torsion * length / self.G
            if a == 0 or j == 0:  # zero stiffness is an end release; keep the condensed block invertible
                a, j = a or f * s.area, j or f * s.polar_moment
            self.model.add_section(name, a, f * s.second_moment, f * s.second_moment, j)
        return name

    # ---- nodes and members ----------------------------------------------------
    def node(self, name: str, p: np.ndarray, body: str = "") -> str:
        p = np.asarray(p, float)
        q = tuple(map(float, self.rot @ p))
        self.model.add_node(name, *q)
        self.pos[name] = p
        self._at.setdefault(q, []).append(name)
        if body:
            self.owner[name] = body
        return name

    def coincident(self, n: str) -> bool:
        """Does another node sit exactly where n is?"""
        nd = self.model.nodes[n]
        return len(self._at[(nd.X, nd.Y, nd.Z)]) > 1

    def _captures(self, i: str, j: str) -> bool:
        """Would PyNite's descritize() put a node coincident with j inside member i -> j?

        Same arithmetic as PhysMember.descritize: t is rounded and may fall just below L.
        """
        ni, nj = self.model.nodes[i], self.model.nodes[j]
        v = np.array([nj.X - ni.X, nj.Y - ni.Y, nj.Z - ni.Z])
        length = np.linalg.norm(v)
        u = v / length
        others = [n for n in self._at[(nj.X, nj.Y, nj.Z)] if n != j]
        for n in others:
            nn = self.model.nodes[n]
            t = (nn.X - ni.X) * u[0] + (nn.Y - ni.Y) * u[1] + (nn.Z - ni.Z) * u[2]
            if 0.0 < t < length:
                return True
        return False

    def member(self, name: str, a: str, b: str, material: str, section: str) -> str:
        """One member a-b, oriented so that no node coincident with an end is absorbed."""
        if self._captures(a, b):
            a, b = b, a
            if self._captures(a, b):
                raise InputError("elements-per-segment", f"member {name}: nodes coincide with both ends; use elements_per_segment >= 2")
        if section == RIGID:
            section = self.rigid_section(float(np.linalg.norm(self.pos[b] - self.pos[a])))
        self.model.add_member(name, a, b, material, section)
        return name

    def chain(self, name: str, a: str, b: str, n: int, material: str = TUBE, section: str = TUBE, body: str = "") -> list[str]:
        """n members from node a to node b through n - 1 new evenly spaced nodes (owned by body)."""
        pa, pb = self.pos[a], self.pos[b]
        names = [a] + [self.node(f"{name}#{k}", pa + (pb - pa) * k / n, body) for k in range(1, n)] + [b]
        out = [self.member(f"{name}/{k}", names[k], names[k + 1], material, section) for k in range(n)]
        if material == TUBE:
            self.frame.n_tube_members += n
            self.frame.tube_mass_kg += self.model.materials[TUBE].rho * self.model.sections[TUBE].A * float(np.linalg.norm(pb - pa))
        else:
            self.frame.n_rigid_members += n
        return out

    def lumped_mass(self, node: str, mass: float) -> None:
        """A point mass, as a nodal FZ load in the mass case (PyNite: translational mass = |F| / g)."""
        if mass > 0:
            self.model.add_node_load(node, "FZ", -mass, case=MASS_CASE)
            self.frame.lumped_mass_kg += mass

    def finish_mass(self) -> None:
        """Self-weight of every member and the mass combo (call after the last member)."""
        self.model.add_member_self_weight("FZ", -1.0, case=MASS_CASE)
        self.model.add_load_combo(MASS_CASE, {MASS_CASE: 1.0})


# ---- the ring -------------------------------------------------------------------
def build_frame(
    mech: Mechanism,
    hinge_stiffness: float | None = 1e4,
    boundary: str = "cantilever",
    interface_stiffness: float | None = None,
    elements_per_segment: int = 2,
    rotate_z: float = 0.0,
) -> tuple[FEModel3D, dict[str, Any]]:
    """PyNite model of the deployed ring (see module docstring) and a summary dict (FrameModel).

    `rotate_z` (rad) turns the whole model about the world z axis, for invariance checks.
    """
    if boundary not in BOUNDARIES:
        raise InputError("boundary", f"must be one of {', '.join(BOUNDARIES)}, got {boundary!r}")
    if elements_per_segment < 1:
        raise InputError("elements-per-segment", f"must be >= 1, got {elements_per_segment}")
    for label, k in (("hinge_stiffness", hinge_stiffness), ("interface_stiffness", interface_stiffness)):
        if k is not None and not (math.isfinite(k) and k >= 0):
            raise InputError(label.replace("_", "-"), f"must be None or a finite number >= 0, got {k}")
    fb = FrameBuilder(rotate_z=rotate_z)
    fb.tube_properties(mech.mat, mech.sec)
    fr = fb.frame
    fr.hinge_stiffness, fr.interface_stiffness, fr.boundary = hinge_stiffness, interface_stiffness, boundary
    fr.elements_per_segment, fr.expected_mass_kg = elements_per_segment, mech.total_mass
    ne, rigid = elements_per_segment, hinge_stiffness is None
    poses = mech.poses(1.0, anchor="centred")
    bodies = mech.bodies
    revolute = [p for p in mech.pins if p.kind == "revolute"]
    # One canonical world point per pin, so that coincident nodes are bitwise equal.
    point = {p.name: mech.pin_point(p, poses) for p in revolute}

    def hinge_node(pin: str, body: str) -> str:
        return pin if rigid else f"{pin}|{body}"

    for pin in revolute:
        for b in pin.bodies[:1] if rigid else pin.bodies:
            fb.node(hinge_node(pin.name, b), point[pin.name], b)

    # Links: pieces between consecutive topology nodes; hinge mass split among the links there.
    share: dict[str, int] = {}
    for link in mech.unit.active_links.values():
        for n in link["nodes"]:
            share[n] = share.get(n, 0) + 1
    pin_at = {(p.unit, p.node): p for p in revolute}
    # A telescoping strut's slide between two links (sleeve, rod): locked, one shared node (the FE model has no slide spring for it).
    slide_at = {(p.unit, p.node): p for p in mech.pins if p.kind == "prismatic" and p.node is not None}
    if slide_at and interface_stiffness is not None:
        raise InputError("collar-slide", "the FE model locks a telescoping strut's slide; it has no slide spring for it")
    for name, body in bodies.items():
        if body.kind != "link":
            continue
        pose, loc = poses[name], mech.unit.local_nodes[body.link]
        stations = []
        for n in sorted(mech.unit.active_links[body.link]["nodes"], key=lambda n: loc[n][0]):
            pin = pin_at.get((body.unit, n))
            slide = slide_at.get((body.unit, n))
            if slide is not None:  # both halves share the locked slide's node
                nd = slide.name if slide.name in fb.pos else fb.node(slide.name, pose.p + pose.R @ np.r_[loc[n], 0.0], name)
            elif pin is None:  # a node only this link uses: an ordinary frame node
                nd = fb.node(f"u{body.unit:02d}_{n}|{name}", pose.p + pose.R @ np.r_[loc[n], 0.0], name)
            else:
                nd = hinge_node(pin.name, name)
            stations.append(nd)
            fb.lumped_mass(nd, mech.hinge_mass / share[n])
        for s in range(len(stations) - 1):
            fb.chain(f"{name}:{s}", stations[s], stations[s + 1], ne, body=name)

    # Posts: axis stations at top, bottom, pin heights and collar heights; lugs; collars.
    for j in range(mech.n_posts):
        post = f"post{j:02d}"
        pb, pose = bodies[post], poses[post]
        top = pose.p[2] + pb.com[2] + pb.length / 2
        pins = [p for p in revolute if post in p.bodies]
        collars = mech.collars_on(j)
        levels: list[float] = []
        for z in sorted([top, top - pb.length] + [point[p.name][2] for p in pins] + [poses[c].p[2] for c in collars], reverse=True):
            if not levels or levels[-1] - z > 1e-9:
                levels.append(z)
        at = [fb.node(f"{post}@{s}", np.r_[pose.p[:2], z], post) for s, z in enumerate(levels)]

        def station(z: float, at: list[str] = at, levels: list[float] = levels) -> str:
            return at[int(np.argmin(np.abs(np.asarray(levels) - z)))]

        for s in range(len(at) - 1):
            fb.chain(f"{post}:{s}", at[s], at[s + 1], ne, body=post)
        for pin in pins:
            _arm(fb, f"{pin.name}|lug", station(point[pin.name][2]), hinge_node(pin.name, post), post)
        for c in collars:
            cpins = [p for p in revolute if c in p.bodies]
            lug = point[cpins[0].name] - fb.pos[station(poses[c].p[2])] if cpins else np.array([1.0, 0.0, 0.0])
            cn = _collar_node(fb, c, post, station(poses[c].p[2]), lug, interface_stiffness)
            fb.lumped_mass(cn, bodies[c].mass)
            for pin in cpins:
                _arm(fb, f"{pin.name}|lug", cn, hinge_node(pin.name, c), c)

    # Hinges: reference body -> rigid arm to X on the hinge axis; other bodies -> torsion spring to X.
    if hinge_stiffness is not None:
        hinge_sec = fb.rigid_section(CONNECTOR_LENGTH, torsion=hinge_stiffness)
        for pin in revolute:
            x = fb.node(f"{pin.name}|x", point[pin.name] + CONNECTOR_LENGTH * pin.axis, pin.bodies[0])
            fb.member(f"{pin.name}|arm", hinge_node(pin.name, pin.bodies[0]), x, RIGID, RIGID)
            fr.n_rigid_members += 1
            for b in pin.bodies[1:]:
                m = fb.member(f"{pin.name}|spring|{b}", hinge_node(pin.name, b), x, RIGID, hinge_sec)
                if hinge_stiffness == 0:  # free hinge: torsion released at the body end
                    _release(fb, m, hinge_node(pin.name, b), "Rx")
                fr.n_hinge_springs += 1
    fb.finish_mass()

    if boundary == "cantilever":
        fr.supported_nodes = sorted(n for n, b in fb.owner.items() if b == mech.base_body)
        for n in fr.supported_nodes:
            fb.model.def_support(n, True, True, True, True, True, True)
    fr.n_nodes = len(fb.model.nodes)
    return fb.model, asdict(fr)


def _arm(fb: FrameBuilder, name: str, a: str, b: str, body: str) -> None:
    """Rigid massless arm a -> b: one member, or two if nodes coincide with both ends."""
    if np.linalg.norm(fb.pos[a] - fb.pos[b]) < 1e-9:
        raise InputError("post-offset-ratio", f"{name}: zero-length lug (post_offset_ratio = 0 is not supported by the FE model)")
    # One member where possible: a short rigid member's shear stiffness (~1/l^3) sets the condition
    # number. Decided by topology, not by rounding, so that the model does not depend on orientation.
    n = 2 if fb.coincident(a) and fb.coincident(b) else 1
    fb.chain(name, a, b, n, RIGID, RIGID, body=body)


def _collar_node(fb: FrameBuilder, collar: str, post: str, station: str, lug: np.ndarray, k: float | None) -> str:
    """The collar's axis node: the post station itself when locked, else a node on a slide spring."""
    if k is None:
        return station
    p = fb.pos[station]
    c = fb.node(collar, p, collar)
    # The slide connector must lie off the post axis (PyNite would merge it into the post tube).
    # A prismatic joint's line may sit anywhere on the rigid pair, so put it on a short horizontal
    # arm perpendicular to the collar's first lug (on the lug line the lug would absorb its node).
    h = np.cross([0.0, 0.0, 1.0], lug)
    h, ell = h / np.linalg.norm(h), CONNECTOR_LENGTH
    y1 = fb.node(f"{collar}|y1", p + ell * h, post)
    y2 = fb.node(f"{collar}|y2", p + ell * h + np.array([0.0, 0.0, ell]), collar)
    fb.member(f"{collar}|post_arm", station, y1, RIGID, RIGID)
    fb.member(f"{collar}|collar_arm", c, y2, RIGID, RIGID)
    m = fb.member(f"{collar}|slide", y1, y2, RIGID, fb.rigid_section(ell, axial=k))
    if k == 0:  # free slide
        _release(fb, m, y1, "Dx")
    fb.frame.n_rigid_members += 2
    fb.frame.n_slide_springs += 1
    return c


def _release(fb: FrameBuilder, member: str, at: str, dof: str) -> None:
    """Release one local DoF ("Rx" torsion or "Dx" axial) at the member end sitting on node `at`."""
    end = "i" if fb.model.members[member].i_node.name == at else "j"
    fb.model.def_releases(member, **{f"{dof}{end}": True})


# ---- solving ---------------------------------------------------------------------
def _fe_mass(model: FEModel3D) -> float:
    """Total translational mass from PyNite's assembled mass matrix (mean over X, Y, Z)."""
    mm = model.M(MASS_CASE, "Z", 1.0, sparse=True).tocsr()
    n = mm.shape[0]
    out = []
    for d in range(3):
        r = np.zeros(n)
        r[d::6] = 1.0
        out.append(float(r @ (mm @ r)))
    return float(np.mean(out))


def _check_unsplit(model: FEModel3D) -> None:
    split = [m.name for m in model.members.values() if len(m.sub_members) != 1]
    if split:
        raise RuntimeError(f"PyNite split {len(split)} member(s) at coincident nodes, e.g. {split[:3]}")


def solve_modes(model: FEModel3D, info: dict[str, Any], n_modes: int = 10) -> dict[str, Any]:
    """First n elastic modes of a model from `build_frame` (or any FrameBuilder model)."""
    t0 = time.perf_counter()
    rigid_hz: list[float] = []
    if info.get("boundary", "cantilever") == "cantilever":
        model.analyze_modal(num_modes=n_modes, mass_combo_name=MASS_CASE, mass_direction="Z", gravity=1.0, check_stability=False)
        # PyNite returns sqrt(lambda): a mechanism (e.g. hinge_stiffness=0) has lambda <~ 0 and comes back NaN.
        freqs = sorted(float(f) if math.isfinite(f) else 0.0 for f in model.frequencies)
    else:
        # analyze_modal shifts at sigma = 0: singular for a free structure, so solve PyNite's K, M here.
        _pn_analysis._prepare_model(model)
        k = model.Ke(MASS_CASE, check_stability=False, sparse=True).tocsc()
        m = model.M(MASS_CASE, "Z", 1.0, sparse=True).tocsc()
        # Any sigma < 0 keeps K - sigma M definite and the ordering; |sigma| ~ (2 pi 1 Hz)^2 rather than
        # ~0 keeps it well conditioned (a 0.05 Hz shift cost 1e-4 relative in the elastic frequencies).
        sigma = -((2 * math.pi * 1.0) ** 2)
        # A fixed start vector (PCG64 numbers: the same on every machine): the same K and M give the same bits every run.
        v0 = np.random.default_rng(0).uniform(-1.0, 1.0, k.shape[0])
        lam = np.sort(sla.eigsh(k, k=n_modes + 6, M=m, sigma=sigma, which="LM", v0=v0, return_eigenvectors=False))
        hz = np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * math.pi)
        rigid_hz, freqs = [float(f) for f in hz[:6]], [float(f) for f in hz[6:]]
    _check_unsplit(model)
    solve_s = time.perf_counter() - t0
    n_fixed = 6 * len(info.get("supported_nodes", []))
    mass = _fe_mass(model)
    expected = info.get("expected_mass_kg") or mass
    return {
        "frequencies_hz": freqs[:n_modes],
        "n_mechanism_modes": sum(f < 5e-3 for f in freqs[:n_modes]),  # free hinges/slides: ~0 Hz
        "rigid_body_hz": rigid_hz,
        "total_mass_kg": mass,
        "expected_mass_kg": expected,
        "mass_error": mass / expected - 1.0,
        "n_dof": 6 * len(model.nodes) - n_fixed,
        "solve_s": solve_s,
    }


def frame_modes(mech: Mechanism, n_modes: int = 10, **kw: Any) -> dict[str, Any]:
    """Build (keywords of `build_frame`) and solve; adds build and total wall times."""
    t0 = time.perf_counter()
    model, info = build_frame(mech, **kw)
    build_s = time.perf_counter() - t0
    out = solve_modes(model, info, n_modes)
    out.update(build_s=build_s, wall_s=time.perf_counter() - t0, info=info)
    return out
