"""Chapter 4 stage functions of the simulator, called by the runner (``python pipeline.py ...``).

Each takes a :class:`sim.plant.params.Vehicle` (``sim.plant.params.load_params(path)`` reads one) and returns a
plain dict ``{"results": {...JSON-able...}, "tables": {name: DataFrame}, "figures": {name: Figure},
"checks": [{name, ours, thesis, unit, status, reason}]}`` with status 'matches' | 'differs' | 'info'.
Stages do no I/O. The figures are built in :mod:`sim.stages.figures`.
"""
from __future__ import annotations

import numpy as np

from sim.stages import thesis as th
from sim.stages.feasibility import designing, records_design_failure, trim_pwm_range
from sim.control.lqr import (Q6, Q12, LQRError, input_weight, dlqr_zoh, initial_response, lqr, lqr_controllable,
                      lqrd, step_metrics)
from sim.control.linearize import (controllability, kalman_decomposition, linearize, observability,
                        reduce_to_6)
from sim.plant.model import STATE_NAMES, hover_trim
from sim.stages.figures import (StatesFigure, fig_discrete_poles, fig_poles12, fig_quantiser, fig_singular_values,
                         fig_states, fig_step6)
from sim.plant.params import Vehicle
from sim.util import check, jsonable

__all__ = ["linearize_stage", "control_stage", "scenarios_stage", "simulate_scenario"]

TS_DISCRETE = 0.02


def _poles_json(p):
    return [[float(np.real(z)), float(np.imag(z))] for z in p]


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


# =========================================================================== linearize
@records_design_failure("linearize")
def linearize_stage(vehicle: Vehicle, compare_thesis: bool = True) -> dict:
    """Linearisation at hover (Z = -1 m), ranks, Kalman decomposition, checks vs Appendix C.

    Parameters
    ----------
    vehicle : Vehicle
        Parameters (SI, PWM in us).
    compare_thesis : bool
        Add the checks against the thesis's printed numbers (ranks, Kalman decomposition, Appendix C);
        the runner passes bench.yaml ``compare_thesis``.

    Returns
    -------
    dict
        ``results`` (ranks, singular values [-], trim rotor speeds [rad/s] and PWM [us] with the rotors
        outside [dead zone, pwm_max], ...), ``tables`` (A, B, C, D of the 12- and 6-state models; B in
        1/us per state unit), ``figures`` {"singular_values"}, ``checks``; without a hover trim the
        skipped result of :func:`sim.stages.feasibility.records_design_failure`.
    """
    veh = vehicle
    lin = linearize(veh, method="complex-step")
    lin_an = linearize(veh, method="analytic")
    lin_fd = linearize(veh, method="finite-difference")
    lin6 = reduce_to_6(lin)
    rc = controllability(lin.A, lin.B)
    ro = observability(lin.A, lin.C)
    rc_fd = controllability(lin_fd.A, lin_fd.B)
    kd = kalman_decomposition(lin.A, lin.B, lin.C)
    trim = hover_trim(veh)
    tables = {}
    tables.update(lin.frames("12"))
    tables.update(lin6.frames("6"))
    results = {
        "controllability_rank": rc.rank, "observability_rank": ro.rank,
        "controllability": rc.as_dict(), "observability": ro.as_dict(),
        "controllability_finite_difference": rc_fd.as_dict(),
        "rank_tolerance_rule": "max(shape) * eps * sigma_max (numpy matrix_rank default)",
        "kalman_decomposition": dict(kd.dims),
        "uncontrollable_directions": kd.uncontrollable_text,
        "unobservable_directions": kd.unobservable_text,
        "jacobian_method": "complex-step (h = 1e-20)",
        "max_abs_diff_complex_step_vs_analytic": float(max(
            np.abs(getattr(lin, M) - getattr(lin_an, M)).max() for M in "ABCD")),
        "trim": {"omega_rad_s": trim.omega.tolist(), "pwm_us": trim.pwm.tolist(), "Z_m": -1.0,
                 **trim_pwm_range(veh, trim.pwm)},
        "n_inputs": int(lin.B.shape[1]), "input_names": list(lin.input_names),
        "state_names": list(lin.state_names), "output_names": list(lin.output_names),
        "notes": list(veh.notes),
    }
    checks = _rank_checks(rc, ro) if compare_thesis else []
    checks.append(check("rank with a finite-difference B", rc_fd.rank, th.CTRB_RANK if compare_thesis else None,
                        "1", "info", "central differences break the exact dependence of the yaw row: the two "
                        f"smallest singular values become {rc_fd.singular_values[-2:].tolist()} (exact: "
                        f"{rc.singular_values[-2:].tolist()}) against tol {rc_fd.tol:.3g}; a rank decided that "
                        "close to the tolerance is not information (docs/numerics.md): never use them here"))
    if compare_thesis:
        checks += _decomposition_checks(kd)
        checks += _matrix_checks(lin, lin6, veh)
    figures = {"singular_values": fig_singular_values(rc, ro, rc_fd)}
    return {"results": jsonable(results), "tables": tables, "figures": figures, "checks": checks}


