"""The per-table analyses of the motors stage (thesis 3.2.3-3.2.7) and the thesis's printed numbers.

PWM-RPM splines (Table A.2), the two regimes of the Time-RPM runs (A.3), battery vs supply (A.4),
RPM/V over time and the BEC comparison (A.6), the endurance run (A.7) and the current at a PWM
(A.5).  Each takes a checked table (and its settings block) and returns a dict of results; the
stage :func:`aliv3_ident.identify.motors.identify_motors` turns them into checks and figures.
All numbers are SI (rad/s, rad/s/V, V, A, s); PWM in microseconds.
"""

from __future__ import annotations

import math
import re

from aliv3_ident.identify.fitting import ols_fit, robust_sigma
from aliv3_ident.identify.settings import column_header, motor_key, per_motor, setting_float, setting_range
from aliv3_ident.ingest.bench_values import bench_value

# thesis 3.2.5 (printed): RPM/V = slope * PWM + intercept, rpm/(V us), rpm/V, R^2
THESIS_LINES = {"1": (0.5272, -364.17, 0.9987), "2": (0.5003, -331.63, 0.9976),
                "3": (0.5180, -341.19, 0.9932), "4": (0.5250, -360.84, 0.9986)}
THESIS = {
    "pwm_rpm_spread_pct": 2.7,       # 3.2.3 spread between motors around the operating point
    "rpmv_spread_pct": 1.74,         # 3.2.4 ii max relative difference of RPM/V over time
    "rpm_est_max_pct": 1.0,          # 3.2.4 ii max relative error of RPM = mean(RPM/V) * V
    "rpm_est_mean_pct": 0.47,
    "bec_max_pct": 1.19, "bec_mean_pct": 0.82,   # 3.2.6
    "knee_min": 14.5,                # 3.2.7
    "assumed_current_A": 18.805, "cap_min_mAh": 3134.0, "endurance_min": 15.95,
    "validation_near_op_pct": 1.0, "validation_max_pct": 4.5,   # 3.2.5 Figure 3.13
}
# the printed Table A.6 does not reproduce the five percentages of 3.2.4 ii and 3.2.6 (it gives
# 1.72, 0.92, 0.48, 1.22, 0.79): thesis erratum E11 (docs/thesis_errata.md).  The checks compare
# with the printed numbers only; what the table gives is the computed value ("ours").


