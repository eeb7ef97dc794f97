"""Sensor log readers: the Appendix E loggers, the generic sensor CSV, DataFlash and ULog.

Every fixture is written here (text, or binary built with struct), with values whose SI conversion is
known from the datasheet: eq. 3.9 (0.02395 m/s^2 per count) and eqs. 3.10-3.11 (0.4028 deg/s per count).
"""

from __future__ import annotations

import math
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.ingest.readers import FORMATS, get_reader
from aliv3_ident.ingest.readers.apm_logger import read_baro, read_compass, read_imu
from aliv3_ident.core.results import LogSpec
from aliv3_ident.ingest.tables import validate

DEG = math.pi / 180
RES_ACC = 3.3 * 9.81 / (4096 * 0.330)       # eq. 3.9 (0.3 V/g at 3 V, ratiometric at 3.3 V)
RES_GYR = 3.3 / (4096 * 0.002) * DEG        # eqs. 3.10-3.11 in rad/s
DATASHEET = {
    "adc": {"bits": 12, "reference_voltage": {"value": 3.3, "unit": "V"}},
    "accelerometer": {"sensitivity": {"value": 0.300, "unit": "V/g"},
                      "sensitivity_supply": {"value": 3.0, "unit": "V"}, "supply": {"value": 3.3, "unit": "V"},
                      "g": {"value": 9.81, "unit": "m/s^2"}},
    "gyroscope": {"sensitivity": {"value": 2.0, "unit": "mV/(deg/s)"}},
    "magnetometer": {"gain": {"value": 1300, "unit": "counts/gauss"}},
}
ZERO = {"gyro_x": 1676, "gyro_y": 1677, "gyro_z": 1675, "acc_x": 2048, "acc_y": 2049, "acc_z": 2460}
IMU_HEAD = "initializing test_motors\r\ngyro_z[] gyro_x[] gyro_y[] temp[°] ax[] ay[] az[] pitot\n"


def spec(path, kind="imu_noise", **meta):
    return LogSpec(Path(path).stem, kind, "x", Path(path), meta)


def imu_line(gz, gx, gy, ax, ay, az, temp=1551, pitot=0):
    return f"{gz} {gx} {gy} {temp} {ax} {ay} {az} {pitot} \r\n"


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8"))
    return p


# ------------------------------------------------------------------------ Appendix E IMU logger

def test_imu_counts_to_si_with_configured_zero(tmp_path):
    z = ZERO
    lines = [imu_line(z["gyro_z"] + 1, z["gyro_x"] + 10, z["gyro_y"] - 5, z["acc_x"] + 10, z["acc_y"],
                      z["acc_z"] - 3)] * 3
    p = write(tmp_path, "imu.log", IMU_HEAD + "".join(lines))
    df = read_imu(p, spec(p, datasheet=DATASHEET, zero=ZERO))
    assert list(df.columns[:7]) == ["time_s", "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s",
                                    "acc_x_m_s2", "acc_y_m_s2", "acc_z_m_s2"]
    r = df.iloc[0]
    assert r["gyro_x_rad_s"] == pytest.approx(10 * RES_GYR) and r["gyro_y_rad_s"] == pytest.approx(-5 * RES_GYR)
    assert r["gyro_z_rad_s"] == pytest.approx(RES_GYR)
    assert r["acc_x_m_s2"] == pytest.approx(10 * 0.02395, abs=1e-5)      # eq. 3.9's printed resolution
    assert r["acc_z_m_s2"] == pytest.approx(-3 * RES_ACC)
    assert RES_GYR / DEG == pytest.approx(0.4028, abs=5e-5)
    assert df.index.name == "line" and list(df.index) == [3, 4, 5]
    validate(df, "imu_noise")


def test_imu_zero_estimate_and_signs(tmp_path):
    rng = np.random.default_rng(0)
    rows = [imu_line(1675 + rng.integers(-2, 3), 1676 + rng.integers(-2, 3), 1677, 2048 + rng.integers(-3, 4), 2049,
                     2460 + rng.integers(-3, 4)) for _ in range(200)]
    p = write(tmp_path, "imu.log", IMU_HEAD + "".join(rows))
    df = read_imu(p, spec(p, datasheet=DATASHEET, signs={"gyro_x": -1}))
    assert df["gyro_x_rad_s"].mean() == pytest.approx(0.0, abs=1e-12)
    assert df["acc_x_m_s2"].mean() == pytest.approx(0.0, abs=1e-12)
    assert df["acc_z_m_s2"].mean() == pytest.approx(9.81)               # level, thesis 'a = S g' sign
    ref = read_imu(p, spec(p, datasheet=DATASHEET))
    assert np.allclose(df["gyro_x_rad_s"], -ref["gyro_x_rad_s"])


