"""Verification and refinement: an SQP optimum on the coarse model made to meet f_min on the converged model.

The verification (model.verify) is f1 converged in the elements per tube: Richardson's extrapolation of k = verify and
2 verify with the discretisation's known order, its error estimated from 4 verify. Min-mass is solved on a coarse
model (k elements per tube) with the geometry free, then the members are re-sized on the k = verify model
(`solve_refined`, the default route), and that sizing SQP is repeated with a raised requirement q until the
converged f1 meets f_min (`correct_to_verified`: the fixed point q -> q f_target / f_converged(q), then a secant and
Brent's method); for max-aperture, and min-mass with refine = 0, the raised-q SQP is the coarse one.
q is the root of a function that costs an SQP per value; `brent_step` gives the next q of Brent's method
(scipy.optimize.brentq) once the root is bracketed. See docs/design.md, *Elements per tube*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq

from tsdtm_drake.optimize.design.model import RingDesign, constraint_names, constraint_values, verification_label, verify
from tsdtm_drake.optimize.design.sqp import FEASIBLE_TOL, Problem, Solution, mark_infeasible, outcome, solve

F_RTOL = 1e-9  # f1 >= f_min (1 - F_RTOL) meets f_min: the eigensolver's relative accuracy
LOG_Q_TOL = 1e-5  # a requirement step below this (in log q) ends the correction


def brent_step(known: dict[float, float], a: float, b: float, xtol: float = LOG_Q_TOL) -> float | None:
    """The next abscissa at which Brent's method (scipy.optimize.brentq) on [a, b] evaluates f, given the values it has
    had (`known`: x -> f(x), with f(a) and f(b) of opposite signs); None when it has converged on them.

    brentq is deterministic: re-run on the known values it retraces its earlier steps exactly and reaches its first
    new abscissa, where the stand-in function answers 0; brentq takes that for a root and returns it at once. So each
    call costs no evaluation of f, and the sequence of calls is brentq's own (bisection safeguard included)."""
    x = float(brentq(lambda t: known.get(t, 0.0), a, b, xtol=xtol))
    return None if x in known else x


def extrapolate(points: list[tuple[float, float]]) -> float:
    """Before a bracket: the zero of the line through the last two (x, f) points (slope clipped to [0.3, 3], the range of
    f1 ~ q^p seen; slope 1, f1 proportional to the requirement, from a single point)."""
    x1, f1 = points[-1]
    slope = 1.0
    if len(points) > 1 and abs(x1 - points[-2][0]) > 1e-12:
        slope = float(np.clip((f1 - points[-2][1]) / (x1 - points[-2][0]), 0.3, 3.0))
    return x1 - f1 / slope


@dataclass(frozen=True)
class _Band:
    f_req: float
    margin: float
    over: float

    def meets(self, f: float) -> bool:
        return f >= self.f_req * (1 - F_RTOL)

    def within(self, f: float) -> bool:
        return self.meets(f) and f <= self.f_req * (1 + self.over)

    def residual(self, log_q: float, f: float) -> tuple[float, float]:
        """(log q, log f_fine - log target): the target f_min (1 + margin) sits inside the band."""
        return log_q, math.log(f) - math.log(self.f_req * (1 + self.margin))


