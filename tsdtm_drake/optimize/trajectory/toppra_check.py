"""TOPP-RA on the same path and limits: the independent check of the DirectCollocation minimum time.

The path is fixed, so time-optimal parameterisation is a classical problem with a global optimum. toppra
(PyPI) solves it on the identity path s -> s with one SecondOrderConstraint w = [T, tau] (per-cable tension
and motor torque, both linear in s'' and s'^2 on the reduced model) and velocity limits that vary along s
(reel speed, optional post speed, the lock-up speed at the last gridpoint), Collocation discretisation.
The hinge damping c(s) s' is not of TOPP-RA's form, so it enters as a custom term c(s) s'_prev(s) from the
previous iterate, repeated until the time settles (a fixed point: the converged profile satisfies the exact
dynamics); likewise the speed loop's droop, which makes the motor's speed command r^2 N T / K faster than the reel
(ReducedModel.command_speed): the reel-speed limit along s is lowered by the previous iterate's droop. Drake's
Toppra does not fit here: its torque limits bound the tree's inverse dynamics, which has no closure-force term.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from tsdtm_drake.errors import SolveError
from tsdtm_drake.optimize.trajectory.collocation import Limits
from tsdtm_drake.optimize.trajectory.config import trajopt_config
from tsdtm_drake.optimize.trajectory.reduced import ReducedModel


@dataclass
class ToppraResult:
    duration: float
    s: np.ndarray  # gridpoints
    sd: np.ndarray
    iterations: int  # damping fixed-point iterations
    solve_time: float


def toppra_min_time(model: ReducedModel, lim: Limits, gridpoints: int | None = None) -> ToppraResult:
    """Minimum deployment time from stowed at rest to lock-up at the lock-up speed (deploy direction)."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("WARNING")
    cfg = trajopt_config().toppra
    n = int(cfg.gridpoints if gridpoints is None else gridpoints)
    w = model.hardware["winch"]
    r, mref, N = w["reel_radius_m"], w["inertia_kgm2"] / w["reel_radius_m"] ** 2, model.cables
    path = ta.SplineInterpolator([0.0, model.s_end], np.array([[0.0], [model.s_end]]))
    grid = np.linspace(0.0, model.s_end, n + 1)
    wall0 = time.perf_counter()
    damping = np.zeros_like(grid)  # c(s) s'_prev(s), N m
    droop = np.zeros_like(grid)  # r^2 N T_prev(s) / K, m/s
    memo: dict[float, tuple[float, ...]] = {}

    def fits(s: float) -> tuple[float, ...]:
        """m, m', V', l', l'' at s: the fixed point asks for the same gridpoints every round (most of its cost)."""
        if s not in memo:
            memo[s] = (model.m(s), model.dm(s), model.dV(s), model.dell(s), model.d2ell(s))
        return memo[s]

    def inv_dyn(q, qd, qdd):
        s = min(max(float(q[0]), 0.0), model.s_end)
        sd2, sdd = float(qd[0]) ** 2, float(qdd[0])
        m, dm, dV, dell, d2ell = fits(s)
        T = (m * sdd + 0.5 * dm * sd2 + dV) / (-N * dell)
        tau = r * N * T + r * mref * (-d2ell * sd2 - dell * sdd)
        return np.array([T, tau])

    def custom(_path, s):
        d = float(np.interp(s, grid, damping)) / (-N * fits(min(max(float(s), 0.0), model.s_end))[3])
        return np.array([d, r * N * d])

    F = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    g = np.array([lim.max_tension, -lim.min_tension, lim.motor_torque, lim.motor_torque])

    def vlim(s):
        s = float(np.atleast_1d(s)[0])
        hi = (lim.reel_speed - float(np.interp(s, grid, droop))) / max(-float(fits(min(max(s, 0.0), model.s_end))[3]), 1e-12)
        if lim.max_post_speed is not None:
            hi = min(hi, lim.max_post_speed / max(float(model.post(s)), 1e-12))
        if s >= model.s_end * (1 - 1e-12):
            hi = min(hi, lim.lockup_speed)
        return np.array([[0.0, hi]])

    c_grid = np.array([model.c(s) for s in grid])
    sd_end = float(vlim(model.s_end)[0, 1])
    prev, it = np.inf, 0
    while it < cfg.damping_iterations:
        it += 1
        pc = constraint.SecondOrderConstraint(inv_dyn, lambda q: F, lambda q: g, dof=1, custom_term=custom,
                                              discretization_scheme=constraint.DiscretizationType.Collocation)
        vc = constraint.JointVelocityConstraintVarying(vlim)
        inst = algo.TOPPRA([vc, pc], path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
        _, sd, _ = inst.compute_parameterization(0.0, sd_end)
        if sd is None:
            raise SolveError("TOPP-RA found no feasible parameterisation for these limits")
        duration = float(np.sum(2.0 * np.diff(grid) / (sd[1:] + sd[:-1])))
        damping = c_grid * sd
        sdd = np.gradient(sd**2, grid) / 2.0  # d(s'^2/2)/ds
        m, dm, dV, dell = (np.array([fits(float(a))[k] for a in grid]) for k in range(4))
        tension = (m * sdd + 0.5 * dm * sd * sd + dV + damping) / (-N * dell)  # ReducedModel.tension on the grid
        droop = model.droop * np.maximum(tension, 0.0)
        if abs(duration - prev) < 1e-6 * duration:
            break
        prev = duration
    return ToppraResult(duration, grid, sd, it, time.perf_counter() - wall0)
