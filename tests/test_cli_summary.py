"""What a run says: the end-of-run summary (text and --json), -q keeping warnings, --strict on an
empty or failed run, each command's own lines, and the CLI's conventions (--version, each
sub-command's usage with "did you mean", show-key hints, scenario descriptions)."""
import argparse
import json
import re
import shutil
from pathlib import Path

import pytest
import yaml

from campaign_helpers import FIXTURES

STAND = FIXTURES / "stand_campaign"
ROOT = Path(__file__).resolve().parents[1]
#: the synthetic stand log's truth (tests/fixtures/stand_campaign/bench.yaml header)
TRUE_C_T = 0.0135


def _stand_only(tmp_path) -> Path:
    """The one-log stand fixture without its vehicle block: a stand-only campaign."""
    camp = tmp_path / "stand_only"
    shutil.copytree(STAND, camp)
    bench = yaml.safe_load((camp / "bench.yaml").read_text(encoding="utf-8"))
    bench.pop("vehicle")
    bench["settings"].pop("hover")
    (camp / "bench.yaml").write_text(yaml.safe_dump(bench, sort_keys=False), encoding="utf-8")
    return camp


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    """One quiet run of the stand-only campaign: (campaign, out, code, stdout, stderr)."""
    import contextlib
    import io

    from aliv3_ident.pipeline.cli import main

    tmp = tmp_path_factory.mktemp("stand")
    camp, out = _stand_only(tmp), tmp / "out"
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        code = main(["run", "--campaign", str(camp), "--out", str(out), "-q", "-j", "1"])
    return camp, out, code, o.getvalue(), e.getvalue()


def test_run_prints_the_identified_numbers_and_where_the_outputs_are(stand_run):
    camp, out, code, stdout, _ = stand_run
    assert code == 0
    m = re.search(r"^\s+C_T = ([0-9.e+-]+) ± ([0-9.e+-]+)", stdout, flags=re.M)
    assert m, stdout
    assert float(m.group(1)) == pytest.approx(TRUE_C_T, rel=0.01)
    assert re.search(r"^\s+K_T = [0-9.e+-]+ ± [0-9.e+-]+ N\*s\^2/rad\^2", stdout, flags=re.M)
    assert re.search(r"motor 1: omega/V = \([0-9.e+-]+ ± [0-9.e+-]+ rad/s/\(V\*us\)\) \* PWM", stdout)
    assert "validation verdict: none" in stdout
    assert f"outputs in {out}" in stdout and str(out / "report.html") in stdout


def test_quiet_hides_progress_but_keeps_warnings(stand_run):
    _, _, _, stdout, stderr = stand_run
    assert "running ..." not in stdout + stderr and "progress" not in stdout + stderr
    assert "warning [propellers]" in stderr


def test_json_is_one_object_with_the_same_numbers(stand_run, cli):
    camp, out, _, _, _ = stand_run
    code, stdout, stderr = cli("run", "--campaign", camp, "--out", out, "--json", "-j", "1")
    assert code == 0, stderr
    s = json.loads(stdout)
    ct = next(e for e in s["identified"] if e["key"] == "propeller.C_T")
    assert ct["value"] == pytest.approx(TRUE_C_T, rel=0.01) and ct["unit"] == "1" and ct["stderr"] > 0
    assert s["verdict"] is None and "validate" in s["skipped"]
    assert s["outputs"]["params"] == str(out / "params.yaml")


def test_show_suggests_the_closest_key(stand_run, cli):
    _, out, _, _, _ = stand_run
    code, _, err = cli("show", "propeller.C_t", "--campaign", STAND, "--out", out)
    assert code == 1 and "did you mean 'propeller.C_T'?" in err


def test_nothing_identified_warns_and_strict_exits_3(tmp_path, cli):
    camp = tmp_path / "empty"
    camp.mkdir()
    (camp / "bench.yaml").write_text("campaign: empty\nlogs: []\n", encoding="utf-8")
    code, stdout, err = cli("run", "--campaign", camp, "--out", tmp_path / "o", "-q", "-j", "1")
    assert code == 0 and "nothing was identified" in err and "nothing was identified" in stdout
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "o", "-q", "-j", "1", "--strict")
    assert code == 3 and "--strict: nothing was identified" in err


def _fake_out(tmp_path, verdict="FAIL"):
    out = tmp_path / "out"
    (out / "stages" / "validate").mkdir(parents=True)
    (out / "params.yaml").write_text(yaml.safe_dump({"campaign": "c", "vehicle": {"inertia": {
        "Ixx": {"value": 0.0365, "unit": "kg*m^2", "stderr": 0.0003, "stage": "inertia"}}}}), encoding="utf-8")
    crit = {"thrust_to_weight": {"value": 0.734, "limit": 1.3, "pass": False, "group": "feasibility", "unit": "1"}}
    (out / "stages" / "validate" / "result.json").write_text(json.dumps(
        {"results": {"verdict": verdict, "criteria": crit, "failed": ["thrust_to_weight"]}}), encoding="utf-8")
    return out


