"""What carries the load model's growing peak joint reaction: the calibration's probe 1 (the design's unit, one chord
hinge's spring one sd strong, on the compliant-latch lock-up plant) logged every plant step around lock-up, at several
window omega h (docs/reliability.md, 'Loads on the reduced plant', 'What carries the probe's peak').

    python analyses/joint_peak_probe.py [--omega-h 0.2 0.05 0.0125] [--units 1] [--coarse 0.01] [--span 0.5]
                                        [--probe 1] [--closure ball compliant] [-o out/joint_peak]

Each run is reliability/loads.calibration_runs' (reliability.plant.build_sample of that sample on the "windowed" plant
at the --coarse step, deployment.json's window with omega_h replaced), simulated by deployment.run.simulate with a
watch that records after every plant step (the solve the step used, as the every-step loggers do): the time and which
Diagram (coarse, fine), every tree joint's reaction force (the plant's reaction_forces port; the chord hinges are loop
closures, their forces reach the tree through the joints next to them), the compliant pawls' forces and active status,
the hold welds' status, the cable tension, the chord hinges' fold angles and rates, and the kinetic energy. It prints,
per run: the events (each latch's engagement, lock-up, the window's opening and closing, the hold welds switching on),
the peak joint reaction (which joint, when, relative to the nearest event), its impulse (the reaction's integral over
the steps where it exceeds half its peak, and over a fixed +-`--impulse-window` around it), the fold rates and the
kinetic energy across that step, and the largest reaction in each phase (before the first pawl, between the pawls, in
the window after lock-up, on the coarse step after the window). --closure compliant (a measurement only, not the
plant's default): the loop closures at their pin-lug stiffness (deployment.json closure, deployment/closure.py) with
the fine step still chosen from the latch and the cable (deployment.json window.resolve_closures false, as the load
model's calibration plant runs). That leaves the pins' 5.6e4 rad/s mode unresolved (omega h 62 / 16 / 4 on the pins at window omega h
0.2 / 0.05 / 0.0125), at or below SAP's near-rigid cap (omega h ~ 2 pi / beta = 63, beta = 0.1), so their static
stiffness is the data's. Writes -o/joint_peak_steps.csv (every recorded step of every run within --span s of the
peak), -o/joint_peak_summary.csv (a row per run) and -o/joint_peak.png.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from pydrake.multibody.tree import BodyIndex, JointIndex

from tsdtm_drake.config import load_reliability
from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.path import unit_hinges
from tsdtm_drake.deployment.run import simulate
from tsdtm_drake.deployment.window import on_grid
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.reliability.inputs import draw_sample
from tsdtm_drake.reliability.loads import _unit_of
from tsdtm_drake.reliability.plant import build_sample
from tsdtm_drake.reliability.runner import _peaks, _watch


def probe_sample(unit, k: int, d: dict):
    """calibration_runs' sample: the nominal draw with hinge 0's spring_torque_factor 1 + k sd."""
    n_h = len(unit_hinges(unit))
    sd = float(d["inputs"]["spring_torque_factor"]["sd"])
    nominal = draw_sample(0, 0, n_h, 1, scatter=False)
    return dataclasses.replace(nominal, inputs={**nominal.inputs, "spring_torque_factor[0]": 1.0 + k * sd})


def recorder(records: list, study_watch, coarse: float):
    """A deployment.run.simulate watch: the study's own checks (runner._watch) and one record per plant step (a monitor
    call on the Diagram's step grid; the simulator's extra steps at log times off the grid are skipped, as StepLogs does)."""

    def watch(dep, simulator, root):
        parts = dep.parts
        plant = parts.plant
        k = 1 if plant.time_step() < coarse * 0.999 else 0
        pctx = plant.GetMyContextFromRoot(root)
        sys_ctx = parts.system.GetMyContextFromRoot(root)
        sup, sctx = dep.supervisor, dep.supervisor.GetMyContextFromRoot(root)
        loads = dep.diagram.GetSubsystemByName("latch_loads")
        lctx = loads.GetMyContextFromRoot(root)
        reaction, tension = parts.port("reaction_forces"), parts.port("tension")
        springs = [c for ids in parts.latches for c in ids]
        holds = list(parts.hold_welds)
        h = plant.time_step()
        study = study_watch(dep, simulator, root)

        def check(context):
            verdict = study(context)
            if not on_grid(context.get_time(), h):
                return verdict
            st = sup.decision(sctx)
            F = reaction.Eval(sys_ctx)
            poses = parts.port("body_poses").Eval(sys_ctx)
            records.append({
                "t": context.get_time(), "diagram": k, "h": h, "phase": int(st.phase),
                "latched": tuple(st.latched),
                "pawl_on": tuple(plant.GetConstraintActiveStatus(pctx, c) for c in springs),
                "hold_on": tuple(plant.GetConstraintActiveStatus(pctx, c) for c in holds),
                "F": np.array([f.translational() for f in F]), "M": np.array([f.rotational() for f in F]),
                "tension": np.array(tension.Eval(sys_ctx)), "pawl": np.array(loads.GetOutputPort("latch_force").Eval(lctx)),
                "rate": np.array(loads.GetOutputPort("fold_rate").Eval(lctx)),
                "fold": np.array(parts.gauge(poses)), "gap": pin_gaps(dep.rp, poses),
                "ke": plant.CalcKineticEnergy(pctx)})
            return verdict

        return check

    return watch


def pin_gaps(rp, poses) -> np.ndarray:
    """Each closing hinge's pin mismatch (m): the larger of its two points' (rp.closure_local order)."""
    wa, wb = rp.closure_points_from_poses(poses)
    return np.linalg.norm(wa - wb, axis=1).reshape(-1, 2).max(axis=1) if len(wa) else np.zeros(0)


def merged(records: list) -> list:
    """One record per plant-step time, in time order; where both Diagrams hold one (a handover), the fine one."""
    out: dict = {}
    for r in records:
        key = round(r["t"] / 1e-9)
        if key not in out or r["diagram"] == 1:
            out[key] = r
    return [out[k] for k in sorted(out)]


def run(unit, omega_h: float, coarse: float, probe: int, d: dict, closure: str | None = None) -> dict:
    base = DeploymentConfig.load()
    if closure is not None:
        base = base.with_closure(closure)
    base = dataclasses.replace(base, window=dataclasses.replace(base.window, omega_h=omega_h))
    if base.closure.model == "compliant":  # the fine step from the latch and the cable only, as with the balls (module docstring)
        base = dataclasses.replace(base, window=dataclasses.replace(base.window, resolve_closures=False))
    s = probe_sample(unit, probe, d)
    dep = build_sample(unit, s, base, data=d, plant="windowed", time_step=coarse)
    records: list = []
    verdict: dict = {}
    det = d["outcomes"]
    study = _watch(None, det, verdict, float(d["regularisation"]["slip_reg_m_s"]))
    c0, w0 = time.process_time(), time.perf_counter()
    sim = simulate(dep, progress=False, watch=recorder(records, study, coarse))
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    plant = dep.parts.plant
    names = [plant.get_joint(JointIndex(i)).name() for i in range(plant.num_joints())]
    pins = [f"{plant.get_body(BodyIndex(ia)).name()}-{plant.get_body(BodyIndex(ib)).name()}" for ia, _, ib, _ in dep.rp.closure_local]
    fine_h = dep.fine.parts.plant.time_step() if dep.fine is not None else coarse
    return {"omega_h": omega_h, "records": merged(records), "final": sim.final, "peaks": _peaks(sim), "names": names, "pins": pins,
            "fine_h": fine_h, "coarse_h": coarse, "cpu": cpu, "wall": wall, "verdict": verdict}


def arrays(res: dict) -> dict:
    R = res["records"]
    a = {key: np.array([r[key] for r in R]) for key in ("t", "diagram", "h", "phase", "tension", "pawl", "rate", "fold", "ke", "gap")}
    a["F"] = np.array([r["F"] for r in R])  # steps x joints x 3
    a["Fmag"] = np.linalg.norm(a["F"], axis=2)
    a["pawl_on"] = np.array([[any(r["pawl_on"][2 * i:2 * i + 2]) for i in range(len(r["pawl_on"]) // 2)] for r in R])
    a["hold_on"] = np.array([r["hold_on"] if r["hold_on"] else (False,) * a["pawl_on"].shape[1] for r in R], dtype=bool)
    return a


def events(res: dict, a: dict) -> list[tuple[str, float]]:
    fin = res["final"]
    ev = [(f"pawl {i} engages", float(t)) for i, t in enumerate(fin.latch_times) if math.isfinite(t)]
    ev += list(fin.events)
    sw = np.nonzero(np.diff(a["diagram"]) != 0)[0]
    ev += [("window opens" if a["diagram"][i + 1] == 1 else "window closes", float(a["t"][i + 1])) for i in sw]
    for i in range(a["hold_on"].shape[1]):
        on = np.nonzero(np.diff(a["hold_on"][:, i].astype(int)) > 0)[0]
        ev += [(f"hold weld {i} on", float(a["t"][j + 1])) for j in on]
    return sorted(ev, key=lambda e: e[1])


def analyse(res: dict, a: dict, impulse_window: float) -> dict:
    t, Fm, h = a["t"], a["Fmag"], a["h"]
    k, j = np.unravel_index(int(np.argmax(Fm)), Fm.shape)
    peak = float(Fm[k, j])
    ev = events(res, a)
    near = min(ev, key=lambda e: abs(e[1] - t[k]))
    # the impulse: the carrier's |F| times each step's own duration, over the contiguous steps above half the peak
    lo = hi = k
    while lo > 0 and Fm[lo - 1, j] > 0.5 * peak:
        lo -= 1
    while hi + 1 < len(t) and Fm[hi + 1, j] > 0.5 * peak:
        hi += 1
    half = float(np.sum(Fm[lo:hi + 1, j] * h[lo:hi + 1]))
    win = (t >= t[k] - impulse_window) & (t < t[k] + impulse_window)
    fixed = float(np.sum(Fm[win, j] * h[win]))
    vec = np.linalg.norm(np.sum(a["F"][win, j, :] * h[win, None], axis=0))
    prev, nxt = max(k - 1, 0), min(k + 1, len(t) - 1)
    slack = res["final"].event("slack")  # the reaction the locked unit settles to, the step before the slack's pay-out starts
    ks = int(np.searchsorted(t, slack)) - 1 if math.isfinite(slack) else len(t) - 1
    first = float(np.nanmin(res["final"].latch_times))  # the rigid toggle before any pawl: |F| f0 over 0.2-0.5 deg of fold 0
    pre = t < first
    f0 = np.abs(a["fold"][:, 0])
    band = pre & (f0 > math.radians(0.2)) & (f0 < math.radians(0.5))
    toggle = float(np.median(Fm[band].max(axis=1) * f0[band])) if band.any() else math.nan
    kp = int(np.argmax(np.where(pre, Fm.max(axis=1), -1.0)))
    return {"omega_h": res["omega_h"], "fine_step_ms": 1e3 * res["fine_h"], "peak_N": peak, "joint": res["names"][j], "joint_index": int(j),
            "t_peak_s": float(t[k]), "diagram": int(a["diagram"][k]), "nearest_event": near[0], "dt_event_ms": 1e3 * (t[k] - near[1]),
            "steps_above_half": hi - lo + 1, "duration_above_half_ms": 1e3 * float(np.sum(h[lo:hi + 1])),
            "impulse_above_half_Ns": half, "impulse_window_Ns": fixed, "impulse_window_vector_Ns": float(vec),
            "rate_before": a["rate"][prev].tolist(), "rate_at": a["rate"][k].tolist(), "rate_after": a["rate"][nxt].tolist(),
            "ke_before_J": float(a["ke"][prev]), "ke_at_J": float(a["ke"][k]), "ke_after_J": float(a["ke"][nxt]),
            "pawl_at_N": a["pawl"][k].tolist(), "pawl_on_at": a["pawl_on"][k].tolist(), "hold_on_at": a["hold_on"][k].tolist(),
            "tension_at_N": float(a["tension"][k].max()), "gap_at_m": a["gap"][k].tolist(), "fold_at_deg": np.degrees(a["fold"][k]).tolist(),
            "toggle_N_rad": toggle, "pre_peak_N": float(Fm[kp].max()), "pre_peak_fold_deg": np.degrees(a["fold"][kp]).tolist(),
            "settled_N": float(Fm[ks].max()), "settled_joint": res["names"][int(np.argmax(Fm[ks]))], "t_settled_s": float(t[ks]),
            "fold_settled_deg": np.degrees(a["fold"][ks]).tolist(), "pawl_settled_N": a["pawl"][ks].tolist(),
            "k": int(k), "events": ev}


def phase_peaks(res: dict, a: dict) -> dict:
    """The largest joint reaction (N, joint) in each stretch of the run around lock-up."""
    t, Fm = a["t"], a["Fmag"]
    fin = res["final"]
    times = sorted(x for x in fin.latch_times if math.isfinite(x))
    lock = fin.event("lockup")
    fine = a["diagram"] == 1
    stretches = {"before the first pawl": t < times[0], "between the pawls": (t >= times[0]) & (t < times[-1]),
                 "window after lock-up": (t >= lock) & fine, "coarse after the window": (t > lock) & ~fine}
    out = {}
    for name, m in stretches.items():
        if m.any():
            sub = Fm[m]
            k, j = np.unravel_index(int(np.argmax(sub)), sub.shape)
            out[name] = (float(sub[k, j]), res["names"][j], float(t[m][k]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omega-h", type=float, nargs="+", default=[0.2, 0.05, 0.0125])
    ap.add_argument("--units", type=int, default=1, help="the design's units (its unit is cut from the ring)")
    ap.add_argument("--coarse", type=float, default=0.01, help="the coarse plant step (s), calibration_runs' time_step")
    ap.add_argument("--probe", type=int, default=1, help="hinge 0's spring this many sd strong (0: the nominal run)")
    ap.add_argument("--span", type=float, default=0.5, help="s either side of the peak written to the steps CSV")
    ap.add_argument("--impulse-window", type=float, default=0.01, help="s either side of the peak for the fixed-window impulse")
    ap.add_argument("--closure", choices=["ball", "compliant"], nargs="+", default=[None],
                    help="the loop closures, each run at every --omega-h (deployment.json closure.model; default its 'ball'). "
                         "compliant: a measurement only, the pins at their pin-lug stiffness with the fine step still from the latch "
                         "and the cable (module docstring)")
    ap.add_argument("-o", "--out", type=Path, default=Path("out/joint_peak"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    d = load_reliability()
    unit = _unit_of(RingSpec(units=args.units))
    results = []
    default = DeploymentConfig.load().closure.model
    for closure, oh in [(c, oh) for c in args.closure for oh in args.omega_h]:
        res = run(unit, oh, args.coarse, args.probe, d, closure)
        res["closure"] = closure or default
        a = arrays(res)
        s = analyse(res, a, args.impulse_window)
        res.update(a=a, s=s, phases=phase_peaks(res, a))
        results.append(res)
        print(f"\n=== probe {args.probe}, {res['closure']} closures, omega h {oh:g}: fine step {s['fine_step_ms']:.4g} ms, "
              f"coarse {1e3 * args.coarse:g} ms, "
              f"{res['cpu']:.1f} CPU s ({res['wall']:.1f} s wall); the run's _peaks: "
              + ", ".join(f"{kk} {v:.6g}" for kk, v in res["peaks"].items()), flush=True)
        print(f"  toggle before the first pawl: median |F| f0 over 0.2 < f0 < 0.5 deg {s['toggle_N_rad']:.4g} N rad; "
              f"largest reaction before it {s['pre_peak_N']:.2f} N at f0 {s['pre_peak_fold_deg'][0]:.5f}, f1 {s['pre_peak_fold_deg'][1]:.5f} deg")
        print("  events: " + "; ".join(f"{n} {tt:.6f}" for n, tt in s["events"]))
        print(f"  peak joint reaction {s['peak_N']:.2f} N at joint {s['joint']} (index {s['joint_index']}), t {s['t_peak_s']:.6f} s "
              f"({'fine' if s['diagram'] else 'coarse'} step), {s['dt_event_ms']:+.3f} ms from '{s['nearest_event']}'")
        print(f"  above half the peak: {s['steps_above_half']} steps, {s['duration_above_half_ms']:.4g} ms, impulse "
              f"{s['impulse_above_half_Ns']:.4g} N s; within +-{1e3 * args.impulse_window:g} ms: integral |F| {s['impulse_window_Ns']:.4g} N s, "
              f"|integral F| {s['impulse_window_vector_Ns']:.4g} N s")
        print(f"  fold rates (rad/s) before / at / after: {np.round(s['rate_before'], 4)} / {np.round(s['rate_at'], 4)} / "
              f"{np.round(s['rate_after'], 4)}; "
              f"kinetic energy (J) {s['ke_before_J']:.4g} / {s['ke_at_J']:.4g} / {s['ke_after_J']:.4g}")
        print(f"  at the peak: pawls on {s['pawl_on_at']}, pawl forces {np.round(s['pawl_at_N'], 1)} N, hold welds on {s['hold_on_at']}, "
              f"tension {s['tension_at_N']:.3f} N, folds {np.round(s['fold_at_deg'], 5)} deg")
        k = s["k"]
        row = np.argsort(-a["Fmag"][k])[:5]
        g = np.argsort(-a["gap"][k])[:3]
        print("  largest pin mismatches in that step: " + ", ".join(f"{res['pins'][j]} {a['gap'][k, j]:.3g} m" for j in g)
              + f"; the run's largest in the window: {a['gap'][a['diagram'] == 1].max():.3g} m")
        print("  largest joint reactions in that step: " + ", ".join(f"{res['names'][j]} {a['Fmag'][k, j]:.1f}" for j in row))
        print(f"  settled before the slack (t {s['t_settled_s']:.6f}): {s['settled_N']:.2f} N at {s['settled_joint']}, folds "
              f"{np.round(s['fold_settled_deg'], 5)} deg, pawl forces {np.round(s['pawl_settled_N'], 1)} N")
        for name, (v, jn, tt) in res["phases"].items():
            print(f"  largest reaction {name}: {v:.2f} N at {jn}, t {tt:.6f}")
        lo, hi = max(0, k - 6), min(len(a["t"]), k + 7)
        print("  steps around the peak: t (s), diagram, |F| carrier (N), max |F| (N), pawl forces (N), pawls on, holds on, tension (N), "
              "fold (deg), rate (rad/s), KE (J), largest pin mismatch (m)")
        for i in range(lo, hi):
            print(f"    {a['t'][i]:.6f} {a['diagram'][i]} {a['Fmag'][i, s['joint_index']]:9.2f} {a['Fmag'][i].max():9.2f} "
                  f"{np.array2string(a['pawl'][i], precision=1)} {a['pawl_on'][i].astype(int)} {a['hold_on'][i].astype(int)} "
                  f"{a['tension'][i].max():8.3f} {np.array2string(np.degrees(a['fold'][i]), precision=5)} "
                  f"{np.array2string(a['rate'][i], precision=4)} {a['ke'][i]:.5g} {a['gap'][i].max():.3g}")
    _write(results, args)


def _write(results: list, args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = results[0]["names"]
    steps = args.out / "joint_peak_steps.csv"
    with steps.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        n_l = results[0]["a"]["pawl"].shape[1]
        w.writerow(["closure", "omega_h", "t_s", "diagram", "step_s", "phase"] + [f"F_{n}_N" for n in names]
                   + [f"pawl{i}_N" for i in range(n_l)] + [f"pawl{i}_on" for i in range(n_l)] + [f"hold{i}_on" for i in range(n_l)]
                   + ["tension_N"] + [f"fold{i}_rad" for i in range(n_l)] + [f"rate{i}_rad_s" for i in range(n_l)] + ["ke_J"]
                   + [f"gap_{p}_m" for p in results[0]["pins"]])
        for res in results:
            a, s = res["a"], res["s"]
            m = np.abs(a["t"] - s["t_peak_s"]) <= args.span
            for i in np.nonzero(m)[0]:
                w.writerow([res["closure"], res["omega_h"], f"{a['t'][i]:.9f}", a["diagram"][i], f"{a['h'][i]:.6g}", a["phase"][i]]
                           + [f"{x:.6g}" for x in a["Fmag"][i]] + [f"{x:.6g}" for x in a["pawl"][i]]
                           + [int(x) for x in a["pawl_on"][i]] + [int(x) for x in a["hold_on"][i]] + [f"{a['tension'][i].max():.6g}"]
                           + [f"{x:.9g}" for x in a["fold"][i]] + [f"{x:.6g}" for x in a["rate"][i]] + [f"{a['ke'][i]:.6g}"]
                           + [f"{x:.4g}" for x in a["gap"][i]])
    summary = args.out / "joint_peak_summary.csv"
    keys = ["closure", "omega_h", "fine_step_ms", "peak_N", "joint", "t_peak_s", "diagram", "nearest_event", "dt_event_ms", "steps_above_half",
            "duration_above_half_ms", "impulse_above_half_Ns", "impulse_window_Ns", "impulse_window_vector_Ns", "ke_before_J", "ke_at_J",
            "ke_after_J", "tension_at_N", "settled_N", "settled_joint", "toggle_N_rad", "pre_peak_N"]
    with summary.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(keys + ["cpu_s", "wall_s"])
        for res in results:
            w.writerow([res["closure"]] + [res["s"][k] for k in keys[1:]] + [f"{res['cpu']:.1f}", f"{res['wall']:.1f}"])
    fig, axes = plt.subplots(5, 1, figsize=(9, 14))
    styles = {"ball": "-", "compliant": "--"}
    for n, res in enumerate(results):
        a, s = res["a"], res["s"]
        ref = float(np.nanmax(res["final"].latch_times))  # the second pawl's engagement
        m = np.abs(a["t"] - ref) <= args.span
        x = 1e3 * (a["t"][m] - ref)
        ls, col = styles.get(res["closure"], "-"), f"C{args.omega_h.index(res['omega_h']) % 10}"
        lab = f"{res['closure']}, omega h {res['omega_h']:g} (h {s['fine_step_ms']:.3g} ms)"
        F = a["Fmag"].max(axis=1)
        axes[0].semilogy(x, np.maximum(F[m], 1e-3), ls, color=col, lw=0.9, label=f"{lab}: peak {s['peak_N']:.0f} N at {s['joint']}")
        pre = (a["t"] < float(np.nanmin(res["final"].latch_times))) & (a["fold"][:, 0] > 0)
        axes[1].loglog(np.degrees(a["fold"][pre, 0]), F[pre], ls, color=col, lw=0.9, label=lab)
        for i in range(a["pawl"].shape[1]):
            axes[2].plot(x, np.where(a["pawl_on"][m, i], a["pawl"][m, i], np.nan), ls, color=col, lw=0.9, label=lab if i == 0 else None)
            axes[3].plot(x, np.degrees(a["fold"][m, i]), ls, color=col, lw=0.9, label=lab if i == 0 else None)
        axes[4].plot(x, a["tension"][m].max(axis=1), ls, color=col, lw=0.9, label=lab)
        if n == 0:
            f = np.logspace(-2.5, 0.3, 20)
            axes[1].loglog(f, s["toggle_N_rad"] / np.radians(f), ":", color="k", lw=1, label=f"{s['toggle_N_rad']:.2f} N rad / fold")
    axes[0].set_ylabel("largest joint reaction |F| (N)")
    axes[1].set_ylabel("|F| before the first pawl (N)")
    axes[1].set_xlabel("fold of hinge 0, the strong spring's (deg)")
    axes[2].set_ylabel("pawl force, engaged (N)")
    axes[3].set_ylabel("chord folds (deg)")
    axes[4].set_ylabel("cable tension (N)")
    for ax in (axes[0], axes[2], axes[3], axes[4]):
        ax.set_xlim(-1e3 * args.span, 1e3 * args.span)
        ax.set_xlabel("time from the second pawl's engagement (ms)")
    axes[3].set_ylim(-0.1, 0.5)
    for ax in axes:
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=6)
    fig.suptitle(f"probe {args.probe} (hinge 0's spring +{args.probe} sd), compliant-latch plant, coarse {1e3 * args.coarse:g} ms")
    fig.tight_layout()
    fig.savefig(args.out / "joint_peak.png", dpi=110)
    print(f"\nwrote {steps}, {summary}, {args.out / 'joint_peak.png'}")


if __name__ == "__main__":
    main()
