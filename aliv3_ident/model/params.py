"""The parameter file ``params.yaml``: the only interface between identification and simulation.

Built from the campaign's bench.yaml (measured constants and assumptions) and the identification
stages' ``params`` trees, normalised to SI (:func:`to_si_tree`: the stages may write their leaves
in the units of their tables, e.g. rpm/V) and validated against ``schema/params.schema.json``
(which pins the SI unit of every known key) on every write.  ``sim.plant.params`` reads the file.
"""

from __future__ import annotations

import copy
import json
from importlib import resources

from aliv3_ident import __version__
from aliv3_ident.ingest.bench_values import bench_value
from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import quantity
from aliv3_ident.core.units import SI_SPELLING, is_si_spelling, to_si

SCHEMA_VERSION = 1


def load_schema() -> dict:
    """The JSON Schema of params.yaml shipped with the package."""
    return json.loads(resources.files("aliv3_ident.model").joinpath("schema/params.schema.json").read_text())


def _q(bench, key, unit, out_unit=None, **kw):
    v = bench_value(bench, key, unit)
    if v is None:
        return None
    node = bench
    for p in key.split("."):
        node = node[p]
    src = node.get("source") if isinstance(node, dict) else None
    note = node.get("note") if isinstance(node, dict) else None
    if isinstance(node, dict) and node.get("assumed"):
        kw["assumed"] = True
    derived = isinstance(node, dict) and (node.get("derived") or str(src or "").lower().startswith("derived"))
    if isinstance(node, dict) and "stderr" in node and isinstance(v, float):
        # same unit conversion as the value (bench_value of a shifted copy gives the factor)
        scale = bench_value({"q": {"value": 1.0, "unit": node.get("unit", unit)}}, "q", unit) - \
            bench_value({"q": {"value": 0.0, "unit": node.get("unit", unit)}}, "q", unit)
        kw["stderr"] = abs(float(node["stderr"]) * scale)
    q = quantity(v, out_unit or unit, source=kw.pop("source", src or f"bench.yaml {key}"),
                 note=kw.pop("note", note), **kw)
    if derived:
        # chosen so that a printed number comes out, not measured
        q["derived"] = True
    return q


def _accelerometer_sensitivity(bench: dict) -> dict | None:
    """The accelerometer sensitivity eq. 3.9 implies: the datasheet's V/g at its specified supply,
    scaled ratiometrically to the board's supply (0.300 V/g at 3 V -> 0.33 V/g at 3.3 V), in V/(m/s^2)."""
    acc = (((bench.get("sensors") or {}).get("datasheet") or {}).get("accelerometer")) or {}

    def val(k):
        v = acc.get(k)
        v = v.get("value") if isinstance(v, dict) else v
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    s, vs, vb, g = val("sensitivity"), val("sensitivity_supply"), val("supply"), val("g") or 9.81
    if s is None or vs is None or vb is None:
        return None
    s_v_g = s * vb / vs
    return quantity(float(f"{s_v_g / g:.8g}"), "V*s^2/m", source="bench.yaml sensors.datasheet.accelerometer",
                    note=f"derived: {s:g} V/g at {vs:g} V scaled to the {vb:g} V supply = {s_v_g:.3g} V/g, the "
                         f"sensitivity that reproduces eq. 3.9's printed resolution 0.02395 m/s^2 (the printed "
                         f"0.3 V would give 0.02635); not measured")


