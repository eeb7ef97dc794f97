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
    tsgn = 1.0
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
    if "speed_rad_s" not in steps:
        info["warnings"].append(f"{name}: no rotor-speed column; speed-based fits skipped")
    return steps, info


def _tare(d, vals: dict, st: dict, meta: dict, info: dict, name: str) -> None:
    """Subtract the load cells' zero (thrust, torque) read with the motor stopped (``tare``: auto |
    none | a thrust in N).  Motor-off rows: the rotor-speed column reads 0 while it reads more elsewhere."""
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
    if off.sum() < 1 or not (np.nan_to_num(w) > 0).any():
        info["tare"]["note"] = "no motor-off row (rotor speed 0): no tare"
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
    return pd.concat(frames, ignore_index=True), infos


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
        out[mk] = fit
    return out

