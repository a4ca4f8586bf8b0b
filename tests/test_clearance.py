"""Hinge-position error from pin clearance (issue 21 §1): the perturbed unit's least-squares closure, its first-order
effect against the closure's exact error Jacobian, the sampled offsets' distribution and the sample's rebuilt geometry."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace

import numpy as np
import pytest

from tsdtm_drake.config import load_reliability
from tsdtm_drake.model.linkage import CLOSURE_TOL, LS_GRAD_TOL, UnitLinkage
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.geometry import clearance_covariates, lug_count, sample_mechanism, sample_pin_errors, split_offsets
from tsdtm_drake.reliability.inputs import LUG_COVARIATES, draw_sample, input_names, sensitivity_names

SPEC = RingSpec()  # the 25 m, 12-unit default design


@pytest.fixture(scope="module")
def nominal() -> UnitLinkage:
    return UnitLinkage(SPEC.unit_spec)


def _perturbed(unit: UnitLinkage, offsets: np.ndarray) -> UnitLinkage:
    return UnitLinkage(replace(unit.spec, pin_errors=tuple((k, n, float(a), float(b)) for (k, n), (a, b) in zip(unit.lugs(), offsets, strict=True))))


def _offsets(unit: UnitLinkage, seed: int, scale: float) -> np.ndarray:
    return scale * np.random.default_rng(seed).uniform(-1.0, 1.0, (len(unit.lugs()), 2))


def _same(a, b) -> bool:
    return all(np.array_equal(a.poses[k], b.poses[k]) for k in a.poses) and all(np.array_equal(a.nodes[n], b.nodes[n]) for n in a.nodes) \
        and a.poses.keys() == b.poses.keys() and a.nodes.keys() == b.nodes.keys()


def test_zero_pin_errors_reproduce_the_nominal_closure_to_the_bit(nominal):
    """Zero offsets on every lug take the least-squares path (pin_errors is not empty) and give the nominal poses, nodes,
    stroke and ring poses bit for bit."""
    zero = _perturbed(nominal, np.zeros((len(nominal.lugs()), 2)))
    assert zero.spec.pin_errors and zero.nominal is not zero
    assert zero.stowed_theta == nominal.stowed_theta
    for s in (0.0, 0.3, 0.5, 1.0):
        assert _same(zero.config(s), nominal.config(s))
    a, b = Mechanism(replace(SPEC, units=1, ring_units=12)), Mechanism(replace(SPEC, units=1, ring_units=12, pin_errors=zero.spec.pin_errors))
    for s in (0.0, 1.0):
        pa, pb = a.poses(s), b.poses(s)
        assert all(np.array_equal(pa[k].R, pb[k].R) and np.array_equal(pa[k].p, pb[k].p) for k in pa)
    assert all(np.array_equal(a._local_points[k], b._local_points[k]) for k in a._local_points)


def test_a_change_of_link_frames_closes_exactly(nominal):
    """The same offset on every lug of a link is only a shift of that link's frame: the perturbed unit still closes to the
    solver's tolerance, and each link's origin moves by -R(psi) e (two methods: the solve and the rigid-body shift)."""
    rng = np.random.default_rng(4)
    shift = {k: 1e-5 * rng.uniform(-1, 1, 2) for k in nominal.closure_links}
    moved = UnitLinkage(replace(nominal.spec, pin_errors=tuple((k, n, *shift[k]) for k, link in nominal.closure_links.items()
                                                               for n in link["nodes"])))
    th = nominal.theta_at(0.5)
    a, b = nominal.solve(th), moved.solve(th)
    assert b.residual < CLOSURE_TOL
    for k, e in shift.items():
        R = np.array([[math.cos(a.poses[k][2]), -math.sin(a.poses[k][2])], [math.sin(a.poses[k][2]), math.cos(a.poses[k][2])]])
        # the Newton solve converges to 1e-11 m on pins; the frames' origins follow to that level
        assert np.max(np.abs(b.poses[k][:2] - (a.poses[k][:2] - R @ e))) < 1e-10
        assert abs(b.poses[k][2] - a.poses[k][2]) < 1e-10


def test_a_perturbed_unit_closes_at_its_least_squares_floor(nominal):
    """Random offsets of 10 um: the over-constrained loops (46 pin rows on 42 pose unknowns) cannot close, and the solve
    stops at the least-squares pose: gradient J^T r below LS_GRAD_TOL, a residual of the offsets' size, and no nearby
    pose with a smaller |r|^2."""
    unit = _perturbed(nominal, _offsets(nominal, 1, 1e-5))
    for s in (0.0, 0.5):
        th = unit.theta_at(s)
        cfg = unit.solve(th)
        z = unit._pose_vector(cfg, unit.closure_links)
        r, jac = unit._residual(z, th, unit.closure_links)
        assert np.max(np.abs(jac.T @ r)) < LS_GRAD_TOL
        assert 1e-7 < cfg.residual < 3e-5  # measured 7.4e-6 (stowed), 6.1e-6 (half): the offsets' size
        cost = float(r @ r)
        rng = np.random.default_rng(2)
        for _ in range(20):
            dz = 1e-7 * rng.standard_normal(z.size)
            r1, _ = unit._residual(z + dz, th, unit.closure_links)
            assert float(r1 @ r1) > cost
    # its own stroke: the stowed fold reached at a scissor angle um-close to the nominal one (brentq's xtol 1e-13 rad)
    st = unit.stowed_theta
    assert st != nominal.stowed_theta and abs(st - nominal.stowed_theta) < 1e-4
    assert unit.fold_angle(unit.solve(st, unit.full_closure_links)) == pytest.approx(math.pi - unit.spec.stowed_angle, abs=1e-11)


def test_the_first_order_effect_on_the_chord_matches_the_closure_error_jacobian(nominal):
    """The unit's chord at half stroke (post pin to post pin plus the lug offsets) from the solved perturbed closure
    against the linear prediction from the exact dz/de (UnitLinkage.error_rates): the difference is second order, a
    quarter when the offsets halve."""
    th = nominal.theta_at(0.5)
    cfg = nominal.solve(th)
    lugs, dz = nominal.error_rates(cfg)
    names = list(nominal.closure_links)
    posts = nominal.topo.posts
    e0 = _offsets(nominal, 3, 1e-5)

    def node_grad(node: str) -> np.ndarray:
        """d(node position)/d(offsets), the node taken on the first link listing it (as solve's nodes)."""
        k = next(k for k in names if node in nominal.closure_links[k]["nodes"])
        i = 3 * names.index(k)
        psi = cfg.poses[k][2]
        p = nominal.local_nodes[k][node]
        dR = np.array([[-math.sin(psi), -math.cos(psi)], [math.cos(psi), -math.sin(psi)]]) @ p
        g = dz[i : i + 2] + np.outer(dR, dz[i + 2])
        if (k, node) in lugs:
            j = lugs.index((k, node))
            g[:, 2 * j : 2 * j + 2] += np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
        return g

    grad = node_grad(posts["right"]["pin"])[0] - node_grad(posts["left"]["pin"])[0]

    def chord(c) -> float:
        return float(c.nodes[posts["right"]["pin"]][0] - c.nodes[posts["left"]["pin"]][0])

    errs = []
    for scale in (1.0, 0.5):
        e = scale * e0
        d = chord(_perturbed(nominal, e).solve(th)) - chord(cfg)
        pred = float(grad @ e.ravel())
        assert abs(pred) > 1e-6  # a first-order effect of the offsets' size (measured -1.85e-5 m)
        errs.append(abs(d - pred))
    # second order: |d - pred| ~ |e|^2 / L (measured 4.0e-10 m against the first order's 1.85e-5 m); halving e quarters it
    # (measured 4.00); the solve's round-off, ~1e-15 m, is far below both
    assert errs[0] < 1e-4 * abs(float(grad @ e0.ravel()))
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)