def _tilt_block(bench: dict) -> dict | None:
    """params.yaml ``vehicle.tilt`` (SI) from bench.yaml ``vehicle.tilt``: swivel-arm geometry and the
    tilt servo (docs/conventions.md "Tilt geometry"). Every number keeps its bench flags (``assumed``);
    the servo's datasheet speed (s per 60 deg) becomes ``rate_limit`` [rad/s]. None without a block."""
    import math

    t = (bench.get("vehicle") or {}).get("tilt")
    if not isinstance(t, dict):
        return None
    out: dict = {}
    if "tilted_rotors" in t:
        ids = t["tilted_rotors"]
        if not isinstance(ids, list) or len(ids) != 2 or not all(str(i).isdigit() for i in ids):
            raise InputError("must list the two tilting rotors, e.g. [2, 4]", file="bench.yaml",
                             column="vehicle.tilt.tilted_rotors")
        out["tilted_rotors"] = quantity([int(i) for i in ids], "1", source="bench.yaml vehicle.tilt.tilted_rotors")
    for k, unit in (("hub_offset", "m"), ("theta_range", "rad"), ("phi_range", "rad")):
        if k in t:
            out[k] = _q(bench, f"vehicle.tilt.{k}", unit)
    sv = t.get("servo")
    if isinstance(sv, dict):
        s: dict = {}
        if sv.get("model") is not None:
            s["model"] = quantity(str(sv["model"]), "", source="bench.yaml vehicle.tilt.servo.model")
        if "time_per_60deg" in sv:
            t60 = _q(bench, "vehicle.tilt.servo.time_per_60deg", "s")
            if not t60["value"] > 0:
                raise InputError("must be positive", file="bench.yaml", column="vehicle.tilt.servo.time_per_60deg")
            rate = quantity(math.radians(60.0) / t60["value"], "rad/s", source=t60.get("source") or
                            "bench.yaml vehicle.tilt.servo.time_per_60deg",
                            note=f"60 deg / {t60['value']:g} s (servo speed, no load)")
            if t60.get("assumed"):
                rate["assumed"] = True
            s["rate_limit"] = rate
        for k, unit in (("rate_limit", "rad/s"), ("time_constant", "s"), ("travel", "rad"), ("quantum", "rad"),
                        ("supply_voltage", "V"), ("stall_torque", "N*m")):
            if k in sv and k not in s:
                s[k] = _q(bench, f"vehicle.tilt.servo.{k}", unit)
        if s:
            out["servo"] = s
    return out or None


