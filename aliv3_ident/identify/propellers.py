"""Propellers (thesis 3.2.8): stage ``propellers`` — C_T, C_P per motor, their means, K_T, K_Q, R_e.

Coefficients in the thesis's convention (:mod:`aliv3_ident.identify.coefficients`; C_P from the
electrical power V*I).  From Table A.5 (kind ``pwm_rpm_per_volt``) the coefficients are recomputed
per motor and PWM with ``w = RPM/V * V`` (the table has no RPM column), compared with the tabulated
ones, averaged per motor over the operating region with an outlier rule, then averaged over the
motors.  From thrust-stand steps (upstream ``motors`` table ``stand_steps``) K_T and K_Q come from
fits through the origin of T on w^2 and V*I on w^3 (95 % intervals from the regression).
"""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.lookup import get_path
from aliv3_ident.core.results import Check, StageInput, StageResult, compare, flag_synthetic, quantity
from aliv3_ident.core.units import RPM
from aliv3_ident.identify import figures_propellers as figs
from aliv3_ident.identify.coefficients import combine, motor_means, power_coefficient, thrust_coefficient
from aliv3_ident.identify.fitting import ols_fit, robust_sigma
from aliv3_ident.identify.settings import (compare_thesis, motor_key, per_motor, round_sig, setting_float,
                                          setting_range)
from aliv3_ident.identify.stand import stand_tables
from aliv3_ident.identify.stand_coefficients import catalogue_summary, combine_stand, plausibility, stand_coefficients
from aliv3_ident.ingest.bench_values import air_density, propeller_radius

STAGE = "propellers"
# Table 3.5 (printed)
THESIS_TABLE_3_5 = {"1": (0.0143, 0.0033), "2": (0.0141, 0.0035), "3": (0.0135, 0.0032), "4": (0.0140, 0.0033)}
THESIS_MEANS = {"C_T": 0.0140, "C_P": 0.0033, "K_T": 1.40e-5, "K_Q": 4.2e-7}
PRINTED_UNIT = 1e-4          # A.5's C_T and C_P are printed to 4 decimals


def a5_coefficients(df, rho: float, r: float, *, approx_rel_tol: float = 0.02):
    """C_T and C_P per motor and PWM recomputed from Table A.5's raw columns, vs the tabulated ones.

    A tabulated value is flagged when it differs from the recomputed one by more than half a printed
    unit (1e-4) plus the effect of the inputs' printed rounding (T to 1 g, I and V to 0.01, RPM/V to
    0.1) plus ``approx_rel_tol`` (relative): w = RPM/V * V only approximates the RPM the thesis
    measured (RPM/V is a 1000 s mean), which alone moves the coefficients by about 1 %.

    Parameters
    ----------
    df : pandas.DataFrame
        The ``pwm_rpm_per_volt`` table (Table A.5, SI columns; PWM in us).
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    approx_rel_tol : float
        Relative tolerance [1] added to the flagging threshold.
    """
    import numpy as np
    import pandas as pd

    from aliv3_ident.core.units import G0

    out = pd.DataFrame({"motor": df["motor"].map(motor_key), "pwm_us": df["pwm_us"].astype(float)}, index=df.index)
    k = df["rpm_per_v_rad_s_V"].to_numpy(float)
    V = df["voltage_V"].to_numpy(float)
    I = df["current_A"].to_numpy(float)
    T = df["thrust_N"].to_numpy(float)
    w = k * V
    out["omega_rad_s"] = w
    out["thrust_N"] = T
    out["voltage_V"] = V
    out["current_A"] = I
    out["power_W"] = V * I
    out["c_t_recomputed"] = thrust_coefficient(T, w, rho, r)
    out["c_p_recomputed"] = power_coefficient(V * I, w, rho, r)
    out["c_t_tabulated"] = df["c_t_1"].to_numpy(float) if "c_t_1" in df else np.nan
    out["c_p_tabulated"] = df["c_p_1"].to_numpy(float) if "c_p_1" in df else np.nan
    dk = 0.05 * RPM / k               # RPM/V printed to 0.1 rpm/V
    dV, dI, dT = 0.005 / V, 0.005 / I, 0.5e-3 * G0 / T
    tol_t = 0.5 * PRINTED_UNIT + out["c_t_recomputed"].abs() * (dT + 2 * (dk + dV) + approx_rel_tol)
    tol_p = 0.5 * PRINTED_UNIT + out["c_p_recomputed"].abs() * (dV + dI + 3 * (dk + dV) + approx_rel_tol)
    out["c_t_diff"] = out["c_t_tabulated"] - out["c_t_recomputed"]
    out["c_p_diff"] = out["c_p_tabulated"] - out["c_p_recomputed"]
    out["c_t_flag"] = (out["c_t_diff"].abs() > tol_t).fillna(False)
    out["c_p_flag"] = (out["c_p_diff"].abs() > tol_p).fillna(False)
    out["c_t_tolerance"] = tol_t
    out["c_p_tolerance"] = tol_p
    return out


