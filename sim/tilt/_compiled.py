"""The numba kernel of :func:`sim.tilt.plant.advance` (imported only when numba is installed).

The equations are those of :mod:`sim.tilt.equations` (and the rigid body of
:mod:`sim.plant.equations`), registered with numba by :func:`sim.plant._jitable.register` (the
derivative inlined into the RK4 step): they stay the plain Python functions the batched model and
the fallback call.  One vehicle, ``n_sub`` RK4 steps per call (the
plant sub-steps of one 50 Hz control period): Python's per-operation cost is what these loops paid.
"""
from __future__ import annotations

from numba import njit

from sim.plant import equations
from sim.plant._jitable import register
from sim.tilt import equations as tilt_eq

register(tilt_eq, ("tilt_wrench", "tilt_deriv", "tilt_rk4_step"), inline=("tilt_deriv",))

_step = tilt_eq.tilt_rk4_step
_scratch = equations.rk4_scratch


@njit(cache=True, nogil=True)
def _advance(y, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, h, n_sub):
    k1, k2, k3, k4, tmp, F = _scratch(y.shape[0])
    for _ in range(n_sub):
        _step(y, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, h, k1, k2, k3, k4, tmp, F)


def build():
    """The compiled kernel (compiles on first use, from the disk cache afterwards)."""
    return _advance
