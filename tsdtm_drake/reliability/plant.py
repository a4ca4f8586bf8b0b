"""One sample's deployment Diagram, rebuilt from the design and the sample's inputs (no pydrake object crosses a process).

The sample's global inputs change the DeploymentConfig (spring torque and its relaxation, viscous friction, cable EA,
motor torque, pawl stiffness, the thermal case); its per-hinge and per-cable inputs and the faults go into the
friction system (deployment/friction.py: Coulomb pin friction, the spring-torque error, capstan loss at the pulleys
and along the cables' routing to the winch, deployment/routing.py)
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
from tsdtm_drake.deployment.profile import speed_profile
from tsdtm_drake.deployment.result import Deployment
from tsdtm_drake.deployment.routing import CableRouting, ring_routing
from tsdtm_drake.deployment.run import build_deployment
from tsdtm_drake.deployment.sizing import for_design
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
    """The deployment configuration of a sample, in one construction on data/deployment.json's: the plant's models
    (`plant_options`) and the sample's per-ring inputs and case."""
    cfg = DeploymentConfig.load() if base is None else base
    opts = plant_options(plant, data)
    f = case_factors(sample.case, data)
    v = sample.inputs
    sp, ca, la, wi = cfg.springs, cfg.cable, cfg.latch, cfg.winch
    springs = replace(sp, torque_at_lock=sp.torque_at_lock * (1.0 - v["spring_relaxation"]) * f["spring"],
                      damping=sp.damping * v["pin_viscous_factor"] * f["viscous"])
    torque = wi.torque_limit * v["motor_torque_factor"]
    stall = sample.fault("motor-stall")
    if stall is not None:  # the capability that holds the sample's springs at X of the stroke, on every cable
        torque = wi.reel_radius * mech.n_units * equilibrium_tension(mech, replace(cfg, springs=springs), stroke_fraction_s(mech, stall[0]))
    return replace(cfg, springs=springs,
                   cable=replace(ca, force_model=opts.get("cable_force", ca.force_model),
                                 axial_stiffness=ca.axial_stiffness * v["cable_stiffness_factor"]),
                   latch=replace(la, model=opts.get("latch_model", la.model), pawl_stiffness=la.pawl_stiffness * v["latch_stiffness_factor"]),
                   window=replace(cfg.window, enabled=bool(opts["window"])) if "window" in opts else cfg.window,
                   winch=replace(wi, torque_limit=torque))


def latch_windows(sample: Sample, latch, n_hinges: int) -> np.ndarray:
    """Each latch's engagement window: the sample's latch_window_rad scatters the weld's engage_angle (its mean in
    data/reliability.json), taken relative to the window the sample's latch model engages within (LatchConfig.engage_window:
    the weld's engage_angle itself, the compliant pawl's compliant_engage_angle, 0 at its stop)."""
    scale = latch.engage_window / latch.engage_angle if latch.engage_angle > 0 else 0.0
    return np.broadcast_to(sample.values("latch_window_rad") * scale, (n_hinges,))


def cable_routing(mech: Mechanism, data: dict | None = None) -> tuple[CableRouting, ...]:
    """Each unit's cable routing to the winch (deployment/routing.py, data/reliability.json `routing`)."""
    d = load_reliability() if data is None else data
    return ring_routing([mech.unit_frame(i, mech.spec.chord)[0] for i in range(mech.n_units)], d["routing"])[1]


def friction_params(sample: Sample, cfg: DeploymentConfig, n_hinges: int, n_cables: int, pulleys: int,
                    data: dict | None = None, regularisation: float = 1.0, routing: tuple[CableRouting, ...] = ()) -> FrictionParams:
    """The friction system's parameters of a sample (regularisation: a factor on both regularisations, for convergence
    checks; routing: the cables' routing, `cable_routing`, whose guides carry the sample's guide_mu and the pulley-snag
    fault; none: no routing friction)."""
    d = load_reliability() if data is None else data
    f = case_factors(sample.case, d)
    coulomb = sample.values("pin_coulomb_Nm") * f["coulomb"]
    delta = sample.values("spring_torque_factor") - 1.0
    broken = sample.fault("spring-broken")
    if broken is not None:
        delta[broken[1]] = -1.0
    mu = np.repeat(sample.values("pulley_mu")[:, None], pulleys, axis=1)
    guide_mu = sample.values("guide_mu").copy()
    snag = sample.fault("pulley-snag")
    if snag is not None:
        guide_mu[snag[1]] *= snag[0]  # the snagged guide, for every cable passing it
    reg = d["regularisation"]
    return FrictionParams(np.broadcast_to(coulomb, (n_hinges,)).copy(), np.broadcast_to(delta, (n_hinges,)).copy(), mu,
                          regularisation * float(reg["omega_reg_rad_s"]), regularisation * float(reg["slip_reg_m_s"]),
                          cfg.springs.stiffness, cfg.springs.free_angle, guide_mu, tuple(routing))


def build_sample(mech: Mechanism, sample: Sample, base: DeploymentConfig | None = None, meshcat=None, visual_radius: float = 0.0,
                 friction: bool = True, regularisation: float = 1.0, data: dict | None = None, plant: str | None = None,
                 time_step: float | None = None) -> Deployment:
    """The Diagram of one sample, from stowed. friction False leaves the friction system out (the nominal plant).
    `time_step` (the coarse step with the window) overrides the plant's. The mechanism is rebuilt with the sample's pin
    errors (reliability/geometry.py) where it has any; the reel follows the design's speed profile (the winch's program
    is the design's: it does not know a sample's offsets, and the lock-up approach's fold rate at the dead centre is
    not smooth in them)."""
    nominal = mech
    mech = sample_mechanism(mech, sample, data)
    cfg = sample_config(mech, sample, base, data, plant)
    design_cfg = for_design(nominal, cfg)
    profile = speed_profile(nominal, design_cfg, design_cfg.sequence.speed)
    if time_step is None:
        time_step = plant_options(plant, data).get("time_step_s")
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    pulleys = len(mech.unit.topo["cable"]["path"]) - 2
    fp = friction_params(sample, cfg, n_h, mech.n_units, pulleys, data, regularisation, cable_routing(mech, data)) if friction else None
    hook = add_friction(fp) if friction else None
    engages = np.ones(n_h, dtype=bool)
    failed = sample.fault("latch-fails")
    if failed is not None:
        engages[failed[1]] = False
    window = latch_windows(sample, cfg.latch, n_h)
    return build_deployment(mech, cfg, meshcat=meshcat, visual_radius=visual_radius, extra_forces=hook, engage_angle=window,
                            engages=engages, time_step=time_step, profile=profile)
