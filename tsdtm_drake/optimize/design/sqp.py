"""The ring SQP: one `solve` (SNOPT via MathematicalProgram) of a `Problem` on a `RingDesign`, returning a `Solution`.

* min-mass: minimise the mass s.t. f1..f_m >= f_min, the stowed bundle in the fairing, Euler and shell buckling of
  every group, the bounds and D/t <= (D/t)_max;
* max-aperture: maximise D s.t. the same and mass <= the budget.

Each SNOPT run enforces the member forces linearised (value and adjoint Jacobian) at its start; `solve`
re-linearises at the solution and repeats until the forces it enforced are within FORCE_TOL of those at its
solution (a fixed point on the load redistribution, quadratically convergent).

The outcome is a value: `Solution.status` is "optimal" (SNOPT's optimality test passed, every constraint met),
"feasible" (every constraint met to INFEASIBLE_TOL, optimality not proven: `status_note` says what that means) or
"infeasible" (a requirement cannot be met: the Solution is SNOPT's least-infeasible point, `binding` names the worst
requirement there and `message` says by how much). A stowed bundle that exceeds the fairing at every geometry of the
bounds is found without an SQP. Bad input (a non-positive f_min, an unknown problem) raises InputError.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from tsdtm_drake import progress
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.optimize.design.config import Snopt
from tsdtm_drake.optimize.design.model import (
    FAIRING_CONSTRAINTS,
    Responses,
    RingDesign,
    constraint_names,
    constraint_values,
    fairing_misfit,
    smallest_fitting_units,
    verification_label,
)
from tsdtm_drake.optimize.design.reliability import BRANCHES, AngleScatter, Moments, beta_of, branch_axis, branch_beta, by_axis, moments, pair_margins
from tsdtm_drake.optimize.design.sizing import eigen
from tsdtm_drake.optimize.snopt import solve_counted

ACTIVE_TOL = 1e-3  # a constraint g >= 0 (scaled to O(1)) with g below this at the optimum is reported active
FEASIBLE_TOL = 1e-5  # a point whose largest violation (relative: the constraints are scaled to O(1)) is below this is feasible
# A violation above this is infeasible. Between FEASIBLE_TOL and it the point is returned with feasible = False and its
# max_violation: SNOPT stalls (info 41) ~1e-4 short at the coalesced f1 = f2 pair, which the verification margin
# (design.json segments.verify_margin) then covers.
INFEASIBLE_TOL = 1e-2
# The member forces are linearised (value and Jacobian) at each SNOPT run's start and re-linearised at its solution until the
# linearisation the run enforced is this close (relative) to the forces at its solution: the buckling margins are then exact
# to about this.
FORCE_TOL = 1e-4
PROBLEMS = ("min-mass", "max-aperture")
APERTURE_COST_SCALE_M = 25.0  # max-aperture's cost is -D / this: O(1) at the rings studied

SNOPT_INFO = {1: "optimal", 2: "feasible point (objective may not be optimal)", 3: "optimal to reduced accuracy",
              11: "infeasible linear constraints", 12: "infeasible linear equalities", 13: "nonlinear infeasibilities minimized",
              14: "infeasibilities minimized", 31: "iteration limit", 32: "major iteration limit", 41: "current point cannot be improved",
              42: "singular basis", 43: "cannot satisfy the general constraints", 44: "ill-conditioned null-space basis"}


@dataclass(frozen=True)
class Problem:
    """What to solve: `kind` min-mass or max-aperture; f_min None = design.json's requirement; `fix_geometry` sizes the
    members only (aperture and angle kept at the start point)."""

    kind: str = "min-mass"
    f_min: float | None = None
    mass_budget: float | None = None
    fix_geometry: bool = False
    # reliability-based: P(f_i >= f_min) >= reliability for the lowest modes, as mu - beta sigma >= f_min (first order in
    # the scattered inputs `scatter`, reliability.ScatterInput, plus the deployed-angle error of std `angle_std` rad)
    reliability: float | None = None
    scatter: tuple = ()
    angle_std: float = 0.0
    # the converged / SQP-model frequency ratio of the lowest pair's two modes: each branch's row is scaled by its mode's
    # (optimize/design/rbdo.py; None = 1, the SQP model's own margins)
    pair_ratio: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in PROBLEMS:
            raise InputError("problem", f"must be {' or '.join(PROBLEMS)}, got '{self.kind}'")
        if self.f_min is not None and not (math.isfinite(self.f_min) and self.f_min > 0):
            raise InputError("f-min", f"must be a finite frequency > 0 Hz, got {self.f_min}")
        if self.kind == "max-aperture" and not (self.mass_budget is not None and math.isfinite(self.mass_budget) and self.mass_budget > 0):
            raise InputError("mass-budget", "max-aperture needs a finite mass budget > 0 kg")
        if self.reliability is not None:
            beta_of(self.reliability)
            if self.kind != "min-mass" or not self.fix_geometry:
                raise InputError("reliability", "the reliability-based design is a min-mass sizing at a fixed geometry")

    @property
    def beta(self) -> float:
        return beta_of(self.reliability)

    @property
    def branch_beta(self) -> float:
        """beta of each of the lowest pair's two failure branches (Bonferroni: 1 - reliability split between them)."""
        return branch_beta(self.reliability)

    def f_required(self, design: RingDesign) -> float:
        return design.config.requirements.f_min_hz if self.f_min is None else float(self.f_min)


