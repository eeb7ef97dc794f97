"""Geometry of the ALIV3's two swivel arms (thesis 2.2.1): which rotors tilt, hub offset, tilt ranges.

Kept apart from :mod:`sim.tilt.model` so that :mod:`sim.plant.params` can build it from params.yaml without
importing the tilt-rotor model (which itself builds on :mod:`sim.plant.params`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TiltGeometry"]


@dataclass(frozen=True)
class TiltGeometry:
    """Geometry of the two swivel arms.

    Attributes
    ----------
    tilted : tuple of int
        Zero-based indices of the tilting rotors (rotors 2 and 4, thesis 2.2.1).
    hub_offset : tuple of 3 floats
        Hub position from the intersection of the two tilt axes, in the rotor frame [m]. Default 0:
        the thesis gives no dimension of the U-arm (assumed); an offset along the motor axis
        (0, 0, h) moves the hub along the thrust line and changes no moment.
    theta_range, phi_range : tuple of 2 floats
        Mechanical range of theta_i and phi_i [rad]; +-30 deg assumed (not in the thesis; the
        servos themselves travel about +-90 deg, :mod:`sim.plant.servo`).
    sources : dict
    """

    tilted: tuple = (1, 3)
    hub_offset: tuple = (0.0, 0.0, 0.0)
    theta_range: tuple = (-math.radians(30.0), math.radians(30.0))
    phi_range: tuple = (-math.radians(30.0), math.radians(30.0))
    sources: dict = field(default_factory=lambda: {
        "tilted": "thesis 2.2.1: rotors 2 and 4 on the swivel arms",
        "hub_offset": "assumed 0: the thesis gives no U-arm dimensions",
        "theta_range": "assumed +-30 deg: not given in the thesis",
        "phi_range": "assumed +-30 deg: not given in the thesis",
    })

    def lower(self) -> np.ndarray:
        """Lower limits of [theta2, phi2, theta4, phi4] [rad]."""
        return np.array([self.theta_range[0], self.phi_range[0]] * 2)

    def upper(self) -> np.ndarray:
        """Upper limits of [theta2, phi2, theta4, phi4] [rad]."""
        return np.array([self.theta_range[1], self.phi_range[1]] * 2)

    def as_dict(self) -> dict:
        """Plain dict (angles in rad) with the sources."""
        return {"tilted_rotors": [i + 1 for i in self.tilted], "hub_offset_m": list(self.hub_offset),
                "theta_range_rad": list(self.theta_range), "phi_range_rad": list(self.phi_range),
                "sources": dict(self.sources)}
