"""PyNite frame model of the deployed ring: beam benchmark, mass bookkeeping, rotation invariance."""

import math

import numpy as np
import pytest

pytest.importorskip("Pynite")

from tsdtm_drake.structure import fe_frame  # noqa: E402
from tsdtm_drake.structure.fe_frame import FrameBuilder, build_frame, solve_modes  # noqa: E402


def test_cantilever_tube_matches_euler_bernoulli(unit_mech):
    mat, sec = unit_mech.mat, unit_mech.sec
    length = 3.0
    fb = FrameBuilder()
    fb.tube_properties(mat, sec)
    fb.node("root", np.zeros(3))
    fb.node("tip", np.array([length, 0.0, 0.0]))
    fb.chain("tube", "root", "tip", 10)  # n = 10 elements
    fb.finish_mass()
    fb.model.def_support("root", True, True, True, True, True, True)
    out = solve_modes(fb.model, {"boundary": "cantilever", "supported_nodes": ["root"]}, n_modes=4)
    scale = math.sqrt(mat.youngs_modulus * sec.second_moment / (mat.density * sec.area * length**4)) / (2 * math.pi)
    # Round tube: both bending planes alike. Cubic (Hermite) elements with consistent mass overestimate omega^2 by
    # (k h)^4 / 720 to leading order (k = beta / L the wavenumber, h = L / n): omega by half that. The bound is the
    # omega^2 figure, i.e. twice the leading term: 1.7e-6 (first), 6.7e-5 (second); measured 1e-6, 3e-5.
    n = 10
    for f, beta in zip(out["frequencies_hz"], (1.8751041, 1.8751041, 4.6940911, 4.6940911), strict=True):
        assert f / (beta**2 * scale) - 1 == pytest.approx(0.0, abs=(beta / n) ** 4 / 720)
        assert f > beta**2 * scale * (1 - 1e-9)  # a consistent-mass Rayleigh-Ritz model is stiffer, never softer
    assert out["total_mass_kg"] == pytest.approx(mat.density * sec.area * length, rel=1e-9)


@pytest.mark.parametrize("hinge_stiffness", [1e4, None])
def test_unit_fe_mass_equals_mechanism_mass(unit_mech, hinge_stiffness):
    model, info = build_frame(unit_mech, hinge_stiffness=hinge_stiffness)
    out = solve_modes(model, info, n_modes=3)
    # PyNite's assembled mass matrix (rigid translation) against Mechanism.total_mass: measured 4e-13
    assert out["total_mass_kg"] == pytest.approx(unit_mech.total_mass, rel=1e-9)
    assert all(f > 0 for f in out["frequencies_hz"])


def _stiffness_condition(model, supported: list[str]) -> float:
    """kappa_2 of PyNite's assembled K on the unsupported degrees of freedom (dense: a unit is ~600 of them)."""
    from Pynite import Analysis

    Analysis._prepare_model(model)
    k = model.Ke(fe_frame.MASS_CASE, check_stability=False, sparse=True).toarray()
    keep = [6 * node.ID + d for name, node in model.nodes.items() if name not in supported for d in range(6)]
    return float(np.linalg.cond(k[np.ix_(keep, keep)]))


def test_frequencies_invariant_under_rotation_about_z(unit_mech, monkeypatch):
    # The penalty connectors set K's conditioning; the formulation is what is tested here, so milder connectors
    # (RIGID_RATIO 1e3 instead of 1e4: kappa(K) 3e10 instead of 3e11). A rotation changes K's rounding only, so the
    # eigenvalues move by at most kappa(K) u relative (normwise; the frequencies by half that); measured 6.5e-8 against
    # a bound of 3.4e-6.
    monkeypatch.setattr(fe_frame, "RIGID_RATIO", 1e3)
    model, info = build_frame(unit_mech)
    base = solve_modes(model, info, n_modes=6)["frequencies_hz"]
    rotated = solve_modes(*build_frame(unit_mech, rotate_z=0.7), n_modes=6)["frequencies_hz"]
    kappa = _stiffness_condition(build_frame(unit_mech)[0], info["supported_nodes"])
    assert np.allclose(rotated, base, rtol=kappa * np.finfo(float).eps / 2, atol=0)


def test_free_unit_has_six_rigid_body_modes(unit_mech):
    # solve_modes takes the lowest six as rigid; that exactly six are near zero is what is checked here:
    # the sixth is ~1e-3 Hz (penalty round-off, measured 1.5e-3), the seventh (first elastic) 6.35 Hz.
    out = solve_modes(*build_frame(unit_mech, boundary="free"), n_modes=3)
    assert max(abs(f) for f in out["rigid_body_hz"]) < 1e-3 * out["frequencies_hz"][0]
