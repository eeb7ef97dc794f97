"""Stage: the realistic closed loop with estimation feedback (thesis 4.3.2, Figures 4.14-4.16, Tables 4.5-4.6).

:func:`realistic_stage` flies the loop of :mod:`sim.analysis.closedloop` (LQR of eqs. 4.24-4.25 fed by the EKF
of Algorithm 4.1, the gyroscopes, the high-pass W and the ideal or estimated Z) through the two tests
of 4.3.2 (from rest at Z = -1 m, and from X0 = [0, 0, 0, -2, 0.2, 0.2]), over several noise
realisations and EKF readings, and checks the numbers against Tables 4.5-4.6. The metrics are in
:mod:`sim.analysis.metrics`, the figures in :mod:`sim.stages.figures`; the settings and the choices the thesis leaves
open are documented in :mod:`sim.analysis.closedloop` (:data:`sim.analysis.closedloop.DEFAULTS`).
"""
from __future__ import annotations

import numpy as np

from sim.analysis.closedloop import X0_TEST1, X0_TEST2, merge_settings, perturb_vehicle, run_loops
from sim.control.controllers import RowSplitController, design_lqi, design_realistic, make_controller
from sim.estimation.ekf import VARIANTS, attitude_tuning
from sim.stages.feasibility import designing, records_design_failure
from sim.stages.figures import fig_accelerometer_models, fig_attitude_estimation, fig_ekf_variants, fig_initial_condition
from sim.analysis.metrics import finite_or_none, hover_metrics, ic_metrics, spread_stats
from sim.plant.params import Vehicle
from sim.util import check, jsonable

__all__ = ["TABLE_4_5", "TABLE_4_6", "THESIS_RK_ROUNDED", "realistic_stage", "stat_check"]

#: Table 4.5 (test 1, attitude error with estimation feedback) and the max errors of the text
TABLE_4_5 = {"phi": {"mse_deg2": 0.2983, "std_deg": 0.5386, "mean_deg": -0.0917, "max_err_deg": 1.43},
             "theta": {"mse_deg2": 0.1781, "std_deg": 0.4006, "mean_deg": 0.1330, "max_err_deg": 1.25}}
#: Table 4.6 (test 2): rise (0 -> 90 %) and settling (2 %) times [s]; None = "-" (not measurable)
TABLE_4_6 = {"Z": {"rise_s": 3.5, "settle_s": 5.00}, "phi": {"rise_s": 4.96, "settle_s": None},
             "theta": {"rise_s": 6.88, "settle_s": None}}
#: eq. 4.27 as printed, for the check (4 decimals)
THESIS_RK_ROUNDED = (0.0212, 0.0130, 0.2024, 0.0799)


class _Part:
    """Rows ``rows`` of a batch run, cut at ``t_max``: ``t``, ``x`` (n, K, 12), ``est`` dict."""

    def __init__(self, sim, est, rows: slice, t_max: float):
        k = int(np.searchsorted(sim.t, float(t_max) + 1e-9))
        self.t = sim.t[:k]
        self.x = sim.x[rows, :k]
        self.est = {n: est[n][rows, :k] for n in ("phi", "theta", "W", "Z")}


def stat_check(name: str, spread: dict, thesis, unit: str, why: str) -> dict:
    """Check of a statistical quantity: its spread over noise realisations against the thesis value.

    'matches' when the thesis value lies within mean +/- 2 sd (the spread of one realisation, the
    thesis having printed one), 'info' when outside it but within a factor 10 (a factor 10 is no
    tolerance: the reason says so), else 'differs'.

    Parameters
    ----------
    name : str
        What is compared.
    spread : dict
        From :func:`sim.analysis.metrics.spread_stats` over the noise realisations (values in ``unit``).
    thesis : float or None
        The thesis's printed value (None: not printed).
    unit : str
        Unit of the values.
    why : str
        Why the quantity scatters; appended to the reason.

    Returns
    -------
    dict
        One check (:func:`sim.util.check`).
    """
    m = spread["mean"]
    if m is None:
        return check(name, None, thesis, unit, "differs", "no finite value (loop diverged)")
    lo, hi = spread["min"], spread["max"]
    sd = spread["sd"] or 0.0
    if thesis is None:
        return check(name, round(m, 4), thesis, unit, "info", why)
    inside = (m - 2 * sd) <= thesis <= (m + 2 * sd)
    ratio = abs(m) / abs(thesis) if thesis else float("inf")
    same_order = 0.1 <= ratio <= 10.0
    status = "matches" if inside else ("info" if same_order else "differs")
    basis = ("the thesis value lies within mean +/- 2 sd of the realisations (the tolerance)" if inside else
             "outside mean +/- 2 sd: not a match; within a factor 10 only (no tolerance, reported as info)"
             if same_order else "outside mean +/- 2 sd and a factor 10")
    reason = (f"mean over {spread['n']} noise realisations {m:.4g} (sd {sd:.2g}, range {lo:.4g}..{hi:.4g}); "
              f"ratio to thesis {ratio:.2f}; {basis}; {why}")
    return check(name, round(m, 4), thesis, unit, status, reason)


