"""The effectiveness (allocation) matrix of N rotors: rotor speeds squared -> body wrench.

A rotor i at hub position r_i [m] (body FRD, from the CG) with unit thrust axis d_i (body FRD; an
untilted rotor pushes up, d = [0, 0, -1]) and reaction-torque sign s_i (+1 ccw, -1 cw seen from above,
:func:`sim.plant.params.spin_yaw_sign`) gives, with T_i = K_T w_i^2 and Q_i = K_Q w_i^2,

    F_i = T_i d_i,        M_i = r_i x F_i - s_i Q_i d_i

(the reaction torque acts along the thrust axis, so it tilts with the rotor). Stacked, the body wrench
[Fx, Fy, Fz, Mx, My, Mz] = E w^2 with E of shape (6, N):

    E[:3, i] = K_T d_i,    E[3:, i] = K_T r_i x d_i - s_i K_Q d_i

For untilted rotors this is the thesis's Fz = -sum T_i, Mx = -sum y_i T_i, My = sum x_i T_i,
Mz = sum s_i Q_i (eq. 2.8 with the ALIV3's spins). The same matrix, in the form PX4's control
allocation and RotorPy describe a vehicle (positions, axes, spins, one K_T and K_Q), is used by the
identification hover, the trim, the linearisation, every simulator loop and the exports.
"""
from __future__ import annotations

import numpy as np

__all__ = ["UP", "effectiveness", "hover_thrusts", "HoverSolution"]

#: Thrust axis of an untilted rotor in body FRD (z down): thrust pushes up.
UP = (0.0, 0.0, -1.0)


def effectiveness(positions, yaw_sign, K_T, K_Q, axes=None) -> np.ndarray:
    """Effectiveness matrix E (6, N): body wrench [Fx, Fy, Fz, Mx, My, Mz] [N, N m] = E @ w^2 [rad^2/s^2].

    Parameters
    ----------
    positions : array_like (N, 3)
        Rotor hubs in body FRD from the CG [m].
    yaw_sign : array_like (N,)
        Reaction-torque sign per rotor (+1 ccw, -1 cw seen from above).
    K_T, K_Q : float or array_like (N,)
        Thrust and rotor-torque constants [N s^2/rad^2], [N m s^2/rad^2] (one per rotor allowed).
    axes : array_like (N, 3), optional
        Unit thrust axes in body FRD (default every rotor :data:`UP`); normalised here.

    Returns
    -------
    ndarray (6, N)
    """
    r = np.asarray(positions, dtype=float)
    n = r.shape[0]
    if r.shape != (n, 3) or n < 1:
        raise ValueError(f"positions must be (N, 3), got {r.shape}")
    d = np.broadcast_to(np.asarray(UP if axes is None else axes, dtype=float), (n, 3))
    norm = np.linalg.norm(d, axis=1)
    if np.any(norm <= 0):
        raise ValueError("a thrust axis is the zero vector")
    d = d / norm[:, None]
    s = np.broadcast_to(np.asarray(yaw_sign, dtype=float), (n,))
    kt = np.broadcast_to(np.asarray(K_T, dtype=float), (n,))
    kq = np.broadcast_to(np.asarray(K_Q, dtype=float), (n,))
    E = np.empty((6, n))
    E[:3] = (kt[:, None] * d).T
    E[3:] = (kt[:, None] * np.cross(r, d) - (s * kq)[:, None] * d).T
    return E


class HoverSolution:
    """Rotor thrusts that hold the vehicle level in hover, with how they were chosen.

    Attributes
    ----------
    thrust : ndarray (N,)
        Thrust per rotor [N] (along its own axis).
    method : str
        ``'unique'`` (as many independent constraints as rotors), ``'least-norm'`` (more rotors than
        independent constraints: the smallest sum of squared thrusts, which for a symmetric layout is
        the equal share) — the statement reported with the hover.
    residual : float
        Largest |E_T T - target| over the constraints [N or N m] (0 when the vehicle can hover).
    rank : int
        Rank of the constraint matrix.
    """

    def __init__(self, thrust, method: str, residual: float, rank: int):
        self.thrust = np.asarray(thrust, dtype=float)
        self.method = method
        self.residual = float(residual)
        self.rank = int(rank)

    @property
    def balanced(self) -> bool:
        """True when the thrusts balance the weight and every moment (to 1e-9 of the weight)."""
        return bool(self.residual <= 1e-9 * max(1.0, float(np.abs(self.thrust).sum())))

    @property
    def positive(self) -> bool:
        """True when every rotor pushes (thrust > 0)."""
        return bool(np.all(self.thrust > 0))


def hover_thrusts(E: np.ndarray, K_T, weight: float) -> HoverSolution:
    """Thrusts T (N,) [N] for a level hover: total vertical force = ``weight``, Mx = My = Mz = 0.

    The constraints are the rows Fz, Mx, My, Mz of the effectiveness matrix per unit thrust
    (``E / K_T``), with Fz = -weight (body z down). With N rotors and rank r of these four rows the
    thrusts are unique when r = N; for N > r the least-norm solution (Moore-Penrose) is taken, which
    for a symmetric layout is the equal share. Fx and Fy are left to the attitude (untilted vehicles
    have none).

    Parameters
    ----------
    E : ndarray (6, N)
        Effectiveness matrix (:func:`effectiveness`).
    K_T : float or array_like (N,)
        Thrust constants used to build ``E`` [N s^2/rad^2].
    weight : float
        m g [N].

    Returns
    -------
    HoverSolution
    """
    E = np.asarray(E, dtype=float)
    n = E.shape[1]
    A = E[2:] / np.broadcast_to(np.asarray(K_T, dtype=float), (n,))   # rows Fz, Mx, My, Mz per newton
    rhs = np.array([-float(weight), 0.0, 0.0, 0.0])
    T = np.linalg.pinv(A) @ rhs
    rank = int(np.linalg.matrix_rank(A))
    method = "unique" if rank == n else "least-norm"
    return HoverSolution(T, method, float(np.abs(A @ T - rhs).max()), rank)
