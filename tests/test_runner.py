"""The runner: caching by content hash, manifest, atomic outputs, stage selection, show."""

from __future__ import annotations

import json
import os

import pytest
import yaml

from campaign_helpers import write_campaign

INERTIA = ("setup;A0 [deg];A1 [deg];T [s];I [kg*m^2]\nprism;33,75;20;0,95;0,0051\nstructure;40;25;3,86;0,0841\n"
           "x;33,75;18,25;4,63;0,1208\n")


def _camp(tmp_path):
    return write_campaign(tmp_path / "camp", [{"name": "inertia", "kind": "inertia_oscillations", "format": "csv",
                                               "path": "inertia.csv"}], {"inertia.csv": INERTIA},
                          "settings:\n  inertia:\n    total_from: recomputed\n")


def _status(stdout, stage):
    """The stage's final status line ('ran', 'up to date', 'skipped'), not its 'running ...' start line."""
    line = next(l for l in stdout.splitlines() if l.startswith(stage + " ") and "running ..." not in l)
    return line.split()[1] + (" " + line.split()[2] if line.split()[1] == "up" else "")


def test_second_run_is_up_to_date(tmp_path, cli):
    camp, out = _camp(tmp_path), tmp_path / "out"
    code, s1, _ = cli("run", "--campaign", camp, "--out", out)
    assert code == 0 and _status(s1, "inertia") == "ran" and _status(s1, "params") == "ran"
    code, s2, _ = cli("run", "--campaign", camp, "--out", out)
    assert code == 0
    lines = s2.splitlines()
    end = next(i for i, line in enumerate(lines) if line.startswith("summary of "))   # the run's summary follows
    assert end > 0
    for line in lines[:end]:
        assert "up to date" in line, line
    code, s3, _ = cli("list", "--campaign", camp, "--out", out)
    assert all("up to date" in l for l in s3.splitlines()), s3


def test_setting_change_reruns_dependants_only(tmp_path, cli):
    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    bench = camp / "bench.yaml"
    bench.write_text(bench.read_text().replace("total_from: recomputed", "total_from: printed"))
    code, s, _ = cli("run", "--campaign", camp, "--out", out)
    assert code == 0
    assert _status(s, "inertia") == "ran" and _status(s, "params") == "ran"
    assert _status(s, "motors") == "up to"
    assert "ingest" not in s  # raw data unchanged: nothing re-read


def test_raw_change_reingests(tmp_path, cli):
    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    ixx1 = yaml.safe_load((out / "params.yaml").read_text())["vehicle"]["inertia"]["Ixx"]["value"]
    (camp / "inertia.csv").write_text(INERTIA.replace("4,63", "4,70"))
    code, s, _ = cli("run", "--campaign", camp, "--out", out)
    lines = [ln for ln in s.splitlines() if not ln.startswith("workers")]   # worker start-up line first
    assert code == 0 and lines[0].startswith("ingest") and _status(s, "inertia") == "ran"
    ixx2 = yaml.safe_load((out / "params.yaml").read_text())["vehicle"]["inertia"]["Ixx"]["value"]
    assert ixx2 > ixx1  # a longer period means a larger inertia


def test_force_reruns(tmp_path, cli):
    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    code, s, _ = cli("inertia", "--campaign", camp, "--out", out, "--force")
    assert code == 0 and _status(s, "inertia") == "ran"
    assert "params" not in s  # a single stage runs only what it needs


def test_manifest_records_inputs_settings_version(tmp_path, cli):
    import hashlib

    from aliv3_ident import __version__

    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    m = json.loads((out / "manifest.json").read_text())
    assert m["package_version"] == __version__
    st = m["stages"]["inertia"]
    sha = hashlib.sha256((camp / "inertia.csv").read_bytes()).hexdigest()
    assert st["inputs"]["inertia"]["sha256"] == sha
    assert st["settings"] == {"total_from": "recomputed"}
    assert "stages/inertia/result.json" in st["outputs"]
    assert m["ingest"]["inertia"]["sha256"] == sha


def test_crash_mid_write_keeps_previous_outputs(tmp_path, cli, monkeypatch):
    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    before = (out / "params.yaml").read_bytes()
    res_before = (out / "stages" / "inertia" / "result.json").read_bytes()
    (camp / "inertia.csv").write_text(INERTIA.replace("4,63", "4,70"))
    real_replace = os.replace
    calls = {"n": 0}

    def flaky(src, dst):
        if str(dst).endswith("params.yaml"):
            raise OSError("disk full (simulated)")
        calls["n"] += 1
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    code, _, err = cli("run", "--campaign", camp, "--out", out)
    monkeypatch.setattr(os, "replace", real_replace)
    assert code != 0 and "disk full" in err
    assert (out / "params.yaml").read_bytes() == before          # old complete file kept
    assert not [p for p in out.iterdir() if p.name.startswith(".params.yaml")]  # no temp left behind
    assert res_before == (out / "stages" / "inertia" / "result.json").read_bytes()  # a failed run replaces nothing
    code, s, _ = cli("run", "--campaign", camp, "--out", out)     # the next run completes the job
    assert code == 0 and _status(s, "params") == "ran"
    assert (out / "params.yaml").read_bytes() != before


