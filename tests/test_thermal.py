"""Thermal load path of structure/thermal.py: free-tube growth, stress-free determinate soak, blank CTE."""

import numpy as np
import pytest

from tsdtm_drake.config import material, section
from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.structure.thermal import ThermalModel, free_tube_growth, similarity_fit, thermal_distortion

U = np.finfo(float).eps / 2  # unit round-off


@pytest.fixture(scope="module")
def ring3():
    return Mechanism(RingSpec(aperture=6.0, units=3))


@pytest.fixture(scope="module")
def model3(ring3):
    return ThermalModel(ring3)


@pytest.fixture(scope="module")
def solve_error(model3):
    """The relative accuracy a backward-stable solve of the supported stiffness can promise: kappa_1 * u.

    kappa_1 = 2.5e12 on the 3-2-1 support (tubes beside RIGID_RATIO = 1e4 connectors and soft hinge springs), so
    2.8e-4; measured errors of the soak below are 2e-6 (Haswell OpenBLAS) and 3e-7 (Sandybridge) -- the rounding
    of the huge, cancelling connector loads, which differs between kernels. A ring whose lugs did not expand is off
    by 5e-3 (measured), so the bound still separates a wrong model from round-off."""
    kappa = model3.condition_number("free")
    assert 1e11 < kappa < 1e13  # measured 2.48e12: the bound is what it claims to be
    return kappa * U


@pytest.mark.parametrize("name,dt", [("M55J/954-6", -120.0), ("Al-6061-T6", 130.0)])
def test_free_tube_grows_by_alpha_dt_l_without_stress(name, dt):
    mat, sec = material(name), section("cfrp_tube_40x1.5")
    r = free_tube_growth(mat, sec, 3.0, dt, elements=4)
    assert r["growth_m"] == pytest.approx(mat.cte * dt * 3.0, rel=1e-9)
    assert r["lateral_m"] < 1e-9 * abs(r["growth_m"]) + 1e-15
    n0 = mat.youngs_modulus * sec.area * abs(mat.cte * dt)  # force the clamped tube would carry
    assert r["max_member_force_N"] < 1e-9 * n0 and r["max_reaction_N"] < 1e-9 * n0


def test_uniform_soak_of_determinate_ring_only_scales_it(ring3, model3, solve_error):
    sol = model3.solve("soak-cold", "free")
    adt = ring3.mat.cte * sol.result.delta_t_K
    s, residual = similarity_fit(sol)
    # every number below is a displacement or strain of the solve relative to alpha dT: exact zero / one but for the
    # solve's round-off, bounded by solve_error (2.8e-4). Measured (Haswell / Sandybridge): scaling 2.5e-7 / 3.4e-8,
    # residual 7.2e-6 / 9.6e-7, radius 2.1e-6 / 3.1e-7, rms radial 6.0e-6 / 7.6e-7, out of plane 9.1e-7 / 1.1e-7,
    # tube forces 1.2e-8 / 1.7e-9 N0, reactions 1.0e-8 / 1.7e-9 N0
    assert s == pytest.approx(adt, rel=solve_error)
    assert residual < solve_error
    r = sol.result
    assert r.radius_change_m == pytest.approx(adt * r.mean_radius_m, rel=solve_error)
    assert r.rms_radial_m < solve_error * abs(r.radius_change_m) and r.max_out_of_plane_m < solve_error * abs(r.radius_change_m)
    n0 = ring3.mat.youngs_modulus * ring3.sec.area * abs(adt)
    assert r.max_member_force_N < solve_error * n0 and r.max_reaction_N < solve_error * n0


@pytest.mark.parametrize("case,boundary", [("soak-cold", "cantilever"), ("soak-hot", "free"), ("gradient", "free"),
                                           ("gradient", "cantilever")])
def test_no_tube_carries_more_than_its_clamped_thermal_force(ring3, model3, solve_error, case, boundary):
    """A thermal load can at most hold a tube at its assembled length: |N| <= E A |alpha dT| (dT the largest member
    temperature change), whatever the supports. Rigid lugs are connectors, not tubes: their forces (~4e5 N on the
    25 m ring) are not reported. Margin: the solve's relative error (solve_error)."""
    r = model3.solve(case, boundary).result
    dts = np.abs(list(r.delta_t_K.values()) if isinstance(r.delta_t_K, dict) else [r.delta_t_K])
    n0 = ring3.mat.youngs_modulus * ring3.sec.area * abs(ring3.mat.cte) * float(dts.max())
    assert 0 < r.max_member_force_N <= n0 * (1 + solve_error)


def test_thermal_analysis_needs_a_ring():
    """One unit has three top nodes, through which a 'ring' fits exactly: refused, naming --units."""
    with pytest.raises(InputError) as e:
        thermal_distortion(Mechanism(RingSpec(units=1)), "soak-cold", "free")
    assert e.value.parameter == "units" and "3" in str(e.value)


def test_clamped_soak_and_free_gradient_do_distort(ring3, model3, solve_error):
    """The same load path is not vacuous: a clamped base post or a sun/shadow split strains the ring."""
    c = model3.solve("soak-cold", "cantilever").result
    n0 = ring3.mat.youngs_modulus * ring3.sec.area * abs(ring3.mat.cte * c.delta_t_K)
    # the base post's tubes are clamped at every node, so held at their assembled length: N = E A alpha dT exactly
    assert c.max_member_force_N == pytest.approx(n0, rel=solve_error)  # measured exactly n0
    assert c.rms_out_of_plane_m > 0.05 * abs(c.radius_change_m)  # measured 0.21: a distortion, not round-off
    g = model3.solve("gradient", "free").result
    assert g.max_reaction_N < solve_error * n0  # determinate support: still no reactions (measured 5.9e-9 N0)
    assert g.rms_radial_m > 0.1 * abs(c.radius_change_m)  # measured 0.30


def test_blank_cte_names_material_and_property():
    mech = Mechanism(RingSpec(aperture=6.0, units=3, material="Boron/epoxy UD"))
    with pytest.raises(InputError, match=r"Boron/epoxy UD.*cte_per_K"):
        thermal_distortion(mech, "soak-hot", "free")


def test_unknown_case_and_boundary(ring3):
    with pytest.raises(InputError, match="case"):
        thermal_distortion(ring3, "soak-warm", "free")
    with pytest.raises(InputError, match="boundary"):
        thermal_distortion(ring3, "soak-cold", "pinned")
