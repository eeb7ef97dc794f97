"""Fixed-step closed-loop simulation, one vehicle or N vehicles at once.

Loop (all clocks derived from the plant step, so rates must divide the plant rate):

- plant: classical RK4 at ``plant_rate`` (default 500 Hz) on the 12 rigid-body states plus the N
  rotor speeds when the motor lag is on (tau d(omega)/dt = omega_cmd - omega): the equations of
  :mod:`sim.plant.equations`, integrated between two events of the loop by :func:`sim.plant.kernel.advance`
  (compiled with numba, else on numpy rows);
- sensors: sampled at ``sensor_rate`` (default the params' 50 Hz), see :mod:`sim.plant.sensors`;
- controller: called at ``control_rate`` with ``controller(t, meas, x)`` where ``meas`` is the latest
  sensor sample (dict of (N, ...) arrays) and ``x`` the true state (N, 12) (for ideal-sensor loops);
  it returns PWM (N, n_rotors) [us], held constant until the next call (zero-order hold) and passed
  through the motor chain (saturation, dead zone, quantiser, RPM/V line). An estimator is plugged in
  by writing a controller that uses ``meas`` only; it may define ``reset(n_vehicles)``.

The same seeds give the same trajectory; vehicle i of a batch equals a single run with seed ``seeds[i]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from sim.plant.kernel import advance, backend as _backend
from sim.plant.model import STATE_COLUMNS, MotorOptions, hover_trim, motor_command, stack_vehicles, state_derivative
from sim.plant.params import Vehicle
from sim.plant.sensors import SensorOptions, SensorSuite

__all__ = ["simulate", "simulate_batch", "prepare_batch", "run_batch", "batch_result", "Batch", "SimResult", "OpenLoop"]


class OpenLoop:
    """Constant (or time-function) PWM, ignoring measurements: ``OpenLoop(pwm)``.

    Parameters
    ----------
    pwm : (n_rotors,) or (N, n_rotors) array_like, or callable
        PWM [us], or a callable ``t -> pwm``.
    """

    def __init__(self, pwm):
        self.pwm = pwm

    def __call__(self, t, meas, x):
        p = self.pwm(t) if callable(self.pwm) else self.pwm
        p = np.asarray(p, float)
        return np.broadcast_to(p, (x.shape[0], p.shape[-1]))


@dataclass
class SimResult:
    """Trajectories of N vehicles.

    Attributes
    ----------
    t : ndarray (K,)
        Recorded times [s].
    x : ndarray (N, K, 12)
        States (SI, see ``sim.plant.model.STATE_NAMES``).
    omega : ndarray (N, K, n_rotors)
        Rotor speeds [rad/s].
    pwm : ndarray (N, K, n_rotors)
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

    def select(self, i: int, t_end: float | None = None) -> "SimResult":
        """Vehicle ``i`` alone, recorded up to ``t_end`` [s] (default all) as a 1-vehicle result.

        Since the loop is causal, this equals a run of that vehicle for ``t_end`` seconds (same
        seed; its sensor noise is the same stream, drawn for the longer run).
        """
        k = self.t.size if t_end is None else int(np.searchsorted(self.t, t_end + 1e-9, side="right"))
        m = self.t_meas.size if t_end is None else int(np.searchsorted(self.t_meas, t_end + 1e-9,
                                                                       side="right"))
        info = dict(self.info, n_vehicles=1)
        if "seeds" in info:
            info["seeds"] = [info["seeds"][i]]
        if isinstance(info.get("motors"), (list, tuple)):
            info["motors"] = info["motors"][i]
        if isinstance(info.get("lag"), list):
            info["lag"] = info["lag"][i]
        return SimResult(t=self.t[:k], x=self.x[i:i + 1, :k], omega=self.omega[i:i + 1, :k],
                         pwm=self.pwm[i:i + 1, :k], t_meas=self.t_meas[:m],
                         meas={key: v[i:i + 1, :m] for key, v in self.meas.items()}, info=info)

    def frame(self, i: int = 0):
        """Trajectory of vehicle ``i`` as a DataFrame (``t_s``, states, ``omega<id>_rad_s``.., ``pwm<id>_us``..)."""
        import pandas as pd

        cols = {"t_s": self.t}
        for j, c in enumerate(STATE_COLUMNS):
            cols[c] = self.x[i, :, j]
        ids = self.info.get("rotor_ids") or [str(j + 1) for j in range(self.omega.shape[2])]
        for j, rid in enumerate(ids):
            cols[f"omega{rid}_rad_s"] = self.omega[i, :, j]
        for j, rid in enumerate(ids):
            cols[f"pwm{rid}_us"] = self.pwm[i, :, j]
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


