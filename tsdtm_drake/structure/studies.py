"""Modal studies: the FE cross-check, segment convergence, the paper's size table, sensitivity and stiffness matching.

Each study returns a frozen result with `csv_rows()` (plain dicts) and `markdown()` renderers, so the
report and the analyses/ scripts print the same tables. Paper values come from
tsdtm_drake/data/reference/paper_values.json and are only ever shown beside ours.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.optimize import brentq

from tsdtm_drake import progress
from tsdtm_drake.config import paper_values
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.compare import ring_label
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.structure.config import StructureConfig
from tsdtm_drake.structure.elements import JointStiffness, build_structure, default_segments
from tsdtm_drake.structure.modal import ModalProblem, ModalResult, solve_eigen
from tsdtm_drake.structure.paper_model import ToyComparison, compare_toy

VARIANTS = ("with-links", "without-links")
BOUNDARIES = ("cantilever", "free")
FE_COMPARED_MODES = 6


def _freq_columns(freqs: tuple[float, ...]) -> dict[str, float]:
    return {f"f{i + 1}_hz": f for i, f in enumerate(freqs)}


def _first(r: ModalResult, n: int) -> ModalResult:
    """The first n modes of a result."""
    if len(r.frequencies_hz) <= n:
        return r
    return replace(r, frequencies_hz=r.frequencies_hz[:n], shapes=r.shapes[:, :n], descriptions=r.descriptions[:n],
                   effective_mass_fractions=r.effective_mass_fractions[:n], energy_fractions=r.energy_fractions[:n])


class ModelBank:
    """The structural models of a study, each built once, and its solves, each done once.

    A model is one (design, k, boundary, interface, pin centre): one plant, context and M (ModalProblem). A stiffness case
    on it changes only bushing constants in its context, so K is differentiated again but nothing is rebuilt. A solve is
    stored by (model, stiffness, beam factor): asking again for as many modes or fewer (descriptions only if it had them)
    returns the stored one. Sweeps of one stiffness field use that K is linear in it (`sweep`). Built models are kept
    while their degrees of freedom together stay under `dof_budget` (the least recently used goes first; its AutoDiff
    plant and K are dropped, a case that keeps its problem for drawing still can).
    """

    def __init__(self, config: StructureConfig | None = None, dof_budget: int = 110_000) -> None:
        self.config = config
        self.base = JointStiffness.default(config)
        self.dof_budget = dof_budget
        self._mechs: dict[RingSpec, Mechanism] = {}
        self._problems: dict[tuple, ModalProblem] = {}  # insertion order: least recently used first
        self._results: dict[tuple, ModalResult] = {}
        self.builds = self.solves = self.reused = 0

    def segments(self, segments: int | None) -> int:
        return default_segments(self.config) if segments is None else segments

    def mechanism(self, spec: RingSpec) -> Mechanism:
        if spec not in self._mechs:
            self._mechs[spec] = Mechanism(spec)
        return self._mechs[spec]

    def problem(self, spec: RingSpec, segments: int | None = None, boundary: str = "cantilever", interface=None,
                pin_centre: str = "first") -> ModalProblem:
        k = self.segments(segments)
        key = (spec, k, boundary, interface, pin_centre)
        p = self._problems.pop(key, None)
        if p is None:
            mech = self.mechanism(spec)
            js = replace(self.base, interface=interface)
            p = ModalProblem(mech, k, boundary, structure=build_structure(mech, k, boundary, js, self.config, pin_centre), config=self.config)
            self.builds += 1
            while self._problems and sum(q.spl.nv for q in self._problems.values()) + p.spl.nv > self.dof_budget:
                self._problems.pop(next(iter(self._problems))).release_memory()
        self._problems[key] = p
        return p

    def _key(self, spec: RingSpec, segments: int | None, boundary: str, js: JointStiffness, beam_factor: float, pin_centre: str) -> tuple:
        return (spec, self.segments(segments), boundary, js, float(beam_factor), pin_centre)

    def _stored(self, key: tuple, n: int, describe: bool) -> ModalResult | None:
        r = self._results.get(key)
        if r is not None and len(r.frequencies_hz) >= n and (not describe or all(r.descriptions[:n])):
            self.reused += 1
            return _first(r, n)
        return None

    def solve(self, spec: RingSpec, segments: int | None = None, boundary: str = "cantilever", n: int = 6, describe: bool = False,
              stiffness: JointStiffness | None = None, beam_factor: float = 1.0, pin_centre: str = "first") -> ModalResult:
        js = self.base if stiffness is None else stiffness
        key = self._key(spec, segments, boundary, js, beam_factor, pin_centre)
        hit = self._stored(key, n, describe)
        if hit is not None:
            return hit
        p = self.problem(spec, segments, boundary, js.interface, pin_centre)
        if p.beam_factor == beam_factor and p.stiffness == replace(js, hinge_torsion=p.stiffness.hinge_torsion):
            if p.stiffness.hinge_torsion != js.hinge_torsion:
                p.set_hinge_torsion(js.hinge_torsion)  # only the hinge springs change: no structure rebuilt
        else:
            p.set_stiffness(js, beam_factor)
        r = p.solve(n, describe_modes=describe)
        self.solves += 1
        self._results[key] = r
        return r

    def affine_k(self, p: ModalProblem, at: Callable[[float], tuple[JointStiffness, float]], t0: float, t1: float):
        """K(t) = K(t0) + (t - t0) (K(t1) - K(t0)) / (t1 - t0) for a field t that K is linear in (a spring constant, the beam
        factor): two AutoDiff stiffness matrices serve the whole sweep."""
        ks = []
        for t in (t0, t1):
            js, bf = at(t)
            p.set_stiffness(js, bf)
            ks.append(p.matrices()[1])
        slope = (ks[1] - ks[0]) / (t1 - t0)
        return lambda t: ks[0] + (t - t0) * slope

    def sweep(self, spec: RingSpec, segments: int | None, at: Callable[[float], tuple[JointStiffness, float]], values, n: int = 3,
              boundary: str = "cantilever") -> list[ModalResult]:
        """Solves over values of one field t (at(t) -> (stiffness, beam factor)), K linear in t; stored like `solve`'s."""
        keys = [self._key(spec, segments, boundary, *at(t), "first") for t in values]
        out = {t: self._stored(key, n, False) for t, key in zip(values, keys, strict=True)}
        todo = [t for t in values if out[t] is None]
        if len(todo) >= 2:
            p = self.problem(spec, segments, boundary, at(todo[0])[0].interface)
            k_of = self.affine_k(p, at, todo[0], todo[-1])
            for t, key in zip(values, keys, strict=True):
                if out[t] is None:
                    out[t] = self._results[key] = _first(p.solve_with(k_of(t), n, False), n)
                    self.solves += 1
        else:
            for t in todo:
                js, bf = at(t)
                out[t] = self.solve(spec, segments, boundary, n, stiffness=js, beam_factor=bf)
        return [out[t] for t in values]


