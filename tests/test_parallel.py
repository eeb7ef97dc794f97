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


def test_only_the_first_worker_warms_the_plant(monkeypatch):
    """The shared flag lets one worker compile the plant while the others stay free for stages."""
    import multiprocessing as mp
    import signal

    from aliv3_ident.pipeline import parallel

    calls = []
    monkeypatch.setattr(parallel, "_warm_plant", lambda: calls.append(1))
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        flag = mp.get_context("fork").Value("b", 1)
        parallel.preload(None, flag)
        parallel.preload(None, flag)
        assert calls == [1] and flag.value == 0
        parallel.preload(None, mp.get_context("fork").Value("b", 0))
        assert calls == [1]
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
