"""Modal analysis on the Drake structural plant: physics and agreement between independent methods."""

import json
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse.linalg as sla
from pydrake.systems.primitives import Linearize

from tsdtm_drake.cli import main
from tsdtm_drake.config import material, section
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.outputs.modal import modes_markdown
from tsdtm_drake.structure.elements import JointStiffness, build_structure, cantilever_tube, rotated
from tsdtm_drake.structure.modal import (
    ModalProblem,
    canonical_basis,
    describe,
    eigen_clusters,
    eigen_floor,
    load_structural_plant,
    mass_matrix,
    solve_eigen,
    stiffness_matrix,
)
from tsdtm_drake.structure.paper_model import PaperOneDof, compare_toy, coupling_energies, deployment_mode, one_dof_frequency
from tsdtm_drake.structure.sdf import structure_sdf
from tsdtm_drake.structure.studies import fe_check


def _hz(lam):
    return np.sqrt(np.abs(lam)) / (2 * math.pi)


def _floor(p: ModalProblem, r) -> np.ndarray:
    """Per mode, the relative uncertainty of a frequency that K's rounding allows (eigen_floor / lambda, halved for f)."""
    m, k, _ = p.matrices()
    return 0.5 * eigen_floor(k, m, r.shapes) / (2 * math.pi * np.asarray(r.frequencies_hz)) ** 2


def test_cantilever_tube_matches_euler_bernoulli():
    mat, sec, length = material("M55J/954-6"), section("cfrp_tube_40x1.5"), 3.0
    f_eb = 1.8751041**2 / (2 * math.pi * length**2) * math.sqrt(mat.youngs_modulus * sec.second_moment / (mat.density * sec.area))
    errs = []
    for k in (4, 8):
        spl = load_structural_plant(cantilever_tube(mat, sec, length, k))
        ctx = spl.plant.CreateDefaultContext()
        k_mat, m_mat = stiffness_matrix(spl, ctx)[0], mass_matrix(spl, ctx)
        lam, phi, _ = solve_eigen(k_mat, m_mat, 2, "cantilever")
        f = _hz(lam)
        assert abs(lam[1] - lam[0]) <= eigen_floor(k_mat, m_mat, phi).sum()  # round tube: both bending planes alike, to K's rounding
        errs.append(abs(f[0] / f_eb - 1))
    # second-order convergence in k (Richardson: the error falls by 4 from k = 4 to 8): the observed order rounds to 2
    # (measured +0.35 % at k = 8, docs/modal.md)
    assert round(math.log2(errs[0] / errs[1])) == 2, errs


