"""Fixed-step closed-loop simulation, one vehicle or N vehicles at once.

Loop (all clocks derived from the plant step, so rates must divide the plant rate):

- plant: classical RK4 at ``plant_rate`` (default 500 Hz) on the 12 rigid-body states plus the 4
  rotor speeds when the motor lag is on (tau d(omega)/dt = omega_cmd - omega);
- sensors: sampled at ``sensor_rate`` (default the params' 50 Hz), see :mod:`sim.plant.sensors`;
- controller: called at ``control_rate`` with ``controller(t, meas, x)`` where ``meas`` is the latest
  sensor sample (dict of (N, ...) arrays) and ``x`` the true state (N, 12) (for ideal-sensor loops);
  it returns PWM (N, 4) [us], held constant until the next call (zero-order hold) and passed through
  the motor chain (saturation, dead zone, quantiser, RPM/V line). An estimator is plugged in by
  writing a controller that uses ``meas`` only; it may define ``reset(n_vehicles)``.

The same seeds give the same trajectory; vehicle i of a batch equals a single run with seed ``seeds[i]``.
The single-vehicle path runs on Python floats (no per-step numpy overhead); the batch path on one (12, N)
state array (16 rows with the motor lag) updated in place, with :func:`sim.plant.model._deriv`'s operations in order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from sim.plant.model import STATE_COLUMNS, MotorOptions, _deriv, hover_trim, motor_command, stack_vehicles
from sim.plant.params import Vehicle
from sim.plant.sensors import SensorOptions, SensorSuite

__all__ = ["simulate", "simulate_batch", "SimResult", "OpenLoop"]


class OpenLoop:
    """Constant (or time-function) PWM, ignoring measurements: ``OpenLoop(pwm)``.

    Parameters
    ----------
    pwm : (4,) or (N, 4) array_like, or callable
        PWM [us], or a callable ``t -> pwm``.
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
        States (SI, see ``sim.plant.model.STATE_NAMES``).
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


def _motor_list(motors, N: int) -> list:
    """One :class:`MotorOptions` per vehicle from a single one or a sequence of N."""
    if isinstance(motors, MotorOptions):
        return [motors] * N
    out = list(motors)
    if len(out) != N or not all(isinstance(m, MotorOptions) for m in out):
        raise ValueError(f"motors must be a MotorOptions or a sequence of {N} of them")
    return out


