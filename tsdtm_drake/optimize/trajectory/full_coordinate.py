"""Full-coordinate DirectCollocation for one unit: the independent check of the reduced model's minimum time.

The unit's tree plant (single spanning tree, post 0 welded, its 10 closing pins cut and nothing in their place:
no bushings, no constraints) with its hinge springs and dampers is driven by the generalized force

    tau = -N T grad l(q) + J_phi(q)^T lambda

where T is the per-cable tension (the cable path E-O-F of the unit, as the rope pulls it, by virtual work), the
collocation's input (first-order hold), and lambda the closure forces. phi is the in-plane separation of each cut
pin's two sides: the tree is planar (every revolute axis along the unit normal, every slide in the plane), so the
out-of-plane rows vanish identically and the 10 pins give 20 rows, of rank 16 (17 tree coordinates, mobility 1). The
16 independent rows are picked once by a rank-revealing QR (column-pivoted on J_phi^T) at a generic pose, half-way
along the path; their conditioning is reported at the path's ends.

The closure forces are computed inside the system (EliminatedDynamics: lambda such that the Baumgarte-stabilised
acceleration-level closures phi'' + 2 a phi' + a^2 phi = 0 hold on the kept rows), with phi = 0 at the start
("eliminated", the default; see docs/trajopt.md): as inputs of the collocation they would be interpolated between the
knots, off the midpoint state's closure force, and drive the tree there. "projected" adds phi = 0 and J_phi v = 0 at
every knot, met through slack inputs in the constraint-force directions (q' = v + M^-1 J^T gamma, v' += M^-1 J^T mu):
on the loop at the knots, but further off it between them. `FullCoordinateResult` measures the drift off the loop at
the knots and at the interval midpoints.

Limits are the reduced problem's, by the same `Limits` object: T_min <= T <= T_max at the knots (first-order hold:
between them too), the tension starting at the stowed spring balance and its rate bound (if set), the reel speed
-grad l . v, the optional post-speed cap, the chord hinges' closing speed at lock-up, and motion in the deploying
direction. The motor-torque limit is not imposed (it needs the reel acceleration, i.e. v'); analyses/trajopt_full_coordinate.py
reports whether it binds in the reduced optimum. The path limits are applied at the knots and at each interval's
collocation point (the Hermite midpoint state, as the reduced DC does), and checked densely afterwards: at the knots
alone the solver ran the reel 2.3x over its limit between them, where the drift off the loop absorbed it.

Only for one unit: the ring's tree has 12x the coordinates and closure rows, and every collocation constraint
is a Python AutoDiff evaluation of the plant with 2(nx + nu) + 1 derivatives, so the cost grows roughly with the
square of the size (about 17-30 s for one unit at 21 knots here, hours for the ring); the mobility-1 reduction
is exactly what makes the ring tractable, and one unit is where it is checked.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces_
from pydrake.planning import DirectCollocation
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem
from pydrake.trajectories import PiecewisePolynomial

from tsdtm_drake.config import load_deployment
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, solve_fold
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.hinges import add_hinge_springs
from tsdtm_drake.multibody.plant import RingPlant, load_plant
from tsdtm_drake.multibody.sdf import generate_sdf
from tsdtm_drake.optimize.snopt import solve
from tsdtm_drake.optimize.trajectory.collocation import Limits, Profile
from tsdtm_drake.optimize.trajectory.config import trajopt_config
from tsdtm_drake.optimize.trajectory.reduced import ReducedModel

RANK_TOL = 1e-9  # |R_ii| / |R_00| below this: a dependent closure row
LEVELS = ("eliminated", "projected")  # how the program closes the loops (full_program)


def cut_tree_plant(mech: Mechanism, params: dict | None = None) -> RingPlant:
    """Continuous-time plant of the unit's single spanning tree with the closing pins cut (no bushings, no
    constraints) and the hinge springs and dampers of the deployment."""
    if mech.n_units != 1:
        raise InputError("units", f"the full-coordinate check is for one unit, got {mech.n_units}")
    params = load_deployment() if params is None else params
    sp = DeploymentConfig.from_dict(params).springs
    hs = path_hinges(mech)
    # the ball-constraint flavour's SDF is the tree plus <drake:ball_constraint> closures: drop those
    sdf = re.sub(r"<drake:ball_constraint>.*?</drake:ball_constraint>", "", generate_sdf(mech, "constraint", None, "single"), flags=re.S)

    def pre_finalize(plant, inst):
        add_hinge_springs(plant, inst, mech, hs, sp.stiffness, sp.free_angle, sp.damping)

    return load_plant(mech, "constraint", time_step=0.0, sdf_text=sdf, tree="single", pre_finalize=pre_finalize)


class TreeKinematics:
    """Closure rows, cable path, hinge folds and post velocities of the cut tree, on a plant of either scalar type
    (the double plant or its AutoDiffXd copy): one code path, exact derivatives by AutoDiff where needed."""

    def __init__(self, rp: RingPlant, plant=None):
        self.rp = rp
        self.plant = rp.plant if plant is None else plant
        self.ctx = self.plant.CreateDefaultContext()
        mech = rp.mech
        fr = {name: self.plant.get_body(rp.body(name).index()).body_frame() for name in mech.bodies}
        self.closure_pts = [(fr[c.body_a], mech.local_point(c.pin, c.body_a), fr[c.body_b], mech.local_point(c.pin, c.body_b))
                            for c in rp.tree.closures]
        n = mech.unit_normal(0)
        self.plane = scipy.linalg.null_space(n.reshape(1, 3)).T  # 2x3, in-plane directions
        self.cable_pts = [(fr[b], p) for b, p in (mech.node_point(0, node) for node in mech.unit.topo["cable"]["path"])]
        self.hinges = path_hinges(mech)
        self.hinge_frames = [(fr[h.body_a], fr[h.body_b]) for h in self.hinges]
        self.posts = [fr[k] for k, b in mech.bodies.items() if b.kind == "post" and k != mech.base_body]
        self.world = self.plant.world_frame()

    def autodiff(self) -> TreeKinematics:
        return TreeKinematics(self.rp, self._plant_ad)

    @cached_property
    def _plant_ad(self):
        return self.rp.plant.ToAutoDiffXd()

    def set_q(self, q) -> None:
        self.plant.SetPositions(self.ctx, q)

    def _point(self, frame, p):
        pw = self.plant.CalcPointsPositions(self.ctx, frame, np.asarray(p, float).reshape(3, 1), self.world)[:, 0]
        J = self.plant.CalcJacobianTranslationalVelocity(self.ctx, JacobianWrtVariable.kV, frame, np.asarray(p, float), self.world, self.world)
        return pw, J

    def closure(self):
        """All in-plane closure rows phi (20,) and their Jacobian (20 x nv) at the set q."""
        phi, J = [], []
        for fa, pa, fb, pb in self.closure_pts:
            (xa, Ja), (xb, Jb) = self._point(fa, pa), self._point(fb, pb)
            phi.append(self.plane @ (xb - xa))
            J.append(self.plane @ (Jb - Ja))
        return np.concatenate(phi), np.vstack(J)

    def cable(self):
        """Per-unit cable path length l and its gradient dl/dq (= dl/dv: q' = v on this tree)."""
        pts = [self._point(f, p) for f, p in self.cable_pts]
        length, grad = 0.0, 0.0
        for (xa, Ja), (xb, Jb) in zip(pts[:-1], pts[1:], strict=True):
            d = xb - xa
            L = np.sqrt(d @ d)
            length, grad = length + L, grad + (d / L) @ (Jb - Ja)
        return length, grad

    def fold_rates(self) -> np.ndarray:
        """d(fold)/dv of each chord hinge (rows): sign * axis . (w_A - w_B)."""
        rows = []
        for h, (fa, fb) in zip(self.hinges, self.hinge_frames, strict=True):
            Ja = self.plant.CalcJacobianAngularVelocity(self.ctx, JacobianWrtVariable.kV, fa, self.world, self.world)
            Jb = self.plant.CalcJacobianAngularVelocity(self.ctx, JacobianWrtVariable.kV, fb, self.world, self.world)
            rows.append(h.sign * (h.axis @ (Ja - Jb)))
        return np.vstack(rows)

    def folds(self) -> np.ndarray:
        """Fold angle of each chord hinge (double plant), as hinges.fold_angles_from_geometry measures it."""
        out = []
        for h, (fa, fb) in zip(self.hinges, self.hinge_frames, strict=True):
            Ra = self.plant.CalcRelativeTransform(self.ctx, self.world, fa).rotation().matrix()
            Rb = self.plant.CalcRelativeTransform(self.ctx, self.world, fb).rotation().matrix()
            da, mb = Ra @ h.far_a, -(Rb @ h.far_b)
            out.append(h.sign * math.atan2(float(h.axis @ np.cross(mb, da)), float(mb @ da)))
        return np.array(out)

    def post_velocities(self, v) -> list:
        return [self.plant.CalcJacobianTranslationalVelocity(self.ctx, JacobianWrtVariable.kV, f, np.zeros(3), self.world, self.world) @ v
                for f in self.posts]

    def biases(self, v) -> tuple[np.ndarray, np.ndarray]:
        """J-dot v of the closure rows (20,) and of the chord hinges' fold rates at the set q and velocity v: the
        velocity-product terms of their second time derivatives (the plant's bias accelerations; the plane and the
        hinge axes are fixed in the world, the tree being planar)."""
        self.plant.SetVelocities(self.ctx, v)

        def bias(frame, p):
            return self.plant.CalcBiasSpatialAcceleration(self.ctx, JacobianWrtVariable.kV, frame, np.asarray(p, float), self.world, self.world)

        phi = [self.plane @ (bias(fb, pb).translational() - bias(fa, pa).translational()) for fa, pa, fb, pb in self.closure_pts]
        zero = np.zeros(3)
        fold = [h.sign * (h.axis @ (bias(fa, zero).rotational() - bias(fb, zero).rotational()))
                for h, (fa, fb) in zip(self.hinges, self.hinge_frames, strict=True)]
        self.plant.SetVelocities(self.ctx, np.zeros(self.plant.num_velocities()))
        return np.concatenate(phi), np.array(fold)


def independent_rows(kin: TreeKinematics, q: np.ndarray) -> tuple[np.ndarray, int]:
    """Indices of independent closure rows at q (column-pivoted QR of J_phi^T) and the full row count."""
    kin.set_q(q)
    _, J = kin.closure()
    _, R, piv = scipy.linalg.qr(J.T, pivoting=True, mode="economic")
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > RANK_TOL * d[0]))
    return np.sort(piv[:rank]), J.shape[0]