def _rank_checks(rc, ro) -> list:
    """Controllability and observability ranks of the 12-state model against 4.1.2."""
    return [check("controllability rank (12 states)", rc.rank, th.CTRB_RANK, "1",
                  "matches" if rc.rank == th.CTRB_RANK else "differs",
                  f"singular values {rc.singular_values[-3:].tolist()}, tol {rc.tol:.3g}"),
            check("observability rank (12 states)", ro.rank, th.OBSV_RANK, "1",
                  "matches" if ro.rank == th.OBSV_RANK else "differs",
                  f"singular values {ro.singular_values[-5:].tolist()}, tol {ro.tol:.3g}")]


def _decomposition_checks(kd) -> list:
    """The Kalman decomposition's dimension and the (un)controllable, (un)observable directions vs 4.1.2."""
    return [check("controllable and observable dimension (Kalman decomposition)", kd.dims["co"],
                  th.CO_DIM, "1", "matches" if kd.dims["co"] == th.CO_DIM else "differs",
                  f"dims {kd.dims}"),
            check("uncontrollable directions", kd.uncontrollable_text, ["psi", "R"], "", "differs",
                  "the thesis names psi and R; the uncontrollable pair is a Jordan block at 0 that "
                  "also mixes phi, theta, P, Q (Mz = K_Q/(K_T l) (Mx - My) for this rotor layout)"),
            check("unobservable directions", kd.unobservable_text, ["X", "Y", "U", "V"], "",
                  "matches" if sorted(kd.unobservable_text) == ["U", "V", "X", "Y"] else "differs")]


def _entry(lin, row, col_1based, kind):
    M = lin.B if kind == "B" else lin.D
    names = lin.state_names if kind == "B" else lin.output_names
    return float(M[names.index(row), col_1based - 1])


