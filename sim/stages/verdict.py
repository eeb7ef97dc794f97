"""Validation verdict: PASS/FAIL per criterion and overall (``python pipeline.py validate``).

:func:`validate_stage` judges the merged ``results`` of the upstream stages against the criteria of
``settings.validate`` in bench.yaml (defaults :data:`DEFAULT_CRITERIA`).  Criteria come in groups;
every one reports ``value``, ``limit``, ``pass``, ``group`` and ``why`` (what it tests):

- ``feasibility`` (from the ``holdout`` stage, measured actuators): ``thrust_to_weight`` — the
  highest measured thrusts over the weight; ``hover_pwm_in_measured_range`` — every motor hovers
  inside its measured PWM range with a control margin.  Limits: ``settings.holdout``.  From the
  simulator: ``hover_trim`` — a hover trim exists and every rotor's trim PWM lies between the dead
  zone and ``pwm_max`` (``linearize``); ``controller_design`` — present when a stage could not design
  an LQR (it then names the stage and the design).
- ``prediction`` (``holdout``): each identified sub-model predicts bench points it was not fitted on
  (RPM/V leave-one-out, other logs' speeds, K_T ω² vs thrust, K_Q ω³ vs electrical power), per motor
  against a stated model tolerance plus the instruments' resolution; ``endurance``: capacity over
  the model's current at the endurance log's PWM vs the measured voltage knee.
- ``geometry`` (``motor_test``): each motor stepped alone, measured angular acceleration vs
  I^-1 E[3:, i] d(ω_i²) (positions and motor order, magnitude, spin); without a motor-test log
  "not checked" (geometry and spins taken on trust).
- ``plausibility`` (a ``plausibility`` stage, when the graph has one): copied like the others.
- ``robustness`` (``montecarlo``): ``montecarlo_success`` for the controller named by
  ``robust_controller`` (default the LQR with integral action, ``lqi``), designed on the nominal
  model and flown on vehicles drawn from the identified uncertainty; PASS when the lower end of the
  Wilson 95 % interval of its success rate is at least ``montecarlo_success_min``.  Every flown
  controller also gets ``montecarlo_success_<name>`` (reported) and the summary says which ones the
  model is safe to fly with.  The sensitivity ranking names the parameters that drive the failures.
- ``nominal`` (``realistic``): the thesis's realistic loop (4.3.2) on the nominal model: attitude
  std and max error (test 1), Z settling and offset (test 2).
- ``information`` (never counted): the closed-loop poles.  An LQR's closed loop is stable by
  construction, so these cannot fail for a correct implementation and are no evidence.

A criterion whose input is missing (stage skipped) has ``pass: null`` and is listed as not
evaluated; the verdict is PASS only when something was evaluated and nothing failed.  Every criterion
carries ``bench_test``: the bench test to repeat when it fails (its own, naming the motor, or
:data:`BENCH_TEST`; the nominal and robustness criteria: ranked by the Monte Carlo sensitivity).
"""
from __future__ import annotations

import math
from typing import Mapping

from sim.util import get_path, wilson_interval

__all__ = ["DEFAULT_CRITERIA", "validate_stage", "merge_criteria", "evaluate_vehicle", "failed_lines", "BENCH_TEST"]

DEFAULT_CRITERIA = {
    "continuous_poles_max_real": 0.0,   # [rad/s] information only
    "discrete_poles_max_abs": 1.0,      # [-] information only
    "attitude_std_max_deg": 2.0,        # [deg]
    "attitude_max_err_max_deg": 5.0,    # [deg]
    "z_settle_max_s": 10.0,             # [s]
    "montecarlo_success_min": 0.90,     # [-] lower end of the Wilson 95 % interval of the success rate
    "z_offset_max_m": 0.25,             # [m] |final Z - (-1 m)| of test 2 (None: off)
}

#: settings.validate keys that are not numeric limits
TEXT_SETTINGS = {"robust_controller": "lqi"}

