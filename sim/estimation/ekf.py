"""State estimators of the realistic closed loop (thesis 4.2, and its future work 5.2).

- :class:`AttitudeEKF` -- the EKF of Algorithm 4.1: states [phi, theta] (optionally the two gyro
  biases), gyroscope rates as input, Y = [ax, ay, gx, gy] as measurements (eqs. 4.19-4.20).
  Vectorised over a leading batch axis of N vehicles (each row may have its own tuning).
- :func:`attitude_tuning` -- Q_d and R_d for the EKF in the three readings of the thesis
  (``'consistent'``, ``'thesis_literal'``, ``'per_step'``), see below.
- :class:`HighPassVelocity` -- vertical velocity from an altitude signal through
  H(s) = s / (tau s + 1), tau = 0.005 s (4.2.3), discretised at the sensor rate.
- :class:`HeightKF` -- beyond the thesis: a Kalman filter fusing the barometric height with a
  vertical accelerometer channel, states [Z, W, b_a] (NED, accelerometer bias).

Units: SI throughout (rad, rad/s, m/s^2, m, m/s). Spectral powers are the two-sided densities of
params.yaml (Pow = sigma^2 / f_s), so a per-sample variance is Pow / T.

The three readings of eqs. 4.18 and 4.26-4.27
---------------------------------------------
The thesis prints R_k = diag(0.0212, 0.013, 0.2024, 0.0799): the accelerometer x, y motors-on powers
in (m/s^2)^2/Hz and the gyroscope x, y powers in (deg/s)^2/Hz (6.1655e-5 (rad/s)^2/Hz * (180/pi)^2 =
0.2024), while the states are in rad (thesis erratum E8, docs/thesis_errata.md). Q_k = diag(5e-5, 5e-5) is a
continuous density [rad^2/s]: eq. 4.18b with A = 0 gives Q_d = Q_k T, and eq. 4.18a R_d = R_k / T.

- ``'consistent'``: every power in SI, Q_d = Q_k T, R_d = R_k / T (per-sample variances).
- ``'thesis_literal'``: eq. 4.27 as printed (gyro rows in (deg/s)^2/Hz), then eq. 4.18.
- ``'per_step'``: Algorithm 4.1 read without eq. 4.18 (Q_k and R_k used as per-step covariances).

Because the gyroscopes are the *input* of the filter, the gyro rows of Y are reproduced exactly by
D u: their innovation is identically zero and C has zero gyro rows, so S is block diagonal and the
gain has zero gyro columns. The unit mix of eq. 4.27 therefore changes nothing in Algorithm 4.1
(``'consistent'`` and ``'thesis_literal'`` give the same estimates to rounding); what matters is
whether eq. 4.18 is applied (``'per_step'`` trusts the accelerometers 50x too much).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.estimation.equations import ekf_linear_step, height_kf_step, highpass_step

__all__ = ["THESIS_QK", "THESIS_RK_PRINTED", "HP_TAU", "EKFTuning", "attitude_tuning", "AttitudeEKF",
           "HighPassVelocity", "HeightKF", "steady_state_covariance", "VARIANTS"]

#: eq. 4.26, continuous process-noise density of phi and theta [rad^2/s]
THESIS_QK = (5e-5, 5e-5)
#: eq. 4.27 as printed: ax, ay in (m/s^2)^2/Hz, gx, gy in (deg/s)^2/Hz
THESIS_RK_PRINTED = (0.0212, 0.013, 0.2024, 0.0799)
#: 4.2.3, time constant of the high-pass vertical-velocity filter [s]
HP_TAU = 0.005
VARIANTS = ("consistent", "thesis_literal", "per_step")
RAD2DEG2 = (180.0 / math.pi) ** 2


@dataclass(frozen=True)
class EKFTuning:
    """Discrete covariances of :class:`AttitudeEKF` (diagonals).

    Attributes
    ----------
    Qd : ndarray (2,)
        Process noise per step of [phi, theta] [rad^2].
    Rd : ndarray (4,)
        Measurement noise per sample of [ax, ay, gx, gy] [(m/s^2)^2, (m/s^2)^2, (rad/s)^2, (rad/s)^2]
        (``'thesis_literal'`` puts (deg/s)^2 in the gyro entries, as the thesis does).
    Rk : ndarray (4,)
        The spectral powers R_k the variant starts from (eq. 4.27) [unit^2/Hz].
    variant : str
    dt : float
        Filter period T [s].
    """

    Qd: np.ndarray
    Rd: np.ndarray
    Rk: np.ndarray
    variant: str
    dt: float

    def as_dict(self) -> dict:
        return {"variant": self.variant, "dt_s": self.dt, "Qd_rad2": self.Qd.tolist(),
                "Rd": self.Rd.tolist(), "Rk": self.Rk.tolist()}


def attitude_tuning(vehicle, variant: str = "consistent", *, Qk=THESIS_QK, dt: float | None = None,
                    noise: str = "motors_on") -> EKFTuning:
    """Q_d and R_d of the attitude EKF from the params' noise powers (eqs. 4.18, 4.26, 4.27).

    Parameters
    ----------
    vehicle : sim.plant.params.Vehicle
        Supplies ``noise_psd[noise]`` (accel, gyro powers in SI) and ``sample_rate``.
    variant : {'consistent', 'thesis_literal', 'per_step'}
        See the module docstring.
    Qk : (2,) float
        Continuous process-noise density [rad^2/s] (eq. 4.26).
    dt : float, optional
        Filter period [s] (default 1 / sample_rate).
    noise : str
        Which noise set of params.yaml (thesis: 'motors_on').

    Returns
    -------
    EKFTuning
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    T = 1.0 / vehicle.sample_rate if dt is None else float(dt)
    psd = vehicle.noise_psd[noise]
    acc, gyr = np.asarray(psd["accel"], float), np.asarray(psd["gyro"], float)
    Rk_si = np.array([acc[0], acc[1], gyr[0], gyr[1]])
    Qk = np.broadcast_to(np.asarray(Qk, float), (2,)).copy()
    if variant == "consistent":
        Rk = Rk_si
    else:  # eq. 4.27 as printed: gyro powers in (deg/s)^2/Hz
        Rk = Rk_si * np.array([1.0, 1.0, RAD2DEG2, RAD2DEG2])
    if variant == "per_step":
        Qd, Rd = Qk, Rk.copy()
    else:
        Qd, Rd = Qk * T, Rk / T
    return EKFTuning(Qd=Qd, Rd=Rd, Rk=Rk, variant=variant, dt=T)