class _RowPlant:
    """One vehicle of a batch on Python floats: motor chain and RK4 step.

    The arithmetic is that of :func:`sim.plant.model._deriv` and :func:`sim.plant.model.motor_command`
    operation by operation (same order, same rounding), only with the rotor forces computed once
    per control update when there is no lag (the input is held over the step) and without the
    position states in the stage evaluations (they do not enter the right-hand side).

    Parameters
    ----------
    stack : VehicleStack
        Parameters of the batch (numpy arrays, N rows).
    i : int
        Row of this vehicle.
    motors : MotorOptions
        Its motor chain.
    lag : bool
        Whether its rotor speeds are states (first-order lag).
    h : float
        Plant step [s].
    """

    def __init__(self, stack, i: int, motors: MotorOptions, lag: bool, h: float):
        self.motors = motors
        self.lag = lag
        f = lambda a: float(a[i])  # noqa: E731
        self.KT, self.inv_m, self.g = f(stack.KT), f(stack.inv_m), f(stack.g)
        self.Ix, self.Iy, self.Iz = f(stack.Ix), f(stack.Iy), f(stack.Iz)
        self.rx = [float(c[i]) for c in stack.rx]
        self.ry = [float(c[i]) for c in stack.ry]
        self.kq = [float(c[i]) for c in stack.kq]
        self.inv_tau = f(stack.inv_tau)
        self.lo, self.hi = float(stack.pwm_min[i, 0]), float(stack.pwm_max[i, 0])
        self.dz, self.q = float(stack.dead[i, 0]), float(stack.quant[i, 0])
        self.volt = float(stack.volt[i, 0])
        self.slope = [float(v) for v in stack.slope[i]]
        self.icpt = [float(v) for v in stack.icpt[i]]
        drag = (f(stack.dx), f(stack.dy), f(stack.dz)) if stack.has_drag else None
        self.step = (_rk4_lag if lag else _rk4_hold)(self, drag, h)

    def command(self, u4) -> list:
        """Commanded rotor speeds [rad/s] for PWM ``u4`` (4 floats) [us] (as ``motor_command``)."""
        lo, hi, dz, q, volt = self.lo, self.hi, self.dz, self.q, self.volt
        sat, dead, quant = self.motors.saturation, self.motors.dead_zone, self.motors.quantizer and q > 0
        floor, finite = math.floor, math.isfinite
        out = []
        for u, a, b in zip(u4, self.slope, self.icpt):
            if sat:
                u = min(max(u, lo), hi)
            running = u >= dz if dead else True
            if quant:
                r = u / q + 0.5
                u = (floor(r) if finite(r) else r) * q  # round half up, like Simulink
            w = volt * (a * u + b)
            out.append(max(w, 0.0) if running else 0.0)
        return out

    def forces(self, w) -> tuple:
        """(-thrust / m [m/s^2], Mx, My, Mz [N m]) for rotor speeds ``w`` [rad/s]."""
        q0, q1, q2, q3 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
        KT, rx, ry, kq = self.KT, self.rx, self.ry, self.kq
        thrust = KT * (q0 + q1 + q2 + q3)
        Mx = -KT * (ry[0] * q0 + ry[1] * q1 + ry[2] * q2 + ry[3] * q3)
        My = KT * (rx[0] * q0 + rx[1] * q1 + rx[2] * q2 + rx[3] * q3)
        Mz = kq[0] * q0 + kq[1] * q1 + kq[2] * q2 + kq[3] * q3
        return -thrust * self.inv_m, Mx, My, Mz


def _rhs(c, drag):
    """Rigid-body right-hand side on floats for given forces (``sim.plant.model._deriv`` without them)."""
    g, ng = c.g, -c.g
    Ix, Iy, Iz = c.Ix, c.Iy, c.Iz
    cP, cQ, cR = Iz - Iy, Ix - Iz, Iy - Ix
    sin, cos = math.sin, math.cos
    ddx, ddy, ddz = drag or (0.0, 0.0, 0.0)

    def f(U, V, W, P, Q, R, ph, th, ps, aW, Mx, My, Mz):
        sf, cf, st, ct, sp, cp = sin(ph), cos(ph), sin(th), cos(th), sin(ps), cos(ps)
        gct = g * ct
        dU = ng * st + R * V - Q * W
        dV = gct * sf + P * W - R * U
        dW = aW + gct * cf + Q * U - P * V
        if drag is not None:
            dU = dU - ddx * U
            dV = dV - ddy * V
            dW = dW - ddz * W
        sfst, cfst = sf * st, cf * st
        qs = Q * sf + R * cf
        return (dU, dV, dW,
                (Mx - cP * Q * R) / Ix, (My - cQ * P * R) / Iy, (Mz - cR * P * Q) / Iz,
                ct * cp * U + (-cf * sp + sfst * cp) * V + (sf * sp + cfst * cp) * W,
                ct * sp * U + (cf * cp + sfst * sp) * V + (-sf * cp + cfst * sp) * W,
                -st * U + sf * ct * V + cf * ct * W,
                P + st / ct * qs, Q * cf - R * sf, qs / ct)
    return f


