"""Thesis comparisons only when the campaign asks: bench.yaml's top-level ``compare_thesis``.

The identification stages add checks against numbers printed in the thesis (a non-null ``thesis``
field) only when the top-level key is true (a stage's own setting, where it has one, overrides it).
The default campaign sets it; a copy without it (and without the per-stage switches) must produce no
such check, and the same identified numbers.
"""

from __future__ import annotations

import json
import re
import shutil

import pytest

from campaign_helpers import THESIS_CAMPAIGN
from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import StageInput
from aliv3_ident.identify.settings import compare_thesis

IDENTIFY = ("inertia", "motors", "propellers", "hover", "holdout", "sensors", "noise")
# the stages whose default-campaign result compares with the thesis's printed numbers
COMPARING = ("inertia", "motors", "propellers", "hover", "sensors", "noise")


# ------------------------------------------------------------------------------- the switch
def test_top_level_key_decides_and_defaults_to_false():
    assert compare_thesis(StageInput()) is False
    assert compare_thesis(StageInput(bench={"compare_thesis": True})) is True
    assert compare_thesis(StageInput(bench={"compare_thesis": False}), "motors") is False


def test_a_stage_setting_overrides_the_top_level_key():
    on = StageInput(bench={"compare_thesis": False}, settings={"compare_with_thesis": True})
    off = StageInput(bench={"compare_thesis": True}, settings={"compare_with_thesis": False})
    assert compare_thesis(on, "motors") is True and compare_thesis(off, "motors") is False
    # without a stage name only the top-level key counts; the noise stage's setting has its own name
    assert compare_thesis(on) is False
    noise = StageInput(bench={}, settings={"compare_thesis": True, "compare_with_thesis": False})
    assert compare_thesis(noise, "noise", "compare_thesis") is True
    # an explicit null is no setting
    assert compare_thesis(StageInput(bench={"compare_thesis": True}, settings={"compare_with_thesis": None}),
                          "motors") is True


def test_not_a_boolean_names_the_key():
    with pytest.raises(InputError, match="true or false") as e:
        compare_thesis(StageInput(bench={"compare_thesis": "yes"}))
    assert e.value.column == "compare_thesis"
    with pytest.raises(InputError) as e:
        compare_thesis(StageInput(settings={"compare_with_thesis": 1}), "propellers")
    assert e.value.column == "settings.propellers.compare_with_thesis"


# ----------------------------------------------------------------- the default campaign, twice
def _without_compare_thesis(text: str) -> str:
    """bench.yaml without the top-level key and every per-stage switch (an emptied block goes too)."""
    text = re.sub(r"\n  hover:\n    compare_with_thesis: true\n", "\n", text)
    out = re.sub(r"(?m)^[ \t]*compare_(with_)?thesis:.*\n", "", text)
    assert "compare_" not in out
    return out


def _results(out) -> dict:
    return {st: json.loads((out / "stages" / st / "result.json").read_text(encoding="utf-8")) for st in IDENTIFY}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The identification stages of the default campaign and of a copy without compare_thesis."""
    from aliv3_ident.pipeline.cli import main

    base = tmp_path_factory.mktemp("compare_thesis")
    camp = base / "aliv3_2013"
    shutil.copytree(THESIS_CAMPAIGN, camp)
    bench = camp / "bench.yaml"
    bench.write_text(_without_compare_thesis(bench.read_text(encoding="utf-8")), encoding="utf-8")
    outs = {}
    for label, campaign in (("with", THESIS_CAMPAIGN), ("without", camp)):
        out = base / f"out_{label}"
        for target in ("holdout", "params"):
            assert main([target, "--campaign", str(campaign), "--out", str(out), "-q", "-j", "1"]) == 0
        outs[label] = out
    return outs


@pytest.mark.parametrize("stage", IDENTIFY)
def test_without_the_key_no_check_holds_a_thesis_number(runs, stage):
    res = _results(runs["without"])[stage]
    printed = [c["name"] for c in res.get("checks", []) if c.get("thesis") is not None]
    assert not printed, printed


def test_with_the_key_the_default_campaign_compares(runs):
    res = _results(runs["with"])
    for st in COMPARING:
        assert any(c.get("thesis") is not None for c in res[st]["checks"]), st


def test_the_switch_changes_only_the_checks(runs):
    w, wo = _results(runs["with"]), _results(runs["without"])
    for st in IDENTIFY:
        names_w = {c["name"] for c in w[st].get("checks", [])}
        assert {c["name"] for c in wo[st].get("checks", [])} <= names_w, st
    # the checks that compare nothing with the thesis stay (noise: synthetic logs, quantization, Allan)
    kept = {c["name"] for c in w["noise"]["checks"] if not c["name"].startswith("Table ")}
    assert kept and kept == {c["name"] for c in wo["noise"]["checks"]}
    # the identified model does not depend on the switch
    assert (runs["with"] / "params.yaml").read_bytes() == (runs["without"] / "params.yaml").read_bytes()
