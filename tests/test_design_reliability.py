"""The reliability-based design: the first-order sigma's exact sizing gradient against central differences, the inputs'
sensitivities against the exactly perturbed model, the reduced model against full solves, the reliability optimum of a
small ring checked by a Monte Carlo, and bad --reliability values refused (exit 2) before any work."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cli_helpers import run

from tsdtm_drake.model.mechanism import RingSpec


def _small_ring(segments: int = 3):
    """A 3-unit 6 m ring under a tall fairing (a three-unit ring stows tall): one SQP in seconds."""
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.optimize.design.model import RingDesign

    cfg = load_design_config().with_(requirements={"aperture_min_m": 6.0}, bounds={"aperture_m": (6.0, 8.0)}, fairing={"height_m": 50.0})
    return RingDesign(3, segments, spec=RingSpec(aperture=6.0, units=3), config=cfg)


# Relative round-off of sigma and of the pair margin. Both are built from eigenvectors (phi^T dK phi), whose error is
# the eigensolve's (machine epsilon, 2.2e-16) times the stiffness contrast of the model (1e9 N/m joint springs against
# the 1e4 N m/rad latch locks: 1e5), times 10 for the shift-invert LU's growth: 2.2e-10. Measured under two OpenBLAS
# kernels: what the two tests below need beyond their truncation estimate is 0 under Haswell and 4.8e-11 (sigma) /
# 7.8e-11 (the margin) under Sandybridge, where the former 1e-12 / 1e-6 bounds failed.
ROUND_OFF = 10 * 2.2e-16 * 1e5


def _scatter():
    from tsdtm_drake.uncertainty.design_reliability import scatter_of
    from tsdtm_drake.uncertainty.inputs import load_inputs

    return scatter_of(load_inputs())


def _uneven(d):
    """The baseline sizing made uneven across the groups (no two groups alike: every column of the gradient differs)."""
    v = d.baseline()
    v[2::2] *= np.linspace(0.7, 1.3, 5)
    v[3::2] *= np.linspace(1.2, 0.8, 5)
    return v


def _models(d, v):
    """The scatter, the geometry's assembled model, the sizing at v and the deployed-angle scatter's two-sided models."""
    from tsdtm_drake.optimize.design.model import GEOMETRY_STEP
    from tsdtm_drake.optimize.design.reliability import AngleScatter

    scatter, angle_std = _scatter()
    am, sz = d.geometry(v[0], v[1]).model, d.sizing(v)
    h_a = GEOMETRY_STEP * v[1]
    angle = AngleScatter(d.geometry(v[0], v[1] + h_a).model, d.geometry(v[0], v[1] - h_a).model, h_a, angle_std)
    return scatter, am, sz, angle


def test_sigma_gradient_in_the_sizing_is_exact_against_central_differences():
    """d sigma_i / d x (the adjoint of the mixed second derivatives, every input of uncertainty.json and the deployed-angle
    error) against central differences of sigma at steps h and 2 h (relative 1e-4, 2e-4). A central difference has the
    error C h^2, so |D(h) - D(2 h)| = 3 C h^2 estimates it; the tolerance is that estimate times 3 plus the round-off
    of sigma divided by h (ROUND_OFF: sigma is built from eigenvectors, not only eigenvalues). Measured: exact vs D(h)
    within 2e-5 relative, the truncation estimate of the same size."""
    from tsdtm_drake.optimize.design.reliability import moments

    d = _small_ring()
    v = _uneven(d)
    scatter, am, sz, angle = _models(d, v)
    mo = moments(am, sz, list(scatter), 3, angle=angle)
    assert np.all(mo.std > 0) and mo.d_std.shape == (3, 10)
    x = sz.x
    for j in range(len(x)):
        def sig(h, j=j):
            e = np.zeros(len(x))
            e[j] = h
            return moments(am, sz.with_x(x + e), list(scatter), 3, with_grad=False, angle=angle).std

        h = 1e-4 * x[j]
        d1 = (sig(h) - sig(-h)) / (2 * h)
        d2 = (sig(2 * h) - sig(-2 * h)) / (4 * h)
        tol = 3 * np.abs(d1 - d2) + ROUND_OFF * mo.std / h + 1e-9 * np.abs(d1).max()
        assert np.all(np.abs(mo.d_std[:, j] - d1) <= tol), (j, mo.d_std[:, j], d1, tol)


def _pair_fd_check(d, v, steps: tuple[float, float], cols) -> list[tuple[float, float, float]]:
    """(exact, central difference at h, at 2 h) of the pair margin's derivative in the sizing columns `cols`."""
    from tsdtm_drake.optimize.design.reliability import moments, pair_margin
    from tsdtm_drake.optimize.design.sizing import eigen

    scatter, am, sz, angle = _models(d, v)

    def pm(s, grad=False):
        e = eigen(am, s, 3)
        return pair_margin(am, s, list(scatter), 2.3263, (e.lam, e.phi), with_grad=grad, angle=angle)

    exact = pm(sz, True)
    x, out = sz.x, []
    for j in cols:
        fd = []
        for rel in steps:
            e = np.zeros(len(x))
            e[j] = rel * x[j]
            fd.append((pm(sz.with_x(x + e)).value - pm(sz.with_x(x - e)).value) / (2 * e[j]))
        out.append((float(exact.grad[j]), *fd))
    return out, exact, moments(am, sz, list(scatter), 3, with_grad=False, angle=angle)


