"""Realistic closed loop (4.3.2) and the validation verdict."""
import math

import numpy as np
import pytest
import yaml

from sim.analysis.closedloop import (X0_TEST1, X0_TEST2, ClosedLoop, EstimatedStateController, RealisticEstimator,
                            TrueStateChannel, merge_settings, run_loops)
from sim.control.controllers import StateFeedbackLQR, design_realistic
from sim.analysis.metrics import noisy_step_metrics
from sim.plant.params import load_params
from sim.protocols import Controller, Estimator, GyroPassThrough, HoldTrim, Sensor
from sim.stages.realistic import TABLE_4_5, realistic_stage
from sim.stages.verdict import DEFAULT_CRITERIA, validate_stage

SHORT = {"n_seeds": 2, "duration_s": 6.0, "ic_duration_s": 12.0, "stats_from_s": 2.0}


@pytest.fixture(scope="module")
def stage(veh):
    return realistic_stage(veh, SHORT)


def test_stage_keys_figures_and_thesis_order_of_magnitude(stage):
    R = stage["results"]["realistic"]
    for k in ("phi_std_deg", "theta_std_deg", "phi_max_err_deg", "theta_max_err_deg", "phi_mse_deg2",
              "theta_mse_deg2", "ic_test"):
        assert k in R
    assert not R["diverged"]
    # same order of magnitude as Table 4.5 (0.54 / 0.40 deg std, 1.43 / 1.25 deg max error)
    for a in ("phi", "theta"):
        assert 0.2 * TABLE_4_5[a]["std_deg"] < R[f"{a}_std_deg"] < 3 * TABLE_4_5[a]["std_deg"]
        assert 0.2 * TABLE_4_5[a]["max_err_deg"] < R[f"{a}_max_err_deg"] < 4 * TABLE_4_5[a]["max_err_deg"]
        # mse = mean^2 + std^2 in every run (Table 4.5 obeys it too: 0.0917^2 + 0.5386^2 = 0.2985)
        one = R["loops_same_noise"]["seed0 consistent"]
        assert one[f"{a}_mse_deg2"] == pytest.approx(one[f"{a}_mean_deg"] ** 2 + one[f"{a}_std_deg"] ** 2)
    assert TABLE_4_5["phi"]["mean_deg"] ** 2 + TABLE_4_5["phi"]["std_deg"] ** 2 == pytest.approx(
        TABLE_4_5["phi"]["mse_deg2"], abs=5e-4)
    ic = R["ic_test"]
    # EKF convergence from the trim estimate makes the attitude rise seconds long (Table 4.6: 4.96, 6.88 s)
    assert 2.0 < ic["phi"]["rise_s"] < 10.0 and 2.0 < ic["theta"]["rise_s"] < 12.0
    assert ic["Z"]["settle_s"] is not None and ic["Z"]["settle_s"] < 10.0
    assert abs(ic["z_final_m"] + 1.0) < 0.05
    assert {"fig4_15_attitude_estimation", "fig4_16_initial_condition"} <= set(stage["figures"])
    names = [c["name"] for c in stage["checks"]]
    assert any("Table 4.5 std phi" in n for n in names) and any("Table 4.6 Z rise" in n for n in names)
    assert all(c["status"] in ("matches", "differs", "info") for c in stage["checks"])
    # a 'matches' of a statistic rests on the spread over the realisations; a factor 10 is only 'info'
    for c in stage["checks"]:
        if c["name"].startswith(("Table 4.5", "max error", "Table 4.6")) and c["thesis"] is not None:
            if c["status"] == "matches":
                assert "within mean +/- 2 sd" in c["reason"], c["name"]
            elif c["status"] == "info" and "noise realisations" in c["reason"]:
                assert "not a match" in c["reason"] or "not in the thesis" in c["reason"], c["name"]


def test_literal_and_consistent_ekf_fly_identically(stage):
    R = stage["results"]["realistic"]
    d = R["literal_vs_consistent"]
    assert d["max_abs_diff_phi_est_deg"] < 1e-9 and d["max_abs_diff_theta_est_deg"] < 1e-9
    loops = R["loops_same_noise"]
    # without eq. 4.18 the accelerometer is trusted 50x too much: several times the estimation error
    assert loops["per_step"]["phi_est_err_std_deg"] > 2.5 * loops["seed0 consistent"]["phi_est_err_std_deg"]
    # ... and the attitude converges much faster than Table 4.6 says
    assert loops["per_step"]["ic_test"]["phi"]["rise_s"] < 0.6 * loops["seed0 consistent"]["ic_test"]["phi"]["rise_s"]


def test_w_from_barometer_diverges_and_height_estimator_flies(stage):
    R = stage["results"]["realistic"]
    assert R["w_from_baro"]["diverged"] is True
    h = R["height_estimator"]
    assert not h["diverged"] and h["z_est_err_std_m"] < 0.2 and h["w_est_err_std_m_s"] < 0.3


