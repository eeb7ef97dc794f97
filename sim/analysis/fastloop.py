"""The closed loop compiled whole: plant, sensors, estimator and controller in one numba kernel.

:func:`simulate_batch` takes the arguments of :func:`sim.plant.simulate.simulate_batch` and flies the
batch in the compiled kernel of :mod:`sim.analysis._fastloop_compiled` when every part of the loop is
one it knows (each such part declares itself with a class attribute ``KERNEL``, see :func:`kind`, so
this module imports none of their classes):

- the controller is :class:`sim.control.lqr.LQRController` on the true state (fixed reference), or a
  :class:`sim.analysis.closedloop.ClosedLoop` of :class:`~sim.analysis.closedloop.TrueStateChannel`
  (and the :class:`~sim.analysis.closedloop.VerticalAccelChannel` of the height filter), a
  :class:`~sim.analysis.closedloop.RealisticEstimator` with the linear EKF (no bias states), W from
  the high-pass of the true or barometric Z, the true W or the height filter, Z true or from the
  height filter, and a :class:`~sim.control.controllers.StateFeedbackLQR`,
  :class:`~sim.control.controllers.IntegralLQR` or a
  :class:`~sim.control.controllers.RowSplitController` of them;
- sensors sampled at the control rate (or no sensors), one motor-chain setting for all rows, no
  impulses, a run length that is a whole number of control periods.

Anything else, a missing numba, or ``ALIV3_NO_NUMBA=1`` runs the event loop of
:mod:`sim.plant.simulate` (any controller, same equations, slower). Both paths evaluate the same
functions (:mod:`sim.plant.equations`, :mod:`sim.plant.sensor_equations`,
:mod:`sim.estimation.equations`, :mod:`sim.control.laws`) operation for operation and draw the same
noise, so they agree to rounding (tested).

Rows are independent; ``threads`` > 1 (default ``$ALIV3_THREADS`` or 1) flies slices of rows in
parallel threads (the kernel releases the GIL). The pipeline's parallelism is its worker processes,
hence the default of one thread.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from sim.control.controllers import LQI_ROWS
from sim.plant import kernel
from sim.plant.simulate import Batch, _impulse_steps, batch_result, prepare_batch, run_batch

__all__ = ["simulate_batch", "compiled_spec", "fly", "available", "warm_up", "kind"]


def kind(obj) -> str | None:
    """The part of the loop ``obj`` is, as its class declares it (``KERNEL = "..."``, e.g. 'lqi'), or None.

    Only the class's own declaration counts: a subclass (which may change the behaviour) is not compiled
    unless it declares itself too.

    Parameters
    ----------
    obj : object
        A controller, estimator or sensor channel.
    """
    return type(obj).__dict__.get("KERNEL")


_W_SOURCES = {"ideal_z": 0, "baro": 1, "ideal": 2, "estimator": 3}


def _build():
    from sim.analysis import _fastloop_compiled

    return _fastloop_compiled.build()


def _kernel():
    return kernel.load_kernel("closed_loop", _build, _tiny_run, "the closed loop", "it runs the event loop")


def available() -> bool:
    """True when the compiled closed loop can run (numba importable and compiling)."""
    return _kernel() is not None


def warm_up() -> str:
    """Compile (or load from the disk cache) the closed-loop kernel now; ``'numba'`` or ``'numpy'``."""
    return "numba" if available() else "numpy"


# --------------------------------------------------------------------------- what the kernel can fly
def _gains(ctrl, rows: np.ndarray, spec: dict) -> bool:
    """Write the gains of ``ctrl`` for ``rows`` into ``spec``; False when it is not a known law."""
    n = spec["K"].shape[1]
    if kind(ctrl) == "state_feedback":
        K = np.asarray(ctrl.K, float)
        spec["K"][rows, :, :K.shape[1]] = K
        spec["ctype"][rows] = 0
    elif kind(ctrl) == "lqi":
        K = np.hstack([ctrl.Kx, ctrl.Ki])
        spec["K"][rows, :, :K.shape[1]] = K
        spec["ctype"][rows] = 1
        spec["xi_max"][rows] = np.broadcast_to(np.asarray(ctrl.xi_max, float), (3,))
        if spec.setdefault("Ts", ctrl.Ts) != ctrl.Ts:
            return False
    else:
        return False
    if K.shape[0] != n:
        return False
    spec["u0"][rows] = np.asarray(ctrl.u0, float)
    return True


def _realistic_spec(loop, batch: Batch, spec: dict) -> bool:
    est = loop.estimator
    if kind(est) != "realistic_estimator" or est.ekf_model != "linear" or est.estimate_bias:
        return False
    kinds = [kind(c) for c in loop.sensors]
    if kinds not in (["true_state"], ["true_state", "vertical_accel"]) or callable(loop.x_ref):
        return False
    if batch.suite is None or not set(est.z_source) <= {"ideal", "estimator"} or not set(est.w_source) <= set(_W_SOURCES):
        return False
    if (est.kf is not None) != (len(kinds) == 2):
        return False
    ekf, hp = est.ekf, est.hp_true
    if np.any(ekf.x != 0.0) or (hp.b0, hp.b1, hp.a1, hp.sign) != (est.hp_baro.b0, est.hp_baro.b1, est.hp_baro.a1,
                                                                    est.hp_baro.sign):
        return False
    N = batch.stack.n
    spec.update(est_kind=np.ones(N, np.int64), idx=np.tile(np.arange(6, dtype=np.int64), (N, 1)),
                wrap=np.zeros((N, 6), bool),
                qd=np.ascontiguousarray(ekf._qd_rows.T), rd=np.ascontiguousarray(ekf._rd_rows.T),
                P0=np.ascontiguousarray(ekf.P.reshape(N, 4)), T=float(ekf.dt), g_ekf=np.full(N, float(ekf.g)),
                hp=np.array([hp.b0, hp.b1, hp.a1, hp.sign]),
                wsrc=np.array([_W_SOURCES[w] for w in est.w_source], np.int64),
                zsrc=np.array([z == "estimator" for z in est.z_source], np.int64),
                ref=np.tile(np.asarray(loop.reference(0.0), float), (N, 1, 1)))
    if est.kf is not None:
        kf, ch = est.kf, loop.sensors[1]
        if kf._z0 is not None or ch.dt != float(ekf.dt) or kf.dt != float(ekf.dt):
            return False
        n_ev = batch.n_steps // batch.every_ctrl + 1
        spec.update(kf_on=(spec["wsrc"] == 3) | (spec["zsrc"] == 1), kf_sz2=kf.sigma_z ** 2, kf_sa2=kf.sigma_a ** 2,
                    kf_bq=float(kf.bias_q), kf_P0=np.diag(kf._P0).ravel().copy(),
                    acc_noise=np.array([r.standard_normal(n_ev) for r in ch.rngs]).reshape(N, n_ev),
                    acc_sigma=np.broadcast_to(ch.sigma, (N,)).copy(), acc_bias=np.broadcast_to(ch.bias, (N,)).copy(),
                    acc_dt=float(ch.dt))
    ctrl = loop.controller
    parts = ctrl.parts if kind(ctrl) == "row_split" else [(slice(0, N), ctrl)]
    for rows, c in parts:
        if not _gains(c, np.arange(N)[rows], spec):
            return False
    return bool(np.all(spec["ctype"] >= 0))


def _lqr_spec(ctrl, batch: Batch, spec: dict) -> bool:
    if callable(ctrl.x_ref):
        return False
    N = batch.stack.n
    idx = np.asarray(ctrl.idx, np.int64)
    ref = np.asarray(ctrl.x_ref, float)
    if ref.ndim != 1 or ctrl.K.shape[0] != batch.stack.n_rot:
        return False
    spec["K"] = np.zeros((N, batch.stack.n_rot, idx.size + 3))
    spec["K"][:, :, :idx.size] = ctrl.K
    spec["u0"][:] = np.asarray(ctrl.u0, float)
    spec.update(est_kind=np.zeros(N, np.int64), idx=np.tile(idx, (N, 1)), wrap=np.tile(idx == 11, (N, 1)),
                ctype=np.zeros(N, np.int64), ref=np.tile(ref[idx], (N, 1, 1)))
    return True


def _row_controllers_spec(ctrl, batch: Batch, spec: dict) -> bool:
    """The groups of :class:`sim.analysis.scenarios._RowControllers`: per-row clocks, gains, references."""
    N, n, dt = batch.stack.n, batch.stack.n_rot, batch.dt
    if batch.every_ctrl != 1 or abs(ctrl.plant_rate * dt - 1.0) > 1e-9:
        return False
    nx = max((g["idx"].size for g in ctrl.groups if not g["open"]), default=1)
    timed = any(g.get("timed") for g in ctrl.groups)
    n_ref = batch.n_steps + 1 if timed else 1
    spec.update(K=np.zeros((N, n, nx + 3)), idx=np.zeros((N, nx), np.int64), wrap=np.zeros((N, nx), bool),
                ref=np.zeros((N, n_ref, nx)), ref_timed=timed, est_kind=np.zeros(N, np.int64))
    for g in ctrl.groups:
        rows, every = g["rows"], int(g["every"])
        spec["ec_rows"][rows] = every
        spec["u0"][rows] = g["u0"]
        if g["open"]:
            spec["ctype"][rows] = 2
            continue
        idx = g["idx"]
        m = idx.size
        spec["ctype"][rows] = 0
        spec["K"][rows, :, :m] = g["K"]
        spec["idx"][rows, :m] = idx
        spec["wrap"][rows, :m] = idx == 11
        for r, ref in zip(rows, g["refs"]):
            if callable(ref):
                ts = np.arange(batch.n_steps // every + 1) * every * dt
                spec["ref"][r, :ts.size, :m] = np.array([np.asarray(ref(t), float)[idx] for t in ts])
            else:
                spec["ref"][r, :, :m] = np.asarray(ref, float)[idx]
    return True


def _impulse_table(batch: Batch):
    """(steps (N, n_imp) int64, dx (N, n_imp, 12)) of the batch's impulses (all rows: zero rows add nothing)."""
    N = batch.stack.n
    kicks = _impulse_steps(batch.impulses, batch.dt, batch.n_steps)
    steps = np.full((N, max(1, len(kicks))), -1, np.int64)
    dx = np.zeros((N, steps.shape[1], 12))
    for q, (j, d) in enumerate(kicks):
        steps[:, q] = j
        dx[:, q] = d
    return steps, dx


