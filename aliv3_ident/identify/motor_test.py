"""The motor-test criterion: each motor stepped alone, the measured angular acceleration against the model.

A ``motor_test`` log (vehicle free to rotate about its CG on a string or gimbal, each motor stepped
alone from a PWM to another, gyroscope logged) gives per motor the initial angular acceleration
alpha [rad/s^2] of the body.  The model predicts it from its allocation column over the inertia:

    alpha_pred = I^-1 E[3:, i] (w_i(PWM_step)^2 - w_i(PWM_before)^2),

w_i from motor i's RPM/V line at the log's voltage (0 below the dead zone).  Three criteria compare
them per motor (never pooled), each with a stated tolerance plus ``k_sigma`` x the fit's standard error:

motor_test_position
    Angle [deg] between measured and predicted roll-pitch acceleration: rotor positions and motor
    order (a rotor at the wrong place, two motors swapped, a mirrored frame).  Tolerance
    ``direction_tol_deg`` (10 deg: hub positions to +-2 cm on a 0.30 m arm give 4 deg, the gyro's and
    the suspension's misalignment with the body axes about 5 deg, an untrue motor mount 3 deg).
motor_test_magnitude
    |alpha_rp measured| / |alpha_rp predicted| - 1 [1]: K_T and the inertia together.  Tolerance
    ``magnitude_tol_rel`` (0.15: root sum of squares of the thrust model's tolerance 10 %, the
    inertia's 5 % and twice the RPM/V lines' 4.5 % (w^2 through the line)).
motor_test_spin
    (alpha_z measured - predicted) / |alpha_z predicted| [1]: the spin (sign) and K_Q / Izz.
    Tolerance ``yaw_tol_rel`` (0.30: the power model's 25 %, the inertia's 5 % and the lines' 9 %);
    a wrong spin gives -2.

The acceleration is fitted over ``window_s`` after the step with the first-order motor lag the
rotor speed follows, rate(t) = alpha [t - 2 tau (1 - e^-t/tau) + tau/2 (1 - e^-2t/tau)], tau from a
grid search (reported, not used elsewhere).  Without a log every criterion has ``pass`` None and says
that geometry and spins are taken on trust from bench.yaml.
"""

from __future__ import annotations

import math

DEFAULTS = {"window_s": 0.25, "direction_tol_deg": 10.0, "magnitude_tol_rel": 0.15, "yaw_tol_rel": 0.30,
            "k_sigma": 3.0}
NAMES = ("motor_test_position", "motor_test_magnitude", "motor_test_spin")
_WHAT = {"motor_test_position": "the rotor positions and the motor order",
         "motor_test_magnitude": "K_T and the inertia together",
         "motor_test_spin": "the spins (and K_Q / Izz)"}
TRUST = ("not checked: no motor_test log, so the rotor positions, the motor order and the spins of bench.yaml "
         "are taken on trust (record one: docs/verdict.md 'Motor test')")


def settings(raw) -> dict:
    """``settings.motor_test`` of bench.yaml over :data:`DEFAULTS` (numbers; unknown keys raise ValueError).

    Parameters
    ----------
    raw : Mapping or None
        The block ([s], [deg], [1]).
    """
    out = dict(DEFAULTS)
    for k, v in dict(raw or {}).items():
        if k not in DEFAULTS:
            raise ValueError(f"motor_test: unknown setting '{k}' (known: {', '.join(DEFAULTS)})")
        out[k] = float(v)
    return out


def fit_step(t, rates):
    """Angular acceleration of a first-order motor step: rate(t) = alpha g(t, tau), tau by grid search.

    Parameters
    ----------
    t : array_like (n,)
        Time since the step [s].
    rates : array_like (n, 3)
        Body rates minus their value before the step [rad/s].

    Returns
    -------
    dict
        ``alpha`` (3,) [rad/s^2], ``se`` (3,) its standard errors [rad/s^2], ``tau_s`` [s], ``n``.
    """
    import numpy as np

    t, y = np.asarray(t, float), np.asarray(rates, float)
    best = None
    for tau in np.linspace(0.002, 0.3, 150):
        g = t - 2 * tau * (1 - np.exp(-t / tau)) + tau / 2 * (1 - np.exp(-2 * t / tau))
        gg = float(g @ g)
        a = (g @ y) / gg
        rss = ((y - np.outer(g, a)) ** 2).sum(axis=0)
        if best is None or rss.sum() < best[0].sum():
            best = (rss, a, gg, tau)
    rss, a, gg, tau = best
    dof = max(1, len(t) - 2)
    return {"alpha": a, "se": np.sqrt(rss / dof / gg), "tau_s": float(tau), "n": int(len(t))}


