"""LQR poles (Tables 4.1, 4.3), discrete designs (Figure 4.13) and step metrics (Table 4.2)."""
import math

import numpy as np
import pytest
import scipy.linalg as sla

from sim.control.lqr import (Q6, Q12, R6, R12, LQRError, c2d_zoh, dlqr_zoh, initial_response, lqr,
                         lqr_controllable, lqrd, step_metrics)

# Table 4.1 as printed, with "9.42" read as 0.942 (thesis erratum E19); the last two are numerically zero
TABLE_4_1 = [("-15.9", "0"), ("-11.1", "0"), ("-1.09", "0.942"), ("-1.09", "-0.942"),
             ("-1.09", "0.945"), ("-1.09", "-0.945"), ("-0.95", "0"), ("-0.95", "0"),
             ("-0.55", "0.50"), ("-0.55", "-0.50")]
# Table 4.3 real parts, printed with 2 decimals after rounding to 3 significant digits
# ("-15.80", "-11.00", ..., "-0.80"): the precision is the coarser of the two
TABLE_4_3 = [-15.8, -11.0, -1.60, -1.59, -0.80, -0.80]
# 4-digit reference values of the 6-state poles
DESIGN_6 = [-15.82, -11.03, -1.598, -1.589, complex(-0.801, 0.617), complex(-0.801, -0.617)]
# Table 4.2: rise (0-90 %) and 2 % settling [s]
TABLE_4_2 = {"phi": (1.52, 2.60), "theta": (1.54, 2.52)}


def _half(s):
    return 0.5 * 10.0 ** -len(s.split(".")[1]) if "." in s else 0.5


def test_plain_care_rejected_on_12_states(lin):
    with pytest.raises(LQRError, match="not stabilisable"):
        lqr(lin.A, lin.B, Q12, R12)


def test_table_4_1_poles(lin):
    r = lqr_controllable(lin.A, lin.B, Q12, R12)
    poles = list(r.poles)
    assert r.info["rank"] == 10
    for rs, is_ in TABLE_4_1:
        p = complex(float(rs), float(is_))
        j = int(np.argmin([abs(z - p) for z in poles]))
        z = poles.pop(j)
        assert abs(z.real - p.real) <= _half(rs) * 1.0001, (rs, is_, z)
        assert abs(z.imag - p.imag) <= _half(is_) * 1.0001, (rs, is_, z)
    # the remaining two: the uncontrollable Jordan block at 0 (printed 2.19e-17 +/- 1.97e-10j)
    assert len(poles) == 2 and all(abs(z) < 1e-6 for z in poles)
    # closed-loop stable on the controllable subspace
    assert np.all(r.info["poles_controllable"].real < 0)


def test_6state_poles(lin6):
    r = lqr(lin6.A, lin6.B, Q6, R6)
    re = np.sort(r.poles.real)
    for a, b in zip(re, sorted(TABLE_4_3)):
        tol = max(0.5 * 10 ** (math.floor(math.log10(abs(b))) - 2), 0.005)
        assert abs(a - b) <= tol * 1.0001
    ours = sorted(r.poles, key=lambda z: (z.real, z.imag))
    ref = sorted(DESIGN_6, key=lambda z: (complex(z).real, complex(z).imag))
    for a, b in zip(ours, ref):
        assert abs(a - b) <= 1e-3 * abs(b)


def test_discrete_poles_inside_unit_circle(lin6):
    d1 = lqrd(lin6.A, lin6.B, Q6, R6, 0.02)
    d2 = dlqr_zoh(lin6.A, lin6.B, Q6, R6, 0.02)
    assert np.abs(d1.poles).max() < 1 and np.abs(d2.poles).max() < 1
    # lqrd and dlqr on the ZOH plant agree within 1 %; both differ from the continuous gain
    K = lqr(lin6.A, lin6.B, Q6, R6).K
    assert np.linalg.norm(d1.K - d2.K) / np.linalg.norm(d1.K) < 0.01
    assert np.linalg.norm(d1.K - K) / np.linalg.norm(K) > 0.05
    # the discrete poles map the continuous ones for Ts -> 0
    d_fast = lqrd(lin6.A, lin6.B, Q6, R6, 1e-4)
    pc = lqr(lin6.A, lin6.B, Q6, R6).poles
    zc = np.sort_complex(np.log(d_fast.poles) / 1e-4)
    np.testing.assert_allclose(np.sort(zc.real), np.sort(pc.real), rtol=2e-3)


