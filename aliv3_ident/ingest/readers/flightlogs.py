"""Readers for autopilot flight logs: ArduPilot DataFlash ``.bin`` (pymavlink) and PX4 ULog ``.ulg`` (pyulog).

Both libraries are the optional extra ``pip install 'aliv3-ident[logs]'``; they are imported only when a
log of that format is read.  What is read depends on the log's kind:

=============  ===================================  ==========================================
kind           DataFlash                            ULog
=============  ===================================  ==========================================
imu_noise      IMU: GyrX..Z, AccX..Z (, Temp)       sensor_combined: gyro_rad[i], accelerometer_m_s2[i]
compass_noise  MAG: MagX..Z (milligauss)            vehicle_magnetometer, sensor_mag, or sensor_combined
                                                    magnetometer_ga[i] (held values dropped)
baro_noise     BARO: Press, Alt, Temp               vehicle_air_data, sensor_baro, or sensor_combined
                                                    baro_alt_meter (held values dropped)
=============  ===================================  ==========================================

Bench.yaml extras of the log entry: ``instance`` (0: the first IMU/MAG/BARO; DataFlash ``I`` field or
``IMU2``-style names, ULog ``multi_id``), ``window_s: [start, end]`` (seconds from the first sample of
the message; ``end`` may be null).  Time is the log's clock in seconds.  Accelerometers log the specific
force (z about -g at rest), as the autopilots do.  Rows are indexed by the message's 1-based sequence
number among the selected messages.

Sanity, before anything is computed from a log: a sample that is NaN or infinite is refused (exit 2
naming its row and field; a noise statistic over a gap would be wrong, so rows are not dropped); an
``imu_noise`` record is taken at rest, so its accelerometer must average about 1 g and its gyro about
zero (otherwise fields are swapped or in other units: refused naming the message and field).
Whatever pymavlink prints while decoding is captured and summarised in one line
(``df.attrs["decoder_output"]``, and in the message when the log cannot be decoded).
"""

from __future__ import annotations

import io
from pathlib import Path

from aliv3_ident.core.errors import InputError

from aliv3_ident.ingest.readers.flightlog_io import EXTRA_HINT  # noqa: F401  (named in messages)
from aliv3_ident.ingest.readers.flightlog_io import captured, need as _need, said as _said, ulog_topic as _ulog_topic


def _meta(spec) -> dict:
    return dict(getattr(spec, "meta", None) or {})


def _kind(spec, path) -> str:
    kind = getattr(spec, "kind", None)
    if kind not in ("imu_noise", "compass_noise", "baro_noise"):
        raise InputError(f"flight logs are read for kinds imu_noise, compass_noise, baro_noise, motor_test "
                         f"(not '{kind}')",
                         file=path, column="kind")
    return kind


def _window(t, meta, path):
    import numpy as np

    w = meta.get("window_s")
    if w is None:
        return np.ones(len(t), bool)
    if not isinstance(w, (list, tuple)) or len(w) != 2:
        raise InputError("window_s must be [start, end] in seconds (end may be null)", file=path, column="window_s")
    t0 = t[0] if len(t) else 0.0
    lo = -np.inf if w[0] is None else t0 + float(w[0])
    hi = np.inf if w[1] is None else t0 + float(w[1])
    return (t >= lo) & (t <= hi)


#: standard gravity [m/s^2]; an IMU at rest reads between AT_REST_G[0] and AT_REST_G[1] of it
G0 = 9.80665
AT_REST_G = (0.8, 1.2)
#: largest mean rotation rate of a gyro at rest [rad/s] (bias of a hobby MEMS gyro: < 0.1 rad/s)
AT_REST_GYRO_RAD_S = 0.3


def check_finite(cols: dict, index, headers: dict, path) -> None:
    """Refuse a NaN or infinite sample, naming its row (1-based message number) and field.

    Parameters
    ----------
    cols : dict
        Column name -> values (SI).
    index : array-like
        Row numbers of the samples.
    headers : dict
        Column name -> field as named in the log.
    path : Path
        The log.
    """
    import numpy as np

    for c, v in cols.items():
        v = np.asarray(v, float)
        bad = np.flatnonzero(~np.isfinite(v))
        if len(bad):
            rows = ", ".join(str(int(index[i])) for i in bad[:5]) + (" ..." if len(bad) > 5 else "")
            raise InputError(f"{v[bad[0]]} is not a finite number; {len(bad)} sample(s) of this field are not "
                             f"finite (rows {rows})", file=path, row=int(index[bad[0]]), column=headers.get(c, c))


