"""Exit codes of the command line, and SIGTERM / SIGHUP handled like SIGINT.

0 ok; 1 a bug (with the advice to report it) or an unknown ``show`` key; 2 bad input (the file,
row and column, or the bench.yaml key); 3 ``--strict`` and the verdict is FAIL; 4 the system
refused to write the outputs (disk full, file size limit, read-only file system, permission
denied: the line names the path and the fix); 128 + the signal number when a signal stopped the
run (130 for SIGINT).  Whatever the code, the previous complete outputs are kept.
"""

from __future__ import annotations

import contextlib
import signal
import threading

from aliv3_ident.core.errors import (InputError, Interrupted, OutputError, StageBug, StageError, os_error_message,
                                     printable)

SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)

REPORT = ("this is a bug of aliv3-ident, not of your data: please report it with the command line and the "
          "traceback that ALIV3_DEBUG=1 prints")


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


@contextlib.contextmanager
def interrupt_on_signals():
    """Within the block SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (a ``KeyboardInterrupt``
    naming the signal); the previous handlers are restored afterwards.  Only in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _raise_interrupted) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


@contextlib.contextmanager
def signals_deferred():
    """Within the block SIGINT, SIGTERM and SIGHUP wait (blocked) and are delivered at its end: the
    renames that replace the outputs are not cut in the middle by a signal."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def interrupted_line(e: BaseException) -> tuple[int, str]:
    """Exit code (128 + signal number) and the line for a run stopped by a signal.

    Parameters
    ----------
    e : KeyboardInterrupt
        The interruption (an :class:`Interrupted` names its signal; a bare one is SIGINT).
    """
    signum = getattr(e, "signum", int(signal.SIGINT))
    name = getattr(e, "signame", "SIGINT")
    return 128 + signum, f"interrupted by {name}; previous complete outputs are kept"


def _is_params_error(e: BaseException) -> bool:
    try:
        from sim.plant.params import ParamsError
    except ImportError:                                   # pragma: no cover - sim is part of the checkout
        return False
    return isinstance(e, ParamsError)


def exit_line(e: Exception) -> tuple[int, str]:
    """Exit code and the one line printed on stderr for an exception that ended a command.

    Parameters
    ----------
    e : Exception
        The exception.

    Returns
    -------
    (int, str)
        2 for bad input (``InputError``, the simulator's ``ParamsError``, a stage's own
        ``StageError``), 4 for the system refusing a write (``OutputError``, ``OSError``), 1 for a
        bug (anything else, ``StageBug`` included), with the advice to report it.
    """
    if isinstance(e, StageBug):
        return 1, printable(f"error: {e} ({REPORT})")
    if isinstance(e, (InputError, StageError)) or _is_params_error(e):
        return 2, printable(f"error: {e}")
    if isinstance(e, OutputError):
        return 4, printable(f"error: {e}")
    if isinstance(e, OSError):
        return 4, "error: " + os_error_message(e)
    return 1, printable(f"error: {type(e).__name__}: {e} ({REPORT})")
