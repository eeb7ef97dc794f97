"""Controllers of the realistic loop (thesis 4.3.2) and their designs.

:func:`design_realistic` is the thesis's discrete 6-state LQR of eqs. 4.24-4.25 (``lqrd`` at 50 Hz) on
X = [W, P, Q, Z, phi, theta] [m/s, rad/s, rad/s, m, rad, rad]; :func:`design_lqi` adds integral
action on Z, phi, theta. The controllers implement :class:`sim.protocols.Controller`:
:class:`StateFeedbackLQR` (u = u0 - K (X_hat - X_ref)), :class:`IntegralLQR` (with a clamped
integrator as anti-windup) and :class:`RowSplitController` (several controllers in one batch);
:func:`make_controller` builds one by name. The loop that flies them is :mod:`sim.analysis.closedloop`.
"""
from __future__ import annotations

import numpy as np

from sim.control.laws import feedback_rows, integrate_clamped
from sim.control.lqr import lqi_design, lqr, lqrd
from sim.control.linearize import linearize, reduce_to_6
from sim.plant.model import hover_trim
from sim.plant.params import Vehicle

__all__ = ["Q_REALISTIC", "R_REALISTIC", "CTRL_RATE", "QI_LQI", "LQI_CLAMP_US", "LQI_ROWS", "CONTROLLERS",
           "design_realistic", "design_lqi", "StateFeedbackLQR", "IntegralLQR", "RowSplitController",
           "make_controller"]

#: eq. 4.24-4.25
Q_REALISTIC = (1.0, 100.0, 100.0, 400.0, 250.0, 250.0)
R_REALISTIC = 0.01
#: controller (and sensor) rate of the realistic loop [Hz]
CTRL_RATE = 50.0
#: integrated states of the LQI: Z, phi, theta (indices in [W, P, Q, Z, phi, theta])
LQI_ROWS = (3, 4, 5)
#: LQI weights of the integrals of the Z, phi, theta errors [1/(m^2 s^2), 1/(rad^2 s^2)] (beside Q eq. 4.24)
QI_LQI = (100.0, 250.0, 250.0)
#: anti-windup: each integral is clamped so that its PWM contribution stays within this [us]
LQI_CLAMP_US = 100.0
#: controllers the stages can fly
CONTROLLERS = ("thesis_lqr", "lqi")


# =========================================================================== design
def design_realistic(vehicle: Vehicle, Q=Q_REALISTIC, R=R_REALISTIC, Ts: float = 1.0 / CTRL_RATE) -> dict:
    """Trim and the 6-state LQR of eqs. 4.24-4.25 (``lqrd`` at ``Ts``, and the continuous one).

    Parameters
    ----------
    vehicle : Vehicle
        The design (nominal) vehicle.
    Q : sequence of 6 float
        State weights of [W, P, Q, Z, phi, theta] (in the squared inverse state units).
    R : float or sequence of 4 float
        Input weight(s) [1/us^2].
    Ts : float
        Controller period [s].

    Returns
    -------
    dict
        ``K`` (4, 6) discrete gain [us per state unit], ``u0`` (4,) trim PWM [us],
        ``poles_discrete`` [-], ``poles_continuous`` [rad/s] (complex arrays), ``K_continuous``, ``Q``,
        ``R``, ``Ts`` [s], ``A6``, ``B6`` (the linear 6-state model).
    """
    trim = hover_trim(vehicle)
    lin6 = reduce_to_6(linearize(vehicle))
    Qm = np.diag(np.asarray(Q, float))
    Rm = np.eye(lin6.B.shape[1]) * float(R) if np.ndim(R) == 0 else np.diag(np.asarray(R, float))
    d = lqrd(lin6.A, lin6.B, Qm, Rm, Ts)
    c = lqr(lin6.A, lin6.B, Qm, Rm)
    return {"K": d.K, "u0": trim.pwm, "poles_discrete": d.poles, "poles_continuous": c.poles,
            "K_continuous": c.K, "Q": np.diag(Qm).tolist(), "R": np.diag(Rm).tolist(), "Ts": Ts,
            "A6": lin6.A, "B6": lin6.B}


