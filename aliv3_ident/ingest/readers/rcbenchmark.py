"""Reader for Tyto Robotics / RCbenchmark thrust-stand CSV logs (Series 1520/1580/1585 software).

One header row of ``Name (unit)`` cells, comma separated, then one row per sample (continuous logs)
or per averaged step (the "steps" scripts).  Quirks handled:

- UTF-8 with a BOM (older files in Windows-1252 are accepted too); ``µ`` as U+00B5 or U+03BC,
  ``·`` (U+00B7) in ``N·m``, ``º`` (U+00BA) or ``°`` in temperatures;
- a trailing comma on every line (one extra empty cell), rows with fewer fields (padded: missing);
- two header families: ``ESC signal (µs)``/``Servo 1 (µs)`` ... and ``ESC (µs)``/``Servo (µs)``;
- thrust in kgf, gf, g, N or lbf (converted to N; the sign is kept as logged, see ``thrust_sign`` in
  :func:`aliv3_ident.identify.motors.stand_steps`); torque in N·m;
- debug columns (load cells, pin states, ``Debug n``), ``App message`` and columns appended by
  user scripts (no unit: kept as text or numbers, as written);
- a non-monotonic ``Time (s)`` (kept as logged; rows stay in file order).

Output columns: ``time_s``, ``pwm_us`` (from the ESC column), ``thrust_N``, and where present
``torque_N_m``, ``voltage_V``, ``current_A``, ``motor_electrical_speed_rad_s``,
``motor_optical_speed_rad_s`` and ``speed_rad_s`` — the rotor speed actually measured: the optical
probe when it reads anything, else the electrical one (``rpm_source: optical|electrical`` in the
log's bench.yaml entry forces one).  Other columns follow the ``<slug>_<SI token>`` rule; a unit the
program does not know gives ``<slug>_raw`` (values unconverted).  The index is the 1-based file line
(``line``); ``df.attrs['headers']`` maps each column to its header as written.
"""

from __future__ import annotations

import csv
import io
import math
import unicodedata
from pathlib import Path

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.units import column_name, slug, split_header, to_si
from aliv3_ident.ingest.readers.csv_tidy import finite_float, read_text

MISSING = {"", "nan", "NaN", "NA", "-"}      # "inf" is refused like 1e999: not finite, not missing

# slug of the header name -> (output column, SI token expected, role)
_ESSENTIAL = {
    "time": ("time_s", "s"),
    "esc_signal": ("pwm_us", "us"),
    "esc": ("pwm_us", "us"),
    "thrust": ("thrust_N", "N"),
    "torque": ("torque_N_m", "N_m"),
    "voltage": ("voltage_V", "V"),
    "current": ("current_A", "A"),
    "motor_electrical_speed": ("motor_electrical_speed_rad_s", "rad_s"),
    "motor_optical_speed": ("motor_optical_speed_rad_s", "rad_s"),
}


def _windows_export(raw: bytes):
    """cp1252 for old Windows exports (µ = 0xB5) of a stand log, else None."""
    return "cp1252" if b"ESC" in raw.split(b"\n", 1)[0] and b"\x00" not in raw[:4096] else None


def _decode(path: Path) -> str:
    return read_text(path, fallback=_windows_export)


def _norm_header(h: str) -> str:
    h = unicodedata.normalize("NFC", h.replace("\ufeff", "")).strip()
    return h.replace("\u03bc", "\u00b5")   # Greek mu -> micro sign


def _unit_for(name: str, unit: str, path, header: str, essential: bool):
    """(SI token, factor, offset) or None when unknown (non-essential columns only)."""
    try:
        return to_si(unit, name)
    except KeyError:
        pass
    if "/" in unit:   # composite, e.g. gf/W, N/W
        num, den = unit.split("/", 1)
        try:
            tn, fn, on = to_si(num, name)
            td, fd, od = to_si(den, "")
        except KeyError:
            tn = None
        if tn is not None and on == 0 and od == 0:
            return (f"{tn}_per_{td}", fn / fd, 0.0)
    if essential:
        raise InputError(f"unknown unit '{unit}'", file=path, row=1, column=header)
    return None


def read(path: Path, spec=None):
    """Read an RCbenchmark / Tyto CSV log into a DataFrame with SI columns (index ``line``).

    Parameters
    ----------
    path : Path
        The CSV file.
    spec : LogSpec, optional
        Its bench.yaml entry; ``spec.meta['rpm_source']`` ('optical' | 'electrical') picks the
        rotor-speed column copied to ``speed_rad_s`` (default: whichever reads non-zero, optical first).

    Raises
    ------
    InputError
        Empty or non-text file, no ESC or thrust column, unknown unit of an essential column,
        duplicate columns, a row with more cells than the header, a cell that is not a number.
    """
    path = Path(path)
    headers, rows = _split_rows(path)
    cols, conv = _columns(path, headers)
    if not rows:
        raise InputError("no data rows after the header", file=path, row=2)
    df = _table(path, headers, rows, cols, conv)
    hdr = dict(zip(cols, headers))
    chosen = _speed_column(df, path, spec)
    if chosen is not None:
        df["speed_rad_s"] = df[chosen]
        hdr["speed_rad_s"] = hdr[chosen]
    df.attrs["headers"] = hdr
    df.attrs["source"] = str(path)
    return df


