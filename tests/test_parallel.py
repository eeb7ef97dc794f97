"""Stages side by side (``--jobs``): same outputs as a serial run, real overlap, errors that still land."""

from __future__ import annotations

import json
import os
import time

import pytest

from aliv3_ident.core.errors import StageError
from aliv3_ident.ingest.campaign import load_campaign
from aliv3_ident.pipeline.graph import STAGES
from aliv3_ident.pipeline.runner import Runner, StageDef
from campaign_helpers import THESIS_CAMPAIGN, write_campaign


# ------------------------------------------------------------------ toy stages (module level: picklable)
def _sleepy(inp):
    t0 = time.time()
    time.sleep(1.0)
    return {"results": {"pid": os.getpid(), "t0": t0, "t1": time.time(), "x": 2}}


def _quick(inp):
    return {"results": {"pid": os.getpid(), "x": 3}}


def _total(inp):
    return {"results": {"total": inp.upstream["a"].results["x"] + inp.upstream["b"].results["x"]}}


def _boom(inp):
    time.sleep(0.2)
    raise ValueError("deliberate failure")


def _figure(inp):
    from aliv3_ident.core.figures import new_figure

    fig, ax = new_figure()
    ax.plot([0, 1], [0, 1])
    return {"figures": {"line": fig}, "results": {"ok": True}}


def _toy_runner(tmp_path, stages, jobs=2):
    camp = write_campaign(tmp_path / "camp", [], {})
    return Runner(load_campaign(camp), tmp_path / "out", stages, jobs=jobs, echo=lambda *a: None)


def test_independent_stages_run_at_the_same_time_in_workers(tmp_path):
    r = _toy_runner(tmp_path, [StageDef("a", _sleepy), StageDef("b", _sleepy), StageDef("c", _total, after=("a", "b"))])
    out = {o.name: o for o in r.run()}
    a, b = out["a"].result.results, out["b"].result.results
    assert {a["pid"], b["pid"]}.isdisjoint({os.getpid()}) and a["pid"] != b["pid"]
    assert a["t0"] < b["t1"] and b["t0"] < a["t1"], "the two independent stages did not overlap"
    assert out["c"].result.results["total"] == 4          # upstream results reach the dependant


def test_jobs_1_runs_in_this_process(tmp_path):
    r = _toy_runner(tmp_path, [StageDef("a", _quick), StageDef("b", _quick)], jobs=1)
    assert all(o.result.results["pid"] == os.getpid() for o in r.run())


def test_an_error_stops_new_stages_and_leaves_the_previous_outputs(tmp_path):
    stages = [StageDef("slow", _sleepy), StageDef("boom", _boom), StageDef("after_boom", _quick, after=("boom",))]
    r = _toy_runner(tmp_path, [StageDef("slow", _quick)], jobs=1)
    r.run()                                    # a previous complete run
    out = tmp_path / "out"
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    r = _toy_runner(tmp_path, stages)
    with pytest.raises(StageError, match="stage 'boom' failed: ValueError: deliberate failure"):
        r.run()
    # the running stage finished, but a failed run replaces nothing: every previous output byte-identical
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before
    assert not (out / "RUNNING").exists() and not (out / ".staging").exists()
    assert json.loads((out / "manifest.json").read_text())["stages"]["slow"]["outputs"]


def test_a_figure_drawn_in_a_worker_is_written_as_png(tmp_path):
    r = _toy_runner(tmp_path, [StageDef("a", _figure), StageDef("b", _quick)])
    r.run()
    png = tmp_path / "out" / "figures" / "a_line.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_parallel_identification_equals_serial(tmp_path):
    """The thesis identification stages with 2 workers write byte-identical results, tables and figures."""
    targets = ["inertia", "motors", "propellers", "hover", "sensors"]
    outs = {}
    for jobs in (1, 2):
        out = tmp_path / f"out{jobs}"
        Runner(load_campaign(THESIS_CAMPAIGN), out, STAGES, jobs=jobs, echo=lambda *a: None).run(targets)
        outs[jobs] = out
    files = sorted(p.relative_to(outs[1]) for p in outs[1].rglob("*")
                   if p.is_file() and p.name != "manifest.json" and ".lock" not in p.name)
    assert any(str(f).startswith("figures/") for f in files) and any(f.suffix == ".parquet" for f in files)
    for f in files:
        assert (outs[1] / f).read_bytes() == (outs[2] / f).read_bytes(), f"{f} differs between --jobs 1 and 2"
    m1, m2 = (json.loads((o / "manifest.json").read_text())["stages"] for o in (outs[1], outs[2]))
    assert {k: v["key"] for k, v in m1.items()} == {k: v["key"] for k, v in m2.items()}


