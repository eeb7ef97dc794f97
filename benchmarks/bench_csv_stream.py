#!/usr/bin/env python3
"""Benchmark (not a test): reading a large tidy CSV log in bounded memory and in time proportional to its size.

Writes a sensor log of ``--mb`` MB (time + 3 gyro + 3 accelerometer columns, 100 Hz), then in the same
run: the baseline ``wc -l`` on it, and the project's tidy-CSV reader in a fresh process (its wall time
and peak resident memory). Targets: >= 20 MB/s and <= 1 GB peak for a 190 MB file.

Usage: python benchmarks/bench_csv_stream.py [--mb 190] [--keep PATH]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB_S, TARGET_PEAK_MB = 20.0, 1024.0

READ = ("import resource, sys, time\n"
        "from pathlib import Path\n"
        "from aliv3_ident.ingest.readers.csv_tidy import read\n"
        "t = time.perf_counter(); df = read(Path(sys.argv[1])); dt = time.perf_counter() - t\n"
        "print(len(df), dt, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)\n")


def write_log(path: Path, mb: float) -> int:
    """A tidy CSV of about ``mb`` MB; returns its rows."""
    rng = np.random.default_rng(0)
    rows_per_block = 200_000
    n = 0
    with open(path, "w") as fh:
        fh.write("time [s],gyro x [rad/s],gyro y [rad/s],gyro z [rad/s],acc x [m/s^2],acc y [m/s^2],acc z [m/s^2]\n")
        while fh.tell() < mb * 1e6:
            t = (n + np.arange(rows_per_block)) * 0.01
            g = 0.01 * rng.standard_normal((rows_per_block, 3))
            a = np.array([0.0, 0.0, -9.81]) + 0.05 * rng.standard_normal((rows_per_block, 3))
            block = np.column_stack([t, g, a])
            np.savetxt(fh, block, fmt=["%.2f"] + ["%.6f"] * 6, delimiter=",")
            n += rows_per_block
    return n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=190.0)
    ap.add_argument("--keep", help="write the log here and keep it")
    a = ap.parse_args()
    d = tempfile.mkdtemp()
    path = Path(a.keep) if a.keep else Path(d) / "big.csv"
    n = write_log(path, a.mb)
    size_mb = path.stat().st_size / 1e6
    t0 = time.perf_counter()
    subprocess.run(["wc", "-l", str(path)], check=True, capture_output=True)
    t_wc = time.perf_counter() - t0
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", READ, str(path)], check=True, capture_output=True, text=True,
                         env=env).stdout.split()
    rows, t_read, peak = int(out[0]), float(out[1]), float(out[2])
    rate = size_mb / t_read
    print(f"log: {size_mb:.0f} MB, {n:,} rows")
    print(f"baseline wc -l:   {t_wc:.2f} s ({size_mb / t_wc:.0f} MB/s)")
    print(f"tidy CSV reader:  {t_read:.2f} s ({rate:.1f} MB/s, {t_read / t_wc:.0f} x wc -l), peak {peak:.0f} MB, "
          f"{rows:,} rows read")
    ok_rate, ok_mem = rate >= TARGET_MB_S, peak <= TARGET_PEAK_MB
    print(f"target >= {TARGET_MB_S:g} MB/s: {'PASS' if ok_rate else 'FAIL'}; "
          f"peak <= {TARGET_PEAK_MB:g} MB: {'PASS' if ok_mem else 'FAIL'}")
    if not a.keep:
        path.unlink()
    return 0 if ok_rate and ok_mem and rows == n else 1


if __name__ == "__main__":
    sys.exit(main())
