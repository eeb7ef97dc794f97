"""Flight-log sanity: an IMU at rest reads about 1 g and no rotation, samples are finite, a
NUL-damaged capture is named with its byte offset, and ``inf`` in a thrust-stand CSV is refused."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.ingest.readers import get_reader, rcbenchmark
from test_sensor_readers import IMU_HEAD, _df_fmt, imu_line, spec, write
from test_stand_readers import HDR, _write
from test_stand_readers import spec as stand_spec


def _dataflash(path: Path, gyr=(0.001, 0.0, 0.0), acc=(0.1, 0.0, -9.8), n=200, nan_at=None) -> Path:
    """A DataFlash log of ``n`` IMU messages reading ``gyr`` [rad/s] and ``acc`` [m/s^2] (NaN in
    GyrX of message ``nan_at``, 1-based)."""
    out = _df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    out += _df_fmt(129, "IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    for i in range(n):
        g = (float("nan"), *gyr[1:]) if nan_at == i + 1 else gyr
        out += b"\xa3\x95\x81" + struct.pack("<Qffffff", 5_000_000 + 20_000 * i, *g, *acc)
    path.write_bytes(out)
    return path


def test_a_plausible_imu_log_is_read(tmp_path):
    pytest.importorskip("pymavlink")
    p = _dataflash(tmp_path / "imu.bin")
    df = get_reader("dataflash")(p, spec(p))
    assert len(df) == 200 and df["acc_z_m_s2"].mean() == pytest.approx(-9.8, abs=1e-5)


@pytest.mark.parametrize("case,gyr,acc,field,words", [
    ("acc_in_g", (0.001, 0.0, 0.0), (0.01, 0.0, -1.0), "IMU.AccZ", "1 g"),
    ("acc_in_mg", (0.001, 0.0, 0.0), (10.0, 0.0, -1000.0), "IMU.AccZ", "1 g"),
    ("labels_swapped", (0.1, 0.0, -9.8), (0.001, 0.0, 0.0), "IMU.Acc", "1 g"),
    ("gyro_in_deg_s_with_bias", (0.5, 0.2, -20.0), (0.1, 0.0, -9.8), "IMU.GyrZ", "0 rad/s"),
])
def test_an_imu_that_cannot_be_at_rest_is_refused(tmp_path, case, gyr, acc, field, words):
    pytest.importorskip("pymavlink")
    p = _dataflash(tmp_path / f"{case}.bin", gyr, acc)
    with pytest.raises(InputError) as e:
        get_reader("dataflash")(p, spec(p))
    msg = str(e.value)
    assert str(p) in msg and field in msg and words in msg and "swapped" in msg, msg


def test_a_nan_sample_is_refused_naming_row_and_field(tmp_path):
    pytest.importorskip("pymavlink")
    p = _dataflash(tmp_path / "nan.bin", nan_at=17)
    with pytest.raises(InputError) as e:
        get_reader("dataflash")(p, spec(p))
    assert e.value.row == 17 and e.value.column == "IMU.GyrX" and "not a finite number" in str(e.value)
    assert "rows 17" in str(e.value)


def test_a_nul_damaged_capture_is_named_with_its_byte_offset(tmp_path):
    from aliv3_ident.ingest.readers.apm_logger import read_imu
    from test_sensor_readers import DATASHEET

    good = imu_line(1676, 1676, 1677, 2048, 2049, 2460)
    text = IMU_HEAD + good * 5
    offset = len((IMU_HEAD + good * 3).encode("utf-8")) + 2
    p = write(tmp_path, "imu.log", text)
    raw = bytearray(p.read_bytes())
    raw[offset] = 0
    p.write_bytes(bytes(raw))
    with pytest.raises(InputError) as e:
        read_imu(p, spec(p, datasheet=DATASHEET))
    assert e.value.row == 6 and f"byte offset {offset}" in str(e.value) and "NUL" in str(e.value)


@pytest.mark.parametrize("cell", ["inf", "-inf", "1e999"])
def test_inf_in_a_thrust_stand_log_is_refused_like_1e999(tmp_path, cell):
    p = _write(tmp_path, HDR + "0.1,1200,100,12.1,1.0,3000,,\n" + f"0.2,1250,{cell},12.0,1.2,3300,,\n")
    with pytest.raises(InputError) as e:
        rcbenchmark.read(p, stand_spec(p))
    assert e.value.row == 3 and "not a finite number" in str(e.value) and "Thrust" in str(e.value.column)


def test_pymavlink_chatter_on_a_damaged_log_is_one_line_not_hundreds(tmp_path, capfd):
    """A block of garbage in a .bin makes pymavlink print a line per bad byte (from compiled code too):
    the reader keeps them out of the terminal and summarises them in one line."""
    pytest.importorskip("pymavlink")
    from test_sensor_readers import spec, write_dataflash

    from aliv3_ident.ingest.readers import get_reader

    p = tmp_path / "junk.bin"
    write_dataflash(p)
    b = bytearray(p.read_bytes())
    b[3000:3000] = b"\xa3\x95\x99" + bytes(range(200)) * 3
    p.write_bytes(bytes(b))
    capfd.readouterr()
    df = get_reader("dataflash")(p, spec(p, "imu_noise"))
    out, err = capfd.readouterr()
    assert "bad header" not in out + err and "Skipped" not in out + err
    assert len(df) == 200
    summary = df.attrs["decoder_output"]
    assert "pymavlink printed" in summary and "\n" not in summary
    assert int(summary.split("printed ")[1].split(" ")[0]) > 100
