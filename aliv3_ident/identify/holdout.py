"""Stage ``holdout``: the actuator model judged on bench data it was not fitted on; feasibility.

Every criterion compares a measurement with a prediction; no printed thesis number is an input.
``results["holdout"]["criteria"][name]`` is ``{value, limit, pass, unit, why}`` (``pass`` is None,
with the reason in ``why``, when the data cannot decide); the other keys of ``results["holdout"]``
hold the per-point details.  Relative errors are fractions (unit ``1``).

Criteria
--------
thrust_to_weight
    Sum over the rotors of each motor's thrust measured at its highest measured PWM (Table A.5 or
    thrust-stand steps) over m g; >= ``thrust_to_weight_min``.
hover_pwm_in_measured_range
    Each motor's hover PWM (hover stage) inside the PWM range its RPM/V line was fitted on, and the
    thrust measured at the top of that motor's measured range exceeds the hover thrust m g / n by at
    least ``control_margin_min`` of it; value = the smallest margin.
rpm_per_volt_loo
    Leave-one-out of each motor's RPM/V line over its fit range: relative RMS of (line without the
    point - measured) / measured at the left-out PWM.
speed_other_logs
    The RPM/V line times a known voltage against the speeds of the other logs (here Table A.6, whose
    RPM and RPM/V columns give the voltage; logs with a ``voltage`` entry in bench.yaml).  Logs
    without a known voltage are listed with the reason they are left out.
thrust_K_T
    K_T w^2 (w = measured RPM/V x measured V) against the measured thrusts at the PWMs the
    propellers stage did not average into C_T.
electrical_power_K_Q / torque_K_Q
    K_Q w^3 against V I (the thesis's electrical convention) at the PWMs not averaged into C_P; and
    K_Q_shaft w^2 against a torque column when a thrust stand has one.
endurance
    Capacity / the model's current (K_Q w^3 / V per motor) at the endurance log's PWM vs its voltage
    knee; counted (:mod:`aliv3_ident.identify.holdout_limits`).

Limits (``settings.holdout``; defaults and their basis)
-------------------------------------------------------
thrust_to_weight_min : 1.3
    Common multirotor sizing floor (hover at <= 77 % of full thrust leaves room to climb and tilt).
control_margin_min : 0.2
    Thrust above hover at the top of the measured range, as a fraction of the hover thrust: 20 % is
    what the attitude controller needs for differential thrust when hovering.
k_sigma : 3
    Coverage factor: an error limit is ``k_sigma`` x the RMS standard uncertainty that the
    measurement resolution alone gives the compared quantity (with the leave-one-out leverage
    1 / (1 - h_ii) for the lines).  A model error above it is larger than what the bench can resolve.
speed_resolution_rpm : 1.0
    Rotor speeds were read on an optical tachometer and printed to 1 rpm (Tables A.2-A.4, A.6).
speed_accuracy_rel : 0.0005
    A handheld optical tachometer's accuracy, +-(0.05 % + 1 digit) (the digit is the resolution).
voltage_resolution_V : 0.01, current_resolution_A : 0.01, thrust_resolution_N : 0.00980665 (1 g)
    The printed digits of Table A.5 (V and A to 0.01, thrust to 1 g).
rpm_per_volt_step_rpm_V : inferred
    The print step of the RPM/V columns (0.1 rpm/V in A.5, 1 rpm/V in A.6), inferred from the values.
pwm_resolution_us : bench.yaml actuator.quantization (1 us)
    The command is an integer number of microseconds.
basis : model
    ``model`` (default): per motor, a stated model tolerance plus ``k_sigma`` x the resolution
    uncertainty of that motor's points (:mod:`aliv3_ident.identify.holdout_limits`, tolerances
    ``rpm_per_volt_tol_rel``, ``thrust_tol_rel``, ``power_tol_rel``, ``endurance_tol_rel``).
    ``fit``: the limit of a held-out error is the larger of the resolution limit and
    ``k_sigma`` x the RMS error of the same sub-model on the points it was fitted on: a sub-model
    passes when it predicts unseen bench points about as well as its own residual scatter says
    (bench repeatability and model error included), and fails when held-out points are predicted
    much worse than the fit suggests (a wrong regime, an overfitted line, a mislabelled log).  The
    resolution-only limit is kept in ``resolution_limit`` for comparison: every real bench scatters
    more than its resolution, so it judges the instrument, not the model.
    ``resolution``: the resolution limit alone.  ``repeatability`` adds, in quadrature, the relative scatter of RPM/V measured at one fixed PWM
    (the ``bec`` log, Table A.6: sd / mean of each RPM/V column; times 2 for thrust, 3 for power):
    the limit then says whether the model predicts to within what the bench itself repeats.

A resolution step q counts as a uniform error (q / sqrt(12)), an accuracy +-a as a / sqrt(3);
thrust-stand steps use their own scatter, std / sqrt(n).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import StageInput, StageResult
from aliv3_ident.identify import holdout_limits
from aliv3_ident.identify.figures_holdout import fig_prediction_vs_fit
from aliv3_ident.identify.holdout_points import (RPM, _SQ12, _first, _mk, _ok, loo_line, measured_points, print_step,
                                                 rel_rms, repeatability, top_thrusts)
from aliv3_ident.ingest.bench_values import bench_value

STAGE = "holdout"
GRAM_N = 9.80665e-3                 # N per gram-force

DEFAULTS = {
    "thrust_to_weight_min": 1.3,
    "control_margin_min": 0.2,
    "k_sigma": 3.0,
    "speed_resolution_rpm": 1.0,
    "speed_accuracy_rel": 0.0005,
    "voltage_resolution_V": 0.01,
    "current_resolution_A": 0.01,
    "thrust_resolution_N": GRAM_N,
    "rpm_per_volt_step_rpm_V": None,     # None: inferred from the printed values
    "pwm_resolution_us": None,           # None: bench.yaml actuator.quantization, else 1 us
    "basis": "model",                    # or "fit", "resolution", "repeatability" (see the module docstring)
    **holdout_limits.DEFAULTS,           # stated model tolerances [1] of the basis "model"
}


# ------------------------------------------------------------------------------------ helpers
def _settings(inp: StageInput) -> dict:
    """``settings.holdout`` (also accepts a nested ``holdout:`` block) merged over DEFAULTS."""
    raw = dict(inp.settings or {})
    raw.update(raw.pop("holdout", None) or {})
    out = dict(DEFAULTS)
    for k, v in raw.items():
        if k not in DEFAULTS:
            continue
        if v is None:
            continue
        if k == "basis":
            if v not in ("model", "fit", "resolution", "repeatability"):
                raise InputError(f"'{v}' is not model, fit, resolution or repeatability", file="bench.yaml",
                                 column="settings.holdout.basis")
            out[k] = v
            continue
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            raise InputError(f"'{v}' is not a number", file="bench.yaml", column=f"settings.holdout.{k}") from None
    if out["pwm_resolution_us"] is None:
        out["pwm_resolution_us"] = bench_value(inp.bench, "actuator.quantization", "us", 1.0) or 1.0
    return out


def _crit(value, limit, passed, unit, why, **extra) -> dict:
    def f(v):
        return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)
    return {"value": f(value), "limit": f(limit), "pass": passed, "unit": unit, "why": why, **extra}


# ----------------------------------------------------------------------------------- stage
@dataclass
class _Ctx:
    """What the criteria of :func:`identify_holdout` share.

    Attributes
    ----------
    s : dict
        The merged settings (:func:`_settings`).
    k : float
        Coverage factor ``k_sigma`` [1].
    basis : str
        What a limit is made of, for the reasons.
    r2 : float
        Squared relative repeatability of RPM/V [1] (0 unless ``basis`` is repeatability).
    missing : dict
        Upstream stage -> why it is not available.
    pts : pandas.DataFrame or None
        The measured points (:func:`measured_points`).
    lines : dict
        Motor -> RPM/V line of the motors stage.
    crit : dict
        Criterion name -> :func:`_crit` entry (filled by the steps).
    """

    s: dict
    k: float
    basis: str
    r2: float
    missing: dict
    pts: object
    lines: dict
    crit: dict = field(default_factory=dict)


def identify_holdout(inp: StageInput) -> StageResult:
    """Stage ``holdout``: feasibility and held-out prediction errors of the identified model.

    Parameters
    ----------
    inp : StageInput
        Tables of kinds pwm_rpm, time_rpm, battery_vs_supply, bec, endurance, pwm_rpm_per_volt,
        thrust_stand; upstream ``motors``, ``propellers``, ``hover`` (each may be missing or skipped);
        ``settings`` = bench.yaml ``settings.holdout`` (see the module docstring).

    Returns
    -------
    StageResult
        ``results["holdout"]`` with ``criteria`` and details; figure ``prediction_vs_fit``.
    """
    s = _settings(inp)
    res = StageResult()
    mot, prop, hov = (inp.upstream.get(n) for n in ("motors", "propellers", "hover"))
    missing = {n: ("missing" if r is None else f"skipped: {r.skipped}") for n, r in
               (("motors", mot), ("propellers", prop), ("hover", hov)) if not _ok(r)}
    det = {"upstream_unavailable": missing}
    pts, src = measured_points(inp, s)
    det["measured_source"] = src
    det["repeatability"] = rep_ = repeatability(inp)
    r_rel = rep_.get("rpm_per_v_rel_sd") if s["basis"] == "repeatability" else None
    if s["basis"] == "repeatability" and r_rel is None:
        res.warnings.append("settings.holdout.basis is repeatability but no bec log gives RPM/V at a fixed PWM; "
                            "the limits use the resolution only")
    basis = "the RMS resolution uncertainty" + (f" and the bench's repeatability ({100 * r_rel:.2f} % RPM/V sd "
                                                 f"at fixed PWM)" if r_rel else "")
    lines = ((mot.results.get("rpm_per_volt") or {}).get("lines") or {}) if _ok(mot) else {}
    c = _Ctx(s=s, k=s["k_sigma"], basis=basis, r2=(r_rel or 0.0) ** 2, missing=missing, pts=pts, lines=lines)
    out = {"criteria": c.crit, "settings": {kk: v for kk, v in s.items() if not kk.startswith("_")}}
    m = bench_value(inp.bench, "vehicle.mass", "kg")
    g = bench_value(inp.bench, "conditions.gravity", "m/s^2", 9.81)
    n_rot = len((inp.bench.get("vehicle") or {}).get("rotors") or {}) or 4
    if _ok(hov) and hov.results.get("rotors"):
        n_rot = int(hov.results["rotors"])
    det["mass_kg"], det["gravity_m_s2"], det["rotors"] = m, g, n_rot
    tops = top_thrusts(pts) if pts is not None else {}
    det["top_thrust"] = tops
    _thrust_to_weight(c, tops, m, g, n_rot)
    _hover_in_measured_range(c, tops, m, g, n_rot, (hov.results.get("motors") or {}) if _ok(hov) else {})
    loo_rows = _rpm_per_volt_loo(c)
    det["rpm_per_volt_loo_points"] = loo_rows
    _speed_other_logs(inp, c, det)
    _coefficient_criteria(c, det, prop)
    _endurance(inp, c, mot, hov, prop, n_rot)
    if s["basis"] == "fit":
        _fit_basis(c.crit, c.k)
    elif s["basis"] == "model":
        holdout_limits.model_basis(c.crit, det, s)
    out.update(det)
    res.results["holdout"] = out
    if missing:
        res.warnings.append("upstream not available: " + "; ".join(f"{k_}: {v}" for k_, v in missing.items())
                            + " (their criteria are reported with pass None)")
    failed = [n for n, cr in c.crit.items() if cr["pass"] is False]
    if failed:
        res.warnings.append("holdout criteria failed: " + ", ".join(failed))
    res.figures["prediction_vs_fit"] = fig_prediction_vs_fit(c.crit, loo_rows)
    return res


# a. feasibility ----------------------------------------------------------------------------
def _thrust_to_weight(c: _Ctx, tops: dict, m, g: float, n_rot: int) -> None:
    """``thrust_to_weight``: the motors' thrust [N] at their highest measured PWM over m g [N]."""
    import numpy as np

    lim = c.s["thrust_to_weight_min"]
    why_tw = (f"sum over the {n_rot} rotors of each motor's thrust measured at its highest measured PWM, over m g; "
              f"the limit {lim:g} is the usual multirotor sizing floor (settings.holdout.thrust_to_weight_min)")
    if not tops or m is None:
        c.crit["thrust_to_weight"] = _crit(None, lim, None, "1", why_tw + ". Not evaluated: " +
                                           ("no measured thrust (no pwm_rpm_per_volt or thrust_stand log)" if not tops
                                            else "no vehicle.mass in bench.yaml"))
        return
    T = [v["thrust_N"] for v in tops.values()]
    total = sum(T) if len(T) >= n_rot else n_rot * float(np.mean(T))
    tw = total / (m * g)
    note = "" if len(T) >= n_rot else f" ({len(T)} motor(s) measured: {n_rot} x their mean)"
    c.crit["thrust_to_weight"] = _crit(tw, lim, bool(tw >= lim), "1", why_tw + note,
                                       thrust_total_N=total, weight_N=m * g)


