"""optimize-design sizes the double-ring truss on its spatial bodies (optimize/design/double_ring.py): its groups are its unit
file's, its affine model is the Drake structural plant's and the closed form's mass, the sizing gradients are exact against
central differences, a min-mass optimum satisfies the KKT conditions and meets f_min on the converged model, and the CLI
(`optimize-design --family double_ring`, `compare --min-mass`) and the report's design section run on it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run, strict_loads
from sqp_helpers import assert_eigen_gradients, assert_margin_gradients, assert_mass_gradients, member_force_differences, resolve_kkt

from tsdtm_drake.model.families.double_ring import DoubleRing

UNIT = Path(__file__).resolve().parent.parent / "tsdtm_drake" / "data" / "units" / "spatial" / "double_ring.json"
GROUPS = ("outer_ring", "inner_ring", "radial")
F_MIN = 1.0  # Hz: on the 6-bay 10 m ring, between f1 of the thinnest tubes (0.34 Hz) and of the baseline (1.45 Hz), so f1 binds


def _config():
    """design.json with a fairing a 6-bay ring fits (a ring of few bays stows tall)."""
    from tsdtm_drake.optimize.design.config import load_design_config

    return load_design_config().with_(fairing={"height_m": 50.0, "diameter_m": 20.0})


def _design(segments: int = 3, aperture: float = 10.0, units: int = 6):
    from tsdtm_drake.optimize.design.double_ring import double_ring_design

    return double_ring_design(units, aperture, segments=segments, config=_config())


def _unequal(d) -> np.ndarray:
    v = d.baseline()
    v[2::2] *= np.linspace(0.7, 1.3, len(d.groups))
    v[3::2] *= np.linspace(1.2, 0.8, len(d.groups))
    return v


def test_the_groups_are_the_unit_files_and_every_bar_group_once():
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.optimize.design.double_ring import sized_groups

    d = _design()
    assert d.groups == GROUPS and d.variables[2:] == tuple(f"{g}_{p}" for g in GROUPS for p in ("od_m", "wall_m"))
    raw = json.loads(UNIT.read_text())
    assert raw["family"]["optimizer"]["sizable"] is True
    for bad in ({}, {"outer_ring": "x", "inner_ring": "x"}, {"outer_ring": "x", "inner_ring": "x", "radial": "x", "posts": "x"}):
        raw["family"]["optimizer"]["groups"] = bad
        with pytest.raises(InputError, match="double_ring"):
            sized_groups(raw)


def test_the_affine_model_is_the_drake_plants_and_the_closed_forms_mass():
    """K and M of the design model give the Drake structural plant's frequencies (structure/double_ring.drake_modes, K by
    AutoDiff) to the eigensolver's accuracy, the closed form's mass (tubes and hinge masses, not the welded base hubs'
    placeholder bodies), and each group's column is its longest bar."""
    from tsdtm_drake.structure.double_ring import drake_modes

    d = _design(3)
    v = d.baseline()
    r = d.responses(v, with_grad=False)
    dr = DoubleRing(aperture=10.0, ring_units=6)
    assert np.allclose(r.freq, drake_modes(dr, 3, 3).frequencies_hz, rtol=1e-7)
    assert r.mass == pytest.approx(dr.total_mass, rel=1e-12)
    lengths = d.geometry(v[0], v[1]).model.group_max_length
    assert lengths == pytest.approx([dr.lengths["outer"], dr.lengths["inner"], dr.lengths["radial"]], rel=1e-12)
    w = v.copy()
    w[2:4] = (0.03, 0.001)  # thinner outer bars: the tube mass of exactly that group falls
    lam = dr.material.density * math.pi
    n_outer = sum(1 for b in dr.bars if b.group == "outer_ring")
    drop = lam * (0.04 * 0.0015 - 0.0015**2 - 0.03 * 0.001 + 0.001**2) * n_outer * dr.lengths["outer"]
    assert d.responses(w, with_grad=False).mass == pytest.approx(r.mass - drop, rel=1e-12)


