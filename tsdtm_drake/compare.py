"""Tables of our computed values beside the paper's, with the relative deviation."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .data import paper_values
from .envelope import storage
from .mechanism import RingSpec

QUANTITIES = [
    ("stretched_length_m", "Stretched length (m)"),
    ("deployed_height_m", "Deployed height (m)"),
    ("stowed_height_m", "Stowed height (m)"),
    ("deployed_diameter_m", "Deployed diameter (m)"),
    ("stowed_diameter_m", "Stowed diameter (m)"),
    ("deployed_volume_m3", "Deployed volume (m^3)"),
    ("stowed_volume_m3", "Stowed volume (m^3)"),
    ("storage_ratio_diameter", "Storage ratio (diameter)"),
    ("storage_ratio_height", "Storage ratio (height)"),
    ("storage_ratio_volume", "Storage ratio (volume)"),
]


@dataclass
class Row:
    table: str
    case: str
    quantity: str
    paper: float
    ours: float

    @property
    def deviation(self) -> float:
        return (self.ours - self.paper) / self.paper if self.paper else math.nan

    def as_dict(self) -> dict:
        return {"table": self.table, "case": self.case, "quantity": self.quantity, "paper": self.paper,
                "ours": round(self.ours, 6), "deviation_pct": round(100 * self.deviation, 2)}


def table1() -> list[Row]:
    s = storage(RingSpec())
    ref = paper_values()["table1_link_lengths_m"]
    return [Row("Table 1", "25 m, 12 units", k, v, s.link_lengths_m[k]) for k, v in ref.items()]


def _storage_rows(table: str, cases: dict[str, dict], spec_of) -> list[Row]:
    rows = []
    for case, paper in cases.items():
        s = storage(spec_of(case)).as_dict()
        for key, label in QUANTITIES:
            rows.append(Row(table, case, label, float(paper[key]), float(s[key])))
    return rows


def table2() -> list[Row]:
    pv = paper_values()["table2_25m"]
    return _storage_rows("Table 2", {f"{n} units": v for n, v in pv.items()},
                         lambda c: RingSpec(aperture=25.0, units=int(c.split()[0])))


def table5() -> list[Row]:
    pv = paper_values()["table5_with_links_12u"]
    return _storage_rows("Table 5", {f"{d} m": v for d, v in pv.items()},
                         lambda c: RingSpec(aperture=float(c.split()[0]), units=12))


def table6() -> list[Row]:
    pv = paper_values()["table6_without_links_12u"]
    return _storage_rows("Table 6", {f"{d} m": v for d, v in pv.items()},
                         lambda c: RingSpec(aperture=float(c.split()[0]), units=12, variant="without-links"))


def markdown(rows: list[Row], title: str) -> str:
    out = [f"### {title}", "", "| case | quantity | paper | ours | deviation |", "|---|---|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r.case} | {r.quantity} | {r.paper:g} | {r.ours:.4g} | {100 * r.deviation:+.2f} % |")
    return "\n".join(out) + "\n"
