"""The reduced screening plant: a reliability sample on the ring's 1-DoF path dynamics (data/reliability.json `plants.reduced`).

With shared collars the ring has mobility 1, so its rigid-body motion is one coordinate s along the closed-loop path
(optimize/trajectory/reduced.py: s the chord folds closed, m(s) = J^T M J, V'(s) and c(s) from the plant's mass matrix,
exact tangent and inverse dynamics, as Chebyshev series). This module adds what a sample carries, each as a generalized
force along s from the geometry's own rates (tables on the same Chebyshev nodes, `PathExtras`):

- the springs: V' scaled by the sample's spring torque (relaxation, thermal case) over the data's, plus each hinge's
  torque error delta_i k (free - fold_i(s)) dfold_i/ds (delta = factor - 1, -1 for a broken spring), summed with each
  hinge's own fold and rate along the path (the hinges of every unit move alike on the path: the sum is per unit hinge);
- the hinges' regularised Coulomb friction -tau_c,i tanh(dfold_i/ds s' / omega_r) dfold_i/ds and their viscous
  friction, c(s) scaled by the sample's damping over the data's;
- the cables: one elastic cable per unit on one drum (EA / U, U the free length, the rope's damping against the drum's
  reflected mass, slack when the stretch goes), all with the same stretch (the units' cable lengths are one function
  ell(s)), so one winch-end tension T; the capstan loss at each pulley of cable k, T e^{-mu_kj theta_j(s) tanh(slip /
  v_r)} on its anchor side, enters the generalized force -T sum_runs f_r dl_r/ds as in deployment/friction.py;
- the winch: the drum's inertia and the speed loop tau = K (w_cmd - w) / r clipped at the sample's torque limit
  (derating, motor-stall:X), implicit in the step as in deployment/rope.py; the supervisor's sequence
  (deployment/supervisor.py: the reel profile and its ramps, lock-up, stop dwell, slack, hold; with a cycle the
  re-tension, release and stow), with the same plan (deployment/diagram.plan_deployment on the sample's springs);
- the latches: latch i engages when its hinge's fold is within its window (reliability/plant.latch_windows) or the fold
  changed sign; a failed latch never does. An engaged latch (a rigid weld in the full plant) holds the whole ring
  (mobility 1): the step after the first engagement the ring is snapped straight (s to the dead centre, s' = 0) and
  every other latch then engages at the next check, as the weld snaps the chord straight in one plant step. A stuck
  latch (latch-sticks) stays engaged at the release, so the ring stays locked while the winch pays out.

The step is semi-implicit (structure, cable and drum solved together for the step's end velocities and tension, the
forces of friction and capstan at the step's start, as the full plant treats them), at the plant's step.

What it cannot represent: anything off the rigid path. The units move identically (no unit-to-unit differences of
motion from the scatter; the first latch and the lock-up time are the ring's, not one unit's), so every latch engages
within one step of the first (latch_spread_s is one step); the lock-up impulse's joint reactions and latch loads (NaN in
the row; the full plant's weld reports no latch load either); the loop closures' compliance (no closure-failure
outcome); the pin clearance (the tables are the nominal geometry's; a sample's pin offsets are ignored, and its
clearance covariates are not written). Its peak tension is the reduced model's: the winch-end tension of the elastic
cable on the rigid path (the snap to straight at lock-up shortens the cable path and drops it); the full plant's
lock-up adds what the hinges reaching their notches one after another through the closures' compliance pull
(docs/reliability.md, 'The reduced plant').
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as C

from tsdtm_drake.config import load_deployment, load_reliability
from tsdtm_drake.deployment.cable_path import path_positions, path_rates
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import plan_deployment
from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, path_unit, solve_fold, unit_hinges
from tsdtm_drake.deployment.profile import speed_profile
from tsdtm_drake.deployment.routing import exit_turn
from tsdtm_drake.deployment.supervisor import Phase, Ramp
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.reduced import ReducedModel, reduced_model
from tsdtm_drake.reliability.inputs import Sample
from tsdtm_drake.reliability.plant import cable_routing, friction_params, latch_windows, plant_options, sample_config


@dataclass(frozen=True)
class PathExtras:
    """Chebyshev coefficient rows on the reduced model's [0, s_end], evaluated together (`values`): per unit hinge h its
    fold and dfold/ds, per cable run r its dl_r/ds, per pulley j its wrap angle, the routing's exit turn for a cable
    leaving down and up the ring (deployment/routing.py); `hinge_type[i]`: the unit hinge of ring hinge i (unit_hinges
    order)."""

    coef: np.ndarray  # (rows, degree + 1)
    s_end: float
    n_hinge_types: int
    n_runs: int
    hinge_type: tuple[int, ...]

    def values(self, s: float) -> np.ndarray:
        t = 2.0 * s / self.s_end - 1.0  # the series continue a little past the ends (s < 0 at the start, if the ring yields)
        n = self.coef.shape[1]
        T = [1.0, t]
        for _ in range(n - 2):
            T.append(2.0 * t * T[-1] - T[-2])
        return self.coef @ np.array(T[:n])


def _path_extras(model: ReducedModel, mech: Mechanism) -> PathExtras:
    one = path_unit(mech)
    hs = path_hinges(one)
    t = model.table
    rows: list[list[float]] = []
    for si, th in zip(t.s, t.theta, strict=True):
        cfg, rates = solve_fold(mech, model.fold_stowed - si, th)
        folds, dfold = fold_and_rate(one, cfg, rates, hs)
        dth = -1.0 / float(dfold[int(np.argmax(folds))])
        pts, prs = path_positions(mech, cfg), path_rates(mech, cfg, rates)
        units, dls = [], []
        for a, b, ra, rb in zip(pts[:-1], pts[1:], prs[:-1], prs[1:], strict=True):
            u = (b - a) / np.linalg.norm(b - a)
            units.append(u)
            dls.append(float(u @ (rb - ra)) * dth)
        wraps = [math.acos(max(-1.0, min(1.0, float(units[j - 1] @ units[j])))) for j in range(1, len(units))]
        exits = [exit_turn(units[-1], np.array([sign, 0.0])) for sign in (-1.0, 1.0)]  # the exit guide's turn, down / up
        rows.append([*folds, *(dfold * dth), *dls, *wraps, *exits])
    y = np.array(rows)
    coef = np.array([C.chebfit(2 * t.s / model.s_end - 1.0, y[:, k], model.degree) for k in range(y.shape[1])])
    # the model's own series (same interval and mapping) as the last rows: m, m', V', c, ell, ell'
    own = [model.m, model.dm, model.dV, model.c, model.ell, model.dell]
    width = coef.shape[1]
    coef = np.vstack([coef, *(np.pad(f.coef, (0, width - f.coef.size))[None, :width] for f in own)])
    nodes = [h.node for h in hs]
    types = tuple(nodes.index(h.node) for h in unit_hinges(mech))
    return PathExtras(coef, model.s_end, len(hs), len(pts) - 1, types)


@lru_cache(maxsize=4)
def _design_tables(spec: RingSpec, end_fold_deg: float) -> tuple[ReducedModel, PathExtras, tuple[np.ndarray, np.ndarray]]:
    """The design's reduced model (tabulated to a fold of end_fold_deg), its path extras and its reel profile; once per
    design and process (a worker reuses them for every sample)."""
    mech = Mechanism(spec)
    params = copy.deepcopy(load_deployment())
    params["latch"]["engage_angle_deg"] = float(end_fold_deg)  # the tables reach the dead centre, past every window
    model = reduced_model(mech, params=params)
    cfg = DeploymentConfig.load().for_unit(mech.unit.topo)
    return model, _path_extras(model, mech), speed_profile(mech, cfg, cfg.sequence.speed)


@dataclass
class ReducedRun:
    """The outcome of a reduced sample: what runner.simulate_sample writes into a row, and the series for the figures."""

    outcome: str
    phase: str
    end_time: float
    events: dict
    latch_times: np.ndarray
    latched: np.ndarray
    peak_tension: float
    peak_motor_torque: float
    motor_torque_limit: float
    stall_torque: float | None
    series: dict
    lag_fold: np.ndarray  # per ring hinge: its fold behind the common path from its unit's cable lag, at the last moving step


def simulate_reduced(mech: Mechanism, sample: Sample, cycle: bool = False, data: dict | None = None, plant: str = "reduced",
                     series: bool = False, time_step: float | None = None, regularisation: float = 1.0) -> ReducedRun:
    """Run one sample on the reduced plant from stowed to the end of its sequence (or its outcome)."""
    d = load_reliability() if data is None else data
    opts = plant_options(plant, d)
    model, extras, profile = _design_tables(mech.spec, float(opts["path_end_fold_deg"]))
    base = DeploymentConfig.load()
    cfg = sample_config(mech, sample, base, d, "full").for_unit(mech.unit.topo)
    nominal = base.for_unit(mech.unit.topo)
    hs = unit_hinges(mech)
    n_h, N = len(hs), mech.n_units
    pulleys = extras.n_runs - 1
    routing = cable_routing(mech, d)
    fp = friction_params(sample, cfg, n_h, N, pulleys, d, regularisation, routing)
    windows = np.asarray(latch_windows(sample, cfg.latch, n_h), dtype=float)
    engages = np.ones(n_h, dtype=bool)
    failed = sample.fault("latch-fails")
    if failed is not None:
        engages[failed[1]] = False
    sticks = sample.fault("latch-sticks")
    plan = plan_deployment(mech, cfg, profile)
    seq, win, cab = cfg.sequence, cfg.winch, cfg.cable
    h = float(opts.get("time_step_s", base.time_step)) if time_step is None else float(time_step)
    det = d["outcomes"]
    log_period = h * max(1, round(cfg.analysis.log_period / h))  # diagram.on_steps

    # per unit hinge: the sums of the ring's per-hinge inputs (every unit's hinge h has the fold of unit 0's)
    types = np.array(extras.hinge_type)
    H = extras.n_hinge_types
    delta_sum = np.array([fp.spring_delta[types == k].sum() for k in range(H)])
    coulomb_sum = np.array([fp.coulomb[types == k].sum() for k in range(H)])
    k_spring, free_angle = fp.spring_stiffness, fp.free_angle
    spring_scale = cfg.springs.stiffness / nominal.springs.stiffness
    damping_scale = cfg.springs.damping / nominal.springs.damping if nominal.springs.damping else 0.0
    mu = fp.pulley_mu  # (cables, pulleys)
    n_runs = extras.n_runs
    # the routing per cable (deployment/friction.py's law): sum mu theta over its post guides, its exit guide's mu, its
    # way (the row of its exit turn)
    route_fixed = np.array([r.fixed_wrap(fp.guide_mu) for r in routing])
    route_exit_mu = np.array([fp.guide_mu[r.guides[0]] for r in routing])
    route_up = np.array([r.way == "up" for r in routing])
    exit_row = 2 * H + n_runs + pulleys
    unit_of = np.array([hh.unit for hh in hs])  # each ring hinge's unit
    units_needed = np.unique(unit_of[engages])  # the units whose latches engage (all but a failed latch's alone)
    window_top = float(windows[engages].max()) if engages.any() else -math.inf
    spring_weight = delta_sum * k_spring
    omega_r, v_r = fp.omega_reg, fp.slip_reg

    EA, zeta, routing = cab.axial_stiffness, cab.damping_ratio, cab.routing_length
    r, m_d = win.reel_radius, win.inertia / win.reel_radius**2
    K, tau_max, v_cmd_max = win.speed_gain, win.torque_limit, win.reel_radius * win.speed_limit
    gain = K / r**2
    free0 = (plan.stowed_length + routing) / (1 + plan.stowed_tension / EA)
    s_lock = model.fold_stowed  # the dead centre: every fold straight
    ell_lock = float(model.ell(model.s_end)) + float(model.dell(model.s_end)) * (s_lock - model.s_end)
    max_time = (2 if cycle else 1) * (seq.max_time_factor * plan.profile_stroke_time + seq.max_time_margin)

    s, v, p, w = 0.0, 0.0, 0.0, 0.0
    t = 0.0
    phase = Phase.DEPLOY
    ramp = Ramp(0.0, 0.0, seq.speed, plan.start_ramp)
    latched = np.zeros(n_h, dtype=bool)
    latch_times = np.full(n_h, math.nan)
    events: dict[str, float] = {}
    mark = math.nan
    locked = False  # the ring held by an engaged latch
    tension, tau = plan.stowed_tension, 0.0
    peak_T, peak_tau = tension, 0.0
    history: list[tuple[float, float]] = []
    last_check = -math.inf
    outcome, stall_tau = None, None
    series_t, series_s, series_l, series_T = [], [], [], []
    snap = False
    lag_fold = np.zeros(n_h)  # each hinge's fold behind the common path, from its unit's cable lag (last step's)
    tension_max = tension  # the largest cable's winch-end tension

    def command(length: float) -> float:
        goal = ramp.v_to
        if phase in (Phase.DEPLOY, Phase.STOW):
            goal = math.copysign(min(abs(goal), float(np.interp(length, *plan.profile))), goal)
        return ramp.at(t, goal)

    def ell_of(x: float, ex: np.ndarray) -> float:
        return ell_lock if locked else float(ex[-2])

    while t < max_time - 1e-9:
        # ---- the supervisor's decision at this step (deployment/supervisor.py), from the state at t ----
        ex = extras.values(min(s, model.s_end))
        length = ell_of(s, ex)
        folds = ex[:H] if not locked else np.zeros(H)
        if phase == Phase.DEPLOY and (locked or s >= model.s_end or latched.any()
                                      or float(folds.min()) < window_top + float(np.abs(lag_fold).max())):
            # a unit's first latch engages at its own fold (the common path's plus its cable's lag); its weld snaps that
            # unit's chords straight, so its other latches engage at the next check; once every unit holds, the ring
            # is snapped straight (the units are held) and every remaining latch engages at the next check
            held = np.zeros(N, dtype=bool)
            held[unit_of[latched]] = True
            shifted = folds[types] + (0.0 if locked else lag_fold)
            new = engages & ~latched & ((shifted < windows) | held[unit_of] | locked | (s >= model.s_end))
            if new.any():
                latched |= new
                latch_times[new] = t
                held[unit_of[latched]] = True
                if not locked and held[units_needed].all():
                    snap = True  # the welds snap the ring straight over this step
                if latched[engages].all() and engages.all():
                    events["lockup"] = t
                    phase = Phase.STOP
                    ramp = Ramp(t, command(length), 0.0, seq.stop_ramp)
                    mark = free0 - p
        elif phase == Phase.STOP and t - events["lockup"] >= seq.stop_dwell:
            phase, ramp = Phase.SLACK, Ramp(t, command(length), -seq.speed, seq.ramp)
            events["slack"] = t
        elif phase == Phase.SLACK and (free0 - p) - mark >= seq.slack:
            phase, ramp, mark = Phase.HOLD, Ramp(t, command(length), 0.0, seq.ramp), t
            events["hold"] = t
        elif phase == Phase.HOLD and t >= mark + seq.hold:
            events["hold_end"] = t
            if not cycle:
                phase = Phase.DONE
                break
            phase, ramp = Phase.RETENSION, Ramp(t, command(length), seq.retension_speed_fraction * seq.speed, seq.ramp)
            events["retension"] = t
        elif phase == Phase.RETENSION and tension >= plan.lock_tension:
            phase, ramp = Phase.STOW, Ramp(t, 0.0, -seq.speed, seq.ramp)
            events["release"] = t
            latched[:] = False
            if sticks is not None:
                latched[sticks[1]] = True  # the stuck pawl stays in: it holds the ring
            if not latched.any():
                locked = False
                s, v = model.s_end, 0.0  # back on the tables, 0.001 deg short of straight
        elif phase == Phase.STOW and length >= plan.stowed_length - seq.stowed_tolerance:
            events["stowed"] = t
            phase = Phase.DONE
            break
        elif phase == Phase.STOW and locked and tension == 0.0:
            # a stuck latch holds the ring: its cable length cannot change, the paid-out cable is slack, and nothing
            # happens until the time bound (no tension, no motor load): the run times out there
            t = max_time
            break

        # ---- the study's checks (runner._watch) ----
        if t - last_check >= float(det["check_period_s"]) - 1e-12:
            last_check = t
            if phase == Phase.DEPLOY:
                history.append((t, length))
                while history and history[0][0] < t - float(det["stall_window_s"]) - 1e-9:
                    history.pop(0)
                if (history[-1][0] - history[0][0] >= float(det["stall_window_s"]) - 1e-9
                        and history[0][1] - length < float(det["stall_progress_m"]) and abs(tau) >= float(det["torque_limit_fraction"]) * tau_max):
                    outcome, stall_tau = "stalled", abs(tau)
                    break
            else:
                history.clear()
            if series:
                series_t.append(t)
                series_s.append(s)
                series_l.append(length)
                series_T.append(tension_max)

        # ---- one step: structure, cable and drum at the step's end (semi-implicit) ----
        cmd = max(-v_cmd_max, min(v_cmd_max, command(length)))
        free = free0 - p
        k_c = EA / free
        c_c = 2.0 * zeta * math.sqrt(k_c * m_d)
        g = k_c * h + c_c
        if locked or snap:
            s1_target = s_lock
            dl_step = ell_lock - length if snap else 0.0
            a_v, b_v, d_rate = 0.0, 0.0, 0.0
            e0 = length + routing - free
            base_rate = dl_step / h
        else:
            m, dm, dV, c_v, _, dl = ex[-6:].tolist()
            dV *= spring_scale
            c_v *= damping_scale
            fold, dfold = ex[:H], ex[H:2 * H]
            runs = ex[2 * H:2 * H + n_runs].tolist()
            wraps = ex[2 * H + n_runs:2 * H + n_runs + pulleys].tolist()
            q_spring = float(spring_weight @ ((free_angle - fold) * dfold))
            q_coulomb = -float(coulomb_sum @ (np.tanh(dfold * (v / omega_r)) * dfold))
            # capstan: each cable's runs' tension factors from the winch end towards the anchor (friction.py's order),
            # all cables at once: the last run's f_k is its routing's, and run j-1's that times the product of
            # e^{-mu_k theta tanh(slip / v_r)} over the pulleys after it
            # The routing's factor f_k: cable k leaves the structure with f_k times its winch-end tension T_k. Near the
            # dead centre the units decouple (the full plant: each cable then carries its own unit's need, T_k = tau /
            # f_k with tau the same structure-side tension on every unit), and the cables' mean winch-end tension is the
            # common stretch's T: tau = share T, share = N / sum(1 / f_k), each cable's T_k = share T / f_k.
            slip_all = -sum(runs) * v  # the cable's slip through its routing: the whole path's shortening
            exits = np.where(route_up, ex[exit_row + 1], ex[exit_row])
            route_f = np.exp(-(route_fixed + route_exit_mu * exits) * math.tanh(slip_all / v_r))
            share = N / float(np.sum(1.0 / route_f))
            f = np.ones(N)
            lsum = N * runs[-1]
            for j in range(n_runs - 1, 0, -1):
                slip = -sum(runs[:j]) * v
                f = f * np.exp(mu[:, j - 1] * (-wraps[j - 1] * math.tanh(slip / v_r)))
                lsum += runs[j - 1] * float(f.sum())
            lsum *= share
            F0 = -0.5 * dm * v * v - dV + q_spring + q_coulomb
            a_v = (m * v + h * F0) / (m + h * c_v)
            b_v = h * lsum / (m + h * c_v)  # v1 = a_v - b_v T
            d_rate = dl
            e0 = length + routing - free
            base_rate = 0.0
        # drum, unsaturated: w1 = a_w - b_w T
        a_w, b_w = (m_d * w + h * gain * cmd) / (m_d + h * gain), h * N / (m_d + h * gain)
        # T = k e0 + g (d v1 + w1 + base_rate)
        T1 = (k_c * e0 + g * (d_rate * a_v + a_w + base_rate)) / (1.0 + g * (d_rate * b_v + b_w))
        T1 = max(T1, 0.0)
        w1 = a_w - b_w * T1
        tau = K * (cmd - w1) / r
        if abs(tau) > tau_max:
            tau = math.copysign(tau_max, tau)
            a_w, b_w = w + h * tau / r / m_d, h * N / m_d
            T1 = max((k_c * e0 + g * (d_rate * a_v + a_w + base_rate)) / (1.0 + g * (d_rate * b_v + b_w)), 0.0)
            w1 = a_w - b_w * T1
        v1 = a_v - b_v * T1
        if locked or snap:
            tension_max = T1  # no slip: no capstan
        else:
            unit_T = (share * T1) / route_f
            tension_max = float(unit_T.max())
            # each unit's cable longer than the common one by (T_k - T) / k (its stretch), so its folds lag by that
            # over d ell / ds (ell falls as s grows: a longer cable, a less closed unit)
            lag_fold = dfold[types] * ((unit_T[unit_of] - T1) / k_c) / dl if dl != 0.0 else np.zeros(n_h)
        if locked or snap:
            s, v = s1_target, 0.0
            if snap:
                locked, snap = True, False
        else:
            s, v = s + h * v1, v1
        p += h * w1
        w = w1
        tension = T1
        t += h
        peak_T = max(peak_T, tension_max)
        if abs(t - log_period * round(t / log_period)) <= 1e-9 * max(1.0, t):  # the full plant logs the torque at its log period
            peak_tau = max(peak_tau, abs(tau))
    if outcome is None:
        outcome = "locked" if phase == Phase.DONE else "timed-out"
    hist = {}
    if series:
        hist = {"time": np.array(series_t), "fold_rad": model.fold_stowed - np.array(series_s), "cable_length_m": np.array(series_l),
                "tension_time": np.array(series_t), "tension_N": np.array(series_T)}
    return ReducedRun(outcome, phase.name.lower(), t, events, latch_times, latched, peak_T, peak_tau, tau_max, stall_tau, hist, lag_fold)


def reduced_row(mech: Mechanism, sample: Sample, cycle: bool, data: dict, plant: str, series: bool) -> tuple[dict, dict | None]:
    """The row fields (runner.RESULT_COLUMNS) of a sample on the reduced plant, and its series (with `series`)."""
    run = simulate_reduced(mech, sample, cycle, data, plant, series)
    hs = unit_hinges(mech)
    times = run.latch_times
    row = {"outcome": run.outcome, "phase": run.phase, "end_time_s": run.end_time, "time_s": run.events.get("lockup", math.nan),
           "cycle_time_s": run.events.get("stowed", math.nan), "peak_tension_N": run.peak_tension,
           "peak_motor_torque_Nm": run.peak_motor_torque, "peak_latch_load_N": math.nan, "peak_joint_force_N": math.nan}
    if np.isfinite(times).any():
        row["latch_spread_s"] = float(np.nanmax(times) - np.nanmin(times))
    windows = np.asarray(latch_windows(sample, sample_config(mech, sample, None, data, "full").latch, len(hs)), dtype=float)
    if run.outcome == "locked":
        # of the latches that engaged last, the one its fold would have reached last: the narrowest window net of
        # its unit's lag, the lowest index on a tie
        last = max(times[np.isfinite(times)])
        cands = [i for i in range(len(hs)) if times[i] == last]
        k = min(cands, key=lambda i: (windows[i] - run.lag_fold[i], i))
    else:
        open_ = [i for i in range(len(hs)) if not run.latched[i]] or list(range(len(hs)))
        k = open_[0]  # every open hinge has the same fold on the path: the lowest index
        sticks = sample.fault("latch-sticks")
        if sticks is not None:
            k = sticks[1]
    row.update(unit=hs[k].unit, hinge=hs[k].node)
    if run.stall_torque is not None:
        row["message"] = f"motor at {run.stall_torque:.4g} N m of {run.motor_torque_limit:.4g}"
    return row, (run.series if series else None)
