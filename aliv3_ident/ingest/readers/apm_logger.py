"""Readers for the thesis's own Arduino loggers (Appendix E) on the APM1 board.

The sketches print, after a line ``initializing test_motors...``:

* IMU (``apm_imu``): header ``gyro_z[] gyro_x[] gyro_y[] temp[°] ax[] ay[] az[] pitot``, then the eight
  raw ADC counts ``APM_ADC.Ch(0..7)`` separated by spaces, every ``millis() - timer > 20`` ms;
* compass (``apm_compass``): header ``RumoMagnetico[0] Raw_X Raw_Y Raw_Z`` printed WITHOUT a newline
  (so the first record is glued to it), then ``heading[deg] Mag_Y Mag_X Mag_Z`` every ``> 100`` ms
  (the code prints ``Mag_Y`` before ``Mag_X``, whatever the header says);
* barometer (``apm_baro``): header ``Pressure[Pa] Temperature[°C] Altitude[m]``, then the integer
  pressure, ``Temp/10.0`` and the altitude the sketch computes (``44330*(1-(p/101325)^0.190295)``) every
  ``> 50`` ms.

Every sketch also echoes a typed PWM command (``I have received: 49``, ``I am printing the entire
string``, the string, ``Printing the value:``, the value, ``Value is (NOT) between 900 and 2100``,
``Error with the input``); each received character costs one pass through ``loop()`` with a
``delay(500)``.  Those lines are skipped and counted (column ``skipped_lines``: lines skipped just
before each record), and each pass (``I have received`` / ``I am printing ...``) is a 500 ms pause.

Time: the loggers print no time.  Unless the capture has a time column (``time_column: s|ms`` in the
log's bench.yaml entry, the first field of every line, e.g. from a timestamping serial terminal),
time is synthesized from the nominal period: ``period_ms`` (default 21, 101, 51 ms: the sketches'
``> 20``, ``> 100``, ``> 50`` tests on the integer ``millis()`` fire one millisecond after the
threshold), with ``echo_delay_ms`` (500) per echo pass.  The ``time_s`` header then says
"synthesized", so the noise stage reports the rate as assumed, not measured.

Conversion (IMU, compass field): the log entry must carry ``datasheet:`` (the bench.yaml
``sensors.datasheet`` block, usually through the YAML alias ``datasheet: *apm1``).  Counts become volts
(``Vref/2^bits`` per count) and SI through the sensitivities.  Zero offsets: ``zero: estimate``
(default; the record is static and level: gyros read 0, accelerometer x, y read 0 and z reads +g as in
the thesis's ``a = S g`` convention, eq. 2.100), ``zero: datasheet`` (``zero_output`` volts) or a
mapping ``{gyro_x: counts, ...}``.  ``signs: {gyro_x: -1, ...}`` flips axes.  The temperature and
pitot channels stay in counts.

Sanity: a capture holding a NUL byte (damaged on the serial line or the card) is refused naming the
line and the byte offset; with ``zero: datasheet`` an IMU capture (taken at rest) must average about
1 g on the accelerometer and about 0 rad/s on the gyros, else the ``channels`` order or the
datasheet's units are wrong.
"""

from __future__ import annotations

import re
from pathlib import Path

from aliv3_ident.core.errors import InputError

IMU_CHANNELS = ("gyro_z", "gyro_x", "gyro_y", "temperature", "acc_x", "acc_y", "acc_z", "pitot")
COMPASS_FIELDS = ("heading", "mag_y", "mag_x", "mag_z")     # as the sketch prints them
BARO_FIELDS = ("pressure", "temperature", "altitude")
PERIOD_MS = {"imu": 21.0, "compass": 101.0, "baro": 51.0}
HEADERS = {"imu": "gyro_z", "compass": "RumoMagnetico", "baro": "Pressure"}
ECHO_DELAY_MS = 500.0

_ECHO = re.compile(r"^\s*(initializing\b.*|I have received:.*|I am printing the entire string.*|Printing the value:?.*|"
                   r"Value is (NOT )?between 900 and 2100.*|Error with the input.*)\s*$", re.IGNORECASE)