def per_vehicle(vehicles: Sequence, fn: Callable) -> list:
    """``[fn(v) for v in vehicles]`` with ``fn`` evaluated once per distinct vehicle object (a Monte Carlo
    batch flies each vehicle in several rows).

    Parameters
    ----------
    vehicles : sequence of Vehicle
        The rows' vehicles (the same object may repeat).
    fn : callable
        ``fn(vehicle)``; its result is shared by the rows of one vehicle (do not mutate it).
    """
    done: dict = {}
    out = []
    for v in vehicles:
        k = id(v)
        if k not in done:
            done[k] = fn(v)
        out.append(done[k])
    return out


def _ratio(a: float, b: float, what: str) -> int:
    r = a / b
    k = int(round(r))
    if k < 1 or abs(r - k) > 1e-9 * r:
        raise ValueError(f"{what}: plant rate {a} Hz must be an integer multiple of {b} Hz")
    return k


def _motor_list(motors, N: int) -> list:
    """One :class:`MotorOptions` per vehicle from a single one or a sequence of N."""
    if isinstance(motors, MotorOptions):
        return [motors] * N
    out = list(motors)
    if len(out) != N or not all(isinstance(m, MotorOptions) for m in out):
        raise ValueError(f"motors must be a MotorOptions or a sequence of {N} of them")
    return out


def simulate_batch(vehicles: Vehicle | Sequence[Vehicle], x0, duration: float | Sequence[float],
                   controller: Callable | None = None, *, pwm=None, plant_rate: float = 500.0,
                   control_rate: float = 50.0, sensor_rate: float | None = None,
                   motors: MotorOptions | Sequence[MotorOptions] = MotorOptions(),
                   sensors: SensorOptions = SensorOptions(),
                   seed=0, record_rate: float | None = None, omega0=None,
                   impulses: Sequence = (), engine: str = "auto", measure: bool = True
                   ) -> SimResult:
    """Simulate N vehicles in closed loop (vectorised over N).

    Parameters
    ----------
    vehicles : Vehicle or sequence of N Vehicle
        One parameter set per vehicle (a single one is shared by all rows of ``x0``).
    x0 : array_like (12,) or (N, 12)
        Initial states (SI).
    duration : float or sequence of N float
        Simulated time [s]. Per-vehicle durations: the batch runs for the longest; a vehicle is
        no longer integrated after its own end (its state is then held).
        ``SimResult.select(i, duration[i])`` cuts row i.
    controller : callable, optional
        ``controller(t, meas, x) -> pwm (N, n_rotors)``; called at ``control_rate``. If None, ``pwm`` is
        applied open loop (:class:`OpenLoop`).
    pwm : array_like or callable, optional
        Open-loop PWM [us] when ``controller`` is None.
    plant_rate, control_rate, sensor_rate : float
        [Hz]. ``plant_rate`` >= 500 is the intended use; the other two must divide it.
        ``sensor_rate`` defaults to the params' sample rate.
    motors : MotorOptions or sequence of N MotorOptions
        Motor chain switches (lag time constant from the params, an assumption); one per vehicle
        is allowed.
    sensors : SensorOptions
    seed : int, SeedSequence or sequence of N of them
        An int or SeedSequence is spawned into one child per vehicle; a sequence gives each
        vehicle its own seed (vehicle i then equals ``simulate(..., seed=seeds[i])``).
    record_rate : float, optional
        Recording rate [Hz] (must divide the plant rate); default the plant rate. Memory is about
        160 * N * duration * record_rate bytes: use e.g. the control rate for large batches.
    omega0 : array_like (n_rotors,) or (N, n_rotors), optional
        Rotor speeds at t = 0 [rad/s] (initial motor states with the lag; the speeds used for the
        first sensor sample without it). Default: each vehicle's hover-trim speeds.
    impulses : sequence of (t, dx)
        State jumps: ``dx`` (12,) or (N, 12) is added at the first plant step with time >= t
        (rows of ``dx`` that are all zero leave their vehicle untouched).
    measure : bool
        Simulate the sensors; False: none (the controller gets ``meas=None``, ``SimResult.meas`` is {}).
    engine : {'auto', 'numba', 'numpy'}
        How the plant is integrated between events (:func:`sim.plant.kernel.advance`): 'numba' the
        compiled equations, 'numpy' the same equations on numpy rows, 'auto' numba when it is
        installed. Both give the same trajectories to rounding.

    Returns
    -------
    SimResult
    """
    return run_batch(prepare_batch(vehicles, x0, duration, controller, pwm=pwm, plant_rate=plant_rate,
                                   control_rate=control_rate, sensor_rate=sensor_rate, motors=motors,
                                   sensors=sensors, seed=seed, record_rate=record_rate, omega0=omega0,
                                   impulses=impulses, engine=engine, measure=measure))


