"""Bad input: every case exits non-zero, names file/row/column, and writes nothing."""

from __future__ import annotations

import pytest

from campaign_helpers import write_campaign

PWM_OK = "PWM [us];speed motor 1 [rpm]\n1150;2903\n1250;3686\n1350;4279\n"


def _pwm_campaign(tmp_path, text, name="pwm.csv", kind="pwm_rpm", fmt="csv", path=None, extra=""):
    return write_campaign(tmp_path / "camp", [{"name": "p", "kind": kind, "format": fmt, "path": path or name}],
                          {name: text} if text is not None else {}, extra)


CASES = [
    # id, file text, expected message fragments (file, row, column, what)
    ("unparseable_number", "PWM [us];speed motor 1 [rpm]\n1150;2903\n1250;36x86\n",
     ["pwm.csv", "row 3", "speed motor 1 [rpm]", "'36x86' is not a number"]),
    ("missing_column", "PWM [us];thrust [g]\n1150;100\n", ["pwm.csv", "row 1", "speed_motor"]),
    ("wrong_unit", "PWM [s];speed motor 1 [rpm]\n1150;2903\n", ["pwm.csv", "row 1", "PWM [s]", "wrong unit"]),
    ("unknown_unit", "PWM [us];speed motor 1 [furlongs]\n1150;2903\n",
     ["pwm.csv", "row 1", "speed motor 1 [furlongs]", "unknown unit"]),
    ("pwm_out_of_range", "PWM [us];speed motor 1 [rpm]\n1150;2903\n850;100\n",
     ["pwm.csv", "row 3", "PWM [us]", "PWM outside 900-2100"]),
    ("negative_rpm", "PWM [us];speed motor 1 [rpm]\n1150;2903\n1250;-5\n",
     ["pwm.csv", "row 3", "speed motor 1 [rpm]", "negative rotor speed"]),
    ("empty_file", "", ["pwm.csv", "empty"]),
    ("header_only", "PWM [us];speed motor 1 [rpm]\n", ["pwm.csv", "row 2", "no data rows"]),
    ("duplicate_rows", "PWM [us];speed motor 1 [rpm]\n1150;2903\n1250;3686\n1150;2903\n",
     ["pwm.csv", "row 4", "PWM [us]", "duplicate row", "row 2"]),
    ("too_many_cells", "PWM [us];speed motor 1 [rpm]\n1150;2903;77\n", ["pwm.csv", "row 2", "3 cells"]),
    ("duplicate_header", "PWM [us];PWM [us];speed motor 1 [rpm]\n1150;1150;2903\n", ["pwm.csv", "row 1", "duplicate column"]),
    ("not_utf8", None, ["pwm.csv", "not UTF-8"]),
]


@pytest.mark.parametrize("case,text,frags", CASES, ids=[c[0] for c in CASES])
def test_bad_log_file(tmp_path, cli, case, text, frags):
    camp = _pwm_campaign(tmp_path, text if text is not None else "")
    if case == "not_utf8":
        (camp / "pwm.csv").write_bytes("PWM [us];speed motor 1 [rpm]\n1150;29\xe9\n".encode("latin-1"))
    out = tmp_path / "out"
    code, stdout, err = cli("run", "--campaign", camp, "--out", out)
    assert code != 0
    for f in frags:
        assert f in err, (f, err)
    assert not (out / "tables").exists() or not any((out / "tables").iterdir())
    assert not (out / "params.yaml").exists()


def test_non_monotonic_time(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [{"name": "e", "kind": "endurance", "format": "csv", "path": "e.csv"}],
                          {"e.csv": "time [min];voltage [V]\n0,5;11,7\n1;11,6\n0,8;11,5\n"})
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2
    assert "e.csv" in err and "row 4" in err and "time [min]" in err and "backwards" in err


def test_voltage_out_of_range(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [{"name": "e", "kind": "endurance", "format": "csv", "path": "e.csv"}],
                          {"e.csv": "time [min];voltage [V]\n0,5;11,7\n1;75\n"})
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "row 3" in err and "voltage [V]" in err and "0-60 V" in err


def test_motor_id_not_integer(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [{"name": "a5", "kind": "pwm_rpm_per_volt", "format": "csv", "path": "a5.csv"}],
                          {"a5.csv": "motor;PWM [us];RPM/V [rpm/V]\n1;1150;237,1\nfour;1350;354,8\n"})
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "a5.csv" in err and "row 3" in err and "'motor'" in err and "'four' is not an integer" in err


