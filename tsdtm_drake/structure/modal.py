"""Modal analysis of the deployed ring on the Drake structural plant.

Method (why not `Linearize`): the structural plant (structure.py) has ~8.7k velocities for the
12-unit ring at k = 8; `Linearize` would build a dense 17k x 17k state matrix. Because every
segment floats and every force is a bushing, the linearisation about the deployed equilibrium
(all bushings undeflected, no gravity in orbit, slack cable) is exactly

    M(q0) dv/dt + K dq = 0,   K = -d tau / d delta,   q = q0 (+) N(q0) delta,

where tau are the plant's generalized forces of its force elements and N maps velocities to
q-rates. M is block-diagonal (one 6x6 spatial inertia per body, the plant's mass matrix for a
tree of free bodies); K is sparse (a bushing couples two bodies). K is differentiated with Drake's
AutoDiffXd plant (exact, no step size) and compressed by a distance-2 colouring of the body graph:
bodies of one colour share no neighbour, so one derivative direction serves them all (tens of
directions instead of 8.7k). Geometric stiffness vanishes because no bushing is loaded.
The tests check M against `CalcMassMatrix` and the frequencies against Drake's `Linearize`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.geometry import Cylinder
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    ForceElementIndex,
    LinearBushingRollPitchYaw,
    MultibodyForces_,
    RotationalInertia,
    SpatialInertia,
)
from scipy.spatial.transform import Rotation

from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.mechanism import BodyKey, Mechanism
from tsdtm_drake.multibody.sdf import COLOURS, model_name
from tsdtm_drake.structure.config import StructureConfig
from tsdtm_drake.structure.elements import Structure, build_structure
from tsdtm_drake.structure.sdf import bushing_frames, structure_sdf

N_RIGID = 6
RIGID_TOL_HZ = 1e-3  # a free-free mode below this is rigid-body (elastic modes of a 25 m ring start near 0.03 Hz)
DIRECTIONS = ("Tx", "Ty", "Tz", "Rx", "Ry", "Rz")


BUILDS = ("api", "sdf")


@dataclass
class StructuralPlant:
    """A finalized continuous-time plant of a Structure and the body <-> velocity bookkeeping."""

    structure: Structure
    plant: MultibodyPlant
    scene_graph: object = None
    builder: object = None

    @cached_property
    def sdf(self) -> str:
        """The SDFormat export of the same model (generated on demand: the plant is built without it)."""
        return structure_sdf(self.structure)

    @cached_property
    def free(self) -> list[str]:
        """Bodies with a floating joint, in velocity order."""
        names = [n for n in self.structure.segments if n not in self.structure.welded]
        return sorted(names, key=lambda n: self.plant.GetBodyByName(n).floating_velocities_start_in_v())

    @cached_property
    def v_start(self) -> dict[str, int]:
        return {n: self.plant.GetBodyByName(n).floating_velocities_start_in_v() for n in self.free}

    @cached_property
    def plant_ad(self):
        return self.plant.ToAutoDiffXd()

    def drop_autodiff(self) -> None:
        """Forget the AutoDiff plant (most of a model's memory); `plant_ad` builds it again if asked."""
        self.__dict__.pop("plant_ad", None)

    @property
    def nv(self) -> int:
        return self.plant.num_velocities()


def _add_structure(plant: MultibodyPlant, st: Structure, visuals: bool, visual_radius: float = 0.0) -> None:
    """The structural model through the MultibodyPlant API: the same bodies, frames, bushings and welds as its SDF.

    Building directly skips writing and parsing ~9 MB of SDF text for the 25 m ring at k = 32 (issue 12).
    """
    mech = st.mech
    instance = plant.AddModelInstance(f"{model_name(mech) if mech is not None else 'tube'}_k{st.segments_per_tube}_{st.boundary}")
    bodies = {}
    for seg in st.segments.values():
        i = seg.inertia
        M = SpatialInertia.MakeFromCentralInertia(seg.mass, seg.com, RotationalInertia(i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))
        body = plant.AddRigidBody(seg.name, instance, M)
        bodies[seg.name] = body
        X_WB = RigidTransform(RotationMatrix(seg.pose.R), seg.pose.p)
        if seg.name in st.welded:
            plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
        else:
            plant.SetDefaultFloatingBaseBodyPose(body, X_WB)
        if visuals and seg.group in COLOURS:
            mid = np.zeros(3)
            mid[seg.axis] = seg.com[seg.axis] if seg.group == "collar" else np.sign(seg.com[seg.axis]) * seg.length / 2
            R = RotationMatrix.MakeYRotation(math.pi / 2) if seg.axis == 0 else RotationMatrix()
            plant.RegisterVisualGeometry(body, RigidTransform(R, mid), Cylinder(max(seg.radius, visual_radius), seg.length), "v",
                                         np.array([float(x) for x in COLOURS[seg.group].split()]))
    zero = np.zeros(3)
    for c in st.couplings:
        frames = []
        for frame, name in zip(bushing_frames(c), (c.body_a, c.body_b), strict=True):
            pose = st.segments[name].pose
            X = RigidTransform(RotationMatrix(pose.R.T @ c.R), pose.R.T @ (c.p - pose.p))
            frames.append(plant.AddFrame(FixedOffsetFrame(frame, bodies[name].body_frame(), X)))
        plant.AddForceElement(LinearBushingRollPitchYaw(frames[0], frames[1], np.asarray(c.torque_stiffness, float), zero,
                                                        np.asarray(c.force_stiffness, float), zero))


def load_structural_plant(st: Structure, with_scene_graph: bool = False, build: str = "api", visual_radius: float = 0.0) -> StructuralPlant:
    """The structural model as a continuous-time plant without gravity (orbit).

    ``build``: ``api`` adds bodies and bushings directly (fast), ``sdf`` parses the SDF export (the check
    that the export describes the same model).
    """
    if build not in BUILDS:
        raise InputError("build", f"unknown plant build '{build}' (known: {', '.join(BUILDS)})")
    builder = scene_graph = None
    if with_scene_graph:
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    else:
        plant = MultibodyPlant(0.0)
    spl = StructuralPlant(st, plant, scene_graph, builder)
    if build == "sdf":
        Parser(plant).AddModelsFromString(spl.sdf, "sdf")
    else:
        _add_structure(plant, st, with_scene_graph, visual_radius)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    return spl


# ---- M and K ---------------------------------------------------------------------
def mass_matrix(spl: StructuralPlant, context=None) -> sp.csr_matrix:
    """Block-diagonal mass matrix: each free body's spatial inertia about its origin, in world (v = [w_W, v_W])."""
    plant = spl.plant
    context = plant.CreateDefaultContext() if context is None else context
    rows, cols, vals = [], [], []
    for n in spl.free:
        body = plant.GetBodyByName(n)
        m_b = body.CalcSpatialInertiaInBodyFrame(context).ReExpress(body.EvalPoseInWorld(context).rotation()).CopyToFullMatrix6()
        i0 = spl.v_start[n]
        r, c = np.meshgrid(np.arange(6) + i0, np.arange(6) + i0, indexing="ij")
        rows.append(r.ravel())
        cols.append(c.ravel())
        vals.append(m_b.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(spl.nv, spl.nv))


def colouring(spl: StructuralPlant, bodies: list[str] | None = None) -> dict[str, int]:
    """Greedy distance-2 colouring of the given free bodies (default all), largest degree first."""
    nb = spl.structure.neighbours
    free = set(spl.free)
    colour: dict[str, int] = {}
    for n in sorted(spl.free if bodies is None else bodies, key=lambda n: -len(nb[n])):
        near = {m for m in nb[n] if m in free}
        near |= {x for m in nb[n] for x in nb[m] if x in free and x != n}
        used = {colour[m] for m in near if m in colour}
        colour[n] = next(c for c in range(len(used) + 1) if c not in used)
    return colour


def _sector_key(st: Structure, name: str) -> BodyKey | None:
    """The typed key of the mechanism body a segment is cut from (None: no mechanism body, e.g. the spacecraft)."""
    seg = st.segments.get(name)
    return None if seg is None else st.mech.keys.get(seg.body)


def _rename(st: Structure, name: str, r: int, n: int) -> str | None:
    """The segment of sector (index + r) mod n that corresponds to `name`, or None if it belongs to no sector."""
    key = _sector_key(st, name)
    return None if key is None else key.turned(r, n).name + name[len(st.segments[name].body):]


def _sector_template(spl: StructuralPlant) -> tuple[list[str], list[str]] | None:
    """(bodies of template sector 1, bodies that are no sector's image) for a ring, else None.

    Sector i is unit i, post i and its collar(s). The deployed ring and its bushings are invariant
    under a 2 pi / N turn about the ring axis; only the boundary breaks that, and only at bodies that
    are no image of sector 1 (e.g. a free base post on a spacecraft spring), whose columns are then
    differentiated directly.
    """
    mech = spl.structure.mech
    if mech is None or mech.n_units < 3:
        return None
    n = mech.n_units
    free = set(spl.free)
    st = spl.structure
    template = [b for b in spl.free if (k := _sector_key(st, b)) is not None and k.index == 1]
    images = {_rename(st, t, r, n) for t in template for r in range(n)}
    return template, sorted(free - images)


def _autodiff_columns(spl: StructuralPlant, context, bodies: list[str], constant_rest: bool) -> tuple[np.ndarray, dict[str, int], float]:
    """-d tau / d delta for colour-compressed directions of `bodies`; others constant (empty derivatives) if constant_rest."""
    plant = spl.plant
    q0 = plant.GetPositions(context)
    colour = colouring(spl, bodies)
    n_dir = 6 * (max(colour.values()) + 1)
    seeds = np.zeros((spl.nv, n_dir))
    for b, c in colour.items():
        seeds[spl.v_start[b] + np.arange(6), 6 * c + np.arange(6)] = 1.0
    dq = np.column_stack([plant.MapVelocityToQDot(context, seeds[:, j]) for j in range(n_dir)])
    t0 = time.perf_counter()
    plant_ad = spl.plant_ad
    ctx = plant_ad.CreateDefaultContext()
    ctx.SetTimeStateAndParametersFrom(context)  # bushing stiffnesses are parameters: keep any changes
    if constant_rest:
        # Empty derivative vectors make every body outside `bodies` a constant: Drake's AutoDiffXd skips their derivative work.
        moving = np.flatnonzero(np.any(dq != 0.0, axis=1))
        q_ad = np.array([AutoDiffXd(x) for x in q0], dtype=object)
        for i in moving:
            q_ad[i] = AutoDiffXd(q0[i], dq[i])
    else:
        q_ad = InitializeAutoDiff(q0, dq)
    plant_ad.SetPositions(ctx, q_ad)
    forces = MultibodyForces_[AutoDiffXd](plant_ad)
    plant_ad.CalcForceElementsContribution(ctx, forces)
    grad = ExtractGradient(plant_ad.CalcGeneralizedForces(ctx, forces))
    if grad.shape[1] != n_dir:
        raise SolveError(f"AutoDiff returned {grad.shape[1]} derivative directions, expected {n_dir}")
    return -grad, colour, time.perf_counter() - t0


def _blocks(spl: StructuralPlant, g: np.ndarray, colour: dict[str, int]) -> tuple[list[str], list[str], np.ndarray]:
    """6x6 blocks K[a, b] for each coloured body b and each a in {b} and b's neighbours (exact by the colouring)."""
    nb = spl.structure.neighbours
    pairs = [(a, b) for b in colour for a in [b, *sorted(nb[b])] if a in spl.v_start]
    d = np.arange(6)
    ia = np.array([spl.v_start[a] for a, _ in pairs])[:, None, None] + d[None, :, None]
    seed = np.array([6 * colour[b] for _, b in pairs])[:, None, None] + d[None, None, :]
    return [a for a, _ in pairs], [b for _, b in pairs], g[ia, seed]


def stiffness_matrix(spl: StructuralPlant, context=None, symmetry: bool = True) -> tuple[sp.csr_matrix, dict]:
    """K = -d tau/d delta by AutoDiff on colour-compressed directions; returns (K, info).

    With `symmetry` (rings): only sector 1's columns are differentiated (the rest of the plant
    carries empty derivatives) and every other sector's blocks are those turned by 2 pi r / N,
    K[a', b'] = T K[a, b] T^T with T = diag(R, R), R the turn about the ring axis (v = [w_W, v_W]); the tests compare with the full
    colouring.
    """
    context = spl.plant.CreateDefaultContext() if context is None else context
    tmpl = _sector_template(spl) if symmetry else None
    rows_b, cols_b, blocks = [], [], []
    if tmpl is None:
        g, colour, ad_s = _autodiff_columns(spl, context, spl.free, constant_rest=False)
        ra, cb, bl = _blocks(spl, g, colour)
        rows_b, cols_b, blocks, n_dir = ra, cb, [bl], g.shape[1]
    else:
        template, irregular_list = tmpl
        tset, irregular = set(template), set(irregular_list)
        st = spl.structure
        n = st.mech.n_units
        g, colour, ad_s = _autodiff_columns(spl, context, template + irregular_list, constant_rest=True)
        n_dir = g.shape[1]
        ra, cb, bl = _blocks(spl, g, {b: c for b, c in colour.items() if b in tset})
        free = spl.v_start
        axis = spl.structure.ring_axis / np.linalg.norm(spl.structure.ring_axis)
        for r in range(n):
            rz = Rotation.from_rotvec(2 * math.pi * r / n * axis).as_matrix()  # turn about the ring axis
            t = np.kron(np.eye(2), rz)  # blocks act on [w_W, v_W]; free vectors, so the axis position does not matter
            keep = [i for i, (a, b) in enumerate(zip(ra, cb, strict=True))
                    if (a2 := _rename(st, a, r, n)) in free and (b2 := _rename(st, b, r, n)) in free
                    and a2 not in irregular and b2 not in irregular]
            rows_b += [_rename(st, ra[i], r, n) for i in keep]
            cols_b += [_rename(st, cb[i], r, n) for i in keep]
            blocks.append(np.einsum("ij,pjk,lk->pil", t, bl[keep], t))
        if irregular:  # their columns directly, their rows by symmetry (K = K^T)
            ia, ib, bi = _blocks(spl, g, {b: c for b, c in colour.items() if b in irregular})
            rows_b += ia + [b for a, b in zip(ia, ib, strict=True) if a not in irregular]
            cols_b += ib + [a for a in ia if a not in irregular]
            blocks += [bi, np.transpose(bi[[i for i, a in enumerate(ia) if a not in irregular]], (0, 2, 1))]
    blk = np.concatenate(blocks)
    d = np.arange(6)
    ri = (np.array([spl.v_start[a] for a in rows_b])[:, None, None] + d[None, :, None]).repeat(6, axis=2)
    ci = (np.array([spl.v_start[b] for b in cols_b])[:, None, None] + d[None, None, :]).repeat(6, axis=1)
    k = sp.coo_matrix((blk.ravel(), (ri.ravel(), ci.ravel())), shape=(spl.nv, spl.nv)).tocsr()
    k.eliminate_zeros()
    asym = float(sla.norm(k - k.T) / max(sla.norm(k), 1e-300))
    return k, {"colours": n_dir // 6, "directions": n_dir, "autodiff_s": ad_s, "asymmetry": asym,
               "cyclic_symmetry": tmpl is not None}


# ---- modes -------------------------------------------------------------------------
def check_mode_count(n_modes: object) -> int:
    """The number of elastic modes asked for, or InputError("modes")."""
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise InputError("modes", f"must be an integer >= 1, got {n_modes}")
    return n_modes


@dataclass
class ModalResult:
    frequencies_hz: list[float]
    rigid_body_hz: list[float]
    shapes: np.ndarray  # nv x n_modes, mass-normalised, elastic modes
    descriptions: list[str]
    effective_mass_fractions: list[dict[str, float]]
    energy_fractions: list[dict[str, float]]
    segments: int
    boundary: str
    total_mass_kg: float
    n_dof: int
    timings_s: dict[str, float] = field(default_factory=dict)
    stiffness_info: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"frequencies_hz": self.frequencies_hz, "rigid_body_modes": len(self.rigid_body_hz),
                "rigid_body_hz": self.rigid_body_hz, "segments": self.segments, "boundary": self.boundary,
                "total_mass_kg": self.total_mass_kg, "n_dof": self.n_dof,
                "modes": [{"mode": i + 1, "frequency_hz": f, "description": d, "effective_mass_fraction": e, "kinetic_energy_fraction": g}
                          for i, (f, d, e, g) in enumerate(zip(self.frequencies_hz, self.descriptions,
                                                               self.effective_mass_fractions, self.energy_fractions, strict=True))],
                "timings_s": self.timings_s, "stiffness": self.stiffness_info}


