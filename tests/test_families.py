"""Ring families: the registry, and every family through the pipeline (closure, mobility, deployment, modal)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.cli_helpers import run, strict_loads
from tsdtm_drake.config import Family, families, load_catalog
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

FAMILIES = list(families())


def test_registry_lists_every_family_file_sorted():
    """Every unit file with a "family" block is a family, in name order; the TSDTM and the double scissor are two."""
    cat = load_catalog()
    with_block = sorted(k for k, t in cat.topologies.items() if "family" in t)
    assert list(cat.families) == with_block
    assert {"tsdtm", "double_scissor"} <= set(cat.families)
    for name, fam in cat.families.items():
        assert isinstance(fam, Family) and fam.topology is cat.topology(name)
        assert fam.label and fam.description and fam.about
        assert int(fam.mobility["unit"]) >= 1 and fam.mobility["statement"]
        assert fam.sizable or fam.sizable_why  # a family the optimiser cannot size says why


def test_an_unknown_family_names_the_option():
    with pytest.raises(InputError) as e:
        load_catalog().family("no_such_family")
    assert e.value.parameter == "family" and "double_scissor" in str(e.value)


def test_cli_unknown_family_is_one_line_exit_2(capsys, tmp_path):
    for argv in (["geometry", "--family", "nope"], ["sdf", "--family", "nope", "-o", str(tmp_path / "x.sdf")],
                 ["optimize-design", "--family", "nope"], ["optimize-design", "--family", "double_ring", "--reliability", "0.9"],
                 ["optimize-design", "--family", "double_scissor", "--reliability", "0.9"]):
        assert run(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--family" in err[0], (argv, err)
    assert not any(tmp_path.iterdir())  # nothing written


def test_cli_help_lists_the_families_from_the_data(capsys):
    for cmd in ("geometry", "sdf", "mobility", "animate", "deploy", "modal", "optimize-design", "report"):
        assert run([cmd, "--help"]) == 0
        out = " ".join(capsys.readouterr().out.split())
        assert all(f in out for f in FAMILIES), cmd


@pytest.mark.parametrize("family", FAMILIES)
def test_closure_residual_over_the_stroke(family):
    """The pin equations close to the solver's tolerance (linkage.CLOSURE_TOL = 1e-11 m) stowed, midway and deployed,
    for one unit and a 12-unit ring's unit alike (the promise is 1e-9 m)."""
    for units in (1, 12):
        unit = Mechanism(RingSpec(units=units, topology=family)).unit
        for s in (0.0, 0.37, 1.0):
            assert unit.config(s).residual <= 1e-9, (units, s)
        assert 0 < unit.stowed_theta < unit.deployed_theta


@pytest.mark.parametrize("family", FAMILIES)
def test_numerical_mobility_is_the_stated_one(family):
    """The rank of the closure Jacobian of the Drake plant gives the mobility the family's file states, for one unit and
    for a 3-unit ring (shared collars)."""
    from tsdtm_drake.multibody.mobility import mobility
    from tsdtm_drake.multibody.plant import load_plant

    fam = families()[family]
    for units, key in ((1, "unit"), (3, "ring")):
        rep = mobility(load_plant(Mechanism(RingSpec(units=units, topology=family))))
        assert rep.numerical == int(fam.mobility[key]), (units, rep)


@pytest.mark.parametrize("family", FAMILIES)
def test_one_unit_deploys_to_lockup(family):
    """One unit reeled in by its cable locks up with every chord latched, no faster than the winch can reel its cable
    stroke at the commanded speed, and its closures stay closed (SAP's compliant constraints: ~1e-6 m measured)."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    mech = Mechanism(RingSpec(units=1, topology=family))  # every family has a cable (a unit without one: test_single_ring)
    dep = build_deployment(mech)
    s = run_deployment(dep, progress=False, kinematics=False).summary
    assert math.isfinite(s["deploy_time_s"])
    assert s["deploy_time_s"] >= s["cable_stroke_m"] / s["speed_m_s"]
    assert s["intermediate_time_s"] < s["deploy_time_s"]
    assert s["peak_tension_N"] > 0
    assert s["max_closure_residual_m"] < 1e-4


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("variant", ["with-links", "without-links"])
def test_modal_agrees_with_the_fe_frame(family, variant):
    """One unit, cantilevered: the Drake structural model and the PyNite frame (two independent models) agree on the
    first four modes. Measured at the default k: 0.24 % (TSDTM), 0.11 % (double scissor), with or without links; at
    k = 8 the TSDTM unit is 4.5 % apart (second-order convergence from above, docs/modal.md), so the default k and 1 %."""
    from tsdtm_drake.structure.modal import ModalProblem
    from tsdtm_drake.structure.studies import fe_check

    mech = Mechanism(RingSpec(units=1, topology=family, variant=variant))
    p = ModalProblem(mech)  # data/structure.json's k
    r = p.solve(4, describe_modes=False)
    fe = fe_check(p, r)
    assert fe.max_relative_difference < 0.01
    assert fe.fe_total_mass_kg == pytest.approx(r.total_mass_kg, rel=1e-9)
    assert np.all(np.diff(r.frequencies_hz) >= 0) and r.frequencies_hz[0] > 0


def test_double_scissor_is_on_the_tsdtm_lattice():
    """The double scissor's bars lie along the lattice vectors: four equal bars, eight equal chords of a cos(phi_d), and
    the same chord between the post axes as the TSDTM's at the same aperture."""
    ds = Mechanism(RingSpec(topology="double_scissor"))
    ts = Mechanism(RingSpec())
    lengths = ds.unit.link_lengths
    a = ds.unit.scale
    phi = ds.spec.deployed_angle
    for k in ("L1", "L2", "L3", "L4"):
        assert lengths[k] == pytest.approx(2 * a, rel=1e-12)
    for k in (f"L{i}" for i in range(5, 13)):
        assert lengths[k] == pytest.approx(a * math.cos(phi), rel=1e-12)
    assert ds.chord_of(ds.ref) == pytest.approx(ts.chord_of(ts.ref), rel=1e-12)
    # at lock-up every chord hinge is straight (fold angle 0), when stowed every one is folded outward
    from tsdtm_drake.deployment.path import unit_hinges
    from tsdtm_drake.multibody.hinges import fold_angles_from_geometry

    hs = unit_hinges(Mechanism(RingSpec(units=1, topology="double_scissor")))
    m1 = Mechanism(RingSpec(units=1, topology="double_scissor"))
    assert np.allclose(fold_angles_from_geometry(m1, m1.poses(1.0), hs), 0.0, atol=1e-9)
    assert np.all(fold_angles_from_geometry(m1, m1.poses(0.0), hs) > 0.1)


