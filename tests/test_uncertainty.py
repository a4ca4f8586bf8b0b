"""Frequency under uncertainty (issue 22): the inputs file, the structural model's exact gradients in the inputs, the
propagation methods against each other and the CLI's input errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.mechanism import RingSpec
from tsdtm_drake.uncertainty.inputs import KNOWN_INPUTS, load_inputs, parse_inputs


def _small(segments: int = 4):
    """A 3-unit 6 m ring at the design model's baseline sizing (fractions of a second per eigensolve)."""
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.uncertainty.structural import UncertainStructure

    d = RingDesign(3, segments, spec=RingSpec(aperture=6.0, units=3))
    v = d.baseline()
    return d, v, UncertainStructure.from_design(d, v, load_inputs())


@pytest.fixture(scope="module")
def small():
    return _small()


def test_packaged_inputs_cover_every_known_input_with_a_source():
    s = load_inputs()
    assert set(s.names) == set(KNOWN_INPUTS)
    data = json.loads((__import__("tsdtm_drake.config", fromlist=["data_root"]).data_root() / "uncertainty.json").read_text())
    assert all(len(d["_about"]) > 40 for d in data["inputs"].values())
    assert np.all(s.nominal == np.array([0.0 if KNOWN_INPUTS[n] == "offset" else 1.0 for n in s.names]))


@pytest.mark.parametrize("change, param", [
    ({"pin_translational_stiffness": {"distribution": "weibull", "median": 1.0, "log_std": 0.1}}, "pin_translational_stiffness.distribution"),
    ({"tube_modulus": {"distribution": "normal", "mean": 1.0, "std": -0.1}}, "tube_modulus.std"),
    ({"latch_lock_stiffness": {"distribution": "lognormal", "median": 1.0, "log_std": -0.3}}, "latch_lock_stiffness.log_std"),
    ({"pin_stiffnes": {"distribution": "normal", "mean": 1.0, "std": 0.1}}, "pin_stiffnes"),
])
def test_bad_inputs_name_the_parameter(change, param):
    data = {"inputs": {"tube_density": {"distribution": "normal", "mean": 1.0, "std": 0.01}, **change}}
    with pytest.raises(InputError) as e:
        parse_inputs(data, "u.json")
    assert e.value.parameter == f"u.json:{param}"


def test_zero_scatter_model_is_the_design_model(small):
    """At the nominal inputs K(p), M(p) are the design model's affine K, M (the same sizing), so the frequencies are."""
    d, v, us = small
    k, m = us.assemble(us.inputs.nominal)
    ck, cm, _, _ = d.sizing(v).constants()
    am = d.geometry(v[0], v[1]).model
    assert abs(k - am.stiffness(ck)).max() <= 1e-12 * abs(am.stiffness(ck)).max()
    assert abs(m - am.mass(cm)).max() <= 1e-12 * abs(am.mass(cm)).max()
    f, _ = us.frequencies(us.inputs.nominal)
    assert f == pytest.approx(d.responses(v, with_grad=False).freq, rel=1e-12)



def _check_input_gradient(us) -> None:
    """Central differences of the frequencies in each input (h = 1e-3 on the factors, 1e-5 rad on the angle) against
    the exact gradient, within 1e-5 of its largest entry (the bound's derivation: the tests below)."""
    p0 = us.inputs.nominal
    _, df = us.frequencies(p0)
    for j, name in enumerate(us.inputs.names):
        h = 1e-5 if name == "deployed_angle_error" else 1e-3
        pp, pm = p0.copy(), p0.copy()
        pp[j] += h
        pm[j] -= h
        fd = (us.frequencies(pp)[0] - us.frequencies(pm)[0]) / (2 * h)
        assert np.all(np.abs(fd - df[:, j]) <= 1e-5 * np.abs(df).max()), name


def test_input_gradient_matches_central_differences(small):
    """d f / d p (eigen-sensitivities, chain rule through tube_section; the angle's pencil form) against central differences.

    Step h = 1e-3 on the factors (1e-5 rad on the angle, which enters linearly): truncation h^2 / 6 |f'''| ~ 1e-6 Hz for
    |f'''| up to a few times f (1.25 .. 6.3 Hz), round-off of the eigenvalues (~1e-12 relative: stiff 1e9 joint springs
    against 1e4 latches) / h ~ 1e-8 Hz; the bound, 1e-5 of the largest gradient (8.0 Hz per rad, the angle) = 8e-5 Hz,
    holds both; a wrong chain-rule factor is a relative error of O(1). Measured: largest difference 1.1e-6 Hz."""
    _check_input_gradient(small[2])


