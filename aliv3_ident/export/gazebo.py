"""Gazebo exports: PX4's Gazebo Classic motor model and gz-sim's MulticopterMotorModel.

Both plugins (read in PX4-SITL_gazebo-classic ``src/gazebo_motor_model.cpp`` and gz-sim
``src/systems/multicopter_motor_model/MulticopterMotorModel.cc``) compute, per rotor link,

    thrust  = motorConstant * w^2                 along the rotor link's +z (up)
    torque  = -turningDirection * momentConstant * thrust   about the rotor z, on the parent link
    w       : first-order filter of the command (timeConstantUp/Down), command capped at maxRotVelocity

with turningDirection ccw = +1, cw = -1: the plugins' torque on the airframe is -dir*Q about z up, the
reaction of a propeller turning ccw seen from above.  Gazebo's label is the physical spin, as
params.yaml's (docs/conventions.md "Rotor spin"), so turningDirection is written from the model's torque
sign (dir = -(sign of the torque about z up) = sim.plant.params.spin_yaw_sign), which makes it params.yaml's
label; motorConstant = K_T (N/(rad/s)^2), momentConstant = K_Q/K_T (m).

Each model has a base link (the vehicle minus the rotors' and tilt links' share of mass and inertia, so
that the assembled model has params.yaml's total mass and inertia about the CG) and one revolute rotor
link per rotor (any number; a rotor with a ``thrust_axis`` gets a link turned so that its +z is that
axis).  The tilting rotors of ``vehicle.tilt`` (2 and 4 on the ALIV3; none without the block) hang on a
swivel-arm chain: base_link -> tilt_theta_<i>
(revolute about body y, theta_i) -> swivel_arm_<i> -> tilt_phi_<i> (revolute about the arm's x, phi_i)
-> motor_tube_<i> -> rotor_<i>_joint -> rotor_<i>, with the servo's limits on the two tilt joints.
World z up, body FLU: positions and inertia are converted with C = diag(1, -1, -1); theta_i about FRD
+y is a rotation about FLU -y, so its joint axis is (0, -1, 0) and the joint angle IS theta_i.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from aliv3_ident.export.model import Model, header_lines, require



def _frame(m: Model) -> str:
    return (f"Gazebo: world z up (ENU), model/body FLU: {m.axes_text(True)}, z up, origin at the CG; "
            "converted from our FRD with C = diag(1, -1, -1).")


def axis_rpy(axis_flu) -> np.ndarray:
    """SDF/URDF ``rpy`` [rad] of a frame whose +z is the unit thrust axis ``axis_flu`` (FLU): the shortest
    rotation from +z (zero for an untilted rotor); fixed-axis roll, pitch, yaw, R = Rz(y) Ry(p) Rx(r).

    Parameters
    ----------
    axis_flu : array_like (3,)
        Unit thrust axis, body FLU [1].
    """
    from scipy.spatial.transform import Rotation

    d = np.asarray(axis_flu, float) / np.linalg.norm(axis_flu)
    z = np.array([0.0, 0.0, 1.0])
    k = np.cross(z, d)
    s, c = np.linalg.norm(k), float(z @ d)
    if s < 1e-15:
        return np.zeros(3) if c > 0 else np.array([np.pi, 0.0, 0.0])
    return Rotation.from_rotvec(k / s * math.atan2(s, c)).as_euler("xyz")


def file_paths(kind: str, m: Model) -> tuple[str, str, str]:
    """``(model.sdf, model.config, motor plugins)`` paths of ``kind`` relative to exports/, under the campaign stem.

    Parameters
    ----------
    kind : str
        'gazebo' or 'gz'.
    m : Model
        The model (its ``stem``).
    """
    d = KINDS[kind]["dir"]
    return f"{d}/{m.stem}/model.sdf", f"{d}/{m.stem}/model.config", f"{d}/{m.stem}_motor_plugins.xml"
DEFAULT_ROTOR_MASS = 0.010      # kg per rotor (propeller + spinning bell), not identified
DEFAULT_SLOWDOWN = 10.0         # PX4/gz default rotorVelocitySlowdownSim (visual joint speed only)
DEFAULT_TILT_LINK_MASS = 0.005  # kg per swivel-arm / motor-tube link, not identified (a share of the base)
TILT_LINK_RADIUS = 0.02         # m, sphere the tilt links' placeholder inertia is computed for

KINDS = {
    "gazebo": {"fmt": "Gazebo Classic", "dir": "gazebo", "sdf": "1.6", "filename": "libgazebo_motor_model.so",
               "plugin_name": "rotor_{i}_motor_model", "topic": "/gazebo/command/motor_speed"},
    "gz": {"fmt": "Gazebo (gz-sim)", "dir": "gz", "sdf": "1.9", "filename": "gz-sim-multicopter-motor-model-system",
           "plugin_name": "gz::sim::systems::MulticopterMotorModel", "topic": "command/motor_speed"},
}


def _f(x) -> str:
    x = float(x)
    return "0" if x == 0 else repr(x)


def _sub(parent, tag, text=None, **attrib):
    e = ET.SubElement(parent, tag, {k: str(v) for k, v in attrib.items()})
    if text is not None:
        e.text = text if isinstance(text, str) else _f(text)
    return e


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def rotor_inertia(mass: float, radius: float) -> np.ndarray:
    """Inertia of one spinning rotor about its hub, rotor axes: a two-blade rod of length 2r averaged
    over its rotation angle (axisymmetric, so the assembled inertia does not change as it spins):
    Izz = m r^2/3, Ixx = Iyy = m r^2/6.

    Parameters
    ----------
    mass : float
        Rotor mass [kg].
    radius : float
        Propeller radius [m].
    """
    return np.diag([mass * radius ** 2 / 6, mass * radius ** 2 / 6, mass * radius ** 2 / 3])


def tilt_link_inertia(mass: float) -> np.ndarray:
    """Placeholder inertia of a swivel-arm or motor-tube link: a solid sphere of TILT_LINK_RADIUS.

    Parameters
    ----------
    mass : float
        Link mass [kg].
    """
    return np.eye(3) * 0.4 * mass * TILT_LINK_RADIUS ** 2


def rotor_hub_flu(m: Model, r) -> np.ndarray:
    """Hub of rotor ``r`` at zero tilt, FLU [m]: its position, plus the tilt hub offset for a tilting rotor.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    r : Rotor
        One of ``m.rotors``.
    """
    p = np.asarray(r.position_flu, float)
    if m.tilt is not None and r.id in m.tilt.rotors:
        p = p + m.tilt.hub_offset_flu
    return p


def parts(m: Model, rotor_mass: float, radius: float, tilt_mass: float = DEFAULT_TILT_LINK_MASS) -> list:
    """``[(link name, mass, CoM FLU, inertia about its CoM)]`` of every link except the base (SI).

    Parameters
    ----------
    m : Model
        The exported model (SI).
    rotor_mass : float
        Mass of one rotor link [kg].
    radius : float
        Propeller radius [m].
    tilt_mass : float
        Mass of each swivel-arm and motor-tube link [kg].
    """
    Ir = rotor_inertia(rotor_mass, radius)
    out = []
    for r in m.rotors:
        if m.tilt is not None and r.id in m.tilt.rotors:
            for name in (f"swivel_arm_{r.id}", f"motor_tube_{r.id}"):
                out.append((name, tilt_mass, np.asarray(r.position_flu, float), tilt_link_inertia(tilt_mass)))
        if r.default_axis:
            out.append((f"rotor_{r.id}", rotor_mass, rotor_hub_flu(m, r), Ir))
        else:   # the rotor link is turned: its inertia in the model frame
            from scipy.spatial.transform import Rotation

            R = Rotation.from_euler("xyz", axis_rpy(r.axis_flu)).as_matrix()
            out.append((f"rotor_{r.id}", rotor_mass, rotor_hub_flu(m, r), R @ Ir @ R.T))
    return out


def split_mass(m: Model, rotor_mass: float, radius: float, tilt_mass: float = DEFAULT_TILT_LINK_MASS):
    """Base link = vehicle minus rotors and tilt links (FLU).

    Returns ``(base_mass, base_com, base_inertia_about_com, rotor_inertia)``; the base inertia plus the
    other links' (own + parallel-axis terms) equals params.yaml's inertia about the CG (the origin).
    Raises ``ValueError`` when the base's mass or inertia would not be positive.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    rotor_mass : float
        Mass of one rotor link [kg].
    radius : float
        Propeller radius [m].
    tilt_mass : float
        Mass of each swivel-arm and motor-tube link [kg].
    """
    M = m.v("mass")
    ps = parts(m, rotor_mass, radius, tilt_mass)
    mb = M - sum(p[1] for p in ps)
    if mb <= 0:
        raise ValueError(f"rotor and tilt-link masses ({sum(p[1] for p in ps):g} kg) are not below the vehicle "
                         f"mass {M} kg")
    com = -sum(mass * c for _, mass, c, _ in ps) / mb            # total CG at the origin
    I = m.inertia_flu.copy()
    for _, mass, c, Ii in ps:
        I -= Ii + mass * (c @ c * np.eye(3) - np.outer(c, c))
    I -= mb * (com @ com * np.eye(3) - np.outer(com, com))   # about the base's own CG
    if np.any(np.linalg.eigvalsh(I) <= 0):
        raise ValueError("the rotors' share leaves a base-link inertia that is not positive definite; "
                         "lower settings.export.rotor_mass_kg")
    return mb, com, I, rotor_inertia(rotor_mass, radius)


def turning_direction(r) -> str:
    """Gazebo's turningDirection: 'ccw' (+1) when the model's rotor torque about z up is -Q, else 'cw'.

    The plugins' torque is -dir*Q about z up, so dir = -yaw_sign_flu = yaw_sign (sim.plant.params.spin_yaw_sign):
    the physical spin seen from above, i.e. params.yaml's label (no relabelling).

    Parameters
    ----------
    r : Rotor
        The rotor.
    """
    return "ccw" if r.yaw_sign_flu < 0 else "cw"


def motor_plugin(kind: str, m: Model, r, index: int, slowdown: float = DEFAULT_SLOWDOWN) -> ET.Element:
    """One motor-model ``<plugin>`` element for rotor ``r`` (motor index ``index``, 0-based).

    Parameters
    ----------
    kind : str
        'gazebo' (Gazebo Classic) or 'gz' (Gazebo Sim / PX4 gz).
    m : Model
        The exported model (SI).
    r : Rotor
        The rotor.
    index : int
        Its 0-based motor number.
    slowdown : float
        ``rotorVelocitySlowdownSim`` (visual joint speed only) [1].
    """
    k = KINDS[kind]
    p = ET.Element("plugin", {"name": k["plugin_name"].format(i=r.id), "filename": k["filename"]})
    _sub(p, "robotNamespace", m.name if kind == "gz" else "")
    _sub(p, "jointName", f"rotor_{r.id}_joint")
    _sub(p, "linkName", f"rotor_{r.id}")
    _sub(p, "turningDirection", turning_direction(r))
    _sub(p, "timeConstantUp", m.v("tau"))
    _sub(p, "timeConstantDown", m.v("tau"))
    _sub(p, "maxRotVelocity", r.omega_max.value)
    _sub(p, "motorConstant", m.v("K_T"))
    _sub(p, "momentConstant", m.v("K_Q") / m.v("K_T"))
    _sub(p, "commandSubTopic", k["topic"])
    _sub(p, "motorNumber", str(index))
    if kind == "gz":
        p.append(ET.Comment(" actuator_number: same index; MulticopterMotorModel itself reads motorNumber "))
        _sub(p, "actuator_number", str(index))
    _sub(p, "rotorDragCoefficient", 0.0)
    _sub(p, "rollingMomentCoefficient", 0.0)
    if kind == "gazebo":
        _sub(p, "motorSpeedPubTopic", f"/motor_speed/{index}")
    _sub(p, "rotorVelocitySlowdownSim", slowdown)
    if kind == "gz":
        _sub(p, "motorType", "velocity")
    return p


def _comment_text(lines) -> str:
    body = "\n".join("  " + l.replace("--", "- -") for l in lines)
    return "\n" + body + "\n"


def _extra(m: Model, rotor_mass: float, slowdown: float) -> list[str]:
    return [
        "PLUGINS: motorConstant = K_T [N/(rad/s)^2]; momentConstant = K_Q/K_T [m]; timeConstantUp/Down = tau "
        "[s] (ASSUMED); maxRotVelocity [rad/s] = the rotor's RPM/V line at PWM max and nominal voltage (DERIVED).",
        "motorNumber = rotor id - 1 (index into the motor-speed command, rad/s).",
        "turningDirection from the model's torque sign (Gazebo: torque = -dir*momentConstant*thrust about z up, "
        "ccw = +1, the physical spin seen from above like params.yaml's): "
        + ", ".join(f"rotor {r.id} ({r.spin} in params.yaml) -> {turning_direction(r)}" for r in m.rotors),
        "rotorDragCoefficient, rollingMomentCoefficient = 0: not identified (DEFAULTED); thesis model has no drag.",
        f"rotorVelocitySlowdownSim = {slowdown:g} (DEFAULTED; only slows the visual joint, forces use the real speed).",
        f"Rotor links: {rotor_mass:g} kg each (DEFAULTED), inertia of a 2r rod averaged over its angle; the base link "
        "carries the rest, so the assembly has params.yaml's mass and inertia about the CG.",
        "Collision/visual geometry: placeholder boxes and discs (no CAD).",
    ] + _axis_extra(m) + _tilt_extra(m) + ([] if m.yaw_authority() else [
        "PX4's stock multicopter mixers cannot fly this vehicle (no yaw authority without tilting).",
    ])


def _axis_extra(m: Model) -> list[str]:
    off = [r for r in m.rotors if not r.default_axis]
    if not off:
        return []
    return ["THRUST AXES (params.yaml motors.<i>.thrust_axis): the rotor link's +z, which the plugins push along, is "
            "the thrust axis: " + "; ".join(f"rotor {r.id} {_vec(r.axis_flu)} (FLU)" for r in off) + "."]


def _tilt_extra(m: Model) -> list[str]:
    t = m.tilt
    if t is None:
        return ["TILT: none (no vehicle.tilt in params.yaml): every rotor joint is on base_link."]
    lt, lp = t.limits("theta"), t.limits("phi")
    return [
        f"TILT JOINTS (rotors {', '.join(t.rotors)}): tilt_theta_<i> base_link -> swivel_arm_<i>, axis 0 -1 0 (body FRD +y), "
        f"limits [{lt[0]!r}, {lt[1]!r}] rad; tilt_phi_<i> swivel_arm_<i> -> motor_tube_<i>, axis 1 0 0 (the arm's x), "
        f"limits [{lp[0]!r}, {lp[1]!r}] rad ({t.theta_range.status}, {t.phi_range.status}: mechanical range within "
        f"the servo travel); velocity {t.velocity!r} rad/s = servo no-load speed ({t.servo['rate_limit'].status}); "
        f"effort {t.effort!r} N*m = servo stall torque ({t.servo['stall_torque'].status}).",
        f"Tilt links: {DEFAULT_TILT_LINK_MASS:g} kg each (DEFAULTED), sphere inertia r = {TILT_LINK_RADIUS:g} m; hub "
        f"offset {[float(x) for x in t.hub_offset.value]} m rotor frame ({t.hub_offset.status}). No servo controller is attached: "
        f"add a joint position controller (gz-sim JointPositionController) with the servo's lag tau = "
        f"{float(t.servo['time_constant'].value):g} s ({t.servo['time_constant'].status}).",
    ]


def _tilt_chain(kind: str, model, m: Model, r) -> str:
    """swivel_arm_<i>, motor_tube_<i> and the two tilt joints of rotor ``r``; returns the rotor's parent link."""
    t = m.tilt
    p = np.asarray(r.position_flu, float)
    mt = DEFAULT_TILT_LINK_MASS
    parent = "base_link"
    for link_name, jname, axis, which in ((f"swivel_arm_{r.id}", f"tilt_theta_{r.id}", "0 -1 0", "theta"),
                                          (f"motor_tube_{r.id}", f"tilt_phi_{r.id}", "1 0 0", "phi")):
        link = _sub(model, "link", name=link_name)
        _sub(link, "pose", _vec(list(p) + [0, 0, 0]))
        inert = _sub(link, "inertial")
        _sub(inert, "mass", mt)
        ie = _sub(inert, "inertia")
        Il = tilt_link_inertia(mt)
        for tag, (i, j) in (("ixx", (0, 0)), ("ixy", (0, 1)), ("ixz", (0, 2)), ("iyy", (1, 1)), ("iyz", (1, 2)),
                            ("izz", (2, 2))):
            _sub(ie, tag, Il[i, j])
        j = _sub(model, "joint", name=jname, type="revolute")
        _sub(j, "child", link_name)
        _sub(j, "parent", parent)
        ax = _sub(j, "axis")
        _sub(ax, "xyz", axis)
        lo, hi = t.limits(which)
        lim = _sub(ax, "limit")
        _sub(lim, "lower", lo)
        _sub(lim, "upper", hi)
        _sub(lim, "effort", t.effort)
        _sub(lim, "velocity", t.velocity)
        if kind == "gazebo":
            _sub(ax, "use_parent_model_frame", "1")
        parent = link_name
    return parent


