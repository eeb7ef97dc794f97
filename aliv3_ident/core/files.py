"""Checks on input files before they are opened: regular files only, of a bounded size."""

from __future__ import annotations

import os
import stat

from aliv3_ident.core.errors import InputError

_KINDS = ((stat.S_ISDIR, "is a folder"), (stat.S_ISFIFO, "is a named pipe (FIFO)"),
          (stat.S_ISCHR, "is a character device"), (stat.S_ISBLK, "is a block device"),
          (stat.S_ISSOCK, "is a socket"))


def require_regular_file(path, max_bytes: int | None = None, what: str = "a file") -> os.stat_result:
    """``os.stat`` of ``path`` (never opened, so a FIFO cannot block and ``/dev/zero`` is never read),
    refusing anything but a regular file of at most ``max_bytes`` bytes.

    Parameters
    ----------
    path : str or Path
        The file.
    max_bytes : int, optional
        Size limit [bytes] (None: no limit).
    what : str
        What the file should be, for the message (e.g. "the file bench.yaml").

    Returns
    -------
    os.stat_result

    Raises
    ------
    InputError
        Naming ``path``: missing, unreadable, not a regular file, or too large.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except OSError as e:
        raise InputError(f"cannot be read ({e.strerror or e})", file=path) from None
    for test, kind in _KINDS:
        if test(st.st_mode):
            raise InputError(f"{kind}, expected {what}", file=path)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"is not a regular file, expected {what}", file=path)
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(f"file is {st.st_size} bytes; at most {max_bytes} bytes are accepted", file=path)
    return st
