"""Sensor noise (thesis 3.3.2): stage ``noise`` — noise powers, Welch PSD, Allan N, B, K per sensor and axis.

Conventions (statistics in :mod:`aliv3_ident.identify.noise_stats`):

* The thesis's spectral power ``Pow = sigma**2 / f`` (eq. 3.12) is the two-sided white-noise density;
  the noise density is ``N = sqrt(Pow)`` (units/sqrt(Hz)) and equals the Allan deviation at tau = 1 s;
  a one-sided Welch PSD of white noise reads ``2 sigma**2 / f_s``.
* ``f`` in ``Pow`` is a choice, stated with every number: ``settings.noise.rate`` is ``measured``
  (each log's own rate, the default), ``thesis`` (``sensors.sample_rate``, 50 Hz: the thesis divides
  by 50 Hz for every sensor, also for the 10 Hz compass and 20 Hz barometer loggers) or a number in Hz.
  Welch and Allan always use the log's measured rate.
"""

from __future__ import annotations

import math
import re

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import Check, StageInput, StageResult, compare, quantity
from aliv3_ident.core.units import DEG
from aliv3_ident.identify.figures_noise import noise_figures
from aliv3_ident.identify.noise_stats import (allan_parameters, altitude_from_pressure, duplicate_rows,
                                              heading_from_mag, held_samples, pooled_moments, quantization_step,
                                              time_base, variance_rel_stderr, welch_psd, white_level)
from aliv3_ident.identify.settings import compare_thesis, setting_float
from aliv3_ident.identify.sensors import AXES, THESIS
from aliv3_ident.ingest.bench_values import bench_value

CONDITIONS = ("motors_off", "motors_on")

# channel: sensor group, axis label, kind, column, SI unit, plot unit, factor SI -> plot unit
_CHANNELS = [
    ("accelerometer", "x", "imu_noise", "acc_x_m_s2", "m/s^2", "m/s^2", 1.0),
    ("accelerometer", "y", "imu_noise", "acc_y_m_s2", "m/s^2", "m/s^2", 1.0),
    ("accelerometer", "z", "imu_noise", "acc_z_m_s2", "m/s^2", "m/s^2", 1.0),
    ("gyroscope", "x", "imu_noise", "gyro_x_rad_s", "rad/s", "deg/s", 1 / DEG),
    ("gyroscope", "y", "imu_noise", "gyro_y_rad_s", "rad/s", "deg/s", 1 / DEG),
    ("gyroscope", "z", "imu_noise", "gyro_z_rad_s", "rad/s", "deg/s", 1 / DEG),
    ("magnetometer", "heading", "compass_noise", "heading_rad", "rad", "deg", 1 / DEG),
    ("barometer", "pressure", "baro_noise", "pressure_Pa", "Pa", "Pa", 1.0),
    ("barometer_altitude", "altitude", "baro_noise", "altitude_eq2105_m", "m", "m", 1.0),
]
_EXTRA = [  # reported in results only
    ("magnetometer_field", "x", "compass_noise", "mag_x_T", "T", "uT", 1e6),
    ("magnetometer_field", "y", "compass_noise", "mag_y_T", "T", "uT", 1e6),
    ("magnetometer_field", "z", "compass_noise", "mag_z_T", "T", "uT", 1e6),
    ("barometer_logger_altitude", "altitude", "baro_noise", "altitude_m", "m", "m", 1.0),
]
# sensor group (one physical sensor: one clock, one held-sample pattern) -> its axis columns
_GROUPS = {"accelerometer": r"^acc_[xyz]_m_s2$", "gyroscope": r"^gyro_[xyz]_rad_s$",
           "magnetometer": r"^mag_[xyz]_(T|counts)$", "barometer": r"^pressure_Pa$"}
_GROUP_OF = {"accelerometer": "accelerometer", "gyroscope": "gyroscope", "magnetometer": "magnetometer",
             "magnetometer_field": "magnetometer", "barometer": "barometer", "barometer_altitude": "barometer",
             "barometer_logger_altitude": "barometer"}
_PSD_UNIT = {"m/s^2": "(m/s^2)^2/Hz", "rad/s": "(rad/s)^2/Hz", "rad": "rad^2/Hz", "Pa": "Pa^2/Hz", "m": "m^2/Hz",
             "T": "T^2/Hz"}


def _derived(df, kind: str, p0: float):
    """Add derived columns: heading from mag x/y when absent; altitude from pressure through eq. 2.105."""
    out = {}
    if kind == "compass_noise" and "heading_rad" not in df.columns:
        mx = next((c for c in df.columns if re.match(r"^mag_x_", c)), None)
        my = next((c for c in df.columns if re.match(r"^mag_y_", c)), None)
        if mx and my:
            out["heading_rad"] = heading_from_mag(df[mx].to_numpy(float), df[my].to_numpy(float))
    if kind == "baro_noise":
        if "pressure_Pa" in df.columns:
            out["altitude_eq2105_m"] = altitude_from_pressure(df["pressure_Pa"].to_numpy(float), p0)
        elif "altitude_m" in df.columns:
            out["altitude_eq2105_m"] = df["altitude_m"].to_numpy(float)
    return out


