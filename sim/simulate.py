"""Fixed-step closed-loop simulation, one vehicle or N vehicles at once.

Loop (all clocks derived from the plant step, so rates must divide the plant rate):

- plant: classical RK4 at ``plant_rate`` (default 500 Hz) on the 12 rigid-body states plus the 4
  rotor speeds when the motor lag is on (tau d(omega)/dt = omega_cmd - omega);
- sensors: sampled at ``sensor_rate`` (default the params' 50 Hz), see :mod:`sim.sensors`;
- controller: called at ``control_rate`` with ``controller(t, meas, x)`` where ``meas`` is the latest
  sensor sample (dict of (N, ...) arrays) and ``x`` the true state (N, 12) (for ideal-sensor loops);
  it returns PWM (N, 4) [us], held constant until the next call (zero-order hold) and passed through
  the motor chain (saturation, dead zone, quantiser, RPM/V line). An estimator is plugged in by
  writing a controller that uses ``meas`` only; it may define ``reset(n_vehicles)``.

The same seeds give the same trajectory; vehicle i of a batch equals a single run with seed
``seeds[i]``. The single-vehicle path runs on Python floats (no per-step numpy overhead); the
batch path on numpy arrays of shape (N,).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from sim.model import STATE_COLUMNS, MotorOptions, _deriv, hover_trim, motor_command, stack_vehicles
from sim.params import Vehicle
from sim.sensors import SensorOptions, SensorSuite

__all__ = ["simulate", "simulate_batch", "SimResult", "OpenLoop"]


class OpenLoop:
    """Constant (or time-function) PWM, ignoring measurements: ``OpenLoop(pwm)``.

    ``pwm``: (4,) or (N, 4) [us], or a callable ``t -> pwm``.
    """

    def __init__(self, pwm):
        self.pwm = pwm

    def __call__(self, t, meas, x):
        p = self.pwm(t) if callable(self.pwm) else self.pwm
        return np.broadcast_to(np.asarray(p, float), (x.shape[0], 4))


@dataclass
class SimResult:
    """Trajectories of N vehicles.

    Attributes
    ----------
    t : ndarray (K,)
        Recorded times [s].
    x : ndarray (N, K, 12)
        States (SI, see ``sim.model.STATE_NAMES``).
    omega : ndarray (N, K, 4)
        Rotor speeds [rad/s].
    pwm : ndarray (N, K, 4)
        PWM command held at that time, before the motor chain [us].
    t_meas : ndarray (M,)
        Sensor sample times [s].
    meas : dict
        ``{name: (N, M, ...)}`` sensor samples (gyro, accel, mag, baro_p, baro_z).
    info : dict
        Rates, options and seeds used.
    """

    t: np.ndarray
    x: np.ndarray
    omega: np.ndarray
    pwm: np.ndarray
    t_meas: np.ndarray
    meas: dict
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def frame(self, i: int = 0):
        """Trajectory of vehicle ``i`` as a DataFrame (``t_s``, states, ``omega1_rad_s``.., ``pwm1_us``..)."""
        import pandas as pd

        cols = {"t_s": self.t}
        for j, c in enumerate(STATE_COLUMNS):
            cols[c] = self.x[i, :, j]
        for j in range(4):
            cols[f"omega{j + 1}_rad_s"] = self.omega[i, :, j]
        for j in range(4):
            cols[f"pwm{j + 1}_us"] = self.pwm[i, :, j]
        return pd.DataFrame(cols)

    def meas_frame(self, i: int = 0):
        """Sensor samples of vehicle ``i`` as a DataFrame with unit-suffixed columns."""
        import pandas as pd

        cols = {"t_s": self.t_meas}
        units = {"gyro": "rad_s", "accel": "m_s2", "mag": "1", "gyro_bias": "rad_s"}
        for k, u in units.items():
            if k in self.meas:
                for j, ax in enumerate("xyz"):
                    cols[f"{k}_{ax}_{u}"] = self.meas[k][i, :, j]
        if "baro_p" in self.meas:
            cols["baro_Pa"] = self.meas["baro_p"][i]
            cols["baro_Z_m"] = self.meas["baro_z"][i]
        return pd.DataFrame(cols)


def _ratio(a: float, b: float, what: str) -> int:
    r = a / b
    k = int(round(r))
    if k < 1 or abs(r - k) > 1e-9 * r:
        raise ValueError(f"{what}: plant rate {a} Hz must be an integer multiple of {b} Hz")
    return k


def simulate_batch(vehicles: Vehicle | Sequence[Vehicle], x0, duration: float,
                   controller: Callable | None = None, *, pwm=None, plant_rate: float = 500.0,
                   control_rate: float = 50.0, sensor_rate: float | None = None,
                   motors: MotorOptions = MotorOptions(), sensors: SensorOptions = SensorOptions(),
                   seed=0, record_rate: float | None = None, omega0=None,
                   impulses: Sequence = (), fast_scalar: bool = True) -> SimResult:
    """Simulate N vehicles in closed loop (vectorised over N).

    Parameters
    ----------
    vehicles : Vehicle or sequence of N Vehicle
        One parameter set per vehicle (a single one is shared by all rows of ``x0``).
    x0 : array_like (12,) or (N, 12)
        Initial states (SI).
    duration : float
        Simulated time [s].
    controller : callable, optional
        ``controller(t, meas, x) -> pwm (N, 4)``; called at ``control_rate``. If None, ``pwm`` is
        applied open loop (:class:`OpenLoop`).
    pwm : array_like or callable, optional
        Open-loop PWM [us] when ``controller`` is None.
    plant_rate, control_rate, sensor_rate : float
        [Hz]. ``plant_rate`` >= 500 is the intended use; the other two must divide it.
        ``sensor_rate`` defaults to the params' sample rate.
    motors : MotorOptions
        Motor chain switches (lag time constant from the params, an assumption).
    sensors : SensorOptions
    seed : int, SeedSequence or sequence of N of them
        An int or SeedSequence is spawned into one child per vehicle; a sequence gives each
        vehicle its own seed (vehicle i then equals ``simulate(..., seed=seeds[i])``).
    record_rate : float, optional
        Recording rate [Hz] (must divide the plant rate); default the plant rate. Memory is about
        160 * N * duration * record_rate bytes: use e.g. the control rate for large batches.
    omega0 : array_like (4,) or (N, 4), optional
        Rotor speeds at t = 0 [rad/s] (initial motor states with the lag; the speeds used for the
        first sensor sample without it). Default: each vehicle's hover-trim speeds.
    impulses : sequence of (t, dx)
        State jumps: ``dx`` (12,) or (N, 12) is added at the first plant step with time >= t.
    fast_scalar : bool
        Use the Python-float path for N = 1 (same results to rounding, faster).

    Returns
    -------
    SimResult
    """
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.shape[1] != 12:
        raise ValueError("x0 must have 12 states")
    if isinstance(vehicles, Vehicle):
        vehicles = [vehicles] * x0.shape[0]
    vehicles = list(vehicles)
    N = len(vehicles)
    if x0.shape[0] == 1 and N > 1:
        x0 = np.repeat(x0, N, axis=0)
    if x0.shape[0] != N:
        raise ValueError(f"x0 has {x0.shape[0]} rows for {N} vehicles")
    stack = stack_vehicles(vehicles)
    if controller is None:
        if pwm is None:
            raise ValueError("give a controller or an open-loop pwm")
        controller = OpenLoop(pwm)
    if sensor_rate is None:
        rates = {v.sample_rate for v in vehicles}
        if len(rates) != 1:
            raise ValueError("vehicles have different sensor sample rates: pass sensor_rate")
        sensor_rate = rates.pop()
    every_ctrl = _ratio(plant_rate, control_rate, "control_rate")
    every_sens = _ratio(plant_rate, sensor_rate, "sensor_rate")
    every_rec = _ratio(plant_rate, record_rate or plant_rate, "record_rate")
    dt = 1.0 / plant_rate
    n_steps = int(round(duration * plant_rate))
    if n_steps < 1:
        raise ValueError("duration shorter than one plant step")
    lag = bool(motors.lag)
    if lag and np.any(~np.isfinite(stack.inv_tau)):
        lag = False  # tau = 0: no lag
    # seeds
    if isinstance(seed, (int, np.integer, np.random.SeedSequence)) or seed is None:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        seeds = ss.spawn(N)
    else:
        seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"need {N} seeds, got {len(seeds)}")
    n_meas = n_steps // every_sens + 1
    suite = SensorSuite(stack, sensors, seeds, n_meas, sensor_rate)
    if hasattr(controller, "reset"):
        controller.reset(N)
    imp = sorted(((float(t), np.broadcast_to(np.asarray(d, float), (N, 12))) for t, d in impulses),
                 key=lambda e: e[0])

    scalar = fast_scalar and N == 1
    p = stack.scalar() if scalar else stack
    sin, cos = (math.sin, math.cos) if scalar else (np.sin, np.cos)
    n_rec = n_steps // every_rec + 1
    rec_x = np.empty((n_rec, 16, N))
    rec_pwm = np.empty((n_rec, 4, N))
    meas_rec: dict[str, list] = {}
    t_meas = []

    if scalar:
        s = [float(c) for c in x0[0]]
    else:
        s = [x0[:, i].copy() for i in range(12)]
    if omega0 is None:
        o = np.array([hover_trim(v).omega for v in vehicles])
    else:
        o = np.broadcast_to(np.asarray(omega0, float), (N, 4))
    w_init = list(o[0]) if scalar else [o[:, i].copy() for i in range(4)]
    if lag:
        s = s + list(w_init)
    wcmd = None
    pwm_cmd = None
    meas = None
    r = 0
    h = dt
    h2 = 0.5 * h
    h6 = h / 6.0

    def state_array():
        return np.array(s[:12], dtype=float).reshape(12, N).T

    for j in range(n_steps + 1):
        t = j * dt
        while imp and imp[0][0] <= t + 1e-12:
            _, d = imp.pop(0)
            if scalar:
                s[:12] = [a + float(b) for a, b in zip(s[:12], d[0])]
            else:
                s[:12] = [a + d[:, i] for i, a in enumerate(s[:12])]
        xa = None
        if j % every_sens == 0:
            xa = state_array()
            w_now = s[12:16] if lag else (wcmd if wcmd is not None else w_init)
            xd = _deriv([xa[:, i] for i in range(12)], [np.asarray(w, float) for w in w_now],
                        stack, np.sin, np.cos)
            xdot = np.stack(np.broadcast_arrays(*xd), axis=-1)
            meas = suite.sample(j // every_sens, xa, xdot)
            meas["t"] = t
            t_meas.append(t)
            for k, v in meas.items():
                if k != "t":
                    meas_rec.setdefault(k, []).append(v)
        if j % every_ctrl == 0:
            if xa is None:
                xa = state_array()
            pwm_cmd = np.asarray(controller(t, meas, xa), float).reshape(N, 4)
            wc = motor_command(pwm_cmd, stack, motors)
            wcmd = list(wc[0]) if scalar else [wc[:, i] for i in range(4)]
        if j % every_rec == 0:
            rec_x[r, :12] = np.reshape(s[:12], (12, N)) if not scalar else np.array(s[:12])[:, None]
            w_rec = s[12:16] if lag else wcmd
            rec_x[r, 12:] = np.reshape(w_rec, (4, N)) if not scalar else np.array(w_rec)[:, None]
            rec_pwm[r] = pwm_cmd.T
            r += 1
        if j == n_steps:
            break
        # ---- RK4 step
        if lag:
            k1 = _deriv(s, s[12:16], p, sin, cos, wcmd)
            s2 = [a + h2 * b for a, b in zip(s, k1)]
            k2 = _deriv(s2, s2[12:16], p, sin, cos, wcmd)
            s3 = [a + h2 * b for a, b in zip(s, k2)]
            k3 = _deriv(s3, s3[12:16], p, sin, cos, wcmd)
            s4 = [a + h * b for a, b in zip(s, k3)]
            k4 = _deriv(s4, s4[12:16], p, sin, cos, wcmd)
        else:
            k1 = _deriv(s, wcmd, p, sin, cos)
            s2 = [a + h2 * b for a, b in zip(s, k1)]
            k2 = _deriv(s2, wcmd, p, sin, cos)
            s3 = [a + h2 * b for a, b in zip(s, k2)]
            k3 = _deriv(s3, wcmd, p, sin, cos)
            s4 = [a + h * b for a, b in zip(s, k3)]
            k4 = _deriv(s4, wcmd, p, sin, cos)
        s = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]

    rec_x = rec_x[:r]
    t_rec = np.arange(r) * every_rec * dt
    meas_out = {k: np.stack(v, axis=1) for k, v in meas_rec.items()}  # (N, M, ...)
    info = dict(plant_rate=plant_rate, control_rate=control_rate, sensor_rate=sensor_rate,
                motors=motors, sensors=sensors, lag=lag, n_vehicles=N,
                seeds=[getattr(sd, "entropy", sd) for sd in seeds])
    return SimResult(t=t_rec, x=np.transpose(rec_x[:, :12], (2, 0, 1)),
                     omega=np.transpose(rec_x[:, 12:], (2, 0, 1)),
                     pwm=np.transpose(rec_pwm[:r], (2, 0, 1)), t_meas=np.array(t_meas),
                     meas=meas_out, info=info)


def simulate(vehicle: Vehicle, x0, duration: float, controller: Callable | None = None, *,
             seed=0, **kwargs) -> SimResult:
    """Simulate one vehicle; see :func:`simulate_batch` for the parameters.

    ``seed`` (int or SeedSequence) is that vehicle's own seed: ``simulate(v, x0, T, seed=s)``
    equals row i of ``simulate_batch(vs, X0, T, seed=[..., s, ...])``.
    """
    x0 = np.asarray(x0, dtype=float).reshape(1, 12)
    return simulate_batch([vehicle], x0, duration, controller, seed=[seed], **kwargs)