_PASS = re.compile(r"^\s*(I have received:|I am printing the entire string)", re.IGNORECASE)
_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _meta(spec) -> dict:
    return dict(getattr(spec, "meta", None) or {})


def _time_unit(meta: dict, path) -> float | None:
    tc = meta.get("time_column")
    if tc in (None, False):
        return None
    if tc in ("s", True):
        return 1.0
    if tc == "ms":
        return 1e-3
    if tc == "us":
        return 1e-6
    raise InputError("time_column must be s, ms or us", file=path, column="time_column")


def scan(path: Path, logger: str, n_fields: int, spec=None):
    """Split a capture into records and skipped lines.

    Returns ``(records, info)``: records are ``(line, fields, skipped_before, passes_before)``;
    ``info`` counts the skipped lines by reason (``startup``, ``echo``, ``garbled``), the header line
    and the replacement characters of undecodable bytes.

    Parameters
    ----------
    path : Path
        The capture (text printed by the logger sketch).
    logger : str
        Which sketch printed it: ``imu``, ``compass`` or ``baro``.
    n_fields : int
        Data fields per record, not counting the optional time column.
    spec : LogSpec, optional
        The log's bench.yaml entry; ``meta`` gives ``time_column`` (s | ms | us) and
        ``max_garbled_fraction`` (default 0.01).

    Raises
    ------
    InputError
        An empty file, no record of the expected shape, or more garbled lines than allowed.
    """
    raw = Path(path).read_bytes()
    if not raw.strip():
        raise InputError("file is empty", file=path)
    nul = raw.find(b"\x00")
    if nul >= 0:                       # a capture damaged on the serial line or the card: never guess
        n_nul = raw.count(b"\x00")
        raise InputError(f"record damaged by a NUL byte at byte offset {nul} ({n_nul} NUL byte(s) in "
                         "the file); the sketches print text only", file=path, row=raw.count(b"\n", 0, nul) + 1)
    text = raw.decode("utf-8", errors="replace")
    meta = _meta(spec)
    tunit = _time_unit(meta, path)
    want = n_fields + (1 if tunit else 0)
    head = HEADERS[logger]
    records, info = [], {"startup": 0, "echo": 0, "garbled": 0, "header_line": None,
                         "undecodable_bytes": text.count("\ufffd"), "first_garbled": None}
    skipped = passes = 0
    in_echo = False
    seen_header = False
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip().lstrip("\ufeff")
        if not s:
            continue
        fields = s.split()
        body = fields[1:] if tunit else fields
        if not seen_header and body and body[0].startswith(head):
            seen_header = True
            info["header_line"] = lineno
            skipped += 1
            info["startup"] += 1
            if logger == "compass":            # header printed without newline: a record may follow
                m = re.search(r"Raw_Z(.*)$", s)
                rest = m.group(1).split() if m else []
                if rest:
                    fields = (fields[:1] if tunit else []) + rest
                    skipped -= 1
                    info["startup"] -= 1
                else:
                    continue
            else:
                continue
        if _ECHO.match(" ".join(fields[1:] if tunit else fields)) or _ECHO.match(s):
            if not seen_header and s.lower().startswith("initializing"):
                info["startup"] += 1
            else:
                info["echo"] += 1
            skipped += 1
            if _PASS.match(" ".join(fields[1:] if tunit else fields)) or _PASS.match(s):
                passes += 1
            in_echo = True
            continue
        ok = len(fields) == want and _parse_ok(fields, logger, bool(tunit))
        if not ok:
            skipped += 1
            if in_echo:
                info["echo"] += 1                # the typed string / value lines of an echo block
            elif not seen_header:
                info["startup"] += 1
            else:
                info["garbled"] += 1
                if info["first_garbled"] is None:
                    info["first_garbled"] = (lineno, s[:60])
            continue
        records.append((lineno, fields, skipped, passes))
        skipped = passes = 0
        in_echo = False
    if not records:
        raise InputError(f"no {logger} records ({want} numbers per line) found; "
                         f"{info['echo']} echo and {info['garbled'] + info['startup']} other lines skipped", file=path)
    max_bad = float(meta.get("max_garbled_fraction", 0.01))
    if info["garbled"] > max(3, max_bad * len(records)):
        ln, txt = info["first_garbled"]
        raise InputError(f"{info['garbled']} lines are neither {logger} records nor the sketch's echo lines "
                         f"(first: '{txt}'); more than {100 * max_bad:g} % of the records", file=path, row=ln)
    return records, info