def test_jobs_must_be_positive(cli):
    with pytest.raises(SystemExit) as e:
        cli("run", "--jobs", "0")
    assert e.value.code == 2


def test_progress_off_a_terminal_is_a_line_per_ten_percent():
    import io

    from aliv3_ident.pipeline.progress import Progress

    stream, lines = io.StringIO(), []
    p = Progress({"a": 1.0, "b": 1.0, "c": 2.0, "d": 6.0}, lines.append, stream=stream)
    p.finish("a")                      # up to date before anything ran: nothing shown yet
    assert stream.getvalue() == ""
    p.start("b")
    p.echo("b running")
    for n in ("b", "c", "d"):
        p.finish(n)
    p.close()
    shown = [l.split("%")[0].split()[-1] for l in stream.getvalue().splitlines()]
    assert shown == ["20", "40", "100"]          # a+b = 2/10, +c = 4/10, +d = 10/10
    assert lines == ["b running"]                # runner lines go to the runner's echo


def test_quiet_progress_shows_nothing():
    import io

    from aliv3_ident.pipeline.progress import Progress

    stream = io.StringIO()
    p = Progress({"a": 1.0}, lambda m: None, enabled=False, stream=stream)
    p.start("a")
    p.finish("a")
    p.close()
    assert stream.getvalue() == ""


def test_without_workers_a_stage_that_must_run_runs_in_this_process(tmp_path):
    """run_parallel with no pool (every stage was up to date when the run started) still runs a
    stage that turns out to need it, in the parent, and lands it."""
    from aliv3_ident.pipeline.parallel import run_parallel

    r = _toy_runner(tmp_path, [StageDef("a", _quick), StageDef("b", _quick, after=("a",))])
    r.manifest = r._load_manifest()
    out = {o.name: o for o in run_parallel(r, ["a", "b"], None)}
    assert out["a"].status == "ran" and out["a"].result.results["pid"] == os.getpid()
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["stages"].keys() >= {"a", "b"}


def _warm_marker(folder):
    """A stand-in for ``parallel._warm_plant`` that leaves a file named after the process."""
    def warm():
        (folder / f"warm_{os.getpid()}").write_text("")
    return warm


def _pid_and_modules(inp):
    import sys

    return {"results": {"pid": os.getpid(), "ppid": os.getppid(), "matplotlib": "matplotlib.figure" in sys.modules}}


def _gc_threshold(inp):
    import gc

    return {"results": {"threshold": gc.get_threshold()[0]}}


def test_workers_collect_garbage_less_often_than_the_run():
    import gc

    from aliv3_ident.pipeline.parallel import WORKER_GC_THRESHOLD
    from aliv3_ident.pipeline.workers import start_pool

    before = gc.get_threshold()
    pool = start_pool(2)
    try:
        got = pool.submit("gc", _gc_threshold, None).result(timeout=60).results["threshold"]
    finally:
        pool.close()
    assert got == WORKER_GC_THRESHOLD > before[0]
    assert gc.get_threshold() == before                      # the run's own collector is unchanged


def _die(inp):
    os._exit(9)


def _raise_value_error(inp):
    raise ValueError("deliberate failure in a worker")


def _run_on_every_worker(pool, func, jobs=2):
    """Results of ``func`` submitted ``jobs`` times at once (each worker takes one: they are busy 0.3 s)."""
    futs = [pool.submit(f"s{i}", _sleep_then(func), None) for i in range(jobs)]
    return [f.result(timeout=60).results for f in futs]


class _sleep_then:
    def __init__(self, func):
        self.func = func

    def __call__(self, inp):
        time.sleep(0.3)
        return self.func(inp)


def _timed_pid(inp):
    t0 = time.time()
    time.sleep(0.3)
    return {"results": {"pid": os.getpid(), "t0": t0, "t1": time.time()}}


