"""Actuators (thesis 3.2.3-3.2.7): PWM-RPM, Time-RPM, battery vs supply, RPM/V lines, BEC, endurance.

Stage :func:`identify_motors` — from Tables A.2-A.7 (kinds ``pwm_rpm``, ``time_rpm``, ``battery_vs_supply``,
``pwm_rpm_per_volt``, ``bec``, ``endurance``) and/or thrust-stand logs (``thrust_stand``, averaged
per steady-state plateau by :func:`aliv3_ident.identify.stand.stand_steps`).  The model kept in
params.yaml is the thesis's eq. 3.x line per motor, ``RPM/V = slope * PWM + intercept`` (OLS as
statsmodels computes it, :func:`aliv3_ident.identify.fitting.least_squares`), i.e. ``omega = (slope * PWM + intercept) * V``.
The per-table analyses and the thesis's printed numbers are in
:mod:`aliv3_ident.identify.motor_analyses`.

All numbers inside are SI (rad/s, rad/s/V, V, A, N, s); PWM in microseconds.  The RPM/V lines are
converted to rpm/(V*us) and rpm/V only when written to params.yaml and in the thesis checks.
"""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import Check, StageInput, StageResult, compare, flag_synthetic, quantity
from aliv3_ident.core.units import RPM
from aliv3_ident.identify import figures_motors as figs
from aliv3_ident.identify.fitting import ols_fit, scale_fit
from aliv3_ident.identify.motor_analyses import (THESIS, THESIS_LINES, battery_vs_supply_analysis, bec_analysis,
                                                 current_at_pwm, endurance_analysis, pwm_rpm_analysis,
                                                 rpm_per_volt_time_analysis, time_rpm_analysis)
from aliv3_ident.identify.settings import (column_header, compare_thesis, motor_key, per_motor, round_sig,
                                          setting_range)
from aliv3_ident.identify.stand import stand_lines, stand_tables
from aliv3_ident.ingest.bench_values import share_lines

STAGE = "motors"


# -------------------------------------------------------------- PWM-RPM/V lines (3.2.5, A.5)
def rpm_per_volt_regressions(df, st: dict) -> dict:
    """OLS of RPM/V (rad/s/V) on PWM (us) per motor over its fit range, and the model validation.

    Settings (``settings.motors.rpm_per_volt``): ``fit_range_us`` {motor: [lo, hi]} and
    ``default_fit_range_us`` (default all points).  Validation: the RPM estimated from the line and
    the measured voltage vs the measured RPM (= RPM/V * V), relative error per motor and PWM.

    Parameters
    ----------
    df : pandas.DataFrame
        Table A.5 (kind ``pwm_rpm_per_volt``): ``motor``, ``pwm_us`` [us], ``rpm_per_v_rad_s_V``
        [rad/s/V], and ``voltage_V`` [V] and ``relative_error_1`` [1] when present.
    st : dict
        ``settings.motors.rpm_per_volt`` (see above).

    Returns
    -------
    dict
        ``lines`` (motor -> OLS fit in rad/s/V and us, with ``fit_range_us`` and ``pwm_us``) and
        ``validation`` (one row per point: measured and line speeds [rad/s], relative errors [1]).

    Raises
    ------
    InputError
        A motor with fewer than 2 points in its fit range.
    """
    import numpy as np

    ranges = per_motor(st.get("fit_range_us"))
    dflt = setting_range(st.get("default_fit_range_us"), "settings.motors.rpm_per_volt.default_fit_range_us",
                  (-math.inf, math.inf))
    lines, validation = {}, []
    src = df.attrs.get("source")
    for m in sorted(set(df["motor"].tolist()), key=lambda v: int(v)):
        mk = motor_key(m)
        d = df[df["motor"] == m]
        x = d["pwm_us"].to_numpy(float)
        y = d["rpm_per_v_rad_s_V"].to_numpy(float)
        rng = setting_range(ranges.get(mk, ranges.get("*")), f"settings.motors.rpm_per_volt.fit_range_us.{mk}", dflt)
        ok = np.isfinite(x) & np.isfinite(y) & (x >= rng[0]) & (x <= rng[1])
        if ok.sum() < 2:
            raise InputError(f"motor {mk}: fewer than 2 points with RPM/V in the fit range "
                             f"{rng[0]:g}-{rng[1]:g} us", file=src, column=column_header(df, "rpm_per_v_rad_s_V"))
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