def test_pair_margin_gradient_is_exact_on_a_separated_pair():
    """f1 - beta sigma of the lowest pair (min over its subspace) on the small ring, whose f1 and f2 are far apart: the
    minimum is at mode 1 (theta ~ 0) and equals mode 1's mu - beta sigma; its gradient against central differences
    (tolerance from the h / 2 h truncation estimate plus ROUND_OFF of the margin over h, as above; measured within 3e-4
    relative)."""
    d = _small_ring()
    v = _uneven(d)
    rows, exact, mo = _pair_fd_check(d, v, (1e-4, 2e-4), range(10))
    assert abs(math.sin(exact.theta)) < 1e-6
    assert exact.std_hz == pytest.approx(float(mo.std[0]), rel=1e-9)
    x = d.sizing(v).x
    for j, (g, d1, d2) in zip(range(10), rows, strict=True):
        assert abs(g - d1) <= 3 * abs(d1 - d2) + ROUND_OFF * abs(exact.value) / (1e-4 * x[j]), (g, d1, d2)


def test_both_failure_branches_of_a_separated_pair_are_its_modes_margins_with_exact_gradients():
    """The reliability-based SQP's two rows (pair_margins at the Bonferroni beta, Phi^-1(1 - 0.01 / 2) = 2.5758): on the
    small ring's separated pair they are the local minima at mode 1 and mode 2 (theta = 0 and pi / 2), each equal to that
    mode's mu - beta sigma from `moments` (an independent computation: per-mode sensitivities, no subspace search), and
    each one's gradient agrees with central differences (steps h, 2 h; tolerance as in the test above)."""
    from tsdtm_drake.optimize.design.reliability import branch_axis, branch_beta, by_axis, moments, pair_margins
    from tsdtm_drake.optimize.design.sizing import eigen

    d = _small_ring()
    v = _uneven(d)
    scatter, am, sz, angle = _models(d, v)
    beta = branch_beta(0.99)
    assert beta == pytest.approx(2.5758293, abs=1e-6)

    def rows(s, grad=False):
        e = eigen(am, s, 3)
        return by_axis(pair_margins(am, s, list(scatter), beta, (e.lam, e.phi), with_grad=grad, angle=angle, rows=2))

    exact = rows(sz, True)
    mo = moments(am, sz, list(scatter), 3, with_grad=False, angle=angle)
    assert [branch_axis(b.theta) for b in exact] == [0, 1]
    for a, b in enumerate(exact):
        assert b.value == pytest.approx(float(mo.margin(beta)[a]), rel=1e-9)
    x = sz.x
    for j in range(0, 10, 3):
        fd = []
        for rel in (1e-4, 2e-4):
            e = np.zeros(len(x))
            e[j] = rel * x[j]
            fd.append([(p.value - m.value) / (2 * e[j]) for p, m in zip(rows(sz.with_x(x + e)), rows(sz.with_x(x - e)), strict=True)])
        for b in range(2):
            g, d1, d2 = float(exact[b].grad[j]), fd[0][b], fd[1][b]
            assert abs(g - d1) <= 3 * abs(d1 - d2) + ROUND_OFF * abs(exact[b].value) / (1e-4 * x[j]), (b, j, g, d1, d2)


