"""Realistic closed loop with estimation feedback (thesis 4.3.2, Figures 4.14-4.16, Tables 4.5-4.6).

The discrete 6-state LQR (eqs. 4.24-4.25, ``lqrd`` at 50 Hz) flies the nonlinear model with the
motors-on sensor noise of params.yaml and the PWM quantiser; it is fed
X = [W, P, Q, Z, phi, theta] with

- phi, theta from the EKF of Algorithm 4.1 (:class:`sim.estimation.AttitudeEKF`),
- P, Q straight from the gyroscopes,
- W from the high-pass filter s / (0.005 s + 1) (4.2.3),
- Z ideal (thesis) or from :class:`sim.estimation.HeightKF` (option ``height: estimator``).

Two tests (4.3.2): from rest at Z = -1 m, and from X0 = [0, 0, 0, -2, 0.2, 0.2].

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

from sim.control import lqr, lqrd
from sim.estimation import VARIANTS, AttitudeEKF, HeightKF, HighPassVelocity, attitude_tuning
from sim.linearize import linearize, reduce_to_6
from sim.model import MotorOptions, hover_trim
from sim.params import Vehicle, load_params
from sim.sensors import SensorOptions, barometric_pressure
from sim.simulate import simulate_batch

__all__ = ["DEFAULTS", "Q_REALISTIC", "R_REALISTIC", "TABLE_4_5", "TABLE_4_6", "X0_TEST1", "X0_TEST2",
           "design_realistic", "EstimatedStateController", "VerticalAccelChannel", "run_loops",
           "hover_metrics", "ic_metrics", "noisy_step_metrics", "perturb_vehicle", "realistic_stage",
           "merge_settings"]

#: eq. 4.24-4.25
Q_REALISTIC = (1.0, 100.0, 100.0, 400.0, 250.0, 250.0)
R_REALISTIC = 0.01
#: Table 4.5 (test 1, attitude error with estimation feedback) and the max errors of the text
TABLE_4_5 = {"phi": {"mse_deg2": 0.2983, "std_deg": 0.5386, "mean_deg": -0.0917, "max_err_deg": 1.43},
             "theta": {"mse_deg2": 0.1781, "std_deg": 0.4006, "mean_deg": 0.1330, "max_err_deg": 1.25}}
#: Table 4.6 (test 2): rise (0 -> 90 %) and settling (2 %) times [s]; None = "-" (not measurable)
TABLE_4_6 = {"Z": {"rise_s": 3.5, "settle_s": 5.00}, "phi": {"rise_s": 4.96, "settle_s": None},
             "theta": {"rise_s": 6.88, "settle_s": None}}
#: 6-state vectors [W, P, Q, Z, phi, theta] of the two tests and the reference
X0_TEST1 = (0.0, 0.0, 0.0, -1.0, 0.0, 0.0)
X0_TEST2 = (0.0, 0.0, 0.0, -2.0, 0.2, 0.2)
X_REF6 = np.array([0.0, 0.0, 0.0, -1.0, 0.0, 0.0])
IDX6 = (2, 3, 4, 8, 9, 10)
CTRL_RATE = 50.0
PLANT_RATE = 500.0
#: divergence: |phi| or |theta| above this [deg], or a non-finite state
DIVERGED_DEG = 60.0

DEFAULTS = {
    "duration_s": 20.0,          # test 1 length [s]
    "ic_duration_s": 15.0,       # test 2 length [s]
    "stats_from_s": 5.0,         # Table 4.5 statistics from this time [s]
    "n_seeds": 8,                # noise realisations of the headline (consistent) loop
    "seed": 0,
    "ekf_variant": "consistent",  # consistent | thesis_literal | per_step (sim.estimation docstring)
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
}


def merge_settings(settings) -> dict:
    """DEFAULTS updated with ``settings`` (unknown keys raise ValueError naming them)."""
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
    return s


# =========================================================================== design
def design_realistic(vehicle: Vehicle, Q=Q_REALISTIC, R=R_REALISTIC, Ts: float = 1.0 / CTRL_RATE) -> dict:
    """Trim and the 6-state LQR of eqs. 4.24-4.25 (``lqrd`` at ``Ts``, and the continuous one).

    Returns
    -------
    dict
        ``K`` (4, 6) discrete gain [us per state unit], ``u0`` (4,) trim PWM [us],
        ``poles_discrete``, ``poles_continuous`` (complex arrays), ``K_continuous``, ``Q``, ``R``, ``Ts``.
    """
    trim = hover_trim(vehicle)
    lin6 = reduce_to_6(linearize(vehicle))
    Qm = np.diag(np.asarray(Q, float))
    Rm = np.eye(4) * float(R) if np.ndim(R) == 0 else np.diag(np.asarray(R, float))
    d = lqrd(lin6.A, lin6.B, Qm, Rm, Ts)
    c = lqr(lin6.A, lin6.B, Qm, Rm)
    return {"K": d.K, "u0": trim.pwm, "poles_discrete": d.poles, "poles_continuous": c.poles,
            "K_continuous": c.K, "Q": np.diag(Qm).tolist(), "R": np.diag(Rm).tolist(), "Ts": Ts,
            "A6": lin6.A, "B6": lin6.B}


# =========================================================================== controller
class VerticalAccelChannel:
    """Vertical accelerometer channel a_z = d^2Z/dt^2 + noise, as a delta-velocity sensor.

    The thesis's accelerometer (eq. 2.100) has no CG acceleration, so it carries no information on
    the vertical acceleration; this channel is what a real IMU's z axis gives after rotation to NED
    and gravity removal: a_z,k = (dZ/dt(t_k) - dZ/dt(t_(k-1))) / T + b + sigma n_k, from the true state.

    Parameters
    ----------
    sigma : (N,) float
        Noise per sample [m/s^2].
    seeds : sequence of N SeedSequence / int
        One independent stream per vehicle.
    dt : float
    bias : float or (N,)
        Constant bias [m/s^2].
    """

    def __init__(self, sigma, seeds: Sequence, dt: float, bias=0.0):
        self.sigma = np.asarray(sigma, float)
        self.seeds = list(seeds)
        self.dt = float(dt)
        self.bias = np.broadcast_to(np.asarray(bias, float), self.sigma.shape)
        self.reset()

    BLOCK = 512

    def reset(self):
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
        zd = self.zdot(x)
        acc = np.zeros_like(zd) if self.zdot_prev is None else (zd - self.zdot_prev) / self.dt
        self.zdot_prev = zd
        return acc + self.bias + self.sigma * self._noise()


class EstimatedStateController:
    """The 50 Hz LQR fed by estimators (Figure 4.14), vectorised over N vehicles.

    u = u0 - K (X_hat - X_ref), X_hat = [W_hat, P_gyro, Q_gyro, Z_hat, phi_hat, theta_hat].
    Every row may use its own EKF tuning and its own W and Z sources, so one batch can hold
    several variants.

    Parameters
    ----------
    K : (4, 6)
        Discrete LQR gain [us per state unit].
    u0 : (4,)
        Trim PWM [us] (of the DESIGN vehicle).
    dt : float
        Controller / sensor period [s].
    Qd : (N, 2), Rd : (N, 4)
        EKF covariances per row (see :func:`sim.estimation.attitude_tuning`).
    w_source : sequence of N str
        'ideal_z' (high-pass of the true Z), 'baro' (high-pass of the barometric Z),
        'ideal' (true W) or 'estimator' (HeightKF).
    z_source : sequence of N str
        'ideal' or 'estimator'.
    g : float
    ekf_model : str
    estimate_bias : bool
    hp_tau, hp_method : high-pass filter settings
    height_sigma_z, height_sigma_a : (N,) HeightKF noise per sample [m, m/s^2]
    accel_seeds : sequence of N seeds for the vertical-accelerometer channel (only used when a row
        has 'estimator')
    accel_bias_rw : float
        HeightKF bias random-walk density [m/s^2/sqrt(s)].
    x_ref : (6,)
        Reference [W, P, Q, Z, phi, theta].
    full_rows : bool
        EKF with all four rows of Y (see :class:`sim.estimation.AttitudeEKF`).

    Attributes
    ----------
    log : dict
        After a run: ``t`` (K,), ``phi``, ``theta``, ``W``, ``Z`` (N, K) estimates used, ``pwm`` (N, K, 4).
    """

    def __init__(self, K, u0, dt: float, Qd, Rd, *, w_source, z_source, g: float = 9.81,
                 ekf_model: str = "linear", estimate_bias: bool = False, hp_tau: float = 0.005,
                 hp_method: str = "tustin", height_sigma_z=None, height_sigma_a=None, accel_seeds=None,
                 accel_bias_rw: float = 1e-3, x_ref=X_REF6, full_rows: bool = False):
        self.full_rows = bool(full_rows)
        self.K = np.asarray(K, float)
        self.u0 = np.asarray(u0, float)
        self.dt = float(dt)
        self.Qd, self.Rd = np.atleast_2d(Qd), np.atleast_2d(Rd)
        self.n = self.Qd.shape[0]
        self.w_source = np.asarray(list(w_source))
        self.z_source = np.asarray(list(z_source))
        if self.w_source.shape != (self.n,) or self.z_source.shape != (self.n,):
            raise ValueError("w_source and z_source need one entry per vehicle")
        self.g, self.ekf_model, self.estimate_bias = float(g), ekf_model, bool(estimate_bias)
        self.hp_tau, self.hp_method = float(hp_tau), hp_method
        self.x_ref = np.asarray(x_ref, float)
        self.use_kf = bool(np.any(self.w_source == "estimator") or np.any(self.z_source == "estimator"))
        self.height_sigma_z, self.height_sigma_a = height_sigma_z, height_sigma_a
        self.accel_seeds, self.accel_bias_rw = accel_seeds, float(accel_bias_rw)
        self.reset(self.n)

    def reset(self, n: int) -> None:
        if int(n) != self.n:
            raise ValueError(f"controller built for {self.n} vehicles, simulator asks for {n}")
        N = self.n
        self.ekf = AttitudeEKF(self.dt, self.Qd, self.Rd, n=N, g=self.g, model=self.ekf_model,
                               estimate_bias=self.estimate_bias, full_rows=self.full_rows)
        self.hp_true = HighPassVelocity(self.dt, self.hp_tau, n=N, method=self.hp_method)
        self.hp_baro = HighPassVelocity(self.dt, self.hp_tau, n=N, method=self.hp_method)
        self.kf = None
        if self.use_kf:
            self.kf = HeightKF(self.dt, self.height_sigma_z, self.height_sigma_a, n=N,
                               bias_rw=self.accel_bias_rw)
            self.accel_z = VerticalAccelChannel(self.height_sigma_a, self.accel_seeds, self.dt)
        self._m = {k: self.w_source == k for k in ("ideal_z", "baro", "ideal", "estimator")}
        self._zm = self.z_source == "estimator"
        self.log = {k: [] for k in ("t", "phi", "theta", "W", "Z", "pwm")}

    def __call__(self, t, meas, x):
        gyro, accel = meas["gyro"], meas["accel"]
        att = self.ekf.step(gyro, accel)
        w_true_z = self.hp_true.step(x[:, 8])
        w_baro = self.hp_baro.step(meas["baro_z"])
        W = np.where(self._m["ideal_z"], w_true_z, 0.0)
        W = np.where(self._m["baro"], w_baro, W)
        W = np.where(self._m["ideal"], x[:, 2], W)
        Z = x[:, 8]
        if self.kf is not None:
            az = self.accel_z.sample(x)
            zk, wk = self.kf.step(meas["baro_z"], az)
            W = np.where(self._m["estimator"], wk, W)
            Z = np.where(self._zm, zk, Z)
        X = np.column_stack([W, gyro[:, 0], gyro[:, 1], Z, att[:, 0], att[:, 1]])
        e = X - self.x_ref
        e = np.where(np.isfinite(e), e, 0.0)
        pwm = self.u0 - e @ self.K.T
        lg = self.log
        lg["t"].append(t)
        lg["phi"].append(att[:, 0].copy())
        lg["theta"].append(att[:, 1].copy())
        lg["W"].append(W)
        lg["Z"].append(Z)
        lg["pwm"].append(pwm)
        return pwm

    def history(self) -> dict:
        """The log as arrays: ``t`` (K,), others (N, K) / (N, K, 4)."""
        out = {"t": np.asarray(self.log["t"], float)}
        for k in ("phi", "theta", "W", "Z"):
            out[k] = np.stack(self.log[k], axis=1) if self.log[k] else np.zeros((self.n, 0))
        out["pwm"] = np.stack(self.log["pwm"], axis=1) if self.log["pwm"] else np.zeros((self.n, 0, 4))
        return out


# =========================================================================== runs
def perturb_vehicle(vehicle: Vehicle, perturb) -> Vehicle:
    """Copy of ``vehicle`` with scale factors applied (``{"inertia": 3, "tau": 10, ...}``).

    Keys: mass, inertia, K_T, K_Q, tau, gyro_noise, accel_noise, baro_noise (factors on the
    noise powers of every set).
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