def test_compare_json_rows_on_a_small_case(capsys, tmp_path):
    """`compare --json` on a 5 m / 3-unit case without the deployment runs: one row per registry family, in its order, with
    every key; the paper's values in a separate block labelled as quoted; the files written."""
    from tsdtm_drake.outputs.family_compare import ROW_KEYS

    out = tmp_path / "cmp"
    assert run(["compare", "--aperture", "5", "--units", "3", "--no-deploy", "--segments", "2", "--json", "-o", str(out)]) == 0
    d = strict_loads(capsys.readouterr().out)
    assert [r["family"] for r in d["rows"]] == FAMILIES
    for r in d["rows"]:
        assert set(ROW_KEYS) <= set(r)
        assert r["units"] == 3 and r["links"] == 3 * r["links_per_unit"]
        assert r["mass_kg"] == pytest.approx(Mechanism(RingSpec(aperture=5.0, units=3, topology=r["family"])).total_mass, rel=1e-12)
        assert r["f1_hz"] > 0 and r["stowed_diameter_m"] < 5.0 and r["storage_ratio_volume"] > 1
        assert r["deploy_time_s"] is None and "--no-deploy" in r["deployment_status"]
        assert r["min_mass_kg"] is None and r["min_mass_reason"]
    assert "quoted" in d["paper"]["label"].lower() and d["paper"]["table3"] and d["paper"]["frequencies_hz"]
    assert {p.name for p in out.iterdir()} == {"compare.json", "compare.csv", "compare.md", "shapes.png", "bars.png"}


def test_compare_bad_input_is_one_line_exit_2(capsys, tmp_path):
    for argv in (["compare", "--families", "nope"], ["compare", "--units-per-family", "tsdtm=two"],
                 ["compare", "--units-per-family", "nope=12"], ["compare", "--units-per-family", "tsdtm=2"]):
        assert run([*argv, "-o", str(tmp_path / "c")]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and ("--family" in err[0] or "--units-per-family" in err[0]), (argv, err)
    assert not (tmp_path / "c").exists()


def test_report_with_another_family_runs_the_any_family_sections():
    from tsdtm_drake.outputs.report.registry import SECTIONS, for_family

    anyf = [e.name for e in SECTIONS if e.any_family]
    assert "families" in anyf and "design" not in anyf
    assert for_family(None, "double_scissor", "tsdtm") == anyf
    assert for_family("modal", "tsdtm", "tsdtm") == "modal"
    assert for_family("mobility,families", "double_scissor", "tsdtm") == ["mobility", "families"]
    with pytest.raises(InputError) as e:
        for_family("mobility,design", "double_scissor", "tsdtm")
    assert e.value.parameter == "--only" and "design" in str(e.value)


@pytest.mark.slow
def test_families_report_section_on_the_default_ring(tmp_path):
    """The report's families section on the default 25 m / 12-unit ring: the compare table, its JSON and both figures, one
    row per family, and one unit of every family deployed to lock-up and stowed again (measured ~40 CPU s on a quiet
    machine: one unit's cycle per family). A 3-unit ring's 21.7 m bays are not used: there the single ring's one bay does
    not reach lock-up (a row status, docs/families.md), and each cycle takes minutes."""
    from tsdtm_drake.outputs.report.options import ReportOptions
    from tsdtm_drake.outputs.report.sections.families import section_families

    sec = section_families(tmp_path, ReportOptions(spec=RingSpec(), segments=2))
    d = json.loads((tmp_path / "families" / "compare.json").read_text(encoding="utf-8"))
    assert [r["family"] for r in d["rows"]] == FAMILIES
    for r in d["rows"]:
        assert r["deployment_status"] == "locked up and stowed again", r["family"]
        assert 0 < r["intermediate_time_s"] < r["deploy_time_s"] < r["cycle_time_s"], r["family"]
    assert {p.name for p in sec.images} == {"shapes.png", "bars.png"} and all(p.is_file() for p in sec.paths())
