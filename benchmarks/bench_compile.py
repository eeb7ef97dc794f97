#!/usr/bin/env python3
"""Benchmark (not a test): what numba's compilation costs, and a first run that compiles <= 20 s.

In the same run, in subprocesses:

1. a baseline, a bare ``python -c "import numpy"`` start-up (the load gauge);
2. compiling the three kernels (the plant of the event loop, ``sim.plant.kernel``, the whole closed
   loop, ``sim.analysis.fastloop``, and the tilt-rotor plant, ``sim.tilt.plant``) into an empty
   cache folder, each timed;
3. loading them from that cache in a fresh process;
4. unless ``--no-run``: ``python pipeline.py run`` on the default campaign into a fresh folder with an
   empty numba cache (the first run on a new machine: it compiles in a worker while the logs are
   read), target <= 20 s wall.

Usage: python benchmarks/bench_compile.py [--campaign DIR] [--no-run]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIRST_RUN_TARGET_S = 20.0
PROBE = """
import time, json
t0 = time.perf_counter()
from sim.plant import kernel
kernel.numba_ready()
t1 = time.perf_counter()
kernel.warm_up()
t2 = time.perf_counter()
from sim.analysis import fastloop
t3 = time.perf_counter()
fastloop.warm_up()
t4 = time.perf_counter()
from sim.tilt import plant as tilt_plant
t5 = time.perf_counter()
tilt_plant.warm_up()
t6 = time.perf_counter()
print(json.dumps({"numba_import": t1 - t0, "plant": t2 - t1, "loop": t4 - t3, "tilt": t6 - t5,
                  "backend": kernel.backend()}))
"""


def _probe(cache: str) -> dict:
    env = dict(os.environ, XDG_CACHE_HOME=cache)
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "data" / "raw" / "aliv3_2013"))
    ap.add_argument("--no-run", action="store_true", help="only the kernels, not the first pipeline run")
    a = ap.parse_args()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numpy"], check=True)
    base = time.perf_counter() - t0
    print(f"baseline python -c 'import numpy': {base:.3f} s")
    rc = 0
    with tempfile.TemporaryDirectory() as cache:
        c = _probe(cache)
        print(f"compile into an empty cache: plant {c['plant']:.2f} s, closed loop {c['loop']:.2f} s, "
              f"tilt-rotor plant {c['tilt']:.2f} s (numba import {c['numba_import']:.2f} s; backend {c['backend']})")
        w = _probe(cache)
        print(f"load from the cache:         plant {w['plant']:.2f} s, closed loop {w['loop']:.2f} s, "
              f"tilt-rotor plant {w['tilt']:.2f} s")
    if not a.no_run:
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
            env = dict(os.environ, XDG_CACHE_HOME=cache)
            env.pop("NUMBA_CACHE_DIR", None)
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "pipeline.py", "run", "--campaign", a.campaign, "--out", out],
                               cwd=ROOT, env=env, capture_output=True, text=True)
            t = time.perf_counter() - t0
            ok = r.returncode == 0 and t <= FIRST_RUN_TARGET_S
            rc = 0 if ok else 1
            print(f"first run (empty numba cache, cold outputs): {t:.2f} s = {t / base:.0f} x baseline, exit "
                  f"{r.returncode}; target <= {FIRST_RUN_TARGET_S:g} s: {'PASS' if ok else 'FAIL'}")
            if r.returncode:
                print(r.stderr[-2000:])
    return rc


if __name__ == "__main__":
    sys.exit(main())
