"""A campaign folder: ``bench.yaml`` plus one log file per bench test (never modified).

See docs/bench_yaml.md for the format.  Loading is strict: safe YAML only (no python tags),
known log kinds and formats, and every path must resolve inside the campaign folder.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import LogSpec
from aliv3_ident.ingest.bench_values import BENCH_FILE, bench_value, propeller_radius
from aliv3_ident.ingest.safe_yaml import load_yaml


@dataclass(frozen=True)
class CampaignLog(LogSpec):
    """A :class:`LogSpec` that also carries the campaign's limits (rotor ids, ESC PWM range), so
    :func:`aliv3_ident.ingest.tables.validate` can refuse unknown motors and out-of-range PWM.

    Attributes
    ----------
    name, kind, format : str
        The log's name, table kind and reader, as in bench.yaml.
    path : Path
        The log file, resolved inside the campaign folder.
    meta : dict
        The log entry's other bench.yaml keys.
    limits : dict
        ``{"rotors": tuple of rotor ids or None, "pwm_us": (lo, hi)}``, the ESC range in us
        (:func:`check_bench`).
    """

    limits: dict = field(default_factory=dict)

_NUMBER_TEXT = re.compile(r"^\s*[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)[eE][+-]?[0-9]+\s*$")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: its folder, name, the bench.yaml mapping and its logs.

    Attributes
    ----------
    root : Path
        The campaign folder.
    name : str
        bench.yaml ``campaign``, else the folder's name.
    bench : dict
        The parsed bench.yaml.
    logs : dict
        Log name -> :class:`CampaignLog`.
    limits : dict
        Rotor ids and ESC PWM range [us] the tables are checked against (:func:`check_bench`).
    """

    root: Path
    name: str
    bench: dict
    logs: dict = field(default_factory=dict)   # name -> LogSpec
    limits: dict = field(default_factory=dict)  # rotor ids and PWM range the tables are checked against

    def settings(self, stage: str) -> dict:
        """``settings.<stage>`` of bench.yaml ({} when absent)."""
        return dict((self.bench.get("settings") or {}).get(stage) or {})


#: Largest magnitude of any number in bench.yaml (beyond it the value is certainly a typo).
MAX_BENCH_NUMBER = 1e12


def load_bench_schema() -> dict:
    """The JSON Schema of bench.yaml shipped with the package (``aliv3_ident/ingest/bench_schema.json``)."""
    import json
    from importlib import resources

    return json.loads(resources.files("aliv3_ident.ingest").joinpath("bench_schema.json").read_text(encoding="utf-8"))


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _schema_messages(err) -> list[tuple[str, str]]:
    """(dotted key, message) pairs of one jsonschema error; an unknown key names the closest valid one."""
    import difflib

    key = _dotted(err.absolute_path)
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        allowed = sorted((err.schema.get("properties") or {}).keys())
        out = []
        for x in sorted(set(err.instance) - set(allowed), key=str):
            close = difflib.get_close_matches(str(x), allowed, n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else f" (known: {', '.join(allowed)})"
            out.append((f"{key}.{x}" if key else str(x), f"unknown key{hint}"))
        return out
    if err.validator == "type":
        want = err.validator_value if isinstance(err.validator_value, str) else " or ".join(err.validator_value)
        return [(key, f"expected {want}, got {err.instance!r}")]
    if err.validator == "enum":
        return [(key, f"{err.instance!r} is not one of {', '.join(map(str, err.validator_value))}")]
    return [(key, err.message)]


def check_schema(bench: dict, path) -> None:
    """Check bench.yaml against its JSON Schema (:func:`load_bench_schema`): block types, the known
    keys and types of each stage's ``settings``.  Every error is reported at once: one error as the
    usual one-line message naming the key; several as ``N errors in bench.yaml`` then one line each.

    Parameters
    ----------
    bench : dict
        The parsed bench.yaml.
    path : str or Path
        The bench.yaml file, named in the error.

    Raises
    ------
    InputError
        When the mapping does not follow the schema.
    """
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_bench_schema())
    found = [m for err in sorted(validator.iter_errors(bench), key=lambda e: [str(p) for p in e.absolute_path])
             for m in _schema_messages(err)]
    if not found:
        return
    if len(found) == 1:
        raise InputError(found[0][1], file=path, column=found[0][0] or None)
    lines = "\n".join(f"  {k or '<top>'}: {m}" for k, m in found)
    raise InputError(f"{len(found)} errors in bench.yaml (checked against aliv3_ident/ingest/bench_schema.json):\n"
                     f"{lines}", file=path)


