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
outcome); of the pin clearance only its rigid geometry: a sample with pin offsets runs on its perturbed geometry's
tables (sample_tables: its closure to first order in the offsets above data clearance_fold_min_deg, continued smoothly
to straight folds at the dead centre below), not the internal loads the full plant's rigid closures take through the
perturbed dead centre (docs/reliability.md, 'Pin clearance on the reduced plant'); its clearance covariates are not
written. Its peak tension is the reduced model's: the winch-end tension of the elastic
cable on the rigid path (the snap to straight at lock-up shortens the cable path and drops it); the full plant's
lock-up adds what the hinges reaching their notches one after another through the closures' compliance pull
(docs/reliability.md, 'The reduced plant').
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as C

from tsdtm_drake.config import load_deployment, load_reliability
from tsdtm_drake.deployment.cable_path import path_positions, path_rates
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import plan_deployment
from tsdtm_drake.deployment.loop import unit_cable_length, unit_cable_rate
from tsdtm_drake.deployment.path import fold_and_rate, path_hinges, path_unit, solve_fold, unit_hinges
from tsdtm_drake.deployment.profile import speed_profile
from tsdtm_drake.deployment.routing import exit_turn
from tsdtm_drake.deployment.supervisor import Phase, Ramp
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.reduced import PathTable, ReducedModel, reduced_model
from tsdtm_drake.reliability.geometry import sample_mechanism
from tsdtm_drake.reliability.inputs import Sample
from tsdtm_drake.reliability.plant import cable_routing, friction_params, latch_windows, plant_options, sample_config
from tsdtm_drake.reliability.stall import StallRule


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


def _extras_row(mech: Mechanism, one: Mechanism, hs: list, cfg, rates) -> tuple[list[float], float]:
    """One node's PathExtras row (folds, dfold/ds, dl_r/ds, wraps, exit turns) at a closed configuration, and its
    d theta / ds."""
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
    return [*folds, *(dfold * dth), *dls, *wraps, *exits], dth


def _fit_extras(model: ReducedModel, mech: Mechanism, y: np.ndarray) -> PathExtras:
    """The PathExtras of rows y (one per node of model.table.s), with the model's own series as its last rows."""
    one = path_unit(mech)
    hs = path_hinges(one)
    coef = np.array([C.chebfit(2 * model.table.s / model.s_end - 1.0, y[:, k], model.degree) for k in range(y.shape[1])])
    # the model's own series (same interval and mapping) as the last rows: m, m', V', c, ell, ell'
    own = [model.m, model.dm, model.dV, model.c, model.ell, model.dell]
    width = coef.shape[1]
    coef = np.vstack([coef, *(np.pad(f.coef, (0, width - f.coef.size))[None, :width] for f in own)])
    nodes = [h.node for h in hs]
    types = tuple(nodes.index(h.node) for h in unit_hinges(mech))
    return PathExtras(coef, model.s_end, len(hs), len(mech.unit.topo["cable"]["path"]) - 1, types)


def _path_extras(model: ReducedModel, mech: Mechanism) -> PathExtras:
    one = path_unit(mech)
    hs = path_hinges(one)
    t = model.table
    rows = [_extras_row(mech, one, hs, *solve_fold(mech, model.fold_stowed - si, th))[0] for si, th in zip(t.s, t.theta, strict=True)]
    return _fit_extras(model, mech, np.array(rows))


