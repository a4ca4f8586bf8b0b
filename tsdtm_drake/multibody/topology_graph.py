"""Spanning tree or forest of a mechanism: which pins become tree joints and which become loop closures.

Two decompositions (``TREES``):
- ``single``: one tree, breadth-first from the base post (welded to the world);
- ``forest``: one tree per post. The base post is welded, every other post roots a floating
  tree; each post's collars hang from it by their slides, and each link joins the tree of the
  post it is fewest hinges from (ties go to its unit's left post), so the cuts fall between links
  inside the units. SAP treats each tree as a block, so a closure couples two small trees instead
  of filling a dense row over the whole ring (measured: 2.5x to 11x cheaper per step for 12 to 48
  units). Cutting at the posts and collars instead (one tree per unit) lets the units drift out of
  step as the ring grows, so that decomposition is not offered. A pin that carries a synchronising gear (the
  topology's `couplers`) is kept a tree joint: the links on it share one tree (the single ring's bay then hangs
  from its left post and is cut at its right post's pins).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from tsdtm_drake.model.mechanism import Mechanism, Pin


@dataclass(frozen=True)
class TreeJoint:
    pin: Pin
    parent: str
    child: str


@dataclass(frozen=True)
class Closure:
    pin: Pin
    body_a: str
    body_b: str


TREES = ("forest", "single")


@dataclass(frozen=True)
class SpanningTree:
    joints: list[TreeJoint]
    closures: list[Closure]
    floating: tuple[str, ...] = ()  # roots of floating trees (no inboard joint in the SDF)
    kind: str = "single"

    def root_of(self) -> dict[str, str]:
        """The root body of each body's tree."""
        parent = {j.child: j.parent for j in self.joints}
        out = {}
        for b in set(parent) | set(parent.values()):
            r = b
            while r in parent:
                r = parent[r]
            out[b] = r
        return out


def _find(group: dict[str, str], b: str) -> str:
    while group[b] != b:
        b = group[b]
    return b


def _edges(mech: Mechanism) -> dict[str, list[tuple[Pin, str]]]:
    edges: dict[str, list[tuple[Pin, str]]] = {}
    for pin in mech.pins:
        for a in pin.bodies:
            for b in pin.bodies:
                if a != b:
                    edges.setdefault(a, []).append((pin, b))
    return edges


def _grow(mech: Mechanism, edges, roots: list[str], allowed) -> list[TreeJoint]:
    """Breadth-first trees from the roots over bodies `allowed(root, body)`; a collar (or a telescoping strut's rod) is only
    ever reached by its slide."""
    visited = set(roots)
    joints: list[TreeJoint] = []
    sliders = {p.bodies[1] for p in mech.pins if p.kind == "prismatic"}  # collars, a telescoping strut's rod
    for root in roots:
        queue = deque([root])
        while queue:
            body = queue.popleft()
            # slides first, so that a post's collar hangs from the post
            for pin, other in sorted(edges.get(body, []), key=lambda e: e[0].kind != "prismatic"):
                if other in visited or not allowed(root, other):
                    continue
                if other in sliders and pin.kind != "prismatic":
                    continue
                visited.add(other)
                joints.append(TreeJoint(pin, body, other))
                queue.append(other)
    missing = set(mech.bodies) - visited
    if missing:
        raise ValueError(f"mechanism is not connected: {sorted(missing)[:5]}")
    return joints


def _closures(mech: Mechanism, joints: list[TreeJoint]) -> list[Closure]:
    """Within each pin, connect the groups of bodies that tree joints have not already joined."""
    closures: list[Closure] = []
    in_tree: dict[str, list[TreeJoint]] = {}
    for j in joints:
        in_tree.setdefault(j.pin.name, []).append(j)
    for pin in mech.pins:
        group = {b: b for b in pin.bodies}
        for j in in_tree.get(pin.name, []):
            group[_find(group, j.parent)] = _find(group, j.child)
        for b in pin.bodies[1:]:
            ra, rb = _find(group, pin.bodies[0]), _find(group, b)
            if ra != rb:
                if pin.kind != "revolute":
                    raise ValueError(f"cannot close a {pin.kind} loop at {pin.name}")
                closures.append(Closure(pin, pin.bodies[0], b))
                group[rb] = ra
    return closures


