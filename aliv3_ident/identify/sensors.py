"""Sensors (thesis 3.3): datasheet resolutions and noise powers (3.3.1), noise identification (3.3.2).

Conventions (the design notes, "Noise"):

* The thesis's spectral power ``Pow = sigma**2 / f`` (eq. 3.12) is the two-sided white-noise density;
  the noise density is ``N = sqrt(Pow)`` (units/sqrt(Hz)) and equals the Allan deviation at tau = 1 s;
  a one-sided Welch PSD of white noise reads ``2 sigma**2 / f_s``.
* ``f`` in ``Pow`` is a choice, stated with every number: ``settings.noise.rate`` is ``measured``
  (each log's own rate, the default), ``thesis`` (``sensors.sample_rate``, 50 Hz: the thesis divides
  by 50 Hz for every sensor, also for the 10 Hz compass and 20 Hz barometer loggers) or a number in Hz.
  Welch and Allan always use the log's measured rate.
* Datasheet values live in ``bench.yaml`` ``sensors.datasheet`` in the units the datasheet prints;
  :func:`parse_datasheet` converts them to SI.

Stages: :func:`identify_datasheet` (stage ``sensors``) and :func:`identify_noise` (stage ``noise``).
"""

from __future__ import annotations

import math
import re

import numpy as np

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import Check, StageInput, StageResult, compare, quantity

DEG = math.pi / 180.0
AXES = ("x", "y", "z")
CONDITIONS = ("motors_off", "motors_on")
DATASHEET_KEY = "sensors.datasheet"

# Thesis Tables 3.11-3.15 (and eqs. 3.9-3.11) as printed, in the thesis's units, with printed decimals.
THESIS = {
    "resolution": {"accelerometer": (0.02395, 5, "m/s^2"), "gyroscope": (0.4028, 4, "deg/s")},
    "accelerometer": {"theoretical": ([2.1653e-6, 2.1653e-6, 8.6612e-6], [10, 10, 10]),
                      "motors_off": ([3.3103e-6, 2.7038e-6, 1.0384e-5], [10, 10, 9]),
                      "motors_on": ([0.0212, 0.013, 0.0186], [4, 3, 4]), "unit": "(m/s^2)^2/Hz",
                      "table": "3.11"},
    "gyroscope": {"theoretical": ([3.2e-3, 3.2e-3, 1.25e-3], [4, 4, 5]),
                  "motors_off": ([3.1921e-4, 6.6720e-4, 5.5948e-4], [8, 8, 8]),
                  "motors_on": ([0.2024, 0.0799, 0.1009], [4, 4, 4]), "unit": "(deg/s)^2/Hz", "table": "3.12"},
    "magnetometer": {"motors_off": ([0.0023], [4]), "motors_on": ([0.0500], [4]), "unit": "deg^2/Hz",
                     "table": "3.13"},
    "barometer": {"theoretical": ([0.5], [1]), "motors_off": ([0.1663], [4]), "motors_on": ([0.4269], [4]),
                  "unit": "Pa^2/Hz", "table": "3.14"},
    "barometer_altitude": {"theoretical": ([0.0032], [4]), "motors_off": ([0.0012], [4]),
                           "motors_on": ([0.0030], [4]), "unit": "m^2/Hz", "table": "3.15"},
}

# ------------------------------------------------------------------------------------ datasheet

# datasheet unit (lower-case, spaces removed) -> (kind, factor to SI); 'g' factors are multiplied by the
# datasheet's own g (eq. 3.9 uses 9.81 m/s^2).
_DS_UNITS = {
    "v": ("V", 1.0), "mv": ("V", 1e-3),
    "v/g": ("V/(m/s^2)", 1.0), "mv/g": ("V/(m/s^2)", 1e-3),
    "v/(deg/s)": ("V/(rad/s)", 1.0 / DEG), "mv/(deg/s)": ("V/(rad/s)", 1e-3 / DEG),
    "mv/(°/s)": ("V/(rad/s)", 1e-3 / DEG), "v/(°/s)": ("V/(rad/s)", 1.0 / DEG),
    "v/(rad/s)": ("V/(rad/s)", 1.0), "mv/(rad/s)": ("V/(rad/s)", 1e-3),
    "g": ("m/s^2", 1.0), "m/s^2": ("m/s^2", 1.0),
    "ug/sqrt(hz)": ("m/s^2/sqrt(Hz)", 1e-6), "µg/sqrt(hz)": ("m/s^2/sqrt(Hz)", 1e-6),
    "mg/sqrt(hz)": ("m/s^2/sqrt(Hz)", 1e-3), "g/sqrt(hz)": ("m/s^2/sqrt(Hz)", 1.0),
    "m/s^2/sqrt(hz)": ("m/s^2/sqrt(Hz)", 1.0),
    "deg/s": ("rad/s", DEG), "°/s": ("rad/s", DEG), "rad/s": ("rad/s", 1.0),
    "(deg/s)/s": ("rad/s^2", DEG), "(°/s)/s": ("rad/s^2", DEG),
    "hz": ("Hz", 1.0),
    "pa": ("Pa", 1.0), "hpa": ("Pa", 100.0), "mbar": ("Pa", 100.0), "kpa": ("Pa", 1000.0),
    "m": ("m", 1.0), "cm": ("m", 0.01),
    "deg": ("rad", DEG), "°": ("rad", DEG), "rad": ("rad", 1.0),
    "gauss": ("T", 1e-4), "mgauss": ("T", 1e-7), "milli-gauss": ("T", 1e-7), "ut": ("T", 1e-6), "t": ("T", 1.0),
    "counts/gauss": ("counts/T", 1e4), "lsb/gauss": ("counts/T", 1e4),
    "db": ("dB", 1.0), "bits": ("1", 1.0), "1": ("1", 1.0),
}