def _source_column(col: str, df) -> str:
    """The logged column a (possibly derived) channel comes from, for error messages."""
    if col in df.columns:
        return col
    if col == "heading_rad":
        return next((c for c in df.columns if re.match(r"^mag_x_", c)), col)
    if col == "altitude_eq2105_m":
        return "pressure_Pa" if "pressure_Pa" in df.columns else "altitude_m"
    return col


def _setting(st: dict, key: str, default: float) -> float:
    """``settings.noise.<key>`` as a float (an explicit null is an error, not the default)."""
    v = st.get(key, default)
    if v is None:
        raise InputError("'None' is not a number", file="bench.yaml", column=f"settings.noise.{key}")
    return setting_float(v, f"settings.noise.{key}")



def identify_noise(inp: StageInput) -> StageResult:
    """Stage ``noise`` (thesis 3.3.2): per sensor, axis and condition the mean, sigma, Pow = sigma^2/f,
    noise density, one-sided Welch PSD and its white level, and Allan N, B, K (where identifiable).

    Each log's bench.yaml entry carries ``condition: motors_off|motors_on`` (required), and may carry
    ``synthetic: true`` with ``generator`` and ``seed``, and ``rate_hz`` (the declared nominal rate,
    checked against the timestamps).  Settings (``settings.noise``): ``rate`` (measured | thesis | Hz),
    ``gap_factor`` (1.5), ``min_segment_s`` (5), ``welch_segment_s`` (10), ``allan_tau_max_fraction``
    (0.1), ``tolerance`` (0.10, against the thesis's Tables 3.11-3.15), ``compare_thesis`` (default:
    bench.yaml's top-level ``compare_thesis``, false when absent: only the ALIV3 campaign compares with
    Tables 3.11-3.15; foreign data is never checked against them),
    ``quantization_sigma_lsb`` (0.58: below it the analog noise is not identifiable from the counts).

    Parameters
    ----------
    inp : StageInput
        Tables of kinds imu_noise, compass_noise, baro_noise; upstream ``sensors`` (its theoretical
        powers, SI, for comparison; may be missing or skipped); ``settings`` = bench.yaml
        ``settings.noise``.

    Returns
    -------
    StageResult
        Per-sensor statistics and identified noise parameters; skipped without a noise log.
    """
    res = StageResult()
    tables = inp.of_kind("imu_noise", "compass_noise", "baro_noise")
    if not tables:
        res.skipped = "no imu_noise, compass_noise or baro_noise log in the campaign"
        return res
    cfg = _noise_settings(inp)
    theory = {}
    up = inp.upstream.get("sensors")
    if up is not None and not up.skipped:
        theory = up.results.get("theoretical_si", {}) or {}
    records, logs_info, synthetic_logs = _records(inp, res, tables, cfg["p0"])
    _remove_duplicates(res, records, logs_info)
    groups, unmeasured = _segments(res, records, logs_info, cfg)
    _log_summaries(res, logs_info, unmeasured, synthetic_logs, cfg)
    stats = _channel_stats(groups, cfg)
    _noise_checks(res, stats, cfg["compare_thesis"], cfg["tol"], cfg["q_lsb"], logs_info)
    res.results["noise"] = {s: {c: {a: {k: v for k, v in e.items() if k not in ("welch", "allan")}
                                    | ({"welch_level_one_sided": e["welch"]["level_one_sided"],
                                        "welch_pow_two_sided": e["welch"]["pow_two_sided"],
                                        "welch_ratio_to_variance": e["welch"]["ratio_to_variance"],
                                        "welch_level_low_one_sided": e["welch"]["level_low_one_sided"],
                                        "welch_nperseg": e["welch"]["nperseg"]} if "welch" in e else {})
                                    | ({"allan": {k: v for k, v in e["allan"].items() if k not in ("taus_s", "adev")}}
                                       if "allan" in e else {})
                                    for a, e in ce.items()} for c, ce in se.items()} for s, se in stats.items()}
    res.tables["noise_summary"] = _summary_table(stats)
    res.params = {"sensors": _noise_params(stats, logs_info, cfg["q_lsb"])}
    res.figures.update(noise_figures(stats, theory, _CHANNELS))
    return res


def _noise_settings(inp: StageInput) -> dict:
    """``settings.noise`` checked and with defaults: rates [Hz], durations [s], tolerances [1], the
    thesis switch and the sea-level pressure ``p0`` [Pa]."""
    st = dict(inp.settings or {})
    known = {"rate", "thesis_rate", "gap_factor", "min_segment_s", "welch_segment_s", "allan_tau_max_fraction",
             "tolerance", "compare_thesis", "quantization_sigma_lsb", "rate_tolerance", "jitter_tolerance"}
    for k in st:
        if k not in known:
            raise InputError(f"unknown setting (known: {', '.join(sorted(known))})", file="bench.yaml",
                             column=f"settings.noise.{k}")
    thesis_rate = st.get("thesis_rate")
    thesis_rate = float(thesis_rate) if thesis_rate is not None else \
        float(bench_value(inp.bench, "sensors.sample_rate", "Hz", default=50.0))
    rate_mode = st.get("rate", "measured")
    if rate_mode not in ("measured", "thesis"):
        try:
            rate_mode = float(rate_mode)
        except (TypeError, ValueError):
            raise InputError("must be 'measured', 'thesis' or a rate in Hz", file="bench.yaml",
                             column="settings.noise.rate") from None
        if rate_mode <= 0:
            raise InputError("rate must be positive", file="bench.yaml", column="settings.noise.rate")
    cfg = {"thesis_rate": thesis_rate, "rate_mode": rate_mode,
           "gap_factor": _setting(st, "gap_factor", 1.5),
           "min_seg": _setting(st, "min_segment_s", 5.0),
           "welch_s": _setting(st, "welch_segment_s", 10.0),
           "tau_frac": _setting(st, "allan_tau_max_fraction", 0.1),
           "tol": _setting(st, "tolerance", 0.10),
           "q_lsb": _setting(st, "quantization_sigma_lsb", 0.58),
           "rate_tol": _setting(st, "rate_tolerance", 0.02),
           "jit_tol": _setting(st, "jitter_tolerance", 0.10)}
    cfg["compare_thesis"] = compare_thesis(inp, "noise", "compare_thesis")
    cfg["p0"] = float(bench_value(inp.bench, "conditions.sea_level_pressure", "Pa", default=101325.0))
    return cfg


