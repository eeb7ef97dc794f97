"""Nonlinear rigid-body model of the ALIV3 (thesis 2.3.3-2.3.4, 2.5, 2.6.3).

State (12): X = [U, V, W, P, Q, R, X, Y, Z, phi, theta, psi]
    body velocity [m/s], body rates [rad/s], NED position [m], ZYX Euler angles [rad].
Input: rotor speeds omega [rad/s] (4), obtained from PWM [us] by the motor chain.

Equations: 2.89 (position kinematics, S^T V), 2.92 (Euler rates), 2.94 (rates), 2.96 (velocity),
thrust T_i = K_T w_i^2 along -z_body (2.109), rotor torque Q_i = K_Q w_i^2 with
Mz = sum(yaw_sign_i Q_i) = -Q1 + Q2 + Q3 - Q4 (rotors 1 and 4 ccw), Mx = -sum(y_i T_i), My = sum(x_i T_i).
No aerodynamic drag (thesis assumption) unless ``Vehicle.drag`` is non-zero (linear, body axes).

The right-hand side is written component-wise (``_deriv``) so the same code runs on Python
floats (fast single vehicle), numpy arrays of shape (N,) (batch) and complex arrays
(complex-step linearisation).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np


class TrimError(ValueError):
    """The vehicle has no hover trim (no positive rotor thrusts balance weight and moments)."""

from sim.plant.params import Vehicle

__all__ = [
    "STATE_NAMES", "STATE_UNITS", "STATE_COLUMNS", "INPUT_NAMES", "MotorOptions", "Trim",
    "rotation_matrix", "dynamics", "rotor_forces", "omega_line", "motor_command", "hover_trim",
    "VehicleStack", "stack_vehicles",
]

STATE_NAMES = ("U", "V", "W", "P", "Q", "R", "X", "Y", "Z", "phi", "theta", "psi")
STATE_UNITS = ("m/s",) * 3 + ("rad/s",) * 3 + ("m",) * 3 + ("rad",) * 3
STATE_COLUMNS = tuple(f"{n}_{u.replace('/', '_')}" for n, u in zip(STATE_NAMES, STATE_UNITS))
INPUT_NAMES = ("PWM1", "PWM2", "PWM3", "PWM4")


@dataclass(frozen=True)
class MotorOptions:
    """Switches of the motor chain (thesis 2.6.3): saturation -> dead zone -> quantiser -> RPM/V line
    -> first-order lag. Each element can be switched off; the lag time constant is an assumption.

    Attributes
    ----------
    saturation : bool
        Clip the PWM to [pwm_min, pwm_max].
    dead_zone : bool
        Rotor stopped below the dead-zone PWM.
    quantizer : bool
        PWM rounded to the quantiser step.
    lag : bool
        First-order lag with the vehicle's ``tau`` (off: the speed follows the line at once).
    """

    saturation: bool = True
    dead_zone: bool = True
    quantizer: bool = True
    lag: bool = True

    @classmethod
    def thesis(cls, quantizer: bool = True) -> "MotorOptions":
        """The chain of the thesis's Simulink model (Figure 2.19): no motor lag."""
        return cls(saturation=True, dead_zone=True, quantizer=quantizer, lag=False)

    @classmethod
    def ideal(cls) -> "MotorOptions":
        """PWM -> speed through the line only."""
        return cls(False, False, False, False)


class Trim(NamedTuple):
    """Hover trim: state [12], rotor speeds [rad/s], PWM [us], thrusts [N]."""

    x: np.ndarray
    omega: np.ndarray
    pwm: np.ndarray
    thrust: np.ndarray


# --------------------------------------------------------------------------- kinematics
def rotation_matrix(phi, theta, psi):
    """S = B(phi) B(theta) B(psi): inertial (NED) -> body (eq. 2.90). Shape (..., 3, 3).

    Parameters
    ----------
    phi, theta, psi : array_like
        Roll, pitch, yaw [rad] (broadcast together; complex allowed).
    """
    phi, theta, psi = np.broadcast_arrays(*(np.asarray(a) for a in (phi, theta, psi)))
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    S = np.empty(phi.shape + (3, 3), dtype=np.result_type(phi, float))
    S[..., 0, 0] = ct * cp
    S[..., 0, 1] = ct * sp
    S[..., 0, 2] = -st
    S[..., 1, 0] = -cf * sp + sf * st * cp
    S[..., 1, 1] = cf * cp + sf * st * sp
    S[..., 1, 2] = sf * ct
    S[..., 2, 0] = sf * sp + cf * st * cp
    S[..., 2, 1] = -sf * cp + cf * st * sp
    S[..., 2, 2] = cf * ct
    return S