def _parse_ok(fields, logger: str, tcol: bool) -> bool:
    vals = fields[1:] if tcol else fields
    if tcol and not _FLOAT.match(fields[0]):
        return False
    if logger == "imu":
        return all(_INT.match(v) for v in vals)
    if logger == "compass":
        return bool(_FLOAT.match(vals[0])) and all(_INT.match(v) or _FLOAT.match(v) for v in vals[1:])
    return all(_FLOAT.match(v) for v in vals)


def _time(records, info, meta, logger, path):
    """Time column (s) and its header description."""
    import numpy as np

    tunit = _time_unit(meta, path)
    if tunit:
        t = np.array([float(r[1][0]) for r in records]) * tunit
        t = t - t[0]
        return t, f"time (from the capture's time column, {meta.get('time_column')})"
    try:
        period = float(meta.get("period_ms", PERIOD_MS[logger])) * 1e-3
        delay = float(meta.get("echo_delay_ms", ECHO_DELAY_MS)) * 1e-3
    except (TypeError, ValueError):
        raise InputError("period_ms and echo_delay_ms must be numbers", file=path, column="period_ms") from None
    if period <= 0:
        raise InputError("period_ms must be positive", file=path, column="period_ms")
    steps = np.array([max(period, r[3] * delay) for r in records])
    steps[0] = 0.0
    t = np.cumsum(steps)
    return t, (f"time (synthesized: {1e3 * period:g} ms nominal period of the Appendix E logger, "
               f"{1e3 * delay:g} ms per echo pass; the capture has no time column)")


def _datasheet(meta, path, required=True):
    ds = meta.get("datasheet")
    if ds is None:
        if required:
            raise InputError("the log entry needs the sensor datasheet to convert ADC counts: add "
                             "'datasheet: *apm1' (the bench.yaml sensors.datasheet block)", file=path,
                             column="datasheet")
        return None
    from aliv3_ident.ingest.datasheet import parse_datasheet

    return parse_datasheet(ds, key="logs.datasheet")


def _frame(cols: dict, index, headers: dict, path):
    import pandas as pd

    df = pd.DataFrame(cols, index=pd.Index(index, name="line"))
    df.attrs["headers"] = headers
    df.attrs["source"] = str(path)
    return df