def test_sizing_gradients_match_central_differences():
    """Frequencies (phi^T (dK - lambda dM) phi on the optimiser's affine model), mass, member forces (adjoint) and buckling margins
    in every sizing variable, against central differences; steps as tests/test_design_families.py's."""
    d = _design(2)
    v = _unequal(d)
    assert_eigen_gradients(d, v)
    r = d.responses(v, geometry_grad=False)
    assert np.all(np.abs(r.d_freq[0, 2:]) > 0)  # every group moves f1

    f, jac = d.member_forces(v, with_grad=True, geometry_grad=False)
    assert np.all(f > d.deployment_loads(v[0], v[1]).deployment_N)  # the inertial load on top of the fixed case
    numf = member_force_differences(d, v)
    assert np.abs(jac[:, 2:]).max() > 0 and np.abs(numf - jac).max() <= 2e-5 * np.abs(jac).max()
    assert_mass_gradients(d, v)
    assert_margin_gradients(d, v, range(2, len(v)))


def test_geometry_gradient_without_eigensolves_matches_eigenvalue_differences():
    d = _design(2)
    v = _unequal(d)
    fast = d.responses(v).d_freq[:, :2].copy()
    d.geometry_method = "eigen-fd"
    ref = d.responses(v).d_freq[:, :2]
    assert np.abs(fast - ref).max() <= 2e-5 * np.abs(ref).max()
    assert np.abs(ref[:, 1]).max() > 1.0  # the deployed angle moves the frequencies


def test_min_mass_optimum_satisfies_kkt_and_meets_f_min_on_the_converged_model():
    """Min-mass of the 6-bay 10 m ring, geometry fixed: the SQP optimum (k = 3) satisfies the KKT conditions with f1 >= f_min active
    and a positive multiplier; the route (re-sized on k = 6, verified by Richardson's extrapolation from k = 4 up) meets f_min on
    the converged model without overshoot and is lighter than the baseline tubes."""
    from tsdtm_drake.optimize.design.refine import Route
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _design()
    problem = Problem(f_min=F_MIN, fix_geometry=True)
    sol = solve(d, problem)
    assert sol.status == "optimal" and sol.loads_converged and "f1 >= f_min" in sol.active
    lo, hi = d.bounds()
    lo[:2] = hi[:2] = sol.v[:2]
    k = resolve_kkt(d, problem, sol.v, lo, hi, False, sol.responses.mass)
    scale = d.config.snopt.major_optimality_tolerance * k.pi
    feas = d.config.snopt.major_feasibility_tolerance * (1 + np.abs(k.z).max())
    assert np.abs(k.resid).max() <= scale and max(np.abs(k.lam * k.g).max(), np.abs(k.nus * k.lin_rows).max()) <= scale
    assert k.g.min() >= -feas and k.lam.min() >= -scale and k.g[0] <= 10 * feas and k.lam[0] > 1e3 * scale

    best = Route.from_config(d.config, problem, 6, 4).solve(d)
    ver = best.verified
    assert best.status in ("optimal", "feasible") and ver["meets_f_min"] and ver["converged"]
    assert F_MIN * (1 - 1e-9) <= min(ver["frequencies_hz"]) <= F_MIN * (1 + d.config.segments.verify_overshoot)
    assert best.responses.mass < d.responses(d.baseline(), with_grad=False).mass
    out = best.as_dict()
    assert set(out["euler_margin"]) == set(GROUPS) and out["design"]["family"] == "double_ring"
    assert out["loads"]["model"] == "fixed" and out["loads"]["peak_cable_tension_N"] == json.loads(UNIT.read_text())["family"]["optimizer"][
        "peak_cable_tension_N"]


