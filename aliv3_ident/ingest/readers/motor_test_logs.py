"""Motor-test logs of autopilots -> the tidy ``motor_test`` table (time_s, motor, pwm_us, gyro_*, voltage_V).

What PX4's actuator test (``actuator_test`` / ``motor_test`` commands, logged in a ULog) and ArduPilot's
motor test (DataFlash ``.bin``) record: the vehicle free to rotate about its CG, each motor stepped alone
from its idle output while the gyroscopes log the body rates.

- ULog: gyro ``sensor_combined.gyro_rad[0..2]``; outputs ``actuator_outputs.output[k]`` (``meta:
  outputs_instance``, default 0); voltage ``battery_status.voltage_v`` when logged.
- DataFlash: gyro ``IMU.GyrX/Y/Z`` (instance 0); outputs ``RCOU.C1..C14``; voltage ``BAT.Volt``.

Outputs are held (zero-order) onto the gyro's sample times. Output channel k (1-based) drives rotor k
unless ``meta: motors: {channel: rotor id}`` maps them otherwise. A channel is *stepped* where it is more
than ``meta: step_threshold_us`` (default 50 us) above its lowest value in the log; each gyro sample is
given to the stepped channel, or, between steps, to the channel stepped next (so every block of the
table holds a motor's idle run-up and its step, as the motor-test criterion reads them). Two channels
stepped at once is refused: a motor test steps one motor at a time.
"""
from __future__ import annotations

import io
from pathlib import Path

from aliv3_ident.core.errors import InputError

__all__ = ["read_ulog_motor_test", "read_dataflash_motor_test", "assemble"]


def _meta(spec) -> dict:
    return dict(getattr(spec, "meta", None) or {})


def _channel_map(meta: dict, n_channels: int, path) -> dict:
    """{0-based channel: rotor id} from ``meta: motors`` (default: channel k -> rotor k)."""
    m = meta.get("motors")
    if m is None:
        return {k: str(k + 1) for k in range(n_channels)}
    if not isinstance(m, dict):
        raise InputError("motors must map an output channel (1-based) to a rotor id", file=path, column="motors")
    out = {}
    for ch, rid in m.items():
        try:
            k = int(ch) - 1
        except (TypeError, ValueError):
            raise InputError(f"output channel {ch!r} is not a number", file=path, column="motors") from None
        if not 0 <= k < n_channels:
            raise InputError(f"output channel {ch} is not in the log (channels 1-{n_channels})", file=path,
                             column="motors")
        out[k] = str(rid)
    return out


def assemble(t_gyro, gyro, t_out, outputs, path, meta: dict, headers: dict, t_volt=None, volt=None):
    """The ``motor_test`` table from gyro samples and output channels (see the module docstring).

    Parameters
    ----------
    t_gyro : array (n,)
        Gyro sample times [s].
    gyro : array (n, 3)
        Body rates [rad/s].
    t_out : array (m,)
        Output sample times [s].
    outputs : array (m, k)
        Output channels [us].
    path : Path
        The log (for messages).
    meta : dict
        The log's bench.yaml entry (``motors``, ``step_threshold_us``).
    headers : dict
        Source field of each column (kept in ``attrs['headers']``).
    t_volt, volt : array, optional
        Battery voltage samples [s], [V].

    Returns
    -------
    pandas.DataFrame
        Index ``line`` (1-based gyro sample), columns time_s, motor, pwm_us, gyro_x/y/z_rad_s[, voltage_V].
    """
    import numpy as np
    import pandas as pd

    t_gyro, gyro = np.asarray(t_gyro, float), np.asarray(gyro, float)
    t_out, outputs = np.asarray(t_out, float), np.asarray(outputs, float)
    if len(t_gyro) < 20 or len(t_out) < 2:
        raise InputError(f"too few samples for a motor test ({len(t_gyro)} gyro, {len(t_out)} output)", file=path)
    chans = _channel_map(meta, outputs.shape[1], path)
    thr = float(meta.get("step_threshold_us", 50.0))
    j = np.clip(np.searchsorted(t_out, t_gyro, side="right") - 1, 0, len(t_out) - 1)
    held = outputs[j][:, sorted(chans)]                                    # (n, channels used)
    stepped = held > held.min(axis=0) + thr
    both = np.flatnonzero(stepped.sum(axis=1) > 1)
    if len(both):
        raise InputError(f"two motors stepped at once at t = {t_gyro[both[0]]:.3f} s: a motor test steps one "
                         "motor at a time", file=path, column="outputs")
    if not stepped.any():
        raise InputError(f"no output channel steps by more than {thr:g} us above its idle value", file=path,
                         column="outputs")
    active = np.where(stepped.any(axis=1), stepped.argmax(axis=1), -1)
    nxt = active.copy()                         # between steps: the channel stepped next (else the last one)
    last = -1
    for i in range(len(nxt) - 1, -1, -1):
        if active[i] >= 0:
            last = active[i]
        nxt[i] = last
    if (nxt < 0).any():
        prev = active[active >= 0][-1]
        nxt[nxt < 0] = prev
    ids = [chans[k] for k in sorted(chans)]
    try:
        motor = np.array([int(ids[c]) for c in nxt])
    except ValueError:
        raise InputError("rotor ids of a motor test must be whole numbers", file=path, column="motors") from None
    cols = {"time_s": t_gyro, "motor": motor, "pwm_us": np.round(held[np.arange(len(nxt)), nxt])}
    for ax, c in zip("xyz", range(3)):
        cols[f"gyro_{ax}_rad_s"] = gyro[:, c]
    if volt is not None and len(volt):
        tv, v = np.asarray(t_volt, float), np.asarray(volt, float)
        cols["voltage_V"] = v[np.clip(np.searchsorted(tv, t_gyro, side="right") - 1, 0, len(v) - 1)]
    df = pd.DataFrame(cols, index=pd.RangeIndex(1, len(t_gyro) + 1, name="line"))
    df["motor"] = df["motor"].astype("int64")
    df.attrs["headers"] = dict(headers)
    df.attrs["source"] = str(Path(path).name)
    return df


