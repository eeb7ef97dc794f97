"""Monte Carlo chunking: chunk sizes from n, the workers and the memory cap; identical tables for any
chunking, any workers and Dask; the vectorised trim imbalance equals the per-vehicle one."""
import numpy as np
import pytest
import yaml

from sim.stages import mc_execution as mce
from sim.stages import montecarlo as mcs
from sim.stages.montecarlo import montecarlo_stage

SMALL = {"duration_s": 3.0, "stats_from_s": 1.0, "progress": False}
N = 6


@pytest.fixture(scope="module")
def tree(params_path):
    return yaml.safe_load(open(params_path, encoding="utf-8"))


@pytest.fixture(scope="module")
def reference(veh, tree):
    """Serial, one vehicle per chunk (each its own batch)."""
    return montecarlo_stage(veh, tree, n=N, seed=11, settings={**SMALL, "chunk_size": 1})


def _same(a, b):
    for k in ("vehicles", "vehicles_lqi", "sensitivity"):
        assert a["tables"][k].equals(b["tables"][k]), k
    ra, rb = a["results"]["montecarlo"], b["results"]["montecarlo"]
    assert ra["controllers"] == rb["controllers"] and ra["sensitivity"] == rb["sensitivity"]
    assert ra["worst"] == rb["worst"]


def test_chunk_size_from_n_workers_and_memory():
    mc = {"chunk_size": None, "duration_s": 15.0}
    cap = mce._chunk_cap(mc, 4)
    steps = 15 * 50 + 1
    assert cap == mce.CHUNK_BYTES // (4 * steps * mce.ROW_STEP_BYTES)
    assert 300 <= cap <= 600          # ~450 vehicles of 2 controllers x 2 tests x 15 s
    assert mce._chunk_cap(mc, 2) == pytest.approx(2 * cap, abs=1)       # half the rows: twice the vehicles
    assert mce._chunk_cap({**mc, "duration_s": 3.0}, 4) > 4 * cap
    assert mce._chunk_size(mc, 100, 1, 4) == 100                         # serial: one batch while it fits
    assert mce._chunk_size(mc, 100, 2, 4) == 50                          # n / workers
    assert mce._chunk_size(mc, 101, 2, 4) == 51
    assert mce._chunk_size(mc, 3, 4, 4) == 1                             # never more chunks than vehicles
    for n, slots in ((2000, 1), (2000, 2), (20000, 2), (20000, 3), (5000, 8)):
        cs = mce._chunk_size(mc, n, slots, 4)
        k = -(-n // cs)
        assert cs <= cap and k % slots == 0 and k // slots == -(-(-(-n // cap)) // slots), (n, slots, cs)
        assert cs > cap // 2                                             # not smaller than needed
    assert mce._chunk_size({**mc, "chunk_size": 7}, 2000, 2, 4) == 7     # an explicit setting wins
    assert mce._chunk_size({**mc, "chunk_size": 5000}, 20000, 2, 4) == 5000


def test_serial_batches_group_consecutive_chunks_within_the_cap():
    pl = [{"vehicles": [0] * m} for m in (3, 3, 3, 5, 1, 9, 2)]
    assert mce._batches(pl, 6) == [[0, 1], [2], [3, 4], [5], [6]]
    assert mce._batches(pl, 100) == [list(range(7))]
    assert mce._batches(pl, 1) == [[k] for k in range(7)]
    assert mce._batches([], 5) == []


@pytest.mark.parametrize("chunk", [2, 4, None])
def test_serial_chunkings_give_identical_tables(veh, tree, reference, chunk):
    r = montecarlo_stage(veh, tree, n=N, seed=11, settings={**SMALL, "chunk_size": chunk})
    assert r["results"]["montecarlo"]["chunk_size"] == (chunk or N)
    _same(r, reference)


def test_memory_cap_splits_the_serial_batch(veh, tree, reference, monkeypatch):
    # a cap of 2 vehicles (x 4 rows x 151 steps): the default chunks and the serial batches are split
    monkeypatch.setattr(mce, "CHUNK_BYTES", 2 * 4 * 151 * mce.ROW_STEP_BYTES)
    flown = []
    real = mce.run_chunk
    monkeypatch.setattr(mce, "run_chunk", lambda p: flown.append(len(p["vehicles"])) or real(p))
    r = montecarlo_stage(veh, tree, n=N, seed=11, settings=SMALL)
    assert r["results"]["montecarlo"]["chunk_size"] == 2 and flown == [2, 2, 2]
    _same(r, reference)
    flown.clear()
    r = montecarlo_stage(veh, tree, n=N, seed=11, settings={**SMALL, "chunk_size": 1})
    assert flown == [2, 2, 2]          # explicit chunks of 1, merged in-process up to the cap
    _same(r, reference)


def test_worker_processes_identical_for_default_and_explicit_chunks(veh, tree, reference):
    r = montecarlo_stage(veh, tree, n=N, seed=11, workers=2, settings=SMALL)
    R = r["results"]["montecarlo"]
    assert R["backend"] == "processes (2)" and R["chunk_size"] == N // 2
    _same(r, reference)
    r = montecarlo_stage(veh, tree, n=N, seed=11, workers=2, settings={**SMALL, "chunk_size": 4})
    assert r["results"]["montecarlo"]["chunk_size"] == 4
    _same(r, reference)


def test_dask_chunks_by_the_clusters_threads(veh, tree, reference):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        r = montecarlo_stage(veh, tree, n=N, seed=11, dask=cluster.scheduler_address, settings=SMALL)
        with distributed.Client(cluster) as client:
            r2 = montecarlo_stage(veh, tree, n=N, seed=11, dask=client, settings={**SMALL, "chunk_size": 4})
            assert client.status == "running"            # a client passed in is left open
    R = r["results"]["montecarlo"]
    assert R["backend"] == f"dask ({cluster.scheduler_address})" and R["chunk_size"] == N // 2
    assert r2["results"]["montecarlo"]["backend"] == "dask (client)"
    _same(r, reference)
    _same(r2, reference)


def test_vectorised_trim_imbalance_equals_each_vehicle_alone(veh, tree):
    from sim.plant.model import MotorOptions, motor_command, rotor_forces
    from sim.stages.montecarlo import draw_vehicles

    vs = draw_vehicles(veh, tree, 20, seed=2)[0]
    vs[3] = vs[3].replace(rotor_thrust_scale=np.array([0.9, 1.0, 1.1, 1.05]))
    u0 = np.array([1450.0, 1462.5, 1440.2, 1455.0])
    for q in (False, True):
        got = mcs._trim_imbalance(vs, u0, q)
        opts = MotorOptions(saturation=True, dead_zone=True, quantizer=q, lag=False)
        for v, g in zip(vs, got):
            T, M = rotor_forces(motor_command(u0, v, opts), v)
            assert g == {"trim_Mx_Nm": float(M[0]), "trim_My_Nm": float(M[1]),
                         "trim_thrust_excess_N": float(T.sum() - v.mass * v.gravity)}