def paper_f1(variant: str, aperture: float, units: int) -> float | None:
    """The paper's ANSYS f1 for this ring, or None (its table is for one unit count only)."""
    pv = paper_values()["modal_frequencies_hz"]
    return pv[variant].get(f"{aperture:g}") if units == pv["units"] else None


# ---- the FE cross-check ----------------------------------------------------------
@dataclass(frozen=True)
class FECheck:
    """The same ring in the PyNite frame model (fe_frame.py) beside the Drake frequencies."""

    fe_frequencies_hz: tuple[float, ...]
    relative_difference: tuple[float, ...]  # (Drake - FE) / FE per mode
    compared_modes: int  # modes in max_relative_difference
    fe_total_mass_kg: float
    fe_n_dof: int
    fe_wall_s: float

    @property
    def max_relative_difference(self) -> float:
        return float(np.max(np.abs(self.relative_difference[:self.compared_modes])))

    def as_dict(self) -> dict:
        return {"fe_frequencies_hz": list(self.fe_frequencies_hz), "relative_difference": list(self.relative_difference),
                "max_relative_difference": self.max_relative_difference, "compared_modes": self.compared_modes,
                "fe_total_mass_kg": self.fe_total_mass_kg, "fe_n_dof": self.fe_n_dof, "fe_wall_s": self.fe_wall_s}


def fe_check(problem: ModalProblem, result: ModalResult, elements_per_segment: int = 2) -> FECheck:
    """Solve the FE frame model with the problem's hinge, collar and boundary springs and compare mode by mode."""
    from tsdtm_drake.structure.fe_frame import frame_modes  # PyNite only when asked for

    js = problem.stiffness
    if js.interface is not None:
        raise InputError("check-fe", "the FE check models a clamped base post; it has no spacecraft interface spring")
    n = len(result.frequencies_hz)
    fe = frame_modes(problem.mech, n, hinge_stiffness=js.hinge_torsion, boundary=result.boundary, interface_stiffness=js.collar_slide,
                     elements_per_segment=elements_per_segment)
    ours, theirs = np.array(result.frequencies_hz), np.array(fe["frequencies_hz"][:n])
    rel = (ours - theirs) / theirs
    return FECheck(tuple(float(f) for f in theirs), tuple(float(x) for x in rel), int(min(FE_COMPARED_MODES, n)),
                   fe["total_mass_kg"], fe["n_dof"], fe["wall_s"])


# ---- convergence in k ------------------------------------------------------------
@dataclass(frozen=True)
class ConvergenceRow:
    variant: str
    units: int
    segments: int
    dof: int
    frequencies_hz: tuple[float, ...]
    max_change_from_previous: float | None  # largest relative change of f1..fn from the previous k
    wall_s: float

    def as_dict(self) -> dict:
        return {"variant": self.variant, "units": self.units, "segments": self.segments, "dof": self.dof,
                **_freq_columns(self.frequencies_hz), "max_change_from_previous": self.max_change_from_previous, "wall_s": self.wall_s}