# -------------------------------------------------------------------------- PWM-RPM (3.2.3, A.2)
def pwm_rpm_analysis(df, st: dict) -> dict:
    """Per-motor cubic spline of rotor speed vs PWM, a line over the operating region, and the
    spread between motors around the operating point.

    Settings (``settings.motors.pwm_rpm``): ``operating_region_us`` [lo, hi] (default [1400, 1600]),
    ``operating_point_us`` (default the middle), ``exclude_above_us`` {motor: PWM} (points above it
    are not used, e.g. motor 1 vibrating above 1850 us).  Speeds in rad/s, slopes in rad/s/us.

    Parameters
    ----------
    df : pandas.DataFrame
        The PWM-RPM table (Table A.2): ``pwm_us`` [us] and ``speed_motor_<i>_rad_s`` [rad/s].
    st : dict
        ``settings.motors.pwm_rpm`` (see above).

    Returns
    -------
    dict
        ``operating_region_us``, ``operating_point_us``, per-motor ``motors`` results, the spreads
        between motors [%] when two or more motors are measured, and ``_splines`` (motor -> callable).
    """
    import numpy as np
    from scipy.interpolate import CubicSpline

    region = setting_range(st.get("operating_region_us"), "settings.motors.pwm_rpm.operating_region_us", (1400.0, 1600.0))
    op = setting_float(st.get("operating_point_us"), "settings.motors.pwm_rpm.operating_point_us", sum(region) / 2)
    excl = per_motor(st.get("exclude_above_us"))
    cols = sorted((c for c in df.columns if re.match(r"^speed_motor_\d+_rad_s$", c)),
                  key=lambda c: int(re.findall(r"\d+", c)[0]))
    x_all = df["pwm_us"].to_numpy(float)
    motors, splines = {}, {}
    grid = np.linspace(region[0], region[1], 81)
    for c in cols:
        m = motor_key(re.findall(r"\d+", c)[0])
        y = df[c].to_numpy(float)
        ok = np.isfinite(x_all) & np.isfinite(y)
        limit = excl.get(m, excl.get("*"))
        n_excl = 0
        if limit is not None:
            n_excl = int(np.sum(ok & (x_all > float(limit))))
            ok &= x_all <= float(limit)
        x, yy = x_all[ok], y[ok]
        order = np.argsort(x)
        x, yy = x[order], yy[order]
        if len(x) < 2:
            continue
        sp = CubicSpline(x, yy) if len(x) >= 4 else None   # not-a-knot, like MATLAB's spline
        splines[m] = sp if sp is not None else (lambda q, x=x, yy=yy: np.interp(q, x, yy))
        inreg = (x >= region[0]) & (x <= region[1])
        fit = ols_fit(x[inreg], yy[inreg]) if inreg.sum() >= 2 else None
        f = splines[m]
        d = {"n_points": int(len(x)), "pwm_range_us": [float(x[0]), float(x[-1])],
             "excluded_above_us": None if limit is None else float(limit), "n_excluded": n_excl,
             "speed_at_op_rad_s": float(f(op)),
             "spline_slope_at_op_rad_s_per_us": float(sp(op, 1)) if sp is not None else None,
             "line": fit, "line_points": int(inreg.sum())}
        if fit is not None:
            lin = fit["slope"] * grid + fit["intercept"]
            d["max_spline_deviation_from_line_pct"] = float(np.max(np.abs(f(grid) - lin) / lin) * 100)
        motors[m] = d
    out = {"operating_region_us": list(region), "operating_point_us": op, "motors": motors}
    if len(splines) >= 2:
        vals = np.array([splines[m](op) for m in splines])
        V = np.array([splines[m](grid) for m in splines])
        spread = (V.max(0) - V.min(0)) / V.mean(0) * 100
        out["spread_at_op_pct"] = float((vals.max() - vals.min()) / vals.mean() * 100)
        out["spread_min_in_region_pct"] = float(spread.min())
        out["spread_min_at_us"] = float(grid[spread.argmin()])
        out["spread_max_in_region_pct"] = float(spread.max())
        out["spread_definition"] = "(max - min) / mean of the motors' spline speeds"
    out["_splines"] = splines
    return out