def _ds_value(node, want: str, *, key: str, g: float = 9.81, n: int | None = None, required=True):
    """A datasheet entry ``{value, unit}`` (value scalar or per-axis list) in SI, checked against ``want``."""
    if node is None:
        if required:
            raise InputError("missing datasheet value", file="bench.yaml", column=key)
        return None
    if not isinstance(node, dict) or "value" not in node or "unit" not in node:
        raise InputError("expected {value, unit} as printed in the datasheet", file="bench.yaml", column=key)
    unit = str(node["unit"]).strip()
    u = unit.lower().replace(" ", "").replace("√", "sqrt").replace("²", "^2").replace("μ", "µ")
    if u not in _DS_UNITS:
        raise InputError(f"unknown datasheet unit '{unit}' (known: {', '.join(sorted(_DS_UNITS))})",
                         file="bench.yaml", column=key)
    kind, fac = _DS_UNITS[u]
    if u in ("g", "v/g", "mv/g") or u.endswith("g/sqrt(hz)"):
        fac = fac * g if u == "g" or u.endswith("sqrt(hz)") else fac / g
    if kind != want:
        raise InputError(f"unit '{unit}' is not a {want} unit", file="bench.yaml", column=key)
    val = node["value"]
    try:
        arr = np.asarray(val, dtype=float) * fac
    except (TypeError, ValueError):
        raise InputError(f"'{val}' is not a number or a list of numbers", file="bench.yaml", column=key) from None
    if n is not None:
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        if arr.shape != (n,):
            raise InputError(f"expected one value or {n} values (x, y, z)", file="bench.yaml", column=key)
        return arr
    if arr.ndim != 0:
        return arr
    return float(arr)


def parse_datasheet(ds: dict, *, key: str = DATASHEET_KEY) -> dict:
    """Convert the ``sensors.datasheet`` block of bench.yaml to SI.

    Returns a dict with ``adc`` (bits, reference_voltage V, lsb V), ``accelerometer`` (sensitivity
    V/(m/s^2) per axis, noise_density m/s^2/sqrt(Hz) per axis, g m/s^2, range m/s^2),
    ``gyroscope`` (sensitivity V/(rad/s), noise_rms V, range rad/s, parts), ``magnetometer``
    (counts_per_T, resolution T, snr dB) and ``barometer`` (noise Pa, noise_altitude m, resolution Pa,
    resolution_altitude m).  Sensors missing from the block are missing from the result.
    """
    if not isinstance(ds, dict):
        raise InputError("sensors.datasheet must be a mapping", file="bench.yaml", column=key)
    out: dict = {}
    adc = ds.get("adc")
    if adc is not None:
        try:
            bits = int(adc.get("bits"))
        except (TypeError, ValueError, AttributeError):
            raise InputError("adc.bits must be an integer", file="bench.yaml", column=f"{key}.adc.bits") from None
        vref = _ds_value(adc.get("reference_voltage"), "V", key=f"{key}.adc.reference_voltage")
        out["adc"] = {"bits": bits, "reference_voltage": vref, "lsb": vref / 2 ** bits,
                      "source": adc.get("source", "")}
    acc = ds.get("accelerometer")
    if acc is not None:
        g = _ds_value(acc.get("g"), "m/s^2", key=f"{key}.accelerometer.g", required=False)
        g = 9.80665 if g is None else g
        k = f"{key}.accelerometer"
        sens = _ds_value(acc.get("sensitivity"), "V/(m/s^2)", key=f"{k}.sensitivity", g=g, n=3)
        v_spec = _ds_value(acc.get("sensitivity_supply"), "V", key=f"{k}.sensitivity_supply", required=False)
        v_sup = _ds_value(acc.get("supply"), "V", key=f"{k}.supply", required=False)
        if (v_spec is None) != (v_sup is None):
            raise InputError("give both sensitivity_supply (the supply of the datasheet's sensitivity) and supply "
                             "(the board's), or neither", file="bench.yaml", column=f"{k}.supply")
        out["accelerometer"] = {
            "part": str(acc.get("part", "")), "g": g,
            "sensitivity_datasheet": sens,
            # a ratiometric sensor's sensitivity scales with its supply
            "sensitivity": sens * (v_sup / v_spec) if v_spec else sens,
            "supply": v_sup, "sensitivity_supply": v_spec,
            "noise_density": _ds_value(acc.get("noise_density"), "m/s^2/sqrt(Hz)", key=f"{k}.noise_density",
                                       g=g, n=3, required=False),
            "range": _ds_value(acc.get("range"), "m/s^2", key=f"{k}.range", g=g, required=False),
            "zero_output": _ds_value(acc.get("zero_output"), "V", key=f"{k}.zero_output", n=3, required=False),
            "source": str(acc.get("source", "")),
        }
    gyr = ds.get("gyroscope")
    if gyr is not None:
        k = f"{key}.gyroscope"
        parts = gyr.get("part", "")
        out["gyroscope"] = {
            "part": [str(p) for p in parts] if isinstance(parts, list) else [str(parts)] * 3,
            "sensitivity": _ds_value(gyr.get("sensitivity"), "V/(rad/s)", key=f"{k}.sensitivity", n=3),
            "noise_rms": _ds_value(gyr.get("noise_rms"), "V", key=f"{k}.noise_rms", n=3, required=False),
            "range": _ds_value(gyr.get("range"), "rad/s", key=f"{k}.range", required=False),
            "zero_output": _ds_value(gyr.get("zero_output"), "V", key=f"{k}.zero_output", n=3, required=False),
            "source": str(gyr.get("source", "")),
        }
    mag = ds.get("magnetometer")
    if mag is not None:
        k = f"{key}.magnetometer"
        out["magnetometer"] = {
            "part": str(mag.get("part", "")),
            "counts_per_T": _ds_value(mag.get("gain"), "counts/T", key=f"{k}.gain", required=False),
            "resolution": _ds_value(mag.get("resolution"), "T", key=f"{k}.resolution", required=False),
            "snr_dB": _ds_value(mag.get("signal_to_noise"), "dB", key=f"{k}.signal_to_noise", required=False),
            "source": str(mag.get("source", "")),
        }
    baro = ds.get("barometer")
    if baro is not None:
        k = f"{key}.barometer"
        out["barometer"] = {
            "part": str(baro.get("part", "")),
            "noise": _ds_value(baro.get("noise"), "Pa", key=f"{k}.noise", required=False),
            "noise_altitude": _ds_value(baro.get("noise_altitude"), "m", key=f"{k}.noise_altitude", required=False),
            "resolution": _ds_value(baro.get("resolution"), "Pa", key=f"{k}.resolution", required=False),
            "resolution_altitude": _ds_value(baro.get("resolution_altitude"), "m",
                                             key=f"{k}.resolution_altitude", required=False),
            "source": str(baro.get("source", "")),
        }
    return out


def adc_resolution(reference_voltage: float, bits: int, sensitivity):
    """Resolution of an analog sensor read by an ADC (eqs. 3.9-3.11): ``Vref / (2**bits * S)``.

    ``sensitivity`` in V per SI unit gives the resolution in that SI unit (m/s^2 or rad/s).
    """
    return reference_voltage / (2 ** bits * np.asarray(sensitivity, dtype=float))


