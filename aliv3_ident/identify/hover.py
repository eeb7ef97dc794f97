"""Hover point (thesis 3.2.5-3.2.8 combined): per-motor hover thrust, speed and PWM, thrust-to-weight, current.

Stage :func:`identify_hover` — the thrust each rotor gives in a level hover comes from the balance of
forces and moments of the vehicle's layout (bench.yaml ``vehicle.rotors``: positions, spins, thrust
axes; :mod:`sim.plant.allocation`): total thrust = m g, roll, pitch and yaw moments zero.  With as
many independent constraints as rotors the thrusts are unique; with more rotors (a hexacopter) the
least-norm solution is taken, which for a symmetric layout is the equal share m g / n.  Each rotor's
speed is ``omega_i = sqrt(T_i / K_T)`` (K_T from the propellers stage) and its PWM comes from its OWN
RPM/V line (motors stage) at the nominal battery voltage.  Also: thrust-to-weight ratio, hover
current and endurance.  SI units inside; PWM in us.
"""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.lookup import get_path
from aliv3_ident.core.results import Check, StageInput, StageResult, quantity
from aliv3_ident.core.units import RPM
from aliv3_ident.identify import figures_motors as figs
from aliv3_ident.identify.motor_analyses import THESIS, THESIS_LINES, current_at_pwm
from aliv3_ident.identify.settings import motor_key, round_sig, setting_float
from aliv3_ident.ingest.bench_values import BENCH_FILE, bench_value, vehicle_rotors

HOVER_STAGE = "hover"

# The thesis prints no hover PWM and no hover speed: the checks below compute them from its printed
# C_T = 0.0140 and lines (THESIS_LINES) at 11.1 V (1632.4, 1655.1, 1617.0, 1632.9 us; 577.0 rad/s,
# thesis erratum E13, docs/thesis_errata.md) and show them in the reason, never as a thesis value.
THESIS_C_T = 0.0140                 # thesis 3.2.8 (printed)

#: Thrusts within this fraction of the weight of m g / n are the equal share (a symmetric layout; the
#: pseudo-inverse leaves rounding of ~1e-16 of the weight).
EQUAL_SHARE_RTOL = 1e-12


def _rho_r(bench):
    """(air density kg/m^3, propeller radius m, rho*pi*r^4) from bench.yaml (None when missing)."""
    rho = bench_value(bench, "conditions.air_density", "kg/m^3")
    r = bench_value(bench, "propeller.radius", "m")
    return rho, r, (rho * math.pi * r ** 4 if rho and r else None)


def _motor_order(keys):
    return sorted(keys, key=lambda k: (0, int(k)) if str(k).isdigit() else (1, 0))