def correct_to_verified(design: RingDesign, sol: Solution, problem: Problem, verify_segments: int,
                        max_corrections: int | None = None, requirement: float | None = None) -> Solution:
    """Make the optimum `sol` of `problem` meet f_min on the converged f1 from `verify_segments` up (model.verify), without overshoot.

    The discretisation error is design-dependent (k = 4 is within 0.3 % of k = 16 for the baseline tubes, ~10 % off
    for slender optimised ones). The SQP stays on the coarse model with a requirement q on its constrained modes; q is
    the root of f_fine(q) = f_min (1 + margin) in log q, f_fine the lowest frequency of the fine model at the SQP optimum
    for requirement q (increasing in q, not always continuous: the SQP can move to another local design). Until the
    root is bracketed q is extrapolated (`extrapolate`), then Brent's method picks it (`brent_step`). Each step is a
    warm-started SQP (geometry kept for min-mass) and one fine eigensolve. A step is accepted when
    f_min <= f_fine <= f_min (1 + overshoot) (margin and overshoot: design.json segments.verify_margin, verify_overshoot).
    A raised q whose coarse SQP is infeasible caps q (at q, or lower at the lowest coarse frequency of SNOPT's
    least-infeasible point, the most the coarse model reaches); the step is retried halfway (in log q) between the
    largest short q and the cap. That least-infeasible point is itself a candidate when it misses nothing but the
    coarse frequency requirement (`Solution.other_violation` ~ 0) and its f1 on the fine model meets f_min.
    It stops at an accepted step, after `max_corrections` SQPs, or when the step in q (or the gap to the cap) falls
    below LOG_Q_TOL. The result is the accepted step, else the lightest step that meets f_min on the fine model
    (`verified["within_tolerance"]` False); when no step meets f_min and a raised q was infeasible, an infeasible
    Solution naming the best f1 reached on the fine model; else the last step (`verified["meets_f_min"]` False). Every
    step is in `verified["corrections"]`, the reason it stopped in `verified["stop"]`. `requirement`: the one `sol` was
    solved for (None: f_min), the first step's q.
    """
    cfg = design.config
    band = _Band(problem.f_required(design), cfg.segments.verify_margin, cfg.segments.verify_overshoot)
    c = _Correction(design, replace(problem, fix_geometry=problem.kind == "min-mass"), band, verify_segments,
                    cfg.defaults.max_corrections if max_corrections is None else max_corrections, sol)
    q = band.f_req if requirement is None else requirement  # the requirement `sol` was solved for
    while True:
        ver, within = c.check(sol, q)
        if within:
            stop = f"f1 on {verification_label(ver)} within [f_min, f_min (1 + {band.over:g})]"
            break
        if c.n_corr >= c.max_corrections:
            stop = f"{c.max_corrections} corrections"
            break
        log_q = c.next_log_q(q, float(min(ver["frequencies_hz"])))
        if log_q is None:
            stop = f"requirement step below {LOG_Q_TOL:g}"
            break
        new, q = c.raised(sol, log_q)
        if new is None:
            if c.steps[-1].get("within_tolerance"):
                stop = (f"the least-infeasible point for the raised requirement {q:.5g} Hz has f1 on {verification_label(ver)} within "
                        "the band")
            else:
                stop = (f"the SQP for the raised requirement {q:.5g} Hz is infeasible" if c.failed is not None else
                        f"{c.max_corrections} corrections")
            break
        c.add(new)
        new.history = chained_history(sol.history, new.history)
        new.sqp_solves += sol.sqp_solves
        sol = new
    return c.result(sol, ver, q, stop)


