"""Member sizing of the structural model as an affine map: K and M linear in per-group section constants.

The structural model (structure/elements.py) joins rigid bodies by linear bushings. At the deployed,
unloaded state every bushing is a set of six uncoupled springs (three rotations, three translations
about its frame axes), so

    K = G^T diag(k) G,   k = k0 + B c,        M = M0 + sum_j c_j M_j,

where a row of G maps the free bodies' velocities [w_W, v_W] (about each body origin, world frame,
the Drake floating-joint convention) to one spring's deflection, k0 holds the joints (hinges,
collar slides, the "rigid" shear terms of beam couplings) and B maps the per-group constants
c = (EA, EI, GJ) of each member group to the beam springs (EA/l, EI/l, GJ/l). M is the
block-diagonal spatial inertia of the bodies; a tube piece of length l contributes rho A (mass
l, its centre and the l^2/12 term) and rho I (the section's rotational inertia: A (ro^2 + ri^2) = 4 I),
so M is linear in (rho A, rho I) per group; hinge masses and collars are fixed (M0).

A sizing change is a vector product and one sparse product (no plant rebuild), and because dk/dc = B,
the eigenvalue sensitivity is exact and cheap:

    d lambda / d c_K = B^T (G phi)^2,   d lambda / d c_M,j = -lambda phi^T M_j phi   (phi^T M phi = 1).

The tests compare K and M with the Drake plant's (AutoDiff K, CalcSpatialInertia M) and the
gradients with central differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from tsdtm_drake.config import Material, Topology
from tsdtm_drake.errors import InputError
from tsdtm_drake.structure.elements import Structure
from tsdtm_drake.structure.modal import N_RIGID, solve_eigen

K_CONSTANTS = ("EA", "EI", "GJ")
M_CONSTANTS = ("rhoA", "rhoI")
CLUSTER_RTOL = 1e-5  # eigenvalues closer than this (relative) are one repeated eigenvalue
POST_GROUP = "post"  # the posts' group (structure/elements.py builds every post as it)


def sized_groups(topology: Topology) -> tuple[str, ...]:
    """The member groups a family sizes, in design-vector order: its unit file's family.optimizer.groups (data/units/*.json).

    A link belongs to the group its `links` entry names, the posts to POST_GROUP; every group named must have members."""
    block = topology.get("family", {}).get("optimizer", {}).get("groups")
    if not block:
        raise InputError("family", f"'{topology.name}': the unit file has no family.optimizer.groups block (the groups it sizes)")
    groups = tuple(g for g in block if not g.startswith("_"))
    known = {link["group"] for link in topology["links"].values() if not link.get("closure_only")} | {POST_GROUP}
    unknown = [g for g in groups if g not in known]
    if unknown or len(set(groups)) != len(groups):
        raise InputError("family", f"'{topology.name}': family.optimizer.groups names {', '.join(unknown) or 'a group twice'}, "
                         f"not one of its link groups or '{POST_GROUP}' ({', '.join(sorted(known))})")
    return groups


def __getattr__(name: str):
    """SIZED_GROUPS: the default family's groups (defaults.json's topology), read from its unit file when first asked for."""
    if name == "SIZED_GROUPS":
        from tsdtm_drake.config import load_catalog

        cat = load_catalog()
        return sized_groups(cat.topology(cat.defaults.topology))
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def tube_section(od: np.ndarray, wall: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, I, dA/d(od, wall), dI/d(od, wall)) of thin-or-thick circular tubes (arrays of groups)."""
    od, wall = np.asarray(od, float), np.asarray(wall, float)
    di = od - 2 * wall
    area = math.pi * wall * (od - wall)
    inertia = math.pi / 64 * (od**4 - di**4)
    d_area = np.stack([math.pi * wall, math.pi * (od - 2 * wall)], axis=-1)
    d_inertia = np.stack([math.pi / 16 * (od**3 - di**3), math.pi / 8 * di**3], axis=-1)
    return area, inertia, d_area, d_inertia