def _cached_jacobian(cache: dict, size: int, value_and_jacobian, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """value_and_jacobian(z0) (a value and its exact Jacobian), cached by value (at most `size` entries)."""
    key = z0.tobytes()
    hit = cache.get(key)
    if hit is None:
        hit = value_and_jacobian(z0)
        if len(cache) >= size:
            cache.clear()
        cache[key] = hit
    return hit


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for float or AutoDiffXd arrays (AutoDiff: d x = A^-1 (d b - d A x), exact)."""
    if A.dtype != object and b.dtype != object:
        return np.linalg.solve(A, b)
    A, b = np.asarray(A, dtype=object), np.asarray(b, dtype=object)
    Av, bv = ExtractValue(A), ExtractValue(b).reshape(b.shape)
    x = np.linalg.solve(Av.astype(float), bv.astype(float))
    nd = max(len(e.derivatives()) for e in np.concatenate([A.ravel(), b.ravel()]) if isinstance(e, AutoDiffXd))

    def grad(e):
        return e.derivatives() if isinstance(e, AutoDiffXd) and len(e.derivatives()) else np.zeros(nd)

    dA = np.array([grad(e) for e in A.ravel()]).reshape(A.shape + (nd,))
    db = np.array([grad(e) for e in b.ravel()]).reshape(b.shape + (nd,))
    n = A.shape[0]
    x2 = x.reshape(n, -1)
    rhs = db.reshape(n, x2.shape[1], nd) - np.einsum("ijd,jm->imd", dA, x2)
    dx = np.linalg.solve(Av.astype(float), rhs.reshape(n, -1)).reshape(x.shape + (nd,))
    return np.array([AutoDiffXd(v, g) for v, g in zip(x.ravel(), dx.reshape(-1, nd), strict=True)]).reshape(x.shape)


def _eliminated(kin: TreeKinematics, rows: np.ndarray, alpha: float, x: np.ndarray, tension, correction=None) -> tuple[np.ndarray, np.ndarray]:
    """x' of the closed unit (see eliminated_derivatives) and G = M^-1 J_phi^T of the kept rows. `correction` = (gamma,
    mu), the projected form's slacks: q' = v + G gamma, v' += G mu (constraint-force directions, no work on the path)."""
    plant, ctx = kin.plant, kin.ctx
    nv = plant.num_velocities()
    q, v = x[:nv], x[nv:]
    kin.set_q(q)
    phi, Jc = kin.closure()
    phi, Jc = phi[rows], Jc[rows]
    grad = kin.cable()[1]
    b_phi = kin.biases(v)[0][rows]
    plant.SetVelocities(ctx, v)
    forces = MultibodyForces_[AutoDiffXd if x.dtype == object else float](plant)
    plant.CalcForceElementsContribution(ctx, forces)
    c = plant.CalcInverseDynamics(ctx, np.zeros(nv) if x.dtype != object else np.array([AutoDiffXd(0.0)] * nv), forces)
    M = plant.CalcMassMatrix(ctx)
    plant.SetVelocities(ctx, np.zeros(nv) if x.dtype != object else np.array([AutoDiffXd(0.0)] * nv))
    vd0 = _solve(M, -c - tension * grad)
    G = _solve(M, Jc.T)
    lam = _solve(Jc @ G, -(Jc @ vd0 + b_phi + 2.0 * alpha * (Jc @ v) + alpha**2 * phi))
    qd, vd = v, vd0 + G @ lam
    if correction is not None:
        gamma, mu = correction
        qd, vd = qd + G @ gamma, vd + G @ mu
    return np.concatenate([qd, vd]), G


