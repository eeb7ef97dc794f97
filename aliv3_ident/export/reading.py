"""params.yaml -> :class:`aliv3_ident.export.model.Model`: the numbers from the simulator's reader, the status flags from the tree.

The numbers are :func:`sim.plant.params.read_quantities`' (unit-checked SI values, K_T and K_Q derived
from C_T and C_P there); only the flags ``stage``, ``source``, ``assumed``, ``synthetic`` are read
from the tree here (see :mod:`aliv3_ident.export.model` for the statuses).
"""

from __future__ import annotations

import hashlib

import numpy as np

from aliv3_ident.core.errors import InputError
from aliv3_ident.export.model import DEFAULT_STALL_TORQUE, NOISE_SETS, SERVO_KEYS, Model, Rotor, Tilt, Val
from sim.plant.params import ParamsError, Quantities, Vehicle, noise_power, read_quantities, si_unit, spin_yaw_sign
from sim.plant.uncertainty import uncertainty_sources

__all__ = ["STAND_ONLY_NOTE", "build_model", "params_sha256"]

#: The one export warning of a campaign without a vehicle (a stand-only or IMU-only campaign).
STAND_ONLY_NOTE = ("no vehicle in params.yaml (a stand-only or IMU-only campaign): no vehicle to export; "
                   "only what was identified is exported (JSON, MATLAB struct); the simulator formats "
                   "(rotorpy, gazebo, gz, urdf, px4) are not written")


def _node(p: dict, key: str):
    node = p
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _status(leaf: dict) -> str:
    if leaf.get("assumed"):
        return "assumed"
    if leaf.get("stage"):
        return "identified"
    src = str(leaf.get("source", ""))
    if src.lower().startswith("default"):
        return "defaulted"
    return "given"


def _val(q: Quantities, p: dict, key: str) -> Val | None:
    """The SI value of ``key`` from sim.plant.params (``q``) with the status flags of its leaf in ``p``."""
    if key not in q:
        return None
    leaf = _node(p, key) or {}
    note = "synthetic data" if leaf.get("synthetic") else ""
    return Val(q.get(key), si_unit(key) or "", _status(leaf), key, note)


def params_sha256(text_or_obj) -> str:
    """sha256 of the params file's bytes (or of a canonical JSON dump of a mapping).

    Parameters
    ----------
    text_or_obj : str, bytes or Mapping
        The file's text or bytes, or the parsed tree.
    """
    if isinstance(text_or_obj, (bytes, str)):
        b = text_or_obj.encode() if isinstance(text_or_obj, str) else text_or_obj
    else:
        import json
        b = json.dumps(text_or_obj, sort_keys=True, default=str).encode()
    return hashlib.sha256(b).hexdigest()