@dataclass
class Batch:
    """Everything :func:`simulate_batch` prepared for a run (validated arguments, the stacked vehicles,
    seeds, the sensor suite with its noise drawn, initial speeds); run it with :func:`run_batch` or a
    compiled loop (:mod:`sim.analysis.fastloop`).

    Attributes
    ----------
    stack, vehicles : VehicleStack, list of Vehicle
        The N vehicles.
    x0, omega0 : ndarray (N, 12), (N, n_rotors)
        Initial states (SI) and rotor speeds [rad/s].
    controller : callable
        ``controller(t, meas, x)`` (reset for N vehicles).
    suite : SensorSuite or None
        Sensors with their noise drawn (None: unmeasured).
    mlist, lags : list
        Motor options and motor-lag switch per vehicle.
    impulses : list
        (time [s], dx (N, 12)) state jumps.
    n_row : list of int
        Plant steps of each vehicle.
    dt : float
        Plant step [s].
    every_ctrl, every_sens, every_rec : int
        Control, sensor and recording intervals [plant steps].
    engine : str
        'auto', 'numba' or 'numpy'.
    seeds : list
        One seed per vehicle.
    rates : tuple
        (plant, control, sensor) rates [Hz].
    motors, sensors : MotorOptions (or sequence), SensorOptions
        As given.
    """

    stack: object
    vehicles: list
    x0: np.ndarray
    omega0: np.ndarray
    controller: Callable
    suite: object
    mlist: list
    lags: list
    impulses: list
    n_row: list
    dt: float
    every_ctrl: int
    every_sens: int
    every_rec: int
    engine: str
    seeds: list
    rates: tuple
    motors: object
    sensors: object

    @property
    def n_steps(self) -> int:
        return max(self.n_row)