class _Flight:
    """Everything the realistic stage flew: the loops' rows, the five parts of the batch, their metrics.

    Attributes
    ----------
    s : dict
        Merged settings (:func:`sim.analysis.closedloop.merge_settings`).
    n_seeds : int
        Noise realisations of the main loop.
    main : str
        EKF variant of the main loop.
    all_rows : list of dict
        Rows of test 1 and test 2: the main loop per seed, then the compared loops (seed 0).
    ctrl_main, ctrl_other, acc_main, acc_other : str
        The flown controller and the other one; the accelerometer model and the other one.
    sim1, sim2, simc1, simc2, sima : _Part
        Test 1, test 2, the other controller's tests 1 and 2, test 1 with the other accelerometer.
    hm, im : list of dict
        Test 1 (:func:`sim.analysis.metrics.hover_metrics`) and test 2 (``ic_metrics``) metrics per row.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)


#: metrics of test 1 kept per loop
_KEYS = [f"{a}_{q}" for a in ("phi", "theta") for q in ("mse_deg2", "std_deg", "mean_deg", "max_err_deg",
                                                      "est_err_std_deg", "est_err_mean_deg")]
_KEYS += ["z_mean_m", "z_std_m", "z_max_err_m"]
#: metrics of the accelerometer-model comparison
_ACC_KEYS = ("phi_std_deg", "theta_std_deg", "phi_max_err_deg", "theta_max_err_deg", "phi_est_err_std_deg",
             "theta_est_err_std_deg")


def _prepare(nominal: Vehicle, settings):
    """Merged settings, the flown vehicle (perturbed when asked) and the warnings on assumed numbers."""
    s = merge_settings(settings)
    warnings = []
    perturb = dict(s["perturb"] or {})
    if "tau" in perturb and not s["motor_lag"]:
        s["motor_lag"] = True
        warnings.append("perturb.tau given: the motor lag is switched on (motor_lag: true)")
    flown = perturb_vehicle(nominal, perturb)
    if perturb:
        warnings.append(f"flown vehicle perturbed {perturb}; controller and EKF designed on the nominal params")
    if s["motor_lag"] and nominal.tau_assumed:
        warnings.append(f"motor lag tau = {flown.tau:g} s is ASSUMED (not identified)")
    return s, perturb, flown, warnings


def _loop_rows(s: dict, seeds: list) -> tuple[list, str, str]:
    """The rows of one test: the main loop per seed, then the compared EKF variants and height sources."""
    n_seeds = len(seeds)
    main = s["ekf_variant"]
    w_main = "estimator" if s["height"] == "estimator" and s["w_input"] == "ideal_z" else s["w_input"]
    rows = [{"label": f"{main} seed{k}", "variant": main, "w": w_main, "z": s["height"], "seed": seeds[k]}
            for k in range(n_seeds)]
    extra = []
    if s["compare_variants"]:
        for v in VARIANTS:
            if v != main:
                extra.append({"label": v, "variant": v, "w": w_main, "z": s["height"], "seed": seeds[0]})
    if s["compare_height"]:
        if w_main != "baro":
            extra.append({"label": "W from barometer", "variant": main, "w": "baro", "z": s["height"],
                          "seed": seeds[0]})
        if s["height"] != "estimator":
            extra.append({"label": "Z, W from HeightKF", "variant": main, "w": "estimator", "z": "estimator",
                          "seed": seeds[0]})
    return rows + extra, main, w_main


def _fresh(seq):
    """Unspent copies of the SeedSequences ``seq`` (the same seed for both tests)."""
    return [np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key) for q in seq]


def _fly(nominal: Vehicle, flown: Vehicle, s: dict, design: dict, dlqi: dict, warnings: list) -> _Flight:
    """Fly every loop of the stage in one batch and cut it into its parts.

    One batch: rows 0..M test 1 (+ the other controller), M+1..2M+1 test 2 (+ the other controller),
    then test 1 with the other accelerometer; the same seeds.
    """
    root = np.random.SeedSequence(int(s["seed"]))
    n_seeds = max(1, int(s["n_seeds"]))
    seeds = root.spawn(n_seeds)
    all_rows, main, w_main = _loop_rows(s, seeds)
    # the other controller (seed 0, both tests) and the other accelerometer model (test 1, every seed)
    ctrl_main = s["controller"]
    ctrl_other = "lqi" if ctrl_main == "thesis_lqr" else "thesis_lqr"
    acc_main = s["accelerometer"]
    acc_other = "specific_force" if acc_main == "thesis" else "thesis"
    if "specific_force" in (acc_main, acc_other) and not np.any(np.asarray(nominal.drag) != 0):
        warnings.append(f"specific-force accelerometer flown with an ASSUMED rotor drag k_d = "
                        f"{float(s['rotor_drag_Ns_m']):g} N s/m in body x/y (not identified)")
    c_row = {"label": f"controller {ctrl_other}", "variant": main, "w": w_main, "z": s["height"], "seed": seeds[0]}
    a_rows = [{"label": f"accelerometer {acc_other} seed{k}", "variant": main, "w": w_main, "z": s["height"],
               "accel": acc_other, "seed": seeds[k]} for k in range(n_seeds)]
    M = len(all_rows)
    M2 = M + 1
    rows_b = all_rows + [c_row] + all_rows + [c_row] + a_rows
    x0s = [X0_TEST1] * M2 + [X0_TEST2] * M2 + [X0_TEST1] * n_seeds
    names = [ctrl_main] * M + [ctrl_other] + [ctrl_main] * M + [ctrl_other] + [ctrl_main] * n_seeds
    parts = [(np.flatnonzero(np.array(names) == c), make_controller(c, design, dlqi)) for c in (ctrl_main, ctrl_other)]
    dur = max(float(s["duration_s"]), float(s["ic_duration_s"]))
    sim, est = run_loops([flown] * len(rows_b), design, x0s, dur, _fresh([r["seed"] for r in rows_b]), rows_b, s,
                         design_vehicle=nominal, full_rows=True, controller=RowSplitController(parts))
    sim1 = _Part(sim, est, slice(0, M), s["duration_s"])
    sim2 = _Part(sim, est, slice(M2, M2 + M), s["ic_duration_s"])
    return _Flight(s=s, n_seeds=n_seeds, main=main, all_rows=all_rows, ctrl_main=ctrl_main, ctrl_other=ctrl_other,
                   acc_main=acc_main, acc_other=acc_other, sim1=sim1, sim2=sim2,
                   simc1=_Part(sim, est, slice(M, M + 1), s["duration_s"]),
                   simc2=_Part(sim, est, slice(M2 + M, M2 + M + 1), s["ic_duration_s"]),
                   sima=_Part(sim, est, slice(2 * M2, 2 * M2 + n_seeds), s["duration_s"]),
                   hm=hover_metrics(sim1.t, sim1.x, sim1.est, s["stats_from_s"]),
                   im=ic_metrics(sim2.t, sim2.x, s["settle_band"], s["settle_hold_s"]))


def _seed_statistics(f: _Flight) -> tuple[dict, dict, dict]:
    """Test-1 spread and test-2 rise/settling over the noise realisations of the main loop.

    Returns
    -------
    R : dict
        The stage's results so far (means [deg, deg^2, m], ``spread``, ``ic_test`` [s, m]).
    spread, ic_spread : dict
        :func:`sim.analysis.metrics.spread_stats` of test 1 per metric, of test 2 per state and time.
    """
    hm, im, n_seeds = f.hm, f.im, f.n_seeds
    head = range(n_seeds)
    spread = {k: spread_stats([hm[i][k] for i in head]) for k in _KEYS}
    ic_spread = {n: {q: spread_stats([im[i].get(n, {}).get(q) for i in head]) for q in ("rise_s", "settle_s")}
                 for n in ("Z", "phi", "theta")}
    n_settled = {n: int(sum(im[i].get(n, {}).get("settle_s") is not None for i in head)) for n in ("Z", "phi", "theta")}
    diverged = any(hm[i]["diverged"] or im[i]["diverged"] for i in head)
    R = {k: spread[k]["mean"] for k in _KEYS}
    R["n_seeds"] = n_seeds
    R["diverged"] = bool(diverged)
    R["spread"] = spread
    ic = {}
    for n in ("Z", "phi", "theta"):
        ic[n] = {"rise_s": ic_spread[n]["rise_s"]["mean"],
                 "settle_s": ic_spread[n]["settle_s"]["mean"] if n_settled[n] == n_seeds else None,
                 "settled_runs": n_settled[n], "rise_spread": ic_spread[n]["rise_s"],
                 "settle_spread": ic_spread[n]["settle_s"]}
    ic["z_final_m"] = spread_stats([im[i]["z_final_m"] for i in head])["mean"]
    ic["x0"] = list(X0_TEST2)
    ic["settle_band"] = f.s["settle_band"]
    R["ic_test"] = ic
    R["controller"] = f.ctrl_main
    return R, spread, ic_spread


def _other_controller(f: _Flight) -> dict:
    """The other controller on seed 0 (the same noise as row 0): test-1 metrics and test-2 times."""
    s = f.s
    hc = hover_metrics(f.simc1.t, f.simc1.x, f.simc1.est, s["stats_from_s"])[0]
    ic_c = ic_metrics(f.simc2.t, f.simc2.x, s["settle_band"], s["settle_hold_s"])[0]
    return {"controller": f.ctrl_other, "seed": 0,
            **{k: hc[k] for k in _KEYS}, "diverged": bool(hc["diverged"] or ic_c["diverged"]),
            "ic_test": {n: ic_c.get(n) for n in ("Z", "phi", "theta")}, "z_final_m": ic_c["z_final_m"],
            "same_noise_as": "seed0 " + f.main}


def _pairs(poles) -> list:
    """Complex poles as [re, im] pairs."""
    return [[float(z.real), float(z.imag)] for z in poles]


def _lqi_design(dlqi: dict) -> dict:
    """The LQI design as JSON: weights, gains [us per state unit], discrete poles [-]."""
    return {"Q": dlqi["Q"], "Qi": dlqi["Qi"], "R": dlqi["R"], "Ts_s": dlqi["Ts"],
            "clamp_us": dlqi["clamp_us"], "xi_max": dlqi["xi_max"].tolist(), "Kx": dlqi["Kx"].tolist(),
            "Ki": dlqi["Ki"].tolist(),
            "poles_discrete": _pairs(dlqi["poles_discrete"]),
            "poles_implemented": _pairs(dlqi["poles_implemented"]),
            "max_abs_pole_implemented": float(np.abs(dlqi["poles_implemented"]).max()),
            "integrals": "Z - Z_ref [m s], phi [rad s], theta [rad s]"}


def _acc_stats(ms: list) -> dict:
    """Means, spreads [deg] and divergence of the accelerometer-comparison metrics ``ms``."""
    out = {k: spread_stats([m[k] for m in ms])["mean"] for k in _ACC_KEYS}
    out["spread"] = {k: spread_stats([m[k] for m in ms]) for k in _ACC_KEYS}
    out["diverged"] = bool(any(m["diverged"] for m in ms))
    out["n_seeds"] = len(ms)
    return out


def _accelerometer_models(f: _Flight, nominal: Vehicle) -> dict:
    """Test 1 with each accelerometer model, every seed (the same noise)."""
    s = f.s
    ha = hover_metrics(f.sima.t, f.sima.x, f.sima.est, s["stats_from_s"])
    label = {"thesis": "thesis_gravity", "specific_force": "specific_force"}
    am = {label[f.acc_main]: _acc_stats([f.hm[i] for i in range(f.n_seeds)]), label[f.acc_other]: _acc_stats(ha)}
    am["rotor_drag_Ns_m"] = float(s["rotor_drag_Ns_m"])
    am["rotor_drag_assumed"] = not bool(np.any(np.asarray(nominal.drag) != 0))
    am["note"] = ("thesis_gravity: eq. 2.100, the accelerometer reads gravity (no CG acceleration), no drag; "
                  "specific_force: it reads minus the specific force at r_s, the plant has the rotor drag -k_d (U, V) "
                  "in body x/y (without it the x/y channels carry no tilt information at all); same seeds")
    return am


def _loops_same_noise(f: _Flight) -> dict:
    """Seed 0 of the main loop and the compared loops (the same noise realisation)."""
    comp = {}
    for j, r in enumerate(f.all_rows):
        if j >= f.n_seeds or j == 0:
            m = {k: f.hm[j][k] for k in _KEYS}
            m["diverged"] = bool(f.hm[j]["diverged"] or f.im[j]["diverged"])
            m["ic_test"] = {n: f.im[j].get(n) for n in ("Z", "phi", "theta")}
            comp["seed0 " + f.main if j == 0 else r["label"]] = m
    return comp


def _row(f: _Flight, label: str):
    """Index of the row labelled ``label`` in ``f.all_rows`` (None: not flown)."""
    return next((j for j, r in enumerate(f.all_rows) if r["label"] == label), None)


def _literal_vs_consistent(f: _Flight) -> dict | None:
    """Largest |estimate difference| [deg] of the literal and the consistent EKF (None: not both flown)."""
    lit = _row(f, "thesis_literal")
    con = 0 if f.main == "consistent" else _row(f, "consistent")
    if lit is None or con is None:
        return None
    d = {}
    for name in ("phi", "theta"):
        diff = np.degrees(f.sim1.est[name][lit] - f.sim1.est[name][con])
        d[f"max_abs_diff_{name}_est_deg"] = float(np.nanmax(np.abs(diff)))
    return {**d, "why": "the gyro rows of Y are reproduced exactly by D u (zero innovation) and C has zero "
                        "gyro rows: the gyro entries of R_k, (deg/s)^2/Hz in eq. 4.27, never reach the gain; "
                        "only applying eq. 4.18 (R_d = R_k/T, Q_d = Q_k T) or not matters ('per_step')"}


def _design_json(design: dict) -> dict:
    """The thesis LQR design as JSON: weights, gain [us per state unit], trim [us], poles."""
    return {"Q": design["Q"], "R": design["R"], "Ts_s": design["Ts"], "K": design["K"].tolist(),
            "u0_us": design["u0"].tolist(),
            "poles_discrete": _pairs(design["poles_discrete"]),
            "poles_continuous": _pairs(design["poles_continuous"]),
            "max_abs_pole_discrete": float(np.abs(design["poles_discrete"]).max()),
            "max_real_pole_continuous": float(np.real(design["poles_continuous"]).max())}


def _height_loops(f: _Flight, R: dict) -> None:
    """Add the loops with W from the barometer and with Z, W from the height Kalman filter to ``R``."""
    hm, im, est1, x1 = f.hm, f.im, f.sim1.est, f.sim1.x
    jb = _row(f, "W from barometer")
    if jb is not None:
        wb = est1["W"][jb]
        R["w_from_baro"] = {"diverged": bool(hm[jb]["diverged"]),
                            "W_hat_std_m_s": finite_or_none(np.nanstd(wb[: max(2, min(25, wb.size))])),
                            "phi_max_err_deg": hm[jb]["phi_max_err_deg"],
                            "z_max_err_m": hm[jb]["z_max_err_m"],
                            "why": "the barometric height noise (sigma = sqrt(Pow_alt f_s)) through "
                                   "s/(0.005 s + 1) at 50 Hz gives W noise of tens of m/s"}
    jh = _row(f, "Z, W from HeightKF")
    if jh is not None:
        R["height_estimator"] = {**{k: hm[jh][k] for k in _KEYS},
                                 "diverged": bool(hm[jh]["diverged"] or im[jh]["diverged"]),
                                 "ic_test": {n: im[jh].get(n) for n in ("Z", "phi", "theta")},
                                 "z_est_err_std_m": finite_or_none(np.std(est1["Z"][jh] - x1[jh, :, 8])),
                                 "w_est_err_std_m_s": finite_or_none(np.std(est1["W"][jh] - x1[jh, :, 2]))}


def _results(f: _Flight, nominal: Vehicle, design: dict, dlqi: dict, perturb: dict):
    """The stage's ``results["realistic"]`` (before :func:`sim.util.jsonable`), the test spreads, the loops."""
    s = f.s
    R, spread, ic_spread = _seed_statistics(f)
    R["other_controller"] = _other_controller(f)
    R["lqi_design"] = _lqi_design(dlqi)
    R["accelerometer_models"] = _accelerometer_models(f, nominal)
    comp = _loops_same_noise(f)
    R["loops_same_noise"] = comp
    if s["compare_variants"]:
        lvc = _literal_vs_consistent(f)
        if lvc is not None:
            R["literal_vs_consistent"] = lvc
    R["tuning"] = {v: attitude_tuning(nominal, v, Qk=s["Qk"], noise=s["noise"]).as_dict() for v in VARIANTS}
    R["design"] = _design_json(design)
    R["settings"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in s.items()}
    R["perturb"] = perturb
    R["notes"] = list(nominal.notes)
    if s["compare_height"]:
        _height_loops(f, R)
    return R, spread, ic_spread, comp


