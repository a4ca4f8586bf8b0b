"""`tsdtm reliability`: the deployment Monte Carlo (samples.csv as samples finish, summary.json, figures), and
`tsdtm deploy --replay-sample DIR:I`, sample I re-run exactly with its recording."""

from __future__ import annotations

import math
import sys

from tsdtm_drake.cli.contract import OUT, _option, _spec, _warn
from tsdtm_drake.errors import InputError


def add_reliability_parser(sub) -> None:
    from tsdtm_drake.cli.contract import _int, _model_options
    from tsdtm_drake.config import load_reliability

    st = load_reliability()["study"]
    r = sub.add_parser("reliability", help="deployment Monte Carlo: friction, scatter and faults; P(lock-up) with its interval "
                       "(LONG: a one-unit sample ~5 CPU s, a 12-unit one ~1-2 CPU min)",
                       description="Samples of the deployment with the uncertain inputs and faults of tsdtm_drake/data/reliability.json, "
                                   "on Dask (a LocalCluster, or --scheduler); docs/reliability.md.")
    _model_options(r)
    r.add_argument("--samples", type=_int, default=int(st["samples"]), help="number of samples (default %(default)s)")
    r.add_argument("--seed", type=_int, default=int(st["seed"]), help="study seed; sample i draws from (seed, i) (default %(default)s)")
    r.add_argument("--fault", action="append", default=[], metavar="NAME[:ARG][@P]",
                   help="latch-fails | latch-sticks | spring-broken | motor-stall:X | pulley-snag:K, in every sample or with "
                        "probability P per sample; repeatable")
    r.add_argument("--scatter", type=_int, choices=[0, 1], default=1, help="1: inputs from their distributions; 0: every input nominal")
    r.add_argument("--case", choices=["nominal", "cold", "hot"], default="nominal", help="thermal case (data/thermal.json soak cases)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_int, default=int(st["workers"]),
                   help="LocalCluster worker processes, 0: serial in this process (default %(default)s)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    r.add_argument("--resume", action="store_true", help="continue the study in -o (same design, seed, faults, scatter, case)")
    r.add_argument("--cycle", action="store_true", help="run each sample through the stow as well (default: lock-up and the hold)")
    plants = [k for k in load_reliability()["plants"] if not k.startswith("_")]
    r.add_argument("--plant", choices=plants, default=st["plant"],
                   help="the plant each sample runs on (data/reliability.json plants; docs/reliability.md): full = deployment.json's, "
                        "windowed = compliant latch, implicit cable, coarse step with the lock-up window (default %(default)s)")
    r.add_argument("--no-figures", action="store_true", help="skip the figures (and the two re-runs the worst-vs-nominal figure needs)")
    r.add_argument("--json", action="store_true", help="the summary as one JSON object on stdout")
    r.add_argument("-o", "--output", required=True, help="output directory: samples.csv, study.json, summary.json, figures")
    r.set_defaults(func=cmd_reliability)


def _design_args(args) -> dict:
    return {"aperture": args.aperture, "units": args.units, "variant": args.variant, "material": args.material, "section": args.section,
            "collars": args.collars, "deployed_angle_deg": args.deployed_angle, "stowed_angle_deg": args.stowed_angle}


def cmd_reliability(args) -> None:
    from tsdtm_drake import progress
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.io import check_output_dir, design_record, json_text
    from tsdtm_drake.outputs.reliability import StudyFiles
    from tsdtm_drake.reliability.inputs import Fault
    from tsdtm_drake.reliability.study import StudyPlan, run_study

    spec = _spec(args)
    mech = Mechanism(spec)
    if "cable" not in mech.unit.topo or "chord_hinges" not in mech.unit.topo:
        raise InputError("--variant", f"topology '{spec.topology}' defines no deployment cable or chord hinges")
    if args.samples < 1:
        raise InputError("--samples", f"must be >= 1, got {args.samples}")
    if args.workers < 0:
        raise InputError("--workers", f"must be >= 0, got {args.workers}")
    faults = tuple(Fault.parse(f).label for f in args.fault)
    check_output_dir(args.output, OUT)
    plan = StudyPlan(_design_args(args), args.samples, args.seed, faults, bool(args.scatter), args.case, args.cycle, args.plant)
    store = StudyFiles(args.output, _option(OUT))
    with progress.using(progress.Reporter()):
        summary = run_study(plan, store, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                            design_record=design_record(spec), on_ready=lambda: _warn(args))
    if not args.no_figures:
        summary["figures"] = {k: str(v) for k, v in _figures(plan, mech, store, summary).items()}
    store.write_summary(summary)
    if args.json:
        print(json_text(summary))
    else:
        lo, hi = summary["p_lockup_ci95"]
        t = summary["time_s"]
        print(f"P(lock-up) {summary['p_lockup']:.3f} [{lo:.3f}, {hi:.3f}] over {summary['samples']} samples; lock-up time p50 "
              + ("n/a" if t["p50"] is None else f"{t['p50']:.2f} s") + f"; outcomes {summary['outcomes']}", file=sys.stdout)
        print(f"wrote {args.output}/samples.csv, summary.json")


def _figures(plan, mech, store, summary: dict) -> dict:
    """The figures, with the nominal sample and the worst one (the first that did not lock, else the latest lock-up) re-run."""
    from dataclasses import replace

    from tsdtm_drake.outputs.reliability import figures
    from tsdtm_drake.reliability.runner import simulate_sample
    from tsdtm_drake.reliability.study import read_rows, sample_of

    _, text, _ = store.read()
    rows = read_rows(text or "")[: plan.samples]
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    failed = [r for r in rows if r["outcome"] != "locked"]
    worst = failed[0] if failed else max(rows, key=lambda r: float(r["time_s"]))
    w = simulate_sample(mech, sample_of(plan, int(worst["index"]), n_h, mech.n_units), plan.cycle, series=True, plant=plan.plant)
    nominal = simulate_sample(mech, sample_of(replace(plan, scatter=False, faults=()), 0, n_h, mech.n_units), plan.cycle, series=True,
                              plant=plan.plant)
    return figures(rows, summary, store.folder, w, nominal)


def replay_sample(args, target: str) -> None:
    """`deploy --replay-sample DIR:I`: sample I of the study in DIR re-run with its recording; its row must come out equal."""
    import json
    from pathlib import Path

    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.animate import prepare_meshcat, visual_radius
    from tsdtm_drake.outputs.io import check_output_dir, result_dir, write_json, write_text
    from tsdtm_drake.reliability.plant import plant_options
    from tsdtm_drake.reliability.runner import simulate_sample
    from tsdtm_drake.reliability.study import StudyPlan, cell, read_rows, sample_of

    folder, _, index = target.rpartition(":")
    try:
        i = int(index)
    except ValueError:
        raise InputError("--replay-sample", f"expected DIR:I, got '{target}'") from None
    study_path = Path(folder) / "study.json"
    if not study_path.is_file():
        raise InputError("--replay-sample", f"no study in '{folder}' (study.json missing)")
    study = json.loads(study_path.read_text(encoding="utf-8"))
    rows = {int(r["index"]): r for r in read_rows((Path(folder) / "samples.csv").read_text(encoding="utf-8"))}
    if i not in rows:
        raise InputError("--replay-sample", f"sample {i} is not in {folder}/samples.csv ({len(rows)} samples)")
    p = study["plan"]
    plan = StudyPlan(p["design"], p["samples"], p["seed"], tuple(p["faults"]), p["scatter"], p["case"], p["cycle"], p.get("plant", "full"))
    check_output_dir(args.output, OUT)
    mech = Mechanism(plan.spec())
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    reduced = plant_options(plan.plant).get("model") == "reduced"
    sample = sample_of(plan, i, n_h, mech.n_units)
    html = None
    if reduced:  # the study's own plant: the 1-DoF path (its loads from reliability/loads.py), recorded posed along the path
        row, hist = simulate_sample(mech, sample, plan.cycle, plant=plan.plant, series=not args.no_recording)
        if hist is not None:
            from tsdtm_drake.outputs.reliability import path_recording

            html = path_recording(mech, hist, f"reliability sample {i} of {folder}, reduced plant: {row['outcome']}")
        how = f"the study's plant '{plan.plant}' (the ring's 1-DoF closed-loop path; loads from its load model)"
    else:
        meshcat = None if args.no_recording else prepare_meshcat(mech)
        row, _ = simulate_sample(mech, sample, plan.cycle, meshcat=meshcat, visual_radius=0.0 if meshcat is None else visual_radius(mech),
                                 plant=plan.plant)
        html = None if meshcat is None else meshcat.StaticHtml()
        how = f"the study's plant '{plan.plant}' (multibody)"
    same = all(cell(row.get(c)) == rows[i][c] for c in study["columns"])
    with result_dir(args.output, OUT, owns=("sample.json", "deployment.html")) as tmp:
        write_json(tmp / "sample.json", {"study": folder, "index": i, "plant": plan.plant, "replayed_on": how,
                                         "row": {c: cell(row.get(c)) for c in study["columns"]}, "matches_samples_csv": same})
        if html is not None:
            write_text(tmp / "deployment.html", html)
    t = row["time_s"]
    print(f"sample {i}: {row['outcome']}" + (f" at {t:.2f} s" if isinstance(t, float) and math.isfinite(t) else "")
          + f" (unit {row['unit']}, hinge {row['hinge']}) on {how}; " + ("the same row as samples.csv" if same else "DIFFERS from samples.csv")
          + f"; wrote {args.output}/sample.json" + ("" if html is None else ", deployment.html"))
