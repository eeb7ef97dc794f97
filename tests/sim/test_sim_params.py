"""Reading params.yaml into a Vehicle."""
import copy
import math

import numpy as np
import pytest
import yaml

from sim.plant.params import ParamsError, Vehicle, load_params, read_quantities
from sim.plant.uncertainty import uncertainty_sources


@pytest.fixture()
def tree(params_path):
    with open(params_path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def test_values_in_si(veh):
    assert veh.mass == 1.903
    np.testing.assert_allclose(veh.inertia, [0.0367, 0.0262, 0.0504])
    # the thesis's 0.5272 rpm/(V us), stored in rad/s/(V us)
    assert veh.rpmv_slope[0] == pytest.approx(0.5272 * 2 * math.pi / 60)
    assert veh.rpmv_intercept[2] == pytest.approx(-341.19 * 2 * math.pi / 60)
    assert veh.spin == ("cw", "ccw", "ccw", "cw")              # seen from above
    np.testing.assert_array_equal(veh.yaw_sign, [-1, 1, 1, -1])  # Mz = -Q1 + Q2 + Q3 - Q4 (eq. 2.8)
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


def test_rpm_motor_lines_rejected(tree):
    """params.yaml is SI: an rpm-based motor line is a wrong unit, named with the expected one."""
    t2 = copy.deepcopy(tree)
    m = t2["motors"]["2"]["rpm_per_volt"]
    m["intercept"] = {"value": m["intercept"]["value"] / (2 * math.pi / 60), "unit": "rpm/V"}
    with pytest.raises(ParamsError, match=r"'motors\.2\.rpm_per_volt\.intercept' has unit 'rpm/V', "
                                          r"expected 'rad/s/V'") as e:
        Vehicle.from_dict(t2)
    assert e.value.key == "motors.2.rpm_per_volt.intercept"


def test_noise_power_unit_checked(tree):
    t2 = copy.deepcopy(tree)
    t2["sensors"]["gyroscope"]["spectral_power"]["motors_on"]["y"]["unit"] = "(deg/s)^2/Hz"
    with pytest.raises(ParamsError, match=r"sensors\.gyroscope\.spectral_power\.motors_on\.y"):
        Vehicle.from_dict(t2)


def test_bare_number_is_not_a_quantity(tree):
    t2 = copy.deepcopy(tree)
    t2["vehicle"]["mass"] = 1.903
    with pytest.raises(ParamsError, match=r"'vehicle\.mass' is not a quantity"):
        Vehicle.from_dict(t2)


def test_K_T_and_K_Q_derived_from_C_T_and_C_P(tree):
    """eq. 2.111-2.112, derived in sim.plant.params only: K_T = rho pi r^4 C_T, K_Q = rho pi r^5 C_P."""
    t2 = copy.deepcopy(tree)
    del t2["propeller"]["K_T"], t2["propeller"]["K_Q"]
    v = Vehicle.from_dict(t2)
    assert v.K_T == 1.225 * math.pi * 0.127 ** 4 * 0.0140
    assert v.K_Q == 1.225 * math.pi * 0.127 ** 5 * 0.0033
    assert any("K_T computed as rho*pi*r^4*C_T (eq. 2.111)" in n for n in v.notes)
    q = read_quantities(t2)
    assert q.derived["propeller.K_T"].startswith("rho*pi*r^4*C_T")


def test_uncertainty_sources_live_in_sim_params(tree):
    import sim.stages.montecarlo

    assert sim.stages.montecarlo.uncertainty_sources is uncertainty_sources
    src = uncertainty_sources(tree)
    # ci95 of motor 3's intercept, relative: unit-free, the same as in rpm/V
    assert src["intercept_3"] == pytest.approx((385.0 - 297.4) / 2 / 1.959964 / 341.19, rel=1e-12)
    assert src["K_T"] == pytest.approx(2.0e-7 / 1.4016e-05) and src["noise_baro"] == 0.10
    assert "mass" not in src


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


def test_tilt_block_read_into_the_vehicle(veh):
    """params.yaml vehicle.tilt -> TiltGeometry and ServoModel (the fixture's values = sim's defaults)."""
    from sim.plant.servo import FUTABA_S3003
    from sim.tilt.model import TiltGeometry

    d = TiltGeometry()
    assert isinstance(veh.tilt, TiltGeometry)
    assert (veh.tilt.tilted, veh.tilt.hub_offset) == (d.tilted, d.hub_offset)
    assert veh.tilt.theta_range == d.theta_range and veh.tilt.phi_range == d.phi_range
    assert veh.tilt.sources["hub_offset"].startswith("assumed")
    s = veh.servo
    assert s.name == "Futaba S3003" and s.rate_limit == FUTABA_S3003.rate_limit and s.tau == FUTABA_S3003.tau
    assert s.travel == FUTABA_S3003.travel and s.quantum == pytest.approx(FUTABA_S3003.quantum, rel=1e-15)
    assert "tau" in s.as_dict()["assumed"]
    assert "vehicle.tilt.theta_range" in veh.tilt_assumed
    assert any("tilt geometry/servo values ASSUMED" in n for n in veh.notes)


def test_no_tilt_block_keeps_the_defaults(tree):
    from sim.tilt.model import TiltModel, TiltGeometry, geometry_of, servo_of
    from sim.plant.servo import FUTABA_S3003

    t2 = copy.deepcopy(tree)
    del t2["vehicle"]["tilt"]
    v = Vehicle.from_dict(t2)
    assert v.tilt is None and v.servo is None
    assert geometry_of(v) == TiltGeometry() and servo_of(v) is FUTABA_S3003
    assert TiltModel(v).geom == TiltGeometry()


def test_tilt_values_from_the_file_are_used(tree):
    from sim.tilt.model import TiltModel, rotor_wrench

    t2 = copy.deepcopy(tree)
    t2["vehicle"]["tilt"]["hub_offset"]["value"] = [0.01, -0.02, -0.04]
    t2["vehicle"]["tilt"]["theta_range"]["value"] = [-0.2, 0.4]
    t2["vehicle"]["tilt"]["servo"]["rate_limit"]["value"] = 3.0
    v = Vehicle.from_dict(t2)
    assert v.tilt.hub_offset == (0.01, -0.02, -0.04) and v.tilt.theta_range == (-0.2, 0.4)
    assert v.servo.rate_limit == 3.0
    assert TiltModel(v).geom is v.tilt
    w, a = np.full(4, 600.0), np.array([0.1, 0.05, -0.1, 0.02])
    F1, M1 = rotor_wrench(w, a, v)
    F2, M2 = rotor_wrench(w, a, v, v.tilt)
    assert np.array_equal(M1, M2)
    t2["vehicle"]["tilt"]["theta_range"]["value"] = [0.3, -0.3]
    with pytest.raises(ParamsError, match=r"vehicle\.tilt\.theta_range"):
        Vehicle.from_dict(t2)
    t2["vehicle"]["tilt"]["theta_range"] = {"value": [-30, 30], "unit": "deg"}
    with pytest.raises(ParamsError, match=r"'vehicle\.tilt\.theta_range' has unit 'deg', expected 'rad'"):
        Vehicle.from_dict(t2)
