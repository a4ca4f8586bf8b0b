"""Reliability of the frequency requirement: first-order mean and standard deviation of the lowest frequencies under
scattered structural inputs, the constraint mean - beta sigma >= f_min and its exact gradient in the sizing.

Every scattered input q multiplies one part of the affine model (optimize/design/sizing.py) by a factor 1 + p_q
(E[p_q] = 0, std s_q): joint springs (a mask of k0), the tube modulus (EA, EI and GJ of the beam springs: E and G together), the tube
density (the per-group mass matrices), the tube wall (t -> t (1 + p): A and I through tube_section) or the fixed
masses (hinge nodes, collars: body blocks of M0). So at design x

    k(x, p) = k0 (1 + sum_q p_q m_q) + B c(x, p),    M(x, p) = M0 (1 + sum_q p_q w_q) + sum_g e_g(x, p) M_g,

and the first-order (mean-value) moments of an eigenvalue lambda_i are mu = lambda_i(x, 0) and
sigma^2 = sum_q s_q^2 (d lambda_i / d p_q)^2 with d lambda / d p_q = (G phi)^T diag(dk/dp_q) (G phi) - lambda phi^T dM/dp_q phi.
f = sqrt(lambda) / 2 pi carries them to Hz. The reliability constraint is mu_f - beta sigma_f >= f_min,
beta = Phi^-1(target): exact for a Gaussian f, which first order makes it.

The gradient of sigma in the sizing needs the mixed second derivatives d^2 lambda / d p_q d x_j; their weighted sum
over q (the weights s_q^2 d lambda / d p_q) needs one adjoint solve per mode instead of Nelson's eigenvector derivative
per variable: with r = sum_q w_q (dK/dp_q - lambda dM/dp_q) phi and (K - lambda M) a = r - (phi^T r) M phi, a M-orthogonal
to the mode (a bordered system, factorised once per mode),

    sum_q w_q d^2 lambda / d p_q d x_j = explicit terms - 2 a^T (dK/dx_j - lambda dM/dx_j) phi - (phi^T r) phi^T dM/dx_j phi.

A repeated eigenvalue (a cluster within sizing.CLUSTER_RTOL, the ring's symmetric pairs) gets the cluster's trace / r of
its r x r sensitivity matrices, as `sizing.eigen` does, and its adjoint is M-orthogonal to the whole cluster. See
docs/design.md, *Reliability-based design*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.stats import norm

from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.design.sizing import CLUSTER_RTOL, SIZED_GROUPS, AffineStructure, GroupSizing, clusters_of
from tsdtm_drake.structure.modal import solve_eigen

KINDS = ("joint", "modulus", "density", "wall", "fixed_mass")
COUPLING_KINDS = ("hinge", "slide", "interface")
MODULUS_CONSTANTS = np.ones(3 * len(SIZED_GROUPS))  # the tube modulus scales EA, EI and GJ (E and G = E / (2 (1 + nu)) together)
SPRING_DIRECTIONS = {"rotation": (0, 1, 2), "translation": (3, 4, 5), "off_axis_rotation": (0, 1), "axis_rotation": (2,), "all": tuple(range(6))}


@dataclass(frozen=True)
class ScatterInput:
    """One scattered input: the factor 1 + p on a part of the model, p with standard deviation `std` (relative).

    kind joint: `couplings` (hinge | slide | interface) and `directions` (SPRING_DIRECTIONS) of k0; modulus, density, wall:
    `groups` (sized groups, empty = all); fixed_mass: `bodies` (body groups of M0: a sized group's hinge nodes, 'collar')."""

    name: str
    kind: str
    std: float
    couplings: tuple[str, ...] = ()
    directions: str = "all"
    groups: tuple[str, ...] = ()
    bodies: tuple[str, ...] = ()
    distribution: str = "normal"  # normal | lognormal (of the factor 1 + p, mean 1) | uniform (mean 1, this std)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError("uncertainty", f"input '{self.name}': kind must be one of {', '.join(KINDS)}, got '{self.kind}'")
        if not (math.isfinite(self.std) and self.std >= 0):
            raise InputError("uncertainty", f"input '{self.name}': the standard deviation must be finite and >= 0, got {self.std}")
        if self.directions not in SPRING_DIRECTIONS:
            raise InputError("uncertainty", f"input '{self.name}': directions must be one of {', '.join(SPRING_DIRECTIONS)}")
        if self.distribution not in ("normal", "lognormal", "uniform"):
            raise InputError("uncertainty", f"input '{self.name}': unknown distribution '{self.distribution}'")
        bad = [c for c in self.couplings if c not in COUPLING_KINDS]
        if bad:
            raise InputError("uncertainty", f"input '{self.name}': unknown coupling kind '{bad[0]}'")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n draws of p (the factor minus 1)."""
        s = self.std
        if s == 0:
            return np.zeros(n)
        if self.distribution == "normal":
            return rng.normal(0.0, s, n)
        if self.distribution == "uniform":
            h = math.sqrt(3.0) * s
            return rng.uniform(-h, h, n)
        sig = math.sqrt(math.log1p(s * s))  # lognormal factor with mean 1 and std s
        return np.exp(rng.normal(-0.5 * sig * sig, sig, n)) - 1.0


def beta_of(target: float) -> float:
    """beta = Phi^-1(target) of a reliability target 0 < target < 1."""
    if not (isinstance(target, float | int) and math.isfinite(target) and 0.0 < target < 1.0):
        raise InputError("reliability", f"must be a probability strictly between 0 and 1, got {target}")
    return float(norm.ppf(target))


BRANCHES = 2  # the lowest pair's failure branches the reliability-based design constrains (pair_margins)


def branch_beta(target: float, branches: int = BRANCHES) -> float:
    """beta of each of `branches` failure branches whose probabilities add up to at most 1 - target (Bonferroni):
    Phi^-1(1 - (1 - target) / branches); 2.576 for 0.99 and two branches."""
    beta_of(target)
    return beta_of(1.0 - (1.0 - target) / branches)


def branch_axis(theta: float) -> int:
    """The mode of the lowest pair (0 or 1) a branch at psi = cos(theta) phi_1 + sin(theta) phi_2 lies nearer to."""
    return 0 if abs(math.cos(theta)) >= abs(math.sin(theta)) else 1


def by_axis(branches: list) -> list:
    """The pair's branches ordered by the mode they lie nearer to (mode 1's first; two near one mode: the nearer first),
    so a row keeps its branch when the branches' values cross."""
    return sorted(branches, key=lambda b: -abs(math.cos(b.theta)))


