"""The shape of the code: layers, no import cycles, no grab-bag modules, no outside citations, docstrings.

These tests fail when a change breaks the architecture described in docs/ARCHITECTURE.md.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aliv3_ident", "sim")
MAX_LINES = 700


def _modules():
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        yield pkg
        for m in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
            yield importlib.import_module(m.name)


def test_import_contracts_hold():
    """pyproject.toml's import-linter contracts: the layers and sim's independence."""
    pytest.importorskip("importlinter")
    from importlinter.cli import lint_imports

    assert lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True, no_logo=True) == 0


def _cycle(graph) -> list[str] | None:
    """One import cycle among the modules of ``graph`` (a grimp graph), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.find_modules_directly_imported_by(m)):
            if n not in graph.modules:
                continue
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                c = visit(n)
                if c:
                    return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph.modules):
        if m not in state:
            c = visit(m)
            if c:
                return c
    return None


def test_no_import_cycles():
    grimp = pytest.importorskip("grimp")
    graph = grimp.build_graph(*PACKAGES, cache_dir=None)
    # a package importing its own submodules (``__init__`` re-exports) is not a cycle of subjects
    for m in list(graph.modules):
        for n in list(graph.find_modules_directly_imported_by(m)):
            if n.startswith(m + ".") or m.startswith(n + "."):
                graph.remove_import(importer=m, imported=n)
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_cycle_finder_finds_a_cycle():
    """The check above can fail: a two-module cycle is found."""
    grimp = pytest.importorskip("grimp")
    g = grimp.ImportGraph()
    for m in ("a", "a.x", "a.y"):
        g.add_module(m)
    g.add_import(importer="a.x", imported="a.y")
    g.add_import(importer="a.y", imported="a.x")
    assert _cycle(g) in (["a.x", "a.y", "a.x"], ["a.y", "a.x", "a.y"])


def test_no_module_is_a_grab_bag():
    too_long = {}
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            n = len(p.read_text(encoding="utf-8").splitlines())
            if n > MAX_LINES:
                too_long[str(p.relative_to(ROOT))] = n
    assert not too_long, f"modules over {MAX_LINES} lines: {too_long}"


_OUTSIDE = re.compile(r"design\.md|known problem|\bissue\s*#?\d|\.\./shared|shared/(seeds|realdata)", re.I)


def _tracked_text_files():
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    for rel in out.stdout.splitlines():
        p = ROOT / rel
        if p.suffix in (".py", ".md", ".yaml", ".yml", ".toml", ".json", ".txt", ".cfg", "") and p.is_file():
            yield rel, p


def test_the_repository_cites_nothing_outside_itself():
    """No file refers to a design note or issue tracker a reader of the repository cannot open."""
    hits = []
    for rel, p in _tracked_text_files():
        if rel == "tests/test_architecture.py":
            continue
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if _OUTSIDE.search(line):
                hits.append(f"{rel}:{i}: {line.strip()[:100]}")
    assert not hits, "\n".join(hits)


def test_the_citation_pattern_catches_what_it_should():
    # the bad examples are assembled from parts so that this file itself cites nothing
    note, tracker, outside = "DESIGN" + ".md", "issue", "../" + "shared"
    for bad in (f"see {note} known problem 4", f"fixed in {tracker} 12", f"{outside}/realdata/imu"):
        assert _OUTSIDE.search(bad)
    for ok in ("thesis erratum E4 (docs/thesis_errata.md)", "an issue with the data", "Table 4.1"):
        assert not _OUTSIDE.search(ok)


def _public_objects():
    for mod in _modules():
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{mod.__name__}.{name}", obj


def test_every_public_function_and_class_has_a_docstring():
    missing = [n for n, o in _public_objects() if not inspect.getdoc(o)]
    assert not missing, "no docstring: " + ", ".join(missing)
