"""Runner adapters for the simulator stages (thesis Chapter 4).

The runner hands each stage the parsed params.yaml (``StageInput.params``); ``sim.plant.params`` is the
one place that turns it into numbers (a :class:`sim.plant.params.Vehicle`).  aliv3_ident may import sim;
sim never imports aliv3_ident.  bench.yaml's top-level ``compare_thesis`` (``StageInput.bench``) tells
the stages whether to add their checks against the thesis's printed numbers.  A stage whose hover trim
or LQR cannot be designed returns a skipped result recording the failure
(:func:`sim.stages.feasibility.records_design_failure`); :func:`validate` turns it into a failed
criterion.
"""

from __future__ import annotations

import functools

from aliv3_ident.core.results import StageInput


def _compare_thesis(inp: StageInput) -> bool:
    """bench.yaml's top-level ``compare_thesis`` (default false: not the thesis's vehicle)."""
    return bool((inp.bench or {}).get("compare_thesis", False))


def _vehicle(inp: StageInput):
    from sim.plant.params import Vehicle

    return Vehicle.from_dict(inp.params or {}, source="params.yaml")


def _needs_full_model(func):
    """Skip (with the reason) instead of failing when params.yaml lacks what the simulator needs.

    A campaign with only some logs (e.g. one thrust-stand file) identifies part of the model; the
    simulator stages then have nothing to fly.
    """

    @functools.wraps(func)
    def wrapper(inp: StageInput):
        from sim.plant.params import ParamsError

        if not (inp.params or {}).get("vehicle"):
            return {"skipped": "no vehicle in params.yaml (a stand-only or IMU-only campaign): nothing to fly"}
        try:
            return func(inp)
        except ParamsError as e:
            return {"skipped": f"params.yaml is incomplete for the simulator: {e}"}

    return wrapper


@_needs_full_model
def linearize(inp: StageInput):
    """A, B, C, D at hover, ranks and Kalman decomposition (4.1.2, Appendix C).

    Parameters
    ----------
    inp : StageInput
        The runner's input; the vehicle comes from ``inp.params`` (params.yaml, SI).
    """
    from sim.stages.chapter4 import linearize_stage

    res = linearize_stage(_vehicle(inp), compare_thesis=_compare_thesis(inp))
    # the matrices also as CSV (state/input/output names as labels) for MATLAB or a spreadsheet
    res.setdefault("files", {}).update({f"linearization/{name}.csv": df.to_csv()
                                        for name, df in res.get("tables", {}).items()})
    return res


@_needs_full_model
def control(inp: StageInput):
    """LQR 12- and 6-state, continuous and discrete; step metrics (4.1.3, 4.3.1).

    Parameters
    ----------
    inp : StageInput
        The runner's input; the vehicle comes from ``inp.params`` (params.yaml, SI).
    """
    from sim.stages.chapter4 import control_stage

    return control_stage(_vehicle(inp), compare_thesis=_compare_thesis(inp))


@_needs_full_model
def scenarios(inp: StageInput):
    """Ideal-sensor scenarios (Figures 4.1, 4.4, 4.7-4.12) and Table 4.4-like metrics.

    Parameters
    ----------
    inp : StageInput
        The runner's input; the vehicle comes from ``inp.params`` (params.yaml, SI); ``settings.seed``.
    """
    from sim.stages.chapter4 import scenarios_stage

    return scenarios_stage(_vehicle(inp), seed=int(inp.settings.get("seed", 0)), compare_thesis=_compare_thesis(inp))


@_needs_full_model
def realistic(inp: StageInput):
    """Closed loop with EKF, high-pass vertical velocity and noisy sensors (4.3.2).

    Parameters
    ----------
    inp : StageInput
        The runner's input; the vehicle comes from ``inp.params`` (params.yaml, SI); ``settings`` of the stage.
    """
    from sim.stages.realistic import realistic_stage

    return realistic_stage(_vehicle(inp), settings=inp.settings, compare_thesis=_compare_thesis(inp))