# ---- the inputs on one affine model ------------------------------------------------------------
@dataclass
class Tangents:
    """The inputs' first derivatives of k and M at one sizing (p = 0), and their derivatives in the sizing x.

    Per input q: dk/dp_q = B c[q] + k0 * m[q]; dM/dp_q = sum_g e[q, g] M_g + M0 restricted to the bodies w[q];
    dc[q] = d c[q] / dx (3 ng x nx), de[q] = d e[q] / dx (2 ng x nx)."""

    std: np.ndarray
    c: np.ndarray  # (nq, 3 ng)
    dc: np.ndarray  # (nq, 3 ng, nx)
    m: np.ndarray  # (nq, springs)
    e: np.ndarray  # (nq, 2 ng)
    de: np.ndarray  # (nq, 2 ng, nx)
    w: np.ndarray  # (nq, bodies) 0/1 on M0's body blocks


def _wall_terms(sizing: GroupSizing) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t d(cK)/dt and t d(cM)/dt per group (the relative wall tangent) and their derivatives in x = (od, wall) per group."""
    mat = sizing.material
    od, t = np.asarray(sizing.od, float), np.asarray(sizing.wall, float)
    e, g, rho = mat.youngs_modulus, mat.shear_modulus, mat.density
    di = od - 2 * t
    ta = math.pi * t * di  # t dA/dt
    ti = math.pi / 8 * t * di**3  # t dI/dt
    dta = np.stack([math.pi * t, math.pi * (od - 4 * t)], axis=-1)  # d(t dA/dt)/d(od, t)
    dti = np.stack([math.pi / 8 * 3 * t * di**2, math.pi / 8 * (di**3 - 6 * t * di**2)], axis=-1)
    ng = len(od)
    ck, cm = np.zeros(3 * ng), np.zeros(2 * ng)
    dck, dcm = np.zeros((3 * ng, 2 * ng)), np.zeros((2 * ng, 2 * ng))
    ck[0::3], ck[1::3], ck[2::3] = e * ta, e * ti, 2 * g * ti
    cm[0::2], cm[1::2] = rho * ta, rho * ti
    for gi in range(ng):
        sl = slice(2 * gi, 2 * gi + 2)
        dck[3 * gi, sl], dck[3 * gi + 1, sl], dck[3 * gi + 2, sl] = e * dta[gi], e * dti[gi], 2 * g * dti[gi]
        dcm[2 * gi, sl], dcm[2 * gi + 1, sl] = rho * dta[gi], rho * dti[gi]
    return ck, cm, dck, dcm


def _group_mask(model: AffineStructure, groups: tuple[str, ...], per: int) -> np.ndarray:
    unknown = [g for g in groups if g not in model.groups]
    if unknown:
        raise InputError("uncertainty", f"unknown member group '{unknown[0]}' (one of {', '.join(model.groups)})")
    sel = np.array([not groups or g in groups for g in model.groups], float)
    return np.repeat(sel, per)


def _body_groups(model: AffineStructure) -> np.ndarray:
    return np.array([model.structure.segments[n].group for n in model.free])


def tangents(model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput]) -> Tangents:
    ck, cm, dck, dcm = sizing.constants()
    wk, wm, dwk, dwm = _wall_terms(sizing)
    ns, nq, nx = model.G.shape[0], len(inputs), dck.shape[1]
    ng = len(model.groups)
    out = Tangents(np.array([i.std for i in inputs], float), np.zeros((nq, 3 * ng)), np.zeros((nq, 3 * ng, nx)), np.zeros((nq, ns)),
                   np.zeros((nq, 2 * ng)), np.zeros((nq, 2 * ng, nx)), np.zeros((nq, len(model.free))))
    kinds = np.array([c.kind for c in model.structure.couplings])[model.spring_coupling]
    bodies = _body_groups(model)
    for q, inp in enumerate(inputs):
        if inp.kind == "joint":
            sel = np.isin(kinds, inp.couplings or COUPLING_KINDS) & np.isin(model.spring_direction, SPRING_DIRECTIONS[inp.directions])
            out.m[q] = sel.astype(float)
        elif inp.kind == "modulus":
            mk = _group_mask(model, inp.groups, 3) * MODULUS_CONSTANTS
            out.c[q], out.dc[q] = ck * mk, dck * mk[:, None]
        elif inp.kind == "density":
            mm = _group_mask(model, inp.groups, 2)
            out.e[q], out.de[q] = cm * mm, dcm * mm[:, None]
        elif inp.kind == "wall":
            mk, mm = _group_mask(model, inp.groups, 3), _group_mask(model, inp.groups, 2)
            out.c[q], out.dc[q], out.e[q], out.de[q] = wk * mk, dwk * mk[:, None], wm * mm, dwm * mm[:, None]
        else:  # fixed_mass
            known = set(bodies) - {"spacecraft"}
            bad = [b for b in inp.bodies if b not in known]
            if bad:
                raise InputError("uncertainty", f"unknown body group '{bad[0]}' (one of {', '.join(sorted(known))})")
            out.w[q] = np.isin(bodies, inp.bodies or sorted(known)).astype(float)
    return out


def perturbed(model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput], p: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """K and M of the model with every input's factor 1 + p_q applied exactly (the wall through the section, not linearised)."""
    p = np.asarray(p, float)
    wall_f = np.ones(len(model.groups))
    e_f, rho_f = np.ones(3 * len(model.groups)), np.ones(2 * len(model.groups))
    k0 = model.k0.copy()
    kinds = np.array([c.kind for c in model.structure.couplings])[model.spring_coupling]
    bodies = _body_groups(model)
    m0_f = np.ones(len(model.free))
    for q, inp in enumerate(inputs):
        if inp.kind == "joint":
            sel = np.isin(kinds, inp.couplings or COUPLING_KINDS) & np.isin(model.spring_direction, SPRING_DIRECTIONS[inp.directions])
            k0 = k0 * np.where(sel, 1.0 + p[q], 1.0)
        elif inp.kind == "modulus":
            e_f = e_f * (1.0 + p[q] * _group_mask(model, inp.groups, 3) * MODULUS_CONSTANTS)
        elif inp.kind == "density":
            rho_f = rho_f * (1.0 + p[q] * _group_mask(model, inp.groups, 2))
        elif inp.kind == "wall":
            wall_f = wall_f * (1.0 + p[q] * _group_mask(model, inp.groups, 1))
        else:
            known = sorted(set(bodies) - {"spacecraft"})
            m0_f = m0_f * np.where(np.isin(bodies, inp.bodies or known), 1.0 + p[q], 1.0)
    sz = GroupSizing(sizing.od, np.asarray(sizing.wall, float) * wall_f, sizing.material)
    ck, cm, _, _ = sz.constants()
    k = (model.G.T @ sp.diags(k0 + model.B @ (ck * e_f)) @ model.G).tocsr()
    d = sp.diags(np.repeat(np.sqrt(m0_f), 6))
    m = d @ model.M0 @ d
    for c, mj in zip(cm * rho_f, model.Mj, strict=True):
        m = m + c * mj
    return k, m.tocsr()