def _spatial_inertia_many(m: np.ndarray, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """(n, 6, 6) spatial inertias about the frame origins, [w, v] order (Drake's SpatialInertia.CopyToFullMatrix6)."""
    n = len(m)
    sk = np.zeros((n, 3, 3))
    sk[:, 0, 1], sk[:, 0, 2], sk[:, 1, 2] = -com[:, 2], com[:, 1], -com[:, 0]
    sk -= np.transpose(sk, (0, 2, 1))
    out = np.zeros((n, 6, 6))
    cc = np.einsum("si,si->s", com, com)
    out[:, :3, :3] = inertia_com + m[:, None, None] * (cc[:, None, None] * np.eye(3)[None] - np.einsum("si,sj->sij", com, com))
    out[:, :3, 3:] = m[:, None, None] * sk
    out[:, 3:, :3] = -m[:, None, None] * sk
    out[:, 3:, 3:] = m[:, None, None] * np.eye(3)[None]
    return out


@dataclass
class AffineStructure:
    """K and M of one geometry as affine functions of the per-group constants (module docstring)."""

    structure: Structure
    free: list[str]  # body order: body i has velocities 6 i .. 6 i + 5
    G: sp.csr_matrix  # springs x dofs
    k0: np.ndarray  # springs
    B: sp.csr_matrix  # springs x (3 groups): columns (EA, EI, GJ) per group
    M0: sp.csr_matrix
    Mj: list[sp.csr_matrix]  # (rhoA, rhoI) per group
    spring_coupling: np.ndarray  # coupling index of each spring
    spring_direction: np.ndarray  # 0-2 rotations, 3-5 translations (bushing frame axes)
    group_length: np.ndarray  # total tube length per sized group (welded tubes included), m
    group_max_length: np.ndarray  # longest single member per group, m
    fixed_mass: float  # hinge nodes, collars
    groups: tuple[str, ...]  # the sized groups (sized_groups), in the order of the constants
    # bodies welded to the world (no DoF, so not in M) of a sized group: name -> (group index, fixed part, per unit rho A,
    # per unit rho I) of their spatial inertia, as the free bodies' blocks of M (for `resized_structure`)
    welded_inertia: dict[str, tuple[int, np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def boundary(self) -> str:
        return self.structure.boundary

    @property
    def n_dof(self) -> int:
        return 6 * len(self.free)

    def stiffness(self, ck: np.ndarray) -> sp.csr_matrix:
        k = self.k0 + self.B @ ck
        return (self.G.T @ sp.diags(k) @ self.G).tocsr()

    def mass(self, cm: np.ndarray) -> sp.csr_matrix:
        out = self.M0.copy()
        for c, mj in zip(cm, self.Mj, strict=True):
            out = out + c * mj
        return out.tocsr()

    def total_mass(self, rho_a: np.ndarray) -> float:
        return self.fixed_mass + float(np.asarray(rho_a) @ self.group_length)

    @cached_property
    def beam_axial(self) -> dict[str, np.ndarray]:
        """Spring indices of the axial (EA) beam springs per sized group."""
        out = {}
        for gi, g in enumerate(self.groups):
            col = self.B[:, 3 * gi].tocoo()
            out[g] = col.row[col.data != 0]
        return out


def affine_structure(st: Structure, groups: tuple[str, ...] | None = None) -> AffineStructure:
    """Decompose a built Structure (one uniform material and section) into the affine pieces of `groups` (None: its
    family's, sized_groups).

    `group_max_length` is the longest column per group: a body's length, or for the `telescoping` links of a unit (a
    sleeve and a rod locked at their slide) their lengths summed, the column pin to pin."""
    mat, sec = st.mat, st.sec
    if mat is None or sec is None:
        raise InputError("structure", "needs the material and section it was built with")
    if groups is None:
        if st.mech is None:
            raise InputError("groups", "a structure without a mechanism needs its groups named")
        groups = sized_groups(st.mech.unit.topo)
    free = [n for n in st.segments if n not in st.welded]
    index = {n: i for i, n in enumerate(free)}
    ea0, ei0, gj0 = mat.youngs_modulus * sec.area, mat.youngs_modulus * sec.second_moment, mat.shear_modulus * sec.polar_moment
    ng = len(groups)
    cs = st.couplings
    nc = len(cs)
    rot = np.array([c.R for c in cs]).reshape(nc, 3, 3)
    axes = np.transpose(rot, (0, 2, 1))  # (coupling, spring direction, world components)
    pts = np.array([c.p for c in cs]).reshape(nc, 3)
    ks = np.array([np.r_[c.torque_stiffness, c.force_stiffness] for c in cs], float).reshape(nc, 6)
    rows, cols, vals = [], [], []  # G: spring 6 c + d, rows [w, v] of each free body it joins
    for side, sign in ((0, -1.0), (1, 1.0)):
        names = [c.body_b if side else c.body_a for c in cs]
        idx = np.array([index.get(n, -1) for n in names])
        origin = np.array([st.segments[n].pose.p for n in names]).reshape(nc, 3)
        r = pts - origin
        g = np.zeros((nc, 6, 6))
        g[:, :3, :3] = axes
        g[:, 3:, :3] = np.cross(r[:, None, :], axes)
        g[:, 3:, 3:] = axes
        keep = idx >= 0
        ci = np.flatnonzero(keep)
        rows.append(np.repeat(6 * ci[:, None] + np.arange(6)[None, :], 6, axis=1).ravel())
        cols.append(np.tile(6 * idx[keep][:, None] + np.arange(6)[None, :], (1, 6)).ravel())
        vals.append(sign * g[keep].ravel())
    s = 6 * nc
    n = 6 * len(free)
    G = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(s, n))
    # beam couplings: (GJ/l, EI/l, EI/l) torque and EA/l axial force are the group constants; their shear terms stay joints
    k0 = ks.ravel().copy()
    brow, bcol, bval = [], [], []
    which = {0: (2, gj0), 1: (1, ei0), 2: (1, ei0), 3: (0, ea0)}
    for ci_, c in enumerate(cs):
        if c.kind != "beam" or st.segments[c.body_a].group not in groups:
            continue
        gi = groups.index(st.segments[c.body_a].group)
        for d, (const, base) in which.items():
            brow.append(6 * ci_ + d)
            bcol.append(3 * gi + const)
            bval.append(ks[ci_, d] / base)  # 1 / l
            k0[6 * ci_ + d] = 0.0
    B = sp.csr_matrix((bval, (brow, bcol)), shape=(s, 3 * ng))
    s_c, s_d = np.repeat(np.arange(nc), 6), np.tile(np.arange(6), nc)

    # Mass: the tube part of each body from the section, the rest (hinge nodes, collars) fixed.
    rho_a0, rho_i0 = mat.density * sec.area, mat.density * sec.second_moment
    segs = list(st.segments.values())
    ns = len(segs)
    rw = np.array([g.pose.R for g in segs]).reshape(ns, 3, 3)
    mass = np.array([g.mass for g in segs])
    com = np.einsum("sij,sj->si", rw, np.array([g.com for g in segs]).reshape(ns, 3))
    inertia = rw @ np.array([g.inertia for g in segs]).reshape(ns, 3, 3) @ np.transpose(rw, (0, 2, 1))
    m_full = _spatial_inertia_many(mass, com, inertia)
    gidx = np.array([groups.index(g.group) if g.group in groups else -1 for g in segs])
    fidx = np.array([index.get(g.name, -1) for g in segs])
    ell = np.array([g.length for g in segs])
    axis = np.array([g.axis for g in segs])
    sized = gidx >= 0
    onehot = np.zeros((ns, 3))
    onehot[np.arange(ns), axis] = 1.0
    e = onehot * np.where(np.array([g.group == POST_GROUP for g in segs]), -1.0, 1.0)[:, None]  # posts run down from their hinge (add_tube)

    def rot(d: np.ndarray) -> np.ndarray:  # R diag(d) R^T per body
        return rw @ (d[:, :, None] * np.eye(3)[None]) @ np.transpose(rw, (0, 2, 1))

    s_a = _spatial_inertia_many(ell, np.einsum("sij,sj->si", rw, 0.5 * ell[:, None] * e), rot((ell**3 / 12)[:, None] * (1 - onehot)))
    s_i = np.zeros((ns, 6, 6))
    s_i[:, :3, :3] = rot(ell[:, None] * (1 + onehot))  # per unit rho I: axial 2 I l, transverse I l
    rest = m_full - np.where(sized[:, None, None], rho_a0 * s_a + rho_i0 * s_i, 0.0)
    group_length = np.bincount(gidx[sized], weights=ell[sized], minlength=ng).astype(float)
    group_max = np.zeros(ng)
    free_mask = fidx >= 0
    blocks0 = (fidx[free_mask], rest[free_mask])
    blocks_j = []
    for gi in range(ng):
        sel = free_mask & (gidx == gi)
        blocks_j += [(fidx[sel], s_a[sel]), (fidx[sel], s_i[sel])]
    telescoped: dict[tuple[object, str], float] = {}  # (unit, group) -> summed length of its telescoping links
    for b in (st.mech.bodies.values() if st.mech is not None else []):
        if b.kind == "link":
            link = st.mech.unit.active_links[b.link]
            g = link["group"]
        elif b.kind == "post":
            link, g = {}, POST_GROUP
        else:
            continue
        if g not in groups:
            continue
        gi = groups.index(g)
        if link.get("telescoping"):
            key = (b.unit, g)
            telescoped[key] = telescoped.get(key, 0.0) + b.length
            group_max[gi] = max(group_max[gi], telescoped[key])
        else:
            group_max[gi] = max(group_max[gi], b.length)
    if st.mech is None:  # a lone tube: its length is its own group's
        group_max = np.where(group_length > 0, group_length, 0.0)
    total = sum(seg.mass for seg in st.segments.values() if seg.name != "spacecraft")
    fixed = total - rho_a0 * float(group_length.sum())

    def assemble(blocks: tuple[np.ndarray, np.ndarray]) -> sp.csr_matrix:
        idx, val = blocks
        d = np.arange(6)
        r = (6 * idx[:, None, None] + d[None, :, None]).repeat(6, axis=2)
        c = (6 * idx[:, None, None] + d[None, None, :]).repeat(6, axis=1)
        return sp.csr_matrix((val.ravel(), (r.ravel(), c.ravel())), shape=(n, n))

    welded = {segs[i].name: (int(gidx[i]), rest[i], s_a[i], s_i[i]) for i in np.flatnonzero(sized & ~free_mask)}
    return AffineStructure(st, free, G, k0, B, assemble(blocks0), [assemble(b) for b in blocks_j], s_c, s_d, group_length, group_max, fixed,
                           tuple(groups), welded)


# ---- constants of a sizing and their derivatives ---------------------------------------------
@dataclass(frozen=True)
class GroupSizing:
    """Outer diameter and wall (m) per sized group, one material."""

    od: np.ndarray
    wall: np.ndarray
    material: Material

    def __post_init__(self) -> None:
        od, wall = np.asarray(self.od, float), np.asarray(self.wall, float)
        if od.ndim != 1 or wall.shape != od.shape:
            raise InputError("sizing", "needs one outer diameter and one wall per group")
        if not (np.all(od > 0) and np.all(wall > 0) and np.all(2 * wall <= od)):
            raise InputError("sizing", "need 0 < wall <= OD / 2 in every group")

    @classmethod
    def uniform(cls, od: float, wall: float, material: Material, n: int | None = None) -> GroupSizing:
        """One tube in every group: n groups (None: the default family's, SIZED_GROUPS)."""
        n = len(__getattr__("SIZED_GROUPS")) if n is None else n
        return cls(np.full(n, od), np.full(n, wall), material)

    @property
    def x(self) -> np.ndarray:
        """Design vector [od_1, wall_1, od_2, wall_2, ...]."""
        return np.column_stack([self.od, self.wall]).ravel()

    def with_x(self, x: np.ndarray) -> GroupSizing:
        x = np.asarray(x, float).reshape(-1, 2)
        return GroupSizing(x[:, 0], x[:, 1], self.material)

    def constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(cK, cM, dcK/dx, dcM/dx): cK = (EA, EI, GJ) per group, cM = (rho A, rho I) per group, x as in `x`."""
        mat = self.material
        a, i, da, di = tube_section(self.od, self.wall)
        e, g, rho = mat.youngs_modulus, mat.shear_modulus, mat.density
        ng = len(self.od)
        ck = np.column_stack([e * a, e * i, g * 2 * i]).ravel()
        cm = np.column_stack([rho * a, rho * i]).ravel()
        dck, dcm = np.zeros((3 * ng, 2 * ng)), np.zeros((2 * ng, 2 * ng))
        for gi in range(ng):
            sl = slice(2 * gi, 2 * gi + 2)
            dck[3 * gi, sl] = e * da[gi]
            dck[3 * gi + 1, sl] = e * di[gi]
            dck[3 * gi + 2, sl] = 2 * g * di[gi]
            dcm[2 * gi, sl] = rho * da[gi]
            dcm[2 * gi + 1, sl] = rho * di[gi]
        return ck, cm, dck, dcm


# ---- eigenvalues and exact sensitivities -----------------------------------------------------
@dataclass
class Eigen:
    lam: np.ndarray  # lowest elastic eigenvalues (rad/s)^2
    phi: np.ndarray  # mass-normalised shapes
    grad: np.ndarray  # d lam_i / d x (n_modes x n_x)
    clusters: list[list[int]]  # indices of repeated eigenvalues
    cluster_spread: float  # largest relative anisotropy of a cluster's sensitivity matrix (0 for simple eigenvalues)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.lam, 0.0)) / (2 * math.pi)

    @property
    def frequency_grad(self) -> np.ndarray:
        """d f_i / d x (Hz per unit of x)."""
        f = self.frequencies_hz
        return self.grad / (8 * math.pi**2 * np.maximum(f, 1e-300))[:, None]


def clusters_of(lam: np.ndarray, rtol: float = CLUSTER_RTOL) -> list[list[int]]:
    out: list[list[int]] = []
    for i, v in enumerate(lam):
        if out and abs(v - lam[out[-1][-1]]) <= rtol * abs(v):
            out[-1].append(i)
        else:
            out.append([i])
    return out


def eigen(model: AffineStructure, sizing: GroupSizing, n_modes: int = 3) -> Eigen:
    """Lowest n elastic eigenpairs and d lam / d x (x = sizing.x).

    A repeated eigenvalue (the free-free ring's wave-number pairs) is not differentiable in general;
    its eigenvalues' directional derivatives are the eigenvalues of the r x r matrix
    Phi^T (dK - lam dM) Phi. Every sizing change here is the same in every unit, so it keeps the
    ring's cyclic symmetry and the pair stays a pair: that matrix is then a multiple of the
    identity and the cluster's common gradient is its trace / r. We return that and report the
    largest anisotropy found (`cluster_spread`), which the tests check is round-off.
    """
    ck, cm, dck, dcm = sizing.constants()
    k, m = model.stiffness(ck), model.mass(cm)
    extra = N_RIGID if model.boundary == "free" else 0
    n_ask = min(n_modes + 1, model.n_dof - 1 - extra)  # one more, so a pair at the end is seen whole
    lam, phi, _ = solve_eigen(k, m, n_ask, model.boundary)
    phi = phi / np.sqrt(np.einsum("ij,ij->j", phi, m @ phi))[None, :]
    groups = clusters_of(lam)
    gphi = model.G @ phi
    dlam_dck = (model.B.T @ gphi**2).T  # modes x constants (diagonal terms)
    grad = np.zeros((len(lam), dck.shape[1]))
    spread = 0.0
    for cl in groups:
        p = phi[:, cl]
        lam_c = float(np.mean(lam[cl]))
        # r x r sensitivity matrices per constant, trace / r as the cluster gradient
        gp = model.G @ p
        sk = np.einsum("si,sj,sc->cij", gp, gp, model.B.toarray()) if len(cl) > 1 else None
        sm = np.array([p.T @ (mj @ p) for mj in model.Mj])  # constants x r x r
        if sk is None:
            dk_c = dlam_dck[cl[0]]
            dm_c = sm[:, 0, 0]
            g_row = dk_c @ dck - lam_c * dm_c @ dcm
            grad[cl[0]] = g_row
            continue
        s_x = np.einsum("cij,cx->xij", sk, dck) - lam_c * np.einsum("cij,cx->xij", sm, dcm)
        tr = np.trace(s_x, axis1=1, axis2=2) / len(cl)
        aniso = s_x - tr[:, None, None] * np.eye(len(cl))[None]
        scale = np.max(np.abs(tr)) or 1.0
        spread = max(spread, float(np.max(np.abs(aniso)) / scale))
        for i in cl:
            grad[i] = tr
    keep = slice(0, n_modes)
    kept_clusters = [[i for i in cl if i < n_modes] for cl in groups]
    return Eigen(lam[keep], phi[:, keep], grad[keep], [c for c in kept_clusters if len(c) > 1], spread)



def geometry_sensitivity(e: Eigen, model: AffineStructure, plus: AffineStructure, minus: AffineStructure, h: float,
                         ck: np.ndarray, cm: np.ndarray) -> np.ndarray:
    """d lam_i along one geometry variable from the models at +h and -h (same body and spring order), no eigensolve.

    With K = G^T diag(k) G, phi^T dK phi = sum_s 2 k_s (G_s phi)(G'_s phi) + k'_s (G_s phi)^2: G' and k' by central
    differences of G and k (smooth, O(1) entries), never of K itself. K holds joint springs ~1e9 times the beam
    ones, and a rotation of the frames (the deployed angle) makes K(g) nonlinear, so a central difference of K has
    a truncation error ~k_joint h^2 that swamps lambda; the spring force k_s G_s phi is moderate, so this form does
    not. M' by central differences of M (no stiff terms). A cluster gets the trace / r of its r x r matrix, as in `eigen`.
    """
    if plus.free != model.free or minus.free != model.free or plus.G.shape != model.G.shape or minus.G.shape != model.G.shape:
        raise InputError("geometry", "the neighbouring models have another body or spring layout")
    k = model.k0 + model.B @ ck
    dk = ((plus.k0 + plus.B @ ck) - (minus.k0 + minus.B @ ck)) / (2 * h)
    dm = (plus.mass(cm) - minus.mass(cm)) / (2 * h)
    phi = e.phi
    gphi = model.G @ phi
    dgphi = (plus.G @ phi - minus.G @ phi) / (2 * h)
    out = np.zeros(len(e.lam))
    done: set[int] = set()
    for cl in e.clusters + [[i] for i in range(len(e.lam))]:
        if cl[0] in done:
            continue
        a, b, p = gphi[:, cl], dgphi[:, cl], phi[:, cl]
        s = (a * k[:, None]).T @ b
        s = s + s.T + (a * dk[:, None]).T @ a - float(np.mean(e.lam[cl])) * (p.T @ (dm @ p))
        out[cl] = np.trace(s) / len(cl)
        done.update(cl)
    return out


def resized_structure(model: AffineStructure, sizing: GroupSizing) -> Structure:
    """The Structure of `model` with per-group tube sections (for the SDF and the mode recording of an optimum).

    Exactly the affine K and M of `sizing`: every coupling's six springs are k0 + B c, every body's mass, centre and
    inertia are read back from its spatial inertia block of M(c) (a body welded to the world, such as the cantilever's
    base post, has no DoF and no block in M: its block is built the same way, `welded_inertia`); the visual radius is
    od / 2.
    """
    from dataclasses import replace

    st = model.structure
    ck, cm, _, _ = sizing.constants()
    k = (model.k0 + model.B @ ck).reshape(-1, 6)
    couplings = [replace(c, torque_stiffness=k[i, :3].copy(), force_stiffness=k[i, 3:].copy()) for i, c in enumerate(st.couplings)]
    m = model.mass(cm).tocsr()
    od = dict(zip(model.groups, sizing.od, strict=True))
    segments = {}
    index = {n: i for i, n in enumerate(model.free)}
    for name, seg in st.segments.items():
        new = seg
        blk = None
        if name in index:
            i0 = 6 * index[name]
            blk = m[i0:i0 + 6, i0:i0 + 6].toarray()
        elif name in model.welded_inertia:  # welded to the world: its own block, built as M's
            gi, rest, s_a, s_i = model.welded_inertia[name]
            blk = rest + cm[2 * gi] * s_a + cm[2 * gi + 1] * s_i
        if blk is not None:
            mass = float(blk[3, 3])
            s = blk[:3, 3:] / mass  # skew(com_W)
            com_w = np.array([s[2, 1], s[0, 2], s[1, 0]])
            i_com_w = blk[:3, :3] - mass * (float(com_w @ com_w) * np.eye(3) - np.outer(com_w, com_w))
            r = seg.pose.R
            new = replace(seg, mass=mass, com=r.T @ com_w, inertia=r.T @ i_com_w @ r)
        if seg.group in od:
            new = replace(new, radius=float(od[seg.group]) / 2)
        segments[name] = new
    return replace(st, segments=segments, couplings=couplings)  # sec stays the reference section of the affine pieces
