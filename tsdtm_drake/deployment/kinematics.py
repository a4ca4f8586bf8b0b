"""Kinematics of one unit through deployment (the paper's Fig. 7), from the simulation and from the geometry.

Velocities are taken relative to the pivot, the topology's driver node (O for the TSDTM: the paper's fixed point, the
origin of the unit frame), in the unit plane.
The simulation side uses the plant's body poses and spatial velocities along the logged motion; the
geometry side is the exact tangent and curvature of the closed loop (UnitLinkage.tangent) along the same motion:
v_n = dp_n/dtheta * theta_dot, with theta and theta_dot (the driver angle between its two links, e.g. the scissor angle
L1-L2, and its rate) read from
the simulation, and a_n = d2p_n/dtheta2 * theta_dot^2 + dp_n/dtheta * theta_ddot, theta_ddot and the
simulated accelerations from the plant's generalized accelerations (body accelerations from vdot).

There is no closed loop past the dead centre (theta > the deployed theta): a simulated state there has left the
mechanism's path (its closure constraints have yielded, e.g. at a plant step too coarse for a small unit) and has no
geometric counterpart. Such samples are kept with NaN geometry and counted (`off_path`), not solved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import BodyIndex

from tsdtm_drake.multibody.plant import RingPlant


def _agreement(lin_sim: np.ndarray, lin_geo: np.ndarray, ang_sim: np.ndarray, ang_geo: np.ndarray, floor: float,
               where: np.ndarray | None = None) -> float:
    """Largest relative error, linear (per node) and angular (per link), where the magnitude is not negligible, over
    the samples in `where` that have a geometric counterpart (NaN if there are none)."""
    on_path = ~np.isnan(lin_geo).any(axis=(1, 2))
    keep = on_path if where is None else on_path & np.asarray(where, bool)
    lin_sim, lin_geo, ang_sim, ang_geo = lin_sim[keep], lin_geo[keep], ang_sim[keep], ang_geo[keep]
    if not keep.any():
        return math.nan
    worst = 0.0
    for sim, geo in ((np.linalg.norm(lin_sim, axis=2), np.linalg.norm(lin_sim - lin_geo, axis=2)),
                     (np.abs(ang_sim), np.abs(ang_sim - ang_geo))):
        mask = sim > floor * sim.max()
        worst = max(worst, float(np.max(geo[mask] / sim[mask])))
    return worst


@dataclass
class UnitKinematics:
    time: np.ndarray
    theta: np.ndarray  # scissor angle, rad
    theta_dot: np.ndarray
    nodes: list[str]
    links: list[str]
    v_sim: np.ndarray  # (t, node, 2) in-plane velocity relative to the pivot (the driver node), m/s
    v_geo: np.ndarray
    a_sim: np.ndarray  # m/s^2, from the plant's accelerations (or differences of v_sim)
    a_geo: np.ndarray
    w_sim: np.ndarray  # (t, link) angular velocity about the unit normal, rad/s
    w_geo: np.ndarray
    alpha_sim: np.ndarray
    alpha_geo: np.ndarray
    pivot: str  # the node velocities are relative to (the topology's driver node)

    @property
    def off_path(self) -> np.ndarray:
        """Samples past the dead centre (theta > the deployed theta), whose geometry is NaN: no closed loop there."""
        return np.isnan(self.v_geo).any(axis=(1, 2))

    def velocity_agreement(self, floor: float = 0.05) -> float:
        """Largest relative velocity error over samples whose speed exceeds floor * the peak speed."""
        return _agreement(self.v_sim, self.v_geo, self.w_sim, self.w_geo, floor)

    def acceleration_agreement(self, floor: float = 0.05, where: np.ndarray | None = None) -> float:
        """Same as velocity_agreement for linear and angular accelerations, optionally on a subset of samples."""
        return _agreement(self.a_sim, self.a_geo, self.alpha_sim, self.alpha_geo, floor, where)

    def rows(self) -> list[dict]:
        """A row per sample: time, theta (deg), its rate, each node's speeds and acceleration (the norms of its in-plane
        vectors), each link's angular velocity and acceleration."""
        cols: dict[str, np.ndarray] = {}
        v, vg, a = (np.linalg.norm(x, axis=2) for x in (self.v_sim, self.v_geo, self.a_sim))  # each 2-vector's norm
        for j, n in enumerate(self.nodes):
            cols[f"v_{n}_m_s"], cols[f"v_{n}_geom_m_s"], cols[f"a_{n}_m_s2"] = v[:, j], vg[:, j], a[:, j]
        for j, link in enumerate(self.links):
            cols[f"w_{link}_rad_s"], cols[f"w_{link}_geom_rad_s"] = self.w_sim[:, j], self.w_geo[:, j]
            cols[f"alpha_{link}_rad_s2"] = self.alpha_sim[:, j]
        names, table = list(cols), np.column_stack(list(cols.values())).tolist() if cols else [[] for _ in self.time]
        return [{"time_s": t, "theta_deg": np.degrees(th), "theta_dot_rad_s": td, **dict(zip(names, r, strict=True))}
                for t, th, td, r in zip(self.time, self.theta, self.theta_dot, table, strict=True)]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (np.cross costs ~10x more on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


_NEXT, _PREV = [1, 2, 0], [2, 0, 1]  # c_i = a_(i+1) b_(i+2) - a_(i+2) b_(i+1)


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (n, 3) arrays, as np.cross computes them (its per-call overhead is most of its cost here)."""
    return a[:, _NEXT] * b[:, _PREV] - a[:, _PREV] * b[:, _NEXT]


def step_midpoints(plant, states: np.ndarray, step: float) -> np.ndarray:
    """The states [q_m, v_m] at the midpoints of the discrete steps that ended in `states` (rows of [q_n+1, v_n+1]).

    SAP's update is q_n+1 = q_n + h N(q_n) v_n+1: the logged velocity is the secant over the step, which is the
    motion's rate at the step's midpoint to O(h^2) and at its end only to O(h). q_n is recovered from the update by
    fixed-point passes q_n <- q_n+1 - h N(q_n) v_n+1 (exact where N = I, as for revolute and prismatic joints; otherwise
    each pass shrinks the error by ~h |dN/dq| |v|, 1e-4 or less for a deployment's rotation rates), q_m = (q_n + q_n+1)
    / 2, and v_m is the velocity whose q-rate at q_m is the secant (q_n+1 - q_n) / h."""
    ctx = plant.CreateDefaultContext()
    nq = plant.num_positions()
    out = np.empty_like(states)
    for k, x in enumerate(states):
        q, v = x[:nq], x[nq:]
        q0 = q
        for _ in range(3):
            plant.SetPositions(ctx, q0)
            q0 = q - step * plant.MapVelocityToQDot(ctx, v)  # q_n+1 - h N(q_n) v_n+1
        qm = 0.5 * (q + q0)
        plant.SetPositions(ctx, qm)
        out[k, :nq], out[k, nq:] = qm, plant.MapQDotToVelocity(ctx, (q - q0) / step)
    return out


def unit_kinematics(rp: RingPlant, time: np.ndarray, states: np.ndarray, unit: int = 0,
                    vdots: np.ndarray | None = None, step: float | None = None) -> UnitKinematics:
    """Kinematics of `unit` along logged plant states (rows of [q, v]).

    With the plant's logged generalized accelerations `vdots`, accelerations come from the plant
    (body spatial accelerations from vdot) and theta_ddot from the same; otherwise by differencing. Samples past the
    dead centre get NaN geometry (UnitKinematics.off_path). With the plant `step` the states are those a discrete plant
    logged at the end of its steps and each is read at its step's midpoint, at time - step / 2 (`step_midpoints`): there
    the logged velocity is the motion's rate to O(h^2), so the velocity agreement falls as h^2 (read at the step's end
    it is the step's O(h) lag between the secant and the tangent there). The logged vdot, (v_n+1 - v_n) / h, is the
    rate at q_n to O(h^2): at the midpoint the accelerations stay first order (half the lag of the step's end).
    Without `step` the states are read as they are (exact states of the closed loop, a continuous plant).
    """
    mech, plant = rp.mech, rp.plant
    if step is not None:
        states = step_midpoints(plant, np.asarray(states), step)
        time = np.asarray(time) - 0.5 * step
    ctx = plant.CreateDefaultContext()
    R_U, _ = mech.unit_frame(unit, mech.spec.chord)
    e1, e3 = R_U[:, 0], R_U[:, 2]
    normal = mech.unit_normal(unit)
    index = rp.body_index
    nodes = {n: (index[b], p) for n, (b, p) in ((n, mech.node_point(unit, n)) for n in mech.unit.active_nodes)}
    pivot = mech.unit.topo["driver"]["node"]  # the closure's origin (linkage.py): velocities are relative to it
    names = [n for n in nodes if n != pivot]
    links = list(mech.unit.active_links)
    link_index = [index[mech.link_body(unit, k)] for k in links]
    la, lb = (index[mech.link_body(unit, k)] for k in mech.unit.topo["driver"]["links"])
    o_index, o_p = nodes[pivot]
    deployed = mech.unit.deployed_theta  # a straight knee (single ring) is at pi, where arctan2 wraps
    # the bodies read, once per sample as arrays: every node point (the pivot first), every link, the driver links
    point_body = [o_index] + [nodes[n][0] for n in names]
    bodies = sorted(set(point_body) | set(link_index) | {la, lb})
    slot = {i: j for j, i in enumerate(bodies)}
    ps, ls, sa, sb = [slot[i] for i in point_body], [slot[i] for i in link_index], slot[la], slot[lb]
    P = np.array([o_p] + [nodes[n][1] for n in names])  # (points, 3) in their bodies
    E = np.column_stack([e1, e3])  # in-plane axes
    n_t = len(time)
    v_sim = np.zeros((n_t, len(names), 2))
    w_sim = np.zeros((n_t, len(links)))
    theta, theta_dot = np.zeros(n_t), np.zeros(n_t)
    a_sim = np.zeros_like(v_sim)
    alpha_sim = np.zeros_like(w_sim)
    theta_ddot = np.zeros(n_t)
    body = [plant.get_body(BodyIndex(i)) for i in bodies]  # the unit's bodies only (not the whole ring's lists)
    for k, x in enumerate(states):
        plant.SetPositionsAndVelocities(ctx, x)
        R = np.array([plant.EvalBodyPoseInWorld(ctx, b).rotation().matrix() for b in body])
        V = np.array([plant.EvalBodySpatialVelocityInWorld(ctx, b).get_coeffs() for b in body])  # [w, v] per body
        r = np.einsum("pij,pj->pi", R[ps], P)  # node points from their body origins, world
        w = V[ps, :3]
        vel = V[ps, 3:] + _cross_rows(w, r)
        v_sim[k] = (vel[1:] - vel[0]) @ E
        w_sim[k] = V[ls, :3] @ normal
        if vdots is not None:
            accs = plant.CalcSpatialAccelerationsFromVdot(ctx, vdots[k])
            A = np.array([accs[i].get_coeffs() for i in bodies])
            acc = A[ps, 3:] + _cross_rows(A[ps, :3], r) + _cross_rows(w, _cross_rows(w, r))
            a_sim[k] = (acc[1:] - acc[0]) @ E
            alpha_sim[k] = A[ls, :3] @ normal
            theta_ddot[k] = (A[sb, :3] - A[sa, :3]) @ normal
        da, db = R[sa][:, 0], R[sb][:, 0]
        th = np.arctan2(normal @ _cross(da, db), da @ db)  # in (-pi, pi]: taken within pi of the deployed angle
        theta[k] = th - 2 * math.pi if th - deployed > math.pi else th + 2 * math.pi if th - deployed <= -math.pi else th
        theta_dot[k] = (V[sb, :3] - V[sa, :3]) @ normal

    # geometry: the exact tangent and curvature of the closed loop at the simulated theta, where there is one
    v_geo = np.full_like(v_sim, np.nan)
    a_geo = np.full_like(v_sim, np.nan)
    w_geo = np.full_like(w_sim, np.nan)
    alpha_geo = np.full_like(w_sim, np.nan)
    if vdots is None:
        theta_ddot = np.gradient(theta_dot, time)
        a_sim = np.gradient(v_sim, time, axis=0)
        alpha_sim = np.gradient(w_sim, time, axis=0)
    on = np.nonzero(theta <= deployed)[0]
    if on.size:  # each closure solve continues from the previous sample's along the motion
        g = mech.unit.rates_along(theta[on], [pivot, *names], links)
        d1, d2 = g.nodes[:, 1:] - g.nodes[:, :1], g.nodes2[:, 1:] - g.nodes2[:, :1]
        td, tdd = theta_dot[on], theta_ddot[on]
        td2 = np.array([x**2 for x in td])  # each sample's scalar square (an array's ** 2 is x * x, the scalar's pow)
        v_geo[on] = d1 * td[:, None, None]
        a_geo[on] = d2 * td2[:, None, None] + d1 * tdd[:, None, None]
        w_geo[on] = g.angles * td[:, None]
        alpha_geo[on] = g.angles2 * td2[:, None] + g.angles * tdd[:, None]
    return UnitKinematics(time, theta, theta_dot, names, links, v_sim, v_geo, a_sim, a_geo, w_sim, w_geo, alpha_sim, alpha_geo, pivot)