#: why the statistics of Table 4.5 scatter
_WHY5 = ("statistical: one noise realisation in the thesis, several here; the thesis's Simulink model differs "
         "in details it does not print (P0 of the EKF, integration, gyro bias)")
#: why the attitude rise of Table 4.6 is seconds long
_WHY6 = ("rise time set by the EKF's convergence from the trim estimate (phi_hat = theta_hat = 0 while the "
         "vehicle starts at 0.2 rad): the accelerometer gain K ~ sqrt(Q_d / R_d) makes it seconds long")


def _table_4_5_checks(s: dict, spread: dict) -> list:
    """Test 1 against Table 4.5 and the max errors of the 4.3.2 text."""
    checks = []
    for a in ("phi", "theta"):
        for q, unit in (("mse_deg2", "deg^2"), ("std_deg", "deg"), ("mean_deg", "deg"), ("max_err_deg", "deg")):
            label = "max error (4.3.2 text)" if q == "max_err_deg" else f"Table 4.5 {q.split('_')[0]}"
            why = _WHY5
            if q == "mean_deg":
                why = ("the mean is a small bias set by the quantiser/trim rounding and the gyro-bias walk; "
                       "its sign and size are not reproducible") + "; " + _WHY5
            if q == "max_err_deg":
                why = (f"an extreme value: grows with the record length "
                       f"({s['duration_s'] - s['stats_from_s']:g} s used); " + _WHY5)
            checks.append(stat_check(f"{label} {a} (test 1, realistic loop)", spread[f"{a}_{q}"],
                                     TABLE_4_5[a][q], unit, why))
    return checks


