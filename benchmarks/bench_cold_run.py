#!/usr/bin/env python3
"""Benchmark: a cold ``python pipeline.py run`` (empty output folder, numba cache warm) <= 8 s and <= 55 x
the baseline, a warm one (nothing changed) <= 0.5 s.

Times, in subprocesses and in the same run: ``--cold`` pairs of three bare ``python -c "import numpy"``
start-ups (the baseline) followed at once by a cold run into a fresh folder, the stages' seconds
of the last cold run (read from manifest.json), and N warm runs (nothing changed).  Judged: the
median cold run, and its ratio to the median of every baseline start-up of the run (the pairs'
own ratios are printed too: on this shared machine the load changes within seconds, and a pair's
ratio swings with it).  The targets are for the 2-core
reference machine; the baseline says how loaded this machine is (compare ratios between machines,
not seconds).

The package's bytecode is reported: the README's set-up writes it (``python -m compileall``), as a
regular install does; where Python writes none (``PYTHONDONTWRITEBYTECODE=1``, as on the reference
machine) and none was written, every process of a run compiles each module it imports from source.
With ``--no-bytecode`` the same pairs are timed once more in a copy of the package without it
(after an untimed first run there, which compiles numba's cache for the copy's paths; nothing
written): information.  With ``--serial`` a cold run with
``--jobs 1`` (every stage in one process) is timed too: the gain of running stages side by side.
Usage: python benchmarks/bench_cold_run.py [--campaign DIR] [-n N] [--cold N] [--serial] [--no-bytecode]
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


def timed(cmd, cpu: bool = False, env=None, cwd=ROOT):
    """Wall seconds of one subprocess run (output discarded; a failure raises); with ``cpu``
    ``(wall, CPU seconds of the run and its worker processes)`` (less sensitive to the load)."""
    def spent():
        if resource is None:
            return float("nan")
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    c0, t0 = spent(), time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    return (wall, spent() - c0) if cpu else wall


def bytecode_state() -> tuple[int, int]:
    """``(fresh, total)``: how many of the package's modules (aliv3_ident, sim) have bytecode in
    ``__pycache__`` that matches their source (what the interpreter would load; never for the
    script run, pipeline.py)."""
    import importlib.util

    files = [*(ROOT / "aliv3_ident").rglob("*.py"), *(ROOT / "sim").rglob("*.py")]
    fresh = 0
    for f in files:
        pyc = Path(importlib.util.cache_from_source(str(f)))
        try:
            head = pyc.read_bytes()[:16]
        except OSError:
            continue
        st = f.stat()
        if (head[:4] == importlib.util.MAGIC_NUMBER and int.from_bytes(head[8:12], "little") == int(st.st_mtime)
                and int.from_bytes(head[12:16], "little") == st.st_size & 0xFFFFFFFF):
            fresh += 1
    return fresh, len(files)


def source_copy() -> Path:
    """A copy of the program (pipeline.py, aliv3_ident, sim) without bytecode, in a temporary folder."""
    import shutil

    dest = Path(tempfile.mkdtemp(prefix="aliv3-nobytecode-"))
    shutil.copy2(ROOT / "pipeline.py", dest)
    for pkg in ("aliv3_ident", "sim"):
        shutil.copytree(ROOT / pkg, dest / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def cold_pairs(run_in, k: int, env=None, cwd=ROOT) -> tuple[list, list, list, Path, list]:
    """``k`` pairs (three baseline start-ups, cold run): cold seconds, the pairs' ratios, CPU
    seconds, the last output folder, every baseline sample."""
    cold, ratio, cpu, out, base = [], [], [], None, []
    for _ in range(k):
        b = [timed([sys.executable, "-c", "import numpy"], env=env) for _ in range(3)]
        base += b
        out = Path(tempfile.mkdtemp(prefix="aliv3-cold-")) / "out"
        wall, c = timed(run_in(out), cpu=True, env=env, cwd=cwd)
        cold.append(wall)
        ratio.append(wall / statistics.median(b))
        cpu.append(c)
    return cold, ratio, cpu, out, base


def main() -> int:
    """Print the baseline, the cold runs with their stages, the warm runs and PASS/FAIL per target."""
    import os

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "data" / "raw" / "aliv3_2013"))
    ap.add_argument("-n", type=int, default=5, help="warm runs and baseline repetitions")
    ap.add_argument("--cold", type=int, default=3, help="pairs of (baseline, cold run)")
    ap.add_argument("--serial", action="store_true", help="also time a cold run with --jobs 1")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="also time the cold runs without the package's bytecode (information)")
    a = ap.parse_args()

    def run_in(folder, root=ROOT):
        return [sys.executable, str(root / "pipeline.py"), "run", "--campaign", a.campaign, "--out", str(folder), "-q"]

    fresh, total = bytecode_state()
    base = [timed([sys.executable, "-c", "import numpy"]) for _ in range(a.n)]
    cold, ratio, cpu, out, pair_base = cold_pairs(run_in, a.cold)
    stages = json.loads((out / "manifest.json").read_text())["stages"]
    warm = [timed(run_in(out)) for _ in range(a.n)]
    serial = timed(run_in(Path(tempfile.mkdtemp(prefix="aliv3-cold-serial-")) / "out") + ["--jobs", "1"]) \
        if a.serial else None
    nobc = None
    if a.no_bytecode:
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        copy = source_copy()
        timed(run_in(Path(tempfile.mkdtemp(prefix="aliv3-first-")) / "out", copy), env=env, cwd=copy)
        nobc = cold_pairs(lambda folder: run_in(folder, copy), a.cold, env=env, cwd=copy)
    b, w, c = (statistics.median(v) for v in (base + pair_base, warm, cold))
    x = c / b
    print(f"package bytecode: {fresh} of {total} modules fresh in __pycache__"
          + ("" if fresh == total else " (the README's set-up writes it: python -m compileall -q aliv3_ident sim)"))
    print(f"baseline: python + numpy start-up {b:7.3f} s (median of {len(base + pair_base)}, "
          f"{min(base + pair_base):.3f}-{max(base + pair_base):.3f} s)")
    print(f"cold run (median of {a.cold})          {c:7.2f} s   ({x:.0f} x the baseline; runs "
          + ", ".join(f"{v:.2f}" for v in cold) + f" s; each / the baseline just before it: "
          + ", ".join(f"{v:.0f}" for v in ratio) + f" x; {statistics.median(cpu):.1f} CPU-s in all processes)")
    for name, m in sorted(stages.items(), key=lambda kv: -float(kv[1].get("seconds", 0))):
        print(f"  {name:<28} {float(m.get('seconds', 0)):7.2f} s")
    if serial is not None:
        print(f"cold run, --jobs 1                {serial:7.2f} s   (side by side: {serial / c:.2f} x faster)")
    if nobc is not None:
        print(f"cold run, no bytecode (median)    {statistics.median(nobc[0]):7.2f} s   "
              f"({statistics.median(nobc[0]) / statistics.median(nobc[4]):.0f} x its pairs' baseline; "
              f"{statistics.median(nobc[2]):.1f} CPU-s; information)")
    print(f"warm run (median of {a.n})           {w:7.3f} s   ({w / b:.1f} x baseline)")
    ok_c, ok_w = c <= COLD_TARGET_S and x <= COLD_TARGET_X, w <= WARM_TARGET_S
    print(f"cold target <= {COLD_TARGET_S:g} s and <= {COLD_TARGET_X:g} x baseline: {'PASS' if ok_c else 'FAIL'}; "
          f"warm target <= {WARM_TARGET_S:g} s: {'PASS' if ok_w else 'FAIL'}")
    return 0 if ok_c and ok_w else 1


if __name__ == "__main__":
    sys.exit(main())