@dataclass
class Solution:
    problem: str
    units: int
    v: np.ndarray
    responses: Responses
    solver: str
    solver_status: str  # SNOPT's own words for its exit (SNOPT_INFO)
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
    status: str = "optimal"  # "optimal" | "feasible" | "infeasible" (module docstring)
    binding: str = ""  # infeasible: the requirement that cannot be met
    message: str = ""  # infeasible: one line, naming `binding` and the best value reached
    # what v is: "sqp-optimum" (SNOPT converged; infeasible only when the verification model misses f_min) or
    # "least-infeasible" (SNOPT minimised the infeasibility: the requirements cannot all be met on the SQP's model)
    point: str = "sqp-optimum"
    worst: str = ""  # the constraint with the smallest margin at v (violated by max_violation when that is > 0)
    reliability: dict = field(default_factory=dict)  # reliability-based: target, beta and the first-order moments at v
    loads: dict = field(default_factory=dict)  # the deployment loads of v's geometry the members were sized against (loads.py)
    groups: tuple[str, ...] = ()  # the sized groups of v (RingDesign.groups); () = the default family's
    family: str = ""  # the ring's family (its unit file's name)

    @property
    def group_names(self) -> tuple[str, ...]:
        from tsdtm_drake.optimize.design import sizing

        return self.groups or sizing.SIZED_GROUPS

    @property
    def variables(self) -> tuple[str, ...]:
        from tsdtm_drake.optimize.design.model import variables_of

        return variables_of(self.group_names)

    @property
    def infeasible(self) -> bool:
        return self.status == "infeasible"

    def design(self) -> dict:
        out = {name: float(x) for name, x in zip(self.variables, self.v, strict=True)}
        out["deployed_angle_deg"] = math.degrees(out.pop("deployed_angle_rad"))
        out["units"] = self.units
        out["material"] = self.material
        if self.family:
            out["family"] = self.family
        return out

    def status_note(self) -> str:
        """What the status means for the result, in one sentence."""
        if self.status == "infeasible":
            return f"no design meets the requirements: {self.message}"
        ver = self.verified or {}
        if ver and not ver.get("meets_f_min", True):
            conv = "" if ver.get("converged", True) else " and not converged"
            return (f"f1 on {verification_label(ver)} is {min(ver['frequencies_hz']):.5g} Hz{conv}, short of f_min: the design does not "
                    f"meet the requirement there")
        miss = ""
        if not self.feasible:  # below INFEASIBLE_TOL: re-evaluated at v (forces re-linearised, f_min itself) a little short
            why = (f"within the member forces' linearisation accuracy FORCE_TOL = {FORCE_TOL:g}" if "buckling" in self.worst
                   and self.max_violation <= FORCE_TOL else "within the SQP's stall at a coalesced mode pair, which the verification "
                   "margin covers" if self.worst.startswith("f") else "within INFEASIBLE_TOL")
            miss = f"; re-evaluated there, '{self.worst}' misses by {self.max_violation:.2g} (relative), {why}"
        if self.status == "optimal":
            return "a local minimum: SNOPT's optimality and feasibility tests passed" + miss
        what = "mass may be above the local minimum" if self.problem == "min-mass" else "aperture may be below the local maximum"
        meets = (f"meets every requirement (largest violation {self.max_violation:.1g} of the scaled constraints)" if self.feasible
                 else "is within tolerance of the requirements")
        return (f"SNOPT stopped with '{self.solver_status}' (info {self.info}): the point {meets} but is not proven a local minimum; "
                f"the {what}{miss}")

    def frequency_keys(self) -> dict:
        """`frequency_hz` / `frequencies_hz`: the verified (converged) f1.. when there is a verification, else the SQP model's; beside it f1 on
        the verification's base k (`frequency_k16_hz` by default), the estimate of the converged value's error, and
        `frequency_sqp_hz` (the model the members were sized on)."""
        r, ver = self.responses, self.verified or {}
        f_sqp = float(r.freq[0])
        if not ver.get("frequencies_hz"):
            return {"frequency_hz": f_sqp, "frequencies_hz": r.freq.tolist(), "frequency_sqp_hz": f_sqp}
        i = int(np.argmin(ver["frequencies_hz"]))
        out = {"frequency_hz": float(ver["frequencies_hz"][i]), "frequencies_hz": list(ver["frequencies_hz"])}
        if "frequencies_by_k_hz" in ver:
            k = ver["segments"]
            out[f"frequency_k{k}_hz"] = float(min(ver["frequencies_by_k_hz"][str(k)]))
            out["frequency_error_estimate_hz"] = float(ver["error_estimate_hz"][i])
            out["frequency_converged"] = bool(ver["converged"])
        out["frequency_sqp_hz"] = f_sqp
        return out

    def as_dict(self) -> dict:
        r = self.responses
        return {"problem": self.problem, "status": self.status, "status_note": self.status_note(),
                **({"binding_requirement": self.binding, "message": self.message, "point": self.point} if self.infeasible else {}),
                "design": self.design(), **self.frequency_keys(), "frequencies_sqp_hz": r.freq.tolist(),
                "mass_kg": r.mass, "stowed_diameter_m": float(r.envelope[0]), "stowed_height_m": float(r.envelope[1]),
                "deployed_height_m": float(r.envelope[2]), "euler_margin": dict(zip(self.group_names, r.euler_margin.tolist(), strict=True)),
                "shell_margin": dict(zip(self.group_names, r.shell_margin.tolist(), strict=True)), "active_constraints": self.active,
                "solver": self.solver, "solver_status": self.solver_status, "solver_info": self.info, "iterations": self.iterations,
                "evaluations": self.evaluations, "sqp_solves": self.sqp_solves, "load_errors": self.load_errors,
                "loads_converged": self.loads_converged, "loads": self.loads, "solve_time_s": self.solve_time_s, "feasible": self.feasible,
                "max_violation": self.max_violation, "verified": self.verified,
                "verified_frequency_hz": min(self.verified["frequencies_hz"]) if self.verified.get("frequencies_hz") else None,
                "verified_segments": self.verified.get("segments") if self.verified else None,
                "meets_f_min_verified": self.verified.get("meets_f_min") if self.verified else None,
                **({"reliability": self.reliability} if self.reliability else {})}