@dataclass(frozen=True)
class ConvergenceStudy:
    rows: tuple[ConvergenceRow, ...]
    tol: float = 0.01

    def __add__(self, other: ConvergenceStudy) -> ConvergenceStudy:
        return ConvergenceStudy(self.rows + other.rows, self.tol)

    def cases(self) -> list[tuple[str, int]]:
        return list(dict.fromkeys((r.variant, r.units) for r in self.rows))

    def converged_segments(self, variant: str, units: int | None = None) -> int | None:
        """Smallest k whose first frequencies changed by less than tol from the previous k (None if none did)."""
        ok = [r.segments for r in self.rows if r.variant == variant and (units is None or r.units == units)
              and r.max_change_from_previous is not None and r.max_change_from_previous < self.tol]
        return min(ok) if ok else None

    def needed_segments(self, min_units: int = 3) -> int | None:
        """The k every ring case (units >= min_units) needs by the tol rule; None if one never converged."""
        ks = [self.converged_segments(v, u) for v, u in self.cases() if u >= min_units]
        return None if not ks or None in ks else max(ks)

    def csv_rows(self) -> list[dict]:
        return [r.as_dict() for r in self.rows]

    def markdown(self, title: str = "Convergence in elements per tube k (cantilever)", wall: bool = False) -> str:
        n = min(len(r.frequencies_hz) for r in self.rows)
        md = [f"### {title}", "", "| variant | units | k | DoF | " + " | ".join(f"f{i + 1} (Hz)" for i in range(n))
              + " | max change from previous k |" + (" wall (s) |" if wall else ""),
              "|---|---:|---:|---:|" + "---:|" * n + "---:|" + ("---:|" if wall else "")]
        for r in self.rows:
            ch = "" if r.max_change_from_previous is None else f"{100 * r.max_change_from_previous:.2f} %"
            md.append(f"| {r.variant} | {r.units} | {r.segments} | {r.dof} | " + " | ".join(f"{f:.4f}" for f in r.frequencies_hz[:n])
                      + f" | {ch} |" + (f" {r.wall_s:.1f} |" if wall else ""))
        need = self.needed_segments()
        if need is not None:
            md += ["", f"First k with every one of the first {n} changed by < {100 * self.tol:g} % from the previous k: {need} "
                   f"(default in tsdtm_drake/data/structure.json: {default_segments()})."]
        return "\n".join(md) + "\n"


def convergence(spec: RingSpec, ks=(1, 2, 4, 8, 16, 32), n: int = 6,
                config: StructureConfig | None = None, bank: ModelBank | None = None) -> ConvergenceStudy:
    """First n frequencies for each k, and the largest relative change from the previous k."""
    bank = ModelBank(config) if bank is None else bank
    rows, prev = [], None
    for k in ks:
        r = bank.solve(spec, k, "cantilever", n)
        f = np.array(r.frequencies_hz)
        change = None if prev is None else float(np.max(np.abs(f / prev - 1.0)))
        rows.append(ConvergenceRow(spec.variant, spec.units, k, r.n_dof, tuple(float(x) for x in f), change, r.timings_s["total"]))
        progress.note(f"convergence {spec.variant} k={k}: f1..f{n} = {' '.join(f'{x:.4f}' for x in f)} Hz"
             + ("" if change is None else f", max change {100 * change:.2f} %"))
        prev = f
    return ConvergenceStudy(tuple(rows))


# ---- the paper's size table -------------------------------------------------------
@dataclass(frozen=True)
class SizeRow:
    variant: str
    aperture_m: float
    mass_kg: float
    f1_hz: float
    f2_hz: float
    paper_f1_hz: float | None

    @property
    def deviation(self) -> float | None:
        return None if self.paper_f1_hz is None else self.f1_hz / self.paper_f1_hz - 1.0

    def as_dict(self) -> dict:
        return asdict(self) | {"deviation": self.deviation}


@dataclass(frozen=True)
class SizeFit:
    variant: str
    alpha_ours: float  # f1 ~ D^alpha
    alpha_paper: float | None
    mass_exponent_ours: float  # mass ~ D^beta


@dataclass(frozen=True)
class SizeTable:
    units: int
    rows: tuple[SizeRow, ...]
    fits: tuple[SizeFit, ...]

    def csv_rows(self) -> list[dict]:
        return [r.as_dict() for r in self.rows]

    def fit_dicts(self) -> list[dict]:
        return [asdict(f) for f in self.fits]

    def markdown(self) -> str:
        def opt(x: float | None, fmt: str) -> str:
            return "" if x is None else format(x, fmt)

        md = [f"### Paper's modal table: f1 against aperture ({self.units} units, cantilevered at one post)", "",
              "| variant | D (m) | mass (kg) | f1 ours (Hz) | f1 paper ANSYS (Hz) | deviation |", "|---|---:|---:|---:|---:|---:|"]
        md += [f"| {r.variant} | {r.aperture_m:g} | {r.mass_kg:.1f} | {r.f1_hz:.4f} | {opt(r.paper_f1_hz, 'g')} | "
               f"{'' if r.deviation is None else f'{100 * r.deviation:+.1f} %'} |" for r in self.rows]
        md += ["", "| variant | alpha ours (f ~ D^alpha) | alpha paper | mass ~ D^beta, ours |", "|---|---:|---:|---:|"]
        md += [f"| {f.variant} | {f.alpha_ours:.3f} | {opt(f.alpha_paper, '.3f')} | {f.mass_exponent_ours:.3f} |" for f in self.fits]
        return "\n".join(md) + "\n"