# ------------------------------------------------------------------------ Time-RPM (3.2.4, A.3)
def _piecewise(t, y, tb):
    import numpy as np

    A = np.column_stack([np.ones_like(t), np.minimum(t, tb), np.maximum(t - tb, 0.0)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    return coef, float(r @ r)


def fit_two_regimes(t, w, *, outlier_k: float = 4.0, min_side: int = 3) -> dict:
    """Fit the two regimes of a constant-PWM run: a steep start (temperature + discharge) and a
    slow discharge slope.

    Two models, both least squares on rad/s vs s:

    - continuous piecewise-linear with an estimated breakpoint ``t_b``:
      ``w = a + s1 * min(t, t_b) + s2 * max(t - t_b, 0)``;
    - exponential + linear: ``w = c + s * (t - t0) + A * exp(-(t - t0) / tau)``.

    Samples further than ``outlier_k`` robust sigmas from the piecewise fit are flagged as outliers
    and both models are refitted without them.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    w : array_like
        Rotor speeds [rad/s] (NaNs ignored).
    outlier_k : float
        Outlier threshold, in robust sigmas of the piecewise residuals [1].
    min_side : int
        Fewest samples on each side of the breakpoint (the fit needs ``2 * min_side``).

    Returns
    -------
    dict
        Slopes (rad/s^2), ``breakpoint_s``, ``tau_s`` and rms residuals (rad/s), and the outlier
        indices into ``t``; ``error`` (and a plain ``linear_slope_rad_s2``) when too few samples.
    """
    import numpy as np
    from scipy.optimize import curve_fit, minimize_scalar

    t = np.asarray(t, float)
    w = np.asarray(w, float)
    idx = np.flatnonzero(np.isfinite(t) & np.isfinite(w))
    out = {"n": int(len(idx)), "outliers": []}
    if len(idx) < 2 * min_side:
        out["error"] = f"only {len(idx)} samples; the two-regime fit needs {2 * min_side}"
        if len(idx) >= 2:
            lf = ols_fit(t[idx], w[idx])
            out["linear_slope_rad_s2"] = lf["slope"]
        return out

    def fit_pw(ii):
        tt, yy = t[ii], w[ii]
        lo, hi = tt[min_side - 1], tt[-min_side]
        grid = np.linspace(lo, hi, 401)
        sse = [_piecewise(tt, yy, g)[1] for g in grid]
        j = int(np.argmin(sse))
        a, b = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
        if b > a:
            res = minimize_scalar(lambda g: _piecewise(tt, yy, g)[1], bounds=(a, b), method="bounded")
            tb = float(res.x) if res.fun <= sse[j] else float(grid[j])
        else:
            tb = float(grid[j])
        coef, sse_b = _piecewise(tt, yy, tb)
        return tb, coef, sse_b

    tb, coef, sse = fit_pw(idx)
    model = coef[0] + coef[1] * np.minimum(t[idx], tb) + coef[2] * np.maximum(t[idx] - tb, 0)
    resid = w[idx] - model
    sig = robust_sigma(resid)
    bad = idx[np.abs(resid) > outlier_k * sig] if sig > 0 else np.array([], int)
    if len(bad) and len(idx) - len(bad) >= 2 * min_side:
        idx = np.setdiff1d(idx, bad)
        tb, coef, sse = fit_pw(idx)
        out["outliers"] = bad.tolist()
    tt, yy = t[idx], w[idx]
    out.update({"n_used": int(len(idx)), "breakpoint_s": tb, "piecewise_intercept_rad_s": float(coef[0]),
                "slope1_rad_s2": float(coef[1]), "slope2_rad_s2": float(coef[2]),
                "piecewise_rms_rad_s": float(math.sqrt(sse / len(idx)))})
    # exponential + linear
    t0 = tt[0]
    late = tt >= tb
    lf = ols_fit(tt[late] - t0, yy[late]) if late.sum() >= 2 else ols_fit(tt - t0, yy)
    p0 = [lf["intercept"], lf["slope"], yy[0] - lf["intercept"], max((tb - t0) / 3.0, 1e-3 * (tt[-1] - t0) + 1e-9)]

    def f(x, c, s, A, tau):
        return c + s * x + A * np.exp(-x / tau)

    span = tt[-1] - t0
    try:
        popt, pcov = curve_fit(f, tt - t0, yy, p0=p0, maxfev=20000,
                               bounds=([-np.inf, -np.inf, -np.inf, span / 1000.0], [np.inf, np.inf, np.inf, 10 * span]))
        perr = np.sqrt(np.clip(np.diag(pcov), 0, None))
        r = yy - f(tt - t0, *popt)
        out.update({"exp_t0_s": float(t0), "exp_c_rad_s": float(popt[0]), "exp_slope_rad_s2": float(popt[1]),
                    "exp_amplitude_rad_s": float(popt[2]), "tau_s": float(popt[3]),
                    "tau_stderr_s": float(perr[3]) if np.isfinite(perr[3]) else None,
                    "exp_rms_rad_s": float(math.sqrt(np.mean(r ** 2)))})
        if popt[3] >= 9.9 * span or popt[3] <= span / 999.0:
            out["exp_note"] = "time constant at its bound: no clear exponential regime"
    except (RuntimeError, ValueError) as e:
        out["exp_error"] = str(e)
    return out


def time_rpm_analysis(df, st: dict) -> dict:
    """Two-regime fits of every ``speed_<pwm>us[...]_rad_s`` column of a Time-RPM log (Table A.3).

    Parameters
    ----------
    df : pandas.DataFrame
        The Time-RPM table: ``time_s`` [s] and ``speed_<pwm>us[...]_rad_s`` columns [rad/s].
    st : dict
        ``settings.motors.time_rpm`` (``outlier_k`` [1], default 4).

    Returns
    -------
    dict
        Column label (``1450us``) -> :func:`fit_two_regimes` result plus ``pwm_us``, ``column``,
        the outliers' lines and times [s] and ``drop_pct`` (first to last speed) [%].
    """
    import numpy as np

    k = setting_float(st.get("outlier_k"), "settings.motors.time_rpm.outlier_k", 4.0)
    t = df["time_s"].to_numpy(float)
    out = {}
    for c in df.columns:
        m = re.match(r"^speed_(\d+)us(\w*)_rad_s$", c)
        if not m:
            continue
        label = f"{m.group(1)}us{m.group(2)}"
        fit = fit_two_regimes(t, df[c].to_numpy(float), outlier_k=k)
        fit["pwm_us"] = float(m.group(1))
        fit["column"] = column_header(df, c)
        fit["outlier_lines"] = [int(df.index[i]) for i in fit.get("outliers", [])]
        fit["outlier_times_s"] = [float(t[i]) for i in fit.get("outliers", [])]
        w = df[c].to_numpy(float)
        ok = np.isfinite(w)
        fit["drop_pct"] = float((w[ok][0] - w[ok][-1]) / w[ok][0] * 100) if ok.sum() >= 2 else None
        out[label] = fit
    return out


def battery_vs_supply_analysis(df) -> dict:
    """Linear trend and range of the rotor speed on the battery and on the 11.1 V supply (A.4).

    Parameters
    ----------
    df : pandas.DataFrame
        The battery-vs-supply table: ``time_s`` [s], ``speed_power_supply_rad_s`` and
        ``speed_battery_rad_s`` [rad/s].

    Returns
    -------
    dict
        ``power_supply`` and ``battery``: slope [rad/s^2], its 95 % interval, R^2, mean speed
        [rad/s], range and drop [%]; the battery's two-regime fit in ``regimes``.
    """
    import numpy as np

    t = df["time_s"].to_numpy(float)
    out = {}
    for key, c in (("power_supply", "speed_power_supply_rad_s"), ("battery", "speed_battery_rad_s")):
        w = df[c].to_numpy(float)
        ok = np.isfinite(w)
        lf = ols_fit(t[ok], w[ok])
        out[key] = {"slope_rad_s2": lf["slope"], "slope_ci95": lf["slope_ci95"], "r2": lf["r2"],
                    "mean_rad_s": float(np.mean(w[ok])),
                    "range_pct": float((w[ok].max() - w[ok].min()) / np.mean(w[ok]) * 100),
                    "drop_pct": float((w[ok][0] - w[ok][-1]) / w[ok][0] * 100)}
        out[key]["regimes"] = fit_two_regimes(t, w) if key == "battery" else None
    return out


# ----------------------------------------------------------------- RPM/V over time (3.2.4 ii, A.6)
def rpm_per_volt_time_analysis(df) -> dict:
    """Battery voltage from RPM and RPM/V, spread of RPM/V over time, RPM = mean(RPM/V) * V errors.

    Uses the "with BEC" columns of Table A.6 (the normal configuration, equal to A.3's 1450 bis run).
    Percentages are relative: spread = (max - min) / min; errors |mean(RPM/V) * V - RPM| / RPM.

    Parameters
    ----------
    df : pandas.DataFrame
        The BEC table (Table A.6): ``time_s`` [s], ``speed_with_bec_rad_s`` [rad/s] and
        ``rpm_per_v_with_bec_rad_s_V`` [rad/s/V].

    Returns
    -------
    dict
        Mean RPM/V [rad/s/V], spread and errors [%], the RPM/V trend [rad/s/V per s], and per
        sample ``voltage_V`` [V], ``time_s`` [s] and ``rel_error`` [1].
    """
    import numpy as np

    w = df["speed_with_bec_rad_s"].to_numpy(float)
    k = df["rpm_per_v_with_bec_rad_s_V"].to_numpy(float)
    t = df["time_s"].to_numpy(float)
    ok = np.isfinite(w) & np.isfinite(k) & (k > 0)
    w, k, t = w[ok], k[ok], t[ok]
    volt = w / k
    kbar = float(np.mean(k))
    est = kbar * volt
    err = np.abs(est - w) / w
    lf = ols_fit(t, k)
    return {"n": int(len(w)), "mean_rpm_per_volt_rad_s_V": kbar,
            "spread_pct": float((k.max() - k.min()) / k.min() * 100),
            "rpm_est_max_error_pct": float(err.max() * 100), "rpm_est_mean_error_pct": float(err.mean() * 100),
            "trend_rad_s_V_per_s": lf["slope"], "trend_ci95": lf["slope_ci95"],
            "voltage_V": volt.tolist(), "voltage_range_V": [float(volt.min()), float(volt.max())],
            "time_s": t.tolist(), "rel_error": err.tolist()}


def bec_analysis(df) -> dict:
    """Relative difference (without - with) / with of RPM/V (and RPM) with and without the BEC (A.6).

    Parameters
    ----------
    df : pandas.DataFrame
        The BEC table: ``rpm_per_v_{with,without}_bec_rad_s_V`` [rad/s/V] and/or
        ``speed_{with,without}_bec_rad_s`` [rad/s].

    Returns
    -------
    dict
        ``rpm_per_volt`` and ``speed`` (those whose two columns exist): max, mean and mean absolute
        relative difference [%], and ``n``.
    """
    import numpy as np

    out = {}
    for key, a, b in (("rpm_per_volt", "rpm_per_v_without_bec_rad_s_V", "rpm_per_v_with_bec_rad_s_V"),
                      ("speed", "speed_without_bec_rad_s", "speed_with_bec_rad_s")):
        if a not in df.columns or b not in df.columns:
            continue
        x, y = df[a].to_numpy(float), df[b].to_numpy(float)
        ok = np.isfinite(x) & np.isfinite(y) & (y > 0)
        d = (x[ok] - y[ok]) / y[ok]
        out[key] = {"max_rel_diff_pct": float(np.max(np.abs(d)) * 100), "mean_rel_diff_pct": float(np.mean(d) * 100),
                    "mean_abs_rel_diff_pct": float(np.mean(np.abs(d)) * 100), "n": int(ok.sum())}
    return out

# --------------------------------------------------------------------- endurance (3.2.7, A.7)
def endurance_analysis(df, st: dict, bench: dict) -> dict:
    """Battery voltage over an endurance run: gaps, the knee where the voltage collapses, and the
    capacity arithmetic of eqs. 3.7-3.8.

    The knee is the first interval between valid samples from which every following interval is
    steeper than ``collapse_factor`` (default 4) times the median slope; its time is where the line
    fitted to the later half of the samples before the knee meets the line through the samples
    after it (clamped to the bracketing samples).  Times in s.

    Parameters
    ----------
    df : pandas.DataFrame
        The endurance table (Table A.7): ``time_s`` [s] and ``voltage_V`` [V] (NaN = gap).
    st : dict
        ``settings.motors.endurance``: ``collapse_factor`` [1], ``assumed_hover_current_A`` [A]
        (default the thesis's 18.805 A), ``design_endurance_min`` (minutes, default 10).
    bench : dict
        The parsed bench.yaml (``battery.capacity``).

    Returns
    -------
    dict
        Gaps, voltages [V], slopes [V/s], ``knee_s`` and ``knee_bracket_s`` [s], and the capacity
        arithmetic of eqs. 3.7-3.8 (``cap_min_mAh``, ``capacity_mAh``, ``endurance_assumed_current_s`` [s]).
    """
    import numpy as np

    t = df["time_s"].to_numpy(float)
    v = df["voltage_V"].to_numpy(float)
    ok = np.isfinite(v)
    gaps = t[~ok].tolist()
    tv, vv = t[ok], v[ok]
    factor = setting_float(st.get("collapse_factor"), "settings.motors.endurance.collapse_factor", 4.0)
    out = {"n_valid": int(ok.sum()), "gaps_s": gaps, "duration_s": float(t[-1] - t[0]),
           "start_voltage_V": float(vv[0]) if len(vv) else None, "end_voltage_V": float(vv[-1]) if len(vv) else None}
    if len(vv) >= 4:
        slope = np.diff(vv) / np.diff(tv)
        med = float(np.median(slope))
        out["median_slope_V_per_s"] = med
        steep = slope < factor * med if med < 0 else slope < -abs(factor * med)
        knee_i = None
        for i in range(len(slope)):
            if steep[i:].all():
                knee_i = i
                break
        if knee_i is not None and knee_i >= 2:
            # the line before the knee: the later half of the gentle part (the start settles faster)
            pre = (tv >= 0.5 * (tv[0] + tv[knee_i])) & (tv <= tv[knee_i])
            if pre.sum() < 3:
                pre = slice(0, knee_i + 1)
            lf_pre = ols_fit(tv[pre], vv[pre])
            post_t, post_v = tv[knee_i + 1:], vv[knee_i + 1:]
            out["knee_bracket_s"] = [float(tv[knee_i]), float(tv[knee_i + 1])]
            out["pre_knee_slope_V_per_s"] = lf_pre["slope"]
            out["pre_knee_line"] = [lf_pre["intercept"], lf_pre["slope"]]
            if len(post_t) >= 2:
                lf_post = ols_fit(post_t, post_v)
                out["post_knee_slope_V_per_s"] = lf_post["slope"]
                out["post_knee_line"] = [lf_post["intercept"], lf_post["slope"]]
                tk = (lf_post["intercept"] - lf_pre["intercept"]) / (lf_pre["slope"] - lf_post["slope"])
                out["knee_s"] = float(min(max(tk, tv[knee_i]), post_t[0]))
            else:
                # one sample after the knee: the collapse starts after the last gentle sample
                out["knee_s"] = float(tv[knee_i])
        else:
            out["knee_s"] = None
            out["knee_note"] = "no collapse of the voltage found"
    cap_C = bench_value(bench, "battery.capacity", "C")
    i_assumed = setting_float(st.get("assumed_hover_current_A"), "settings.motors.endurance.assumed_hover_current_A",
                     THESIS["assumed_current_A"])
    design_min = setting_float(st.get("design_endurance_min"), "settings.motors.endurance.design_endurance_min", 10.0)
    out["assumed_current_A"] = i_assumed
    out["cap_min_mAh"] = i_assumed * 1000 * design_min / 60.0        # eq. 3.7
    if cap_C is not None:
        out["capacity_mAh"] = cap_C / 3.6
        out["endurance_assumed_current_s"] = cap_C / i_assumed        # eq. 3.8
    return out


def current_at_pwm(a5, pwm: float, motor=None) -> dict:
    """Current (A) per motor at ``pwm`` interpolated linearly in Table A.5's I vs PWM.

    Parameters
    ----------
    a5 : pandas.DataFrame
        Table A.5 (kind ``pwm_rpm_per_volt``): ``motor``, ``pwm_us`` [us], ``current_A`` [A].
    pwm : float
        The command [us].
    motor : int or str, optional
        Only this motor (ids compared as :func:`~aliv3_ident.identify.settings.motor_key`); all when None.

    Returns
    -------
    dict
        Motor key -> current [A], or None when ``pwm`` is outside that motor's measured range.
    """
    import numpy as np

    out = {}
    for m in sorted(set(a5["motor"].tolist()), key=lambda v: int(v)):
        if motor is not None and motor_key(m) != motor_key(motor):
            continue
        d = a5[a5["motor"] == m]
        x, i = d["pwm_us"].to_numpy(float), d["current_A"].to_numpy(float)
        ok = np.isfinite(x) & np.isfinite(i)
        o = np.argsort(x[ok])
        xs, ii = x[ok][o], i[ok][o]
        if len(xs) < 2 or not (xs[0] <= pwm <= xs[-1]):
            out[motor_key(m)] = None
            continue
        out[motor_key(m)] = float(np.interp(pwm, xs, ii))
    return out
