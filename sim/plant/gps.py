"""GPS receiver: NED position and velocity at a low rate with white noise (beyond the thesis, 5.2).

The thesis names the GPS as future work (4.1.2: "it must be introduced the GPS to get the system
fully observable"; 5.2). Nothing was identified; the defaults are those of a typical u-blox NEO-6/7
module and are all flagged assumed:

- update rate 5 Hz (NEO-6 maximum navigation update rate);
- horizontal position 2.5 m CEP (GPS only) -> sigma = 2.5 / 1.1774 = 2.1 m per axis (a circular
  Gaussian has CEP = 1.1774 sigma);
- vertical position: assumed twice the horizontal sigma (datasheets give no vertical figure);
- velocity 0.1 m/s (datasheet "velocity accuracy"), taken as 1 sigma per axis.

The errors are white here (independent samples); a real receiver's position error is correlated
over tens of seconds, which a first-order Gauss-Markov term (``correlation_time``) can add.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["GPSModel", "NEO6", "gps_output", "GPSReceiver"]


@dataclass(frozen=True)
class GPSModel:
    """Noise and rate of a GPS receiver (SI).

    Attributes
    ----------
    rate : float
        Update rate [Hz].
    sigma_horizontal, sigma_vertical : float
        Position noise per axis, 1 sigma [m].
    sigma_velocity : float
        Velocity noise per axis, 1 sigma [m/s].
    correlation_time : float
        Time constant of an added Gauss-Markov position error [s]; 0 = white position noise only.
    sigma_markov : float
        Stationary sigma of that correlated error [m] (used only when ``correlation_time > 0``).
    sources : dict
    """

    rate: float = 5.0
    sigma_horizontal: float = 2.5 / 1.1774
    sigma_vertical: float = 2.0 * 2.5 / 1.1774
    sigma_velocity: float = 0.1
    correlation_time: float = 0.0
    sigma_markov: float = 0.0
    sources: dict = field(default_factory=lambda: {
        "rate": "assumed: u-blox NEO-6 maximum navigation update rate 5 Hz",
        "sigma_horizontal": "assumed: NEO-6 datasheet 2.5 m CEP (GPS) / 1.1774",
        "sigma_vertical": "assumed: twice the horizontal sigma",
        "sigma_velocity": "assumed: NEO-6 datasheet velocity accuracy 0.1 m/s",
    })

    @property
    def sigmas(self) -> np.ndarray:
        """Per-sample sigmas of [X, Y, Z, VN, VE, VD] [m, m/s]."""
        h, v, s = self.sigma_horizontal, self.sigma_vertical, self.sigma_velocity
        return np.array([h, h, v, s, s, s])

    def as_dict(self) -> dict:
        """Plain dict of the numbers and their sources."""
        return {"rate_Hz": self.rate, "sigma_horizontal_m": self.sigma_horizontal,
                "sigma_vertical_m": self.sigma_vertical, "sigma_velocity_m_s": self.sigma_velocity,
                "correlation_time_s": self.correlation_time, "sigma_markov_m": self.sigma_markov,
                "sources": dict(self.sources), "assumed": True}


#: default receiver (u-blox NEO-6 class, assumed)
NEO6 = GPSModel()


def gps_output(x) -> np.ndarray:
    """Noise-free GPS output [X, Y, Z, VN, VE, VD] for states x (..., 12) (complex-safe).

    The velocity is the NED velocity S^T [U, V, W] (eq. 2.89).

    Parameters
    ----------
    x : (..., 12) array_like
        States (SI: m, m/s, rad, rad/s); complex entries are allowed (complex-step derivatives).

    Returns
    -------
    ndarray (..., 6)
        [X, Y, Z] [m], [VN, VE, VD] [m/s].
    """
    x = np.asarray(x)
    U, V, W = x[..., 0], x[..., 1], x[..., 2]
    ph, th, ps = x[..., 9], x[..., 10], x[..., 11]
    sf, cf, st, ct, sp, cp = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th), np.sin(ps), np.cos(ps)
    vn = ct * cp * U + (-cf * sp + sf * st * cp) * V + (sf * sp + cf * st * cp) * W
    ve = ct * sp * U + (cf * cp + sf * st * sp) * V + (-sf * cp + cf * st * sp) * W
    vd = -st * U + sf * ct * V + cf * ct * W
    return np.stack(np.broadcast_arrays(x[..., 6], x[..., 7], x[..., 8], vn, ve, vd), axis=-1)


class GPSReceiver:
    """A seeded GPS: ``sample(x)`` returns one noisy fix, called every 1/rate s.

    Parameters
    ----------
    model : GPSModel
    seed : int or numpy.random.SeedSequence
    """

    def __init__(self, model: GPSModel = NEO6, seed=0):
        self.model = model
        self.rng = np.random.default_rng(seed)
        self.markov = np.zeros(3)

    def sample(self, x) -> np.ndarray:
        """Noisy [X, Y, Z, VN, VE, VD] of the true state ``x`` (12,) [m, m/s]."""
        m = self.model
        y = gps_output(np.asarray(x, float)) + self.rng.standard_normal(6) * m.sigmas
        if m.correlation_time > 0 and m.sigma_markov > 0:
            a = math.exp(-1.0 / (m.rate * m.correlation_time))
            self.markov = a * self.markov + math.sqrt(1 - a * a) * m.sigma_markov * self.rng.standard_normal(3)
            y[:3] += self.markov
        return y
