"""The design model of the ring: design vector, responses of one design and their exact or differenced gradients.

Design vector v = [D (m), deployed angle (rad), od_1, wall_1, ..., od_n, wall_n] for the member groups the ring's family
sizes (its unit file's family.optimizer.groups, optimize/design/sizing.sized_groups: for the TSDTM main scissors, chords,
side scissors, supporting links, posts); the number of units N is fixed per design model. The family's optimizer block
may also narrow design.json's bounds (`bounds`) and set its own cable tension model (`tension_model`,
`peak_cable_tension_N`: `family_config`). Responses of one design (`RingDesign.responses`):

* the lowest elastic frequencies (cantilever at the spacecraft post by default, free-free on request); sizing
  derivatives exact (eigenvalue sensitivities on the affine K, M), geometry derivatives by central differences of a
  rebuilt model (step GEOMETRY_STEP, relative);
* total mass (sizing: exact; geometry: central differences);
* stowed diameter and height, deployed height (model/envelope.py; geometry only);
* per group Euler and local shell buckling margins under the load case of design.json, with the member forces
  linearised (value and adjoint Jacobian) at `update_loads`' point (the SQP's fixed point, optimize/design/sqp.py).

The constraints g(v) >= 0 of every problem (`constraint_values`) are scaled to O(1). Requirements, bounds and the
fairing are data (design.json through optimize/design/config.py); see docs/design.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse.linalg as sla

from tsdtm_drake.config import Material
from tsdtm_drake.model.envelope import envelope
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.config import DesignConfig, load_design_config
from tsdtm_drake.optimize.design.loads import DeploymentLoads, design_loads
from tsdtm_drake.optimize.design.sizing import (
    AffineStructure,
    GroupSizing,
    affine_structure,
    eigen,
    geometry_sensitivity,
    sized_groups,
    tube_section,
)
from tsdtm_drake.structure.elements import build_structure

GEOMETRY_STEP = 1e-3  # relative central-difference step of D and the deployed angle


def variables_of(groups: tuple[str, ...]) -> tuple[str, ...]:
    """Names of the design vector's entries for these sized groups."""
    return ("aperture_m", "deployed_angle_rad") + tuple(f"{g}_{p}" for g in groups for p in ("od_m", "wall_m"))


def __getattr__(name: str):
    """N_GROUPS, VARIABLES: the default family's (sizing.SIZED_GROUPS, read from its unit file when first asked for)."""
    if name in ("N_GROUPS", "VARIABLES"):
        from tsdtm_drake.optimize.design import sizing

        groups = sizing.SIZED_GROUPS
        return len(groups) if name == "N_GROUPS" else variables_of(groups)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def family_config(cfg: DesignConfig, topology) -> DesignConfig:
    """design.json's config as the family's optimizer block (data/units/NAME.json family.optimizer) amends it: `bounds`
    narrow design.json's (intersected, so applying it twice changes nothing), `tension_model` with
    `peak_cable_tension_N` replace the load case's cable tension (a family whose reduced tension model does not apply)
    and `lock_up_model` its lock-up loads (a family for which the per-design lock-up run is not validated)."""
    opt = topology.get("family", {}).get("optimizer", {})
    changes: dict = {}
    fb = {k: v for k, v in opt.get("bounds", {}).items() if not k.startswith("_")}
    if fb:
        changes["bounds"] = {k: (max(getattr(cfg.bounds, k)[0], float(lo)), min(getattr(cfg.bounds, k)[1], float(hi)))
                             for k, (lo, hi) in fb.items()}
    lc: dict = {}
    if "tension_model" in opt:
        lc["tension_model"] = str(opt["tension_model"])
        if "peak_cable_tension_N" in opt:
            lc["peak_cable_tension_N"] = float(opt["peak_cable_tension_N"])
    if "lock_up_model" in opt:
        lc["lock_up_model"] = str(opt["lock_up_model"])
    if lc:
        changes["load_case"] = lc
    return cfg.with_(**changes) if changes else cfg


