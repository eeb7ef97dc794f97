"""Sensor models (thesis 2.4): equations, noise level sigma = sqrt(Pow f_s), independent seeded streams."""
import math

import numpy as np
import pytest

from sim.plant.model import hover_trim, stack_vehicles
from sim.plant.sensors import (SensorOptions, SensorSuite, barometric_altitude, barometric_pressure, measure,
                         sensor_streams)


def test_accelerometer_at_hover_reads_gravity(veh):
    x = hover_trim(veh).x
    m = measure(x[None], np.zeros((1, 12)), veh.accel_position, veh.gravity)
    np.testing.assert_allclose(m["accel"][0], [0, 0, veh.gravity])
    np.testing.assert_allclose(m["gyro"][0], 0)


def test_accelerometer_tilt_eq_2_101():
    x = np.zeros((1, 12))
    x[0, 9], x[0, 10] = 0.2, -0.1
    m = measure(x, np.zeros((1, 12)), np.zeros(3), 9.81)
    th, ph = -0.1, 0.2
    np.testing.assert_allclose(m["accel"][0], 9.81 * np.array([-math.sin(th), math.cos(th) * math.sin(ph),
                                                               math.cos(th) * math.cos(ph)]))


def test_accelerometer_lever_arm_sign():
    """Accelerometer model: a = S g - (dOmega x r_s + Omega x (Omega x r_s)) with r_s = [0, 0, -0.032] m."""
    r = np.array([0.0, 0.0, -0.032])
    x = np.zeros((1, 12))
    xd = np.zeros((1, 12))
    xd[0, 4] = 1.0  # dQ/dt = 1 rad/s^2
    m = measure(x, xd, r, 9.81)
    # dOmega x r = (dQ rz, 0, 0) = (-0.032, 0, 0): the accelerometer reads +0.032 on x
    np.testing.assert_allclose(m["accel"][0], [0.032, 0, 9.81])
    x[0, 5] = 2.0  # R = 2 rad/s, centripetal Omega x (Omega x r) = 0 for r along z and Omega along z
    m = measure(x, np.zeros((1, 12)), np.array([0.1, 0, 0]), 9.81)
    # Omega x (Omega x r) = -R^2 r_x on x -> the reading is +R^2 r_x
    np.testing.assert_allclose(m["accel"][0], [4 * 0.1, 0, 9.81])


def test_compass_eq_2_103():
    x = np.zeros((1, 12))
    x[0, 11] = math.radians(30)
    m = measure(x, np.zeros((1, 12)), np.zeros(3), 9.81)
    np.testing.assert_allclose(m["mag"][0], [math.cos(math.radians(30)), -math.sin(math.radians(30)), 0],
                               atol=1e-15)


def test_barometer_eq_2_105():
    assert barometric_pressure(0.0) == pytest.approx(101325.0)
    # dZ/dp at sea level from eq. 2.105: 44330 / (5.255 p0) = 0.0833 m/Pa, i.e. 8.33 m per hPa
    # (the thesis text says 8.43 m, the BMP085 datasheet's figure, not its own formula's)
    dz = barometric_altitude(101325.0 - 100.0)
    assert -dz == pytest.approx(100 * 44330 / (5.255 * 101325.0), rel=2e-3)
    np.testing.assert_allclose(barometric_altitude(barometric_pressure(-1.0)), -1.0, atol=1e-9)


def _suite(veh, options, seeds, K=20000):
    return SensorSuite(stack_vehicles([veh] * len(seeds)), options, seeds, K, veh.sample_rate)


def test_noise_level_sigma_sqrt_pow_fs(veh):
    s = _suite(veh, SensorOptions(noise="motors_on", gyro_bias=False), [7])
    fs = veh.sample_rate
    psd = veh.noise_psd["motors_on"]
    n = s.noise
    # 20000 samples: the sample std is within ~1 % (3 sigma) of the true one
    np.testing.assert_allclose(n["accel"][:, 0].std(axis=0), np.sqrt(psd["accel"] * fs), rtol=0.03)
    np.testing.assert_allclose(n["gyro"][:, 0].std(axis=0), np.sqrt(psd["gyro"] * fs), rtol=0.03)
    assert n["baro"][:, 0].std() == pytest.approx(math.sqrt(psd["baro"] * fs), rel=0.03)
    assert n["mag"][:, 0, 0].std() == pytest.approx(math.sqrt(psd["mag"] * fs), rel=0.03)


