"""Uncertain structural inputs: tsdtm_drake/data/uncertainty.json (or a user's file) loaded and checked into values.

Every input is one random variable (independent of the others) with a distribution of the table below; its nominal
value is the distribution's centre (normal mean, lognormal median, uniform midpoint), which `--scatter 0` uses. An input
acts on the structural model as `kind` says: 'factor' multiplies the model's own value, 'offset' is added (SI units).
Every input maps to a standard normal z by p = T(z) (`from_normal`): Monte Carlo samples z, the first-order method
linearises in z at 0, and the polynomial chaos expands in z (Hermite) or in a uniform's own variable (Legendre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import ndtr

from tsdtm_drake.config import load_uncertainty, read_user_json
from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.design.sizing import SIZED_GROUPS

# the inputs the structural model (uncertainty/structural.py) knows how to apply, and their kind
KNOWN_INPUTS: dict[str, str] = {
    "pin_translational_stiffness": "factor",
    "pin_rotational_stiffness": "factor",
    "latch_lock_stiffness": "factor",
    "collar_lock_stiffness": "factor",
    "tube_modulus": "factor",
    "tube_density": "factor",
    **{f"wall_{g}": "factor" for g in SIZED_GROUPS},
    "hinge_mass": "factor",
    "collar_mass": "factor",
    "deployed_angle_error": "offset",
}
DISTRIBUTIONS: dict[str, tuple[str, ...]] = {"normal": ("mean", "std"), "lognormal": ("median", "log_std"), "uniform": ("low", "high")}


@dataclass(frozen=True)
class UncertainInput:
    name: str
    kind: str  # factor | offset
    distribution: str  # normal | lognormal | uniform
    a: float  # mean | median | low
    b: float  # std | log_std | high
    about: str = ""

    @property
    def nominal(self) -> float:
        return {"normal": self.a, "lognormal": self.a, "uniform": 0.5 * (self.a + self.b)}[self.distribution]

    @property
    def random(self) -> bool:
        """Whether it scatters at all (a zero spread is a fixed value)."""
        return self.b > 0 if self.distribution != "uniform" else self.b > self.a

    @property
    def mean(self) -> float:
        if self.distribution == "lognormal":
            return self.a * math.exp(0.5 * self.b**2)
        return self.nominal

    @property
    def std(self) -> float:
        if self.distribution == "normal":
            return self.b
        if self.distribution == "lognormal":
            return self.mean * math.sqrt(math.expm1(self.b**2))
        return (self.b - self.a) / math.sqrt(12.0)

    def from_normal(self, z: np.ndarray) -> np.ndarray:
        """p = T(z) for standard normal z (the iso-probabilistic map)."""
        z = np.asarray(z, float)
        if self.distribution == "normal":
            return self.a + self.b * z
        if self.distribution == "lognormal":
            return self.a * np.exp(self.b * z)
        return self.a + (self.b - self.a) * ndtr(z)

    @property
    def slope_at_nominal(self) -> float:
        """dT/dz at z = 0: the first-order standard deviation of p."""
        if self.distribution == "normal":
            return self.b
        if self.distribution == "lognormal":
            return self.a * self.b
        return (self.b - self.a) / math.sqrt(2 * math.pi)

    def openturns(self):
        """The OpenTURNS marginal (only for an input that scatters)."""
        import openturns as ot

        if self.distribution == "normal":
            return ot.Normal(self.a, self.b)
        if self.distribution == "lognormal":
            return ot.LogNormal(math.log(self.a), self.b, 0.0)
        return ot.Uniform(self.a, self.b)


@dataclass(frozen=True)
class InputSet:
    inputs: tuple[UncertainInput, ...]
    source: str = "tsdtm_drake/data/uncertainty.json"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.inputs)

    @property
    def nominal(self) -> np.ndarray:
        return np.array([i.nominal for i in self.inputs])

    @property
    def random_index(self) -> np.ndarray:
        """Indices of the inputs that scatter."""
        return np.array([j for j, i in enumerate(self.inputs) if i.random], dtype=int)

    def from_normal(self, z: np.ndarray) -> np.ndarray:
        """Input vectors p (n x inputs) of standard normals z (n x random inputs); fixed inputs at their nominal."""
        z = np.atleast_2d(np.asarray(z, float))
        p = np.tile(self.nominal, (z.shape[0], 1))
        for c, j in enumerate(self.random_index):
            p[:, j] = self.inputs[j].from_normal(z[:, c])
        return p

    def scaled(self, s: float) -> InputSet:
        """Every spread times s (normal std, lognormal log_std, uniform half-width; centres kept): s = 0 is `without_scatter`."""
        out = []
        for i in self.inputs:
            if i.distribution == "uniform":
                c, h = i.nominal, 0.5 * (i.b - i.a) * s
                out.append(UncertainInput(i.name, i.kind, "uniform", c - h, c + h, i.about))
            else:
                out.append(UncertainInput(i.name, i.kind, i.distribution, i.a, i.b * s, i.about))
        return InputSet(tuple(out), f"{self.source} (spreads x {s:g})")

    def without_scatter(self) -> InputSet:
        """Every input fixed at its nominal value (--scatter 0)."""
        fixed = []
        for i in self.inputs:
            n = i.nominal
            fixed.append(UncertainInput(i.name, i.kind, "normal", n, 0.0, i.about))
        return InputSet(tuple(fixed), self.source + " (scatter 0)")


def _number(where: str, d: dict, key: str) -> float:
    if key not in d:
        raise InputError(where, f"needs '{key}' for its distribution '{d.get('distribution')}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{where}.{key}", f"must be a finite number, got {v!r}")
    return float(v)


def parse_inputs(data: dict, source: str = "uncertainty.json") -> InputSet:
    """Check a parsed uncertainty file: every name known, every distribution known, spreads >= 0 (InputError naming it)."""
    if not isinstance(data, dict) or not isinstance(data.get("inputs"), dict) or not data["inputs"]:
        raise InputError(source, "needs an 'inputs' object with at least one input")
    out = []
    for name, d in data["inputs"].items():
        where = f"{source}:{name}"
        if name not in KNOWN_INPUTS:
            raise InputError(where, f"unknown input '{name}' (known: {', '.join(KNOWN_INPUTS)})")
        if not isinstance(d, dict):
            raise InputError(where, "must be an object with a distribution and its parameters")
        dist = d.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise InputError(f"{where}.distribution", f"unknown distribution '{dist}' (known: {', '.join(DISTRIBUTIONS)})")
        kind = d.get("kind", KNOWN_INPUTS[name])
        if kind != KNOWN_INPUTS[name]:
            raise InputError(f"{where}.kind", f"must be '{KNOWN_INPUTS[name]}' for this input, got '{kind}'")
        unknown = sorted(set(d) - {"kind", "distribution", "_about", *DISTRIBUTIONS[dist]})
        if unknown:
            raise InputError(f"{where}.{unknown[0]}", f"is not a parameter of the {dist} distribution (its parameters: "
                                                     f"{', '.join(DISTRIBUTIONS[dist])})")
        a, b = (_number(where, d, k) for k in DISTRIBUTIONS[dist])
        if dist == "normal" and b < 0:
            raise InputError(f"{where}.std", f"must be >= 0, got {b:g}")
        if dist == "lognormal":
            if a <= 0:
                raise InputError(f"{where}.median", f"must be > 0, got {a:g}")
            if b < 0:
                raise InputError(f"{where}.log_std", f"must be >= 0, got {b:g}")
        if dist == "uniform" and b < a:
            raise InputError(f"{where}.high", f"must be >= low ({a:g}), got {b:g}")
        if kind == "factor" and dist != "lognormal" and (a if dist == "uniform" else a - 8 * b) <= 0:
            raise InputError(where, "a factor must stay > 0 (normal: mean - 8 std > 0; uniform: low > 0)")
        out.append(UncertainInput(name, kind, dist, a, b, str(d.get("_about", ""))))
    return InputSet(tuple(out), source)


def load_inputs(path: str | Path | None = None) -> InputSet:
    """The packaged uncertainty.json, or a user's file of the same form (InputError naming it if unreadable)."""
    if path is None:
        return parse_inputs(load_uncertainty(), "uncertainty.json")
    p = Path(path)
    return parse_inputs(read_user_json(p, "--inputs"), p.name)