def test_mass_matrix_is_the_plants_and_k_is_symmetric_psd():
    spl = load_structural_plant(build_structure(Mechanism(RingSpec(units=1)), 2, "free"))
    ctx = spl.plant.CreateDefaultContext()
    m = mass_matrix(spl, ctx).toarray()
    np.testing.assert_allclose(m, spl.plant.CalcMassMatrix(ctx), rtol=0, atol=1e-12 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 0
    k, info = stiffness_matrix(spl, ctx)
    kd = k.toarray()
    assert np.abs(kd - kd.T).max() < 1e-9 * np.abs(kd).max()
    ev = np.linalg.eigvalsh(0.5 * (kd + kd.T))
    assert ev.min() > -1e-9 * ev.max()
    assert info["directions"] < spl.nv / 5  # the colouring compresses


@pytest.mark.parametrize("boundary", ["cantilever", "free"])
def test_api_build_is_the_sdf_export(boundary):
    """The plant built through the MultibodyPlant API and the one parsed from its SDF export: same M, same K."""
    st = build_structure(Mechanism(RingSpec(units=3)), 2, boundary)
    api, sdf = load_structural_plant(st, build="api"), load_structural_plant(st, build="sdf")
    assert api.nv == sdf.nv and api.free == sdf.free
    m_api, m_sdf = mass_matrix(api), mass_matrix(sdf)
    # the SDF carries 12 significant digits of mass and inertia and 17 of poses
    assert abs(m_api - m_sdf).max() < 1e-10 * abs(m_sdf).max()
    # every column differentiated (the cyclic-symmetry shortcut would copy sector 1 over the others)
    k_api, k_sdf = stiffness_matrix(api, symmetry=False)[0], stiffness_matrix(sdf, symmetry=False)[0]
    assert abs(k_api - k_sdf).max() < 1e-10 * abs(k_sdf).max()
    assert api.plant.num_force_elements() == sdf.plant.num_force_elements()


def test_free_free_has_exactly_six_rigid_body_modes():
    p = ModalProblem(Mechanism(RingSpec(units=1)), 4, "free")
    r = p.solve(4)
    assert max(abs(f) for f in r.rigid_body_hz) < 1e-3
    assert r.frequencies_hz[0] > 0.5  # the first elastic mode of one unit is far above the rigid ones
    m, k, _ = p.matrices()
    lam, _, _ = solve_eigen(k, m, 8, "cantilever")  # the lowest eight, without the free-free split
    assert np.sum(_hz(lam) < 1e-3) == 6  # counted, not sliced: a seventh near-zero mode (a mechanism) would fail here


def test_cyclic_symmetry_stiffness_equals_full_colouring():
    for spec, k, js in ((RingSpec(units=4), 2, None), (RingSpec(units=3), 2, JointStiffness.default(interface=(1e7, 1e6)))):
        p = ModalProblem(Mechanism(spec), k, stiffness=js)
        k_sym, info = stiffness_matrix(p.spl, p.context, symmetry=True)
        k_full, _ = stiffness_matrix(p.spl, p.context, symmetry=False)
        assert info["cyclic_symmetry"]
        assert sla.norm(k_sym - k_full) < 1e-12 * sla.norm(k_full)


def test_frequencies_invariant_under_rigid_rotation_of_the_ring():
    mech = Mechanism(RingSpec(units=4))
    st = build_structure(mech, 2)
    a, b = 0.7, 0.4
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    p0, p1 = ModalProblem(mech, structure=st), ModalProblem(mech, structure=rotated(st, rx @ rz, [3.0, -2.0, 1.0]))
    r0, r1 = p0.solve(6, describe_modes=False), p1.solve(6, describe_modes=False)
    # a rigid motion changes K's rounding only: each frequency moves within the two models' rounding floors (measured 0.1 of them)
    assert np.all(np.abs(np.array(r1.frequencies_hz) / r0.frequencies_hz - 1) <= _floor(p0, r0) + _floor(p1, r1))


def test_linearize_of_the_diagram_agrees_with_m_and_k():
    """Drake's Linearize of the continuous plant (quaternion state) against our M, K eigenproblem."""
    p = ModalProblem(Mechanism(RingSpec(units=1)), 1)
    plant = p.spl.plant
    ctx = plant.CreateDefaultContext()
    plant.get_applied_generalized_force_input_port().FixValue(ctx, np.zeros(plant.num_velocities()))
    lin = Linearize(plant, ctx, input_port_index=plant.get_applied_generalized_force_input_port().get_index(),
                    output_port_index=plant.get_state_output_port().get_index(),
                    equilibrium_check_tolerance=1.0)  # round-off of the 1e10 N/m joints leaves ~1e-3 m/s^2 at rest
    a = lin.A()
    lam, vl, vr = scipy.linalg.eig(a, left=True, right=True)
    osc = np.argsort(np.where(lam.imag > 1e-3, lam.imag, np.inf))[:4]  # one of each conjugate pair, lowest first
    lam, vl, vr = lam[osc], vl[:, osc], vr[:, osc]
    r = p.solve(4, describe_modes=False)
    rel = lam.imag / (2 * math.pi * np.asarray(r.frequencies_hz[:4])) - 1
    # A's eigenvalues to first order (Bauer-Fike for a simple eigenvalue): |d lambda| <= cond * ||A v - lambda v|| / ||v||,
    # cond = ||y|| ||v|| / |y^H v|; A carries the 1e10 N/m joints, so this allows 1.5e-6 .. 4.4e-6 relative (cond 150 .. 4e3),
    # plus the M, K eigenproblem's rounding floor (<= 1.1e-11). Measured |rel| <= 5.3e-11.
    cond = np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0) / np.abs(np.einsum("ij,ij->j", vl.conj(), vr))
    resid = np.linalg.norm(a @ vr - vr * lam, axis=0) / np.linalg.norm(vr, axis=0)
    assert np.all(np.abs(rel) <= cond * resid / np.abs(lam) + _floor(p, r)), rel


