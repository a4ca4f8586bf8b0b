"""Deployment hardware and simulation settings (tsdtm_drake/data/deployment.json) as one frozen value.

Loaded once (`DeploymentConfig.load()`) and passed in: nothing in the deployment stage reads the file itself.
SI throughout; the file's few degree values are converted here, at the edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from tsdtm_drake.config import load_deployment
from tsdtm_drake.errors import InputError


def _section(cls, raw: dict, name: str, rename: dict[str, str] | None = None, degrees: tuple[str, ...] = ()):
    """Build a frozen section from its JSON object: keys ending in _about/about are documentation."""
    rename = rename or {}
    values = {}
    for f in fields(cls):
        key = rename.get(f.name, f.name)
        if key not in raw:
            raise InputError(f"deployment.json:{name}.{key}", "missing")
        v = raw[key]
        values[f.name] = math.radians(float(v)) if key in degrees else (float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v)
    return cls(**values)


@dataclass(frozen=True)
class CableConfig:
    axial_stiffness: float  # EA, N
    damping_ratio: float
    routing_length: float  # m, constant-length run back to the winch
    force_model: str  # "implicit" (tension at the end of each plant step) or "explicit" (at its start)
    explicit_step_fraction: float  # of the explicit cable's stability limit (deployment/step.py): the plant step per design

    def __post_init__(self) -> None:
        if self.force_model not in ("implicit", "explicit"):
            raise InputError("deployment.json:cable.force_model", f"must be 'implicit' or 'explicit', got {self.force_model!r}")


@dataclass(frozen=True)
class WinchConfig:
    reel_radius: float  # m
    inertia: float  # kg m^2
    torque_limit: float  # N m
    speed_limit: float  # rad/s
    speed_gain: float  # N m s
    tension_feedforward: float  # share of the cables' torque on the drum fed into the motor's (0 to 1)

    def __post_init__(self) -> None:
        if not 0.0 <= self.tension_feedforward <= 1.0:
            raise InputError("deployment.json:winch.tension_feedforward", f"must be in [0, 1], got {self.tension_feedforward!r}")


@dataclass(frozen=True)
class SpringConfig:
    torque_at_lock: float  # N m
    free_angle: float  # rad
    damping: float  # N m s/rad

    @property
    def stiffness(self) -> float:
        """k with k * free_angle = torque at lock (fold 0)."""
        return self.torque_at_lock / self.free_angle


LATCH_MODELS = ("weld", "compliant")


@dataclass(frozen=True)
class LatchConfig:
    engage_angle: float  # rad, the weld's engagement window (and the dead-centre step limit, deployment/step.py)
    compliant_engage_angle: float  # rad, the compliant pawl's (0: at its stop, the fold's sign change)
    watch_angle: float  # rad: the supervisor checks the folds once the stroke is where the geometry's fold is this
    model: str  # "weld" (rigid SAP weld) or "compliant" (a pawl spring-damper about the hinge axis, a SAP distance constraint)
    pawl_stiffness: float  # N/m, the pawl's linear stiffness at its contact (compliant)
    pawl_radius: float  # m, the pawl contact's lever arm about the hinge axis: rotational stiffness pawl_stiffness * radius^2
    damping_ratio: float  # of the latched hinge's mode (compliant; the damping follows from the plant's inertia along the hinge)
    group_engagement: bool = False  # compliant: pawls within a step of travel of their stop engage with one that passes it

    def __post_init__(self) -> None:
        if self.model not in LATCH_MODELS:
            raise InputError("deployment.json:latch.model", f"must be one of {', '.join(LATCH_MODELS)}, got {self.model!r}")
        if not (self.pawl_stiffness > 0 and self.pawl_radius > 0 and self.damping_ratio >= 0):
            raise InputError("deployment.json:latch", "needs pawl_stiffness_N_per_m > 0, pawl_radius_m > 0 and damping_ratio >= 0")

    @property
    def engage_window(self) -> float:
        """The fold (rad) within which this model's latch engages (besides the fold's sign change)."""
        return self.compliant_engage_angle if self.model == "compliant" else self.engage_angle

    @property
    def rotational_stiffness(self) -> float:
        """k_theta = k_pawl r^2, N m/rad, about the hinge axis."""
        return self.pawl_stiffness * self.pawl_radius**2


@dataclass(frozen=True)
class SequenceConfig:
    """Timing of the deploy-hold-stow sequence the supervisor runs."""

    speed: float  # m/s, commanded reel-in speed
    ramp: float  # s, S-curve duration of every speed change (the start ramp may be stretched)
    ramp_force_fraction: float
    max_post_speed: float  # m/s
    lockup_speed: float  # rad/s, the chords' largest fold rate when their latches engage (the reel profile's lock-up approach)
    lockup_approach_margin: float  # the approach aims this fraction below lockup_speed (the simulation's velocity error on the geometry)
    stop_dwell: float  # s, motor stopped after lock-up before the slack is paid out
    stop_ramp: float  # s, S-curve of the motor's stop at lock-up (0: at once, the limit switch)
    slack: float  # m paid out before the hold
    hold: float  # s
    retension_speed_fraction: float  # of speed, reeling the slack back in before the release
    retension_winch_fraction: float  # the re-tension target's cap: this fraction of the winch's stall pull per cable
    stowed_tolerance: float  # m of cable length short of stowed that ends the cycle
    max_time_factor: float  # the run gives up after factor * profile stroke time + max_time_margin
    max_time_margin: float  # s

    def __post_init__(self) -> None:
        if not (self.lockup_speed > 0 and 0 <= self.lockup_approach_margin < 1):
            raise InputError("deployment.json:simulation", "needs lockup_speed_rad_s > 0 and 0 <= lockup_approach_margin < 1")


@dataclass(frozen=True)
class AnalysisConfig:
    """Windows of the metrics computed from the logs, and the log periods."""

    log_period: float  # s, state, energies, winch
    load_log_period: float  # s, tensions and joint reactions (peaks)
    recording_period: float  # s
    lockup_window: float  # s after lock-up: the lock-up shocks' window (the cable's ends sooner, with the stop dwell), and the release peak's
    kinematics_delay: float  # s after the start ramp before the kinematic cross-check
    kinematics_fold: float  # rad, the velocity cross-check skips folds below this (dead centre)
    kinematics_fold_acc: float  # rad, the acceleration cross-check skips folds below this


@dataclass(frozen=True)
class WindowConfig:
    """The multi-rate lock-up window (deployment/window.py): a fine plant step around each engagement and release."""

    enabled: bool
    omega_h: float  # the fine step resolves the fastest lock-up mode (latch, cable on the structure) at omega h = this
    open_fold: float  # rad: the window opens when the straightest chord's fold falls below this (deploying)
    settle: float  # s after lock-up (and after the release) the fine step is kept
    resolve_closures: bool  # with compliant loop closures, the fine step resolves their stiffest mode too (window.lockup_omega)

    def __post_init__(self) -> None:
        if not (self.omega_h > 0 and self.open_fold > 0 and self.settle >= 0):
            raise InputError("deployment.json:window", "needs omega_h > 0, open_fold_deg > 0 and settle_s >= 0")


@dataclass(frozen=True)
class ClosureConfig:
    """The closing hinges of the discrete plant's loops (deployment/closure.py): SAP ball constraints (near-rigid, "ball")
    or compliant pins ("compliant": each pin point held by three SAP distance constraints of length `offset` along
    orthogonal axes, with the pin-lug stiffness and a damping ratio of the closure's modes)."""

    model: str
    stiffness: float  # N/m per pin point and direction
    damping_ratio: float
    offset: float  # m, length of each distance constraint

    def __post_init__(self) -> None:
        if self.model not in ("ball", "compliant"):
            raise InputError("deployment.json:closure.model", f"must be 'ball' or 'compliant', got {self.model!r}")
        if not (self.stiffness > 0 and self.damping_ratio >= 0 and self.offset > 0):
            raise InputError("deployment.json:closure", "needs pin_stiffness_N_per_m > 0, damping_ratio >= 0 and offset_m > 0")


@dataclass(frozen=True)
class DeploymentConfig:
    cable: CableConfig
    winch: WinchConfig
    springs: SpringConfig
    latch: LatchConfig
    sequence: SequenceConfig
    analysis: AnalysisConfig
    time_step: float  # s, discrete SAP plant (the coarse step outside the lock-up window)
    window: WindowConfig
    closure: ClosureConfig

    @classmethod
    def load(cls) -> DeploymentConfig:
        return cls.from_dict(load_deployment())

    @classmethod
    def from_dict(cls, raw: dict) -> DeploymentConfig:
        sim = raw["simulation"]
        return cls(
            cable=_section(CableConfig, raw["cable"], "cable", {"axial_stiffness": "axial_stiffness_EA_N", "routing_length": "routing_length_m"}),
            winch=_section(WinchConfig, raw["winch"], "winch", {"reel_radius": "reel_radius_m", "inertia": "inertia_kgm2",
                                                                "torque_limit": "torque_limit_Nm", "speed_limit": "speed_limit_rad_s",
                                                                "speed_gain": "speed_loop_gain_Nms"}),
            springs=_section(SpringConfig, raw["springs"], "springs", {"torque_at_lock": "torque_at_lock_Nm", "free_angle": "free_angle_deg",
                                                                       "damping": "damping_Nms_per_rad"}, degrees=("free_angle_deg",)),
            latch=_section(LatchConfig, raw["latch"], "latch", {"engage_angle": "engage_angle_deg",
                                                             "compliant_engage_angle": "compliant_engage_angle_deg", "watch_angle": "watch_fold_deg",
                                                             "pawl_stiffness": "pawl_stiffness_N_per_m", "pawl_radius": "pawl_radius_m"},
                           degrees=("engage_angle_deg", "compliant_engage_angle_deg", "watch_fold_deg")),
            sequence=_section(SequenceConfig, sim, "simulation", {"speed": "speed_m_s", "ramp": "ramp_s", "max_post_speed": "max_post_speed_m_s",
                                                                  "lockup_speed": "lockup_speed_rad_s", "stop_dwell": "stop_dwell_s",
                                                                  "stop_ramp": "stop_ramp_s", "slack": "slack_m", "hold": "hold_s",
                                                                  "stowed_tolerance": "stowed_tolerance_m", "max_time_margin": "max_time_margin_s"}),
            analysis=_section(AnalysisConfig, sim, "simulation", {"log_period": "log_period_s", "load_log_period": "load_log_period_s",
                                                                  "recording_period": "recording_period_s", "lockup_window": "lockup_window_s",
                                                                  "kinematics_delay": "kinematics_delay_s", "kinematics_fold": "kinematics_fold_deg",
                                                                  "kinematics_fold_acc": "kinematics_fold_acc_deg"},
                              degrees=("kinematics_fold_deg", "kinematics_fold_acc_deg")),
            time_step=float(sim["time_step_s"]),
            window=_section(WindowConfig, raw["window"], "window", {"omega_h": "omega_h", "open_fold": "open_fold_deg", "settle": "settle_s",
                                                                   "resolve_closures": "resolve_closures"},
                            degrees=("open_fold_deg",)),
            closure=_section(ClosureConfig, raw["closure"], "closure", {"stiffness": "pin_stiffness_N_per_m", "offset": "offset_m"}),
        )

    def with_speed(self, speed: float) -> DeploymentConfig:
        if not (math.isfinite(speed) and speed > 0):
            raise InputError("speed", f"must be a finite number > 0, got {speed}")
        return replace(self, sequence=replace(self.sequence, speed=float(speed)))

    def with_latch(self, model: str) -> DeploymentConfig:
        return replace(self, latch=replace(self.latch, model=model))

    def with_window(self, enabled: bool) -> DeploymentConfig:
        return replace(self, window=replace(self.window, enabled=bool(enabled)))

    def with_closure(self, model: str) -> DeploymentConfig:
        return replace(self, closure=replace(self.closure, model=model))

    def with_damping(self, cable: float | None = None, hinge: float | None = None) -> DeploymentConfig:
        out = self
        if cable is not None:
            out = replace(out, cable=replace(out.cable, damping_ratio=float(cable)))
        if hinge is not None:
            out = replace(out, springs=replace(out.springs, damping=float(hinge)))
        return out

    def for_unit(self, topo: dict) -> DeploymentConfig:
        """The unit's own chord-hinge springs (its topology's `chord_hinges.springs`, in deployment.json's keys) in place
        of the data's; unchanged for a topology without them."""
        raw = topo.get("chord_hinges", {}).get("springs")
        if raw is None:
            return self
        return replace(self, springs=_section(SpringConfig, raw, f"{topo['name']}:chord_hinges.springs",
                                              {"torque_at_lock": "torque_at_lock_Nm", "free_angle": "free_angle_deg",
                                               "damping": "damping_Nms_per_rad"}, degrees=("free_angle_deg",)))