def white_power(sigma, rate: float):
    """Thesis eq. 3.12: ``Pow = sigma**2 / f`` (two-sided white-noise density, units^2/Hz)."""
    return np.asarray(sigma, dtype=float) ** 2 / float(rate)


def altitude_from_pressure(p, p0: float = 101325.0, exponent: float = 1 / 5.255, scale: float = 44330.0):
    """Altitude above the ``p0`` level in m (up) from pressure in Pa; eq. 2.105 gives ``Z = -altitude``."""
    return scale * (1.0 - (np.asarray(p, dtype=float) / p0) ** exponent)


def altitude_sensitivity(p: float, p0: float = 101325.0, exponent: float = 1 / 5.255, scale: float = 44330.0):
    """|d altitude / d p| in m/Pa at pressure ``p`` (eq. 2.105)."""
    return scale * exponent * (p / p0) ** exponent / p


def heading_from_mag(mx, my):
    """Heading in rad of a level magnetometer: ``atan2(-my, mx)`` (APM_Compass ``Calculate(0, 0)``)."""
    return np.arctan2(-np.asarray(my, float), np.asarray(mx, float))


# ------------------------------------------------------------------------------------ time base

def time_base(t, *, gap_factor: float = 1.5, nominal_rate: float | None = None) -> dict:
    """Sample rate, jitter and gaps of a time column (s).

    A step longer than ``gap_factor`` times the median step is a gap; the record is split there into
    contiguous segments (never interpolated).  Returns ``rate_hz`` (1 / mean step inside segments),
    ``median_dt_s``, ``jitter_s`` (std of the steps inside segments), ``max_dev_s``, ``gaps`` (list of
    ``{after_s, duration_s, missing}``), ``segments`` (list of ``(start, stop)`` index pairs),
    and ``rate_error`` (relative, against ``nominal_rate`` when given).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise InputError("a time series needs at least 2 samples")
    dt = np.diff(t)
    if np.any(~np.isfinite(dt)) or np.any(dt <= 0):
        i = int(np.flatnonzero(~(dt > 0))[0]) + 1
        raise InputError(f"time must increase (sample {i + 1}: {t[i]:g} s after {t[i - 1]:g} s)")
    med = float(np.median(dt))
    is_gap = dt > gap_factor * med
    inside = dt[~is_gap]
    cuts = np.flatnonzero(is_gap) + 1
    bounds = np.concatenate([[0], cuts, [len(t)]])
    segments = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
    gaps = [{"after_s": float(t[i]), "duration_s": float(dt[i]), "missing": int(round(dt[i] / med)) - 1}
            for i in np.flatnonzero(is_gap)]
    mean_dt = float(np.mean(inside)) if len(inside) else med
    out = {"rate_hz": 1.0 / mean_dt, "median_dt_s": med, "jitter_s": float(np.std(inside)) if len(inside) else 0.0,
           "max_dev_s": float(np.max(np.abs(inside - med))) if len(inside) else 0.0,
           "gaps": gaps, "segments": segments, "n": int(len(t)), "duration_s": float(t[-1] - t[0]),
           "covered_s": float(sum(t[b - 1] - t[a] + mean_dt for a, b in segments))}
    if nominal_rate:
        out["nominal_rate_hz"] = float(nominal_rate)
        out["rate_error"] = out["rate_hz"] / float(nominal_rate) - 1.0
    return out


# ------------------------------------------------------------------------------------ statistics

def pooled_moments(segments) -> dict:
    """Mean, pooled variance (each segment's own mean removed), kurtosis and sample count."""
    segs = [np.asarray(s, float) for s in segments if len(s) >= 2]
    if not segs:
        raise ValueError("no segment with 2 or more samples")
    n = sum(len(s) for s in segs)
    dof = sum(len(s) - 1 for s in segs)
    dev = np.concatenate([s - s.mean() for s in segs])
    var = float(np.sum(dev ** 2) / dof)
    m4 = float(np.mean(dev ** 4))
    kurt = m4 / var ** 2 if var > 0 else float("nan")
    return {"n": int(n), "mean": float(np.concatenate(segs).mean()), "var": var, "sigma": math.sqrt(var),
            "kurtosis": kurt}


def variance_rel_stderr(n: int, kurtosis: float = 3.0) -> float:
    """Relative standard error of a sample variance: ``sqrt((kurtosis - 1) / n)`` (sqrt(2/n) if Gaussian)."""
    return math.sqrt(max(kurtosis - 1.0, 0.0) / n)


def quantization_step(x, *, max_unique_fraction: float = 0.5):
    """The step of a quantized signal (smallest spacing of its distinct values), or None if not quantized."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    u = np.unique(x)
    if len(u) < 2 or len(u) > max_unique_fraction * len(x):
        return None
    step = float(np.min(np.diff(u)))
    if step <= 0:
        return None
    k = (u - u[0]) / step
    if np.max(np.abs(k - np.round(k))) > 0.02:
        return None
    return step


def welch_psd(segments, rate: float, *, segment_s: float = 10.0):
    """One-sided Welch PSD (scipy, Hann, 50 % overlap) averaged over segments weighted by length.

    Returns ``(f, psd, nperseg)`` or ``None`` when no segment is long enough (>= 16 samples).
    """
    from scipy.signal import welch

    longest = max(len(s) for s in segments)
    nper = int(2 ** math.floor(math.log2(max(16, min(segment_s * rate, longest)))))
    if nper > longest:
        nper //= 2
    use = [np.asarray(s, float) for s in segments if len(s) >= nper]
    if nper < 16 or not use:
        return None
    acc, wsum = None, 0
    for s in use:
        f, p = welch(s, fs=rate, nperseg=nper, detrend="constant", scaling="density")
        acc = p * len(s) if acc is None else acc + p * len(s)
        wsum += len(s)
    return f, acc / wsum, nper


def white_level(f, psd, rate: float, band=(0.05, 0.9), skip_bins: int = 1) -> float:
    """Mean one-sided PSD over ``band`` (fractions of Nyquist), skipping the first ``skip_bins`` bins
    (DC): the white-noise level (an unbiased average of the Welch estimates)."""
    nyq = rate / 2
    sel = (f >= band[0] * nyq) & (f <= band[1] * nyq)
    sel[:skip_bins] = False
    if not np.any(sel):
        sel = f > 0
    return float(np.mean(psd[sel]))


def allan_parameters(x, rate: float, *, tau_max_fraction: float = 0.1) -> dict:
    """Overlapping Allan deviation (allantools) and the white noise N, bias instability B, rate random walk K.

    * N: the deviation read at tau = 1 s (log-log interpolation; extrapolated along the white -1/2 line
      from the shortest tau when 1 s is outside the computed range, and flagged).
    * B: the flat minimum / 0.664, identified only when the minimum is interior and the curve there has
      left the white-noise line by more than 3 times its relative error.
    * K: from a non-negative fit ``AVAR = N^2/tau + b + K^2 tau/3`` when at least two points after the
      minimum rise with slope >= 0.3 and lie significantly above the white line.

    Taus are octave-spaced up to ``tau_max_fraction`` of the record.  B and K come with a reason when
    not identified (``"record too short ..."``), never NaN.
    """
    import allantools

    x = np.asarray(x, float)
    n = len(x)
    T = n / rate
    m_max = max(1, int(tau_max_fraction * n))
    ms = 2 ** np.arange(0, int(math.floor(math.log2(m_max))) + 1)
    taus_req = ms / rate
    taus, adev, _err, ns = allantools.oadev(x, rate=rate, data_type="freq", taus=taus_req)
    taus, adev = np.asarray(taus, float), np.asarray(adev, float)
    ok = np.isfinite(adev) & (adev > 0)
    taus, adev = taus[ok], adev[ok]
    out = {"taus_s": taus.tolist(), "adev": adev.tolist(), "record_s": T, "tau_max_s": float(taus[-1]) if len(taus) else 0.0}
    if len(taus) < 2:
        out.update(N=None, N_note="too few samples for an Allan deviation",
                   B=None, B_reason=f"record too short for B/K ({T:.3g} s)", K=None,
                   K_reason=f"record too short for B/K ({T:.3g} s)")
        return out
    m = np.round(taus * rate).astype(int)
    edf = np.array([allantools.edf_simple(n, int(mm), 0) for mm in m], float)
    rel = 1.0 / np.sqrt(2.0 * np.maximum(edf, 1.0))
    lt, la = np.log(taus), np.log(adev)
    out["N_rel_err"] = float(np.exp(np.interp(0.0, lt, np.log(rel))))
    if taus[0] <= 1.0 <= taus[-1]:
        N = float(np.exp(np.interp(0.0, lt, la)))
        out["N_note"] = "Allan deviation at tau = 1 s"
    else:
        i = 0 if taus[0] > 1.0 else len(taus) - 1
        N = float(adev[i] * math.sqrt(taus[i]))
        out["N_note"] = f"extrapolated along tau^-1/2 from tau = {taus[i]:.3g} s (1 s outside the computed range)"
    out["N"] = N
    white0 = adev[0] * math.sqrt(taus[0])          # white line through the shortest tau
    ratio = adev / (white0 / np.sqrt(taus))
    excess = ratio > 1.0 + 3.0 * rel
    slope = np.diff(la) / np.diff(lt)
    imin = int(np.argmin(adev))
    short = f"record too short for B/K ({T:.3g} s: the Allan deviation follows the white-noise " \
            f"tau^-1/2 line up to tau = {taus[-1]:.3g} s)"
    if imin < len(taus) - 1 and excess[imin]:
        out["B"] = float(adev[imin] / 0.664)
        out["B_tau_s"] = float(taus[imin])
    elif imin == len(taus) - 1 and not excess[imin]:
        out["B"], out["B_reason"] = None, short
    else:
        out["B"] = None
        out["B_reason"] = (f"record too short for B: no significant flat minimum "
                           f"(minimum at tau = {taus[imin]:.3g} s of {taus[-1]:.3g} s)")
    rising = [j for j in range(imin + 1, len(taus)) if slope[j - 1] >= 0.3 and excess[j]]
    if len(rising) >= 2:
        from scipy.optimize import nnls

        A = np.column_stack([1.0 / taus, np.ones_like(taus), taus / 3.0])
        w = 1.0 / (adev ** 2 * rel)
        coef, _ = nnls(A * w[:, None], adev ** 2 * w)
        out["K"] = float(math.sqrt(coef[2])) if coef[2] > 0 else None
        out["fit"] = {"N": float(math.sqrt(coef[0])), "flat_adev": float(math.sqrt(coef[1])),
                      "K": float(math.sqrt(coef[2]))}
        if out["K"] is None:
            out["K_reason"] = "rate random walk term fitted as zero"
    else:
        out["K"] = None
        out["K_reason"] = short if out["B"] is None else (
            f"record too short for K: no +1/2 slope after the minimum (tau up to {taus[-1]:.3g} s)")
    return out


# ------------------------------------------------------------------------------------ datasheet stage

def _theory(ds: dict, rate: float) -> dict:
    """Resolutions and theoretical powers (SI) from a parsed datasheet at rate ``rate`` (Hz)."""
    out: dict = {"rate_hz": rate}
    adc = ds.get("adc")
    acc, gyr, baro, mag = (ds.get(k) for k in ("accelerometer", "gyroscope", "barometer", "magnetometer"))
    if adc and acc:
        out["accelerometer_resolution"] = adc_resolution(adc["reference_voltage"], adc["bits"], acc["sensitivity"])
    if adc and gyr:
        out["gyroscope_resolution"] = adc_resolution(adc["reference_voltage"], adc["bits"], gyr["sensitivity"])
    if acc and acc.get("noise_density") is not None:
        # thesis Table 3.11: the datasheet density squared is the power (no rate involved)
        out["accelerometer_power"] = np.asarray(acc["noise_density"]) ** 2
    if gyr and gyr.get("noise_rms") is not None:
        sigma = np.asarray(gyr["noise_rms"]) / np.asarray(gyr["sensitivity"])
        out["gyroscope_sigma"] = sigma
        out["gyroscope_power"] = white_power(sigma, rate)
    if baro:
        if baro.get("noise") is not None:
            out["barometer_power"] = float(white_power(baro["noise"], rate))
        if baro.get("noise_altitude") is not None:
            out["barometer_altitude_power"] = float(white_power(baro["noise_altitude"], rate))
    if mag:
        out["magnetometer_resolution"] = mag.get("resolution")
        out["magnetometer_lsb"] = (1.0 / mag["counts_per_T"]) if mag.get("counts_per_T") else None
    return out


def identify_datasheet(inp: StageInput) -> StageResult:
    """Stage ``sensors`` (thesis 3.3.1): resolutions (eqs. 3.9-3.11) and theoretical powers (Tables 3.11-3.15).

    Reads ``bench.yaml`` ``sensors.datasheet``; ``settings.sensors.theoretical_rate`` (default
    ``sensors.sample_rate``, 50 Hz) is the f of ``Pow = sigma^2/f`` for the rms noises
    (gyroscopes, barometer).  The accelerometer's datasheet density is squared directly (thesis).
    """
    from aliv3_ident.ingest.campaign import bench_value

    res = StageResult()
    sens = inp.bench.get("sensors") or {}
    if not isinstance(sens.get("datasheet"), dict):
        res.skipped = "no sensors.datasheet in bench.yaml"
        return res
    ds = parse_datasheet(sens["datasheet"])
    st = inp.settings or {}
    if "theoretical_rate" in st:
        rate = bench_value({"settings": {"sensors": st}}, "settings.sensors.theoretical_rate", "Hz")
    else:
        rate = bench_value(inp.bench, "sensors.sample_rate", "Hz", default=50.0)
    if not isinstance(rate, float) or rate <= 0:
        raise InputError("must be a positive rate in Hz", file="bench.yaml", column="settings.sensors.theoretical_rate")
    th = _theory(ds, rate)
    src = "datasheet in bench.yaml sensors.datasheet"
    conv = f"Pow = sigma^2/f with f = {rate:g} Hz (thesis eq. 3.12 as applied in Tables 3.12-3.15)"
    p: dict = {}
    r = res.results
    r["theoretical_rate_hz"] = rate
    r["datasheet_si"] = _jsonable_ds(ds)
    if "accelerometer_resolution" in th:
        v = th["accelerometer_resolution"]
        r["accelerometer_resolution_m_s2"] = v.tolist()
        p.setdefault("accelerometer", {})["resolution"] = quantity(
            round(float(v[0]), 8) if np.allclose(v, v[0]) else [round(float(a), 8) for a in v], "m/s^2",
            stage="sensors", source=src, note="eq. 3.9: Vref*g/(2^bits*S)")
        acc = ds["accelerometer"]
        ratio = f" (sensitivity {acc['sensitivity'][0] * acc['g']:.3f} V/g at the {acc['supply']:g} V supply)" \
            if acc.get("supply") else ""
        res.checks.append(compare(f"eq. 3.9 accelerometer resolution{ratio}", float(v[0]),
                                  THESIS["resolution"]["accelerometer"][0], "m/s^2", digits=5,
                                  reason_if_differs="datasheet values in bench.yaml differ from the thesis's"))
        printed = float(adc_resolution(ds["adc"]["reference_voltage"], ds["adc"]["bits"],
                                       acc["sensitivity_datasheet"][0]))
        if abs(printed - v[0]) > 1e-9:
            r["accelerometer_resolution_eq39_as_printed_m_s2"] = printed
            res.checks.append(Check(
                "eq. 3.9 as printed: 3.3 V * 9.81 / (4096 * 0.3 V/g)", ours=printed,
                thesis=THESIS["resolution"]["accelerometer"][0], unit="m/s^2", status="differs",
                reason=f"the printed operands give {printed:.5f} m/s^2, not the printed result 0.02395; 0.02395 is "
                       f"3.0 V*9.81/(4096*0.3 V/g), i.e. the XL335B's 0.3 V/g specified at 3 V scaled "
                       f"ratiometrically to the 3.3 V supply (0.33 V/g) - used here (bench.yaml "
                       f"sensors.datasheet.accelerometer.supply)"))
    if "gyroscope_resolution" in th:
        v = th["gyroscope_resolution"]
        r["gyroscope_resolution_rad_s"] = v.tolist()
        p.setdefault("gyroscope", {})["resolution"] = quantity(
            round(float(v[0]), 9) if np.allclose(v, v[0]) else [round(float(a), 9) for a in v], "rad/s",
            stage="sensors", source=src, note=f"eqs. 3.10-3.11: Vref/(2^bits*S) = {v[0] / DEG:.4f} deg/s")
        for ax, vv, eq in zip(AXES, v, ("3.10", "3.10", "3.11")):
            res.checks.append(compare(f"eq. {eq} gyroscope {ax} resolution", vv / DEG, THESIS["resolution"]["gyroscope"][0],
                                      "deg/s", digits=4, reason_if_differs="datasheet values in bench.yaml differ"))
    if "accelerometer_power" in th:
        v = th["accelerometer_power"]
        p.setdefault("accelerometer", {}).setdefault("spectral_power", {})["theoretical"] = {
            ax: quantity(float(f"{vv:.8g}"), "(m/s^2)^2/Hz", stage="sensors", source=src,
                         note="datasheet noise density squared (thesis Table 3.11); no rate involved")
            for ax, vv in zip(AXES, v)}
        p["accelerometer"]["noise_density"] = {"theoretical": {
            ax: quantity(float(f"{math.sqrt(vv):.8g}"), "m/s^2/sqrt(Hz)", stage="sensors", source=src)
            for ax, vv in zip(AXES, v)}}
        t, d = THESIS["accelerometer"]["theoretical"]
        for ax, vv, tt, dd in zip(AXES, v, t, d):
            res.checks.append(compare(f"Table 3.11 accelerometer {ax} theoretical", vv, tt, "(m/s^2)^2/Hz", digits=dd))
    if "gyroscope_power" in th:
        v = th["gyroscope_power"]
        p.setdefault("gyroscope", {}).setdefault("spectral_power", {})["theoretical"] = {
            ax: quantity(float(f"{vv:.8g}"), "(rad/s)^2/Hz", stage="sensors", source=src,
                         note=f"(noise_rms/sensitivity)^2/f, {conv}") for ax, vv in zip(AXES, v)}
        p["gyroscope"]["noise_density"] = {"theoretical": {
            ax: quantity(float(f"{math.sqrt(vv):.8g}"), "rad/s/sqrt(Hz)", stage="sensors", source=src)
            for ax, vv in zip(AXES, v)}}
        t, d = THESIS["gyroscope"]["theoretical"]
        for ax, vv, tt, dd in zip(AXES, v, t, d):
            res.checks.append(compare(f"Table 3.12 gyroscope {ax} theoretical", vv / DEG ** 2, tt, "(deg/s)^2/Hz",
                                      digits=dd))
    if "barometer_power" in th:
        v = th["barometer_power"]
        p.setdefault("barometer", {}).setdefault("spectral_power", {})["theoretical"] = quantity(
            float(f"{v:.8g}"), "Pa^2/Hz", stage="sensors", source=src, note=f"noise^2/f, {conv}")
        res.checks.append(compare("Table 3.14 barometer theoretical", v, THESIS["barometer"]["theoretical"][0][0],
                                  "Pa^2/Hz", digits=1))
    if "barometer_altitude_power" in th:
        v = th["barometer_altitude_power"]
        p.setdefault("barometer", {})["altitude_spectral_power"] = {"theoretical": quantity(
            float(f"{v:.8g}"), "m^2/Hz", stage="sensors", source=src, note=f"altitude noise^2/f, {conv}")}
        res.checks.append(compare("Table 3.15 barometer altitude theoretical", v,
                                  THESIS["barometer_altitude"]["theoretical"][0][0], "m^2/Hz", digits=4))
        b = ds["barometer"]
        if b.get("noise") is not None:
            p0 = bench_value(inp.bench, "conditions.sea_level_pressure", "Pa", default=101325.0)
            k = altitude_sensitivity(p0, p0)
            res.checks.append(Check("Table 3.10: 0.05 hPa noise through eq. 2.105 vs the printed 0.4 m",
                                    ours=b["noise"] * k, thesis=b["noise_altitude"], unit="m", status="info",
                                    reason=f"|dZ/dp| = {k:.5f} m/Pa at {p0:g} Pa; the datasheet rounds to 0.4 m"))
    if "magnetometer_lsb" in th or "magnetometer_resolution" in th:
        m = p.setdefault("magnetometer", {})
        if th.get("magnetometer_resolution") is not None:
            m["resolution"] = quantity(th["magnetometer_resolution"], "T", stage="sensors", source=src,
                                       note="datasheet resolution (Table 3.9, 7 milli-gauss)")
        res.checks.append(Check("Table 3.13 magnetometer theoretical heading power", ours=None, thesis=None,
                                unit="deg^2/Hz", status="info",
                                reason="the datasheet gives a 70 dB signal-to-noise ratio, not a heading noise; "
                                       "no theoretical heading power (thesis '-')"))
    if "barometer" in ds and ds["barometer"].get("resolution") is not None:
        p.setdefault("barometer", {})["resolution"] = quantity(ds["barometer"]["resolution"], "Pa", stage="sensors",
                                                               source=src, note="datasheet (Table 3.10, 0.01 hPa)")
    r["theoretical_si"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in th.items()}
    res.params = {"sensors": p}
    return res


def _jsonable_ds(ds: dict) -> dict:
    return {k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv) for kk, vv in v.items()} for k, v in ds.items()}


# ------------------------------------------------------------------------------------ noise stage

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


def _setting_float(st: dict, key: str, default: float) -> float:
    v = st.get(key, default)
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"'{v}' is not a number", file="bench.yaml", column=f"settings.noise.{key}") from None


def identify_noise(inp: StageInput) -> StageResult:
    """Stage ``noise`` (thesis 3.3.2): per sensor, axis and condition the mean, sigma, Pow = sigma^2/f,
    noise density, one-sided Welch PSD and its white level, and Allan N, B, K (where identifiable).

    Each log's bench.yaml entry carries ``condition: motors_off|motors_on`` (required), and may carry
    ``synthetic: true`` with ``generator`` and ``seed``, and ``rate_hz`` (the declared nominal rate,
    checked against the timestamps).  Settings (``settings.noise``): ``rate`` (measured | thesis | Hz),
    ``gap_factor`` (1.5), ``min_segment_s`` (5), ``welch_segment_s`` (10), ``allan_tau_max_fraction``
    (0.1), ``tolerance`` (0.10, against the thesis's Tables 3.11-3.15), ``compare_thesis`` (true),
    ``quantization_sigma_lsb`` (0.58: below it the analog noise is not identifiable from the counts).
    """
    from aliv3_ident.ingest.campaign import bench_value

    res = StageResult()
    tables = inp.of_kind("imu_noise", "compass_noise", "baro_noise")
    if not tables:
        res.skipped = "no imu_noise, compass_noise or baro_noise log in the campaign"
        return res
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
    gap_factor = _setting_float(st, "gap_factor", 1.5)
    min_seg = _setting_float(st, "min_segment_s", 5.0)
    welch_s = _setting_float(st, "welch_segment_s", 10.0)
    tau_frac = _setting_float(st, "allan_tau_max_fraction", 0.1)
    tol = _setting_float(st, "tolerance", 0.10)
    q_lsb = _setting_float(st, "quantization_sigma_lsb", 0.58)
    rate_tol = _setting_float(st, "rate_tolerance", 0.02)
    jit_tol = _setting_float(st, "jitter_tolerance", 0.10)
    compare_thesis = bool(st.get("compare_thesis", True))
    p0 = float(bench_value(inp.bench, "conditions.sea_level_pressure", "Pa", default=101325.0))

    theory = {}
    up = inp.upstream.get("sensors")
    if up is not None and not up.skipped:
        theory = up.results.get("theoretical_si", {}) or {}

    # ---- per log: time base, segments
    groups: dict = {}   # (sensor, axis, condition) -> list of dicts {x, rate, log}
    logs_info = {}
    synthetic_logs, unmeasured = [], []
    for name, df in sorted(tables.items()):
        spec = inp.logs[name]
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
        declared = spec.meta.get("rate_hz")
        try:
            gf = float(spec.meta.get("gap_factor", gap_factor))
        except (TypeError, ValueError):
            raise InputError("gap_factor must be a number", file="bench.yaml", column=f"logs.{name}.gap_factor") from None
        try:
            tb = time_base(t, gap_factor=gf, nominal_rate=float(declared) if declared else None)
        except InputError as e:
            raise InputError(e.message, file=df.attrs.get("source"), column="time_s") from None
        headers = df.attrs.get("headers") or {}
        synthesized = "synthesized" in str(headers.get("time_s", ""))
        segs = [(a, b) for a, b in tb["segments"] if (b - a) >= max(2, min_seg * tb["rate_hz"])]
        dropped = [(a, b) for a, b in tb["segments"] if (a, b) not in segs]
        skipped_lines = int(df["skipped_lines"].sum()) if "skipped_lines" in df.columns else None
        info = {"condition": cond, "kind": spec.kind, "format": spec.format, "rows": int(len(df)),
                "rate_hz": tb["rate_hz"], "median_dt_s": tb["median_dt_s"], "jitter_s": tb["jitter_s"],
                "max_dev_s": tb["max_dev_s"], "duration_s": tb["duration_s"], "gaps": len(tb["gaps"]),
                "gap_list": tb["gaps"][:20], "segments_used": len(segs), "segments_dropped": len(dropped),
                "samples_dropped": int(sum(b - a for a, b in dropped)),
                "longest_segment_s": float(max((b - a) for a, b in tb["segments"]) / tb["rate_hz"]),
                "time": headers.get("time_s", "time_s"), "time_synthesized": synthesized,
                "synthetic": bool(spec.meta.get("synthetic", False))}
        if skipped_lines is not None:
            info["skipped_lines"] = skipped_lines
        if "rate_error" in tb:
            info["declared_rate_hz"] = tb["nominal_rate_hz"]
            info["rate_error"] = tb["rate_error"]
            if abs(tb["rate_error"]) > rate_tol and not synthesized:
                res.warnings.append(f"log {name}: measured rate {tb['rate_hz']:.4g} Hz differs from the declared "
                                    f"{tb['nominal_rate_hz']:.4g} Hz by {100 * tb['rate_error']:+.1f} %")
        if synthesized:
            unmeasured.append(f"{name} ({1e3 * tb['median_dt_s']:.3g} ms)")
        elif tb["jitter_s"] > jit_tol * tb["median_dt_s"]:
            res.warnings.append(f"log {name}: timing jitter {1e3 * tb['jitter_s']:.3g} ms is "
                                f"{100 * tb['jitter_s'] / tb['median_dt_s']:.0f} % of the {1e3 * tb['median_dt_s']:.3g} ms step")
        if tb["gaps"]:
            res.warnings.append(f"log {name}: {len(tb['gaps'])} gap(s) (longest {max(g['duration_s'] for g in tb['gaps']):.3g} s); "
                                f"split into {len(tb['segments'])} contiguous segment(s), {len(dropped)} shorter than "
                                f"{min_seg:g} s dropped ({info['samples_dropped']} samples); nothing interpolated")
        if not segs:
            res.warnings.append(f"log {name}: no contiguous segment of {min_seg:g} s or more; not used")
        if info["synthetic"]:
            synthetic_logs.append(name)
            info["generator"] = spec.meta.get("generator")
            info["seed"] = spec.meta.get("seed")
        logs_info[name] = info
        derived = _derived(df, spec.kind, p0)
        for ch in _CHANNELS + _EXTRA:
            sensor, axis, kind, col = ch[:4]
            if kind != spec.kind:
                continue
            if col in derived:
                x = derived[col]
            elif col in df.columns and col != "altitude_eq2105_m":
                x = df[col].to_numpy(float)
            else:
                continue
            if sensor == "magnetometer":
                pieces = [np.unwrap(x[a:b]) for a, b in segs]
            else:
                pieces = [x[a:b] for a, b in segs]
            pieces = [s for s in pieces if np.all(np.isfinite(s))] or [s[np.isfinite(s)] for s in pieces]
            for s in pieces:
                groups.setdefault((sensor, axis, cond), []).append(
                    {"x": s, "rate": tb["rate_hz"], "log": name, "synthesized": synthesized,
                     "synthetic": info["synthetic"], "step": quantization_step(s)})
    res.results["logs"] = logs_info
    if unmeasured:
        res.warnings.append("rate not measured (no time column; time synthesized from the logger's nominal "
                            "period): " + ", ".join(unmeasured))
    res.results["rate_convention"] = (
        f"Pow = sigma^2/f with f = {thesis_rate:g} Hz for every log (settings.noise.rate: thesis, eq. 3.12 as "
        f"the thesis applied it)" if rate_mode == "thesis" else
        "Pow = sigma^2/f with f = each log's measured rate (settings.noise.rate: measured)" if rate_mode == "measured"
        else f"Pow = sigma^2/f with f = {rate_mode:g} Hz (settings.noise.rate)")
    if synthetic_logs:
        gens = sorted({f"{logs_info[n]['generator']} (seed {logs_info[n]['seed']})" for n in synthetic_logs})
        msg = (f"SYNTHETIC noise logs ({', '.join(synthetic_logs)}) made by {', '.join(gens)} from the thesis's "
               f"Tables 3.11-3.15: the recovered powers are a round trip of the generator, not measurements")
        res.warnings.append(msg)
        res.checks.append(Check("synthetic noise logs", ours=len(synthetic_logs), thesis=None, status="warning",
                                reason=msg))
        res.results["synthetic"] = {"logs": synthetic_logs, "note": msg}

    # ---- per channel and condition
    stats: dict = {}
    for (sensor, axis, cond), segs in sorted(groups.items()):
        segs = [s for s in segs if len(s["x"]) >= 2]
        if not segs:
            continue
        mom = pooled_moments([s["x"] for s in segs])
        n = mom["n"]
        f_meas = float(sum(s["rate"] * len(s["x"]) for s in segs) / n)
        f_conv = thesis_rate if rate_mode == "thesis" else f_meas if rate_mode == "measured" else rate_mode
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
        w = welch_psd([s["x"] for s in segs], f_meas, segment_s=welch_s)
        if w is not None:
            f, psd, nper = w
            lvl = white_level(f, psd, f_meas)
            low = white_level(f, psd, f_meas, band=(0.0, 0.2), skip_bins=2)
            e["welch"] = {"f_hz": f.tolist(), "psd": psd.tolist(), "nperseg": nper, "level_one_sided": lvl,
                          "pow_two_sided": lvl / 2, "ratio_to_variance": lvl / (2 * var / f_meas),
                          "level_low_one_sided": low, "low_ratio_to_variance": low / (2 * var / f_meas)}
        longest = max(segs, key=lambda s: len(s["x"]))
        if len(longest["x"]) >= 8:
            e["allan"] = allan_parameters(longest["x"], longest["rate"], tau_max_fraction=tau_frac)
            e["allan"]["log"] = longest["log"]
        stats.setdefault(sensor, {}).setdefault(cond, {})[axis] = e

    _noise_checks(res, stats, compare_thesis, tol, q_lsb, logs_info)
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
    res.params = {"sensors": _noise_params(stats, logs_info, q_lsb)}
    res.figures.update(_noise_figures(stats, theory))
    return res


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
                                            note=f"{al['N_note']} (log rate {e['rate_measured_hz']:.4g} Hz)")}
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


def _noise_checks(res: StageResult, stats: dict, compare_thesis: bool, tol: float, q_lsb: float, logs_info):
    to_thesis = {"accelerometer": 1.0, "gyroscope": 1 / DEG ** 2, "magnetometer": 1 / DEG ** 2, "barometer": 1.0,
                 "barometer_altitude": 1.0}
    for sensor, by_cond in stats.items():
        for cond, by_axis in by_cond.items():
            for axis, e in by_axis.items():
                lbl = f"{sensor.replace('_', ' ')} {axis if axis in AXES or sensor == 'magnetometer' else ''} " \
                      f"{cond.replace('_', ' ')}".replace("  ", " ")
                if compare_thesis and sensor in to_thesis:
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
                        res.checks.append(c)
                sl = e.get("sigma_lsb")
                if sl is not None and sl < q_lsb:
                    msg = (f"{lbl}: sigma = {sl:.2f} LSB of the {e['step']:.4g} step: below {q_lsb:g} LSB the "
                           f"variance of the counts depends on where the zero falls between two ADC levels "
                           f"(from ~sigma_analog^2 up to LSB^2/4); the number is the counts' variance and the "
                           f"analog noise density is not identifiable from this log")
                    res.checks.append(Check(f"quantization {lbl}", ours=sl, thesis=q_lsb, unit="LSB",
                                            status="warning", reason=msg))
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
                    if bad:
                        msg = (f"{lbl}: not white: Welch level / (2 sigma^2/f_s) = {r:.2f} (band), {rl:.2f} "
                               f"(below 0.2 Nyquist)" + (f", Allan N^2 / (sigma^2/f_s) = {ra:.2f}" if ra else "") +
                               "; the noise is filtered, coloured or drifting, so sigma^2/f_s is not the "
                               "low-frequency density")
                        res.warnings.append(msg)
                        res.checks.append(Check(f"whiteness {lbl}", ours=max(bad, key=lambda x: abs(math.log(x))),
                                                thesis=1.0, status="warning", reason=msg))
                al = e.get("allan")
                if al is not None and al.get("B") is None and sensor not in ("magnetometer_field",
                                                                             "barometer_logger_altitude"):
                    res.checks.append(Check(f"Allan B/K {lbl}", ours=None, thesis=None, status="info",
                                            reason=al.get("B_reason") or ""))


def _summary_table(stats: dict):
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


_COLORS = {"motors_off": "tab:blue", "motors_on": "tab:red"}


def _theory_level(theory: dict, sensor: str, axis: str):
    """The datasheet Pow (SI) of a channel, or None."""
    key = {"accelerometer": "accelerometer_power", "gyroscope": "gyroscope_power", "barometer": "barometer_power",
           "barometer_altitude": "barometer_altitude_power"}.get(sensor)
    v = theory.get(key) if key else None
    if v is None:
        return None
    if isinstance(v, list):
        return float(v[AXES.index(axis)])
    return float(v)


def _noise_figures(stats: dict, theory: dict) -> dict:
    from matplotlib.figure import Figure       # Agg canvas; not registered with pyplot

    figs = {}
    plot_groups = {"accelerometer": ["accelerometer"], "gyroscope": ["gyroscope"], "magnetometer": ["magnetometer"],
                   "barometer": ["barometer", "barometer_altitude"]}
    meta = {c[0] + ":" + c[1]: c for c in _CHANNELS}
    for name, sensors in plot_groups.items():
        panels = [(s, a) for s in sensors if s in stats for a in sorted({a for ce in stats[s].values() for a in ce},
                                                                        key=lambda a: (a not in AXES, a))]
        if not panels:
            continue
        for what in ("psd", "allan"):
            fig = Figure(figsize=(4.2 * len(panels), 3.4))
            axs = fig.subplots(1, len(panels), squeeze=False)
            for ax, (sensor, axis) in zip(axs[0], panels):
                ch = meta[f"{sensor}:{axis}"]
                pu, fac = ch[5], ch[6]
                for cond, ce in stats[sensor].items():
                    e = ce.get(axis)
                    if e is None:
                        continue
                    col = _COLORS.get(cond, None)
                    syn = " (synthetic)" if e["synthetic"] else ""
                    if what == "psd" and e.get("welch"):
                        w = e["welch"]
                        f = np.asarray(w["f_hz"])
                        ax.loglog(f[1:], np.asarray(w["psd"])[1:] * fac ** 2, color=col, lw=0.8,
                                  label=f"{cond.replace('_', ' ')}{syn}")
                        ax.axhline(2 * e["sigma"] ** 2 / e["rate_measured_hz"] * fac ** 2, color=col, ls=":", lw=0.8)
                    elif what == "allan" and e.get("allan"):
                        al = e["allan"]
                        ax.loglog(al["taus_s"], np.asarray(al["adev"]) * fac, "o-", ms=3, color=col,
                                  label=f"{cond.replace('_', ' ')}{syn}")
                th = _theory_level(theory, sensor, axis)
                if th is not None:
                    if what == "psd":
                        ax.axhline(2 * th * fac ** 2, color="k", ls="--", lw=1, label="datasheet (2 Pow, one-sided)")
                    else:
                        taus = [t for ce in stats[sensor].values() if ce.get(axis) and ce[axis].get("allan")
                                for t in ce[axis]["allan"]["taus_s"]]
                        tt = np.array([min(taus), max(taus)]) if taus else np.array([0.02, 20.0])
                        ax.loglog(tt, math.sqrt(th) * fac / np.sqrt(tt), "k--", lw=1, label="datasheet N/sqrt(tau)")
                title = {"accelerometer": "accelerometer", "gyroscope": "gyroscope", "magnetometer": "heading",
                         "barometer": "pressure", "barometer_altitude": "altitude (eq. 2.105)"}[sensor]
                ax.set_title(f"{title} {axis if axis in AXES else ''}".strip(), fontsize=9)
                if what == "psd":
                    ax.set_xlabel("frequency [Hz]")
                    ax.set_ylabel(f"one-sided PSD [({pu})$^2$/Hz]")
                else:
                    ax.set_xlabel("averaging time tau [s]")
                    ax.set_ylabel(f"Allan deviation [{pu}]")
                ax.grid(True, which="major", lw=0.3)
                ax.legend(fontsize=7)
            fig.suptitle(f"{name}: {'Welch PSD (dotted: 2 sigma^2/f_s)' if what == 'psd' else 'overlapping Allan deviation'}"
                         f", motors off vs on", fontsize=10)
            fig.subplots_adjust(left=min(0.2, 0.8 / fig.get_figwidth()), right=0.98, bottom=0.16, top=0.84,
                                wspace=0.38)
            figs[f"{what}_{name}"] = fig
    return figs
