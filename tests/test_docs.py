"""The docs' key tables are the code's numbers: each is parsed from the Markdown and recomputed."""

import re
from pathlib import Path

import pytest

from tsdtm_drake.model.envelope import storage
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _rows(md: str, header_start: str) -> list[list[str]]:
    """Cells of the Markdown table whose header row starts with `header_start`."""
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    out = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        out.append([c.strip() for c in line.strip("|").split("|")])
    return out


def _decimals(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def test_geometry_doc_storage_table_matches_the_code():
    """docs/geometry.md's 25 m / 12-unit table: the 'ours' column to the digits printed."""
    s = storage(RingSpec())
    s_without = storage(RingSpec(variant="without-links"))
    ours = {"stretched length": s.stretched_length_m, "deployed height": s.deployed_height_m, "stowed height": s.stowed_height_m,
            "stowed height, without links": s_without.stowed_height_m, "stowed diameter": s.stowed_diameter_m,
            "storage ratio, diameter": s.storage_ratio_diameter, "storage ratio, height": s.storage_ratio_height,
            "storage ratio, volume": s.storage_ratio_volume}
    rows = {r[0]: r[2] for r in _rows((DOCS / "geometry.md").read_text(), "| quantity | paper | ours |")}
    assert set(ours) <= set(rows)
    for name, value in ours.items():
        printed = rows[name]
        assert float(printed) == pytest.approx(value, abs=0.51 * 10 ** -_decimals(printed)), name
    mass = re.search(r"the\s+25 m ring weighs ([\d.]+) kg", (DOCS / "geometry.md").read_text())
    assert float(mass.group(1)) == pytest.approx(Mechanism(RingSpec()).total_mass, abs=0.051)


def test_modal_doc_convergence_rows_match_the_code():
    """docs/modal.md's convergence table, the k = 1 and k = 2 rows with links (seconds each): DoF and f1..f6 as printed."""
    from tsdtm_drake.structure.modal import ModalProblem

    rows = [r for r in _rows((DOCS / "modal.md").read_text(), "| variant | k | DoF |") if r[0] == "with links" and r[1] in ("1", "2")]
    assert len(rows) == 2
    mech = Mechanism(RingSpec())
    for r in rows:
        res = ModalProblem(mech, int(r[1]), "cantilever").solve(6, describe_modes=False)
        assert res.n_dof == int(r[2])
        for printed, f in zip(r[3:9], res.frequencies_hz, strict=True):
            assert float(printed) == pytest.approx(f, abs=0.51 * 10 ** -_decimals(printed)), (r[1], printed, f)


def test_modal_doc_post_stub_below_the_collar_is_the_model_s():
    """docs/modal.md: 'rigid ... 0.1 m above the hinge and ... X m below the deployed collar (the post is L m long, its collar
    D m below the hinge)': the numbers of the default ring's post."""
    mech = Mechanism(RingSpec())
    text = " ".join((DOCS / "modal.md").read_text().split())
    m = re.search(r"([\d.]+) m above the hinge and, on the default ring, ([\d.]+) m below the deployed collar \(the post is ([\d.]+) m "
                  r"long, its collar ([\d.]+) m below the hinge\)", text)
    assert m, "the post sentence moved"
    poses = mech.poses(1.0, anchor="base")
    post = next(b for b in mech.bodies.values() if b.kind == "post")
    top = post.com[2] + post.length / 2  # post frame: origin at the hinge height
    collar = next(c for c in mech.collars_on(post.key.index))
    below = poses[post.name].p[2] - poses[collar].p[2]
    for printed, value in zip(m.groups(), (top, post.length - top - below, post.length, below), strict=True):
        assert float(printed) == pytest.approx(value, abs=0.51 * 10 ** -_decimals(printed)), (printed, value)


README = DOCS.parent / "README.md"


def _readme_example() -> tuple[str, list[str]]:
    """The README's "Python API" section: its ```python block and the indented lines it says the block prints."""
    text = README.read_text()
    sec = text[text.index("## Python API"):]
    sec = sec[:sec.index("\n## ", 1)]
    code = re.search(r"```python\n(.*?)```", sec, re.S).group(1)
    after = sec[sec.index("```", sec.index("```python") + 3) + 3:]
    printed = re.search(r"prints[^\n]*(?:\n[^\n]+)*\n\n((?: {4}[^\n]*\n)+)", after).group(1)
    return code, [line[4:] for line in printed.splitlines()]


def _same_to_printed_digits(printed: str, got: str) -> bool:
    """The same words, and every number within half a unit of its last printed digit."""
    a, b = printed.split(), got.split()
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if re.fullmatch(r"-?\d+\.\d+", x):
            if not re.fullmatch(r"-?\d+\.\d+", y) or abs(float(x) - float(y)) > 0.51 * 10 ** -_decimals(x):
                return False
        elif x != y:
            return False
    return True


def test_readme_python_example_prints_what_the_readme_says():
    """The README's Python API block, run as it stands (seconds: k = 4), prints the README's lines (issue 19: the
    example passed k = 4 but showed the k = 32 result)."""
    import contextlib
    import io

    code, printed = _readme_example()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    got = buf.getvalue().splitlines()
    assert len(got) == len(printed) == 6
    for p, g in zip(printed, got, strict=True):
        assert _same_to_printed_digits(p, g), (p, g)


# ---- the README as a reference -----------------------------------------------------------------------------------
def _readme() -> str:
    return (DOCS.parent / "README.md").read_text(encoding="utf-8")


def test_readme_command_table_names_every_command_of_the_parser():
    from tsdtm_drake.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    table = {r[0].split()[1].strip("`") for r in _rows(_readme(), "| command | what it does | docs |")}
    assert table == set(sub.choices)


def test_readme_links_every_docs_page():
    linked = set(re.findall(r"\]\((docs/[a-z_]+\.md)\)", _readme()))
    assert linked == {f"docs/{p.name}" for p in DOCS.glob("*.md")}


def test_readme_report_estimate_is_the_registrys():
    """The run-time estimate in the README's table is the one `tsdtm report --help` prints (data/report.json)."""
    from tsdtm_drake.outputs.report.registry import estimate_wall_s
    from tsdtm_drake.progress import fmt_seconds

    row = next(r for r in _rows(_readme(), "| what | wall | CPU | peak RSS |") if "estimate" in r[0])
    assert row[1] == fmt_seconds(estimate_wall_s())