@pytest.mark.slow
def test_pair_margin_gradient_is_exact_at_the_coalesced_pair_of_the_default_optimum():
    """At the deterministic optimum of the default ring with the fixed shock (docs/data/design_optimum_fixed_shock.json, k = 16) f1 and f2 coincide to
    7e-7: the minimum over the pair is a mixture (theta ~ 0.73 rad) and per-mode sigmas are undefined, but the pair margin
    is smooth. The eigenbasis swings by ~90 deg between x - h and x + h (a conical point), so only steps well above the
    eigensolver's floor resolve the derivative: at relative steps 3e-3 and 1e-2 the central differences are 6.71 and 6.69
    against 6.68 exact (wall of the chord links); the tolerance is their difference times 3 plus 1 %."""
    import json
    from pathlib import Path

    from tsdtm_drake.optimize.design.model import VARIABLES, RingDesign

    dd = json.loads((Path(__file__).resolve().parent.parent / "docs/data/design_optimum_fixed_shock.json").read_text())["design"]
    v = np.array([math.radians(dd["deployed_angle_deg"]) if n == "deployed_angle_rad" else dd[n] for n in VARIABLES])
    rows, exact, _ = _pair_fd_check(RingDesign(20, 16), v, (3e-3, 1e-2), [3])
    assert 0.1 < exact.theta < math.pi / 2 - 0.1
    for g, d1, d2 in rows:
        assert abs(g - d1) <= 3 * abs(d1 - d2) + 0.01 * abs(d1), (g, d1, d2)


def test_input_sensitivities_match_the_exactly_perturbed_model():
    """d f / d p_q of `moments` against central differences of the model with the factors applied exactly (`perturbed`:
    the wall through the tube section, not linearised), step 1e-3; the tolerance is the central difference's truncation
    |D(h) - D(2 h)| times 3 plus the eigensolver's floor over h. The joints of the model are nearly rigid, so their
    sensitivities are tiny (1e-6 Hz) and only the floor term bounds them."""
    from tsdtm_drake.optimize.design.reliability import moments, sample_frequencies

    d = _small_ring()
    v = _uneven(d)
    scatter, _ = _scatter()
    am, sz = d.geometry(v[0], v[1]).model, d.sizing(v)
    mo = moments(am, sz, list(scatter), 3, with_grad=False)
    for q in range(len(scatter)):
        def f(h, q=q):
            p = np.zeros(len(scatter))
            p[q] = h
            return sample_frequencies(am, sz, list(scatter), p, 3)

        h = 1e-3
        d1, d2 = (f(h) - f(-h)) / (2 * h), (f(2 * h) - f(-2 * h)) / (4 * h)
        tol = 3 * np.abs(d1 - d2) + 1e-9 * mo.freq / h
        assert np.all(np.abs(mo.dfdp[:, q] - d1) <= tol), (scatter[q].name, mo.dfdp[:, q], d1, tol)


def test_zero_scatter_gives_zero_sigma_and_the_nominal_frequencies():
    from dataclasses import replace

    from tsdtm_drake.optimize.design.reliability import moments

    d = _small_ring()
    v = _uneven(d)
    scatter, _ = _scatter()
    mo = moments(d.geometry(v[0], v[1]).model, d.sizing(v), [replace(s, std=0.0) for s in scatter], 3)
    r = d.responses(v, geometry_grad=False)
    assert np.all(mo.std == 0) and np.all(mo.d_std == 0)
    np.testing.assert_allclose(mo.freq, r.freq, rtol=1e-12)
    np.testing.assert_allclose(mo.margin(2.3), r.freq, rtol=1e-12)


def test_reliability_optimum_of_a_small_ring_meets_its_target_in_a_monte_carlo():
    """min-mass with P(f1 >= 0.5 Hz) >= 0.99 on the 3-unit ring (SQP at k = 3, converged from k = 4, 8): a status within
    the converged tolerance, heavier than the deterministic optimum, and a 2,000-sample Monte Carlo on the converged model
    (each sample extrapolated from the reduced k = 8 and 16 models) does not reject P >= 0.99 (the target is inside or
    below its 95 % interval). The reduced models' f1 error against full solves of uncertainty/structural.py's model is
    below 1e-5 relative (measured 2e-8 to 3e-7); the k = 16 f1 is above the extrapolated one in every sample (the
    rigid-element model converges from above; measured 1.1e-3 relative); the first-order mean and sigma agree with the
    sample's within its standard errors plus the second-order terms first order drops."""
    from tsdtm_drake.optimize.design.rbdo import solve_reliability
    from tsdtm_drake.optimize.design.sqp import Problem, solve
    from tsdtm_drake.uncertainty.design_reliability import mc_check
    from tsdtm_drake.uncertainty.inputs import load_inputs

    d = _small_ring()
    scatter, angle_std = _scatter()
    det = solve(d, Problem(f_min=0.5, fix_geometry=True))
    target = 0.99
    sol = solve_reliability(d, Problem(f_min=0.5, fix_geometry=True, reliability=target, scatter=scatter, angle_std=angle_std), det.v,
                            verify_segments=4)
    assert sol.status in ("optimal", "feasible") and sol.reliability["within_tolerance"]
    assert sol.responses.mass > det.responses.mass
    n = 2000
    mc = mc_check(d, sol.v, load_inputs(), 0.5, n, seed=0, check_samples=2, verify_segments=4, show_progress=False)
    lo, hi = mc["p_meets_f_min_ci95"]
    assert lo <= mc["p_meets_f_min"] <= hi and hi >= target
    assert max(mc["reduced_model_rel_error"]) < 1e-5 and mc["fine_model_excess_rel"]["min"] > 0
    fo = mc["first_order"]
    se_mean, se_std = mc["f1_std_hz"] / math.sqrt(n), mc["f1_std_hz"] / math.sqrt(2 * (n - 1))
    assert abs(mc["f1_mean_hz"] - fo["f1_mean_hz"]) <= 3 * se_mean + 0.05 * fo["f1_std_hz"]
    assert abs(mc["f1_std_hz"] - fo["f1_std_hz"]) <= 3 * se_std + 0.05 * fo["f1_std_hz"]


