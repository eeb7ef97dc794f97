"""Interfaces of the closed loop's parts (in the manner of RotorPy): sensor, estimator, controller.

:class:`sim.analysis.closedloop.ClosedLoop` composes them into the callable that :func:`sim.plant.simulate.simulate_batch`
calls at the control rate; every part works on N vehicles at once (leading axis N). Units are SI
(m, m/s, rad, rad/s, m/s^2), PWM in microseconds. The 6-state vector of the thesis's realistic loop is
``X = [W, P, Q, Z, phi, theta]`` [m/s, rad/s, rad/s, m, rad, rad].

Implementations in sim:

- :class:`Sensor`: :class:`sim.analysis.closedloop.TrueStateChannel` (ideal Z and W),
  :class:`sim.analysis.closedloop.VerticalAccelChannel` (vertical accelerometer); the IMU, compass and barometer
  of :class:`sim.plant.sensors.SensorSuite` are sampled by the simulator itself and arrive in ``measurements``.
- :class:`Estimator`: :class:`sim.analysis.closedloop.RealisticEstimator` (EKF of Algorithm 4.1, gyro rates,
  high-pass W, optional HeightKF); template :class:`GyroPassThrough` below.
- :class:`Controller`: :class:`sim.control.controllers.StateFeedbackLQR` (u = u0 - K (X_hat - X_ref));
  template :class:`HoldTrim` below.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Sensor", "Estimator", "Controller", "GyroPassThrough", "HoldTrim"]


@runtime_checkable
class Sensor(Protocol):
    """A measurement channel computed from the true state (besides the simulator's own sensors).

    Methods
    -------
    reset(n)
        Start a run of ``n`` vehicles (fresh noise streams and internal state).
    measure(t, x, rng=None) -> dict
        ``t`` time [s]; ``x`` (N, 12) true states (SI, ``sim.plant.model.STATE_NAMES``); ``rng`` an optional
        ``numpy.random.Generator`` (a channel may use its own seeded streams instead). Returns
        ``{name: (N, ...) array}`` in SI units (e.g. ``accel_z`` [m/s^2], ``z_true`` [m]); the entries
        are merged into the measurements handed to the estimator.
    """

    def reset(self, n: int) -> None: ...

    def measure(self, t: float, x: np.ndarray, rng=None) -> dict: ...


@runtime_checkable
class Estimator(Protocol):
    """State estimator of the closed loop.

    Methods
    -------
    reset(n)
        Start a run of ``n`` vehicles.
    update(t, measurements, command) -> x_est
        ``t`` time [s]; ``measurements`` dict of (N, ...) arrays: ``gyro`` [rad/s] (N, 3), ``accel``
        [m/s^2] (N, 3), ``mag`` [-] (N, 3), ``baro_p`` [Pa], ``baro_z`` [m] (N,), plus the entries of
        the loop's :class:`Sensor` channels; ``command`` the PWM applied since the previous call
        (N, 4) [us], None at the first call. Returns ``x_est`` (N, 6) = [W, P, Q, Z, phi, theta]
        [m/s, rad/s, rad/s, m, rad, rad]; non-finite entries are ignored by the LQR.
    """

    def reset(self, n: int) -> None: ...

    def update(self, t: float, measurements: dict, command: np.ndarray | None) -> np.ndarray: ...


@runtime_checkable
class Controller(Protocol):
    """Controller of the closed loop.

    Methods
    -------
    reset(n)
        Start a run of ``n`` vehicles.
    update(t, x_est, reference) -> command
        ``t`` time [s]; ``x_est`` (N, 6) estimate [m/s, rad/s, rad/s, m, rad, rad]; ``reference`` (6,)
        or (N, 6) in the same units. Returns the PWM command (N, n_rotors) [us], held until the next call and
        passed through the motor chain (saturation, dead zone, quantiser).
    """

    def reset(self, n: int) -> None: ...

    def update(self, t: float, x_est: np.ndarray, reference: np.ndarray) -> np.ndarray: ...


class GyroPassThrough:
    """Template :class:`Estimator`: P, Q from the gyroscopes, W, Z, phi, theta from ideal channels.

    Needs the ``w_true`` [m/s] and ``z_true`` [m] entries of :class:`sim.analysis.closedloop.TrueStateChannel`;
    phi and theta are taken as zero [rad] (replace them by your attitude filter).
    """

    def reset(self, n: int) -> None:
        self.n = int(n)

    def update(self, t: float, measurements: dict, command) -> np.ndarray:
        g = np.asarray(measurements["gyro"], float)
        zeros = np.zeros(g.shape[0])
        return np.column_stack([measurements["w_true"], g[:, 0], g[:, 1], measurements["z_true"], zeros, zeros])


class HoldTrim:
    """Template :class:`Controller`: always the trim PWM ``u0`` (n_rotors,) or (N, n_rotors) [us] (open loop).

    Parameters
    ----------
    u0 : (n_rotors,) or (N, n_rotors) array_like
        Trim PWM [us].
    """

    def __init__(self, u0):
        self.u0 = np.asarray(u0, float)

    def reset(self, n: int) -> None:
        self.n = int(n)

    def update(self, t: float, x_est: np.ndarray, reference) -> np.ndarray:
        return np.broadcast_to(self.u0, (np.shape(x_est)[0], self.u0.shape[-1])).copy()