def design_lqi(vehicle: Vehicle, Q=Q_REALISTIC, R=R_REALISTIC, Qi=QI_LQI, Ts: float = 1.0 / CTRL_RATE,
               clamp_us: float = LQI_CLAMP_US) -> dict:
    """LQR with integral action on Z, phi, theta beside the thesis's 6-state design.

    The 6-state model [W, P, Q, Z, phi, theta] is augmented with xi = int [Z - Z_ref, phi, theta] dt and
    designed with the thesis's Q, R (eq. 4.24) plus ``Qi`` on the integrals, discretised exactly like
    the proportional design (``lqrd``, Van Loan, at ``Ts``; :func:`sim.control.lqr.lqi_design`).

    Parameters
    ----------
    vehicle : Vehicle
        Design (nominal) vehicle.
    Q, R : sequence of 6 float; float or sequence of 4 float
        As in :func:`design_realistic` (R [1/us^2]).
    Qi : sequence of 3 float
        Weights of the Z, phi, theta integrals [1/(m^2 s^2), 1/(rad^2 s^2)].
    Ts : float
        Controller period [s].
    clamp_us : float
        Anti-windup: |Ki[:, j] xi_j| <= ``clamp_us`` for every motor [us].

    Returns
    -------
    dict
        ``Kx`` (4, 6) [us per state unit], ``Ki`` (4, 3) [us per state unit and s], ``u0`` (4,) [us],
        ``xi_max`` (3,) clamp of the integrals [m s, rad s, rad s], ``poles_discrete`` (design model),
        ``poles_implemented`` (rectangle-rule integrator) [-], ``Q``, ``Qi``, ``R``, ``Ts`` [s],
        ``clamp_us``.
    """
    trim = hover_trim(vehicle)
    lin6 = reduce_to_6(linearize(vehicle))
    Qm = np.diag(np.asarray(Q, float))
    Rm = np.eye(lin6.B.shape[1]) * float(R) if np.ndim(R) == 0 else np.diag(np.asarray(R, float))
    d = lqi_design(lin6.A, lin6.B, Qm, Rm, [float(q) for q in Qi], Ts, LQI_ROWS)
    xi_max = float(clamp_us) / np.max(np.abs(d.Ki), axis=0)
    return {"Kx": d.Kx, "Ki": d.Ki, "u0": trim.pwm, "xi_max": xi_max, "poles_discrete": d.poles,
            "poles_implemented": d.poles_implemented, "Q": np.diag(Qm).tolist(), "Qi": [float(q) for q in Qi],
            "R": np.diag(Rm).tolist(), "Ts": Ts, "clamp_us": float(clamp_us)}