BAD = [(["--reliability", "0"], "--reliability"), (["--reliability", "1"], "--reliability"), (["--reliability", "1.5"], "--reliability"),
       (["--reliability", "-0.2"], "--reliability"), (["--reliability", "nan"], "--reliability"), (["--reliability", "x"], "--reliability"),
       (["--reliability", "0.99", "--problem", "pareto"], "--reliability"), (["--reliability", "0.99", "--method", "surrogate"], "--reliability"),
       (["--reliability", "0.99", "--boundary", "free"], "--reliability"), (["--reliability-samples", "500"], "--reliability-samples"),
       (["--reliability", "0.99", "--reliability-samples", "10"], "--reliability-samples")]


@pytest.mark.parametrize("argv,param", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_reliability_is_one_line_exit_2_before_any_work(argv, param, tmp_path, monkeypatch, capsys, no_solve):
    monkeypatch.chdir(tmp_path)
    assert run(["optimize-design", *argv, "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"tsdtm: error: {param}: ")
    assert list(tmp_path.iterdir()) == []


def test_cli_reliability_on_a_small_ring_writes_the_keys_and_the_figure(tmp_path, monkeypatch, capsys):
    """`optimize-design --reliability 0.99 --json -o DIR` end to end with the deterministic route replaced by the small
    ring's optimum (the default ring takes tens of minutes): the JSON has the issue's keys, the Monte Carlo's P with its
    interval, a positive mass penalty, and the figure is written."""
    import json

    from tsdtm_drake.optimize.design import model, sweeps
    from tsdtm_drake.optimize.design.sqp import Problem, solve

    det = solve(_small_ring(), Problem(f_min=0.5, fix_geometry=True))
    real, small = model.RingDesign, _small_ring().config
    monkeypatch.setattr(sweeps, "best_over_materials", lambda mats, units, make, route: (det, {mats[0]: {3: det}}))
    monkeypatch.setattr("tsdtm_drake.optimize.design.paper.paper_designs", lambda segments=None, config=None: [])
    monkeypatch.setattr(model, "RingDesign", lambda units, segments=None, **kw: real(3, 3 if segments is None else min(segments, 4),
                                                                                     spec=RingSpec(aperture=6.0, units=3), config=small))
    out = tmp_path / "d"
    argv = ["optimize-design", "--units", "20", "--f-min", "0.5", "--reliability", "0.99", "--reliability-samples", "400",
            "--verify-segments", "4", "--refine-segments", "3", "--no-recording", "--json", "-o", str(out)]
    assert run(argv) == 0
    res = json.loads(capsys.readouterr().out)
    for key in ("reliability_target", "p_meets_f_min", "p_meets_f_min_ci95", "f1_mean_hz", "f1_std_hz", "mass_penalty_kg"):
        assert key in res, key
    lo, hi = res["p_meets_f_min_ci95"]
    assert res["reliability_target"] == 0.99 and lo <= res["p_meets_f_min"] <= hi and res["meets_reliability"] == (hi >= 0.99)
    assert res["mass_penalty_kg"] > 0 and res["deterministic"]["mass_kg"] == pytest.approx(det.responses.mass)
    assert (out / "design_reliability.png").stat().st_size > 0 and (out / "design.json").exists()