def _clearance_tables(model: ReducedModel, extras: PathExtras, mech: Mechanism, spring: tuple[float, float],
                      fold_min: float) -> tuple[ReducedModel, PathExtras]:
    """The reduced model and path extras of a sample's perturbed geometry `mech` (its pin errors built in), from its
    closure to first order in the errors (UnitLinkage.first_order: the implicit-function theorem's step, O(e^2) off the
    dead centre), on the nominal `model` / `extras`:

    - its own coordinate s = f0 - its largest fold (f0 its first-order stowed fold), on twice the nominal's
      Chebyshev-Lobatto nodes (and degree) on its [0, f0 - end fold]; at each node with a largest fold >= fold_min, its folds, their rates, the
      cable's runs, wraps, exit turns, length and its rate from that closure with the exact rates (its tangent);
    - below fold_min, towards the dead centre, where the closure is not smooth in the errors (docs/reliability.md, 'Pin
      clearance': a chord's slack goes into a fold of order sqrt(slack / L)) and the fit's degree could not follow its
      1 / fold growth: the nominal rows plus a change continued C1 (value and slope) from the last node above fold_min
      by a quadratic in s: to zero change of the folds at the dead centre (all straight at lock, as the full plant's
      welds hold them), and for the cable length with its slope falling linearly to zero there (not to the rigid
      deployed least-squares pose's length, whose chords fold through their dead centre: -5.7 mm on sample 0 of seed
      3, which the full plant's straightened chords do not see), the quadratic's slope in the folds' and the length's
      rates; the runs', wraps' and exit turns' change fades linearly;
    - m and c the nominal's at the same s (the errors change them in the ratio offset / link length, ~1e-5), V' the
      nominal's plus the change of the hinge springs' k (fold - free) dfold/ds (spring = (k, free)) over the ring."""
    one = path_unit(mech)
    hs = path_hinges(one)
    H = extras.n_hinge_types
    theta_stowed = mech.unit.first_order_stowed_theta()
    cfg0 = mech.unit.first_order(theta_stowed)
    f0 = float(np.max(fold_and_rate(one, cfg0, mech.unit.tangent(cfg0), hs)[0]))
    end_fold = model.fold_stowed - model.s_end
    s_end = f0 - end_fold
    n = 2 * model.table.s.size - 1  # twice the nominal's resolution: the change's rise towards the dead centre
    x = 0.5 * s_end * (1 - np.cos(np.pi * np.arange(n) / (n - 1)))  # Chebyshev-Lobatto nodes, as tabulate's
    theta_n = np.interp(x, model.table.s, model.table.theta)
    rows, theta, ell, dell = [], [], [], []
    last = None  # the last node above fold_min: its s, its row and length less the nominal's, and their slopes
    for si, th in zip(x, theta_n, strict=True):
        if f0 - si >= fold_min:
            cfg, rates = solve_fold(mech, f0 - si, th, first_order=True, stowed_theta=theta_stowed)
            row, dth = _extras_row(mech, one, hs, cfg, rates)
            rows.append(row)
            theta.append(cfg.theta)
            ell.append(unit_cable_length(mech, cfg))
            dell.append(unit_cable_rate(mech, cfg, rates) * dth)
            last = (si, np.array(row) - extras.values(si)[:-6], ell[-1] - float(model.ell(si)), dell[-1] - float(model.dell(si)))
            continue
        # towards the dead centre: C1 from the last first-order node to the dead centre (u 0 to 1 over L), where the
        # folds' change is zero (straight at lock) and the cable length's slope of change has fallen to zero
        s_c, d_row, d_ell, d_dell = last
        L = f0 - s_c
        u = (si - s_c) / L
        nominal = extras.values(si)[:-6]
        row = nominal + (1.0 - u) * d_row  # runs, wraps and exit turns: the change fades linearly
        dfold = d_row[H:2 * H]
        c2 = -d_row[:H] - dfold * L  # the quadratic's u^2 coefficient, to zero change at u = 1
        row[:H] = nominal[:H] + d_row[:H] + dfold * L * u + c2 * u * u
        row[H:2 * H] = nominal[H:2 * H] + dfold + 2.0 * c2 * u / L
        rows.append(row.tolist())
        theta.append(float(th))
        ell.append(float(model.ell(si)) + d_ell + d_dell * L * (u - 0.5 * u * u))
        dell.append(float(model.dell(si)) + d_dell * (1.0 - u))
    y = np.array(rows)
    k, free = spring
    ex_n = np.array([extras.values(si) for si in x])
    springs = lambda f, df: mech.n_units * k * np.sum((f - free) * df, axis=1)  # noqa: E731 - the ring's spring V'
    dV = model.dV(x) + springs(y[:, :H], y[:, H:2 * H]) - springs(ex_n[:, :H], ex_n[:, H:2 * H])
    t0 = model.table
    table = PathTable(x, np.array(theta), model.m(x), dV, model.c(x), np.array(ell), np.array(dell), model.post(x), t0.J, t0.q)
    pm = ReducedModel(mech, table, model.cables, s_end, f0, model.hardware, n - 1)
    return pm, _fit_extras(pm, mech, y)


def sample_tables(mech: Mechanism, sample: Sample, model: ReducedModel, extras: PathExtras, base: DeploymentConfig, data: dict,
                  fold_min_deg: float) -> tuple[Mechanism, ReducedModel, PathExtras]:
    """The sample's mechanism (its pin errors built in, reliability/geometry.sample_mechanism), reduced model and path
    extras: the design's (`model`, `extras`) without pin offsets, else its first-order perturbed tables
    (_clearance_tables, exact to first order above the fold fold_min_deg)."""
    perturbed = sample_mechanism(mech, sample, data)
    if perturbed is mech:
        return mech, model, extras
    springs = base.for_unit(mech.unit.topo).springs
    pm, pe = _clearance_tables(model, extras, perturbed, (springs.stiffness, springs.free_angle), math.radians(fold_min_deg))
    return perturbed, pm, pe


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
                     series: bool = False, time_step: float | None = None, regularisation: float = 1.0,
                     tables: tuple[Mechanism, ReducedModel, PathExtras] | None = None) -> ReducedRun:
    """Run one sample on the reduced plant from stowed to the end of its sequence (or its outcome), on the tables of its
    geometry (sample_tables; `tables`: the mechanism, reduced model and path extras to run on instead, as
    analyses/clearance_tables.py runs a sample on tables rebuilt from its solved perturbed closure), with the design's
    reel profile whatever its pin offsets: the winch runs the program of the design, which does not know a sample's
    offsets (as reliability.plant.build_sample)."""
    d = load_reliability() if data is None else data
    opts = plant_options(plant, d)
    model, extras, profile = _design_tables(mech.spec, float(opts["path_end_fold_deg"]))
    base = DeploymentConfig.load()
    if tables is None:  # the sample's pin clearance: its perturbed geometry's tables (the design's without offsets)
        tables = sample_tables(mech, sample, model, extras, base, d, float(opts["clearance_fold_min_deg"]))
    nominal_ell0 = float(model.ell(0.0))
    perturbed, model, extras = tables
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
    if perturbed is not mech:  # the stowed cable path of the sample's geometry (the rest of the plan: the design's springs')
        plan = replace(plan, stowed_length=plan.stowed_length + float(model.ell(0.0)) - nominal_ell0)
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
    stall = StallRule(det, tau_max, v_r)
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
                if stall.update(t, length, tau):
                    outcome, stall_tau = "stalled", abs(tau)
                    break
            else:
                stall.clear()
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