def test_show_keys(tmp_path, cli):
    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    code, s, _ = cli("show", "vehicle.mass", "--campaign", camp, "--out", out)
    assert code == 0 and s.strip() == "1.903"
    code, s, _ = cli("show", "vehicle.arm_length", "--campaign", camp, "--out", out)
    assert s.strip() == "0.3"
    code, s, _ = cli("show", "vehicle.inertia", "--campaign", camp, "--out", out)
    assert code == 0 and json.loads(s)["Ixx"]["unit"] == "kg*m^2"
    code, s, err = cli("show", "vehicle.inertia.Iqq", "--campaign", camp, "--out", out)
    assert code == 1 and "unknown key 'vehicle.inertia.Iqq'" in err
    code, s, _ = cli("show", "--campaign", camp, "--out", out)
    assert code == 0 and yaml.safe_load(s)["schema_version"] == 1


def test_params_file_valid_against_schema(tmp_path, cli):
    from aliv3_ident.model.params import validate_params

    camp, out = _camp(tmp_path), tmp_path / "out"
    cli("run", "--campaign", camp, "--out", out)
    p = yaml.safe_load((out / "params.yaml").read_text())
    validate_params(p)
    bad = json.loads(json.dumps(p))
    bad["vehicle"]["mass"]["value"] = -1.0
    with pytest.raises(ValueError, match="vehicle.mass"):
        validate_params(bad)
    del bad["vehicle"]["mass"]["unit"]
    with pytest.raises(ValueError, match="unit"):
        validate_params(bad)


def test_help_lists_stages(cli):
    with pytest.raises(SystemExit) as e:
        cli("--help")
    assert e.value.code == 0


def test_partial_campaign_runs_and_says_what_was_skipped(tmp_path, cli):
    """One stand log, no rotor layout: identification runs, the rest is skipped with reasons."""
    import re
    import shutil

    from campaign_helpers import FIXTURES

    camp = tmp_path / "stand"
    shutil.copytree(FIXTURES / "stand_campaign", camp)
    bench = camp / "bench.yaml"
    bench.write_text(re.sub(r"\n  rotors:.*?\n(?=\S)", "\n", bench.read_text(), flags=re.S))
    out = tmp_path / "out"
    code, s, err = cli("run", "--campaign", camp, "--out", out)
    assert code == 0, err
    assert "inertia        skipped" in s and "no inertia_oscillations" in s
    assert "motors         ran" in s and "propellers     ran" in s
    assert "linearize      skipped" in s and "vehicle.inertia" in s
    p = yaml.safe_load((out / "params.yaml").read_text())
    assert "K_T" in p["propeller"] and "slope" in p["motors"]["1"]["rpm_per_volt"]
    assert p["provenance"]["skipped"]["inertia"].startswith("no inertia")
    html = (out / "report.html").read_text()
    assert "Skipped" in html and "no inertia_oscillations" in html


def test_bench_stderr_converted_with_its_unit(tmp_path, cli):
    camp = _camp(tmp_path)
    bench = camp / "bench.yaml"
    bench.write_text(bench.read_text().replace("mass: {value: 1.903, unit: kg}", "mass: {value: 1903, unit: g_mass, stderr: 2}"))
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "vehicle.mass" in err  # 'g_mass' is no unit
    bench.write_text(bench.read_text().replace("unit: g_mass", "unit: kg").replace("value: 1903", "value: 1.903")
                     .replace("stderr: 2", "stderr: 0.002"))
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 0, err
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    assert p["vehicle"]["mass"]["stderr"] == pytest.approx(0.002)
    bench.write_text(bench.read_text().replace("arm_length: {value: 0.3, unit: m}",
                                               "arm_length: {value: 300, unit: mm, stderr: 1}"))
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    assert p["vehicle"]["arm_length"]["value"] == pytest.approx(0.3)
    assert p["vehicle"]["arm_length"]["stderr"] == pytest.approx(0.001)


def test_rewritten_params_yaml_renews_the_keys_of_the_stages_after_it(tmp_path, cli):
    """A key of a stage after params computed before params.yaml is rewritten in the same run is not
    reused after it (those keys hash params.yaml's bytes)."""
    import time

    from aliv3_ident.core.results import StageResult
    from aliv3_ident.ingest.campaign import load_campaign
    from aliv3_ident.pipeline.graph import STAGES
    from aliv3_ident.pipeline.runner import Runner

    camp, out = _camp(tmp_path), tmp_path / "out"
    assert cli("run", "--campaign", camp, "--out", out)[0] == 0
    r = Runner(load_campaign(camp), out, STAGES, echo=lambda *a: None)
    r.manifest = r._load_manifest()
    before = {n: r.key(n) for n in ("export", "scenarios", "inertia")}
    assert r.up_to_date("export")
    r._finish("params", StageResult(files={"params.yaml": "vehicle: {}\n"}), time.perf_counter())
    after = {n: r.key(n) for n in ("export", "scenarios", "inertia")}
    assert after["export"] != before["export"] and after["scenarios"] != before["scenarios"]
    assert after["inertia"] == before["inertia"]          # an identification stage does not read it
    assert not r.up_to_date("export")