def _bcast(a, n: int, k: int, name: str) -> np.ndarray:
    a = np.asarray(a, float)
    if a.ndim == 1:
        a = np.broadcast_to(a, (n, a.shape[0]))
    if a.shape != (n, k):
        raise ValueError(f"{name} must have shape ({k},) or ({n}, {k}), got {a.shape}")
    return np.array(a)


def steady_state_covariance(A, C, Qd, Rd) -> np.ndarray:
    """A-posteriori steady-state covariance of a linear Kalman filter (discrete ARE).

    Parameters
    ----------
    A, C : (n, n) and (m, n) arrays
        Discrete state transition and output matrices.
    Qd, Rd : (n, n) and (m, m) arrays
        Discrete process and measurement noise covariances (per sample).

    Returns
    -------
    ndarray (n, n)
        P = P^- - P^- C' (C P^- C' + R)^-1 C P^-, with P^- the DARE solution.
    """
    import scipy.linalg as sla

    Pm = sla.solve_discrete_are(np.asarray(A, float).T, np.asarray(C, float).T, Qd, Rd)
    S = C @ Pm @ C.T + Rd
    P = Pm - Pm @ C.T @ np.linalg.solve(S, C @ Pm)
    return 0.5 * (P + P.T)


class AttitudeEKF:
    """Extended Kalman filter of Algorithm 4.1, vectorised over N vehicles.

    Model (eqs. 4.19-4.20): X = [phi, theta] (plus [b_p, b_q] with ``estimate_bias``),
    U = [P, Q] from the gyroscopes, Y = [ax, ay, gx, gy].

    - ``model='linear'`` (thesis): X_k^- = X_{k-1} + T (U - b), Y = C X + D U with
      C = [[0, -g], [g, 0], [0, 0], [0, 0]], D = [[0, 0], [0, 0], [1, 0], [0, 1]]; trim X^0 = 0, Y^0 = 0.
    - ``model='nonlinear'``: Euler kinematics phi' = P + tan(theta)(Q sin(phi) + R cos(phi)),
      theta' = Q cos(phi) - R sin(phi) (uses the z gyro) and h = [-g sin(theta), g cos(theta) sin(phi),
      P, Q] (the thesis's "gravity" accelerometer sign), relinearised at every step.

    Time update P^- = A P A' + Q_d; measurement update K = P^- C' (C P^- C' + R_d)^-1,
    X = X^- + K (Y - h(X^-, U)), P = (I - K C) P^- (Algorithm 4.1).

    Parameters
    ----------
    dt : float
        Filter period T [s].
    Qd : (2,) or (N, 2)
        Process noise per step of [phi, theta] [rad^2] (see :func:`attitude_tuning`).
    Rd : (4,) or (N, 4)
        Measurement noise per sample of [ax, ay, gx, gy].
    n : int
        Number of vehicles N.
    g : float
        Gravity [m/s^2].
    model : {'linear', 'nonlinear'}
    estimate_bias : bool
        Add the x, y gyro biases as random-walk states.
    bias_q : float
        Bias random-walk variance per step [(rad/s)^2] (default (1e-4 rad/s/sqrt(s))^2 T).
    P0 : 'steady', float or (n_x,) or (N, n_x, n_x)
        Initial covariance: 'steady' = the steady-state a-posteriori covariance of the linear filter
        (the thesis gives no P0; Table 4.6's slow attitude rise implies a filter near steady state),
        a number = that variance on every state.
    x0 : (n_x,) or (N, n_x), optional
        Initial estimate (default the trim, zeros).
    full_rows : bool
        Carry all four rows of Y (gyro rows included, 4 x 4 solve per step) as Algorithm 4.1 is
        written; False (default) updates with the accelerometer rows only, which gives the same
        result because S is block diagonal and the gyro rows have zero C and zero innovation.

    Attributes
    ----------
    x : ndarray (N, n_x)
        Current estimate [rad, rad(, rad/s, rad/s)].
    P : ndarray (N, n_x, n_x)
    innovation : ndarray (N, 4)
        Y - h(X^-) of the last update [m/s^2, m/s^2, rad/s, rad/s].
    S : ndarray (N, 4, 4) or (N, 2, 2)
        Innovation covariance of the last update (accelerometer block only unless ``full_rows``).
    """

    def __init__(self, dt: float, Qd, Rd, *, n: int = 1, g: float = 9.81, model: str = "linear",
                 estimate_bias: bool = False, bias_q: float | None = None, P0="steady", x0=None,
                 full_rows: bool = False):
        if model not in ("linear", "nonlinear"):
            raise ValueError("model must be 'linear' or 'nonlinear'")
        self.dt, self.n, self.g, self.model = float(dt), int(n), float(g), model
        self.full_rows = bool(full_rows)
        self.estimate_bias = bool(estimate_bias)
        self.nx = 4 if estimate_bias else 2
        N, T = self.n, self.dt
        q = _bcast(Qd, N, 2, "Qd")
        if estimate_bias:
            bq = (1e-4 ** 2) * T if bias_q is None else float(bias_q)
            q = np.hstack([q, np.full((N, 2), bq)])
        self.Qd = np.zeros((N, self.nx, self.nx))
        self.Qd[:, range(self.nx), range(self.nx)] = q
        r = _bcast(Rd, N, 4, "Rd")
        if np.any(r <= 0):
            raise ValueError("Rd must be positive")
        self.Rd = np.zeros((N, 4, 4))
        self.Rd[:, range(4), range(4)] = r
        self._qd_rows = np.ascontiguousarray(q[:, :2].T)          # (2, N) diagonal of Q_d
        self._rd_rows = np.ascontiguousarray(r[:, :2].T)          # (2, N) accelerometer rows of R_d
        self.A_lin = np.eye(self.nx)
        if estimate_bias:
            self.A_lin[0, 2] = self.A_lin[1, 3] = -T
        self.C_lin = np.zeros((4, self.nx))
        self.C_lin[0, 1], self.C_lin[1, 0] = -self.g, self.g
        self._P0 = P0
        self._x0 = x0
        self.reset(N)

    # ------------------------------------------------------------------ state
    def _steady(self) -> np.ndarray:
        keys = np.concatenate([self.Qd.reshape(self.n, -1), self.Rd.reshape(self.n, -1)], axis=1)
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
        Ps = []
        for u in uniq:
            Q = u[: self.nx * self.nx].reshape(self.nx, self.nx)
            R = u[self.nx * self.nx:].reshape(4, 4)
            # gyro rows of C are zero: solve on the accelerometer rows (same P)
            Ps.append(steady_state_covariance(self.A_lin, self.C_lin[:2], Q, R[:2, :2]))
        return np.array(Ps)[np.asarray(inv).ravel()]

    def reset(self, n: int | None = None) -> None:
        """Back to the initial estimate and covariance (``n`` must equal N)."""
        if n is not None and int(n) != self.n:
            raise ValueError(f"this filter was built for {self.n} vehicles, got {n}")
        N, nx = self.n, self.nx
        self.x = np.zeros((N, nx)) if self._x0 is None else _bcast(self._x0, N, nx, "x0")
        P0 = self._P0
        if isinstance(P0, str):
            if P0 != "steady":
                raise ValueError("P0 must be 'steady', a number or an array")
            self.P = self._steady()
        else:
            P0 = np.asarray(P0, float)
            if P0.ndim == 0:
                self.P = np.broadcast_to(np.eye(nx) * P0, (N, nx, nx)).copy()
            elif P0.ndim == 1:
                self.P = np.broadcast_to(np.diag(P0), (N, nx, nx)).copy()
            else:
                self.P = np.broadcast_to(P0, (N, nx, nx)).copy()
        self.innovation = np.zeros((N, 4))
        self.S = np.array(self.Rd if self.full_rows else self.Rd[:, :2, :2])

    # ------------------------------------------------------------------ one step
    def step(self, gyro, accel) -> np.ndarray:
        """One time + measurement update.

        Parameters
        ----------
        gyro : (N, 2) or (N, 3)
            Gyroscope rates [P, Q(, R)] [rad/s] (R is used by the nonlinear model only).
        accel : (N, 2) or (N, 3)
            Accelerometer [ax, ay(, az)] [m/s^2].

        Returns
        -------
        ndarray (N, 2)
            [phi, theta] estimates [rad].
        """
        gyro = np.asarray(gyro, float)
        accel = np.asarray(accel, float)
        T, g = self.dt, self.g
        x = self.x
        p, q = gyro[:, 0], gyro[:, 1]
        if self.estimate_bias:
            p, q = p - x[:, 2], q - x[:, 3]
        N, nx = self.n, self.nx
        if self.model == "linear" and not self.full_rows and not self.estimate_bias:
            return self._step_linear(p, q, accel)
        if self.model == "linear":
            xm = x.copy()
            xm[:, 0] += T * p
            xm[:, 1] += T * q
            A = self.A_lin
            Pm = A @ self.P @ A.T + self.Qd
            C = self.C_lin if self.full_rows else self.C_lin[:2]
            h0, h1 = -g * xm[:, 1], g * xm[:, 0]
            if self.full_rows:
                CP = np.einsum("ij,njk->nik", C, Pm)
                S = np.einsum("nik,jk->nij", CP, C) + self.Rd
            else:  # C rows [0, -g, 0..], [g, 0, 0..]
                CP = np.stack([-g * Pm[:, 1, :], g * Pm[:, 0, :]], axis=1)
                S = np.stack([-g * CP[:, :, 1], g * CP[:, :, 0]], axis=2) + self.Rd[:, :2, :2]
        else:
            r = gyro[:, 2] if gyro.shape[1] > 2 else np.zeros(N)
            ph, th = x[:, 0], x[:, 1]
            sf, cf, tt = np.sin(ph), np.cos(ph), np.tan(th)
            ct = np.cos(th)
            qs = q * sf + r * cf
            xm = x.copy()
            xm[:, 0] = ph + T * (p + tt * qs)
            xm[:, 1] = th + T * (q * cf - r * sf)
            A = np.broadcast_to(np.eye(nx), (N, nx, nx)).copy()
            A[:, 0, 0] += T * tt * (q * cf - r * sf)
            A[:, 0, 1] += T * qs / ct ** 2
            A[:, 1, 0] += T * (-q * sf - r * cf)
            if self.estimate_bias:
                A[:, 0, 2] = -T
                A[:, 0, 3] = -T * tt * sf
                A[:, 1, 3] = -T * cf
            Pm = A @ self.P @ np.swapaxes(A, 1, 2) + self.Qd
            ph, th = xm[:, 0], xm[:, 1]
            sf, cf, st, ct = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th)
            h0, h1 = -g * st, g * ct * sf
            C = np.zeros((N, 4 if self.full_rows else 2, nx))
            C[:, 0, 1] = -g * ct
            C[:, 1, 0] = g * ct * cf
            C[:, 1, 1] = -g * st * sf
            CP = C @ Pm
            S = CP @ np.swapaxes(C, 1, 2) + (self.Rd if self.full_rows else self.Rd[:, :2, :2])
        # innovation: the gyro rows are reproduced exactly by D u (zero innovation)
        nu = np.zeros((N, 4))
        nu[:, 0] = accel[:, 0] - h0
        nu[:, 1] = accel[:, 1] - h1
        if self.full_rows:
            # K = P^- C' S^-1  ->  solve S K' = C P^-
            Kt = np.linalg.solve(S, CP)                       # (N, 4, nx)
            K = np.swapaxes(Kt, 1, 2)                         # (N, nx, 4)
            self.x = xm + np.einsum("nij,nj->ni", K, nu)
            KC = K @ C if C.ndim == 3 else np.einsum("nij,jk->nik", K, C)
            P = Pm - KC @ Pm
        else:
            # same result on the accelerometer rows only (S is block diagonal, the gyro block has
            # zero C and zero innovation): explicit 2 x 2 inverse, no LAPACK call per step
            a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
            det = a * d - b * c
            i00, i01, i10, i11 = d / det, -b / det, -c / det, a / det
            cp0, cp1 = CP[:, 0, :], CP[:, 1, :]               # (N, nx): rows of C P^-
            K0 = cp0 * i00[:, None] + cp1 * i10[:, None]      # gain column of ax
            K1 = cp0 * i01[:, None] + cp1 * i11[:, None]      # gain column of ay
            self.x = xm + K0 * nu[:, 0:1] + K1 * nu[:, 1:2]
            P = Pm - K0[:, :, None] * cp0[:, None, :] - K1[:, :, None] * cp1[:, None, :]
        self.P = 0.5 * (P + np.swapaxes(P, 1, 2))
        self.innovation, self.S = nu, S
        return self.x[:, :2]

    def _step_linear(self, p, q, accel) -> np.ndarray:
        """:meth:`step` of the linear filter on the accelerometer rows: :func:`sim.estimation.equations.ekf_linear_step`
        on the rows of all vehicles."""
        N = self.n
        x = np.array(self.x.T)                         # (2, N)
        P = self.P.reshape(N, 4).T.copy()              # (4, N)
        nu, S = np.zeros((4, N)), np.empty((4, N))
        ekf_linear_step(x, P, self._qd_rows, self._rd_rows, p, q, accel[:, 0], accel[:, 1], self.dt, self.g, nu, S)
        self.x = np.ascontiguousarray(x.T)
        self.P = np.ascontiguousarray(P.T).reshape(N, 2, 2)
        self.innovation = np.ascontiguousarray(nu.T)
        self.S = np.ascontiguousarray(S.T).reshape(N, 2, 2)
        return self.x[:, :2]

    def run(self, gyro, accel) -> dict:
        """Filter whole records (offline): gyro, accel of shape (N, K, 2|3).

        Returns
        -------
        dict
            ``x`` (N, K, n_x) estimates, ``innovation`` (N, K, 4), ``S`` (N, K, m, m) (m = 4 or 2),
            ``P`` (N, K, n_x, n_x).
        """
        gyro, accel = np.asarray(gyro, float), np.asarray(accel, float)
        Kn = gyro.shape[1]
        xs = np.empty((self.n, Kn, self.nx))
        nus = np.empty((self.n, Kn, 4))
        m = 4 if self.full_rows else 2
        Ss = np.empty((self.n, Kn, m, m))
        Ps = np.empty((self.n, Kn, self.nx, self.nx))
        for k in range(Kn):
            self.step(gyro[:, k], accel[:, k])
            xs[:, k], nus[:, k], Ss[:, k], Ps[:, k] = self.x, self.innovation, self.S, self.P
        return {"x": xs, "innovation": nus, "S": Ss, "P": Ps}


