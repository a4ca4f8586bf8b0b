"""The reference models in models/generated are what the generator produces today."""

import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.sdf import DECIMALS, SIGNIFICANT, _frame_z_along, generate_sdf, tree_for

GEN = Path(__file__).resolve().parent.parent / "models" / "generated"
NUM = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
POSE = re.compile(r"<pose(?: relative_to=\"[^\"]*\")?>([^<]*)</pose>")
# The text is written on a grid (tsdtm_drake.multibody.sdf): another machine's last-bit noise can at most move a number
# across one cell boundary, so a length or angle differs by <= one cell and a rotation (three angles composed) by <= three.
CELL = 10.0 ** -DECIMALS
RELATIVE = 10.0 ** (1 - SIGNIFICANT)  # one unit in the last written significant digit


def _split(text: str):
    """The text with every number replaced by '#', the poses as (p, R), and the other numbers."""
    poses = [np.array([float(x) for x in m.split()]) for m in POSE.findall(text)]
    rest = POSE.sub("<pose/>", text)
    return NUM.sub("#", rest), poses, [float(x) for x in NUM.findall(rest)]


def rotation_angle(ra: np.ndarray, rb: np.ndarray) -> float:
    """The angle of R_a^T R_b, from |R_a - R_b|_F = 2 sqrt(2) sin(angle / 2), which keeps its digits near zero
    (arccos of the trace reads anything below ~2e-8 rad as 0)."""
    return float(2 * np.arcsin(min(1.0, np.linalg.norm(np.asarray(ra) - np.asarray(rb)) / (2 * np.sqrt(2)))))


def rpy_matrix(rpy) -> np.ndarray:
    return RotationMatrix(RollPitchYaw(rpy)).matrix()


@pytest.mark.parametrize("variant,closure", [("with-links", "constraint"), ("without-links", "constraint"),
                                             ("with-links", "bushing")])
def test_reference_model_matches_generator(variant, closure):
    stored = (GEN / f"tsdtm_25m_12u_{variant}_{closure}.sdf").read_text()
    fresh = generate_sdf(Mechanism(RingSpec(variant=variant)), closure)
    s_shape, s_poses, s_nums = _split(stored)
    f_shape, f_poses, f_nums = _split(fresh)
    assert s_shape == f_shape
    assert len(s_poses) == len(f_poses) and len(s_nums) == len(f_nums)
    for a, b in zip(s_poses, f_poses, strict=True):
        assert np.max(np.abs(a[:3] - b[:3])) <= CELL * (1 + 1e-3)
        assert rotation_angle(rpy_matrix(a[3:]), rpy_matrix(b[3:])) <= 3 * CELL * (1 + 1e-3)
    for a, b in zip(s_nums, f_nums, strict=True):
        assert abs(a - b) <= max(CELL, RELATIVE * abs(a)) * (1 + 1e-3)


def test_bushing_frames_do_not_turn_with_rounding_noise():
    """A hinge axis along a body's z comes out of the pose algebra as (+-1e-17, +-1e-17, 1): an exact tie between
    its two small components. The bushing frame built on it must move by noise only, not flip by pi/2 (the
    smallest-component rule of RotationMatrix.MakeFromOneVector did, between BLAS kernels)."""
    mech = Mechanism(RingSpec())
    ref = mech.poses(1.0)
    rng = np.random.default_rng(7)
    checked = 0
    for c in tree_for(mech, "bushing", None).closures:
        for body in (c.body_a, c.body_b):
            n = ref[body].R.T @ c.pin.axis
            base = _frame_z_along(n)
            for _ in range(4):
                noisy = n + 4 * np.finfo(float).eps * rng.standard_normal(3)
                r = _frame_z_along(noisy)
                # a rotation that depends smoothly on its axis moves by ~ the axis noise (~1e-15), never by pi/2
                assert rotation_angle(base, r) < 1e-14
            checked += 1
    assert checked == 2 * len(tree_for(mech, "bushing", None).closures)


# ---- typed, immutable configuration ---------------------------------------------------------
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402

import numpy as np  # noqa: E402

from tsdtm_drake.config import data_root, load_catalog, load_deployment, load_topology, paper_values, thaw  # noqa: E402
from tsdtm_drake.errors import InputError  # noqa: E402
from tsdtm_drake.model.mechanism import BodyKey, frame_from_axis  # noqa: E402