def _table_4_6_checks(f: _Flight, R: dict, ic_spread: dict) -> list:
    """Test 2 against Table 4.6: rise times, Z settling, phi/theta settling ('-' in the thesis)."""
    s, n_seeds, ic = f.s, f.n_seeds, R["ic_test"]
    n_settled = {n: ic[n]["settled_runs"] for n in ("Z", "phi", "theta")}
    checks = []
    for n in ("Z", "phi", "theta"):
        checks.append(stat_check(f"Table 4.6 {n} rise time (test 2)", ic_spread[n]["rise_s"],
                                 TABLE_4_6[n]["rise_s"], "s", _WHY6 if n != "Z" else
                                 "Z is fed back ideal; its rise depends on the W estimate and on the attitude "
                                 "transient that tilts the thrust"))
    zs = ic_spread["Z"]["settle_s"]
    if n_settled["Z"] == n_seeds:
        checks.append(stat_check("Table 4.6 Z settling time (test 2)", zs, TABLE_4_6["Z"]["settle_s"], "s",
                                 f"2 % band = {s['settle_band'] * 100:g} cm; the attitude transient disturbs Z"))
    else:
        checks.append(check("Table 4.6 Z settling time (test 2)", None, TABLE_4_6["Z"]["settle_s"], "s",
                            "differs", f"Z settled within {s['settle_band'] * 100:g} % in {n_settled['Z']} of "
                            f"{n_seeds} runs of {s['ic_duration_s']:g} s"))
    for n in ("phi", "theta"):
        checks.append(check(f"Table 4.6 {n} settling time (test 2)",
                            ic[n]["settle_s"], None, "s", "matches" if ic[n]["settle_s"] is None else "info",
                            f"thesis: not measurable because of the noise ('-'); ours settled in "
                            f"{n_settled[n]} of {n_seeds} runs (2 % band = 0.004 rad, below the noise)"))
    return checks


