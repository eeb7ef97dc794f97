"""bench.yaml through libyaml (the fast path of ``_yaml_load``) reads exactly as through the
pure-Python loader: the same data for the default campaign, the same error text for refused input."""

from __future__ import annotations

from pathlib import Path

import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.ingest import safe_yaml
from campaign_helpers import THESIS_CAMPAIGN

pytestmark = pytest.mark.skipif(not safe_yaml._fast_yaml(), reason="PyYAML without libyaml 0.2.6+")

BENCH = THESIS_CAMPAIGN / "bench.yaml"
TEXT = BENCH.read_text(encoding="utf-8")


def _outcome(path: Path, monkeypatch, fast: bool):
    """``("ok", data)`` or ``("error", message)`` of ``_yaml_load`` on the fast or the pure-Python path."""
    monkeypatch.setattr(safe_yaml, "_YAML_FAST", fast)
    try:
        return "ok", safe_yaml._yaml_load(path)
    except InputError as e:
        return "error", str(e)


def test_default_bench_is_identical_and_takes_the_fast_path(monkeypatch):
    assert safe_yaml._PURE_YAML_ONLY.search(TEXT) is None       # else the fast path is never taken
    fast = _outcome(BENCH, monkeypatch, True)
    pure = _outcome(BENCH, monkeypatch, False)
    assert fast[0] == "ok" and fast == pure
    assert safe_yaml._libyaml_load(TEXT) == pure[1]
    # the alias *apm1 stays one shared object, as the pure-Python loader builds it
    data = fast[1]
    users = [log for log in data["logs"] if "datasheet" in log]
    assert users and all(log["datasheet"] is data["sensors"]["datasheet"] for log in users)


CASES = {
    "duplicate_key": (TEXT.replace("  name: ALIV3 tilt-quadrotor\n",
                                   "  name: ALIV3 tilt-quadrotor\n  mass: {value: 2.5, unit: kg}\n"),
                      "duplicate key 'mass'"),
    "recursive_alias": (TEXT + "loop: &loop [1, *loop]\n", "recursive alias"),
    "recursive_alias_in_mapping": ("a: &m {b: *m}\n", "recursive alias"),
    "too_deep_block": ("x:\n" + "".join("  " * i + f"k{i}:\n" for i in range(1, 52)) + "  " * 52 + "1\n",
                       "nested deeper than"),
    "too_deep_compact": ("- " * (safe_yaml.MAX_YAML_DEPTH + 1) + "1\n", "nested deeper than"),
    "alias_bomb": ('a: &a ["x","x","x","x","x","x","x","x","x"]\n'
                   + "".join(f"{c}: &{c} [" + ",".join(["*" + p] * 9) + "]\n" for p, c in zip("abcdefgh", "bcdefghi")),
                   "alias bomb"),
    "syntax": (TEXT + "broken: [1, 2\n", "invalid YAML"),
    "impossible_date": (TEXT + "date: 2013-13-45\n", "invalid YAML value"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_refused_input_gives_the_same_error(tmp_path, monkeypatch, name):
    text, fragment = CASES[name]
    path = tmp_path / "bench.yaml"
    path.write_text(text, encoding="utf-8")
    fast = _outcome(path, monkeypatch, True)
    pure = _outcome(path, monkeypatch, False)
    assert pure[0] == "error" and fragment in pure[1], pure
    assert fast == pure


@pytest.mark.parametrize("name", ["duplicate_key", "recursive_alias", "recursive_alias_in_mapping",
                                  "too_deep_block", "too_deep_compact", "alias_bomb"])
def test_fast_path_itself_refuses(name):
    """The checks run on libyaml's node tree too (the pure-Python loader then words the error)."""
    text, fragment = CASES[name]
    with pytest.raises(safe_yaml._Refused) as e:
        safe_yaml._libyaml_load(text)
    assert fragment in e.value.problem


def test_depth_limit_counts_an_alias_where_it_is_written(tmp_path, monkeypatch):
    """An alias deep inside counts one level at its place, not its anchor's content again."""
    depth = safe_yaml.MAX_YAML_DEPTH
    anchored = "a: &a " + "[" * 10 + "1" + "]" * 10 + "\n"
    for n, ok in ((depth - 2, True), (depth - 1, False)):      # the alias at depth n + 2
        path = tmp_path / "bench.yaml"
        path.write_text(anchored + "b: " + "[" * n + "*a" + "]" * n + "\n", encoding="utf-8")
        fast = _outcome(path, monkeypatch, True)
        assert fast == _outcome(path, monkeypatch, False)
        assert (fast[0] == "ok") is ok, fast


@pytest.mark.parametrize("text", ["k: [a?, b]\n", "k:\t1\n", "k: !\n", "k: |-#c\n  x\n", "k: \ufeffa\n"])
def test_text_libyaml_reads_otherwise_goes_to_the_pure_loader(tmp_path, monkeypatch, text):
    path = tmp_path / "bench.yaml"
    path.write_text(text, encoding="utf-8")
    assert safe_yaml._PURE_YAML_ONLY.search(text)
    assert _outcome(path, monkeypatch, True) == _outcome(path, monkeypatch, False)