class Evaluator:
    """One responses() call per distinct z = v / scale, shared by the cost and the constraints (SNOPT asks for them
    separately); each new point advances `stage` (the progress line) and is kept in `history`."""

    def __init__(self, design: RingDesign, scale: np.ndarray, geometry_grad: bool = True, stage: progress.Stage | None = None) -> None:
        self.design, self.scale, self.geometry_grad, self.stage = design, scale, geometry_grad, stage
        self._key: bytes | None = None
        self._r: Responses | None = None
        self._mkey: bytes | None = None
        self._m: Moments | None = None
        self.history: list[dict] = []
        self.t0 = time.perf_counter()

    def __call__(self, z: np.ndarray) -> Responses:
        key = np.asarray(z, float).tobytes()
        if key != self._key:
            self._r = self.design.responses(np.asarray(z, float) * self.scale, geometry_grad=self.geometry_grad)
            self._key = key
            self.history.append({"eval": len(self.history) + 1, "t_s": time.perf_counter() - self.t0, "mass_kg": self._r.mass,
                                 "f1_hz": float(self._r.freq[0]), "aperture_m": float(self._r.v[0]), "segments": self.design.segments})
            if self.stage is not None:
                n = len(self.history)
                self.stage.update(n, total=max(self.stage.total or 0, n + 1), note=f"mass {self._r.mass:.2f} kg, f1 {self._r.freq[0]:.5f} Hz")
        return self._r

    def moments(self, z: np.ndarray, problem: Problem) -> Moments:
        """The first-order moments of the reliability constraint at z (cached like the responses)."""
        key = np.asarray(z, float).tobytes()
        if key != self._mkey:
            self._m = reliability_moments(self.design, problem, np.asarray(z, float) * self.scale, self(z))
            self._mkey = key
        return self._m

    def invalidate(self) -> None:
        self._key = None