U_ROUND = np.finfo(float).eps / 2  # unit round-off
START_SEED, PROBE_SEED = 0, 1  # PCG64 streams (numpy's specified bit generator: the same numbers on every machine)


def eigen_floor(k: sp.spmatrix, m: sp.spmatrix, phi: np.ndarray) -> np.ndarray:
    """Per mode, how far its eigenvalue can move when every entry of K moves by one rounding: u phi^T |K| phi / phi^T M phi.

    This is the eigenvalue's first-order change under |dK| <= u |K| (componentwise, Bauer-Fike for a symmetric pencil).
    It is far above u lambda for a soft mode of a ring of stiff bushings (|K| does not cancel where K does), and it bounds
    what two solves of the same K can agree to: two start vectors, two BLAS kernels (K's own assembly differs between
    kernels at u |K|)."""
    gen = np.einsum("ij,ij->j", phi, m @ phi)
    return U_ROUND * np.einsum("ij,ij->j", phi, abs(k) @ phi) / gen


def eigen_clusters(lam: np.ndarray, floor: np.ndarray) -> list[list[int]]:
    """Runs of sorted eigenvalues that K's rounding cannot tell apart (neighbours closer than the sum of their floors)."""
    out: list[list[int]] = []
    for i, v in enumerate(lam):
        if out and v - lam[out[-1][-1]] <= floor[i] + floor[out[-1][-1]]:
            out[-1].append(i)
        else:
            out.append([i])
    return out