def resolve_inside(root: Path, rel: str, *, file: Path, key: str) -> Path:
    """Resolve ``rel`` against ``root``; refuse absolute paths and anything outside ``root``.

    Parameters
    ----------
    root : Path
        The campaign folder.
    rel : str
        A path from bench.yaml, relative to ``root``.
    file : Path
        The bench.yaml file, named in the error.
    key : str
        The dotted bench.yaml key that holds ``rel`` (``logs[2].path``), named in the error.

    Returns
    -------
    Path
        The resolved absolute path (it need not exist).

    Raises
    ------
    InputError
        ``rel`` is empty, not a string, absolute, or resolves outside ``root``.
    """
    if not isinstance(rel, str) or not rel.strip():
        raise InputError("path must be a non-empty string", file=file, column=key)
    p = Path(rel)
    if p.is_absolute():
        raise InputError(f"path '{rel}' is absolute; paths must be relative to the campaign folder",
                         file=file, column=key)
    full = (root / p).resolve()
    try:
        full.relative_to(root.resolve())
    except ValueError:
        raise InputError(f"path '{rel}' resolves outside the campaign folder", file=file, column=key) from None
    return full


def load_campaign(root: str | Path) -> Campaign:
    """Load and check ``<root>/bench.yaml``.

    Parameters
    ----------
    root : str or Path
        The campaign folder.

    Returns
    -------
    Campaign
        The campaign with its checked logs and limits.

    Raises
    ------
    InputError
        Missing folder or file, invalid YAML, unknown kind/format, duplicate log name, bad path.
    """
    from aliv3_ident.ingest.readers import FORMATS
    from aliv3_ident.ingest.tables import KINDS

    root = Path(root)
    if not root.is_dir():
        raise InputError("campaign folder not found", file=root)
    bench_path = root / BENCH_FILE
    bench = load_yaml(bench_path)
    if not isinstance(bench, dict):
        raise InputError("bench.yaml must be a mapping (key: value) at the top level", file=bench_path)
    name = str(bench.get("campaign") or root.name)
    if not _NAME.match(name):
        raise InputError(f"campaign name '{name}' may only use letters, digits, '_', '-', '.'",
                         file=bench_path, column="campaign")
    _walk_numbers(bench, "", bench_path)
    check_schema(bench, bench_path)
    limits = check_bench(bench, bench_path)
    logs_raw = bench.get("logs")
    if logs_raw is None:
        logs_raw = []
    if not isinstance(logs_raw, list):
        raise InputError("'logs' must be a list of {name, kind, format, path}", file=bench_path, column="logs")
    logs: dict[str, LogSpec] = {}
    for i, entry in enumerate(logs_raw):
        key = f"logs[{i}]"
        if not isinstance(entry, dict):
            raise InputError("each log must be a mapping with name, kind, format, path", file=bench_path, column=key)
        for req in ("name", "kind", "format", "path"):
            if req not in entry:
                raise InputError(f"missing '{req}'", file=bench_path, column=key)
        lname = str(entry["name"])
        if not _NAME.match(lname):
            raise InputError(f"log name '{lname}' may only use letters, digits, '_', '-', '.'",
                             file=bench_path, column=f"{key}.name")
        if lname in logs:
            raise InputError(f"duplicate log name '{lname}'", file=bench_path, column=f"{key}.name")
        kind, fmt = str(entry["kind"]), str(entry["format"])
        if kind not in KINDS:
            raise InputError(f"unknown kind '{kind}' (known: {', '.join(sorted(KINDS))})",
                             file=bench_path, column=f"{key}.kind")
        if fmt not in FORMATS:
            raise InputError(f"unknown format '{fmt}' (known: {', '.join(sorted(FORMATS))})",
                             file=bench_path, column=f"{key}.format")
        path = resolve_inside(root, entry["path"], file=bench_path, key=f"{key}.path")
        _check_log_file(path)
        meta = {k: v for k, v in entry.items() if k not in ("name", "kind", "format", "path")}
        for mk, mv in list(meta.items()):
            if mk.endswith("_path") or mk == "generator":
                resolve_inside(root, str(mv), file=bench_path, key=f"{key}.{mk}")
        _check_log_meta(meta, limits, bench_path, key)
        logs[lname] = CampaignLog(lname, kind, fmt, path, meta, limits=limits)
    return Campaign(root=root, name=name, bench=bench, logs=logs, limits=limits)