def test_van_loan_cost_analytic():
    """Integrator x' = u: Qd = Q T, Nd = Q T^2/2, Rd = R T + Q T^3/3 (exact discretised cost)."""
    Q, R, T = 3.0, 0.5, 0.1
    d = lqrd(np.zeros((1, 1)), np.ones((1, 1)), [[Q]], [[R]], T)
    assert d.info["Qd"][0, 0] == pytest.approx(Q * T)
    assert d.info["Nd"][0, 0] == pytest.approx(Q * T ** 2 / 2)
    assert d.info["Rd"][0, 0] == pytest.approx(R * T + Q * T ** 3 / 3)


def test_c2d_zoh_double_integrator():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd = c2d_zoh(A, B, 0.02)
    np.testing.assert_allclose(Ad, [[1, 0.02], [0, 1]])
    np.testing.assert_allclose(Bd, [[0.02 ** 2 / 2], [0.02]])


def test_step_metrics_first_order():
    """y = 1 - exp(-t/T): rise 0 -> 90 % = T ln 10, 2 % settling = T ln 50."""
    T = 0.7
    t = np.linspace(0, 10, 100001)
    m = step_metrics(t, 1 - np.exp(-t / T))
    assert m["rise_s"] == pytest.approx(T * math.log(10), abs=2e-4)
    assert m["settle_s"] == pytest.approx(T * math.log(50), abs=2e-4)
    # decaying response from 0.2 to 0 gives the same numbers
    m2 = step_metrics(t, 0.2 * np.exp(-t / T), y_final=0.0)
    assert m2["rise_s"] == pytest.approx(m["rise_s"], abs=2e-4)


def test_step_metrics_measure_as_python_controls_step_info():
    """The written-out measurement equals control.step_info on the normalised response, bit for bit:
    overshooting, undershooting, noisy, never-settling and decaying responses, offset time axes."""
    control = pytest.importorskip("control")
    rng = np.random.default_rng(4)
    t = np.linspace(2.0, 12.0, 5001)
    tt = t - t[0]
    cases = [1 - np.exp(-tt / 0.7),
             1 - np.exp(-tt / 0.4) * np.cos(6 * tt),                         # overshoot
             1 - np.exp(-tt / 0.5) * (1 + 3 * tt) + 0.004 * rng.standard_normal(tt.size),
             np.minimum(tt / 3, 0.92) + 0.05 * np.sin(9 * tt),               # never settles in the band
             -0.3 * np.sin(tt) * np.exp(-tt) + 1 - np.exp(-tt / 0.9)]        # undershoot first
    seen = set()
    for y in cases:
        for limits, band in (((0.0, 0.9), 0.02), ((0.1, 0.9), 0.05)):
            m = step_metrics(t, y, y0=y[0], y_final=1.0, rise_limits=limits, settle=band)
            s = (y - y[0]) / (1.0 - y[0])
            ref = control.step_info(s, t - t[0], yfinal=1.0, SettlingTimeThreshold=band, RiseTimeLimits=limits)
            for ours, theirs in (("rise_s", "RiseTime"), ("settle_s", "SettlingTime"), ("overshoot_pct", "Overshoot")):
                a, b = m[ours], float(ref[theirs])
                assert (math.isnan(a) and math.isnan(b)) or a == b, (ours, a, b)
            seen |= {"overshoot" if m["overshoot_pct"] > 0 else "none", "unsettled" if math.isnan(m["settle_s"]) else "settled"}
    assert seen == {"overshoot", "none", "unsettled", "settled"}


def test_initial_response_equals_python_controls(lin6):
    """The written-out linear response is control.initial_response's, bit for bit (the 6-state
    design, an oscillating and a random stable closed loop, an offset time axis); bad times are refused."""
    control = pytest.importorskip("control")
    rng = np.random.default_rng(7)
    K6 = lqr(lin6.A, lin6.B, Q6, R6).K
    A2, B2 = np.array([[0.0, 1.0], [-4.0, -0.3]]), np.zeros((2, 1))
    M = rng.normal(size=(5, 5))
    A5 = M - (np.abs(np.linalg.eigvals(M)).max() + 0.5) * np.eye(5)
    for A, B, K, x0, t in ((lin6.A, lin6.B, K6, [0, 0, 0, -1.0, 0.2, 0.2], np.linspace(0, 12, 2401)),
                           (A2, B2, np.zeros((1, 2)), [1.0, 0.0], np.linspace(3.0, 9.0, 601)),
                           (A5, np.zeros((5, 2)), np.zeros((2, 5)), rng.normal(size=5), np.linspace(0, 4, 97))):
        ours = initial_response(A, B, K, x0, t)
        n = A.shape[0]
        sys = control.ss(np.asarray(A) - np.asarray(B) @ K, np.zeros((n, 1)), np.eye(n), np.zeros((n, 1)))
        ref = np.asarray(control.initial_response(sys, t, np.asarray(x0, float)).outputs).T
        assert ours.shape == (len(t), n)
        assert np.array_equal(ours, ref)
    assert np.any(initial_response(A2, B2, np.zeros((1, 2)), [1.0, 0.0], np.linspace(0, 9, 901))[:, 0] < -0.5)
    with pytest.raises(ValueError, match="equally spaced"):
        initial_response(A2, B2, np.zeros((1, 2)), [1.0, 0.0], [0.0, 0.1, 0.3])
    with pytest.raises(ValueError, match="two times"):
        initial_response(A2, B2, np.zeros((1, 2)), [1.0, 0.0], [0.0])


