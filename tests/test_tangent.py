"""The exact tangent and curvature of the closed loop against central differences of the closure solve."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tsdtm_drake.model.mechanism import Mechanism, RingSpec


@pytest.mark.parametrize("s", [0.05, 0.5, 0.97])
def test_unit_tangent_and_curvature_match_central_differences(s):
    unit = Mechanism(RingSpec(units=1)).unit
    th = unit.theta_at(s)
    cfg = unit.solve(th)
    rates = unit.tangent(cfg)
    # Central differences of the closure solve: truncation h^2 f'''/6, round-off (solve error ~ eps ~ 1e-15 after Newton's
    # quadratic last step) / h. First derivative at h1 = 1e-6: ~1e-12 + 1e-9, under atol 1e-8; second at h2 = 1e-4:
    # h2^2 f''''/12 ~ 1e-9 relative + 1e-15 / h2^2 = 1e-7, under rtol 1e-5 / atol 1e-6 (f'''' of order one on a unit of metres)
    h1, h2 = 1e-6, 1e-4
    p, m = unit.solve(th + h1), unit.solve(th - h1)
    p2, m2 = unit.solve(th + h2), unit.solve(th - h2)
    for k in cfg.poses:
        np.testing.assert_allclose(rates.poses[k], (p.poses[k] - m.poses[k]) / (2 * h1), atol=1e-8)
        fd2 = (p2.poses[k] - 2 * cfg.poses[k] + m2.poses[k]) / h2**2
        np.testing.assert_allclose(rates.poses2[k], fd2, rtol=1e-5, atol=1e-6)
    for n in cfg.nodes:
        np.testing.assert_allclose(rates.nodes[n], (p.nodes[n] - m.nodes[n]) / (2 * h1), atol=1e-8)
        fd2 = (p2.nodes[n] - 2 * cfg.nodes[n] + m2.nodes[n]) / h2**2
        np.testing.assert_allclose(rates.nodes2[n], fd2, rtol=1e-5, atol=1e-6)
    # the motion really moves: a zero tangent would pass the comparisons above only if the differences were zero too
    assert max(np.max(np.abs(v)) for v in rates.poses.values()) > 0.5


@pytest.mark.parametrize("units", [1, 4])
def test_body_velocities_are_the_derivative_of_the_ring_poses(units):
    mech = Mechanism(RingSpec(units=units))
    th = mech.unit.theta_at(0.4)
    h = 1e-6
    vel = mech.body_velocities(mech.unit.solve(th))
    plus, minus = mech.poses(mech.unit.solve(th + h)), mech.poses(mech.unit.solve(th - h))
    assert set(vel) == set(mech.bodies)
    for name, (w, v) in vel.items():
        np.testing.assert_allclose(v, (plus[name].p - minus[name].p) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(w, Rotation.from_matrix(plus[name].R @ minus[name].R.T).as_rotvec() / (2 * h), atol=1e-7)
    np.testing.assert_allclose(vel[mech.base_body][1], 0.0, atol=1e-15)


@pytest.mark.parametrize("topology", ["tsdtm", "double_scissor", "single_ring"])
def test_continued_solve_is_the_cold_solve(topology):
    """solve(theta, start=(previous config, its tangent)) along the stroke, at the kinematic check's spacing (measured
    ~5e-4 rad of scissor angle between log samples) and at 40x it, reaches the cold (lattice-guess) solve's closed loop:
    both converge to CLOSURE_TOL = 1e-11 m on the same branch, so nodes agree within 1e-10 m (measured <= 1e-12)."""
    unit = Mechanism(RingSpec(units=3, topology=topology)).unit
    lo, hi = unit.stowed_theta, unit.deployed_theta
    for step in (5e-4, 2e-2):
        prev = None
        for th in np.arange(lo + 0.05 * (hi - lo), hi - 0.02 * (hi - lo), step * np.sign(hi - lo))[:60]:
            warm, cold = unit.solve(th, start=prev), unit.solve(th)
            prev = (warm, unit.tangent(warm))
            assert max(float(np.max(np.abs(warm.nodes[n] - cold.nodes[n]))) for n in cold.nodes) <= 1e-10, (topology, step, th)