def base_params(bench: dict, campaign: str) -> dict:
    """The part of params.yaml that comes straight from bench.yaml (converted to SI).

    Parameters
    ----------
    bench : dict
        The bench.yaml mapping (units as written).
    campaign : str
        Campaign name.
    """
    p: dict = {"schema_version": SCHEMA_VERSION, "campaign": campaign, "package_version": __version__}
    veh = {"mass": _q(bench, "vehicle.mass", "kg"), "arm_length": _q(bench, "vehicle.arm_length", "m"),
           "cg_height": _q(bench, "vehicle.cg_height", "m")}
    if veh["arm_length"] is not None and veh["arm_length"].get("derived"):
        veh["arm_length"]["note"] = ("derived: the arm length that reproduces Appendix C's input matrix B is "
                                     "0.2998 m, rounded to 0.30 m; not measured (docs/numerics.md 'Arm length')")
    if bench.get("vehicle") is not None:
        for k in ("mass", "arm_length"):
            if veh[k] is None:
                raise InputError("missing required value", file="bench.yaml", column=f"vehicle.{k}")
        p["vehicle"] = {k: v for k, v in veh.items() if v is not None}
    # no vehicle block: a stand-only campaign; params.yaml has no vehicle and the simulator stages skip
    env = {"gravity": _q(bench, "conditions.gravity", "m/s^2"),
           "air_density": _q(bench, "conditions.air_density", "kg/m^3"),
           "temperature": _q(bench, "conditions.temperature", "K"),
           "pressure": _q(bench, "conditions.pressure", "Pa"),
           "sea_level_pressure": _q(bench, "conditions.sea_level_pressure", "Pa")}
    if env["gravity"] is None:
        env["gravity"] = quantity(9.81, "m/s^2", source="default (thesis 2.3.4)", assumed=True,
                                  note="not in bench.yaml: the program's default 9.81 m/s^2")
    if env["sea_level_pressure"] is None:
        env["sea_level_pressure"] = quantity(101325.0, "Pa", source="default (thesis eq. 2.105)", assumed=True,
                                             note="not in bench.yaml: the program's default 101325 Pa")
    if env["air_density"] is None and env["temperature"] and env["pressure"]:
        rho = env["pressure"]["value"] / (287.05 * env["temperature"]["value"])
        env["air_density"] = quantity(round(rho, 5), "kg/m^3", source="ideal gas from bench conditions",
                                      assumed=True, note="ideal gas, dry air R = 287.05 J/(kg K)")
    p["environment"] = {k: v for k, v in env.items() if v is not None}
    bat = {"nominal_voltage": _q(bench, "battery.nominal_voltage", "V"),
           "capacity": _q(bench, "battery.capacity", "C")}
    p["battery"] = {k: v for k, v in bat.items() if v is not None}
    prop = {"radius": _q(bench, "propeller.radius", "m")}
    if prop["radius"] is None:
        from aliv3_ident.ingest.bench_values import propeller_radius

        r, how = propeller_radius(bench)
        if r is not None:
            prop["radius"] = quantity(r, "m", source=f"bench.yaml {how}")
    if bench.get("propeller", {}).get("blades") is not None:
        prop["blades"] = quantity(int(bench["propeller"]["blades"]), "1", source="bench.yaml propeller.blades")
    p["propeller"] = {k: v for k, v in prop.items() if v is not None}
    act = {"pwm_min": _q(bench, "actuator.pwm_min", "us"), "pwm_max": _q(bench, "actuator.pwm_max", "us"),
           "dead_zone": _q(bench, "actuator.dead_zone", "us"),
           "quantization": _q(bench, "actuator.quantization", "us")}
    tau = _q(bench, "assumptions.motor_time_constant", "s", assumed=True)
    if tau is not None:
        act["time_constant"] = tau
    p["actuator"] = {k: v for k, v in act.items() if v is not None}
    rotors = (bench.get("vehicle") or {}).get("rotors") or {}
    if rotors:
        p["motors"] = {}
        for rid, r in rotors.items():
            rid = str(rid)
            if not isinstance(r, dict) or "position" not in r or r.get("spin") not in ("cw", "ccw"):
                raise InputError("each rotor needs position [x, y, z] (m) and spin cw|ccw",
                                 file="bench.yaml", column=f"vehicle.rotors.{rid}")
            p["motors"][rid] = {"position": quantity([float(x) for x in r["position"]], "m",
                                                     source="bench.yaml", note="body frame x fwd, y right, z down"),
                                "spin": quantity(r["spin"], "", source="bench.yaml",
                                                 note="sense of rotation seen from above (docs/conventions.md "
                                                      "'Rotor spin'): a ccw rotor's reaction torque is +K_Q w^2 "
                                                      "about body z down")}
            if r.get("thrust_axis") is not None:
                p["motors"][rid]["thrust_axis"] = quantity([float(x) for x in r["thrust_axis"]], "1",
                                                           source="bench.yaml",
                                                           note="unit thrust direction, body frame (z down)")
    tilt = _tilt_block(bench)
    if tilt and "vehicle" in p:
        p["vehicle"]["tilt"] = tilt
    sens = bench.get("sensors") or {}
    if sens:
        s = {}
        if "sample_rate" in sens:
            s["sample_rate"] = _q(bench, "sensors.sample_rate", "Hz")
        if "position" in sens:
            pos = _q(bench, "sensors.position", "m")
            s["accelerometer"] = {"position": pos}
            s["gyroscope"] = {"position": copy.deepcopy(pos)}
        sens_acc = _accelerometer_sensitivity(bench)
        if sens_acc is not None:
            sens_acc["derived"] = True
            s.setdefault("accelerometer", {})["sensitivity"] = sens_acc
        # the gyro bias random walk: the noise stage replaces this leaf when the logs identify it
        rw = _q(bench, "assumptions.gyro_bias_random_walk", "rad/s/sqrt(s)", assumed=True) \
            if "gyro_bias_random_walk" in (bench.get("assumptions") or {}) else None
        if rw is None:
            rw = quantity(1.0e-4, "rad/s/sqrt(s)", source="default (sim/plant/params.py)", assumed=True,
                          note="gyro bias random-walk density: not identified (the thesis gives none; the noise "
                               "logs' Allan K is not resolved) — the program's default 1e-4 rad/s/sqrt(s)")
        s.setdefault("gyroscope", {})["bias_random_walk"] = rw
        if s:
            p["sensors"] = s
    return p


def prune(d: dict) -> dict:
    """Drop empty mappings (recursively); quantity leaves are kept.

    Parameters
    ----------
    d : dict
        A params tree.
    """
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and "value" not in v:
            v = prune(v)
            if not v:
                continue
        out[k] = v
    return out


def deep_merge(a: dict, b: dict) -> dict:
    """Merge ``b`` into a copy of ``a``; quantity leaves of ``b`` replace those of ``a``.

    Parameters
    ----------
    a, b : dict
        Params trees.
    """
    out = copy.deepcopy(a)
    for k, v in b.items():
        if isinstance(v, dict) and "value" not in v and isinstance(out.get(k), dict) and "value" not in out[k]:
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


_SCALED = ("stderr", "sd")          # spreads: scaled, never offset
_SHIFTED = ("value", "ci95")        # values and interval ends: scaled and offset


def _convert(x, factor: float, offset: float):
    if isinstance(x, list):
        return [_convert(v, factor, offset) for v in x]
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return x
    return x * factor + offset


