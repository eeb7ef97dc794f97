"""RotorPy export: a Python module with RotorPy's ``quad_params`` dict (rotorpy 3.x).

RotorPy's conventions, read in its source (``rotorpy/vehicles/multirotor.py``, ``sensors/imu.py``):

* world z up, body x forward, y left, z up (FLU); thrust ``k_eta*w^2`` along body +z;
* rotor i's yaw torque about body +z is ``rotor_directions[i] * k_m * w_i^2`` (RotorPy: "the direction
  of the torque", not of the spin)  -> we write ``rotor_directions = -yaw_sign`` (our yaw_sign, from the
  spin seen from above by sim.plant.params.spin_yaw_sign, is about FRD z, down): a ccw rotor gets -1, a cw
  rotor +1, which keeps the model's torques;
* no tilting rotors, every thrust along body z: a vehicle with a ``vehicle.tilt`` block is exported
  untilted (theta_i = phi_i = 0) and says so (``quad_params['tilt'] = False``, ``TILT_MODELLED``); a rotor
  with a thrust axis off body z is not representable (the format is skipped);
* motors: first-order lag ``dw/dt = (w_cmd - w)/tau_m``, speeds clipped to
  [rotor_speed_min, rotor_speed_max];
* parasitic drag ``-|v| diag(c_D) v`` (quadratic), rotor drag ``-w k_d v`` per rotor;
* IMU: per-sample sigma = ``noise_density * sqrt(sampling_rate/2)``; our sigma = sqrt(Pow f_s), so
  ``noise_density = sqrt(2 Pow)`` (docs/numerics.md).  Its accelerometer reads the specific force
  R^T(a - g) (+9.81 up at rest); the thesis's accelerometer model is the negative of that (FRD).

Rotor count: ``Multirotor.compute_body_wrench`` sums any number of rotors, but RotorPy's ``Multirotor``
and ``SE3Control`` constructors invert the 4 x n rotor-to-wrench (mixer) matrix with ``np.linalg.inv``
(so n must be 4 and the layout must have independent yaw), and ``Multirotor._pack_state`` hard-codes a
state of 16 + 4 rotor speeds.  An X or '+' quadrotor with alternating spins is taken as it is.  For the
ALIV3 (yaw not independently controllable with the adjacent pairs 1,4 and 2,3) the mixer is singular:
depending on rounding, ``np.linalg.inv`` raises ``LinAlgError: Singular matrix`` or returns gains of
~1e17.  The module's ``make_multirotor()`` then builds the Multirotor on a placeholder quadrotor and
gives it the vehicle's rotors, the pseudo-inverse mixer and (n != 4) an n-rotor state vector;
``make_se3_control()`` does the same for SE3Control when the mixer has rank 4 (e.g. a hexacopter).
"""

from __future__ import annotations

import numpy as np

from aliv3_ident.export.model import NOISE_SETS, C_FLU, Model, header_lines, hover_speed, hover_speeds, require, rotorpy_density



def file_name(m: Model) -> str:
    """``rotorpy_<campaign stem>.py`` (an importable module name).

    Parameters
    ----------
    m : Model
        The model (its ``stem``).
    """
    return f"rotorpy_{m.stem}.py"


def _frame(m: Model) -> str:
    return (f"RotorPy: world z up (our NED -> north, west, up), body FLU: {m.axes_text(True)}, "
            "z up; from our FRD with C = diag(1, -1, -1): r_FLU = C r_FRD, I_FLU = C I_FRD C^T.")


