"""optimize-design sizes every planar family: its member groups come from its unit file (family.optimizer.groups), the
sizing gradients are exact against central differences, a min-mass optimum meets f_min on the converged model with the
KKT conditions, `optimize-design --family` and `compare --min-mass` run on those families, and the TSDTM keeps its groups."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run, strict_loads
from sqp_helpers import assert_eigen_gradients, assert_margin_gradients, assert_mass_gradients, member_force_differences, resolve_kkt

from tsdtm_drake.model.mechanism import Mechanism, RingSpec

ROOT = Path(__file__).resolve().parent.parent
UNITS = ROOT / "tsdtm_drake" / "data" / "units"
TSDTM_GROUPS = ("main_scissor", "chord_links", "side_scissor", "supporting", "post")
NEW = ["double_scissor", "single_ring"]
GROUPS = {"double_scissor": ("main_scissor", "chord_links", "post"), "single_ring": ("longerons", "diagonals", "post")}
F_MIN = {"double_scissor": 0.5, "single_ring": 2.0}  # Hz: above the 3-unit 6 m optimum's buckling-sized f1, so f1 binds


def _config():
    """design.json with a 6 m aperture and a fairing a 3-unit ring fits (a three-unit ring stows tall)."""
    from tsdtm_drake.optimize.design.config import load_design_config

    return load_design_config().with_(requirements={"aperture_min_m": 6.0}, bounds={"aperture_m": (6.0, 8.0)},
                                      fairing={"height_m": 50.0, "diameter_m": 10.0})


def _design(family: str, segments: int = 3):
    from tsdtm_drake.optimize.design.model import RingDesign

    return RingDesign(3, segments, spec=RingSpec(aperture=6.0, units=3, topology=family), config=_config())


def test_the_tsdtm_sizes_the_five_groups_its_unit_file_names():
    """The TSDTM's groups (and so its design vector and constraints) are its unit file's, the same five as before."""
    from tsdtm_drake.config import load_catalog
    from tsdtm_drake.optimize.design import model, sizing
    from tsdtm_drake.optimize.design.model import RingDesign, constraint_names

    topo = load_catalog().topology("tsdtm")
    assert sizing.sized_groups(topo) == TSDTM_GROUPS == sizing.SIZED_GROUPS
    d = RingDesign(3, 2)
    assert d.groups == TSDTM_GROUPS and model.N_GROUPS == 5
    assert d.variables == model.VARIABLES == ("aperture_m", "deployed_angle_rad") + tuple(
        f"{g}_{p}" for g in TSDTM_GROUPS for p in ("od_m", "wall_m"))
    assert constraint_names(d)[-10:] == [f"Euler buckling {g}" for g in TSDTM_GROUPS] + [f"shell buckling {g}" for g in TSDTM_GROUPS]
    assert d.config == model.load_design_config()  # the TSDTM's optimizer block amends nothing of design.json


def test_the_groups_and_their_order_are_read_from_the_unit_file():
    """Reordering the unit file's groups reorders the design vector and nothing else: the same tubes per group give the same
    mass and f1; a unit file without the block, or naming a group no link has, is refused naming the family."""
    from tsdtm_drake.config import Topology
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.optimize.design.sizing import sized_groups

    raw = json.loads((UNITS / "double_scissor.json").read_text())
    block = raw["family"]["optimizer"]["groups"]
    order = ("post", "chord_links", "main_scissor")
    raw["family"]["optimizer"]["groups"] = {"_about": block["_about"], **{g: block[g] for g in order}}
    swapped = Topology.from_json("double_scissor", raw)
    assert sized_groups(swapped) == order
    a = RingDesign(3, 2, spec=RingSpec(aperture=6.0, units=3, topology="double_scissor"), config=_config())
    b = RingDesign(3, 2, spec=RingSpec(aperture=6.0, units=3, topology=swapped), config=_config())
    tubes = {"main_scissor": (0.05, 0.002), "chord_links": (0.03, 0.001), "post": (0.06, 0.0025)}
    va = np.r_[6.0, a.spec.deployed_angle, np.ravel([tubes[g] for g in a.groups])]
    vb = np.r_[6.0, b.spec.deployed_angle, np.ravel([tubes[g] for g in b.groups])]
    ra, rb = a.responses(va, with_grad=False), b.responses(vb, with_grad=False)
    assert ra.mass == pytest.approx(rb.mass, rel=1e-12) and ra.freq[0] == pytest.approx(rb.freq[0], rel=1e-8)
    for bad in ({}, {"_about": "x", "longerons": "none here"}):
        raw["family"]["optimizer"]["groups"] = bad
        with pytest.raises(InputError, match="double_scissor"):
            sized_groups(Topology.from_json("double_scissor", raw))


@pytest.mark.parametrize("family", NEW)
def test_a_planar_family_is_sizable_with_its_own_groups(family):
    from tsdtm_drake.config import families

    fam = families()[family]
    assert fam.sizable
    assert _design(family).groups == GROUPS[family]


@pytest.mark.parametrize("family", NEW)
def test_sizing_gradients_match_central_differences(family):
    """Frequencies (exact eigenvalue sensitivities), mass, member forces (adjoint) and buckling margins in every sizing
    variable, on the 3-unit ring with unequal tubes, against central differences. Steps as tests/test_design.py: 1e-3 x for
    the eigenvalues (their round-off ~1e-9 with the stiff joints), 1e-4 x for the forces, 1e-5 x for the margins."""
    d = _design(family, 2)
    v = d.baseline()
    v[0] = 6.0
    ng = len(d.groups)
    v[2::2] *= np.linspace(0.7, 1.3, ng)
    v[3::2] *= np.linspace(1.2, 0.8, ng)
    assert_eigen_gradients(d, v)

    f, jac = d.member_forces(v, with_grad=True, geometry_grad=False)
    numf = member_force_differences(d, v)
    assert numf.shape == jac.shape
    assert_mass_gradients(d, v)
    assert np.abs(jac[:, 2:]).max() > 0
    assert np.abs(numf - jac).max() <= 2e-5 * np.abs(jac).max()

    assert_margin_gradients(d, v, range(2, len(v)))


@pytest.mark.parametrize("family", NEW)
def test_geometry_gradient_without_eigensolves_matches_eigenvalue_differences(family):
    """The geometry columns (D, deployed angle) of the geometry-free problem: sizing.geometry_sensitivity from the models at
    +-h against central differences of the eigenvalues, the tolerance of tests/test_design.py's TSDTM case."""
    d = _design(family, 2)
    v = d.baseline()
    v[0] = 6.0
    v[2::2] *= np.linspace(0.7, 1.3, len(d.groups))
    fast = d.responses(v).d_freq[:, :2].copy()
    d.geometry_method = "eigen-fd"
    ref = d.responses(v).d_freq[:, :2]
    assert np.abs(fast - ref).max() <= 2e-5 * np.abs(ref).max()
    assert np.abs(ref[:, 1]).max() > 1.0  # the angle moves the frequencies