def _matrix_checks(lin, lin6, veh):
    checks = []
    lin_t = linearize(veh.replace(K_T=th.K_T_PRINTED, K_Q=th.K_Q_PRINTED))
    lin6_t = reduce_to_6(lin_t)
    for kind, table, L, Lt in (("B", th.B6, lin6, lin6_t), ("D", th.D6, lin6, lin6_t)):
        worst = 0.0
        n_ok = n_ok_t = 0
        for (row, col), s in table.items():
            v, vt = _entry(L, row, col, kind), _entry(Lt, row, col, kind)
            ok, ok_t = th.matches_printed(v, s), th.matches_printed(vt, s)
            n_ok += ok
            n_ok_t += ok_t
            worst = max(worst, abs(v / float(s) - 1))
            checks.append(check(f"Appendix C 6-state {kind}[{row},{col}]", round(v, 7), float(s),
                                 "1/us" if kind == "B" else "m/s^2/us", "matches" if ok else "differs",
                                 "" if ok else f"{abs(v / float(s) - 1) * 100:.3f} % off; with the thesis's "
                                 f"printed K_T = 1.40e-5, K_Q = 4.2e-7 it is {vt:.7f}"
                                 f" ({'matches' if ok_t else 'differs'})"))
        checks.append(check(f"Appendix C 6-state {kind}: entries to printed digits", n_ok, None, "1",
                             "matches" if n_ok == len(table) else "differs",
                             f"{n_ok} of the {len(table)} printed non-zero entries (a count, not a printed "
                             f"number; each entry to its printed digits); largest deviation {worst * 100:.3f} %; with the printed K_T = 1.40e-5 and "
                             f"K_Q = 4.2e-7 (instead of the params' more precise values) {n_ok_t}/{len(table)} "
                             "entries match their printed digits"))
    # 12-state B rows and the yaw-row sign
    for (row, col), s in th.B12.items():
        v = _entry(lin, row, col, "B")
        if row == "R":
            mag_ok = th.matches_printed(abs(v), s.lstrip("-"))
            sign_ok = np.sign(v) == np.sign(float(s))
            status = "matches" if mag_ok and sign_ok else "differs"
            reason = ""
            if mag_ok and not sign_ok:
                reason = ("thesis typo: the printed sign contradicts eq. 2.8 / Mz = -Q1 + Q2 + Q3 - Q4 "
                          "(rotor 1 turns counter-clockwise like rotor 4); magnitude matches")
            elif not mag_ok:
                reason = f"magnitude {abs(v):.5f}"
            checks.append(check(f"Appendix C 12-state B[R,{col}] (yaw row)", round(v, 6), float(s), "1/us",
                                 status, reason))
        else:
            ok = th.matches_printed(v, s)
            vt = _entry(lin_t, row, col, "B")
            if ok:
                reason = ""
            elif th.matches_printed(vt, s):
                reason = (f"{abs(v / float(s) - 1) * 100:.2f} % off; with the printed K_T = 1.40e-5, K_Q = 4.2e-7 "
                          f"it is {vt:.6f} (matches)")
            else:
                s6 = th.B6.get((row, col))
                reason = (f"printed {s} disagrees with the model ({v:.6f}; {vt:.6f} with the printed K_T)"
                          + (f" and with the 6-state B of the same appendix ({s6})" if s6 else ""))
            checks.append(check(f"Appendix C 12-state B[{row},{col}]", round(v, 6), float(s), "1/us",
                                 "matches" if ok else "differs", reason))
    for (row, col), s in th.D12.items():
        v = _entry(lin, row, col, "D")
        ok = th.matches_printed(v, s)
        checks.append(check(f"Appendix C 12-state D[{row},{col}]", round(v, 6), float(s), "m/s^2/us",
                             "matches" if ok else "differs"))
    # printed 12 x 13 A and 11 x 13 C
    Ap = np.zeros(th.A12_PRINTED_SHAPE)
    for (i, j), val in th.A12_PRINTED_NONZERO.items():
        Ap[i - 1, j - 1] = val
    A_wo = np.delete(Ap, 10, axis=1)  # drop printed column 11 (zeros)
    same = np.allclose(A_wo, lin.A)
    checks.append(check("Appendix C 12-state A shape", list(lin.A.shape), list(th.A12_PRINTED_SHAPE), "",
                         "differs", "printed 12 x 13 (thesis error); deleting the printed all-zero column 11 "
                         f"gives {'exactly' if same else 'NOT'} our A (-g at (U, theta), g at (V, phi), "
                         "identity blocks)"))
    Cp = np.zeros(th.C12_PRINTED_SHAPE)
    for (i, j), val in th.C12_PRINTED_NONZERO.items():
        Cp[i - 1, j - 1] = val
    checks.append(check("Appendix C 12-state C shape", [11, 12], list(th.C12_PRINTED_SHAPE), "", "differs",
                         "ours: ay = g phi, Ny = -psi, Nz = theta; printed 11 x 13 with inconsistent column shifts (ax -9.81 and Ny -1 one column to "
                         "the right, Nz +1 not) and an empty ay row (our ay = +9.81 phi, as in the 6-state C); "
                         "the gyro, Z and W rows agree"))
    C6 = lin6.C
    ok6 = (np.isclose(C6[0, 5], -veh.gravity) and np.isclose(C6[1, 4], veh.gravity)
           and np.allclose(C6[2:, :], [[0, 1, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0],
                                       [1, 0, 0, 0, 0, 0]]))
    checks.append(check("Appendix C 6-state A and C", "A: Z'=W, phi'=P, theta'=Q; C as printed",
                         None, "", "matches" if ok6 and np.allclose(lin6.A[3:, :3], np.eye(3))
                         else "differs", "compared entry by entry with the printed matrices (exact: they "
                         "hold only 0, 1 and g); C rows ordered [ax, ay, gx, gy, Z, W] as printed"))
    return checks


# =========================================================================== control
class _Designs:
    """The control stage's models and LQR designs.

    Attributes
    ----------
    lin, lin6 : Linearization
        12- and 6-state models at hover.
    r12, r6 : LQRResult
        12-state LQR on the controllable subspace (Q12, R12) and 6-state LQR (Q6, R6).
    d1, d2 : LQRResult
        Discrete 6-state LQR at :data:`TS_DISCRETE`: ``lqrd`` (continuous cost) and ``dlqr`` on the ZOH model.
    """

    def __init__(self, veh: Vehicle):
        self.lin = linearize(veh)
        self.lin6 = reduce_to_6(self.lin)
        A, B, A6, B6 = self.lin.A, self.lin.B, self.lin6.A, self.lin6.B
        R = input_weight(B.shape[1])                       # R12 = R6 = 0.01 I, one entry per rotor
        with designing("12-state LQR on the controllable subspace (weights Q12, R12)"):
            self.r12 = lqr_controllable(A, B, Q12, R)
        with designing("6-state LQR (weights Q6, R6)"):
            self.r6 = lqr(A6, B6, Q6, R)
        with designing(f"discrete 6-state LQR (lqrd, Ts = {TS_DISCRETE:g} s)"):
            self.d1 = lqrd(A6, B6, Q6, R, TS_DISCRETE)
        with designing(f"discrete 6-state LQR (dlqr on the ZOH model, Ts = {TS_DISCRETE:g} s)"):
            self.d2 = dlqr_zoh(A6, B6, Q6, R, TS_DISCRETE)


