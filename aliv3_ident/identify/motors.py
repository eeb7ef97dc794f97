"""Actuators (thesis 3.2.3-3.2.7): PWM-RPM, Time-RPM, RPM/V lines, BEC, endurance, hover point.

Two stages:

- :func:`identify_motors` — from Tables A.2-A.7 (kinds ``pwm_rpm``, ``time_rpm``, ``battery_vs_supply``,
  ``pwm_rpm_per_volt``, ``bec``, ``endurance``) and/or thrust-stand logs (``thrust_stand``, averaged
  per steady-state plateau by :func:`stand_steps`).  The model kept in params.yaml is the thesis's
  eq. 3.x line per motor, ``RPM/V = slope * PWM + intercept`` (OLS, statsmodels), i.e.
  ``omega = (slope * PWM + intercept) * V``.
- :func:`identify_hover` — per-motor hover PWM at the nominal battery voltage where each rotor
  gives m g / n (``omega0 = sqrt(m g / (n K_T))``), thrust-to-weight ratio, hover current.

All numbers inside are SI (rad/s, rad/s/V, V, A, N, s); PWM in microseconds.  The RPM/V lines are
converted to rpm/(V*us) and rpm/V only when written to params.yaml and in the thesis checks.
"""

from __future__ import annotations

import math
import re

import numpy as np

from aliv3_ident.ingest.campaign import bench_value
from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import Check, StageInput, StageResult, compare, quantity
from aliv3_ident.core.units import RPM

STAGE = "motors"
HOVER_STAGE = "hover"

# thesis 3.2.5 (printed): RPM/V = slope * PWM + intercept, rpm/(V us), rpm/V, R^2
THESIS_LINES = {"1": (0.5272, -364.17, 0.9987), "2": (0.5003, -331.63, 0.9976),
                "3": (0.5180, -341.19, 0.9932), "4": (0.5250, -360.84, 0.9986)}
# hover PWM derived from the thesis's numbers (C_T = 0.0140, lines above, 11.1 V) — ../shared/DESIGN.md
THESIS_HOVER_PWM = {"1": 1632.4, "2": 1655.1, "3": 1617.0, "4": 1632.9}
THESIS_HOVER_OMEGA = 577.0          # rad/s (5510 rpm)
THESIS_C_T = 0.0140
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
# what the printed tables give (issue 3: the thesis computed from unrounded data)
TABLE_VALUES = {"rpmv_spread_pct": 1.72, "rpm_est_max_pct": 0.92, "rpm_est_mean_pct": 0.48,
                "bec_max_pct": 1.22, "bec_mean_pct": 0.79}


# ------------------------------------------------------------------------------------- helpers
def _mkey(m) -> str:
    """Motor id as the params.yaml key ("1".."n")."""
    try:
        return str(int(m))
    except (TypeError, ValueError):
        return str(m)


def _per_motor(setting, default=None) -> dict:
    """A per-motor setting ``{1: x, "2": y}`` -> ``{"1": x, "2": y}`` (a non-mapping applies to all)."""
    if setting is None:
        return {}
    if isinstance(setting, dict):
        return {_mkey(k): v for k, v in setting.items()}
    return {"*": setting}


def _range(v, key: str, default=None):
    """A ``[lo, hi]`` setting as two floats (InputError naming the bench.yaml key)."""
    if v is None:
        return default
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise InputError("expected [low, high]", file="bench.yaml", column=key)
    try:
        lo, hi = float(v[0]), float(v[1])
    except (TypeError, ValueError):
        raise InputError("expected two numbers [low, high]", file="bench.yaml", column=key) from None
    if lo > hi:
        raise InputError("low is above high", file="bench.yaml", column=key)
    return lo, hi


def _num(v, key: str, default=None) -> float:
    if v is None:
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"'{v}' is not a number", file="bench.yaml", column=key) from None


def _header(df, col):
    return (df.attrs.get("headers") or {}).get(col, col)


def _need(df, cols, kind):
    for c in cols:
        if c not in df.columns:
            raise InputError(f"kind '{kind}' needs column '{c}'", file=df.attrs.get("source"), row=1)


def ols_fit(x, y, *, through_origin: bool = False) -> dict:
    """Ordinary least squares ``y = slope * x + intercept`` (statsmodels), SI in, SI out.

    Returns slope, intercept, their standard errors and 95 % confidence intervals, R^2 (uncentered
    when ``through_origin``), the residual standard error ``rse``, ``n``, residual degrees of freedom
    and the covariance ``[[var(intercept), cov], [cov, var(slope)]]``.  With no residual degree of
    freedom (two points for a line) the uncertainties are ``None``.
    """
    import statsmodels.api as sm

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = len(x)
    k = 1 if through_origin else 2
    if n < k:
        raise ValueError("not enough points for a fit")
    X = x[:, None] if through_origin else sm.add_constant(x, has_constant="add")
    if n == k:
        coef = np.linalg.solve(X, y)
        slope, icpt = (coef[0], 0.0) if through_origin else (coef[1], coef[0])
        return {"slope": float(slope), "intercept": float(icpt), "slope_stderr": None, "intercept_stderr": None,
                "slope_ci95": None, "intercept_ci95": None, "r2": 1.0, "rse": None, "n": n, "dof": 0,
                "cov": None, "through_origin": through_origin}
    r = sm.OLS(y, X).fit()
    ci = np.asarray(r.conf_int(0.05))
    cov = np.asarray(r.cov_params())
    if through_origin:
        out = {"slope": r.params[0], "intercept": 0.0, "slope_stderr": r.bse[0], "intercept_stderr": 0.0,
               "slope_ci95": ci[0].tolist(), "intercept_ci95": [0.0, 0.0],
               "cov": [[0.0, 0.0], [0.0, float(cov[0, 0])]]}
    else:
        out = {"slope": r.params[1], "intercept": r.params[0], "slope_stderr": r.bse[1],
               "intercept_stderr": r.bse[0], "slope_ci95": ci[1].tolist(), "intercept_ci95": ci[0].tolist(),
               "cov": cov.tolist()}
    out.update({"r2": float(r.rsquared), "rse": float(math.sqrt(r.scale)), "n": int(n), "dof": int(r.df_resid),
                "through_origin": through_origin})
    return {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in out.items()}


def _scale_fit(fit: dict, f: float) -> dict:
    """A fit's slope/intercept quantities multiplied by ``f`` (unit change at the edge)."""
    out = dict(fit)
    for k in ("slope", "intercept", "slope_stderr", "intercept_stderr", "rse"):
        if out.get(k) is not None:
            out[k] = out[k] * f
    for k in ("slope_ci95", "intercept_ci95"):
        if out.get(k) is not None:
            out[k] = [v * f for v in out[k]]
    if out.get("cov") is not None:
        out["cov"] = (np.asarray(out["cov"]) * f * f).tolist()
    return out


def robust_sigma(r) -> float:
    """1.4826 * median absolute deviation (a standard deviation robust to outliers)."""
    r = np.asarray(r, float)
    r = r[np.isfinite(r)]
    if len(r) == 0:
        return float("nan")
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


