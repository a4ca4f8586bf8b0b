"""The deployment configuration of one design: the unit's own hinge springs (DeploymentConfig.for_unit) and, where its
topology gives sizing rules, the knee springs and the winch sized to the design (docs/single_ring.md, "Sizing").

Both rules stand on the quasi-static cable tension at lock, by virtual work on the closed loop (loop.springs_along_cable
at loop.closed_loop(mech, 1.0): the topology's `cable.lock_fold_deg` for a cable whose length is stationary at the dead
centre). That tension is linear in the springs' torque at lock (k = torque_at_lock / free angle), so:

* `chord_hinges.spring_sizing.lock_tension_N` T*: the torque at lock is scaled until the tension at lock is T*
  (tau = tau_data T* / T(tau_data));
* `winch_sizing.lock_tension_fraction` f: the winch's stall line pull (torque_limit / reel_radius) is the cables' count
  times the tension at lock over f, so each cable's share of the stall pull is T_lock / f; its speed loop's gain is
  scaled with its torque, so it droops as the data's winch does at the same fraction of its stall torque (a
  proportional loop of the data's gain, 500 N m s, stood still under the 12 cables' 416 N m at the 42 mm/s the
  12-bay ring's profile commands at lock-up).

A topology without them (the TSDTM's) keeps the data's springs and winch."""

from __future__ import annotations

from dataclasses import replace

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.loop import closed_loop, require_cable, springs_along_cable
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism


def lock_tension(mech: Mechanism, cfg: DeploymentConfig) -> float:
    """Quasi-static tension per cable at lock that holds the hinge springs (N), by virtual work (module docstring)."""
    return springs_along_cable(mech, cfg, *closed_loop(mech, 1.0))[0]


def _positive(topo: dict, key: str, rule: dict, name: str) -> float:
    v = rule.get(name)
    if not isinstance(v, int | float) or isinstance(v, bool) or not v > 0:
        raise InputError(f"{topo['name']}:{key}.{name}", f"must be a number > 0, got {v!r}")
    return float(v)


def for_design(mech: Mechanism, cfg: DeploymentConfig) -> DeploymentConfig:
    """`cfg` with the unit's own hinge springs and, where the topology has the rules, the springs and the winch sized to
    this design (module docstring). Idempotent: the springs are taken from the topology each time."""
    topo = mech.unit.topo
    cfg = cfg.for_unit(topo)
    if "spring_sizing" in topo.get("chord_hinges", {}) or "winch_sizing" in topo:
        require_cable(mech)  # the rules stand on the cable: a topology without one is refused (InputError), not sized
    rule = topo.get("chord_hinges", {}).get("spring_sizing")
    if rule is not None:
        target = _positive(topo, "chord_hinges.spring_sizing", rule, "lock_tension_N")
        scale = target / lock_tension(mech, cfg)
        cfg = replace(cfg, springs=replace(cfg.springs, torque_at_lock=cfg.springs.torque_at_lock * scale))
    rule = topo.get("winch_sizing")
    if rule is not None:
        fraction = _positive(topo, "winch_sizing", rule, "lock_tension_fraction")
        pull = mech.n_units * lock_tension(mech, cfg) / fraction
        scale = pull * cfg.winch.reel_radius / cfg.winch.torque_limit
        # the speed loop with it: the same droop at the same fraction of the stall torque as the data's winch
        cfg = replace(cfg, winch=replace(cfg.winch, torque_limit=cfg.winch.torque_limit * scale,
                                         speed_gain=cfg.winch.speed_gain * scale))
    return cfg
