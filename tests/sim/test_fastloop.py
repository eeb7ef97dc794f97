"""The closed loop compiled whole (sim.analysis.fastloop) against the event loop on numpy rows.

The event loop with ``engine='numpy'`` evaluates the plant on numpy rows and calls the Python
estimator and controller classes; it shares no compiled code with the kernel. Both must give the
same trajectories, sensor samples and estimates (to 1e-9; in practice they are equal bit for bit,
since both evaluate the same functions in the same order).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.analysis import closedloop as cl
from sim.analysis import fastloop
from sim.control.controllers import design_lqi, design_realistic
from sim.control.lqr import Q6, Q12, STATES6_INDEX, LQRController, input_weight, lqr_controllable, lqrd
from sim.control.linearize import linearize, reduce_to_6
from sim.plant.model import MotorOptions, hover_trim
from sim.plant.sensors import SensorOptions
from sim.plant.simulate import simulate_batch as event_loop

ROOT = Path(__file__).resolve().parents[2]
needs_numba = pytest.mark.skipif(not fastloop.available(), reason="numba not installed")


def _close(a, b, what):
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=what)


def _same(fast, ref):
    for k in ("x", "omega", "pwm", "t"):
        _close(getattr(fast, k), getattr(ref, k), k)
    assert set(fast.meas) == set(ref.meas)
    for k in ref.meas:
        _close(fast.meas[k], ref.meas[k], k)


def _settings(**kw):
    return cl.merge_settings(dict({"duration_s": 4.0}, **kw))


def _fly(vehicles, design, rows, settings, engine, controller=None, x0=None):
    n = len(vehicles)
    seeds = [np.random.SeedSequence(100 + i) for i in range(n)]
    x0 = [cl.X0_TEST1 if i % 2 == 0 else cl.X0_TEST2 for i in range(n)] if x0 is None else x0
    return cl.run_loops(vehicles, design, x0, 4.0, seeds, rows, settings, design_vehicle=vehicles[0],
                        controller=controller, engine=engine)


@needs_numba
def test_realistic_loop_lqr_and_lqi_match_the_event_loop(veh):
    """Both controllers in one batch (row split), every W source, thesis and specific-force accelerometers,
    vehicles with their own mass and inertia."""
    from sim.control.controllers import RowSplitController, make_controller

    s = _settings()
    d = design_realistic(veh, s["Q_lqr"], s["R_lqr"])
    dl = design_lqi(veh, s["Q_lqr"], s["R_lqr"], s["Qi_lqi"], clamp_us=s["lqi_clamp_us"])
    vs = [veh, veh.replace(mass=veh.mass * 1.05), veh.replace(inertia=veh.inertia * 0.9), veh] * 2
    rows = [{"variant": "consistent", "w": w, "z": "ideal", "accel": a}
            for w, a in zip(["ideal_z", "baro", "ideal", "ideal_z"] * 2, ["thesis"] * 6 + ["specific_force"] * 2)]
    ctrl = lambda: RowSplitController([(slice(0, 4), make_controller("thesis_lqr", d)),
                                       (slice(4, 8), make_controller("lqi", d, dl))])
    fast, est_f = _fly(vs, d, rows, s, "auto", ctrl())
    ref, est_r = _fly(vs, d, rows, s, "numpy", ctrl())
    assert fast.info["engine"] == "numba-loop" and ref.info["engine"] == "numpy"
    _same(fast, ref)
    for k in ("t", "phi", "theta", "W", "Z", "pwm"):
        _close(est_f[k], est_r[k], k)
    assert np.ptp(fast.pwm[:, 10:]) > 1.0          # the loop is closed: the commands move


@needs_numba
def test_height_filter_rows_match(veh):
    """Rows with W and Z from the height filter (barometer + vertical accelerometer channel) beside rows without."""
    s = _settings()
    d = design_realistic(veh, s["Q_lqr"], s["R_lqr"])
    rows = [{"variant": "consistent", "w": w, "z": z}
            for w, z in [("estimator", "estimator"), ("ideal_z", "ideal"), ("estimator", "ideal"), ("baro", "estimator")]]
    fast, est_f = _fly([veh] * 4, d, rows, s, "auto")
    ref, est_r = _fly([veh] * 4, d, rows, s, "numpy")
    assert fast.info["engine"] == "numba-loop"
    _same(fast, ref)
    for k in ("W", "Z", "phi"):
        _close(est_f[k], est_r[k], k)
    assert np.abs(est_f["Z"][0] - fast.x[0, :, 8]).max() > 1e-4      # the filter's Z, not the true one


@needs_numba
def test_motor_lag_and_quantizer_off_rows_match(veh):
    s = _settings(motor_lag=True, quantizer=False)
    d = design_realistic(veh, s["Q_lqr"], s["R_lqr"])
    vs = [veh, veh.replace(tau=veh.tau * 2)]
    rows = [{"variant": "consistent", "w": "ideal_z", "z": "ideal"}] * 2
    fast, _ = _fly(vs, d, rows, s, "auto")
    ref, _ = _fly(vs, d, rows, s, "numpy")
    assert fast.info["engine"] == "numba-loop"
    _same(fast, ref)


def _lqr6(v):
    lin6 = reduce_to_6(linearize(v))
    return LQRController(lqrd(lin6.A, lin6.B, Q6, input_weight(v.n_rotors), 0.02).K, hover_trim(v).pwm,
                         states=STATES6_INDEX)


@needs_numba
@pytest.mark.parametrize("layout", ["aliv3", "hexa"])
def test_true_state_lqr_with_sensors_matches(veh, layout):
    """The ideal-sensor LQR at 500 Hz with every sensor recorded, motor lag on, 12-state feedback with yaw."""
    if layout == "hexa":
        from tests.sim.test_plant_oracle import _vehicle, ring

        v = _vehicle(ring(6, 0.3), ["ccw", "cw"] * 3)
    else:
        v = veh
    x0 = hover_trim(v).x.copy()
    x0[9], x0[11] = 0.05, 3.1                      # yaw near pi: the error wraps
    lin = linearize(v)
    K = lqr_controllable(lin.A, lin.B, Q12, input_weight(v.n_rotors)).K
    for ctrl in (_lqr6(v), LQRController(K, hover_trim(v).pwm)):
        kw = dict(seed=[7, 8], plant_rate=500.0, control_rate=50.0, motors=MotorOptions(), sensors=SensorOptions())
        fast = fastloop.simulate_batch([v, v], np.array([x0, x0]), 3.0, ctrl, **kw)
        ref = event_loop([v, v], np.array([x0, x0]), 3.0, ctrl, engine="numpy", **kw)
        assert fast.info["engine"] == "numba-loop"
        _same(fast, ref)


@needs_numba
def test_threads_give_the_same_rows(veh):
    ctrl = _lqr6(veh)
    x0 = np.tile(hover_trim(veh).x, (5, 1))
    x0[:, 9] = np.linspace(-0.1, 0.1, 5)
    one = fastloop.simulate_batch(veh, x0, 2.0, ctrl, seed=[1, 2, 3, 4, 5], threads=1)
    two = fastloop.simulate_batch(veh, x0, 2.0, ctrl, seed=[1, 2, 3, 4, 5], threads=2)
    assert np.array_equal(one.x, two.x) and np.array_equal(one.meas["gyro"], two.meas["gyro"])


@needs_numba
def test_impulses_between_and_on_control_events_match(veh):
    """State jumps at a control instant and between two (the plant-rate record shows the kicked state)."""
    ctrl = _lqr6(veh)
    x0 = np.tile(hover_trim(veh).x, (2, 1))
    dx = np.zeros((2, 12))
    dx[0, 9], dx[1, 10] = 0.05, -0.03
    kw = dict(seed=[1, 2], impulses=[(0.5, dx), (0.513, dx[::-1])], motors=MotorOptions(lag=False))
    fast = fastloop.simulate_batch(veh, x0, 1.5, ctrl, **kw)
    ref = event_loop(veh, x0, 1.5, ctrl, engine="numpy", **kw)
    assert fast.info["engine"] == "numba-loop"
    _same(fast, ref)


def test_loops_it_does_not_know_run_the_event_loop(veh):
    """The nonlinear EKF, a sensor rate other than the control rate: the event loop flies them (no error)."""
    ctrl = _lqr6(veh)
    r = fastloop.simulate_batch(veh, hover_trim(veh).x, 1.0, ctrl, seed=[1], control_rate=100.0, sensor_rate=50.0)
    assert r.info["engine"] in ("numba", "numpy")
    s = _settings(ekf_model="nonlinear")
    d = design_realistic(veh, s["Q_lqr"], s["R_lqr"])
    sim, _ = _fly([veh], d, [{"variant": "consistent", "w": "ideal_z", "z": "ideal"}], s, "auto")
    assert sim.info["engine"] in ("numba", "numpy")


def test_without_numba_the_loop_falls_back_with_a_warning():
    code = ("import warnings, numpy as np\n"
            "from sim.plant.params import load_params\n"
            "from sim.plant.model import hover_trim\n"
            "from sim.analysis import fastloop\n"
            "from sim.control.lqr import LQRController\n"
            "v = load_params('tests/fixtures/params_thesis.yaml'); tr = hover_trim(v)\n"
            "c = LQRController(np.zeros((4, 12)), tr.pwm)\n"
            "r = fastloop.simulate_batch(v, tr.x, 0.2, c, seed=[1])\n"
            "print(r.info['engine'], fastloop.available())\n")
    env = dict(os.environ, ALIV3_NO_NUMBA="1")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["numpy", "False"]


@needs_numba
@pytest.mark.filterwarnings("ignore::RuntimeWarning")   # 3 s runs: the statistics after 5 s are empty
def test_scenario_batch_flies_compiled_and_equals_each_scenario_alone(veh):
    """The chapter-4 scenarios unmeasured in one compiled batch (per-row clocks at 500 and 50 Hz, the
    timed steps of the 12-state LQR, an impulse, open loop, per-row motor chains) against each one flown
    alone by the event loop."""
    from sim.analysis import scenarios as sc

    names = list(sc.SCENARIOS)
    seen = {}
    fly = fastloop.fly

    def spy(batch, spec, **kw):
        seen["rows"] = batch.stack.n
        return fly(batch, spec, **kw)
    fastloop.fly = spy
    try:
        batch = sc.run_scenarios(names, veh, seed=2, duration=3.0, measure=False)
    finally:
        fastloop.fly = fly
    assert seen["rows"] == len(names)
    for n in names:
        one = sc.run_scenario(n, veh, duration=3.0, seed=2)
        assert one.sim.info["engine"] != "numba-loop"
        np.testing.assert_allclose(batch[n].sim.x, one.sim.x, rtol=1e-9, atol=1e-9, err_msg=n)
        np.testing.assert_allclose(batch[n].sim.pwm, one.sim.pwm, rtol=1e-9, atol=1e-9, err_msg=n)
        assert repr(batch[n].metrics) == repr(one.metrics), n


def test_a_closed_loop_that_fails_to_compile_falls_back_to_the_event_loop(veh, monkeypatch):
    """A kernel failing at its first call: one warning, then the event loop flies (never a crash)."""
    pytest.importorskip("numba")
    from sim.analysis import _fastloop_compiled
    from sim.plant import kernel

    def broken(*args):
        raise TypeError("cannot compile")

    monkeypatch.setattr(_fastloop_compiled, "build", lambda: broken)
    monkeypatch.setattr(kernel, "_STATE", {})
    with pytest.warns(RuntimeWarning, match="could not compile the closed loop"):
        r = fastloop.simulate_batch(veh, hover_trim(veh).x, 0.2, _lqr6(veh), seed=[1])
    assert r.info["engine"] in ("numba", "numpy") and np.all(np.isfinite(r.x))