def test_the_sampled_offsets_have_the_data_moments():
    """Offsets uniform over the disc of radius c / 2, c uniform over the fit's clearance range: mean 0, E[x^2] = E[y^2] =
    E[c^2] / 16 and E[|e|] = E[c] / 3, over 400 samples x 38 lugs, within 5 standard errors."""
    spec = load_reliability()["inputs"]["pin_offset_m"]
    lo, hi = spec["clearance_low_m"], spec["clearance_high_m"]
    n_lugs = lug_count(SPEC)
    assert n_lugs == 38
    xs = np.array([np.column_stack([s.values("pin_offset_x_m"), s.values("pin_offset_y_m")])
                   for s in (draw_sample(11, i, 2, 1, n_lugs=n_lugs) for i in range(400))]).reshape(-1, 2)
    r = np.linalg.norm(xs, axis=1)
    assert np.all(r <= 0.5 * hi)
    n = xs.shape[0]
    ec2 = (lo * lo + lo * hi + hi * hi) / 3.0
    for col in xs.T:
        assert abs(col.mean()) < 5 * col.std() / math.sqrt(n)
        assert abs(np.mean(col**2) - ec2 / 16) < 5 * np.std(col**2) / math.sqrt(n)
    assert abs(r.mean() - (lo + hi) / 6) < 5 * r.std() / math.sqrt(n)
    # the no-scatter sample is the nominal geometry
    assert not any(draw_sample(11, 0, 2, 1, scatter=False, n_lugs=n_lugs).values("pin_offset_x_m"))


