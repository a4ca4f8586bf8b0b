"""Cost per SAP step of the deployment plant, single tree against the spanning forest, and the full driver's speed.

    python analyses/bench_deploy.py [--units 1 12 24 48] [--steps 100] [--repeat 2] [--driver-time 10] [--accuracy]
                                     [--implicit-steps 0.02 0.04] [--candidate] [--split 1 12] [--geometry 2000]

Plant part: the deployment plant (hinge springs, latch welds off, no cable) released at 60 % deployed and
stepped at the default step; CPU ms per step (process time, best of --repeat, the two trees interleaved in
one run so the load on the machine cancels), simulated s per CPU s, the closure residual at the end, and the
growth exponent of the cost between 12 and 48 units. --accuracy adds the fold history of both trees against
a 2 ms single-tree reference over the same window. Driver part (`--units` without values skips the plant part): for
1 unit and the 12-unit ring from stowed over --driver-time simulated seconds, interleaved, the deployment plant
and rope reeling at constant speed, the same with the standard loggers, and `run_deployment` (supervisor,
latch monitor, loggers): CPU ms per step and the full driver's real-time factor per CPU second.
--implicit-steps adds the full driver with the implicit cable at larger plant steps (docs/deployment.md: the times hold,
the lock-up transients do not). Targets (issue 12): 12-unit driver >= 3x real time, one unit >= 50x, growth <= N^2
between 12 and 48. Split part (`--split` without values skips it): what `tsdtm deploy --no-recording` spends around
the simulation, one full run to lock-up per design, in process CPU s: the run-size check (the design sized, its step
and the reel's profile, passed to the build as the command does), build (Mechanism, plant, plan, Diagram), the
simulation (summary.json's cpu_time_s), metrics over the logs, the kinematic cross-check, and the files (CSV, three
figures, summary.json) into a temporary folder. Target (issue 20): everything but the simulation < 10 CPU s for the
12-unit ring. Geometry part (`--geometry N`, 0 skips it): the kinematic check's closed-loop rates at N scissor angles
along the stroke at its log spacing, UnitLinkage.rates_along (QR, one pass) against solve(start=) + tangent per angle,
CPU s of each and their largest difference relative to each quantity's scale.

--candidate: the --implicit-steps runs also with the compliant pawl and the lock-up window (the candidate default,
docs/deployment.md "Choosing the default step"). The window opens only near lock-up, so over the first 10 s it is not
in the figure: analyses/default_step_study.py times whole runs.
"""

import argparse
import contextlib
import math
import tempfile
import time
from dataclasses import replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import StepLogs, add_deployment, add_standard_loggers
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.errors import SolveError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.hinges import add_hinge_springs, add_latch_welds, fold_angles, hinges
from tsdtm_drake.multibody.plant import load_plant

TREES = ("single", "forest")

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--units", type=int, nargs="*", default=[1, 12, 24, 48])
parser.add_argument("--steps", type=int, default=100, help="SAP steps timed per run (fewer are used for 48 units)")
parser.add_argument("--repeat", type=int, default=2)
parser.add_argument("--driver-time", type=float, default=10.0, help="simulated s of the full driver (0 skips it)")
parser.add_argument("--accuracy", action="store_true")
parser.add_argument("--implicit-steps", type=float, nargs="*", default=[0.02, 0.04],
                    help="plant steps, s, at which the full driver also runs with the implicit cable (none: skip)")
parser.add_argument("--candidate", action="store_true",
                    help="the --implicit-steps runs with the candidate default: compliant pawl and lock-up window too")
parser.add_argument("--geometry", type=int, default=0, help="scissor angles of the closed-loop rates comparison (0: skip)")
parser.add_argument("--split", type=int, nargs="*", default=[1, 12],
                    help="units of the designs whose build / simulate / post-process split is measured (none: skip)")
args = parser.parse_args()
cfg = DeploymentConfig.load()
dt = cfg.time_step
springs = cfg.springs


