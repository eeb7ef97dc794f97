"""The tilt-rotor plant steps: compiled and on Python floats the same equations, and the physics right."""

import numpy as np
import pytest

from sim.tilt import plant
from sim.tilt.control import design_tilt, run_tilt_scenario
from sim.tilt.model import TiltModel


@pytest.fixture(scope="module")
def design(veh):
    return design_tilt(veh)


def _short(design, name, seed=3):
    return run_tilt_scenario(design, name, seed=seed, duration=1.5)


@pytest.mark.parametrize("name", ["yaw_step", "forward", "position_hold"])
def test_compiled_and_python_plants_fly_the_same_trajectory(design, name, monkeypatch):
    if plant.backend() != "numba":
        pytest.skip("numba not available: only the Python plant runs")
    fast = _short(design, name)
    monkeypatch.setattr(plant, "_kernel", lambda: None)
    slow = _short(design, name)
    assert plant.backend() == "python"
    for k in ("x", "omega", "tilt", "u"):
        np.testing.assert_allclose(fast[k], slow[k], rtol=0, atol=1e-9, err_msg=k)
    assert np.abs(fast["x"][-1] - fast["x"][0]).max() > 1e-3       # the scenario did move the vehicle


def _rk4_oracle(model, y, wc, ac, n, tau, tau_s, rate, h):
    """One RK4 step written from the model's own derivative (TiltModel.f on numpy arrays)."""
    def f(s):
        x, w, a = s[:12], s[12:12 + n], s[12 + n:]
        dx = model.f(x, w, a)
        dw = (wc - w) / tau
        da = np.clip((ac - a) / tau_s, -rate, rate)
        return np.concatenate([dx, dw, da])

    k1 = f(y)
    k2 = f(y + 0.5 * h * k1)
    k3 = f(y + 0.5 * h * k2)
    k4 = f(y + h * k3)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_one_step_equals_rk4_of_the_batched_model(veh, design):
    """The stepped equations against RK4 written here on TiltModel.f (numpy rows, the linearisation's model)."""
    model = TiltModel(veh, design.geom)
    n = veh.n_rotors
    rng = np.random.default_rng(0)
    x = design.lin.x0 + rng.normal(0, 0.05, 12)
    w = design.lin.omega0 * (1 + rng.normal(0, 0.02, n))
    a = np.array([0.1, -0.05, -0.08, 0.04])
    y = np.concatenate([x, w, a])
    wc, ac = w * 1.03, np.array([0.3, 0.0, -0.3, 0.2])        # the second tilt hits the rate limit
    tau, tau_s, rate, h = 0.05, 0.08, 2.0, 2e-3
    want = _rk4_oracle(model, y.copy(), wc, ac, n, tau, tau_s, rate, h)
    got = y.copy()
    plant.advance(got, wc, ac, model._c, np.asarray(model._prm, float), n, tau, tau_s, rate, h, 1)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert np.abs(got - y).max() > 1e-4


def test_level_hover_trim_stays_put(veh, design):
    """At the hover trim with untilted rotors nothing moves (rigid body + wrench balance)."""
    model = TiltModel(veh, design.geom)
    n = veh.n_rotors
    y = np.concatenate([design.lin.x0, design.lin.omega0, np.zeros(4)])
    y0 = y.copy()
    plant.advance(y, design.lin.omega0.copy(), np.zeros(4), model._c, np.asarray(model._prm, float), n, 0.05,
                  0.08, 2.0, 2e-3, 50)
    np.testing.assert_allclose(y, y0, rtol=0, atol=1e-9)


def test_a_hexacopter_with_two_tilting_rotors_designs_and_flies_its_tilt_loop(monkeypatch):
    """The tilt loop is sized by the vehicle: 6 PWM + 4 tilt inputs, its LQR stable, and a forward
    scenario flown compiled and on Python floats alike."""
    from vehicle_helpers import multirotor, ring
    from sim.plant.swivel import TiltGeometry

    hexa = multirotor(ring(6, 0.3), ["cw", "ccw"] * 3)
    d = design_tilt(hexa, TiltGeometry(tilted=(1, 4)))
    assert d.K.shape == (6 + 4, 12) and d.settings.R == (0.01,) * 6 + (20.0,) * 4
    assert np.abs(d.poles).max() < 1.0
    fast = run_tilt_scenario(d, "forward", duration=3.0)
    assert fast["omega"].shape[1] == 6 and np.isfinite(fast["x"]).all()
    assert fast["x"][-1, 6] > 0.05                                  # it moved forward
    if plant.backend() == "numba":
        monkeypatch.setattr(plant, "_kernel", lambda: None)
        slow = run_tilt_scenario(d, "forward", duration=3.0)
        np.testing.assert_allclose(fast["x"], slow["x"], rtol=0, atol=1e-9)
