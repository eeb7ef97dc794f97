"""The noise stage's Welch estimator against scipy.signal.welch and against white noise of known power."""

import numpy as np
import pytest
from scipy.signal import welch

from aliv3_ident.identify.noise_stats import _welch, welch_psd


@pytest.mark.parametrize("n,nper", [(5000, 512), (4097, 256), (1000, 1000), (777, 64), (1025, 33)])
def test_welch_equals_scipy(n, nper):
    x = np.random.default_rng(n).normal(size=n) * 3.0 + 5.0
    f1, p1 = welch(x, fs=250.0, nperseg=nper, detrend="constant", scaling="density")
    f2, p2 = _welch(x, 250.0, nper)
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_allclose(p2, p1, rtol=1e-12, atol=0)


def test_white_noise_level_is_two_sigma2_over_rate():
    """One-sided PSD of white noise of variance sigma^2 sampled at fs is 2 sigma^2 / fs."""
    rate, sigma = 100.0, 0.02
    rng = np.random.default_rng(0)
    segs = [rng.normal(0.0, sigma, 20000), rng.normal(0.0, sigma, 12000)]
    f, psd, nper = welch_psd(segs, rate)
    band = (f > 1.0) & (f < 45.0)
    assert nper == 512
    assert np.mean(psd[band]) == pytest.approx(2 * sigma ** 2 / rate, rel=0.02)
