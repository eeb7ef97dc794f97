"""One reader per log format: ``read(path, spec) -> DataFrame`` with SI column names.

Readers convert units (see :mod:`aliv3_ident.core.units`), index rows by their 1-based source line
(index name ``line``) and raise :class:`~aliv3_ident.core.errors.InputError` naming file, row, column.
A log larger than :data:`MAX_LOG_BYTES` is refused before it is read, a log shorter than its kind
needs (:func:`aliv3_ident.ingest.tables.check_length`) after.
"""

from __future__ import annotations

import importlib

#: Largest log file accepted by default (bytes): 200 MB, far above any bench or sensor log of this project;
#: a log entry's ``max_mb`` raises it for that log (:func:`max_log_bytes`).
MAX_LOG_BYTES = 200_000_000


def max_log_bytes(spec) -> int:
    """The size limit [bytes] of one log: its bench.yaml entry's ``max_mb`` [MB], else :data:`MAX_LOG_BYTES`.

    Parameters
    ----------
    spec : LogSpec
        The log.
    """
    mb = (getattr(spec, "meta", None) or {}).get("max_mb")
    return MAX_LOG_BYTES if mb is None else int(float(mb) * 1e6)

# format name -> "module:function"; modules are imported only when a log of that format is read.
FORMATS = {
    "csv": "aliv3_ident.ingest.readers.csv_tidy:read",
    "rcbenchmark": "aliv3_ident.ingest.readers.rcbenchmark:read",
    "uiuc": "aliv3_ident.ingest.readers.uiuc:read",
    "apm_imu": "aliv3_ident.ingest.readers.apm_logger:read_imu",
    "apm_compass": "aliv3_ident.ingest.readers.apm_logger:read_compass",
    "apm_baro": "aliv3_ident.ingest.readers.apm_logger:read_baro",
    "dataflash": "aliv3_ident.ingest.readers.flightlogs:read_dataflash",
    "ulog": "aliv3_ident.ingest.readers.flightlogs:read_ulog",
    "sensor_csv": "aliv3_ident.ingest.readers.sensor_csv:read",
}


def get_reader(fmt: str):
    """The reader function of format ``fmt``.

    Parameters
    ----------
    fmt : str
        A key of ``FORMATS`` (``csv``, ``rcbenchmark``, ``uiuc``, ...).
    """
    mod, func = FORMATS[fmt].split(":")
    return getattr(importlib.import_module(mod), func)


def read_log(spec):
    """Read one log (a :class:`~aliv3_ident.core.results.LogSpec`) with the reader of its format.

    The table carries the campaign's limits (``df.attrs["limits"]``: rotor ids, ESC PWM range) for
    :func:`aliv3_ident.ingest.tables.validate`.  A reader's unexpected exception on malformed
    content becomes an :class:`InputError` naming the file.

    Parameters
    ----------
    spec : LogSpec
        The log (path, format, kind, meta).
    """
    import csv

    from aliv3_ident.core.errors import InputError

    path = spec.path
    if not path.exists():
        raise InputError("file not found", file=path)
    if path.is_dir():
        raise InputError("is a folder, expected a file", file=path)
    if not path.is_file():
        raise InputError("is not a regular file", file=path)
    size = path.stat().st_size
    limit = max_log_bytes(spec)
    if size > limit:
        raise InputError(f"file is {size} bytes; a log may be at most {limit} bytes (its entry's max_mb raises "
                         "the limit)", file=path)
    try:
        df = get_reader(spec.format)(path, spec)
    except InputError:
        raise
    except (ValueError, TypeError, ArithmeticError, IndexError, KeyError, csv.Error, UnicodeError,
            RecursionError) as e:
        raise InputError(f"cannot be read as format '{spec.format}' ({type(e).__name__}: {e})", file=path) from None
    except OSError as e:
        raise InputError(f"cannot be read ({e.strerror or e})", file=path) from None
    limits = getattr(spec, "limits", None)
    if limits:
        df.attrs["limits"] = dict(limits)
    from aliv3_ident.ingest.tables import KINDS, check_length

    if spec.kind in KINDS:
        check_length(df, spec.kind)
    return df
