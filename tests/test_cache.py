"""The cache re-runs only what changed: each stage is keyed on the content it reads.

Starts from a copy of the session's one full run of the default campaign (no stage has to run
again to set up), then checks what each kind of change re-runs.
"""

from __future__ import annotations

import json
import os
import shutil

import pytest

from campaign_helpers import THESIS_CAMPAIGN

SIM = ("export", "linearize", "control", "scenarios", "realistic", "montecarlo", "tilt")


def _statuses(stdout: str) -> dict:
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and "running ..." not in line and parts[1] in ("ran", "up", "skipped"):
            out[parts[0]] = "up to date" if parts[1] == "up" else parts[1]
    return out


@pytest.fixture
def warm(default_outputs, tmp_path):
    """(campaign copy, output copy) whose manifest points at the campaign copy."""
    camp, out = tmp_path / "aliv3_2013", tmp_path / "out"
    shutil.copytree(THESIS_CAMPAIGN, camp)
    shutil.copytree(default_outputs, out)
    m = json.loads((out / "manifest.json").read_text())
    m["campaign_dir"] = os.path.relpath(camp, out)
    (out / "manifest.json").write_text(json.dumps(m))
    return camp, out


def test_nothing_changed_reruns_nothing_and_a_comment_changes_nothing(warm, cli):
    camp, out = warm
    code, s, _ = cli("run", "--campaign", camp, "--out", out)
    assert code == 0 and set(_statuses(s).values()) == {"up to date"}, s
    bench = camp / "bench.yaml"
    bench.write_text(bench.read_text(encoding="utf-8") + "# a comment added by a user\n", encoding="utf-8")
    code, s, _ = cli("run", "--campaign", camp, "--out", out)
    assert code == 0 and set(_statuses(s).values()) == {"up to date"}, s


def test_export_variant_and_run_agree(warm, cli):
    camp, out = warm
    code, s, _ = cli("export", "--format", "json", "--campaign", camp, "--out", out)
    assert code == 0 and _statuses(s)["export.format-json"] == "ran"
    assert (out / "stages" / "export.format-json" / "result.json").exists()
    code, s, _ = cli("run", "--campaign", camp, "--out", out)
    assert code == 0 and set(_statuses(s).values()) == {"up to date"}, s
    code, s, _ = cli("export", "--format", "all", "--campaign", camp, "--out", out)
    assert code == 0 and _statuses(s)["export"] == "up to date"


def test_montecarlo_default_options_and_workers_rerun_nothing_and_adhoc_is_kept_apart(warm, cli):
    camp, out = warm
    before = (out / "stages" / "montecarlo" / "result.json").read_bytes()
    for extra in (["--n", "200"], ["--workers", "2"], ["--n", "200", "--seed", "0", "--workers", "2"]):
        code, s, _ = cli("montecarlo", "--campaign", camp, "--out", out, *extra)
        assert code == 0 and _statuses(s)["montecarlo"] == "up to date", (extra, s)
    code, s, _ = cli("montecarlo", "--n", "8", "--campaign", camp, "--out", out)
    assert code == 0 and _statuses(s)["montecarlo.n-8"] == "ran"
    assert (out / "stages" / "montecarlo" / "result.json").read_bytes() == before      # pipeline's kept
    adhoc = json.loads((out / "stages" / "montecarlo.n-8" / "result.json").read_text())
    assert adhoc["results"]["montecarlo"]["n"] == 8


def test_an_edit_that_leaves_params_identical_reruns_no_simulator_stage(warm, cli):
    """A PWM-RPM (Table A.2) reading feeds the motors figures and splines, not params.yaml."""
    camp, out = warm
    params_before = (out / "params.yaml").read_bytes()
    f = camp / "pwm_rpm.csv"
    text = f.read_text(encoding="utf-8")
    assert "1150;2903" in text
    f.write_text(text.replace("1150;2903", "1150;2904", 1), encoding="utf-8")
    code, s, _ = cli("run", "--campaign", camp, "--out", out)
    st = _statuses(s)
    assert code == 0 and st["motors"] == "ran", s
    assert (out / "params.yaml").read_bytes() == params_before
    # the Monte Carlo also reads the motors and holdout results (the endurance voltage curve, the held-out
    # errors it draws): it re-runs with them; every other simulator stage reads params.yaml only
    others = [n for n in SIM if n != "montecarlo"]
    assert all(st[n] == "up to date" for n in others), {n: st[n] for n in others}
    assert st["montecarlo"] == ("ran" if "ran" in (st["motors"], st["holdout"]) else "up to date")
    # the verdict reads the holdout stage, which reads the motors results: it re-judges only if they changed
    assert st["validate"] == ("ran" if st["holdout"] == "ran" else "up to date")
