"""LEO thermal distortion of the deployed, latched ring (PyNite frame model of structure/fe_frame.py).

Every frame member takes a uniform temperature T; its free thermal strain alpha * (T - T_assembly)
enters as the equivalent nodal loads of an initial strain: the clamped member would carry the axial
force N0 = E A alpha dT, so its end nodes receive -N0 u (i end) and +N0 u (j end), u the member axis.
K d = F is solved on PyNite's assembled stiffness (hinge torsion springs as in the modal check), and
the member force is N = EA (elongation / L - alpha dT). Lugs, collar arms and hinge connectors
(`RIGID` members) expand with the tube's alpha too, so the ring is thermally homogeneous: a uniform
soak of a freely supported ring is then a similarity transformation (pure scaling, no stress),
which `tests/test_thermal.py` checks. The reported member force is the tubes' (a rigid member's
force is the reaction of a connector, not a tube load): a thermal load cannot stretch a tube by more
than its whole free strain, so |N| <= E A |alpha dT| for every tube, whatever the supports.

The stiffness mixes tube members with connectors `RIGID_RATIO` times stiffer, so the free block is
ill-conditioned (condition number ~2.5e12 for the 3-unit, 6 m ring): the solve's relative error is
bounded by about that times the unit round-off, `condition_number(...)` * 2^-53.

The analysis needs a ring: a design of fewer than 3 units is refused (`--units`).

Supports: "cantilever" clamps every node of the base post (the spacecraft interface); "free" is a
statically determinate 3-2-1 support on three top-ring nodes about 120 deg apart (node a: x, y, z;
node b: y, z; node c: z), which removes the six rigid-body motions and nothing else.

Top-ring nodes are the top-chord nodes A, B, E of every unit (where the reflector mesh is tied).
Their displacement d is measured relative to the best-fit circle and plane: out of plane, d_z minus
the best-fit plane a + b x + c y (rigid translation and tilt); radially, d . e_r minus the best-fit
s r + t_x cos(theta) + t_y sin(theta) (uniform scaling and in-plane translation); the scaling s
times the mean top-ring radius is the radius change of the best-fit circle.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from functools import cache
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from Pynite import Analysis as _pn_analysis
from Pynite import FEModel3D

from tsdtm_drake.config import Material, TubeSection, data_root, load_structure
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.structure.fe_frame import MASS_CASE, TUBE, build_frame

BOUNDARIES = ("cantilever", "free")
TOP_NODES = ("A", "B", "E")
MIN_UNITS = 3  # a ring: three units are the fewest that close a polygon with a top ring to fit a circle through


def require_ring(mech: Mechanism) -> None:
    """Refuse a design that is not a ring (the best-fit circle of one unit's three top nodes measures nothing)."""
    if mech.n_units < MIN_UNITS:
        raise InputError("units", f"the thermal analysis needs a ring of at least {MIN_UNITS} units, got {mech.n_units}")


@cache
def load_thermal() -> dict:
    """The thermal load cases (tsdtm_drake/data/thermal.json)."""
    return json.loads((data_root() / "thermal.json").read_text(encoding="utf-8"))


def case_names() -> list[str]:
    return list(load_thermal()["cases"])


@dataclass(frozen=True)
class ThermalResult:
    material: str
    case: str
    boundary: str
    delta_t_K: float | dict[str, float]
    radius_change_m: float
    rms_radial_m: float
    max_radial_m: float
    rms_out_of_plane_m: float
    max_out_of_plane_m: float
    max_member_force_N: float  # |N| over the tube members, after subtracting the initial strain
    max_reaction_N: float
    n_top_nodes: int
    mean_radius_m: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class ThermalSolution:
    """Everything a figure needs: undeformed top-ring points and their displacements, all node displacements."""

    result: ThermalResult
    top_points: np.ndarray  # (n, 3) undeformed, centred ring frame
    top_displacements: np.ndarray  # (n, 3)
    node_points: dict[str, np.ndarray]
    node_displacements: dict[str, np.ndarray]
    members: list[tuple[str, str]]  # (i node, j node) of every member, for drawing


def member_temperatures(model: FEModel3D, case: str, assembly_c: float) -> dict[str, float]:
    """Temperature change (K) of every member for a load case of thermal.json."""
    cfg = load_thermal()["cases"]
    if case not in cfg:
        raise InputError("case", f"unknown thermal case '{case}' (known: {', '.join(cfg)})")
    c = cfg[case]
    if c["kind"] == "uniform":
        return {name: c["T_C"] - assembly_c for name in model.members}
    sun = np.asarray(c["sun_direction"], float)
    out = {}
    for name, m in model.members.items():
        mid = 0.5 * np.array([m.i_node.X + m.j_node.X, m.i_node.Y + m.j_node.Y, m.i_node.Z + m.j_node.Z])
        out[name] = (c["sun_C"] if float(mid[:2] @ sun[:2]) > 0 else c["shadow_C"]) - assembly_c
    return out


def _axis(m) -> tuple[np.ndarray, float]:
    v = np.array([m.j_node.X - m.i_node.X, m.j_node.Y - m.i_node.Y, m.j_node.Z - m.i_node.Z])
    length = float(np.linalg.norm(v))
    return v / length, length


def assembled_stiffness(model: FEModel3D) -> sp.csr_matrix:
    """PyNite's global stiffness, all DoFs (supports are applied by the caller); numbers the nodes."""
    _pn_analysis._prepare_model(model)
    return model.Ke(MASS_CASE, check_stability=False, sparse=True).tocsr()


def split_dofs(model: FEModel3D, fixed: dict[str, tuple[int, ...]], n: int) -> tuple[list[int], np.ndarray]:
    """The fixed DoF indices (sorted) and the free ones, for node name -> fixed DoFs (0..5 = DX DY DZ RX RY RZ)."""
    dof_fixed = sorted(6 * model.nodes[nd].ID + i for nd, dofs in fixed.items() for i in dofs)
    return dof_fixed, np.setdiff1d(np.arange(n), dof_fixed)


def solve_initial_strain(model: FEModel3D, strain: dict[str, float], fixed: dict[str, tuple[int, ...]],
                         k: sp.csr_matrix | None = None) -> dict[str, Any]:
    """Static solve of K d = F for member initial axial strains (name -> strain) and the given fixed DoFs.

    fixed: node name -> DoF indices (0..5 = DX DY DZ RX RY RZ). Returns node displacements (6-vectors),
    member forces N = EA (elongation/L - strain) and the support reactions. `k`: from assembled_stiffness(model).
    """
    k = assembled_stiffness(model) if k is None else k
    n = k.shape[0]
    f = np.zeros(n)
    for name, eps in strain.items():
        m = model.members[name]
        u, _ = _axis(m)
        n0 = m.material.E * m.section.A * eps
        f[6 * m.i_node.ID: 6 * m.i_node.ID + 3] -= n0 * u
        f[6 * m.j_node.ID: 6 * m.j_node.ID + 3] += n0 * u
    dof_fixed, free = split_dofs(model, fixed, n)
    d = np.zeros(n)
    kff = k[free][:, free].tocsc()
    d[free] = sla.spsolve(kff, f[free])
    if not np.all(np.isfinite(d)):
        raise RuntimeError("thermal static solve failed (singular stiffness: the supports leave a mechanism)")
    reactions = k @ d - f
    forces = {}
    for name, eps in strain.items():
        m = model.members[name]
        u, length = _axis(m)
        elong = float(u @ (d[6 * m.j_node.ID: 6 * m.j_node.ID + 3] - d[6 * m.i_node.ID: 6 * m.i_node.ID + 3]))
        forces[name] = m.material.E * m.section.A * (elong / length - eps)
    disp = {nd: d[6 * node.ID: 6 * node.ID + 6].copy() for nd, node in model.nodes.items()}
    return {"displacements": disp, "member_forces": forces, "reactions": reactions[dof_fixed] if dof_fixed else np.zeros(0),
            "residual": float(np.linalg.norm(sp.csr_matrix(kff) @ d[free] - f[free]))}


def top_ring_nodes(mech: Mechanism, model: FEModel3D) -> list[str]:
    """FE node of every unit's top-chord nodes A, B, E (one per distinct point)."""
    out, seen = [], set()
    for name, nd in model.nodes.items():
        head = name.split("|")[0]
        parts = head.split("_")
        if len(parts) == 2 and parts[0].startswith("u") and parts[1] in TOP_NODES and "#" not in name and not name.endswith("|x"):
            key = (round(nd.X, 9), round(nd.Y, 9), round(nd.Z, 9))
            if key not in seen:
                seen.add(key)
                out.append(name)
    if len(out) < 3:
        raise InputError("units", "the thermal analysis needs a ring (units >= 3): fewer than three top-ring nodes")
    return out


def three_two_one(model: FEModel3D, top: list[str]) -> dict[str, tuple[int, ...]]:
    """Statically determinate 3-2-1 support on three top-ring nodes about 120 deg apart."""
    pts = np.array([[model.nodes[n].X, model.nodes[n].Y, model.nodes[n].Z] for n in top])
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    a = 0
    b = int(np.argmin(np.abs(np.angle(np.exp(1j * (ang - ang[a] - 2 * np.pi / 3))))))
    c = int(np.argmin(np.abs(np.angle(np.exp(1j * (ang - ang[a] + 2 * np.pi / 3))))))
    if abs(pts[b, 0] - pts[a, 0]) < 1e-6 * np.ptp(pts[:, 0]):  # node b fixes y, z: needs a-b not along y
        b, c = c, b
    return {top[a]: (0, 1, 2), top[b]: (1, 2), top[c]: (2,)}


def fit_distortion(points: np.ndarray, disp: np.ndarray) -> dict[str, float]:
    """Radial and out-of-plane displacement of ring points relative to the best-fit circle and plane."""
    return fit_residuals(points, disp)[0]


def fit_residuals(points: np.ndarray, disp: np.ndarray) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """fit_distortion's numbers and the per-point radial and out-of-plane residuals (m)."""
    centre = points[:, :2].mean(axis=0)
    rel = points[:, :2] - centre
    r = np.linalg.norm(rel, axis=1)
    er = rel / r[:, None]
    ur = np.einsum("ij,ij->i", disp[:, :2], er)
    a_r = np.column_stack([r, er[:, 0], er[:, 1]])  # scaling, in-plane translation
    cr, *_ = np.linalg.lstsq(a_r, ur, rcond=None)
    res_r = ur - a_r @ cr
    a_z = np.column_stack([np.ones(len(points)), points[:, 0], points[:, 1]])  # translation, tilt
    cz, *_ = np.linalg.lstsq(a_z, disp[:, 2], rcond=None)
    res_z = disp[:, 2] - a_z @ cz
    return {"radius_change_m": float(cr[0] * r.mean()), "rms_radial_m": float(np.sqrt(np.mean(res_r**2))),
            "max_radial_m": float(np.max(np.abs(res_r))), "rms_out_of_plane_m": float(np.sqrt(np.mean(res_z**2))),
            "max_out_of_plane_m": float(np.max(np.abs(res_z))), "mean_radius_m": float(r.mean())}, res_r, res_z


class ThermalModel:
    """The ring's frame model and stiffness, built once; `solve` runs one load case on one support."""

    def __init__(self, mech: Mechanism, elements_per_segment: int | None = None, hinge_stiffness: float | None = None) -> None:
        require_ring(mech)
        mech.mat.require("cte", "youngs_modulus", "poisson_ratio", "density")
        self.mech, self.cfg = mech, load_thermal()
        ne = int(self.cfg["elements_per_segment"] if elements_per_segment is None else elements_per_segment)
        kh = float(load_structure()["hinge_torsion_Nm_per_rad"]) if hinge_stiffness is None else hinge_stiffness
        # boundary="cantilever" only to learn the base-post nodes; solves apply their own supports to the full K
        self.model, info = build_frame(mech, hinge_stiffness=kh, boundary="cantilever", elements_per_segment=ne)
        self.base_nodes = list(info["supported_nodes"])
        self.top = top_ring_nodes(mech, self.model)
        self.k = assembled_stiffness(self.model)

    def supports(self, boundary: str = "free") -> dict[str, tuple[int, ...]]:
        """Node name -> fixed DoFs for a boundary: the 3-2-1 support ("free") or the clamped base post."""
        if boundary not in BOUNDARIES:
            raise InputError("boundary", f"must be one of {', '.join(BOUNDARIES)}, got '{boundary}'")
        return three_two_one(self.model, self.top) if boundary == "free" else {n: tuple(range(6)) for n in self.base_nodes}

    def condition_number(self, boundary: str = "free") -> float:
        """1-norm condition number of the supported stiffness (dense: for checks, ~1 s on a 3-unit ring)."""
        _, free = split_dofs(self.model, self.supports(boundary), self.k.shape[0])
        return float(np.linalg.cond(self.k[free][:, free].toarray(), 1))

    def tube_members(self) -> list[str]:
        return [name for name, m in self.model.members.items() if m.section.name == TUBE]

    def solve(self, case: str = "soak-cold", boundary: str = "free") -> ThermalSolution:
        model, top, cfg, mat = self.model, self.top, self.cfg, self.mech.mat
        fixed = self.supports(boundary)
        dts = member_temperatures(model, case, float(cfg["assembly_C"]))
        sol = solve_initial_strain(model, {m: mat.cte * dt for m, dt in dts.items()}, fixed, self.k)
        pts = np.array([[model.nodes[n].X, model.nodes[n].Y, model.nodes[n].Z] for n in top])
        disp = np.array([sol["displacements"][n][:3] for n in top])
        c = cfg["cases"][case]
        delta: float | dict[str, float] = (c["T_C"] - cfg["assembly_C"]) if c["kind"] == "uniform" else {
            "sun": c["sun_C"] - cfg["assembly_C"], "shadow": c["shadow_C"] - cfg["assembly_C"]}
        res = ThermalResult(material=mat.name, case=case, boundary=boundary, delta_t_K=delta,
                            max_member_force_N=float(max(abs(sol["member_forces"][m]) for m in self.tube_members())),
                            max_reaction_N=float(np.max(np.abs(sol["reactions"]))) if len(sol["reactions"]) else 0.0,
                            n_top_nodes=len(top), **fit_distortion(pts, disp))
        nodes = {n: np.array([nd.X, nd.Y, nd.Z]) for n, nd in model.nodes.items()}
        members = [(m.i_node.name, m.j_node.name) for m in model.members.values()]
        return ThermalSolution(res, pts, disp, nodes, {n: v[:3] for n, v in sol["displacements"].items()}, members)


def thermal_distortion(mech: Mechanism, case: str = "soak-cold", boundary: str = "free", elements_per_segment: int | None = None,
                       hinge_stiffness: float | None = None) -> ThermalSolution:
    """Statically solved thermal distortion of the deployed ring for one load case (module docstring)."""
    if boundary not in BOUNDARIES:  # before the model is built
        raise InputError("boundary", f"must be one of {', '.join(BOUNDARIES)}, got '{boundary}'")
    if case not in load_thermal()["cases"]:
        raise InputError("case", f"unknown thermal case '{case}' (known: {', '.join(case_names())})")
    require_ring(mech)
    return ThermalModel(mech, elements_per_segment, hinge_stiffness).solve(case, boundary)


def free_tube_growth(mat: Material, sec: TubeSection, length: float, delta_t: float, elements: int = 4) -> dict[str, float]:
    """A straight tube, clamped at one end only, under a uniform dT: tip growth and the largest member force."""
    mat.require("cte", "youngs_modulus", "poisson_ratio")
    if not (length > 0 and elements >= 1):
        raise InputError("length", "need length > 0 and elements >= 1")
    model = FEModel3D()
    model.add_material("m", mat.youngs_modulus, mat.shear_modulus, mat.poisson_ratio, mat.density or 0.0)
    model.add_section("s", sec.area, sec.second_moment, sec.second_moment, sec.polar_moment)
    direction = np.array([1.0, 2.0, 2.0]) / 3.0  # a skew axis, so that no global-axis coincidence hides an error
    for i in range(elements + 1):
        model.add_node(f"n{i}", *(direction * length * i / elements))
    for i in range(elements):
        model.add_member(f"m{i}", f"n{i}", f"n{i + 1}", "m", "s")
    model.add_load_combo(MASS_CASE, {MASS_CASE: 1.0})
    sol = solve_initial_strain(model, {f"m{i}": mat.cte * delta_t for i in range(elements)}, {"n0": tuple(range(6))})
    tip = sol["displacements"][f"n{elements}"][:3]
    return {"growth_m": float(tip @ direction), "lateral_m": float(np.linalg.norm(tip - (tip @ direction) * direction)),
            "expected_m": mat.cte * delta_t * length, "max_member_force_N": float(max(abs(v) for v in sol["member_forces"].values())),
            "max_reaction_N": float(np.max(np.abs(sol["reactions"])))}


def similarity_fit(sol: ThermalSolution) -> tuple[float, float]:
    """Fit every node displacement with a rigid motion plus a uniform scaling, d = t + w x p + s p.

    Returns (s, largest residual / (|s| * ring size)): a homogeneous ring under a uniform soak on a
    determinate support has s = alpha dT and a residual at round-off.
    """
    pts = np.array(list(sol.node_points.values()))
    d = np.array([sol.node_displacements[n] for n in sol.node_points])
    n = len(pts)
    a = np.zeros((3 * n, 7))
    for k in range(3):
        a[k::3, k] = 1.0  # translation
    x, y, z = pts.T
    # w x p = (wy z - wz y, wz x - wx z, wx y - wy x)
    a[0::3, 4], a[0::3, 5] = z, -y
    a[1::3, 3], a[1::3, 5] = -z, x
    a[2::3, 3], a[2::3, 4] = y, -x
    a[0::3, 6], a[1::3, 6], a[2::3, 6] = x, y, z
    c, *_ = np.linalg.lstsq(a, d.ravel(), rcond=None)
    res = d.ravel() - a @ c
    return float(c[6]), float(np.max(np.abs(res)) / (abs(c[6]) * np.ptp(x)))