def test_missing_log_file(tmp_path, cli):
    camp = _pwm_campaign(tmp_path, None, path="absent.csv")
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "absent.csv" in err and "file not found" in err


@pytest.mark.parametrize("field,value,frag", [
    ("kind", "pwm_rmp", "unknown kind 'pwm_rmp'"),
    ("format", "xlsx", "unknown format 'xlsx'"),
    ("path", "../outside.csv", "outside the campaign folder"),
    ("path", "/etc/passwd", "absolute"),
])
def test_bad_log_entry(tmp_path, cli, field, value, frag):
    log = {"name": "p", "kind": "pwm_rpm", "format": "csv", "path": "pwm.csv"}
    log[field] = value
    camp = write_campaign(tmp_path / "camp", [log], {"pwm.csv": PWM_OK})
    (tmp_path / "outside.csv").write_text(PWM_OK)
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2
    assert "bench.yaml" in err and f"logs[0].{field}" in err and frag in err
    assert not (tmp_path / "out").exists()


def test_symlink_escaping_campaign(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [{"name": "p", "kind": "pwm_rpm", "format": "csv", "path": "link.csv"}], {})
    (tmp_path / "secret.csv").write_text(PWM_OK)
    (camp / "link.csv").symlink_to(tmp_path / "secret.csv")
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "outside the campaign folder" in err


def test_yaml_python_tag_refused(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [], {})
    (camp / "bench.yaml").write_text("campaign: x\nvehicle: !!python/object/apply:os.system ['echo pwned']\n")
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "bench.yaml" in err and "row 2" in err and "tags are not allowed" in err


def test_duplicate_log_name(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [{"name": "p", "kind": "pwm_rpm", "format": "csv", "path": "pwm.csv"},
                                              {"name": "p", "kind": "pwm_rpm", "format": "csv", "path": "pwm.csv"}],
                          {"pwm.csv": PWM_OK})
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "logs[1].name" in err and "duplicate log name" in err


def test_missing_bench_yaml(tmp_path, cli):
    (tmp_path / "camp").mkdir()
    code, _, err = cli("run", "--campaign", tmp_path / "camp", "--out", tmp_path / "out")
    assert code == 2 and "bench.yaml" in err and "file not found" in err


def test_missing_campaign_folder(tmp_path, cli):
    code, _, err = cli("run", "--campaign", tmp_path / "nowhere")
    assert code == 2 and "nowhere" in err and "campaign folder not found" in err


def test_bench_unit_not_convertible(tmp_path, cli):
    camp = write_campaign(tmp_path / "camp", [], {})
    text = (camp / "bench.yaml").read_text().replace("mass: {value: 1.903, unit: kg}", "mass: {value: 1.903, unit: m}")
    (camp / "bench.yaml").write_text(text)
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "vehicle.mass" in err and "cannot be converted" in err


def test_inertia_amplitude_order(tmp_path, cli):
    text = ("setup;A0 [deg];A1 [deg];T [s]\nprism;33,75;20;0,95\nstructure;25;40;3,86\n")
    camp = write_campaign(tmp_path / "camp", [{"name": "i", "kind": "inertia_oscillations", "format": "csv", "path": "i.csv"}],
                          {"i.csv": text})
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "i.csv" in err and "row 3" in err and "A1 must be smaller than A0" in err


def test_bad_input_keeps_previous_outputs(thesis_campaign, tmp_path, cli):
    """The motors stage (it reads pwm_rpm.csv) and its outputs: kept whole when the log turns bad."""
    out = tmp_path / "out"
    code, _, _ = cli("motors", "--campaign", thesis_campaign, "--out", out)
    assert code == 0
    before = (out / "stages" / "motors" / "result.json").read_bytes()
    tables_before = {p.name: p.read_bytes() for p in (out / "tables").iterdir()}
    raw = thesis_campaign / "pwm_rpm.csv"
    raw_text = raw.read_text()
    raw.write_text(raw_text.replace("1150;2903", "1150;29O3"))
    code, _, err = cli("motors", "--campaign", thesis_campaign, "--out", out)
    assert code == 2 and "pwm_rpm.csv" in err and "row 4" in err
    assert (out / "stages" / "motors" / "result.json").read_bytes() == before
    assert {p.name: p.read_bytes() for p in (out / "tables").iterdir()} == tables_before
    assert raw.read_text() == raw_text.replace("1150;2903", "1150;29O3")  # raw data untouched by the program
