"""Nonlinear rigid-body model of a multirotor with N rotors (thesis 2.3.3-2.3.4, 2.5, 2.6.3).

State (12): X = [U, V, W, P, Q, R, X, Y, Z, phi, theta, psi]
    body velocity [m/s], body rates [rad/s], NED position [m], ZYX Euler angles [rad].
Input: rotor speeds omega [rad/s] (N), obtained from PWM [us] by the motor chain.

The equations themselves are in :mod:`sim.plant.equations` (written once: compiled, on numpy rows or
complex); the rotors enter through the effectiveness matrix of :mod:`sim.plant.allocation`. For the
ALIV3 (untilted rotors on a '+') that is thrust T_i = K_T w_i^2 along -z_body (2.109),
Mz = sum(yaw_sign_i K_Q w_i^2) = -Q1 + Q2 + Q3 - Q4, Mx = -sum(y_i T_i), My = sum(x_i T_i).
No aerodynamic drag (thesis assumption) unless ``Vehicle.drag`` is non-zero (linear, body axes).
This module adds the batch layout (:class:`VehicleStack`), the static motor chain and the trim.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np


class TrimError(ValueError):
    """The vehicle has no hover trim (no positive rotor thrusts balance weight and moments)."""

from sim.plant import equations
from sim.plant.allocation import hover_thrusts
from sim.plant.equations import NPRM
from sim.plant.params import Vehicle

__all__ = [
    "STATE_NAMES", "STATE_UNITS", "STATE_COLUMNS", "INPUT_NAMES", "MotorOptions", "Trim",
    "rotation_matrix", "dynamics", "rotor_forces", "omega_line", "motor_command", "hover_trim",
    "VehicleStack", "stack_vehicles", "state_derivative", "input_names", "trim_limits", "TrimError",
]

STATE_NAMES = ("U", "V", "W", "P", "Q", "R", "X", "Y", "Z", "phi", "theta", "psi")
STATE_UNITS = ("m/s",) * 3 + ("rad/s",) * 3 + ("m",) * 3 + ("rad",) * 3
STATE_COLUMNS = tuple(f"{n}_{u.replace('/', '_')}" for n, u in zip(STATE_NAMES, STATE_UNITS))
INPUT_NAMES = ("PWM1", "PWM2", "PWM3", "PWM4")


def input_names(vehicle: Vehicle) -> tuple[str, ...]:
    """``PWM<id>`` for each rotor (:data:`INPUT_NAMES` for the ALIV3).

    Parameters
    ----------
    vehicle : Vehicle
        Source of the rotor ids.
    """
    return tuple(f"PWM{i}" for i in vehicle.rotor_ids)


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
    """Per-vehicle parameters stacked along a leading batch axis (N vehicles, each with the same rotor count).

    Attributes
    ----------
    n, n_rot : int
        Vehicles and rotors per vehicle.
    E : ndarray (N, 6, n_rot)
        Effectiveness matrices (:mod:`sim.plant.allocation`).
    prm : ndarray (N, NPRM)
        Constants of :mod:`sim.plant.equations` (:data:`~sim.plant.equations.PRM_NAMES`).
    g, inv_tau : ndarray (N,)
        Gravity [m/s^2]; 1/tau [1/s] (inf when tau = 0: no lag possible).
    slope, icpt : ndarray (N, n_rot); volt, pwm_min, pwm_max, dead, quant : ndarray (N, 1)
        Motor chain (RPM/V lines, battery voltage, PWM limits, dead zone, quantiser) [us, V].

    Parameters
    ----------
    vehicles : sequence of Vehicle
        At least one (ValueError otherwise), all with the same number of rotors.
    """

    def __init__(self, vehicles: Sequence[Vehicle]):
        vs = list(vehicles)
        if not vs:
            raise ValueError("need at least one vehicle")
        counts = {v.n_rotors for v in vs}
        if len(counts) != 1:
            raise ValueError(f"vehicles of one batch must have the same rotor count, got {sorted(counts)}")
        self.vehicles = vs
        self.n = len(vs)
        self.n_rot = counts.pop()
        a = lambda f: np.array([f(v) for v in vs], dtype=float)  # noqa: E731
        self.g = a(lambda v: v.gravity)
        tau = a(lambda v: v.tau)
        self.inv_tau = np.where(tau > 0, 1.0 / np.where(tau > 0, tau, 1.0), np.inf)
        self.E = np.ascontiguousarray(a(lambda v: v.effectiveness))
        drag = a(lambda v: v.drag) / a(lambda v: v.mass)[:, None]
        prm = np.empty((self.n, NPRM))
        prm[:, 0] = 1.0 / a(lambda v: v.mass)
        prm[:, 1] = self.g
        prm[:, 2:5] = a(lambda v: v.inertia)
        prm[:, 5:8] = drag
        prm[:, 8] = np.where(np.isfinite(self.inv_tau), self.inv_tau, 0.0)
        self.prm = prm
        # motor chain, shapes (N, n_rot) / (N, 1)
        self.slope = a(lambda v: v.rpmv_slope)
        self.icpt = a(lambda v: v.rpmv_intercept)
        self.volt = a(lambda v: v.battery_voltage)[:, None]
        self.pwm_min = a(lambda v: v.pwm_min)[:, None]
        self.pwm_max = a(lambda v: v.pwm_max)[:, None]
        self.dead = a(lambda v: v.dead_zone)[:, None]
        self.quant = a(lambda v: v.quantization)[:, None]

    def rows(self):
        """(E (6, n_rot, N), prm (NPRM, N)): the constants laid out for the equations on numpy rows."""
        return np.transpose(self.E, (1, 2, 0)), self.prm.T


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
def state_derivative(x, omega, p: VehicleStack):
    """dx/dt (12, B) on numpy rows: the equations of :mod:`sim.plant.equations` (complex allowed).

    Parameters
    ----------
    x : array (12, B) or (12,)
        States (SI), one column per vehicle (or per evaluation point).
    omega : array (n_rot, B) or (n_rot,)
        Rotor speeds [rad/s].
    p : VehicleStack
        B vehicles, or one whose constants are broadcast over the B columns.
    """
    E, prm = p.rows()
    if p.n == 1:
        E, prm = E[..., 0], prm[:, 0]
    F = [None] * 6
    out = [None] * 12
    equations.rotor_wrench(omega, E, p.n_rot, F)
    equations.rigid_body(x, F, prm, out)
    return np.stack(np.broadcast_arrays(*out), axis=0)


def dynamics(x, omega, vehicle: Vehicle | VehicleStack) -> np.ndarray:
    """State derivative f(x, omega) of the nonlinear model (eqs. 2.89-2.96, :mod:`sim.plant.equations`).

    Parameters
    ----------
    x : array_like (..., 12)
        States [U, V, W, P, Q, R, X, Y, Z, phi, theta, psi] (SI). Complex input is allowed
        (complex-step differentiation).
    omega : array_like (..., N)
        Rotor speeds [rad/s], one per rotor of the vehicle.
    vehicle : Vehicle or VehicleStack
        One vehicle (broadcast over the batch) or a stack whose N matches the leading axis.

    Returns
    -------
    ndarray (..., 12)
        dx/dt in SI units.
    """
    p = vehicle if isinstance(vehicle, VehicleStack) else stack_vehicles(vehicle)
    x = np.asarray(x)
    omega = np.asarray(omega)
    xr = np.moveaxis(x, -1, 0)
    wr = np.moveaxis(omega, -1, 0)
    return np.moveaxis(state_derivative(xr, wr, p), 0, -1)


def rotor_forces(omega, vehicle: Vehicle):
    """Thrusts T_i [N] and body moments [Mx, My, Mz] [N m] for rotor speeds omega (..., N).

    Parameters
    ----------
    omega : (..., N) array_like
        Rotor speeds [rad/s].
    vehicle : Vehicle
        Source of the effectiveness matrix (:attr:`Vehicle.effectiveness`).
    """
    omega = np.asarray(omega, dtype=float)
    T = rotor_thrust_constants(vehicle) * omega ** 2
    M = (omega ** 2) @ vehicle.effectiveness[3:].T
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
def rotor_thrust_constants(vehicle: Vehicle) -> np.ndarray:
    """K_T of each rotor (N,) [N s^2/rad^2]: K_T x ``rotor_thrust_scale`` (K_T for all when it is None).

    Parameters
    ----------
    vehicle : Vehicle
        Source of K_T [N s^2/rad^2] and the per-rotor factors [1].
    """
    f = vehicle.rotor_thrust_scale
    return np.full(vehicle.n_rotors, vehicle.K_T) if f is None else vehicle.K_T * np.asarray(f, float)


def hover_trim(vehicle: Vehicle, z: float = -1.0) -> Trim:
    """Hover equilibrium at NED height ``z`` [m] (default -1 m, thesis X0).

    The thrusts solve Fz = -m g, Mx = My = Mz = 0 on the effectiveness matrix
    (:func:`sim.plant.allocation.hover_thrusts`): unique when the four constraints have rank N,
    else the least-norm solution (for the ALIV3 they have rank 3 — Mz is a combination of Mx and My —
    and it gives equal thrusts, omega0 = sqrt(m g / (4 K_T)), about 577.0 rad/s with the thesis
    values). PWM0 inverts each motor's RPM/V line (about 1632.4, 1655.1, 1617.0, 1632.9 us).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle; :class:`TrimError` when no positive thrusts balance it.
    z : float
        Height Z of the trim state (NED, negative up) [m].

    Returns
    -------
    Trim
        ``x`` (12,), ``omega`` (N,) [rad/s], ``pwm`` (N,) [us], ``thrust`` (N,) [N].
    """
    v = vehicle
    kt = rotor_thrust_constants(v)
    sol = hover_thrusts(v.effectiveness, kt, v.mass * v.gravity)
    if not sol.balanced or not sol.positive:
        bad = [i for i, T in zip(v.rotor_ids, sol.thrust) if T <= 0]
        why = (f"rotor(s) {', '.join(bad)} would have to pull" if sol.balanced else
               "the rotors cannot balance the weight without a moment")
        raise TrimError(f"no hover trim with positive thrusts for this rotor layout ({why})")
    T = sol.thrust
    omega = np.sqrt(T / kt)
    pwm = (omega / v.battery_voltage - v.rpmv_intercept) / v.rpmv_slope
    x = np.zeros(12)
    x[8] = z
    return Trim(x=x, omega=omega, pwm=pwm, thrust=T)


def trim_limits(vehicle: Vehicle, trim: Trim) -> list[str]:
    """Rotors whose trim PWM lies outside [dead_zone, pwm_max] [us], as sentences (empty: all inside).

    Parameters
    ----------
    vehicle : Vehicle
        Source of the dead zone and pwm_max [us].
    trim : Trim
        From :func:`hover_trim`.
    """
    out = []
    for rid, u in zip(vehicle.rotor_ids, trim.pwm):
        if not u >= vehicle.dead_zone:
            out.append(f"rotor {rid}: hover PWM {u:.0f} us below the dead zone {vehicle.dead_zone:.0f} us")
        elif not u <= vehicle.pwm_max:
            out.append(f"rotor {rid}: hover PWM {u:.0f} us above pwm_max {vehicle.pwm_max:.0f} us")
    return out
