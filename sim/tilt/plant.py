"""The tilt-rotor plant stepped over one control period: compiled (:mod:`sim.tilt._compiled`) when
numba is there, else the same equations (:mod:`sim.tilt.equations`) on Python floats, with a warning.
"""
from __future__ import annotations

import numpy as np

from sim.plant import kernel
from sim.tilt.equations import tilt_rk4_step

__all__ = ["advance", "warm_up", "backend"]


def _build():
    from sim.tilt import _compiled

    return _compiled.build()


def _tiny_run(kern) -> None:
    """One step of a one-rotor vehicle with the argument types :func:`advance` passes."""
    prm = np.zeros(9)
    prm[:5] = (1.0, 9.81, 1.0, 1.0, 1.0)
    kern(np.zeros(17), np.zeros(1), np.zeros(4), np.zeros((1, 3)), np.zeros(1), 1.0, np.zeros(3),
         np.full(1, -1, np.int64), True, 1.0, prm, 1, 0.05, 0.1, 5.0, 1e-3, 1)


def _kernel():
    return kernel.load_kernel("tilt", _build, _tiny_run, "the tilt-rotor plant", "it runs on Python floats")


def warm_up() -> str:
    """Compile (or load from the disk cache) the kernel now; returns :func:`backend`."""
    _kernel()
    return backend()


def backend() -> str:
    """``'numba'`` or ``'python'``: which implementation :func:`advance` uses."""
    return "numba" if _kernel() is not None else "python"


def advance(y, wc, ac, c, prm, n: int, tau: float, tau_s: float, rate: float, h: float, n_sub: int) -> None:
    """``n_sub`` RK4 steps of ``h`` [s] of the scenario state ``y`` = [x (12), w (N), a (4)], in place,
    with the commanded rotor speeds ``wc`` [rad/s] and tilts ``ac`` [rad] held.

    Parameters
    ----------
    y : ndarray (16 + N,)
        State (updated in place).
    wc, ac : ndarray (N,), (4,)
        Commands.
    c : tuple
        :func:`sim.tilt.model.tilt_constants`.
    prm : ndarray (NPRM,)
        Rigid-body constants (:data:`sim.plant.equations.PRM_NAMES`).
    n : int
        Rotor count N.
    tau, tau_s, rate : float
        Motor time constant [s] (<= 0: no lag), servo time constant [s], servo rate limit [rad/s].
    h : float
        Step [s].
    n_sub : int
        Steps.
    """
    kern = _kernel()
    if kern is not None:
        kern(y, wc, ac, *c, prm, n, tau, tau_s, rate, h, n_sub)
        return
    s, w, a = y.tolist(), wc.tolist(), ac.tolist()
    scratch = [[0.0] * len(s) for _ in range(5)]
    F = [0.0] * 6
    p = prm.tolist()
    for _ in range(n_sub):
        tilt_rk4_step(s, w, a, *c, p, n, tau, tau_s, rate, h, *scratch, F)
    y[:] = s
