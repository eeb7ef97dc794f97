"""Worker processes of a run, forked from one process that imported their libraries once.

``concurrent.futures.ProcessPoolExecutor`` forks its workers from the parent, so each worker
imports the stages' common libraries itself (matplotlib, PIL, scipy.linalg) while the parent reads
the logs.  Here the parent forks one *zygote*, which imports them
(:func:`aliv3_ident.pipeline.parallel.preload`) and then forks the ``jobs`` workers: the libraries
are imported once per run whatever the number of workers, and every worker is ready as soon as the
zygote is (measured on the 2-core reference machine, with the preload of that time: ~1.2 CPU-s
less per cold run).  When the run will simulate, the zygote forks the first worker and a *loader*
that loads the compiled plant and forks the others (:class:`Pool`).

Each worker talks to the parent over its own pipe: the parent sends ``(name, func, input, early)``,
the worker sends back ``("done", result)`` or ``("error", exception, traceback text)``; with
``early`` it first sends ``("result", result without figures)`` and then ``("done", figures)``
once it has rendered them, so that the stages that need the result start meanwhile.  A thread of
the parent reads the pipes and completes ``concurrent.futures.Future`` objects, so the scheduler
waits on futures exactly as with an executor.  Workers die with the process that forked them (the
zygote or the loader), the loader with the zygote and the zygote with the run
(``PR_SET_PDEATHSIG``): a killed run leaves no process behind.  Linux (fork) only, as before.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import deque
from concurrent.futures import Future

__all__ = ["start_pool", "Pool", "RemoteTraceback"]


class RemoteTraceback(Exception):
    """The traceback text of an exception raised in a worker (attached as its ``__cause__``)."""

    def __str__(self):
        return self.args[0] if self.args else ""


def _close_all(conns) -> None:
    for c in conns:
        try:
            c.close()
        except OSError:
            pass


def _serve(conn) -> None:
    """A worker's loop: run :func:`~aliv3_ident.pipeline.parallel.compute` on what arrives until
    ``None`` (or the pipe closes)."""
    import traceback

    from aliv3_ident.core.errors import StageBug
    from aliv3_ident.pipeline.parallel import compute

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError, KeyboardInterrupt):
            return
        if msg is None:
            return
        name, func, inp, early = msg
        try:
            res = compute(name, func, inp, on_result=(lambda r: conn.send(("result", r))) if early else None)
            reply = ("done", res.figures if early else res)
        except BaseException as e:  # noqa: BLE001 - every failure goes back to the parent
            reply = ("error", e, traceback.format_exc())
        try:
            conn.send(reply)
        except (OSError, KeyboardInterrupt):
            return
        except Exception as e:  # noqa: BLE001 - an unpicklable result or exception
            conn.send(("error", StageBug(f"stage '{name}': its result could not be sent back: "
                                         f"{type(e).__name__}: {e}"), ""))


def _fork_worker(i: int, ends: list, parent: int, warm: bool) -> int:
    """Fork the worker that serves pipe end ``i`` (it dies with ``parent``); its pid."""
    from aliv3_ident.pipeline.parallel import die_with_parent

    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            _close_all(e for j, e in enumerate(ends) if j != i)
            die_with_parent(parent)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            ends[i].send(("ready", os.getpid(), warm))
            _serve(ends[i])
            code = 0
        finally:
            os._exit(code)
    return pid


def _wait_all(pids) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the run and the workers handle Ctrl-C
    for pid in pids:
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass


def _zygote(run_pid: int, ends: list, warm_plant: bool) -> None:
    """The zygote: import the libraries once, fork one worker per pipe end, wait for them.

    With ``warm_plant`` the first worker is forked at once (it takes the first stage); a second
    process forked from the zygote then loads the compiled plant and forks the other workers, which
    inherit it, so no simulating stage pays numba's start-up (the pool sends those stages to them).
    Should loading the plant crash that process, only the workers it would have forked are missing:
    the first worker runs every stage, the simulating ones on the numpy reference or compiling."""
    import gc

    from aliv3_ident.pipeline.parallel import die_with_parent, preload

    preload(run_pid)                   # dies with the run; imports PRELOAD; gc.freeze
    zygote = os.getpid()
    pids = [_fork_worker(0, ends, zygote, False)]
    ends[0].close()
    rest = range(1, len(ends))
    if warm_plant and len(ends) > 1:
        pid = os.fork()
        if pid == 0:                                 # loads the plant, forks the warm workers
            code = 1
            try:
                die_with_parent(zygote)
                from aliv3_ident.pipeline.parallel import _warm_plant

                _warm_plant()
                gc.freeze()
                here = os.getpid()
                mine = []
                for i in rest:
                    mine.append(_fork_worker(i, ends, here, True))
                    ends[i].close()
                _wait_all(mine)
                code = 0
            finally:
                os._exit(code)
        pids.append(pid)
    else:
        for i in rest:
            pids.append(_fork_worker(i, ends, zygote, False))
    _close_all(ends)
    _wait_all(pids)


class Pool:
    """Worker processes forked from one zygote, at most ``jobs`` busy at a time (Linux; see the
    module docstring).

    With ``warm_plant`` (and ``jobs`` > 1) there are ``jobs + 1`` workers: one forked by the zygote
    at once, which starts the first stages ~0.4 s sooner, and ``jobs`` forked by a process that
    loaded the compiled plant first, which inherit it.  Work submitted with ``simulates`` goes to those
    (one is idle whenever fewer than ``jobs`` are busy), other work to the first one when it is
    idle: no simulating stage loads numba again (~0.6 CPU-s of a cold run on the worker that had
    not, measured), and the run never has more than ``jobs`` stages running.

    Parameters
    ----------
    jobs : int
        Stages running at a time.
    warm_plant : bool
        Fork workers that have the simulator's plant loaded (compiled on a first run) too.
    """

    def __init__(self, jobs: int, warm_plant: bool = False):
        import multiprocessing as mp

        self.jobs = int(jobs)
        warm_plant = bool(warm_plant) and self.jobs > 1
        n = self.jobs + 1 if warm_plant else self.jobs
        pipes = [mp.Pipe(duplex=True) for _ in range(n)]
        run_pid = os.getpid()
        pid = os.fork()
        if pid == 0:                                    # the zygote
            code = 1
            try:
                _close_all(a for a, _ in pipes)
                _zygote(run_pid, [b for _, b in pipes], warm_plant)
                code = 0
            finally:
                os._exit(code)
        self._zygote = pid
        _close_all(b for _, b in pipes)
        self._conns = [a for a, _ in pipes]
        self._pids: list = [None] * n
        self._ready = [False] * n
        self._warm = [warm_plant and i > 0 for i in range(n)]    # what each worker will have loaded
        self._busy: dict = {}                          # worker index -> (future, early future, stage)
        self._queue: deque = deque()
        self._lock = threading.Lock()
        self._closing = False
        self._reader = threading.Thread(target=self._read, name="aliv3-workers", daemon=True)
        self._reader.start()

    # ------------------------------------------------------------------ parent side
    def submit(self, name: str, func, inp, simulates: bool = False) -> Future:
        """A future of :func:`~aliv3_ident.pipeline.parallel.compute` (``name``, ``func``, ``inp``) in a worker.

        Parameters
        ----------
        name : str
            The stage.
        func : callable
            Its function (module level: it is pickled).
        inp : StageInput
            Its input.
        simulates : bool
            It flies the compiled plant: a worker that has it loaded takes it, if the pool has such workers.
        """
        return self._submit((name, func, inp, False), None, simulates)

    def submit_early(self, name: str, func, inp, simulates: bool = False) -> tuple:
        """Like :meth:`submit`, with the result first: ``(result future, figures future)``.

        The first future's result is the :class:`~aliv3_ident.core.results.StageResult` without
        its figures, as soon as the stage function has returned; the second's is its figures
        (name -> PNG bytes) once rendered.  An error fails whichever is not done yet.
        """
        early: Future = Future()
        return early, self._submit((name, func, inp, True), early, simulates)

    def _submit(self, task: tuple, early, simulates: bool = False) -> Future:
        fut: Future = Future()
        with self._lock:
            if self._closing:
                raise RuntimeError("the worker pool is closed")
            self._queue.append((fut, early, task, bool(simulates)))
            self._dispatch()
        return fut

    def _pick(self, simulates: bool, idle: list):
        """The idle worker for a task, or None to keep it queued: simulating work waits for a warm
        worker while one is alive; other work prefers a worker that is not warm."""
        alive_warm = [i for i in range(len(self._conns)) if self._warm[i] and self._conns[i] is not None]
        if simulates and alive_warm:
            return next((i for i in idle if self._warm[i]), None)
        return next((i for i in idle if not self._warm[i]), idle[0] if idle else None)

    def _dispatch(self) -> None:
        """Send queued work, in order, to idle ready workers while fewer than ``jobs`` are busy (under the lock)."""
        idle = [i for i in range(len(self._conns))
                if self._ready[i] and i not in self._busy and self._conns[i] is not None]
        waiting: deque = deque()
        while idle and self._queue and len(self._busy) < self.jobs:
            fut, early, task, simulates = item = self._queue.popleft()
            if fut.cancelled():                                # cancelled while queued
                continue
            i = self._pick(simulates, idle)
            if i is None:                                      # its worker is not ready yet: later
                waiting.append(item)
                continue
            if not fut.set_running_or_notify_cancel():
                continue
            if early is not None:
                early.set_running_or_notify_cancel()
            idle.remove(i)
            try:
                self._conns[i].send(task)
            except Exception as e:  # noqa: BLE001 - unpicklable input, or the worker is gone
                self._fail(fut, early, e)
                continue
            self._busy[i] = (fut, early, task[0])
        self._queue.extendleft(reversed(waiting))

    def _read(self) -> None:
        """The reader thread: complete futures from the workers' replies; a worker that dies fails its
        stage; anything unexpected here fails every pending stage (a run never waits for ever)."""
        from multiprocessing.connection import wait

        from aliv3_ident.core.errors import StageBug

        try:
            while any(c is not None for c in self._conns):
                for c in wait([c for c in self._conns if c is not None]):
                    i = self._conns.index(c)
                    try:
                        msg = c.recv()
                    except (EOFError, OSError):
                        msg = None
                    except Exception as e:  # noqa: BLE001 - a reply that does not unpickle in this process
                        msg = ("error", StageBug(f"a worker's reply could not be read: {type(e).__name__}: {e}"), "")
                    with self._lock:
                        self._handle(i, c, msg)
        except BaseException as e:  # noqa: BLE001 - fail what waits rather than leave it waiting
            with self._lock:
                bug = StageBug(f"the worker pool failed: {type(e).__name__}: {e}")
                for fut, early, _ in list(self._busy.values()):
                    self._fail(fut, early, bug)
                self._busy.clear()
                while self._queue:
                    f, early = self._queue.popleft()[:2]
                    if f.set_running_or_notify_cancel():
                        self._fail(f, early, bug)

    def _handle(self, i: int, c, msg) -> None:
        """One reply ``msg`` of worker ``i`` (None: its pipe closed), under the lock."""
        from aliv3_ident.core.errors import StageBug

        if msg is None:                      # the worker (or the zygote before it) died
            self._conns[i] = None
            _close_all([c])
            fut, early, name = self._busy.pop(i, (None, None, None))
            if fut is not None:
                why = "its worker process died (killed, or out of memory)" if not self._closing else "stopped"
                self._fail(fut, early, StageBug(f"stage '{name}': {why}"))
            if not any(x is not None for x in self._conns):
                while self._queue:
                    f, e, task = self._queue.popleft()[:3]
                    if f.set_running_or_notify_cancel():
                        self._fail(f, e, StageBug(f"stage '{task[0]}': no worker process left"))
            elif not self._closing:
                self._dispatch()          # queued simulating work may now go to a worker that is not warm
            return
        if msg[0] == "ready":
            self._pids[i], self._ready[i] = msg[1], True
        elif msg[0] == "result" and i in self._busy:
            self._busy[i][1].set_result(msg[1])
            return                                 # the worker is still rendering
        elif i in self._busy:
            fut, early, _ = self._busy.pop(i)
            if msg[0] == "done":
                fut.set_result(msg[1])
            else:
                exc = msg[1]
                if msg[2]:
                    exc.__cause__ = RemoteTraceback(msg[2])
                self._fail(fut, early, exc)
        if not self._closing:
            self._dispatch()

    @staticmethod
    def _fail(fut: Future, early, exc: BaseException) -> None:
        """Fail ``fut`` and ``early`` (when not done yet) with ``exc``."""
        for f in (early, fut):
            if f is not None and not f.done():
                f.set_exception(exc)

    def close(self, cancel: bool = False, terminate: bool = False, wait: bool = True) -> None:
        """Stop the workers (``cancel``: drop what has not started; ``terminate``: kill the running
        ones too, after an error or a signal, whose results would be discarded).

        Parameters
        ----------
        cancel : bool
            Cancel queued work instead of running it.
        terminate : bool
            Kill the workers (SIGTERM) instead of waiting for their running stages.
        wait : bool
            Wait for the processes to end (else :meth:`join` does: a run commits its outputs
            while the workers exit, ~60 ms of a cold run).
        """
        with self._lock:
            self._closing = True
            self._terminating = terminate
            while self._queue and (cancel or terminate):
                for f in self._queue.popleft()[:2]:
                    if f is not None:
                        f.cancel()
            for c in self._conns:
                if c is not None:
                    try:
                        c.send(None)        # after its running stage, if any
                    except OSError:
                        pass
        if terminate:
            self._signal(signal.SIGTERM)
        if wait:
            self.join()

    def join(self) -> None:
        """Wait for the processes of a closed pool to end; a worker stuck for ever is killed after a
        grace period (5 s after ``terminate``, else 60 s): never a wait without a bound."""
        deadline = time.monotonic() + (5.0 if getattr(self, "_terminating", False) else 60.0)
        if not self._reap(deadline):
            self._signal(signal.SIGKILL)
            self._reap(time.monotonic() + 5.0)
        self._reader.join(5.0)
        _close_all(c for c in self._conns if c is not None)

    def _signal(self, sig) -> None:
        for pid in [p for p in self._pids if p] + [self._zygote]:
            try:
                os.kill(pid, sig)
            except OSError:
                pass

    def _reap(self, deadline: float) -> bool:
        """Wait (until ``deadline``) for the zygote, which ends when its workers have; True if it did."""
        while True:
            try:
                done, _ = os.waitpid(self._zygote, os.WNOHANG)
            except ChildProcessError:
                return True
            if done:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)


def start_pool(jobs: int, warm_plant: bool = False):
    """Start ``jobs`` workers now, before the logs are read: one zygote process imports
    :data:`~aliv3_ident.pipeline.parallel.PRELOAD` (~0.6 s) while the parent ingests, then forks the
    workers, which share what it imported (:class:`Pool`).  numpy and pandas, which the parent needs
    anyway, are imported first and inherited, frozen out of the children's garbage collector
    (``gc.freeze`` while they are forked; the zygote freezes what it preloads too).

    Parameters
    ----------
    jobs : int
        Worker processes.
    warm_plant : bool
        One worker compiles or loads the simulator's plant meanwhile (a simulating stage will run).

    Returns
    -------
    Pool
    """
    import gc

    import numpy  # noqa: F401 - inherited by the zygote and the workers
    import pandas  # noqa: F401

    # what the children inherit is never collected in them (nor touched: no copy-on-write of it);
    # this process collects as before once the zygote is forked
    gc.freeze()
    try:
        return Pool(jobs, warm_plant)
    finally:
        gc.unfreeze()
