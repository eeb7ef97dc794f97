"""Stages side by side: independent stages of the graph run at the same time in worker processes.

A stage is a pure function of its :class:`~aliv3_ident.core.results.StageInput`, so every stage
whose upstream stages have finished may run while others run.  Only the parent process (the
runner) reads and writes the output folder: it builds each input, a worker computes the result
and renders its figures to PNG bytes, and the parent writes the outputs atomically and updates
the manifest, one stage at a time.  Workers are forked once per run, before the logs are read
(:func:`aliv3_ident.pipeline.workers.start_pool`), from one process that imports the rest of
:data:`PRELOAD` once while the parent ingests (a fork is copy-on-write; Linux).  ``--jobs 1`` runs
every stage in the parent.
"""

from __future__ import annotations

import os
import time

from aliv3_ident.core.errors import InputError, StageBug, StageError
from aliv3_ident.core.results import StageResult

__all__ = ["fork_available", "default_jobs", "compute", "preload", "run_parallel"]

#: libraries the workers' zygote imports once for all of them: what nearly every stage needs (the
#: heavy ones few stages used, statsmodels and python-control, are no longer imported by any stage)
PRELOAD = ("numpy", "pandas", "scipy.linalg", "matplotlib.figure", "matplotlib.backends.backend_agg",
           "PIL.PngImagePlugin", "yaml")
#: the workers' first-generation garbage-collection threshold (allocations; Python's default 700)
WORKER_GC_THRESHOLD = 50_000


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


