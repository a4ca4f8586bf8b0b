"""Putting a finished report in place: timings.json, report.md and index.html, then one swap of the report's own files.

Everything is written into the staging folder first (the sections' folders and the three files), so a failed write
(disk full, a file-size limit) leaves the previous report as it was. The swap then moves the previous report's own
entries (those its timings.json lists under `outputs`) aside, renames the new ones in (index.html last), and deletes
the old ones: nothing of an earlier run is merged into the new report, and files that are not the report's are kept.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
from pathlib import Path

from markdown_it import MarkdownIt

from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.outputs.io import run_name, sigint_deferred, write_json, write_text
from tsdtm_drake.outputs.report.options import design_label, design_rows, ring_part
from tsdtm_drake.outputs.report.section import Section

CITATION = ("Mamoon Aamir, Mariyam Sattar, Naveed Ur Rehman Junejo, Aqsa Zafar Abbasi: \"Deployment Dynamics and Optimization of "
            "Novel Space Antenna Deployable Mechanism\" (Institute of Space Technology, Islamabad; The University of Lahore). "
            "The text we worked from names no journal, venue or year.")
OWN_FILES = ("timings.json", "report.md", "index.html")  # index last
ASIDE = ".old-"  # the previous report's entries while the new ones go in (io.run_name: .old-<pid>)


def _markdown() -> MarkdownIt:
    """CommonMark with tables; raw HTML in the text is shown as text, never passed through."""
    return MarkdownIt("commonmark", {"html": False}).enable("table")


def _names_its_subject(heading: str, design: str) -> bool:
    """A heading says what it is about if it names the design's ring, a number of units (a table over several designs or
    variants, e.g. '12/18/24 units', 'without links, 12 units'), the material database, or values quoted, not computed."""
    return (ring_part(design) in heading or re.search(r"\bunits?\b", heading) is not None
            or any(w in heading for w in ("database", "quoted")))


def label_headings(md: str, design: str) -> str:
    """A '###' heading that does not say what it is about gets the design appended."""
    return "\n".join(f"{line} ({design})" if line.startswith("### ") and not _names_its_subject(line, design) else line
                     for line in md.splitlines())


def markdown_html(md: str, design: str | None = None) -> str:
    """Markdown (headings, tables, emphasis, code) as HTML; with a design, headings are labelled first."""
    return _markdown().render(label_headings(md, design) if design else md)


def _anchor(i: int, title: str) -> str:
    return f"s{i}-" + "".join(c if c.isalnum() else "-" for c in title.lower())[:40]


def index_html(root: Path, sections: list[Section], timings: dict, spec: RingSpec | None = None, failures: dict | None = None) -> str:
    """The index: design parameters, citation, table of contents, then per section its tables, each followed by its
    figures. Section paths are relative to root (where the index goes); each caption names the design it shows."""
    spec = RingSpec() if spec is None else spec
    report_design = design_label(spec)

    def rel(p: Path) -> str:
        p = Path(p)
        return html.escape((p if not p.is_absolute() else Path(os.path.relpath(p.resolve(), root.resolve()))).as_posix(), quote=True)

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>tsdtm-drake report: " + html.escape(report_design) + "</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
             "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:2px 6px;font-size:90%}"
             "figure{margin:.6em 0}figcaption{font-size:90%;color:#333}img{max-width:100%;border:1px solid #ddd}"
             ".rec{background:#f3f6fa;padding:.4em;border-left:3px solid #2673cc}</style></head><body>",
             f"<h1>tsdtm-drake report: {html.escape(report_design)}</h1>",
             f"<p><b>Paper:</b> {html.escape(CITATION)}</p>",
             "<p>Paper values are shown beside ours, never in place of them.</p>",
             "<h2 id='design'>Design</h2><table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                                                           for k, v in design_rows(spec)) + "</table>",
             "<h2>Contents</h2><ol>"]
    parts += [f"<li><a href='#{_anchor(i, s.title)}'>{html.escape(s.title)}</a></li>" for i, s in enumerate(sections)]
    parts += ["<li><a href='#timings'>Timings</a></li></ol>"]
    fig_no = 0

    def figure(img: Path, sec: Section) -> str:
        nonlocal fig_no
        fig_no += 1
        cap = sec.captions.get(Path(img).name, Path(img).stem.replace("_", " "))
        return (f"<figure><img src='{rel(img)}' alt='{html.escape(cap, quote=True)}'><figcaption>Figure {fig_no}. "
                f"{html.escape(cap)} ({html.escape(sec.design_of(img, report_design))})</figcaption></figure>")

    for i, sec in enumerate(sections):
        design = sec.design or report_design
        parts.append(f"<h2 id='{_anchor(i, sec.title)}'>{html.escape(sec.title)}: {html.escape(design)}</h2>")
        parts.append(markdown_html(sec.summary))
        placed = set()
        for t in sec.tables:
            parts.append(markdown_html((root / t if not Path(t).is_absolute() else Path(t)).read_text(encoding="utf-8"), design))
            for img in sec.images:
                if sec.after.get(Path(img).name) == Path(t).name:
                    parts.append(figure(img, sec))
                    placed.add(Path(img).name)
        parts += [figure(img, sec) for img in sec.images if Path(img).name not in placed]
        for r in sec.recordings:
            cap = sec.captions.get(Path(r).name, "Meshcat recording")
            parts.append(f"<p class='rec'>Recording (Meshcat, self-contained HTML; press play in its Animations menu): "
                         f"<a href='{rel(r)}'>{rel(r)}</a>. {html.escape(cap)} ({html.escape(sec.design_of(r, report_design))})</p>")
        if sec.files:
            parts.append("<p>Files: " + ", ".join(f"<a href='{rel(f)}'>{rel(f)}</a>" for f in sec.files) + "</p>")
    for name, msg in (failures or {}).items():
        parts.append(f"<h2>{html.escape(name)}: failed</h2><p>{html.escape(msg)}</p>")
    rows = timings.get("sections", {}) if isinstance(timings.get("sections"), dict) else {}
    parts.append("<h2 id='timings'>Timings</h2><table><tr><th>section</th><th>wall</th><th>CPU</th><th>from</th></tr>" + "".join(
        f"<tr><td>{html.escape(k)}</td><td>{v['wall_s']:.1f} s</td><td>{v['cpu_s']:.1f} s</td><td>{html.escape(v['source'])}</td></tr>"
        for k, v in rows.items()) + "</table>")
    parts.append("</body></html>")
    return "\n".join(parts)


def report_markdown(root: Path, sections: list[Section], spec: RingSpec) -> str:
    md = [f"# tsdtm-drake report: {design_label(spec)}", "", f"Paper: {CITATION}", ""]
    for sec in sections:
        design = sec.design or design_label(spec)
        md += [f"## {sec.title}: {design}", "", sec.summary, ""] + [label_headings((root / t).read_text(encoding="utf-8"), design)
                                                                    for t in sec.tables]
    return "\n".join(md)


def previous_outputs(out: Path) -> set[str]:
    """The top-level entries the previous report in `out` wrote (its timings.json `outputs`; its three files if it has
    none). Only plain names: a doctored timings.json cannot name anything outside `out`."""
    names = set(OWN_FILES)
    try:
        listed = json.loads((out / "timings.json").read_text(encoding="utf-8")).get("outputs", [])
    except (OSError, ValueError, AttributeError):
        return names
    if isinstance(listed, list):
        names |= {n for n in listed if isinstance(n, str) and n and "/" not in n and "\\" not in n and n not in (".", "..")
                  and not n.startswith(".")}
    return names


def write_index(staging: Path, sections: list[Section], timings: dict, spec: RingSpec, failures: dict) -> None:
    """timings.json, report.md and index.html into staging (sections relative to it)."""
    write_json(staging / "timings.json", timings)
    write_text(staging / "report.md", report_markdown(staging, sections, spec))
    write_text(staging / "index.html", index_html(staging, sections, timings, spec, failures))


def swap_in(out: Path, staging: Path, old_names: set[str]) -> Path:
    """Replace the previous report's entries in `out` by staging's, index.html last; on a failure, put back the old."""
    new = sorted((p.name for p in staging.iterdir()), key=lambda n: (n in OWN_FILES, OWN_FILES.index(n) if n in OWN_FILES else 0, n))
    aside = out / run_name(ASIDE)
    moved_old: list[str] = []
    moved_new: list[str] = []
    with sigint_deferred():  # a Ctrl-C now waits for the index: OUT is either the previous report or the new one
        aside.mkdir()
        try:
            for name in sorted(old_names | set(new)):
                if (out / name).exists() or (out / name).is_symlink():
                    os.rename(out / name, aside / name)
                    moved_old.append(name)
            for name in new:
                os.rename(staging / name, out / name)
                moved_new.append(name)
        except BaseException:
            for name in moved_new:
                os.rename(out / name, staging / name)
            for name in moved_old:
                os.rename(aside / name, out / name)
            shutil.rmtree(aside, ignore_errors=True)
            raise
    shutil.rmtree(aside, ignore_errors=True)
    return out / "index.html"