def _plain_care_check(lin) -> dict:
    """What a plain CARE (ours, and the solver python-control's ``lqr`` calls without slycot:
    ``scipy.linalg.solve_continuous_are``) does with the 12-state problem (information).  scipy's
    solver is called directly: importing python-control for this row cost ~0.7 s of every cold run."""
    from scipy.linalg import solve_continuous_are

    R12 = input_weight(lin.B.shape[1])
    try:
        lqr(lin.A, lin.B, Q12, R12)
        plain = "accepted"
    except LQRError as exc:
        plain = str(exc)
    try:  # what a plain call does (raises or returns a wrong solution depending on rounding)
        S_raw = solve_continuous_are(lin.A, lin.B, Q12, R12)
        res_raw = float(np.abs(lin.A.T @ S_raw + S_raw @ lin.A
                               - S_raw @ lin.B @ np.linalg.solve(R12, lin.B.T @ S_raw) + Q12).max())
        raw = f"scipy.linalg.solve_continuous_are returned silently with CARE residual {res_raw:.3g}"
    except Exception as exc:  # noqa: BLE001 - report whatever the backend raises
        raw = f"scipy.linalg.solve_continuous_are raised {type(exc).__name__}: {exc}"
    return check("plain CARE on the 12-state problem", plain, None, "", "info",
                 f"{raw} (python-control's lqr solves with it when slycot is not installed); "
                 "the LQR is solved on the controllable subspace instead")


def _table_4_1_checks(r12) -> list:
    """The 12-state closed-loop poles [rad/s] against Table 4.1, each to its printed digits."""
    checks = []
    printed = th.complex_list(th.TABLE_4_1_READ)
    ours = r12.poles.copy()
    used = np.zeros(len(ours), bool)
    for (rs, is_), (_, is_printed), p in zip(th.TABLE_4_1_READ, th.TABLE_4_1, printed):
        d = np.abs(ours - p) + used * 1e9
        j = int(np.argmin(d))
        used[j] = True
        z = ours[j]
        if abs(p) < 1e-6:
            ok = abs(z) < 1e-6
            tol_txt = "numerically zero"
        else:
            ok = th.matches_printed(z.real, rs) and th.matches_printed(z.imag, is_)
            tol_txt = ""
        reason = tol_txt
        if is_ in ("0.942", "-0.942"):
            reason = ("printed '9.42j', read as 0.942j (thesis erratum E19 (docs/thesis_errata.md)); compared "
                      "with 0.942 to its printed digits")
        elif not tol_txt:
            reason = "to the printed digits"
        checks.append(check(f"Table 4.1 pole {rs}{'+' if not is_.startswith('-') else ''}{is_}j",
                            [round(z.real, 4), round(z.imag, 4)], [float(rs), float(is_printed)], "rad/s",
                            "matches" if ok else "differs", reason))
    return checks


def _table_4_3_check(r6) -> dict:
    """The 6-state continuous poles' real parts [rad/s] against Table 4.3 (3 significant digits)."""
    re6 = np.sort(r6.poles.real)
    pr = np.sort([float(s) for s in th.TABLE_4_3_REAL])
    # printed with 2 decimals after rounding to 3 significant digits: the coarser precision counts
    ok43 = all(abs(a - b) <= max(th.half_unit_sig(b, 3), 0.005) * 1.0001 for a, b in zip(re6, pr))
    return check("Table 4.3 poles (real parts, printed digits)", [round(x, 3) for x in re6],
                 pr.tolist(), "rad/s", "matches" if ok43 else "differs",
                 "Table 4.3 prints 3 significant digits (2 decimals) and no imaginary parts; "
                 "it is titled 'Discrete' but lists the continuous poles")


def _poles6_check(r6) -> dict:
    """The 6-state continuous poles [rad/s] against a 4-digit design reference (not printed)."""
    design_ref = [-15.82, -11.03, -1.598, -1.589, complex(-0.801, 0.617), complex(-0.801, -0.617)]
    close = len(design_ref) == len(r6.poles) and all(
        np.min(np.abs(r6.poles - z)) <= 0.5 * 10.0 ** (np.floor(np.log10(abs(z))) - 3) * 1.0001 for z in design_ref)
    return check("6-state continuous poles", _poles_json(r6.poles), None, "rad/s", "info",
                 "not printed (Table 4.3 has 3 significant digits, no imaginary parts); design reference "
                 "-15.82, -11.03, -1.598, -1.589, -0.801 +/- 0.617j (4 digits, not from the thesis): "
                 + ("reproduced to 4 digits" if close else "NOT reproduced to 4 digits"))