#: the bench test behind each criterion (repeated when it fails; the criteria that know the motor or the
#: ranked parameters name them instead)
BENCH_TEST = {
    "thrust_to_weight": "pwm_rpm_per_volt or thrust_stand: thrust at the top of each motor's PWM range; and "
                        "the weighing of the vehicle (mass)",
    "hover_pwm_in_measured_range": "pwm_rpm_per_volt or thrust_stand: extend each motor's measured PWM range",
    "hover_trim": "vehicle.rotors: measure the hub positions from the CG (and record a motor_test)",
    "controller_design": "vehicle.rotors and motor_test (geometry, spins); inertia_oscillations",
    "attitude_std": "imu_noise with motors on (the noise the EKF is tuned on); inertia_oscillations",
    "attitude_max_error": "imu_noise with motors on; inertia_oscillations",
    "z_settled": "pwm_rpm_per_volt (RPM/V lines, K_T); weighing of the vehicle (mass)",
    "z_offset": "pwm_rpm_per_volt (RPM/V lines, K_T); weighing of the vehicle (mass)",
    "montecarlo_success": "the bench tests of the parameters the sensitivity ranking names",
}

#: what each group of criteria tests (shown in the report)
GROUPS = {
    "feasibility": "can the measured actuators lift and control this vehicle?",
    "prediction": "does each identified sub-model predict bench measurements it was not fitted on?",
    "robustness": "do the controller and EKF, designed on the nominal model, fly the vehicles the "
                  "identified uncertainty allows?",
    "nominal": "does the thesis's realistic loop (4.3.2) meet its limits on the nominal model?",
    "geometry": "does each motor, stepped alone, turn the vehicle the way the model's allocation and inertia "
                "say (positions, motor order, spins, K_T and inertia)?",
    "plausibility": "are the identified numbers physically possible for this vehicle and its logs?",
    "information": "reported, never counted",
}


def merge_criteria(criteria: Mapping | None) -> dict:
    """DEFAULT_CRITERIA updated with ``criteria``; unknown keys raise ValueError naming them.

    Parameters
    ----------
    criteria : Mapping or None
        ``settings.validate`` of bench.yaml: numbers (units in the key names) or None (criterion
        off); text settings are skipped.
    """
    c = dict(DEFAULT_CRITERIA)
    for k, v in dict(criteria or {}).items():
        if k in TEXT_SETTINGS:
            continue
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

    Parameters
    ----------
    metrics : Mapping
        The keys above ([deg], [s]; ``z_final_m`` [m] when ``z_offset_max_m`` is set).
    criteria : Mapping
        Merged with :data:`DEFAULT_CRITERIA` (:func:`merge_criteria`).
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


def _criterion(value, limit, ok, why, group="nominal", **extra):
    return {"value": value, "limit": limit, "pass": None if ok is None else bool(ok), "why": why,
            "group": group, **extra}


def validate_stage(results: Mapping, criteria: Mapping | None = None, skipped: Mapping | None = None) -> dict:
    """Stage: PASS/FAIL per criterion and the overall verdict.

    Parameters
    ----------
    results : mapping
        Merged ``results`` of the upstream model stages (keys ``lqr6``, ``lqr6_discrete``,
        ``realistic``, ``montecarlo``, ``trim`` (linearize: trim PWM [us] and the rotors outside
        [dead zone, pwm_max]), ``hover_trim`` ({exists: false, why}: no trim), ``design_failures``
        ({stage: what could not be designed and why}); any may be missing).
    criteria : mapping, optional
        ``settings.validate`` of bench.yaml (see :data:`DEFAULT_CRITERIA`).
    skipped : mapping, optional
        {stage: reason} of the skipped upstream stages, named in the criteria they leave unevaluated.

    Returns
    -------
    dict
        ``results``: ``{"verdict": "PASS" | "FAIL", "criteria": {name: {value, limit, pass, why}},
        "verdict_summary": str, "validation_limits": {...}}``; ``checks``; ``warnings``
        (the failed and skipped criteria).
    """
    c = merge_criteria(criteria)
    results = results or {}
    skipped = dict(skipped or {})
    crit = {}
    _continuous_poles(crit, results, c)
    _discrete_poles(crit, results, c)
    rl = results.get("realistic") if isinstance(results.get("realistic"), Mapping) else None
    _realistic_attitude(crit, rl, c, _missing("realistic", skipped))
    _realistic_height(crit, rl, c, _missing("realistic", skipped))
    # ---- Monte Carlo: robustness over the identified uncertainty
    failures = results.get("design_failures") if isinstance(results.get("design_failures"), Mapping) else {}
    _robustness(crit, results.get("montecarlo"), c, str(dict(criteria or {}).get(
        "robust_controller", TEXT_SETTINGS["robust_controller"])), _missing("montecarlo", skipped, "Monte Carlo"))
    _drawn_without_trim(crit, failures.get("montecarlo"), c)
    # ---- holdout: feasibility and held-out prediction from the measured actuators
    _holdout(crit, get_path(results, "holdout.criteria", None), _missing("holdout", skipped))
    _hover_trim(crit, results.get("hover_trim"), results.get("trim"))
    _controller_design(crit, failures)
    _copy_group(crit, get_path(results, "motor_test.criteria", None), "geometry",
                _missing("motor_test", skipped, "motor-test"), MOTOR_TEST_NAMES)
    _copy_group(crit, get_path(results, "plausibility.criteria", None), "plausibility",
                _missing("plausibility", skipped), ())
    _bench_tests(crit, results.get("montecarlo"))
    return _verdict(crit, c)


