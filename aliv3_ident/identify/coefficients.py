"""Propeller coefficients in the thesis's convention (thesis 3.2.8): C_T, C_P and the derived K_T, K_Q, R_e.

Thesis convention::

    T = rho pi r^4 C_T w^2 = K_T w^2        C_T = T / (rho pi r^4 w^2)
    P = V I = rho pi r^5 C_P w^3            C_P = V I / (rho pi r^5 w^3),  K_Q = rho pi r^5 C_P
    R_e = r C_P / C_T   (the lever arm of the rotor torque: Q = R_e T)

C_P uses the ELECTRICAL power V*I, so K_Q includes the motor and ESC losses (a UIUC C_P is shaft
power: smaller by the efficiency).  :func:`motor_means` and :func:`combine` average the per-point
coefficients per motor and over the motors.
"""

from __future__ import annotations

import math


def thrust_coefficient(thrust_N, omega_rad_s, rho: float, r: float):
    """C_T = T / (rho pi r^4 w^2) (dimensionless); T in N, w in rad/s, rho in kg/m^3, r in m.

    Parameters
    ----------
    thrust_N : float or array-like
        Thrust T [N].
    omega_rad_s : float or array-like
        Rotor speed w [rad/s].
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    """
    import numpy as np

    w = np.asarray(omega_rad_s, float)
    return np.asarray(thrust_N, float) / (rho * math.pi * r ** 4 * w ** 2)


def power_coefficient(power_W, omega_rad_s, rho: float, r: float):
    """C_P = P / (rho pi r^5 w^3) (dimensionless); P in W (electrical V*I in the thesis).

    Parameters
    ----------
    power_W : float or array-like
        Power P [W].
    omega_rad_s : float or array-like
        Rotor speed w [rad/s].
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    """
    import numpy as np

    w = np.asarray(omega_rad_s, float)
    return np.asarray(power_W, float) / (rho * math.pi * r ** 5 * w ** 3)


def derived(c: dict, rho: float, r: float) -> dict:
    """Add K_T = rho pi r^4 C_T, K_Q = rho pi r^5 C_P and R_e = r C_P / C_T (with stderr) to ``c``.

    Parameters
    ----------
    c : dict
        ``{'C_T': {...}, 'C_P': {...}}`` quantities (value, stderr, sd, ci95; dimensionless); changed
        in place and returned.
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    """
    ct, cp = c["C_T"], c["C_P"]
    ft, fq = rho * math.pi * r ** 4, rho * math.pi * r ** 5
    c["K_T"] = {"value": ft * ct["value"], "stderr": _mul(ft, ct.get("stderr")), "sd": _mul(ft, ct.get("sd"))}
    if ct.get("ci95") is not None:
        c["K_T"]["ci95"] = [ft * x for x in ct["ci95"]]
    c["K_Q"] = {"value": fq * cp["value"], "stderr": _mul(fq, cp.get("stderr")), "sd": _mul(fq, cp.get("sd"))}
    if cp.get("ci95") is not None:
        c["K_Q"]["ci95"] = [fq * x for x in cp["ci95"]]
    re_ = r * cp["value"] / ct["value"]
    rel = [x for x in (_rel(cp), _rel(ct)) if x is not None]
    c["R_e"] = {"value": re_, "stderr": re_ * math.sqrt(sum(x * x for x in rel)) if rel else None}
    return c


def motor_means(coef, masks) -> dict:
    """Per-motor mean, std, n and stderr of C_T and C_P over the selected points.

    Parameters
    ----------
    coef : pandas.DataFrame
        motor, pwm_us [us], C_T, C_P [1].
    masks : dict
        Column -> boolean mask over ``coef`` rows (:func:`~aliv3_ident.identify.propellers.select_points`).
    """
    import numpy as np

    out = {}
    for mk in sorted(set(coef["motor"]), key=lambda s: int(s) if str(s).isdigit() else 0):
        d = {}
        for col in ("C_T", "C_P"):
            sel = masks[col] & (coef["motor"].to_numpy() == mk)
            v = coef[col].to_numpy(float)[sel]
            d[col] = {"mean": float(np.mean(v)) if len(v) else math.nan, "n": int(len(v)),
                      "std": float(np.std(v, ddof=1)) if len(v) > 1 else math.nan,
                      "pwm_us": coef["pwm_us"].to_numpy(float)[sel].tolist()}
            d[col]["stderr"] = d[col]["std"] / math.sqrt(len(v)) if len(v) > 1 else math.nan
        out[mk] = d
    return out


def combine(means: dict, rho: float, r: float) -> dict:
    """Means over motors of C_T and C_P, with K_T, K_Q, R_e and standard errors.

    With several motors the stderr is the spread between motors / sqrt(n) (the controller uses one
    propeller model for four different propellers); with one motor it is that motor's stderr.
    The between-motor standard deviation is kept as ``sd`` for Monte Carlo.

    Parameters
    ----------
    means : dict
        Motor key -> :func:`motor_means` entry.
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    """
    import numpy as np

    out = {}
    for col in ("C_T", "C_P"):
        v = np.array([m[col]["mean"] for m in means.values()], float)
        v = v[np.isfinite(v)]
        if len(v) > 1:
            sd = float(np.std(v, ddof=1))
            se = sd / math.sqrt(len(v))
        else:
            m0 = next(iter(means.values()))[col]
            sd, se = m0.get("std", math.nan), m0.get("stderr", math.nan)
        out[col] = {"value": float(np.mean(v)), "stderr": se, "sd": sd, "n_motors": int(len(v))}
    return derived(out, rho, r)


def _mul(f, v):
    import numpy as np

    return None if v is None or not np.isfinite(v) else f * v


def _rel(q):
    import numpy as np

    s = q.get("stderr")
    return None if s is None or not np.isfinite(s) else s / q["value"]