def test_workers_fork_from_one_zygote_which_warms_the_plant_for_the_simulating_ones(monkeypatch, tmp_path):
    """The libraries are imported once (in the zygote, which forks the first worker); with a warm-up
    asked, a process forked from the zygote loads the plant once and forks ``jobs`` more workers:
    simulating work runs on those only, other work prefers the first, never more than ``jobs`` at once."""
    from aliv3_ident.pipeline import parallel
    from aliv3_ident.pipeline.workers import start_pool

    monkeypatch.setattr(parallel, "_warm_plant", _warm_marker(tmp_path))
    pool = start_pool(2, warm_plant=True)
    try:
        res = _run_on_every_worker(pool, _pid_and_modules)
        sims = [pool.submit(f"sim{i}", _timed_pid, None, simulates=True) for i in range(3)]
        sims = [f.result(timeout=60).results for f in sims]
        plain = pool.submit("plain", _timed_pid, None).result(timeout=60).results
        warm = {p for p, w in zip(pool._pids, pool._warm) if w}
        cold = {p for p, w in zip(pool._pids, pool._warm) if not w}
    finally:
        pool.close()
    assert len(warm) == 2 and len(cold) == 1 and os.getpid() not in warm | cold
    parents = {r["pid"]: r["ppid"] for r in res}
    assert parents[next(iter(cold))] == pool._zygote != os.getpid()    # the first worker: the zygote's
    loader = {pp for p, pp in parents.items() if p in warm}
    assert len(loader) == 1 and loader.isdisjoint({os.getpid(), pool._zygote})
    assert all(r["matplotlib"] for r in res)                   # what the zygote preloaded
    warmed = [int(p.name[5:]) for p in tmp_path.glob("warm_*")]
    assert warmed == list(loader)                              # loaded once, for the workers forked after
    assert {r["pid"] for r in sims} <= warm                    # simulating work: warm workers only
    assert plain["pid"] in cold                                # other work: the first worker when idle
    spans = sorted((r["t0"], r["t1"]) for r in sims)
    assert spans[2][0] >= min(spans[0][1], spans[1][1]) - 0.05  # never 3 at once with jobs = 2
    pool2 = start_pool(2, warm_plant=False)
    try:
        assert len(pool2._pids) == 2 and not any(pool2._warm)
    finally:
        pool2.close()
    assert len(list(tmp_path.glob("warm_*"))) == 1             # no warm-up asked: none


def test_a_worker_that_dies_fails_its_stage_and_an_error_carries_the_workers_traceback():
    from aliv3_ident.core.errors import StageBug
    from aliv3_ident.pipeline.workers import RemoteTraceback, start_pool

    pool = start_pool(2)
    try:
        f = pool.submit("dies", _die, None)
        with pytest.raises(StageBug, match="stage 'dies': its worker process died"):
            f.result(timeout=60)
        g = pool.submit("boom", _raise_value_error, None)      # the other worker still serves
        with pytest.raises(StageBug, match="deliberate failure in a worker") as e:
            g.result(timeout=60)
        assert isinstance(e.value.__cause__, RemoteTraceback) and "_raise_value_error" in str(e.value.__cause__)
    finally:
        t0 = time.monotonic()
        pool.close()
        assert time.monotonic() - t0 < 10


def _slow_figures(inp):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    class Slow(Figure):
        def draw(self, renderer):
            time.sleep(1.0)
            return super().draw(renderer)

    fig = Slow()
    fig.subplots().plot([0, 1], [0, 1])
    return {"figures": {"slow": fig}, "results": {"t_result": time.time(), "x": 5}}


def _needs_slow(inp):
    return {"results": {"t0": time.time(), "x": inp.upstream["slow"].results["x"] + 1}}


