"""Motor tests recorded by autopilots (PX4 ULog, ArduPilot DataFlash) read into the motor_test table.

The fixtures are written byte by byte here (as tests/test_sensor_readers.py does): four outputs stepped
one after the other from 1000 us to 1300 us, and body rates that ramp only while a motor is stepped (a
known truth: which motor, when, at what PWM).
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import LogSpec
from aliv3_ident.ingest.readers import get_reader
from aliv3_ident.ingest.tables import validate

from test_sensor_readers import _df_fmt, _ul

STEP_US, IDLE_US = 1300.0, 1000.0
BLOCK_S, ON_S = 1.0, 0.4              # each motor: 0.6 s idle, then 0.4 s stepped
RATE_HZ = 200.0


def _truth(n_motors=4):
    """(t [s], active motor (0 = none), outputs (n, 8) [us], gyro (n, 3) [rad/s]) at the gyro rate."""
    t = np.arange(int(n_motors * BLOCK_S * RATE_HZ)) / RATE_HZ
    block = np.minimum((t // BLOCK_S).astype(int), n_motors - 1)
    on = (t - block * BLOCK_S) >= BLOCK_S - ON_S
    out = np.full((len(t), 8), IDLE_US)
    out[:, n_motors:] = 0.0                                         # unused channels
    out[np.flatnonzero(on), block[on]] = STEP_US
    gyro = np.zeros((len(t), 3))
    gyro[on, 0] = 0.5 * (block[on] + 1) * (t[on] - (block[on] * BLOCK_S + BLOCK_S - ON_S))
    return t, np.where(on, block + 1, 0), out, gyro


def spec(path, **meta):
    return LogSpec(name=Path(path).stem, kind="motor_test", format="ulog" if str(path).endswith(".ulg")
                   else "dataflash", path=str(path), meta=meta)


def write_ulog(path, t, out, gyro):
    b = b"\x55\x4c\x6f\x67\x01\x12\x35\x01" + struct.pack("<Q", 0)
    b += _ul("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    b += _ul("F", b"sensor_combined:uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;")
    b += _ul("F", b"actuator_outputs:uint64_t timestamp;uint32_t noutputs;float[8] output;")
    b += _ul("A", struct.pack("<BH", 0, 0) + b"sensor_combined")
    b += _ul("A", struct.pack("<BH", 0, 1) + b"actuator_outputs")
    for i in range(len(t)):
        us = 1_000_000 + int(round(t[i] * 1e6))
        b += _ul("D", struct.pack("<HQ6f", 0, us, *gyro[i], 0.0, 0.0, -9.81))
        if i % 2 == 0:                                               # outputs at half the gyro rate
            b += _ul("D", struct.pack("<HQI8f", 1, us, 8, *out[i]))
    Path(path).write_bytes(b)


def write_dataflash(path, t, out, gyro):
    b = _df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    b += _df_fmt(129, "IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    b += _df_fmt(130, "RCOU", "Qffffffff", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8")
    b += _df_fmt(131, "BAT", "Qf", "TimeUS,Volt")
    for i in range(len(t)):
        us = 5_000_000 + int(round(t[i] * 1e6))
        b += b"\xa3\x95\x81" + struct.pack("<Qffffff", us, *gyro[i], 0.0, 0.0, -9.81)
        if i % 2 == 0:
            b += b"\xa3\x95\x82" + struct.pack("<Q8f", us, *out[i])
        if i % 20 == 0:
            b += b"\xa3\x95\x83" + struct.pack("<Qf", us, 12.3 - 0.1 * t[i])
    Path(path).write_bytes(b)


@pytest.mark.parametrize("fmt", ["ulog", "dataflash"])
def test_motor_test_log_is_read_with_the_stepped_motor_and_its_pwm(tmp_path, fmt):
    pytest.importorskip("pyulog" if fmt == "ulog" else "pymavlink")
    t, active, out, gyro = _truth()
    p = tmp_path / ("test.ulg" if fmt == "ulog" else "test.bin")
    (write_ulog if fmt == "ulog" else write_dataflash)(p, t, out, gyro)
    df = get_reader(fmt)(p, spec(p))
    validate(df, "motor_test")
    assert len(df) == len(t)
    np.testing.assert_allclose(df["gyro_x_rad_s"], gyro[:, 0], atol=1e-6)
    on = active > 0
    assert (df["motor"].to_numpy()[on] == active[on]).all()
    # between steps the rows belong to the motor stepped next: each block is that motor's idle and step
    block = np.minimum((t // BLOCK_S).astype(int), 3) + 1
    assert (df["motor"].to_numpy() == block).all()
    pwm = df["pwm_us"].to_numpy()
    # outputs are logged at half the gyro rate and held: a step shows up at most one gyro sample late
    late = np.flatnonzero(on & (pwm != STEP_US))
    assert len(late) <= 4 and set(pwm) == {IDLE_US, STEP_US}
    if fmt == "dataflash":
        assert df["voltage_V"].iloc[0] == pytest.approx(12.3, abs=1e-5)


def test_channels_map_to_rotor_ids_and_two_motors_at_once_are_refused(tmp_path):
    pytest.importorskip("pymavlink")
    t, active, out, gyro = _truth()
    p = tmp_path / "test.bin"
    write_dataflash(p, t, out, gyro)
    df = get_reader("dataflash")(p, spec(p, motors={1: 3, 2: 4, 3: 1, 4: 2}))
    on = active > 0
    assert (df["motor"].to_numpy()[on] == np.array([0, 3, 4, 1, 2])[active[on]]).all()
    out2 = out.copy()
    out2[10:20, 0] = out2[10:20, 1] = STEP_US
    write_dataflash(p, t, out2, gyro)
    with pytest.raises(InputError, match="two motors stepped at once"):
        get_reader("dataflash")(p, spec(p))
    write_dataflash(p, t, np.full_like(out, IDLE_US), gyro)
    with pytest.raises(InputError, match="no output channel steps"):
        get_reader("dataflash")(p, spec(p))


def test_the_default_campaigns_motor_test_read_back_from_a_dataflash_log(tmp_path):
    """The campaign's tidy motor-test CSV written as an ArduPilot log reads back to the same table."""
    pytest.importorskip("pymavlink")
    from campaign_helpers import THESIS_CAMPAIGN

    csv = get_reader("csv")(THESIS_CAMPAIGN / "motor_test.csv", LogSpec("motor_test", "motor_test", "csv",
                                                                         THESIS_CAMPAIGN / "motor_test.csv"))
    t = csv["time_s"].to_numpy()
    motor, pwm = csv["motor"].astype(int).to_numpy(), csv["pwm_us"].to_numpy(float)
    idle = float(pwm.min())
    out = np.zeros((len(t), 8))
    out[:, :4] = idle
    out[np.arange(len(t)), motor - 1] = pwm
    gyro = csv[["gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s"]].to_numpy()
    p = tmp_path / "motor_test.bin"
    b = _df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    b += _df_fmt(129, "IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    b += _df_fmt(130, "RCOU", "Qffffffff", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8")
    for i in range(len(t)):
        us = int(round(t[i] * 1e6))
        b += b"\xa3\x95\x82" + struct.pack("<Q8f", us, *out[i])
        b += b"\xa3\x95\x81" + struct.pack("<Qffffff", us, *gyro[i], 0.0, 0.0, -9.81)
    p.write_bytes(b)
    df = get_reader("dataflash")(p, spec(p))
    np.testing.assert_array_equal(df["motor"].to_numpy(), motor)      # the idle run-ups belong to their motor
    np.testing.assert_array_equal(df["pwm_us"].to_numpy(), pwm)
    np.testing.assert_allclose(df[["gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s"]].to_numpy(), gyro, atol=1e-6)
