"""Monte Carlo robustness: seeded draws, reproducibility for any execution path, Dask on a LocalCluster."""
import numpy as np
import pytest
import yaml

from sim.stages.montecarlo import draw_vehicles, montecarlo_stage, uncertainty_sources

TINY = {"chunk_size": 2, "duration_s": 3.0, "stats_from_s": 1.0, "progress": False}


@pytest.fixture(scope="module")
def tree(params_path):
    return yaml.safe_load(open(params_path, encoding="utf-8"))


@pytest.fixture(scope="module")
def serial(veh, tree):
    return montecarlo_stage(veh, tree, n=5, seed=3, settings=TINY)


def test_draws_follow_the_params_uncertainty(veh, tree):
    n = 3000
    vs, devs, seeds, src = draw_vehicles(veh, tree, n, seed=1, rpmv_corr=-0.99)
    # slope of motor 1: ci95 [0.5100, 0.5444] -> sd = 0.0172 / 1.96 of 0.5272
    s1 = np.array([v.rpmv_slope[0] for v in vs]) / veh.rpmv_slope[0] - 1
    assert s1.std() == pytest.approx(0.0172 / 1.959964 / 0.5272, rel=0.05)
    assert abs(s1.mean()) < 0.002
    i1 = np.array([v.rpmv_intercept[0] for v in vs])
    assert np.corrcoef(s1, i1)[0, 1] == pytest.approx(-0.99, abs=0.005)
    Ixx = np.array([v.inertia[0] for v in vs])
    assert Ixx.std() == pytest.approx(0.0003, rel=0.06) and Ixx.mean() == pytest.approx(0.0367, rel=1e-3)
    KT = np.array([v.K_T for v in vs])
    assert KT.std() == pytest.approx(2.0e-7, rel=0.06)
    g = np.array([v.noise_psd["motors_on"]["gyro"][0] for v in vs]) / veh.noise_psd["motors_on"]["gyro"][0]
    assert g.mean() == pytest.approx(1.0, abs=0.01) and g.std() == pytest.approx(0.10, rel=0.08)
    # the other noise sets and the nominal vehicle are untouched
    assert vs[0].noise_psd["motors_off"]["gyro"][0] == veh.noise_psd["motors_off"]["gyro"][0]
    assert "mass" not in src  # no stderr in the fixture: not drawn
    assert all(v.mass == veh.mass for v in vs[:10])


def test_vehicle_i_does_not_depend_on_n(veh, tree):
    a = draw_vehicles(veh, tree, 3, seed=5)
    b = draw_vehicles(veh, tree, 7, seed=5)
    for va, vb in zip(a[0], b[0]):
        assert np.array_equal(va.rpmv_slope, vb.rpmv_slope) and va.K_T == vb.K_T
    c = draw_vehicles(veh, tree, 3, seed=6)
    assert c[0][0].K_T != a[0][0].K_T


def test_uncertainty_sources_read_ci95_and_stderr(tree):
    src = uncertainty_sources(tree)
    assert src["K_T"] == pytest.approx(2.0e-7 / 1.4016e-05)
    assert src["intercept_3"] == pytest.approx((385.0 - 297.4) / 2 / 1.959964 / 341.19)
    assert src["noise_baro"] == 0.10


def test_results_keys_and_reproducible_with_a_seed(veh, tree, serial):
    R = serial["results"]["montecarlo"]
    assert R["n"] == 5 and 0.0 <= R["success_rate"] <= 1.0
    assert set(R["per_criterion"]) >= {"stable", "attitude_std", "attitude_max_error", "z_settled"}
    assert len(R["worst"]) == 5 and "params_rel_dev" in R["worst"][0] and "at_nominal_trim" in R["worst"][0]
    assert "distributions" in serial["figures"]
    again = montecarlo_stage(veh, tree, n=5, seed=3, settings={**TINY, "chunk_size": 5})
    assert again["tables"]["vehicles"].equals(serial["tables"]["vehicles"]) or np.allclose(
        again["tables"]["vehicles"].select_dtypes("number").to_numpy(dtype=float),
        serial["tables"]["vehicles"].select_dtypes("number").to_numpy(dtype=float), rtol=0, atol=1e-9,
        equal_nan=True)
    other = montecarlo_stage(veh, tree, n=5, seed=4, settings=TINY)
    assert not np.allclose(other["tables"]["vehicles"]["phi_std_deg"], serial["tables"]["vehicles"]["phi_std_deg"])


