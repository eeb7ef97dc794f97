"""Figures of the actuator stages (thesis 3.2.3-3.2.7, Figures 3.7-3.15), stand plateaus, hover point."""

from __future__ import annotations

import re

from aliv3_ident.core.figures import new_figure
from aliv3_ident.core.units import RPM
from aliv3_ident.identify.settings import motor_key


def fig_pwm_rpm(df, a, splines):
    """Thesis Figure 3.7: rotor speed vs PWM per motor, splines and operating-region lines (Table A.2).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``pwm_rpm`` table (SI columns).
    a : dict
        :func:`~aliv3_ident.identify.motor_analyses.pwm_rpm_analysis` result (SI).
    splines : dict
        Motor key -> spline PWM [us] -> rotor speed [rad/s].
    """
    import numpy as np

    fig, ax = new_figure(figsize=(7, 4.5), inches={"top": 0.45})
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
    return fig


def fig_time_rpm(df, tr):
    """Thesis Figure 3.8: rotor speed over time at constant PWM with the two-regime fits (Table A.3).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``time_rpm`` table (SI columns).
    tr : dict
        Speed column label -> :func:`~aliv3_ident.identify.motor_analyses.fit_two_regimes` result.
    """
    import numpy as np

    fig, ax = new_figure(figsize=(7, 4.5), inches={"top": 0.45})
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
    return fig


def fig_battery_supply(df, bs):
    """Thesis Figure 3.9: rotor speed on the battery vs on the 11.1 V supply (Table A.4).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``battery_vs_supply`` table (SI columns).
    bs : dict
        :func:`~aliv3_ident.identify.motor_analyses.battery_vs_supply_analysis` result.
    """
    fig, ax = new_figure(figsize=(7, 4), inches={})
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
    return fig


def fig_rpm_per_volt_time(df, rv):
    """Thesis Figure 3.11: RPM/V and the battery voltage over time (Table A.6).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``bec`` table (SI columns).
    rv : dict
        :func:`~aliv3_ident.identify.motor_analyses.rpm_per_volt_time_analysis` result.
    """
    import numpy as np

    fig, ax = new_figure(figsize=(7, 4), inches={"top": 0.45, "right": 0.8})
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
    return fig


def fig_rpm_per_volt_lines(a5, steps, lines):
    """Thesis Figure 3.12: RPM/V vs PWM with each motor's OLS line (Table A.5 or stand steps).

    Parameters
    ----------
    a5 : pandas.DataFrame or None
        The ``pwm_rpm_per_volt`` table (Table A.5).
    steps : pandas.DataFrame or None
        Thrust-stand steps (:func:`~aliv3_ident.identify.stand.stand_tables`).
    lines : dict
        Motor key -> RPM/V line (slope [rad/s/(V us)], intercept [rad/s/V], source, fit range).
    """
    import numpy as np

    fig, ax = new_figure(figsize=(7, 4.5), inches={})
    for i, (mk, fit) in enumerate(sorted(lines.items())):
        col = f"C{i}"
        if fit["source"] == "pwm_rpm_per_volt" and a5 is not None:
            d = a5[a5["motor"].map(motor_key) == mk]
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
    return fig


def fig_validation(validation):
    """Thesis Figure 3.13: relative error of the RPM estimated from the RPM/V lines.

    Parameters
    ----------
    validation : list of dict
        Rows with ``motor``, ``pwm_us`` and the relative errors [1] of :func:`~aliv3_ident.identify.motors.rpm_per_volt_regressions`.
    """
    import pandas as pd
    v = pd.DataFrame(validation)
    fig, ax = new_figure(figsize=(7, 4), inches={})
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
    return fig


def fig_bec(df, b):
    """Thesis Figure 3.14: RPM/V with and without the BEC powering the board (Table A.6).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``bec`` table (SI columns).
    b : dict
        :func:`~aliv3_ident.identify.motor_analyses.bec_analysis` result.
    """
    fig, ax = new_figure(figsize=(7, 4), inches={"top": 0.45})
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
    return fig


def fig_endurance(df, e):
    """Thesis Figure 3.15: battery voltage over the endurance run, its knee and gaps (Table A.7).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``endurance`` table (SI columns).
    e : dict
        :func:`~aliv3_ident.identify.motor_analyses.endurance_analysis` result (times in s).
    """
    import numpy as np

    fig, ax = new_figure(figsize=(7, 4), inches={"top": 0.45})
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
    return fig


def fig_stand_plateaus(df, steps, name):
    """A thrust-stand log: ESC command and thrust over time, with the steady steps averaged.

    Parameters
    ----------
    df : pandas.DataFrame
        The ``thrust_stand`` table (SI columns).
    steps : pandas.DataFrame
        Its steps (:func:`~aliv3_ident.identify.stand.stand_steps`).
    name : str
        The log's name.
    """
    import numpy as np

    fig, axs = new_figure(2, 1, figsize=(7, 5), sharex=True, inches={"hgap": 0.2})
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
    return fig


def fig_hover(out, lines):
    """The hover point: model thrust vs PWM per motor at the nominal voltage and m g / n.

    Parameters
    ----------
    out : dict
        The hover stage's results (SI; PWM in us).
    lines : dict
        Motor key -> RPM/V line (slope [rad/s/(V us)], intercept [rad/s/V], fit range [us]).
    """
    import numpy as np

    fig, ax = new_figure(figsize=(7, 4), inches={})
    V = out["voltage_V"]
    for i, (mk, fit) in enumerate(sorted(lines.items())):
        q = np.linspace(fit["fit_range_us"][0], fit["fit_range_us"][1], 50)
        w = (fit["slope"] * q + fit["intercept"]) * V
        ax.plot(q, out["K_T"] * w ** 2, "-", color=f"C{i}", label=f"motor {mk}")
        d = out["motors"][mk]
        ax.errorbar(d["hover_pwm_us"], d.get("hover_thrust_N", out["thrust_per_rotor_N"]), xerr=d["stderr_us"],
                    fmt="o", color=f"C{i}")
    ax.axhline(out["thrust_per_rotor_N"], color="0.5", ls=":",
               label=f"m·g/{out['rotors']} = {out['thrust_per_rotor_N']:.3f} N (each rotor: its own balance)")
    ax.set_xlabel("PWM [µs]")
    ax.set_ylabel(f"thrust at {V:g} V [N]")
    ax.set_title(f"Hover point: ω0 = {out['omega_rad_s']:.1f} rad/s; T/W = {out['thrust_to_weight_model']:.2f}", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig
