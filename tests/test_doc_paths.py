"""Every repository file a doc (README.md, docs/*.md) names in backticks exists."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PREFIXES = ("aliv3_ident/", "sim/", "tests/", "data/raw/", "docs/", "benchmarks/", ".ci/")


def named_paths(text: str) -> set[str]:
    """Repository paths in backticks (no placeholders or globs)."""
    out = set()
    for m in re.finditer(r"`([^`\s]+)`", text):
        p = m.group(1).rstrip(".,:;)")
        if p.startswith(PREFIXES) and not re.search(r"[<>*{}\[\]]", p):
            out.add(p.split("#")[0].split("::")[0])
    return out


def test_every_named_file_exists():
    missing = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for p in named_paths(doc.read_text(encoding="utf-8")):
            if not (ROOT / p).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {p}")
    assert not missing, "\n".join(missing)


def test_the_check_sees_a_missing_file():
    assert named_paths("see `aliv3_ident/motors.py` and `stages/<stage>/x`") == {"aliv3_ident/motors.py"}
    assert not (ROOT / "aliv3_ident/motors.py").exists()
