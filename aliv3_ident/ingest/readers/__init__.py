"""One reader per log format: ``read(path, spec) -> DataFrame`` with SI column names.

Readers convert units (see :mod:`aliv3_ident.core.units`), index rows by their 1-based source line
(index name ``line``) and raise :class:`~aliv3_ident.core.errors.InputError` naming file, row, column.
"""

from __future__ import annotations

import importlib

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
    """The reader function of format ``fmt``."""
    mod, func = FORMATS[fmt].split(":")
    return getattr(importlib.import_module(mod), func)


def read_log(spec):
    """Read one log (a :class:`~aliv3_ident.core.results.LogSpec`) with the reader of its format."""
    from aliv3_ident.core.errors import InputError

    if not spec.path.exists():
        raise InputError("file not found", file=spec.path)
    if spec.path.is_dir():
        raise InputError("is a folder, expected a file", file=spec.path)
    return get_reader(spec.format)(spec.path, spec)
