"""Validation of a read log table by its kind: required columns, types, ranges, order, duplicates.

Every failure raises :class:`InputError` naming the file, the source row and the column as written
in the file.  Limits follow the thesis's bench: PWM 900-2100 us (the Arduino code refuses anything
else), rotor speeds >= 0, battery voltage 0-60 V, time strictly increasing in time series.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from aliv3_ident.core.errors import InputError

PWM_RANGE_US = (900.0, 2100.0)
VOLTAGE_RANGE_V = (0.0, 60.0)


@dataclass(frozen=True)
class KindSpec:
    """What a table of one log kind must contain."""

    required: tuple = ()                 # exact SI column names
    one_of: tuple = ()                   # regexes: at least one column must match each
    key: tuple = ()                      # columns whose combination must be unique
    time_increasing: bool = False        # time_s strictly increasing
    integer: tuple = ()                  # text columns that must hold integers
    description: str = ""
    extra: dict = field(default_factory=dict)


KINDS: dict[str, KindSpec] = {
    "inertia_oscillations": KindSpec(("setup", "a0_rad", "a1_rad", "t_s"), key=("setup",),
                                     description="free-oscillation amplitudes and periods per setup (Table A.1)"),
    "inertia_trace": KindSpec(("time_s", "angle_rad"), time_increasing=True,
                              description="angle vs time of one free oscillation"),
    "pwm_rpm": KindSpec(("pwm_us",), one_of=(r"^speed_motor_\d+_rad_s$",), key=("pwm_us",),
                        description="rotor speed per motor vs PWM (Table A.2)"),
    "time_rpm": KindSpec(("time_s",), one_of=(r"^speed_\d+us\w*_rad_s$",), time_increasing=True,
                         description="rotor speed over time at fixed PWMs (Table A.3)"),
    "battery_vs_supply": KindSpec(("time_s", "speed_power_supply_rad_s", "speed_battery_rad_s"),
                                  time_increasing=True, description="battery vs power supply (Table A.4)"),
    "pwm_rpm_per_volt": KindSpec(("motor", "pwm_us", "rpm_per_v_rad_s_V"), key=("motor", "pwm_us"),
                                 integer=("motor",), description="RPM/V, thrust, current, voltage per motor and PWM (Table A.5)"),
    "bec": KindSpec(("time_s", "speed_without_bec_rad_s", "speed_with_bec_rad_s"), time_increasing=True,
                    description="RPM and RPM/V with and without BEC (Table A.6)"),
    "endurance": KindSpec(("time_s", "voltage_V"), time_increasing=True,
                          description="battery voltage over an endurance run (Table A.7)"),
    "thrust_stand": KindSpec(("pwm_us", "thrust_N"),
                             description="thrust-stand log of one motor (RCbenchmark/Tyto): ESC command and thrust; "
                                         "speed, voltage, current, torque where present; time may go backwards"),
    "propeller_catalogue": KindSpec(("speed_rad_s", "c_t_1", "c_p_1"),
                                    description="catalogue propeller coefficients (thesis convention)"),
    "imu_noise": KindSpec(("time_s",), one_of=(r"^(gyro_[xyz]_rad_s|acc_[xyz]_m_s2)$",), time_increasing=True,
                          description="static IMU record (gyro_<axis>_rad_s, acc_<axis>_m_s2; optional temperature)"),
    "compass_noise": KindSpec(("time_s",), one_of=(r"^(heading_rad|mag_[xyz]_(T|counts))$",), time_increasing=True,
                              description="static compass record (heading_rad and/or mag_<axis>_T)"),
    "baro_noise": KindSpec(("time_s",), one_of=(r"^(pressure_Pa|altitude_m)$",), time_increasing=True,
                           description="static barometer record (pressure_Pa, altitude_m, temperature_K)"),
}


def _header(df, col):
    return (df.attrs.get("headers") or {}).get(col, col)


def _fail(df, msg, row=None, col=None):
    raise InputError(msg, file=df.attrs.get("source"), row=row,
                     column=None if col is None else _header(df, col))


def validate(df, kind: str):
    """Check ``df`` (from a reader) against the rules of ``kind``; returns ``df`` (ints coerced)."""
    import numpy as np

    spec = KINDS[kind]
    cols = list(df.columns)
    for req in spec.required:
        if req not in cols:
            stem = req.rsplit("_", 1)[0] if "_" in req else req
            near = [c for c in cols if c.startswith(stem + "_") or c == stem]
            if near:
                _fail(df, f"column has the wrong unit: '{req}' is needed "
                          f"(unit {req[len(stem) + 1:] or 'none'}) for kind '{kind}'", row=1, col=near[0])
            _fail(df, f"missing required column '{req}' for kind '{kind}' "
                      f"(found: {', '.join(_header(df, c) for c in cols)})", row=1)
    for pat in spec.one_of:
        if not any(re.match(pat, c) for c in cols):
            _fail(df, f"kind '{kind}' needs at least one column matching {pat} "
                      f"(found: {', '.join(_header(df, c) for c in cols)})", row=1)
    for c in spec.integer:
        vals = []
        for line, v in zip(df.index, df[c]):
            try:
                if v is None:
                    raise ValueError
                vals.append(int(str(v)))
            except ValueError:
                _fail(df, f"'{v}' is not an integer", row=int(line), col=c)
        df = df.assign(**{c: np.asarray(vals, dtype="int64")})
    from pandas.api.types import is_numeric_dtype

    for c in cols:
        if not is_numeric_dtype(df[c]):
            continue
        v = df[c].to_numpy(dtype=float)
        bad = None
        if c.endswith("_us") and c.startswith(("pwm", "esc")):
            lo, hi = PWM_RANGE_US
            bad = np.flatnonzero(~np.isnan(v) & ((v < lo) | (v > hi)))
            what = f"PWM outside {lo:.0f}-{hi:.0f} us"
        elif c.startswith("speed") and c.endswith("_rad_s"):
            bad = np.flatnonzero(v < 0)
            what = "negative rotor speed"
        elif c.startswith("voltage") and c.endswith("_V"):
            lo, hi = VOLTAGE_RANGE_V
            bad = np.flatnonzero(~np.isnan(v) & ((v < lo) | (v > hi)))
            what = f"battery voltage outside {lo:.0f}-{hi:.0f} V"
        if bad is not None and len(bad):
            i = bad[0]
            raw = v[i]
            _fail(df, f"{what} (value {raw:g} in SI units)", row=int(df.index[i]), col=c)
    if spec.time_increasing:
        t = df["time_s"].to_numpy(dtype=float)
        nan = np.flatnonzero(np.isnan(t))
        if len(nan):
            _fail(df, "time is missing", row=int(df.index[nan[0]]), col="time_s")
        d = np.diff(t)
        bad = np.flatnonzero(d <= 0)
        if len(bad):
            i = bad[0] + 1
            what = "duplicate time" if d[bad[0]] == 0 else "time goes backwards"
            _fail(df, f"{what} ({t[i]:g} s after {t[i - 1]:g} s); time must increase", row=int(df.index[i]), col="time_s")
    if spec.key:
        dup = df.duplicated(subset=list(spec.key), keep="first").to_numpy()
        if dup.any():
            i = int(np.flatnonzero(dup)[0])
            first = df.duplicated(subset=list(spec.key), keep=False).to_numpy().nonzero()[0][0]
            _fail(df, f"duplicate row: same {', '.join(_header(df, k) for k in spec.key)} as row {int(df.index[first])}",
                  row=int(df.index[i]), col=spec.key[-1])
    return df
