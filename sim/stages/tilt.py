"""Stage: the tilt-rotor ALIV3 the thesis left as future work (5.2): tilt + GPS model, trims, ranks, LQR + KF.

``tilt_stage(vehicle, settings)`` returns the plain-dict stage result of the other sim stages:
``{"results": {"tilt": {...}}, "checks": [...], "figures": {...}, "tables": {...}, "warnings": [...]}``.
"""
from __future__ import annotations

import math

import numpy as np

from sim.plant.gps import GPSModel
from sim.control.linearize import controllability, kalman_decomposition, linearize, observability
from sim.plant.params import Vehicle
from sim.stages.feasibility import designing, records_design_failure
from sim.tilt.model import TILT_OUTPUT_NAMES, geometry_of, levelled_trims, servo_of
from sim.tilt.control import SCENARIOS, TiltLoopSettings, design_tilt, run_tilt_scenario
from sim.util import check, new_figure

__all__ = ["tilt_stage", "LIMITS", "NO_TILT", "scenario_metrics"]

#: scenario limits: final yaw error [deg], max |roll|, |pitch| [deg]; final speed error [m/s], max
#: |pitch| [deg]; final position error [m]
LIMITS = {"yaw_step": {"final_yaw_error_deg": 2.0, "max_attitude_deg": 3.0},
          "forward": {"final_speed_error_m_s": 0.05, "max_pitch_deg": 1.0},
          "position_hold": {"final_position_error_m": 1.0}}

#: thesis 4.1.2 (rotor speeds only)
THESIS_CTRB_RANK, THESIS_OBSV_RANK = 10, 8

#: why the stage is skipped for a vehicle without tilting rotors
NO_TILT = "the vehicle has no tilting rotors (no vehicle.tilt in bench.yaml)"


def scenario_metrics(run: dict) -> dict:
    """The scenario's numbers (degrees, m, m/s) and its pass flag against :data:`LIMITS`.

    Parameters
    ----------
    run : dict
        From :func:`sim.tilt.control.run_tilt_scenario`: ``name``, ``t`` [s], ``x`` and ``x_ref``
        (states, SI).

    Returns
    -------
    dict
        The scenario's metrics (degrees, m, m/s) and ``pass``.
    """
    name, x, xr, t = run["name"], run["x"], run["x_ref"], run["t"]
    deg = np.degrees
    lim = LIMITS[name]
    if name == "yaw_step":
        err = (x[-1, 11] - xr[-1, 11] + math.pi) % (2 * math.pi) - math.pi
        out = {"final_yaw_error_deg": float(abs(deg(err))),
               "max_attitude_deg": float(deg(np.abs(x[:, 9:11]).max())),
               "final_yaw_deg": float(deg(x[-1, 11])), "command_deg": float(deg(xr[-1, 11]))}
    elif name == "forward":
        last = t >= t[-1] - 1.0
        out = {"final_speed_error_m_s": float(np.abs(x[last, 0] - xr[last, 0]).max()),
               "max_pitch_deg": float(deg(np.abs(x[:, 10]).max())),
               "max_roll_deg": float(deg(np.abs(x[:, 9]).max())),
               "max_tilt_deg": float(deg(np.abs(run["tilt"]).max()))}
    else:
        last = t >= t[-1] - 5.0
        e = np.linalg.norm(x[last, 6:9] - xr[last, 6:9], axis=1)
        out = {"final_position_error_m": float(e.mean()), "max_position_error_last_5s_m": float(e.max()),
               "estimation_error_rms_m": float(np.sqrt(np.mean(np.sum(
                   (run["x_hat"][last, 6:9] - x[last, 6:9]) ** 2, axis=1))))}
    out["pass"] = bool(all(out[k] < v for k, v in lim.items()))
    out["limits"] = dict(lim)
    return out


def _figure(run: dict):
    t, x, xr, a = run["t"], run["x"], run["x_ref"], np.degrees(run["tilt"])
    fig, ax = new_figure(2, 1, figsize=(6.4, 5.0), sharex=True, inches={"hgap": 0.2})
    deg = np.degrees
    name = run["name"]
    if name == "yaw_step":
        ax[0].plot(t, deg(x[:, 11]), label="psi")
        ax[0].plot(t, deg(xr[:, 11]), "k--", label="psi command")
        ax[0].plot(t, deg(x[:, 9]), label="phi")
        ax[0].plot(t, deg(x[:, 10]), label="theta")
        ax[0].set_ylabel("angle [deg]")
    elif name == "forward":
        ax[0].plot(t, x[:, 0], label="U [m/s]")
        ax[0].plot(t, xr[:, 0], "k--", label="U reference [m/s]")
        ax[0].plot(t, deg(x[:, 10]), label="theta [deg]")
        ax[0].set_ylabel("U [m/s], theta [deg]")
    else:
        for i, lab in zip((6, 7, 8), "XYZ"):
            ax[0].plot(t, x[:, i] - xr[:, i], label=f"{lab} error")
            ax[0].plot(t, run["x_hat"][:, i] - x[:, i], ":", label=f"{lab} estimate - true")
        ax[0].set_ylabel("position [m]")
    ax[0].legend(ncol=2)
    ax[0].set_title(f"tilt scenario {name} (nonlinear plant, motor lag, servo model)")
    for j, lab in enumerate(("theta2", "phi2", "theta4", "phi4")):
        ax[1].plot(t, a[:, j], label=lab)
    ax[1].set_ylabel("tilt (servo output) [deg]")
    ax[1].set_xlabel("t [s]")
    ax[1].legend(ncol=4)
    return fig


