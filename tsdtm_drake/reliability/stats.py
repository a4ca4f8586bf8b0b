"""Statistics of a study: the Clopper-Pearson interval of P(lock-up), percentiles, Spearman rank sensitivities, the summary."""

from __future__ import annotations

import math

import numpy as np

LOADS = ("peak_tension_N", "peak_latch_load_N", "peak_joint_force_N")


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided interval of a binomial proportion k / n, from the beta distribution's quantiles."""
    from scipy.stats import beta

    if n <= 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _floats(rows: list[dict], key: str) -> np.ndarray:
    vals = []
    for r in rows:
        v = r.get(key, "")
        try:
            vals.append(float(v))
        except (TypeError, ValueError):
            vals.append(math.nan)
    return np.array(vals, dtype=float)


def percentiles(x: np.ndarray, qs: tuple[int, ...]) -> dict:
    x = x[np.isfinite(x)]
    return {f"p{q}": (float(np.percentile(x, q)) if len(x) else None) for q in qs}


def sensitivity(rows: list[dict], inputs: list[str]) -> dict:
    """Spearman rank correlation of the lock-up time and each peak load against each input, over the locked samples (None
    where an input or output does not vary, or fewer than 3 samples locked)."""
    from scipy.stats import spearmanr

    locked = [r for r in rows if r["outcome"] == "locked"]
    out: dict = {}
    for y_key in ("time_s", *LOADS):
        y = _floats(locked, y_key)
        col = {}
        for name in inputs:
            x = _floats(locked, name)
            ok = np.isfinite(x) & np.isfinite(y)
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                col[name] = None
                continue
            col[name] = float(spearmanr(x[ok], y[ok]).statistic)
        out[y_key] = col
    return out


def summarise(rows: list[dict], inputs: list[str]) -> dict:
    """The summary's statistics of the rows (as read back from samples.csv or as returned by the runs)."""
    n = len(rows)
    k = sum(1 for r in rows if r["outcome"] == "locked")
    locked = [r for r in rows if r["outcome"] == "locked"]
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    lo, hi = clopper_pearson(k, n)
    out = {"samples": n, "lockups": k, "p_lockup": k / n if n else None, "p_lockup_ci95": [lo, hi],
           "time_s": percentiles(_floats(locked, "time_s"), (5, 50, 95))}
    for key in LOADS:
        out[key] = percentiles(_floats(rows, key), (50, 99))
    out["outcomes"] = outcomes
    out["sensitivity"] = {"method": "Spearman rank correlation over the locked samples", **sensitivity(rows, inputs)}
    return out


def running_p(rows: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(n, p, lo, hi) of P(lock-up) after each sample, in index order."""
    ok = np.array([r["outcome"] == "locked" for r in rows], dtype=int)
    k = np.cumsum(ok)
    n = np.arange(1, len(rows) + 1)
    ci = np.array([clopper_pearson(int(a), int(b)) for a, b in zip(k, n, strict=True)]).reshape(-1, 2)
    return n, k / n, ci[:, 0], ci[:, 1]