def _hover_in_measured_range(c: _Ctx, tops: dict, m, g: float, n_rot: int, hmot: dict) -> None:
    """``hover_pwm_in_measured_range``: each hover PWM [us] inside its motor's measured range, and the
    thrust margin [1] at the top of that range over the hover thrust m g / n."""
    lim_m = c.s["control_margin_min"]
    why_h = (f"every motor's hover PWM must lie inside the PWM range its RPM/V line was fitted on (no extrapolation) "
             f"and the thrust measured at the top of its measured range must exceed the hover thrust m g / n by at "
             f"least {lim_m:g} of it (settings.holdout.control_margin_min: room for differential thrust at hover); "
             f"value = the smallest margin")
    lines, missing = c.lines, c.missing
    if not tops or m is None or not hmot or not lines:
        why = []
        if not hmot:
            why.append(f"no hover PWM (hover {missing.get('hover', 'has no motors')})")
        if not lines:
            why.append(f"no RPM/V lines (motors {missing.get('motors', 'has no lines')})")
        if not tops or m is None:
            why.append("no measured thrust or no vehicle.mass")
        c.crit["hover_pwm_in_measured_range"] = _crit(None, lim_m, None, "1", why_h + ". Not evaluated: " + "; ".join(why))
        return
    T_h = m * g / n_rot
    per, allin = {}, True
    for mk, hm in sorted(hmot.items()):
        pwm_h = float(hm["hover_pwm_us"])
        fit = lines.get(mk)
        rng = None
        if fit is not None:
            xs = fit.get("pwm_us") or fit.get("fit_range_us")
            rng = [float(min(xs)), float(max(xs))]
        inside = rng is not None and rng[0] <= pwm_h <= rng[1]
        top = tops.get(mk)
        margin = (top["thrust_N"] - T_h) / T_h if top else math.nan
        if top:
            inside = inside and top["pwm_range_us"][0] <= pwm_h <= top["pwm_range_us"][1]
        allin &= bool(inside)
        per[mk] = {"hover_pwm_us": pwm_h, "line_pwm_range_us": rng, "inside": bool(inside),
                   "thrust_at_top_N": top["thrust_N"] if top else None, "margin": margin}
    margins = [p["margin"] for p in per.values() if math.isfinite(p["margin"])]
    vmin = min(margins) if margins else math.nan
    ok = bool(allin and margins and len(margins) == len(per) and vmin >= lim_m)
    c.crit["hover_pwm_in_measured_range"] = _crit(
        vmin, lim_m, ok, "1", why_h + f"; hover thrust {T_h:.3f} N per rotor" +
        ("" if allin else "; a hover PWM lies outside its measured range"), motors=per)


