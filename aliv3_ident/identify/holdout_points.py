"""The bench points the holdout stage judges the model on, and the statistics it uses.

Measured points per motor (Table A.5, else the motors stage's thrust-stand steps, else the raw
thrust-stand tables) with the standard uncertainty of each value from the resolution settings;
the highest measured thrust per motor; the repeatability of RPM/V at a fixed PWM; and the
leave-one-out line, relative RMS and print-step helpers.  Values are SI (rad/s, rad/s/V, N, V, A,
N·m), PWM in us.
"""

from __future__ import annotations

import math

from aliv3_ident.core.results import StageInput

RPM = 2.0 * math.pi / 60.0          # rad/s per rpm
_SQ12 = math.sqrt(12.0)


def _ok(res) -> bool:
    return res is not None and not res.skipped


def _mk(m) -> str:
    try:
        return str(int(m))
    except (TypeError, ValueError):
        return str(m)


def print_step(values, *, max_decimals: int = 4) -> float | None:
    """The largest decimal step 10^-d (d = 0..max_decimals) of which every value is a multiple.

    Parameters
    ----------
    values : array_like
        Numbers in the unit they were printed in (NaNs ignored).
    max_decimals : int
        The most decimals tried.

    Returns
    -------
    float or None
        The print step, or None when no step up to ``10**-max_decimals`` fits.
    """
    import numpy as np

    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    for d in range(max_decimals + 1):
        s = v * 10.0 ** d
        if np.all(np.abs(s - np.round(s)) < 1e-6 * np.maximum(1.0, np.abs(s))):
            return 10.0 ** -d
    return None


def rel_rms(pred, meas) -> float:
    """RMS of (pred - meas) / meas over the finite pairs (nan when none).

    Parameters
    ----------
    pred, meas : array_like
        Predicted and measured values, in one unit (pairs with a zero measurement are left out).

    Returns
    -------
    float
        The relative RMS error [1].
    """
    import numpy as np

    p, m = np.asarray(pred, float), np.asarray(meas, float)
    ok = np.isfinite(p) & np.isfinite(m) & (m != 0)
    return float(np.sqrt(np.mean(((p[ok] - m[ok]) / m[ok]) ** 2))) if ok.any() else math.nan