def _segments(df):
    """(motor id, rows) of each contiguous block of one active motor."""
    import numpy as np

    m = df["motor"].astype(str).to_numpy()
    cut = np.flatnonzero(m[1:] != m[:-1]) + 1
    return [(m[s], df.iloc[s:e]) for s, e in zip(np.r_[0, cut], np.r_[cut, len(df)])]


def _omega(p: float, model: dict, i: int, volt: float) -> float:
    """Rotor speed [rad/s] of rotor ``i`` at PWM ``p`` [us] and voltage ``volt`` [V] (0 below the dead zone)."""
    if p < model["dead_zone"]:
        return 0.0
    return max(0.0, model["slope"][i] * p + model["intercept"][i]) * volt


def measure(tables: dict, logs: dict, model: dict, s: dict) -> dict:
    """Per motor: measured and predicted alpha [rad/s^2] of each step of the motor-test logs.

    Parameters
    ----------
    tables : dict
        Log name -> motor_test table (SI: time_s, motor, pwm_us, gyro_*_rad_s, optional voltage_V).
    logs : dict
        Log name -> LogSpec (its ``meta`` may give ``voltage``: a float in V).
    model : dict
        ``rotor_ids``, ``E`` (6, N) [N m s^2/rad^2 rows 3:], ``inertia`` (3,) [kg m^2], ``slope``
        [rad/s/(V us)], ``intercept`` [rad/s/V], ``dead_zone`` [us], ``voltage`` [V] (nominal).
    s : dict
        :func:`settings`.
    """
    import numpy as np

    out = {}
    ids = list(model["rotor_ids"])
    for name, df in sorted(tables.items()):
        meta = getattr(logs.get(name), "meta", {}) or {}
        for mk, d in _segments(df):
            if mk not in ids or mk in out:
                continue
            i = ids.index(mk)
            pwm = d["pwm_us"].to_numpy(float)
            on = np.flatnonzero(pwm != pwm[0])
            if not len(on):
                continue
            k0 = on[0]
            t = d["time_s"].to_numpy(float)
            w = d[["gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s"]].to_numpy(float)
            sel = (t >= t[k0]) & (t <= t[k0] + s["window_s"]) & (pwm == pwm[k0])
            w0 = w[:k0].mean(axis=0) if k0 else np.zeros(3)
            if sel.sum() < 8:
                continue
            f = fit_step(t[sel] - t[k0], w[sel] - w0)
            if "voltage_V" in d and np.isfinite(d["voltage_V"].to_numpy(float)).any():
                volt, vfrom = float(np.nanmean(d["voltage_V"].to_numpy(float))), "the log's voltage column"
            elif meta.get("voltage") is not None:
                volt, vfrom = float(meta["voltage"]), "bench.yaml log entry 'voltage'"
            else:
                volt, vfrom = float(model["voltage"]), "the nominal battery voltage (the log has none)"
            dw2 = _omega(pwm[k0], model, i, volt) ** 2 - _omega(pwm[0], model, i, volt) ** 2
            pred = np.asarray(model["E"], float)[3:, i] * dw2 / np.asarray(model["inertia"], float)
            out[mk] = {"log": name, "line": int(d.index[k0]), "pwm_before_us": float(pwm[0]),
                       "pwm_step_us": float(pwm[k0]), "voltage_V": volt, "voltage_from": vfrom,
                       "d_omega2_rad2_s2": float(dw2), "alpha_measured_rad_s2": f["alpha"].tolist(),
                       "alpha_se_rad_s2": f["se"].tolist(), "alpha_predicted_rad_s2": pred.tolist(),
                       "tau_fitted_s": f["tau_s"], "n_samples": f["n"]}
    return out


