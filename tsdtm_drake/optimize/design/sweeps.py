"""Sweeps of the design problem: the best over the number of units and the tube materials, and the Pareto front of
minimum mass against f_min. Every candidate is solved by one `Route` (optimize/design/refine.py); an infeasible one
is a Solution with status "infeasible", kept beside the others."""

from __future__ import annotations

import math
from collections.abc import Callable

from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.design.model import RingDesign, fairing_misfit
from tsdtm_drake.optimize.design.refine import Route
from tsdtm_drake.optimize.design.sqp import Solution


def _better(a: Solution, b: Solution | None, kind: str) -> bool:
    """a beats b: lighter (min-mass) or a larger aperture (max-aperture); any feasible beats none."""
    return b is None or (a.responses.mass < b.responses.mass if kind == "min-mass" else a.v[0] > b.v[0])


def best_over_units(units: list[int], make: Callable[[int], RingDesign], route: Route) -> tuple[Solution | None, dict[int, Solution]]:
    """`route` for each N; the lightest feasible (min-mass) or the largest aperture (max-aperture) wins (None: every N is
    infeasible). Returns (best, {N: Solution})."""
    out = {n: route.solve(make(n)) for n in units}
    best = None
    for s in out.values():
        if not s.infeasible and _better(s, best, route.problem.kind):
            best = s
    return best, out


def best_over_materials(materials_: list[str], units: list[int], make: Callable[[int, str], RingDesign],
                        route: Route) -> tuple[Solution | None, dict[str, dict[int, Solution]]]:
    """best_over_units for each material (make(n, material) -> RingDesign); the best over all wins.
    Returns (best, {material: {N: Solution}})."""
    per: dict[str, dict[int, Solution]] = {}
    best = None
    for mat in materials_:
        b, per[mat] = best_over_units(units, lambda n, m=mat: make(n, m), route)
        if b is not None and _better(b, best, route.problem.kind):
            best = b
    return best, per


def correction_step_text(c: dict) -> str:
    """One correction step: requirement on the coarse model -> mass and fine f1 (an infeasible step has no mass)."""
    got = f"{c['mass_kg']:.2f} kg, f1 {min(c['frequencies_verified_hz']):.5g} Hz" if "mass_kg" in c else "infeasible on the SQP model"
    return f"{c['requirement_sqp_hz']:.5g} Hz -> {got}" + (" (least-infeasible point)" if c.get("least_infeasible_accepted") else "")


