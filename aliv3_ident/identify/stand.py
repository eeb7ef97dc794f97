"""Thrust-stand logs (thesis 3.2.5, 3.2.8 from stand data): steady-state plateaus, per-step means, RPM/V lines.

Continuous stand logs (ramps between holds) are averaged per plateau by :func:`stand_steps`; the
steps feed the motors' RPM/V lines (:func:`stand_lines`) and the propellers' K_T, K_Q fits.  SI units.
"""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import StageInput
from aliv3_ident.identify.fitting import ols_fit
from aliv3_ident.identify.settings import column_header, motor_key, per_motor, setting_float, setting_range, sign_setting
from aliv3_ident.ingest.bench_values import bench_value

#: A motor-off thrust smaller than this (N, half a gram-force: below a stand's resolution) is not subtracted.
TARE_MIN_N = 0.5e-3 * 9.80665
#: A row at rotor speed 0 is motor-off (a tare row) only if its current is at most this (A): a stopped
#: ESC draws its standby current, about 0.02-0.1 A; more means the motor was turning (speed not read yet).
TARE_MAX_CURRENT_A = 0.15
#: A torque column whose correlation with the rotor speed squared (with the thrust without a speed) is
#: below this in magnitude is noise: the torque cell did not measure the rotor (not used).
TORQUE_MIN_CORRELATION = 0.5
#: Two logs of one motor whose RPM/V lines differ by more than this many combined standard errors
#: and this relative amount at a common PWM disagree (a warning; each log's own line is kept).
LINES_DISAGREE_K = 3.0
LINES_DISAGREE_REL = 0.02
#: The reader's rotor-speed columns and the headers they have in an RCbenchmark log.
SPEED_COLUMNS = {"motor_electrical_speed_rad_s": "Motor Electrical Speed (RPM)",
                 "motor_optical_speed_rad_s": "Motor Optical Speed (RPM)"}
STAND_QUANTITIES = ("speed_rad_s", "thrust_N", "torque_N_m", "voltage_V", "current_A")