# ----------------------------------------------------------------------------------- the stage
class _Run:
    """What the steps of :func:`identify_motors` share: the input, the result, the thesis switch and
    the lists of done and skipped sub-analyses."""

    def __init__(self, inp: StageInput, res: StageResult, present: dict):
        self.inp = inp
        self.st = inp.settings or {}
        self.res = res
        self.present = present
        self.thesis = compare_thesis(inp, STAGE)
        self.done, self.skipped = [], []
        res.results["sub_analyses"] = {"done": self.done, "skipped": self.skipped}

    def first(self, kind):
        """``(name, table)`` of the first log of ``kind`` (a warning when there are several), else Nones."""
        tabs = self.present[kind]
        if len(tabs) > 1:
            self.res.warnings.append(f"{len(tabs)} logs of kind {kind}; only {sorted(tabs)[0]} is analysed")
        return sorted(tabs.items())[0] if tabs else (None, None)


def identify_motors(inp: StageInput) -> StageResult:
    """Stage ``motors``: thesis 3.2.3-3.2.7 from Tables A.2-A.7 and/or thrust-stand logs.

    Settings: ``settings.motors`` with blocks ``pwm_rpm``, ``time_rpm``, ``rpm_per_volt``,
    ``endurance``, ``stand`` (see docs/actuators.md) and ``compare_with_thesis`` (default: bench.yaml's
    top-level ``compare_thesis``, false when absent).

    Parameters
    ----------
    inp : StageInput
        Tables of kinds pwm_rpm, time_rpm, battery_vs_supply, pwm_rpm_per_volt, bec, endurance,
        thrust_stand (any subset); ``settings`` = bench.yaml ``settings.motors``.

    Returns
    -------
    StageResult
        Per-analysis ``results``, figures and thesis checks; ``params["motors"]`` holds each
        motor's RPM/V line (rpm/(V*us), rpm/V); skipped when no such log exists.
    """
    res = StageResult()
    kinds = ("pwm_rpm", "time_rpm", "battery_vs_supply", "pwm_rpm_per_volt", "bec", "endurance", "thrust_stand")
    present = {k: inp.of_kind(k) for k in kinds}
    if not any(present.values()):
        res.skipped = "no " + ", ".join(kinds) + " log in the campaign"
        return res
    run = _Run(inp, res, present)
    _pwm_rpm_step(run)
    _time_rpm_step(run)
    _battery_vs_supply_step(run)
    _bec_step(run)
    rst = run.st.get("rpm_per_volt") or {}
    lines = {}
    a5 = _rpm_per_volt_lines_step(run, rst, lines)
    steps = _stand_step(run, rst, lines)
    if lines:
        res.figures["fig3_12_rpm_per_volt"] = figs.fig_rpm_per_volt_lines(a5, steps, lines)
        lines = share_lines(lines, inp.bench)   # vehicle rotors without data: same_as k, else refused
        res.results["rpm_per_volt"] = {"lines": lines}
        res.params["motors"] = _line_params(lines)
    _endurance_step(run, a5)
    if run.skipped:
        res.warnings.append("skipped: " + "; ".join(run.skipped))
    flag_synthetic(res.params, inp.logs)
    return res


