"""The reduced model (elastic cables, speed-commanded winch) against the full SAP deployment Diagram under the
same winch command, to lock-up (issue 9 section 1: s(t) within 1 %, tension within 3 %). The test
(tests/test_trajopt.py) runs the first 6 s; this runs the whole deployment.

`--profile scurve` (default): an open-loop S-curve start to a constant reel speed, the same command on both.
`--profile today`: today's deployment profile (the supervisor's S-curve soft start, stretched for the ring, and the
post-speed cap along the stroke) drives the full Diagram; the command it logged at every winch step is then played
open-loop through the reduced model (a zero-order hold, as the discrete winch holds it over its step).

    PYTHONPATH=. python analyses/trajopt_reduced_vs_full.py [--units 1] [--aperture 25] [--profile scurve|today] [--speed 0.1] [--ramp 4]
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.reduced import reduced_model
from tsdtm_drake.optimize.trajectory.replay import simulate_full, simulate_reduced


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--units", type=int, default=1)
    p.add_argument("--aperture", type=float, default=25.0)
    p.add_argument("--speed", type=float, default=0.1, help="reel speed after the S-curve start, m/s")
    p.add_argument("--ramp", type=float, default=4.0, help="S-curve start, s")
    p.add_argument("--profile", choices=("scurve", "today"), default="scurve")
    a = p.parse_args()
    mech = Mechanism(RingSpec(units=a.units, aperture=a.aperture))
    model = reduced_model(mech)
    if a.profile == "today":
        full = simulate_full(mech, None, model.fold_stowed)
        cmd = PiecewisePolynomial.ZeroOrderHold(full.load_time, full.command.reshape(1, -1))
        label = "today's profile (the supervisor's command, logged every step)"
    else:
        tt = np.linspace(0.0, a.ramp, 9)
        vv = a.speed * (3 * (tt / a.ramp) ** 2 - 2 * (tt / a.ramp) ** 3)
        cmd = PiecewisePolynomial.CubicShapePreserving(np.r_[tt, 1e3], np.r_[vv, a.speed].reshape(1, -1), True)
        full = simulate_full(mech, cmd, model.fold_stowed)
        label = f"S-curve to {a.speed} m/s over {a.ramp} s"
    red = simulate_reduced(model, cmd)
    end = min(red.lockup_time, full.lockup_time)
    t = full.time[full.time <= end]
    ds = np.abs(np.interp(t, red.time, red.s) - np.interp(t, full.time, full.s))
    sd_full = np.gradient(full.s[full.time <= end], t)  # within the window: no difference across the lock-up
    dsd = np.abs(np.interp(t, red.time, red.sd) - sd_full)
    sd_peak = float(np.abs(sd_full).max())
    lt = full.load_time[full.load_time <= end]
    dT = np.abs(np.interp(lt, red.time, red.tension) - np.interp(lt, full.load_time, full.tension))
    peak = float(full.tension[full.load_time <= end].max())
    i, k = int(ds.argmax()), int(dT.argmax())
    where = np.interp(lt[k], full.time, full.s) / model.s_end
    rel = dT / np.interp(lt, full.load_time, full.tension)
    spread = float((full.tension_max - full.tension)[full.load_time <= end].max())
    print(f"{a.units} unit(s), {label}")
    print(f"lock-up: reduced {red.lockup_time:.2f} s, full {full.lockup_time:.2f} s ({100 * (red.lockup_time / full.lockup_time - 1):+.2f} %)")
    print(f"s(t): largest difference {ds[i]:.2e} rad = {100 * ds[i] / model.s_end:.3f} % of the stroke "
          f"(at {t[i]:.2f} s, {100 * full.s[full.time <= end][i] / model.s_end:.1f} % of the stroke)")
    j = int(dsd.argmax())
    print(f"s'(t): largest difference {dsd[j]:.2e} rad/s = {100 * dsd[j] / sd_peak:.2f} % of the peak {sd_peak:.2e} rad/s (at {t[j]:.2f} s; "
          "the full run's s' is the derivative of its s every 50 ms)")
    print(f"tension: largest difference {dT[k]:.3f} N = {100 * dT[k] / peak:.2f} % of the peak {peak:.1f} N "
          f"(at {lt[k]:.2f} s, {100 * where:.1f} % of the stroke; {100 * rel[k]:.2f} % of the tension there); "
          f"largest relative to the local tension {100 * rel.max():.2f} % (at {lt[rel.argmax()]:.2f} s)")
    print(f"full run: spread of the tension over the cables at most {spread:.3f} N")
    print(f"wall: reduced {red.wall_s:.1f} s, full {full.wall_s:.1f} s")


if __name__ == "__main__":
    main()