def test_derivative_matrices_give_the_gradient(small):
    """phi^T (dK_i - lambda dM_i) phi of `derivative_matrices` is the eigenvalue gradient of `sample` (the matrices rbdo uses)."""
    _, _, us = small
    p = us.inputs.nominal.copy()
    p[:4] *= 0.7  # away from the nominal: the joints' and walls' columns depend on p
    p[6] *= 1.05
    s = us.sample(p, keep_shapes=True)
    mats = us.derivative_matrices(p)
    _, dk_springs = us.springs(p)
    gabs = abs(us.model.G) @ np.abs(s.phi)
    for j, (dk, dm) in enumerate(mats):
        got = np.einsum("ij,ij->j", s.phi, dk @ s.phi) - s.lam * np.einsum("ij,ij->j", s.phi, dm @ s.phi)
        if us.inputs.names[j] == "deployed_angle_error":
            continue  # first order at the nominal inputs (module docstring): checked by the finite differences above
        # the assembled dK's quadratic form cancels stiff-spring terms (1e9 N/m joints): its round-off is ~ eps sum |dk| (|G| |phi|)^2
        # times the sqrt(n) ~ 1e2 growth of a sum over ~1e4 springs, x10; measured 4.8 eps
        scale = (np.abs(dk_springs[:, j]) @ gabs**2) + np.abs(s.lam) * np.einsum("ij,ij->j", np.abs(s.phi), abs(dm) @ np.abs(s.phi))
        assert np.all(np.abs(got - s.grad[:, j]) <= 1e3 * np.finfo(float).eps * scale), us.inputs.names[j]


# ---- propagation --------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small2():
    """The 3-unit ring at k = 2 (810 DoF, ~13 ms per evaluation) with a recipe, for the propagation tests."""
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.uncertainty.structural import recipe_for

    d = RingDesign(3, 2, spec=RingSpec(aperture=6.0, units=3))
    return d, recipe_for(d, d.baseline(), load_inputs()).build()


def test_zero_scatter_gives_zero_std_and_modal_f1(small2, capsys):
    """--scatter 0: every sample at the nominal inputs, so std 0 and the mean is `tsdtm modal`'s f1 at the same model
    settings (k, boundary, structure.json joints, the default section): the plant's AutoDiff K against the affine K,
    equal to round-off of the eigenvalues (~1e-12 relative with 1e9 joint springs); 1e-9 leaves margin."""
    from dataclasses import replace

    from tsdtm_drake.cli import main
    from tsdtm_drake.uncertainty import first_order, mc

    d, us = small2
    us0 = replace(us, inputs=us.inputs.without_scatter(), _reference=None)
    res, _ = mc.run(us0, 6, 1, 1.0)
    assert res["f1_std_hz"] == 0.0
    fo = first_order.run(us0, 1.0)
    assert fo["f1_std_hz"] == 0.0
    assert main(["modal", "--aperture", "6", "--units", "3", "--segments", "2", "--modes", "3", "--json"]) == 0
    f1_modal = json.loads(capsys.readouterr().out)["frequencies_hz"][0]
    assert res["f1_mean_hz"] == pytest.approx(f1_modal, rel=1e-9)
    assert fo["f1_mean_hz"] == pytest.approx(f1_modal, rel=1e-9)


def test_first_order_matches_monte_carlo_for_small_scatter(small2):
    """Spreads x 0.1: the linearisation's error is second order, (sigma_f / f)^2 ~ 5e-6 relative, far below the Monte
    Carlo's sampling error, so the first-order mean and std must be within 3 standard errors of the Monte Carlo's (400
    samples: se of the mean sigma / 20, of the std sigma / sqrt(2 (n - 1)))."""
    from dataclasses import replace

    from tsdtm_drake.uncertainty import first_order, mc

    _, us = small2
    small = replace(us, inputs=us.inputs.scaled(0.1), _reference=None)
    m, _ = mc.run(small, 400, 11, 1.0)
    fo = first_order.run(small, 1.0)
    assert abs(fo["f1_mean_hz"] - m["f1_mean_hz"]) <= 3 * m["f1_mean_se_hz"]
    assert abs(fo["f1_std_hz"] - m["f1_std_hz"]) <= 3 * m["f1_std_se_hz"]


