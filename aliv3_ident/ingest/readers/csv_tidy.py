"""Tidy CSV reader: one header row of ``name [unit]`` or ``name (unit)`` cells.

Accepts UTF-8 with or without BOM, ``,`` ``;`` or tab separators (sniffed from the header),
decimal commas in ``;``/tab files ("0,5272"), and ``-`` or an empty cell as missing.
Headers without a unit are text (identifier) columns.  Values are converted to SI.

Refused (InputError naming file, row, column): a row with more or fewer cells than the header
(e.g. a row typed with ``,`` in a ``;`` file), a number that is not plain decimal notation, a ``.``
in a number of a decimal-comma file ("4.821" is a thousands separator or a typo there), more than
one decimal comma, infinities, and a cell longer than the csv module's field limit.
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.units import column_name, split_header, to_si

MISSING = {"", "-", "–", "—", "nan", "NaN", "NA"}
_PLAIN = re.compile(r"^[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?$")


def sniff_delimiter(header_line: str) -> str:
    """``;`` or tab when the header uses it, else ``,``.

    Parameters
    ----------
    header_line : str
        The file's first line.
    """
    if "\t" in header_line:
        return "\t"
    if ";" in header_line:
        return ";"
    return ","


def parse_number(cell: str, *, decimal_comma: bool) -> float:
    """Parse one cell; raises ValueError (its message says why, may be empty) for anything but a plain number.

    Parameters
    ----------
    cell : str
        The cell text.
    decimal_comma : bool
        The file writes decimals with a comma (a delimiter other than ``,``).
    """
    s = cell.strip()
    if decimal_comma:
        if "." in s:
            raise ValueError("a '.' in a decimal-comma file: write 4821 or 0,5272, no thousands separator")
        if s.count(",") > 1:
            raise ValueError("more than one decimal comma")
        s = s.replace(",", ".")
    elif "," in s:
        raise ValueError("a ',' in a ','-separated file")
    if not _PLAIN.match(s):
        raise ValueError("")
    v = float(s)
    if math.isinf(v):
        raise ValueError("beyond the range of a floating-point number")
    return v


def finite_float(cell: str, path, row: int, column: str) -> float:
    """``float(cell)``, refusing text and infinities / NaN with an InputError naming file, row and column.

    Parameters
    ----------
    cell : str
        The cell text (stripped).
    path : Path
        The file, for the error.
    row : int
        Its line number.
    column : str
        Its header.
    """
    try:
        v = float(cell)
    except ValueError:
        raise InputError(f"'{cell}' is not a number", file=path, row=row, column=column) from None
    if not math.isfinite(v):
        raise InputError(f"'{cell}' is not a finite number", file=path, row=row, column=column)
    return v


def read_text(path: Path, *, fallback=None) -> str:
    """File text as UTF-8 (BOM stripped); InputError for empty or non-UTF-8 files.

    ``fallback(raw_bytes) -> encoding | None`` may name another encoding for files that are not UTF-8.

    Parameters
    ----------
    path : Path
        The file.
    fallback : callable, optional
        ``fallback(raw_bytes) -> encoding | None``.
    """
    raw = Path(path).read_bytes()
    if not raw.strip():
        raise InputError("file is empty", file=path)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        enc = fallback(raw) if fallback is not None else None
        if enc:
            return raw.decode(enc, errors="replace")
        raise InputError(f"not UTF-8 text (byte {e.start})", file=path) from None


def read_rows(path: Path):
    """(headers, rows, delimiter): rows are (line number, cells) for non-blank lines.

    Parameters
    ----------
    path : Path
        The CSV file.
    """
    text = read_text(path)
    lines = text.splitlines()
    delim = sniff_delimiter(lines[0])
    reader = csv.reader(io.StringIO(text), delimiter=delim)
    rows = []
    headers = None
    while True:
        try:
            cells = next(reader)
        except StopIteration:
            break
        except csv.Error as e:
            msg = str(e)
            if "field larger than field limit" in msg:
                msg = f"a cell longer than {csv.field_size_limit()} characters (an unclosed quote?)"
            raise InputError(f"malformed CSV: {msg}", file=path, row=max(reader.line_num, 1)) from None
        lineno = reader.line_num
        if headers is None:
            headers = [c.strip() for c in cells]
            continue
        if not any(c.strip() for c in cells):
            continue
        rows.append((lineno, cells))
    return headers, rows, delim


#: Files at least this large [bytes] go through :func:`fast_frame` first (smaller ones: the row parser).
FAST_MIN_BYTES = 4_000_000


def header_row(path: Path):
    """(headers, delimiter) from the first line alone (the file is not read further).

    Parameters
    ----------
    path : Path
        The CSV file.
    """
    with open(path, "rb") as fh:
        first = fh.readline(1 << 20)
    try:
        line = first.decode("utf-8-sig").rstrip("\r\n")
    except UnicodeDecodeError:
        return None, None
    delim = sniff_delimiter(line)
    cells = next(csv.reader([line], delimiter=delim), [])
    return [c.strip() for c in cells], delim


def _plain_file(path: Path) -> bool:
    """True when the file is ASCII without quotes, blank lines or lone carriage returns (the layout
    :func:`fast_frame` can number without the row parser), scanned in 16 MB blocks."""
    tail = b""
    with open(path, "rb") as fh:
        while True:
            block = fh.read(1 << 24)
            if not block:
                return True
            b = tail + block
            if not b.isascii() or b'"' in b or b"\n\n" in b or b"\n\r\n" in b or b"\r" in b.replace(b"\r\n", b""):
                return False
            tail = block[-2:]


def fast_frame(path: Path, headers: list, cols: list, conv: list, delim: str, *, first: str | None = None):
    """The table of :func:`frame_from_rows` read in blocks by pyarrow's CSV reader and checked column by
    column with vectorised string tests, for large plain files; None when the file is not plain or any
    block holds something the row parser would refuse or treat apart (then it runs and names the file,
    row and column). Rows are numbered by their line (no blank lines: line = row + 2).

    Parameters
    ----------
    path : Path
        The CSV file (at least :data:`FAST_MIN_BYTES`; ASCII, no quotes, no blank lines).
    headers, cols, conv, delim, first
        As :func:`frame_from_rows`.
    """
    import numpy as np
    import pandas as pd
    import pyarrow as pa
    from pyarrow import csv as pacsv

    if len(set(cols)) != len(cols) or not _plain_file(path):
        return None
    names = [f"c{k}" for k in range(len(headers))]
    parts: dict = {c: [] for c in cols}
    n = 0
    try:
        reader = pacsv.open_csv(
            path, read_options=pacsv.ReadOptions(skip_rows=1, column_names=names, block_size=1 << 24),
            parse_options=pacsv.ParseOptions(delimiter=delim, quote_char=False),
            convert_options=pacsv.ConvertOptions(column_types={c: pa.string() for c in names},
                                                 strings_can_be_null=False, quoted_strings_can_be_null=False))
        for batch in reader:
            for k, (c, cv) in enumerate(zip(cols, conv)):
                col = _fast_column(batch.column(k), cv, delim != ",")
                if col is None:
                    return None
                parts[c].append(col)
            n += batch.num_rows
    except (pa.ArrowInvalid, pa.ArrowTypeError, ValueError, OSError):
        return None          # a row of another length, an unexpected byte: the row parser says where
    if n == 0:
        return None
    order = ([first] if first in parts else []) + [c for c in cols if c != first]
    data = {c: (np.concatenate(parts[c]) if conv[cols.index(c)] is not None
                else [v for p in parts[c] for v in p]) for c in order}
    df = pd.DataFrame(data, index=pd.Index(np.arange(2, n + 2), name="line"))
    df.attrs["headers"] = {c: headers[cols.index(c)] for c in order}
    df.attrs["source"] = str(path)
    return df


def _fast_column(arr, cv, decimal_comma: bool):
    """One block's column (a pyarrow string array): floats in SI, or text with None for missing; None
    when a cell needs the row parser (the checks of :func:`parse_number`, vectorised)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.compute as pc

    s = pc.utf8_trim_whitespace(arr)
    miss = pc.is_in(s, value_set=pa.array(sorted(MISSING))).to_numpy(zero_copy_only=False)
    if cv is None:
        return [None if m else v for v, m in zip(s.to_pylist(), miss)]
    vals = pc.filter(s, pa.array(~miss))
    if decimal_comma:
        if pc.any(pc.match_substring(vals, ".")).as_py() or pc.any(pc.greater(pc.count_substring(vals, ","), 1)).as_py():
            return None
        vals = pc.replace_substring(vals, ",", ".")
    elif pc.any(pc.match_substring(vals, ",")).as_py():
        return None
    if len(vals) and not pc.all(pc.match_substring_regex(vals, _PLAIN.pattern)).as_py():
        return None
    f = pc.cast(vals, pa.float64()).to_numpy(zero_copy_only=False)
    if np.isinf(f).any():
        return None
    out = np.full(len(s), np.nan)
    out[~miss] = f * cv[0] + cv[1]
    return out


