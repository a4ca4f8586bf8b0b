"""The paper's designs through our model, and the table row of an optimum beside them."""

from __future__ import annotations

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.config import DesignConfig
from tsdtm_drake.optimize.design.model import RingDesign
from tsdtm_drake.optimize.design.sqp import Solution

PAPER_OPTIMISED_L1_M = 7.09  # the paper's optimised L1 (its optimisation table), quoted beside ours; not in paper_values.json


def paper_designs(segments: int | None = None, config: DesignConfig | None = None) -> list[dict]:
    """The paper's original (25 m) and optimised (27.3 m) ring through our model: its units, baseline tubes and angle.

    Our link lengths follow from D and the deployed angle (the closure geometry), so the paper's optimised
    lengths (L1 = 7.09 m ...) are not imposed; our L1 is listed beside them. Paper numbers only beside ours.
    """
    from tsdtm_drake.config import paper_values

    pv = paper_values()
    n = int(pv["modal_frequencies_hz"]["units"])
    rows = []
    for label, key in (("paper original", "original"), ("paper optimised", "optimised")):
        aperture, f_paper, l1_paper = _paper_design(pv, key, n)
        d = RingDesign(n, segments, config=config, spec=RingSpec(aperture=aperture, units=n))
        v = d.baseline()
        r = d.responses(v, with_grad=False)
        mech = Mechanism(d.spec)
        rows.append({"design": label, "aperture_m": aperture, "units": n, "deployed_angle_deg": d.spec.deployed_angle_deg,
                     "frequency_hz": float(r.freq[0]), "mass_kg": r.mass, "stowed_diameter_m": float(r.envelope[0]),
                     "stowed_height_m": float(r.envelope[1]), "deployed_height_m": float(r.envelope[2]),
                     "paper_frequency_hz": float(f_paper), "L1_m": float(mech.unit.link_lengths["L1"]), "paper_L1_m": l1_paper,
                     "segments": d.segments})
    rows[1]["paper_surrogate_frequency_hz"] = float(pv["optimised_27p3m"]["surrogate_f_hz"])
    return rows


def _paper_design(pv, key: str, n: int) -> tuple[float, float, float]:
    """(aperture m, the paper's f1 Hz, its L1 m) of the paper's original or optimised design."""
    if key == "original":
        d = float(pv["table2_25m"][str(n)]["deployed_diameter_m"])
        return d, pv["modal_frequencies_hz"]["with-links"][f"{d:g}"], pv["table1_link_lengths_m"]["L1"]  # Table 1 is the 25 m ring's
    opt = pv["optimised_27p3m"]
    return 2 * opt["radius_m"], opt["fe_f_hz"], PAPER_OPTIMISED_L1_M


def solution_row(label: str, sol: Solution) -> dict:
    d = sol.as_dict()
    return {"design": label, "aperture_m": d["design"]["aperture_m"], "units": sol.units, "deployed_angle_deg": d["design"]["deployed_angle_deg"],
            "frequency_hz": d["frequency_hz"], "mass_kg": d["mass_kg"], "stowed_diameter_m": d["stowed_diameter_m"],
            "stowed_height_m": d["stowed_height_m"], "deployed_height_m": d["deployed_height_m"], "paper_frequency_hz": None}