def _records(inp: StageInput, res: StageResult, tables: dict, p0: float):
    """Per log and sensor group the rows holding that sensor's true samples (held rows removed).

    Returns
    -------
    tuple
        ``(records, logs_info, synthetic_logs)``: one record per (log, sensor group), the per-log
        information of ``results["logs"]`` and the names of the synthetic logs.
    """
    logs_info = {}
    synthetic_logs = []
    records = []        # one per (log, sensor group): the rows holding that sensor's true samples
    order = [n for n in inp.logs if n in tables] + sorted(n for n in tables if n not in inp.logs)
    for name in order:
        df = tables[name]
        spec = inp.logs[name]
        info, t = _log_info(name, df, spec)
        if info["synthetic"]:
            synthetic_logs.append(name)
            info["generator"] = spec.meta.get("generator")
            info["seed"] = spec.meta.get("seed")
        logs_info[name] = info
        derived = _derived(df, spec.kind, p0)
        for group in _GROUPS:
            rec = _group_record(res, name, df, spec, group, derived, t, info["time_synthesized"])
            if rec is not None:
                records.append(rec)
    return records, logs_info, synthetic_logs


def _log_info(name: str, df, spec):
    """A noise log's condition (checked), row count, time column and synthetic flag; its times [s]."""
    cond = spec.meta.get("condition")
    if cond is None:
        raise InputError("noise logs need 'condition: motors_off' or 'condition: motors_on'",
                         file="bench.yaml", column=f"logs.{name}.condition")
    cond = str(cond)
    if not re.match(r"^[a-z][a-z0-9_]*$", cond):
        raise InputError(f"condition '{cond}' must be a lower-case identifier such as motors_off",
                         file="bench.yaml", column=f"logs.{name}.condition")
    t = df["time_s"].to_numpy(float)
    if len(t) < 2:
        raise InputError("a noise log needs at least 2 samples", file=df.attrs.get("source"))
    headers = df.attrs.get("headers") or {}
    skipped_lines = int(df["skipped_lines"].sum()) if "skipped_lines" in df.columns else None
    info = {"condition": cond, "kind": spec.kind, "format": spec.format, "rows": int(len(df)),
            "time": headers.get("time_s", "time_s"),
            "time_synthesized": "synthesized" in str(headers.get("time_s", "")),
            "synthetic": bool(spec.meta.get("synthetic", False)), "sensors": {}}
    if skipped_lines is not None:
        info["skipped_lines"] = skipped_lines
    return info, t


def _group_record(res: StageResult, name: str, df, spec, group: str, derived: dict, t, synthesized: bool):
    """One sensor group of one log: its channels, the held-sample pattern and the true samples' rows,
    times [s] and values (None when the log has none of the group's channels).

    A constant channel is a sensor that was not logged: an extra channel is skipped with a warning,
    a channel the stage needs is an InputError.
    """
    import numpy as np

    headers = df.attrs.get("headers") or {}
    source = df.attrs.get("source") or str(spec.path)
    cond = str(spec.meta.get("condition"))
    chans = []
    for ch in _CHANNELS + _EXTRA:
        sensor, axis, kind, col = ch[:4]
        if kind != spec.kind or _GROUP_OF[sensor] != group:
            continue
        if col in derived:
            x = np.asarray(derived[col], float)
        elif col in df.columns and col != "altitude_eq2105_m":
            x = df[col].to_numpy(float)
        else:
            continue
        chans.append((ch, x))
    if not chans:
        return None
    det = [c for c in df.columns if re.match(_GROUPS[group], c)] or [chans[0][0][3]]
    V = np.column_stack([df[c].to_numpy(float) if c in df.columns else dict((ch[3], x) for ch, x in chans)[c]
                         for c in det])
    kept = []
    for ch, x in chans:          # a constant channel is a sensor that was not logged: say so
        fin = x[np.isfinite(x)]
        if len(fin) >= 2 and np.all(fin == fin[0]):
            src_col = _source_column(ch[3], df)
            msg = (f"column '{headers.get(src_col, src_col)}' is constant ({fin[0]:g} on all {len(fin)} "
                   f"rows): the {group} was not logged; no noise can be identified from it (remove the "
                   f"log entry, or pick another instance or topic)")
            if ch in _EXTRA and any(c2 not in _EXTRA for c2, _ in chans if c2 is not ch):
                res.warnings.append(f"log {name}: {msg}; channel {ch[3]} skipped")
                continue
            raise InputError(msg, file=source, column=headers.get(src_col, src_col))
        kept.append((ch, x))
    hs = held_samples(V)
    rows = np.flatnonzero(hs["new"])
    return {"log": name, "group": group, "cond": cond, "rows": rows, "V": V[rows], "t": t[rows],
            "chans": kept, "held": hs, "det": det, "source": source, "spec": spec, "synthesized": synthesized}