def canonical_basis(phi: np.ndarray, m: sp.spmatrix, probe: np.ndarray) -> np.ndarray:
    """The M-orthonormal basis of span(phi) fixed by the probe vectors w_1, w_2, ...: psi_1 is the unit vector of the
    span closest to w_1 (w_1^T M psi_1 > 0, a maximum), psi_2 the one M-orthogonal to w_1 closest to w_2, and so on
    (QR of phi^T M W with a positive diagonal). It depends on the span only, not on the basis an eigensolver returned;
    for one mode it fixes the sign."""
    c = phi.T @ (m @ probe[:, :phi.shape[1]])
    q, r = np.linalg.qr(c)
    return phi @ (q * np.where(np.diag(r) < 0, -1.0, 1.0)[None, :])


def solve_eigen(k: sp.spmatrix, m: sp.spmatrix, n: int, boundary: str, v0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(elastic eigenvalues, shapes, rigid-body eigenvalues) of K phi = lambda M phi, n elastic; shapes M-orthonormal.

    Deterministic and canonical: Lanczos starts from a fixed vector (`v0`, by default PCG64 numbers seeded START_SEED,
    so the same K and M give the same bits on every run); within each run of eigenvalues that K's rounding cannot
    separate (`eigen_clusters`, e.g. a cyclic ring's wave-number pairs, split only by round-off) the basis is
    `canonical_basis` against fixed probe vectors, and every mode's sign is fixed the same way. One mode more than asked
    is solved so that a pair at the end is seen whole. What is left differs between start vectors or BLAS kernels by at
    most `eigen_floor` (eigenvalues) and floor / gap (shapes).
    """
    extra = N_RIGID if boundary == "free" else 0
    size = k.shape[0]
    want = min(n + extra, size - 1)
    nev = min(want + 1, size - 1)
    start = np.random.default_rng(START_SEED).uniform(-1.0, 1.0, size) if v0 is None else v0
    # A negative shift keeps K - sigma M definite even with rigid-body modes; (2 pi 1 Hz)^2 keeps it well scaled.
    sigma = -((2 * math.pi * 1.0) ** 2)
    # tol = eps: ARPACK stops at |Ritz residual| <= tol |nu|, nu = 1 / (lambda - sigma), an eigenvalue error of eps
    # (lambda - sigma), below eigen_floor (>= u lambda, and ~1e-7 lambda for the ring's soft modes): the floor, not the
    # stopping test, sets what the outputs can resolve.
    try:
        lam, vec = sla.eigsh(k.tocsc(), k=nev, M=m.tocsc(), sigma=sigma, which="LM", v0=start, tol=np.finfo(float).eps)
    except (sla.ArpackError, RuntimeError) as e:
        raise SolveError(f"eigensolver (ARPACK shift-invert) failed: {e}") from None
    order = np.argsort(lam)
    lam, vec = lam[order], vec[:, order]
    vec = vec / np.sqrt(np.einsum("ij,ij->j", vec, m @ vec))[None, :]
    clusters = eigen_clusters(lam, eigen_floor(k, m, vec))
    probe = np.column_stack([np.random.default_rng([PROBE_SEED, j]).uniform(-1.0, 1.0, size) for j in range(max(map(len, clusters)))])
    for cl in clusters:
        vec[:, cl] = canonical_basis(vec[:, cl], m, probe)
    lam, vec = lam[:want], vec[:, :want]
    if boundary == "free":
        return lam[extra:], vec[:, extra:], lam[:extra]
    return lam, vec, np.zeros(0)


def _hz(lam: np.ndarray) -> list[float]:
    return [float(np.sign(x) * math.sqrt(abs(x)) / (2 * math.pi)) for x in lam]


def rigid_body_vectors(spl: StructuralPlant, context, point: np.ndarray) -> np.ndarray:
    """nv x 6: unit rigid translations along x, y, z and rotations about x, y, z through `point`."""
    r = np.zeros((spl.nv, 6))
    for n in spl.free:
        p = spl.plant.GetBodyByName(n).EvalPoseInWorld(context).translation() - point
        i0 = spl.v_start[n]
        for d in range(3):
            e = np.eye(3)[d]
            r[i0 + 3 + d, d] = 1.0
            r[i0:i0 + 3, 3 + d] = e
            r[i0 + 3:i0 + 6, 3 + d] = np.cross(e, p)
    return r


def describe(spl: StructuralPlant, context, m: sp.spmatrix, phi: np.ndarray, point: np.ndarray) -> tuple[list[str], list[dict], list[dict]]:
    """Per mode: a one-line description, effective modal mass fractions and kinetic-energy fractions by link group.

    Direction: mass-weighted squared translation of the body origins, split into radial, tangential
    and axial (ring) or x, y, z (single unit). Wave number: the dominant circumferential harmonic of
    the per-unit mean displacement in that direction.
    """
    st, mech = spl.structure, spl.structure.mech
    r = rigid_body_vectors(spl, context, point)
    mr = m @ r
    ref = np.einsum("ij,ij->j", r, mr)  # total mass (translations), inertia about the point (rotations)
    free = spl.free
    i0 = np.array([spl.v_start[n] for n in free])
    mass = np.array([st.segments[n].mass for n in free])
    groups = st.groups
    group = np.array([groups.index(st.segments[n].group) if st.segments[n].group in groups else -1 for n in free])
    unit = np.array([-1 if st.segments[n].unit is None else st.segments[n].unit for n in free])
    pos = np.array([spl.plant.GetBodyByName(n).EvalPoseInWorld(context).translation() for n in free])
    ring = mech.n_units >= 3
    if ring:
        er = np.c_[pos[:, :2], np.zeros(len(free))]
        er /= np.maximum(np.linalg.norm(er, axis=1), 1e-12)[:, None]
        et = np.cross([0.0, 0.0, 1.0], er)
        names = ("radial", "tangential", "axial")
    else:
        er, et = np.tile([1.0, 0.0, 0.0], (len(free), 1)), np.tile([0.0, 1.0, 0.0], (len(free), 1))
        names = ("x (in the unit plane)", "y (normal to the unit)", "z (vertical)")
    blocks = i0[:, None] + np.arange(6)[None, :]
    descriptions, eff, energy = [], [], []
    for j in range(phi.shape[1]):
        x = phi[:, j]
        mx = m @ x
        gen = float(x @ mx)
        e = {d: float((mr[:, i] @ x) ** 2 / gen / ref[i]) for i, d in enumerate(DIRECTIONS)}
        eff.append(e)
        e_b = np.einsum("ij,ij->i", x[blocks], mx[blocks])
        ke = {g: float(e_b[group == i].sum()) for i, g in enumerate(groups)}
        ke = {g: v / gen for g, v in ke.items()}  # by the modal mass, not their sum: a body left out of every group would show
        energy.append(ke)
        u = x[blocks[:, 3:]]
        comp = np.c_[np.einsum("ij,ij->i", u, er), np.einsum("ij,ij->i", u, et), u[:, 2]]
        frac = (mass[:, None] * comp**2).sum(axis=0)
        frac /= max(frac.sum(), 1e-300)
        d = int(np.argmax(frac))
        text = f"{names[d]} {100 * frac[d]:.0f} %"
        if ring:
            w = np.array([(mass * comp[:, d])[unit == i].sum() / max(mass[unit == i].sum(), 1e-300) for i in range(mech.n_units)])
            text += f", circumferential wave n = {int(np.argmax(np.abs(np.fft.rfft(w))))}"
        top = sorted(ke.items(), key=lambda kv: -kv[1])[:2]
        text += "; kinetic energy " + ", ".join(f"{g.replace('_', ' ')} {100 * v:.0f} %" for g, v in top)
        best = max(e, key=e.get)
        text += f"; largest effective mass {best} {100 * e[best]:.0f} %"
        descriptions.append(text)
    return descriptions, eff, energy


class ModalProblem:
    """One structural plant and its context; bushing parameters can change between solves (sweeps)."""

    def __init__(self, mech: Mechanism, segments: int | None = None, boundary: str = "cantilever", stiffness=None,
                 structure: Structure | None = None, with_scene_graph: bool = False, visualizer=None,
                 config: StructureConfig | None = None, visual_radius: float = 0.0) -> None:
        """`visualizer` = (Meshcat, MeshcatVisualizerParams) adds a MeshcatVisualizer (implies a scene graph); its tubes are
        drawn at least `visual_radius` thick (the model keeps the true radius)."""
        t0 = time.perf_counter()
        self.mech = mech
        self.structure = build_structure(mech, segments, boundary, stiffness, config) if structure is None else structure
        self.spl = load_structural_plant(self.structure, with_scene_graph or visualizer is not None, visual_radius=visual_radius)
        plant = self.spl.plant
        self.visualizer = None
        if self.spl.builder is not None:
            if visualizer is not None:
                from pydrake.geometry import MeshcatVisualizer

                self.visualizer = MeshcatVisualizer.AddToBuilder(self.spl.builder, self.spl.scene_graph, *visualizer)
            self.diagram = self.spl.builder.Build()
            self.root_context = self.diagram.CreateDefaultContext()
            self.context = plant.GetMyMutableContextFromRoot(self.root_context)
        else:
            self.diagram, self.root_context, self.context = None, None, plant.CreateDefaultContext()
        coupling_of = {bushing_frames(c)[0]: c.name for c in self.structure.couplings}  # frame A name -> coupling, built once
        bushings = {}
        for i in range(plant.num_force_elements()):
            fe = plant.get_force_element(ForceElementIndex(i))
            if isinstance(fe, LinearBushingRollPitchYaw):
                bushings[coupling_of[fe.frameA().name()]] = fe
        self.bushings = bushings  # coupling name -> force element
        self.stiffness = self.structure.stiffness  # the joint stiffnesses now in the context
        self.beam_factor = 1.0  # the factor on the tubes' EA, EI, GJ now in the context
        self._m: sp.csr_matrix | None = None  # M does not depend on the bushing constants: assembled once
        self._k: tuple[sp.csr_matrix, dict] | None = None  # K for the constants now in the context (None: changed since)
        self.build_s = time.perf_counter() - t0

    @property
    def boundary(self) -> str:
        return self.structure.boundary

    def release_memory(self) -> None:
        """Drop the AutoDiff plant and the stiffness matrix (both rebuilt on demand); the plant, context and M stay,
        so a case that keeps this problem for drawing still can."""
        self.spl.drop_autodiff()
        self._k = None

    @cached_property
    def _slots(self) -> dict[str, int] | None:
        """Index of each bushing's torque-stiffness parameter group in the context (force stiffness two groups on), or None.

        Drake stores a LinearBushingRollPitchYaw's constants as four numeric parameter groups (torque stiffness, torque
        damping, force stiffness, force damping), bushings in force-element order. Setting them one bushing at a time
        through the element invalidates the whole plant's cache per call (O(N^2): 11 s of CPU for the 6k bushings of the
        25 m ring at k = 32); writing them through one mutable access to the parameters invalidates once. The layout is
        read off the context and checked for every bushing, and by writing a probe value to the first and last bushing
        through the element's own setter; anything else means None (the per-element path)."""
        ctx = self.context
        fes = sorted(self.bushings.items(), key=lambda kv: int(kv[1].index()))
        n = ctx.num_numeric_parameter_groups()
        vals = [ctx.get_numeric_parameter(i).value() for i in range(n)]

        def fits(base: int) -> bool:
            return base + 4 * len(fes) <= n and all(
                np.array_equal(vals[base + 4 * j], fe.GetTorqueStiffnessConstants(ctx))
                and np.array_equal(vals[base + 4 * j + 2], fe.GetForceStiffnessConstants(ctx)) for j, (_, fe) in enumerate(fes))

        base = next((i for i in range(n - 3) if vals[i].size == 3 and fits(i)), None)
        if base is None:
            return None
        for j in (0, len(fes) - 1):  # the element's own setter must land in the slot found
            fe = fes[j][1]
            old = fe.GetTorqueStiffnessConstants(ctx)
            fe.SetTorqueStiffnessConstants(ctx, old + 1.0)
            hit = np.array_equal(ctx.get_numeric_parameter(base + 4 * j).value(), old + 1.0)
            fe.SetTorqueStiffnessConstants(ctx, old)
            if not hit:
                return None
        return {name: base + 4 * j for j, (name, _) in enumerate(fes)}

    def _write_constants(self, constants: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """Torque and force stiffness of the named bushings in the context (one cache invalidation when possible)."""
        slots = self._slots
        if slots is None:
            for name, (kt, kf) in constants.items():
                self.bushings[name].SetTorqueStiffnessConstants(self.context, kt)
                self.bushings[name].SetForceStiffnessConstants(self.context, kf)
            return
        params = self.context.get_mutable_parameters()  # invalidates everything that depends on parameters, once
        for name, (kt, kf) in constants.items():
            params.get_mutable_numeric_parameter(slots[name]).SetFromVector(kt)
            params.get_mutable_numeric_parameter(slots[name] + 2).SetFromVector(kf)

    def set_hinge_torsion(self, k: float) -> None:
        """Latched-hinge stiffness (N m/rad) about every hinge axis, in the context."""
        if not (math.isfinite(k) and k >= 0):
            raise InputError("hinge-stiffness", f"must be a finite number >= 0, got {k}")
        out = {}
        for c in self.structure.couplings:
            if c.kind == "hinge":
                fe = self.bushings[c.name]
                kt = fe.GetTorqueStiffnessConstants(self.context)
                out[c.name] = (np.array([kt[0], kt[1], k]), fe.GetForceStiffnessConstants(self.context))
        self._write_constants(out)
        self.stiffness = replace(self.stiffness, hinge_torsion=k)
        self._k = None

    def set_stiffness(self, stiffness, beam_factor: float = 1.0) -> None:
        """Every bushing's constants from another JointStiffness (same topology: same interface choice), in the context.

        `beam_factor` scales the tubes' EA, EI, GJ (a Young's modulus factor; masses unchanged).
        """
        if (stiffness.interface is None) != (self.structure.stiffness.interface is None):
            raise InputError("stiffness", "an interface spring changes the model's bodies; build a new ModalProblem")
        if not (math.isfinite(beam_factor) and beam_factor > 0):
            raise InputError("beam-factor", f"must be a finite number > 0, got {beam_factor}")
        st = build_structure(self.mech, self.structure.segments_per_tube, self.boundary, stiffness, pin_centre=self.structure.pin_centre)
        out = {}
        for c in st.couplings:
            kt, kf = np.array(c.torque_stiffness, float), np.array(c.force_stiffness, float)
            if c.kind == "beam":
                kt, kf = kt * beam_factor, np.r_[kf[0] * beam_factor, kf[1:]]
            out[c.name] = (kt, kf)
        self._write_constants(out)
        self.stiffness, self.beam_factor, self._k = stiffness, beam_factor, None

    def matrices(self) -> tuple[sp.csr_matrix, sp.csr_matrix, dict]:
        """(M, K, info) at the constants now in the context; M once per model, K once per change of the constants."""
        t0 = time.perf_counter()
        if self._m is None:
            self._m = mass_matrix(self.spl, self.context)
        t1 = time.perf_counter()
        if self._k is None:
            self._k = stiffness_matrix(self.spl, self.context)
        k, info = self._k
        info = dict(info, mass_s=t1 - t0, stiffness_s=time.perf_counter() - t1)
        return self._m, k, info

    def solve(self, n_modes: int = 10, describe_modes: bool = True) -> ModalResult:
        check_mode_count(n_modes)
        rb = N_RIGID if self.boundary == "free" else 0
        if n_modes > self.spl.nv - 1 - rb:
            raise InputError("modes", f"must be < {self.spl.nv - rb} for this model")
        m, k, info = self.matrices()
        return self.solve_with(k, n_modes, describe_modes, m, info)

    def solve_with(self, k: sp.spmatrix, n_modes: int = 10, describe_modes: bool = True, m: sp.spmatrix | None = None,
                   info: dict | None = None) -> ModalResult:
        """Modes for a given K on this model's M (e.g. K assembled from affine pieces of a sweep, studies.ModelBank)."""
        if m is None:
            m, _, _ = self.matrices()
        info = {"mass_s": 0.0, "stiffness_s": 0.0} if info is None else dict(info)
        t0 = time.perf_counter()
        lam, phi, lam_rb = solve_eigen(k, m, n_modes, self.boundary)
        t1 = time.perf_counter()
        plant, ctx = self.spl.plant, self.context
        point = (plant.GetBodyByName(self.mech.base_body).EvalPoseInWorld(ctx).translation() if self.boundary == "cantilever"
                 else plant.CalcCenterOfMassPositionInWorld(ctx))
        desc, eff, energy = describe(self.spl, ctx, m, phi, point) if describe_modes else ([""] * n_modes, [{}] * n_modes, [{}] * n_modes)
        t2 = time.perf_counter()
        st = self.structure
        timings = {"plant": self.build_s, "mass": info.pop("mass_s"), "stiffness": info.pop("stiffness_s"), "eigen": t1 - t0,
                   "describe": t2 - t1}
        timings["total"] = sum(timings.values())
        return ModalResult(_hz(lam), _hz(lam_rb), phi, desc, eff, energy, st.segments_per_tube, self.boundary, st.total_mass,
                           self.spl.nv, timings, info)


def modal_analysis(mech: Mechanism, segments: int | None = None, n_modes: int = 10, boundary: str = "cantilever",
                   stiffness=None, structure: Structure | None = None) -> ModalResult:
    """First n elastic modes of the deployed ring on the Drake structural plant."""
    return ModalProblem(mech, segments, boundary, stiffness, structure).solve(n_modes)