def test_the_offsets_leave_the_other_inputs_and_the_columns_name_them():
    a, b = draw_sample(7, 5, 24, 12), draw_sample(7, 5, 24, 12, n_lugs=38)
    assert all(b.inputs[k] == v for k, v in a.inputs.items()) and len(b.inputs) == len(a.inputs) + 76
    names = input_names(24, 12, n_lugs=38)
    n = len(LUG_COVARIATES)
    assert names[: len(a.inputs)] == list(a.inputs) and names[-n:] == list(LUG_COVARIATES)
    assert names[len(a.inputs) : -n] == list(b.inputs)[len(a.inputs):]
    ranked = sensitivity_names(names)
    assert list(LUG_COVARIATES) == ranked[-n:] and not any(n.startswith("pin_offset_") for n in ranked)


def test_a_sample_rebuilds_its_perturbed_mechanism_from_values():
    """The built part of the sample's offsets becomes the spec's pin_errors (a plain, picklable value) in lug order; the
    Mechanism rebuilt from the unpickled spec has the same poses; the nominal sample keeps the mechanism."""
    mech = Mechanism(replace(SPEC, units=1, ring_units=12))
    s = draw_sample(3, 0, 2, 1, n_lugs=lug_count(mech.spec))
    errors = sample_pin_errors(mech.spec, s)
    built, play = split_offsets(mech.spec, s)
    raw = np.column_stack([s.values("pin_offset_x_m"), s.values("pin_offset_y_m")])
    assert [e[:2] for e in errors] == mech.unit.lugs() and np.array_equal(np.array([e[2:] for e in errors]), built)
    assert np.max(np.abs(built + play - raw)) < 1e-20  # a split, to round-off of 1e-5 m values
    pert = sample_mechanism(mech, s)
    again = Mechanism(pickle.loads(pickle.dumps(pert.spec)))
    pa, pb = pert.poses(0.0), again.poses(0.0)
    assert all(np.array_equal(pa[k].p, pb[k].p) for k in pa)
    nominal = draw_sample(3, 0, 2, 1, scatter=False, n_lugs=38)
    assert sample_mechanism(mech, nominal) is mech
    cov = clearance_covariates(pert, s)
    # measured for this sample: chord -2.5e-5 m, residual 1.6e-6 m (at the deployed dead centre), play 7.9e-6 m
    assert 1e-7 < abs(cov["clearance_chord_m"]) < 1e-4 and cov["clearance_residual_m"] < 3e-5 and 1e-7 < cov["clearance_play_m"] < 1.5e-5
    # the nominal sample: no chord change, no play, and the residual is the nominal closure's own at stowed and deployed
    # (round-off of ~6 m links: ~1e-15 m, whichever end is larger depends on the BLAS kernel)
    cov0 = clearance_covariates(mech, nominal)
    assert (cov0["clearance_chord_m"], cov0["clearance_play_m"]) == (0.0, 0.0)
    assert cov0["clearance_residual_m"] == max(mech.ref.residual, mech.unit.config(0.0).residual) < 1e-13


