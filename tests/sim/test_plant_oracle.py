"""The one plant against an independent numpy oracle, and N-rotor vehicles (quad '+', X, hexa, tilted axes).

The oracle below is written in matrix form (rotation matrix, cross products, inertia tensor), straight
from the rigid-body equations, without the effectiveness matrix or the component-wise code of
sim.plant.equations: the simulator's trajectories must agree with it to 1e-9.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim.control.linearize import controllability, linearize
from sim.control.lqr import STATES6_INDEX, LQRController, input_weight, lqr
from sim.control.linearize import reduce_to_6
from sim.plant.allocation import effectiveness, hover_thrusts
from sim.plant.model import MotorOptions, TrimError, dynamics, hover_trim, trim_limits
from sim.plant.params import Vehicle
from sim.plant.simulate import OpenLoop, simulate
from sim.plant.sensors import SensorOptions

from vehicle_helpers import multirotor as _vehicle, ring, thesis_tree as _tree


# --------------------------------------------------------------------------- the oracle
def oracle_deriv(x, w, v: Vehicle):
    """dx/dt from the rigid-body equations in matrix form (independent of sim.plant.equations)."""
    vel, rate, ang = x[0:3], x[3:6], x[9:12]
    ph, th, ps = ang
    Rz = np.array([[math.cos(ps), -math.sin(ps), 0], [math.sin(ps), math.cos(ps), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(ph), -math.sin(ph)], [0, math.sin(ph), math.cos(ph)]])
    R_ib = Rz @ Ry @ Rx                                          # body -> NED
    axes = v.axes
    T = v.K_T * w ** 2
    F = (T[:, None] * axes).sum(0)
    M = np.cross(v.rotor_positions, T[:, None] * axes).sum(0) - ((v.yaw_sign * v.K_Q * w ** 2)[:, None] * axes).sum(0)
    I = np.diag(v.inertia)
    g_body = R_ib.T @ np.array([0.0, 0.0, v.gravity])
    dvel = F / v.mass + g_body - np.cross(rate, vel) - v.drag / v.mass * vel
    drate = np.linalg.solve(I, M - np.cross(rate, I @ rate))
    dpos = R_ib @ vel
    Tm = np.array([[1, math.sin(ph) * math.tan(th), math.cos(ph) * math.tan(th)],
                   [0, math.cos(ph), -math.sin(ph)],
                   [0, math.sin(ph) / math.cos(th), math.cos(ph) / math.cos(th)]])
    return np.concatenate([dvel, drate, dpos, Tm @ rate])


def oracle_simulate(v: Vehicle, x0, duration, pwm_fn, plant_rate=500.0, control_rate=50.0):
    """RK4 at the plant rate, PWM from ``pwm_fn(x)`` at the control rate, ideal motor line (no limits)."""
    h = 1.0 / plant_rate
    every = int(round(plant_rate / control_rate))
    x = np.array(x0, float)
    out = [x.copy()]
    for j in range(int(round(duration * plant_rate))):
        if j % every == 0:
            w = np.maximum(v.battery_voltage * (v.rpmv_slope * pwm_fn(x) + v.rpmv_intercept), 0.0)
        k1 = oracle_deriv(x, w, v)
        k2 = oracle_deriv(x + 0.5 * h * k1, w, v)
        k3 = oracle_deriv(x + 0.5 * h * k2, w, v)
        k4 = oracle_deriv(x + h * k3, w, v)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


VEHICLES = {
    "aliv3": lambda: Vehicle.from_dict(_tree()),
    "x_quad": lambda: _vehicle(ring(4, 0.25, 45.0), ["ccw", "cw", "ccw", "cw"]),
    "hexa": lambda: _vehicle(ring(6, 0.3), ["cw", "ccw"] * 3),
    "octo": lambda: _vehicle(ring(8, 0.35, 22.5), ["cw", "ccw"] * 4),
    "canted_hexa": lambda: _vehicle(ring(6, 0.3), ["cw", "ccw"] * 3,
                                    axes=[(0.1 * c * math.sin(a), -0.1 * c * math.cos(a), -1.0)
                                          for a, c in zip(np.radians(60.0 * np.arange(6)), [1, -1] * 3)]),
}


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_derivative_equals_the_oracle(name):
    v = VEHICLES[name]()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(size=12) * [1, 1, 1, 0.5, 0.5, 0.5, 1, 1, 1, 0.3, 0.3, 1]
        w = rng.uniform(300, 700, v.n_rotors)
        np.testing.assert_allclose(dynamics(x, w, v), oracle_deriv(x, w, v), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("engine", ["auto", "numpy"])
@pytest.mark.parametrize("name", ["aliv3", "hexa", "canted_hexa"])
def test_closed_loop_trajectory_equals_the_oracle(name, engine):
    """A 3 s LQR flight from a tilted start: the simulator within 1e-9 of the oracle (ideal motor line)."""
    v = VEHICLES[name]()
    tr = hover_trim(v)
    lin6 = reduce_to_6(linearize(v))
    K = lqr(lin6.A, lin6.B, np.diag([50.0, 100, 100, 100, 250, 250]), input_weight(v.n_rotors)).K
    ctrl = LQRController(K, tr.pwm, STATES6_INDEX)
    x0 = tr.x.copy()
    x0[9], x0[10], x0[3] = 0.1, -0.05, 0.2
    sim = simulate(v, x0, 3.0, ctrl, motors=MotorOptions.ideal(), sensors=SensorOptions(ideal=True),
                   engine=engine, measure=False)
    ref = oracle_simulate(v, x0, 3.0, lambda x: ctrl(0.0, None, x[None, :])[0])
    assert np.abs(sim.x[0] - ref).max() < 1e-9
    assert abs(sim.x[0, -1, 9]) < 0.02                     # and it did level out


def test_effectiveness_of_a_hexacopter_by_hand():
    r = ring(6, 0.3)
    s = np.array([-1.0, 1.0] * 3)
    E = effectiveness(r, s, 2e-5, 3e-7)
    for i in range(6):
        x, y = r[i, :2]
        np.testing.assert_allclose(E[:, i], [0, 0, -2e-5, -2e-5 * y, 2e-5 * x, s[i] * 3e-7], atol=1e-18)


def test_hover_of_an_asymmetric_plus_quad_balances_the_moments():
    """A '+' quad (opposite rotors spin alike) with rotor 1 at 0.27 m, rotor 3 at 0.30 m: T1/T3 = 0.30/0.27."""
    pos = [(0.27, 0, 0), (0, -0.3, 0), (-0.3, 0, 0), (0, 0.3, 0)]
    v = _vehicle(pos, ["cw", "ccw", "cw", "ccw"])
    tr = hover_trim(v)
    assert tr.thrust[0] / tr.thrust[2] == pytest.approx(0.30 / 0.27, rel=1e-9)
    assert tr.thrust.sum() == pytest.approx(v.mass * v.gravity, rel=1e-12)
    assert tr.thrust[1] == pytest.approx(tr.thrust[3], rel=1e-9)
    sol = hover_thrusts(v.effectiveness, v.K_T, v.mass * v.gravity)
    assert sol.method == "unique" and sol.rank == 4


def test_asymmetric_aliv3_hovers_only_on_two_rotors():
    """The ALIV3's spins (1, 4 cw; 2, 3 ccw) with rotor 1 at 0.27 m: Mz and My leave T1 = T3 = 0.

    The hover then needs rotors 1 and 3 below their dead zone, which :func:`trim_limits` names (or no
    positive trim at all): never a silent trim at 1e-13 N.
    """
    pos = [(0.27, 0, 0), (0, -0.3, 0), (-0.3, 0, 0), (0, 0.3, 0)]
    v = _vehicle(pos, ["cw", "ccw", "ccw", "cw"])
    sol = hover_thrusts(v.effectiveness, v.K_T, v.mass * v.gravity)
    assert sol.rank == 4 and abs(sol.thrust[0]) < 1e-9 and abs(sol.thrust[2]) < 1e-9
    try:
        tr = hover_trim(v)
    except TrimError:
        return
    msgs = trim_limits(v, tr)
    assert [m.split(":")[0] for m in msgs] == ["rotor 1", "rotor 3"]


def test_hexacopter_hovers_with_equal_shares_and_is_controllable():
    v = VEHICLES["hexa"]()
    tr = hover_trim(v)
    np.testing.assert_allclose(tr.thrust, v.mass * v.gravity / 6, rtol=1e-12)
    lin = linearize(v)
    assert lin.B.shape == (12, 6) and lin.input_names == tuple(f"PWM{i}" for i in "123456")
    assert controllability(lin.A, lin.B).rank == 12             # yaw by the alternating spins
    assert trim_limits(v, tr) == []


def test_x_quad_is_controllable_and_the_aliv3_is_not():
    assert controllability(*(lambda m: (m.A, m.B))(linearize(VEHICLES["x_quad"]()))).rank == 12
    assert controllability(*(lambda m: (m.A, m.B))(linearize(VEHICLES["aliv3"]()))).rank == 10


def test_a_rotor_that_would_have_to_pull_has_no_trim():
    """All rotors on one side of the CG: no positive thrusts balance the weight."""
    v = _vehicle([(0.1, 0.2, 0), (0.1, -0.2, 0), (0.3, 0.2, 0), (0.3, -0.2, 0)], ["cw", "ccw", "ccw", "cw"])
    with pytest.raises(TrimError, match="pull|cannot balance"):
        hover_trim(v)


def test_trim_outside_the_pwm_range_is_named_by_rotor():
    v = Vehicle.from_dict(_tree())
    heavy = v.replace(mass=v.mass * 4)
    msgs = trim_limits(heavy, hover_trim(heavy))
    assert len(msgs) == 4 and all("above pwm_max" in m for m in msgs) and msgs[0].startswith("rotor 1")
    light = v.replace(mass=v.mass * 0.05)
    assert all("below the dead zone" in m for m in trim_limits(light, hover_trim(light)))


def test_open_loop_hexa_hover_holds_still():
    v = VEHICLES["hexa"]()
    tr = hover_trim(v)
    sim = simulate(v, tr.x, 2.0, OpenLoop(tr.pwm), motors=MotorOptions.ideal(), measure=False)
    assert np.abs(sim.x[0, -1] - tr.x).max() < 1e-9
    assert sim.omega.shape == (1, 1001, 6)
    assert list(sim.frame(0).columns[-2:]) == ["pwm5_us", "pwm6_us"]
