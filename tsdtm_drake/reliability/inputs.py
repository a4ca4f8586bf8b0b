"""The uncertain inputs of a deployment sample and the faults, drawn from data/reliability.json.

One sample is a plain value (`Sample`): its index, its named scalar inputs (a per-hinge input as `name[i]`, per cable
`name[k]`, per routing guide `name[g]` (deployment/routing.py's guide order), a per-lug offset as `name_x[j]`,
`name_y[j]`), its fault and the case. It is drawn from its own generator, seeded by (study seed, sample index) through
numpy's SeedSequence, so a sample does not depend on which process draws it, on the order samples are drawn in, or on
how many samples the study has: serial, local and distributed runs, and a resumed run, draw the same samples. The
inputs, the fault and the lug offsets draw from separate child streams, so adding a fault or the offsets leaves a
sample's other draws unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tsdtm_drake.config import load_reliability
from tsdtm_drake.deployment.routing import ring_guides
from tsdtm_drake.errors import InputError

FAULTS = ("latch-fails", "latch-sticks", "spring-broken", "motor-stall", "pulley-snag")
CASES = ("nominal", "cold", "hot")


@dataclass(frozen=True)
class Fault:
    """A named fault with its argument (motor-stall: stroke fraction; pulley-snag: friction factor) and the probability
    that a sample has it (1: every sample)."""

    name: str
    arg: float | None = None
    probability: float = 1.0

    @classmethod
    def parse(cls, text: str, data: dict | None = None) -> Fault:
        """'NAME[:ARG][@P]', e.g. 'latch-fails', 'motor-stall:0.6', 'pulley-snag:20@0.1'."""
        faults = (load_reliability() if data is None else data)["faults"]
        body, _, prob = text.partition("@")
        name, _, arg = body.partition(":")
        if name not in FAULTS:
            raise InputError("--fault", f"unknown fault '{name}' (known: {', '.join(FAULTS)})")
        value = None
        if name in ("motor-stall", "pulley-snag"):
            try:
                value = float(arg) if arg else float(faults[name]["default"])
            except ValueError:
                raise InputError("--fault", f"{name}: not a number: '{arg}'") from None
            ok = 0.0 < value < 1.0 if name == "motor-stall" else value >= 1.0 and math.isfinite(value)
            if not ok:
                raise InputError("--fault", f"{name}: " + ("X must lie in (0, 1)" if name == "motor-stall" else "K must be >= 1") + f", got {arg}")
        elif arg:
            raise InputError("--fault", f"{name} takes no argument, got '{arg}'")
        p = 1.0
        if prob:
            try:
                p = float(prob)
            except ValueError:
                raise InputError("--fault", f"probability not a number: '{prob}'") from None
            if not 0.0 <= p <= 1.0:
                raise InputError("--fault", f"probability must lie in [0, 1], got {prob}")
        return cls(name, value, p)

    @property
    def label(self) -> str:
        return self.name + ("" if self.arg is None else f":{self.arg:g}") + ("" if self.probability == 1.0 else f"@{self.probability:g}")


@dataclass(frozen=True)
class Sample:
    index: int
    inputs: dict[str, float]  # name (name[i] per hinge or cable) -> value, SI (latch window in rad)
    case: str = "nominal"
    faults: tuple[tuple[str, float | None, int], ...] = ()  # active faults: (name, arg, target hinge, or guide for pulley-snag)
    meta: dict = field(default_factory=dict)

    def values(self, name: str) -> np.ndarray:
        """The values of an input: one for a per-ring input, one per hinge or cable otherwise."""
        if name in self.inputs:
            return np.array([self.inputs[name]])
        vals, k = [], 0
        while f"{name}[{k}]" in self.inputs:
            vals.append(self.inputs[f"{name}[{k}]"])
            k += 1
        return np.array(vals)

    def fault(self, name: str) -> tuple[float | None, int] | None:
        """(arg, target) of the active fault `name`, or None."""
        return next(((a, t) for n, a, t in self.faults if n == name), None)

    @property
    def fault_label(self) -> str:
        return ";".join(n + ("" if a is None else f":{a:g}") + f"#{t}" for n, a, t in self.faults)


def _nominal(spec: dict) -> float:
    kind = spec["distribution"]
    if "nominal" in spec:
        return float(spec["nominal"])
    return float(spec["mean"] if kind == "normal" else spec["median"] if kind == "lognormal" else 0.5 * (spec["low"] + spec["high"]))


def _draw(rng: np.random.Generator, spec: dict, n: int) -> np.ndarray:
    kind = spec["distribution"]
    if kind == "normal":
        lo, hi = spec.get("low", -math.inf), spec.get("high", math.inf)
        out = np.empty(n)
        for i in range(n):  # truncated by rejection, one value at a time (the stream does not depend on n's batching)
            x = rng.normal(spec["mean"], spec["sd"])
            while not lo <= x <= hi:
                x = rng.normal(spec["mean"], spec["sd"])
            out[i] = x
        return out
    if kind == "lognormal":
        return spec["median"] * np.exp(spec["sigma_log"] * rng.standard_normal(n))
    if kind == "uniform":
        return rng.uniform(spec["low"], spec["high"], n)
    raise InputError("reliability.json:inputs", f"unknown distribution '{kind}'")


def lug_names(name: str) -> tuple[str, str]:
    """The two columns of a per-lug offset input ('pin_offset_m' -> 'pin_offset_x_m', 'pin_offset_y_m')."""
    stem, _, unit = name.rpartition("_")
    return f"{stem}_x_{unit}", f"{stem}_y_{unit}"


# Per-sample covariates of the pin-position errors, from the solved perturbed unit (reliability/geometry.py): the
# deployed chord's change, the closure's least-squares residual and the largest part of a lug's offset taken up in the
# play. They follow the lug columns in samples.csv and, in place of the 2 x 38 lug offsets, stand for the clearance in
# the sensitivity.
LUG_COVARIATES = ("clearance_chord_m", "clearance_residual_m", "clearance_play_m")


def _draw_disc(rng: np.random.Generator, spec: dict, n: int) -> np.ndarray:
    """(n, 2) offsets, each uniform over the disc of radius c / 2, c uniform in [clearance_low, clearance_high] (three
    draws per lug, lug by lug)."""
    out = np.empty((n, 2))
    for j in range(n):
        c, u, v = rng.uniform(spec["clearance_low_m"], spec["clearance_high_m"]), rng.random(), rng.random()
        r, phi = 0.5 * c * math.sqrt(u), 2.0 * math.pi * v
        out[j] = r * math.cos(phi), r * math.sin(phi)
    return out


def sensitivity_names(names: list[str], data: dict | None = None) -> list[str]:
    """The input columns the sensitivity ranks: all but the per-lug offsets (their covariates stand for them)."""
    lug = {c for name, spec in (load_reliability() if data is None else data)["inputs"].items() if spec["per"] == "lug" for c in lug_names(name)}
    return [n for n in names if n.partition("[")[0] not in lug]


def input_names(n_hinges: int, n_cables: int, data: dict | None = None, n_lugs: int = 0) -> list[str]:
    """The CSV's input columns, in the order they are drawn (the per-lug offsets, with n_lugs, and their covariates
    last)."""
    d = load_reliability() if data is None else data
    names, lugs = [], []
    for name, spec in d["inputs"].items():
        per = spec["per"]
        if per == "lug":
            x, y = lug_names(name)
            lugs += [c for j in range(n_lugs) for c in (f"{x}[{j}]", f"{y}[{j}]")]
            continue
        count = {"ring": 0, "hinge": n_hinges, "cable": n_cables, "guide": n_guides(n_cables, d)}[per]
        name = name[:-4] + "_rad" if name.endswith("_deg") else name  # SI inside: drawn in degrees, kept in rad
        names += [name] if per == "ring" else [f"{name}[{i}]" for i in range(count)]
    return names + lugs + (list(LUG_COVARIATES) if lugs else [])


def n_guides(n_cables: int, data: dict | None = None) -> int:
    """The number of guides of the cable routing of a ring with n_cables units (data/reliability.json `routing`)."""
    return len(ring_guides(n_cables, (load_reliability() if data is None else data)["routing"]))


def draw_sample(seed: int, index: int, n_hinges: int, n_cables: int, scatter: bool = True, faults: tuple[Fault, ...] = (),
                case: str = "nominal", data: dict | None = None, n_lugs: int = 0) -> Sample:
    """Sample `index` of the study with `seed`: every input from its distribution (scatter) or at its nominal value
    (the mean, median or the data's `nominal`), and each fault with its probability, its target drawn uniformly. The
    per-lug pin offsets (n_lugs of them; 0: none) come from a third child stream, so they leave the other inputs as
    they were drawn without them."""
    d = load_reliability() if data is None else data
    if case not in CASES:
        raise InputError("--case", f"must be one of {', '.join(CASES)}, got '{case}'")
    s_inputs, s_faults, s_lugs = np.random.SeedSequence([int(seed), int(index)]).spawn(3)
    rng, frng, lrng = np.random.default_rng(s_inputs), np.random.default_rng(s_faults), np.random.default_rng(s_lugs)
    inputs: dict[str, float] = {}
    lug_inputs: dict[str, float] = {}
    for name, spec in d["inputs"].items():
        per = spec["per"]
        if per == "lug":
            if spec["distribution"] != "disc":
                raise InputError("reliability.json:inputs", f"{name}: a per-lug input is a 'disc', got '{spec['distribution']}'")
            off = _draw_disc(lrng, spec, n_lugs) if scatter else np.full((n_lugs, 2), float(spec["nominal"]))
            x, y = lug_names(name)
            for j, (a, b) in enumerate(off):
                lug_inputs[f"{x}[{j}]"], lug_inputs[f"{y}[{j}]"] = float(a), float(b)
            continue
        n = {"ring": 1, "hinge": n_hinges, "cable": n_cables, "guide": n_guides(n_cables, d)}[per]
        vals = _draw(rng, spec, n) if scatter else np.full(n, _nominal(spec))
        if name.endswith("_deg"):
            name, vals = name[:-4] + "_rad", np.radians(vals)
        if per == "ring":
            inputs[name] = float(vals[0])
        else:
            inputs.update({f"{name}[{i}]": float(v) for i, v in enumerate(vals)})
    inputs.update(lug_inputs)
    active = []
    for f in faults:
        u, t = frng.random(), frng.random()  # both drawn for every fault, so one fault's draw does not shift another's
        if u < f.probability:
            n = n_guides(n_cables, d) if f.name == "pulley-snag" else n_hinges
            active.append((f.name, f.arg, min(int(t * n), n - 1)))
    return Sample(int(index), inputs, case, tuple(active))


def case_factors(case: str, data: dict | None = None) -> dict[str, float]:
    """Multipliers of the spring torque, the Coulomb and the viscous friction for a thermal case (1 at nominal)."""
    d = (load_reliability() if data is None else data)["cases"]
    if case == "nominal":
        return {"spring": 1.0, "coulomb": 1.0, "viscous": 1.0, "temperature_C": math.nan}
    from tsdtm_drake.config import load_thermal

    th = load_thermal()
    c = th["cases"][d[case]["thermal_case"]]
    dT = float(c["T_C"]) - float(th["assembly_C"])
    floor = float(d["floor"])
    return {"spring": 1.0 + d["spring_torque_per_K"] * dT, "coulomb": max(floor, 1.0 + d["coulomb_per_K"] * dT),
            "viscous": max(floor, 1.0 + d["viscous_per_K"] * dT), "temperature_C": float(c["T_C"])}