# =========================================================================== controllers (sim.protocols.Controller)
class StateFeedbackLQR:
    """u = u0 - K (X_hat - X_ref), non-finite error entries taken as 0 (implements ``Controller``).

    Parameters
    ----------
    K : (4, 6)
        Discrete LQR gain [us per state unit].
    u0 : (4,) or (N, 4)
        Trim PWM [us] (of the design vehicle).
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "state_feedback"

    def __init__(self, K, u0):
        self.K = np.asarray(K, float)
        self.u0 = np.asarray(u0, float)

    def reset(self, n: int) -> None:
        """Stateless: nothing to reset."""

    def update(self, t: float, x_est, reference) -> np.ndarray:
        """PWM (N, 4) [us] for the estimate ``x_est`` (N, 6) and ``reference`` (6,) (same units)."""
        e = x_est - reference
        e = np.where(np.isfinite(e), e, 0.0)
        return feedback_rows(e, self.K, self.u0)


class IntegralLQR:
    """LQR with integral action (LQI) on Z, phi, theta; implements :class:`sim.protocols.Controller`.

    u_k = u0 - Kx e_k - Ki xi_k, then xi_(k+1) = clip(xi_k + Ts e_k[Z, phi, theta], -xi_max, xi_max)
    with e = X_hat - X_ref (non-finite entries taken as 0, so they are not integrated). The clamp is
    the anti-windup: no integral can command more than ``clamp_us`` on any motor.

    Parameters
    ----------
    Kx : (4, 6)
        State gain [us per state unit].
    Ki : (4, 3)
        Integral gain [us per (state unit s)].
    u0 : (4,) or (N, 4)
        Trim PWM [us] (of the design vehicle).
    Ts : float
        Controller period [s].
    xi_max : (3,)
        Clamp of the integrals [m s, rad s, rad s].
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "lqi"

    def __init__(self, Kx, Ki, u0, Ts: float, xi_max):
        self.Kx, self.Ki = np.asarray(Kx, float), np.asarray(Ki, float)
        self.u0 = np.asarray(u0, float)
        self.Ts = float(Ts)
        self.xi_max = np.asarray(xi_max, float)
        self.xi = None

    @classmethod
    def from_design(cls, d: dict) -> "IntegralLQR":
        """From :func:`design_lqi`'s dict."""
        return cls(d["Kx"], d["Ki"], d["u0"], d["Ts"], d["xi_max"])

    def reset(self, n: int) -> None:
        """Integrals back to zero for ``n`` vehicles."""
        self.xi = np.zeros((int(n), len(LQI_ROWS)))

    def update(self, t: float, x_est, reference) -> np.ndarray:
        """PWM (N, 4) [us] for ``x_est`` (N, 6) and ``reference`` (6,) (same units); advances xi."""
        e = x_est - reference
        e = np.where(np.isfinite(e), e, 0.0)
        if self.xi is None or self.xi.shape[0] != e.shape[0]:
            self.reset(e.shape[0])
        u = feedback_rows(np.hstack([e, self.xi]), np.hstack([self.Kx, self.Ki]), self.u0)
        xi = self.xi.T.copy()
        integrate_clamped(xi, e.T, LQI_ROWS, self.Ts, self.xi_max, len(LQI_ROWS))
        self.xi = np.ascontiguousarray(xi.T)
        return u


class RowSplitController:
    """Several controllers in one batch: rows ``parts[k][0]`` are flown by ``parts[k][1]``.

    Implements :class:`sim.protocols.Controller`; each part sees only its rows (so a row's command does
    not depend on the other rows), which lets one vectorised run compare controllers on the same
    vehicles and noise.

    Parameters
    ----------
    parts : sequence of (index array or slice, Controller)
        Disjoint row sets covering all N rows.
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "row_split"

    def __init__(self, parts):
        self.parts = [(p if isinstance(p, slice) else np.asarray(p, int), c) for p, c in parts]

    def reset(self, n: int) -> None:
        """Reset every part for its own number of rows."""
        for rows, c in self.parts:
            c.reset(len(range(n)[rows]) if isinstance(rows, slice) else len(rows))

    def update(self, t: float, x_est, reference) -> np.ndarray:
        """PWM (N, n_rotors) [us]; ``reference`` (6,) or (N, 6)."""
        out = None
        ref = np.asarray(reference, float)
        for rows, c in self.parts:
            u = c.update(t, x_est[rows], ref[rows] if ref.ndim == 2 else ref)
            if out is None:
                out = np.empty((x_est.shape[0], u.shape[-1]))
            out[rows] = u
        return out


def make_controller(name: str, design: dict, design_lqi_: dict | None = None):
    """The controller ``name`` ('thesis_lqr' or 'lqi') from :func:`design_realistic` / :func:`design_lqi`.

    Parameters
    ----------
    name : str
        'thesis_lqr' (:class:`StateFeedbackLQR`) or 'lqi' (:class:`IntegralLQR`); any other raises
        ValueError.
    design : dict
        From :func:`design_realistic` (``K``, ``u0``); used by 'thesis_lqr'.
    design_lqi_ : dict, optional
        From :func:`design_lqi`; required by 'lqi' (ValueError without it).
    """
    if name == "thesis_lqr":
        return StateFeedbackLQR(design["K"], design["u0"])
    if name == "lqi":
        if design_lqi_ is None:
            raise ValueError("the LQI needs design_lqi(...)")
        return IntegralLQR.from_design(design_lqi_)
    raise ValueError(f"unknown controller {name!r} (known: {CONTROLLERS})")
