"""`tsdtm compare`: every ring family at one aperture, material, tube section, winch and speed, one row each.

A row is computed through the same pipeline as the TSDTM's: mass and envelope from the Mechanism (model/envelope.py),
f1 of the cantilevered deployed ring on the Drake structural plant with and without the family's chord links, and a
deployment of one unit of the family's ring (its cable reeled by the same winch at the same speed) to lock-up, held,
and stowed again. The paper's Table 3 and its frequency table are shown beside, in a block labelled as quoted
(tsdtm_drake/data/reference/family_comparison.json), never as computed.

The deployment is of one unit per planar family (a ring's cycle takes minutes per family): one unit's stroke time is its
cable stroke over the reel speed plus the soft start, while a ring's is longer by its motion profile (docs/deployment.md).
A spatial family's row (the double ring, `spatial_row`) deploys its whole ring, which has no unit that stands for it;
each row's deployment_units, and the tables' and bar chart's labels, say which.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tsdtm_drake import progress
from tsdtm_drake.config import Family, data_root, families, load_catalog
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.envelope import storage
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

ROW_KEYS = ("family", "label", "units", "links", "links_per_unit", "mass_kg", "deployed_height_m", "stowed_diameter_m", "stowed_height_m",
            "storage_ratio_diameter", "storage_ratio_height", "storage_ratio_volume", "f1_hz", "f1_without_links_hz",
            "intermediate_time_s", "deploy_time_s", "cycle_time_s", "peak_tension_N", "deployment_units", "deployment_status",
            "min_mass_kg", "min_mass_status", "min_mass_reason", "mobility")
DEPLOYMENT_BASIS = ("one unit of each planar family's ring (units = 1, cut from the row's ring), its cable reeled at the common speed by "
                    "the common winch, deployed to lock-up, held, and stowed again; a ring's times are longer by its motion profile "
                    "and soft start (docs/deployment.md, docs/families.md); the double-ring truss (when named): its whole ring, one "
                    "cable per bay on the common winch, the same sequence (docs/double_ring.md); each row's deployment_units says which")


@dataclass(frozen=True)
class CompareCase:
    """What every row shares: aperture, material, tube section, winch speed and the structural model's k."""

    aperture: float
    units: dict[str, int]  # family -> N
    material: str | None = None
    section: str | None = None
    speed: float | None = None  # m/s; None: data/deployment.json
    segments: int | None = None  # None: data/structure.json
    deploy: bool = True
    min_mass: bool = False  # run optimize-design's min-mass for the families it can size (minutes each)
    names: tuple[str, ...] = ()  # the families, in the registry's order
    ring_deploy: tuple[str, ...] = ()  # families whose deployment columns are the whole ring's (default: one unit's)

    def spec(self, family: Family, **kw: Any) -> RingSpec:
        base = {"aperture": self.aperture, "units": self.units[family.name], "material": self.material, "section": self.section,
                "topology": family.topology}
        return RingSpec(**(base | kw))


def parse_units(items: list[str] | None, default: int) -> dict[str, int]:
    """--units-per-family FAMILY=N ... -> {family: N} for every family (default N for those not named)."""
    fams = tuple(families()) + tuple(load_catalog().spatial)  # the spatial families (data/units/spatial/) too
    out = dict.fromkeys(fams, default)
    for item in items or []:
        name, sep, n = item.partition("=")
        if not sep:
            raise InputError("units-per-family", f"expected FAMILY=N, got '{item}'")
        if name not in fams:
            raise InputError("units-per-family", f"unknown family '{name}' (known: {', '.join(fams)})")
        try:
            out[name] = int(n)
        except ValueError:
            raise InputError("units-per-family", f"N must be an integer, got '{n}' for {name}") from None
        if out[name] < 3:
            raise InputError("units-per-family", f"a ring needs N >= 3 units, got {out[name]} for {name}")
    return out


def quoted_paper() -> dict:
    """The paper's Table 3 and frequency table, as quoted (data/reference/family_comparison.json)."""
    d = json.loads((data_root() / "reference" / "family_comparison.json").read_text(encoding="utf-8"))
    return {"label": "QUOTED from the paper (Aamir et al.), not computed here", **d}