# ---- first-order moments and the reliability constraint ---------------------------------------
@dataclass
class Moments:
    """First-order moments of the lowest frequencies at one design (Hz) and the reliability margin with its gradient."""

    freq: np.ndarray  # mu_f per mode (the nominal frequencies)
    std: np.ndarray  # sigma_f per mode
    dfdp: np.ndarray  # d f_i / d p_q (modes x inputs)
    d_freq: np.ndarray | None = None  # d mu_f / dx (modes x nx)
    d_std: np.ndarray | None = None  # d sigma_f / dx
    clusters: list[list[int]] = field(default_factory=list)
    pair: PairMargin | None = None  # f1 = min of the lowest pair: its first-order quantile (`pair_margin`), when asked
    branches: list[PairMargin] = field(default_factory=list)  # the pair's failure branches (`pair_margins`), when asked

    def margin(self, beta: float) -> np.ndarray:
        return self.freq - beta * self.std

    def d_margin(self, beta: float) -> np.ndarray:
        return self.d_freq - beta * self.d_std


@dataclass(frozen=True)
class AngleScatter:
    """The deployed-angle error (an offset in rad, std `std`) through the models at angle +- h (same spring and body order):
    dK/dtheta = G'^T diag(k) G + G^T diag(k) G' + G^T diag(k') G, dM/dtheta = M', with G', k' (= k0' + B' cK) and M' by central
    differences of the affine pieces (sizing.geometry_sensitivity's pencil form), so affine in the sizing like the others."""

    plus: AffineStructure
    minus: AffineStructure
    h: float
    std: float


