"""A single clamped tube: the lightest one with f1 >= f_min, in closed form and by SNOPT on the rigid-element model (a
problem with a known optimum, for the SQP's test)."""

from __future__ import annotations

import math
import time

import numpy as np

from tsdtm_drake.config import Material
from tsdtm_drake.optimize.design.sizing import GroupSizing, affine_structure, eigen
from tsdtm_drake.optimize.design.sqp import ad_evaluator
from tsdtm_drake.optimize.snopt import solve_counted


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

    prog.AddConstraint(ad_evaluator(con), [0.0], [np.inf], z)
    prog.SetInitialGuess(z, [1.0])
    t0 = time.perf_counter()
    result, its = solve_counted(prog)
    od = float(result.GetSolution(z)[0]) * od0
    return od, f1(od)[0], {"info": int(result.get_solver_details().info), "iterations": its, "time_s": time.perf_counter() - t0}


