"""Relative standard deviations of params.yaml's leaves: what the Monte Carlo draws.

Read from the same quantity leaves as :mod:`sim.plant.params` (unit-checked there); a leaf's sd is its
``stderr``, else its ``ci95`` half-width / 1.96.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from sim.plant.params import _node, _value, motor_ids, si_unit

__all__ = ["uncertainty_sources", "uncertainty_table"]


def _leaf(tree: Mapping, path: str):
    """The quantity mapping at dotted ``path`` (None when absent or not a quantity)."""
    node = _node(tree, path)
    return node if isinstance(node, Mapping) and "value" in node else None


def _sd(leaf) -> float | None:
    """Standard deviation of a quantity leaf in its own unit (stderr, else ci95 / 1.96)."""
    if leaf is None:
        return None
    if leaf.get("stderr") is not None:
        return abs(float(leaf["stderr"]))
    ci = leaf.get("ci95")
    if ci is not None and len(ci) == 2:
        return abs(float(ci[1]) - float(ci[0])) / (2 * 1.959964)
    return None


def _motor_leaf_keys(tree: Mapping) -> list[str]:
    """Dotted ``motors.<i>.position`` keys of the tree (enough for :func:`motor_ids`)."""
    motors = tree.get("motors") if isinstance(tree, Mapping) else None
    return [f"motors.{k}.position" for k in motors] if isinstance(motors, Mapping) else []


def uncertainty_sources(tree: Mapping, noise: str = "motors_on", noise_rel_sd: float = 0.10) -> dict:
    """Relative standard deviations found in a params.yaml mapping.

    Parameters
    ----------
    tree : Mapping
        params.yaml as parsed by ``yaml.safe_load``; each leaf read is unit-checked (:data:`SI_UNITS`).
    noise : str
        Noise set whose powers are drawn, one of :data:`NOISE_SETS`.
    noise_rel_sd : float
        Relative sd [1] of a noise power that has no ``stderr``.

    Returns
    -------
    dict
        ``{name: rel_sd}`` [1] for mass, Ixx/Iyy/Izz, K_T, K_Q (else the relative sd of C_T, C_P),
        slope_i, intercept_i (i = each motor id) and the noise powers ``noise_<sensor>_<axis>`` (relative sd
        of the power); absent sources are left out. The sd of a leaf is its ``stderr``, else its
        ``ci95`` half-width / 1.96.

    Raises
    ------
    ParamsError
        A leaf read has a wrong unit or a non-numeric value.
    """
    out = {}

    def rel(path):
        lf = _leaf(tree, path)
        sd = _sd(lf)
        if lf is None or sd is None:
            return None
        v = _value(lf, path, si_unit(path))
        if isinstance(v, str) or np.ndim(v) != 0:
            return None
        return sd / abs(v) if v else None

    for name, path in (("mass", "vehicle.mass"), ("Ixx", "vehicle.inertia.Ixx"), ("Iyy", "vehicle.inertia.Iyy"),
                       ("Izz", "vehicle.inertia.Izz")):
        r = rel(path)
        if r:
            out[name] = r
    for name, path, alt in (("K_T", "propeller.K_T", "propeller.C_T"), ("K_Q", "propeller.K_Q", "propeller.C_P")):
        r = rel(path) or rel(alt)
        if r:
            out[name] = r
    for i in motor_ids(_motor_leaf_keys(tree)):
        for part in ("slope", "intercept"):
            r = rel(f"motors.{i}.rpm_per_volt.{part}")
            if r:
                out[f"{part}_{i}"] = r
    for sensor, key, axes in (("gyro", "gyroscope", "xyz"), ("accel", "accelerometer", "xyz"),
                              ("baro", "barometer", "")):
        for ax in (axes or [""]):
            path = f"sensors.{key}.spectral_power.{noise}" + (f".{ax}" if ax else "")
            lf = _leaf(tree, path)
            if lf is None and not ax:
                continue
            r = rel(path)
            out[f"noise_{sensor}" + (f"_{ax}" if ax else "")] = r if r else float(noise_rel_sd)
    return out


def _has_sd(tree: Mapping, path: str) -> bool:
    """True when the leaf at ``path`` carries a ``stderr`` or ``ci95``."""
    return _sd(_leaf(tree, path)) is not None


def uncertainty_table(src: Mapping, tree: Mapping, model_form: Mapping | None = None, *, rpmv_corr: float = -0.99,
                      noise: str = "motors_on", noise_rel_sd: float = 0.10, tau_rel_sd: float = 0.0) -> dict:
    """Every quantity the Monte Carlo draws: distribution, parameters, source (identified / assumed), basis.

    Parameters
    ----------
    src : Mapping
        :func:`uncertainty_sources` (relative sds [1]).
    tree : Mapping
        params.yaml as parsed (to tell a noise power's own stderr from the assumed ``noise_rel_sd``).
    model_form : Mapping, optional
        :func:`sim.plant.model_form.model_form_sources` (``drawn``, ``not_drawn``).
    rpmv_corr, noise, noise_rel_sd, tau_rel_sd : float, str, float, float
        The Monte Carlo settings of the same names ([1], noise set, [1], [1]).

    Returns
    -------
    dict
        ``{name: {kind, quantity, distribution, parameters, source, basis}}`` (``kind`` statistical or
        model_form), then ``not_drawn`` {source: reason}.
    """
    out = {}
    ident = "identified"

    def normal(name, qty, keys, basis):
        have = {k: src[k] for k in keys if k in src}
        if have:
            out[name] = {"kind": "statistical", "quantity": qty, "distribution": "normal, mean the identified value",
                         "parameters": {"rel_sd": have}, "source": ident, "basis": basis}

    normal("mass", "vehicle mass [kg]", ["mass"], "stderr of params.yaml vehicle.mass")
    normal("inertia", "Ixx, Iyy, Izz [kg m^2]", ["Ixx", "Iyy", "Izz"], "stderr of params.yaml vehicle.inertia")
    normal("K_T_K_Q", "K_T [N s^2/rad^2], K_Q [N m s^2/rad^2], shared by every rotor", ["K_T", "K_Q"],
           "stderr of params.yaml propeller.K_T / K_Q (else the relative stderr of C_T / C_P)")
    lines = [k for k in src if k.startswith(("slope_", "intercept_"))]
    normal("rpm_per_volt_lines", "slope [rad/s/(V us)] and intercept [rad/s/V] of each motor's RPM/V line", lines,
           f"stderr (else ci95 / 1.96) of params.yaml motors.<i>.rpm_per_volt; intercept correlated "
           f"{float(rpmv_corr):g} with the slope (settings.montecarlo.rpmv_corr: an OLS line's corr(slope, "
           "intercept) over PWM 1150-1750 us is -0.992)")
    for k in [k for k in src if k.startswith("noise_")]:
        sensor, _, ax = k[len("noise_"):].partition("_")
        key = {"gyro": "gyroscope", "accel": "accelerometer", "baro": "barometer"}[sensor]
        path = f"sensors.{key}.spectral_power.{noise}" + (f".{ax}" if ax else "")
        own = _has_sd(tree, path)
        r = float(src[k])
        out[k] = {"kind": "statistical", "quantity": f"{noise} noise power of {path.split('.')[1]} {ax}".rstrip(),
                  "distribution": "Pow chi2(nu) / nu (a power estimated from nu/2 averages)",
                  "parameters": {"rel_sd": r, "nu": 2.0 / (r * r)}, "source": ident if own else "assumed",
                  "basis": f"stderr of params.yaml {path}" if own else
                  f"no stderr in params.yaml: settings.montecarlo.noise_rel_sd {float(noise_rel_sd):g} (the spread "
                  "of a power estimated from ~200 independent spectral averages)"}
    if float(tau_rel_sd) > 0:
        out["tau_rel_sd"] = {"kind": "statistical", "quantity": "motor time constant tau [s]",
                             "distribution": "normal (deviation clipped at -0.9)",
                             "parameters": {"rel_sd": float(tau_rel_sd)}, "source": "assumed",
                             "basis": "settings.montecarlo.tau_rel_sd (tau is not identified)"}
    mf = model_form or {}
    for name, e in (mf.get("drawn") or {}).items():
        out[name] = {"kind": "model_form", **{k: v for k, v in e.items() if k != "curve"}}
    out["not_drawn"] = dict(mf.get("not_drawn") or {})
    return out
