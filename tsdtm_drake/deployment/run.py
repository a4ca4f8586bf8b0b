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

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from tsdtm_drake import progress as progress_report
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import add_deployment, add_standard_loggers, on_steps
from tsdtm_drake.deployment.metrics import kinematic_check, metrics
from tsdtm_drake.deployment.result import Deployment, DeploymentResult
from tsdtm_drake.deployment.step import choose_step
from tsdtm_drake.deployment.supervisor import DeploymentSupervisor, Phase, SupervisorState, SupervisorTargets, latch_monitor
from tsdtm_drake.errors import SolveError
from tsdtm_drake.model.mechanism import Mechanism


def build_deployment(mech: Mechanism, config: DeploymentConfig | None = None, speed: float | None = None,
                     gravity: bool = False, time_step: float | None = None, meshcat=None, cable_damping: float | None = None,
                     hinge_damping: float | None = None, tree: str | None = None, visual_radius: float = 0.0) -> Deployment:
    """Assemble plant, supervisor and loggers for a run from stowed; with a Meshcat, a visualizer records to it
    (tubes drawn at least `visual_radius` thick). `time_step` None: the step chosen for this design (deployment/step.py)."""
    cfg = DeploymentConfig.load() if config is None else config
    if speed is not None:
        cfg = cfg.with_speed(speed)
    cfg = cfg.with_damping(cable_damping, hinge_damping)
    if time_step is None:  # the step this design needs (deployment/step.py)
        time_step = choose_step(mech, cfg, cfg.cable.force_model == "explicit" or gravity).time_step
    builder = DiagramBuilder()
    parts = add_deployment(builder, mech, cfg, time_step=time_step, gravity=gravity, tree=tree, visual_radius=visual_radius)
    plan = parts.plan
    targets = SupervisorTargets(plan.profile, plan.start_ramp, plan.lock_tension, plan.stowed_length, plan.watch_length)
    period = parts.plant.time_step() or cfg.time_step
    sup = builder.AddNamedSystem("supervisor", DeploymentSupervisor(cfg.sequence, targets, parts.gauge, cfg.latch.engage_angle,
                                                                    mech.n_units, period))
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


def run_deployment(dep: Deployment, cycle: bool = False, progress: bool | None = None, max_time: float | None = None,
                   kinematics: bool = True) -> DeploymentResult:
    """Simulate the sequence to its end (lock-up and hold; for a cycle, stowed again), then compute the metrics
    from the logs and (kinematics) the kinematic cross-check against the closed-loop geometry."""
    parts, plan, seq = dep.parts, dep.plan, dep.config.sequence
    halves = 2 if cycle else 1
    expected = plan.profile_stroke_time
    max_time = halves * (seq.max_time_factor * expected + seq.max_time_margin) if max_time is None else max_time
    simulator = Simulator(dep.diagram)
    root = simulator.get_mutable_context()
    parts.set_stowed(root)
    sctx = dep.supervisor.GetMyMutableContextFromRoot(root)
    dep.supervisor.set_cycle(sctx, cycle)
    monitor = latch_monitor(simulator, dep.supervisor, parts.plant, list(parts.latches), parts.rope)
    if dep.visualizer is not None:
        dep.visualizer.StartRecording(set_transforms_while_recording=False)
    with _reporter(progress).stage("deployment " + ("cycle" if cycle else "to lock-up"), total=halves * expected + seq.hold,
                                       unit="s simulated") as stage:
        simulator.set_monitor(_progress_monitor(monitor, stage, dep.supervisor, sctx))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        simulator.Initialize()
        simulator.AdvanceTo(max_time)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        stage.update(root.get_time(), note=f"{root.get_time() / wall:.2f}x real time")
    if dep.visualizer is not None:
        dep.visualizer.StopRecording()
        dep.visualizer.PublishRecording()
    dep.last_root = root
    final: SupervisorState = dep.supervisor.decision(sctx)
    events = dict(final.events)
    if "lockup" not in events:
        folds = np.abs(parts.gauge(parts.port("body_poses").Eval(parts.system.GetMyContextFromRoot(root))))
        raise SolveError(f"the ring did not reach lock-up within {max_time:.0f} s of simulated time "
                         f"(fold angles still {math.degrees(float(np.max(folds))):.2f} deg)")
    if cycle and final.phase != Phase.DONE:
        raise SolveError(f"the ring did not stow again within {max_time:.0f} s of simulated time")
    res = metrics(dep, root, final, cycle)
    # steps: plant steps (discrete updates); the simulator takes a few more where a log time falls a rounding
    # error away from a step time
    res.summary.update({"simulated_time_s": root.get_time(), "wall_time_s": wall, "steps": simulator.get_num_discrete_updates(),
                        "simulator_steps": simulator.get_num_steps_taken(), "realtime_factor": root.get_time() / wall,
                        "cpu_time_s": cpu, "time_step_s": parts.plant.time_step(), "cable_force": parts.rope.force_model})
    if kinematics:
        kinematic_check(dep, res)
    return res