def build_model(p: dict, *, sha256: str = "", name: str = "aliv3", noise_set: str = "motors_on") -> Model:
    """Flatten a parsed params.yaml into a :class:`Model` (SI, FRD) with a status per value.

    The numbers are :func:`sim.plant.params.read_quantities`' (the simulator's reader; the Vehicle is built
    from the same values); only the status flags are read from ``p`` here.  Nothing is defaulted
    except the documented ``defaulted`` values (drag 0, sensor positions at the CG).

    Parameters
    ----------
    p : dict
        params.yaml as parsed by ``yaml.safe_load``.
    sha256 : str
        Hash of the params file (written into every export).
    name : str
        Model name used in the exports.
    noise_set : str
        Noise set the consumers with a single IMU model get (RotorPy): one of NOISE_SETS.

    Raises
    ------
    InputError
        params.yaml is not a mapping, or a leaf is malformed or has a non-SI unit (naming the key).
    """
    if not isinstance(p, dict):
        raise InputError("top level must be a mapping", file="params.yaml")
    if noise_set not in NOISE_SETS:
        raise InputError(f"noise_set must be one of {list(NOISE_SETS)}, got {noise_set!r}",
                         file="bench.yaml", column="settings.export.noise_set")
    try:
        q = read_quantities(p)
    except ParamsError as e:
        raise InputError(str(e).removeprefix("params.yaml: "), file="params.yaml", column=e.key or None) from None
    m = Model(name=name, campaign=str(p.get("campaign", "")), package_version=str(p.get("package_version", "")),
              params_sha256=sha256, stand_only=not isinstance(p.get("vehicle"), dict))
    try:
        m.vehicle = Vehicle.from_quantities(q, source="params.yaml")
    except ParamsError as e:
        if not m.stand_only:
            m.warnings.append(f"the simulator (sim.plant.params) cannot load this params.yaml: {e}")
    if m.stand_only:
        m.warnings.append(STAND_ONLY_NOTE)
    m.uncertainty = uncertainty_sources(p, noise=noise_set)
    vals = m.vals

    def take(key, out=None, need=False):
        x = _val(q, p, key)
        if x is None:
            m.missing.append(key)
            if need and not m.stand_only:
                m.warnings.append(f"params.yaml has no '{key}'")
            return None
        vals[out or key.split(".")[-1]] = x
        return x

    take("vehicle.mass", "mass", need=True)
    take("vehicle.arm_length", "arm_length", need=True)
    take("vehicle.cg_height", "cg_height")
    take("environment.gravity", "gravity", need=True)   # no default: the simulator's value or nothing
    take("environment.air_density", "air_density")
    take("battery.nominal_voltage", "battery_voltage", need=True)
    take("propeller.radius", "prop_radius")
    take("propeller.blades", "prop_blades")
    take("propeller.C_T", "C_T")
    take("propeller.C_P", "C_P")
    # inertia tensor (FRD): principal moments from params, products 0 unless given
    diag = [_val(q, p, f"vehicle.inertia.{k}") for k in ("Ixx", "Iyy", "Izz")]
    if all(d is not None for d in diag):
        I = np.diag([d.value for d in diag])
        prods = {"Ixy": (0, 1), "Ixz": (0, 2), "Iyz": (1, 2)}
        given = []
        for k, (i, j) in prods.items():
            x = _val(q, p, f"vehicle.inertia.{k}")
            if x is not None:
                I[i, j] = I[j, i] = x.value
                given.append(k)
        st = {d.status for d in diag}
        vals["inertia"] = Val(I, "kg*m^2", "identified" if st == {"identified"} else sorted(st)[0],
                              "vehicle.inertia.Ixx/Iyy/Izz",
                              "" if len(given) == 3 else
                              "products of inertia " + ("not in params.yaml: defaulted to 0 (principal axes)"
                                                        if not given else f"{sorted(set(prods) - set(given))} defaulted to 0"))
        for d, k in zip(diag, ("Ixx", "Iyy", "Izz")):
            vals[k] = d
    else:
        m.missing.append("vehicle.inertia")
        if not m.stand_only:
            m.warnings.append("params.yaml has no complete 'vehicle.inertia' (Ixx, Iyy, Izz)")
    # thrust and torque constants (sim.plant.params derives them from C_T, C_P when the file lacks them)
    for k in ("K_T", "K_Q"):
        key = f"propeller.{k}"
        if key in q.derived:
            vals[k] = Val(q.get(key), si_unit(key), "derived", q.derived[key])
        elif take(key, k) is None and not m.stand_only:
            m.warnings.append(f"params.yaml has no 'propeller.{k}' (nor C_T/C_P to derive it)")
    # actuator
    tau = take("actuator.time_constant", "tau")
    if tau is not None and tau.status != "assumed":
        tau.note = (tau.note + "; " if tau.note else "") + "not marked assumed in params.yaml"
    take("actuator.pwm_min", "pwm_min")
    take("actuator.pwm_max", "pwm_max")
    take("actuator.dead_zone", "dead_zone")
    take("actuator.quantization", "quantization")
    drag = _val(q, p, "vehicle.drag_coefficients")
    if drag is None:
        vals["drag"] = Val(np.zeros(3), "N*s/m", "defaulted", "not identified (thesis: no aerodynamic drag)")
    else:
        vals["drag"] = Val(np.broadcast_to(np.asarray(drag.value, float), (3,)).copy(), drag.unit, drag.status,
                           drag.source)
    _read_rotors(q, p, m)
    take("sensors.sample_rate", "sample_rate")
    _read_sensors(q, p, m)
    m.noise_set = noise_set
    m.tilt = _tilt(q, p, m)
    return m


