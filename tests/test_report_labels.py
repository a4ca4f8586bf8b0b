"""The report's labels: every caption names the design its figure shows (a variant or a one-unit section is not the
report's default), tables show flags as yes / no / —, and captions are sentences, not file names."""

from __future__ import annotations

import re
from pathlib import Path

from tsdtm_drake import progress
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs import report


def test_captions_name_the_design_each_figure_shows(tmp_path: Path):
    out = tmp_path / "out"
    report.run_report(out, report.ReportOptions(spec=RingSpec(units=3, aperture=12.0)), only="figures,materials,trajopt", workers=2,
                      reporter=progress.Silent())
    html = (out / "index.html").read_text()
    caps = dict(re.findall(r"<img src='([^']+)'[^>]*><figcaption>(.*?)</figcaption>", html))
    assert {Path(p).name for p in caps} >= {"without_links.png", "ring_top.png", "ashby_pareto.png", "thermal_gradient.png", "profile.png"}
    by_name = {Path(p).name: c for p, c in caps.items()}
    ring = "12 m / 3 units, with-links, M55J/954-6"
    assert by_name["ring_top.png"].endswith(f"({ring}, cfrp_tube_40x1.5)")
    assert "(12 m / 3 units, without-links," in by_name["without_links.png"]
    assert "(12 m / 1 unit, with-links," in by_name["profile.png"] and "3 units" not in by_name["profile.png"]
    assert "material database" in by_name["ashby_pareto.png"] and "3 units" not in by_name["ashby_pareto.png"]
    assert ring in by_name["thermal_gradient.png"]
    for name, cap in by_name.items():  # a sentence, not the file name
        text = re.sub(r"^Figure \d+\. ", "", cap)
        assert Path(name).stem.replace("_", " ") not in text and ".png" not in text and len(text) > 40, cap
    trajopt = re.search(r"<h2 id='s\d-minimum-time[^>]*>(.*?)</h2>", html)[1]
    assert "12 m / 1 unit" in trajopt
    # the materials table: flags as words
    table = (out / "materials" / "materials.md").read_text()
    cells = {c.strip() for line in table.splitlines() if line.startswith("| ") for c in line.strip("|").split("|")}
    assert not cells & {"True", "False", "None"} and {"yes", "no", "—"} <= cells


def test_the_design_section_sizes_the_reports_design_and_reads_nothing_from_the_source_tree(tmp_path: Path):
    """A 3-unit ring (which stows far taller than the fairing: sized without it, and the summary says so); the section's
    files are its own (no copy of docs/data, which a wheel does not have), and its JSON names the design."""
    import json

    from tsdtm_drake.outputs.report.sections.design import section_design

    sec = section_design(tmp_path, report.ReportOptions(spec=RingSpec(units=3)))
    assert "N = 3, 25 m, 50 deg" in sec.summary and "does not fit the fairing" in sec.summary and "N = 20" not in sec.summary
    assert sec.design.startswith("25 m / 3 units") and {Path(p).name for p in sec.images} == {"design_convergence.png"}
    assert all(Path(p).is_relative_to(tmp_path / "design") for p in sec.paths())
    assert "design_materials.csv" not in {Path(p).name for p in sec.paths()}
    rows = (tmp_path / "design" / "design_table.md").read_text()
    assert "min-mass sizing (N = 3, 25 m, 50 deg" in rows
    assert json.loads((tmp_path / "design" / "design.json").read_text())["verified"]["meets_f_min"]


def test_a_table_heading_gets_the_design_only_where_it_does_not_say_what_it_is_about():
    from tsdtm_drake.outputs.report.publish import label_headings

    d = "25 m / 12 units, with-links, M55J/954-6, cfrp_tube_40x1.5"
    kept = ["### Table 6 - without links, 12 units", "### Table 2 - 25 m aperture, 12/18/24 units",
            "### Sensitivity of f1..f3 (25 m / 12 units, cantilever)", "### Selection from the material database",
            "### Other antennas (quoted from the paper, not computed here)", "| not | a heading |"]
    for line in kept:
        assert label_headings(line, d) == line
    assert label_headings("### The paper's 1-DoF energy model", d) == f"### The paper's 1-DoF energy model ({d})"


def test_the_families_table_heading_names_its_rings_so_the_section_label_is_not_repeated():
    """The families section (label '25 m / 12 units, ..., every family') shows compare.md's heading as written: the heading
    names its rings' aperture and N (the old 'Ring families at 25 m (...)' got the section's label appended, repeating
    the material and section); with N differing by family it names each N."""
    from tsdtm_drake.outputs.family_compare import heading
    from tsdtm_drake.outputs.report.publish import label_headings

    result = {"aperture_m": 25.0, "material": "M55J/954-6", "section": "cfrp_tube_40x1.5", "speed_m_s": 0.1,
              "rows": [{"units": 12}, {"units": 12}, {"units": 12}]}
    h = heading(result)
    assert h == "### Ring families at 25 m / 12 units (M55J/954-6, cfrp_tube_40x1.5, 0.1 m/s)"
    assert label_headings(h, "25 m / 12 units, M55J/954-6, cfrp_tube_40x1.5, every family") == h
    result["rows"][1]["units"] = 18
    assert "25 m / 12/18 units" in heading(result)


def test_stamp_design_rewrites_only_the_json_files_it_changes(tmp_path):
    """A JSON that already carries its design first, in write_json's text, is left as it is (same inode: not rewritten);
    one without it, or a list, is rewritten with the design (atomically, write_text). The old stamp rewrote every file."""
    import json
    import os

    from tsdtm_drake.outputs.io import write_json
    from tsdtm_drake.outputs.report.runner import stamp_design
    from tsdtm_drake.outputs.report.section import Section

    d = "25 m / 12 units, with-links, M55J/954-6, cfrp_tube_40x1.5"
    done, bare, rows = (write_json(tmp_path / n, o) for n, o in (("done.json", {"design": d, "x": 1}), ("bare.json", {"x": 2}),
                                                               ("rows.json", [1, 2])))
    before = {p.name: os.stat(p).st_ino for p in (done, bare, rows)}
    sec = Section("t", "s", design=d)
    sec.files += [done, bare, rows]
    assert sorted(p.name for p in stamp_design(sec)) == ["bare.json", "rows.json"]
    assert os.stat(done).st_ino == before["done.json"]
    assert json.loads(bare.read_text()) == {"design": d, "x": 2} and json.loads(rows.read_text()) == {"design": d, "rows": [1, 2]}
    assert stamp_design(sec) == []  # stamped once: nothing changes the second time
