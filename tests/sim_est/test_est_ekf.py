"""Attitude EKF of Algorithm 4.1 on synthetic data of known truth."""
import math

import numpy as np
import pytest

from sim.estimation.ekf import (THESIS_RK_PRINTED, AttitudeEKF, attitude_tuning, steady_state_covariance)

G = 9.81
T = 0.02


def synthetic(n_steps, rng, *, amp=0.05, bias=(0.0, 0.0), sg=(0.05, 0.04), sa=(1.0, 0.8), n=1):
    """Known attitude phi = amp sin(0.5 t), theta = amp cos(0.3 t), psi = 0; the gyro measures the body
    rates P = phi', Q = theta' cos(phi), R = -theta' sin(phi) (from the exact increments) + bias + noise."""
    t = np.arange(n_steps + 1) * T
    phi = amp * np.sin(0.5 * t)
    th = amp * np.cos(0.3 * t)
    # rates that reproduce the sampled angles exactly with the filter's Euler step x_k = x_(k-1) + T u_k
    p = np.diff(phi) / T
    q = np.diff(th) / T
    gyro = np.empty((n, n_steps, 3))
    phm = 0.5 * (phi[1:] + phi[:-1])
    gyro[..., 0] = p + bias[0] + sg[0] * rng.standard_normal((n, n_steps))
    gyro[..., 1] = q * np.cos(phm) + bias[1] + sg[1] * rng.standard_normal((n, n_steps))
    gyro[..., 2] = -q * np.sin(phm)
    acc = np.empty((n, n_steps, 3))
    acc[..., 0] = -G * np.sin(th[1:]) + sa[0] * rng.standard_normal((n, n_steps))
    acc[..., 1] = G * np.cos(th[1:]) * np.sin(phi[1:]) + sa[1] * rng.standard_normal((n, n_steps))
    acc[..., 2] = G
    return phi[1:], th[1:], gyro, acc


def test_eq_4_27_reproduced_from_params(veh):
    """R_k of eq. 4.27 is the motors-on powers with the gyro ones in (deg/s)^2/Hz (printed 4 decimals)."""
    lit = attitude_tuning(veh, "thesis_literal")
    assert np.allclose(lit.Rk, THESIS_RK_PRINTED, atol=0.5e-4)
    con = attitude_tuning(veh, "consistent")
    assert con.Rk[2] == pytest.approx(6.1655e-05) and con.Rk[3] == pytest.approx(2.4339e-05)
    # eq. 4.18: R_d = R_k / T, Q_d = Q_k T (A = 0)
    assert np.allclose(con.Rd, con.Rk / T) and np.allclose(con.Qd, 5e-5 * T)
    ps = attitude_tuning(veh, "per_step")
    assert np.allclose(ps.Rd, THESIS_RK_PRINTED, atol=0.5e-4) and np.allclose(ps.Qd, 5e-5)
    with pytest.raises(ValueError, match="variant"):
        attitude_tuning(veh, "nonsense")


def test_steady_state_matches_scalar_riccati():
    """Random walk x_k = x_(k-1) + w, y = c x + v: P^- = (Q + sqrt(Q^2 + 4 Q R / c^2)) / 2."""
    Q, R, c = 1e-6, 1.06, G
    P = steady_state_covariance(np.eye(1), np.array([[c]]), np.array([[Q]]), np.array([[R]]))
    Pm = 0.5 * (Q + math.sqrt(Q * Q + 4 * Q * R / c ** 2))
    assert P[0, 0] == pytest.approx(Pm * (R / c ** 2) / (Pm + R / c ** 2), rel=1e-9)


def test_converges_and_estimates_the_gyro_bias():
    rng = np.random.default_rng(1)
    bias = (0.02, -0.015)  # rad/s, large
    phi, th, gyro, acc = synthetic(6000, rng, bias=bias)
    sa, sg = np.array([1.0, 0.8]), np.array([0.05, 0.04])
    Rd = np.array([sa[0] ** 2, sa[1] ** 2, sg[0] ** 2, sg[1] ** 2])
    Qd = np.array([(sg[0] * T) ** 2, (sg[1] * T) ** 2])
    ekf = AttitudeEKF(T, Qd, Rd, estimate_bias=True, bias_q=1e-10, P0=[1e-2, 1e-2, 1e-3, 1e-3])
    out = ekf.run(gyro, acc)
    x = out["x"][0]
    late = slice(3000, None)
    assert np.allclose(x[late, 2].mean(), bias[0], atol=0.002)
    assert np.allclose(x[late, 3].mean(), bias[1], atol=0.002)
    err = np.hstack([x[late, 0] - phi[late], x[late, 1] - th[late]])
    assert abs(err.mean()) < 0.003 and err.std() < 0.02
    # the filter's own 2-sigma band holds ~95 % of the errors
    s_phi = np.sqrt(out["P"][0, late, 0, 0])
    inside = np.mean(np.abs(x[late, 0] - phi[late]) < 2 * s_phi)
    assert 0.85 < inside <= 1.0
    # the thesis's 2-state filter cannot remove the bias: offset ~ b T / K on phi
    ekf2 = AttitudeEKF(T, Qd, Rd)
    x2 = ekf2.run(gyro, acc)["x"][0]
    off = np.mean(x2[late, 0] - phi[late])
    assert off > 0.02  # tens of mrad, clearly worse
    K = ekf2.P[0, 0, 0] * G / (G * G * ekf2.P[0, 0, 0] + Rd[1])  # steady gain of the ay row on phi
    assert off == pytest.approx(bias[0] * T * (1 - G * K) / (G * K), rel=0.25)