def detect_plateaus(pwm, t, *, tol_us: float = 0.5, min_samples: int = 3, settle_s: float = 0.5):
    """Steady-state plateaus of a continuous log: runs of consecutive samples at the same command.

    A plateau is a run of at least ``min_samples`` consecutive rows whose PWM stays within
    ``tol_us`` of the run's first value (ramp rows, with a PWM changing every sample, form runs of
    one and are rejected).  The first ``settle_s`` seconds of each plateau (the rotor still
    accelerating) are dropped; if time is not monotonic inside a run, the number of samples to drop
    is taken from the median sample interval.  Returns a list of index arrays (rows kept), one per
    plateau, and the count of ramp samples rejected.

    Parameters
    ----------
    pwm : array-like
        ESC command per sample [us].
    t : array-like or None
        Sample times [s] (None: no settling time is dropped).
    tol_us : float
        Command tolerance within a plateau [us].
    min_samples : int
        Shortest plateau, in samples.
    settle_s : float
        Time dropped at the start of each plateau [s].
    """
    import numpy as np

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

    Parameters
    ----------
    df : pandas.DataFrame
        A ``thrust_stand`` table (SI columns, PWM in us).
    meta : dict, optional
        The log's bench.yaml keys (``thrust_sign``, ``torque_sign``, ...).
    st : dict, optional
        ``settings.motors.stand``.
    name : str
        The log's name, for messages.
    """
    import numpy as np
    import pandas as pd

    meta = dict(meta or {})
    st = dict(st or {})
    src = df.attrs.get("source")
    key = f"logs.{name}"
    info = {"log": name, "rows": int(len(df)), "warnings": []}
    d = df[np.isfinite(df["pwm_us"].to_numpy(float)) & np.isfinite(df["thrust_N"].to_numpy(float))]
    info["rows_dropped_missing"] = int(len(df) - len(d))
    if len(d) == 0:
        raise InputError("no row has both an ESC command and a thrust", file=src, column=column_header(df, "pwm_us"))
    sgn, flipped = sign_setting(meta.get("thrust_sign", st.get("thrust_sign")), d["thrust_N"].to_numpy(float),
                         f"{key}.thrust_sign")
    info["thrust_sign"] = sgn
    if flipped:
        info["warnings"].append(f"{name}: thrust is negative at high throttle (stand mounted upside down?); "
                                f"its sign was flipped (set thrust_sign: 1 to keep it)")
    no_speed = _speed_missing(df, d, name, info)
    if no_speed:
        d = d.drop(columns=["speed_rad_s"], errors="ignore")
    tsgn = 1.0
    if "torque_N_m" in d and _torque_is_noise(df, d, name, info):
        d = d.drop(columns=["torque_N_m"])
    if "torque_N_m" in d:
        tsgn, tfl = sign_setting(meta.get("torque_sign", st.get("torque_sign")), d["torque_N_m"].to_numpy(float),
                          f"{key}.torque_sign")
        info["torque_sign"] = tsgn
        if tfl:
            info["warnings"].append(f"{name}: torque is negative at high throttle; its sign was flipped "
                                    f"(set torque_sign: 1 to keep it)")
    tol = setting_float(st.get("plateau_pwm_tol_us"), "settings.motors.stand.plateau_pwm_tol_us", 0.5)
    nmin = int(setting_float(st.get("plateau_min_samples"), "settings.motors.stand.plateau_min_samples", 3))
    settle = setting_float(st.get("plateau_settle_s"), "settings.motors.stand.plateau_settle_s", 0.5)
    pwm = d["pwm_us"].to_numpy(float)
    t = d["time_s"].to_numpy(float) if "time_s" in d else None
    if t is not None:
        back = np.flatnonzero(np.diff(t) < 0)
        info["time_backwards_at_lines"] = [int(d.index[i + 1]) for i in back[:10]]
        if len(back):
            info["warnings"].append(f"{name}: time goes backwards {len(back)} time(s) (first at line "
                                    f"{int(d.index[back[0] + 1])}); rows are kept in file order")
    same_next = np.abs(np.diff(pwm)) <= tol
    averaged = len(pwm) < 2 or not same_next.any()
    quantities = [q for q in STAND_QUANTITIES if q in d.columns]
    vals = {q: d[q].to_numpy(float) * (sgn if q == "thrust_N" else tsgn if q == "torque_N_m" else 1.0)
            for q in quantities}
    _tare(d, vals, st, meta, info, name)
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
    _mark_used(steps, st, info, name)
    info["n_steps"] = int(len(steps))
    return steps, info


def _speed_missing(df, d, name: str, info: dict) -> bool:
    """True (with a warning naming the columns) when the log has no rotor speed: no speed column, or
    every speed column reads 0 (or nothing) on every row.  Without a speed nothing of this log can be
    identified (no RPM/V line, no K_T, K_Q, C_T, C_P)."""
    import numpy as np

    heads = df.attrs.get("headers") or {}
    present = [c for c in SPEED_COLUMNS if c in df]
    if "speed_rad_s" in d and not present:
        present = ["speed_rad_s"]
    if present:
        finite = {c: d[c].to_numpy(float)[np.isfinite(d[c].to_numpy(float))] for c in present}
        if any(np.any(np.abs(v) > 0) for v in finite.values()):
            return False
        cols = " and ".join(f"'{heads.get(c, SPEED_COLUMNS.get(c, c))}'" for c in present)
        what = (f"{cols} {'read' if len(present) > 1 else 'reads'} 0 (or nothing) on every one of its "
                f"{len(d)} rows: the rotor speed was not logged (phase or optical probe not connected, "
                f"or the pole count not set)")
        info["speed_columns_empty"] = [heads.get(c, SPEED_COLUMNS.get(c, c)) for c in present]
    else:
        what = ("has no rotor-speed column ('Motor Electrical Speed (RPM)' or 'Motor Optical Speed (RPM)')")
        info["speed_columns_missing"] = list(SPEED_COLUMNS.values())
    info["warnings"].append(f"{name}: {what}; nothing that needs the rotor speed can be identified from this "
                            f"log (no RPM/V line, no K_T, K_Q, C_T, C_P)")
    return True


def _torque_is_noise(df, d, name: str, info: dict) -> bool:
    """True (with a warning naming the column) when the torque does not follow the rotor speed squared
    (or, without a speed, the thrust): ``|r| < TORQUE_MIN_CORRELATION`` over the rows where both are
    read.  Such a column is the torque cell's noise, not the rotor's torque, and its sign means nothing."""
    import numpy as np

    q = d["torque_N_m"].to_numpy(float)
    if "speed_rad_s" in d:
        x, against = d["speed_rad_s"].to_numpy(float) ** 2, "the rotor speed squared"
        ok = np.isfinite(q) & np.isfinite(x) & (x > 0)
    else:
        x, against = np.abs(d["thrust_N"].to_numpy(float)), "the thrust"
        ok = np.isfinite(q) & np.isfinite(x)
    if ok.sum() < 5 or np.std(x[ok]) == 0:
        return False
    r = 0.0 if np.std(q[ok]) == 0 else float(np.corrcoef(q[ok], x[ok])[0, 1])
    info["torque_correlation"] = r
    if abs(r) >= TORQUE_MIN_CORRELATION:
        return False
    head = (df.attrs.get("headers") or {}).get("torque_N_m", "torque_N_m")
    info["torque_noise"] = {"column": head, "r": r, "rows": int(ok.sum())}
    info["warnings"].append(f"{name}: column '{head}' is noise, not the rotor's torque: no correlation with "
                            f"{against} (r = {r:+.2f} over {int(ok.sum())} rows, |r| < {TORQUE_MIN_CORRELATION:g}); "
                            f"not used (no K_Q_shaft, no efficiency; its sign is not judged): check the torque "
                            f"cell's wiring and calibration")
    return True


def _tare(d, vals: dict, st: dict, meta: dict, info: dict, name: str) -> None:
    """Subtract the load cells' zero (thrust, torque) read with the motor stopped (``tare``: auto |
    none | a thrust in N).  Motor-off rows: the rotor-speed column reads 0 while it reads more elsewhere,
    and the current (when logged) is a stopped ESC's standby, at most ``TARE_MAX_CURRENT_A``; a motor-off
    thrust below ``TARE_MIN_N`` is not subtracted."""
    import numpy as np

    mode = meta.get("tare", st.get("tare", "auto"))
    info["tare"] = {"mode": str(mode)}
    if mode in (None, "none", False):
        return
    if not isinstance(mode, str):
        tare_t = setting_float(mode, "settings.motors.stand.tare", 0.0)
        vals["thrust_N"] = vals["thrust_N"] - tare_t
        info["tare"].update({"thrust_N": tare_t, "rows": 0, "source": "bench.yaml"})
        return
    if mode != "auto":
        raise InputError(f"'{mode}' is not auto, none or a thrust in N", file="bench.yaml",
                         column="settings.motors.stand.tare")
    if "speed_rad_s" not in vals:
        info["tare"]["note"] = "no rotor-speed column: no motor-off rows known, no tare"
        return
    w = vals["speed_rad_s"]
    off = np.isfinite(w) & (np.abs(w) < 1e-9)
    if "current_A" in vals:
        off = _standby_only(d, vals, off, info, name)
    if off.sum() < 1 or not (np.nan_to_num(w) > 0).any():
        info["tare"]["note"] = info["tare"].get("note") or "no motor-off row (rotor speed 0): no tare"
        return
    out = {"rows": int(off.sum()), "lines": [int(d.index[i]) for i in np.flatnonzero(off)[:3]]}
    for q in ("thrust_N", "torque_N_m"):
        if q in vals:
            x = vals[q][off]
            x = x[np.isfinite(x)]
            if len(x):
                out[q] = float(np.mean(x))
    info["tare"].update(out)
    if abs(out.get("thrust_N", 0.0)) < TARE_MIN_N:
        info["tare"]["note"] = (f"motor-off thrust {out.get('thrust_N', 0.0):+.2g} N is below {TARE_MIN_N:g} N "
                                f"(half a gram-force): not subtracted")
        info["tare"].pop("thrust_N", None)
        info["tare"].pop("torque_N_m", None)
        return
    for q in ("thrust_N", "torque_N_m"):
        if q in out:
            vals[q] = vals[q] - out[q]
    info["warnings"].append(f"{name}: tare from {out['rows']} motor-off row(s) subtracted: thrust "
                            f"{out.get('thrust_N', 0.0):+.4g} N" + (f", torque {out['torque_N_m']:+.3g} N*m"
                                                                   if "torque_N_m" in out else ""))


def _standby_only(d, vals: dict, off, info: dict, name: str):
    """The rows of ``off`` (rotor speed 0) whose current is a stopped ESC's standby
    (<= ``TARE_MAX_CURRENT_A``); the others are named in a warning and not taken as motor-off."""
    import numpy as np

    i = vals["current_A"]
    busy = off & np.isfinite(i) & (i > TARE_MAX_CURRENT_A)
    if not busy.any():
        return off
    lines = [int(d.index[k]) for k in np.flatnonzero(busy)]
    k0 = int(np.flatnonzero(busy)[0])
    t0 = vals["thrust_N"][k0]
    info["tare"]["not_motor_off_lines"] = lines[:10]
    shown = ", ".join(map(str, lines[:5])) + (" ..." if len(lines) > 5 else "")
    info["warnings"].append(
        f"{name}: line(s) {shown} read rotor speed 0 but draw {i[k0]:.2f} A (thrust {t0:+.3g} N at line "
        f"{lines[0]}), more than a stopped ESC's standby current (<= {TARE_MAX_CURRENT_A:g} A): the motor was "
        f"turning (speed not read yet); not taken as motor-off rows for the tare")
    if not (off & ~busy).any():
        info["tare"]["note"] = (f"no motor-off row: the rows at rotor speed 0 draw more than {TARE_MAX_CURRENT_A:g} A "
                                f"(motor turning); no tare")
    return off & ~busy


def _mark_used(steps, st: dict, info: dict, name: str) -> None:
    """Columns ``idle_hold``, ``used`` and ``excluded`` of the steps: ``fit_range_us`` / ``exclude_us``
    (settings.motors.stand) and the repeated idle holds leave steps out of every stand fit."""
    import numpy as np

    n = len(steps)
    steps["idle_hold"] = False
    steps["used"] = True
    steps["excluded"] = ""
    if n == 0:
        return
    pwm = steps["pwm_us"].to_numpy(float)
    rng = setting_range(st.get("fit_range_us"), "settings.motors.stand.fit_range_us", (-math.inf, math.inf))
    excl = st.get("exclude_us") or []
    if not isinstance(excl, list):
        excl = [excl]
    excl = [setting_float(x, "settings.motors.stand.exclude_us", None) for x in excl]
    why = [""] * n
    if bool(st.get("exclude_idle_holds", True)) and "speed_rad_s" in steps:
        w = steps["speed_rad_s"].to_numpy(float)
        turning = np.isfinite(w) & (w > 0)
        if turning.sum() >= 3:
            levels = np.round(pwm[turning])
            lo = levels.min()
            idx = np.flatnonzero(turning & (np.abs(np.round(pwm) - lo) <= 0.5))
            if len(idx) >= 3:
                for i in idx[1:]:
                    steps.loc[steps.index[i], "idle_hold"] = True
                    why[i] = "repeated idle hold"
                info["idle_holds_excluded"] = int(len(idx) - 1)
                info["warnings"].append(f"{name}: {len(idx) - 1} repeated holds at {lo:g} us (the returns to idle "
                                        f"between steps) left out of the fits; the first is kept")
    for i in range(n):
        if not rng[0] <= pwm[i] <= rng[1]:
            why[i] = why[i] or "outside fit_range_us"
        if any(x is not None and abs(pwm[i] - x) <= 0.5 for x in excl):
            why[i] = why[i] or "in exclude_us"
    steps["excluded"] = why
    steps["used"] = [w == "" for w in why]


def stand_tables(inp: StageInput, st: dict) -> tuple:
    """Steps of every thrust_stand log of ``inp`` (concatenated, with ``log`` and ``motor``) and infos.

    Parameters
    ----------
    inp : StageInput
        The runner's input.
    st : dict
        ``settings.motors.stand``.
    """
    import pandas as pd

    frames, infos = [], {}
    for name, df in sorted(inp.of_kind("thrust_stand").items()):
        meta = inp.logs[name].meta if name in inp.logs else {}
        steps, info = stand_steps(df, meta, st, name)
        steps.insert(1, "motor", motor_key(meta.get("motor", 1)))
        # a log may name its own propeller radius / air density (else bench.yaml's are used)
        for key, col, unit in (("propeller_radius", "radius_m", "m"), ("air_density", "air_density_kg_m3", "kg/m^3")):
            if key in meta:
                steps[col] = bench_value({key: meta[key]}, key, unit, file="bench.yaml")
        frames.append(steps)
        infos[name] = info
    if not frames:
        return None, {}
    steps = pd.concat(frames, ignore_index=True)
    _compare_log_lines(steps, infos)
    return steps, infos


def _log_lines(d, frac: float = 0.05) -> dict:
    """Each log's own RPM/V line (OLS of w/V on PWM over its used, turning steps) of one motor's steps."""
    import numpy as np

    out = {}
    if "speed_rad_s" not in d or "voltage_V" not in d:
        return out
    if "used" in d:
        d = d[d["used"].astype(bool)]
    wmax = np.nanmax(d["speed_rad_s"].to_numpy(float)) if len(d) else math.nan
    for lg, g in d.groupby("log"):
        w, v, x = g["speed_rad_s"].to_numpy(float), g["voltage_V"].to_numpy(float), g["pwm_us"].to_numpy(float)
        ok = np.isfinite(w) & np.isfinite(v) & (v > 0) & (w > frac * wmax)
        if ok.sum() >= 3:
            fit = ols_fit(x[ok], w[ok] / v[ok])
            fit["voltage_mean_V"] = float(np.mean(v[ok]))
            fit["fit_range_us"] = [float(x[ok].min()), float(x[ok].max())]
            out[str(lg)] = fit
    return out


def _line_at(fit: dict, x: float) -> tuple[float, float]:
    """(value, standard error) of an OLS line at ``x`` (se inf without a residual degree of freedom)."""
    val = fit["slope"] * x + fit["intercept"]
    cov = fit.get("cov")
    if cov is None:
        return val, math.inf
    var = cov[0][0] + 2 * x * cov[0][1] + x * x * cov[1][1]
    return val, math.sqrt(max(var, 0.0))


def _compare_log_lines(steps, infos: dict) -> None:
    """Two or more logs of one motor: each log's own RPM/V line into its info (``rpm_per_volt_line``),
    and a warning when two lines differ at a common PWM by more than ``LINES_DISAGREE_K`` combined
    standard errors and ``LINES_DISAGREE_REL`` (e.g. one motor on 2S and on 3S: RPM/V is not independent
    of the voltage there; the pooled line would hide it)."""
    for mk, d in steps.groupby("motor"):
        lines = _log_lines(d)
        for lg, fit in lines.items():
            infos[lg]["rpm_per_volt_line"] = {k: fit[k] for k in ("slope", "intercept", "slope_stderr",
                                                                  "intercept_stderr", "n", "fit_range_us",
                                                                  "voltage_mean_V")}
        names = sorted(lines)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                fa, fb = lines[a], lines[b]
                lo = max(fa["fit_range_us"][0], fb["fit_range_us"][0])
                hi = min(fa["fit_range_us"][1], fb["fit_range_us"][1])
                x0 = 0.5 * (lo + hi) if lo <= hi else 0.25 * sum(fa["fit_range_us"] + fb["fit_range_us"])
                va, sa = _line_at(fa, x0)
                vb, sb = _line_at(fb, x0)
                rel = abs(va - vb) / (0.5 * abs(va + vb)) if va + vb else math.inf
                z = abs(va - vb) / math.hypot(sa, sb) if math.isfinite(math.hypot(sa, sb)) else 0.0
                rec = {"motor": mk, "logs": [a, b], "pwm_us": x0, "rel_diff": rel, "sigmas": z,
                       "rpm_per_volt_rad_s_V": [va, vb], "voltage_mean_V": [fa["voltage_mean_V"], fb["voltage_mean_V"]]}
                infos[b].setdefault("line_comparisons", []).append(rec)
                if z > LINES_DISAGREE_K and rel > LINES_DISAGREE_REL:
                    infos[b]["warnings"].append(
                        f"motor {mk}: the RPM/V lines of logs {a} ({fa['voltage_mean_V']:.1f} V) and {b} "
                        f"({fb['voltage_mean_V']:.1f} V) disagree by {100 * rel:.0f} % at {x0:.0f} us ({z:.0f} x their "
                        f"combined standard error): RPM/V depends on the voltage for this motor; each log's own line is "
                        f"kept (motors results: stand.<log>.rpm_per_volt_line, rpm_per_volt.lines.{mk}.per_log), "
                        f"params.yaml's line pools them")


def stand_lines(steps, st: dict) -> dict:
    """RPM/V (rad/s/V) vs PWM lines per motor from stand steps (rotor turning, in the fit range).

    Parameters
    ----------
    steps : pandas.DataFrame or None
        Stand steps of :func:`stand_tables` (SI; PWM in us).
    st : dict
        ``settings.motors.rpm_per_volt`` (``fit_range_us`` [us], ``min_speed_fraction`` [1]).
    """
    import numpy as np

    ranges = per_motor(st.get("fit_range_us"))
    dflt = setting_range(st.get("default_fit_range_us"), "settings.motors.rpm_per_volt.default_fit_range_us",
                  (-math.inf, math.inf))
    frac = setting_float(st.get("min_speed_fraction"), "settings.motors.rpm_per_volt.min_speed_fraction", 0.05)
    out = {}
    if steps is None or "speed_rad_s" not in steps or "voltage_V" not in steps:
        return out
    if "used" in steps:
        steps = steps[steps["used"].astype(bool)]
    for mk, d in steps.groupby("motor"):
        rng = setting_range(ranges.get(mk, ranges.get("*")), f"settings.motors.rpm_per_volt.fit_range_us.{mk}", dflt)
        w, v, x = d["speed_rad_s"].to_numpy(float), d["voltage_V"].to_numpy(float), d["pwm_us"].to_numpy(float)
        ok = np.isfinite(w) & np.isfinite(v) & (v > 0) & (w > frac * np.nanmax(w)) & (x >= rng[0]) & (x <= rng[1])
        if ok.sum() < 3:
            continue
        fit = ols_fit(x[ok], w[ok] / v[ok])
        fit["fit_range_us"] = [float(x[ok].min()), float(x[ok].max())]
        fit["pwm_us"] = x[ok].tolist()
        fit["source"] = "thrust_stand"
        fit["speed_line"] = {k: ols_fit(x[ok], w[ok])[k] for k in ("slope", "intercept", "r2")}
        per_log = _log_lines(d, frac)
        if len(per_log) > 1:   # each log's own line, for a holdout of one log's speeds by the others' line
            fit["per_log"] = {lg: {k: f[k] for k in ("slope", "intercept", "slope_stderr", "intercept_stderr", "cov", "n",
                                                      "fit_range_us", "voltage_mean_V")} for lg, f in per_log.items()}
        out[mk] = fit
    return out

