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


def realistic_stage(vehicle: Vehicle, settings=None) -> dict:
    """Stage: the realistic closed loop of 4.3.2 (two tests), EKF readings compared, checks.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle (``sim.plant.params.load_params``): the controller and the EKF are designed on it
        and it is flown (scaled by ``settings.perturb`` when given).
    settings : mapping, optional
        ``settings.realistic`` of bench.yaml; see :data:`sim.analysis.closedloop.DEFAULTS`.

    Returns
    -------
    dict
        ``results`` ({"realistic": {...}}: attitude statistics [deg, deg^2], heights [m], times [s]),
        ``tables``, ``figures`` (fig4_15_attitude_estimation, fig4_16_initial_condition, ekf_variants),
        ``checks``, ``warnings``.
    """
    import pandas as pd

    s = merge_settings(settings)
    nominal = vehicle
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
    design = design_realistic(nominal, s["Q_lqr"], s["R_lqr"])
    root = np.random.SeedSequence(int(s["seed"]))
    n_seeds = max(1, int(s["n_seeds"]))
    seeds = root.spawn(n_seeds)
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
    all_rows = rows + extra

    def fresh(seq):  # the same seed for both tests, unspent
        return [np.random.SeedSequence(q.entropy, spawn_key=q.spawn_key) for q in seq]

    # the other controller (seed 0, both tests) and the other accelerometer model (test 1, every seed)
    ctrl_main = s["controller"]
    ctrl_other = "lqi" if ctrl_main == "thesis_lqr" else "thesis_lqr"
    acc_main = s["accelerometer"]
    acc_other = "specific_force" if acc_main == "thesis" else "thesis"
    if "specific_force" in (acc_main, acc_other) and not np.any(np.asarray(nominal.drag) != 0):
        warnings.append(f"specific-force accelerometer flown with an ASSUMED rotor drag k_d = "
                        f"{float(s['rotor_drag_Ns_m']):g} N s/m in body x/y (not identified)")
    dlqi = design_lqi(nominal, s["Q_lqr"], s["R_lqr"], s["Qi_lqi"], clamp_us=float(s["lqi_clamp_us"]))
    c_row = {"label": f"controller {ctrl_other}", "variant": main, "w": w_main, "z": s["height"], "seed": seeds[0]}
    a_rows = [{"label": f"accelerometer {acc_other} seed{k}", "variant": main, "w": w_main, "z": s["height"],
               "accel": acc_other, "seed": seeds[k]} for k in range(n_seeds)]
    # one batch: rows 0..M test 1 (+ other controller), M+1..2M+1 test 2 (+ other controller),
    # then test 1 with the other accelerometer; the same seeds
    M = len(all_rows)
    M2 = M + 1
    rows_b = all_rows + [c_row] + all_rows + [c_row] + a_rows
    x0s = [X0_TEST1] * M2 + [X0_TEST2] * M2 + [X0_TEST1] * n_seeds
    names = [ctrl_main] * M + [ctrl_other] + [ctrl_main] * M + [ctrl_other] + [ctrl_main] * n_seeds
    parts = [(np.flatnonzero(np.array(names) == c), make_controller(c, design, dlqi)) for c in (ctrl_main, ctrl_other)]
    dur = max(float(s["duration_s"]), float(s["ic_duration_s"]))
    sim, est = run_loops([flown] * len(rows_b), design, x0s, dur, fresh([r["seed"] for r in rows_b]), rows_b, s,
                         design_vehicle=nominal, full_rows=True, controller=RowSplitController(parts))
    sim1 = _Part(sim, est, slice(0, M), s["duration_s"])
    sim2 = _Part(sim, est, slice(M2, M2 + M), s["ic_duration_s"])
    simc1 = _Part(sim, est, slice(M, M + 1), s["duration_s"])
    simc2 = _Part(sim, est, slice(M2 + M, M2 + M + 1), s["ic_duration_s"])
    sima = _Part(sim, est, slice(2 * M2, 2 * M2 + n_seeds), s["duration_s"])
    est1, est2 = sim1.est, sim2.est
    hm = hover_metrics(sim1.t, sim1.x, est1, s["stats_from_s"])
    im = ic_metrics(sim2.t, sim2.x, s["settle_band"], s["settle_hold_s"])
    head = range(n_seeds)
    keys = [f"{a}_{q}" for a in ("phi", "theta") for q in ("mse_deg2", "std_deg", "mean_deg", "max_err_deg",
                                                           "est_err_std_deg", "est_err_mean_deg")]
    keys += ["z_mean_m", "z_std_m", "z_max_err_m"]
    spread = {k: spread_stats([hm[i][k] for i in head]) for k in keys}
    ic_spread = {n: {q: spread_stats([im[i].get(n, {}).get(q) for i in head]) for q in ("rise_s", "settle_s")}
                 for n in ("Z", "phi", "theta")}
    n_settled = {n: int(sum(im[i].get(n, {}).get("settle_s") is not None for i in head)) for n in ("Z", "phi", "theta")}
    diverged = any(hm[i]["diverged"] or im[i]["diverged"] for i in head)
    R = {k: spread[k]["mean"] for k in keys}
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
    ic["settle_band"] = s["settle_band"]
    R["ic_test"] = ic
    R["controller"] = ctrl_main
    # the other controller on seed 0 (same noise as row 0)
    hc = hover_metrics(simc1.t, simc1.x, simc1.est, s["stats_from_s"])[0]
    ic_c = ic_metrics(simc2.t, simc2.x, s["settle_band"], s["settle_hold_s"])[0]
    R["other_controller"] = {
        "controller": ctrl_other, "seed": 0,
        **{k: hc[k] for k in keys}, "diverged": bool(hc["diverged"] or ic_c["diverged"]),
        "ic_test": {n: ic_c.get(n) for n in ("Z", "phi", "theta")}, "z_final_m": ic_c["z_final_m"],
        "same_noise_as": "seed0 " + main}
    R["lqi_design"] = {"Q": dlqi["Q"], "Qi": dlqi["Qi"], "R": dlqi["R"], "Ts_s": dlqi["Ts"],
                       "clamp_us": dlqi["clamp_us"], "xi_max": dlqi["xi_max"].tolist(), "Kx": dlqi["Kx"].tolist(),
                       "Ki": dlqi["Ki"].tolist(),
                       "poles_discrete": [[float(z.real), float(z.imag)] for z in dlqi["poles_discrete"]],
                       "poles_implemented": [[float(z.real), float(z.imag)] for z in dlqi["poles_implemented"]],
                       "max_abs_pole_implemented": float(np.abs(dlqi["poles_implemented"]).max()),
                       "integrals": "Z - Z_ref [m s], phi [rad s], theta [rad s]"}
    # accelerometer models on test 1: every seed with each model
    ha = hover_metrics(sima.t, sima.x, sima.est, s["stats_from_s"])
    acc_keys = ("phi_std_deg", "theta_std_deg", "phi_max_err_deg", "theta_max_err_deg", "phi_est_err_std_deg",
                "theta_est_err_std_deg")

    def acc_stats(ms):
        out = {k: spread_stats([m[k] for m in ms])["mean"] for k in acc_keys}
        out["spread"] = {k: spread_stats([m[k] for m in ms]) for k in acc_keys}
        out["diverged"] = bool(any(m["diverged"] for m in ms))
        out["n_seeds"] = len(ms)
        return out

    label = {"thesis": "thesis_gravity", "specific_force": "specific_force"}
    am = {label[acc_main]: acc_stats([hm[i] for i in head]), label[acc_other]: acc_stats(ha)}
    am["rotor_drag_Ns_m"] = float(s["rotor_drag_Ns_m"])
    am["rotor_drag_assumed"] = not bool(np.any(np.asarray(nominal.drag) != 0))
    am["note"] = ("thesis_gravity: eq. 2.100, the accelerometer reads gravity (no CG acceleration), no drag; "
                  "specific_force: it reads minus the specific force at r_s, the plant has the rotor drag -k_d (U, V) "
                  "in body x/y (without it the x/y channels carry no tilt information at all); same seeds")
    R["accelerometer_models"] = am
    # variants and the other loops (same noise realisation as seed 0)
    comp = {}
    for j, r in enumerate(all_rows):
        if j >= n_seeds or j == 0:
            m = {k: hm[j][k] for k in keys}
            m["diverged"] = bool(hm[j]["diverged"] or im[j]["diverged"])
            m["ic_test"] = {n: im[j].get(n) for n in ("Z", "phi", "theta")}
            comp["seed0 " + main if j == 0 else r["label"]] = m
    R["loops_same_noise"] = comp
    if s["compare_variants"]:
        lit = next((j for j, r in enumerate(all_rows) if r["label"] == "thesis_literal"), None)
        con = 0 if main == "consistent" else next(
            (j for j, r in enumerate(all_rows) if r["label"] == "consistent"), None)
        if lit is not None and con is not None:
            d = {}
            for name in ("phi", "theta"):
                diff = np.degrees(est1[name][lit] - est1[name][con])
                d[f"max_abs_diff_{name}_est_deg"] = float(np.nanmax(np.abs(diff)))
            R["literal_vs_consistent"] = {
                **d, "why": "the gyro rows of Y are reproduced exactly by D u (zero innovation) and C has zero "
                            "gyro rows: the gyro entries of R_k, (deg/s)^2/Hz in eq. 4.27, never reach the gain; "
                            "only applying eq. 4.18 (R_d = R_k/T, Q_d = Q_k T) or not matters ('per_step')"}
    R["tuning"] = {v: attitude_tuning(nominal, v, Qk=s["Qk"], noise=s["noise"]).as_dict() for v in VARIANTS}
    R["design"] = {"Q": design["Q"], "R": design["R"], "Ts_s": design["Ts"], "K": design["K"].tolist(),
                   "u0_us": design["u0"].tolist(),
                   "poles_discrete": [[float(z.real), float(z.imag)] for z in design["poles_discrete"]],
                   "poles_continuous": [[float(z.real), float(z.imag)] for z in design["poles_continuous"]],
                   "max_abs_pole_discrete": float(np.abs(design["poles_discrete"]).max()),
                   "max_real_pole_continuous": float(np.real(design["poles_continuous"]).max())}
    R["settings"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in s.items()}
    R["perturb"] = perturb
    R["notes"] = list(nominal.notes)
    if s["compare_height"]:
        jb = next((j for j, r in enumerate(all_rows) if r["label"] == "W from barometer"), None)
        if jb is not None:
            wb = est1["W"][jb]
            R["w_from_baro"] = {"diverged": bool(hm[jb]["diverged"]),
                                "W_hat_std_m_s": finite_or_none(np.nanstd(wb[: max(2, min(25, wb.size))])),
                                "phi_max_err_deg": hm[jb]["phi_max_err_deg"],
                                "z_max_err_m": hm[jb]["z_max_err_m"],
                                "why": "the barometric height noise (sigma = sqrt(Pow_alt f_s)) through "
                                       "s/(0.005 s + 1) at 50 Hz gives W noise of tens of m/s"}
        jh = next((j for j, r in enumerate(all_rows) if r["label"] == "Z, W from HeightKF"), None)
        if jh is not None:
            R["height_estimator"] = {**{k: hm[jh][k] for k in keys},
                                     "diverged": bool(hm[jh]["diverged"] or im[jh]["diverged"]),
                                     "ic_test": {n: im[jh].get(n) for n in ("Z", "phi", "theta")},
                                     "z_est_err_std_m": finite_or_none(np.std(est1["Z"][jh] - sim1.x[jh, :, 8])),
                                     "w_est_err_std_m_s": finite_or_none(np.std(est1["W"][jh] - sim1.x[jh, :, 2]))}
    # checks vs Tables 4.5 and 4.6
    why5 = ("statistical: one noise realisation in the thesis, several here; the thesis's Simulink model differs "
            "in details it does not print (P0 of the EKF, integration, gyro bias)")
    checks = []
    for a in ("phi", "theta"):
        for q, unit in (("mse_deg2", "deg^2"), ("std_deg", "deg"), ("mean_deg", "deg"), ("max_err_deg", "deg")):
            label = "max error (4.3.2 text)" if q == "max_err_deg" else f"Table 4.5 {q.split('_')[0]}"
            why = why5
            if q == "mean_deg":
                why = ("the mean is a small bias set by the quantiser/trim rounding and the gyro-bias walk; "
                       "its sign and size are not reproducible") + "; " + why5
            if q == "max_err_deg":
                why = (f"an extreme value: grows with the record length "
                       f"({s['duration_s'] - s['stats_from_s']:g} s used); " + why5)
            checks.append(stat_check(f"{label} {a} (test 1, realistic loop)", spread[f"{a}_{q}"],
                                      TABLE_4_5[a][q], unit, why))
    why6 = ("rise time set by the EKF's convergence from the trim estimate (phi_hat = theta_hat = 0 while the "
            "vehicle starts at 0.2 rad): the accelerometer gain K ~ sqrt(Q_d / R_d) makes it seconds long")
    for n in ("Z", "phi", "theta"):
        checks.append(stat_check(f"Table 4.6 {n} rise time (test 2)", ic_spread[n]["rise_s"],
                                  TABLE_4_6[n]["rise_s"], "s", why6 if n != "Z" else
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
    tr = attitude_tuning(nominal, "thesis_literal", Qk=s["Qk"], noise=s["noise"])
    ok_rk = all(abs(a - b) <= 0.5 * 10 ** -4 + 1e-12 for a, b in zip(tr.Rk, THESIS_RK_ROUNDED))
    checks.append(check("eq. 4.27 R_k from the params' motors-on powers", [round(float(v), 4) for v in tr.Rk],
                         list(THESIS_RK_ROUNDED), "(m/s^2)^2/Hz, (deg/s)^2/Hz", "matches" if ok_rk else "differs",
                         "eq. 4.27 = motors-on powers [ax, ay] in (m/s^2)^2/Hz and [gx, gy] in (deg/s)^2/Hz "
                         "(thesis erratum E8 (docs/thesis_errata.md): mixed units); "
                         + ("the thesis's powers reproduce the printed numbers" if ok_rk else
                            "this params.yaml's identified powers differ from the thesis's Tables 3.13-3.14")))
    if "literal_vs_consistent" in R:
        d = R["literal_vs_consistent"]
        mx = max(d["max_abs_diff_phi_est_deg"], d["max_abs_diff_theta_est_deg"])
        checks.append(check("EKF: literal eq. 4.27 units vs consistent SI (max |estimate difference|)",
                             mx, None, "deg", "info", "not in the thesis (expected 0); " + d["why"]))
    if "per_step" in comp and main != "per_step":
        p = comp["per_step"]
        c0 = comp["seed0 " + main]
        rise_p = (p["ic_test"].get("phi") or {}).get("rise_s")
        rise_c = (c0["ic_test"].get("phi") or {}).get("rise_s")
        checks.append(check("EKF without eq. 4.18 (Q_k, R_k used per step): phi rise time (test 2)", rise_p,
                             TABLE_4_6["phi"]["rise_s"], "s", "info",
                             f"trusting the accelerometers 1/T = 50x too much: estimation error std "
                             f"{p['phi_est_err_std_deg']:.2f} deg (vs {c0['phi_est_err_std_deg']:.2f} deg with eq. "
                             f"4.18) and a phi rise of {rise_p} s (vs {rise_c} s); the true-attitude std hardly "
                             f"changes ({p['phi_std_deg']:.2f} vs {c0['phi_std_deg']:.2f} deg, the loop filters "
                             "it), so Table 4.6's slow rise (4.96 s) is what shows that the thesis applied eq. 4.18"))
    if "w_from_baro" in R:
        wb = R["w_from_baro"]
        checks.append(check("W from the barometer through the high-pass filter (4.2.3)", wb["diverged"], None,
                             "", "differs" if wb["diverged"] else "info",
                             f"{wb['why']}; the loop {'diverges' if wb['diverged'] else 'survives'}: the thesis's "
                             "figures need a noise-free height into the filter (w_input: ideal_z)"))
    # figures and tables
    t1, t2 = sim1.t, sim2.t
    e0 = {k: est1[k][0] for k in ("phi", "theta")}
    figs = {"fig4_15_attitude_estimation": fig_attitude_estimation(
        t1, sim1.x[0], e0, f"Attitude with estimation feedback, test 1 (Figure 4.15): {main} EKF, seed 0\n"
        f"phi std {hm[0]['phi_std_deg']:.2f} deg, theta std {hm[0]['theta_std_deg']:.2f} deg "
        f"(t >= {s['stats_from_s']:g} s; thesis 0.54, 0.40 deg)"),
        "fig4_16_initial_condition": fig_initial_condition(
        t2, sim2.x[0], {k: est2[k][0] for k in ("phi", "theta", "Z")},
        "Estimation feedback from X0 = [0, 0, 0, -2, 0.2, 0.2] (test 2, Figure 4.16)", s["height"])}
    sims_acc = {acc_main: (sim1.x[0], {k: est1[k][0] for k in ("phi", "theta")}),
                acc_other: (sima.x[0], {k: sima.est[k][0] for k in ("phi", "theta")})}
    figs["accelerometer_models"] = fig_accelerometer_models(
        t1, *sims_acc["thesis"], *sims_acc["specific_force"], am, s["stats_from_s"], float(s["rotor_drag_Ns_m"]))
    vj = [0] + [j for j, r in enumerate(all_rows) if r["label"] in VARIANTS]
    if len(vj) > 1:
        figs["ekf_variants"] = fig_ekf_variants(t1, sim1.x[vj], {k: est1[k][vj] for k in ("phi", "theta")},
                                             [all_rows[j]["label"] if j else main for j in vj], s["stats_from_s"])
    tab1 = pd.DataFrame({"t_s": t1, **{f"{n}_true_rad": sim1.x[0, :, j] for n, j in (("phi", 9), ("theta", 10))},
                         "phi_est_rad": est1["phi"][0], "theta_est_rad": est1["theta"][0],
                         "W_est_m_s": est1["W"][0], "W_true_m_s": sim1.x[0, :, 2], "Z_m": sim1.x[0, :, 8]})
    tab2 = pd.DataFrame({"t_s": t2, "Z_m": sim2.x[0, :, 8], "phi_true_rad": sim2.x[0, :, 9],
                         "theta_true_rad": sim2.x[0, :, 10], "phi_est_rad": est2["phi"][0],
                         "theta_est_rad": est2["theta"][0]})
    rows_t = []
    for a in ("phi", "theta"):
        for q in ("mse_deg2", "std_deg", "mean_deg", "max_err_deg"):
            sp = spread[f"{a}_{q}"]
            rows_t.append({"angle": a, "quantity": q, "ours_mean": sp["mean"], "ours_sd": sp["sd"],
                           "ours_min": sp["min"], "ours_max": sp["max"], "thesis": TABLE_4_5[a][q]})
    tables = {"test1_trajectory": tab1, "test2_trajectory": tab2, "table4_5": pd.DataFrame(rows_t),
              "loops": pd.DataFrame([{"loop": k, **{q: v for q, v in m.items() if not isinstance(v, dict)}}
                                     for k, m in comp.items()])}
    return {"results": {"realistic": jsonable(R)}, "tables": tables, "figures": figs, "checks": jsonable(checks),
            "warnings": warnings}