def ad_evaluator(fn):
    """A MathematicalProgram cost or constraint evaluator from fn(z) -> (value, Jacobian wrt z): AutoDiffXd in (the
    chain rule through the caller's gradient), AutoDiffXd out; plain floats -> the value only."""
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

    def wrapped(z):
        if z.dtype == object:
            zv = ExtractValue(z).ravel()
            val, jac = fn(zv)
            out = InitializeAutoDiff(np.atleast_1d(val), np.atleast_2d(jac) @ ExtractGradient(z))
            return out.ravel() if np.ndim(val) else AutoDiffXd(float(val), (np.atleast_2d(jac) @ ExtractGradient(z)).ravel())
        return fn(np.asarray(z, float))[0]

    return wrapped


@dataclass
class SqpProgram:
    """One SNOPT run's MathematicalProgram in the scaled variables z = v / scale, with its bindings (for the duals)."""

    prog: object
    z: np.ndarray
    scale: np.ndarray
    bounds: object  # the bounding-box binding
    linear: list  # the D/t bindings, od - (D/t)_max wall <= 0
    constraints: object  # the nonlinear g(z) >= 0 binding
    cost: callable  # z -> (cost, gradient)
    con: callable  # z -> (g, Jacobian)


def sqp_program(design: RingDesign, problem: Problem, v: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray, ev: Evaluator,
                m_ref: float) -> SqpProgram:
    """The program of one SNOPT run started at v (the member forces as `design` has them linearised)."""
    from pydrake.solvers import MathematicalProgram

    f_min = problem.f_required(design)
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(len(v), "z")
    bb = prog.AddBoundingBoxConstraint(lo / scale, hi / scale, z)
    rmax = design.config.manufacturing.d_over_t_max
    linear = []
    for gi in range(len(design.groups)):  # od - (D/t)_max wall <= 0, a linear constraint
        i_od, i_w = 2 + 2 * gi, 3 + 2 * gi
        linear.append(prog.AddLinearConstraint(np.array([[scale[i_od], -rmax * scale[i_w]]]), [-np.inf], [0.0], [z[i_od], z[i_w]]))
    if problem.kind == "min-mass":
        def cost(zz):
            return ev(zz).mass / m_ref, ev(zz).d_mass * scale / m_ref

        prog.AddCost(ad_evaluator(cost), z)
    else:
        grad = np.r_[-scale[0] / APERTURE_COST_SCALE_M, np.zeros(len(v) - 1)]

        def cost(zz):
            return float(grad @ zz), grad

        prog.AddLinearCost(grad, 0.0, z)

    def con(zz):
        r = ev(zz)
        g, jac = constraint_values(design, r, f_min)
        if problem.reliability is not None:
            g, jac = with_reliability(design, problem, ev.moments(zz, problem), g, jac, f_min)
        if problem.kind == "max-aperture":
            g = np.r_[g, 1.0 - r.mass / problem.mass_budget]
            jac = np.vstack([jac, -r.d_mass / problem.mass_budget])
        return g, jac * scale[None, :]

    n_con = len(constraint_names(design)) + (1 if problem.kind == "max-aperture" else 0)
    binding = prog.AddConstraint(ad_evaluator(con), np.zeros(n_con), np.full(n_con, np.inf), z)
    prog.SetInitialGuess(z, v / scale)
    return SqpProgram(prog, z, scale, bb, linear, binding, cost, con)


