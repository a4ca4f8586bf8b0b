"""Deployment figures quoted in docs/deployment.md that no other command prints.

    python analyses/deploy_checks.py [--step-test]

- undamped energy balance (one unit) at the nominal speed and at the winch's speed limit;
- the mass one cable sees at stowed, and how far the fastest post moves per metre of cable there;
- with --step-test, a 20 ms plant step (it fails: the chords flip through the dead centre).
"""

import argparse

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.profile import speed_profile
from tsdtm_drake.deployment.run import build_deployment, run_deployment
from tsdtm_drake.errors import SolveError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--step-test", action="store_true")
args = parser.parse_args()
config = DeploymentConfig.load()

unit = Mechanism(RingSpec(units=1))
for speed in (0.1, 0.2):
    dep = build_deployment(unit, config, speed=speed, cable_damping=0.0, hinge_damping=0.0)
    res = run_deployment(dep, progress=False, kinematics=False)
    S, t = res.series, res.series["time"]
    m = t < res.events["lockup"] - 0.2
    work = S["cable_work"][m][-1, 0] - S["cable_work"][m][0, 0]
    energy = S["kinetic_energy"][m] + S["spring_energy"][m]
    d_e = energy[-1] - energy[0]
    print(f"undamped, {speed:.1f} m/s: cable work {work:.2f} J, kinetic + spring energy {d_e:.2f} J, error {100 * (work - d_e) / d_e:+.3f} %")

vmax = config.sequence.max_post_speed
for units in (1, 12):
    mech = Mechanism(RingSpec(units=units))
    plan = build_deployment(mech, config).plan
    lengths, cap = speed_profile(mech, config, 1e9)  # uncapped reel speed: cap = vmax * dl / dp
    print(f"{units:>2} unit(s): stowed effective mass {plan.stowed_effective_mass:.0f} kg per cable; "
          f"fastest post moves {vmax / cap[-1]:.1f} m per m of cable at stowed; start ramp {plan.start_ramp:.1f} s")

if args.step_test:
    try:
        s = run_deployment(build_deployment(unit, config, time_step=0.02), progress=False, kinematics=False).summary
        print(f"20 ms step: lock-up at {s['deploy_time_s']:.1f} s, closure residual {s['max_closure_residual_m']:.1e} m")
    except SolveError as e:
        print(f"20 ms step: {e}")