def _discrete_checks(d1, d2, r6) -> tuple[list, float, float]:
    """Discrete poles inside the unit circle and the lqrd/dlqr gain difference [1] (and vs continuous)."""
    gain_diff = float(np.linalg.norm(d1.K - d2.K) / np.linalg.norm(d1.K))
    gain_diff_c = float(np.linalg.norm(d1.K - r6.K) / np.linalg.norm(r6.K))
    checks = [check("discrete poles inside the unit circle (Figure 4.13)",
                    float(np.abs(d1.poles).max()), None, "1",
                    "matches" if np.abs(d1.poles).max() < 1 and np.abs(d2.poles).max() < 1 else "differs",
                    f"the thesis states that all discrete poles lie within the unit circle (no number "
                    f"printed); criterion max |z| < 1 (stability); lqrd max |z| = "
                    f"{np.abs(d1.poles).max():.4f}, dlqr max |z| = {np.abs(d2.poles).max():.4f}"),
              check("lqrd vs dlqr gain (relative Frobenius difference)", gain_diff, None, "1", "info",
                    f"not in the thesis (a consistency check of the two discretisations, expected < 0.01: "
                    f"{'yes' if gain_diff < 0.01 else 'NO'}); both differ from the continuous gain by "
                    f"{gain_diff_c * 100:.1f} %: never compare a "
                    "discrete gain with a continuous one")]
    return checks, gain_diff, gain_diff_c


#: deviation from X_ref = [0, 0, 0, -1, 0, 0] of the step test (X0 = [0, 0, 0, -2, 0.2, 0.2])
_STEP_X0 = np.array([0, 0, 0, -1.0, 0.2, 0.2])


def _step_response(lin6, r6):
    """Linear 6-state closed loop from :data:`_STEP_X0`: time [s], states, rise/settle [s], overshoot [%]."""
    t = np.linspace(0.0, 12.0, 12001)
    xs = initial_response(lin6.A, lin6.B, r6.K, _STEP_X0, t)
    step = {}
    for name, i in (("Z", 3), ("phi", 4), ("theta", 5)):
        m = step_metrics(t, xs[:, i], y_final=0.0)
        step[name] = {"rise_s": _num(m["rise_s"]), "settle_s": _num(m["settle_s"]),
                      "overshoot_pct": _num(m["overshoot_pct"])}
    return t, xs, step


def _table_4_2_checks(step: dict) -> list:
    """Rise (0-90 %) and settling (2 %) times [s] of the linear closed loop against Table 4.2 (3 %)."""
    checks = []
    for name in ("Z", "phi", "theta"):
        rise_t, settle_t = th.TABLE_4_2[name]
        for key, ref in (("rise_s", rise_t), ("settle_s", settle_t)):
            v = step[name][key]
            rel = abs(v / ref - 1)
            if name == "Z":
                status, reason = ("differs", "the Z row cannot be obtained from the stated weights Q = diag(50, "
                                  "100, 100, 100, 250, 250), R = 0.01 I: the linear closed loop gives "
                                  f"{step['Z']['rise_s']:.2f} s / {step['Z']['settle_s']:.2f} s")
            else:
                status = "matches" if rel <= 0.03 else "differs"
                reason = f"{rel * 100:.1f} % (criterion 3 %)"
            checks.append(check(f"Table 4.2 {name} {'rise (0-90 %)' if key == 'rise_s' else 'settling (2 %)'}",
                                round(v, 3), ref, "s", status, reason))
    return checks


def _control_results(d: _Designs, step: dict, gain_diff: float, gain_diff_c: float) -> dict:
    """The control stage's results: poles [rad/s] / [-] as [re, im], gains [us per state unit], step [s]."""
    r12, r6, d1, d2 = d.r12, d.r6, d.d1, d.d2
    return {
        "lqr12": {"poles": _poles_json(r12.poles), "method": r12.info["method"], "rank": r12.info["rank"],
                  "care_residual": r12.info["care_residual"],
                  "poles_uncontrollable": _poles_json(r12.info["poles_uncontrollable"]),
                  "K": r12.K.tolist()},
        "lqr6": {"poles": _poles_json(r6.poles), "K": r6.K.tolist(), "care_residual": r6.info["care_residual"]},
        "lqr6_discrete": {"Ts_s": TS_DISCRETE,
                          "lqrd": {"poles": _poles_json(d1.poles), "K": d1.K.tolist(),
                                   "max_abs_pole": float(np.abs(d1.poles).max())},
                          "dlqr": {"poles": _poles_json(d2.poles), "K": d2.K.tolist(),
                                   "max_abs_pole": float(np.abs(d2.poles).max())},
                          "gain_diff_rel": gain_diff, "gain_diff_vs_continuous_rel": gain_diff_c},
        "step": step,
        "step_definition": {"x0_deviation": _STEP_X0.tolist(), "states": ["W", "P", "Q", "Z", "phi", "theta"],
                            "rise": "0 -> 90 % of the change", "settle": "within 2 % of the change",
                            "model": "linear 6-state closed loop (A - B K)"},
        "weights": {"Q12": np.diag(Q12).tolist(), "R12": np.diag(input_weight(d.lin.B.shape[1])).tolist(),
                    "Q6": np.diag(Q6).tolist(), "R6": np.diag(input_weight(d.lin6.B.shape[1])).tolist()},
    }