def reliability_moments(design: RingDesign, problem: Problem, v: np.ndarray, r: Responses | None = None) -> Moments:
    """First-order moments of the lowest frequencies of design v under `problem`'s scatter (reliability.moments), on the
    design's model at v's geometry; `r`: v's responses (their eigenpairs are reused)."""
    from tsdtm_drake.optimize.design.model import GEOMETRY_STEP

    geo = design.geometry(v[0], v[1])
    angle = None
    if problem.angle_std > 0:
        h = GEOMETRY_STEP * max(abs(v[1]), 1e-3)
        angle = AngleScatter(design.geometry(v[0], v[1] + h).model, design.geometry(v[0], v[1] - h).model, h, problem.angle_std)
    sz = design.sizing(v)
    if r is None or r.eigen is None:
        e = eigen(geo.model, sz, design.n_modes)
    else:
        e = r.eigen
    mo = moments(geo.model, sz, list(problem.scatter), design.n_modes, with_grad=False, angle=angle, eig=(e.lam, e.phi))
    br = pair_margins(geo.model, sz, list(problem.scatter), problem.branch_beta, (e.lam, e.phi), angle=angle, rows=BRANCHES)
    mo.pair = br[0]
    mo.branches = by_axis(br)
    return mo


def with_reliability(design: RingDesign, problem: Problem, mo: Moments, g: np.ndarray, jac: np.ndarray | None, f_min: float):
    """g and its Jacobian with the f1 and f2 rows replaced by (rho_b m_b / f_min - 1) of the lowest pair's two failure branches b,
    m_b = f - beta_b sigma at each local minimum over the pair's subspace (reliability.pair_margins, beta_b = Phi^-1(1 -
    (1 - P) / 2): the branches' probabilities add up to at most 1 - P; the sizing columns exact, the geometry fixed; rho_b
    the problem's pair_ratio of the mode the branch lies nearer to, a constant of the run); the rows of the higher modes
    stay f_i / f_min - 1 (implied, as f_i >= f1)."""
    g = g.copy()
    rho = problem.pair_ratio or (1.0, 1.0)
    for b, br in enumerate(mo.branches):
        g[b] = rho[branch_axis(br.theta)] * br.value / f_min - 1.0
    if jac is None:
        return g, None
    jac = jac.copy()
    for b, br in enumerate(mo.branches):
        jac[b] = 0.0
        jac[b, 2:] = rho[branch_axis(br.theta)] * br.grad / f_min
    return g, jac


def reliability_names(design: RingDesign) -> list[str]:
    return [f"f1 - beta sigma >= f_min (branch {b + 1})" for b in range(BRANCHES)] + [f"f{i + 1} >= f_min" for i in range(BRANCHES, design.n_modes)]


def snopt_options(snopt: Snopt):
    from pydrake.solvers import SnoptSolver, SolverOptions

    opts = SolverOptions()
    sid = SnoptSolver().solver_id()
    for key, val in snopt.options().items():
        opts.SetOption(sid, key, val)
    return opts


