"""Shared fixtures of the simulator tests (thesis parameter fixture, linear models)."""
import pytest

# params_path and veh (the thesis params fixture) come from tests/conftest.py


@pytest.fixture(scope="session")
def veh_printed(veh):
    """The vehicle with the thesis's printed K_T = 1,40e-5 and K_Q = 4,2e-7 (section 3.2.8)."""
    return veh.replace(K_T=1.40e-5, K_Q=4.2e-7)


@pytest.fixture(scope="session")
def lin(veh):
    from sim.control.linearize import linearize

    return linearize(veh)


@pytest.fixture(scope="session")
def lin6(lin):
    from sim.control.linearize import reduce_to_6

    return reduce_to_6(lin)
