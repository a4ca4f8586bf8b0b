"""Polynomial chaos of f1 with OpenTURNS: one sparse expansion per mode, f1 their minimum, Sobol indices from the expansion.

Variables: the random inputs' standard normals z (p = T(z), inputs.py), so the basis is Hermite in every variable (a
lognormal factor is smooth in z: exp(s z); a uniform through the normal CDF). Experimental design: the first N points
of a scrambled Sobol' sequence (seeded) in the unit cube, mapped to z; N doubles in rounds (design.json-free: the rounds
are `ROUNDS`, at most `MAX_EVALUATIONS` evaluations) until the expansions' leave-one-out Q2 and the f1 moments of two
successive rounds agree (`converged`). Each round fits, per mode, a least-squares expansion on the total-degree basis
of degree `DEGREE` with the terms chosen by LARS and the corrected leave-one-out error (OpenTURNS'
LeastSquaresMetaModelSelectionFactory), so the number of coefficients kept stays below N.

Mode crossing: the expansions are of the *tracked* modes (each sample's modes matched to the nominal ones by MAC,
structural.py `sample`), which are smooth through a crossing; the sorted f1 is not (a kink where two modes swap, which
a polynomial fits badly). f1 = min over the expanded modes, evaluated on a large sample of the expansions (the
metamodel: `METAMODEL_SAMPLES` points, seeded), which gives its mean, standard deviation, percentiles and P(f1 < f_min).
Expanded are the modes that can be the lowest: those whose nominal frequency is within `CANDIDATE_SIGMAS` first-order
standard deviations of f1's. Sobol indices of f1: analytic from its mode's expansion (OpenTURNS
FunctionalChaosSobolIndices) when one mode is the minimum in all but `MIN_SWITCH_FRACTION` of the metamodel sample,
otherwise pick-freeze estimates (Martinez' correlation estimator) on the minimum of the expansions (`SOBOL_BASE` base points: cheap, the
expansions are polynomials), with a tolerance of about four standard errors in `sobol_tolerance`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtri
from scipy.stats import qmc

from tsdtm_drake.uncertainty.evaluate import cluster, evaluate
from tsdtm_drake.uncertainty.mc import summary
from tsdtm_drake.uncertainty.structural import UncertainStructure

MAX_EVALUATIONS = 200  # issue 22's budget
ROUNDS = (50, 100, 200)  # experimental design sizes tried in turn (nested: the first N Sobol' points)
DEGREE = 3  # total degree of the candidate basis (LARS keeps a sparse subset)
METAMODEL_SAMPLES = 2**17  # f1's distribution from the expansions: sampling error of P(1 %) ~ 3e-4
SOBOL_BASE = 2**16
CANDIDATE_SIGMAS = 8.0
MIN_SWITCH_FRACTION = 1e-3
MEAN_RTOL, STD_RTOL, Q2_MIN = 1e-4, 0.01, 0.999  # round-to-round agreement that stops the rounds


@dataclass
class ChaosResult:
    summary: dict
    f1_metamodel_hz: np.ndarray  # f1 on the metamodel sample (for the density of the figure)
    f1_design_hz: np.ndarray  # f1 at the experimental design (model evaluations)
    rounds: list[dict] = field(default_factory=list)


def _design_points(d: int, n: int, seed: int) -> np.ndarray:
    sob = qmc.Sobol(d, scramble=True, seed=seed)
    u = sob.random_base2(math.ceil(math.log2(max(n, 2))))[:n]
    return ndtri(np.clip(u, 1e-12, 1 - 1e-12))


def _fit(z: np.ndarray, y: np.ndarray):
    import openturns as ot

    d = z.shape[1]
    basis = ot.OrthogonalProductPolynomialFactory([ot.HermiteFactory()] * d)
    size = basis.getEnumerateFunction().getBasisSizeFromTotalDegree(DEGREE)
    sel = ot.LeastSquaresMetaModelSelectionFactory(ot.LARS(), ot.CorrectedLeaveOneOut())
    algo = ot.FunctionalChaosAlgorithm(ot.Sample(z), ot.Sample(y[:, None]), ot.JointDistribution([ot.Normal()] * d),
                                       ot.FixedStrategy(basis, size), ot.LeastSquaresStrategy(sel))
    algo.run()
    res = algo.getResult()
    # leave-one-out Q2 of the selected basis (hat-matrix residuals r_i / (1 - h_ii))
    psi = np.column_stack([np.asarray(f(ot.Sample(z))).ravel() for f in res.getReducedBasis()])
    q, _ = np.linalg.qr(psi)
    h = np.einsum("ij,ij->i", q, q)
    coef = np.asarray(res.getCoefficients()).ravel()
    r = y - psi @ coef
    var = float(np.var(y))
    q2 = 1.0 - float(np.mean((r / np.maximum(1 - h, 1e-12)) ** 2)) / var if var > 0 else 1.0
    return res, q2, len(coef)


def _metamodel(results, z: np.ndarray) -> np.ndarray:
    import openturns as ot

    zs = ot.Sample(z)
    return np.column_stack([np.asarray(r.getMetaModel()(zs)).ravel() for r in results])


def density_from(model: UncertainStructure, z: np.ndarray, ev, seed: int, f_min: float, budget: int = MAX_EVALUATIONS) -> dict:
    """The chaos of f1 fitted to evaluations already made (the first `budget` of a Monte Carlo's: z its standard normals,
    ev its Evaluations), the same per-mode expansions as `run` on a random instead of a Sobol' design, no new model
    evaluation: {"f1_hz": f1 on the metamodel sample (for a density), "summary": its moments and P(f1 < f_min),
    "evaluations", "q2_loo"}."""
    from tsdtm_drake.uncertainty.first_order import branch_statistics

    n = min(budget, len(z))
    mu, sd = branch_statistics(model)
    f1_0 = float(np.min(mu))
    cand = np.flatnonzero(mu <= f1_0 + CANDIDATE_SIGMAS * max(float(sd[np.argmin(mu)]), 1e-12 * f1_0))
    y = ev.tracked_hz[:n][:, cand]
    if not np.all(np.isfinite(y)):
        y = ev.f_hz[:n, :1]
    fits = [_fit(z[:n], y[:, j]) for j in range(y.shape[1])]
    zm = np.random.default_rng(seed).standard_normal((METAMODEL_SAMPLES, z.shape[1]))
    f1m = _metamodel([f[0] for f in fits], zm).min(axis=1)
    s = summary(f1m, f_min)
    return {"f1_hz": f1m, "summary": {k: s[k] for k in ("f1_mean_hz", "f1_std_hz", "f1_p1_hz", "f1_p5_hz", "p_below_f_min")},
            "evaluations": n, "q2_loo": [f[1] for f in fits], "degree": DEGREE}


def run(model: UncertainStructure, seed: int, f_min: float, samples: int | None = None, workers: int | None = None,
        scheduler: str | None = None) -> ChaosResult:
    """The expansion of f1 (module docstring); `samples` fixes the experimental design's size instead of the rounds."""
    import openturns as ot

    t0, c0 = time.perf_counter(), time.process_time()
    from tsdtm_drake.uncertainty.first_order import branch_statistics

    inputs = model.inputs
    ridx = inputs.random_index
    d = len(ridx)
    if d == 0:  # nothing scatters (--scatter 0): f1 is the nominal value, one evaluation
        f1 = float(model.reference().f_hz[0])
        s = summary(np.array([f1, f1]), f_min)
        out = {"method": "pce", "seed": seed, "f1_mean_hz": f1, "f1_std_hz": 0.0, "f1_p1_hz": f1, "f1_p5_hz": f1, "p_below_f_min": s["p_below_f_min"],
               "f_min_hz": f_min, "sobol_first": None, "sobol_total": None, "sobol_method": "no input scatters", "model_evaluations": 1,
               "wall_time_s": time.perf_counter() - t0, "cpu_time_s": time.process_time() - c0, "worker_cpu_s": 0.0, "converged": True}
        return ChaosResult(out, np.array([f1]), np.array([f1]))
    ref = model.reference()
    mu, sd = branch_statistics(model)
    f1_0 = float(np.min(mu))
    cand = np.flatnonzero(mu <= f1_0 + CANDIDATE_SIGMAS * max(float(sd[np.argmin(mu)]), 1e-12 * f1_0))
    sizes = [samples] if samples is not None else list(ROUNDS)
    z_all = _design_points(d, max(sizes), seed)
    f_all = np.zeros((0, model.n_modes))
    tr_all = np.zeros((0, model.n_modes))
    cpu = 0.0
    zm = np.random.default_rng(seed).standard_normal((METAMODEL_SAMPLES, d))
    rounds: list[dict] = []
    prev = None
    with cluster(workers, scheduler) as client:  # one cluster for every round
        for n in sizes:
            new = z_all[len(f_all):n]
            ev = evaluate(model, inputs.from_normal(new), label=f"chaos design ({n} points)", client=client)
            f_all, tr_all = np.vstack([f_all, ev.f_hz]), np.vstack([tr_all, ev.tracked_hz])
            cpu += ev.worker_cpu_s
            y = tr_all[:, cand]
            tracked = bool(np.all(np.isfinite(y)))
            if not tracked:  # a candidate mode left the lowest ones somewhere: expand the sorted f1 alone
                y = f_all[:, :1]
            fits = [_fit(z_all[:n], y[:, j]) for j in range(y.shape[1])]
            ym = _metamodel([f[0] for f in fits], zm)
            f1m = ym.min(axis=1)
            s = summary(f1m, f_min)
            row = {"evaluations": n, "q2": [f[1] for f in fits], "terms": [f[2] for f in fits], "f1_mean_hz": s["f1_mean_hz"],
                   "f1_std_hz": s["f1_std_hz"]}
            rounds.append(row)
            done = (prev is not None and min(row["q2"]) >= Q2_MIN
                    and abs(s["f1_mean_hz"] - prev["f1_mean_hz"]) <= MEAN_RTOL * abs(prev["f1_mean_hz"])
                    and abs(s["f1_std_hz"] - prev["f1_std_hz"]) <= STD_RTOL * max(prev["f1_std_hz"], 1e-300))
            prev = row
            if done:
                break
    # Sobol indices of f1
    which = ym.argmin(axis=1)
    counts = np.bincount(which, minlength=ym.shape[1])
    lowest = int(np.argmax(counts))
    first, total = np.zeros(len(inputs.names)), np.zeros(len(inputs.names))
    if counts[lowest] >= (1 - MIN_SWITCH_FRACTION) * len(which):
        si = ot.FunctionalChaosSobolIndices(fits[lowest][0])
        for c, j in enumerate(ridx):
            first[j], total[j] = si.getSobolIndex(c), si.getSobolTotalIndex(c)
        sobol_method, tol = "analytic, from the expansion of the mode that is f1", 1e-12
    else:
        results = [f[0] for f in fits]

        def g(x):
            return _metamodel(results, np.asarray(x)).min(axis=1)[:, None]

        fun = ot.PythonFunction(d, 1, func_sample=lambda x: ot.Sample(g(x)))
        ot.RandomGenerator.SetSeed(int(seed) % (2**31))
        dist = ot.JointDistribution([ot.Normal()] * d)
        xd = ot.SobolIndicesExperiment(dist, SOBOL_BASE).generate()
        alg = ot.MartinezSensitivityAlgorithm(xd, fun(xd), SOBOL_BASE)
        fo, to = np.asarray(alg.getFirstOrderIndices()), np.asarray(alg.getTotalOrderIndices())
        for c, j in enumerate(ridx):
            first[j], total[j] = fo[c], to[c]
        sobol_method = f"pick-freeze (Martinez, {SOBOL_BASE} base points) on the minimum of the mode expansions: modes swap as f1"
        tol = 4.0 / math.sqrt(SOBOL_BASE)  # ~4 standard errors of an estimator of a [0, 1] quantity with O(1) variance
    mc_only = ("f1_mean_se_hz", "f1_std_se_hz", "samples", "p_below_f_min_ci95")
    out = {"method": "pce", "seed": seed, **{k: v for k, v in s.items() if k not in mc_only},
           "sobol_first": dict(zip(inputs.names, first.tolist(), strict=True)), "sobol_total": dict(zip(inputs.names, total.tolist(), strict=True)),
           "sobol_method": sobol_method, "sobol_tolerance": tol, "model_evaluations": len(f_all), "wall_time_s": time.perf_counter() - t0,
           "cpu_time_s": time.process_time() - c0 + cpu, "worker_cpu_s": cpu,
           "expanded_modes": [int(c) + 1 for c in cand] if tracked else [1], "tracked_modes": tracked,
           "f1_mode_share": {str(int(cand[i]) + 1 if tracked else 1): float(counts[i] / len(which)) for i in range(len(counts))},
           "degree": DEGREE, "q2_loo": rounds[-1]["q2"], "terms": rounds[-1]["terms"], "rounds": rounds,
           "metamodel_samples": METAMODEL_SAMPLES, "reference_f_hz": ref.f_hz.tolist()}
    out["converged"] = bool(samples is None and done)
    return ChaosResult(out, f1m, f_all[:, 0], rounds)
