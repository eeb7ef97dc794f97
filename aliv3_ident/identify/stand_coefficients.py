"""Propeller coefficients from thrust-stand steps and catalogues (thesis 3.2.8 applied to stand data):
per-step C_T, C_P, K_T, K_Q over the operating steps, plausibility warnings, catalogue summaries."""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError
from aliv3_ident.identify.fitting import origin_fit
from aliv3_ident.identify.settings import setting_range


def _se(d, col, sel):
    """Standard error of the plateau means of ``col`` (None when the steps carry no scatter)."""
    import numpy as np

    if f"{col}_std" not in d or "n" not in d:
        return None
    s = d[f"{col}_std"].to_numpy(float)[sel] / np.sqrt(d["n"].to_numpy(float)[sel])
    return s if np.all(np.isfinite(s)) and np.all(s > 0) else None


#: Plausible ranges (defaults of settings.propellers ct_range / efficiency_range): outside is a warning.
CT_RANGE = (0.002, 0.03)          # thesis convention (UIUC CT 0.016 .. 0.23)
EFFICIENCY_RANGE = (0.3, 0.95)    # motor + ESC: shaft power Q w over electrical power V I


def _summary(x, estimator: str, fit=None) -> dict:
    """Value, stderr, ci95, sd of per-step coefficients ``x`` (median: stderr = 1.2533 sd / sqrt(n))."""
    import numpy as np

    x = np.asarray(x, float)
    sd = float(np.std(x, ddof=1)) if len(x) > 1 else math.nan
    if estimator == "fit" and fit is not None:
        return {"value": fit["slope"], "stderr": fit["slope_stderr"], "ci95": list(fit["slope_ci95"]), "sd": sd}
    v = float(np.median(x))
    se = 1.2533 * sd / math.sqrt(len(x)) if len(x) > 1 else math.nan
    return {"value": v, "stderr": se, "ci95": [v - 1.96 * se, v + 1.96 * se] if np.isfinite(se) else None, "sd": sd}


def _scaled(c: dict, f: float) -> dict:
    out = {k: (v / f if isinstance(v, float) else v) for k, v in c.items() if k != "ci95"}
    if c.get("ci95") is not None:
        out["ci95"] = [x / f for x in c["ci95"]]
    return out


