"""Planar unit linkage: design from parameters and loop-closure solve.

A unit lives in its own vertical plane with 2D coordinates (x along the chord,
y up) and origin at the central pivot. Every link is a rigid body with pose
(x, y, psi); a configuration is found by Gauss-Newton on the pin equations,
not by interpolation, to a residual below 1e-9 m. A unit with pin-position errors
(UnitSpec.pin_errors) cannot close exactly; its configuration is the least-squares one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import brentq

from tsdtm_drake.config import Bound, Topology, bounded, load_topology, validate
from tsdtm_drake.errors import InputError, SolveError

CLOSURE_TOL = 1e-11  # m; well under the 1e-9 m promised to users
# A unit with pin-position errors cannot close exactly (its loops are over-constrained, 4 redundant pin rows on the
# TSDTM): its closure is the least-squares pose, converged when the gradient J^T r of the squared residual is below
# LS_GRAD_TOL (m^2 per unit of z: J's entries are O(1) and O(link length), so the round-off of J^T r is ~ a few m x
# 1e-15 m, measured 1.5e-14 at the TSDTM's minimum) or the Levenberg-Marquardt step below LS_STEP_TOL (m).
LS_GRAD_TOL = 1e-13
STOWED_BRACKET = 0.01  # rad about the nominal stowed scissor angle, where a unit with pin errors finds its own
LS_STEP_TOL = 1e-14
# Levenberg-Marquardt's iteration cap: at the deployed dead centre the chords' fold is a near-null direction of J and
# the damped steps creep along it (the 12-unit ring's reliability sample 100 of seed 1 at theta = 80 deg: the gradient
# stalls at ~8.7e-8 for ~800 iterations with the damping bouncing at 1e-7, then drops below LS_GRAD_TOL; 200 was too few)
LS_MAX_ITERATIONS = 2000


# Every parameter bound is declared once, on the spec whose field it is (see config.validate).
DEPLOYED_ANGLE = Bound("deployed-angle", lo=0.0, hi=math.pi / 2, display=180 / math.pi, unit="deg")
STOWED_ANGLE = Bound("stowed-angle", lo=0.0, below="deployed_angle", display=180 / math.pi, unit="deg")
POST_OFFSET_RATIO = Bound("post-offset-ratio", lo=0.0, hi=0.5, lo_open=False)


@dataclass(frozen=True)
class UnitSpec:
    """Geometric parameters of one unit (SI units, angles in radians)."""

    chord: float = bounded(parameter="aperture", lo=0.0, unit="m")  # deployed distance between the two post axes, m
    deployed_angle: float = field(default=None, metadata={"bound": DEPLOYED_ANGLE})  # L1 to the horizontal links, deployed
    stowed_angle: float = field(default=None, metadata={"bound": STOWED_ANGLE})  # same angle on the folded branch when stowed
    topology: Topology | str = "tsdtm"  # a name is looked up in the package data
    variant: str = "with-links"
    post_offset_ratio: float | None = field(default=None, metadata={"bound": POST_OFFSET_RATIO})  # None = the topology's value
    # pin-position errors, (link, node, dx, dy): the centre of that link's bore at that node is (dx, dy) m off its nominal
    # place in the link's frame (a pin sitting off-centre in its clearance); () is the nominal, exact geometry
    pin_errors: tuple[tuple[str, str, float, float], ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.topology, str):
            object.__setattr__(self, "topology", load_topology(self.topology))
        if self.post_offset_ratio is None:
            object.__setattr__(self, "post_offset_ratio", float(self.topology.posts["offset_ratio"]))
        validate(self)
        if self.variant not in self.topology.variants:
            known = ", ".join(self.topology.variants)
            raise InputError("variant", f"unknown variant '{self.variant}' (known: {known})")
        links = self.topology["links"]
        for e in self.pin_errors:
            if len(e) != 4 or e[0] not in links or e[1] not in links[e[0]]["nodes"] or not all(math.isfinite(float(x)) for x in e[2:]):
                raise InputError("pin-errors", f"each entry is (link, node on it, dx, dy) with finite offsets, got {e!r}")


@dataclass
class UnitConfig:
    """A solved configuration: link poses and node positions in the unit plane."""

    theta: float  # scissor angle L1-L2 at the driver node, rad
    poses: dict[str, np.ndarray]  # link -> (x, y, psi)
    nodes: dict[str, np.ndarray]  # node -> (x, y)
    residual: float  # max pin mismatch, m


@dataclass
class UnitRates:
    """Derivatives along the motion with respect to the scissor angle theta: first (poses, nodes) and second (…2)."""

    poses: dict[str, np.ndarray]  # link -> d(x, y, psi)/dtheta
    poses2: dict[str, np.ndarray]  # link -> d2(x, y, psi)/dtheta2
    nodes: dict[str, np.ndarray]  # node -> d(x, y)/dtheta
    nodes2: dict[str, np.ndarray]


@dataclass
class PathRates:
    """UnitRates of chosen nodes and links along a motion (UnitLinkage.rates_along), a row per theta."""

    nodes: np.ndarray  # (theta, node, 2) d(x, y)/dtheta
    nodes2: np.ndarray  # (theta, node, 2) d2(x, y)/dtheta2
    angles: np.ndarray  # (theta, link) dpsi/dtheta
    angles2: np.ndarray  # (theta, link) d2psi/dtheta2


def node_links(links: Mapping[str, Mapping]) -> dict[str, list[str]]:
    """The node -> links incidence of a set of links (each listing its nodes)."""
    at: dict[str, list[str]] = {}
    for name, link in links.items():
        for n in link["nodes"]:
            at.setdefault(n, []).append(name)
    return at


def _rot(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


def _rots(psi: np.ndarray) -> np.ndarray:
    """_rot of each angle, stacked (n, 2, 2) (numpy's cos / sin give math's to the bit on the machines measured)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


