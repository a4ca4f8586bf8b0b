"""Frequency under uncertainty (issue 22): the inputs file, the structural model's exact gradients in the inputs, the
propagation methods against each other and the CLI's input errors."""

from __future__ import annotations

import json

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


def test_input_gradient_matches_central_differences(small):
    """d f / d p (eigen-sensitivities, chain rule through tube_section; the angle's pencil form) against central differences.

    Step h = 1e-3 on the factors (1e-5 rad on the angle, which enters linearly): truncation h^2 / 6 |f'''| ~ 1e-6 Hz for
    |f'''| up to a few times f (1.25 .. 6.3 Hz), round-off of the eigenvalues (~1e-12 relative: stiff 1e9 joint springs
    against 1e4 latches) / h ~ 1e-8 Hz; the bound, 1e-5 of the largest gradient (8.0 Hz per rad, the angle) = 8e-5 Hz,
    holds both; a wrong chain-rule factor is a relative error of O(1). Measured: largest difference 1.1e-6 Hz."""
    _, _, us = small
    p0 = us.inputs.nominal
    f, df = us.frequencies(p0)
    for j, name in enumerate(us.inputs.names):
        h = 1e-5 if name == "deployed_angle_error" else 1e-3
        pp, pm = p0.copy(), p0.copy()
        pp[j] += h
        pm[j] -= h
        fd = (us.frequencies(pp)[0] - us.frequencies(pm)[0]) / (2 * h)
        assert np.abs(fd - df[:, j]) == pytest.approx(0.0, abs=1e-5 * np.abs(df).max()), name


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