def _split_rows(path: Path):
    """``(headers, rows)``: the normalised header cells (trailing empty ones dropped) and the
    non-empty data rows as ``(line number, cells)``."""
    text = _decode(path)
    first = text.splitlines()[0] if text.splitlines() else ""
    delim = ";" if (";" in first and "," not in first) else ","
    reader = csv.reader(io.StringIO(text), delimiter=delim)
    headers = None
    rows = []
    while True:
        try:
            cells = next(reader)
        except StopIteration:
            break
        except csv.Error as e:
            raise InputError(f"malformed CSV: {e}", file=path, row=max(reader.line_num, 1)) from None
        if headers is None:
            headers = [_norm_header(c) for c in cells]
            continue
        if not any(c.strip() for c in cells):
            continue
        rows.append((reader.line_num, cells))
    if not headers or not any(headers):
        raise InputError("no header row", file=path, row=1)
    while headers and headers[-1] == "":
        headers.pop()   # the trailing comma
    if any(h == "" for h in headers):
        raise InputError("empty column header", file=path, row=1, column=f"#{headers.index('') + 1}")
    return headers, rows


def _columns(path: Path, headers: list):
    """``(cols, conv)``: each header's output column and its ``(factor, offset)`` to SI (None: a
    unit-less text column); the ESC and thrust columns must be there."""
    cols, conv, seen = [], [], {}
    for h in headers:
        name, unit = split_header(h)
        key = slug(name)
        ess = _ESSENTIAL.get(key)
        if unit is None:
            col, cv = slug(name), None
        else:
            u = _unit_for(name, unit, path, h, essential=ess is not None)
            if u is None:
                col, cv = f"{slug(name)}_raw", (1.0, 0.0)
            else:
                tok, fac, off = u
                if ess is not None and tok != ess[1]:
                    raise InputError(f"unit '{unit}' is not a unit of {ess[0].rsplit('_', 1)[0]} "
                                     f"(expected {ess[1]})", file=path, row=1, column=h)
                col = ess[0] if ess is not None else column_name(name, tok)
                cv = (fac, off)
        if col in seen:
            if ess is not None or col in ("pwm_us", "thrust_N"):
                raise InputError(f"duplicate column (same as '{seen[col]}')", file=path, row=1, column=h)
            k = 2
            while f"{col}_{k}" in seen:
                k += 1
            col = f"{col}_{k}"
        seen[col] = h
        cols.append(col)
        conv.append(cv)
    for need, what in (("pwm_us", "ESC signal (µs)"), ("thrust_N", "Thrust (N|kgf|gf|lbf)")):
        if need not in seen:
            raise InputError(f"not an RCbenchmark log: no '{what}' column "
                             f"(found: {', '.join(headers)})", file=path, row=1)
    return cols, conv


def _table(path: Path, headers: list, rows: list, cols: list, conv: list):
    """The data rows converted to SI (missing cells NaN, short rows padded), index = file line;
    unit-less script columns that hold only numbers become numeric."""
    import pandas as pd

    n = len(headers)
    data = {c: [] for c in cols}
    index = []
    for lineno, cells in rows:
        while len(cells) > n and cells[-1].strip() == "":
            cells = cells[:-1]
        if len(cells) > n:
            raise InputError(f"{len(cells)} cells but the header has {n} columns", file=path, row=lineno)
        if len(cells) < n:
            cells = list(cells) + [""] * (n - len(cells))   # short row (e.g. log cut off): missing
        for h, c, cv, cell in zip(headers, cols, conv, cells):
            data[c].append(_cell(cell.strip(), cv, path, lineno, h))
        index.append(lineno)
    df = pd.DataFrame(data, index=pd.Index(index, name="line"))
    # unit-less script columns that hold only numbers become numeric
    for c, cv in zip(cols, conv):
        if cv is None:
            num = pd.to_numeric(df[c], errors="coerce")
            if df[c].notna().any() and num.notna().sum() == df[c].notna().sum():
                df[c] = num.astype(float)
    return df


def _cell(cell: str, cv, path: Path, lineno: int, h: str):
    """One stripped cell: text (None when empty) without a conversion, else its SI value (NaN when missing)."""
    if cv is None:
        return None if cell == "" else cell
    if cell in MISSING:
        return math.nan
    return finite_float(cell, path, lineno, h) * cv[0] + cv[1]


def _speed_column(df, path: Path, spec):
    """The rotor-speed column copied to ``speed_rad_s`` (``rpm_source`` of the log's bench.yaml
    entry, else the optical probe when it reads anything, else the electrical one), or None."""
    import numpy as np

    meta = dict(getattr(spec, "meta", None) or {})
    src = str(meta.get("rpm_source", "auto")).lower()
    have = {k: f"motor_{k}_speed_rad_s" for k in ("optical", "electrical") if f"motor_{k}_speed_rad_s" in df}
    if src not in ("auto", "optical", "electrical"):
        raise InputError("rpm_source must be 'optical', 'electrical' or 'auto'", file="bench.yaml",
                         column=f"logs.{getattr(spec, 'name', path.name)}.rpm_source")
    if src != "auto":
        if src not in have:
            raise InputError(f"rpm_source is '{src}' but the log has no Motor {src.title()} Speed column",
                             file=path, row=1)
        return have[src]
    nz = {k: int(np.nansum(np.abs(df[c].to_numpy(float)) > 0)) for k, c in have.items()}
    for k in ("optical", "electrical"):
        if k in nz and nz[k] > 0:
            return have[k]
    if have:
        return next(iter(have.values()))
    return None
