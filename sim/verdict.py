"""Validation verdict: PASS/FAIL per criterion and overall (``python pipeline.py validate``).

:func:`validate_stage` reads the merged ``results`` of the stages linearize, control, realistic and
montecarlo (their top-level keys ``lqr6``, ``lqr6_discrete``, ``realistic``, ``montecarlo``) and the
criteria of ``settings.validate`` in bench.yaml (defaults :data:`DEFAULT_CRITERIA`).

Criteria (value vs limit):

- ``closed_loop_continuous``: max Re of the continuous 6-state closed-loop poles (control stage
  ``lqr6`` and the realistic loop's design) < ``continuous_poles_max_real`` [rad/s]. The 12-state loop
  is left out: its uncontrollable pair sits at 0 by construction (thesis Table 4.1).
- ``closed_loop_discrete``: max |z| of the discrete closed-loop poles (``lqr6_discrete`` lqrd and
  dlqr, the realistic design) < ``discrete_poles_max_abs``.
- ``attitude_std``: max(phi, theta) std of the realistic loop (test 1) < ``attitude_std_max_deg``.
- ``attitude_max_error``: max(phi, theta) max |error| (test 1) < ``attitude_max_err_max_deg``.
- ``z_settled``: Z settling time of test 2 (2 % band) <= ``z_settle_max_s`` (not settled = FAIL).
- ``montecarlo_success``: Monte Carlo success rate (always reported); counted in the verdict only
  when ``montecarlo_success_min`` is set (the validation criteria judge the nominal model; the Monte
  Carlo gives the probability of meeting them).
- ``z_offset``: steady height error |Z_final - (-1 m)| of test 2 <= ``z_offset_max_m`` (None: off).
  Settling is measured to the final value (thesis 4.3.1); the proportional LQR has no integral
  action, so a thrust or mass error settles at an offset, which only this criterion catches.

A criterion whose input is missing (stage skipped) is reported with ``pass: null`` and left out of
the verdict (with a warning); an informative one (no limit set) has ``pass: null`` and ``limit: null``.
With nothing evaluated the verdict is FAIL.
"""
from __future__ import annotations

import math
from typing import Mapping

from sim.util import get_path

__all__ = ["DEFAULT_CRITERIA", "validate_stage", "merge_criteria", "evaluate_vehicle"]

DEFAULT_CRITERIA = {
    "continuous_poles_max_real": 0.0,   # [rad/s]
    "discrete_poles_max_abs": 1.0,      # [-]
    "attitude_std_max_deg": 2.0,        # [deg]
    "attitude_max_err_max_deg": 5.0,    # [deg]
    "z_settle_max_s": 10.0,             # [s]
    "montecarlo_success_min": None,     # [-] optional: reported, counted only when set
    "z_offset_max_m": 0.25,             # [m] |final Z - (-1 m)| of test 2 (None: off)
}


def merge_criteria(criteria: Mapping | None) -> dict:
    """DEFAULT_CRITERIA updated with ``criteria``; unknown keys raise ValueError naming them."""
    c = dict(DEFAULT_CRITERIA)
    for k, v in dict(criteria or {}).items():
        if k not in DEFAULT_CRITERIA:
            raise ValueError(f"validate: unknown criterion '{k}' (known: {', '.join(DEFAULT_CRITERIA)})")
        if v is None:
            c[k] = None
            continue
        try:
            c[k] = float(v)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"validate: criterion '{k}' must be a number, got {v!r}") from exc
    return c


def _poles(obj) -> list[complex]:
    """Poles from [[re, im], ...], [complex], ["a+bj"] or {"re": .., "im": ..} lists."""
    out = []
    for p in obj or []:
        if isinstance(p, complex):
            out.append(p)
        elif isinstance(p, (int, float)):
            out.append(complex(p, 0.0))
        elif isinstance(p, str):
            out.append(complex(p.replace(" ", "").replace("i", "j")))
        elif isinstance(p, Mapping):
            out.append(complex(float(p.get("re", 0.0)), float(p.get("im", 0.0))))
        else:
            re, im = (list(p) + [0.0])[:2]
            out.append(complex(float(re), float(im)))
    return out