def _f1(mech: Mechanism, segments: int | None) -> float:
    from tsdtm_drake.structure.modal import ModalProblem

    return float(ModalProblem(mech, segments).solve(1, describe_modes=False).frequencies_hz[0])


def _deployment(case: CompareCase, family: Family, ring: RingSpec) -> dict:
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    keys = ("intermediate_time_s", "deploy_time_s", "cycle_time_s", "peak_tension_N")
    if not case.deploy:
        return dict.fromkeys(keys) | {"deployment_units": None, "deployment_status": "not run (--no-deploy)"}
    cfg = DeploymentConfig.load()
    if case.speed is not None:
        cfg = cfg.with_speed(case.speed)
    whole = family.name in case.ring_deploy
    n = ring.units if whole else 1
    mech = Mechanism(ring if whole else replace(ring, units=1, ring_units=ring.units))
    if "cable" not in family.topology or "chord_hinges" not in family.topology:
        return dict.fromkeys(keys) | {"deployment_units": None,
                                      "deployment_status": "not deployable yet: its unit file defines no deployment cable or chord hinges"}
    # a run that does not lock up, or does not stow again, is an outcome of the row, not an error of the command
    what = f"the ring of {n}: " if whole else ""  # one unit's status reads as before
    try:
        s = run_deployment(build_deployment(mech, cfg), cycle=True, progress=False, kinematics=False).summary
        status = f"{what}locked up and stowed again"
    except SolveError as e:
        try:  # the deployment alone: its lock-up times stand if only the stow failed
            s = run_deployment(build_deployment(mech, cfg), cycle=False, progress=False, kinematics=False).summary
        except SolveError as e2:
            return dict.fromkeys(keys) | {"deployment_units": n, "deployment_status": f"{what}failed: {e2}"}
        status = f"{what}locked up; the cycle failed: {e}"
    return {k: s.get(k) for k in keys} | {"deployment_units": n, "deployment_status": status}


def _min_mass(case: CompareCase, family: Family, spec: RingSpec) -> tuple[float | None, str, str]:
    """optimize-design's min-mass of the row's ring, members sized with its geometry fixed (aperture and angle), to
    design.json's f_min with its refinement and verification: (mass or None, status, reason). The status is the
    Solution's ("optimal", "feasible", "infeasible": none meets the requirements, e.g. a stowed bundle larger than the
    fairing), "not sizable" or "not run"."""
    from tsdtm_drake.optimize.design.model import design_for_spec

    # the bounds widened to hold the row's geometry: the SQP clips its start to them (a 5 m row would be sized at 25 m)
    return _sized(case, family.name, spec.units, family.sizable, family.sizable_why, lambda cfg: design_for_spec(spec, config=cfg))


def _sized(case: CompareCase, name: str, units: int, sizable: bool, why: str, make) -> tuple[float | None, str, str]:
    """_min_mass of the family `name` with its design model make(design.json's config)."""
    if not sizable:
        return None, "not sizable", f"the design optimiser cannot size this family: {why}"
    if not case.min_mass:
        return None, "not run", (f"not run (optimize-design min-mass takes minutes of SQP; `tsdtm compare --min-mass` or `tsdtm "
                                 f"optimize-design --family {name} --problem min-mass --fix-geometry --units {units}`)")
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.model import verification_label
    from tsdtm_drake.optimize.design.refine import Route
    from tsdtm_drake.optimize.design.sqp import Problem

    cfg = load_design_config()
    problem = Problem("min-mass", None, None, fix_geometry=True)
    sol = Route.from_config(cfg, problem).solve(make(cfg))
    f_min = cfg.requirements.f_min_hz
    if sol.status == "infeasible":
        return None, sol.status, (f"optimize-design found no design meeting data/design.json's requirements (f1 >= {f_min:g} Hz, the "
                                  f"fairing, buckling) at this geometry: {sol.message}")
    ver = sol.verified or {}
    f_ver = f", converged f1 {min(ver['frequencies_hz']):.5g} Hz ({verification_label(ver)})" if ver.get("frequencies_hz") else ""
    return float(sol.responses.mass), sol.status, (f"optimize-design min-mass ({sol.status}), f1 >= {f_min:g} Hz (design.json){f_ver}, "
                                                   "members sized with the row's aperture and angle fixed")


