#!/usr/bin/env python3
"""Benchmark: a warm ``python pipeline.py run`` (nothing changed) must take <= 1.5 s wall.

Runs the pipeline once to warm it, then times N warm runs in subprocesses, next to a baseline
measured in the same run (a bare ``python -c "import yaml"`` start-up), and prints both.
Usage: python benchmarks/bench_warm_run.py [--campaign DIR] [-n N]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 1.5


def timed(cmd, cwd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "data" / "raw" / "aliv3_2013"))
    ap.add_argument("-n", type=int, default=5)
    a = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="aliv3-bench-"))
    run = [sys.executable, str(ROOT / "pipeline.py"), "run", "--campaign", a.campaign, "--out", str(out), "-q"]
    t0 = time.perf_counter()
    subprocess.run(run, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    cold = time.perf_counter() - t0
    warm = [timed(run, ROOT) for _ in range(a.n)]
    base = [timed([sys.executable, "-c", "import yaml"], ROOT) for _ in range(a.n)]
    w, b = statistics.median(warm), statistics.median(base)
    print(f"cold run            {cold:7.2f} s")
    print(f"warm run (median)   {w:7.3f} s   (min {min(warm):.3f}, max {max(warm):.3f}, n={a.n})")
    print(f"python start-up     {b:7.3f} s   (baseline, same run)")
    print(f"warm / baseline     {w / b:7.1f} x")
    ok = w <= TARGET_S
    print(f"target <= {TARGET_S} s: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
