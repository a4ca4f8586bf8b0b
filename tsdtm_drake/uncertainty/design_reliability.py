"""The uncertain inputs (data/uncertainty.json) as the reliability constraint's scatter, and the Monte Carlo check of a
reliability-based optimum on the converged model.

`scatter_of` maps every input of an InputSet onto optimize/design/reliability.ScatterInput (the same parts of the affine
model that uncertainty/structural.py scales), with the first-order standard deviation dT/dz at z = 0 (`slope_at_nominal`):
the constraint linearises f in the standard normal space at the nominal, so mu - beta sigma is the first-order
P-quantile of f whatever the marginals.

`mc_check` samples the inputs (seeded standard normals through InputSet.from_normal) and solves each sample on the
k = verify model reduced by Rayleigh-Ritz (reliability.ReducedModel: K(p), M(p) exact, projected on the nominal modes
and their first-order input directions; a full k = 16 solve of the 20-unit ring is 4-8 s here, a reduced one ~1 ms);
the converged f1 of a sample is its k f1 times the nominal design's ratio rho = f1_converged / f1_k (model.verify's
Richardson of k and 2 k). On `check_samples` of the samples the full model of uncertainty/structural.py (an
independent assembly of K(p), M(p)) is solved at k and 2 k: the reduced model's error and rho's spread over the
scatter, reported with the number of samples whose f1 lies within those errors of f_min (the samples whose verdict the
approximations could flip).
"""

from __future__ import annotations

import math
import time

import numpy as np

from tsdtm_drake import progress
from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.design.model import GEOMETRY_STEP, RingDesign, richardson, verify
from tsdtm_drake.optimize.design.rbdo import discretisation_ratio
from tsdtm_drake.optimize.design.reliability import AngleScatter, ReducedModel, ScatterInput, clopper_pearson, moments
from tsdtm_drake.optimize.design.sizing import SIZED_GROUPS
from tsdtm_drake.uncertainty.inputs import InputSet
from tsdtm_drake.uncertainty.structural import ANGLE, UncertainStructure

LINKS = tuple(g for g in SIZED_GROUPS if g != "post")  # the groups whose bodies carry the hinge nodes
SCATTER = {  # input name -> ScatterInput fields (kind and the part of the model it scales)
    "pin_translational_stiffness": {"kind": "joint", "couplings": ("hinge",), "directions": "translation"},
    "pin_rotational_stiffness": {"kind": "joint", "couplings": ("hinge",), "directions": "off_axis_rotation"},
    "latch_lock_stiffness": {"kind": "joint", "couplings": ("hinge",), "directions": "axis_rotation"},
    "collar_lock_stiffness": {"kind": "joint", "couplings": ("slide",), "directions": "all"},
    "tube_modulus": {"kind": "modulus"},
    "tube_density": {"kind": "density"},
    "hinge_mass": {"kind": "fixed_mass", "bodies": LINKS},
    "collar_mass": {"kind": "fixed_mass", "bodies": ("collar",)},
    **{f"wall_{g}": {"kind": "wall", "groups": (g,)} for g in SIZED_GROUPS},
}


def scatter_of(inputs: InputSet) -> tuple[tuple[ScatterInput, ...], float]:
    """(the ScatterInputs of every factor input, the deployed-angle error's first-order std in rad)."""
    out, angle = [], 0.0
    for i in inputs.inputs:
        nominal = 1.0 if i.kind == "factor" else 0.0
        if not math.isclose(i.nominal, nominal, rel_tol=0, abs_tol=1e-12):
            raise InputError(f"{inputs.source}:{i.name}", f"the reliability-based design needs the nominal at the design model's value "
                                                          f"({nominal:g}), got {i.nominal:g}")
        std = i.slope_at_nominal if i.random else 0.0
        if i.name == ANGLE:
            angle = std
            continue
        if i.name not in SCATTER:
            raise InputError(f"{inputs.source}:{i.name}", "has no reliability-constraint counterpart")
        out.append(ScatterInput(i.name, std=std, **SCATTER[i.name]))
    return tuple(out), angle


