"""Quantities read from bench.yaml: a number with its unit, the propeller radius, the air density.

A value is written ``x`` (already in the expected unit) or ``{value: x, unit: u}`` and converted
with :mod:`aliv3_ident.core.units`.  Every error is an :class:`InputError` naming the dotted key.
"""

from __future__ import annotations

import math
import re

from aliv3_ident.core.errors import InputError

#: The campaign's description file, named in errors when no other file is given.
BENCH_FILE = "bench.yaml"


def bench_value(bench: dict, dotted: str, unit: str | None = None, default=None, *, required: bool = False,
                file: str = BENCH_FILE):
    """A number from bench.yaml given as ``x`` or ``{value: x, unit: u}``, converted to ``unit``.

    Conversion uses :mod:`aliv3_ident.core.units` when the written unit differs from the expected one.

    Parameters
    ----------
    bench : dict
        The parsed bench.yaml (or any mapping of the same shape).
    dotted : str
        The key, parts joined by dots (``vehicle.mass``).
    unit : str, optional
        The unit wanted (``"kg"``, ``"us"``, ``"kg/m^3"``); None returns the number as written.
    default : optional
        Returned when the key is absent.
    required : bool
        Raise instead of returning ``default`` when the key is absent.
    file : str
        The file named in the errors.

    Returns
    -------
    float, list of float, str or the default
        The value in ``unit``; a list stays a list (each item converted); text is returned as is.

    Raises
    ------
    InputError
        Missing required value, not a number, not finite, unknown or inconvertible unit (a force
        where a mass is expected).
    """
    from aliv3_ident.core.units import to_si

    node = bench
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            if required:
                raise InputError("missing required value", file=file, column=dotted)
            return default
        node = node[part]
    given_unit = None
    if isinstance(node, dict):
        if "value" not in node:
            raise InputError("expected a number or {value, unit}", file=file, column=dotted)
        given_unit, node = node.get("unit"), node["value"]
    if isinstance(node, list):
        vals = []
        for i, x in enumerate(node):
            try:
                if isinstance(x, bool):
                    raise TypeError
                vals.append(float(x))
            except (TypeError, ValueError):
                raise InputError(f"'{x}' is not a number", file=file, column=f"{dotted}[{i}]") from None
        if unit is not None and given_unit is not None and given_unit != unit:
            return [bench_value({"q": {"value": x, "unit": given_unit}}, "q", unit, file=file) for x in vals]
        return vals
    if isinstance(node, str):
        return node
    try:
        if isinstance(node, bool):
            raise TypeError
        val = float(node)
    except (TypeError, ValueError):
        raise InputError(f"'{node}' is not a number", file=file, column=dotted) from None
    if not math.isfinite(val):
        raise InputError(f"{val} is not a finite number", file=file, column=dotted)
    if unit is None or given_unit is None or given_unit == unit:
        return val
    if not isinstance(given_unit, str):
        raise InputError(f"unit must be text, got {given_unit!r}", file=file, column=dotted)
    try:
        tok_w, fac_w, off_w = to_si(unit)
        # where a mass is expected, ``g`` is the gram (``gf`` is gram-force, a force)
        tok_g, fac_g, off_g = to_si(given_unit, want=tok_w)
    except KeyError as e:
        raise InputError(f"unknown unit '{e.args[0]}'", file=file, column=dotted) from None
    if tok_w == "kg" and tok_g == "N":
        raise InputError(f"'{given_unit}' is a force; a mass is written in g or kg", file=file, column=dotted)
    if tok_g != tok_w:
        raise InputError(f"unit '{given_unit}' cannot be converted to '{unit}'", file=file, column=dotted)
    return ((val * fac_g + off_g) - off_w) / fac_w


#: ISA sea-level air density (kg/m^3), used (flagged ``assumed``) when bench.yaml gives neither
#: conditions.air_density nor conditions.temperature and pressure.
ISA_AIR_DENSITY = 1.225
#: Specific gas constant of dry air (J/(kg K)) for rho = p / (R T).
R_AIR = 287.05
_PROP_SIZE = re.compile(r"^\s*(?P<d>[0-9]+(?:\.[0-9]+)?)\s*[xX×*]\s*(?P<p>[0-9]+(?:\.[0-9]+)?)\s*"
                        r"(?P<u>in|\"|mm)?\s*$")
#: A propeller "diameter" above this many inches in a size or file name is taken as millimetres
#: (UIUC's ``ef_130x70_...``: 130 mm; no multirotor propeller in these catalogues is 30 in or more).
MAX_PROP_INCHES = 30.0
#: A size in a UIUC file name: ``apcsf_10x4.7_static_kt0835.txt``, ``ef_130x70_static_...``.
_NAME_SIZE = re.compile(r"(?:^|_)(?P<d>\d+(?:\.\d+)?)x(?P<p>\d+(?:\.\d+)?)(?:_|$)")