# ---- buckling -------------------------------------------------------------------------------
def shell_knockdown(radius: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """NASA SP-8007 knock-down of axially compressed thin cylinders."""
    return 1.0 - 0.901 * (1.0 - np.exp(-np.sqrt(radius / wall) / 16.0))


def buckling_loads(od: np.ndarray, wall: np.ndarray, length: np.ndarray, mat: Material, k_eff: float) -> tuple[np.ndarray, np.ndarray]:
    """(Euler critical load, local shell critical load) in N per group, pin-ended tubes."""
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
    eigen: object | None = None  # the sizing.Eigen the frequencies come from (modes and shapes), for the reliability constraint


class RingDesign:
    """The design model of an N-unit ring: geometry cache, responses and their gradients."""

    def __init__(self, units: int, segments: int | None = None, boundary: str | None = None, material_name: str | None = None,
                 config: DesignConfig | None = None, spec: RingSpec | None = None, family: str | None = None) -> None:
        """N-unit ring of `family` (None: defaults.json's topology); None: design.json's elements per tube (segments.optimise)
        and boundary, defaults.json's material; `spec` (a report's design) gives the units, family, material and baseline
        geometry itself."""
        config = load_design_config() if config is None else config
        self.segments = config.segments.optimise if segments is None else segments
        self.boundary = config.requirements.boundary if boundary is None else boundary
        self.units = units
        if spec is None:
            spec = RingSpec(units=units, topology=family, material=material_name)
        self.spec = spec
        self.groups = sized_groups(spec.topology)
        self.variables = variables_of(self.groups)
        self.config = family_config(config, spec.topology)
        self.mat = self.spec.material
        self._reset()

    def _reset(self) -> None:
        """The model's state before any evaluation: no geometry cached, no member forces linearised."""
        self.n_modes = self.config.requirements.modes_constrained
        self._geo: dict[tuple[float, float], Geometry] = {}
        # design compression per group (N), linearised at _force_at by update_loads (value, Jacobian wrt v)
        self.member_force = np.zeros(len(self.groups))
        self._force_jac = np.zeros((len(self.groups), len(self.variables)))
        self._force_at: np.ndarray | None = None
        self.evaluations = 0
        self.rebuilds = 0
        # geometry derivative of the frequencies: "pencil" (eigenvalue sensitivity on central differences of G, k and M: no
        # eigensolves at the neighbours) or "eigen-fd" (central differences of the eigenvalues; the check)
        self.geometry_method = "pencil"

    def resegmented(self, segments: int) -> RingDesign:
        """The same ring, config and material on the model with `segments` elements per tube (a refinement's model)."""
        return RingDesign(self.units, segments, self.boundary, self.mat.name, self.config, self.spec)

    # ---- variables ----
    def baseline(self) -> np.ndarray:
        mech = Mechanism(self.spec)
        return np.r_[self.spec.aperture, math.radians(self.spec.deployed_angle_deg),
                     GroupSizing.uniform(mech.sec.outer_diameter, mech.sec.wall, self.mat, len(self.groups)).x]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        b, mf = self.config.bounds, self.config.manufacturing
        dmin = max(b.aperture_m[0], self.config.requirements.aperture_min_m)
        ng = len(self.groups)
        lo = np.r_[dmin, math.radians(b.deployed_angle_deg[0]), np.tile([b.outer_diameter_m[0], b.wall_m[0]], ng)]
        hi = np.r_[b.aperture_m[1], math.radians(b.deployed_angle_deg[1]), np.tile([b.outer_diameter_m[1], b.wall_m[1]], ng)]
        lo[3::2] = np.maximum(lo[3::2], mf.wall_min_m)
        lo[2::2] = np.maximum(lo[2::2], mf.outer_diameter_min_m)
        return lo, hi

    def sizing(self, v: np.ndarray) -> GroupSizing:
        return GroupSizing(np.asarray(v[2::2], float), np.asarray(v[3::2], float), self.mat)

    # ---- geometry ----
    def geometry(self, aperture: float, angle: float, segments: int | None = None) -> Geometry:
        key = (round(float(aperture), 12), round(float(angle), 12))
        k = self.segments if segments is None else segments
        if segments is None and key in self._geo:
            return self._geo[key]
        g = self._build_geometry(float(aperture), float(angle), k)
        self.rebuilds += 1
        if segments is None:
            if len(self._geo) > 64:
                self._geo.clear()
            self._geo[key] = g
        return g

    def _build_geometry(self, aperture: float, angle: float, k: int) -> Geometry:
        """The affine structural model (k elements per tube) and the envelope of the ring at D = aperture, deployed angle `angle`."""
        t0 = time.perf_counter()
        mech = Mechanism(replace(self.spec, aperture=aperture, deployed_angle=angle))
        am = affine_structure(build_structure(mech, k, self.boundary), self.groups)
        sto, dep = envelope(mech, 0.0), envelope(mech, 1.0)
        return Geometry(aperture, angle, am, sto.diameter, sto.height, dep.height, dep.diameter, time.perf_counter() - t0)

    def stowed_bundle(self, units: int, aperture: float, angle: float) -> tuple[float, float]:
        """(diameter, height) of the stowed bundle of this family's N-unit ring at D = aperture, deployed angle `angle` (rad)."""
        return stowed_envelope(replace(self.spec, units=units, aperture=float(aperture), deployed_angle=float(angle)))

    # ---- loads ----
    def member_forces(self, v: np.ndarray, segments: int | None = None, with_grad: bool = False, geometry_grad: bool = True):
        """Largest axial compression per group (N): inertial design load on the cantilevered ring plus the deployment loads
        of the geometry at v (`deployment_loads`).

        With `with_grad`, also d(force)/dv (groups x VARIABLES): the sizing columns exact by the adjoint of K u = M r a at
        each group's largest member (f_s = k_s G_s u: df_s/dc_K = B_s G_s u - B^T((G w)(G u)), df_s/dc_M,j = w^T M_j r a with
        K w = k_s G_s^T), the geometry columns (unless `geometry_grad` is False: left zero) by central differences of the same
        members on the neighbouring models. The max over members is not smooth; the gradient is that of the member that is the
        largest at v. The deployment loads are held at v's in the Jacobian (they do not depend on the sizing; the SQP
        re-evaluates them at every re-linearisation, docs/design.md, Loads per design).
        """
        geo = self.geometry(v[0], v[1], segments)
        am = self._load_model(v, geo)
        out, pick, jac = self._forces_on(am, v, with_grad)
        out = out + self.deployment_loads(v[0], v[1]).deployment_N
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

    def deployment_loads(self, aperture: float, angle: float) -> DeploymentLoads:
        """The deployment loads of this ring at D = aperture, deployed angle `angle` (rad): optimize/design/loads.py, with the
        load case as the family amends it (family_config)."""
        return design_loads(self.spec, aperture, angle, self.config.load_case)

    def _load_model(self, v: np.ndarray, geo: Geometry) -> AffineStructure:
        if self.boundary == "cantilever":
            return geo.model
        # the load case is defined on the cantilevered ring
        spec = replace(self.spec, aperture=float(v[0]), deployed_angle=float(v[1]))
        return affine_structure(build_structure(Mechanism(spec), geo.model.structure.segments_per_tube, "cantilever"), self.groups)

    def _forces_on(self, am: AffineStructure, v: np.ndarray, with_grad: bool, pick: list | None = None):
        """(|inertial force| per group, the (direction, spring) taken per group, d/dv or None); `pick` fixes the members."""
        sz = self.sizing(v)
        ck, cm, dck, dcm = sz.constants()
        k, m = am.stiffness(ck), am.mass(cm)
        lu = sla.splu(k.tocsc())
        a = self.config.load_case.design_acceleration_m_s2
        kvec = am.k0 + am.B @ ck
        rhs, us, forces = [], [], []
        for d in range(3):
            r = np.zeros(am.n_dof)
            r[3 + d::6] = 1.0  # rigid translation of every body origin
            rhs.append(r * a)
            us.append(lu.solve(m @ (r * a)))
            forces.append(kvec * (am.G @ us[-1]))
        out, chosen = np.zeros(len(self.groups)), []
        for gi, g in enumerate(self.groups):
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
        jac = np.zeros((len(self.groups), len(v)))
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
            return self.member_force, np.zeros((len(self.groups), len(v)))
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
        b = self.config.buckling
        od, wall = np.asarray(v[2::2], float), np.asarray(v[3::2], float)
        pe, ps = buckling_loads(od, wall, lengths, self.mat, b.effective_length_factor)
        p = np.maximum(self.design_forces(v)[0], 1e-9) * b.factor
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
                      eu, np.zeros((len(self.groups), nv)), sh, np.zeros((len(self.groups), nv)), e.clusters, e)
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
        b = self.config.buckling
        od, wall = np.asarray(v[2::2], float), np.asarray(v[3::2], float)
        force, dforce = self.design_forces(v)
        p = np.maximum(force, 1e-9) * b.factor
        a, i, da, di = tube_section(od, wall)
        ke = b.effective_length_factor
        ce = math.pi**2 * self.mat.youngs_modulus / (ke * lengths) ** 2
        rm = (od - wall) / 2
        c3 = self.mat.youngs_modulus / math.sqrt(3 * (1 - self.mat.poisson_ratio**2))
        gam = shell_knockdown(rm, wall)
        # d gamma: gamma = 1 - 0.901 (1 - exp(-s/16)), s = sqrt(rm / wall)
        s_ = np.sqrt(rm / wall)
        dg_ds = -0.901 * np.exp(-s_ / 16) / 16
        ds_drm, ds_dw = 0.5 / (s_ * wall), -0.5 * rm / (s_ * wall**2)
        drm = np.array([0.5, -0.5])  # d rm / d(od, wall)
        for gi in range(len(self.groups)):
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


