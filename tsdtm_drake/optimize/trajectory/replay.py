"""A winch reel-speed command played through the full SAP deployment Diagram and through the reduced model.

The full Diagram is the deployment's own: add_deployment (plant, SceneGraph, rope, springs, latches), the
DeploymentSupervisor (its latch decisions applied by latch_monitor, a Simulator monitor) and the standard
loggers. The command is a TrajectorySource of the profile; a LimitSwitch passes it to the exported
`winch_command` port while the supervisor is deploying and the supervisor's own command after (at lock-up the
motor stops at once, the limit switch of the driver's sequence). The run ends `after_lock` seconds after lock-up
(the monitor), so the lock-up shock is measured as run_deployment measures it (deployment/metrics.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import DeploymentParts, StepLogs, add_deployment, add_standard_loggers, on_steps
from tsdtm_drake.deployment.run import Deployment
from tsdtm_drake.deployment.supervisor import DeploymentSupervisor, Phase, SupervisorTargets, latch_monitor
from tsdtm_drake.errors import SolveError
from tsdtm_drake.optimize.trajectory.reduced import ReducedModel, ReducedWinchDeployment, initial_free_length


@dataclass
class Run:
    """Time series of one deployment: path coordinate s (fold closed, rad) and its rate at the log period; per-cable
    tension (min and max over the cables) at the load log period (every plant step); reel speed and motor torque;
    lock-up time (nan: the horizon ended first), shock and closure residual."""

    time: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    load_time: np.ndarray
    tension: np.ndarray  # min over cables
    tension_max: np.ndarray
    reel_speed: np.ndarray  # on `time`
    motor_torque: np.ndarray
    lockup_time: float
    lockup_shock_N: float = math.nan
    max_closure_residual_m: float = math.nan
    wall_s: float = math.nan
    simulated_s: float = math.nan
    command: np.ndarray | None = None  # the winch command on load_time (reel-in surface speed, m/s)

    def deploying(self) -> np.ndarray:
        """Mask of the load samples up to lock-up (all of them when the run did not lock)."""
        return self.load_time <= self.lockup_time if math.isfinite(self.lockup_time) else np.ones(self.load_time.size, bool)


class LimitSwitch(LeafSystem):
    """The winch command: input `profile` while the supervisor's `phase` is DEPLOY, its `sequence` command after."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("profile", 1)
        self.DeclareVectorInputPort("sequence", 1)
        self.DeclareVectorInputPort("phase", 1)
        self.DeclareVectorOutputPort("winch_command", 1, self._calc)

    def _calc(self, context, output):
        deploying = round(self.GetInputPort("phase").Eval(context)[0]) == Phase.DEPLOY
        output.SetFromVector(self.GetInputPort("profile" if deploying else "sequence").Eval(context))


def build_replay(mech, command: PiecewisePolynomial | None, config: DeploymentConfig | None = None, meshcat=None,
                 visual_radius: float = 0.0) -> Deployment:
    """The deployment Diagram with `command` (reel-in surface speed, m/s, over time) on its winch_command port
    (None: the supervisor's own, the driver's profile), the command logged at every step beside the standard loggers
    (tubes drawn at least `visual_radius` thick in a recording)."""
    cfg = DeploymentConfig.load() if config is None else config
    builder = DiagramBuilder()
    parts: DeploymentParts = add_deployment(builder, mech, cfg, visual_radius=visual_radius)
    plan = parts.plan
    # watch_length as the deployment driver passes it: the folds are read only near lock-up (the same decisions)
    targets = SupervisorTargets(plan.profile, plan.start_ramp, plan.lock_tension, plan.stowed_length, plan.watch_length)
    sup = builder.AddNamedSystem("supervisor", DeploymentSupervisor(cfg.sequence, targets, parts.gauge, cfg.latch.engage_angle,
                                                                    mech.n_units, parts.plant.time_step()))
    for port in ("body_poses", "cable_length", "tension", "paid_out_length"):
        builder.Connect(parts.port(port), sup.GetInputPort(port))
    winch_command = sup.GetOutputPort("winch_command")
    if command is not None:
        source = builder.AddNamedSystem("optimised_command", TrajectorySource(command))
        switch = builder.AddNamedSystem("limit_switch", LimitSwitch())
        builder.Connect(source.get_output_port(), switch.GetInputPort("profile"))
        builder.Connect(winch_command, switch.GetInputPort("sequence"))
        builder.Connect(sup.GetOutputPort("phase"), switch.GetInputPort("phase"))
        winch_command = switch.get_output_port()
    builder.Connect(winch_command, parts.winch_command)
    loggers = add_standard_loggers(builder, parts)
    every_step = on_steps(cfg.analysis.load_log_period, parts.plant.time_step())
    command_log = builder.AddNamedSystem("log_command", VectorLogSink(1, every_step))
    builder.Connect(winch_command, command_log.get_input_port())
    # the plant's state at every step as well: a log period that is not the step (the standard 50 ms) samples some
    # steps a float rounding after the plant's update and records the next step's state (s one step ahead)
    step_log = builder.AddNamedSystem("log_state_every_step", VectorLogSink(parts.port("state").size(), every_step))
    builder.Connect(parts.port("state"), step_log.get_input_port())
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba

        vis = MeshcatVisualizerParams(publish_period=on_steps(cfg.analysis.recording_period, parts.plant.time_step()),
                                      default_color=Rgba(0.7, 0.7, 0.7, 1))
        visualizer = MeshcatVisualizer.AddToBuilder(builder, parts.port("query_object"), meshcat, vis)
    diagram: Diagram = builder.Build()
    dep = Deployment(parts, diagram, sup, loggers, meshcat, visualizer)
    dep.command_log, dep.step_log = command_log, step_log  # beside, not in, the standard loggers (the metrics read those)
    return dep