# b1. leave-one-out on the RPM/V lines ----------------------------------------------------------
def _rpm_per_volt_loo(c: _Ctx) -> list:
    """``rpm_per_volt_loo``: each motor's RPM/V line refitted without a point predicts it.

    Returns
    -------
    list
        One row per point: measured, fitted and left-out RPM/V [rad/s/V], leverage [1], uncertainty.
    """
    import numpy as np

    s, k, pts, lines, missing = c.s, c.k, c.pts, c.lines, c.missing
    loo_rows = []
    why_loo = (f"leave-one-out of each motor's RPM/V line over its fit range: the line refitted without a point "
               f"predicts it; limit = {k:g} x {c.basis} of RPM/V (tachometer "
               f"{s['speed_resolution_rpm']:g} rpm and +-{100 * s['speed_accuracy_rel']:g} %, voltage "
               f"{s['voltage_resolution_V']:g} V, printed step {s.get('_rpmv_step_a5_rpm_V', 0):g} rpm/V, PWM "
               f"{s['pwm_resolution_us']:g} us) with the leave-one-out leverage")
    if not lines or pts is None or not np.isfinite(pts.get("rpm_per_v_rad_s_V", np.nan)).any():
        c.crit["rpm_per_volt_loo"] = _crit(None, None, None, "1", why_loo + ". Not evaluated: " +
                                           ("no RPM/V lines (motors " + missing.get("motors", "has none") + ")"
                                            if not lines else "no measured RPM/V"))
        return loo_rows
    u2_loo, lev = [], []
    for mk, fit in sorted(lines.items()):
        d = pts[pts["motor"] == mk]
        rng = fit.get("fit_range_us") or [-math.inf, math.inf]
        x, y = d["pwm_us"].to_numpy(float), d["rpm_per_v_rad_s_V"].to_numpy(float)
        sel = np.isfinite(x) & np.isfinite(y) & (x >= rng[0]) & (x <= rng[1])
        if sel.sum() < 3:
            continue
        L = loo_line(x[sel], y[sel])
        u = np.hypot(d["u_rpm_per_v"].to_numpy(float)[sel], abs(L["slope"]) * s["pwm_resolution_us"] / _SQ12)
        for xi, yi, fi, li, hi, ui, ln in zip(x[sel], y[sel], L["fit"], L["loo"], L["leverage"], u,
                                              d["line"].to_numpy()[sel]):
            loo_rows.append({"motor": mk, "pwm_us": float(xi), "measured": float(yi), "fit": float(fi),
                             "loo": float(li), "leverage": float(hi), "u": float(ui), "line": int(ln)})
            u2_loo.append((ui / yi) ** 2 / (1 - hi))
            lev.append(hi)
    if loo_rows:
        meas = [r["measured"] for r in loo_rows]
        e_loo = rel_rms([r["loo"] for r in loo_rows], meas)
        e_fit = rel_rms([r["fit"] for r in loo_rows], meas)
        lim_l = k * math.sqrt(float(np.mean(u2_loo)) + c.r2 * float(np.mean(1 / (1 - np.array(lev)))))
        c.crit["rpm_per_volt_loo"] = _crit(e_loo, lim_l, bool(e_loo <= lim_l), "1", why_loo,
                                           fit_error=e_fit, n_points=len(loo_rows),
                                           resolution_rms=math.sqrt(float(np.mean(u2_loo))))
    else:
        c.crit["rpm_per_volt_loo"] = _crit(None, None, None, "1", why_loo + ". Not evaluated: no motor has 3 "
                                           "measured points inside its fit range")
    return loo_rows