@_needs_full_model
def montecarlo(inp: StageInput):
    """Monte Carlo over the identified uncertainty (N vehicles, seeded).

    Parameters
    ----------
    inp : StageInput
        The runner's input; the vehicle comes from ``inp.params`` (params.yaml, SI); ``settings`` and ``options`` of the stage.
    """
    from sim.stages.montecarlo import montecarlo_stage

    opts = dict(inp.options)
    settings = dict(inp.settings)
    settings.setdefault("progress", False)   # the runner shows the run's progress bar
    if opts.get("dask"):
        import importlib.util

        from aliv3_ident.core.errors import InputError

        if importlib.util.find_spec("distributed") is None:
            raise InputError("--dask needs dask.distributed (pip install '.[dask]')", column="--dask")
    return montecarlo_stage(_vehicle(inp), inp.params or {}, n=int(opts.get("n", settings.pop("n", 200))),
                            workers=opts.get("workers", settings.pop("workers", None)),
                            dask=opts.get("dask"), seed=int(opts.get("seed", settings.pop("seed", 0))),
                            settings=settings, evidence=_model_form_evidence(inp))


def _model_form_evidence(inp: StageInput) -> dict:
    """What the Monte Carlo's model-form draws read beside params.yaml: the holdout stage's results and
    the endurance log's voltages [V] over time [s] with the motors stage's knee [s]."""
    out = {}
    hold = inp.upstream.get("holdout")
    if hold is not None and not hold.skipped:
        out["holdout"] = (hold.results or {}).get("holdout") or {}
    mot = inp.upstream.get("motors")
    knee = ((mot.results or {}).get("endurance") or {}).get("knee_s") if mot is not None and not mot.skipped else None
    for name, t in inp.tables.items():
        if inp.logs[name].kind == "endurance" and {"time_s", "voltage_V"} <= set(t.columns):
            out["endurance"] = {"time_s": t["time_s"].tolist(), "voltage_V": t["voltage_V"].tolist(),
                                "knee_s": knee, "log": name}
            break
    return out


@_needs_full_model
def tilt(inp: StageInput):
    """Tilt-rotor model with servos and GPS: trims, ranks, tilt scenarios (the thesis's future work).

    Skipped for a vehicle without ``vehicle.tilt`` (no tilting rotors).

    Parameters
    ----------
    inp : StageInput
        The runner's input; the vehicle comes from ``inp.params`` (params.yaml, SI); ``settings`` of the stage.
    """
    from sim.stages.tilt import tilt_stage

    return tilt_stage(_vehicle(inp), settings=inp.settings, compare_thesis=_compare_thesis(inp))


@_needs_full_model
def motor_test(inp: StageInput):
    """Motor-test criteria: each motor's measured angular acceleration against I^-1 E[3:, i] d(w_i^2).

    Parameters
    ----------
    inp : StageInput
        The runner's input: the ``motor_test`` tables, ``settings.motor_test`` and params.yaml.
    """
    from aliv3_ident.identify import motor_test as mt

    v = _vehicle(inp)
    s = mt.settings(inp.settings)
    model = {"rotor_ids": v.rotor_ids, "E": v.effectiveness, "inertia": v.inertia, "slope": v.rpmv_slope,
             "intercept": v.rpmv_intercept, "dead_zone": v.dead_zone, "voltage": v.battery_voltage}
    per = mt.measure(inp.tables, inp.logs, model, s)
    synthetic = any(bool((l.meta or {}).get("synthetic")) for l in inp.logs.values())
    crit = mt.criteria(per, v.rotor_ids, s, synthetic=synthetic)
    warnings = [f"motor test: {n} failed for motor(s) {', '.join(c['failed_motors'])}" for n, c in crit.items()
                if c["failed_motors"]]
    if not inp.tables:
        warnings.append(mt.TRUST)
    return {"results": {"motor_test": {"criteria": crit, "steps": per, "settings": s, "synthetic": synthetic}},
            "warnings": warnings}