def select_points(coef, region, rule: str, *, k: float = 3.0, exclude=None, include=None,
                  scope: str = "pooled") -> dict:
    """Which (motor, PWM) points enter each motor's average, per coefficient column.

    ``coef`` has columns motor, pwm_us and the value column(s) ``C_T``/``C_P``.  Candidates are the
    PWMs inside ``region``; then

    - ``rule='list'``: drop ``exclude[motor]`` PWMs and add ``include[motor]`` PWMs (the thesis's
      own choice: motor 2 without 1550, 1650 but with 1750; motor 3 without 1650 but with 1750);
    - ``rule='mad'``: drop values further than ``k`` robust sigmas (1.4826 MAD) from the median of all
      motors' candidates (``scope='pooled'``) or of the motor's own (``scope='motor'``);
    - ``rule='none'``: keep every candidate.

    Returns ``{column: boolean mask (numpy) over coef rows}``.

    Parameters
    ----------
    coef : pandas.DataFrame
        motor, pwm_us [us], C_T, C_P [1].
    region : (float, float)
        Candidate PWM range [us].
    rule : str
        'list', 'mad' or 'none'.
    k : float
        MAD rule: robust sigmas [1].
    exclude, include : dict, optional
        List rule: motor -> PWMs [us].
    scope : str
        MAD rule: 'pooled' or 'motor'.
    """
    import numpy as np

    exclude = exclude or {}
    include = include or {}
    pwm = coef["pwm_us"].to_numpy(float)
    mot = coef["motor"].to_numpy()
    cand = (pwm >= region[0]) & (pwm <= region[1])
    out = {}
    for col in ("C_T", "C_P"):
        val = coef[col].to_numpy(float)
        m = cand & np.isfinite(val)
        if rule == "list":
            for i in range(len(m)):
                ex = [float(x) for x in (exclude.get(mot[i]) or exclude.get("*") or [])]
                inc = [float(x) for x in (include.get(mot[i]) or include.get("*") or [])]
                if pwm[i] in ex:
                    m[i] = False
                if pwm[i] in inc and np.isfinite(val[i]):
                    m[i] = True
        elif rule == "mad":
            if scope == "pooled":
                med, sig = np.median(val[m]), robust_sigma(val[m])
                m &= np.abs(val - med) <= k * sig if sig > 0 else m
            else:
                for mk in set(mot):
                    sel = m & (mot == mk)
                    if sel.sum() >= 3:
                        med, sig = np.median(val[sel]), robust_sigma(val[sel])
                        if sig > 0:
                            m &= ~(sel & (np.abs(val - med) > k * sig))
        elif rule != "none":
            raise InputError("must be 'mad', 'list' or 'none'", file="bench.yaml", column="settings.propellers.outliers")
        out[col] = m
    return out


def _q(c: dict, unit: str, note: str, n: int = 6, *, assumed: bool = False) -> dict:
    import numpy as np

    se = c.get("stderr")
    q = quantity(round_sig(c["value"], n), unit, stage=STAGE, assumed=assumed,
                 stderr=round_sig(se, 3) if se is not None and np.isfinite(se) else None,
                 ci95=round_sig(c["ci95"], n) if c.get("ci95") is not None else None, note=note)
    if c.get("sd") is not None and np.isfinite(c["sd"]):
        q["sd"] = round_sig(c["sd"], 3)
    return q


def _radius_from_catalogue_name(inp: StageInput, cats: dict):
    """UIUC file names carry the size: ``apcsf_10x4.7_static_kt0835.txt`` -> r = 10 in / 2."""
    import re

    for nm in sorted(cats):
        spec = inp.logs.get(nm)
        fname = getattr(spec, "path", None)
        m = re.search(r"_(\d+(?:\.\d+)?)x(\d+(?:\.\d+)?)", str(getattr(fname, "name", fname) or nm))
        if m:
            return float(m.group(1)) * 0.0254 / 2, f"{m.group(1)}x{m.group(2)} in"
    return None, None


