"""URDF export for gym-pybullet-drones (utiasDSL), whose parser reads elements by POSITION.

``BaseAviary._parseURDFParameters`` reads ``root[0]`` as ``<properties>`` (arm, kf, km, thrust2weight,
max_speed_kmh, gnd_eff_coeff, prop_radius, drag_coeff_xy, drag_coeff_z, dw_coeff_1..3),
``root[1]`` as base_link with ``[0]`` inertial (``[0][1]`` mass, ``[0][2]`` inertia) and ``[2]``
collision (``[2][0]`` origin, ``[2][1][0]`` cylinder radius/length).  ``_physics`` then applies rotor
i's thrust ``kf*rpm^2`` at link i (prop0..prop3, located by the prop link's inertial origin, since
PyBullet's link frame is its inertial frame) and the yaw torque, hard-coded as

    z_torque = -Q0 + Q1 - Q2 + Q3      (about body z up, Qi = km*rpm_i^2)

at link 4 (center_of_mass_link).  Its '+' model (cf2p) has prop0 +x, prop1 +y, prop2 -x, prop3 -y.
Our rotors map onto it geometrically: rotor i -> prop(i-1) (FLU: rotor 1 +x, 2 +y, 3 -x, 4 -y on the
ALIV3), which makes thrust, roll and pitch exact.  The hard-coded yaw torque gives opposite pairs the
same sign; the ALIV3 has ADJACENT pairs (1,4 and 2,3), so no mapping reproduces its yaw torque:
gym-pybullet-drones applies -Q1 + Q2 - Q3 + Q4 where the model has +Q1 - Q2 - Q3 + Q4 (FLU).  The torque
signs come from params.yaml's spins (seen from above) through sim.plant.params.spin_yaw_sign; URDF itself
has no spin field.

Any rotor count: N prop links prop0..prop(N-1), then center_of_mass_link (link N).  gym-pybullet-drones
itself is quadrotor-only (the file says so and warns for N != 4); PyBullet loads any N.  A rotor with a
``thrust_axis`` gets a prop link whose +z (its inertial origin's rpy) is that axis.

The tilt mechanism (only with params.yaml ``vehicle.tilt``) follows the prop and CoM links (so they keep
their indices; PyBullet numbers links depth-first in joint order): for each tilting rotor i,
``tilt_theta_<i>`` (revolute, base_link -> swivel_arm_<i>, axis 0 -1 0 = body FRD +y, joint angle
theta_i), ``tilt_phi_<i>`` (revolute, swivel_arm_<i> -> motor_tube_<i>, axis 1 0 0 = the turned arm's x,
angle phi_i) and ``rotor_<i>_hub`` (fixed, at the hub offset): the hub link's +z is the tilted thrust
axis.  Limits: the mechanical range within the servo travel, velocity = servo speed, effort = servo
stall torque.  The tilt links are massless (the base carries the whole vehicle, as gym-pybullet-drones'
parser expects); gym-pybullet-drones' own physics keeps pushing at prop1/prop3, i.e. untilted.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from aliv3_ident.export.gazebo import axis_rpy
from aliv3_ident.export.model import RPM, Model, header_lines, require


def file_name(m: Model) -> str:
    """``urdf/<campaign stem>.urdf``.

    Parameters
    ----------
    m : Model
        The model (its ``stem``).
    """
    return f"urdf/{m.stem}.urdf"


def _frame(m: Model) -> str:
    return (f"PyBullet/gym-pybullet-drones: world z up, body FLU: {m.axes_text(True)}, z up, origin at "
            "the CG; converted from our FRD with C = diag(1, -1, -1).")
GPD_G = 9.8                       # gym-pybullet-drones' BaseAviary.G
GPD_YAW_SIGNS = (-1, 1, -1, 1)    # its hard-coded z_torque signs for props 0..3 (about z up)
GPD_PLUS_LAYOUT = ((1, 0), (0, 1), (-1, 0), (0, -1))   # cf2p prop directions (FLU)
DEFAULTS = {  # gym-pybullet-drones' cf2x/cf2p values, NOT identified for this vehicle
    "max_speed_kmh": 30.0, "gnd_eff_coeff": 11.36859, "dw_coeff_1": 2267.18, "dw_coeff_2": 0.16,
    "dw_coeff_3": -0.11}


def _f(x) -> str:
    x = float(x)
    return "0" if x == 0 else repr(x)


def _sub(parent, tag, **attrib):
    return ET.SubElement(parent, tag, {k: v if isinstance(v, str) else _f(v) for k, v in attrib.items()})


def properties(m: Model) -> dict:
    """The ``<properties>`` attributes as gym-pybullet-drones expects them.

    SI except the rpm-based ``kf`` = K_T*(2*pi/60)^2 [N/rpm^2] and ``km`` = K_Q*(2*pi/60)^2
    [N*m/rpm^2] (converted here, from the model's rad/s-based K_T, K_Q); ``thrust2weight`` uses the
    slowest rotor's top speed in rpm and gym-pybullet-drones' g = 9.8 m/s^2.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    rpm_max = min(r.omega_max.value for r in m.rotors) / RPM
    kf = m.v("K_T") * RPM ** 2
    km = m.v("K_Q") * RPM ** 2
    drag = np.asarray(m.v("drag"), float)
    return {"arm": m.v("arm_length"), "kf": kf, "km": km,
            "thrust2weight": len(m.rotors) * kf * rpm_max ** 2 / (GPD_G * m.v("mass")),
            "max_speed_kmh": DEFAULTS["max_speed_kmh"], "gnd_eff_coeff": DEFAULTS["gnd_eff_coeff"],
            "prop_radius": m.v("prop_radius", 0.1),
            "drag_coeff_xy": 0.0 if not np.any(drag) else float(np.mean(drag[:2])),
            "drag_coeff_z": 0.0 if not np.any(drag) else float(drag[2]),
            "dw_coeff_1": DEFAULTS["dw_coeff_1"], "dw_coeff_2": DEFAULTS["dw_coeff_2"],
            "dw_coeff_3": DEFAULTS["dw_coeff_3"]}


def yaw_mismatch(m: Model) -> list[str]:
    """Rotor ids whose yaw-torque sign gym-pybullet-drones gets wrong with the mapping rotor i -> prop(i-1).

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    if len(m.rotors) != len(GPD_YAW_SIGNS):
        return [r.id for r in m.rotors]
    return [r.id for r, s in zip(m.rotors, GPD_YAW_SIGNS) if int(r.yaw_sign_flu) != s]


def _massless(link):
    li = _sub(link, "inertial")
    _sub(li, "origin", rpy="0 0 0", xyz="0 0 0")
    _sub(li, "mass", value=0.0)
    _sub(li, "inertia", ixx=0.0, ixy=0.0, ixz=0.0, iyy=0.0, iyz=0.0, izz=0.0)


def _tilt_chain(robot, m: Model) -> None:
    """swivel_arm_<i> / motor_tube_<i> / rotor_<i>_hub links and the two revolute tilt joints per tilting rotor."""
    t = m.tilt
    for r in m.rotors:
        if r.id not in t.rotors:
            continue
        parent, origin = "base_link", " ".join(_f(x) for x in r.position_flu)
        for link_name, jname, axis, which in ((f"swivel_arm_{r.id}", f"tilt_theta_{r.id}", "0 -1 0", "theta"),
                                              (f"motor_tube_{r.id}", f"tilt_phi_{r.id}", "1 0 0", "phi")):
            _massless(_sub(robot, "link", name=link_name))
            j = _sub(robot, "joint", name=jname, type="revolute")
            _sub(j, "parent", link=parent)
            _sub(j, "child", link=link_name)
            _sub(j, "origin", rpy="0 0 0", xyz=origin)
            _sub(j, "axis", xyz=axis)
            lo, hi = t.limits(which)
            _sub(j, "limit", lower=lo, upper=hi, effort=t.effort, velocity=t.velocity)
            parent, origin = link_name, "0 0 0"
        _massless(_sub(robot, "link", name=f"rotor_{r.id}_hub"))
        j = _sub(robot, "joint", name=f"rotor_{r.id}_hub_joint", type="fixed")
        _sub(j, "parent", link=parent)
        _sub(j, "child", link=f"rotor_{r.id}_hub")
        _sub(j, "origin", rpy="0 0 0", xyz=" ".join(_f(x) for x in t.hub_offset_flu))


def _tilt_lines(m: Model) -> list[str]:
    t = m.tilt
    if t is None:
        return ["TILT: none (no vehicle.tilt in params.yaml)."]
    lt, lp = t.limits("theta"), t.limits("phi")
    return [f"TILT JOINTS (rotors {', '.join(t.rotors)}): tilt_theta_<i> base_link -> swivel_arm_<i> axis 0 -1 0 "
            f"(body FRD +y) [{lt[0]!r}, {lt[1]!r}] rad; tilt_phi_<i> swivel_arm_<i> -> motor_tube_<i> axis 1 0 0 "
            f"[{lp[0]!r}, {lp[1]!r}] rad; rotor_<i>_hub fixed at the hub offset; velocity {t.velocity!r} rad/s "
            f"(servo speed, {t.servo['rate_limit'].status}), effort {t.effort!r} N*m (servo stall torque, "
            f"{t.servo['stall_torque'].status}). Links {len(m.rotors) + 1}.. (after center_of_mass_link); massless. "
            "gym-pybullet-drones applies thrust at prop links (untilted): to fly tilted, apply rotor i's thrust "
            "along +z of rotor_<i>_hub."]


def _robot(m: Model) -> ET.Element:
    """The ``<robot>`` tree in gym-pybullet-drones' element order (properties, base_link, prop0..prop(n-1),
    center_of_mass_link, then the tilt chains)."""
    l = m.v("arm_length")
    I = m.inertia_flu
    robot = ET.Element("robot", {"name": m.name})
    _sub(robot, "properties", **properties(m))
    base = _sub(robot, "link", name="base_link")
    inert = _sub(base, "inertial")
    _sub(inert, "origin", rpy="0 0 0", xyz="0 0 0")
    _sub(inert, "mass", value=m.v("mass"))
    _sub(inert, "inertia", ixx=I[0, 0], ixy=I[0, 1], ixz=I[0, 2], iyy=I[1, 1], iyz=I[1, 2], izz=I[2, 2])
    h = 2 * m.v("cg_height", 0.05)
    span = l + m.v("prop_radius", 0.1)
    vis = _sub(base, "visual")
    _sub(vis, "origin", rpy="0 0 0", xyz="0 0 0")
    _sub(_sub(vis, "geometry"), "box", size=f"{_f(2 * l)} {_f(0.04)} {_f(0.02)}")
    mat = _sub(vis, "material", name="grey")
    _sub(mat, "color", rgba="0.5 0.5 0.5 1")
    col = _sub(base, "collision")
    _sub(col, "origin", rpy="0 0 0", xyz="0 0 0")
    _sub(_sub(col, "geometry"), "cylinder", radius=span, length=h)
    for i, r in enumerate(m.rotors):
        link = _sub(robot, "link", name=f"prop{i}_link")
        li = _sub(link, "inertial")
        rpy = "0 0 0" if r.default_axis else " ".join(_f(x) for x in axis_rpy(r.axis_flu))
        _sub(li, "origin", rpy=rpy, xyz=" ".join(_f(x) for x in r.position_flu))
        _sub(li, "mass", value=0.0)
        _sub(li, "inertia", ixx=0.0, ixy=0.0, ixz=0.0, iyy=0.0, iyz=0.0, izz=0.0)
        j = _sub(robot, "joint", name=f"prop{i}_joint", type="fixed")
        _sub(j, "parent", link="base_link")
        _sub(j, "child", link=f"prop{i}_link")
    link = _sub(robot, "link", name="center_of_mass_link")
    li = _sub(link, "inertial")
    _sub(li, "origin", rpy="0 0 0", xyz="0 0 0")
    _sub(li, "mass", value=0.0)
    _sub(li, "inertia", ixx=0.0, ixy=0.0, ixz=0.0, iyy=0.0, iyz=0.0, izz=0.0)
    j = _sub(robot, "joint", name="center_of_mass_joint", type="fixed")
    _sub(j, "parent", link="base_link")
    _sub(j, "child", link="center_of_mass_link")
    if m.tilt is not None:
        _tilt_chain(robot, m)
    ET.indent(robot, "  ")
    return robot


def _extra(m: Model, bad: list[str]) -> list[str]:
    n = len(m.rotors)
    rpm_max = min(r.omega_max.value for r in m.rotors) / RPM
    if n == 4:
        yaw = ("YAW: gym-pybullet-drones hard-codes z_torque = -Q0 + Q1 - Q2 + Q3 (opposite rotors alike); this "
               "vehicle's yaw torque (FLU) is " + " ".join(f"{'+' if r.yaw_sign_flu > 0 else '-'}Q{r.id}" for r in m.rotors)
               + (f": the sign is WRONG for rotor(s) {', '.join(bad)} in gym-pybullet-drones (not representable)."
                  if bad else ": representable."))
    else:
        yaw = (f"ROTOR COUNT: gym-pybullet-drones is quadrotor-only (4 prop links, z_torque of 4 rotors hard-coded): "
               f"it cannot fly these {n} rotors; PyBullet loads the file (apply rotor i's thrust K_T w^2 along +z "
               "of prop(i-1)_link). Yaw torque (FLU): "
               + " ".join(f"{'+' if r.yaw_sign_flu > 0 else '-'}Q{r.id}" for r in m.rotors) + ".")
    axes = [r for r in m.rotors if not r.default_axis]
    return [
        "ELEMENT ORDER matters: gym-pybullet-drones reads properties, base_link (inertial, visual, collision), "
        f"prop0..prop{n - 1}, center_of_mass_link by position.",
        "ROTOR MAPPING: " + ", ".join(f"rotor {r.id} -> prop{i}_link (link {i})" for i, r in enumerate(m.rotors))
        + f"; center_of_mass_link is link {n}.",
        "kf = K_T*(2*pi/60)^2 [N/rpm^2], km = K_Q*(2*pi/60)^2 [N*m/rpm^2]; arm [m]; prop_radius [m].",
        f"thrust2weight = {n}*kf*rpm_max^2/(9.8*mass) with rpm_max = {rpm_max:.1f} rpm, the slowest motor's top speed "
        "(DERIVED: RPM/V line at PWM max, nominal voltage); gym-pybullet-drones uses g = 9.8.",
        "DEFAULTED (not identified, gym-pybullet-drones cf2x values): max_speed_kmh, gnd_eff_coeff, dw_coeff_1..3; "
        "drag_coeff_xy = drag_coeff_z = 0 (thesis: no drag) unless params.yaml has drag.",
        "Base link carries the total mass and inertia (prop links are massless, as in gym-pybullet-drones).",
        yaw,
        "Collision cylinder: radius = arm + prop radius, length = 2*cg_height (placeholder geometry).",
        "SPINS (seen from above, params.yaml): " + ", ".join(f"rotor {r.id} {r.spin}" for r in m.rotors) + ".",
    ] + ([("THRUST AXES: the prop link's +z is the rotor's thrust axis (params.yaml motors.<i>.thrust_axis): "
           + "; ".join(f"rotor {r.id} " + " ".join(_f(x) for x in r.axis_flu) + " (FLU)" for r in axes)
           + "; gym-pybullet-drones pushes along +z of the prop links.")] if axes else []) + _tilt_lines(m)


def export_urdf(m: Model) -> tuple[dict[str, str], list[str]]:
    """``({'urdf/<stem>.urdf': text}, warnings)``; ``({}, [reason])`` when params.yaml lacks essentials.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    need = require(m, "urdf")
    if need:
        return {}, [f"urdf export skipped: params.yaml lacks {', '.join(need)}"]
    warn = []
    n = len(m.rotors)
    l = m.v("arm_length")
    if n != 4:
        warn.append(f"urdf: gym-pybullet-drones is quadrotor-only and cannot fly these {n} rotors; PyBullet loads "
                    "the file")
    for r, (dx, dy) in zip(m.rotors if n == 4 else [], GPD_PLUS_LAYOUT):
        if not np.allclose(r.position_flu, [dx * l, dy * l, 0.0], atol=1e-3 * l):
            warn.append(f"urdf: rotor {r.id} is not at the '+' position gym-pybullet-drones' DYN mode assumes; "
                        "PYB modes use the link positions and stay correct")
            break
    bad = yaw_mismatch(m)
    if bad and n == 4:
        warn.append(f"urdf: gym-pybullet-drones' hard-coded yaw torque has the wrong sign for rotor(s) {', '.join(bad)}")
    robot = _robot(m)
    head = "\n".join("  " + s.replace("--", "- -")
                     for s in header_lines(m, "URDF (gym-pybullet-drones)", _frame(m), _extra(m, bad)))
    text = '<?xml version="1.0" ?>\n<!--\n' + head + '\n-->\n' + ET.tostring(robot, encoding="unicode") + "\n"
    return {file_name(m): text}, warn