def _num(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def evaluate_vehicle(metrics: Mapping, criteria: Mapping) -> dict:
    """Per-vehicle criteria of a realistic run (used by the Monte Carlo).

    ``metrics``: ``phi_std_deg``, ``theta_std_deg``, ``phi_max_err_deg``, ``theta_max_err_deg``,
    ``z_settle_s`` (None = not settled), ``diverged``. Returns ``{name: bool}`` with ``stable``,
    ``attitude_std``, ``attitude_max_error``, ``z_settled`` and ``all``.
    """
    c = merge_criteria(criteria)
    div = bool(metrics.get("diverged"))
    std = [_num(metrics.get(k)) for k in ("phi_std_deg", "theta_std_deg")]
    mx = [_num(metrics.get(k)) for k in ("phi_max_err_deg", "theta_max_err_deg")]
    zs = _num(metrics.get("z_settle_s"))
    r = {"stable": not div,
         "attitude_std": (not div) and None not in std and max(std) < c["attitude_std_max_deg"],
         "attitude_max_error": (not div) and None not in mx and max(mx) < c["attitude_max_err_max_deg"],
         "z_settled": (not div) and zs is not None and zs <= c["z_settle_max_s"]}
    if c.get("z_offset_max_m") is not None:
        zf = _num(metrics.get("z_final_m"))
        r["z_offset"] = (not div) and zf is not None and abs(zf + 1.0) <= c["z_offset_max_m"]
    r["all"] = all(r.values())
    return r


def _criterion(value, limit, ok, why):
    return {"value": value, "limit": limit, "pass": None if ok is None else bool(ok), "why": why}


def validate_stage(results: Mapping, criteria: Mapping | None = None) -> dict:
    """Stage: PASS/FAIL per criterion and the overall verdict.

    Parameters
    ----------
    results : mapping
        Merged ``results`` of the upstream model stages (keys ``lqr6``, ``lqr6_discrete``,
        ``realistic``, ``montecarlo``; any may be missing).
    criteria : mapping, optional
        ``settings.validate`` of bench.yaml (see :data:`DEFAULT_CRITERIA`).

    Returns
    -------
    dict
        ``results``: ``{"verdict": "PASS" | "FAIL", "criteria": {name: {value, limit, pass, why}},
        "verdict_summary": str, "validation_limits": {...}}``; ``checks``; ``warnings``
        (the failed and skipped criteria).
    """
    c = merge_criteria(criteria)
    results = results or {}
    crit = {}
    # ---- continuous poles
    sources = {}
    p = _poles(get_path(results, "lqr6.poles", None))
    if p:
        sources["control lqr6 (Q eq. 4.22)"] = p
    p = _poles(get_path(results, "realistic.design.poles_continuous", None))
    if p:
        sources["realistic design (Q eq. 4.24)"] = p
    lim = c["continuous_poles_max_real"]
    if sources:
        worst = {k: max(z.real for z in v) for k, v in sources.items()}
        val = max(worst.values())
        crit["closed_loop_continuous"] = _criterion(
            val, lim, val < lim, "max Re(pole) of the continuous 6-state closed loops: "
            + ", ".join(f"{k}: {v:.4g}" for k, v in worst.items())
            + " (12-state loop left out: its uncontrollable pair is at 0 by construction)")
    else:
        crit["closed_loop_continuous"] = _criterion(None, lim, None, "not evaluated: no continuous poles "
                                                    "(control and realistic stages missing)")
    # ---- discrete poles
    sources = {}
    for key in ("lqrd", "dlqr"):
        p = _poles(get_path(results, f"lqr6_discrete.{key}.poles", None))
        if p:
            sources[f"control lqr6_discrete {key}"] = p
    p = _poles(get_path(results, "realistic.design.poles_discrete", None))
    if p:
        sources["realistic design lqrd"] = p
    lim = c["discrete_poles_max_abs"]
    if sources:
        worst = {k: max(abs(z) for z in v) for k, v in sources.items()}
        val = max(worst.values())
        crit["closed_loop_discrete"] = _criterion(
            val, lim, val < lim, "max |z| of the discrete (Ts = 0.02 s) closed loops: "
            + ", ".join(f"{k}: {v:.5f}" for k, v in worst.items()))
    else:
        crit["closed_loop_discrete"] = _criterion(None, lim, None, "not evaluated: no discrete poles")
    # ---- realistic loop
    rl = results.get("realistic") if isinstance(results.get("realistic"), Mapping) else None
    div = bool(rl.get("diverged")) if rl else False
    for name, keys, lim_key, what in (
            ("attitude_std", ("phi_std_deg", "theta_std_deg"), "attitude_std_max_deg", "std"),
            ("attitude_max_error", ("phi_max_err_deg", "theta_max_err_deg"), "attitude_max_err_max_deg",
             "max |error|")):
        lim = c[lim_key]
        if rl is None:
            crit[name] = _criterion(None, lim, None, "not evaluated: realistic stage missing")
            continue
        vals = [_num(rl.get(k)) for k in keys]
        if div or None in vals:
            crit[name] = _criterion(None, lim, False, "realistic loop diverged (non-finite or > 60 deg)")
            continue
        val = max(vals)
        crit[name] = _criterion(val, lim, val < lim,
                                f"realistic loop test 1: phi {what} {vals[0]:.3f} deg, theta {vals[1]:.3f} deg "
                                f"(mean over {rl.get('n_seeds', '?')} noise realisations, t >= "
                                f"{get_path(rl, 'settings.stats_from_s', None)} s)")
    lim = c["z_settle_max_s"]
    if rl is None:
        crit["z_settled"] = _criterion(None, lim, None, "not evaluated: realistic stage missing")
    else:
        zs = _num(get_path(rl, "ic_test.Z.settle_s", None))
        band = get_path(rl, "ic_test.settle_band", None)
        if zs is None or div:
            n_ok = get_path(rl, "ic_test.Z.settled_runs", None)
            crit["z_settled"] = _criterion(None, lim, False, f"Z did not settle within the {band} band in every "
                                           f"run of test 2 ({n_ok} of {rl.get('n_seeds', '?')} settled)")
        else:
            crit["z_settled"] = _criterion(zs, lim, zs <= lim, f"test 2 (X0 = [0, 0, 0, -2, 0.2, 0.2]): Z "
                                           f"settling time, band {band} of the 1 m change, mean over runs")
    if c.get("z_offset_max_m") is not None:
        lim = c["z_offset_max_m"]
        zf = _num(get_path(rl, "ic_test.z_final_m", None)) if rl else None
        if rl is None:
            crit["z_offset"] = _criterion(None, lim, None, "not evaluated: realistic stage missing")
        elif zf is None or div:
            crit["z_offset"] = _criterion(None, lim, False, "no finite final Z in test 2")
        else:
            crit["z_offset"] = _criterion(abs(zf + 1.0), lim, abs(zf + 1.0) <= lim,
                                          f"test 2 final Z {zf:.4f} m (mean of the last 2 s) vs -1 m")
    # ---- Monte Carlo
    mc = results.get("montecarlo") if isinstance(results.get("montecarlo"), Mapping) else None
    lim = c["montecarlo_success_min"]
    sr = _num(mc.get("success_rate")) if mc else None
    info = []
    if mc is None or sr is None:
        crit["montecarlo_success"] = _criterion(None, lim, None, "not evaluated: Monte Carlo stage missing")
        if lim is None:
            info.append("montecarlo_success")
    else:
        per = mc.get("per_criterion") or {}
        why = (f"{mc.get('n')} vehicles drawn from the identified uncertainty, flown with the nominal controller; "
               "success = every per-vehicle criterion met (" + ", ".join(
                   f"{k} {_num(v.get('p')):.3f}" for k, v in per.items() if isinstance(v, Mapping)
                   and _num(v.get("p")) is not None) + ")")
        if lim is None:
            crit["montecarlo_success"] = _criterion(sr, None, None, "informative (montecarlo_success_min not "
                                                    "set): " + why)
            info.append("montecarlo_success")
        else:
            crit["montecarlo_success"] = _criterion(sr, lim, sr >= lim, why)
    evaluated = {k: v for k, v in crit.items() if v["pass"] is not None}
    failed = [k for k, v in evaluated.items() if not v["pass"]]
    skipped = [k for k, v in crit.items() if v["pass"] is None and k not in info]
    verdict = "PASS" if evaluated and not failed else "FAIL"
    summary = (f"{verdict}: {len(evaluated) - len(failed)}/{len(evaluated)} criteria pass"
               + (f"; failed: {', '.join(failed)}" if failed else "")
               + (f"; not evaluated: {', '.join(skipped)}" if skipped else ""))
    warnings = []
    if verdict == "FAIL":
        warnings.append("validation verdict FAIL: " + "; ".join(
            f"{k} = {crit[k]['value']} (limit {crit[k]['limit']}): {crit[k]['why']}" for k in failed)
            if failed else "validation verdict FAIL: no criterion could be evaluated")
    if skipped:
        warnings.append("validation criteria not evaluated: " + ", ".join(skipped))
    checks = [{"name": "validation verdict", "ours": verdict, "thesis": None, "unit": "", "status": "info",
               "reason": summary}]
    return {"results": {"verdict": verdict, "criteria": crit, "verdict_summary": summary,
                        "validation_limits": c},
            "tables": {}, "figures": {}, "checks": checks, "warnings": warnings}
