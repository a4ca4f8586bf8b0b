"""One deployment run: the deployment plant, the supervisor and the standard loggers in one Diagram, simulated by
the Simulator until the supervisor's sequence is done; loads and metrics afterwards from the logs (metrics.py).
The Diagram and the result types live in result.py (metrics reads them too, so neither module imports the other).

Sequence (docs/deployment.md): reel in along the motion profile until every chord hinge is straight, where its
latch (a SAP weld) engages; pay out a little slack and hold with the motor stopped; for a cycle, re-tension,
release the latches and pay out while the hinge springs fold the ring back to stowed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus

from tsdtm_drake import progress as progress_report
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import StepLogs, add_deployment, add_standard_loggers, on_steps
from tsdtm_drake.deployment.metrics import kinematic_check, metrics
from tsdtm_drake.deployment.profile import speed_profile
from tsdtm_drake.deployment.result import Deployment, DeploymentResult
from tsdtm_drake.deployment.sizing import for_design
from tsdtm_drake.deployment.step import choose_step
from tsdtm_drake.deployment.supervisor import DeploymentSupervisor, Phase, SupervisorState, SupervisorTargets, latch_monitor
from tsdtm_drake.deployment.window import WindowRule, fine_step, lockup_omega, merge_logs, project_closures
from tsdtm_drake.errors import SolveError
from tsdtm_drake.model.mechanism import Mechanism


def build_deployment(mech: Mechanism, config: DeploymentConfig | None = None, speed: float | None = None,
                     gravity: bool = False, time_step: float | None = None, meshcat=None, cable_damping: float | None = None,
                     hinge_damping: float | None = None, tree: str | None = None, visual_radius: float = 0.0,
                     window: bool | None = None, extra_forces=None, engage_angle=None, engages=None, profile=None,
                     sized: bool = False) -> Deployment:
    """Assemble plant, supervisor and loggers for a run from stowed; with a Meshcat, a visualizer records to it
    (tubes drawn at least `visual_radius` thick). `time_step` None: the step chosen for this design (deployment/step.py).
    With the lock-up window (`window`, None: deployment.json's window.enabled) a second Diagram is built with the fine
    step (window.py) unless the plant step already resolves the lock-up modes; the plant step is then the coarse step.
    `extra_forces` (diagram.add_deployment), `engage_angle` (per latch or one value; None: the config's) and `engages`
    (per latch, False: never engages) go to every Diagram. `profile`: the reel's speed profile (profile.speed_profile at
    the run's speed) if the caller has computed it, else computed once here for every Diagram. `sized`: `config` is
    already sizing.for_design's for this design (the caller sized it), not sized again."""
    cfg = DeploymentConfig.load() if config is None else config
    if speed is not None:
        cfg = cfg.with_speed(speed)
    if not sized:
        cfg = for_design(mech, cfg)  # the unit's own hinge springs, sized if it says so
    cfg = cfg.with_damping(cable_damping, hinge_damping)
    if time_step is None:  # the step this design needs (deployment/step.py)
        time_step = choose_step(mech, cfg, cfg.cable.force_model == "explicit" or gravity).time_step
    windowed = (cfg.window.enabled if window is None else window) and time_step > 0
    welds = windowed and cfg.latch.model == "compliant"
    if profile is None:
        profile = speed_profile(mech, cfg, cfg.sequence.speed)
    hooks = {"extra_forces": extra_forces, "engage_angle": engage_angle, "engages": engages, "profile": profile}
    dep = _build(mech, cfg, gravity, time_step, meshcat, tree, visual_radius, welds, **hooks)
    if windowed:
        h = fine_step(time_step, max(lockup_omega(dep.parts).values()), cfg.window.omega_h)
        if h < time_step:
            dep.fine = _build(mech, cfg, gravity, h, meshcat, tree, visual_radius, welds, like=dep.parts, **hooks)
            dep.hold = dep.parts.hold_welds  # outside the window a rung-down latch is held by its weld at its static fold
        elif welds:  # the step resolves the lock-up: no window, no welds
            dep = _build(mech, cfg, gravity, time_step, meshcat, tree, visual_radius, False, like=dep.parts, **hooks)
    return dep


def retension_target(lock_tension: float, cfg: DeploymentConfig, cables: int) -> float:
    """The tension every cable is re-tensioned to before the latches release: the spring-equilibrium tension at lock,
    or the winch's stall line pull shared over the cables (times `retension_winch_fraction`) when that is lower, since
    the cables cannot carry more (deployment.json)."""
    share = cfg.sequence.retension_winch_fraction * cfg.winch.torque_limit / cfg.winch.reel_radius / cables
    return min(lock_tension, share)


def _build(mech: Mechanism, cfg: DeploymentConfig, gravity: bool, time_step: float | None, meshcat, tree: str | None,
           visual_radius: float, hold_welds: bool = False, extra_forces=None, engage_angle=None, engages=None,
           profile=None, like=None) -> Deployment:
    builder = DiagramBuilder()
    parts = add_deployment(builder, mech, cfg, time_step=time_step, gravity=gravity, tree=tree, visual_radius=visual_radius,
                           hold_welds=hold_welds, extra_forces=extra_forces, profile=profile, like=like)
    plan = parts.plan
    targets = SupervisorTargets(plan.profile, plan.start_ramp, retension_target(plan.lock_tension, cfg, mech.n_units), plan.stowed_length,
                                plan.watch_length)
    period = parts.plant.time_step() or cfg.time_step
    angle = cfg.latch.engage_window if engage_angle is None else engage_angle
    sup = builder.AddNamedSystem("supervisor", DeploymentSupervisor(cfg.sequence, targets, parts.gauge, angle, mech.n_units, period,
                                                                    engages=engages,
                                                                    group=cfg.latch.model == "compliant" and cfg.latch.group_engagement))
    for port in ("body_poses", "cable_length", "tension", "paid_out_length"):
        builder.Connect(parts.port(port), sup.GetInputPort(port))
    builder.Connect(sup.GetOutputPort("winch_command"), parts.winch_command)
    loggers = add_standard_loggers(builder, parts)
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba

        vis = MeshcatVisualizerParams(publish_period=on_steps(cfg.analysis.recording_period, parts.plant.time_step()),
                                      default_color=Rgba(0.7, 0.7, 0.7, 1))
        visualizer = MeshcatVisualizer.AddToBuilder(builder, parts.port("query_object"), meshcat, vis)
    return Deployment(parts, builder.Build(), sup, loggers, meshcat, visualizer)


def _progress_monitor(inner, stage, supervisor: DeploymentSupervisor, sctx, every: float = 1.0):
    """Wrap a Simulator monitor: every `every` simulated seconds (not every step) the stage gets the time and phase."""
    last = [-every]

    def monitor(context):
        t = context.get_time()
        if t - last[0] >= every:
            last[0] = t
            stage.update(t, note=supervisor.state(sctx).phase.name.lower())
        return inner(context)

    return monitor


def _reporter(show: bool | None) -> progress_report.Reporter:
    """None: the installed reporter (tsdtm_drake.progress; silent unless a caller installed one), True: stderr, False: none."""
    if show is None:
        return progress_report.current()
    return progress_report.Reporter() if show else progress_report.Silent()


def _constraint_ids(ids) -> tuple:
    return ids if isinstance(ids, tuple) else (ids,)


def _handover(src: Deployment, src_root, dst: Deployment, dst_root, dst_params, project: bool) -> None:
    """Move time, state and parameters from one Diagram's context to the other's (built identically but for the plant
    step): the plant's parameters stay the destination's own (`dst_params`, saved stowed: its constraint ids, every latch
    open), and each engaged latch is engaged on the destination by its own constraints (`Deployment.latch_ids`)."""
    dst_root.SetTimeStateAndParametersFrom(src_root)
    ps, pd = src.parts.plant.GetMyContextFromRoot(src_root), dst.parts.plant.GetMyMutableContextFromRoot(dst_root)
    pd.get_mutable_parameters().SetFrom(dst_params)
    if project:  # into the window: back on the closures (window.project_closures), with the cables' tensions (rope.take_up)
        project_closures(dst.parts.rp, pd)
        tensions = src.parts.rope.kinematics(src.parts.rope.GetMyContextFromRoot(src_root)).tensions
        dst.parts.rope.take_up(dst.parts.rope.GetMyMutableContextFromRoot(dst_root), tensions)
    for a_ids, b_ids in zip(src.latch_ids, dst.latch_ids, strict=True):
        if any(src.parts.plant.GetConstraintActiveStatus(ps, a) for a in _constraint_ids(a_ids)):
            for b in _constraint_ids(b_ids):
                dst.parts.plant.SetConstraintActiveStatus(pd, b, True)


@dataclass
class Simulated:
    """A finished simulation of a deployment (`simulate`): the context it ended in (dep.diagram's), the supervisor's
    final state, the Diagrams it ran and their contexts, and its cost."""

    dep: Deployment
    root: object
    final: SupervisorState
    deps: list[Deployment]
    roots: list
    max_time: float
    wall: float
    cpu: float
    steps: int
    simulator_steps: int
    _merged: dict | None = field(default=None, repr=False)

    def logs(self) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
        """The loggers' merged (times, rows) over both Diagrams of a windowed run (merged once); None for a single
        Diagram (read the loggers in `root`)."""
        if len(self.deps) == 1:
            return None
        if self._merged is None:
            self._merged = {name: merge_logs([(d.loggers[name].FindLog(r).sample_times(), d.loggers[name].FindLog(r).data().T)
                                              for d, r in zip(self.deps, self.roots, strict=True)]) for name in self.dep.loggers}
        return self._merged

    def log(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """One logger's (times, data with a column per sample), merged over a windowed run's Diagrams."""
        merged = self.logs()
        if merged is None:
            log = self.dep.loggers[name].FindLog(self.root)
            return log.sample_times(), log.data()
        t, rows = merged[name]
        return t, rows.T


def simulate(dep: Deployment, cycle: bool = False, progress: bool | None = None, max_time: float | None = None,
             watch=None) -> Simulated:
    """Simulate the sequence from stowed to its end (lock-up and hold; for a cycle, stowed again) or to `max_time`,
    whichever is first, without judging the outcome. With a fine Diagram (`dep.fine`, the lock-up window) the run hands
    its context over between the two (window.WindowRule). `watch(d, simulator, root)`, called once per Diagram, returns
    a check `f(context) -> EventStatus | None` run every step after the latch monitor (a ReachedTermination ends the
    run)."""
    parts, plan, seq = dep.parts, dep.plan, dep.config.sequence
    halves = 2 if cycle else 1
    expected = plan.profile_stroke_time
    # the soft start (plan.start_ramp, stretched to the stowed pretension) comes on top: the single ring's 12-bay ring's is 387 s
    bound = halves * (seq.max_time_factor * expected + seq.max_time_margin) + plan.start_ramp
    max_time = bound if max_time is None else max_time
    deps = [dep] if dep.fine is None else [dep, dep.fine]
    sims = [Simulator(d.diagram) for d in deps]
    roots = [sim.get_mutable_context() for sim in sims]
    for d, r in zip(deps, roots, strict=True):
        d.parts.set_stowed(r)
    dep.supervisor.set_cycle(dep.supervisor.GetMyMutableContextFromRoot(roots[0]), cycle)
    # each plant's own parameters: its constraint ids are its own, so a handover restores them and maps the latches' status
    own = [d.parts.plant.GetMyContextFromRoot(r).get_parameters().Clone() for d, r in zip(deps, roots, strict=True)]
    rule = WindowRule(dep.config.window.open_fold, dep.config.window.settle, parts.plant.time_step())
    handover = [False]

    def monitor_for(k: int):
        d, sim = deps[k], sims[k]
        sctx = d.supervisor.GetMyContextFromRoot(roots[k])
        latches = latch_monitor(sim, d.supervisor, d.parts.plant, list(d.latch_ids), d.parts.rope)
        step_logs = StepLogs(d.loggers, roots[k], d.parts.plant.time_step())  # after the latches: the solve the step uses
        check = None if watch is None else watch(d, sim, roots[k])

        def monitor(context):
            status = latches(context)
            step_logs(context.get_time())
            if status.severity() == EventStatus.Severity.kReachedTermination:
                return status
            if check is not None:
                verdict = check(context)
                if verdict is not None and verdict.severity() == EventStatus.Severity.kReachedTermination:
                    return verdict
            if len(deps) == 1:
                return status
            taut = bool(np.max(d.parts.port("tension").Eval(d.parts.system.GetMyContextFromRoot(roots[k]))) > 0)
            if rule.switch(k, d.supervisor.decision(sctx), context.get_time(), taut):
                handover[0] = True
                return EventStatus.ReachedTermination(d.supervisor, "lock-up window")
            return status

        return monitor

    if dep.visualizer is not None:
        dep.visualizer.StartRecording(set_transforms_while_recording=False)
    with _reporter(progress).stage("deployment " + ("cycle" if cycle else "to lock-up"), total=halves * expected + seq.hold,
                                       unit="s simulated") as stage:
        current = 0
        for k, sim in enumerate(sims):
            sctx = deps[k].supervisor.GetMyContextFromRoot(roots[k])
            sim.set_monitor(_progress_monitor(monitor_for(k), stage, deps[k].supervisor, sctx))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        sims[0].Initialize()
        steps = simulator_steps = 0  # a simulator's counts restart at its Initialize
        while True:
            handover[0] = False
            sims[current].AdvanceTo(max_time)
            steps += sims[current].get_num_discrete_updates()
            simulator_steps += sims[current].get_num_steps_taken()
            if not handover[0]:
                break
            nxt = 1 - current
            _handover(deps[current], roots[current], deps[nxt], roots[nxt], own[nxt], project=nxt == 1)
            sims[nxt].set_monitor(_progress_monitor(monitor_for(nxt), stage, deps[nxt].supervisor,
                                                    deps[nxt].supervisor.GetMyContextFromRoot(roots[nxt])))
            sims[nxt].Initialize()
            current = nxt
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        root = roots[current]
        stage.update(root.get_time(), note=f"{root.get_time() / wall:.2f}x real time")
    if dep.visualizer is not None:
        dep.visualizer.StopRecording()
        dep.visualizer.PublishRecording()
    last = deps[current]
    final: SupervisorState = last.supervisor.decision(last.supervisor.GetMyContextFromRoot(root))
    if current:  # the run ended in the window: its end state back into dep.diagram's context, which the caller holds
        _handover(last, root, dep, roots[0], own[0], project=False)
        root = roots[0]
    dep.last_root = root
    return Simulated(dep, root, final, deps, roots, max_time, wall, cpu, steps, simulator_steps)


def run_deployment(dep: Deployment, cycle: bool = False, progress: bool | None = None, max_time: float | None = None,
                   kinematics: bool = True) -> DeploymentResult:
    """Simulate the sequence to its end (`simulate`), then compute the metrics from the logs (merged over the lock-up
    window's Diagrams) and (kinematics) the kinematic cross-check against the closed-loop geometry. A run that does not
    lock (or, for a cycle, stow again) within `max_time` raises SolveError."""
    sim = simulate(dep, cycle, progress, max_time)
    parts, root, final = dep.parts, sim.root, sim.final
    events = dict(final.events)
    if "lockup" not in events:
        folds = np.abs(parts.gauge(parts.port("body_poses").Eval(parts.system.GetMyContextFromRoot(root))))
        raise SolveError(f"the ring did not reach lock-up within {sim.max_time:.0f} s of simulated time "
                         f"(fold angles still {math.degrees(float(np.max(folds))):.2f} deg)")
    if cycle and final.phase != Phase.DONE:
        raise SolveError(f"the ring did not stow again within {sim.max_time:.0f} s of simulated time")
    res = metrics(dep, root, final, cycle, logs=sim.logs())
    # steps: plant steps (discrete updates); the simulator takes a few more where a log time falls a rounding
    # error away from a step time
    res.summary.update({"simulated_time_s": root.get_time(), "wall_time_s": sim.wall,
                        "steps": sim.steps, "simulator_steps": sim.simulator_steps, "realtime_factor": root.get_time() / sim.wall,
                        "cpu_time_s": sim.cpu, "time_step_s": parts.plant.time_step(), "cable_force": parts.rope.force_model,
                        "fine_step_s": dep.fine.parts.plant.time_step() if dep.fine is not None else None})
    if kinematics:
        kinematic_check(dep, res)
    return res
