"""Issue 9 section 3, second check: full-coordinate DirectCollocation of one unit against the reduced model.

    PYTHONPATH=. python analyses/trajopt_full_coordinate.py [--knots 31] [--solver snopt|ipopt] [--closure eliminated|projected]

Solves the reduced DirectCollocation and TOPP-RA for the default limits, then the full-coordinate problem (the
unit's cut tree, closure forces eliminated in the system by Baumgarte-stabilised acceleration-level closures) from
the reduced solution at the same knots, and prints solver status, wall and CPU time, the largest constraint
violation, the closure residual at the knots and at the interval midpoints, and the minimum time against the reduced DC's and TOPP-RA's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.trajectory.collocation import limits, min_time
from tsdtm_drake.optimize.trajectory.full_coordinate import min_time_full
from tsdtm_drake.optimize.trajectory.reduced import reduced_model
from tsdtm_drake.optimize.trajectory.toppra_check import toppra_min_time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--knots", type=int, default=31)
    p.add_argument("--solver", default="snopt", choices=("snopt", "ipopt"))
    p.add_argument("--closure", default="eliminated", choices=("eliminated", "projected"),
                   help="closure forces eliminated in the system (Baumgarte), or that plus phi = 0 and J v = 0 at every knot through slack inputs")
    p.add_argument("--baumgarte", type=float, default=None, help="Baumgarte rate a, 1/s (default: the data's)")
    p.add_argument("--major-iterations", type=int, default=300, help="SNOPT major iteration limit, so a run always returns a status")
    a = p.parse_args()
    model = reduced_model(Mechanism(RingSpec(units=1)))
    lim = limits(model)
    red = min_time(model, lim, knots=a.knots)
    torque = float(np.abs(red.sample(model)["motor_torque"]).max())
    top = toppra_min_time(model, lim)
    print(f"reduced DC ({a.knots} knots): {red.duration:.3f} s, {red.status}; peak motor torque {torque:.2f} N m "
          f"(limit {lim.motor_torque:g}: not binding, so leaving it out of the full problem changes nothing)")
    print(f"TOPP-RA: {top.duration:.3f} s")
    w0, c0 = time.perf_counter(), time.process_time()
    opts = {"Major iterations limit": a.major_iterations} if a.solver == "snopt" else {"max_iter": a.major_iterations}
    r = min_time_full(model, lim, knots=a.knots, solver=a.solver, initial=red, options=opts, closure_level=a.closure,
                      baumgarte_rate=a.baumgarte)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    print(f"full coordinates ({a.knots} knots, {r.rows} of {r.rows_total} closure rows): {r.duration:.3f} s, {r.status}, "
          f"solve {r.solve_time:.1f} s wall, {cpu:.1f} s CPU in this process ({wall:.1f} s wall with the set-up)")
    print(f"  largest constraint violation {r.max_constraint_violation:.2e}; closure residual {r.closure_residual_knots:.2e} m at the "
          f"knots, {r.closure_residual_midpoints:.2e} m at the interval midpoints")
    print("  kept rows' smallest singular value: " + ", ".join(f"{k} {v:.3g}" for k, v in r.row_conditioning.items()))
    print("  limits between knots (excess, >0 violated): " + ", ".join(f"{k} {v:.3g}" for k, v in r.max_violation_between_knots.items()))
    print(f"  against the reduced DC {100 * (r.duration / red.duration - 1):+.3f} %, against TOPP-RA {100 * (r.duration / top.duration - 1):+.3f} %")


if __name__ == "__main__":
    main()
