"""Reading params.yaml into a Vehicle."""
import copy
import math

import numpy as np
import pytest
import yaml

from sim.params import ParamsError, Vehicle, load_params


@pytest.fixture()
def tree(params_path):
    with open(params_path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def test_values_in_si(veh):
    assert veh.mass == 1.903
    np.testing.assert_allclose(veh.inertia, [0.0367, 0.0262, 0.0504])
    # 0.5272 rpm/(V us) -> rad/s/(V us)
    assert veh.rpmv_slope[0] == pytest.approx(0.5272 * 2 * math.pi / 60)
    assert veh.rpmv_intercept[2] == pytest.approx(-341.19 * 2 * math.pi / 60)
    assert veh.spin == ("ccw", "cw", "cw", "ccw")
    np.testing.assert_allclose(veh.yaw_sign, [-1, 1, 1, -1])  # Mz = -Q1 + Q2 + Q3 - Q4
    np.testing.assert_allclose(veh.accel_position, [0, 0, -0.032])
    assert veh.tau == 0.05 and veh.tau_assumed
    assert any("ASSUMED" in n for n in veh.notes)
    assert veh.noise_psd["motors_on"]["accel"][0] == 0.0212
    # no 'theoretical' magnetometer power in the file: documented fallback
    assert veh.noise_psd["theoretical"]["mag"] == veh.noise_psd["motors_off"]["mag"]


def test_missing_key_is_named(tree):
    del tree["vehicle"]["inertia"]["Iyy"]
    with pytest.raises(ParamsError, match=r"missing key 'vehicle\.inertia\.Iyy'"):
        Vehicle.from_dict(tree)


def test_missing_motor_key_is_named(tree):
    del tree["motors"]["3"]["rpm_per_volt"]["slope"]
    with pytest.raises(ParamsError, match=r"motors\.3\.rpm_per_volt\.slope"):
        Vehicle.from_dict(tree)


def test_wrong_unit_rejected(tree):
    tree["vehicle"]["mass"]["unit"] = "g"
    with pytest.raises(ParamsError, match=r"'vehicle\.mass' has unit 'g'"):
        Vehicle.from_dict(tree)


def test_rad_s_motor_lines_accepted(tree):
    t2 = copy.deepcopy(tree)
    for k in "1234":
        m = t2["motors"][k]["rpm_per_volt"]
        m["slope"] = {"value": m["slope"]["value"] * 2 * math.pi / 60, "unit": "rad/s/(V*us)"}
        m["intercept"] = {"value": m["intercept"]["value"] * 2 * math.pi / 60, "unit": "rad/s/V"}
    a, b = Vehicle.from_dict(tree), Vehicle.from_dict(t2)
    np.testing.assert_allclose(a.rpmv_slope, b.rpmv_slope)


def test_replace_for_monte_carlo(veh):
    heavy = veh.replace(mass=2.0)
    assert heavy.mass == 2.0 and veh.mass == 1.903
    with pytest.raises(Exception):
        veh.mass = 3.0  # frozen
    with pytest.raises(ParamsError):
        veh.replace(mass=-1.0)


def test_missing_file():
    with pytest.raises(FileNotFoundError):
        load_params("/nonexistent/params.yaml")