def _rk_check(nominal: Vehicle, s: dict) -> dict:
    """eq. 4.27's R_k from the params' motors-on powers against the printed numbers."""
    tr = attitude_tuning(nominal, "thesis_literal", Qk=s["Qk"], noise=s["noise"])
    ok_rk = all(abs(a - b) <= 0.5 * 10 ** -4 + 1e-12 for a, b in zip(tr.Rk, THESIS_RK_ROUNDED))
    return check("eq. 4.27 R_k from the params' motors-on powers", [round(float(v), 4) for v in tr.Rk],
                 list(THESIS_RK_ROUNDED), "(m/s^2)^2/Hz, (deg/s)^2/Hz", "matches" if ok_rk else "differs",
                 "eq. 4.27 = motors-on powers [ax, ay] in (m/s^2)^2/Hz and [gx, gy] in (deg/s)^2/Hz "
                 "(thesis erratum E8 (docs/thesis_errata.md): mixed units); "
                 + ("the thesis's powers reproduce the printed numbers" if ok_rk else
                    "this params.yaml's identified powers differ from the thesis's Tables 3.13-3.14"))


def _per_step_check(comp: dict, main: str) -> dict:
    """The EKF without eq. 4.18 (Q_k, R_k used per step): its phi rise against Table 4.6."""
    p = comp["per_step"]
    c0 = comp["seed0 " + main]
    rise_p = (p["ic_test"].get("phi") or {}).get("rise_s")
    rise_c = (c0["ic_test"].get("phi") or {}).get("rise_s")
    return check("EKF without eq. 4.18 (Q_k, R_k used per step): phi rise time (test 2)", rise_p,
                 TABLE_4_6["phi"]["rise_s"], "s", "info",
                 f"trusting the accelerometers 1/T = 50x too much: estimation error std "
                 f"{p['phi_est_err_std_deg']:.2f} deg (vs {c0['phi_est_err_std_deg']:.2f} deg with eq. "
                 f"4.18) and a phi rise of {rise_p} s (vs {rise_c} s); the true-attitude std hardly "
                 f"changes ({p['phi_std_deg']:.2f} vs {c0['phi_std_deg']:.2f} deg, the loop filters "
                 "it), so Table 4.6's slow rise (4.96 s) is what shows that the thesis applied eq. 4.18")


