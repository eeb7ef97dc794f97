"""Tilt servos of the swivel arms as actuators: travel limit, command quantiser, first-order lag, rate limit.

The ALIV3 carries four Futaba S3003 standard servos (thesis 2.2.1, 2.2.3): two "first servos" in
the central core pitch the swivel arms about body y (theta_2, theta_4), two "second servos" at the
tips of the U-arms roll the motor tubes (phi_2, phi_4). The thesis never identified them; every
number below comes from the S3003 datasheet or is an assumption, and says so.

Chain (per servo, angles in rad): command -> travel limit -> quantiser -> first-order response
with time constant ``tau`` whose slope is limited to ``rate_limit``:

    d(alpha)/dt = clip((alpha_cmd - alpha) / tau, -rate_limit, +rate_limit)

(``tau = 0`` gives a pure rate-limited slew).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ServoModel", "FUTABA_S3003", "servo_command", "servo_rate"]


@dataclass(frozen=True)
class ServoModel:
    """One hobby servo as a tilt actuator.

    Attributes
    ----------
    name : str
    rate_limit : float
        Maximum slew rate [rad/s].
    tau : float
        Small-signal time constant of the position loop [s].
    travel : float
        Total travel [rad]; commands are limited to +-travel/2 about the neutral position.
    quantum : float
        Command resolution [rad] (0: none).
    supply_voltage : float
        Servo supply [V] at which ``rate_limit`` applies.
    sources : dict
        ``{field: source}``; a source starting with 'assumed' is not from a datasheet.
    """

    name: str
    rate_limit: float
    tau: float
    travel: float
    quantum: float
    supply_voltage: float
    sources: dict

    @classmethod
    def futaba_s3003(cls, supply_voltage: float = 4.8) -> "ServoModel":
        """Futaba S3003 at 4.8 V (0.23 s/60 deg) or 6.0 V (0.19 s/60 deg), linear in between.

        Parameters
        ----------
        supply_voltage : float
            Servo rail voltage [V], 4.8 to 6.0.
        """
        v = float(np.clip(supply_voltage, 4.8, 6.0))
        t60 = 0.23 + (v - 4.8) / (6.0 - 4.8) * (0.19 - 0.23)      # s per 60 deg
        return cls(
            name="Futaba S3003",
            rate_limit=math.radians(60.0) / t60,
            tau=0.04,
            travel=math.radians(180.0),
            quantum=math.radians(0.09),
            supply_voltage=v,
            sources={
                "rate_limit": "S3003 datasheet: 0.23 s/60 deg at 4.8 V, 0.19 s/60 deg at 6.0 V "
                              "(4.55 and 5.51 rad/s, no load)",
                "tau": "assumed: small-signal lag of a hobby-servo position loop (not in the datasheet, "
                       "not identified in the thesis)",
                "travel": "assumed: about 180 deg of mechanical travel of a standard servo",
                "quantum": "assumed: 1 us of a 1000-2000 us pulse mapped to about 90 deg (0.09 deg)",
                "supply_voltage": "assumed: 4.8 V figure (the servo rail of the APM1 is the ESCs' 5 V BEC)",
            },
        )

    def as_dict(self) -> dict:
        """Plain dict with the numbers in SI and their sources."""
        return {"name": self.name, "rate_limit_rad_s": self.rate_limit, "tau_s": self.tau,
                "travel_rad": self.travel, "quantum_rad": self.quantum,
                "supply_voltage_V": self.supply_voltage, "sources": dict(self.sources),
                "assumed": [k for k, s in self.sources.items() if s.startswith("assumed")]}


#: default tilt servo (4.8 V datasheet speed)
FUTABA_S3003 = ServoModel.futaba_s3003(4.8)


def servo_command(cmd, servo: ServoModel, lo=None, hi=None) -> np.ndarray:
    """Static part of the chain: travel limit (and optional tighter mechanical range), quantiser.

    Parameters
    ----------
    cmd : array_like
        Commanded angles [rad].
    servo : ServoModel
    lo, hi : float or array_like, optional
        Mechanical range of the tilt joint [rad], applied after the servo travel.

    Returns
    -------
    ndarray
        Angles the servo will move to [rad].
    """
    half = 0.5 * servo.travel
    a = np.clip(np.asarray(cmd, dtype=float), -half, half)
    if lo is not None or hi is not None:
        a = np.clip(a, -np.inf if lo is None else lo, np.inf if hi is None else hi)
    if servo.quantum > 0:
        a = np.round(a / servo.quantum) * servo.quantum
    return a


def servo_rate(alpha, target, servo: ServoModel) -> np.ndarray:
    """d(alpha)/dt [rad/s] of the servo output ``alpha`` moving to ``target`` (both in rad).

    First order with the servo's ``tau`` (a pure slew when ``tau`` is 0), clipped to its rate limit.

    Parameters
    ----------
    alpha, target : array_like
        Servo output angle and commanded angle [rad].
    servo : ServoModel
        Time constant [s] and rate limit [rad/s].
    """
    err = np.asarray(target, dtype=float) - np.asarray(alpha, dtype=float)
    if servo.tau > 0:
        return np.clip(err / servo.tau, -servo.rate_limit, servo.rate_limit)
    # pure slew: the fastest rate that does not overshoot within 1 ms
    return np.clip(err / 1e-3, -servo.rate_limit, servo.rate_limit)