def test_drake_and_fe_agree_on_a_small_ring():
    """The docs' headline comparison on a 4-unit free-free ring at k = 8: two independent models.

    Measured: Drake - FE at most 0.75 % over the first six modes (k = 4: 3.8 %, second-order convergence
    from above); the 12-unit ring at k = 32 is within 0.15 % (docs/modal.md).
    """
    p = ModalProblem(Mechanism(RingSpec(units=4)), 8, "free")
    r = p.solve(6, describe_modes=False)
    fe = fe_check(p, r)
    assert fe.max_relative_difference < 0.01
    assert fe.fe_total_mass_kg == pytest.approx(r.total_mass_kg, rel=1e-9)  # same lumped and tube masses in both models


def test_hinge_stiffness_in_the_context_equals_a_rebuilt_plant():
    mech = Mechanism(RingSpec(units=1))
    p = ModalProblem(mech, 4)
    r_soft = p.solve(4, describe_modes=False)
    soft_floor = _floor(p, r_soft)
    p.set_hinge_torsion(1e6)
    r_stiff = p.solve(4, describe_modes=False)
    stiff_floor = _floor(p, r_stiff)
    pf = ModalProblem(mech, 4, stiffness=JointStiffness.default(hinge_torsion=1e6))
    fresh = pf.solve(4, describe_modes=False)
    f_soft, f_stiff = np.array(r_soft.frequencies_hz), np.array(r_stiff.frequencies_hz)
    assert np.all(np.abs(f_stiff / fresh.frequencies_hz - 1) <= stiff_floor + _floor(pf, fresh))  # the same K up to rounding
    # stiffer hinges never lower a frequency (f1, f2 barely move: +1e-9, within the rounding floors)
    assert np.all(f_stiff >= f_soft * (1 - soft_floor - stiff_floor))


def test_structural_sdf_counts_and_mass():
    mech = Mechanism(RingSpec(units=3))
    for k in (1, 4):
        text = structure_sdf(build_structure(mech, k, "free"))
        n_links = text.count("<link ")
        tubes = sum(1 for b in mech.bodies.values() if b.kind in ("link", "post"))
        collars = sum(1 for b in mech.bodies.values() if b.kind == "collar")
        assert n_links == tubes * (1 if k == 1 else k + 1) + collars
        assert build_structure(mech, k, "free").total_mass == pytest.approx(mech.total_mass, rel=1e-12)


def test_paper_formula_and_coupling_energy_split():
    paper = PaperOneDof.load()  # the paper's inputs and printed result (paper_values.json)
    w, f = paper.evaluated()
    assert round(w, 3) == paper.printed_omega_rad_s  # the formula as we read it reproduces the printed 0.888 rad/s
    assert abs(f - paper.printed_f_hz) < 1e-4  # the paper prints 0.1414 Hz from 0.888 rad/s (0.14133)
    with pytest.raises(InputError):
        one_dof_frequency(0.0, 1.0, 12.5, 6.47)
    p = ModalProblem(Mechanism(RingSpec(units=4)), 2)
    psi = deployment_mode(p)
    m, k, _ = p.matrices()
    parts = coupling_energies(p, psi)
    assert sum(parts.values()) == pytest.approx(float(psi @ (k @ psi)), rel=1e-9)  # our bushing arithmetic vs Drake's K
    # every latched hinge turns by the scissor-angle change times a lattice ratio; each contributes k_h * angle^2
    assert parts["hinge"] > 0 and parts["slide"] > parts["hinge"]
    toy = compare_toy(p, 1.0)
    assert toy.rayleigh_hz > toy.rayleigh_collars_free_hz > toy.rayleigh_hinges_only_hz > 0


