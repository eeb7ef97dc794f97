"""The numba kernel of :func:`sim.plant.kernel.advance` (imported only when numba is installed).

The equations are those of :mod:`sim.plant.equations`, registered with numba by :mod:`sim.plant._jitable`
(they stay plain Python functions for every other caller) and compiled into :func:`_advance`, one loop over
vehicles. The loop is serial: with numba's parallel loop a call cost ~1.6 ms of thread start-up on
this 2-core machine against ~20 us of work for a dozen vehicles and two steps (measured), and the
pipeline already runs stages in worker processes. Hand-written loops only here, because numpy's per-call overhead
(hundreds of ufunc calls per plant step) is what a simulation of one or a few vehicles pays otherwise.
"""
from __future__ import annotations

from numba import njit

from sim.plant import _jitable  # noqa: F401 - registers the equations with numba
from sim.plant import equations

_rk4_step = equations.rk4_step
_scratch = equations.rk4_scratch


@njit(cache=True)
def _advance(S, wc, E, prm, n_rot, lag, h, j0, j1, n_end, every_rec, rec):
    B, ns = S.shape
    for b in range(B):
        k1, k2, k3, k4, tmp, F = _scratch(ns)
        s = S[b]
        w = wc[b]
        Eb = E[b]
        pb = prm[b]
        for j in range(j0, j1):
            if j < n_end[b]:
                _rk4_step(s, w, Eb, pb, n_rot, lag, h, k1, k2, k3, k4, tmp, F)
            jn = j + 1
            if jn < j1 and jn % every_rec == 0:
                r = jn // every_rec
                for k in range(12):
                    rec[r, b, k] = s[k]
                for i in range(n_rot):
                    rec[r, b, 12 + i] = s[12 + i] if lag else w[i]


def build():
    """The compiled kernel (compiles on first use, from the disk cache afterwards)."""
    return _advance