def eliminated_derivatives(kin: TreeKinematics, rows: np.ndarray, alpha: float, x: np.ndarray, tension, correction=None) -> np.ndarray:
    """x' of the closed unit under cable tension T, the closure forces eliminated: M v' = -c(q, v) - T grad l + J^T lambda
    with lambda such that phi'' + 2 a phi' + a^2 phi = 0 (Baumgarte) on the kept rows; either scalar type."""
    return _eliminated(kin, rows, alpha, x, tension, correction)[0]


@TemplateSystem.define("EliminatedDynamics_", T_list=[float, AutoDiffXd])
def EliminatedDynamics_(T):
    class Impl(LeafSystem_[T]):
        """The closed unit as an ODE in the tree's state with the per-cable tension as input: the closure forces are
        eliminated (Baumgarte-stabilised acceleration-level closures), so they cannot be interpolated, nor do work.
        `projected`: the input also carries the slacks (gamma, mu) of the kept rows, q' = v + G gamma, v' += G mu
        (G = M^-1 J_phi^T), which let the program hold phi = 0 and J_phi v = 0 at every knot (the projected form).
        AutoDiffXd callers get the value and the exact Jacobian d f / d(x, u) (AutoDiff plant seeded with (x, T); the
        slacks enter linearly, their columns are [G; 0] and [0; G]), cached by value, chained onto their derivatives."""

        def _construct(self, problem, alpha: float, projected: bool = False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.problem, self.alpha, self.projected = problem, alpha, projected
            self.nx, self.nr = 2 * problem.nq, len(problem.rows)
            self.DeclareVectorInputPort("u", 1 + (2 * self.nr if projected else 0))
            self.DeclareContinuousState(self.nx)
            self.DeclareVectorOutputPort("state", self.nx, lambda c, o: o.SetFromVector(c.get_continuous_state_vector().CopyToVector()))
            self._cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.problem, other.alpha, other.projected, converter=converter)
            self._cache = other._cache  # the same function of (x, u): the program's copies share one cache

        def _split(self, u):
            return None if not self.projected else (u[1 : 1 + self.nr], u[1 + self.nr :])

        def _evaluate(self, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            nx, nr, pb = self.nx, self.nr, self.problem
            za = InitializeAutoDiff(z0[: nx + 1])[:, 0]
            f, G = _eliminated(pb.kin_ad, pb.rows, self.alpha, za[:nx], za[nx], self._split(z0[nx:]))
            jac = ExtractGradient(f)
            if self.projected:
                Gv, zero = ExtractValue(G), np.zeros((nx // 2, nr))
                jac = np.hstack([jac, np.vstack([Gv, zero]), np.vstack([zero, Gv])])
            return ExtractValue(f)[:, 0], jac

        def _value_and_jacobian(self, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return _cached_jacobian(self._cache, 4096, self._evaluate, z0)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self.get_input_port(0).Eval(context)
            if T is float:
                f = eliminated_derivatives(self.problem.kin, self.problem.rows, self.alpha, x, u[0], self._split(u))
            else:
                z = np.r_[x, u]
                f = _lift_rows(*self._value_and_jacobian(ExtractValue(z)[:, 0]), z)
            derivatives.get_mutable_vector().SetFromVector(f)

    return Impl


EliminatedDynamics = EliminatedDynamics_[None]


@dataclass
class FullCoordinateProblem:
    """The unit's cut tree, its kinematics and the kept (independent) closure rows."""

    rp: RingPlant
    kin: TreeKinematics
    rows: np.ndarray
    n_rows: int

    @property
    def nq(self) -> int:
        return self.rp.plant.num_positions()

    @cached_property
    def kin_ad(self) -> TreeKinematics:
        return self.kin.autodiff()


def build_problem(mech: Mechanism, rows_at: np.ndarray | None = None, params: dict | None = None) -> FullCoordinateProblem:
    """Plant and kinematics; closure rows chosen at `rows_at` (default: half-way along the path)."""
    rp = cut_tree_plant(mech, params)
    kin = TreeKinematics(rp)
    if rows_at is None:
        cfg = mech.unit.solve(0.5 * (mech.unit.stowed_theta + mech.unit.deployed_theta))
        rows_at = rp.q_from_geometry(cfg)
    rows, n_rows = independent_rows(kin, rows_at)
    return FullCoordinateProblem(rp, kin, rows, n_rows)


@dataclass
class FullCoordinateResult:
    duration: float
    solver: str
    status: str
    success: bool
    solve_time: float
    knots: int
    rows: int  # independent closure rows kept
    rows_total: int
    row_conditioning: dict[str, float]  # smallest singular value of the kept rows' Jacobian along the path
    closure_residual_knots: float  # m, the plant's pin-end separation, largest over the knots
    closure_residual_midpoints: float  # m, at the interval midpoints of the interpolated (cubic Hermite) state
    max_constraint_violation: float  # largest violation of any constraint of the program at the solution
    max_violation_between_knots: dict[str, float] = field(default_factory=dict)
    state: PiecewisePolynomial | None = None
    inputs: PiecewisePolynomial | None = None


def path_velocity(model: ReducedModel, rp: RingPlant, s: float) -> tuple[np.ndarray, np.ndarray]:
    """q(s) and the exact tangent dq/ds (closure solve, UnitLinkage.tangent), as reduced.tabulate forms J."""
    mech = model.mech
    cfg, rates = solve_fold(mech, model.fold_stowed - s, model.theta(s))
    folds, dfold = fold_and_rate(mech, cfg, rates, path_hinges(mech))
    dth = -1.0 / float(dfold[int(np.argmax(folds))])
    return rp.q_from_geometry(cfg), rp.v_from_geometry(mech.body_velocities(cfg, rates)) * dth


def path_curvature(kin: TreeKinematics, rows: np.ndarray, q: np.ndarray, J: np.ndarray) -> np.ndarray:
    """dJ/ds at q(s), exactly: the path motion v = J s' has v' = J s'' + (dJ/ds) s'^2, and differentiating the kept
    closure rows (J_phi v = 0) and the leading hinge's fold rate (s' = -fold_rate . v) once more in time gives
    J_phi dJ/ds = -bias_phi(J), fold_rate . dJ/ds = -bias_fold(J) (bias: the J-dot v terms at v = J)."""
    kin.set_q(q)
    _, Jc = kin.closure()
    lead = int(np.argmax(kin.folds()))
    rates = kin.fold_rates()
    b_phi, b_fold = kin.biases(J)
    return np.linalg.solve(np.vstack([Jc[rows], rates[[lead]]]), -np.r_[b_phi[rows], b_fold[lead]])


def _lift_rows(val: np.ndarray, grad: np.ndarray, z) -> np.ndarray:
    """AutoDiffXd values val with d val/d z = grad (chain rule onto z's derivatives)."""
    dz = ExtractGradient(z)
    return np.array([AutoDiffXd(v, g @ dz) for v, g in zip(val, grad, strict=True)])


def full_program(model: ReducedModel, lim: Limits, knots: int | None = None, initial: Profile | None = None,
                 problem: FullCoordinateProblem | None = None, closure_level: str = "eliminated",
                 baumgarte_rate: float | None = None) -> tuple[DirectCollocation, FullCoordinateProblem]:
    """The full-coordinate DirectCollocation with its constraints and initial guess (see min_time_full).

    closure_level "eliminated" (default): lambda eliminated inside the system (EliminatedDynamics, Baumgarte rate a:
    `baumgarte_rate`, default the data's), phi = 0 at the start. "projected": also phi = 0 and J_phi v = 0 at every
    knot through slack inputs."""
    if closure_level not in LEVELS:
        raise InputError("closure_level", f"one of {', '.join(LEVELS)}, got {closure_level!r}")
    mech = model.mech
    if mech.n_units != 1:
        raise InputError("units", f"the full-coordinate check is for one unit, got {mech.n_units}")
    cfg = trajopt_config()
    knots = int(cfg.full_coordinate.knots if knots is None else knots)
    if knots < 3:
        raise InputError("knots", f"need at least 3 knots, got {knots}")
    pb = build_problem(mech) if problem is None else problem
    rp, kin, rows, nv = pb.rp, pb.kin, pb.rows, pb.nq
    kin_ad = pb.kin_ad
    col = cfg.collocation
    alpha = float(cfg.full_coordinate.baumgarte_rate if baumgarte_rate is None else baumgarte_rate)
    system = EliminatedDynamics(pb, alpha, closure_level == "projected")
    dc = DirectCollocation(system, system.CreateDefaultContext(), knots, col.min_step, col.max_step, system.get_input_port(0).get_index())
    prog = dc.prog()
    u = dc.input()
    dc.AddConstraintToAllKnotPoints(u[0] >= lim.min_tension)
    dc.AddConstraintToAllKnotPoints(u[0] <= lim.max_tension)
    dc.AddEqualTimeIntervalsConstraints()

    q0 = model.q(0.0, rp)
    prog.AddBoundingBoxConstraint(np.r_[q0, np.zeros(nv)], np.r_[q0, np.zeros(nv)], dc.initial_state())
    if lim.continuous_start:  # as the reduced problem: an elastic cable cannot jump from its preload
        t_eq = model.equilibrium_tension(0.0)
        prog.AddBoundingBoxConstraint(t_eq, t_eq, dc.input(0)[0])
    rate = lim.tension_rate
    if math.isfinite(rate):
        for k in range(knots - 1):
            du, h = dc.input(k + 1)[0] - dc.input(k)[0], dc.time_step(k)[0]
            prog.AddLinearConstraint(du - rate * h <= 0)
            prog.AddLinearConstraint(-du - rate * h <= 0)

    def closure(q):
        if q.dtype == object:  # value and exact Jacobian in floats, then the chain rule
            kin.set_q(ExtractValue(q)[:, 0])
            phi, J = kin.closure()
            return _lift_rows(phi[rows], J[rows], q)
        kin.set_q(q)
        return kin.closure()[0][rows]

    def kinematic(fn):
        """A constraint of z = [q, v] written once for both scalar types (the AutoDiff plant gives its exact gradient)."""
        def g(z):
            k = kin_ad if z.dtype == object else kin
            k.set_q(z[:nv])
            return np.atleast_1d(fn(k, z[nv:]))
        return g

    zero_r = np.zeros(len(rows))
    lifted = system.ToAutoDiffXd()

    if closure_level == "eliminated":
        prog.AddConstraint(closure, zero_r, zero_r, dc.state(0)[:nv], description="closure")
    else:  # projected: on the loop at rest at the start, no correction there; on it at every later knot
        prog.AddBoundingBoxConstraint(0.0, 0.0, dc.input(0)[1:])
        for k in range(1, knots):
            prog.AddConstraint(closure, zero_r, zero_r, dc.state(k)[:nv], description="closure")
            prog.AddConstraint(kinematic(lambda k_, v: k_.closure()[1][rows] @ v), zero_r, zero_r, dc.state(k), description="closure_velocity")
    # the path limits at the knots and at each interval's collocation point (the Hermite midpoint state): at the knots
    # alone the solver hid 0.45 m/s of reel speed (2.3x the limit) between them at 21 knots
    nh = len(kin.hinges)
    path_limits = [("reel_speed", lambda k_, v: -(k_.cable()[1] @ v), [-np.inf], [lim.reel_speed]),
                   ("direction", lambda k_, v: -(k_.fold_rates() @ v), np.zeros(nh), np.full(nh, np.inf))]
    if lim.max_post_speed is not None:
        path_limits.append(("post_speed", lambda k_, v: np.array([pv @ pv for pv in k_.post_velocities(v)]), [-np.inf] * len(kin.posts),
                            [lim.max_post_speed**2] * len(kin.posts)))
    nx, nu = 2 * nv, system.get_input_port(0).size()

    def at_midpoint(fn):
        """fn(kinematics, v) at the collocation point x_c = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1) of an interval (variables
        [x_k, u_k, x_k+1, u_k+1, h]), as DirectCollocation's dynamics use it; f and its exact Jacobian from the system
        (cached by value, shared with the collocation constraints), fn's gradient wrt x_c by the AutoDiff plant."""
        def f(x, u):
            if x.dtype == object:
                z = np.r_[x, u]
                return _lift_rows(*lifted._value_and_jacobian(ExtractValue(z)[:, 0]), z)
            ctx = system.CreateDefaultContext()
            ctx.SetContinuousState(x)
            system.get_input_port(0).FixValue(ctx, u)
            return system.EvalTimeDerivatives(ctx).CopyToVector()

        def g(z):
            xk, uk, xn, un, h = z[:nx], z[nx : nx + nu], z[nx + nu : 2 * nx + nu], z[2 * nx + nu : 2 * nx + 2 * nu], z[-1]
            xc = 0.5 * (xk + xn) + h / 8.0 * (f(xk, uk) - f(xn, un))
            if z.dtype != object:
                kin.set_q(xc[:nv])
                return np.atleast_1d(fn(kin, xc[nv:]))
            xa = InitializeAutoDiff(ExtractValue(xc)[:, 0])[:, 0]
            kin_ad.set_q(xa[:nv])
            val = np.atleast_1d(fn(kin_ad, xa[nv:]))
            return _lift_rows(ExtractValue(val)[:, 0], ExtractGradient(val), xc)
        return g

    for k in range(knots):
        for name, fn, lo, hi in path_limits:
            prog.AddConstraint(kinematic(fn), lo, hi, dc.state(k), description=name)
    for name, fn, lo, hi in path_limits:
        g = at_midpoint(fn)
        for k in range(knots - 1):
            prog.AddConstraint(g, lo, hi, np.concatenate([dc.state(k), dc.input(k), dc.state(k + 1), dc.input(k + 1), dc.time_step(k)]),
                               description=f"{name}_mid")

    # lock-up: the leading hinge at the latch's engagement fold (the reduced model's s_end), every hinge closing
    # no faster than the lock-up speed
    q_end, _ = path_velocity(model, rp, model.s_end)
    kin.set_q(q_end)
    lead = int(np.argmax(kin.folds()))
    fold_end = model.fold_stowed - model.s_end

    def lead_fold(q):
        if q.dtype == object:
            kin.set_q(ExtractValue(q)[:, 0])
            return _lift_rows(kin.folds()[[lead]], kin.fold_rates()[[lead]], q)  # fold rows are d fold/dq (q' = v)
        kin.set_q(q)
        return kin.folds()[[lead]]

    prog.AddConstraint(lead_fold, [fold_end], [fold_end], dc.final_state()[:nv], description="lockup_fold")
    prog.AddConstraint(kinematic(lambda k_, v: -(k_.fold_rates() @ v)), np.zeros(len(kin.hinges)), np.full(len(kin.hinges), lim.lockup_speed),
                       dc.final_state(), description="lockup_speed")
    prog.AddLinearCost(np.ones(knots - 1), 0.0, np.concatenate([dc.time_step(k) for k in range(knots - 1)]))

    # initial guess: the reduced solution's path lifted to the tree (the projected form's slacks zero)
    if initial is not None:
        T0 = initial.duration
        s_of = lambda t: initial.state.value(t)[:, 0]  # noqa: E731
        t_of = lambda t: initial.tension.value(t)[0, 0]  # noqa: E731
    else:
        T0 = 2.0 * model.s_end / (0.5 * lim.reel_speed / float(np.max(np.abs(model.table.dell))))
        s_of = lambda t: np.array([model.s_end * (3 * (t / T0) ** 2 - 2 * (t / T0) ** 3), model.s_end * 6 * (t / T0 - (t / T0) ** 2) / T0])  # noqa: E731
        t_of = lambda t: model.equilibrium_tension(s_of(t)[0])  # noqa: E731
    ts = np.linspace(0.0, T0, knots)
    xs, us = [], []
    slacks = np.zeros(2 * len(rows) if closure_level == "projected" else 0)
    for t in ts:
        s, sd = (float(x) for x in s_of(t))
        q, J = path_velocity(model, rp, min(max(s, 0.0), model.s_end))
        xs.append(np.r_[q, J * sd])
        us.append(np.r_[float(t_of(t)), slacks])
    dc.SetInitialTrajectory(PiecewisePolynomial.FirstOrderHold(ts, np.array(us).T), PiecewisePolynomial.FirstOrderHold(ts, np.array(xs).T))
    return dc, pb


def max_violation(prog, x: np.ndarray) -> tuple[float, str]:
    """Largest violation of any constraint of prog at x, and that constraint's description."""
    worst, name = 0.0, ""
    for b in prog.GetAllConstraints():
        val = np.atleast_1d(prog.EvalBinding(b, x))
        lo, hi = b.evaluator().lower_bound(), b.evaluator().upper_bound()
        v = float(np.max(np.maximum(lo - val, val - hi), initial=0.0))
        if v > worst:
            worst, name = v, b.evaluator().get_description()
    return worst, name


def min_time_full(model: ReducedModel, lim: Limits, knots: int | None = None, solver: str | None = None, initial: Profile | None = None,
                  problem: FullCoordinateProblem | None = None, print_file: str | None = None,
                  options: dict | None = None, progress=None, closure_level: str = "eliminated",
                  baumgarte_rate: float | None = None) -> FullCoordinateResult:
    """Minimum-time deployment, stowed at rest to the latches' engagement at or below the lock-up speed, in the
    unit's full tree coordinates. `initial`: a reduced-model profile to start from (its path lifted to q, v);
    `print_file`: the solver's iteration log; `options`: solver options (name -> value), e.g. a looser optimality tolerance;
    `progress`: a callable (program, decision variables) the solver's evaluations are reported to."""
    dc, pb = full_program(model, lim, knots, initial, problem, closure_level, baumgarte_rate)
    prog = dc.prog()
    cfg = trajopt_config()
    knots = int(cfg.full_coordinate.knots if knots is None else knots)
    rp, kin, rows, nv = pb.rp, pb.kin, pb.rows, pb.nq
    plant, pctx = rp.plant, rp.plant.CreateDefaultContext()

    wall0 = time.perf_counter()
    solved = solve(prog, cfg.collocation.solver if solver is None else solver, options, print_file,
                   None if progress is None else (lambda x: progress(prog, x)))
    wall = time.perf_counter() - wall0
    result, solver, status = solved.result, solved.solver, solved.status
    if not solved.success:
        raise SolveError(f"full-coordinate DirectCollocation ({solver}) did not converge: {status}")
    state, inputs = dc.ReconstructStateTrajectory(result), dc.ReconstructInputTrajectory(result)
    duration = float(state.end_time() - state.start_time())
    viol = max_violation(prog, result.GetSolution())[0]
    knot_t = np.linspace(0.0, duration, knots)
    mid_t = 0.5 * (knot_t[1:] + knot_t[:-1])

    def residual(t):
        plant.SetPositions(pctx, state.value(t)[:nv, 0])
        return rp.closure_residual(pctx)

    dense = np.linspace(0.0, duration, cfg.collocation.dense_check_samples // 4)
    reel = []
    for t in dense:
        x = state.value(t)[:, 0]
        kin.set_q(x[:nv])
        reel.append(-(kin.cable()[1] @ x[nv:]))
    tens = np.array([inputs.value(t)[0, 0] for t in dense])
    conds = {}
    for name, s in (("stowed", 0.0), ("half", 0.5 * model.s_end), ("lockup", model.s_end)):
        kin.set_q(path_velocity(model, rp, s)[0])
        conds[name] = float(np.linalg.svd(kin.closure()[1][rows], compute_uv=False)[-1])
    return FullCoordinateResult(
        duration, solver, status, True, wall, knots, len(rows), pb.n_rows, conds,
        max(residual(t) for t in knot_t), max(residual(t) for t in mid_t), viol,
        {"reel_speed": float(max(reel) - lim.reel_speed), "min_tension": float(lim.min_tension - tens.min()),
         "max_tension": float(tens.max() - lim.max_tension)}, state, inputs)
