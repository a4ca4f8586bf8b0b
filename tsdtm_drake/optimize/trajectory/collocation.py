"""Minimum-time deployment (and stow) by DirectCollocation on the reduced model, with every limit checked
between the knots.

Decision: the per-cable tension T(t) (first-order hold) and the path state [s, s'] (cubic Hermite), free final
time. Limits (tsdtm_drake/data/trajopt.json, winch hardware from deployment.json, or the CLI):
  T_min <= T <= T_max           the cable only pulls, stays taut, and within its (or the winch's) rating
  T(0) = T_eq(at rest)          an elastic cable cannot jump its tension (off: TOPP-RA's problem, which cannot
                                express it; with first-order-hold tension the start ramp then lasts one step)
  |dT/dt| <= Tdot_max           optional (data): a smoother command against the cable's axial mode
  |speed command| <= r omega_max (1 - margin)
                                the winch motor's speed limit on its command: the reel speed (inextensible cable:
                                -l'(s) s') plus the speed loop's droop under the load, r^2 N T / K; less a margin the drum
                                needs to wind the cable's change of stretch (and the between-knot excess)
  |motor torque| <= tau_max (1 - margin)
                                r (N T + J/r^2 reel acceleration), less the torque the drum needs to wind the stretch
  post speed <= v_post          optional, the fastest post relative to post 0
  s'(t_f) <= lock-up speed      the chord hinges' closing speed when the latches engage
After the solve the interpolated solution is evaluated densely (the system's own dynamics at the
interpolated state and input); any excess tightens that limit at the knots by the excess and the problem is
solved again from the last solution, until the limits hold between knots too.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.autodiffutils import ExtractValue
from pydrake.planning import DirectCollocation
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tsdtm_drake import progress
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.optimize.snopt import solve
from tsdtm_drake.optimize.trajectory.config import trajopt_config
from tsdtm_drake.optimize.trajectory.reduced import ReducedDeployment, ReducedModel, lift


@dataclass(frozen=True)
class Limits:
    min_tension: float  # N per cable
    max_tension: float
    reel_speed: float  # m/s
    motor_torque: float  # N m
    lockup_speed: float  # rad/s
    max_post_speed: float | None = None  # m/s
    tension_rate: float = math.inf  # N/s per cable
    continuous_start: bool = True  # the tension starts at the spring-equilibrium tension (an elastic cable cannot jump)


def limit_options(cables: int, hardware: dict, min_tension: float | None = None, max_tension: float | None = None,
                  lockup_speed: float | None = None, max_post_speed: float | None = None, tension_rate: float | None = None) -> Limits:
    """The limits from trajopt.json with the caller's overrides (None: the data's), each range-checked on its own and
    blamed on its own option (InputError): what needs no model of the motion, so a caller can refuse before building one.
    `hardware`: deployment.json (the winch); `cables`: one per unit."""
    d = trajopt_config().limits
    w = DeploymentConfig.from_dict(hardware).winch
    r, n = w.reel_radius, cables
    rating = w.torque_limit / (r * n)  # per-cable tension at the winch's torque limit
    cables_text = f"{n} cable{'s' if n != 1 else ''} on a {r:g} m reel"
    lo = float(d.min_tension if min_tension is None else min_tension)
    if not (math.isfinite(lo) and lo > 0):
        raise InputError("--min-tension", f"must be > 0 N (the cable must stay taut), got {lo:g}")
    if lo >= rating:  # out of range whatever the maximum
        raise InputError("--min-tension", f"must be below the winch's rating, {rating:.4g} N per cable ({w.torque_limit:g} N m over "
                         f"{cables_text}), got {lo:g}")
    hi = float((rating if d.max_tension is None else d.max_tension) if max_tension is None else max_tension)
    if not (math.isfinite(hi) and hi > 0):
        raise InputError("--max-tension", f"must be > 0 N, got {hi:g}")
    if hi * r * n > w.torque_limit * (1 + 1e-12):
        raise InputError("--max-tension", f"must be at most the winch's rating, {rating:.4g} N per cable ({w.torque_limit:g} N m over "
                         f"{cables_text}), got {hi:g}")
    if not hi > lo:
        if max_tension is not None:  # the user's own maximum is the one out of place
            raise InputError("--max-tension", f"must exceed the min tension ({lo:g} N), got {hi:g}")
        raise InputError("--min-tension", f"must be below the max tension ({hi:g} N, trajopt.json), got {lo:g}")
    lock = float(d.lockup_speed if lockup_speed is None else lockup_speed)
    if not (math.isfinite(lock) and lock > 0):
        raise InputError("--lockup-speed", f"must be > 0 rad/s, got {lock:g}")
    post = d.max_post_speed if max_post_speed is None else max_post_speed
    if post is not None and not (math.isfinite(post) and post > 0):
        raise InputError("--max-post-speed", f"must be > 0 m/s, got {post:g}")
    rate = d.tension_rate if tension_rate is None else tension_rate
    rate = math.inf if rate is None else float(rate)
    if not (rate > 0):
        raise InputError("--tension-rate", f"must be > 0 N/s, got {rate:g}")
    torque = w.torque_limit * (1.0 - d.motor_torque_margin)
    return Limits(lo, hi, reel_speed_limit(hardware), torque, lock, None if post is None else float(post), rate, d.continuous_start)


def reel_speed_limit(hardware: dict) -> float:
    """The bound on the winch's speed command, m/s: its speed limit r omega_max less the data's margin."""
    w = DeploymentConfig.from_dict(hardware).winch
    return w.reel_radius * w.speed_limit * (1.0 - trajopt_config().limits.reel_speed_margin)


def limits(model: ReducedModel, min_tension: float | None = None, max_tension: float | None = None, lockup_speed: float | None = None,
           max_post_speed: float | None = None, stow: bool = False, tension_rate: float | None = None, knots: int | None = None) -> Limits:
    """Limits from the data files with CLI overrides (`limit_options`); also refuses those that no motion of this model
    can meet (InputError): a maximum tension the springs' lock-up balance needs more than, a minimum the stow cannot
    go below, or a post-speed cap that makes the motion longer than the collocation can represent at `knots`."""
    lim = limit_options(model.cables, model.hardware, min_tension, max_tension, lockup_speed, max_post_speed, tension_rate)
    s = np.linspace(0.0, model.s_end, 400)
    t_eq = np.array([model.equilibrium_tension(x) for x in s])
    if not stow and lim.max_tension <= t_eq.max():
        raise InputError("--max-tension", f"{lim.max_tension:g} N cannot deploy: the hinge springs need {t_eq.max():.1f} N per cable to be held "
                         f"at lock-up (spring preload tension {t_eq[0]:.1f} N stowed)")
    if stow and lim.min_tension >= t_eq.min():
        raise InputError("--min-tension", f"{lim.min_tension:g} N cannot stow: the hinge springs balance only {t_eq.min():.1f} N per cable stowed")
    col = trajopt_config().collocation
    longest = (int(col.knots if knots is None else knots) - 1) * col.max_step
    if lim.max_post_speed is not None:
        # the fastest post moves post(s) |ds| in time |ds| / |s'|: no motion under the cap is shorter than its path over the cap
        shortest = float(np.trapezoid(model.post(s), s)) / lim.max_post_speed
        if shortest > longest:
            raise InputError("--max-post-speed", f"{lim.max_post_speed:g} m/s makes the motion last at least {shortest:.3g} s, longer than the "
                             f"collocation's {longest:g} s (knots - 1 steps of at most {col.max_step:g} s, trajopt.json)")
    return lim


@dataclass
class Profile:
    """An optimised motion: knots and the interpolated trajectories."""

    duration: float
    state: PiecewisePolynomial  # [s, s']
    tension: PiecewisePolynomial  # per cable
    solver: str
    status: str
    success: bool
    solve_time: float
    knots: int
    rounds: int  # back-off rounds
    max_violation: dict[str, float] = field(default_factory=dict)  # dense check, in each limit's units (<= 0: holds)
    limits: Limits | None = None
    stow: bool = False

    def sample(self, model: ReducedModel, n: int = 400) -> dict[str, np.ndarray]:
        """Dense series of the motion: time, s, s', tension, reel speed, speed command, motor torque, post speed."""
        t = np.linspace(0.0, self.duration, n)
        x = np.array([self.state.value(ti)[:, 0] for ti in t])
        u = np.array([self.tension.value(ti)[0, 0] for ti in t])
        s, sd = x[:, 0], x[:, 1]
        return {"time": t, "s": s, "sd": sd, "tension": u, "reel_speed": model.reel_speed(s, sd),
                "command_speed": model.command_speed(s, sd, u),
                "motor_torque": np.array([model.motor_torque(a, b, c) for a, b, c in zip(s, sd, u, strict=True)]),
                "post_speed": model.post(s) * np.abs(sd)}

    def reel_command(self, model: ReducedModel, step: float | None = None) -> PiecewisePolynomial:
        """The drum speed command over time that makes the elastic cables carry the optimised tension.

        The reduced model's cable is inextensible; the real one stretches T/k, so the drum also winds the change of
        stretch: free length U = (l(s) + routing) / (1 + T/EA) (the RopeActuator's law at rest), drum position U(0) - U.
        The speed loop runs the drum slower than its command by its droop under the load, r^2 N T / K
        (ReducedModel.droop), so the command's position also carries the integral of that: without it the 12-unit
        ring's drum lost ~9 mm/s while the optimum pulled 150 N per cable, more cable in 2 s than the stretch that
        tension needs, and the replay's tension fell 20 % behind the plan. It is the position that sets the tension
        (1 N is 0.1 mm of a ring's cable), so the command holds, over each `step` (the full winch's update period: its
        drum moves by step x the command sampled at the step's start), the mean speed of that step: the drum then
        reaches the planned position at every step (the breaks are 1 us early, so a sample on a step's start never
        picks the step before by rounding). A cubic through speed samples left position errors of ~0.1 mm at every knot where dT/dt jumps; a
        cubic through the positions bulged above the speed limit between samples and at the end. The path s(t) is
        the reduced model's motion under the optimised tension (`motion_under_tension`), not the collocation's cubic:
        between knots that cubic misses the dynamics by up to 2.5 mm of one unit's cable, and the one unit's replay
        went slack at 1.05 s where the optimum carries 1 N."""
        c = model.hardware["cable"]
        ea, route = c["axial_stiffness_EA_N"], c["routing_length_m"]
        step = DeploymentConfig.from_dict(model.hardware).time_step if step is None else float(step)
        t = np.r_[np.arange(0.0, self.duration, step), self.duration]
        s = motion_under_tension(model, self.tension, self.state.value(0.0)[:, 0], t)
        T = np.array([self.tension.value(ti)[0, 0] for ti in t])
        free = (model.ell(s) + route) / (1.0 + T / ea)
        droop = model.droop * np.r_[0.0, np.cumsum(0.5 * (T[1:] + T[:-1]) * np.diff(t))]
        position = free[0] - free + droop
        speed = np.diff(position) / np.diff(t)
        breaks = np.r_[0.0, t[1:-1] - 1e-6, t[-1]]
        return PiecewisePolynomial.ZeroOrderHold(breaks, np.r_[speed, speed[-1]].reshape(1, -1))