def moments(model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput], n_modes: int, with_grad: bool = True,
            angle: AngleScatter | None = None, eig: tuple[np.ndarray, np.ndarray] | None = None, cluster_rtol: float = CLUSTER_RTOL) -> Moments:
    """Mean, standard deviation and (with_grad) their exact derivatives in the sizing x of the lowest n_modes frequencies;
    `angle` adds the deployed-angle error as one more input (its column last in `dfdp`); `eig`: the lowest eigenpairs
    (lam, M-normalised phi) of this model and sizing when already solved (sizing.eigen's), else solved here (one more)."""
    if model.boundary != "cantilever":
        raise InputError("boundary", "the reliability constraint is implemented for the cantilevered ring (its stiffness matrix has no rigid modes)")
    ck, cm, dck, dcm = sizing.constants()
    k, m = model.stiffness(ck), model.mass(cm)
    if eig is None:
        lam, phi, _ = solve_eigen(k, m, min(n_modes + 1, model.n_dof - 1), model.boundary)
        phi = phi / np.sqrt(np.einsum("ij,ij->j", phi, m @ phi))[None, :]
    else:
        lam, phi = eig
    tg = tangents(model, sizing, inputs)
    nq, nx = len(inputs), dck.shape[1]
    std = tg.std if angle is None else np.r_[tg.std, angle.std]
    B, G = model.B, model.G
    kvec = model.k0 + B @ ck
    mj = model.Mj
    nb = len(model.free)
    if angle is not None:
        h2 = 2 * angle.h
        dG = (angle.plus.G - angle.minus.G) / h2
        dk0, dB = (angle.plus.k0 - angle.minus.k0) / h2, (angle.plus.B - angle.minus.B) / h2
        dM0 = (angle.plus.M0 - angle.minus.M0) / h2
        dMj = [(a - b) / h2 for a, b in zip(angle.plus.Mj, angle.minus.Mj, strict=True)]
        dkvec = dk0 + dB @ ck
        dMfull = dM0
        for c, x in zip(cm, dMj, strict=True):
            dMfull = dMfull + c * x
    gphi = G @ phi
    clusters = clusters_of(lam, cluster_rtol)
    nt = len(std)
    slam = np.zeros((len(lam), nt))  # d lambda / d p
    dlam = np.zeros((len(lam), nx))
    d_slam_w = np.zeros((len(lam), nx))  # sum_q w_q d^2 lambda / dp_q dx
    for cl in clusters:
        if cl[0] >= n_modes:
            break
        P = phi[:, cl]
        gp = gphi[:, cl]
        lam_c = float(np.mean(lam[cl]))
        r_ = len(cl)
        mp = [x @ P for x in mj]  # M_g Phi
        sm = np.array([P.T @ x for x in mp])  # (2ng, r, r)
        m0p = model.M0 @ P
        pb = np.einsum("di,dj->dij", P, m0p).reshape(nb, 6, r_, r_).sum(axis=1)  # per body block of Phi^T M0 Phi
        pb = 0.5 * (pb + np.transpose(pb, (0, 2, 1)))
        gg = np.einsum("si,sj->sij", gp, gp)  # (springs, r, r)
        bgg = np.asarray(B.T @ gg.reshape(len(gg), -1)).reshape(-1, r_, r_)  # (3 ng, r, r)
        k0gg = model.k0[:, None, None] * gg
        # sensitivity matrices (r x r) of the inputs and of the sizing, trace / r
        s_q = (np.einsum("qc,cij->qij", tg.c, bgg) + np.einsum("qs,sij->qij", tg.m, k0gg)
               - lam_c * (np.einsum("qg,gij->qij", tg.e, sm) + np.einsum("qb,bij->qij", tg.w, pb)))
        s_x = np.einsum("cx,cij->xij", dck, bgg) - lam_c * np.einsum("gx,gij->xij", dcm, sm)
        sq = np.trace(s_q, axis1=1, axis2=2) / r_
        lx = np.trace(s_x, axis1=1, axis2=2) / r_
        if angle is not None:
            dgp = dG @ P
            cross = np.einsum("si,sj->sij", gp, dgp)
            cross = cross + np.transpose(cross, (0, 2, 1))  # (G phi_i)(G' phi_j) + (G' phi_i)(G phi_j)
            dmp = [x @ P for x in dMj]
            s_t = (np.einsum("s,sij->ij", kvec, cross) + np.einsum("s,sij->ij", dkvec, gg) - lam_c * (P.T @ (dMfull @ P)))
            sq = np.r_[sq, np.trace(s_t) / r_]
        for i in cl:
            slam[i], dlam[i] = sq, lx
        if not with_grad:
            continue
        wq = std**2 * sq  # weights of d(sigma_lambda^2) / 2
        wa = wq[nq:]
        wq = wq[:nq]
        cbar, mbar, ebar, wbar = wq @ tg.c, wq @ tg.m, wq @ tg.e, wq @ tg.w
        dcbar, debar = np.einsum("q,qcx->cx", wq, tg.dc), np.einsum("q,qgx->gx", wq, tg.de)
        # explicit terms (trace / r)
        lin_m = np.einsum("g,gii->", ebar, sm) + np.einsum("b,bii->", wbar, pb)
        expl = np.einsum("cx,cii->x", dcbar, bgg) - lx * lin_m - lam_c * np.einsum("gx,gii->x", debar, sm)
        # the adjoint's right-hand sides r_i = sum_q w_q (dK_q - lam dM_q) phi_i
        R = G.T @ ((B @ cbar + model.k0 * mbar)[:, None] * gp) - lam_c * (sum(e_ * x for e_, x in zip(ebar, mp, strict=True))
                                                                          + np.repeat(wbar, 6)[:, None] * m0p)
        if angle is not None:
            wt = float(wa[0])
            dBgg = np.asarray(dB.T @ gg.reshape(len(gg), -1)).reshape(-1, r_, r_)
            bcross = np.asarray(B.T @ cross.reshape(len(cross), -1)).reshape(-1, r_, r_)
            smd = np.array([P.T @ x for x in dmp])
            expl = expl + wt * (np.einsum("cx,cii->x", dck, bcross + dBgg) - lx * np.trace(P.T @ (dMfull @ P))
                                - lam_c * np.einsum("gx,gii->x", dcm, smd))
            R = R + wt * (dG.T @ (kvec[:, None] * gp) + G.T @ (kvec[:, None] * dgp) + G.T @ (dkvec[:, None] * gp) - lam_c * (dMfull @ P))
        expl = expl / r_
        # (K - lam M) a_i = r_i - M Phi (Phi^T r_i), a_i M-orthogonal to the cluster: one bordered factorisation
        mP = m @ P
        R_perp = R - mP @ (P.T @ R)
        n = k.shape[0]
        bord = sp.bmat([[(k - lam_c * m).tocsc(), sp.csc_matrix(mP)], [sp.csc_matrix(mP.T), None]], format="csc")
        A = sla.splu(bord).solve(np.vstack([R_perp, np.zeros((r_, r_))]))[:n]
        ga = G @ A
        ak = np.einsum("si,si->s", ga, gp)  # sum_i (G a_i)(G phi_i)
        am = np.array([np.einsum("di,di->", A, x) for x in mp])  # sum_i a_i^T M_g phi_i
        pr = P.T @ R  # the normalisation Phi^T M Phi = I adds -tr(Phi^T dM/dx_j Phi  Phi^T R)
        adj = -2.0 * (B.T @ ak @ dck - lam_c * am @ dcm) - np.einsum("gik,ki,gx->x", sm, pr, dcm)
        for i in cl:
            d_slam_w[i] = expl + adj / r_
    keep = slice(0, n_modes)
    lam, slam, dlam, d_slam_w = lam[keep], slam[keep], dlam[keep], d_slam_w[keep]
    f = np.sqrt(np.maximum(lam, 0.0)) / (2 * math.pi)
    c8 = 8 * math.pi**2 * np.maximum(f, 1e-300)
    sig_l = np.sqrt((slam**2) @ (std**2))
    out = Moments(f, sig_l / c8, slam / c8[:, None], clusters=[c for c in clusters if len(c) > 1 and c[0] < n_modes])
    if with_grad:
        df = dlam / c8[:, None]
        dsig_l = np.where(sig_l[:, None] > 0, d_slam_w / np.maximum(sig_l, 1e-300)[:, None], 0.0)
        out.d_freq = df
        out.d_std = dsig_l / c8[:, None] - (sig_l / c8)[:, None] * df / np.maximum(f, 1e-300)[:, None]
    return out


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion k / n."""
    from scipy.stats import beta as beta_dist

    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta_dist.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta_dist.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def sample_frequencies(model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput], p: np.ndarray, n_modes: int) -> np.ndarray:
    """The lowest n_modes frequencies (Hz) of the model with the inputs' factors p applied (one sample)."""
    k, m = perturbed(model, sizing, inputs, p)
    lam, _, _ = solve_eigen(k, m, n_modes, model.boundary)
    return np.sqrt(np.maximum(lam[:n_modes], 0.0)) / (2 * math.pi)


