#!/usr/bin/env python3
"""Benchmark: the CPU seconds of every figure of a run, sorted (a script, not a test).

1. Runs every stage of the campaign once in this process (``--jobs 1``, into a fresh folder),
   recording each call of a figure function (``fig_*`` and the few listed in
   :data:`FIGURE_MODULES`, ``StatesFigure.png``) with its arguments.
2. Replays those calls in run order ``--passes`` times, each pass twice in turn: with matplotlib's
   own Agg canvas ("plain", the text caches of ``sim.util.png_bytes`` off) and with the project's
   (``sim.util._text_canvas``, caches emptied at the start of the pass, as in a fresh worker).
   A figure's time is its build (the figure function) plus its render (``png_bytes``: draw and
   PNG encode) [CPU-s]; the minimum over the passes is printed, both variants measured on the
   same machine state.  The baseline is a reference figure drawn by matplotlib alone.
Usage: python benchmarks/bench_figures.py [--campaign DIR] [--top N] [--passes N]
"""

from __future__ import annotations

import argparse
import gc
import importlib
import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: modules whose figure functions are recorded: every ``fig_*`` and the names listed
FIGURE_MODULES = {"sim.stages.figures": (), "sim.stages.tilt": ("_figure",),
                  "aliv3_ident.identify.figures_motors": (), "aliv3_ident.identify.figures_noise": ("noise_figures",),
                  "aliv3_ident.identify.figures_propellers": (), "aliv3_ident.identify.figures_holdout": (),
                  "aliv3_ident.identify.inertia": ("_bar_figure", "_trace_figure")}


class Recorder:
    """The figure calls of a run in order: ``[func, args, kwargs, [figure or PNG ids], [names]]``."""

    def __init__(self):
        self.calls: list = []
        self.depth = 0
        self.png_of: dict[int, int] = {}        # id(PNG bytes) -> id(Figure)

    def figure_function(self, f):
        """``f`` recorded (outermost calls only) with the figures it returns."""
        def recorded(*a, **k):
            self.depth += 1
            try:
                out = f(*a, **k)
            finally:
                self.depth -= 1
            if self.depth == 0:
                figs = out.values() if isinstance(out, dict) else [out]
                self.calls.append([f, a, k, [id(x) for x in figs], [None] * len(figs)])
            return out
        return recorded

    def png_bytes(self, f):
        """``sim.util.png_bytes`` ``f``; remembers which figure each PNG shows."""
        def render(fig, *a, **k):
            b = f(fig, *a, **k)
            self.png_of[id(b)] = id(fig)
            return b
        return render

    def name(self, fig_or_png_id: int, name: str) -> None:
        """The saved file ``name`` shows the figure (or PNG) ``fig_or_png_id``."""
        fid = self.png_of.get(fig_or_png_id, fig_or_png_id)
        for c in self.calls:
            for i, x in enumerate(c[3]):
                if x in (fid, fig_or_png_id) and c[4][i] is None:
                    c[4][i] = name
                    return


def _replace(old, new) -> None:
    """Every module attribute of ``aliv3_ident`` and ``sim`` that is ``old`` becomes ``new``."""
    for name, mod in list(sys.modules.items()):
        if mod is None or name.split(".")[0] not in ("aliv3_ident", "sim"):
            continue
        for attr, v in list(vars(mod).items()):
            if v is old:
                setattr(mod, attr, new)


def instrument(rec: Recorder) -> None:
    """Record the figure functions and the PNG writer (in every module that imported them)."""
    import aliv3_ident.pipeline.graph  # noqa: F401 - imports the stage modules
    import sim.util
    from sim.stages.figures import StatesFigure

    for m in ("sim.stages.chapter4", "sim.stages.realistic", "sim.stages.montecarlo", *FIGURE_MODULES):
        importlib.import_module(m)
    for mod, extra in FIGURE_MODULES.items():
        mod = sys.modules[mod]
        for attr, v in list(vars(mod).items()):
            if callable(v) and getattr(v, "__module__", None) == mod.__name__ and not isinstance(v, type) \
                    and (attr.startswith("fig_") or attr in extra):
                _replace(v, rec.figure_function(v))
    StatesFigure.png = rec.figure_function(StatesFigure.png)
    _replace(sim.util.png_bytes, rec.png_bytes(sim.util.png_bytes))


