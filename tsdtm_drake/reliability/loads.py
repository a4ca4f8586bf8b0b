"""The reduced plant's load model: each locked sample's peak latch load, peak joint reaction and peak cable tension from its
spring torques, on gains the plant gives once per design (docs/reliability.md, 'Loads on the reduced plant').

The rigid path (reliability/reduced.py) has no internal loads: every hinge of the ring reaches straight at the same s.
The multibody plant's lock-up loads come from what it has and the path has not, the closures' compliance under the
springs' torques, each with a gain measured on the design's unit (the unit cut from the ring, as
optimize/design/loads.lock_up_loads does) by the plant itself. That plant is the compliant-latch lock-up plant (the
windowed plant at the design's plant step: the compliant pawl engaging at its stop, the implicit cable, the lock-up window)
with the loop closures of data/reliability.json plants.reduced.load_model.calibration_plant (calibration_config): the pins
at their pin-lug stiffness, the window's fine step from the latch and the cables. Its lock-up loads converge in the step,
where the full plant's weld snaps a chord straight in one 10 ms step; and under a spring imbalance, which the chords carry
as a toggle force at the loop's dead centre, its joint reaction converges too, where on SAP's near-rigid ball closures it
grows as the fine step shrinks (docs/reliability.md, 'Loads on the reduced plant'). tau_i is hinge i's spring torque
at lock in the sample (data/deployment.json's, with the sample's relaxation, case and spring_torque_factor; 0 for a broken
spring); d1 = sd tau_nom, the probes' imbalance:

- **latch load**: a latched chord's pawl holds that hinge's spring torque once the cable's slack is paid out, tau_i / r_p
  (r_p the pawl radius); the pay-out adds a small overshoot o, measured on the nominal run and scaled with the held
  torque. Peak latch load = max_i tau_i (1 / r_p + o / tau_nom).
- **joint reaction**: the nominal unit's peak J0 scaled with the springs' mean torque, and what a torque imbalance
  between the chord hinges of one unit forces through the closures: the chords carry it as a toggle force that grows as
  they near straight, the stronger-sprung one lagging (docs/reliability.md, 'What carries the probe's peak'). The two
  act in different directions, so they add in quadrature; the imbalance's part E = sqrt(J^2 - J0^2) is near linear in
  the imbalance on the probes (one hinge's spring k sd strong, d_tau = k d1, k = load_model.probes_sd: within 20 % of
  linear from k = 1/8 to 2), and the gain G_J (N per N m) is E / d1 from the probe at one sd. Peak joint reaction =
  hypot(J0 tau_mean / tau_nom, G_J max_u d_tau_u), d_tau_u the largest difference of two spring torques within unit u.
  (E interpolated between the probes validates worse: the samples' joint reactions near zero imbalance lie below the
  one-hinge probes', docs/reliability.md.)
- **peak tension**: the rigid path's tension plus the rise the plant adds at lock-up while the winch reels against a ring
  held by its first latch until the last engages. The runs give that rise dT (plant minus path) at d_tau = 0 and at each
  probe; it is interpolated piecewise linearly in d_tau between them (beyond the last probe, along its last segment): it
  is close to linear up to a quarter sd and levels off above one (docs/reliability.md). Peak tension = T_path + dT at
  max_u d_tau_u.

A calibration is one plant run of one unit per probe and the nominal one (calibration_runs), once per design and process (lru_cache); a sample then
costs arithmetic. The model applies to locked samples; a failed sample's latch and joint loads stay NaN and its tension
is the path's (a stall's tension is the winch's limit, which the path has). Its errors against the calibration plant
are measured, not bounded, by analyses/reliability_plant_check.py (data/reliability.json plants.reduced.load_model).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from tsdtm_drake.config import load_reliability
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.path import unit_hinges
from tsdtm_drake.deployment.step import choose_step
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import Sample, draw_sample
from tsdtm_drake.reliability.plant import friction_params, sample_config


@dataclass(frozen=True)
class LoadGains:
    """The load model's gains of one design, each from a plant run of its unit (module docstring)."""

    torque_at_lock_N_m: float  # tau_nom: data/deployment.json's spring torque at lock
    pawl_radius_m: float
    probe_imbalance_N_m: float  # d1: one sd of spring_torque_factor times tau_nom (the probe at k sd has d_tau = k d1)
    latch_overshoot_N: float  # o: the nominal run's peak latch load - tau_nom / r_p
    joint_base_N: float  # J0: the nominal run's peak joint reaction
    joint_gain_per_m: float  # G_J: E / d1 at the probe one sd strong, E = sqrt(J^2 - J0^2)
    tension_base_N: float  # dT0: the nominal run's peak tension - the path's
    probe_imbalances_N_m: tuple[float, ...]  # d_tau of the probes, ascending
    joint_excess_N: tuple[float, ...]  # E = sqrt(J^2 - J0^2) at each probe (for the record)
    tension_rise_N: tuple[float, ...]  # dT at each probe
    compliant_step_s: float
    runs: dict  # the calibration runs' peak loads, for the record
    cpu_time_s: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _unit_of(spec: RingSpec) -> Mechanism:
    """The unit the gains are measured on: the design itself for one unit, the unit cut from the ring otherwise."""
    return Mechanism(spec) if spec.units == 1 else Mechanism(replace(spec, units=1, ring_units=spec.units))