def size_table(apertures=(6.0, 15.0, 25.0, 30.0), segments: int | None = None, spec: RingSpec | None = None,
               variants=VARIANTS, config: StructureConfig | None = None, bank: ModelBank | None = None) -> SizeTable:
    """f1 (cantilever) for each aperture and variant beside the paper's ANSYS values; fitted f ~ D^alpha."""
    spec = RingSpec() if spec is None else spec
    bank = ModelBank(config) if bank is None else bank
    rows = []
    for variant in variants:
        for d in apertures:
            r = bank.solve(replace(spec, aperture=d, variant=variant), segments, "cantilever", 3)
            paper = paper_f1(variant, d, spec.units)
            rows.append(SizeRow(variant, d, r.total_mass_kg, r.frequencies_hz[0], r.frequencies_hz[1], paper))
            progress.note(f"size {variant} D={d:g} m: f1 {r.frequencies_hz[0]:.4f} Hz (paper {paper})")
    fits = []
    for variant in variants:
        sub = [r for r in rows if r.variant == variant]
        if len(sub) < 2:
            continue
        d = np.log([r.aperture_m for r in sub])
        have = [r for r in sub if r.paper_f1_hz]
        theirs = (float(np.polyfit(np.log([r.aperture_m for r in have]), np.log([r.paper_f1_hz for r in have]), 1)[0])
                  if len(have) > 1 else None)
        fits.append(SizeFit(variant, float(np.polyfit(d, np.log([r.f1_hz for r in sub]), 1)[0]), theirs,
                            float(np.polyfit(d, np.log([r.mass_kg for r in sub]), 1)[0])))
    return SizeTable(spec.units, tuple(rows), tuple(fits))


# ---- sensitivity -------------------------------------------------------------------
@dataclass(frozen=True)
class FrequencyCase:
    """One solved variant of a sensitivity study: a label, the CSV columns that define it, f1..fn."""

    variant: str
    label: str
    columns: tuple[tuple[str, object], ...]
    frequencies_hz: tuple[float, ...]

    def as_dict(self) -> dict:
        return {"variant": self.variant, **dict(self.columns), **_freq_columns(self.frequencies_hz)}


def hinge_sweep(spec: RingSpec, values=(1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8), segments: int | None = None, n: int = 3,
                config: StructureConfig | None = None, bank: ModelBank | None = None) -> list[FrequencyCase]:
    """f1..fn over the latched-hinge stiffness (one plant; K is linear in the hinge stiffness, so two K serve the sweep)."""
    bank = ModelBank(config) if bank is None else bank
    rows = []
    for k, r in zip(values, bank.sweep(spec, segments, lambda t: (replace(bank.base, hinge_torsion=t), 1.0), values, n), strict=True):
        rows.append(FrequencyCase(spec.variant, f"hinge stiffness {k:.0e} N m/rad", (("hinge_stiffness_Nm_per_rad", k),),
                                  tuple(r.frequencies_hz)))
        progress.note(f"hinge sweep {spec.variant} k_h={k:.0e}: f1 {r.frequencies_hz[0]:.4f} Hz")
    return rows


def section_sweep(spec: RingSpec, sections=("cfrp_tube_30x1", "cfrp_tube_40x1.5", "cfrp_tube_50x2"), segments: int | None = None,
                  config: StructureConfig | None = None, bank: ModelBank | None = None) -> list[FrequencyCase]:
    bank = ModelBank(config) if bank is None else bank
    rows = []
    for s in sections:
        r = bank.solve(replace(spec, section=s), segments, "cantilever", 3)
        rows.append(FrequencyCase(spec.variant, f"section {s} ({r.total_mass_kg:.0f} kg)", (("section", s), ("mass_kg", r.total_mass_kg)),
                                  tuple(r.frequencies_hz)))
        progress.note(f"section {spec.variant} {s}: f1 {r.frequencies_hz[0]:.4f} Hz, {r.total_mass_kg:.1f} kg")
    return rows


SOFT_FORCE, SOFT_TORQUE = 1e7, 1e5  # a realistic clevis (N/m, N m/rad) against the "rigid" 1e9 / 1e7 of structure.json


