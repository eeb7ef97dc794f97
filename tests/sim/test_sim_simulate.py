"""Closed-loop simulation: seeds, batch == single runs, rates, RK4 accuracy."""
import numpy as np
import pytest

from sim.control.lqr import Q6, R6, STATES6_INDEX, LQRController, lqr, lqrd
from sim.plant.model import MotorOptions, hover_trim
from sim.plant.sensors import SensorOptions
from sim.plant.simulate import OpenLoop, simulate, simulate_batch


@pytest.fixture(scope="module")
def K6d(lin6):
    return lqrd(lin6.A, lin6.B, Q6, R6, 0.02).K


def _x0(phi=0.0, Z=-1.0):
    x = np.zeros(12)
    x[8], x[9] = Z, phi
    return x


def test_same_seed_same_trajectory(veh, K6d):
    ctrl = LQRController(K6d, hover_trim(veh).pwm, STATES6_INDEX)
    a = simulate(veh, _x0(0.1), 2.0, ctrl, seed=42)
    b = simulate(veh, _x0(0.1), 2.0, ctrl, seed=42)
    np.testing.assert_array_equal(a.x, b.x)
    for k in a.meas:
        np.testing.assert_array_equal(a.meas[k], b.meas[k])
    c = simulate(veh, _x0(0.1), 2.0, ctrl, seed=43)
    assert not np.array_equal(a.meas["gyro"], c.meas["gyro"])
    # the ideal-state loop does not see the noise: same trajectory whatever the seed
    np.testing.assert_array_equal(a.x, c.x)


class NoisyAttitude:
    """A controller that uses the measurements (gyro rates in place of P, Q) to show the plug-in."""

    def __init__(self, K, u0):
        self.inner = LQRController(K, u0, STATES6_INDEX)
        self.calls = 0

    def reset(self, n):
        self.calls = 0

    def __call__(self, t, meas, x):
        self.calls += 1
        xm = x.copy()
        xm[:, 3:5] = meas["gyro"][:, :2]
        return self.inner(t, meas, xm)


def test_batch_equals_single_runs(veh, K6d):
    vs = [veh, veh.replace(mass=2.0), veh.replace(inertia=veh.inertia * 1.1)]
    u0 = np.array([hover_trim(v).pwm for v in vs])
    X0 = np.array([_x0(0.1), _x0(-0.1, Z=-1.5), _x0(0.05)])
    seeds = [3, 4, 5]
    b = simulate_batch(vs, X0, 3.0, NoisyAttitude(K6d, u0), seed=seeds)
    assert b.x.shape == (3, 1501, 12)
    for i in range(3):
        s = simulate(vs[i], X0[i], 3.0, NoisyAttitude(K6d, u0[i]), seed=seeds[i])
        np.testing.assert_allclose(s.x[0], b.x[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s.meas["accel"][0], b.meas["accel"][i], rtol=1e-12, atol=1e-12)
    # different vehicles really behave differently
    assert np.abs(b.x[0] - b.x[2]).max() > 1e-4


def test_compiled_and_numpy_engines_agree(veh, K6d):
    """The equations compiled by numba and the same equations on numpy rows give one trajectory."""
    pytest.importorskip("numba")
    ctrl = LQRController(K6d, hover_trim(veh).pwm, STATES6_INDEX)
    a = simulate(veh, _x0(0.2), 2.0, ctrl, seed=1, engine="numba", motors=MotorOptions())
    b = simulate(veh, _x0(0.2), 2.0, ctrl, seed=1, engine="numpy", motors=MotorOptions())
    assert a.info["engine"] == "numba" and b.info["engine"] == "numpy"
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.meas["accel"], b.meas["accel"], rtol=1e-12, atol=1e-12)


def test_controller_rate_and_zoh(veh, K6d):
    ctrl = NoisyAttitude(K6d, hover_trim(veh).pwm)
    r = simulate(veh, _x0(0.1), 1.0, ctrl, plant_rate=500.0, control_rate=50.0)
    assert ctrl.calls == 51  # t = 0, 0.02, ..., 1.0
    pwm = r.pwm[0]
    # held for 10 plant steps
    np.testing.assert_array_equal(pwm[1:10], np.repeat(pwm[1:2], 9, axis=0))
    assert r.t_meas.size == 51 and np.allclose(np.diff(r.t_meas), 0.02)
    with pytest.raises(ValueError, match="integer multiple"):
        simulate(veh, _x0(), 1.0, ctrl, plant_rate=500.0, control_rate=30.0)


def test_rk4_fourth_order(veh):
    """Open-loop tumble: halving the step divides the error by ~16."""
    tr = hover_trim(veh)
    pwm = tr.pwm + np.array([5.0, -3.0, 0.0, 2.0])
    x0 = tr.x.copy()
    x0[3:6] = [0.3, -0.2, 0.5]
    kw = dict(motors=MotorOptions.ideal(), sensors=SensorOptions(ideal=True), control_rate=50.0)
    ref = simulate(veh, x0, 1.0, OpenLoop(pwm), plant_rate=8000.0, **kw).x[0, -1]
    e1 = np.abs(simulate(veh, x0, 1.0, OpenLoop(pwm), plant_rate=500.0, **kw).x[0, -1] - ref).max()
    e2 = np.abs(simulate(veh, x0, 1.0, OpenLoop(pwm), plant_rate=1000.0, **kw).x[0, -1] - ref).max()
    assert 10 < e1 / e2 < 22


