"""The minimum-time deployment study behind `tsdtm optimize-deployment`: reduced model, DirectCollocation, the
TOPP-RA check on equal terms, the deployment driver's profile as the baseline, and the replay in the full SAP Diagram.

Two collocation solves for a deployment: the problem TOPP-RA also solves (the tension may step at t = 0), the
check; and from its solution the one that is replayed, whose tension starts at the spring-equilibrium tension
(an elastic cable cannot jump it). Nothing here writes files (outputs/trajopt.py does). Progress: one stage over the
study's steps (ETA from the rate so far) and, inside each solve, a stage counting the solver's evaluations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from tsdtm_drake import progress
from tsdtm_drake.config import load_deployment, paper_values
from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.trajectory.collocation import Profile, limit_options, limits, min_time
from tsdtm_drake.optimize.trajectory.config import trajopt_config
from tsdtm_drake.optimize.trajectory.reduced import ReducedModel, reduced_model
from tsdtm_drake.optimize.trajectory.replay import Run, simulate_full


@dataclass
class MinTimeStudy:
    summary: dict
    model: ReducedModel
    profile: Profile
    series: dict[str, np.ndarray]  # the profile sampled densely (Profile.sample)
    run: Run | None = None
    meshcat: object = None  # the replay's recording, if one was asked for
    equal_terms: Profile | None = None  # deploy: the collocation on TOPP-RA's terms (the check; the profile starts from it)


def _pct(a: float, b: float) -> float:
    return 100.0 * (a / b - 1.0)


def _full_coordinate(model: ReducedModel, lim) -> dict:
    """The second check of the reduced model: the unit's full-coordinate DirectCollocation, started from the reduced
    solution at the same knots (the data's `full_coordinate.knots`), and its time against that solution."""
    from tsdtm_drake.optimize.trajectory.full_coordinate import min_time_full

    cfg = trajopt_config().full_coordinate
    knots = cfg.knots
    red = min_time(model, lim, knots=knots)
    full = min_time_full(model, lim, knots=knots, initial=red, options={"Major iterations limit": cfg.major_iterations})
    return {"full_coordinate_time_s": full.duration, "full_coordinate_knots": knots, "full_coordinate_reduced_time_s": red.duration,
            "full_coordinate_vs_reduced_percent": _pct(full.duration, red.duration), "full_coordinate_solver_status": full.status,
            "full_coordinate_solve_time_s": full.solve_time, "full_coordinate_max_constraint_violation": full.max_constraint_violation,
            "full_coordinate_closure_residual_knots_m": full.closure_residual_knots,
            "full_coordinate_closure_residual_midpoints_m": full.closure_residual_midpoints}


def optimize_deployment(mech, min_tension=None, max_tension=None, lockup_speed=None, max_post_speed=None, stow: bool = False,
                        replay: bool = True, knots: int | None = None, tension_rate: float | None = None,
                        meshcat: Callable[[], object] | None = None, full_coordinate: bool = False,
                        visual_radius: float = 0.0) -> MinTimeStudy:
    """Reduced model, DirectCollocation, TOPP-RA check and (deploy, `replay`) the driver's profile and the replay;
    `meshcat` makes the Meshcat the replay records to (called only once the limits have been accepted);
    `full_coordinate` (one unit, deploy): also the full-coordinate DirectCollocation against the reduced one at its knots."""
    from tsdtm_drake.optimize.trajectory.toppra_check import toppra_min_time

    if full_coordinate and (mech.n_units != 1 or stow):
        raise InputError("full-coordinate", f"is for one unit only (a {mech.n_units}-unit tree is too large for its AutoDiff program)"
                         if mech.n_units != 1 else "is for the deployment, not --stow")
    limit_options(mech.n_units, load_deployment(), min_tension, max_tension, lockup_speed, max_post_speed, tension_rate)  # before the build
    t0 = time.perf_counter()
    model = reduced_model(mech)
    build_s = time.perf_counter() - t0
    lim = limits(model, min_tension, max_tension, lockup_speed, max_post_speed, stow=stow, tension_rate=tension_rate, knots=knots)
    steps = (["DirectCollocation on TOPP-RA's terms", "TOPP-RA"] if not stow else []) + ["DirectCollocation"] + \
        (["full-coordinate DirectCollocation"] if full_coordinate else []) + (["the driver's profile", "replay"] if replay and not stow else [])
    with progress.current().stage("optimize-deployment", total=len(steps), unit="step") as st:
        def step(k: int) -> None:
            st.update(k, note=steps[k] if k < len(steps) else "")

        check, top = None, None
        if not stow:
            equal_terms = replace(lim, continuous_start=False, tension_rate=math.inf)
            step(0)
            check = min_time(model, equal_terms, knots=knots)
            step(1)
            top = toppra_min_time(model, equal_terms)
        step(steps.index("DirectCollocation"))
        prof = min_time(model, lim, knots=knots, stow=stow, initial=check)
        series = prof.sample(model, trajopt_config().collocation.dense_check_samples)
        summary, run, viewer = _summarise(mech, model, lim, prof, series, check, top, build_s, stow, replay, meshcat, full_coordinate,
                                          visual_radius, step, steps)
        step(len(steps))
    return MinTimeStudy(summary, model, prof, series, run, viewer, check)


def _summarise(mech, model: ReducedModel, lim, prof: Profile, series: dict, check, top, build_s: float, stow: bool, replay: bool,
               meshcat, full_coordinate: bool, visual_radius: float, step, steps: list[str]) -> tuple[dict, Run | None, object]:
    """The study's summary, with the full-coordinate check, the driver's profile and the replay run as asked."""
    from tsdtm_drake.deployment.run import build_deployment, run_deployment

    summary = {
        "units": mech.n_units, "aperture_m": mech.spec.aperture, "direction": "stow" if stow else "deploy",
        "optimal_time_s": prof.duration, "optimal_peak_tension_N": float(series["tension"].max()),
        "optimal_min_tension_N": float(series["tension"].min()),
        "toppra_time_s": None if top is None else top.duration,
        "collocation_equal_terms_time_s": None if check is None else check.duration,
        "collocation_over_toppra_percent": None if top is None else _pct(check.duration, top.duration),
        "solver": prof.solver, "solver_status": prof.status, "solve_time_s": prof.solve_time + (0.0 if check is None else check.solve_time),
        "knots": prof.knots, "max_violation_between_knots": prof.max_violation, "reduced_model_build_s": build_s,
        "toppra_solve_time_s": None if top is None else top.solve_time,
        "limits": {"min_tension_N": lim.min_tension, "max_tension_N": lim.max_tension, "reel_speed_m_s": lim.reel_speed,
                   "motor_torque_Nm": lim.motor_torque, "lockup_speed_rad_s": lim.lockup_speed, "max_post_speed_m_s": lim.max_post_speed,
                   "tension_rate_N_s": None if math.isinf(lim.tension_rate) else lim.tension_rate, "continuous_start": lim.continuous_start},
        "replay_lockup_time_s": None, "replay_peak_tension_N": None, "replay_min_tension_N": None, "replay_lockup_shock_N": None,
        "replay_max_closure_residual_m": None, "baseline_lockup_time_s": None, "full_coordinate_time_s": None,
        "paper_table3_deploy_time_s": paper_values()["table3_deployment_s"]["deploy_time_s"],
    }
    if full_coordinate:
        step(steps.index("full-coordinate DirectCollocation"))
        summary |= _full_coordinate(model, lim)
    run = viewer = None
    if replay and not stow:
        viewer = None if meshcat is None else meshcat()
        step(steps.index("the driver's profile"))
        base = run_deployment(build_deployment(mech), progress=False, kinematics=False).summary
        summary.update(baseline_lockup_time_s=base["deploy_time_s"], baseline_peak_tension_N=base["peak_tension_deploy_N"],
                       baseline_lockup_shock_N=base.get("lockup_shock_N"))
        step(steps.index("replay"))
        run = simulate_full(mech, prof.reel_command(model), model.fold_stowed, after_lock=trajopt_config().replay.after_lock,
                            meshcat=viewer, visual_radius=visual_radius if viewer is not None else 0.0)
        dep = run.deploying()
        peak = float(run.tension_max[dep].max())
        summary.update(replay_lockup_time_s=run.lockup_time, replay_peak_tension_N=peak, replay_min_tension_N=float(run.tension[dep].min()),
                       replay_lockup_error_percent=_pct(run.lockup_time, prof.duration),
                       replay_peak_tension_error_percent=_pct(peak, summary["optimal_peak_tension_N"]),
                       replay_lockup_shock_N=run.lockup_shock_N, replay_max_closure_residual_m=run.max_closure_residual_m,
                       replay_wall_s=run.wall_s)
    return summary, run, viewer