def _checks(f: _Flight, nominal: Vehicle, R: dict, spread: dict, ic_spread: dict, comp: dict,
            compare_thesis: bool) -> list:
    """The stage's checks: Tables 4.5-4.6 and eq. 4.27 (``compare_thesis``), the EKF readings, the barometric W."""
    checks = []
    if compare_thesis:
        checks += _table_4_5_checks(f.s, spread) + _table_4_6_checks(f, R, ic_spread)
        checks.append(_rk_check(nominal, f.s))
    if "literal_vs_consistent" in R:
        d = R["literal_vs_consistent"]
        mx = max(d["max_abs_diff_phi_est_deg"], d["max_abs_diff_theta_est_deg"])
        checks.append(check("EKF: literal eq. 4.27 units vs consistent SI (max |estimate difference|)",
                            mx, None, "deg", "info", "not in the thesis (expected 0); " + d["why"]))
    if compare_thesis and "per_step" in comp and f.main != "per_step":
        checks.append(_per_step_check(comp, f.main))
    if "w_from_baro" in R:
        wb = R["w_from_baro"]
        checks.append(check("W from the barometer through the high-pass filter (4.2.3)", wb["diverged"], None,
                            "", "differs" if wb["diverged"] else "info",
                            f"{wb['why']}; the loop {'diverges' if wb['diverged'] else 'survives'}: the thesis's "
                            "figures need a noise-free height into the filter (w_input: ideal_z)"))
    return checks


