"""LQR design and step metrics (thesis 4.1.1-4.1.3, 4.3.1).

python-control's ``initial_response`` and ``step_info`` are written out (:func:`initial_response`,
:func:`step_metrics`; tested equal to python-control's). The Riccati gains are
scipy's solvers called as python-control calls them without slycot (``care``/``dare`` with
``method='scipy'``: the same operations, the same numbers; tested against ``control.lqr`` and
``control.dlqr``), written out so that the stages that need only a gain (the realistic loop, the
Monte Carlo) do not import python-control, which with scipy.signal costs ~1.5 s per process.
We go around python-control where it does not do the job:

- 12-state LQR: the ALIV3 model is not stabilisable (rank 10, a Jordan block at 0 in psi/R), so the
  CARE has no stabilising solution. Without slycot, ``control.lqr`` falls back to scipy, which
  returns a "solution" with a residual of ~1e11 and slightly wrong poles without any warning (slycot
  raises). :func:`lqr` therefore checks stabilisability (PBH test), the CARE residual and the
  closed-loop poles, and :func:`lqr_controllable` solves the problem on the controllable subspace.
- ``lqrd`` (MATLAB) does not exist in python-control: :func:`lqrd` discretises the continuous cost
  with Van Loan's method and solves the discrete problem with the resulting cross term.
- Rise time "0 -> 90 %" (the thesis's definition) is ``step_info`` with ``RiseTimeLimits=(0, 0.9)``
  on the response normalised from its initial to its final (reference) value.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.linalg as sla

from sim.control.laws import feedback_rows
from sim.plant.model import STATE_NAMES

__all__ = ["Q12", "R12", "Q6", "R6", "input_weight", "R_PER_ROTOR", "LQRResult", "LQRError", "lqr", "lqr_controllable",
           "c2d_zoh", "lqrd", "dlqr_zoh", "care_gain", "dare_gain", "step_metrics", "initial_response", "LQRController",
           "is_stabilizable", "STATES6_INDEX", "augment_integral", "lqi_design", "LQIResult"]

#: weight of every rotor input of eqs. 4.13 and 4.23, R = 0.01 I [1/us^2]
R_PER_ROTOR = 0.01


def input_weight(n_inputs: int) -> np.ndarray:
    """R = 0.01 I of the thesis's LQR designs [1/us^2].

    Parameters
    ----------
    n_inputs : int
        Number of rotor (PWM) inputs.
    """
    return R_PER_ROTOR * np.eye(int(n_inputs))


#: eq. 4.12-4.13 (12 states, ideal LQR; R12 for the ALIV3's four rotors, :func:`input_weight` for N)
Q12 = np.diag([5.0, 5, 10, 100, 100, 50, 4, 4, 30, 150, 150, 150])
R12 = input_weight(4)
#: eq. 4.22-4.23 (6 states [W, P, Q, Z, phi, theta])
Q6 = np.diag([50.0, 100, 100, 100, 250, 250])
R6 = input_weight(4)
#: indices of [W, P, Q, Z, phi, theta] in the 12-state vector
STATES6_INDEX = (2, 3, 4, 8, 9, 10)


class LQRError(RuntimeError):
    """The Riccati solution is not trustworthy (not stabilisable, large residual, unstable)."""


@dataclass
class LQRResult:
    """Gain ``K`` (u = -K x), Riccati solution ``S``, closed-loop ``poles``, diagnostics ``info``.

    Attributes
    ----------
    K : (m, n) ndarray
        Gain [input per state unit].
    S : (n, n) ndarray or None
        Riccati solution (None from :func:`lqr_controllable`, solved on a subspace).
    poles : complex ndarray
        Closed-loop poles, sorted: [rad/s] continuous, [-] discrete (z-plane).
    info : dict
        Diagnostics of the solver (``method``, residual, discretisation, ...).
    """

    K: np.ndarray
    S: np.ndarray | None
    poles: np.ndarray
    info: dict = field(default_factory=dict)


def is_stabilizable(A, B, tol: float = 1e-9) -> bool:
    """PBH test: rank [A - lambda I, B] = n for every eigenvalue with Re(lambda) >= -tol.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    tol : float
        Eigenvalues with real part >= -tol count as not stable [rad/s].
    """
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -tol:
            M = np.hstack([A - lam * np.eye(n), B])
            sv = np.linalg.svd(M, compute_uv=False)
            if np.sum(sv > max(M.shape) * np.finfo(float).eps * max(sv[0], 1.0) * 1e3) < n:
                return False
    return True


def _care_residual(A, B, Q, R, S):
    Rinv_BtS = np.linalg.solve(R, B.T @ S)
    res = A.T @ S + S @ A - S @ B @ Rinv_BtS + Q
    return float(np.abs(res).max() / max(np.abs(Q).max(), 1.0))


def _symmetric(M, name: str) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, float))
    # python-control's check of Q and R (its _is_symmetric), so that the same weights are refused
    if M.shape[0] != M.shape[1] or not np.all((M - M.T) < np.finfo(float).eps):
        raise ValueError(f"{name} must be a symmetric matrix")
    return M


def care_gain(A, B, Q, R):
    """Continuous LQR gain: ``(K, S, E)`` as ``control.lqr(A, B, Q, R)`` without slycot.

    ``S`` solves the CARE (``scipy.linalg.solve_continuous_are``), ``K = R^-1 B' S``, ``E`` the
    eigenvalues of ``A - B K`` (unsorted).

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
    Q, R : (n, n) and (m, m) symmetric arrays
    """
    A, B = np.atleast_2d(np.asarray(A, float)), np.atleast_2d(np.asarray(B, float))
    Q, R = _symmetric(Q, "Q"), _symmetric(R, "R")
    S = sla.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ S)
    return K, S, np.linalg.eig(A - B @ K)[0]


def dare_gain(A, B, Q, R, N=None):
    """Discrete LQR gain: ``(K, S, E)`` as ``control.dlqr(A, B, Q, R, N)`` without slycot.

    ``S`` solves the DARE with cross weight ``N`` (``scipy.linalg.solve_discrete_are``),
    ``K = (B' S B + R)^-1 (B' S A + N')``, ``E`` the eigenvalues of ``A - B K``.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
    Q, R : (n, n) and (m, m) symmetric arrays
    N : (n, m) array, optional
        Cross weight (default 0).
    """
    A, B = np.atleast_2d(np.asarray(A, float)), np.atleast_2d(np.asarray(B, float))
    Q, R = _symmetric(Q, "Q"), _symmetric(R, "R")
    N = np.zeros((Q.shape[0], R.shape[1])) if N is None else np.atleast_2d(np.asarray(N, float))
    S = sla.solve_discrete_are(A, B, Q, R, e=None, s=N)
    K = np.linalg.solve(B.T @ S @ B + R, B.T @ S @ A + N.T)
    return K, S, np.linalg.eigvals(A - B @ K)


def lqr(A, B, Q, R, *, check: bool = True) -> LQRResult:
    """Continuous LQR (:func:`care_gain`, i.e. ``control.lqr``'s computation), with guards.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    Q, R : (n, n) and (m, m) arrays
        State and input weights.
    check : bool
        Apply the guards below (False: return whatever the Riccati solver gives).

    Raises
    ------
    LQRError
        If (A, B) is not stabilisable, the CARE residual exceeds 1e-6 (relative to ``Q``), or the
        closed loop is not asymptotically stable. Use :func:`lqr_controllable` then.
    """
    A, B, Q, R = (np.asarray(M, float) for M in (A, B, Q, R))
    if check and not is_stabilizable(A, B):
        raise LQRError("(A, B) is not stabilisable: the CARE has no stabilising solution "
                       "(solve on the controllable subspace with lqr_controllable)")
    K, S, E = care_gain(A, B, Q, R)
    K, S = np.asarray(K), np.asarray(S)
    res = _care_residual(A, B, Q, R, S)
    poles = np.linalg.eigvals(A - B @ K)
    if check and (res > 1e-6 or np.any(poles.real >= 0)):
        raise LQRError(f"CARE solution rejected: relative residual {res:.3g}, "
                       f"max Re(pole) {poles.real.max():.3g}")
    return LQRResult(K=K, S=S, poles=_sort(poles), info={"method": "CARE (scipy, as control.lqr)", "care_residual": res})


def lqr_controllable(A, B, Q, R, tol: float | None = None) -> LQRResult:
    """LQR solved on the controllable subspace (Kalman controllability decomposition).

    With T = [Tc | Tu] orthonormal (Tc spans range(ctrb)), the CARE is solved for
    (Tc' A Tc, Tc' B, Tc' Q Tc, R); the gain is K = Kc Tc'. The closed-loop poles are those of the
    controllable part plus the (unchanged) uncontrollable eigenvalues.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    Q, R : (n, n) and (m, m) arrays
        State and input weights.
    tol : float, optional
        Singular-value threshold of the controllability rank (default that of
        :func:`sim.control.linearize.rank_info`).

    Returns
    -------
    LQRResult
        ``info`` holds ``rank``, ``tol``, ``singular_values``, ``care_residual`` and
        ``poles_controllable``/``poles_uncontrollable``.
    """
    from sim.control.linearize import ctrb, rank_info

    A, B, Q, R = (np.asarray(M, float) for M in (A, B, Q, R))
    n = A.shape[0]
    Cm = ctrb(A, B)
    ri = rank_info(Cm, tol)
    U, _, _ = np.linalg.svd(Cm)
    Tc, Tu = U[:, :ri.rank], U[:, ri.rank:]
    Ac, Bc, Qc = Tc.T @ A @ Tc, Tc.T @ B, Tc.T @ Q @ Tc
    Qc = 0.5 * (Qc + Qc.T)  # exact symmetry: python-control rejects a rounding asymmetry in Q
    sub = lqr(Ac, Bc, Qc, R)
    K = sub.K @ Tc.T
    poles = np.linalg.eigvals(A - B @ K)
    unc = np.linalg.eigvals(Tu.T @ A @ Tu) if Tu.shape[1] else np.zeros(0)
    info = {"method": "controllable subspace", "rank": ri.rank, "tol": ri.tol,
            "singular_values": ri.singular_values, "care_residual": sub.info["care_residual"],
            "poles_controllable": sub.poles, "poles_uncontrollable": _sort(unc), "n": n}
    return LQRResult(K=K, S=None, poles=_sort(poles), info=info)


def c2d_zoh(A, B, Ts: float):
    """Zero-order-hold discretisation: Ad = e^(A Ts), Bd = int_0^Ts e^(A s) ds B (eq. 4.15, no A^-1).

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    Ts : float
        Sample period [s].

    Returns
    -------
    (ndarray, ndarray)
        Ad (n, n), Bd (n, m).
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * Ts)
    return E[:n, :n], E[:n, n:]


def lqrd(A, B, Q, R, Ts: float, N=None) -> LQRResult:
    """Discrete LQR for a continuous plant and cost, sampled with ZOH (MATLAB ``lqrd``).

    The continuous cost over one sample with held input is discretised exactly (Van Loan 1978):
    with F = [[A, B], [0, 0]] and W = [[Q, N], [N', R]],
    expm([[-F', W], [0, F]] Ts) = [[., G], [0, Phi]] and [[Qd, Nd], [Nd', Rd]] = Phi' G.
    Then the discrete LQR with cross term (:func:`dare_gain`, ``control.dlqr(Ad, Bd, Qd, Rd, Nd)``'s computation).

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    Q, R : (n, n) and (m, m) arrays
        Continuous state and input weights.
    Ts : float
        Sample period [s].
    N : (n, m) array, optional
        Continuous cross weight (default 0).

    Returns
    -------
    LQRResult
        Discrete gain and poles [-]; ``info`` holds Ad, Bd, Qd, Rd, Nd and ``Ts`` [s].
    """
    A, B, Q, R = (np.asarray(M, float) for M in (A, B, Q, R))
    n, m = B.shape
    N = np.zeros((n, m)) if N is None else np.asarray(N, float)
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = A, B
    W = np.block([[Q, N], [N.T, R]])
    Mvl = np.block([[-F.T, W], [np.zeros_like(F), F]]) * Ts
    E = sla.expm(Mvl)
    Phi = E[n + m:, n + m:]
    Wd = Phi.T @ E[:n + m, n + m:]
    Wd = 0.5 * (Wd + Wd.T)
    Ad, Bd = Phi[:n, :n], Phi[:n, n:]
    Qd, Nd, Rd = Wd[:n, :n], Wd[:n, n:], Wd[n:, n:]
    K, S, E_ = dare_gain(Ad, Bd, Qd, Rd, Nd)
    K = np.asarray(K)
    poles = np.linalg.eigvals(Ad - Bd @ K)
    return LQRResult(K=K, S=np.asarray(S), poles=_sort(poles),
                     info={"method": "lqrd (Van Loan)", "Ts": Ts, "Ad": Ad, "Bd": Bd, "Qd": Qd,
                           "Rd": Rd, "Nd": Nd})


def dlqr_zoh(A, B, Q, R, Ts: float) -> LQRResult:
    """Discrete LQR (:func:`dare_gain`, as ``control.dlqr``) on the ZOH-discretised plant with the continuous weights unchanged.

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    Q, R : (n, n) and (m, m) arrays
        Weights, used as they are for the discrete cost.
    Ts : float
        Sample period [s].
    """
    Ad, Bd = c2d_zoh(np.asarray(A, float), np.asarray(B, float), Ts)
    K, S, E = dare_gain(Ad, Bd, Q, R)
    K = np.asarray(K)
    return LQRResult(K=K, S=np.asarray(S), poles=_sort(np.linalg.eigvals(Ad - Bd @ K)),
                     info={"method": "dlqr on ZOH plant", "Ts": Ts, "Ad": Ad, "Bd": Bd})


def augment_integral(A, B, rows):
    """Continuous plant augmented with the integrals of the states ``rows``: xi' = x[rows].

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    rows : sequence of int
        Indices of the integrated states (their errors to the reference).

    Returns
    -------
    (ndarray, ndarray)
        A_a (n + r, n + r) = [[A, 0], [E, 0]], B_a (n + r, m) = [[B], [0]], E selecting ``rows``.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    r = len(rows)
    E = np.zeros((r, n))
    E[range(r), list(rows)] = 1.0
    Aa = np.zeros((n + r, n + r))
    Aa[:n, :n], Aa[n:, :n] = A, E
    Ba = np.vstack([B, np.zeros((r, m))])
    return Aa, Ba


@dataclass
class LQIResult:
    """Discrete LQR with integral action: u = u0 - Kx e - Ki xi, xi_(k+1) = xi_k + Ts e[rows].

    Attributes
    ----------
    Kx : (m, n)
        State gain [input per state unit].
    Ki : (m, r)
        Integral gain [input per (state unit * s)].
    poles : complex (n + r,)
        Discrete closed-loop poles of the design model (ZOH of the augmented plant) [-].
    poles_implemented : complex (n + r,)
        Discrete closed-loop poles with the integrator implemented as a rectangle-rule sum
        (xi_(k+1) = xi_k + Ts e_k, what :class:`sim.control.controllers.IntegralLQR` runs) [-].
    info : dict
        ``rows``, ``Q``, ``Qi``, ``R``, ``Ts`` and the :func:`lqrd` diagnostics.
    """

    Kx: np.ndarray
    Ki: np.ndarray
    poles: np.ndarray
    poles_implemented: np.ndarray
    info: dict = field(default_factory=dict)


def lqi_design(A, B, Q, R, Qi, Ts: float, rows: Sequence[int]) -> LQIResult:
    """LQR with integral action, discretised like the thesis's design (MATLAB ``lqrd``, Van Loan).

    The continuous plant is augmented with xi' = x[rows] (:func:`augment_integral`) and the continuous
    cost  int x' Q x + xi' Qi xi + u' R u dt  is sampled with a held input by :func:`lqrd` at ``Ts``
    (the same discretisation as the proportional design, so with ``Qi`` -> 0 the state gain tends to
    the proportional one).

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant (e.g. the 6-state [W, P, Q, Z, phi, theta] model, PWM in us).
    Q, R : (n, n) and (m, m) arrays
        State and input weights (those of the proportional design).
    Qi : sequence of r float
        Weights of the integrals [1/(state unit^2 s^2)].
    Ts : float
        Controller period [s].
    rows : sequence of r int
        Integrated states.

    Returns
    -------
    LQIResult
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    r = len(rows)
    Aa, Ba = augment_integral(A, B, rows)
    Qa = np.zeros((n + r, n + r))
    Qa[:n, :n] = np.asarray(Q, float)
    Qa[n:, n:] = np.diag(np.asarray(Qi, float))
    d = lqrd(Aa, Ba, Qa, np.asarray(R, float), Ts)
    Kx, Ki = d.K[:, :n], d.K[:, n:]
    Ad, Bd = c2d_zoh(A, B, Ts)
    E = np.zeros((r, n))
    E[range(r), list(rows)] = 1.0
    Acl = np.block([[Ad - Bd @ Kx, -Bd @ Ki], [Ts * E, np.eye(r)]])
    info = {"rows": list(rows), "Q": np.diag(Qa[:n, :n]).tolist(), "Qi": list(map(float, Qi)),
            "R": np.diag(np.asarray(R, float)).tolist(), "Ts": Ts, "lqrd": d.info}
    return LQIResult(Kx=Kx, Ki=Ki, poles=d.poles, poles_implemented=_sort(np.linalg.eigvals(Acl)), info=info)


def _sort(p):
    p = np.asarray(p, dtype=complex)
    return p[np.lexsort((p.imag, np.round(p.real, 9)))]


# --------------------------------------------------------------------------- metrics
def step_metrics(t, y, y0: float | None = None, y_final: float | None = None,
                 rise_limits=(0.0, 0.9), settle: float = 0.02) -> dict:
    """Rise and settling time of a response going from ``y0`` to ``y_final``.

    The response is normalised, s = (y - y0)/(y_final - y0), and measured as ``control.step_info``
    measures it with ``yfinal=1``, ``RiseTimeLimits=rise_limits`` (thesis: 0 -> 90 %) and
    ``SettlingTimeThreshold=settle`` (2 % of the change): rise = time from the first sample at or
    above the lower limit to the first at or above the upper one; settling = the sample after the
    last one outside the band; overshoot = 100 (max s - 1) when positive.  Written out (the same
    operations; tested equal to python-control's) because importing python-control with
    scipy.signal costs ~0.8 s of the scenarios stage, which needs nothing else from it.

    Parameters
    ----------
    t, y : array_like
        Time [s] (starting at the step) and response.
    y0, y_final : float, optional
        Initial and final values (default: first and last samples; give the reference for
        noisy nonlinear runs).
    rise_limits : (float, float)
        Rise-time limits as fractions of the change (thesis 0 -> 90 %).
    settle : float
        Settling band as a fraction of the change.

    Returns
    -------
    dict
        ``rise_s``, ``settle_s`` [s], ``overshoot_pct`` [%]; NaN when the response never reaches
        the upper rise limit.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    y0 = y[0] if y0 is None else y0
    y_final = y[-1] if y_final is None else y_final
    if y_final == y0:
        raise ValueError("response has no change (y_final == y0)")
    s = (y - y0) / (y_final - y0)
    if not np.any(s >= rise_limits[1]):  # never reaches the upper rise limit: undefined
        return {"rise_s": float("nan"), "settle_s": float("nan"), "overshoot_pct": float("nan")}
    T = t - t[0]
    lo = np.nonzero(s - rise_limits[0] >= 0)[0][0]
    hi = np.nonzero(s - rise_limits[1] >= 0)[0][0]
    outside = np.nonzero(np.abs(s - 1) >= settle)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    dy = abs(s.max()) - 1.0
    return {"rise_s": float(T[hi] - T[lo]), "settle_s": float(T[settled]) if settled < len(T) else np.nan,
            "overshoot_pct": float(abs(100.0 * dy)) if dy > 0 else 0.0}


def initial_response(A, B, K, x0, t):
    """Linear closed-loop response x' = (A - B K) x from ``x0`` at the times ``t``.

    ``control.initial_response``'s algorithm for a continuous system without input, written out
    (x[k] = expm((A - B K) dt) x[k - 1], then the identity output map): the control stage then
    needs no python-control, whose import cost ~0.7 s of every cold run.  Equal to
    python-control's result to the bit (tested).

    Parameters
    ----------
    A, B : (n, n) and (n, m) arrays
        Continuous plant.
    K : (m, n) array
        State-feedback gain (u = -K x).
    x0 : (n,) array_like
        Initial state (deviation from the operating point, state units).
    t : array_like
        Equally spaced times [s] (at least two).

    Returns the states, shape (len(t), n).
    """
    from scipy.linalg import expm

    Acl = np.asarray(A) - np.asarray(B) @ np.asarray(K)
    n = Acl.shape[0]
    t = np.asarray(t, float)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError("initial_response: t must hold at least two times")
    dt = (t[-1] - t[0]) / (len(t) - 1)
    if not np.allclose(np.diff(t), dt):
        raise ValueError("initial_response: the times must be equally spaced")
    step = expm(Acl * dt)
    x = np.zeros((n, len(t)))
    x[:, 0] = np.asarray(x0, float)
    for i in range(1, len(t)):
        x[:, i] = step @ x[:, i - 1]
    return (np.eye(n) @ x).T


# --------------------------------------------------------------------------- controller
class LQRController:
    """State feedback u = u0 - K (x[states] - x_ref[states]) on the true state (ideal sensors).

    Parameters
    ----------
    K : ndarray (n_rotors, n)
        Gain [us per state unit].
    u0 : array_like (n_rotors,) or (N, n_rotors)
        Trim PWM [us].
    states : sequence of int, optional
        Indices of the controlled states in the 12-state vector (default all 12; 6-state:
        ``STATES6_INDEX``).
    x_ref : array_like (12,) or callable t -> (12,), optional
        Reference (default the hover point, Z = -1 m).
    """

    #: compiled by :mod:`sim.analysis.fastloop` (its own class only, not subclasses)
    KERNEL = "true_state_lqr"

    def __init__(self, K, u0, states: Sequence[int] | None = None, x_ref=None):
        self.K = np.asarray(K, float)
        self.u0 = np.asarray(u0, float)
        self.idx = np.arange(12) if states is None else np.asarray(states, int)
        if self.K.ndim != 2 or self.K.shape[1] != self.idx.size:
            raise ValueError(f"K must be (n_rotors, {self.idx.size}), got {self.K.shape}")
        if x_ref is None:
            x_ref = np.zeros(12)
            x_ref[8] = -1.0
        self.x_ref = x_ref
        self._psi = np.flatnonzero(self.idx == STATE_NAMES.index("psi"))

    def reference(self, t: float) -> np.ndarray:
        return np.asarray(self.x_ref(t) if callable(self.x_ref) else self.x_ref, float)

    def __call__(self, t, meas, x):
        e = x[:, self.idx] - self.reference(t)[..., self.idx]
        if self._psi.size:
            e[:, self._psi] = (e[:, self._psi] + np.pi) % (2 * np.pi) - np.pi
        return feedback_rows(e, self.K, self.u0)