def _x0_12(x6) -> np.ndarray:
    x = np.zeros(12)
    x[list(IDX6)] = np.asarray(x6, float)
    return x


def _noise_sigmas(vehicle: Vehicle, noise: str, z: float = -1.0):
    """HeightKF sigmas per sample from the params: barometric height [m], vertical accel [m/s^2]."""
    fs = vehicle.sample_rate
    psd = vehicle.noise_psd[noise]
    sig_p = math.sqrt(float(psd["baro"]) * fs)
    p0 = vehicle.sea_level_pressure
    dpdz = float((barometric_pressure(z + 0.5, p0) - barometric_pressure(z - 0.5, p0)))
    return sig_p / abs(dpdz), math.sqrt(float(np.asarray(psd["accel"])[2]) * fs)


def run_loops(vehicles: Sequence[Vehicle], design: dict, x0_6, duration: float, seeds: Sequence,
              rows: Sequence[dict], settings: dict, design_vehicle: Vehicle | None = None,
              full_rows: bool = False):
    """Fly N realistic closed loops in one batch.

    Parameters
    ----------
    vehicles : sequence of N Vehicle
        The flown vehicles (noise powers of the sensors from each).
    design : dict
        From :func:`design_realistic` (K, u0), computed on the DESIGN vehicle.
    x0_6 : (6,) or (N, 6)
        Initial [W, P, Q, Z, phi, theta].
    duration : float [s]
    seeds : sequence of N SeedSequence
        Sensor seeds (vehicle i equals a single run with seeds[i]).
    rows : sequence of N dict
        Per row: ``variant`` (EKF reading), ``w`` (W source), ``z`` (Z source).
    settings : dict
        Merged settings (:func:`merge_settings`).
    design_vehicle : Vehicle, optional
        Source of the EKF/HeightKF tuning (default ``vehicles[0]``): the estimator is designed on
        the nominal parameters like the controller.
    full_rows : bool
        EKF with the gyro rows of Y carried (as printed in Algorithm 4.1); same estimates.

    Returns
    -------
    (SimResult, dict)
        The simulation and the controller's estimate history.
    """
    N = len(vehicles)
    dv = design_vehicle or vehicles[0]
    dt = 1.0 / CTRL_RATE
    tunings = {v: attitude_tuning(dv, v, Qk=settings["Qk"], dt=dt, noise=settings["noise"]) for v in VARIANTS}
    Qd = np.array([tunings[r["variant"]].Qd for r in rows])
    Rd = np.array([tunings[r["variant"]].Rd for r in rows])
    sz, sa = _noise_sigmas(dv, settings["noise"])
    ss = [s if isinstance(s, np.random.SeedSequence) else np.random.SeedSequence(s) for s in seeds]
    accel_seeds = [np.random.SeedSequence(s.entropy, spawn_key=tuple(s.spawn_key) + (7919,)) for s in ss]
    ctrl = EstimatedStateController(
        design["K"], design["u0"], dt, Qd, Rd, w_source=[r["w"] for r in rows],
        z_source=[r["z"] for r in rows], g=dv.gravity, ekf_model=settings["ekf_model"],
        estimate_bias=settings["estimate_bias"], hp_tau=settings["hp_tau_s"], hp_method=settings["hp_method"],
        height_sigma_z=np.full(N, sz), height_sigma_a=np.full(N, sa), accel_seeds=accel_seeds,
        accel_bias_rw=settings["accel_bias_rw"], full_rows=full_rows)
    motors = MotorOptions(saturation=True, dead_zone=True, quantizer=bool(settings["quantizer"]),
                          lag=bool(settings["motor_lag"]))
    sens = SensorOptions(noise=settings["noise"], gyro_bias=bool(settings["gyro_bias"]))
    x0 = np.atleast_2d(np.asarray(x0_6, float))
    X0 = np.array([_x0_12(r) for r in x0])
    with np.errstate(all="ignore"):
        sim = simulate_batch(list(vehicles), X0, duration, ctrl, plant_rate=PLANT_RATE, control_rate=CTRL_RATE,
                             sensor_rate=CTRL_RATE, motors=motors, sensors=sens, seed=ss,
                             record_rate=CTRL_RATE)
    return sim, ctrl.history()


