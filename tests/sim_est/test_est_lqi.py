"""LQI beside the thesis LQR, Monte Carlo per controller (Wilson interval, sensitivity), accelerometer models."""
import math

import numpy as np
import pytest
import yaml

from sim.analysis.closedloop import X0_TEST1, merge_settings, run_loops
from sim.control.controllers import RowSplitController, design_lqi, design_realistic, make_controller
from sim.analysis.metrics import sensitivity_ranking, wilson_interval
from sim.stages.montecarlo import draw_vehicles, montecarlo_stage
from sim.plant.sensors import measure, with_rotor_drag

MC_FAST = {"duration_s": 10.0, "stats_from_s": 4.0, "progress": False}


@pytest.fixture(scope="module")
def tree(params_path):
    return yaml.safe_load(open(params_path, encoding="utf-8"))


def test_lqi_removes_a_constant_trim_moment(veh):
    """Motor 1's line 3 % steep: the proportional LQR keeps a pitch offset, the LQI removes it.

    Each controller flies the nominal and the perturbed vehicle with the same sensor noise, so the
    difference of their mean pitch is the offset the trim moment leaves (the noise wander cancels).
    """
    slope = veh.rpmv_slope.copy()
    slope[0] *= 1.03
    flown = veh.replace(rpmv_slope=slope)
    s = merge_settings({"gyro_bias": False})
    d, dl = design_realistic(veh), design_lqi(veh)
    assert np.abs(dl["poles_implemented"]).max() < 1.0
    ctrl = RowSplitController([([0, 1], make_controller("thesis_lqr", d)), ([2, 3], make_controller("lqi", d, dl))])
    ss = np.random.SeedSequence(11)
    seeds = [np.random.SeedSequence(ss.entropy) for _ in range(4)]
    rows = [{"variant": "consistent", "w": "ideal_z", "z": "ideal"}] * 4
    sim, _ = run_loops([veh, flown, veh, flown], d, [X0_TEST1] * 4, 14.0, seeds, rows, s, design_vehicle=veh,
                       controller=ctrl)
    late = sim.t >= 9.0
    theta = np.degrees(sim.x[:, late, 10].mean(axis=1))
    offset_lqr, offset_lqi = theta[1] - theta[0], theta[3] - theta[2]
    assert abs(offset_lqr) > 2.0          # the trim moment the proportional loop cannot remove
    assert abs(offset_lqi) < 0.2
    z = sim.x[:, late, 8].mean(axis=1)
    assert abs(z[3] - z[2]) < 0.01 < abs(z[1] - z[0])   # the height offset of the tilted thrust goes too


def test_wilson_interval_known_value():
    lo, hi = wilson_interval(151, 200)
    # (p + z^2/2n -/+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), p = 0.755, z = 1.959964
    # (statsmodels proportion_confint(151, 200, method='wilson'): 0.690958, 0.809431)
    assert lo == pytest.approx(0.690958, abs=2e-6) and hi == pytest.approx(0.809431, abs=2e-6)
    lo, hi = wilson_interval(200, 200)
    assert hi == pytest.approx(1.0, abs=1e-12) and lo == pytest.approx(0.981155, abs=2e-6)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_montecarlo_per_controller(veh, tree):
    r = montecarlo_stage(veh, tree, n=6, seed=2, settings=MC_FAST)
    R = r["results"]["montecarlo"]
    assert set(R["controllers"]) == {"thesis_lqr", "lqi"}
    for c, e in R["controllers"].items():
        assert {"n", "n_success", "success_rate", "ci95", "per_criterion"} <= set(e)
        assert e["n"] == 6 and e["success_rate"] == e["n_success"] / 6
        assert e["ci95"][0] <= e["success_rate"] <= e["ci95"][1]
    assert R["success_rate"] == R["controllers"]["thesis_lqr"]["success_rate"]   # top level = thesis LQR
    assert R["controllers"]["lqi"]["n_success"] >= R["controllers"]["thesis_lqr"]["n_success"]
    assert set(R["sensitivity"]) == {"thesis_lqr", "lqi"}
    assert "elapsed_s" not in R
    assert {"distributions", "sensitivity"} <= set(r["figures"])


def test_sensitivity_ranks_the_widened_parameter_first(veh, tree):
    """K_T's deviations widened to a 40 % sd; a vehicle fails when its |K_T deviation| is large."""
    _, devs, _, src = draw_vehicles(veh, tree, 300, seed=4)
    assert "Iyy" in src and "K_T" in src
    rng = np.random.default_rng(0)
    big = np.array([d["K_T"] for d in devs]) / src["K_T"] * 0.4       # K_T widened to a 40 % sd
    for d, b in zip(devs, big):
        d["K_T"] = b
    passed = np.abs(big) + 0.05 * rng.standard_normal(big.size) < 0.5
    ranking = sensitivity_ranking(devs, passed)
    assert ranking[0]["parameter"] == "K_T" and ranking[0]["score"] > 0.6
    assert ranking[0]["bench_test"].startswith("thrust/RPM-per-volt")
    assert all(e["score"] < 0.35 for e in ranking[1:])


def test_specific_force_accelerometer_equals_thesis_at_rest_and_differs_under_acceleration(veh):
    r_s = veh.accel_position
    x = np.zeros(12)
    x[9], x[10] = 0.05, -0.03
    xd = np.zeros(12)
    a_th = measure(x, xd, r_s, veh.gravity)["accel"]
    a_sf = measure(x, xd, r_s, veh.gravity, accel_model="specific_force")["accel"]
    assert np.allclose(a_th, a_sf, atol=1e-15)
    xd[0], xd[1] = 1.5, -0.5   # body acceleration (e.g. drag or tilt)
    a_sf = measure(x, xd, r_s, veh.gravity, accel_model="specific_force")["accel"]
    a_th = measure(x, xd, r_s, veh.gravity)["accel"]
    assert np.allclose(a_th - a_sf, [1.5, -0.5, 0.0], atol=1e-12)
    # per-vehicle selection
    both = measure(np.stack([x, x]), np.stack([xd, xd]), r_s, veh.gravity, accel_model=np.array([False, True]))
    assert np.array_equal(both["accel"][0], a_th) and np.array_equal(both["accel"][1], a_sf)
    d = with_rotor_drag(veh, 0.3)
    assert list(d.drag) == [0.3, 0.3, 0.0] and with_rotor_drag(d, 0.7) is d


def test_workers_2_identical_to_serial_with_both_controllers(veh, tree):
    s = {"duration_s": 3.0, "stats_from_s": 1.0, "progress": False}
    a = montecarlo_stage(veh, tree, n=4, seed=7, settings=s)
    b = montecarlo_stage(veh, tree, n=4, seed=7, workers=2, settings=s)
    assert b["results"]["montecarlo"]["backend"].startswith("processes")
    assert a["results"]["montecarlo"]["chunk_size"] == 4 and b["results"]["montecarlo"]["chunk_size"] == 2
    for k in ("vehicles", "vehicles_lqi"):
        assert a["tables"][k].equals(b["tables"][k])
    ra, rb = a["results"]["montecarlo"], b["results"]["montecarlo"]
    assert ra["controllers"] == rb["controllers"] and ra["sensitivity"] == rb["sensitivity"]