# ---- a reduced model for the Monte Carlo ------------------------------------------------------
class ReducedModel:
    """K(p), M(p) of `perturbed` projected on a fixed basis V (Rayleigh-Ritz): the lowest `n_basis_modes` nominal modes
    and, for each of the lowest n_modes, the static responses K^-1 (dK/dp_q - lambda dM/dp_q) phi of every input (the
    directions the inputs move the mode in, to first order). K(p) and M(p) are affine in the joint factors, the group
    constants cK(p), cM(p) and the fixed-mass factors, so V^T K(p) V is a sum of precomputed r x r parts and one sample
    costs an r x r eigenproblem. The Ritz values are upper bounds whose error is second order in the modes' distance to
    span(V); `frequencies` is checked against full solves of samples (tests, docs/design.md). The deployed-angle error
    enters to first order, lambda_i + d s_i (as uncertainty/structural.py's model), s_i from `moments`."""

    def __init__(self, model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput], n_modes: int,
                 angle_slope: np.ndarray | None = None, n_basis_modes: int = 8) -> None:
        import scipy.linalg as la

        self.model, self.sizing, self.inputs, self.n_modes = model, sizing, list(inputs), n_modes
        self.angle_slope = None if angle_slope is None else np.asarray(angle_slope, float)
        ck, cm, _, _ = sizing.constants()
        k, m = model.stiffness(ck), model.mass(cm)
        lam, phi, _ = solve_eigen(k, m, max(n_basis_modes, n_modes), model.boundary)
        phi = phi / np.sqrt(np.einsum("ij,ij->j", phi, m @ phi))[None, :]
        tg = tangents(model, sizing, self.inputs)
        lu = sla.splu(k.tocsc())
        cols = [phi]
        mp = [mj @ phi[:, :n_modes] for mj in model.Mj]
        m0p = model.M0 @ phi[:, :n_modes]
        gp = model.G @ phi[:, :n_modes]
        for q in range(len(self.inputs)):
            dk = model.B @ tg.c[q] + model.k0 * tg.m[q]
            rhs = model.G.T @ (dk[:, None] * gp) - lam[None, :n_modes] * (sum(e_ * x for e_, x in zip(tg.e[q], mp, strict=True))
                                                                          + np.repeat(tg.w[q], 6)[:, None] * m0p)
            if np.any(rhs):
                cols.append(lu.solve(np.asarray(rhs)))
        V, _ = la.qr(np.hstack(cols), mode="economic")
        self.V = V
        gv = model.G @ V
        kinds = np.array([c.kind for c in model.structure.couplings])[model.spring_coupling]
        self._joint = [np.isin(kinds, i.couplings or COUPLING_KINDS) & np.isin(model.spring_direction, SPRING_DIRECTIONS[i.directions])
                       if i.kind == "joint" else None for i in self.inputs]

        def kr(springs: np.ndarray) -> np.ndarray:
            return (gv * springs[:, None]).T @ gv

        bodies = _body_groups(model)
        self._kb = [kr(np.asarray(model.B[:, i].toarray()).ravel()) for i in range(model.B.shape[1])]
        self._mj = [V.T @ (mj @ V) for mj in model.Mj]
        self._fixed_mass = [np.isin(bodies, i.bodies or sorted(set(bodies) - {"spacecraft"})) if i.kind == "fixed_mass" else None
                            for i in self.inputs]
        # k0 and M0 split into the parts the factors multiply (joint masks and body sets may overlap: products of factors)
        self._k0_parts, self._m0_parts = {}, {}
        keys = np.array([sum(1 << q for q, msk in enumerate(self._joint) if msk is not None and msk[s]) for s in range(len(model.k0))])
        for key in np.unique(keys):
            self._k0_parts[int(key)] = kr(np.where(keys == key, model.k0, 0.0))
        bkeys = np.array([sum(1 << q for q, msk in enumerate(self._fixed_mass) if msk is not None and msk[b]) for b in range(len(bodies))])
        for key in np.unique(bkeys):
            d = sp.diags(np.repeat((bkeys == key).astype(float), 6))
            self._m0_parts[int(key)] = V.T @ (d @ model.M0 @ V)

    def frequencies(self, p: np.ndarray, angle_offset: float = 0.0) -> np.ndarray:
        """The lowest n_modes frequencies (Hz) at factors 1 + p (and the angle offset, rad), sorted."""
        import scipy.linalg as la

        p = np.asarray(p, float)
        wall_f = np.ones(len(self.model.groups))
        e_f, rho_f = np.ones(3 * len(self.model.groups)), np.ones(2 * len(self.model.groups))
        for q, inp in enumerate(self.inputs):
            if inp.kind == "modulus":
                e_f = e_f * (1.0 + p[q] * _group_mask(self.model, inp.groups, 3) * MODULUS_CONSTANTS)
            elif inp.kind == "density":
                rho_f = rho_f * (1.0 + p[q] * _group_mask(self.model, inp.groups, 2))
            elif inp.kind == "wall":
                wall_f = wall_f * (1.0 + p[q] * _group_mask(self.model, inp.groups, 1))
        sz = GroupSizing(self.sizing.od, np.asarray(self.sizing.wall, float) * wall_f, self.sizing.material)
        ck, cm, _, _ = sz.constants()

        def factor(key: int) -> float:
            return float(np.prod([1.0 + p[q] for q in range(len(self.inputs)) if key >> q & 1]))

        kr = sum(factor(key) * part for key, part in self._k0_parts.items())
        kr = kr + sum(c * part for c, part in zip(ck * e_f, self._kb, strict=True))
        mr = sum(factor(key) * part for key, part in self._m0_parts.items())
        mr = mr + sum(c * part for c, part in zip(cm * rho_f, self._mj, strict=True))
        lam = la.eigh(0.5 * (kr + kr.T), 0.5 * (mr + mr.T), eigvals_only=True, subset_by_index=[0, self.n_modes - 1])
        if self.angle_slope is not None and angle_offset:
            lam = np.sort(lam + angle_offset * self.angle_slope[:self.n_modes])
        return np.sqrt(np.maximum(lam, 0.0)) / (2 * math.pi)