def mixer_rank(m: Model) -> tuple[int, bool]:
    """Rank of RotorPy's 4 x n mixer of ``m`` and whether RotorPy can invert it (square and well conditioned).

    RotorPy's mixer [1; (r x z)_x; (r x z)_y; k_m/k_eta dir] is the rows Fz, Mx, My, Mz of the
    effectiveness matrix up to the frame's signs and K_T, so it has the same rank (tolerance 1e-9 relative).

    Parameters
    ----------
    m : Model
        The exported model (SI; untilted rotors).
    """
    A = m.effectiveness()[2:] / m.v("K_T")
    sv = np.linalg.svd(A, compute_uv=False)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    return rank, bool(len(m.rotors) == 4 and rank == 4)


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
    if m.tilt is not None:
        put("tilt", False, "NO TILT: RotorPy's rotors are fixed; rotors " + ", ".join(m.tilt.rotors)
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

_PLACEHOLDER = {"num_rotors": 4, "rotor_directions": np.array([1.0, -1.0, 1.0, -1.0]),
                "rotor_pos": {"p1": np.array([0.1, 0.0, 0.0]), "p2": np.array([0.0, 0.1, 0.0]),
                              "p3": np.array([-0.1, 0.0, 0.0]), "p4": np.array([0.0, -0.1, 0.0])}}


def mixer():
    """RotorPy's rotor-to-wrench matrix (4, n) of this vehicle, built as RotorPy builds it (every thrust
    along body z): [thrust N, Mx, My, Mz N*m, body FLU] = mixer() @ rotor thrusts [N]."""
    n = quad_params["num_rotors"]
    arms = np.array([np.cross(r, [0.0, 0.0, 1.0])[:2] for r in quad_params["rotor_pos"].values()]).T
    k = quad_params["k_m"] / quad_params["k_eta"]
    return np.vstack((np.ones((1, n)), arms, k * np.asarray(quad_params["rotor_directions"], float).reshape(1, -1)))


def _size_rotorpy_state():
    """RotorPy's Multirotor packs its state into 20 = 16 + 4 rotor speeds (hard-coded, a FIXME in its source).
    This replaces that class method, for the whole process, by one sized by the rotor count (the same
    vector for 4 rotors)."""
    from rotorpy.vehicles.multirotor import Multirotor

    def pack(cls, state):
        keys = ("x", "v", "q", "w", "wind", "rotor_speeds")
        return np.concatenate([np.asarray(state[k], float).ravel() for k in keys])

    Multirotor._pack_state = classmethod(pack)


def make_multirotor(initial_state=None, control_abstraction="cmd_motor_speeds", **kwargs):
    """A ``rotorpy.vehicles.multirotor.Multirotor`` of this vehicle.

    RotorPy's constructor inverts its 4 x n rotor-to-wrench matrix, so it needs 4 rotors and independent
    yaw. With MIXER_INVERTIBLE this is ``Multirotor(quad_params)``. Otherwise (n != 4, or a singular mixer:
    np.linalg.inv raises LinAlgError or returns ~1e17 gains) the Multirotor is built on a placeholder
    quadrotor, then given this vehicle's rotors and the pseudo-inverse mixer, and RotorPy's state vector is
    sized for n rotors. Without MIXER_INVERTIBLE drive it with 'cmd_motor_speeds' or 'cmd_motor_thrusts'
    (or a controller from make_se3_control()).
    """
    from rotorpy.vehicles.multirotor import Multirotor

    n = quad_params["num_rotors"]
    if initial_state is None:
        initial_state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                         "w": np.zeros(3), "wind": np.zeros(3),
                         "rotor_speeds": np.full(n, HOVER_ROTOR_SPEED)}
    if MIXER_INVERTIBLE:
        return Multirotor(quad_params, initial_state=initial_state, control_abstraction=control_abstraction, **kwargs)
    if n != 4:
        _size_rotorpy_state()
    vehicle = Multirotor(dict(quad_params, **_PLACEHOLDER), initial_state=initial_state,
                         control_abstraction=control_abstraction, **kwargs)
    vehicle.num_rotors = n
    vehicle.rotor_pos = quad_params["rotor_pos"]
    vehicle.rotor_dir = np.array(quad_params["rotor_directions"], float)
    vehicle.extract_geometry()
    vehicle.f_to_TM = mixer()
    vehicle.TM_to_f = np.linalg.pinv(vehicle.f_to_TM)
    return vehicle


