"""The verification's converged f1 (optimize/design/model.verify) with the beam couplings' shear springs made rigid
(model.shear_rigid_eigenvalues): the per-coupling shear springs add a compliance that grows with k, which left the
slender and the thick-tubed designs without a converged f1 in k."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.optimize.design.config import load_design_config
from tsdtm_drake.optimize.design.model import RingDesign, frequencies_on, shear_rigid_eigenvalues, verify
from tsdtm_drake.optimize.design.sizing import GroupSizing, affine_structure, eigen
from tsdtm_drake.structure.elements import JointStiffness, build_structure

# a slender sizing of the 3-unit 6 m ring (analyses/design_order.py's): its f1's observed order at k = 16, 32, 64 is 1.0
# with the default shear springs (docs/design.md, Converged f1)
SLENDER_OD = np.array([0.02, 0.06, 0.015, 0.05, 0.03])
SLENDER_WALL = np.array([0.0005, 0.001, 0.0005, 0.0008, 0.0006])


def _slender(config=None) -> tuple[RingDesign, np.ndarray]:
    cfg = load_design_config() if config is None else config
    d = RingDesign(3, 16, spec=RingSpec(aperture=6.0, units=3), config=cfg)
    v = d.baseline()
    v[2::2], v[3::2] = SLENDER_OD, SLENDER_WALL
    return d, v


@pytest.fixture(scope="module")
def slender_models():
    """The slender ring at k = 32 with the default shear springs and with them 100 times stiffer: (model, eigen) each."""
    mech = Mechanism(RingSpec(aperture=6.0, units=3))
    sz = GroupSizing(SLENDER_OD, SLENDER_WALL, mech.mat)
    js = JointStiffness.default()
    out = {}
    for factor in (1.0, 100.0):
        am = affine_structure(build_structure(mech, 32, stiffness=dataclasses.replace(js, shear=factor * js.shear_N_per_m)))
        out[factor] = (am, eigen(am, sz, 3))
    return out


def test_shear_rigid_eigenvalues_do_not_depend_on_the_shear_springs_stiffness(slender_models):
    """Two models that differ only in the shear springs (x1, x100) give the same shear-rigid eigenvalues to second order
    in the compliance: their residual gap is below 2 % of the x1 model's first-order shift (the ratio expected is the
    shift itself, ~1e-4 relative: 1e-2 leaves room for the x100 model's own round-off), while the raw eigenvalues differ by
    ~99 % of it. And the correction raises every eigenvalue (a stiffer model)."""
    (am1, e1), (am100, e100) = slender_models[1.0], slender_models[100.0]
    c1, c100 = shear_rigid_eigenvalues(am1, e1.lam, e1.phi), shear_rigid_eigenvalues(am100, e100.lam, e100.phi)
    shift = c1 - e1.lam
    assert np.all(shift > 0) and np.all(c100 - e100.lam > 0)
    assert np.all(shift < 1e-2 * e1.lam)  # a first-order correction: small against lambda
    assert np.all(np.abs(c1 - c100) < 2e-2 * shift)
    assert np.all(np.abs(e100.lam - e1.lam) > 0.9 * shift)  # the raw gap is the shift (x 0.99)


def test_shear_rigid_eigenvalues_of_a_near_degenerate_pair_use_its_block():
    """Two modes of equal eigenvalue whose shapes both strain one spring: the first-order shear-rigid eigenvalues are
    those of the 2 x 2 block diag(lam) + Phi^T K_s Phi, not its diagonal (constructed case, exact answer)."""
    from types import SimpleNamespace

    import scipy.sparse as sp

    # one beam coupling, springs: direction 4 (shear), direction 3 (axial, not corrected); two DoF
    G = sp.csr_matrix(np.array([[1.0, 1.0], [1.0, -1.0]]))
    model = SimpleNamespace(structure=SimpleNamespace(couplings=[SimpleNamespace(kind="beam")]), spring_coupling=np.array([0, 0]),
                            spring_direction=np.array([4, 3]), G=G, k0=np.array([2.0, 5.0]))
    lam, phi = np.array([1.0, 1.0]), np.eye(2)
    # Phi^T K_s Phi = 2 [[1, 1], [1, 1]]: eigenvalues 1 + 0 and 1 + 4
    assert np.allclose(shear_rigid_eigenvalues(model, lam, phi), [1.0, 5.0], rtol=0, atol=1e-12)


def test_verification_converges_at_order_two_with_the_shear_springs_rigid():
    """The slender ring's f1 ladder k = 16, 32, 64 has the rigid-finite-element method's order 2 (measured 2.004) with the
    shear springs made rigid, against 0.995 without (the springs' compliance ~ k); its error estimate falls from 2.6e-5
    (without) to below 1e-6 relative (measured 6e-8)."""
    d, v = _slender()
    ver = verify(d, v, 16)
    assert ver["shear_rigid"] and ver["extrapolated_from"] == [16, 32]
    # the model's own frequencies are kept beside the shear-rigid ones (two eigensolves agree to ~4e-9: 1e-7)
    assert np.allclose(ver["frequencies_by_k_hz"]["16"], frequencies_on(d, v, 16)[0], rtol=1e-7, atol=0)
    assert np.all(np.array(ver["frequencies_shear_rigid_by_k_hz"]["16"]) > np.array(ver["frequencies_by_k_hz"]["16"]))
    assert abs(ver["observed_order"][0] - 2.0) < 0.1
    assert ver["relative_error_estimate"] < 1e-6
    d0, _ = _slender(load_design_config().with_(segments={"shear_rigid": False}))
    old = verify(d0, v, 16)
    assert abs(old["observed_order"][0] - 1.0) < 0.1 and old["relative_error_estimate"] > 1e-5
    # the shear-rigid limit is above the default model at every k (a stiffer model): f1 converged higher
    assert ver["frequencies_hz"][0] > old["frequencies_hz"][0]