def to_si_tree(p: dict, _path: str = "") -> dict:
    """Copy of a params tree with every quantity leaf in SI (PWM stays in us).

    A leaf whose unit the unit table (:mod:`aliv3_ident.core.units`) converts with a factor other
    than 1 (e.g. ``rpm/V`` -> ``rad/s/V``, x 2*pi/60; ``(rpm/V)^2/us`` -> ``(rad/s/V)^2/us``) gets
    ``value`` and ``ci95`` as ``raw*factor + offset`` and ``stderr``/``sd`` as ``raw*factor``, not
    rounded (the conversion is exact to the last bit of the multiplication).  Units the table does
    not know (``N*s^2/rad^2``, ``Pa^2/Hz``, ...) and SI units are left as they are.

    Parameters
    ----------
    p : dict
        A params tree with quantity leaves (``_path``: the key path so far, for errors).

    Raises
    ------
    ValueError
        A convertible unit whose SI spelling is unknown (naming the key).
    """
    out = {}
    for k, v in p.items():
        key = f"{_path}.{k}" if _path else str(k)
        if isinstance(v, dict) and "value" in v and "unit" in v and is_si_spelling(v["unit"]):
            out[k] = v      # already SI (factor 1): no unit parsing (the pint registry costs ~0.7 s)
        elif isinstance(v, dict) and "value" in v and "unit" in v:
            try:
                tok, factor, offset = to_si(str(v["unit"]))
            except KeyError:
                tok, factor, offset = None, 1.0, 0.0
            if tok is not None and (factor != 1.0 or offset != 0.0):
                if tok not in SI_SPELLING:
                    raise ValueError(f"params.yaml {key}: no SI spelling for unit '{v['unit']}'")
                v = dict(v)
                for f in _SHIFTED:
                    if f in v:
                        v[f] = _convert(v[f], factor, offset)
                for f in _SCALED:
                    if f in v:
                        v[f] = _convert(v[f], factor, 0.0)
                v["unit"] = SI_SPELLING[tok]
            out[k] = v
        elif isinstance(v, dict):
            out[k] = to_si_tree(v, key)
        else:
            out[k] = v
    return out


def validate_params(p: dict) -> None:
    """Raise ValueError with the failing key path if ``p`` does not satisfy the schema.

    Parameters
    ----------
    p : dict
        A params tree (parsed params.yaml).
    """
    import jsonschema

    v = jsonschema.Draft202012Validator(load_schema())
    errors = sorted(v.iter_errors(json.loads(json.dumps(p))), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        raise ValueError(f"params.yaml invalid at {'.'.join(map(str, e.absolute_path)) or '<top>'}: {e.message}")


def _value(p: dict, path: str):
    node = p
    for k in path.split("."):
        if not isinstance(node, dict) or k not in node:
            return None, None
        node = node[k]
    if isinstance(node, dict) and isinstance(node.get("value"), (int, float)) and not isinstance(node["value"], bool):
        return float(node["value"]), node
    return None, None


def _implausible(path: str, leaf: dict, why: str) -> InputError:
    origin = leaf.get("stage") or leaf.get("source") or "bench.yaml"
    return InputError(f"params.yaml not written: {path} = {leaf['value']:.4g} {leaf.get('unit', '')} {why} "
                      f"(from {origin})")


def check_plausible(p: dict) -> None:
    """Refuse a params tree (SI) that no physical vehicle has: a principal moment of inertia that is
    not positive or exceeds the sum of the other two (triangle inequality), a propeller or motor
    K_T, K_Q, C_T or C_P that is not positive.

    Parameters
    ----------
    p : dict
        The params tree, in SI (:func:`to_si_tree`).

    Raises
    ------
    InputError
        Naming the key, its value and the stage (or bench.yaml source) it came from.
    """
    moments = {}
    for k in ("Ixx", "Iyy", "Izz"):
        v, leaf = _value(p, f"vehicle.inertia.{k}")
        if v is None:
            continue
        if not v > 0:
            raise _implausible(f"vehicle.inertia.{k}", leaf, "kg*m^2 is not positive: a moment of inertia must "
                               "be (e.g. a printed total below the rig's own inertia)")
        moments[k] = (v, leaf)
    if len(moments) == 3:
        total = sum(v for v, _ in moments.values())
        for k, (v, leaf) in moments.items():
            if v > (total - v) * (1 + 1e-9):
                raise _implausible(f"vehicle.inertia.{k}", leaf, "exceeds the sum of the other two principal "
                                   "moments (no rigid body has such inertias)")
    coeffs = ("K_T", "K_Q", "C_T", "C_P")
    paths = [f"propeller.{c}" for c in coeffs]
    for m in sorted((p.get("motors") or {}) if isinstance(p.get("motors"), dict) else {}):
        paths += [f"motors.{m}.{c}" for c in coeffs] + [f"motors.{m}.propeller.{c}" for c in coeffs]
    for path in paths:
        v, leaf = _value(p, path)
        if v is not None and not v > 0:
            raise _implausible(path, leaf, "is not positive: a thrust or torque coefficient must be")


HEADER = """# params.yaml — the identified model of campaign {campaign} (aliv3-ident {version}).
# Every leaf is {{value, unit, stderr?, ci95?, stage|source, assumed?, derived?, synthetic?, note?}}
# (derived: chosen so that a printed thesis number comes out, not measured).
# SI units (kg, m, s, rad, N, N*m, V, Pa) except PWM (us); the motor lines motors.<i>.rpm_per_volt are
# in rad/s/V and rad/s/(V*us) (omega = (slope*PWM + intercept)*V).
# Frames: inertial NED; body x -> rotor 1, y -> rotor 4, z down.  Noise powers are Pow = sigma^2/f_s
# (two-sided white-noise density); density N = sqrt(Pow).  Schema: aliv3_ident/model/schema/params.schema.json
"""


def dump(p: dict) -> str:
    """params.yaml text (header comment + YAML).

    Parameters
    ----------
    p : dict
        A params tree (parsed params.yaml).
    """
    import yaml

    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)   # libyaml where present: the same text, ~6 x faster
    return HEADER.format(campaign=p.get("campaign"), version=p.get("package_version")) + \
        yaml.dump(p, Dumper=dumper, sort_keys=False, allow_unicode=True, width=100)


