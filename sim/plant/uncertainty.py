"""Relative standard deviations of params.yaml's leaves: what the Monte Carlo draws.

Read from the same quantity leaves as :mod:`sim.plant.params` (unit-checked there); a leaf's sd is its
``stderr``, else its ``ci95`` half-width / 1.96.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from sim.plant.params import _node, _value, motor_ids, si_unit

__all__ = ["uncertainty_sources"]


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