def hover_balance(bench: dict, lines: dict, K_T: float, K_Q: float | None, weight: float,
                  n_setting: int | None = None) -> dict:
    """Per-rotor hover thrusts [N] from the balance of forces and moments of the vehicle's layout.

    Parameters
    ----------
    bench : dict
        bench.yaml (``vehicle.rotors``: positions [m, body FRD from the CG], spins seen from above,
        optional ``thrust_axis``).
    lines : dict
        Motor id -> RPM/V line (used only without ``vehicle.rotors``: the motors sharing the weight).
    K_T, K_Q : float
        Thrust [N s^2/rad^2] and rotor-torque [N m s^2/rad^2] constants (K_Q None: no yaw moment).
    weight : float
        m g [N].
    n_setting : int, optional
        ``settings.hover.rotors``.

    Returns
    -------
    dict
        ``thrust_N`` {id: T_i [N]}, ``rotors`` (n), ``method`` ('unique', 'least-norm', 'equal share'),
        ``rank``, ``residual`` [N or N m] and ``statement`` (how the thrusts were chosen).

    Raises
    ------
    InputError
        ``settings.hover.rotors`` contradicts ``vehicle.rotors``; the layout cannot hold the vehicle level
        with every rotor pushing.
    """
    rotors = vehicle_rotors(bench)
    if not rotors:
        n = n_setting or len(lines) or 4
        return {"thrust_N": {mk: weight / n for mk in lines}, "rotors": n, "method": "equal share",
                "rank": None, "residual": 0.0, "equal_share": True, "weight": weight,
                "statement": f"no vehicle.rotors in bench.yaml: each of {n} rotors carries m g / {n}"}
    if n_setting is not None and n_setting != len(rotors):
        raise InputError(f"{n_setting} rotors, but vehicle.rotors lists {len(rotors)}", file=BENCH_FILE,
                         column="settings.hover.rotors")
    import numpy as np
    from sim.plant.allocation import effectiveness, hover_thrusts

    n = len(rotors)
    E = effectiveness([r["position"] for r in rotors], [r["yaw_sign"] for r in rotors], K_T, K_Q or 0.0,
                      [r["thrust_axis"] for r in rotors])
    sol = hover_thrusts(E, K_T, weight)
    ids = [r["id"] for r in rotors]
    if not sol.balanced:
        raise InputError(f"the rotors cannot hold the vehicle level: the force and moment balance leaves "
                         f"{sol.residual:.3g} N (or N m) unbalanced (positions, spins, thrust axes)",
                         file=BENCH_FILE, column="vehicle.rotors")
    if not sol.positive:
        bad = ", ".join(f"rotor {i}: {t:.3g} N" for i, t in zip(ids, sol.thrust) if t <= 0)
        raise InputError(f"the rotors cannot hold the vehicle level with every rotor pushing ({bad}); check "
                         f"the positions and spins (seen from above)", file=BENCH_FILE, column="vehicle.rotors")
    T = sol.thrust
    equal = bool(np.all(np.abs(T - weight / n) <= EQUAL_SHARE_RTOL * weight))
    if equal:
        T = np.full(n, weight / n)
    how = {"unique": f"unique: {n} rotors, {sol.rank} independent constraints (Fz, Mx, My, Mz)",
           "least-norm": f"least-norm: {n} rotors, {sol.rank} independent constraints (Fz, Mx, My, Mz); the "
                         f"smallest sum of squared thrusts"}[sol.method]
    statement = f"balance of forces and moments, {how}" + ("; the equal share m g / n" if equal else "")
    if not K_Q:
        statement += "; no K_Q: the yaw moment is not balanced"
    return {"thrust_N": {i: float(t) for i, t in zip(ids, T)}, "rotors": n, "method": sol.method,
            "rank": sol.rank, "residual": sol.residual, "statement": statement, "equal_share": equal,
            "weight": weight}


def _per_motor(lines: dict, bal: dict, K: float, sK: float, volt: float) -> dict:
    """Per motor: hover thrust [N], speed [rad/s] and PWM [us] from its own line, with standard errors.

    The PWM's stderr combines K_T's (through the speed) and the line's covariance."""
    import numpy as np

    out = {}
    n = bal["rotors"]
    for mk in _motor_order(bal["thrust_N"]):
        if mk not in lines:
            raise InputError(f"rotor {mk} has no PWM-RPM data; give it its own or `same_as: "
                             f"{_motor_order(lines)[0]}`", file=BENCH_FILE, column=f"vehicle.rotors.{mk}")
        fit = lines[mk]
        T = bal["thrust_N"][mk]
        # the equal share written as sqrt(m g / (n K_T)), the hover speed's usual form, to the last bit
        w = math.sqrt(bal["weight"] / (n * K)) if bal["equal_share"] else math.sqrt(T / K)
        sw = 0.5 * w * sK / K
        a, b = fit["slope"], fit["intercept"]
        k_req = w / volt
        pwm = (k_req - b) / a
        var = (sw / (volt * a)) ** 2
        if fit.get("cov") is not None:
            c = np.asarray(fit["cov"])   # [[var b, cov], [cov, var a]]
            J = np.array([-1.0 / a, -pwm / a])
            var += float(J @ c @ J)
        out[mk] = {"hover_thrust_N": T, "hover_omega_rad_s": w, "omega_stderr_rad_s": sw, "hover_pwm_us": pwm,
                   "stderr_us": math.sqrt(var), "rpm_per_volt_required_rpm_V": k_req / RPM,
                   "inside_fit_range": bool(fit["fit_range_us"][0] <= pwm <= fit["fit_range_us"][1]),
                   "same_as": fit.get("same_as")}
    return out


