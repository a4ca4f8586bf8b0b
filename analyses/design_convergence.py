"""f1..f3 of the baseline 25 m ring (cantilever) against elements per tube k on the affine design model.

    python analyses/design_convergence.py [--units 12 20] [--ks 1 2 4 8 16]

Picks the smallest k whose f1 is within 1 % of the finest k (the optimisation's k in tsdtm_drake/data/design.json).
"""

import argparse
import time

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.sizing import GroupSizing, affine_structure, eigen
from tsdtm_drake.structure.elements import build_structure

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--units", type=int, nargs="+", default=[12, 20])
parser.add_argument("--ks", type=int, nargs="+", default=[1, 2, 4, 8, 16])
args = parser.parse_args()
for n in args.units:
    mech = Mechanism(RingSpec(units=n))
    sz = GroupSizing.uniform(mech.sec.outer_diameter, mech.sec.wall, mech.mat)
    f = {}
    for k in args.ks:
        t0 = time.perf_counter()
        am = affine_structure(build_structure(mech, k))
        f[k] = eigen(am, sz, 3).frequencies_hz
        print(f"N = {n}, k = {k:2d}: {am.n_dof:6d} DoF, f1..f3 = {' '.join(f'{x:.5f}' for x in f[k])} Hz ({time.perf_counter() - t0:.1f} s)")
    ref = f[args.ks[-1]][0]
    for k in args.ks[:-1]:
        print(f"   k = {k:2d}: f1 {100 * (f[k][0] / ref - 1):+.2f} % against k = {args.ks[-1]}")
    print(f"-> smallest k within 1 %: {next(k for k in args.ks if abs(f[k][0] / ref - 1) < 0.01)}")