def design_for_spec(spec: RingSpec | None = None, segments: int | None = None, config: DesignConfig | None = None) -> RingDesign:
    """The design model of a given ring (a report's RingSpec: units, material, aperture, deployed angle), with the aperture and
    angle bounds (and the aperture requirement) widened to contain its geometry; None: design.json's N (defaults.units) at the
    bounds' lower corner, where the geometry-free min-mass SQP ends (both at their bounds)."""
    cfg = load_design_config() if config is None else config
    b = cfg.bounds
    if spec is None:
        a_lo = max(b.aperture_m[0], cfg.requirements.aperture_min_m)
        spec = RingSpec(units=cfg.defaults.units, aperture=a_lo, deployed_angle=math.radians(b.deployed_angle_deg[0]))
    return RingDesign(spec.units, segments, config=containing(cfg, spec.aperture, spec.deployed_angle_deg), spec=spec)


def containing(cfg: DesignConfig, aperture: float, angle_deg: float) -> DesignConfig:
    """cfg with its aperture and angle bounds, and its aperture requirement, widened to contain this geometry."""
    b = cfg.bounds
    return cfg.with_(bounds={"aperture_m": (min(b.aperture_m[0], aperture), max(b.aperture_m[1], aperture)),
                             "deployed_angle_deg": (min(b.deployed_angle_deg[0], angle_deg), max(b.deployed_angle_deg[1], angle_deg))},
                     requirements={"aperture_min_m": min(cfg.requirements.aperture_min_m, aperture)})


