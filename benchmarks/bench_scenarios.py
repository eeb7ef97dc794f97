"""Speed of the ``scenarios`` stage (a script, not a test).

    python benchmarks/bench_scenarios.py [--params PATH] [--repeat 1] [--baseline-rev 0272584]

Times ``sim.stages.chapter4.scenarios_stage`` twice in the same process on the same vehicle:

- before: the scenarios flown one by one (nine single-vehicle ``simulate`` calls) with the
  simulator of revision ``--baseline-rev`` (``sim/plant/simulate.py`` and ``sim/analysis/scenarios.py`` read with
  ``git show``: per-step numpy controller and motor chain, a design per scenario);
- after: the current stage (one 'rows' batch of all scenarios, one design, no sensor simulation,
  at the current plant rate).

Figures and checks are built in both. Prints wall and CPU seconds [s], the speed-up, and whether
``results`` and ``checks`` are identical when the current stage runs at the baseline's plant rate.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import types
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.stages import chapter4  # noqa: E402
from sim.analysis import scenarios  # noqa: E402
from sim.plant.params import load_params  # noqa: E402


def _module(name: str, source: str) -> types.ModuleType:
    mod = types.ModuleType(name)
    sys.modules[name] = mod
    exec(compile(source, f"<{name}>", "exec"), mod.__dict__)  # noqa: S102 - our own git history
    return mod


def baseline_runner(rev: str):
    """``run_scenarios`` replacement flying each scenario alone with revision ``rev``'s simulator."""
    show = lambda p: subprocess.run(["git", "show", f"{rev}:{p}"], cwd=ROOT, check=True,  # noqa: E731
                                    capture_output=True, text=True).stdout
    old_sim = _module("_baseline_simulate", show("sim/plant/simulate.py"))
    old_scen = _module("_baseline_scenarios", show("sim/analysis/scenarios.py").replace(
        "from sim.plant.simulate import", "from _baseline_simulate import"))
    assert old_scen.simulate is old_sim.simulate

    def run(names, vehicle, seed=0, duration=None, **_):   # measure=...: the old stage always measured
        return {n: old_scen.run_scenario(n, vehicle, duration=duration, seed=seed) for n in names}
    run.plant_rate = old_scen.PLANT_RATE
    return run


def _timed(fn, repeat):
    best = None
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        w, c = time.perf_counter() - w, time.process_time() - c
        best = (w, c, out) if best is None or w < best[0] else best
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default=str(ROOT / "tests" / "fixtures" / "params_thesis.yaml"))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--baseline-rev", default="0272584")
    args = ap.parse_args(argv)
    veh = load_params(args.params)
    chapter4.linearize_stage(veh)  # imports and first-call costs outside the timings
    w1, c1, new = _timed(lambda: chapter4.scenarios_stage(veh, seed=0), args.repeat)
    try:
        run = baseline_runner(args.baseline_rev)
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        print(f"after : {w1:6.2f} s wall, {c1:6.2f} s CPU (no baseline: {exc})")
        return 0
    with mock.patch.object(scenarios, "run_scenarios", run):
        w0, c0, old = _timed(lambda: chapter4.scenarios_stage(veh, seed=0), args.repeat)
    with mock.patch.object(scenarios, "PLANT_RATE", run.plant_rate):
        same_rate = chapter4.scenarios_stage(veh, seed=0)
    same = all(json.dumps(old[k], sort_keys=True) == json.dumps(same_rate[k], sort_keys=True)
               for k in ("results", "checks"))
    print(f"before ({args.baseline_rev}, one simulate per scenario, {run.plant_rate:g} Hz): "
          f"{w0:6.2f} s wall, {c0:6.2f} s CPU")
    print(f"after  (one batch, 'rows' engine, {scenarios.PLANT_RATE:g} Hz)      : {w1:6.2f} s wall, {c1:6.2f} s CPU")
    print(f"speed-up: {w0 / w1:.1f}x wall, {c0 / c1:.1f}x CPU; results and checks identical at "
          f"{run.plant_rate:g} Hz: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
