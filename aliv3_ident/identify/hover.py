"""Hover point (thesis 3.2.5-3.2.8 combined): per-motor hover PWM, thrust-to-weight ratio, hover current.

Stage :func:`identify_hover` — per-motor hover PWM at the nominal battery voltage where each rotor
gives m g / n (``omega0 = sqrt(m g / (n K_T))``, K_T from the propellers stage, the RPM/V lines
from the motors stage), thrust-to-weight ratio, hover current and endurance.  SI units inside.
"""

from __future__ import annotations

import math

from aliv3_ident.core.lookup import get_path
from aliv3_ident.core.results import Check, StageInput, StageResult, quantity
from aliv3_ident.core.units import RPM
from aliv3_ident.identify import figures_motors as figs
from aliv3_ident.identify.motor_analyses import THESIS, THESIS_LINES, current_at_pwm
from aliv3_ident.identify.settings import motor_key, round_sig, setting_float
from aliv3_ident.ingest.bench_values import bench_value

HOVER_STAGE = "hover"

# The thesis prints no hover PWM and no hover speed: the checks below compute them from its printed
# C_T = 0.0140 and lines (THESIS_LINES) at 11.1 V (1632.4, 1655.1, 1617.0, 1632.9 us; 577.0 rad/s,
# thesis erratum E13, docs/thesis_errata.md) and show them in the reason, never as a thesis value.
THESIS_C_T = 0.0140                 # thesis 3.2.8 (printed)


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

    Parameters
    ----------
    inp : StageInput
        The runner's input (motors and propellers upstream results, bench.yaml, ``settings.hover``).
    """
    import numpy as np

    st = inp.settings or {}
    res = StageResult()
    mot = inp.upstream.get("motors")
    prop = inp.upstream.get("propellers")
    lines = (get_path(mot.results, "rpm_per_volt.lines", None) if mot is not None and not mot.skipped else None) or {}
    kt = (prop.results if prop is not None and not prop.skipped else {}).get("K_T")
    if bench_value(inp.bench, "vehicle.mass", "kg") is None:
        res.skipped = ("no vehicle.mass in bench.yaml (a stand-only campaign): no hover point; the stand's "
                       "coefficients are in the propellers and motors stages")
        return res
    if not lines or not kt:
        res.skipped = ("needs the motors' RPM/V lines and K_T from the propellers stage "
                       f"(motors: {'ok' if lines else 'none'}, K_T: {'ok' if kt else 'none'})")
        return res
    thesis = bool(st.get("compare_with_thesis", True))
    m = bench_value(inp.bench, "vehicle.mass", "kg", required=True)
    g = bench_value(inp.bench, "conditions.gravity", "m/s^2", 9.81)
    volt = setting_float(st.get("voltage_V"), "settings.hover.voltage_V", None) or \
        bench_value(inp.bench, "battery.nominal_voltage", "V")
    if volt is None:
        res.skipped = "no battery.nominal_voltage in bench.yaml (or settings.hover.voltage_V)"
        return res
    rotors = get_path(inp.bench, "vehicle.rotors", None) or {}
    n = int(setting_float(st.get("rotors"), "settings.hover.rotors", len(rotors) or 4))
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
        params["motors"][mk] = {"hover_pwm": quantity(round_sig(pwm), "us", stage=HOVER_STAGE, stderr=round_sig(se),
                                                      note=f"omega0 = {w0:.2f} rad/s at {volt:g} V; stderr from K_T "
                                                           f"and the RPM/V line")}
        if not d["inside_fit_range"]:
            res.warnings.append(f"motor {mk}: hover PWM {pwm:.1f} us is outside its fit range {fit['fit_range_us']}")
        if thesis and mk in THESIS_LINES and fit.get("source") == "pwm_rpm_per_volt":
            rho, r, f4 = _rho_r(inp.bench)
            if f4:
                k_t = math.sqrt(m * g / (n * f4 * THESIS_C_T)) / volt
                ts, ti, _ = THESIS_LINES[mk]
                pt = (k_t / RPM - ti) / ts
                res.checks.append(Check(f"hover PWM motor {mk}: identified model vs the thesis's printed model",
                                        ours=pwm, thesis=None, unit="us", status="info",
                                        reason=f"the thesis prints no hover PWM; its printed C_T = 0.0140 and "
                                               f"motor {mk} line give {pt:.1f} us at {volt:g} V (computed here, "
                                               f"thesis erratum E13); identified C_T = {K / f4:.5f} moves the PWM by "
                                               f"{pwm - pt:+.1f} us"))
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
        out["max_measured_thrust_N"] = {motor_key(k): float(v) for k, v in tm.items()}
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
            thr[motor_key(mv)] = float(np.interp(m * g / n, T[ok][o], I[ok][o]))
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
            round_sig(out["thrust_to_weight_measured"]), "1", stage=HOVER_STAGE,
            note=f"largest measured thrust of each motor over m g ({len(out['max_measured_thrust_N'])} motor(s)"
                 f"{'' if len(out['max_measured_thrust_N']) >= n else f', times {n} rotors'}); the model gives "
                 f"{out['thrust_to_weight_model']:.3f} at {top:g} us and {volt:g} V")}
    else:
        params["vehicle"] = {"thrust_to_weight": quantity(round_sig(out["thrust_to_weight_model"]), "1", stage=HOVER_STAGE,
                                                          note=out["thrust_to_weight_note"])}
    params["hover"] = {"omega": quantity(round_sig(w0), "rad/s", stage=HOVER_STAGE, stderr=round_sig(sw0),
                                         note="sqrt(m g / (n K_T))")}
    if cur:
        total = sum(cur.values()) if len(cur) >= n else n * float(np.mean(list(cur.values())))
        out["hover_current_A"] = total
        how = "I vs PWM at the hover PWM" if out.get("hover_current_by_pwm_A") else "I vs thrust at m g / n"
        params["hover"]["current"] = quantity(round_sig(total), "A", stage=HOVER_STAGE,
                                              note=f"sum over {n} motors, {how} (linear interpolation)")
        cap = bench_value(inp.bench, "battery.capacity", "C")
        if cap:
            out["hover_endurance_s"] = cap / total
            params["hover"]["endurance"] = quantity(round_sig(cap / total), "s", stage=HOVER_STAGE,
                                                    note="battery capacity / hover current (whole capacity usable)")
        if thesis and a5 is not None:
            # 18.805 A is a sizing estimate with no stated uncertainty: a difference is reported, a near
            # value is information (no basis for a tolerance that would make it a match)
            res.checks.append(Check("hover current predicted from the identified model vs Fernandes' 18.805 A",
                                    ours=round(total, 3), thesis=THESIS["assumed_current_A"], unit="A",
                                    status="differs" if abs(total - 18.805) > 0.05 * 18.805 else "info",
                                    reason=(f"I(PWM) of Table A.5 at each motor's hover PWM sums to {total:.1f} A; "
                                            f"by thrust (I at T = m g/4) {sum(out['hover_current_by_thrust_A'].values()):.1f} A. "
                                            f"The 18.805 A was a sizing estimate, not a measurement; with {total:.1f} A "
                                            f"the 5000 mAh battery lasts {cap / total / 60:.1f} min, not 15.95 min")
                                    if cap else ""))
    if thesis and lines and all(l.get("source") == "pwm_rpm_per_volt" for l in lines.values()):
        rho, r, f4 = _rho_r(inp.bench)
        if f4:
            w_t = math.sqrt(m * g / (n * f4 * THESIS_C_T))
            res.checks.append(Check("hover rotor speed: identified K_T vs the thesis's printed C_T", ours=w0,
                                    thesis=None, unit="rad/s", status="info",
                                    reason=f"the thesis prints no hover speed; its C_T = 0.0140 gives {w_t:.2f} rad/s "
                                           f"(computed here), the identified K_T {w0:.2f} rad/s "
                                           f"({(w0 / w_t - 1) * 100:+.2f} %)"))
    res.results = out
    res.params = params
    res.figures["hover_point"] = figs.fig_hover(out, lines)
    return res