# ---- the lowest pair: first-order PMA of f1 = min of the pair ------------------------------------
@dataclass
class PairMargin:
    """min over unit psi in span(phi_1, phi_2) of f_psi - beta sigma_f(psi) (`pair_margin`) and its sizing gradient."""

    value: float  # Hz
    grad: np.ndarray | None  # d value / dx
    theta: float  # psi = cos(theta) phi_1 + sin(theta) phi_2 at the minimum
    f_hz: float  # f of psi's Rayleigh quotient
    std_hz: float  # sigma_f(psi)


def _pair_parts(model, sizing, inputs, angle, P):
    """Per input q (the angle last): K_q P, M_q P (n x 2) and the 2 x 2 Phi^T K_q Phi, Phi^T M_q Phi."""
    ck, cm, _, _ = sizing.constants()
    tg = tangents(model, sizing, inputs)
    G, B = model.G, model.B
    gp = G @ P
    mp = [x @ P for x in model.Mj]
    m0p = model.M0 @ P
    kq, mq = [], []
    for q in range(len(inputs)):
        kq.append(G.T @ ((B @ tg.c[q] + model.k0 * tg.m[q])[:, None] * gp))
        mq.append(sum(e_ * x for e_, x in zip(tg.e[q], mp, strict=True)) + np.repeat(tg.w[q], 6)[:, None] * m0p)
    std = tg.std
    ang = None
    if angle is not None:
        h2 = 2 * angle.h
        dG = (angle.plus.G - angle.minus.G) / h2
        dB = (angle.plus.B - angle.minus.B) / h2
        dkvec = (angle.plus.k0 - angle.minus.k0) / h2 + dB @ ck
        dMj = [(a - b) / h2 for a, b in zip(angle.plus.Mj, angle.minus.Mj, strict=True)]
        dM = (angle.plus.M0 - angle.minus.M0) / h2
        for c, x in zip(cm, dMj, strict=True):
            dM = dM + c * x
        kvec = model.k0 + B @ ck
        dgp = dG @ P
        kq.append(dG.T @ (kvec[:, None] * gp) + G.T @ (kvec[:, None] * dgp) + G.T @ (dkvec[:, None] * gp))
        mq.append(dM @ P)
        std = np.r_[std, angle.std]
        ang = (dG, dB, dMj)
    Kq = np.array([P.T @ x for x in kq])
    Mq = np.array([P.T @ x for x in mq])
    return tg, std, kq, mq, 0.5 * (Kq + np.transpose(Kq, (0, 2, 1))), 0.5 * (Mq + np.transpose(Mq, (0, 2, 1))), ang


