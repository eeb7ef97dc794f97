"""High-pass vertical-velocity filter (4.2.3) and the barometer + accelerometer height Kalman filter."""
import math

import numpy as np
import pytest
import scipy.signal as sig

from sim.estimation.ekf import HeightKF, HighPassVelocity

T, TAU = 0.02, 0.005


def test_tustin_coefficients_equal_scipy_bilinear():
    b, a = sig.bilinear([1.0, 0.0], [TAU, 1.0], fs=1 / T)
    b0, b1, a1 = HighPassVelocity.coefficients(T, TAU, "tustin")
    assert np.allclose([b0, b1], b / a[0]) and np.allclose([1.0, a1], a / a[0])
    assert a1 == pytest.approx((T - 2 * TAU) / (T + 2 * TAU))  # pole at z = -1/3 for the thesis's numbers


@pytest.mark.parametrize("method", ["tustin", "backward", "zoh"])
def test_sinusoid_gain_and_phase_equal_the_frequency_response(method):
    hp = HighPassVelocity(T, TAU, method=method)
    t = np.arange(4000) * T
    for f in (0.3, 2.0, 7.0):
        u = np.sin(2 * np.pi * f * t)
        y = hp.run(u)[1000:]
        tt = t[1000:]
        # least-squares fit of y = A sin + B cos
        M = np.column_stack([np.sin(2 * np.pi * f * tt), np.cos(2 * np.pi * f * tt)])
        A, B = np.linalg.lstsq(M, y, rcond=None)[0]
        H = hp.frequency_response(f)
        assert complex(A, B) == pytest.approx(complex(H.real, H.imag), rel=1e-6, abs=1e-9)


def test_low_frequency_response_is_the_continuous_derivative():
    hp = HighPassVelocity(T, TAU, method="tustin")
    f = np.array([0.05, 0.2, 0.5, 1.0])
    Hd, Hc = hp.frequency_response(f), hp.continuous_response(f)
    assert np.allclose(Hd, Hc, rtol=0.01)
    assert np.allclose(np.abs(Hc), 2 * np.pi * f / np.sqrt(1 + (2 * np.pi * f * TAU) ** 2))


def test_ramp_gives_the_velocity_and_the_zoh_trap():
    """Z = v t: Tustin and backward Euler output v; exact ZOH of x' = (u - x)/tau reads v T/(tau (1 - e^-T/tau))."""
    v = -0.7
    z = v * np.arange(300) * T
    for method, gain in (("tustin", 1.0), ("backward", 1.0), ("zoh", T / (TAU * (1 - math.exp(-T / TAU))))):
        w = HighPassVelocity(T, TAU, method=method).run(z)
        assert w[-1] == pytest.approx(v * gain, rel=1e-9)
    assert T / (TAU * (1 - math.exp(-T / TAU))) == pytest.approx(4.07, abs=0.01)


def test_white_noise_gain_of_the_derivative_filter():
    """Why W from the barometer diverges: the ARMA(1, 1) variance gain of the filter times sigma_z^2."""
    hp = HighPassVelocity(T, TAU, n=200)
    rng = np.random.default_rng(0)
    sigma_z = 0.387  # m per sample: sqrt(0.0030 m^2/Hz * 50 Hz), motors on
    y = hp.run(sigma_z * rng.standard_normal((200, 2000)))[:, 50:]
    b0, b1, a1 = hp.b0, hp.b1, hp.a1
    gain = (b0 ** 2 + b1 ** 2 - 2 * a1 * b0 * b1) / (1 - a1 ** 2)  # ARMA(1,1) variance gain
    assert y.var() == pytest.approx(gain * sigma_z ** 2, rel=0.03)
    assert math.sqrt(gain) * sigma_z > 40.0  # tens of m/s


def test_filter_batch_rows_are_independent():
    rng = np.random.default_rng(2)
    u = rng.standard_normal((3, 100))
    ab = HighPassVelocity(T, n=3).run(u)
    for i in range(3):
        assert np.allclose(HighPassVelocity(T).run(u[i]), ab[i], rtol=0, atol=0)
    with pytest.raises(ValueError):
        HighPassVelocity(T, 0.0)
    with pytest.raises(ValueError, match="method"):
        HighPassVelocity(T, TAU, method="bogus")


def test_height_kf_fuses_baro_and_accelerometer():
    """Known vertical motion Z = -1 - 0.5 sin(0.4 t): the fused Z beats the barometer, W is ~cm/s, bias found."""
    rng = np.random.default_rng(4)
    N, n = 20, 3000
    t = np.arange(n) * T
    Z = -1.0 - 0.5 * np.sin(0.4 * t)
    W = -0.5 * 0.4 * np.cos(0.4 * t)
    A = 0.5 * 0.16 * np.sin(0.4 * t)
    sz, sa, bias = 0.387, 0.96, 0.15
    zb = Z + sz * rng.standard_normal((N, n))
    az = A + bias + sa * rng.standard_normal((N, n))
    kf = HeightKF(T, sz, sa, n=N, bias_rw=1e-3)
    Zs, Ws = np.empty((N, n)), np.empty((N, n))
    nus = np.empty((N, n))
    for k in range(n):
        Zs[:, k], Ws[:, k] = kf.step(zb[:, k], az[:, k])
        nus[:, k] = kf.innovation / np.sqrt(kf.S)
    late = slice(1500, None)
    ez, ew = Zs[:, late] - Z[late], Ws[:, late] - W[late]
    assert ez.std() < 0.25 * sz and abs(ez.mean()) < 0.05
    assert ew.std() < 0.15
    assert kf.x[:, 2].mean() == pytest.approx(bias, abs=0.05)
    assert nus[:, late].var() == pytest.approx(1.0, rel=0.1)  # innovations consistent with S