# -------------------------------------------------------------------------- PWM-RPM (3.2.3, A.2)
def pwm_rpm_analysis(df, st: dict) -> dict:
    """Per-motor cubic spline of rotor speed vs PWM, a line over the operating region, and the
    spread between motors around the operating point.

    Settings (``settings.motors.pwm_rpm``): ``operating_region_us`` [lo, hi] (default [1400, 1600]),
    ``operating_point_us`` (default the middle), ``exclude_above_us`` {motor: PWM} (points above it
    are not used, e.g. motor 1 vibrating above 1850 us).  Speeds in rad/s, slopes in rad/s/us.
    """
    from scipy.interpolate import CubicSpline

    region = _range(st.get("operating_region_us"), "settings.motors.pwm_rpm.operating_region_us", (1400.0, 1600.0))
    op = _num(st.get("operating_point_us"), "settings.motors.pwm_rpm.operating_point_us", sum(region) / 2)
    excl = _per_motor(st.get("exclude_above_us"))
    cols = sorted((c for c in df.columns if re.match(r"^speed_motor_\d+_rad_s$", c)),
                  key=lambda c: int(re.findall(r"\d+", c)[0]))
    x_all = df["pwm_us"].to_numpy(float)
    motors, splines = {}, {}
    grid = np.linspace(region[0], region[1], 81)
    for c in cols:
        m = _mkey(re.findall(r"\d+", c)[0])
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
    and both models are refitted without them.  Returns slopes (rad/s^2), ``breakpoint_s``,
    ``tau_s`` and rms residuals (rad/s), and the outlier indices into ``t``.
    """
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
    """Two-regime fits of every ``speed_<pwm>us[...]_rad_s`` column of a Time-RPM log (Table A.3)."""
    k = _num(st.get("outlier_k"), "settings.motors.time_rpm.outlier_k", 4.0)
    t = df["time_s"].to_numpy(float)
    out = {}
    for c in df.columns:
        m = re.match(r"^speed_(\d+)us(\w*)_rad_s$", c)
        if not m:
            continue
        label = f"{m.group(1)}us{m.group(2)}"
        fit = fit_two_regimes(t, df[c].to_numpy(float), outlier_k=k)
        fit["pwm_us"] = float(m.group(1))
        fit["column"] = _header(df, c)
        fit["outlier_lines"] = [int(df.index[i]) for i in fit.get("outliers", [])]
        fit["outlier_times_s"] = [float(t[i]) for i in fit.get("outliers", [])]
        w = df[c].to_numpy(float)
        ok = np.isfinite(w)
        fit["drop_pct"] = float((w[ok][0] - w[ok][-1]) / w[ok][0] * 100) if ok.sum() >= 2 else None
        out[label] = fit
    return out


def battery_vs_supply_analysis(df) -> dict:
    """Linear trend and range of the rotor speed on the battery and on the 11.1 V supply (A.4)."""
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
    """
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
    """Relative difference (without - with) / with of RPM/V (and RPM) with and without the BEC (A.6)."""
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


# -------------------------------------------------------------- PWM-RPM/V lines (3.2.5, A.5)
def rpm_per_volt_regressions(df, st: dict) -> dict:
    """OLS of RPM/V (rad/s/V) on PWM (us) per motor over its fit range, and the model validation.

    Settings (``settings.motors.rpm_per_volt``): ``fit_range_us`` {motor: [lo, hi]} and
    ``default_fit_range_us`` (default all points).  Validation: the RPM estimated from the line and
    the measured voltage vs the measured RPM (= RPM/V * V), relative error per motor and PWM.
    """
    ranges = _per_motor(st.get("fit_range_us"))
    dflt = _range(st.get("default_fit_range_us"), "settings.motors.rpm_per_volt.default_fit_range_us",
                  (-math.inf, math.inf))
    lines, validation = {}, []
    src = df.attrs.get("source")
    for m in sorted(set(df["motor"].tolist()), key=lambda v: int(v)):
        mk = _mkey(m)
        d = df[df["motor"] == m]
        x = d["pwm_us"].to_numpy(float)
        y = d["rpm_per_v_rad_s_V"].to_numpy(float)
        rng = _range(ranges.get(mk, ranges.get("*")), f"settings.motors.rpm_per_volt.fit_range_us.{mk}", dflt)
        ok = np.isfinite(x) & np.isfinite(y) & (x >= rng[0]) & (x <= rng[1])
        if ok.sum() < 2:
            raise InputError(f"motor {mk}: fewer than 2 points with RPM/V in the fit range "
                             f"{rng[0]:g}-{rng[1]:g} us", file=src, column=_header(df, "rpm_per_v_rad_s_V"))
        fit = ols_fit(x[ok], y[ok])
        fit["fit_range_us"] = [float(rng[0]) if np.isfinite(rng[0]) else float(x[ok].min()),
                               float(rng[1]) if np.isfinite(rng[1]) else float(x[ok].max())]
        fit["pwm_us"] = x[ok].tolist()
        fit["source"] = "pwm_rpm_per_volt"
        lines[mk] = fit
        volt = d["voltage_V"].to_numpy(float) if "voltage_V" in d else np.full(len(d), np.nan)
        tab = d["relative_error_1"].to_numpy(float) if "relative_error_1" in d else np.full(len(d), np.nan)
        for xi, yi, vi, ti, line in zip(x, y, volt, tab, d.index):
            if not (np.isfinite(xi) and np.isfinite(yi)):
                continue
            est = (fit["slope"] * xi + fit["intercept"]) * vi
            meas = yi * vi
            validation.append({"motor": mk, "pwm_us": float(xi), "in_fit": bool(rng[0] <= xi <= rng[1]),
                               "omega_measured_rad_s": float(meas), "omega_line_rad_s": float(est),
                               "rel_error_line": float(abs(est - meas) / meas) if np.isfinite(meas) else None,
                               "rel_error_tabulated": float(ti) if np.isfinite(ti) else None, "line": int(line)})
    return {"lines": lines, "validation": validation}


def _validation_summary(validation, region) -> dict:
    """Per-PWM averages over motors of the validation errors (Figure 3.13), in %."""
    import pandas as pd

    v = pd.DataFrame(validation)
    out = {}
    for key in ("rel_error_line", "rel_error_tabulated"):
        if key not in v or v[key].isna().all():
            continue
        g = v.groupby("pwm_us")[key].mean() * 100
        near = g[(g.index >= region[0]) & (g.index <= region[1])]
        out[key] = {"per_pwm_mean_pct": {str(int(k)): float(x) for k, x in g.items()},
                    "max_near_op_pct": float(near.max()) if len(near) else None,
                    "max_per_pwm_mean_pct": float(g.max()), "max_single_pct": float(v[key].max() * 100)}
    return out


# --------------------------------------------------------------------- endurance (3.2.7, A.7)
def endurance_analysis(df, st: dict, bench: dict) -> dict:
    """Battery voltage over an endurance run: gaps, the knee where the voltage collapses, and the
    capacity arithmetic of eqs. 3.7-3.8.

    The knee is the first interval between valid samples from which every following interval is
    steeper than ``collapse_factor`` (default 4) times the median slope; its time is where the line
    fitted to the later half of the samples before the knee meets the line through the samples
    after it (clamped to the bracketing samples).  Times in s.
    """
    t = df["time_s"].to_numpy(float)
    v = df["voltage_V"].to_numpy(float)
    ok = np.isfinite(v)
    gaps = t[~ok].tolist()
    tv, vv = t[ok], v[ok]
    factor = _num(st.get("collapse_factor"), "settings.motors.endurance.collapse_factor", 4.0)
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
    i_assumed = _num(st.get("assumed_hover_current_A"), "settings.motors.endurance.assumed_hover_current_A",
                     THESIS["assumed_current_A"])
    design_min = _num(st.get("design_endurance_min"), "settings.motors.endurance.design_endurance_min", 10.0)
    out["assumed_current_A"] = i_assumed
    out["cap_min_mAh"] = i_assumed * 1000 * design_min / 60.0        # eq. 3.7
    if cap_C is not None:
        out["capacity_mAh"] = cap_C / 3.6
        out["endurance_assumed_current_s"] = cap_C / i_assumed        # eq. 3.8
    return out


def current_at_pwm(a5, pwm: float, motor=None) -> dict:
    """Current (A) per motor at ``pwm`` interpolated linearly in Table A.5's I vs PWM."""
    out = {}
    for m in sorted(set(a5["motor"].tolist()), key=lambda v: int(v)):
        if motor is not None and _mkey(m) != _mkey(motor):
            continue
        d = a5[a5["motor"] == m]
        x, i = d["pwm_us"].to_numpy(float), d["current_A"].to_numpy(float)
        ok = np.isfinite(x) & np.isfinite(i)
        o = np.argsort(x[ok])
        xs, ii = x[ok][o], i[ok][o]
        if len(xs) < 2 or not (xs[0] <= pwm <= xs[-1]):
            out[_mkey(m)] = None
            continue
        out[_mkey(m)] = float(np.interp(pwm, xs, ii))
    return out


# ------------------------------------------------------------------- thrust-stand logs (plateaus)
STAND_QUANTITIES = ("speed_rad_s", "thrust_N", "torque_N_m", "voltage_V", "current_A")


def _sign(setting, values, key):
    if setting in (None, "auto"):
        v = values[np.isfinite(values)]
        if len(v) == 0:
            return 1.0, False
        top = v[np.abs(v) >= np.quantile(np.abs(v), 0.8)]
        s = -1.0 if np.median(top) < 0 else 1.0
        return s, s < 0
    try:
        s = float(setting)
    except (TypeError, ValueError):
        raise InputError("must be 1, -1 or auto", file="bench.yaml", column=key) from None
    if s not in (1.0, -1.0):
        raise InputError("must be 1, -1 or auto", file="bench.yaml", column=key)
    return s, False