def bare_plant(mech: Mechanism, tree: str, step: float):
    hs = hinges(mech, mech.unit.topo["chord_hinges"]["nodes"])

    def pre(plant, inst):
        add_hinge_springs(plant, inst, mech, hs, springs.stiffness, springs.free_angle, springs.damping)
        return add_latch_welds(plant, inst, mech, hs)

    rp = load_plant(mech, "constraint", time_step=step, tree=tree, pre_finalize=pre)
    return rp, hs


def released(rp, s: float = 0.6):
    sim = Simulator(rp.plant)
    ctx = sim.get_mutable_context()
    rp.plant.SetPositions(ctx, rp.q_from_geometry(s))
    for cid in rp.extra:
        rp.plant.SetConstraintActiveStatus(ctx, cid, False)
    sim.Initialize()
    return sim, ctx


def time_steps(mech: Mechanism, tree: str, steps: int) -> tuple[float, float, int]:
    rp, _ = bare_plant(mech, tree, dt)
    sim, ctx = released(rp)
    sim.AdvanceTo(dt)  # first step allocates
    c0 = time.process_time()
    sim.AdvanceTo((steps + 1) * dt)
    cost = (time.process_time() - c0) / steps
    return cost, rp.closure_residual(ctx), rp.plant.num_velocities()


def folds_over(mech: Mechanism, tree: str, step: float, window: float, samples: int = 10) -> np.ndarray:
    rp, hs = bare_plant(mech, tree, step)
    sim, ctx = released(rp)
    index = {n: int(rp.body(n).index()) for n in mech.bodies}
    out = []
    for t in np.linspace(window / samples, window, samples):
        sim.AdvanceTo(t)
        out.append(fold_angles(rp.plant.get_body_poses_output_port().Eval(ctx), index, hs))
    return np.degrees(np.array(out))


if args.units:
    print(f"plant part: SAP step {dt * 1e3:.0f} ms, hinge springs, released at 60 % deployed; CPU ms per step (best of {args.repeat})")
    print(f"{'units':>5} {'nv single':>9} {'nv forest':>9} {'single ms':>10} {'forest ms':>10} {'speed-up':>8} "
          f"{'single sim/CPU':>14} {'forest sim/CPU':>14} {'residual single':>15} {'residual forest':>15}")