def test_streams_independent_and_reproducible(veh):
    a = _suite(veh, SensorOptions(), [11], K=5000).noise
    b = _suite(veh, SensorOptions(), [11], K=5000).noise
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c = _suite(veh, SensorOptions(), [12], K=5000).noise
    assert not np.allclose(a["gyro"], c["gyro"])
    # different sensors are uncorrelated
    corr = np.corrcoef(a["gyro"][:, 0, 0], a["accel"][:, 0, 0])[0, 1]
    assert abs(corr) < 0.05
    # changing one sensor's setting leaves the other streams untouched
    d = _suite(veh, SensorOptions(noise="theoretical"), [11], K=5000).noise
    g1 = a["gyro"] / np.sqrt(veh.noise_psd["motors_on"]["gyro"])
    g2 = d["gyro"] / np.sqrt(veh.noise_psd["theoretical"]["gyro"])
    np.testing.assert_allclose(g1, g2)
    rng = sensor_streams(5)
    assert set(rng) == {"gyro", "gyro_bias", "accel", "mag", "baro"}


def test_gyro_bias_random_walk(veh):
    s = _suite(veh, SensorOptions(gyro_bias0=0.01), list(range(200)), K=501)
    b = s.noise["gyro_bias"]                    # (K, N, 3)
    np.testing.assert_allclose(b[0], 0.01)
    # variance grows like rw^2 t: after 10 s, std = rw * sqrt(10)
    assert b[-1].std() == pytest.approx(veh.gyro_bias_rw * math.sqrt(10.0), rel=0.15)


def test_ideal_mode_has_no_noise(veh):
    s = _suite(veh, SensorOptions(ideal=True), [1], K=10)
    x = hover_trim(veh).x[None]
    m = s.sample(3, x, np.zeros((1, 12)))
    np.testing.assert_allclose(m["accel"][0], [0, 0, veh.gravity])
    assert m["baro_z"][0] == pytest.approx(-1.0, abs=1e-9)


def test_rows_sharing_vehicle_and_seed_draw_the_same_noise(veh):
    """Noise drawn once for rows with the same vehicle and seed state equals each row drawn alone;
    a shared SeedSequence object still gives its later rows fresh noise."""
    v2 = veh.replace(mass=veh.mass * 1.1)
    opts = SensorOptions(gyro_bias=True)
    ss = np.random.SeedSequence(7)

    def fresh():
        return np.random.SeedSequence(ss.entropy, spawn_key=ss.spawn_key)

    batch = SensorSuite(stack_vehicles([veh, v2, veh, veh]), opts, [fresh(), fresh(), fresh(), 11], 40, 50.0)
    alone = [SensorSuite(stack_vehicles([v]), opts, [sd], 40, 50.0) for v, sd in ((veh, fresh()), (v2, fresh()), (veh, 11))]
    for k in ("gyro", "accel", "mag", "baro", "gyro_bias"):
        np.testing.assert_array_equal(batch.noise[k][:, 0], alone[0].noise[k][:, 0])
        np.testing.assert_array_equal(batch.noise[k][:, 2], alone[0].noise[k][:, 0])   # deduplicated row
        np.testing.assert_array_equal(batch.noise[k][:, 1], alone[1].noise[k][:, 0])
        np.testing.assert_array_equal(batch.noise[k][:, 3], alone[2].noise[k][:, 0])
    shared = fresh()
    two = SensorSuite(stack_vehicles([veh, veh]), opts, [shared, shared], 40, 50.0)
    assert not np.array_equal(two.noise["gyro"][:, 0], two.noise["gyro"][:, 1])
