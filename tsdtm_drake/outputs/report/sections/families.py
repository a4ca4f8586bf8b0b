"""The `tsdtm report` section of the ring families: `tsdtm compare` at the report design's aperture, material, section,
N and winch speed, every family of the registry (outputs/family_compare.py), the paper's quoted values beside.

Small by construction: the deployment columns are one unit of each family's ring (compare's basis), the modal columns the
cantilevered ring at the report's k.
"""

from __future__ import annotations

from pathlib import Path

from tsdtm_drake.config import families
from tsdtm_drake.outputs.io import ensure_dir
from tsdtm_drake.outputs.report.options import ReportOptions, name_of
from tsdtm_drake.outputs.report.section import Section


def compare_section(out: Path, case, label: str, intro: str, shapes_caption: str) -> Section:
    """`tsdtm compare` of `case` written under out/families, as a report section: `intro` leads the text, the deployment
    basis and the quoted-values sentence follow it."""
    from tsdtm_drake.outputs.family_compare import compare_families, write_compare

    d = ensure_dir(out / "families")
    result = compare_families(case)
    files = write_compare(case, result, d)
    sec = Section("Ring families (tsdtm compare)",
                  f"{intro}, and {result['deployment_basis']}. The paper's Table 3 and frequency table are shown beside ours, "
                  "quoted, never computed (docs/families.md says where and why they differ).", design=label)
    sec.tables.append(files["markdown"])
    sec.files += [files["json"], files["csv"]]
    sec.figure(files["shapes_png"], shapes_caption, files["markdown"])
    sec.figure(files["bars_png"], "The table's quantities, one bar per family (computed).", files["markdown"])
    return sec


def section_families(out: Path, opts: ReportOptions) -> Section:
    from tsdtm_drake.outputs.family_compare import CompareCase

    spec = opts.spec
    n = spec.ring_units
    case = CompareCase(aperture=spec.aperture, units=dict.fromkeys(families(), n), material=name_of(spec.material),
                       section=name_of(spec.section), speed=opts.speed, segments=opts.segments)
    label = f"{spec.aperture:g} m / {n} units, {name_of(spec.material)}, {name_of(spec.section)}, every family"
    intro = (f"Every ring family of tsdtm_drake/data/units/ ({', '.join(families())}) at the same aperture, material, tube "
             "section, winch and reel speed, through the same pipeline: mass and stowed envelope of the ring, f1 of the "
             "cantilevered ring with and without the chord links")
    return compare_section(out, case, label, intro, "One unit of each family, deployed and stowed, to one scale (posts dashed).")
