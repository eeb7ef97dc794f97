"""The equations of motion, written once (thesis 2.3.3-2.3.4, 2.5, 2.6.3).

State: s = [U, V, W, P, Q, R, X, Y, Z, phi, theta, psi (, w_1 .. w_N)]: body velocity [m/s], body
rates [rad/s], NED position [m], ZYX Euler angles [rad], and with the first-order motor lag the N
rotor speeds [rad/s]. Input: commanded rotor speeds w_cmd [rad/s] (N).

Equations: 2.96 (velocity), 2.94 (rates), 2.89 (position kinematics, S^T V), 2.92 (Euler rates), the
rotor wrench [F; M] = E w^2 of :mod:`sim.plant.allocation`, linear body-axis drag (zero in the
thesis) and tau dw/dt = w_cmd - w.

Every function here is written on indexed components only (``s[k]``, ``E[k, i]``, ``prm[k]``) with
numpy's ufuncs, so the same source runs

- compiled by numba on one vehicle (``s`` (ns,), ``E`` (6, N), ``prm`` (NPRM,)): :mod:`sim.plant.kernel`;
- on numpy rows, all vehicles at once (``s`` (ns, B), ``E`` (6, N, B), ``prm`` (NPRM, B)): the
  fallback when numba is missing;
- on complex arrays: complex-step linearisation (:mod:`sim.control.linearize`).

``prm`` holds, in this order (:data:`PRM_NAMES`): 1/m [1/kg], g [m/s^2], Ixx, Iyy, Izz [kg m^2],
drag/m along x, y, z [1/s], 1/tau [1/s] (0 without the lag).
"""
from __future__ import annotations

import numpy as np

__all__ = ["PRM_NAMES", "NPRM", "rotor_wrench", "rigid_body", "deriv", "rk4_step", "rk4_scratch"]

PRM_NAMES = ("inv_m", "g", "Ixx", "Iyy", "Izz", "drag_x", "drag_y", "drag_z", "inv_tau")
NPRM = len(PRM_NAMES)


def rotor_wrench(w, E, n, F):
    """Body wrench F[0:6] = [Fx, Fy, Fz, Mx, My, Mz] [N, N m] = E @ w^2, written into ``F``.

    Parameters
    ----------
    w : array (N[, B])
        Rotor speeds [rad/s].
    E : array (6, N[, B])
        Effectiveness matrix (:mod:`sim.plant.allocation`).
    n : int
        Rotor count N.
    F : array (6[, B])
        Output.
    """
    for k in range(6):
        F[k] = E[k, 0] * (w[0] * w[0])
    for i in range(1, n):
        q = w[i] * w[i]
        for k in range(6):
            F[k] = F[k] + E[k, i] * q


def rigid_body(s, F, prm, out):
    """Derivatives out[0:12] of the rigid-body states s[0:12] under the body wrench F[0:6] (SI).

    Parameters
    ----------
    s : array (>= 12[, B])
        State (see the module docstring).
    F : array (6[, B])
        Body force [N] and moment [N m] of the rotors.
    prm : array (NPRM[, B])
        Vehicle constants (:data:`PRM_NAMES`).
    out : array (>= 12[, B])
        Written in place.
    """
    U, V, W, P, Q, R = s[0], s[1], s[2], s[3], s[4], s[5]
    ph, th, ps = s[9], s[10], s[11]
    inv_m, g, Ix, Iy, Iz = prm[0], prm[1], prm[2], prm[3], prm[4]
    sf, cf, st, ct, sp, cp = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th), np.sin(ps), np.cos(ps)
    gct = g * ct
    # eq. 2.96 (gravity S g^I, rotor force F / m, linear drag)
    out[0] = -g * st + R * V - Q * W + F[0] * inv_m - prm[5] * U
    out[1] = gct * sf + P * W - R * U + F[1] * inv_m - prm[6] * V
    out[2] = F[2] * inv_m + gct * cf + Q * U - P * V - prm[7] * W
    # eq. 2.94
    out[3] = (F[3] - (Iz - Iy) * Q * R) / Ix
    out[4] = (F[4] - (Ix - Iz) * P * R) / Iy
    out[5] = (F[5] - (Iy - Ix) * P * Q) / Iz
    # eq. 2.89: [X Y Z]' = S^T [U V W]'
    sfst, cfst = sf * st, cf * st
    out[6] = ct * cp * U + (-cf * sp + sfst * cp) * V + (sf * sp + cfst * cp) * W
    out[7] = ct * sp * U + (cf * cp + sfst * sp) * V + (-sf * cp + cfst * sp) * W
    out[8] = -st * U + sf * ct * V + cf * ct * W
    # eq. 2.92
    qs = Q * sf + R * cf
    out[9] = P + st / ct * qs
    out[10] = Q * cf - R * sf
    out[11] = qs / ct


def deriv(s, wc, E, prm, n, lag, F, out):
    """Full derivative out[0:ns] of the state with the commanded rotor speeds.

    Parameters
    ----------
    s : array (ns[, B])
        State: 12 rigid-body states, then with ``lag`` the N rotor speeds [rad/s].
    wc : array (N[, B])
        Commanded rotor speeds [rad/s].
    E, prm : array
        Effectiveness matrix (6, N[, B]) and constants (NPRM[, B]).
    n : int
        Rotor count N.
    lag : bool
        Rotor speeds are states (out[12:] = (wc - w) / tau); else the rotors turn at ``wc``.
    F : array (6[, B])
        The wrench: computed here with ``lag``; without it, it must already hold the wrench of ``wc``
        (:func:`rk4_step` computes it once per step, ``wc`` being held).
    out : array (ns[, B])
        Output.
    """
    if lag:
        rotor_wrench(s[12:12 + n], E, n, F)
    rigid_body(s, F, prm, out)
    if lag:
        it = prm[8]
        for i in range(n):
            out[12 + i] = (wc[i] - s[12 + i]) * it


def rk4_step(s, wc, E, prm, n, lag, h, k1, k2, k3, k4, tmp, F):
    """One classical RK4 step of the state ``s``, in place, with ``wc`` held over the step.

    Parameters
    ----------
    s, wc, E, prm, n, lag
        As in :func:`deriv`.
    h : float
        Step [s].
    k1, k2, k3, k4, tmp : array (ns[, B])
        Scratch arrays (stage derivatives, stage state).
    F : array (6[, B])
        Scratch space for the wrench.
    """
    ns = s.shape[0]
    h2 = 0.5 * h
    h6 = h / 6.0
    if not lag:
        rotor_wrench(wc, E, n, F)      # the same at every stage: the rotors turn at the held wc
    deriv(s, wc, E, prm, n, lag, F, k1)
    for k in range(ns):
        tmp[k] = s[k] + h2 * k1[k]
    deriv(tmp, wc, E, prm, n, lag, F, k2)
    for k in range(ns):
        tmp[k] = s[k] + h2 * k2[k]
    deriv(tmp, wc, E, prm, n, lag, F, k3)
    for k in range(ns):
        tmp[k] = s[k] + h * k3[k]
    deriv(tmp, wc, E, prm, n, lag, F, k4)
    for k in range(ns):
        s[k] = s[k] + h6 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])


def rk4_scratch(ns):
    """Scratch space of an RK4 step: ``k1, k2, k3, k4, tmp`` (ns,) and the wrench ``F`` (6,).

    Parameters
    ----------
    ns : int
        States.
    """
    return np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(6)
