"""SDFormat for a unit or ring: links with mass and visuals, a tree of joints, loop closures.

The tree is one of ``topology_graph.TREES``: by default a forest (one tree per post, the base
post welded, the other posts' links with no inboard joint, i.e. free bodies) for a ring with
``constraint`` closures, where SAP profits from small trees; the single tree for one unit and for
``bushing`` closures (a continuous plant gains nothing from cutting more joints into stiff bushings).

Closures come in two flavours:
- ``constraint``: each closing hinge is two ``drake:ball_constraint`` a pin length
  apart along the hinge axis, which together act as a revolute (discrete SAP plant);
- ``bushing``: one ``drake:linear_bushing_rpy`` per closing hinge, stiff in
  translation and in the two off-axis rotations, free about the hinge axis
  (continuous-time plant).

The text is canonical: the same inputs give the same bytes whatever BLAS kernel or CPU computed them. The
reference poses carry last-bit noise that depends on the kernel (Haswell and Sandybridge OpenBLAS differ by up to
~1e-15 m in the deployed positions here), so every number is written on a fixed grid far coarser than that noise
(lengths and angles to 1e-12 m / rad, other quantities to 12 significant digits, noise-level entries as exact
zeros), and every frame is chosen without a near-tie decision (`frame_from_axis`, not Drake's smallest-component
rule, which flips between two exactly-tied components by rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from tsdtm_drake.config import SdfColours, load_catalog
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, frame_from_axis
from tsdtm_drake.multibody.topology_graph import TREES, SpanningTree, decompose

CLOSURES = ("constraint", "bushing")

COLOURS = SdfColours()  # tsdtm_drake/data/palette.json, shared with the figures and mode sheets


# The grid the text is written on. Two kernels' reference poses differ by <= ~1e-15 m / rad (measured: Haswell against
# Sandybridge, 0 of 36,263 numbers of the three models in models/generated land in different 1e-12 cells, 102 flips
# were all the bushing frames' tie), so a cell of 1e-12 is >= 1e3 times that noise; it is also 4e-14 of the 25 m ring,
# far below the 1e-9 m closure residual the plant tests ask for.
DECIMALS = 12  # lengths (m), angles (rad), unit-vector components
SIGNIFICANT = 12  # masses, inertias, stiffnesses: relative noise ~1e-16, a 1e-12 cell is 1e4 times it
ZERO = 10.0 ** -DECIMALS  # an entry below this (relative to its array's largest) is noise: written as an exact 0


def _num(x: float) -> str:
    return repr(round(float(x), DECIMALS) + 0.0)  # + 0.0: no "-0.0"


def fmt(v) -> str:
    """Lengths, angles or unit-vector components, rounded to the DECIMALS grid (shortest round-trip text)."""
    return " ".join(_num(x) for x in np.atleast_1d(v))


def fmt_sig(v) -> str:
    """Other quantities to SIGNIFICANT digits; entries below ZERO times the array's largest are written as 0."""
    a = np.atleast_1d(np.asarray(v, float))
    scale = float(np.max(np.abs(a))) if a.size else 0.0
    return " ".join("0" if abs(x) <= ZERO * scale else f"{x:.{SIGNIFICANT}g}" for x in a)


def canonical_rotation(R: np.ndarray) -> RotationMatrix:
    """R with its noise-level entries (|r| <= ZERO, r is a direction cosine) made exact zeros, projected back onto
    SO(3): a roll of +pi and one of -pi (atan2 of +-1e-17 and -1) become the same number."""
    r = np.asarray(R, float).copy()
    r[np.abs(r) <= ZERO] = 0.0
    return RotationMatrix.ProjectToRotationMatrix(r)


def pose_text(R: np.ndarray, p: np.ndarray) -> str:
    # Drake's RollPitchYaw (SDFormat's extrinsic x-y-z) handles pitch = +-90 deg exactly, where scipy warns.
    rpy = RollPitchYaw(canonical_rotation(R)).vector()
    return fmt(np.r_[p, rpy])


