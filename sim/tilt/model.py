"""Tilt-rotor model of the ALIV3: rotors 2 and 4 tilted by the swivel arms (thesis 2.2.1, 2.3.2, 5.2).

The thesis models the rotors untilted (2.5-2.6) and leaves the tilting rotors as future work (5.2:
"the components F_x and F_y are not null, being dependent of the angle that the rotors are
tilted"). This module adds them to the 12-state model of :mod:`sim.plant.model`.

Tilt angles (inputs, rad), vector ``a = [theta2, phi2, theta4, phi4]`` (nomenclature theta_i,
phi_i, i = 2, 4): the first servo turns swivel arm i about body y by theta_i (right-hand rule, as
the body pitch theta); the second servo turns the motor tube in the U-arm by phi_i about the
turned arm's x axis (as the body roll phi). The rotor frame is R_i = R_y(theta_i) R_x(phi_i), and

    thrust axis  d_i = R_i [0, 0, -1] = [-sin(theta_i) cos(phi_i), sin(phi_i), -cos(theta_i) cos(phi_i)]
    force        F_i = T_i d_i,                          T_i = K_T w_i^2
    hub          r_i = p_i + R_i h                      (p_i: rotor position of params.yaml, h: hub offset)
    moment       M_i = r_i x F_i - s_i Q_i d_i,          Q_i = K_Q w_i^2, s_i = yaw sign (+1 ccw, -1 cw
                                                         seen from above, sim.plant.params.spin_yaw_sign)

so the reaction torque tilts with the rotor (the thesis's "Q_i sin(theta_i)" terms, 2.21, 2.39).
Rotors 1 and 3 have d = [0, 0, -1]. At zero tilt F = [0, 0, -sum T], Mx = -sum y_i T_i,
My = sum x_i T_i, Mz = sum s_i Q_i = -Q1 + Q2 + Q3 - Q4: exactly :func:`sim.plant.model.dynamics`.

Sign against the thesis: its theta_i is positive "forward" (eq. 2.18: F_x = T_2 sin(theta_2) + ...),
i.e. theta_i(thesis) = -theta_i(here) in the forward case; in the yaw case (2.36-2.41) rotor 4 is
counted the other way, theta_4(thesis) = +theta_4(here). phi_i has the same sense (F_y = T sin(phi_i)).
The thesis's lever arm is d/2 in eqs. 2.5-2.87; here it is the rotor position (|p_i| = l).

Gyroscopic torques of the spinning rotors while the arms turn are neglected (no rotor inertia in
params.yaml), as is the inertia change of the swivel arms.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sim.plant.gps import gps_output
from sim.control.linearize import OUTPUT_NAMES, OUTPUT_UNITS, LinearModel
from sim.plant.equations import rigid_body
from sim.plant.model import STATE_NAMES, hover_trim, input_names, omega_line, stack_vehicles
from sim.plant.params import Vehicle
from sim.plant.sensors import measure
from sim.plant.swivel import TiltGeometry
from sim.tilt.equations import tilt_wrench

__all__ = ["TiltGeometry", "geometry_of", "servo_of", "TILT_NAMES", "TILT_INPUT_NAMES", "TILT_OUTPUT_NAMES",
           "TiltModel", "tilt_constants",
           "tilt_dynamics", "rotor_wrench", "TiltTrim", "solve_trim", "linearize_tilt", "levelled_trims",
           "TRIM_DEFAULTS"]

TILT_NAMES = ("theta2", "phi2", "theta4", "phi4")
TILT_INPUT_NAMES = ("PWM1", "PWM2", "PWM3", "PWM4") + TILT_NAMES
GPS_NAMES = ("X_gps", "Y_gps", "Z_gps", "VN_gps", "VE_gps", "VD_gps")
TILT_OUTPUT_NAMES = OUTPUT_NAMES + GPS_NAMES
TILT_OUTPUT_UNITS = OUTPUT_UNITS + ("m",) * 3 + ("m/s",) * 3




def geometry_of(vehicle: Vehicle, geom: "TiltGeometry | None" = None) -> "TiltGeometry":
    """``geom`` if given, else the vehicle's own (params.yaml ``vehicle.tilt``), else the defaults.

    Parameters
    ----------
    vehicle : Vehicle
        Its ``tilt`` attribute, if any, is the vehicle's own geometry.
    geom : TiltGeometry, optional
        Explicit geometry (wins).
    """
    return geom or getattr(vehicle, "tilt", None) or TiltGeometry()


def servo_of(vehicle: Vehicle, servo=None):
    """``servo`` if given, else the vehicle's (params.yaml ``vehicle.tilt.servo``), else Futaba S3003 at 4.8 V.

    Parameters
    ----------
    vehicle : Vehicle
        Its ``servo`` attribute, if any, is the vehicle's own servo.
    servo : ServoModel, optional
        Explicit servo (wins).
    """
    from sim.plant.servo import FUTABA_S3003

    return servo or getattr(vehicle, "servo", None) or FUTABA_S3003


def tilt_constants(vehicle: Vehicle, geom: TiltGeometry, tilt_reaction: bool = True, sign: float = 1.0) -> tuple:
    """The constants of :func:`sim.tilt.equations.tilt_wrench`: ``(pos (N, 3) [m], ys (N,) [N m s^2],
    KT [N s^2], hub (3,) [m], slot (N,) int, reaction, sgn)`` (that module's docstring).

    Parameters
    ----------
    vehicle : Vehicle
        Rotor positions, spins, K_T, K_Q.
    geom : TiltGeometry
        Which rotors tilt, and the hub offset [m].
    tilt_reaction, sign
        As in :func:`rotor_wrench`.
    """
    pos = np.asarray(vehicle.rotor_positions, dtype=float).reshape(-1, 3)
    ys = np.array([float(s) * vehicle.K_Q for s in vehicle.yaw_sign])
    slot = np.full(len(ys), -1, dtype=np.int64)
    for k, i in enumerate(geom.tilted):
        slot[i] = k
    return (pos, ys, float(vehicle.K_T), np.asarray(geom.hub_offset, dtype=float), slot, bool(tilt_reaction),
            float(sign))


def _wrench(omega, tilt, c):
    """``(F, M)`` (two lists of 3) of :func:`sim.tilt.equations.tilt_wrench` on the last axis of
    ``omega`` (..., N) and ``tilt`` (..., 4) (numpy or complex arrays)."""
    out = [0.0] * 6
    tilt_wrench([omega[..., i] for i in range(omega.shape[-1])], [tilt[..., k] for k in range(4)], *c, out)
    return out[:3], out[3:]


def rotor_wrench(omega, tilt, vehicle: Vehicle, geom: TiltGeometry | None = None,
                 tilt_reaction: bool = True, sign: float = 1.0):
    """Body force [N] and moment [N m] of the N rotors, tilt included (complex-safe, batched).

    Parameters
    ----------
    omega : array_like (..., N)
        Rotor speeds [rad/s].
    tilt : array_like (..., 4)
        [theta, phi] of the two tilted rotors [rad] (the ALIV3: [theta2, phi2, theta4, phi4]).
    vehicle : Vehicle
    geom : TiltGeometry, optional
        Default: the vehicle's (:func:`geometry_of`).
    tilt_reaction, sign
        Only for demonstrating wrong models in the tests: ``tilt_reaction=False`` keeps the
        reaction torque along body z, ``sign=-1`` flips the tilt angles.

    Returns
    -------
    F, M : ndarray (..., 3)
    """
    geom = geometry_of(vehicle, geom)
    F, M = _wrench(np.asarray(omega), np.asarray(tilt), tilt_constants(vehicle, geom, tilt_reaction, sign))
    F = np.stack(np.broadcast_arrays(*F), axis=-1)
    M = np.stack(np.broadcast_arrays(*M), axis=-1)
    return F, M


class TiltModel:
    """The 12-state rigid body of :mod:`sim.plant.equations` driven by tilted rotors.

    Parameters
    ----------
    vehicle : Vehicle
    geom : TiltGeometry, optional
        Default: the vehicle's (params.yaml ``vehicle.tilt``), else :class:`TiltGeometry`'s defaults.
    tilt_reaction, sign
        Passed to :func:`rotor_wrench` (deliberately wrong variants for tests only).
    """

    def __init__(self, vehicle: Vehicle, geom: TiltGeometry | None = None, *,
                 tilt_reaction: bool = True, sign: float = 1.0):
        self.vehicle = vehicle
        self.geom = geometry_of(vehicle, geom)
        self.tilt_reaction = tilt_reaction
        self.sign = sign
        self._c = tilt_constants(vehicle, self.geom, tilt_reaction, sign)
        p = stack_vehicles(vehicle)
        self._prm = p.prm[0]
        self._prm_list = [float(v) for v in p.prm[0]]

    def f(self, x, omega, tilt) -> np.ndarray:
        """dx/dt (..., 12) for states x (..., 12), rotor speeds [rad/s] (..., N), tilts [rad] (..., 4)."""
        x, omega, tilt = np.asarray(x), np.asarray(omega), np.asarray(tilt)
        F, M = _wrench(omega, tilt, self._c)
        out = [None] * 12
        rigid_body([x[..., k] for k in range(12)], F + M, self._prm, out)
        return np.stack(np.broadcast_arrays(*out), axis=-1)

    def f_scalar(self, x, omega, tilt) -> list:
        """dx/dt of one state on Python floats: the same functions as :meth:`f`."""
        FM = [0.0] * 6
        tilt_wrench(omega, tilt, *self._c, FM)
        out = [0.0] * 12
        rigid_body(x, FM, self._prm_list, out)
        return [float(v) for v in out]


def tilt_dynamics(x, omega, tilt, vehicle: Vehicle, geom: TiltGeometry | None = None) -> np.ndarray:
    """State derivative of the tilt-rotor model (see :class:`TiltModel`); SI units.

    Parameters
    ----------
    x : array_like (12,) or (N, 12)
        States (SI).
    omega : array_like (4,) or (N, 4)
        Rotor speeds [rad/s].
    tilt : array_like (4,) or (N, 4)
        [theta2, phi2, theta4, phi4] [rad].
    vehicle : Vehicle
        The vehicle.
    geom : TiltGeometry, optional
        Default :func:`geometry_of` the vehicle.
    """
    return TiltModel(vehicle, geom).f(x, omega, tilt)


# --------------------------------------------------------------------------- trim
class TiltTrim(NamedTuple):
    """Result of :func:`solve_trim`: rotor speeds [rad/s], thrusts [N], tilts [rad], residual [SI]."""

    omega: np.ndarray
    thrust: np.ndarray
    tilt: np.ndarray
    residual: float
    success: bool


def solve_trim(model: TiltModel, x, xdot_target, free_tilt=(), tied_tilt=(), fixed_tilt=None,
               equal_thrust=(), omega0=None) -> TiltTrim:
    """Numerical trim of the full model: rotor speeds and some tilts giving a wanted derivative.

    Solves f(x, w, a)[0:6] = xdot_target[0:6] (forces and moments) by ``scipy.optimize.least_squares``
    with the thesis's extra assumptions as residuals.

    Parameters
    ----------
    model : TiltModel
    x : array_like (12,)
        State of the motion (e.g. U = 1 m/s) [SI].
    xdot_target : array_like (6,)
        Wanted [dU, dV, dW, dP, dQ, dR] [m/s^2, rad/s^2].
    free_tilt : sequence of int
        Indices (into [theta2, phi2, theta4, phi4]) of tilts solved for.
    tied_tilt : sequence of (int, int, float)
        ``(j, k, c)``: tilt j = c * tilt k (e.g. theta2 = theta4).
    fixed_tilt : array_like (4,), optional
        Values of the tilts that are neither free nor tied [rad] (default 0).
    equal_thrust : sequence of (int, int)
        Pairs of rotor indices (0-3, dimensionless) with equal thrust (an assumption of the thesis,
        e.g. eq. 2.10).
    omega0 : array_like (4,), optional
        Initial guess [rad/s] (default: hover).

    Returns
    -------
    TiltTrim
    """
    from scipy.optimize import least_squares

    v = model.vehicle
    x = np.asarray(x, float)
    target = np.asarray(xdot_target, float)[:6]
    base_tilt = np.zeros(4) if fixed_tilt is None else np.asarray(fixed_tilt, float).copy()
    free = list(free_tilt)
    n = v.n_rotors
    w_h = math.sqrt(v.mass * v.gravity / (n * v.K_T))
    z0 = np.concatenate([np.full(n, 1.0) if omega0 is None else np.asarray(omega0) / w_h,
                         np.zeros(len(free))])
    scale = np.array([1, 1, 1, v.inertia[0], v.inertia[1], v.inertia[2]]) / (v.gravity)

    xl = x.tolist()

    def unpack(z):
        a = base_tilt.copy()
        a[free] = z[n:]
        for j, k, c in tied_tilt:
            a[j] = c * a[k]
        return z[:n] * w_h, a

    def res(z):
        w, a = unpack(z)
        r = (np.array(model.f_scalar(xl, w.tolist(), a.tolist())[:6]) - target) * scale
        extra = [(w[i] ** 2 - w[j] ** 2) / w_h ** 2 for i, j in equal_thrust]
        return np.concatenate([r, extra])

    sol = least_squares(res, z0, xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    w, a = unpack(sol.x)
    r = float(np.abs(model.f(x, w, a)[:6] - target).max())
    return TiltTrim(omega=w, thrust=v.K_T * w ** 2, tilt=a, residual=r, success=bool(r < 1e-8))


# --------------------------------------------------------------------------- linearisation
def _f_h(model: TiltModel, X, U):
    """f and outputs h = [11 outputs of sim.control.linearize, GPS 6] for x (k, 12), u = [PWM, tilt] (k, 8)."""
    v = model.vehicle
    n = v.n_rotors
    w = omega_line(U[:, :n], stack_vehicles(v))
    xdot = model.f(X, w, U[:, n:])
    m = measure(X, xdot, v.accel_position, v.gravity, v.sea_level_pressure, "thesis")
    y = np.concatenate([m["accel"], m["gyro"], m["mag"], m["baro_z"][:, None], X[:, 2:3],
                        gps_output(X)], axis=1)
    return xdot, y


def linearize_tilt(vehicle: Vehicle, geom: TiltGeometry | None = None, z: float = -1.0,
                   model: TiltModel | None = None, h: float = 1e-20) -> LinearModel:
    """Linear model at hover with 8 inputs [PWM1..4 (us), theta2, phi2, theta4, phi4 (rad)].

    Jacobians by complex step (exact to rounding, as :func:`sim.control.linearize.linearize`). Outputs:
    the 11 of :data:`sim.control.linearize.OUTPUT_NAMES` then GPS [X, Y, Z, VN, VE, VD].

    Parameters
    ----------
    vehicle : Vehicle
    geom : TiltGeometry, optional
    z : float
        Hover height, NED [m].
    model : TiltModel, optional
        A prebuilt model (e.g. a deliberately wrong variant).
    h : float
        Complex-step size.

    Returns
    -------
    LinearModel
        ``A`` (12, 12), ``B`` (12, 8), ``C`` (17, 12), ``D`` (17, 8); ``u0`` (8,) = [trim PWM, 0, 0, 0, 0].
    """
    model = model or TiltModel(vehicle, geom)
    trim = hover_trim(vehicle, z)
    x0, u0 = trim.x, np.concatenate([trim.pwm, np.zeros(4)])
    n, m = 12, vehicle.n_rotors + 4
    E = np.eye(n + m) * 1j * h
    fx, yx = _f_h(model, x0[None, :] + E[:, :n], u0[None, :] + E[:, n:])
    J, Jy = fx.imag.T / h, yx.imag.T / h
    return LinearModel(A=J[:, :n], B=J[:, n:], C=Jy[:, :n], D=Jy[:, n:], state_names=STATE_NAMES,
                       input_names=input_names(vehicle) + TILT_NAMES, output_names=TILT_OUTPUT_NAMES, x0=x0, u0=u0,
                       omega0=trim.omega, method="complex-step")


# --------------------------------------------------------------------------- levelled motions
#: default manoeuvres of :func:`levelled_trims` (SI; angles in rad)
TRIM_DEFAULTS = {"climb_dW": -1.0, "forward_U": 1.0, "forward_dU": 1.0, "lateral_dV": 1.0,
                 "lateral_phi": math.radians(15.0), "yaw_ddpsi": 1.0, "yaw_theta4": math.radians(2.0)}


def _row(motion, quantity, unit, ours, thesis, eq, note, tol=1e-6):
    diff = None if thesis is None else float(ours - thesis)
    rel = None if thesis is None else abs(diff) / max(abs(thesis), 1e-12)
    status = "info" if thesis is None else ("matches" if rel <= tol else "differs")
    return {"motion": motion, "quantity": quantity, "unit": unit, "ours": float(ours),
            "thesis": None if thesis is None else float(thesis), "difference": diff,
            "relative_difference": rel, "equation": eq, "status": status, "note": note}


def levelled_trims(vehicle: Vehicle, geom: TiltGeometry | None = None, settings: dict | None = None,
                   model: TiltModel | None = None) -> list:
    """Numerical trims of the levelled motions of thesis 2.3.2.1 against its closed forms.

    Every trim solves the full nonlinear model (:func:`solve_trim`) with the body level, using the
    thesis's own assumptions (equal thrusts for hover/climb, phi_2 = phi_4 for the lateral motion,
    theta_4 given for the yaw acceleration). The thesis's d is read as twice the arm: its
    equations use the lever d/2 for the rotor-CG distance l (2.6, 2.21, 2.39, 2.41).

    Parameters
    ----------
    vehicle : Vehicle
    geom : TiltGeometry, optional
    settings : dict, optional
        Overrides of :data:`TRIM_DEFAULTS`.
    model : TiltModel, optional

    Returns
    -------
    list of dict
        Rows ``motion, quantity, unit, ours, thesis, difference, relative_difference, equation,
        status, note``; ``thesis`` is the value of the printed expression, or None when the thesis
        prints none.
    """
    s = dict(TRIM_DEFAULTS, **(settings or {}))
    model = model or TiltModel(vehicle, geom)
    v = vehicle
    m, g, l, Re = v.mass, v.gravity, v.arm_length, v.K_Q / v.K_T
    d = 2.0 * l                                        # the thesis's d (its lever arm is d/2)
    drag = np.asarray(v.drag, float)
    x0 = hover_trim(v).x
    all_eq = [(0, 1), (0, 2), (0, 3)]
    rows = []
    # hover, eqs. 2.3-2.10
    tr = solve_trim(model, x0, np.zeros(6), equal_thrust=all_eq)
    rows.append(_row("hover", "T_i", "N", tr.thrust.mean(), m * g / 4, "2.10",
                     f"all four equal (2.10), spread {np.ptp(tr.thrust):.1e} N, residual {tr.residual:.1e}"))
    # climb, eqs. 2.11-2.17
    dW = s["climb_dW"]
    tr = solve_trim(model, x0, [0, 0, dW, 0, 0, 0], equal_thrust=all_eq)
    printed = (m * g - dW + drag[2] * x0[2]) / 4
    fixed = m * (g - dW) / 4
    rows.append(_row("climb", f"T_i at dW/dt = {dW:g} m/s^2", "N", tr.thrust.mean(), printed, "2.17",
                     "2.17 prints '- dW/dt' where the force balance m dW/dt = m g0 - sum T needs "
                     f"'- m dW/dt'; with m: {fixed:.6f} N (difference {tr.thrust.mean() - fixed:.1e} N)"))
    # forward, eqs. 2.18-2.23 (the thesis's solution is not printed)
    xf = x0.copy()
    xf[0] = s["forward_U"]
    Fx = m * s["forward_dU"] + drag[0] * xf[0]
    tr = solve_trim(model, xf, [s["forward_dU"], 0, 0, 0, 0, 0], free_tilt=[2], tied_tilt=[(0, 2, 1.0)],
                    equal_thrust=all_eq, omega0=None)
    th_cf = 2.0 * math.atan(Fx / (m * g))
    rows.append(_row("forward", f"theta2 = theta4 (thesis sign) at dU/dt = {s['forward_dU']:g} m/s^2",
                     "rad", -tr.tilt[0], None, "2.18-2.23",
                     "no closed form printed; eqs. 2.18 and 2.20 with T1 = T2 = T3 = T4 give "
                     f"theta = 2 atan((m dU/dt + D_x)/(m g0)) = {th_cf:.9f} rad "
                     f"(difference {-tr.tilt[0] - th_cf:.1e}); theta_i(thesis) = -theta_i(here)"))
    T_cf = m * g / (2 * (1 + math.cos(th_cf)))
    rows.append(_row("forward", "T_i", "N", tr.thrust.mean(), None, "2.18-2.23",
                     f"closed form from 2.18/2.20 with equal thrusts: m g0 / (2 (1 + cos theta)) = {T_cf:.6f} N"))
    # lateral, eqs. 2.25-2.35 (phi2 = phi4 given)
    dV, ph = s["lateral_dV"], s["lateral_phi"]
    tr = solve_trim(model, x0, [0, dV, 0, 0, 0, 0], fixed_tilt=[0, ph, 0, ph])
    Fy = m * dV + drag[1] * x0[1]
    rows.append(_row("lateral", f"T2 = T4 at phi2 = phi4 = {math.degrees(ph):g} deg", "N", tr.thrust[1],
                     Fy / (2 * math.sin(ph)), "2.34",
                     f"T2 - T4 = {tr.thrust[1] - tr.thrust[3]:.1e} N"))
    rows.append(_row("lateral", "T1 = T3", "N", tr.thrust[0], m * g / 2 - Fy / (2 * math.tan(ph)), "2.35",
                     f"T1 - T3 = {tr.thrust[0] - tr.thrust[2]:.1e} N"))
    # yaw acceleration, eqs. 2.36-2.47 (theta4 given; thesis theta2 = -theta2 here, theta4 = +theta4)
    dd, t4 = s["yaw_ddpsi"], s["yaw_theta4"]
    Iz = v.inertia[2]
    w0 = np.sqrt(np.array([0.35, 0.12, 0.35, 0.12]) * m * g / v.K_T)
    tr = solve_trim(model, x0, [0, 0, 0, 0, 0, dd], free_tilt=[0], fixed_tilt=[0, 0, t4, 0], omega0=w0)
    th2 = -tr.tilt[0]
    tan4 = math.tan(t4)
    tan2_p = d * tan4 / (4 * Re * tan4 + d)
    tan2_l = l * tan4 / (4 * Re * tan4 + l)
    rows.append(_row("yaw", f"tan(theta2) (thesis sign) at theta4 = {math.degrees(t4):g} deg", "1",
                     math.tan(th2), tan2_p, "2.44",
                     f"holds with d = 2 l = {d:g} m (the lever d/2 of 2.39, 2.41); with d = l (the "
                     f"nomenclature's 'distance from the rotors to the CG') it would give {tan2_l:.6f}"))
    T2_p = Iz * dd / (Re - Re * d / (4 * Re * tan4 + d) + d * tan4 / (4 * Re * tan4 + d) * d)
    c2 = math.cos(math.atan(tan2_p))
    rows.append(_row("yaw", f"T2 at d2psi/dt2 = {dd:g} rad/s^2", "N", tr.thrust[1], T2_p, "2.45",
                     f"2.45 as printed is T2 cos(theta2): T2 = {T2_p / c2:.6f} N once divided by "
                     f"cos(theta2) = {c2:.6f} (writing 2.41 in tan(theta2) divides it by cos(theta2); "
                     "2.45 drops that factor)"))
    s2, s4 = math.sin(math.atan(tan2_p)), math.sin(t4)
    T4_p = T2_p * s2 / s4
    rows.append(_row("yaw", "T4", "N", tr.thrust[3], T4_p, "2.46",
                     "2.46 (T4 = T2 sin theta2 / sin theta4) holds with our T2 "
                     f"({tr.thrust[1] * math.sin(th2) / s4:.6f} N); the printed chain inherits 2.45's cos(theta2)"))
    T1_p = 0.5 * (m * g - T2_p * c2 - T4_p * math.cos(t4))
    rows.append(_row("yaw", "T1 = T3", "N", tr.thrust[0], T1_p, "2.47",
                     "2.47 holds with our T2, T4 "
                     f"({0.5 * (m * g - tr.thrust[1] * math.cos(th2) - tr.thrust[3] * math.cos(t4)):.6f} N); "
                     "the printed chain inherits 2.45's cos(theta2)"))
    return rows
