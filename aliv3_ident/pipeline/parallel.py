"""Stages side by side: independent stages of the graph run at the same time in worker processes.

A stage is a pure function of its :class:`~aliv3_ident.core.results.StageInput`, so every stage
whose upstream stages have finished may run while others run.  Only the parent process (the
runner) reads and writes the output folder: it builds each input, a worker computes the result
and renders its figures to PNG bytes, and the parent writes the outputs atomically and updates
the manifest, one stage at a time.  Workers are forked once per run, before the logs are read
(:func:`start_pool`): they inherit numpy and pandas and import the rest of :data:`PRELOAD` while the
parent ingests (a fork is copy-on-write; Linux).  ``--jobs 1`` runs every stage in the parent.
"""

from __future__ import annotations

import os
import time

from aliv3_ident.core.errors import InputError, StageBug, StageError
from aliv3_ident.core.results import StageResult

__all__ = ["fork_available", "default_jobs", "compute", "preload", "Pool", "start_pool", "run_parallel"]

#: libraries every worker imports when it starts, because nearly every stage needs them; the ones
#: only some stages need (statsmodels for the fits, python-control for the linear analyses, ~1 s
#: each) are imported by the worker that first runs such a stage
PRELOAD = ("numpy", "pandas", "scipy.linalg", "matplotlib.figure", "matplotlib.backends.backend_agg",
           "PIL.PngImagePlugin", "yaml", "control", "statsmodels.regression.linear_model")


def fork_available() -> bool:
    """True where worker processes can be forked (Linux; not Windows, and not macOS, where forking
    a process that has loaded system frameworks is unsafe): elsewhere a run uses one process.

    Returns
    -------
    bool
    """
    import multiprocessing as mp
    import sys

    return "fork" in mp.get_all_start_methods() and sys.platform != "darwin"


def default_jobs() -> int:
    """Worker processes of a run: the CPUs this process may use, at most 4 (1 without fork).

    Returns
    -------
    int
    """
    if not fork_available():
        return 1
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(4, n))


def compute(name: str, func, inp) -> StageResult:
    """Run stage ``name``'s ``func`` on ``inp``; its figures rendered to PNG bytes.

    Top-level, so that a worker process can run it.  Bad input (:class:`InputError`, and the
    simulator's ``ParamsError`` on an inconsistent params.yaml, which becomes an ``InputError``)
    and a stage's own :class:`StageError` pass through; any other exception is a bug and becomes a
    :class:`StageBug` naming the stage.

    Parameters
    ----------
    name : str
        The stage.
    func : callable
        ``func(StageInput) -> StageResult`` (or a dict).
    inp : StageInput
        Its input.

    Returns
    -------
    StageResult
        The result, its ``figures`` as name -> PNG bytes.
    """
    import matplotlib

    matplotlib.use("Agg")
    try:
        res = StageResult.coerce(func(inp))
        if any(not isinstance(f, bytes) for f in res.figures.values()):
            from sim.util import png_bytes

            res.figures = {k: (f if isinstance(f, bytes) else png_bytes(f)) for k, f in res.figures.items()}
    except (InputError, StageError, KeyboardInterrupt):
        raise
    except Exception as e:   # an error inside a stage is never a skip
        from sim.plant.params import ParamsError

        if isinstance(e, ParamsError):
            raise InputError(f"stage '{name}': {e}", file="params.yaml") from None
        raise StageBug(f"stage '{name}' failed: {type(e).__name__}: {e}") from e
    return res


def die_with_parent(parent: int) -> None:
    """Ask the kernel to kill this (worker) process when its parent dies (Linux ``PR_SET_PDEATHSIG``);
    exit at once when the parent ``parent`` is already gone.

    Parameters
    ----------
    parent : int
        The pid of the process that forked this one.
    """
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)       # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):                      # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:                                 # the parent died before prctl
        os._exit(1)


