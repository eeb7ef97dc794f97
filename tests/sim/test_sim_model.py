"""Free model sanity (analytic truths), hover trim and the motor chain element by element."""
import math

import numpy as np
import pytest

from sim.plant.model import MotorOptions, dynamics, hover_trim, motor_command, omega_line, rotation_matrix
from sim.plant.sensors import SensorOptions
from sim.plant.simulate import OpenLoop, simulate

OFF = np.zeros(4)


def test_rotation_matrix_eq_2_90():
    S = rotation_matrix(0.1, -0.2, 0.3)
    np.testing.assert_allclose(S @ S.T, np.eye(3), atol=1e-15)
    # S = B(phi) B(theta) B(psi), eq. 2.88
    c, s = math.cos, math.sin
    Bphi = np.array([[1, 0, 0], [0, c(0.1), s(0.1)], [0, -s(0.1), c(0.1)]])
    Bth = np.array([[c(-0.2), 0, -s(-0.2)], [0, 1, 0], [s(-0.2), 0, c(-0.2)]])
    Bpsi = np.array([[c(0.3), s(0.3), 0], [-s(0.3), c(0.3), 0], [0, 0, 1]])
    np.testing.assert_allclose(S, Bphi @ Bth @ Bpsi, atol=1e-15)


def test_hover_trim(veh):
    tr = hover_trim(veh)
    w0 = math.sqrt(veh.mass * veh.gravity / (4 * veh.K_T))
    np.testing.assert_allclose(tr.omega, w0)
    assert w0 == pytest.approx(577.0, abs=0.1)  # 577.0 rad/s (5510 rpm)
    # identified hover PWM of the fixture
    np.testing.assert_allclose(tr.pwm, [1632.4, 1655.1, 1617.0, 1632.9], atol=0.05)
    np.testing.assert_allclose(dynamics(tr.x, tr.omega, veh), 0.0, atol=1e-12)
    assert tr.x[8] == -1.0


def test_free_fall_accelerates_at_g(veh):
    x0 = np.zeros(12)
    T = 1.0
    r = simulate(veh, x0, T, pwm=OFF, omega0=OFF, sensors=SensorOptions(ideal=True))
    t, x = r.t, r.x[0]
    np.testing.assert_allclose(x[:, 8], 0.5 * veh.gravity * t ** 2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x[:, 2], veh.gravity * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x[:, [0, 1, 6, 7, 9, 10, 11]], 0.0, atol=1e-15)
    # the accelerometer reads 0 in free fall with the specific-force model, S g with the thesis's
    r2 = simulate(veh, x0, 0.1, pwm=OFF, omega0=OFF, sensors=SensorOptions(ideal=True, accel_model="specific_force"))
    np.testing.assert_allclose(r2.meas["accel"][0], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.meas["accel"][0][:, 2], veh.gravity, atol=1e-12)


def test_torque_free_rotation_conserves_angular_momentum(veh):
    x0 = np.zeros(12)
    x0[3:6] = [0.4, -0.3, 1.5]  # rad/s, not about a principal axis
    r = simulate(veh, x0, 3.0, pwm=OFF, omega0=OFF, sensors=SensorOptions(ideal=True), plant_rate=1000.0)
    x = r.x[0]
    I = veh.inertia
    S = rotation_matrix(x[:, 9], x[:, 10], x[:, 11])                  # (K, 3, 3) inertial -> body
    L_inertial = np.einsum("kji,kj->ki", S, x[:, 3:6] * I)             # S^T (I Omega)
    np.testing.assert_allclose(L_inertial, L_inertial[0][None, :].repeat(len(x), 0), atol=1e-8)
    E = 0.5 * np.sum(I * x[:, 3:6] ** 2, axis=1)
    np.testing.assert_allclose(E, E[0], rtol=1e-9)
    # the rotation really is non-trivial (the body rates change)
    assert np.ptp(x[:, 3]) > 0.1


def _pwm_to_omega(veh, pwm, k):
    return veh.battery_voltage * (veh.rpmv_slope[k] * pwm + veh.rpmv_intercept[k])


def test_line_at_hover(veh):
    # motor 1 at its hover PWM of Table/fixture: (0.5272*1632.4 - 364.17) rpm/V * 11.1 V = 5510 rpm
    w = omega_line(np.array([1632.4, 1655.1, 1617.0, 1632.9]), veh)
    np.testing.assert_allclose(w, 577.0, atol=0.3)


