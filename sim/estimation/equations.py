"""The estimators' update equations, written once on indexed components (thesis 4.2.2-4.2.3).

As in :mod:`sim.plant.equations`, only ``a[k]`` indexing and arithmetic: the same source runs on numpy
rows (``a[k]`` one row over N vehicles: :class:`sim.estimation.ekf.AttitudeEKF`,
:class:`sim.estimation.ekf.HighPassVelocity`) and compiled by numba on one vehicle (the compiled closed
loop of :mod:`sim.analysis.fastloop`), so both give the same numbers operation for operation.
"""
from __future__ import annotations

__all__ = ["ekf_linear_step", "highpass_step", "height_kf_step"]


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
    """y_k = b0 u_k + b1 u_(k-1) - a1 y_(k-1) (the discrete H(s) = s / (tau s + 1)).

    Parameters
    ----------
    u, u_prev : float or array (N,)
        Input now and one sample before [m].
    y_prev : float or array (N,)
        Output one sample before [m/s].
    b0, b1 : float
        Numerator [1/s].
    a1 : float
        Denominator [1].
    """
    return b0 * u + b1 * u_prev - a1 * y_prev


def height_kf_step(x, P, sz2, sa2, bq, T, z, a):
    """One predict (vertical acceleration ``a``) + update (barometric height ``z``) of the height filter.

    States [Z, W, b_a] [m, m/s, m/s^2]; A = [[1, T, -T^2/2], [0, 1, -T], [0, 0, 1]],
    Q_d = G G' sa2 + diag(0, 0, bq) with G = [T^2/2, T, 0]', measurement Z (variance sz2). In place.

    Parameters
    ----------
    x : array (3[, N])
        State, updated.
    P : array (9[, N])
        Covariance, row-major, updated (symmetrised).
    sz2, sa2 : float or array (N,)
        Barometric-height variance [m^2] and vertical-acceleration variance [(m/s^2)^2] per sample.
    bq : float
        Bias random-walk variance per step [(m/s^2)^2].
    T : float
        Period [s].
    z, a : float or array (N,)
        Barometric height [m] and vertical acceleration (NED, down positive) [m/s^2].
    """
    hT2 = 0.5 * T * T
    ab = a - x[2]
    xm0 = x[0] + T * x[1] + hT2 * ab
    xm1 = x[1] + T * ab
    xm2 = x[2]
    # A P (rows of A: [1, T, -T^2/2], [0, 1, -T], [0, 0, 1])
    ap00 = P[0] + T * P[3] - hT2 * P[6]
    ap01 = P[1] + T * P[4] - hT2 * P[7]
    ap02 = P[2] + T * P[5] - hT2 * P[8]
    ap10 = P[3] - T * P[6]
    ap11 = P[4] - T * P[7]
    ap12 = P[5] - T * P[8]
    ap20, ap21, ap22 = P[6], P[7], P[8]
    # (A P) A' + Q, with Q = G G' sa2 + diag(0, 0, bq)
    g0, g1 = hT2 * hT2 * sa2, T * T * sa2
    g01 = hT2 * T * sa2
    m00 = ap00 + T * ap01 - hT2 * ap02 + g0
    m01 = ap01 - T * ap02 + g01
    m02 = ap02
    m10 = ap10 + T * ap11 - hT2 * ap12 + g01
    m11 = ap11 - T * ap12 + g1
    m12 = ap12
    m20 = ap20 + T * ap21 - hT2 * ap22
    m21 = ap21 - T * ap22
    m22 = ap22 + bq
    S = m00 + sz2
    k0, k1, k2 = m00 / S, m10 / S, m20 / S
    nu = z - xm0
    x[0] = xm0 + k0 * nu
    x[1] = xm1 + k1 * nu
    x[2] = xm2 + k2 * nu
    q00, q01, q02 = m00 - k0 * m00, m01 - k0 * m01, m02 - k0 * m02
    q10, q11, q12 = m10 - k1 * m00, m11 - k1 * m01, m12 - k1 * m02
    q20, q21, q22 = m20 - k2 * m00, m21 - k2 * m01, m22 - k2 * m02
    P[0], P[1], P[2] = 0.5 * (q00 + q00), 0.5 * (q01 + q10), 0.5 * (q02 + q20)
    P[3], P[4], P[5] = 0.5 * (q10 + q01), 0.5 * (q11 + q11), 0.5 * (q12 + q21)
    P[6], P[7], P[8] = 0.5 * (q20 + q02), 0.5 * (q21 + q12), 0.5 * (q22 + q22)
    return nu, S
