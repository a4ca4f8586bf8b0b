"""Design optimisation of the deployed ring: responses, gradients and SQP (SNOPT via MathematicalProgram).

Design vector v = [D (m), deployed angle (rad), od_1, wall_1, ..., od_5, wall_5] for the sized member
groups (optimize/sizing.py: main scissors, chords, side scissors, supporting links, posts); the number
of units N is fixed per problem (an outer loop over N picks the best). Responses of one design:

* the lowest elastic frequencies (cantilever at the spacecraft post by default, free-free on request);
  sizing derivatives exact (eigenvalue sensitivities on the affine K, M), geometry derivatives by
  central differences of a rebuilt model (step GEOMETRY_STEP, relative);
* total mass (sizing: exact; geometry: central differences);
* stowed diameter and height, deployed height (model/envelope.py; geometry only);
* per group Euler and local shell buckling margins under the load case of tsdtm_drake/data/design.json.
  Each SNOPT run enforces the member forces linearised (value and adjoint Jacobian) at its start; `solve`
  re-linearises at the solution and repeats until the forces it enforced are within FORCE_TOL of those at
  its solution (a fixed point on the load redistribution, quadratically convergent).

Min-mass is solved on a coarse model (k elements per tube) with the geometry free, then the members are
re-sized on the k = 16 model (`solve_refined`); see docs/design.md, *Elements per tube*.

All requirements, bounds and the fairing are data (design.json); see docs/design.md.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from functools import cache

import numpy as np
import scipy.sparse.linalg as sla

from tsdtm_drake.config import Material, data_root
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.envelope import envelope
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.sizing import SIZED_GROUPS, AffineStructure, GroupSizing, affine_structure, eigen, geometry_sensitivity
from tsdtm_drake.optimize.snopt import solve_counted
from tsdtm_drake.structure.elements import build_structure

GEOMETRY_STEP = 1e-3  # relative central-difference step of D and the deployed angle
ACTIVE_TOL = 1e-3  # a constraint g >= 0 (scaled to O(1)) with g below this at the optimum is reported active
# A violation above this (relative: the constraints are scaled to O(1)) is infeasible (InputError). Below it the point is returned
# with feasible = False and its max_violation: SNOPT stalls (info 41) ~1e-4 short at the coalesced f1 = f2 pair, which the
# verification margin (design.json segments.verify_margin) then covers.
INFEASIBLE_TOL = 1e-2
# The member forces are linearised (value and Jacobian) at each SNOPT run's start and re-linearised at its solution until the
# linearisation the run enforced is this close (relative) to the forces at its solution: the buckling margins are then exact
# to about this.
FORCE_TOL = 1e-4
N_GROUPS = len(SIZED_GROUPS)
VARIABLES = ("aperture_m", "deployed_angle_rad") + tuple(f"{g}_{p}" for g in SIZED_GROUPS for p in ("od_m", "wall_m"))


@cache
def _design_text() -> str:
    return (data_root() / "design.json").read_text(encoding="utf-8")


def load_design_data() -> dict:
    """tsdtm_drake/data/design.json (a fresh copy)."""
    return json.loads(_design_text())


# ---- buckling -------------------------------------------------------------------------------
def shell_knockdown(radius: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """NASA SP-8007 knock-down of axially compressed thin cylinders."""
    return 1.0 - 0.901 * (1.0 - np.exp(-np.sqrt(radius / wall) / 16.0))


def buckling_loads(od: np.ndarray, wall: np.ndarray, length: np.ndarray, mat: Material, k_eff: float) -> tuple[np.ndarray, np.ndarray]:
    """(Euler critical load, local shell critical load) in N per group, pin-ended tubes."""
    from tsdtm_drake.optimize.sizing import tube_section

    a, i, _, _ = tube_section(od, wall)
    euler = math.pi**2 * mat.youngs_modulus * i / (k_eff * length) ** 2
    r = (od - wall) / 2  # mid-surface radius
    sigma = shell_knockdown(r, wall) * mat.youngs_modulus * wall / (r * math.sqrt(3 * (1 - mat.poisson_ratio**2)))
    return euler, sigma * a


# ---- one geometry --------------------------------------------------------------------------
@dataclass
class Geometry:
    aperture: float
    angle: float  # rad
    model: AffineStructure
    stowed_diameter: float
    stowed_height: float
    deployed_height: float
    deployed_diameter: float
    build_s: float


@dataclass
class Responses:
    """Values and Jacobians (rows: responses, columns: VARIABLES) of one design."""

    v: np.ndarray
    mass: float
    d_mass: np.ndarray
    freq: np.ndarray  # Hz, lowest modes
    d_freq: np.ndarray
    envelope: np.ndarray  # stowed diameter, stowed height, deployed height (m)
    d_envelope: np.ndarray
    euler_margin: np.ndarray  # P_cr / (factor P) - 1 per group
    d_euler: np.ndarray
    shell_margin: np.ndarray
    d_shell: np.ndarray
    clusters: list[list[int]] = field(default_factory=list)


class RingDesign:
    """The design model of an N-unit ring: geometry cache, responses and their gradients."""

    def __init__(self, units: int = 12, segments: int | None = None, boundary: str = "cantilever", material_name: str = "M55J/954-6",
                 data: dict | None = None, spec: RingSpec | None = None) -> None:
        self.data = load_design_data() if data is None else data
        self.segments = int(self.data["segments"]["optimise"]) if segments is None else segments
        self.boundary = boundary
        self.units = units
        self.spec = RingSpec(units=units, material=material_name) if spec is None else spec
        self.mat = self.spec.material
        self.n_modes = int(self.data["requirements"]["modes_constrained"])
        self._geo: dict[tuple[float, float], Geometry] = {}
        # design compression per group (N), linearised at _force_at by update_loads (value, Jacobian wrt v)
        self.member_force = np.zeros(N_GROUPS)
        self._force_jac = np.zeros((N_GROUPS, len(VARIABLES)))
        self._force_at: np.ndarray | None = None
        self.evaluations = 0
        self.rebuilds = 0
        # geometry derivative of the frequencies: "pencil" (eigenvalue sensitivity on central differences of G, k and M: no
        # eigensolves at the neighbours) or "eigen-fd" (central differences of the eigenvalues; the check)
        self.geometry_method = "pencil"

    # ---- variables ----
    def baseline(self) -> np.ndarray:
        mech = Mechanism(self.spec)
        return np.r_[self.spec.aperture, math.radians(self.spec.deployed_angle_deg),
                     GroupSizing.uniform(mech.sec.outer_diameter, mech.sec.wall, self.mat).x]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        b = self.data["bounds"]
        dmin = max(b["aperture_m"][0], self.data["requirements"]["aperture_min_m"])
        lo = np.r_[dmin, math.radians(b["deployed_angle_deg"][0]), np.tile([b["outer_diameter_m"][0], b["wall_m"][0]], N_GROUPS)]
        hi = np.r_[b["aperture_m"][1], math.radians(b["deployed_angle_deg"][1]), np.tile([b["outer_diameter_m"][1], b["wall_m"][1]], N_GROUPS)]
        lo[3::2] = np.maximum(lo[3::2], self.data["manufacturing"]["wall_min_m"])
        lo[2::2] = np.maximum(lo[2::2], self.data["manufacturing"]["outer_diameter_min_m"])
        return lo, hi

    def sizing(self, v: np.ndarray) -> GroupSizing:
        return GroupSizing(np.asarray(v[2::2], float), np.asarray(v[3::2], float), self.mat)

    # ---- geometry ----
    def geometry(self, aperture: float, angle: float, segments: int | None = None) -> Geometry:
        key = (round(float(aperture), 12), round(float(angle), 12))
        k = self.segments if segments is None else segments
        if segments is None and key in self._geo:
            return self._geo[key]
        t0 = time.perf_counter()
        spec = replace(self.spec, aperture=float(aperture), deployed_angle=float(angle))
        mech = Mechanism(spec)
        am = affine_structure(build_structure(mech, k, self.boundary))
        sto, dep = envelope(mech, 0.0), envelope(mech, 1.0)
        g = Geometry(float(aperture), float(angle), am, sto.diameter, sto.height, dep.height, dep.diameter, time.perf_counter() - t0)
        self.rebuilds += 1
        if segments is None:
            if len(self._geo) > 64:
                self._geo.clear()
            self._geo[key] = g
        return g

    # ---- loads ----
    def member_forces(self, v: np.ndarray, segments: int | None = None, with_grad: bool = False, geometry_grad: bool = True):
        """Largest axial compression per group (N): inertial design load on the cantilevered ring plus the deployment loads.

        With `with_grad`, also d(force)/dv (groups x VARIABLES): the sizing columns exact by the adjoint of K u = M r a at
        each group's largest member (f_s = k_s G_s u: df_s/dc_K = B_s G_s u - B^T((G w)(G u)), df_s/dc_M,j = w^T M_j r a with
        K w = k_s G_s^T), the geometry columns (unless `geometry_grad` is False: left zero) by central differences of the same
        members on the neighbouring models. The max over members is not smooth; the gradient is that of the member that is the
        largest at v.
        """
        geo = self.geometry(v[0], v[1], segments)
        am = self._load_model(v, geo)
        out, pick, jac = self._forces_on(am, v, with_grad)
        lc = self.data["load_case"]
        out = out + float(lc["peak_cable_tension_N"]) + float(lc["lock_up_shock_N"])
        if not with_grad:
            return out
        for j in (0, 1) if geometry_grad else ():  # the geometry moves the bodies, not the spring order: the same members at v +- h
            h = GEOMETRY_STEP * max(abs(v[j]), 1e-3)
            vals = []
            for s_ in (1.0, -1.0):
                w = np.array(v, float)
                w[j] += s_ * h
                vals.append(self._forces_on(self._load_model(w, self.geometry(w[0], w[1], segments)), w, False, pick)[0])
            jac[:, j] = (vals[0] - vals[1]) / (2 * h)
        return out, jac

    def _load_model(self, v: np.ndarray, geo: Geometry) -> AffineStructure:
        if self.boundary == "cantilever":
            return geo.model
        # the load case is defined on the cantilevered ring
        spec = replace(self.spec, aperture=float(v[0]), deployed_angle=float(v[1]))
        return affine_structure(build_structure(Mechanism(spec), geo.model.structure.segments_per_tube, "cantilever"))

    def _forces_on(self, am: AffineStructure, v: np.ndarray, with_grad: bool, pick: list | None = None):
        """(|inertial force| per group, the (direction, spring) taken per group, d/dv or None); `pick` fixes the members."""
        sz = self.sizing(v)
        ck, cm, dck, dcm = sz.constants()
        k, m = am.stiffness(ck), am.mass(cm)
        lu = sla.splu(k.tocsc())
        a = float(self.data["load_case"]["design_acceleration_m_s2"])
        kvec = am.k0 + am.B @ ck
        rhs, us, forces = [], [], []
        for d in range(3):
            r = np.zeros(am.n_dof)
            r[3 + d::6] = 1.0  # rigid translation of every body origin
            rhs.append(r * a)
            us.append(lu.solve(m @ (r * a)))
            forces.append(kvec * (am.G @ us[-1]))
        out, chosen = np.zeros(N_GROUPS), []
        for gi, g in enumerate(SIZED_GROUPS):
            idx = am.beam_axial[g]
            if pick is not None:
                d, s_ = pick[gi]
            elif idx.size:
                d, s_ = max(((d, int(idx[np.argmax(np.abs(forces[d][idx]))])) for d in range(3)), key=lambda t: abs(forces[t[0]][t[1]]))
            else:
                d, s_ = -1, -1
            chosen.append((d, s_))
            out[gi] = abs(float(forces[d][s_])) if s_ >= 0 else 0.0
        if not with_grad:
            return out, chosen, None
        jac = np.zeros((N_GROUPS, len(v)))
        gu = [am.G @ u for u in us]
        for gi, (d, s_) in enumerate(chosen):
            if s_ < 0:
                continue
            sign = math.copysign(1.0, float(forces[d][s_]))
            gs = am.G[s_].toarray().ravel()
            w = lu.solve(kvec[s_] * gs)  # K symmetric: the adjoint of f_s
            gw = am.G @ w
            dk = am.B[s_].toarray().ravel() * gu[d][s_] - am.B.T @ (gw * gu[d])
            dmj = np.array([w @ (mj @ rhs[d]) for mj in am.Mj])
            jac[gi, 2:] = sign * (dk @ dck + dmj @ dcm)
        return out, chosen, jac

    def update_loads(self, v: np.ndarray, geometry_grad: bool = True) -> float:
        """Linearise the member forces at design v (value and Jacobian); returns the largest relative error of the previous
        linearisation at v (the error of the forces the last SQP enforced; inf at the first call)."""
        new, jac = self.member_forces(v, with_grad=True, geometry_grad=geometry_grad)
        err = float("inf")
        if self._force_at is not None:
            err = float(np.max(np.abs(new - self.design_forces(v)[0]) / np.maximum(new, 1e-12)))
        self.member_force, self._force_jac, self._force_at = new, jac, np.array(v, float)
        return err

    def design_forces(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The member forces the buckling margins use at v (the linearisation of update_loads) and their Jacobian."""
        if self._force_at is None:
            return self.member_force, np.zeros((N_GROUPS, len(v)))
        f = self.member_force + self._force_jac @ (np.asarray(v, float) - self._force_at)
        return f, self._force_jac

    # ---- responses ----
    def _at_geometry(self, geo: Geometry, sz: GroupSizing, with_grad: bool):
        e = eigen(geo.model, sz, self.n_modes)
        _, cm, _, dcm = sz.constants()
        rho_a = cm[0::2]
        mass = geo.model.total_mass(rho_a)
        d_mass = (geo.model.group_length @ dcm[0::2]) if with_grad else None
        return e, mass, d_mass

    def _buckling(self, v: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = self.data["buckling"]
        od, wall = np.asarray(v[2::2], float), np.asarray(v[3::2], float)
        pe, ps = buckling_loads(od, wall, lengths, self.mat, float(b["effective_length_factor"]))
        p = np.maximum(self.design_forces(v)[0], 1e-9) * float(b["factor"])
        return pe / p - 1.0, ps / p - 1.0

    def responses(self, v: np.ndarray, with_grad: bool = True, geometry_grad: bool = True) -> Responses:
        """Responses of design v; `geometry_grad=False` leaves the D and angle columns zero (fixed geometry: no rebuilds)."""
        v = np.asarray(v, float)
        self.evaluations += 1
        sz = self.sizing(v)
        geo = self.geometry(v[0], v[1])
        e, mass, d_mass_s = self._at_geometry(geo, sz, with_grad)
        env = np.array([geo.stowed_diameter, geo.stowed_height, geo.deployed_height])
        lengths = geo.model.group_max_length
        eu, sh = self._buckling(v, lengths)
        nv = len(v)
        r = Responses(v, mass, np.zeros(nv), e.frequencies_hz, np.zeros((self.n_modes, nv)), env, np.zeros((3, nv)),
                      eu, np.zeros((N_GROUPS, nv)), sh, np.zeros((N_GROUPS, nv)), e.clusters)
        if not with_grad:
            return r
        r.d_mass[2:] = d_mass_s
        r.d_freq[:, 2:] = e.frequency_grad
        ck, cm, _, _ = sz.constants()
        for j in (0, 1) if geometry_grad else ():  # geometry: central differences of rebuilt models
            h = GEOMETRY_STEP * max(abs(v[j]), 1e-3)
            vals = []
            for s in (1.0, -1.0):
                w = v.copy()
                w[j] += s * h
                g2 = self.geometry(w[0], w[1])
                if self.geometry_method == "eigen-fd":
                    e2, m2, _ = self._at_geometry(g2, sz, False)
                    f2 = e2.frequencies_hz
                else:  # the models only: no eigensolve at the neighbours (sizing.geometry_sensitivity)
                    m2, f2 = g2.model.total_mass(cm[0::2]), g2.model
                eu2, sh2 = self._buckling(w, g2.model.group_max_length)
                vals.append((f2, m2, np.array([g2.stowed_diameter, g2.stowed_height, g2.deployed_height]), eu2, sh2))
            (fp, mp, ep, eup, shp), (fm, mm, em, eum, shm) = vals
            if self.geometry_method == "eigen-fd":
                r.d_freq[:, j] = (fp - fm) / (2 * h)
            else:
                dlam = geometry_sensitivity(e, geo.model, fp, fm, h, ck, cm)
                r.d_freq[:, j] = dlam / (8 * math.pi**2 * np.maximum(e.frequencies_hz, 1e-300))
            r.d_mass[j] = (mp - mm) / (2 * h)
            r.d_envelope[:, j] = (ep - em) / (2 * h)
            r.d_euler[:, j] = (eup - eum) / (2 * h)
            r.d_shell[:, j] = (shp - shm) / (2 * h)
        # buckling margins in the sizing variables: analytic
        b = self.data["buckling"]
        od, wall = np.asarray(v[2::2], float), np.asarray(v[3::2], float)
        force, dforce = self.design_forces(v)
        p = np.maximum(force, 1e-9) * float(b["factor"])
        from tsdtm_drake.optimize.sizing import tube_section

        a, i, da, di = tube_section(od, wall)
        ke = float(b["effective_length_factor"])
        ce = math.pi**2 * self.mat.youngs_modulus / (ke * lengths) ** 2
        rm = (od - wall) / 2
        c3 = self.mat.youngs_modulus / math.sqrt(3 * (1 - self.mat.poisson_ratio**2))
        gam = shell_knockdown(rm, wall)
        # d gamma: gamma = 1 - 0.901 (1 - exp(-s/16)), s = sqrt(rm / wall)
        s_ = np.sqrt(rm / wall)
        dg_ds = -0.901 * np.exp(-s_ / 16) / 16
        ds_drm, ds_dw = 0.5 / (s_ * wall), -0.5 * rm / (s_ * wall**2)
        drm = np.array([0.5, -0.5])  # d rm / d(od, wall)
        for gi in range(N_GROUPS):
            col = slice(2 + 2 * gi, 4 + 2 * gi)
            r.d_euler[gi, col] = ce[gi] * di[gi] / p[gi]
            dgam = dg_ds[gi] * (ds_drm[gi] * drm + np.array([0.0, ds_dw[gi]]))
            dps = (dgam * c3 * wall[gi] / rm[gi] * a[gi] + gam[gi] * c3 * a[gi] * (np.array([0.0, 1.0]) / rm[gi] - wall[gi] * drm / rm[gi] ** 2)
                   + gam[gi] * c3 * wall[gi] / rm[gi] * da[gi])
            r.d_shell[gi, col] = dps / p[gi]
        # the member forces move with the sizing (design_forces): d(P_cr / P) = dP_cr / P - (P_cr / P) dP / P
        dlogp = np.where(force > 1e-9, 1.0, 0.0)[:, None] * dforce[:, 2:] / np.maximum(force, 1e-9)[:, None]
        r.d_euler[:, 2:] -= (eu + 1.0)[:, None] * dlogp
        r.d_shell[:, 2:] -= (sh + 1.0)[:, None] * dlogp
        return r


# ---- SQP --------------------------------------------------------------------------------------
@dataclass
class Solution:
    problem: str
    units: int
    v: np.ndarray
    responses: Responses
    solver: str
    status: str
    info: int
    iterations: int | None  # SNOPT major iterations, all runs of the force fixed point (from SNOPT's print file; None if unread)
    evaluations: int
    solve_time_s: float
    active: list[str]
    history: list[dict]
    verified: dict = field(default_factory=dict)
    feasible: bool = True
    max_violation: float = 0.0
    sqp_solves: int = 1  # SNOPT runs (member forces updated between them)
    material: str = ""
    # relative error of the linearised member forces each SNOPT run enforced, measured at its solution (solve's fixed point)
    load_errors: list[float] = field(default_factory=list)
    loads_converged: bool = True
    # largest violation of the constraints other than the frequencies (fairing, buckling, mass budget): a least-infeasible
    # point with this ~0 misses only the coarse model's frequency requirement, which the fine model may still meet
    other_violation: float = 0.0
    other_worst: str = ""  # that constraint's name

    def design(self) -> dict:
        out = {name: float(x) for name, x in zip(VARIABLES, self.v, strict=True)}
        out["deployed_angle_deg"] = math.degrees(out.pop("deployed_angle_rad"))
        out["units"] = self.units
        out["material"] = self.material
        return out

    def as_dict(self) -> dict:
        r = self.responses
        return {"problem": self.problem, "design": self.design(), "frequency_hz": float(r.freq[0]), "frequencies_hz": r.freq.tolist(),
                "mass_kg": r.mass, "stowed_diameter_m": float(r.envelope[0]), "stowed_height_m": float(r.envelope[1]),
                "deployed_height_m": float(r.envelope[2]), "euler_margin": dict(zip(SIZED_GROUPS, r.euler_margin.tolist(), strict=True)),
                "shell_margin": dict(zip(SIZED_GROUPS, r.shell_margin.tolist(), strict=True)), "active_constraints": self.active,
                "solver": self.solver, "solver_status": self.status, "solver_info": self.info, "iterations": self.iterations,
                "evaluations": self.evaluations, "sqp_solves": self.sqp_solves, "load_errors": self.load_errors,
                "loads_converged": self.loads_converged, "solve_time_s": self.solve_time_s, "feasible": self.feasible,
                "max_violation": self.max_violation, "verified": self.verified,
                "verified_frequency_hz": self.verified["frequencies_hz"][0] if self.verified else None,
                "verified_segments": self.verified.get("segments") if self.verified else None,
                "meets_f_min_verified": self.verified.get("meets_f_min") if self.verified else None}


class _Evaluator:
    """One responses() call per distinct x, shared by the cost and the constraints (SNOPT asks for them separately)."""

    def __init__(self, design: RingDesign, scale: np.ndarray, geometry_grad: bool = True) -> None:
        self.design, self.scale, self.geometry_grad = design, scale, geometry_grad
        self._key: bytes | None = None
        self._r: Responses | None = None
        self.history: list[dict] = []
        self.t0 = time.perf_counter()

    def __call__(self, z: np.ndarray) -> Responses:
        key = np.asarray(z, float).tobytes()
        if key != self._key:
            self._r = self.design.responses(np.asarray(z, float) * self.scale, geometry_grad=self.geometry_grad)
            self._key = key
            self.history.append({"eval": len(self.history) + 1, "t_s": time.perf_counter() - self.t0, "mass_kg": self._r.mass,
                                 "f1_hz": float(self._r.freq[0]), "aperture_m": float(self._r.v[0]), "segments": self.design.segments})
        return self._r

    def invalidate(self) -> None:
        self._key = None


def _ad_wrap(fn):
    """A MathematicalProgram evaluator from fn(z) -> (value, jacobian wrt z)."""
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

    def wrapped(z):
        if z.dtype == object:
            zv = ExtractValue(z).ravel()
            val, jac = fn(zv)
            out = InitializeAutoDiff(np.atleast_1d(val), np.atleast_2d(jac) @ ExtractGradient(z))
            return out.ravel() if np.ndim(val) else AutoDiffXd(float(val), (np.atleast_2d(jac) @ ExtractGradient(z)).ravel())
        return fn(np.asarray(z, float))[0]

    return wrapped


def constraint_names(design: RingDesign) -> list[str]:
    return ([f"f{i + 1} >= f_min" for i in range(design.n_modes)] + ["stowed diameter <= fairing", "stowed height <= fairing"]
            + [f"Euler buckling {g}" for g in SIZED_GROUPS] + [f"shell buckling {g}" for g in SIZED_GROUPS])


def fairing_limits(data: dict) -> tuple[float, float]:
    """The stowed bundle's allowed diameter and height (m): the fairing's, less design.json's stowed margin."""
    fa = data["fairing"]
    return float(fa["diameter_m"]) - float(fa["stowed_margin_m"]), float(fa["height_m"]) - float(fa["stowed_margin_m"])


def _constraint_values(design: RingDesign, r: Responses, f_min: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g(v) >= 0 and its Jacobian wrt v, scaled to O(1); f_min may be one value per constrained mode."""
    f_min = np.broadcast_to(np.asarray(f_min, float), r.freq.shape)
    dia, hgt = fairing_limits(design.data)
    g = np.r_[r.freq / f_min - 1.0, 1.0 - r.envelope[0] / dia, 1.0 - r.envelope[1] / hgt, r.euler_margin, r.shell_margin]
    jac = np.vstack([r.d_freq / f_min[:, None], -r.d_envelope[0] / dia, -r.d_envelope[1] / hgt, r.d_euler, r.d_shell])
    return g, jac


def solve(design: RingDesign, problem: str = "min-mass", f_min: float | None = None, mass_budget: float | None = None,
          v0: np.ndarray | None = None, fix_geometry: bool = False, verify_segments: int | None = None,
          max_load_updates: int = 8, snopt_options: dict | None = None) -> Solution:
    """SQP (SNOPT) on the model: 'min-mass' (min mass s.t. f >= f_min, fairing, buckling, limits) or 'max-aperture'
    (max D s.t. the same and mass <= mass_budget). Raises InputError when the requirements cannot be met."""
    from pydrake.solvers import MathematicalProgram, SnoptSolver, SolverOptions

    req = design.data["requirements"]
    f_min = float(req["f_min_hz"]) if f_min is None else float(f_min)
    if not (math.isfinite(f_min) and f_min > 0):
        raise InputError("f-min", f"must be a finite frequency > 0 Hz, got {f_min}")
    if problem not in ("min-mass", "max-aperture"):
        raise InputError("problem", f"must be min-mass or max-aperture, got '{problem}'")
    if problem == "max-aperture" and not (mass_budget and mass_budget > 0):
        raise InputError("mass-budget", "max-aperture needs a mass budget > 0 kg")
    solver = SnoptSolver()
    if not solver.available():
        raise SolveError("SNOPT is not available in this Drake build")
    lo, hi = design.bounds()
    v = design.baseline() if v0 is None else np.asarray(v0, float)
    v = np.clip(v, lo, hi)
    if fix_geometry:
        lo[:2] = hi[:2] = v[:2]
    scale = np.abs(np.where(v != 0, v, 1.0))
    names = constraint_names(design)
    design.update_loads(v, geometry_grad=not fix_geometry)
    load_errors: list[float] = []
    t0 = time.perf_counter()
    n_solves, info, result, major = 0, -1, None, []
    ev = _Evaluator(design, scale, not fix_geometry)
    m_ref = design.responses(v, with_grad=False, geometry_grad=False).mass  # cost scale
    for _ in range(max_load_updates):
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(len(v), "z")
        prog.AddBoundingBoxConstraint(lo / scale, hi / scale, z)
        rmax = float(design.data["manufacturing"]["d_over_t_max"])
        for gi in range(N_GROUPS):  # od - (D/t)_max wall <= 0, a linear constraint
            i_od, i_w = 2 + 2 * gi, 3 + 2 * gi
            prog.AddLinearConstraint(np.array([[scale[i_od], -rmax * scale[i_w]]]), [-np.inf], [0.0], [z[i_od], z[i_w]])
        if problem == "min-mass":
            prog.AddCost(_ad_wrap(lambda zz: (ev(zz).mass / m_ref, ev(zz).d_mass * scale / m_ref)), z)
        else:
            prog.AddLinearCost(np.r_[-scale[0] / 25.0, np.zeros(len(v) - 1)], 0.0, z)

        def con(zz):
            r = ev(zz)
            g, jac = _constraint_values(design, r, f_min)
            if problem == "max-aperture":
                g = np.r_[g, 1.0 - r.mass / mass_budget]
                jac = np.vstack([jac, -r.d_mass / mass_budget])
            return g, jac * scale[None, :]

        n_con = len(names) + (1 if problem == "max-aperture" else 0)
        prog.AddConstraint(_ad_wrap(con), np.zeros(n_con), np.full(n_con, np.inf), z)
        prog.SetInitialGuess(z, v / scale)
        opts = SolverOptions()
        sid = solver.solver_id()
        opts.SetOption(sid, "Major optimality tolerance", 1e-6)
        opts.SetOption(sid, "Major feasibility tolerance", 1e-7)
        opts.SetOption(sid, "Major iterations limit", 200)
        for key, val in (snopt_options or {}).items():
            opts.SetOption(sid, key, val)
        result, its = solve_counted(prog, opts)
        major.append(its)
        n_solves += 1
        info = int(result.get_solver_details().info)
        v = result.GetSolution(z) * scale
        load_errors.append(design.update_loads(v, geometry_grad=not fix_geometry))
        ev.invalidate()  # the margins at a point already evaluated move with the new linearisation
        if load_errors[-1] < FORCE_TOL:
            break
    solve_s = time.perf_counter() - t0
    iterations = sum(major) if major and None not in major else None
    r = design.responses(v, geometry_grad=not fix_geometry)
    g, _ = _constraint_values(design, r, f_min)
    if problem == "max-aperture":
        g = np.r_[g, 1.0 - r.mass / mass_budget]
        names = names + ["mass <= budget"]
    viol = float(max(0.0, -g.min()))
    other_viol = float(max(0.0, -g[design.n_modes:].min()))
    other_worst = names[design.n_modes + int(np.argmin(g[design.n_modes:]))]
    active = [n for n, x in zip(names, g, strict=True) if abs(x) < ACTIVE_TOL]
    lo_b, hi_b = design.bounds()
    for i, name in enumerate(VARIABLES):
        if fix_geometry and i < 2:
            continue
        if abs(v[i] - lo_b[i]) <= 1e-6 * max(abs(lo_b[i]), 1e-9):
            active.append(f"{name} at lower bound")
        elif abs(v[i] - hi_b[i]) <= 1e-6 * max(abs(hi_b[i]), 1e-9):
            active.append(f"{name} at upper bound")
    rmax = float(design.data["manufacturing"]["d_over_t_max"])
    for gi, gname in enumerate(SIZED_GROUPS):
        if v[2 + 2 * gi] / v[3 + 2 * gi] >= rmax * (1 - 1e-6):
            active.append(f"{gname} D/t at its limit")
    sol = Solution(problem, design.units, v, r, "SNOPT", _SNOPT_INFO.get(info, f"info {info}"), info, iterations,
                   len(ev.history), solve_s, active, ev.history, feasible=viol <= 1e-5, max_violation=viol, sqp_solves=n_solves,
                   material=design.mat.name, load_errors=load_errors, loads_converged=bool(load_errors and load_errors[-1] < FORCE_TOL),
                   other_violation=other_viol, other_worst=other_worst)
    if viol > INFEASIBLE_TOL:
        worst = int(np.argmin(g))
        best = {0: f"best f1 reached {r.freq[0]:.4g} Hz (required {f_min:g} Hz)"}.get(worst, f"its margin reached {g[worst]:+.3g}")
        # the point goes with the error: correct_to_verified evaluates it on the fine model
        raise _infeasible("f-min" if worst < design.n_modes else "requirements",
                          f"infeasible: '{names[worst]}' cannot be met within the bounds ({best}; SNOPT: {sol.status})", sol)
    if verify_segments:
        sol.verified = verify(design, v, verify_segments)
    return sol


_SNOPT_INFO = {1: "optimal", 2: "feasible point (objective may not be optimal)", 3: "optimal to reduced accuracy",
               11: "infeasible linear constraints", 12: "infeasible linear equalities", 13: "nonlinear infeasibilities minimized",
               14: "infeasibilities minimized", 31: "iteration limit", 32: "major iteration limit", 41: "current point cannot be improved",
               42: "singular basis", 43: "cannot satisfy the general constraints", 44: "ill-conditioned null-space basis"}


def verify(design: RingDesign, v: np.ndarray, segments: int) -> dict:
    """f1.. and mass of design v on a rebuilt model with more elements per tube."""
    t0 = time.perf_counter()
    geo = design.geometry(v[0], v[1], segments)
    e = eigen(geo.model, design.sizing(v), design.n_modes)
    return {"segments": segments, "frequencies_hz": e.frequencies_hz.tolist(), "n_dof": geo.model.n_dof,
            "mass_kg": geo.model.total_mass(design.sizing(v).constants()[1][0::2]), "time_s": time.perf_counter() - t0}


# ---- a single tube (a problem with a known optimum) -----------------------------------------------
def tube_frequency_optimum(mat: Material, wall: float, length: float, f_min: float) -> float:
    """Outer diameter of the lightest clamped-free Euler-Bernoulli tube of given wall with f1 = f_min (closed form).

    f1 = (beta1^2 / 2 pi) sqrt(E I / (rho A L^4)), I / A = (od^2 + (od - 2 wall)^2) / 16: mass grows with od,
    so the optimum is where the frequency constraint is active.
    """
    beta1 = 1.8751040687119611
    ratio = (2 * math.pi * f_min * length**2 / beta1**2) ** 2 * mat.density / mat.youngs_modulus  # I / A
    # od^2 + (od - 2t)^2 = 16 ratio  ->  2 od^2 - 4 t od + 4 t^2 - 16 ratio = 0
    return (4 * wall + math.sqrt(16 * wall**2 - 8 * (4 * wall**2 - 16 * ratio))) / 4


def solve_tube(mat: Material, wall: float, length: float, f_min: float, segments: int, od0: float) -> tuple[float, float, dict]:
    """SNOPT: minimum-mass clamped tube (outer diameter free, wall fixed) with f1 >= f_min on the rigid-element model."""
    from pydrake.solvers import MathematicalProgram

    from tsdtm_drake.config import TubeSection
    from tsdtm_drake.structure.elements import cantilever_tube

    st = cantilever_tube(mat, TubeSection("start", od0, wall), length, segments)
    am = affine_structure(st, ("tube",))

    def f1(od: float) -> tuple[float, float]:
        e = eigen(am, GroupSizing(np.array([od]), np.array([wall]), mat), 1)
        return float(e.frequencies_hz[0]), float(e.frequency_grad[0, 0])

    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(1, "od")
    prog.AddBoundingBoxConstraint(2.05 * wall / od0, 10.0, z)
    lam0 = float(mat.density * math.pi * wall * (od0 - wall) * length)
    # mass = rho pi t (od - t) L: linear in od
    prog.AddLinearCost(np.array([mat.density * math.pi * wall * length * od0 / lam0]), 0.0, z)

    def con(zz):
        f, df = f1(float(zz[0]) * od0)
        return np.array([f / f_min - 1.0]), np.array([[df * od0 / f_min]])

    prog.AddConstraint(_ad_wrap(con), [0.0], [np.inf], z)
    prog.SetInitialGuess(z, [1.0])
    t0 = time.perf_counter()
    result, its = solve_counted(prog)
    od = float(result.GetSolution(z)[0]) * od0
    return od, f1(od)[0], {"info": int(result.get_solver_details().info), "iterations": its, "time_s": time.perf_counter() - t0}


def best_over_units(units: list[int], make: callable, **kw) -> tuple[Solution | None, dict[int, Solution | str]]:
    """Solve for each N (solve_refined; kw as for it); the lightest feasible (min-mass) or the largest aperture (max-aperture) wins."""
    out: dict[int, Solution | str] = {}
    for n in units:
        try:
            out[n] = solve_refined(make(n), **kw)
        except InputError as e:
            out[n] = e.message if hasattr(e, "message") else str(e)
    sols = [s for s in out.values() if isinstance(s, Solution)]
    if not sols:
        return None, out
    key = (lambda s: s.responses.mass) if kw.get("problem", "min-mass") == "min-mass" else (lambda s: -s.v[0])
    return min(sols, key=key), out


def correction_step_text(c: dict) -> str:
    """One correction step: requirement on the coarse model -> mass and fine f1 (an infeasible step has no mass)."""
    got = f"{c['mass_kg']:.2f} kg, f1 {min(c['frequencies_verified_hz']):.5g} Hz" if "mass_kg" in c else "infeasible on the SQP model"
    return f"{c['requirement_sqp_hz']:.5g} Hz -> {got}" + (" (least-infeasible point)" if c.get("least_infeasible_accepted") else "")


def fairing_misfit(design: RingDesign, aperture: float, angle: float) -> list[str]:
    """What of the stowed bundle exceeds the fairing at this geometry (the envelope does not depend on the sizing)."""
    geo, (dia, hgt) = design.geometry(aperture, angle), fairing_limits(design.data)
    return [f"stowed {what} {x:.2f} m > fairing {lim:g} m"
            for what, x, lim in (("diameter", geo.stowed_diameter, dia), ("height", geo.stowed_height, hgt)) if x > lim]


def pareto_sweep(units: list[int], f_list: list[float], make: callable, verify_segments: int | None, max_corrections: int = 5,
                 geometry: tuple[float, float] | None = None, on_point: callable | None = None,
                 refine_segments: int | None = None) -> tuple[list[dict], dict[int, list]]:
    """Minimum mass against f_min, one curve per N: `solve_refined` per point (re-sized on `refine_segments`, checked and
    if needed corrected until it meets f_min on the verify-k model), each f_min warm-started from the previous one.
    geometry (D m, angle rad) fixes the geometry and sizes the members only (an N whose fixed geometry does not fit the
    fairing is infeasible at every f_min, found without an SQP); None leaves it free. on_point(row, solution or None)
    is called after every point. Returns the rows and, per N, the (f_min, mass) points that meet f_min on the
    verification model."""
    rows: list[dict] = []
    curves: dict[int, list[tuple[float, float]]] = {}
    for n in units:
        curves[n] = []
        d = make(n)
        v0 = d.baseline()
        misfit: list[str] = []
        if geometry is not None:
            v0[0], v0[1] = geometry
            misfit = fairing_misfit(d, *geometry)
        for f in f_list:
            row = {"units": n, "f_min_hz": f, "geometry": "free" if geometry is None else "fixed"}
            if geometry is not None:
                row.update({"aperture_m": geometry[0], "deployed_angle_deg": math.degrees(geometry[1])})
            s = None
            if misfit:
                row["infeasible"] = f"infeasible at any sizing: {'; '.join(misfit)} ({geometry[0]:g} m, {math.degrees(geometry[1]):g} deg)"
            else:
                try:
                    s = solve_refined(d, refine_segments, verify_segments, max_corrections, f_min=f, v0=v0, fix_geometry=geometry is not None)
                except InputError as e:
                    row["infeasible"] = str(e)
            if s is not None:
                ver = s.verified or {}
                k = ver.get("segments", d.segments)
                f_k = ver["frequencies_hz"][0] if ver else float(s.responses.freq[0])
                meets = ver.get("meets_f_min", f_k >= f * (1 - 1e-9))
                row.update({"mass_kg": round(float(s.responses.mass), 3), f"f1_k{k}_hz": f_k, "meets_f_min_verified": meets,
                            "within_tolerance": ver.get("within_tolerance"), "corrections": max(0, len(ver.get("corrections", [None])) - 1),
                            "stop": ver.get("stop"), "max_violation": s.max_violation,
                            "load_errors": " ".join(f"{x:.2g}" for x in s.load_errors),
                            "euler_margin_min": round(float(s.responses.euler_margin.min()), 6), "status": s.status,
                            "iterations": s.iterations, "evaluations": s.evaluations,
                            "time_s": round(s.solve_time_s, 1), "active": "; ".join(s.active),
                            "requirement_sqp_hz": round(float(ver.get("requirement_sqp_hz", f)), 6),
                            "steps": "; ".join(correction_step_text(c) for c in ver.get("corrections", []))})
                if not geometry:
                    row.update({"aperture_m": float(s.v[0]), "deployed_angle_deg": math.degrees(float(s.v[1]))})
                if meets:
                    curves[n].append((f, float(s.responses.mass)))
                v0 = s.v
            rows.append(row)
            if on_point is not None:
                on_point(row, s)
    return rows, curves


def candidate_materials(names: str | None, default: str = "M55J/954-6") -> list[str]:
    """--materials: None -> [default]; 'all-suitable' -> every row of materials.csv with E, density and Poisson's ratio that
    passes the thermal filter (optimize/materials.thermal_filter); else a comma-separated list of names."""
    from tsdtm_drake.config import material, materials

    if names is None:
        return [default]
    if names.strip().lower() == "all-suitable":
        from tsdtm_drake.optimize.materials import thermal_filter

        out = [m.name for m in materials().values()
               if None not in (m.youngs_modulus, m.density, m.poisson_ratio) and thermal_filter(m)[0]]
        if not out:
            raise InputError("materials", "no row of materials.csv has E, density and Poisson's ratio and passes the thermal filter")
        return out
    out = []
    for name in (n.strip() for n in names.split(",")):
        if not name:
            continue
        try:
            m = material(name)
        except InputError as e:  # an unknown name: the close matches, blamed on this option
            raise InputError("materials", str(e).split(": ", 1)[1]) from None
        if None in (m.youngs_modulus, m.density, m.poisson_ratio):
            raise InputError("materials", f"'{m.name}' lacks E, density or Poisson's ratio in materials.csv")
        out.append(m.name)
    if not out:
        raise InputError("materials", f"no material named in '{names}'")
    return out


def best_over_materials(materials_: list[str], units: list[int], make: callable, **kw) -> tuple[Solution | None, dict[str, dict]]:
    """best_over_units for each material (make(n, material) -> RingDesign); the lightest feasible (min-mass) or the largest
    aperture (max-aperture) over all wins. Returns (best, {material: {N: Solution | message}})."""
    per: dict[str, dict] = {}
    best = None
    minimise = kw.get("problem", "min-mass") == "min-mass"
    for mat in materials_:
        b, per[mat] = best_over_units(units, lambda n, m=mat: make(n, m), **kw)
        if b is not None and (best is None or (b.responses.mass < best.responses.mass if minimise else b.v[0] > best.v[0])):
            best = b
    return best, per


__all__ = ["RingDesign", "Solution", "solve", "verify", "correct_to_verified", "solve_refined", "candidate_materials", "best_over_materials",
           "best_over_units", "tube_frequency_optimum", "solve_tube", "load_design_data",
           "buckling_loads", "shell_knockdown", "VARIABLES"]


# ---- the paper's designs in our model ---------------------------------------------------------------
def paper_designs(segments: int | None = None) -> list[dict]:
    """The paper's original (25 m) and optimised (27.3 m) ring through our model: 12 units, baseline tubes and angle.

    Our link lengths follow from D and the deployed angle (the closure geometry), so the paper's optimised
    lengths (L1 = 7.09 m ...) are not imposed; our L1 is listed beside them. Paper numbers only beside ours.
    """
    from tsdtm_drake.config import paper_values

    pv = paper_values()
    rows = []
    for label, aperture, f_paper, l1_paper in (("paper original", 25.0, pv["modal_frequencies_hz"]["with-links"]["25"], 6.64),
                                               ("paper optimised", 27.3, pv["optimised_27p3m"]["fe_f_hz"], 7.09)):
        d = RingDesign(12, segments, spec=RingSpec(aperture=aperture, units=12))
        v = d.baseline()
        r = d.responses(v, with_grad=False)
        mech = Mechanism(d.spec)
        rows.append({"design": label, "aperture_m": aperture, "units": 12, "deployed_angle_deg": d.spec.deployed_angle_deg,
                     "frequency_hz": float(r.freq[0]), "mass_kg": r.mass, "stowed_diameter_m": float(r.envelope[0]),
                     "stowed_height_m": float(r.envelope[1]), "deployed_height_m": float(r.envelope[2]),
                     "paper_frequency_hz": float(f_paper), "L1_m": float(mech.unit.link_lengths["L1"]), "paper_L1_m": l1_paper,
                     "segments": d.segments})
    rows[1]["paper_surrogate_frequency_hz"] = float(pv["optimised_27p3m"]["surrogate_f_hz"])
    return rows


def solution_row(label: str, sol: Solution) -> dict:
    d = sol.as_dict()
    return {"design": label, "aperture_m": d["design"]["aperture_m"], "units": sol.units, "deployed_angle_deg": d["design"]["deployed_angle_deg"],
            "frequency_hz": d["frequency_hz"], "mass_kg": d["mass_kg"], "stowed_diameter_m": d["stowed_diameter_m"],
            "stowed_height_m": d["stowed_height_m"], "deployed_height_m": d["deployed_height_m"], "paper_frequency_hz": None}


def parse_units(units: int | None, units_range: str | None) -> list[int]:
    """--units N or --units-range A:B (inclusive, optional :STEP) -> the list of N to solve."""
    if units_range is None:
        n = 20 if units is None else units
        if not (isinstance(n, int) and n >= 3):
            raise InputError("units", f"must be an integer >= 3, got {n}")
        return [n]
    parts = units_range.split(":")
    try:
        a, b, *step = (int(p) for p in parts)
    except ValueError:
        raise InputError("units-range", f"must be A:B or A:B:STEP with integers, got '{units_range}'") from None
    s = step[0] if step else 1
    if len(parts) > 3 or a < 3 or b < a or s < 1:
        raise InputError("units-range", f"needs 3 <= A <= B and STEP >= 1, got '{units_range}'")
    return list(range(a, b + 1, s))


def _sum_known(a: int | None, b: int | None) -> int | None:
    return None if a is None or b is None else a + b


def _chained_history(first: list[dict], then: list[dict]) -> list[dict]:
    """The evaluations of a later SQP stage after those of an earlier one, numbered on."""
    return first + [{**h, "eval": h["eval"] + len(first)} for h in then]


def _infeasible(parameter: str, message: str, least_infeasible: Solution) -> InputError:
    """The one-line error of an infeasible requirement, carrying SNOPT's least-infeasible point (`.solution`)."""
    err = InputError(parameter, message)
    err.solution = least_infeasible
    return err


def correct_to_verified(design: RingDesign, sol: Solution, verify_segments: int, max_corrections: int = 4, **kw) -> Solution:
    """Make the optimum meet f_min on the model with `verify_segments` elements per tube (the converged k), without overshoot.

    The discretisation error is design-dependent (k = 4 is within 0.3 % of k = 16 for the baseline tubes, ~10 %
    off for slender optimised ones). The SQP stays on the coarse model with a requirement q on its constrained modes;
    q is the root of f_fine(q) = f_min (1 + margin), f_fine the lowest frequency of the fine model at the SQP optimum
    for requirement q (increasing in q, not always continuous: the SQP can move to another local design), found in
    log q by secant steps (the first takes slope 1), regula falsi once the root is bracketed. Each step is a
    warm-started SQP (geometry kept for min-mass) and one fine eigensolve. A step is accepted when
    f_min <= f_fine <= f_min (1 + overshoot) (margin and overshoot: design.json segments.verify_margin,
    verify_overshoot); above that band the secant steps q back down. A raised q whose coarse SQP is infeasible caps
    q (at q, or lower at the lowest coarse frequency of SNOPT's least-infeasible point, the most the coarse model reaches):
    the step is retried halfway (in log q) between the largest short q and the cap. That least-infeasible point is itself
    a candidate when it misses nothing but the coarse frequency requirement (`Solution.other_violation` ~ 0) and its f1 on
    the fine model meets f_min (q was raised for slender tubes, which the coarse model overrates; the fat tubes of
    its reach it rates within ~0.3 %). It stops at an accepted step,
    after `max_corrections` SQPs, or when the step in q (or the gap to the cap) falls below 1e-5 (relative). The result
    is the accepted step, else the lightest step that meets f_min on the fine model (`verified["within_tolerance"]`
    False); when no step meets f_min and a raised q was infeasible, InputError names the best f1 reached on the fine
    model (the steps' and the least-infeasible points'); else the last step (`verified["meets_f_min"]` False). Every
    step is in `verified["corrections"]`, the reason it stopped in `verified["stop"]`.
    """
    req = design.data["requirements"]
    f_req = float(req["f_min_hz"]) if kw.get("f_min") is None else float(kw["f_min"])
    margin = float(design.data["segments"].get("verify_margin", 1e-3))
    over = float(design.data["segments"].get("verify_overshoot", 5e-3))
    kw2 = {k: v for k, v in kw.items() if k not in ("v0", "fix_geometry", "f_min", "verify_segments")}
    steps: list[dict] = []
    total_s, total_ev, total_it = sol.solve_time_s, sol.evaluations, sol.iterations
    log_target = math.log(f_req * (1 + margin))
    # (log q, log f_fine - log target) of the last step, of the largest q short of f_min and of the smallest q meeting it
    q, last, short, above, kept_side = f_req, None, None, None, ""

    best = None  # (solution, verification, q) of the lightest step that meets f_min
    stop, failed = "", None
    n_corr, cap = 0, None  # cap: log of the smallest raised requirement whose SQP was infeasible
    while True:
        ver = verify(design, sol.v, verify_segments)
        f_fine = float(min(ver["frequencies_hz"]))
        ok = f_fine >= f_req * (1 - 1e-9)
        within = ok and f_fine <= f_req * (1 + over)
        steps.append({"step": len(steps), "requirement_sqp_hz": q, "mass_kg": sol.responses.mass, "frequencies_sqp_k_hz": sol.responses.freq.tolist(),
                      "frequencies_verified_hz": list(ver["frequencies_hz"]), "evaluations": sol.evaluations, "iterations": sol.iterations,
                      "solve_time_s": sol.solve_time_s, "verify_time_s": ver["time_s"], "status": sol.status, "meets_f_min": ok,
                      "within_tolerance": within,
                      "max_violation": sol.max_violation, "load_errors": list(sol.load_errors), "sqp_solves_so_far": sol.sqp_solves})
        total_s += ver["time_s"]
        if ok and (best is None or within or sol.responses.mass < best[0].responses.mass):
            best = (sol, ver, q)
        if within:
            stop = f"f1 on k = {verify_segments} within [f_min, f_min (1 + {over:g})]"
            break
        if n_corr >= max_corrections:
            stop = f"{max_corrections} corrections"
            break
        pt = (math.log(q), math.log(f_fine) - log_target)  # root of the second entry in the first
        side = "above" if ok else "short"
        if side == "short" and (short is None or pt[0] > short[0]):
            short = pt
        if side == "above" and (above is None or pt[0] < above[0]):
            above = pt
        if short is not None and above is not None and above[0] > short[0]:
            # bracketed: regula falsi (exact for a power law f_fine ~ q^p), Illinois-modified: when one end is kept twice
            # its value is halved, so a jump of f_fine inside the bracket cannot pin the other end forever
            if side == kept_side:
                if side == "short":
                    above = (above[0], above[1] / 2)
                else:
                    short = (short[0], short[1] / 2)
            kept_side = side
            log_q = short[0] - short[1] * (above[0] - short[0]) / (above[1] - short[1])
        else:
            slope = 1.0
            if last is not None and abs(pt[0] - last[0]) > 1e-12:
                slope = float(np.clip((pt[1] - last[1]) / (pt[0] - last[0]), 0.3, 3.0))
            log_q = pt[0] - pt[1] / slope
        last = pt
        low = short[0] if short is not None else pt[0]
        if cap is not None and log_q >= cap:  # below a requirement already found infeasible: bisect towards it
            log_q = 0.5 * (low + cap)
        if abs(log_q - pt[0]) < 1e-5:
            stop = "requirement step below 1e-5"
            break
        new = None
        while n_corr < max_corrections:
            n_corr += 1
            q = math.exp(log_q)
            try:
                new = solve(design, f_min=q, v0=sol.v, fix_geometry=kw2.get("problem", "min-mass") == "min-mass", **kw2)
                break
            except InputError as e:  # too high a requirement for the coarse model: step back (bisect in log q) and retry
                failed, cap = e, log_q if cap is None else min(cap, log_q)
                li = getattr(e, "solution", None)
                if li is not None and float(min(li.responses.freq)) > math.exp(low):
                    # SNOPT minimised the infeasibility: its point's lowest coarse frequency is (locally) the most the coarse
                    # model reaches, so no requirement above it is feasible
                    cap = min(cap, math.log(float(min(li.responses.freq))))
                ver_li = None if li is None else verify(design, li.v, verify_segments)
                f_li = [] if ver_li is None else list(ver_li["frequencies_hz"])
                # the least-infeasible point is a candidate design when the fine model's f1 meets f_min and it misses
                # nothing else (only the coarse model's raised frequency requirement)
                li_ok = bool(f_li) and min(f_li) >= f_req * (1 - 1e-9) and li.other_violation <= 1e-5
                li_within = li_ok and min(f_li) <= f_req * (1 + over)
                steps.append({"step": len(steps), "requirement_sqp_hz": q, "infeasible": str(e), "frequencies_verified_hz": f_li,
                              "meets_f_min": li_ok, "within_tolerance": li_within,
                              **({"least_infeasible_accepted": True, "mass_kg": li.responses.mass,
                                  "frequencies_sqp_k_hz": li.responses.freq.tolist(), "other_violation": li.other_violation} if li_ok else {})})
                if li_ok and (best is None or li_within or li.responses.mass < best[0].responses.mass):
                    li.max_violation, li.feasible = li.other_violation, True  # feasible on everything the fine model verifies
                    best = (li, ver_li, q)
                if li_within:
                    break
                log_q = 0.5 * (low + cap)
                if cap - low < 1e-5:
                    break
        if new is None:
            if steps[-1].get("within_tolerance"):
                stop = f"the least-infeasible point for the raised requirement {q:.5g} Hz has f1 on k = {verify_segments} within the band"
            else:
                stop = f"the SQP for the raised requirement {q:.5g} Hz is infeasible" if failed is not None else f"{max_corrections} corrections"
            break
        total_s += new.solve_time_s
        total_ev += new.evaluations
        total_it = _sum_known(total_it, new.iterations)
        new.history = _chained_history(sol.history, new.history)
        new.sqp_solves += sol.sqp_solves
        sol = new
    if best is None and failed is not None:
        f_seen = max((min(s_["frequencies_verified_hz"]) for s_ in steps if s_["frequencies_verified_hz"]), default=0.0)
        raise _infeasible_on_fine(design, failed, verify_segments, f_req, f_seen, math.exp(cap)) from None
    if best is not None:
        sol, ver, q = best
    ok = best is not None
    f_fine = float(min(ver["frequencies_hz"]))
    sol.verified = {**ver, "meets_f_min": ok, "within_tolerance": ok and f_fine <= f_req * (1 + over), "f_min_hz": f_req,
                    "sqp_segments": design.segments, "margin": margin, "overshoot": over, "requirement_sqp_hz": q, "corrections": steps,
                    "stop": stop}
    sol.solve_time_s, sol.evaluations, sol.iterations = total_s, total_ev, total_it
    return sol


def _infeasible_on_fine(design: RingDesign, err: InputError, verify_segments: int, f_req: float, f_fine_best: float = 0.0,
                        q: float | None = None) -> InputError:
    """The one-line error of an infeasible requirement, with the best f1 reached on the fine model: the best of the
    corrections' (`f_fine_best`) and of SNOPT's least-infeasible point for requirement q (err.solution) evaluated there."""
    li = getattr(err, "solution", None)
    if li is None or err.parameter != "f-min":
        return err
    f16 = max(f_fine_best, float(min(verify(design, li.v, verify_segments)["frequencies_hz"])))
    q = f_req if q is None else q
    raised = f"the raised requirement {q:.4g} Hz" if q > f_req * (1 + 1e-9) else "the requirement"
    if f16 >= f_req * (1 - 1e-9):  # the frequency is reached, but only where another constraint fails: name that one
        return _infeasible("requirements", f"infeasible: '{li.other_worst}' fails (margin {-li.other_violation:+.3g}) at every design found "
                                           f"that meets f_min = {f_req:g} Hz on the k = {verify_segments} model (best f1 reached {f16:.4g} Hz "
                                           f"there; {raised} is infeasible on k = {design.segments})", li)
    return _infeasible("f-min", f"infeasible: 'f1 >= f_min' cannot be met on the k = {verify_segments} model within the bounds (best f1 reached "
                                f"{f16:.4g} Hz on k = {verify_segments} (required {f_req:g} Hz); {raised} is infeasible on k = {design.segments}, "
                                f"{float(li.responses.freq[0]):.4g} Hz there at SNOPT's least-infeasible point)", li)


def solve_refined(design: RingDesign, refine_segments: int | None = None, verify_segments: int | None = None,
                  max_corrections: int = 4, **kw) -> Solution:
    """SQP at the design's (small) k, optionally re-sized at `refine_segments` (min-mass only: the geometry fixed at the
    coarse optimum, the members sized on the finer model), then checked, and corrected if needed, until it meets f_min at
    `verify_segments` (`correct_to_verified`). Refined on the verification model itself (the default, design.json
    segments.refine = verify), the sizing SQP aims f_min (1 + verify_margin), so the check accepts it as it is (no
    correction; SNOPT's ~1e-4 stall at a coalesced pair stays above f_min). The coarse stage is kept in
    `verified["coarse"]` when refined."""
    f_req = float(design.data["requirements"]["f_min_hz"]) if kw.get("f_min") is None else float(kw["f_min"])
    try:
        coarse = solve(design, **kw)
    except InputError as e:
        if verify_segments and verify_segments != design.segments and getattr(e, "solution", None) is not None:
            raise _infeasible_on_fine(design, e, verify_segments, f_req) from None
        raise
    sol, model = coarse, design
    refine = bool(refine_segments) and refine_segments != design.segments and kw.get("problem", "min-mass") == "min-mass"
    if refine:
        model = RingDesign(design.units, refine_segments, design.boundary, design.mat.name, design.data, design.spec)
        kw2 = {k: v for k, v in kw.items() if k not in ("v0", "fix_geometry")}
        if verify_segments == refine_segments:
            kw2["f_min"] = f_req * (1 + float(design.data["segments"].get("verify_margin", 1e-3)))
        try:
            sol = solve(model, v0=coarse.v, fix_geometry=True, **kw2)
        except InputError as e:
            li = getattr(e, "solution", None)
            if li is None or e.parameter != "f-min":
                raise
            raise _infeasible("f-min", f"infeasible: 'f1 >= f_min' cannot be met on the k = {refine_segments} model within the bounds at the "
                                       f"k = {design.segments} optimum's geometry (best f1 reached {float(li.responses.freq[0]):.4g} Hz "
                                       f"(required {f_req:g} Hz); SNOPT: {li.status})", li) from None
        sol.solve_time_s += coarse.solve_time_s
        sol.evaluations += coarse.evaluations
        sol.iterations = _sum_known(sol.iterations, coarse.iterations)
        sol.history = _chained_history(coarse.history, sol.history)
        g, _ = _constraint_values(model, sol.responses, f_req)  # feasibility against f_min itself, not the margin aimed above it
        sol.max_violation = float(max(0.0, -g.min()))
        sol.feasible = sol.max_violation <= 1e-5
    if verify_segments and (verify_segments != model.segments or refine):
        kw3 = {**kw, "f_min": f_req} if refine else kw
        sol = correct_to_verified(model, sol, verify_segments, max_corrections, **kw3)
    if sol is not coarse:
        sol.verified["coarse"] = {"segments": design.segments, "mass_kg": coarse.responses.mass, "frequencies_hz": coarse.responses.freq.tolist(),
                                  "evaluations": coarse.evaluations, "solve_time_s": coarse.solve_time_s, "status": coarse.status,
                                  "active_constraints": coarse.active}
    return sol
