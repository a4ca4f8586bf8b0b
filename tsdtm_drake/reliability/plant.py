"""One sample's deployment Diagram, rebuilt from the design and the sample's inputs (no pydrake object crosses a process).

The sample's global inputs change the DeploymentConfig (spring torque and its relaxation, viscous friction, cable EA,
motor torque, pawl stiffness, the thermal case); its per-hinge and per-cable inputs and the faults go into the
friction system (deployment/friction.py: Coulomb pin friction, the spring-torque error, capstan loss at the pulleys)
and the supervisor (each latch's engagement window; a latch that never engages), through
deployment.run.build_deployment's hooks. The plant itself is data/reliability.json's `plants` entry (`plant_options`):
deployment.json's plant ('full'), or one with the latch model, cable model, coarse step and lock-up window it names.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tsdtm_drake.config import load_reliability
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import equilibrium_tension, unit_cable_length
from tsdtm_drake.deployment.friction import FrictionParams, add_friction
from tsdtm_drake.deployment.result import Deployment
from tsdtm_drake.deployment.run import build_deployment
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.reliability.geometry import sample_mechanism
from tsdtm_drake.reliability.inputs import Sample, case_factors


def stroke_fraction_s(mech: Mechanism, x: float, tol: float = 1e-9) -> float:
    """The deployment fraction s at which the unit's cable has reeled x of its stroke (bisection on the closed-loop
    cable length, which falls monotonically from stowed to deployed)."""
    l0, l1 = unit_cable_length(mech, mech.unit.config(0.0)), unit_cable_length(mech, mech.unit.config(1.0))
    target = l0 - x * (l0 - l1)
    a, b = 0.0, 1.0
    while b - a > tol:
        m = 0.5 * (a + b)
        a, b = (m, b) if unit_cable_length(mech, mech.unit.config(m)) > target else (a, m)
    return 0.5 * (a + b)


def plant_options(plant: str | None = None, data: dict | None = None) -> dict:
    """data/reliability.json's `plants` entry `plant` (None: study.plant): latch_model, cable_force, time_step_s, window
    where it changes data/deployment.json's."""
    d = load_reliability() if data is None else data
    name = d["study"]["plant"] if plant is None else plant
    plants = {k: v for k, v in d["plants"].items() if not k.startswith("_")}
    if name not in plants:
        raise InputError("--plant", f"must be one of {', '.join(plants)}, got {name!r}")
    return {k: v for k, v in plants[name].items() if not k.startswith("_")}


def sample_config(mech: Mechanism, sample: Sample, base: DeploymentConfig | None = None, data: dict | None = None,
                  plant: str | None = None) -> DeploymentConfig:
    """The deployment configuration of a sample: the plant (`plant_options`), the per-ring inputs and the case on
    data/deployment.json."""
    cfg = DeploymentConfig.load() if base is None else base
    opts = plant_options(plant, data)
    if "latch_model" in opts:
        cfg = cfg.with_latch(opts["latch_model"])
    if "cable_force" in opts:
        cfg = replace(cfg, cable=replace(cfg.cable, force_model=opts["cable_force"]))
    if "window" in opts:
        cfg = cfg.with_window(opts["window"])
    f = case_factors(sample.case, data)
    v = sample.inputs
    sp = cfg.springs
    springs = replace(sp, torque_at_lock=sp.torque_at_lock * (1.0 - v["spring_relaxation"]) * f["spring"],
                      damping=sp.damping * v["pin_viscous_factor"] * f["viscous"])
    cfg = replace(cfg, springs=springs, cable=replace(cfg.cable, axial_stiffness=cfg.cable.axial_stiffness * v["cable_stiffness_factor"]),
                  latch=replace(cfg.latch, pawl_stiffness=cfg.latch.pawl_stiffness * v["latch_stiffness_factor"]))
    torque = cfg.winch.torque_limit * v["motor_torque_factor"]
    stall = sample.fault("motor-stall")
    if stall is not None:  # the capability that holds the springs at X of the stroke, on every cable
        torque = cfg.winch.reel_radius * mech.n_units * equilibrium_tension(mech, cfg, stroke_fraction_s(mech, stall[0]))
    return replace(cfg, winch=replace(cfg.winch, torque_limit=torque))


def friction_params(sample: Sample, cfg: DeploymentConfig, n_hinges: int, n_cables: int, pulleys: int,
                    data: dict | None = None, regularisation: float = 1.0) -> FrictionParams:
    """The friction system's parameters of a sample (regularisation: a factor on both regularisations, for convergence
    checks)."""
    d = load_reliability() if data is None else data
    f = case_factors(sample.case, d)
    coulomb = sample.values("pin_coulomb_Nm") * f["coulomb"]
    delta = sample.values("spring_torque_factor") - 1.0
    broken = sample.fault("spring-broken")
    if broken is not None:
        delta[broken[1]] = -1.0
    mu = np.repeat(sample.values("pulley_mu")[:, None], pulleys, axis=1)
    snag = sample.fault("pulley-snag")
    if snag is not None:
        mu[snag[1]] *= snag[0]
    reg = d["regularisation"]
    return FrictionParams(np.broadcast_to(coulomb, (n_hinges,)).copy(), np.broadcast_to(delta, (n_hinges,)).copy(), mu,
                          regularisation * float(reg["omega_reg_rad_s"]), regularisation * float(reg["slip_reg_m_s"]),
                          cfg.springs.stiffness, cfg.springs.free_angle)


def build_sample(mech: Mechanism, sample: Sample, base: DeploymentConfig | None = None, meshcat=None, visual_radius: float = 0.0,
                 friction: bool = True, regularisation: float = 1.0, data: dict | None = None, plant: str | None = None,
                 time_step: float | None = None) -> Deployment:
    """The Diagram of one sample, from stowed. friction False leaves the friction system out (the nominal plant).
    `time_step` (the coarse step with the window) overrides the plant's. The mechanism is rebuilt with the sample's pin
    errors (reliability/geometry.py) where it has any."""
    mech = sample_mechanism(mech, sample, data)
    cfg = sample_config(mech, sample, base, data, plant)
    if time_step is None:
        time_step = plant_options(plant, data).get("time_step_s")
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    pulleys = len(mech.unit.topo["cable"]["path"]) - 2
    hook = add_friction(friction_params(sample, cfg, n_h, mech.n_units, pulleys, data, regularisation)) if friction else None
    engages = np.ones(n_h, dtype=bool)
    failed = sample.fault("latch-fails")
    if failed is not None:
        engages[failed[1]] = False
    window = np.broadcast_to(sample.values("latch_window_rad"), (n_h,))
    return build_deployment(mech, cfg, meshcat=meshcat, visual_radius=visual_radius, extra_forces=hook, engage_angle=window,
                            engages=engages, time_step=time_step)