def stiffness_cases(base: JointStiffness) -> list[tuple[str, JointStiffness]]:
    """The documented joint stiffnesses and the alternatives whose effect the sensitivity study measures; the three
    'realistic' softenings each alone (pins, collar locks, segment shear), since together they mix three effects."""
    rigid = {"collar_force": base.collar_force_N_per_m, "collar_torque": base.collar_torque_Nm_per_rad, "shear": base.shear_N_per_m}
    return [("documented defaults", base),
            ("'rigid' joint stiffness x10", replace(base, force=10 * base.force, torque=10 * base.torque, collar_force=10 * rigid["collar_force"],
                                                   collar_torque=10 * rigid["collar_torque"], shear=10 * rigid["shear"])),
            (f"pins {SOFT_FORCE:.0e} N/m, {SOFT_TORQUE:.0e} N m/rad (collars, shear rigid)",
             replace(base, force=SOFT_FORCE, torque=SOFT_TORQUE, **rigid)),
            (f"collar locks {SOFT_FORCE:.0e} N/m, {SOFT_TORQUE:.0e} N m/rad", replace(base, collar_force=SOFT_FORCE, collar_torque=SOFT_TORQUE)),
            (f"segment shear {SOFT_FORCE:.0e} N/m", replace(base, shear=SOFT_FORCE)),
            ("collars free to slide", replace(base, collar_slide=0.0))]


SPLIT_CASES = 3  # stiffness_cases()[2:5]: the three softenings that the convergence in k is shown for


def modelling_choices(spec: RingSpec, segments: int | None = None,
                      config: StructureConfig | None = None, bank: ModelBank | None = None) -> list[FrequencyCase]:
    """f1..f6 under the documented joint choices and their alternatives (how much each choice matters)."""
    bank = ModelBank(config) if bank is None else bank
    base = bank.base
    rows = [_choice_row(spec, label, bank.solve(spec, segments, "cantilever", 6, stiffness=js)) for label, js in stiffness_cases(base)]
    rows.append(_choice_row(spec, "pins of three sprung to the post or collar (clevis) instead of the first link (star)",
                            bank.solve(spec, segments, "cantilever", 6, pin_centre="post")))
    itf = replace(base, interface=(1e7, 1e6))  # adds a spacecraft body: its own plant
    rows.append(_choice_row(spec, "spacecraft interface 1e7 N/m, 1e6 N m/rad", bank.solve(spec, segments, "cantilever", 6, stiffness=itf)))
    rows.append(_choice_row(spec, "free-free (no spacecraft)", bank.solve(spec, segments, "free", 6)))
    return rows


def _choice_row(spec: RingSpec, label: str, r: ModalResult) -> FrequencyCase:
    progress.note(f"choice {spec.variant} {label}: f1 {r.frequencies_hz[0]:.4f} Hz")
    return FrequencyCase(spec.variant, label, (("case", label),), tuple(r.frequencies_hz))


@dataclass(frozen=True)
class CaseConvergence:
    """The split stiffness cases against k: does each converge as the documented model does?"""

    rows: tuple[FrequencyCase, ...]  # columns: case, segments

    def csv_rows(self) -> list[dict]:
        return [r.as_dict() for r in self.rows]

    def markdown(self, label: str = "") -> str:
        md = [f"### The three softenings one at a time, against elements per tube k ({label}, cantilever)", "",
              "| variant | case | k | f1 (Hz) | f2 (Hz) | f3 (Hz) | max change of f1..f3 from the previous k |", "|---|---|---:|---:|---:|---:|---:|"]
        prev: dict[tuple[str, str], tuple[float, ...]] = {}
        for r in self.rows:
            c = dict(r.columns)
            key = (r.variant, c["case"])
            f = r.frequencies_hz[:3]
            ch = "" if key not in prev else f"{100 * max(abs(a / b - 1) for a, b in zip(f, prev[key], strict=True)):.2f} %"
            prev[key] = f
            md.append(f"| {r.variant} | {c['case']} | {c['segments']} | " + " | ".join(f"{x:.4f}" for x in f) + f" | {ch} |")
        return "\n".join(md) + "\n"


def case_convergence(spec: RingSpec, ks=(8, 16, 32), config: StructureConfig | None = None,
                     bank: ModelBank | None = None) -> CaseConvergence:
    """f1..f3 of the documented model and of each of the three softenings alone, at each k (the largest last)."""
    bank = ModelBank(config) if bank is None else bank
    cases = [stiffness_cases(bank.base)[0]] + stiffness_cases(bank.base)[2:2 + SPLIT_CASES]
    rows = []
    for k in ks:
        for label, js in cases:
            r = bank.solve(spec, k, "cantilever", 6, stiffness=js)  # 6: the convergence study reuses the documented case
            rows.append(FrequencyCase(spec.variant, label, (("case", label), ("segments", k)), tuple(r.frequencies_hz[:3])))
        progress.note(f"softenings {spec.variant} k={k}")
    rows.sort(key=lambda r: (r.variant, [c for c, _ in cases].index(r.label), dict(r.columns)["segments"]))
    return CaseConvergence(tuple(rows))


