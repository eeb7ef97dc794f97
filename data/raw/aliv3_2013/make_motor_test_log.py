#!/usr/bin/env python3
"""Write the SYNTHETIC motor-test log of the aliv3_2013 campaign (seeded, reproducible).

The thesis records no motor test.  This script plays the one a bench would record with the vehicle
hung from a string (or a gimbal) through its centre of gravity, free to rotate about it: each motor,
alone and in turn, is stepped from stopped (900 us, below the ESC's dead zone) to 1200 us while the
gyroscope logs the body rates (what PX4's actuator test and ArduPilot's motor test do, with the rates
logged).  Every number comes from what the thesis PRINTS, not from this project's identification, so
the log is a round trip of the thesis's model:

* geometry and spins: rotor 1 on +x (fixed arm), 2 on -y, 3 on -x, 4 on +y, arm 0.30 m; spins give
  eq. 2.8's Mz = -Q1 + Q2 + Q3 - Q4 (rotors 1, 4 turn cw seen from above, 2, 3 ccw);
* inertia: Table 3.1 (Ixx 0.0367, Iyy 0.0262, Izz 0.0504 kg m^2);
* K_T = 1.40e-5 N s^2/rad^2, K_Q = 4.2e-7 N m s^2/rad^2 (3.2.8);
* RPM/V lines of 3.2.5 (rpm/V = a PWM + b per motor) at the logged battery voltage 12.00 V;
* the motor's first-order lag: 0.05 s (the value the campaign ASSUMES: the thesis identifies none).

Physics written out here (independent of the simulator): thrust T = K_T w^2 along body -z at the hub
r, moment r x (0, 0, -T); a propeller turning ccw seen from above drags the airframe cw seen from
above, i.e. +K_Q w^2 about body z (down); Euler's equations I dw/dt = M - w x (I w) integrated with
RK4 at 1 kHz; the gyroscope samples at 200 Hz with white noise of 0.005 rad/s (seeded) and prints
4 decimals.

Usage: ``python make_motor_test_log.py [--out DIR]`` (rewrites ``motor_test.csv`` identically).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SEED = 7
RPM = 2 * math.pi / 60
ARM = 0.30                                              # m
POS = {"1": (ARM, 0.0, 0.0), "2": (0.0, -ARM, 0.0), "3": (-ARM, 0.0, 0.0), "4": (0.0, ARM, 0.0)}
SPIN = {"1": "cw", "2": "ccw", "3": "ccw", "4": "cw"}   # seen from above (eq. 2.8)
INERTIA = np.array([0.0367, 0.0262, 0.0504])            # kg m^2, Table 3.1
K_T, K_Q = 1.40e-5, 4.2e-7                              # 3.2.8
LINES = {"1": (0.5272, -364.17), "2": (0.5003, -331.63), "3": (0.5180, -341.19), "4": (0.5250, -360.84)}
VOLTAGE = 12.00                                         # V, logged
TAU = 0.05                                              # s, assumed motor lag
PWM_OFF, PWM_STEP = 900, 1200                           # us
FS, DT_SIM = 200.0, 1e-3                                # Hz, s
PRE_S, STEP_S, GAP_S = 0.25, 0.30, 0.45                 # s: before the step, step, rest before the next motor
GYRO_SD = 0.005                                         # rad/s


def _moment(motor: str, w_rotor: float) -> np.ndarray:
    """Body moment [N m] of one rotor turning at ``w_rotor`` [rad/s]."""
    thrust = K_T * w_rotor ** 2
    m = np.cross(np.array(POS[motor]), np.array([0.0, 0.0, -thrust]))
    m[2] += (1.0 if SPIN[motor] == "ccw" else -1.0) * K_Q * w_rotor ** 2
    return m


def _rates(motor: str, t_on: np.ndarray) -> np.ndarray:
    """Body rates [rad/s] at times ``t_on`` [s] after the step (RK4 of Euler's equations)."""
    a, b = LINES[motor]
    w_final = (a * PWM_STEP + b) * VOLTAGE * RPM
    n = int(round(t_on.max() / DT_SIM)) + 1
    w = np.zeros(3)
    out = np.zeros((n, 3))

    def f(t, w):
        m = _moment(motor, w_final * (1 - math.exp(-t / TAU)))
        return (m - np.cross(w, INERTIA * w)) / INERTIA

    for k in range(1, n):
        t = (k - 1) * DT_SIM
        k1 = f(t, w)
        k2 = f(t + DT_SIM / 2, w + DT_SIM / 2 * k1)
        k3 = f(t + DT_SIM / 2, w + DT_SIM / 2 * k2)
        k4 = f(t + DT_SIM, w + DT_SIM * k3)
        w = w + DT_SIM / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = w
    grid = np.arange(n) * DT_SIM
    return np.column_stack([np.interp(t_on, grid, out[:, j]) for j in range(3)])


def rows() -> list[str]:
    """The CSV lines (header first)."""
    rng = np.random.default_rng(SEED)
    lines = ["time [s],motor,pwm [us],voltage [V],gyro_x [rad/s],gyro_y [rad/s],gyro_z [rad/s]"]
    t0 = 0.0
    for motor in sorted(POS):
        n_pre, n_on = int(PRE_S * FS), int(STEP_S * FS)
        t_on = np.arange(1, n_on + 1) / FS
        rates = np.vstack([np.zeros((n_pre, 3)), _rates(motor, t_on)])
        pwm = [PWM_OFF] * n_pre + [PWM_STEP] * n_on
        for k, (p, w) in enumerate(zip(pwm, rates + rng.normal(0.0, GYRO_SD, rates.shape))):
            lines.append(f"{t0 + k / FS:.3f},{motor},{p},{VOLTAGE:.2f},{w[0]:.4f},{w[1]:.4f},{w[2]:.4f}")
        t0 += (n_pre + n_on) / FS + GAP_S
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    (args.out / "motor_test.csv").write_text("\n".join(rows()) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