def model_sdf(kind: str, m: Model, rotor_mass: float = DEFAULT_ROTOR_MASS,
              slowdown: float = DEFAULT_SLOWDOWN) -> str:
    """The complete ``model.sdf`` text.

    Parameters
    ----------
    kind : str
        'gazebo' (Gazebo Classic) or 'gz' (Gazebo Sim / PX4 gz).
    m : Model
        The exported model (SI).
    rotor_mass : float
        Mass of one rotor link [kg].
    slowdown : float
        ``rotorVelocitySlowdownSim`` (visual joint speed only) [1].
    """
    k = KINDS[kind]
    radius = m.v("prop_radius", 0.1)
    mb, com, Ib, Ir = split_mass(m, rotor_mass, radius)
    sdf = ET.Element("sdf", {"version": k["sdf"]})
    model = _sub(sdf, "model", name=m.name)
    base = _sub(model, "link", name="base_link")
    inert = _sub(base, "inertial")
    _sub(inert, "pose", _vec(list(com) + [0, 0, 0]))
    _sub(inert, "mass", mb)
    ie = _sub(inert, "inertia")
    for tag, (i, j) in (("ixx", (0, 0)), ("ixy", (0, 1)), ("ixz", (0, 2)), ("iyy", (1, 1)), ("iyz", (1, 2)),
                        ("izz", (2, 2))):
        _sub(ie, tag, Ib[i, j])
    h = 2 * m.v("cg_height", 0.05)
    for tag in ("collision", "visual"):
        e = _sub(base, tag, name=f"base_link_{tag}")
        _sub(_sub(_sub(e, "geometry"), "box"), "size", _vec([0.2, 0.2, h]))
    for idx, r in enumerate(m.rotors):
        parent = _tilt_chain(kind, model, m, r) if m.tilt is not None and r.id in m.tilt.rotors else "base_link"
        link = _sub(model, "link", name=f"rotor_{r.id}")
        _sub(link, "pose", _vec(list(rotor_hub_flu(m, r)) + list(axis_rpy(r.axis_flu))))
        ri = _sub(link, "inertial")
        _sub(ri, "mass", rotor_mass)
        rie = _sub(ri, "inertia")
        for tag, (i, j) in (("ixx", (0, 0)), ("ixy", (0, 1)), ("ixz", (0, 2)), ("iyy", (1, 1)), ("iyz", (1, 2)),
                            ("izz", (2, 2))):
            _sub(rie, tag, Ir[i, j])
        vis = _sub(link, "visual", name=f"rotor_{r.id}_visual")
        cyl = _sub(_sub(vis, "geometry"), "cylinder")
        _sub(cyl, "radius", radius)
        _sub(cyl, "length", 0.005)
        j = _sub(model, "joint", name=f"rotor_{r.id}_joint", type="revolute")
        _sub(j, "child", f"rotor_{r.id}")
        _sub(j, "parent", parent)
        ax = _sub(j, "axis")
        # Classic reads the axis in the model frame (use_parent_model_frame), gz-sim in the rotor link's
        _sub(ax, "xyz", _vec(r.axis_flu) if kind == "gazebo" and not r.default_axis else "0 0 1")
        lim = _sub(ax, "limit")
        _sub(lim, "lower", -1e16)
        _sub(lim, "upper", 1e16)
        dyn = _sub(ax, "dynamics")
        _sub(dyn, "spring_reference", 0.0)
        _sub(dyn, "spring_stiffness", 0.0)
        if kind == "gazebo":
            _sub(ax, "use_parent_model_frame", "1")
    for idx, r in enumerate(m.rotors):
        model.append(motor_plugin(kind, m, r, idx, slowdown))
    ET.indent(sdf, "  ")
    head = _comment_text(header_lines(m, k["fmt"], _frame(m), _extra(m, rotor_mass, slowdown)))
    return '<?xml version="1.0"?>\n<!--' + head + '-->\n' + ET.tostring(sdf, encoding="unicode") + "\n"