def motion_under_tension(model: ReducedModel, tension: PiecewisePolynomial, x0: np.ndarray, times: np.ndarray,
                         accuracy: float = 1e-10) -> np.ndarray:
    """s at `times` of the reduced dynamics driven by the per-cable tension(t) from state x0 (Simulator, RK5)."""
    builder = DiagramBuilder()
    src = builder.AddSystem(TrajectorySource(tension))
    plant = builder.AddSystem(ReducedDeployment(model))
    builder.Connect(src.get_output_port(), plant.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ResetIntegratorFromFlags(simulator, "runge_kutta5", 0.01)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    ctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    ctx.SetContinuousState(np.asarray(x0, float))
    simulator.Initialize()
    out = np.empty(len(times))
    for k, tk in enumerate(times):
        simulator.AdvanceTo(float(tk))
        out[k] = ctx.get_continuous_state_vector()[0]
    return out


def _path_constraints(model: ReducedModel, lim: Limits, stow: bool) -> list[tuple[str, str, float, float]]:
    """(name, quantity of ReducedModel.partials, sign, bound): every limit written as sign * quantity <= bound."""
    d = -1.0 if stow else 1.0
    out = [("reel_speed", "command_speed", d, lim.reel_speed), ("motor_torque", "motor_torque", 1.0, lim.motor_torque),
           ("motor_torque_reverse", "motor_torque", -1.0, lim.motor_torque)]
    if lim.max_post_speed is not None:
        out.append(("post_speed", "post_speed", d, lim.max_post_speed))
    return out


def _knot_constraint(model: ReducedModel, quantity: str, sign: float):
    """A constraint function of z = [s, s', T] returning sign * quantity, with its exact gradient."""
    def g(z):
        if z.dtype == object:
            val, grad = model.partials(*ExtractValue(z)[:, 0])[quantity]
            return np.array([lift(sign * val, sign * grad, z)])
        return np.array([sign * model.partials(*z)[quantity][0]])
    return g


def _midpoint_constraint(model: ReducedModel, quantity: str | None, sign: float):
    """The same limit at the collocation point of an interval: Hermite state
    x_c = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1) and input (u_k + u_k+1)/2, as DirectCollocation's dynamics use it.
    Variables [x_k, u_k, x_k+1, u_k+1, h]; quantity None is the path direction s' (sign * s' >= 0 as <= 0)."""
    def f(x, u):
        if x.dtype == object:
            a, g = model.partials(x[0].value(), x[1].value(), u.value())["accel"]
            return np.array([x[1], lift(a, g, (x[0], x[1], u))])
        return np.array([x[1], model.accel(x[0], x[1], u)])

    def g(z):
        xk, uk, xn, un, h = z[0:2], z[2], z[3:5], z[5], z[6]
        xc = 0.5 * (xk + xn) + h / 8.0 * (f(xk, uk) - f(xn, un))
        uc = 0.5 * (uk + un)
        if quantity is None:
            return np.array([-sign * xc[1]])
        if z.dtype == object:
            val, grad = model.partials(xc[0].value(), xc[1].value(), uc.value())[quantity]
            return np.array([lift(sign * val, sign * grad, (xc[0], xc[1], uc))])
        return np.array([sign * model.partials(*xc, uc)[quantity][0]])
    return g


def _dense_violation(model: ReducedModel, lim: Limits, stow: bool, prof_state, prof_u, duration: float, n: int) -> dict[str, float]:
    t = np.linspace(0.0, duration, n)
    z = [np.r_[prof_state.value(ti)[:, 0], prof_u.value(ti)[0, 0]] for ti in t]
    P = [model.partials(*zi) for zi in z]  # every quantity of a sample at once
    out = {name: max(sign * p[q][0] for p in P) - b for name, q, sign, b in _path_constraints(model, lim, stow)}
    T = np.array([zi[2] for zi in z])
    out["min_tension"] = float(lim.min_tension - T.min())
    out["max_tension"] = float(T.max() - lim.max_tension)
    if math.isfinite(lim.tension_rate):
        out["tension_rate"] = float(np.max(np.abs(np.diff(T) / np.diff(t))) - lim.tension_rate)
    sd = np.array([zi[1] for zi in z])
    out["direction"] = float(np.max(sd) if stow else -np.min(sd))
    return out


def min_time(model: ReducedModel, lim: Limits, knots: int | None = None, stow: bool = False, solver: str | None = None,
             initial: Profile | None = None) -> Profile:
    """Minimum-time deployment (stowed at rest -> latches engage) or stow (deployed at rest -> stowed at rest).
    Defaults (knots, solver) from trajopt.json; each solve is a progress stage counting the solver's evaluations."""
    cfg = trajopt_config().collocation
    knots = int(cfg.knots if knots is None else knots)
    if knots < 3:
        raise InputError("knots", f"need at least 3 knots, got {knots}")
    system = ReducedDeployment(model)
    constraints = _path_constraints(model, lim, stow)
    bounds = {c[0]: c[3] for c in constraints}
    backoff = dict.fromkeys(bounds, 0.0)
    end_lo, end_hi = (-trajopt_config().limits.stow_end_speed, 0.0) if stow else (0.0, lim.lockup_speed)
    wall0 = time.perf_counter()
    guess = initial
    for rounds in range(1, cfg.backoff_iterations + 2):
        dc = DirectCollocation(system, system.CreateDefaultContext(), knots, cfg.min_step, cfg.max_step, system.get_input_port(0).get_index())
        prog = dc.prog()
        x, u = dc.state(), dc.input()
        dc.AddConstraintToAllKnotPoints(u[0] >= lim.min_tension)
        dc.AddConstraintToAllKnotPoints(u[0] <= lim.max_tension)
        dc.AddConstraintToAllKnotPoints(x[1] <= 0 if stow else x[1] >= 0)
        # the fits hold on [0, s_end] only; equal steps keep the solver from hiding motion inside one long interval
        dc.AddConstraintToAllKnotPoints(x[0] >= 0)
        dc.AddConstraintToAllKnotPoints(x[0] <= model.s_end)
        dc.AddEqualTimeIntervalsConstraints()
        if lim.continuous_start:
            t_rest = model.equilibrium_tension(model.s_end if stow else 0.0)
            prog.AddBoundingBoxConstraint(t_rest, t_rest, dc.input(0))
        if math.isfinite(lim.tension_rate):  # first-order hold: the rate is the knot difference over the step, exactly
            for k in range(knots - 1):
                du = dc.input(k + 1)[0] - dc.input(k)[0]
                h = dc.time_step(k)[0]
                prog.AddLinearConstraint(du - lim.tension_rate * h <= 0)
                prog.AddLinearConstraint(-du - lim.tension_rate * h <= 0)
        s0, s1 = (model.s_end, 0.0) if stow else (0.0, model.s_end)
        prog.AddBoundingBoxConstraint([s0, 0.0], [s0, 0.0], dc.initial_state())
        prog.AddBoundingBoxConstraint([s1, end_lo], [s1, end_hi], dc.final_state())
        for name, q, sign, bound in constraints:
            g = _knot_constraint(model, q, sign)
            gm = _midpoint_constraint(model, q, sign)
            for k in range(knots):
                prog.AddConstraint(g, [-np.inf], [bound - backoff[name]], np.r_[dc.state(k), dc.input(k)], description=name)
            for k in range(knots - 1):
                prog.AddConstraint(gm, [-np.inf], [bound - backoff[name]], _interval(dc, k), description=f"{name}_mid")
        gm = _midpoint_constraint(model, None, -1.0 if stow else 1.0)
        for k in range(knots - 1):
            prog.AddConstraint(gm, [-np.inf], [0.0], _interval(dc, k), description="direction_mid")
        prog.AddLinearCost(np.ones(knots - 1), 0.0, np.concatenate([dc.time_step(k) for k in range(knots - 1)]))
        if guess is None:
            T0 = 2.0 * model.s_end / (0.5 * lim.reel_speed / float(np.max(np.abs(model.table.dell))))
            ts = np.linspace(0.0, T0, knots)
            ss = s0 + (s1 - s0) * (3 * (ts / T0) ** 2 - 2 * (ts / T0) ** 3)
            sds = (s1 - s0) * 6 * (ts / T0 - (ts / T0) ** 2) / T0
            xs = np.vstack([ss, sds])
            us = np.array([[model.equilibrium_tension(si) for si in ss]])
            dc.SetInitialTrajectory(PiecewisePolynomial.FirstOrderHold(ts, us), PiecewisePolynomial.FirstOrderHold(ts, xs))
        else:
            dc.SetInitialTrajectory(guess.tension, guess.state)
        what = f"DirectCollocation, {'stow' if stow else 'deploy'}, {knots} knots" + (f", round {rounds}" if rounds > 1 else "")
        with progress.current().stage(what, unit="evaluation") as st:
            solved = solve(prog, cfg.solver if solver is None else solver, on_evaluation=lambda _x, st=st: st.advance())
            st.note = solved.status
        if not solved.success:
            raise SolveError(f"DirectCollocation ({solved.solver}) did not converge: {solved.status}")
        result = solved.result
        state, tension = dc.ReconstructStateTrajectory(result), dc.ReconstructInputTrajectory(result)
        duration = float(tension.end_time() - tension.start_time())
        viol = _dense_violation(model, lim, stow, state, tension, duration, cfg.dense_check_samples)
        guess = Profile(duration, state, tension, solved.solver, solved.status, True, 0.0, knots, rounds, viol, lim, stow)
        over = {k: v for k, v in viol.items() if k in backoff and v > cfg.tolerance * bounds[k]}
        if not over:
            break
        for k, v in over.items():
            backoff[k] += 1.5 * v
    guess.solve_time = time.perf_counter() - wall0
    return guess


def _interval(dc: DirectCollocation, k: int) -> np.ndarray:
    return np.r_[dc.state(k), dc.input(k), dc.state(k + 1), dc.input(k + 1), dc.time_step(k)]



def with_limits(lim: Limits, **kw) -> Limits:
    return replace(lim, **kw)
