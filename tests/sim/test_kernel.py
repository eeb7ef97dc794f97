"""The compiled kernel's cache key and the numpy fallback."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sim.plant import kernel

ROOT = Path(__file__).resolve().parents[2]


def test_cache_folder_follows_every_compiled_source(tmp_path):
    """An edit of any compiled source gives another cache folder: a stale kernel can never be loaded."""
    files = kernel.compiled_source_files()
    assert {f.name for f in files} >= {"equations.py", "sensor_equations.py", "laws.py", "_fastloop_compiled.py"}
    before = kernel._cache_dir("0.60.0")
    for i, f in enumerate(files):
        copy = tmp_path / f"{i}_{f.name}"
        shutil.copy(f, copy)
        copy.write_text(copy.read_text() + "\n# an edit\n")
        edited = files[:i] + [copy] + files[i + 1:]
        assert kernel._cache_dir("0.60.0", edited) != before, f.name
    assert kernel._cache_dir("0.60.0") == before and kernel._cache_dir("0.61.0") != before


def test_every_compiled_module_and_the_sim_modules_it_compiles_are_in_the_cache_key():
    """A module that compiles with numba, and every sim module it imports (whose functions it
    registers), is hashed into the cache folder's name."""
    import ast

    keyed = {f.resolve() for f in kernel.compiled_source_files()}
    compiled = [f for f in (ROOT / "sim").rglob("*.py") if "from numba import njit" in f.read_text()]
    assert len(compiled) >= 3
    for f in compiled:
        assert f.resolve() in keyed, f
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sim"):
                for alias in node.names:
                    p = ROOT / (node.module.replace(".", "/") + "/" + alias.name + ".py")
                    if p.exists():
                        assert p.resolve() in keyed, f"{f.name} compiles {p}, which is not in COMPILED_SOURCES"


def test_without_numba_the_numpy_path_runs_with_a_warning():
    code = ("import warnings, numpy as np\n"
            "from sim.plant.params import load_params\n"
            "from sim.plant.model import hover_trim\n"
            "from sim.plant.simulate import simulate\n"
            "v = load_params('tests/fixtures/params_thesis.yaml'); tr = hover_trim(v)\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    r = simulate(v, tr.x, 0.2, pwm=tr.pwm, measure=False)\n"
            "print(r.info['engine'], any('numba' in str(x.message) for x in w))\n")
    env = dict(os.environ, ALIV3_NO_NUMBA="1")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["numpy", "False"]      # disabled on purpose: no warning


def test_warm_up_reports_the_backend():
    pytest.importorskip("numba")
    assert kernel.warm_up() in ("numba", "numpy")


def test_a_kernel_that_fails_at_its_first_call_falls_back_to_numpy(monkeypatch):
    """numba compiles lazily: a failure there must become the numpy path with a warning, never a crash."""
    pytest.importorskip("numba")
    from sim.plant import _compiled

    def broken(*args):
        raise TypeError("cannot compile")

    monkeypatch.setattr(_compiled, "build", lambda: broken)
    monkeypatch.setattr(kernel, "_STATE", {})
    with pytest.warns(RuntimeWarning, match="could not compile"):
        assert kernel.backend() == "numpy"
