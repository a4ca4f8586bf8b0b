"""Modes of the deployed double-ring truss (model/families/double_ring.py), two independent ways.

The same deployed frame both ways, as structure/elements.py and structure/fe_frame.py model the planar families:
tubes of the data's material and section; every revolute (a bar on its hub, a scissor pivot) rigid in translation and
in the two off-axis rotations and `hinge_torsion` (data/structure.json, the latched hinge) about its axis. A hub is
not a body: at each hub the first bar listed is the reference and every other bar is sprung to it about its own axis
(the star of a three-body pin). Hinge mass: one per hub and per pivot, split among the bars there. Cantilever: the
base corner's four hubs (corner 0) are clamped: a welded massless-to-the-modes hub there, to which every bar at the
hub is sprung.

* `drake_modes`: the rigid finite element method (structure/elements.add_tube, k elements per bar) in a Drake plant,
  K by AutoDiff (structure/modal.stiffness_matrix), ARPACK shift-invert.
* `fe_modes`: PyNite Euler-Bernoulli members (fe_frame.FrameBuilder), torsion springs as short connector members.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tsdtm_drake.model.families.double_ring import Bar, DoubleRing
from tsdtm_drake.model.mechanism import Pose, frame_from_axis
from tsdtm_drake.structure.elements import Coupling, JointStiffness, Segment, Structure, add_tube, default_segments
from tsdtm_drake.structure.fe_frame import CONNECTOR_LENGTH, RIGID, FrameBuilder, solve_modes
from tsdtm_drake.structure.modal import _hz, load_structural_plant, mass_matrix, solve_eigen, stiffness_matrix

BASE_CORNER = 0


@dataclass(frozen=True)
class DoubleRingModes:
    frequencies_hz: list[float]
    total_mass_kg: float  # of the moving model (the welded base hubs excluded; they carry no hinge mass)
    dof: int


def _joints(dr: DoubleRing) -> list[tuple[str, np.ndarray, list[tuple[Bar, np.ndarray]]]]:
    """(joint name, world point, [(bar, hinge axis)], reference first) of every hub and every scissor pivot, deployed."""
    p = dr.deployed
    out = []
    for h in dr.hubs:
        out.append((h, p[h], [(b, dr.axis(b)) for b in dr.bars if h in b.hubs]))
    for a in dr.bars:
        b = dr.partners.get(a.name)
        if b is not None and a.name < b.name:
            out.append((a.pivot, dr.pivot_point(a, p), [(a, dr.axis(a)), (b, dr.axis(b))]))
    return out


def _base(dr: DoubleRing, joint: str) -> bool:
    return joint in {dr.hub(n, BASE_CORNER) for n in dr.data["nodes"]}


def _bar_pose(dr: DoubleRing, bar: Bar) -> Pose:
    p0, p1 = dr.deployed[bar.hubs[0]], dr.deployed[bar.hubs[1]]
    x = (p1 - p0) / np.linalg.norm(p1 - p0)
    z = dr.axis(bar)
    return Pose(np.column_stack([x, np.cross(z, x), z]), p0.copy())


def _masses(dr: DoubleRing) -> dict[str, list[tuple[str, float]]]:
    """Per bar: (joint, mass) of its share of the hinge mass at each hub and pivot it meets."""
    out: dict[str, list[tuple[str, float]]] = {b.name: [] for b in dr.bars}
    for name, _, bars in _joints(dr):
        for b, _ in bars:
            out[b.name].append((name, dr.hinge_mass / len(bars)))
    return out


def build_structure(dr: DoubleRing, segments: int | None = None, stiffness: JointStiffness | None = None) -> Structure:
    """The deployed double ring as rigid segments and bushings (structure/elements.py), cantilevered at the base corner."""
    k = default_segments() if segments is None else segments
    js = JointStiffness.default() if stiffness is None else stiffness
    st = Structure(None, k, "cantilever", js, dr.material, dr.section)
    points = {name: pt for name, pt, _ in _joints(dr)}
    cuts, poses = {}, {}
    for b in dr.bars:
        poses[b.name] = pose = _bar_pose(dr, b)
        nodes = [(pose.R.T @ (points[j] - pose.p), m) for j, m in _masses(dr)[b.name]]
        cuts[b.name] = add_tube(st, b.name, b.index, pose, b.group, dr.bar_lengths[b.name], dr.section.outer_diameter / 2, 0, 0.0, 1.0, k, nodes)
    tors = np.array([js.torque, js.torque, js.hinge_torsion])
    for name, pt, bars in _joints(dr):
        def seg(bar: Bar, pt: np.ndarray = pt) -> str:
            pose = poses[bar.name]
            return cuts[bar.name].segment_at(pose.R.T @ (pt - pose.p))

        if _base(dr, name):
            st.segments[name] = Segment(name, name, "hub", None, Pose(np.eye(3), pt.copy()), 0.1, 1.0, np.zeros(3), np.eye(3) * 1e-2, 0.05, 2)
            st.welded.append(name)
            ref, others = name, bars
        else:
            ref, others = seg(bars[0][0]), bars[1:]
        for b, n in others:
            st.couplings.append(Coupling(f"{name}-{b.name}", "hinge", ref, seg(b), frame_from_axis(n, 2), pt.copy(), tors.copy(),
                                         np.full(3, js.force)))
    return st


def drake_modes(dr: DoubleRing, n_modes: int = 4, segments: int | None = None, stiffness: JointStiffness | None = None) -> DoubleRingModes:
    """Elastic modes of the Drake structural model (rigid finite elements, bushings)."""
    st = build_structure(dr, segments, stiffness)
    spl = load_structural_plant(st)
    m = mass_matrix(spl)
    k, _ = stiffness_matrix(spl, symmetry=False)
    lam, _, _ = solve_eigen(k, m, n_modes, "cantilever")
    mass = sum(s.mass for s in st.segments.values() if s.name not in st.welded)
    return DoubleRingModes(_hz(lam), mass, spl.nv)


def fe_modes(dr: DoubleRing, n_modes: int = 4, elements_per_segment: int = 2, hinge_torsion: float | None = None) -> DoubleRingModes:
    """Elastic modes of the PyNite frame of the same structure (each bar piece `elements_per_segment` members)."""
    js = JointStiffness.default()
    kt = js.hinge_torsion if hinge_torsion is None else hinge_torsion
    fb = FrameBuilder()
    fb.tube_properties(dr.material, dr.section)
    joints = _joints(dr)
    node = {}  # (joint, bar) -> FE node
    for name, pt, bars in joints:
        for b, _ in bars:
            node[(name, b.name)] = fb.node(f"{name}|{b.name}", pt, b.name)
        if _base(dr, name):
            fb.node(name, pt, "base")
    masses, points = _masses(dr), {name: pt for name, pt, _ in joints}
    for b in dr.bars:
        stations = sorted(masses[b.name], key=lambda jm: float(np.linalg.norm(points[jm[0]] - dr.deployed[b.hubs[0]])))
        names = [node[(j, b.name)] for j, _ in stations]
        for j, mass in stations:
            fb.lumped_mass(node[(j, b.name)], mass)
        for s in range(len(names) - 1):
            fb.chain(f"{b.name}:{s}", names[s], names[s + 1], elements_per_segment, body=b.name)
    spring = fb.rigid_section(CONNECTOR_LENGTH, torsion=kt)
    for name, pt, bars in joints:
        ref, others = (name, bars) if _base(dr, name) else (node[(name, bars[0][0].name)], bars[1:])
        for b, n in others:
            x = fb.node(f"{name}|{b.name}|x", pt + CONNECTOR_LENGTH * n)
            fb.member(f"{name}|{b.name}|arm", ref, x, RIGID, RIGID)
            fb.member(f"{name}|{b.name}|spring", node[(name, b.name)], x, RIGID, spring)
    fb.finish_mass()
    base = [name for name, _, _ in joints if _base(dr, name)]
    for n in base:
        fb.model.def_support(n, True, True, True, True, True, True)
    out = solve_modes(fb.model, {"boundary": "cantilever", "supported_nodes": base}, n_modes)
    return DoubleRingModes(out["frequencies_hz"], out["total_mass_kg"], out["n_dof"])


def f1_hz(dr: DoubleRing) -> float:
    """The first elastic frequency of the Drake structural model at the data's k."""
    return drake_modes(dr, 1).frequencies_hz[0]

