"""Readers of thrust-stand logs (RCbenchmark / Tyto CSV) and UIUC propeller files: every quirk, bad input.

Fixtures in tests/fixtures/stand/ are written by tests/fixtures/stand/synth.py (our own synthetic data
in the vendor's format).  Expected values are computed here from the raw file text with the csv
module, or from the physics, not from the reader under test.
"""

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.ingest.readers import FORMATS, get_reader
from aliv3_ident.ingest.readers import rcbenchmark, uiuc
from aliv3_ident.core.results import LogSpec
from aliv3_ident.ingest.tables import validate

FIX = Path(__file__).resolve().parent / "fixtures" / "stand"
G0 = 9.80665
RPM = 2 * math.pi / 60


def raw_table(path):
    """(headers, rows) straight from the file with the csv module (BOM stripped)."""
    text = Path(path).read_bytes().decode("utf-8-sig")
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], rows[1:]


def raw_column(path, header):
    h, rows = raw_table(path)
    h = [x.replace("\u03bc", "\u00b5") for x in h]
    j = h.index(header)
    return [r[j] if j < len(r) else "" for r in rows]


def spec(path, **meta):
    return LogSpec(Path(path).stem, "thrust_stand", "rcbenchmark", Path(path), meta)


# ------------------------------------------------------------------------------------ RCbenchmark
def test_formats_are_registered():
    assert get_reader("rcbenchmark") is rcbenchmark.read
    assert get_reader("uiuc") is uiuc.read
    assert "rcbenchmark" in FORMATS and "uiuc" in FORMATS


def test_bom_micro_sign_middle_dot_trailing_comma_gf():
    p = FIX / "steps_gf.csv"
    raw = p.read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf")                      # the quirks are really in the fixture
    assert "ESC signal (\u00b5s)".encode() in raw and "Torque (N\u00b7m)".encode() in raw
    assert all(line.endswith(b",") for line in raw.splitlines())
    df = rcbenchmark.read(p, spec(p))
    assert df.columns[0] == "time_s"                            # BOM not glued to the first header
    assert df.attrs["headers"]["pwm_us"] == "ESC signal (\u00b5s)"
    assert df.attrs["headers"]["torque_N_m"] == "Torque (N\u00b7m)"
    assert df.attrs["source"] == str(p)
    assert "" not in df.columns and not any(c.startswith("col") for c in df.columns)   # no column from the trailing comma
    gf = np.array([float(x) for x in raw_column(p, "Thrust (gf)")])
    np.testing.assert_allclose(df["thrust_N"].to_numpy(), gf * G0 / 1000, rtol=1e-12)
    rpm = np.array([float(x) for x in raw_column(p, "Motor Electrical Speed (RPM)")])
    np.testing.assert_allclose(df["speed_rad_s"].to_numpy(), rpm * RPM, rtol=1e-12)
    assert df.attrs["headers"]["speed_rad_s"] == "Motor Electrical Speed (RPM)"   # optical column is all 0
    assert (df["motor_optical_speed_rad_s"] == 0).all()
    assert df.index.name == "line" and df.index[0] == 2 and list(df.index) == list(range(2, 2 + len(df)))
    validate(df, "thrust_stand")


def test_time_going_backwards_is_kept_in_file_order():
    p = FIX / "steps_gf.csv"
    df = rcbenchmark.read(p, spec(p))
    t = df["time_s"].to_numpy()
    assert (np.diff(t) < 0).sum() == 1                           # as logged, not sorted
    raw = [float(x) for x in raw_column(p, "Time (s)")]
    np.testing.assert_allclose(t, raw)
    validate(df, "thrust_stand")                                 # thrust_stand does not require monotonic time


def test_negative_thrust_debug_columns_and_short_last_row():
    p = FIX / "continuous_N_negative.csv"
    df = rcbenchmark.read(p, spec(p))
    h, rows = raw_table(p)
    assert len(rows[-1]) < len(h)                                # the log was cut off
    assert np.isnan(df["thrust_N"].iloc[-1]) and np.isfinite(df["pwm_us"].iloc[-1])
    assert np.nanmin(df["thrust_N"]) < -1.0                      # sign kept by the reader
    for c in ("left_load_cell_V", "right_load_cell_V", "thrust_load_cell_V", "burst_current_cutoff_A",
              "pin_state_1", "debug_3", "vibration_m_s2", "accx_m_s2"):
        assert c in df.columns, c
    mv = np.array([float(x) for x in raw_column(p, "Left Load Cell (mV)")[:-1]])
    np.testing.assert_allclose(df["left_load_cell_V"].to_numpy()[:-1], mv * 1e-3, rtol=1e-12)
    assert df["pin_state_1"].dtype.kind == "f"                   # unit-less but numeric
    assert df.attrs["headers"]["pin_state_1"] == "Pin State 1"
    validate(df, "thrust_stand")


