"""Motor-test criterion: measured angular accelerations against I^-1 E[3:, i] d(w^2), per motor.

Known truth: the allocation column of a rotor at hub r with thrust along body -z is written out here
(M = r x (0, 0, -K_T w^2), Mz = +K_Q w^2 for a rotor turning ccw seen from above), independent of
sim.plant.allocation; the step responses are drawn from the first-order-lag formula with known alpha.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aliv3_ident.identify import motor_test as mt
from campaign_helpers import THESIS_CAMPAIGN

POS = {"1": (0.3, 0.0), "2": (0.0, -0.3), "3": (-0.3, 0.0), "4": (0.0, 0.3)}
SPIN = {"1": -1.0, "2": 1.0, "3": 1.0, "4": -1.0}       # +1: ccw seen from above
K_T, K_Q, INERTIA = 1.4e-5, 4.2e-7, np.array([0.0367, 0.0262, 0.0504])


def _model(pos=POS, spin=SPIN):
    E = np.zeros((6, 4))
    for i, mk in enumerate("1234"):
        x, y = pos[mk]
        E[3:, i] = [-y * K_T, x * K_T, spin[mk] * K_Q]
    return {"rotor_ids": ("1", "2", "3", "4"), "E": E, "inertia": INERTIA, "slope": np.full(4, 0.055),
            "intercept": np.full(4, -38.0), "dead_zone": 950.0, "voltage": 11.1}


def _g(t, tau):
    return t - 2 * tau * (1 - np.exp(-t / tau)) + tau / 2 * (1 - np.exp(-2 * t / tau))


def _log(model, seed=0, sd=0.005):
    """A motor-test table of the TRUE model ``model`` (ROUND TRIP, synthetic)."""
    rng = np.random.default_rng(seed)
    rows, t0 = [], 0.0
    w = (0.055 * 1200 - 38.0) * 12.0
    for i, mk in enumerate(model["rotor_ids"]):
        alpha = np.asarray(model["E"])[3:, i] * w ** 2 / INERTIA
        for k in range(100):
            t = k / 200
            on = t >= 0.25
            rate = alpha * _g(t - 0.25, 0.04) if on else np.zeros(3)
            rate = rate + rng.normal(0, sd, 3)
            rows.append({"time_s": t0 + t, "motor": int(mk), "pwm_us": 1200.0 if on else 900.0, "voltage_V": 12.0,
                         "gyro_x_rad_s": rate[0], "gyro_y_rad_s": rate[1], "gyro_z_rad_s": rate[2]})
        t0 += 1.0
    return pd.DataFrame(rows)


def test_fit_step_recovers_alpha_and_tau():
    t = np.arange(0, 0.25, 0.005)
    y = np.outer(_g(t, 0.06), [2.0, -15.0, 0.8])
    f = mt.fit_step(t, y)
    assert f["alpha"] == pytest.approx([2.0, -15.0, 0.8], rel=1e-2)
    assert f["tau_s"] == pytest.approx(0.06, abs=0.003)


def _crit(true_model, judged_model):
    s = mt.settings({})
    per = mt.measure({"log": _log(true_model)}, {}, judged_model, s)
    return mt.criteria(per, judged_model["rotor_ids"], s)


def test_the_right_model_passes():
    c = _crit(_model(), _model())
    assert all(c[n]["pass"] is True for n in mt.NAMES), {n: c[n]["motors"] for n in mt.NAMES}
    assert abs(c["motor_test_magnitude"]["value"]) < 0.02 and c["motor_test_position"]["value"] < 1.0


def test_mirrored_rotors_2_and_4_fail_the_position_naming_them():
    pos = dict(POS, **{"2": POS["4"], "4": POS["2"]})
    c = _crit(_model(), _model(pos=pos))
    assert c["motor_test_position"]["pass"] is False and c["motor_test_position"]["failed_motors"] == ["2", "4"]
    assert c["motor_test_position"]["value"] == pytest.approx(180, abs=2)
    assert "motor 2, 4" in c["motor_test_position"]["bench_test"]
    assert c["motor_test_spin"]["pass"] is True


def test_exchanged_spins_1_and_2_fail_the_spin_naming_them():
    spin = dict(SPIN, **{"1": SPIN["2"], "2": SPIN["1"]})
    c = _crit(_model(), _model(spin=spin))
    assert c["motor_test_spin"]["pass"] is False and c["motor_test_spin"]["failed_motors"] == ["1", "2"]
    assert abs(c["motor_test_spin"]["value"]) == pytest.approx(2.0, abs=0.1)
    assert c["motor_test_position"]["pass"] is True


def test_a_k_t_scale_error_fails_the_magnitude():
    judged = _model()
    judged["E"] = judged["E"] * 1.3            # K_T and K_Q 30 % high
    c = _crit(_model(), judged)
    assert c["motor_test_magnitude"]["pass"] is False
    assert c["motor_test_magnitude"]["value"] == pytest.approx(1 / 1.3 - 1, abs=0.02)


def test_without_a_log_geometry_is_taken_on_trust():
    c = mt.criteria({}, ("1", "2", "3", "4"), mt.settings({}))
    for n in mt.NAMES:
        assert c[n]["pass"] is None and c[n]["not_checked"] and "taken on trust" in c[n]["why"]


def test_the_default_campaigns_log_is_its_generators_output():
    """The synthetic log is reproducible from its seeded generator (a round trip of the printed model)."""
    import importlib.util

    path = Path(THESIS_CAMPAIGN) / "make_motor_test_log.py"
    spec = importlib.util.spec_from_file_location("make_motor_test_log", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (Path(THESIS_CAMPAIGN) / "motor_test.csv").read_text(encoding="utf-8") == "\n".join(mod.rows()) + "\n"
    # rotor 1 (+x) pitches up (+My), turning cw it yaws the airframe ccw seen from above (-z rate)
    df = pd.read_csv(Path(THESIS_CAMPAIGN) / "motor_test.csv")
    last1 = df[df["motor"] == 1].iloc[-1]
    assert last1["gyro_y [rad/s]"] > 1 and last1["gyro_z [rad/s]"] < 0 and abs(last1["gyro_x [rad/s]"]) < 0.2
    assert math.isclose(df["time [s]"].diff().dropna().min(), 0.005, rel_tol=1e-6)
