"""Materials database and the paper's selection pipeline (optimize/design/materials.py)."""

import csv
import json

import pytest

from tsdtm_drake.config import _MATERIAL_COLUMNS, data_root, material, materials
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.materials import pareto_front, select, suitable, thermal_filter, train_svm

PAPER = ["T1100G", "M55J/954-6", "Cyanate Ester", "Ti-6Al-4V", "Al-7075-T7351", "FeNi36", "Be-S-65"]


def test_database_rows_sources_units():
    with (data_root() / "materials.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 25
    assert all(r["source"].strip() for r in rows)  # every row names its source
    assert [r["name"] for r in rows if r["paper_row"] == "1"] == PAPER
    classes = {r["class"] for r in rows}
    assert {"aluminium alloy", "titanium alloy", "magnesium alloy", "Invar", "beryllium", "C/SiC", "SiC", "GFRP", "aramid FRP"} <= classes
    assert any(c.startswith("CFRP pitch") for c in classes) and sum(c.startswith("CFRP") for c in classes) >= 4


def _csv_rows() -> list[dict]:
    with (data_root() / "materials.csv").open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_every_row_states_what_it_was_verified_against():
    """yes/partly rows cite a document (URL); a non-paper row nobody could check carries no numbers; the paper's rows stay unverified."""
    for r in _csv_rows():
        v, against = r["verified"].strip(), r["verified_against"].strip()
        assert v in ("yes", "partly", "no") and against, r["name"]
        values = [r[c].strip() for c in _MATERIAL_COLUMNS.values() if r[c].strip()]
        if v in ("yes", "partly"):
            assert "http" in against, r["name"]  # names the document read
        if r["paper_row"] == "1":
            assert v == "no" and "paper" in r["source"] and "not independently verified" in against, r["name"]
        elif v == "no":
            assert not values, f"{r['name']}: unverified values {values} must be blank"


def test_loading_keeps_blanks_as_none():
    for r in _csv_rows():
        m = material(r["name"])
        assert m.verified == r["verified"] and m.verified_against == r["verified_against"]
        for field, col in _MATERIAL_COLUMNS.items():
            cell = r[col].strip()
            assert getattr(m, field) == (float(cell) if cell else None), (r["name"], col)


def test_blanked_rows_give_a_clear_message_and_selection_still_runs():
    from tsdtm_drake.structure.modal import ModalProblem

    with pytest.raises(InputError, match=r"SiC sintered.*density_kg_m3"):
        _ = Mechanism(RingSpec(aperture=6.0, units=3, material="SiC sintered")).total_mass
    with pytest.raises(InputError, match=r"M40J/epoxy UD.*youngs_modulus_Pa"):
        ModalProblem(Mechanism(RingSpec(aperture=6.0, units=3, material="M40J/epoxy UD")), 1).solve(1, describe_modes=False)
    sel = select()
    blank = {r["name"]: r for r in sel.rows if material(r["name"]).youngs_modulus is None}
    assert {"SiC sintered", "M40J/epoxy UD", "K13C2U pitch fibre"} <= set(blank)
    assert all(r["score"] is None and r["svm_suitable"] is None for r in blank.values())
    assert sel.selected is not None


def test_paper_filter_keeps_exactly_what_its_limits_keep():
    """The paper: 150 C upper limit; T1100G (140 C) and Al-7075 (120 C) fail, the other five pass."""
    kept = [n for n in PAPER if thermal_filter(material(n))[0]]
    assert kept == ["M55J/954-6", "Cyanate Ester", "Ti-6Al-4V", "FeNi36", "Be-S-65"]
    # the full database: a row passes iff its max reaches 150 C and its min (where given) reaches -100 C
    for m in materials().values():
        ok = m.max_temperature_c is not None and m.max_temperature_c >= 150 and (m.min_temperature_c is None or m.min_temperature_c <= -100)
        assert thermal_filter(m)[0] == ok, m.name
    assert not thermal_filter(material("IM7/8552 UD"))[0]  # 121 C epoxy system


def test_svm_reproduces_the_documented_labels():
    _, rep = train_svm(list(materials().values()))
    assert rep.n_train >= 25 and 5 <= rep.n_suitable <= rep.n_train - 5
    # against the majority-class baseline (17 of 26 rows unsuitable: 0.654), the SVM removes at least half of its errors:
    # >= 0.827 (measured 0.840 +- 0.150, 5-fold, seed 0)
    majority = max(rep.n_suitable, rep.n_train - rep.n_suitable) / rep.n_train
    assert rep.cv_accuracy >= majority + (1 - majority) / 2


def test_label_rule():
    assert suitable(material("M55J/954-6")) and not suitable(material("Al-6061-T6")) and not suitable(material("Be-S-200F"))
    assert suitable(material("C/SiC LSI")) is None  # blank E and density: no label


def test_selection_picks_cfrp():
    paper = select([material(n) for n in PAPER])
    assert paper.selected == "M55J/954-6"
    full = select()
    assert material(full.selected).material_class.startswith("CFRP")


def test_pareto_front():
    pts = [("a", 1, 1), ("b", 2, 0), ("c", 0.5, 0.5), ("d", 2, 0)]
    assert pareto_front(pts) == ["a", "b", "d"]


def test_material_names_case_insensitive_and_close_matches():
    assert material("m55j/954-6").name == "M55J/954-6"
    with pytest.raises(InputError, match=r"M55J/954-6.*M55J/epoxy UD|M55J/epoxy UD.*M55J/954-6"):
        material("M55J")
    with pytest.raises(InputError, match="Ti-6Al-4V"):
        material("Ti6Al4V")


def test_blank_property_names_material_and_property():
    mech = Mechanism(RingSpec(aperture=6.0, units=3, material="C/SiC LSI"))
    with pytest.raises(InputError, match=r"C/SiC LSI.*density_kg_m3"):
        _ = mech.total_mass


def test_every_row_builds_a_plant_of_density_times_volume():
    from tsdtm_drake.multibody.plant import load_plant

    base = Mechanism(RingSpec(units=1))
    tube_length = sum(b.length for b in base.bodies.values() if b.kind in ("link", "post"))
    lumped = sum(b.mass for b in base.bodies.values()) - base.mat.density * base.sec.area * tube_length
    for m in materials().values():
        if m.density is None:
            continue
        mech = Mechanism(RingSpec(units=1, material=m.name.upper()))
        rp = load_plant(mech)
        plant, ctx = rp.plant, rp.plant.CreateDefaultContext()
        mass = sum(plant.get_body(i).get_mass(ctx) for i in plant.GetBodyIndices(rp.model_instance))
        assert mass == pytest.approx(m.density * mech.sec.area * tube_length + lumped, rel=1e-9), m.name


def test_cli_materials_json(capsys):
    from tsdtm_drake.cli import main

    assert main(["materials", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {"materials", "selected", "selected_from_paper_rows"} <= set(d)
    assert d["selected_from_paper_rows"] == "M55J/954-6"
    for r in d["materials"]:
        assert {"name", "source", "passes_thermal_filter", "svm_suitable", "score"} <= set(r)
    assert len(d["materials"]) == len(materials())


def test_cli_thermal_json_and_bad_material(capsys):
    from tsdtm_drake.cli import main

    argv = ["thermal", "--units", "3", "--aperture", "6", "--material", "al-6061-t6", "--case", "soak-hot", "--boundary", "free", "--json"]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    keys = {"material", "case", "boundary", "delta_t_K", "radius_change_m", "rms_radial_m", "max_radial_m", "rms_out_of_plane_m",
            "max_out_of_plane_m"}
    assert keys <= set(d) and d["material"] == "Al-6061-T6" and d["delta_t_K"] == pytest.approx(130.0)
    assert main(["thermal", "--units", "3", "--aperture", "6", "--material", "unobtainium", "--json"]) == 2
    assert "--material" in capsys.readouterr().err