def _missing(stage: str, skipped: Mapping, label: str | None = None) -> str:
    """Why the criteria of ``stage`` are not evaluated: its skip reason, else 'stage missing'."""
    if stage in skipped:
        return f"not evaluated: {stage} skipped ({skipped[stage]})"
    return f"not evaluated: {label or stage} stage missing"


def _hover_trim(crit: dict, ht, trim) -> None:
    """``hover_trim`` (feasibility): a trim exists and every rotor's PWM [us] lies in [dead zone, pwm_max]."""
    no_trim = isinstance(ht, Mapping) and not ht.get("exists")
    has_range = isinstance(trim, Mapping) and "pwm_range_us" in trim
    if not has_range:
        if isinstance(ht, Mapping):
            crit["hover_trim"] = _criterion(None, None, not no_trim, "the simulator found a hover trim "
                                            "(positive thrusts balancing weight and moments): "
                                            + str(ht.get("why", "")), group="feasibility")
        return
    lo, hi = trim["pwm_range_us"]
    pwm = [float(p) for p in trim.get("pwm_us") or []]
    out = list(trim.get("outside_pwm_range") or [])
    why = (f"hover trim at Z = -1 m: every rotor's PWM between the dead zone {lo:g} us (below it the rotor "
           f"does not turn) and pwm_max {hi:g} us; trim PWM " + ", ".join(f"{p:.1f}" for p in pwm) + " us")
    if out:
        why += "; outside: " + ", ".join(f"rotor {o['rotor']} at {o['pwm_us']:.1f} us ({o['bound']})" for o in out)
    if no_trim:
        why += "; stages without a hover trim: " + str(ht.get("why", ""))
    crit["hover_trim"] = _criterion(pwm, [lo, hi], not out and not no_trim, why, group="feasibility",
                                    rotors_outside=[o["rotor"] for o in out])


def _drawn_without_trim(crit: dict, failure, c: Mapping) -> None:
    """``montecarlo_success`` fails when a vehicle drawn from the identified uncertainty has no hover trim."""
    if not isinstance(failure, Mapping) or failure.get("kind") != "drawn trim":
        return
    crit["montecarlo_success"] = _criterion(
        None, c["montecarlo_success_min"], False, f"the Monte Carlo could not fly: {failure.get('what')} has "
        f"no hover trim ({failure.get('error')}): the identified uncertainty admits vehicles that cannot hover",
        group="robustness")


def _controller_design(crit: dict, failures) -> None:
    """``controller_design`` (feasibility, only when something failed): the LQRs that could not be designed."""
    lqr = {stage: f for stage, f in failures.items() if isinstance(f, Mapping) and f.get("kind") == "LQR"}
    if not lqr:
        return
    what = [f"{stage}: {f.get('what')}" for stage, f in lqr.items()]
    why = "could not be designed: " + "; ".join(f"{stage}: {f.get('what')} ({f.get('error')})"
                                                for stage, f in lqr.items())
    crit["controller_design"] = _criterion(what, None, False, why, group="feasibility")


def _continuous_poles(crit: dict, results: Mapping, c: Mapping) -> None:
    """``closed_loop_continuous`` (information): max Re(pole) [rad/s] of the continuous 6-state loops."""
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
            val, lim, None, "information, not evidence (an LQR closed loop is stable by construction): "
            "max Re(pole) of the continuous 6-state closed loops: "
            + ", ".join(f"{k}: {v:.4g}" for k, v in worst.items())
            + " (12-state loop left out: its uncontrollable pair is at 0 by construction)",
            group="information", within_limit=bool(val < lim))
    else:
        crit["closed_loop_continuous"] = _criterion(None, lim, None, "not evaluated: no continuous poles "
                                                    "(control and realistic stages missing)", group="information")


