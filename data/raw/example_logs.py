"""Writer of the example campaigns' SYNTHETIC bench logs from a known truth (each campaign's make_logs.py
holds its vehicle's ``TRUTH`` and calls :func:`write_logs`; seeded, so a rerun rewrites them identically).

What is drawn or rounded (the noise a round trip must allow):

* ``inertia_oscillations.csv`` — free oscillations on a torsion rig of stiffness ``k``: the calibration
  prism, the empty rig, the vehicle about x, y, z.  Periods printed to 1 ms, amplitudes to 0.25 deg.
* ``pwm_rpm_per_volt.csv`` — per motor and PWM: RPM/V of the line plus N(0, ``rpmv_sd``) rpm/V
  (printed to 0.1), battery voltage (to 0.01 V), thrust K_T w^2 (to 1 g), current K_Q w^3 / V (electrical
  power, to 0.01 A).
* ``noise_imu.csv``, ``noise_mag.csv``, ``noise_baro.csv`` — a static record at 10 Hz, white Gaussian
  noise of the standard deviations of ``COMMON``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RPM = 2 * math.pi / 60                  # rad/s per rpm
G = 9.81

#: The part of the truth both example vehicles share: one motor/propeller type, the bench and the sensors.
COMMON = {
    "rpmv_sd_rpm_V": 1.0,
    "pwm_us": [1150, 1250, 1350, 1450, 1550, 1650, 1750, 1850],
    "radius_m": 0.127,
    "air_density_kg_m3": 1.225,
    "C_T": 0.0120,
    "C_P": 0.0036,                      # electrical: V I = rho pi r^5 C_P w^3
    "voltage_V": (12.30, 0.0006),       # battery voltage 12.30 V - 0.0006 V/us (PWM - 1150 us)
    "noise_rate_hz": 10.0,
    "noise_samples": 150,
    "noise_sd": {"gyro_rad_s": 0.002, "acc_m_s2": 0.02, "mag_uT": 0.3, "press_Pa": 3.0},
}


def truth(vehicle: dict) -> dict:
    """``COMMON`` with the vehicle's own truth, and K_T = rho pi r^4 C_T, K_Q = rho pi r^5 C_P."""
    t = {**COMMON, **vehicle}
    t["K_T"] = t["air_density_kg_m3"] * math.pi * t["radius_m"] ** 4 * t["C_T"]
    t["K_Q"] = t["air_density_kg_m3"] * math.pi * t["radius_m"] ** 5 * t["C_P"]
    return t


def _round(x, step):
    return np.round(np.asarray(x, float) / step) * step


def inertia_rows(t: dict) -> list[str]:
    """Table rows ``setup;A0;A1;T`` of the free oscillations (I = k / (w_d^2 + gamma^2))."""
    k = t["rig_stiffness_N_m_rad"]
    total = {"prism": t["prism_inertia_kg_m2"], "structure": t["rig_inertia_kg_m2"]}
    total.update({ax: t["rig_inertia_kg_m2"] + v for ax, v in t["inertia_kg_m2"].items()})
    rows = ["setup,A0 [deg],A1 [deg],T [s]"]
    for setup, inertia in total.items():
        gam = t["decay_1_s"][setup]
        period = 2 * math.pi / math.sqrt(k / inertia - gam ** 2)
        a0 = t["amplitude_deg"]
        a1 = a0 * math.exp(-gam * period)
        rows.append(f"{setup},{a0:.2f},{float(_round(a1, t['amplitude_resolution_deg'])):.2f},"
                    f"{float(_round(period, t['period_resolution_s'])):.3f}")
    return rows


def motor_rows(t: dict, rng) -> list[str]:
    """Table A.5-style rows per motor and PWM: RPM/V, thrust, current, voltage."""
    rows = ["motor,PWM [us],RPM/V [rpm/V],thrust [g],current [A],voltage [V]"]
    v0, dv = t["voltage_V"]
    for mk, (a, b) in t["lines_rpm"].items():
        for pwm in t["pwm_us"]:
            rpmv = a * pwm + b + rng.normal(0.0, t["rpmv_sd_rpm_V"])
            volt = v0 - dv * (pwm - 1150)
            w = rpmv * RPM * volt
            thrust_g = t["K_T"] * w ** 2 / G * 1000
            current = t["K_Q"] * w ** 3 / volt
            rows.append(f"{mk},{pwm},{rpmv:.1f},{thrust_g:.0f},{current:.2f},{volt:.2f}")
    return rows


def noise_tables(t: dict, rng) -> dict[str, list[str]]:
    """Static sensor records (time in s, SI-suffixed columns) of ``noise_samples`` rows each."""
    n, fs, sd = t["noise_samples"], t["noise_rate_hz"], t["noise_sd"]
    time = np.arange(n) / fs
    gyro = rng.normal(0.0, sd["gyro_rad_s"], (n, 3))
    acc = rng.normal(0.0, sd["acc_m_s2"], (n, 3)) + [0.0, 0.0, -G]
    mag = rng.normal(0.0, sd["mag_uT"], (n, 3)) + [20.0, 2.0, 40.0]
    press = rng.normal(0.0, sd["press_Pa"], n) + 101000.0
    imu = ["t_s,gx_rad_s,gy_rad_s,gz_rad_s,ax_m_s2,ay_m_s2,az_m_s2"]
    imu += [f"{ti:.1f}," + ",".join(f"{x:.5f}" for x in g) + "," + ",".join(f"{x:.4f}" for x in a)
            for ti, g, a in zip(time, gyro, acc)]
    mg = ["t_s,mx_uT,my_uT,mz_uT"] + [f"{ti:.1f}," + ",".join(f"{x:.2f}" for x in m) for ti, m in zip(time, mag)]
    baro = ["t_s,press_Pa"] + [f"{ti:.1f},{p:.2f}" for ti, p in zip(time, press)]
    return {"noise_imu.csv": imu, "noise_mag.csv": mg, "noise_baro.csv": baro}


def write_logs(t: dict, out: Path) -> None:
    """Write every log of an example campaign with truth ``t`` into ``out``."""
    rng = np.random.default_rng(t["seed"])
    files = {"inertia_oscillations.csv": inertia_rows(t), "pwm_rpm_per_volt.csv": motor_rows(t, rng)}
    files.update(noise_tables(t, rng))
    for name, rows in files.items():
        (out / name).write_text("\n".join(rows) + "\n", encoding="utf-8")