def test_optimize_design_runs_on_the_double_ring(tmp_path, monkeypatch, capsys):
    """`optimize-design --family double_ring --units 6 --fix-geometry` (design.json with a fairing the 6-bay ring fits): exit 0, the
    JSON names the family, its three groups and the fixed load case, its converged f1 meets f_min and its buckling margins hold
    (the 17.7 m bars of this ring buckle before f1 binds); the SDF is written."""
    from tsdtm_drake.optimize.design import config, double_ring, model

    cfg = _config()
    for mod in (config, model, double_ring):
        monkeypatch.setattr(mod, "load_design_config", lambda *a, **k: cfg)
    out = tmp_path / "d"
    assert run(["optimize-design", "--family", "double_ring", "--units", "6", "--fix-geometry", "--f-min", "0.15", "--segments", "3",
                "--refine-segments", "6", "--verify-segments", "4", "--json", "-o", str(out)]) == 0
    d = strict_loads(capsys.readouterr().out)
    assert d["design"]["family"] == "double_ring" and d["design"]["units"] == 6 and d["design"]["aperture_m"] == 25.0
    assert set(d["euler_margin"]) == set(GROUPS) == set(d["shell_margin"])
    assert d["status"] in ("optimal", "feasible") and d["meets_f_min_verified"] and d["frequency_hz"] >= 0.15 * (1 - 1e-9)
    assert d["active_constraints"] and min(d["euler_margin"].values()) >= -1e-4 and d["loads"]["model"] == "fixed"  # FORCE_TOL
    assert {"design.json", "design_table.md", "design_optimum.sdf"} <= {p.name for p in out.iterdir()}
    assert "paper original" not in (out / "design_table.md").read_text()


def test_optimize_design_refuses_what_the_double_ring_has_not(tmp_path, capsys):
    for argv, opt in ((["optimize-design", "--family", "double_ring", "--boundary", "free", "-o", str(tmp_path / "o")], "--boundary"),
                      (["optimize-design", "--family", "double_ring", "--method", "surrogate", "-o", str(tmp_path / "o")], "--family")):
        assert run(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and opt in err[0], (argv, err)
    assert not any(tmp_path.iterdir())


def test_compare_sizes_the_double_ring(capsys, tmp_path):
    """`compare --families double_ring --min-mass`: at 25 m / 12 bays the stowed ring (9.12 m) is taller than the fairing, an
    infeasible outcome naming it and the smallest N that fits; at 5 m / 6 bays a mass below the baseline ring's."""
    assert run(["compare", "--families", "double_ring", "--aperture", "25", "--units", "12", "--no-deploy", "--segments", "2",
                "--min-mass", "--json", "-o", str(tmp_path / "c")]) == 0
    row = strict_loads(capsys.readouterr().out)["rows"][0]
    assert row["min_mass_kg"] is None and row["min_mass_status"] == "infeasible"
    assert "'stowed height <= fairing' cannot be met with N = 12" in row["min_mass_reason"] and "smallest N that fits is 17" in row["min_mass_reason"]


@pytest.mark.slow
def test_compare_min_mass_of_a_small_double_ring(capsys, tmp_path):
    """The whole route (k = 4 SQP, re-sized and verified from k = 16) on the 5 m / 6-bay ring, inside `compare`."""
    assert run(["compare", "--families", "double_ring", "--aperture", "5", "--units", "6", "--no-deploy", "--segments", "2",
                "--min-mass", "--json", "-o", str(tmp_path / "c")]) == 0
    row = strict_loads(capsys.readouterr().out)["rows"][0]
    assert row["min_mass_status"] in ("optimal", "feasible") and 0 < row["min_mass_kg"] < row["mass_kg"]
    assert "converged f1" in row["min_mass_reason"]


def test_the_report_design_section_sizes_the_ring(tmp_path, monkeypatch):
    """The report's design section on a double ring (sections/spatial.section_design): the min-mass sizing of its ring, with
    its table, SDF and summary, on the verify-k model (design.json segments.verify, here 4 on a 6-bay 10 m ring)."""
    from tsdtm_drake.optimize.design import config, double_ring, model
    from tsdtm_drake.outputs.report import ReportOptions
    from tsdtm_drake.outputs.report.sections.spatial import SPATIAL

    small = config.load_design_config().with_(segments={"verify": 4})
    for mod in (config, model, double_ring):
        monkeypatch.setattr(mod, "load_design_config", lambda *a, **k: small)
    sec = SPATIAL["design"](tmp_path, ReportOptions(spec=DoubleRing(aperture=10.0, ring_units=6, units=1)))
    assert "Minimum mass" in sec.summary and "meets f_min" in sec.summary and "fairing" in sec.summary  # 7.05 m: waived, and said
    d = json.loads((tmp_path / "design" / "design.json").read_text())
    assert d["design"]["family"] == "double_ring" and d["design"]["units"] == 6 and d["meets_f_min_verified"]
    assert (tmp_path / "design" / "design_optimum.sdf").is_file()