# --------------------------------------------------------------------------- parameters
class VehicleStack:
    """Per-vehicle parameters stacked along a leading batch axis (N vehicles).

    Attributes are arrays of shape (N,) or (N, 4); ``scalar()`` returns a copy with Python floats
    (N = 1) for the fast single-vehicle path.

    Parameters
    ----------
    vehicles : sequence of Vehicle
        At least one (ValueError otherwise).
    """

    def __init__(self, vehicles: Sequence[Vehicle]):
        vs = list(vehicles)
        if not vs:
            raise ValueError("need at least one vehicle")
        self.vehicles = vs
        self.n = len(vs)
        a = lambda f: np.array([f(v) for v in vs], dtype=float)  # noqa: E731
        self.inv_m = 1.0 / a(lambda v: v.mass)
        self.g = a(lambda v: v.gravity)
        I = a(lambda v: v.inertia)
        self.Ix, self.Iy, self.Iz = I[:, 0], I[:, 1], I[:, 2]
        self.KT = a(lambda v: v.K_T)
        pos = a(lambda v: v.rotor_positions)
        self.rx = [pos[:, i, 0] for i in range(4)]
        self.ry = [pos[:, i, 1] for i in range(4)]
        ys = a(lambda v: v.yaw_sign * v.K_Q)
        self.kq = [ys[:, i] for i in range(4)]
        tau = a(lambda v: v.tau)
        self.inv_tau = np.where(tau > 0, 1.0 / np.where(tau > 0, tau, 1.0), np.inf)
        drag = a(lambda v: v.drag) * self.inv_m[:, None]
        self.dx, self.dy, self.dz = drag[:, 0], drag[:, 1], drag[:, 2]
        self.has_drag = bool(np.any(drag != 0))
        # motor chain, shapes (N, 4) / (N, 1)
        self.slope = a(lambda v: v.rpmv_slope)
        self.icpt = a(lambda v: v.rpmv_intercept)
        self.volt = a(lambda v: v.battery_voltage)[:, None]
        self.pwm_min = a(lambda v: v.pwm_min)[:, None]
        self.pwm_max = a(lambda v: v.pwm_max)[:, None]
        self.dead = a(lambda v: v.dead_zone)[:, None]
        self.quant = a(lambda v: v.quantization)[:, None]

    def scalar(self) -> "VehicleStack":
        """Same parameters as Python floats (only for N = 1)."""
        if self.n != 1:
            raise ValueError("scalar() needs a single vehicle")
        out = object.__new__(VehicleStack)
        out.__dict__.update(self.__dict__)
        for k in ("inv_m", "g", "Ix", "Iy", "Iz", "KT", "inv_tau", "dx", "dy", "dz"):
            setattr(out, k, float(getattr(self, k)[0]))
        for k in ("rx", "ry", "kq"):
            setattr(out, k, [float(c[0]) for c in getattr(self, k)])
        return out


def stack_vehicles(vehicles: Vehicle | Sequence[Vehicle]) -> VehicleStack:
    """Stack one or several :class:`Vehicle` for the vectorised model.

    Parameters
    ----------
    vehicles : Vehicle or sequence of Vehicle
        A single vehicle gives N = 1.
    """
    if isinstance(vehicles, Vehicle):
        vehicles = [vehicles]
    return VehicleStack(vehicles)


