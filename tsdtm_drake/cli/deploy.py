"""`tsdtm deploy`: the rope-driven deployment simulation, its run-size check before the plant is built."""

from __future__ import annotations

import math

from tsdtm_drake.cli import spatial
from tsdtm_drake.cli.contract import OUT, _spec, _warn, load_deployment
from tsdtm_drake.errors import InputError

DEPLOY_FILES = ("summary.json", "timeseries.csv", "kinematics_unit0.csv", "kinematics_unit0.png", "deployment_history.png", "energy.png",
                "deployment.html")  # what `deploy -o` owns in its folder


def _check_run_size(mech, cfg, args):
    """Refuse, before the plant is built, a run the machine cannot finish: the plant steps to the simulated-time bound
    run_deployment advances to (per half cycle max_time_factor x the reel profile's stroke time + max_time_margin; the
    soft start that run_deployment adds is known only once the plant is built) over data/deployment.json's
    run_limits.max_plant_steps; blamed on --time-step when the design's default step
    (deployment/step.choose_step) would do,
    else on --speed. Returns the reel's speed profile and the design's default step it computed (build_deployment's,
    computed once), (None, None) for a unit without a cable."""
    import numpy as np

    from tsdtm_drake.deployment.path import unit_hinges
    from tsdtm_drake.deployment.profile import speed_profile
    from tsdtm_drake.deployment.step import choose_step

    if "cable" not in mech.unit.topo or "chord_hinges" not in mech.unit.topo:
        return None, None  # no cable to reel: build_deployment says so
    unit_hinges(mech)  # a variant the chord cable cannot deploy: refused here as build_deployment would, naming --variant
    seq = cfg.sequence
    limit = float(load_deployment()["run_limits"]["max_plant_steps"])
    with np.errstate(all="ignore"):  # a speed near the smallest float: the stroke time overflows to inf, refused below
        lp, vp = speed_profile(mech, cfg, seq.speed)
        stroke_time = float(np.sum(np.diff(lp) / (0.5 * (vp[1:] + vp[:-1]))))  # as DeploymentPlan.profile_stroke_time
    bound = (2 if args.cycle else 1) * (seq.max_time_factor * stroke_time + seq.max_time_margin)
    default_dt = choose_step(mech, cfg, cfg.cable.force_model == "explicit" or args.gravity).time_step  # the design's step
    dt = default_dt if args.time_step is None else args.time_step
    steps = bound / dt
    if math.isfinite(steps) and steps <= limit:
        return (lp, vp), default_dt
    default_steps = bound / default_dt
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
    from tsdtm_drake.deployment.sizing import for_design
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.animate import prepare_meshcat, visual_radius
    from tsdtm_drake.outputs.deployment import write_outputs
    from tsdtm_drake.outputs.io import check_output_dir, design_record, moved, result_dir

    if not getattr(args, "replay_sample", None) and (dr := spatial.spatial_ring(args)) is not None:
        return spatial.deploy(args, dr)
    if getattr(args, "replay_sample", None):
        from tsdtm_drake.cli.reliability import replay_sample

        replay_sample(args, args.replay_sample)
        return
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
    cfg = for_design(mech, cfg)  # the design's springs and winch, sized once for the check and the build
    profile, default_dt = _check_run_size(mech, cfg, args)
    meshcat = None if args.no_recording else prepare_meshcat(mech)
    dep = build_deployment(mech, cfg, gravity=args.gravity, meshcat=meshcat,
                           time_step=default_dt if args.time_step is None else args.time_step,
                           visual_radius=0.0 if meshcat is None else visual_radius(mech), profile=profile, sized=True)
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
