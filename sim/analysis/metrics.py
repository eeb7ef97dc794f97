"""Metrics of noisy closed-loop runs (thesis 4.3.1-4.3.2, Tables 4.5-4.6) and spread statistics.

Used by the realistic stage (:mod:`sim.stages.realistic`) and the Monte Carlo (:mod:`sim.stages.montecarlo`).
States follow ``sim.plant.model.STATE_NAMES`` (SI: m, m/s, rad, rad/s); angles are reported in degrees.
"""
from __future__ import annotations

import math

import numpy as np

from sim.analysis.closedloop import X0_TEST2, X_REF6
from sim.util import wilson_interval  # noqa: F401  (part of this module's statistics API)

__all__ = ["DIVERGED_DEG", "noisy_step_metrics", "diverged", "hover_metrics", "ic_metrics", "spread_stats",
           "finite_or_none", "wilson_interval", "average_ranks", "auc", "bench_test", "BENCH_TESTS", "SENSITIVITY_METHOD",
           "sensitivity_ranking", "offset_decomposition"]

#: divergence: |phi| or |theta| above this [deg], or a non-finite state
DIVERGED_DEG = 60.0


def finite_or_none(v) -> float | None:
    """``float(v)``, or None when it is NaN or infinite.

    Parameters
    ----------
    v : float-like
        The value (any unit; kept).
    """
    v = float(v)
    return v if math.isfinite(v) else None


