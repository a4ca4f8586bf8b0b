"""`tsdtm report`: every capability run on one design, written as tables, figures and recordings with an index.

The package's parts: `section` (what a section returns), `options` (what a report depends on, design labels),
`sections/` (one module per section or group), `registry` (the list of sections, their estimates from data),
`cache` (validated reuse of sections), `runner` (worker processes, the run), `display` (the progress line and its
ETA) and `publish` (index, swap).
The public entry points are re-exported here::

    from tsdtm_drake.outputs.report import ReportOptions, registry, run_report, select
"""

from tsdtm_drake.outputs.report.cache import cache_key
from tsdtm_drake.outputs.report.options import ReportOptions, design_label, design_rows
from tsdtm_drake.outputs.report.publish import index_html
from tsdtm_drake.outputs.report.registry import SECTIONS, ReportSection, estimate_wall_s, registry, select
from tsdtm_drake.outputs.report.runner import run_report
from tsdtm_drake.outputs.report.section import Section
from tsdtm_drake.outputs.report.sections.deployment import section_deployment, section_unit_deployment
from tsdtm_drake.outputs.report.sections.modal import section_modal, write_modal_section

__all__ = ["SECTIONS", "ReportOptions", "ReportSection", "Section", "cache_key", "design_label", "design_rows", "estimate_wall_s",
           "index_html", "registry", "run_report", "section_deployment", "section_modal", "section_unit_deployment", "select",
           "write_modal_section"]