class HighPassVelocity:
    """Vertical velocity from an altitude signal, H(s) = s / (tau s + 1) (thesis 4.2.3).

    At low frequency H(s) ~ s (a derivative); the pole at 1/tau = 200 rad/s limits the gain at high
    frequency. With tau = 0.005 s below the sample period T = 0.02 s the discretisation matters:

    - ``'tustin'`` (default, bilinear; MATLAB ``c2d(..., 'tustin')``): exact derivative gain at DC,
      pole at z = (2 tau - T) / (2 tau + T) = -1/3;
    - ``'backward'`` (backward Euler): DC derivative gain exact, pole tau / (tau + T) = 0.2;
    - ``'zoh'``: the exact zero-order-hold discretisation of the state-space form
      x' = (u - x)/tau, y = (u - x)/tau. Its DC derivative gain is T / (tau (1 - e^(-T/tau))) = 4.07
      for the thesis's numbers: it over-reads W four times (offered to show this trap).

    y_k = b0 u_k + b1 u_(k-1) - a1 y_(k-1), vectorised over N; the first sample initialises
    u_(-1) = u_0, y_(-1) = 0 (no start-up kick).

    Parameters
    ----------
    dt : float
        Sample period T [s].
    tau : float
        Time constant [s] (thesis 0.005 s).
    n : int
        Number of vehicles N.
    method : {'tustin', 'backward', 'zoh'}
    sign : float
        Output = sign * H(s) u. With u the NED Z and the vehicle level, W = dZ/dt, so +1.
    """

    def __init__(self, dt: float, tau: float = HP_TAU, *, n: int = 1, method: str = "tustin",
                 sign: float = 1.0):
        if tau <= 0 or dt <= 0:
            raise ValueError("tau and dt must be positive")
        self.dt, self.tau, self.n, self.method, self.sign = float(dt), float(tau), int(n), method, float(sign)
        self.b0, self.b1, self.a1 = self.coefficients(dt, tau, method)
        self.reset()

    @staticmethod
    def coefficients(dt: float, tau: float, method: str = "tustin") -> tuple:
        """(b0, b1, a1) of H(z) = (b0 + b1 z^-1) / (1 + a1 z^-1) [1/s, 1/s, 1]."""
        T = float(dt)
        if method == "tustin":
            c = 2.0 / T
            den = c * tau + 1.0
            return c / den, -c / den, (1.0 - c * tau) / den
        if method == "backward":
            return 1.0 / (tau + T), -1.0 / (tau + T), -tau / (tau + T)
        if method == "zoh":
            a = math.exp(-T / tau)
            # x_{k+1} = a x_k + (1 - a) u_k, y_k = (u_k - x_k) / tau
            # Y(z) = (1/tau) [1 - (1 - a) z^-1 / (1 - a z^-1)] U = (1/tau)(1 - z^-1)/(1 - a z^-1) U
            return 1.0 / tau, -1.0 / tau, -a
        raise ValueError("method must be 'tustin', 'backward' or 'zoh'")

    def frequency_response(self, f_hz) -> np.ndarray:
        """Discrete response H(e^(j 2 pi f T)) [1/s] at frequencies ``f_hz`` [Hz]."""
        zi = np.exp(-2j * np.pi * np.asarray(f_hz, float) * self.dt)
        return self.sign * (self.b0 + self.b1 * zi) / (1.0 + self.a1 * zi)

    def continuous_response(self, f_hz) -> np.ndarray:
        """Continuous H(j 2 pi f) = s / (tau s + 1) [1/s]."""
        s = 2j * np.pi * np.asarray(f_hz, float)
        return self.sign * s / (self.tau * s + 1.0)

    def reset(self, n: int | None = None) -> None:
        if n is not None:
            self.n = int(n)
        self.u_prev = None
        self.y = np.zeros(self.n)

    def step(self, u) -> np.ndarray:
        """Filter one sample ``u`` (N,) [m]; returns the velocity estimate (N,) [m/s]."""
        u = np.asarray(u, float)
        if self.u_prev is None:
            self.u_prev = u.copy()
        y = highpass_step(u, self.u_prev, self.y, self.b0, self.b1, self.a1)
        self.u_prev = u.copy()
        self.y = y
        return self.sign * y

    def run(self, u) -> np.ndarray:
        """Filter a record ``u`` (N, K) or (K,); returns the same shape."""
        u = np.asarray(u, float)
        flat = u.ndim == 1
        u2 = u[None, :] if flat else u
        self.reset(u2.shape[0])
        out = np.empty_like(u2)
        for k in range(u2.shape[1]):
            out[:, k] = self.step(u2[:, k])
        return out[0] if flat else out


