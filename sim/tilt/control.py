"""Control and estimation of the tilt-rotor ALIV3: 12-state LQR over 8 inputs, linear Kalman filter, scenarios.

With the swivel arms as inputs the 12-state model is controllable (:mod:`sim.tilt.model`), so a plain
LQR exists (no controllable-subspace work-around as in :func:`sim.control.lqr.lqr_controllable`). The
gain is the discrete ``lqrd`` of the continuous cost at 50 Hz (the APM loop rate). The weights
make attitude expensive and tilt cheap, so the LQR translates and yaws with the rotors' tilt and
keeps the body level (the ALIV concept, thesis 1.2, 2.3.2).

Estimator: a linear discrete Kalman filter on the linearised 12-state model at 50 Hz fusing the
accelerometer, gyroscope, compass, barometer (every sample, noise from params.yaml) and the GPS
(position and velocity at 5 Hz, :mod:`sim.plant.gps`).

Plant: the nonlinear tilt model (:class:`sim.tilt.model.TiltModel`) with the motor chain of
:func:`sim.plant.model.motor_command` and its first-order lag (``Vehicle.tau``, assumed), and the tilt
servos of :mod:`sim.plant.servo` (range, quantiser, lag, rate limit), integrated by RK4
(:mod:`sim.tilt.equations`, compiled: :mod:`sim.tilt.plant`).

Position and velocity errors are fed back in the heading frame (rotated by psi), so the gains of
the hover linearisation hold at any heading.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np


from sim.control.lqr import c2d_zoh, lqrd
from sim.plant.gps import NEO6, GPSModel, GPSReceiver
from sim.plant.model import MotorOptions, motor_command, stack_vehicles
from sim.plant.params import Vehicle
from sim.plant.sensor_equations import BARO_EXP, BARO_H0, N_MEAS, baro_altitude, measure_row
from sim.plant.sensors import SensorOptions, SensorSuite
from sim.plant.servo import ServoModel, servo_command
from sim.tilt.model import TiltGeometry, TiltModel, geometry_of, linearize_tilt, servo_of
from sim.tilt.plant import advance

__all__ = ["TiltLoopSettings", "TiltDesign", "design_tilt", "TiltKF", "SCENARIOS", "run_tilt_scenario",
           "Q_TILT", "R_TILT", "tilt_input_weights"]

#: state weights [U, V, W, P, Q, R, X, Y, Z, phi, theta, psi]
Q_TILT = (20.0, 20.0, 10.0, 5.0, 5.0, 5.0, 4.0, 4.0, 30.0, 5000.0, 5000.0, 300.0)
#: input weights of the ALIV3 [PWM1..4 (1/us^2), theta2, phi2, theta4, phi4 (1/rad^2)]
#: (:func:`tilt_input_weights` of 4 rotors)
R_TILT = (0.01, 0.01, 0.01, 0.01, 20.0, 20.0, 20.0, 20.0)


def tilt_input_weights(n_rotors: int) -> tuple:
    """LQR input weights of the rotors' PWM inputs (0.01 1/us^2 each, as the untilted designs) and the
    four tilt angles (20 1/rad^2 each).

    Parameters
    ----------
    n_rotors : int
        Rotor count N (the first N weights).
    """
    return (0.01,) * int(n_rotors) + (20.0,) * 4

#: measurement rows of the linear model used by the filter (all but the W pseudo-output)
KF_ROWS = tuple(range(10)) + tuple(range(11, 17))


@dataclass
class TiltLoopSettings:
    """Settings of the tilt closed loop.

    Attributes
    ----------
    Ts : float
        Controller and estimator period [s] (50 Hz, the APM loop).
    dt : float
        Plant RK4 step [s]; must divide ``Ts``.
    Q, R : tuple
        LQR weights (:data:`Q_TILT`; R None: :func:`tilt_input_weights` of the vehicle's rotors).
    kf_process : tuple of 4 floats
        Continuous process-noise densities of the filter for velocities [(m/s^2)^2 s], rates
        [(rad/s^2)^2 s], positions [m^2/s] and angles [rad^2/s].
    noise : str
        Noise set of params.yaml for the IMU, compass and barometer.
    motor : MotorOptions
        Switches of the motor chain (its ``lag`` uses the vehicle's tau).
    """

    Ts: float = 0.02
    dt: float = 0.02
    Q: tuple = Q_TILT
    R: tuple | None = None
    kf_process: tuple = (0.05, 0.05, 1e-6, 1e-6)
    noise: str = "motors_on"
    motor: MotorOptions = field(default_factory=MotorOptions)


@dataclass
class TiltDesign:
    """Linear model, gain and servo/GPS models of one design (see :func:`design_tilt`).

    Attributes
    ----------
    vehicle : Vehicle
        The design vehicle.
    geom : TiltGeometry
        Tilt geometry used.
    servo : ServoModel
        Tilt servo model.
    gps : GPSModel
        GPS model.
    settings : TiltLoopSettings
        Loop settings (period, weights).
    lin : LinearModel
        Hover model with 8 inputs [PWM1..4 (us), theta2, phi2, theta4, phi4 (rad)]
        (:func:`sim.tilt.model.linearize_tilt`).
    K : (8, 12) ndarray
        Discrete gain [input unit per state unit] (u = u0 - K e).
    poles : complex ndarray
        Discrete closed-loop poles [-].
    model : TiltModel
        The nonlinear model linearised.
    """

    vehicle: Vehicle
    geom: TiltGeometry
    servo: ServoModel
    gps: GPSModel
    settings: TiltLoopSettings
    lin: object
    K: np.ndarray
    poles: np.ndarray
    model: TiltModel


def design_tilt(vehicle: Vehicle, geom: TiltGeometry | None = None, servo: ServoModel | None = None,
                gps: GPSModel = NEO6, settings: TiltLoopSettings | None = None,
                model: TiltModel | None = None) -> TiltDesign:
    """Linearise with 8 inputs and compute the discrete 12-state LQR gain (u = u0 - K e).

    Parameters
    ----------
    vehicle : Vehicle
        The design vehicle.
    geom : TiltGeometry, optional
        Default :func:`sim.tilt.model.geometry_of` the vehicle.
    servo : ServoModel, optional
        Default :func:`sim.tilt.model.servo_of` the vehicle.
    gps : GPSModel
        GPS model (default the NEO-6).
    settings : TiltLoopSettings, optional
        Default ``TiltLoopSettings()`` (``Ts`` [s], ``Q``, ``R``).
    model : TiltModel, optional
        Reuse a built model (default built from ``vehicle`` and ``geom``).
    """
    geom = geometry_of(vehicle, geom)
    servo = servo_of(vehicle, servo)
    s = settings or TiltLoopSettings()
    if s.R is None:
        s = dataclasses.replace(s, R=tilt_input_weights(vehicle.n_rotors))
    model = model or TiltModel(vehicle, geom)
    lin = linearize_tilt(vehicle, geom, model=model)
    res = lqrd(lin.A, lin.B, np.diag(s.Q), np.diag(s.R), s.Ts)    # the Van Loan lqrd of the 6-state design
    K, poles = res.K, res.poles
    return TiltDesign(vehicle=vehicle, geom=geom, servo=servo, gps=gps, settings=s, lin=lin, K=K,
                      poles=poles, model=model)


class TiltKF:
    """Linear discrete Kalman filter on the hover linearisation (deviation coordinates).

    Parameters
    ----------
    design : TiltDesign
    """

    def __init__(self, design: TiltDesign):
        lin, s, v = design.lin, design.settings, design.vehicle
        self.Ad, self.Bd = c2d_zoh(lin.A, lin.B, s.Ts)
        rows = list(KF_ROWS)
        self.C, self.D = lin.C[rows], lin.D[rows]
        self.x0, self.u0 = lin.x0, lin.u0
        self.y0 = np.array([0, 0, v.gravity, 0, 0, 0, 1, 0, 0, lin.x0[8], *lin.x0[6:9], 0, 0, 0], float)
        psd = v.noise_psd[s.noise]
        fs = 1.0 / s.Ts
        dzdp = BARO_H0 / (BARO_EXP * v.sea_level_pressure)          # m/Pa at sea level
        r = np.concatenate([np.asarray(psd["accel"]) * fs, np.asarray(psd["gyro"]) * fs,
                            np.full(3, psd["mag"] * fs), [psd["baro"] * fs * dzdp ** 2],
                            design.gps.sigmas ** 2])
        self.Rd = np.diag(r)
        qv, qw, qp, qa = s.kf_process
        self.Qd = np.diag([qv] * 3 + [qw] * 3 + [qp] * 3 + [qa] * 3) * s.Ts
        self.x = np.zeros(12)
        self.P = np.diag([0.1] * 6 + [4.0, 4.0, 1.0] + [0.01] * 3)

    def step(self, u, y, gps_valid: bool) -> np.ndarray:
        """Predict with the input applied over the last period, update with ``y``; returns x_hat (12,).

        Parameters
        ----------
        u : (8,) input applied over the last period [us, rad]
        y : (16,) [accel, gyro, mag, baro Z, GPS X Y Z VN VE VD] (GPS entries ignored if not valid)
        gps_valid : bool
        """
        du = np.asarray(u) - self.u0
        self.x = self.Ad @ self.x + self.Bd @ du
        self.P = self.Ad @ self.P @ self.Ad.T + self.Qd
        idx = np.arange(16) if gps_valid else np.arange(10)
        C, D, R = self.C[idx], self.D[idx], self.Rd[np.ix_(idx, idx)]
        innov = (np.asarray(y)[idx] - self.y0[idx]) - C @ self.x - D @ du
        S = C @ self.P @ C.T + R
        Kk = np.linalg.solve(S, C @ self.P).T
        self.x = self.x + Kk @ innov
        self.P = (np.eye(12) - Kk @ C) @ self.P
        self.P = 0.5 * (self.P + self.P.T)
        return self.x0 + self.x


# --------------------------------------------------------------------------- scenarios
def _smooth(t, t0, T):
    """0 -> 1 smoothstep (C1) between t0 and t0 + T, and its time integral."""
    s = np.clip((t - t0) / T, 0.0, 1.0)
    val = s * s * (3 - 2 * s)
    integ = np.where(t <= t0, 0.0, np.where(t >= t0 + T, T / 2 + (t - t0 - T), T * (s ** 3 - s ** 4 / 2)))
    return val, integ


def _ref_yaw(t, x0, p):
    r = np.tile(x0, (t.size, 1))
    r[:, 11] = np.where(t >= p["t_step"], math.radians(p["yaw_deg"]), 0.0)
    return r


def _ref_forward(t, x0, p):
    r = np.tile(x0, (t.size, 1))
    val, integ = _smooth(t, p["t_start"], p["ramp"])
    r[:, 0] = p["speed"] * val
    r[:, 6] = p["speed"] * integ
    return r


def _ref_hold(t, x0, p):
    return np.tile(x0, (t.size, 1))


#: name -> (reference, duration [s], uses estimator + noise, parameters, initial offset of the true state)
SCENARIOS = {
    "yaw_step": (_ref_yaw, 8.0, False, {"t_step": 1.0, "yaw_deg": 30.0}, {}),
    "forward": (_ref_forward, 12.0, False, {"t_start": 1.0, "ramp": 2.0, "speed": 1.0}, {}),
    "position_hold": (_ref_hold, 20.0, True, {}, {6: 0.5, 7: -0.5}),
}


def _error(x, r):
    e = x - r
    c, s = math.cos(x[11]), math.sin(x[11])
    dX, dY = e[6], e[7]
    e[6], e[7] = c * dX + s * dY, -s * dX + c * dY             # heading frame
    e[11] = (e[11] + math.pi) % (2 * math.pi) - math.pi
    return e


def run_tilt_scenario(design: TiltDesign, name: str, seed: int = 0, duration: float | None = None) -> dict:
    """Simulate one scenario of :data:`SCENARIOS` on the nonlinear plant with motor and servo dynamics.

    Parameters
    ----------
    design : TiltDesign
    name : {'yaw_step', 'forward', 'position_hold'}
    seed : int
        Seed of the sensor and GPS noise (position_hold).
    duration : float, optional
        Overrides the scenario's duration [s].

    Returns
    -------
    dict
        ``t`` (k,) [s], ``x`` (k, 12), ``x_ref`` (k, 12), ``x_hat`` (k, 12) (or None), ``u`` (k, N + 4)
        commands [us, rad], ``tilt`` (k, 4) servo outputs [rad], ``omega`` (k, N) [rad/s].
    """
    ref_fn, dur, noisy, par, offset = SCENARIOS[name]
    dur = dur if duration is None else duration
    v, s, model, servo = design.vehicle, design.settings, design.model, design.servo
    sub = int(round(s.Ts / s.dt))
    h = s.Ts / sub
    n = int(round(dur / s.Ts)) + 1
    t = np.arange(n) * s.Ts
    x0 = design.lin.x0
    xr = ref_fn(t, x0, par)
    stack = stack_vehicles(v)
    lo, hi = design.geom.lower(), design.geom.upper()
    tau = v.tau if s.motor.lag else 0.0
    nr = v.n_rotors
    state = np.concatenate([x0, design.lin.omega0, np.zeros(4)])    # [x, w, a], stepped in place
    x, w, a = state[:12], state[12:12 + nr], state[12 + nr:]
    for k_, d_ in offset.items():
        x[k_] += d_
    kf = TiltKF(design) if noisy else None
    suite = SensorSuite(stack, SensorOptions(noise=s.noise), [np.random.SeedSequence(seed)], n, 1.0 / s.Ts) \
        if noisy else None
    gps = GPSReceiver(design.gps, np.random.SeedSequence([seed, 1])) if noisy else None
    gps_every = max(1, int(round(1.0 / (design.gps.rate * s.Ts))))
    X, XH, Uc, A_, W_ = (np.empty((n, 12)), np.empty((n, 12)), np.empty((n, nr + 4)), np.empty((n, 4)),
                         np.empty((n, nr)))
    u_prev = design.lin.u0.copy()
    xhat = x.copy() if not noisy else x0.copy()
    y = np.zeros(16)
    rate, tau_s = servo.rate_limit, (servo.tau if servo.tau > 0 else 1e-3)
    prm = np.asarray(model._prm, dtype=float)
    for k in range(n):
        if noisy:
            xdot = model.f_scalar(x.tolist(), w.tolist(), a.tolist())
            y[:10] = _imu_sample(suite, k, x, xdot, v)
            valid = k % gps_every == 0
            if valid:
                y[10:] = gps.sample(x)
            xhat = kf.step(u_prev, y, valid)
        else:
            xhat = x
        u = design.lin.u0 - design.K @ _error(xhat, xr[k])
        wcmd = motor_command(u[:nr], stack, s.motor)
        acmd = servo_command(u[nr:], servo, lo, hi)
        X[k], XH[k], Uc[k], A_[k], W_[k] = x, xhat, u, a, w
        u_prev = np.concatenate([u[:nr], acmd])
        if k == n - 1:
            break
        advance(state, np.ascontiguousarray(wcmd, float), np.ascontiguousarray(acmd, float), model._c, prm, nr,
                tau, tau_s, rate, h, sub)
    return {"t": t, "x": X, "x_ref": xr, "x_hat": XH if noisy else None, "u": Uc, "tilt": A_, "omega": W_,
            "name": name, "params": dict(par)}


def _imu_sample(suite: SensorSuite, k: int, x, xdot, v: Vehicle) -> np.ndarray:
    """[accel, gyro, mag, baro Z] of sample k: :func:`sim.plant.sensor_equations.measure_row` (thesis
    accelerometer) for one vehicle in plain floats, plus the noise the suite drew at construction."""
    m = [0.0] * N_MEAS
    measure_row([float(c) for c in x], [float(c) for c in xdot], [float(c) for c in v.accel_position],
                v.gravity, v.sea_level_pressure, 0.0, m)
    out = np.array(m[3:6] + m[0:3] + m[6:9] + [0.0])
    p0 = v.sea_level_pressure
    p = m[9]
    nz = suite.noise
    if nz is not None:
        out[0:3] += nz["accel"][k, 0]
        out[3:6] += nz["gyro"][k, 0] + nz["gyro_bias"][k, 0]
        out[6:9] += nz["mag"][k, 0] + suite.mag_bias
        p += nz["baro"][k, 0]
    out[9] = baro_altitude(p, p0)
    return out