def test_impulse(veh, lin6):
    K = lqr(lin6.A, lin6.B, Q6, R6).K
    ctrl = LQRController(K, hover_trim(veh).pwm, STATES6_INDEX)
    dx = np.zeros(12)
    dx[10] = 0.1
    r = simulate(veh, _x0(), 2.0, ctrl, control_rate=500.0, impulses=[(1.0, dx)],
                 motors=MotorOptions.thesis(quantizer=False))
    k = np.searchsorted(r.t, 1.0)
    assert abs(r.x[0, k - 1, 10]) < 1e-9 and r.x[0, k, 10] == pytest.approx(0.1, abs=1e-3)


def test_frames_have_units(veh, K6d):
    ctrl = LQRController(K6d, hover_trim(veh).pwm, STATES6_INDEX)
    r = simulate(veh, _x0(), 0.2, ctrl)
    df = r.frame()
    assert list(df.columns[:4]) == ["t_s", "U_m_s", "V_m_s", "W_m_s"]
    assert {"phi_rad", "pwm1_us", "omega4_rad_s", "Z_m"} <= set(df.columns)
    mf = r.meas_frame()
    assert {"gyro_x_rad_s", "accel_z_m_s2", "baro_Pa", "baro_Z_m", "mag_x_1"} <= set(mf.columns)


@pytest.mark.parametrize("engine", ["auto", "numpy"])
def test_batch_rows_equal_single_runs(veh, K6d, engine):
    """Per-vehicle motor chains (one with the lag), durations and a one-row impulse: each row is its own run."""
    vs = [veh, veh.replace(mass=2.0), veh]
    u0 = np.array([hover_trim(v).pwm for v in vs])
    X0 = np.array([_x0(0.1), _x0(-0.1, Z=-1.5), _x0(0.05)])
    dx = np.zeros((3, 12))
    dx[1, 10] = 0.05
    mot = [MotorOptions.thesis(), MotorOptions.thesis(quantizer=False), MotorOptions()]
    a = simulate_batch(vs, X0, [1.0, 2.0, 1.5], LQRController(K6d, u0, STATES6_INDEX), motors=mot,
                       engine=engine, seed=[3, 4, 5], impulses=[(0.5, dx)])
    assert a.info["lag"] == [False, False, True]
    r0 = a.select(0, 1.0)
    assert r0.x.shape == (1, 501, 12) and r0.t_meas[-1] == pytest.approx(1.0)
    assert np.all(a.x[0, 501:] == a.x[0, 500])          # held after its own end
    for i, (d, s) in enumerate(zip([1.0, 2.0, 1.5], [3, 4, 5])):
        single = simulate(vs[i], X0[i], d, LQRController(K6d, u0[i], STATES6_INDEX), seed=s, motors=mot[i],
                          engine=engine, impulses=[(0.5, dx[i])])
        row = a.select(i, d)
        np.testing.assert_allclose(single.x, row.x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(single.omega, row.omega, rtol=1e-12, atol=1e-12)
        for k in single.meas:
            np.testing.assert_allclose(single.meas[k], row.meas[k], rtol=1e-12, atol=1e-12)


def test_batched_scenarios_equal_single_runs(veh):
    """``run_scenarios`` (one batch) gives each scenario exactly as ``run_scenario`` alone."""
    from sim.analysis.scenarios import run_scenario, run_scenarios

    names = ["open_loop", "lqr12_steps", "hover6_perturbed", "hover6_discrete_ic", "hover6_ic_lag"]
    batch = run_scenarios(names, veh, seed=2, duration=3.0)
    for n in names:
        one = run_scenario(n, veh, duration=3.0, seed=2)
        assert one.trajectory.equals(batch[n].trajectory), n
        assert one.measurements.equals(batch[n].measurements), n
        assert repr(one.metrics) == repr(batch[n].metrics) and one.meta == batch[n].meta, n  # NaN-safe
    with pytest.raises(KeyError, match="unknown scenario"):
        run_scenarios(["nope"], veh)


def test_unmeasured_scenarios_fly_the_same_trajectories(veh):
    """Without sensor simulation (measure=False) the ideal-feedback scenarios give the same states."""
    from sim.analysis.scenarios import run_scenarios

    names = ["hover6_ic", "hover6_ic_lag", "hover6_discrete_ic"]
    a = run_scenarios(names, veh, duration=3.0)
    b = run_scenarios(names, veh, duration=3.0, measure=False)
    for n in names:
        np.testing.assert_array_equal(a[n].sim.x, b[n].sim.x)
        assert a[n].metrics == b[n].metrics
        assert len(a[n].measurements) > 0 and b[n].sim.meas == {} and b[n].sim.t_meas.size == 0