def _motor_params(mk: str, d: dict, volt: float, statement: str) -> dict:
    """params.yaml ``motors.<mk>``: hover_thrust [N], hover_omega [rad/s], hover_pwm [us]."""
    shared = f"; rotor {d['same_as']}'s line (same_as)" if d.get("same_as") else ""
    return {"hover_thrust": quantity(round_sig(d["hover_thrust_N"]), "N", stage=HOVER_STAGE, note=statement),
            "hover_omega": quantity(round_sig(d["hover_omega_rad_s"]), "rad/s", stage=HOVER_STAGE,
                                    stderr=round_sig(d["omega_stderr_rad_s"]),
                                    note="sqrt(hover_thrust / K_T); stderr from K_T"),
            "hover_pwm": quantity(round_sig(d["hover_pwm_us"]), "us", stage=HOVER_STAGE,
                                  stderr=round_sig(d["stderr_us"]),
                                  note=f"omega0 = {d['hover_omega_rad_s']:.2f} rad/s at {volt:g} V on this motor's "
                                       f"RPM/V line{shared}; stderr from K_T and the line")}


def _thrust_to_weight_model(out: dict, lines: dict, K: float, volt: float, n: int, weight: float) -> None:
    """Model thrust-to-weight: K_T ((slope PWM + intercept) V)^2 at the highest PWM inside every fit range."""
    import numpy as np

    top = min(fit["fit_range_us"][1] for fit in lines.values())
    tm = {mk: K * ((fit["slope"] * top + fit["intercept"]) * volt) ** 2 for mk, fit in lines.items()}
    for mk in out["motors"]:
        out["motors"][mk]["model_thrust_at_top_N"] = tm[mk]
    tmax = sum(tm.values()) if len(tm) >= n else n * float(np.mean(list(tm.values())))
    out["thrust_to_weight_model"] = tmax / weight
    out["thrust_to_weight_model_at_us"] = top
    out["thrust_to_weight_note"] = (f"model thrust K_T ((slope PWM + intercept) V)^2 at {top:g} us and {volt:g} V"
                                    + ("" if len(tm) >= n else f"; {n} rotors like the measured one(s)"))


def _current_at_thrust(T, I, target, inside: bool = False):
    """Current [A] at thrust ``target`` [N] by linear interpolation of the measured (T, I) pairs (None: no
    pair, or with ``inside`` fewer than two or ``target`` outside the measured thrusts)."""
    import numpy as np

    T, I = np.asarray(T, float), np.asarray(I, float)
    ok = np.isfinite(T) & np.isfinite(I)
    o = np.argsort(T[ok])
    Ts, Is = T[ok][o], I[ok][o]
    if not len(Ts) or (inside and (len(Ts) < 2 or not Ts[0] <= target <= Ts[-1])):
        return None
    return float(np.interp(target, Ts, Is))