def test_validation_pass_and_flips_when_tightened(stage):
    v = validate_stage(stage["results"], {})
    assert v["results"]["verdict"] == "PASS", v["results"]["verdict_summary"]
    crit = v["results"]["criteria"]
    assert crit["attitude_std"]["pass"]
    # the pole checks are information (an LQR is stable by construction): shown, never counted
    assert crit["closed_loop_discrete"]["pass"] is None and crit["closed_loop_discrete"]["group"] == "information"
    assert crit["closed_loop_discrete"]["within_limit"] and crit["closed_loop_continuous"]["within_limit"]
    assert crit["closed_loop_discrete"]["value"] < 1 and crit["closed_loop_continuous"]["value"] < 0
    t = validate_stage(stage["results"], {"attitude_std_max_deg": 0.05})
    assert t["results"]["verdict"] == "FAIL" and not t["results"]["criteria"]["attitude_std"]["pass"]
    assert any("FAIL" in w for w in t["warnings"])
    t = validate_stage(stage["results"], {"z_settle_max_s": 1.0})
    assert t["results"]["verdict"] == "FAIL"


def _bad_params(tmp_path, params_path, edit):
    d = yaml.safe_load(open(params_path, encoding="utf-8"))
    edit(d)
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump(d), encoding="utf-8")
    return p


def test_verdict_fails_for_a_bad_vehicle(tmp_path, params_path):
    """tau x 20 (motor lag on) in the params file: the controller, blind to the lag, cannot settle Z."""
    def slow_motors(d):
        d["actuator"]["time_constant"]["value"] *= 20
    p = _bad_params(tmp_path, params_path, slow_motors)
    r = realistic_stage(load_params(p), {**SHORT, "n_seeds": 1, "compare_variants": False, "compare_height": False,
                            "motor_lag": True})
    v = validate_stage(r["results"], {})
    assert v["results"]["verdict"] == "FAIL"
    assert v["results"]["criteria"]["z_settled"]["pass"] is False


@pytest.mark.parametrize("perturb,failed", [({"mass": 1.3}, "z_offset"), ({"inertia": 0.1}, "attitude_std")])
def test_verdict_fails_when_the_flown_vehicle_is_bad(veh, perturb, failed):
    """Controller designed on the nominal params, flown on a changed vehicle (robustness)."""
    r = realistic_stage(veh, {**SHORT, "n_seeds": 1, "compare_variants": False,
                              "compare_height": False, "perturb": perturb})
    v = validate_stage(r["results"], {})
    assert v["results"]["verdict"] == "FAIL"
    assert v["results"]["criteria"][failed]["pass"] is False


def test_inertia_x3_is_tolerated(veh):
    """Finding: 3x inertia changes little (the attitude error is set by the estimation noise)."""
    r = realistic_stage(veh, {**SHORT, "n_seeds": 1, "compare_variants": False, "compare_height": False,
                                      "perturb": {"inertia": 3}})
    assert validate_stage(r["results"], {})["results"]["verdict"] == "PASS"


def test_validation_without_inputs_and_bad_criteria():
    v = validate_stage({}, {})
    assert v["results"]["verdict"] == "FAIL"
    assert all(c["pass"] is None for c in v["results"]["criteria"].values())
    with pytest.raises(ValueError, match="unknown criterion 'attitude_sd'"):
        validate_stage({}, {"attitude_sd": 1})
    with pytest.raises(ValueError, match="must be a number"):
        validate_stage({}, {"z_settle_max_s": "soon"})
    assert set(DEFAULT_CRITERIA) >= {"attitude_std_max_deg", "attitude_max_err_max_deg", "z_settle_max_s"}


def test_validation_reads_json_shaped_poles():
    good = {"lqr6": {"poles": [[-15.8, 0.0], [-0.8, 0.6], [-0.8, -0.6]]},
            "lqr6_discrete": {"lqrd": {"poles": [[0.98, 0.01], [0.5, 0.0]]}}}
    v = validate_stage(good, {})["results"]["criteria"]
    assert v["closed_loop_continuous"]["within_limit"] and v["closed_loop_discrete"]["within_limit"]
    bad = {"lqr6": {"poles": [[0.1, 0.0]]}, "lqr6_discrete": {"lqrd": {"poles": [[1.01, 0.0]]}}}
    v = validate_stage(bad, {})
    # poles alone are no evidence: nothing counted was evaluated, so the verdict is FAIL
    assert v["results"]["verdict"] == "FAIL"
    assert v["results"]["criteria"]["closed_loop_continuous"]["within_limit"] is False
    assert v["results"]["criteria"]["closed_loop_discrete"]["within_limit"] is False
    # robustness judged on the Wilson lower bound: 9/10 has a lower bound of 0.60 < 0.9 -> FAIL
    mc = validate_stage({**good, "montecarlo": {"n": 10, "success_rate": 0.9}}, {"montecarlo_success_min": 0.9})
    c = mc["results"]["criteria"]["montecarlo_success"]
    assert c["pass"] is False and c["ci95"][0] == pytest.approx(0.5958, abs=1e-3)
    mc = validate_stage({**good, "montecarlo": {"n": 200, "success_rate": 1.0}}, {"montecarlo_success_min": 0.9})
    assert mc["results"]["criteria"]["montecarlo_success"]["pass"] is True