# --------------------------------------------------------------------------- right-hand side
def _deriv(s, w, p, sin, cos, wcmd=None):
    """Component-wise state derivative.

    ``s``: sequence of 12 (or 16 with motor speeds when ``wcmd`` is given) components; ``w``: 4
    rotor speeds used for forces (the motor states when lagged); ``p``: VehicleStack or its scalar();
    ``sin``/``cos``: math or numpy functions. Returns a list of 12 (or 16) derivatives.
    """
    U, V, W, P, Q, R, _X, _Y, _Z, ph, th, ps = s[:12]
    w0, w1, w2, w3 = w
    q0, q1, q2, q3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    KT = p.KT
    thrust = KT * (q0 + q1 + q2 + q3)
    rx, ry, kq = p.rx, p.ry, p.kq
    Mx = -KT * (ry[0] * q0 + ry[1] * q1 + ry[2] * q2 + ry[3] * q3)
    My = KT * (rx[0] * q0 + rx[1] * q1 + rx[2] * q2 + rx[3] * q3)
    Mz = kq[0] * q0 + kq[1] * q1 + kq[2] * q2 + kq[3] * q3
    sf, cf, st, ct, sp, cp = sin(ph), cos(ph), sin(th), cos(th), sin(ps), cos(ps)
    g = p.g
    # eq. 2.96 (F = [0, 0, -sum T] in FRD, gravity S g^I)
    dU = -g * st + R * V - Q * W
    dV = g * ct * sf + P * W - R * U
    dW = -thrust * p.inv_m + g * ct * cf + Q * U - P * V
    if p.has_drag:
        dU = dU - p.dx * U
        dV = dV - p.dy * V
        dW = dW - p.dz * W
    # eq. 2.94
    Ix, Iy, Iz = p.Ix, p.Iy, p.Iz
    dP = (Mx - (Iz - Iy) * Q * R) / Ix
    dQ = (My - (Ix - Iz) * P * R) / Iy
    dR = (Mz - (Iy - Ix) * P * Q) / Iz
    # eq. 2.89: [X Y Z]' = S^T [U V W]'
    s00, s01, s02 = ct * cp, ct * sp, -st
    s10, s11, s12 = -cf * sp + sf * st * cp, cf * cp + sf * st * sp, sf * ct
    s20, s21, s22 = sf * sp + cf * st * cp, -sf * cp + cf * st * sp, cf * ct
    dX = s00 * U + s10 * V + s20 * W
    dY = s01 * U + s11 * V + s21 * W
    dZ = s02 * U + s12 * V + s22 * W
    # eq. 2.92
    qs = Q * sf + R * cf
    dph = P + st / ct * qs
    dth = Q * cf - R * sf
    dps = qs / ct
    out = [dU, dV, dW, dP, dQ, dR, dX, dY, dZ, dph, dth, dps]
    if wcmd is not None:
        it = p.inv_tau
        out += [(wcmd[0] - w0) * it, (wcmd[1] - w1) * it, (wcmd[2] - w2) * it, (wcmd[3] - w3) * it]
    return out


def dynamics(x, omega, vehicle: Vehicle | VehicleStack) -> np.ndarray:
    """State derivative f(x, omega) of the nonlinear model (eqs. 2.89-2.96).

    Parameters
    ----------
    x : array_like (..., 12)
        States [U, V, W, P, Q, R, X, Y, Z, phi, theta, psi] (SI). Complex input is allowed
        (complex-step differentiation).
    omega : array_like (..., 4)
        Rotor speeds [rad/s].
    vehicle : Vehicle or VehicleStack
        One vehicle (broadcast over the batch) or a stack whose N matches the leading axis.

    Returns
    -------
    ndarray (..., 12)
        dx/dt in SI units.
    """
    p = vehicle if isinstance(vehicle, VehicleStack) else stack_vehicles(vehicle).scalar()
    x = np.asarray(x)
    omega = np.asarray(omega)
    comps = [x[..., i] for i in range(12)]
    w = [omega[..., i] for i in range(4)]
    d = _deriv(comps, w, p, np.sin, np.cos)
    return np.stack(np.broadcast_arrays(*d), axis=-1)


def rotor_forces(omega, vehicle: Vehicle):
    """Thrusts T_i [N] and body moments [Mx, My, Mz] [N m] for rotor speeds omega (..., 4).

    Parameters
    ----------
    omega : (..., 4) array_like
        Rotor speeds [rad/s].
    vehicle : Vehicle
        Source of K_T, K_Q, the rotor positions and the spin signs.
    """
    omega = np.asarray(omega, dtype=float)
    T = vehicle.K_T * omega ** 2
    pos = vehicle.rotor_positions
    M = np.stack([-(T * pos[:, 1]).sum(-1), (T * pos[:, 0]).sum(-1),
                  (vehicle.yaw_sign * vehicle.K_Q * omega ** 2).sum(-1)], axis=-1)
    return T, M