def noisy_step_metrics(t, y, y0: float, y_final: float | None = None, band: float = 0.02,
                       hold_s: float = 1.0, final_window_s: float = 2.0) -> dict:
    """Rise (0 -> 90 %) and settling (within ``band`` of the change) times of a noisy response.

    The thesis's definitions (4.3.1): rise = time to reach 90 % of the final value, settling = time
    to stay within 2 % of the final value. The final value of a noisy run is the mean over its last
    ``final_window_s`` (unless ``y_final`` is given); the change is y_final - y0. Settling = the time
    after which |y - y_final| stays <= band |y_final - y0| to the end of the record; None if the last
    excursion leaves less than ``hold_s`` of record (not settled, the thesis's "-").

    Parameters
    ----------
    t : (K,) array_like
        Times [s].
    y : (K,) array_like
        Response [unit of y].
    y0 : float
        Initial value [unit of y].
    y_final : float, optional
        Final value [unit of y] (default: mean of the last ``final_window_s``).
    band : float
        Settling band as a fraction of the change [-].
    hold_s, final_window_s : float
        Record needed after the last excursion, window of the final value [s].

    Returns
    -------
    dict
        ``rise_s``, ``settle_s`` [s] (None when not reached), ``overshoot_pct`` [%], ``final``
        [unit of y].
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    if y_final is None:
        sel = t >= t[-1] - final_window_s
        y_final = float(np.mean(y[sel]))
    d = y_final - y0
    if not (np.all(np.isfinite(y)) and math.isfinite(d)) or d == 0:
        return {"rise_s": None, "settle_s": None, "overshoot_pct": None, "final": finite_or_none(y_final)}
    s = (y - y0) / d
    hit = np.flatnonzero(s >= 0.9)
    rise = float(t[hit[0]] - t[0]) if hit.size else None
    out = np.flatnonzero(np.abs(y - y_final) > band * abs(d))
    if out.size == 0:
        settle = 0.0
    else:
        last = out[-1]
        settle = float(t[last + 1] - t[0]) if last + 1 < t.size and t[-1] - t[last + 1] >= hold_s else None
    return {"rise_s": rise, "settle_s": settle, "overshoot_pct": float(max(0.0, (s.max() - 1.0) * 100.0)),
            "final": float(y_final)}


def diverged(x) -> np.ndarray:
    """Which runs diverged.

    Parameters
    ----------
    x : (N, K, 12) ndarray
        State histories (SI).

    Returns
    -------
    (N,) bool ndarray
        True when a state is non-finite or |phi|, |theta| exceeds :data:`DIVERGED_DEG` [deg].
    """
    bad = ~np.all(np.isfinite(x), axis=(1, 2))
    with np.errstate(invalid="ignore"):
        big = np.nanmax(np.abs(np.degrees(x[:, :, 9:11])), axis=(1, 2)) > DIVERGED_DEG
    return bad | big


def hover_metrics(t, x, est, stats_from: float) -> list[dict]:
    """Table 4.5 statistics per vehicle (test 1): true attitude about the reference 0.

    Parameters
    ----------
    t : (K,) array_like
        Times [s].
    x : (N, K, 12) ndarray
        True states (SI).
    est : dict
        ``phi``, ``theta`` (N, K) estimates [rad].
    stats_from : float
        Statistics over t >= ``stats_from`` [s].

    Returns
    -------
    list of dict
        One per vehicle: ``phi_mse_deg2`` [deg^2], ``phi_std_deg``, ``phi_mean_deg``, ``phi_max_err_deg``
        [deg] (and theta), estimation errors ``phi_est_err_std_deg``/``..._mean_deg`` [deg],
        ``z_mean_m``, ``z_std_m``, ``z_max_err_m`` [m], ``diverged``.
    """
    sel = np.asarray(t) >= stats_from
    if not np.any(sel):
        raise ValueError(f"stats_from_s = {stats_from} s is beyond the end of the run ({float(np.max(t)):g} s)")
    div = diverged(x)
    f = finite_or_none
    out = []
    for i in range(x.shape[0]):
        m = {"diverged": bool(div[i])}
        for name, j in (("phi", 9), ("theta", 10)):
            a = np.degrees(x[i, sel, j])
            e = np.degrees(est[name][i, sel] - x[i, sel, j])
            m[f"{name}_mse_deg2"] = f(np.mean(a ** 2))
            m[f"{name}_std_deg"] = f(np.std(a))
            m[f"{name}_mean_deg"] = f(np.mean(a))
            m[f"{name}_max_err_deg"] = f(np.max(np.abs(a)))
            m[f"{name}_est_err_std_deg"] = f(np.std(e))
            m[f"{name}_est_err_mean_deg"] = f(np.mean(e))
        z = x[i, sel, 8]
        m["z_mean_m"], m["z_std_m"] = f(np.mean(z)), f(np.std(z))
        m["z_max_err_m"] = f(np.max(np.abs(z - X_REF6[3])))
        out.append(m)
    return out


def ic_metrics(t, x, band: float = 0.02, hold_s: float = 1.0, x0_6=X0_TEST2) -> list[dict]:
    """Table 4.6 metrics per vehicle (test 2): rise/settle of Z, phi, theta to their final values.

    Parameters
    ----------
    t : (K,) array_like
        Times [s].
    x : (N, K, 12) ndarray
        True states (SI).
    band : float
        Settling band, fraction of the change [-].
    hold_s : float
        Record needed after the last excursion [s].
    x0_6 : (6,) sequence
        Initial [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad].

    Returns
    -------
    list of dict
        One per vehicle: ``Z``, ``phi``, ``theta`` (:func:`noisy_step_metrics`, times in s),
        ``z_final_m`` [m] (its offset from -1 m is the steady height error of the proportional LQR),
        ``diverged``.
    """
    div = diverged(x)
    out = []
    for i in range(x.shape[0]):
        m = {"diverged": bool(div[i])}
        for name, j, k in (("Z", 8, 3), ("phi", 9, 4), ("theta", 10, 5)):
            if abs(x0_6[k] - X_REF6[k]) < 1e-9:
                continue
            m[name] = noisy_step_metrics(t, x[i, :, j], y0=x0_6[k], band=band, hold_s=hold_s)
        m["z_final_m"] = (m.get("Z") or {}).get("final")
        out.append(m)
    return out


def spread_stats(values) -> dict:
    """Mean, sample sd, min, max and count of the finite values (None and NaN are skipped).

    Parameters
    ----------
    values : iterable of float or None
        The values (one unit).

    Returns
    -------
    dict
        ``mean``, ``sd``, ``min``, ``max`` (unit of the values; None when no finite value), ``n``.
    """
    v = np.array([np.nan if x is None else x for x in values], float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "sd": None, "min": None, "max": None, "n": 0}
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


# =========================================================================== Monte Carlo statistics
def average_ranks(x) -> np.ndarray:
    """1-based ranks of ``x`` with ties given their average rank (``scipy.stats.rankdata``'s
    'average' method; written out because importing scipy.stats costs ~1 s per process and the
    Monte Carlo needs nothing else from it).

    Parameters
    ----------
    x : array_like (n,)
        Values (no NaN).
    """
    x = np.asarray(x, float)
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    first = np.r_[True, xs[1:] != xs[:-1]]             # first element of each group of ties
    group = np.cumsum(first)                           # 1-based group of each sorted element
    bounds = np.r_[np.flatnonzero(first), x.size]      # group g spans sorted positions [b[g-1], b[g])
    ranks = np.empty(x.size)
    ranks[order] = 0.5 * (bounds[group] + bounds[group - 1] + 1)
    return ranks


def auc(pos, neg) -> float:
    """Area under the ROC curve: P(a value of ``pos`` > a value of ``neg``), ties counted 1/2 [-].

    Parameters
    ----------
    pos, neg : array_like
        Scores of the positive and negative cases (same unit); NaN when either is empty.
    """
    pos, neg = np.asarray(pos, float), np.asarray(neg, float)
    if pos.size == 0 or neg.size == 0 or np.isnan(pos).any() or np.isnan(neg).any():   # NaN propagates
        return math.nan
    r = average_ranks(np.concatenate([pos, neg]))
    return float((r[: pos.size].sum() - pos.size * (pos.size + 1) / 2.0) / (pos.size * neg.size))


#: bench test to repeat for each drawn parameter (``{m}``: motor number, ``{ax}``: axis)
BENCH_TESTS = {
    "mass": "weighing of the vehicle (mass)",
    "Ixx": "inertia oscillation test, x setup", "Iyy": "inertia oscillation test, y setup",
    "Izz": "inertia oscillation test, z setup",
    "K_T": "thrust/RPM-per-volt test (thrust stand: thrust vs speed)",
    "K_Q": "power/RPM-per-volt test (thrust stand: V*I vs speed)",
    "slope": "PWM-RPM / RPM-per-volt test of motor {m}",
    "intercept": "PWM-RPM / RPM-per-volt test of motor {m}",
    "noise_gyro": "static IMU noise record with motors on (gyroscope {ax})",
    "noise_accel": "static IMU noise record with motors on (accelerometer {ax})",
    "noise_baro": "static barometer noise record with motors on",
    "tau": "motor step-response test (lag time constant)",
    "tau_model": "motor step-response test (lag time constant)",
    "K_T_m": "thrust stand / RPM-per-volt test of motor {m} (its thrust vs speed)",
    "K_Q_m": "thrust stand / RPM-per-volt test of motor {m} (its V*I or torque vs speed)",
    "battery_voltage": "endurance test (battery voltage over a flight) and the battery's state of charge",
    "pos": "measurement of the rotor hub positions (rotor {m}, {ax}) and a motor test",
}

#: how :func:`sensitivity_ranking` scores a parameter
SENSITIVITY_METHOD = (
    "per drawn parameter: AUC of |relative deviation| (failures vs successes) and AUC of the signed deviation "
    "(Mann-Whitney); score = 2 max(|AUC_abs - 0.5|, |AUC_signed - 0.5|) in [0, 1] (0: no separation, 1: the "
    "failures are exactly the vehicles with the largest (or highest/lowest) deviations); direction from the "
    "AUC that separates better; point-biserial correlations of both reported")


def bench_test(parameter: str) -> str:
    """The bench test that identifies ``parameter`` (a key of the Monte Carlo's ``params_rel_dev``).

    Parameters
    ----------
    parameter : str
        E.g. ``mass``, ``slope_2``, ``noise_gyro_x``; an unknown key gets a generic phrase.
    """
    if parameter in BENCH_TESTS:
        return BENCH_TESTS[parameter]
    head, _, tail = parameter.partition("_")
    if head in ("slope", "intercept") and tail.isdigit():
        return BENCH_TESTS[head].format(m=tail)
    for key in ("noise_gyro", "noise_accel"):
        if parameter.startswith(key):
            return BENCH_TESTS[key].format(ax=parameter[len(key) + 1:] or "all axes")
    if parameter.startswith("noise_baro"):
        return BENCH_TESTS["noise_baro"]
    for key in ("K_T", "K_Q"):                          # per-rotor model-form factors: K_T_<rotor id>
        if parameter.startswith(key + "_") and parameter[len(key) + 1:]:
            return BENCH_TESTS[key + "_m"].format(m=parameter[len(key) + 1:])
    parts = parameter.split("_")
    if parts[0] == "pos" and len(parts) == 3:          # pos_<axis>_<rotor id>
        return BENCH_TESTS["pos"].format(ax=parts[1], m=parts[2])
    return "the bench test that identifies " + parameter


def _pbis(x, y) -> float | None:
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.std() == 0 or y.std() == 0:
        return None
    return float(np.corrcoef(x, y)[0, 1])


def sensitivity_ranking(deviations, passed, bench_tests=BENCH_TESTS) -> list[dict]:
    """Rank the drawn parameters by how strongly their deviations separate failures from successes.

    Parameters
    ----------
    deviations : sequence of dict
        Per vehicle ``{parameter: relative deviation (value / nominal - 1)}`` [-].
    passed : sequence of bool
        Per vehicle: met every criterion.
    bench_tests : mapping
        Hints (see :data:`BENCH_TESTS`, :func:`bench_test`).

    Returns
    -------
    list of dict
        Sorted by ``score`` (descending; see :data:`SENSITIVITY_METHOD`): ``parameter``, ``score`` [-],
        ``direction`` ('higher', 'lower' or 'either sign'), ``bench_test``, ``auc_abs``, ``auc_signed``,
        ``r_pb_abs``, ``r_pb_signed`` [-], ``n_fail``, ``n_pass``. Empty when there are no failures or no
        successes (nothing to separate).
    """
    fail = ~np.asarray(passed, bool)
    if fail.all() or not fail.any():
        return []
    names = sorted({k for d in deviations for k in d})
    out = []
    for p in names:
        have = np.array([p in d for d in deviations])
        if not have[fail].any() or not have[~fail].any():
            continue
        v = np.array([d.get(p, np.nan) for d in deviations], float)[have]
        f = fail[have]
        a_abs, a_sig = auc(np.abs(v[f]), np.abs(v[~f])), auc(v[f], v[~f])
        if abs(a_sig - 0.5) > abs(a_abs - 0.5):
            direction = "higher" if a_sig > 0.5 else "lower"
        else:
            direction = "either sign" if a_abs >= 0.5 else "either sign (smaller |deviation| in failures)"
        out.append({"parameter": p, "score": 2.0 * max(abs(a_abs - 0.5), abs(a_sig - 0.5)),
                    "direction": direction, "bench_test": bench_test(p),
                    "auc_abs": a_abs, "auc_signed": a_sig, "r_pb_abs": _pbis(np.abs(v), f),
                    "r_pb_signed": _pbis(v, f), "n_fail": int(f.sum()), "n_pass": int((~f).sum())})
    out.sort(key=lambda e: (-e["score"], e["parameter"]))
    return out


def offset_decomposition(deviations, metrics, targets) -> list[dict]:
    """Which bench tests' uncertainties make the signed offsets that fail the proportional loop.

    Each signed metric (e.g. ``theta_mean_deg``, the steady attitude offset a trim moment leaves) is
    fitted by least squares as linear in the relative deviations of all drawn parameters over the
    vehicles; the contribution of a bench test is the spread (sd over the vehicles) of the fitted
    terms of its parameters together (slope and intercept of a motor line are drawn correlated and come
    from one test, so they are only separable together).

    Parameters
    ----------
    deviations : sequence of dict
        Per vehicle ``{parameter: relative deviation}`` [-].
    metrics : sequence of dict
        Per vehicle metrics holding the ``targets`` keys.
    targets : mapping
        ``{metric: scale}``: the metrics to explain and the limit they are compared with (same unit).

    Returns
    -------
    list of dict
        Per bench test, sorted by ``score`` = max over the metrics of sd_explained / scale [-]:
        ``bench_test``, ``parameters``, ``sd_explained`` {metric: sd [metric unit]}, ``score``; the fit's
        R^2 per metric is in each entry's ``r2``.
    """
    names = sorted({k for d in deviations for k in d})
    if not names:
        return []
    X = np.array([[d.get(k, 0.0) for k in names] for d in deviations], float)
    groups: dict[str, list[int]] = {}
    for j, k in enumerate(names):
        groups.setdefault(bench_test(k), []).append(j)
    out = {g: {"bench_test": g, "parameters": [names[j] for j in js], "sd_explained": {}, "score": 0.0}
           for g, js in groups.items()}
    r2 = {}
    for key, scale in targets.items():
        y = np.array([np.nan if m.get(key) is None else float(m[key]) for m in metrics], float)
        ok = np.isfinite(y)
        if ok.sum() <= len(names) + 1:
            continue
        A = np.column_stack([np.ones(ok.sum()), X[ok]])
        beta, *_ = np.linalg.lstsq(A, y[ok], rcond=None)
        res = y[ok] - A @ beta
        r2[key] = float(1.0 - res.var() / y[ok].var()) if y[ok].var() > 0 else None
        for g, js in groups.items():
            sd = float(np.std(X[ok][:, js] @ beta[1:][js]))
            out[g]["sd_explained"][key] = sd
            out[g]["score"] = max(out[g]["score"], sd / float(scale))
    res = sorted(out.values(), key=lambda e: (-e["score"], e["bench_test"]))
    for e in res:
        e["r2"] = r2
    return res