def check_imu_at_rest(cols: dict, headers: dict, path, gravity: float = G0) -> None:
    """Refuse an IMU record (taken at rest) whose accelerometer does not average about 1 g or whose
    gyro does not average about zero: fields swapped or units wrong.

    Parameters
    ----------
    cols : dict
        ``acc_{x,y,z}_m_s2`` [m/s^2] and ``gyro_{x,y,z}_rad_s`` [rad/s] values.
    headers : dict
        Column name -> field as named in the log.
    path : Path
        The log.
    gravity : float
        Local gravity [m/s^2].
    """
    import numpy as np

    def mean_vec(prefix, unit):
        names = [f"{prefix}_{a}_{unit}" for a in "xyz"]
        if any(n not in cols for n in names):
            return None, names
        return np.array([float(np.mean(cols[n])) for n in names]), names

    acc, names = mean_vec("acc", "m_s2")
    if acc is not None:
        norm = float(np.linalg.norm(acc))
        if not AT_REST_G[0] * gravity <= norm <= AT_REST_G[1] * gravity:
            field = headers.get(names[int(np.argmax(np.abs(acc)))], names[0])
            raise InputError(f"an IMU at rest reads about 1 g ({gravity:.2f} m/s^2) on its accelerometer; this one "
                             f"averages {norm:.4g} m/s^2: fields swapped (gyro for accelerometer?) or in other units "
                             "(g or mg instead of m/s^2?); give window_s where the vehicle rests", file=path,
                             column=field)
    gyr, names = mean_vec("gyro", "rad_s")
    if gyr is not None:
        norm = float(np.linalg.norm(gyr))
        if not norm <= AT_REST_GYRO_RAD_S:
            field = headers.get(names[int(np.argmax(np.abs(gyr)))], names[0])
            raise InputError(f"a gyro at rest reads about 0 rad/s; this one averages {norm:.4g} rad/s (at most "
                             f"{AT_REST_GYRO_RAD_S:g} accepted): fields swapped (accelerometer for gyro?) or in other "
                             "units (deg/s instead of rad/s?); give window_s where the vehicle rests", file=path,
                             column=field)


def _finish(cols: dict, index, headers: dict, path, meta, what: str, kind: str | None = None):
    import numpy as np
    import pandas as pd

    t = np.asarray(cols["time_s"], float)
    keep = _window(t, meta, path)
    if not keep.any():
        raise InputError(f"no {what} samples inside window_s {meta.get('window_s')}", file=path, column="window_s")
    cols = {k: np.asarray(v)[keep] for k, v in cols.items()}
    index = np.asarray(index)[keep]
    check_finite(cols, index, headers, path)
    if kind == "imu_noise":
        check_imu_at_rest(cols, headers, path)
    # exact duplicate records (same time and values) are dropped; other time faults are left to validation
    df = pd.DataFrame(cols, index=pd.Index(index.astype("int64"), name="line"))
    dup = df.duplicated(keep="first").to_numpy()
    n_dup = int(dup.sum())
    if n_dup:
        df = df[~dup]
    df.attrs["headers"] = headers
    df.attrs["source"] = str(path)
    df.attrs["duplicates_dropped"] = n_dup
    return df


# ----------------------------------------------------------------------------------- DataFlash

_DF = {"imu_noise": ("IMU", {"GyrX": ("gyro_x_rad_s", 1.0, 0.0), "GyrY": ("gyro_y_rad_s", 1.0, 0.0),
                             "GyrZ": ("gyro_z_rad_s", 1.0, 0.0), "AccX": ("acc_x_m_s2", 1.0, 0.0),
                             "AccY": ("acc_y_m_s2", 1.0, 0.0), "AccZ": ("acc_z_m_s2", 1.0, 0.0)},
                     {"Temp": ("temperature_K", 1.0, 273.15), "T": ("temperature_K", 1.0, 273.15)}),
       "compass_noise": ("MAG", {"MagX": ("mag_x_T", 1e-7, 0.0), "MagY": ("mag_y_T", 1e-7, 0.0),
                                 "MagZ": ("mag_z_T", 1e-7, 0.0)}, {}),
       "baro_noise": ("BARO", {"Press": ("pressure_Pa", 1.0, 0.0)},
                      {"Alt": ("altitude_m", 1.0, 0.0), "Temp": ("temperature_K", 1.0, 273.15)})}