def _per_motor(m: dict, s: dict) -> dict:
    """{criterion: (value, limit) or None} of one motor's step (None: the prediction cannot decide)."""
    import numpy as np

    a, se, p = (np.asarray(m[k], float) for k in ("alpha_measured_rad_s2", "alpha_se_rad_s2", "alpha_predicted_rad_s2"))
    k = s["k_sigma"]
    r = {}
    pn, an, sxy = float(np.hypot(*p[:2])), float(np.hypot(*a[:2])), float(np.hypot(*se[:2]))
    if pn > 10 * sxy and an > 0:
        ang = math.degrees(math.atan2(p[0] * a[1] - p[1] * a[0], p[0] * a[0] + p[1] * a[1]))
        r["motor_test_position"] = (abs(ang), s["direction_tol_deg"] + k * math.degrees(sxy / an))
        r["motor_test_magnitude"] = (an / pn - 1.0, s["magnitude_tol_rel"] + k * sxy / pn)
    else:
        r["motor_test_position"] = r["motor_test_magnitude"] = None
    if abs(p[2]) > 3 * se[2]:
        r["motor_test_spin"] = ((a[2] - p[2]) / abs(p[2]), s["yaw_tol_rel"] + k * se[2] / abs(p[2]))
    else:
        r["motor_test_spin"] = None
    return r


def criteria(per: dict, rotor_ids, s: dict, synthetic: bool = False) -> dict:
    """The three motor-test criteria from :func:`measure`'s per-motor steps.

    Parameters
    ----------
    per : dict
        Motor id -> step (:func:`measure`).
    rotor_ids : sequence of str
        The model's rotors (a rotor the log does not step is named as untested).
    s : dict
        :func:`settings`.
    synthetic : bool
        The log is synthetic (the criteria are then a round trip).

    Returns
    -------
    dict
        Name -> {value, limit, pass, unit, why, motors {id: {value, limit, pass}}, failed_motors, bench_test}.
    """
    units = {"motor_test_position": "deg", "motor_test_magnitude": "1", "motor_test_spin": "1"}
    out = {}
    untested = [r for r in rotor_ids if r not in per]
    for name in NAMES:
        rows = {mk: _per_motor(m, s)[name] for mk, m in per.items()}
        motors = {mk: {"value": v[0], "limit": v[1], "pass": abs(v[0]) <= v[1]} for mk, v in rows.items() if v}
        why = (f"motor test, each motor stepped alone: measured initial angular acceleration against the model's "
               f"allocation column over the inertia (I^-1 E[3:, i] d(w_i^2)); tests {_WHAT[name]}, per motor")
        if synthetic:
            why += "; the log is SYNTHETIC (make_motor_test_log.py, from the thesis's printed model): a round trip"
        if not per:
            out[name] = {"value": None, "limit": None, "pass": None, "unit": units[name], "why": why + ". " + (
                TRUST if not untested or len(untested) == len(rotor_ids) else "no usable step in the motor_test log"),
                "motors": {}, "failed_motors": [], "not_checked": True, "bench_test": "motor_test: every motor"}
            continue
        worst = max(motors, key=lambda mk: abs(motors[mk]["value"]) / motors[mk]["limit"]) if motors else None
        failed = sorted(mk for mk, v in motors.items() if not v["pass"])
        if untested:
            why += f"; not stepped in the log (taken on trust): motor(s) {', '.join(untested)}"
        if failed:
            why += "; FAILED for motor(s) " + ", ".join(
                f"{mk} ({motors[mk]['value']:+.3g} {units[name]}, limit {motors[mk]['limit']:.3g})" for mk in failed)
        out[name] = {"value": motors[worst]["value"] if worst else None,
                     "limit": motors[worst]["limit"] if worst else None,
                     "pass": (not failed) if motors else None, "unit": units[name], "why": why,
                     "motors": motors, "failed_motors": failed, "worst_motor": worst,
                     "bench_test": "motor_test: motor " + ", ".join(failed or ([worst] if worst else []))
                     + " (check its position, spin and ESC channel; repeat the step)"}
    return out
