"""Generic sensor CSV: a time column and sensor columns, units in brackets or as a name suffix.

Headers may be ``gyro x [deg/s]`` / ``gyro x (deg/s)`` (as :mod:`.csv_tidy`) or carry the unit as a
suffix, as exported by flight-log tools: ``t_s``, ``gx_rad_s``, ``az_m_s2``, ``mx_mGauss``,
``press_Pa``, ``alt_m``, ``temp_C``, ``timestamp_us``.  Common short names are mapped to the columns
the noise kinds expect: ``t``/``time``/``timestamp`` -> ``time_s``; ``gx``/``gyr_x``/``gyro_x`` ->
``gyro_x_rad_s``; ``ax``/``acc_x`` -> ``acc_x_m_s2``; ``mx``/``mag_x`` -> ``mag_x_T``;
``press``/``pressure`` -> ``pressure_Pa``; ``alt``/``altitude`` -> ``altitude_m``;
``temp``/``temperature`` -> ``temperature_K``; ``heading``/``yaw`` -> ``heading_rad``.  Other columns
keep ``<slug>_<SI token>``.  Values are converted to SI; a time in microseconds or milliseconds becomes
seconds.  Separators ``,`` ``;`` or tab; decimal commas in ``;``/tab files.
"""

from __future__ import annotations

import re
from pathlib import Path

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.units import slug, split_header
from aliv3_ident.ingest.readers.csv_tidy import FAST_MIN_BYTES, fast_frame, frame_from_rows, header_row, read_rows, si_column

# name suffix (lower-case slug) -> unit as understood by units.to_si; longest first
_SUFFIX = [("_rad_s", "rad/s"), ("_deg_s", "deg/s"), ("_dps", "deg/s"), ("_m_s2", "m/s^2"), ("_m_s_s", "m/s^2"),
           ("_mgauss", "mgauss"), ("_gauss", "gauss"), ("_ga", "gauss"), ("_ut", "uT"), ("_hpa", "hPa"),
           ("_mbar", "mbar"), ("_kpa", "kPa"), ("_pa", "Pa"), ("_degc", "degC"), ("_c", "°C"), ("_k", "K"),
           ("_deg", "deg"), ("_rad", "rad"), ("_us", "us"), ("_ms", "ms"), ("_s", "s"), ("_m", "m"), ("_g", "g")]
_ALIASES = [
    (re.compile(r"^(t|time|timestamp|time_boot|timeus|timems|time_us|time_ms)$"), "time"),
    (re.compile(r"^(?:g|gy|gyr|gyro|gyros|w|omega)_?([xyz])$"), "gyro_{0}"),
    (re.compile(r"^(?:a|acc|accel|accelerometer)_?([xyz])$"), "acc_{0}"),
    (re.compile(r"^(?:m|mag|magnetometer)_?([xyz])$"), "mag_{0}"),
    (re.compile(r"^(p|press|pressure|baro_press|baro_pressure)$"), "pressure"),
    (re.compile(r"^(alt|altitude|baro_alt)$"), "altitude"),
    (re.compile(r"^(temp|temperature|baro_temp)$"), "temperature"),
    (re.compile(r"^(heading|hdg|yaw|psi)$"), "heading"),
]
_TIME_FACTOR = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


def _split(header: str) -> tuple[str, str | None]:
    """(name slug, unit) from ``name [unit]`` or ``name_unitsuffix``."""
    name, unit = split_header(header)
    s = slug(name)
    if unit is not None:
        return s, unit
    low = s.lower()
    for suf, u in _SUFFIX:
        if low.endswith(suf) and len(low) > len(suf):
            return low[: -len(suf)], u
    return low, None


def _canonical(name: str) -> str:
    for pat, out in _ALIASES:
        m = pat.match(name.lower())
        if m:
            return out.format(*m.groups()) if "{0}" in out else out
    return name.lower()


def read(path: Path, spec=None):
    """Read a sensor CSV into SI columns (``time_s`` first; index ``line``).

    Parameters
    ----------
    path : Path
        The CSV file.
    spec : LogSpec, optional
        The log's bench.yaml entry (the common reader signature; not used).
    """
    big = Path(path).stat().st_size >= FAST_MIN_BYTES
    headers, delim = header_row(path) if big else (None, None)
    rows = None
    if headers is None:
        headers, rows, delim = read_rows(path)
    while headers and headers[-1] == "":
        headers.pop()
    if not headers:
        raise InputError("no header row", file=path, row=1)
    cols, conv = [], []
    for h in headers:
        if h == "":
            raise InputError("empty column header", file=path, row=1, column=f"#{len(cols) + 1}")
        name, unit = _split(h)
        canon = _canonical(name)
        if canon == "time":
            u = (unit or "s").strip().lower().replace("µ", "u").replace("μ", "u")
            if u not in _TIME_FACTOR:
                raise InputError(f"time unit '{unit}' (expected s, ms or us)", file=path, row=1, column=h)
            cols.append("time_s")
            conv.append((_TIME_FACTOR[u], 0.0))
            continue
        col, cv = si_column(path, h, canon, unit)
        cols.append(col)
        conv.append(cv)
    if "time_s" not in cols:
        raise InputError("a sensor CSV needs a time column (t_s, time [s], timestamp_us, ...)", file=path, row=1)
    if rows is None:
        df = fast_frame(path, headers, cols, conv, delim, first="time_s")
        if df is not None:
            return df
        _, rows, delim = read_rows(path)      # the row parser names what the fast path refused
    return frame_from_rows(path, headers, cols, conv, rows, delim, pad_short_rows=False, first="time_s")
