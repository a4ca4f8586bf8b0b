"""The deployment path: with shared collars the ring has mobility 1, so every state of the deployment is one
point of the closed-loop geometry, named here by the largest chord-hinge fold. The chord hinges, their folds
and exact fold rates along it, and the configuration at a given fold (the deployment plan's latch watch length,
the reduced model's path coordinate and the full-coordinate problem all stand on these)."""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np

from tsdtm_drake.errors import SolveError
from tsdtm_drake.model.linkage import UnitConfig, UnitRates
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.hinges import Hinge, fold_angles_from_geometry, fold_rates_from_geometry, hinges


def path_unit(mech: Mechanism) -> Mechanism:
    """The single unit cut from the ring (same linkage): the folds are relative angles within a unit, and posing
    one unit instead of the whole ring makes each fold evaluation ~13x cheaper for 12 units."""
    return mech if mech.n_units == 1 else _cut_unit(mech.spec)


@lru_cache(maxsize=8)
def _cut_unit(spec) -> Mechanism:
    return Mechanism(replace(spec, units=1, ring_units=spec.units))


def unit_hinges(mech: Mechanism) -> list[Hinge]:
    """Every chord hinge of the ring: each carries a spring and a latch."""
    return hinges(mech, mech.unit.topo["chord_hinges"]["nodes"])


def path_hinges(mech: Mechanism) -> list[Hinge]:
    """Unit 0's chord hinges (every unit moves alike on the mobility-1 path)."""
    return [h for h in unit_hinges(mech) if h.unit == 0]


def fold_and_rate(mech: Mechanism, cfg: UnitConfig, rates: UnitRates, hs: list[Hinge]) -> tuple[np.ndarray, np.ndarray]:
    """Fold angle of each hinge (rad) and its exact d delta/d theta: the hinge helpers on the bodies' poses and their
    exact rates (Mechanism.body_velocities). `mech` is best the path_unit."""
    return fold_angles_from_geometry(mech, mech.poses(cfg), hs), fold_rates_from_geometry(mech, mech.body_velocities(cfg, rates), hs)


def solve_fold(mech: Mechanism, delta: float, guess: float | None = None, first_order: bool = False,
               stowed_theta: float | None = None) -> tuple[UnitConfig, UnitRates]:
    """Configuration (and its rates) at which the largest chord-hinge fold is delta: Newton on delta^2 (linear in
    theta at the toggle, where delta ~ sqrt(theta_d - theta)) with the exact d delta/d theta, inside a bracket.
    `first_order`: on the unit's closure to first order in its pin errors (UnitLinkage.first_order); `stowed_theta`:
    the bracket's stowed end in place of the unit's."""
    unit, one = mech.unit, path_unit(mech)
    hs = path_hinges(one)
    a, b = unit.stowed_theta if stowed_theta is None else stowed_theta, unit.deployed_theta  # fold above delta at a, zero at b
    th = guess if guess is not None and a <= guess < b else 0.5 * (a + b)
    for _ in range(60):
        cfg = unit.first_order(th) if first_order else unit.solve(th)
        rates = unit.tangent(cfg)
        f, r = fold_and_rate(one, cfg, rates, hs)
        k = int(np.argmax(f))
        if abs(f[k] - delta) < 1e-10:  # the closure solve holds poses to ~1e-11 m
            return cfg, rates
        g = f[k] ** 2 - delta**2
        a, b = (th, b) if g > 0 else (a, th)
        step = -g / (2 * f[k] * r[k])
        th = th + step if a < th + step < b else 0.5 * (a + b)
    raise SolveError(f"could not find the scissor angle for fold {math.degrees(delta):.4f} deg")


def stowed_fold(mech: Mechanism) -> float:
    cfg = mech.unit.solve(mech.unit.stowed_theta)
    one = path_unit(mech)
    return float(np.max(fold_and_rate(one, cfg, mech.unit.tangent(cfg), path_hinges(one))[0]))
