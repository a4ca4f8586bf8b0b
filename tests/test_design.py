"""Design optimisation: affine sizing model against the Drake plant, exact sensitivities, SQP, surrogate."""

from __future__ import annotations

import re

import numpy as np
import pytest
from sqp_helpers import assert_margin_gradients, member_force_differences

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.sizing import GroupSizing, affine_structure, eigen
from tsdtm_drake.structure.elements import build_structure


@pytest.fixture(scope="module")
def ring6():
    return Mechanism(RingSpec(aperture=6.0, units=6))


@pytest.mark.parametrize("boundary", ["cantilever", "free"])
def test_combined_matrices_equal_rebuilt_plant(boundary):
    """K(c), M(c) by combination of the baseline's pieces equal the Drake plant rebuilt with another section."""
    from tsdtm_drake.structure.modal import ModalProblem

    base = Mechanism(RingSpec(aperture=6.0, units=3))
    am = affine_structure(build_structure(base, 2, boundary))
    other = Mechanism(RingSpec(aperture=6.0, units=3, section="cfrp_tube_50x2"))
    mp = ModalProblem(other, 2, boundary)
    m, k, _ = mp.matrices()
    perm = np.concatenate([mp.spl.v_start[n] + np.arange(6) for n in am.free])
    ck, cm, _, _ = GroupSizing.uniform(other.sec.outer_diameter, other.sec.wall, other.mat).constants()
    kd, md = k[perm][:, perm], m[perm][:, perm]
    assert abs(am.stiffness(ck) - kd).max() <= 1e-12 * abs(kd).max()
    # collars keep the baseline section's radius (a fixed mass), so compare the tube bodies exactly
    tubes = np.concatenate([6 * i + np.arange(6) for i, n in enumerate(am.free) if not n.startswith("collar")])
    dm = (am.mass(cm) - md)[tubes][:, tubes]
    # rounding of the sums that build each entry on both sides: the fixed part rest = M_full - rho A0 S_a - rho I0 S_i,
    # M(c) = rest + c_a S_a + c_i S_i, the spatial-inertia shifts here and in the plant: at most 12 rounded operations,
    # so gamma_12 = 12 u times the largest sum of the terms' magnitudes (|M0| + sum |c_j| |M_j| + |M_plant|, 2.0 max|M|):
    # 2.7e-15 max|M|. Measured 1.8e-15 max|M| (both boundaries).
    terms = abs(am.M0)
    for c, mj in zip(cm, am.Mj, strict=True):
        terms = terms + abs(c) * abs(mj)
    terms = (terms + abs(md))[tubes][:, tubes]
    assert abs(dm).max() <= 12 * np.finfo(float).eps / 2 * terms.max()
    assert am.total_mass(cm[0::2]) == pytest.approx(mp.structure.total_mass, rel=1e-12)


@pytest.mark.parametrize("boundary", ["cantilever", "free"])
def test_frequency_gradient_matches_central_differences(ring6, boundary):
    am = affine_structure(build_structure(ring6, 2, boundary))
    rng = np.random.default_rng(0)
    sz = GroupSizing(0.04 * (1 + 0.3 * rng.random(5)), 0.0015 * (1 + 0.3 * rng.random(5)), ring6.mat)
    e = eigen(am, sz, 4)
    if boundary == "free":
        assert e.clusters and e.cluster_spread < 1e-8  # wave-number pairs stay pairs under a symmetric sizing change
    x, num = sz.x, np.zeros_like(e.grad)
    for j in range(len(x)):
        h = 1e-3 * x[j]  # eigenvalue round-off ~1e-9 (stiff joints) sets the step: error ~1e-5 here, ~1/h below
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        num[:, j] = (eigen(am, sz.with_x(xp), 4).lam - eigen(am, sz.with_x(xm), 4).lam) / (2 * h)
    err = np.abs(num - e.grad) / np.max(np.abs(e.grad), axis=1, keepdims=True)
    assert err.max() < 1e-4


def test_tube_sqp_finds_the_known_optimum():
    """Lightest clamped tube with f1 >= 1 Hz: SNOPT on the model lands on the active constraint, and its outer
    diameter converges to the Euler-Bernoulli closed form as O(1/k^2) (measured 1.33 % at k = 4, 0.33 % at k = 8)."""
    from tsdtm_drake.config import material
    from tsdtm_drake.optimize.design.tube import solve_tube, tube_frequency_optimum

    mat = material("M55J/954-6")
    exact = tube_frequency_optimum(mat, 0.0015, 6.64, 1.0)
    errs = []
    for k in (4, 8):
        od, f1, info = solve_tube(mat, 0.0015, 6.64, 1.0, k, 0.04)
        assert info["info"] == 1
        assert f1 == pytest.approx(1.0, abs=1e-7)
        errs.append(abs(od - exact) / exact)
    assert errs[1] < 0.005
    assert 3.5 < errs[0] / errs[1] < 4.5