class _Correction:
    """The state of `correct_to_verified`: its steps, the bracket of the root, the cap from infeasible raised requirements
    and the lightest step that meets f_min."""

    def __init__(self, design: RingDesign, problem: Problem, band: _Band, verify_segments: int, max_corrections: int, start: Solution):
        self.design, self.problem, self.band, self.k, self.max_corrections = design, problem, band, verify_segments, max_corrections
        self.steps: list[dict] = []
        self.points: list[tuple[float, float]] = []  # (log q, residual) of every SQP step, in order
        self.short: tuple[float, float] | None = None  # the largest q short of f_min
        self.above: tuple[float, float] | None = None  # the smallest q above the band
        self.bracket: tuple[float, float] | None = None  # fixed once found: Brent's interval
        self.known: dict[float, float] = {}
        self.best: tuple[Solution, dict, float] | None = None  # (solution, verification, q) of the lightest step meeting f_min
        self.failed: Solution | None = None  # SNOPT's least-infeasible point of the last infeasible raised requirement
        self.cap: float | None = None  # log of the smallest raised requirement whose SQP was infeasible
        self.low = 0.0  # log of the largest requirement known short (the last step's when none is)
        self.n_corr = 0
        self.total_s, self.total_ev, self.total_it = start.solve_time_s, start.evaluations, start.iterations

    def _keep(self, sol: Solution, ver: dict, q: float, within: bool) -> None:
        if self.best is None or within or sol.responses.mass < self.best[0].responses.mass:
            self.best = (sol, ver, q)

    def check(self, sol: Solution, q: float) -> tuple[dict, bool]:
        """Verify the SQP optimum for requirement q on the fine model and record the step: (verification, accepted)."""
        ver = verify(self.design, sol.v, self.k)
        f_fine = float(min(ver["frequencies_hz"]))
        converged = bool(ver.get("converged", True))  # an f1 not converged to segments.converged_rtol verifies nothing
        ok, within = self.band.meets(f_fine) and converged, self.band.within(f_fine) and converged
        self.steps.append({"step": len(self.steps), "requirement_sqp_hz": q, "mass_kg": sol.responses.mass,
                           "frequencies_sqp_k_hz": sol.responses.freq.tolist(), "frequencies_verified_hz": list(ver["frequencies_hz"]),
                           "evaluations": sol.evaluations, "iterations": sol.iterations, "solve_time_s": sol.solve_time_s,
                           "verify_time_s": ver["time_s"], "status": sol.solver_status, "meets_f_min": ok, "within_tolerance": within,
                           "max_violation": sol.max_violation, "load_errors": list(sol.load_errors), "sqp_solves_so_far": sol.sqp_solves})
        self.total_s += ver["time_s"]
        if ok:
            self._keep(sol, ver, q, within)
        return ver, within

    def next_log_q(self, q: float, f_fine: float) -> float | None:
        """The next requirement (log q) after a step that is not accepted; None when it would move by less than LOG_Q_TOL."""
        pt = self.band.residual(math.log(q), f_fine)
        self.points.append(pt)
        if pt[1] < 0 and (self.short is None or pt[0] > self.short[0]):
            self.short = pt
        if pt[1] > 0 and (self.above is None or pt[0] < self.above[0]):
            self.above = pt
        if self.bracket is None and self.short is not None and self.above is not None and self.above[0] > self.short[0]:
            self.bracket = (self.short[0], self.above[0])
            self.known = {self.short[0]: self.short[1], self.above[0]: self.above[1]}
        if self.bracket is not None:
            self.known[pt[0]] = pt[1]
            log_q = brent_step(self.known, *self.bracket)
            if log_q is None:
                return None
        else:
            log_q = extrapolate(self.points)
        self.low = self.short[0] if self.short is not None else pt[0]
        if self.cap is not None and log_q >= self.cap:  # below a requirement already found infeasible: bisect towards it
            log_q = 0.5 * (self.low + self.cap)
        return None if abs(log_q - pt[0]) < LOG_Q_TOL else log_q

    def raised(self, sol: Solution, log_q: float) -> tuple[Solution | None, float]:
        """The coarse SQP for requirement exp(log_q), warm-started at sol; an infeasible one caps q and is retried halfway (in
        log q) below the cap, its least-infeasible point kept as a candidate when the fine model accepts it.
        Returns (the new optimum or None, the last requirement tried)."""
        band = self.band
        q = math.exp(log_q)
        while self.n_corr < self.max_corrections:
            self.n_corr += 1
            q = math.exp(log_q)
            trial = solve(self.design, replace(self.problem, f_min=q), v0=sol.v)
            if not trial.infeasible:
                return trial, q
            # too high a requirement for the coarse model: step back (bisect in log q) and retry
            li = self.failed = trial
            self.cap = log_q if self.cap is None else min(self.cap, log_q)
            if float(min(li.responses.freq)) > math.exp(self.low):
                # SNOPT minimised the infeasibility: its point's lowest coarse frequency is (locally) the most the coarse
                # model reaches, so no requirement above it is feasible
                self.cap = min(self.cap, math.log(float(min(li.responses.freq))))
            ver_li = verify(self.design, li.v, self.k)
            f_li = list(ver_li["frequencies_hz"])
            # the least-infeasible point is a candidate design when the fine model's f1 meets f_min and it misses
            # nothing else (only the coarse model's raised frequency requirement)
            li_ok = band.meets(min(f_li)) and li.other_violation <= FEASIBLE_TOL and bool(ver_li.get("converged", True))
            li_within = li_ok and band.within(min(f_li))
            self.steps.append({"step": len(self.steps), "requirement_sqp_hz": q, "infeasible": li.message, "frequencies_verified_hz": f_li,
                               "meets_f_min": li_ok, "within_tolerance": li_within,
                               **({"least_infeasible_accepted": True, "mass_kg": li.responses.mass,
                                   "frequencies_sqp_k_hz": li.responses.freq.tolist(), "other_violation": li.other_violation}
                                  if li_ok else {})})
            if li_ok and (self.best is None or li_within or li.responses.mass < self.best[0].responses.mass):
                # feasible on everything the fine model verifies
                li.max_violation, li.feasible, li.status, li.binding, li.message = li.other_violation, True, "feasible", "", ""
                self.best = (li, ver_li, q)
            if li_within:
                break
            log_q = 0.5 * (self.low + self.cap)
            if self.cap - self.low < LOG_Q_TOL:
                break
        return None, q

    def add(self, new: Solution) -> None:
        self.total_s += new.solve_time_s
        self.total_ev += new.evaluations
        self.total_it = sum_known(self.total_it, new.iterations)

    def result(self, sol: Solution, ver: dict, q: float, stop: str) -> Solution:
        """The accepted or lightest passing step, else an infeasible one (docstring of correct_to_verified)."""
        band, f_req = self.band, self.band.f_req
        if self.best is None and self.failed is not None:
            f_seen = max((min(s_["frequencies_verified_hz"]) for s_ in self.steps if s_["frequencies_verified_hz"]), default=0.0)
            out = infeasible_on_fine(self.design, self.failed, self.k, f_req, f_seen, math.exp(self.cap))
            ver = verify(self.design, out.v, self.k)
        else:
            if self.best is not None:
                sol, ver, q = self.best
            out = sol
        ok = self.best is not None
        f_fine = float(min(ver["frequencies_hz"]))
        out.verified = {**ver, "meets_f_min": ok, "within_tolerance": ok and f_fine <= f_req * (1 + band.over), "f_min_hz": f_req,
                        "sqp_segments": self.design.segments, "margin": band.margin, "overshoot": band.over, "requirement_sqp_hz": q,
                        "corrections": self.steps, "stop": stop}
        out.solve_time_s, out.evaluations, out.iterations = self.total_s, self.total_ev, self.total_it
        if not out.infeasible and not ok:
            why = ("" if ver.get("converged", True) else
                   f", not converged to {ver['converged_rtol']:g} (estimate {ver['relative_error_estimate']:.2g})")
            mark_infeasible(out, "f1 >= f_min", f"'f1 >= f_min' is not met on {verification_label(ver)}: f1 {f_fine:.4g} Hz there{why} at "
                                                f"the last correction (required {f_req:g} Hz; {len(self.steps) - 1} corrections, stop: {stop})",
                            "sqp-optimum")
        return out