def _fe_solve_error(problem: ModalProblem) -> float:
    """kappa_1(K) * u of the supported stiffness of the FE model fe_check builds for this problem."""
    from tsdtm_drake.structure.fe_frame import build_frame
    from tsdtm_drake.structure.thermal import assembled_stiffness, split_dofs

    model, info = build_frame(problem.mech, hinge_stiffness=problem.stiffness.hinge_torsion, boundary=problem.boundary, elements_per_segment=2)
    k = assembled_stiffness(model)
    _, free = split_dofs(model, {n: tuple(range(6)) for n in info["supported_nodes"]}, k.shape[0])
    kappa = np.linalg.cond(k[free][:, free].toarray(), 1)
    assert 1e10 < kappa < 1e13  # measured 6.6e11 for one unit
    return float(kappa * np.finfo(float).eps / 2)


def test_cli_modal_json_and_errors(capsys):
    """In-process: the options reach the model (same frequencies and FE check as the library), errors are one line, exit 2."""
    assert main(["modal", "--units", "1", "--segments", "4", "--modes", "4", "--check-fe", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    p = ModalProblem(Mechanism(RingSpec(units=1)), 4)
    r = p.solve(4)
    assert d["frequencies_hz"] == r.frequencies_hz  # the same K and M, a fixed start vector: the same bits
    fe = fe_check(p, r)
    # Two shift-invert ARPACK solves of the same FE model, from different random start vectors: each lambda is good to
    # kappa(K) u (the factorisation's round-off; kappa_1 = 6.6e11 for the penalty connectors, 7.3e-5), f to half that,
    # so the two agree within kappa u. Measured 1e-9 to 1.4e-7 (it varies with the start vectors and the BLAS kernel).
    assert d["fe_frequencies_hz"] == pytest.approx(list(fe.fe_frequencies_hz), rel=_fe_solve_error(p))
    table = modes_markdown(r, fe).splitlines()  # the FE columns as the report writes them
    assert "| FE f (Hz) | Drake - FE |" in table[4] and f"| 1 | {r.frequencies_hz[0]:.4f} | {fe.fe_frequencies_hz[0]:.4f} |" in table[6]
    assert d["total_mass_kg"] == pytest.approx(Mechanism(RingSpec(units=1)).total_mass, rel=1e-12)
    for bad, word in ((["--segments", "0"], "--segments"), (["--modes", "0"], "--modes"), (["--boundary", "pinned"], "boundary"),
                      (["--hinge-stiffness", "-5"], "--hinge-stiffness")):
        try:
            code = main(["modal", "--units", "1", *bad])
        except SystemExit as e:  # argparse rejects a choice by exiting
            code = int(e.code)
        err = capsys.readouterr().err
        assert code == 2 and word in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("boundary", ["cantilever", "free"])
def test_effective_masses_complete_and_energy_fractions_partition(boundary):
    """On a small model (one unit, rigid links: 100 DoF) every mode, by a dense solve.

    Effective-mass fractions lie in [0, 1] and, over a complete M-orthonormal set, sum to 1 in every
    direction (completeness); the kinetic-energy fractions of a mode sum to 1 over the link groups
    (normalised by the modal mass, so a body in no group would show).
    """
    import scipy.linalg

    p = ModalProblem(Mechanism(RingSpec(units=1)), 1, boundary)
    m, k, _ = p.matrices()
    md, kd = m.toarray(), k.toarray()
    lam, phi = scipy.linalg.eigh(0.5 * (kd + kd.T), md)
    plant, ctx = p.spl.plant, p.context
    point = (plant.GetBodyByName(p.mech.base_body).EvalPoseInWorld(ctx).translation() if boundary == "cantilever"
             else plant.CalcCenterOfMassPositionInWorld(ctx))
    _, eff, energy = describe(p.spl, ctx, m, phi, point)
    for d in eff[0]:
        col = np.array([e[d] for e in eff])
        assert col.min() >= 0 and col.max() <= 1 + 1e-9
        assert col.sum() == pytest.approx(1.0, abs=1e-9)
    for e in energy:
        assert min(e.values()) >= -1e-12 and sum(e.values()) == pytest.approx(1.0, abs=1e-9)
    r = p.solve(4)  # the first few elastic modes: bounded partial sums
    for d in r.effective_mass_fractions[0]:
        assert 0 <= sum(e[d] for e in r.effective_mass_fractions) <= 1 + 1e-9


def test_structure_config_is_one_explicit_value():
    """structure.json is loaded once into a frozen value; a modified copy passed in is what the model uses."""
    import dataclasses

    from tsdtm_drake.structure.config import StructureConfig, load_structure_config

    cfg = load_structure_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.hinge_torsion = 1.0
    stiff = dataclasses.replace(cfg, hinge_torsion=1e6, segments=2)
    mech = Mechanism(RingSpec(units=1))
    via_config = ModalProblem(mech, config=stiff)
    assert via_config.structure.segments_per_tube == 2 and load_structure_config() is cfg  # the packaged value is untouched
    r_cfg = via_config.solve(4, describe_modes=False)
    p_js = ModalProblem(mech, 2, stiffness=JointStiffness.default(hinge_torsion=1e6))
    r_js = p_js.solve(4, describe_modes=False)
    assert np.all(np.abs(np.array(r_cfg.frequencies_hz) / r_js.frequencies_hz - 1) <= _floor(via_config, r_cfg) + _floor(p_js, r_js))
    for bad, param in (({"segments": 0}, "segments"), ({"hinge_torsion": -1.0}, "hinge-torsion"), ({"collar_slide": float("nan")}, "collar-slide")):
        with pytest.raises(InputError) as e:
            dataclasses.replace(cfg, **bad)
        assert e.value.parameter == param
    with pytest.raises(InputError) as e:
        StructureConfig.from_dict({"segments": 4})
    assert e.value.parameter == "structure.json"


def test_stiffness_changes_through_the_parameters_equal_the_element_setters():
    """ModalProblem writes all bushing constants in one parameter access (O(N), not O(N^2)); the context must then hold
    exactly what each element's own setter would have written: same constants, same K; a second case on the same model
    equals a model built with that stiffness."""
    from dataclasses import replace

    from tsdtm_drake.structure.elements import JointStiffness

    mech = Mechanism(RingSpec(units=3, aperture=6.0))
    fast, slow = ModalProblem(mech, 2), ModalProblem(mech, 2)
    slow.__dict__["_slots"] = None  # the per-element path
    assert fast._slots is not None
    js = replace(JointStiffness.default(), shear=1e7, collar_force=3e7, force=2e8, hinge_torsion=321.0)
    for p in (fast, slow):
        p.set_stiffness(js, beam_factor=1.7)
        p.set_hinge_torsion(123.0)
    for name, fe in fast.bushings.items():
        other = slow.bushings[name]
        assert np.array_equal(fe.GetTorqueStiffnessConstants(fast.context), other.GetTorqueStiffnessConstants(slow.context))
        assert np.array_equal(fe.GetForceStiffnessConstants(fast.context), other.GetForceStiffnessConstants(slow.context))
    k_fast, k_slow = fast.matrices()[1], slow.matrices()[1]
    assert sla.norm(k_fast - k_slow) == 0.0
    built = ModalProblem(mech, 2, stiffness=replace(js, hinge_torsion=123.0))
    fast.set_stiffness(replace(js, hinge_torsion=123.0))  # beam factor back to 1
    assert sla.norm(fast.matrices()[1] - built.matrices()[1]) <= 1e-12 * sla.norm(built.matrices()[1])


def test_model_bank_evicts_through_the_problems_public_release():
    """Over its DoF budget the bank releases the least recently used model (ModalProblem.release_memory, no reach into
    its internals); the released model rebuilds its K on demand, from the same context: the same matrix exactly."""
    from tsdtm_drake.structure.studies import ModelBank

    spec_a, spec_b = RingSpec(aperture=6.0, units=3), RingSpec(aperture=7.0, units=3)
    bank = ModelBank(dof_budget=1)  # every new model evicts the one before
    a = bank.problem(spec_a, 1, "free")
    _, k_before, _ = a.matrices()
    released = []
    a.release_memory = lambda orig=a.release_memory: (released.append(True), orig())[1]
    bank.problem(spec_b, 1, "free")
    assert released == [True]
    _, k_after, _ = a.matrices()
    assert k_after is not k_before and (k_after != k_before).nnz == 0


@pytest.fixture(scope="module")
def free_ring():
    """The free-free three-unit ring at k = 4 (1.3k DoF): cyclically symmetric, so its wave modes come in pairs."""
    p = ModalProblem(Mechanism(RingSpec(units=3)), 4, "free")
    m, k, _ = p.matrices()
    return k, m


def _subspace_bound(k, m, lam, phi, cl, lam_all):
    """Davis-Kahan sin(theta) bound of a computed cluster's span: ||K Phi - M Phi Lambda||_{M^-1} / gap to the rest."""
    r = k @ phi[:, cl] - (m @ phi[:, cl]) * lam[cl]
    lu = sla.splu(m.tocsc())
    norm = math.sqrt(float(np.einsum("ij,ij->", r, lu.solve(r))))
    others = np.delete(lam_all, cl)
    return norm / np.min(np.abs(others[:, None] - lam[cl][None, :]))


def test_modal_solve_is_deterministic_and_canonical(free_ring):
    """Same inputs, same bits; another Lanczos start vector moves eigenvalues by less than their rounding floor
    and the canonical shapes (pairs included) by less than the Davis-Kahan bound of the two solves."""
    k, m = free_ring
    n = 10
    lam, phi, rb = solve_eigen(k, m, n, "free")
    lam2, phi2, rb2 = solve_eigen(k, m, n, "free")
    assert np.array_equal(lam, lam2) and np.array_equal(phi, phi2) and np.array_equal(rb, rb2)  # a fixed start: exact
    floor = eigen_floor(k, m, phi)
    clusters = eigen_clusters(lam, floor)
    assert sum(len(c) == 2 for c in clusters) >= 3  # wave-number pairs (n = 1, 2, ...): the canonical path is exercised
    lam_x, _, _ = solve_eigen(k, m, n + 1, "free")  # one more, for the last cluster's gap
    rng = np.random.default_rng(19)
    for _ in range(2):
        lam_b, phi_b, _ = solve_eigen(k, m, n, "free", v0=rng.standard_normal(k.shape[0]))
        # The floor is the first-order change for one rounding of every entry of K; measured 0.002-0.06 floors.
        assert np.all(np.abs(lam_b - lam) <= floor + eigen_floor(k, m, phi_b))
        for cl in clusters:
            s = _subspace_bound(k, m, lam, phi, cl, lam_x) + _subspace_bound(k, m, lam_b, phi_b, cl, lam_x)
            c = phi[:, cl].T @ (m @ np.random.default_rng([1, 0]).uniform(-1, 1, (k.shape[0], len(cl))))  # the probe (PROBE_SEED)
            # QR's first-order sensitivity: a span tilted by s moves the canonical basis by (1 + sqrt(2) kappa(C)) s
            tol = (1 + math.sqrt(2) * np.linalg.cond(c)) * s
            d = phi_b[:, cl] - phi[:, cl]
            assert math.sqrt(float(np.einsum("ij,ij->", d, m @ d))) <= tol  # measured ~1e-8 against a bound of ~1e-6


def test_canonical_basis_depends_on_the_span_only(free_ring):
    """Any rotation (and reflection) of a pair's basis gives the same canonical pair, to QR's round-off."""
    k, m = free_ring
    lam, phi, _ = solve_eigen(k, m, 10, "free")
    cl = next(c for c in eigen_clusters(lam, eigen_floor(k, m, phi)) if len(c) == 2)
    pair = phi[:, cl]
    probe = np.random.default_rng(7).uniform(-1, 1, (k.shape[0], 2))
    ref = canonical_basis(pair, m, probe)
    kappa = np.linalg.cond(pair.T @ (m @ probe))
    rng, u_round = np.random.default_rng(3), np.finfo(float).eps / 2
    for _ in range(5):
        u, _ = np.linalg.qr(rng.standard_normal((2, 2)))
        got = canonical_basis(pair @ u, m, probe)
        # C = Phi^T M W is n-term inner products (error gamma_n = n u / (1 - n u) relative, Higham 3.1), kappa(C) carries it
        # through the QR to the basis; measured 3 kappa u
        gamma = k.shape[0] * u_round / (1 - k.shape[0] * u_round)
        assert np.abs(got - ref).max() <= kappa * gamma * np.abs(ref).max()
    assert np.abs(ref.T @ (m @ ref) - np.eye(2)).max() <= 2 * gamma  # still M-orthonormal (eigsh's and our n-term products)