@dataclass(frozen=True)
class PaperMatch:
    """Which hinge stiffness, and which factor on the tubes' Young's modulus, would put f1 at the paper's value."""

    variant: str
    target_hz: float
    f1_hz: float  # ours at the documented stiffnesses
    f1_at_low_hz: float
    f1_at_high_hz: float
    low: float  # hinge-stiffness bracket, N m/rad
    high: float
    hinge_stiffness_Nm_per_rad: float | None
    why: str  # why no hinge stiffness matches ("" if one does)
    youngs_modulus_factor: float | None
    equivalent_youngs_modulus_GPa: float | None
    sqrt_factor_if_by_diameter: float | None

    def as_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        """One line for a progress note: the target, ours, and what would match it."""
        k = (f"hinge stiffness {self.hinge_stiffness_Nm_per_rad:.3g} N m/rad" if self.hinge_stiffness_Nm_per_rad is not None
             else f"no hinge stiffness in [{self.low:.0e}, {self.high:.0e}] N m/rad")
        e = "" if self.youngs_modulus_factor is None else f", or E x {self.youngs_modulus_factor:.3g}"
        return f"paper f1 {self.target_hz:.4g} Hz, ours {self.f1_hz:.4g} Hz: {k}{e}"


def match_hinge_stiffness(spec: RingSpec, target_hz: float, segments: int | None = None, lo: float = 1e2, hi: float = 1e9,
                          config: StructureConfig | None = None, bank: ModelBank | None = None) -> dict:
    """Hinge stiffness that puts f1 at target_hz, or why none does (f1 bounded by the rigid-hinge limit)."""
    bank = ModelBank(config) if bank is None else bank

    def f1(log_k: float) -> float:
        return bank.solve(spec, segments, "cantilever", 1, stiffness=replace(bank.base, hinge_torsion=10.0**log_k)).frequencies_hz[0]

    f_lo, f_hi = f1(math.log10(lo)), f1(math.log10(hi))
    out = {"f1_at_low_hz": f_lo, "f1_at_high_hz": f_hi, "low": lo, "high": hi}
    if not f_lo <= target_hz <= f_hi:
        return out | {"hinge_stiffness_Nm_per_rad": None,
                      "why": f"f1 stays within [{f_lo:.4f}, {f_hi:.4f}] Hz for hinge stiffness {lo:.0e}-{hi:.0e} N m/rad"}
    x = brentq(lambda lk: f1(lk) - target_hz, math.log10(lo), math.log10(hi), xtol=1e-4)
    return out | {"hinge_stiffness_Nm_per_rad": 10.0**x, "why": ""}


def match_bending_stiffness(spec: RingSpec, target_hz: float, segments: int | None = None, config: StructureConfig | None = None,
                            bank: ModelBank | None = None, rtol: float = 1e-6) -> dict:
    """Factor b on the tubes' Young's modulus (EA, EI, GJ; masses unchanged) that puts f1 at target_hz.

    K(b) = K(1) + (b - 1) dK/db is linear in b, so Newton on lambda1(b) = (2 pi target)^2 with the exact eigenvalue
    derivative d lambda / db = phi^T (dK/db) phi / phi^T M phi converges in a few eigensolves (no AutoDiff per step).
    """
    bank = ModelBank(config) if bank is None else bank
    f_1 = bank.solve(spec, segments, "cantilever", 1).frequencies_hz[0]
    p = bank.problem(spec, segments)
    guess = (target_hz / f_1) ** 2  # exact if f1 is set by the tubes alone (f ~ sqrt(E))
    k_of = bank.affine_k(p, lambda b: (bank.base, b), 1.0, guess)
    dk = k_of(2.0) - k_of(1.0)
    m = p.matrices()[0]
    lam_t = (2 * math.pi * target_hz) ** 2
    b, factor = guess, None
    for _ in range(12):
        lam, phi, _ = solve_eigen(k_of(b), m, 1, "cantilever")
        x = phi[:, 0]
        step = (lam[0] - lam_t) / float(x @ (dk @ x) / (x @ (m @ x)))
        b -= step
        if not (math.isfinite(b) and b > 0):
            break
        if abs(step) < rtol * b:
            factor = float(b)
            break
    e = p.mech.mat.youngs_modulus
    return {"f1_hz": f_1, "youngs_modulus_factor": factor, "equivalent_youngs_modulus_GPa": None if factor is None else factor * e / 1e9,
            "sqrt_factor_if_by_diameter": None if factor is None else math.sqrt(factor)}


def match_paper(spec: RingSpec, target_hz: float, segments: int | None = None, config: StructureConfig | None = None,
                bank: ModelBank | None = None) -> PaperMatch:
    bank = ModelBank(config) if bank is None else bank
    return PaperMatch(variant=spec.variant, target_hz=target_hz, **match_hinge_stiffness(spec, target_hz, segments, bank=bank),
                      **match_bending_stiffness(spec, target_hz, segments, bank=bank))