def _remove_duplicates(res: StageResult, records: list, logs_info: dict) -> None:
    """The same physical record given twice (a .BIN and its CSV extract, or one file listed twice): the
    samples of the later entry that repeat the earlier one are removed before anything is pooled."""
    for j, rb in enumerate(records):
        for ra in records[:j]:
            if ra["group"] != rb["group"] or ra["log"] == rb["log"] or not len(rb["rows"]):
                continue
            dup = duplicate_rows(ra["V"], rb["V"])
            if dup is None:
                continue
            nd = int(dup.sum())
            if ra["cond"] != rb["cond"]:
                raise InputError(f"the {rb['group']} samples of log {rb['log']} repeat {nd} samples of log "
                                 f"{ra['log']}: the same record is given as {ra['cond']} and {rb['cond']}",
                                 file="bench.yaml", column=f"logs.{rb['log']}")
            res.warnings.append(f"log {rb['log']}: {nd} of its {len(rb['rows'])} {rb['group']} samples repeat "
                                f"log {ra['log']} (the same record given twice, e.g. as .BIN and as its CSV "
                                f"extract): counted once, from {ra['log']}")
            logs_info[rb["log"]].setdefault("duplicates", {})[rb["group"]] = {"of": ra["log"], "samples": nd}
            keep = ~dup
            rb["rows"], rb["V"], rb["t"] = rb["rows"][keep], rb["V"][keep], rb["t"][keep]


def _segments(res: StageResult, records: list, logs_info: dict, cfg: dict):
    """Each record's time base: contiguous segments (gaps split, short ones dropped), per-sensor
    timing in ``logs_info`` and its warnings.

    Returns
    -------
    tuple
        ``(groups, unmeasured)``: (sensor, axis, condition) -> list of segments ``{x, rate [Hz], log,
        ...}``, and the logs whose time was synthesized.
    """
    groups: dict = {}   # (sensor, axis, condition) -> list of dicts {x, rate, log}
    unmeasured = []
    timing_warnings: dict = {}      # (log, text) -> sensor groups: one warning for sensors sharing a clock
    for rec in records:
        info = logs_info[rec["log"]]
        if len(rec["rows"]) < 2:
            info["sensors"][rec["group"]] = {"samples": int(len(rec["rows"])), "used": False}
            continue
        tb, segs, dropped = _time_base(rec, cfg)
        si = _sensor_timing(rec, info, tb, segs, dropped)
        _timing_warnings(res, rec, info, si, tb, segs, dropped, cfg, unmeasured, timing_warnings)
        _add_segments(groups, rec, info, tb, segs)
    for (name, text), grps in timing_warnings.items():
        res.warnings.append(f"log {name} ({', '.join(grps)}): {text}")
    return groups, unmeasured


def _time_base(rec: dict, cfg: dict):
    """``(tb, segs, dropped)``: the record's time base and its segments kept and dropped (row ranges)."""
    name, spec = rec["log"], rec["spec"]
    declared = spec.meta.get("rate_hz")
    try:
        gf = float(spec.meta.get("gap_factor", cfg["gap_factor"]))
    except (TypeError, ValueError):
        raise InputError("gap_factor must be a number", file="bench.yaml", column=f"logs.{name}.gap_factor") from None
    try:
        tb = time_base(rec["t"], gap_factor=gf, nominal_rate=float(declared) if declared else None)
    except InputError as e:
        raise InputError(e.message, file=rec["source"], column="time_s") from None
    segs = [(a, b) for a, b in tb["segments"] if (b - a) >= max(2, cfg["min_seg"] * tb["rate_hz"])]
    dropped = [(a, b) for a, b in tb["segments"] if (a, b) not in segs]
    return tb, segs, dropped


def _sensor_timing(rec: dict, info: dict, tb: dict, segs: list, dropped: list) -> dict:
    """The sensor's timing summary (rate [Hz], steps and jitter [s], gaps, segments) into ``info``;
    the log's headline numbers are its first sensor's."""
    hs = rec["held"]
    si = {"samples": int(len(rec["rows"])), "rate_hz": tb["rate_hz"], "median_dt_s": tb["median_dt_s"],
          "jitter_s": tb["jitter_s"], "jitter_robust_s": tb["jitter_robust_s"],
          "gap_threshold_s": tb["gap_threshold_s"], "max_dev_s": tb["max_dev_s"],
          "duration_s": tb["duration_s"], "gaps": len(tb["gaps"]), "gap_list": tb["gaps"][:20],
          "segments_used": len(segs), "segments_dropped": len(dropped),
          "samples_dropped": int(sum(b - a for a, b in dropped)),
          "longest_segment_s": float(max((b - a) for a, b in tb["segments"]) / tb["rate_hz"]),
          "held_rows": int(info["rows"] - hs["new"].sum()) if hs["held"] else 0,
          "columns": rec["det"], "used": bool(segs)}
    if "rate_error" in tb:
        si["declared_rate_hz"] = tb["nominal_rate_hz"]
        si["rate_error"] = tb["rate_error"]
    info["sensors"][rec["group"]] = si
    if "rate_hz" not in info:           # the log's headline numbers: its first sensor's
        info.update({k: si[k] for k in ("rate_hz", "median_dt_s", "jitter_s", "max_dev_s", "duration_s",
                                        "gaps", "gap_list", "segments_used", "segments_dropped",
                                        "samples_dropped", "longest_segment_s")})
        if "rate_error" in si:
            info["declared_rate_hz"], info["rate_error"] = si["declared_rate_hz"], si["rate_error"]
    return si


