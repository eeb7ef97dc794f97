"""Limits of the held-out prediction criteria from outside the fit: instruments and stated tolerances.

Basis ``model`` (the default of ``settings.holdout.basis``): per motor, never pooled, the limit of a
sub-model's held-out relative RMS error is

    limit_m = tolerance + k_sigma x u_m,

u_m the RMS relative standard uncertainty the instruments' resolution gives motor m's compared points
(:mod:`aliv3_ident.identify.holdout_points`), the tolerance a stated model tolerance (below, with its
basis; ``settings.holdout.<key>``).  The criterion's value and limit are those of the motor with the
largest error / limit; ``motors`` lists every motor.  The in-sample fit error is reported beside it,
never used in the limit (a bad reading inflates the fit error too, so a limit made of it hides it).

Also the ``endurance`` criterion (counted): the battery capacity over the current the identified model
predicts at the endurance log's PWM (K_Q w^3 / V per motor, w from each RPM/V line at the logged
voltage) against the knee of the logged voltage.
"""

from __future__ import annotations

import math

#: stated model tolerances [1] (relative RMS error per motor) and their basis
TOLERANCES = {
    "rpm_per_volt_loo": ("rpm_per_volt_tol_rel", 0.045, "the thesis's own validation of its RPM/V lines: "
                         "within 4.5 % over the measured range (3.2.5, Figure 3.13)"),
    "speed_other_logs": ("rpm_per_volt_tol_rel", 0.045, "the same RPM/V line tolerance (4.5 %, 3.2.5)"),
    "thrust_K_T": ("thrust_tol_rel", 0.10, "one K_T for every motor and speed: the motors' C_T differ by up to "
                   "6 % (Table 3.5) and C_T drifts with the Reynolds number outside the averaged region"),
    "electrical_power_K_Q": ("power_tol_rel", 0.25, "V I = K_Q w^3 leaves out the motor's and the ESC's losses "
                             "(copper, iron, no-load current), up to a quarter of the input at the lowest loads"),
}
ENDURANCE_TOL = ("endurance_tol_rel", 0.15, "a LiPo's usable capacity to the knee vs its label (+-10 %) and the "
                 "power model inside its averaged region (+-10 %), added in quadrature")
DEFAULTS = {key: tol for key, tol, _ in list(TOLERANCES.values()) + [ENDURANCE_TOL]}


def _rows(name: str, det: dict) -> list:
    """(motor, relative error, squared relative uncertainty) of the held-out points of criterion ``name``."""
    out = []
    if name == "rpm_per_volt_loo":
        for r in det.get("rpm_per_volt_loo_points") or []:
            out.append((r["motor"], (r["loo"] - r["measured"]) / r["measured"],
                        (r["u"] / r["measured"]) ** 2 / (1 - r["leverage"])))
    elif name == "speed_other_logs":
        for r in det.get("speed_other_logs_points") or []:
            out.append((r["motor"], (r["predicted_rad_s"] - r["measured_rad_s"]) / r["measured_rad_s"],
                        r.get("u_rel", 0.0) ** 2))
    else:
        for r in det.get(f"{name}_points") or []:
            if r["held_out"]:
                out.append((r["motor"], (r["predicted"] - r["measured"]) / r["measured"], r["u_rel"] ** 2))
    return out


def model_basis(crit: dict, det: dict, s: dict, r2: float = 0.0) -> None:
    """Per-motor limits (tolerance + k u_m) of the prediction criteria in ``crit``, in place.

    Parameters
    ----------
    crit : dict
        The holdout criteria (name -> {value, limit, pass, ...}).
    det : dict
        The holdout details (the ``*_points`` rows).
    s : dict
        The holdout settings (``k_sigma`` and the tolerance keys of :data:`DEFAULTS`).
    r2 : float
        Squared relative repeatability of RPM/V [1] added to u_m^2 (0 unless basis repeatability).
    """
    import numpy as np

    k = float(s["k_sigma"])
    for name, (key, _, basis) in TOLERANCES.items():
        c = crit.get(name)
        rows = _rows(name, det)
        if c is None or c.get("value") is None or not rows:
            continue
        tol = float(s.get(key, DEFAULTS[key]))
        power = {"thrust_K_T": 2, "electrical_power_K_Q": 3}.get(name, 1)
        motors = {}
        for mk in sorted({r[0] for r in rows}, key=lambda m: (len(m), m)):
            e = np.array([r[1] for r in rows if r[0] == mk])
            u = math.sqrt(float(np.mean([r[2] for r in rows if r[0] == mk])) + power ** 2 * r2)
            err = float(np.sqrt(np.mean(e ** 2)))
            motors[mk] = {"value": err, "limit": tol + k * u, "pass": bool(err <= tol + k * u),
                          "resolution_limit": k * u, "n_points": int(len(e)),
                          "worst_point_error": float(e[np.argmax(np.abs(e))])}
        worst = max(motors, key=lambda m: motors[m]["value"] / motors[m]["limit"])
        failed = [m for m, v in motors.items() if not v["pass"]]
        w = motors[worst]
        c.update(value=w["value"], limit=w["limit"], resolution_limit=w["resolution_limit"], pass_=not failed)
        c["pass"] = c.pop("pass_")
        c["motors"], c["worst_motor"], c["failed_motors"] = motors, worst, failed
        c["model_tolerance"] = tol
        c["basis"] = (f"per motor: limit = model tolerance {tol:g} (settings.holdout.{key}: {basis}) + {k:g} x the "
                      f"RMS relative resolution uncertainty of that motor's points; never pooled over motors, never "
                      f"made of the fit's own scatter")
        c["why"] += ("; " + c["basis"] + f"; worst motor {worst} ({w['value']:.3g} vs {w['limit']:.3g})"
                     + (f"; FAILED for motor(s) {', '.join(failed)}" if failed else ""))
        c["bench_test"] = _bench_test(name, failed or [worst])