QR_RANK_TOL = 1e-10  # |R_ii| below this times the largest: QR takes J_z as rank-deficient (rates_along's SVD fallback)


def _qr(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Householder QR of a tall Jacobian (reduced), None where its R is rank-deficient to QR_RANK_TOL."""
    q, r = np.linalg.qr(jac)
    d = np.abs(np.diag(r))
    return (q, r) if d.size and d.min() > QR_RANK_TOL * d.max() else None


def _qr_solve(qr: tuple[np.ndarray, np.ndarray] | None, jac: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-squares solution of jac x = b from its QR (the SVD solve, np.linalg.lstsq, where there is none)."""
    if qr is None:
        return np.linalg.lstsq(jac, b, rcond=None)[0]
    q, r = qr
    return solve_triangular(r, q.T @ b, check_finite=False)


@dataclass(frozen=True)
class _ClosureRows:
    """The pin equations as arrays: entry e adds sign[e] * (world position of point[e] on link[e]) to rows row[e],
    row[e] + 1; entries come in pairs (first body at a pin, then another), then the driver node's one."""

    link: np.ndarray  # link index into z / 3
    point: np.ndarray  # (e, 2) link-local point
    sign: np.ndarray
    row: np.ndarray
    n_pairs: int
    psi: np.ndarray  # z index of each driven angle (the driver links' first, then the topology's coupled angles)
    psi0: tuple[float, ...]  # a driven angle is psi0 + rate * theta
    rate: tuple[float, ...]


@dataclass
class UnitLinkage:
    """A unit topology instantiated at a size: link lengths, local node coordinates, solver."""

    spec: UnitSpec

    @property
    def topo(self) -> Topology:
        return self.spec.topology

    # ---- design -------------------------------------------------------
    @cached_property
    def active_links(self) -> dict[str, dict]:
        """The variant's links that are bodies (a `closure_only` link stands for a post: it is solved, not built)."""
        removed = set(self.topo["variants"][self.spec.variant]["remove_groups"])
        return {k: v for k, v in self.topo["links"].items() if v.get("group") not in removed and not v.get("closure_only")}

    @cached_property
    def closure_links(self) -> dict[str, dict]:
        """The links the closure solves: the active ones, less `telescoping` links (a strut's two halves slide on each
        other, so they close nothing), plus the `closure_only` ones. The active links themselves when the topology
        has neither kind."""
        if not any(v.get("closure_only") or v.get("telescoping") for v in self.topo["links"].values()):
            return self.active_links
        removed = set(self.topo["variants"][self.spec.variant]["remove_groups"])
        return {k: v for k, v in self.topo["links"].items()
                if not v.get("telescoping") and (v.get("closure_only") or v.get("group") not in removed)}

    @cached_property
    def full_closure_links(self) -> Mapping[str, Mapping]:
        """Every link of the topology that the closure can solve (the full topology less its telescoping links)."""
        if not any(v.get("telescoping") for v in self.topo["links"].values()):
            return self.topo["links"]
        return {k: v for k, v in self.topo["links"].items() if not v.get("telescoping")}

    @cached_property
    def telescoping_links(self) -> dict[str, dict]:
        """Active links posed after the solve from their first node toward another (`toward`): the two halves of a
        telescoping strut, each rigid, sliding on each other at a `slide` node."""
        return {k: v for k, v in self.active_links.items() if v.get("telescoping")}

    @cached_property
    def active_nodes(self) -> list[str]:
        used = {n for link in self.active_links.values() for n in link["nodes"]}
        return [n for n in self.topo["nodes"] if n in used]

    @cached_property
    def post_offset(self) -> float:
        return self.spec.post_offset_ratio * self.spec.chord

    def _lattice_positions(self, phi: float, a: float) -> dict[str, np.ndarray]:
        u = 0.5 * a * np.array([math.cos(phi), math.sin(phi)])
        v = 0.5 * a * np.array([-math.cos(phi), math.sin(phi)])
        return {n: i * u + j * v for n, (i, j) in ((n, d["lattice"]) for n, d in self.topo["nodes"].items())}

    @cached_property
    def scale(self) -> float:
        """Lattice parameter a (= L1/2 for the TSDTM) that makes the post-to-post chord exact."""
        unit = self._lattice_positions(self.spec.deployed_angle, 1.0)
        posts = self.topo["posts"]
        width = unit[posts["right"]["pin"]][0] - unit[posts["left"]["pin"]][0]
        span = self.spec.chord - 2 * self.post_offset
        if span <= 0:
            raise InputError("aperture", "post offset leaves no room for the linkage")
        return span / width

    @cached_property
    def deployed_nodes(self) -> dict[str, np.ndarray]:
        return self._lattice_positions(self.spec.deployed_angle, self.scale)

    @cached_property
    def local_nodes(self) -> dict[str, dict[str, np.ndarray]]:
        """Node coordinates in each link's frame (origin first node, x toward last node)."""
        out = {}
        p = self.deployed_nodes
        for name, link in self.topo["links"].items():
            p0, p1 = p[link["nodes"][0]], p[link["nodes"][-1]]
            psi = math.atan2(*(p1 - p0)[::-1])
            rt = _rot(psi).T
            out[name] = {n: rt @ (p[n] - p0) for n in link["nodes"]}
        for k, n, dx, dy in self.spec.pin_errors:
            out[k][n] = out[k][n] + np.array([float(dx), float(dy)])
        return out

    @cached_property
    def link_lengths(self) -> dict[str, float]:
        """Nominal first-to-last node lengths (the tubes; pin errors move the bores, not the tube, see local_nodes)."""
        return {k: float(np.linalg.norm(self.nominal.local_nodes[k][v["nodes"][-1]])) for k, v in self.topo["links"].items()}

    @cached_property
    def nominal(self) -> UnitLinkage:
        """The same unit without pin errors (itself when it has none)."""
        return self if not self.spec.pin_errors else UnitLinkage(replace(self.spec, pin_errors=()))

    def lugs(self, links: Mapping[str, Mapping] | None = None) -> list[tuple[str, str]]:
        """(link, node) of every bore at a pin of the closure (a node shared by two or more links), in pin order then the
        pin's links in topology order: the places a pin-position error can sit."""
        return [(k, n) for n, ls in self._pins(self.closure_links if links is None else links) for k in ls]

    @cached_property
    def deployed_theta(self) -> float:
        """Driver angle when deployed: the topology's driver.deployed_theta = [c0, c1] gives c0 + c1 * deployed angle
        (absent: pi - 2 * deployed angle, the scissor angle of the TSDTM lattice)."""
        coef = self.topo["driver"].get("deployed_theta")
        if coef is None:
            return math.pi - 2 * self.spec.deployed_angle
        return float(coef[0]) + float(coef[1]) * self.spec.deployed_angle

    @cached_property
    def driven_angles(self) -> list[tuple[str, float, float]]:
        """(link, psi0, rate): the closure holds each link's angle at psi0 + rate * theta. The driver's two links first
        (driver.angles, absent: pi/2 -+ theta/2, the scissor's halves about the vertical), then driver.coupled."""
        drv = self.topo["driver"]
        ang = drv.get("angles", ((math.pi / 2, -0.5), (math.pi / 2, 0.5)))
        out = [(k, float(a[0]), float(a[1])) for k, a in zip(drv["links"], ang, strict=True)]
        return out + [(str(c[0]), float(c[1]), float(c[2])) for c in drv.get("coupled", ())]

    @cached_property
    def node_links(self) -> dict[str, list[str]]:
        """Node -> the active links through it, in topology order."""
        return node_links(self.active_links)

    # ---- closure solve ------------------------------------------------
    def _pins(self, links: Mapping[str, Mapping]) -> list[tuple[str, list[str]]]:
        at = self.node_links if links is self.active_links else node_links(links)
        return [(n, ls) for n, ls in at.items() if len(ls) > 1]

    def _closure(self, links: dict[str, dict]) -> tuple[list[str], dict[str, int], list[tuple[str, list[str]]]]:
        names = list(links)
        return names, {k: i for i, k in enumerate(names)}, self._pins(links)

    def _rows(self, links: dict[str, dict]) -> _ClosureRows:
        """The closure equations of `links` as index arrays (built once per links mapping)."""
        cache = self.__dict__.setdefault("_rows_cache", {})
        hit = cache.get(id(links))
        if hit is not None and hit[0] is links:
            return hit[1]
        _, idx, pins = self._closure(links)
        drv = self.topo["driver"]
        la = drv["links"][0]
        local = self.local_nodes
        link, point, sign = [], [], []
        for n, ls in pins:
            for other in ls[1:]:
                link += [idx[ls[0]], idx[other]]
                point += [local[ls[0]][n], local[other][n]]
                sign += [1.0, -1.0]
        n_pairs = len(link) // 2
        link.append(idx[la])
        point.append(local[la][drv["node"]])
        sign.append(1.0)
        driven = [d for d in self.driven_angles if d[0] in idx]
        rows = _ClosureRows(np.array(link, dtype=int), np.array(point, dtype=float).reshape(-1, 2), np.array(sign),
                            np.repeat(np.arange(n_pairs + 1), [2] * n_pairs + [1]) * 2, n_pairs,
                            np.array([3 * idx[k] + 2 for k, _, _ in driven], dtype=int), tuple(d[1] for d in driven), tuple(d[2] for d in driven))
        cache[id(links)] = (links, rows)  # the mapping is kept with its entry, so its id cannot be reused
        return rows

    def _residual(self, z: np.ndarray, theta: float, links: dict[str, dict]) -> tuple[np.ndarray, np.ndarray]:
        """Closure equations r(z, theta) = 0 and their Jacobian dr/dz.

        Rows: every extra body at a pin coincides with the first (2 each), the driver node at the origin (2),
        and each driven angle at psi0 + rate * theta (1 each; the TSDTM's two: pi/2 -+ theta/2); theta enters only those."""
        c = self._rows(links)
        nrow = 2 * c.n_pairs + 2 + len(c.psi)
        r = np.zeros(nrow)
        jac = np.zeros((nrow, z.size))
        k = 3 * c.link
        psi = z[k + 2]
        # R p as a stack of the same 2x2 products as _rot(psi) @ p, so the result is the same to the bit
        Rp = np.matmul(_rots(psi), c.point[:, :, None])[:, :, 0]
        dRp = np.matmul(_rots(psi + math.pi / 2), c.point[:, :, None])[:, :, 0]  # d(R p)/dpsi = R(psi + pi/2) p
        np.add.at(r, c.row, c.sign * (z[k] + Rp[:, 0]))
        np.add.at(r, c.row + 1, c.sign * (z[k + 1] + Rp[:, 1]))
        np.add.at(jac, (c.row, k), c.sign)
        np.add.at(jac, (c.row + 1, k + 1), c.sign)
        np.add.at(jac, (c.row, k + 2), c.sign * dRp[:, 0])
        np.add.at(jac, (c.row + 1, k + 2), c.sign * dRp[:, 1])
        row = 2 * c.n_pairs + 2
        for m, (i, psi0, rate) in enumerate(zip(c.psi, c.psi0, c.rate, strict=True)):
            r[row + m] = z[i] - (psi0 + rate * theta)  # the TSDTM's pi/2 + (-0.5 theta): pi/2 - theta/2 to the bit
            jac[row + m, i] = 1.0
        return r, jac

    def _curvature_rhs(self, z: np.ndarray, zdot: np.ndarray, links: dict[str, dict]) -> np.ndarray:
        """d2r/dz2 [zdot, zdot]: the only second-order terms are -R(psi) p_local psi_dot^2 at each pin point."""
        c = self._rows(links)
        out = np.zeros(2 * c.n_pairs + 2 + len(c.psi))
        k = 3 * c.link
        w2 = np.float_power(zdot[k + 2], 2.0)  # pow, as the scalar ** 2 of the per-point form (an array's ** 2 is x * x)
        cent = -np.matmul(_rots(z[k + 2]), c.point[:, :, None])[:, :, 0] * w2[:, None]
        np.add.at(out, c.row, c.sign * cent[:, 0])
        np.add.at(out, c.row + 1, c.sign * cent[:, 1])
        return out

    def _lattice_guess(self, theta: float, links: dict[str, dict], names: list[str], idx: dict[str, int]) -> np.ndarray:
        """Newton's cold start: the lattice at the current scissor angle (driver.guess "deployed": at the deployed angle,
        for a topology whose lattice does not follow the driver), nodes with a fold hint pushed out."""
        follows = self.topo["driver"].get("guess", "driver") == "driver"
        guess = self._lattice_positions(math.pi / 2 - theta / 2 if follows else self.spec.deployed_angle, self.scale)
        if abs(theta - self.deployed_theta) > 1e-12:
            for n, d in self.topo["nodes"].items():
                if "fold_hint" in d:
                    guess[n] = guess[n] + 0.5 * self.scale * np.asarray(d["fold_hint"], float)
        z = np.zeros(3 * len(names))
        for k in names:
            p0, p1 = guess[links[k]["nodes"][0]], guess[links[k]["nodes"][-1]]
            z[3 * idx[k] : 3 * idx[k] + 2] = p0
            z[3 * idx[k] + 2] = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        return z

    def _pose_vector(self, cfg: UnitConfig, links: dict[str, dict]) -> np.ndarray:
        return np.concatenate([cfg.poses[k] for k in links])

    def solve(self, theta: float, links: dict[str, dict] | None = None,
              start: tuple[UnitConfig, UnitRates] | None = None) -> UnitConfig:
        """Solve the loop closures at scissor angle theta (rad). `start`: a solved configuration near theta on the
        wanted branch and its tangent (from the same `links`), whose first-order prediction at theta Newton starts from
        (continuation along a motion: a step or two instead of the lattice guess's five or six)."""
        links = self.closure_links if links is None else links
        if self.spec.pin_errors:  # Levenberg-Marquardt from the nominal unit's closed pose, whatever the start
            z, r = self._least_squares(theta, links)
            return self._assemble(z, r, theta, links)
        if start is not None:
            cfg0, rates0 = start
            z = self._pose_vector(cfg0, links) + np.concatenate([rates0.poses[k] for k in links]) * (theta - cfg0.theta)
        else:
            names, idx, _ = self._closure(links)
            z = self._lattice_guess(theta, links, names, idx)
        z, r, _ = self._newton(z, theta, links)
        return self._assemble(z, r, theta, links)

    def first_order(self, theta: float, links: dict[str, dict] | None = None) -> UnitConfig:
        """The least-squares closure at theta to first order in the pin errors: one Gauss-Newton step from the nominal
        unit's closed pose z0. The residual is linear in the errors at fixed poses (r(z0) = dr/de e), so the step
        J_z dz = -r(z0) is the implicit-function theorem's dz/de e (error_rates) and the pose is the solved one's to
        O(e^2) off the dead centre (at it J_z loses a rank and the pose is not smooth in e). The nominal pose itself
        without errors."""
        links = self.closure_links if links is None else links
        z = self._nominal_pose(theta, links)
        if self.spec.pin_errors:
            r, jac = self._residual(z, theta, links)
            z = z + np.linalg.lstsq(jac, -r, rcond=None)[0]
        r, _ = self._residual(z, theta, links)
        return self._assemble(z, r, theta, links)

    def _assemble(self, z: np.ndarray, r: np.ndarray, theta: float, links: Mapping[str, Mapping]) -> UnitConfig:
        """The UnitConfig of the closure pose z (residual r): the links' poses, every node on the first link listing it,
        the telescoping links from their end nodes."""
        names, idx, _ = self._closure(links)
        local = self.local_nodes

        def point(zz, k, n):
            i = 3 * idx[k]
            return zz[i : i + 2] + _rot(zz[i + 2]) @ local[k][n]

        poses = {k: z[3 * idx[k] : 3 * idx[k] + 3].copy() for k in names}
        nodes = {}
        for k in names:
            for n in links[k]["nodes"]:
                nodes.setdefault(n, point(z, k, n))
        pairs = r[: 2 * self._rows(links).n_pairs].reshape(-1, 2)  # r at the solution: first minus other body at each pin
        resid = max((np.linalg.norm(d) for d in pairs), default=0.0)
        if links is self.closure_links:
            for k, link in self.telescoping_links.items():
                a, b = self._telescoping_ends(k)
                p0, p1 = nodes[a], nodes[b]
                poses[k] = np.array([p0[0], p0[1], math.atan2(p1[1] - p0[1], p1[0] - p0[0])])
                for n in link["nodes"]:
                    nodes.setdefault(n, p0 + _rot(poses[k][2]) @ local[k][n])
        return UnitConfig(theta=theta, poses=poses, nodes=nodes, residual=float(resid))

    def _newton(self, z: np.ndarray, theta: float, links: dict[str, dict], qr: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss-Newton on the closure from z: (z, r, dr/dz) at the first iterate whose residual is below CLOSURE_TOL; its
        steps by the SVD solve (np.linalg.lstsq), or with `qr` by Householder QR (rates_along)."""
        for _ in range(60):
            r, jac = self._residual(z, theta, links)
            if np.max(np.abs(r)) < CLOSURE_TOL:
                return z, r, jac
            z = z + (_qr_solve(_qr(jac), jac, -r) if qr else np.linalg.lstsq(jac, -r, rcond=None)[0])
        raise SolveError(f"loop closure did not converge at theta = {math.degrees(theta):.4f} deg "
                         f"(residual {np.max(np.abs(r)):.3e} m)")

    def _nominal_pose(self, theta: float, links: Mapping[str, Mapping]) -> np.ndarray:
        """The nominal unit's closed pose at theta as this unit's pose vector over `links` (the start of the least-squares
        closure and of the first-order one)."""
        nom = self.nominal
        same = {id(self.closure_links): nom.closure_links, id(self.full_closure_links): nom.full_closure_links}
        return nom._pose_vector(nom.solve(theta, same.get(id(links), links)), links)

    def _least_squares(self, theta: float, links: Mapping[str, Mapping]) -> tuple[np.ndarray, np.ndarray]:
        """(z, r): the least-squares closure of a unit with pin errors, by Levenberg-Marquardt from the nominal unit's
        closed pose (the stationary point of |r|^2 nearest it; at the deployed dead centre, where the chord links' fold
        is a null direction of J, that keeps the nominal unit's straight chords). A pose that closes to CLOSURE_TOL (zero
        errors) is returned as it is, so zero errors give the nominal pose to the bit."""
        z = self._nominal_pose(theta, links)
        r, jac = self._residual(z, theta, links)
        cost, lam = float(r @ r), 0.0
        for _ in range(LS_MAX_ITERATIONS):
            grad = jac.T @ r
            if np.max(np.abs(r)) < CLOSURE_TOL or np.max(np.abs(grad)) < LS_GRAD_TOL:
                return z, r
            while True:  # damp until the step lowers |r|^2 (lam 0: the Gauss-Newton step)
                a = jac if lam == 0.0 else np.vstack([jac, math.sqrt(lam) * np.eye(z.size)])
                b = -r if lam == 0.0 else np.r_[-r, np.zeros(z.size)]
                step = np.linalg.lstsq(a, b, rcond=None)[0]
                r1, jac1 = self._residual(z + step, theta, links)
                c1 = float(r1 @ r1)
                if c1 < cost or np.max(np.abs(step)) < LS_STEP_TOL:
                    break
                lam = max(1e-12, 10.0 * lam)
                if lam > 1e6:
                    return z, r  # no step lowers |r|^2 any more: a stationary point to round-off
            z, r, jac, cost, lam = z + step, r1, jac1, c1, 0.1 * lam if lam > 1e-12 else 0.0
            if np.max(np.abs(step)) < LS_STEP_TOL:
                return z, r
        raise SolveError(f"least-squares loop closure did not converge at theta = {math.degrees(theta):.4f} deg "
                         f"(residual {np.max(np.abs(r)):.3e} m, gradient {np.max(np.abs(jac.T @ r)):.3e})")

    def _error_matrix(self, z: np.ndarray, links: Mapping[str, Mapping], lugs: list[tuple[str, str]]) -> np.ndarray:
        """dr/de at pose z: lug j's (dx, dy) in its link's frame at columns 2 j, 2 j + 1."""
        c = self._rows(links)
        col = {lug: j for j, lug in enumerate(lugs)}
        nodes = [n for n, ls in self._pins(links) for _ in ls[1:] for _ in (0, 1)] + [self.topo["driver"]["node"]]
        names = list(links)
        de = np.zeros((2 * c.n_pairs + 2 + len(c.psi), 2 * len(lugs)))
        for e in range(c.link.size):  # entry e is a point of a link: d(sign R(psi) (p + err))/d(err) = sign R(psi)
            j = col.get((names[c.link[e]], nodes[e]))
            if j is not None:
                de[c.row[e] : c.row[e] + 2, 2 * j : 2 * j + 2] += c.sign[e] * _rot(z[3 * c.link[e] + 2])
        return de

    def error_rates(self, cfg: UnitConfig, links: Mapping[str, Mapping] | None = None) -> tuple[list[tuple[str, str]], np.ndarray]:
        """(lugs, dz/de): the exact first-order change of the closed pose z (the links' (x, y, psi), in closure order) with
        each lug's pin error e = (dx, dy) in its link's frame, at the nominal closure cfg (r = 0, theta fixed):
        J_z dz = -dr/de, solved in least squares (at r = 0 the least-squares pose's derivative is exactly this; J_z has
        full column rank off the dead centre). Columns: lug j's dx at 2 j, its dy at 2 j + 1."""
        links = self.closure_links if links is None else links
        z = self._pose_vector(cfg, links)
        _, jac = self._residual(z, cfg.theta, links)
        lugs = self.lugs(links)
        return lugs, np.linalg.lstsq(jac, -self._error_matrix(z, links, lugs), rcond=None)[0]

    def misfit_basis(self, points: int, rank_tol: float) -> np.ndarray:
        """Orthonormal columns (2 n_lugs, m): the pin-error combinations the over-constrained loops cannot take rigidly.

        At a closed nominal pose the first-order residual of errors e is J_z dz + (dr/de) e; a dz removes it unless
        (dr/de) e has a part in the left null space N of J_z (the redundant closure rows). The basis spans the rows of
        N^T dr/de stacked over `points` stroke positions s in [0, 1) (the dead centre, where J_z loses a rank of its
        own, left out); ranks by singular values above rank_tol times the largest. Errors orthogonal to it close to
        first order all along the stroke."""
        nom = self.nominal
        links = nom.closure_links
        lugs = nom.lugs()
        rows = []
        for s in np.linspace(0.0, 1.0, int(points), endpoint=False):
            cfg = nom.config(float(s))
            z = nom._pose_vector(cfg, links)
            _, jac = nom._residual(z, cfg.theta, links)
            u, sv, _ = np.linalg.svd(jac)
            null = u[:, int(np.sum(sv > rank_tol * sv[0])):]
            rows.append(null.T @ nom._error_matrix(z, links, lugs))
        _, sv, vt = np.linalg.svd(np.vstack(rows))
        return vt[: int(np.sum(sv > rank_tol * sv[0]))].T

    def _telescoping_ends(self, k: str) -> tuple[str, str]:
        """A telescoping link's origin (its first node) and the node it points at (`toward`, default its last node)."""
        link = self.topo["links"][k]
        return link["nodes"][0], link.get("toward", link["nodes"][-1])

    def _pose_rates(self, z: np.ndarray, jac: np.ndarray, links: dict[str, dict]) -> tuple[np.ndarray, np.ndarray]:
        """(z', z''): the least-squares solves J_z z' = -dr/dtheta and J_z z'' = -d2r/dz2[z', z''] at a closed pose z
        whose Jacobian is jac (tangent)."""
        r_theta = np.zeros(jac.shape[0])
        rate = self._rows(links).rate
        r_theta[-len(rate):] = [-x for x in rate]  # the TSDTM's (0.5, -0.5)
        dz = np.linalg.lstsq(jac, -r_theta, rcond=None)[0]
        ddz = np.linalg.lstsq(jac, -self._curvature_rhs(z, dz, links), rcond=None)[0]
        return dz, ddz

    def tangent(self, cfg: UnitConfig, links: dict[str, dict] | None = None) -> UnitRates:
        """Exact first and second derivatives of every link pose and node along the motion, d/dtheta.

        Differentiating r(z(theta), theta) = 0: J_z z' = -dr/dtheta and J_z z'' = -d2r/dz2[z', z'] (r is linear
        in theta). J_z has full column rank on the mechanism's path (mobility 1 with theta fixed), so the
        least-squares solve of the redundant (consistent) rows is exact. Singular at the dead centre only in
        the chord hinges' fold angle, not in the poses. For a unit with pin errors (a least-squares pose, r != 0) these are
        the Gauss-Newton rates: they leave out the residual's curvature term sum r_i d2r_i/dz2, a relative error of order
        |r| / (link length), ~1e-6 for a clearance fit."""
        links = self.closure_links if links is None else links
        names, idx, _ = self._closure(links)
        z = self._pose_vector(cfg, links)
        _, jac = self._residual(z, cfg.theta, links)
        dz, ddz = self._pose_rates(z, jac, links)
        local = self.local_nodes
        d_nodes, dd_nodes = {}, {}
        for k in names:
            i = 3 * idx[k]
            psi, w, a = z[i + 2], dz[i + 2], ddz[i + 2]
            for n in links[k]["nodes"]:
                if n in d_nodes:
                    continue
                rp = _rot(psi + math.pi / 2) @ local[k][n]  # d(R p)/dpsi
                d_nodes[n] = dz[i : i + 2] + rp * w
                dd_nodes[n] = ddz[i : i + 2] + rp * a - (_rot(psi) @ local[k][n]) * w * w
        out = UnitRates(
            poses={k: dz[3 * idx[k] : 3 * idx[k] + 3].copy() for k in names},
            poses2={k: ddz[3 * idx[k] : 3 * idx[k] + 3].copy() for k in names},
            nodes=d_nodes,
            nodes2=dd_nodes,
        )
        if links is self.closure_links:
            for k, link in self.telescoping_links.items():
                a, b = self._telescoping_ends(k)
                d = cfg.nodes[b] - cfg.nodes[a]
                dd, ddd = d_nodes[b] - d_nodes[a], dd_nodes[b] - dd_nodes[a]
                q = float(d @ d)
                w = float(d[0] * dd[1] - d[1] * dd[0]) / q  # d(atan2 d)/dtheta
                acc = float(d[0] * ddd[1] - d[1] * ddd[0]) / q - 2.0 * float(d @ dd) * w / q
                out.poses[k] = np.r_[d_nodes[a], w]
                out.poses2[k] = np.r_[dd_nodes[a], acc]
                psi = cfg.poses[k][2]
                for n in link["nodes"]:
                    if n not in d_nodes:
                        rp = _rot(psi + math.pi / 2) @ local[k][n]
                        d_nodes[n] = d_nodes[a] + rp * w
                        dd_nodes[n] = dd_nodes[a] + rp * acc - (_rot(psi) @ local[k][n]) * w * w
        return out

    def rates_along(self, thetas: np.ndarray, nodes: list[str], links: list[str]) -> PathRates:
        """The closed loop's rates along a motion: d/dtheta and d2/dtheta2 of `nodes` and of `links`' angles at each
        theta, in order, each closure solve continued from the previous theta's first-order prediction (as
        solve(theta, start=previous) then tangent). The same equations, solved by Householder QR instead of the SVD
        least squares (J_z has full column rank on the path, and is consistent, so both give its one solution to within
        cond(J_z) x round-off; a Jacobian that QR finds rank-deficient, near the dead centre, falls back to the SVD
        solve); the tangent's two solves share one factorisation, taken of the last Newton iterate's Jacobian, and the
        node rates are evaluated for all thetas at once. A unit with pin errors or telescoping links, or a node or link
        off the closure, goes through solve and tangent themselves."""
        thetas = np.asarray(thetas, dtype=float)
        cl = self.closure_links
        fast = (not self.spec.pin_errors and not self.telescoping_links and all(k in cl for k in links)
                and all(any(n in v["nodes"] for v in cl.values()) for n in nodes))
        if not fast or thetas.size == 0:
            out = PathRates(np.zeros((thetas.size, len(nodes), 2)), np.zeros((thetas.size, len(nodes), 2)),
                            np.zeros((thetas.size, len(links))), np.zeros((thetas.size, len(links))))
            prev = None
            for j, th in enumerate(thetas):
                cfg = self.solve(float(th), start=prev)
                r = self.tangent(cfg)
                prev = (cfg, r)
                out.nodes[j], out.nodes2[j] = [r.nodes[n] for n in nodes], [r.nodes2[n] for n in nodes]
                out.angles[j], out.angles2[j] = [r.poses[k][2] for k in links], [r.poses2[k][2] for k in links]
            return out
        names, idx, _ = self._closure(cl)
        Z, DZ, DDZ = (np.zeros((thetas.size, 3 * len(names))) for _ in range(3))
        cfg = self.solve(float(thetas[0]))  # the first from the lattice guess, as solve without a start
        z = self._pose_vector(cfg, cl)
        _, jac = self._residual(z, cfg.theta, cl)
        r_theta = np.zeros(jac.shape[0])
        rate = self._rows(cl).rate
        r_theta[-len(rate):] = [-x for x in rate]
        for j, th in enumerate(thetas):
            if j:  # solve's first-order prediction from the previous theta's pose and tangent
                z, _, jac = self._newton(Z[j - 1] + DZ[j - 1] * (th - thetas[j - 1]), th, cl, qr=True)
            Z[j] = z
            qr = _qr(jac)  # the tangent's two solves share one factorisation of the converged pose's Jacobian
            DZ[j] = _qr_solve(qr, jac, -r_theta)
            DDZ[j] = _qr_solve(qr, jac, -self._curvature_rhs(z, DZ[j], cl))
        first = {}  # node -> the first link through it in closure order (tangent's)
        for k in names:
            for n in cl[k]["nodes"]:
                first.setdefault(n, k)
        i = np.array([3 * idx[first[n]] for n in nodes], dtype=int)
        P = np.array([self.local_nodes[first[n]][n] for n in nodes], dtype=float)[:, :, None]
        psi, w, a = Z[:, i + 2], DZ[:, i + 2][..., None], DDZ[:, i + 2][..., None]
        rp = np.matmul(_rots(psi + math.pi / 2), P)[..., 0]  # d(R p)/dpsi, as tangent's _rot(psi + pi / 2) @ p
        xy = np.stack([i, i + 1], axis=-1)
        d = DZ[:, xy] + rp * w
        dd = DDZ[:, xy] + rp * a - (np.matmul(_rots(psi), P)[..., 0] * w) * w
        ang = np.array([3 * idx[k] + 2 for k in links], dtype=int)
        return PathRates(d, dd, DZ[:, ang], DDZ[:, ang])

    # ---- deployment range -------------------------------------------------
    def fold_angle(self, cfg: UnitConfig) -> float:
        """Interior angle at the fold node between the two fold-angle links, or one link and fold_angle.reference (rad, 0..pi)."""
        fa = self.topo["fold_angle"]
        n = fa["node"]
        vecs = []
        for k in fa["links"]:
            others = [m for m in self.topo["links"][k]["nodes"] if m != n]
            far = others[-1] if self.topo["links"][k]["nodes"][0] == n else others[0]
            vecs.append(cfg.nodes[far] - cfg.nodes[n])
        if "reference" in fa:  # one link against a fixed direction of the unit plane
            vecs.append(np.asarray(fa["reference"], dtype=float))
        c = np.dot(vecs[0], vecs[1]) / (np.linalg.norm(vecs[0]) * np.linalg.norm(vecs[1]))
        return math.acos(max(-1.0, min(1.0, c)))

    @cached_property
    def stowed_theta(self) -> float:
        """Scissor angle at which the fold angle reaches the stowed value on the folded branch.

        Always measured on the full topology so that every variant shares one scissor stroke.
        """
        full = self.full_closure_links
        target = math.pi - self.spec.stowed_angle

        def f(th: float) -> float:
            return self.fold_angle(self.solve(th, full)) - target

        hi = self.deployed_theta
        if self.spec.pin_errors:  # um errors move the nominal root by ~1e-5 rad: bracket it there, clear of the closed scissor
            if not any(e[2] or e[3] for e in self.spec.pin_errors):  # (theta -> 0, where J is near singular and the
                return self.nominal.stowed_theta  # least-squares pose ill-posed); zero errors: the nominal geometry
            lo, top = self._stowed_bracket()
            if f(lo) > 0 > f(top):
                return brentq(f, lo, top, xtol=1e-13)
        lo = 1e-4
        if f(lo) < 0:
            raise InputError("stowed-angle", "too small: the chords cannot fold that far")
        return brentq(f, lo, hi - 1e-9, xtol=1e-13)

    def _stowed_bracket(self) -> tuple[float, float]:
        """The bracket about the nominal stowed scissor angle where a unit with pin errors finds its own."""
        th = self.nominal.stowed_theta
        return max(1e-4, th - STOWED_BRACKET), min(self.deployed_theta - 1e-9, th + STOWED_BRACKET)

    def first_order_stowed_theta(self) -> float:
        """stowed_theta's root on the closure to first order in the pin errors (first_order), in the same bracket."""
        full, target = self.full_closure_links, math.pi - self.spec.stowed_angle
        return float(brentq(lambda th: self.fold_angle(self.first_order(th, full)) - target, *self._stowed_bracket(), xtol=1e-13))

    def theta_at(self, s: float) -> float:
        """Scissor angle at deployment fraction s (0 = stowed, 1 = deployed), linear in theta."""
        if not 0.0 <= s <= 1.0:
            raise InputError("deployment", "fraction must lie in [0, 1]")
        return self.stowed_theta + s * (self.deployed_theta - self.stowed_theta)

    def config(self, s: float) -> UnitConfig:
        return self.solve(self.theta_at(s))