def read_dataflash(path: Path, spec=None):
    """Read IMU, MAG or BARO messages (by the log's kind) of an ArduPilot DataFlash ``.bin`` log.

    Parameters
    ----------
    path : Path
        The DataFlash ``.bin`` file.
    spec : LogSpec
        The log's bench.yaml entry: its ``kind`` (imu_noise, compass_noise or baro_noise; motor_test is
        read by :mod:`aliv3_ident.ingest.readers.motor_test_logs`) picks the
        messages; ``meta`` may give ``instance`` (sensor index, default 0) and ``window_s``
        ([start, end] in s after the first sample).
    """
    import numpy as np

    if getattr(spec, "kind", None) == "motor_test":
        from aliv3_ident.ingest.readers.motor_test_logs import read_dataflash_motor_test

        return read_dataflash_motor_test(path, spec)
    meta = _meta(spec)
    kind = _kind(spec, path)
    mavutil = _need("pymavlink.mavutil", path, "ArduPilot DataFlash logs")
    base, fields, optional = _DF[kind]
    inst = int(meta.get("instance", 0))
    said = io.StringIO()
    try:
        with captured(said):
            mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    except Exception as e:  # pymavlink raises bare Exceptions on junk
        raise InputError(f"not a DataFlash log ({e}){_said(said)}", file=path) from None
    names = [base, f"{base}{inst + 1}"] if inst > 0 else [base]
    rows, seen_types = [], set()
    try:
        with captured(said):
            rows = _dataflash_rows(mlog, names, base, inst, seen_types)
    except Exception as e:
        raise InputError(f"DataFlash log could not be decoded ({type(e).__name__}: {e}){_said(said)}",
                         file=path) from None
    if not rows:
        raise InputError(f"no {base} messages (instance {inst}) in the log{_said(said)}", file=path, column=base)
    df = _dataflash_frame(rows, base, fields, optional, kind, path, meta)
    if said.getvalue().strip():
        df.attrs["decoder_output"] = _said(said).strip(" ;")
    return df


def _dataflash_rows(mlog, names, base, inst, seen_types) -> list:
    """The messages ``names`` of instance ``inst`` as dicts, in log order."""
    rows = []
    while True:
        m = mlog.recv_match(type=names)
        if m is None:
            break
        d = m.to_dict()
        seen_types.add(m.get_type())
        if "I" in d:
            if int(d["I"]) != inst:
                continue
        elif inst > 0 and m.get_type() == base:
            continue
        rows.append(d)
    return rows


def _dataflash_frame(rows, base, fields, optional, kind, path, meta):
    """The table of DataFlash messages ``rows`` (dicts) in SI."""
    import numpy as np

    tkey = "TimeUS" if "TimeUS" in rows[0] else "TimeMS" if "TimeMS" in rows[0] else None
    if tkey is None:
        raise InputError(f"{base} messages have no TimeUS/TimeMS field", file=path, column=base)
    scale = 1e-6 if tkey == "TimeUS" else 1e-3
    cols = {"time_s": np.array([r[tkey] for r in rows], float) * scale}
    headers = {"time_s": f"{base}.{tkey}"}
    for f, (c, fac, off) in list(fields.items()) + list(optional.items()):
        if f not in rows[0]:
            if f in fields:
                raise InputError(f"{base} messages have no field {f}", file=path, column=f"{base}.{f}")
            continue
        if c in cols:
            continue
        v = np.array([r[f] for r in rows], float)
        if f in optional and np.all(v == 0):
            continue                      # e.g. IMU.Temp = 0: not measured by this board
        cols[c] = v * fac + off
        headers[c] = f"{base}.{f}"
    if kind == "compass_noise" and all(np.all(cols[c] == 0) for c in ("mag_x_T", "mag_y_T", "mag_z_T")):
        raise InputError("every MAG message is zero: the compass was not logged", file=path, column="MAG")
    return _finish(cols, np.arange(1, len(rows) + 1), headers, path, meta, base, kind)


# ----------------------------------------------------------------------------------- ULog

_INVALID_REL = 2147483647


def _arr(data, *names):
    for n in names:
        if n in data:
            return data[n]
    return None