def test_second_header_family_optical_kgf_script_columns():
    p = FIX / "heinz_kgf_optical.csv"
    df = rcbenchmark.read(p, spec(p))
    assert df.attrs["headers"]["pwm_us"] == "ESC (\u00b5s)"
    assert "servo_us" in df.columns and "motor_electrical_speed_rad_s" not in df.columns
    assert df.attrs["headers"]["speed_rad_s"] == "Motor Optical Speed (RPM)"
    kgf = np.array([float(x) for x in raw_column(p, "Thrust (kgf)")])
    np.testing.assert_allclose(df["thrust_N"].to_numpy(), kgf * G0, rtol=1e-12)
    temp = np.array([float(x) for x in raw_column(p, "4N76 Temp (\u00baC)")])
    tcol = [c for c in df.columns if c.endswith("temp_K")]
    assert len(tcol) == 1
    np.testing.assert_allclose(df[tcol[0]].to_numpy(), temp + 273.15)
    for c in ("targetrpm", "change", "mark"):
        assert c in df.columns and df[c].dtype.kind == "f"
    validate(df, "thrust_stand")


def test_lbf_greek_mu_crlf_without_trailing_comma():
    p = FIX / "steps_lbf_crlf.csv"
    raw = p.read_bytes()
    assert b"\r\n" in raw and "\u03bcs".encode() in raw and not raw.startswith(b"\xef\xbb\xbf")
    df = rcbenchmark.read(p, spec(p))
    assert "pwm_us" in df.columns
    lbf = np.array([float(x) for x in raw_column(p, "Thrust (lbf)")])
    np.testing.assert_allclose(df["thrust_N"].to_numpy(), lbf * 4.4482216152605, rtol=1e-12)
    validate(df, "thrust_stand")


def test_rpm_source_can_be_forced():
    p = FIX / "steps_gf.csv"
    df = rcbenchmark.read(p, spec(p, rpm_source="optical"))
    assert (df["speed_rad_s"] == 0).all()
    with pytest.raises(InputError, match="no Motor Electrical Speed"):
        rcbenchmark.read(FIX / "heinz_kgf_optical.csv", spec(FIX / "heinz_kgf_optical.csv", rpm_source="electrical"))
    with pytest.raises(InputError, match="rpm_source"):
        rcbenchmark.read(p, spec(p, rpm_source="laser"))


def _write(tmp_path, text, name="log.csv", bom=True):
    p = tmp_path / name
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8"))
    return p


HDR = "Time (s),ESC signal (\u00b5s),Thrust (gf),Voltage (V),Current (A),Motor Electrical Speed (RPM),App message,\n"


def test_bad_cell_names_file_row_and_column(tmp_path):
    p = _write(tmp_path, HDR + "0.1,1200,100,12.1,1.0,3000,,\n0.2,1250,abc,12.0,1.2,3300,,\n")
    with pytest.raises(InputError) as e:
        rcbenchmark.read(p, spec(p))
    assert e.value.row == 3 and e.value.column == "Thrust (gf)" and e.value.file == str(p)
    assert "'abc' is not a number" in str(e.value)


def test_bad_headers(tmp_path):
    p = _write(tmp_path, "Time (s),Thrust (gf),Voltage (V),\n0.1,100,12.0,\n")
    with pytest.raises(InputError, match="no 'ESC signal") as e:
        rcbenchmark.read(p, spec(p))
    assert e.value.row == 1
    p = _write(tmp_path, "Time (s),ESC signal (\u00b5s),Thrust (furlong),\n0.1,1200,3,\n")
    with pytest.raises(InputError, match="unknown unit 'furlong'") as e:
        rcbenchmark.read(p, spec(p))
    assert e.value.column == "Thrust (furlong)"
    p = _write(tmp_path, "Time (s),ESC signal (\u00b5s),Thrust (oz),\n0.1,1200,3,\n")
    with pytest.raises(InputError, match="'oz' is not a unit of thrust"):   # oz is a mass, ozf the force
        rcbenchmark.read(p, spec(p))
    p = _write(tmp_path, "Time (s),ESC signal (\u00b5s),Thrust (V),\n0.1,1200,3,\n")
    with pytest.raises(InputError, match="not a unit of thrust"):
        rcbenchmark.read(p, spec(p))
    p = _write(tmp_path, "Time (s),ESC signal (\u00b5s),Thrust (N),Thrust (gf),\n0.1,1200,3,300,\n")
    with pytest.raises(InputError, match="duplicate column"):
        rcbenchmark.read(p, spec(p))