# --------------------------------------------------------------------------------------------
# Physical bounds of the bench.yaml quantities (inclusive; in the unit given).  A value outside is
# refused at load, naming the key: it is a typo (1e308, a negative radius), not a measurement.
BENCH_BOUNDS: dict[str, tuple] = {
    # key: (unit or None for a plain number, low, high, integer?)
    "vehicle.mass": ("kg", 0.001, 1000.0, False),
    "vehicle.cg_height": ("m", -10.0, 10.0, False),
    "vehicle.arm_length": ("m", 0.001, 10.0, False),
    "propeller.radius": ("m", 0.001, 5.0, False),
    "propeller.diameter": ("m", 0.002, 10.0, False),
    "propeller.pitch": ("m", 0.0, 10.0, False),
    "propeller.blades": (None, 1, 20, True),
    "conditions.temperature": ("K", 150.0, 400.0, False),
    "conditions.pressure": ("Pa", 1e3, 2e5, False),
    "conditions.air_density": ("kg/m^3", 0.01, 10.0, False),
    "conditions.gravity": ("m/s^2", 0.1, 30.0, False),
    "conditions.sea_level_pressure": ("Pa", 5e4, 1.2e5, False),
    "battery.cells": (None, 1, 24, True),
    "battery.capacity": ("C", 36.0, 3.6e6, False),           # 10 mAh .. 1000 Ah
    "battery.c_rating": (None, 0.1, 1000.0, False),
    "battery.nominal_voltage": ("V", 0.1, 60.0, False),
    "actuator.pwm_min": ("us", 500.0, 2500.0, False),
    "actuator.pwm_max": ("us", 500.0, 2500.0, False),
    "actuator.dead_zone": ("us", 500.0, 2500.0, False),
    "actuator.quantization": ("us", 0.001, 100.0, False),
    "assumptions.motor_time_constant": ("s", 1e-4, 10.0, False),
    "sensors.sample_rate": ("Hz", 0.01, 1e5, False),
    "settings.inertia.prism_inertia_kg_m2": (None, 1e-9, 1e3, False),
    "settings.inertia.amplitude_resolution_deg": (None, 0.0, 90.0, False),
    "settings.inertia.period_resolution_s": (None, 0.0, 100.0, False),
}
#: Sections of bench.yaml that must be mappings when present.
SECTIONS = ("vehicle", "propeller", "conditions", "battery", "actuator", "assumptions", "sensors", "settings")
#: Largest distance of a rotor or of the IMU from the CG (m).
MAX_POSITION_M = 10.0
#: Most rotors a vehicle may list.
MAX_ROTORS = 16
#: ESC range when bench.yaml has no actuator.pwm_min / pwm_max (the thesis's Arduino code).
DEFAULT_PWM_US = (900.0, 2100.0)


def _walk_numbers(node, key, path):
    """Refuse non-finite or absurdly large numbers anywhere in bench.yaml (naming the dotted key)."""
    import math

    stack = [(node, key)]
    while stack:
        n, k = stack.pop()
        if isinstance(n, dict):
            stack.extend((v, f"{k}.{kk}" if k else str(kk)) for kk, v in n.items())
        elif isinstance(n, list):
            stack.extend((v, f"{k}[{i}]") for i, v in enumerate(n))
        elif isinstance(n, (int, float, str)) and not isinstance(n, bool):
            if isinstance(n, str):      # YAML 1.1 reads 1e308 (no '.') as text: check it as a number
                if not _NUMBER_TEXT.match(n):
                    continue
                n = float(n)
            if isinstance(n, float) and not math.isfinite(n):
                raise InputError(f"{n} is not a finite number", file=path, column=k)
            if abs(n) > MAX_BENCH_NUMBER:
                raise InputError(f"{n:g} is beyond any physical value (|x| <= {MAX_BENCH_NUMBER:g} here)",
                                 file=path, column=k)


def _motor_id(v) -> str | None:
    """'3' for 3 or "3"; None when ``v`` is not a positive integer."""
    if isinstance(v, bool):
        return None
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    s = str(v).strip()
    return s if s.isdigit() and int(s) > 0 and not s.startswith("0") else None


def _check_position(v, path, key):
    node = v["value"] if isinstance(v, dict) and "value" in v else v
    if not isinstance(node, list) or len(node) != 3:
        raise InputError(f"position must be [x, y, z] (three numbers, m); got {node!r}", file=path, column=key)
    unit = v.get("unit", "m") if isinstance(v, dict) else "m"
    vals = bench_value({"p": {"value": node, "unit": unit}}, "p", "m", file=str(path))
    for i, x in enumerate(vals):
        if abs(x) > MAX_POSITION_M:
            raise InputError(f"{x:g} m is farther than {MAX_POSITION_M:g} m from the CG", file=path, column=f"{key}[{i}]")


