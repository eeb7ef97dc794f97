"""Monte Carlo model-form draws: stated distributions, old draws unchanged when off, per-rotor K_T in the plant."""
import numpy as np
import pytest
import yaml

from sim.plant.model import hover_trim
from sim.plant.model_form import model_form_sources
from sim.stages.montecarlo import draw_vehicles

N = 2000
#: sd of a sample sd of n normals is sd / sqrt(2 (n - 1)): 4 of those is the tolerance (false alarm ~6e-5)
REL_TOL = 4 / np.sqrt(2 * (N - 1))

HOLDOUT = {"thrust_K_T_points": [{"motor": "1", "measured": 1.0, "predicted": 1.06, "held_out": True},
                                 {"motor": "2", "measured": 2.0, "predicted": 1.88, "held_out": True},
                                 {"motor": "3", "measured": 3.0, "predicted": 9.0, "held_out": False}],
           "electrical_power_K_Q_points": [{"motor": "1", "measured": 10.0, "predicted": 8.0, "held_out": True}]}
ENDURANCE = {"time_s": [0.0, 100.0, 200.0, 300.0, 400.0], "voltage_V": [12.0, 11.0, float("nan"), 10.0, 9.0],
             "knee_s": 350.0, "log": "endurance"}
CT = {"1": 0.0140, "2": 0.0150, "3": 0.0130, "4": 0.0140}
CP = {"1": 0.0030, "2": 0.0033, "3": 0.0029, "4": 0.0032}


@pytest.fixture(scope="module")
def tree(params_path):
    t = yaml.safe_load(open(params_path, encoding="utf-8"))
    for i in t["motors"]:
        t["motors"][i]["propeller"] = {"C_T": {"value": CT[i], "unit": "1"}, "C_P": {"value": CP[i], "unit": "1"}}
    return t


@pytest.fixture(scope="module")
def mf(veh, tree):
    return model_form_sources(tree, veh, {"holdout": HOLDOUT, "endurance": ENDURANCE}, motor_lag=True,
                              position_tol_m=0.004, tau_range_rel=(0.5, 2.0))


@pytest.fixture(scope="module")
def drawn(veh, tree, mf):
    return draw_vehicles(veh, tree, N, seed=11, model_form=mf["drawn"])


def _rel_sd(values):
    d = np.asarray(values, float)
    return d / d.mean() - 1.0


def test_sources_read_the_evidence(mf):
    d = mf["drawn"]
    assert set(d) == {"rotor_spread", "holdout_error", "battery_voltage", "motor_tau", "geometry"}
    ct = np.array(list(CT.values()))
    assert d["rotor_spread"]["parameters"]["sd_K_T"] == pytest.approx(np.std(ct, ddof=1) / ct.mean())
    # held-out thrusts: errors +6 % and -6 % (the in-sample point is left out): RMS 6 %; power -20 %
    assert d["holdout_error"]["parameters"]["sd_K_T"] == pytest.approx(0.06)
    assert d["holdout_error"]["parameters"]["sd_K_Q"] == pytest.approx(0.20)
    assert d["battery_voltage"]["parameters"]["V_range_V"] == [10.0, 12.0]     # NaN and after-knee dropped
    assert d["rotor_spread"]["source"] == "identified" and d["geometry"]["source"] == "assumed"
    assert d["motor_tau"]["source"] == "assumed"


def test_switched_off_or_unsupported_sources_are_not_drawn(veh, tree):
    m = model_form_sources(tree, veh, {}, sources=["holdout_error", "battery_voltage", "motor_tau"])
    assert m["drawn"] == {}
    assert set(m["not_drawn"]) == {"rotor_spread", "holdout_error", "battery_voltage", "motor_tau", "geometry"}
    assert m["not_drawn"]["rotor_spread"].startswith("switched off")
    with pytest.raises(ValueError, match="unknown model_form"):
        model_form_sources(tree, veh, {}, sources=["wind"])


def test_drawn_spreads_match_the_stated_distributions(veh, mf, drawn):
    vs = drawn[0]
    p_rs, p_ho = mf["drawn"]["rotor_spread"]["parameters"], mf["drawn"]["holdout_error"]["parameters"]
    fT = np.array([v.rotor_thrust_scale for v in vs])          # (N, 4)
    # each rotor: product of two independent normals' factors, (1 + a z1)(1 + b z2): sd^2 = a^2 + b^2 + a^2 b^2
    a, b = p_rs["sd_K_T"], p_ho["sd_K_T"]
    want = np.sqrt(a * a + b * b + a * a * b * b)
    for m in range(4):
        assert fT[:, m].std(ddof=1) == pytest.approx(want, rel=REL_TOL)
        assert abs(fT[:, m].mean() - 1) < 4 * want / np.sqrt(N)
    # the held-out part is common to the rotors, the spread part independent: corr = b^2 / sd^2
    c = np.corrcoef(fT[:, 0], fT[:, 1])[0, 1]
    assert c == pytest.approx(b * b / want ** 2, abs=4 / np.sqrt(N))
    # battery voltage: the curve at a uniform time in [0, 300] s (the gap at 200 s skipped): 12 -> 11 V over
    # 0-100 s (probability 1/3, V uniform on [11, 12]), 11 -> 10 V over 100-300 s (2/3, uniform on [10, 11])
    V = np.array([v.battery_voltage for v in vs])
    mean = 11.5 / 3 + 2 * 10.5 / 3
    sd = np.sqrt((11.5 ** 2 + 1 / 12) / 3 + 2 * (10.5 ** 2 + 1 / 12) / 3 - mean ** 2)
    assert V.min() >= 10.0 and V.max() <= 12.0
    assert V.mean() == pytest.approx(mean, abs=4 * sd / np.sqrt(N))
    assert V.std(ddof=1) == pytest.approx(sd, rel=REL_TOL)
    # tau: log-uniform on [0.5, 2] x tau: ln(tau / tau0) uniform on [ln 0.5, ln 2], sd = ln 4 / sqrt(12)
    lt = np.log(np.array([v.tau for v in vs]) / veh.tau)
    assert lt.min() >= np.log(0.5) - 1e-12 and lt.max() <= np.log(2) + 1e-12
    assert lt.std(ddof=1) == pytest.approx(np.log(4) / np.sqrt(12), rel=REL_TOL)
    # geometry: uniform +-4 mm per axis, sd = 4 mm / sqrt(3)
    d = np.array([v.rotor_positions - veh.rotor_positions for v in vs])
    assert np.abs(d).max() <= 0.004
    assert d[:, :, 0].std(ddof=1, axis=0) == pytest.approx(np.full(4, 0.004 / np.sqrt(3)), rel=REL_TOL)