def test_mutating_what_a_caller_received_cannot_change_a_later_mechanism():
    before = Mechanism(RingSpec(units=3))
    topo, pv, cat = load_topology("tsdtm"), paper_values(), load_catalog()
    attempts = [lambda: topo["links"]["L1"].__setitem__("nodes", ["C", "A"]), lambda: topo.links.pop("L4"),
                lambda: topo["posts"].update(offset_ratio=0.2), lambda: pv["table1_link_lengths_m"].clear(),
                lambda: cat.materials.__setitem__("M55J/954-6", None), lambda: topo["cable"]["path"].append("X"),
                lambda: setattr(cat.defaults, "hinge_mass", 9.0), lambda: setattr(before.spec, "aperture", 1.0)]
    for attempt in attempts:
        with pytest.raises((TypeError, AttributeError, dataclasses.FrozenInstanceError)):
            attempt()
    ref = before.poses(1.0)
    with pytest.raises(ValueError):
        ref[before.base_body].p[0] = 1.0  # the shared deployed reference is read-only
    load_deployment()["simulation"]["speed_m_s"] = -1.0  # a plain dict, but the caller's own copy
    assert load_deployment()["simulation"]["speed_m_s"] > 0
    mutable = thaw(topo["links"])
    mutable["L1"]["nodes"].append("X")
    after = Mechanism(RingSpec(units=3))
    assert after.total_mass == before.total_mass and after.unit.link_lengths == before.unit.link_lengths
    assert set(after.bodies) == set(before.bodies)


def test_a_design_is_one_value_object():
    a = RingSpec(units=3, material="M55J/954-6", section="cfrp_tube_40x1.5")
    cat = load_catalog()
    b = RingSpec(units=3, material=cat.material("m55j/954-6"), section=cat.section("cfrp_tube_40x1.5"))
    assert a == b and hash(a) == hash(b)
    c = dataclasses.replace(a, aperture=13.0)
    assert c.aperture == 13.0 and c.chord == pytest.approx(13.0 * math.sin(math.pi / 3), rel=1e-15) and a.aperture == 25.0
    assert RingSpec.from_degrees(50.0, 12.54) == RingSpec()  # SI inside: the data's degrees become radians once
    assert RingSpec().deployed_angle == pytest.approx(math.radians(50.0), rel=1e-15)
    with pytest.raises(InputError) as e:
        dataclasses.replace(a, units=2)
    assert e.value.parameter == "units"


def test_validation_blames_the_first_bad_parameter_in_declaration_order():
    for kw, param in (({"deployed_angle": 0.0}, "deployed-angle"), ({"stowed_angle": math.radians(60)}, "stowed-angle"),
                      ({"aperture": 1e300, "deployed_angle": 0.0}, "aperture"), ({"hinge_mass": -1.0}, "hinge-mass"),
                      ({"post_offset_ratio": 0.5}, "post-offset-ratio"), ({"collars": "glued"}, "collars")):
        with pytest.raises(InputError) as e:
            RingSpec(**kw)
        assert e.value.parameter == param, kw


def test_another_data_folder_is_passed_in_explicitly(tmp_path):
    """A copied, edited data folder changes the designs built from it, and nothing else."""
    folder = tmp_path / "data"
    shutil.copytree(str(data_root()), folder)
    d = json.loads((folder / "defaults.json").read_text())
    d["hinge_mass_kg"] += 0.1
    (folder / "defaults.json").write_text(json.dumps(d))
    mine = load_catalog(folder)
    heavier = Mechanism(RingSpec.from_catalog(mine, units=3))
    default = Mechanism(RingSpec(units=3))
    nodes = len(default.unit.active_nodes)
    assert heavier.total_mass - default.total_mass == pytest.approx(3 * nodes * 0.1, rel=1e-9)
    assert load_catalog().defaults.hinge_mass == pytest.approx(d["hinge_mass_kg"] - 0.1)


def test_body_keys_name_every_body_once(ring_mech):
    keys = {name: b.key for name, b in ring_mech.bodies.items()}
    assert all(k.name == name and ring_mech.key_of(name) == k for name, k in keys.items())
    assert len(set(keys.values())) == len(keys)
    # the turn of a sector maps bodies onto bodies: the ring's cyclic symmetry in names
    assert {k.turned(5, 12) for k in keys.values()} == set(keys.values())
    assert BodyKey("link", 3, "L4").name == "u03_L4" and BodyKey("collar", 7, "a").name == "collar07a"


def test_frame_from_axis_is_a_rotation_that_turns_with_the_ring():
    rng = np.random.default_rng(1)
    for v in [*rng.normal(size=(50, 3)), np.array([0.0, 0.0, 1.0]), np.array([0.1, 0.0, -0.99])]:
        for i in range(3):
            r = frame_from_axis(v, i)
            assert np.allclose(r.T @ r, np.eye(3), atol=1e-14) and np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
            assert np.allclose(r[:, i], v / np.linalg.norm(v), atol=1e-15)
            a = rng.uniform(0, 2 * math.pi)
            rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            if abs(v[2]) / np.linalg.norm(v) < 0.9:
                assert np.allclose(frame_from_axis(rz @ v, i), rz @ r, atol=1e-13)