def test_imu_skips_echo_lines_and_synthesizes_time(tmp_path):
    echo = ("I have received: 49\nI have received: 53\n"
            "I am printing the entire string\r\n15\r\nPrinting the value: \r\n15\r\nValue is NOT between 900 and 2100\r\n"
            "Error with the input\r\n")
    z = ZERO
    d = imu_line(z["gyro_z"], z["gyro_x"], z["gyro_y"], z["acc_x"], z["acc_y"], z["acc_z"])
    text = IMU_HEAD + d + "I have received: 49\n" + d + "I have received: 53\n" + d + echo[40:] + d * 3
    p = write(tmp_path, "imu.log", text)
    df = read_imu(p, spec(p, datasheet=DATASHEET))
    assert len(df) == 6
    assert df.attrs["skipped"] == {"startup": 2, "echo": 8, "garbled": 0}
    assert int(df["skipped_lines"].sum()) == 10
    assert "synthesized" in df.attrs["headers"]["time_s"]
    # one 500 ms delay per echo pass; 21 ms (the sketch's '> 20' on integer millis) between records
    assert np.allclose(np.diff(df["time_s"]), [0.5, 0.5, 0.5, 0.021, 0.021])
    df2 = read_imu(p, spec(p, datasheet=DATASHEET, period_ms=20, echo_delay_ms=250))
    assert np.allclose(np.diff(df2["time_s"]), [0.25, 0.25, 0.25, 0.02, 0.02])


def test_imu_capture_with_a_time_column(tmp_path):
    z = ZERO
    d = imu_line(z["gyro_z"], z["gyro_x"], z["gyro_y"], z["acc_x"], z["acc_y"], z["acc_z"])
    text = "100 initializing test_motors\n101 gyro_z[] gyro_x[] gyro_y[] temp[°] ax[] ay[] az[] pitot\n" + \
        "".join(f"{1000 + 21 * i} {d}" for i in range(5)) + "2000 I have received: 50\n" + f"2600 {d}"
    p = write(tmp_path, "imu.log", text)
    df = read_imu(p, spec(p, datasheet=DATASHEET, time_column="ms"))
    assert np.allclose(df["time_s"], [0, 0.021, 0.042, 0.063, 0.084, 1.6])
    assert "time column" in df.attrs["headers"]["time_s"]


def test_imu_errors_name_row_and_column(tmp_path):
    z = ZERO
    good = imu_line(z["gyro_z"], z["gyro_x"], z["gyro_y"], z["acc_x"], z["acc_y"], z["acc_z"])
    p = write(tmp_path, "a.log", IMU_HEAD + good + imu_line(1, 2, 3, 4, 5, 5000))
    with pytest.raises(InputError, match="outside the 12-bit ADC range") as e:
        read_imu(p, spec(p, datasheet=DATASHEET))
    assert e.value.row == 4 and e.value.column == "acc_z"
    p = write(tmp_path, "b.log", IMU_HEAD + good * 3 + "12 x3 4\n" * 4 + good)
    with pytest.raises(InputError, match="neither imu records nor the sketch's echo lines") as e:
        read_imu(p, spec(p, datasheet=DATASHEET))
    assert e.value.row == 6
    with pytest.raises(InputError, match="datasheet: \\*apm1") as e:
        read_imu(p, spec(p))
    assert e.value.column == "datasheet"
    p = write(tmp_path, "c.log", IMU_HEAD + "I have received: 49\n")
    with pytest.raises(InputError, match="no imu records"):
        read_imu(p, spec(p, datasheet=DATASHEET))
    p = write(tmp_path, "d.log", "")
    with pytest.raises(InputError, match="empty"):
        read_imu(p, spec(p, datasheet=DATASHEET))