def calibration_config(base: DeploymentConfig, data: dict | None = None) -> DeploymentConfig:
    """`base` with the calibration plant's loop closures (data/reliability.json plants.reduced.load_model.calibration_plant:
    closure.model and window.resolve_closures); the plant's latch, cable and window follow from the windowed plant."""
    d = load_reliability() if data is None else data
    c = d["plants"]["reduced"]["load_model"]["calibration_plant"]
    return replace(base.with_closure(str(c["closure_model"])), window=replace(base.window, resolve_closures=bool(c["resolve_closures"])))


def calibration_plant(mech: Mechanism, base: DeploymentConfig | None = None, data: dict | None = None) -> tuple[DeploymentConfig, float]:
    """(config, step): the calibration plant of `mech` as reliability.runner.simulate_sample's `base` (calibration_config
    of `base`, None: data/deployment.json's) and its coarse step, the design's plant step on the windowed plant
    (choose_step, at the nominal sample)."""
    d = load_reliability() if data is None else data
    cfg = calibration_config(DeploymentConfig.load() if base is None else base, d)
    nominal = draw_sample(0, 0, len(unit_hinges(mech)), mech.n_units, scatter=False)
    return cfg, choose_step(mech, sample_config(mech, nominal, cfg, d, "windowed")).time_step


def probe_name(k: float) -> str:
    """The calibration run with hinge 0's spring k sd strong."""
    return f"probe {k:g}"


def calibration_names(data: dict | None = None) -> tuple[str, ...]:
    """The calibration runs: the nominal unit, then one per probe of data/reliability.json load_model.probes_sd."""
    d = load_reliability() if data is None else data
    return ("nominal",) + tuple(probe_name(float(k)) for k in _probes_sd(d))


def _probes_sd(d: dict) -> list[float]:
    """The probes' k, ascending: distinct, positive, the 1 sd probe among them (the joint reaction's gain)."""
    k = sorted(float(x) for x in d["plants"]["reduced"]["load_model"]["probes_sd"])
    if len(set(k)) != len(k) or k[0] <= 0.0 or 1.0 not in k:
        raise InputError("reliability.json:plants.reduced.load_model.probes_sd", f"needs distinct k > 0 with 1 among them, got {k}")
    return k


def probe_sample(n_hinges: int, k: float, data: dict | None = None) -> Sample:
    """The nominal one-unit sample with hinge 0's spring k sd of spring_torque_factor strong (k = 0: the nominal sample)."""
    d = load_reliability() if data is None else data
    nominal = draw_sample(0, 0, n_hinges, 1, scatter=False)
    if k == 0.0:
        return nominal
    sd = float(d["inputs"]["spring_torque_factor"]["sd"])
    return dataclasses.replace(nominal, inputs={**nominal.inputs, "spring_torque_factor[0]": 1.0 + k * sd})


def _interp(x: float, xs: np.ndarray, ys: np.ndarray) -> float:
    """Piecewise linear through (xs, ys) (ascending xs), extended along the last segment beyond xs[-1]."""
    if x <= xs[-1]:
        return float(np.interp(x, xs, ys))
    return float(ys[-1] + (ys[-1] - ys[-2]) * (x - xs[-1]) / (xs[-1] - xs[-2]))


def calibration_runs(spec: RingSpec, time_step: float | None = None, base: DeploymentConfig | None = None,
                     names: tuple[str, ...] | None = None) -> tuple[dict, float]:
    """(rows, step): the load model's calibration runs `names` of the design's unit (of calibration_names, None: all), each on the compliant-latch
    lock-up plant (the windowed plant: the compliant pawl engaging at its stop, the implicit cable, the lock-up window) with
    the calibration plant's closures (calibration_config) at `time_step` (None: the design's plant step, choose_step) on
    `base` (None: data/deployment.json's), with each run's peak loads and its rigid path's peak tension. Raises
    RuntimeError where a run does not lock."""
    from tsdtm_drake.reliability.reduced import simulate_reduced
    from tsdtm_drake.reliability.runner import simulate_sample

    d = load_reliability()
    unit = _unit_of(spec)
    n_h = len(unit_hinges(unit))
    base, step = calibration_plant(unit, base, d)
    step = step if time_step is None else time_step
    every = calibration_names(d)
    names = every if names is None else names
    rows: dict = {}
    for name, k_sd in zip(every, [0.0] + _probes_sd(d), strict=True):
        if name not in names:
            continue
        s = probe_sample(n_h, k_sd, d)
        row, _ = simulate_sample(unit, s, plant="windowed", time_step=step, data=d, base=base)
        if row["outcome"] != "locked":
            raise RuntimeError(f"the load model's calibration run '{name}' did not lock ({row['outcome']}: {row['message']})")
        rows[name] = {k: row[k] for k in ("time_s", "peak_tension_N", "peak_latch_load_N", "peak_joint_force_N")}
        rows[name]["path_tension_N"] = simulate_reduced(unit, s, data=d).peak_tension
    return rows, step