def _f_minus_beta_sigma(theta: np.ndarray, lam2: np.ndarray, Kq: np.ndarray, Mq: np.ndarray, std: np.ndarray, beta: float):
    w = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (t, 2)
    L = w[:, 0] ** 2 * lam2[0] + w[:, 1] ** 2 * lam2[1]
    kk = np.einsum("ta,qab,tb->tq", w, Kq, w)
    mm = np.einsum("ta,qab,tb->tq", w, Mq, w)
    t = kk - L[:, None] * mm
    sig_l = np.sqrt((t**2) @ (std**2))
    f = np.sqrt(np.maximum(L, 0.0)) / (2 * math.pi)
    return f - beta * sig_l / (8 * math.pi**2 * f), f, sig_l


def _pair_minima(lam2: np.ndarray, Kq: np.ndarray, Mq: np.ndarray, std: np.ndarray, beta: float) -> list[float]:
    """Every local minimum theta of f_psi - beta sigma_f(psi) on the pair's circle (period pi), refined to 1e-12 rad and
    sorted by value (lowest first)."""
    from scipy.optimize import minimize_scalar

    n = 360
    grid = np.arange(n) * (math.pi / n)
    val = _f_minus_beta_sigma(grid, lam2, Kq, Mq, std, beta)[0]
    idx = [i for i in range(n) if val[i] <= val[i - 1] and val[i] <= val[(i + 1) % n]]
    out: list[tuple[float, float]] = []
    for i in idx:
        res = minimize_scalar(lambda th: float(_f_minus_beta_sigma(np.array([th]), lam2, Kq, Mq, std, beta)[0][0]),
                              bounds=(grid[i] - grid[1], grid[i] + grid[1]), method="bounded", options={"xatol": 1e-12})
        th = float(res.x) % math.pi
        if all(abs(math.remainder(th - t, math.pi)) > 1e-6 for t, _ in out):
            out.append((th, float(res.fun)))
    return [t for t, _ in sorted(out, key=lambda x: x[1])]


def pair_margins(model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput], beta: float, eig: tuple[np.ndarray, np.ndarray],
                 with_grad: bool = True, angle: AngleScatter | None = None, rows: int | None = None) -> list[PairMargin]:
    """f_psi - beta sigma_f(psi) at every local minimum over unit psi in span(phi_1, phi_2) (`pair_margin`: the lowest is the
    first-order P-quantile of f1 = min of the pair), lowest first, each with its exact sizing gradient (the envelope theorem
    holds at any stationary psi).

    Each local minimum is one branch of the pair's failure domain (its most probable failure point on the linearised
    model): the reliability-based design constrains every branch, so the pair's failure probability is at most the sum of
    the branches' (Bonferroni). Where the two branches' values cross, the lowest one alone (`pair_margin`) has a kink, two
    rows do not. `rows`: return exactly that many, when fewer local minima exist the rest are the per-mode margins of the
    pair's other eigenvector (`moments`: mu - beta sigma, exact gradient), which lie above the lowest minimum."""
    ck, cm, dck, dcm = sizing.constants()
    lam, phi = eig
    P = phi[:, :2]
    lam2 = np.asarray(lam[:2], float)
    tg, std, kq, mq, Kq, Mq, ang = _pair_parts(model, sizing, inputs, angle, P)
    thetas = _pair_minima(lam2, Kq, Mq, std, beta)
    if rows is not None:
        thetas = thetas[:rows]
    outs = []
    for th in thetas:
        v_, f_, sl_ = _f_minus_beta_sigma(np.array([th]), lam2, Kq, Mq, std, beta)
        outs.append(PairMargin(float(v_[0]), None, th, float(f_[0]), float(sl_[0]) / (8 * math.pi**2 * float(f_[0]))))
    if with_grad:
        _pair_gradients(model, sizing, tg, std, kq, mq, ang, P, lam2, beta, outs)
    if rows is not None and len(outs) < rows:
        mo = moments(model, sizing, inputs, 2, with_grad=with_grad, angle=angle, eig=eig)
        for th in thetas:  # the eigenvector axis farthest from the minimum found
            a = 1 if abs(math.cos(th)) >= abs(math.sin(th)) else 0
            outs.append(PairMargin(float(mo.margin(beta)[a]), mo.d_margin(beta)[a] if with_grad else None, a * math.pi / 2,
                                   float(mo.freq[a]), float(mo.std[a])))
            if len(outs) == rows:
                break
    return outs


