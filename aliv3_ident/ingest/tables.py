"""Validation of a read log table by its kind: required columns, types, ranges, order, duplicates.

Every failure raises :class:`InputError` naming the file, the source row and the column as written
in the file.  Physically impossible values are refused, not believed.  Bounds per column kind (SI,
inclusive; first matching rule wins, see :data:`BOUNDS`):

* PWM (``pwm_*_us``, ``esc_*_us``): the campaign's ESC range ``actuator.pwm_min..pwm_max`` (default
  900-2100 us, the thesis's Arduino code refuses anything else); in the tidy bench tables (kinds
  ``pwm_rpm``, ``pwm_rpm_per_volt``) a PWM is a whole number of microseconds;
* rotor speed 0-100 000 rpm; RPM/V 0-10 000 rpm/V; thrust 0-10 000 N and current 0-500 A (a thrust
  stand's thrust keeps its logged sign: ``thrust_sign`` is applied by the motors stage); torque
  |Q| <= 1000 N m; battery voltage 0-60 V; time |t| <= 1e7 s;
* inertia tables: amplitudes 0 < A1 <= A0 <= 180 deg, periods 0 < T <= 1000 s, decay 0-1000 1/s,
  moments of inertia 0 < I <= 1000 kg m^2;
* sensors: gyro |w| <= 100 rad/s, accelerometer |a| <= 2000 m/s^2, field |B| <= 0.01 T, heading
  |psi| <= 4 pi rad, pressure 1-200 kPa, temperature 150-400 K, altitude -1 to 100 km;
  a sensor noise record (``imu_noise``, ``compass_noise``, ``baro_noise``) of a campaign needs at
  least :data:`MIN_SENSOR_SAMPLES` samples (:func:`check_length`);
* any other number: |x| <= 1e12.

Motor ids (``motor`` column, ``speed motor N`` headers) must be rotors of ``vehicle.rotors``.
The campaign's rotor ids and ESC range come from ``df.attrs["limits"]`` (set by
:func:`aliv3_ident.ingest.readers.read_log`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from aliv3_ident.core.errors import InputError

import math

PWM_RANGE_US = (900.0, 2100.0)
VOLTAGE_RANGE_V = (0.0, 60.0)
RPM = 2.0 * math.pi / 60.0
#: Fewest samples of a sensor noise record (a PSD / Allan deviation needs far more than a handful).
MIN_SENSOR_SAMPLES = 100
#: Largest magnitude of any other number in a log (SI).
MAX_ANY = 1e12
#: (column regex, low, high, what, SI unit); checked in order, first match wins.  PWM is checked apart.
BOUNDS = [
    (r"^(motor_\w*)?speed\w*_rad_s$", 0.0, 1e5 * RPM, "rotor speed", "rad/s"),
    (r"^gyro_\w*_rad_s$", -100.0, 100.0, "angular rate", "rad/s"),
    (r"_rad_s_V$", 0.0, 1e4 * RPM, "RPM/V", "rad/s/V"),
    (r"^thrust\w*_N$", 0.0, 1e4, "thrust", "N"),
    (r"^torque\w*_N_m$", -1e3, 1e3, "torque", "N m"),
    (r"^current\w*_A$", 0.0, 500.0, "current", "A"),
    (r"^voltage\w*_V$", VOLTAGE_RANGE_V[0], VOLTAGE_RANGE_V[1], "battery voltage", "V"),
    (r"^time_s$", -1e7, 1e7, "time", "s"),
    (r"^a[01]_rad$", 1e-12, math.pi, "oscillation amplitude", "rad"),
    (r"^(t|dt\d*)_s$", 1e-12, 1e3, "oscillation period", "s"),
    (r"^gamma_1_s$", 0.0, 1e3, "decay rate", "1/s"),
    (r"_kg_m2$", 1e-12, 1e3, "moment of inertia", "kg m^2"),
    (r"^acc_\w*_m_s2$", -2000.0, 2000.0, "acceleration", "m/s^2"),
    (r"^mag_\w*_T$", -0.01, 0.01, "magnetic field", "T"),
    (r"^heading_rad$", -4 * math.pi, 4 * math.pi, "heading", "rad"),
    (r"^pressure\w*_Pa$", 1e3, 2e5, "pressure", "Pa"),
    (r"^temperature\w*_K$", 150.0, 400.0, "temperature", "K"),
    (r"^altitude\w*_m$", -1e3, 1e5, "altitude", "m"),
    (r"^c_[tp]\w*_1$", 0.0, 1.0, "propeller coefficient", ""),
]
#: Kinds whose signed quantities keep the logged sign (a thrust stand: thrust_sign, torque_sign).
SIGNED_KINDS = {"thrust_stand": ("thrust", "current")}


@dataclass(frozen=True)
class KindSpec:
    """What a table of one log kind must contain.

    Attributes
    ----------
    required : tuple of str
        Exact SI column names.
    one_of : tuple of str
        Regexes: at least one column must match each.
    key : tuple of str
        Columns whose combination must be unique.
    time_increasing : bool
        ``time_s`` [s] must be strictly increasing.
    integer : tuple of str
        Text columns that must hold integers.
    no_missing : tuple of str
        Columns where an empty or '-' cell is refused.
    whole_pwm : bool
        PWM commands must be whole microseconds [us].
    min_rows : int
        Fewest data rows.
    description : str
        What the kind is.
    extra : dict
        Free-form extras of the kind (not checked by :func:`validate`).
    """

    required: tuple = ()                 # exact SI column names
    one_of: tuple = ()                   # regexes: at least one column must match each
    key: tuple = ()                      # columns whose combination must be unique
    time_increasing: bool = False        # time_s strictly increasing
    integer: tuple = ()                  # text columns that must hold integers
    no_missing: tuple = ()               # columns where an empty or '-' cell is refused
    whole_pwm: bool = False              # PWM commands are whole microseconds
    min_rows: int = 1                    # fewest data rows
    description: str = ""
    extra: dict = field(default_factory=dict)


KINDS: dict[str, KindSpec] = {
    "inertia_oscillations": KindSpec(("setup", "a0_rad", "a1_rad", "t_s"), key=("setup",),
                                     no_missing=("setup", "a0_rad", "a1_rad", "t_s"),
                                     description="free-oscillation amplitudes and periods per setup (Table A.1)"),
    "inertia_trace": KindSpec(("time_s", "angle_rad"), time_increasing=True,
                              description="angle vs time of one free oscillation"),
    "pwm_rpm": KindSpec(("pwm_us",), one_of=(r"^speed_motor_\d+_rad_s$",), key=("pwm_us",),
                        no_missing=("pwm_us",), whole_pwm=True,
                        description="rotor speed per motor vs PWM (Table A.2)"),
    "time_rpm": KindSpec(("time_s",), one_of=(r"^speed_\d+us\w*_rad_s$",), time_increasing=True,
                         description="rotor speed over time at fixed PWMs (Table A.3)"),
    "battery_vs_supply": KindSpec(("time_s", "speed_power_supply_rad_s", "speed_battery_rad_s"),
                                  time_increasing=True, description="battery vs power supply (Table A.4)"),
    "pwm_rpm_per_volt": KindSpec(("motor", "pwm_us", "rpm_per_v_rad_s_V"), key=("motor", "pwm_us"),
                                 integer=("motor",), no_missing=("motor", "pwm_us"), whole_pwm=True,
                                 description="RPM/V, thrust, current, voltage per motor and PWM (Table A.5)"),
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
                    min_rows=MIN_SENSOR_SAMPLES,
                          description="static IMU record (gyro_<axis>_rad_s, acc_<axis>_m_s2; optional temperature)"),
    "compass_noise": KindSpec(("time_s",), one_of=(r"^(heading_rad|mag_[xyz]_(T|counts))$",), time_increasing=True,
                    min_rows=MIN_SENSOR_SAMPLES,
                              description="static compass record (heading_rad and/or mag_<axis>_T)"),
    "baro_noise": KindSpec(("time_s",), one_of=(r"^(pressure_Pa|altitude_m)$",), time_increasing=True,
                    min_rows=MIN_SENSOR_SAMPLES,
                           description="static barometer record (pressure_Pa, altitude_m, temperature_K)"),
    "motor_test": KindSpec(("time_s", "motor", "pwm_us", "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s"),
                           time_increasing=True, integer=("motor",), no_missing=("motor", "pwm_us"), whole_pwm=True,
                           min_rows=20,
                           description="vehicle free to rotate about its CG, each motor stepped alone: active "
                                       "motor, its PWM command and the body rates (optional voltage_V)"),
}


def _header(df, col):
    return (df.attrs.get("headers") or {}).get(col, col)


def _fail(df, msg, row=None, col=None):
    raise InputError(msg, file=df.attrs.get("source"), row=row,
                     column=None if col is None else _header(df, col))


def _check_motors(df, cols, rotors):
    """Motor ids in a ``motor`` column or ``speed motor N`` headers must be rotors of the vehicle."""
    if rotors is None:
        return
    known = ", ".join(rotors)
    for c in cols:
        m = re.match(r"^speed_motor_(\d+)_rad_s$", c)
        if m and str(int(m.group(1))) not in rotors:
            _fail(df, f"unknown motor {int(m.group(1))}: vehicle.rotors in bench.yaml has {known}", row=1, col=c)
    if "motor" in cols:
        for line, v in zip(df.index, df["motor"]):
            if v is None or (isinstance(v, float) and math.isnan(v)):
                continue
            if str(v).strip() not in rotors and str(int(v) if isinstance(v, (int, float)) else v) not in rotors:
                _fail(df, f"unknown motor {v}: vehicle.rotors in bench.yaml has {known}", row=int(line), col="motor")


def check_length(df, kind: str) -> None:
    """Refuse a campaign log with fewer data rows than its kind needs (``KindSpec.min_rows``; e.g.
    :data:`MIN_SENSOR_SAMPLES` for a sensor noise record).  Called on every log a campaign lists
    (:func:`aliv3_ident.ingest.readers.read_log`); :func:`validate` alone accepts short tables.

    Parameters
    ----------
    df : pandas.DataFrame
        A table from a reader.
    kind : str
        Its log kind (a key of ``KINDS``).
    """
    spec = KINDS[kind]
    if len(df) < spec.min_rows:
        _fail(df, f"{len(df)} data rows; a '{kind}' log needs at least {spec.min_rows}",
              row=int(df.index[-1]) if len(df) else 2)


def validate(df, kind: str):
    """Check ``df`` (from a reader) against the rules of ``kind``; returns ``df`` (ints coerced).

    Parameters
    ----------
    df : pandas.DataFrame
        A table from a reader.
    kind : str
        Its log kind (a key of ``KINDS``).
    """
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

    limits = dict(df.attrs.get("limits") or {})
    for c in spec.no_missing:
        if c in cols:
            miss = df[c].isna().to_numpy()
            if miss.any():
                _fail(df, "value is missing", row=int(df.index[int(np.flatnonzero(miss)[0])]), col=c)
    _check_motors(df, cols, limits.get("rotors"))
    signed = SIGNED_KINDS.get(kind, ())
    lo_pwm, hi_pwm = limits.get("pwm_us") or PWM_RANGE_US
    for c in cols:
        if not is_numeric_dtype(df[c]) or df[c].dtype == bool:
            continue
        v = df[c].to_numpy(dtype=float)
        ok = np.isnan(v)
        if c.endswith("_us") and c.startswith(("pwm", "esc")):
            lo, hi, what = lo_pwm, hi_pwm, "PWM outside the ESC range"
            unit = " us (actuator.pwm_min..pwm_max)"
        else:
            lo, hi, what, unit = -MAX_ANY, MAX_ANY, "absurd magnitude", ""
            for pat, blo, bhi, bwhat, bunit in BOUNDS:
                if re.search(pat, c):
                    lo, hi, what, unit = blo, bhi, bwhat, " " + bunit if bunit else ""
                    if any(c.startswith(p) for p in signed):
                        lo = -hi
                    break
        bad = np.flatnonzero(~ok & ((v < lo) | (v > hi)))
        if len(bad):
            i = bad[0]
            if what.startswith("PWM"):
                msg = f"PWM outside {lo:g}-{hi:g}{unit} (value {v[i]:g})"
            elif lo >= 0 > v[i]:
                msg = f"negative {what} (value {v[i]:g}{unit} in SI units); a {what} cannot be negative"
            else:
                msg = f"{what} outside {lo:g}-{hi:g}{unit} (value {v[i]:g}{unit} in SI units)"
            _fail(df, msg, row=int(df.index[i]), col=c)
        if spec.whole_pwm and c == "pwm_us":
            frac = np.flatnonzero(~ok & (np.abs(v - np.round(v)) > 1e-9))
            if len(frac):
                i = frac[0]
                _fail(df, f"PWM {v[i]:g} us is not a whole microsecond (the ESC command is an integer)",
                      row=int(df.index[i]), col=c)
    if {"a0_rad", "a1_rad"} <= set(cols):
        a0, a1 = df["a0_rad"].to_numpy(dtype=float), df["a1_rad"].to_numpy(dtype=float)
        grow = np.flatnonzero(a1 >= a0)
        if len(grow):
            i = grow[0]
            _fail(df, f"A1 must be smaller than A0 ({math.degrees(a1[i]):g} deg after {math.degrees(a0[i]):g} deg): "
                      "a free oscillation decays", row=int(df.index[i]), col="a1_rad")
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