def _gain_tables(d: _Designs) -> dict:
    """The four gains [us per state unit] as DataFrames (rows PWM1..4, columns the states)."""
    import pandas as pd

    inputs, s6 = list(d.lin.input_names), list(d.lin6.state_names)
    return {"K12": pd.DataFrame(d.r12.K, index=inputs, columns=list(STATE_NAMES)),
            "K6": pd.DataFrame(d.r6.K, index=inputs, columns=s6),
            "K6_lqrd": pd.DataFrame(d.d1.K, index=inputs, columns=s6),
            "K6_dlqr": pd.DataFrame(d.d2.K, index=inputs, columns=s6)}


@records_design_failure("control")
def control_stage(vehicle: Vehicle, compare_thesis: bool = True) -> dict:
    """12- and 6-state LQR, discrete variants, step metrics; checks vs Tables 4.1-4.3.

    Parameters
    ----------
    vehicle : Vehicle
        Parameters (SI, PWM in us).
    compare_thesis : bool
        Add the checks against Tables 4.1-4.3 (and Table 4.1's poles to Figure 4.5); the runner passes
        bench.yaml ``compare_thesis``.

    Returns
    -------
    dict
        ``results`` (poles [rad/s] continuous, [-] discrete as [re, im]; gains K [us per state unit];
        step rise/settle times [s]), ``tables`` (gains), ``figures``, ``checks``; when a trim or an LQR
        cannot be designed the skipped result of :func:`sim.stages.feasibility.records_design_failure`.
    """
    d = _Designs(vehicle)
    checks = [_plain_care_check(d.lin)]
    if compare_thesis:
        checks += _table_4_1_checks(d.r12)
        checks.append(_table_4_3_check(d.r6))
    checks.append(_poles6_check(d.r6))
    disc, gain_diff, gain_diff_c = _discrete_checks(d.d1, d.d2, d.r6)
    checks += disc
    t, xs, step = _step_response(d.lin6, d.r6)
    if compare_thesis:
        checks += _table_4_2_checks(step)
    results = _control_results(d, step, gain_diff, gain_diff_c)
    printed = th.complex_list(th.TABLE_4_1_READ) if compare_thesis else None
    figures = {"fig4_5_poles12": fig_poles12(d.r12.poles, printed),
               "fig4_13_discrete_poles": fig_discrete_poles(d.d1.poles, d.d2.poles),
               "step6_linear": fig_step6(t, xs, step)}
    return {"results": jsonable(results), "tables": _gain_tables(d), "figures": figures, "checks": checks}


# =========================================================================== scenarios


def _order_check(name, ours, thesis_v, unit):
    """Table 4.4 entry: 'info' with the ratio in the reason (an order of magnitude is no tolerance)."""
    if thesis_v == 0 or ours == 0:
        return check(name, ours, thesis_v, unit, "info", "thesis value printed as 0 at its precision")
    ratio = abs(ours) / abs(thesis_v)
    return check(name, ours, thesis_v, unit, "info",
                  f"statistical quantity (depends on the trim-PWM rounding and the noise realisation; no "
                  f"uncertainty is printed, so there is no tolerance to match within): ratio to the thesis "
                  f"{ratio:.2g}, {'within' if 0.1 <= ratio <= 10 else 'outside'} a factor 10")