def _series(dep: Deployment, root) -> dict[str, np.ndarray]:
    """s(t) (largest fold of the ring, as the latches see it), tensions, reel speed and torque from the loggers."""
    parts = dep.parts
    plant = parts.plant
    ctx = plant.CreateDefaultContext()
    log = {k: dep.loggers[k].FindLog(root) for k in ("tension", "winch", "motor_torque")}
    log["command"] = dep.command_log.FindLog(root)
    a, h = parts.config.analysis, plant.time_step()
    every = max(1, round(on_steps(a.log_period, h) / on_steps(a.load_log_period, h)))  # s at the standard log period
    steps = dep.step_log.FindLog(root)
    t = steps.sample_times()[::every]
    folds = []
    for x in steps.data()[:, ::every].T:
        plant.SetPositionsAndVelocities(ctx, x)
        folds.append(float(np.max(np.abs(parts.gauge(plant.get_body_poses_output_port().Eval(ctx))))))
    tension = log["tension"].data()
    return {"time": t, "fold": np.array(folds), "load_time": log["tension"].sample_times(), "tension_min": tension.min(axis=0),
            "tension_max": tension.max(axis=0), "reel_speed": np.interp(t, log["winch"].sample_times(), log["winch"].data()[1]),
            "motor_torque": np.interp(t, log["motor_torque"].sample_times(), log["motor_torque"].data()[0]),
            "command": log["command"].data()[0]}