def pair_margin(model: AffineStructure, sizing: GroupSizing, inputs: list[ScatterInput], beta: float, eig: tuple[np.ndarray, np.ndarray],
                with_grad: bool = True, angle: AngleScatter | None = None) -> PairMargin:
    """The first-order P-quantile of f1 = min of the lowest pair (the performance-measure form of FORM on the pair's
    linearised model).

    To first order in the inputs u (standard normal), the lowest eigenvalue of the pair is the minimum over unit psi in
    span(phi_1, phi_2) of the perturbed Rayleigh quotient L(psi) + sum_q u_q s_q t_q(psi), t_q = psi^T (dK_q - L dM_q) psi.
    The smallest value of f on the sphere |u| = beta is therefore min over psi of f_psi - beta sigma_f(psi),
    sigma_f = |(s_q t_q)| / (8 pi^2 f_psi): the two minimisations commute. For a well separated pair the minimum is at
    psi ~ phi_1 (mu - beta sigma of mode 1 plus the pair's mixing, second order); for a coalesced pair (the deterministic
    optimum's f1 = f2) it is the worst combination, which per-mode sigmas (undefined there) miss. The value is basis-free and
    its gradient exact by the envelope theorem: the explicit derivative at fixed psi, psi's normalisation, and psi's
    motion out of the pair's subspace from one bordered adjoint solve per mode (K - lam_a M, bordered by M Phi). It is
    the lowest of `pair_margins`, whose branches cross with a kink: the reliability-based SQP constrains each branch."""
    return pair_margins(model, sizing, inputs, beta, eig, with_grad=with_grad, angle=angle, rows=1)[0]


def _pair_gradients(model, sizing, tg, std, kq, mq, ang, P, lam2, beta, outs: list[PairMargin]) -> None:
    """The exact sizing gradient of each stationary point of the pair margin (`pair_margin`'s docstring), in place: one
    bordered factorisation per mode of the pair for all of them."""
    ck, cm, dck, dcm = sizing.constants()
    G, B = model.G, model.B
    k, m = model.stiffness(ck), model.mass(cm)
    mP = m @ P
    n = k.shape[0]
    parts, rs = [], []
    for o in outs:
        th = o.theta
        w = np.array([math.cos(th), math.sin(th)])
        psi = P @ w
        L = float(w @ (lam2 * w))
        gpsi = G @ psi
        g2 = gpsi**2
        kpsi = np.array([psi @ x for x in (kq_ @ w for kq_ in kq)])
        mpsi = np.array([psi @ x for x in (mq_ @ w for mq_ in mq)])
        t = kpsi - L * mpsi
        sig_l = float(np.sqrt((t**2) @ (std**2)))
        c = std**2 * t  # d(sigma_l^2) / 2 = sum_q c_q dt_q
        bg2 = B.T @ g2  # (3 ng,)
        mgpsi = np.array([psi @ (x @ psi) for x in model.Mj])  # psi^T M_g psi
        dL = bg2 @ dck  # explicit d L / dx at fixed psi
        eps = -0.5 * (mgpsi @ dcm)  # the normalisation's scaling of psi
        # explicit d t_q / dx
        dk_q = np.einsum("c,qcx->qx", bg2, tg.dc)
        dm_q = np.einsum("g,qgx->qx", mgpsi, tg.de)
        if ang is not None:
            dG, dB, dMj = ang
            cross = 2 * (B.T @ (gpsi * (dG @ psi))) + dB.T @ g2
            dk_q = np.vstack([dk_q, cross @ dck])
            dm_q = np.vstack([dm_q, np.array([psi @ (x @ psi) for x in dMj]) @ dcm])
        dt = dk_q - np.outer(mpsi, dL) - L * dm_q
        dsum = c @ dt + (c @ (2 * t - 2 * L * mpsi)) * eps
        # psi's motion out of span(Phi): 2 psi_perp^T r, r = sum_q c_q (K_q - L M_q) psi
        r = sum(cq * (kq_ @ w - L * (mq_ @ w)) for cq, kq_, mq_ in zip(c, kq, mq, strict=True))
        rs.append(r - mP @ (P.T @ r))
        parts.append((w, L, sig_l, dL, eps, dsum))
    out_sub = np.zeros((len(outs), dck.shape[1]))
    if outs:
        R = np.column_stack(rs)
        for a in range(2):
            bord = sp.bmat([[(k - lam2[a] * m).tocsc(), sp.csc_matrix(mP)], [sp.csc_matrix(mP.T), None]], format="csc")
            Y = sla.splu(bord).solve(np.vstack([R, np.zeros((2, R.shape[1]))]))[:n]
            ga = G @ P[:, a]
            for j, (w, *_rest) in enumerate(parts):
                y = Y[:, j]
                ym = np.array([y @ (x @ P[:, a]) for x in model.Mj])
                out_sub[j] += w[a] * -(B.T @ ((G @ y) * ga) @ dck - lam2[a] * ym @ dcm)
    for j, (o, (_w, L, sig_l, dL, eps, dsum)) in enumerate(zip(outs, parts, strict=True)):
        f_psi = o.f_hz
        c8 = 8 * math.pi**2 * f_psi
        dsum = dsum + 2 * out_sub[j]
        dL_tot = dL + 2 * L * eps
        dsig_l = dsum / sig_l if sig_l > 0 else np.zeros_like(dsum)
        df = dL_tot / c8
        dsig_f = dsig_l / c8 - (sig_l / c8) * df / f_psi
        o.grad = df - beta * dsig_f