def _pwm_rpm_step(run: _Run) -> None:
    """PWM-RPM splines (3.2.3, Table A.2) and the spread check."""
    res = run.res
    name, df = run.first("pwm_rpm")
    if df is None:
        run.skipped.append("pwm_rpm (no pwm_rpm log)")
        return
    a = pwm_rpm_analysis(df, run.st.get("pwm_rpm") or {})
    splines = a.pop("_splines")
    res.results["pwm_rpm"] = a
    res.figures["fig3_7_pwm_rpm"] = figs.fig_pwm_rpm(df, a, splines)
    run.done.append("pwm_rpm (3.2.3)")
    if run.thesis and "spread_at_op_pct" in a:
        res.checks.append(compare("3.2.3 spread between motors around the operating point",
                                  a["spread_at_op_pct"], THESIS["pwm_rpm_spread_pct"], "%", digits=1,
                                  reason_if_differs=(
                                      f"the thesis does not define its spread; (max-min)/mean of the splines "
                                      f"is {a['spread_at_op_pct']:.2f} % at {a['operating_point_us']:g} us and "
                                      f"at least {a['spread_min_in_region_pct']:.2f} % anywhere in "
                                      f"{a['operating_region_us'][0]:g}-{a['operating_region_us'][1]:g} us")))


def _time_rpm_step(run: _Run) -> None:
    """Time-RPM two-regime fits (3.2.4, Table A.3): outlier warnings and the breakpoint checks."""
    res = run.res
    name, df = run.first("time_rpm")
    if df is None:
        run.skipped.append("time_rpm (no time_rpm log)")
        return
    tr = time_rpm_analysis(df, run.st.get("time_rpm") or {})
    res.results["time_rpm"] = tr
    res.figures["fig3_8_time_rpm"] = figs.fig_time_rpm(df, tr)
    run.done.append("time_rpm (3.2.4)")
    for label, f in tr.items():
        if f.get("outlier_lines"):
            res.warnings.append(f"time_rpm {label}: sample(s) at t = "
                                f"{', '.join(f'{x:g}' for x in f['outlier_times_s'])} s (line(s) "
                                f"{', '.join(map(str, f['outlier_lines']))}) are outliers of the two-regime "
                                f"fit and were left out")
        if run.thesis and "breakpoint_s" in f:
            res.checks.append(Check(f"3.2.4 end of the steep first regime, {label}",
                                    ours=f["breakpoint_s"], thesis=200.0, unit="s", status="info",
                                    reason="the thesis reads 'the first 200 seconds' off Figure 3.8 with no "
                                           "stated precision, so no tolerance has a basis; the breakpoint of "
                                           "the piecewise-linear fit is shown for information"))


def _battery_vs_supply_step(run: _Run) -> None:
    """Battery vs power supply (3.2.4 i, Table A.4) and its information check."""
    res = run.res
    name, df = run.first("battery_vs_supply")
    if df is None:
        run.skipped.append("battery_vs_supply (no battery_vs_supply log)")
        return
    bs = battery_vs_supply_analysis(df)
    res.results["battery_vs_supply"] = bs
    res.figures["fig3_9_battery_vs_supply"] = figs.fig_battery_supply(df, bs)
    run.done.append("battery_vs_supply (3.2.4 i)")
    if run.thesis:
        ps, bt = bs["power_supply"], bs["battery"]
        res.checks.append(Check("3.2.4 i on the 11.1 V supply the speed stays in a narrow range",
                                ours=round(ps["range_pct"], 3), thesis=None, unit="%", status="info",
                                reason=f"the thesis prints no number (it says the speed is 'constrained'); "
                                       f"battery range {bt['range_pct']:.2f} %, slope "
                                       f"{bt['slope_rad_s2'] / RPM * 60:.2f} rpm/min vs supply "
                                       f"{ps['slope_rad_s2'] / RPM * 60:.2f} rpm/min"))


