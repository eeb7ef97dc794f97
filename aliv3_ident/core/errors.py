"""Errors raised for bad input (each names the file, the row and the column), for outputs the system
refused to write, for bugs inside a stage, and for a run stopped by a signal."""

from __future__ import annotations

import errno as _errno
import signal as _signal


def printable(text) -> str:
    """``text`` with every non-printable character escaped as in ``repr`` (a newline becomes ``\\n``),
    so that a file name can never split an error line.

    Parameters
    ----------
    text : object
        Usually a path or a message (``str()`` of it is taken).

    Returns
    -------
    str
    """
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


class InputError(Exception):
    """Bad input data or configuration.

    Parameters
    ----------
    message : str
        What was wrong.
    file : str, optional
        The file concerned.
    row : int, optional
        1-based line number in that file (the header is line 1).
    column : str, optional
        The column (header as written in the file, or a bench.yaml key).
    """

    def __init__(self, message: str, file=None, row=None, column=None):
        self.message = message
        self.file = None if file is None else str(file)
        self.row = row
        self.column = column
        super().__init__(str(self))

    def __str__(self) -> str:
        where = []
        if self.file is not None:
            where.append(printable(self.file))
        if self.row is not None:
            where.append(f"row {self.row}")
        if self.column is not None:
            where.append(f"column '{printable(self.column)}'")
        return (": ".join([", ".join(where), self.message]) if where else self.message)


class StageError(Exception):
    """A stage could not compute its result from valid input."""


class StageBug(StageError):
    """An unexpected exception inside a stage: a bug of the program, not of the input."""


class OutputError(Exception):
    """The system refused to write the outputs (disk full, read-only, permission denied, ...).

    Parameters
    ----------
    message : str
        What happened and the fix.
    path : str, optional
        The path concerned.
    """

    def __init__(self, message: str, path=None):
        self.message = message
        self.path = None if path is None else str(path)
        super().__init__(str(self))

    def __str__(self) -> str:
        return f"{printable(self.path)}: {self.message}" if self.path else self.message


#: errno -> (what happened, the fix) for the errors of writing outputs
_OS_FIXES = {
    _errno.ENOSPC: ("no space left on the device", "free some space (or give another --out) and run again"),
    _errno.EDQUOT: ("disk quota exceeded", "free some space (or give another --out) and run again"),
    _errno.EFBIG: ("file too large for the file size limit", "raise the limit (ulimit -f) or give another --out"),
    _errno.EROFS: ("read-only file system", "remount it writable or give another --out on a writable file system"),
    _errno.EACCES: ("permission denied", "give this user access to it (or give another --out)"),
    _errno.EPERM: ("operation not permitted", "give this user access to it (or give another --out)"),
    _errno.ELOOP: ("too many levels of symbolic links", "fix the symbolic link or give another --out"),
    _errno.ENOENT: ("no such file or folder (a dangling symbolic link?)",
                    "create the folder the link points to or give another --out"),
}


def os_error_message(e: OSError) -> str:
    """One line for an ``OSError`` of the system: the path, what happened and the fix.

    Parameters
    ----------
    e : OSError
        The error (its ``filename`` names the path where known).

    Returns
    -------
    str
    """
    what, fix = _OS_FIXES.get(e.errno, (e.strerror or (e.args[0] if e.args else type(e).__name__),
                                        "check the path and run again"))
    name = _errno.errorcode.get(e.errno, "")
    path = e.filename if e.filename is not None else "(unknown path)"
    return f"{printable(path)}: {what}{f' ({name})' if name else ''}; {fix}"


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT, SIGTERM or SIGHUP).

    Parameters
    ----------
    signum : int
        The signal number.
    """

    def __init__(self, signum: int):
        self.signum = int(signum)
        try:
            self.signame = _signal.Signals(self.signum).name
        except ValueError:
            self.signame = f"signal {self.signum}"
        super().__init__(self.signame)