def stand_coefficients(steps, rho: float | None, r: float | None, *, min_speed_fraction: float = 0.05,
                       operating_fraction: float = 0.5, estimator: str = "median") -> dict:
    """K_T, K_Q (electrical), K_Q_shaft (torque cell) per motor from thrust-stand steps, and C_T, C_P.

    Per step: ``K_T = T / w^2``, ``K_Q = V I / w^3`` (thesis convention, ELECTRICAL power),
    ``K_Q_shaft = Q / w^2`` (SHAFT torque) and the motor+ESC efficiency ``Q w / (V I)``.  The steps
    used are the operating steps: rotor turning, positive thrust, ``used`` (not left out by
    fit_range_us / exclude_us / the idle-hold rule) and ``w >= operating_fraction * max w``.
    ``estimator='median'`` (default) takes the median of the per-step values (stderr 1.2533 sd/sqrt(n)),
    so the idle holds and the low-speed steps do not decide; ``'fit'`` fits T on w^2 and V I on w^3
    through the origin with one weight per step.  K_T and K_Q do not depend on rho or r; C_T, C_P,
    C_P_shaft need both (``None``: not computed).  ``table`` holds one row per step.  SI units.

    Parameters
    ----------
    steps : pandas.DataFrame
        Thrust-stand steps (SI; a step's ``radius_m`` [m], ``air_density_kg_m3`` [kg/m^3] override ``r``, ``rho``).
    rho : float or None
        Air density [kg/m^3].
    r : float or None
        Propeller radius [m].
    min_speed_fraction : float
        A step counts as turning when ``w > min_speed_fraction * max w`` [1].
    operating_fraction : float
        Operating steps: ``w >= operating_fraction * max w`` [1].
    estimator : str
        'median' or 'fit'.
    """
    import numpy as np
    import pandas as pd

    out = {}
    rho0, r0 = rho, r
    for mk, d in steps.groupby("motor"):
        rho, r = rho0, r0
        for col in ("radius_m", "air_density_kg_m3"):
            if col in d and d[col].notna().any():
                vals = d[col].dropna().unique()
                if len(vals) > 1:
                    raise InputError(f"motor {mk}: its logs give different {col} ({', '.join(map(str, vals))}); "
                                     f"use one motor id per propeller", file="bench.yaml", column="logs")
                if col == "radius_m":
                    r = float(vals[0])
                else:
                    rho = float(vals[0])
        w = d["speed_rad_s"].to_numpy(float)
        T = d["thrust_N"].to_numpy(float)
        wmax = np.nanmax(w) if np.isfinite(w).any() else math.nan
        used = d["used"].to_numpy(bool) if "used" in d else np.ones(len(d), bool)
        turning = np.isfinite(w) & np.isfinite(T) & (w > min_speed_fraction * wmax) & (T > 0)
        ok = turning & used & (w >= operating_fraction * wmax)
        tab = pd.DataFrame({"motor": mk, "log": d["log"].to_numpy() if "log" in d else "", "pwm_us": d["pwm_us"].to_numpy(float),
                            "speed_rad_s": w, "thrust_N": T})
        with np.errstate(divide="ignore", invalid="ignore"):
            tab["K_T"] = np.where(w > 0, T / w ** 2, np.nan)
            P = (d["voltage_V"] * d["current_A"]).to_numpy(float) if {"voltage_V", "current_A"} <= set(d.columns) else None
            Q = d["torque_N_m"].to_numpy(float) if "torque_N_m" in d.columns else None
            if P is not None:
                tab["electrical_power_W"] = P
                tab["K_Q"] = np.where(w > 0, P / w ** 3, np.nan)
            if Q is not None:
                tab["torque_N_m"] = Q
                tab["shaft_power_W"] = Q * w
                tab["K_Q_shaft"] = np.where(w > 0, Q / w ** 2, np.nan)
            if P is not None and Q is not None:
                tab["efficiency"] = np.where(P > 0, Q * w / P, np.nan)
            if rho and r:
                ft, fq = rho * math.pi * r ** 4, rho * math.pi * r ** 5
                tab["C_T"] = tab["K_T"] / ft
                if P is not None:
                    tab["C_P"] = tab["K_Q"] / fq
                if Q is not None:
                    tab["C_P_shaft"] = tab["K_Q_shaft"] / fq
        tab["operating"] = ok
        tab["why_not"] = ["" if o else ("excluded: " + str(e) if not u and e else "rotor stopped or thrust <= 0" if not t
                                        else f"below {operating_fraction:g} x top speed")
                          for o, u, t, e in zip(ok, used, turning, d["excluded"] if "excluded" in d else [""] * len(d))]
        if ok.sum() < 3:
            ok = turning & used
            tab["operating"] = ok
            if ok.sum() < 3:
                continue
        f = origin_fit(w[ok] ** 2, T[ok])
        f["estimator"] = estimator
        m = {"n": int(ok.sum()), "K_T_fit": f, "omega_range_rad_s": [float(w[ok].min()), float(w[ok].max())],
             "pwm_range_us": [float(tab["pwm_us"][ok].min()), float(tab["pwm_us"][ok].max())],
             "radius_m": r, "air_density_kg_m3": rho, "estimator": estimator, "table": tab}
        m["K_T"] = _summary(tab["K_T"].to_numpy(float)[ok], estimator, f)
        if rho and r:
            m["C_T"] = _scaled(m["K_T"], rho * math.pi * r ** 4)
            m["C_T_steps"] = tab["C_T"].to_numpy(float)[ok].tolist()
        if P is not None:
            okp = ok & np.isfinite(P)
            if okp.sum() >= 3:
                fp = origin_fit(w[okp] ** 3, P[okp])
                m["K_Q_fit"] = fp
                m["K_Q"] = _summary(tab["K_Q"].to_numpy(float)[okp], estimator, fp)
                if rho and r:
                    m["C_P"] = _scaled(m["K_Q"], rho * math.pi * r ** 5)
                    m["C_P_steps"] = tab["C_P"].to_numpy(float)[okp].tolist()
        if Q is not None:
            okq = ok & np.isfinite(Q)
            if okq.sum() >= 3:
                fs = origin_fit(w[okq] ** 2, Q[okq])
                m["K_Q_shaft"] = _summary(tab["K_Q_shaft"].to_numpy(float)[okq], estimator, fs)
                m["K_Q_shaft_fit"] = dict(fs, slope=m["K_Q_shaft"]["value"], slope_stderr=m["K_Q_shaft"]["stderr"],
                                          slope_ci95=m["K_Q_shaft"]["ci95"] or fs["slope_ci95"])
                if rho and r:
                    m["C_P_shaft"] = _scaled(m["K_Q_shaft"], rho * math.pi * r ** 5)
                if "efficiency" in tab:
                    m["efficiency"] = float(np.nanmedian(tab["efficiency"].to_numpy(float)[okq]))
        out[mk] = m
    return out


