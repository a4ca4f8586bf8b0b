"""The design grid of issue 20 §2b: does every design's full deployment cycle give physical results at its own plant step?

    python analyses/design_grid.py [--apertures 6 15 25 30] [--units 1 3 12 24] [--angles 40 50] [--extra 15:18:50]

Each design (D m, N units, deployed angle deg; N = 1 is one unit of the 12-unit ring, the CLI's --units 1) runs the
deploy-hold-stow cycle at the step chosen from its plant (deployment/step.py) and is checked against:

* closure residual <= 1e-5 m;
* peak post speed <= the reel profile's cap (deployment.json max_post_speed_m_s);
* chord engagement speed <= the lock-up speed limit (trajopt.json's lock-up fold-rate bound);
* velocity cross-check within its documented bound (5 %, docs/deployment.md);

or is refused before the plant is built (InputError, one line) or fails to finish (SolveError). One line per design,
then a Markdown table. --extra adds D:N:ANGLE designs (default: 15 m / 18 units / 50 deg, the README's example).
"""

import argparse
import math
import time

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

VELOCITY_BOUND = 0.05  # the velocity cross-check's acceptance (docs/deployment.md, Checks)
RESIDUAL_BOUND = 1e-5  # m


def lock_speed_limit() -> float:
    """The lock-up fold-rate limit of the minimum-time problem (trajopt.json), rad/s."""
    from tsdtm_drake.config import load_trajopt

    raw = load_trajopt()
    for key in ("lockup_speed_rad_s", "lock_speed_rad_s", "end_speed_rad_s"):
        for section in raw.values():
            if isinstance(section, dict) and key in section:
                return float(section[key])
    return math.nan


def check(aperture: float, units: int, angle: float, cfg: DeploymentConfig, lock_limit: float) -> dict:
    row = {"aperture_m": aperture, "units": units, "angle_deg": angle}
    try:
        mech = Mechanism(RingSpec(units=units, aperture=aperture, deployed_angle=math.radians(angle)))
        dep = build_deployment(mech, cfg)
    except InputError as e:
        return {**row, "outcome": f"refused: {e}"}
    row["step_ms"] = 1e3 * dep.rp.plant.time_step()
    cpu = time.process_time()
    try:
        s = run_deployment(dep, cycle=True, progress=False).summary
    except SolveError as e:
        return {**row, "outcome": f"failed: {e}", "cpu_s": time.process_time() - cpu}
    row.update({"residual_m": s["max_closure_residual_m"], "post_speed_m_s": s["peak_post_speed_m_s"],
                "engage_rad_s": s["engage_speed_rad_s"], "velocity": s["kinematic_velocity_agreement"], "peak_tension_N": s["peak_tension_N"],
                "lock_tension_N": s["equilibrium_tension_lock_N"], "peak_joint_N": s["peak_joint_force_N"], "cpu_s": time.process_time() - cpu})
    bad = [name for name, ok in (("closure residual", row["residual_m"] <= RESIDUAL_BOUND),
                                 ("post speed", row["post_speed_m_s"] <= cfg.sequence.max_post_speed),
                                 ("lock-up speed", not row["engage_rad_s"] > lock_limit),
                                 ("velocity cross-check", row["velocity"] <= VELOCITY_BOUND)) if not ok]
    row["outcome"] = "sound" if not bad else "violates " + ", ".join(bad)
    return row


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--apertures", type=float, nargs="+", default=[6.0, 15.0, 25.0, 30.0])
    parser.add_argument("--units", type=int, nargs="+", default=[1, 3, 12, 24])
    parser.add_argument("--angles", type=float, nargs="+", default=[40.0, 50.0])
    parser.add_argument("--extra", nargs="*", default=["15:18:50"])
    args = parser.parse_args()
    cfg = DeploymentConfig.load()
    limit = lock_speed_limit()
    designs = [(d, n, a) for n in args.units for d in args.apertures for a in args.angles]
    designs += [(float(x.split(":")[0]), int(x.split(":")[1]), float(x.split(":")[2])) for x in args.extra]
    rows = []
    for d, n, a in designs:
        rows.append(check(d, n, a, cfg, limit))
        print(rows[-1], flush=True)
    print(f"\nlock-up speed limit {limit:g} rad/s, post-speed cap {cfg.sequence.max_post_speed:g} m/s\n")
    print("| D (m) | N | angle | step (ms) | closure residual (m) | post speed (m/s) | engage (rad/s) | velocity | peak / lock tension (N) "
          "| outcome |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---|---|")
    for r in rows:
        if "residual_m" in r:
            print(f"| {r['aperture_m']:g} | {r['units']} | {r['angle_deg']:g}° | {r['step_ms']:.2f} | {r['residual_m']:.1e} | "
                  f"{r['post_speed_m_s']:.3f} | {r['engage_rad_s']:.3f} | {100 * r['velocity']:.1f} % | "
                  f"{r['peak_tension_N']:.1f} / {r['lock_tension_N']:.1f} | {r['outcome']} |")
        else:
            print(f"| {r['aperture_m']:g} | {r['units']} | {r['angle_deg']:g}° | {r.get('step_ms', float('nan')):.2f} | | | | | | {r['outcome']} |")