# b2. line x voltage vs the speeds of other logs ----------------------------------------------
def _speed_other_logs(inp: StageInput, c: _Ctx, det: dict) -> None:
    """``speed_other_logs``: the RPM/V line times a known voltage against the other logs' speeds."""
    import numpy as np

    s, k, lines = c.s, c.k, c.lines
    other, skipped_logs, u2_other = [], {}, []
    for nm in sorted(inp.tables):
        spec = inp.logs.get(nm)
        if spec is None or spec.kind not in ("pwm_rpm", "time_rpm", "battery_vs_supply", "bec"):
            continue
        df, meta = inp.tables[nm], spec.meta
        vdoc = bench_value({"v": meta["voltage"]}, "v", "V") if "voltage" in meta else None
        mk_log = _mk(meta["motor"]) if "motor" in meta else None
        if not lines:
            skipped_logs[nm] = "no RPM/V lines"
            continue
        if spec.kind == "bec":
            why = _bec_points(nm, df, meta, mk_log, s, lines, other, u2_other)
            if why:
                skipped_logs[nm] = why
            continue
        if vdoc is None:
            what = {"pwm_rpm": "Table A.2 has no voltage column",
                    "time_rpm": "the Time-RPM log has no voltage column (the battery sags during it)",
                    "battery_vs_supply": "the supply's and the battery's voltages are not recorded"}[spec.kind]
            skipped_logs[nm] = (f"{what} and its bench.yaml entry gives no 'voltage'; a voltage fitted to the "
                                f"speeds would not be held out")
            continue
        _constant_voltage_points(nm, df, spec, meta, mk_log, vdoc, s, lines, other, u2_other)
    _stand_log_points(inp.upstream.get("motors"), s, lines, other, u2_other, skipped_logs)
    why_o = (f"the RPM/V line times a known voltage against the measured speeds of the logs the line was not fitted "
             f"on; limit = {k:g} x {c.basis} of the ratio (printed RPM/V step, tachometer "
             f"{s['speed_resolution_rpm']:g} rpm, voltage {s['voltage_resolution_V']:g} V, PWM {s['pwm_resolution_us']:g} us)")
    det["speed_other_logs_points"] = other
    det["speed_other_logs_left_out"] = skipped_logs
    if other:
        e = rel_rms([r["predicted_rad_s"] for r in other], [r["measured_rad_s"] for r in other])
        lim_o = k * math.sqrt(float(np.mean(u2_other)) + c.r2)
        fit_e = c.crit.get("rpm_per_volt_loo", {}).get("fit_error")
        c.crit["speed_other_logs"] = _crit(e, lim_o, bool(e <= lim_o), "1", why_o +
                                           (f"; left out: {', '.join(sorted(skipped_logs))}" if skipped_logs else ""),
                                           fit_error=fit_e, n_points=len(other),
                                           logs=sorted({r["log"] for r in other}))
    else:
        reason = "; ".join(f"{nm}: {r}" for nm, r in skipped_logs.items()) or "no other speed log"
        if not lines:
            reason = "no RPM/V lines (motors " + c.missing.get("motors", "has none") + ")"
        c.crit["speed_other_logs"] = _crit(None, None, None, "1", why_o + ". Not evaluated: " + reason)