# ---- constraints -------------------------------------------------------------------------------
FAIRING_CONSTRAINTS = ("stowed diameter <= fairing", "stowed height <= fairing")


def constraint_names(design: RingDesign) -> list[str]:
    """Names of `constraint_values`' rows."""
    return ([f"f{i + 1} >= f_min" for i in range(design.n_modes)] + list(FAIRING_CONSTRAINTS)
            + [f"Euler buckling {g}" for g in design.groups] + [f"shell buckling {g}" for g in design.groups])


def constraint_values(design: RingDesign, r: Responses, f_min: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g(v) >= 0 and its Jacobian wrt v, scaled to O(1); f_min may be one value per constrained mode."""
    f_min = np.broadcast_to(np.asarray(f_min, float), r.freq.shape)
    dia, hgt = design.config.fairing.limits()
    g = np.r_[r.freq / f_min - 1.0, 1.0 - r.envelope[0] / dia, 1.0 - r.envelope[1] / hgt, r.euler_margin, r.shell_margin]
    jac = np.vstack([r.d_freq / f_min[:, None], -r.d_envelope[0] / dia, -r.d_envelope[1] / hgt, r.d_euler, r.d_shell])
    return g, jac


def fairing_misfit(design: RingDesign, aperture: float, angle: float) -> list[str]:
    """What of the stowed bundle exceeds the fairing at this geometry (the envelope does not depend on the sizing)."""
    geo, (dia, hgt) = design.geometry(aperture, angle), design.config.fairing.limits()
    return [f"stowed {what} {x:.2f} m > fairing {lim:g} m"
            for what, x, lim in (("diameter", geo.stowed_diameter, dia), ("height", geo.stowed_height, hgt)) if x > lim]


def stowed_envelope(spec: RingSpec) -> tuple[float, float]:
    """(diameter, height) of the stowed bundle of `spec` (m)."""
    e = envelope(Mechanism(spec), 0.0)
    return float(e.diameter), float(e.height)


def smallest_fitting_units(design: RingDesign, aperture: float, angle: float) -> int | None:
    """The smallest N (3 .. design.json bounds.units' upper end) whose stowed bundle fits the fairing at this geometry, or None.

    At the geometry bounds' lower corner (smallest aperture and deployed angle) a ring stows smallest: the stowed height
    grows with the aperture (every length scales with D) and, measured for N = 6 .. 30, with the deployed angle; the
    stowed diameter does not depend on N (3.37 m at 25 m / 40 deg)."""
    dia, hgt = design.config.fairing.limits()
    for n in range(3, design.config.bounds.units[1] + 1):
        d, h = design.stowed_bundle(n, aperture, angle)
        if d <= dia and h <= hgt:
            return n
    return None


SHEAR_DIRECTIONS = (4, 5)  # a beam coupling's bushing-frame translations across the tube (3 is along it: EA / l)


def shear_rigid_eigenvalues(model: AffineStructure, lam: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """The eigenvalues `lam` (mass-normalised shapes `phi`) with the beam couplings' shear springs made rigid, to first
    order in their compliance.

    Those springs enter K as K_s = G_sᵀ diag(s) G_s with one stiffness s per spring (no group constant: B's rows are 0).
    In the compliance 1/s, λ(s) = λ∞ − C / s + O(s⁻²), so λ∞ = λ + s dλ/ds + O(s⁻²), and s dλ/ds = φᵀ K_s φ exactly
    (the eigenvalue derivative). Over the computed modes that is the eigenvalues of diag(λ) + Φᵀ K_s Φ (a near-degenerate
    pair's shapes mix: its 2 x 2 block is not diagonal). Ascending."""
    kinds = np.array([c.kind for c in model.structure.couplings])[model.spring_coupling]
    shear = (kinds == "beam") & np.isin(model.spring_direction, SHEAR_DIRECTIONS)
    g = model.G[np.flatnonzero(shear)] @ phi
    a = np.diag(lam) + g.T @ (model.k0[shear][:, None] * g)
    return np.linalg.eigvalsh(0.5 * (a + a.T))


def frequencies_on(design: RingDesign, v: np.ndarray, segments: int) -> tuple[np.ndarray, int, float]:
    """(f1.. in Hz, DoF, mass in kg) of design v on a rebuilt model with `segments` elements per tube."""
    f, _, dof, mass = _level(design, v, segments)
    return f, dof, mass


def _level(design: RingDesign, v: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray, int, float]:
    """(f1.. Hz, f1.. Hz with the beam couplings' shear springs made rigid (`shear_rigid_eigenvalues`), DoF, mass kg) of
    design v on a rebuilt model with `segments` elements per tube: one eigensolve."""
    geo = design.geometry(v[0], v[1], segments)
    sz = design.sizing(v)
    e = eigen(geo.model, sz, design.n_modes)
    rigid = np.sqrt(np.maximum(shear_rigid_eigenvalues(geo.model, e.lam, e.phi), 0.0)) / (2 * math.pi)
    return e.frequencies_hz, rigid, geo.model.n_dof, geo.model.total_mass(sz.constants()[1][0::2])


def richardson(f_k: np.ndarray, f_2k: np.ndarray, order: float) -> np.ndarray:
    """Richardson's extrapolation to k -> inf of values at k and 2 k elements per tube, error ~ (1 / k)^order."""
    return f_2k + (f_2k - f_k) / (2.0**order - 1.0)


def observed_order(f_k: np.ndarray, f_2k: np.ndarray, f_4k: np.ndarray) -> np.ndarray:
    """log2 of the ratio of successive differences per mode (nan where they are not of one sign)."""
    d1, d2 = np.asarray(f_k) - np.asarray(f_2k), np.asarray(f_2k) - np.asarray(f_4k)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(d1 * d2 > 0, np.log2(np.abs(d1) / np.maximum(np.abs(d2), 1e-300)), np.nan)


def verify(design: RingDesign, v: np.ndarray, segments: int) -> dict:
    """f1.. of design v converged in the elements per tube: the acceptance value of the verification.

    Solved at k = segments, 2 k and 4 k (with segments.shear_rigid, each k's frequencies with the beam couplings' shear
    springs made rigid: `shear_rigid_eigenvalues`, as their per-coupling compliance grows with k and leaves the model no
    limit); `frequencies_hz` is Richardson's extrapolation of k and 2 k with the
    discretisation's known order (design.json segments.richardson_order), `error_estimate_hz` its distance to the
    extrapolation of 2 k and 4 k. When the lowest mode's relative estimate exceeds segments.converged_rtol the ladder
    moves up one k (8 k, ...: extrapolated from 2 k and 4 k) while k <= segments.verify_max; `converged` says whether it
    ended below. `model_segments` is the finer k of the pair extrapolated (the model design_optimum.sdf is written on);
    `frequencies_by_k_hz` holds every k's model frequencies, `frequencies_shear_rigid_by_k_hz` the same shear-rigid,
    `observed_order` the order the three k of the last step show (of the values extrapolated)."""
    t0 = time.perf_counter()
    sg = design.config.segments
    p, tol = sg.richardson_order, sg.converged_rtol
    ks = [segments, 2 * segments, 4 * segments]
    f, raw, rigid, dof = {}, {}, {}, {}

    def solve_at(k: int) -> float:
        raw[k], rigid[k], dof[k], mass = _level(design, v, k)
        f[k] = rigid[k] if sg.shear_rigid else raw[k]
        return mass

    for k in ks:
        mass = solve_at(k)
    while True:
        a, b, c = ks[-3:]
        ext, nxt = richardson(f[a], f[b], p), richardson(f[b], f[c], p)
        err = np.abs(nxt - ext)
        i = int(np.argmin(ext))
        rel = float(err[i] / ext[i])
        if rel <= tol or 2 * c > sg.verify_max:
            break
        ks.append(2 * c)
        mass = solve_at(2 * c)
    return {"segments": segments, "extrapolated_from": [a, b], "model_segments": b, "error_check_segments": c,
            "frequencies_hz": ext.tolist(), "frequencies_by_k_hz": {str(k): raw[k].tolist() for k in ks},
            "frequencies_shear_rigid_by_k_hz": {str(k): rigid[k].tolist() for k in ks},
            "error_estimate_hz": err.tolist(), "relative_error_estimate": rel, "converged": rel <= tol, "converged_rtol": tol,
            "richardson_order": p, "shear_rigid": sg.shear_rigid, "observed_order": observed_order(f[a], f[b], f[c]).tolist(),
            "n_dof": dof[b], "mass_kg": mass, "time_s": time.perf_counter() - t0}


def verification_label(ver: dict) -> str:
    """Where a verified f1 comes from: 'k = a, b extrapolated', or 'k = K' for a one-k verification (a stand-in's)."""
    if "extrapolated_from" in ver:
        a, b = ver["extrapolated_from"]
        return f"k = {a}, {b} extrapolated"
    return f"k = {ver.get('segments')}"