def _kkt_residuals(d, problem, sol):
    """Stationarity, complementarity, worst g and the frequency row's multiplier at `sol`, re-solved at its optimum with
    Drake's dual solution (as tests/test_design_sqp.py), with SNOPT's own tolerance scale r_opt max(1, |pi|)."""
    v = sol.v
    lo, hi = d.bounds()
    lo[:2] = hi[:2] = v[:2]
    k = resolve_kkt(d, problem, v, lo, hi, False, sol.responses.mass)
    return {"stationarity": np.abs(k.resid).max(), "complementarity": max(np.abs(k.lam * k.g).max(), np.abs(k.nus * k.lin_rows).max()),
            "g_min": k.g.min(), "lam": k.lam, "g": k.g, "scale": d.config.snopt.major_optimality_tolerance * k.pi, "z": k.z,
            "feas": d.config.snopt.major_feasibility_tolerance * (1 + np.abs(k.z).max())}


@pytest.mark.parametrize("family", NEW)
def test_min_mass_optimum_meets_f_min_on_the_converged_model_with_kkt(family):
    """Min-mass of the 3-unit 6 m ring, geometry fixed: the SQP optimum (k = 3) satisfies the KKT conditions with f1 >= f_min
    active and a positive multiplier; the route (members re-sized on k = 6, verified by Richardson's extrapolation of k = 4
    and 8 with its error estimate from k = 16) meets f_min on the converged model and is lighter than the baseline tubes."""
    from tsdtm_drake.optimize.design.refine import Route
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _design(family)
    problem = Problem(f_min=F_MIN[family], fix_geometry=True)
    sol = solve(d, problem)
    assert sol.status == "optimal" and sol.loads_converged and "f1 >= f_min" in sol.active
    k = _kkt_residuals(d, problem, sol)
    assert k["stationarity"] <= k["scale"] and k["complementarity"] <= k["scale"] and k["g_min"] >= -k["feas"]
    assert k["lam"].min() >= -k["scale"] and k["g"][0] <= 10 * k["feas"] and k["lam"][0] > 1e3 * k["scale"]

    best = Route.from_config(d.config, problem, 6, 4).solve(d)
    ver = best.verified
    assert best.status in ("optimal", "feasible") and ver["meets_f_min"] and ver["converged"]
    assert ver["extrapolated_from"] == [4, 8]
    assert min(ver["frequencies_hz"]) >= F_MIN[family] * (1 - 1e-9)
    assert min(ver["frequencies_hz"]) <= F_MIN[family] * (1 + d.config.segments.verify_overshoot)  # not oversized
    assert best.responses.mass < d.responses(d.baseline(), with_grad=False).mass
    out = best.as_dict()
    assert set(out["euler_margin"]) == set(GROUPS[family]) and out["design"]["family"] == family