def test_a_dependant_starts_while_its_upstream_still_renders_figures_and_the_report_waits(tmp_path):
    stages = [StageDef("slow", _slow_figures), StageDef("dep", _needs_slow, after=("slow",)),
              StageDef("report", _needs_slow, after=("slow",))]
    r = _toy_runner(tmp_path, stages)
    out = {o.name: o for o in r.run()}
    dep = out["dep"].result.results
    assert dep["x"] == 6                                            # the upstream result reached it
    assert dep["t0"] - out["slow"].result.results["t_result"] < 0.9, "the dependant waited for the figures"
    png = tmp_path / "out" / "figures" / "slow_slow.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"              # the figure still landed, whole
    assert out["report"].result.results["t0"] - dep["t0"] > 0.5, "the report did not wait for the figures"
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())["stages"]
    assert m["slow"]["seconds"] >= 1.0                              # its time counts the rendering
    assert json.loads((tmp_path / "out" / "stages" / "slow" / "result.json").read_text())["figures"] == \
        ["figures/slow_slow.png"]


def _raise_on_load():
    raise RuntimeError("this object cannot be loaded in the parent")


class _Unloadable:
    def __reduce__(self):
        return (_raise_on_load, ())


def _unloadable_result(inp):
    return {"results": {"x": _Unloadable()}}


def test_a_reply_the_parent_cannot_read_fails_its_stage_and_the_pool_goes_on():
    from aliv3_ident.core.errors import StageBug
    from aliv3_ident.pipeline.workers import start_pool

    pool = start_pool(2)
    try:
        f = pool.submit("bad", _unloadable_result, None)
        with pytest.raises(StageBug, match="could not be read: RuntimeError: this object cannot be loaded"):
            f.result(timeout=60)
        assert pool.submit("next", _quick, None).result(timeout=60).results["x"] == 3
    finally:
        pool.close()


def _n_from_settings(inp):
    return {"results": {"n": inp.settings.get("n", 2)}}


def _twice_upstream(inp):
    return {"results": {"n2": 2 * inp.upstream["a"].results["n"]}}


def test_settings_of_a_run_make_the_pipelines_own_run_of_a_stage(tmp_path):
    """What ``run --mc-n`` passes: settings over bench.yaml's are the pipeline's run of the stage,
    not a variant kept apart (its dependants read it, in workers and serially), and a run without
    them recomputes it (they are keyed like bench.yaml settings)."""
    stages = [StageDef("a", _n_from_settings, defaults=(("n", 2),)), StageDef("b", _twice_upstream, after=("a",))]
    for jobs in (1, 2):
        camp = load_campaign(write_campaign(tmp_path / f"camp{jobs}", [], {}))
        out = tmp_path / f"out{jobs}"
        r = Runner(camp, out, stages, settings={"a": {"n": 7}}, jobs=jobs, echo=lambda *a: None)
        res = {o.name: o for o in r.run()}
        assert r.stage_id("a") == "a" and res["b"].result.results["n2"] == 14
        assert json.loads((out / "stages" / "a" / "result.json").read_text())["results"]["n"] == 7
        assert json.loads((out / "manifest.json").read_text())["stages"]["a"]["settings"]["n"] == 7
        plain = Runner(camp, out, stages, jobs=jobs, echo=lambda *a: None)
        assert not plain.up_to_date("a")
        assert {o.name: o for o in plain.run()}["b"].result.results["n2"] == 4


def test_run_mc_n_must_be_a_positive_count(capsys):
    from aliv3_ident.pipeline.cli import main

    with pytest.raises(SystemExit) as e:
        main(["run", "--mc-n", "0"])
    assert e.value.code == 2 and "--mc-n" in capsys.readouterr().err


def test_a_missing_upstream_result_is_a_clear_bug_not_a_missing_file(tmp_path):
    """A dependant whose upstream ran only as a variant (kept apart) names the stage it lacks."""
    from aliv3_ident.core.errors import StageBug

    stages = [StageDef("a", _n_from_settings, defaults=(("n", 2),)), StageDef("b", _twice_upstream, after=("a",))]
    camp = load_campaign(write_campaign(tmp_path / "camp", [], {}))
    r = Runner(camp, tmp_path / "out", stages, options={"a": {"n": 5}}, jobs=1, echo=lambda *a: None)
    assert r.stage_id("a") == "a.n-5"
    with pytest.raises(StageBug, match="stage 'a': its result is needed but this run neither made it"):
        r.run()