def test_quantiser_alone(veh):
    only = MotorOptions(saturation=False, dead_zone=False, quantizer=True, lag=False)
    w = motor_command(np.array([1500.4, 1500.6, 1499.5, 1700.0]), veh, only)
    expect = [_pwm_to_omega(veh, 1500, 0), _pwm_to_omega(veh, 1501, 1), _pwm_to_omega(veh, 1500, 2),
              _pwm_to_omega(veh, 1700, 3)]
    np.testing.assert_allclose(w, expect)
    none = MotorOptions.ideal()
    np.testing.assert_allclose(motor_command(np.array([1500.4] * 4), veh, none),
                               [_pwm_to_omega(veh, 1500.4, k) for k in range(4)])


def test_saturation_alone(veh):
    only = MotorOptions(saturation=True, dead_zone=False, quantizer=False, lag=False)
    w = motor_command(np.array([2500.0, 2100.0, 800.0, 1500.5]), veh, only)
    expect = [_pwm_to_omega(veh, 2100, 0), _pwm_to_omega(veh, 2100, 1), _pwm_to_omega(veh, 900, 2),
              _pwm_to_omega(veh, 1500.5, 3)]
    np.testing.assert_allclose(w, expect)


def test_dead_zone_alone(veh):
    only = MotorOptions(saturation=False, dead_zone=True, quantizer=False, lag=False)
    w = motor_command(np.array([940.0, 949.9, 950.0, 1200.0]), veh, only)
    np.testing.assert_allclose(w[:2], 0.0)
    np.testing.assert_allclose(w[2:], [_pwm_to_omega(veh, 950, 2), _pwm_to_omega(veh, 1200, 3)])


def test_lag_alone(veh):
    """First-order lag: omega(t) = w1 + (w0 - w1) exp(-t/tau) after a PWM step at t = 0."""
    only = MotorOptions(saturation=False, dead_zone=False, quantizer=False, lag=True)
    tr = hover_trim(veh)
    pwm = tr.pwm + 20.0
    w1 = omega_line(pwm, veh)
    # a stand-still vehicle: the attitude/position do not matter for the motor states
    r = simulate(veh, tr.x, 0.3, OpenLoop(pwm), omega0=tr.omega, motors=only, sensors=SensorOptions(ideal=True))
    t, w = r.t, r.omega[0]
    expect = w1 + (tr.omega - w1) * np.exp(-t[:, None] / veh.tau)
    np.testing.assert_allclose(w, expect, rtol=1e-9)
    k = np.argmin(np.abs(t - veh.tau))
    np.testing.assert_allclose((w[k] - tr.omega) / (w1 - tr.omega), 1 - math.exp(-1), rtol=1e-7)
    # without the lag the speed follows the command at once
    r0 = simulate(veh, tr.x, 0.05, OpenLoop(pwm), motors=MotorOptions.ideal(), sensors=SensorOptions(ideal=True))
    np.testing.assert_allclose(r0.omega[0], np.broadcast_to(w1, r0.omega[0].shape))


def test_open_loop_diverges(veh):
    """Figure 4.1: left alone at the hover trim (through the quantiser) the vehicle drifts away."""
    tr = hover_trim(veh)
    r = simulate(veh, tr.x, 5.0, OpenLoop(tr.pwm), motors=MotorOptions.thesis(), sensors=SensorOptions(ideal=True))
    x = r.x[0, -1]
    assert np.linalg.norm(x[6:9] - tr.x[6:9]) > 1.0
    assert np.degrees(np.abs(x[9:11]).max()) > 10.0


def test_optional_linear_drag(veh):
    """With drag c [N s/m] a falling body tends to W = m g / c: W(t) = (m g / c)(1 - exp(-c t / m))."""
    c = 0.8
    v = veh.replace(drag=np.array([c, c, c]))
    r = simulate(v, np.zeros(12), 3.0, pwm=OFF, omega0=OFF, sensors=SensorOptions(ideal=True))
    t = r.t
    W = v.mass * v.gravity / c * (1 - np.exp(-c * t / v.mass))
    np.testing.assert_allclose(r.x[0][:, 2], W, rtol=1e-9, atol=1e-12)
    # default: no drag (thesis assumption)
    assert np.all(veh.drag == 0)


def test_sim_never_imports_aliv3_ident():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    for f in (root / "sim").glob("*.py"):
        assert "aliv3_ident" not in f.read_text(encoding="utf-8").replace("never imports aliv3_ident", ""), f
    code = ("import sys; import sim, sim.stages.chapter4, sim.analysis.scenarios, sim.plant.simulate, sim.stages.realistic, sim.stages.montecarlo, "
            "sim.analysis.closedloop, sim.analysis.metrics, sim.stages.figures, sim.protocols, sim.stages.verdict, sim.util; "
            "assert not any(m.startswith('aliv3_ident') for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True)