def test_imu_tolerates_a_truncated_first_record_and_junk_bytes(tmp_path):
    z = ZERO
    good = imu_line(z["gyro_z"], z["gyro_x"], z["gyro_y"], z["acc_x"], z["acc_y"], z["acc_z"])
    p = tmp_path / "j.log"
    p.write_bytes(b"\xff\xfe77 1676\r\n" + IMU_HEAD.encode() + good.encode() * 400 + b"1676 16\r\n" + good.encode())
    df = read_imu(p, spec(p, datasheet=DATASHEET))
    assert len(df) == 401 and df.attrs["skipped"]["garbled"] == 1 and df.attrs["skipped"]["startup"] == 3


# ------------------------------------------------------------------------ compass and barometer loggers

def test_compass_glued_header_field_order_and_units(tmp_path):
    # the sketch prints the header without a newline, then heading, Mag_Y, Mag_X, Mag_Z
    text = ("initializing test_motors_compas\r\nRumoMagnetico[0] Raw_X Raw_Y Raw_Z179.50 -3 -325 494\r\n"
            "-179.80 1 -325 495\r\nI have received: 49\n-179.90 0 -326 494\r\n")
    p = write(tmp_path, "c.log", text)
    df = read_compass(p, spec(p, "compass_noise", datasheet=DATASHEET))
    assert len(df) == 3 and df.index[0] == 2
    assert df["heading_rad"].tolist() == pytest.approx(np.radians([179.5, -179.8, -179.9]).tolist())
    assert df["mag_x_T"].iloc[0] == pytest.approx(-325 / 1300 * 1e-4)     # Mag_X is the third field
    assert df["mag_y_T"].iloc[0] == pytest.approx(-3 / 1300 * 1e-4)
    assert np.allclose(np.diff(df["time_s"]), [0.101, 0.5])
    validate(df, "compass_noise")
    raw = read_compass(p, spec(p, "compass_noise"))                      # no datasheet: counts
    assert "mag_x_counts" in raw.columns and raw["mag_x_counts"].iloc[0] == -325
    bad = write(tmp_path, "d.log", "RumoMagnetico[0] Raw_X Raw_Y Raw_Z\r\n720.00 1 2 3\r\n")
    with pytest.raises(InputError, match="not an angle") as e:
        read_compass(bad, spec(bad, "compass_noise"))
    assert e.value.row == 2


def test_baro_logger(tmp_path):
    text = "initializing test_motors_baro\r\nPressure[Pa] Temperature[°C] Altitude[m]\n" + \
        "100600 24.50 60.54\r\n100602 24.60 60.37\r\nValue is between 900 and 2100\r\n100598 24.50 60.70\r\n"
    p = write(tmp_path, "b.log", text)
    df = read_baro(p, spec(p, "baro_noise"))
    assert df["pressure_Pa"].tolist() == [100600, 100602, 100598]
    assert df["temperature_K"].iloc[1] == pytest.approx(297.75)
    assert df["altitude_m"].iloc[0] == pytest.approx(60.54)
    assert 44330 * (1 - (100600 / 101325) ** 0.190295) == pytest.approx(60.54, abs=0.01)   # the sketch's formula
    validate(df, "baro_noise")
    bad = write(tmp_path, "c.log", "Pressure[Pa] Temperature[°C] Altitude[m]\n1006 24.5 60\r\n")
    with pytest.raises(InputError, match="outside 10-120 kPa") as e:
        read_baro(bad, spec(bad, "baro_noise"))
    assert e.value.row == 2


# ------------------------------------------------------------------------ generic sensor CSV