@dataclass(frozen=True)
class SensitivityStudy:
    label: str  # the ring, e.g. "25 m / 12 units"
    hinge: tuple[FrequencyCase, ...]
    sections: tuple[FrequencyCase, ...]
    choices: tuple[FrequencyCase, ...]
    matches: tuple[PaperMatch, ...] = ()
    softenings: CaseConvergence | None = None

    def paper_f1(self) -> dict[str, float]:
        return {m.variant: m.target_hz for m in self.matches}

    def choice_changes(self, variant: str) -> dict[str, tuple[float, ...]]:
        """Per joint choice of this variant, the relative change of f1..fn from the documented defaults."""
        rows = [r for r in self.choices if r.variant == variant]
        base = next((r for r in rows if r.label == "documented defaults"), None)
        if base is None:
            return {}
        return {r.label: tuple(f / b - 1.0 for f, b in zip(r.frequencies_hz, base.frequencies_hz, strict=False)) for r in rows}

    def markdown(self) -> str:
        md = [f"### Sensitivity of f1..f3 ({self.label}, cantilever)", "", "| variant | case | f1 (Hz) | f2 (Hz) | f3 (Hz) |",
              "|---|---|---:|---:|---:|"]
        md += [f"| {r.variant} | {r.label} | " + " | ".join(f"{f:.4f}" for f in r.frequencies_hz[:3]) + " |" for r in self.hinge + self.sections]
        if self.choices:
            n = min(len(r.frequencies_hz) for r in self.choices)
            md += ["", f"### Joint modelling choices ({self.label}): f1..f{n} and their change from the documented defaults", "",
                   "| variant | case | " + " | ".join(f"f{i + 1} (Hz)" for i in range(n)) + " | change of f1..f" + f"{n} |",
                   "|---|---|" + "---:|" * n + "---|"]
            for r in self.choices:
                ch = self.choice_changes(r.variant).get(r.label, ())
                md.append(f"| {r.variant} | {r.label} | " + " | ".join(f"{f:.4f}" for f in r.frequencies_hz[:n]) + " | "
                          + ("" if r.label == "documented defaults" else " ".join(f"{100 * c:+.2f}" for c in ch[:n]) + " %") + " |")
        if self.softenings is not None and self.softenings.rows:
            md += ["", self.softenings.markdown(self.label).rstrip()]
        if self.matches:
            md += ["", f"### What would give the paper's {self.label} values", "",
                   "| variant | paper f1 (Hz) | hinge stiffness that matches | tube stiffness factor that matches (E x) |", "|---|---:|---|---:|"]
            for m in self.matches:
                hk = m.why or f"{m.hinge_stiffness_Nm_per_rad:.3g} N m/rad"
                ef = "none in range" if m.youngs_modulus_factor is None else (
                    f"{m.youngs_modulus_factor:.2f} ({m.equivalent_youngs_modulus_GPa:.0f} GPa)")
                md.append(f"| {m.variant} | {m.target_hz} | {hk} | {ef} |")
        return "\n".join(md) + "\n"


def sensitivity(spec: RingSpec, variants=VARIANTS, segments: int | None = None, hinge_values=(1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8),
                sections=("cfrp_tube_30x1", "cfrp_tube_40x1.5", "cfrp_tube_50x2"),
                config: StructureConfig | None = None, bank: ModelBank | None = None, softening_ks=(8, 16, 32)) -> SensitivityStudy:
    """Hinge sweep, joint choices, the paper match, section sweep and the softenings against k, per variant; one model per
    case shared through `bank` (the documented model's solves are reused by every study that asks for them)."""
    bank = ModelBank(config) if bank is None else bank
    hinge, secs, choices, matches, soft = [], [], [], [], []
    k = bank.segments(segments)
    for v in variants:
        s = replace(spec, variant=v)
        hinge += hinge_sweep(s, hinge_values, segments, bank=bank)
        choices += modelling_choices(s, segments, bank=bank)
        target = paper_f1(v, spec.aperture, spec.units)
        if target is not None:
            matches.append(match_paper(s, target, segments, bank=bank))
            progress.note(f"match {v}: {matches[-1]}")
        secs += section_sweep(s, sections, segments, bank=bank)
        ks = tuple(sorted({x for x in softening_ks if x <= k} | {k}, reverse=True))  # the shared k first: its model is built
        if len(ks) > 1:
            soft += case_convergence(s, ks, bank=bank).rows
    return SensitivityStudy(ring_label(spec), tuple(hinge), tuple(secs), tuple(choices), tuple(matches), CaseConvergence(tuple(soft)))


# ---- the report's modal study ------------------------------------------------------
@dataclass(frozen=True)
class ModalCase:
    variant: str
    boundary: str
    problem: ModalProblem
    result: ModalResult
    fe: FECheck | None


@dataclass(frozen=True)
class ModalStudyPlan:
    """What the report's modal section computes; the defaults are the report's (several minutes on the default ring)."""

    spec: RingSpec = field(default_factory=RingSpec)
    variants: tuple[str, ...] = VARIANTS
    boundaries: tuple[str, ...] = BOUNDARIES
    n_modes: int = 10
    segments: int | None = None  # None: structure.json
    convergence_ks: tuple[int, ...] = (1, 2, 4, 8, 16, 32)
    apertures: tuple[float, ...] = (6.0, 15.0, 25.0, 30.0)
    hinge_values: tuple[float, ...] = (1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8)
    sections: tuple[str, ...] = ("cfrp_tube_30x1", "cfrp_tube_40x1.5", "cfrp_tube_50x2")
    toy_variant: str = "with-links"  # the paper's 1-DoF model is of the ring with links
    check_fe: bool = True

    def __post_init__(self) -> None:
        if not self.variants or not set(self.variants) <= set(VARIANTS):
            raise InputError("variants", f"must be a non-empty subset of {VARIANTS}, got {self.variants}")
        if not self.boundaries or not set(self.boundaries) <= set(BOUNDARIES):
            raise InputError("boundaries", f"must be a non-empty subset of {BOUNDARIES}, got {self.boundaries}")


