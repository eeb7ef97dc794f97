"""Closed-loop library of the realistic loop with estimation feedback (thesis 4.3.2, Figure 4.14).

The discrete 6-state LQR (eqs. 4.24-4.25, ``lqrd`` at 50 Hz) flies the nonlinear model with the
motors-on sensor noise of params.yaml and the PWM quantiser; it is fed
X = [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad] with

- phi, theta from the EKF of Algorithm 4.1 (:class:`sim.estimation.ekf.AttitudeEKF`),
- P, Q straight from the gyroscopes,
- W from the high-pass filter s / (0.005 s + 1) (4.2.3),
- Z ideal (thesis) or from :class:`sim.estimation.ekf.HeightKF` (option ``height: estimator``).

The loop is composed (:class:`ClosedLoop`) of :class:`sim.protocols.Sensor` channels computed from the
true state, an :class:`sim.protocols.Estimator` and a :class:`sim.protocols.Controller`; the thesis's
loop is :class:`TrueStateChannel` (+ :class:`VerticalAccelChannel`) -> :class:`RealisticEstimator` ->
:class:`sim.control.controllers.StateFeedbackLQR`. :func:`run_loops` flies N such loops in one batch and accepts a user's
``estimator`` and ``controller``.

Choices the thesis leaves open (all in ``settings``, defaults documented in :data:`DEFAULTS`):

- ``w_input``: the signal the high-pass filter differentiates. 4.2.3 says "the altitude barometer
  measurement", but with the identified motors-on barometer noise (0.39 m per sample at 50 Hz) a
  derivative filter with tau = 0.005 s outputs ~45 m/s of noise and the loop diverges (shown in
  ``results.realistic.w_from_baro``). The thesis's results are only reachable with the filter on a
  noise-free height, i.e. the ideal Z it fed back anyway: default ``ideal_z``.
- ``height: estimator`` uses a vertical accelerometer channel that the thesis's accelerometer model
  (eq. 2.100, no CG acceleration) cannot provide: it is modelled here as a delta-velocity
  sensor, a_z = (dZ/dt(t_k) - dZ/dt(t_k-1)) / T + white noise of the motors-on z power
  (:class:`VerticalAccelChannel`).
- The motor chain is the thesis's (saturation, dead zone, quantiser, no lag: Figure 2.19);
  ``motor_lag: true`` adds the ASSUMED first-order lag tau of params.yaml.
- Statistics of Table 4.5 are taken for t >= ``stats_from_s`` over ``n_seeds`` noise realisations
  (headline = mean over the realisations, with their spread).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from sim.control.controllers import CONTROLLERS, CTRL_RATE, LQI_CLAMP_US, QI_LQI, Q_REALISTIC, R_REALISTIC, StateFeedbackLQR
from sim.estimation.ekf import VARIANTS, AttitudeEKF, HeightKF, HighPassVelocity, attitude_tuning
from sim.plant.model import MotorOptions, hover_trim, motor_command
from sim.plant.params import Vehicle
from sim.plant.sensors import ACCEL_MODELS, ROTOR_DRAG_NS_M, SensorOptions, barometric_pressure, with_rotor_drag
from sim.plant.simulate import per_vehicle
from sim.protocols import Controller, Estimator, Sensor

__all__ = ["DEFAULTS", "X0_TEST1", "X0_TEST2", "X_REF6", "IDX6", "PLANT_RATE", "merge_settings",
           "TrueStateChannel", "VerticalAccelChannel", "RealisticEstimator", "ClosedLoop",
           "EstimatedStateController", "perturb_vehicle", "x0_12", "noise_sigmas", "run_loops"]

#: 6-state vectors [W, P, Q, Z, phi, theta] of the two tests and the reference
X0_TEST1 = (0.0, 0.0, 0.0, -1.0, 0.0, 0.0)
X0_TEST2 = (0.0, 0.0, 0.0, -2.0, 0.2, 0.2)
X_REF6 = np.array([0.0, 0.0, 0.0, -1.0, 0.0, 0.0])
#: indices of [W, P, Q, Z, phi, theta] in the 12-state vector
IDX6 = (2, 3, 4, 8, 9, 10)
#: plant (RK4) rate [Hz]; the controller / sensor rate is :data:`sim.control.controllers.CTRL_RATE`.  The
#: commands are held over each 20 ms control period, so RK4 at 5 ms integrates the smooth rigid body
#: well below anything reported: against 500 Hz, 40 Monte Carlo vehicles of the default campaign
#: kept every verdict and moved no metric by more than 1e-8 (m, deg) at 45 % of the cost (a test
#: checks 1e-6; at 150 Hz a threshold crossing moves by a control tick).  ``plant_rate_hz`` overrides it.
PLANT_RATE = 200.0

DEFAULTS = {
    "duration_s": 20.0,          # test 1 length [s]
    "ic_duration_s": 15.0,       # test 2 length [s]
    "stats_from_s": 5.0,         # Table 4.5 statistics from this time [s]
    "n_seeds": 8,                # noise realisations of the headline (consistent) loop
    "seed": 0,
    "ekf_variant": "consistent",  # consistent | thesis_literal | per_step (sim.estimation.ekf docstring)
    "ekf_model": "linear",       # linear (Algorithm 4.1) | nonlinear
    "estimate_bias": False,      # gyro-bias states in the EKF
    "compare_variants": True,    # also fly the other EKF readings (same noise as seed 0)
    "w_input": "ideal_z",        # ideal_z | baro | ideal (true W) ; see module docstring
    "height": "ideal",           # ideal (thesis) | estimator (HeightKF)
    "compare_height": True,      # also fly the baro-W and the height-estimator loops once
    "hp_tau_s": 0.005,
    "hp_method": "tustin",       # tustin | backward | zoh
    "motor_lag": False,          # thesis chain has no lag; true adds the ASSUMED tau
    "quantizer": True,
    "noise": "motors_on",
    "gyro_bias": True,           # sim's random-walk gyro bias (assumed density)
    "Q_lqr": list(Q_REALISTIC),
    "R_lqr": R_REALISTIC,
    "Qk": [5e-5, 5e-5],
    "settle_band": 0.02,         # Table 4.6 settling band (fraction of the change)
    "settle_hold_s": 1.0,        # a response counts as settled only with this much run left
    "perturb": {},               # scale factors of the FLOWN vehicle: mass, inertia, K_T, K_Q, tau
    "accel_bias_rw": 1e-3,       # HeightKF accelerometer-bias random walk [m/s^2/sqrt(s)] (assumed)
    "controller": "thesis_lqr",  # headline controller: thesis_lqr (eqs. 4.24-4.25) | lqi (integral action)
    "Qi_lqi": list(QI_LQI),      # LQI weights of the Z, phi, theta error integrals (see QI_LQI)
    "lqi_clamp_us": LQI_CLAMP_US,  # LQI anti-windup clamp [us]
    "accelerometer": "thesis",   # thesis (eq. 2.100, reads gravity) | specific_force (+ rotor drag)
    "rotor_drag_Ns_m": ROTOR_DRAG_NS_M,  # ASSUMED rotor drag of the specific_force model [N s/m]
    "plant_rate_hz": PLANT_RATE,  # RK4 rate of the rigid body [Hz] (a multiple of the 50 Hz control rate)
}


def merge_settings(settings) -> dict:
    """:data:`DEFAULTS` updated with ``settings`` (units in the comments of DEFAULTS).

    Parameters
    ----------
    settings : mapping or None
        Overrides of :data:`DEFAULTS` (``settings.realistic`` of bench.yaml); None: the defaults.

    Raises ValueError naming an unknown key or an invalid ``ekf_variant``, ``w_input`` or ``height``.
    """
    s = dict(DEFAULTS)
    for k, v in dict(settings or {}).items():
        if k not in DEFAULTS:
            raise ValueError(f"realistic: unknown setting '{k}' (known: {', '.join(DEFAULTS)})")
        s[k] = v
    if s["ekf_variant"] not in VARIANTS:
        raise ValueError(f"realistic: ekf_variant must be one of {VARIANTS}")
    if s["w_input"] not in ("ideal_z", "baro", "ideal", "estimator"):
        raise ValueError("realistic: w_input must be ideal_z, baro, ideal or estimator")
    if s["height"] not in ("ideal", "estimator"):
        raise ValueError("realistic: height must be ideal or estimator")
    if s["controller"] not in CONTROLLERS:
        raise ValueError(f"realistic: controller must be one of {CONTROLLERS}")
    if s["accelerometer"] not in ACCEL_MODELS:
        raise ValueError(f"realistic: accelerometer must be one of {ACCEL_MODELS}")
    if len(s["Qi_lqi"]) != 3 or min(float(q) for q in s["Qi_lqi"]) <= 0:
        raise ValueError("realistic: Qi_lqi must be three positive weights (Z, phi, theta integrals)")
    return s


# =========================================================================== design
# =========================================================================== sensors (sim.protocols.Sensor)
class TrueStateChannel:
    """Ideal channels from the true state: ``z_true`` = Z [m], ``w_true`` = W [m/s] (N,).

    The thesis feeds Z back ideal and (default ``w_input: ideal_z``) differentiates the noise-free Z;
    implements :class:`sim.protocols.Sensor`.
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "true_state"

    def reset(self, n: int | None = None) -> None:
        """Nothing to reset (no noise, no memory)."""

    def measure(self, t: float, x, rng=None) -> dict:
        """``{"z_true": x[:, 8], "w_true": x[:, 2]}`` of states ``x`` (N, 12) [m, m/s]."""
        return {"z_true": x[:, 8], "w_true": x[:, 2]}