def test_strict_prints_each_failed_criterion_before_exit_3(tmp_path, capsys):
    from aliv3_ident.pipeline.cli import _report_run

    out = _fake_out(tmp_path)
    code = _report_run(out, argparse.Namespace(command="validate", strict=True, json=False), ["validate"])
    cap = capsys.readouterr()
    assert code == 3
    assert "failed thrust_to_weight: 0.734 (limit 1.3)" in cap.err
    assert "validation verdict: FAIL" in cap.out and "inertia: Ixx 0.0365 ± 0.0003 kg*m^2" in cap.out


def test_montecarlo_and_export_print_their_results(tmp_path, capsys):
    from aliv3_ident.pipeline.cli import _report_run

    out = _fake_out(tmp_path, "PASS")
    (out / "stages" / "montecarlo").mkdir()
    (out / "stages" / "montecarlo" / "result.json").write_text(json.dumps({"results": {"montecarlo": {"controllers": {
        "lqi": {"n": 200, "n_success": 199, "success_rate": 0.995, "ci95": [0.9724, 0.9991]}}}}}), encoding="utf-8")
    (out / "stages" / "export").mkdir()
    (out / "stages" / "export" / "result.json").write_text(json.dumps({"results": {"exports": {
        "files": ["exports/c.json", "exports/c_params.m"]}}}), encoding="utf-8")
    assert _report_run(out, argparse.Namespace(command="montecarlo", json=False), ["montecarlo"]) == 0
    assert "lqi: success 199/200 = 0.995, Wilson 95 % [0.972, 0.999]" in capsys.readouterr().out
    assert _report_run(out, argparse.Namespace(command="export", json=False), ["export"]) == 0
    assert f"exported: {out / 'exports/c.json'}, {out / 'exports/c_params.m'}" in capsys.readouterr().out


def test_version_names_package_and_code_hash(capsys):
    from aliv3_ident import __version__
    from aliv3_ident.pipeline.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert re.fullmatch(rf"\S+ {re.escape(__version__)} \(code [0-9a-f]{{12}}\)\n", capsys.readouterr().out)


def test_bad_flag_shows_the_subcommands_usage_with_a_hint(capsys):
    from aliv3_ident.pipeline.cli import main

    with pytest.raises(SystemExit) as e:
        main(["simulate", "--scenaro", "hover6"])
    err = capsys.readouterr().err
    assert e.value.code == 2
    assert re.search(r"usage: \S+ simulate ", err) and "did you mean --scenario?" in err
    with pytest.raises(SystemExit):
        main(["rnu"])
    assert "did you mean 'run'?" in capsys.readouterr().err


def test_program_name_follows_argv0(monkeypatch):
    from aliv3_ident.pipeline import cli

    monkeypatch.setattr("sys.argv", ["/usr/local/bin/aliv3-ident", "run"])
    assert cli.build_parser().prog == "aliv3-ident"
    monkeypatch.setattr("sys.argv", ["pipeline.py"])
    assert cli.build_parser().prog == "pipeline.py"


def test_unknown_scenario_is_an_option_not_a_column(cli):
    code, _, err = cli("simulate", "--scenario", "hover7", "--campaign", STAND)
    assert code == 2 and "option --scenario" in err and "column" not in err and "did you mean 'hover6'" in err


def test_every_scenario_is_described(cli):
    code, stdout, _ = cli("simulate", "--list-scenarios", "--campaign", STAND)
    lines = dict(line.split(None, 1) for line in stdout.splitlines())
    from sim.analysis.scenarios import SCENARIOS
    assert set(SCENARIOS) <= set(lines) and len(lines) >= 12
    assert not any(d.strip() in ("", "Chapter 4 scenario") for d in lines.values())
    assert len(set(lines.values())) == len(lines)


def test_the_program_exits_with_mains_code_after_flushing_and_atexit(tmp_path):
    """``pipeline.py`` (cli.console) skips Python's teardown: its exit code is main's, a pipe gets
    every line, and the atexit handlers still run."""
    import subprocess
    import sys

    code = ("import atexit\n"
            "from aliv3_ident.pipeline import cli\n"
            "atexit.register(lambda: print('atexit ran', flush=True))\n"
            f"cli.console(['list', '--campaign', {str(STAND)!r}, '--out', {str(tmp_path / 'out')!r}])\n"
            "print('not reached')\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[-1] == "atexit ran" and "not reached" not in out.stdout
    assert any(line.startswith("motors") for line in lines)
    bad = subprocess.run([sys.executable, str(ROOT / "pipeline.py"), "list", "--campaign", str(tmp_path / "none")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "none" in bad.stderr