def _timing_warnings(res: StageResult, rec: dict, info: dict, si: dict, tb: dict, segs: list, dropped: list,
                     cfg: dict, unmeasured: list, timing_warnings: dict) -> None:
    """Held samples, a rate off the declared one, synthesized time, jitter, gaps, no usable segment."""
    name, group, hs = rec["log"], rec["group"], rec["held"]
    synthesized = rec["synthesized"]
    min_seg = cfg["min_seg"]
    what = f"log {name} ({group})"
    if hs["held"]:
        res.warnings.append(
            f"{what}: {si['held_rows']} of {info['rows']} rows repeat the previous {group} sample on every "
            f"axis ({', '.join(rec['det'])}): the {group} is slower than the file's rows and its value is "
            f"held ({hs['mean_run']:.2f} rows per sample); the {si['samples']} true samples and their "
            f"rate {tb['rate_hz']:.4g} Hz are used")
    if "rate_error" in tb and abs(tb["rate_error"]) > cfg["rate_tol"] and not synthesized:
        res.warnings.append(f"{what}: measured rate {tb['rate_hz']:.4g} Hz differs from the declared "
                            f"{tb['nominal_rate_hz']:.4g} Hz by {100 * tb['rate_error']:+.1f} %")
    if synthesized:
        if f"{name} " not in " ".join(unmeasured) + " ":
            unmeasured.append(f"{name} ({1e3 * tb['median_dt_s']:.3g} ms)")
    elif tb["jitter_s"] > cfg["jit_tol"] * tb["median_dt_s"]:
        timing_warnings.setdefault((name, f"timing jitter {1e3 * tb['jitter_s']:.3g} ms is "
                                    f"{100 * tb['jitter_s'] / tb['median_dt_s']:.0f} % of the {1e3 * tb['median_dt_s']:.3g} ms "
                                    f"step (tolerated: a step is a gap above {1e3 * tb['gap_threshold_s']:.3g} ms)"), []).append(group)
    if tb["gaps"]:
        timing_warnings.setdefault((name, f"{len(tb['gaps'])} gap(s) (longest {max(g['duration_s'] for g in tb['gaps']):.3g} s); "
                                    f"split into {len(tb['segments'])} contiguous segment(s), {len(dropped)} shorter than "
                                    f"{min_seg:g} s dropped ({si['samples_dropped']} samples); nothing interpolated"), []).append(group)
    if not segs:
        res.warnings.append(f"{what}: no contiguous segment of {min_seg:g} s or more; not used")


def _add_segments(groups: dict, rec: dict, info: dict, tb: dict, segs: list) -> None:
    """Each channel's finite pieces of the kept segments (headings unwrapped) into ``groups``."""
    import numpy as np

    for ch, x in rec["chans"]:
        sensor, axis = ch[0], ch[1]
        x = x[rec["rows"]]
        if sensor == "magnetometer":
            pieces = [np.unwrap(x[a:b]) for a, b in segs]
        else:
            pieces = [x[a:b] for a, b in segs]
        pieces = [s for s in pieces if np.all(np.isfinite(s))] or [s[np.isfinite(s)] for s in pieces]
        for s in pieces:
            groups.setdefault((sensor, axis, rec["cond"]), []).append(
                {"x": s, "rate": tb["rate_hz"], "log": rec["log"], "synthesized": rec["synthesized"],
                 "synthetic": info["synthetic"], "step": quantization_step(s)})


def _log_summaries(res: StageResult, logs_info: dict, unmeasured: list, synthetic_logs: list, cfg: dict) -> None:
    """``results["logs"]``, the rate convention, the unmeasured-rate warning and the synthetic-logs check."""
    for info in logs_info.values():
        if "rate_hz" not in info:
            info.update(rate_hz=None, gaps=0, segments_used=0, segments_dropped=0)
    res.results["logs"] = logs_info
    if unmeasured:
        res.warnings.append("rate not measured (no time column; time synthesized from the logger's nominal "
                            "period): " + ", ".join(unmeasured))
    rate_mode, thesis_rate = cfg["rate_mode"], cfg["thesis_rate"]
    res.results["rate_convention"] = (
        f"Pow = sigma^2/f with f = {thesis_rate:g} Hz for every log (settings.noise.rate: thesis, eq. 3.12 as "
        f"the thesis applied it)" if rate_mode == "thesis" else
        "Pow = sigma^2/f with f = each log's measured rate (settings.noise.rate: measured)" if rate_mode == "measured"
        else f"Pow = sigma^2/f with f = {rate_mode:g} Hz (settings.noise.rate)")
    if synthetic_logs:
        gens = sorted({f"{logs_info[n]['generator']} (seed {logs_info[n]['seed']})" for n in synthetic_logs})
        msg = (f"SYNTHETIC noise logs ({', '.join(synthetic_logs)}) made by {', '.join(gens)}: the recovered "
               "powers are a round trip of the generator's noise model, not measurements")
        res.warnings.append(msg)
        res.checks.append(Check("synthetic noise logs", ours=len(synthetic_logs), thesis=None, status="warning",
                                reason=msg))
        res.results["synthetic"] = {"logs": synthetic_logs, "note": msg}