def _read_rotors(q: Quantities, p: dict, m: Model) -> None:
    """Append every motor of ``p`` with a position and a spin to ``m.rotors`` (lines, top speeds, axis)."""
    vals = m.vals
    motors = p.get("motors") or {}
    ids = sorted((k for k in motors if str(k).isdigit()), key=int)
    volt = m.v("battery_voltage")
    for rid in ids:
        base = f"motors.{rid}"
        pos = _val(q, p, f"{base}.position")
        spin = str(q.get(f"{base}.spin", "")).strip().lower()
        if pos is None and not spin:
            # e.g. a thrust-stand campaign without vehicle.rotors in bench.yaml: no layout to export
            if not m.stand_only:
                m.warnings.append(f"params.yaml '{base}' has no position [x, y, z] and spin cw|ccw "
                                  f"(set vehicle.rotors in bench.yaml): rotor left out of the exports")
            continue
        if pos is None or np.shape(pos.value) != (3,) or spin not in ("cw", "ccw"):
            raise InputError("each motor needs position [x, y, z] (m) and spin cw|ccw",
                             file="params.yaml", column=base)
        r = Rotor(id=str(rid), position=pos, spin=spin, yaw_sign=int(spin_yaw_sign(spin)))
        r.rpmv_slope = _val(q, p, f"{base}.rpm_per_volt.slope")
        r.rpmv_intercept = _val(q, p, f"{base}.rpm_per_volt.intercept")
        if r.rpmv_slope is not None and r.rpmv_intercept is not None:
            if volt is not None and "pwm_max" in vals:
                pm = vals["pwm_max"].value
                w = volt * (r.rpmv_slope.value * pm + r.rpmv_intercept.value)
                r.omega_max = Val(w, "rad/s", "derived", f"{base}.rpm_per_volt at pwm_max {pm:g} us and "
                                  f"nominal {volt:g} V", "line extrapolated beyond its fit range")
            if volt is not None and "dead_zone" in vals:
                dz = vals["dead_zone"].value
                w = volt * (r.rpmv_slope.value * dz + r.rpmv_intercept.value)
                r.omega_dead_zone = Val(max(w, 0.0), "rad/s", "derived",
                                        f"{base}.rpm_per_volt at dead_zone {dz:g} us and nominal {volt:g} V")
        else:
            r.rpmv_slope = r.rpmv_intercept = None
            m.missing.append(f"{base}.rpm_per_volt")
        r.hover_pwm = _val(q, p, f"{base}.hover_pwm")
        r.axis = _axis(q, p, base)
        m.rotors.append(r)
    if not ids:
        m.missing.append("motors")
        if not m.stand_only:
            m.warnings.append("params.yaml has no 'motors'")
    elif m.rotors and any(r.omega_max is None for r in m.rotors):
        m.warnings.append("no RPM/V lines (motors.<i>.rpm_per_volt) or pwm_max: rotor top speeds unknown")


def _read_sensors(q: Quantities, p: dict, m: Model) -> None:
    """Sensor positions and noise powers of ``p`` into ``m.vals`` / ``m.noise``."""
    vals = m.vals
    for s in ("accelerometer", "gyroscope"):
        x = _val(q, p, f"sensors.{s}.position")
        if x is None:
            vals[f"{s}_position"] = Val(np.zeros(3), "m", "defaulted", "at the CG (not in params.yaml)")
        else:
            vals[f"{s}_position"] = x
    for s in ("accelerometer", "gyroscope", "magnetometer", "barometer"):
        for ns in NOISE_SETS:
            key = f"sensors.{s}.spectral_power.{ns}"
            try:
                v = noise_power(q, s, ns)
            except ParamsError as e:
                raise InputError(str(e).removeprefix("params.yaml: "), file="params.yaml", column=key) from None
            if v is None:
                continue
            if s in ("accelerometer", "gyroscope"):
                ax = [_val(q, p, f"{key}.{a}") for a in "xyz"]
                st = {a.status for a in ax}
                m.noise.setdefault(s, {})[ns] = Val(v, si_unit(f"{key}.x"), "identified" if "identified" in st
                                                    else sorted(st)[0], key, ax[0].note)
            else:
                m.noise.setdefault(s, {})[ns] = _val(q, p, key)
    if _val(q, p, "sensors.barometer.altitude_spectral_power.motors_on") is not None:
        for ns in NOISE_SETS:
            y = _val(q, p, f"sensors.barometer.altitude_spectral_power.{ns}")
            if y is not None:
                m.noise.setdefault("barometer_altitude", {})[ns] = y


