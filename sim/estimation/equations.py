"""The estimators' update equations, written once on indexed components (thesis 4.2.2-4.2.3).

As in :mod:`sim.plant.equations`, only ``a[k]`` indexing and arithmetic: the same source runs on numpy
rows (``a[k]`` one row over N vehicles: :class:`sim.estimation.ekf.AttitudeEKF`,
:class:`sim.estimation.ekf.HighPassVelocity`) and compiled by numba on one vehicle (the compiled closed
loop of :mod:`sim.analysis.fastloop`), so both give the same numbers operation for operation.
"""
from __future__ import annotations

__all__ = ["ekf_linear_step", "highpass_step"]


def ekf_linear_step(x, P, qd, rd, p, q, ax, ay, T, g, nu, S):
    """One step of the linear attitude EKF of Algorithm 4.1 on the accelerometer rows, in place.

    Time update X^- = X + T [p, q], P^- = P + Q_d (A = I); measurement update with
    C = [[0, -g], [g, 0]] and the explicit 2 x 2 inverse of S = C P^- C' + R_d (the gyro rows of Y
    have zero C and zero innovation, so they change nothing).

    Parameters
    ----------
    x : array (2[, N])
        [phi, theta] [rad], updated.
    P : array (4[, N])
        Covariance [P00, P01, P10, P11] [rad^2], updated (symmetrised).
    qd, rd : array (2[, N])
        Process noise per step [rad^2] and accelerometer noise per sample [(m/s^2)^2] (ax, ay).
    p, q : float or array (N,)
        Gyroscope rates [rad/s].
    ax, ay : float or array (N,)
        Accelerometer [m/s^2].
    T, g : float
        Period [s], gravity [m/s^2].
    nu, S : array (2[, N]) and (4[, N])
        Written: the innovation [ax, ay] [m/s^2] and its covariance [S00, S01, S10, S11].
    """
    xm0 = x[0] + T * p
    xm1 = x[1] + T * q
    pm00 = P[0] + qd[0]
    pm01 = P[1] + 0.0
    pm10 = P[2] + 0.0
    pm11 = P[3] + qd[1]
    # rows of C P^-: C = [[0, -g], [g, 0]]
    c00, c01 = -g * pm10, -g * pm11
    c10, c11 = g * pm00, g * pm01
    s00 = -g * c01 + rd[0]
    s01 = g * c00 + 0.0
    s10 = -g * c11 + 0.0
    s11 = g * c10 + rd[1]
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    k00, k01 = c00 * i00 + c10 * i10, c01 * i00 + c11 * i10     # gain column of ax
    k10, k11 = c00 * i01 + c10 * i11, c01 * i01 + c11 * i11     # gain column of ay
    nu0 = ax - (-g * xm1)
    nu1 = ay - g * xm0
    nu[0], nu[1] = nu0, nu1
    S[0], S[1], S[2], S[3] = s00, s01, s10, s11
    x[0] = xm0 + k00 * nu0 + k10 * nu1
    x[1] = xm1 + k01 * nu0 + k11 * nu1
    a00 = pm00 - k00 * c00 - k10 * c10
    a01 = pm01 - k00 * c01 - k10 * c11
    a10 = pm10 - k01 * c00 - k11 * c10
    a11 = pm11 - k01 * c01 - k11 * c11
    P[0] = 0.5 * (a00 + a00)
    P[1] = 0.5 * (a01 + a10)
    P[2] = 0.5 * (a10 + a01)
    P[3] = 0.5 * (a11 + a11)


def highpass_step(u, u_prev, y_prev, b0, b1, a1):
    """y_k = b0 u_k + b1 u_(k-1) - a1 y_(k-1) (the discrete H(s) = s / (tau s + 1))."""
    return b0 * u + b1 * u_prev - a1 * y_prev