def read_ulog(path: Path, spec=None):
    """Read a PX4 ULog ``.ulg``: IMU, magnetometer or barometer samples (by the log's kind).

    Parameters
    ----------
    path : Path
        The ULog ``.ulg`` file.
    spec : LogSpec
        The log's bench.yaml entry: its ``kind`` (imu_noise, compass_noise or baro_noise; motor_test is
        read by :mod:`aliv3_ident.ingest.readers.motor_test_logs`) picks the
        messages; ``meta`` may give ``instance`` (sensor index, default 0) and ``window_s``
        ([start, end] in s after the first sample).
    """
    import numpy as np

    if getattr(spec, "kind", None) == "motor_test":
        from aliv3_ident.ingest.readers.motor_test_logs import read_ulog_motor_test

        return read_ulog_motor_test(path, spec)
    meta = _meta(spec)
    kind = _kind(spec, path)
    pyulog = _need("pyulog", path, "PX4 ULog logs")
    inst = int(meta.get("instance", 0))
    topics = {"imu_noise": ["sensor_combined"],
              "compass_noise": ["vehicle_magnetometer", "sensor_mag", "sensor_combined"],
              "baro_noise": ["vehicle_air_data", "sensor_baro", "sensor_combined"]}[kind]
    try:
        ulog = pyulog.ULog(str(path), message_name_filter_list=topics)
    except Exception as e:
        raise InputError(f"not a ULog file ({type(e).__name__}: {e})", file=path) from None
    for topic in topics:
        d = _ulog_topic(ulog, topic, inst if topic != "sensor_combined" else 0)
        if d is None or len(d.get("timestamp", [])) == 0:
            continue
        t_us = np.asarray(d["timestamp"], float)
        cols, headers = {}, {}
        if kind == "imu_noise":
            for ax, i in zip("xyz", range(3)):
                g = _arr(d, f"gyro_rad[{i}]", f"gyro_rad_s[{i}]")
                a = _arr(d, f"accelerometer_m_s2[{i}]")
                if g is None or a is None:
                    raise InputError("sensor_combined has no gyro_rad / accelerometer_m_s2 fields", file=path,
                                     column="sensor_combined")
                cols[f"gyro_{ax}_rad_s"] = np.asarray(g, float)
                cols[f"acc_{ax}_m_s2"] = np.asarray(a, float)
                headers[f"gyro_{ax}_rad_s"] = f"sensor_combined.gyro_rad[{i}]"
                headers[f"acc_{ax}_m_s2"] = f"sensor_combined.accelerometer_m_s2[{i}]"
            keep = np.ones(len(t_us), bool)
        elif kind == "compass_noise":
            names = {"sensor_mag": ("x", "y", "z")}.get(topic, ("magnetometer_ga[0]", "magnetometer_ga[1]",
                                                                 "magnetometer_ga[2]"))
            if any(n not in d for n in names):
                continue
            for ax, n in zip("xyz", names):
                cols[f"mag_{ax}_T"] = np.asarray(d[n], float) * 1e-4
                headers[f"mag_{ax}_T"] = f"{topic}.{n} (gauss)"
            keep = np.ones(len(t_us), bool)
            if topic == "sensor_combined":
                rel = np.asarray(d.get("magnetometer_timestamp_relative", np.zeros(len(t_us))), float)
                keep, t_us = _dehold(t_us, rel)
        else:
            if topic == "vehicle_air_data":
                spec_f = {"pressure_Pa": ("baro_pressure_pa", 1.0, 0.0), "altitude_m": ("baro_alt_meter", 1.0, 0.0),
                          "temperature_K": ("baro_temp_celcius", 1.0, 273.15)}
            elif topic == "sensor_baro":
                pres = np.asarray(d.get("pressure", [np.nan]), float)
                fac = 100.0 if np.nanmedian(pres) < 2000 else 1.0          # old sensor_baro logs mbar
                spec_f = {"pressure_Pa": ("pressure", fac, 0.0), "temperature_K": ("temperature", 1.0, 273.15)}
            else:
                spec_f = {"altitude_m": ("baro_alt_meter", 1.0, 0.0), "temperature_K": ("baro_temp_celcius", 1.0, 273.15)}
            for c, (n, fac, off) in spec_f.items():
                if n in d:
                    cols[c] = np.asarray(d[n], float) * fac + off
                    headers[c] = f"{topic}.{n}"
            if "pressure_Pa" not in cols and "altitude_m" not in cols:
                continue
            keep = np.ones(len(t_us), bool)
            if topic == "sensor_combined":
                rel = np.asarray(d.get("baro_timestamp_relative", np.zeros(len(t_us))), float)
                keep, t_us = _dehold(t_us, rel)
        if not keep.any():
            continue
        cols = {k: v[keep] for k, v in cols.items()}
        cols["time_s"] = t_us[keep] * 1e-6
        headers["time_s"] = f"{topic}.timestamp (us)"
        idx = np.flatnonzero(keep) + 1
        cols = {"time_s": cols.pop("time_s"), **{k: cols[k] for k in sorted(cols, key=lambda c: (c[:3] != "gyr", c))}}
        return _finish(cols, idx, headers, path, meta, topic, kind)
    raise InputError(f"no valid {kind.split('_')[0]} samples in topics {', '.join(topics)} (instance {inst})",
                     file=path)


def _dehold(t_us, rel):
    """Rows where a held (repeated) sample of sensor_combined is new; returns (mask, sample times in us)."""
    import numpy as np

    valid = rel != _INVALID_REL
    ts = t_us + np.where(valid, rel, 0.0)
    new = valid.copy()
    new[1:] &= ts[1:] != ts[:-1]
    return new, ts