def _measured(out: dict, inp: StageInput, mot, n: int, weight: float) -> None:
    """Measured thrust-to-weight and hover current (Table A.5, else the thrust-stand steps)."""
    import numpy as np

    a5 = next(iter(sorted(inp.of_kind("pwm_rpm_per_volt").items())), (None, None))[1]
    steps = mot.tables.get("stand_steps") if mot is not None else None
    hov = {mk: d["hover_thrust_N"] for mk, d in out["motors"].items()}
    if a5 is not None:
        tm = a5.groupby("motor")["thrust_N"].max()
        out["max_measured_thrust_N"] = {motor_key(k): float(v) for k, v in tm.items()}
        meas = float(tm.sum()) if len(tm) >= n else n * float(tm.mean())
        out["thrust_to_weight_measured"] = meas / weight
        cur = {}
        for mk, d in out["motors"].items():
            c = current_at_pwm(a5, d["hover_pwm_us"], mk).get(mk)
            if c is not None:
                cur[mk] = c
        thr = {}
        for mv, dd in a5.groupby("motor"):
            mk = motor_key(mv)
            c = _current_at_thrust(dd["thrust_N"], dd["current_A"], hov.get(mk, weight / n))
            if c is not None:
                thr[mk] = c
        out["hover_current_by_pwm_A"] = cur
        out["hover_current_by_thrust_A"] = thr
    elif steps is not None and "current_A" in steps:
        thr = {}
        for mk, dd in steps.groupby("motor"):
            c = _current_at_thrust(dd["thrust_N"], dd["current_A"], hov.get(mk, weight / n), inside=True)
            if c is not None:
                thr[mk] = c
        out["hover_current_by_thrust_A"] = thr
        tmx = {mk: float(dd["thrust_N"].max()) for mk, dd in steps.groupby("motor")}
        out["max_measured_thrust_N"] = tmx
        meas = sum(tmx.values()) if len(tmx) >= n else n * float(np.mean(list(tmx.values())))
        out["thrust_to_weight_measured"] = meas / weight


def _hover_params(out: dict, inp: StageInput, n: int, top_note: str) -> dict:
    """params.yaml ``vehicle.thrust_to_weight`` and ``hover`` (omega, current, endurance)."""
    import numpy as np

    params: dict = {}
    if out.get("thrust_to_weight_measured") is not None:
        k = len(out["max_measured_thrust_N"])
        params["vehicle"] = {"thrust_to_weight": quantity(
            round_sig(out["thrust_to_weight_measured"]), "1", stage=HOVER_STAGE,
            note=f"largest measured thrust of each motor over m g ({k} motor(s){'' if k >= n else f', times {n} rotors'}"
                 f"); the model gives {out['thrust_to_weight_model']:.3f} at {top_note}")}
    else:
        params["vehicle"] = {"thrust_to_weight": quantity(round_sig(out["thrust_to_weight_model"]), "1",
                                                          stage=HOVER_STAGE, note=out["thrust_to_weight_note"])}
    params["hover"] = {"omega": quantity(round_sig(out["omega_rad_s"]), "rad/s", stage=HOVER_STAGE,
                                         stderr=round_sig(out["omega_stderr_rad_s"]),
                                         note="RMS of the rotors' hover speeds, sqrt(mean(hover_thrust) / K_T) "
                                              "(= sqrt(m g / (n K_T)) when every rotor pushes up)")}
    cur = out.get("hover_current_by_pwm_A") or out.get("hover_current_by_thrust_A") or {}
    if cur:
        total = sum(cur.values()) if len(cur) >= n else n * float(np.mean(list(cur.values())))
        out["hover_current_A"] = total
        how = "I vs PWM at the hover PWM" if out.get("hover_current_by_pwm_A") else "I vs thrust at the hover thrust"
        params["hover"]["current"] = quantity(round_sig(total), "A", stage=HOVER_STAGE,
                                              note=f"sum over {n} motors, {how} (linear interpolation)")
        cap = bench_value(inp.bench, "battery.capacity", "C")
        if cap:
            out["hover_endurance_s"] = cap / total
            params["hover"]["endurance"] = quantity(round_sig(cap / total), "s", stage=HOVER_STAGE,
                                                    note="battery capacity / hover current (whole capacity usable)")
    return params


