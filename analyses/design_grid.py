"""The design grid of issue 20 §2b: does every design's full deployment cycle give physical results at its own plant step?

    python analyses/design_grid.py [--apertures 6 15 25 30] [--units 1 3 12 24] [--angles 40 50] [--extra 15:1:50:18]

Each design (D m, N units, deployed angle deg; N = 1 is one unit of the 12-unit ring, the CLI's --units 1) runs the
deploy-hold-stow cycle at the step chosen from its plant (deployment/step.py) and is checked against:

* closure residual <= 1e-5 m;
* peak post speed <= the reel profile's cap (deployment.json max_post_speed_m_s);
* chord engagement speed <= the lock-up speed limit (deployment.json simulation.lockup_speed_rad_s, the reel profile's
  lock-up approach);
* velocity cross-check within its documented bound (5 %, docs/deployment.md);

or is refused before the plant is built (InputError, one line) or fails to finish (SolveError). One line per design,
then a Markdown table. --extra adds D:N:ANGLE[:RING] designs, RING the ring N units are cut from (default: one unit of
the 18-unit 15 m ring at 50 deg, the README's example's unit).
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


def check(aperture: float, units: int, angle: float, cfg: DeploymentConfig, ring: int | None = None) -> dict:
    row = {"aperture_m": aperture, "units": units, "angle_deg": angle, "ring_units": ring}
    try:
        mech = Mechanism(RingSpec(units=units, ring_units=ring, aperture=aperture, deployed_angle=math.radians(angle)))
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
                                 ("lock-up speed", not row["engage_rad_s"] > cfg.sequence.lockup_speed),
                                 ("velocity cross-check", row["velocity"] <= VELOCITY_BOUND)) if not ok]
    row["outcome"] = "sound" if not bad else "violates " + ", ".join(bad)
    return row


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--apertures", type=float, nargs="+", default=[6.0, 15.0, 25.0, 30.0])
    parser.add_argument("--units", type=int, nargs="+", default=[1, 3, 12, 24])
    parser.add_argument("--angles", type=float, nargs="+", default=[40.0, 50.0])
    parser.add_argument("--extra", nargs="*", default=["15:1:50:18"])
    args = parser.parse_args()
    cfg = DeploymentConfig.load()
    designs = [(d, n, a, None) for n in args.units for d in args.apertures for a in args.angles]
    for x in args.extra:
        f = x.split(":")
        designs.append((float(f[0]), int(f[1]), float(f[2]), int(f[3]) if len(f) > 3 else None))
    rows = []
    for d, n, a, ring in designs:
        rows.append(check(d, n, a, cfg, ring))
        print(rows[-1], flush=True)
    print(f"\nlock-up speed limit {cfg.sequence.lockup_speed:g} rad/s, post-speed cap {cfg.sequence.max_post_speed:g} m/s\n")
    print("| D (m) | N (ring) | angle | step (ms) | closure residual (m) | post speed (m/s) | engage (rad/s) | velocity | peak / lock tension (N) "
          "| outcome |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---|---|")
    for r in rows:
        if "residual_m" in r:
            n = f"{r['units']}" + (f" ({r['ring_units']})" if r["ring_units"] else "")
            print(f"| {r['aperture_m']:g} | {n} | {r['angle_deg']:g}° | {r['step_ms']:.2f} | {r['residual_m']:.1e} | "
                  f"{r['post_speed_m_s']:.3f} | {r['engage_rad_s']:.3f} | {100 * r['velocity']:.1f} % | "
                  f"{r['peak_tension_N']:.1f} / {r['lock_tension_N']:.1f} | {r['outcome']} |")
        else:
            n = f"{r['units']}" + (f" ({r['ring_units']})" if r["ring_units"] else "")
            print(f"| {r['aperture_m']:g} | {n} | {r['angle_deg']:g}° | {r.get('step_ms', float('nan')):.2f} | | | | | | {r['outcome']} |")