def _bec_step(run: _Run) -> None:
    """RPM/V over time (3.2.4 ii) and with/without BEC (3.2.6), both from Table A.6."""
    res = run.res
    name, df = run.first("bec")
    if df is None:
        run.skipped.append("rpm_per_volt over time and bec (no bec log)")
        return
    have_k = {"rpm_per_v_with_bec_rad_s_V", "rpm_per_v_without_bec_rad_s_V"} <= set(df.columns)
    if "rpm_per_v_with_bec_rad_s_V" in df.columns:
        rv = rpm_per_volt_time_analysis(df)
        res.results["rpm_per_volt_time"] = {k: v for k, v in rv.items() if k not in ("time_s", "rel_error")}
        res.figures["fig3_11_rpm_per_volt_time"] = figs.fig_rpm_per_volt_time(df, rv)
        run.done.append("rpm_per_volt over time (3.2.4 ii)")
        if run.thesis:
            _rpm_per_volt_time_checks(res, rv)
    else:
        run.skipped.append("rpm_per_volt over time (bec log has no RPM/V with BEC column)")
    if have_k:
        b = bec_analysis(df)
        res.results["bec"] = b
        res.figures["fig3_14_bec"] = figs.fig_bec(df, b)
        run.done.append("bec (3.2.6)")
        if run.thesis:
            _bec_checks(res, b)
    else:
        run.skipped.append("bec (the bec log lacks the RPM/V with and without BEC columns)")


def _rpm_per_volt_time_checks(res: StageResult, rv: dict) -> None:
    """3.2.4 ii: the spread of RPM/V over time and the errors of RPM = mean(RPM/V) * V vs the thesis."""
    why = ("the thesis's arithmetic cannot be reproduced: the printed Table A.6 (RPM/V to 1 rpm/V) "
           "gives {:.2f} % (thesis erratum E11, docs/thesis_errata.md; presumably unrounded data)")
    for k, ours in (("rpmv_spread_pct", rv["spread_pct"]), ("rpm_est_max_pct", rv["rpm_est_max_error_pct"]),
                    ("rpm_est_mean_pct", rv["rpm_est_mean_error_pct"])):
        nd = 1 if k == "rpm_est_max_pct" else 2
        label = {"rpmv_spread_pct": "max relative difference of RPM/V over time",
                 "rpm_est_max_pct": "max relative error of RPM = mean(RPM/V) * V",
                 "rpm_est_mean_pct": "mean relative error of RPM = mean(RPM/V) * V"}[k]
        res.checks.append(compare(f"3.2.4 ii {label}", ours, THESIS[k], "%", digits=nd,
                                  reason_if_differs=why.format(ours)))


def _bec_checks(res: StageResult, b: dict) -> None:
    """3.2.6: the max and mean relative difference of RPM/V with and without BEC vs the thesis."""
    rb = b["rpm_per_volt"]
    for k, ours in (("bec_max_pct", rb["max_rel_diff_pct"]), ("bec_mean_pct", rb["mean_rel_diff_pct"])):
        label = "max" if "max" in k else "mean"
        res.checks.append(compare(f"3.2.6 {label} relative difference of RPM/V with/without BEC",
                                  ours, THESIS[k], "%", digits=2,
                                  reason_if_differs=f"the thesis's arithmetic cannot be reproduced: the "
                                                    f"printed Table A.6 gives {ours:.2f} % (thesis "
                                                    f"erratum E11, docs/thesis_errata.md)"))


def _rpm_per_volt_lines_step(run: _Run, rst: dict, lines: dict):
    """The RPM/V lines of Table A.5 (3.2.5) into ``lines``, their validation and thesis checks.

    Returns
    -------
    pandas.DataFrame or None
        The Table A.5 table (None without a pwm_rpm_per_volt log).
    """
    res = run.res
    name5, a5 = run.first("pwm_rpm_per_volt")
    if a5 is None:
        run.skipped.append("rpm_per_volt regressions (no pwm_rpm_per_volt log)")
        return None
    reg = rpm_per_volt_regressions(a5, rst)
    lines.update(reg["lines"])
    vreg = setting_range(rst.get("validation_region_us"), "settings.motors.rpm_per_volt.validation_region_us",
                         (1400.0, 1600.0))
    vs = _validation_summary(reg["validation"], vreg)
    res.results["validation"] = {"per_point": reg["validation"], "summary": vs, "region_us": list(vreg)}
    res.figures["fig3_13_relative_error"] = figs.fig_validation(reg["validation"])
    run.done.append("rpm_per_volt regressions (3.2.5)")
    import pandas as pd
    res.tables["validation"] = pd.DataFrame(reg["validation"])
    if run.thesis:
        _line_checks(res, reg["lines"])
        _validation_checks(res, vs, vreg)
    return a5


