"""RotorPy export: a Python module with RotorPy's ``quad_params`` dict (rotorpy 3.x).

RotorPy's conventions, read in its source (``rotorpy/vehicles/multirotor.py``, ``sensors/imu.py``):

* world z up, body x forward, y left, z up (FLU); thrust ``k_eta*w^2`` along body +z;
* rotor i's yaw torque about body +z is ``rotor_directions[i] * k_m * w_i^2`` (RotorPy: "the direction
  of the torque", not of the spin)  -> we write ``rotor_directions = -yaw_sign`` (our yaw_sign, from the
  spin seen from above by sim.plant.params.spin_yaw_sign, is about FRD z, down): a ccw rotor gets -1, a cw
  rotor +1, which keeps the model's torques;
* no tilting rotors: RotorPy's rotors are fixed to the body, so the export is the untilted model
  (theta_i = phi_i = 0) and says so (``quad_params['tilt'] = False``, ``TILT_MODELLED``);
* motors: first-order lag ``dw/dt = (w_cmd - w)/tau_m``, speeds clipped to
  [rotor_speed_min, rotor_speed_max];
* parasitic drag ``-|v| diag(c_D) v`` (quadratic), rotor drag ``-w k_d v`` per rotor;
* IMU: per-sample sigma = ``noise_density * sqrt(sampling_rate/2)``; our sigma = sqrt(Pow f_s), so
  ``noise_density = sqrt(2 Pow)`` (docs/numerics.md).  Its accelerometer reads the specific force
  R^T(a - g) (+9.81 up at rest); the thesis's accelerometer model is the negative of that (FRD).

RotorPy's ``Multirotor`` and ``SE3Control`` constructors invert the rotor-to-wrench (mixer) matrix,
singular for the ALIV3 (yaw is not independently controllable with the adjacent pairs 1,4 and 2,3):
depending on rounding, ``np.linalg.inv`` raises ``LinAlgError: Singular matrix`` or returns gains of
~1e17.  The module's ``make_multirotor()`` builds a Multirotor with the pseudo-inverse instead; only
``cmd_motor_speeds``/``cmd_motor_thrusts`` are physical for it.
"""

from __future__ import annotations

import numpy as np

from aliv3_ident.export.model import NOISE_SETS, C_FLU, Model, header_lines, hover_speed, require, rotorpy_density

FILE = "rotorpy_aliv3.py"
FRAME = ("RotorPy: world z up (our NED -> north, west, up), body FLU: x -> rotor 1, y -> rotor 2 (left), "
         "z up; from our FRD with C = diag(1, -1, -1): r_FLU = C r_FRD, I_FLU = C I_FRD C^T.")


def _py(x) -> str:
    """Python literal of a number / vector / matrix (numpy arrays written as np.array)."""
    a = np.asarray(x, float)
    if a.ndim == 0:
        v = float(a)
        return repr(v) if v != 0 else "0.0"
    if a.ndim == 1:
        return "np.array([" + ", ".join(_py(v) for v in a) + "])"
    return "np.array([" + ", ".join("[" + ", ".join(_py(v) for v in row) + "]" for row in a) + "])"