def _stand_or_catalogue_params(c: dict, src: str, rho_assumed: bool, stand, cat) -> dict:
    """params.yaml ``propeller`` from thrust-stand or catalogue coefficients; shaft and electrical
    power kept apart (``power: shaft|electrical`` on every K_Q / C_P)."""
    import numpy as np

    if src == "thrust_stand":
        m0 = next(iter(stand.values()))
        how = (f"thrust stand, {m0['estimator']} of the per-step values over the operating steps "
               f"({m0['pwm_range_us'][0]:g}-{m0['pwm_range_us'][1]:g} us)")
    else:
        how = (f"catalogue {cat['file']} (UIUC, mean over {cat['rows']} speeds "
               f"{cat['speed_range_rad_s'][0] / RPM:.0f}-{cat['speed_range_rad_s'][1] / RPM:.0f} rpm)")
    isa = "; uses an assumed ISA density"
    spec = {
        "C_T": ("1", "T = rho pi r^4 C_T w^2", src == "thrust_stand", None),
        "K_T": ("N*s^2/rad^2", "T = K_T w^2", src == "catalogue", None),
        "C_P": ("1", "C_P = V I / (rho pi r^5 w^3), electrical power", src == "thrust_stand", "electrical"),
        "K_Q": (("N*m*s^2/rad^2", "Q = K_Q w^2 from electrical power V I (includes motor/ESC losses)", False,
                 "electrical") if src == "thrust_stand" else
                ("N*m*s^2/rad^2", "Q = K_Q w^2 from the catalogue's SHAFT power (a K_Q from electrical power V I "
                 "would be larger by 1/(motor x ESC efficiency))", True, "shaft")),
        "C_P_shaft": ("1", "C_P_shaft = Q w / (rho pi r^5 w^3), SHAFT power (catalogue or torque cell)",
                      src == "thrust_stand", "shaft"),
        "K_Q_shaft": ("N*m*s^2/rad^2", "Q = K_Q_shaft w^2, SHAFT torque (catalogue or torque cell)",
                      False, "shaft"),
        "R_e": ("m", "R_e = r C_P / C_T" if src == "thrust_stand" else "R_e = r C_P_shaft / C_T (shaft power)",
                False, None),
    }
    p = {}
    for k, (unit, note, dep_rho, power) in spec.items():
        if k not in c or not np.isfinite(c[k]["value"]):
            continue
        assumed = rho_assumed and dep_rho
        q = _q(c[k], unit, f"{note}; {how}" + (isa if assumed else ""), assumed=assumed)
        q["provenance"] = "catalogue" if src == "catalogue" else "thrust_stand"
        if power:
            q["power"] = power
        p[k] = q
    return p


def identify_propellers(inp: StageInput) -> StageResult:
    """Stage ``propellers``: C_T, C_P per motor and PWM (Table A.5) or per stand step, their means,
    K_T, K_Q, R_e with uncertainties, and a comparison with catalogue propellers.

    Settings (``settings.propellers``): ``coefficients_from`` recomputed|tabulated,
    ``operating_region_us`` [1350, 1650], ``outliers`` mad|list|none (default mad), ``mad_k`` (3),
    ``mad_scope`` pooled|motor, ``exclude_us`` / ``include_us`` {motor: [PWM, ...]} (rule 'list'),
    ``approx_rel_tol`` (0.02), ``compare_with_thesis`` (default: bench.yaml's top-level
    ``compare_thesis``, false when absent).

    Parameters
    ----------
    inp : StageInput
        The runner's input (Table A.5, catalogue and stand logs, motors upstream, bench.yaml).
    """
    st = inp.settings or {}
    res = StageResult()
    a5s = inp.of_kind("pwm_rpm_per_volt")
    cats = inp.of_kind("propeller_catalogue")
    mot = inp.upstream.get("motors")
    steps = mot.tables.get("stand_steps") if mot is not None and not mot.skipped else None
    if steps is None and inp.of_kind("thrust_stand"):
        steps, _ = stand_tables(inp, get_path(inp.bench, "settings.motors.stand", None) or {})
    if not a5s and steps is None and not cats:
        res.skipped = "no pwm_rpm_per_volt, thrust_stand or propeller_catalogue log in the campaign"
        return res
    r, rho, rho_assumed = _radius_and_density(inp, res, cats, a5s)
    thesis = compare_thesis(inp, STAGE)
    res.results["air_density_kg_m3"] = rho
    res.results["radius_m"] = r
    done, skipped = [], []
    res.results["sub_analyses"] = {"done": done, "skipped": skipped}
    combined = None
    if a5s:
        combined = _a5_step(res, st, a5s, rho, r, thesis)
        done.append("Table A.5 coefficients (3.2.8)")
    else:
        skipped.append("Table A.5 coefficients (no pwm_rpm_per_volt log)")
    stand, combined = _stand_step(res, st, steps, rho, r, cats, combined, done, skipped)
    if cats:
        combined = _catalogue_step(res, cats, steps, stand, bool(a5s), rho, r, combined)
        done.append("catalogue comparison")
    else:
        skipped.append("catalogue comparison (no propeller_catalogue log)")
    if combined is not None and res.results.get("params_from") in ("thrust_stand", "catalogue"):
        _stand_or_catalogue_result(res, combined, stand, rho_assumed)
        combined = None
    if combined is not None:
        _a5_result(res, combined, stand, bool(a5s))
    if skipped:
        res.warnings.append("skipped: " + "; ".join(skipped))
    flag_synthetic(res.params, inp.logs)
    return res