def mc_check(design: RingDesign, v: np.ndarray, inputs: InputSet, f_min: float, samples: int, seed: int, check_samples: int = 3,
             verify_segments: int | None = None, show_progress: bool = True) -> dict:
    """Monte Carlo of f1 at design v on the converged model (module docstring); P(f1 >= f_min) with its Clopper-Pearson 95 %
    interval, the sample mean and standard deviation of f1, rho and its measured spread, the reduced model's measured error."""
    t0 = time.perf_counter()
    k = design.config.segments.verify if verify_segments is None else verify_segments
    ver = verify(design, v, k)
    rho = discretisation_ratio(ver)
    scatter, angle_std = scatter_of(inputs)
    geo = design.geometry(v[0], v[1], k)
    sizing = design.sizing(v)
    h = GEOMETRY_STEP * max(abs(v[1]), 1e-3)
    angle = AngleScatter(design.geometry(v[0], v[1] + h, k).model, design.geometry(v[0], v[1] - h, k).model, h, angle_std)
    mo = moments(geo.model, sizing, list(scatter), design.n_modes, with_grad=False, angle=angle)
    slope = mo.dfdp[:, -1] * 8 * math.pi**2 * mo.freq  # d lambda / d angle
    rom = ReducedModel(geo.model, sizing, list(scatter), design.n_modes, slope)
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((samples, len(inputs.random_index)))
    p = inputs.from_normal(z)
    names = inputs.names
    fac = [names.index(x.name) for x in scatter]
    ia = names.index(ANGLE) if ANGLE in names else None
    f1 = np.zeros(samples)
    with progress.current().stage(f"Monte Carlo of f1, N = {design.units}, k = {k} (reduced model, r = {rom.V.shape[1]})", total=samples,
                                  unit="samples") as st:
        for s in range(samples):
            f1[s] = float(rom.frequencies(p[s, fac] - 1.0, float(p[s, ia]) if ia is not None else 0.0)[0]) * rho
            if show_progress and (s + 1) % 50 == 0:
                st.update(s + 1, note=f"P(f1 >= f_min) so far {np.mean(f1[:s + 1] >= f_min):.4f}")
    # the reduced model against full solves of uncertainty/structural.py's model, and rho's spread (k and 2 k), on a few samples
    full, ratios, rom_err = [], [], []
    if check_samples:
        us = UncertainStructure.from_design(design, v, inputs, segments=k, n_modes=design.n_modes)
        fine = UncertainStructure.from_design(design, v, inputs, segments=2 * k, n_modes=design.n_modes)
        for s in range(min(check_samples, samples)):
            fk, f2k = us.sample(p[s]).f_hz, fine.sample(p[s]).f_hz
            full.append(float(min(fk)))
            rom_err.append(abs(f1[s] / rho - full[-1]) / full[-1])
            ratios.append(float(min(richardson(fk, f2k, design.config.segments.richardson_order)) / min(fk)))
    spread = float(max(abs(r - rho) for r in ratios)) if ratios else None
    n_ok = int(np.sum(f1 >= f_min))
    lo, hi = clopper_pearson(n_ok, samples)
    tol = (spread or 0.0) + (max(rom_err) if rom_err else 0.0)
    band = int(np.sum(np.abs(f1 - f_min) <= tol * f1)) if ratios else None
    return {"samples": samples, "seed": seed, "segments": k, "method": "reduced model (Rayleigh-Ritz) at k, times rho",
            "basis_size": int(rom.V.shape[1]),
            "ratio": rho, "ratio_samples": ratios, "ratio_spread": spread, "reduced_model_rel_error": rom_err,
            "samples_within_error_of_f_min": band, "p_meets_f_min": n_ok / samples, "p_meets_f_min_ci95": [lo, hi],
            "f1_mean_hz": float(np.mean(f1)), "f1_std_hz": float(np.std(f1, ddof=1)), "f1_p1_hz": float(np.quantile(f1, 0.01)),
            "first_order": {"f1_mean_hz": float(mo.freq[0] * rho), "f1_std_hz": float(mo.std[0] * rho)},
            "f1_hz": f1.tolist(), "wall_time_s": time.perf_counter() - t0}