def _bench_test(name: str, motors: list) -> str:
    """The bench test to repeat for criterion ``name`` and its motors."""
    who = "motor " + ", ".join(motors)
    return {"rpm_per_volt_loo": f"pwm_rpm_per_volt (RPM/V vs PWM) of {who}: re-read its RPM/V column (a "
                                f"mistyped reading shows as the worst point)",
            "speed_other_logs": f"the speed logs with a known voltage (bec) and pwm_rpm_per_volt of {who}",
            "thrust_K_T": f"pwm_rpm_per_volt or thrust_stand: thrust vs speed of {who}",
            "electrical_power_K_Q": f"pwm_rpm_per_volt or thrust_stand: voltage and current vs speed of {who}"}[name]


def endurance(e_res: dict, kq, lines: dict, n_rot: int, volt, s: dict) -> dict:
    """``endurance``: capacity / model current at the endurance log's PWM vs the voltage knee [1].

    Parameters
    ----------
    e_res : dict
        The motors stage's endurance analysis (``knee_s`` [s], ``knee_bracket_s``, ``capacity_mAh``,
        ``pwm_us``).
    kq : float or None
        K_Q [N m s^2/rad^2] (electrical convention: V I = K_Q w^3).
    lines : dict
        Motor -> RPM/V line (``slope`` [rad/s/(V us)], ``intercept`` [rad/s/V]).
    n_rot : int
        Motors running in the endurance test (every rotor of the vehicle).
    volt : float or None
        Mean logged battery voltage before the knee [V].
    s : dict
        Holdout settings (``endurance_tol_rel``).

    Returns
    -------
    dict
        {value, limit, pass, predicted_s, knee_s, current_A, ...}; ``pass`` None when the data cannot decide.
    """
    tol = float(s.get("endurance_tol_rel", DEFAULTS["endurance_tol_rel"]))
    why = (f"battery capacity / the current the identified model predicts with every motor at the endurance log's "
           f"PWM (K_Q w^3 / V per motor, w = RPM/V line x the mean logged voltage before the knee) against the knee "
           f"of the logged voltage; limit = model tolerance {tol:g} (settings.holdout.endurance_tol_rel: "
           f"{ENDURANCE_TOL[2]}) + half the sampling interval that brackets the knee, over the knee time")
    knee, pwm, cap = e_res.get("knee_s"), e_res.get("pwm_us"), e_res.get("capacity_mAh")
    miss = [w for w, ok in (("no voltage knee in the log", knee), ("no pwm_us for the log in bench.yaml", pwm),
                            ("no battery capacity", cap), ("no K_Q", kq), ("no RPM/V lines", lines),
                            ("no logged voltage", volt)) if not ok]
    if miss:
        return {"value": None, "limit": None, "pass": None, "unit": "1", "why": why + ". Not evaluated: " + "; ".join(miss)}
    amps = {mk: kq * (max(0.0, f["slope"] * pwm + f["intercept"]) * volt) ** 3 / volt for mk, f in lines.items()}
    total = sum(amps.values()) if len(amps) >= n_rot else n_rot * sum(amps.values()) / len(amps)
    pred = float(cap) * 3.6 / total
    br = e_res.get("knee_bracket_s") or [knee, knee]
    lim = tol + 0.5 * (br[1] - br[0]) / knee
    val = (pred - knee) / knee
    return {"value": val, "limit": lim, "pass": bool(abs(val) <= lim), "unit": "1",
            "why": why + f"; predicted {pred / 60:.2f} min ({total:.2f} A at {pwm:g} us, {volt:.2f} V) vs knee "
                         f"{knee / 60:.2f} min", "predicted_s": pred, "knee_s": knee, "knee_bracket_s": br,
            "current_A": total, "current_by_motor_A": amps, "voltage_V": volt,
            "bench_test": "endurance (battery voltage over a run at a fixed PWM; log the current too) and the "
                          "pwm_rpm_per_volt currents (K_Q)"}