def detect_plateaus(pwm, t, *, tol_us: float = 0.5, min_samples: int = 3, settle_s: float = 0.5):
    """Steady-state plateaus of a continuous log: runs of consecutive samples at the same command.

    A plateau is a run of at least ``min_samples`` consecutive rows whose PWM stays within
    ``tol_us`` of the run's first value (ramp rows, with a PWM changing every sample, form runs of
    one and are rejected).  The first ``settle_s`` seconds of each plateau (the rotor still
    accelerating) are dropped; if time is not monotonic inside a run, the number of samples to drop
    is taken from the median sample interval.  Returns a list of index arrays (rows kept), one per
    plateau, and the count of ramp samples rejected.
    """
    pwm = np.asarray(pwm, float)
    t = np.asarray(t, float) if t is not None else None
    runs, start = [], 0
    for i in range(1, len(pwm) + 1):
        if i == len(pwm) or abs(pwm[i] - pwm[start]) > tol_us:
            runs.append(np.arange(start, i))
            start = i
    plateaus, ramp = [], 0
    dt = float(np.median(np.abs(np.diff(t)))) if t is not None and len(t) > 1 else 0.0
    for r in runs:
        if len(r) < min_samples:
            ramp += len(r)
            continue
        keep = r
        if settle_s > 0 and t is not None and np.all(np.isfinite(t[r])):
            tr = t[r]
            if np.all(np.diff(tr) >= 0):
                keep = r[tr - tr[0] >= settle_s]
            elif dt > 0:
                keep = r[int(math.ceil(settle_s / dt)):]
        if len(keep) >= max(2, min_samples // 2):
            plateaus.append(keep)
        else:
            ramp += len(r)
    return plateaus, ramp


def stand_steps(df, meta: dict | None = None, st: dict | None = None, name: str = "stand") -> tuple:
    """One row per steady step of a thrust-stand log: n, mean and std of each quantity.

    Continuous logs (ramps between holds) go through :func:`detect_plateaus`; logs that are already
    one averaged row per step (no two consecutive rows at the same PWM), and slow sweeps without any
    plateau, pass through with n = 1.
    Thrust (and torque) signs: ``thrust_sign`` / ``torque_sign`` = 1, -1 or auto (log meta or
    settings; auto makes the values at high throttle positive — stands are often mounted upside down).
    Returns ``(steps DataFrame, info dict)``; SI units.
    """
    import pandas as pd

    meta = dict(meta or {})
    st = dict(st or {})
    src = df.attrs.get("source")
    key = f"logs.{name}"
    info = {"log": name, "rows": int(len(df)), "warnings": []}
    d = df[np.isfinite(df["pwm_us"].to_numpy(float)) & np.isfinite(df["thrust_N"].to_numpy(float))]
    info["rows_dropped_missing"] = int(len(df) - len(d))
    if len(d) == 0:
        raise InputError("no row has both an ESC command and a thrust", file=src, column=_header(df, "pwm_us"))
    sgn, flipped = _sign(meta.get("thrust_sign", st.get("thrust_sign")), d["thrust_N"].to_numpy(float),
                         f"{key}.thrust_sign")
    info["thrust_sign"] = sgn
    if flipped:
        info["warnings"].append(f"{name}: thrust is negative at high throttle (stand mounted upside down?); "
                                f"its sign was flipped (set thrust_sign: 1 to keep it)")
    tsgn = 1.0
    if "torque_N_m" in d:
        tsgn, tfl = _sign(meta.get("torque_sign", st.get("torque_sign")), d["torque_N_m"].to_numpy(float),
                          f"{key}.torque_sign")
        info["torque_sign"] = tsgn
    tol = _num(st.get("plateau_pwm_tol_us"), "settings.motors.stand.plateau_pwm_tol_us", 0.5)
    nmin = int(_num(st.get("plateau_min_samples"), "settings.motors.stand.plateau_min_samples", 3))
    settle = _num(st.get("plateau_settle_s"), "settings.motors.stand.plateau_settle_s", 0.5)
    pwm = d["pwm_us"].to_numpy(float)
    t = d["time_s"].to_numpy(float) if "time_s" in d else None
    if t is not None:
        back = np.flatnonzero(np.diff(t) < 0)
        info["time_backwards_at_lines"] = [int(d.index[i + 1]) for i in back[:10]]
    same_next = np.abs(np.diff(pwm)) <= tol
    averaged = len(pwm) < 2 or not same_next.any()
    quantities = [q for q in STAND_QUANTITIES if q in d.columns]
    vals = {q: d[q].to_numpy(float) * (sgn if q == "thrust_N" else tsgn if q == "torque_N_m" else 1.0)
            for q in quantities}
    rows = []
    if averaged:
        info["mode"] = "averaged steps (one row per step)"
        groups = [np.array([i]) for i in range(len(d))]
        info["ramp_samples_rejected"] = 0
    else:
        info["mode"] = "continuous log: plateau detection"
        groups, ramp = detect_plateaus(pwm, t, tol_us=tol, min_samples=nmin, settle_s=settle)
        info["ramp_samples_rejected"] = int(ramp)
        if not groups:
            info["warnings"].append(f"{name}: no run of {nmin} rows at one PWM; every row is taken as one step")
            info["mode"] = "averaged steps (no plateau found)"
            groups = [np.array([i]) for i in range(len(d))]
            info["ramp_samples_rejected"] = 0
    for g in groups:
        r = {"log": name, "pwm_us": float(np.mean(pwm[g])), "n": int(len(g)),
             "line_first": int(d.index[g[0]]), "line_last": int(d.index[g[-1]])}
        if t is not None:
            r["time_start_s"] = float(t[g[0]])
            r["time_end_s"] = float(t[g[-1]])
        for q in quantities:
            x = vals[q][g]
            x = x[np.isfinite(x)]
            r[q] = float(np.mean(x)) if len(x) else math.nan
            r[f"{q}_std"] = float(np.std(x, ddof=1)) if len(x) > 1 else math.nan
        rows.append(r)
    steps = pd.DataFrame(rows)
    info["n_steps"] = int(len(steps))
    if "speed_rad_s" not in steps:
        info["warnings"].append(f"{name}: no rotor-speed column; speed-based fits skipped")
    return steps, info


def stand_tables(inp: StageInput, st: dict) -> tuple:
    """Steps of every thrust_stand log of ``inp`` (concatenated, with ``log`` and ``motor``) and infos."""
    import pandas as pd

    frames, infos = [], {}
    for name, df in sorted(inp.of_kind("thrust_stand").items()):
        meta = inp.logs[name].meta if name in inp.logs else {}
        steps, info = stand_steps(df, meta, st, name)
        steps.insert(1, "motor", _mkey(meta.get("motor", 1)))
        # a log may name its own propeller radius / air density (else bench.yaml's are used)
        for key, col, unit in (("propeller_radius", "radius_m", "m"), ("air_density", "air_density_kg_m3", "kg/m^3")):
            if key in meta:
                steps[col] = bench_value({key: meta[key]}, key, unit, file="bench.yaml")
        frames.append(steps)
        infos[name] = info
    if not frames:
        return None, {}
    return pd.concat(frames, ignore_index=True), infos


def stand_lines(steps, st: dict) -> dict:
    """RPM/V (rad/s/V) vs PWM lines per motor from stand steps (rotor turning, in the fit range)."""
    ranges = _per_motor(st.get("fit_range_us"))
    dflt = _range(st.get("default_fit_range_us"), "settings.motors.rpm_per_volt.default_fit_range_us",
                  (-math.inf, math.inf))
    frac = _num(st.get("min_speed_fraction"), "settings.motors.rpm_per_volt.min_speed_fraction", 0.05)
    out = {}
    if steps is None or "speed_rad_s" not in steps or "voltage_V" not in steps:
        return out
    for mk, d in steps.groupby("motor"):
        rng = _range(ranges.get(mk, ranges.get("*")), f"settings.motors.rpm_per_volt.fit_range_us.{mk}", dflt)
        w, v, x = d["speed_rad_s"].to_numpy(float), d["voltage_V"].to_numpy(float), d["pwm_us"].to_numpy(float)
        ok = np.isfinite(w) & np.isfinite(v) & (v > 0) & (w > frac * np.nanmax(w)) & (x >= rng[0]) & (x <= rng[1])
        if ok.sum() < 3:
            continue
        fit = ols_fit(x[ok], w[ok] / v[ok])
        fit["fit_range_us"] = [float(x[ok].min()), float(x[ok].max())]
        fit["pwm_us"] = x[ok].tolist()
        fit["source"] = "thrust_stand"
        fit["speed_line"] = {k: ols_fit(x[ok], w[ok])[k] for k in ("slope", "intercept", "r2")}
        out[mk] = fit
    return out


# ----------------------------------------------------------------------------------- the stage
def identify_motors(inp: StageInput) -> StageResult:
    """Stage ``motors``: thesis 3.2.3-3.2.7 from Tables A.2-A.7 and/or thrust-stand logs.

    Settings: ``settings.motors`` with blocks ``pwm_rpm``, ``time_rpm``, ``rpm_per_volt``,
    ``endurance``, ``stand`` (see docs/actuators.md) and ``compare_with_thesis`` (default true).
    """
    st = inp.settings or {}
    res = StageResult()
    kinds = ("pwm_rpm", "time_rpm", "battery_vs_supply", "pwm_rpm_per_volt", "bec", "endurance", "thrust_stand")
    present = {k: inp.of_kind(k) for k in kinds}
    if not any(present.values()):
        res.skipped = "no " + ", ".join(kinds) + " log in the campaign"
        return res
    thesis = bool(st.get("compare_with_thesis", True))
    done, skipped = [], []
    res.results["sub_analyses"] = {"done": done, "skipped": skipped}

    def first(kind):
        tabs = present[kind]
        if len(tabs) > 1:
            res.warnings.append(f"{len(tabs)} logs of kind {kind}; only {sorted(tabs)[0]} is analysed")
        return sorted(tabs.items())[0] if tabs else (None, None)

    # PWM-RPM -----------------------------------------------------------------------------
    name, df = first("pwm_rpm")
    if df is not None:
        a = pwm_rpm_analysis(df, st.get("pwm_rpm") or {})
        splines = a.pop("_splines")
        res.results["pwm_rpm"] = a
        res.figures["fig3_7_pwm_rpm"] = _fig_pwm_rpm(df, a, splines)
        done.append("pwm_rpm (3.2.3)")
        if thesis and "spread_at_op_pct" in a:
            res.checks.append(compare("3.2.3 spread between motors around the operating point",
                                      a["spread_at_op_pct"], THESIS["pwm_rpm_spread_pct"], "%", digits=1,
                                      reason_if_differs=(
                                          f"the thesis does not define its spread; (max-min)/mean of the splines "
                                          f"is {a['spread_at_op_pct']:.2f} % at {a['operating_point_us']:g} us and "
                                          f"at least {a['spread_min_in_region_pct']:.2f} % anywhere in "
                                          f"{a['operating_region_us'][0]:g}-{a['operating_region_us'][1]:g} us")))
    else:
        skipped.append("pwm_rpm (no pwm_rpm log)")

    # Time-RPM + battery vs supply -----------------------------------------------------------
    name, df = first("time_rpm")
    tr = None
    if df is not None:
        tr = time_rpm_analysis(df, st.get("time_rpm") or {})
        res.results["time_rpm"] = tr
        res.figures["fig3_8_time_rpm"] = _fig_time_rpm(df, tr)
        done.append("time_rpm (3.2.4)")
        for label, f in tr.items():
            if f.get("outlier_lines"):
                res.warnings.append(f"time_rpm {label}: sample(s) at t = "
                                    f"{', '.join(f'{x:g}' for x in f['outlier_times_s'])} s (line(s) "
                                    f"{', '.join(map(str, f['outlier_lines']))}) are outliers of the two-regime "
                                    f"fit and were left out")
            if thesis and "breakpoint_s" in f:
                res.checks.append(compare(f"3.2.4 end of the steep first regime, {label} (+-50 %)",
                                          f["breakpoint_s"], 200.0, "s", rel=0.5,
                                          reason_if_differs="the breakpoint of the piecewise-linear fit is far "
                                                            "from the ~200 s the thesis reads off Figure 3.8"))
    else:
        skipped.append("time_rpm (no time_rpm log)")
    name, df = first("battery_vs_supply")
    if df is not None:
        bs = battery_vs_supply_analysis(df)
        res.results["battery_vs_supply"] = bs
        res.figures["fig3_9_battery_vs_supply"] = _fig_battery_supply(df, bs)
        done.append("battery_vs_supply (3.2.4 i)")
        if thesis:
            ps, bt = bs["power_supply"], bs["battery"]
            res.checks.append(Check("3.2.4 i on the 11.1 V supply the speed stays in a narrow range",
                                    ours=round(ps["range_pct"], 3), thesis="constrained range", unit="%",
                                    status="matches" if ps["range_pct"] < 0.25 * bt["range_pct"] else "differs",
                                    reason=f"battery range {bt['range_pct']:.2f} %, slope "
                                           f"{bt['slope_rad_s2'] / RPM * 60:.2f} rpm/min vs supply "
                                           f"{ps['slope_rad_s2'] / RPM * 60:.2f} rpm/min"))
    else:
        skipped.append("battery_vs_supply (no battery_vs_supply log)")

    # RPM/V over time and BEC ------------------------------------------------------------------
    name, df = first("bec")
    if df is not None:
        have_k = {"rpm_per_v_with_bec_rad_s_V", "rpm_per_v_without_bec_rad_s_V"} <= set(df.columns)
        if "rpm_per_v_with_bec_rad_s_V" in df.columns:
            rv = rpm_per_volt_time_analysis(df)
            res.results["rpm_per_volt_time"] = {k: v for k, v in rv.items() if k not in ("time_s", "rel_error")}
            res.figures["fig3_11_rpm_per_volt_time"] = _fig_rpmv_time(df, rv)
            done.append("rpm_per_volt over time (3.2.4 ii)")
            if thesis:
                why = ("the thesis computed from unrounded RPM/V; the printed Table A.6 (RPM/V to 1 rpm/V) "
                       "gives {:.2f} %")
                for k, ours in (("rpmv_spread_pct", rv["spread_pct"]), ("rpm_est_max_pct", rv["rpm_est_max_error_pct"]),
                                ("rpm_est_mean_pct", rv["rpm_est_mean_error_pct"])):
                    nd = 1 if k == "rpm_est_max_pct" else 2
                    label = {"rpmv_spread_pct": "max relative difference of RPM/V over time",
                             "rpm_est_max_pct": "max relative error of RPM = mean(RPM/V) * V",
                             "rpm_est_mean_pct": "mean relative error of RPM = mean(RPM/V) * V"}[k]
                    res.checks.append(compare(f"3.2.4 ii {label}", ours, THESIS[k], "%", digits=nd,
                                              reason_if_differs=why.format(ours)))
                    res.checks.append(compare(f"3.2.4 ii {label} (from the printed table, issue 3)", ours,
                                              TABLE_VALUES[k], "%", digits=2,
                                              reason_if_differs="not reproduced from the printed Table A.6"))
        else:
            skipped.append("rpm_per_volt over time (bec log has no RPM/V with BEC column)")
        if have_k:
            b = bec_analysis(df)
            res.results["bec"] = b
            res.figures["fig3_14_bec"] = _fig_bec(df, b)
            done.append("bec (3.2.6)")
            if thesis:
                rb = b["rpm_per_volt"]
                for k, ours in (("bec_max_pct", rb["max_rel_diff_pct"]), ("bec_mean_pct", rb["mean_rel_diff_pct"])):
                    label = "max" if "max" in k else "mean"
                    res.checks.append(compare(f"3.2.6 {label} relative difference of RPM/V with/without BEC",
                                              ours, THESIS[k], "%", digits=2,
                                              reason_if_differs=f"the thesis computed from unrounded RPM/V; the "
                                                                f"printed Table A.6 gives {ours:.2f} %"))
                    res.checks.append(compare(f"3.2.6 {label} relative difference of RPM/V with/without BEC "
                                              f"(from the printed table, issue 3)", ours, TABLE_VALUES[k], "%", digits=2,
                                              reason_if_differs="not reproduced from the printed Table A.6"))
        else:
            skipped.append("bec (the bec log lacks the RPM/V with and without BEC columns)")
    else:
        skipped.append("rpm_per_volt over time and bec (no bec log)")

    # RPM/V lines ------------------------------------------------------------------------------
    rst = st.get("rpm_per_volt") or {}
    lines = {}
    name5, a5 = first("pwm_rpm_per_volt")
    if a5 is not None:
        reg = rpm_per_volt_regressions(a5, rst)
        lines.update(reg["lines"])
        vreg = _range(rst.get("validation_region_us"), "settings.motors.rpm_per_volt.validation_region_us",
                      (1400.0, 1600.0))
        vs = _validation_summary(reg["validation"], vreg)
        res.results["validation"] = {"per_point": reg["validation"], "summary": vs, "region_us": list(vreg)}
        res.figures["fig3_13_relative_error"] = _fig_validation(reg["validation"])
        done.append("rpm_per_volt regressions (3.2.5)")
        import pandas as pd
        res.tables["validation"] = pd.DataFrame(reg["validation"])
        if thesis:
            for mk, fit in reg["lines"].items():
                if mk not in THESIS_LINES:
                    continue
                ts, ti, tr2 = THESIS_LINES[mk]
                rng = f"{fit['fit_range_us'][0]:g}-{fit['fit_range_us'][1]:g} us"
                why = (f"fit range {rng}; motor 3 reproduces only with 1150-1900 us, motors 1, 2, 4 with 1150-1750 us "
                       f"(DESIGN.md known problem 1)")
                res.checks.append(compare(f"3.2.5 motor {mk} slope", fit["slope"] / RPM, ts, "rpm/(V*us)", digits=4,
                                          reason_if_differs=why))
                res.checks.append(compare(f"3.2.5 motor {mk} intercept", fit["intercept"] / RPM, ti, "rpm/V", digits=2,
                                          reason_if_differs=why))
                res.checks.append(compare(f"3.2.5 motor {mk} R^2", fit["r2"], tr2, "", digits=4, reason_if_differs=why))
            tab = vs.get("rel_error_tabulated") or {}
            lin = vs.get("rel_error_line") or {}
            if tab:
                res.checks.append(Check("3.2.5 validation: mean relative error near the operating point < 1 % "
                                        "(tabulated column)", ours=tab["max_near_op_pct"],
                                        thesis=THESIS["validation_near_op_pct"], unit="%",
                                        status="matches" if tab["max_near_op_pct"] < 1.0 else "differs",
                                        reason=f"per-PWM mean over motors at {vreg[0]:g}-{vreg[1]:g} us"))
                res.checks.append(Check("3.2.5 validation: relative error never above 4.5 % (tabulated column)",
                                        ours=tab["max_single_pct"], thesis=THESIS["validation_max_pct"], unit="%",
                                        status="matches" if tab["max_single_pct"] <= 4.5 else "differs"))
            if lin:
                res.checks.append(Check("3.2.5 validation: relative error of the lines near the operating point < 1 %",
                                        ours=lin["max_near_op_pct"], thesis=THESIS["validation_near_op_pct"], unit="%",
                                        status="matches" if lin["max_near_op_pct"] < 1.0 else "differs",
                                        reason="line vs the mean RPM/V of Table A.5 (V cancels); the thesis's "
                                               "column averages over the 1000 s of each run"))
                res.checks.append(Check("3.2.5 validation: relative error of the lines never above 4.5 %",
                                        ours=lin["max_single_pct"], thesis=THESIS["validation_max_pct"], unit="%",
                                        status="matches" if lin["max_single_pct"] <= 4.5 else "differs",
                                        reason="largest: motor 3 at 1650 us, whose RPM/V (533.6) is an outlier "
                                               "(DESIGN.md known problem 2)"))
    else:
        skipped.append("rpm_per_volt regressions (no pwm_rpm_per_volt log)")

    # thrust stands --------------------------------------------------------------------------
    sst = st.get("stand") or {}
    steps, infos = stand_tables(inp, sst)
    if steps is not None:
        res.tables["stand_steps"] = steps
        res.results["stand"] = infos
        for nm, info in infos.items():
            res.warnings.extend(info.pop("warnings", []))
            res.figures[f"stand_{nm}_plateaus"] = _fig_stand(inp.tables[nm], steps[steps["log"] == nm], nm)
        sl = stand_lines(steps, rst)
        for mk, fit in sl.items():
            if mk in lines:
                res.warnings.append(f"motor {mk} has both a Table A.5 line and a thrust-stand line; "
                                    f"params.yaml keeps the Table A.5 one (the stand line is in results)")
                res.results.setdefault("stand_lines", {})[mk] = fit
            else:
                lines[mk] = fit
        if not sl:
            res.warnings.append("thrust-stand logs: no RPM/V line (needs speed and voltage on at least 3 steps)")
        done.append("thrust_stand plateaus")
    else:
        skipped.append("thrust_stand (no thrust_stand log)")

    if lines:
        res.figures["fig3_12_rpm_per_volt"] = _fig_lines(a5, steps, lines)
        res.results["rpm_per_volt"] = {"lines": lines}
        motors_p = {}
        for mk, fit in lines.items():
            rng = fit["fit_range_us"]
            note = (f"OLS of RPM/V on PWM over {rng[0]:g}-{rng[1]:g} us ({fit['n']} points, {fit['source']}); "
                    f"omega = (slope*PWM + intercept)*V")
            fr = _scale_fit(fit, 1.0 / RPM)   # rad/s/V -> rpm/V at the edge
            motors_p[mk] = {"rpm_per_volt": {
                "slope": quantity(_sig(fr["slope"]), "rpm/(V*us)", stage=STAGE, stderr=_sig(fr["slope_stderr"]),
                                  ci95=_sig(fr["slope_ci95"]), note=note),
                "intercept": quantity(_sig(fr["intercept"]), "rpm/V", stage=STAGE, stderr=_sig(fr["intercept_stderr"]),
                                      ci95=_sig(fr["intercept_ci95"])),
                "r2": quantity(_sig(fr["r2"]), "1", stage=STAGE),
                "residual_std": quantity(_sig(fr["rse"]), "rpm/V", stage=STAGE) if fr["rse"] is not None else None,
                "cov_slope_intercept": quantity(_sig(fr["cov"][0][1]), "(rpm/V)^2/us", stage=STAGE)
                if fr["cov"] is not None else None,
                "fit_range": quantity([float(rng[0]), float(rng[1])], "us", stage=STAGE)}}
            motors_p[mk]["rpm_per_volt"] = {k: v for k, v in motors_p[mk]["rpm_per_volt"].items() if v is not None}
        res.params["motors"] = motors_p

    # endurance -------------------------------------------------------------------------------
    name, df = first("endurance")
    if df is not None:
        e = endurance_analysis(df, st.get("endurance") or {}, inp.bench)
        pwm_e = inp.logs[name].meta.get("pwm_us") if name in inp.logs else None
        if pwm_e is not None and a5 is not None:
            cur = current_at_pwm(a5, float(pwm_e))
            if all(v is not None for v in cur.values()):
                tot = sum(cur.values())
                e["pwm_us"] = float(pwm_e)
                e["predicted_current_A"] = {"per_motor": cur, "total": tot}
                if e.get("capacity_mAh"):
                    e["predicted_endurance_s"] = e["capacity_mAh"] * 3.6 / tot
        res.results["endurance"] = e
        res.figures["fig3_15_endurance"] = _fig_endurance(df, e)
        done.append("endurance (3.2.7)")
        if thesis:
            res.checks.append(compare("eq. 3.7 minimum capacity", e["cap_min_mAh"], THESIS["cap_min_mAh"], "mAh", digits=0))
            if "endurance_assumed_current_s" in e:
                res.checks.append(compare("eq. 3.8 endurance with 18.805 A", e["endurance_assumed_current_s"] / 60,
                                          THESIS["endurance_min"], "min", digits=2))
            if e.get("knee_s") is not None:
                br = e["knee_bracket_s"]
                inside = br[0] / 60 - 1e-9 <= THESIS["knee_min"] <= br[1] / 60 + 1e-9
                res.checks.append(Check("3.2.7 voltage collapses from about 14.5 min", ours=round(e["knee_s"] / 60, 3),
                                        thesis=THESIS["knee_min"], unit="min",
                                        status="matches" if inside else "differs",
                                        reason=f"the collapse lies between the samples at {br[0] / 60:g} and "
                                               f"{br[1] / 60:g} min (Table A.7 has gaps there); the crossing of the "
                                               f"fitted lines is at {e['knee_s'] / 60:.2f} min"))
            if "predicted_endurance_s" in e and e.get("knee_s"):
                res.checks.append(Check(f"endurance at {e['pwm_us']:g} us predicted from Table A.5's currents vs the knee",
                                        ours=round(e["predicted_endurance_s"] / 60, 3), thesis=round(e["knee_s"] / 60, 3),
                                        unit="min", status="info",
                                        reason=f"{e['predicted_current_A']['total']:.2f} A in total at {e['pwm_us']:g} us "
                                               f"(4 motors, linear interpolation of A.5) drains "
                                               f"{e['capacity_mAh']:.0f} mAh in {e['predicted_endurance_s'] / 60:.1f} min"))
    else:
        skipped.append("endurance (no endurance log)")

    if skipped:
        res.warnings.append("skipped: " + "; ".join(skipped))
    return res


def _sig(v, n: int = 6):
    """``v`` rounded to ``n`` significant digits (lists elementwise); None stays None."""
    if v is None:
        return None
    if isinstance(v, (list, tuple)):
        return [_sig(x, n) for x in v]
    v = float(v)
    if v == 0 or not math.isfinite(v):
        return v
    return float(f"{v:.{n}g}")


# ------------------------------------------------------------------------------------- hover
def _rho_r(bench):
    """(air density kg/m^3, propeller radius m, rho*pi*r^4) from bench.yaml (None when missing)."""
    rho = bench_value(bench, "conditions.air_density", "kg/m^3")
    r = bench_value(bench, "propeller.radius", "m")
    return rho, r, (rho * math.pi * r ** 4 if rho and r else None)


def identify_hover(inp: StageInput) -> StageResult:
    """Stage ``hover``: per-motor hover PWM at the nominal voltage, thrust/weight, hover current.

    ``omega0 = sqrt(m g / (n K_T))`` with K_T from the propellers stage and ``n`` rotors
    (``settings.hover.rotors``, else the number of ``vehicle.rotors``, else 4); each motor's line
    gives ``PWM = (omega0 / V - intercept) / slope`` at ``V`` = battery.nominal_voltage
    (``settings.hover.voltage_V`` overrides).  The stderr combines K_T's and the line's covariance.
    """
    st = inp.settings or {}
    res = StageResult()
    mot = inp.upstream.get("motors")
    prop = inp.upstream.get("propellers")
    lines = ((mot.results if mot is not None and not mot.skipped else {}).get("rpm_per_volt") or {}).get("lines") or {}
    kt = (prop.results if prop is not None and not prop.skipped else {}).get("K_T")
    if not lines or not kt:
        res.skipped = ("needs the motors' RPM/V lines and K_T from the propellers stage "
                       f"(motors: {'ok' if lines else 'none'}, K_T: {'ok' if kt else 'none'})")
        return res
    thesis = bool(st.get("compare_with_thesis", True))
    m = bench_value(inp.bench, "vehicle.mass", "kg", required=True)
    g = bench_value(inp.bench, "conditions.gravity", "m/s^2", 9.81)
    volt = _num(st.get("voltage_V"), "settings.hover.voltage_V", None) or \
        bench_value(inp.bench, "battery.nominal_voltage", "V")
    if volt is None:
        res.skipped = "no battery.nominal_voltage in bench.yaml (or settings.hover.voltage_V)"
        return res
    rotors = (inp.bench.get("vehicle") or {}).get("rotors") or {}
    n = int(_num(st.get("rotors"), "settings.hover.rotors", len(rotors) or 4))
    K, sK = float(kt["value"]), float(kt.get("stderr") or 0.0)
    w0 = math.sqrt(m * g / (n * K))
    sw0 = 0.5 * w0 * sK / K
    out = {"mass_kg": m, "gravity_m_s2": g, "rotors": n, "voltage_V": volt, "K_T": K, "omega_rad_s": w0,
           "omega_stderr_rad_s": sw0, "omega_rpm": w0 / RPM, "thrust_per_rotor_N": m * g / n, "motors": {}}
    params = {"motors": {}}
    for mk, fit in sorted(lines.items(), key=lambda kv: int(kv[0]) if kv[0].isdigit() else 0):
        a, b = fit["slope"], fit["intercept"]
        k_req = w0 / volt
        pwm = (k_req - b) / a
        var = (sw0 / (volt * a)) ** 2
        if fit.get("cov") is not None:
            c = np.asarray(fit["cov"])   # [[var b, cov], [cov, var a]]
            J = np.array([-1.0 / a, -pwm / a])
            var += float(J @ c @ J)
        se = math.sqrt(var)
        d = {"hover_pwm_us": pwm, "stderr_us": se, "rpm_per_volt_required_rpm_V": k_req / RPM,
             "inside_fit_range": bool(fit["fit_range_us"][0] <= pwm <= fit["fit_range_us"][1])}
        out["motors"][mk] = d
        params["motors"][mk] = {"hover_pwm": quantity(_sig(pwm), "us", stage=HOVER_STAGE, stderr=_sig(se),
                                                      note=f"omega0 = {w0:.2f} rad/s at {volt:g} V; stderr from K_T "
                                                           f"and the RPM/V line")}
        if not d["inside_fit_range"]:
            res.warnings.append(f"motor {mk}: hover PWM {pwm:.1f} us is outside its fit range {fit['fit_range_us']}")
        if thesis and mk in THESIS_HOVER_PWM and fit.get("source") == "pwm_rpm_per_volt":
            c = compare(f"hover PWM motor {mk} (identified K_T, within 0.1 %)", pwm, THESIS_HOVER_PWM[mk], "us", rel=0.001)
            c.reason = (f"identified C_T = {K / (_rho_r(inp.bench)[2] or 1):.5f} vs the thesis's rounded 0.0140 moves "
                        f"omega0 by {(w0 / THESIS_HOVER_OMEGA - 1) * 100:+.2f} % and the PWM by "
                        f"{pwm - THESIS_HOVER_PWM[mk]:+.1f} us")
            res.checks.append(c)
            rho, r, f4 = _rho_r(inp.bench)
            if f4:
                Kt = f4 * THESIS_C_T
                k_t = math.sqrt(m * g / (n * Kt)) / volt
                ts, ti, _ = THESIS_LINES[mk]
                pt = (k_t / RPM - ti) / ts
                res.checks.append(compare(f"hover PWM motor {mk} (thesis C_T = 0.0140, printed line)", pt,
                                          THESIS_HOVER_PWM[mk], "us", digits=1))
                pt2 = (k_t - b) / a
                res.checks.append(compare(f"hover PWM motor {mk} (thesis C_T = 0.0140, identified line, +-0.5 us)",
                                          pt2, THESIS_HOVER_PWM[mk], "us", rel=0.5 / THESIS_HOVER_PWM[mk],
                                          reason_if_differs="the identified line differs from the printed one"))
    # thrust to weight: the model at the highest PWM inside every motor's fit range, and the measurement
    top = min(fit["fit_range_us"][1] for fit in lines.values())
    tm = {mk: K * ((fit["slope"] * top + fit["intercept"]) * volt) ** 2 for mk, fit in lines.items()}
    for mk in out["motors"]:
        out["motors"][mk]["model_thrust_at_top_N"] = tm[mk]
    tmax = sum(tm.values()) if len(tm) >= n else n * float(np.mean(list(tm.values())))
    out["thrust_to_weight_model"] = tmax / (m * g)
    out["thrust_to_weight_model_at_us"] = top
    out["thrust_to_weight_note"] = (f"model thrust K_T ((slope PWM + intercept) V)^2 at {top:g} us and {volt:g} V"
                                    + ("" if len(tm) >= n else f"; {n} rotors like the measured one(s)"))
    # measured thrust / current
    a5 = next(iter(sorted(inp.of_kind("pwm_rpm_per_volt").items())), (None, None))[1]
    steps = mot.tables.get("stand_steps") if mot is not None else None
    if a5 is not None:
        tm = a5.groupby("motor")["thrust_N"].max()
        out["max_measured_thrust_N"] = {_mkey(k): float(v) for k, v in tm.items()}
        meas = float(tm.sum()) if len(tm) >= n else n * float(tm.mean())
        out["thrust_to_weight_measured"] = meas / (m * g)
        cur = {}
        for mk, d in out["motors"].items():
            c = current_at_pwm(a5, d["hover_pwm_us"], mk).get(mk)
            if c is not None:
                cur[mk] = c
        thr = {}
        for mv, dd in a5.groupby("motor"):
            T, I = dd["thrust_N"].to_numpy(float), dd["current_A"].to_numpy(float)
            ok = np.isfinite(T) & np.isfinite(I)
            o = np.argsort(T[ok])
            thr[_mkey(mv)] = float(np.interp(m * g / n, T[ok][o], I[ok][o]))
        out["hover_current_by_pwm_A"] = cur
        out["hover_current_by_thrust_A"] = thr
    elif steps is not None and "current_A" in steps:
        thr = {}
        for mk, dd in steps.groupby("motor"):
            T, I = dd["thrust_N"].to_numpy(float), dd["current_A"].to_numpy(float)
            ok = np.isfinite(T) & np.isfinite(I)
            o = np.argsort(T[ok])
            if ok.sum() >= 2 and T[ok][o][0] <= m * g / n <= T[ok][o][-1]:
                thr[mk] = float(np.interp(m * g / n, T[ok][o], I[ok][o]))
        out["hover_current_by_thrust_A"] = thr
        tmx = {mk: float(dd["thrust_N"].max()) for mk, dd in steps.groupby("motor")}
        out["max_measured_thrust_N"] = tmx
        meas = sum(tmx.values()) if len(tmx) >= n else n * float(np.mean(list(tmx.values())))
        out["thrust_to_weight_measured"] = meas / (m * g)
    cur = out.get("hover_current_by_pwm_A") or out.get("hover_current_by_thrust_A") or {}
    if out.get("thrust_to_weight_measured") is not None:
        params["vehicle"] = {"thrust_to_weight": quantity(
            _sig(out["thrust_to_weight_measured"]), "1", stage=HOVER_STAGE,
            note=f"largest measured thrust of each motor over m g ({len(out['max_measured_thrust_N'])} motor(s)"
                 f"{'' if len(out['max_measured_thrust_N']) >= n else f', times {n} rotors'}); the model gives "
                 f"{out['thrust_to_weight_model']:.3f} at {top:g} us and {volt:g} V")}
    else:
        params["vehicle"] = {"thrust_to_weight": quantity(_sig(out["thrust_to_weight_model"]), "1", stage=HOVER_STAGE,
                                                          note=out["thrust_to_weight_note"])}
    params["hover"] = {"omega": quantity(_sig(w0), "rad/s", stage=HOVER_STAGE, stderr=_sig(sw0),
                                         note="sqrt(m g / (n K_T))")}
    if cur:
        total = sum(cur.values()) if len(cur) >= n else n * float(np.mean(list(cur.values())))
        out["hover_current_A"] = total
        how = "I vs PWM at the hover PWM" if out.get("hover_current_by_pwm_A") else "I vs thrust at m g / n"
        params["hover"]["current"] = quantity(_sig(total), "A", stage=HOVER_STAGE,
                                              note=f"sum over {n} motors, {how} (linear interpolation)")
        cap = bench_value(inp.bench, "battery.capacity", "C")
        if cap:
            out["hover_endurance_s"] = cap / total
            params["hover"]["endurance"] = quantity(_sig(cap / total), "s", stage=HOVER_STAGE,
                                                    note="battery capacity / hover current (whole capacity usable)")
        if thesis and a5 is not None:
            res.checks.append(Check("hover current predicted from the identified model vs Fernandes' 18.805 A",
                                    ours=round(total, 3), thesis=THESIS["assumed_current_A"], unit="A",
                                    status="differs" if abs(total - 18.805) > 0.05 * 18.805 else "matches",
                                    reason=(f"I(PWM) of Table A.5 at each motor's hover PWM sums to {total:.1f} A; "
                                            f"by thrust (I at T = m g/4) {sum(out['hover_current_by_thrust_A'].values()):.1f} A. "
                                            f"The 18.805 A was a sizing estimate, not a measurement; with {total:.1f} A "
                                            f"the 5000 mAh battery lasts {cap / total / 60:.1f} min, not 15.95 min")
                                    if cap else ""))
    if thesis and lines and all(l.get("source") == "pwm_rpm_per_volt" for l in lines.values()):
        rho, r, f4 = _rho_r(inp.bench)
        if f4:
            w_t = math.sqrt(m * g / (n * f4 * THESIS_C_T))
            res.checks.append(compare("hover rotor speed (thesis C_T = 0.0140)", w_t, THESIS_HOVER_OMEGA, "rad/s",
                                      digits=1))
        res.checks.append(compare("hover rotor speed (identified K_T)", w0, THESIS_HOVER_OMEGA, "rad/s", rel=0.002,
                                  reason_if_differs="identified K_T differs from the thesis's"))
    res.results = out
    res.params = params
    res.figures["hover_point"] = _fig_hover(out, lines)
    return res


# ------------------------------------------------------------------------------------ figures
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _fig_pwm_rpm(df, a, splines):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = df["pwm_us"].to_numpy(float)
    reg = a["operating_region_us"]
    ax.axvspan(reg[0], reg[1], color="0.9", label="operating region")
    for i, (mk, d) in enumerate(a["motors"].items()):
        y = df[f"speed_motor_{mk}_rad_s"].to_numpy(float) / RPM
        col = f"C{i}"
        ax.plot(x, y, "o", color=col, ms=4)
        q = np.linspace(d["pwm_range_us"][0], d["pwm_range_us"][1], 300)
        ax.plot(q, splines[mk](q) / RPM, "-", color=col, label=f"motor {mk} (spline)")
        if d.get("line"):
            ql = np.array(reg)
            ax.plot(ql, (d["line"]["slope"] * ql + d["line"]["intercept"]) / RPM, "--", color=col, lw=1)
        if d.get("excluded_above_us") is not None:
            ax.axvline(d["excluded_above_us"], color=col, ls=":", lw=0.8)
    ax.set_xlabel("PWM [µs]")
    ax.set_ylabel("rotor speed [rpm]")
    t = "PWM-RPM (thesis Figure 3.7, Table A.2)"
    if "spread_at_op_pct" in a:
        t += f"\nspread between motors at {a['operating_point_us']:g} µs: {a['spread_at_op_pct']:.2f} % (thesis 2.7 %)"
    ax.set_title(t, fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_time_rpm(df, tr):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    t = df["time_s"].to_numpy(float)
    for i, (label, f) in enumerate(tr.items()):
        c = next(c for c in df.columns if re.match(rf"^speed_{label}_rad_s$", c))
        w = df[c].to_numpy(float)
        col = f"C{i}"
        ax.plot(t, w / RPM, "o", color=col, ms=3)
        if f.get("outliers"):
            ax.plot(t[f["outliers"]], w[f["outliers"]] / RPM, "x", color="k", ms=8)
        ok = np.isfinite(w)
        q = np.linspace(t[ok][0], t[ok][-1], 300)
        if "tau_s" in f:
            m = f["exp_c_rad_s"] + f["exp_slope_rad_s2"] * (q - f["exp_t0_s"]) + \
                f["exp_amplitude_rad_s"] * np.exp(-(q - f["exp_t0_s"]) / f["tau_s"])
            ax.plot(q, m / RPM, "-", color=col,
                    label=f"{label}: τ={f['tau_s']:.0f} s, t_b={f['breakpoint_s']:.0f} s, "
                          f"late {f['slope2_rad_s2'] / RPM * 60:.1f} rpm/min")
        elif "breakpoint_s" in f:
            m = f["piecewise_intercept_rad_s"] + f["slope1_rad_s2"] * np.minimum(q, f["breakpoint_s"]) + \
                f["slope2_rad_s2"] * np.maximum(q - f["breakpoint_s"], 0)
            ax.plot(q, m / RPM, "-", color=col, label=f"{label}: t_b={f['breakpoint_s']:.0f} s")
        if "breakpoint_s" in f:
            ax.axvline(f["breakpoint_s"], color=col, ls=":", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("rotor speed [rpm]")
    ax.set_title("Time-RPM, motor 3 (thesis Figure 3.8, Table A.3): exponential + linear fits\n"
                 "dotted: breakpoint of the piecewise-linear fit; x: outliers left out", fontsize=9)
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_battery_supply(df, bs):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    t = df["time_s"].to_numpy(float)
    for key, c, col in (("battery", "speed_battery_rad_s", "C0"), ("power_supply", "speed_power_supply_rad_s", "C1")):
        w = df[c].to_numpy(float)
        d = bs[key]
        ax.plot(t, w / RPM, "o-", color=col, ms=3, lw=0.8,
                label=f"{key.replace('_', ' ')}: {d['slope_rad_s2'] / RPM * 60:+.2f} rpm/min, range {d['range_pct']:.2f} %")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("rotor speed [rpm]")
    ax.set_title("Battery vs 11.1 V power supply, motor 3, 1450 µs (thesis Figure 3.9, Table A.4)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_rpmv_time(df, rv):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    t = np.asarray(rv["time_s"])
    k = df["rpm_per_v_with_bec_rad_s_V"].to_numpy(float)
    ok = np.isfinite(k)
    ax.plot(df["time_s"].to_numpy(float)[ok], k[ok] / RPM, "o-", ms=3, lw=0.8, color="C0", label="RPM/V")
    ax.axhline(rv["mean_rpm_per_volt_rad_s_V"] / RPM, color="C0", ls="--", lw=0.8,
               label=f"mean {rv['mean_rpm_per_volt_rad_s_V'] / RPM:.1f} rpm/V")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("RPM/V [rpm/V]", color="C0")
    ax2 = ax.twinx()
    ax2.plot(t, rv["voltage_V"], "s", ms=3, color="C3", label="battery voltage = RPM / (RPM/V)")
    ax2.set_ylabel("battery voltage [V]", color="C3")
    ax.set_title(f"RPM/V over time, motor 3, 1450 µs (thesis Figure 3.11, Table A.6)\n"
                 f"spread {rv['spread_pct']:.2f} % (thesis 1.74 %); RPM = mean(RPM/V)·V: max error "
                 f"{rv['rpm_est_max_error_pct']:.2f} %, mean {rv['rpm_est_mean_error_pct']:.2f} % (thesis 1.0 %, 0.47 %)",
                 fontsize=8)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper center")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_lines(a5, steps, lines):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, (mk, fit) in enumerate(sorted(lines.items())):
        col = f"C{i}"
        if fit["source"] == "pwm_rpm_per_volt" and a5 is not None:
            d = a5[a5["motor"].map(_mkey) == mk]
            x, y = d["pwm_us"].to_numpy(float), d["rpm_per_v_rad_s_V"].to_numpy(float)
        else:
            d = steps[steps["motor"] == mk]
            x, y = d["pwm_us"].to_numpy(float), (d["speed_rad_s"] / d["voltage_V"]).to_numpy(float)
        ax.plot(x, y / RPM, "o", color=col, ms=4)
        q = np.array(fit["fit_range_us"])
        ax.plot(q, (fit["slope"] * q + fit["intercept"]) / RPM, ("-", "--", "-.", ":")[i % 4], color=col,
                label=f"motor {mk}: {fit['slope'] / RPM:.4f}·PWM {fit['intercept'] / RPM:+.2f}, R²={fit['r2']:.4f}")
    ax.set_xlabel("PWM [µs]")
    ax.set_ylabel("RPM/V [rpm/V]")
    ax.set_title("RPM/V vs PWM, OLS lines over each motor's fit range (thesis Figure 3.12)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_validation(validation):
    import pandas as pd
    plt = _plt()
    v = pd.DataFrame(validation)
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (mk, d) in enumerate(v.groupby("motor")):
        col = f"C{i}"
        if d["rel_error_tabulated"].notna().any():
            ax.plot(d["pwm_us"], d["rel_error_tabulated"] * 100, "o-", color=col, ms=4, lw=1,
                    label=f"motor {mk}: Table A.5 column")
        ax.plot(d["pwm_us"], d["rel_error_line"] * 100, "x--", color=col, ms=6, lw=0.6,
                label=f"motor {mk}: line vs mean RPM/V")
    ax.axhline(1.0, color="0.5", ls=":", lw=0.8)
    ax.axhline(4.5, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("PWM [µs]")
    ax.set_ylabel("relative error of the estimated RPM [%]")
    ax.set_title("Validation of the RPM/V lines (thesis Figure 3.13)", fontsize=9)
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_bec(df, b):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    t = df["time_s"].to_numpy(float)
    ax.plot(t, df["rpm_per_v_without_bec_rad_s_V"] / RPM, "o-", ms=3, lw=0.8, label="BEC disconnected")
    ax.plot(t, df["rpm_per_v_with_bec_rad_s_V"] / RPM, "s-", ms=3, lw=0.8, label="BEC powering the board")
    rb = b["rpm_per_volt"]
    ax.set_xlabel("time [s]")
    ax.set_ylabel("RPM/V [rpm/V]")
    ax.set_title(f"BEC influence, motor 3, 1450 µs (thesis Figure 3.14, Table A.6)\nrelative difference max "
                 f"{rb['max_rel_diff_pct']:.2f} %, mean {rb['mean_rel_diff_pct']:.2f} % (thesis 1.19 %, 0.82 %)",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_endurance(df, e):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    t = df["time_s"].to_numpy(float) / 60
    v = df["voltage_V"].to_numpy(float)
    ok = np.isfinite(v)
    ax.plot(t[ok], v[ok], "-", color="0.7", lw=0.8)
    ax.plot(t, v, "o-", ms=4, color="C0", label="battery voltage (breaks: missing samples)")
    for g in e["gaps_s"]:
        ax.axvline(g / 60, color="C1", lw=0.6, alpha=0.5)
    if e.get("pre_knee_line"):
        b0, b1 = e["pre_knee_line"]
        q = np.linspace(t[ok][0], e["knee_bracket_s"][1] / 60, 50)
        ax.plot(q, b0 + b1 * q * 60, "--", color="C2", lw=1)
    if e.get("post_knee_line"):
        b0, b1 = e["post_knee_line"]
        q = np.linspace(e["knee_bracket_s"][0] / 60, t[ok][-1], 50)
        ax.plot(q, b0 + b1 * q * 60, "--", color="C3", lw=1)
    if e.get("knee_s"):
        ax.axvline(e["knee_s"] / 60, color="C3", ls=":", label=f"knee {e['knee_s'] / 60:.1f} min (thesis 14.5 min)")
    ax.set_xlabel("time [min]")
    ax.set_ylabel("battery voltage [V]")
    sub = ""
    if e.get("predicted_endurance_s"):
        sub = (f"\nA.5 currents at {e['pwm_us']:g} µs: {e['predicted_current_A']['total']:.1f} A -> "
               f"{e['predicted_endurance_s'] / 60:.1f} min on {e['capacity_mAh']:.0f} mAh")
    ax.set_title("Endurance (thesis Figure 3.15, Table A.7); orange: missing samples" + sub, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_stand(df, steps, name):
    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    x = df["time_s"].to_numpy(float) if "time_s" in df else np.arange(len(df), dtype=float)
    axs[0].plot(x, df["pwm_us"].to_numpy(float), ".", ms=2, color="0.5", label="all samples")
    axs[1].plot(x, np.abs(df["thrust_N"].to_numpy(float)), ".", ms=2, color="0.5")
    for _, s in steps.iterrows():
        if "time_start_s" in s and s["n"] > 1:
            for a in axs:
                a.axvspan(s["time_start_s"], s["time_end_s"], color="C2", alpha=0.2, lw=0)
        tm = 0.5 * (s.get("time_start_s", 0) + s.get("time_end_s", 0))
        axs[0].plot(tm, s["pwm_us"], "o", color="C2", ms=4)
        axs[1].errorbar(tm, s["thrust_N"], yerr=0 if not np.isfinite(s["thrust_N_std"]) else s["thrust_N_std"],
                        fmt="o", color="C2", ms=4)
    axs[0].set_ylabel("ESC command [µs]")
    axs[1].set_ylabel("|thrust| [N]")
    axs[1].set_xlabel("time [s] (as logged)")
    axs[0].set_title(f"Thrust-stand log {name}: {len(steps)} steady steps (green: samples averaged)", fontsize=9)
    for a in axs:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_hover(out, lines):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    V = out["voltage_V"]
    for i, (mk, fit) in enumerate(sorted(lines.items())):
        q = np.linspace(fit["fit_range_us"][0], fit["fit_range_us"][1], 50)
        w = (fit["slope"] * q + fit["intercept"]) * V
        ax.plot(q, out["K_T"] * w ** 2, "-", color=f"C{i}", label=f"motor {mk}")
        d = out["motors"][mk]
        ax.errorbar(d["hover_pwm_us"], out["thrust_per_rotor_N"], xerr=d["stderr_us"], fmt="o", color=f"C{i}")
    ax.axhline(out["thrust_per_rotor_N"], color="0.5", ls=":", label=f"m·g/{out['rotors']} = {out['thrust_per_rotor_N']:.3f} N")
    ax.set_xlabel("PWM [µs]")
    ax.set_ylabel(f"thrust at {V:g} V [N]")
    ax.set_title(f"Hover point: ω0 = {out['omega_rad_s']:.1f} rad/s; T/W = {out['thrust_to_weight_model']:.2f}", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