def _channel_stats(groups: dict, cfg: dict) -> dict:
    """sensor -> condition -> axis -> statistics of the pooled segments (:func:`_channel_entry`)."""
    stats: dict = {}
    for (sensor, axis, cond), segs in sorted(groups.items()):
        segs = [s for s in segs if len(s["x"]) >= 2]
        if not segs:
            continue
        stats.setdefault(sensor, {}).setdefault(cond, {})[axis] = _channel_entry(sensor, segs, cfg)
    return stats


def _channel_entry(sensor: str, segs: list, cfg: dict) -> dict:
    """One channel and condition: moments, Pow = sigma^2/f, density, quantization, Welch and Allan."""
    import numpy as np

    q_lsb = cfg["q_lsb"]
    mom = pooled_moments([s["x"] for s in segs])
    n = mom["n"]
    f_meas = float(sum(s["rate"] * len(s["x"]) for s in segs) / n)
    rate_mode = cfg["rate_mode"]
    f_conv = cfg["thesis_rate"] if rate_mode == "thesis" else f_meas if rate_mode == "measured" else rate_mode
    var = mom["var"]
    rel = variance_rel_stderr(n, mom["kurtosis"]) if np.isfinite(mom["kurtosis"]) else float("nan")
    e = {"n": n, "segments": len(segs), "logs": sorted({s["log"] for s in segs}), "mean": mom["mean"],
         "sigma": mom["sigma"], "kurtosis": mom["kurtosis"], "var_rel_stderr": rel,
         "rate_measured_hz": f_meas, "rate_used_hz": f_conv,
         "pow": var / f_conv, "pow_measured_rate": var / f_meas, "density": math.sqrt(var / f_conv),
         "synthetic": any(s["synthetic"] for s in segs), "time_synthesized": any(s["synthesized"] for s in segs)}
    if sensor == "magnetometer":
        e["mean"] = float(math.atan2(math.sin(mom["mean"]), math.cos(mom["mean"])))
    steps = [s["step"] for s in segs if s["step"]]
    if steps:
        step = float(np.median(steps))
        e["step"] = step
        e["sigma_lsb"] = mom["sigma"] / step
        if e["sigma_lsb"] >= q_lsb:
            e["pow_analog_sheppard"] = max(var - step ** 2 / 12, 0.0) / f_conv
    w = welch_psd([s["x"] for s in segs], f_meas, segment_s=cfg["welch_s"])
    if w is not None:
        f, psd, nper = w
        lvl = white_level(f, psd, f_meas)
        low = white_level(f, psd, f_meas, band=(0.0, 0.2), skip_bins=2)
        e["welch"] = {"f_hz": f.tolist(), "psd": psd.tolist(), "nperseg": nper, "level_one_sided": lvl,
                      "pow_two_sided": lvl / 2, "ratio_to_variance": lvl / (2 * var / f_meas),
                      "level_low_one_sided": low, "low_ratio_to_variance": low / (2 * var / f_meas)}
    longest = max(segs, key=lambda s: len(s["x"]))
    if len(longest["x"]) >= 8:
        e["allan"] = allan_parameters(longest["x"], longest["rate"], tau_max_fraction=cfg["tau_frac"])
        e["allan"]["log"] = longest["log"]
    return e


def _leaf_note(e: dict, logs_info: dict, extra: str = "") -> str:
    parts = [f"Pow = sigma^2/f, f = {e['rate_used_hz']:.4g} Hz (log rate {e['rate_measured_hz']:.4g} Hz"
             + (", synthesized time" if e["time_synthesized"] else "") + f"); n = {e['n']}"]
    if e["synthetic"]:
        gens = sorted({f"{logs_info[lg].get('generator')} seed {logs_info[lg].get('seed')}" for lg in e["logs"]
                       if logs_info[lg]["synthetic"]})
        parts.append("SYNTHETIC log (" + ", ".join(gens) + ")")
    if extra:
        parts.append(extra)
    return "; ".join(parts)


