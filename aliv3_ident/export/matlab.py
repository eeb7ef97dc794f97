"""MATLAB / Simulink export: a script that defines one struct of the vehicle.

Every assignment carries a comment with its unit and status.  The script (``<campaign stem>_params.m``) runs in
MATLAB and GNU Octave (``run('<campaign stem>_params.m')``) and can be a Simulink model workspace's data source
(Model Explorer > Model Workspace > Data source: MATLAB File).
"""

from __future__ import annotations

import math
import re

import numpy as np

from aliv3_ident.export.model import NOISE_SETS, RPM, Model, Val, header_lines, hover_speed, hover_speeds

RAD_S_TO_RPM = 1.0 / RPM   # rpm per rad/s: the rpmv_* fields are in rpm, as the thesis prints them



def file_name(m: Model) -> str:
    """``<campaign stem>_params.m``.

    Parameters
    ----------
    m : Model
        The model (its ``stem``).
    """
    return f"{m.stem}_params.m"


def _frame(m: Model) -> str:
    """The FRAME line: body axes named after the rotors on them (swivel or fixed arm when the vehicle tilts)."""
    txt = m.axes_text(False)
    if m.tilt is not None:
        for r in m.rotors:
            arm = "swivel" if r.id in m.tilt.rotors else "fixed"
            txt = re.sub(rf"rotor {r.id}\b(?! \()", f"rotor {r.id} ({arm} arm)", txt)
    return f"inertial NED; body FRD: {txt}, z down; positions from the CG."


def _num(x) -> str:
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Inf" if x > 0 else "-Inf"
    r = repr(x)
    return r[:-2] if r.endswith(".0") and "e" not in r else r


def _mat(a) -> str:
    a = np.asarray(a, float)
    if a.ndim == 0:
        return _num(a)
    if a.ndim == 1:
        return "[" + " ".join(_num(x) for x in a) + "]"
    return "[" + "; ".join(" ".join(_num(x) for x in row) for row in a) + "]"


def _str(s: str) -> str:
    return "'" + str(s).replace("'", "''").replace("\n", " ") + "'"


class _Script:
    def __init__(self, var: str):
        self.var = var
        self.lines: list[str] = []
        self.status: dict[str, str] = {}

    def comment(self, text: str = "") -> None:
        self.lines.append(("% " + text) if text else "%")

    def set(self, field: str, value, unit: str, what: str, status: str | None = None, tag: str = "") -> None:
        rhs = value if isinstance(value, str) and value.startswith(("'", "[", "{", "NaN", "struct")) else _mat(value)
        c = f"[{unit}] {what}" if unit else what
        if status:
            c += f" ({tag or status})"
            self.status[field] = status
        self.lines.append(f"{self.var}.{field} = {rhs};  % {c}")

    def val(self, field: str, v: Val | None, unit: str, what: str, scale: float = 1.0) -> None:
        if v is None:
            self.set(field, "NaN", unit, what + " -- MISSING in params.yaml", "missing")
        else:
            self.set(field, np.asarray(v.value, float) * scale, unit, what, v.status, v.tag())