@_needs_full_model
def plausibility(inp: StageInput):
    """Physical plausibility of params.yaml and the logs (inertia triangle and bound, cells, dead zone, noise).

    Parameters
    ----------
    inp : StageInput
        The runner's input: params.yaml, bench.yaml (battery.cells) and the endurance and PWM-RPM tables.
    """
    import numpy as np

    from aliv3_ident.identify.plausibility import criteria

    v = _vehicle(inp)
    radius = ((inp.params.get("propeller") or {}).get("radius") or {}).get("value")
    volts = [t["voltage_V"].to_numpy(float) for n, t in inp.tables.items()
             if inp.logs[n].kind == "endurance" and "voltage_V" in t]
    pts = []
    for n, t in inp.tables.items():
        if inp.logs[n].kind == "pwm_rpm":
            for c in [c for c in t.columns if c.startswith("speed_motor_")]:
                pts += [(p, w) for p, w in zip(t["pwm_us"].to_numpy(float), t[c].to_numpy(float)) if np.isfinite(w)]
    cells = (inp.bench.get("battery") or {}).get("cells")
    crit = criteria(v.mass, v.inertia, v.arm_length, radius, cells, np.concatenate(volts) if volts else None, pts,
                    v.dead_zone, v.noise_psd)
    warnings = [f"plausibility: {n}: {c['why']}" for n, c in crit.items() if c["pass"] is False
                or (c.get("info_only") and c["value"])]
    return {"results": {"plausibility": {"criteria": crit}}, "warnings": warnings}


def _upstream(inp: StageInput) -> tuple[dict, dict, dict]:
    """The merged results of the stages that ran, the skip reasons, and the recorded design failures."""
    results, skipped, failures = {}, {}, {}
    for name, r in inp.upstream.items():
        if not r.skipped:
            results.update(r.results)
            continue
        skipped[name] = r.skipped
        f = (r.results or {}).get("design_failure")
        if isinstance(f, dict):
            failures[name] = f
    return results, skipped, failures


def validate(inp: StageInput):
    """PASS/FAIL per criterion and the overall verdict (criteria from settings.validate).

    A stage that could not design its hover trim fails ``hover_trim``, one that could not design an
    LQR fails ``controller_design``; the criteria the skipped stages would have given name the reason.

    Parameters
    ----------
    inp : StageInput
        The runner's input: the upstream simulator stages' results and ``settings.validate``.
    """
    from sim.stages.verdict import validate_stage

    results, skipped, failures = _upstream(inp)
    no_trim = [n for n, f in failures.items() if f.get("kind") == "trim"]
    no_lqr = {n: f for n, f in failures.items() if f.get("kind") != "trim"}
    flown = [n for n in ("realistic", "montecarlo") if n in inp.upstream and not inp.upstream[n].skipped]
    if not flown and not failures:
        # a stand-only or IMU-only campaign: no vehicle to judge (the holdout stage reports its criteria)
        reasons = {}                       # one line per distinct reason, naming the stages it skipped
        for n, why in skipped.items():
            reasons.setdefault(why, []).append(n)
        return {"skipped": "no vehicle model to validate (" + "; ".join(
            f"{', '.join(ns)}: {why}" for why, ns in reasons.items()) + ")"}
    if no_trim:
        results["hover_trim"] = {"exists": False, "why": "; ".join(f"{n}: {skipped[n]}" for n in no_trim)}
    if no_lqr:
        results["design_failures"] = no_lqr
    if not results:
        return {"skipped": "no simulator results to judge (" + "; ".join(
            f"{n}: {why}" for n, why in skipped.items()) + ")"}
    return validate_stage(results, criteria=inp.settings, skipped=skipped)