def check_bench(bench: dict, path) -> dict:
    """Check the known quantities of bench.yaml (types, bounds, consistency); return the limits the
    log tables are checked against.

    Parameters
    ----------
    bench : dict
        The parsed bench.yaml.
    path : str or Path
        The bench.yaml file, named in the errors.

    Returns
    -------
    dict
        ``{"rotors": ("1", ...) or None, "pwm_us": (lo, hi)}``, the ESC range in us.

    Raises
    ------
    InputError
        A quantity of the wrong type, outside its physical range (``BENCH_BOUNDS``) or inconsistent.
    """
    _walk_numbers(bench, "", path)
    for sec in SECTIONS:
        if bench.get(sec) is not None and not isinstance(bench[sec], dict):
            raise InputError("must be a mapping (key: value)", file=path, column=sec)
    for stage, st in (bench.get("settings") or {}).items():
        if st is not None and not isinstance(st, dict):
            raise InputError("stage settings must be a mapping (key: value)", file=path, column=f"settings.{stage}")
    for key, (unit, lo, hi, integer) in BENCH_BOUNDS.items():
        v = bench_value(bench, key, unit, file=str(path), required=key == "vehicle.mass" and "vehicle" in bench)
        if v is None:
            continue
        if isinstance(v, (str, list)):
            raise InputError(f"expected one number{f' in {unit}' if unit else ''}, got {v!r}", file=path, column=key)
        if integer and not float(v).is_integer():
            raise InputError(f"{v:g} is not a whole number", file=path, column=key)
        if not lo <= v <= hi:
            raise InputError(f"{v:g}{f' {unit}' if unit else ''} is outside the physical range {lo:g}..{hi:g}"
                             f"{f' {unit}' if unit else ''}", file=path, column=key)
    pmin = bench_value(bench, "actuator.pwm_min", "us", DEFAULT_PWM_US[0], file=str(path))
    pmax = bench_value(bench, "actuator.pwm_max", "us", DEFAULT_PWM_US[1], file=str(path))
    if pmin >= pmax:
        raise InputError(f"pwm_min {pmin:g} us is not below pwm_max {pmax:g} us", file=path, column="actuator.pwm_min")
    dz = bench_value(bench, "actuator.dead_zone", "us", None, file=str(path))
    if dz is not None and not pmin <= dz <= pmax:
        raise InputError(f"dead_zone {dz:g} us is outside pwm_min..pwm_max ({pmin:g}..{pmax:g} us)",
                         file=path, column="actuator.dead_zone")
    propeller_radius(bench, file=str(path))
    if (bench.get("sensors") or {}).get("position") is not None:
        _check_position(bench["sensors"]["position"], path, "sensors.position")
    rotors = (bench.get("vehicle") or {}).get("rotors")
    ids = None
    if rotors is not None:
        if not isinstance(rotors, dict) or not rotors:
            raise InputError('must map rotor ids to {position: [x, y, z], spin: cw|ccw}', file=path,
                             column="vehicle.rotors")
        if len(rotors) > MAX_ROTORS:
            raise InputError(f"{len(rotors)} rotors; at most {MAX_ROTORS}", file=path, column="vehicle.rotors")
        ids = []
        for rid, r in rotors.items():
            key = f"vehicle.rotors.{rid}"
            mid = _motor_id(rid)
            if mid is None or mid in ids:
                raise InputError(f"rotor id '{rid}' must be a positive whole number, used once", file=path, column=key)
            ids.append(mid)
            if not isinstance(r, dict) or "position" not in r:
                raise InputError("each rotor needs position [x, y, z] (m) and spin cw|ccw", file=path, column=key)
            _check_position(r["position"], path, f"{key}.position")
            if r.get("spin") not in ("cw", "ccw"):
                raise InputError(f"spin must be cw or ccw, got {r.get('spin')!r}", file=path, column=f"{key}.spin")
            if r.get("thrust_axis") is not None:
                _check_axis(r["thrust_axis"], path, f"{key}.thrust_axis")
        ids = tuple(ids)
        _check_same_as(rotors, ids, path)
    for stage in ("motors", "propellers", "hover"):
        _check_per_motor(((bench.get("settings") or {}).get(stage) or {}), ids, (pmin, pmax), path, f"settings.{stage}")
    return {"rotors": ids, "pwm_us": (pmin, pmax)}


def _check_axis(v, path, key):
    """A rotor's ``thrust_axis``: three numbers (body FRD, any length but zero)."""
    if not isinstance(v, list) or len(v) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                         for x in v):
        raise InputError(f"thrust_axis must be [x, y, z] (three numbers, body FRD); got {v!r}", file=path, column=key)
    if not any(x != 0 for x in v):
        raise InputError("thrust_axis is the zero vector", file=path, column=key)