def compiled_spec(batch: Batch) -> dict | None:
    """The kernel's per-row arrays for ``batch``, or None when some part of its loop is not compilable.

    Parameters
    ----------
    batch : sim.plant.simulate.Batch
        A prepared run (:func:`sim.plant.simulate.prepare_batch`).
    """
    if batch.engine == "numpy":
        return None
    N, n = batch.stack.n, batch.stack.n_rot
    spec = {"K": np.zeros((N, n, 9)), "ctype": np.full(N, -1, np.int64), "u0": np.zeros((N, n)),
            "xi_max": np.zeros((N, 3)), "est_kind": np.zeros(N, np.int64), "qd": np.ones((N, 2)),
            "rd": np.ones((N, 2)), "P0": np.zeros((N, 4)), "T": 1.0, "g_ekf": np.zeros(N),
            "hp": np.array([0.0, 0.0, 0.0, 1.0]), "wsrc": np.zeros(N, np.int64), "zsrc": np.zeros(N, np.int64),
            "kf_on": np.zeros(N, bool), "kf_sz2": np.ones(N), "kf_sa2": np.ones(N), "kf_bq": 0.0,
            "kf_P0": np.eye(3).ravel(), "acc_noise": np.zeros((N, 1)), "acc_sigma": np.zeros(N),
            "acc_bias": np.zeros(N), "acc_dt": 1.0, "ec_rows": np.full(N, batch.every_ctrl, np.int64),
            "ref_timed": False}
    c = batch.controller
    k = kind(c)
    if k == "true_state_lqr":
        ok = _lqr_spec(c, batch, spec)
    elif k == "closed_loop":
        ok = _realistic_spec(c, batch, spec)
    elif k == "row_controllers":
        ok = _row_controllers_spec(c, batch, spec)
    else:
        ok = False
    if not ok or np.any(spec["ctype"] < 0):
        return None
    ec = spec["ec_rows"]
    if np.any(batch.n_steps % ec) or np.any(ec % batch.every_rec):
        return None
    if batch.suite is not None and np.any(ec != batch.every_sens):
        return None
    if k == "closed_loop" and batch.impulses:
        return None      # the estimators' history is kept per control event; impulses are the scenarios'
    spec["imp_step"], spec["imp_dx"] = _impulse_table(batch)
    spec["mflags"] = np.array([[m.saturation, m.dead_zone, m.quantizer] for m in batch.mlist], bool)
    spec.setdefault("Ts", 1.0)
    return spec