def _noise_params(stats: dict, logs_info: dict, q_lsb: float = 0.58) -> dict:
    import numpy as np

    out: dict = {}
    for sensor, by_cond in stats.items():
        if sensor in ("magnetometer_field", "barometer_logger_altitude"):
            continue
        unit = {"accelerometer": "m/s^2", "gyroscope": "rad/s", "magnetometer": "rad", "barometer": "Pa",
                "barometer_altitude": "m"}[sensor]
        pu = _PSD_UNIT[unit]
        base = "barometer" if sensor == "barometer_altitude" else sensor
        pre = "altitude_" if sensor == "barometer_altitude" else ""
        node = out.setdefault(base, {})
        for cond, by_axis in by_cond.items():
            for axis, e in by_axis.items():
                key = axis if sensor in ("accelerometer", "gyroscope") else None
                syn = e["synthetic"]
                rs = e["var_rel_stderr"]
                extra = ""
                if e.get("sigma_lsb") is not None and e["sigma_lsb"] < q_lsb:
                    extra = (f"sigma = {e['sigma_lsb']:.2f} LSB: variance of the quantized counts; the analog "
                             f"noise is not identifiable")
                al = e.get("allan") or {}
                if e.get("white") is False:
                    w = e.get("whiteness") or {}
                    ra = e.get("allan_ratio_to_variance")
                    extra = "; ".join(x for x in (extra, (
                        "NOT WHITE (" + (f"Allan N^2 = {ra:.2g} x sigma^2/f_s, " if ra else "")
                        + f"Welch below 0.2 Nyquist = {w.get('welch_low', float('nan')):.2g} x): sigma^2/f_s "
                        "reproduces the per-sample sigma at f_s but is not the low-frequency density"
                        + ("; that is allan...white_power" if al.get("N") is not None else ""))) if x)
                if al and al.get("N") is None:
                    extra = "; ".join(x for x in (extra, "Allan N " + (al.get("N_reason") or "not identifiable")) if x)
                extra = "; ".join(x for x in (extra, "the simulator and the exports use this value") if x)
                note = _leaf_note(e, logs_info, extra)
                leaves = {
                    f"{pre}spectral_power": quantity(float(f"{e['pow']:.8g}"), pu, stage="noise", synthetic=syn,
                                                     stderr=float(f"{e['pow'] * rs:.3g}") if np.isfinite(rs) else None,
                                                     note=note),
                    f"{pre}noise_density": quantity(float(f"{e['density']:.8g}"), f"{unit}/sqrt(Hz)", stage="noise",
                                                    synthetic=syn, note="sqrt(Pow), same f"),
                    f"{pre}std": quantity(float(f"{e['sigma']:.8g}"), unit, stage="noise", synthetic=syn,
                                          note=f"per-sample sigma at {e['rate_measured_hz']:.4g} Hz"),
                }
                al = e.get("allan")
                if al and al.get("N") is not None:
                    a_node = {"N": quantity(float(f"{al['N']:.8g}"), f"{unit}/sqrt(Hz)", stage="noise", synthetic=syn,
                                            note=f"{al['N_note']} (log rate {e['rate_measured_hz']:.4g} Hz)"),
                              "white_power": quantity(float(f"{al['N'] ** 2:.8g}"), pu, stage="noise", synthetic=syn,
                                                      note="N^2: the white-noise density read from the Allan "
                                                           "deviation at tau = 1 s (equals spectral_power for white "
                                                           "noise); not used by the simulator or the exports "
                                                           "(docs/sensors.md)")}
                    if al.get("B") is not None:
                        a_node["B"] = quantity(float(f"{al['B']:.8g}"), unit, stage="noise", synthetic=syn,
                                               note=f"bias instability: flat minimum/0.664 at tau = {al['B_tau_s']:.3g} s")
                    if al.get("K") is not None:
                        a_node["K"] = quantity(float(f"{al['K']:.8g}"), f"{unit}/sqrt(s)", stage="noise",
                                               synthetic=syn, note="rate random walk (AVAR K^2 tau/3 term)")
                    if al.get("B") is None or al.get("K") is None:
                        a_node["N"]["note"] += "; " + (al.get("B_reason") or al.get("K_reason") or "")
                    leaves[f"{pre}allan"] = a_node
                for lk, lv in leaves.items():
                    tgt = node.setdefault(lk, {})
                    if key is None:
                        tgt[cond] = lv
                    else:
                        tgt.setdefault(cond, {})[key] = lv
    g = stats.get("gyroscope", {}).get("motors_off", {})
    ks = [g[a]["allan"]["K"] for a in AXES if a in g and g[a].get("allan") and g[a]["allan"].get("K") is not None]
    if "gyroscope" in out:
        if len(ks) == 3:
            out["gyroscope"]["bias_random_walk"] = quantity(float(f"{max(ks):.8g}"), "rad/s/sqrt(s)", stage="noise",
                                                            note="largest Allan K of the motors-off axes")
    return out


def _thesis_value(sensor: str, cond: str, axis: str):
    t = THESIS.get(sensor, {}).get(cond)
    if t is None:
        return None
    vals, digits = t
    i = AXES.index(axis) if axis in AXES else 0
    return vals[i], digits[i]