def make_se3_control():
    """RotorPy's ``SE3Control`` for this vehicle (allocating through the pseudo-inverse mixer when n != 4).

    Raises ValueError without independent yaw (MIXER_RANK < 4): SE3Control commands yaw moments the rotors
    of such a layout cannot produce.
    """
    from rotorpy.controllers.quadrotor_control import SE3Control

    if MIXER_RANK < 4:
        raise ValueError(f"RotorPy's SE3Control cannot fly this vehicle: its mixer has rank {MIXER_RANK} < 4 "
                         "(no independent yaw)")
    if MIXER_INVERTIBLE:
        return SE3Control(quad_params)
    ctrl = SE3Control(dict(quad_params, **_PLACEHOLDER))
    ctrl.num_rotors = quad_params["num_rotors"]
    ctrl.rotor_pos = quad_params["rotor_pos"]
    ctrl.rotor_dir = np.array(quad_params["rotor_directions"], float)
    ctrl.f_to_TM = mixer()
    ctrl.TM_to_f = np.linalg.pinv(ctrl.f_to_TM)
    return ctrl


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


def _mixer_line(m: Model, rank: int, invertible: bool) -> str:
    """The header line on what RotorPy's own constructors make of this layout."""
    n = len(m.rotors)
    if invertible:
        return ("RotorPy's Multirotor(quad_params) and SE3Control(quad_params) take this layout as it is (square, "
                "invertible mixer); make_multirotor() and make_se3_control() return them.")
    if n == 4:
        return ("RotorPy's Multirotor(quad_params) inverts a singular mixer (no yaw authority without tilting): it "
                "raises LinAlgError or gets ~1e17 gains; use make_multirotor(). RotorPy's SE3Control cannot fly "
                "this vehicle (same singular mixer).")
    return (f"RotorPy's Multirotor and SE3Control assume 4 rotors: their constructors invert the 4 x {n} mixer "
            "(np.linalg.inv raises LinAlgError) and Multirotor packs a 16 + 4 state vector; use make_multirotor() "
            "(placeholder quadrotor, then this vehicle's rotors, the pseudo-inverse mixer and an n-rotor state) and "
            + ("make_se3_control()." if rank == 4 else
               f"your own controller (mixer rank {rank} < 4: no independent yaw, SE3Control cannot fly it)."))


def _header_extra(m: Model, imu: dict, syn_line: str) -> list[str]:
    rank, invertible = mixer_rank(m)
    lines = [syn_line] if syn_line else []
    lines += [
        "ROTORS: key r<i> is our rotor i; rotor_directions = sign of the torque about body z up = -yaw_sign "
        "(spin seen from above: ccw -> -1, cw -> +1): "
        + ", ".join(f"r{r.id} {r.spin} -> {int(r.yaw_sign_flu):+d}" for r in m.rotors) + ".",
        "MAX SPEED: per rotor from its RPM/V line at PWM max and nominal voltage (extrapolated beyond the "
        "fit range); rotor_speed_max is the slowest motor's; MIN: 0 (rotor stops below the dead zone).",
        "IMU noise_density = sqrt(2*Pow) (RotorPy draws sigma = density*sqrt(f_s/2) per sample); "
        f"imu_params use the '{imu.get('_set', m.noise_set)}' set.",
    ]
    if m.tilt is not None:
        lines.append("NO TILT: RotorPy has no tilting rotors; this is the untilted model (swivel arms at theta = phi "
                     "= 0), quad_params['tilt'] = False. The tilt joints and servo are in the SDF/URDF/MATLAB/JSON "
                     "exports.")
    return lines + [_mixer_line(m, rank, invertible)]


def _quad_params_lines(q: dict, c: dict) -> list[str]:
    """``quad_params = {...}`` as Python source lines, a comment per key."""
    L = ["quad_params = {"]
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
    return L + ["}", ""]


def _imu_lines(imu: dict, dens: dict, synthetic: list, syn_line: str) -> list[str]:
    """``IMU_NOISE_SET``, ``imu_params`` and ``IMU_NOISE_DENSITY`` as Python source lines."""
    L = [f"IMU_NOISE_SET = {imu['_set']!r}",
         f"IMU_NOISE_SYNTHETIC = {bool(synthetic)!r}" + ("  # " + syn_line if syn_line else
                                                        "  # noise powers identified from measured logs"),
         "imu_params = {  # keyword arguments of rotorpy.sensors.imu.Imu; noise_density = sqrt(2*Pow)",
         f"    'sampling_rate': {_py(imu['sampling_rate'])},  # Hz (must be the rate the IMU is sampled at)",
         f"    'p_BS': {_py(imu['p_BS'])},  # m, IMU position, body FLU",
         "    'R_BS': np.eye(3),"]
    for key, unit in (("accelerometer_params", "m/s^2/sqrt(Hz)"), ("gyroscope_params", "rad/s/sqrt(Hz)")):
        d = imu[key]
        L.append(f"    {key!r}: {{'initial_bias': np.zeros(3), 'noise_density': {_py(d['noise_density'])},"
                 f" 'random_walk': np.zeros(3)}},  # {unit}")
    L.append("}")
    L.append("IMU_NOISE_DENSITY = {  # RotorPy noise_density [accel m/s^2/sqrt(Hz), gyro rad/s/sqrt(Hz)], body FLU axes")
    for ns, d in dens.items():
        L.append(f"    {ns!r}: {{'accel': {_py(d['accel'])}, 'gyro': {_py(d['gyro'])}}},")
    L.append("}")
    return L