def test_sensor_csv_suffix_units_and_aliases(tmp_path):
    p = write(tmp_path, "s.csv", "timestamp_us,gx_deg_s,gy_rad_s,gz_rad_s,ax_g,ay_m_s2,az_m_s2,mx_mGauss,press_hPa,"
                                 "temp_C,motor_pwm_mean_us\n1000000,1.0,0,0,1,0,-9.8,250,1006.5,25,1169\n"
                                 "1020000,2.0,0,0,0,0,-9.8,251,1006.4,25,1169\n")
    df = get_reader("sensor_csv")(p, None)
    assert list(df.columns) == ["time_s", "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s", "acc_x_m_s2", "acc_y_m_s2",
                                "acc_z_m_s2", "mag_x_T", "pressure_Pa", "temperature_K", "motor_pwm_mean_us"]
    assert df["time_s"].tolist() == pytest.approx([1.0, 1.02])
    assert df["gyro_x_rad_s"].iloc[1] == pytest.approx(2 * DEG)
    assert df["acc_x_m_s2"].iloc[0] == pytest.approx(9.80665)        # 'g' of an acceleration column
    assert df["mag_x_T"].iloc[0] == pytest.approx(250e-7)
    assert df["pressure_Pa"].iloc[0] == pytest.approx(100650.0)
    assert df["temperature_K"].iloc[0] == pytest.approx(298.15)
    validate(df, "imu_noise")
    assert FORMATS["sensor_csv"].endswith("sensor_csv:read")


def test_sensor_csv_bracket_headers_and_decimal_commas(tmp_path):
    p = write(tmp_path, "s.csv", "time [ms];heading [deg];alt [m]\n0;10,5;1,25\n100;10,6;1,30\n")
    df = get_reader("sensor_csv")(p, None)
    assert list(df.columns) == ["time_s", "heading_rad", "altitude_m"]
    assert df["heading_rad"].tolist() == pytest.approx([10.5 * DEG, 10.6 * DEG])
    assert df.attrs["headers"]["heading_rad"] == "heading [deg]"


def test_sensor_csv_errors(tmp_path):
    r = get_reader("sensor_csv")
    p = write(tmp_path, "a.csv", "gx_rad_s,gy_rad_s\n1,2\n")
    with pytest.raises(InputError, match="needs a time column"):
        r(p, None)
    p = write(tmp_path, "b.csv", "t_s,gx_rad_s,gyro_x [deg/s]\n0,1,2\n")
    with pytest.raises(InputError, match="duplicate column 'gyro_x_rad_s'") as e:
        r(p, None)
    assert e.value.column == "gyro_x [deg/s]"
    p = write(tmp_path, "c.csv", "t_s,gx_rad_s\n0,1\n0.02,abc\n")
    with pytest.raises(InputError, match="'abc' is not a number") as e:
        r(p, None)
    assert (e.value.row, e.value.column) == (3, "gx_rad_s")
    p = write(tmp_path, "d.csv", "t [h],gx_rad_s\n0,1\n")
    with pytest.raises(InputError, match="time unit"):
        r(p, None)


# ------------------------------------------------------------------------ DataFlash and ULog (binary fixtures)

def _df_fmt(typ, name, fmt, cols):
    sizes = {"Q": 8, "f": 4, "B": 1, "I": 4, "n": 4, "N": 16, "Z": 64, "h": 2}
    length = 3 + sum(sizes[c] for c in fmt)
    return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", typ, length, name.encode(), fmt.encode(), cols.encode())