def _check_same_as(rotors: dict, ids: tuple, path) -> None:
    """``same_as: k`` names another rotor of ``vehicle.rotors`` that has no ``same_as`` itself."""
    by_id = {_motor_id(rid): r for rid, r in rotors.items()}
    for rid, r in rotors.items():
        if r.get("same_as") is None:
            continue
        key = f"vehicle.rotors.{rid}.same_as"
        k = _motor_id(r["same_as"])
        if k is None or k not in ids:
            raise InputError(f"same_as {r['same_as']!r} is not a rotor of vehicle.rotors ({', '.join(ids)})",
                             file=path, column=key)
        if k == _motor_id(rid):
            raise InputError("a rotor cannot be the same as itself", file=path, column=key)
        if by_id[k].get("same_as") is not None:
            raise InputError(f"rotor {k} is itself same_as {by_id[k]['same_as']}; name the rotor with the data",
                             file=path, column=key)


def _check_per_motor(node, ids, pwm, path, key):
    """Per-motor settings (``{"1": ...}`` under a key ending in ``_us``) name known rotors; PWM
    ranges ``[lo, hi]`` (keys ending in ``range_us`` / ``region_us``) are ordered and within the ESC range."""
    if not isinstance(node, dict):
        return
    for k, v in node.items():
        sub = f"{key}.{k}"
        ks = str(k)
        if ks.endswith(("range_us", "region_us")) and isinstance(v, list):
            _check_range(v, pwm, path, sub)
        if ks.endswith("_us") and isinstance(v, dict):
            for m, mv in v.items():
                mid = _motor_id(m)
                if mid is None or (ids is not None and mid not in ids):
                    raise InputError(f"unknown motor '{m}' (vehicle.rotors has {', '.join(ids or ())})",
                                     file=path, column=f"{sub}.{m}")
                if ks.endswith(("range_us", "region_us")) and isinstance(mv, list):
                    _check_range(mv, pwm, path, f"{sub}.{m}")
        elif isinstance(v, dict):
            _check_per_motor(v, ids, pwm, path, sub)


def _check_range(v, pwm, path, key):
    if len(v) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise InputError(f"expected [low, high] in us, got {v!r}", file=path, column=key)
    if not v[0] < v[1]:
        raise InputError(f"low {v[0]:g} is not below high {v[1]:g}", file=path, column=key)
    if v[0] < pwm[0] or v[1] > pwm[1]:
        raise InputError(f"[{v[0]:g}, {v[1]:g}] us is outside the ESC range {pwm[0]:g}..{pwm[1]:g} us "
                         "(actuator.pwm_min..pwm_max)", file=path, column=key)


def _check_log_file(path: Path) -> None:
    """A listed log that exists must be a regular file no larger than the readers' limit (checked
    before anything hashes or reads it; a missing file is reported by the stage that needs it)."""
    from aliv3_ident.ingest.readers import MAX_LOG_BYTES

    if path.is_dir():
        raise InputError("is a folder, expected a log file", file=path)
    if path.exists():
        if not path.is_file():
            raise InputError("is not a regular file", file=path)
        size = path.stat().st_size
        if size > MAX_LOG_BYTES:
            raise InputError(f"file is {size} bytes; a log may be at most {MAX_LOG_BYTES} bytes", file=path)


def _check_log_meta(meta: dict, limits: dict, path, key: str) -> None:
    """Stage metadata of one log entry: a known ``motor``, a ``pwm_us`` within the ESC range,
    a mapping for ``datasheet``."""
    if "motor" in meta:
        mid = _motor_id(meta["motor"])
        ids = limits.get("rotors")
        if mid is None or (ids is not None and mid not in ids):
            raise InputError(f"unknown motor '{meta['motor']}'"
                             + (f" (vehicle.rotors has {', '.join(ids)})" if ids else ""), file=path,
                             column=f"{key}.motor")
    if "pwm_us" in meta:
        v = meta["pwm_us"]
        lo, hi = limits["pwm_us"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
            raise InputError(f"pwm_us {v!r} is not a PWM within the ESC range {lo:g}..{hi:g} us "
                             "(actuator.pwm_min..pwm_max)", file=path, column=f"{key}.pwm_us")
    if "datasheet" in meta and not isinstance(meta["datasheet"], dict):
        raise InputError("datasheet must be a mapping (usually the alias *apm1)", file=path, column=f"{key}.datasheet")