def _stand_log_points(mot, s: dict, lines: dict, other: list, u2_other: list, skipped_logs: dict) -> None:
    """Each thrust-stand log's steps against the RPM/V line of another log of the same motor.

    The motors stage keeps each stand log's own line (``lines.<motor>.per_log``) and every averaged step
    (its ``stand_steps`` table: log, motor, PWM [us], speed [rad/s], voltage [V]); a log's speeds are
    predicted by the other log's line times the step's own measured voltage, inside that line's fit
    range. Points and squared relative uncertainties go into ``other`` and ``u2_other``.
    """
    steps = (getattr(mot, "tables", None) or {}).get("stand_steps") if _ok(mot) else None
    if steps is None or not len(steps) or not {"log", "motor", "pwm_us", "speed_rad_s", "voltage_V"} <= set(steps):
        return
    for mk, fit in sorted(lines.items()):
        per = fit.get("per_log") or {}
        for lg in sorted(per):
            for ref in sorted(o for o in per if o != lg):
                line = per[ref]
                rng = line.get("fit_range_us") or [-math.inf, math.inf]
                d = steps[(steps["log"].astype(str) == lg) & (steps["motor"].astype(str) == str(mk))]
                if "used" in d:
                    d = d[d["used"].astype(bool)]
                d = d[(d["pwm_us"] >= rng[0]) & (d["pwm_us"] <= rng[1]) & (d["speed_rad_s"] > 0)]
                if not len(d):
                    skipped_logs[f"{lg} (by {ref}'s line)"] = "no step inside the other log's fit range"
                    continue
                for pi, wi, vi in zip(d["pwm_us"].to_numpy(float), d["speed_rad_s"].to_numpy(float),
                                      d["voltage_V"].to_numpy(float)):
                    u_w = math.hypot(s["speed_resolution_rpm"] * RPM / _SQ12, s["speed_accuracy_rel"] * wi / math.sqrt(3))
                    u2_other.append((u_w / wi) ** 2 + (s["voltage_resolution_V"] / _SQ12 / vi) ** 2)
                    other.append({"log": lg, "column": "speed_rad_s", "pwm_us": float(pi), "motor": str(mk),
                                  "voltage_V": float(vi), "voltage_from": f"the step's measured voltage ({lg})",
                                  "line_from": ref, "measured_rad_s": float(wi),
                                  "predicted_rad_s": float((line["slope"] * pi + line["intercept"]) * vi),
                                  "u_rel": math.sqrt(u2_other[-1])})


