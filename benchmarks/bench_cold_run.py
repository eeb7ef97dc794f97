#!/usr/bin/env python3
"""Benchmark: a cold ``python pipeline.py run`` (empty output folder, numba cache warm) <= 8 s and <= 55 x
the baseline, a warm one (nothing changed) <= 0.5 s.

Times, in subprocesses and in the same run: a baseline (a bare ``python -c "import numpy"``
start-up), one cold run into a fresh folder, its per-stage seconds (read from manifest.json), and
N warm runs (nothing changed).  The targets are for the 2-core reference machine; the baseline
says how loaded this machine is (compare ratios between machines, not seconds).
With ``--serial`` a second cold run with ``--jobs 1`` (every stage in one process) is timed in the
same run, so the gain of running stages side by side is measured on the same machine state.
With ``--bytecode`` a third cold run is timed with Python's bytecode cache (written by an untimed
run first, into a temporary ``PYTHONPYCACHEPREFIX``), for machines that set
``PYTHONDONTWRITEBYTECODE=1``, where every process compiles the package's sources: information,
the targets are judged on the run as the environment has it.
Usage: python benchmarks/bench_cold_run.py [--campaign DIR] [-n N] [--serial] [--bytecode]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import resource
except ImportError:  # pragma: no cover - not Unix: no CPU times
    resource = None

ROOT = Path(__file__).resolve().parent.parent
COLD_TARGET_S = 8.0        #: with the numba cache warm (a first run that compiles: benchmarks/bench_compile.py)
COLD_TARGET_X = 55.0       #: the same target as a multiple of the baseline (machines differ)
WARM_TARGET_S = 0.5


def timed(cmd, cpu: bool = False, env=None):
    """Wall seconds of one subprocess run (output discarded; a failure raises); with ``cpu``
    ``(wall, CPU seconds of the run and its worker processes)`` (less sensitive to the load)."""
    def spent():
        if resource is None:
            return float("nan")
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    c0, t0 = spent(), time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    return (wall, spent() - c0) if cpu else wall


def main() -> int:
    """Print the baseline, the cold run with its stages, the warm runs and PASS/FAIL per target."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "data" / "raw" / "aliv3_2013"))
    ap.add_argument("-n", type=int, default=5, help="warm runs and baseline repetitions")
    ap.add_argument("--serial", action="store_true", help="also time a cold run with --jobs 1")
    ap.add_argument("--bytecode", action="store_true",
                    help="also time a cold run with Python's bytecode cache (information)")
    a = ap.parse_args()
    base = [timed([sys.executable, "-c", "import numpy"]) for _ in range(a.n)]
    out = Path(tempfile.mkdtemp(prefix="aliv3-cold-")) / "out"
    run = [sys.executable, str(ROOT / "pipeline.py"), "run", "--campaign", a.campaign, "--out", str(out), "-q"]
    cold, cold_cpu = timed(run, cpu=True)
    stages = json.loads((out / "manifest.json").read_text())["stages"]
    warm = [timed(run) for _ in range(a.n)]
    serial = None
    if a.serial:
        out1 = Path(tempfile.mkdtemp(prefix="aliv3-cold-serial-")) / "out"
        serial = timed([sys.executable, str(ROOT / "pipeline.py"), "run", "--campaign", a.campaign,
                        "--out", str(out1), "-q", "--jobs", "1"])
    byte = None
    if a.bytecode:
        import os

        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = tempfile.mkdtemp(prefix="aliv3-pyc-")
        folder = Path(tempfile.mkdtemp(prefix="aliv3-cold-bytecode-"))
        cmd = [sys.executable, str(ROOT / "pipeline.py"), "run", "--campaign", a.campaign, "-q", "--out"]
        timed(cmd + [str(folder / "first")], env=env)            # writes the bytecode
        byte = timed(cmd + [str(folder / "out")], cpu=True, env=env)
    b, w = statistics.median(base), statistics.median(warm)
    print(f"baseline: python + numpy start-up {b:7.3f} s (median of {a.n})")
    print(f"cold run                          {cold:7.2f} s   ({cold / b:.0f} x baseline; "
          f"{cold_cpu:.1f} CPU-s in all processes)")
    for name, m in sorted(stages.items(), key=lambda kv: -float(kv[1].get("seconds", 0))):
        print(f"  {name:<28} {float(m.get('seconds', 0)):7.2f} s")
    if serial is not None:
        print(f"cold run, --jobs 1                {serial:7.2f} s   (side by side: {serial / cold:.2f} x faster)")
    if byte is not None:
        print(f"cold run, bytecode cached         {byte[0]:7.2f} s   ({byte[0] / b:.0f} x baseline; "
              f"{byte[1]:.1f} CPU-s; information: the targets use the run above)")
    print(f"warm run (median of {a.n})           {w:7.3f} s   ({w / b:.1f} x baseline)")
    ok_c, ok_w = cold <= COLD_TARGET_S and cold / b <= COLD_TARGET_X, w <= WARM_TARGET_S
    print(f"cold target <= {COLD_TARGET_S:g} s and <= {COLD_TARGET_X:g} x baseline: {'PASS' if ok_c else 'FAIL'}; "
          f"warm target <= {WARM_TARGET_S:g} s: {'PASS' if ok_w else 'FAIL'}")
    return 0 if ok_c and ok_w else 1


if __name__ == "__main__":
    sys.exit(main())