def preload(parent: int | None = None, warm_plant=None) -> None:
    """A worker's initialiser: die with the run (:func:`die_with_parent`), then import
    :data:`PRELOAD` (the stage modules come with the fork) and freeze it out of the garbage
    collector (``gc.freeze``: collections during the stages skip the libraries).

    Parameters
    ----------
    parent : int, optional
        The pid of the run's main process.
    warm_plant : multiprocessing.Value, optional
        Shared flag: the first worker to find it set clears it and compiles (or loads from the disk
        cache) the simulator's plant (:func:`sim.plant.kernel.warm_up`) while the parent reads the
        logs, so that no simulator stage waits for numba.
    """
    import gc
    import importlib
    import signal

    if parent is not None:
        die_with_parent(parent)
    for sig in (signal.SIGTERM, signal.SIGHUP):     # the run's own handlers are the parent's business
        signal.signal(sig, signal.SIG_DFL)

    import matplotlib

    matplotlib.use("Agg")
    for m in PRELOAD:
        try:
            importlib.import_module(m)
        except ImportError:     # an optional library: the stage that needs it says so
            pass
    if warm_plant is not None:
        with warm_plant.get_lock():
            mine, warm_plant.value = bool(warm_plant.value), 0
        if mine:
            _warm_plant()
    # the libraries (and the plant) live as long as the worker: out of every later collection
    # (each full collection would walk them again)
    gc.freeze()