def test_worker_processes_give_identical_results(veh, tree, serial):
    par = montecarlo_stage(veh, tree, n=5, seed=3, workers=2, settings=TINY)
    assert par["results"]["montecarlo"]["backend"].startswith("processes")
    assert par["tables"]["vehicles"].equals(serial["tables"]["vehicles"])


def test_dask_local_cluster_gives_identical_results(veh, tree, serial):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        r = montecarlo_stage(veh, tree, n=5, seed=3, dask=cluster.scheduler_address, settings=TINY)
        with distributed.Client(cluster) as client:  # a client object works too
            r2 = montecarlo_stage(veh, tree, n=3, seed=3, dask=client, settings=TINY)
    assert r["results"]["montecarlo"]["backend"].startswith("dask")
    assert r["tables"]["vehicles"].equals(serial["tables"]["vehicles"])
    assert r2["tables"]["vehicles"].equals(serial["tables"]["vehicles"].iloc[:3])


def test_bad_settings(veh, tree):
    with pytest.raises(ValueError, match="unknown setting 'sample_size'"):
        montecarlo_stage(veh, tree, n=2, settings={"sample_size": 3})
    with pytest.raises(ValueError, match="n must be"):
        montecarlo_stage(veh, tree, n=0)
    with pytest.raises(ValueError, match="tests"):
        montecarlo_stage(veh, tree, n=2, settings={"tests": ["loop"]})


def test_default_plant_rate_gives_the_500_hz_metrics(veh, tree):
    """The realistic loop's default RK4 rate (200 Hz, commands held over 20 ms) against 500 Hz:
    the same verdicts and every metric within 1e-6 (m, deg, s) on the full 15 s tests."""
    from sim.analysis.closedloop import PLANT_RATE

    assert PLANT_RATE == 200.0
    base = {"progress": False, "chunk_size": None}
    runs = {r: montecarlo_stage(veh, tree, n=6, seed=5, settings={**base, "plant_rate_hz": r}) for r in (200.0, 500.0)}
    for name in ("vehicles", "vehicles_lqi"):
        a, b = (runs[r]["tables"][name] for r in (200.0, 500.0))
        assert list(a["diverged"]) == list(b["diverged"]) and len(a) == 6
        num = [c for c in a.select_dtypes("number").columns if a[c].notna().all()]
        assert len(num) >= 8
        np.testing.assert_allclose(a[num].to_numpy(), b[num].to_numpy(), rtol=0, atol=1e-6)


def test_average_ranks_equal_scipy_rankdata():
    """The Monte Carlo's ranks (ties averaged) are scipy.stats.rankdata's, and AUC follows from them."""
    import numpy as np
    from scipy.stats import rankdata

    from sim.analysis.metrics import auc, average_ranks

    rng = np.random.default_rng(5)
    for x in (rng.normal(size=50), rng.integers(0, 5, size=40).astype(float), np.array([3.0]),
              np.array([2.0, 2.0, 2.0]), np.array([-np.inf, 1.0, np.inf, 1.0])):
        np.testing.assert_array_equal(average_ranks(x), rankdata(x))
    assert auc([3.0, 4.0], [1.0, 2.0]) == 1.0
    assert auc([1.0, 2.0], [1.0, 2.0]) == 0.5          # ties count 1/2
    assert auc([0.0], [1.0, 2.0]) == 0.0
    assert np.isnan(auc([np.nan, 1.0], [0.0]))
