"""How the Monte Carlo's vehicles are flown: chunks of vehicles in one vectorised batch each, run
in-process, in spawned worker processes or on a Dask cluster, with a progress bar.

Every row of a batch is computed independently of the others, so the per-vehicle metrics are the
same for any chunking, any number of workers and for Dask (tested); only the wall time changes.
By default (:func:`_chunk_size`) a chunk is n / (parallel workers) vehicles, or a multiple of the
workers within the memory cap :data:`CHUNK_BYTES`.
"""
from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Mapping

import numpy as np

from sim.analysis.closedloop import X0_TEST1, X0_TEST2, run_loops
from sim.analysis.metrics import hover_metrics, ic_metrics
from sim.control.controllers import CTRL_RATE, RowSplitController, make_controller

__all__ = ["run_chunk", "ROW_STEP_BYTES", "CHUNK_BYTES"]

#: peak memory per simulated row and 50 Hz step [B]: records, estimates, metric temporaries (measured 290-390)
ROW_STEP_BYTES = 400
CHUNK_BYTES = 512 * 2 ** 20   #: memory cap of one default chunk [B] (an explicit ``chunk_size`` may exceed it)


def _test_metrics(test: str, t, x, est, loop) -> list[dict]:
    """Per-vehicle metrics of one test (``hover`` or ``ic``) of one controller's rows."""
    out = []
    if test == "hover":
        for m in hover_metrics(t, x, est, float(loop["stats_from_s"])):
            d = {q: m[q] for q in ("phi_std_deg", "theta_std_deg", "phi_max_err_deg", "theta_max_err_deg",
                                   "phi_mean_deg", "theta_mean_deg", "z_mean_m")}
            d["diverged"] = m["diverged"]
            out.append(d)
    else:
        for m in ic_metrics(t, x, float(loop["settle_band"]), float(loop["settle_hold_s"])):
            z = m.get("Z") or {}
            out.append({"z_settle_s": z.get("settle_s"), "z_rise_s": z.get("rise_s"),
                        "phi_rise_s": (m.get("phi") or {}).get("rise_s"),
                        "theta_rise_s": (m.get("theta") or {}).get("rise_s"),
                        "z_final_m": m["z_final_m"], "diverged": m["diverged"]})
    return out


def run_chunk(payload: Mapping) -> list[dict]:
    """Fly one chunk of vehicles (every controller, every test) in ONE vectorised batch.

    Top-level so that workers can import it. ``payload``: ``vehicles``, ``seeds`` (sensor
    SeedSequences), ``design`` (thesis LQR: K, u0), ``design_lqi`` (:func:`sim.control.controllers.design_lqi`),
    ``controllers`` (names, default ['thesis_lqr']), ``nominal`` (design Vehicle), ``loop`` (realistic
    settings), ``mc`` (MC settings), ``index`` (first vehicle). Every controller flies the same vehicles
    with the same sensor noise (rows controller-major, then test, then vehicle).

    Parameters
    ----------
    payload : Mapping
        The keys listed above.

    Returns
    -------
    list of dict
        One per vehicle: ``index`` and, per controller name, its metrics dict (attitude in deg,
        heights in m, times in s, ``diverged``).
    """
    vs, seeds = list(payload["vehicles"]), list(payload["seeds"])
    loop, mc = payload["loop"], payload["mc"]
    ctrls = list(payload.get("controllers") or ["thesis_lqr"])
    tests = mc["tests"]
    n = len(vs)
    row = {"variant": loop["ekf_variant"],
           "w": "estimator" if loop["height"] == "estimator" and loop["w_input"] == "ideal_z" else loop["w_input"],
           "z": loop["height"]}
    rows, X0, V, S, parts = [], [], [], [], []
    for c in ctrls:
        parts.append((slice(len(rows), len(rows) + n * len(tests)),
                      make_controller(c, payload["design"], payload.get("design_lqi"))))
        for test in tests:
            for i in range(n):
                rows.append(dict(row))
                X0.append(X0_TEST1 if test == "hover" else X0_TEST2)
                V.append(vs[i])
                q = seeds[i]
                S.append(np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key))
    ctrl = parts[0][1] if len(parts) == 1 else RowSplitController(parts)
    sim, est = run_loops(V, payload["design"], X0, float(mc["duration_s"]), S, rows, loop,
                         design_vehicle=payload["nominal"], controller=ctrl, keep_meas=False)
    out = [{"index": payload["index"] + i, **{c: {} for c in ctrls}} for i in range(n)]
    for a, c in enumerate(ctrls):
        for k, test in enumerate(tests):
            sl = slice((a * len(tests) + k) * n, (a * len(tests) + k + 1) * n)
            e = {q: est[q][sl] for q in ("phi", "theta")}
            for i, m in enumerate(_test_metrics(test, sim.t, sim.x[sl], e, loop)):
                d = out[i][c]
                div = d.get("diverged", False) or m.pop("diverged")
                d.update(m)
                d["diverged"] = div
    return out