def test_monte_carlo_carries_the_chaos_of_its_own_samples(small2, tmp_path):
    """A Monte Carlo also fits the chaos to its first 200 samples (no new evaluation) for the histogram's density: that
    chaos' mean and std agree with the 400-sample Monte Carlo's within 3 of its standard errors (the expansion of this
    ring has a leave-one-out Q2 of 0.99999: what is left is the Monte Carlo's sampling error), and its P(f1 < f_min) lies
    inside the Monte Carlo's interval; the figure is written."""
    from tsdtm_drake.outputs.uncertainty import histogram_figure
    from tsdtm_drake.uncertainty.run import analyse

    _, us = small2
    f_min = 0.97 * float(us.reference().f_hz[0])
    an = analyse(us, "mc", 7, f_min, samples=400, workers=None)
    r, ch = an.result, an.result["chaos_of_the_samples"]
    assert ch["evaluations"] == 200 and an.f1_density_hz is not None and an.f1_density_hz.size > 10000
    assert abs(ch["summary"]["f1_mean_hz"] - r["f1_mean_hz"]) <= 3 * r["f1_mean_se_hz"]
    assert abs(ch["summary"]["f1_std_hz"] - r["f1_std_hz"]) <= 3 * r["f1_std_se_hz"]
    lo, hi = r["p_below_f_min_ci95"]
    assert lo <= ch["summary"]["p_below_f_min"] <= hi
    assert histogram_figure(an, tmp_path / "h.png").stat().st_size > 0


@pytest.fixture(scope="module")
def chaos(small2):
    from tsdtm_drake.uncertainty import pce

    _, us = small2
    f_min = 0.97 * float(us.reference().f_hz[0])  # a requirement a few per cent of the rings miss
    return pce.run(us, 3, f_min), f_min


@pytest.mark.slow  # 2,000 evaluations: ~30 s of CPU
def test_chaos_matches_monte_carlo_on_a_three_unit_ring(small2, chaos):
    """Issue 22's acceptance: mean within 0.5 %, std within 5 %, P(f1 < f_min) inside the 2,000-sample Monte Carlo's 95 %
    Clopper-Pearson interval, with at most 200 model evaluations. (The Monte Carlo's own errors: 0.05 % on the mean and
    1.6 % on the std, one standard error, so the bounds test the expansion, not the sampling.)"""
    from tsdtm_drake.uncertainty import mc

    ch, f_min = chaos
    m = mc.run(small2[1], 2000, 5, f_min)[0]
    s = ch.summary
    assert s["model_evaluations"] <= 200
    assert s["f1_mean_hz"] == pytest.approx(m["f1_mean_hz"], rel=0.005)
    assert s["f1_std_hz"] == pytest.approx(m["f1_std_hz"], rel=0.05)
    lo, hi = m["p_below_f_min_ci95"]
    assert lo <= s["p_below_f_min"] <= hi


def test_sobol_indices_are_fractions(chaos):
    """First and total indices in [0, 1], first <= total, and the first-order ones sum to <= 1: exact properties of a
    chaos expansion's indices (sums of squared coefficients over the variance), up to the estimator's tolerance the
    result states (round-off, 1e-12, for the analytic indices; ~4 standard errors for pick-freeze)."""
    s = chaos[0].summary
    tol = s["sobol_tolerance"]
    first, total = np.array(list(s["sobol_first"].values())), np.array(list(s["sobol_total"].values()))
    assert np.all(first >= -tol) and np.all(total <= 1 + tol) and np.all(first <= total + tol)
    assert first.sum() <= 1 + tol
    assert max(s["sobol_total"], key=s["sobol_total"].get) == "tube_modulus"  # the stiffness of every tube: f ~ sqrt(E)


def test_minimum_of_two_modes_matches_sampling():
    """Clark's moments of min(A, B) for jointly normal A, B (the first-order f1 at a crossing) against 1e6 samples."""
    from tsdtm_drake.uncertainty.first_order import _min_of_two

    rng = np.random.default_rng(0)
    for mu_b, rho in ((1.0, 0.3), (1.02, 0.9), (0.97, -0.5)):
        sa, sb = 0.03, 0.02
        a = rng.standard_normal(10**6)
        b = rho * a + np.sqrt(1 - rho**2) * rng.standard_normal(10**6)
        x = np.minimum(1.0 + sa * a, mu_b + sb * b)
        m, s, _ = _min_of_two(1.0, mu_b, sa, sb, rho)
        assert m == pytest.approx(x.mean(), abs=4 * x.std() / 1e3)
        assert s == pytest.approx(x.std(), rel=4 / math.sqrt(2e6) * 3)


