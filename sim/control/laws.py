"""The control laws, written once on indexed components (thesis 4.1.3; the LQI of the Monte Carlo).

Only ``a[k]`` indexing and arithmetic, so the same source runs on numpy rows (the controller classes of
:mod:`sim.control.controllers` and :mod:`sim.control.lqr`, ``e[j]`` a row over the vehicles) and compiled
by numba on one vehicle (:mod:`sim.analysis.fastloop`): the same sums in the same order.
"""
from __future__ import annotations

import numpy as np

__all__ = ["state_feedback", "feedback_rows", "integrate_clamped"]


def feedback_rows(e, K, u0):
    """:func:`state_feedback` on numpy rows: PWM (N, n_out) [us].

    Parameters
    ----------
    e : array (N, n_in)
        Errors from the reference (state units).
    K : array (n_out, n_in) or (N, n_out, n_in)
        Gain [us per state unit], shared or one per row.
    u0 : array (n_out,) or (N, n_out)
        Trim [us].
    """
    u0 = np.asarray(u0, float)
    K = np.asarray(K, float)
    Kr = np.transpose(K, (1, 2, 0)) if K.ndim == 3 else K
    out = [None] * Kr.shape[0]
    state_feedback(e.T, Kr, u0.T if u0.ndim == 2 else u0, Kr.shape[0], Kr.shape[1], out)
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def state_feedback(e, K, u0, n_out, n_in, out):
    """out[i] = u0[i] - sum_j K[i, j] e[j] (summed in j order) [us].

    Parameters
    ----------
    e : array (n_in[, N])
        Error of the state from the reference (state units).
    K : array (n_out, n_in)
        Gain [us per state unit].
    u0 : array (n_out[, N])
        Trim [us].
    n_out, n_in : int
        Outputs (rotors) and inputs (error entries).
    out : array (n_out[, N])
        Written: PWM [us].
    """
    for i in range(n_out):
        acc = K[i, 0] * e[0]
        for j in range(1, n_in):
            acc = acc + K[i, j] * e[j]
        out[i] = u0[i] - acc


def integrate_clamped(xi, e, rows, Ts, xi_max, n):
    """xi[k] = clip(xi[k] + Ts e[rows[k]], -xi_max[k], xi_max[k]) for k < n, in place (anti-windup).

    Parameters
    ----------
    xi : array (n[, N])
        Integrals [state unit s], updated.
    e : array (>= max(rows) + 1[, N])
        Errors (state units).
    rows : sequence of int
        Entries of ``e`` integrated.
    Ts : float
        Controller period [s].
    xi_max : array (n,)
        Clamps [state unit s].
    n : int
        Number of integrals.
    """
    for k in range(n):
        lim = xi_max[k]
        xi[k] = np.minimum(np.maximum(xi[k] + Ts * e[rows[k]], -lim), lim)