def _frame_z_along(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the given axis (normalised), its x axis chosen without a tie (`frame_from_axis`)."""
    return frame_from_axis(np.asarray(axis, float), 2)


@dataclass(frozen=True)
class ClosureStiffness:
    force: float  # N/m
    torque: float  # N m / rad
    damping_time: float = 1e-3  # s; damping = stiffness * this

    @classmethod
    def default(cls) -> ClosureStiffness:
        d = load_catalog().defaults
        return cls(d.closure_force_stiffness, d.closure_torque_stiffness)


def model_name(mech: Mechanism) -> str:
    s = mech.spec
    return f"tsdtm_{s.aperture:g}m_{s.units}u_{s.variant}".replace(".", "p")


def default_tree(closure: str, mech: Mechanism | None = None) -> str:
    """Forest for constraint closures on a ring; the single tree for bushings and for one unit, where cutting
    saves no SAP work and the extra floating post costs ~15 % per step (analyses/bench_deploy.py)."""
    return "forest" if closure == "constraint" and (mech is None or mech.n_units > 1) else "single"


def tree_for(mech: Mechanism, closure: str, tree: SpanningTree | str | None) -> SpanningTree:
    """The decomposition: given, named (``TREES``), or the closure flavour's default."""
    if isinstance(tree, SpanningTree):
        return tree
    name = default_tree(closure, mech) if tree is None else tree
    if name not in TREES:
        raise InputError("tree", f"unknown tree decomposition '{name}' (known: {', '.join(TREES)})")
    return decompose(mech, name)


def generate_sdf(
    mech: Mechanism,
    closure: str = "constraint",
    stiffness: ClosureStiffness | None = None,
    tree: SpanningTree | str | None = None,
    visual_radius: float = 0.0,
) -> str:
    """Return SDFormat 1.9 text for the mechanism in its deployed reference configuration.

    ``visual_radius``: draw every tube at least this thick (a recording of a 25 m ring shows its 20 mm tubes as
    hairs); only the <visual> changes, mass and inertia keep the true radius.

    ``tree``: a decomposition, its name (``forest`` | ``single``) or None for the flavour's default.
    Roots of floating trees get no joint (a parser makes them free bodies). The structural (modal)
    model's SDF is `tsdtm_drake.structure.sdf.structure_sdf`.
    """
    if closure not in CLOSURES:
        raise InputError("closure", f"unknown closure flavour '{closure}' (known: {', '.join(CLOSURES)})")
    tree = tree_for(mech, closure, tree)
    stiffness = ClosureStiffness.default() if stiffness is None else stiffness
    ref = mech.poses(1.0)
    out: list[str] = [
        '<?xml version="1.0"?>',
        "<!-- generated by tsdtm_drake.sdf; do not edit -->",
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'<model name="{model_name(mech)}">',
    ]
    for name, b in mech.bodies.items():
        pose = ref[name]
        drawn = max(b.radius, float(visual_radius))
        group = mech.unit.active_links[b.link]["group"] if b.kind == "link" else b.kind
        out.append(f'  <link name="{name}">')
        out.append(f"    <pose>{pose_text(pose.R, pose.p)}</pose>")
        out.append(f"    {inertial_text(b.mass, b.com, b.inertia)}")
        if b.kind == "link":
            vis_pose = f"{fmt(b.length / 2)} 0 0 0 {fmt(math.pi / 2)} 0"
            geom = f"<cylinder><radius>{drawn:.6g}</radius><length>{fmt(b.length)}</length></cylinder>"
        elif b.kind == "post":
            vis_pose = f"0 0 {fmt(b.com[2])} 0 0 0"
            geom = f"<cylinder><radius>{drawn:.6g}</radius><length>{fmt(b.length)}</length></cylinder>"
        else:
            vis_pose = "0 0 0 0 0 0"
            geom = f"<cylinder><radius>{drawn:.6g}</radius><length>{fmt(b.length)}</length></cylinder>"
        out.append(f'    <visual name="v"><pose>{vis_pose}</pose><geometry>{geom}</geometry>'
                   f"<material><diffuse>{COLOURS[group]}</diffuse></material></visual>")
        out.append("  </link>")
    out.append(f'  <joint name="weld_base" type="fixed"><parent>world</parent><child>{mech.base_body}</child></joint>')
    for j in tree.joints:
        pin = j.pin
        if pin.kind == "revolute":
            p_c = mech.local_point(pin, j.child)
            out.append(f'  <joint name="j_{j.child}" type="revolute"><parent>{j.parent}</parent><child>{j.child}</child>'
                       f'<pose relative_to="{j.child}">{fmt(p_c)} 0 0 0</pose>'
                       f'<axis><xyz expressed_in="__model__">{fmt(pin.axis)}</xyz></axis></joint>')
        else:
            out.append(f'  <joint name="j_{j.child}" type="prismatic"><parent>{j.parent}</parent><child>{j.child}</child>'
                       f'<axis><xyz expressed_in="__model__">{fmt(pin.axis)}</xyz></axis></joint>')
    half = mech.pin_length / 2
    for c in tree.closures:
        pin = c.pin
        pa, pb = mech.local_point(pin, c.body_a), mech.local_point(pin, c.body_b)
        na, nb = ref[c.body_a].R.T @ pin.axis, ref[c.body_b].R.T @ pin.axis
        tag = f"{pin.name}_{c.body_a}_{c.body_b}"
        if closure == "constraint":
            for sgn in (-1.0, 1.0):
                out.append("  <drake:ball_constraint>"
                           f"<drake:ball_constraint_body_A>{c.body_a}</drake:ball_constraint_body_A>"
                           f"<drake:ball_constraint_body_B>{c.body_b}</drake:ball_constraint_body_B>"
                           f"<drake:ball_constraint_p_AP>{fmt(pa + sgn * half * na)}</drake:ball_constraint_p_AP>"
                           f"<drake:ball_constraint_p_BQ>{fmt(pb + sgn * half * nb)}</drake:ball_constraint_p_BQ>"
                           "</drake:ball_constraint>")
        else:
            Ra, Rb = _frame_z_along(na), _frame_z_along(nb)
            # the C frame must coincide with A in the reference, so express A's axes in B
            Rb = ref[c.body_b].R.T @ ref[c.body_a].R @ Ra
            out.append(f'  <frame name="{tag}_A" attached_to="{c.body_a}"><pose relative_to="{c.body_a}">{pose_text(Ra, pa)}</pose></frame>')
            out.append(f'  <frame name="{tag}_C" attached_to="{c.body_b}"><pose relative_to="{c.body_b}">{pose_text(Rb, pb)}</pose></frame>')
            kf, kt, td = stiffness.force, stiffness.torque, stiffness.damping_time
            out.append("  <drake:linear_bushing_rpy>"
                       f"<drake:bushing_frameA>{tag}_A</drake:bushing_frameA>"
                       f"<drake:bushing_frameC>{tag}_C</drake:bushing_frameC>"
                       f"<drake:bushing_torque_stiffness>{kt:.6g} {kt:.6g} 0</drake:bushing_torque_stiffness>"
                       f"<drake:bushing_torque_damping>{kt * td:.6g} {kt * td:.6g} 0</drake:bushing_torque_damping>"
                       f"<drake:bushing_force_stiffness>{kf:.6g} {kf:.6g} {kf:.6g}</drake:bushing_force_stiffness>"
                       f"<drake:bushing_force_damping>{kf * td:.6g} {kf * td:.6g} {kf * td:.6g}</drake:bushing_force_damping>"
                       "</drake:linear_bushing_rpy>")
    out.append("</model>")
    out.append("</sdf>")
    return "\n".join(out) + "\n"


def inertial_text(m: float, com: np.ndarray, inertia: np.ndarray) -> str:
    scale = float(np.max(np.abs(np.diag(inertia))))  # a product of inertia below ZERO times the largest moment is noise

    def i(x: float) -> str:
        return "0" if abs(x) <= ZERO * scale else f"{x:.{SIGNIFICANT}g}"

    return (f"<inertial><pose>{fmt(com)} 0 0 0</pose><mass>{m:.{SIGNIFICANT}g}</mass><inertia>"
            f"<ixx>{i(inertia[0, 0])}</ixx><ixy>{i(inertia[0, 1])}</ixy><ixz>{i(inertia[0, 2])}</ixz>"
            f"<iyy>{i(inertia[1, 1])}</iyy><iyz>{i(inertia[1, 2])}</iyz><izz>{i(inertia[2, 2])}</izz>"
            "</inertia></inertial>")