# --------------------------------------------------------------------------- motor chain
def omega_line(pwm, vehicle: Vehicle | VehicleStack):
    """Rotor speed [rad/s] of the identified RPM/V lines at the battery voltage, no limits.

    omega = V_batt * (slope * PWM + intercept) (complex-safe, used for linearisation).

    Parameters
    ----------
    pwm : array_like (..., 4)
        PWM [us].
    vehicle : Vehicle or VehicleStack
        Source of the lines and the battery voltage.
    """
    if isinstance(vehicle, VehicleStack):
        return vehicle.volt * (vehicle.slope * pwm + vehicle.icpt)
    return vehicle.battery_voltage * (vehicle.rpmv_slope * pwm + vehicle.rpmv_intercept)


def motor_command(pwm, vehicle: Vehicle | VehicleStack, options: MotorOptions = MotorOptions()) -> np.ndarray:
    """Commanded rotor speed [rad/s] for PWM [us] through the static part of the motor chain.

    Order as in the thesis's Simulink model (2.6.3): saturation to [pwm_min, pwm_max], dead zone
    (below ``dead_zone`` us the rotor does not turn), quantiser (PWM rounded to a multiple of
    ``quantization``, integer us), then the motor's RPM/V line (speeds below zero clipped to 0).
    The first-order lag (``options.lag``) acts on the plant state, see :mod:`sim.plant.simulate`.

    Parameters
    ----------
    pwm : array_like (..., 4)
        PWM commands [us].
    vehicle : Vehicle or VehicleStack
    options : MotorOptions

    Returns
    -------
    ndarray (..., 4)
    """
    p = vehicle if isinstance(vehicle, VehicleStack) else stack_vehicles(vehicle)
    u = np.array(pwm, dtype=float)
    if p.n == 1:
        lo, hi, dz, q = p.pwm_min[0], p.pwm_max[0], p.dead[0], p.quant[0]
        slope, icpt, volt = p.slope[0], p.icpt[0], p.volt[0]
    else:
        lo, hi, dz, q = p.pwm_min, p.pwm_max, p.dead, p.quant
        slope, icpt, volt = p.slope, p.icpt, p.volt
    if options.saturation:
        u = np.clip(u, lo, hi)
    running = np.ones(u.shape, dtype=bool) if not options.dead_zone else (u >= dz)
    if options.quantizer:
        qq = np.where(q > 0, q, 1.0)
        u = np.where(q > 0, np.floor(u / qq + 0.5) * qq, u)  # round half up, like Simulink
    w = volt * (slope * u + icpt)
    return np.where(running, np.maximum(w, 0.0), 0.0)


# --------------------------------------------------------------------------- trim
def hover_trim(vehicle: Vehicle, z: float = -1.0) -> Trim:
    """Hover equilibrium at NED height ``z`` [m] (default -1 m, thesis X0).

    The thrusts solve sum(T) = m g, Mx = My = Mz = 0. For the ALIV3 layout these four equations
    have rank 3 (Mz is a combination of Mx and My), so the minimum-norm solution is taken:
    equal thrusts, omega0 = sqrt(m g / (4 K_T)) (about 577.0 rad/s with the thesis values).
    PWM0 inverts each motor's RPM/V line (about 1632.4, 1655.1, 1617.0, 1632.9 us).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle; :class:`TrimError` when no positive thrusts balance it.
    z : float
        Height Z of the trim state (NED, negative up) [m].

    Returns
    -------
    Trim
        ``x`` (12,), ``omega`` (4,) [rad/s], ``pwm`` (4,) [us], ``thrust`` (4,) [N].
    """
    v = vehicle
    pos = v.rotor_positions
    M = np.vstack([np.ones(4), -pos[:, 1], pos[:, 0], v.yaw_sign * v.K_Q / v.K_T])
    rhs = np.array([v.mass * v.gravity, 0.0, 0.0, 0.0])
    T = np.linalg.pinv(M) @ rhs
    if np.abs(M @ T - rhs).max() > 1e-9 * rhs[0] or np.any(T <= 0):
        raise TrimError("no hover trim with positive thrusts for this rotor layout (the rotors cannot "
                        "balance the weight without a moment)")
    omega = np.sqrt(T / v.K_T)
    pwm = (omega / v.battery_voltage - v.rpmv_intercept) / v.rpmv_slope
    x = np.zeros(12)
    x[8] = z
    return Trim(x=x, omega=omega, pwm=pwm, thrust=T)
