"""Synchronising gears between two pins of a unit, from its topology's `couplers`: each entry {"pins": [n0, n1],
"gear_ratio": r, "offset": o} holds q1 = r q0 + o between the plant's single-dof joints at the two pins of every unit,
as a SAP coupler constraint (MultibodyPlant.AddCouplerConstraint; discrete SAP plants only). Both joints must be tree
joints. A topology without `couplers` adds none."""

from __future__ import annotations

import numpy as np

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism


def pin_joint(plant, mech: Mechanism, i: int, node: str):
    """The plant's tree joint at unit i's pin `node` (the joint whose parent and child both sit on the pin)."""
    pin = next((p for p in mech.pins if p.unit == i and p.node == node), None)
    if pin is None:
        raise InputError("couplers", f"unit {i} has no pin at node {node!r}")
    bodies = set(pin.bodies)
    for k in range(plant.num_joints()):
        j = plant.get_joint(_joint_index(k))
        if j.num_velocities() == 1 and {j.parent_body().name(), j.child_body().name()} <= bodies:
            return j
    raise InputError("couplers", f"the pin {pin.name} is cut from the kinematic tree (a closure), so no coupler can act on it")


def _joint_index(k: int):
    from pydrake.multibody.tree import JointIndex

    return JointIndex(k)


def couplings(mech: Mechanism) -> list[dict]:
    return list(mech.unit.topo.get("couplers", []))


def add_couplers(plant, mech: Mechanism) -> list:
    """A coupler constraint per unit and `couplers` entry (before Finalize); their constraint ids."""
    ids = []
    for i in range(mech.n_units):
        for c in couplings(mech):
            j0, j1 = (pin_joint(plant, mech, i, n) for n in c["pins"])
            ids.append(plant.AddCouplerConstraint(j0, j1, float(c["gear_ratio"]), float(c.get("offset", 0.0))))
    return ids


def coupler_rows(plant, mech: Mechanism) -> np.ndarray:
    """The couplers' velocity rows v1 - r v0 (one per constraint), for the mobility with the synchronisers."""
    rows = []
    for i in range(mech.n_units):
        for c in couplings(mech):
            j0, j1 = (pin_joint(plant, mech, i, n) for n in c["pins"])
            row = np.zeros(plant.num_velocities())
            row[j1.velocity_start()] += 1.0
            row[j0.velocity_start()] -= float(c["gear_ratio"])
            rows.append(row)
    return np.array(rows).reshape(-1, plant.num_velocities())
