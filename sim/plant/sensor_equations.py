"""The sensor and motor-chain equations, written once on indexed components (thesis 2.4, 2.6.2-2.6.3).

Like :mod:`sim.plant.equations`, every function uses ``a[k]`` indexing and numpy ufuncs only, so the
same source runs compiled by numba on one vehicle (scalars, inside the compiled closed loop of
:mod:`sim.analysis.fastloop`) and on numpy rows (``a[k]`` a row over the vehicles, complex allowed:
:func:`sim.plant.sensors.measure`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["BARO_H0", "BARO_EXP", "N_MEAS", "measure_row", "motor_speed", "baro_pressure", "baro_altitude"]

BARO_H0 = 44330.0
BARO_EXP = 5.255
#: Entries written by :func:`measure_row`: gyro (3), accel (3), mag (3), baro_p, baro_z.
N_MEAS = 11


def baro_pressure(Z, p0):
    """Static pressure [Pa] at NED height ``Z`` [m] over sea-level pressure ``p0`` [Pa] (inverse of eq. 2.105).

    Parameters
    ----------
    Z : float or array
        NED height (negative up) [m].
    p0 : float or array
        Sea-level pressure [Pa].
    """
    return p0 * (1.0 + Z / BARO_H0) ** BARO_EXP


def baro_altitude(p, p0):
    """NED Z [m] from static pressure ``p`` [Pa], eq. 2.105: Z = -44330 (1 - (p/p0)^(1/5.255)).

    Parameters
    ----------
    p : float or array
        Static pressure [Pa].
    p0 : float or array
        Sea-level pressure [Pa].
    """
    return -BARO_H0 * (1.0 - (p / p0) ** (1.0 / BARO_EXP))


def measure_row(x, xd, rs, g, p0, specific, out):
    """Noise-free sensor outputs of state ``x`` with derivative ``xd`` into ``out[0:11]``.

    Parameters
    ----------
    x, xd : array (12[, B])
        State and its derivative (SI; dOmega/dt and dV/dt are read from ``xd``).
    rs : array (3[, B])
        Accelerometer position from the CG, body FRD [m].
    g, p0 : float or array (B,)
        Gravity [m/s^2], sea-level pressure [Pa].
    specific : float or array (B,)
        1.0 where the accelerometer reads the specific force (CG acceleration included), 0.0 for the
        thesis's gravity-only model (eq. 2.100).
    out : array (11[, B])
        gyro [rad/s] (3), accel [m/s^2] (3), mag [1] (3), baro_p [Pa], baro_z [m].
    """
    P, Q, R = x[3], x[4], x[5]
    dP, dQ, dR = xd[3], xd[4], xd[5]
    rx, ry, rz = rs[0], rs[1], rs[2]
    ph, th, ps = x[9], x[10], x[11]
    sf, cf, st, ct, sp, cp = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th), np.sin(ps), np.cos(ps)
    # tangential dOmega x r and centripetal Omega x (Omega x r)
    cx, cy, cz = Q * rz - R * ry, R * rx - P * rz, P * ry - Q * rx
    lx = dQ * rz - dR * ry + Q * cz - R * cy
    ly = dR * rx - dP * rz + R * cx - P * cz
    lz = dP * ry - dQ * rx + P * cy - Q * cx
    U, V, W = x[0], x[1], x[2]
    out[0] = P
    out[1] = Q
    out[2] = R
    out[3] = (-g * st - lx) - specific * (xd[0] + Q * W - R * V)
    out[4] = (g * ct * sf - ly) - specific * (xd[1] + R * U - P * W)
    out[5] = (g * ct * cf - lz) - specific * (xd[2] + P * V - Q * U)
    out[6] = ct * cp
    out[7] = cp * sf * st - cf * sp
    out[8] = cp * cf * st + sf * sp
    bp = baro_pressure(x[8], p0)
    out[9] = bp
    out[10] = baro_altitude(bp, p0)


def motor_speed(u, lo, hi, dz, q, slope, icpt, volt, saturation, dead_zone, quantizer):
    """Commanded rotor speed [rad/s] of one PWM command ``u`` [us] through the static motor chain.

    Saturation to [lo, hi], dead zone (below ``dz`` us the rotor does not turn), quantiser (round half
    up to a multiple of ``q`` us when q > 0), RPM/V line ``volt (slope u + icpt)`` clipped at 0.
    Scalars only (the numpy form is :func:`sim.plant.model.motor_command`).

    Parameters
    ----------
    u : float
        PWM command [us].
    lo, hi, dz, q : float
        PWM limits, dead zone and quantisation step [us].
    slope, icpt : float
        RPM/V line: speed per volt [rad/s/(V us)] and intercept [rad/s/V].
    volt : float
        Battery voltage [V].
    saturation, dead_zone, quantizer : bool
        Which elements of the chain act.
    """
    if saturation:
        u = min(max(u, lo), hi)
    if dead_zone and not (u >= dz):
        return 0.0
    if quantizer and q > 0:
        u = np.floor(u / q + 0.5) * q
    w = volt * (slope * u + icpt)
    return w if w > 0.0 else 0.0