def prepare_batch(vehicles, x0, duration, controller=None, *, pwm=None, plant_rate: float = 500.0,
                  control_rate: float = 50.0, sensor_rate: float | None = None,
                  motors=MotorOptions(), sensors: SensorOptions = SensorOptions(), seed=0,
                  record_rate: float | None = None, omega0=None, impulses: Sequence = (),
                  engine: str = "auto", measure: bool = True) -> Batch:
    """Validate the arguments of :func:`simulate_batch` and prepare its run (resets the controller).

    Parameters
    ----------
    vehicles, x0, duration, controller, pwm, plant_rate, control_rate, sensor_rate, motors, sensors, seed, record_rate, omega0, impulses, engine, measure
        As in :func:`simulate_batch` (x0 SI, duration [s], rates [Hz], pwm [us], omega0 [rad/s]).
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
    if engine not in ("auto", "numba", "numpy"):
        raise ValueError("engine must be 'auto', 'numba' or 'numpy'")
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
    durs = np.broadcast_to(np.asarray(duration, float), (N,))
    n_row = [int(round(float(d) * plant_rate)) for d in durs]
    n_steps = max(n_row)
    if min(n_row) < 1:
        raise ValueError("duration shorter than one plant step")
    mlist = _motor_list(motors, N)
    lags = [bool(m.lag) and bool(np.isfinite(stack.inv_tau[i])) for i, m in enumerate(mlist)]
    # seeds
    if isinstance(seed, (int, np.integer, np.random.SeedSequence)) or seed is None:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        seeds = ss.spawn(N)
    else:
        seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"need {N} seeds, got {len(seeds)}")
    n_meas = n_steps // every_sens + 1
    suite = SensorSuite(stack, sensors, seeds, n_meas, sensor_rate) if measure else None
    if hasattr(controller, "reset"):
        controller.reset(N)
    imp = sorted(((float(t), np.broadcast_to(np.asarray(d, float), (N, 12))) for t, d in impulses),
                 key=lambda e: e[0])
    if omega0 is None:
        o = np.array(per_vehicle(vehicles, lambda v: hover_trim(v).omega))
    else:
        o = np.broadcast_to(np.asarray(omega0, float), (N, stack.n_rot))
    return Batch(stack=stack, vehicles=vehicles, x0=x0, omega0=np.ascontiguousarray(o, dtype=float),
                 controller=controller, suite=suite, mlist=mlist, lags=lags, impulses=imp, n_row=n_row, dt=dt,
                 every_ctrl=every_ctrl, every_sens=every_sens, every_rec=every_rec, engine=engine, seeds=seeds,
                 rates=(plant_rate, control_rate, sensor_rate), motors=motors, sensors=sensors)


def run_batch(batch: Batch) -> SimResult:
    """Fly a prepared batch with the event loop of this module (any controller).

    Parameters
    ----------
    batch : Batch
        From :func:`prepare_batch`.
    """
    t_rec, rec_x, rec_pwm, t_meas, meas_rec = _run(
        batch.stack, batch.x0, batch.omega0, batch.controller, batch.suite, batch.mlist, batch.lags,
        batch.impulses, batch.n_row, batch.dt, batch.every_ctrl, batch.every_sens, batch.every_rec, batch.engine)
    meas_out = {k: np.stack(v, axis=1) for k, v in meas_rec.items()}  # (N, M, ...); {} unmeasured
    return batch_result(batch, t_rec, rec_x, rec_pwm, np.array(t_meas), meas_out,
                        batch.engine if batch.engine != "auto" else _backend())


def batch_result(batch: Batch, t_rec, rec_x, rec_pwm, t_meas, meas: dict, engine: str) -> SimResult:
    """The :class:`SimResult` of a run of ``batch``.

    Parameters
    ----------
    batch : Batch
        The run.
    t_rec : ndarray (K,)
        Recorded times [s].
    rec_x : ndarray (N, K, 12 + n_rotors)
        States (SI) then rotor speeds [rad/s].
    rec_pwm : ndarray (N, K, n_rotors)
        PWM held [us].
    t_meas : ndarray (M,)
        Sensor sample times [s].
    meas : dict
        ``{name: (N, M, ...)}`` sensor samples.
    engine : str
        What flew it ('numba', 'numpy', 'numba-loop').
    """
    plant_rate, control_rate, sensor_rate = batch.rates
    lags = batch.lags
    info = dict(plant_rate=plant_rate, control_rate=control_rate, sensor_rate=sensor_rate,
                motors=batch.motors, sensors=batch.sensors, lag=lags[0] if len(set(lags)) == 1 else lags,
                rotor_ids=list(batch.vehicles[0].rotor_ids), n_vehicles=len(batch.vehicles), engine=engine,
                seeds=[getattr(sd, "entropy", sd) for sd in batch.seeds])
    return SimResult(t=t_rec, x=rec_x[:, :, :12], omega=rec_x[:, :, 12:], pwm=rec_pwm,
                     t_meas=t_meas, meas=meas, info=info)




def _sample(suite, stack, k, xa, w_rows, t, meas_rec, t_meas):
    """Sensor sample ``k`` of states ``xa`` (N, 12) with rotor speeds ``w_rows`` (N, n_rotors) [rad/s]."""
    w = np.asarray(w_rows, dtype=float)
    xdot = state_derivative(xa.T, w.T, stack).T
    meas = suite.sample(k, xa, xdot)
    meas["t"] = t
    t_meas.append(t)
    for key, v in meas.items():
        if key != "t":
            meas_rec.setdefault(key, []).append(v)
    return meas


def _impulse_steps(imp, dt: float, n_steps: int) -> list:
    """(plant step, dx (N, 12)) of each impulse: the first step with time >= its time (1e-12 s slack)."""
    out = []
    for t_imp, d in imp:
        j = max(0, int(math.ceil((t_imp - 1e-12) / dt)) - 1)
        while j * dt + 1e-12 < t_imp:
            j += 1
        if j <= n_steps:
            out.append((j, d))
    return out


def _commander(stack, mlist):
    """``command(pwm (N, n)) -> omega_cmd (N, n)``: the static motor chain of each vehicle's options."""
    groups: dict = {}
    for i, m in enumerate(mlist):
        groups.setdefault(m, []).append(i)
    if len(groups) == 1:
        m0 = mlist[0]
        return lambda u: motor_command(u, stack, m0)
    sub = {m: (np.array(ix), stack_vehicles([stack.vehicles[i] for i in ix])) for m, ix in groups.items()}

    def command(u):
        out = np.empty(u.shape)
        for m, (ix, st) in sub.items():
            out[ix] = motor_command(u[ix], st, m)
        return out
    return command