def spanning_tree(mech: Mechanism) -> SpanningTree:
    """Breadth-first tree from the base post; a collar (or a telescoping strut's rod) is only ever reached by its slide."""
    edges = _edges(mech)
    joints = _grow(mech, edges, [mech.base_body], lambda root, body: True)
    return SpanningTree(joints, _closures(mech, joints), (), "single")


def post_distances(mech: Mechanism) -> dict[str, dict[str, int]]:
    """Hinges from each post to the links, its collars counting as the post; paths never pass another post or collar."""
    edges = _edges(mech)
    out: dict[str, dict[str, int]] = {}
    for post in (n for n, b in mech.bodies.items() if b.kind == "post"):
        dist = {post: 0}
        queue = deque([post])
        while queue:  # 0-1 breadth-first: a slide costs no hinge
            body = queue.popleft()
            for pin, other in edges.get(body, []):
                if other in dist:
                    continue
                if pin.kind == "prismatic" and body == post:
                    dist[other] = 0
                    queue.appendleft(other)
                elif pin.kind == "revolute" and mech.bodies[other].kind == "link":
                    dist[other] = dist[body] + 1
                    queue.append(other)
        out[post] = dist
    return out


def _keep_coupled_pins_in_one_tree(mech: Mechanism, owner: dict[str, str], dist: dict[str, dict[str, int]]) -> None:
    """A pin named in the topology's `couplers` (a synchronising gear, multibody/couplers.py) must be a tree joint, so
    the links on it join one tree: the tree of the member nearest its post (ties to the unit's left post). A topology
    without couplers is untouched."""
    nodes = {n for c in mech.unit.topo.get("couplers", []) for n in c["pins"]}
    for pin in mech.pins:
        if pin.node not in nodes:
            continue
        links = [b for b in pin.bodies if mech.bodies[b].kind == "link"]
        if len({owner[b] for b in links}) < 2:
            continue
        left = f"post{mech.post_of(pin.unit, 'left'):02d}"
        best = owner[min(links, key=lambda b, left=left: (dist[owner[b]].get(b, 10**9), owner[b] != left))]
        for b in links:
            owner[b] = best


def spanning_forest(mech: Mechanism) -> SpanningTree:
    """One tree per post: the base post welded, the others floating; each link joins its nearest post's tree."""
    edges = _edges(mech)
    dist = post_distances(mech)
    posts = [n for n, b in mech.bodies.items() if b.kind == "post"]
    owner: dict[str, str] = {}
    for name, b in mech.bodies.items():
        if b.kind == "post":
            owner[name] = name
        elif b.kind == "collar":
            owner[name] = next(p for p in posts if dist[p].get(name) == 0)
        else:
            left = f"post{mech.post_of(b.unit, 'left'):02d}"
            right = f"post{mech.post_of(b.unit, 'right'):02d}"
            dl, dr = dist[left].get(name, 10**9), dist[right].get(name, 10**9)
            owner[name] = left if dl <= dr else right
    _keep_coupled_pins_in_one_tree(mech, owner, dist)
    for pin in mech.pins:  # a telescoping strut's rod hangs from its sleeve's tree
        if pin.kind == "prismatic" and mech.bodies[pin.bodies[0]].kind == "link":
            owner[pin.bodies[1]] = owner[pin.bodies[0]]
    roots = [mech.base_body] + [p for p in posts if p != mech.base_body]
    joints = _grow(mech, edges, roots, lambda root, body: owner[body] == root)
    floating = tuple(roots[1:])
    return SpanningTree(joints, _closures(mech, joints), floating, "forest")


def decompose(mech: Mechanism, tree: str = "forest") -> SpanningTree:
    """The tree decomposition by name (``TREES``)."""
    if tree == "forest":
        return spanning_forest(mech)
    if tree == "single":
        return spanning_tree(mech)
    raise ValueError(f"unknown tree decomposition '{tree}' (known: {', '.join(TREES)})")