def test_plain_care_check_reports_what_python_controls_lqr_does(lin):
    """The control stage's information row calls scipy's CARE solver directly; python-control's lqr
    (without slycot) fails on the 12-state problem with the same exception."""
    control = pytest.importorskip("control")
    from sim.stages.chapter4 import _plain_care_check

    row = _plain_care_check(lin)
    assert row["status"] == "info" and "not stabilisable" in row["ours"]
    try:
        control.lqr(lin.A, lin.B, Q12, R12)
        theirs = "returned"
    except Exception as exc:  # noqa: BLE001 - whatever it raises
        theirs = f"raised {type(exc).__name__}: {exc}"
    if theirs == "returned":
        assert "returned silently" in row["reason"]
    else:
        assert f"solve_continuous_are {theirs}" in row["reason"]


def test_table_4_2_step_metrics(lin6):
    K = lqr(lin6.A, lin6.B, Q6, R6).K
    t = np.linspace(0, 12, 12001)
    x = initial_response(lin6.A, lin6.B, K, [0, 0, 0, -1.0, 0.2, 0.2], t)  # X0 = [0,0,0,-2,.2,.2] - X_ref
    for name, i in (("phi", 4), ("theta", 5)):
        m = step_metrics(t, x[:, i], y_final=0.0)
        rise, settle = TABLE_4_2[name]
        assert m["rise_s"] == pytest.approx(rise, rel=0.03)
        assert m["settle_s"] == pytest.approx(settle, rel=0.03)
    mz = step_metrics(t, x[:, 3], y_final=0.0)
    # Table 4.2 prints 2.60 s / 3.04 s for Z, which the stated weights cannot give (thesis erratum E20: 2.92 / 3.66 s)
    assert mz["rise_s"] == pytest.approx(2.92, abs=0.02)
    assert mz["settle_s"] == pytest.approx(3.66, abs=0.02)
    assert abs(mz["rise_s"] - 2.60) > 0.2 and abs(mz["settle_s"] - 3.04) > 0.4


def test_lqr_guard_accepts_a_good_problem():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    r = lqr(A, B, np.eye(2), [[1.0]])
    # analytic: K = [1, sqrt(3)] for the double integrator with Q = I, R = 1
    np.testing.assert_allclose(r.K, [[1.0, math.sqrt(3.0)]], rtol=1e-10)
    S = r.S
    np.testing.assert_allclose(A.T @ S + S @ A - S @ B @ B.T @ S + np.eye(2), 0, atol=1e-10)
    assert sla.norm(S - S.T) < 1e-12


def test_riccati_gains_are_python_controls(lin6):
    """care_gain / dare_gain compute what control.lqr / control.dlqr return (scipy path), bit for bit."""
    import control

    from sim.control.lqr import Q6, R6, c2d_zoh, care_gain, dare_gain

    rng = np.random.default_rng(3)
    cases = [(lin6.A, lin6.B, np.asarray(Q6, float), np.asarray(R6, float))]
    for _ in range(3):
        A = rng.normal(size=(4, 4))
        B = rng.normal(size=(4, 2))
        M = rng.normal(size=(4, 4))
        cases.append((A, B, M @ M.T + np.eye(4), np.diag(rng.uniform(0.5, 2.0, 2))))
    for A, B, Q, R in cases:
        K, S, E = care_gain(A, B, Q, R)
        Kc, Sc, Ec = control.lqr(A, B, Q, R)
        np.testing.assert_array_equal(K, Kc)
        np.testing.assert_array_equal(S, Sc)
        Ad, Bd = c2d_zoh(A, B, 0.02)
        N = 1e-3 * rng.normal(size=B.shape)
        K, S, E = dare_gain(Ad, Bd, Q, R, N)
        Kc, Sc, Ec = control.dlqr(Ad, Bd, Q, R, N)
        np.testing.assert_array_equal(K, Kc)
        np.testing.assert_array_equal(S, Sc)
        np.testing.assert_array_equal(np.sort_complex(E), np.sort_complex(Ec))
    with pytest.raises(ValueError, match="symmetric"):
        care_gain(lin6.A, lin6.B, np.triu(np.ones((6, 6))), np.asarray(R6, float))