def test_innovations_match_R_on_data_from_the_filter_model():
    """Data drawn from the model the filter assumes: innovations white with covariance S ~ R_d + C P C'."""
    rng = np.random.default_rng(7)
    n, N = 4000, 8
    Qd = np.array([1e-6, 4e-7])
    Rd = np.array([1.06, 0.65, 3e-3, 1.2e-3])
    # random-walk attitude driven by process noise, gyro = exact increments (the filter's input)
    w = rng.standard_normal((N, n, 2)) * np.sqrt(Qd)
    x = np.cumsum(w, axis=1)
    rates = np.diff(np.concatenate([np.zeros((N, 1, 2)), x], axis=1), axis=1) / T
    # the filter adds the rate to the state: feed the noise-free part 0 and let w be process noise
    gyro = np.zeros((N, n, 3))
    acc = np.zeros((N, n, 3))
    acc[..., 0] = -G * x[..., 1] + np.sqrt(Rd[0]) * rng.standard_normal((N, n))
    acc[..., 1] = G * x[..., 0] + np.sqrt(Rd[1]) * rng.standard_normal((N, n))
    del rates
    for full in (False, True):
        ekf = AttitudeEKF(T, Qd, Rd, n=N, full_rows=full)
        out = ekf.run(gyro, acc)
        nu = out["innovation"][:, 500:, :2]
        S = out["S"][:, 500:, :2, :2]
        nis = np.einsum("nki,nkij,nkj->nk", nu, np.linalg.inv(S), nu)
        assert nis.mean() == pytest.approx(2.0, rel=0.04)          # chi-square with 2 dof
        for j in range(2):
            var = nu[..., j].var()
            assert var == pytest.approx(S[..., j, j].mean(), rel=0.05)
            assert var == pytest.approx(Rd[j], rel=0.06)             # C P C' << R here
            r1 = np.mean([np.corrcoef(nu[i, 1:, j], nu[i, :-1, j])[0, 1] for i in range(N)])
            assert abs(r1) < 0.03                                     # white
        # gyro rows of Y: reproduced by D u, zero innovation
        assert np.all(out["innovation"][..., 2:] == 0.0)


def test_gyro_entries_of_R_do_not_reach_the_gain(veh):
    """Literal eq. 4.27 (gyro rows in (deg/s)^2/Hz) and SI give the same estimates; per-step does not."""
    rng = np.random.default_rng(3)
    phi, th, gyro, acc = synthetic(1500, rng, n=1)
    est = {}
    for v in ("consistent", "thesis_literal", "per_step"):
        tu = attitude_tuning(veh, v)
        est[v] = AttitudeEKF(T, tu.Qd, tu.Rd, full_rows=True).run(gyro, acc)["x"][0]
    assert np.max(np.abs(est["consistent"] - est["thesis_literal"])) < 1e-12
    assert np.max(np.abs(est["consistent"] - est["per_step"])) > 1e-2


def test_reduced_rows_equal_full_rows_and_batch_equals_single(veh):
    rng = np.random.default_rng(5)
    phi, th, gyro, acc = synthetic(800, rng, n=3)
    tu = [attitude_tuning(veh, v) for v in ("consistent", "per_step", "consistent")]
    Qd, Rd = np.array([t.Qd for t in tu]), np.array([t.Rd for t in tu])
    for model, bias in (("linear", False), ("nonlinear", False), ("linear", True), ("nonlinear", True)):
        a = AttitudeEKF(T, Qd, Rd, n=3, model=model, estimate_bias=bias).run(gyro, acc)["x"]
        b = AttitudeEKF(T, Qd, Rd, n=3, model=model, estimate_bias=bias, full_rows=True).run(gyro, acc)["x"]
        assert np.max(np.abs(a - b)) < 1e-12
        for i in range(3):
            s = AttitudeEKF(T, Qd[i], Rd[i], n=1, model=model, estimate_bias=bias).run(gyro[i:i + 1], acc[i:i + 1])["x"]
            assert np.max(np.abs(s[0] - a[i])) < 1e-12


def test_nonlinear_model_beats_linear_at_large_angles():
    """At 0.5 rad the small-angle C (a_y = g phi) is biased; h(x) = [-g sin(theta), g cos(theta) sin(phi)] is not."""
    rng = np.random.default_rng(11)
    phi, th, gyro, acc = synthetic(3000, rng, amp=0.5, sg=(0.01, 0.01), sa=(0.3, 0.3))
    Rd = np.array([0.09, 0.09, 1e-4, 1e-4])
    Qd = np.array([(0.01 * T) ** 2] * 2)
    err = {}
    for model in ("linear", "nonlinear"):
        x = AttitudeEKF(T, Qd, Rd, model=model, P0=1e-2).run(gyro, acc)["x"][0]
        err[model] = np.sqrt(np.mean((x[500:, 0] - phi[500:]) ** 2 + (x[500:, 1] - th[500:]) ** 2))
    assert err["nonlinear"] < 0.5 * err["linear"]
    assert err["nonlinear"] < 0.01


def test_bad_arguments():
    with pytest.raises(ValueError, match="Qd"):
        AttitudeEKF(T, np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="Rd must be positive"):
        AttitudeEKF(T, np.ones(2), np.zeros(4))
    with pytest.raises(ValueError, match="model"):
        AttitudeEKF(T, np.ones(2), np.ones(4), model="quaternion")
    with pytest.raises(ValueError, match="built for 2"):
        AttitudeEKF(T, np.ones(2), np.ones(4), n=2).reset(3)