def compute(name: str, func, inp, on_result=None) -> StageResult:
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
    on_result : callable, optional
        Called with the result before its figures are rendered (its ``figures`` empty for the call):
        a worker sends it to the parent, whose scheduler can start the dependants meanwhile.

    Returns
    -------
    StageResult
        The result, its ``figures`` as name -> PNG bytes.
    """
    import matplotlib

    matplotlib.use("Agg")
    try:
        res = StageResult.coerce(func(inp))
        if on_result is not None:
            figures, res.figures = res.figures, {}
            try:
                on_result(res)
            finally:
                res.figures = figures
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


def preload(parent: int | None = None) -> None:
    """The workers' zygote's start (:mod:`aliv3_ident.pipeline.workers`): die with the run
    (:func:`die_with_parent`), then import :data:`PRELOAD` (the stage modules come with the fork)
    and freeze it out of the garbage collector (``gc.freeze``: collections during the stages skip
    the libraries).

    Parameters
    ----------
    parent : int, optional
        The pid of the run's main process.
    """
    import gc
    import importlib
    import signal

    if parent is not None:
        die_with_parent(parent)
    for sig in (signal.SIGTERM, signal.SIGHUP):     # the run's own handlers are the parent's business
        signal.signal(sig, signal.SIG_DFL)

    import matplotlib
    from matplotlib import artist

    matplotlib.use("Agg")
    # matplotlib writes, as each Artist class is created, its set() docstring: a table of the
    # class's properties parsed from every setter's docstring (~0.07 CPU-s of importing
    # matplotlib.figure, on the way to the first stage); no worker ever shows a docstring
    kwdoc, artist.kwdoc = artist.kwdoc, lambda cls: ""
    try:
        for m in PRELOAD:
            try:
                importlib.import_module(m)
            except ImportError:     # an optional library: the stage that needs it says so
                pass
    finally:
        artist.kwdoc = kwdoc
    # the libraries live as long as the workers: out of every later collection (each full
    # collection would walk them again)
    gc.freeze()
    # a worker lives for one run and allocates mostly figures' artists: collecting the youngest
    # generation every WORKER_GC_THRESHOLD allocations instead of 700 takes a third of the time
    # (measured: 0.24 -> 0.08 CPU-s per cold run in the workers); the same garbage is freed, later
    gc.set_threshold(WORKER_GC_THRESHOLD, *gc.get_threshold()[1:])


#: the simulator's stage modules, imported with the plant for the workers that simulate: once in
#: the process that forks them rather than in each (where Python writes no bytecode, as on the
#: reference VM, every process compiles each module it imports from source: ~0.2 CPU-s less per
#: cold run, measured)
SIM_STAGE_MODULES = ("aliv3_ident.pipeline.simulator", "sim.stages.chapter4", "sim.stages.realistic",
                     "sim.stages.montecarlo", "sim.stages.mc_execution", "sim.stages.tilt", "sim.stages.figures",
                     "sim.stages.verdict", "sim.stages.feasibility")


#: libraries the simulating stages import (the tilt-rotor's trims) and the identification stages
#: that land on a warm worker (the noise fits): once in the process that forks the warm workers,
#: not in each (scipy.optimize brings special, sparse and spatial: ~0.17 CPU-s per process, measured)
SIM_LIBRARIES = ("scipy.optimize",)


def _warm_plant() -> None:
    """Compile or load the plant, the closed loop and the tilt-rotor plant now, and import
    :data:`SIM_STAGE_MODULES` and :data:`SIM_LIBRARIES` (in the process that forks the warm
    workers, while the first worker identifies: no simulating stage waits for numba); any failure
    is left to the stage that simulates (it warns).

    On an empty numba cache (a first run) a forked child compiles the plant and the tilt-rotor
    plant into the cache while this process compiles the closed loop, then loads them from it:
    the compilations run side by side, not one after the other (a child that fails only leaves
    this process compiling them itself)."""
    import importlib
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from sim.analysis import fastloop
            from sim.plant.kernel import compiled_cache_empty, numba_ready, warm_up
            from sim.tilt import plant as tilt_plant

            child = _fork_compiler(lambda: (warm_up(), tilt_plant.warm_up())) \
                if numba_ready() and compiled_cache_empty() else None
            fastloop.warm_up()
            if child is not None:
                os.waitpid(child, 0)
            warm_up()
            tilt_plant.warm_up()
            for m in SIM_STAGE_MODULES + SIM_LIBRARIES:
                importlib.import_module(m)
    except Exception:  # noqa: BLE001 - the simulating stage reports what is wrong
        pass


def _fork_compiler(work):
    """Fork a child that runs ``work()`` (compiling into numba's disk cache) and exits; its pid, or
    None where it cannot fork.  It dies with this process."""
    parent = os.getpid()
    try:
        pid = os.fork()
    except OSError:
        return None
    if pid == 0:
        code = 1
        try:
            die_with_parent(parent)
            work()
            code = 0
        finally:
            os._exit(code)
    return pid


def _rank(runner, names) -> dict:
    """Per stage of ``names``: the expected seconds of it and of its longest chain of dependants
    (the last run's seconds from the manifest, else the graph's estimate), to start long chains first."""
    own = {n: runner.expected_seconds(n) for n in names}
    rank: dict = {}
    for n in reversed(names):
        after = [m for m in names if n in runner.stages[m].after]
        rank[n] = own[n] + max((rank[m] for m in after), default=0.0)
    return rank


def _early_ok(runner, name: str) -> bool:
    """Whether the dependants of stage ``name`` may start on its result before its outputs are
    written: not for the params stage (its dependants read params.yaml from the folder)."""
    return runner.stages[name].role != "params"


def run_parallel(runner, names: list, pool=None) -> list:
    """Run the stages ``names`` (in dependency order) of ``runner`` with up to ``runner.jobs`` at a time.

    A stage starts when every stage it needs has returned its result, the one heading the longest
    expected chain first; up-to-date stages are taken from the cache as in a serial run.  A worker
    sends a stage's result before it renders the stage's figures (a third of a run's CPU), so the
    dependants start meanwhile; only the report, which embeds every figure, and the stages after
    params (which read params.yaml) wait for outputs on disk.  The parent builds each input and
    writes each result (:meth:`Runner._finish`), so the output folder, the manifest and the printed
    lines are the serial run's (only the order of independent stages may differ).  On an error
    nothing new starts and the first error is raised once the stages already running have finished
    (their results stay in the staging area, which the failed run discards).

    Parameters
    ----------
    runner : aliv3_ident.pipeline.runner.Runner
        The runner (holds the folder lock).
    names : list of str
        Stages in dependency order.
    pool : aliv3_ident.pipeline.workers.Pool or None
        The workers (:func:`aliv3_ident.pipeline.workers.start_pool`; the caller closes them).  None
        when every stage was up to date at the start of the run: a stage that must run after all
        runs in this process.

    Returns
    -------
    list of Outcome
        In the order of ``names``.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    inside = set(names)
    rank = _rank(runner, names)
    pending, done, outcomes = list(names), set(), {}
    running: dict = {}           # future -> (stage, t0, "result" | "done")
    partial: dict = {}           # stage -> its result, figures still rendering
    error = None

    def ready_for(n: str) -> bool:
        whole = n == "report"    # it embeds the upstream figures: outputs on disk
        return all(a in done or a not in inside or (a in partial and not whole) for a in runner.stages[n].after)

    while pending or running:
        ready = sorted((n for n in pending if ready_for(n)), key=lambda n: -rank[n])
        for n in ready if error is None else ():
            o = runner._up_to_date_outcome(n)
            if o is None:
                if len({v[0] for v in running.values()}) >= runner.jobs:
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
                    if _early_ok(runner, n):
                        first, last = pool.submit_early(n, sd.func, runner._input(sd), sd.simulates)
                        running[first] = (n, t0, "result")
                    else:
                        last = pool.submit(n, sd.func, runner._input(sd), sd.simulates)
                    running[last] = (n, t0, "done")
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
        for f in sorted(finished, key=lambda f: running[f][2] == "done"):    # results before outputs
            n, t0, kind = running.pop(f)
            try:
                res = f.result()
            except BaseException as e:  # the first error wins; the running stages still finish
                error = error or e                      # (a failed result fails its "done" future too)
                continue
            if kind == "result":
                partial[n] = res
                runner.release(n, res)
                continue
            if n in partial:
                figures, res = res, partial.pop(n)
                res.figures = figures
            outcomes[n] = runner._finish(n, res, t0)
            done.add(n)
    if error is not None:
        raise error
    return [outcomes[n] for n in names if n in outcomes]