def gains_from_runs(rows: dict, step: float, base: DeploymentConfig | None = None, cpu_time_s: float = math.nan,
                    data: dict | None = None) -> LoadGains:
    """The load gains (module docstring) from calibration_runs' rows at step `step` on `base` (None: data/deployment.json's)."""
    base = DeploymentConfig.load() if base is None else base
    d = load_reliability() if data is None else data
    tau_nom = base.springs.torque_at_lock
    d1 = float(d["inputs"]["spring_torque_factor"]["sd"]) * tau_nom
    probes = _probes_sd(d)
    nominal, runs = rows["nominal"], [rows[probe_name(k)] for k in probes]
    rise = [r["peak_tension_N"] - r["path_tension_N"] for r in runs]
    J0 = nominal["peak_joint_force_N"]
    excess = [math.sqrt(max(r["peak_joint_force_N"] ** 2 - J0 * J0, 0.0)) for r in runs]
    d_tau = tuple(k * d1 for k in probes)
    gain = excess[probes.index(1.0)] / d1
    return LoadGains(tau_nom, base.latch.pawl_radius, d1, nominal["peak_latch_load_N"] - tau_nom / base.latch.pawl_radius,
                     J0, gain, nominal["peak_tension_N"] - nominal["path_tension_N"], d_tau, tuple(excess), tuple(rise), step,
                     rows, cpu_time_s)


@lru_cache(maxsize=8)
def load_gains(spec: RingSpec) -> LoadGains:
    """The design's load gains (module docstring) from calibration_runs at the design's plant step; cached per design and
    process."""
    cpu0 = time.process_time()
    base = DeploymentConfig.load()
    rows, step = calibration_runs(spec, base=base)
    return gains_from_runs(rows, step, base, time.process_time() - cpu0)


@lru_cache(maxsize=8)
def design_gains(spec: RingSpec) -> LoadGains | None:
    """load_gains, or None where a calibration run of the design's unit does not lock (its samples' loads stay NaN)."""
    try:
        return load_gains(spec)
    except RuntimeError:
        return None


def hinge_torques(mech: Mechanism, sample: Sample, data: dict | None = None) -> np.ndarray:
    """Each chord hinge's spring torque at lock for the sample (N m, unit_hinges order): data/deployment.json's torque with
    the sample's relaxation and case, times (1 + delta_i), delta_i its spring_torque_factor - 1 (-1 broken)."""
    cfg = sample_config(mech, sample, None, data, "full")
    n_h = len(unit_hinges(mech))
    fp = friction_params(sample, cfg, n_h, mech.n_units, 1, data)
    return cfg.springs.torque_at_lock * (1.0 + fp.spring_delta)


def unit_imbalance(mech: Mechanism, torques: np.ndarray) -> float:
    """max over units of the largest difference between two of the unit's chord-hinge spring torques (N m)."""
    units = np.array([h.unit for h in unit_hinges(mech)])
    return float(max(np.ptp(torques[units == u]) for u in np.unique(units)))


def sample_loads(mech: Mechanism, sample: Sample, path_tension: float, gains: LoadGains, data: dict | None = None) -> dict:
    """The locked sample's peak_latch_load_N, peak_joint_force_N and peak_tension_N (module docstring)."""
    tau = hinge_torques(mech, sample, data)
    d_tau = unit_imbalance(mech, tau)
    g = gains
    tau_max = float(tau.max())
    joint_base = g.joint_base_N * float(tau.mean()) / g.torque_at_lock_N_m
    x = np.array((0.0,) + g.probe_imbalances_N_m)
    rise = _interp(d_tau, x, np.array((g.tension_base_N,) + g.tension_rise_N))
    return {"peak_latch_load_N": tau_max / g.pawl_radius_m + g.latch_overshoot_N * tau_max / g.torque_at_lock_N_m,
            "peak_joint_force_N": math.hypot(joint_base, g.joint_gain_per_m * d_tau),
            "peak_tension_N": path_tension + rise}