def _line_checks(res: StageResult, lines: dict) -> None:
    """3.2.5: each motor's slope, intercept and R^2 vs the thesis's printed lines."""
    for mk, fit in lines.items():
        if mk not in THESIS_LINES:
            continue
        ts, ti, tr2 = THESIS_LINES[mk]
        rng = f"{fit['fit_range_us'][0]:g}-{fit['fit_range_us'][1]:g} us"
        why = (f"fit range {rng}; motor 3 reproduces only with 1150-1900 us, motors 1, 2, 4 with 1150-1750 us; "
               f"thesis erratum E1 (docs/thesis_errata.md)")
        res.checks.append(compare(f"3.2.5 motor {mk} slope", fit["slope"] / RPM, ts, "rpm/(V*us)", digits=4,
                                  reason_if_differs=why))
        res.checks.append(compare(f"3.2.5 motor {mk} intercept", fit["intercept"] / RPM, ti, "rpm/V", digits=2,
                                  reason_if_differs=why))
        res.checks.append(compare(f"3.2.5 motor {mk} R^2", fit["r2"], tr2, "", digits=4, reason_if_differs=why))


def _validation_checks(res: StageResult, vs: dict, vreg) -> None:
    """3.2.5 validation (Figure 3.13): the tabulated and the lines' relative errors vs the thesis's limits."""
    tab = vs.get("rel_error_tabulated") or {}
    lin = vs.get("rel_error_line") or {}
    if tab:
        res.checks.append(Check("3.2.5 validation: mean relative error near the operating point < 1 % "
                                "(tabulated column)", ours=tab["max_near_op_pct"],
                                thesis=THESIS["validation_near_op_pct"], unit="%",
                                status="matches" if tab["max_near_op_pct"] < 1.0 else "differs",
                                reason=f"per-PWM mean over motors at {vreg[0]:g}-{vreg[1]:g} us; the limit is "
                                       f"the thesis's own statement (3.2.5: 'under 1%')"))
        res.checks.append(Check("3.2.5 validation: relative error never above 4.5 % (tabulated column)",
                                ours=tab["max_single_pct"], thesis=THESIS["validation_max_pct"], unit="%",
                                status="matches" if tab["max_single_pct"] <= 4.5 else "differs",
                                reason="the limit is the thesis's own statement (3.2.5: 'never up to 4,5%')"))
    if lin:
        res.checks.append(Check("3.2.5 validation: relative error of the lines near the operating point < 1 %",
                                ours=lin["max_near_op_pct"], thesis=THESIS["validation_near_op_pct"], unit="%",
                                status="matches" if lin["max_near_op_pct"] < 1.0 else "differs",
                                reason="line vs the mean RPM/V of Table A.5 (V cancels); the thesis's "
                                       "column averages over the 1000 s of each run"))
        res.checks.append(Check("3.2.5 validation: relative error of the lines never above 4.5 %",
                                ours=lin["max_single_pct"], thesis=THESIS["validation_max_pct"], unit="%",
                                status="matches" if lin["max_single_pct"] <= 4.5 else "differs",
                                reason="largest: motor 3 at 1650 us, whose RPM/V (533.6) is an outlier; "
                                       "thesis erratum E2 (docs/thesis_errata.md)"))


def _stand_step(run: _Run, rst: dict, lines: dict):
    """Thrust-stand plateaus and their RPM/V lines (added to ``lines`` unless Table A.5 has the motor).

    Returns
    -------
    pandas.DataFrame or None
        The per-step table (None without a thrust_stand log).
    """
    res = run.res
    sst = run.st.get("stand") or {}
    steps, infos = stand_tables(run.inp, sst)
    if steps is None:
        run.skipped.append("thrust_stand (no thrust_stand log)")
        return None
    res.tables["stand_steps"] = steps
    res.results["stand"] = infos
    for nm, info in infos.items():
        res.warnings.extend(info.pop("warnings", []))
        res.figures[f"stand_{nm}_plateaus"] = figs.fig_stand_plateaus(run.inp.tables[nm], steps[steps["log"] == nm], nm)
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
    run.done.append("thrust_stand plateaus")
    return steps