def _bec_points(nm: str, df, meta: dict, mk_log, s: dict, lines: dict, other: list, u2_other: list):
    """A bec log (Table A.6): its speeds [rad/s] over its RPM/V give the voltage [V] of each row;
    points into ``other`` and their squared relative uncertainties into ``u2_other``.

    Returns
    -------
    str or None
        Why the log is left out, or None.
    """
    import numpy as np

    pwm = meta.get("pwm_us")
    fit = lines.get(mk_log) if mk_log else None
    if pwm is None or fit is None:
        return ("its bench.yaml entry gives no pwm_us" if pwm is None else
                f"no RPM/V line for its motor ({mk_log or 'bench.yaml gives none'})")
    pwm = float(pwm)
    rng = fit.get("fit_range_us") or [-math.inf, math.inf]
    if not rng[0] <= pwm <= rng[1]:
        return f"pwm_us {pwm:g} is outside motor {mk_log}'s fit range"
    kline = fit["slope"] * pwm + fit["intercept"]
    q = s["rpm_per_volt_step_rpm_V"] or None
    for tag in ("with_bec", "without_bec"):
        wc, kc = f"speed_{tag}_rad_s", f"rpm_per_v_{tag}_rad_s_V"
        if wc not in df or kc not in df:
            continue
        w, kk = df[wc].to_numpy(float), df[kc].to_numpy(float)
        qk = q or print_step(kk / RPM) or 0.0
        ok = np.isfinite(w) & np.isfinite(kk) & (kk > 0)
        V = w / kk
        for ti, wi, Vi, ki, ln in zip(df["time_s"].to_numpy(float)[ok], w[ok], V[ok], kk[ok], df.index[ok]):
            # pred/meas = line RPM/V / measured RPM/V: the printed RPM/V step dominates
            u_rel = math.hypot(qk * RPM / _SQ12 / ki, fit["slope"] * s["pwm_resolution_us"] / _SQ12 / kline)
            other.append({"log": nm, "column": wc, "time_s": float(ti), "pwm_us": pwm, "motor": mk_log,
                          "voltage_V": float(Vi), "voltage_from": "speed / (RPM/V) of the same row",
                          "measured_rad_s": float(wi), "predicted_rad_s": float(kline * Vi), "line": int(ln),
                          "u_rel": u_rel})
            u2_other.append(u_rel ** 2)
    return None


def _constant_voltage_points(nm: str, df, spec, meta: dict, mk_log, vdoc: float, s: dict, lines: dict, other: list,
                             u2_other: list) -> None:
    """A log with a documented constant voltage ``vdoc`` [V]: every speed column's points inside its
    motor's fit range into ``other``, their squared relative uncertainties into ``u2_other``."""
    import numpy as np

    cols = [c for c in df.columns if c.startswith("speed") and c.endswith("_rad_s")]
    for c in cols:
        if spec.kind == "pwm_rpm":
            mk_c = c[len("speed_motor_"):-len("_rad_s")]
            pw = df["pwm_us"].to_numpy(float)
        else:
            mk_c = mk_log
            pwm = meta.get("pwm_us")
            mm = re.match(r"^speed_(\d+)us", c)
            pwm = float(mm.group(1)) if mm else pwm
            if pwm is None:
                continue
            pw = np.full(len(df), float(pwm))
        fit = lines.get(mk_c)
        if fit is None:
            continue
        rng = fit.get("fit_range_us") or [-math.inf, math.inf]
        w = df[c].to_numpy(float)
        ok = np.isfinite(w) & (pw >= rng[0]) & (pw <= rng[1])
        for pi, wi, ln in zip(pw[ok], w[ok], df.index[ok]):
            kl = fit["slope"] * pi + fit["intercept"]
            u_w = math.hypot(s["speed_resolution_rpm"] * RPM / _SQ12, s["speed_accuracy_rel"] * wi / math.sqrt(3))
            u2_other.append((u_w / wi) ** 2 + (s["voltage_resolution_V"] / _SQ12 / vdoc) ** 2)
            other.append({"log": nm, "column": c, "pwm_us": float(pi), "motor": mk_c, "voltage_V": vdoc,
                          "voltage_from": "bench.yaml log entry 'voltage'", "measured_rad_s": float(wi),
                          "predicted_rad_s": float(kl * vdoc), "line": int(ln), "u_rel": math.sqrt(u2_other[-1])})


