"""The points of a unit's cable path, from its topology's `cable.path`.

An entry is a node name (the point of the first link listing it) or an object {"node", "link", "beyond_m"}: the point
of `link` at `node`, moved `beyond_m` metres further along the link's line (from its first node through `node`), e.g.
a telescoping strut's rod end that runs past the slide node by its bearing overlap. Node entries keep the closure's
node positions and rates; a link point is posed by the link's (x, y, psi) and its exact rate."""

from __future__ import annotations

import math

import numpy as np

from tsdtm_drake.model.linkage import UnitConfig, UnitRates
from tsdtm_drake.model.mechanism import Mechanism


def _rot(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


def link_point(mech: Mechanism, entry: dict) -> tuple[str, np.ndarray]:
    """(link, point in the link's frame, unit plane) of an object entry."""
    link, node = entry["link"], entry["node"]
    loc = mech.unit.local_nodes[link]
    origin = loc[mech.unit.topo["links"][link]["nodes"][0]]
    d = loc[node] - origin
    return link, loc[node] + float(entry.get("beyond_m", 0.0)) * d / np.linalg.norm(d)


def _path(mech: Mechanism, node, link) -> list[np.ndarray]:
    """The path's entries mapped one by one: a node name by `node(name)`, an object entry by `link(link, point)`."""
    out = []
    for e in mech.unit.topo["cable"]["path"]:
        out.append(node(e) if isinstance(e, str) else link(*link_point(mech, e)))
    return out


def path_positions(mech: Mechanism, cfg: UnitConfig) -> list[np.ndarray]:
    """The path's points in the unit plane at a closed-loop configuration."""
    def at(k: str, p: np.ndarray) -> np.ndarray:
        x, y, psi = cfg.poses[k]
        return np.array([x, y]) + _rot(psi) @ p

    return _path(mech, cfg.nodes.__getitem__, at)


def path_rates(mech: Mechanism, cfg: UnitConfig, rates: UnitRates) -> list[np.ndarray]:
    """d/dtheta of each path point (exact: the closure's node and pose rates)."""
    def rate(k: str, p: np.ndarray) -> np.ndarray:
        return rates.poses[k][:2] + _rot(cfg.poses[k][2] + math.pi / 2) @ p * rates.poses[k][2]

    return _path(mech, rates.nodes.__getitem__, rate)


def body_points(mech: Mechanism, i: int) -> list[tuple[str, np.ndarray]]:
    """Unit i's path points as (body, point in the body frame), for the rope's route."""
    return _path(mech, lambda n: mech.node_point(i, n), lambda k, p: (mech.link_body(i, k), np.r_[p, 0.0]))