def _small_ring_design(segments: int = 2, **sections):
    """A 3-unit 6 m ring (seconds per SQP); `sections` change design.json entries (DesignConfig.with_)."""
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.model import RingDesign

    cfg = load_design_config().with_(requirements={"aperture_min_m": 6.0}, bounds={"aperture_m": (6.0, 8.0)})
    if sections:
        cfg = cfg.with_(**sections)
    return RingDesign(3, segments, spec=RingSpec(aperture=6.0, units=3), config=cfg)


TALL_FAIRING = {"fairing": {"height_m": 50.0}}  # a three-unit ring stows tall; the fairing is not what these tests are about


def test_infeasible_frequency_is_a_result_naming_requirement_and_best_value():
    from dataclasses import replace

    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _small_ring_design(**TALL_FAIRING)
    sol = solve(d, Problem(f_min=50.0, fix_geometry=True), max_load_updates=1, snopt=replace(d.config.snopt, major_iterations_limit=15))
    assert sol.status == "infeasible" and sol.infeasible and sol.point == "least-infeasible" and not sol.feasible
    assert sol.binding == "f1 >= f_min"
    assert re.match(r"'f1 >= f_min' cannot be met within the bounds \(best f1 reached [0-9.]+ Hz \(required 50 Hz\)", sol.message)
    assert sol.as_dict()["status"] == "infeasible" and sol.as_dict()["binding_requirement"] == "f1 >= f_min"
    assert sol.responses.freq[0] < 50.0 * (1 - 1e-2)  # the least-infeasible point: beyond INFEASIBLE_TOL short


def test_a_ring_that_never_fits_the_fairing_is_infeasible_without_an_sqp_naming_the_smallest_n_that_fits():
    """N = 12 at D >= 25 m stows at least 9.8 m high (at 25 m, 40 deg), above the fairing's 6.7 m: infeasible with no SQP run,
    naming the fairing requirement and the smallest N whose bundle fits (checked here against the envelope itself)."""
    import math

    from tsdtm_drake.model.envelope import envelope
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.optimize.design.sqp import solve

    d = RingDesign(12)
    sol = solve(d)
    assert sol.infeasible and sol.binding == "stowed height <= fairing" and sol.solver == "none" and sol.evaluations == 1
    n_fit = int(re.search(r"the smallest N that fits is (\d+)", sol.message).group(1))
    dia, hgt = d.config.fairing.limits()
    lo = d.bounds()[0]
    heights = {n: envelope(Mechanism(RingSpec(units=n, aperture=lo[0], deployed_angle=lo[1])), 0.0).height for n in (n_fit - 1, n_fit)}
    assert heights[n_fit] <= hgt < heights[n_fit - 1]
    assert sol.responses.envelope[1] > hgt and math.isclose(sol.v[0], lo[0]) and math.isclose(sol.v[1], lo[1])


def test_dask_evaluation_equals_serial():
    """Three samples of a small ring through a 2-worker LocalCluster (started and closed here) equal the serial run;
    a bad sample is recorded, not fatal."""
    from tsdtm_drake.optimize.design.surrogate import evaluate_dask, evaluate_serial, sample_designs

    design = _small_ring_design()
    x = sample_designs(design, 4, seed=1)[:3]
    x_bad = np.vstack([x, np.r_[x[0, :2], np.full(10, -1.0)]])  # negative tube sizes
    kw = {"spec_kw": {"aperture": 6.0}, "config": design.config}
    serial = evaluate_serial(x, 3, 2, **kw)
    par, info = evaluate_dask(x_bad, 3, 2, workers=2, processes=False, show_progress=False, **kw)
    assert info["workers"] == 2
    for a, b in zip(serial, par[:3], strict=True):
        assert a["ok"] and b["ok"]
        for key in ("f1_hz", "mass_kg", "stowed_diameter_m", "stowed_height_m"):
            assert b[key] == pytest.approx(a[key], rel=1e-9)
    assert not par[3]["ok"] and "sizing" in par[3]["error"]


def test_infill_samples_stay_in_the_box_and_the_manufacturing_limits():
    """The infill batch around a thin-tube corner optimum: inside x / 1.15 .. 1.15 x and the design bounds, D/t <= 80,
    and spread over the box (not collapsed on one corner)."""
    from tsdtm_drake.optimize.design.surrogate import design_space, infill_box, sample_designs

    d = _small_ring_design()
    sp_ = design_space(d, "full")
    x = sp_.lo * 1.02
    x[0], x[1] = 6.0, 0.8
    lo, hi = infill_box(sp_, x, 0.15)
    v = sample_designs(d, 16, 3, sp_, (lo, hi))
    assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12) and np.all(lo >= sp_.lo) and np.all(hi <= sp_.hi)
    for i_od, i_w in sp_.pairs:
        assert np.all(v[:, i_od] / v[:, i_w] <= d.config.manufacturing.d_over_t_max * (1 + 1e-12))
    assert np.all(v.std(0)[hi > lo] > 0.1 * (hi - lo)[hi > lo])