def _warm_plant() -> None:
    """Compile or load the plant and the closed loop now; any failure is left to the stage that
    simulates (it warns)."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from sim.analysis import fastloop
            from sim.plant.kernel import warm_up

            warm_up()
            fastloop.warm_up()
    except Exception:  # noqa: BLE001 - the simulating stage reports what is wrong
        pass


def _noop() -> int:
    return os.getpid()


def start_pool(jobs: int, warm_plant: bool = False) -> "Pool":
    """Fork ``jobs`` workers now, before the logs are read: each imports :data:`PRELOAD` (~1 s)
    while the parent ingests, instead of the parent importing it between ingest and the first
    stage.  numpy and pandas, which the parent needs anyway, are imported first and inherited,
    frozen out of the workers' garbage collector (``gc.freeze`` while they are forked; the workers
    freeze what they preload too).

    Parameters
    ----------
    jobs : int
        Worker processes.
    warm_plant : bool
        One worker compiles or loads the simulator's plant meanwhile (a simulating stage will run).
    """
    import gc

    import numpy  # noqa: F401
    import pandas  # noqa: F401

    # what the workers inherit is never collected in them (nor touched: no copy-on-write of it);
    # this process collects as before once they are forked
    gc.freeze()
    try:
        return Pool(jobs, warm_plant)
    finally:
        gc.unfreeze()


class Pool:
    """``jobs`` forked worker processes (a ``concurrent.futures.ProcessPoolExecutor``; only where
    :func:`fork_available`).

    Parameters
    ----------
    jobs : int
        Worker processes; each runs :func:`preload` when it starts.
    warm_plant : bool
        The first worker also warms the simulator's plant (:func:`preload`).
    """

    def __init__(self, jobs: int, warm_plant: bool = False):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.jobs = int(jobs)
        self.ex = ProcessPoolExecutor(max_workers=self.jobs, mp_context=mp.get_context("fork"),
                                      initializer=preload,
                                      initargs=(os.getpid(), mp.get_context("fork").Value("b", int(warm_plant))))
        # with fork, the executor forks all its workers at the first submit (before it starts its
        # own thread): do it now, before the parent starts any thread of its own (no need to wait
        # for the workers' imports)
        self.ex.submit(_noop)

    def submit(self, name: str, func, inp):
        """A future of :func:`compute` (``name``, ``func``, ``inp``) in a worker.

        Parameters
        ----------
        name : str
            The stage.
        func : callable
            Its function.
        inp : StageInput
            Its input.
        """
        return self.ex.submit(compute, name, func, inp)

    def close(self, cancel: bool = False, terminate: bool = False) -> None:
        """Stop the workers (``cancel``: drop what has not started; ``terminate``: kill the running
        ones too, after an error or a signal, whose results would be discarded).

        Parameters
        ----------
        cancel : bool
            Cancel queued work instead of waiting for it.
        terminate : bool
            Kill the workers (SIGTERM) instead of waiting for their running stages.
        """
        procs = list((getattr(self.ex, "_processes", None) or {}).values())
        if terminate:
            for p in procs:
                try:
                    p.terminate()
                except (OSError, AttributeError):
                    pass
        # never wait without a bound: a worker forked while another thread of this process held a
        # lock can hang for ever in its initialiser; it is killed after the grace period
        self.ex.shutdown(wait=False, cancel_futures=cancel or terminate)
        deadline = time.monotonic() + (5.0 if terminate else 60.0)
        for p in procs:
            try:
                p.join(max(0.1, deadline - time.monotonic()))
                if p.is_alive():
                    p.kill()
                    p.join(5.0)
            except (OSError, AttributeError, AssertionError, ValueError):
                pass


def _rank(runner, names) -> dict:
    """Per stage of ``names``: the expected seconds of it and of its longest chain of dependants
    (the last run's seconds from the manifest, else the graph's estimate), to start long chains first."""
    own = {n: runner.expected_seconds(n) for n in names}
    rank: dict = {}
    for n in reversed(names):
        after = [m for m in names if n in runner.stages[m].after]
        rank[n] = own[n] + max((rank[m] for m in after), default=0.0)
    return rank


def run_parallel(runner, names: list, pool: "Pool | None" = None) -> list:
    """Run the stages ``names`` (in dependency order) of ``runner`` with up to ``runner.jobs`` at a time.

    A stage starts when every stage it needs has finished, the one heading the longest expected
    chain first; up-to-date stages are taken from the cache as in a serial run.  The parent builds
    each input and writes each result (:meth:`Runner._finish`), so the output folder, the manifest
    and the printed lines are the serial run's (only the order of independent stages may differ).
    On an error nothing new starts and the first error is raised once the stages already running
    have finished (their results stay in the staging area, which the failed run discards).

    Parameters
    ----------
    runner : aliv3_ident.pipeline.runner.Runner
        The runner (holds the folder lock).
    names : list of str
        Stages in dependency order.
    pool : Pool or None
        The workers (:func:`start_pool`; the caller closes them).  None when every stage was up
        to date at the start of the run: a stage that must run after all runs in this process.

    Returns
    -------
    list of Outcome
        In the order of ``names``.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    inside = set(names)
    rank = _rank(runner, names)
    pending, done, running, outcomes = list(names), set(), {}, {}
    error = None
    while pending or running:
        ready = sorted((n for n in pending
                        if all(a in done or a not in inside for a in runner.stages[n].after)),
                       key=lambda n: -rank[n])
        for n in ready if error is None else ():
            o = runner._up_to_date_outcome(n)
            if o is None:
                if len(running) >= runner.jobs:
                    continue
                sd = runner.stages[n]
                reason = runner.skip_reason(n)
                if reason:
                    runner.starting(n)
                    o = runner._finish(n, StageResult(skipped=reason), time.perf_counter())
                elif pool is None:
                    o = runner.run_stage(n)
                else:
                    runner.starting(n)
                    t0 = time.perf_counter()
                    running[pool.submit(n, sd.func, runner._input(sd))] = (n, t0)
                    pending.remove(n)
                    continue
            outcomes[n] = o
            done.add(n)
            pending.remove(n)
        if not running:
            if error is not None or not pending or not ready:
                break
            continue
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for f in finished:
            n, t0 = running.pop(f)
            try:
                res = f.result()
            except BaseException as e:  # the first error wins; the running stages still finish
                error = error or e
                continue
            outcomes[n] = runner._finish(n, res, t0)
            done.add(n)
    if error is not None:
        raise error
    return [outcomes[n] for n in names if n in outcomes]
