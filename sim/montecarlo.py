"""Monte Carlo robustness of the realistic closed loop over the identified uncertainty.

N vehicles are drawn from the uncertainties of params.yaml and each is flown, with the controller
and the EKF designed ONCE on the nominal parameters, through both tests of 4.3.2 (from rest, and
from X0 = [0, 0, 0, -2, 0.2, 0.2]). The result is the probability of meeting each criterion of
:mod:`sim.verdict`, the distributions and the worst cases with their parameters.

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
- the motor lag tau (assumed): not drawn unless ``tau_rel_sd`` > 0 (and ``motor_lag`` true).

Execution: the batch is split into fixed chunks of ``chunk_size`` vehicles (the chunking, not the
worker count, fixes the computation, so results are identical for any ``workers`` and for Dask);
chunks run in-process, in a ``ProcessPoolExecutor`` (``workers`` > 1) or on a Dask cluster
(``dask`` = scheduler address or a ``distributed.Client``). A tqdm progress bar on stderr shows the
vehicles done (only on a terminal; ``progress: false`` switches it off).
"""
from __future__ import annotations

import math
import sys
import time
from typing import Mapping, Sequence

import numpy as np

from sim.closedloop import DEFAULTS as REALISTIC_DEFAULTS
from sim.closedloop import X0_TEST1, X0_TEST2, design_realistic, merge_settings, run_loops
from sim.figures import fig_montecarlo_distributions
from sim.metrics import hover_metrics, ic_metrics
from sim.params import Vehicle
from sim.util import jsonable
from sim.verdict import evaluate_vehicle, merge_criteria

__all__ = ["MC_DEFAULTS", "draw_vehicles", "run_chunk", "montecarlo_stage", "uncertainty_sources"]

MC_DEFAULTS = {
    "duration_s": 15.0,       # both tests [s]; test 2 must leave time to settle (<= 10 s + hold)
    "chunk_size": 50,         # vehicles per batch (fixes the computation; keep for reproducibility)
    "progress": True,
    "worst": 5,               # worst cases reported
    "rpmv_corr": -0.99,
    "noise_rel_sd": 0.10,
    "tau_rel_sd": 0.0,
    "criteria": {},           # overrides of sim.verdict.DEFAULT_CRITERIA for the per-vehicle verdict
    "tests": ["hover", "ic"],
}
#: realistic-loop settings that make no sense per Monte Carlo vehicle
_NOT_MC = {"n_seeds", "compare_variants", "compare_height", "duration_s", "ic_duration_s", "seed"}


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
    return mc, merge_settings(loop)


# =========================================================================== draws
from sim.params import uncertainty_sources  # noqa: E402  (the one reader of params.yaml)


