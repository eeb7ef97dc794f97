"""Least-squares fits of the actuator analyses (thesis 3.2.3-3.2.8): OLS lines, origin fits, robust sigma."""

from __future__ import annotations

import math

__all__ = ["ols_fit", "scale_fit", "robust_sigma", "origin_fit"]


def ols_fit(x, y, *, through_origin: bool = False) -> dict:
    """Ordinary least squares ``y = slope * x + intercept`` (statsmodels), SI in, SI out.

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
    # the regression module alone: statsmodels.api also loads the formula, graphics and time
    # series packages (~0.5 s more on every cold run)
    from statsmodels.regression.linear_model import OLS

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
    r = OLS(y, X).fit()
    ci = np.asarray(r.conf_int(0.05))
    cov = np.asarray(r.cov_params())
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
    residuals (statsmodels WLS); otherwise ordinary least squares.

    Parameters
    ----------
    x, y : array-like
        The points (SI).
    sx, sy : array-like, optional
        Standard errors of each ``x`` and ``y`` (their units).
    """
    import numpy as np
    from statsmodels.regression.linear_model import WLS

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
        rr = WLS(y, x[:, None], weights=wts).fit()
        K = float(rr.params[0])
    ci = np.asarray(rr.conf_int(0.05))[0]
    return {"slope": K, "intercept": 0.0, "slope_stderr": float(rr.bse[0]), "intercept_stderr": 0.0,
            "slope_ci95": [float(ci[0]), float(ci[1])], "intercept_ci95": [0.0, 0.0], "r2": float(rr.rsquared),
            "rse": float(math.sqrt(rr.scale)), "n": int(len(x)), "dof": int(rr.df_resid), "through_origin": True,
            "cov": [[0.0, 0.0], [0.0, float(rr.bse[0] ** 2)]],
            "method": "WLS, effective variance from the plateau scatter (scaled by the residuals)"}
