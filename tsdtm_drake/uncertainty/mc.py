"""Monte Carlo of f1: n input vectors drawn from the inputs' joint distribution (seeded standard normals through each
input's map, inputs.py), evaluated on the structural model (evaluate.py: serially or on Dask workers, same numbers);
the mean, standard deviation, percentiles and P(f1 < f_min) with its Clopper-Pearson 95 % interval."""

from __future__ import annotations

import math
import time

import numpy as np
from scipy import stats

from tsdtm_drake.uncertainty.evaluate import Evaluations, evaluate
from tsdtm_drake.uncertainty.inputs import InputSet
from tsdtm_drake.uncertainty.structural import UncertainStructure

CONFIDENCE = 0.95


def standard_normals(inputs: InputSet, n: int, seed: int) -> np.ndarray:
    """n x (random inputs) standard normals of `seed` (PCG64): the same draw for the same seed, whatever evaluates it."""
    return np.random.default_rng(seed).standard_normal((n, len(inputs.random_index)))


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion k / n."""
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def summary(f1: np.ndarray, f_min: float) -> dict:
    """Moments, percentiles and P(f1 < f_min) of a sample of f1 (Hz), with the sampling errors of a Monte Carlo."""
    f1 = np.asarray(f1, float)
    n = len(f1)
    k = int(np.sum(f1 < f_min))
    std = float(np.std(f1, ddof=1)) if n > 1 else 0.0
    lo, hi = clopper_pearson(k, n)
    return {"f1_mean_hz": float(np.mean(f1)), "f1_std_hz": std, "f1_p1_hz": float(np.percentile(f1, 1)), "f1_p5_hz": float(np.percentile(f1, 5)),
            "p_below_f_min": k / n, "p_below_f_min_ci95": [lo, hi], "f_min_hz": f_min,
            "f1_mean_se_hz": std / math.sqrt(n),  # standard error of the mean
            "f1_std_se_hz": std / math.sqrt(2 * (n - 1)) if n > 1 else 0.0,  # of the std, for a near-normal f1
            "samples": n}


def run(model: UncertainStructure, n: int, seed: int, f_min: float, workers: int | None = None,
        scheduler: str | None = None) -> tuple[dict, Evaluations]:
    """The Monte Carlo of f1 with n samples (result dict, the evaluations)."""
    t0, c0 = time.perf_counter(), time.process_time()
    p = model.inputs.from_normal(standard_normals(model.inputs, n, seed))
    ev = evaluate(model, p, workers, scheduler, label="Monte Carlo samples")
    out = {"method": "mc", "seed": seed, **summary(ev.f1_hz, f_min), "model_evaluations": n, "wall_time_s": time.perf_counter() - t0,
           "cpu_time_s": time.process_time() - c0 + ev.worker_cpu_s, "worker_cpu_s": ev.worker_cpu_s,
           "workers": ev.workers, "scheduler": ev.scheduler,
           "sobol_first": None, "sobol_total": None, "sobol_about": "not estimated by the Monte Carlo (see --method pce)"}
    return out, ev
