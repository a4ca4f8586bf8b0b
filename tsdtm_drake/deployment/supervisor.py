"""The deploy-hold-stow sequence as a Drake system: a supervisor whose abstract state is the phase and whose output
is the winch command, plus the Simulator monitor that applies its latch decisions to the plant.

Phases (docs/deployment.md): DEPLOY (reel in along the motion profile; each latch engages when its hinge is
straight) -> STOP (lock-up: motor stopped at once, a limit switch) -> SLACK (pay out a little slack) -> HOLD
(motor stopped, the latches alone hold the ring) -> DONE, or for a cycle -> RETENSION (reel the slack back in to the
spring-equilibrium tension at lock) -> STOW (latches released, pay out) -> DONE.

Every speed change is an S-curve segment (3x^2 - 2x^3 over its duration) evaluated in the output at the
context's time: the command is continuous in time, not a staircase. The transition rule is evaluated once per
step in a cache entry from (time, state, inputs); a periodic unrestricted update stores it, and the latch
output reads it. The latches are SAP constraints (welds, or compliant distance-constraint pairs), whose activation
is a parameter of the plant's context that no system output can drive; the monitor (`latch_monitor`) copies the latch output into the plant after
every step, before the next one (the old driver did the same between AdvanceTo calls), and ends the
simulation when the sequence is done. A witness function would need a continuous guard; the plant is
discrete and the guards (fold < engage or the fold's sign changed, all latched, tension >= target) are checked at
its steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from tsdtm_drake.deployment.config import SequenceConfig
from tsdtm_drake.multibody.hinges import FoldGauge


class Phase(IntEnum):
    DEPLOY = 0
    STOP = 1
    SLACK = 2
    HOLD = 3
    RETENSION = 4
    STOW = 5
    DONE = 6


@dataclass(frozen=True)
class Ramp:
    """An S-curve speed segment: from v_from at t0 to v_to after duration (0: at once)."""

    t0: float
    v_from: float
    v_to: float
    duration: float

    def at(self, t: float, goal: float | None = None) -> float:
        goal = self.v_to if goal is None else goal
        x = min(1.0, (t - self.t0) / self.duration) if self.duration > 0 else 1.0
        return self.v_from + x * x * (3.0 - 2.0 * x) * (goal - self.v_from)


@dataclass(frozen=True)
class SupervisorState:
    phase: Phase
    ramp: Ramp
    latched: tuple[bool, ...]
    latch_times: tuple[float, ...]  # when each latch engaged (nan: not yet); kept after the release
    mark: float  # paid-out length when the slack started (SLACK) or the hold's start time (HOLD)
    events: tuple[tuple[str, float], ...] = ()  # (name, time) of the phase changes, in order
    folds: tuple[float, ...] = ()  # signed fold angles (rad) at the last latch check (empty: none yet)

    def __deepcopy__(self, memo) -> SupervisorState:
        return self  # immutable: Drake copies abstract state every update, a deep copy would cost more than the step

    def event(self, name: str) -> float:
        return dict(self.events).get(name, math.nan)


@dataclass(frozen=True)
class SupervisorTargets:
    """Numbers the sequence needs from the geometry (computed once by the builder)."""

    profile: tuple[np.ndarray, np.ndarray]  # (cable length, reel-speed cap), ascending length
    start_ramp: float  # s
    lock_tension: float  # N, spring-equilibrium tension at lock (retension target)
    stowed_length: float  # m
    watch_length: float = math.inf  # m: the folds are checked once the shortest cable is shorter (inf: always)


class DeploymentSupervisor(LeafSystem):
    """Inputs body_poses, cable_length, tension, paid_out_length; outputs winch_command (reel-in surface speed,
    m/s), latch (1 where the latch is engaged) and phase."""

    def __init__(self, seq: SequenceConfig, targets: SupervisorTargets, gauge: FoldGauge, engage_angle,
                 n_cables: int, period: float, engages=None, group: bool = False):
        """`engage_angle`: rad, one for every latch or one per latch; `engages`: per latch, False where its pawl never engages
        (a failed latch; default all engage). `group` (the compliant pawl, engaged at its stop): in a step where some
        latch engages, every open latch within one step of travel of its stop engages with it (`group_engagement`)."""
        super().__init__()
        self.seq, self.targets, self.gauge = seq, targets, gauge
        n_latch = len(gauge.sign)
        self.engage_angle = float(engage_angle) if np.ndim(engage_angle) == 0 else np.asarray(engage_angle, dtype=float)
        self._windows = tuple(np.broadcast_to(np.asarray(engage_angle, dtype=float), (n_latch,)).tolist())
        self._engages = (True,) * n_latch if engages is None else tuple(bool(e) for e in engages)
        self.group = bool(group)
        if len(self._engages) != n_latch:
            raise ValueError(f"engages: {len(self._engages)} flags for {n_latch} latches")
        self._cycle = self.DeclareNumericParameter(BasicVector([0.0]))  # 1: stow again after the hold
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._length = self.DeclareVectorInputPort("cable_length", n_cables)
        self._tension = self.DeclareVectorInputPort("tension", n_cables)
        self._paid = self.DeclareVectorInputPort("paid_out_length", 1)
        self._state = self.DeclareAbstractState(AbstractValue.Make(self.initial_state()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        self._decision = self.DeclareCacheEntry(
            "decision", ValueProducer(allocate=lambda: AbstractValue.Make(self.initial_state()), calc=self._calc_decision),
            prerequisites_of_calc={self.time_ticket(), self.all_state_ticket(), self.all_input_ports_ticket()})
        self.DeclareVectorOutputPort("winch_command", 1, self._calc_command,
                                     prerequisites_of_calc={self.time_ticket(), self.all_state_ticket(),
                                                            self.input_port_ticket(self._length.get_index())})
        self.DeclareVectorOutputPort("latch", n_latch, self._calc_latch, prerequisites_of_calc={self._decision.ticket()})
        self.DeclareVectorOutputPort("phase", 1, self._calc_phase, prerequisites_of_calc={self.all_state_ticket()})

    def initial_state(self) -> SupervisorState:
        n = len(self.gauge.sign)
        return SupervisorState(Phase.DEPLOY, Ramp(0.0, 0.0, self.seq.speed, self.targets.start_ramp), (False,) * n, (math.nan,) * n, math.nan)

    def set_cycle(self, context, cycle: bool) -> None:
        context.get_mutable_numeric_parameter(self._cycle).SetAtIndex(0, 1.0 if cycle else 0.0)

    def state(self, context) -> SupervisorState:
        return context.get_abstract_state(self._state).get_value()

    # ---- the command: a function of time, state and the stroke position ----------------------
    def command(self, st: SupervisorState, t: float, length: float) -> float:
        goal = st.ramp.v_to
        if st.phase in (Phase.DEPLOY, Phase.STOW):  # the post-speed cap at this stroke position, itself ramped
            goal = math.copysign(min(abs(goal), float(np.interp(length, *self.targets.profile))), goal)
        return st.ramp.at(t, goal)

    def _calc_command(self, context, output):
        output.SetAtIndex(0, self.command(self.state(context), context.get_time(), float(self._length.Eval(context).mean())))

    # ---- the transition rule -------------------------------------------------------------------
    def _calc_decision(self, context, value):
        value.set_value(self.next_state(context))

    def next_state(self, context) -> SupervisorState:
        st, t, seq = self.state(context), context.get_time(), self.seq
        lengths = self._length.Eval(context)
        length = float(lengths.mean())

        def ramp_to(v: float, duration: float | None = None) -> Ramp:
            return Ramp(t, self.command(st, t, length), v, seq.ramp if duration is None else duration)

        def enter(phase: Phase, ramp: Ramp, **kw) -> SupervisorState:
            return replace(st, phase=phase, ramp=ramp, events=st.events + ((phase.name.lower(), t),), **kw)

        if st.phase == Phase.DEPLOY:
            if float(lengths.min()) > self.targets.watch_length:  # no chord near straight yet: the poses are not read
                return st
            folds = self.gauge(self._poses.Eval(context))
            # a hinge latches within engage_angle of straight, or when its fold changed sign since the last step: a small
            # unit's chord closes fast enough near lock-up to pass through the window inside one step (one unit of the
            # 20-unit ring at 40 deg: through straight, then folded back to 179.5 deg against the winch's 2 kN stall)
            prev = st.folds or (math.nan,) * len(folds)
            latched = tuple(bool(a or (e and (abs(f) < w or f * p < 0.0)))
                            for a, f, p, w, e in zip(st.latched, folds, prev, self._windows, self._engages, strict=True))
            if self.group:
                latched = group_engagement(st.latched, latched, folds, prev, self._engages)
            if latched == st.latched:
                return replace(st, folds=tuple(folds.tolist()))
            times = tuple(t if on and not was else old for on, was, old in zip(latched, st.latched, st.latch_times, strict=True))
            st = replace(st, latched=latched, latch_times=times, folds=tuple(folds.tolist()))
            if all(latched):  # the motor stops at the limit switch: at once, or along the drive's stop ramp
                return replace(enter(Phase.STOP, ramp_to(0.0, seq.stop_ramp), mark=float(self._paid.Eval(context)[0])),
                               events=st.events + (("lockup", t),))
            return st
        if st.phase == Phase.STOP and t - st.event("lockup") >= seq.stop_dwell:
            return enter(Phase.SLACK, ramp_to(-seq.speed))
        if st.phase == Phase.SLACK and float(self._paid.Eval(context)[0]) - st.mark >= seq.slack:
            return enter(Phase.HOLD, ramp_to(0.0), mark=t)
        if st.phase == Phase.HOLD and t >= st.mark + seq.hold:
            done = replace(st, events=st.events + (("hold_end", t),))
            if context.get_numeric_parameter(self._cycle).GetAtIndex(0) < 0.5:
                return replace(done, phase=Phase.DONE)
            return replace(enter(Phase.RETENSION, ramp_to(seq.retension_speed_fraction * seq.speed)), events=done.events)
        if st.phase == Phase.RETENSION and float(np.min(self._tension.Eval(context))) >= self.targets.lock_tension:
            # stop at once, release, then pay out from rest
            return replace(st, phase=Phase.STOW, ramp=Ramp(t, 0.0, -seq.speed, seq.ramp), latched=(False,) * len(st.latched),
                           events=st.events + (("release", t),))
        if st.phase == Phase.STOW and length >= self.targets.stowed_length - seq.stowed_tolerance:
            return replace(st, phase=Phase.DONE, ramp=ramp_to(0.0), events=st.events + (("stowed", t),))
        return st

    def decision(self, context) -> SupervisorState:
        return self._decision.Eval(context)

    def _update(self, context, state):
        state.get_mutable_abstract_state(self._state).set_value(self.decision(context))

    def _calc_latch(self, context, output):
        output.SetFromVector(np.array(self.decision(context).latched, dtype=float))

    def _calc_phase(self, context, output):
        output.SetAtIndex(0, float(self.state(context).phase))


def group_engagement(was: tuple[bool, ...], now: tuple[bool, ...], folds, prev, engages) -> tuple[bool, ...]:
    """The latches engaged after a step: `now` (each at its own stop) plus, if some latch engages in this step, every
    open latch that the next step would carry past its stop at the last step's travel, |f| <= |f - f_prev|. A step cannot
    order crossings less than a step apart: engaged one step apart they would leave the first pawls alone against the
    still-closing chords for a whole step, however short the gap (the 12-unit ring's two chord hinges, ~50 us apart,
    split by the fine grid's phase: docs/deployment.md, 'The 12-unit ring, engaged at the stop'). With the group each
    latch engages within one step of travel of its stop, before or past it, whatever the grid's phase."""
    if now == was:
        return now
    return tuple(bool(n or (e and math.isfinite(p) and abs(f) <= abs(f - p)))
                 for n, f, p, e in zip(now, folds, prev, engages, strict=True))


def latch_monitor(simulator: Simulator, supervisor: DeploymentSupervisor, plant, latches: list, rope=None):
    """A Simulator monitor that applies the supervisor's latch decision to the plant's weld constraints after every
    step, and ends the run when the sequence is done. The plant is only touched when the decision changes (the
    monitor is the only writer of the latch status, so it compares against what it last applied). With ``rope``
    (an implicit RopeActuator) it also tells the rope whether any latch holds the structure."""
    root = simulator.get_mutable_context()
    sctx = supervisor.GetMyContextFromRoot(root)
    pctx = plant.GetMyMutableContextFromRoot(root)
    rctx = rope.GetMyMutableContextFromRoot(root) if rope is not None else None
    applied = [None]  # the latch tuple last applied; None: read from the plant at the first call

    def monitor(_context) -> EventStatus:
        st = supervisor.decision(sctx)
        if st.phase == Phase.DONE:
            return EventStatus.ReachedTermination(supervisor, "deployment sequence done")
        if st.latched != applied[0]:
            for ids, on in zip(latches, st.latched, strict=True):
                for cid in ids if isinstance(ids, tuple) else (ids,):  # a weld's id, or a compliant latch's pair
                    if plant.GetConstraintActiveStatus(pctx, cid) != on:
                        plant.SetConstraintActiveStatus(pctx, cid, on)
            if rctx is not None:
                rope.set_locked(rctx, any(st.latched))
            applied[0] = st.latched
        return EventStatus.Succeeded()

    return monitor