def _radius_and_density(inp: StageInput, res: StageResult, cats: dict, a5s: dict):
    """Propeller radius [m] and air density [kg/m^3] with their sources, warnings and results.

    Returns
    -------
    tuple
        ``(r, rho, rho_assumed)``: radius [m] or None, density [kg/m^3], whether it is an assumed ISA
        value.
    """
    r, r_src = propeller_radius(inp.bench)
    if r is None and cats:
        r, r_src = _radius_from_catalogue_name(inp, cats)
        if r is not None:
            res.warnings.append(f"propeller radius {r:g} m from the catalogue file name ({r_src}); "
                                f"give propeller.diameter or size in bench.yaml to be sure")
    if r is None and a5s:
        raise InputError("missing required value (the coefficients need the propeller radius, diameter or size)",
                         file="bench.yaml", column="propeller.radius")
    rho, rho_src, rho_assumed = air_density(inp.bench)
    if rho_src.startswith("ideal gas"):
        res.warnings.append(f"air density from the ideal gas law: {rho:.4f} kg/m^3")
    if rho_assumed:
        res.warnings.append(f"no conditions.air_density (or temperature and pressure): what needs the density uses an "
                            f"assumed ISA density {rho:g} kg/m^3, flagged assumed (a stand's C_T, C_P; a catalogue's "
                            f"K_T, K_Q); a stand's K_T, K_Q and a catalogue's C_T, C_P do not depend on it")
    if r is None:
        res.warnings.append("no propeller.radius / diameter / size: only K_T and K_Q (C_T, C_P need the radius)")
    res.results["air_density_source"] = rho_src
    res.results["air_density_assumed"] = rho_assumed
    res.results["radius_source"] = r_src
    return r, rho, rho_assumed


def _a5_step(res: StageResult, st: dict, a5s: dict, rho: float, r: float, thesis: bool) -> dict:
    """Table A.5: coefficients per motor and PWM, the selected points, their means and figures.

    Returns
    -------
    dict
        The coefficients combined over the motors (:func:`combine`).
    """
    name, a5 = sorted(a5s.items())[0]
    if len(a5s) > 1:
        res.warnings.append(f"{len(a5s)} pwm_rpm_per_volt logs; only {name} is used")
    tol = setting_float(st.get("approx_rel_tol"), "settings.propellers.approx_rel_tol", 0.02)
    coef = a5_coefficients(a5, rho, r, approx_rel_tol=tol)
    src = str(st.get("coefficients_from", "recomputed"))
    if src not in ("recomputed", "tabulated"):
        raise InputError("must be 'recomputed' or 'tabulated'", file="bench.yaml",
                         column="settings.propellers.coefficients_from")
    coef["C_T"] = coef[f"c_t_{src}"]
    coef["C_P"] = coef[f"c_p_{src}"]
    region = setting_range(st.get("operating_region_us"), "settings.propellers.operating_region_us", (1350.0, 1650.0))
    rule = str(st.get("outliers", "mad"))
    k = setting_float(st.get("mad_k"), "settings.propellers.mad_k", 3.0)
    scope = str(st.get("mad_scope", "pooled"))
    excl, incl = per_motor(st.get("exclude_us")), per_motor(st.get("include_us"))
    masks = select_points(coef, region, rule, k=k, exclude=excl, include=incl, scope=scope)
    means = motor_means(coef, masks)
    combined = combine(means, rho, r)
    coef["used_C_T"] = masks["C_T"]
    coef["used_C_P"] = masks["C_P"]
    res.tables["coefficients"] = coef
    flags = _a5_flags(res, coef)
    unflagged = coef[~coef["c_t_flag"]]
    res.results["a5"] = {
        "source": name, "coefficients_from": src, "operating_region_us": list(region), "outliers": rule,
        "mad_k": k, "mad_scope": scope, "exclude_us": excl, "include_us": incl, "flagged": flags,
        "largest_unflagged_C_T_rel_diff_pct": float((unflagged["c_t_diff"] / unflagged["c_t_recomputed"]).abs().max() * 100),
        "motor_means": means}
    alt = _alternatives(coef, region, k, excl, incl, scope, rho, r)
    res.results["a5"]["alternatives"] = alt
    pooled = ols_fit(coef["omega_rad_s"].to_numpy(float)[masks["C_T"]] ** 2,
                     coef["thrust_N"].to_numpy(float)[masks["C_T"]], through_origin=True)
    res.results["a5"]["K_T_pooled_regression"] = {k2: pooled[k2] for k2 in ("slope", "slope_stderr", "slope_ci95", "n")}
    res.figures["fig3_16_ct"] = figs.fig_coefficient(coef, "C_T", means, region, combined)
    res.figures["fig3_17_cp"] = figs.fig_coefficient(coef, "C_P", means, region, combined)
    if thesis:
        _thesis_checks(res, coef, means, combined, alt, region, excl, incl, rule, src, rho, r)
    return combined


def _a5_flags(res: StageResult, coef) -> list:
    """The Table A.5 rows whose printed C_T or C_P differs from the recomputed one beyond rounding
    (one warning each)."""
    flagged = coef[coef["c_t_flag"] | coef["c_p_flag"]]
    flags = [{"motor": row.motor, "pwm_us": row.pwm_us, "line": int(ix),
              "C_T": [row.c_t_tabulated, row.c_t_recomputed] if row.c_t_flag else None,
              "C_P": [row.c_p_tabulated, row.c_p_recomputed] if row.c_p_flag else None}
             for ix, row in flagged.iterrows()]
    for f in flags:
        what = "; ".join(f"{c} tabulated {v[0]:.4f} vs recomputed {v[1]:.4f}" for c, v in
                         (("C_T", f["C_T"]), ("C_P", f["C_P"])) if v is not None)
        res.warnings.append(f"Table A.5 motor {f['motor']} at {f['pwm_us']:g} us (line {f['line']}): {what} — "
                            f"beyond rounding")
    return flags


