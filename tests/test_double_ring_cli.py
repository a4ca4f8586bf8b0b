"""The double-ring truss (data/units/spatial/double_ring.json) through `tsdtm animate` and `tsdtm report`: the recording's
hubs against the closed form, the report's sections and the statuses of those that do not apply, and the refusals."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

from tests.cli_helpers import run
from tsdtm_drake.model.families.double_ring import DoubleRing

# StaticHtml() inlines every Meshcat command as a base64 msgpack data URI fed to the viewer (tests/test_animate.py).
_COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def _animation(html: str) -> dict:
    """The recording's one set_animation command, decoded (msgpack: a dependency of dask's distributed)."""
    import msgpack

    found = [msgpack.unpackb(raw, raw=False) for raw in (base64.b64decode(b) for b in _COMMAND.findall(html)) if b"set_animation" in raw[:24]]
    assert len(found) == 1
    return found[0]


def _positions(anim: dict) -> dict[str, tuple[float, list[tuple[int, np.ndarray]]]]:
    """Body name -> (fps, [(keyframe, recorded position)])."""
    out = {}
    for a in anim["animations"]:
        (track,) = [t for t in a["clip"]["tracks"] if t["name"] == ".position"]
        out[a["path"].rsplit("/", 1)[1]] = (a["clip"]["fps"], [(k["time"], np.array(k["value"])) for k in track["keys"]])
    return out


@pytest.mark.parametrize("units", [1, 3])
def test_animate_records_the_closed_form_on_the_plant(tmp_path, capsys, units):
    """`tsdtm animate --family double_ring`: one self-contained HTML whose every keyframe (60, none overwritten) places every hub
    where the closed form puts it at that frame's deployment fraction, the base hub held (the plant welds it). Two methods: Drake's
    kinematics of the plant posed by DoubleRingModel.q, read back from the recording, against DoubleRing.hub_position. The bound
    is round-off through the tree's joints on a span of metres (measured 3.6e-12 m on the module): 1e-10 of the span."""
    from tsdtm_drake.outputs.animate import double_ring_hubs, sweep_fraction

    path = tmp_path / "dr.html"
    argv = ["animate", "--family", "double_ring", "--units", str(units), "-o", str(path)]
    if units == 3:
        argv += ["--aperture", "5"]
    assert run(argv) == 0
    assert capsys.readouterr().out.startswith(f"wrote {path}")
    html = path.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]*\bsrc=[\"']?https?:", html, re.IGNORECASE)  # self-contained
    dr = DoubleRing(aperture=5.0 if units == 3 else 25.0, ring_units=3 if units == 3 else None, units=units)
    rec = _positions(_animation(html))
    assert set(dr.hubs) <= set(rec) and {b.name for b in dr.bars} <= set(rec)
    span = dr.aperture
    for hub in dr.hubs:
        fps, keys = rec[hub]
        duration = 59 / fps  # 60 frames over the recording
        assert [k for k, _ in keys] == list(range(60)), hub  # every publish on its own keyframe
        for k, p in keys:
            assert np.abs(p - double_ring_hubs(dr, sweep_fraction(k / fps, duration))[hub]).max() < 1e-10 * span, (hub, k)
    # the sweep spans the stroke: stowed at the ends, deployed half-way (the base hub alone stays put)
    fps, keys = rec[dr.hubs[-1]]
    ends = {k: p for k, p in keys if k in (0, 59)}
    assert np.allclose(ends[0], ends[59], atol=1e-10 * span)
    assert np.linalg.norm(dict(keys)[59 // 2] - ends[0]) > 0.1 * span


def test_without_the_radial_pantographs_the_plant_poses_the_floating_inner_ring(capsys):
    """Without the radial pantographs the inner ring has no path to the welded base hub, so it floats in the plant:
    DoubleRingModel.q poses it by the closed form too (it was left at a zero quaternion, and `tsdtm mobility` crashed), its
    closures hold to round-off, and the plant's count is the joints' count on the closed form (16 for the module; 8 for the
    12-bay ring: each ring's own 1 and the inner ring's 6 rigid motions)."""
    from tests.cli_helpers import strict_loads
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    for units, n in ((1, 16), (12, 8)):
        assert run(["mobility", "--family", "double_ring", "--units", str(units), "--variant", "without-links", "--json"]) == 0
        m = strict_loads(capsys.readouterr().out)
        assert m["numerical"] == m["numerical_plant"] == n, units
    dr = DoubleRing(units=1, variant="without-links")
    model = DoubleRingModel(dr)
    plant = model.plant()
    ctx = plant.CreateDefaultContext()
    for s in (0.0, 0.37, 1.0):
        plant.SetPositions(ctx, model.q(plant, dr.theta_at(s)))
        assert model.closure_residual(plant, ctx) < 1e-12  # round-off on metres (measured 4.2e-15 m)


def test_planar_recording_keeps_every_keyframe(tmp_path):
    """The planar sweep's recording (the same machinery) has 60 keyframes per body: the recorder files a publish under
    floor(t / period), and at t_k itself 13 of 60 publishes landed on the previous keyframe."""
    from tsdtm_drake.model.mechanism import Mechanism, RingSpec
    from tsdtm_drake.outputs.animate import record_sweep

    path = tmp_path / "u.html"
    record_sweep(Mechanism(RingSpec(units=1)), path)
    rec = _positions(_animation(path.read_text(encoding="utf-8")))
    moving = [keys for _, keys in rec.values() if len(keys) > 1]
    assert moving and all([k for k, _ in keys] == list(range(60)) for keys in moving)


def test_refusals_stay_one_line(tmp_path, capsys):
    """Bad input with the double ring is one line naming the option, exit 2, nothing written; a report section that does not
    apply to it, named with --only, is refused the same way."""
    for argv, opt in ((["animate", "--family", "double_ring", "--deployed-angle", "40", "-o", str(tmp_path / "a.html")], "--deployed-angle"),
                      (["animate", "--family", "double_ring", "--units", "2", "-o", str(tmp_path / "a.html")], "--units"),
                      (["report", "--family", "double_ring", "--stowed-angle", "20", "-o", str(tmp_path / "r")], "--stowed-angle"),
                      (["report", "--family", "double_ring", "--only", "materials", "-o", str(tmp_path / "r")], "--only"),
                      (["report", "--family", "double_ring", "--only", "nosuch", "-o", str(tmp_path / "r")], "--only")):
        assert run(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and opt in err[0], (argv, err)
    assert not any(tmp_path.iterdir())
    assert run(["animate", "--help"]) == 0 and "double_ring" in capsys.readouterr().out


def _report(tmp_path, capsys, only: str | None) -> tuple[dict, str]:
    out = tmp_path / "rep"
    argv = ["report", "--family", "double_ring", "--units", "1", "--workers", "1", "--quiet", "--modes", "4", "-o", str(out)]
    assert run(argv + (["--only", only] if only else [])) == 0
    capsys.readouterr()
    return json.loads((out / "timings.json").read_text()), (out / "report.md").read_text()


def test_report_runs_the_double_rings_sections(tmp_path, capsys):
    """`tsdtm report --family double_ring --units 1` (without the module's deployment): geometry, mobility, SDF, recording and
    modal run on the double ring's own models and give the library's numbers; the modal section's FE check agrees."""
    from tsdtm_drake.multibody.double_ring import DoubleRingModel
    from tsdtm_drake.outputs.report.sections.spatial import SPATIAL

    names = [n for n in SPATIAL if n not in ("unit_deployment", "families", "design")]  # design: tests/test_design_double_ring.py
    timings, md = _report(tmp_path, capsys, ",".join(names))
    assert set(timings["sections"]) == set(names) and not timings["failed"]
    out = tmp_path / "rep"
    dr = DoubleRing(units=1)
    g = json.loads((out / "geometry" / "double_ring_25m_1u.json").read_text())
    assert g["total_mass_kg"] == pytest.approx(dr.total_mass, rel=1e-12) and g["max_closure_residual_m"] < 1e-9
    mob = json.loads((out / "mobility" / "mobility.json").read_text())["rows"]
    assert {(r["variant"], r["numerical"], r["numerical_plant"]) for r in mob if r["variant"] == "with-links"} == {("with-links", 1, 1)}
    assert all(r["numerical"] == r["numerical_plant"] > 1 for r in mob if r["variant"] == "without-links")  # the rings move apart
    assert (out / "models" / "double_ring_1of12.sdf").read_text() == DoubleRingModel(dr).sdf()
    m = json.loads((out / "modal" / "modes.json").read_text())
    for case in m["cases"]:
        assert len(case["frequencies_hz"]) == 4 and case["max_relative_difference"] < 0.01  # docs/double_ring.md: within 0.42 %
    f1 = {c["variant"]: c["frequencies_hz"][0] for c in m["cases"]}
    assert f1["with-links"] > f1["without-links"]
    assert list((out / "recordings").glob("*.html"))
    assert "double ring" in md


def test_report_states_why_a_section_does_not_apply(tmp_path):
    """Every registry section either runs on the double ring or has a stated reason; a report of those sections lists each
    reason as the section's status, not a failure (run_report: the CLI refuses them by name in --only)."""
    from tsdtm_drake.outputs.report import ReportOptions, registry, run_report
    from tsdtm_drake.outputs.report.sections.spatial import NOT_APPLICABLE, SPATIAL, reason

    assert set(SPATIAL) | set(NOT_APPLICABLE) == set(registry()) and not set(SPATIAL) & set(NOT_APPLICABLE)
    out = tmp_path / "rep"
    run_report(out, ReportOptions(spec=DoubleRing(units=1)), only=[*NOT_APPLICABLE, "geometry"], workers=1, show_progress=False)
    timings, md = json.loads((out / "timings.json").read_text()), (out / "report.md").read_text()
    assert set(timings["sections"]) == {*NOT_APPLICABLE, "geometry"} and not timings["failed"]
    for name in NOT_APPLICABLE:
        assert f"{name}: not run for the double ring" in md and reason(name) in md, name
    assert "index.html" in {p.name for p in out.iterdir()}


@pytest.mark.slow
def test_report_on_the_module_whole(tmp_path, capsys):
    """The whole report on the module (about two CPU minutes: the module's deployment and the families' comparison): exit 0,
    every section present, the module's deployment locked (deployment/double_ring.py)."""
    from tsdtm_drake.outputs.report import registry

    timings, md = _report(tmp_path, capsys, None)
    assert set(timings["sections"]) == set(registry()) and not timings["failed"]
    s = json.loads((tmp_path / "rep" / "unit_deployment" / "summary.json").read_text())
    assert s["status"] == "locked"