def export_rotorpy(m: Model) -> tuple[dict[str, str], list[str]]:
    """``({'rotorpy_<stem>.py': text}, warnings)``; ``({}, [reason])`` when params.yaml lacks essentials or a
    rotor's thrust axis is not body z (RotorPy's thrusts are all along body z).

    Parameters
    ----------
    m : Model
        The exported model (SI).
    """
    need = require(m, "rotorpy")
    if need:
        return {}, [f"rotorpy export skipped: params.yaml lacks {', '.join(need)}"]
    off = [r.id for r in m.rotors if not r.default_axis]
    if off:
        return {}, [f"rotorpy export skipped: rotor(s) {', '.join(off)} have a thrust axis off body z "
                    "(RotorPy applies every thrust along body z)"]
    q, c, warn = quad_params_dict(m)
    imu, dens = imu_dict(m, m.noise_set)
    synthetic = sorted(f"{s_} {ns}" for s_ in ("accelerometer", "gyroscope")
                       for ns, v in m.noise.get(s_, {}).items() if v is not None and "synthetic" in (v.note or ""))
    syn_line = ("NOISE IS SYNTHETIC: params.yaml flags these noise powers synthetic (" + ", ".join(synthetic)
                + "): a round trip of logs generated from printed tables, not a measurement") if synthetic else ""
    doc = "\n".join(header_lines(m, "RotorPy", _frame(m), _header_extra(m, imu, syn_line)))
    rank, invertible = mixer_rank(m)
    L = ['"""' + doc.replace('"""', "'''").replace("\\", "/") + '\n"""', "import numpy as np", ""]
    L += _quad_params_lines(q, c)
    L.append("ROTOR_SPEED_MAX_PER_ROTOR = " + _py([r.omega_max.value for r in m.rotors])
             + "  # rad/s, rotor 1..n (DERIVED from the RPM/V lines)")
    L.append(f"HOVER_ROTOR_SPEED = {_py(hover_speed(m))}  # rad/s, sqrt(m g / (n k_eta)) (DERIVED)")
    ws = hover_speeds(m)
    if ws is not None:
        L.append(f"HOVER_ROTOR_SPEEDS = {_py(ws)}  # rad/s per rotor, from the force and moment balance (DERIVED)")
    L.append("GRAVITY = " + _py(m.v("gravity")) + "  # m/s^2 of params.yaml (RotorPy uses 9.81)")
    if m.tilt is not None:
        L.append("TILT_MODELLED = False  # RotorPy cannot tilt rotors: the swivel arms stay at theta = phi = 0")
    L.append(f"MIXER_RANK = {rank}  # rank of RotorPy's 4 x n mixer (thrust, Mx, My, Mz); 4 = independent yaw")
    L.append(f"MIXER_INVERTIBLE = {invertible!r}  # RotorPy's own constructors can invert it (4 rotors, rank 4)")
    L.append("")
    if imu:
        L += _imu_lines(imu, dens, synthetic, syn_line)
    else:
        warn.append("rotorpy export: no sensor sample rate or accelerometer/gyroscope noise powers: no imu_params")
        L.append("imu_params = {}  # params.yaml has no sample rate / IMU noise powers")
        L.append("IMU_NOISE_DENSITY = {}")
        L.append("IMU_NOISE_SET = None")
    text = "\n".join(L) + "\n" + _TEMPLATE
    return {file_name(m): text}, warn
