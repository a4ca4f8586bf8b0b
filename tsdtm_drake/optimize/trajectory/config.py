"""Minimum-time deployment settings (tsdtm_drake/data/trajopt.json) as one frozen value.

Loaded once (`trajopt_config()`, cached: the value is immutable) and read by attribute: nothing in the trajectory
pipeline reads the file by string keys. SI throughout (angles in rad); a missing key or a value out of its range is
an InputError naming the file's key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from tsdtm_drake.config import load_trajopt
from tsdtm_drake.errors import InputError

FILE = "trajopt.json"


def _get(raw: dict, section: str, key: str):
    try:
        return raw[section][key]
    except KeyError:
        raise InputError(f"{FILE}:{section}.{key}", "missing") from None


def _number(raw: dict, section: str, key: str, lo: float = 0.0, lo_open: bool = True, hi: float = math.inf,
            optional: bool = False) -> float | None:
    v = _get(raw, section, key)
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < lo or (lo_open and v == lo) or v > hi:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise InputError(f"{FILE}:{section}.{key}", f"must be a number in {rng}{' or null' if optional else ''}, got {v!r}")
    return float(v)


def _integer(raw: dict, section: str, key: str, lo: int) -> int:
    v = _get(raw, section, key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise InputError(f"{FILE}:{section}.{key}", f"must be an integer >= {lo}, got {v!r}")
    return v


@dataclass(frozen=True)
class LimitDefaults:
    """The limits' defaults (the CLI overrides the first five); see `collocation.limits`."""

    min_tension: float  # N per cable
    max_tension: float | None  # N per cable; None = the winch's torque limit over the cables
    lockup_speed: float  # rad/s
    max_post_speed: float | None  # m/s; None = no cap
    tension_rate: float | None  # N/s per cable; None = no bound
    reel_speed_margin: float  # fraction of the winch's speed limit left free
    motor_torque_margin: float  # fraction of its torque limit left free
    continuous_start: bool  # the tension starts at the spring-equilibrium tension
    stow_end_speed: float  # rad/s, the stow's arrival speed bound


@dataclass(frozen=True)
class CollocationConfig:
    knots: int
    min_step: float  # s
    max_step: float  # s
    dense_check_samples: int
    backoff_iterations: int
    tolerance: float  # relative excess of a limit between knots that triggers a back-off round
    solver: str  # "snopt" | "ipopt"


@dataclass(frozen=True)
class ToppraConfig:
    gridpoints: int
    damping_iterations: int


@dataclass(frozen=True)
class FullCoordinateConfig:
    knots: int
    baumgarte_rate: float  # 1/s
    major_iterations: int  # SNOPT's major-iteration limit in the study (so a run always returns a status)


@dataclass(frozen=True)
class ReplayConfig:
    after_lock: float  # s the replay runs on after lock-up


@dataclass(frozen=True)
class TrajoptConfig:
    limits: LimitDefaults
    collocation: CollocationConfig
    toppra: ToppraConfig
    full_coordinate: FullCoordinateConfig
    replay: ReplayConfig

    @classmethod
    def from_dict(cls, raw: dict) -> TrajoptConfig:
        L, C = "limits", "collocation"
        cont, solver = _get(raw, L, "continuous_start"), _get(raw, C, "solver")
        if not isinstance(cont, bool):
            raise InputError(f"{FILE}:{L}.continuous_start", f"must be true or false, got {cont!r}")
        if solver not in ("snopt", "ipopt"):
            raise InputError(f"{FILE}:{C}.solver", f"must be 'snopt' or 'ipopt', got {solver!r}")
        limits = LimitDefaults(
            min_tension=_number(raw, L, "min_tension_N"), max_tension=_number(raw, L, "max_tension_N", optional=True),
            lockup_speed=_number(raw, L, "lockup_speed_rad_s"), max_post_speed=_number(raw, L, "max_post_speed_m_s", optional=True),
            tension_rate=_number(raw, L, "tension_rate_N_s", optional=True),
            reel_speed_margin=_number(raw, L, "reel_speed_margin", lo_open=False, hi=1.0),
            motor_torque_margin=_number(raw, L, "motor_torque_margin", lo_open=False, hi=1.0),
            continuous_start=cont, stow_end_speed=_number(raw, L, "stow_end_speed_rad_s", lo_open=False))
        col = CollocationConfig(
            knots=_integer(raw, C, "knots", 3), min_step=_number(raw, C, "min_step_s"), max_step=_number(raw, C, "max_step_s"),
            dense_check_samples=_integer(raw, C, "dense_check_samples", 2), backoff_iterations=_integer(raw, C, "backoff_iterations", 0),
            tolerance=_number(raw, C, "tolerance"), solver=solver)
        if not col.max_step > col.min_step:
            raise InputError(f"{FILE}:{C}.max_step_s", f"must exceed min_step_s ({col.min_step:g} s), got {col.max_step:g}")
        top = ToppraConfig(gridpoints=_integer(raw, "toppra", "gridpoints", 2), damping_iterations=_integer(raw, "toppra", "damping_iterations", 1))
        F = "full_coordinate"
        full = FullCoordinateConfig(knots=_integer(raw, F, "knots", 3), baumgarte_rate=_number(raw, F, "baumgarte_rate_1_s"),
                                    major_iterations=_integer(raw, F, "major_iterations", 1))
        return cls(limits, col, top, full, ReplayConfig(after_lock=_number(raw, "replay", "after_lock_s", lo_open=False)))


@cache
def _packaged() -> TrajoptConfig:
    return TrajoptConfig.from_dict(load_trajopt())


def trajopt_config(data_dir: Path | None = None) -> TrajoptConfig:
    """trajopt.json of the package (cached) or of a user's data folder."""
    return _packaged() if data_dir is None else TrajoptConfig.from_dict(load_trajopt(data_dir))
