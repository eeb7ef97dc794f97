#!/usr/bin/env python3
"""Benchmark (not a test) of the Monte Carlo's closed loop (EKF + high-pass W + 50 Hz LQR, RK4 plant).

1. Kernel target: 1000 vehicles x 10 s with the EKF in the compiled closed loop
   (``sim.analysis.fastloop``), kernel time <= 1 s on 2 threads (2 cores); timed at the Monte Carlo's
   plant rate (200 Hz) and at the thesis's 500 Hz, on 1 and 2 threads, with the time of a bare
   ``python -c "import numpy"`` start-up measured in the same run as the load gauge.
2. The pipeline's chunk (``run_chunk``: both controllers, all set-up and metrics) for the same vehicles,
   next to the same vehicles flown one at a time (``--single`` of them, scaled).
3. The pipeline's path: ``montecarlo_stage`` with both controllers and tests, ``--stage-n`` vehicles,
   serial and with ``--stage-workers`` processes (speed-up printed, results checked identical).

Usage: python benchmarks/bench_montecarlo.py [--params PATH] [-n 1000] [--duration 10] [--single 20]
       [--workers 2] [--stage-n 200] [--stage-workers 2] [--skip-batch]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
TARGET_S = 10.0
KERNEL_TARGET_S = 1.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default=str(ROOT / "tests" / "fixtures" / "params_thesis.yaml"))
    ap.add_argument("-n", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--single", type=int, default=20, help="single-vehicle runs timed (scaled to n)")
    ap.add_argument("--workers", type=int, default=0, help="also time the batch split over N processes")
    ap.add_argument("--stage-n", type=int, default=200, help="vehicles of the pipeline's Monte Carlo (0: skip)")
    ap.add_argument("--stage-workers", type=int, default=2, help="worker processes of the parallel stage run")
    ap.add_argument("--skip-batch", action="store_true", help="only the pipeline's stage (serial vs workers)")
    a = ap.parse_args()
    if a.skip_batch:
        return stage_bench(a)

    from sim.stages.montecarlo import _split_settings, draw_vehicles, run_chunk
    from sim.plant.params import load_params
    from sim.stages.realistic import design_realistic

    import yaml

    tree = yaml.safe_load(open(a.params, encoding="utf-8"))
    nominal = load_params(a.params)
    mc, loop = _split_settings({"tests": ["hover"], "duration_s": a.duration, "stats_from_s": 1.0})
    design = design_realistic(nominal, loop["Q_lqr"], loop["R_lqr"])
    d = {"K": design["K"], "u0": design["u0"]}
    t0 = time.perf_counter()
    vehicles, devs, seeds, _ = draw_vehicles(nominal, tree, a.n, 0)
    t_draw = time.perf_counter() - t0

    def payload(i, j):
        return {"vehicles": vehicles[i:j], "seeds": seeds[i:j], "design": d, "nominal": nominal, "loop": loop,
                "mc": mc, "index": i}

    kernel_ok = kernel_bench(nominal, design, vehicles, seeds, loop, a.duration)
    run_chunk(payload(0, 2))  # warm-up (imports, caches)
    t0 = time.perf_counter()
    out = run_chunk(payload(0, a.n))
    t_batch = time.perf_counter() - t0
    ok = sum(1 for m in out if not m["thesis_lqr"]["diverged"])   # one dict per controller flown
    k = max(1, min(a.single, a.n))
    t0 = time.perf_counter()
    for i in range(k):
        run_chunk(payload(i, i + 1))
    t_single = (time.perf_counter() - t0) / k
    print(f"draw {a.n} parameter sets:                {t_draw:7.2f} s")
    print(f"batch  {a.n} vehicles x {a.duration:g} s (EKF, 1 process): {t_batch:7.2f} s   target <= {TARGET_S:g} s "
          f"-> {'OK' if t_batch <= TARGET_S else 'SLOWER THAN TARGET'}  ({ok} stable)")
    print(f"single vehicle x {a.duration:g} s (mean of {k}):       {t_single:7.3f} s")
    print(f"{a.n} single runs (scaled):                 {t_single * a.n:7.1f} s   ratio single/batch = "
          f"{t_single * a.n / t_batch:5.1f}x")
    if a.workers and a.workers > 1:
        from sim.stages.mc_execution import _execute

        half = (a.n + a.workers - 1) // a.workers
        pls = [payload(i, min(a.n, i + half)) for i in range(0, a.n, half)]
        t0 = time.perf_counter()
        _execute(pls, a.workers, None, False)
        t_w = time.perf_counter() - t0
        print(f"batch split over {a.workers} processes (incl. start-up): {t_w:7.2f} s")
    rc = stage_bench(a)
    return rc or (0 if t_batch <= TARGET_S and kernel_ok else 1)


def kernel_bench(nominal, design, vehicles, seeds, loop, duration) -> bool:
    """Time ``fastloop.fly`` (the kernel alone) for the vehicles with the thesis LQR; True if the target holds."""
    import subprocess

    import numpy as np

    from sim.analysis import closedloop as cl
    from sim.analysis import fastloop

    t0 = time.perf_counter()
    print(f"compiled closed loop: {fastloop.warm_up()} (compile or cache load {time.perf_counter() - t0:.2f} s)")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numpy"], check=True)
    print(f"baseline python -c 'import numpy': {time.perf_counter() - t0:.3f} s")
    fly, spent = fastloop.fly, {}

    def timed(batch, spec, **kw):
        t1 = time.perf_counter()
        out = fly(batch, spec, **kw)
        spent["s"] = time.perf_counter() - t1
        return out
    n = len(vehicles)
    rows = [{"variant": loop["ekf_variant"], "w": loop["w_input"], "z": loop["height"]}] * n
    ok = True
    fastloop.fly = timed
    try:
        for rate in (float(loop["plant_rate_hz"]), 500.0):
            for th in (1, 2):
                ss = [np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key) for q in seeds]
                sim, _ = cl.run_loops(vehicles, design, [cl.X0_TEST1] * n, duration, ss, rows,
                                      dict(loop, plant_rate_hz=rate), design_vehicle=nominal, keep_meas=False,
                                      threads=th)
                steps = n * duration * rate
                line = (f"kernel {n} vehicles x {duration:g} s, EKF, plant {rate:.0f} Hz, {th} thread(s): "
                        f"{spent['s']:6.3f} s ({spent['s'] / steps * 1e9:.0f} ns per vehicle-step)")
                if th == 2 and rate == float(loop["plant_rate_hz"]):
                    good = spent["s"] <= KERNEL_TARGET_S
                    ok = ok and good
                    line += f"   target <= {KERNEL_TARGET_S:g} s: {'PASS' if good else 'FAIL'}"
                print(line)
    finally:
        fastloop.fly = fly
    return ok


def stage_bench(a) -> int:
    """The pipeline's ``montecarlo_stage`` (both controllers and tests), serial vs ``--stage-workers``."""
    if a.stage_n <= 0:
        return 0
    import yaml

    from sim.stages.montecarlo import montecarlo_stage
    from sim.plant.params import load_params

    tree = yaml.safe_load(open(a.params, encoding="utf-8"))
    nominal = load_params(a.params)
    times, res = {}, {}
    for w in (None, a.stage_workers):
        t0 = time.perf_counter()
        r = montecarlo_stage(nominal, tree, n=a.stage_n, workers=w, settings={"progress": False})
        times[w] = time.perf_counter() - t0
        res[w] = r
    R = res[None]["results"]["montecarlo"]
    same = all(res[None]["tables"][k].equals(res[a.stage_workers]["tables"][k]) for k in res[None]["tables"]
               if k != "sensitivity") and R["controllers"] == res[a.stage_workers]["results"]["montecarlo"]["controllers"]
    ctrl = ", ".join(f"{c} {e['n_success']}/{e['n']}" for c, e in R["controllers"].items())
    print(f"stage montecarlo n={a.stage_n} ({len(R['controllers'])} controllers x {len(R['tests'])} tests), serial: "
          f"{times[None]:7.2f} s ({times[None] / a.stage_n * 1e3:.1f} ms/vehicle)   [{ctrl}]")
    print(f"stage montecarlo n={a.stage_n}, workers={a.stage_workers} (incl. start-up): "
          f"{times[a.stage_workers]:7.2f} s   speed-up {times[None] / times[a.stage_workers]:4.2f}x   "
          f"results identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