def _alternatives(coef, region, k: float, excl: dict, incl: dict, scope: str, rho: float, r: float) -> dict:
    """Per-motor and combined C_T, C_P for every outlier rule and coefficient source (for the report).

    Parameters
    ----------
    coef : pandas.DataFrame
        :func:`a5_coefficients` table.
    region : (float, float)
        Candidate PWM range [us].
    k, excl, incl, scope
        The outlier settings (:func:`select_points`).
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    """
    alt = {}
    for rname, rr in (("mad", "mad"), ("list", "list"), ("none", "none")):
        for s2 in ("recomputed", "tabulated"):
            c2 = coef.copy()
            c2["C_T"], c2["C_P"] = c2[f"c_t_{s2}"], c2[f"c_p_{s2}"]
            mm = motor_means(c2, select_points(c2, region, rr, k=k, exclude=excl, include=incl, scope=scope))
            cb = combine(mm, rho, r)
            alt[f"{s2}/{rname}"] = {"per_motor": {m: {"C_T": v["C_T"]["mean"], "C_P": v["C_P"]["mean"]}
                                                  for m, v in mm.items()},
                                    "C_T": cb["C_T"]["value"], "C_P": cb["C_P"]["value"]}
    return alt


def _stand_step(res: StageResult, st: dict, steps, rho: float, r, cats: dict, combined, done: list, skipped: list):
    """Thrust-stand coefficients per motor from the plateau steps (they become the model without A.5).

    Returns
    -------
    tuple
        ``(stand, combined)``: per-motor stand coefficients (None without steps) and the combined
        coefficients (the stand's when Table A.5 gave none).
    """
    stand = None
    if steps is not None and "speed_rad_s" in steps:
        frac = setting_float(st.get("min_speed_fraction"), "settings.propellers.min_speed_fraction", 0.05)
        opf = setting_float(st.get("operating_speed_fraction"), "settings.propellers.operating_speed_fraction", 0.5)
        est = str(st.get("stand_estimator", "median"))
        if est not in ("median", "fit"):
            raise InputError("must be 'median' or 'fit'", file="bench.yaml", column="settings.propellers.stand_estimator")
        stand = stand_coefficients(steps, rho, r, min_speed_fraction=frac, operating_fraction=opf, estimator=est)
        if stand:
            combined = _stand_results(res, st, steps, stand, rho, r, cats, combined)
            done.append("thrust-stand coefficients")
        else:
            res.warnings.append("thrust-stand steps: fewer than 3 steps with the rotor turning; no coefficients")
            skipped.append("thrust-stand coefficients (too few steps)")
    elif steps is not None:
        skipped.append("thrust-stand coefficients (no rotor-speed column)")
    else:
        skipped.append("thrust-stand coefficients (no thrust_stand log)")
    return stand, combined


def _stand_results(res: StageResult, st: dict, steps, stand: dict, rho: float, r, cats: dict, combined):
    """Table, plausibility warnings, results and figure of the stand coefficients; the combined ones."""
    import pandas as pd

    res.tables["stand_coefficients"] = pd.concat([m.pop("table") for m in stand.values()], ignore_index=True)
    for mk, m in stand.items():
        m["table"] = res.tables["stand_coefficients"][res.tables["stand_coefficients"]["motor"] == mk]
    res.warnings.extend(plausibility(stand, st))
    for m in stand.values():
        m.pop("table")
    res.results["stand"] = stand
    cs = combine_stand(stand, r)
    res.results["stand_combined"] = cs
    res.figures["stand_ct_cp"] = figs.fig_stand_coefficients(steps, stand, rho, r, cats,
                                                             res.tables["stand_coefficients"], cs)
    if combined is None:
        res.results["params_from"] = "thrust_stand"
        return cs
    res.warnings.append("both Table A.5 and thrust-stand data: params.yaml keeps Table A.5's coefficients")
    return combined