def _rank_checks(lin4, lin8, compare_thesis: bool) -> tuple[list, dict]:
    """Ranks with the rotor speeds only (against 4.1.2 with ``compare_thesis``) and with tilt + GPS.

    Returns the checks and the rank results (``rc4``, ``ro4``, ``rc8``, ``ro8``, ``ro_tilt_nogps``,
    ``ro_gps_mag``, ``ro_gps_only``, ``kd4``, ``kd8``).
    """
    gps_rows = [TILT_OUTPUT_NAMES.index(n) for n in ("X_gps", "Y_gps", "Z_gps", "VN_gps", "VE_gps", "VD_gps")]
    mag_rows = [TILT_OUTPUT_NAMES.index(n) for n in ("Nx", "Ny", "Nz")]
    r = {"rc4": controllability(lin4.A, lin4.B), "ro4": observability(lin4.A, lin4.C),
         "rc8": controllability(lin8.A, lin8.B), "ro8": observability(lin8.A, lin8.C),
         "ro_tilt_nogps": observability(lin8.A, lin8.C[:11]),
         "ro_gps_mag": observability(lin8.A, lin8.C[gps_rows + mag_rows]),
         "ro_gps_only": observability(lin8.A, lin8.C[gps_rows]),
         "kd4": kalman_decomposition(lin4.A, lin4.B, lin4.C).dims,
         "kd8": kalman_decomposition(lin8.A, lin8.B, lin8.C).dims}
    rc4, ro4, rc8, ro8 = r["rc4"], r["ro4"], r["rc8"], r["ro8"]

    def vs_thesis(rank, printed):
        if not compare_thesis:
            return None, "info"
        return printed, "matches" if rank == printed else "differs"

    t_c, st_c = vs_thesis(rc4.rank, THESIS_CTRB_RANK)
    t_o, st_o = vs_thesis(ro4.rank, THESIS_OBSV_RANK)
    checks = [check("controllability rank, rotor speeds only", rc4.rank, t_c, "1", st_c,
                    f"smallest singular values {rc4.singular_values[-3:].tolist()}, tol {rc4.tol:.3g}"),
              check("observability rank, thesis outputs", ro4.rank, t_o, "1", st_o,
                    f"smallest singular values {ro4.singular_values[-5:].tolist()}, tol {ro4.tol:.3g}"),
              check("controllability rank with the 4 tilt angles", rc8.rank, None, "1",
                    "info" if rc8.rank == 12 else "warning",
                    f"8 inputs; smallest singular values {rc8.singular_values[-3:].tolist()}, tol {rc8.tol:.3g}"),
              check("observability rank with GPS", ro8.rank, None, "1",
                    "info" if ro8.rank == 12 else "warning",
                    f"thesis outputs + GPS; without GPS {r['ro_tilt_nogps'].rank}; GPS + compass only "
                    f"{r['ro_gps_mag'].rank}; GPS alone {r['ro_gps_only'].rank}")]
    return checks, r


