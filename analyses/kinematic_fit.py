"""The paper's GA-SQP-NN kinematic fit (Table 5, Fig. 7) against MLPRegressor, on one unit's deployment curves.

    tsdtm deploy --units 1 --no-recording -o out/deployment_unit      # ~1 min: the plant's curves
    python analyses/kinematic_fit.py [--csv out/deployment_unit/kinematics_unit0.csv] [-o out/kinematic_fit] [--docs]

Fits linear velocity of node A, angular velocity of L1, linear acceleration of A and angular acceleration of
L1 (the paper's four panels), every 4th sample held out. Prints held-out RMS errors and fit times; writes
the Fig. 7-style plot (--docs: docs/figures/kinematic_fit.png and docs/data/kinematic_fit.csv).
"""

import argparse
import csv
from pathlib import Path

import numpy as np

from tsdtm_drake.optimize.design.kinematic_fit import fit_curve
from tsdtm_drake.outputs.io import ensure_dir, write_csv
from tsdtm_drake.outputs.materials import kinematic_fit_plot

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--csv", default="out/deployment_unit/kinematics_unit0.csv")
parser.add_argument("-o", "--output", default="out/kinematic_fit")
parser.add_argument("--hidden", type=int, default=8)
parser.add_argument("--docs", action="store_true")
args = parser.parse_args()
out = ensure_dir(args.output)
with open(args.csv, encoding="utf-8") as f:
    data = list(csv.DictReader(f))
t = np.array([float(r["time_s"]) for r in data])
channels = {"(a) linear velocity of A, m/s": "v_A_m_s", "(b) angular velocity of L1, rad/s": "w_L1_rad_s",
            "(c) linear acceleration of A, m/s^2": "a_A_m_s2", "(d) angular acceleration of L1, rad/s^2": "alpha_L1_rad_s2"}
curves, rows = {}, []
for label, col in channels.items():
    y = np.array([float(r[col]) for r in data])
    rep, pred = fit_curve(t, y, hidden=args.hidden)
    curves[label] = pred | {"ga_sqp_rms": rep.ga_sqp_rms_test, "mlp_rms": rep.mlp_rms_test}
    rows.append({"channel": col, **rep.as_dict()})
    print(f"{col:>16}: curve rms {rep.curve_rms:.4g}; held-out rms GA-SQP-NN {rep.ga_sqp_rms_test:.4g} (GA alone train {rep.ga_rms_train:.4g}), "
          f"MLP {rep.mlp_rms_test:.4g}; time GA {rep.ga_s:.1f} s + SQP {rep.sqp_s:.1f} s vs MLP {rep.mlp_s:.1f} s", flush=True)
write_csv(out / "kinematic_fit.csv", rows)
kinematic_fit_plot(curves, (Path("docs/figures") if args.docs else out) / "kinematic_fit.png")
if args.docs:
    write_csv(Path("docs/data/kinematic_fit.csv"), rows)
print(f"wrote {out / 'kinematic_fit.csv'}")