def family_row(case: CompareCase, family: Family) -> dict:
    """One family's row (see ROW_KEYS)."""
    spec = case.spec(family)
    mech = Mechanism(spec)
    st = storage(spec)
    n_links = len(mech.unit.active_links)
    row: dict[str, Any] = {"family": family.name, "label": family.label, "units": spec.units, "links": n_links * spec.units,
                           "links_per_unit": n_links, "mass_kg": mech.total_mass, "deployed_height_m": st.deployed_height_m,
                           "stowed_diameter_m": st.stowed_diameter_m, "stowed_height_m": st.stowed_height_m,
                           "storage_ratio_diameter": st.storage_ratio_diameter, "storage_ratio_height": st.storage_ratio_height,
                           "storage_ratio_volume": st.storage_ratio_volume}
    row["f1_hz"] = _f1(mech, case.segments)
    bare = "without-links" if "without-links" in family.topology.variants and spec.variant != "without-links" else None
    row["f1_without_links_hz"] = None
    if bare:
        try:
            row["f1_without_links_hz"] = _f1(Mechanism(case.spec(family, variant=bare)), case.segments)
        except SolveError:  # e.g. a variant that is a mechanism without its links: no elastic f1, a value of the row
            pass
    row |= _deployment(case, family, spec)
    row["min_mass_kg"], row["min_mass_status"], row["min_mass_reason"] = _min_mass(case, family, spec)
    row["mobility"] = family.mobility.get("statement", "")
    return {k: row[k] for k in ROW_KEYS}


def _source(name: str) -> dict:
    spatial = load_catalog().spatial
    if name in spatial:
        return {"label": spatial[name]["family"]["label"], "geometry_source": spatial[name]["family"]["_about"]}
    fam = families()[name]
    return {"label": fam.label, "geometry_source": fam.about}


def _spatial_ring(case: CompareCase, name: str, **kw: Any):
    from tsdtm_drake.model.families.double_ring import DoubleRing

    return DoubleRing(aperture=case.aperture, ring_units=case.units[name], material=case.material, section=case.section, **kw)


def spatial_row(case: CompareCase, name: str) -> dict:
    """The row of a spatial family (the double-ring truss: model/families/double_ring.py), the same quantities by its own
    models: mass and envelope in closed form, f1 of the ring cantilevered at its base corner on the Drake structural
    plant (structure/double_ring.py) with and without the radial pantographs, and one module reeled to lock-up
    (deployment/double_ring.py): its whole ring (one cable per bay on the common winch) deployed to lock-up, held and
    stowed again; a run that stalls or times out is the row's status. With --min-mass its min-mass sizing at the row's
    geometry (optimize/design/double_ring.py), as a planar row's."""
    from tsdtm_drake.deployment.double_ring import deploy
    from tsdtm_drake.structure.double_ring import drake_modes

    fam = load_catalog().spatial[name]["family"]
    dr = _spatial_ring(case, name)
    st = dr.storage()
    row: dict[str, Any] = {"family": name, "label": fam["label"], "units": dr.ring_units, "links": len(dr.bars),
                           "links_per_unit": len(dr.bars) // dr.ring_units, "mass_kg": dr.total_mass, "deployed_height_m": st.deployed_height_m,
                           "stowed_diameter_m": st.stowed_diameter_m, "stowed_height_m": st.stowed_height_m,
                           "storage_ratio_diameter": st.storage_ratio_diameter, "storage_ratio_height": st.storage_ratio_height,
                           "storage_ratio_volume": st.storage_ratio_volume}
    row["f1_hz"] = drake_modes(dr, 1, case.segments).frequencies_hz[0]
    row["f1_without_links_hz"] = drake_modes(_spatial_ring(case, name, variant="without-links"), 1, case.segments).frequencies_hz[0]
    keys = ("intermediate_time_s", "deploy_time_s", "cycle_time_s", "peak_tension_N")
    if not case.deploy:
        row |= dict.fromkeys(keys) | {"deployment_units": None, "deployment_status": "not run (--no-deploy)"}
    else:
        res = deploy(dr, cycle=True, speed=case.speed)
        done = {k: res.summary[k] if math.isfinite(res.summary[k]) else None for k in keys}
        what = f"whole ring, {res.summary['cables']} cables on one winch"
        status = {"stowed": f"locked up and stowed again ({what})",
                  "locked": f"locked up; did not stow again ({what})"}.get(res.status, f"did not lock up: {res.status} ({what})")
        row |= done | {"deployment_units": dr.ring_units, "deployment_status": status}
    from tsdtm_drake.optimize.design.double_ring import double_ring_design

    def make(cfg):  # the row's ring: its aperture, N, material and section; the bounds widened to hold its geometry
        return double_ring_design(dr.ring_units, case.aperture, material=case.material, section=case.section, config=cfg)

    opt = fam["optimizer"]
    row["min_mass_kg"], row["min_mass_status"], row["min_mass_reason"] = _sized(case, name, dr.ring_units, bool(opt["sizable"]),
                                                                                str(opt.get("why", "")), make)
    row["mobility"] = fam["mobility"]["statement"]
    return {k: row[k] for k in ROW_KEYS}