def loo_line(x, y) -> dict:
    """Leave-one-out predictions of a straight line ``y = a x + b`` (ordinary least squares).

    Parameters
    ----------
    x, y : array_like
        Abscissae (e.g. PWM, us) and ordinates (e.g. RPM/V, rad/s/V); at least 3 points.

    Returns
    -------
    dict
        ``fit`` (in-sample predictions), ``loo`` (prediction at each point from the other points),
        ``leverage`` h_ii, ``slope``, ``intercept`` (all points).  Uses the exact identity
        ``y_i - loo_i = (y_i - fit_i) / (1 - h_ii)``.
    """
    import numpy as np

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3:
        raise ValueError("leave-one-out of a line needs at least 3 points")
    X = np.column_stack([x, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    fit = X @ coef
    h = np.einsum("ij,jk,ik->i", X, np.linalg.inv(X.T @ X), X)
    loo = y - (y - fit) / (1.0 - h)
    return {"fit": fit, "loo": loo, "leverage": h, "slope": float(coef[0]), "intercept": float(coef[1])}


def _first(inp, kind):
    tabs = inp.of_kind(kind)
    return sorted(tabs.items())[0] if tabs else (None, None)


# -------------------------------------------------------------------------- measured points
def measured_points(inp: StageInput, s: dict):
    """Per-motor measured steps: pwm_us, rpm_per_v_rad_s_V, thrust_N, voltage_V, current_A (SI),
    torque_N_m when present, and the standard uncertainty of each from the resolution settings.

    From Table A.5 (kind ``pwm_rpm_per_volt``) when present, else from the thrust-stand steps of the
    motors stage (or the raw ``thrust_stand`` tables: median thrust at the highest command).

    Parameters
    ----------
    inp : StageInput
        The holdout stage's input (tables and upstream ``motors``).
    s : dict
        The holdout settings (resolutions in their units: ``speed_resolution_rpm`` [rpm],
        ``voltage_resolution_V`` [V], ...).  With Table A.5, the RPM/V print step used is stored in
        ``s["_rpmv_step_a5_rpm_V"]`` [rpm/V].

    Returns
    -------
    points : pandas.DataFrame or None
        One row per motor and step: ``motor``, ``pwm_us`` [us], ``line``, the values in SI and their
        uncertainties ``u_*`` in the same units; None when no log has measured points.
    source : str
        Which table the points came from ("" when none).
    """
    import numpy as np
    import pandas as pd

    name, a5 = _first(inp, "pwm_rpm_per_volt")
    if a5 is not None:
        d = pd.DataFrame({"motor": [_mk(m) for m in a5["motor"]], "pwm_us": a5["pwm_us"].to_numpy(float),
                          "line": a5.index.to_numpy()})
        for c in ("rpm_per_v_rad_s_V", "thrust_N", "voltage_V", "current_A", "torque_N_m"):
            d[c] = a5[c].to_numpy(float) if c in a5 else np.nan
        q_k = s["rpm_per_volt_step_rpm_V"] or print_step(d["rpm_per_v_rad_s_V"] / RPM) or 0.0
        s["_rpmv_step_a5_rpm_V"] = q_k
        u_v = s["voltage_resolution_V"] / _SQ12
        w = d["rpm_per_v_rad_s_V"] * d["voltage_V"]
        u_w = np.sqrt((s["speed_resolution_rpm"] * RPM / _SQ12) ** 2 + (s["speed_accuracy_rel"] * w / math.sqrt(3)) ** 2)
        # RPM/V = rpm / V computed on the bench, then printed with step q_k
        d["u_rpm_per_v"] = np.sqrt((d["rpm_per_v_rad_s_V"] * np.hypot(u_w / w, u_v / d["voltage_V"])) ** 2
                                   + (q_k * RPM / _SQ12) ** 2)
        d["u_thrust"] = s["thrust_resolution_N"] / _SQ12
        d["u_voltage"] = u_v
        d["u_current"] = s["current_resolution_A"] / _SQ12
        d["u_torque"] = np.nan
        return d, name
    mot = inp.upstream.get("motors")
    steps = mot.tables.get("stand_steps") if _ok(mot) else None
    if steps is not None and len(steps):
        d = pd.DataFrame({"motor": [_mk(m) for m in steps["motor"]], "pwm_us": steps["pwm_us"].to_numpy(float),
                          "line": steps.get("line_first", pd.Series(np.zeros(len(steps)))).to_numpy()})
        n = steps["n"].to_numpy(float) if "n" in steps else np.ones(len(steps))

        def col(c):
            return steps[c].to_numpy(float) if c in steps else np.full(len(steps), np.nan)

        def se(c, floor):
            sd = col(f"{c}_std")
            return np.where(np.isfinite(sd), sd / np.sqrt(np.maximum(n, 1)), floor)

        w, v = col("speed_rad_s"), col("voltage_V")
        with np.errstate(divide="ignore", invalid="ignore"):      # a stopped rotor: 0/0 -> NaN, dropped later
            d["rpm_per_v_rad_s_V"] = w / v
        d["thrust_N"], d["voltage_V"], d["current_A"], d["torque_N_m"] = col("thrust_N"), v, col("current_A"), col("torque_N_m")
        u_w = se("speed_rad_s", s["speed_resolution_rpm"] * RPM / _SQ12)
        u_v = se("voltage_V", s["voltage_resolution_V"] / _SQ12)
        with np.errstate(divide="ignore", invalid="ignore"):
            d["u_rpm_per_v"] = np.abs(d["rpm_per_v_rad_s_V"]) * np.hypot(u_w / w, u_v / v)
        d["u_thrust"] = se("thrust_N", s["thrust_resolution_N"] / _SQ12)
        d["u_voltage"] = u_v
        d["u_current"] = se("current_A", s["current_resolution_A"] / _SQ12)
        d["u_torque"] = se("torque_N_m", math.nan)
        return d, "stand_steps (motors stage)"
    stands = inp.of_kind("thrust_stand")
    if stands:
        rows = []
        for nm, t in sorted(stands.items()):
            meta = inp.logs[nm].meta if nm in inp.logs else {}
            p, T = t["pwm_us"].to_numpy(float), t["thrust_N"].to_numpy(float)
            ok = np.isfinite(p) & np.isfinite(T)
            if not ok.any():
                continue
            top = p[ok].max()
            at = ok & (np.abs(p - top) <= 0.5)
            Tm = float(np.median(T[at]))
            rows.append({"motor": _mk(meta.get("motor", 1)), "pwm_us": float(top), "line": int(t.index[np.flatnonzero(at)[0]]),
                         "thrust_N": abs(Tm), "u_thrust": float(np.std(T[at], ddof=1) / math.sqrt(at.sum()))
                         if at.sum() > 1 else s["thrust_resolution_N"] / _SQ12})
        if rows:
            return pd.DataFrame(rows), "thrust_stand tables (median thrust at the highest command)"
    return None, ""


def top_thrusts(pts) -> dict:
    """Per motor: the highest measured PWM that has a thrust, and that thrust (N).

    Parameters
    ----------
    pts : pandas.DataFrame
        Measured points (:func:`measured_points`): ``motor``, ``pwm_us`` [us], ``thrust_N`` [N].

    Returns
    -------
    dict
        Motor -> ``pwm_us``, ``thrust_N``, ``max_thrust_N`` and ``pwm_range_us`` (PWM in us, thrust in N).
    """
    import numpy as np

    out = {}
    for mk, d in pts.groupby("motor"):
        d = d[np.isfinite(d["thrust_N"].to_numpy(float)) & np.isfinite(d["pwm_us"].to_numpy(float))]
        if not len(d):
            continue
        i = int(np.argmax(d["pwm_us"].to_numpy(float)))
        out[mk] = {"pwm_us": float(d["pwm_us"].iloc[i]), "thrust_N": float(d["thrust_N"].iloc[i]),
                   "max_thrust_N": float(d["thrust_N"].max()), "pwm_range_us": [float(d["pwm_us"].min()), float(d["pwm_us"].max())]}
    return out


def repeatability(inp: StageInput) -> dict:
    """Relative scatter of RPM/V measured at one fixed PWM over time (kind ``bec``, Table A.6).

    Parameters
    ----------
    inp : StageInput
        The holdout stage's input; its ``bec`` tables are read.

    Returns
    -------
    dict
        ``per_column`` {column: sd / mean} and ``rpm_per_v_rel_sd`` (their RMS), or {} without data.
    """
    import numpy as np

    per = {}
    for nm, df in sorted(inp.of_kind("bec").items()):
        for c in df.columns:
            if c.startswith("rpm_per_v") and c.endswith("_rad_s_V"):
                v = df[c].to_numpy(float)
                v = v[np.isfinite(v)]
                if len(v) >= 3 and v.mean() > 0:
                    per[f"{nm}.{c}"] = float(np.std(v, ddof=1) / v.mean())
    if not per:
        return {}
    return {"per_column": per, "rpm_per_v_rel_sd": float(np.sqrt(np.mean(np.square(list(per.values())))))}
