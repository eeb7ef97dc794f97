"""PX4 airframe export: ``param set-default`` lines of PX4's control allocation (PX4 v1.14 and later).

PX4's multicopter geometry (``src/modules/control_allocator``, ``ActuatorEffectivenessRotors``) builds
each rotor's column of its effectiveness matrix from ``CA_ROTORn_P{X,Y,Z}`` (position from the CG, body
FRD [m]), the unit axis ``CA_ROTORn_A{X,Y,Z}`` (default [0, 0, -1], thrust up), ``CA_ROTORn_CT`` and the
moment ratio ``CA_ROTORn_KM`` [m]:

    thrust = CT a,        moment = CT (p x a) - CT KM a

PX4's documentation: KM positive for a rotor turning counter-clockwise, negative for clockwise.  Our
effectiveness matrix (:func:`sim.plant.allocation.effectiveness`) has, per rotor, thrust K_T d and
moment K_T (r x d) - s K_Q d with s = +1 for ccw seen from above; so p = r, a = d, KM = s K_Q / K_T,
and CT = K_T (the same columns up to the common scale CT, which is left at PX4's default: see the
file's header).  ``n`` is 0-based: CA_ROTOR0 is params.yaml's motor "1".
"""

from __future__ import annotations

import numpy as np

from aliv3_ident.export.model import Model, header_lines, require

#: PX4's admissible range of MPC_THR_HOVER (its parameter metadata)
THR_HOVER_RANGE = (0.1, 0.8)


def file_name(m: Model) -> str:
    """``px4/<campaign stem>_airframe``.

    Parameters
    ----------
    m : Model
        The model (its ``stem``).
    """
    return f"px4/{m.stem}_airframe"


def _f(x) -> str:
    """Shortest round-trip decimal of a float ('0' for zero)."""
    x = float(x)
    return "0" if x == 0 else repr(x)


def moment_ratio(m: Model, r) -> float:
    """PX4's ``CA_ROTORn_KM`` of rotor ``r`` [m]: yaw_sign K_Q / K_T (positive for ccw seen from above).

    Parameters
    ----------
    m : Model
        The model (K_T, K_Q).
    r : Rotor
        One of ``m.rotors``.
    """
    return r.yaw_sign * m.v("K_Q") / m.v("K_T")


def hover_thrust(m: Model) -> tuple[float | None, str]:
    """``(MPC_THR_HOVER, basis)``: level-hover thrust over the thrust at pwm_max, summed over the rotors.

    The hover thrusts are :func:`sim.plant.allocation.hover_thrusts` of the effectiveness matrix (weight
    m g [N]); the top thrust of rotor i is K_T w_max,i^2 [N] (its RPM/V line at pwm_max and nominal
    voltage).  None (with the reason) when the top speeds are unknown or no positive balanced hover exists.

    Parameters
    ----------
    m : Model
        The model.
    """
    from sim.plant.allocation import hover_thrusts

    if any(r.omega_max is None for r in m.rotors):
        return None, "the rotor top speeds are unknown (no RPM/V lines or pwm_max)"
    hv = hover_thrusts(m.effectiveness(), m.v("K_T"), m.v("mass") * m.v("gravity"))
    if not (hv.balanced and hv.positive):
        return None, "the rotors have no level hover with every thrust positive"
    t_max = m.v("K_T") * np.array([r.omega_max.value for r in m.rotors]) ** 2
    basis = (f"sum of the level-hover thrusts ({hv.method}, {hv.thrust.sum():.6g} N) / sum of K_T w_max,i^2 "
             f"({t_max.sum():.6g} N; w_max,i from the RPM/V lines at pwm_max and nominal voltage, extrapolated)")
    return float(hv.thrust.sum() / t_max.sum()), basis


def params_lines(m: Model) -> list[tuple[str, str, str | None]]:
    """``[(NAME, VALUE, comment or None)]`` of the airframe, in PX4's order (geometry, then hover thrust).

    Parameters
    ----------
    m : Model
        The model (rotors, K_T, K_Q, mass, gravity).
    """
    out = [("CA_AIRFRAME", "0", "multirotor geometry"), ("CA_ROTOR_COUNT", str(len(m.rotors)), None)]
    for n, r in enumerate(m.rotors):
        p = np.asarray(r.position.value, float)
        out += [(f"CA_ROTOR{n}_PX", _f(p[0]), f"rotor {n} = motors.{r.id}, {r.spin} seen from above: position [m] "
                 f"body FRD from the CG, KM [m] = {r.yaw_sign:+d}*K_Q/K_T"),
                (f"CA_ROTOR{n}_PY", _f(p[1]), None), (f"CA_ROTOR{n}_PZ", _f(p[2]), None)]
        if not r.default_axis:
            a = r.axis_frd
            out += [(f"CA_ROTOR{n}_A{c}", _f(a[k]), f"unit thrust axis, body FRD (motors.{r.id}.thrust_axis)"
                     if k == 0 else None) for k, c in enumerate("XYZ")]
        out.append((f"CA_ROTOR{n}_KM", _f(moment_ratio(m, r)), None))
    thr, _ = hover_thrust(m)
    if thr is not None:
        out.append(("MPC_THR_HOVER", _f(round(thr, 4)), "normalised hover thrust (DERIVED, see the header)"))
    return out