def compare_families(case: CompareCase) -> dict:
    """The comparison: shared inputs, one row per family (registry order), the quoted paper values beside."""
    fams = families()
    spatial = load_catalog().spatial
    names = case.names or tuple(fams)
    rows = []
    with progress.current().stage("families", total=len(names), unit="family") as st:
        for name in names:
            rows.append(spatial_row(case, name) if name in spatial else family_row(case, fams[name]))
            st.advance(note=name)
    d = load_catalog().defaults
    from tsdtm_drake.config import load_deployment

    dep = load_deployment()
    return {"aperture_m": case.aperture, "material": case.material or d.material, "section": case.section or d.section,
            "speed_m_s": case.speed if case.speed is not None else dep["simulation"]["speed_m_s"],
            "winch": {k: v for k, v in dep["winch"].items() if isinstance(v, (int, float))}, "segments": case.segments,
            "deployment_basis": DEPLOYMENT_BASIS + (f"; except the whole ring (every unit, one winch) for {', '.join(case.ring_deploy)} "
                                                    "(--deploy-ring; each row's deployment_units says which)" if case.ring_deploy else ""),
            "families": {n: _source(n) for n in names},
            "rows": rows, "paper": quoted_paper()}


# ---- table and figures ------------------------------------------------------------------------
COLUMNS = (("units", "N", "{:d}"), ("links", "links", "{:d}"), ("mass_kg", "mass (kg)", "{:.1f}"),
           ("stowed_diameter_m", "stowed Ø (m)", "{:.3f}"), ("stowed_height_m", "stowed h (m)", "{:.3f}"),
           ("storage_ratio_diameter", "ratio Ø", "{:.2f}"), ("storage_ratio_height", "ratio h", "{:.3f}"),
           ("storage_ratio_volume", "ratio V", "{:.1f}"), ("f1_hz", "f1 (Hz)", "{:.4f}"), ("f1_without_links_hz", "f1 no links (Hz)", "{:.4f}"),
           ("intermediate_time_s", "intermediate (s)", "{:.1f}"), ("deploy_time_s", "lock-up (s)", "{:.1f}"),
           ("cycle_time_s", "cycle (s)", "{:.1f}"), ("peak_tension_N", "peak tension (N)", "{:.1f}"), ("min_mass_kg", "min mass (kg)", "{:.1f}"))