def solve(design: RingDesign, problem: Problem | None = None, v0: np.ndarray | None = None, max_load_updates: int | None = None,
          snopt: Snopt | None = None) -> Solution:
    """SQP (SNOPT) of `problem` (default: min-mass at design.json's f_min) on the model, from v0 (default the baseline)."""
    from pydrake.solvers import SnoptSolver

    problem = Problem() if problem is None else problem
    snopt = design.config.snopt if snopt is None else snopt
    max_load_updates = design.config.defaults.max_load_updates if max_load_updates is None else max_load_updates
    if not SnoptSolver().available():
        raise SolveError("SNOPT is not available in this Drake build")
    f_min = problem.f_required(design)
    lo, hi = design.bounds()
    v = design.baseline() if v0 is None else np.asarray(v0, float)
    v = np.clip(v, lo, hi)
    if problem.fix_geometry:
        lo[:2] = hi[:2] = v[:2]
    too_big = _never_fits(design, problem, v, lo)
    if too_big is not None:
        return too_big
    scale = np.abs(np.where(v != 0, v, 1.0))
    names = constraint_names(design)
    design.update_loads(v, geometry_grad=not problem.fix_geometry)
    load_errors: list[float] = []
    t0 = time.perf_counter()
    n_solves, info, major = 0, -1, []
    what = "sizing" if problem.fix_geometry else "geometry and sizing"
    with progress.current().stage(f"SQP, {what}, N = {design.units}, k = {design.segments}",
                                  total=design.config.defaults.expected_evaluations_per_sqp, unit="evaluations") as st:
        ev = Evaluator(design, scale, not problem.fix_geometry, st)
        m_ref = design.responses(v, with_grad=False, geometry_grad=False).mass  # cost scale
        for _ in range(max_load_updates):
            sp = sqp_program(design, problem, v, lo, hi, scale, ev, m_ref)
            result, its = solve_counted(sp.prog, snopt_options(snopt))
            major.append(its)
            n_solves += 1
            info = int(result.get_solver_details().info)
            v = result.GetSolution(sp.z) * scale
            load_errors.append(design.update_loads(v, geometry_grad=not problem.fix_geometry))
            ev.invalidate()  # the margins at a point already evaluated move with the new linearisation
            if load_errors[-1] < FORCE_TOL:
                break
        st.note = f"{len(ev.history)} evaluations, SNOPT: {SNOPT_INFO.get(info, f'info {info}')}"
    solve_s = time.perf_counter() - t0
    iterations = sum(major) if major and None not in major else None
    r = design.responses(v, geometry_grad=not problem.fix_geometry)
    g, _ = constraint_values(design, r, f_min)
    rel = {}
    if problem.reliability is not None:
        mo = reliability_moments(design, problem, v, r)
        g, _ = with_reliability(design, problem, mo, g, None, f_min)
        names = reliability_names(design) + names[design.n_modes:]
        rel = {"target": problem.reliability, "beta": problem.beta, "requirement_hz": f_min, "segments": design.segments,
               "branch_beta": problem.branch_beta,
               "f_mean_hz": mo.freq.tolist(), "f_std_hz": mo.std.tolist(), "margin_hz": min(b.value for b in mo.branches),
               "branch_margin_hz": [b.value for b in mo.branches], "branch_theta_rad": [b.theta for b in mo.branches],
               "branch_std_hz": [b.std_hz for b in mo.branches], "branch_mode": [branch_axis(b.theta) for b in mo.branches],
               "pair_ratio": list(problem.pair_ratio or (1.0, 1.0)),
               "per_mode_margin_hz": mo.margin(problem.branch_beta).tolist(), "pair_theta_rad": mo.pair.theta, "pair_std_hz": mo.pair.std_hz}
    if problem.kind == "max-aperture":
        g = np.r_[g, 1.0 - r.mass / problem.mass_budget]
        names = names + ["mass <= budget"]
    viol = float(max(0.0, -g.min()))
    other_viol = float(max(0.0, -g[design.n_modes:].min()))
    other_worst = names[design.n_modes + int(np.argmin(g[design.n_modes:]))]
    solver_status = SNOPT_INFO.get(info, f"info {info}")
    sol = Solution(problem.kind, design.units, v, r, "SNOPT", solver_status, info, iterations, len(ev.history), solve_s,
                   _active(design, problem, v, g, names), ev.history, feasible=viol <= FEASIBLE_TOL, max_violation=viol,
                   sqp_solves=n_solves, material=design.mat.name, load_errors=load_errors,
                   loads_converged=bool(load_errors and load_errors[-1] < FORCE_TOL), other_violation=other_viol, other_worst=other_worst,
                   worst=names[int(np.argmin(g))], reliability=rel,
                   loads=design.deployment_loads(v[0], v[1]).as_dict(), groups=design.groups, family=design.spec.topology.name)
    sol.status = outcome(sol)
    if viol > INFEASIBLE_TOL:
        worst = int(np.argmin(g))
        f_best = f"{(g[0] + 1) * f_min:.4g} Hz for f1 - beta sigma" if problem.reliability is not None else f"{r.freq[0]:.4g} Hz"
        best = {0: f"best f1 reached {f_best} (required {f_min:g} Hz)"}.get(worst, f"its margin reached {g[worst]:+.3g}")
        mark_infeasible(sol, names[worst], f"'{names[worst]}' cannot be met within the bounds ({best}; SNOPT: {solver_status})")
    return sol