@records_design_failure("scenarios")
def scenarios_stage(vehicle: Vehicle, seed: int = 0, names=None, compare_thesis: bool = True) -> dict:
    """Run the standard scenarios; metrics, Table 4.4-like statistics, figures and checks.

    Parameters
    ----------
    vehicle : Vehicle
        Parameters (SI, PWM in us).
    seed : int
        Root seed of the sensor noise.
    names : sequence of str, optional
        Scenarios to run (default ``sim.analysis.scenarios.STANDARD``).
    compare_thesis : bool
        Add the checks against the thesis's printed numbers (4.3.1, Tables 4.2 and 4.4, Figure 4.10) and
        the ``table4_4`` table; the runner passes bench.yaml ``compare_thesis``.

    Returns
    -------
    dict
        ``results`` {name: metrics (attitude in deg, positions in m, times in s), "_meta": ...},
        ``tables`` {"table4_4"}, ``figures``, ``checks``.
    """
    from sim.analysis.scenarios import STANDARD, run_scenarios

    veh = vehicle
    names = list(STANDARD if names is None else names)
    runs = run_scenarios(names, veh, seed=seed, measure=False)   # the stage keeps no sensor readings
    results = {n: r.metrics for n, r in runs.items()}
    results["_meta"] = {n: r.meta for n, r in runs.items()}
    sf = StatesFigure(vehicle.rotor_ids)      # one figure redrawn per run, saved as PNG bytes at once
    figures = {f"{n}": sf.png(r, f"{n} (thesis Figure {r.meta.get('figure', '-')}): "
                                 f"{r.meta.get('description', '')}") for n, r in runs.items()}
    checks = _ic_check(runs) if compare_thesis else []
    checks += _qualitative_checks(runs)
    if "hover6" in runs and "hover6_noquant" in runs:
        if compare_thesis:
            checks.append(_quantiser_check(runs["hover6"].metrics, runs["hover6_noquant"].metrics))
        figures["fig4_10_quantiser"] = fig_quantiser(runs["hover6"], runs["hover6_noquant"])
    if compare_thesis:
        checks += _table_4_4_checks(runs)
    checks += _stabilised_checks(runs, compare_thesis)
    if compare_thesis:
        checks += _perturbed_step_checks(runs)
    tables = _table_4_4(runs) if compare_thesis else {}
    return {"results": jsonable(results), "tables": tables, "figures": figures, "checks": checks}


def _ic_check(runs) -> list:
    """4.3.1's third initial condition (printed with 7 entries) beside the one simulated."""
    if not any(n.endswith("_ic") for n in runs):
        return []
    return [check("4.3.1 third test initial condition", [0, 0, 0, -2, 0.2, 0.2],
                  [0, 0, 0, -1, 0, 2, 0.2], "", "differs",
                  "printed with 7 entries in 4.3.1; the later text (and Figures 4.8, 4.12) use "
                  "X0 = [W, P, Q, Z, phi, theta] = [0, 0, 0, -2, 0.2, 0.2], which is what is simulated")]


def _qualitative_checks(runs) -> list:
    """The thesis's statements without a number: the open loop diverges, psi does not follow."""
    checks = []
    if "open_loop" in runs:
        m = runs["open_loop"].metrics
        checks.append(check("open loop diverges from hover (Figure 4.1)", m["diverges"], None, "",
                            "matches" if m["diverges"] else "differs",
                            f"the thesis states (4.1, no number) that 'the quadrotor diverges quickly from the "
                            f"hovering state'; position error {m['position_error_final_m']:.2f} m, max attitude "
                            f"{m['max_attitude_deg']:.1f} deg after {runs['open_loop'].meta['duration_s']} s"))
    if "lqr12_steps" in runs:
        f = runs["lqr12_steps"].metrics["follows"]
        ok = f.get("X") and f.get("Y") and f.get("Z") and not f.get("psi")
        checks.append(check("12-state loop: X, Y, Z follow, psi does not (Figure 4.4)", f,
                            None, "", "matches" if ok else "differs",
                            "the thesis states (4.1.3, no number) that 'X, Y and Z follow the reference, however "
                            "psi does not'; follows = within 10 % of the step before the next one (our reading, "
                            "not printed)"))
    return checks


def _quantiser_check(a: dict, b: dict) -> dict:
    """Figure 4.10: the horizontal drift [m] with the quantiser (``a``) over the drift without it (``b``)."""
    ea = abs(a["attitude"]["phi"]["mean_deg"]) + abs(a["attitude"]["theta"]["mean_deg"])
    eb = abs(b["attitude"]["phi"]["mean_deg"]) + abs(b["attitude"]["theta"]["mean_deg"])
    da, db = a["final"]["horizontal_drift_m"], b["final"]["horizontal_drift_m"]
    ratio = da / db if db > 0 else float("inf")
    return check("without the quantiser the random walk is reduced over ten times (Figure 4.10)",
                 ratio if np.isfinite(ratio) else None, 10, "1",
                 "matches" if ratio > 10 else "differs",
                 f"ratio of the horizontal drift with / without the quantiser ({da:.3g} m / {db:.3g} m); "
                 f"the thesis prints 'reduced over ten times' (a lower bound: matches when > 10); the "
                 f"attitude error, which the thesis says 'almost disappears' (no number), goes from "
                 f"{ea:.3g} to {eb:.3g} deg; with the exact trim PWM and no quantiser the model stays "
                 f"at the equilibrium")