def infeasible_on_fine(design: RingDesign, li: Solution, verify_segments: int, f_req: float, f_fine_best: float = 0.0,
                       q: float | None = None) -> Solution:
    """SNOPT's least-infeasible point `li` for requirement q (default f_req) on the coarse model, marked infeasible with the
    best f1 reached on the fine model: the best of the corrections' (`f_fine_best`) and of `li` evaluated there. When
    that f1 meets f_min the binding requirement is the other constraint that fails there."""
    if li.binding and not li.binding.startswith("f"):  # a fairing, buckling or budget requirement: as the coarse SQP found it
        return li
    ver = verify(design, li.v, verify_segments)
    f16, on = max(f_fine_best, float(min(ver["frequencies_hz"]))), verification_label(ver)
    q = f_req if q is None else q
    raised = f"the raised requirement {q:.4g} Hz" if q > f_req * (1 + F_RTOL) else "the requirement"
    if f16 >= f_req * (1 - F_RTOL):  # the frequency is reached, but only where another constraint fails: name that one
        return mark_infeasible(li, li.other_worst, f"'{li.other_worst}' fails (margin {-li.other_violation:+.3g}) at every design found "
                                                   f"that meets f_min = {f_req:g} Hz on {on} (best f1 reached "
                                                   f"{f16:.4g} Hz there; {raised} is infeasible on k = {design.segments})")
    return mark_infeasible(li, "f1 >= f_min", f"'f1 >= f_min' cannot be met on {on} within the bounds (best f1 "
                                              f"reached {f16:.4g} Hz on {on} (required {f_req:g} Hz); {raised} is "
                                              f"infeasible on k = {design.segments}, {float(li.responses.freq[0]):.4g} Hz there at SNOPT's "
                                              f"least-infeasible point)")