def plugins_xml(kind: str, m: Model, rotor_mass: float = DEFAULT_ROTOR_MASS,
                slowdown: float = DEFAULT_SLOWDOWN) -> str:
    """The motor ``<plugin>`` blocks alone, wrapped in ``<plugins>``: paste its children into a model.

    Parameters
    ----------
    kind : str
        'gazebo' (Gazebo Classic) or 'gz' (Gazebo Sim / PX4 gz).
    m : Model
        The exported model (SI).
    rotor_mass : float
        Mass of one rotor link [kg].
    slowdown : float
        ``rotorVelocitySlowdownSim`` (visual joint speed only) [1].
    """
    k = KINDS[kind]
    root = ET.Element("plugins")
    for idx, r in enumerate(m.rotors):
        root.append(motor_plugin(kind, m, r, idx, slowdown))
    ET.indent(root, "  ")
    head = _comment_text(header_lines(m, k["fmt"] + " motor plugins", _frame(m), _extra(m, rotor_mass, slowdown)
                                      + ["Paste the <plugin> children into your <model>; links rotor_<i>, joints "
                                         "rotor_<i>_joint must exist."]))
    return '<?xml version="1.0"?>\n<!--' + head + '-->\n' + ET.tostring(root, encoding="unicode") + "\n"