def test_the_built_offsets_close_to_second_order_along_the_stroke(nominal):
    """The misfit basis: 12 orthonormal combinations of the 76 offsets on the TSDTM, orthogonal to every change of link
    frames (those close exactly). Offsets with it projected out close to second order at every stroke position off the
    dead centre (the residual quarters when they halve), where the raw offsets leave a residual of their own size."""
    data = load_reliability()["inputs"]["pin_offset_m"]
    q = nominal.misfit_basis(data["play_points"], data["play_rank_tol"])
    assert q.shape == (76, 12) and np.allclose(q.T @ q, np.eye(12), atol=1e-12)
    lugs = nominal.lugs()
    rng = np.random.default_rng(6)
    frames = {k: rng.uniform(-1, 1, 2) for k in nominal.closure_links}
    shift = np.array([frames[k] for k, _ in lugs]).ravel()
    assert np.max(np.abs(q.T @ shift)) < 1e-12 * np.linalg.norm(shift)
    e = _offsets(nominal, 7, 1e-5)
    built = e - (q @ (q.T @ e.ravel())).reshape(e.shape)
    for s in (0.0, 0.5, 0.9):
        th = nominal.theta_at(s)
        raw = _perturbed(nominal, e).solve(th).residual
        full, half = (_perturbed(nominal, f * built).solve(th).residual for f in (1.0, 0.5))
        assert raw > 1e-6 and full < 1e-3 * raw  # measured ~1e-10 m against ~6e-6 m
        assert full / half == pytest.approx(4.0, rel=0.1)


def test_a_study_written_without_the_clearance_columns_is_not_resumed(tmp_path):
    """A folder whose study.json lists the columns of a study without the lug offsets (one written before them) is refused
    on --resume (its rows cannot be continued with the new columns), not appended to."""
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.outputs.reliability import StudyFiles
    from tsdtm_drake.reliability.runner import RESULT_COLUMNS
    from tsdtm_drake.reliability.study import StudyPlan, run_study

    plan = StudyPlan({"units": 1}, 1, 2)
    old = [*RESULT_COLUMNS, *input_names(2, 1)]
    store = StudyFiles(tmp_path)
    store.start({"identity": plan.identity(), "plan": {}, "columns": old, "design": None}, ",".join(old) + "\n")
    with pytest.raises(InputError, match="other columns"):
        run_study(plan, store, workers=0, resume=True)
    assert (tmp_path / "samples.csv").read_text() == ",".join(old) + "\n"


def test_a_study_writes_the_offsets_and_ranks_their_covariates(tmp_path):
    """One sample of a one-unit study: samples.csv carries the 76 offsets and the two covariates (those of the perturbed
    unit the sample ran on), and the summary's sensitivity names the covariates, not the offsets."""
    from tsdtm_drake.outputs.reliability import StudyFiles
    from tsdtm_drake.reliability.study import SAMPLES_CSV, StudyPlan, read_rows, run_study

    plan = StudyPlan({"units": 1}, 1, 5)
    summary = run_study(plan, StudyFiles(tmp_path), workers=0)
    (row,) = read_rows((tmp_path / SAMPLES_CSV).read_text())
    s = draw_sample(5, 0, 2, 1, n_lugs=38)
    assert all(float(row[f"pin_offset_{a}_m[{j}]"]) == s.inputs[f"pin_offset_{a}_m[{j}]"] for j in range(38) for a in "xy")
    cov = clearance_covariates(sample_mechanism(Mechanism(RingSpec(units=1)), s), s)
    assert {k: float(row[k]) for k in LUG_COVARIATES} == cov
    assert row["outcome"] == "locked"
    ranked = summary["sensitivity"]["time_s"]
    assert set(LUG_COVARIATES) <= set(ranked) and not any(k.startswith("pin_offset_") for k in ranked)


def test_a_perturbed_unit_closes_at_its_least_squares_floor_at_the_dead_centre():
    """The 12-unit ring's reliability sample 100 of seed 1: at the deployed dead centre (theta = 80 deg) the chords' fold
    is a near-null direction of J and Levenberg-Marquardt creeps along it (~800 iterations; the old cap of 200 raised a
    SolveError, an 'error' sample of the study). Its deployed pose is the least-squares one: gradient below LS_GRAD_TOL,
    a residual of the offsets' size."""
    ring = Mechanism(RingSpec(units=12))
    n_h = len(ring.unit.topo["chord_hinges"]["nodes"]) * ring.n_units
    perturbed = sample_mechanism(ring, draw_sample(1, 100, n_h, ring.n_units, n_lugs=lug_count(ring.spec)))
    unit = perturbed.unit
    th = unit.theta_at(1.0)
    z = unit._pose_vector(perturbed.ref, unit.closure_links)
    r, jac = unit._residual(z, th, unit.closure_links)
    assert np.max(np.abs(jac.T @ r)) < LS_GRAD_TOL
    assert 1e-7 < perturbed.ref.residual < 3e-5  # measured 2.4e-6 m