@records_design_failure("tilt")
def tilt_stage(vehicle: Vehicle, settings: dict | None = None, compare_thesis: bool = True) -> dict:
    """Tilt-rotor model with GPS: trims vs thesis 2.3.2, ranks (4.1.2), LQR + Kalman filter scenarios.

    Parameters
    ----------
    vehicle : Vehicle
        Parameters (SI, PWM in us); without ``vehicle.tilt`` (``Vehicle.tilt`` None) and without a
        ``geometry`` setting the stage is skipped (:data:`NO_TILT`).
    settings : dict, optional
        ``geometry`` (TiltGeometry), ``servo`` (ServoModel), ``gps`` (GPSModel), ``loop``
        (TiltLoopSettings), ``trim`` (overrides of :data:`sim.tilt.model.TRIM_DEFAULTS`), ``seed`` (int),
        ``scenarios`` (names to run, default all).
    compare_thesis : bool
        Compare the rotor-speed-only ranks with 4.1.2's printed 10 and 8 (else they are information);
        the runner passes bench.yaml ``compare_thesis``.

    Returns
    -------
    dict
        ``results["tilt"]``: ranks (with singular values), Kalman decomposition dims before and
        after, ``scenarios`` metrics, ``trim`` rows; ``checks``; ``figures`` (one per scenario);
        ``tables`` (``tilt_trim``); ``warnings`` (assumed numbers); or ``{"skipped": NO_TILT}``.
    """
    s = dict(settings or {})
    if s.get("geometry") is None and getattr(vehicle, "tilt", None) is None:
        return {"skipped": NO_TILT}
    geom = s.get("geometry") or geometry_of(vehicle)        # params.yaml vehicle.tilt
    servo = s.get("servo") or servo_of(vehicle)
    gps = s.get("gps") or GPSModel()
    loop = s.get("loop") or TiltLoopSettings()
    figures = {}

    # ranks: rotor speeds only (thesis) and with tilt + GPS
    lin4 = linearize(vehicle, method="complex-step")
    with designing("tilt-rotor LQR (rotor speeds and tilt angles) and Kalman filter"):
        design = design_tilt(vehicle, geom, servo, gps, loop)
    checks, rk = _rank_checks(lin4, design.lin, compare_thesis)
    warnings = []

    # trims of the levelled motions vs the thesis's closed forms
    rows = levelled_trims(vehicle, geom, s.get("trim"), model=design.model)
    for r in rows:
        # the thesis prints the formulas, not these numbers: the closed form evaluated here with the params
        # goes into the reason, the "thesis" field stays empty
        cf = r["thesis"]
        basis = ("" if cf is None else
                 f"closed form of the printed eq. {r['equation']} evaluated with the params (not a printed "
                 f"number): {cf:.7g} {r['unit']}; relative difference {r['relative_difference']:.1e} (tolerance "
                 f"1e-6: the trim solver's precision); ")
        checks.append(check(f"trim {r['motion']}: {r['quantity']} (eq. {r['equation']})", r["ours"],
                            None, r["unit"], r["status"], basis + r["note"]))

    # scenarios
    seed = int(s.get("seed", 0))
    scen, runs = {}, {}
    for name in s.get("scenarios", tuple(SCENARIOS)):
        run = run_tilt_scenario(design, name, seed=seed)
        runs[name] = run
        met = scenario_metrics(run)
        scen[name] = met
        figures[f"tilt_{name}"] = _figure(run)
        lim = ", ".join(f"{k} < {v:g}" for k, v in LIMITS[name].items())
        got = ", ".join(f"{k} = {met[k]:.4g}" for k in LIMITS[name])
        checks.append(check(f"tilt scenario {name}", met["pass"], None, "", "info" if met["pass"] else "warning",
                            f"limits {lim}; {got}"))

    for src in (servo.sources, gps.sources, geom.sources):
        warnings += [f"{k}: {v}" for k, v in src.items() if v.startswith("assumed")]
    if vehicle.tau_assumed:
        warnings.append(f"motor time constant {vehicle.tau:g} s is assumed (params.yaml)")
    warnings.append("GPS noise is white (no correlated position error) unless GPSModel.correlation_time > 0")

    import pandas as pd

    results = {
        "controllability_rank": rk["rc8"].rank, "observability_rank": rk["ro8"].rank,
        "rotor_only_controllability_rank": rk["rc4"].rank, "rotor_only_observability_rank": rk["ro4"].rank,
        "observability_rank_tilt_without_gps": rk["ro_tilt_nogps"].rank,
        "observability_rank_gps_and_compass_only": rk["ro_gps_mag"].rank,
        "controllability": rk["rc8"].as_dict(), "observability": rk["ro8"].as_dict(),
        "rotor_only_controllability": rk["rc4"].as_dict(), "rotor_only_observability": rk["ro4"].as_dict(),
        "kalman_decomposition_rotor_only": rk["kd4"], "kalman_decomposition_tilt_gps": rk["kd8"],
        "scenarios": scen, "trim": rows,
        "lqr_poles_discrete": [complex(p) for p in design.poles],
        "geometry": geom.as_dict(), "servo": servo.as_dict(), "gps": gps.as_dict(),
        "loop": {"Ts_s": loop.Ts, "plant_step_s": loop.dt, "Q": list(loop.Q), "R": list(design.settings.R),
                 "kf_process": list(loop.kf_process), "noise": loop.noise,
                 "feedback": {n: ("Kalman filter (IMU, compass, barometer, GPS), sensor noise on"
                                  if SCENARIOS[n][2] else "true state (noise-free)") for n in SCENARIOS}},
    }
    from sim.util import jsonable

    return {"results": {"tilt": jsonable(results)}, "checks": checks, "figures": figures,
            "tables": {"tilt_trim": pd.DataFrame(rows)}, "warnings": warnings}