def _rk4_hold(c, drag, h):
    """RK4 step ``step(s, F) -> s`` (12 floats) with forces F = ``c.forces(wcmd)`` held over the step."""
    f = _rhs(c, drag)
    h2, h6 = 0.5 * h, h / 6.0

    def step(s, F):
        aW, Mx, My, Mz = F
        U, V, W, P, Q, R, _X, _Y, _Z, ph, th, ps = s
        a = f(U, V, W, P, Q, R, ph, th, ps, aW, Mx, My, Mz)
        b = f(U + h2 * a[0], V + h2 * a[1], W + h2 * a[2], P + h2 * a[3], Q + h2 * a[4], R + h2 * a[5],
              ph + h2 * a[9], th + h2 * a[10], ps + h2 * a[11], aW, Mx, My, Mz)
        k = f(U + h2 * b[0], V + h2 * b[1], W + h2 * b[2], P + h2 * b[3], Q + h2 * b[4], R + h2 * b[5],
              ph + h2 * b[9], th + h2 * b[10], ps + h2 * b[11], aW, Mx, My, Mz)
        d = f(U + h * k[0], V + h * k[1], W + h * k[2], P + h * k[3], Q + h * k[4], R + h * k[5],
              ph + h * k[9], th + h * k[10], ps + h * k[11], aW, Mx, My, Mz)
        return [x + h6 * (p + 2.0 * q + 2.0 * r + u) for x, p, q, r, u in zip(s, a, b, k, d)]
    return step


def _rk4_lag(c, drag, h):
    """RK4 step ``step(s, wcmd) -> s`` (16 floats: 12 states and the 4 lagged rotor speeds)."""
    f = _rhs(c, drag)
    forces, it = c.forces, c.inv_tau
    h2, h6 = 0.5 * h, h / 6.0

    def fl(s, wc):
        o0, o1, o2, o3 = s[12], s[13], s[14], s[15]
        aW, Mx, My, Mz = forces((o0, o1, o2, o3))
        return f(s[0], s[1], s[2], s[3], s[4], s[5], s[9], s[10], s[11], aW, Mx, My, Mz) + (
            (wc[0] - o0) * it, (wc[1] - o1) * it, (wc[2] - o2) * it, (wc[3] - o3) * it)

    def step(s, wc):
        a = fl(s, wc)
        b = fl([x + h2 * y for x, y in zip(s, a)], wc)
        k = fl([x + h2 * y for x, y in zip(s, b)], wc)
        d = fl([x + h * y for x, y in zip(s, k)], wc)
        return [x + h6 * (p + 2.0 * q + 2.0 * r + u) for x, p, q, r, u in zip(s, a, b, k, d)]
    return step


