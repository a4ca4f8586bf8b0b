"""The design SQP's KKT quantities at a solution, from Drake's dual solution, and the member forces' central differences
(shared by the SQP, design and families' tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Kkt:
    z: np.ndarray  # the re-solved point, scaled
    resid: np.ndarray  # stationarity residual of the Lagrangian
    g: np.ndarray  # nonlinear constraint values (>= 0 feasible)
    lam: np.ndarray  # their multipliers
    mu: np.ndarray  # the bounds' multipliers
    lin_rows: np.ndarray  # linear constraint rows (<= 0 feasible)
    nus: np.ndarray  # their multipliers
    pi: float  # SNOPT's multiplier scale max(1, |pi|)


def resolve_kkt(d, problem, v: np.ndarray, lo: np.ndarray, hi: np.ndarray, geometry: bool, mass: float) -> Kkt:
    """Re-solve the SQP subproblem at `v` (its optimum: SNOPT stops at once, at the same point) and return its KKT terms."""
    from tsdtm_drake.optimize.design.sqp import Evaluator, snopt_options, sqp_program
    from tsdtm_drake.optimize.snopt import solve_counted

    scale = np.abs(v)
    sp = sqp_program(d, problem, v, lo, hi, scale, Evaluator(d, scale, geometry), mass)
    result, _ = solve_counted(sp.prog, snopt_options(d.config.snopt))
    assert result.is_success()
    z = result.GetSolution(sp.z)
    assert np.abs(z * scale - v).max() <= 1e-6 * np.abs(v).max()  # the same optimum
    _, grad_f = sp.cost(z)
    g, jac = sp.con(z)
    lam, mu = result.GetDualSolution(sp.constraints), result.GetDualSolution(sp.bounds)
    resid = grad_f - jac.T @ lam - mu
    lin_rows, nus = [], []
    for b in sp.linear:
        nu = result.GetDualSolution(b)
        a = b.evaluator().GetDenseA()
        idx = [sp.prog.FindDecisionVariableIndex(x) for x in b.variables()]
        resid[idx] -= a.T @ nu
        lin_rows.append(float((a @ z[idx])[0]))
        nus.append(float(nu[0]))
    pi = max(1.0, float(np.abs(np.r_[lam, mu, nus]).max()))
    return Kkt(z, resid, g, lam, mu, np.array(lin_rows), np.array(nus), pi)


def member_force_differences(d, v: np.ndarray, rel: float = 1e-4) -> np.ndarray:
    """Central differences of d.member_forces in each sizing variable (v[2:]; the geometry columns left 0), step rel |v_j|."""
    num = np.zeros((len(d.member_forces(v)), len(v)))
    for j in range(2, len(v)):
        h = rel * abs(v[j])
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        num[:, j] = (d.member_forces(vp) - d.member_forces(vm)) / (2 * h)
    return num


def assert_margin_gradients(d, v: np.ndarray, columns) -> None:
    """The buckling margins' exact Jacobian columns (d_euler, d_shell) against central differences, step 1e-5 |v_j|, with
    the member forces linearised at v."""
    d.update_loads(v, geometry_grad=False)
    r = d.responses(v, geometry_grad=False)
    for j in columns:
        h = 1e-5 * abs(v[j])
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        rp, rm = d.responses(vp, with_grad=False), d.responses(vm, with_grad=False)
        for key, dkey in (("euler_margin", "d_euler"), ("shell_margin", "d_shell")):
            fd = (getattr(rp, key) - getattr(rm, key)) / (2 * h)
            assert np.allclose(getattr(r, dkey)[:, j], fd, rtol=1e-5, atol=1e-6 * np.abs(getattr(r, dkey)).max())


def assert_eigen_gradients(d, v: np.ndarray, modes: int = 3, rel: float = 1e-3, tol: float = 1e-4) -> None:
    """The sizing's eigenvalue gradients (phi^T (dK - lambda dM) phi on the optimiser's affine model) against central
    differences of the eigenvalues in each sizing variable, step `rel` of the variable: agreement to `tol` of the
    largest gradient (the differences' truncation error ~ rel^2)."""
    from tsdtm_drake.optimize.design.sizing import eigen

    am = d.geometry(v[0], v[1]).model
    sz = d.sizing(v)
    e = eigen(am, sz, modes)
    x, num = sz.x, np.zeros_like(e.grad)
    for j in range(len(x)):
        h = rel * x[j]
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        num[:, j] = (eigen(am, sz.with_x(xp), modes).lam - eigen(am, sz.with_x(xm), modes).lam) / (2 * h)
    assert np.abs(num - e.grad).max() / np.abs(e.grad).max() < tol


def assert_mass_gradients(d, v: np.ndarray, rel: float = 1e-4) -> None:
    """The mass's gradient in each sizing variable against central differences, step `rel` of the variable (the mass is
    affine in rho A, so the differences are exact to round-off: 1e-7)."""
    import pytest

    d_mass = d.responses(v, geometry_grad=False).d_mass
    for j in range(2, len(v)):
        h = rel * abs(v[j])
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        dm = (d.responses(vp, with_grad=False).mass - d.responses(vm, with_grad=False).mass) / (2 * h)
        assert dm == pytest.approx(d_mass[j], rel=1e-7)
