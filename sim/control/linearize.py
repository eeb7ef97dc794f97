"""Linearisation around hover and structural analysis (thesis 4.1.1-4.1.2, Appendix C).

Jacobians are computed by complex step (exact to rounding: f(x + i h e)/h, no subtraction), or in
closed form (``method='analytic'``). Finite differences are offered only to show the trap of
docs/numerics.md: they lift the two zero singular values of the controllability matrix to ~1e-12 and a
default rank tolerance then reports 12 instead of 10.

Outputs (11, thesis 2.6.1 and Appendix C): Y = [ax, ay, az, gx, gy, gz, Nx, Ny, Nz, Z, W]
(accelerometer [m/s^2] with the thesis model, gyroscope [rad/s], compass [1], barometric Z [m],
vertical velocity [m/s]). The 6-state model keeps X = [W, P, Q, Z, phi, theta] and
Y = [ax, ay, gx, gy, Z, W] (the row order printed in Appendix C; the text of 4.3 lists W before Z).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from sim.plant.model import STATE_NAMES, hover_trim, input_names, omega_line, stack_vehicles, state_derivative
from sim.plant.params import Vehicle
from sim.plant.sensors import measure

__all__ = ["LinearModel", "RankInfo", "KalmanDecomposition", "linearize", "reduce_to_6",
           "rank_info", "controllability", "observability", "kalman_decomposition",
           "OUTPUT_NAMES", "OUTPUT_UNITS", "STATES6", "OUTPUTS6"]

OUTPUT_NAMES = ("ax", "ay", "az", "gx", "gy", "gz", "Nx", "Ny", "Nz", "Z", "W")
OUTPUT_UNITS = ("m/s^2",) * 3 + ("rad/s",) * 3 + ("1",) * 3 + ("m", "m/s")
STATES6 = ("W", "P", "Q", "Z", "phi", "theta")
OUTPUTS6 = ("ax", "ay", "gx", "gy", "Z", "W")


@dataclass
class LinearModel:
    """x' = A x + B u, y = C x + D u around (x0, u0); u is PWM [us].

    Attributes
    ----------
    A, B, C, D : ndarray
    state_names, input_names, output_names : tuple of str
    x0 : ndarray
        Operating point (12 states, full model).
    u0 : ndarray (N,)
        Trim PWM [us] of the N rotors.
    omega0 : ndarray (N,)
        Trim rotor speeds [rad/s].
    method : str
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple
    input_names: tuple
    output_names: tuple
    x0: np.ndarray
    u0: np.ndarray
    omega0: np.ndarray
    method: str = "complex-step"

    def ss(self):
        """The model as a ``control.StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names))

    def frames(self, suffix: str = "") -> dict:
        """A, B, C, D as labelled DataFrames ``{'A'+suffix: df, ...}``."""
        import pandas as pd

        s, i, o = list(self.state_names), list(self.input_names), list(self.output_names)
        return {f"A{suffix}": pd.DataFrame(self.A, index=s, columns=s),
                f"B{suffix}": pd.DataFrame(self.B, index=s, columns=i),
                f"C{suffix}": pd.DataFrame(self.C, index=o, columns=s),
                f"D{suffix}": pd.DataFrame(self.D, index=o, columns=i)}


def _f_h(x, u, vehicle: Vehicle):
    """f(x, PWM) and h(x, PWM) with the smooth motor line (no limits), vectorised, complex-safe."""
    p = stack_vehicles(vehicle)
    w = omega_line(u, p)                                   # (k, N)
    xdot = state_derivative(x.T, w.T, p).T
    m = measure(x, xdot, vehicle.accel_position, vehicle.gravity, vehicle.sea_level_pressure, "thesis")
    y = np.concatenate([m["accel"], m["gyro"], m["mag"], m["baro_z"][:, None], x[:, 2:3]], axis=1)
    return xdot, y


def linearize(vehicle: Vehicle, z: float = -1.0, method: str = "complex-step",
              step: float | None = None) -> LinearModel:
    """12-state linear model around hover at NED height ``z`` (thesis X0, Z = -1 m).

    Parameters
    ----------
    vehicle : Vehicle
    z : float
        Hover height [m] (NED).
    method : {'complex-step', 'analytic', 'finite-difference'}
        'finite-difference' (central) is only for demonstrating the rank trap.
    step : float, optional
        Perturbation (default 1e-20 for complex step, 1e-6 relative for finite differences).

    Returns
    -------
    LinearModel
    """
    trim = hover_trim(vehicle, z)
    x0, u0 = trim.x, trim.pwm
    n, m = 12, vehicle.n_rotors
    if method == "analytic":
        A, B, C, D = _analytic(vehicle, trim)
    elif method == "complex-step":
        h = 1e-20 if step is None else step
        E = np.eye(n + m) * 1j * h
        X = x0[None, :] + E[:, :n]
        U = u0[None, :] + E[:, n:]
        fx, yx = _f_h(X, U, vehicle)
        J = fx.imag.T / h                                   # (12, 16)
        Jy = yx.imag.T / h                                  # (11, 16)
        A, B, C, D = J[:, :n], J[:, n:], Jy[:, :n], Jy[:, n:]
    elif method == "finite-difference":
        z0 = np.concatenate([x0, u0])
        hs = (1e-6 if step is None else step) * np.maximum(1.0, np.abs(z0))
        E = np.diag(hs)
        Zp, Zm = z0 + E, z0 - E
        fp, yp = _f_h(Zp[:, :n], Zp[:, n:], vehicle)
        fm, ym = _f_h(Zm[:, :n], Zm[:, n:], vehicle)
        J = ((fp - fm) / (2 * hs[:, None])).T
        Jy = ((yp - ym) / (2 * hs[:, None])).T
        A, B, C, D = J[:, :n], J[:, n:], Jy[:, :n], Jy[:, n:]
    else:
        raise ValueError("method must be 'complex-step', 'analytic' or 'finite-difference'")
    return LinearModel(A=A, B=B, C=C, D=D, state_names=STATE_NAMES, input_names=input_names(vehicle),
                       output_names=OUTPUT_NAMES, x0=x0, u0=u0, omega0=trim.omega, method=method)


def _analytic(v: Vehicle, trim):
    """Closed-form Jacobians at hover (level, at rest)."""
    g = v.gravity
    Ix, Iy, Iz = v.inertia
    A = np.zeros((12, 12))
    A[0, 10] = -g
    A[1, 9] = g
    A[0, 0], A[1, 1], A[2, 2] = -v.drag / v.mass
    A[6:9, 0:3] = np.eye(3)
    A[9:12, 3:6] = np.eye(3)
    dw2 = 2.0 * trim.omega * v.omega_per_pwm                 # d(w^2)/d(PWM) [rad^2/s^2/us]
    W = v.effectiveness * dw2                                # d(wrench)/d(PWM) [N/us, N m/us]
    B = np.zeros((12, v.n_rotors))
    B[0:3] = W[0:3] / v.mass
    B[3] = W[3] / Ix
    B[4] = W[4] / Iy
    B[5] = W[5] / Iz
    C = np.zeros((11, 12))
    C[0, 10] = -g
    C[1, 9] = g
    C[3, 3] = C[4, 4] = C[5, 5] = 1.0
    C[7, 11] = -1.0
    C[8, 10] = 1.0
    C[9, 8] = 1.0
    C[10, 2] = 1.0
    rx, ry, rz = v.accel_position
    D = np.zeros((11, v.n_rotors))
    # a = S g - dOmega x r_s at hover (A rows of P, Q, R are zero there)
    D[0] = -(rz * B[4] - ry * B[5])
    D[1] = -(rx * B[5] - rz * B[3])
    D[2] = -(ry * B[3] - rx * B[4])
    return A, B, C, D


def reduce_to_6(lin: LinearModel) -> LinearModel:
    """6-state model X = [W, P, Q, Z, phi, theta], Y = [ax, ay, gx, gy, Z, W] (Appendix C).

    Parameters
    ----------
    lin : LinearModel
        The 12-state model (:func:`linearize`); its rows and columns of those states are kept.
    """
    si = [lin.state_names.index(s) for s in STATES6]
    oi = [lin.output_names.index(o) for o in OUTPUTS6]
    return LinearModel(A=lin.A[np.ix_(si, si)], B=lin.B[si], C=lin.C[np.ix_(oi, si)], D=lin.D[oi],
                       state_names=STATES6, input_names=lin.input_names, output_names=OUTPUTS6,
                       x0=lin.x0, u0=lin.u0, omega0=lin.omega0, method=lin.method)


# --------------------------------------------------------------------------- ranks
@dataclass
class RankInfo:
    """Numerical rank with its evidence.

    Attributes
    ----------
    rank : int
    singular_values : ndarray
        All singular values, descending.
    tol : float
        Threshold used: ``max(shape) * eps * sigma_max`` unless given (numpy's rule).
    gap : float
        sigma_rank / sigma_(rank+1) (inf if none below), the margin of the decision.
    """

    rank: int
    singular_values: np.ndarray
    tol: float
    gap: float

    def as_dict(self) -> dict:
        return {"rank": int(self.rank), "singular_values": [float(s) for s in self.singular_values],
                "tol": float(self.tol), "gap": float(self.gap)}


def rank_info(M: np.ndarray, tol: float | None = None) -> RankInfo:
    """Rank of ``M`` from its SVD with an explicit tolerance (see :class:`RankInfo`).

    Parameters
    ----------
    M : ndarray
        The matrix.
    tol : float, optional
        Singular values above it count (default max(shape) * eps * largest singular value).
    """
    M = np.asarray(M, dtype=float)
    sv = np.linalg.svd(M, compute_uv=False)
    if tol is None:
        tol = max(M.shape) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)
    r = int(np.sum(sv > tol))
    below = sv[r] if r < sv.size else 0.0
    gap = np.inf if below == 0 else (sv[r - 1] / below if r > 0 else 0.0)
    return RankInfo(rank=r, singular_values=sv, tol=float(tol), gap=float(gap))


def ctrb(A, B) -> np.ndarray:
    """Controllability matrix [B, AB, ..., A^(n-1) B] (n, n m), as ``control.ctrb`` computes it.

    Written here because importing python-control costs ~2 s of a stage that needs only this product.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Plant.
    """
    A, B = np.asarray(A, float), np.atleast_2d(np.asarray(B, float))
    cols = [B]
    for _ in range(A.shape[0] - 1):
        cols.append(A @ cols[-1])
    return np.hstack(cols)


def obsv(A, C) -> np.ndarray:
    """Observability matrix [C; CA; ...; C A^(n-1)] (n p, n), as ``control.obsv`` computes it (each
    block the previous one times A), written here for the reason :func:`ctrb` is.

    Parameters
    ----------
    A, C : (n, n) and (p, n) arrays
        Plant and output matrix.
    """
    A, C = np.asarray(A, float), np.atleast_2d(np.asarray(C, float))
    n, p = A.shape[0], C.shape[0]
    O = np.zeros((n * p, n))
    O[:p, :] = C
    for k in range(1, n):
        O[k * p:(k + 1) * p, :] = np.dot(O[(k - 1) * p:k * p, :], A)
    return O


def controllability(A, B, tol: float | None = None) -> RankInfo:
    """Rank of [B, AB, ..., A^(n-1) B] (:func:`ctrb`), eq. 4.10.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    tol : float, optional
        As in :func:`rank_info`.
    """
    return rank_info(ctrb(A, B), tol)


def observability(A, C, tol: float | None = None) -> RankInfo:
    """Rank of [C; CA; ...; C A^(n-1)] (:func:`obsv`), eq. 4.11.

    Parameters
    ----------
    A, C : (n, n) and (p, n) arrays
        Continuous plant and output matrix.
    tol : float, optional
        As in :func:`rank_info`.
    """
    return rank_info(obsv(A, C), tol)


@dataclass
class KalmanDecomposition:
    """Kalman decomposition of (A, B, C).

    Attributes
    ----------
    dims : dict
        ``co`` (controllable and observable), ``c_no``, ``nc_o``, ``nc_no``.
    T : ndarray (n, n)
        Orthonormal basis [co | c_no | nc_o | nc_no] (columns); ``T.T @ A @ T`` is block triangular.
    uncontrollable : ndarray (n - rc, n)
        Rows w with w^T ctrb = 0: the linear combinations of states no input can change, in
        reduced-row form (identity on pivot states).
    unobservable : ndarray (n - ro, n)
        Rows spanning the unobservable subspace, reduced-row form.
    uncontrollable_text, unobservable_text : list of str
    """

    dims: dict
    T: np.ndarray
    uncontrollable: np.ndarray
    unobservable: np.ndarray
    uncontrollable_text: list = field(default_factory=list)
    unobservable_text: list = field(default_factory=list)


def _reduced_rows(Vrows: np.ndarray) -> np.ndarray:
    """Row basis with an identity on the pivot columns (QR with column pivoting)."""
    if Vrows.shape[0] == 0:
        return Vrows
    _, _, piv = sla.qr(Vrows, pivoting=True)
    k = Vrows.shape[0]
    out = np.linalg.solve(Vrows[:, piv[:k]], Vrows)
    out[np.abs(out) < 1e-12] = 0.0
    order = np.argsort(piv[:k])
    return out[order]


def _describe(rows: np.ndarray, names) -> list:
    """'psi - 0.07266*phi + 0.05187*theta' from reduced rows (pivot, coefficient 1, first)."""
    txt = []
    for r in rows:
        idx = [i for i in np.flatnonzero(np.abs(r) > 1e-9)]
        idx.sort(key=lambda i: (abs(r[i] - 1.0) > 1e-12, i))
        parts = []
        for i in idx:
            c = r[i]
            mag = "" if abs(abs(c) - 1.0) < 1e-12 else f"{abs(c):.4g}*"
            if not parts:
                parts.append(("-" if c < 0 else "") + mag + names[i])
            else:
                parts.append(("- " if c < 0 else "+ ") + mag + names[i])
        txt.append(" ".join(parts))
    return txt


def kalman_decomposition(A, B, C, tol: float | None = None, names=STATE_NAMES) -> KalmanDecomposition:
    """Split the state space into controllable/observable parts (thesis 4.1.2, ref. [12]).

    The controllable subspace is the range of ``ctrb`` and the unobservable one the null space of
    ``obsv`` (both from SVDs with :func:`rank_info`'s tolerance).

    Parameters
    ----------
    A, B, C : (n, n), (n, m) and (p, n) arrays
        Continuous plant.
    tol : float, optional
        Rank tolerance, as in :func:`rank_info`.
    names : sequence of n str
        State names used in the texts describing the uncontrollable and unobservable directions.
    """
    n = A.shape[0]
    Cm = ctrb(A, B)
    Om = obsv(A, C)
    rc = rank_info(Cm, tol).rank
    ro = rank_info(Om, tol).rank
    Uc, _, _ = np.linalg.svd(Cm)
    Vc, Wperp = Uc[:, :rc], Uc[:, rc:]
    _, _, Vto = np.linalg.svd(Om)
    No = Vto[ro:].T                                           # unobservable basis (n, n-ro)
    # intersection controllable & unobservable
    if No.shape[1] and rc:
        ns = sla.null_space(np.hstack([Vc, -No]), rcond=1e-9)
        Cno = sla.orth(Vc @ ns[:rc]) if ns.size else np.zeros((n, 0))
    else:
        Cno = np.zeros((n, 0))
    d_cno = Cno.shape[1]
    # co: complement of Cno inside Vc
    Pc = Vc - Cno @ (Cno.T @ Vc)
    Co = sla.orth(Pc, rcond=1e-9) if d_cno < rc else np.zeros((n, 0))
    # nc_no: part of No orthogonal to Vc
    Pn = No - Vc @ (Vc.T @ No)
    NcNo = sla.orth(Pn, rcond=1e-9) if Pn.size and np.linalg.norm(Pn) > 1e-9 else np.zeros((n, 0))
    basis = np.hstack([Co, Cno])
    rest = sla.null_space(np.hstack([basis, NcNo]).T) if basis.size or NcNo.size else np.eye(n)
    T = np.hstack([Co, Cno, rest, NcNo])
    dims = {"co": Co.shape[1], "c_no": d_cno, "nc_o": rest.shape[1], "nc_no": NcNo.shape[1]}
    unc = _reduced_rows(Wperp.T)
    uno = _reduced_rows(No.T)
    return KalmanDecomposition(dims=dims, T=T, uncontrollable=unc, unobservable=uno,
                               uncontrollable_text=_describe(unc, names),
                               unobservable_text=_describe(uno, names))