def read_imu(path: Path, spec=None):
    """Read an IMU capture (8 raw ADC counts per line) into SI columns.

    Columns: ``time_s``, ``gyro_{x,y,z}_rad_s``, ``acc_{x,y,z}_m_s2``, ``temperature_counts``,
    ``pitot_counts``, ``skipped_lines``.  ``df.attrs`` also holds ``skipped`` (by reason), ``zero_counts``
    and ``resolution`` (SI per count) for direct use.

    Parameters
    ----------
    path : Path
        The capture.
    spec : LogSpec, optional
        The log's bench.yaml entry; ``meta`` must hold the ``datasheet`` (adc, accelerometer,
        gyroscope) and may give ``channels``, ``zero``, ``signs``, ``time_column`` (s | ms | us,
        when the capture has one), ``period_ms``, ``echo_delay_ms``.
    """
    import numpy as np

    meta = _meta(spec)
    ds = _datasheet(meta, path)
    if "adc" not in ds or "accelerometer" not in ds or "gyroscope" not in ds:
        raise InputError("the datasheet needs adc, accelerometer and gyroscope", file=path, column="datasheet")
    channels = tuple(meta.get("channels", IMU_CHANNELS))
    if sorted(channels) != sorted(IMU_CHANNELS):
        raise InputError(f"channels must be a permutation of {list(IMU_CHANNELS)}", file=path, column="channels")
    records, info = scan(path, "imu", len(channels), spec)
    tcol = 1 if _time_unit(meta, path) else 0
    counts = np.array([[int(v) for v in r[1][tcol:]] for r in records], dtype=float)
    lines = [r[0] for r in records]
    adc = ds["adc"]
    top = 2 ** adc["bits"] - 1
    bad = np.argwhere((counts < 0) | (counts > top))
    if len(bad):
        i, j = bad[0]
        raise InputError(f"{int(counts[i, j])} counts is outside the {adc['bits']}-bit ADC range 0-{top}",
                         file=path, row=lines[i], column=channels[j])
    col = {c: counts[:, k] for k, c in enumerate(channels)}
    t, t_desc = _time(records, info, meta, "imu", path)
    acc, gyr = ds["accelerometer"], ds["gyroscope"]
    res = {}
    for k, ax in enumerate("xyz"):
        res[f"acc_{ax}"] = adc["lsb"] / acc["sensitivity"][k]
        res[f"gyro_{ax}"] = adc["lsb"] / gyr["sensitivity"][k]
    zero_mode = meta.get("zero", "estimate")
    signs = meta.get("signs") or {}
    gravity = acc["g"]
    zero = {}
    for name in ("gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"):
        c = col[name]
        if isinstance(zero_mode, dict):
            if name not in zero_mode:
                raise InputError(f"zero needs a value for {name} (counts)", file=path, column=f"zero.{name}")
            zero[name] = float(zero_mode[name])
        elif zero_mode == "datasheet":
            sens = acc if name.startswith("acc") else gyr
            if sens.get("zero_output") is None:
                raise InputError(f"zero: datasheet needs {'accelerometer' if name.startswith('acc') else 'gyroscope'}"
                                 f".zero_output in the datasheet", file=path, column="zero")
            zero[name] = sens["zero_output"]["xyz".index(name[-1])] / adc["lsb"]
        elif zero_mode == "estimate":
            sign = float(signs.get(name, 1.0))
            expect = gravity if name == "acc_z" else 0.0      # level, static, thesis 'a = S g' sign
            zero[name] = float(np.mean(c)) - sign * expect / res[name]
        else:
            raise InputError("zero must be 'estimate', 'datasheet' or a mapping of counts", file=path, column="zero")
    out = {"time_s": t}
    headers = {"time_s": t_desc}
    for name, unit in (("gyro_x", "rad_s"), ("gyro_y", "rad_s"), ("gyro_z", "rad_s"),
                       ("acc_x", "m_s2"), ("acc_y", "m_s2"), ("acc_z", "m_s2")):
        sign = float(signs.get(name, 1.0))
        out[f"{name}_{unit}"] = sign * (col[name] - zero[name]) * res[name]
        headers[f"{name}_{unit}"] = f"{name} (ADC channel {channels.index(name)}, counts -> {unit.replace('_', '/')})"
    out["temperature_counts"] = col["temperature"]
    out["pitot_counts"] = col["pitot"]
    out["skipped_lines"] = np.array([r[2] for r in records], dtype="int64")
    headers.update(temperature_counts="temp (ADC counts)", pitot_counts="pitot (ADC counts)",
                   skipped_lines="lines skipped before this record (echo/startup/garbled)")
    from aliv3_ident.ingest.readers.flightlogs import check_imu_at_rest

    if zero_mode == "datasheet":       # absolute readings ('estimate' reads 1 g by construction; a mapping of
        check_imu_at_rest(out, headers, path, gravity)   # counts may have taken gravity out)
    df = _frame(out, lines, headers, path)
    df.attrs.update(skipped={k: info[k] for k in ("startup", "echo", "garbled")}, zero_counts=zero,
                    resolution=res, header_line=info["header_line"])
    return df


