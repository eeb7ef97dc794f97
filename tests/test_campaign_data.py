"""Spot checks of the raw bench-test CSVs transcribed from Appendix A of the
ALIV3 MSc thesis (2013): Experimental Test Results, Tables A.1 to A.7.

The CSVs are read with the standard library only (no project code), so this
checks the transcription itself. The expected values below are copied from
the thesis as printed (decimal commas, '-' printed as an empty cell).
"""

import csv
from pathlib import Path

import pytest

DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "raw" / "aliv3_2013"


def read_table(name):
    """Return (header, rows) of a semicolon-separated CSV as lists of strings."""
    with open(DATA_DIR / name, encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh, delimiter=";"))
    return rows[0], rows[1:]


def read_dicts(name):
    with open(DATA_DIR / name, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh, delimiter=";"))


def num(cell):
    """'33,75' -> 33.75; '' (printed '-') -> None."""
    if cell == "":
        return None
    return float(cell.replace(",", "."))


def row_where(rows, column, value):
    matches = [r for r in rows if r[column] == value]
    assert len(matches) == 1, (column, value, matches)
    return matches[0]


# ---------------------------------------------------------------- file format

EXPECTED = {
    "inertia_oscillations.csv": (
        "setup;A0 [deg];A1 [deg];dT1 [s];dT2 [s];T [s];gamma [1/s];I [kg*m^2]",
        5,
    ),
    "pwm_rpm.csv": (
        "PWM [us];speed motor 1 [rpm];speed motor 2 [rpm];"
        "speed motor 3 [rpm];speed motor 4 [rpm]",
        12,
    ),
    "time_rpm_motor3.csv": (
        "time [s];speed 1350us [rpm];speed 1450us [rpm];"
        "speed 1450us bis [rpm];speed 1550us [rpm];speed 1650us [rpm]",
        30,
    ),
    "battery_vs_supply.csv": (
        "time [s];speed power supply [rpm];speed battery [rpm]",
        30,
    ),
    "pwm_rpm_per_volt.csv": (
        "motor;PWM [us];RPM/V [rpm/V];relative error [%];thrust [g];current [A];voltage [V];"
        "C_T [-];C_P [-]",
        28,
    ),
    "bec_on_off.csv": (
        "time [s];speed without BEC [rpm];speed with BEC [rpm];"
        "RPM/V without BEC [rpm/V];RPM/V with BEC [rpm/V]",
        30,
    ),
    "endurance.csv": ("time [min];voltage [V]", 31),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_header_and_row_count(name):
    header_line, n_rows = EXPECTED[name]
    header, rows = read_table(name)
    assert header == header_line.split(";")
    assert len(rows) == n_rows
    assert all(len(r) == len(header) for r in rows)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_encoding_and_line_endings(name):
    raw = (DATA_DIR / name).read_bytes()
    assert not raw.startswith(b"\xef\xbb\xbf"), "no BOM"
    assert b"\r" not in raw, "LF line endings only"
    assert raw.endswith(b"\n")
    raw.decode("utf-8")
    first_line = raw.split(b"\n", 1)[0]
    assert not first_line.endswith(b";")


# ----------------------------------------------------------------- Table A.1


def test_a1_inertia_oscillations():
    rows = read_dicts("inertia_oscillations.csv")
    assert [r["setup"] for r in rows] == ["prism", "structure", "x", "y", "z"]
    x = row_where(rows, "setup", "x")
    assert x["T [s]"] == "4,63"
    assert num(x["T [s]"]) == pytest.approx(4.63)
    assert num(x["I [kg*m^2]"]) == pytest.approx(0.1208)
    prism = row_where(rows, "setup", "prism")
    assert prism["A0 [deg]"] == "33,75"
    assert num(prism["I [kg*m^2]"]) == pytest.approx(0.0051)
    structure = row_where(rows, "setup", "structure")
    assert structure["A0 [deg]"] == "40"  # integer kept as printed
    assert num(structure["gamma [1/s]"]) == pytest.approx(0.1217)
    y = row_where(rows, "setup", "y")
    assert num(y["dT2 [s]"]) == pytest.approx(3.6842)
    z = row_where(rows, "setup", "z")
    assert num(z["dT1 [s]"]) == pytest.approx(0.7817)
    assert num(z["gamma [1/s]"]) == pytest.approx(0.0883)
    assert num(z["I [kg*m^2]"]) == pytest.approx(0.1345)


# ----------------------------------------------------------------- Table A.2


def test_a2_pwm_rpm():
    rows = read_dicts("pwm_rpm.csv")
    pwm = [r["PWM [us]"] for r in rows]
    assert pwm == ["952", "1050", "1150", "1250", "1350", "1450",
                   "1550", "1650", "1750", "1850", "1950", "2100"]
    assert row_where(rows, "PWM [us]", "1650")["speed motor 3 [rpm]"] == "6113"
    assert row_where(rows, "PWM [us]", "952")["speed motor 4 [rpm]"] == "435"
    assert row_where(rows, "PWM [us]", "1250")["speed motor 2 [rpm]"] == "3714"
    assert row_where(rows, "PWM [us]", "1850")["speed motor 1 [rpm]"] == "6861"
    assert row_where(rows, "PWM [us]", "2100")["speed motor 3 [rpm]"] == "7741"
    # motor 1 printed '-' at 1950 and 2100
    assert row_where(rows, "PWM [us]", "1950")["speed motor 1 [rpm]"] == ""
    assert row_where(rows, "PWM [us]", "2100")["speed motor 1 [rpm]"] == ""
    assert sum(r[k] == "" for r in rows for k in r) == 2


# ----------------------------------------------------------------- Table A.3


def test_a3_time_rpm_motor3():
    rows = read_dicts("time_rpm_motor3.csv")
    times = [int(r["time [s]"]) for r in rows]
    assert times == list(range(30, 1046, 35))
    first = rows[0]
    assert first["speed 1350us [rpm]"] == "4498"
    assert first["speed 1450us bis [rpm]"] == "5085"
    assert first["speed 1650us [rpm]"] == "6290"
    # last row of the first printed part and first row of the second part
    assert row_where(rows, "time [s]", "625")["speed 1550us [rpm]"] == "5341"
    r660 = row_where(rows, "time [s]", "660")
    assert r660["speed 1350us [rpm]"] == "4331"
    assert r660["speed 1450us bis [rpm]"] == "4818"
    last = rows[-1]
    assert last["time [s]"] == "1045"
    assert last["speed 1450us [rpm]"] == ""
    assert last["speed 1450us bis [rpm]"] == "4765"
    assert last["speed 1650us [rpm]"] == "5613"
    # 1350 us printed '-' from 695 s on (11 cells), 1450 us only at 1045 s
    assert [r["time [s]"] for r in rows if r["speed 1350us [rpm]"] == ""] == [
        str(t) for t in range(695, 1046, 35)
    ]
    assert [r["time [s]"] for r in rows if r["speed 1450us [rpm]"] == ""] == ["1045"]


# ----------------------------------------------------------------- Table A.4


def test_a4_battery_vs_supply():
    rows = read_dicts("battery_vs_supply.csv")
    times = [int(r["time [s]"]) for r in rows]
    assert times == list(range(30, 1046, 35))
    r30 = row_where(rows, "time [s]", "30")
    assert r30["speed power supply [rpm]"] == "4662"
    assert r30["speed battery [rpm]"] == "5085"
    # first row of the right-hand printed block
    r555 = row_where(rows, "time [s]", "555")
    assert r555["speed power supply [rpm]"] == "4630"
    assert r555["speed battery [rpm]"] == "4851"
    assert row_where(rows, "time [s]", "520")["speed battery [rpm]"] == "4868"
    assert row_where(rows, "time [s]", "940")["speed power supply [rpm]"] == "4623"
    assert row_where(rows, "time [s]", "1045")["speed battery [rpm]"] == "4765"
    assert all(r[k] != "" for r in rows for k in r)


# ----------------------------------------------------------------- Table A.5


def test_a5_pwm_rpm_per_volt():
    rows = read_dicts("pwm_rpm_per_volt.csv")
    pwm = ["1150", "1350", "1450", "1550", "1650", "1750", "1900"]
    assert [(r["motor"], r["PWM [us]"]) for r in rows] == [
        (m, p) for m in "1234" for p in pwm
    ]

    def at(motor, p):
        return next(r for r in rows if r["motor"] == motor and r["PWM [us]"] == p)

    m3 = at("3", "1650")
    assert m3["RPM/V [rpm/V]"] == "533,6"
    assert num(m3["RPM/V [rpm/V]"]) == pytest.approx(533.6)
    assert num(m3["C_T [-]"]) == pytest.approx(0.0148)
    assert m3["thrust [g]"] == "564"
    assert num(at("1", "1150")["relative error [%]"]) == pytest.approx(2.12)
    assert at("1", "1550")["RPM/V [rpm/V]"] == "452"
    assert num(at("2", "1900")["current [A]"]) == pytest.approx(13.15)
    assert at("3", "1900")["voltage [V]"] == "11"
    assert num(at("4", "1750")["C_P [-]"]) == pytest.approx(0.0032)
    assert at("4", "1150")["C_T [-]"] == "0,014"
    # motor 1 at 1900: '-' for RPM/V, relative error, C_T and C_P
    m1 = at("1", "1900")
    for col in ("RPM/V [rpm/V]", "relative error [%]", "C_T [-]", "C_P [-]"):
        assert m1[col] == ""
    assert m1["thrust [g]"] == "677"
    assert num(m1["current [A]"]) == pytest.approx(13.74)
    assert num(m1["voltage [V]"]) == pytest.approx(11.01)
    assert sum(r[k] == "" for r in rows for k in r) == 4


# ----------------------------------------------------------------- Table A.6


def test_a6_bec_on_off():
    rows = read_dicts("bec_on_off.csv")
    assert [int(r["time [s]"]) for r in rows] == list(range(30, 1046, 35))
    r30 = row_where(rows, "time [s]", "30")
    assert r30["speed without BEC [rpm]"] == "5128"
    assert r30["speed with BEC [rpm]"] == "5085"
    assert r30["RPM/V without BEC [rpm/V]"] == "415"
    assert r30["RPM/V with BEC [rpm/V]"] == "412"
    r1045 = row_where(rows, "time [s]", "1045")
    assert r1045["speed without BEC [rpm]"] == "4800"
    assert r1045["RPM/V without BEC [rpm/V]"] == "418"
    assert row_where(rows, "time [s]", "975")["RPM/V without BEC [rpm/V]"] == "419"
    assert row_where(rows, "time [s]", "730")["speed without BEC [rpm]"] == "4862"
    assert all(r[k] != "" for r in rows for k in r)


# ----------------------------------------------------------------- Table A.7


def test_a7_endurance():
    rows = read_dicts("endurance.csv")
    times = [r["time [min]"] for r in rows]
    assert times[:3] == ["0,5", "1", "1,5"]
    assert [num(t) for t in times] == [0.5 * k for k in range(1, 32)]
    assert row_where(rows, "time [min]", "15,5")["voltage [V]"] == "9,5"
    assert num(row_where(rows, "time [min]", "0,5")["voltage [V]"]) == pytest.approx(11.73)
    assert row_where(rows, "time [min]", "8")["voltage [V]"] == "10,92"
    assert row_where(rows, "time [min]", "8,5")["voltage [V]"] == "10,89"
    assert row_where(rows, "time [min]", "15")["voltage [V]"] == "9,95"
    # voltage printed '-' at these times
    missing = [r["time [min]"] for r in rows if r["voltage [V]"] == ""]
    assert missing == ["3,5", "5", "6", "10,5", "13", "14", "14,5"]