def write_dataflash(path, n=200, mag_zero=False):
    out = _df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    out += _df_fmt(129, "IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    out += _df_fmt(130, "BARO", "Qfff", "TimeUS,Alt,Press,Temp")
    out += _df_fmt(131, "MAG", "Qhhh", "TimeUS,MagX,MagY,MagZ")
    for i in range(n):
        t = 5_000_000 + 20_000 * i + (2_000_000 if i >= n // 2 else 0)      # a 2 s gap in the middle
        out += b"\xa3\x95\x81" + struct.pack("<Qffffff", t, 0.001 * (i % 3), 0.0, 0.0, 0.1, 0.0, -9.8)
        if i % 5 == 0:
            out += b"\xa3\x95\x82" + struct.pack("<Qfff", t, 1.5, 101000.0 + i % 2, 25.0)
            out += b"\xa3\x95\x83" + struct.pack("<Qhhh", t, *((0, 0, 0) if mag_zero else (200, -50 + i % 2, 400)))
    Path(path).write_bytes(out)


def _ul(t, payload):
    return struct.pack("<HB", len(payload), ord(t)) + payload


def write_ulog(path, n=300):
    out = b"\x55\x4c\x6f\x67\x01\x12\x35\x01" + struct.pack("<Q", 0)
    out += _ul("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    out += _ul("F", b"sensor_combined:uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;"
                    b"float[3] magnetometer_ga;int32_t magnetometer_timestamp_relative;")
    out += _ul("A", struct.pack("<BH", 0, 0) + b"sensor_combined")
    for i in range(n):
        t = 1_000_000 + 4000 * i
        held = i // 5 * 5                                                  # magnetometer updates every 5th row
        out += _ul("D", struct.pack("<HQ9fi", 0, t, 0.002 * (i % 2), 0, 0, 0, 0, -9.8, 0.2 + 0.001 * held, 0.1, 0.4,
                                    -4000 * (i - held)))
    Path(path).write_bytes(out)


def test_dataflash_reader(tmp_path):
    pytest.importorskip("pymavlink")
    p = tmp_path / "log.bin"
    write_dataflash(p)
    df = get_reader("dataflash")(p, spec(p, "imu_noise"))
    assert len(df) == 200 and df["time_s"].iloc[0] == pytest.approx(5.0)
    assert df["acc_z_m_s2"].iloc[0] == pytest.approx(-9.8, rel=1e-6)       # specific force, as logged
    assert df.attrs["headers"]["gyro_x_rad_s"] == "IMU.GyrX"
    validate(df, "imu_noise")
    from aliv3_ident.identify.noise_stats import time_base

    tb = time_base(df["time_s"].to_numpy())
    assert tb["rate_hz"] == pytest.approx(50.0) and len(tb["gaps"]) == 1
    w = get_reader("dataflash")(p, spec(p, "imu_noise", window_s=[0, 1.0]))
    assert len(w) == 51
    b = get_reader("dataflash")(p, spec(p, "baro_noise"))
    assert list(b.columns) == ["time_s", "pressure_Pa", "altitude_m", "temperature_K"] and len(b) == 40
    m = get_reader("dataflash")(p, spec(p, "compass_noise"))
    assert m["mag_x_T"].iloc[0] == pytest.approx(200e-7)                  # milligauss -> tesla
    write_dataflash(tmp_path / "z.bin", mag_zero=True)
    with pytest.raises(InputError, match="every MAG message is zero"):
        get_reader("dataflash")(tmp_path / "z.bin", spec(tmp_path / "z.bin", "compass_noise"))
    with pytest.raises(InputError, match="no IMU messages \\(instance 1\\)"):
        get_reader("dataflash")(p, spec(p, "imu_noise", instance=1))


def test_ulog_reader(tmp_path):
    pytest.importorskip("pyulog")
    p = tmp_path / "log.ulg"
    write_ulog(p)
    df = get_reader("ulog")(p, spec(p, "imu_noise"))
    assert len(df) == 300 and np.diff(df["time_s"]).mean() == pytest.approx(0.004)
    assert df["gyro_x_rad_s"].iloc[1] == pytest.approx(0.002, rel=1e-6)
    validate(df, "imu_noise")
    m = get_reader("ulog")(p, spec(p, "compass_noise"))
    assert len(m) == 60                                                    # held samples dropped
    assert np.allclose(np.diff(m["time_s"]), 0.02)
    assert m["mag_x_T"].iloc[1] == pytest.approx((0.2 + 0.005) * 1e-4, rel=1e-5)
    with pytest.raises(InputError, match="no valid baro samples"):
        get_reader("ulog")(p, spec(p, "baro_noise"))


@pytest.mark.parametrize("fmt,mods", [("dataflash", ("pymavlink", "pymavlink.mavutil")), ("ulog", ("pyulog",))])
def test_missing_optional_extra_names_the_pip_command(tmp_path, monkeypatch, fmt, mods):
    for m in mods:
        monkeypatch.setitem(sys.modules, m, None)          # makes 'import m' raise ImportError
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00")
    with pytest.raises(InputError, match=r"pip install 'aliv3-ident\[logs\]'"):
        get_reader(fmt)(p, spec(p, "imu_noise"))


def test_flight_log_errors(tmp_path):
    pytest.importorskip("pyulog")
    p = tmp_path / "junk.ulg"
    p.write_bytes(b"not a ulog at all, sorry")
    with pytest.raises(InputError, match="not a ULog file"):
        get_reader("ulog")(p, spec(p, "imu_noise"))
    with pytest.raises(InputError, match="kinds imu_noise"):
        get_reader("ulog")(p, spec(p, "pwm_rpm"))
