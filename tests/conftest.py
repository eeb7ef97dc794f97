"""Shared fixtures: throw-away campaigns and an in-process CLI runner."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from campaign_helpers import FIXTURES, THESIS_CAMPAIGN

PARAMS_THESIS = FIXTURES / "params_thesis.yaml"

#: the test process (each xdist worker imports this file itself)
_TEST_PID = os.getpid()


def _forked_copy_guard(item) -> None:
    """A process forked by a test (the run's zygote, loader and workers) must never go on running
    or reporting tests: if one comes back into pytest, it says so on stderr and exits at once,
    so that the test process's reports are the only ones (xdist stops the session on a report
    it did not expect, 'list.remove(x): x not in list')."""
    if os.getpid() != _TEST_PID:
        os.write(2, f"\n[conftest] forked process {os.getpid()} (of {_TEST_PID}) came back into pytest "
                    f"at {item.nodeid}: exiting it\n".encode())
        os._exit(70)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    _forked_copy_guard(item)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_makereport(item, call):
    _forked_copy_guard(item)


@pytest.fixture
def thesis_campaign(tmp_path) -> Path:
    """A copy of the default campaign in a temporary folder (safe to modify)."""
    dst = tmp_path / "aliv3_2013"
    shutil.copytree(THESIS_CAMPAIGN, dst)
    return dst


@pytest.fixture
def cli(tmp_path, capsys):
    """Run ``pipeline.py`` in-process: ``cli(args...) -> (exit_code, stdout, stderr)``."""
    from aliv3_ident.pipeline.cli import main

    def run(*args):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


@pytest.fixture(scope="session")
def default_outputs(tmp_path_factory) -> Path:
    """The output folder of ONE full run of the default campaign per test session (read-only!).

    Shared by every test (and every xdist worker: the folder is in the session's common temporary
    root and the runner's folder lock makes the second worker wait, then find everything up to date).
    """
    import subprocess
    import sys

    from campaign_helpers import ROOT

    import os

    base = tmp_path_factory.getbasetemp()
    # with xdist every worker has its own basetemp below the session's; share the session's one
    out = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "default_run"
    subprocess.run([sys.executable, str(ROOT / "pipeline.py"), "run", "--campaign", str(THESIS_CAMPAIGN),
                    "--out", str(out), "-q"], check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return out


@pytest.fixture(scope="session")
def params_path():
    """The hand-written params.yaml with the thesis's printed values."""
    return PARAMS_THESIS


@pytest.fixture(scope="session")
def veh():
    """The simulator's Vehicle loaded from the thesis params fixture."""
    from sim.plant.params import load_params

    return load_params(PARAMS_THESIS)
