"""The `tsdtm` parser: every command's options, and EPILOG, the exit status and contract `tsdtm --help` ends with."""

from __future__ import annotations

import argparse

from tsdtm_drake import __version__
from tsdtm_drake.cli.compare import add_compare_parser
from tsdtm_drake.cli.contract import PROG, _finite_float, _int, _model_options, _Parser, load_catalog, load_deployment
from tsdtm_drake.cli.deploy import cmd_deploy
from tsdtm_drake.cli.materials import _add_materials_parsers
from tsdtm_drake.cli.modal import cmd_modal
from tsdtm_drake.cli.model import cmd_animate, cmd_geometry, cmd_mobility, cmd_sdf
from tsdtm_drake.cli.optimize_deployment import cmd_optimize_deployment
from tsdtm_drake.cli.optimize_design import _add_optimize_design
from tsdtm_drake.cli.reliability import add_reliability_parser
from tsdtm_drake.cli.report import cmd_report
from tsdtm_drake.cli.uncertainty import _add_uncertainty

EPILOG = """\
exit status:
  0    done (the design's warnings, if any, one line each on stderr)
  2    bad input: one line `tsdtm: error: --OPTION: what` (a misspelled option or command with the closest one),
       before any warning and before anything is written
  3    a solve failed: one line `tsdtm: error: solve failed: ...`; or optimize-design found that no design meets the
       requirements: one line `tsdtm: no design meets the requirements: ...` naming the binding one (--json: the status)
  4    a result could not be written (disk full, a file-size limit, the folder made unwritable during the run):
       one line naming --output; the temporary files are removed and an earlier result stays as it was
  130  interrupted (Ctrl-C): one line `tsdtm: interrupted`      143  SIGTERM: one line `tsdtm: terminated`
Output is strict JSON (no NaN or Infinity: null). Nothing is written before there are results. A command writing a
directory fills a hidden temporary directory (.NAME.partial-PID-..., inside the folder when it exists) and moves the
files into place at the end, replacing its own files of an earlier run there and only those; an interrupted or
failed run leaves nothing, and leftovers of runs killed outright are removed by the next run writing there. Every
JSON written records the design (SI). deploy refuses a run whose plant steps exceed run_limits in
data/deployment.json; modal refuses a --hinge-stiffness outside the range its model resolves.

quick (seconds): geometry, sdf, mobility, animate, modal --units 1, materials (without --ring), thermal.
long: deploy (a single unit about a minute; a 12-unit ring's --cycle several minutes), modal of a ring at the
default --segments (a minute or more; --check-fe adds the PyNite solve), materials --ring (a structural model
per material), report (its estimate: `tsdtm report --help`), uncertainty (a 3-unit ring seconds to a minute; the
20-unit ring's chaos or Monte Carlo minutes, docs/uncertainty.md).

materials: {materials}
sections:  {sections}
"""


