"""The ring's structural model as a function of the uncertain inputs p, with the exact eigen-sensitivities in p.

At a design (RingDesign and design vector v, optimize/design/model.py) the affine model of optimize/design/sizing.py gives

    K(p) = G^T diag(k(p)) G,   k(p) = k_beam_shear + sum_c p_c k_c + B cK(p),
    M(p) = M_rest + p_hinge M_hinge + p_collar M_collar + sum_j cM_j(p) M_j,

where k_c are the joint springs of one kind inside the model's k0 (found by `spring_coupling` / `spring_direction`): the
revolute pins' translations (directions 3-5 of a 'hinge' coupling), their off-axis rotations (0, 1), the latched
rotation about the pin axis (2, the latch lock), and every spring of a collar lock ('slide'); the beam couplings' shear
terms stay fixed. cK = (E A, E I, G 2 I) and cM = (rho A, rho I) per sized group follow the tube modulus (E and the
model's G = E / (2 (1 + nu)) together), the density and the group's wall factor through `tube_section` (chain rule,
exact). M_hinge and M_collar are the hinge-node and collar parts of the model's fixed mass, the difference of M0 with and
without them (M is linear in a point mass). So dK/dp_i and dM/dp_i are exact sparse matrices (`derivative_matrices`) and

    d lambda / d p_i = phi^T (dK_i - lambda dM_i) phi   (phi^T M phi = 1),

computed as sum_s dk_s (G_s phi)^2 - lambda phi^T dM phi. A repeated eigenvalue (a cyclic ring's pair: every input acts
on every unit alike, so it keeps the symmetry and the pair a pair) gets the trace / r of its r x r matrix, as in
`sizing.eigen`; f1 is the lowest eigenvalue, the minimum over the lowest pair.

The deployed-angle error d enters to first order: K is not affine in the angle (the frames rotate), so
lambda_i(p, d) = lambda_i(p, 0) + d s_i with s_i = phi_i^T (dK_theta - lambda_i dM_theta) phi_i at the nominal inputs,
computed once in the design code's pencil form (as `sizing.geometry_sensitivity`: dK_theta from central differences of G
and k, not of K, on the models rebuilt at angle +- h; no eigensolve there), s of the nominal mode each sample's mode is
matched to (MAC, `sample`). Its gradient is s_i, exact for that model; `derivative_matrices`
gives dK_theta, dM_theta at p in the same form (M' at the nominal fitting masses), `assemble` leaves the angle out (K, M at
the design's geometry).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.optimize.design.model import GEOMETRY_STEP, RingDesign
from tsdtm_drake.optimize.design.sizing import (
    CLUSTER_RTOL,
    AffineStructure,
    GroupSizing,
    affine_structure,
    clusters_of,
    tube_section,
)
from tsdtm_drake.structure.elements import build_structure
from tsdtm_drake.structure.modal import N_RIGID, solve_eigen
from tsdtm_drake.uncertainty.inputs import InputSet

JOINT_INPUTS = {  # input -> (coupling kind, spring directions) of the joint springs it scales
    "pin_translational_stiffness": ("hinge", (3, 4, 5)),
    "pin_rotational_stiffness": ("hinge", (0, 1)),
    "latch_lock_stiffness": ("hinge", (2,)),
    "collar_lock_stiffness": ("slide", (0, 1, 2, 3, 4, 5)),
}
ANGLE = "deployed_angle_error"
MIX_SEED = 2022  # the fixed generic combination of the inputs that turns a cluster's basis (`_solve`)


@dataclass
class ModalSample:
    """The lowest elastic modes at one input vector and their exact gradients in the inputs."""

    p: np.ndarray
    lam: np.ndarray  # (rad/s)^2, angle offset included
    grad: np.ndarray  # d lam / d p (modes x inputs)
    clusters: list[list[int]] = field(default_factory=list)
    cluster_spread: float = 0.0  # largest anisotropy of a cluster's sensitivity matrices relative to their trace (0: simple)
    phi: np.ndarray | None = None
    branch: np.ndarray | None = None  # index of the reference mode each mode matches (`UncertainStructure.sample`)

    @property
    def f_hz(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.lam, 0.0)) / (2 * math.pi)

    @property
    def dfdp(self) -> np.ndarray:
        """d f_i / d p_j (Hz per unit of p)."""
        return self.grad / (8 * math.pi**2 * np.maximum(self.f_hz, 1e-300))[:, None]


def _joint_masks(am: AffineStructure) -> dict[str, np.ndarray]:
    kinds = np.array([c.kind for c in am.structure.couplings])[am.spring_coupling]
    return {name: (kinds == kind) & np.isin(am.spring_direction, dirs) for name, (kind, dirs) in JOINT_INPUTS.items()}


@dataclass
class UncertainStructure:
    """K(p), M(p) and the lowest modes with their exact p-gradients at one design (module docstring)."""

    model: AffineStructure
    sizing: GroupSizing  # nominal od and wall per group
    inputs: InputSet
    hinge_part: sp.csr_matrix | None = None  # M0 - M0 without the hinge masses
    collar_part: sp.csr_matrix | None = None
    angle_models: tuple[AffineStructure, AffineStructure, float] | None = None  # models at angle +- h, h (rad)
    n_modes: int = 3
    build_s: float = 0.0
    track: bool = True  # match each sample's modes to the nominal ones (MAC), `sample`
    _reference: ModalSample | None = None

    def __post_init__(self) -> None:
        names = self.inputs.names
        self.index = {n: i for i, n in enumerate(names)}
        groups = self.model.groups
        for n in names:
            if n.startswith("wall_") and n[5:] not in groups:
                raise InputError(f"{self.inputs.source}:{n}", f"the model has no member group '{n[5:]}' (groups: {', '.join(groups)})")
        for n, part in (("hinge_mass", self.hinge_part), ("collar_mass", self.collar_part)):
            if n in self.index and part is None:
                raise InputError(f"{self.inputs.source}:{n}", "this model has no separate fitting masses (build it with `from_design`)")
        if ANGLE in self.index and self.angle_models is None:
            raise InputError(f"{self.inputs.source}:{ANGLE}", "this model has no neighbouring geometries (build it with `from_design`)")
        masks = _joint_masks(self.model)
        self._k_joint = {n: np.where(masks[n], self.model.k0, 0.0) for n in JOINT_INPUTS}
        self._k_fixed = self.model.k0 - sum(self._k_joint.values())
        self._m_rest = self.model.M0
        for part in (self.hinge_part, self.collar_part):
            if part is not None:
                self._m_rest = self._m_rest - part
        mat = self.sizing.material
        self._e0, self._g0, self._rho0 = mat.youngs_modulus, mat.shear_modulus, mat.density

    # ---- construction ----
    @classmethod
    def from_design(cls, design: RingDesign, v: np.ndarray, inputs: InputSet, segments: int | None = None,
                    n_modes: int | None = None) -> UncertainStructure:
        """At design v of `design` with `segments` elements per tube (None: the design model's)."""
        t0 = time.perf_counter()
        v = np.asarray(v, float)
        k = design.segments if segments is None else segments
        geo = design.geometry(v[0], v[1], segments)
        am = geo.model
        spec = replace(design.spec, aperture=float(v[0]), deployed_angle=float(v[1]))

        def part(**zero) -> sp.csr_matrix:
            other = affine_structure(build_structure(Mechanism(replace(spec, **zero)), k, design.boundary))
            if other.free != am.free:
                raise InputError("model", "the structural model without fitting masses has another body layout")
            return (am.M0 - other.M0).tocsr()

        names = set(inputs.names)
        hinge = part(hinge_mass=0.0) if "hinge_mass" in names else None
        collar = part(collar_mass=0.0) if "collar_mass" in names else None
        angle = None
        if ANGLE in names:
            h = GEOMETRY_STEP * max(abs(v[1]), 1e-3)
            angle = (design.geometry(v[0], v[1] + h, segments).model, design.geometry(v[0], v[1] - h, segments).model, h)
        return cls(am, design.sizing(v), inputs, hinge, collar, angle, design.n_modes if n_modes is None else n_modes,
                   time.perf_counter() - t0)

    # ---- the inputs' effect on the group constants and springs ----
    def _factor(self, p: np.ndarray, name: str) -> float:
        j = self.index.get(name)
        return 1.0 if j is None else float(p[j])

    def constants(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(cK, cM, dcK/dp, dcM/dp): the group constants at p (sizing.GroupSizing.constants' order) and their p-Jacobians."""
        p = np.asarray(p, float)
        od, wall0 = self.sizing.od, self.sizing.wall
        ng, d = len(od), len(p)
        fw = np.array([self._factor(p, f"wall_{g}") for g in self.model.groups])
        fe, fr = self._factor(p, "tube_modulus"), self._factor(p, "tube_density")
        e, g, rho = self._e0 * fe, self._g0 * fe, self._rho0 * fr
        a, i, da, di = tube_section(od, wall0 * fw)
        ck = np.column_stack([e * a, e * i, g * 2 * i]).ravel()
        cm = np.column_stack([rho * a, rho * i]).ravel()
        dck, dcm = np.zeros((3 * ng, d)), np.zeros((2 * ng, d))
        if "tube_modulus" in self.index:
            dck[:, self.index["tube_modulus"]] = np.column_stack([self._e0 * a, self._e0 * i, self._g0 * 2 * i]).ravel()
        if "tube_density" in self.index:
            dcm[:, self.index["tube_density"]] = np.column_stack([self._rho0 * a, self._rho0 * i]).ravel()
        for gi, grp in enumerate(self.model.groups):
            j = self.index.get(f"wall_{grp}")
            if j is None:
                continue
            dw = wall0[gi]  # d wall / d factor
            dck[3 * gi:3 * gi + 3, j] = np.array([e * da[gi, 1], e * di[gi, 1], 2 * g * di[gi, 1]]) * dw
            dcm[2 * gi:2 * gi + 2, j] = np.array([rho * da[gi, 1], rho * di[gi, 1]]) * dw
        return ck, cm, dck, dcm

    def _springs_of(self, am: AffineStructure, p: np.ndarray, ck: np.ndarray) -> np.ndarray:
        """k(p) of `am` (this model or a neighbouring geometry: same spring order)."""
        if am is self.model:
            k = self._k_fixed.copy()
            for n, kn in self._k_joint.items():
                k += self._factor(p, n) * kn
        else:
            masks = _joint_masks(am)
            k = am.k0.copy()
            for n in JOINT_INPUTS:
                k[masks[n]] *= self._factor(p, n)
        return k + am.B @ ck

    def springs(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k(p), dk/dp) (springs, springs x inputs; the angle's column zero: see `derivative_matrices`)."""
        p = np.asarray(p, float)
        ck, _, dck, _ = self.constants(p)
        dk = np.asarray(self.model.B @ dck)
        for n, kn in self._k_joint.items():
            if n in self.index:
                dk[:, self.index[n]] += kn
        return self._springs_of(self.model, p, ck), dk

    def mass_parts(self, p: np.ndarray) -> list[tuple[int, sp.csr_matrix]]:
        """(input index, dM/dp of the fitting masses) for hinge_mass and collar_mass."""
        out = []
        for n, part in (("hinge_mass", self.hinge_part), ("collar_mass", self.collar_part)):
            if n in self.index and part is not None:
                out.append((self.index[n], part))
        return out

    def assemble(self, p: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(K, M) at inputs p, at the design's geometry (the deployed-angle error is first order: module docstring)."""
        p = np.asarray(p, float)
        ck, cm, _, _ = self.constants(p)
        k = self._springs_of(self.model, p, ck)
        kk = (self.model.G.T @ sp.diags(k) @ self.model.G).tocsr()
        m = self._m_rest.copy()
        m = m + self._factor(p, "hinge_mass") * self.hinge_part if self.hinge_part is not None else m
        m = m + self._factor(p, "collar_mass") * self.collar_part if self.collar_part is not None else m
        for c, mj in zip(cm, self.model.Mj, strict=True):
            m = m + c * mj
        return kk, m.tocsr()

    def derivative_matrices(self, p: np.ndarray) -> list[tuple[sp.csr_matrix, sp.csr_matrix]]:
        """(dK/dp_i, dM/dp_i) at p for every input, in `inputs.names` order (sparse, exact for the affine inputs; the angle's
        in the pencil form dK = G'^T diag(k) G + G^T diag(k) G' + G^T diag(k') G, dM = M' from central differences of G, k
        and M on the neighbouring geometries at p's other inputs)."""
        p = np.asarray(p, float)
        dcm_all = self.constants(p)[3]
        k, dk = self.springs(p)
        g = self.model.G
        out = []
        parts = dict(self.mass_parts(p))
        for j, name in enumerate(self.inputs.names):
            if name == ANGLE:
                out.append(self._angle_matrices(p))
                continue
            dkk = (g.T @ sp.diags(dk[:, j]) @ g).tocsr()
            dm = sp.csr_matrix(self.model.M0.shape)
            for c, mj in zip(dcm_all[:, j], self.model.Mj, strict=True):
                if c:
                    dm = dm + c * mj
            if j in parts:
                dm = dm + parts[j]
            out.append((dkk, dm.tocsr()))
        return out

    def _angle_matrices(self, p: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        plus, minus, h = self.angle_models
        ck, cm, _, _ = self.constants(p)
        g = self.model.G
        k = self._springs_of(self.model, p, ck)
        dk = (self._springs_of(plus, p, ck) - self._springs_of(minus, p, ck)) / (2 * h)
        dg = (plus.G - minus.G) / (2 * h)
        a = g.T @ sp.diags(k) @ dg
        dkk = (a + a.T + g.T @ sp.diags(dk) @ g).tocsr()
        dm = (plus.mass(cm) - minus.mass(cm)) / (2 * h)  # the neighbours carry the nominal fitting masses
        return dkk, dm.tocsr()

    # ---- modes ----
    def _solve(self, p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, list[list[int]], sp.csr_matrix]:
        """(lam, phi, d lam / dp without the angle, cluster residual, clusters, M) of the lowest n + 1 modes at p.

        Within a cluster (eigenvalues within CLUSTER_RTOL) the basis is turned to the eigenvectors of one generic
        combination of the inputs' r x r sensitivity matrices S_x = Phi^T (dK_x - lam dM_x) Phi. Every input acts on every
        unit alike, so it keeps the ring's symmetries and the S_x commute: a cyclic pair has S_x = multiple of I (the basis is
        free, both get the trace / r), two modes of different symmetry that coincide (the optimiser's f1 = f2) get their own
        branch gradients diag(Q^T S_x Q). The residual is the largest off-diagonal left, relative to the largest S_x entry.
        """
        kk, m = self.assemble(p)
        extra = N_RIGID if self.model.boundary == "free" else 0
        n_ask = min(n + 1, self.model.n_dof - 1 - extra)  # one more, so a pair at the end is seen whole
        lam, phi, _ = solve_eigen(kk, m, n_ask, self.model.boundary)
        _, _, _, dcm = self.constants(p)
        _, dk = self.springs(p)
        parts = self.mass_parts(p)
        clusters = clusters_of(lam, CLUSTER_RTOL)
        resid = 0.0
        for cl in clusters:
            if len(cl) < 2:
                continue
            gp, pp = self.model.G @ phi[:, cl], phi[:, cl]
            lam_c = float(np.mean(lam[cl]))
            sk = np.einsum("si,sj,sx->xij", gp, gp, dk)
            sm = np.einsum("cij,cx->xij", np.array([pp.T @ (mj @ pp) for mj in self.model.Mj]), dcm)
            for j, part in parts:
                sm[j] += pp.T @ (part @ pp)
            s_x = sk - lam_c * sm
            scale = float(np.max(np.abs(s_x))) or 1.0
            w = np.random.default_rng(MIX_SEED).uniform(0.5, 1.5, len(p)) * np.array([max(i.slope_at_nominal, 1e-3) for i in self.inputs.inputs])
            _, q = np.linalg.eigh(np.einsum("x,xij->ij", w, s_x))
            phi[:, cl] = pp @ q
            rot = np.einsum("ia,xij,jb->xab", q, s_x, q)
            off = rot - np.einsum("xaa->xa", rot)[:, :, None] * np.eye(len(cl))[None]
            resid = max(resid, float(np.max(np.abs(off))) / scale)
        gphi = self.model.G @ phi
        q_m = np.array([np.einsum("ij,ij->j", phi, mj @ phi) for mj in self.model.Mj])  # constants x modes: phi^T M_j phi
        dm_modal = q_m.T @ dcm  # modes x inputs
        for j, part in parts:
            dm_modal[:, j] += np.einsum("ij,ij->j", phi, part @ phi)
        grad = (gphi**2).T @ dk - lam[:, None] * dm_modal
        return lam, phi, grad, resid, clusters, m

    def reference(self) -> ModalSample:
        """The nominal modes (cluster bases turned as in `_solve`) that `sample` tracks its modes against; `grad`'s angle
        column is s_i = phi_i^T (dK_theta - lambda_i dM_theta) phi_i = d lambda_i / d(angle) per mode. Cached."""
        if self._reference is None:
            p0 = self.inputs.nominal
            lam, phi, grad, resid, clusters, _ = self._solve(p0, self.n_modes)
            if ANGLE in self.index:
                # the angle keeps the symmetries too, so its matrix is diagonal in the turned cluster bases of _solve
                dk_t, dm_t = self._angle_matrices(p0)
                j = self.index[ANGLE]
                s = np.einsum("ij,ij->j", phi, dk_t @ phi) - lam * np.einsum("ij,ij->j", phi, dm_t @ phi)
                grad[:, j] = s
            self._reference = ModalSample(p0, lam[:self.n_modes], grad[:self.n_modes], [c for c in clusters if len(c) > 1 and c[0] < self.n_modes],
                                          resid, phi[:, :self.n_modes])
        return self._reference

    def angle_sensitivity(self) -> np.ndarray:
        """s_i = d lambda_i / d(angle) at the nominal inputs per reference mode (zeros without the angle input)."""
        if ANGLE not in self.index:
            return np.zeros(self.n_modes)
        return self.reference().grad[:, self.index[ANGLE]]

    def sample(self, p: np.ndarray, keep_shapes: bool = False) -> ModalSample:
        """The lowest `n_modes` elastic modes at p, ascending, and d lambda / dp (exact: module docstring).

        Each mode is matched to a reference mode (`reference`) by the largest MAC (phi_ref^T M phi)^2 (one-to-one); `branch`
        gives the match, `tracked` the eigenvalues in the reference's order (smooth branches for an expansion per mode,
        f1 = their minimum). The deployed-angle error adds d s_branch to each eigenvalue."""
        from scipy.optimize import linear_sum_assignment

        p = np.asarray(p, float)
        n = self.n_modes
        lam, phi, grad, resid, clusters, m = self._solve(p, n)
        ref = self.reference() if (ANGLE in self.index or self.track) else None
        branch = np.arange(len(lam))
        if ref is not None:
            mac = (ref.phi.T @ (m @ phi)) ** 2  # reference x modes
            rows, cols = linear_sum_assignment(-mac)
            branch = np.full(len(lam), -1)
            branch[cols] = rows
            keep = branch >= 0
            lam, phi, grad, branch = lam[keep], phi[:, keep], grad[keep], branch[keep]
            if ANGLE in self.index:
                s = ref.grad[branch, self.index[ANGLE]]
                lam = lam + float(p[self.index[ANGLE]]) * s
                grad[:, self.index[ANGLE]] = s
        order = np.argsort(lam, kind="stable")[:n]
        lam, phi, grad, branch = lam[order], phi[:, order], grad[order], branch[order]
        kept = [[int(np.flatnonzero(order == i)[0]) for i in cl if i in order] for cl in clusters]
        out = ModalSample(p, lam, grad, [c for c in kept if len(c) > 1], resid, phi if keep_shapes else None)
        out.branch = branch
        return out

    def tracked(self, p: np.ndarray) -> np.ndarray:
        """Eigenvalues of the reference modes at p (reference order: smooth in p through a crossing)."""
        s = self.sample(p)
        out = np.full(self.n_modes, np.nan)
        out[s.branch] = s.lam
        return out

    def frequencies(self, p: np.ndarray, n_modes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(f_i in Hz, d f_i / d p_j): the lowest `n_modes` (<= the model's n_modes; None: all) elastic modes at p and their exact
        gradients (f1 = f[0], the minimum)."""
        n = self.n_modes if n_modes is None else int(n_modes)
        if not 1 <= n <= self.n_modes:
            raise InputError("n_modes", f"must be 1 .. {self.n_modes} (the modes this model tracks), got {n}")
        s = self.sample(p)
        return s.f_hz[:n], s.dfdp[:n]

    def f1(self, p: np.ndarray) -> float:
        return float(self.sample(p).f_hz[0])


# ---- a model that a worker process can rebuild ----------------------------------------------
@dataclass(frozen=True)
class ModelRecipe:
    """What `UncertainStructure.from_design` needs, as plain values (a Dask worker builds its own model from it once)."""

    spec: object  # RingSpec of the design (units, material, baseline geometry)
    v: tuple[float, ...]  # design vector (optimize/design/model.py VARIABLES)
    segments: int
    boundary: str
    inputs: InputSet
    n_modes: int
    config: object = None  # DesignConfig (None: design.json's)

    def design(self) -> RingDesign:
        return RingDesign(self.spec.units, self.segments, boundary=self.boundary, config=self.config, spec=self.spec)

    def build(self) -> UncertainStructure:
        us = UncertainStructure.from_design(self.design(), np.array(self.v), self.inputs, self.segments, self.n_modes)
        us.recipe = self
        return us


def recipe_for(design: RingDesign, v: np.ndarray, inputs: InputSet, segments: int | None = None, n_modes: int | None = None) -> ModelRecipe:
    return ModelRecipe(design.spec, tuple(float(x) for x in v), design.segments if segments is None else int(segments), design.boundary,
                       inputs, design.n_modes if n_modes is None else int(n_modes), design.config)