# b3. K_T w^2 vs thrust, K_Q w^3 vs V I, K_Q_shaft w^2 vs torque --------------------------------
def _coefficient_criteria(c: _Ctx, det: dict, prop) -> None:
    """``thrust_K_T``, ``electrical_power_K_Q`` and ``torque_K_Q`` from the propellers stage's coefficients."""
    s, k = c.s, c.k
    prop_res = prop.results if _ok(prop) else {}
    used_ct, used_cp = {}, {}
    for mk, mm_ in ((prop_res.get("a5") or {}).get("motor_means") or {}).items():
        used_ct[mk] = set(float(p) for p in (mm_.get("C_T") or {}).get("pwm_us", []))
        used_cp[mk] = set(float(p) for p in (mm_.get("C_P") or {}).get("pwm_us", []))
    # points the propellers stage excluded as outliers (settings.propellers.exclude_us) are neither fitted nor predicted: they are reported apart, with their errors
    flagged = {}
    for mk, pw in ((prop_res.get("a5") or {}).get("exclude_us") or {}).items():
        flagged.setdefault(str(mk), set()).update(float(x) for x in pw)
    kt = (prop_res.get("K_T") or {}).get("value")
    kq = (prop_res.get("K_Q") or {}).get("value")
    why_t = (f"K_T w^2, w = measured RPM/V x measured V, against the thrusts measured at the PWMs the propellers stage "
             f"did not average into C_T; limit = {k:g} x {c.basis} (thrust "
             f"{s['thrust_resolution_N'] / GRAM_N:g} g, twice the relative uncertainty of w)")
    det["thrust_K_T_points"] = _coeff_test(c, "thrust_K_T", kt, used_ct, flagged,
                                           lambda d: d["thrust_N"].to_numpy(float), 2,
                                           why_t, lambda d, i: d["u_thrust"].iloc[i])
    why_q = (f"K_Q w^3 against the electrical power V I (the convention K_Q was identified in) at the PWMs not "
             f"averaged into C_P; limit = {k:g} x {c.basis} (V {s['voltage_resolution_V']:g} V, "
             f"I {s['current_resolution_A']:g} A, three times the relative uncertainty of w)")

    def p_unc(d, i):
        V, I = d["voltage_V"].iloc[i], d["current_A"].iloc[i]
        return math.hypot(V * d["u_current"].iloc[i], I * d["u_voltage"].iloc[i])

    det["electrical_power_K_Q_points"] = _coeff_test(
        c, "electrical_power_K_Q", kq, used_cp, flagged, lambda d: (d["voltage_V"] * d["current_A"]).to_numpy(float),
        3, why_q, p_unc)
    _torque_K_Q(c, prop)


def _coeff_test(c: _Ctx, name: str, coef, used: dict, flagged: dict, qty, power: int, why: str, unit_pred) -> list:
    """One coefficient criterion: ``coef`` w^power against the measured quantity ``qty(pts)`` at the
    points the propellers stage did not use (``used``: motor -> PWMs [us]; ``flagged``: excluded).

    Returns
    -------
    list
        One row per point: measured and predicted (the quantity's SI unit), held out, flagged, u_rel [1].
    """
    import numpy as np

    pts, k = c.pts, c.k
    need = {"rpm_per_v_rad_s_V", "voltage_V", "u_rpm_per_v", "u_voltage"}
    if coef is None or pts is None or not need <= set(pts.columns):
        c.crit[name] = _crit(None, None, None, "1", why + ". Not evaluated: " +
                             ("no coefficient (propellers " + c.missing.get("propellers", "has none") + ")"
                              if coef is None else "no measured points"))
        return []
    w = pts["rpm_per_v_rad_s_V"].to_numpy(float) * pts["voltage_V"].to_numpy(float)
    meas = qty(pts)
    u_w_rel = np.hypot(pts["u_rpm_per_v"].to_numpy(float) / pts["rpm_per_v_rad_s_V"].to_numpy(float),
                       pts["u_voltage"].to_numpy(float) / pts["voltage_V"].to_numpy(float))
    pred = coef * w ** power
    ok = np.isfinite(pred) & np.isfinite(meas) & (meas > 0)
    rows, u2h, u2f = [], [], []
    for i in np.flatnonzero(ok):
        mk, p = pts["motor"].iloc[i], float(pts["pwm_us"].iloc[i])
        held = not used or p not in used.get(mk, set())
        is_flagged = p in flagged.get(mk, set())
        u_rel = math.hypot(power * u_w_rel[i], float(unit_pred(pts, i)) / meas[i])
        rows.append({"motor": mk, "pwm_us": p, "measured": float(meas[i]), "predicted": float(pred[i]),
                     "held_out": bool(held and not is_flagged), "flagged": bool(is_flagged), "u_rel": u_rel,
                     "line": int(pts["line"].iloc[i])})
        if not is_flagged:
            (u2h if held else u2f).append(u_rel ** 2)
    held = [r for r in rows if r["held_out"]]
    fitr = [r for r in rows if not r["held_out"] and not r["flagged"]]
    e_f = rel_rms([r["predicted"] for r in fitr], [r["measured"] for r in fitr]) if fitr else None
    if not used:
        c.crit[name] = _crit(None, None, None, "1", why + ". Not evaluated: the propellers stage does not say which "
                             "points it averaged, so none is known to be held out", fit_error=e_f)
    elif not held:
        c.crit[name] = _crit(None, None, None, "1", why + ". Not evaluated: every measured point was used in the fit",
                             fit_error=e_f)
    else:
        e_h = rel_rms([r["predicted"] for r in held], [r["measured"] for r in held])
        lim_c = k * math.sqrt(float(np.mean(u2h)) + power ** 2 * c.r2)
        c.crit[name] = _crit(e_h, lim_c, bool(e_h <= lim_c), "1", why, fit_error=e_f, n_points=len(held),
                             n_fit_points=len(fitr))
    return rows


