"""The `tsdtm` command line: geometry, sdf, mobility, animate, deploy, modal, optimize-deployment, optimize-design,
report, materials, thermal.

Contract (EPILOG below, README "Exit status"): bad input is one line `tsdtm: error: --PARAM: what` on stderr
and exit 2 (argparse's own errors included, a misspelled option or command with a suggestion), every input
check before any warning; a failed solve, or an optimisation where no design meets the requirements, exit 3;
a result that could not be written (disk full, a file-size limit) exit 4; Ctrl-C one line `tsdtm: interrupted`
and exit 130, SIGTERM `tsdtm: terminated` and exit 143, from the first instruction of main on. Nothing is
created on disk before there are results, and a result directory appears whole or not at all. Defaults come
from the package data (tsdtm_drake/data/), never from literals here. The module imports only the standard
library at the top, so that an interrupt while the package loads is handled too.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
from collections.abc import Sequence

from tsdtm_drake import __version__
from tsdtm_drake.errors import InputError, OutputError, SolveError

PROG = "tsdtm"
OUT = "--output"
EXIT_INPUT, EXIT_SOLVE, EXIT_OUTPUT, EXIT_SIGINT, EXIT_SIGTERM = 2, 3, 4, 128 + signal.SIGINT, 128 + signal.SIGTERM


def load_catalog():
    from tsdtm_drake.config import load_catalog as load

    return load()


def load_deployment():
    from tsdtm_drake.config import load_deployment as load

    return load()


def _say_error(param: str | None, message: str) -> None:
    print(f"{PROG}: error: {param + ': ' if param else ''}{message}", file=sys.stderr)


def _suggest(word: str, candidates) -> str:
    """'; did you mean X?' for the closest candidate, or ''."""
    import difflib

    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""


class _Parser(argparse.ArgumentParser):
    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unrecognised option is blamed on itself with the closest option of the command given."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            sub = self
            for action in self._actions:
                if isinstance(action, argparse._SubParsersAction) and getattr(ns, action.dest, None) in action.choices:
                    sub = action.choices[getattr(ns, action.dest)]
            word = extras[0].split("=", 1)[0]
            options = [o for a in sub._actions for o in a.option_strings if o.startswith("--")]
            what = "unrecognized option" if word.startswith("-") else "unexpected argument"
            _say_error(word, what + (_suggest(word, options) if word.startswith("-") else ""))
            self.exit(EXIT_INPUT)
        return ns

    def error(self, message: str):
        """argparse's errors in our style: one line, the option first (`argument --x: msg` -> `--x: msg`), a close
        match offered for an invalid choice."""
        m = re.match(r"argument ([^:]+): (.*)", message)
        if m:
            param = m[1].split("/")[-1] if m[1].startswith("-") else m[1]
            text = m[2]
            c = re.match(r"invalid choice: '([^']*)' \(choose from (.*)\)", text)
            if c:
                text += _suggest(c[1], [x.strip().strip("'") for x in c[2].split(",")])
            _say_error(param, text)
        else:
            m = re.match(r"the following arguments are required: (.*)", message)
            _say_error(m[1].split(",")[0].split("/")[-1], "required") if m else _say_error(None, message)
        self.exit(EXIT_INPUT)


def _finite_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: '{text}'") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be finite, got '{text}'")
    return x


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: '{text}'") from None


def _model_options(p: argparse.ArgumentParser, units_help: str = "number of units N (>= 3), or 1 for a single unit") -> None:
    cat = load_catalog()
    d = cat.defaults
    p.add_argument("--aperture", type=_finite_float, default=d.aperture, help="deployed ring diameter D, m (default %(default)s)")
    p.add_argument("--units", type=_int, default=d.units, help=f"{units_help} (default %(default)s)")
    p.add_argument("--variant", default=d.variant, help=f"{' | '.join(cat.topology(d.topology).variants)} (default %(default)s)")
    p.add_argument("--material", default=d.material, help=f"{' | '.join(cat.materials)} (tsdtm_drake/data/materials.csv; default %(default)s)")
    p.add_argument("--section", default=d.section, help=f"{' | '.join(cat.sections)} (tsdtm_drake/data/sections.json; default %(default)s)")
    p.add_argument("--collars", default=d.collars, help="shared (one collar per post, synchronises neighbours) | per-unit (default %(default)s)")
    p.add_argument("--deployed-angle", type=_finite_float, default=round(math.degrees(d.deployed_angle), 12),
                   help="deployed angle between L1 and the horizontal links, deg (default %(default)s)")
    p.add_argument("--stowed-angle", type=_finite_float, default=round(math.degrees(d.stowed_angle), 12),
                   help="stowed angle between L1 and the horizontal links, deg (default %(default)s)")


def _spec(args):
    """The design from the model options (degrees only here), checked once; one that cannot be built is refused."""
    from tsdtm_drake.model.mechanism import RingSpec, design_warnings

    spec = RingSpec.from_degrees(args.deployed_angle, args.stowed_angle, aperture=args.aperture, units=args.units, variant=args.variant,
                                 material=args.material, section=args.section, collars=args.collars)
    args.warnings = design_warnings(spec, load_catalog().defaults.limits)
    return spec


def _warn(args) -> None:
    """The design's warnings, one line each, once every input check has passed (an error stays one line). A long
    command calls it before its long part, once all its checks are done; main prints those not printed yet at the
    end of a run that succeeded (the quick commands leave them to main: a check inside the library comes first)."""
    for w in getattr(args, "warnings", ()):
        print(f"{PROG}: warning: {w}", file=sys.stderr)
    args.warned = True


def _print_json(obj) -> None:
    from tsdtm_drake.outputs.io import json_text

    print(json_text(obj))


def _check_model_size(mech, segments: int | None, option: str = "--segments") -> None:
    """Refuse a structural model larger than data/structure.json's max_dof before it is built (building one is the
    slow part): 6 DoF per rigid body, k + 1 bodies per tube (links and posts) and one per collar."""
    from tsdtm_drake.config import load_structure

    data = load_structure()
    k = int(data["segments"]) if segments is None else segments
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        return  # the model's own check names it
    tubes = sum(1 for b in mech.bodies.values() if b.kind in ("link", "post"))
    collars = sum(1 for b in mech.bodies.values() if b.kind == "collar")
    dof = 6 * (tubes * (k + 1) + collars)
    if dof > data["max_dof"]:
        k_max = max(1, (data["max_dof"] // 6 - collars) // tubes - 1)
        raise InputError(option, f"k = {k} makes a structural model of about {dof:.3g} degrees of freedom, more than the {data['max_dof']:g} "
                                 f"this machine is given (max_dof in data/structure.json); k <= {k_max} fits for this design")


def cmd_geometry(args) -> None:
    from tsdtm_drake.model.envelope import storage

    spec = _spec(args)
    d = storage(spec).as_dict()
    if args.json:
        _print_json(d)
        return
    print("link lengths (m): " + ", ".join(f"{k}={v:.4f}" for k, v in d.pop("link_lengths_m").items()))
    for k, v in d.items():
        print(f"{k:>26}: {v:.6g}")


def cmd_sdf(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.multibody.sdf import generate_sdf
    from tsdtm_drake.outputs.io import check_output_file, write_text

    spec = _spec(args)
    check_output_file(args.output, OUT)
    mech = Mechanism(spec)
    if args.segments is not None:
        _check_model_size(mech, args.segments)
    if args.segments is None:
        text = generate_sdf(mech, args.closure)
    else:
        from tsdtm_drake.structure.elements import build_structure
        from tsdtm_drake.structure.sdf import structure_sdf

        text = structure_sdf(build_structure(mech, args.segments, args.boundary))
    path = write_text(args.output, text, OUT)
    kind = f"closure={args.closure}" if args.segments is None else f"structural, k={args.segments}, boundary={args.boundary}"
    print(f"wrote {path} ({len(text)} bytes, {kind})")


def cmd_mobility(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.multibody.mobility import mobility
    from tsdtm_drake.multibody.plant import load_plant

    if not 0 <= args.at <= 1:
        raise InputError("--at", f"must lie in [0, 1], got {args.at:g}")
    spec = _spec(args)
    rep = mobility(load_plant(Mechanism(spec)), args.at)
    d = rep.as_dict()
    if args.json:
        _print_json({k: d[k] for k in ("bodies", "joints", "closures", "grubler", "numerical")} | d)
        return
    for k, v in d.items():
        print(f"{k:>26}: {v}")


def cmd_animate(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.animate import record_sweep
    from tsdtm_drake.outputs.io import check_output_file

    spec = _spec(args)
    check_output_file(args.output, OUT)
    info = record_sweep(Mechanism(spec), args.output)
    print(f"wrote {info['path']} ({info['bytes']} bytes, {info['frames']} frames)")


DEPLOY_FILES = ("summary.json", "timeseries.csv", "kinematics_unit0.csv", "kinematics_unit0.png", "deployment_history.png", "energy.png",
                "deployment.html")  # what `deploy -o` owns in its folder


def _check_run_size(mech, cfg, args) -> None:
    """Refuse, before the plant is built, a run the machine cannot finish: the plant steps to the simulated-time bound
    run_deployment advances to (per half cycle max_time_factor x the reel profile's stroke time + max_time_margin)
    over data/deployment.json's run_limits.max_plant_steps; blamed on --time-step when the default step would do,
    else on --speed."""
    import numpy as np

    from tsdtm_drake.deployment.diagram import speed_profile
    from tsdtm_drake.deployment.path import unit_hinges

    if "cable" not in mech.unit.topo or "chord_hinges" not in mech.unit.topo:
        return  # no cable to reel: build_deployment says so
    unit_hinges(mech)  # a variant the chord cable cannot deploy: refused here as build_deployment would, naming --variant
    seq = cfg.sequence
    limit = float(load_deployment()["run_limits"]["max_plant_steps"])
    with np.errstate(all="ignore"):  # a speed near the smallest float: the stroke time overflows to inf, refused below
        lp, vp = speed_profile(mech, cfg, seq.speed)
        stroke_time = float(np.sum(np.diff(lp) / (0.5 * (vp[1:] + vp[:-1]))))  # as DeploymentPlan.profile_stroke_time
    bound = (2 if args.cycle else 1) * (seq.max_time_factor * stroke_time + seq.max_time_margin)
    dt = cfg.time_step if args.time_step is None else args.time_step
    steps = bound / dt
    if math.isfinite(steps) and steps <= limit:
        return
    default_steps = bound / cfg.time_step
    if args.time_step is not None and (args.speed is None or (math.isfinite(default_steps) and default_steps <= limit)):
        raise InputError("--time-step", f"{dt:g} s makes {steps:.3g} plant steps to the run's {bound:.4g} s bound of simulated time, more "
                                        f"than the {limit:.3g} this machine is given (run_limits in data/deployment.json)")
    raise InputError("--speed", f"{seq.speed:g} m/s makes the run's bound of simulated time {bound:.3g} s, {steps:.3g} plant steps at "
                                f"{dt:g} s, more than the {limit:.3g} this machine is given (run_limits in data/deployment.json)")


def cmd_deploy(args) -> None:
    from dataclasses import replace

    from tsdtm_drake import progress
    from tsdtm_drake.deployment.config import DeploymentConfig
    from tsdtm_drake.deployment.run import build_deployment, run_deployment
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.animate import prepare_meshcat, visual_radius
    from tsdtm_drake.outputs.deployment import write_outputs
    from tsdtm_drake.outputs.io import check_output_dir, design_record, moved, result_dir

    # the design, the output path, the speed and the run's size are checked before the long simulation; nothing is
    # written until the end
    spec = _spec(args)
    check_output_dir(args.output, OUT)
    mech = Mechanism(spec)
    cfg = DeploymentConfig.load()
    if args.cable_force is not None:
        cfg = replace(cfg, cable=replace(cfg.cable, force_model=args.cable_force))
    if args.speed is not None:
        cfg = cfg.with_speed(args.speed)
    if args.time_step is not None and not 0 < args.time_step <= 0.1:
        raise InputError("--time-step", f"must be > 0 and <= 0.1 s, got {args.time_step:g}")
    _check_run_size(mech, cfg, args)
    meshcat = None if args.no_recording else prepare_meshcat(mech)
    dep = build_deployment(mech, cfg, gravity=args.gravity, meshcat=meshcat, time_step=args.time_step,
                           visual_radius=0.0 if meshcat is None else visual_radius(mech))
    _warn(args)
    with progress.using(progress.Reporter()):
        res = run_deployment(dep, cycle=args.cycle)
    with result_dir(args.output, OUT, owns=DEPLOY_FILES) as tmp:
        files = write_outputs(dep, res, tmp, recording=not args.no_recording, design=design_record(spec))
    files = moved(files, tmp, args.output)
    s = res.summary

    def t(key: str) -> str:
        v = s.get(key)
        return "n/a" if v is None or not math.isfinite(v) else f"{v:.2f} s"

    print(f"lock-up {t('deploy_time_s')}, intermediate {t('intermediate_time_s')}, cycle {t('cycle_time_s')}; "
          f"peak tension {s['peak_tension_N']:.1f} N, peak joint force {s['peak_joint_force_N']:.1f} N; "
          f"{s['realtime_factor']:.2f}x real time")
    print(f"wrote {files['summary']}")


MODAL_FILES = ("modes.json", "modes.csv", "modes.md", "mode_shapes.png", "mode_shapes.html")  # what `modal -o` owns in its folder


def cmd_modal(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir, write_csv, write_json, write_text
    from tsdtm_drake.outputs.modal import mode_sheet, modes_markdown, modes_rows, record_modes
    from tsdtm_drake.structure.elements import JointStiffness, build_structure, hinge_torsion_range
    from tsdtm_drake.structure.modal import ModalProblem, check_mode_count
    from tsdtm_drake.structure.studies import fe_check

    spec = _spec(args)
    check_mode_count(args.modes)  # before the plant is built
    if args.hinge_stiffness is not None and not args.hinge_stiffness > 0:
        raise InputError("--hinge-stiffness", f"must be > 0 N m/rad (0 is a free hinge: the ring is a mechanism), got {args.hinge_stiffness:g}")
    if args.output is not None:
        check_output_dir(args.output, OUT)
    mech = Mechanism(spec)
    _check_model_size(mech, args.segments)
    js = JointStiffness.default(hinge_torsion=args.hinge_stiffness)
    structure = build_structure(mech, args.segments, args.boundary, js)  # seconds at most; the plant and K are the long part
    lo, hi = hinge_torsion_range(structure)
    if not lo <= js.hinge_torsion <= hi:
        raise InputError("--hinge-stiffness", f"{js.hinge_torsion:g} N m/rad is outside [{lo:.3g}, {hi:.3g}], the range this model "
                                              f"(k = {structure.segments_per_tube}) resolves: within 1/sqrt(eps) = 6.7e7 of its other "
                                              "rotational springs (docs/modal.md)")
    _warn(args)
    problem = ModalProblem(mech, args.segments, args.boundary, js, structure=structure)
    res = problem.solve(args.modes)
    d = res.as_dict() | {"hinge_stiffness_Nm_per_rad": js.hinge_torsion, "hinge_stiffness_range_Nm_per_rad": [lo, hi],
                         "design": design_record(spec)}
    fe = fe_check(problem, res) if args.check_fe else None
    if fe:
        d.update(fe.as_dict())
    if args.output is not None:
        from pathlib import Path

        out = Path(args.output)
        with result_dir(out, OUT, owns=MODAL_FILES) as tmp:
            n = min(6, args.modes)
            write_csv(tmp / "modes.csv", modes_rows(res, fe))
            write_text(tmp / "modes.md", modes_markdown(res, fe))
            mode_sheet(problem, res, tmp / "mode_shapes.png", n=n)
            d["files"] = {k: str(out / f) for k, f in (("json", "modes.json"), ("csv", "modes.csv"), ("markdown", "modes.md"),
                                                       ("mode_shapes_png", "mode_shapes.png"))}
            if not args.no_recording:
                rec = record_modes(mech, tmp / "mode_shapes.html", n=n, boundary=args.boundary, stiffness=js)
                d["files"]["mode_shapes_html"] = str(out / "mode_shapes.html")
                d["recording_segments"] = rec["segments"]
            write_json(tmp / "modes.json", d)
    if args.json:
        _print_json(d)
        return
    print(modes_markdown(res, fe), end="")
    t = res.timings_s
    print(f"plant {t['plant']:.2f} s, M {t['mass']:.2f} s, K {t['stiffness']:.2f} s ({res.stiffness_info['directions']} AutoDiff directions), "
          f"eigensolve {t['eigen']:.2f} s")
    if fe:
        print(f"FE (PyNite frame) max |Drake - FE| over the first {fe.compared_modes} modes: {100 * fe.max_relative_difference:.2f} %")
    if args.output is not None:
        print(f"wrote {d['files']['json']}")


TRAJOPT_FILES = ("summary.json", "profile.csv", "profile.png", "table3.csv", "replay.png", "replay.csv", "replay_tension.csv",
                 "replay.html")  # what `optimize-deployment -o` owns in its folder (outputs/trajopt.write_outputs)


def cmd_optimize_deployment(args) -> None:
    from pathlib import Path

    from tsdtm_drake import progress
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.optimize.trajectory.study import optimize_deployment
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir
    from tsdtm_drake.outputs.trajopt import write_outputs

    # the output path, the design and every limit are checked before the solves (the limits inside optimize_deployment,
    # each naming its own option); nothing is written until the end, and then all at once
    check_output_dir(args.output, OUT)
    spec = _spec(args)
    mech = Mechanism(spec)
    meshcat = None
    if not args.no_recording:
        from tsdtm_drake.outputs.animate import prepare_meshcat, visual_radius

        def meshcat():
            return prepare_meshcat(mech)
    with progress.using(progress.Reporter()):
        study = optimize_deployment(mech, args.min_tension, args.max_tension, args.lockup_speed, args.max_post_speed, args.stow,
                                    replay=not args.no_replay, meshcat=meshcat, full_coordinate=args.full_coordinate,
                                    visual_radius=0.0 if args.no_recording else visual_radius(mech))
    _warn(args)
    study.summary["design"] = design_record(spec)  # summary.json records the design it is about
    with result_dir(args.output, OUT, owns=TRAJOPT_FILES) as tmp:
        files = write_outputs(tmp, study)
    d = study.summary | {"files": {k: str(Path(args.output) / v) for k, v in files.items()}}
    if args.json:
        _print_json(d)
        return
    top = "" if d["toppra_time_s"] is None else f", TOPP-RA {d['toppra_time_s']:.2f} s"
    print(f"minimum {d['direction']} time {d['optimal_time_s']:.2f} s{top} ({d['solver_status']}, {d['solve_time_s']:.1f} s); "
          f"paper Table 3 {d['paper_table3_deploy_time_s']} s (printed)")
    if d["full_coordinate_time_s"] is not None:
        print(f"full coordinates {d['full_coordinate_time_s']:.2f} s ({d['full_coordinate_vs_reduced_percent']:+.2f} % against the reduced "
              f"DC at {d['full_coordinate_knots']} knots, {d['full_coordinate_solver_status']}); closure residual "
              f"{d['full_coordinate_closure_residual_knots_m']:.1e} m at knots, {d['full_coordinate_closure_residual_midpoints_m']:.1e} m between")
    if d["replay_lockup_time_s"] is not None:
        print(f"replay lock-up {d['replay_lockup_time_s']:.2f} s, tension {d['replay_min_tension_N']:.1f}-{d['replay_peak_tension_N']:.1f} N, "
              f"shock {d['replay_lockup_shock_N']:.1f} N; the driver's profile {d['baseline_lockup_time_s']:.2f} s")
    print(f"wrote {Path(args.output) / 'summary.json'}")


def cmd_report(args) -> None:
    from tsdtm_drake.outputs.io import check_output_dir
    from tsdtm_drake.outputs.report import ReportOptions, run_report, select

    check_output_dir(args.output, OUT)
    select(args.only)  # an unknown section name fails before anything runs
    if args.workers < 1:
        raise InputError("--workers", f"must be >= 1, got {args.workers}")
    if args.modes < 1:
        raise InputError("--modes", f"must be >= 1, got {args.modes}")
    if args.segments is not None and args.segments < 1:
        raise InputError("--segments", f"must be >= 1, got {args.segments}")
    if args.speed is not None and args.speed <= 0:
        raise InputError("--speed", f"must be > 0 m/s, got {args.speed:g}")
    opts = ReportOptions(spec=_spec(args), segments=args.segments, modes=args.modes, speed=args.speed, recordings=not args.no_recordings)
    index = run_report(args.output, opts, only=args.only, cache_dir=args.cache, workers=args.workers, show_progress=not args.quiet)
    print(f"report: {index}")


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
per material), report (its estimate: `tsdtm report --help`).

materials: {materials}
sections:  {sections}
"""


# ---- materials and thermal ----------------------------------------------------------------------
def _ring_results(name: str, args) -> dict:
    """Ring mass for one database row; with --ring also f1 (Drake structural model) and the free-ring thermal distortion."""
    from tsdtm_drake.model.mechanism import Mechanism, RingSpec

    keys = ["ring_mass_kg"] + (["f1_hz"] + [f"{c}_{q}" for c in ("soak-cold", "gradient") for q in ("radius_change_m", "rms_out_of_plane_m")]
                               if args.ring else [])
    out: dict = dict.fromkeys(keys) | {"ring_error": ""}  # same keys on every row (CSV)
    try:
        mech = Mechanism(RingSpec(material=name))
        out["ring_mass_kg"] = mech.total_mass
        if args.ring:
            from tsdtm_drake.structure.modal import ModalProblem
            from tsdtm_drake.structure.thermal import ThermalModel

            out["f1_hz"] = ModalProblem(mech, args.segments).solve(1, describe_modes=False).frequencies_hz[0]
            tm = ThermalModel(mech)
            for case in ("soak-cold", "gradient"):
                r = tm.solve(case, "free").result
                out[f"{case}_radius_change_m"], out[f"{case}_rms_out_of_plane_m"] = r.radius_change_m, r.rms_out_of_plane_m
    except InputError as e:  # a blank property this analysis needs: reported per row, not fatal for the table
        out["ring_error"] = str(e).split(": ", 1)[1]
    return out


MATERIALS_FILES = ("materials.json", "materials.csv", "ashby_pareto.png", "svm_boundary.png")  # what `materials -o` owns
THERMAL_FILES = ("thermal.json", "thermal_deformed.png")  # what `thermal -o` owns


def cmd_materials(args) -> None:
    from tsdtm_drake.config import materials
    from tsdtm_drake.model.mechanism import RingSpec
    from tsdtm_drake.optimize.design.materials import CTE_MAX, SPECIFIC_MODULUS_MIN, as_dict, index_table, select
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir, write_csv, write_json

    if args.segments is not None and args.segments < 1:
        raise InputError("--segments", f"must be >= 1, got {args.segments}")
    if args.ring:
        from tsdtm_drake.model.mechanism import Mechanism

        _check_model_size(Mechanism(RingSpec()), args.segments)
    rows = list(materials().values())
    out = check_output_dir(args.output, OUT) if args.output is not None else None
    full, paper, lenient = select(rows), select([m for m in rows if m.paper_row]), select(rows, unknown_passes=True)
    idx = {r["name"]: r for r in index_table(rows)}
    d = as_dict(full)
    for r in d["materials"]:
        r.update({k: v for k, v in idx[r["name"]].items() if k not in ("name", "class")}, **_ring_results(r["name"], args))
    d["ring_design"] = design_record(RingSpec()) | {"material": "each row's own (ring_mass_kg and, with --ring, f1 and thermal)"}
    d.update(selected_from_paper_rows=paper.selected, svm_paper_rows=as_dict(paper)["svm"],
             selected_if_unknown_max_temperature_passes=lenient.selected,
             label_rule={"specific_modulus_min_m2_s2": SPECIFIC_MODULUS_MIN, "abs_cte_max_per_K": CTE_MAX})
    if out is not None:
        from tsdtm_drake.optimize.design.materials import index_table as _it
        from tsdtm_drake.outputs.materials import ashby_plot, svm_boundary_plot

        with result_dir(out, OUT, owns=MATERIALS_FILES) as tmp:
            write_csv(tmp / "materials.csv", d["materials"])
            ashby_plot(rows, _it(rows), tmp / "ashby_pareto.png", full.selected)
            svm_boundary_plot(rows, tmp / "svm_boundary.png", SPECIFIC_MODULUS_MIN, CTE_MAX)
            d["files"] = {k: str(out / f) for k, f in (("json", "materials.json"), ("csv", "materials.csv"), ("ashby_png", "ashby_pareto.png"),
                                                       ("svm_png", "svm_boundary.png"))}
            write_json(tmp / "materials.json", d)
    if args.json:
        _print_json(d)
        return
    print(f"{'material':<24} {'filter':<6} {'svm':<5} {'score':>6} {'E/rho MJ/kg':>11} {'ring kg':>8}" + ("   f1 Hz" if args.ring else ""))
    for r in d["materials"]:
        sc = "" if r["score"] is None else f"{r['score']:.3f}"
        er = "" if r["E/rho"] is None else f"{r['E/rho'] / 1e6:.1f}"
        mass = "-" if r["ring_mass_kg"] is None else f"{r['ring_mass_kg']:.1f}"
        f1 = f"  {r['f1_hz']:.4f}" if r.get("f1_hz") is not None else ""
        print(f"{r['name']:<24} {str(r['passes_thermal_filter']):<6} {str(r['svm_suitable']):<5} {sc:>6} {er:>11} {mass:>8}{f1}")
    sv = d["svm"]
    print(f"SVM: {sv['n_train']} labelled rows, {sv['cv_folds']}-fold CV accuracy {sv['cv_accuracy']:.3f} +- {sv['cv_accuracy_std']:.3f}")
    print(f"selected: {d['selected']}; from the paper's rows: {d['selected_from_paper_rows']}; "
          f"if a blank max temperature passed: {d['selected_if_unknown_max_temperature_passes']}")


def cmd_thermal(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir, write_json
    from tsdtm_drake.structure.thermal import thermal_distortion

    spec = _spec(args)
    if args.scale is not None and not args.scale > 0:
        raise InputError("--scale", f"must be > 0 (the deformed shape's exaggeration), got {args.scale:g}")
    out = check_output_dir(args.output, OUT) if args.output is not None else None
    sol = thermal_distortion(Mechanism(spec), args.case, args.boundary)
    d = sol.result.as_dict()
    if out is not None:
        from tsdtm_drake.outputs.materials import deformed_shape_plot

        with result_dir(out, OUT, owns=THERMAL_FILES) as tmp:
            _, scale = deformed_shape_plot(sol, tmp / "thermal_deformed.png", args.scale)
            d["files"] = {"json": str(out / "thermal.json"), "deformed_png": str(out / "thermal_deformed.png")}
            d["figure_scale"] = scale
            write_json(tmp / "thermal.json", d | {"design": design_record(spec)})
    if args.json:
        _print_json(d | {"design": design_record(spec)})
        return
    for k, v in d.items():
        print(f"{k:>22}: {v:.4g}" if isinstance(v, float) else f"{k:>22}: {v}")


def _add_materials_parsers(sub) -> None:
    mt = sub.add_parser("materials", help="materials database: thermal filter, SVM label, paper score, indices, Pareto; selected material")
    mt.add_argument("--ring", action="store_true", help="also f1 and free-ring thermal distortion per material (slow: a structural model each)")
    mt.add_argument("--segments", type=int, default=4, help="with --ring: rigid-finite-element elements per tube for f1 (default %(default)s)")
    mt.add_argument("--json", action="store_true", help="one JSON object on stdout")
    mt.add_argument("-o", "--output", default=None, help="output directory (materials.json/.csv, ashby_pareto.png, svm_boundary.png)")
    mt.set_defaults(func=cmd_materials)

    th = sub.add_parser("thermal", help="LEO thermal distortion of the deployed ring (PyNite frame, member initial strain)")
    _model_options(th)
    th.add_argument("--case", default="soak-cold", choices=["soak-cold", "soak-hot", "gradient"], help="load case (tsdtm_drake/data/thermal.json)")
    th.add_argument("--boundary", default="cantilever", choices=["cantilever", "free"],
                    help="cantilever: base post clamped; free: statically determinate 3-2-1 support (a uniform soak is stress-free)")
    th.add_argument("--scale", type=_finite_float, default=None, help="deformed-shape exaggeration (default: a power of ten)")
    th.add_argument("--json", action="store_true", help="one JSON object on stdout")
    th.add_argument("-o", "--output", default=None, help="output directory (thermal.json, thermal_deformed.png)")
    th.set_defaults(func=cmd_thermal)


def build_parser() -> argparse.ArgumentParser:
    cat = load_catalog()
    p = _Parser(prog=PROG, description="Triple-Scissor Deployable Truss Mechanism: parameters -> linkage -> SDF -> Drake plant.",
                epilog=EPILOG.format(materials=", ".join(cat.materials), sections=", ".join(cat.sections)),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    g = sub.add_parser("geometry", help="link lengths, envelope and storage ratios (seconds)")
    _model_options(g)
    g.add_argument("--json", action="store_true", help="one JSON object on stdout")
    g.set_defaults(func=cmd_geometry)

    s = sub.add_parser("sdf", help="write the SDFormat model (seconds)")
    _model_options(s)
    s.add_argument("--closure", default="constraint", choices=["constraint", "bushing"],
                   help="loop closures as drake:ball_constraint pairs (discrete SAP) or drake:linear_bushing_rpy (continuous)")
    s.add_argument("--segments", type=_int, default=None, help="write the structural model instead: k rigid-finite-element elements per "
                   "tube, every body floating, every connection a drake:linear_bushing_rpy (see docs/modal.md)")
    s.add_argument("--boundary", default="cantilever", choices=["cantilever", "free"], help="structural model only: base post welded or free")
    s.add_argument("-o", "--output", required=True, help="the .sdf file to write (one file)")
    s.set_defaults(func=cmd_sdf)

    m = sub.add_parser("mobility", help="Gruebler count beside the numerical mobility of the plant (seconds)")
    _model_options(m)
    m.add_argument("--at", type=_finite_float, default=cat.defaults.mobility_fraction,
                   help="deployment fraction (0 stowed, 1 deployed) to evaluate at (default %(default)s)")
    m.add_argument("--json", action="store_true", help="one JSON object on stdout")
    m.set_defaults(func=cmd_mobility)

    a = sub.add_parser("animate", help="headless Meshcat kinematic sweep stowed -> deployed -> stowed, saved as HTML (seconds)")
    _model_options(a)
    a.add_argument("-o", "--output", required=True, help="the .html file to write (one self-contained file)")
    a.set_defaults(func=cmd_animate)

    deployment = load_deployment()
    speed = deployment["simulation"]["speed_m_s"]
    d = sub.add_parser("deploy", help="rope-driven deployment simulation: SAP plant, winch, latches (LONG: a minute to several)")
    _model_options(d)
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
    d.add_argument("-o", "--output", required=True, help="output directory: summary.json, timeseries.csv, kinematics_unit0.csv, "
                   "kinematics_unit0.png, deployment_history.png, energy.png, deployment.html (unless --no-recording)")
    d.set_defaults(func=cmd_deploy)

    mo = sub.add_parser("modal", help="natural frequencies and mode shapes of the deployed ring (LONG for a ring at the default k)")
    _model_options(mo)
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
    _model_options(r)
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
    return p


# ---- optimize-design (design optimisation, tsdtm_drake/optimize/design/) -------------------------------------
INFEASIBLE_LINE = "no design meets the requirements"  # the exit-3 line of an infeasible problem


def _count(value: int | None, option: str, low: int) -> None:
    if value is not None and value < low:
        raise InputError(option, f"must be an integer >= {low}, got {value}")


def _positive(value: float | None, option: str, unit: str) -> None:
    if value is not None and not value > 0:
        raise InputError(option, f"must be > 0 {unit}, got {value:g}")


def _no_design(text: str, status: dict, as_json: bool) -> None:
    """An infeasible problem: the status object (--json) or nothing on stdout, one line on stderr, exit 3."""
    if as_json:
        _print_json(status)
    print(f"{PROG}: {INFEASIBLE_LINE}: {text}", file=sys.stderr)
    raise SystemExit(3)


DESIGN_FILES = ("design.json", "design_table.md", "design_table.csv", "design_convergence.png", "design_pareto.png", "design_pareto.json",
                "design_pareto.csv", "design_optimum.sdf", "design_optimum_modes.html")  # what `optimize-design -o` owns in its folder


def _design_problem(args, cfg, kind: str, units: list[int], mats: list[str]) -> dict:
    """What optimize-design was asked (SI): the problem, the candidate units and materials, the requirements and the models;
    with the optimum's own `design` (a Pareto point's, per point) it records the design design.json is about."""
    from tsdtm_drake.outputs.io import strict

    return strict({"problem": args.problem, "kind": kind, "method": args.method, "units": list(units), "materials": list(mats),
                   "f_min_hz": cfg.requirements.f_min_hz if args.f_min is None else args.f_min, "mass_budget_kg": args.mass_budget,
                   "boundary": cfg.requirements.boundary if args.boundary is None else args.boundary, "fix_geometry": args.fix_geometry,
                   "segments": args.segments, "refine_segments": args.refine_segments, "verify_segments": args.verify_segments,
                   "space": args.space if args.method == "surrogate" else None})


def cmd_optimize_design(args) -> None:
    """Exit 0 with a design, 2 for bad input, 3 when no design meets the requirements (one line naming the binding one)."""
    from tsdtm_drake import progress
    from tsdtm_drake.optimize.design import sweeps
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.optimize.design.refine import Route
    from tsdtm_drake.optimize.design.sqp import Problem
    from tsdtm_drake.outputs.io import check_output_dir, result_dir

    cfg = load_design_config()
    # every input is checked before the optimisation, each naming its own option; nothing is written until the end
    units = sweeps.parse_units(args.units, args.units_range, cfg.defaults.units)
    _positive(args.f_min, "--f-min", "Hz")
    _positive(args.mass_budget, "--mass-budget", "kg")
    _count(args.segments, "--segments", 1)
    _count(args.refine_segments, "--refine-segments", 0)
    _count(args.verify_segments, "--verify-segments", 0)
    _count(args.samples, "--samples", 4)
    f_list = _f_sweep(args.f_sweep) if args.problem == "pareto" else None
    kind = "min-mass" if args.problem == "pareto" else args.problem
    problem = Problem(kind, args.f_min, args.mass_budget, args.fix_geometry)
    mats = sweeps.candidate_materials(args.materials, load_catalog().defaults.material)
    if args.output is not None:
        check_output_dir(args.output, OUT)
    if args.method == "surrogate":
        from tsdtm_drake.optimize.design import surrogate

        with progress.using(progress.Reporter()):
            out = surrogate.run(units[0], f_min=args.f_min, samples=args.samples, scheduler=args.scheduler, segments=args.segments,
                                verify_segments=args.verify_segments, show_progress=not args.json, space=args.space)
        result, rows, history, pareto, best = out["result"], out["rows"], out["history"], None, None
    elif args.problem == "pareto":
        route = Route.from_config(cfg, problem, args.refine_segments, args.verify_segments, cfg.defaults.pareto_max_corrections)
        geometry = tuple(RingDesign(units[0], args.segments, boundary=args.boundary).baseline()[:2]) if args.fix_geometry else None
        result = {"problem": "pareto", "geometry": "fixed" if geometry else "free", "verify_segments": route.verify_segments, "points": []}
        with progress.using(progress.Reporter()), \
                progress.current().stage("Pareto points", total=len(units) * len(f_list), unit="point") as st:
            def on_point(row: dict, s) -> None:
                result["points"].append({**row, **(s.as_dict() if s is not None else {})})
                st.advance(note=f"N = {row['units']}, f_min {row['f_min_hz']:g} Hz: " +
                           (f"{row['mass_kg']:.2f} kg" if "mass_kg" in row else "infeasible"))

            pareto_rows, pareto = sweeps.pareto_sweep(units, f_list, lambda n: RingDesign(n, args.segments, boundary=args.boundary),
                                                      route, geometry=geometry, on_point=on_point)
        rows, history, best = [], None, None
    else:
        from tsdtm_drake.optimize.design.paper import paper_designs, solution_row

        def make(n, mat):
            return RingDesign(n, args.segments, boundary=args.boundary, material_name=mat)

        route = Route.from_config(cfg, problem, args.refine_segments, args.verify_segments)
        with progress.using(progress.Reporter()):
            best, per_mat = sweeps.best_over_materials(mats, units, make, route)
        per = {m: {str(n): s.as_dict() for n, s in per_n.items()} for m, per_n in per_mat.items()}
        if best is None:
            cands = [(m, n, s) for m, per_n in per_mat.items() for n, s in per_n.items()]
            if len(cands) == 1:  # one candidate: its own line, naming the binding requirement first
                text, status = cands[0][2].message, cands[0][2].as_dict()
            else:
                text = "; ".join(f"{m + ', ' if len(mats) > 1 else ''}N = {n}: {s.message}" for m, n, s in cands)
                status = {"problem": kind, "status": "infeasible", "message": text, "per_material" if len(mats) > 1 else "per_units":
                          per if len(mats) > 1 else per[mats[0]]}
            _no_design(text, status, args.json)
        result = best.as_dict()
        result["per_units"] = per[best.material]
        if len(mats) > 1:
            result["per_material"] = per
        rows = paper_designs(args.segments) + [solution_row("optimum", best)]
        history, pareto = best.history, None
    result["design_problem"] = _design_problem(args, cfg, kind, units, mats)
    if args.output is not None:
        from tsdtm_drake.outputs.design import write_design_outputs, write_optimum_model, write_pareto

        f_req = cfg.requirements.f_min_hz if args.f_min is None else args.f_min
        title = (f"SQP convergence: {args.problem}, N = {best.units}, {best.material}" if best is not None else None)
        with result_dir(args.output, OUT, owns=DESIGN_FILES) as tmp:
            write_design_outputs(tmp, result, rows, history, pareto if args.problem != "pareto" else None, f_min=f_req, title=title)
            if args.problem == "pareto":
                write_pareto(pareto_rows, tmp / "design_pareto.csv", tmp / "design_pareto.png")
            if best is not None:
                write_optimum_model(tmp, RingDesign(best.units, args.segments, boundary=args.boundary, material_name=best.material),
                                    best.v, record=not args.no_recording)
    if args.json:
        _print_json(result)
    elif args.problem == "pareto":
        for p in result["points"]:
            k = p.get("verified_segments")
            got = (f"{p['mass_kg']:.2f} kg, converged f1 {p['verified_frequency_hz']:.5f} Hz (from k = {k})" if "mass_kg" in p
                   else p.get("infeasible", ""))
            print(f"N = {p['units']}, f_min {p['f_min_hz']:g} Hz: " + got)
    else:
        from tsdtm_drake.outputs.io import json_text

        keys = ("problem", "status", "status_note", "design", "frequency_hz", "mass_kg", "solver_status", "active_constraints")
        print(json_text({k: result.get(k) for k in keys if k in result}, indent=1))


def _f_sweep(text: str | None) -> list[float]:
    """--f-sweep: comma-separated frequencies (Hz); None: design.json's defaults.f_sweep_hz."""
    if text is None:
        from tsdtm_drake.optimize.design.config import load_design_config

        return list(load_design_config().defaults.f_sweep_hz)
    try:
        f = [float(x) for x in text.split(",")]
    except ValueError:
        raise InputError("--f-sweep", f"must be comma-separated frequencies in Hz, got '{text}'") from None
    if not f or not all(math.isfinite(x) and x > 0 for x in f):
        raise InputError("--f-sweep", f"every frequency must be finite and > 0 Hz, got '{text}'")
    return f


def _add_optimize_design(sub) -> None:
    o = sub.add_parser("optimize-design", help="SQP (SNOPT) design optimisation of the ring on the structural model, or via a neural surrogate",
                       epilog=f"exit status: 0 a design, 2 bad input (one line naming the option), 3 {INFEASIBLE_LINE} (one line naming "
                              "the binding requirement; with --json the status object on stdout), 130 interrupted. Defaults: "
                              "tsdtm_drake/data/design.json.")
    o.add_argument("--problem", default="min-mass", choices=["min-mass", "max-aperture", "pareto"])
    o.add_argument("--f-min", type=_finite_float, default=None, help="required first frequency, Hz (default: tsdtm_drake/data/design.json)")
    o.add_argument("--f-sweep", default=None, help="pareto: comma-separated f_min values, Hz (default: design.json)")
    o.add_argument("--mass-budget", type=_finite_float, default=None, help="max-aperture: mass budget, kg")
    o.add_argument("--units", type=_int, default=None, help="number of units N (default: design.json)")
    o.add_argument("--units-range", default=None, help="A:B[:STEP]: solve each N, report the best")
    o.add_argument("--method", default="model", choices=["model", "surrogate"])
    o.add_argument("--samples", type=_int, default=None, help="surrogate: design samples (default: design.json)")
    o.add_argument("--space", default=None, choices=["tied", "full"],
                   help="surrogate: tied (aperture, angle, one section for every group) or full (12 variables); default design.json")
    o.add_argument("--scheduler", default=None, help="surrogate: address of an existing Dask scheduler (default: a LocalCluster)")
    o.add_argument("--segments", type=_int, default=None, help="elements per tube during the SQP (default: design.json)")
    o.add_argument("--refine-segments", type=_int, default=None, help="re-size the optimum on this finer k (default: design.json; 0 = no)")
    o.add_argument("--verify-segments", type=_int, default=None, help="re-evaluate the optimum at this k (default: design.json; 0 = no)")
    o.add_argument("--boundary", default=None, choices=["cantilever", "free"], help="support of the frequency requirement (default: design.json)")
    o.add_argument("--fix-geometry", action="store_true", help="size the members only (aperture and angle at their baseline)")
    o.add_argument("--materials", "--material", dest="materials", default=None, metavar="A,B,...|all-suitable",
                   help="tube materials to try (one min-mass per material, the lightest wins; default: tsdtm_drake/data/defaults.json's); "
                        "all-suitable: the materials.csv rows with E, density and Poisson's ratio that pass the thermal filter")
    o.add_argument("--no-recording", action="store_true", help="with -o: write the optimum's SDF but not its mode recording (HTML)")
    o.add_argument("--json", action="store_true", help="one JSON object on stdout")
    o.add_argument("-o", "--output", default=None, help="output directory")
    o.set_defaults(func=cmd_optimize_design)


_signals_seen: list[int] = []
_handler_pid: list[int] = []  # the process whose main installed the handlers


_IMPORTING = "<frozen importlib._bootstrap"
_RETRY_S, _DEFER_MAX_S = 0.02, 2.0  # while a module loads: look again every 20 ms, raise anyway after 2 s


def _importing(frame) -> bool:
    """Whether this frame runs inside an import (a module's code, or a native module's initialisation, on the stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith(_IMPORTING):
            return True
        frame = frame.f_back
    return False


def _on_signal(signum, frame) -> None:
    """Ctrl-C and SIGTERM raise KeyboardInterrupt at once (what Drake's solver callbacks and every cleanup already
    handle), so every `finally` of the run (staging directories) runs; which one came decides the exit status.

    Not inside an import: an exception raised while a native module initialises (pydrake's run Python code as they
    load) comes out as `ImportError: initialization failed`, or is swallowed and ends the process by SIGINT after
    the run, so the interrupt waits until the import has finished (looked at again every 20 ms, for at most 2 s).
    A forked worker that inherited the handler ends as the signal's default does, without a traceback of its own."""
    import time

    if _handler_pid and os.getpid() != _handler_pid[-1]:
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    _signals_seen.append(signum)
    _deferred_since.append(time.monotonic())
    _raise_when_imported(frame)


def _raise_when_imported(frame) -> None:
    import time

    if _importing(frame) and time.monotonic() - _deferred_since[0] < _DEFER_MAX_S:
        signal.signal(signal.SIGALRM, lambda _s, f: _raise_when_imported(f))
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
        return
    signal.setitimer(signal.ITIMER_REAL, 0)
    _deferred_since.clear()
    raise KeyboardInterrupt(signal.Signals(_signals_seen[-1]).name)


_deferred_since: list[float] = []


def _install_signal_handlers() -> dict:
    """Our handler for SIGINT and SIGTERM (one that was inherited as ignored stays ignored: nohup, a background job);
    returns the previous ones."""
    old = {}
    _handler_pid.append(os.getpid())
    if _threading_main():
        for s in (signal.SIGINT, signal.SIGTERM):
            h = signal.getsignal(s)
            if h is not signal.SIG_IGN:
                old[s] = signal.signal(s, _on_signal)
        if old:
            old[signal.SIGALRM] = signal.getsignal(signal.SIGALRM)  # _raise_when_imported's timer
    return old


def _threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _interrupted(e: BaseException) -> int:
    term = bool(_signals_seen) and _signals_seen[-1] == signal.SIGTERM
    print(f"{PROG}: {'terminated' if term else 'interrupted'}", file=sys.stderr)
    return EXIT_SIGTERM if term else EXIT_SIGINT


def _option(parameter: str) -> str:
    """The option an error names: "-o/--output" -> "--output" (one spelling per option), a library name as its option."""
    param = parameter.split("/")[-1]
    return param if param.startswith("-") or ":" in param else "--" + param.replace("_", "-")


def _with_suggestion(message: str) -> str:
    """A library's 'unknown X 'name' (known: a, b)' or 'must be one of a, b, got 'name'' with the closest name offered."""
    m = re.search(r"unknown [\w ]+ '([^']*)' \(known: ([^)]*)\)", message) or re.search(r"must be one of (.*), got '([^']*)'", message)
    if m is None or "did you mean" in message:
        return message
    word, known = (m[1], m[2]) if message[m.start():].startswith("unknown") else (m[2], m[1])
    return message + _suggest(word, [k.strip() for k in known.split(",")])


def _pending_warnings(args) -> None:
    """The design's warnings of a run that succeeded, if the command has not printed them yet (a failed run prints its
    one error line only)."""
    if args is not None and not getattr(args, "warned", False):
        _warn(args)


def _run(argv: Sequence[str] | None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")  # headless: figures are only ever written to files
    args = None
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help, --version, argparse's errors (already printed, one line)
            return int(e.code or 0)
        if args.command is None:
            parser.print_help(sys.stderr)
            return EXIT_INPUT
        args.func(args)
    except InputError as e:  # one line only: the design's warnings of a refused run are not printed
        _say_error(_option(e.parameter), _with_suggestion(str(e).split(": ", 1)[1]))
        return EXIT_INPUT
    except SolveError as e:
        _say_error(None, f"solve failed: {e}")
        return EXIT_SOLVE
    except OutputError as e:
        _say_error(_option(e.parameter), str(e).split(": ", 1)[1])
        return EXIT_OUTPUT
    if _deferred_since:  # a signal that came while a module loaded, not raised before the run ended: still an interrupt
        raise KeyboardInterrupt(signal.Signals(_signals_seen[-1]).name)
    _pending_warnings(args)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """The `tsdtm` command (also `python -m tsdtm_drake.cli`): the exit status of EPILOG. The signal handlers go in
    first, so an interrupt while the package and Drake load is one line too. Called with an argv (in-process use,
    the tests) the previous handlers are restored on return; called as the program (argv None: the console script,
    `python -m`), Ctrl-C and SIGTERM are ignored once the exit status is decided, so that the interpreter's
    shutdown keeps it (a signal then would end the process with no line after a complete run)."""
    old = _install_signal_handlers()
    _signals_seen.clear()
    try:
        try:
            return _run(argv)
        except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM anywhere in the run
            return _interrupted(e)
    except KeyboardInterrupt as e:  # a second one while the first was being reported
        return _interrupted(e)
    finally:
        if signal.SIGALRM in old:
            signal.setitimer(signal.ITIMER_REAL, 0)
        for s, h in old.items():
            signal.signal(s, signal.SIG_IGN if argv is None and s != signal.SIGALRM else h)
        _handler_pid.pop()
        _deferred_since.clear()


if __name__ == "__main__":
    sys.exit(main())
