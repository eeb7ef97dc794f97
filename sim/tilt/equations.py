"""The tilt-rotor's equations, written once: rotor wrench with tilted rotors, motor and servo
dynamics, the RK4 step (the model of :mod:`sim.tilt.model`; thesis 2.2.1, 2.3.2, 5.2).

As :mod:`sim.plant.equations`, every function is written on indexed components with numpy's
ufuncs, so the same source runs compiled by numba (:mod:`sim.tilt._compiled`: the scenario loop's
plant sub-steps), on numpy rows and on complex arrays (the batched model and its complex-step
linearisation, :class:`sim.tilt.model.TiltModel`), and on plain floats (the fallback without numba).

Constants (:func:`sim.tilt.model.tilt_constants`): ``pos`` (N, 3) rotor positions [m], ``ys`` (N,)
yaw sign times K_Q [N m s^2], ``KT`` [N s^2], ``hub`` (3,) hub offset [m], ``slot`` (N,) index k of
the tilted rotor's angle pair ``a[2k], a[2k+1]`` (-1: not tilted), ``reaction`` (the reaction torque
tilts with the rotor), ``sgn`` (+1; -1 flips the tilt angles: a deliberately wrong model for tests).

The scenario state is ``y = [x (12), w (N), a (4)]``: rigid body, rotor speeds [rad/s], servo
outputs [rad]; inputs are the commanded rotor speeds ``wc`` (N) and tilts ``ac`` (4).
"""
from __future__ import annotations

import numpy as np

from sim.plant.equations import rigid_body

__all__ = ["tilt_wrench", "tilt_deriv", "tilt_rk4_step"]


def tilt_wrench(w, a, pos, ys, KT, hub, slot, reaction, sgn, out):
    """Body force and moment out[0:6] = [Fx, Fy, Fz, Mx, My, Mz] [N, N m] of the N rotors, tilt included.

    Rotor i pushes ``T_i d_i`` (``T_i = K_T w_i^2``, thrust axis ``d_i = R_y(theta) R_x(phi) [0, 0, -1]``)
    at its hub ``r_i = p_i + R_i h`` and twists by ``-s_i Q_i d_i`` (``Q_i = K_Q w_i^2``).

    Parameters
    ----------
    w : indexable (N)
        Rotor speeds [rad/s].
    a : indexable (4)
        [theta, phi] of the tilted rotors [rad].
    pos, ys, KT, hub, slot, reaction, sgn
        The constants (module docstring).
    out : indexable (6)
        Output.
    """
    for k in range(6):
        out[k] = 0.0
    for i in range(len(ys)):
        Ti = KT * w[i] * w[i]
        Qi = ys[i] * w[i] * w[i]                      # s_i Q_i
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        k = slot[i]
        if k >= 0:
            th = sgn * a[2 * k]
            ph = sgn * a[2 * k + 1]
            st, ct, sf, cf = np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
            d0, d1, d2 = -st * cf, sf, -ct * cf
            # hub r = p + R h with R = Ry(th) Rx(ph)
            r0 = px + ct * hub[0] + st * sf * hub[1] + st * cf * hub[2]
            r1 = py + cf * hub[1] - sf * hub[2]
            r2 = pz - st * hub[0] + ct * sf * hub[1] + ct * cf * hub[2]
            if reaction:
                q0, q1, q2 = d0, d1, d2
            else:
                q0, q1, q2 = 0.0, 0.0, -1.0
        else:
            d0, d1, d2 = 0.0, 0.0, -1.0
            r0, r1, r2 = px, py, pz
            q0, q1, q2 = d0, d1, d2
        f0, f1, f2 = Ti * d0, Ti * d1, Ti * d2
        out[0] = out[0] + f0
        out[1] = out[1] + f1
        out[2] = out[2] + f2
        out[3] = out[3] + r1 * f2 - r2 * f1 - Qi * q0
        out[4] = out[4] + r2 * f0 - r0 * f2 - Qi * q1
        out[5] = out[5] + r0 * f1 - r1 * f0 - Qi * q2


def tilt_deriv(y, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, F, out):
    """Derivative out of the scenario state ``y = [x, w, a]`` (module docstring).

    The rotors follow ``tau dw/dt = wc - w`` (``tau <= 0``: they turn at ``y``'s speeds, held), the
    servos ``da/dt = (ac - a) / tau_s`` limited to +-``rate`` [rad/s].

    Parameters
    ----------
    y, wc, ac
        State (12 + N + 4), commanded rotor speeds [rad/s] (N), commanded tilts [rad] (4).
    pos, ys, KT, hub, slot, reaction, sgn
        The constants (module docstring).
    prm : indexable
        Rigid-body constants (:data:`sim.plant.equations.PRM_NAMES`).
    n : int
        Rotor count N.
    tau, tau_s, rate : float
        Motor time constant [s], servo time constant [s], servo rate limit [rad/s].
    F : indexable (6)
        Scratch space for the wrench.
    out : indexable (12 + N + 4)
        Output.
    """
    tilt_wrench(y[12:12 + n], y[12 + n:16 + n], pos, ys, KT, hub, slot, reaction, sgn, F)
    rigid_body(y, F, prm, out)
    for i in range(n):
        out[12 + i] = (wc[i] - y[12 + i]) / tau if tau > 0 else 0.0
    for k in range(4):
        out[12 + n + k] = max(-rate, min(rate, (ac[k] - y[12 + n + k]) / tau_s))


def tilt_rk4_step(y, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, h,
                  k1, k2, k3, k4, tmp, F):
    """One classical RK4 step of ``y`` (module docstring), in place, with ``wc`` and ``ac`` held.

    Parameters
    ----------
    y, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n
        As in :func:`tilt_deriv`.
    tau, tau_s : float
        Motor and servo time constants [s].
    rate : float
        Servo rate limit [rad/s].
    h : float
        Step [s].
    k1, k2, k3, k4, tmp : indexable (12 + N + 4)
        Scratch space (stage derivatives, stage state).
    F : indexable (6)
        Scratch space for the wrench.
    """
    ns = 16 + n
    if tau <= 0:
        for i in range(n):
            y[12 + i] = wc[i]
    tilt_deriv(y, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, F, k1)
    for k in range(ns):
        tmp[k] = y[k] + 0.5 * h * k1[k]
    tilt_deriv(tmp, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, F, k2)
    for k in range(ns):
        tmp[k] = y[k] + 0.5 * h * k2[k]
    tilt_deriv(tmp, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, F, k3)
    for k in range(ns):
        tmp[k] = y[k] + h * k3[k]
    tilt_deriv(tmp, wc, ac, pos, ys, KT, hub, slot, reaction, sgn, prm, n, tau, tau_s, rate, F, k4)
    for k in range(ns):
        y[k] = y[k] + h / 6 * (k1[k] + 2 * k2[k] + 2 * k3[k] + k4[k])