# =========================================================================== metrics
def noisy_step_metrics(t, y, y0: float, y_final: float | None = None, band: float = 0.02,
                       hold_s: float = 1.0, final_window_s: float = 2.0) -> dict:
    """Rise (0 -> 90 %) and settling (within ``band`` of the change) times of a noisy response.

    The thesis's definitions (4.3.1): rise = time to reach 90 % of the final value, settling = time
    to stay within 2 % of the final value. The final value of a noisy run is the mean over its last
    ``final_window_s`` (unless ``y_final`` is given); the change is y_final - y0. Settling = the time
    after which |y - y_final| stays <= band |y_final - y0| to the end of the record; None if the last
    excursion leaves less than ``hold_s`` of record (not settled, the thesis's "-").

    Returns
    -------
    dict
        ``rise_s``, ``settle_s`` [s] (None when not reached), ``overshoot_pct`` [%], ``final``.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    if y_final is None:
        sel = t >= t[-1] - final_window_s
        y_final = float(np.mean(y[sel]))
    d = y_final - y0
    if not (np.all(np.isfinite(y)) and math.isfinite(d)) or d == 0:
        return {"rise_s": None, "settle_s": None, "overshoot_pct": None, "final": _f(y_final)}
    s = (y - y0) / d
    hit = np.flatnonzero(s >= 0.9)
    rise = float(t[hit[0]] - t[0]) if hit.size else None
    out = np.flatnonzero(np.abs(y - y_final) > band * abs(d))
    if out.size == 0:
        settle = 0.0
    else:
        last = out[-1]
        settle = float(t[last + 1] - t[0]) if last + 1 < t.size and t[-1] - t[last + 1] >= hold_s else None
    return {"rise_s": rise, "settle_s": settle, "overshoot_pct": float(max(0.0, (s.max() - 1.0) * 100.0)),
            "final": float(y_final)}


def _diverged(x) -> np.ndarray:
    """(N,) True when a state is non-finite or |phi|, |theta| exceeds DIVERGED_DEG."""
    bad = ~np.all(np.isfinite(x), axis=(1, 2))
    with np.errstate(invalid="ignore"):
        big = np.nanmax(np.abs(np.degrees(x[:, :, 9:11])), axis=(1, 2)) > DIVERGED_DEG
    return bad | big


def hover_metrics(t, x, est, stats_from: float) -> list[dict]:
    """Table 4.5 statistics per vehicle (test 1): true attitude about the reference 0 [deg].

    Returns one dict per vehicle: ``phi_mse_deg2``, ``phi_std_deg``, ``phi_mean_deg``, ``phi_max_err_deg``
    (and theta), estimation errors ``phi_est_err_std_deg``/``theta_...``, ``z_mean_m``, ``z_std_m``,
    ``diverged``.
    """
    sel = np.asarray(t) >= stats_from
    if not np.any(sel):
        raise ValueError(f"stats_from_s = {stats_from} s is beyond the end of the run ({float(np.max(t)):g} s)")
    div = _diverged(x)
    out = []
    for i in range(x.shape[0]):
        m = {"diverged": bool(div[i])}
        for name, j in (("phi", 9), ("theta", 10)):
            a = np.degrees(x[i, sel, j])
            e = np.degrees(est[name][i, sel] - x[i, sel, j])
            m[f"{name}_mse_deg2"] = _f(np.mean(a ** 2))
            m[f"{name}_std_deg"] = _f(np.std(a))
            m[f"{name}_mean_deg"] = _f(np.mean(a))
            m[f"{name}_max_err_deg"] = _f(np.max(np.abs(a)))
            m[f"{name}_est_err_std_deg"] = _f(np.std(e))
            m[f"{name}_est_err_mean_deg"] = _f(np.mean(e))
        z = x[i, sel, 8]
        m["z_mean_m"], m["z_std_m"] = _f(np.mean(z)), _f(np.std(z))
        m["z_max_err_m"] = _f(np.max(np.abs(z - X_REF6[3])))
        out.append(m)
    return out


def ic_metrics(t, x, band: float = 0.02, hold_s: float = 1.0, x0_6=X0_TEST2) -> list[dict]:
    """Table 4.6 metrics per vehicle (test 2): rise/settle of Z, phi, theta to their final values
    (:func:`noisy_step_metrics`); ``z_final_m`` is the final Z (its offset from -1 m is the steady
    height error of the proportional LQR)."""
    div = _diverged(x)
    out = []
    for i in range(x.shape[0]):
        m = {"diverged": bool(div[i])}
        for name, j, k in (("Z", 8, 3), ("phi", 9, 4), ("theta", 10, 5)):
            if abs(x0_6[k] - X_REF6[k]) < 1e-9:
                continue
            m[name] = noisy_step_metrics(t, x[i, :, j], y0=x0_6[k], band=band, hold_s=hold_s)
        m["z_final_m"] = (m.get("Z") or {}).get("final")
        out.append(m)
    return out


class _Part:
    """Rows ``rows`` of a batch run, cut at ``t_max``: ``t``, ``x`` (n, K, 12), ``est`` dict."""

    def __init__(self, sim, est, rows: slice, t_max: float):
        k = int(np.searchsorted(sim.t, float(t_max) + 1e-9))
        self.t = sim.t[:k]
        self.x = sim.x[rows, :k]
        self.est = {n: est[n][rows, :k] for n in ("phi", "theta", "W", "Z")}


def _f(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _spread(values) -> dict:
    v = np.array([np.nan if x is None else x for x in values], float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "sd": None, "min": None, "max": None, "n": 0}
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


# =========================================================================== stage
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fig_4_15(t, x, est, title):
    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, name, j in ((axs[0], "phi", 9), (axs[1], "theta", 10)):
        ax.plot(t, np.degrees(x[:, j]), lw=1.0, label=f"{name} true")
        ax.plot(t, np.degrees(est[name]), lw=0.8, alpha=0.8, label=f"{name} EKF estimate")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axs[1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _fig_4_16(t, x, est, title, height="ideal"):
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axs[0].plot(t, x[:, 8], label=f"Z true (fed back: {'ideal' if height == 'ideal' else 'HeightKF'})")
    if height != "ideal":
        axs[0].plot(t, est["Z"], lw=0.8, alpha=0.8, label="Z HeightKF estimate")
    axs[0].axhline(-1.0, color="k", ls=":", lw=0.8, label="reference")
    axs[0].set_ylabel("Z [m] (NED)")
    for ax, name, j in ((axs[1], "phi", 9), (axs[2], "theta", 10)):
        ax.plot(t, np.degrees(x[:, j]), label=f"{name} true")
        ax.plot(t, np.degrees(est[name]), lw=0.8, alpha=0.8, label=f"{name} EKF estimate")
        ax.axhline(0.0, color="k", ls=":", lw=0.8)
        ax.set_ylabel(f"{name} [deg]")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axs[2].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _fig_variants(t, x, est, labels, stats_from):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    sel = t >= stats_from
    for i, lab in enumerate(labels):
        axs[0].plot(t[sel], np.degrees(est["phi"][i, sel] - x[i, sel, 9]), lw=0.7, label=lab)
        axs[1].plot(t[sel], np.degrees(x[i, sel, 9]), lw=0.7, label=lab)
    axs[0].set_ylabel("phi estimation error [deg]")
    axs[1].set_ylabel("phi true [deg]")
    for ax in axs:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("EKF readings of eqs. 4.18/4.26/4.27 on the same noise realisation")
    fig.tight_layout()
    return fig


def _check(name, ours, thesis, unit, status, reason=""):
    return {"name": name, "ours": ours, "thesis": thesis, "unit": unit, "status": status, "reason": reason}


def _stat_check(name, spread: dict, thesis, unit, why: str):
    m = spread["mean"]
    if m is None:
        return _check(name, None, thesis, unit, "differs", "no finite value (loop diverged)")
    lo, hi = spread["min"], spread["max"]
    sd = spread["sd"] or 0.0
    if thesis is None:
        return _check(name, round(m, 4), thesis, unit, "info", why)
    inside = (m - 2 * sd) <= thesis <= (m + 2 * sd)
    ratio = abs(m) / abs(thesis) if thesis else float("inf")
    same_order = 0.1 <= ratio <= 10.0
    status = "matches" if inside else ("info" if same_order else "differs")
    reason = (f"mean over {spread['n']} noise realisations {m:.4g} (sd {sd:.2g}, range {lo:.4g}..{hi:.4g}); "
              f"ratio to thesis {ratio:.2f}; {why}")
    return _check(name, round(m, 4), thesis, unit, status, reason)


def realistic_stage(params_path, settings=None) -> dict:
    """Stage: the realistic closed loop of 4.3.2 (two tests), EKF readings compared, checks.

    Parameters
    ----------
    params_path : str or Path
        The params.yaml (the only input).
    settings : mapping, optional
        ``settings.realistic`` of bench.yaml; see :data:`DEFAULTS`.

    Returns
    -------
    dict
        ``results`` ({"realistic": {...}}), ``tables``, ``figures`` (fig4_15_attitude_estimation,
        fig4_16_initial_condition, ekf_variants), ``checks``, ``warnings``.
    """
    import pandas as pd

    s = merge_settings(settings)
    nominal = load_params(params_path)
    warnings = []
    perturb = dict(s["perturb"] or {})
    if "tau" in perturb and not s["motor_lag"]:
        s["motor_lag"] = True
        warnings.append("perturb.tau given: the motor lag is switched on (motor_lag: true)")
    flown = perturb_vehicle(nominal, perturb)
    if perturb:
        warnings.append(f"flown vehicle perturbed {perturb}; controller and EKF designed on the nominal params")
    if s["motor_lag"] and nominal.tau_assumed:
        warnings.append(f"motor lag tau = {flown.tau:g} s is ASSUMED (not identified)")
    design = design_realistic(nominal, s["Q_lqr"], s["R_lqr"])
    root = np.random.SeedSequence(int(s["seed"]))
    n_seeds = max(1, int(s["n_seeds"]))
    seeds = root.spawn(n_seeds)
    main = s["ekf_variant"]
    w_main = "estimator" if s["height"] == "estimator" and s["w_input"] == "ideal_z" else s["w_input"]
    rows = [{"label": f"{main} seed{k}", "variant": main, "w": w_main, "z": s["height"], "seed": seeds[k]}
            for k in range(n_seeds)]
    extra = []
    if s["compare_variants"]:
        for v in VARIANTS:
            if v != main:
                extra.append({"label": v, "variant": v, "w": w_main, "z": s["height"], "seed": seeds[0]})
    if s["compare_height"]:
        if w_main != "baro":
            extra.append({"label": "W from barometer", "variant": main, "w": "baro", "z": s["height"],
                          "seed": seeds[0]})
        if s["height"] != "estimator":
            extra.append({"label": "Z, W from HeightKF", "variant": main, "w": "estimator", "z": "estimator",
                          "seed": seeds[0]})
    all_rows = rows + extra
    vehicles = [flown] * len(all_rows)
    seeds_rows = [r["seed"] for r in all_rows]

    def fresh(seq):  # the same seed for both tests, unspent
        return [np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key) for q in seq]

    # both tests in one batch (rows 0..M-1 test 1, M..2M-1 test 2, the same seeds)
    M = len(all_rows)
    x0s = [X0_TEST1] * M + [X0_TEST2] * M
    dur = max(float(s["duration_s"]), float(s["ic_duration_s"]))
    sim, est = run_loops(vehicles + vehicles, design, x0s, dur, fresh(seeds_rows) + fresh(seeds_rows),
                         all_rows + all_rows, s, design_vehicle=nominal, full_rows=True)
    sim1 = _Part(sim, est, slice(0, M), s["duration_s"])
    sim2 = _Part(sim, est, slice(M, 2 * M), s["ic_duration_s"])
    est1, est2 = sim1.est, sim2.est
    hm = hover_metrics(sim1.t, sim1.x, est1, s["stats_from_s"])
    im = ic_metrics(sim2.t, sim2.x, s["settle_band"], s["settle_hold_s"])
    head = range(n_seeds)
    keys = [f"{a}_{q}" for a in ("phi", "theta") for q in ("mse_deg2", "std_deg", "mean_deg", "max_err_deg",
                                                           "est_err_std_deg", "est_err_mean_deg")]
    keys += ["z_mean_m", "z_std_m", "z_max_err_m"]
    spread = {k: _spread([hm[i][k] for i in head]) for k in keys}
    ic_spread = {n: {q: _spread([im[i].get(n, {}).get(q) for i in head]) for q in ("rise_s", "settle_s")}
                 for n in ("Z", "phi", "theta")}
    n_settled = {n: int(sum(im[i].get(n, {}).get("settle_s") is not None for i in head)) for n in ("Z", "phi", "theta")}
    diverged = any(hm[i]["diverged"] or im[i]["diverged"] for i in head)
    R = {k: spread[k]["mean"] for k in keys}
    R["n_seeds"] = n_seeds
    R["diverged"] = bool(diverged)
    R["spread"] = spread
    ic = {}
    for n in ("Z", "phi", "theta"):
        ic[n] = {"rise_s": ic_spread[n]["rise_s"]["mean"],
                 "settle_s": ic_spread[n]["settle_s"]["mean"] if n_settled[n] == n_seeds else None,
                 "settled_runs": n_settled[n], "rise_spread": ic_spread[n]["rise_s"],
                 "settle_spread": ic_spread[n]["settle_s"]}
    ic["z_final_m"] = _spread([im[i]["z_final_m"] for i in head])["mean"]
    ic["x0"] = list(X0_TEST2)
    ic["settle_band"] = s["settle_band"]
    R["ic_test"] = ic
    # variants and the other loops (same noise realisation as seed 0)
    comp = {}
    for j, r in enumerate(all_rows):
        if j >= n_seeds or j == 0:
            m = {k: hm[j][k] for k in keys}
            m["diverged"] = bool(hm[j]["diverged"] or im[j]["diverged"])
            m["ic_test"] = {n: im[j].get(n) for n in ("Z", "phi", "theta")}
            comp["seed0 " + main if j == 0 else r["label"]] = m
    R["loops_same_noise"] = comp
    if s["compare_variants"]:
        lit = next((j for j, r in enumerate(all_rows) if r["label"] == "thesis_literal"), None)
        con = 0 if main == "consistent" else next(
            (j for j, r in enumerate(all_rows) if r["label"] == "consistent"), None)
        if lit is not None and con is not None:
            d = {}
            for name in ("phi", "theta"):
                diff = np.degrees(est1[name][lit] - est1[name][con])
                d[f"max_abs_diff_{name}_est_deg"] = float(np.nanmax(np.abs(diff)))
            R["literal_vs_consistent"] = {
                **d, "why": "the gyro rows of Y are reproduced exactly by D u (zero innovation) and C has zero "
                            "gyro rows: the gyro entries of R_k, (deg/s)^2/Hz in eq. 4.27, never reach the gain; "
                            "only applying eq. 4.18 (R_d = R_k/T, Q_d = Q_k T) or not matters ('per_step')"}
    R["tuning"] = {v: attitude_tuning(nominal, v, Qk=s["Qk"], noise=s["noise"]).as_dict() for v in VARIANTS}
    R["design"] = {"Q": design["Q"], "R": design["R"], "Ts_s": design["Ts"], "K": design["K"].tolist(),
                   "u0_us": design["u0"].tolist(),
                   "poles_discrete": [[float(z.real), float(z.imag)] for z in design["poles_discrete"]],
                   "poles_continuous": [[float(z.real), float(z.imag)] for z in design["poles_continuous"]],
                   "max_abs_pole_discrete": float(np.abs(design["poles_discrete"]).max()),
                   "max_real_pole_continuous": float(np.real(design["poles_continuous"]).max())}
    R["settings"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in s.items()}
    R["perturb"] = perturb
    R["notes"] = list(nominal.notes)
    if s["compare_height"]:
        jb = next((j for j, r in enumerate(all_rows) if r["label"] == "W from barometer"), None)
        if jb is not None:
            wb = est1["W"][jb]
            R["w_from_baro"] = {"diverged": bool(hm[jb]["diverged"]),
                                "W_hat_std_m_s": _f(np.nanstd(wb[: max(2, min(25, wb.size))])),
                                "phi_max_err_deg": hm[jb]["phi_max_err_deg"],
                                "z_max_err_m": hm[jb]["z_max_err_m"],
                                "why": "the barometric height noise (sigma = sqrt(Pow_alt f_s)) through "
                                       "s/(0.005 s + 1) at 50 Hz gives W noise of tens of m/s"}
        jh = next((j for j, r in enumerate(all_rows) if r["label"] == "Z, W from HeightKF"), None)
        if jh is not None:
            R["height_estimator"] = {**{k: hm[jh][k] for k in keys},
                                     "diverged": bool(hm[jh]["diverged"] or im[jh]["diverged"]),
                                     "ic_test": {n: im[jh].get(n) for n in ("Z", "phi", "theta")},
                                     "z_est_err_std_m": _f(np.std(est1["Z"][jh] - sim1.x[jh, :, 8])),
                                     "w_est_err_std_m_s": _f(np.std(est1["W"][jh] - sim1.x[jh, :, 2]))}
    # checks vs Tables 4.5 and 4.6
    why5 = ("statistical: one noise realisation in the thesis, several here; the thesis's Simulink model differs "
            "in details it does not print (P0 of the EKF, integration, gyro bias)")
    checks = []
    for a in ("phi", "theta"):
        for q, unit in (("mse_deg2", "deg^2"), ("std_deg", "deg"), ("mean_deg", "deg"), ("max_err_deg", "deg")):
            label = "max error (4.3.2 text)" if q == "max_err_deg" else f"Table 4.5 {q.split('_')[0]}"
            why = why5
            if q == "mean_deg":
                why = ("the mean is a small bias set by the quantiser/trim rounding and the gyro-bias walk; "
                       "its sign and size are not reproducible") + "; " + why5
            if q == "max_err_deg":
                why = (f"an extreme value: grows with the record length "
                       f"({s['duration_s'] - s['stats_from_s']:g} s used); " + why5)
            checks.append(_stat_check(f"{label} {a} (test 1, realistic loop)", spread[f"{a}_{q}"],
                                      TABLE_4_5[a][q], unit, why))
    why6 = ("rise time set by the EKF's convergence from the trim estimate (phi_hat = theta_hat = 0 while the "
            "vehicle starts at 0.2 rad): the accelerometer gain K ~ sqrt(Q_d / R_d) makes it seconds long")
    for n in ("Z", "phi", "theta"):
        checks.append(_stat_check(f"Table 4.6 {n} rise time (test 2)", ic_spread[n]["rise_s"],
                                  TABLE_4_6[n]["rise_s"], "s", why6 if n != "Z" else
                                  "Z is fed back ideal; its rise depends on the W estimate and on the attitude "
                                  "transient that tilts the thrust"))
    zs = ic_spread["Z"]["settle_s"]
    if n_settled["Z"] == n_seeds:
        checks.append(_stat_check("Table 4.6 Z settling time (test 2)", zs, TABLE_4_6["Z"]["settle_s"], "s",
                                  f"2 % band = {s['settle_band'] * 100:g} cm; the attitude transient disturbs Z"))
    else:
        checks.append(_check("Table 4.6 Z settling time (test 2)", None, TABLE_4_6["Z"]["settle_s"], "s",
                             "differs", f"Z settled within {s['settle_band'] * 100:g} % in {n_settled['Z']} of "
                             f"{n_seeds} runs of {s['ic_duration_s']:g} s"))
    for n in ("phi", "theta"):
        checks.append(_check(f"Table 4.6 {n} settling time (test 2)",
                             ic[n]["settle_s"], None, "s", "matches" if ic[n]["settle_s"] is None else "info",
                             f"thesis: not measurable because of the noise ('-'); ours settled in "
                             f"{n_settled[n]} of {n_seeds} runs (2 % band = 0.004 rad, below the noise)"))
    tr = attitude_tuning(nominal, "thesis_literal", Qk=s["Qk"], noise=s["noise"])
    ok_rk = all(abs(a - b) <= 0.5 * 10 ** -4 + 1e-12 for a, b in zip(tr.Rk, THESIS_RK_ROUNDED))
    checks.append(_check("eq. 4.27 R_k from the params' motors-on powers", [round(float(v), 4) for v in tr.Rk],
                         list(THESIS_RK_ROUNDED), "(m/s^2)^2/Hz, (deg/s)^2/Hz", "matches" if ok_rk else "differs",
                         "eq. 4.27 = motors-on powers [ax, ay] in (m/s^2)^2/Hz and [gx, gy] in (deg/s)^2/Hz "
                         "(DESIGN.md known problem 8: mixed units); "
                         + ("the thesis's powers reproduce the printed numbers" if ok_rk else
                            "this params.yaml's identified powers differ from the thesis's Tables 3.13-3.14")))
    if "literal_vs_consistent" in R:
        d = R["literal_vs_consistent"]
        mx = max(d["max_abs_diff_phi_est_deg"], d["max_abs_diff_theta_est_deg"])
        checks.append(_check("EKF: literal eq. 4.27 units vs consistent SI (max |estimate difference|)",
                             mx, 0.0, "deg", "info", d["why"]))
    if "per_step" in comp and main != "per_step":
        p = comp["per_step"]
        c0 = comp["seed0 " + main]
        rise_p = (p["ic_test"].get("phi") or {}).get("rise_s")
        rise_c = (c0["ic_test"].get("phi") or {}).get("rise_s")
        checks.append(_check("EKF without eq. 4.18 (Q_k, R_k used per step): phi rise time (test 2)", rise_p,
                             TABLE_4_6["phi"]["rise_s"], "s", "info",
                             f"trusting the accelerometers 1/T = 50x too much: estimation error std "
                             f"{p['phi_est_err_std_deg']:.2f} deg (vs {c0['phi_est_err_std_deg']:.2f} deg with eq. "
                             f"4.18) and a phi rise of {rise_p} s (vs {rise_c} s); the true-attitude std hardly "
                             f"changes ({p['phi_std_deg']:.2f} vs {c0['phi_std_deg']:.2f} deg, the loop filters "
                             "it), so Table 4.6's slow rise (4.96 s) is what shows that the thesis applied eq. 4.18"))
    if "w_from_baro" in R:
        wb = R["w_from_baro"]
        checks.append(_check("W from the barometer through the high-pass filter (4.2.3)", wb["diverged"], False,
                             "", "differs" if wb["diverged"] else "info",
                             f"{wb['why']}; the loop {'diverges' if wb['diverged'] else 'survives'}: the thesis's "
                             "figures need a noise-free height into the filter (w_input: ideal_z)"))
    # figures and tables
    t1, t2 = sim1.t, sim2.t
    e0 = {k: est1[k][0] for k in ("phi", "theta")}
    figs = {"fig4_15_attitude_estimation": _fig_4_15(
        t1, sim1.x[0], e0, f"Attitude with estimation feedback, test 1 (Figure 4.15): {main} EKF, seed 0\n"
        f"phi std {hm[0]['phi_std_deg']:.2f} deg, theta std {hm[0]['theta_std_deg']:.2f} deg "
        f"(t >= {s['stats_from_s']:g} s; thesis 0.54, 0.40 deg)"),
        "fig4_16_initial_condition": _fig_4_16(
        t2, sim2.x[0], {k: est2[k][0] for k in ("phi", "theta", "Z")},
        "Estimation feedback from X0 = [0, 0, 0, -2, 0.2, 0.2] (test 2, Figure 4.16)", s["height"])}
    vj = [0] + [j for j, r in enumerate(all_rows) if r["label"] in VARIANTS]
    if len(vj) > 1:
        figs["ekf_variants"] = _fig_variants(t1, sim1.x[vj], {k: est1[k][vj] for k in ("phi", "theta")},
                                             [all_rows[j]["label"] if j else main for j in vj], s["stats_from_s"])
    tab1 = pd.DataFrame({"t_s": t1, **{f"{n}_true_rad": sim1.x[0, :, j] for n, j in (("phi", 9), ("theta", 10))},
                         "phi_est_rad": est1["phi"][0], "theta_est_rad": est1["theta"][0],
                         "W_est_m_s": est1["W"][0], "W_true_m_s": sim1.x[0, :, 2], "Z_m": sim1.x[0, :, 8]})
    tab2 = pd.DataFrame({"t_s": t2, "Z_m": sim2.x[0, :, 8], "phi_true_rad": sim2.x[0, :, 9],
                         "theta_true_rad": sim2.x[0, :, 10], "phi_est_rad": est2["phi"][0],
                         "theta_est_rad": est2["theta"][0]})
    rows_t = []
    for a in ("phi", "theta"):
        for q in ("mse_deg2", "std_deg", "mean_deg", "max_err_deg"):
            sp = spread[f"{a}_{q}"]
            rows_t.append({"angle": a, "quantity": q, "ours_mean": sp["mean"], "ours_sd": sp["sd"],
                           "ours_min": sp["min"], "ours_max": sp["max"], "thesis": TABLE_4_5[a][q]})
    tables = {"test1_trajectory": tab1, "test2_trajectory": tab2, "table4_5": pd.DataFrame(rows_t),
              "loops": pd.DataFrame([{"loop": k, **{q: v for q, v in m.items() if not isinstance(v, dict)}}
                                     for k, m in comp.items()])}
    return {"results": {"realistic": _json(R)}, "tables": tables, "figures": figs, "checks": _json(checks),
            "warnings": warnings}


#: eq. 4.27 as printed, for the check (4 decimals)
THESIS_RK_ROUNDED = (0.0212, 0.0130, 0.2024, 0.0799)


def _json(v):
    if isinstance(v, dict):
        return {str(k): _json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return _json(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v
