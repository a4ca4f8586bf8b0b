"""`tsdtm optimize-deployment`: minimum-time deployment (DirectCollocation, TOPP-RA check, replay)."""

from __future__ import annotations

from tsdtm_drake.cli.contract import OUT, _print_json, _spec, _warn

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