@dataclass(frozen=True)
class ModalStudy:
    plan: ModalStudyPlan
    segments: int
    cases: tuple[ModalCase, ...]
    toy: ToyComparison
    convergence: ConvergenceStudy
    sizes: SizeTable
    sensitivity: SensitivityStudy

    @property
    def label(self) -> str:
        return ring_label(self.plan.spec)

    def case(self, variant: str, boundary: str) -> ModalCase | None:
        return next((c for c in self.cases if c.variant == variant and c.boundary == boundary), None)

    def summary(self) -> list[str]:
        out = []
        for c in self.cases:
            text = f"{c.variant}, {c.boundary}: f1 {c.result.frequencies_hz[0]:.4f} Hz"
            if c.fe is not None:
                text += (f" (FE {c.fe.fe_frequencies_hz[0]:.4f}), first {c.fe.compared_modes} within "
                         f"{100 * c.fe.max_relative_difference:.2f} % of the FE model")
            out.append(text)
        toy_case = self.case(self.toy_variant, "cantilever")
        if toy_case is not None:
            r, t = toy_case.result, toy_case.result.timings_s
            out.append(f"timings (k = {self.segments}, {r.n_dof} DoF): plant {t['plant']:.1f} s, M {t['mass']:.2f} s, "
                       f"K {t['stiffness']:.2f} s, eigensolve {t['eigen']:.2f} s")
        return out

    @property
    def toy_variant(self) -> str:
        return self.plan.toy_variant if self.plan.toy_variant in self.plan.variants else self.plan.variants[0]

    def other_antennas_markdown(self) -> str:
        md = ["### Other antennas (quoted from the paper, not computed here)", "", "| antenna | f (Hz), as quoted |", "|---|---:|"]
        md += [f"| {n} | {f} |" for n, f in paper_values()["other_antennas_hz"].items() if not n.startswith("_")]
        md += [f"| TSDTM {self.label} {self.toy_variant}, ours (cantilever, k = {self.segments}) | {self.toy.multibody_f1_hz:.4f} |"]
        return "\n".join(md) + "\n"


def modal_study(plan: ModalStudyPlan | None = None, config: StructureConfig | None = None,
                bank: ModelBank | None = None) -> ModalStudy:
    """Everything the report's modal section shows: modes and FE check per variant/boundary, the paper's 1-DoF
    model, convergence in k, the size table and the sensitivity study.

    One ModelBank serves them all: the documented model of each variant and boundary is built and solved once, and the
    convergence, size table, sweeps and joint choices reuse its solves and its plant (a stiffness case changes only the
    bushing constants in its context)."""
    plan = ModalStudyPlan() if plan is None else plan
    bank = ModelBank(config) if bank is None else bank
    k = bank.segments(plan.segments)
    cases, parts = [], []
    toy = None
    toy_variant = plan.toy_variant if plan.toy_variant in plan.variants else plan.variants[0]
    for variant in plan.variants:
        spec = replace(plan.spec, variant=variant)
        for boundary in plan.boundaries:
            res = bank.solve(spec, k, boundary, plan.n_modes, describe=True)
            prob = bank.problem(spec, k, boundary)
            cases.append(ModalCase(variant, boundary, prob, res, fe_check(prob, res) if plan.check_fe else None))
            progress.note(f"modes {variant} {boundary}: f1 {res.frequencies_hz[0]:.4f} Hz")
        if variant == toy_variant:  # the 1-DoF model is of the cantilevered ring, also if the plan asked only for free-free
            toy = compare_toy(bank.problem(spec, k), bank.solve(spec, k, "cantilever", 1).frequencies_hz[0])
        # this variant's studies together, so its models are still built when the next study asks (bank.dof_budget)
        parts.append((sensitivity(plan.spec, (variant,), k, plan.hinge_values, plan.sections, bank=bank),
                      convergence(spec, plan.convergence_ks, bank=bank),
                      size_table(plan.apertures, k, spec=plan.spec, variants=(variant,), bank=bank)))
    joined = (tuple(x for p in parts for x in getattr(p[0], f)) for f in ("hinge", "sections", "choices", "matches"))
    sens = SensitivityStudy(ring_label(plan.spec), *joined, CaseConvergence(tuple(r for p in parts for r in p[0].softenings.rows)))
    conv = ConvergenceStudy(tuple(r for p in parts for r in p[1].rows))
    sizes = SizeTable(plan.spec.units, tuple(r for p in parts for r in p[2].rows), tuple(f for p in parts for f in p[2].fits))
    progress.note(f"modal study: {bank.builds} models built, {bank.solves} solves, {bank.reused} reused")
    return ModalStudy(plan, k, tuple(cases), toy, conv, sizes, sens)