def pareto_sweep(units: list[int], f_list: list[float], make: Callable[[int], RingDesign], route: Route,
                 geometry: tuple[float, float] | None = None,
                 on_point: Callable[[dict, Solution | None], None] | None = None) -> tuple[list[dict], dict[int, list]]:
    """Minimum mass against f_min, one curve per N: `route` (its problem's f_min replaced) per point, each f_min warm-started
    from the previous one. geometry (D m, angle rad) fixes the geometry and sizes the members only (an N whose fixed
    geometry does not fit the fairing is infeasible at every f_min, found without an SQP); None leaves it free.
    on_point(row, solution or None) is called after every point. Returns the rows and, per N, the (f_min, mass) points
    that meet f_min on the verification model."""
    from dataclasses import replace

    rows: list[dict] = []
    curves: dict[int, list[tuple[float, float]]] = {}
    for n in units:
        curves[n] = []
        d = make(n)
        v0 = d.baseline()
        misfit: list[str] = []
        if geometry is not None:
            v0[0], v0[1] = geometry
            misfit = fairing_misfit(d, *geometry)
        for f in f_list:
            row = {"units": n, "f_min_hz": f, "geometry": "free" if geometry is None else "fixed"}
            if geometry is not None:
                row.update({"aperture_m": geometry[0], "deployed_angle_deg": math.degrees(geometry[1])})
            s = None
            if misfit:
                row["infeasible"] = f"infeasible at any sizing: {'; '.join(misfit)} ({geometry[0]:g} m, {math.degrees(geometry[1]):g} deg)"
            else:
                s = route.solve(d, v0, replace(route.problem, f_min=f, fix_geometry=geometry is not None))
                if s.infeasible and s.point == "least-infeasible":
                    row["infeasible"] = f"infeasible: {s.message}"
                    s = None
            if s is not None:
                ver = s.verified or {}
                k = ver.get("segments", d.segments)
                f_conv = min(ver["frequencies_hz"]) if ver else float(s.responses.freq[0])
                f_k = min(ver["frequencies_by_k_hz"][str(k)]) if "frequencies_by_k_hz" in ver else f_conv
                meets = ver.get("meets_f_min", f_conv >= f * (1 - 1e-9))
                row.update({"mass_kg": round(float(s.responses.mass), 3), "f1_converged_hz": f_conv, f"f1_k{k}_hz": f_k,
                            "f1_error_estimate_hz": (ver["error_estimate_hz"][ver["frequencies_hz"].index(f_conv)]
                                                     if "error_estimate_hz" in ver else None),  # the lowest mode's
                            "meets_f_min_verified": meets,
                            "within_tolerance": ver.get("within_tolerance"), "corrections": max(0, len(ver.get("corrections", [None])) - 1),
                            "stop": ver.get("stop"), "max_violation": s.max_violation,
                            "load_errors": " ".join(f"{x:.2g}" for x in s.load_errors),
                            "euler_margin_min": round(float(s.responses.euler_margin.min()), 6), "status": s.solver_status,
                            "iterations": s.iterations, "evaluations": s.evaluations,
                            "time_s": round(s.solve_time_s, 1), "active": "; ".join(s.active),
                            "requirement_sqp_hz": round(float(ver.get("requirement_sqp_hz", f)), 6),
                            "steps": "; ".join(correction_step_text(c) for c in ver.get("corrections", []))})
                if not geometry:
                    row.update({"aperture_m": float(s.v[0]), "deployed_angle_deg": math.degrees(float(s.v[1]))})
                if meets:
                    curves[n].append((f, float(s.responses.mass)))
                v0 = s.v
            rows.append(row)
            if on_point is not None:
                on_point(row, s)
    return rows, curves


def candidate_materials(names: str | None, default: str) -> list[str]:
    """--materials: None -> [default]; 'all-suitable' -> every row of materials.csv with E, density and Poisson's ratio that
    passes the thermal filter (optimize/design/materials.thermal_filter); else a comma-separated list of names."""
    from tsdtm_drake.config import material, materials

    if names is None:
        return [default]
    if names.strip().lower() == "all-suitable":
        from tsdtm_drake.optimize.design.materials import thermal_filter

        out = [m.name for m in materials().values()
               if None not in (m.youngs_modulus, m.density, m.poisson_ratio) and thermal_filter(m)[0]]
        if not out:
            raise InputError("materials", "no row of materials.csv has E, density and Poisson's ratio and passes the thermal filter")
        return out
    out = []
    for name in (n.strip() for n in names.split(",")):
        if not name:
            continue
        try:
            m = material(name)
        except InputError as e:  # an unknown name: the close matches, blamed on this option
            raise InputError("materials", str(e).split(": ", 1)[1]) from None
        if None in (m.youngs_modulus, m.density, m.poisson_ratio):
            raise InputError("materials", f"'{m.name}' lacks E, density or Poisson's ratio in materials.csv")
        out.append(m.name)
    if not out:
        raise InputError("materials", f"no material named in '{names}'")
    return out


def parse_units(units: int | None, units_range: str | None, default: int) -> list[int]:
    """--units N or --units-range A:B (inclusive, optional :STEP) -> the list of N to solve (None, None: [default])."""
    if units_range is None:
        n = default if units is None else units
        if not (isinstance(n, int) and n >= 3):
            raise InputError("units", f"must be an integer >= 3, got {n}")
        return [n]
    parts = units_range.split(":")
    try:
        a, b, *step = (int(p) for p in parts)
    except ValueError:
        raise InputError("units-range", f"must be A:B or A:B:STEP with integers, got '{units_range}'") from None
    s = step[0] if step else 1
    if len(parts) > 3 or a < 3 or b < a or s < 1:
        raise InputError("units-range", f"needs 3 <= A <= B and STEP >= 1, got '{units_range}'")
    return list(range(a, b + 1, s))