def _thesis_checks(res: StageResult, out: dict, lines: dict, bench: dict, n: int, m: float, g: float) -> None:
    """Information checks against the thesis's printed C_T and lines; the hover current vs 18.805 A."""
    rho, r, f4 = _rho_r(bench)
    volt, K = out["voltage_V"], out["K_T"]
    for mk, d in out["motors"].items():
        fit = lines[mk]
        if not (f4 and mk in THESIS_LINES and fit.get("source") == "pwm_rpm_per_volt"):
            continue
        k_t = math.sqrt(m * g / (n * f4 * THESIS_C_T)) / volt
        ts, ti, _ = THESIS_LINES[mk]
        pt = (k_t / RPM - ti) / ts
        pwm = d["hover_pwm_us"]
        res.checks.append(Check(f"hover PWM motor {mk}: identified model vs the thesis's printed model",
                                ours=pwm, thesis=None, unit="us", status="info",
                                reason=f"the thesis prints no hover PWM; its printed C_T = 0.0140 and "
                                       f"motor {mk} line give {pt:.1f} us at {volt:g} V (computed here, "
                                       f"thesis erratum E13); identified C_T = {K / f4:.5f} moves the PWM by "
                                       f"{pwm - pt:+.1f} us"))
    total = out.get("hover_current_A")
    if total is not None and out.get("hover_current_by_pwm_A"):
        cap = bench_value(bench, "battery.capacity", "C")
        # 18.805 A is a sizing estimate with no stated uncertainty: a difference is reported, a near
        # value is information (no basis for a tolerance that would make it a match)
        res.checks.append(Check("hover current predicted from the identified model vs Fernandes' 18.805 A",
                                ours=round(total, 3), thesis=THESIS["assumed_current_A"], unit="A",
                                status="differs" if abs(total - 18.805) > 0.05 * 18.805 else "info",
                                reason=(f"I(PWM) of Table A.5 at each motor's hover PWM sums to {total:.1f} A; "
                                        f"by thrust (I at the hover thrust) "
                                        f"{sum(out['hover_current_by_thrust_A'].values()):.1f} A. "
                                        f"The 18.805 A was a sizing estimate, not a measurement; with {total:.1f} A "
                                        f"the 5000 mAh battery lasts {cap / total / 60:.1f} min, not 15.95 min")
                                if cap else ""))
    if f4 and all(fit.get("source") == "pwm_rpm_per_volt" for fit in lines.values()):
        w0 = out["omega_rad_s"]
        w_t = math.sqrt(m * g / (n * f4 * THESIS_C_T))
        res.checks.append(Check("hover rotor speed: identified K_T vs the thesis's printed C_T", ours=w0,
                                thesis=None, unit="rad/s", status="info",
                                reason=f"the thesis prints no hover speed; its C_T = 0.0140 gives {w_t:.2f} rad/s "
                                       f"(computed here), the identified K_T {w0:.2f} rad/s "
                                       f"({(w0 / w_t - 1) * 100:+.2f} %)"))


def _upstream(inp: StageInput):
    """(motors result, RPM/V lines, K_T, K_Q) from the upstream stages (empty when skipped or missing)."""
    mot = inp.upstream.get("motors")
    prop = inp.upstream.get("propellers")
    lines = (get_path(mot.results, "rpm_per_volt.lines", None) if mot is not None and not mot.skipped else None) or {}
    pres = prop.results if prop is not None and not prop.skipped else {}
    return mot, lines, pres.get("K_T"), pres.get("K_Q")