class HeightKF:
    """Height and vertical velocity from barometer + vertical accelerometer (beyond the thesis, 5.2).

    States [Z, W, b_a] (NED height [m], vertical velocity dZ/dt [m/s], accelerometer bias [m/s^2]);
    input a_z = measured vertical acceleration d^2Z/dt^2 (NED, down positive) [m/s^2];
    measurement: barometric Z [m].

        Z_k = Z + T W + T^2/2 (a - b),  W_k = W + T (a - b),  b_k = b + w_b
        Q_d = G G' sigma_a^2 + diag(0, 0, q_b),  G = [T^2/2, T, 0]'

    Parameters
    ----------
    dt : float
        Period T [s].
    sigma_z : float or (N,)
        Barometric-height noise per sample [m] (sqrt(Pow_altitude / T)).
    sigma_a : float or (N,)
        Vertical-acceleration noise per sample [m/s^2] (sqrt(Pow_accel_z / T)).
    n : int
    bias_rw : float
        Accelerometer-bias random-walk density [m/s^2/sqrt(s)] (assumed, default 1e-3).
    z0 : float or (N,)
        Initial height [m] (default: the first barometer sample).
    P0 : (3,)
        Initial variances [m^2, (m/s)^2, (m/s^2)^2].
    """

    def __init__(self, dt: float, sigma_z, sigma_a, *, n: int = 1, bias_rw: float = 1e-3, z0=None,
                 P0=(1.0, 0.01, 0.01)):
        self.dt, self.n = float(dt), int(n)
        self.sigma_z = np.broadcast_to(np.asarray(sigma_z, float), (self.n,)).copy()
        self.sigma_a = np.broadcast_to(np.asarray(sigma_a, float), (self.n,)).copy()
        self.bias_q = float(bias_rw) ** 2 * self.dt
        self._z0, self._P0 = z0, np.asarray(P0, float)
        T = self.dt
        self.A = np.array([[1.0, T, -0.5 * T * T], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])
        self.G = np.array([0.5 * T * T, T, 0.0])
        self.reset()

    def reset(self, n: int | None = None) -> None:
        if n is not None and int(n) != self.n:
            raise ValueError(f"this filter was built for {self.n} vehicles, got {n}")
        self.x = np.zeros((self.n, 3))
        self.started = self._z0 is not None
        if self._z0 is not None:
            self.x[:, 0] = self._z0
        self.P = np.broadcast_to(np.diag(self._P0), (self.n, 3, 3)).copy()

    def step(self, z_baro, a_z) -> tuple:
        """One predict (with ``a_z`` (N,)) + update (with ``z_baro`` (N,)); returns (Z, W) [m, m/s]."""
        z = np.asarray(z_baro, float)
        a = np.asarray(a_z, float)
        if not self.started:
            self.x[:, 0] = z
            self.started = True
        N = self.n
        x = np.array(self.x.T)                          # (3, N)
        P = self.P.reshape(N, 9).T.copy()               # (9, N)
        nu, S = height_kf_step(x, P, self.sigma_z ** 2, self.sigma_a ** 2, self.bias_q, self.dt,
                               np.broadcast_to(z, (N,)), np.broadcast_to(a, (N,)))
        self.x = np.ascontiguousarray(x.T)
        self.P = np.ascontiguousarray(P.T).reshape(N, 3, 3)
        self.innovation, self.S = nu, S
        return self.x[:, 0].copy(), self.x[:, 1].copy()
