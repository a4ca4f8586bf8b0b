"""Material selection: the paper's pipeline (thermal filter, SVM, score) and performance indices with a Pareto front.

The paper trains an SVM on normalised mechanical properties to label materials "suitable" but does not
say where its labels come from. Here the label is a stated rule (`suitable`): specific modulus
E/rho >= SPECIFIC_MODULUS_MIN (twice that of structural metals, ~26e6 m^2/s^2: the ring's frequencies at
fixed geometry scale with sqrt(E/rho)) and |CTE| <= CTE_MAX (a 25 m ring soaked over 120 K then changes
radius by < 3 mm). The SVM (scikit-learn SVC, RBF, standardised features log E, log rho, log sigma_t,
CTE) is trained on those labels, so its cross-validated accuracy says how well it reproduces the rule,
nothing more. The score is our reading of "favoured high tensile strength and modulus and low density":
the sum of min-max normalised sigma_t and E minus normalised rho over the rows of the run that have all three.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from tsdtm_drake.config import Material, materials

SPECIFIC_MODULUS_MIN = 50e6  # m^2/s^2 (= Pa / (kg/m^3))
CTE_MAX = 2e-6  # 1/K
T_MIN_C, T_MAX_C = -100.0, 150.0  # the paper's LEO survival limits
FEATURES = ("log10 E", "log10 rho", "log10 sigma_t", "CTE (1e-6/K)")


def feature_vector(m: Material) -> np.ndarray | None:
    """SVM features, or None when a property is blank."""
    if None in (m.youngs_modulus, m.density, m.tensile_strength, m.cte):
        return None
    return np.array([math.log10(m.youngs_modulus), math.log10(m.density), math.log10(m.tensile_strength), m.cte * 1e6])


def suitable(m: Material) -> bool | None:
    """The documented label rule (module docstring); None when E, rho or CTE is blank."""
    if None in (m.youngs_modulus, m.density, m.cte):
        return None
    return m.youngs_modulus / m.density >= SPECIFIC_MODULUS_MIN and abs(m.cte) <= CTE_MAX


def thermal_filter(m: Material, t_min: float = T_MIN_C, t_max: float = T_MAX_C, unknown_passes: bool = False) -> tuple[bool, str]:
    """(passes, reason). Max service temperature must reach t_max; the min is checked where the source gives it.

    A blank max temperature fails unless `unknown_passes` (the what-if run); a blank min is noted, not failed,
    since the paper's own table has no min column and its filter could only have used the max.
    """
    if m.max_temperature_c is None:
        return unknown_passes, "max service temperature not in its source"
    if m.max_temperature_c < t_max:
        return False, f"max service temperature {m.max_temperature_c:g} C < {t_max:g} C"
    if m.min_temperature_c is not None and m.min_temperature_c > t_min:
        return False, f"min service temperature {m.min_temperature_c:g} C > {t_min:g} C"
    return True, "passes" + ("" if m.min_temperature_c is not None else " (min service temperature not in its source: unchecked)")


@dataclass
class SvmReport:
    n_train: int
    n_suitable: int
    cv_folds: int
    cv_accuracy: float
    cv_accuracy_std: float
    features: tuple[str, ...]


def train_svm(rows: list[Material], seed: int = 0, c: float = 10.0):
    """Standardised RBF SVC on the labelled rows; (fitted pipeline, SvmReport)."""
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    data = [(feature_vector(m), suitable(m)) for m in rows]
    data = [(x, y) for x, y in data if x is not None and y is not None]
    x = np.array([d[0] for d in data])
    y = np.array([d[1] for d in data], int)
    clf = make_pipeline(StandardScaler(), SVC(kernel="rbf", C=c, gamma="scale"))
    folds = int(min(5, np.bincount(y, minlength=2).min()))
    if folds >= 2:
        scores = cross_val_score(clf, x, y, cv=StratifiedKFold(folds, shuffle=True, random_state=seed))
        acc, std = float(scores.mean()), float(scores.std())
    else:  # one class has a single member: no stratified CV possible
        acc, std = float("nan"), float("nan")
    clf.fit(x, y)
    return clf, SvmReport(len(y), int(y.sum()), folds, acc, std, FEATURES)


def paper_score(rows: list[Material]) -> dict[str, float]:
    """sigma_t^ + E^ - rho^ with min-max normalisation over `rows` (module docstring)."""
    rows = [m for m in rows if None not in (m.youngs_modulus, m.density, m.tensile_strength)]
    if not rows:
        return {}
    cols = {k: np.array([getattr(m, k) for m in rows]) for k in ("tensile_strength", "youngs_modulus", "density")}

    def norm(v: np.ndarray) -> np.ndarray:
        span = np.ptp(v)
        return (v - v.min()) / span if span > 0 else np.zeros_like(v)

    s = norm(cols["tensile_strength"]) + norm(cols["youngs_modulus"]) - norm(cols["density"])
    return {m.name: float(v) for m, v in zip(rows, s, strict=True)}


@dataclass
class Selection:
    rows: list[dict]
    selected: str | None
    svm: SvmReport


def select(rows: list[Material] | None = None, unknown_passes: bool = False, seed: int = 0) -> Selection:
    """The paper's pipeline on `rows` (default: the whole database): filter -> SVM -> score -> best."""
    rows = list(materials().values()) if rows is None else rows
    clf, rep = train_svm(rows, seed)
    out = []
    for m in rows:
        ok, why = thermal_filter(m, unknown_passes=unknown_passes)
        f = feature_vector(m)
        svm = None if f is None else bool(clf.predict(f[None, :])[0])
        out.append({"name": m.name, "source": m.source, "verified": m.verified, "paper_row": m.paper_row, "class": m.material_class,
                    "laminate": m.laminate,
                    "passes_thermal_filter": ok, "filter_reason": why, "label_suitable": suitable(m), "svm_suitable": svm, "score": None})
    scores = paper_score(rows)  # normalised over every row with the three properties, as the SVM's features are
    for r in out:
        if r["passes_thermal_filter"] and r["svm_suitable"]:
            r["score"] = scores.get(r["name"])
    ranked = sorted((r for r in out if r["score"] is not None), key=lambda r: -r["score"])
    return Selection(out, ranked[0]["name"] if ranked else None, rep)


