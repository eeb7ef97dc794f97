"""The stage graph imports light: an up-to-date run hashes files, reads JSON and prints.

``aliv3_ident.pipeline.graph`` names every stage function, so importing it imports every stage
module; those modules import numpy, pandas, scipy, matplotlib, statsmodels and pint inside the
functions that use them, never at module level, so a warm run does not pay for them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "pandas", "scipy", "matplotlib", "statsmodels", "pint")


def _loaded_after(modules: str) -> list[str]:
    """Top-level names of the HEAVY packages in ``sys.modules`` after a fresh ``import modules``."""
    code = (f"import json, sys\nimport {modules}\n"
            f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({list(HEAVY)!r}))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_stage_graph_imports_no_heavy_package():
    assert _loaded_after("aliv3_ident.pipeline.graph") == []


def test_the_check_sees_a_heavy_import():
    """The check above can fail: numpy imported next to the graph is seen."""
    assert _loaded_after("aliv3_ident.pipeline.graph, numpy") == ["numpy"]