def _extra(m: Model) -> list[str]:
    thr, basis = hover_thrust(m)
    lines = [
        "ROTORS: CA_ROTOR<n> (n = 0..N-1) is params.yaml's motor n+1: "
        + ", ".join(f"CA_ROTOR{n} = motor {r.id} ({r.spin})" for n, r in enumerate(m.rotors)) + ".",
        "KM = yaw_sign*K_Q/K_T [m]: PX4's moment = CT*(p x a) - CT*KM*a, KM > 0 for a rotor turning ccw seen "
        f"from above; |KM| = K_Q/K_T = {m.v('K_Q') / m.v('K_T'):.6g} m ({m.vals['K_Q'].status} K_Q, "
        f"{m.vals['K_T'].status} K_T).",
        "CA_ROTOR<n>_A{X,Y,Z} written only for a rotor whose thrust axis is not PX4's default [0, 0, -1].",
        "CA_ROTOR<n>_CT NOT written (PX4's default kept): PX4's CT maps its normalised motor output u to thrust "
        "(CT*u^2), which depends on the ESC range and THR_MDL_FAC, not on this model; with one K_T for every "
        "rotor a common CT scales every column alike.",
    ]
    if thr is None:
        lines.append(f"MPC_THR_HOVER NOT written: {basis}.")
    else:
        lines.append(f"MPC_THR_HOVER = {round(thr, 4):g} (DERIVED) = {basis}. It is PX4's normalised thrust when "
                     "its thrust curve (THR_MDL_FAC) matches the motors; PX4's hover thrust estimator refines it in "
                     "flight.")
        if not THR_HOVER_RANGE[0] <= thr <= THR_HOVER_RANGE[1]:
            lines.append(f"WARNING: MPC_THR_HOVER {thr:.4g} is outside PX4's range {list(THR_HOVER_RANGE)}.")
    if not m.yaw_authority():
        lines.append("WARNING: the rotors give no independent yaw (rank of the rows Fz, Mx, My, Mz below 4): PX4's "
                     "multirotor allocation cannot control this vehicle's yaw.")
    if m.tilt is not None:
        lines.append(f"TILT: not written: PX4's multirotor geometry (CA_AIRFRAME 0) has no tilting rotors; rotors "
                     f"{', '.join(m.tilt.rotors)} at theta = phi = 0 (swivel arms: MATLAB/JSON/SDF/URDF exports).")
    lines.append("NOT written: outputs (PWM_MAIN_FUNCn, ESC range), THR_MDL_FAC, rate and attitude gains. Use as an "
                 "airframe file (ROMFS/px4fmu_common/init.d[-posix]/airframes/<SYS_AUTOSTART>_<name>, add @type "
                 "and @maintainer) or paste the param lines into one.")
    return lines


def export_px4(m: Model) -> tuple[dict[str, str], list[str]]:
    """``({'px4/<stem>_airframe': text}, warnings)``; ``({}, [reason])`` when params.yaml lacks essentials.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    need = require(m, "px4", speeds=False)
    if need:
        return {}, [f"px4 export skipped: params.yaml lacks {', '.join(need)}"]
    warn = []
    thr, basis = hover_thrust(m)
    if thr is None:
        warn.append(f"px4: MPC_THR_HOVER not written: {basis}")
    elif not THR_HOVER_RANGE[0] <= thr <= THR_HOVER_RANGE[1]:
        warn.append(f"px4: MPC_THR_HOVER {thr:.4g} is outside PX4's range {list(THR_HOVER_RANGE)}")
    if not m.yaw_authority():
        warn.append("px4: the rotors give no independent yaw; PX4's multirotor allocation cannot control its yaw")
    frame = (f"PX4: body FRD as params.yaml ({m.axes_text(False)}, z down), positions from the CG [m]; "
             "rotor axes body FRD.")
    L = ["#!/bin/sh", "#", f"# @name {m.campaign or m.stem}", "# @class Copter", "#"]
    L += [("# " + s) for s in header_lines(m, "PX4 airframe", frame, _extra(m))]
    L += ["#", ". ${R}etc/init.d/rc.mc_defaults", ""]
    for name, value, comment in params_lines(m):
        if comment is not None:
            L.append(f"# {comment}")
        L.append(f"param set-default {name} {value}")
    return {file_name(m): "\n".join(L) + "\n"}, warn
