"""Monte Carlo robustness of the realistic closed loop over the identified uncertainty.

N vehicles are drawn from the uncertainties of params.yaml and each is flown, with the controller
and the EKF designed ONCE on the nominal parameters, through both tests of 4.3.2 (from rest, and
from X0 = [0, 0, 0, -2, 0.2, 0.2]). The result is the probability of meeting each criterion of
:mod:`sim.stages.verdict`, the distributions and the worst cases with their parameters.

Draws (seeded, :func:`draw_vehicles`; vehicle i depends only on (seed, i), not on N or chunking):

- motor lines: slope and intercept of each motor ~ normal with sd = ci95 half-width / 1.96 (or
  ``stderr``), correlated with ``rpmv_corr`` (default -0.99: an OLS fit over PWM 1150-1750 us
  has corr(slope, intercept) = -mean(PWM)/rms(PWM) = -0.992; drawn independently the two CIs
  would move the hover speed by ~4 % instead of ~0.5 %);
- K_T, K_Q: normal with their ``stderr`` (else the relative stderr of C_T, C_P);
- Ixx, Iyy, Izz and the mass: normal with their ``stderr`` (not drawn when absent);
- noise powers (gyro, accelerometer per axis, barometer) of the set used: Pow * chi2(nu)/nu with
  nu = 2 / rel^2, rel = ``stderr``/value if given, else ``noise_rel_sd`` (default 0.10, the
  spread of a power estimated from ~200 independent spectral averages);
- the motor lag tau (assumed): not drawn unless ``tau_rel_sd`` > 0 (and ``motor_lag`` true);
- model form (``model_form``, :mod:`sim.plant.model_form`), after every draw above: per-rotor K_T / K_Q
  spread, held-out prediction errors, battery voltage over the endurance curve, tau range, rotor positions.

Controllers: the thesis's proportional LQR (``thesis_lqr``, eqs. 4.24-4.25) and the LQR with integral
action on Z, phi, theta (``lqi``, :func:`sim.control.controllers.design_lqi`) fly the same vehicles with the same
sensor noise; each gets its success rate with the Wilson 95 % interval, and a sensitivity ranking of
the drawn parameters by how well |deviation| separates its failures from its successes
(:func:`sim.analysis.metrics.sensitivity_ranking`), with the bench test to repeat for each parameter.

Execution (:mod:`sim.stages.mc_execution`): all controllers, tests and vehicles of a chunk fly in ONE
vectorised batch (:func:`sim.analysis.closedloop.run_loops`), which has a fixed cost per batch and control
step; by default a chunk is n / (parallel workers) vehicles, or a multiple of the workers within the
memory cap. Every row of a batch is computed independently of the others, so the
results are identical for any chunking, any ``workers`` and for Dask. Chunks run in spawned processes
(``workers`` > 1) or on a Dask cluster (``dask`` = scheduler address or a ``distributed.Client``; its worker
threads are the workers); in-process, consecutive chunks fly as one batch up to the memory cap.
A tqdm progress bar on stderr shows the vehicles done (only on a terminal; ``progress: false``
switches it off).
"""
from __future__ import annotations

import math
from contextlib import nullcontext
from typing import Mapping, Sequence

import numpy as np

from sim.analysis.closedloop import DEFAULTS as REALISTIC_DEFAULTS
from sim.analysis.closedloop import merge_settings
from sim.control.controllers import CONTROLLERS, design_lqi, design_realistic
from sim.stages.feasibility import designing, records_design_failure
from sim.stages.figures import fig_montecarlo_distributions, fig_sensitivity
from sim.analysis.metrics import (BENCH_TESTS, SENSITIVITY_METHOD, offset_decomposition, sensitivity_ranking,
                                  wilson_interval)