def test_a_pool_closed_without_waiting_is_joined_later():
    """close(wait=False) only tells the workers to stop (a run commits meanwhile); join() reaps them."""
    from aliv3_ident.pipeline.workers import start_pool

    pool = start_pool(2)
    assert pool.submit("q", _quick, None).result(timeout=60).results["x"] == 3
    pids = [p for p in pool._pids if p] + [pool._zygote]
    pool.close(cancel=True, wait=False)
    pool.join()
    with pytest.raises(ChildProcessError):
        os.waitpid(pool._zygote, os.WNOHANG)               # the zygote was reaped by join
    time.sleep(0.2)
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def _crash():
    os.kill(os.getpid(), 9)                # as a segfault in numba would end the process


def test_a_crash_while_loading_the_plant_leaves_the_first_worker_serving(monkeypatch):
    """Loading the compiled plant runs in its own process: if it dies, the warm workers are never
    forked and every stage, simulating or not, runs on the first worker."""
    from aliv3_ident.pipeline import parallel
    from aliv3_ident.pipeline.workers import start_pool

    monkeypatch.setattr(parallel, "_warm_plant", _crash)
    pool = start_pool(2, warm_plant=True)
    try:
        sim = pool.submit("sim", _pid_and_modules, None, simulates=True).result(timeout=60).results
        plain = pool.submit("plain", _pid_and_modules, None).result(timeout=60).results
        cold = [p for p, w in zip(pool._pids, pool._warm) if not w]
    finally:
        t0 = time.monotonic()
        pool.close()
        assert time.monotonic() - t0 < 10
    assert sim["pid"] == plain["pid"] == cold[0]


def _warm_plant_with_stand_ins(monkeypatch, tmp_path, empty: bool) -> list:
    """Run ``parallel._warm_plant`` with the three kernels' warm-ups replaced by stand-ins that log
    ``(kernel, pid)``; the cache reported ``empty`` or not.  The log's lines."""
    from aliv3_ident.pipeline import parallel
    from sim.analysis import fastloop
    from sim.plant import kernel
    from sim.tilt import plant as tilt_plant

    log = tmp_path / "log"

    def mark(name):
        def warm():
            with open(log, "a") as fh:
                fh.write(f"{name} {os.getpid()}\n")
            time.sleep(0.2)        # the child's compilations overlap the closed loop's
            return "numba"
        return warm

    monkeypatch.setattr(kernel, "numba_ready", lambda: True)
    monkeypatch.setattr(kernel, "compiled_cache_empty", lambda: empty)
    monkeypatch.setattr(kernel, "warm_up", mark("plant"))
    monkeypatch.setattr(tilt_plant, "warm_up", mark("tilt"))
    monkeypatch.setattr(fastloop, "warm_up", mark("closed_loop"))
    monkeypatch.setattr(parallel, "SIM_STAGE_MODULES", ())
    parallel._warm_plant()
    return [tuple(line.split()) for line in log.read_text().splitlines()]


def test_a_first_run_compiles_the_plants_in_a_child_beside_the_closed_loop(monkeypatch, tmp_path):
    """Empty numba cache: a forked child compiles the plant and the tilt-rotor plant while this
    process compiles the closed loop; this process then loads all three (from the cache)."""
    rows = _warm_plant_with_stand_ins(monkeypatch, tmp_path, empty=True)
    me = str(os.getpid())
    child = {name for name, pid in rows if pid != me}
    assert child == {"plant", "tilt"}
    assert sorted(name for name, pid in rows if pid == me) == ["closed_loop", "plant", "tilt"]
    assert rows[-2:] == [("plant", me), ("tilt", me)]       # loaded after the child has finished


def test_a_warm_cache_loads_the_kernels_in_this_process_only(monkeypatch, tmp_path):
    rows = _warm_plant_with_stand_ins(monkeypatch, tmp_path, empty=False)
    assert rows == [(name, str(os.getpid())) for name in ("closed_loop", "plant", "tilt")]


def test_the_cache_is_empty_until_numba_has_written_an_index(monkeypatch, tmp_path):
    from sim.plant import kernel

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert kernel.compiled_cache_empty()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    (tmp_path / "plant_0123").mkdir()
    (tmp_path / "plant_0123" / "notes.txt").write_text("")
    assert kernel.compiled_cache_empty()
    (tmp_path / "plant_0123" / "_compiled._advance-21.py311.nbi").write_bytes(b"")
    assert not kernel.compiled_cache_empty()