def build_parser() -> argparse.ArgumentParser:
    cat = load_catalog()
    p = _Parser(prog=PROG, description="Triple-Scissor Deployable Truss Mechanism: parameters -> linkage -> SDF -> Drake plant.",
                epilog=EPILOG.format(materials=", ".join(cat.materials), sections=", ".join(cat.sections)),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    g = sub.add_parser("geometry", help="link lengths, envelope and storage ratios (seconds)")
    _model_options(g, family=True, spatial=True)
    g.add_argument("--json", action="store_true", help="one JSON object on stdout")
    g.set_defaults(func=cmd_geometry)

    s = sub.add_parser("sdf", help="write the SDFormat model (seconds)")
    _model_options(s, family=True, spatial=True)
    s.add_argument("--closure", default="constraint", choices=["constraint", "bushing"],
                   help="loop closures as drake:ball_constraint pairs (discrete SAP) or drake:linear_bushing_rpy (continuous)")
    s.add_argument("--segments", type=_int, default=None, help="write the structural model instead: k rigid-finite-element elements per "
                   "tube, every body floating, every connection a drake:linear_bushing_rpy (see docs/modal.md)")
    s.add_argument("--boundary", default="cantilever", choices=["cantilever", "free"], help="structural model only: base post welded or free")
    s.add_argument("-o", "--output", required=True, help="the .sdf file to write (one file)")
    s.set_defaults(func=cmd_sdf)

    m = sub.add_parser("mobility", help="Gruebler count beside the numerical mobility of the plant (seconds)")
    _model_options(m, family=True, spatial=True)
    m.add_argument("--at", type=_finite_float, default=cat.defaults.mobility_fraction,
                   help="deployment fraction (0 stowed, 1 deployed) to evaluate at (default %(default)s)")
    m.add_argument("--json", action="store_true", help="one JSON object on stdout")
    m.set_defaults(func=cmd_mobility)

    a = sub.add_parser("animate", help="headless Meshcat kinematic sweep stowed -> deployed -> stowed, saved as HTML (seconds)")
    _model_options(a, family=True, spatial=True)
    a.add_argument("-o", "--output", required=True, help="the .html file to write (one self-contained file)")
    a.set_defaults(func=cmd_animate)

    deployment = load_deployment()
    speed = deployment["simulation"]["speed_m_s"]
    d = sub.add_parser("deploy", help="rope-driven deployment simulation: SAP plant, winch, latches (LONG: a minute to several)")
    _model_options(d, family=True, spatial=True)
    d.add_argument("--speed", type=_finite_float, default=None,
                   help=f"winch reel speed, m/s (default {speed:g}, tsdtm_drake/data/deployment.json)")
    d.add_argument("--cycle", action="store_true", help="also stow again after lock-up (full cycle)")
    d.add_argument("--gravity", action="store_true", help="1 g ground test (default: orbit, no gravity)")
    d.add_argument("--time-step", type=_finite_float, default=None,
                   help=f"SAP plant step, s (default {deployment['simulation']['time_step_s']:g}); above ~0.012 s only with "
                        "--cable-force implicit")
    d.add_argument("--cable-force", choices=["implicit", "explicit"], default=None,
                   help="cable tension at the end (implicit) or the start (explicit) of each plant step "
                        f"(default {deployment['cable']['force_model']}); see docs/deployment.md")
    d.add_argument("--no-recording", action="store_true", help="skip the Meshcat HTML recording")
    d.add_argument("--replay-sample", default=None, metavar="DIR:I", help="re-run sample I of the reliability study in DIR exactly "
                   "(its design and inputs; the model options are ignored): sample.json and its recording")
    d.add_argument("-o", "--output", required=True, help="output directory: summary.json, timeseries.csv, kinematics_unit0.csv, "
                   "kinematics_unit0.png, deployment_history.png, energy.png, deployment.html (unless --no-recording)")
    d.set_defaults(func=cmd_deploy)

    mo = sub.add_parser("modal", help="natural frequencies and mode shapes of the deployed ring (LONG for a ring at the default k)")
    _model_options(mo, family=True, spatial=True)
    mo.add_argument("--segments", type=_int, default=None, help="rigid-finite-element elements per tube, k >= 1 "
                    "(default: tsdtm_drake/data/structure.json)")
    mo.add_argument("--modes", type=_int, default=cat.defaults.modes, help="elastic modes to compute (default %(default)s)")
    mo.add_argument("--boundary", default="cantilever", choices=["cantilever", "free"],
                    help="cantilever: base post clamped to the spacecraft; free: free-free, 6 rigid-body modes reported apart")
    mo.add_argument("--hinge-stiffness", type=_finite_float, default=None, help="latched-hinge stiffness about every hinge axis, N m/rad "
                    "(default: data/structure.json); must lie within 1/sqrt(eps) = 6.7e7 of the model's other rotational springs "
                    "(0.149 N m/rad to 3e11 at k = 4, 2.4e12 at k = 32 for the default ring; the error names the range; docs/modal.md)")
    mo.add_argument("--check-fe", action="store_true", help="also solve the PyNite frame FE model and compare")
    mo.add_argument("--json", action="store_true", help="one JSON object on stdout")
    mo.add_argument("--no-recording", action="store_true", help="with -o: skip the Meshcat mode-shape HTML")
    mo.add_argument("-o", "--output", default=None, help="output directory: modes.json, modes.csv, modes.md, mode_shapes.png, "
                    "mode_shapes.html (unless --no-recording)")
    mo.set_defaults(func=cmd_modal)

    o = sub.add_parser("optimize-deployment", help="minimum-time deployment (DirectCollocation, TOPP-RA check, replay in the full Diagram)")
    _model_options(o)
    o.add_argument("--min-tension", type=_finite_float, default=None, help="per-cable taut limit, N (default data/trajopt.json)")
    o.add_argument("--max-tension", type=_finite_float, default=None, help="per-cable rating, N (default: winch torque over the cables)")
    o.add_argument("--lockup-speed", type=_finite_float, default=None, help="chord-hinge closing speed at latching, rad/s")
    o.add_argument("--max-post-speed", type=_finite_float, default=None, help="cap on the fastest post, m/s (default none; the driver: 0.25)")
    o.add_argument("--stow", action="store_true", help="minimum-time stow instead (springs drive, cable restrains)")
    o.add_argument("--no-replay", action="store_true", help="skip the full-Diagram replay and the driver's-profile baseline")
    o.add_argument("--full-coordinate", action="store_true",
                   help="one unit: also the full-coordinate DirectCollocation (the unit's tree, closure forces eliminated), "
                        "against the reduced one at its knots (about a CPU minute more)")
    o.add_argument("--no-recording", action="store_true", help="skip the Meshcat HTML recording of the replay")
    o.add_argument("--json", action="store_true", help="one JSON object on stdout")
    o.add_argument("-o", "--output", required=True, help="output directory")
    o.set_defaults(func=cmd_optimize_deployment)

    from tsdtm_drake.outputs.report.registry import estimate_wall_s, registry, report_data
    from tsdtm_drake.progress import fmt_seconds

    workers = int(report_data()["workers"])
    about = (f"about {fmt_seconds(estimate_wall_s(workers=workers))} wall on {workers} workers for the default ring on a quiet "
             "2-core machine (data/report.json)")
    r = sub.add_parser("report", help=f"LONG ({about}): every section on one design, tables, figures, recordings and out/index.html",
                       description=f"Every section on one design: tables, figures, recordings and OUT/index.html; {about}.")
    _model_options(r, family=True)
    r.add_argument("-o", "--output", default="out", help="output directory: index.html, report.md, timings.json and one folder per "
                   "section, replacing the previous report's (default %(default)s)")
    r.add_argument("--only", default=None, help=f"comma-separated sections to run: {', '.join(registry())} (default: all)")
    r.add_argument("--cache", default=None, metavar="DIR", help="reuse sections computed before with the same inputs (design, the "
                   "section's options, package version, code and data files), each entry checked against its content hashes; "
                   "off by default")
    r.add_argument("--workers", type=int, default=workers, help="sections run in parallel processes (default %(default)s)")
    r.add_argument("--segments", type=int, default=None, help="modal: elements per tube k (default: data/structure.json)")
    r.add_argument("--modes", type=int, default=10, help="modal: elastic modes per case (default %(default)s)")
    r.add_argument("--speed", type=_finite_float, default=None, help="deployment: winch reel speed, m/s (default: data/deployment.json)")
    r.add_argument("--no-recordings", action="store_true", help="skip the Meshcat HTML recordings")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.set_defaults(func=cmd_report)
    _add_materials_parsers(sub)
    _add_optimize_design(sub)
    add_reliability_parser(sub)
    _add_uncertainty(sub)
    add_compare_parser(sub)
    return p
