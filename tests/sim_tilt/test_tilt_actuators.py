"""Servo (Futaba S3003 datasheet numbers) and GPS (NEO-6 class) models."""
import math

import numpy as np

from sim.plant.gps import GPSModel, GPSReceiver, gps_output
from sim.plant.servo import ServoModel, servo_command, servo_rate


def test_s3003_speed_from_datasheet():
    assert math.isclose(ServoModel.futaba_s3003(4.8).rate_limit, math.radians(60) / 0.23)
    assert math.isclose(ServoModel.futaba_s3003(6.0).rate_limit, math.radians(60) / 0.19)
    assert "tau" in ServoModel.futaba_s3003().as_dict()["assumed"]


def test_servo_slews_60_deg_in_datasheet_time():
    s = ServoModel.futaba_s3003(4.8)
    s = ServoModel(**{**s.__dict__, "tau": 0.0})
    a, dt, t = 0.0, 1e-4, 0.0
    target = float(servo_command(math.radians(60), s))
    while abs(target - a) > 1e-3 and t < 1.0:
        a += dt * float(servo_rate(a, target, s))
        t += dt
    assert abs(t - 0.23) < 0.005


def test_servo_travel_range_and_quantiser():
    s = ServoModel.futaba_s3003()
    assert servo_command(3.0, s) == np.round((math.pi / 2) / s.quantum) * s.quantum
    assert servo_command(0.3, s, -0.2, 0.2) <= 0.2 + s.quantum
    q = servo_command(np.linspace(-0.1, 0.1, 101), s)
    assert np.allclose(q / s.quantum, np.round(q / s.quantum))


def test_gps_output_and_noise():
    x = np.zeros(12)
    x[0], x[11], x[6] = 2.0, math.pi / 2, 5.0                 # U = 2 m/s heading east
    y = gps_output(x)
    assert np.allclose(y, [5, 0, 0, 0, 2, 0], atol=1e-12)
    m = GPSModel()
    rx = GPSReceiver(m, seed=1)
    s = np.array([rx.sample(np.zeros(12)) for _ in range(4000)])
    assert np.allclose(s.std(0), m.sigmas, rtol=0.06)
    assert 1.8 < m.sigma_horizontal < 2.5 and m.sigma_velocity == 0.1