def simulate_full(mech, command: PiecewisePolynomial | None, fold_stowed: float, after_lock: float = 1.0, horizon: float | None = None,
                  meshcat=None, config: DeploymentConfig | None = None, visual_radius: float = 0.0) -> Run:
    """Drive the full Diagram with command(t) (None: the driver's profile, the supervisor's) from stowed: to `horizon` if
    given (lock-up not needed), else until `after_lock` s after lock-up (SolveError if the ring has not locked by the
    command's end + the sequence's margin; the driver's profile: by the deployment driver's limit).
    `fold_stowed` maps the largest fold to the path coordinate s = fold_stowed - fold."""
    from tsdtm_drake.deployment.metrics import metrics

    dep = build_replay(mech, command, config, meshcat, visual_radius)
    parts, seq = dep.parts, dep.config.sequence
    simulator = Simulator(dep.diagram)
    root = simulator.get_mutable_context()
    parts.set_stowed(root)
    sctx = dep.supervisor.GetMyContextFromRoot(root)
    latches = latch_monitor(simulator, dep.supervisor, parts.plant, list(parts.latches), parts.rope)
    step_logs = StepLogs(dep.loggers, root, parts.plant.time_step())

    def monitor(context) -> EventStatus:
        lock = dep.supervisor.state(sctx).event("lockup")
        if context.get_time() >= lock + after_lock:
            step_logs(context.get_time())
            return EventStatus.ReachedTermination(dep.supervisor, "lock-up shock window done")
        status = latches(context)
        step_logs(context.get_time())  # after the latches: the solve the step uses
        return status

    simulator.set_monitor(monitor)
    if horizon is not None:
        max_time = float(horizon)
    elif command is None:
        max_time = seq.max_time_factor * dep.plan.profile_stroke_time + seq.max_time_margin
    else:
        max_time = command.end_time() + seq.max_time_margin
    if dep.visualizer is not None:
        dep.visualizer.StartRecording(set_transforms_while_recording=False)
    wall0 = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(max_time)
    wall = time.perf_counter() - wall0
    if dep.visualizer is not None:
        dep.visualizer.StopRecording()
        dep.visualizer.PublishRecording()
    final = dep.supervisor.decision(sctx)
    lock = final.event("lockup")
    if horizon is None and not math.isfinite(lock):
        raise SolveError(f"the replayed ring did not reach lock-up within {max_time:.0f} s")
    S = _series(dep, root)
    shock = residual = math.nan
    if math.isfinite(lock):
        m = metrics(dep, root, final, cycle=False).summary
        shock, residual = m.get("lockup_shock_N", math.nan), m["max_closure_residual_m"]
    else:
        residual = max(parts.rp.closure_residual(parts.plant_context(root)), 0.0)
    s = fold_stowed - S["fold"]
    return Run(S["time"], s, np.gradient(s, S["time"]), S["load_time"], S["tension_min"], S["tension_max"], S["reel_speed"],
               S["motor_torque"], lock, shock, residual, wall, root.get_time(), S["command"])


def simulate_reduced(model: ReducedModel, command: PiecewisePolynomial, horizon: float | None = None, accuracy: float = 1e-6,
                     log_period: float = 0.01) -> Run:
    """The reduced model on the same winch and cables (ReducedWinchDeployment), from stowed: to `horizon` if given,
    else until the latches engage (s_end; SolveError if not by the command's end + the sequence's margin)."""
    builder = DiagramBuilder()
    src = builder.AddSystem(TrajectorySource(command))
    sys_ = builder.AddNamedSystem("reduced", ReducedWinchDeployment(model, initial_free_length(model)))
    builder.Connect(src.get_output_port(), sys_.get_input_port(0))
    logs = {}
    for name in ("state", "tension"):
        logs[name] = builder.AddSystem(VectorLogSink(sys_.GetOutputPort(name).size(), log_period))
        builder.Connect(sys_.GetOutputPort(name), logs[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ResetIntegratorFromFlags(simulator, "runge_kutta3", 0.01)  # explicit: nothing stiff is left (ReducedWinchDeployment)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    root = simulator.get_mutable_context()
    sctx = sys_.GetMyContextFromRoot(root)
    if horizon is None:  # stop at lock-up: a monitor, not a polling loop
        simulator.set_monitor(lambda ctx: EventStatus.ReachedTermination(sys_, "latches engage")
                              if sctx.get_continuous_state_vector()[0] >= model.s_end else EventStatus.Succeeded())
    max_time = command.end_time() + float(model.hardware["simulation"]["max_time_margin_s"]) if horizon is None else float(horizon)
    wall0 = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(max_time)
    st = logs["state"].FindLog(root)
    X, t = st.data(), st.sample_times()
    tens = logs["tension"].FindLog(root).data()[0]
    x_end = sctx.get_continuous_state_vector().CopyToVector()
    if horizon is None and x_end[0] >= model.s_end:  # the monitor stopped it between two log samples: add the end
        X = np.column_stack([X, np.r_[x_end, X[3, -1]]])
        t = np.r_[t, root.get_time()]
        tens = np.r_[tens, tens[-1]]
    lock = math.nan
    k = np.flatnonzero(X[0] >= model.s_end)
    if k.size:
        lock = float(np.interp(model.s_end, X[0, k[0] - 1 : k[0] + 1], t[k[0] - 1 : k[0] + 1])) if k[0] > 0 else float(t[0])
    elif horizon is None:
        raise SolveError(f"the reduced model did not reach lock-up within {max_time:.0f} s")
    keep = t <= lock if math.isfinite(lock) else np.ones(t.size, bool)
    return Run(t[keep], X[0, keep], X[1, keep], t[keep], tens[keep], tens[keep], X[3, keep], np.full(keep.sum(), math.nan), lock,
               wall_s=time.perf_counter() - wall0, simulated_s=root.get_time())