def test_too_many_cells_empty_file_and_no_rows(tmp_path):
    p = _write(tmp_path, HDR + "0.1,1200,100,12.1,1.0,3000,,,7,\n")
    with pytest.raises(InputError, match="cells but the header has") as e:
        rcbenchmark.read(p, spec(p))
    assert e.value.row == 2
    p = _write(tmp_path, "", bom=False)
    with pytest.raises(InputError, match="empty"):
        rcbenchmark.read(p, spec(p))
    p = _write(tmp_path, HDR)
    with pytest.raises(InputError, match="no data rows"):
        rcbenchmark.read(p, spec(p))
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\x00\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="not UTF-8"):
        rcbenchmark.read(p, spec(p))


def test_pwm_out_of_range_is_caught_by_validation(tmp_path):
    p = _write(tmp_path, HDR + "0.1,3000,100,12.1,1.0,3000,,\n")
    df = rcbenchmark.read(p, spec(p))
    with pytest.raises(InputError, match="PWM outside") as e:
        validate(df, "thrust_stand")
    assert e.value.row == 2 and e.value.column == "ESC signal (\u00b5s)"


# ------------------------------------------------------------------------------------------- UIUC
def test_uiuc_lf_integer_rpm():
    p = FIX / "uiuc_10in_static_lf.txt"
    assert b"\r" not in p.read_bytes()
    df = uiuc.read(p)
    rows = [l.split() for l in p.read_text().splitlines()[1:]]
    rpm = np.array([float(r[0]) for r in rows])
    ct = np.array([float(r[1]) for r in rows])
    cp = np.array([float(r[2]) for r in rows])
    np.testing.assert_allclose(df["speed_rad_s"], rpm * RPM)
    np.testing.assert_allclose(df["c_t_uiuc_1"], ct)
    np.testing.assert_allclose(df["c_t_1"], ct * 4 / math.pi ** 3)
    np.testing.assert_allclose(df["c_p_1"], cp * 4 / math.pi ** 4)
    assert df.index.name == "line" and df.index[0] == 2
    validate(df, "propeller_catalogue")


def test_uiuc_crlf_decimal_rpm():
    p = FIX / "uiuc_5in_static_crlf.txt"
    assert b"\r\n" in p.read_bytes()
    df = uiuc.read(p)
    assert len(df) == 8
    assert df["speed_rad_s"].iloc[0] == pytest.approx(1546.667 * RPM)
    validate(df, "propeller_catalogue")


def test_uiuc_conversion_is_the_thesis_convention():
    """A rotor giving T at n rev/s: UIUC's CT = T/(rho n^2 D^4) converts to T/(rho pi r^4 w^2)."""
    rho, D, rpm, T, P = 1.2, 0.254, 6000.0, 5.0, 60.0
    n, r, w = rpm / 60, D / 2, rpm * RPM
    ct_uiuc, cp_uiuc = T / (rho * n ** 2 * D ** 4), P / (rho * n ** 3 * D ** 5)
    assert ct_uiuc * uiuc.CT_FACTOR == pytest.approx(T / (rho * math.pi * r ** 4 * w ** 2), rel=1e-12)
    assert cp_uiuc * uiuc.CP_FACTOR == pytest.approx(P / (rho * math.pi * r ** 5 * w ** 3), rel=1e-12)


def test_uiuc_bad_input(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("J CT CP ETA\n0.1 0.1 0.05 0.3\n")
    with pytest.raises(InputError, match="expected the header 'RPM CT CP'") as e:
        uiuc.read(p)
    assert e.value.row == 1
    p.write_text("RPM CT CP\n3000 0.11 0.05\n3300 0.11\n")
    with pytest.raises(InputError, match="2 values, expected 3") as e:
        uiuc.read(p)
    assert e.value.row == 3
    p.write_text("RPM CT CP\n3000 0.11 x\n")
    with pytest.raises(InputError) as e:
        uiuc.read(p)
    assert e.value.row == 2 and e.value.column == "CP"
    p.write_text("RPM CT CP\n")
    with pytest.raises(InputError, match="no data rows"):
        uiuc.read(p)
