"""The order of the rigid-finite-element discretisation in 1 / k, measured on a small ring, and Richardson's extrapolation.

    python analyses/design_order.py [--units 3] [--aperture 6] [--ks 4 8 16 32 64 128]

f1..f3 (cantilever) for the baseline tubes and a slender sizing, with the default segment shear springs and with them
100 times stiffer (structure.json's `force`: their compliance grows with k and competes with the h^2 error at large k);
the observed order log2((f_k - f_2k) / (f_2k - f_4k)) per mode and Richardson's extrapolation of each pair with order 2
(the value optimize/design/model.verify accepts; design.json segments.richardson_order).
"""

import argparse
import dataclasses

import numpy as np

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.model import observed_order, richardson
from tsdtm_drake.optimize.design.sizing import GroupSizing, affine_structure, eigen
from tsdtm_drake.structure.elements import JointStiffness, build_structure

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--units", type=int, default=3)
parser.add_argument("--aperture", type=float, default=6.0)
parser.add_argument("--ks", type=int, nargs="+", default=[4, 8, 16, 32, 64, 128])
args = parser.parse_args()
mech = Mechanism(RingSpec(aperture=args.aperture, units=args.units))
sizings = {"baseline 40 x 1.5 mm": GroupSizing.uniform(mech.sec.outer_diameter, mech.sec.wall, mech.mat),
           "slender (20, 60, 15, 50, 30 mm od)": GroupSizing(np.array([0.02, 0.06, 0.015, 0.05, 0.03]),
                                                            np.array([0.0005, 0.001, 0.0005, 0.0008, 0.0006]), mech.mat)}
js = JointStiffness.default()
stiffness = {"default shear": js, "shear x 100": dataclasses.replace(js, shear=100 * js.shear_N_per_m)}
for sname, sz in sizings.items():
    for jname, j in stiffness.items():
        f = {k: eigen(affine_structure(build_structure(mech, k, stiffness=j)), sz, 3).frequencies_hz for k in args.ks}
        print(f"{sname}, {jname}:")
        for k in args.ks:
            print(f"  k = {k:4d}: f1..f3 = {' '.join(f'{x:.8f}' for x in f[k])} Hz")
        ks = args.ks
        for a, b, c in zip(ks, ks[1:], ks[2:], strict=False):
            print(f"  k = {a}, {b}, {c}: observed order {' '.join(f'{p:.3f}' for p in observed_order(f[a], f[b], f[c]))}")
        for a, b in zip(ks, ks[1:], strict=False):
            print(f"  Richardson (order 2) of k = {a}, {b}: f1 {richardson(f[a], f[b], 2)[0]:.8f} Hz")
