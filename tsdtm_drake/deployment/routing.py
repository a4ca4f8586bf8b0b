"""The deployment cables' routing from each unit back to the winch at post 0: which guides a cable passes and how far it
turns at each (data/reliability.json `routing`).

Unit i spans posts i and i + 1 (mod N, Mechanism.post_of); its cable leaves the unit at its path's last point (the
bottom chord hinge F of the TSDTM) through an exit guide on that point's body, turning from its last run into the
ring's chord direction, and runs along the ring to the winch at post `winch_post`, through one guide at every post it
passes. It goes the way with fewer guides: down through posts i, i - 1, ..., 1 (i guides) or up through posts
i + 1, ..., N - 1 (N - 1 - i guides); on a tie (N odd, the unit opposite the winch) the rule's `tie` way. At a post
guide the cable turns by the angle between the chord directions of the two units the post joins (the polygon's
exterior angle 2 pi / N); the exit guide's turn is the angle between the cable's last run and its exit direction,
taken from the geometry at every step (pi / 2 on the TSDTM, whose E-O-F run is normal to the chord). The drum takes
the cable straight from its last post (no guide at the winch). The routing's length stays the data's constant
`cable.routing_length` (it adds compliance only) and its guides' reactions are not applied to the posts: the routing
is a conduit beside the structure, which only its friction reaches (deployment/friction.py).

The guides of a ring, in order: the exit guide of each unit (guide k of unit k), then the post guides that some cable
passes, in post order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tsdtm_drake.errors import InputError


@dataclass(frozen=True)
class Guide:
    kind: str  # "exit" (on unit `index`'s last path point) or "post" (at post `index`)
    index: int

    @property
    def name(self) -> str:
        return f"{self.kind} {self.index}"


@dataclass(frozen=True)
class CableRouting:
    """One cable's guides from its unit to the winch: guide indices (into the ring's guide list), the first the exit
    guide; the fixed turn at each post guide (rad; the exit guide's turn is the geometry's, nan here); the exit
    direction (world, unit vector) and the way ("down" or "up")."""

    guides: tuple[int, ...]
    turns: tuple[float, ...]
    exit_direction: tuple[float, float, float]
    way: str

    def fixed_wrap(self, guide_mu: np.ndarray) -> float:
        """sum over the post guides of mu_g theta_g (the exit guide's term is the geometry's)."""
        return float(sum(guide_mu[g] * t for g, t in zip(self.guides[1:], self.turns[1:], strict=True)))


def _posts_passed(i: int, n: int, way: str) -> list[int]:
    return list(range(i, 0, -1)) if way == "down" else list(range(i + 1, n))


def cable_way(i: int, n: int, tie: str) -> str:
    """The way unit i's cable runs to the winch at post 0: the one through fewer posts, `tie` on a tie."""
    down, up = i, n - 1 - i
    return tie if down == up else ("down" if down < up else "up")


def _checked(rule: dict) -> str:
    if int(rule["winch_post"]) != 0:
        raise InputError("reliability.json:routing.winch_post", "the winch is at post 0 (deployment.json winch)")
    if rule["way"] != "shorter":
        raise InputError("reliability.json:routing.way", f"only 'shorter' is modelled, got {rule['way']!r}")
    if rule["tie"] not in ("down", "up"):
        raise InputError("reliability.json:routing.tie", f"must be 'down' or 'up', got {rule['tie']!r}")
    return rule["tie"]


def ring_guides(n: int, rule: dict) -> tuple[Guide, ...]:
    """The guides of an n-unit ring (each unit's exit guide, then the post guides some cable passes, in post order)."""
    tie = _checked(rule)
    used = sorted({j for i in range(n) for j in _posts_passed(i, n, cable_way(i, n, tie))})
    return tuple([Guide("exit", i) for i in range(n)] + [Guide("post", j) for j in used])


def ring_routing(frames: list[np.ndarray], rule: dict) -> tuple[tuple[Guide, ...], tuple[CableRouting, ...]]:
    """The ring's guides and each unit's cable routing, from the units' frames (the rotation of unit i's frame, columns
    e1 chord, e2, e3 up: Mechanism.unit_frame) and the routing rule (data/reliability.json `routing`)."""
    n = len(frames)
    guides = ring_guides(n, rule)
    slot = {g.index: k for k, g in enumerate(guides) if g.kind == "post"}
    chord = [np.asarray(R, dtype=float)[:, 0] for R in frames]
    routes = []
    for i in range(n):
        way = cable_way(i, n, rule["tie"])
        posts = _posts_passed(i, n, way)
        turns = [math.nan]
        for j in posts:  # post j joins unit j - 1 (its right post) and unit j (its left post)
            turns.append(math.acos(float(np.clip(chord[j - 1] @ chord[j], -1.0, 1.0))))
        out = -chord[i] if way == "down" else chord[i]
        routes.append(CableRouting(tuple([i] + [slot[j] for j in posts]), tuple(turns), tuple(float(x) for x in out), way))
    return guides, tuple(routes)


def exit_turn(last_run: np.ndarray, exit_direction: np.ndarray) -> float:
    """The exit guide's turn: the angle between the cable's last run (unit vector, towards the winch end) and its exit
    direction."""
    return math.acos(max(-1.0, min(1.0, float(np.dot(last_run, exit_direction)))))
