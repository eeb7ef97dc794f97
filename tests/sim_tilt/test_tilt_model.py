"""Tilt-rotor model: exact reduction to sim.plant.model at zero tilt, wrench against thesis 2.3.2, wrong models caught."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.control.linearize import linearize
from sim.plant.model import dynamics, hover_trim
from sim.tilt.model import TiltGeometry, TiltModel, levelled_trims, linearize_tilt, rotor_wrench


def test_zero_tilt_derivative_equals_existing_model(veh):
    rng = np.random.default_rng(7)
    x = rng.normal(size=(200, 12)) * 0.6
    w = rng.uniform(200.0, 800.0, (200, 4))
    m = TiltModel(veh, TiltGeometry(hub_offset=(0.0, 0.0, -0.05)))       # axial offset: no moment
    ref = dynamics(x, w, veh)
    assert np.abs(m.f(x, w, np.zeros(4)) - ref).max() <= 1e-12 * np.abs(ref).max()
    for k in range(5):
        fs = np.array(m.f_scalar(x[k].tolist(), w[k].tolist(), [0.0] * 4))
        assert np.allclose(fs, ref[k], rtol=0, atol=1e-12 * np.abs(ref).max())


def test_scalar_path_equals_vectorised_path_with_tilt(veh):
    rng = np.random.default_rng(3)
    m = TiltModel(veh, TiltGeometry(hub_offset=(0.01, -0.02, -0.04)))
    for _ in range(10):
        x, w, a = rng.normal(size=12) * 0.5, rng.uniform(300, 700, 4), rng.normal(size=4) * 0.4
        assert np.allclose(m.f_scalar(x.tolist(), w.tolist(), a.tolist()), m.f(x, w, a), rtol=0, atol=1e-12)


def test_zero_tilt_trim_and_linear_model_equal_existing(veh):
    lin, lt = linearize(veh), linearize_tilt(veh)
    assert np.array_equal(lt.x0, hover_trim(veh).x)
    assert np.allclose(lt.u0[:4], hover_trim(veh).pwm, rtol=0, atol=1e-12)
    for M in "ABCD":
        a = getattr(lin, M)
        b = getattr(lt, M)[: a.shape[0], : a.shape[1]]
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max()), M
    rows = {(r["motion"], r["equation"]): r for r in levelled_trims(veh)}
    assert rows[("hover", "2.10")]["status"] == "matches"


def test_wrench_is_r_cross_f_minus_tilted_reaction(veh):
    """Independent rebuild with scipy rotations: F = T R e, M = (p + R h) x F - s Q R e, e = -z."""
    rng = np.random.default_rng(11)
    h = np.array([0.02, -0.01, -0.03])
    geom = TiltGeometry(hub_offset=tuple(h))
    for _ in range(10):
        w, a = rng.uniform(300, 700, 4), rng.normal(size=4) * 0.4
        F, M = rotor_wrench(w, a, veh, geom)
        Fr, Mr = np.zeros(3), np.zeros(3)
        for i in range(4):
            R = np.eye(3)
            if i in (1, 3):
                k = (i - 1) // 2
                R = Rotation.from_euler("YX", [a[2 * k], a[2 * k + 1]]).as_matrix()
            d = R @ [0, 0, -1.0]
            r = veh.rotor_positions[i] + (R @ h if i in (1, 3) else 0.0)
            f = veh.K_T * w[i] ** 2 * d
            Fr += f
            Mr += np.cross(r, f) - veh.yaw_sign[i] * veh.K_Q * w[i] ** 2 * d
        assert np.allclose(F, Fr, atol=1e-12) and np.allclose(M, Mr, atol=1e-12)


def _thesis_mismatch(model, veh):
    """Largest difference to the force/moment balances printed in 2.3.2 (forward 2.18-2.23, yaw
    2.36-2.41, lateral 2.56 reaction terms), with d/2 = l and theta(thesis) = -theta here for rotor 2
    (both cases) and rotor 4 (forward), +theta here for rotor 4 (yaw)."""
    l, Re = veh.arm_length, veh.K_Q / veh.K_T
    err = 0.0
    rng = np.random.default_rng(5)
    for _ in range(5):
        w = rng.uniform(450, 650, 4)
        T = veh.K_T * w ** 2
        Q = Re * T
        t2, t4 = rng.uniform(0.05, 0.4, 2)
        # forward: both rotors tilted forward by t2, t4 (thesis sign)
        F, M = rotor_wrench(w, [-t2, 0, -t4, 0], veh, model.geom, model.tilt_reaction, model.sign)
        Fx = T[1] * math.sin(t2) + T[3] * math.sin(t4)                                  # 2.18
        Fz = T[0] + T[1] * math.cos(t2) + T[2] + T[3] * math.cos(t4)                     # 2.20
        Mx = T[1] * math.cos(t2) * l - Q[1] * math.sin(t2) - T[3] * math.cos(t4) * l + Q[3] * math.sin(t4)
        Mz = (-Q[0] + Q[1] * math.cos(t2) + Q[2] - Q[3] * math.cos(t4)
              + T[1] * math.sin(t2) * l - T[3] * math.sin(t4) * l)                       # 2.23
        err = max(err, abs(F[0] - Fx), abs(-F[2] - Fz), abs(M[0] - Mx), abs(M[2] - Mz))
        # yaw: rotor 4 counted the other way (2.36-2.41)
        F, M = rotor_wrench(w, [-t2, 0, t4, 0], veh, model.geom, model.tilt_reaction, model.sign)
        Fx = T[1] * math.sin(t2) - T[3] * math.sin(t4)                                  # 2.36
        Mx = -Q[1] * math.sin(t2) - Q[3] * math.sin(t4) + (T[1] * math.cos(t2) - T[3] * math.cos(t4)) * l
        Mz = (-Q[0] + Q[1] * math.cos(t2) + Q[2] - Q[3] * math.cos(t4)
              + T[1] * math.sin(t2) * l + T[3] * math.sin(t4) * l)                       # 2.41
        err = max(err, abs(F[0] - Fx), abs(M[0] - Mx), abs(M[2] - Mz))
    return err


def test_wrench_matches_the_thesis_balances(veh):
    assert _thesis_mismatch(TiltModel(veh), veh) < 1e-12


@pytest.mark.parametrize("wrong", [{"tilt_reaction": False}, {"sign": -1.0}])
def test_a_wrong_model_is_detected(veh, wrong):
    """Reaction torque left along body z, or the tilt sign flipped: the thesis balances fail."""
    assert _thesis_mismatch(TiltModel(veh, **wrong), veh) > 1e-3


def test_trims_against_closed_forms(veh):
    rows = levelled_trims(veh)
    by = {(r["motion"], r["equation"]): r for r in rows}
    for key in [("lateral", "2.34"), ("lateral", "2.35"), ("yaw", "2.44")]:
        assert by[key]["status"] == "matches", key
    # 2.17 lacks the mass on dW/dt, 2.45 a 1/cos(theta2): both flagged, with the corrected value in the note
    assert by[("climb", "2.17")]["status"] == "differs"
    assert by[("yaw", "2.45")]["status"] == "differs"
    r = by[("yaw", "2.45")]
    assert r["ours"] == pytest.approx(r["thesis"] / math.cos(math.atan(by[("yaw", "2.44")]["thesis"])), rel=1e-9)
    assert abs(by[("climb", "2.17")]["ours"] - veh.mass * (veh.gravity + 1.0) / 4) < 1e-9


def test_wrong_model_breaks_the_trim_checks(veh):
    rows = levelled_trims(veh, model=TiltModel(veh, tilt_reaction=False))
    by = {(r["motion"], r["equation"]): r for r in rows}
    assert by[("yaw", "2.44")]["status"] == "differs"
