"""``init DIR``: a bench.yaml draft from the logs of a folder, that ``run`` accepts as it is."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

FIX = Path(__file__).resolve().parent / "fixtures"


def _entries(folder: Path) -> dict:
    bench = yaml.safe_load((folder / "bench.yaml").read_text())
    return {e["path"]: e for e in bench["logs"]}


def test_init_on_stand_logs_and_a_catalogue_then_run(tmp_path, cli):
    camp = tmp_path / "bench_logs"
    (camp / "stand").mkdir(parents=True)
    shutil.copy(FIX / "stand_traps" / "motor1_2s.csv", camp / "stand" / "a.csv")
    shutil.copy(FIX / "stand" / "steps_gf.csv", camp / "stand" / "b.csv")
    shutil.copy(FIX / "catalogue_campaign" / "apc_10x4.7_static_lf.txt", camp)
    (camp / "notes.md").write_text("bench notes\n")
    code, out, err = cli("init", camp)
    assert code == 0, err
    e = _entries(camp)
    assert e["stand/a.csv"] == {"name": "a", "kind": "thrust_stand", "format": "rcbenchmark", "path": "stand/a.csv",
                                "motor": 1}
    assert e["stand/b.csv"]["motor"] == 2 and e["apc_10x4.7_static_lf.txt"]["kind"] == "propeller_catalogue"
    text = (camp / "bench.yaml").read_text()
    assert "GUESS: one motor per thrust-stand log" in text and "# vehicle:" in text
    assert "notes.md" in text.split("no reader recognised")[1]
    bench = yaml.safe_load(text)
    assert "vehicle" not in bench                      # stand-only: runs without a vehicle to fill in
    code, out, err = cli("run", "-q", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 0, err
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    assert set(p["motors"]) == {"1", "2"} and "K_T" in p["propeller"]


def _dataflash(path: Path, n: int = 1500) -> None:
    """A DataFlash log at rest, 50 Hz: IMU and BARO with white noise, MAG all zero (not logged)."""
    import struct

    import numpy as np
    from test_sensor_readers import _df_fmt

    rng = np.random.default_rng(5)
    out = _df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    out += _df_fmt(129, "IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    out += _df_fmt(130, "BARO", "Qfff", "TimeUS,Alt,Press,Temp")
    out += _df_fmt(131, "MAG", "Qhhh", "TimeUS,MagX,MagY,MagZ")
    for i in range(n):
        t = 5_000_000 + 20_000 * i
        g, a = 1e-3 * rng.standard_normal(3), 0.02 * rng.standard_normal(3) + [0.0, 0.0, -9.80665]
        out += b"\xa3\x95\x81" + struct.pack("<Qffffff", t, *g, *a)
        if i % 5 == 0:
            out += b"\xa3\x95\x82" + struct.pack("<Qfff", t, 1.5, 101000.0 + rng.standard_normal(), 25.0)
            out += b"\xa3\x95\x83" + struct.pack("<Qhhh", t, 0, 0, 0)
    path.write_bytes(out)


def _ulog(path: Path, n: int = 3000) -> None:
    """A ULog sensor_combined at rest, 250 Hz, with noise; its magnetometer y axis is held at one value."""
    import struct

    import numpy as np
    from test_sensor_readers import _ul

    rng = np.random.default_rng(6)
    out = b"\x55\x4c\x6f\x67\x01\x12\x35\x01" + struct.pack("<Q", 0)
    out += _ul("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    out += _ul("F", b"sensor_combined:uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;"
                    b"float[3] magnetometer_ga;int32_t magnetometer_timestamp_relative;")
    out += _ul("A", struct.pack("<BH", 0, 0) + b"sensor_combined")
    for i in range(n):
        g, a = 1e-3 * rng.standard_normal(3), 0.02 * rng.standard_normal(3) + [0.0, 0.0, -9.80665]
        m = [0.2 + 0.003 * rng.standard_normal(), 0.1, 0.4 + 0.003 * rng.standard_normal()]
        out += _ul("D", struct.pack("<HQ9fi", 0, 1_000_000 + 4000 * i, *g, *a, *m, 0))
    path.write_bytes(out)


def test_init_on_flight_logs_leaves_out_what_the_reader_refuses(tmp_path, cli):
    pytest.importorskip("pymavlink")
    pytest.importorskip("pyulog")
    camp = tmp_path / "imu_logs"
    camp.mkdir()
    _dataflash(camp / "ground_motors_on.BIN")
    _ulog(camp / "bench.ulg")
    code, out, err = cli("init", camp)
    assert code == 0, err
    logs = yaml.safe_load((camp / "bench.yaml").read_text())["logs"]
    assert {(x["path"], x["kind"], x["format"], x["condition"]) for x in logs} == {
        ("ground_motors_on.BIN", "imu_noise", "dataflash", "motors_on"),
        ("ground_motors_on.BIN", "baro_noise", "dataflash", "motors_on"),
        ("bench.ulg", "imu_noise", "ulog", "motors_off")}
    text = (camp / "bench.yaml").read_text()
    assert "every MAG message is zero" in text and "no valid baro samples" in text     # commented out, with why
    assert "'sensor_combined.magnetometer_ga[1] (gauss)' constant on every row" in text
    code, out, err = cli("noise", "-q", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 0, err


def test_init_never_overwrites_a_bench_yaml(tmp_path, cli):
    camp = tmp_path / "c"
    camp.mkdir()
    shutil.copy(FIX / "stand" / "steps_gf.csv", camp)
    (camp / "bench.yaml").write_text("mine\n")
    code, out, err = cli("init", camp)
    assert code == 2 and "bench.yaml" in err and "never overwrites" in err
    assert (camp / "bench.yaml").read_text() == "mine\n"
    code, out, err = cli("init", tmp_path / "missing")
    assert code == 2 and "is not a folder" in err