costs: dict[tuple[int, str], float] = {}
for units in args.units:
    mech = Mechanism(RingSpec(units=units))
    steps = max(10, args.steps // 4) if units >= 48 else args.steps
    best = {t: (math.inf, 0.0, 0) for t in TREES}
    for _ in range(args.repeat):
        for tree in TREES:  # interleaved
            r = time_steps(mech, tree, steps)
            best[tree] = min(best[tree], r, key=lambda x: x[0])
    for tree in TREES:
        costs[(units, tree)] = best[tree][0]
    s, f = best["single"], best["forest"]
    print(f"{units:>5} {s[2]:>9} {f[2]:>9} {s[0] * 1e3:>10.2f} {f[0] * 1e3:>10.2f} {s[0] / f[0]:>7.2f}x "
          f"{dt / s[0]:>13.2f}x {dt / f[0]:>13.2f}x {s[1]:>15.1e} {f[1]:>15.1e}")
if 12 in args.units and 48 in args.units:
    for tree in TREES:
        p = math.log(costs[(48, tree)] / costs[(12, tree)]) / math.log(4.0)
        print(f"growth 12 -> 48 units, {tree}: N^{p:.2f} (target <= N^2)")

if args.accuracy:
    window = 1.0
    print(f"\naccuracy: fold angles over {window:g} s after release, against a 2 ms single-tree reference (max |d fold|, deg)")
    for units in [u for u in args.units if 1 < u <= 24]:
        mech = Mechanism(RingSpec(units=units))
        ref = folds_over(mech, "single", 2e-3, window)
        moved = float(np.max(np.abs(ref[-1] - ref[0])))
        line = [f"{units:>3} units (folds move {moved:.2f} deg)"]
        for tree in TREES:
            line.append(f"{tree} {dt * 1e3:.0f} ms: {float(np.max(np.abs(folds_over(mech, tree, dt, window) - ref))):.4f}")
        fr = folds_over(mech, "forest", 2e-3, window)
        line.append(f"forest 2 ms: {float(np.max(np.abs(fr - ref))):.2e}")
        print("  ".join(line))



def driver_parts(mech: Mechanism, loggers: bool) -> Simulator:
    """The deployment plant and rope reeling in at a constant speed (no supervisor), with or without the loggers."""
    builder = DiagramBuilder()
    parts = add_deployment(builder, mech, cfg)
    src = builder.AddSystem(ConstantVectorSource([cfg.sequence.speed]))
    builder.Connect(src.get_output_port(), parts.winch_command)
    logs = add_standard_loggers(builder, parts) if loggers else {}
    sim = Simulator(builder.Build())
    parts.set_stowed(sim.get_mutable_context())
    if logs:  # the every-step loggers publish from the monitor, as in run.simulate
        step_logs = StepLogs(logs, sim.get_context(), parts.plant.time_step())
        sim.set_monitor(lambda context: step_logs(context.get_time()) or EventStatus.Succeeded())
    sim.Initialize()
    return sim


def cpu_per_step(sim: Simulator, window: float) -> float:
    sim.AdvanceTo(dt)  # first step allocates
    c0 = time.process_time()
    sim.AdvanceTo(dt + window)
    return (time.process_time() - c0) * dt / window


def full_driver(mech: Mechanism, window: float, step: float | None = None, force_model: str | None = None,
                candidate: bool = False) -> float:
    """CPU s per simulated s of run_deployment over the window (default step and cable force unless given; `candidate`:
    with the compliant pawl and the lock-up window as well)."""
    config = cfg if force_model is None else replace(cfg, cable=replace(cfg.cable, force_model=force_model))
    if candidate:
        config = config.with_latch("compliant").with_window(True)
    dep = build_deployment(mech, config, time_step=step)
    c0 = time.process_time()
    with contextlib.suppress(SolveError):  # not deployed after the window: expected, only timed
        run_deployment(dep, progress=False, max_time=window, kinematics=False)
    return (time.process_time() - c0) / window


if args.driver_time > 0:
    w = args.driver_time
    print(f"\nfull driver from stowed, default tree, first {w:g} simulated s: CPU ms per step (best of {args.repeat}, interleaved)")
    print(f"{'units':>5} {'plant+rope':>10} {'+loggers':>9} {'full driver':>11} {'driver - plant+rope':>19} {'real-time factor':>16}")
    for units in (1, 12):
        mech = Mechanism(RingSpec(units=units))
        best = {k: math.inf for k in ("rope", "logs", "full")}
        for _ in range(args.repeat):
            best["rope"] = min(best["rope"], cpu_per_step(driver_parts(mech, False), w))
            best["logs"] = min(best["logs"], cpu_per_step(driver_parts(mech, True), w))
            best["full"] = min(best["full"], full_driver(mech, w) * dt)
            for step in args.implicit_steps:
                key = f"implicit {step * 1e3:g} ms"
                best[key] = min(best.get(key, math.inf), full_driver(mech, w, step, "implicit", args.candidate))
        print(f"{units:>5} {best['rope'] * 1e3:>10.3f} {best['logs'] * 1e3:>9.3f} {best['full'] * 1e3:>11.3f} "
              f"{(best['full'] - best['rope']) * 1e3:>19.3f} {dt / best['full']:>15.2f}x")
        for step in args.implicit_steps:
            cost = best[f"implicit {step * 1e3:g} ms"]
            what = "compliant pawl, window and implicit cable" if args.candidate else "implicit cable"
            print(f"{'':>5} full driver, {what} at {step * 1e3:g} ms: {cost * step * 1e3:.3f} ms per step, "
                  f"{1 / cost:.2f}x real time")


def split(units: int) -> dict[str, float]:
    """CPU s of each part of one deployment to lock-up, as `tsdtm deploy --no-recording` runs it."""
    from argparse import Namespace

    from tsdtm_drake.cli.deploy import _check_run_size
    from tsdtm_drake.deployment.metrics import kinematic_check
    from tsdtm_drake.deployment.sizing import for_design
    from tsdtm_drake.outputs.deployment import write_outputs

    c0 = time.process_time()
    mech = Mechanism(RingSpec(units=units))
    sized = for_design(mech, cfg)  # as the command: sized once, the run-size check's profile and step are the build's
    profile, step = _check_run_size(mech, sized, Namespace(cycle=False, gravity=False, time_step=None, speed=None))
    c_check = time.process_time()
    dep = build_deployment(mech, sized, time_step=step, profile=profile, sized=True)
    c1 = time.process_time()
    res = run_deployment(dep, progress=False, kinematics=False)
    c2 = time.process_time()
    kinematic_check(dep, res)
    c3 = time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        write_outputs(dep, res, tmp, recording=False)
    c4 = time.process_time()
    sim = res.summary["cpu_time_s"]
    return {"check": c_check - c0, "build": c1 - c_check, "simulate": sim, "metrics": c2 - c1 - sim, "kinematics": c3 - c2, "files": c4 - c3,
            "simulated": res.summary["simulated_time_s"]}


if args.split:
    print("\nsplit of one run to lock-up (process CPU s): run-size check / build / simulate / metrics / kinematic check / files")
    print(f"{'units':>5} {'check':>6} {'build':>7} {'simulate':>9} {'metrics':>8} {'kinematic':>9} {'files':>7} {'around sim':>10} "
          f"{'sim/CPU sim':>11} {'sim/CPU all':>11}")
    for units in args.split:
        r = split(units)
        around = r["check"] + r["build"] + r["metrics"] + r["kinematics"] + r["files"]
        print(f"{units:>5} {r['check']:>6.2f} {r['build']:>7.2f} {r['simulate']:>9.2f} {r['metrics']:>8.2f} {r['kinematics']:>9.2f} "
              f"{r['files']:>7.2f} {around:>10.2f} {r['simulated'] / r['simulate']:>10.2f}x {r['simulated'] / (r['simulate'] + around):>10.2f}x")


if args.geometry > 0:
    unit = Mechanism(RingSpec(units=12)).unit
    nodes, links = unit.active_nodes, list(unit.active_links)
    lo, hi = unit.stowed_theta, unit.deployed_theta
    thetas = np.linspace(lo + 0.05 * (hi - lo), hi - 1e-3, args.geometry)
    c0 = time.process_time()
    g = unit.rates_along(thetas, nodes, links)
    c1 = time.process_time()
    prev, worst = None, 0.0
    for j, th in enumerate(thetas):
        cfg = unit.solve(float(th), start=prev)
        r = unit.tangent(cfg)
        prev = (cfg, r)
        for got, want in ((g.nodes[j], [r.nodes[n] for n in nodes]), (g.nodes2[j], [r.nodes2[n] for n in nodes]),
                          (g.angles[j], [r.poses[k][2] for k in links]), (g.angles2[j], [r.poses2[k][2] for k in links])):
            want = np.asarray(want)
            worst = max(worst, float(np.max(np.abs(got - want)) / np.max(np.abs(want))))
    c2 = time.process_time()
    print(f"\nclosed-loop rates at {args.geometry} scissor angles ({(hi - lo) / args.geometry:.1e} rad apart, to 1e-3 rad short "
          f"of the dead centre): rates_along {c1 - c0:.2f} CPU s, solve + tangent {c2 - c1:.2f} CPU s; largest difference "
          f"{worst:.1e} of each quantity's scale")
