"""Model-form uncertainty of the Monte Carlo: what the identified model leaves out, beside its stderr.

The statistical draws (:func:`sim.plant.uncertainty.uncertainty_sources`) move each identified number by
its own standard error. The sources here move the plant where the model's FORM is simplified:

``rotor_spread`` (identified)
    Each rotor's own K_T and K_Q factor, f = 1 + s z, from the spread of the per-motor C_T and C_P the
    propellers stage identified (params.yaml ``motors.<i>.propeller.C_T`` / ``C_P``): s = sample sd
    (ddof 1) of the per-motor values over their mean; the K_Q normal is correlated with the K_T one by
    the sample correlation of the two per-motor deviations (the same propeller gives both).
``holdout_error`` (identified)
    The sub-models' own held-out prediction errors (holdout stage): an extra factor on K_T with sd = RMS
    relative error of the held-out thrusts (K_T w^2), on K_Q with sd = that of the held-out electrical
    powers (K_Q w^3; K_Q is identified in that convention, so the motor and ESC losses it leaves out are
    included: an upper bound on the torque error). By default ONE factor for every rotor
    (``holdout_rotors: common``): the error of the one K_T / K_Q curve away from the averaged speeds, the
    same for identical propellers; the per-motor part is ``rotor_spread``. ``independent`` draws it per
    rotor (K_T and K_Q apart): that gives each rotor's K_Q / K_T ratio a spread of ~16 % on the default
    campaign where the per-motor C_P / C_T identified spread is ~1 %, and a yaw torque the ALIV3's '+'
    layout (opposite rotors of opposite spin) cannot oppose.
``battery_voltage`` (identified)
    The battery voltage the RPM/V lines multiply: the logged voltage of the endurance run at a time
    drawn uniformly between its first sample and the knee (linear between the logged points, gaps
    skipped): a vehicle flown at any moment of a flight.
``motor_tau`` (assumed)
    The motor time constant (not identified): tau = tau_nominal x exp(U(ln a, ln b)), [a, b] =
    ``tau_range_rel``; drawn only when the loop has the motor lag on.
``geometry`` (assumed)
    Each rotor hub's x, y, z ~ nominal + U(-d, d), d = ``position_tol_m`` (a hand-built frame's motor
    mounts, arms cut and drilled to a few mm).

Every vehicle draws the same fixed block of numbers after all statistical draws (so those do not move,
and switching one model-form source off leaves the others' draws unchanged).
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from sim.plant.params import Vehicle, _node, motor_ids

__all__ = ["MODEL_FORM_SOURCES", "MODEL_FORM_DEFAULTS", "model_form_sources", "draw_model_form"]

#: the model-form sources, in the order of their slots in each vehicle's block
MODEL_FORM_SOURCES = ("rotor_spread", "holdout_error", "battery_voltage", "motor_tau", "geometry")
#: stated tolerances of the assumed sources
MODEL_FORM_DEFAULTS = {"position_tol_m": 0.003, "tau_range_rel": [0.5, 2.0], "holdout_rotors": "common"}


def _per_motor(tree: Mapping, coef: str) -> dict:
    """``{motor id: value}`` of ``motors.<i>.propeller.<coef>`` present in params.yaml."""
    motors = tree.get("motors") if isinstance(tree, Mapping) else None
    ids = motor_ids([f"motors.{k}.x" for k in motors]) if isinstance(motors, Mapping) else ()
    out = {}
    for i in ids:
        leaf = _node(tree, f"motors.{i}.propeller.{coef}")
        if isinstance(leaf, Mapping) and isinstance(leaf.get("value"), (int, float)):
            out[i] = float(leaf["value"])
    return out


def _rotor_spread(tree: Mapping, nominal: Vehicle) -> tuple[dict | None, str]:
    """The per-rotor K_T / K_Q spread from the per-motor C_T, C_P (None and why when not drawable)."""
    ct, cp = _per_motor(tree, "C_T"), _per_motor(tree, "C_P")
    ids = [i for i in nominal.rotor_ids if i in ct and i in cp]
    if len(ids) < 3:
        return None, "fewer than 3 motors with motors.<i>.propeller.C_T and C_P in params.yaml"
    a = np.array([ct[i] for i in ids])
    b = np.array([cp[i] for i in ids])
    da, db = a / a.mean() - 1.0, b / b.mean() - 1.0
    rho = float(np.corrcoef(da, db)[0, 1]) if da.std() > 0 and db.std() > 0 else 0.0
    return {"sd_K_T": float(da.std(ddof=1)), "sd_K_Q": float(db.std(ddof=1)), "corr": rho, "n_motors": len(ids),
            "motors": ids}, ""


def _holdout(evidence: Mapping) -> tuple[dict | None, str]:
    """RMS relative held-out errors of the thrust and the electrical power (None and why when absent)."""
    h = (evidence or {}).get("holdout") or {}
    out = {}
    for key, name in (("thrust_K_T_points", "sd_K_T"), ("electrical_power_K_Q_points", "sd_K_Q")):
        e = [(r["predicted"] - r["measured"]) / r["measured"] for r in (h.get(key) or [])
             if r.get("held_out") and r.get("measured")]
        if e:
            out[name] = float(math.sqrt(np.mean(np.square(e))))
            out[name.replace("sd", "n")] = len(e)
    if not out:
        return None, "no held-out thrust or power points (holdout stage skipped or without them)"
    return out, ""


def _battery(evidence: Mapping) -> tuple[dict | None, str]:
    """The logged endurance voltages before the knee (None and why when absent)."""
    e = (evidence or {}).get("endurance") or {}
    t, v = np.asarray(e.get("time_s", []), float), np.asarray(e.get("voltage_V", []), float)
    ok = np.isfinite(t) & np.isfinite(v)
    knee = e.get("knee_s")
    if knee is not None:
        ok &= t <= float(knee)
    t, v = t[ok], v[ok]
    if t.size < 2:
        return None, "no endurance log with 2 or more voltages before the knee"
    order = np.argsort(t)
    t, v = t[order], v[order]
    return {"time_s": t.tolist(), "voltage_V": v.tolist(), "t_range_s": [float(t[0]), float(t[-1])],
            "V_range_V": [float(v.min()), float(v.max())], "V_mean_over_time_V": float(np.sum((v[1:] + v[:-1]) * np.diff(t)) / 2 / (t[-1] - t[0])),
            "log": e.get("log")}, ""


def model_form_sources(tree: Mapping, nominal: Vehicle, evidence: Mapping | None = None, *,
                       sources=MODEL_FORM_SOURCES, position_tol_m: float = 0.003, tau_range_rel=(0.5, 2.0),
                       motor_lag: bool = False, holdout_rotors: str = "common") -> dict:
    """The model-form sources that will be drawn, each with its distribution, parameters and basis.

    Parameters
    ----------
    tree : Mapping
        params.yaml as parsed (``motors.<i>.propeller.C_T`` / ``C_P``).
    nominal : Vehicle
        The identified vehicle (rotor ids, tau, battery voltage).
    evidence : Mapping, optional
        ``holdout`` (the holdout stage's results: ``thrust_K_T_points``, ``electrical_power_K_Q_points``)
        and ``endurance`` (``time_s`` [s], ``voltage_V`` [V], ``knee_s`` [s], ``log``).
    sources : sequence of str
        Sources asked for (subset of :data:`MODEL_FORM_SOURCES`).
    position_tol_m : float
        Half-width of the uniform rotor-position tolerance [m] (assumed).
    tau_range_rel : (float, float)
        Range [1] of tau / tau_nominal, drawn log-uniform (assumed).
    motor_lag : bool
        Whether the loop flies the motor lag (``motor_tau`` is drawn only then).
    holdout_rotors : str
        ``common`` (one ``holdout_error`` factor for every rotor) or ``independent`` (one per rotor).

    Returns
    -------
    dict
        ``drawn`` {source: {quantity, distribution, parameters, source, basis}} and ``not_drawn``
        {source: reason}.
    """
    want = list(sources)
    bad = [s for s in want if s not in MODEL_FORM_SOURCES]
    if bad:
        raise ValueError(f"montecarlo: unknown model_form source(s) {bad} (known: {list(MODEL_FORM_SOURCES)})")
    if holdout_rotors not in ("common", "independent"):
        raise ValueError("montecarlo: holdout_rotors must be 'common' or 'independent'")
    drawn, skipped = {}, {}
    for s in MODEL_FORM_SOURCES:
        if s not in want:
            skipped[s] = "switched off (settings.montecarlo.model_form)"
            continue
        entry, why = _entry(s, tree, nominal, evidence, position_tol_m, tau_range_rel, motor_lag, holdout_rotors)
        if entry is None:
            skipped[s] = why
        else:
            drawn[s] = entry
    return {"drawn": drawn, "not_drawn": skipped}


def _entry(s, tree, nominal, evidence, tol, tau_range, motor_lag, holdout_rotors):
    """One source's description (None and why when the data or the loop does not support it)."""
    if s == "rotor_spread":
        p, why = _rotor_spread(tree, nominal)
        return (None, why) if p is None else ({
            "quantity": "K_T and K_Q factor of each rotor [1]", "distribution": "normal, mean 1, per rotor",
            "parameters": p, "source": "identified",
            "basis": f"sample sd (ddof 1) of the per-motor C_T, C_P of params.yaml over their mean "
                     f"({p['n_motors']} motors, propellers stage); K_Q normal correlated {p['corr']:.2f} "
                     "with the K_T one (sample correlation of the per-motor deviations)"}, "")
    if s == "holdout_error":
        p, why = _holdout(evidence)
        if p is not None:
            p["rotors"] = holdout_rotors
        each = "one for every rotor" if holdout_rotors == "common" else "per rotor"
        return (None, why) if p is None else ({
            "quantity": "extra K_T and K_Q factor [1]", "distribution": f"normal, mean 1, {each}",
            "parameters": p, "source": "identified",
            "basis": "RMS relative error of the held-out thrusts (K_T w^2) and electrical powers (K_Q w^3) of "
                     f"the holdout stage; {each} (settings.montecarlo.holdout_rotors), K_T and K_Q apart"}, "")
    if s == "battery_voltage":
        p, why = _battery(evidence)
        return (None, why) if p is None else ({
            "quantity": "battery voltage the RPM/V lines multiply [V]",
            "distribution": "logged voltage at a time ~ uniform(first sample, knee), linear between samples",
            "parameters": {k: p[k] for k in ("t_range_s", "V_range_V", "V_mean_over_time_V", "log")},
            "curve": {"time_s": p["time_s"], "voltage_V": p["voltage_V"]}, "source": "identified",
            "basis": "the endurance run (motors stage): any moment of a flight before the knee"}, "")
    if s == "motor_tau":
        if not motor_lag or not nominal.tau > 0:
            return None, "the loop flies no motor lag (motor_lag: false)"
        a, b = (float(x) for x in tau_range)
        if not 0 < a <= b:
            raise ValueError("montecarlo: tau_range_rel must be [a, b] with 0 < a <= b")
        return {"quantity": "motor time constant tau [s]", "distribution": "log-uniform",
                "parameters": {"tau_nominal_s": nominal.tau, "range_rel": [a, b],
                               "range_s": [a * nominal.tau, b * nominal.tau]},
                "source": "assumed", "basis": "tau is not identified (no step-response log); the stated range "
                                              "settings.montecarlo.tau_range_rel around the assumed value"}, ""
    if not float(tol) >= 0:
        raise ValueError("montecarlo: position_tol_m must be >= 0")
    if float(tol) == 0:
        return None, "position_tol_m is 0"
    return {"quantity": "rotor hub position x, y, z of each rotor [m]", "distribution": "uniform, per axis",
            "parameters": {"half_width_m": float(tol)}, "source": "assumed",
            "basis": "not identified (a motor_test checks direction, not mm); stated tolerance "
                     "settings.montecarlo.position_tol_m of a hand-built frame's motor mounts"}, ""


def draw_model_form(nominal: Vehicle, mf: Mapping, rng: np.random.Generator, dev: dict, ch: dict) -> None:
    """Draw one vehicle's model-form changes from ``rng`` (fixed block, every source its own slots).

    Parameters
    ----------
    nominal : Vehicle
        The identified vehicle.
    mf : Mapping
        ``drawn`` of :func:`model_form_sources`.
    rng : numpy.random.Generator
        The vehicle's parameter stream, after every statistical draw.
    dev : dict
        Gets the relative deviations: ``K_T_<id>``, ``K_Q_<id>`` (rotor factor - 1), ``battery_voltage``
        (V / V_nominal - 1), ``tau_model`` (tau / tau_nominal - 1), ``pos_<x|y|z>_<id>`` (offset / arm length).
    ch : dict
        Vehicle changes (``replace`` keywords); ``tau`` already drawn there is multiplied.
    """
    n = nominal.n_rotors
    z = rng.standard_normal(4 * n)
    u = rng.random(2 + 3 * n)
    fT, fQ = np.ones(n), np.ones(n)
    rs = mf.get("rotor_spread")
    if rs:
        p = rs["parameters"]
        zq = p["corr"] * z[:n] + math.sqrt(max(0.0, 1 - p["corr"] ** 2)) * z[n:2 * n]
        fT *= 1 + p["sd_K_T"] * z[:n]
        fQ *= 1 + p["sd_K_Q"] * zq
    ho = mf.get("holdout_error")
    if ho:
        p = ho["parameters"]
        common = p.get("rotors", "common") == "common"
        fT *= 1 + p.get("sd_K_T", 0.0) * (z[2 * n] if common else z[2 * n:3 * n])
        fQ *= 1 + p.get("sd_K_Q", 0.0) * (z[3 * n] if common else z[3 * n:4 * n])
    if rs or ho:
        fT, fQ = np.maximum(fT, 0.1), np.maximum(fQ, 0.1)
        ch["rotor_thrust_scale"], ch["rotor_torque_scale"] = fT, fQ
        for m, rid in enumerate(nominal.rotor_ids):
            dev[f"K_T_{rid}"], dev[f"K_Q_{rid}"] = float(fT[m] - 1), float(fQ[m] - 1)
    bv = mf.get("battery_voltage")
    if bv:
        t, v = np.asarray(bv["curve"]["time_s"]), np.asarray(bv["curve"]["voltage_V"])
        volt = float(np.interp(t[0] + u[0] * (t[-1] - t[0]), t, v))
        ch["battery_voltage"] = volt
        dev["battery_voltage"] = volt / nominal.battery_voltage - 1
    mt = mf.get("motor_tau")
    if mt:
        a, b = mt["parameters"]["range_rel"]
        f = math.exp(math.log(a) + u[1] * (math.log(b) - math.log(a)))
        ch["tau"] = ch.get("tau", nominal.tau) * f
        dev["tau_model"] = f - 1
    geo = mf.get("geometry")
    if geo:
        d = geo["parameters"]["half_width_m"] * (2 * u[2:2 + 3 * n].reshape(n, 3) - 1)
        ch["rotor_positions"] = nominal.rotor_positions + d
        arm = nominal.arm_length if nominal.arm_length > 0 else 1.0
        for m, rid in enumerate(nominal.rotor_ids):
            for j, ax in enumerate("xyz"):
                dev[f"pos_{ax}_{rid}"] = float(d[m, j] / arm)