def _cell(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return fmt.format(v)


def heading(result: dict) -> str:
    """The table's heading: the rings it is about ('25 m / 12 units', or '25 m / 12/18 units' where N differs by family),
    so a report section shows it as is, not with its design label appended again (report.publish.label_headings)."""
    ns = "/".join(str(n) for n in dict.fromkeys(r["units"] for r in result["rows"]))
    return (f"### Ring families at {result['aperture_m']:g} m / {ns} units ({result['material']}, {result['section']}, "
            f"{result['speed_m_s']:g} m/s)")


def markdown(result: dict) -> str:
    """The rows as a Markdown table, then the quoted paper values beside ours."""
    head = "| family | " + " | ".join(c[1] for c in COLUMNS) + " |"
    lines = [heading(result), "", head, "|---|" + "---:|" * len(COLUMNS)]
    for r in result["rows"]:
        lines.append(f"| {r['label']} | " + " | ".join(_cell(r[k], f) for k, _, f in COLUMNS) + " |")
    lines += ["", f"Deployment: {result['deployment_basis']}.", ""]
    ours = {r["family"]: r for r in result["rows"]}
    p = result["paper"]
    lines += [f"**{p['label']}** beside ours:", "", "| paper row | aperture (m) | N | quoted intermediate / lock-up / cycle (s) | "
              "ours: intermediate / lock-up / cycle (s), one unit unless marked |", "|---|---:|---:|---|---|"]
    for q in p["table3"]:
        r = ours.get(q["family"])
        mine = " / ".join(_cell(r[k], "{:.1f}") for k in ("intermediate_time_s", "deploy_time_s", "cycle_time_s")) if r else _absent(q)
        if r and (r["deployment_units"] or 1) > 1:
            mine += f" (whole ring, {r['deployment_units']} units)"
        lines.append(f"| {q['mechanism']} | {q['aperture_m']:g} | {q['units']} | "
                     f"{' / '.join(_cell(q[k], '{:g}') for k in ('intermediate_time_s', 'deploy_time_s', 'cycle_time_s'))} | {mine} |")
    lines += ["", f"| paper configuration | quoted f1 (Hz) | ours: f1 (Hz), {result['aperture_m']:g} m, N as above |", "|---|---:|---:|"]
    for q in p["frequencies_hz"]:
        r = ours.get(q["family"]) if q["family"] else None
        lines.append(f"| {q['configuration']} | {q['f1_hz']:g} | {_cell(r['f1_hz'], '{:.4f}') if r else _absent(q)} |")
    return "\n".join(lines) + "\n"


def _absent(quoted: dict) -> str:
    """Our cell beside a quoted row with no computed row: no family of that kind, or one left out of this comparison."""
    return "not modelled" if quoted["family"] is None else f"not in this comparison (--families {quoted['family']})"


def csv_rows(result: dict) -> list[dict]:
    return [{k: r[k] for k in ROW_KEYS} for r in result["rows"]]


def shapes_figure(case: CompareCase, names: tuple[str, ...], path: Path) -> Path:
    """Each family's unit deployed and stowed, in its own vertical plane, all to one scale (metres)."""
    import matplotlib.pyplot as plt

    from tsdtm_drake.outputs.figures import draw_unit
    from tsdtm_drake.outputs.io import save_figure

    fams = families()
    fig, axes = plt.subplots(2, len(names), figsize=(3.6 * len(names), 6.4), sharex=True, sharey=True, squeeze=False)
    spatial = load_catalog().spatial
    for j, name in enumerate(names):
        if name in spatial:
            dr = _spatial_ring(case, name, units=1)
            for i, (theta, what) in enumerate(((dr.deployed_angle, "deployed"), (dr.stowed_angle, "stowed"))):
                ax = axes[i][j]
                _draw_spatial_module(ax, dr, theta)
                ax.set_aspect("equal")
                ax.set_title(f"{spatial[name]['family']['label']}, {what}", fontsize=9)
                ax.grid(alpha=0.3)
            continue
        mech = Mechanism(case.spec(fams[name], units=1, ring_units=case.units[name]))
        for i, (s, what) in enumerate(((1.0, "deployed"), (0.0, "stowed"))):
            ax = axes[i][j]
            draw_unit(ax, mech, s, labels=False)
            ax.set_aspect("equal")
            ax.set_title(f"{fams[name].label}, {what}", fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axes.flat:
        ax.set_xlabel("x along the chord (m)")
    for row in axes:
        row[0].set_ylabel("y (m)")
    fig.suptitle(f"One unit of each family at {case.aperture:g} m (same scale; posts dashed)", fontsize=10)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def _draw_spatial_module(ax, dr, theta: float) -> None:
    """A spatial module's bars projected on its bay's vertical plane (x along the bay's chord from its centre, z up); the
    radial pairs, seen edge on from outside, lie along the corners' verticals (one colour per bar group)."""
    import numpy as np

    pos = dr.positions(theta)
    n = math.pi / dr.ring_units
    e1 = np.array([-math.sin(n), math.cos(n), 0.0])  # bay 0's chord direction
    centre = 0.5 * (pos[dr.hub("OT", 0)] + pos[dr.hub("OT", 1)])
    colours = {"outer_ring": "C0", "inner_ring": "C1", "radial": "C2"}
    for b in dr.bars:
        p = [pos[h] - centre for h in b.hubs]
        ax.plot([float(q @ e1) for q in p], [float(q[2]) for q in p], color=colours.get(b.group, "k"), lw=1.2)


BARS = (("mass_kg", "ring mass (kg)"), ("stowed_diameter_m", "stowed diameter (m)"), ("stowed_height_m", "stowed height (m)"),
        ("storage_ratio_volume", "storage ratio (volume)"), ("f1_hz", "f1 with links (Hz)"), ("f1_without_links_hz", "f1 without links (Hz)"),
        ("deploy_time_s", "lock-up (s), one unit unless marked"), ("peak_tension_N", "peak cable tension (N)"))


def bars_figure(result: dict, path: Path) -> Path:
    """A bar per family for each quantity of the table (a missing value is left out and marked)."""
    import matplotlib.pyplot as plt

    from tsdtm_drake.outputs.io import save_figure

    rows = result["rows"]
    labels = [r["label"] for r in rows]
    fig, axes = plt.subplots(2, 4, figsize=(13, 6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (key, title) in zip(axes.flat, BARS, strict=True):
        vals = [r[key] for r in rows]
        for i, v in enumerate(vals):
            if v is None:
                ax.text(i, 0, "n/a", ha="center", va="bottom", fontsize=8)
            else:
                ax.bar(i, v, color=colours[i % len(colours)])
                ax.text(i, v, f"{v:.3g}", ha="center", va="bottom", fontsize=8)
        if all(v is None for v in vals):
            ax.set_ylim(0, 1)
            ax.set_yticks([])
        ax.set_xlim(-0.6, len(rows) - 0.4)
        ticks = labels
        if key in ("deploy_time_s", "peak_tension_N"):  # the deployment's basis where it is not one unit (the double ring's ring)
            ticks = [f"{t}\n(whole ring, {r['deployment_units']})" if (r["deployment_units"] or 1) > 1 else t
                     for t, r in zip(labels, rows, strict=True)]
        ax.set_xticks(range(len(rows)), ticks, rotation=20, ha="right", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.margins(y=0.15)
    fig.suptitle(f"Ring families at {result['aperture_m']:g} m, {result['material']}, {result['section']} (computed)", fontsize=10)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


COMPARE_FILES = ("compare.json", "compare.csv", "compare.md", "shapes.png", "bars.png")


def write_compare(case: CompareCase, result: dict, out_dir: Path) -> dict[str, Path]:
    """The JSON, CSV and Markdown table and the two figures into out_dir (a result_dir's temporary folder)."""
    from tsdtm_drake.outputs.io import write_csv, write_json, write_text

    names = tuple(r["family"] for r in result["rows"])
    files = {"csv": write_csv(out_dir / "compare.csv", csv_rows(result)), "markdown": write_text(out_dir / "compare.md", markdown(result)),
             "shapes_png": shapes_figure(case, names, out_dir / "shapes.png"), "bars_png": bars_figure(result, out_dir / "bars.png")}
    files["json"] = write_json(out_dir / "compare.json", result)
    return files
