"""Mass properties (thesis 3.1): moments of inertia from damped free oscillations on a torsion rig.

Method (thesis 3.1.2, eqs. 3.2-3.6): the rig's stiffness k comes from a calibration prism of known
inertia; each free oscillation gives its period T and decay rate gamma = ln(A0/A1)/T, and

    I = k / (omega_d**2 + gamma**2),   omega_d = 2*pi/T.

The vehicle's inertia about an axis is the measured total (vehicle on the rig) minus the rig alone.
By default every total is computed from its A0, A1, T; Table A.1's printed I row is a comparison
(``settings.inertia.total_from: printed`` uses it instead, and params.yaml flags the result derived).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from aliv3_ident.core.errors import InputError, StageError
from aliv3_ident.core.figures import new_figure
from aliv3_ident.core.results import Check, StageInput, StageResult, compare, flag_synthetic, quantity
from aliv3_ident.identify.settings import compare_thesis

if TYPE_CHECKING:  # numpy is imported where it is used, to keep the stage graph light
    import numpy as np

STAGE = "inertia"
AXES = ("x", "y", "z")
THESIS_TABLE_3_1 = {"x": 0.0367, "y": 0.0262, "z": 0.0504}   # kg m^2, printed with 4 decimals


def decay_rate(a0: float, a1: float, period: float) -> float:
    """gamma = ln(A0/A1)/T in 1/s (amplitudes in any common unit, T in s).

    Parameters
    ----------
    a0, a1 : float
        Amplitudes one period apart (any common unit).
    period : float
        Oscillation period T [s].
    """
    return math.log(a0 / a1) / period


def stiffness(i_known: float, period: float, gamma: float) -> float:
    """Rig stiffness k in N m/rad from a body of known inertia ``i_known`` (kg m^2).

    Parameters
    ----------
    i_known : float
        Inertia of the calibration body [kg m^2].
    period : float
        Its oscillation period [s].
    gamma : float
        Its decay rate [1/s].
    """
    return i_known * ((2 * math.pi / period) ** 2 + gamma ** 2)


def inertia(k: float, period: float, gamma: float) -> float:
    """Inertia in kg m^2 of what oscillates on a rig of stiffness ``k`` with period T and decay gamma.

    Parameters
    ----------
    k : float
        Rig stiffness [N m/rad].
    period : float
        Oscillation period T [s].
    gamma : float
        Decay rate [1/s].
    """
    return k / ((2 * math.pi / period) ** 2 + gamma ** 2)


def vehicle_inertias(meas: dict, i_prism: float) -> dict:
    """Vehicle inertias from measurements ``{setup: (A0, A1, T)}`` with setups prism, rig, x, y, z.

    Returns ``{'k': ..., 'total': {setup: I}, 'vehicle': {axis: I}}`` (SI).

    Parameters
    ----------
    meas : dict
        Setup -> (A0, A1, T): amplitudes one period apart (common unit) and period [s].
    i_prism : float
        Inertia of the calibration prism [kg m^2].
    """
    a0, a1, t = meas["prism"]
    k = stiffness(i_prism, t, decay_rate(a0, a1, t))
    total = {s: inertia(k, v[2], decay_rate(*v)) for s, v in meas.items()}
    veh = {ax: total[ax] - total["rig"] for ax in AXES if ax in total}
    return {"k": k, "total": total, "vehicle": veh}


def _shifted(meas: dict, setup: str, j: int, d: float) -> dict:
    """``meas`` with reading ``j`` (A0, A1, T) of ``setup`` moved by ``d`` (for central differences)."""
    out = dict(meas)
    out[setup] = tuple(v + (d if i == j else 0.0) for i, v in enumerate(meas[setup]))
    return out


def propagate(meas: dict, i_prism: float, sd: dict, *, totals: bool = False) -> dict:
    """Standard error of each vehicle inertia by linear propagation of independent reading errors.

    ``sd`` holds the standard deviation of each amplitude (``'A'``, rad) and period (``'T'``, s).
    With ``totals`` the result is ``{'vehicle': {axis: se}, 'total': {setup: se}}`` (the totals'
    errors include the calibration prism's through k).

    Parameters
    ----------
    meas : dict
        Setup -> (A0 [rad], A1 [rad], T [s]), as :func:`vehicle_inertias`.
    i_prism : float
        Inertia of the calibration prism [kg m^2].
    sd : dict
        Reading standard deviations ``{'A': rad, 'T': s}``.
    totals : bool
        Also return the totals' standard errors.
    """
    ref = vehicle_inertias(meas, i_prism)
    base = {("vehicle", ax): v for ax, v in ref["vehicle"].items()}
    base.update({("total", s): v for s, v in ref["total"].items()})
    var = {key: 0.0 for key in base}
    for setup, vals in meas.items():
        for j, s in enumerate((sd["A"], sd["A"], sd["T"])):
            h = max(abs(vals[j]) * 1e-6, 1e-9)
            vu = vehicle_inertias(_shifted(meas, setup, j, h), i_prism)
            vd = vehicle_inertias(_shifted(meas, setup, j, -h), i_prism)
            for key in base:
                var[key] += ((vu[key[0]][key[1]] - vd[key[0]][key[1]]) / (2 * h) * s) ** 2
    se = {"vehicle": {}, "total": {}}
    for (kind, name), v in var.items():
        se[kind][name] = math.sqrt(v)
    return se if totals else se["vehicle"]


def within_stderr(name: str, ours: float, printed: float, se: float, unit: str, what: str) -> Check:
    """A printed number compared with ours: matches when they differ by at most one propagated
    standard error ``se`` (the reading resolution of Table A.1); the basis is in the reason.

    Parameters
    ----------
    name : str
        Check name.
    ours, printed : float
        Our and the thesis's value (in ``unit``).
    se : float
        Propagated standard error (in ``unit``).
    unit : str
        Unit of the values.
    what : str
        Reason text prefixed when they differ.
    """
    d = float(ours) - float(printed)
    ok = abs(d) <= se
    basis = (f"difference {d:+.2e} vs the standard error {se:.2e} {unit} propagated from the reading "
             f"resolution of Table A.1 (matches when |difference| <= 1 standard error)")
    return Check(name=name, ours=float(ours), thesis=float(printed), unit=unit,
                 status="matches" if ok else "differs",
                 reason=(basis if ok else f"{what}; {basis}"))


def fit_damped_oscillation(t: np.ndarray, angle: np.ndarray) -> dict:
    """Fit ``angle = A exp(-gamma t) cos(omega_d t + phi) + c`` (scipy curve_fit).

    Returns period T (s), gamma (1/s), amplitude A (rad), their standard errors and the rms residual.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    angle : numpy.ndarray
        Angle trace [rad].
    """
    import numpy as np
    from scipy.optimize import curve_fit

    t = np.asarray(t, float)
    y = np.asarray(angle, float)
    y0 = y - np.mean(y)
    # initial guess from zero crossings and the envelope
    zc = t[1:][np.diff(np.signbit(y0)) != 0]
    if len(zc) < 3:
        raise StageError("oscillation trace has fewer than 3 zero crossings; cannot fit a period")
    period0 = 2 * np.median(np.diff(zc))
    amp0 = np.max(np.abs(y0[: max(3, len(y0) // 10)]))
    peaks = np.abs(y0)
    n_half = max(1, int(len(t) / 2))
    g0 = max(1e-3, math.log(max(peaks[:n_half].max(), 1e-12) / max(peaks[n_half:].max(), 1e-12)) / max(t[-1] / 2, 1e-9))

    def model(tt, a, g, w, ph, c):
        return a * np.exp(-g * tt) * np.cos(w * tt + ph) + c

    ph0 = 0.0 if y0[0] >= 0 else math.pi
    p0 = [amp0, g0, 2 * math.pi / period0, ph0, float(np.mean(y))]
    popt, pcov = curve_fit(model, t - t[0], y, p0=p0, maxfev=20000)
    a, g, w, ph, c = popt
    perr = np.sqrt(np.diag(pcov))
    resid = y - model(t - t[0], *popt)
    return {"T": 2 * math.pi / abs(w), "T_stderr": 2 * math.pi * perr[2] / w ** 2, "gamma": abs(g),
            "gamma_stderr": perr[1], "A": abs(a), "rms": float(np.sqrt(np.mean(resid ** 2))),
            "omega_d": abs(w), "params": popt.tolist()}


def identify_inertia(inp: StageInput) -> StageResult:
    """Stage: inertia from ``inertia_oscillations`` tables and/or ``inertia_trace`` logs.

    Checks against Table A.1's printed columns and Table 3.1 only when bench.yaml's top-level
    ``compare_thesis`` is true.

    Parameters
    ----------
    inp : StageInput
        The runner's input (tables of those kinds, ``settings.inertia``).
    """
    st = inp.settings
    res = StageResult()
    tables = inp.of_kind("inertia_oscillations")
    traces = inp.of_kind("inertia_trace")
    if not tables and not traces:
        res.skipped = "no inertia_oscillations or inertia_trace log in the campaign"
        return res
    thesis = compare_thesis(inp)
    names = {"prism": st.get("prism_setup", "prism"), "rig": st.get("rig_setup", "structure"),
             "x": st.get("x_setup", "x"), "y": st.get("y_setup", "y"), "z": st.get("z_setup", "z")}
    i_prism = float(st.get("prism_inertia_kg_m2", 0.0051))
    res_a = math.radians(float(st.get("amplitude_resolution_deg", 1.0)))
    res_t = float(st.get("period_resolution_s", 0.01))
    sd = {"A": res_a / math.sqrt(12), "T": res_t / math.sqrt(12)}   # uniform reading error
    meas, printed = _table_measurements(tables, names)
    sd = _trace_measurements(inp, res, traces, names, meas, sd)
    missing = [r for r in ("prism", "rig") if r not in meas]
    if missing:
        raise InputError(f"inertia needs the setups {', '.join(names[m] for m in missing)} "
                         f"(calibration prism and rig alone)", file="bench.yaml", column="settings.inertia")
    out = vehicle_inertias(meas, i_prism)
    se = propagate(meas, i_prism, sd)
    res.results["stiffness_N_m_rad"] = out["k"]
    res.results["total_recomputed_kg_m2"] = out["total"]
    res.results["vehicle_recomputed_kg_m2"] = out["vehicle"]
    res.results["stderr_kg_m2"] = se
    _table_a1_consistency(res, printed, meas, names, thesis)
    use, have_printed = _total_from(st, res, printed, meas)
    se_tot = propagate(meas, i_prism, sd, totals=True)["total"]
    if thesis:
        _printed_total_checks(res, out, printed, se_tot, have_printed, meas, names)
    veh = _vehicle_inertias(res, out, printed, se, meas, use, thesis)
    res.results["vehicle_kg_m2"] = veh
    res.results["total_from"] = use
    res.results["total_stderr_kg_m2"] = se_tot
    res.params = {"vehicle": {"inertia": _inertia_params(veh, se, out, names, use, res_a, res_t)}}
    res.figures["inertia"] = _bar_figure(veh, se, out["vehicle"], thesis)
    import pandas as pd
    res.tables["inertia"] = pd.DataFrame(
        [{"setup": names[r], "A0_rad": m[0], "A1_rad": m[1], "T_s": m[2], "gamma_1_s": decay_rate(*m),
          "I_recomputed_kg_m2": out["total"][r],
          "I_printed_kg_m2": (printed.get(r) or {}).get("I")} for r, m in meas.items()])
    flag_synthetic(res.params, inp.logs)
    return res


def _table_measurements(tables: dict, names: dict):
    """``(meas, printed)`` of the ``inertia_oscillations`` rows: role -> (A0 [rad], A1 [rad], T [s])
    and role -> the row's printed gamma, I, dT1, dT2."""
    import numpy as np

    meas, printed = {}, {}
    for lname, df in tables.items():
        by = {str(r["setup"]): (line, r) for line, r in zip(df.index, df.to_dict("records"))}
        for role, setup in names.items():
            if setup not in by:
                continue
            line, r = by[setup]
            a0, a1, T = r["a0_rad"], r["a1_rad"], r["t_s"]
            for c, v in (("a0_rad", a0), ("a1_rad", a1), ("t_s", T)):
                if not np.isfinite(v) or v <= 0:
                    raise InputError("must be a positive number", file=df.attrs.get("source"), row=int(line),
                                     column=(df.attrs.get("headers") or {}).get(c, c))
            if a1 >= a0:
                raise InputError("A1 must be smaller than A0 for a damped oscillation",
                                 file=df.attrs.get("source"), row=int(line), column="A1")
            meas[role] = (a0, a1, T)
            printed[role] = {"gamma": r.get("gamma_1_s"), "I": r.get("i_kg_m2"),
                             "dT1": r.get("dt1_s"), "dT2": r.get("dt2_s")}
    return meas, printed


def _trace_measurements(inp: StageInput, res: StageResult, traces: dict, names: dict, meas: dict, sd: dict) -> dict:
    """Fit each ``inertia_trace`` log into ``meas`` (equivalent amplitudes); returns the reading
    standard deviations ``{'A': rad, 'T': s}``, T widened to the fits' period stderr."""
    for lname, df in traces.items():
        spec = inp.logs[lname]
        role = next((r for r, s in names.items() if s == str(spec.meta.get("setup"))), None)
        if role is None:
            raise InputError(f"inertia_trace needs 'setup:' in bench.yaml, one of {sorted(names.values())}",
                             file="bench.yaml", column=f"logs.{lname}.setup")
        fit = fit_damped_oscillation(df["time_s"].to_numpy(), df["angle_rad"].to_numpy())
        T, g = fit["T"], fit["gamma"]
        meas[role] = (math.exp(g * T), 1.0, T)   # equivalent amplitudes with ln(A0/A1) = gamma*T
        sd = {"A": sd["A"], "T": max(sd["T"], fit["T_stderr"])}
        res.results.setdefault("trace_fits", {})[role] = {k: v for k, v in fit.items() if k != "params"}
        res.figures[f"trace_{role}"] = _trace_figure(df, fit, role)
    return sd


def _table_a1_consistency(res: StageResult, printed: dict, meas: dict, names: dict, thesis: bool) -> None:
    """Table A.1's own columns: dT1 + dT2 against T (a warning, and a check) and the printed gamma
    against the one from A0, A1, T (a check); the checks only with ``thesis``."""
    import numpy as np

    for role, p in printed.items():
        if p["dT1"] is not None and p["dT2"] is not None and np.isfinite(p["dT1"]) and np.isfinite(p["dT2"]):
            T = meas[role][2]
            if abs(p["dT1"] + p["dT2"] - T) > 0.011:
                msg = (f"setup '{names[role]}': dT1 + dT2 = {p['dT1'] + p['dT2']:.4g} s but T = {T:.4g} s; "
                       f"T as printed is used (it reproduces the published inertias)")
                res.warnings.append(msg)
                if thesis:
                    res.checks.append(Check(f"A.1 {names[role]}: dT1 + dT2 = T", ours=p["dT1"] + p["dT2"], thesis=T,
                                            unit="s", status="differs", reason=msg))
        if thesis and p["gamma"] is not None and np.isfinite(p["gamma"]):
            res.checks.append(compare(f"A.1 gamma ({names[role]})", decay_rate(*meas[role]), p["gamma"], "1/s",
                                      digits=4, reason_if_differs="printed gamma rounded from other amplitudes"))


def _total_from(st: dict, res: StageResult, printed: dict, meas: dict):
    """``settings.inertia.total_from`` (recomputed | printed; printed falls back without an I column).

    Returns
    -------
    tuple
        ``(use, have_printed)``: the choice and, per role, whether the row has a printed I.
    """
    import numpy as np

    # default: totals computed from each row's A0, A1, T; 'printed' takes Table A.1's I row instead
    # (the vehicle inertias are then the printed numbers minus the printed rig: flagged derived)
    use = st.get("total_from", "recomputed")
    if use not in ("printed", "recomputed"):
        raise InputError("must be 'printed' or 'recomputed'", file="bench.yaml", column="settings.inertia.total_from")
    have_printed = {r: printed.get(r, {}).get("I") is not None and np.isfinite(printed[r]["I"]) for r in meas}
    need = ("rig",) + tuple(a for a in AXES if a in meas)
    if use == "printed" and not all(have_printed.get(r) for r in need):
        res.warnings.append("settings.inertia.total_from = printed but the table has no I column; recomputed")
        use = "recomputed"
    return use, have_printed


def _printed_total_checks(res: StageResult, out: dict, printed: dict, se_tot: dict, have_printed: dict, meas: dict,
                          names: dict) -> None:
    """Each printed total I of Table A.1 against the one computed from the same row's A0, A1, T."""
    for role in ("rig",) + AXES:
        if role in meas and have_printed.get(role):
            res.checks.append(within_stderr(f"A.1 I total ({names[role]}) from its own A0, A1, T",
                                            out["total"][role], printed[role]["I"], se_tot[role], "kg*m^2",
                                            "the printed total is not reproduced by its own row "
                                            "(docs/thesis_errata.md E4)"))


def _vehicle_inertias(res: StageResult, out: dict, printed: dict, se: dict, meas: dict, use: str,
                      thesis: bool) -> dict:
    """The vehicle inertia per axis [kg m^2] (computed, or printed totals minus the printed rig), with
    the Table 3.1 checks when ``thesis``."""
    veh = {}
    for ax in AXES:
        if ax not in meas:
            continue
        veh[ax] = printed[ax]["I"] - printed["rig"]["I"] if use == "printed" else out["vehicle"][ax]
        if thesis and ax in THESIS_TABLE_3_1:
            if use == "printed":
                res.checks.append(Check(f"Table 3.1 I{ax}{ax} (printed totals minus printed rig)", ours=veh[ax],
                                        thesis=THESIS_TABLE_3_1[ax], unit="kg*m^2", status="info",
                                        reason="settings.inertia.total_from = printed: the value is Table A.1's "
                                               "printed I row, not a result; flagged derived in params.yaml"))
            res.checks.append(within_stderr(f"Table 3.1 I{ax}{ax} computed from A0, A1, T", out["vehicle"][ax],
                                            THESIS_TABLE_3_1[ax], se[ax], "kg*m^2",
                                            "the printed Table 3.1 value is not reproduced"))
    return veh


def _inertia_params(veh: dict, se: dict, out: dict, names: dict, use: str, res_a: float, res_t: float) -> dict:
    """params.yaml ``vehicle.inertia``: Ixx, Iyy, Izz [kg m^2] with stderr and how they were obtained
    (``res_a`` [rad] and ``res_t`` [s]: the reading resolutions)."""
    inertia_params = {}
    for ax in veh:
        key = "I" + ax * 2
        if use == "printed":
            q = quantity(round(veh[ax], 6), "kg*m^2", stage=STAGE, stderr=round(se[ax], 6),
                         note=f"derived: Table A.1's printed I of setup {names[ax]} minus the printed rig "
                              f"(reproduces Table 3.1's {THESIS_TABLE_3_1.get(ax)}); not computed from the "
                              f"measurements, which give {out['vehicle'][ax]:.5f} (settings.inertia.total_from: "
                              f"printed)")
            q["derived"] = True
        else:
            q = quantity(round(veh[ax], 6), "kg*m^2", stage=STAGE, stderr=round(se[ax], 6),
                         note=f"I = k/(omega_d^2 + gamma^2) from A0, A1, T of Table A.1 (setup {names[ax]} minus "
                              f"{names['rig']}, k from the {names['prism']}); stderr from reading resolution "
                              f"(A {math.degrees(res_a):g} deg, T {res_t:g} s, uniform)")
        inertia_params[key] = q
    return inertia_params


def _bar_figure(veh, se, rec, thesis: bool = True):
    """The vehicle inertias [kg m^2]: in params.yaml, computed, and (``thesis``) Table 3.1's."""
    import numpy as np

    fig, ax = new_figure(figsize=(6, 3.5), inches={})
    axes = list(veh)
    x = np.arange(len(axes))
    ax.bar(x - 0.2, [veh[a] for a in axes], 0.2, yerr=[se[a] for a in axes], label="in params.yaml", capsize=3)
    ax.bar(x, [rec[a] for a in axes], 0.2, label="computed from A0, A1, T")
    if thesis:
        ax.bar(x + 0.2, [THESIS_TABLE_3_1.get(a, np.nan) for a in axes], 0.2, label="thesis Table 3.1")
    ax.set_xticks(x, [f"I{a}{a}" for a in axes])
    ax.set_ylabel("moment of inertia [kg m$^2$]")
    ax.set_title("Vehicle moments of inertia (thesis 3.1.2)")
    ax.legend(fontsize=8)
    return fig


def _trace_figure(df, fit, role):
    import numpy as np

    t = df["time_s"].to_numpy()
    a, g, w, ph, c = fit["params"]
    fig, ax = new_figure(figsize=(6, 3), inches={})
    ax.plot(t, np.degrees(df["angle_rad"].to_numpy()), ".", ms=2, label="measured")
    tt = t - t[0]
    ax.plot(t, np.degrees(a * np.exp(-g * tt) * np.cos(w * tt + ph) + c), "-", label=f"fit T={fit['T']:.3f} s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [deg]")
    ax.set_title(f"Free oscillation ({role})")
    ax.legend(fontsize=8)
    return fig
