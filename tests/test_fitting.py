"""The written-out least squares equals statsmodels' OLS and WLS to the bit (statsmodels is the oracle)."""
import numpy as np
import pytest

from aliv3_ident.identify.fitting import least_squares, ols_fit, origin_fit


def _cases():
    rng = np.random.default_rng(11)
    for n in (3, 4, 7, 19, 60):
        x = np.sort(rng.uniform(1100.0, 1900.0, n))                  # PWM-like [us]
        y = 0.055 * x - 38.0 + rng.normal(0.0, 0.8, n)
        yield np.column_stack([np.ones(n), x]), y, None               # a line with its intercept
        yield x[:, None], 3e-6 * x ** 2 + rng.normal(0.0, 1e-3, n), None    # through the origin
        yield x[:, None], 2.0 * x + rng.normal(0.0, 5.0, n), rng.uniform(0.2, 3.0, n)   # WLS
    yield np.full((5, 1), 2.5), np.array([1.0, 1.2, 0.9, 1.1, 1.05]), None   # a constant column: centred R^2
    yield np.column_stack([np.ones(4), np.zeros(4)]), np.array([1.0, 2.0, 3.0, 5.0]), None   # rank-deficient


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_least_squares_equals_statsmodels_bit_for_bit():
    lm = pytest.importorskip("statsmodels.regression.linear_model")
    seen = 0
    for X, y, w in _cases():
        ours = least_squares(y, X, weights=w)
        ref = (lm.OLS(y, X) if w is None else lm.WLS(y, X, weights=w)).fit()
        for name in ("params", "bse"):
            assert np.array_equal(getattr(ours, name), getattr(ref, name), equal_nan=True), name
        assert np.array_equal(ours.ci95, np.asarray(ref.conf_int(0.05)), equal_nan=True)
        assert np.array_equal(ours.cov, np.asarray(ref.cov_params()), equal_nan=True)
        for name in ("rsquared", "scale", "df_resid"):
            a, b = float(getattr(ours, name)), float(getattr(ref, name))
            assert a == b or (np.isnan(a) and np.isnan(b)), (name, a, b)
        seen += 1
    assert seen == 17


def test_the_fits_keep_their_known_truth():
    """Round trip on synthetic data with known truth: the line, the origin fit and its WLS."""
    rng = np.random.default_rng(5)
    x = np.linspace(1150.0, 1750.0, 40)
    f = ols_fit(x, 0.05 * x - 35.0 + rng.normal(0.0, 0.2, x.size))
    assert abs(f["slope"] - 0.05) < 3 * f["slope_stderr"] and f["dof"] == 38
    assert f["slope_ci95"][0] < 0.05 < f["slope_ci95"][1] and f["r2"] > 0.99
    w = np.linspace(300.0, 700.0, 12)
    thrust = 1.4e-5 * w ** 2 * (1 + rng.normal(0.0, 0.01, w.size))
    g = origin_fit(w ** 2, thrust, sx=np.full(w.size, 50.0), sy=np.full(w.size, 0.02))
    assert g["method"].startswith("WLS") and abs(g["slope"] / 1.4e-5 - 1) < 0.02
    assert g["slope_ci95"][0] < g["slope"] < g["slope_ci95"][1]