class VerticalAccelChannel:
    """Vertical accelerometer channel a_z = d^2Z/dt^2 + noise, as a delta-velocity sensor.

    The thesis's accelerometer (eq. 2.100) has no CG acceleration, so it carries no information on
    the vertical acceleration; this channel is what a real IMU's z axis gives after rotation to NED
    and gravity removal: a_z,k = (dZ/dt(t_k) - dZ/dt(t_(k-1))) / T + b + sigma n_k, from the true state.
    Implements :class:`sim.protocols.Sensor` (entry ``accel_z``); it draws from its own streams.

    Parameters
    ----------
    sigma : (N,) float
        Noise per sample [m/s^2].
    seeds : sequence of N SeedSequence / int
        One independent stream per vehicle.
    dt : float
        Sample period [s].
    bias : float or (N,)
        Constant bias [m/s^2].
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "vertical_accel"

    def __init__(self, sigma, seeds: Sequence, dt: float, bias=0.0):
        self.sigma = np.asarray(sigma, float)
        self.seeds = list(seeds)
        self.dt = float(dt)
        self.bias = np.broadcast_to(np.asarray(bias, float), self.sigma.shape)
        self.reset()

    BLOCK = 512

    def reset(self, n: int | None = None) -> None:
        """Restart the noise streams from the seeds and forget the previous velocity."""
        if n is not None and int(n) != len(self.seeds):
            raise ValueError(f"accelerometer channel built for {len(self.seeds)} vehicles, asked for {n}")
        self.rngs = [np.random.default_rng(s) for s in self.seeds]
        self.zdot_prev = None
        self._buf = np.zeros((len(self.rngs), 0))
        self._k = 0

    def _noise(self) -> np.ndarray:
        if self._k >= self._buf.shape[1]:  # draw per vehicle in blocks: independent of N
            self._buf = np.array([r.standard_normal(self.BLOCK) for r in self.rngs]).reshape(len(self.rngs), -1)
            self._k = 0
        self._k += 1
        return self._buf[:, self._k - 1]

    @staticmethod
    def zdot(x) -> np.ndarray:
        """NED vertical velocity dZ/dt = (S' V)_z [m/s] of states (N, 12)."""
        U, V, W, ph, th = x[:, 0], x[:, 1], x[:, 2], x[:, 9], x[:, 10]
        return -np.sin(th) * U + np.sin(ph) * np.cos(th) * V + np.cos(ph) * np.cos(th) * W

    def sample(self, x) -> np.ndarray:
        """Vertical acceleration (N,) [m/s^2] of states ``x`` (N, 12) (zero change at the first call)."""
        zd = self.zdot(x)
        acc = np.zeros_like(zd) if self.zdot_prev is None else (zd - self.zdot_prev) / self.dt
        self.zdot_prev = zd
        return acc + self.bias + self.sigma * self._noise()

    def measure(self, t: float, x, rng=None) -> dict:
        """``{"accel_z": sample(x)}`` [m/s^2]; ``rng`` is ignored (own seeded streams)."""
        return {"accel_z": self.sample(x)}


# =========================================================================== estimator (sim.protocols.Estimator)
class RealisticEstimator:
    """The estimators of Figure 4.14, vectorised over N vehicles: X_hat = [W, P, Q, Z, phi, theta].

    phi, theta from the EKF of Algorithm 4.1, P, Q from the gyroscopes, W and Z from the source of each
    row. Every row may use its own EKF tuning and its own W and Z sources, so one batch can hold
    several variants. Implements :class:`sim.protocols.Estimator`; needs the measurements ``gyro``
    [rad/s], ``accel`` [m/s^2], ``baro_z`` [m], ``z_true`` [m], ``w_true`` [m/s]
    (:class:`TrueStateChannel`) and, when a row uses 'estimator', ``accel_z`` [m/s^2]
    (:class:`VerticalAccelChannel`).

    Parameters
    ----------
    dt : float
        Sample period [s].
    Qd, Rd : (N, 2) and (N, 4) arrays
        EKF covariances per row (see :func:`sim.estimation.ekf.attitude_tuning`).
    w_source : sequence of N str
        'ideal_z' (high-pass of the true Z), 'baro' (high-pass of the barometric Z),
        'ideal' (true W) or 'estimator' (HeightKF).
    z_source : sequence of N str
        'ideal' or 'estimator'.
    g : float
        Gravity [m/s^2].
    ekf_model : str
        'linear' (Algorithm 4.1) or 'nonlinear'.
    estimate_bias : bool
        Gyro-bias states in the EKF.
    hp_tau : float
        High-pass time constant [s].
    hp_method : str
        'tustin', 'backward' or 'zoh'.
    height_sigma_z, height_sigma_a : (N,) float
        HeightKF noise per sample [m, m/s^2].
    accel_bias_rw : float
        HeightKF bias random-walk density [m/s^2/sqrt(s)].
    full_rows : bool
        EKF with all four rows of Y (see :class:`sim.estimation.ekf.AttitudeEKF`).
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "realistic_estimator"

    def __init__(self, dt: float, Qd, Rd, *, w_source, z_source, g: float = 9.81, ekf_model: str = "linear",
                 estimate_bias: bool = False, hp_tau: float = 0.005, hp_method: str = "tustin",
                 height_sigma_z=None, height_sigma_a=None, accel_bias_rw: float = 1e-3, full_rows: bool = False):
        self.full_rows = bool(full_rows)
        self.dt = float(dt)
        self.Qd, self.Rd = np.atleast_2d(Qd), np.atleast_2d(Rd)
        self.n = self.Qd.shape[0]
        self.w_source = np.asarray(list(w_source))
        self.z_source = np.asarray(list(z_source))
        if self.w_source.shape != (self.n,) or self.z_source.shape != (self.n,):
            raise ValueError("w_source and z_source need one entry per vehicle")
        self.g, self.ekf_model, self.estimate_bias = float(g), ekf_model, bool(estimate_bias)
        self.hp_tau, self.hp_method = float(hp_tau), hp_method
        self.height_sigma_z, self.height_sigma_a = height_sigma_z, height_sigma_a
        self.accel_bias_rw = float(accel_bias_rw)
        self.reset(self.n)

    @property
    def needs_accel_z(self) -> bool:
        """True when a row uses the HeightKF (it then reads the ``accel_z`` measurement)."""
        return bool(np.any(self.w_source == "estimator") or np.any(self.z_source == "estimator"))

    def reset(self, n: int) -> None:
        """Fresh EKF, high-pass filters and HeightKF for ``n`` vehicles (must equal the rows)."""
        if int(n) != self.n:
            raise ValueError(f"estimator built for {self.n} vehicles, simulator asks for {n}")
        N = self.n
        self.ekf = AttitudeEKF(self.dt, self.Qd, self.Rd, n=N, g=self.g, model=self.ekf_model,
                               estimate_bias=self.estimate_bias, full_rows=self.full_rows)
        self.hp_true = HighPassVelocity(self.dt, self.hp_tau, n=N, method=self.hp_method)
        self.hp_baro = HighPassVelocity(self.dt, self.hp_tau, n=N, method=self.hp_method)
        self.kf = None
        if self.needs_accel_z:
            self.kf = HeightKF(self.dt, self.height_sigma_z, self.height_sigma_a, n=N,
                               bias_rw=self.accel_bias_rw)
        self._m = {k: self.w_source == k for k in ("ideal_z", "baro", "ideal", "estimator")}
        self._zm = self.z_source == "estimator"

    def update(self, t: float, measurements: dict, command=None) -> np.ndarray:
        """X_hat (N, 6) = [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad]; ``command`` unused."""
        meas = measurements
        gyro, accel = meas["gyro"], meas["accel"]
        att = self.ekf.step(gyro, accel)
        w_true_z = self.hp_true.step(meas["z_true"])
        w_baro = self.hp_baro.step(meas["baro_z"])
        W = np.where(self._m["ideal_z"], w_true_z, 0.0)
        W = np.where(self._m["baro"], w_baro, W)
        W = np.where(self._m["ideal"], meas["w_true"], W)
        Z = meas["z_true"]
        if self.kf is not None:
            zk, wk = self.kf.step(meas["baro_z"], meas["accel_z"])
            W = np.where(self._m["estimator"], wk, W)
            Z = np.where(self._zm, zk, Z)
        return np.column_stack([W, gyro[:, 0], gyro[:, 1], Z, att[:, 0], att[:, 1]])


# =========================================================================== composition
class ClosedLoop:
    """Sensors -> estimator -> controller: the callable ``controller(t, meas, x)`` of the simulator.

    At every control step the extra ``sensors`` are measured from the true state ``x`` (N, 12) and
    merged into the simulator's measurements, the ``estimator`` returns X_hat (N, 6) and the
    ``controller`` the PWM (N, n_rotors) [us] for the reference. Only the sensors see the true state.

    Parameters
    ----------
    estimator : sim.protocols.Estimator
    controller : sim.protocols.Controller
    sensors : sequence of sim.protocols.Sensor
        Channels computed from the true state (e.g. :class:`TrueStateChannel`).
    x_ref : (6,) array_like or callable t -> (6,)
        Reference [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad].

    Attributes
    ----------
    log : dict
        After a run: ``t`` (K,) [s], ``phi``, ``theta`` [rad], ``W`` [m/s], ``Z`` [m] (N, K) estimates
        used, ``pwm`` (N, K, n_rotors) [us] (see :meth:`history`).
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "closed_loop"

    def __init__(self, estimator: Estimator, controller: Controller, sensors: Sequence[Sensor] = (), x_ref=X_REF6):
        for part, proto, what in ((estimator, Estimator, "estimator"), (controller, Controller, "controller"),
                                  *((s, Sensor, "sensor") for s in sensors)):
            if not isinstance(part, proto):
                raise TypeError(f"ClosedLoop: {what} {type(part).__name__} lacks the methods of "
                                f"sim.protocols.{proto.__name__} (reset, {'measure' if proto is Sensor else 'update'})")
        self.estimator, self.controller = estimator, controller
        self.sensors = list(sensors)
        self.x_ref = x_ref if callable(x_ref) else np.asarray(x_ref, float)
        self.n = getattr(estimator, "n", None)
        self.log = {k: [] for k in ("t", "phi", "theta", "W", "Z", "pwm")}
        self._last = None

    def reference(self, t: float) -> np.ndarray:
        """Reference at ``t`` (6,) [m/s, rad/s, rad/s, m, rad, rad]."""
        return np.asarray(self.x_ref(t), float) if callable(self.x_ref) else self.x_ref

    def reset(self, n: int) -> None:
        """Reset every part for a run of ``n`` vehicles and clear the log."""
        self.n = int(n)
        for s in self.sensors:
            s.reset(n)
        self.estimator.reset(n)
        self.controller.reset(n)
        self.log = {k: [] for k in ("t", "phi", "theta", "W", "Z", "pwm")}
        self._last = None
        self._history = None

    def __call__(self, t, meas, x):
        m = dict(meas)
        for s in self.sensors:
            m.update(s.measure(t, x))
        X = np.asarray(self.estimator.update(t, m, self._last), float)
        pwm = self.controller.update(t, X, self.reference(t))
        self._last = pwm
        lg = self.log
        lg["t"].append(t)
        lg["phi"].append(X[:, 4].copy())
        lg["theta"].append(X[:, 5].copy())
        lg["W"].append(X[:, 0].copy())
        lg["Z"].append(X[:, 3].copy())
        lg["pwm"].append(pwm)
        return pwm

    def set_history(self, hist: dict) -> None:
        """Store the history of a run flown outside :meth:`__call__` (the compiled loop), as arrays."""
        self._history = dict(hist)

    def history(self) -> dict:
        """The log as arrays: ``t`` (K,) [s], ``phi``, ``theta``, ``W``, ``Z`` (N, K), ``pwm`` (N, K, 4)."""
        if getattr(self, "_history", None) is not None:
            return dict(self._history)
        n = self.n or 0
        out = {"t": np.asarray(self.log["t"], float)}
        for k in ("phi", "theta", "W", "Z"):
            out[k] = np.stack(self.log[k], axis=1) if self.log[k] else np.zeros((n, 0))
        out["pwm"] = np.stack(self.log["pwm"], axis=1) if self.log["pwm"] else np.zeros((n, 0, 0))
        return out


class EstimatedStateController(ClosedLoop):
    """The 50 Hz LQR fed by the estimators of Figure 4.14: the thesis's :class:`ClosedLoop`.

    :class:`TrueStateChannel` (+ :class:`VerticalAccelChannel` when a row uses the HeightKF) ->
    :class:`RealisticEstimator` -> :class:`sim.control.controllers.StateFeedbackLQR`.

    Parameters
    ----------
    K : (4, 6)
        Discrete LQR gain [us per state unit].
    u0 : (4,)
        Trim PWM [us] (of the design vehicle).
    dt : float
        Controller / sensor period [s].
    Qd, Rd, w_source, z_source, g, ekf_model, estimate_bias, hp_method, accel_bias_rw, full_rows
        As in :class:`RealisticEstimator` (g [m/s^2], accel_bias_rw [m/s^2/sqrt(s)]).
    hp_tau : float
        High-pass time constant [s].
    height_sigma_z, height_sigma_a : (N,) float
        HeightKF noise per sample [m, m/s^2]; ``height_sigma_a`` is also the noise of the
        vertical-accelerometer channel.
    accel_seeds : sequence of N seeds
        Streams of the vertical-accelerometer channel (only used when a row has 'estimator').
    x_ref : (6,)
        Reference [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad].
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "closed_loop"

    def __init__(self, K, u0, dt: float, Qd, Rd, *, w_source, z_source, g: float = 9.81,
                 ekf_model: str = "linear", estimate_bias: bool = False, hp_tau: float = 0.005,
                 hp_method: str = "tustin", height_sigma_z=None, height_sigma_a=None, accel_seeds=None,
                 accel_bias_rw: float = 1e-3, x_ref=X_REF6, full_rows: bool = False):
        est = RealisticEstimator(dt, Qd, Rd, w_source=w_source, z_source=z_source, g=g, ekf_model=ekf_model,
                                 estimate_bias=estimate_bias, hp_tau=hp_tau, hp_method=hp_method,
                                 height_sigma_z=height_sigma_z, height_sigma_a=height_sigma_a,
                                 accel_bias_rw=accel_bias_rw, full_rows=full_rows)
        sensors = [TrueStateChannel()]
        if est.needs_accel_z:
            sensors.append(VerticalAccelChannel(height_sigma_a, accel_seeds, dt))
        super().__init__(est, StateFeedbackLQR(K, u0), sensors, x_ref=x_ref)
        self.reset(est.n)


# =========================================================================== runs
def perturb_vehicle(vehicle: Vehicle, perturb) -> Vehicle:
    """Copy of ``vehicle`` with scale factors applied (``{"inertia": 3, "tau": 10, ...}``).

    Parameters
    ----------
    vehicle : Vehicle
    perturb : mapping
        Dimensionless factors; keys mass, inertia (scalar or 3 factors), K_T, K_Q, tau, gyro_noise,
        accel_noise, baro_noise (factors on the noise powers of every set).

    Returns
    -------
    Vehicle
        The changed copy (``vehicle`` itself when ``perturb`` is empty).
    """
    perturb = dict(perturb or {})
    ch = {}
    known = {"mass", "inertia", "K_T", "K_Q", "tau", "gyro_noise", "accel_noise", "baro_noise"}
    bad = set(perturb) - known
    if bad:
        raise ValueError(f"perturb: unknown key(s) {sorted(bad)} (known: {sorted(known)})")
    for k in ("mass", "K_T", "K_Q", "tau"):
        if k in perturb:
            ch[k] = getattr(vehicle, k) * float(perturb[k])
    if "inertia" in perturb:
        ch["inertia"] = vehicle.inertia * np.broadcast_to(np.asarray(perturb["inertia"], float), (3,))
    noise_keys = {"gyro_noise": "gyro", "accel_noise": "accel", "baro_noise": "baro"}
    if any(k in perturb for k in noise_keys):
        psd = {s: dict(v) for s, v in vehicle.noise_psd.items()}
        for k, sensor in noise_keys.items():
            if k in perturb:
                for s in psd:
                    psd[s][sensor] = np.asarray(psd[s][sensor]) * float(perturb[k])
        ch["noise_psd"] = psd
    return vehicle.replace(**ch) if ch else vehicle


def x0_12(x6) -> np.ndarray:
    """12-state vector (SI) from [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad]; others 0.

    Parameters
    ----------
    x6 : (6,) array_like
        [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad].
    """
    x = np.zeros(12)
    x[list(IDX6)] = np.asarray(x6, float)
    return x


def noise_sigmas(vehicle: Vehicle, noise: str, z: float = -1.0) -> tuple[float, float]:
    """HeightKF sigmas per sample from the params' noise set ``noise`` at height ``z`` [m].

    sigma = sqrt(PSD * sample rate); the barometer's pressure sigma [Pa] is turned into a height
    sigma with the slope dp/dZ of the standard atmosphere at ``z``.

    Parameters
    ----------
    vehicle : Vehicle
        Source of the noise powers, sample rate and sea-level pressure.
    noise : str
        Noise set of ``vehicle.noise_psd`` (e.g. 'motors_on').
    z : float
        Height Z (NED, negative up) where the slope dp/dZ is taken [m].

    Returns
    -------
    (float, float)
        Barometric height sigma [m], vertical accelerometer sigma [m/s^2].
    """
    fs = vehicle.sample_rate
    psd = vehicle.noise_psd[noise]
    sig_p = math.sqrt(float(psd["baro"]) * fs)
    p0 = vehicle.sea_level_pressure
    dpdz = float((barometric_pressure(z + 0.5, p0) - barometric_pressure(z - 0.5, p0)))
    return sig_p / abs(dpdz), math.sqrt(float(np.asarray(psd["accel"])[2]) * fs)


def _initial_speeds(vehicles: Sequence[Vehicle], u0, motors: MotorOptions, design_vehicle: Vehicle):
    """Rotor speeds at t = 0 [rad/s] (N, n_rotors): each vehicle's hover trim, but for a vehicle with
    per-rotor K_T / K_Q factors or rotors moved from the design vehicle's positions, the speeds of the
    design trim PWM ``u0`` [us] through its own motor chain (its rotors' torque-to-thrust ratios or lever
    arms differ, so a layout without independent yaw has no level trim); None when no vehicle is such
    (the simulator's default, the trim)."""
    def scaled(v):
        return (v.rotor_thrust_scale is not None or v.rotor_torque_scale is not None
                or not np.array_equal(v.rotor_positions, design_vehicle.rotor_positions))

    if not any(per_vehicle(vehicles, scaled)):
        return None
    static = MotorOptions(saturation=motors.saturation, dead_zone=motors.dead_zone, quantizer=motors.quantizer, lag=False)
    return np.array(per_vehicle(vehicles, lambda v: motor_command(np.asarray(u0, float), v, static) if scaled(v)
                                else hover_trim(v).omega))


def run_loops(vehicles: Sequence[Vehicle], design: dict, x0_6, duration: float, seeds: Sequence,
              rows: Sequence[dict], settings: dict, design_vehicle: Vehicle | None = None,
              full_rows: bool = False, *, estimator=None, controller=None, sensors=None,
              keep_meas: bool = True, threads: int | None = None, engine: str = "auto"):
    """Fly N realistic closed loops in one batch.

    Parameters
    ----------
    vehicles : sequence of N Vehicle
        The flown vehicles (noise powers of the sensors from each).
    design : dict
        From :func:`sim.control.controllers.design_realistic` (``K`` [us per state unit], ``u0`` [us]), computed on the design
        vehicle.
    x0_6 : (6,) or (N, 6)
        Initial [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad].
    duration : float
        Run length [s].
    seeds : sequence of N SeedSequence
        Sensor seeds (vehicle i equals a single run with seeds[i]).
    rows : sequence of N dict
        Per row: ``variant`` (EKF reading), ``w`` (W source), ``z`` (Z source), used by the default
        estimator; optional ``accel`` ('thesis' or 'specific_force', default ``settings.accelerometer``):
        a 'specific_force' row is flown with the rotor drag ``settings.rotor_drag_Ns_m`` in body x/y
        (:func:`sim.plant.sensors.with_rotor_drag`) and its accelerometer reads the specific force.
    settings : dict
        Merged settings (:func:`merge_settings`).
    design_vehicle : Vehicle, optional
        Source of the EKF/HeightKF tuning (default ``vehicles[0]``): the estimator is designed on
        the nominal parameters like the controller.
    full_rows : bool
        EKF with the gyro rows of Y carried (as printed in Algorithm 4.1); same estimates.
    estimator : sim.protocols.Estimator, optional
        Replaces the default :class:`RealisticEstimator` built from ``rows`` and ``settings``.
    controller : sim.protocols.Controller, optional
        Replaces the default :class:`sim.control.controllers.StateFeedbackLQR` with ``design``'s K and u0.
    sensors : sequence of sim.protocols.Sensor, optional
        Channels from the true state (default :class:`TrueStateChannel`, plus
        :class:`VerticalAccelChannel` when the estimator uses the HeightKF or is a user's one).
    keep_meas : bool
        Keep the sensor samples in ``SimResult.meas`` (False saves memory in large compiled batches).
    threads : int, optional
        Threads of the compiled loop (:mod:`sim.analysis.fastloop`; default ``$ALIV3_THREADS`` or 1).
    engine : {'auto', 'numba', 'numpy'}
        'numpy' flies the event loop of :mod:`sim.plant.simulate` on numpy rows; 'auto' the compiled
        closed loop when numba is there and the loop is one it knows.

    Returns
    -------
    (SimResult, dict)
        The simulation and the loop's estimate history (:meth:`ClosedLoop.history`).
    """
    N = len(vehicles)
    dv = design_vehicle or vehicles[0]
    accel = [r.get("accel", settings.get("accelerometer", "thesis")) for r in rows] if rows else \
        [settings.get("accelerometer", "thesis")] * N
    if len(accel) != N:
        raise ValueError(f"need one row per vehicle ({N}), got {len(accel)}")
    k_d = float(settings.get("rotor_drag_Ns_m", ROTOR_DRAG_NS_M))
    vehicles = [with_rotor_drag(v, k_d) if a == "specific_force" else v for v, a in zip(vehicles, accel)]
    dt = 1.0 / CTRL_RATE
    sz, sa = noise_sigmas(dv, settings["noise"])
    ss = [s if isinstance(s, np.random.SeedSequence) else np.random.SeedSequence(s) for s in seeds]
    if estimator is None:
        tunings = {v: attitude_tuning(dv, v, Qk=settings["Qk"], dt=dt, noise=settings["noise"]) for v in VARIANTS}
        estimator = RealisticEstimator(
            dt, np.array([tunings[r["variant"]].Qd for r in rows]), np.array([tunings[r["variant"]].Rd for r in rows]),
            w_source=[r["w"] for r in rows], z_source=[r["z"] for r in rows], g=dv.gravity,
            ekf_model=settings["ekf_model"], estimate_bias=settings["estimate_bias"], hp_tau=settings["hp_tau_s"],
            hp_method=settings["hp_method"], height_sigma_z=np.full(N, sz), height_sigma_a=np.full(N, sa),
            accel_bias_rw=settings["accel_bias_rw"], full_rows=full_rows)
        with_accel = estimator.needs_accel_z
    else:
        with_accel = True
    if controller is None:
        controller = StateFeedbackLQR(design["K"], design["u0"])
    if sensors is None:
        sensors = [TrueStateChannel()]
        if with_accel:
            accel_seeds = [np.random.SeedSequence(s.entropy, spawn_key=tuple(s.spawn_key) + (7919,)) for s in ss]
            sensors.append(VerticalAccelChannel(np.full(N, sa), accel_seeds, dt))
    loop = ClosedLoop(estimator, controller, sensors)
    motors = MotorOptions(saturation=True, dead_zone=True, quantizer=bool(settings["quantizer"]),
                          lag=bool(settings["motor_lag"]))
    am = accel[0] if len(set(accel)) == 1 else tuple(accel)
    sens = SensorOptions(noise=settings["noise"], gyro_bias=bool(settings["gyro_bias"]), accel_model=am)
    x0 = np.atleast_2d(np.asarray(x0_6, float))
    X0 = np.array([x0_12(r) for r in x0])
    from sim.analysis.fastloop import simulate_batch as fly_batch   # imports this module

    with np.errstate(all="ignore"):
        sim = fly_batch(list(vehicles), X0, duration, loop, plant_rate=float(settings.get("plant_rate_hz", PLANT_RATE)),
                        control_rate=CTRL_RATE, sensor_rate=CTRL_RATE, motors=motors, sensors=sens, seed=ss,
                        record_rate=CTRL_RATE, omega0=_initial_speeds(vehicles, design["u0"], motors, dv),
                        keep_meas=keep_meas, threads=threads, engine=engine)
    return sim, loop.history()