def _figures(f: _Flight, am: dict, compare_thesis: bool) -> dict:
    """Figures 4.15 and 4.16 (Table 4.5's std in the title with ``compare_thesis``), accelerometers, EKF variants."""
    s, hm, main = f.s, f.hm, f.main
    t1, t2, est1, est2 = f.sim1.t, f.sim2.t, f.sim1.est, f.sim2.est
    e0 = {k: est1[k][0] for k in ("phi", "theta")}
    figs = {"fig4_15_attitude_estimation": fig_attitude_estimation(
        t1, f.sim1.x[0], e0, f"Attitude with estimation feedback, test 1 (Figure 4.15): {main} EKF, seed 0\n"
        f"phi std {hm[0]['phi_std_deg']:.2f} deg, theta std {hm[0]['theta_std_deg']:.2f} deg "
        f"(t >= {s['stats_from_s']:g} s" + ("; thesis 0.54, 0.40 deg)" if compare_thesis else ")")),
        "fig4_16_initial_condition": fig_initial_condition(
        t2, f.sim2.x[0], {k: est2[k][0] for k in ("phi", "theta", "Z")},
        "Estimation feedback from X0 = [0, 0, 0, -2, 0.2, 0.2] (test 2, Figure 4.16)", s["height"])}
    sims_acc = {f.acc_main: (f.sim1.x[0], {k: est1[k][0] for k in ("phi", "theta")}),
                f.acc_other: (f.sima.x[0], {k: f.sima.est[k][0] for k in ("phi", "theta")})}
    figs["accelerometer_models"] = fig_accelerometer_models(
        t1, *sims_acc["thesis"], *sims_acc["specific_force"], am, s["stats_from_s"], float(s["rotor_drag_Ns_m"]))
    vj = [0] + [j for j, r in enumerate(f.all_rows) if r["label"] in VARIANTS]
    if len(vj) > 1:
        figs["ekf_variants"] = fig_ekf_variants(t1, f.sim1.x[vj], {k: est1[k][vj] for k in ("phi", "theta")},
                                                [f.all_rows[j]["label"] if j else main for j in vj],
                                                s["stats_from_s"])
    return figs


