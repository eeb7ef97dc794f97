#!/usr/bin/env python3
"""Benchmark (not a test): ``montecarlo_stage`` serial vs ``--workers`` processes (and a local Dask cluster
of as many worker processes when dask.distributed is installed), timed in the same run at each ``-n``.

Both controllers (thesis LQR, LQI) fly both tests of ``--duration`` s with the default chunking
(``sim.stages.mc_execution._chunk_size``). Prints per run the wall time [s], the CPU time [s] of
this process and its workers (CPU / wall: the cores it got), the chunk size and the peak resident memory
[MB] of this process and of the largest worker process (psutil, sampled), then the speed-ups and
PASS/FAIL for: the workers beat serial at the smallest n, they reach ``--target`` (1.7x) at the largest n,
and every backend gives the serial tables and results. The machine may be shared: before each run it
prints the load average and the cores free for the workers (two pure-Python loads at once against one). The Dask
cluster is started before its timing (as for ``--dask tcp://...``); the spawned processes' start-up is
timed. A long run prints a line every 30 s.

Usage: python benchmarks/bench_mc_scaling.py [-n 2000 20000] [--duration 15] [--workers 2] [--no-dask]
       [--compare-chunk 50] [--params PATH]
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _rss_mb(procs) -> float:
    """Resident memory [MB] of the processes ``procs`` (psutil), 0 for one that has ended."""
    total = 0.0
    for p in procs:
        try:
            total += p.memory_info().rss / 2 ** 20
        except Exception:   # noqa: BLE001  (ended meanwhile)
            pass
    return total


def _cpu_s(procs) -> dict:
    """{pid: user + system CPU time [s]} of the processes ``procs`` still running."""
    out = {}
    for p in procs:
        try:
            t = p.cpu_times()
            out[p.pid] = t.user + t.system
        except Exception:   # noqa: BLE001  (ended meanwhile)
            pass
    return out


def _timed(label: str, fn, exclude=()):
    """``fn()``, its wall time [s], the peak resident memory [MB] of this process and of its largest child
    process, and the CPU time [s] they used (sampled every 0.5 s; children whose pid is in ``exclude`` not
    counted); prints a line every 30 s while it runs."""
    import psutil

    me = psutil.Process()
    peak = [0.0, 0.0, 0.0]
    procs = lambda: [me] + [c for c in me.children(recursive=True) if c.pid not in exclude]   # noqa: E731
    base = _cpu_s(procs())
    seen = dict(base)
    stop = threading.Event()
    t0 = time.perf_counter()

    def watch():
        last = t0
        while not stop.wait(0.5):
            ps = procs()
            peak[0] = max(peak[0], _rss_mb([me]))
            peak[1] = max([peak[1]] + [_rss_mb([c]) for c in ps[1:]])
            seen.update(_cpu_s(ps))
            if time.perf_counter() - last >= 30.0:
                last = time.perf_counter()
                print(f"    ... {label}: {last - t0:6.0f} s", flush=True)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    try:
        out = fn()
    finally:
        stop.set()
        th.join()
    seen.update(_cpu_s(procs()))
    peak[2] = sum(v - base.get(pid, 0.0) for pid, v in seen.items())
    return out, time.perf_counter() - t0, peak


def _burn(k: int) -> float:
    """A fixed pure-Python CPU load; returns its time [s]."""
    t0 = time.perf_counter()
    x = 0
    for i in range(k):
        x += i * i % 7
    return time.perf_counter() - t0


def _capacity(pool, workers: int, k: int = 3_000_000) -> float:
    """Cores free for ``workers`` processes now: workers x (one load alone) / (``workers`` loads at once)."""
    one = pool.submit(_burn, k).result()
    t0 = time.perf_counter()
    for f in [pool.submit(_burn, k) for _ in range(workers)]:
        f.result()
    return workers * one / (time.perf_counter() - t0)


def _same(a: dict, b: dict) -> bool:
    """The stage's tables and per-controller results (not the chunking or backend) are equal."""
    ra, rb = a["results"]["montecarlo"], b["results"]["montecarlo"]
    keys = ("controllers", "sensitivity", "worst", "distributions", "success_rate")
    return all(a["tables"][k].equals(b["tables"][k]) for k in a["tables"]) and all(ra[k] == rb[k] for k in keys)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default=str(ROOT / "tests" / "fixtures" / "params_thesis.yaml"))
    ap.add_argument("-n", type=int, nargs="+", default=[2000, 20000], help="vehicle counts (each timed)")
    ap.add_argument("--duration", type=float, default=15.0,
                    help="each test's length [s] (> 5 s, the statistics start there)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--target", type=float, default=1.7, help="speed-up required at the largest n")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask cluster")
    ap.add_argument("--compare-chunk", type=int, default=0,
                    help="also time the workers with this explicit chunk_size at the smallest n (0: skip)")
    a = ap.parse_args()

    import yaml

    from sim.plant.params import load_params
    from sim.stages import montecarlo as mcs

    tree = yaml.safe_load(open(a.params, encoding="utf-8"))
    veh = load_params(a.params)
    settings = {"progress": False, "duration_s": a.duration}
    mcs.montecarlo_stage(veh, tree, n=2, settings={**settings, "duration_s": 6.0, "stats_from_s": 1.0})  # warm-up

    cluster = None
    if not a.no_dask:
        try:
            from distributed import LocalCluster
        except ImportError:
            print("dask.distributed not installed: Dask skipped")
        else:
            cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    probe = ProcessPoolExecutor(a.workers, mp_context=mp.get_context("spawn"))
    _capacity(probe, a.workers, 10_000)   # start the probe's processes
    probe_pids = {p.pid for p in probe._processes.values()}
    ns = sorted(a.n)
    rows, verdicts = [], []
    try:
        for n in ns:
            runs = [("serial", {}), (f"workers={a.workers}", {"workers": a.workers})]
            if cluster is not None:
                runs.append((f"dask ({a.workers} procs)", {"dask": cluster.scheduler_address}))
            if a.compare_chunk and n == ns[0]:
                runs.append((f"workers={a.workers}, chunk_size={a.compare_chunk}",
                             {"workers": a.workers, "chunk": a.compare_chunk}))
            res, times = {}, {}
            for name, kw in runs:
                s = dict(settings)
                if "chunk" in kw:
                    s["chunk_size"] = kw.pop("chunk")
                print(f"n={n} {name}: running (load average {os.getloadavg()[0]:.2f}, free cores for {a.workers} "
                      f"processes {_capacity(probe, a.workers):.2f} of {os.cpu_count()}) ...", flush=True)
                run = lambda: mcs.montecarlo_stage(veh, tree, n=n, seed=0, settings=s, **kw)   # noqa: E731
                r, t, mem = _timed(f"n={n} {name}", run, exclude=probe_pids)
                res[name], times[name] = r, t
                R = r["results"]["montecarlo"]
                ok = ", ".join(f"{c} {e['n_success']}/{e['n']}" for c, e in R["controllers"].items())
                print(f"n={n:6d} {name:32s} {t:8.1f} s  CPU {mem[2]:7.1f} s ({mem[2] / t:4.2f} cores)  chunk "
                      f"{R['chunk_size']:5d}  peak RSS {mem[0]:5.0f} MB, largest worker {mem[1]:5.0f} MB  [{ok}]",
                      flush=True)
            for name in times:
                if name != "serial":
                    same = _same(res["serial"], res[name])
                    rows.append((n, name, times["serial"] / times[name], same))
                    verdicts.append((f"n={n} {name}: results identical to serial", same))
            par = f"workers={a.workers}"
            sp = times["serial"] / times[par]
            if n == ns[0]:
                verdicts.append((f"n={n} {par} faster than serial ({sp:.2f}x > 1)", sp > 1.0))
            if n == ns[-1]:
                verdicts.append((f"n={n} {par} speed-up {sp:.2f}x >= {a.target:g}x", sp >= a.target))
    finally:
        probe.shutdown()
        if cluster is not None:
            cluster.close()
    print(f"\nspeed-up over serial ({a.duration:g} s tests, 2 controllers x 2 tests):")
    for n, name, sp, same in rows:
        print(f"  n={n:6d} {name:32s} {sp:5.2f}x   identical: {same}")
    for what, ok in verdicts:
        print(f"{'PASS' if ok else 'FAIL'}  {what}")
    return 0 if all(ok for _, ok in verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