def _axis(q: Quantities, p: dict, base: str) -> Val | None:
    """Thrust axis of motor ``base`` (``<base>.thrust_axis``, unit '1', body FRD; normalised by the users);
    None when params.yaml has none (the default, thrust up)."""
    key = f"{base}.thrust_axis"
    if key in q:
        return _val(q, p, key)
    leaf = _node(p, key)
    if leaf is None:
        return None
    v = leaf.get("value") if isinstance(leaf, dict) else leaf
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not np.linalg.norm(a) > 0:
        raise InputError("thrust_axis must be a non-zero [x, y, z] (body FRD)", file="params.yaml", column=key)
    return Val(a, "1", _status(leaf) if isinstance(leaf, dict) else "given", key)


def _tilt(q: Quantities, p: dict, m: Model) -> Tilt | None:
    """The swivel arms from ``vehicle.tilt`` (sim.plant.params' values), defaults of sim.tilt.model / sim.plant.servo for the
    keys the block lacks (status 'defaulted'); None when params.yaml has no ``vehicle.tilt`` or the model lacks
    the tilting rotors."""
    from sim.plant.servo import FUTABA_S3003
    from sim.tilt.model import TiltGeometry

    if not isinstance(_node(p, "vehicle.tilt"), dict):
        return None
    g = (m.vehicle.tilt if m.vehicle is not None else None) or TiltGeometry()
    ids = [str(i + 1) for i in g.tilted]
    if "vehicle.tilt.tilted_rotors" in q:
        ids = [str(int(round(float(x)))) for x in np.atleast_1d(q.get("vehicle.tilt.tilted_rotors"))]
    if not ids or not all(i in {r.id for r in m.rotors} for i in ids):
        return None

    def val(key, default, unit, what):
        x = _val(q, p, key)
        if x is not None:
            return x
        return Val(default, unit, "defaulted", f"{what} (not in params.yaml)")

    geo = {k: val(f"vehicle.tilt.{k}", np.asarray(getattr(g, k), float), unit,
                  f"sim.tilt.model.TiltGeometry default: {g.sources.get(k, '')}")
           for k, unit in (("hub_offset", "m"), ("theta_range", "rad"), ("phi_range", "rad"))}
    sv = m.vehicle.servo if m.vehicle is not None and m.vehicle.servo is not None else FUTABA_S3003
    defaults = {"model": sv.name, "rate_limit": sv.rate_limit, "time_constant": sv.tau, "travel": sv.travel,
                "quantum": sv.quantum, "supply_voltage": sv.supply_voltage, "stall_torque": DEFAULT_STALL_TORQUE}
    srcs = {"time_constant": sv.sources.get("tau", "")}
    servo = {k: val(f"vehicle.tilt.servo.{k}", defaults[k], unit,
                    "placeholder: Futaba S3003 datasheet stall torque 3.2 kg*cm at 4.8 V" if k == "stall_torque"
                    else f"sim.plant.servo default: {srcs.get(k, sv.sources.get(k, sv.name))}")
             for k, unit in SERVO_KEYS.items()}
    return Tilt(rotors=ids, hub_offset=geo["hub_offset"], theta_range=geo["theta_range"],
                phi_range=geo["phi_range"], servo=servo)
