"""Noise statistics of sensor logs (thesis 3.3.2, eq. 3.12): time base, moments, Welch PSD, Allan deviation.

The thesis's spectral power ``Pow = sigma**2 / f`` (eq. 3.12) is the two-sided white-noise density;
the noise density is ``N = sqrt(Pow)`` (units/sqrt(Hz)) and equals the Allan deviation at tau = 1 s;
a one-sided Welch PSD of white noise reads ``2 sigma**2 / f_s``.  Also the barometric altitude
(eq. 2.105) and the heading of a level magnetometer.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from aliv3_ident.core.errors import InputError

if TYPE_CHECKING:  # numpy is imported where it is used, to keep the stage graph light
    import numpy as np


def white_power(sigma, rate: float):
    """Thesis eq. 3.12: ``Pow = sigma**2 / f`` (two-sided white-noise density, units^2/Hz).

    Parameters
    ----------
    sigma : float or array_like
        Noise standard deviation, in the sensor's unit (m/s^2, rad/s, Pa, ...).
    rate : float
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray or float
        ``sigma**2 / rate``, in the sensor's unit squared per Hz.
    """
    import numpy as np

    return np.asarray(sigma, dtype=float) ** 2 / float(rate)


def altitude_from_pressure(p, p0: float = 101325.0, exponent: float = 1 / 5.255, scale: float = 44330.0):
    """Altitude above the ``p0`` level in m (up) from pressure in Pa; eq. 2.105 gives ``Z = -altitude``.

    Parameters
    ----------
    p : float or array_like
        Pressure [Pa].
    p0 : float
        Reference (sea-level) pressure [Pa].
    exponent : float
        Exponent of the pressure ratio [1] (1 / 5.255, eq. 2.105).
    scale : float
        Altitude scale [m] (44330 m, eq. 2.105).
    """
    import numpy as np

    return scale * (1.0 - (np.asarray(p, dtype=float) / p0) ** exponent)


def altitude_sensitivity(p: float, p0: float = 101325.0, exponent: float = 1 / 5.255, scale: float = 44330.0):
    """|d altitude / d p| in m/Pa at pressure ``p`` (eq. 2.105).

    Parameters
    ----------
    p : float
        Pressure [Pa].
    p0 : float
        Reference (sea-level) pressure [Pa].
    exponent : float
        Exponent of the pressure ratio [1] (1 / 5.255, eq. 2.105).
    scale : float
        Altitude scale [m] (44330 m, eq. 2.105).
    """
    return scale * exponent * (p / p0) ** exponent / p


def heading_from_mag(mx, my):
    """Heading in rad of a level magnetometer: ``atan2(-my, mx)`` (APM_Compass ``Calculate(0, 0)``).

    Parameters
    ----------
    mx, my : float or array_like
        Magnetometer x and y axis readings, in one unit (any: only their ratio matters).
    """
    import numpy as np

    return np.arctan2(-np.asarray(my, float), np.asarray(mx, float))


# ------------------------------------------------------------------------------------ time base

def time_base(t, *, gap_factor: float = 1.5, nominal_rate: float | None = None, max_normal: float = 5.0) -> dict:
    """Sample rate, jitter and gaps of one sensor's time column (s).

    The nominal period is the median step.  A step is a gap only when it is longer than ``gap_factor``
    times the longest *normal* step (the 99th percentile of the steps up to ``max_normal`` median steps):
    a jittery sensor (a ULog magnetometer's steps spread over 1-2 periods, because it skips readings) is
    not cut at every late sample, while on a regular clock the rule is ``gap_factor`` x the median step
    as before.  Whatever the jitter, a step longer than ``max_normal`` median steps is always a gap.  The
    record is split at gaps into contiguous segments (never interpolated).  Returns ``rate_hz`` (1 / mean
    step inside segments), ``median_dt_s``, ``jitter_s`` (std of the steps inside segments),
    ``jitter_robust_s`` (1.4826 x median absolute deviation), ``gap_threshold_s``, ``max_dev_s``, ``gaps``
    (list of ``{after_s, duration_s, missing}``), ``segments`` (list of ``(start, stop)`` index pairs), and
    ``rate_error`` (relative, against ``nominal_rate`` when given).

    Parameters
    ----------
    t : array_like
        Sample times [s], strictly increasing.
    gap_factor : float
        A step longer than this times the longest normal step is a gap [1].
    nominal_rate : float, optional
        The sensor's nominal sample rate [Hz], for ``rate_error``.
    max_normal : float
        Steps longer than this many median steps are always gaps [1].

    Raises
    ------
    InputError
        Fewer than 2 samples, or times that do not increase.
    """
    import numpy as np

    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise InputError("a time series needs at least 2 samples")
    dt = np.diff(t)
    if np.any(~np.isfinite(dt)) or np.any(dt <= 0):
        i = int(np.flatnonzero(~(dt > 0))[0]) + 1
        raise InputError(f"time must increase (sample {i + 1}: {t[i]:g} s after {t[i - 1]:g} s)")
    med = float(np.median(dt))
    jit_r = float(1.4826 * np.median(np.abs(dt - med)))
    cap = max(max_normal, gap_factor) * med
    normal = dt[dt <= cap]
    q99 = float(np.quantile(normal, 0.99)) if len(normal) else med
    thr = min(gap_factor * max(q99, med), cap)
    is_gap = dt > thr
    inside = dt[~is_gap]
    cuts = np.flatnonzero(is_gap) + 1
    bounds = np.concatenate([[0], cuts, [len(t)]])
    segments = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
    gaps = [{"after_s": float(t[i]), "duration_s": float(dt[i]), "missing": int(round(dt[i] / med)) - 1}
            for i in np.flatnonzero(is_gap)]
    mean_dt = float(np.mean(inside)) if len(inside) else med
    out = {"rate_hz": 1.0 / mean_dt, "median_dt_s": med, "jitter_s": float(np.std(inside)) if len(inside) else 0.0,
           "jitter_robust_s": jit_r, "gap_threshold_s": thr,
           "max_dev_s": float(np.max(np.abs(inside - med))) if len(inside) else 0.0,
           "gaps": gaps, "segments": segments, "n": int(len(t)), "duration_s": float(t[-1] - t[0]),
           "covered_s": float(sum(t[b - 1] - t[a] + mean_dt for a, b in segments))}
    if nominal_rate:
        out["nominal_rate_hz"] = float(nominal_rate)
        out["rate_error"] = out["rate_hz"] / float(nominal_rate) - 1.0
    return out


def held_samples(values, *, min_fraction: float = 0.01, z: float = 5.0) -> dict:
    """Rows that only repeat the previous row of a slower sensor (a CSV extract or a ULog topic that
    copies the last magnetometer or barometer reading onto every row of a faster clock).

    ``values`` is ``(n, k)``: the k axes of ONE sensor.  A row is a repeat when every axis equals the
    previous row exactly.  Repeats are called *held* only when they cannot be chance coincidences of a
    quantized signal:

    * k >= 2: the all-axes repeat rate exceeds the product of the per-axis repeat rates (what independent
      axes give by chance) by more than ``z`` binomial standard errors;
    * k == 1: the values are not on a quantization grid (exact repeats of a continuous reading are not
      chance), or the repeats come in runs (runs of length 1 are much rarer than the geometric law of
      chance repeats predicts).

    and at least ``min_fraction`` of the rows repeat.  Returns ``{"held": bool, "new": mask of the true
    samples (first row of each run), "fraction": repeat rate, "mean_run": rows per true sample}``.

    Parameters
    ----------
    values : array_like
        ``(n, k)`` (or ``(n,)``) readings of one sensor's axes, in the sensor's unit.
    min_fraction : float
        Fewest repeated rows, as a fraction of the rows, for a held record [1].
    z : float
        Binomial standard errors above chance that the repeat rate must reach (k >= 2) [1].
    """
    import numpy as np

    v = np.asarray(values, float)
    if v.ndim == 1:
        v = v[:, None]
    n, k = v.shape
    new = np.ones(n, bool)
    if n < 3:
        return {"held": False, "new": new, "fraction": 0.0, "mean_run": 1.0}
    same = np.all(v[1:] == v[:-1], axis=1)
    r_all = float(same.mean())
    out = {"held": False, "new": new, "fraction": r_all, "mean_run": 1.0}
    if r_all < min_fraction:
        return out
    if k >= 2:
        p0 = float(np.prod([(v[1:, j] == v[:-1, j]).mean() for j in range(k)]))
        m = len(same)
        held = (r_all - p0) * m > z * math.sqrt(max(m * p0 * (1 - p0), 1.0))
    else:
        x = v[:, 0]
        if quantization_step(x[np.r_[True, ~same]]) is None:
            held = True
        else:
            starts = np.flatnonzero(np.r_[True, ~same])
            runs = np.diff(np.r_[starts, n])
            held = r_all >= 0.1 and float(np.mean(runs == 1)) < 0.25 * (1 - r_all)
    if held:
        new[1:] = ~same
        out.update(held=True, new=new, mean_run=float(n / new.sum()))
    return out


def duplicate_rows(a, b, *, probe: int = 32, rtol: float = 1e-5):
    """Rows of ``b`` that repeat a stretch of ``a`` (the same physical record read twice, e.g. from a
    DataFlash .BIN and from its CSV extract, whose clocks and row counts may differ).

    ``a`` and ``b`` are ``(n, k)`` arrays of the same sensor's axes (held rows already removed).  Probes
    of ``probe`` consecutive rows of ``b`` (start, middle, end) are searched in ``a`` (equal within
    ``rtol`` relative plus 1e-4 of the axis's spread, i.e. what a CSV's 7 printed digits keep); once one
    matches, ``b`` is aligned on ``a`` there and every aligned row that matches is a duplicate.
    Returns a boolean mask over ``b``, or None when no stretch of ``b`` is in ``a``.

    Parameters
    ----------
    a, b : array_like
        ``(n, k)`` (or ``(n,)``) readings of the same sensor's axes from two logs, in one unit.
    probe : int
        Rows per probe.
    rtol : float
        Relative tolerance of a match [1].
    """
    import numpy as np

    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.ndim == 1:
        a = a[:, None]
    if b.ndim == 1:
        b = b[:, None]
    if a.shape[1] != b.shape[1] or len(a) < 2 or len(b) < 2:
        return None
    L = min(probe, len(a), len(b))
    spread = np.nanstd(a, axis=0)
    atol = 1e-4 * np.where(spread > 0, spread, 1.0)

    def close(x, y):
        return np.all(np.abs(x - y) <= atol + rtol * np.abs(y), axis=-1)

    for jb in sorted({0, (len(b) - L) // 2, len(b) - L}):
        cand = np.flatnonzero(close(a[: len(a) - L + 1], b[jb]))
        for ia in cand[:1000]:
            if np.all(close(a[ia:ia + L], b[jb:jb + L])):
                off = ia - jb                        # b row j sits on a row j + off
                j = np.arange(len(b))
                inside = (j + off >= 0) & (j + off < len(a))
                mask = np.zeros(len(b), bool)
                mask[inside] = close(a[j[inside] + off], b[inside])
                return mask
    return None


# ------------------------------------------------------------------------------------ statistics

def pooled_moments(segments) -> dict:
    """Mean, pooled variance (each segment's own mean removed), kurtosis and sample count.

    Parameters
    ----------
    segments : iterable of array_like
        The contiguous segments of one channel (:func:`time_base`), in the sensor's unit; segments
        shorter than 2 samples are left out.

    Returns
    -------
    dict
        ``n``, ``mean``, ``var``, ``sigma`` (in the sensor's unit and its square) and ``kurtosis`` [1].

    Raises
    ------
    ValueError
        No segment has 2 or more samples.
    """
    import numpy as np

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
    """Relative standard error of a sample variance: ``sqrt((kurtosis - 1) / n)`` (sqrt(2/n) if Gaussian).

    Parameters
    ----------
    n : int
        Number of samples.
    kurtosis : float
        Kurtosis of the samples [1] (3 for Gaussian noise).
    """
    return math.sqrt(max(kurtosis - 1.0, 0.0) / n)


def quantization_step(x, *, max_unique_fraction: float = 0.5):
    """The step of a quantized signal (smallest spacing of its distinct values), or None if not quantized.

    Parameters
    ----------
    x : array_like
        The signal, in its unit (NaNs ignored).
    max_unique_fraction : float
        A signal with more distinct values than this fraction of its samples is not quantized [1].

    Returns
    -------
    float or None
        The step, in the unit of ``x``.
    """
    import numpy as np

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


def _welch(x, rate: float, nper: int):
    """One-sided Welch PSD of ``x`` (periodic Hann window of ``nper`` samples, 50 % overlap, mean of
    each segment removed, density scaling): ``scipy.signal.welch(x, fs=rate, nperseg=nper)``'s
    estimator, written out because importing ``scipy.signal`` costs ~1.2 s of the cold run's critical
    path (it loads ``scipy.stats``); the tests compare it with scipy's.

    Returns ``(f [Hz], psd [unit^2/Hz])``.
    """
    import numpy as np

    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nper) / nper)
    step = nper - nper // 2
    seg = np.lib.stride_tricks.sliding_window_view(x, nper)[::step]
    seg = seg - seg.mean(axis=1, keepdims=True)
    spec = np.fft.rfft(seg * win, axis=1)
    p = (spec.real ** 2 + spec.imag ** 2) / (rate * float(np.dot(win, win)))
    p[:, 1:(-1 if nper % 2 == 0 else None)] *= 2.0
    return np.fft.rfftfreq(nper, 1.0 / rate), p.mean(axis=0)


def welch_psd(segments, rate: float, *, segment_s: float = 10.0):
    """One-sided Welch PSD (Hann, 50 % overlap, as scipy.signal.welch) averaged over segments weighted by length.

    Returns ``(f, psd, nperseg)`` or ``None`` when no segment is long enough (>= 16 samples).

    Parameters
    ----------
    segments : iterable of array_like
        Contiguous segments of one channel, in the sensor's unit.
    rate : float
        Sample rate [Hz].
    segment_s : float
        Length of a Welch segment [s] (rounded down to a power of 2 samples, at most the longest segment).
    """
    import numpy as np

    longest = max(len(s) for s in segments)
    nper = int(2 ** math.floor(math.log2(max(16, min(segment_s * rate, longest)))))
    if nper > longest:
        nper //= 2
    use = [np.asarray(s, float) for s in segments if len(s) >= nper]
    if nper < 16 or not use:
        return None
    acc, wsum = None, 0
    for s in use:
        f, p = _welch(s, rate, nper)
        acc = p * len(s) if acc is None else acc + p * len(s)
        wsum += len(s)
    return f, acc / wsum, nper


def white_level(f, psd, rate: float, band=(0.05, 0.9), skip_bins: int = 1) -> float:
    """Mean one-sided PSD over ``band`` (fractions of Nyquist), skipping the first ``skip_bins`` bins
    (DC): the white-noise level (an unbiased average of the Welch estimates).

    Parameters
    ----------
    f : numpy.ndarray
        Frequencies of the PSD [Hz].
    psd : numpy.ndarray
        One-sided PSD, in the sensor's unit squared per Hz.
    rate : float
        Sample rate [Hz].
    band : tuple of float
        (low, high) band as fractions of the Nyquist frequency [1].
    skip_bins : int
        Lowest bins left out.

    Returns
    -------
    float
        The mean PSD over the band, in the unit of ``psd``.
    """
    import numpy as np

    nyq = rate / 2
    sel = (f >= band[0] * nyq) & (f <= band[1] * nyq)
    sel[:skip_bins] = False
    if not np.any(sel):
        sel = f > 0
    return float(np.mean(psd[sel]))


def oadev(x, rate: float, ms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of rate-type samples ``x`` (units) at averaging factors ``ms``
    (NIST SP 1065 eq. 11; the same estimator as ``allantools.oadev(x, rate, data_type="freq")``).

    Returns ``(taus_s, adev, n_terms)`` for the factors with at least 2 second differences.  Hand-written
    (numpy cumsum) rather than imported from allantools because that package pulls pytest and numpydoc
    into the runtime install; allantools stays a test dependency and the tests check this against it.

    Parameters
    ----------
    x : array_like
        Rate-type samples (a gyroscope's rad/s, an accelerometer's m/s^2, ...).
    rate : float
        Sample rate [Hz].
    ms : array_like of int
        Averaging factors (tau = m / rate).
    """
    import numpy as np

    x = np.asarray(x, float)
    phase = np.concatenate([[0.0], np.cumsum(x - np.mean(x)) / rate])     # integral of x, one extra sample
    taus, devs, ns = [], [], []
    for m in np.unique(np.asarray(ms, dtype=np.int64)):
        if m < 1 or m >= len(phase):
            continue
        d = phase[2 * m:] - 2.0 * phase[m:-m] + phase[:-2 * m]
        if len(d) <= 1:
            continue
        taus.append(m / rate)
        devs.append(math.sqrt(float(np.sum(d * d)) / (2.0 * len(d))) / m * rate)
        ns.append(len(d))
    return np.asarray(taus, float), np.asarray(devs, float), np.asarray(ns, int)


def edf_white(n: int, m: int) -> float:
    """Equivalent degrees of freedom of the overlapping Allan variance of white (rate) noise, n samples,
    averaging factor m (NIST SP 1065 Table 5, alpha = 0; allantools.edf_simple).

    Parameters
    ----------
    n : int
        Number of samples.
    m : int
        Averaging factor.
    """
    n, m = float(n), float(m)
    return ((3 * (n - 1) / (2 * m)) - (2 * (n - 2) / n)) * ((4 * m ** 2) / ((4 * m ** 2) + 5))


def allan_parameters(x, rate: float, *, tau_max_fraction: float = 0.1) -> dict:
    """Overlapping Allan deviation (:func:`oadev`) and the white noise N, bias instability B, rate random walk K.

    * N: the deviation read at tau = 1 s (log-log interpolation between octaves), only when 1 s lies
      inside the computed taus, i.e. the record holds at least 1 / ``tau_max_fraction`` clusters of 1 s
      and the rate is above 1 Hz.  Otherwise ``N`` is None with ``N_reason`` "not identifiable from this
      record": a value extrapolated along tau^-1/2 would only restate sigma^2/f_s.
    * B: the flat minimum / 0.664, identified only when a real minimum is bracketed: it is interior, has
      left the white-noise line by more than 3 times its relative error, and a later tau rises above it
      by more than 2 times their combined relative error.
    * K: from a non-negative fit ``AVAR = N^2/tau + b + K^2 tau/3`` when at least two points after the
      minimum rise with slope >= 0.3 and lie significantly above the white line.

    Taus are octave-spaced up to ``tau_max_fraction`` of the record.  B and K come with a reason when
    not identified (``"record too short ..."``), never NaN.

    Parameters
    ----------
    x : array_like
        Rate-type samples, in the sensor's unit.
    rate : float
        Sample rate [Hz].
    tau_max_fraction : float
        Longest tau as a fraction of the record length [1].

    Returns
    -------
    dict
        ``taus_s`` [s], ``adev`` (unit of ``x``), ``record_s`` [s], ``N``, ``B``, ``K`` (None with a
        ``*_reason`` when not identified) and their notes.
    """
    import numpy as np

    x = np.asarray(x, float)
    n = len(x)
    T = n / rate
    m_max = max(1, int(tau_max_fraction * n))
    ms = 2 ** np.arange(0, int(math.floor(math.log2(m_max))) + 1)
    taus, adev, _ns = oadev(x, rate, ms)
    ok = np.isfinite(adev) & (adev > 0)
    taus, adev = taus[ok], adev[ok]
    out = {"taus_s": taus.tolist(), "adev": adev.tolist(), "record_s": T, "tau_max_s": float(taus[-1]) if len(taus) else 0.0}
    if len(taus) < 2:
        out.update(N=None, N_note="too few samples for an Allan deviation",
                   N_reason=f"not identifiable from this record ({n} samples, {T:.3g} s)",
                   B=None, B_reason=f"record too short for B/K ({T:.3g} s)", K=None,
                   K_reason=f"record too short for B/K ({T:.3g} s)")
        return out
    m = np.round(taus * rate).astype(int)
    edf = np.array([edf_white(n, int(mm)) for mm in m], float)
    rel = 1.0 / np.sqrt(2.0 * np.maximum(edf, 1.0))
    lt, la = np.log(taus), np.log(adev)
    out["N_rel_err"] = float(np.exp(np.interp(0.0, lt, np.log(rel))))
    m1 = int(round(rate))                      # the 1 s cluster, when the octave taus do not reach it
    if taus[0] <= 1.0 <= taus[-1]:
        out["N"] = float(np.exp(np.interp(0.0, lt, la)))
        out["N_note"] = "Allan deviation at tau = 1 s"
    elif m1 >= 1 and n >= 2 * m1 + 1 and taus[-1] < 1.0:
        t1, a1, _ = oadev(x, rate, [m1])
        out["N"] = float(a1[0] * math.sqrt(t1[0]))   # white scaling of the m1 / rate ~ 1 s cluster to 1 s
        out["N_rel_err"] = float(1.0 / math.sqrt(2.0 * max(edf_white(n, m1), 1.0)))
        out["N_note"] = (f"Allan deviation at tau = {t1[0]:.4g} s (one cluster of {m1} samples, scaled to 1 s "
                         f"as white noise): the {T:.3g} s record is shorter than 1/tau_max_fraction s, so the "
                         f"value is uncertain by about {100 * out['N_rel_err']:.0f} %")
    else:
        out["N"] = None
        out["N_note"] = out["N_reason"] = (
            f"not identifiable from this record: tau = 1 s is outside the computed taus "
            f"{taus[0]:.3g}-{taus[-1]:.3g} s ({T:.3g} s record; 1 s needs a contiguous record of at least "
            f"2 s plus one sample and a rate of at least 1 Hz)")
    white0 = adev[0] * math.sqrt(taus[0])          # white line through the shortest tau
    ratio = adev / (white0 / np.sqrt(taus))
    excess = ratio > 1.0 + 3.0 * rel
    slope = np.diff(la) / np.diff(lt)
    imin = int(np.argmin(adev))
    short = f"record too short for B/K ({T:.3g} s: the Allan deviation follows the white-noise " \
            f"tau^-1/2 line up to tau = {taus[-1]:.3g} s)"
    rises = bool(np.any(adev[imin + 1:] > adev[imin] * (1.0 + 2.0 * (rel[imin + 1:] + rel[imin]))))
    if 0 < imin < len(taus) - 1 and excess[imin] and rises:
        out["B"] = float(adev[imin] / 0.664)
        out["B_tau_s"] = float(taus[imin])
    elif imin == len(taus) - 1 and not excess[imin]:
        out["B"], out["B_reason"] = None, short
    else:
        out["B"] = None
        out["B_reason"] = (f"record too short for B: no significant bracketed minimum "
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