def read_ulog_motor_test(path: Path, spec=None):
    """A PX4 ULog of an actuator test as the ``motor_test`` table.

    Parameters
    ----------
    path : Path
        The ``.ulg`` file.
    spec : LogSpec
        The log's bench.yaml entry (``meta``: ``outputs_instance``, ``motors``, ``step_threshold_us``).
    """
    import numpy as np

    from aliv3_ident.ingest.readers.flightlog_io import need as _need, ulog_topic as _ulog_topic

    meta = _meta(spec)
    pyulog = _need("pyulog", path, "PX4 ULog logs")
    try:
        ulog = pyulog.ULog(str(path), message_name_filter_list=["sensor_combined", "actuator_outputs",
                                                                  "battery_status"])
    except Exception as e:
        raise InputError(f"not a ULog file ({type(e).__name__}: {e})", file=path) from None
    sc = _ulog_topic(ulog, "sensor_combined", 0)
    ao = _ulog_topic(ulog, "actuator_outputs", int(meta.get("outputs_instance", 0)))
    if sc is None or "gyro_rad[0]" not in sc:
        raise InputError("no sensor_combined.gyro_rad in the log", file=path, column="sensor_combined")
    if ao is None:
        raise InputError("no actuator_outputs in the log (record the actuator test with the outputs logged)",
                         file=path, column="actuator_outputs")
    ks = sorted(int(k[7:-1]) for k in ao if k.startswith("output["))
    if not ks or not any(np.any(np.asarray(ao[f"output[{k}]"]) != 0) for k in ks):
        raise InputError("every actuator_outputs channel is zero", file=path, column="actuator_outputs")
    outputs = np.column_stack([np.asarray(ao[f"output[{k}]"], float) for k in ks])      # channel k + 1
    bat = _ulog_topic(ulog, "battery_status", 0)
    tv, v = (None, None) if bat is None or "voltage_v" not in bat else (np.asarray(bat["timestamp"]) * 1e-6,
                                                                         bat["voltage_v"])
    headers = {"time_s": "sensor_combined.timestamp (us)", "pwm_us": "actuator_outputs.output[k]",
               "gyro_x_rad_s": "sensor_combined.gyro_rad[0]", "gyro_y_rad_s": "sensor_combined.gyro_rad[1]",
               "gyro_z_rad_s": "sensor_combined.gyro_rad[2]", "voltage_V": "battery_status.voltage_v"}
    gyro = np.column_stack([np.asarray(sc[f"gyro_rad[{i}]"], float) for i in range(3)])
    return assemble(np.asarray(sc["timestamp"], float) * 1e-6, gyro, np.asarray(ao["timestamp"], float) * 1e-6,
                    outputs, path, meta, headers, tv, v)


def read_dataflash_motor_test(path: Path, spec=None):
    """An ArduPilot DataFlash ``.bin`` of a motor test as the ``motor_test`` table.

    Parameters
    ----------
    path : Path
        The ``.bin`` file.
    spec : LogSpec
        The log's bench.yaml entry (``meta``: ``motors``, ``step_threshold_us``).
    """
    import numpy as np

    from aliv3_ident.ingest.readers.flightlog_io import captured, need as _need, said as _said

    meta = _meta(spec)
    mavutil = _need("pymavlink.mavutil", path, "ArduPilot DataFlash logs")
    said = io.StringIO()
    rows: dict = {"IMU": [], "RCOU": [], "BAT": []}
    try:
        with captured(said):
            mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
            while True:
                m = mlog.recv_match(type=list(rows))
                if m is None:
                    break
                d = m.to_dict()
                if m.get_type() == "IMU" and int(d.get("I", 0)) != 0:
                    continue
                rows[m.get_type()].append(d)
    except Exception as e:  # pymavlink raises bare Exceptions on junk
        raise InputError(f"not a DataFlash log ({e}){_said(said)}", file=path) from None
    for need in ("IMU", "RCOU"):
        if not rows[need]:
            raise InputError(f"no {need} messages in the log{_said(said)}", file=path, column=need)
    t = lambda rs: np.array([r["TimeUS"] for r in rs], float) * 1e-6  # noqa: E731
    chans = [c for c in (f"C{k}" for k in range(1, 15)) if c in rows["RCOU"][0]]
    outputs = np.array([[r[c] for c in chans] for r in rows["RCOU"]], float)
    gyro = np.array([[r["GyrX"], r["GyrY"], r["GyrZ"]] for r in rows["IMU"]], float)
    headers = {"time_s": "IMU.TimeUS", "pwm_us": "RCOU.C<k>", "gyro_x_rad_s": "IMU.GyrX",
               "gyro_y_rad_s": "IMU.GyrY", "gyro_z_rad_s": "IMU.GyrZ", "voltage_V": "BAT.Volt"}
    bat = rows["BAT"]
    return assemble(t(rows["IMU"]), gyro, t(rows["RCOU"]), outputs, path, meta, headers,
                    t(bat) if bat else None, [r["Volt"] for r in bat] if bat else None)