def _line_params(lines: dict) -> dict:
    """params.yaml ``motors``: each motor's RPM/V line in rpm/(V*us) and rpm/V, with its uncertainties."""
    motors_p = {}
    for mk, fit in lines.items():
        rng = fit["fit_range_us"]
        note = (f"OLS of RPM/V on PWM over {rng[0]:g}-{rng[1]:g} us ({fit['n']} points, {fit['source']}); "
                f"omega = (slope*PWM + intercept)*V")
        fr = scale_fit(fit, 1.0 / RPM)   # rad/s/V -> rpm/V at the edge
        motors_p[mk] = {"rpm_per_volt": {
            "slope": quantity(round_sig(fr["slope"]), "rpm/(V*us)", stage=STAGE, stderr=round_sig(fr["slope_stderr"]),
                              ci95=round_sig(fr["slope_ci95"]), note=note),
            "intercept": quantity(round_sig(fr["intercept"]), "rpm/V", stage=STAGE, stderr=round_sig(fr["intercept_stderr"]),
                                  ci95=round_sig(fr["intercept_ci95"])),
            "r2": quantity(round_sig(fr["r2"]), "1", stage=STAGE),
            "residual_std": quantity(round_sig(fr["rse"]), "rpm/V", stage=STAGE) if fr["rse"] is not None else None,
            "cov_slope_intercept": quantity(round_sig(fr["cov"][0][1]), "(rpm/V)^2/us", stage=STAGE)
            if fr["cov"] is not None else None,
            "fit_range": quantity([float(rng[0]), float(rng[1])], "us", stage=STAGE)}}
        motors_p[mk]["rpm_per_volt"] = {k: v for k, v in motors_p[mk]["rpm_per_volt"].items() if v is not None}
    return motors_p


def _endurance_step(run: _Run, a5) -> None:
    """Endurance (3.2.7, Table A.7), with the current at the log's PWM from Table A.5 when known."""
    res = run.res
    name, df = run.first("endurance")
    if df is None:
        run.skipped.append("endurance (no endurance log)")
        return
    e = endurance_analysis(df, run.st.get("endurance") or {}, run.inp.bench)
    pwm_e = run.inp.logs[name].meta.get("pwm_us") if name in run.inp.logs else None
    if pwm_e is not None and a5 is not None:
        cur = current_at_pwm(a5, float(pwm_e))
        if all(v is not None for v in cur.values()):
            tot = sum(cur.values())
            e["pwm_us"] = float(pwm_e)
            e["predicted_current_A"] = {"per_motor": cur, "total": tot}
            if e.get("capacity_mAh"):
                e["predicted_endurance_s"] = e["capacity_mAh"] * 3.6 / tot
    res.results["endurance"] = e
    res.figures["fig3_15_endurance"] = figs.fig_endurance(df, e)
    run.done.append("endurance (3.2.7)")
    if run.thesis:
        _endurance_checks(res, e)


def _endurance_checks(res: StageResult, e: dict) -> None:
    """Eqs. 3.7-3.8 and the voltage knee of 3.2.7 vs the thesis; the endurance predicted from Table A.5."""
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
                                ours=round(e["predicted_endurance_s"] / 60, 3), thesis=None,
                                unit="min", status="info",
                                reason=f"the knee of Table A.7 (computed, not printed) is at "
                                       f"{e['knee_s'] / 60:.2f} min; "
                                       f"{e['predicted_current_A']['total']:.2f} A in total at {e['pwm_us']:g} us "
                                       f"(4 motors, linear interpolation of A.5) drains "
                                       f"{e['capacity_mAh']:.0f} mAh in {e['predicted_endurance_s'] / 60:.1f} min"))