def outcome(sol: Solution) -> str:
    """'infeasible' beyond INFEASIBLE_TOL; else 'optimal' when SNOPT's optimality test passed (info 1), 'feasible' otherwise."""
    if sol.max_violation > INFEASIBLE_TOL:
        return "infeasible"
    return "optimal" if sol.info == 1 else "feasible"


def mark_infeasible(sol: Solution, binding: str, message: str, point: str = "least-infeasible") -> Solution:
    sol.status, sol.binding, sol.message, sol.feasible, sol.point = "infeasible", binding, message, False, point
    return sol


def _active(design: RingDesign, problem: Problem, v: np.ndarray, g: np.ndarray, names: list[str]) -> list[str]:
    active = [n for n, x in zip(names, g, strict=True) if abs(x) < ACTIVE_TOL]
    lo_b, hi_b = design.bounds()
    for i, name in enumerate(design.variables):
        if problem.fix_geometry and i < 2:
            continue
        if abs(v[i] - lo_b[i]) <= 1e-6 * max(abs(lo_b[i]), 1e-9):
            active.append(f"{name} at lower bound")
        elif abs(v[i] - hi_b[i]) <= 1e-6 * max(abs(hi_b[i]), 1e-9):
            active.append(f"{name} at upper bound")
    rmax = design.config.manufacturing.d_over_t_max
    for gi, gname in enumerate(design.groups):
        if v[2 + 2 * gi] / v[3 + 2 * gi] >= rmax * (1 - 1e-6):
            active.append(f"{gname} D/t at its limit")
    return active


def _never_fits(design: RingDesign, problem: Problem, v: np.ndarray, lo: np.ndarray) -> Solution | None:
    """An infeasible Solution, without an SQP, when the stowed bundle exceeds the fairing at every geometry allowed: at the
    fixed geometry, or at the bounds' lower corner, where the ring stows smallest (model.smallest_fitting_units)."""
    at = (float(v[0]), float(v[1])) if problem.fix_geometry else (float(lo[0]), float(lo[1]))
    misfit = fairing_misfit(design, *at)
    if not misfit:
        return None
    w = v.copy()
    w[:2] = at
    r = design.responses(w, with_grad=False)
    dia, hgt = design.config.fairing.limits()
    g = np.array([1.0 - r.envelope[0] / dia, 1.0 - r.envelope[1] / hgt])
    binding = FAIRING_CONSTRAINTS[int(np.argmin(g))]
    where = "at the fixed geometry" if problem.fix_geometry else "at every aperture and deployed angle of the bounds (smallest at"
    n_fit = smallest_fitting_units(design, *at)
    fits = (f"the smallest N that fits is {n_fit}" if n_fit is not None else
            f"no N up to {design.config.bounds.units[1]} fits")
    message = (f"'{binding}' cannot be met with N = {design.units}: the stowed bundle ({'; '.join(misfit)}) exceeds the fairing "
               f"({design.config.fairing.name}) {where} {at[0]:g} m, {math.degrees(at[1]):g} deg{'' if problem.fix_geometry else ')'}; "
               f"{fits}")
    sol = Solution(problem.kind, design.units, w, r, "none", "not run: no geometry fits the fairing", -1, 0, 1, 0.0, [], [],
                   max_violation=float(-g.min()), material=design.mat.name, other_violation=float(-g.min()), other_worst=binding,
                   loads=design.deployment_loads(w[0], w[1]).as_dict(), groups=design.groups, family=design.spec.topology.name)
    return mark_infeasible(sol, binding, message)