def _table_4_4_checks(runs) -> list:
    """The hover attitude statistics of the continuous and discrete loops against Table 4.4 (ratios)."""
    checks = []
    for key, run_name in (("continuous", "hover6"), ("discrete", "hover6_discrete")):
        if run_name in runs:
            st = runs[run_name].metrics["attitude"]
            for ang in ("phi", "theta"):
                for q, unit in (("mse_deg2", "deg^2"), ("std_deg", "deg"), ("mean_deg", "deg")):
                    checks.append(_order_check(f"Table 4.4 {key} {ang} {q}", st[ang][q],
                                               th.TABLE_4_4[key][ang][q], unit))
    return checks


def _stabilised_checks(runs, compare_thesis: bool) -> list:
    """Final Z [m] of the initial-condition and perturbation runs against the reference Z = -1 m."""
    checks = []
    for n in ("hover6_ic", "hover6_discrete_ic", "hover6_perturbed"):
        if n in runs:
            r = runs[n]
            zf = r.metrics["final"]["z_final_m"]
            ok = abs(zf + 1.0) <= 0.02
            checks.append(check(f"{n}: stabilised at Z = -1 m (Figure {r.meta['figure']})", zf,
                                -1.0 if compare_thesis else None, "m", "matches" if ok else "differs",
                                f"reference Z = -1 m of X_ref = [0, 0, 0, -1, 0, 0] (4.3.1); tolerance 0.02 m = "
                                f"the thesis's 2 % settling band on the 1 m reference; final error "
                                f"{abs(zf + 1.0):.3g} m; step metrics (nonlinear, with quantiser): "
                                f"{r.metrics['step']}"))
    return checks


def _perturbed_step_checks(runs) -> list:
    """Table 4.2's phi/theta rise and settling [s] from the nonlinear perturbation run (3 %)."""
    checks = []
    if "hover6_perturbed" in runs:
        st = runs["hover6_perturbed"].metrics["step"]
        for ang in ("phi", "theta"):
            if ang in st:
                for key, ref in (("rise_s", th.TABLE_4_2[ang][0]), ("settle_s", th.TABLE_4_2[ang][1])):
                    v = st[ang][key]
                    ok = v is not None and np.isfinite(v) and abs(v / ref - 1) <= 0.03
                    checks.append(check(f"Table 4.2 {ang} {key} from the nonlinear perturbation run",
                                        _num(v), ref, "s", "matches" if ok else "differs",
                                        "nonlinear model with quantiser, perturbation of 0.2 rad at t = 2 s"))
    return checks


def _table_4_4(runs) -> dict:
    """``table4_4``: our hover attitude statistics beside Table 4.4's (empty without the hover runs)."""
    import pandas as pd

    rows = []
    for key, run_name in (("continuous", "hover6"), ("discrete", "hover6_discrete")):
        if run_name in runs:
            st = runs[run_name].metrics["attitude"]
            for ang in ("phi", "theta"):
                rows.append({"model": key, "angle": ang, **{f"ours_{q}": st[ang][q] for q in st[ang]},
                             **{f"thesis_{q}": v for q, v in th.TABLE_4_4[key][ang].items()}})
    return {"table4_4": pd.DataFrame(rows)} if rows else {}


def simulate_scenario(vehicle: Vehicle, name: str, duration: float | None = None, seed: int = 0) -> dict:
    """One scenario of ``sim.analysis.scenarios.SCENARIOS``.

    Parameters
    ----------
    vehicle : Vehicle
        Parameters (SI, PWM in us).
    name : str
        Scenario name (KeyError "unknown scenario" otherwise).
    duration : float, optional
        Run length [s] (default the scenario's).
    seed : int
        Seed of the sensor noise.

    Returns
    -------
    dict
        ``results`` {"metrics", "meta"}, ``tables`` {"trajectory", "measurements"} (SI columns),
        ``figures`` {name}, ``checks`` (empty).
    """
    from sim.analysis.scenarios import run_scenario

    veh = vehicle
    r = run_scenario(name, veh, duration=duration, seed=seed)
    fig = fig_states(r, f"{name} (thesis Figure {r.meta.get('figure', '-')}): {r.meta.get('description', '')}")
    return {"results": jsonable({"metrics": r.metrics, "meta": r.meta}),
            "tables": {"trajectory": r.trajectory, "measurements": r.measurements},
            "figures": {name: fig}, "checks": []}