def solve_refined(design: RingDesign, problem: Problem | None = None, refine_segments: int | None = None, verify_segments: int | None = None,
                  max_corrections: int | None = None, v0: np.ndarray | None = None) -> Solution:
    """SQP at the design's (small) k, optionally re-sized at `refine_segments` (min-mass only: the geometry fixed at the
    coarse optimum, the members sized on the finer model), then checked on the converged f1 of the `verify_segments`
    ladder (model.verify), and corrected until it meets f_min there (`correct_to_verified`: the sizing SQP repeated
    with a raised requirement). The first sizing SQP aims f_min (1 + verify_margin); the k = verify model's f1 is
    above the converged one (0.4 % for the default N = 20 optimum), so the first correction raises the requirement by
    the measured ratio f_target / f_converged, and the next steps (secant, Brent) reach the band
    [f_min, f_min (1 + verify_overshoot)]. The coarse stage is kept in `verified["coarse"]` when refined. None of
    refine / verify: no such stage."""
    problem = Problem() if problem is None else problem
    f_req = problem.f_required(design)
    coarse = solve(design, problem, v0=v0)
    if coarse.infeasible:
        if verify_segments and coarse.binding.startswith("f"):
            return infeasible_on_fine(design, coarse, verify_segments, f_req)
        return coarse
    sol, model, q0 = coarse, design, None
    refine = bool(refine_segments) and refine_segments != design.segments and problem.kind == "min-mass"
    if refine:
        model = design.resegmented(refine_segments)
        aim = replace(problem, fix_geometry=True)
        if verify_segments == refine_segments:
            aim = replace(aim, f_min=f_req * (1 + design.config.segments.verify_margin))
            q0 = aim.f_min
        sol = solve(model, aim, v0=coarse.v)
        if sol.infeasible:
            if sol.binding.startswith("f"):
                mark_infeasible(sol, "f1 >= f_min", f"'f1 >= f_min' cannot be met on the k = {refine_segments} model within the bounds at "
                                                    f"the k = {design.segments} optimum's geometry (best f1 reached "
                                                    f"{float(sol.responses.freq[0]):.4g} Hz (required {f_req:g} Hz); SNOPT: {sol.solver_status})")
            return sol
        sol.solve_time_s += coarse.solve_time_s
        sol.evaluations += coarse.evaluations
        sol.iterations = sum_known(sol.iterations, coarse.iterations)
        sol.history = chained_history(coarse.history, sol.history)
        g, _ = constraint_values(model, sol.responses, f_req)  # feasibility against f_min itself, not the margin aimed above it
        sol.max_violation, sol.worst = float(max(0.0, -g.min())), constraint_names(model)[int(np.argmin(g))]
        sol.feasible = sol.max_violation <= FEASIBLE_TOL
        sol.status = outcome(sol)
    if verify_segments:
        sol = correct_to_verified(model, sol, replace(problem, f_min=f_req) if refine else problem, verify_segments, max_corrections, q0)
    if sol is not coarse:
        sol.verified["coarse"] = {"segments": design.segments, "mass_kg": coarse.responses.mass, "frequencies_hz": coarse.responses.freq.tolist(),
                                  "evaluations": coarse.evaluations, "solve_time_s": coarse.solve_time_s, "status": coarse.solver_status,
                                  "active_constraints": coarse.active}
    return sol


def sum_known(a: int | None, b: int | None) -> int | None:
    return None if a is None or b is None else a + b


def chained_history(first: list[dict], then: list[dict]) -> list[dict]:
    """The evaluations of a later SQP stage after those of an earlier one, numbered on."""
    return first + [{**h, "eval": h["eval"] + len(first)} for h in then]


@dataclass(frozen=True)
class Route:
    """How a problem is solved: the SQP at the design's k, re-sized on `refine_segments`, checked (and corrected) on
    `verify_segments` (None: no such stage), at most `max_corrections` corrections (None: design.json's)."""

    problem: Problem = Problem()
    refine_segments: int | None = None
    verify_segments: int | None = None
    max_corrections: int | None = None

    @classmethod
    def from_config(cls, design_config, problem: Problem, refine_segments: int | None = None, verify_segments: int | None = None,
                    max_corrections: int | None = None) -> Route:
        """None: design.json's segments.refine / verify; 0: no such stage."""
        seg = design_config.segments
        refine = seg.refine if refine_segments is None else refine_segments
        verify_ = seg.verify if verify_segments is None else verify_segments
        return cls(problem, refine or None, verify_ or None, max_corrections)

    def solve(self, design: RingDesign, v0: np.ndarray | None = None, problem: Problem | None = None) -> Solution:
        return solve_refined(design, self.problem if problem is None else problem, self.refine_segments, self.verify_segments,
                             self.max_corrections, v0)
