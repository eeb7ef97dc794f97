#!/usr/bin/env python3
"""Write the SYNTHETIC sensor-noise logs of the aliv3_2013 campaign (seeded, reproducible).

The thesis publishes no raw noise logs, only the spectral powers of Tables 3.11-3.15.  This script
draws records with those powers and writes them exactly as the Appendix E Arduino sketches print them:
raw 12-bit ADC counts for the IMU, ``heading Mag_Y Mag_X Mag_Z`` for the compass (header glued to the
first record, as the sketch prints it without a newline), integer pressure for the barometer, CRLF line
ends from ``Serial.println``, and, in every motors-on capture, the echo of the operator typing the
PWM command ``1500a`` (illustrative value; the thesis does not say) at the start.

What is drawn (and why):

* The thesis computes ``Pow = sigma^2/f`` with f = 50 Hz for every sensor (its theoretical powers all
  use 50 Hz).  The target per-sample variance is therefore ``sigma^2 = Pow * 50 Hz`` in every log,
  including the 10 Hz compass and 20 Hz barometer: the campaign's ``settings.noise.rate: thesis``
  recovers the printed numbers.
* The thesis's numbers are variances of what the logger printed: ADC counts (IMU), integer Pa
  (barometer) and headings computed from integer magnetometer counts.  So the target is the variance
  of the QUANTIZED values: the analog Gaussian noise sigma_a is solved (exact moments of a rounded
  Gaussian) so that the expected variance of the rounded counts equals the target, around a fixed
  zero output (gyros 1.35 V, accelerometer x/y 1.65 V = Vs/2, z 1.65 V + 1 g; 12-bit LSB 3.3/4096 V).
  The motors-off gyro and accelerometer x/y targets are 0.31-0.54 LSB: at that level the counts'
  variance depends on where the zero falls between two ADC levels, so the analog noise is NOT
  identifiable (the stage says so); only the counts' variance, which is what the thesis printed, is.
* Motors-on vibration is drawn as white Gaussian noise (the thesis gives only sigma).
* Record lengths give a relative standard error of the variance ``sqrt((kurtosis - 1)/n)`` of at most
  about 3.4 % (the near-floor quantized channels have a kurtosis of up to ~7), so 10 % is ~3 standard
  errors: IMU 120 s (motors off) / 60 s (on) at 21 ms, compass 180 s at 101 ms, barometer 90 s at 51 ms
  (the sketches' ``millis() - timer > 20/100/50`` tests fire 1 ms after the threshold).
* The barometer's mean pressure is 100.6 kPa: the thesis's altitude/pressure power ratios (Tables
  3.14/3.15: 0.0012/0.1663 and 0.0030/0.4269, with their printed digits) need |dZ/dp| between
  0.0832 and 0.0845 m/Pa through eq. 2.105, i.e. a station pressure of about 99.8-101.4 kPa.
* The compass: horizontal field 0.25 gauss, vertical 0.38 gauss (HMC5843 default gain 1300
  counts/gauss), heading 178.5 deg so that the motors-on heading wraps through +-180 deg;
  heading = atan2(-Mag_Y, Mag_X) as APM_Compass.Calculate(0, 0), printed with 2 decimals.

Usage: ``python make_noise_logs.py [--out DIR] [--check]`` (``--check`` prints target vs drawn).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm

HERE = Path(__file__).resolve().parent
F_THESIS = 50.0                     # Hz, the f of Pow = sigma^2/f in the thesis
LSB_V = 3.3 / 4096                  # 12-bit ADC, 3.3 V reference (thesis 3.3.1)
G = 9.81                            # eq. 3.9
RES_ACC = LSB_V * G / 0.330         # m/s^2 per count: eq. 3.9's 0.02395 (0.3 V/g at 3 V, ratiometric at 3.3 V)
RES_GYR = LSB_V / 0.002             # deg/s per count (eqs. 3.10-3.11)

# Tables 3.11-3.15 as printed (thesis units)
ACC = {"motors_off": (3.3103e-6, 2.7038e-6, 1.0384e-5), "motors_on": (0.0212, 0.013, 0.0186)}   # (m/s^2)^2/Hz
GYR = {"motors_off": (3.1921e-4, 6.6720e-4, 5.5948e-4), "motors_on": (0.2024, 0.0799, 0.1009)}  # (deg/s)^2/Hz
HEADING = {"motors_off": 0.0023, "motors_on": 0.0500}        # deg^2/Hz
PRESSURE = {"motors_off": 0.1663, "motors_on": 0.4269}       # Pa^2/Hz

ZERO_V = {"gyro_x": 1.35, "gyro_y": 1.35, "gyro_z": 1.35, "acc_x": 1.65, "acc_y": 1.65, "acc_z": 1.65 + 0.330}
TEMP_V = 1.25                       # IDG-500 temperature output, about room temperature
MAG_GAIN = 1300.0                   # counts/gauss (HMC5843 default gain)
H_GAUSS, Z_GAUSS, HEADING0_DEG = 0.25, 0.38, 178.5
P_MEAN, T_MEAN_C = 100600.0, 24.5

LOGS = {  # name: (logger, condition, duration s, seed)
    "noise_imu_motors_off": ("imu", "motors_off", 120.0, 1),
    "noise_imu_motors_on": ("imu", "motors_on", 60.0, 2),
    "noise_compass_motors_off": ("compass", "motors_off", 180.0, 3),
    "noise_compass_motors_on": ("compass", "motors_on", 180.0, 4),
    "noise_baro_motors_off": ("baro", "motors_off", 90.0, 5),
    "noise_baro_motors_on": ("baro", "motors_on", 90.0, 6),
}
PERIOD_MS = {"imu": 21, "compass": 101, "baro": 51}
HEADER = {"imu": "gyro_z[] gyro_x[] gyro_y[] temp[°] ax[] ay[] az[] pitot\n",
          "compass": "RumoMagnetico[0] Raw_X Raw_Y Raw_Z",            # no newline (Serial.print)
          "baro": "Pressure[Pa] Temperature[°C] Altitude[m]\n"}
INIT = {"imu": "initializing test_motors\r\n", "compass": "initializing test_motors_compas\r\n",
        "baro": "initializing test_motors_baro\r\n"}


def rounded_moments(mu: float, s: float) -> tuple[float, float]:
    """Variance and kurtosis of round(mu + s*Z), Z standard normal (exact sums over the levels)."""
    if s <= 0:
        return 0.0, float("nan")
    k = np.arange(math.floor(mu - 12 * s) - 2, math.ceil(mu + 12 * s) + 3)
    p = norm.cdf((k + 0.5 - mu) / s) - norm.cdf((k - 0.5 - mu) / s)
    m = float(np.sum(k * p))
    v = float(np.sum((k - m) ** 2 * p))
    return v, (float(np.sum((k - m) ** 4 * p)) / v ** 2 if v > 0 else float("nan"))


def analog_sigma(mu: float, target_var: float) -> float:
    """sigma_a such that round(mu + sigma_a*Z) has variance ``target_var`` (counts^2)."""
    return brentq(lambda s: rounded_moments(mu, s)[0] - target_var, 1e-3, 10 * math.sqrt(target_var) + 2)


def echo_block(value: str = "1500", ending: str = "\n"):
    """The lines the sketch prints while it receives ``value`` + 'a', one list per loop pass."""
    passes = [[f"I have received: {ord(ch)}{ending}"] for ch in value]
    passes.append(["I am printing the entire string\r\n", f"{value}\r\n", "Printing the value: \r\n", f"{value}\r\n",
                   "Value is between 900 and 2100\r\n"])
    return passes


def imu_log(cond: str, duration: float, rng) -> tuple[str, dict]:
    n = int(round(duration * 1000 / PERIOD_MS["imu"]))
    order = ["gyro_z", "gyro_x", "gyro_y", "temperature", "acc_x", "acc_y", "acc_z", "pitot"]
    draws, report = {}, {}

    def channel(name, target_var, count):
        mu = ZERO_V[name] / LSB_V
        s_a = analog_sigma(mu, target_var)
        report[name] = {"target_var_counts2": target_var, "sigma_analog_counts": s_a,
                        "kurtosis": rounded_moments(mu, s_a)[1]}
        return np.round(mu + s_a * rng.standard_normal(count)).astype(int)

    pre = 5 if cond == "motors_on" else 0          # data lines printed between the echo passes (motors still off)
    for k, ax in enumerate("xyz"):
        draws[f"gyro_{ax}"] = np.concatenate([
            channel(f"gyro_{ax}", GYR["motors_off"][k] * F_THESIS / RES_GYR ** 2, pre),
            channel(f"gyro_{ax}", GYR[cond][k] * F_THESIS / RES_GYR ** 2, n)])
        draws[f"acc_{ax}"] = np.concatenate([
            channel(f"acc_{ax}", ACC["motors_off"][k] * F_THESIS / RES_ACC ** 2, pre),
            channel(f"acc_{ax}", ACC[cond][k] * F_THESIS / RES_ACC ** 2, n)])
    draws["temperature"] = np.round(TEMP_V / LSB_V + 0.8 * rng.standard_normal(n + pre)).astype(int)
    draws["pitot"] = np.zeros(n + pre, dtype=int)
    rows = np.column_stack([draws[c] for c in order])
    data = [" ".join(str(v) for v in r) + " \r\n" for r in rows]
    return assemble("imu", data, pre), report


def assemble(logger: str, data: list, pre: int) -> str:
    """The log text: the sketch's start-up lines, then the data, with an echo block (a PWM typed
    at the serial console) after each of the first ``pre`` records."""
    lines = [INIT[logger], HEADER[logger]]
    if pre:
        for i, ps in enumerate(echo_block()):
            lines.append(data[i])
            lines.extend(ps)
        data = data[pre:]
    lines.extend(data)
    return "".join(lines)


def compass_log(cond: str, duration: float, rng) -> tuple[str, dict]:
    n = int(round(duration * 1000 / PERIOD_MS["compass"]))
    pre = 5 if cond == "motors_on" else 0
    h, z = H_GAUSS * MAG_GAIN, Z_GAUSS * MAG_GAIN
    psi = math.radians(HEADING0_DEG)
    mean = {"x": h * math.cos(psi), "y": -h * math.sin(psi), "z": z}
    report = {}

    def counts(c, target_heading_var_deg2, count):
        sig_c2 = math.radians(math.sqrt(target_heading_var_deg2)) ** 2 * h ** 2    # counts^2 on x and y
        s_a = analog_sigma(mean[c], sig_c2)
        report[f"mag_{c}"] = {"target_var_counts2": sig_c2, "sigma_analog_counts": s_a}
        return np.round(mean[c] + s_a * rng.standard_normal(count)).astype(int)

    mags = {c: np.concatenate([counts(c, HEADING["motors_off"] * F_THESIS, pre),
                               counts(c, HEADING[cond] * F_THESIS, n)]) for c in "xyz"}
    heading = np.degrees(np.arctan2(-mags["y"].astype(float), mags["x"].astype(float)))
    report["heading"] = {"target_var_deg2": HEADING[cond] * F_THESIS}
    data = [f"{hd:.2f} {my} {mx} {mz}\r\n" for hd, my, mx, mz in zip(heading, mags["y"], mags["x"], mags["z"])]
    return assemble("compass", data, pre), report


def baro_log(cond: str, duration: float, rng) -> tuple[str, dict]:
    n = int(round(duration * 1000 / PERIOD_MS["baro"]))
    pre = 5 if cond == "motors_on" else 0
    report = {}

    def press(target_var, count):
        s_a = analog_sigma(P_MEAN, target_var)
        report["pressure"] = {"target_var_Pa2": target_var, "sigma_analog_Pa": s_a}
        return np.round(P_MEAN + s_a * rng.standard_normal(count)).astype(int)

    p = np.concatenate([press(PRESSURE["motors_off"] * F_THESIS, pre), press(PRESSURE[cond] * F_THESIS, n)])
    temp = np.round(T_MEAN_C * 10 + 0.5 * rng.standard_normal(n + pre)).astype(int)   # BMP085 Temp, 0.1 degC
    alt = 44330.0 * (1.0 - (p / 101325.0) ** 0.190295)
    data = [f"{pp} {tt / 10.0:.2f} {aa:.2f}\r\n" for pp, tt, aa in zip(p, temp, alt)]
    return assemble("baro", data, pre), report


MAKERS = {"imu": imu_log, "compass": compass_log, "baro": baro_log}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=HERE, help="output folder (default: this folder)")
    ap.add_argument("--check", action="store_true", help="print the drawn analog sigmas")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for name, (logger, cond, duration, seed) in LOGS.items():
        text, report = MAKERS[logger](cond, duration, np.random.default_rng(seed))
        path = a.out / f"{name}.log"
        path.write_bytes(text.encode("utf-8"))
        print(f"{path.name}: {text.count(chr(10))} lines, {len(text.encode()) / 1024:.0f} kB (seed {seed})")
        if a.check:
            for k, v in report.items():
                print(f"    {k}: " + ", ".join(f"{kk} {vv:.4g}" for kk, vv in v.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