def simulate_batch(vehicles: Vehicle | Sequence[Vehicle], x0, duration: float | Sequence[float],
                   controller: Callable | None = None, *, pwm=None, plant_rate: float = 500.0,
                   control_rate: float = 50.0, sensor_rate: float | None = None,
                   motors: MotorOptions | Sequence[MotorOptions] = MotorOptions(),
                   sensors: SensorOptions = SensorOptions(),
                   seed=0, record_rate: float | None = None, omega0=None,
                   impulses: Sequence = (), fast_scalar: bool = True, engine: str = "auto", measure: bool = True
                   ) -> SimResult:
    """Simulate N vehicles in closed loop (vectorised over N).

    Parameters
    ----------
    vehicles : Vehicle or sequence of N Vehicle
        One parameter set per vehicle (a single one is shared by all rows of ``x0``).
    x0 : array_like (12,) or (N, 12)
        Initial states (SI).
    duration : float or sequence of N float
        Simulated time [s]. Per-vehicle durations: the batch runs for the longest; with the
        'rows' engine a vehicle is no longer integrated after its own end (its state is then held),
        with 'numpy' it is integrated on. ``SimResult.select(i, duration[i])`` cuts row i.
    controller : callable, optional
        ``controller(t, meas, x) -> pwm (N, 4)``; called at ``control_rate``. If None, ``pwm`` is
        applied open loop (:class:`OpenLoop`).
    pwm : array_like or callable, optional
        Open-loop PWM [us] when ``controller`` is None.
    plant_rate, control_rate, sensor_rate : float
        [Hz]. ``plant_rate`` >= 500 is the intended use; the other two must divide it.
        ``sensor_rate`` defaults to the params' sample rate.
    motors : MotorOptions or sequence of N MotorOptions
        Motor chain switches (lag time constant from the params, an assumption); one per vehicle
        is allowed (with the 'numpy' engine the lag switch must then be the same for all).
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
        State jumps: ``dx`` (12,) or (N, 12) is added at the first plant step with time >= t
        (rows of ``dx`` that are all zero leave their vehicle untouched).
    fast_scalar : bool
        With ``engine='auto'``: use the Python-float engine for N = 1.
    measure : bool
        Simulate the sensors; False: none (the controller gets ``meas=None``, ``SimResult.meas`` is {}).
    engine : {'auto', 'rows', 'numpy'}
        'rows' integrates each vehicle on Python floats (per-step cost proportional to N, no
        numpy call per plant step; the controller is still called once for all rows): fastest
        for a few vehicles. 'numpy' integrates all rows at once on (N,) arrays: fastest for large
        N. 'auto' is 'rows' for N = 1 (when ``fast_scalar``), else 'numpy'. Both give the same
        trajectories to rounding (identical where numpy's sin/cos equal the C library's).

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
    if engine not in ("auto", "rows", "numpy"):
        raise ValueError("engine must be 'auto', 'rows' or 'numpy'")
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
        o = np.array([hover_trim(v).omega for v in vehicles])
    else:
        o = np.broadcast_to(np.asarray(omega0, float), (N, 4))
    rows = engine == "rows" or (engine == "auto" and fast_scalar and N == 1)
    run = _run_rows if rows else _run_numpy
    t_rec, rec_x, rec_pwm, t_meas, meas_rec = run(
        stack, x0, o, controller, suite, mlist, lags, imp, n_row, dt, every_ctrl, every_sens, every_rec)
    meas_out = {k: np.stack(v, axis=1) for k, v in meas_rec.items()}  # (N, M, ...); {} unmeasured
    info = dict(plant_rate=plant_rate, control_rate=control_rate, sensor_rate=sensor_rate,
                motors=motors, sensors=sensors, lag=lags[0] if len(set(lags)) == 1 else lags,
                n_vehicles=N, engine="rows" if rows else "numpy",
                seeds=[getattr(sd, "entropy", sd) for sd in seeds])
    return SimResult(t=t_rec, x=rec_x[:, :, :12], omega=rec_x[:, :, 12:], pwm=rec_pwm,
                     t_meas=np.array(t_meas), meas=meas_out, info=info)


def _sample(suite, stack, k, xa, w_rows, t, meas_rec, t_meas):
    """Sensor sample ``k`` of states ``xa`` (N, 12) with rotor speeds ``w_rows`` (N, 4) [rad/s]."""
    w = np.asarray(w_rows, dtype=float)
    xd = _deriv([xa[:, i] for i in range(12)], [w[:, i] for i in range(4)], stack, np.sin, np.cos)
    xdot = np.stack(np.broadcast_arrays(*xd), axis=-1)
    meas = suite.sample(k, xa, xdot)
    meas["t"] = t
    t_meas.append(t)
    for key, v in meas.items():
        if key != "t":
            meas_rec.setdefault(key, []).append(v)
    return meas


def _run_rows(stack, x0, o, controller, suite, mlist, lags, imp, n_row, dt, every_ctrl, every_sens,
              every_rec):
    """'rows' engine: each vehicle on Python floats; controller, sensors once per tick for all."""
    N = stack.n
    n_steps = max(n_row)
    plants = [_RowPlant(stack, i, mlist[i], lags[i], dt) for i in range(N)]
    S = [[float(c) for c in x0[i]] + ([float(c) for c in o[i]] if lags[i] else []) for i in range(N)]
    w_init = [[float(c) for c in o[i]] for i in range(N)]
    wcmd = [None] * N
    F = [None] * N
    pwm_rows = None
    rec = [[] for _ in range(N)]
    meas_rec: dict[str, list] = {}
    t_meas: list = []
    meas = None
    for j in range(n_steps + 1):
        t = j * dt
        while imp and imp[0][0] <= t + 1e-12:
            _, d = imp.pop(0)
            for i in range(N):
                if np.any(d[i] != 0):
                    S[i][:12] = [a + float(b) for a, b in zip(S[i][:12], d[i])]
        xa = None
        if suite is not None and j % every_sens == 0:
            xa = np.array([s[:12] for s in S], dtype=float)
            w_now = [S[i][12:16] if lags[i] else (wcmd[i] if wcmd[i] is not None else w_init[i])
                     for i in range(N)]
            meas = _sample(suite, stack, j // every_sens, xa, w_now, t, meas_rec, t_meas)
        if j % every_ctrl == 0:
            if xa is None:
                xa = np.array([s[:12] for s in S], dtype=float)
            new = np.asarray(controller(t, meas, xa), float).reshape(N, 4).tolist()
            for i, pl in enumerate(plants):
                if pwm_rows is None or new[i] != pwm_rows[i]:  # held command: same speeds, forces
                    wcmd[i] = pl.command(new[i])
                    if not lags[i]:
                        F[i] = pl.forces(wcmd[i])
            pwm_rows = new
        if j % every_rec == 0:
            for i in range(N):
                s = S[i]
                rec[i].append(s[:12] + (s[12:16] if lags[i] else wcmd[i]) + pwm_rows[i])
        if j == n_steps:
            break
        for i, pl in enumerate(plants):
            if j < n_row[i]:
                S[i] = pl.step(S[i], wcmd[i] if lags[i] else F[i])
    r = np.array(rec, dtype=float)  # (N, K, 20)
    return np.arange(r.shape[1]) * every_rec * dt, r[:, :, :16], r[:, :, 16:], t_meas, meas_rec


class _BatchRHS:
    """Right-hand side of :func:`sim.plant.model._deriv` on a (12, N) state array, into preallocated rows.

    Same operations in the same order as ``_deriv`` (so the same rounding, element by element), with
    the constants (-g, inertia differences) precomputed, the rotor forces computed by :meth:`forces`
    (once per control update when there is no lag: the input is held over the step) and every
    intermediate written into a buffer of the instance (no allocation per plant step).

    Parameters
    ----------
    p : VehicleStack
        Parameters of the N rows.
    """

    def __init__(self, p):
        N = p.n
        self.p = p
        self.ng = -p.g
        self.cP, self.cQ, self.cR = p.Iz - p.Iy, p.Ix - p.Iz, p.Iy - p.Ix
        self.nKT = -p.KT
        self.trig = np.empty((2, 3, N))          # sin, cos of [phi, theta, psi]
        self.tmp = np.empty((7, N))
        self.F = np.empty((4, N))                # -thrust/m [m/s^2], Mx, My, Mz [N m]
        self.q = np.empty((4, N))
        self._trig = tuple(self.trig.reshape(6, N))
        self._tmp = tuple(self.tmp[:6])
        self._views = {}

    def _rows(self, s) -> tuple:
        """(row views, ``s[9:12]``) of the (k, N) buffer ``s``, made once per buffer."""
        v = self._views.get(id(s))
        if v is None or v[0] is not s:
            v = (s, tuple(s), s[9:12] if s.shape[0] >= 12 else None)
            self._views[id(s)] = v
        return v[1], v[2]

    def forces(self, w, out=None) -> np.ndarray:
        """(4, N): -thrust / m [m/s^2], Mx, My, Mz [N m] for rotor speeds ``w`` (4 rows of N) [rad/s]."""
        mul, add = np.multiply, np.add
        p, q = self.p, self.q
        F = self.F if out is None else out
        q0, q1, q2, q3 = q
        for i in range(4):
            mul(w[i], w[i], out=q[i])
        a, b = self.tmp[0], self.tmp[1]
        # thrust = KT (q0 + q1 + q2 + q3); -thrust / m
        add(q0, q1, out=a); add(a, q2, out=a); add(a, q3, out=a)
        mul(p.KT, a, out=a); np.negative(a, out=a); mul(a, p.inv_m, out=F[0])
        for row, coef, lead in ((1, p.ry, self.nKT), (2, p.rx, p.KT), (3, p.kq, None)):
            mul(coef[0], q0, out=a)
            for k in (1, 2, 3):
                mul(coef[k], q[k], out=b); add(a, b, out=a)
            if lead is None:
                F[row] = a
            else:
                mul(lead, a, out=F[row])
        return F

    def __call__(self, s, F, out) -> None:
        """Derivatives of the 12 rigid-body states ``s`` (rows) with forces ``F`` into ``out`` (rows)."""
        mul, add, sub, div, neg = np.multiply, np.add, np.subtract, np.divide, np.negative
        p = self.p
        rows, ang = self._rows(s)
        U, V, W, P, Q, R = rows[:6]
        np.sin(ang, out=self.trig[0])
        np.cos(ang, out=self.trig[1])
        sf, st, sp, cf, ct, cp = self._trig
        aW, Mx, My, Mz = self._rows(F)[0]
        a, c, gct, sfst, cfst, qs = self._tmp
        o0, o1, o2, o3, o4, o5, o6, o7, o8, o9, o10, o11 = self._rows(out)[0][:12]
        # eq. 2.96
        mul(self.ng, st, out=o0); mul(R, V, out=a); add(o0, a, out=o0); mul(Q, W, out=a); sub(o0, a, out=o0)
        mul(p.g, ct, out=gct)
        mul(gct, sf, out=o1); mul(P, W, out=a); add(o1, a, out=o1); mul(R, U, out=a); sub(o1, a, out=o1)
        mul(gct, cf, out=a); add(aW, a, out=o2); mul(Q, U, out=a); add(o2, a, out=o2)
        mul(P, V, out=a); sub(o2, a, out=o2)
        if p.has_drag:
            mul(p.dx, U, out=a); sub(o0, a, out=o0)
            mul(p.dy, V, out=a); sub(o1, a, out=o1)
            mul(p.dz, W, out=a); sub(o2, a, out=o2)
        # eq. 2.94
        mul(self.cP, Q, out=a); mul(a, R, out=a); sub(Mx, a, out=a); div(a, p.Ix, out=o3)
        mul(self.cQ, P, out=a); mul(a, R, out=a); sub(My, a, out=a); div(a, p.Iy, out=o4)
        mul(self.cR, P, out=a); mul(a, Q, out=a); sub(Mz, a, out=a); div(a, p.Iz, out=o5)
        # eq. 2.89
        mul(sf, st, out=sfst); mul(cf, st, out=cfst)
        mul(ct, cp, out=a); mul(a, U, out=o6)
        neg(cf, out=a); mul(a, sp, out=a); mul(sfst, cp, out=c); add(a, c, out=a); mul(a, V, out=a)
        add(o6, a, out=o6)
        mul(sf, sp, out=a); mul(cfst, cp, out=c); add(a, c, out=a); mul(a, W, out=a); add(o6, a, out=o6)
        mul(ct, sp, out=a); mul(a, U, out=o7)
        mul(cf, cp, out=a); mul(sfst, sp, out=c); add(a, c, out=a); mul(a, V, out=a); add(o7, a, out=o7)
        neg(sf, out=a); mul(a, cp, out=a); mul(cfst, sp, out=c); add(a, c, out=a); mul(a, W, out=a)
        add(o7, a, out=o7)
        neg(st, out=a); mul(a, U, out=o8)
        mul(sf, ct, out=a); mul(a, V, out=a); add(o8, a, out=o8)
        mul(cf, ct, out=a); mul(a, W, out=a); add(o8, a, out=o8)
        # eq. 2.92
        mul(Q, sf, out=qs); mul(R, cf, out=a); add(qs, a, out=qs)
        div(st, ct, out=a); mul(a, qs, out=a); add(P, a, out=o9)
        mul(Q, cf, out=o10); mul(R, sf, out=a); sub(o10, a, out=o10)
        div(qs, ct, out=o11)


def _run_numpy(stack, x0, o, controller, suite, mlist, lags, imp, n_row, dt, every_ctrl, every_sens,
               every_rec):
    """'numpy' engine: all rows at once, the state as one (12 or 16, N) array updated in place."""
    N = stack.n
    n_steps = max(n_row)
    if len(set(lags)) != 1:
        raise ValueError("engine='numpy' needs the same motor lag switch for all vehicles")
    lag = lags[0]
    groups = {}
    for i, m in enumerate(mlist):
        groups.setdefault(m, []).append(i)
    if len(groups) > 1:
        sub = {m: (np.array(ix), stack_vehicles([stack.vehicles[i] for i in ix])) for m, ix in groups.items()}

        def command(u):
            out = np.empty((N, 4))
            for m, (ix, st) in sub.items():
                out[ix] = motor_command(u[ix], st, m)
            return out
    else:
        m0 = mlist[0]

        def command(u):
            return motor_command(u, stack, m0)
    rhs = _BatchRHS(stack)
    n_rec = n_steps // every_rec + 1
    rec_x = np.empty((n_rec, 16, N))
    rec_pwm = np.empty((n_rec, 4, N))
    meas_rec: dict[str, list] = {}
    t_meas: list = []
    ns = 16 if lag else 12
    S = np.empty((ns, N))
    S[:12] = x0.T
    w_init = np.array(o.T, dtype=float)                    # (4, N)
    if lag:
        S[12:] = w_init
    Sx = np.empty((ns, N))                                 # stage state
    K1, K2, K3, K4, T = (np.empty((ns, N)) for _ in range(5))
    wcmd = None                                            # (4, N)
    F = None
    pwm_cmd = None
    meas = None
    r = 0
    h = dt
    h2 = 0.5 * h
    h6 = h / 6.0
    mul, add, subtract = np.multiply, np.add, np.subtract
    it = stack.inv_tau

    def deriv(s, out):
        if lag:
            rhs(s, rhs.forces(s[12:16]), out)
            for i in range(4):  # (wcmd - w) / tau
                subtract(wcmd[i], s[12 + i], out=out[12 + i])
                mul(out[12 + i], it, out=out[12 + i])
        else:
            rhs(s, F, out)

    for j in range(n_steps + 1):
        t = j * dt
        while imp and imp[0][0] <= t + 1e-12:
            _, d = imp.pop(0)
            add(S[:12], d.T, out=S[:12])
        xa = None
        if suite is not None and j % every_sens == 0:
            xa = S[:12].copy().T
            w_now = S[12:16] if lag else (wcmd if wcmd is not None else w_init)
            meas = _sample(suite, stack, j // every_sens, xa, w_now.T, t, meas_rec, t_meas)
        if j % every_ctrl == 0:
            if xa is None:
                xa = S[:12].copy().T
            pwm_cmd = np.asarray(controller(t, meas, xa), float).reshape(N, 4)
            wcmd = np.ascontiguousarray(command(pwm_cmd).T)
            if not lag:
                F = rhs.forces(wcmd)
        if j % every_rec == 0:
            rec_x[r, :12] = S[:12]
            rec_x[r, 12:] = S[12:16] if lag else wcmd
            rec_pwm[r] = pwm_cmd.T
            r += 1
        if j == n_steps:
            break
        # ---- RK4 step (stage sums as in _deriv's callers: a + h2 * b, a + h6 * (b1 + 2 b2 + 2 b3 + b4))
        deriv(S, K1)
        mul(K1, h2, out=T); add(S, T, out=Sx)
        deriv(Sx, K2)
        mul(K2, h2, out=T); add(S, T, out=Sx)
        deriv(Sx, K3)
        mul(K3, h, out=T); add(S, T, out=Sx)
        deriv(Sx, K4)
        mul(K2, 2.0, out=T); add(K1, T, out=T)
        mul(K3, 2.0, out=K3); add(T, K3, out=T); add(T, K4, out=T)
        mul(T, h6, out=T); add(S, T, out=S)
    t_rec = np.arange(r) * every_rec * dt
    return (t_rec, np.transpose(rec_x[:r], (2, 0, 1)), np.transpose(rec_pwm[:r], (2, 0, 1)),
            t_meas, meas_rec)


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