from sim.plant.model_form import MODEL_FORM_DEFAULTS, MODEL_FORM_SOURCES, draw_model_form, model_form_sources
from sim.plant.params import Vehicle
from sim.util import jsonable
from sim.stages.mc_execution import _chunk_cap, _chunk_size, _dask_client, _execute, run_chunk
from sim.stages.verdict import evaluate_vehicle, merge_criteria

__all__ = ["MC_DEFAULTS", "draw_vehicles", "run_chunk", "montecarlo_stage", "uncertainty_sources"]

MC_DEFAULTS = {
    "duration_s": 15.0,       # both tests [s]; test 2 must leave time to settle (<= 10 s + hold)
    "chunk_size": None,       # vehicles per vectorised batch (None: n / workers, memory-capped, see
                              # _chunk_size; results do not depend on it: every row is computed independently)
    "controllers": list(CONTROLLERS),  # flown on the same vehicles and noise: thesis_lqr, lqi
    "progress": True,
    "worst": 5,               # worst cases reported
    "rpmv_corr": -0.99,
    "noise_rel_sd": 0.10,
    "tau_rel_sd": 0.0,
    "model_form": list(MODEL_FORM_SOURCES),   # model-form sources drawn when the data supports them
    "position_tol_m": MODEL_FORM_DEFAULTS["position_tol_m"],   # rotor hub tolerance, +- uniform [m] (assumed)
    "tau_range_rel": MODEL_FORM_DEFAULTS["tau_range_rel"],     # tau / tau_nominal, log-uniform (assumed)
    "holdout_rotors": MODEL_FORM_DEFAULTS["holdout_rotors"],   # held-out error: common | independent per rotor
    "criteria": {},           # overrides of sim.stages.verdict.DEFAULT_CRITERIA for the per-vehicle verdict
    "tests": ["hover", "ic"],
}
#: realistic-loop settings that make no sense per Monte Carlo vehicle
_NOT_MC = {"n_seeds", "compare_variants", "compare_height", "duration_s", "ic_duration_s", "seed", "controller"}


def _split_settings(settings) -> tuple[dict, dict]:
    mc = dict(MC_DEFAULTS)
    loop = {"compare_variants": False, "compare_height": False}
    for k, v in dict(settings or {}).items():
        if k in MC_DEFAULTS:
            mc[k] = v
        elif k in REALISTIC_DEFAULTS and k not in _NOT_MC:
            loop[k] = v
        elif k in ("n", "workers", "seed", "dask"):
            continue
        else:
            known = list(MC_DEFAULTS) + sorted(set(REALISTIC_DEFAULTS) - _NOT_MC)
            raise ValueError(f"montecarlo: unknown setting '{k}' (known: {', '.join(known)})")
    tests = list(mc["tests"])
    if not tests or any(t not in ("hover", "ic") for t in tests):
        raise ValueError("montecarlo: tests must be a non-empty subset of ['hover', 'ic']")
    mc["tests"] = tests
    ctrls = list(mc["controllers"])
    if not ctrls or any(c not in CONTROLLERS for c in ctrls) or len(set(ctrls)) != len(ctrls):
        raise ValueError(f"montecarlo: controllers must be distinct names from {list(CONTROLLERS)}")
    mc["controllers"] = ctrls
    if isinstance(mc["model_form"], str) or not all(isinstance(x, str) for x in mc["model_form"]):
        raise ValueError(f"montecarlo: model_form must be a list of source names from {list(MODEL_FORM_SOURCES)}")
    mc["model_form"] = list(mc["model_form"])
    return mc, merge_settings(loop)


# =========================================================================== draws
from sim.plant.uncertainty import uncertainty_sources, uncertainty_table  # noqa: E402  (reads params.yaml)


