"""The uncertain inputs (data/uncertainty.json) as the reliability constraint's scatter, and the Monte Carlo check of a
reliability-based optimum on the converged model.

`scatter_of` maps every input of an InputSet onto optimize/design/reliability.ScatterInput (the same parts of the affine
model that uncertainty/structural.py scales), with the first-order standard deviation dT/dz at z = 0 (`slope_at_nominal`):
the constraint linearises f in the standard normal space at the nominal, so mu - beta sigma is the first-order
P-quantile of f whatever the marginals.

`mc_check` samples the inputs (seeded standard normals through InputSet.from_normal) and solves each sample on
reduced models (reliability.ReducedModel: K(p), M(p) exact, projected on the nominal modes and their first-order input
directions; a full k = 16 solve of the 20-unit ring is 4-8 s here, a reduced one ~1 ms). The converged f1 of a sample
is (default) the minimum of its modes extrapolated in k from the reduced models at 2 k and 4 k (k = segments.verify:
16 and 32 -> 32 and 64, model.richardson): per sample, so the lowest pair's two modes, which converge differently in
k, are each extrapolated, and the verification's error estimate (Richardson of k, 2 k against 2 k, 4 k) says how far
from converged that is; or ("ratio") the reduced k f1 times the nominal design's ratio rho = f1_converged / f1_k. On
`check_samples` of the samples the full model of uncertainty/structural.py (an independent assembly of K(p), M(p)) is
solved at the same k: the reduced models' error.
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


def _reduced_at(design: RingDesign, v: np.ndarray, scatter: tuple[ScatterInput, ...], angle_std: float, k: int):
    """(the Rayleigh-Ritz reduced model of design v at k elements per tube, its first-order moments)."""
    geo = design.geometry(v[0], v[1], k)
    sizing = design.sizing(v)
    h = GEOMETRY_STEP * max(abs(v[1]), 1e-3)
    angle = AngleScatter(design.geometry(v[0], v[1] + h, k).model, design.geometry(v[0], v[1] - h, k).model, h, angle_std)
    mo = moments(geo.model, sizing, list(scatter), design.n_modes, with_grad=False, angle=angle)
    slope = mo.dfdp[:, -1] * 8 * math.pi**2 * mo.freq  # d lambda / d angle
    return ReducedModel(geo.model, sizing, list(scatter), design.n_modes, slope), mo


def mc_check(design: RingDesign, v: np.ndarray, inputs: InputSet, f_min: float, samples: int, seed: int, check_samples: int = 3,
             verify_segments: int | None = None, show_progress: bool = True, converged: str = "richardson") -> dict:
    """Monte Carlo of f1 at design v on the converged model; P(f1 >= f_min) with its Clopper-Pearson 95 % interval, the
    sample mean and standard deviation of f1, the reduced model's measured error and the convergence in k.

    converged "richardson": every sample is solved on the reduced models at 2 k and 4 k (k = verify_segments) and its
    modes extrapolated (model.richardson, design.json's order), f1 = their minimum: a per-sample converged value, whose
    distance to the single-model k = 4 k f1 and the nominal verification's error estimate (k = k, 2 k, 4 k) are reported.
    converged "ratio": the reduced k model times the nominal Richardson ratio rho (module docstring), cheaper and blind
    to the lowest pair's two modes converging differently."""
    if converged not in ("richardson", "ratio"):
        raise InputError("converged", f"must be richardson or ratio, got '{converged}'")
    t0, c0 = time.perf_counter(), time.process_time()
    k = design.config.segments.verify if verify_segments is None else verify_segments
    order = design.config.segments.richardson_order
    ver = verify(design, v, k)
    rho = discretisation_ratio(ver)
    scatter, angle_std = scatter_of(inputs)
    ks = (2 * k, 4 * k) if converged == "richardson" else (k,)
    roms = {kk: _reduced_at(design, v, scatter, angle_std, kk) for kk in ks}
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((samples, len(inputs.random_index)))
    p = inputs.from_normal(z)
    names = inputs.names
    fac = [names.index(x.name) for x in scatter]
    ia = names.index(ANGLE) if ANGLE in names else None
    fk = {kk: np.zeros((samples, design.n_modes)) for kk in ks}
    what = f"Richardson of k = {ks[0]}, {ks[1]}" if converged == "richardson" else f"k = {k} times rho"
    with progress.current().stage(f"Monte Carlo of f1, N = {design.units}, {what} (reduced models)", total=samples, unit="samples") as st:
        for s in range(samples):
            for kk, (rom, _) in roms.items():
                fk[kk][s] = rom.frequencies(p[s, fac] - 1.0, float(p[s, ia]) if ia is not None else 0.0)
            if show_progress and (s + 1) % 200 == 0:
                st.update(s + 1)
    if converged == "richardson":
        f_conv = richardson(fk[ks[0]], fk[ks[1]], order)
        f1 = f_conv.min(axis=1)
        f1_fine = fk[ks[1]].min(axis=1)
    else:
        f1 = fk[k].min(axis=1) * rho
    # the reduced models against full solves of uncertainty/structural.py's model (an independent assembly) on a few samples
    rom_err, ratios = [], []
    if check_samples:
        for kk in ks:
            us = UncertainStructure.from_design(design, v, inputs, segments=kk, n_modes=design.n_modes)
            for s in range(min(check_samples, samples)):
                full = np.asarray(us.sample(p[s]).f_hz)
                rom_err.append(float(abs(fk[kk][s].min() - full.min()) / full.min()))  # f1, what the check uses
        if converged == "ratio":
            fine = UncertainStructure.from_design(design, v, inputs, segments=2 * k, n_modes=design.n_modes)
            for s in range(min(check_samples, samples)):
                f2k = np.asarray(fine.sample(p[s]).f_hz)
                ratios.append(float(min(richardson(fk[k][s] / 1.0, f2k, order)) / min(fk[k][s])))
    spread = float(max(abs(r - rho) for r in ratios)) if ratios else None
    mo_fine = roms[ks[-1]][1]  # first order (mode 1) on the finest model, carried to the converged one
    fine_nom = np.asarray(ver["frequencies_by_k_hz"][str(ks[-1])], float)
    conv_nom = richardson(np.asarray(ver["frequencies_by_k_hz"][str(ks[0])], float), fine_nom, order) if converged == "richardson" \
        else np.asarray(ver["frequencies_by_k_hz"][str(k)], float) * rho
    fo_mean, fo_std = float(conv_nom.min()), float(mo_fine.std[0] * conv_nom.min() / fine_nom.min())
    n_ok = int(np.sum(f1 >= f_min))
    lo, hi = clopper_pearson(n_ok, samples)
    out = {"samples": samples, "seed": seed, "segments": list(ks), "converged": converged,
           "method": (f"per-sample Richardson (order {order:g}) of the reduced models at k = {ks[0]}, {ks[1]}" if converged == "richardson"
                      else f"reduced model (Rayleigh-Ritz) at k = {k}, times rho"),
           "basis_size": int(next(iter(roms.values()))[0].V.shape[1]), "ratio": rho, "ratio_samples": ratios, "ratio_spread": spread,
           "reduced_model_rel_error": rom_err, "verification": {x: ver[x] for x in ("frequencies_hz", "frequencies_by_k_hz", "error_estimate_hz",
                                                                                 "relative_error_estimate", "observed_order")},
           "p_meets_f_min": n_ok / samples, "p_meets_f_min_ci95": [lo, hi],
           "f1_mean_hz": float(np.mean(f1)), "f1_std_hz": float(np.std(f1, ddof=1)), "f1_p1_hz": float(np.quantile(f1, 0.01)),
           "first_order": {"f1_mean_hz": float(fo_mean), "f1_std_hz": float(fo_std)}}
    if converged == "richardson":
        dev = (f1_fine - f1) / f1  # the 4 k model's f1 above the per-sample converged one
        tol = float(np.max(np.abs(dev)))
        out.update({"fine_model_excess_rel": {"mean": float(np.mean(dev)), "min": float(np.min(dev)), "max": float(np.max(dev))},
                    "p_meets_f_min_fine_model": float(np.mean(f1_fine >= f_min)),
                    "samples_within_fine_excess_of_f_min": int(np.sum(np.abs(f1 - f_min) <= tol * f1))})
    else:
        tol = (spread or 0.0) + (max(rom_err) if rom_err else 0.0)
        out["samples_within_error_of_f_min"] = int(np.sum(np.abs(f1 - f_min) <= tol * f1)) if ratios else None
    out.update({"f1_hz": f1.tolist(), "wall_time_s": time.perf_counter() - t0, "cpu_time_s": time.process_time() - c0})
    return out