def si_column(path: Path, header: str, name: str, unit: str | None):
    """(SI column name, (factor, offset) or None for a text column) of one header; InputError
    naming the header for an unknown unit.

    Parameters
    ----------
    path : Path
        The file, for the error.
    header : str
        The header as written.
    name : str
        Its name part (:func:`split_header`).
    unit : str or None
        Its unit part (None: a text column).
    """
    if unit is None:
        return column_name(name, None), None
    try:
        tok, fac, off = to_si(unit, name)
    except KeyError:
        raise InputError(f"unknown unit '{unit}'", file=path, row=1, column=header) from None
    return column_name(name, tok), (fac, off)


def read(path: Path, spec=None):
    """Read a tidy CSV log into a DataFrame with SI column names (index ``line``).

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
    if not headers or not any(headers):
        raise InputError("no header row", file=path, row=1)
    while headers and headers[-1] == "":
        headers.pop()  # trailing separator
    if any(h == "" for h in headers):
        raise InputError("empty column header", file=path, row=1, column=f"#{headers.index('') + 1}")
    cols, conv = [], []
    for h in headers:
        col, cv = si_column(path, h, *split_header(h))
        cols.append(col)
        conv.append(cv)
    if rows is None:
        df = fast_frame(path, headers, cols, conv, delim)
        if df is not None:
            return df
        _, rows, delim = read_rows(path)      # the row parser names what the fast path refused
    return frame_from_rows(path, headers, cols, conv, rows, delim)


def frame_from_rows(path: Path, headers: list, cols: list, conv: list, rows: list, delim: str, *,
                    pad_short_rows: bool = False, first: str | None = None):
    """DataFrame from parsed rows: ``cols[i]`` is the SI name of ``headers[i]``, ``conv[i]`` its
    ``(factor, offset)`` or ``None`` for a text column.  Checks duplicate columns, missing data rows,
    row lengths and numbers (InputError naming file, row, column).  ``first`` puts that column first.

    Parameters
    ----------
    path : Path
        The file, for errors.
    headers : list of str
        Headers as written.
    cols : list of str
        SI column names, one per header.
    conv : list
        ``(factor, offset)`` per column, or None for a text column.
    rows : list
        ``(line number, cells)`` data rows.
    delim : str
        The delimiter (any but ``,`` means decimal commas).
    pad_short_rows : bool
        Pad rows with fewer cells than headers with empty cells instead of refusing them.
    first : str, optional
        Column to put first.
    """
    import pandas as pd

    seen = {}
    for h, c in zip(headers, cols):
        if c in seen:
            raise InputError(f"duplicate column '{c}' (same as '{seen[c]}')", file=path, row=1, column=h)
        seen[c] = h
    if not rows:
        raise InputError("no data rows after the header", file=path, row=2)
    decimal_comma = delim != ","
    data = {c: [] for c in cols}
    index = []
    for lineno, cells in rows:
        while len(cells) > len(headers) and cells[-1].strip() == "":
            cells = cells[:-1]
        if len(cells) > len(headers) or (not pad_short_rows and len(cells) < len(headers)):
            hint = ""
            other = "," if delim != "," else ";"
            if any(other in c for c in cells):
                hint = f" (is the row separated by '{other}' instead of '{delim}'?)"
            col = headers[len(cells)] if len(cells) < len(headers) else f"#{len(headers) + 1}"
            raise InputError(f"{len(cells)} cells but the header has {len(headers)} columns{hint}", file=path,
                             row=lineno, column=col)
        cells = list(cells) + [""] * (len(headers) - len(cells))
        for h, c, cv, cell in zip(headers, cols, conv, cells):
            cell = cell.strip()
            if cv is None:
                data[c].append(None if cell in MISSING else cell)
                continue
            if cell in MISSING:
                data[c].append(float("nan"))
                continue
            try:
                v = parse_number(cell, decimal_comma=decimal_comma)
            except ValueError as e:
                why = f" ({e})" if str(e) else ""
                raise InputError(f"'{cell}' is not a number{why}", file=path, row=lineno, column=h) from None
            data[c].append(v * cv[0] + cv[1])
        index.append(lineno)
    order = ([first] if first in data else []) + [c for c in cols if c != first]
    df = pd.DataFrame({c: data[c] for c in order}, index=pd.Index(index, name="line"))
    df.attrs["headers"] = {c: seen[c] for c in order}
    df.attrs["source"] = str(path)
    return df
