"""What a kill leaves and what two runs at once leave: outputs whole, or visibly marked incomplete.

Each test runs the pipeline in subprocesses on a copy of the default campaign, limited to the stages
up to ``propellers`` (ingest of every log they need, inertia, motors, propellers: a few seconds of
writes to interrupt; the simulator stages are not needed to test the runner).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from campaign_helpers import ROOT, THESIS_CAMPAIGN

TARGET = "propellers"


def _cmd(camp: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, str(ROOT / "pipeline.py"), TARGET, "--campaign", str(camp), "--out", str(out), "-q",
            *extra]


def _tree_hash(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _whole(out: Path) -> bool:
    """The outputs belong together: the manifest and every result.json parse, every listed output exists."""
    m = json.loads((out / "manifest.json").read_text())
    for p in (out / "stages").glob("*/result.json"):
        assert isinstance(json.loads(p.read_text()), dict), p
    for p in (out / "tables").glob("*.json"):
        assert isinstance(json.loads(p.read_text()), dict), p
    return all((out / o).exists() for st in m["stages"].values() for o in st.get("outputs", []))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    camp = tmp_path_factory.mktemp("kill") / "aliv3_2013"
    shutil.copytree(THESIS_CAMPAIGN, camp)
    return camp


@pytest.fixture(scope="module")
def complete(campaign, tmp_path_factory):
    """One complete run up to TARGET, shared by the kill tests (each kills a copy of it)."""
    out = tmp_path_factory.mktemp("complete") / "out"
    subprocess.run(_cmd(campaign, out), check=True, cwd=ROOT)
    return out


def _copy_outputs(src: Path, dst: Path) -> None:
    """``src`` copied to ``dst``, its manifest pointing at the same campaign from the new place."""
    shutil.copytree(src, dst)
    m = json.loads((dst / "manifest.json").read_text())
    m["campaign_dir"] = os.path.relpath(os.path.normpath(os.path.join(src, m["campaign_dir"])), dst)
    (dst / "manifest.json").write_text(json.dumps(m))


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [0.4, 2.0, 3.5])
def test_a_killed_run_is_whole_or_marked_incomplete(campaign, complete, tmp_path, delay_s):
    raw_before = _tree_hash(campaign)
    out = tmp_path / "out"
    _copy_outputs(complete, out)                                    # a complete run first
    assert not (out / "RUNNING").exists() and _whole(out)
    proc = subprocess.Popen(_cmd(campaign, out, "--force"), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    time.sleep(delay_s)
    finished = proc.poll() is not None
    if not finished:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # no marker: the outputs are whole (the previous run's, if the kill came before the first write);
    # marker: the folder says it is incomplete.  params.yaml is never torn either way
    assert (out / "RUNNING").exists() or _whole(out)
    if finished:
        assert proc.returncode == 0 and not (out / "RUNNING").exists()
    assert json.loads((out / "manifest.json").read_text())["stages"]
    lst = subprocess.run([sys.executable, str(ROOT / "pipeline.py"), "list", "--campaign", str(campaign),
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert ("incomplete" in lst.stderr) == (out / "RUNNING").exists()
    # a recovery run cleans the leftovers and ends whole, without the marker
    subprocess.run(_cmd(campaign, out), check=True, cwd=ROOT)
    assert not (out / "RUNNING").exists() and _whole(out)
    assert not list((out / "stages").glob(".*")) and not list(out.rglob(".*.tmp"))
    assert _tree_hash(campaign) == raw_before


@pytest.mark.slow
def test_two_runs_at_once_do_not_corrupt_the_outputs(campaign, tmp_path):
    out = tmp_path / "out"
    procs = [subprocess.Popen(_cmd(campaign, out, "--force"), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert not (out / "RUNNING").exists() and _whole(out)
    # the second run waited for the first (the lock), so the manifest counts two complete runs
    assert json.loads((out / "manifest.json").read_text())["generation"] == 2
    # and a third, sequential run finds everything up to date and changes nothing
    before = _tree_hash(out)
    subprocess.run(_cmd(campaign, out), check=True, cwd=ROOT)
    after = _tree_hash(out)
    assert {k: v for k, v in after.items() if k != "manifest.json"} == \
        {k: v for k, v in before.items() if k != "manifest.json"}


def _children(pid: int) -> list[int]:
    """The pids of the processes ``pid`` forked (Linux /proc)."""
    kids = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids += [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            pass
    return kids


def _descendants(pid: int) -> list[int]:
    """The pids of ``pid``'s children, their children, ... (the run forks a zygote that forks the workers)."""
    out, todo = [], _children(pid)
    while todo:
        p = todo.pop()
        out.append(p)
        todo += _children(p)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_with_workers(cmd: list, **kw) -> tuple:
    """Start ``cmd`` (a ``-j 2`` run) and wait until its two workers are forked: (process, worker pids)."""
    proc = subprocess.Popen(cmd, cwd=ROOT, **kw)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(_descendants(proc.pid)) < 3 and proc.poll() is None:
        time.sleep(0.05)
    workers = _descendants(proc.pid)             # the zygote and the 2 workers it forked
    assert len(workers) >= 3 and proc.poll() is None, "the run did not start its workers"
    return proc, workers


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and PR_SET_PDEATHSIG are Linux's")
def test_sigkill_of_the_main_process_frees_the_lock_and_ends_the_workers(campaign, complete, tmp_path):
    out = tmp_path / "out"
    _copy_outputs(complete, out)
    proc, workers = _start_with_workers(_cmd(campaign, out, "--force", "-j", "2"), stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)                   # the main process alone, not its group
    proc.wait()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "a worker outlived its run"
    # the next run gets the lock at once (an orphan holding it would make it wait)
    nxt = subprocess.Popen([a for a in _cmd(campaign, out) if a != "-q"], cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    first = nxt.stdout.readline()
    rest, _ = nxt.communicate(timeout=600)
    assert "waiting for another run" not in first + rest, first + rest
    assert nxt.returncode == 0 and not (out / "RUNNING").exists() and _whole(out)
    assert not (out / ".staging").exists()


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_sigterm_and_sighup_are_handled_like_sigint(campaign, complete, tmp_path, sig):
    out = tmp_path / "out"
    _copy_outputs(complete, out)
    before = _tree_hash(out)
    proc, workers = _start_with_workers(_cmd(campaign, out, "--force", "-j", "2"), stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, text=True)
    time.sleep(0.3)
    signum = getattr(signal, sig)
    os.kill(proc.pid, signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, err
    assert f"interrupted by {sig}; previous complete outputs are kept" in err, err
    assert _tree_hash(out) == before              # the run was cut before it replaced anything
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)
