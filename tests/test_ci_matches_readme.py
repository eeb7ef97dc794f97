"""`.ci/run` runs exactly the README's test command (which lists skipped tests with their reasons)."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    cmd = re.search(r"Run the tests:\n\n    (.+)\n", readme).group(1)
    assert "-rs" in cmd.split()
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert cmd in ci