def _torque_K_Q(c: _Ctx, prop) -> None:
    """``torque_K_Q`` (information): K_Q_shaft w^2 against a thrust stand's torque column [N m]."""
    import numpy as np

    pts = c.pts
    # shaft torque: only a thrust stand with a torque cell has one
    why_s = "K_Q_shaft w^2 against a measured shaft torque (thrust stand with a torque cell)"
    has_torque = (pts is not None and {"torque_N_m", "rpm_per_v_rad_s_V", "voltage_V"} <= set(pts.columns)
                  and bool(np.isfinite(pts["torque_N_m"].to_numpy(float)).any()))
    kqs = (((prop.params if _ok(prop) else {}).get("propeller") or {}).get("K_Q_shaft") or {}).get("value")
    if not has_torque:
        c.crit["torque_K_Q"] = _crit(None, None, None, "1", why_s + ". Not evaluated: no torque column in the measured "
                                     "points (Table A.5 has the electrical power only: see electrical_power_K_Q)")
    elif kqs is None:
        c.crit["torque_K_Q"] = _crit(None, None, None, "1", why_s + ". Not evaluated: no K_Q_shaft from the propellers stage")
    else:
        w = pts["rpm_per_v_rad_s_V"].to_numpy(float) * pts["voltage_V"].to_numpy(float)
        e = rel_rms(kqs * w ** 2, pts["torque_N_m"].to_numpy(float))
        c.crit["torque_K_Q"] = _crit(e, None, None, "1", why_s + ". Information only: K_Q_shaft was fitted on every "
                                     "stand step, so no step is held out (the value is the fit error)", fit_error=e)


# b4. endurance --------------------------------------------------------------------------------
def _endurance(inp: StageInput, c: _Ctx, mot, hov, prop, n_rot: int) -> None:
    """``endurance`` (counted): capacity / the model's current at the endurance log's PWM vs its voltage knee [1]."""
    import numpy as np

    e_res = (mot.results.get("endurance") or {}) if _ok(mot) else {}
    ename, edf = _first(inp, "endurance")
    kq = ((prop.results.get("K_Q") or {}).get("value")) if _ok(prop) else None
    volt = None
    if edf is not None and e_res.get("knee_s"):
        t, v = edf["time_s"].to_numpy(float), edf["voltage_V"].to_numpy(float)
        sel = np.isfinite(v) & (t <= float(e_res["knee_s"]))
        volt = float(v[sel].mean()) if sel.any() else None
    if edf is None:
        e_res = {}
    cr = holdout_limits.endurance(e_res, kq, c.lines, n_rot, volt, c.s)
    if edf is None:
        cr["why"] = cr["why"].split(". Not evaluated")[0] + ". Not evaluated: no endurance log"
    cr["label_capacity_endurance_s"] = e_res.get("predicted_endurance_s")
    cr["label_capacity_note"] = "capacity / the Table A.5 currents at the log's PWM (measured, not the model)"
    if _ok(hov) and hov.results.get("hover_current_A"):
        cr["hover_current_A"] = hov.results.get("hover_current_A")
        cr["hover_endurance_s"] = hov.results.get("hover_endurance_s")
    c.crit["endurance"] = cr


def _fit_basis(crit: dict, k: float) -> None:
    """Raise each prediction criterion's limit to ``k`` x its sub-model's in-sample RMS error.

    The cross-log speed comparison is judged against the RPM/V lines' own fit error (the line is the
    model it tests).  Feasibility criteria and information-only ones are left as they are.
    """
    line_fit = (crit.get("rpm_per_volt_loo") or {}).get("fit_error")
    for name, c in crit.items():
        if name in ("thrust_to_weight", "hover_pwm_in_measured_range", "endurance") or c.get("value") is None:
            continue
        fit = c.get("fit_error")
        if fit is None and name == "speed_other_logs":
            fit = line_fit
        if fit is None or c.get("limit") is None:
            continue
        c["resolution_limit"] = c["limit"]
        c["limit"] = max(float(c["limit"]), k * float(fit))
        c["pass"] = bool(c["value"] <= c["limit"])
        c["why"] += (f"; basis 'fit': limit = max(resolution limit {c['resolution_limit']:.3g}, {k:g} x the "
                     f"sub-model's in-sample RMS error {float(fit):.3g})")