def model_config(kind: str, m: Model) -> str:
    """The ``model.config`` text of ``kind`` ('gazebo' or 'gz'): name, SDF file and version, params sha256.

    Parameters
    ----------
    kind : str
        'gazebo' (Gazebo Classic) or 'gz' (Gazebo Sim / PX4 gz).
    m : Model
        The exported model (SI).
    """
    k = KINDS[kind]
    root = ET.Element("model")
    _sub(root, "name", m.name)
    _sub(root, "version", "1.0")
    _sub(root, "sdf", "model.sdf", version=k["sdf"])
    a = _sub(root, "author")
    _sub(a, "name", "aliv3-ident export")
    _sub(a, "email", "none@example.invalid")
    _sub(root, "description", f"{m.name} from campaign {m.campaign}, params.yaml sha256 {m.params_sha256}")
    ET.indent(root, "  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def export_gazebo(kind: str, m: Model, settings: dict | None = None) -> tuple[dict[str, str], list[str]]:
    """Files of ``kind`` ('gazebo' or 'gz') relative to exports/, and warnings.

    Parameters
    ----------
    kind : str
        'gazebo' (Gazebo Classic) or 'gz' (Gazebo Sim / PX4 gz).
    m : Model
        The exported model (SI).
    settings : dict, optional
        bench.yaml ``settings.export`` (``rotor_mass_kg`` [kg], ``rotor_velocity_slowdown`` [1]).
    """
    settings = settings or {}
    need = require(m, kind) + ([] if "tau" in m.vals else ["actuator.time_constant"])
    if need:
        return {}, [f"{kind} export skipped: params.yaml lacks {', '.join(need)}"]
    rotor_mass = float(settings.get("rotor_mass_kg", DEFAULT_ROTOR_MASS))
    slowdown = float(settings.get("rotor_velocity_slowdown", DEFAULT_SLOWDOWN))
    sdf, config, plugins = file_paths(kind, m)
    files = {sdf: model_sdf(kind, m, rotor_mass, slowdown), config: model_config(kind, m),
             plugins: plugins_xml(kind, m, rotor_mass, slowdown)}
    warn = [] if "prop_radius" in m.vals else [f"{kind}: no propeller.radius; rotor discs drawn with r = 0.1 m"]
    return files, warn
