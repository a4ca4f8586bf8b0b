"""The verification's k ladder at one design: each k model's frequencies, the same with the beam couplings' shear springs
made rigid (model.shear_rigid_eigenvalues), observed orders, Richardson's extrapolations and the MAC of the mode shapes
between successive k (sampled at k-independent points: the bodies that are not tube segments, and each tube at 1/8, 3/8,
5/8, 7/8 of its length).

    python analyses/design_ladder.py DESIGN.json --units 20 [--ks 16 32 64 128]

DESIGN.json holds the design vector as "v" (aperture m, deployed angle rad, then od and wall per group, metres), e.g. a
Pareto point's JSON written by analyses/design_study.py (pareto_N*_f*.json, its "solution" "v") or {"v": [...]}.
"""

import argparse
import json
import math
import re

import numpy as np

from tsdtm_drake.optimize.design.model import RingDesign, observed_order, richardson, shear_rigid_eigenvalues
from tsdtm_drake.optimize.design.sizing import eigen

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("design")
parser.add_argument("--units", type=int, default=20)
parser.add_argument("--ks", type=int, nargs="+", default=[16, 32, 64, 128])
args = parser.parse_args()
data = json.load(open(args.design))
v = np.array(data["v"] if "v" in data else data["solution"]["v"], float)
d = RingDesign(args.units, args.ks[0])
sz = d.sizing(v)
SEG = re.compile(r"(.*)_s(\d+)$")


def sampled(free: list[str], phi: np.ndarray) -> np.ndarray:
    count: dict[str, int] = {}
    for b in free:
        if m := SEG.match(b):
            count[m.group(1)] = max(count.get(m.group(1), 0), int(m.group(2)) + 1)
    keys = []
    for i, b in enumerate(free):
        m = SEG.match(b)
        if not m:
            keys.append((b, i))
            continue
        for r in (0.125, 0.375, 0.625, 0.875):
            if int(m.group(2)) == int(r * count[m.group(1)]):
                keys.append((f"{m.group(1)}@{r}", i))
    keys.sort()
    return phi[np.concatenate([np.arange(6 * i, 6 * i + 6) for _, i in keys])]


raw, rigid, shapes = {}, {}, {}
for k in args.ks:
    am = d.geometry(v[0], v[1], k).model
    e = eigen(am, sz, d.n_modes)
    raw[k] = e.frequencies_hz
    rigid[k] = np.sqrt(np.maximum(shear_rigid_eigenvalues(am, e.lam, e.phi), 0.0)) / (2 * math.pi)
    shapes[k] = sampled(am.free, e.phi)
    print(f"k = {k:4d} ({am.n_dof} DoF): f {' '.join(f'{x:.7f}' for x in raw[k])} Hz; shear-rigid "
          f"{' '.join(f'{x:.7f}' for x in rigid[k])} Hz", flush=True)
for a, b in zip(args.ks, args.ks[1:], strict=False):
    A, B = shapes[a], shapes[b]
    mac = (A.T @ B) ** 2 / np.outer(np.einsum("ij,ij->j", A, A), np.einsum("ij,ij->j", B, B))
    print(f"MAC k = {a} (rows) against k = {b} (columns): " + "; ".join(" ".join(f"{x:.3f}" for x in r) for r in mac))
for name, f in (("model", raw), ("shear-rigid", rigid)):
    for a, b, c in zip(args.ks, args.ks[1:], args.ks[2:], strict=False):
        r1, r2 = richardson(f[a], f[b], 2), richardson(f[b], f[c], 2)
        print(f"{name}, k = {a}, {b}, {c}: observed order {' '.join(f'{x:.3f}' for x in observed_order(f[a], f[b], f[c]))}; "
              f"R({a}, {b}) {' '.join(f'{x:.7f}' for x in r1)}, R({b}, {c}) {' '.join(f'{x:.7f}' for x in r2)} Hz; f1 estimate "
              f"{abs(r2[0] - r1[0]) / r1[0]:.2g} relative")
