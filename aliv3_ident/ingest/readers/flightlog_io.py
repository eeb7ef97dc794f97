"""What the autopilot-log readers share: the optional libraries, pymavlink's chatter, ULog topics."""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile

from aliv3_ident.core.errors import InputError

__all__ = ["EXTRA_HINT", "need", "said", "ulog_topic", "captured"]

EXTRA_HINT = "pip install 'aliv3-ident[logs]'"


def need(module: str, path, what: str):
    """Import an optional dependency or raise an InputError naming the extra to install.

    Parameters
    ----------
    module : str
        Module to import (e.g. ``pyulog``).
    path : Path
        The log being read (named in the error).
    what : str
        What needs it, for the message.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"reading {what} needs the optional package '{module.split('.')[0]}': {EXTRA_HINT}",
                         file=path) from None


def said(buf) -> str:
    """One line summarising what pymavlink printed ('' when it printed nothing).

    Parameters
    ----------
    buf : io.StringIO
        What pymavlink wrote to stdout and stderr.
    """
    lines = [ln.strip() for ln in buf.getvalue().splitlines() if ln.strip()]
    if not lines:
        return ""
    first = lines[0] if len(lines[0]) <= 80 else lines[0][:77] + "..."
    return f"; pymavlink printed {len(lines)} line(s), first: {first!r}"


def ulog_topic(ulog, name, inst):
    """The data of topic ``name``, instance ``inst``, of a parsed ULog (None when absent).

    Parameters
    ----------
    ulog : pyulog.ULog
        The parsed log.
    name : str
        Topic name (e.g. ``sensor_combined``).
    inst : int
        Topic instance (multi id).
    """
    for d in ulog.data_list:
        if d.name == name and d.multi_id == inst:
            return d.data
    return None


@contextlib.contextmanager
def captured(buf: io.StringIO):
    """Collect into ``buf`` everything written meanwhile to standard output and error, by Python code
    and by compiled code writing to file descriptors 1 and 2 (pymavlink prints a line per bad byte).

    Parameters
    ----------
    buf : io.StringIO
        Receives the text when the block ends (also when it raises).
    """
    import ctypes

    def flush_c():
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):      # pragma: no cover - no C library to flush
            pass

    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.TemporaryFile() as tmp:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
                yield buf
        finally:
            flush_c()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            buf.write(tmp.read().decode("utf-8", errors="replace"))

