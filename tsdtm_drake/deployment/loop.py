"""The closed loop seen along the deployment cable: one unit's cable path length and its exact rate, the closed-loop
configuration at a deployment fraction (the dead centre approached DEAD_CENTRE_OFFSET short of it), the hinge springs'
balance and the folds' rates per metre of cable there, and the kinetic energy of the closed-loop motion from the
mechanism's bodies (no plant). The plan (diagram.py), the reel profile (profile.py) and the plant step (step.py) stand
on these; all from exact derivatives of the closure solve (UnitLinkage.tangent)."""

from __future__ import annotations

import math

import numpy as np

from tsdtm_drake.deployment.cable_path import path_positions, path_rates
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.path import path_hinges, solve_fold
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.linkage import UnitConfig, UnitRates
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.hinges import fold_angles_from_geometry, fold_rates_from_geometry

DEAD_CENTRE_OFFSET = 1e-10  # rad of scissor angle


def require_cable(mech: Mechanism) -> None:
    """Refuse (InputError naming --unit) a topology without a deployment cable or chord hinges."""
    if "cable" not in mech.unit.topo or "chord_hinges" not in mech.unit.topo:
        raise InputError("unit", f"topology '{mech.spec.topology}' defines no deployment cable or chord hinges")


def _cable_runs(mech: Mechanism, cfg: UnitConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    pts = path_positions(mech, cfg)
    return list(zip(pts[:-1], pts[1:], strict=True))


def unit_cable_length(mech: Mechanism, cfg: UnitConfig) -> float:
    """Geometric length of one unit's cable path (in the unit plane), m."""
    return float(sum(np.linalg.norm(b - a) for a, b in _cable_runs(mech, cfg)))


def unit_cable_rate(mech: Mechanism, cfg: UnitConfig, rates: UnitRates) -> float:
    """d(cable length)/dtheta from the exact node and pose rates."""
    pr = path_rates(mech, cfg, rates)
    out = 0.0
    for (a, b), (ra, rb) in zip(_cable_runs(mech, cfg), zip(pr[:-1], pr[1:], strict=True), strict=True):
        u = (b - a) / np.linalg.norm(b - a)
        out += float(u @ (rb - ra))
    return out


def closed_loop(mech: Mechanism, s: float) -> tuple[UnitConfig, UnitRates]:
    """Configuration and exact tangent at deployment fraction s (s = 1: DEAD_CENTRE_OFFSET short of the dead centre, or
    at the topology's `cable.lock_fold_deg` for a cable whose length is stationary at the dead centre)."""
    lock = mech.unit.topo["cable"].get("lock_fold_deg") if s >= 1 else None
    if lock is not None:
        return solve_fold(mech, math.radians(lock))
    ucfg = mech.unit.config(s) if s < 1 else mech.unit.solve(mech.unit.deployed_theta - DEAD_CENTRE_OFFSET)
    return ucfg, mech.unit.tangent(ucfg)


def springs_along_cable(mech: Mechanism, cfg: DeploymentConfig, ucfg: UnitConfig, rates: UnitRates) -> tuple[float, np.ndarray, float]:
    """At one closed-loop pose: unit 0's spring balance along its cable, sum k (free - fold) dfold/dtheta / (dl/dtheta)
    (N), the folds' rates per m of cable, and dl/dtheta (the exact tangent of the closure solve)."""
    unit0 = path_hinges(mech)
    folds = fold_angles_from_geometry(mech, mech.poses(ucfg), unit0)
    dfold = fold_rates_from_geometry(mech, mech.body_velocities(ucfg, rates), unit0)
    dl = unit_cable_rate(mech, ucfg, rates)
    return float(np.sum(cfg.springs.stiffness * (cfg.springs.free_angle - folds) * dfold)) / dl, dfold / dl, dl


def two_kinetic_energy(mech: Mechanism, ucfg: UnitConfig, rates: UnitRates) -> float:
    """v^T M v of the closed-loop motion per unit scissor-angle rate, summed over the mechanism's bodies, from their mass
    properties and exact velocities (no plant; the plant's spatial inertias give the same to rounding, tests/test_step.py)."""
    poses, vels = mech.poses(ucfg), mech.body_velocities(ucfg, rates)
    two_ke = 0.0
    for name, body in mech.bodies.items():
        R, (w, v) = poses[name].R, vels[name]
        c = R @ body.com  # body origin to centre of mass, world
        v_c = v + np.cross(w, c)
        two_ke += body.mass * float(v_c @ v_c) + float(w @ (R @ body.inertia @ R.T) @ w)
    return two_ke


def mass_along_cable(mech: Mechanism, s: float = 1.0) -> float:
    """The structure's mass seen by one cable at deployment fraction s (kg): 2 KE / (dl/dt)^2 / units along the closed-loop
    motion (all cables move together)."""
    ucfg, rates = closed_loop(mech, s)
    return two_kinetic_energy(mech, ucfg, rates) / unit_cable_rate(mech, ucfg, rates) ** 2 / mech.n_units