def quad_params_dict(m: Model) -> tuple[dict, dict, list[str]]:
    """RotorPy ``quad_params`` (numpy values), comments per key and warnings.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    I = m.inertia_flu
    n = len(m.rotors)
    w_max = [r.omega_max.value for r in m.rotors]
    q: dict = {}
    c: dict = {}
    warn: list[str] = []

    def put(k, v, comment):
        q[k] = v
        c[k] = comment

    put("mass", m.v("mass"), f"kg ({m.vals['mass'].tag()})")
    st_I = m.vals["inertia"].status
    for k, (i, j) in (("Ixx", (0, 0)), ("Iyy", (1, 1)), ("Izz", (2, 2)), ("Ixy", (0, 1)), ("Iyz", (1, 2)),
                      ("Ixz", (0, 2))):
        put(k, float(I[i, j]), f"kg*m^2, body FLU ({st_I if i == j else m.vals['inertia'].note or st_I})")
    put("num_rotors", n, "")
    if "prop_radius" in m.vals:
        put("rotor_radius", m.v("prop_radius"), f"m ({m.vals['prop_radius'].tag()})")
    put("rotor_pos", {f"r{r.id}": r.position_flu for r in m.rotors},
        "m, body FLU, key order = rotor order 1..n (motors.<i>.position converted with C)")
    put("rotor_directions", np.array([r.yaw_sign_flu for r in m.rotors], float),
        "sign of each rotor's yaw torque about body +z (up) = -yaw_sign of params.yaml (keeps Mz)")
    put("rI", C_FLU @ np.asarray(m.v("accelerometer_position"), float),
        f"m, IMU position, body FLU ({m.vals['accelerometer_position'].status})")
    drag = np.asarray(m.v("drag"), float)
    for k in ("c_Dx", "c_Dy", "c_Dz"):
        put(k, 0.0, "N/(m/s)^2 parasitic (quadratic) drag: not identified -> 0 (DEFAULTED)")
    w0 = hover_speed(m)
    if np.any(drag != 0):
        kd = float(np.mean(drag[:2])) / (n * w0)
        kz = float(drag[2]) / (n * w0)
        put("k_d", kd, "kg/rad: our linear drag d_xy/(n*w_hover) (DERIVED; exact only at hover speed)")
        put("k_z", kz, "kg/rad: our linear drag d_z/(n*w_hover) (DERIVED; exact only at hover speed)")
        if drag[0] != drag[1]:
            warn.append("RotorPy's rotor drag k_d is one value for x and y: the mean of drag x and y is used")
    else:
        put("k_d", 0.0, "kg/rad rotor drag (H force): not identified -> 0 (DEFAULTED)")
        put("k_z", 0.0, "kg/rad induced inflow: not identified -> 0 (DEFAULTED)")
    put("k_h", 0.0, "kg/m translational lift: not identified -> 0 (DEFAULTED)")
    put("k_flap", 0.0, "kg*m/rad flapping moment: not identified -> 0 (DEFAULTED)")
    put("k_eta", m.v("K_T"), f"N/(rad/s)^2 thrust constant K_T ({m.vals['K_T'].tag()})")
    put("k_m", m.v("K_Q"), f"N*m/(rad/s)^2 torque constant K_Q ({m.vals['K_Q'].tag()})")
    if "tau" in m.vals:
        put("tau_m", m.v("tau"), f"s motor time constant ({m.vals['tau'].status.upper()}: not identified in the thesis)")
    else:
        put("tau_m", 0.05, "s motor time constant: not in params.yaml -> 0.05 (DEFAULTED)")
        warn.append("no actuator.time_constant in params.yaml: RotorPy tau_m defaulted to 0.05 s")
    put("rotor_speed_min", 0.0, "rad/s: below the PWM dead zone the rotor stops (slowest running speed "
        + ", ".join(f"{r.omega_dead_zone.value:.1f}" for r in m.rotors if r.omega_dead_zone) + " rad/s)")
    put("rotor_speed_max", float(min(w_max)),
        "rad/s: slowest motor's top speed (DERIVED: RPM/V line at pwm_max and nominal voltage; per rotor below)")
    put("motor_noise_std", 0.0, "rad/s: no motor-speed noise in our model")
    put("tilt", False, "NO TILT: RotorPy's rotors are fixed; rotors "
        + (", ".join(m.tilt.rotors) if m.tilt is not None else "2, 4")
        + " fly untilted (theta = phi = 0); tilt geometry and servo: MATLAB/JSON/SDF/URDF exports")
    if abs(m.v("gravity") - 9.81) > 1e-9:
        warn.append(f"RotorPy's Multirotor hard-codes g = 9.81 m/s^2; params.yaml has {m.v('gravity')}")
    return q, c, warn


def imu_dict(m: Model, noise_set: str) -> tuple[dict, dict]:
    """RotorPy ``Imu`` keyword arguments for ``noise_set`` and the densities of every set.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    noise_set : str
        The noise set to use (the first available one when absent).
    """
    fs = m.v("sample_rate")
    dens = {}
    for ns in NOISE_SETS:
        a = m.noise.get("accelerometer", {}).get(ns)
        g = m.noise.get("gyroscope", {}).get(ns)
        if a is not None and g is not None:
            dens[ns] = {"accel": rotorpy_density(a.value), "gyro": rotorpy_density(g.value)}
    if fs is None or not dens:
        return {}, dens
    ns = noise_set if noise_set in dens else next(iter(dens))
    kw = {"sampling_rate": float(fs),
          "p_BS": C_FLU @ np.asarray(m.v("accelerometer_position"), float),
          "R_BS": np.eye(3),
          "accelerometer_params": {"initial_bias": np.zeros(3), "noise_density": dens[ns]["accel"],
                                   "random_walk": np.zeros(3)},
          "gyroscope_params": {"initial_bias": np.zeros(3), "noise_density": dens[ns]["gyro"],
                               "random_walk": np.zeros(3)},
          "_set": ns}
    return kw, dens


_TEMPLATE = '''

def make_multirotor(initial_state=None, control_abstraction="cmd_motor_speeds", **kwargs):
    """A ``rotorpy.vehicles.multirotor.Multirotor`` of this vehicle.

    RotorPy's constructor inverts the rotor-to-wrench matrix, which is singular for this rotor layout
    (yaw is not independently controllable), so ``Multirotor(quad_params)`` raises LinAlgError or gets
    a mixer with ~1e17 gains (depending on rounding).  This builds it with placeholder rotor directions, then restores the real ones and replaces the mixer
    inverse with the pseudo-inverse.  Use control_abstraction 'cmd_motor_speeds' (or
    'cmd_motor_thrusts'); RotorPy's SE3Control cannot fly this vehicle.
    """
    from rotorpy.vehicles.multirotor import Multirotor

    n = quad_params["num_rotors"]
    params = dict(quad_params)
    params["rotor_directions"] = np.array([(-1.0) ** i for i in range(n)])
    if initial_state is None:
        initial_state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                         "w": np.zeros(3), "wind": np.zeros(3),
                         "rotor_speeds": np.full(n, HOVER_ROTOR_SPEED)}
    try:
        vehicle = Multirotor(params, initial_state=initial_state, control_abstraction=control_abstraction, **kwargs)
    except np.linalg.LinAlgError:  # placeholder still singular for an unusual layout
        params["rotor_pos"] = {k: v + 1e-9 * (i + 1) for i, (k, v) in enumerate(params["rotor_pos"].items())}
        vehicle = Multirotor(params, initial_state=initial_state, control_abstraction=control_abstraction, **kwargs)
        vehicle.rotor_pos = quad_params["rotor_pos"]
        vehicle.extract_geometry()
    vehicle.rotor_dir = np.array(quad_params["rotor_directions"], float)
    f_to_TM = np.array(vehicle.f_to_TM, float)
    f_to_TM[-1, :] = vehicle.k_m / vehicle.k_eta * vehicle.rotor_dir
    vehicle.f_to_TM = f_to_TM
    vehicle.TM_to_f = np.linalg.pinv(f_to_TM)
    return vehicle


def make_imu(noise_set=None):
    """A ``rotorpy.sensors.imu.Imu`` with this vehicle's sensor position and noise (``IMU_NOISE_SET``
    unless ``noise_set`` names another of IMU_NOISE_DENSITY)."""
    from rotorpy.sensors.imu import Imu

    kw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in imu_params.items()}
    if noise_set is not None:
        d = IMU_NOISE_DENSITY[noise_set]
        kw["accelerometer_params"]["noise_density"] = d["accel"]
        kw["gyroscope_params"]["noise_density"] = d["gyro"]
    return Imu(gravity_vector=np.array([0.0, 0.0, -9.81]), **kw)
'''


def export_rotorpy(m: Model) -> tuple[dict[str, str], list[str]]:
    """``({'rotorpy_aliv3.py': text}, warnings)``; ``({}, [reason])`` when params.yaml lacks essentials.

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    need = require(m, "rotorpy")
    if need:
        return {}, [f"rotorpy export skipped: params.yaml lacks {', '.join(need)}"]
    q, c, warn = quad_params_dict(m)
    imu, dens = imu_dict(m, m.noise_set)
    synthetic = sorted(f"{s_} {ns}" for s_ in ("accelerometer", "gyroscope")
                       for ns, v in m.noise.get(s_, {}).items() if v is not None and "synthetic" in (v.note or ""))
    syn_line = ("NOISE IS SYNTHETIC: params.yaml flags these noise powers synthetic (" + ", ".join(synthetic)
                + "): a round trip of logs generated from printed tables, not a measurement") if synthetic else ""
    extra = ([syn_line] if syn_line else []) + [
        "ROTORS: key r<i> is our rotor i; rotor_directions = sign of the torque about body z up = -yaw_sign "
        "(spin seen from above: ccw -> -1, cw -> +1): "
        + ", ".join(f"r{r.id} {r.spin} -> {int(r.yaw_sign_flu):+d}" for r in m.rotors) + ".",
        "MAX SPEED: per rotor from its RPM/V line at PWM max and nominal voltage (extrapolated beyond the "
        "fit range); rotor_speed_max is the slowest motor's; MIN: 0 (rotor stops below the dead zone).",
        "IMU noise_density = sqrt(2*Pow) (RotorPy draws sigma = density*sqrt(f_s/2) per sample); "
        f"imu_params use the '{imu.get('_set', m.noise_set)}' set.",
        "NO TILT: RotorPy has no tilting rotors; this is the untilted model (swivel arms at theta = phi = 0), "
        "quad_params['tilt'] = False. The tilt joints and servo are in the SDF/URDF/MATLAB/JSON exports.",
        "RotorPy's Multirotor(quad_params) inverts a singular mixer (no yaw authority without tilting): it "
        "raises LinAlgError or gets ~1e17 gains; use make_multirotor(). RotorPy's SE3Control cannot fly "
        "this vehicle (same singular mixer).",
    ]
    doc = "\n".join(header_lines(m, "RotorPy", FRAME, extra))
    L = ['"""' + doc.replace('"""', "'''").replace("\\", "/") + '\n"""', "import numpy as np", "",
         "quad_params = {"]
    for k, v in q.items():
        if isinstance(v, dict):
            L.append(f"    {k!r}: {{  # {c[k]}")
            for kk, vv in v.items():
                L.append(f"        {kk!r}: {_py(vv)},")
            L.append("    },")
        elif isinstance(v, bool):
            L.append(f"    {k!r}: {v!r},  # {c[k]}")
        elif isinstance(v, int):
            L.append(f"    {k!r}: {v},")
        else:
            L.append(f"    {k!r}: {_py(v)},  # {c[k]}")
    L.append("}")
    L.append("")
    L.append("ROTOR_SPEED_MAX_PER_ROTOR = " + _py([r.omega_max.value for r in m.rotors])
             + "  # rad/s, rotor 1..n (DERIVED from the RPM/V lines)")
    L.append(f"HOVER_ROTOR_SPEED = {_py(hover_speed(m))}  # rad/s, sqrt(m g / (n k_eta)) (DERIVED)")
    L.append("GRAVITY = " + _py(m.v("gravity")) + "  # m/s^2 of params.yaml (RotorPy uses 9.81)")
    L.append("TILT_MODELLED = False  # RotorPy cannot tilt rotors: the swivel arms stay at theta = phi = 0")
    L.append("")
    if imu:
        L.append(f"IMU_NOISE_SET = {imu['_set']!r}")
        L.append(f"IMU_NOISE_SYNTHETIC = {bool(synthetic)!r}" + ("  # " + syn_line if syn_line else
                                                               "  # noise powers identified from measured logs"))
        L.append("imu_params = {  # keyword arguments of rotorpy.sensors.imu.Imu; noise_density = sqrt(2*Pow)")
        L.append(f"    'sampling_rate': {_py(imu['sampling_rate'])},  # Hz (must be the rate the IMU is sampled at)")
        L.append(f"    'p_BS': {_py(imu['p_BS'])},  # m, IMU position, body FLU")
        L.append("    'R_BS': np.eye(3),")
        for key, unit in (("accelerometer_params", "m/s^2/sqrt(Hz)"), ("gyroscope_params", "rad/s/sqrt(Hz)")):
            d = imu[key]
            L.append(f"    {key!r}: {{'initial_bias': np.zeros(3), 'noise_density': {_py(d['noise_density'])},"
                     f" 'random_walk': np.zeros(3)}},  # {unit}")
        L.append("}")
        L.append("IMU_NOISE_DENSITY = {  # RotorPy noise_density [accel m/s^2/sqrt(Hz), gyro rad/s/sqrt(Hz)], body FLU axes")
        for ns, d in dens.items():
            L.append(f"    {ns!r}: {{'accel': {_py(d['accel'])}, 'gyro': {_py(d['gyro'])}}},")
        L.append("}")
    else:
        warn.append("rotorpy export: no sensor sample rate or accelerometer/gyroscope noise powers: no imu_params")
        L.append("imu_params = {}  # params.yaml has no sample rate / IMU noise powers")
        L.append("IMU_NOISE_DENSITY = {}")
        L.append("IMU_NOISE_SET = None")
    text = "\n".join(L) + "\n" + _TEMPLATE
    return {FILE: text}, warn