def _catalogue_step(res: StageResult, cats: dict, steps, stand, have_a5: bool, rho: float, r, combined):
    """Catalogue propellers: summaries over the measured speeds, their figure and checks; the
    catalogue's coefficients become the model when nothing was measured.

    Returns
    -------
    dict or None
        The combined coefficients (the catalogue's when there were none).
    """
    import numpy as np

    w_range = None
    if stand:
        w_range = [min(m["omega_range_rad_s"][0] for m in stand.values()),
                   max(m["omega_range_rad_s"][1] for m in stand.values())]
    elif have_a5:
        w = res.tables["coefficients"]["omega_rad_s"].to_numpy(float)
        w_range = [float(np.nanmin(w)), float(np.nanmax(w))]
    res.results["catalogue"] = {nm: catalogue_summary(c, w_range) for nm, c in sorted(cats.items())}
    res.figures["catalogue_comparison"] = figs.fig_catalogue(cats, res.tables.get("coefficients"), steps, rho, r,
                                                             combined if combined is not None and "C_T" in combined
                                                             else None, stand)
    if combined is not None and "C_T" in combined:
        for nm, s_ in res.results["catalogue"].items():
            # a catalogue is not the thesis: its value goes into the reason, the "thesis" field stays empty
            res.checks.append(Check(f"C_T measured vs catalogue {nm}", ours=round_sig(combined["C_T"]["value"], 4),
                                    thesis=None, status="info",
                                    reason=f"catalogue C_T {round_sig(s_['C_T_mean'], 4):g} in the thesis "
                                           f"convention (UIUC CT x 4/pi^3); "
                                           f"its C_P is shaft power, ours electrical (larger by 1/efficiency)"))
    if combined is None and r is not None:
        combined = _catalogue_coefficients(res, cats, rho, r)
    return combined


def _catalogue_coefficients(res: StageResult, cats: dict, rho: float, r: float) -> dict:
    """C_T, C_P_shaft, K_T, K_Q and R_e of the first catalogue file (the model without measurements).

    Parameters
    ----------
    res : StageResult
        Gets ``params_from`` and ``catalogue_params`` (and a warning with several files).
    cats : dict
        Log name -> catalogue table.
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    """
    import numpy as np

    nm = sorted(cats)[0]
    if len(cats) > 1:
        res.warnings.append(f"{len(cats)} catalogue files: params.yaml takes {nm}")
    c0 = cats[nm]
    ct, cp = c0["c_t_1"].to_numpy(float), c0["c_p_1"].to_numpy(float)
    combined = {"C_T": {"value": float(np.mean(ct)), "sd": float(np.std(ct, ddof=1)) if len(ct) > 1 else None},
                "C_P_shaft": {"value": float(np.mean(cp)), "sd": float(np.std(cp, ddof=1)) if len(cp) > 1 else None}}
    fa, fq = rho * math.pi * r ** 4, rho * math.pi * r ** 5
    combined["K_T"] = {"value": fa * combined["C_T"]["value"]}
    combined["K_Q"] = {"value": fq * combined["C_P_shaft"]["value"]}
    combined["R_e"] = {"value": r * combined["C_P_shaft"]["value"] / combined["C_T"]["value"]}
    res.results["params_from"] = "catalogue"
    res.results["catalogue_params"] = {"file": nm, "rows": int(len(c0)),
                                       "speed_range_rad_s": [float(c0["speed_rad_s"].min()),
                                                             float(c0["speed_rad_s"].max())]}
    return combined


def _stand_or_catalogue_result(res: StageResult, combined: dict, stand, rho_assumed: bool) -> None:
    """Results and params.yaml (``propeller``, per-motor ``propeller``) from stand or catalogue coefficients."""
    res.results.update({k: combined[k] for k in ("C_T", "C_P", "K_T", "K_Q", "R_e", "C_P_shaft", "K_Q_shaft")
                        if k in combined})
    res.params["propeller"] = _stand_or_catalogue_params(combined, res.results["params_from"], rho_assumed,
                                                         stand, res.results.get("catalogue_params"))
    if stand:
        per = {}
        for mk, m in stand.items():
            how = f"{m['estimator']} over {m['n']} steps at {m['pwm_range_us'][0]:g}-{m['pwm_range_us'][1]:g} us"
            per[mk] = {k: _q(m[k], unit, f"{note}; {how}", assumed=rho_assumed and k.startswith("C_"))
                       for k, unit, note in (("C_T", "1", "T = rho pi r^4 C_T w^2"),
                                             ("C_P", "1", "electrical power V I = rho pi r^5 C_P w^3"),
                                             ("K_T", "N*s^2/rad^2", "T = K_T w^2"))
                       if k in m}
        res.params["motors"] = {mk: {"propeller": v} for mk, v in per.items()}