def parse_prop_size(text) -> tuple[float, float] | None:
    """``"10x4.7"`` (diameter x pitch, inches, as propellers are sold) -> (diameter m, pitch m).

    ``"130x70mm"`` is in millimetres.  A bare size whose diameter is over :data:`MAX_PROP_INCHES`
    is refused (ambiguous: millimetres written without ``mm``?).

    Parameters
    ----------
    text : str
        The size as sold, ``DxP`` in inches (``x``, ``X``, ``×`` or ``*``; an ``in``, ``"`` or ``mm`` suffix allowed).

    Returns
    -------
    tuple of float or None
        (diameter, pitch) in m, or None when ``text`` is not a size.

    Raises
    ------
    InputError
        A bare size over :data:`MAX_PROP_INCHES` (naming ``propeller.size``).
    """
    m = _PROP_SIZE.match(str(text))
    if not m:
        return None
    d, p = float(m.group("d")), float(m.group("p"))
    if m.group("u") == "mm":
        return d * 1e-3, p * 1e-3
    if m.group("u") is None and d > MAX_PROP_INCHES:
        raise InputError(f"'{text}': a {d:g} in diameter is not a multirotor propeller; if the size is in "
                         f"millimetres write size: \"{m.group('d')}x{m.group('p')}mm\" (or diameter: "
                         f"{{value: {m.group('d')}, unit: mm}})", file=BENCH_FILE, column="propeller.size")
    return d * 0.0254, p * 0.0254


def size_from_file_name(name: str) -> tuple[float, str] | None:
    """The propeller diameter [m] in a UIUC file name and how it was read, or None.

    ``apcsf_10x4.7_static_kt0835.txt`` -> 10 in; ``ef_130x70_static_...`` -> 130 mm (a diameter
    over :data:`MAX_PROP_INCHES` is millimetres).

    Parameters
    ----------
    name : str
        The file name.
    """
    m = _NAME_SIZE.search(str(name).rsplit("/", 1)[-1])
    if not m:
        return None
    d = float(m.group("d"))
    if d > MAX_PROP_INCHES:
        return d * 1e-3, (f"size {m.group('d')}x{m.group('p')} in the file name, millimetres "
                          f"(a diameter over {MAX_PROP_INCHES:g} in is mm)")
    return d * 0.0254, f"size {m.group('d')}x{m.group('p')} in the file name, inches"


def _catalogue_radius(bench: dict) -> tuple[float | None, str | None]:
    """(radius m, source) from the file name of the first ``propeller_catalogue`` log, else (None, None)."""
    logs = bench.get("logs") or []
    for i, lg in enumerate(logs if isinstance(logs, list) else []):
        if isinstance(lg, dict) and lg.get("kind") == "propeller_catalogue" and lg.get("path"):
            got = size_from_file_name(lg["path"])
            if got is not None:
                return got[0] / 2, f"logs[{i}].path ({lg.get('name', i)}): {got[1]}, / 2"
    return None, None


def propeller_radius(bench: dict, file: str = BENCH_FILE) -> tuple[float | None, str | None]:
    """(radius m, where it came from) from ``propeller.radius``, ``propeller.diameter`` (radius =
    diameter / 2) or ``propeller.size`` ("10x4.7": diameter x pitch in inches), else from the size
    in a UIUC catalogue log's file name (:func:`size_from_file_name`); (None, None) if none.

    Parameters
    ----------
    bench : dict
        The parsed bench.yaml.
    file : str
        The file named in the errors.

    Returns
    -------
    radius : float or None
        The propeller radius [m].
    source : str or None
        The key it came from.

    Raises
    ------
    InputError
        An unreadable ``propeller.size``, or two of the keys disagreeing by more than 1 %.
    """
    prop = bench.get("propeller") or {}
    if not isinstance(prop, dict):
        return None, None
    r = bench_value(bench, "propeller.radius", "m", file=file)
    d = bench_value(bench, "propeller.diameter", "m", file=file)
    size = prop.get("size")
    ds = None
    if size is not None:
        try:
            got = parse_prop_size(size)
        except InputError as e:
            raise InputError(e.message, file=file, column="propeller.size") from None
        if got is None:
            raise InputError(f"'{size}' is not a propeller size 'DxP' (diameter x pitch in inches, e.g. 10x4.7)",
                             file=file, column="propeller.size")
        ds = got[0]
    unit = "mm" if ds is not None and str(size).strip().endswith("mm") else "inches"
    cands = [(v, k) for v, k in ((r, "propeller.radius"), (None if d is None else d / 2, "propeller.diameter / 2"),
                                 (None if ds is None else ds / 2, f"propeller.size {size} ({unit}) / 2"))
             if v is not None]
    if not cands:
        return _catalogue_radius(bench)
    for v, k in cands[1:]:
        if abs(v - cands[0][0]) > 0.01 * cands[0][0]:
            raise InputError(f"{k} = {v:.4g} m disagrees with {cands[0][1]} = {cands[0][0]:.4g} m; give one",
                             file=file, column="propeller")
    return float(cands[0][0]), cands[0][1]