def export_matlab(m: Model) -> dict[str, str]:
    """The MATLAB/Octave script of ``m``.

    Parameters
    ----------
    m : Model
        The flattened model (SI).

    Returns
    -------
    dict
        ``{'<stem>_params.m': text}`` defining struct ``<m.name>``: SI fields, except PWM [us] and the
        motor lines ``rpmv_slope`` [rpm/(V*us)], ``rpmv_intercept`` [rpm/V] (converted here; the same
        lines in rad/s are ``omega_per_pwm_*``).
    """
    var = m.name
    fname = file_name(m)
    s = _Script(var)
    for line in header_lines(m, "MATLAB", _frame(m), [
            f"Usage: run('{fname}') in MATLAB or Octave; or use this file as a Simulink model workspace's",
            f"data source and refer to {var}.mass, {var}.K_T, ... in blocks.",
            "Noise powers are the 'Noise power' parameter of Simulink's Band-Limited White Noise block with",
            "sample time 1/sensors.sample_rate (its output variance is power*f_s = sigma^2)."]):
        s.comment(line)
    s.lines.append(f"{var} = struct();")
    s.set("name", _str(m.name), "", "model name")
    s.set("campaign", _str(m.campaign), "", "campaign of params.yaml")
    s.set("params_sha256", _str(m.params_sha256), "", "sha256 of the params.yaml this file was made from")
    s.set("frame", _str("body FRD, inertial NED"), "", "frame of every vector and matrix below")
    s.comment("--- rigid body")
    s.val("mass", m.get("mass"), "kg", "total mass")
    s.val("g", m.get("gravity"), "m/s^2", "gravity")
    s.val("rho", m.get("air_density"), "kg/m^3", "air density of the propeller tests")
    s.val("inertia", m.get("inertia"), "kg*m^2", "inertia tensor about the CG, body FRD")
    s.val("arm_length", m.get("arm_length"), "m", "rotor hub to CG")
    if m.get("cg_height"):
        s.val("cg_height", m.get("cg_height"), "m", "CG above the landing base")
    s.val("drag", m.get("drag"), "N*s/m", "linear body-axis drag coefficients [x y z]")
    s.comment("--- propellers: T_i = K_T*w_i^2 along -z body, Q_i = K_Q*w_i^2")
    s.val("prop_radius", m.get("prop_radius"), "m", "propeller radius")
    s.val("K_T", m.get("K_T"), "N*s^2/rad^2", "thrust constant")
    s.val("K_Q", m.get("K_Q"), "N*m*s^2/rad^2", "rotor torque constant")
    if m.get("C_T"):
        s.val("C_T", m.get("C_T"), "1", "thrust coefficient, T = rho*pi*r^4*C_T*w^2 (thesis convention)")
    if m.get("C_P"):
        s.val("C_P", m.get("C_P"), "1", "power coefficient, Q = rho*pi*r^5*C_P*w^2 (thesis convention)")
    s.comment("--- motors: column/element i is rotor i")
    n = len(m.rotors)
    if n:
        pos = np.column_stack([np.asarray(r.position.value, float) for r in m.rotors])
        st = _common([r.position for r in m.rotors])
        s.set("rotor_position", pos, "m", "3 x n, column i = hub of rotor i, body FRD", st, f"{st}: motors.<i>.position")
        if not all(r.default_axis for r in m.rotors):
            s.set("thrust_axis", np.column_stack([r.axis_frd for r in m.rotors]), "1",
                  "3 x n, column i = unit thrust axis of rotor i, body FRD", "given", "given: motors.<i>.thrust_axis")
        s.set("spin", "{" + ", ".join(_str(r.spin) for r in m.rotors) + "}", "",
              "sense of rotation seen from above, rotor 1..n", "given", "given: motors.<i>.spin")
        s.set("yaw_sign", np.array([r.yaw_sign for r in m.rotors], float), "1",
              "Mz = sum(yaw_sign .* K_Q .* w.^2), body z down: +1 ccw, -1 cw seen from above (sim.plant.params."
              "spin_yaw_sign)", "given", "given: motors.<i>.spin")
        for field, attr, unit, what, scale in (
                ("rpmv_slope", "rpmv_slope", "rpm/(V*us)", "motor line w/V = slope*PWM + intercept",
                 RAD_S_TO_RPM),
                ("rpmv_intercept", "rpmv_intercept", "rpm/V", "motor line intercept", RAD_S_TO_RPM),
                ("omega_per_pwm_slope", "rpmv_slope", "rad/s/(V*us)", "same line in rad/s", 1.0),
                ("omega_per_pwm_intercept", "rpmv_intercept", "rad/s/V", "same intercept in rad/s", 1.0),
                ("omega_max", "omega_max", "rad/s", "top speed: line at pwm_max and nominal voltage", 1.0),
                ("omega_dead_zone", "omega_dead_zone", "rad/s", "slowest running speed: line at the dead zone", 1.0),
                ("hover_pwm", "hover_pwm", "us", "identified hover PWM", 1.0)):
            vs = [getattr(r, attr) for r in m.rotors]
            if all(v is None for v in vs):
                s.set(field, "NaN", unit, what + " -- MISSING in params.yaml", "missing")
                continue
            arr = np.array([np.nan if v is None else float(v.value) * scale for v in vs])
            st = _common([v for v in vs if v is not None])
            s.set(field, arr, unit, what, st, f"{st}: motors.<i>.{attr}")
        if m.has("mass", "K_T", "gravity"):
            s.set("omega_hover", hover_speed(m), "rad/s", "equal-thrust hover speed sqrt(m*g/(n*K_T))", "derived")
            ws = hover_speeds(m)
            if ws is not None:
                s.set("omega_hover_rotors", np.array(ws), "rad/s",
                      "per-rotor hover speeds from the force and moment balance (any layout)", "derived")
    s.val("tau", m.get("tau"), "s", "first-order motor time constant")
    s.val("battery_voltage", m.get("battery_voltage"), "V", "nominal battery voltage used by the motor lines")
    s.comment("--- PWM chain: saturation -> dead zone -> quantiser -> RPM/V line -> lag")
    s.val("pwm_min", m.get("pwm_min"), "us", "PWM saturation, lower")
    s.val("pwm_max", m.get("pwm_max"), "us", "PWM saturation, upper")
    s.val("dead_zone", m.get("dead_zone"), "us", "below this PWM the rotor does not turn")
    s.val("quantization", m.get("quantization"), "us", "PWM quantiser step")
    if m.tilt is not None:
        t = m.tilt
        s.comment("--- tilt: rotors on the swivel arms; theta_i about body y, then phi_i about the turned arm's x;")
        s.comment("    rotor frame R_y(theta_i)*R_x(phi_i) (sim/tilt/model.py); servo chain: limit -> quantiser -> lag/rate")
        s.lines.append(f"{var}.tilt = struct();")
        s.set("tilt.rotors", np.array([float(i) for i in t.rotors]), "1", "ids of the tilting rotors", "given",
              "given: vehicle.tilt.tilted_rotors")
        s.val("tilt.hub_offset", t.hub_offset, "m", "hub from the tilt axes' intersection, rotor frame FRD")
        s.val("tilt.theta_range", t.theta_range, "rad", "mechanical range of theta_i [lower upper]")
        s.val("tilt.phi_range", t.phi_range, "rad", "mechanical range of phi_i [lower upper]")
        lt, lp = t.limits("theta"), t.limits("phi")
        s.set("tilt.theta_limits", np.array(lt), "rad", "joint range of theta_i within the servo travel", "derived")
        s.set("tilt.phi_limits", np.array(lp), "rad", "joint range of phi_i within the servo travel", "derived")
        s.lines.append(f"{var}.tilt.servo = struct();")
        sv = t.servo
        s.set("tilt.servo.model", _str(sv["model"].value), "", "tilt servo", sv["model"].status, sv["model"].tag())
        for k, unit, what in (("rate_limit", "rad/s", "slew-rate limit (no-load speed)"),
                              ("time_constant", "s", "first-order lag of the position loop"),
                              ("travel", "rad", "total travel (+-travel/2 about neutral)"),
                              ("quantum", "rad", "command resolution"),
                              ("supply_voltage", "V", "servo supply the speed applies to"),
                              ("stall_torque", "N*m", "stall torque (joint effort limit)")):
            s.val(f"tilt.servo.{k}", sv[k], unit, what)
    else:
        s.comment("--- tilt: none (no vehicle.tilt in params.yaml: every rotor is fixed to the body)")
    s.comment("--- sensors (noise powers: two-sided Pow = sigma^2/f_s)")
    s.lines.append(f"{var}.sensors = struct();")
    s.val("sensors.sample_rate", m.get("sample_rate"), "Hz", "sensor sample rate")
    for key, field in (("accelerometer", "accel"), ("gyroscope", "gyro")):
        s.val(f"sensors.{field}.position", m.get(f"{key}_position"), "m", f"{key} position from the CG, body FRD")
    names = {"accelerometer": ("accel", "(m/s^2)^2/Hz", "m/s^2", "[x y z] body FRD"),
             "gyroscope": ("gyro", "(rad/s)^2/Hz", "rad/s", "[x y z] body FRD"),
             "magnetometer": ("mag", "rad^2/Hz", "rad", "heading"),
             "barometer": ("baro", "Pa^2/Hz", "Pa", "pressure"),
             "barometer_altitude": ("baro_altitude", "m^2/Hz", "m", "altitude from pressure")}
    fs = m.v("sample_rate")
    for key, (field, unit, sunit, what) in names.items():
        for ns in NOISE_SETS:
            v = m.noise.get(key, {}).get(ns)
            if v is None:
                continue
            s.val(f"sensors.{field}.noise_power.{ns}", v, unit, f"{what}, {ns}")
            if fs:
                s.set(f"sensors.{field}.sigma.{ns}", np.sqrt(np.asarray(v.value, float) * fs), sunit,
                      f"per-sample std sqrt(Pow*f_s) at {fs:g} Hz, {ns}", "derived")
    s.comment("--- status of each field above: identified | given | assumed | derived | defaulted | missing")
    s.lines.append(f"{var}.status = struct();")
    for f, st in s.status.items():
        s.lines.append(f"{var}.status.{f.replace('.', '_')} = {_str(st)};")
    return {fname: "\n".join(s.lines) + "\n"}


def _common(vals) -> str:
    st = {v.status for v in vals}
    order = ["defaulted", "assumed", "derived", "given", "identified"]
    return next(x for x in order if x in st) if st else "missing"
