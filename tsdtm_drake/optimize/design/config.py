"""Typed design-optimisation configuration: tsdtm_drake/data/design.json loaded once into a frozen value.

Everything in optimize/design/ takes a `DesignConfig` (None: the packaged one); nothing reads design.json by string
keys. A variant (a study, a test) is `cfg.with_(fairing={"height_m": 50.0})`, a new value; the packaged one never
changes. The meaning and provenance of every entry are the `*_about` texts of design.json.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import cache

from tsdtm_drake.config import load_design
from tsdtm_drake.errors import InputError


@dataclass(frozen=True)
class Requirements:
    f_min_hz: float  # every constrained mode >= this
    aperture_min_m: float
    modes_constrained: int
    boundary: str  # "cantilever" | "free"


@dataclass(frozen=True)
class Bounds:
    aperture_m: tuple[float, float]
    deployed_angle_deg: tuple[float, float]
    outer_diameter_m: tuple[float, float]
    wall_m: tuple[float, float]
    units: tuple[int, int]


@dataclass(frozen=True)
class Manufacturing:
    wall_min_m: float
    d_over_t_max: float
    outer_diameter_min_m: float


@dataclass(frozen=True)
class Fairing:
    name: str
    diameter_m: float
    height_m: float
    stowed_margin_m: float

    def limits(self) -> tuple[float, float]:
        """The stowed bundle's allowed diameter and height (m): the fairing's, less the stowed margin."""
        return self.diameter_m - self.stowed_margin_m, self.height_m - self.stowed_margin_m


@dataclass(frozen=True)
class LoadCase:
    design_acceleration_m_s2: float
    tension_model: str  # "per-design": each geometry's own peak cable tension (optimize/design/loads.py) | "fixed"
    peak_cable_tension_N: float  # the "fixed" model's
    lock_up_shock_N: float  # the "fixed" lock-up model's
    lock_up_model: str  # "per-design": the design's compliant-latch lock-up run (loads.py) | "fixed"

    def __post_init__(self) -> None:
        if self.tension_model not in TENSION_MODELS:
            raise InputError("design.json", f"load_case.tension_model must be one of {', '.join(TENSION_MODELS)}, got {self.tension_model!r}")
        if self.lock_up_model not in TENSION_MODELS:
            raise InputError("design.json", f"load_case.lock_up_model must be one of {', '.join(TENSION_MODELS)}, got {self.lock_up_model!r}")


TENSION_MODELS = ("per-design", "fixed")


@dataclass(frozen=True)
class Buckling:
    factor: float
    effective_length_factor: float


@dataclass(frozen=True)
class Segments:
    optimise: int  # elements per tube during the SQP
    refine: int  # of the re-sizing SQP (0: none)
    verify: int  # of the verification model (0: none): f1 extrapolated from it and 2 verify, checked against 4 verify
    verify_margin: float
    verify_overshoot: float
    richardson_order: int  # the rigid-finite-element discretisation's order in 1 / k
    converged_rtol: float  # the verified f1's relative error estimate must be below this
    verify_max: int  # the finest k the verification may refine to
    shear_rigid: bool  # the verification's frequencies with the beam couplings' shear springs made rigid (model.shear_rigid_eigenvalues)


@dataclass(frozen=True)
class Surrogate:
    samples: int
    space: str
    hidden_layers: tuple[int, ...]
    folds: int
    seed: int
    log: bool
    infill_rounds: int
    infill_batch: int
    infill_radius: float


@dataclass(frozen=True)
class Snopt:
    major_optimality_tolerance: float
    major_feasibility_tolerance: float
    major_iterations_limit: int

    def options(self) -> dict[str, float | int]:
        """As SNOPT option names."""
        return {"Major optimality tolerance": self.major_optimality_tolerance, "Major feasibility tolerance": self.major_feasibility_tolerance,
                "Major iterations limit": self.major_iterations_limit}


@dataclass(frozen=True)
class Defaults:
    units: int
    problem: str
    f_sweep_hz: tuple[float, ...]
    max_corrections: int
    pareto_max_corrections: int
    max_load_updates: int
    expected_evaluations_per_sqp: int


@dataclass(frozen=True)
class Reliability:
    mc_samples: int
    seed: int
    check_samples: int


@dataclass(frozen=True)
class DesignConfig:
    """design.json as a value (module docstring)."""

    requirements: Requirements
    bounds: Bounds
    manufacturing: Manufacturing
    fairing: Fairing
    load_case: LoadCase
    buckling: Buckling
    segments: Segments
    surrogate: Surrogate
    snopt: Snopt
    defaults: Defaults
    reliability: Reliability

    def __post_init__(self) -> None:
        pos = {"f_min_hz": self.requirements.f_min_hz, "fairing diameter_m": self.fairing.diameter_m, "fairing height_m": self.fairing.height_m,
               "buckling factor": self.buckling.factor, "d_over_t_max": self.manufacturing.d_over_t_max}
        for name, v in pos.items():
            if not (math.isfinite(v) and v > 0):
                raise InputError("design.json", f"{name} must be finite and > 0, got {v}")
        for name in ("aperture_m", "deployed_angle_deg", "outer_diameter_m", "wall_m", "units"):
            lo, hi = getattr(self.bounds, name)
            if not lo <= hi:
                raise InputError("design.json", f"bounds.{name} must be [low, high] with low <= high, got [{lo}, {hi}]")

    @classmethod
    def from_dict(cls, d: dict) -> DesignConfig:
        """From design.json's structure; `_about` / `*_about` entries and other prose are ignored."""
        try:
            return cls(**{name: sub(**{f.name: _as(d[name][f.name], f.type) for f in fields(sub)}) for name, sub in _SECTION.items()})
        except KeyError as e:
            raise InputError("design.json", f"missing key {e}") from None

    def with_(self, **sections: dict) -> DesignConfig:
        """A copy with some entries changed: cfg.with_(bounds={"aperture_m": (6.0, 8.0)}, fairing={"height_m": 50.0})."""
        return replace(self, **{name: replace(getattr(self, name), **changes) for name, changes in sections.items()})


_SECTION = {"requirements": Requirements, "bounds": Bounds, "manufacturing": Manufacturing, "fairing": Fairing, "load_case": LoadCase,
            "buckling": Buckling, "segments": Segments, "surrogate": Surrogate, "snopt": Snopt, "defaults": Defaults,
            "reliability": Reliability}


def _as(value, typ: str):
    """A JSON value as the field's annotated type (annotations are strings under `from __future__ import annotations`)."""
    if typ.startswith("tuple"):
        inner = float if "float" in typ else int
        return tuple(inner(x) for x in value)
    return {"float": float, "int": int, "str": str, "bool": bool}[typ](value)


@cache
def load_design_config() -> DesignConfig:
    """The packaged design.json (cached: the value is immutable)."""
    return DesignConfig.from_dict(load_design())