class _Group:
    """Rows of the batch that share the motor-lag switch: their states as one contiguous array."""

    def __init__(self, stack, rows, lag: bool, x0, o):
        self.rows, self.lag = rows, lag
        n = stack.n_rot
        self.S = np.empty((rows.size, 12 + (n if lag else 0)))
        self.S[:, :12] = x0[rows]
        if lag:
            self.S[:, 12:] = o[rows]
        self.E = np.ascontiguousarray(stack.E[rows])
        self.prm = np.ascontiguousarray(stack.prm[rows])


def _run(stack, x0, o, controller, suite, mlist, lags, imp, n_row, dt, every_ctrl, every_sens, every_rec,
         engine):
    """The loop: events (control, sensor, impulse) in Python, the plant in between by :func:`advance`."""
    N, n = stack.n, stack.n_rot
    n_steps = max(n_row)
    lags = np.asarray(lags, dtype=bool)
    groups = [_Group(stack, np.flatnonzero(lags == lg), bool(lg), x0, o) for lg in (False, True) if (lags == lg).any()]
    rec = np.empty((n_steps // every_rec + 1, N, 12 + n))
    rec_pwm = np.empty((rec.shape[0], N, n))
    n_end = np.asarray(n_row, dtype=np.int64)
    kicks = _impulse_steps(imp, dt, n_steps)
    events = set(range(0, n_steps + 1, every_ctrl)) | {n_steps} | {j for j, _ in kicks}
    if suite is not None:
        events |= set(range(0, n_steps + 1, every_sens))
    events = sorted(events)
    command = _commander(stack, mlist)
    meas_rec: dict[str, list] = {}
    t_meas: list = []
    wcmd = pwm = meas = None
    X = np.empty((N, 12))
    W = np.empty((N, n))
    for idx, j in enumerate(events):
        t = j * dt
        for _, d in (k for k in kicks if k[0] == j):
            for g in groups:
                g.S[:, :12] += d[g.rows]
        for g in groups:
            X[g.rows] = g.S[:, :12]
            W[g.rows] = g.S[:, 12:] if g.lag else (wcmd[g.rows] if wcmd is not None else o[g.rows])
        if suite is not None and j % every_sens == 0:
            meas = _sample(suite, stack, j // every_sens, X.copy(), W, t, meas_rec, t_meas)
        if j % every_ctrl == 0:
            pwm = np.asarray(controller(t, meas, X.copy()), float).reshape(N, n)
            wcmd = np.ascontiguousarray(command(pwm), dtype=float)
            for g in groups:
                if not g.lag:
                    W[g.rows] = wcmd[g.rows]
        if j % every_rec == 0:
            r = j // every_rec
            rec[r, :, :12] = X
            rec[r, :, 12:] = W
            rec_pwm[r] = pwm
        if j == n_steps:
            break
        jn = events[idx + 1]
        r0, r1 = j // every_rec + 1, (jn - 1) // every_rec + 1
        for g in groups:
            if len(groups) == 1:
                advance(g.S, wcmd, g.E, g.prm, n, g.lag, dt, j, jn, n_end, every_rec, rec, engine)
            else:
                sub = np.empty((rec.shape[0] if r1 > r0 else 1, g.rows.size, 12 + n))
                advance(g.S, np.ascontiguousarray(wcmd[g.rows]), g.E, g.prm, n, g.lag, dt, j, jn,
                        n_end[g.rows], every_rec, sub, engine)
                if r1 > r0:
                    rec[r0:r1, g.rows] = sub[r0:r1]
        rec_pwm[r0:r1] = pwm
    t_rec = np.arange(rec.shape[0]) * every_rec * dt
    return t_rec, np.transpose(rec, (1, 0, 2)), np.transpose(rec_pwm, (1, 0, 2)), t_meas, meas_rec


def simulate(vehicle: Vehicle, x0, duration: float, controller: Callable | None = None, *,
             seed=0, **kwargs) -> SimResult:
    """Simulate one vehicle; see :func:`simulate_batch` for the parameters.

    ``seed`` (int or SeedSequence) is that vehicle's own seed: ``simulate(v, x0, T, seed=s)``
    equals row i of ``simulate_batch(vs, X0, T, seed=[..., s, ...])``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    x0 : array_like (12,)
        Initial state (SI).
    duration : float
        Simulated time [s].
    controller : callable, optional
        As in :func:`simulate_batch` (None: open loop with ``pwm``).
    seed : int or SeedSequence
        The vehicle's seed.
    """
    x0 = np.asarray(x0, dtype=float).reshape(1, 12)
    return simulate_batch([vehicle], x0, duration, controller, seed=[seed], **kwargs)
