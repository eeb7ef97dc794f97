"""Least-squares fits of the actuator analyses (thesis 3.2.3-3.2.8): OLS lines, origin fits, robust sigma."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ols_fit", "scale_fit", "robust_sigma", "origin_fit", "least_squares", "LeastSquares"]


@dataclass(frozen=True)
class LeastSquares:
    """What :func:`least_squares` returns (units: those of ``y`` per unit of each design column).

    Parameters
    ----------
    params : (k,) array
        Estimates.
    bse : (k,) array
        Their standard errors.
    cov : (k, k) array
        Their covariance.
    ci95 : (k, 2) array
        95 % intervals, ``[lower, upper]`` per parameter.
    rsquared : float
        R^2 [-] (centred when the design holds a constant).
    scale : float
        Residual variance (weighted with WLS).
    df_resid : float
        Residual degrees of freedom.
    """

    params: object
    bse: object
    cov: object
    ci95: object
    rsquared: float
    scale: float
    df_resid: float


def _pinv_extended(x, rcond=1e-15):
    """statsmodels' ``pinv_extended``: the pseudo-inverse of ``x`` by SVD and its singular values."""
    import numpy as np

    u, s, vt = np.linalg.svd(x, False)
    s_orig = np.copy(s)
    cutoff = rcond * np.maximum.reduce(s)
    for i in range(min(u.shape[0], vt.shape[1])):
        s[i] = 1.0 / s[i] if s[i] > cutoff else 0.0
    return np.dot(np.transpose(vt), np.multiply(s[:, np.newaxis], np.transpose(u))), s_orig


def _has_constant(X) -> bool:
    """Whether the design ``X`` holds a constant, explicit (a constant non-zero column) or implicit
    (adding a column of ones leaves its rank), as statsmodels decides it."""
    import numpy as np

    const = np.where(np.max(X, axis=0) == np.min(X, axis=0))[0]
    if any(X[:, j].mean() != 0 for j in const):
        return True
    augmented = np.column_stack((np.ones(X.shape[0], X.dtype), X))
    return bool(np.linalg.matrix_rank(X) == np.linalg.matrix_rank(augmented))


def least_squares(y, X, weights=None) -> LeastSquares:
    """OLS (or WLS with ``weights``) of ``y`` on the design ``X``, computed as statsmodels'
    ``OLS(y, X).fit()`` / ``WLS(y, X, weights=w).fit()`` compute it (pseudo-inverse, non-robust
    covariance, Student-t 95 % intervals, R^2 centred when the design holds a constant): the same
    operations in the same order, so the same bits (tested against statsmodels).  Written out
    because importing statsmodels' regression module (with scipy.stats) cost ~0.7 s in each worker
    process of a run that fits; scipy.special's ``stdtrit`` is statsmodels' t quantile.

    Parameters
    ----------
    y : (n,) array
        Observations.
    X : (n, k) array
        Design matrix (its columns' units give the parameters' units).
    weights : (n,) array, optional
        WLS weights (1 / variance of each observation, up to a common factor).
    """
    import numpy as np
    from scipy.special import stdtrit

    y = np.asarray(y, float)
    X = np.asarray(X, float)
    n = X.shape[0]
    if weights is None:
        w = np.repeat(np.array(1.0), n)
        wy, wX = y, X
    else:
        w = np.asarray(weights, float)
        wy, wX = y * np.sqrt(w), np.sqrt(w)[:, None] * X
    pinv, sv = _pinv_extended(wX)
    normalized_cov = np.dot(pinv, np.transpose(pinv))
    rank = np.linalg.matrix_rank(np.diag(sv))
    beta = np.dot(pinv, wy)
    df_resid = float(n) - rank
    wresid = wy - np.dot(wX, beta)
    ssr = np.dot(wresid, wresid)
    scale = ssr / df_resid
    cov = normalized_cov * scale
    bse = np.sqrt(np.diag(cov))
    q = stdtrit(df_resid, 1 - 0.05 / 2)
    ci = np.asarray(list(zip(beta - q * bse, beta + q * bse)))
    if _has_constant(X):
        tss = np.sum(w * (y - np.average(y, weights=w)) ** 2)
    else:
        tss = np.dot(wy, wy)
    return LeastSquares(beta, bse, cov, ci, 1 - ssr / tss, scale, df_resid)