def read_compass(path: Path, spec=None):
    """Read a compass capture: ``time_s``, ``heading_rad``, ``mag_{x,y,z}_T`` (``_counts`` without a
    magnetometer gain in the datasheet), ``skipped_lines``.

    ``field_order`` (default ``[heading, mag_y, mag_x, mag_z]``, as the sketch prints) names the fields.

    Parameters
    ----------
    path : Path
        The capture.
    spec : LogSpec, optional
        The log's bench.yaml entry; ``meta`` may give ``field_order``, ``datasheet`` (magnetometer
        ``counts_per_T``), ``time_column`` (s | ms | us, when the capture has one), ``period_ms``,
        ``echo_delay_ms``.
    """
    import numpy as np

    meta = _meta(spec)
    order = tuple(meta.get("field_order", COMPASS_FIELDS))
    if sorted(order) != sorted(COMPASS_FIELDS):
        raise InputError(f"field_order must be a permutation of {list(COMPASS_FIELDS)}", file=path,
                         column="field_order")
    ds = _datasheet(meta, path, required=False)
    gain = (ds or {}).get("magnetometer", {}).get("counts_per_T")
    records, info = scan(path, "compass", 4, spec)
    tcol = 1 if _time_unit(meta, path) else 0
    vals = np.array([[float(v) for v in r[1][tcol:]] for r in records])
    lines = [r[0] for r in records]
    col = {c: vals[:, k] for k, c in enumerate(order)}
    h = col["heading"]
    bad = np.flatnonzero(np.abs(h) > 360.0)
    if len(bad):
        raise InputError(f"heading {h[bad[0]]:g} deg is not an angle", file=path, row=lines[bad[0]], column="heading")
    t, t_desc = _time(records, info, meta, "compass", path)
    out = {"time_s": t, "heading_rad": np.radians(h)}
    headers = {"time_s": t_desc, "heading_rad": "RumoMagnetico (deg)"}
    for c in ("mag_x", "mag_y", "mag_z"):
        if gain:
            out[f"{c}_T"] = col[c] / gain
            headers[f"{c}_T"] = f"{c} (counts / {gain * 1e-4:g} counts/gauss)"
        else:
            out[f"{c}_counts"] = col[c]
            headers[f"{c}_counts"] = f"{c} (counts)"
    out["skipped_lines"] = np.array([r[2] for r in records], dtype="int64")
    headers["skipped_lines"] = "lines skipped before this record (echo/startup/garbled)"
    df = _frame(out, lines, headers, path)
    df.attrs.update(skipped={k: info[k] for k in ("startup", "echo", "garbled")}, header_line=info["header_line"])
    return df


def read_baro(path: Path, spec=None):
    """Read a barometer capture: ``time_s``, ``pressure_Pa``, ``temperature_K``, ``altitude_m`` (the
    sketch's own altitude), ``skipped_lines``.

    Parameters
    ----------
    path : Path
        The capture.
    spec : LogSpec, optional
        The log's bench.yaml entry; ``meta`` may give ``time_column`` (s | ms | us, when the capture
        has one), ``period_ms``, ``echo_delay_ms``.
    """
    import numpy as np

    meta = _meta(spec)
    records, info = scan(path, "baro", 3, spec)
    tcol = 1 if _time_unit(meta, path) else 0
    vals = np.array([[float(v) for v in r[1][tcol:]] for r in records])
    lines = [r[0] for r in records]
    p = vals[:, 0]
    bad = np.flatnonzero((p < 1e4) | (p > 1.2e5))
    if len(bad):
        raise InputError(f"pressure {p[bad[0]]:g} Pa is outside 10-120 kPa (the BMP085 reads 30-110 kPa)",
                         file=path, row=lines[bad[0]], column="Pressure[Pa]")
    t, t_desc = _time(records, info, meta, "baro", path)
    out = {"time_s": t, "pressure_Pa": p, "temperature_K": vals[:, 1] + 273.15, "altitude_m": vals[:, 2],
           "skipped_lines": np.array([r[2] for r in records], dtype="int64")}
    headers = {"time_s": t_desc, "pressure_Pa": "Pressure[Pa]", "temperature_K": "Temperature[°C]",
               "altitude_m": "Altitude[m]", "skipped_lines": "lines skipped before this record (echo/startup/garbled)"}
    df = _frame(out, lines, headers, path)
    df.attrs.update(skipped={k: info[k] for k in ("startup", "echo", "garbled")}, header_line=info["header_line"])
    return df

