"""Physical plausibility of the identified model: criteria that no real vehicle or log can violate.

inertia_triangle (FAIL)
    Every principal moment is at most the sum of the other two (a rigid body's triangle inequality);
    value = min (Ia + Ib - Ic) / Ic [1], limit 0.
inertia_bound (FAIL)
    No moment exceeds m (arm + prop radius)^2 (all the mass at the tip of the rotor disc); value =
    max I / (m (l + R)^2) [1], limit 1.
battery_cells (FAIL)
    The endurance log's voltages per cell (bench.yaml battery.cells) inside 2.5-4.35 V (a LiPo's
    absolute limits); value = the per-cell voltage farthest outside [V].
dead_zone_vs_pwm_rpm (FAIL)
    The dead zone lies at or below the lowest PWM at which the PWM-RPM table has a turning rotor,
    and above any PWM at which it has a stopped one [us].
noise_motors_on (information)
    Every gyro and accelerometer axis is noisier with the motors on than off (a motors-on power below
    the motors-off one points to swapped or mislabelled logs).
"""

from __future__ import annotations

import math


def _crit(value, limit, ok, unit, why, **extra) -> dict:
    return {"value": value, "limit": limit, "pass": ok, "unit": unit, "why": why, **extra}


def criteria(mass: float, inertia, arm: float, radius, cells, endurance_V, pwm_rpm, dead_zone: float,
             noise: dict) -> dict:
    """The plausibility criteria (module docstring).

    Parameters
    ----------
    mass : float
        Vehicle mass [kg].
    inertia : array_like (3,)
        Ixx, Iyy, Izz [kg m^2].
    arm : float
        Arm length [m].
    radius : float or None
        Propeller radius [m].
    cells : int or None
        Battery cells in series.
    endurance_V : array_like or None
        Logged battery voltages of the endurance run [V].
    pwm_rpm : list of (pwm [us], speed [rad/s]) or None
        The PWM-RPM table's points of every motor.
    dead_zone : float
        The model's dead zone [us].
    noise : dict
        ``{"motors_off": {"gyro": (3,), "accel": (3,)}, "motors_on": {...}}`` spectral powers.
    """
    I = [float(x) for x in inertia]
    out = {}
    tri = min((I[(j + 1) % 3] + I[(j + 2) % 3] - I[j]) / I[j] for j in range(3))
    out["inertia_triangle"] = _crit(tri, 0.0, tri >= 0, "1", "a rigid body's principal moments satisfy "
                                    "Ia + Ib >= Ic; value = min (Ia + Ib - Ic) / Ic", bench_test="inertia_oscillations")
    if radius:
        b = max(I) / (mass * (arm + float(radius)) ** 2)
        out["inertia_bound"] = _crit(b, 1.0, b <= 1.0, "1", f"no moment exceeds m (arm + prop radius)^2 = "
                                     f"{mass * (arm + float(radius)) ** 2:.4g} kg m^2 (all the mass at the rotor "
                                     f"tips); value = max I over it", bench_test="inertia_oscillations; weighing")
    if cells and endurance_V is not None and len(endurance_V):
        v = [float(x) / int(cells) for x in endurance_V if math.isfinite(float(x))]
        lo, hi = min(v), max(v)
        off = max(2.5 - lo, hi - 4.35, 0.0)
        out["battery_cells"] = _crit(off, 0.0, off <= 0.0, "V", f"the endurance log's voltage over {cells} cells: "
                                     f"{lo:.2f}-{hi:.2f} V per cell, a LiPo cell lives in 2.5-4.35 V; value = how far "
                                     f"outside", bench_test="bench.yaml battery.cells; endurance")
    if pwm_rpm:
        turning = [p for p, w in pwm_rpm if w > 0]
        stopped = [p for p, w in pwm_rpm if w <= 0]
        lo = min(turning) if turning else math.inf
        hi = max(stopped) if stopped else -math.inf
        ok = hi < dead_zone <= lo
        out["dead_zone_vs_pwm_rpm"] = _crit(dead_zone, [hi if stopped else None, lo if turning else None], ok, "us",
                                            f"the dead zone {dead_zone:g} us must lie above the highest PWM with a "
                                            f"stopped rotor and at or below the lowest with a turning one in the "
                                            f"PWM-RPM table", bench_test="pwm_rpm: low PWMs (where the rotor starts)")
    on, off = noise.get("motors_on") or {}, noise.get("motors_off") or {}
    lower = [f"{s} {'xyz'[j]}" for s in ("gyro", "accel") if s in on and s in off
             for j in range(3) if float(on[s][j]) < float(off[s][j])]
    if on and off:
        out["noise_motors_on"] = _crit(len(lower), 0, None, "1", "every gyro and accelerometer axis is noisier with "
                                       "the motors on than off" + (f"; LOWER with motors on: {', '.join(lower)} "
                                       "(swapped or mislabelled logs?)" if lower else ""), info_only=True,
                                       bench_test="imu_noise with motors on and off")
    return out