def _tables(f: _Flight, spread: dict, comp: dict, compare_thesis: bool) -> dict:
    """Trajectories of seed 0 (tests 1 and 2, SI columns), Table 4.5 beside ours (``compare_thesis``), the loops."""
    import pandas as pd

    t1, t2, x1, x2, est1, est2 = f.sim1.t, f.sim2.t, f.sim1.x, f.sim2.x, f.sim1.est, f.sim2.est
    tab1 = pd.DataFrame({"t_s": t1, **{f"{n}_true_rad": x1[0, :, j] for n, j in (("phi", 9), ("theta", 10))},
                         "phi_est_rad": est1["phi"][0], "theta_est_rad": est1["theta"][0],
                         "W_est_m_s": est1["W"][0], "W_true_m_s": x1[0, :, 2], "Z_m": x1[0, :, 8]})
    tab2 = pd.DataFrame({"t_s": t2, "Z_m": x2[0, :, 8], "phi_true_rad": x2[0, :, 9],
                         "theta_true_rad": x2[0, :, 10], "phi_est_rad": est2["phi"][0],
                         "theta_est_rad": est2["theta"][0]})
    tables = {"test1_trajectory": tab1, "test2_trajectory": tab2}
    if compare_thesis:
        rows_t = []
        for a in ("phi", "theta"):
            for q in ("mse_deg2", "std_deg", "mean_deg", "max_err_deg"):
                sp = spread[f"{a}_{q}"]
                rows_t.append({"angle": a, "quantity": q, "ours_mean": sp["mean"], "ours_sd": sp["sd"],
                               "ours_min": sp["min"], "ours_max": sp["max"], "thesis": TABLE_4_5[a][q]})
        tables["table4_5"] = pd.DataFrame(rows_t)
    tables["loops"] = pd.DataFrame([{"loop": k, **{q: v for q, v in m.items() if not isinstance(v, dict)}}
                                    for k, m in comp.items()])
    return tables


@records_design_failure("realistic")
def realistic_stage(vehicle: Vehicle, settings=None, compare_thesis: bool = True) -> dict:
    """Stage: the realistic closed loop of 4.3.2 (two tests), EKF readings compared, checks.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle (``sim.plant.params.load_params``): the controller and the EKF are designed on it
        and it is flown (scaled by ``settings.perturb`` when given).
    settings : mapping, optional
        ``settings.realistic`` of bench.yaml; see :data:`sim.analysis.closedloop.DEFAULTS`.
    compare_thesis : bool
        Add the checks against Tables 4.5-4.6 and eq. 4.27 and the ``table4_5`` table; the runner
        passes bench.yaml ``compare_thesis``.

    Returns
    -------
    dict
        ``results`` ({"realistic": {...}}: attitude statistics [deg, deg^2], heights [m], times [s]),
        ``tables``, ``figures`` (fig4_15_attitude_estimation, fig4_16_initial_condition, ekf_variants),
        ``checks``, ``warnings``; when the trim or a controller cannot be designed the skipped result of
        :func:`sim.stages.feasibility.records_design_failure`.
    """
    nominal = vehicle
    s, perturb, flown, warnings = _prepare(nominal, settings)
    with designing("thesis LQR of the realistic loop (eqs. 4.24-4.25)"):
        design = design_realistic(nominal, s["Q_lqr"], s["R_lqr"])
    with designing("LQI of the realistic loop (integral action on Z, phi, theta)"):
        dlqi = design_lqi(nominal, s["Q_lqr"], s["R_lqr"], s["Qi_lqi"], clamp_us=float(s["lqi_clamp_us"]))
    f = _fly(nominal, flown, s, design, dlqi, warnings)
    R, spread, ic_spread, comp = _results(f, nominal, design, dlqi, perturb)
    checks = _checks(f, nominal, R, spread, ic_spread, comp, compare_thesis)
    figs = _figures(f, R["accelerometer_models"], compare_thesis)
    tables = _tables(f, spread, comp, compare_thesis)
    return {"results": {"realistic": jsonable(R)}, "tables": tables, "figures": figs, "checks": jsonable(checks),
            "warnings": warnings}
