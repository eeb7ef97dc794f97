"""Fixtures of the estimation/validation tests (issue 6): the thesis parameter fixture."""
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