def air_density(bench: dict, file: str = BENCH_FILE) -> tuple[float, str, bool]:
    """(rho kg/m^3, source, assumed): conditions.air_density, else p / (R T) from conditions.pressure
    and temperature, else the ISA sea-level 1.225 kg/m^3 (``assumed`` True).

    Parameters
    ----------
    bench : dict
        The parsed bench.yaml.
    file : str
        The file named in the errors.

    Returns
    -------
    rho : float
        Air density [kg/m^3].
    source : str
        Where it came from.
    assumed : bool
        True when no condition was given and the ISA value is used.
    """
    rho = bench_value(bench, "conditions.air_density", "kg/m^3", file=file)
    if rho is not None:
        return float(rho), "bench.yaml conditions.air_density", False
    p = bench_value(bench, "conditions.pressure", "Pa", file=file)
    t = bench_value(bench, "conditions.temperature", "K", file=file)
    if p and t:
        return p / (R_AIR * t), "ideal gas from conditions.pressure and temperature", False
    return ISA_AIR_DENSITY, "assumed ISA sea level (no conditions.air_density, temperature or pressure)", True


def vehicle_rotors(bench: dict) -> list[dict]:
    """The rotors of bench.yaml ``vehicle.rotors`` in numeric id order, in SI (body FRD from the CG).

    Parameters
    ----------
    bench : dict
        The parsed bench.yaml (already checked by :func:`aliv3_ident.ingest.campaign.check_bench`).

    Returns
    -------
    list of dict
        One per rotor: ``id`` (str), ``position`` [m] (3 floats), ``spin`` ('cw' | 'ccw', seen from
        above), ``yaw_sign`` (+1 ccw, -1 cw: sign of the reaction torque about body z down),
        ``thrust_axis`` (unit vector, body FRD; [0, 0, -1] when not given) and ``same_as`` (the id
        whose identified lines this rotor uses, or None). Empty without ``vehicle.rotors``.
    """
    rotors = (bench.get("vehicle") or {}).get("rotors") or {}
    if not isinstance(rotors, dict):
        return []
    out = []
    for rid in sorted(rotors, key=lambda k: int(str(k)) if str(k).isdigit() else 0):
        r = rotors[rid]
        key = f"vehicle.rotors.{rid}"
        pos = bench_value({"p": r["position"]}, "p", "m") if isinstance(r["position"], dict) else \
            [float(x) for x in r["position"]]
        axis = [0.0, 0.0, -1.0]
        if r.get("thrust_axis") is not None:
            a = [float(x) for x in r["thrust_axis"]]
            norm = math.sqrt(sum(x * x for x in a))
            if not norm > 0:
                raise InputError("thrust_axis is the zero vector", file=BENCH_FILE, column=f"{key}.thrust_axis")
            axis = [x / norm for x in a]
        same = r.get("same_as")
        out.append({"id": str(rid), "position": [float(x) for x in pos], "spin": r["spin"],
                    "yaw_sign": 1.0 if r["spin"] == "ccw" else -1.0, "thrust_axis": axis,
                    "same_as": None if same is None else str(same)})
    return out


def share_lines(lines: dict, bench: dict) -> dict:
    """Every vehicle rotor's RPM/V line: its own, or with ``same_as: k`` a copy of rotor k's.

    Parameters
    ----------
    lines : dict
        Motor id -> identified line (the motors stage's fits), only the motors with bench data.
    bench : dict
        The parsed bench.yaml.

    Returns
    -------
    dict
        ``lines`` plus one copy per rotor with ``same_as`` (marked ``same_as`` and with ``source``
        naming the rotor it comes from); unchanged without ``vehicle.rotors`` or without any line.

    Raises
    ------
    InputError
        A vehicle rotor with neither its own RPM/V data nor ``same_as``; a ``same_as`` rotor that also
        has data of its own; ``same_as`` naming a rotor without data (names bench.yaml and the key).
    """
    import copy

    rotors = vehicle_rotors(bench)
    if not rotors or not lines:
        return lines
    out = dict(lines)
    for r in rotors:
        rid, k = r["id"], r["same_as"]
        key = f"vehicle.rotors.{rid}"
        if k is None and rid not in lines:
            has = min(lines, key=int)
            raise InputError(f"rotor {rid} has no PWM-RPM data; give it its own or `same_as: {has}`",
                             file=BENCH_FILE, column=key)
        if k is None:
            continue
        if rid in lines:
            raise InputError(f"rotor {rid} has PWM-RPM data of its own and same_as: {k}; remove one",
                             file=BENCH_FILE, column=f"{key}.same_as")
        if k not in lines:
            raise InputError(f"same_as: {k} names a rotor without PWM-RPM data", file=BENCH_FILE,
                             column=f"{key}.same_as")
        fit = copy.deepcopy(lines[k])
        fit["same_as"] = k
        fit["source"] = f"rotor {k}'s line (bench.yaml {key}.same_as)"
        out[rid] = fit
    return out
