"""Helpers shared by the tests (import as ``campaign_helpers``; a unique name, unlike conftest)."""

from __future__ import annotations

import hashlib
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
THESIS_CAMPAIGN = ROOT / "data" / "raw" / "aliv3_2013"
FIXTURES = Path(__file__).resolve().parent / "fixtures"


def write_campaign(root: Path, logs: list[dict], files: dict[str, str], extra: str = "") -> Path:
    """A minimal campaign folder with ``bench.yaml`` listing ``logs`` and the given files."""
    root.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    lines = ["campaign: %s" % root.name,
             "vehicle:", "  mass: {value: 1.903, unit: kg}", "  arm_length: {value: 0.3, unit: m}",
             "propeller:", "  radius: {value: 0.127, unit: m}",
             "conditions:", "  air_density: {value: 1.225, unit: kg/m^3}",
             "battery:", "  nominal_voltage: {value: 11.1, unit: V}"]
    lines.append("logs:")
    for l in logs:
        lines.append("  - {" + ", ".join(f"{k}: {v}" for k, v in l.items()) + "}")
    (root / "bench.yaml").write_text("\n".join(lines) + "\n" + textwrap.dedent(extra), encoding="utf-8")
    return root


def tree_hash(root: Path) -> dict:
    """{relative path: sha256 of the file (or 'dir')} of everything under ``root``: outputs kept byte-identical."""
    return {str(p.relative_to(root)): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir")
            for p in sorted(root.rglob("*"))}