def ols_fit(x, y, *, through_origin: bool = False) -> dict:
    """Ordinary least squares ``y = slope * x + intercept`` (statsmodels' OLS, :func:`least_squares`), SI in, SI out.

    Returns slope, intercept, their standard errors and 95 % confidence intervals, R^2 (uncentered
    when ``through_origin``), the residual standard error ``rse``, ``n``, residual degrees of freedom
    and the covariance ``[[var(intercept), cov], [cov, var(slope)]]``.  With no residual degree of
    freedom (two points for a line) the uncertainties are ``None``.

    Parameters
    ----------
    x, y : array-like
        The points (SI; slope in units of y per unit of x).
    through_origin : bool
        Fit ``y = slope * x`` (intercept 0).
    """
    import numpy as np

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = len(x)
    k = 1 if through_origin else 2
    if n < k:
        raise ValueError("not enough points for a fit")
    X = x[:, None] if through_origin else np.column_stack([np.ones(n), x])   # columns [1, x]
    if n == k:
        coef = np.linalg.solve(X, y)
        slope, icpt = (coef[0], 0.0) if through_origin else (coef[1], coef[0])
        return {"slope": float(slope), "intercept": float(icpt), "slope_stderr": None, "intercept_stderr": None,
                "slope_ci95": None, "intercept_ci95": None, "r2": 1.0, "rse": None, "n": n, "dof": 0,
                "cov": None, "through_origin": through_origin}
    r = least_squares(y, X)
    ci, cov = r.ci95, r.cov
    if through_origin:
        out = {"slope": r.params[0], "intercept": 0.0, "slope_stderr": r.bse[0], "intercept_stderr": 0.0,
               "slope_ci95": ci[0].tolist(), "intercept_ci95": [0.0, 0.0],
               "cov": [[0.0, 0.0], [0.0, float(cov[0, 0])]]}
    else:
        out = {"slope": r.params[1], "intercept": r.params[0], "slope_stderr": r.bse[1],
               "intercept_stderr": r.bse[0], "slope_ci95": ci[1].tolist(), "intercept_ci95": ci[0].tolist(),
               "cov": cov.tolist()}
    out.update({"r2": float(r.rsquared), "rse": float(math.sqrt(r.scale)), "n": int(n), "dof": int(r.df_resid),
                "through_origin": through_origin})
    return {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in out.items()}


def scale_fit(fit: dict, f: float) -> dict:
    """A fit's slope/intercept quantities multiplied by ``f`` (unit change at the edge).

    Parameters
    ----------
    fit : dict
        A result of :func:`ols_fit` or :func:`origin_fit`.
    f : float
        The factor (the covariance is scaled by ``f**2``).
    """
    import numpy as np

    out = dict(fit)
    for k in ("slope", "intercept", "slope_stderr", "intercept_stderr", "rse"):
        if out.get(k) is not None:
            out[k] = out[k] * f
    for k in ("slope_ci95", "intercept_ci95"):
        if out.get(k) is not None:
            out[k] = [v * f for v in out[k]]
    if out.get("cov") is not None:
        out["cov"] = (np.asarray(out["cov"]) * f * f).tolist()
    return out


def robust_sigma(r) -> float:
    """1.4826 * median absolute deviation (a standard deviation robust to outliers).

    Parameters
    ----------
    r : array-like
        Residuals (non-finite ones are dropped); the result is in their unit.
    """
    import numpy as np

    r = np.asarray(r, float)
    r = r[np.isfinite(r)]
    if len(r) == 0:
        return float("nan")
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def origin_fit(x, y, sx=None, sy=None) -> dict:
    """``y = K x`` through the origin with 95 % interval.

    With per-point standard errors of both variables (``sx``, ``sy``: plateau std / sqrt(n)) the fit
    is weighted least squares with the effective variance ``sy^2 + K^2 sx^2`` (errors in the rotor
    speed matter as much as in the thrust), iterated on K, and the interval is scaled by the
    residuals (statsmodels' WLS, :func:`least_squares`); otherwise ordinary least squares.

    Parameters
    ----------
    x, y : array-like
        The points (SI).
    sx, sy : array-like, optional
        Standard errors of each ``x`` and ``y`` (their units).
    """
    import numpy as np

    x, y = np.asarray(x, float), np.asarray(y, float)
    f = ols_fit(x, y, through_origin=True)
    f["method"] = "OLS"
    if sx is None or sy is None:
        return f
    sx, sy = np.asarray(sx, float), np.asarray(sy, float)
    if not (np.all(np.isfinite(sx)) and np.all(np.isfinite(sy)) and np.all(sy > 0)) or len(x) < 3:
        return f
    K = f["slope"]
    for _ in range(4):
        wts = 1.0 / (sy ** 2 + (K * sx) ** 2)
        rr = least_squares(y, x[:, None], weights=wts)
        K = float(rr.params[0])
    ci = rr.ci95[0]
    return {"slope": K, "intercept": 0.0, "slope_stderr": float(rr.bse[0]), "intercept_stderr": 0.0,
            "slope_ci95": [float(ci[0]), float(ci[1])], "intercept_ci95": [0.0, 0.0], "r2": float(rr.rsquared),
            "rse": float(math.sqrt(rr.scale)), "n": int(len(x)), "dof": int(rr.df_resid), "through_origin": True,
            "cov": [[0.0, 0.0], [0.0, float(rr.bse[0] ** 2)]],
            "method": "WLS, effective variance from the plateau scatter (scaled by the residuals)"}