@pytest.mark.parametrize("log", [False, True])
def test_network_gradient_from_weights_matches_differences(log):
    from tsdtm_drake.optimize.design.surrogate import MLPSurrogate

    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, 2.0, (60, 4)) * [1.0, 25.0, 0.04, 0.002]
    y = np.column_stack([np.sin(x[:, 0]) + x[:, 1] / 10, x[:, 2] * 100 * x[:, 3] * 1e3, x[:, 1] * x[:, 3]])
    sur = MLPSurrogate.fit(x, y, (8, 8), max_iter=200, log=log)  # any weights will do for the gradient check
    x0 = x[3]
    y0, jac = sur.predict_grad(x0)
    assert np.allclose(y0, sur.predict(x0)[0], rtol=1e-12, atol=1e-12)
    num = np.zeros_like(jac)
    for j in range(4):
        h = 1e-6 * abs(x0[j])
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        num[:, j] = (sur.predict(xp)[0] - sur.predict(xm)[0]) / (2 * h)
    assert np.allclose(jac, num, rtol=1e-6, atol=1e-8 * np.abs(jac).max())


def test_surrogate_holdout_error_bound():
    """k-fold hold-out error of the MLP (and the GP baseline) on a response with a closed form: a clamped tube's f1 and
    mass over outer diameter and length (measured 1.8 % / 0.43 % MLP, 0.49 % / 0.03 % GP relative RMS)."""
    from scipy.stats import qmc

    from tsdtm_drake.config import material
    from tsdtm_drake.optimize.design.sizing import tube_section
    from tsdtm_drake.optimize.design.surrogate import kfold_errors

    mat = material("M55J/954-6")
    x = qmc.scale(qmc.LatinHypercube(2, seed=0).random(48), [0.02, 3.0], [0.08, 8.0])
    a, i, _, _ = tube_section(x[:, 0], np.full(len(x), 0.0015))
    f1 = 1.8751**2 / (2 * np.pi) * np.sqrt(mat.youngs_modulus * i / (mat.density * a * x[:, 1] ** 4))
    cv = kfold_errors(x, np.column_stack([f1, mat.density * a * x[:, 1]]), 4, 0, (8,), 500)
    assert cv["mlp_rel_rms"]["f1_hz"] < 0.03 and cv["mlp_rel_rms"]["mass_kg"] < 0.008
    assert cv["gp_rel_rms"]["f1_hz"] < 0.008 and cv["gp_rel_rms"]["mass_kg"] < 0.0006


def test_design_outputs_written(tmp_path):
    from tsdtm_drake.outputs.design import write_design_outputs

    rows = [{"design": "paper", "aperture_m": 27.3, "paper_frequency_hz": 0.10859, "L1_m": 7.2},
            {"design": "optimum", "aperture_m": 25.0, "units": 20, "frequency_hz": 0.1, "mass_kg": 123.4}]
    hist = [{"eval": i + 1, "mass_kg": 200.0 - i, "f1_hz": 0.05 + 0.01 * i} for i in range(5)]
    files = write_design_outputs(tmp_path, {"mass_kg": 123.4}, rows, hist, {20: [(0.05, 90.0), (0.1, 123.4)]})
    assert {f.name for f in files} == {"design.json", "design_table.md", "design_table.csv", "design_convergence.png", "design_pareto.png",
                                       "design_pareto.json"}
    table = (tmp_path / "design_table.md").read_text()
    assert "| optimum | 25 | 20 | — | 0.1 | 123.4 |" in table
    assert (tmp_path / "design_table.csv").read_text().splitlines()[0].startswith("design,aperture_m,paper_frequency_hz,L1_m,units")


def test_pareto_plot_keeps_a_sized_point_the_verification_did_not_accept(tmp_path):
    """A Pareto point that was sized but whose f1 the verification did not accept (here: not converged) is drawn off the
    curve as its own series, not dropped; accepted points are on the curve, an infeasible f_min gives its best f1."""
    from tsdtm_drake.outputs.design import pareto_series, write_pareto

    rows = [{"units": 20, "f_min_hz": 0.15, "mass_kg": 193.4, "f1_converged_hz": 0.15015, "f1_k16_hz": 0.15088, "meets_f_min_verified": True},
            {"units": 20, "f_min_hz": 0.2, "mass_kg": 286.6, "f1_converged_hz": 0.2002, "f1_k16_hz": 0.2013, "meets_f_min_verified": False},
            {"units": 20, "f_min_hz": 0.3, "infeasible": "infeasible: ... (best f1 reached 0.2149 Hz on k = 16, 32 extrapolated ...)"},
            {"units": 16, "f_min_hz": 0.1, "infeasible": "infeasible at any sizing: stowed height 7.38 m > fairing 6.7 m (25 m, 40 deg)"}]
    ser = pareto_series(rows)
    assert ser["curves"] == {20: [(0.15, 193.4)]} and ser["achieved"] == {20: [(0.15015, 193.4)]}
    assert ser["unaccepted"] == {20: [(0.2, 286.6)]} and ser["limits"] == {20: 0.2149} and len(ser["notes"]) == 1
    assert [p.name for p in write_pareto(rows, tmp_path / "p.csv", tmp_path / "p.png")] == ["p.csv", "p.png"]