def _discrete_poles(crit: dict, results: Mapping, c: Mapping) -> None:
    """``closed_loop_discrete`` (information): max |z| [-] of the discrete closed loops."""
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
            val, lim, None, "information, not evidence (a discrete LQR closed loop is stable by construction): "
            "max |z| of the discrete (Ts = 0.02 s) closed loops: "
            + ", ".join(f"{k}: {v:.5f}" for k, v in worst.items()), group="information",
            within_limit=bool(val < lim))
    else:
        crit["closed_loop_discrete"] = _criterion(None, lim, None, "not evaluated: no discrete poles",
                                                  group="information")


def _realistic_attitude(crit: dict, rl: Mapping | None, c: Mapping, missing: str) -> None:
    """``attitude_std`` and ``attitude_max_error`` [deg] of the realistic loop's test 1."""
    div = bool(rl.get("diverged")) if rl else False
    for name, keys, lim_key, what in (
            ("attitude_std", ("phi_std_deg", "theta_std_deg"), "attitude_std_max_deg", "std"),
            ("attitude_max_error", ("phi_max_err_deg", "theta_max_err_deg"), "attitude_max_err_max_deg",
             "max |error|")):
        lim = c[lim_key]
        if rl is None:
            crit[name] = _criterion(None, lim, None, missing)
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


def _realistic_height(crit: dict, rl: Mapping | None, c: Mapping, missing: str) -> None:
    """``z_settled`` [s] and ``z_offset`` [m] of the realistic loop's test 2."""
    div = bool(rl.get("diverged")) if rl else False
    lim = c["z_settle_max_s"]
    if rl is None:
        crit["z_settled"] = _criterion(None, lim, None, missing)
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
            crit["z_offset"] = _criterion(None, lim, None, missing)
        elif zf is None or div:
            crit["z_offset"] = _criterion(None, lim, False, "no finite final Z in test 2")
        else:
            crit["z_offset"] = _criterion(abs(zf + 1.0), lim, abs(zf + 1.0) <= lim,
                                          f"test 2 final Z {zf:.4f} m (mean of the last 2 s) vs -1 m")


def _safe_controllers(crit: dict) -> tuple[list, list]:
    """The controllers shown safe to fly with (Wilson lower end >= the limit) and the others."""
    safe, unsafe = [], []
    for name, cr in crit.items():
        if name.startswith("montecarlo_success_") and cr.get("controller"):
            (safe if cr.get("pass") else unsafe).append(cr["controller"])
    return safe, unsafe


def _verdict(crit: dict, c: Mapping) -> dict:
    """The stage result from the criteria ``crit``: PASS when something was evaluated and nothing failed."""
    info = [k for k, v in crit.items() if v.get("group") == "information" or v.get("info_only")]
    evaluated = {k: v for k, v in crit.items() if v["pass"] is not None and k not in info}
    failed = [k for k, v in evaluated.items() if not v["pass"]]
    skipped = [k for k, v in crit.items() if v["pass"] is None and k not in info]
    verdict = "PASS" if evaluated and not failed else "FAIL"
    summary = (f"{verdict}: {len(evaluated) - len(failed)}/{len(evaluated)} criteria pass"
               + (f"; failed: {', '.join(failed)}" if failed else "")
               + (f"; not evaluated: {', '.join(skipped)}" if skipped else ""))
    safe, unsafe = _safe_controllers(crit)
    req = (crit.get("montecarlo_success") or {}).get("controller")
    if safe or unsafe:
        summary += ("; safe to fly with: " + (", ".join(safe) if safe else "no controller")
                    + (f" (not shown safe: {', '.join(unsafe)})" if unsafe else "")
                    + (f"; the verdict requires {req}" if req else ""))
    trust = [k for k, v in crit.items() if v.get("not_checked")]
    if trust:
        summary += "; not checked (taken on trust): geometry and spins (no motor_test log)"
    warnings = []
    if verdict == "FAIL":
        warnings.append("validation verdict FAIL: " + "; ".join(
            f"{k} = {crit[k]['value']} (limit {crit[k]['limit']}; repeat: {crit[k].get('bench_test')}): "
            f"{crit[k]['why']}" for k in failed)
            if failed else "validation verdict FAIL: no criterion could be evaluated")
    if skipped:
        warnings.append("validation criteria not evaluated: " + ", ".join(skipped))
    checks = [{"name": "validation verdict", "ours": verdict, "thesis": None, "unit": "", "status": "info",
               "reason": summary}]
    return {"results": {"verdict": verdict, "criteria": crit, "verdict_summary": summary,
                        "validation_limits": c, "groups": GROUPS, "failed": failed, "not_evaluated": skipped,
                        "safe_to_fly_with": safe, "required_controller": req,
                        "failed_lines": failed_lines({"failed": failed, "criteria": crit})},
            "tables": {}, "figures": {}, "checks": checks, "warnings": warnings}


