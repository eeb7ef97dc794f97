"""Vehicles for the tests: the thesis fixture's vehicle with other rotor layouts (X quad, hexa, ...)."""

from __future__ import annotations

import copy

import numpy as np
import yaml

from campaign_helpers import FIXTURES
from sim.plant.params import Vehicle

FIXTURE = FIXTURES / "params_thesis.yaml"


def thesis_tree() -> dict:
    """The parsed params.yaml of the thesis fixture."""
    with open(FIXTURE, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def multirotor(positions, spins, axes=None) -> Vehicle:
    """The fixture's vehicle with other rotors (motor 1's lines copied to the new ones), none tilting."""
    tree = thesis_tree()
    m1 = tree["motors"]["1"]
    tree["motors"] = {}
    for i, (p, s) in enumerate(zip(positions, spins)):
        m = copy.deepcopy(m1)
        m["position"] = {"value": list(map(float, p)), "unit": "m"}
        m["spin"] = {"value": s, "unit": ""}
        m.pop("hover_pwm", None)
        if axes is not None:
            m["thrust_axis"] = {"value": list(map(float, axes[i])), "unit": "1"}
        tree["motors"][str(i + 1)] = m
    tree["vehicle"].pop("tilt", None)
    return Vehicle.from_dict(tree)


def ring(n, radius, phase_deg=0.0):
    """n rotors evenly on a circle [m], starting at ``phase_deg`` from body x, clockwise seen from above."""
    a = np.radians(phase_deg + 360.0 / n * np.arange(n))
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], axis=1)