def _progress(total: int, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, unit="vehicle", desc="Monte Carlo", file=sys.stderr,
                disable=not (enabled and sys.stderr.isatty()), leave=False)


def _merge_payloads(payloads: list) -> dict:
    """One payload with the vehicles and seeds of consecutive chunks ``payloads`` (same other keys)."""
    out = dict(payloads[0])
    out["vehicles"] = [v for p in payloads for v in p["vehicles"]]
    out["seeds"] = [q for p in payloads for q in p["seeds"]]
    return out


def _batches(payloads: list, batch_max: int) -> list[list[int]]:
    """Consecutive payload indices in groups of <= ``batch_max`` vehicles (>= 1 payload each), one batch each."""
    groups, size = [], 0
    for k, p in enumerate(payloads):
        if not groups or size + len(p["vehicles"]) > batch_max:
            groups, size = groups + [[]], 0
        groups[-1].append(k)
        size += len(p["vehicles"])
    return groups


@contextmanager
def _dask_client(dask):
    """``(client, label)`` for ``dask``: a scheduler address (its client closed on exit) or a ``distributed.Client``."""
    from distributed import Client

    own = not isinstance(dask, Client)
    client = Client(dask) if own else dask
    try:
        yield client, f"dask ({dask if own else 'client'})"
    finally:
        if own:
            client.close()


def _execute(payloads: list, workers, client, progress: bool, batch_max: int | None = None,
             label: str | None = None) -> tuple[list, str]:
    """Fly the chunks ``payloads``: on the Dask ``client`` (``label`` names it), else in ``workers``
    spawned processes (at most one per chunk), else in-process with consecutive chunks merged into
    batches of at most ``batch_max`` vehicles (None: one). Returns the per-vehicle metrics and the backend."""
    total = sum(len(p["vehicles"]) for p in payloads)
    bar = _progress(total, progress)
    results = [None] * len(payloads)

    def done(k, r):
        results[k] = r
        if bar is not None:
            bar.update(len(r))

    try:
        if client is not None:
            from distributed import as_completed

            futs = client.map(run_chunk, client.scatter(payloads, hash=False), pure=False)   # data, not graph
            index = {f.key: k for k, f in enumerate(futs)}
            for f in as_completed(futs):
                done(index[f.key], f.result())
            backend = label or "dask"
        elif workers and int(workers) > 1 and len(payloads) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

            with ProcessPoolExecutor(max_workers=min(int(workers), len(payloads)),
                                     mp_context=mp.get_context("spawn")) as ex:
                futs = {ex.submit(run_chunk, p): k for k, p in enumerate(payloads)}
                for f in cf_completed(futs):
                    done(futs[f], f.result())
            backend = f"processes ({int(workers)})"
        else:
            # in-process: consecutive chunks fly as one batch of <= batch_max vehicles (rows are independent:
            # the per-chunk results, with the per-batch cost paid once per batch instead of once per chunk)
            for group in _batches(payloads, batch_max or total):
                merged = run_chunk(_merge_payloads([payloads[k] for k in group]))
                for k in group:
                    done(k, merged[:len(payloads[k]["vehicles"])])
                    merged = merged[len(payloads[k]["vehicles"]):]
            backend = "serial"
    finally:
        if bar is not None:
            bar.close()
    return [m for r in results for m in r], backend


def _chunk_cap(mc: dict, rows: int) -> int:
    """Most vehicles per batch within :data:`CHUNK_BYTES`: a batch of c vehicles of ``rows`` simulated rows
    each (controllers x tests) peaks at c x rows x (duration x 50 Hz + 1) x :data:`ROW_STEP_BYTES`."""
    steps = int(round(float(mc["duration_s"]) * CTRL_RATE)) + 1
    return max(1, CHUNK_BYTES // (max(1, rows) * steps * ROW_STEP_BYTES))


def _chunk_size(mc: dict, n: int, slots: int, rows: int) -> int:
    """Vehicles per vectorised batch (chunk) of ``n`` vehicles run on ``slots`` parallel workers (1: in-process).

    An explicit ``chunk_size`` wins. Otherwise the fewest chunks, a multiple of ``slots``, within the memory
    cap :func:`_chunk_cap` (~450 vehicles of 2 controllers x 2 tests x 15 s): each batch has a fixed set-up and
    per-step cost (chunks of 50 took 1.7-2x the CPU time of large ones). In-process: n, or the cap.
    """
    if mc["chunk_size"]:
        return max(1, int(mc["chunk_size"]))
    slots = max(1, int(slots))
    k = -(-n // _chunk_cap(mc, rows))         # chunks the memory cap needs
    k = min(n, slots * -(-k // slots))        # ... rounded up to fill every slot
    return -(-n // k)