def draw_vehicles(nominal: Vehicle, tree: Mapping, n: int, seed: int = 0, *, rpmv_corr: float = -0.99,
                  noise: str = "motors_on", noise_rel_sd: float = 0.10, tau_rel_sd: float = 0.0):
    """Draw ``n`` vehicles around ``nominal`` from the uncertainties of ``tree`` (params.yaml mapping).

    Vehicle i uses ``SeedSequence(seed).spawn(n)[i]`` (split into parameter and sensor streams), so it
    does not depend on ``n`` or on the chunking.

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
        dev = {}
        ch = {}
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
        slope, icpt = nominal.rpmv_slope.copy(), nominal.rpmv_intercept.copy()
        for m in range(4):
            z1, z2 = z[6 + 2 * m], z[7 + 2 * m]
            rs, ri = src.get(f"slope_{m + 1}"), src.get(f"intercept_{m + 1}")
            if rs:
                dev[f"slope_{m + 1}"] = rs * z1
                slope[m] *= 1 + dev[f"slope_{m + 1}"]
            if ri:
                zi = rho * z1 + math.sqrt(max(0.0, 1 - rho * rho)) * z2 if rs else z2
                d_abs = abs(icpt[m]) * ri * zi
                dev[f"intercept_{m + 1}"] = d_abs / icpt[m]
                icpt[m] += d_abs
        ch["rpmv_slope"], ch["rpmv_intercept"] = slope, icpt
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
        psd[noise] = cur
        ch["noise_psd"] = psd
        vehicles.append(nominal.replace(**ch))
        devs.append(dev)
        sens.append(sn)
    return vehicles, devs, sens, src


# =========================================================================== chunks
def run_chunk(payload: Mapping) -> list[dict]:
    """Fly one chunk of vehicles (both tests); top-level so that workers can import it.

    ``payload``: ``vehicles``, ``seeds`` (sensor SeedSequences), ``design`` (K, u0), ``nominal``
    (design Vehicle), ``loop`` (realistic settings), ``mc`` (MC settings), ``index`` (first vehicle).
    Returns one metrics dict per vehicle.
    """
    vs, seeds = list(payload["vehicles"]), list(payload["seeds"])
    loop, mc = payload["loop"], payload["mc"]
    tests = mc["tests"]
    n = len(vs)
    rows, X0, V, S = [], [], [], []
    for test in tests:
        for i in range(n):
            rows.append({"variant": loop["ekf_variant"],
                         "w": "estimator" if loop["height"] == "estimator" and loop["w_input"] == "ideal_z"
                         else loop["w_input"], "z": loop["height"]})
            X0.append(X0_TEST1 if test == "hover" else X0_TEST2)
            V.append(vs[i])
            q = seeds[i]
            S.append(np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key))
    sim, est = run_loops(V, payload["design"], X0, float(mc["duration_s"]), S, rows, loop,
                         design_vehicle=payload["nominal"])
    out = [dict(index=payload["index"] + i) for i in range(n)]
    for k, test in enumerate(tests):
        sl = slice(k * n, (k + 1) * n)
        x = sim.x[sl]
        if test == "hover":
            e = {q: est[q][sl] for q in ("phi", "theta")}
            hm = hover_metrics(sim.t, x, e, float(loop["stats_from_s"]))
            for i, m in enumerate(hm):
                out[i].update({q: m[q] for q in ("phi_std_deg", "theta_std_deg", "phi_max_err_deg",
                                                 "theta_max_err_deg", "phi_mean_deg", "theta_mean_deg",
                                                 "z_mean_m")})
                out[i]["diverged"] = out[i].get("diverged", False) or m["diverged"]
        else:
            im = ic_metrics(sim.t, x, float(loop["settle_band"]), float(loop["settle_hold_s"]))
            for i, m in enumerate(im):
                z = m.get("Z") or {}
                out[i]["z_settle_s"] = z.get("settle_s")
                out[i]["z_rise_s"] = z.get("rise_s")
                out[i]["phi_rise_s"] = (m.get("phi") or {}).get("rise_s")
                out[i]["theta_rise_s"] = (m.get("theta") or {}).get("rise_s")
                out[i]["z_final_m"] = m["z_final_m"]
                out[i]["diverged"] = out[i].get("diverged", False) or m["diverged"]
    return out


def _progress(total: int, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, unit="vehicle", desc="Monte Carlo", file=sys.stderr,
                disable=not (enabled and sys.stderr.isatty()), leave=False)


def _execute(payloads: list, workers, dask, progress: bool) -> tuple[list, str]:
    total = sum(len(p["vehicles"]) for p in payloads)
    bar = _progress(total, progress)
    results = [None] * len(payloads)

    def done(k, r):
        results[k] = r
        if bar is not None:
            bar.update(len(r))

    try:
        if dask:
            from distributed import Client, as_completed

            own = not isinstance(dask, Client)
            client = Client(dask) if own else dask
            try:
                futs = client.map(run_chunk, payloads, pure=False)
                index = {f.key: k for k, f in enumerate(futs)}
                for f in as_completed(futs):
                    done(index[f.key], f.result())
            finally:
                if own:
                    client.close()
            backend = f"dask ({dask if own else 'client'})"
        elif workers and int(workers) > 1 and len(payloads) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

            with ProcessPoolExecutor(max_workers=int(workers), mp_context=mp.get_context("spawn")) as ex:
                futs = {ex.submit(run_chunk, p): k for k, p in enumerate(payloads)}
                for f in cf_completed(futs):
                    done(futs[f], f.result())
            backend = f"processes ({int(workers)})"
        else:
            for k, p in enumerate(payloads):
                done(k, run_chunk(p))
            backend = "serial"
    finally:
        if bar is not None:
            bar.close()
    return [m for r in results for m in r], backend


def _trim_imbalance(vehicles: Sequence[Vehicle], u0, quantizer: bool) -> list[dict]:
    """Forces of each drawn vehicle at the NOMINAL trim PWM: what the proportional LQR must hold.

    Returns per vehicle ``trim_Mx_Nm``, ``trim_My_Nm`` (roll/pitch moments [N m]) and
    ``trim_thrust_excess_N`` (sum of thrusts - m g [N]).
    """
    from sim.model import MotorOptions, motor_command, rotor_forces

    out = []
    opts = MotorOptions(saturation=True, dead_zone=True, quantizer=quantizer, lag=False)
    for v in vehicles:
        w = motor_command(np.asarray(u0, float), v, opts)
        T, M = rotor_forces(w, v)
        out.append({"trim_Mx_Nm": float(M[0]), "trim_My_Nm": float(M[1]),
                    "trim_thrust_excess_N": float(T.sum() - v.mass * v.gravity)})
    return out


# =========================================================================== stage
def _inf(v):
    return math.inf if v is None else float(v)


def montecarlo_stage(vehicle: Vehicle, tree: Mapping, n: int = 200, workers=None, dask=None, seed: int = 0,
                     settings=None) -> dict:
    """Stage: N realistic closed loops over the identified uncertainty.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle (the controller and the EKF are designed on it once).
    tree : mapping
        The parsed params.yaml the vehicle was read from; only its uncertainties (``stderr``, ``ci95``)
        are used (:func:`uncertainty_sources`).
    n : int
        Number of vehicles (default 200).
    workers : int, optional
        Local worker processes (None/1: in-process).
    dask : str or distributed.Client, optional
        Dask scheduler address (e.g. 'tcp://host:8786') or a client; takes precedence over ``workers``.
    seed : int
        Root seed of the draws and of the sensor noise.
    settings : mapping, optional
        :data:`MC_DEFAULTS` keys and realistic-loop keys (``sim.closedloop.DEFAULTS``, except the
        per-stage ones such as ``n_seeds``).

    Returns
    -------
    dict
        ``results`` {"montecarlo": {n, success_rate [-], per_criterion, worst, distributions (attitude
        in deg, heights in m, times in s), elapsed_s [s], ...}},
        ``tables`` {"vehicles"}, ``figures`` {"distributions"}, ``checks``, ``warnings``.
    """
    import pandas as pd

    t0 = time.perf_counter()
    n = int(n)
    if n < 1:
        raise ValueError("montecarlo: n must be >= 1")
    mc, loop = _split_settings(settings)
    crit = merge_criteria(mc["criteria"])
    nominal = vehicle
    design = design_realistic(nominal, loop["Q_lqr"], loop["R_lqr"])
    design_p = {"K": design["K"], "u0": design["u0"]}
    if float(mc["tau_rel_sd"]) > 0 and not loop["motor_lag"]:
        raise ValueError("montecarlo: tau_rel_sd > 0 needs motor_lag: true")
    vehicles, devs, seeds, src = draw_vehicles(
        nominal, tree, n, seed, rpmv_corr=float(mc["rpmv_corr"]), noise=loop["noise"],
        noise_rel_sd=float(mc["noise_rel_sd"]), tau_rel_sd=float(mc["tau_rel_sd"]))
    derived = _trim_imbalance(vehicles, design["u0"], bool(loop["quantizer"]))
    cs = max(1, int(mc["chunk_size"]))
    payloads = [{"vehicles": vehicles[i:i + cs], "seeds": seeds[i:i + cs], "design": design_p, "nominal": nominal,
                 "loop": loop, "mc": mc, "index": i} for i in range(0, n, cs)]
    metrics, backend = _execute(payloads, workers, dask, bool(mc["progress"]))
    metrics.sort(key=lambda m: m["index"])
    crits = ["stable"]
    if "hover" in mc["tests"]:
        crits += ["attitude_std", "attitude_max_error"]
    if "ic" in mc["tests"]:
        crits += ["z_settled"] + (["z_offset"] if crit.get("z_offset_max_m") is not None else [])
    ev = []
    for m in metrics:
        e = evaluate_vehicle(m, crit)
        e["all"] = all(e[c] for c in crits)
        ev.append(e)
    per = {}
    limits = {"stable": "no divergence (finite, |phi|, |theta| < 60 deg)",
              "attitude_std": crit["attitude_std_max_deg"], "attitude_max_error": crit["attitude_max_err_max_deg"],
              "z_settled": crit["z_settle_max_s"], "z_offset": crit.get("z_offset_max_m")}
    for c in crits:
        k = sum(e[c] for e in ev)
        per[c] = {"p": k / n, "n_pass": int(k), "limit": limits[c]}
    success = sum(e["all"] for e in ev) / n

    def score(m, e):
        if m.get("diverged"):
            return math.inf
        parts = []
        if "hover" in mc["tests"]:
            parts.append(max(_inf(m.get("phi_std_deg")), _inf(m.get("theta_std_deg")))
                         / crit["attitude_std_max_deg"])
            parts.append(max(_inf(m.get("phi_max_err_deg")), _inf(m.get("theta_max_err_deg")))
                         / crit["attitude_max_err_max_deg"])
        if "ic" in mc["tests"]:
            zs = m.get("z_settle_s")
            parts.append(math.inf if zs is None else zs / crit["z_settle_max_s"])
            zf = m.get("z_final_m")
            if crit.get("z_offset_max_m") and zf is not None:
                parts.append(abs(zf + 1.0) / crit["z_offset_max_m"])
        return max(parts)

    scores = [score(m, e) for m, e in zip(metrics, ev)]
    order = sorted(range(n), key=lambda i: (-scores[i] if math.isfinite(scores[i]) else -1e300, i))
    worst = []
    for i in order[: max(0, int(mc["worst"]))]:
        worst.append({"index": i, "score": scores[i] if math.isfinite(scores[i]) else None,
                      "passed": bool(ev[i]["all"]), "failed": [c for c in crits if not ev[i][c]],
                      "metrics": {k: v for k, v in metrics[i].items() if k != "index"},
                      "at_nominal_trim": derived[i],
                      "params_rel_dev": {k: float(v) for k, v in devs[i].items()}})
    rows = []
    for i, (m, e, d) in enumerate(zip(metrics, ev, devs)):
        rows.append({"vehicle": i, **{k: v for k, v in m.items() if k != "index"},
                     **{f"pass_{c}": e[c] for c in crits}, "pass_all": e["all"], "score": scores[i],
                     **derived[i],
                     **{f"dev_{k}": v for k, v in d.items()}})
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
    elapsed = time.perf_counter() - t0
    R = {"n": n, "success_rate": success, "per_criterion": per, "worst": worst, "distributions": dist,
         "seed": int(seed), "chunk_size": cs, "backend": backend, "elapsed_s": elapsed,
         "duration_s": float(mc["duration_s"]), "tests": mc["tests"], "criteria": crit,
         "uncertainty_rel_sd": src, "rpmv_corr": float(mc["rpmv_corr"]),
         "design": "controller and EKF designed once on the nominal params.yaml",
         "loop": {k: loop[k] for k in ("ekf_variant", "ekf_model", "w_input", "height", "motor_lag", "quantizer",
                                       "noise")}}
    checks = [{"name": "Monte Carlo success rate", "ours": success, "thesis": None, "unit": "1", "status": "info",
               "reason": f"{n} vehicles, seed {seed}; per criterion "
                         + ", ".join(f"{c} {per[c]['p']:.3f}" for c in crits)}]
    warnings = []
    missing = [k for k in ("Ixx", "K_T", "slope_1") if k not in src]
    if missing:
        warnings.append(f"no uncertainty in params.yaml for {missing}: not drawn")
    if "mass" not in src:
        warnings.append("vehicle.mass has no stderr in params.yaml: the mass is not drawn")
    return {"results": {"montecarlo": jsonable(R)}, "tables": {"vehicles": df},
            "figures": {"distributions": fig_montecarlo_distributions(df, crit)}, "checks": checks,
            "warnings": warnings}