def _robustness(crit: dict, mc, c: Mapping, controller: str,
                missing: str = "not evaluated: Monte Carlo stage missing") -> None:
    """``montecarlo_success``: Wilson 95 % lower bound of the chosen controller's success rate >= limit."""
    lim = c["montecarlo_success_min"]
    if not isinstance(mc, Mapping) or _num(mc.get("success_rate")) is None:
        crit["montecarlo_success"] = _criterion(None, lim, None, missing, group="robustness")
        return
    ctrls = mc.get("controllers") if isinstance(mc.get("controllers"), Mapping) else {}
    entry = ctrls.get(controller)
    if entry is None:          # a Monte Carlo of the thesis controller only
        controller = "thesis_lqr"
        n = int(mc.get("n") or 0)
        entry = {"n": n, "success_rate": _num(mc.get("success_rate")), "per_criterion": mc.get("per_criterion")}
        entry["n_success"] = round((entry["success_rate"] or 0.0) * n)
    n = int(entry.get("n") or 0)
    k = int(entry.get("n_success") if entry.get("n_success") is not None else round(entry["success_rate"] * n))
    lo, hi = entry.get("ci95") or wilson_interval(k, n)
    sr = k / n if n else None
    per = entry.get("per_criterion") or {}
    sens = get_path(mc, f"sensitivity.{controller}", None) or []
    top = ", ".join(f"{s_.get('parameter')} ({s_.get('bench_test', '')})" for s_ in sens[:3]
                    if isinstance(s_, Mapping))
    others = {name: e.get("success_rate") for name, e in ctrls.items() if name != controller and isinstance(e, Mapping)}
    why = (f"controller '{controller}' designed on the nominal model, flown on {n} vehicles drawn from the identified "
           f"uncertainty: {k}/{n} meet every per-vehicle criterion, Wilson 95 % interval [{lo:.3f}, {hi:.3f}]; "
           f"PASS when its lower end >= the limit" + (
               "; per criterion " + ", ".join(f"{kk} {_num(v.get('p')):.3f}" for kk, v in per.items()
                                              if isinstance(v, Mapping) and _num(v.get("p")) is not None)
               if per else "") + (f"; failures driven most by: {top}" if top else "") + (
               "; other controllers: " + ", ".join(f"{kk} {v:.3f}" for kk, v in others.items() if v is not None)
               if others else ""))
    crit["montecarlo_success"] = _criterion(sr, lim, None if lim is None else lo >= lim, why, group="robustness",
                                            ci95=[lo, hi], controller=controller, n=n,
                                            info_only=lim is None, bench_test=_ranked_tests(sens))
    for name, e in ctrls.items():
        if isinstance(e, Mapping) and e.get("n"):
            _controller_robustness(crit, name, e, lim, get_path(mc, f"sensitivity.{name}", None) or [],
                                   name == controller)


def _holdout(crit: dict, hc, missing: str = "not evaluated: holdout stage missing") -> None:
    """Copy the holdout stage's feasibility and prediction criteria into the verdict."""
    feas = ("thrust_to_weight", "hover_pwm_in_measured_range")
    if not isinstance(hc, Mapping):
        for name in feas:
            crit[name] = _criterion(None, None, None, missing, group="feasibility")
        return
    for name, h in hc.items():
        if not isinstance(h, Mapping):
            continue
        group = "feasibility" if name in feas else "prediction"
        extra = {k: v for k, v in h.items() if k in ("fit_error", "resolution_limit", "unit", "n_points", "basis",
                                                     "motors", "worst_motor", "failed_motors", "bench_test",
                                                     "model_tolerance")}
        crit[name] = _criterion(_num(h.get("value")), _num(h.get("limit")), h.get("pass"), str(h.get("why", "")),
                                group=group, info_only=bool(h.get("info_only")), **extra)