def reference_figure() -> float:
    """CPU seconds [s] to build and render one axes with a 1000-point line with plain matplotlib
    (``savefig``; none of the project's figure code: the baseline)."""
    import numpy as np
    from matplotlib.figure import Figure

    t0 = time.process_time()
    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    x = np.linspace(0.0, 10.0, 1000)
    ax.plot(x, np.sin(x), label="sin")
    ax.set_xlabel("t [s]")
    ax.legend()
    fig.savefig(io.BytesIO(), format="png", dpi=110)
    return time.process_time() - t0


def replay(calls: list, plain: bool) -> dict:
    """CPU seconds [s] per figure name of one pass over ``calls`` (build + render), with the plain
    canvas or the project's (its caches emptied first)."""
    import sim.util
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from sim.stages.figures import StatesFigure

    sim.util._TEXT_CANVAS = FigureCanvasAgg if plain else None
    gc.collect()
    out, states = {}, {}
    for f, a, k, _, names in calls:
        t0 = time.process_time()
        if getattr(f, "__name__", "") == "png":                      # StatesFigure.png(self, res, title)
            sf = states.setdefault(id(a[0]), StatesFigure(a[0].fig._rotor_ids))
            f(sf, *a[1:], **k)
        else:
            figs = f(*a, **k)
            for fig in (figs.values() if isinstance(figs, dict) else [figs]):
                sim.util.png_bytes(fig)
        dt = (time.process_time() - t0) / len(names)    # noise_figures: its figures share the call
        for n in names:
            if n is not None:
                out[n] = dt
    sim.util._TEXT_CANVAS = None
    return out


def main() -> int:
    """Run the campaign in this process, replay its figures; print each figure's CPU seconds."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "data" / "raw" / "aliv3_2013"))
    ap.add_argument("--top", type=int, default=0, help="print only the N most expensive figures (0: all)")
    ap.add_argument("--passes", type=int, default=3, help="replays per variant (the minimum is printed)")
    a = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    from aliv3_ident.ingest.campaign import load_campaign
    from aliv3_ident.pipeline import runner as runner_mod
    from aliv3_ident.pipeline.graph import STAGES
    from sim.stages.figures import StatesFigure

    rec = Recorder()
    instrument(rec)
    init = StatesFigure.__init__

    def init_keeping_ids(self, rotor_ids=("1", "2", "3", "4")):
        init(self, rotor_ids)
        self.fig._rotor_ids = tuple(rotor_ids)
    StatesFigure.__init__ = init_keeping_ids

    compute = runner_mod.compute

    def named_compute(name, func, inp):
        res = compute(name, func, inp)
        for k, b in res.figures.items():
            rec.name(id(b), f"{name}_{k}.png")
        return res

    runner_mod.compute = named_compute
    out = Path(tempfile.mkdtemp(prefix="aliv3-figures-")) / "out"
    runner = runner_mod.Runner(load_campaign(a.campaign), out, STAGES, force=True, echo=lambda *_a, **_k: None,
                               jobs=1)
    t0 = time.process_time()
    runner.run()
    total = time.process_time() - t0

    reference_figure()                        # imports and font cache out of the baseline
    base = statistics.median(reference_figure() for _ in range(5))
    plain, cached = [], []
    for _ in range(a.passes):
        plain.append(replay(rec.calls, plain=True))
        cached.append(replay(rec.calls, plain=False))
    names = sorted(plain[0], key=lambda n: -min(p[n] for p in plain))
    p = {n: min(x[n] for x in plain) for n in names}
    c = {n: min(x[n] for x in cached) for n in names}
    sp, sc = sum(p.values()), sum(c.values())
    print(f"baseline: reference figure (matplotlib alone) {base:6.3f} CPU-s (median of 5)")
    print(f"the run: {total:6.2f} CPU-s in this process; figures saved: {len(list((out / 'figures').glob('*.png')))}")
    print(f"{len(names)} figures replayed (min of {a.passes} passes): plain canvas {sp:6.2f} CPU-s "
          f"({sp / base:.0f} x baseline), text-cached canvas {sc:6.2f} CPU-s ({sc / base:.0f} x baseline; "
          f"{100 * (1 - sc / sp):.0f} % less)")
    print(f"  {'figure':<48} {'plain':>7} {'cached':>7}  [CPU-s, build + render]")
    for n in names[:a.top or None]:
        print(f"  {n:<48} {p[n]:7.3f} {c[n]:7.3f}")
    print(f"figures in {out / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