def test_geometry_gradient_without_eigensolves_matches_eigenvalue_differences():
    """The geometry columns from the models at +-h (sizing.geometry_sensitivity: G', k', M' by differences, no eigensolve)
    equal central differences of the eigenvalues (measured 2e-6 relative on this ring, 7e-4 on N = 20 at k = 4)."""
    d = _small_ring_design()
    v = d.baseline()
    v[2::2] *= np.linspace(0.6, 1.4, 5)
    fast = d.responses(v).d_freq[:, :2].copy()
    d.geometry_method = "eigen-fd"
    ref = d.responses(v).d_freq[:, :2]
    assert np.abs(fast - ref).max() <= 2e-5 * np.abs(ref).max()
    assert np.abs(ref[:, 1]).min() > 1.0  # the angle derivatives are not small (the frames rotate: K(angle) is nonlinear)


def test_resized_structure_is_the_affine_model(tmp_path):
    """The optimum's Structure (per-group sections) through the Drake plant has the affine model's frequencies and mass,
    and its SDF parses into the same bodies."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from tsdtm_drake.optimize.design.sizing import resized_structure
    from tsdtm_drake.outputs.design import write_optimum_model
    from tsdtm_drake.structure.modal import ModalProblem, eigen_floor

    d = _small_ring_design()
    v = d.baseline()
    v[2::2], v[3::2] = [0.02, 0.06, 0.015, 0.05, 0.03], [0.0005, 0.001, 0.0005, 0.0008, 0.0006]
    am = d.geometry(v[0], v[1]).model
    e = eigen(am, d.sizing(v), 4)
    st = resized_structure(am, d.sizing(v))
    problem = ModalProblem(st.mech, structure=st)
    res = problem.solve(4, describe_modes=False)
    f = res.frequencies_hz[:4]
    # two assemblies of the same K (affine pieces and the resized plant): each eigenvalue within the rounding floor of
    # either (eigen_floor, twice; f by half of it); measured 3e-9
    m_mat, k_mat, _ = problem.matrices()
    floor = eigen_floor(k_mat, m_mat, res.shapes) / (2 * np.pi * np.asarray(f)) ** 2
    assert np.all(np.abs(np.asarray(f) / e.frequencies_hz - 1) <= floor)
    assert st.total_mass == pytest.approx(am.total_mass(d.sizing(v).constants()[1][0::2]), rel=1e-12)
    assert st.total_mass < 0.9 * am.structure.total_mass  # thinner tubes than the 40 x 1.5 mm baseline
    (sdf,) = write_optimum_model(tmp_path, d, v, segments=d.segments, record=False)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(file_contents=sdf.read_text(), file_type="sdf")
    plant.Finalize()
    assert plant.num_bodies() == len(st.segments) + 1  # + world
    # by default the file is the verification model: the finer k of the pair its f1 is extrapolated from
    kv = 2 * d.config.segments.verify
    (sdf_v,) = write_optimum_model(tmp_path / "v", d, v, record=False)
    assert sdf_v.read_text().count("<link ") == len(d.geometry(v[0], v[1], kv).model.structure.segments)
    assert "<radius>0.01</radius>" in sdf.read_text()  # main scissors: od 20 mm


def test_correction_meets_f_min_on_the_finer_model():
    """The k = 3 optimum, re-solved with a raised requirement (secant on the k = 6 shortfall), meets f_min on the k = 6
    model within the accepted band (the coarse optimum is 4 % short there; measured: 2 corrections, the first 0.51 %
    over the band's 0.5 %, then 0.50051 Hz for 0.5 Hz + 0.1 %)."""
    from tsdtm_drake.optimize.design.refine import correct_to_verified
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _small_ring_design(3, **TALL_FAIRING)
    problem = Problem(f_min=0.5, fix_geometry=True)
    coarse = solve(d, problem)
    assert coarse.responses.freq[0] == pytest.approx(0.5, rel=1e-4)
    # SNOPT's major iterations (read from its print file): each needs a new point, so at least one model evaluation
    # (measured 17 in 2 runs, 27 evaluations; the file's minor-iteration count, 76, would fail this)
    assert 2 <= coarse.iterations <= coarse.evaluations
    sol = correct_to_verified(d, coarse, problem, 6)
    steps = sol.verified["corrections"]
    assert steps[0]["frequencies_verified_hz"][0] < 0.5 * 0.99  # the coarse optimum falls short on the finer model
    assert sol.verified["meets_f_min"] and sol.verified["within_tolerance"] and sol.verified["segments"] == 6
    assert 0.5 <= sol.verified["frequencies_hz"][0] < 0.5 * 1.005
    assert sol.responses.mass > coarse.responses.mass
    assert len(steps) <= 3  # secant steps: a fixed ratio alone converged linearly (x 0.3 per step) and took > 5 here
    assert steps[-1]["requirement_sqp_hz"] > 0.5 * 1.03  # the SQP model had to be asked for > 3 % more


def test_sizing_on_the_verification_model_is_lighter_than_the_corrected_coarse_optimum():
    """Re-sized on the k = 6 model itself (the default route, segments.refine = verify), the first sizing meets
    f_min (1 + margin) on k = 6 but not on the converged f1 (0.4963 Hz), so the sizing SQP is repeated with a raised
    requirement until the converged f1 is in the band (measured: 2 steps, 0.50050 Hz); being a k = 6 optimum, it is no
    heavier than the corrected k = 3 optimum, which is only a feasible point of that problem (measured: 0.09 % lighter
    on this stocky ring)."""
    from tsdtm_drake.optimize.design.refine import correct_to_verified, solve_refined
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _small_ring_design(3, **TALL_FAIRING)
    problem = Problem(f_min=0.5, fix_geometry=True)
    corrected = correct_to_verified(d, solve(d, problem), problem, 6)
    refined = solve_refined(d, problem, refine_segments=6, verify_segments=6)
    ver = refined.verified
    assert ver["segments"] == 6 and ver["meets_f_min"] and ver["within_tolerance"] and ver["converged"]
    first = ver["corrections"][0]
    assert first["frequencies_sqp_k_hz"][0] >= 0.5 > first["frequencies_verified_hz"][0]  # met on k = 6, not converged
    assert 2 <= len(ver["corrections"]) <= d.config.defaults.max_corrections + 1
    assert ver["coarse"]["segments"] == 3
    # the history holds both stages, in order, one entry per model evaluation
    assert [h["segments"] for h in refined.history] == sorted(h["segments"] for h in refined.history)
    assert {h["segments"] for h in refined.history} == {3, 6} and len(refined.history) == refined.evaluations
    assert refined.responses.mass < corrected.responses.mass


def test_pareto_sweep_points_meet_f_min_on_the_fine_model_and_mass_grows():
    """Each Pareto point is corrected until it meets f_min on the verification model (k = 6 here), within the band; the
    minimum mass grows with f_min; a geometry whose stowed bundle exceeds the fairing is infeasible at every f_min, with
    no SQP."""
    import math

    from tsdtm_drake.optimize.design.refine import Route
    from tsdtm_drake.optimize.design.sweeps import pareto_sweep

    d = _small_ring_design(3, **TALL_FAIRING)
    route = Route(verify_segments=6, max_corrections=d.config.defaults.pareto_max_corrections)
    rows, curves = pareto_sweep([3], [0.3, 0.5], lambda n: d, route, geometry=(6.0, math.radians(50.0)))
    assert [r["meets_f_min_verified"] for r in rows] == [True, True]
    for r in rows:
        assert r["f_min_hz"] <= r["f1_converged_hz"] <= r["f_min_hz"] * (1 + d.config.segments.verify_overshoot)
        assert r["f1_k6_hz"] > r["f1_converged_hz"]  # the k = 6 model overrates f1
    assert curves[3][0][1] < curves[3][1][1]
    d = _small_ring_design(3, fairing={"height_m": 1.0})
    rows, curves = pareto_sweep([3], [0.3], lambda n: d, route, geometry=(6.0, math.radians(50.0)))
    assert curves[3] == [] and rows[0]["infeasible"].startswith("infeasible at any sizing: stowed height")


def test_pareto_row_reports_the_lowest_modes_error_estimate():
    """A Pareto row's f1_error_estimate_hz is the error estimate of the mode whose converged frequency is the lowest
    (the f1 it reports), not the smallest estimate of any mode: the stand-in verification's third mode has the smallest
    estimate and its second mode the lowest frequency."""
    import dataclasses
    from types import SimpleNamespace

    from tsdtm_drake.optimize.design.sweeps import pareto_sweep

    ver = {"segments": 16, "frequencies_hz": [0.1004, 0.1002, 0.28], "frequencies_by_k_hz": {"16": [0.1009, 0.1007, 0.281]},
           "error_estimate_hz": [4e-6, 7e-6, 2e-6], "meets_f_min": True, "within_tolerance": True,
           "corrections": [{"requirement_sqp_hz": 0.1001, "mass_kg": 100.0, "frequencies_verified_hz": [0.1004, 0.1002, 0.28]}]}
    s = SimpleNamespace(infeasible=False, point="optimum", verified=ver, max_violation=0.0, load_errors=[0.0], solver_status="optimal",
                        iterations=1, evaluations=1, solve_time_s=0.0, active=[], v=np.zeros(7),
                        responses=SimpleNamespace(mass=100.0, freq=np.array([0.1007]), euler_margin=np.array([1.0])))
    problem = dataclasses.make_dataclass("P", [("f_min", float, 0.1), ("fix_geometry", bool, False)])()
    route = SimpleNamespace(problem=problem, solve=lambda d, v0, problem: s)
    design = SimpleNamespace(baseline=lambda: np.zeros(7), segments=4)
    rows, _ = pareto_sweep([20], [0.1], lambda n: design, route)
    assert rows[0]["f1_converged_hz"] == 0.1002 and rows[0]["f1_error_estimate_hz"] == 7e-6


def test_candidate_materials():
    from tsdtm_drake.config import material
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.optimize.design.materials import thermal_filter
    from tsdtm_drake.optimize.design.sweeps import candidate_materials

    assert candidate_materials(None, "M55J/954-6") == ["M55J/954-6"]
    suit = candidate_materials("all-suitable", "M55J/954-6")
    assert "M55J/954-6" in suit and "Al-7075-T7351" not in suit  # 120 C max service temperature < 150 C
    assert all(thermal_filter(material(n))[0] for n in suit)
    assert candidate_materials("m55j/954-6, Ti-6Al-4V", "M55J/954-6") == ["M55J/954-6", "Ti-6Al-4V"]
    with pytest.raises(InputError, match="Poisson"):
        candidate_materials("IM7/8552 UD", "M55J/954-6")
    with pytest.raises(InputError, match="unknown material"):
        candidate_materials("unobtainium", "M55J/954-6")


def test_tied_design_space():
    from tsdtm_drake.optimize.design.surrogate import design_space, sample_designs

    d = _small_ring_design()
    sp = design_space(d, "tied")
    x = sample_designs(d, 16, 0, sp)
    v = sp.expand(x)
    assert x.shape == (16, 4) and v.shape == (16, 12)
    assert np.all(v[:, 2::2] == x[:, [2]]) and np.all(v[:, 3::2] == x[:, [3]])
    assert np.all(x[:, 2] / x[:, 3] <= d.config.manufacturing.d_over_t_max * (1 + 1e-12))
    assert np.all((x >= sp.lo) & (x <= sp.hi))


def _fake_correction(monkeypatch, f_fine, q_max=np.inf, other_violation=0.0):
    """correct_to_verified on a stand-in model: the 'SQP' for requirement q returns the design v = [q] (mass 1000 q, coarse
    f1 = q) and the 'fine model' gives f_fine(q); the SQP is infeasible above q_max (its least-infeasible point q_max,
    violating the non-frequency constraints by other_violation)."""
    from types import SimpleNamespace

    from tsdtm_drake.optimize.design import refine
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.sqp import Problem, Solution, mark_infeasible

    def sol_at(q):
        r = SimpleNamespace(mass=1000.0 * q, freq=np.array([q]))
        return Solution("min-mass", 20, np.array([q]), r, "fake", "optimal", 1, None, 1, 0.0, [], [])

    def solve(design, problem, v0=None):
        if problem.f_min > q_max:
            li = sol_at(q_max)
            li.other_violation, li.other_worst = other_violation, "stowed height <= fairing"
            return mark_infeasible(li, "f1 >= f_min", "infeasible (fake)")
        return sol_at(problem.f_min)

    monkeypatch.setattr(refine, "solve", solve)
    monkeypatch.setattr(refine, "verify", lambda design, v, k: {"segments": k, "frequencies_hz": [f_fine(v[0])], "time_s": 0.0})
    design = SimpleNamespace(config=load_design_config(), segments=4)
    run = lambda **kw: refine.correct_to_verified(design, sol_at(0.1), Problem(f_min=0.1), 16, **kw)  # noqa: E731
    run.refined = lambda f_min: refine.solve_refined(design, Problem(f_min=f_min), verify_segments=16)
    return run


def test_correction_steps_back_down_after_an_overshoot(monkeypatch):
    """The first step (f_fine taken proportional to q) overshoots (f_fine ~ q^3: 57 % above f_min); the correction must not
    stop there but bracket the root and land in [f_min, f_min (1 + overshoot)] (Brent's first step in a bracket is the
    secant, exact for a power law in log q)."""
    run = _fake_correction(monkeypatch, lambda q: 0.08 * (q / 0.1) ** 3)
    sol = run()
    steps = sol.verified["corrections"]
    assert steps[1]["frequencies_verified_hz"][0] > 0.15 and steps[1]["meets_f_min"]  # the overshoot the old rule accepted
    assert sol.verified["within_tolerance"] and len(steps) == 3
    assert 0.1 <= sol.verified["frequencies_hz"][0] <= 0.1 * (1 + sol.verified["overshoot"])
    assert sol.responses.mass == pytest.approx(min(s["mass_kg"] for s in steps if s["meets_f_min"]))


def test_correction_keeps_the_lightest_passing_step_across_a_jump(monkeypatch):
    """f_fine jumps over the accepted band (another local design): no step lands in it; the lightest step that meets
    f_min is returned, flagged as not within the tolerance, after the allowed corrections."""
    run = _fake_correction(monkeypatch, lambda q: 0.8 * q if q < 0.12 else q)
    sol = run(max_corrections=5)
    steps = sol.verified["corrections"]
    assert len(steps) == 6 and not sol.verified["within_tolerance"] and sol.verified["meets_f_min"]
    passing = [s for s in steps if s["meets_f_min"]]
    assert len(passing) >= 2 and sol.responses.mass == pytest.approx(min(s["mass_kg"] for s in passing))
    assert sol.verified["frequencies_hz"][0] < passing[0]["frequencies_verified_hz"][0]  # it walked down towards the jump


def test_correction_reports_the_fine_models_best_when_the_raised_requirement_is_infeasible(monkeypatch):
    """The raised requirement is infeasible on the coarse model: the message gives the best f1 on the fine (k = 16)
    model (0.8 x 0.11 Hz at the least-infeasible point), not the coarse model's 0.11 Hz; likewise when f_min itself
    is infeasible on the coarse model."""
    run = _fake_correction(monkeypatch, lambda q: 0.8 * q, q_max=0.11)
    sol = run()
    assert sol.infeasible and sol.binding == "f1 >= f_min" and sol.v[0] == pytest.approx(0.11)  # SNOPT's least-infeasible point
    assert re.search(r"best f1 reached 0\.088 Hz on k = 16 \(required 0\.1 Hz\)", sol.message)
    assert not sol.verified["meets_f_min"] and sol.verified["frequencies_hz"][0] == pytest.approx(0.088)
    # infeasible already at f_min on the coarse model (before any correction): the same, through solve_refined
    sol = run.refined(f_min=0.12)
    assert sol.infeasible and re.search(r"best f1 reached 0\.088 Hz on k = 16 \(required 0\.12 Hz\)", sol.message)


def test_correction_accepts_a_least_infeasible_point_that_meets_f_min_on_the_fine_model(monkeypatch):
    """The N = 24, 0.2 Hz case: every feasible coarse requirement gives a design short on the fine model, and the raised
    ones are infeasible; SNOPT's least-infeasible point (coarse f1 = q_max) meets f_min on the fine model inside the band
    and violates nothing else, so it is the answer (the earlier code raised 'infeasible' with a best f1 above f_min). With
    another constraint violated there it stays infeasible."""
    f_fine = lambda q: 0.95 * q if q < 0.105 else 0.955 * q  # noqa: E731  # 0.09975 Hz at most below q_max, 0.100275 at it
    sol = _fake_correction(monkeypatch, f_fine, q_max=0.105)(max_corrections=5)
    ver = sol.verified
    assert ver["meets_f_min"] and ver["within_tolerance"] and sol.v[0] == pytest.approx(0.105)
    assert ver["corrections"][-1].get("least_infeasible_accepted") and "least-infeasible" in ver["stop"]
    assert sol.max_violation == 0.0 and sol.feasible
    sol = _fake_correction(monkeypatch, f_fine, q_max=0.105, other_violation=0.01)(max_corrections=5)
    assert sol.infeasible and sol.binding == "stowed height <= fairing"
    assert sol.message.startswith("'stowed height <= fairing' fails (margin -0.01) at every design found that meets f_min")


def test_member_force_gradient_and_buckling_margin_gradient():
    """d(member force)/d(sizing) by the adjoint equals central differences; the buckling margins' Jacobian carries the
    force dependence (measured 1.8e-6 / 1e-7 relative)."""
    d = _small_ring_design()
    v = d.baseline()
    v[2::2] *= np.linspace(0.6, 1.4, 5)
    v[3::2] *= np.linspace(1.2, 0.7, 5)
    f, jac = d.member_forces(v, with_grad=True, geometry_grad=False)
    num = member_force_differences(d, v)
    assert num.shape == jac.shape
    assert np.abs(jac[:, 2:]).max() > 1e-3 * f.max()  # the forces do depend on the sizing
    assert np.abs(num - jac).max() <= 2e-5 * np.abs(jac).max()
    assert_margin_gradients(d, v, (2, 3, 6))


def test_member_force_fixed_point_converges_with_buckling_active():
    """A design load 100 x the default makes Euler buckling size a group: the linearised-force fixed point converges
    (the forces the last SNOPT run enforced within FORCE_TOL of those at its solution) and the margins with the forces
    recomputed at the optimum are feasible to 1e-4."""
    from tsdtm_drake.optimize.design.model import buckling_loads
    from tsdtm_drake.optimize.design.sqp import FORCE_TOL, Problem, solve

    d = _small_ring_design(**TALL_FAIRING, load_case={"design_acceleration_m_s2": 10.0})
    sol = solve(d, Problem(f_min=0.3, fix_geometry=True))
    assert sol.loads_converged and sol.load_errors[-1] < FORCE_TOL and len(sol.load_errors) <= 4
    assert any(a.startswith("Euler buckling") for a in sol.active)
    v = sol.v
    force = d.member_forces(v)
    pe, ps = buckling_loads(v[2::2], v[3::2], d.geometry(v[0], v[1]).model.group_max_length, d.mat, 1.0)
    margin = np.minimum(pe, ps) / (d.config.buckling.factor * force) - 1.0
    assert margin.min() > -1e-4 and sol.max_violation < 1e-4
    assert force.max() > 1.5 * d.deployment_loads(v[0], v[1]).deployment_N


def test_correction_steps_back_from_an_infeasible_raised_requirement(monkeypatch):
    """The first secant step asks the coarse model for more than it can give (slender designs 40 % short, fat ones near
    the limit only 5 %): the infeasible requirement caps q, the next step bisects below it and finds a design that
    meets f_min (the earlier rule stopped at the infeasible step and called f_min infeasible)."""
    run = _fake_correction(monkeypatch, lambda q: 0.6 * q if q < 0.13 else 0.95 * q, q_max=0.15)
    sol = run(max_corrections=5)
    steps = sol.verified["corrections"]
    assert "infeasible" in steps[1] and steps[1]["requirement_sqp_hz"] > 0.15
    assert sol.verified["meets_f_min"] and 0.13 <= sol.v[0] <= 0.15


def test_every_resized_body_has_the_inertia_of_its_own_tube_the_welded_post_included():
    """Resized to a uniform 50 x 2 mm section, the baseline (40 x 1.5 mm) Structure's tube bodies equal those built with
    50 x 2 mm directly, in mass, centre and rotational inertia, the cantilever's base post (welded to the world, no block
    in M) included: it kept the baseline tube's inertia before (0.664 against 1.104 kg m^2 transverse here, at 1.62 kg)."""
    from tsdtm_drake.optimize.design.sizing import resized_structure

    base = Mechanism(RingSpec(aperture=6.0, units=3))
    other = Mechanism(RingSpec(aperture=6.0, units=3, section="cfrp_tube_50x2"))
    am = affine_structure(build_structure(base, 2, "cantilever"))
    st = resized_structure(am, GroupSizing.uniform(other.sec.outer_diameter, other.sec.wall, other.mat))
    ref = build_structure(other, 2, "cantilever")
    assert [n for n in ref.welded if ref.segments[n].group == "post"], "the cantilever welds a post to the world"
    tubes = [n for n, s in ref.segments.items() if s.group in am.groups]
    assert set(ref.welded) & set(tubes)
    for n in tubes:
        a, b = st.segments[n], ref.segments[n]
        scale = max(b.mass * b.length**2, 1e-12)  # inertia scale of the body
        assert a.mass == pytest.approx(b.mass, rel=1e-12), n
        assert np.allclose(a.com, b.com, rtol=0, atol=1e-12 * b.length), n
        assert np.abs(a.inertia - b.inertia).max() <= 1e-10 * scale, n  # the fixed part is a difference (round-off ~1e-13)


def test_extrapolated_f1_is_closer_to_the_fine_model_than_the_verification_k():
    """On a 3-unit ring, the verification's f1 (Richardson's extrapolation of k = 16 and 32, order 2) is closer to the
    k = 128 model's than k = 16 is, by more than 4x (measured: 4.2e-5 against 5.7e-4 relative, 13.7x, baseline tubes; the
    remaining gap is mostly the k = 128 model's extra segment-shear compliance, which grows with k: docs/design.md), and its
    error estimate (measured 2.0e-5) is below design.json's converged_rtol. The one-k verification returned f16 itself."""
    from tsdtm_drake.optimize.design.model import verify

    d = _small_ring_design()
    v = d.baseline()
    f16, f_ref = (float(eigen(d.geometry(v[0], v[1], k).model, d.sizing(v), 1).frequencies_hz[0]) for k in (16, 128))
    ver = verify(d, v, 16)
    f_ext = ver["frequencies_hz"][0]
    assert abs(f_ext - f_ref) < 0.25 * abs(f16 - f_ref)
    assert ver["extrapolated_from"] == [16, 32] and ver["converged"]
    assert ver["relative_error_estimate"] <= d.config.segments.converged_rtol
    assert f16 > f_ext  # the rigid-element model converges from above here


def test_verification_rejects_a_design_that_meets_f_min_only_on_the_verification_k():
    """A design whose f1 meets f_min on the k = 16 model but not on the converged f1 (f_min set between the two) is
    not verified: no correction allowed, the result is infeasible and names the converged model. The one-k
    verification accepted it."""
    import math

    from tsdtm_drake.optimize.design.refine import correct_to_verified
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    d = _small_ring_design(3, **TALL_FAIRING)
    sol = solve(d, Problem(f_min=0.5, fix_geometry=True))
    from tsdtm_drake.optimize.design.model import shear_rigid_eigenvalues

    models = {k: d.geometry(sol.v[0], sol.v[1], k).model for k in (16, 32)}
    es = {k: eigen(m, d.sizing(sol.v), 3) for k, m in models.items()}
    f16 = float(es[16].frequencies_hz[0])
    r16, r32 = (math.sqrt(shear_rigid_eigenvalues(models[k], es[k].lam, es[k].phi)[0]) / (2 * math.pi) for k in (16, 32))
    f_conv = r32 + (r32 - r16) / 3  # Richardson, order 2, of the shear-rigid f1 (design.json segments.shear_rigid)
    assert f16 > f_conv * (1 + 1e-5)  # measured 7.9e-4 apart
    f_min = math.sqrt(f16 * f_conv)
    out = correct_to_verified(d, sol, Problem(f_min=f_min, fix_geometry=True), 16, max_corrections=0)
    assert not out.verified["meets_f_min"] and out.infeasible and out.binding == "f1 >= f_min"
    assert "k = 16, 32 extrapolated" in out.message
    # two eigensolves of one model agree to ~4e-9 relative (the random start vector): 1e-7
    assert out.as_dict()["frequency_hz"] == pytest.approx(f_conv, rel=1e-7)
    assert out.as_dict()["frequency_k16_hz"] == pytest.approx(f16, rel=1e-7) and f16 >= f_min