# --------------------------------------------------------------------------- running it
def _noise(batch: Batch, n_ev: int) -> np.ndarray:
    """(N, n_ev, 13) [gyro noise, gyro bias, accel, mag (3 each), baro] of the sensor suite (zeros if ideal)."""
    N = batch.stack.n
    rows = batch.suite.noise_rows if batch.suite is not None else None
    if rows is None:
        return np.zeros((N, n_ev if batch.suite is not None else 1, 13))
    return rows


def _motor_table(stack) -> np.ndarray:
    N, n = stack.n, stack.n_rot
    cols = [stack.pwm_min, stack.pwm_max, stack.dead, stack.quant, stack.slope, stack.icpt, stack.volt]
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(c, float), (N, n)) for c in cols], axis=2))


def fly(batch: Batch, spec: dict, *, keep_meas: bool = True, threads: int | None = None):
    """Run ``batch`` in the compiled kernel with the arrays of :func:`compiled_spec`.

    Parameters
    ----------
    batch : sim.plant.simulate.Batch
        A prepared run.
    spec : dict
        From :func:`compiled_spec` (gains [us per state unit], trims [us], filter constants).
    keep_meas : bool
        Record the sensor samples.
    threads : int, optional
        Threads flying slices of rows (default ``$ALIV3_THREADS`` or 1).

    Returns
    -------
    (SimResult, dict or None)
        The simulation and, for a closed loop with an estimator, its estimate history (also stored in the
        loop, see :meth:`sim.analysis.closedloop.ClosedLoop.history`).
    """
    kern = _kernel()
    if kern is None:
        raise RuntimeError("the compiled closed loop is unavailable (numba missing or failing)")
    st = batch.stack
    N, n = st.n, st.n_rot
    n_steps, ec, er = batch.n_steps, batch.every_ctrl, batch.every_rec
    n_ev = n_steps // int(spec["ec_rows"].min()) + 1        # events of the fastest row
    S = np.empty((N, 12 + n))
    S[:, :12] = batch.x0
    S[:, 12:] = batch.omega0
    sens_on = batch.suite is not None
    suite = batch.suite
    if sens_on:
        rs, gs, p0 = np.ascontiguousarray(suite.r_s, float), np.asarray(suite.g, float) * np.ones(N), suite.p0
        am = suite.accel_rows
        spec_rows = (np.full(N, float(am == "specific_force")) if isinstance(am, str) else np.asarray(am, float))
        mag_bias = np.broadcast_to(np.asarray(suite.mag_bias, float), (3,)).copy()
    else:
        rs, gs, p0, spec_rows, mag_bias = np.zeros((N, 3)), np.zeros(N), np.ones(N), np.zeros(N), np.zeros(3)
    noise = _noise(batch, n_ev)
    R = n_steps // er + 1
    rec = np.empty((N, R, 12 + n))
    rec_pwm = np.empty((N, R, n))
    est_on = bool(np.any(spec["est_kind"] == 1))
    rec_est = np.empty((N, n_ev if est_on else 1, 4))
    keep = bool(keep_meas and sens_on)
    rec_meas = np.empty((N, n_ev if keep else 1, 14))
    args = (S, np.ascontiguousarray(st.E, float), np.ascontiguousarray(st.prm, float), np.asarray(batch.lags, bool),
            n, batch.dt, spec["ec_rows"], er, n_steps, np.asarray(batch.n_row, np.int64), _motor_table(st),
            spec["mflags"], spec["imp_step"], spec["imp_dx"], sens_on, rs, np.ascontiguousarray(gs),
            np.ascontiguousarray(p0, float), np.ascontiguousarray(spec_rows), noise, mag_bias,
            spec["est_kind"], spec["idx"], spec["wrap"], spec["qd"], spec["rd"], spec["P0"], float(spec["T"]),
            spec["g_ekf"], spec["hp"], spec["wsrc"], spec["zsrc"], np.asarray(spec["kf_on"], bool),
            np.ascontiguousarray(spec["kf_sz2"], float), np.ascontiguousarray(spec["kf_sa2"], float), float(spec["kf_bq"]),
            spec["kf_P0"], np.ascontiguousarray(spec["acc_noise"], float), spec["acc_sigma"], spec["acc_bias"],
            float(spec["acc_dt"]), spec["ctype"], np.ascontiguousarray(spec["K"]),
            np.ascontiguousarray(spec["u0"]), np.ascontiguousarray(spec["ref"], float), bool(spec["ref_timed"]),
            spec["xi_max"],
            np.asarray(LQI_ROWS, np.int64), float(spec["Ts"]), rec, rec_pwm, rec_est, keep, rec_meas)
    k = max(1, min(int(threads or os.environ.get("ALIV3_THREADS") or 1), N))
    if k == 1:
        kern(0, N, *args)
    else:
        cuts = np.linspace(0, N, k + 1).astype(int)
        with ThreadPoolExecutor(k) as ex:
            for f in [ex.submit(kern, int(a), int(b), *args) for a, b in zip(cuts[:-1], cuts[1:])]:
                f.result()
    dt = batch.dt
    meas = {}
    if keep:
        meas = {"gyro": rec_meas[:, :, 0:3], "accel": rec_meas[:, :, 3:6], "mag": rec_meas[:, :, 6:9],
                "baro_p": rec_meas[:, :, 9], "baro_z": rec_meas[:, :, 10]}
        if suite.noise is not None:
            meas["gyro_bias"] = rec_meas[:, :, 11:14]
    t_meas = np.arange(n_ev) * ec * dt if sens_on else np.zeros(0)
    sim = batch_result(batch, np.arange(R) * er * dt, rec, rec_pwm, t_meas, meas, "numba-loop")
    hist = None
    if est_on:
        hist = {"t": np.arange(n_ev) * ec * dt, "phi": rec_est[:, :, 0], "theta": rec_est[:, :, 1],
                "W": rec_est[:, :, 2], "Z": rec_est[:, :, 3], "pwm": rec_pwm[:, ::ec // er]}
        batch.controller.set_history(hist)
    return sim, hist


def simulate_batch(vehicles, x0, duration, controller=None, *, keep_meas: bool = True, threads: int | None = None,
                   **kwargs):
    """:func:`sim.plant.simulate.simulate_batch`, compiled whole when its loop allows (see the module).

    Parameters
    ----------
    vehicles, x0, duration, controller
        As in :func:`sim.plant.simulate.simulate_batch` (x0 SI, duration [s]).
    keep_meas : bool
        Record the sensor samples (``SimResult.meas``); False saves memory in large batches (compiled
        path only; the event loop always records them).
    threads : int, optional
        Threads of the compiled path (default ``$ALIV3_THREADS`` or 1).
    Other parameters as :func:`sim.plant.simulate.simulate_batch`.
    """
    batch = prepare_batch(vehicles, x0, duration, controller, **kwargs)
    spec = compiled_spec(batch) if kernel.numba_ready() else None
    if spec is not None and available():
        return fly(batch, spec, keep_meas=keep_meas, threads=threads)[0]
    return run_batch(batch)


def _tiny_run(kern) -> None:
    """A 2-step flight of one rotorless vehicle, so the one compiled signature is built or loaded now."""
    from sim.plant.equations import NPRM

    z1, z3 = np.zeros(1), np.zeros((1, 3))
    prm = np.zeros((1, NPRM))
    prm[0, :5] = (1.0, 9.81, 1.0, 1.0, 1.0)
    i1 = np.zeros(1, np.int64)
    kern(0, 1, np.zeros((1, 13)), np.zeros((1, 6, 1)), prm, np.zeros(1, bool), 1, 1e-3, i1 + 1, 1, 1,
         np.full(1, 1, np.int64), np.zeros((1, 1, 7)), np.ones((1, 3), bool), np.full((1, 1), -1, np.int64),
         np.zeros((1, 1, 12)), True, z3, z1 + 9.81, z1 + 1e5, z1,
         np.zeros((1, 2, 13)), np.zeros(3), i1 + 1, np.tile(np.arange(6, dtype=np.int64), (1, 1)), np.zeros((1, 6), bool),
         np.ones((1, 2)), np.ones((1, 2)), np.zeros((1, 4)), 0.02, z1 + 9.81, np.array([0.0, 0.0, 0.0, 1.0]),
         i1, i1, np.zeros(1, bool), z1 + 1.0, z1 + 1.0, 0.0, np.eye(3).ravel(), np.zeros((1, 2)), z1, z1, 0.02,
         i1, np.zeros((1, 1, 9)), np.zeros((1, 1)), np.zeros((1, 1, 6)), False, z3, np.arange(3, 6, dtype=np.int64),
         0.02, np.zeros((1, 2, 13)), np.zeros((1, 2, 1)), np.zeros((1, 2, 4)), True, np.zeros((1, 2, 14)))