def test_monte_carlo_is_the_same_serial_and_on_dask(small2):
    """Each sample depends on its input vector only: the same seed gives the same f1, serially and on two Dask workers."""
    from tsdtm_drake.uncertainty import mc

    _, us = small2
    a, ea = mc.run(us, 8, 3, 1.0)
    b, eb = mc.run(us, 8, 3, 1.0, workers=2)
    assert eb.workers == 2
    assert np.array_equal(ea.f_hz, eb.f_hz)


# ---- the command line ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("entry, param", [
    ({"tube_modulus": {"distribution": "normal", "mean": 1.0, "std": -0.1}}, "tube_modulus.std"),
    ({"tube_modulus": {"distribution": "gamma", "mean": 1.0, "std": 0.1}}, "tube_modulus.distribution"),
    ({"tube_modulls": {"distribution": "normal", "mean": 1.0, "std": 0.1}}, "tube_modulls"),
])
def test_cli_bad_inputs_file_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, entry, param):
    from tsdtm_drake.cli import main

    f = tmp_path / "u.json"
    f.write_text(json.dumps({"inputs": entry}))
    out = tmp_path / "out"
    rc = main(["uncertainty", "--units", "3", "--aperture", "6", "--inputs", str(f), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith(f"tsdtm: error: u.json:{param}:")
    assert not out.exists()


def test_cli_reads_an_optimize_design_result_and_writes_its_files(tmp_path, capsys):
    """--design DIR: the design of an optimize-design result folder (design.json's `design` entry, as outputs write it)."""
    from tsdtm_drake.cli import main
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.optimize.design.sizing import SIZED_GROUPS

    d = RingDesign(3, 2, spec=RingSpec(aperture=6.0, units=3))
    v = d.baseline()
    v[2::2] *= 1.2  # not the baseline: the record's sections must be the ones used
    rec = {"design": {"aperture_m": 6.0, "deployed_angle_deg": math.degrees(v[1]), "units": 3, "material": d.mat.name,
                      **{f"{g}_{q}": float(v[2 + 2 * i + j]) for i, g in enumerate(SIZED_GROUPS) for j, q in enumerate(("od_m", "wall_m"))}},
           "design_problem": {"boundary": "cantilever"}, "mass_kg": 1.0}
    (tmp_path / "opt").mkdir()
    (tmp_path / "opt" / "design.json").write_text(json.dumps(rec))
    out = tmp_path / "unc"
    assert main(["uncertainty", "--design", str(tmp_path / "opt"), "--segments", "2", "--method", "first-order", "--json", "-o", str(out)]) == 0
    r = json.loads(capsys.readouterr().out)
    f_design = d.responses(v, with_grad=False).freq  # the design model at the record's v, same k
    assert r["nominal_f_hz"] == pytest.approx(f_design.tolist(), rel=1e-9)
    for key in ("f1_mean_hz", "f1_std_hz", "f1_p1_hz", "f1_p5_hz", "p_below_f_min", "sobol_first", "sobol_total", "method",
                "model_evaluations", "wall_time_s", "cpu_time_s"):
        assert key in r
    assert {p.name for p in out.iterdir()} == {"uncertainty.json", "f1_samples.csv", "f1_histogram.png", "sobol.png"}


def test_zero_scatter_chaos_is_one_evaluation(small2):
    from dataclasses import replace

    from tsdtm_drake.uncertainty import pce

    _, us = small2
    r = pce.run(replace(us, inputs=us.inputs.without_scatter(), _reference=None), 0, 1.0).summary
    assert r["f1_std_hz"] == 0.0 and r["model_evaluations"] == 1
    assert r["f1_mean_hz"] == pytest.approx(float(us.reference().f_hz[0]), rel=1e-12)


def test_cyclic_pairs_of_the_free_ring_keep_their_gradient():
    """Free-free, the 3-unit ring's modes come in wave-number pairs (clusters_of); every input acts on every unit alike, so
    a pair stays a pair and both modes get the trace / r of the pair's sensitivity matrices, which is then each mode's
    derivative: central differences of each (sorted) mode agree, as in the cantilever test (bound 1e-5 of the largest
    gradient, 21 Hz per unit here; measured 2.3e-6 Hz)."""
    from tsdtm_drake.optimize.design.model import RingDesign
    from tsdtm_drake.uncertainty.structural import UncertainStructure

    d = RingDesign(3, 2, boundary="free", spec=RingSpec(aperture=6.0, units=3))
    us = UncertainStructure.from_design(d, d.baseline(), load_inputs(), n_modes=4)
    p0 = us.inputs.nominal
    s = us.sample(p0)
    assert s.clusters == [[0, 1], [2, 3]] and s.cluster_spread < 1e-8
    _check_input_gradient(us)