def test_noisy_step_metrics_on_a_known_response():
    """First-order response y = 1 - e^(-t/2): rise 2 ln 10 = 4.61 s, 2 % settling 2 ln 50 = 7.82 s."""
    t = np.arange(0, 30, 0.01)
    y = 1 - np.exp(-t / 2.0)
    m = noisy_step_metrics(t, y, 0.0, 1.0)
    assert m["rise_s"] == pytest.approx(2 * math.log(10), abs=0.011)
    assert m["settle_s"] == pytest.approx(2 * math.log(50), abs=0.011)
    # final value taken from the record when not given; noise above the band -> not settled (None)
    rng = np.random.default_rng(0)
    m = noisy_step_metrics(t, y + 0.05 * rng.standard_normal(t.size), 0.0)
    assert m["settle_s"] is None and m["final"] == pytest.approx(1.0, abs=0.02)


def test_settings_are_checked(veh):
    with pytest.raises(ValueError, match="unknown setting 'duration'"):
        merge_settings({"duration": 3})
    with pytest.raises(ValueError, match="w_input"):
        merge_settings({"w_input": "gps"})
    with pytest.raises(ValueError, match="stats_from_s"):
        realistic_stage(veh, {"n_seeds": 1, "duration_s": 1.0, "ic_duration_s": 1.0, "stats_from_s": 5,
                                      "compare_variants": False, "compare_height": False})


def test_batch_row_equals_single_run(veh):
    """Vehicle i of a batch flies exactly as alone with the same seed (vectorised controller + EKF)."""
    s = merge_settings({})
    d = design_realistic(veh)
    rows = [{"variant": "consistent", "w": "ideal_z", "z": "ideal"},
            {"variant": "per_step", "w": "estimator", "z": "estimator"}]
    ss = np.random.SeedSequence(3).spawn(2)
    fresh = lambda q: np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key)  # noqa: E731
    sim, est = run_loops([veh, veh], d, [X0_TEST1, X0_TEST2], 1.0, [fresh(q) for q in ss], rows, s)
    for i in range(2):
        one, e1 = run_loops([veh], d, [X0_TEST1, X0_TEST2][i], 1.0, [fresh(ss[i])], [rows[i]], s)
        assert np.allclose(one.x[0], sim.x[i], rtol=0, atol=1e-9)
        assert np.allclose(e1["phi"][0], est["phi"][i], rtol=0, atol=1e-12)


def test_loop_parts_follow_the_protocols(veh):
    """The default parts satisfy sim.protocols; a user's estimator or controller plugs into run_loops."""
    s = merge_settings({})
    d = design_realistic(veh)
    rows = [{"variant": "consistent", "w": "ideal_z", "z": "ideal"}]
    est = RealisticEstimator(0.02, [[1e-6, 1e-6]], [[1e-2, 1e-2, 1e-2, 1e-2]], w_source=["ideal"], z_source=["ideal"])
    assert isinstance(est, Estimator) and isinstance(StateFeedbackLQR(d["K"], d["u0"]), Controller)
    assert isinstance(TrueStateChannel(), Sensor)
    assert isinstance(GyroPassThrough(), Estimator) and isinstance(HoldTrim(d["u0"]), Controller)
    fresh = lambda: [np.random.SeedSequence(5)]  # noqa: E731
    ref, e_ref = run_loops([veh], d, X0_TEST1, 1.0, fresh(), rows, s)
    # the same loop composed by hand: identical numbers
    from sim.estimation.ekf import attitude_tuning
    tu = attitude_tuning(veh, "consistent", Qk=s["Qk"], dt=0.02, noise=s["noise"])
    mine = RealisticEstimator(0.02, [tu.Qd], [tu.Rd], w_source=["ideal_z"], z_source=["ideal"], g=veh.gravity)
    same, e_same = run_loops([veh], d, X0_TEST1, 1.0, fresh(), rows, s, estimator=mine,
                             controller=StateFeedbackLQR(d["K"], d["u0"]))
    assert np.array_equal(ref.x, same.x) and np.array_equal(e_ref["phi"], e_same["phi"])
    # a user's estimator (no attitude filter) and an open-loop controller
    alt, e_alt = run_loops([veh], d, X0_TEST1, 1.0, fresh(), rows, s, estimator=GyroPassThrough())
    assert alt.x.shape == ref.x.shape and np.all(e_alt["phi"] == 0.0)
    held, _ = run_loops([veh], d, X0_TEST1, 1.0, fresh(), rows, s, controller=HoldTrim(d["u0"]))
    assert np.allclose(held.pwm[0], d["u0"])


def test_estimated_state_controller_is_the_default_loop(veh):
    """The backward-compatible EstimatedStateController is the composed ClosedLoop of run_loops."""
    d = design_realistic(veh)
    ctl = EstimatedStateController(d["K"], d["u0"], 0.02, [[1e-6, 1e-6]], [[1e-2] * 4], w_source=["ideal_z"],
                                   z_source=["ideal"])
    assert isinstance(ctl, ClosedLoop) and isinstance(ctl.estimator, RealisticEstimator)
    assert [type(c) for c in ctl.sensors] == [TrueStateChannel]
