"""One uncertainty analysis of a design: the model at the design, the chosen propagation method, one result dict.

The design is a RingSpec and a design vector (optimize/design/model.py VARIABLES): the model options' ring at its
baseline sizing (`design_at_spec`), or an optimize-design result (`design_from_record`, its design.json `design`
entry). Defaults (method, samples, seed, workers, elements per tube) are data: uncertainty.json `defaults`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from tsdtm_drake.config import load_uncertainty, read_user_json
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.optimize.design.config import load_design_config
from tsdtm_drake.optimize.design.model import RingDesign, design_for_spec
from tsdtm_drake.optimize.design.sizing import SIZED_GROUPS
from tsdtm_drake.uncertainty import first_order, mc, pce
from tsdtm_drake.uncertainty.inputs import InputSet
from tsdtm_drake.uncertainty.structural import UncertainStructure, recipe_for

METHODS = ("mc", "pce", "first-order")
MC_CHAOS_MIN = 50  # a Monte Carlo of at least this many samples also fits the chaos on its first <= 200 (the figure's density)


@dataclass(frozen=True)
class Defaults:
    method: str
    mc_samples: int
    seed: int
    workers: int
    segments: int  # elements per tube

    @classmethod
    def load(cls) -> Defaults:
        d = load_uncertainty().get("defaults", {})
        seg = d.get("segments")
        return cls(str(d["method"]), int(d["mc_samples"]), int(d["seed"]), int(d["workers"]),
                   load_design_config().segments.refine if seg is None else int(seg))


@dataclass
class Analysis:
    result: dict
    f1_samples_hz: np.ndarray  # the model evaluations' f1 (MC samples, the chaos design; one value for first order)
    f1_density_hz: np.ndarray | None  # the chaos metamodel's f1 sample (for its density), None otherwise
    first_order: dict  # always computed (one evaluation): the figure's normal density for MC


def design_at_spec(spec: RingSpec, segments: int) -> tuple[RingDesign, np.ndarray]:
    """The design model of `spec` and its baseline design vector (the spec's section in every group)."""
    d = design_for_spec(spec, segments)
    return d, d.baseline()


def design_from_record(record: dict, where: str = "--design") -> tuple[RingSpec, np.ndarray, str | None]:
    """(spec, v, boundary) of an optimize-design result's `design` (and `design_problem`) entries."""
    try:
        d = record["design"]
        spec = RingSpec(units=int(d["units"]), aperture=float(d["aperture_m"]), deployed_angle=math.radians(float(d["deployed_angle_deg"])),
                        material=str(d["material"]))
        v = np.r_[float(d["aperture_m"]), math.radians(float(d["deployed_angle_deg"])),
                  [float(d[f"{g}_{q}"]) for g in SIZED_GROUPS for q in ("od_m", "wall_m")]]
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(where, f"not an optimize-design result: its design.json has no usable 'design' entry ({e})") from None
    boundary = (record.get("design_problem") or {}).get("boundary")
    return spec, v, boundary


def read_design_dir(path: str | Path) -> tuple[RingSpec, np.ndarray, str | None, dict]:
    """An optimize-design result folder (its design.json) or the design.json file itself."""
    p = Path(path)
    f = p / "design.json" if p.is_dir() else p
    record = read_user_json(f, "--design")
    spec, v, boundary = design_from_record(record)
    return spec, v, boundary, record


def model_at(spec: RingSpec, v: np.ndarray, inputs: InputSet, segments: int, boundary: str | None = None) -> UncertainStructure:
    design = design_for_spec(spec, segments)
    if boundary is not None and boundary != design.boundary:
        design = RingDesign(spec.units, segments, boundary=boundary, config=design.config, spec=spec)
    return recipe_for(design, v, inputs, segments).build()


def analyse(model: UncertainStructure, method: str, seed: int, f_min: float, samples: int | None = None, workers: int | None = None,
            scheduler: str | None = None) -> Analysis:
    """`method` on `model` (METHODS); samples: the Monte Carlo's count, or the chaos design's size (None: its rounds)."""
    if method not in METHODS:
        raise InputError("method", f"must be one of {', '.join(METHODS)}, got '{method}'")
    t0, c0 = time.perf_counter(), time.process_time()
    fo = first_order.run(model, f_min)
    density = None
    if method == "first-order":
        res, f1s = fo, np.array([fo["nominal_f_hz"][0]])
    elif method == "mc":
        if samples is None or samples < 2:
            raise InputError("samples", f"the Monte Carlo needs at least 2 samples, got {samples}")
        res, ev = mc.run(model, samples, seed, f_min, workers, scheduler)
        f1s = ev.f1_hz
        res["first_order"] = {k: fo[k] for k in ("f1_mean_hz", "f1_std_hz", "f1_p1_hz", "f1_p5_hz", "p_below_f_min")}
        if samples >= MC_CHAOS_MIN and len(model.inputs.random_index):  # the chaos of the same design for the figure's density
            ch = pce.density_from(model, mc.standard_normals(model.inputs, samples, seed), ev, seed, f_min)
            density = ch.pop("f1_hz")
            res["chaos_of_the_samples"] = ch
    else:
        ch = pce.run(model, seed, f_min, samples, workers, scheduler)
        res, f1s, density = ch.summary, ch.f1_design_hz, ch.f1_metamodel_hz
    res = dict(res)
    res["wall_time_s"] = time.perf_counter() - t0
    res["cpu_time_s"] = time.process_time() - c0 + res.get("worker_cpu_s", 0.0)  # this process (first order, fits) and the workers
    res["model_build_s"] = model.build_s
    res["segments"] = model.model.structure.segments_per_tube
    res["boundary"] = model.model.boundary
    res["n_dof"] = model.model.n_dof
    res["nominal_f_hz"] = fo["nominal_f_hz"]
    res["inputs"] = {i.name: {"kind": i.kind, "distribution": i.distribution, "nominal": i.nominal, "mean": i.mean, "std": i.std}
                     for i in model.inputs.inputs}
    res["inputs_source"] = model.inputs.source
    return Analysis(res, np.asarray(f1s), density, fo)


def with_scatter(model: UncertainStructure, scatter: int) -> UncertainStructure:
    """The model with its inputs' spreads (1) or every input at its nominal value (0)."""
    if scatter == 1:
        return model
    return replace(model, inputs=model.inputs.without_scatter(), _reference=None)