def identify_hover(inp: StageInput) -> StageResult:
    """Stage ``hover``: per-motor hover thrust, speed and PWM at the nominal voltage, thrust/weight, current.

    The thrusts T_i [N] balance the weight and every moment (:func:`hover_balance`); each rotor turns at
    ``omega_i = sqrt(T_i / K_T)`` [rad/s] and its own line gives ``PWM = (omega_i / V - intercept) /
    slope`` [us] at ``V`` = battery.nominal_voltage (``settings.hover.voltage_V`` overrides).  Without
    ``vehicle.rotors`` each of ``settings.hover.rotors`` (default 4) rotors carries m g / n.

    Parameters
    ----------
    inp : StageInput
        The runner's input (motors and propellers upstream results, bench.yaml, ``settings.hover``).
    """
    st = inp.settings or {}
    res = StageResult()
    mot, lines, kt, kq = _upstream(inp)
    if bench_value(inp.bench, "vehicle.mass", "kg") is None:
        res.skipped = ("no vehicle.mass in bench.yaml (a stand-only campaign): no hover point; the stand's "
                       "coefficients are in the propellers and motors stages")
        return res
    if not lines or not kt:
        res.skipped = ("needs the motors' RPM/V lines and K_T from the propellers stage "
                       f"(motors: {'ok' if lines else 'none'}, K_T: {'ok' if kt else 'none'})")
        return res
    thesis = bool(st.get("compare_with_thesis", inp.bench.get("compare_thesis", False)))
    m = bench_value(inp.bench, "vehicle.mass", "kg", required=True)
    g = bench_value(inp.bench, "conditions.gravity", "m/s^2", 9.81)
    volt = setting_float(st.get("voltage_V"), "settings.hover.voltage_V", None) or \
        bench_value(inp.bench, "battery.nominal_voltage", "V")
    if volt is None:
        res.skipped = "no battery.nominal_voltage in bench.yaml (or settings.hover.voltage_V)"
        return res
    n_set = setting_float(st.get("rotors"), "settings.hover.rotors", None)
    K, sK = float(kt["value"]), float(kt.get("stderr") or 0.0)
    bal = hover_balance(inp.bench, lines, K, float(kq["value"]) if kq else None, m * g,
                        None if n_set is None else int(n_set))
    n = bal["rotors"]
    motors = _per_motor(lines, bal, K, sK, volt)
    mean_T = sum(d["hover_thrust_N"] for d in motors.values()) / len(motors)
    w0 = math.sqrt(m * g / (n * K)) if bal["equal_share"] else math.sqrt(mean_T / K)
    out = {"mass_kg": m, "gravity_m_s2": g, "rotors": n, "voltage_V": volt, "K_T": K, "omega_rad_s": w0,
           "omega_stderr_rad_s": 0.5 * w0 * sK / K, "omega_rpm": w0 / RPM, "thrust_per_rotor_N": m * g / n,
           "balance": {k: bal[k] for k in ("method", "rank", "residual", "statement")}, "motors": motors}
    params = {"motors": {mk: _motor_params(mk, d, volt, bal["statement"]) for mk, d in motors.items()}}
    for mk, d in motors.items():
        if not d["inside_fit_range"]:
            res.warnings.append(f"motor {mk}: hover PWM {d['hover_pwm_us']:.1f} us is outside its fit range "
                                f"{lines[mk]['fit_range_us']}")
    _thrust_to_weight_model(out, lines, K, volt, n, m * g)
    _measured(out, inp, mot, n, m * g)
    params.update(_hover_params(out, inp, n, f"{out['thrust_to_weight_model_at_us']:g} us and {volt:g} V"))
    if thesis:
        _thesis_checks(res, out, lines, inp.bench, n, m, g)
    if any(spec.meta.get("synthetic") for spec in inp.logs.values()):
        _flag_synthetic(params)
        out["synthetic"] = True
    res.results = out
    res.params = params
    res.figures["hover_point"] = figs.fig_hover(out, lines)
    return res


def _flag_synthetic(node: dict) -> None:
    """Flag every quantity leaf ``synthetic: true`` (the bench logs behind the hover are synthetic)."""
    for v in node.values():
        if isinstance(v, dict) and "value" in v:
            v["synthetic"] = True
        elif isinstance(v, dict):
            _flag_synthetic(v)