def format_node(node) -> str:
    """What ``show`` prints: a quantity's value alone, a list or mapping as JSON, else the text.

    Parameters
    ----------
    node : Any
        A node of the params tree.
    """
    if isinstance(node, dict) and "value" in node and "unit" in node:
        node = node["value"]
    if isinstance(node, (dict, list)):
        return json.dumps(node, indent=2)
    if isinstance(node, float):
        return repr(node) if abs(node) < 1e-4 or abs(node) >= 1e6 else f"{node:.10g}"
    return str(node)


def share_motors(p: dict, bench: dict) -> dict:
    """Rotors with ``same_as: k`` (bench.yaml ``vehicle.rotors``): their RPM/V line and per-motor propeller
    coefficients are rotor k's, so those leaves are flagged ``assumed`` (not identified on this rotor);
    rotor k's per-motor coefficients are copied when the rotor has none.

    Parameters
    ----------
    p : dict
        The merged params tree (modified in place and returned).
    bench : dict
        The parsed bench.yaml.
    """
    motors = p.get("motors") or {}
    for rid, r in ((bench.get("vehicle") or {}).get("rotors") or {}).items():
        k = r.get("same_as") if isinstance(r, dict) else None
        if k is None or str(rid) not in motors:
            continue
        k, m = str(k), motors[str(rid)]
        if "propeller" not in m and "propeller" in (motors.get(k) or {}):
            m["propeller"] = copy.deepcopy(motors[k]["propeller"])
        why = f"rotor {k}'s (bench.yaml vehicle.rotors.{rid}.same_as: no bench data of rotor {rid})"
        for block in ("rpm_per_volt", "propeller"):
            for leaf in (m.get(block) or {}).values():
                if isinstance(leaf, dict) and "value" in leaf:
                    leaf["assumed"] = True
                    leaf["source"] = why
    return p


def params_stage(inp):
    """Stage: merge bench.yaml constants and every identification stage's params, convert to SI
    (:func:`to_si_tree`), validate against the schema and emit ``params.yaml``.

    Parameters
    ----------
    inp : StageInput
        The runner's input (bench.yaml, campaign, upstream identification results).
    """
    from aliv3_ident.core.results import StageResult

    p = base_params(inp.bench, inp.campaign or inp.bench.get("campaign", "campaign"))
    used = []
    for name, r in inp.upstream.items():
        if r.skipped:
            continue
        p = deep_merge(p, r.params)
        used.append(name)
    p = share_motors(p, inp.bench)
    p["provenance"] = {"stages": used, "bench": "bench.yaml",
                       "skipped": {n: r.skipped for n, r in inp.upstream.items() if r.skipped}}
    p = to_si_tree(prune(p))
    check_plausible(p)
    try:
        validate_params(p)
    except ValueError as e:     # the tree is built from bench.yaml and the stages' results: bad input
        raise InputError(f"params.yaml not written: {e}", file="bench.yaml") from None
    res = StageResult(params=p, results={"stages_used": used})
    res.files["params.yaml"] = dump(p)
    return res