def plausibility(stand: dict, st: dict) -> list[str]:
    """Warnings for physically implausible stand coefficients: C_T outside ``ct_range``, motor+ESC
    efficiency (shaft over electrical power) outside ``efficiency_range``, a negative shaft torque.

    Parameters
    ----------
    stand : dict
        Motor key -> :func:`stand_coefficients` entry (with its ``table``).
    st : dict
        ``settings.propellers`` (``ct_range``, ``efficiency_range`` [1]).
    """
    import numpy as np

    ct_lo, ct_hi = setting_range(st.get("ct_range"), "settings.propellers.ct_range", CT_RANGE)
    e_lo, e_hi = setting_range(st.get("efficiency_range"), "settings.propellers.efficiency_range", EFFICIENCY_RANGE)
    out = []
    for mk, m in stand.items():
        tab = m["table"]
        op = tab["operating"].to_numpy(bool)
        if "C_T" in m and not ct_lo <= m["C_T"]["value"] <= ct_hi:
            out.append(f"motor {mk}: C_T = {m['C_T']['value']:.4g} is outside the plausible {ct_lo:g}..{ct_hi:g} "
                       f"(check propeller.radius / diameter and the log's rotor speed: pole count, optical probe)")
        if "efficiency" in tab:
            e = tab["efficiency"].to_numpy(float)[op]
            bad = e[np.isfinite(e) & ((e < e_lo) | (e > e_hi))]
            if len(bad):
                out.append(f"motor {mk}: motor+ESC efficiency Q w / (V I) is {np.nanmin(e):.2f}..{np.nanmax(e):.2f} on the "
                           f"operating steps, outside the physical {e_lo:g}..{e_hi:g} (torque cell, rotor speed or "
                           f"current reading wrong?)")
        if "K_Q_shaft" in m and m["K_Q_shaft"]["value"] <= 0:
            out.append(f"motor {mk}: the shaft torque is negative on the operating steps (set torque_sign: -1?)")
    return out


def catalogue_summary(cat, w_range=None) -> dict:
    """Mean catalogue C_T, C_P (thesis convention) over its speeds, or over ``w_range`` (rad/s).

    Parameters
    ----------
    cat : pandas.DataFrame
        A UIUC table (``speed_rad_s`` [rad/s], ``c_t_1``, ``c_p_1`` [1]).
    w_range : (float, float), optional
        Speed range [rad/s] (all speeds when none falls in it).
    """
    import numpy as np

    w = cat["speed_rad_s"].to_numpy(float)
    sel = np.ones(len(w), bool) if w_range is None else (w >= w_range[0]) & (w <= w_range[1])
    if sel.sum() == 0:
        sel = np.ones(len(w), bool)
    return {"C_T_mean": float(cat["c_t_1"].to_numpy(float)[sel].mean()),
            "C_P_mean": float(cat["c_p_1"].to_numpy(float)[sel].mean()),
            "speed_range_rad_s": [float(w.min()), float(w.max())], "n_used": int(sel.sum()),
            "over_measured_range": bool(w_range is not None and sel.sum() < len(w))}


def combine_stand(stand: dict, r: float | None) -> dict:
    """One set of coefficients from the stand motors: the motor's own with one motor; else the mean
    over the motors (stderr = between-motor sd / sqrt(n), sd kept for Monte Carlo).

    Parameters
    ----------
    stand : dict
        Motor key -> :func:`stand_coefficients` entry.
    r : float or None
        Propeller radius [m] for R_e (None: no R_e).
    """
    import numpy as np

    out = {}
    for k in ("K_T", "K_Q", "K_Q_shaft", "C_T", "C_P", "C_P_shaft"):
        have = [m[k] for m in stand.values() if k in m]
        if not have:
            continue
        if len(have) == 1:
            out[k] = dict(have[0], n_motors=1)
        else:
            v = np.array([h["value"] for h in have], float)
            sd = float(np.std(v, ddof=1))
            out[k] = {"value": float(np.mean(v)), "stderr": sd / math.sqrt(len(v)), "sd": sd, "n_motors": len(v)}
    if "C_T" in out and "C_P" in out and r:
        re_ = r * out["C_P"]["value"] / out["C_T"]["value"]
        out["R_e"] = {"value": re_}
    return out


