"""Shared fixtures of the simulator tests (thesis parameter fixture, linear models)."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PARAMS = ROOT / "tests" / "fixtures" / "params_thesis.yaml"


@pytest.fixture(scope="session")
def params_path():
    return PARAMS


@pytest.fixture(scope="session")
def veh():
    from sim.params import load_params

    return load_params(PARAMS)


@pytest.fixture(scope="session")
def veh_printed(veh):
    """The vehicle with the thesis's printed K_T = 1,40e-5 and K_Q = 4,2e-7 (section 3.2.8)."""
    return veh.replace(K_T=1.40e-5, K_Q=4.2e-7)


@pytest.fixture(scope="session")
def lin(veh):
    from sim.linearize import linearize

    return linearize(veh)


@pytest.fixture(scope="session")
def lin6(lin):
    from sim.linearize import reduce_to_6

    return reduce_to_6(lin)