def test_sources_switched_off_give_the_old_draws_exactly(veh, tree, mf):
    old = draw_vehicles(veh, tree, 20, seed=3)
    new = draw_vehicles(veh, tree, 20, seed=3, model_form=mf["drawn"])
    off = draw_vehicles(veh, tree, 20, seed=3, model_form={})
    for a, b, c in zip(old[0], new[0], off[0]):
        for f in ("mass", "K_T", "K_Q"):
            assert getattr(a, f) == getattr(b, f) == getattr(c, f)
        assert np.array_equal(a.inertia, b.inertia) and np.array_equal(a.rpmv_slope, b.rpmv_slope)
        assert np.array_equal(a.rpmv_intercept, b.rpmv_intercept)
        assert np.array_equal(a.noise_psd["motors_on"]["gyro"], b.noise_psd["motors_on"]["gyro"])
        assert c.rotor_thrust_scale is None and c.battery_voltage == a.battery_voltage
    for da, db in zip(old[1], new[1]):
        assert {k: da[k] for k in da} == {k: db[k] for k in da}
    # one source off leaves the others' draws unchanged (fixed slots)
    less = {k: v for k, v in mf["drawn"].items() if k != "battery_voltage"}
    part = draw_vehicles(veh, tree, 5, seed=3, model_form=less)
    for a, b in zip(part[0], new[0][:5]):
        assert np.array_equal(a.rotor_thrust_scale, b.rotor_thrust_scale) and a.tau == b.tau
        assert a.battery_voltage == veh.battery_voltage


def test_per_rotor_K_T_reaches_the_plant(veh):
    # a weak rotor 1 (thrust and torque 10 % low, ratio kept): the level trim needs it faster, the others equal
    weak = veh.replace(rotor_thrust_scale=np.array([0.9, 1, 1, 1.0]), rotor_torque_scale=np.array([0.9, 1, 1, 1.0]))
    assert weak.effectiveness[2, 0] == pytest.approx(0.9 * veh.effectiveness[2, 0])
    t0, t1 = hover_trim(veh), hover_trim(weak)
    assert t1.thrust == pytest.approx(t0.thrust)                      # same thrusts: the layout is symmetric
    assert t1.omega[0] == pytest.approx(t0.omega[0] / np.sqrt(0.9))   # T = 0.9 K_T w^2
    assert t1.omega[1:] == pytest.approx(t0.omega[1:])
    assert t1.pwm[0] > t0.pwm[0] + 10


def test_the_stage_lists_every_drawn_quantity(veh, tree):
    from sim.stages.montecarlo import montecarlo_stage

    tiny = {"chunk_size": 2, "duration_s": 3.0, "stats_from_s": 1.0, "progress": False, "motor_lag": True}
    r = montecarlo_stage(veh, tree, n=2, seed=1, settings=tiny, evidence={"holdout": HOLDOUT, "endurance": ENDURANCE})
    u = r["results"]["montecarlo"]["uncertainty"]
    for name in ("rotor_spread", "holdout_error", "battery_voltage", "motor_tau", "geometry", "inertia",
                 "K_T_K_Q", "rpm_per_volt_lines", "noise_gyro_x", "noise_baro"):
        assert {"distribution", "parameters", "source", "basis"} <= set(u[name]), name
        assert u[name]["source"] in ("identified", "assumed")
    assert u["noise_baro"]["source"] == "assumed"     # the fixture's barometer power has no stderr
    assert u["not_drawn"] == {}


def test_the_report_shows_the_drawn_uncertainty():
    from aliv3_ident.report.html import montecarlo_html

    unc = {"geometry": {"kind": "model_form", "quantity": "rotor hub position", "distribution": "uniform, per axis",
                        "parameters": {"half_width_m": 0.003}, "source": "assumed", "basis": "stated"},
           "not_drawn": {"motor_tau": "the loop flies no motor lag"}}
    h = montecarlo_html({"montecarlo": {"uncertainty": unc}})
    assert "Drawn uncertainty" in h and "half_width_m 0.003" in h and "assumed" in h and "motor_tau" in h


def test_every_model_form_draw_names_the_bench_test_that_identifies_it():
    from sim.analysis.metrics import bench_test

    assert "motor 4" in bench_test("K_T_4") and "thrust" in bench_test("K_T_4")
    assert "motor 2" in bench_test("K_Q_2")
    assert "endurance" in bench_test("battery_voltage")
    assert "rotor 3" in bench_test("pos_x_3") and "x" in bench_test("pos_x_3")
    assert "step-response" in bench_test("tau_model")
    assert bench_test("something_new").startswith("the bench test that identifies")
