import pytest

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.plant import load_plant


@pytest.fixture(scope="session")
def unit_mech() -> Mechanism:
    return Mechanism(RingSpec(units=1))


@pytest.fixture(scope="session")
def ring_mech() -> Mechanism:
    return Mechanism(RingSpec())


@pytest.fixture(scope="session")
def ring_plant(ring_mech):
    return load_plant(ring_mech, "constraint")


@pytest.fixture(scope="session")
def unit_plant(unit_mech):
    return load_plant(unit_mech, "constraint")


@pytest.fixture
def no_solve(monkeypatch):
    """Any optimisation reached fails the test: the checks must come first."""
    from tsdtm_drake.optimize.design import sweeps

    def boom(*a, **k):
        raise AssertionError("the optimisation started before the inputs were checked")

    monkeypatch.setattr(sweeps, "best_over_materials", boom)
    monkeypatch.setattr(sweeps, "pareto_sweep", boom)