def test_the_single_rings_diagonal_buckles_pin_to_pin_and_its_loads_are_its_own():
    """The telescoping diagonal's column is C to A (the sleeve's and the rod's lengths summed), not half of it; the load case's
    cable tension is the unit file's fixed figure (the reduced model's virtual-work tension diverges at its straight knees);
    the deployed angle starts at 45 deg (the knees' clearance)."""
    d = _design("single_ring")
    mech = Mechanism(d.spec)
    lengths = d.geometry(d.spec.aperture, d.spec.deployed_angle).model.group_max_length
    unit0 = [b.length for b in mech.bodies.values() if b.kind == "link" and b.unit == 0 and mech.unit.active_links[b.link].get("telescoping")]
    assert len(unit0) == 2 and lengths[1] == pytest.approx(sum(unit0), rel=1e-12) and lengths[1] > 1.9 * max(unit0)
    opt = json.loads((UNITS / "single_ring.json").read_text())["family"]["optimizer"]
    loads = d.deployment_loads(d.spec.aperture, d.spec.deployed_angle)
    assert loads.model == "fixed" and loads.peak_cable_tension_N == opt["peak_cable_tension_N"]
    assert d.bounds()[0][1] == pytest.approx(math.radians(45.0)) and d.config.load_case.tension_model == "fixed"
    assert opt["lock_up_model"] == "fixed" and d.config.load_case.lock_up_model == "fixed"
    assert d.deployment_loads(d.spec.aperture, d.spec.deployed_angle).lock_up is None  # no lock-up run for this bay
    ds = _design("double_scissor")  # its file sets only the lock-up model: the rest is design.json's load case
    ds_opt = json.loads((UNITS / "double_scissor.json").read_text())["family"]["optimizer"]
    assert "tension_model" not in ds_opt and ds.config.load_case == replace(_config().load_case, lock_up_model=ds_opt["lock_up_model"])


def test_optimize_design_family_runs_on_a_small_ring(tmp_path, monkeypatch, capsys):
    """`optimize-design --family double_scissor --units 3 --fix-geometry` (design.json with the small ring's aperture and
    fairing): exit 0, the JSON's design is the double scissor's three groups, f1 converged meets f_min; the paper's TSDTM
    rows are not in its table."""
    from tsdtm_drake.optimize.design import config, model

    cfg = _config()
    monkeypatch.setattr(config, "load_design_config", lambda *a, **k: cfg)
    monkeypatch.setattr(model, "load_design_config", lambda *a, **k: cfg)
    out = tmp_path / "d"
    assert run(["optimize-design", "--family", "double_scissor", "--units", "3", "--fix-geometry", "--f-min", "0.5", "--segments", "3",
                "--refine-segments", "6", "--verify-segments", "4", "--no-recording", "--json", "-o", str(out)]) == 0
    d = strict_loads(capsys.readouterr().out)
    assert d["design"]["family"] == "double_scissor" and set(d["euler_margin"]) == set(GROUPS["double_scissor"])
    assert d["meets_f_min_verified"] and d["frequency_hz"] >= 0.5 * (1 - 1e-9)
    assert {"design.json", "design_table.md", "design_optimum.sdf"} <= {p.name for p in out.iterdir()}
    assert "paper original" not in (out / "design_table.md").read_text()


def test_optimize_design_refuses_the_surrogate_for_another_family(capsys, tmp_path):
    assert run(["optimize-design", "--family", "single_ring", "--method", "surrogate", "-o", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--family" in err[0] and "surrogate" in err[0] and not (tmp_path / "d").exists()


def test_compare_min_mass_is_an_outcome_for_every_sizable_family(capsys, tmp_path):
    """`compare --min-mass` at 25 m / 12 units: both planar families are sized (min_mass_status), and neither 12-unit bundle fits
    the 6.7 m fairing (double scissor 8.15 m tall, single ring 5.86 m wide), which is an infeasible outcome naming the fairing,
    not an error; no SQP is run for it."""

    assert run(["compare", "--families", "double_scissor,single_ring", "--aperture", "25", "--units", "12", "--no-deploy",
                "--segments", "2", "--min-mass", "--json", "-o", str(tmp_path / "c")]) == 0
    rows = {r["family"]: r for r in strict_loads(capsys.readouterr().out)["rows"]}
    for fam, what in (("double_scissor", "stowed height <= fairing"), ("single_ring", "stowed diameter <= fairing")):
        r = rows[fam]
        assert r["min_mass_kg"] is None and r["min_mass_status"] == "infeasible"
        assert f"'{what}' cannot be met with N = 12" in r["min_mass_reason"] and "fairing" in r["min_mass_reason"]


def test_compare_min_mass_sizes_the_row_at_its_own_aperture(capsys, tmp_path):
    """A row below design.json's aperture bounds (25 m) is sized at its own aperture, not at the bound the SQP would clip its
    start to: the 22 m / 12-unit double scissor's bundle (bars ~ D / N) is still taller than the fairing, and the infeasible
    outcome names the fixed geometry it was checked at, 22 m."""
    assert run(["compare", "--families", "double_scissor", "--aperture", "22", "--units", "12", "--no-deploy",
                "--segments", "2", "--min-mass", "--json", "-o", str(tmp_path / "c")]) == 0
    row = strict_loads(capsys.readouterr().out)["rows"][0]
    assert row["min_mass_status"] == "infeasible" and "fairing" in row["min_mass_reason"]
    assert "at the fixed geometry 22 m" in row["min_mass_reason"], row["min_mass_reason"]
