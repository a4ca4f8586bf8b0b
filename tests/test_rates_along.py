"""UnitLinkage.rates_along (the kinematic check's closure rates along a motion) against solve(start=) + tangent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsdtm_drake.model.mechanism import Mechanism, RingSpec


def _reference(unit, thetas, nodes, links):
    """solve(theta, start=previous) then tangent at each theta, as the kinematic check did before rates_along."""
    out, prev = [], None
    for th in thetas:
        cfg = unit.solve(float(th), start=prev)
        r = unit.tangent(cfg)
        prev = (cfg, r)
        z = unit._pose_vector(cfg, unit.closure_links)
        _, jac = unit._residual(z, cfg.theta, unit.closure_links)
        out.append((r, np.linalg.cond(jac), jac.shape))
    return out


def _strokes(unit):
    """60 thetas at the kinematic check's spacing (~5e-4 rad between log samples) near the stowed end, mid-stroke, and
    up to 1e-4 rad short of the dead centre, where J_z's condition number grows (measured 1e3 -> 7e3)."""
    lo, hi = unit.stowed_theta, unit.deployed_theta
    sign = math.copysign(1.0, hi - lo)
    for s in (0.05, 0.5, 0.995):
        th = lo + s * (hi - lo) + 5e-4 * sign * np.arange(-40, 20)
        yield th[(th - hi) * sign < -1e-4]


@pytest.mark.parametrize("topology", ["tsdtm", "double_scissor"])
def test_rates_along_is_solve_and_tangent_to_rounding(topology):
    """The same equations solved by Householder QR instead of the SVD least squares: J_z has full column rank and the
    systems are consistent, so both solvers' answers are backward stable and differ by at most cond(J_z) x their
    backward errors. Higham's worst case for those is ~m n eps each; in practice (and as both LAPACK drivers realise
    it) ~sqrt(m n) eps, so the bound is 2 sqrt(m n) cond(J_z) eps of each quantity's largest value at that theta
    (46 x 42 rows x poses for the TSDTM: 88 cond eps; measured <= 42 cond eps, near the stowed end)."""
    unit = Mechanism(RingSpec(units=3, topology=topology)).unit
    nodes, links = unit.active_nodes, list(unit.active_links)
    assert not unit.telescoping_links and not unit.spec.pin_errors  # the QR path, not the fallback
    eps = np.finfo(float).eps
    for thetas in _strokes(unit):
        g = unit.rates_along(thetas, nodes, links)
        for j, (r, cond, (m, n)) in enumerate(_reference(unit, thetas, nodes, links)):
            for got, want in ((g.nodes[j], [r.nodes[k] for k in nodes]), (g.nodes2[j], [r.nodes2[k] for k in nodes]),
                              (g.angles[j], [r.poses[k][2] for k in links]), (g.angles2[j], [r.poses2[k][2] for k in links])):
                want = np.asarray(want)
                scale = float(np.max(np.abs(want)))
                assert scale > 0.0
                np.testing.assert_allclose(got, want, rtol=0.0, atol=2.0 * math.sqrt(m * n) * cond * eps * scale)


def test_rates_along_falls_back_to_solve_and_tangent_for_telescoping_links():
    """A unit with telescoping links (the single ring's) is not on the QR path: rates_along is solve + tangent there,
    to the bit."""
    unit = Mechanism(RingSpec(units=3, topology="single_ring")).unit
    assert unit.telescoping_links
    nodes, links = unit.active_nodes, list(unit.active_links)
    thetas = next(_strokes(unit))
    g = unit.rates_along(thetas, nodes, links)
    for j, (r, _, _) in enumerate(_reference(unit, thetas, nodes, links)):
        assert np.array_equal(g.nodes[j], [r.nodes[k] for k in nodes])
        assert np.array_equal(g.nodes2[j], [r.nodes2[k] for k in nodes])
        assert np.array_equal(g.angles[j], [r.poses[k][2] for k in links])
        assert np.array_equal(g.angles2[j], [r.poses2[k][2] for k in links])


def test_rates_along_of_no_thetas_is_empty():
    unit = Mechanism(RingSpec(units=1)).unit
    g = unit.rates_along(np.array([]), ["A"], ["L1"])
    assert g.nodes.shape == (0, 1, 2) and g.angles.shape == (0, 1)