MOTOR_TEST_NAMES = ("motor_test_position", "motor_test_magnitude", "motor_test_spin")


def _copy_group(crit: dict, src, group: str, missing: str, expected: tuple) -> None:
    """Copy an upstream stage's criteria (``src``: name -> {value, limit, pass, why, ...}) into group ``group``;
    without them, the ``expected`` names get ``pass`` None with the reason ``missing``."""
    if not isinstance(src, Mapping):
        for name in expected:
            crit[name] = _criterion(None, None, None, missing + "; the rotor positions, the motor order and the "
                                    "spins of bench.yaml are taken on trust", group=group, not_checked=True,
                                    bench_test="motor_test: every motor")
        return
    for name, h in src.items():
        if not isinstance(h, Mapping):
            continue
        extra = {k: v for k, v in h.items() if k not in ("value", "limit", "pass", "why", "group")}
        crit[name] = _criterion(h.get("value") if isinstance(h.get("value"), list) else _num(h.get("value")),
                                h.get("limit") if isinstance(h.get("limit"), list) else _num(h.get("limit")),
                                h.get("pass"), str(h.get("why", "")), group=group, **extra)


def _ranked_tests(sens) -> str:
    """The bench tests of the three parameters the sensitivity ranking puts first (one per test)."""
    out = []
    for e in sens or []:
        if isinstance(e, Mapping) and e.get("bench_test") and e["bench_test"] not in out:
            out.append(f"{e['bench_test']} ({e.get('parameter')})")
        if len(out) == 3:
            break
    return ("ranked by the Monte Carlo sensitivity: " + "; ".join(out)) if out else BENCH_TEST["montecarlo_success"]


def _controller_robustness(crit: dict, name: str, e: Mapping, lim, sens, required: bool) -> None:
    """``montecarlo_success_<controller>``: each controller's success rate with its Wilson 95 % interval
    (counted only through ``montecarlo_success`` for the controller the verdict requires)."""
    n = int(e.get("n") or 0)
    k = int(e.get("n_success") if e.get("n_success") is not None else round(_num(e.get("success_rate")) * n))
    lo, hi = e.get("ci95") or wilson_interval(k, n)
    safe = None if lim is None else bool(lo >= lim)
    why = (f"controller '{name}' on {n} drawn vehicles: {k}/{n} succeed, Wilson 95 % [{lo:.3f}, {hi:.3f}]; "
           + ("safe to fly with" if safe else "NOT shown safe to fly with" if safe is False else "no limit set")
           + (" (the controller the overall verdict requires: montecarlo_success)" if required
              else " (reported; settings.validate.robust_controller chooses the one the verdict requires)"))
    crit[f"montecarlo_success_{name}"] = _criterion(k / n if n else None, lim, safe, why, group="robustness",
                                                    ci95=[lo, hi], controller=name, n=n, info_only=True,
                                                    required=required, bench_test=_ranked_tests(sens))


def _bench_tests(crit: dict, mc) -> None:
    """Every criterion without its own ``bench_test`` gets the one of :data:`BENCH_TEST` (nominal-loop
    criteria: the tests ranked by the Monte Carlo sensitivity of the required controller, when there is one)."""
    sens = None
    if isinstance(mc, Mapping):
        req = (crit.get("montecarlo_success") or {}).get("controller")
        sens = get_path(mc, f"sensitivity.{req}", None)
    for name, cr in crit.items():
        if cr.get("bench_test"):
            continue
        if cr.get("group") == "nominal" and sens:
            cr["bench_test"] = _ranked_tests(sens)
        elif name in BENCH_TEST:
            cr["bench_test"] = BENCH_TEST[name]
        elif cr.get("group") == "information":
            cr["bench_test"] = None


def failed_lines(results: Mapping) -> list[str]:
    """One line per failed criterion of a validate result: name, value, limit and the bench test to repeat.

    Parameters
    ----------
    results : Mapping
        The validate stage's ``results`` (``criteria``, ``failed``).
    """
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, list):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return str(v)

    out = []
    for name in results.get("failed") or []:
        cr = (results.get("criteria") or {}).get(name) or {}
        unit = f" {cr['unit']}" if cr.get("unit") and cr.get("unit") != "1" else ""
        out.append(f"failed {name}: {fmt(cr.get('value'))}{unit} (limit {fmt(cr.get('limit'))}{unit}); "
                   f"repeat: {cr.get('bench_test') or 'see the criterion'}")
    return out