def _draw_lines(nominal: Vehicle, src: Mapping, rho: float, normals, dev: dict):
    """Drawn RPM/V lines (slope, intercept per rotor) from one pair of standard normals per rotor.

    The intercept's deviation is correlated ``rho`` with the slope's; ``dev`` gets ``slope_<id>`` and
    ``intercept_<id>`` (relative deviations).
    """
    slope, icpt = nominal.rpmv_slope.copy(), nominal.rpmv_intercept.copy()
    for m, (rid, (z1, z2)) in enumerate(zip(nominal.rotor_ids, normals)):
        rs, ri = src.get(f"slope_{rid}"), src.get(f"intercept_{rid}")
        if rs:
            dev[f"slope_{rid}"] = rs * z1
            slope[m] *= 1 + dev[f"slope_{rid}"]
        if ri:
            zi = rho * z1 + math.sqrt(max(0.0, 1 - rho * rho)) * z2 if rs else z2
            d_abs = abs(icpt[m]) * ri * zi
            dev[f"intercept_{rid}"] = d_abs / icpt[m]
            icpt[m] += d_abs
    return slope, icpt


def draw_vehicles(nominal: Vehicle, tree: Mapping, n: int, seed: int = 0, *, rpmv_corr: float = -0.99,
                  noise: str = "motors_on", noise_rel_sd: float = 0.10, tau_rel_sd: float = 0.0,
                  model_form: Mapping | None = None):
    """Draw ``n`` vehicles around ``nominal`` from the uncertainties of ``tree`` (params.yaml mapping).

    Vehicle i uses ``SeedSequence(seed).spawn(n)[i]`` (split into parameter and sensor streams), so it
    does not depend on ``n`` or on the chunking.

    Parameters
    ----------
    nominal : Vehicle
        The identified vehicle; each draw scales its parameters by (1 + deviation).
    tree : Mapping
        params.yaml as parsed, read by :func:`uncertainty_sources`.
    n : int
        Number of vehicles.
    seed : int
        Root of the SeedSequence.
    rpmv_corr : float
        Correlation [1] of each motor's RPM/V intercept deviation with its slope deviation (clipped
        to [-1, 1]).
    noise : str
        Noise set whose powers are drawn (chi-square factors).
    noise_rel_sd : float
        Relative sd [1] of a noise power without a ``stderr``.
    tau_rel_sd : float
        Relative sd [1] of the motor time constant (0: not drawn; deviations clipped at -0.9).
    model_form : Mapping, optional
        ``drawn`` of :func:`sim.plant.model_form.model_form_sources` (None: none), drawn from the same
        stream AFTER every other draw (:func:`sim.plant.model_form.draw_model_form`), so the others do not move.

    Returns
    -------
    vehicles : list of Vehicle
    deviations : list of dict
        Relative deviation of each drawn parameter (value / nominal - 1) per vehicle.
    sensor_seeds : list of SeedSequence
        The sensor seed of each vehicle.
    sources : dict
        :func:`uncertainty_sources` used.
    """
    src = uncertainty_sources(tree, noise, noise_rel_sd)
    kids = np.random.SeedSequence(int(seed)).spawn(int(n))
    vehicles, devs, sens = [], [], []
    rho = float(np.clip(rpmv_corr, -1.0, 1.0))
    for kid in kids:
        par, sn = kid.spawn(2)
        rng = np.random.default_rng(par)
        dev, ch = {}, {}
        z = rng.standard_normal(32)  # fixed layout: every source has its own slot
        if "mass" in src:
            dev["mass"] = src["mass"] * z[0]
            ch["mass"] = nominal.mass * (1 + dev["mass"])
        I = nominal.inertia.copy()
        for j, k in enumerate(("Ixx", "Iyy", "Izz")):
            if k in src:
                dev[k] = src[k] * z[1 + j]
                I[j] *= 1 + dev[k]
        ch["inertia"] = I
        for j, k in enumerate(("K_T", "K_Q")):
            if k in src:
                dev[k] = src[k] * z[4 + j]
                ch[k] = getattr(nominal, k) * (1 + dev[k])
        normals = [(z[6 + 2 * m], z[7 + 2 * m]) for m in range(min(4, nominal.n_rotors))]
        if tau_rel_sd > 0 and nominal.tau > 0:
            dev["tau"] = max(-0.9, tau_rel_sd * z[14])
            ch["tau"] = nominal.tau * (1 + dev["tau"])
        psd = {s: dict(v) for s, v in nominal.noise_psd.items()}
        cur = {k: np.array(v, float) if np.ndim(v) else float(v) for k, v in psd[noise].items()}
        slot = 16
        for sensor, axes in (("gyro", "xyz"), ("accel", "xyz"), ("baro", "")):
            for j, ax in enumerate(axes or [""]):
                key = f"noise_{sensor}" + (f"_{ax}" if ax else "")
                r = src.get(key)
                slot += 1
                if not r:
                    continue
                nu = 2.0 / (r * r)
                f = rng.chisquare(nu) / nu  # drawn from the same stream, fixed order
                dev[key] = f - 1.0
                if ax:
                    cur[sensor][j] *= f
                else:
                    cur[sensor] = cur[sensor] * f
        ch["noise_psd"] = {**psd, noise: cur}
        extra = rng.standard_normal(2 * max(0, nominal.n_rotors - 4))   # rotors 5.. after every other draw
        normals += [(extra[2 * k], extra[2 * k + 1]) for k in range(extra.size // 2)]
        ch["rpmv_slope"], ch["rpmv_intercept"] = _draw_lines(nominal, src, rho, normals, dev)
        if model_form:
            draw_model_form(nominal, model_form, rng, dev, ch)
        vehicles.append(nominal.replace(**ch))
        devs.append(dev)
        sens.append(sn)
    return vehicles, devs, sens, src


# =========================================================================== chunks
def _trim_imbalance(vehicles: Sequence[Vehicle], u0, quantizer: bool) -> list[dict]:
    """Forces of each drawn vehicle at the NOMINAL trim PWM: what the proportional LQR must hold.

    All vehicles in one vectorised motor chain (the same operations per vehicle as one at a time).

    Returns per vehicle ``trim_Mx_Nm``, ``trim_My_Nm`` (roll/pitch moments [N m]) and
    ``trim_thrust_excess_N`` (sum of thrusts - m g [N]).
    """
    from sim.plant.model import MotorOptions, motor_command, rotor_thrust_constants, stack_vehicles

    opts = MotorOptions(saturation=True, dead_zone=True, quantizer=quantizer, lag=False)
    stack = stack_vehicles(vehicles)
    w2 = motor_command(np.broadcast_to(np.asarray(u0, float), stack.slope.shape), stack, opts) ** 2
    T = np.array([rotor_thrust_constants(v) for v in vehicles]) * w2
    M = np.matmul(w2[:, None, :], np.transpose(stack.E[:, 3:5], (0, 2, 1)))[:, 0]   # (N, 2): Mx, My
    excess = T.sum(axis=1) - np.array([v.mass * v.gravity for v in vehicles])
    return [{"trim_Mx_Nm": float(mx), "trim_My_Nm": float(my), "trim_thrust_excess_N": float(e)}
            for (mx, my), e in zip(M.tolist(), excess.tolist())]


# =========================================================================== stage
def _inf(v):
    return math.inf if v is None else float(v)


def _criteria_list(mc, crit) -> list[str]:
    crits = ["stable"]
    if "hover" in mc["tests"]:
        crits += ["attitude_std", "attitude_max_error"]
    if "ic" in mc["tests"]:
        crits += ["z_settled"] + (["z_offset"] if crit.get("z_offset_max_m") is not None else [])
    return crits


def _score(m, mc, crit) -> float:
    """Worst ratio metric / limit over the criteria (> 1: fails); inf when diverged."""
    if m.get("diverged"):
        return math.inf
    parts = []
    if "hover" in mc["tests"]:
        parts.append(max(_inf(m.get("phi_std_deg")), _inf(m.get("theta_std_deg"))) / crit["attitude_std_max_deg"])
        parts.append(max(_inf(m.get("phi_max_err_deg")), _inf(m.get("theta_max_err_deg")))
                     / crit["attitude_max_err_max_deg"])
    if "ic" in mc["tests"]:
        zs = m.get("z_settle_s")
        parts.append(math.inf if zs is None else zs / crit["z_settle_max_s"])
        zf = m.get("z_final_m")
        if crit.get("z_offset_max_m") and zf is not None:
            parts.append(abs(zf + 1.0) / crit["z_offset_max_m"])
    return max(parts)


def _summarise(metrics, devs, derived, mc, crit, crits) -> dict:
    """Verdicts, success, Wilson interval, worst cases and the vehicle table of one controller."""
    import pandas as pd

    n = len(metrics)
    ev = []
    for m in metrics:
        e = evaluate_vehicle(m, crit)
        e["all"] = all(e[c] for c in crits)
        ev.append(e)
    limits = {"stable": "no divergence (finite, |phi|, |theta| < 60 deg)",
              "attitude_std": crit["attitude_std_max_deg"], "attitude_max_error": crit["attitude_max_err_max_deg"],
              "z_settled": crit["z_settle_max_s"], "z_offset": crit.get("z_offset_max_m")}
    per = {}
    for c in crits:
        k = sum(e[c] for e in ev)
        per[c] = {"p": k / n, "n_pass": int(k), "limit": limits[c]}
    k_all = int(sum(e["all"] for e in ev))
    scores = [_score(m, mc, crit) for m in metrics]
    order = sorted(range(n), key=lambda i: (-scores[i] if math.isfinite(scores[i]) else -1e300, i))
    worst = []
    for i in order[: max(0, int(mc["worst"]))]:
        worst.append({"index": i, "score": scores[i] if math.isfinite(scores[i]) else None,
                      "passed": bool(ev[i]["all"]), "failed": [c for c in crits if not ev[i][c]],
                      "metrics": dict(metrics[i]), "at_nominal_trim": derived[i],
                      "params_rel_dev": {k: float(v) for k, v in devs[i].items()}})
    rows = []
    for i, (m, e, d) in enumerate(zip(metrics, ev, devs)):
        rows.append({"vehicle": i, **m, **{f"pass_{c}": e[c] for c in crits}, "pass_all": e["all"],
                     "score": scores[i], **derived[i], **{f"dev_{k}": v for k, v in d.items()}})
    df = pd.DataFrame(rows)
    dist = {}
    for col in ("phi_std_deg", "theta_std_deg", "phi_max_err_deg", "theta_max_err_deg", "z_settle_s",
                "z_rise_s", "phi_rise_s", "theta_rise_s", "phi_mean_deg", "theta_mean_deg", "z_final_m"):
        if col in df:
            v = df[col].to_numpy(dtype=float)
            f = v[np.isfinite(v)]
            dist[col] = ({"p5": float(np.percentile(f, 5)), "p50": float(np.percentile(f, 50)),
                          "p95": float(np.percentile(f, 95)), "max": float(f.max()), "mean": float(f.mean()),
                          "n_finite": int(f.size)} if f.size else {"n_finite": 0})
    lo, hi = wilson_interval(k_all, n)
    return {"n": n, "n_success": k_all, "success_rate": k_all / n, "ci95": [lo, hi], "per_criterion": per,
            "worst": worst, "distributions": dist, "passed": [bool(e["all"]) for e in ev], "table": df}


@records_design_failure("montecarlo")
def montecarlo_stage(vehicle: Vehicle, tree: Mapping, n: int = 200, workers=None, dask=None, seed: int = 0,
                     settings=None, evidence: Mapping | None = None) -> dict:
    """Stage: N realistic closed loops over the identified uncertainty, per controller.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle (the controllers and the EKF are designed on it once).
    tree : mapping
        The parsed params.yaml the vehicle was read from; only its uncertainties (``stderr``, ``ci95``)
        are used (:func:`uncertainty_sources`).
    n : int
        Number of vehicles (default 200).
    workers : int, optional
        Local worker processes (None/1: in-process); the vehicles are split into ``workers`` vectorised
        chunks, or a multiple of ``workers`` within the memory cap (same results as serial).
    dask : str or distributed.Client, optional
        Dask scheduler address (e.g. 'tcp://host:8786') or a client; takes precedence over ``workers``.
    seed : int
        Root seed of the draws and of the sensor noise.
    settings : mapping, optional
        :data:`MC_DEFAULTS` keys and realistic-loop keys (``sim.analysis.closedloop.DEFAULTS``, except the
        per-stage ones such as ``n_seeds``).
    evidence : mapping, optional
        What the model-form draws read beside params.yaml (:func:`sim.plant.model_form.model_form_sources`):
        ``holdout`` (the holdout stage's results) and ``endurance`` (the endurance log's voltages and knee).

    Returns
    -------
    dict
        ``results`` {"montecarlo": {n, success_rate [-], per_criterion, worst, distributions (attitude
        in deg, heights in m, times in s) of the thesis LQR, ``controllers`` {name: {n, n_success,
        success_rate, ci95 (Wilson 95 %), per_criterion, worst, distributions}}, ``sensitivity``
        {name: [{parameter, score, direction, bench_test, ...}]}, ...}} (no wall-clock times),
        ``tables`` {"vehicles", "vehicles_lqi", "sensitivity"}, ``figures`` {"distributions",
        "sensitivity"}, ``checks``, ``warnings``; when the trim or a controller cannot be designed the
        skipped result of :func:`sim.stages.feasibility.records_design_failure`.
    """
    n = int(n)
    if n < 1:
        raise ValueError("montecarlo: n must be >= 1")
    mc, loop = _split_settings(settings)
    crit = merge_criteria(mc["criteria"])
    ctrls = list(mc["controllers"])
    nominal = vehicle
    design, dl = _design(nominal, loop)
    if float(mc["tau_rel_sd"]) > 0 and not loop["motor_lag"]:
        raise ValueError("montecarlo: tau_rel_sd > 0 needs motor_lag: true")
    mf = model_form_sources(tree, nominal, evidence, sources=mc["model_form"],
                            position_tol_m=float(mc["position_tol_m"]), tau_range_rel=mc["tau_range_rel"],
                            motor_lag=bool(loop["motor_lag"]), holdout_rotors=str(mc["holdout_rotors"]))
    vehicles, devs, seeds, src = draw_vehicles(
        nominal, tree, n, seed, rpmv_corr=float(mc["rpmv_corr"]), noise=loop["noise"],
        noise_rel_sd=float(mc["noise_rel_sd"]), tau_rel_sd=float(mc["tau_rel_sd"]), model_form=mf["drawn"])
    table = uncertainty_table(src, tree, mf, rpmv_corr=float(mc["rpmv_corr"]), noise=loop["noise"],
                              noise_rel_sd=float(mc["noise_rel_sd"]), tau_rel_sd=float(mc["tau_rel_sd"]))
    derived = _trim_imbalance(vehicles, design["u0"], bool(loop["quantizer"]))
    design_p = {"K": design["K"], "u0": design["u0"]}
    rows = len(ctrls) * len(mc["tests"])    # simulated rows per vehicle
    with _dask_client(dask) if dask else nullcontext((None, None)) as (client, label):
        local = int(workers or 1) if client is None else 1
        slots = max(1, sum(client.nthreads().values())) if client is not None else local   # Dask: worker threads
        cs = _chunk_size(mc, n, slots, rows)
        payloads = [{"vehicles": vehicles[i:i + cs], "seeds": seeds[i:i + cs], "design": design_p,
                     "design_lqi": dl, "controllers": ctrls, "nominal": nominal, "loop": loop, "mc": mc, "index": i}
                    for i in range(0, n, cs)]
        with designing("a vehicle drawn from the identified uncertainty", trim="drawn trim"):
            metrics, backend = _execute(payloads, local, client, bool(mc["progress"]), _chunk_cap(mc, rows), label)
    metrics.sort(key=lambda m: m["index"])
    crits = _criteria_list(mc, crit)
    summ = {c: _summarise([m[c] for m in metrics], devs, derived, mc, crit, crits) for c in ctrls}
    sens = {c: sensitivity_ranking(devs, summ[c]["passed"], BENCH_TESTS) for c in ctrls}
    targets = _offset_targets(mc, crit)
    offsets = {c: offset_decomposition(devs, [m[c] for m in metrics], targets)[:8] for c in ctrls}
    head = "thesis_lqr" if "thesis_lqr" in summ else ctrls[0]
    run = {"n": n, "seed": int(seed), "chunk_size": cs, "backend": backend, "src": src, "uncertainty": table}
    R = _results(summ, sens, offsets, head, run, mc, loop, crit)
    if "lqi" in ctrls:
        R["controllers"]["lqi"]["design"] = _lqi_design_json(dl)
    return {"results": {"montecarlo": jsonable(R)}, "tables": _tables(summ, sens, head, ctrls),
            "figures": _figures(summ, sens, head, ctrls, crit, n),
            "checks": _checks(summ, sens, ctrls, crits, n, seed), "warnings": _warnings(src, mf)}


def _design(nominal: Vehicle, loop: dict) -> tuple[dict, dict]:
    """The thesis LQR (:func:`design_realistic`) and the LQI, designed once on the nominal vehicle."""
    with designing("thesis LQR of the Monte Carlo loops (eqs. 4.24-4.25)"):
        design = design_realistic(nominal, loop["Q_lqr"], loop["R_lqr"])
    with designing("LQI of the Monte Carlo loops (integral action on Z, phi, theta)"):
        dl = design_lqi(nominal, loop["Q_lqr"], loop["R_lqr"], loop["Qi_lqi"], clamp_us=float(loop["lqi_clamp_us"]))
    return design, dl


def _offset_targets(mc: dict, crit: dict) -> dict:
    """The signed offsets decomposed per bench test, each with the criterion limit it is scored against."""
    targets = {}
    if "hover" in mc["tests"]:
        targets.update(phi_mean_deg=crit["attitude_max_err_max_deg"], theta_mean_deg=crit["attitude_max_err_max_deg"])
    if "ic" in mc["tests"] and crit.get("z_offset_max_m"):
        targets["z_final_m"] = crit["z_offset_max_m"]
    return targets


def _results(summ: dict, sens: dict, offsets: dict, head: str, run: dict, mc: dict, loop: dict, crit: dict) -> dict:
    """The stage's ``results["montecarlo"]``: the headline controller at the top, every controller below.

    ``run``: ``n``, ``seed``, ``chunk_size``, ``backend`` and ``src`` (the relative sds drawn).
    """
    H = summ[head]
    return {"n": run["n"], "success_rate": H["success_rate"], "per_criterion": H["per_criterion"],
            "worst": H["worst"], "distributions": H["distributions"], "headline_controller": head,
            "seed": run["seed"], "chunk_size": run["chunk_size"], "backend": run["backend"],
            "duration_s": float(mc["duration_s"]), "tests": mc["tests"], "criteria": crit,
            "uncertainty_rel_sd": run["src"], "uncertainty": run["uncertainty"], "rpmv_corr": float(mc["rpmv_corr"]),
            "design": "controllers and EKF designed once on the nominal params.yaml",
            "loop": {k: loop[k] for k in ("ekf_variant", "ekf_model", "w_input", "height", "motor_lag", "quantizer",
                                          "noise", "accelerometer")},
            "controllers": {c: {k: v for k, v in summ[c].items() if k not in ("passed", "table")} for c in summ},
            "sensitivity": sens,
            "sensitivity_method": SENSITIVITY_METHOD,
            "sensitivity_offsets": offsets,
            "sensitivity_offsets_method": (
                "signed offsets (phi/theta mean of test 1 [deg], final Z of test 2 [m]) fitted linearly on all "
                "relative deviations; per bench test the sd of its fitted terms, score = sd / criterion limit (a "
                "marginal ranking cannot see a failure set by a difference of two motor lines; this decomposition "
                "can)")}


def _lqi_design_json(dl: dict) -> dict:
    """The LQI design as JSON: weights, gains [us per state unit], largest implemented pole [-]."""
    return {"Q": dl["Q"], "Qi": dl["Qi"], "R": dl["R"], "Ts_s": dl["Ts"], "clamp_us": dl["clamp_us"],
            "xi_max": dl["xi_max"].tolist(), "Kx": dl["Kx"].tolist(), "Ki": dl["Ki"].tolist(),
            "max_abs_pole_implemented": float(np.abs(dl["poles_implemented"]).max()),
            "integrals": "Z - Z_ref [m s], phi [rad s], theta [rad s]"}


def _checks(summ: dict, sens: dict, ctrls: list, crits: list, n: int, seed) -> list:
    """One information check per controller: its success rate [1] with the Wilson interval."""
    checks = []
    for c in ctrls:
        sc = summ[c]
        checks.append({"name": f"Monte Carlo success rate ({c})", "ours": sc["success_rate"], "thesis": None,
                       "unit": "1", "status": "info",
                       "reason": f"{n} vehicles, seed {seed}: {sc['n_success']}/{n}, Wilson 95 % "
                                 f"[{sc['ci95'][0]:.3f}, {sc['ci95'][1]:.3f}]; per criterion "
                                 + ", ".join(f"{k} {sc['per_criterion'][k]['p']:.3f}" for k in crits)
                                 + ("; most separating parameters: " + ", ".join(
                                     f"{e['parameter']} ({e['score']:.2f})" for e in sens[c][:3]) if sens[c] else "")})
    return checks


def _warnings(src: dict, mf: dict | None = None) -> list:
    """Warnings on the uncertainties params.yaml (or the evidence of the model form) does not give (not drawn)."""
    warnings = [f"model-form source {k} not drawn: {why}" for k, why in ((mf or {}).get("not_drawn") or {}).items()
                if not why.startswith(("switched off", "the loop flies no motor lag", "position_tol_m is 0"))]
    missing = [k for k in ("Ixx", "K_T", "slope_1") if k not in src]
    if missing:
        warnings.append(f"no uncertainty in params.yaml for {missing}: not drawn")
    if "mass" not in src:
        warnings.append("vehicle.mass has no stderr in params.yaml: the mass is not drawn")
    return warnings


def _tables(summ: dict, sens: dict, head: str, ctrls: list) -> dict:
    """The vehicle table per controller (the headline one as ``vehicles``) and the sensitivity ranking."""
    import pandas as pd

    tables = {"vehicles": summ[head]["table"]}
    for c in ctrls:
        if c != head:
            tables[f"vehicles_{c}"] = summ[c]["table"]
    tables["sensitivity"] = pd.DataFrame([{"controller": c, "rank": k + 1, **e} for c in ctrls
                                          for k, e in enumerate(sens[c])])
    return tables


def _figures(summ: dict, sens: dict, head: str, ctrls: list, crit: dict, n: int) -> dict:
    """The headline controller's distributions and the sensitivity ranking of every controller."""
    return {"distributions": fig_montecarlo_distributions(summ[head]["table"], crit),
            "sensitivity": fig_sensitivity(sens, {c: (summ[c]["n_success"], n) for c in ctrls})}
