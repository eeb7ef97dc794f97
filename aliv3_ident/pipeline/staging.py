"""The output folder as a transaction: atomic file writes, the run lock and the staging area.

A run writes every output into ``<out>/.staging/`` (the same tree as the output folder); only when
the run succeeded are the staged files renamed into place (:meth:`Staging.commit`), so a stage
that raises, a refused input or a full disk leaves the previous outputs byte-identical.  While the
renames run the folder holds the ``RUNNING`` marker (the runner writes it).  The run lock is an
``flock`` on ``<out>/.lock`` held by one file descriptor of the main process only: every forked
child closes it (:func:`os.register_at_fork`), so the kernel releases the lock when the main
process dies, whatever became of its workers.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from pathlib import Path

from aliv3_ident.core.errors import InputError

STAGING = ".staging"
LOCK = ".lock"

_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and an atomic rename.

    Parameters
    ----------
    path : Path
        Destination (parent folders are created).
    data : bytes
        The content.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError) and e.filename is None and e.errno is not None:   # name the file
            raise OSError(e.errno, e.strerror, str(path)) from e
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`).

    Parameters
    ----------
    path : Path
        Destination.
    text : str
        The content.
    """
    atomic_write_bytes(path, text.encode("utf-8"))


# ------------------------------------------------------------------------------------- the lock
_LOCK_FDS: set = set()


def _close_lock_fds_in_child() -> None:
    """In a forked child: close the run lock's descriptors (never unlock: the parent holds it)."""
    for fd in list(_LOCK_FDS):
        try:
            os.close(fd)
        except OSError:
            pass
    _LOCK_FDS.clear()


os.register_at_fork(after_in_child=_close_lock_fds_in_child)


@contextlib.contextmanager
def folder_lock(out: Path, echo=print):
    """Hold the exclusive run lock of the output folder ``out``; a second run waits for the first.

    The lock is released by the kernel when this process ends, however it ends (SIGKILL included):
    the descriptor is close-on-exec and closed in every forked child.

    Parameters
    ----------
    out : Path
        The output folder (created).
    echo : callable
        Where the "waiting for another run" line goes.

    Raises
    ------
    InputError
        ``<out>/.lock`` exists and is not a regular file (a folder, a link, a FIFO, ...).
    """
    import fcntl

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise InputError(f"is {kind}, expected the run lock file of the output folder; remove it and run again",
                         file=path)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o666 & ~_UMASK)
    _LOCK_FDS.add(fd)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            echo(f"waiting for another run writing {out} ...")
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        _LOCK_FDS.discard(fd)
        os.close(fd)                # releases the lock


# ---------------------------------------------------------------------------------- staging
def _swap_dir(src: Path, final: Path) -> None:
    """Replace the folder ``final`` by ``src`` (two renames; the old one removed afterwards)."""
    old = final.parent / f".{final.name}.old"
    if old.exists():
        shutil.rmtree(old)
    final.parent.mkdir(parents=True, exist_ok=True)
    if final.exists():
        os.replace(final, old)
    os.replace(src, final)
    if old.exists():
        shutil.rmtree(old)


class Staging:
    """Where a run's outputs wait until the run succeeded (``<out>/.staging/``).

    Inactive (outside :meth:`begin` ... :meth:`commit` / :meth:`discard`) every destination is the
    output folder itself.

    Parameters
    ----------
    out : Path
        The output folder.
    """

    def __init__(self, out: Path):
        self.out = Path(out)
        self.root = self.out / STAGING
        self.active = False

    def begin(self) -> None:
        """Start staging (a leftover staging area of a killed run is removed first)."""
        shutil.rmtree(self.root, ignore_errors=True)
        self.active = True

    def dest(self, rel) -> Path:
        """Where the output ``rel`` (relative to the output folder) is written now.

        Parameters
        ----------
        rel : str or Path
            Output-relative path.
        """
        return (self.root if self.active else self.out) / rel

    def find(self, rel) -> Path:
        """Where the current version of output ``rel`` is: staged by this run, else the output folder's.

        Parameters
        ----------
        rel : str or Path
            Output-relative path.
        """
        if self.active:
            p = self.root / rel
            if p.exists():
                return p
        return self.out / rel

    def has_changes(self) -> bool:
        """True when this run staged anything."""
        return self.active and self.root.is_dir() and any(self.root.iterdir())

    def commit(self) -> None:
        """Rename every staged output into place: each stage folder swapped whole, other files one by
        one, ``manifest.json`` last; then remove the staging area."""
        if self.root.is_dir():
            manifest = None
            for dirpath, dirnames, filenames in os.walk(self.root):
                here = Path(dirpath)
                rel = here.relative_to(self.root)
                if rel == Path("stages"):
                    for d in sorted(dirnames):
                        _swap_dir(here / d, self.out / "stages" / d)
                    dirnames[:] = []
                for f in sorted(filenames):
                    if rel == Path(".") and f == "manifest.json":
                        manifest = here / f
                        continue
                    target = self.out / rel / f
                    target.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(here / f, target)
            if manifest is not None:
                os.replace(manifest, self.out / "manifest.json")
        self.discard()

    def discard(self) -> None:
        """Drop whatever was staged (the output folder is left as it was) and stop staging."""
        shutil.rmtree(self.root, ignore_errors=True)
        self.active = False
