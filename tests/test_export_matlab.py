"""The MATLAB export in its real consumer: GNU Octave runs the script and prints the struct back.

Tolerance: exact (the script writes shortest round-trip decimals; Octave reads them to the same double).
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from aliv3_ident.export import build_exports

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
OCTAVE = shutil.which("octave-cli")
pytestmark = pytest.mark.skipif(OCTAVE is None, reason="octave-cli not installed (Debian package 'octave'; .ci/run installs it)")

FIELDS = ["mass", "g", "rho", "inertia", "arm_length", "K_T", "K_Q", "tau", "battery_voltage", "pwm_min", "pwm_max",
          "dead_zone", "quantization", "rotor_position", "yaw_sign", "rpmv_slope", "rpmv_intercept", "omega_max",
          "hover_pwm", "drag", "sensors.sample_rate", "sensors.accel.position", "sensors.gyro.position",
          "sensors.accel.noise_power.motors_on", "sensors.gyro.noise_power.motors_off",
          "sensors.gyro.sigma.motors_on", "sensors.mag.noise_power.motors_on", "sensors.baro.noise_power.theoretical",
          "tilt.rotors", "tilt.hub_offset", "tilt.theta_range", "tilt.phi_range", "tilt.theta_limits",
          "tilt.servo.rate_limit", "tilt.servo.time_constant", "tilt.servo.travel", "tilt.servo.quantum",
          "tilt.servo.supply_voltage", "tilt.servo.stall_torque"]


@pytest.fixture(scope="module")
def octave_values(tmp_path_factory):
    """Run the exported script in Octave; return {field: ndarray} and the status strings it defines."""
    params = yaml.safe_load(FIXTURE.read_text())
    files, _, _ = build_exports(params, "matlab")
    d = tmp_path_factory.mktemp("matlab")
    (d / "thesis_fixture_params.m").write_text(files["thesis_fixture_params.m"])
    prints = ";".join(f"v = aliv3.{f}; printf('{f}|%s|'); printf('%.17g ', size(v)); printf('|'); "
                      f"printf('%.17g ', v); printf('\\n')" for f in FIELDS)
    prints += ";printf('STATUS|%s|%s|%s\\n', aliv3.status.tau, aliv3.status.drag, aliv3.status.K_T)"
    prints += (";printf('SPIN|%s|%s|%s|%s|%s|%s\\n', aliv3.spin{:}, aliv3.tilt.servo.model, "
               "aliv3.status.tilt_servo_stall_torque)")
    r = subprocess.run([OCTAVE, "--no-gui", "--norc", "--quiet", "--eval", f"run('thesis_fixture_params.m'); {prints}"],
                       cwd=d, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = {}
    for line in r.stdout.splitlines():
        parts = line.split("|")
        if parts[0] == "STATUS":
            out["STATUS"] = parts[1:4]
        elif parts[0] == "SPIN":
            out["SPIN"] = parts[1:7]
        elif parts[0] in FIELDS:
            shape = [int(float(x)) for x in parts[1].split()]
            vals = np.array([float(x) for x in parts[2].split()])
            out[parts[0]] = vals.reshape(shape[::-1]).T  # Octave prints column-major
    return out


def test_octave_reads_back_the_rigid_body(octave_values):
    v = octave_values
    assert v["mass"].item() == 1.903 and v["g"].item() == 9.81 and v["rho"].item() == 1.225
    assert np.array_equal(v["inertia"], np.diag([0.0367, 0.0262, 0.0504]))
    assert v["arm_length"].item() == 0.3
    assert v["K_T"].item() == 1.4016e-05 and v["K_Q"].item() == 4.1958e-07
    assert v["tau"].item() == 0.05 and v["battery_voltage"].item() == 11.1
    assert np.array_equal(v["drag"], np.zeros((1, 3)))


def test_octave_reads_back_the_motors(octave_values):
    v = octave_values
    assert np.array_equal(v["rotor_position"], np.array([[0.3, 0, -0.3, 0], [0, -0.3, 0, 0.3], [0, 0, 0, 0]]))
    assert np.array_equal(v["yaw_sign"], [[-1, 1, 1, -1]])       # Mz = -Q1 + Q2 + Q3 - Q4 (thesis eq. 2.8)
    assert np.allclose(v["rpmv_slope"], [[0.5272, 0.5003, 0.5180, 0.5250]], rtol=1e-15, atol=0)   # section 3.2.5
    assert np.allclose(v["rpmv_intercept"], [[-364.17, -331.63, -341.19, -360.84]], rtol=1e-15, atol=0)
    w = 11.1 * (np.array([0.5272, 0.5003, 0.5180, 0.5250]) * 2100 + np.array([-364.17, -331.63, -341.19, -360.84]))
    assert np.allclose(v["omega_max"], [w * 2 * math.pi / 60], rtol=1e-14, atol=0)
    assert np.array_equal(v["hover_pwm"], [[1632.4, 1655.1, 1617.0, 1632.9]])
    assert [v[k].item() for k in ("pwm_min", "pwm_max", "dead_zone", "quantization")] == [900, 2100, 950, 1]


def test_octave_reads_back_the_sensors(octave_values):
    v = octave_values
    assert v["sensors.sample_rate"].item() == 50
    assert np.array_equal(v["sensors.accel.position"], [[0, 0, -0.032]])
    assert np.array_equal(v["sensors.gyro.position"], [[0, 0, -0.032]])
    assert np.array_equal(v["sensors.accel.noise_power.motors_on"], [[0.0212, 0.013, 0.0186]])       # Table 3.12
    assert np.array_equal(v["sensors.gyro.noise_power.motors_off"], [[9.7237e-08, 2.0324e-07, 1.7043e-07]])
    assert np.allclose(v["sensors.gyro.sigma.motors_on"], np.sqrt(np.array([[6.1655e-05, 2.4339e-05, 3.0736e-05]]) * 50),
                       rtol=1e-15, atol=0)
    assert v["sensors.mag.noise_power.motors_on"].item() == 1.5231e-05
    assert v["sensors.baro.noise_power.theoretical"].item() == 0.5


def test_octave_sees_the_status_flags(octave_values):
    assert octave_values["STATUS"] == ["assumed", "defaulted", "identified"]


def test_octave_reads_back_the_spins_and_the_tilt(octave_values):
    v = octave_values
    # spins seen from above; their reaction torques about z down: cw -1, ccw +1 (Mz = -Q1 + Q2 + Q3 - Q4)
    assert v["SPIN"][:4] == ["cw", "ccw", "ccw", "cw"]
    assert v["SPIN"][4:] == ["Futaba S3003", "assumed"]
    lim = math.radians(30.0)
    assert np.array_equal(v["tilt.rotors"], [[2, 4]]) and np.array_equal(v["tilt.hub_offset"], [[0, 0, 0]])
    assert np.array_equal(v["tilt.theta_range"], [[-lim, lim]]) and np.array_equal(v["tilt.phi_range"], [[-lim, lim]])
    assert np.array_equal(v["tilt.theta_limits"], [[-lim, lim]])
    assert v["tilt.servo.rate_limit"].item() == math.radians(60.0) / 0.23
    assert v["tilt.servo.time_constant"].item() == 0.04 and v["tilt.servo.travel"].item() == math.pi
    assert v["tilt.servo.quantum"].item() == 0.0015707963267948964
    assert v["tilt.servo.supply_voltage"].item() == 4.8 and v["tilt.servo.stall_torque"].item() == 0.3138
