"""Envelope of the ring measured from the linkage (tube surfaces included) and storage ratios.

Heights are the vertical extent of every tube's surface; diameters twice the
largest horizontal distance of any tube surface from the ring axis. Volumes are
regular N-gon prisms whose circumscribed circle is that diameter, as the
paper's Table 5 volumes are (Aamir et al., "Deployment Dynamics and Optimization of Novel Space Antenna
Deployable Mechanism": its Table 5 volumes equal the inscribed 12-gon's area times the height).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace

import numpy as np

from tsdtm_drake.model.mechanism import Mechanism, RingSpec


@dataclass
class Envelope:
    height: float
    diameter: float
    volume: float


@dataclass
class Storage:
    link_lengths_m: dict[str, float]
    stretched_length_m: float
    deployed_height_m: float
    stowed_height_m: float
    deployed_diameter_m: float
    stowed_diameter_m: float
    deployed_volume_m3: float
    stowed_volume_m3: float
    storage_ratio_diameter: float
    storage_ratio_height: float
    storage_ratio_volume: float
    deployed_angle_deg: float
    stowed_angle_deg: float
    stowed_scissor_angle_deg: float
    post_offset_m: float
    total_mass_kg: float

    def as_dict(self) -> dict:
        return asdict(self)


def _segments(mech: Mechanism, s: float):
    """(p0, p1, radius) for every tube of the ring, centred on the ring axis."""
    poses = mech.poses(s, anchor="centred")
    for name, b in mech.bodies.items():
        P = poses[name]
        if b.kind == "link":
            p0 = P.p
            p1 = P.p + P.R[:, 0] * b.length
        elif b.kind == "post":
            top = b.com[2] + b.length / 2
            p0, p1 = P.p + np.array([0, 0, top]), P.p + np.array([0, 0, top - b.length])
        else:
            p0 = P.p + np.array([0, 0, b.length / 2])
            p1 = P.p - np.array([0, 0, b.length / 2])
        yield p0, p1, b.radius


def envelope(mech: Mechanism, s: float) -> Envelope:
    return tubes_envelope(_segments(mech, s), mech.spec.ring_units)


def tubes_envelope(segments: Iterable[tuple[np.ndarray, np.ndarray, float]], n: int) -> Envelope:
    """Height, diameter and volume of a ring of n bays whose tubes are the (p0, p1, radius) segments about the ring
    axis z: every tube's surface; the volume the n-gon prism inscribed in the diameter."""
    zmin, zmax, rmax = math.inf, -math.inf, 0.0
    for p0, p1, r in segments:
        d = (p1 - p0) / np.linalg.norm(p1 - p0)
        ez = r * math.sqrt(max(0.0, 1 - d[2] ** 2))
        zmin = min(zmin, p0[2] - ez, p1[2] - ez)
        zmax = max(zmax, p0[2] + ez, p1[2] + ez)
        for p in (p0, p1):
            rho = math.hypot(p[0], p[1])
            rhat = np.array([p[0], p[1], 0.0]) / rho if rho > 0 else np.zeros(3)
            rmax = max(rmax, rho + r * math.sqrt(max(0.0, 1 - float(d @ rhat) ** 2)))
    height = zmax - zmin
    diameter = 2 * rmax
    area = 0.5 * n * (diameter / 2) ** 2 * math.sin(2 * math.pi / n)
    return Envelope(height, diameter, area * height)


def storage(spec: RingSpec) -> Storage:
    """Stowed/deployed envelope and storage ratios of the ring (a single unit is measured in its ring)."""
    ring_spec = spec if spec.units >= 3 else replace(spec, units=spec.ring_units)
    mech = Mechanism(ring_spec)
    dep = envelope(mech, 1.0)
    sto = envelope(mech, 0.0)
    unit = mech.unit
    return Storage(
        link_lengths_m={k: unit.link_lengths[k] for k in unit.active_links},
        stretched_length_m=mech.chord_of(mech.ref),
        deployed_height_m=dep.height,
        stowed_height_m=sto.height,
        deployed_diameter_m=dep.diameter,
        stowed_diameter_m=sto.diameter,
        deployed_volume_m3=dep.volume,
        stowed_volume_m3=sto.volume,
        storage_ratio_diameter=dep.diameter / sto.diameter,
        storage_ratio_height=dep.height / sto.height,
        storage_ratio_volume=dep.volume / sto.volume,
        deployed_angle_deg=(math.degrees(unit.fold_angle(mech.ref)) if all(k in unit.active_links for k in unit.topo.fold_angle["links"])
                            else spec.deployed_angle_deg),
        stowed_angle_deg=spec.stowed_angle_deg,
        stowed_scissor_angle_deg=math.degrees(unit.stowed_theta),
        post_offset_m=unit.post_offset,
        total_mass_kg=Mechanism(spec).total_mass,
    )