# ---- performance indices and the Pareto front ---------------------------------------------------------
INDICES = {
    "E/rho": "frequency of a given geometry (f ~ sqrt(E/rho)); also buckling-limited mass of a tube of fixed diameter, wall free",
    "E^0.5/rho": "buckling-limited mass of a tube of given length and load, diameter and wall scaled together (fixed D/t)",
    "E^(1/3)/rho": "buckling-limited mass of a tube of given length and load at a fixed minimum-gauge wall, diameter free",
    "1/|CTE|": "uniform-soak distortion (radius change = CTE dT R)",
    "k/|CTE|": "distortion under a through-ring gradient per unit heat flux (higher is better)",
}


def indices(m: Material) -> dict[str, float | None]:
    e, rho, a, k = m.youngs_modulus, m.density, m.cte, m.thermal_conductivity
    have = e is not None and rho is not None
    return {
        "E/rho": e / rho if have else None,
        "E^0.5/rho": math.sqrt(e) / rho if have else None,
        "E^(1/3)/rho": e ** (1 / 3) / rho if have else None,
        "1/|CTE|": (1 / abs(a) if a else math.inf) if a is not None else None,
        "k/|CTE|": (k / abs(a) if a else math.inf) if (a is not None and k is not None) else None,
    }


def pareto_front(points: list[tuple[str, float, float]]) -> list[str]:
    """Names not dominated when maximising both coordinates."""
    out = []
    for n, x, y in points:
        if not any((x2 >= x and y2 >= y) and (x2 > x or y2 > y) for _, x2, y2 in points):
            out.append(n)
    return out


def index_table(rows: list[Material] | None = None) -> list[dict]:
    rows = list(materials().values()) if rows is None else rows
    table = [{"name": m.name, "class": m.material_class, **indices(m)} for m in rows]
    pts = [(r["name"], r["E/rho"], -abs(m.cte)) for r, m in zip(table, rows, strict=True) if r["E/rho"] is not None and m.cte is not None]
    front = set(pareto_front(pts))
    for r in table:
        r["pareto_E/rho_vs_CTE"] = r["name"] in front
    return table


def as_dict(sel: Selection) -> dict:
    return {"materials": sel.rows, "selected": sel.selected, "svm": asdict(sel.svm)}
