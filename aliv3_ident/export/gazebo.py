"""Gazebo exports: PX4's Gazebo Classic motor model and gz-sim's MulticopterMotorModel.

Both plugins (read in PX4-SITL_gazebo-classic ``src/gazebo_motor_model.cpp`` and gz-sim
``src/systems/multicopter_motor_model/MulticopterMotorModel.cc``) compute, per rotor link,

    thrust  = motorConstant * w^2                 along the rotor link's +z (up)
    torque  = -turningDirection * momentConstant * thrust   about the rotor z, on the parent link
    w       : first-order filter of the command (timeConstantUp/Down), command capped at maxRotVelocity

with turningDirection ccw = +1, cw = -1.  So motorConstant = K_T (N/(rad/s)^2), momentConstant =
K_Q/K_T (m), and the direction is chosen from the MODEL's torque sign: a rotor whose torque about body
z-up is +Q (params.yaml's 'ccw', yaw_sign -1 about z down) is written 'cw'.

Each model has a base link (the vehicle minus the rotors' share of mass and inertia, so that the
assembled model has params.yaml's total mass and inertia about the CG) and one revolute rotor link
per rotor.  World z up, body FLU: positions and inertia are converted with C = diag(1, -1, -1).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from aliv3_ident.export.model import Model, header_lines, require

FRAME = ("Gazebo: world z up (ENU), model/body FLU: x -> rotor 1, y -> rotor 2 (left), z up, origin at the CG; "
         "converted from our FRD with C = diag(1, -1, -1).")
DEFAULT_ROTOR_MASS = 0.010      # kg per rotor (propeller + spinning bell), not identified
DEFAULT_SLOWDOWN = 10.0         # PX4/gz default rotorVelocitySlowdownSim (visual joint speed only)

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
    Izz = m r^2/3, Ixx = Iyy = m r^2/6."""
    return np.diag([mass * radius ** 2 / 6, mass * radius ** 2 / 6, mass * radius ** 2 / 3])


def split_mass(m: Model, rotor_mass: float, radius: float):
    """Base link = vehicle minus rotors (FLU).

    Returns ``(base_mass, base_com, base_inertia_about_com, rotor_inertia)``; the base inertia plus the
    rotors' (own + parallel-axis terms) equals params.yaml's inertia about the CG (the origin).
    """
    M = m.v("mass")
    n = len(m.rotors)
    mb = M - n * rotor_mass
    if mb <= 0:
        raise ValueError(f"rotor mass {rotor_mass} kg x {n} is not below the vehicle mass {M} kg")
    P = np.array([r.position_flu for r in m.rotors])
    com = -rotor_mass * P.sum(axis=0) / mb            # total CG at the origin
    Ir = rotor_inertia(rotor_mass, radius)
    I = m.inertia_flu.copy()
    for p in P:
        I -= Ir + rotor_mass * (p @ p * np.eye(3) - np.outer(p, p))
    I -= mb * (com @ com * np.eye(3) - np.outer(com, com))   # about the base's own CG
    if np.any(np.linalg.eigvalsh(I) <= 0):
        raise ValueError("the rotors' share leaves a base-link inertia that is not positive definite; "
                         "lower settings.export.rotor_mass_kg")
    return mb, com, I, Ir


def turning_direction(r) -> str:
    """'ccw' (Gazebo +1) when the model's rotor torque about z up is -Q, else 'cw'."""
    return "ccw" if r.yaw_sign_flu < 0 else "cw"


def motor_plugin(kind: str, m: Model, r, index: int, slowdown: float = DEFAULT_SLOWDOWN) -> ET.Element:
    """One motor-model ``<plugin>`` element for rotor ``r`` (motor index ``index``, 0-based)."""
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
        "ccw = +1): " + ", ".join(f"rotor {r.id} ({r.spin} in params.yaml) -> {turning_direction(r)}" for r in m.rotors),
        "rotorDragCoefficient, rollingMomentCoefficient = 0: not identified (DEFAULTED); thesis model has no drag.",
        f"rotorVelocitySlowdownSim = {slowdown:g} (DEFAULTED; only slows the visual joint, forces use the real speed).",
        f"Rotor links: {rotor_mass:g} kg each (DEFAULTED), inertia of a 2r rod averaged over its angle; the base link "
        "carries the rest, so the assembly has params.yaml's mass and inertia about the CG.",
        "Collision/visual geometry: placeholder boxes and discs (no CAD).",
        "PX4's stock multicopter mixers cannot fly this vehicle (no yaw authority without tilting).",
    ]


def model_sdf(kind: str, m: Model, rotor_mass: float = DEFAULT_ROTOR_MASS,
              slowdown: float = DEFAULT_SLOWDOWN) -> str:
    """The complete ``model.sdf`` text."""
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
        link = _sub(model, "link", name=f"rotor_{r.id}")
        _sub(link, "pose", _vec(list(r.position_flu) + [0, 0, 0]))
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
        _sub(j, "parent", "base_link")
        ax = _sub(j, "axis")
        _sub(ax, "xyz", "0 0 1")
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
    head = _comment_text(header_lines(m, k["fmt"], FRAME, _extra(m, rotor_mass, slowdown)))
    return '<?xml version="1.0"?>\n<!--' + head + '-->\n' + ET.tostring(sdf, encoding="unicode") + "\n"


def plugins_xml(kind: str, m: Model, rotor_mass: float = DEFAULT_ROTOR_MASS,
                slowdown: float = DEFAULT_SLOWDOWN) -> str:
    """The motor ``<plugin>`` blocks alone, wrapped in ``<plugins>``: paste its children into a model."""
    k = KINDS[kind]
    root = ET.Element("plugins")
    for idx, r in enumerate(m.rotors):
        root.append(motor_plugin(kind, m, r, idx, slowdown))
    ET.indent(root, "  ")
    head = _comment_text(header_lines(m, k["fmt"] + " motor plugins", FRAME, _extra(m, rotor_mass, slowdown)
                                      + ["Paste the <plugin> children into your <model>; links rotor_<i>, joints "
                                         "rotor_<i>_joint must exist."]))
    return '<?xml version="1.0"?>\n<!--' + head + '-->\n' + ET.tostring(root, encoding="unicode") + "\n"


def model_config(kind: str, m: Model) -> str:
    """The ``model.config`` text of ``kind`` ('gazebo' or 'gz'): name, SDF file and version, params sha256."""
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
    """Files of ``kind`` ('gazebo' or 'gz') relative to exports/, and warnings."""
    settings = settings or {}
    need = require(m, kind) + ([] if "tau" in m.vals else ["actuator.time_constant"])
    if need:
        return {}, [f"{kind} export skipped: params.yaml lacks {', '.join(need)}"]
    rotor_mass = float(settings.get("rotor_mass_kg", DEFAULT_ROTOR_MASS))
    slowdown = float(settings.get("rotor_velocity_slowdown", DEFAULT_SLOWDOWN))
    d = KINDS[kind]["dir"]
    files = {f"{d}/{m.name}/model.sdf": model_sdf(kind, m, rotor_mass, slowdown),
             f"{d}/{m.name}/model.config": model_config(kind, m),
             f"{d}/{m.name}_motor_plugins.xml": plugins_xml(kind, m, rotor_mass, slowdown)}
    warn = [] if "prop_radius" in m.vals else [f"{kind}: no propeller.radius; rotor discs drawn with r = 0.1 m"]
    return files, warn
