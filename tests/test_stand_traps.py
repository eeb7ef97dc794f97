"""Traps of real thrust-stand logs, on synthetic imitations (tests/fixtures/stand_traps/make_traps.py):
empty speed columns, a torque column of noise, a motor-off row that is not, a catalogue named in
millimetres, and one motor's RPM/V lines on two batteries that disagree."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from aliv3_ident.identify.stand import stand_lines, stand_steps, stand_tables
from aliv3_ident.ingest.bench_values import propeller_radius
from aliv3_ident.ingest.readers.rcbenchmark import read

FIX = Path(__file__).resolve().parent / "fixtures" / "stand_traps"
G0 = 9.80665


def _steps(fname: str, **kw):
    return stand_steps(read(FIX / fname), name=fname.split(".")[0], **kw)


def test_empty_speed_columns_are_named():
    steps, info = _steps("speed_zero_steps.csv")
    text = " ".join(info["warnings"])
    assert "'Motor Electrical Speed (RPM)' and 'Motor Optical Speed (RPM)' read 0" in text
    assert "every one of its 14 rows" in text and "no RPM/V line, no K_T" in text
    assert "speed_rad_s" not in steps              # no zero speeds passed on as if measured
    assert info["speed_columns_empty"] == ["Motor Electrical Speed (RPM)", "Motor Optical Speed (RPM)"]


def test_missing_speed_columns_are_named(tmp_path):
    src = (FIX / "speed_zero_steps.csv").read_text(encoding="utf-8-sig").splitlines()
    head = src[0].split(",")
    drop = [i for i, h in enumerate(head) if "Speed (RPM)" in h]
    rows = [",".join(c for i, c in enumerate(line.split(",")) if i not in drop) for line in src]
    (tmp_path / "nospeed.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    _, info = stand_steps(read(tmp_path / "nospeed.csv"), name="nospeed")
    assert any("has no rotor-speed column ('Motor Electrical Speed (RPM)'" in w for w in info["warnings"])


def test_a_run_on_a_log_without_speeds_says_why_nothing_was_identified(tmp_path, cli):
    camp = tmp_path / "nospeed"
    camp.mkdir()
    shutil.copy(FIX / "speed_zero_steps.csv", camp / "stand.csv")
    (camp / "bench.yaml").write_text("schema: aliv3-ident/bench/1\ncampaign: nospeed\n"
                                     "propeller: {diameter: {value: 10, unit: in}}\nlogs:\n"
                                     "  - {name: stand, kind: thrust_stand, format: rcbenchmark, path: stand.csv, motor: 1}\n")
    code, out, err = cli("propellers", "-q", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 0, err
    assert "nothing was identified" in err
    assert "'Motor Electrical Speed (RPM)' and 'Motor Optical Speed (RPM)' read 0" in err
    assert "fewer than 3 steps with the rotor turning" not in err


def test_torque_of_pure_noise_is_named_noise_not_flipped():
    steps, info = _steps("torque_noise_steps.csv")
    text = " ".join(info["warnings"])
    assert "column 'Torque (N·m)' is noise" in text and "no correlation with the rotor speed squared" in text
    assert "sign was flipped" not in text
    assert "torque_N_m" not in steps and abs(info["torque_noise"]["r"]) < 0.5


def test_a_real_torque_is_kept():
    steps, info = _steps("motor1_3s.csv")
    assert "torque_N_m" in steps and info["torque_correlation"] > 0.99
    assert not any("noise" in w for w in info["warnings"])


def test_zero_rpm_row_drawing_current_is_not_a_tare():
    steps, info = _steps("tare_turning_first_row.csv")
    assert info["tare"]["not_motor_off_lines"] == [2]
    assert "thrust_N" not in info["tare"]                       # 6.5 gf not subtracted
    assert any("line(s) 2 read rotor speed 0 but draw 0.38 A" in w for w in info["warnings"])
    assert not any(w.startswith("tare_turning_first_row: tare from") for w in info["warnings"])
    first_turning = steps[steps["pwm_us"] == 1300.0]["thrust_N"].iloc[0]
    raw = read(FIX / "tare_turning_first_row.csv")
    assert first_turning == pytest.approx(raw["thrust_N"].iloc[1])   # the thrust as logged


def test_standby_zero_rpm_row_is_still_the_tare():
    steps, info = _steps("motor1_2s.csv")
    raw = read(FIX / "motor1_2s.csv")
    assert raw["current_A"].iloc[0] < 0.15 and info["tare"]["rows"] == 1
    assert info["tare"]["thrust_N"] == pytest.approx(raw["thrust_N"].iloc[0])


def test_catalogue_named_in_millimetres():
    bench = {"logs": [{"name": "ef", "kind": "propeller_catalogue", "format": "uiuc",
                       "path": "ef_130x70_static_synth.txt"}]}
    r, src = propeller_radius(bench)
    assert r == pytest.approx(0.065) and "millimetres" in src
    r, src = propeller_radius({"logs": [dict(bench["logs"][0], path="apcsf_10x4.7_static_kt0835.txt")]})
    assert r == pytest.approx(0.127) and "inches" in src


def test_bare_size_over_30_inches_is_refused_and_mm_size_accepted():
    from aliv3_ident.core.errors import InputError

    with pytest.raises(InputError, match=r"130x70mm.*diameter: \{value: 130, unit: mm\}") as e:
        propeller_radius({"propeller": {"size": "130x70"}})
    assert e.value.column == "propeller.size"
    assert propeller_radius({"propeller": {"size": "130x70mm"}})[0] == pytest.approx(0.065)


def test_millimetre_catalogue_radius_reaches_params_yaml(tmp_path, cli):
    camp = tmp_path / "mm"
    camp.mkdir()
    shutil.copy(FIX / "ef_130x70_static_synth.txt", camp)
    (camp / "bench.yaml").write_text("schema: aliv3-ident/bench/1\ncampaign: mm\nlogs:\n"
                                     "  - {name: ef130, kind: propeller_catalogue, format: uiuc, "
                                     "path: ef_130x70_static_synth.txt}\n")
    code, out, err = cli("params", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 0, err
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    assert p["propeller"]["radius"]["value"] == pytest.approx(0.065)
    assert "millimetres" in p["propeller"]["radius"]["source"]
    # K_T = rho pi r^4 C_T with r = 65 mm (ISA density): 130 inches would give a K_T 2.6e6 times larger
    ct = p["propeller"]["C_T"]["value"]
    assert p["propeller"]["K_T"]["value"] == pytest.approx(1.225 * 3.141592653589793 * 0.065 ** 4 * ct, rel=1e-3)


def _two_logs():
    tabs = {n: read(FIX / f"{n}.csv") for n in ("motor1_2s", "motor1_3s")}
    inp = SimpleNamespace(of_kind=lambda kind: tabs if kind == "thrust_stand" else {},
                          logs={n: SimpleNamespace(meta={"motor": 1}) for n in tabs})
    return stand_tables(inp, {})


def test_two_logs_of_one_motor_whose_lines_disagree():
    steps, infos = _two_logs()
    w = [x for x in infos["motor1_3s"]["warnings"] if "disagree" in x]
    assert len(w) == 1 and "motor1_2s (8.3 V) and motor1_3s (12.5 V)" in w[0]
    cmp_ = infos["motor1_3s"]["line_comparisons"][0]
    assert 0.09 < cmp_["rel_diff"] < 0.14 and cmp_["sigmas"] > 3
    a, b = (infos[n]["rpm_per_volt_line"]["slope"] for n in ("motor1_2s", "motor1_3s"))
    assert b / a == pytest.approx(0.89, rel=0.05)             # each log keeps its own line (truth: 0.89)
    lines = stand_lines(steps, {})
    assert set(lines["1"]["per_log"]) == {"motor1_2s", "motor1_3s"}
    assert lines["1"]["per_log"]["motor1_3s"]["slope"] == pytest.approx(b)


def test_two_logs_that_agree_give_no_warning():
    tabs = {"a": read(FIX / "motor1_2s.csv"), "b": read(FIX / "motor1_2s.csv")}
    inp = SimpleNamespace(of_kind=lambda kind: tabs, logs={n: SimpleNamespace(meta={"motor": 1}) for n in tabs})
    _, infos = stand_tables(inp, {})
    assert not any("disagree" in w for i in infos.values() for w in i["warnings"])


@pytest.mark.parametrize("second, fails", [("motor1_3s.csv", True), ("motor1_2s.csv", False)])
def test_speed_other_logs_predicts_one_stand_log_by_the_others_line(tmp_path, cli, second, fails):
    """Two stand logs of motor 1: each log's speeds against the other log's RPM/V line times its voltage.

    2S and 3S lines 11 % apart fail the criterion (limit: the 4.5 % line tolerance and the resolution);
    the same log given twice predicts itself (to its own scatter) and passes.
    """
    import json

    camp = tmp_path / "two"
    camp.mkdir()
    shutil.copy(FIX / "motor1_2s.csv", camp / "a.csv")
    shutil.copy(FIX / second, camp / "b.csv")
    (camp / "bench.yaml").write_text(
        "schema: aliv3-ident/bench/1\ncampaign: two\npropeller:\n  size: \"10x4.5\"\nlogs:\n"
        "  - {name: a, kind: thrust_stand, format: rcbenchmark, path: a.csv, motor: 1}\n"
        "  - {name: b, kind: thrust_stand, format: rcbenchmark, path: b.csv, motor: 1}\n")
    code, _, err = cli("holdout", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 0, err
    h = json.loads((tmp_path / "out" / "stages" / "holdout" / "result.json").read_text())["results"]["holdout"]
    c = h["criteria"]["speed_other_logs"]
    assert c["logs"] == ["a", "b"] and c["pass"] is (not fails)
    pts = h["speed_other_logs_points"]
    assert {p["line_from"] for p in pts} == {"a", "b"}
    if fails:
        assert 0.09 < c["value"] < 0.14
    else:
        assert c["value"] < 0.01          # the line's own scatter about its steps
