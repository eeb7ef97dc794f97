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
"""

from __future__ import annotations

from pathlib import Path

from aliv3_ident.core.errors import InputError

EXTRA_HINT = "pip install 'aliv3-ident[logs]'"


def _need(module: str, path, what: str):
    """Import an optional dependency or raise an InputError naming the extra to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"reading {what} needs the optional package '{module.split('.')[0]}': {EXTRA_HINT}",
                         file=path) from None


def _meta(spec) -> dict:
    return dict(getattr(spec, "meta", None) or {})


def _kind(spec, path) -> str:
    kind = getattr(spec, "kind", None)
    if kind not in ("imu_noise", "compass_noise", "baro_noise"):
        raise InputError(f"flight logs are read for kinds imu_noise, compass_noise, baro_noise (not '{kind}')",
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


def _finish(cols: dict, index, headers: dict, path, meta, what: str):
    import numpy as np
    import pandas as pd

    t = np.asarray(cols["time_s"], float)
    keep = _window(t, meta, path)
    if not keep.any():
        raise InputError(f"no {what} samples inside window_s {meta.get('window_s')}", file=path, column="window_s")
    cols = {k: np.asarray(v)[keep] for k, v in cols.items()}
    index = np.asarray(index)[keep]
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
        The log's bench.yaml entry: its ``kind`` (imu_noise, compass_noise or baro_noise) picks the
        messages; ``meta`` may give ``instance`` (sensor index, default 0) and ``window_s``
        ([start, end] in s after the first sample).
    """
    import numpy as np

    meta = _meta(spec)
    kind = _kind(spec, path)
    mavutil = _need("pymavlink.mavutil", path, "ArduPilot DataFlash logs")
    base, fields, optional = _DF[kind]
    inst = int(meta.get("instance", 0))
    try:
        mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    except Exception as e:  # pymavlink raises bare Exceptions on junk
        raise InputError(f"not a DataFlash log ({e})", file=path) from None
    names = [base, f"{base}{inst + 1}"] if inst > 0 else [base]
    rows, seen_types = [], set()
    try:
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
    except Exception as e:
        raise InputError(f"DataFlash log could not be decoded ({type(e).__name__}: {e})", file=path) from None
    if not rows:
        raise InputError(f"no {base} messages (instance {inst}) in the log", file=path, column=base)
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
    return _finish(cols, np.arange(1, len(rows) + 1), headers, path, meta, base)


# ----------------------------------------------------------------------------------- ULog

_INVALID_REL = 2147483647


def _ulog_topic(ulog, name, inst):
    for d in ulog.data_list:
        if d.name == name and d.multi_id == inst:
            return d.data
    return None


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
        The log's bench.yaml entry: its ``kind`` (imu_noise, compass_noise or baro_noise) picks the
        messages; ``meta`` may give ``instance`` (sensor index, default 0) and ``window_s``
        ([start, end] in s after the first sample).
    """
    import numpy as np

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
        return _finish(cols, idx, headers, path, meta, topic)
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
