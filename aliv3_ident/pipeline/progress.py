"""Progress of a run: a tqdm bar on a terminal, a line per 10 % otherwise.

Progress is counted in expected seconds: each stage weighs what it took last time in this
output folder (the manifest), else the graph's estimate (``StageDef.cost``).  A finished stage
counts whole; on a terminal a running stage counts for the time it has run, up to 95 % of its
weight, so the bar moves during long stages.  The lines written off a terminal count finished
stages only.  Nothing is shown for a run in which every stage is up to date.
"""

from __future__ import annotations

import sys
import threading
import time

__all__ = ["Progress"]


class Progress:
    """Progress of the stages of one run.

    Parameters
    ----------
    weights : dict
        Stage name -> expected seconds [s] (every stage of the run).
    echo : callable
        Where the runner's lines go; while the bar is shown they are written above it.
    enabled : bool
        False shows nothing (``--quiet``).
    stream : file, optional
        Where the bar or the 10 % lines go (default ``sys.stderr``).
    """

    def __init__(self, weights: dict, echo, enabled: bool = True, stream=None):
        self.weights = {k: max(float(v), 0.01) for k, v in weights.items()}
        self.total = sum(self.weights.values())
        self._echo = echo
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.done: dict[str, float] = {}
        self.running: dict[str, float] = {}
        self.bar = None
        self._t0 = None
        self._decile = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None

    # ------------------------------------------------------------ runner side
    def echo(self, msg: str) -> None:
        """Print a runner line (above the bar when one is shown).

        Parameters
        ----------
        msg : str
            The line.
        """
        if self.bar is not None:
            self.bar.write(msg, file=sys.stdout)
        else:
            self._echo(msg)

    def start(self, name: str) -> None:
        """Stage ``name`` started computing (the first call shows the bar).

        Parameters
        ----------
        name : str
            The stage.
        """
        with self._lock:
            if self._t0 is None:
                self._t0 = time.perf_counter()
                self._open()
            self.running[name] = time.perf_counter()

    def finish(self, name: str) -> None:
        """Stage ``name`` ended (ran, was skipped or found up to date).

        Parameters
        ----------
        name : str
            The stage.
        """
        with self._lock:
            self.running.pop(name, None)
            self.done[name] = self.weights.get(name, 0.0)
            self._show()

    def close(self) -> None:
        """Remove the bar (or write the last line) and stop refreshing."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    # ------------------------------------------------------------- internals
    def fraction(self, estimate: bool = True) -> float:
        """Share of the expected seconds done [-] (``estimate``: running stages count their time so far).

        Parameters
        ----------
        estimate : bool
            Count the running stages' elapsed time (capped at 95 % of their weight).
        """
        s = sum(self.done.values())
        if estimate:
            now = time.perf_counter()
            s += sum(min(now - t, 0.95 * self.weights.get(n, 0.0)) for n, t in self.running.items())
        return min(1.0, s / self.total) if self.total else 1.0

    def _open(self) -> None:
        if not self.enabled:
            return
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=1000, desc="stages", file=self.stream, leave=False,
                            bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed}{postfix}")
            self._thread = threading.Thread(target=self._tick, daemon=True)
            self._thread.start()

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            with self._lock:
                self._show()

    def _show(self) -> None:
        if not self.enabled or self._t0 is None:
            return
        if self.bar is not None:
            self.bar.n = int(1000 * self.fraction())
            self.bar.set_postfix_str(", ".join(sorted(self.running)), refresh=False)
            self.bar.refresh()
            return
        decile = int(10 * self.fraction(estimate=False) + 1e-9)
        if decile > self._decile:
            self._decile = decile
            elapsed = time.perf_counter() - self._t0
            print(f"progress {10 * decile:3d} %  ({len(self.done)} of {len(self.weights)} stages, "
                  f"{elapsed:.0f} s)", file=self.stream, flush=True)