def _noise_checks(res: StageResult, stats: dict, thesis: bool, tol: float, q_lsb: float, logs_info):
    to_thesis = {"accelerometer": 1.0, "gyroscope": 1 / DEG ** 2, "magnetometer": 1 / DEG ** 2, "barometer": 1.0,
                 "barometer_altitude": 1.0}
    for sensor, by_cond in stats.items():
        for cond, by_axis in by_cond.items():
            for axis, e in by_axis.items():
                lbl = f"{sensor.replace('_', ' ')} {axis if axis in AXES or sensor == 'magnetometer' else ''} " \
                      f"{cond.replace('_', ' ')}".replace("  ", " ")
                if thesis and sensor in to_thesis:
                    tv = _thesis_value(sensor, cond, axis)
                    if tv is not None:
                        ours = e["pow"] * to_thesis[sensor]
                        rs = e["var_rel_stderr"]
                        c = compare(f"Table {THESIS[sensor]['table']} {lbl}", ours, tv[0], THESIS[sensor]["unit"],
                                    rel=tol, reason_if_differs=(
                                        f"off by {100 * (ours / tv[0] - 1):+.1f} % (sampling stderr "
                                        f"{100 * rs:.1f} % for n = {e['n']}); f = {e['rate_used_hz']:.4g} Hz"))
                        if c.status == "matches":
                            c.reason = (f"within {100 * tol:.0f} % ({100 * (ours / tv[0] - 1):+.1f} %; sampling "
                                        f"stderr {100 * rs:.1f} %)")
                        if e["synthetic"]:
                            # the logs were drawn from these very tables: agreement tests the stage, not the sensor
                            gens = sorted({str(logs_info[lg].get("generator") or "a generator") for lg in e["logs"]
                                           if logs_info[lg]["synthetic"]})
                            c.name += " (round trip)"
                            c.reason = (f"round trip of {', '.join(gens)}, not a measurement: the log was drawn from "
                                        f"this table; " + c.reason)
                            if c.status == "matches":
                                c.status = "info"
                        res.checks.append(c)
                sl = e.get("sigma_lsb")
                if sl is not None and sl < q_lsb:
                    msg = (f"{lbl}: sigma = {sl:.2f} LSB of the {e['step']:.4g} step: below {q_lsb:g} LSB the "
                           f"variance of the counts depends on where the zero falls between two ADC levels "
                           f"(from ~sigma_analog^2 up to LSB^2/4); the number is the counts' variance and the "
                           f"analog noise density is not identifiable from this log")
                    # the limit is the stage's setting, not a number the thesis prints: no "thesis" value
                    res.checks.append(Check(f"quantization {lbl}", ours=sl, thesis=None, unit="LSB",
                                            status="warning",
                                            reason=msg + f" (limit {q_lsb:g} LSB: the stage setting "
                                                         f"quantization_sigma_lsb, not a thesis value)"))
                    res.warnings.append(msg)
                wl = e.get("welch")
                al = e.get("allan") or {}
                if wl is not None:
                    r, rl = wl["ratio_to_variance"], wl["low_ratio_to_variance"]
                    ra = (al["N"] ** 2 / (e["sigma"] ** 2 / e["rate_measured_hz"])) if al.get("N") else None
                    e["allan_ratio_to_variance"] = ra
                    if ra is not None and abs(math.log(ra)) <= 3 * 2 * al.get("N_rel_err", 0.0):
                        ra = None          # not significant for this record length
                    bad = [x for x in (r, rl, ra) if x is not None and not 0.7 <= x <= 1.4]
                    e["white"] = not bad
                    e["whiteness"] = {"welch_band": r, "welch_low": rl, "allan": ra}
                    if bad:
                        msg = (f"{lbl}: not white: Welch level / (2 sigma^2/f_s) = {r:.2f} (band), {rl:.2f} "
                               f"(below 0.2 Nyquist)" + (f", Allan N^2 / (sigma^2/f_s) = {ra:.2f}" if ra else "") +
                               "; the noise is filtered, coloured or drifting, so sigma^2/f_s is not the "
                               "low-frequency density")
                        res.warnings.append(msg)
                        # white noise gives 1, a property of white noise, not a number the thesis prints
                        res.checks.append(Check(f"whiteness {lbl}", ours=max(bad, key=lambda x: abs(math.log(x))),
                                                thesis=None, status="warning",
                                                reason=msg + " (white noise gives 1)"))
                al = e.get("allan")
                if al is not None and al.get("B") is None and sensor not in ("magnetometer_field",
                                                                             "barometer_logger_altitude"):
                    res.checks.append(Check(f"Allan B/K {lbl}", ours=None, thesis=None, status="info",
                                            reason=al.get("B_reason") or ""))


def _summary_table(stats: dict):
    import numpy as np
    import pandas as pd

    rows = []
    for sensor, by_cond in stats.items():
        for cond, by_axis in by_cond.items():
            for axis, e in by_axis.items():
                al = e.get("allan") or {}
                rows.append({"sensor": sensor, "axis": axis, "condition": cond, "n": e["n"],
                             "rate_measured_Hz": e["rate_measured_hz"], "rate_used_Hz": e["rate_used_hz"],
                             "mean": e["mean"], "sigma": e["sigma"], "pow": e["pow"],
                             "pow_measured_rate": e["pow_measured_rate"], "density": e["density"],
                             "welch_level_one_sided": (e.get("welch") or {}).get("level_one_sided", np.nan),
                             "allan_N": al.get("N") if al.get("N") is not None else np.nan,
                             "allan_B": al.get("B") if al.get("B") is not None else np.nan,
                             "allan_K": al.get("K") if al.get("K") is not None else np.nan,
                             "sigma_lsb": e.get("sigma_lsb", np.nan), "synthetic": e["synthetic"]})
    return pd.DataFrame(rows)