def _a5_result(res: StageResult, combined: dict, stand, have_a5: bool) -> None:
    """Results and params.yaml (``propeller``, per-motor ``propeller``) from Table A.5's coefficients."""
    import numpy as np

    res.results.update({k: combined[k] for k in ("C_T", "C_P", "K_T", "K_Q", "R_e")})
    how = res.results.get("params_from") or (
        f"Table A.5 {res.results['a5']['coefficients_from']}, {res.results['a5']['outliers']} outlier rule, "
        f"mean over {combined['C_T'].get('n_motors', 1)} motors; stderr = between-motor sd / sqrt(n)")
    p = {"C_T": _q(combined["C_T"], "1", f"T = rho pi r^4 C_T w^2; {how}"),
         "K_T": _q(combined["K_T"], "N*s^2/rad^2", "T = K_T w^2 (thesis prints 'gr*s^2': the unit is N*s^2/rad^2)")}
    if np.isfinite(combined["C_P"]["value"]):
        p["C_P"] = _q(combined["C_P"], "1", f"C_P = V I / (rho pi r^5 w^3), electrical power; {how}")
        p["K_Q"] = _q(combined["K_Q"], "N*m*s^2/rad^2", "Q = K_Q w^2 from electrical power (includes motor/ESC "
                                                       "losses; thesis prints 'gr*m*s^2')")
        p["R_e"] = _q(combined["R_e"], "m", "R_e = r C_P / C_T")
    res.params["propeller"] = p
    if stand:
        shaft = [m["K_Q_shaft_fit"]["slope"] for m in stand.values() if "K_Q_shaft_fit" in m]
        if shaft and res.results.get("params_from") == "thrust_stand":
            f = next(m["K_Q_shaft_fit"] for m in stand.values() if "K_Q_shaft_fit" in m)
            p["K_Q_shaft"] = quantity(round_sig(float(np.mean(shaft))), "N*m*s^2/rad^2", stage=STAGE,
                                      stderr=round_sig(f["slope_stderr"], 3), ci95=round_sig(f["slope_ci95"]),
                                      note="Q = K_Q_shaft w^2 from the torque cell (shaft torque)")
    per = _per_motor_params(res, stand, have_a5)
    if per:
        res.params["motors"] = {mk: {"propeller": v} for mk, v in per.items()}


def _per_motor_params(res: StageResult, stand, have_a5: bool) -> dict:
    """Each motor's C_T, C_P for params.yaml: Table A.5's means, else the stand's fits."""
    import numpy as np

    per = {}
    if have_a5:
        for mk, mm in res.results["a5"]["motor_means"].items():
            per[mk] = {"C_T": quantity(round_sig(mm["C_T"]["mean"]), "1", stage=STAGE,
                                       stderr=round_sig(mm["C_T"]["stderr"], 3) if np.isfinite(mm["C_T"]["stderr"]) else None,
                                       note=f"mean over PWM {', '.join(f'{x:g}' for x in mm['C_T']['pwm_us'])} us"),
                       "C_P": quantity(round_sig(mm["C_P"]["mean"]), "1", stage=STAGE,
                                       stderr=round_sig(mm["C_P"]["stderr"], 3) if np.isfinite(mm["C_P"]["stderr"]) else None,
                                       note=f"mean over PWM {', '.join(f'{x:g}' for x in mm['C_P']['pwm_us'])} us")}
    elif stand:
        for mk, m in stand.items():
            per[mk] = {"C_T": _q(m["C_T"], "1", f"T = K_T w^2 through the origin ({m['K_T_fit']['method']})")}
            if "C_P" in m:
                per[mk]["C_P"] = _q(m["C_P"], "1", f"V I = K_Q w^3 through the origin ({m['K_Q_fit']['method']})")
    return per


def _thesis_checks(res, coef, means, combined, alt, region, excl, incl, rule, src, rho, r):
    """Checks against Table 3.5 and the means of 3.2.8."""
    import numpy as np

    label = f"{src}, {rule}"
    for mk, (tct, tcp) in THESIS_TABLE_3_5.items():
        if mk not in means:
            continue
        for c, tv in (("C_T", tct), ("C_P", tcp)):
            ours = means[mk][c]["mean"]
            res.checks.append(compare(f"Table 3.5 motor {mk} {c} ({label})", ours, tv, "", digits=4,
                                      reason_if_differs=_why_35(mk, c, ours, alt)))
    tab = alt.get("tabulated/list")
    if tab and f"{src}/{rule}" != "tabulated/list":
        for mk, (tct, tcp) in THESIS_TABLE_3_5.items():
            if mk in tab["per_motor"]:
                for c, tv in (("C_T", tct), ("C_P", tcp)):
                    v = tab["per_motor"][mk][c]
                    res.checks.append(compare(f"Table 3.5 motor {mk} {c} (tabulated, thesis exclusions)", v, tv, "",
                                              digits=4, reason_if_differs=_why_35(mk, c, v, alt)))
    ct, cp = combined["C_T"]["value"], combined["C_P"]["value"]
    res.checks.append(compare("3.2.8 C_T mean over the motors", ct, THESIS_MEANS["C_T"], "", digits=4))
    mean_35 = float(np.mean([v[1] for v in THESIS_TABLE_3_5.values()]))
    res.checks.append(compare("3.2.8 C_P mean over the motors", cp, THESIS_MEANS["C_P"], "", digits=4,
                              reason_if_differs=f"the data give {cp:.5f}; the thesis averaged Table 3.5 as printed "
                                                f"({mean_35:.6f} -> 0.0033), whose motor-1 C_P is not reproduced"))
    res.checks.append(compare("3.2.8 C_P mean of Table 3.5 as printed", mean_35, THESIS_MEANS["C_P"], "", digits=4))
    kt, kq = combined["K_T"]["value"], combined["K_Q"]["value"]
    res.checks.append(compare("3.2.8 K_T", kt, THESIS_MEANS["K_T"], "N*s^2/rad^2", rel=0.005 / 1.40,
                              reason_if_differs="from the identified C_T"))
    kq_thesis_cp = rho * math.pi * r ** 5 * THESIS_MEANS["C_P"]
    res.checks.append(compare("3.2.8 K_Q", kq, THESIS_MEANS["K_Q"], "N*m*s^2/rad^2", rel=0.05 / 4.2,
                              reason_if_differs=f"from C_P = {cp:.5f} (data); with the thesis's C_P = 0.0033, "
                                                f"K_Q = {kq_thesis_cp:.4g} matches"))
    res.checks.append(compare("3.2.8 K_Q with the thesis's C_P = 0.0033", kq_thesis_cp, THESIS_MEANS["K_Q"],
                              "N*m*s^2/rad^2", rel=0.05 / 4.2))
    # a unit is not a number: the printed unit goes into the reason, the "thesis" field stays empty
    res.checks.append(Check("3.2.8 unit of K_T and K_Q", ours="N*s^2/rad^2, N*m*s^2/rad^2", thesis=None,
                            status="differs",
                            reason="the thesis prints the units 'gr*s^2' and 'gr*m*s^2', but its numbers "
                                   "(1.40e-5, 4.2e-7) are in N, not grams; thesis erratum E3 (docs/thesis_errata.md)"))
    # the thesis defines R_e (2.9) but prints no value for it: nothing to compare with
    re_printed = 0.127 * THESIS_MEANS["C_P"] / THESIS_MEANS["C_T"]
    res.checks.append(Check("3.2.8 R_e = r C_P / C_T (thesis values)", ours=round_sig(combined["R_e"]["value"], 5)
                            if "R_e" in combined else None, thesis=None, unit="m", status="info",
                            reason=f"the thesis defines R_e = r C_P / C_T (eq. 2.9) but prints no value; from its "
                                   f"printed r = 0.127 m, C_P = 0.0033, C_T = 0.0140 it is {re_printed:.6f} m "
                                   f"(computed here, not printed)"))
    # the tabulated-vs-recomputed flags
    m3 = coef[(coef["motor"] == "3") & (coef["pwm_us"] == 1650)]
    if len(m3):
        row = m3.iloc[0]
        k_printed = row.omega_rad_s
        volt = row.voltage_V
        # the RPM/V that the tabulated C_T implies (same T and V)
        w_impl = math.sqrt(row.thrust_N / (rho * math.pi * r ** 4 * row.c_t_tabulated))
        res.checks.append(Check("Table A.5 motor 3 at 1650 us: C_T tabulated vs recomputed", ours=round_sig(row.c_t_recomputed, 4),
                                thesis=row.c_t_tabulated, status="differs" if row.c_t_flag else "matches",
                                reason=f"its RPM/V is an outlier (the motor-3 line gives 513.5 rpm/V, Table A.5's own "
                                       f"relative-error column 0.98 %); the tabulated C_T implies a rotor speed of "
                                       f"{w_impl / RPM:.0f} rpm ({w_impl / RPM / volt:.1f} rpm/V) instead of RPM/V x V = "
                                       f"{k_printed / RPM:.0f} rpm: the "
                                       f"thesis used the measured RPM; thesis erratum E2 (docs/thesis_errata.md)"))
    others = coef[(coef["c_t_flag"] | coef["c_p_flag"]) & ~((coef["motor"] == "3") & (coef["pwm_us"] == 1650))]
    res.checks.append(Check("Table A.5 other coefficients agree with the raw columns within rounding",
                            ours=int(len(others)), thesis=None, unit="points flagged",
                            status="info" if len(others) == 0 else "warning",
                            reason="a count of the Table A.5 rows whose printed C_T or C_P differs from the one "
                                   "recomputed from the same row's raw columns by more than the rounding (the "
                                   "thesis prints no such count): " +
                                   ("; ".join(f"motor {o.motor} {o.pwm_us:g} us" for o in others.itertuples())
                                    or "none")))


def _why_35(mk, c, ours, alt) -> str:
    """Why a Table 3.5 entry is not reproduced."""
    if mk == "1" and c == "C_P":
        return (f"Table A.5 averaged over 1350-1650 us gives {ours:.5f}; Table 3.5's 0.0033 is not reproduced; "
                f"thesis erratum E2 (docs/thesis_errata.md)")
    if mk == "3" and c == "C_T":
        return (f"with the thesis's exclusions the tabulated values average to "
                f"{alt['tabulated/list']['per_motor'][mk][c]:.6f} and the recomputed ones to "
                f"{alt['recomputed/list']['per_motor'][mk][c]:.6f}: both just below the 0.01345 rounding boundary; "
                f"the thesis rounded from unrounded data")
    if abs(ours * 1e4 - round(ours * 1e4 - 0.5) - 0.5) < 0.02:
        return (f"{ours:.6f} sits on the rounding boundary of the printed digit; the thesis rounded from unrounded data "
                f"(tabulated {alt['tabulated/list']['per_motor'][mk][c]:.6f}, recomputed "
                f"{alt['recomputed/list']['per_motor'][mk][c]:.6f} with the thesis's exclusions)")
    return "averaging choice differs from the thesis's"
