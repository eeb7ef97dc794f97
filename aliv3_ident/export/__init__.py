"""Parameter files for simulators, made from params.yaml alone (stage ``export``).

Formats (``python pipeline.py export --format F``; ``run`` writes all of them):

=========  ==========================================  =========================================
json       ``exports/<stem>.json``                     params.yaml as JSON (schema-valid)
matlab     ``exports/<stem>_params.m``                 MATLAB/Octave/Simulink struct script
rotorpy    ``exports/rotorpy_<stem>.py``               RotorPy ``quad_params`` + helpers
gazebo     ``exports/gazebo/<stem>/model.sdf`` ...     PX4 Gazebo Classic model + motor plugins
gz         ``exports/gz/<stem>/model.sdf`` ...         gz-sim model + MulticopterMotorModel
urdf       ``exports/urdf/<stem>.urdf``                gym-pybullet-drones URDF
px4        ``exports/px4/<stem>_airframe``             PX4 airframe ``param set-default`` lines
=========  ==========================================  =========================================

``<stem>`` is the params tree's ``campaign`` made a safe file stem (:func:`model.file_stem`). Any
number of rotors (``motors."1".."N"``). Every file states its frame, units, noise convention and the status (identified, given, assumed,
derived, defaulted) of its values, and carries the sha256 of the params.yaml it was made from.
Settings (bench.yaml ``settings.export``, all optional): ``name`` (model name, default ``aliv3``),
``noise_set`` (IMU noise for single-set consumers, default ``motors_on``), ``rotor_mass_kg``
(Gazebo rotor links, default 0.010), ``rotor_velocity_slowdown`` (Gazebo, default 10).
A campaign without a ``vehicle`` block in params.yaml (stand-only, IMU-only) gets only the JSON and
MATLAB files of what was identified, with one warning saying there is no vehicle to export.
See docs/exports.md.
"""

from __future__ import annotations

import re

FORMATS = ("json", "matlab", "rotorpy", "gazebo", "gz", "urdf", "px4")


def build_exports(params: dict, fmt: str = "all", settings: dict | None = None, *, sha256: str = ""):
    """All export files for ``fmt`` from a parsed params.yaml (pure function).

    Parameters
    ----------
    params : dict
        params.yaml as parsed by ``yaml.safe_load``.
    fmt : str
        One of FORMATS or 'all'.
    settings : dict, optional
        bench.yaml ``settings.export``.
    sha256 : str
        sha256 of the params.yaml bytes, written into every file.

    Returns
    -------
    files : dict
        ``{path relative to exports/: text}``.
    model : Model
        The flattened model (values with status).
    warnings : list of str
        Skipped formats and flagged defaults.
    """
    from aliv3_ident.core.errors import InputError
    from aliv3_ident.export.reading import build_model

    settings = dict(settings or {})
    if fmt != "all" and fmt not in FORMATS:
        raise InputError(f"unknown export format '{fmt}' (choose from {', '.join(FORMATS)}, all)")
    name = str(settings.get("name", "aliv3"))
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name):
        raise InputError("must be a letter followed by letters, digits or '_' (a MATLAB identifier)",
                         file="bench.yaml", column="settings.export.name")
    m = build_model(params, sha256=sha256, name=name, noise_set=str(settings.get("noise_set", "motors_on")))
    want = FORMATS if fmt == "all" else (fmt,)
    if m.stand_only:   # no vehicle: the simulator formats would only say what it lacks (one warning says so)
        from aliv3_ident.export.model import NO_VEHICLE_FORMATS
        want = tuple(f for f in want if f in NO_VEHICLE_FORMATS)
    files: dict = {}
    warnings = list(m.warnings)
    for f in want:
        if f == "json":
            from aliv3_ident.export.json_export import export_json
            files.update(export_json(params, m))
        elif f == "matlab":
            from aliv3_ident.export.matlab import export_matlab
            files.update(export_matlab(m))
        elif f == "rotorpy":
            from aliv3_ident.export.rotorpy import export_rotorpy
            fs, w = export_rotorpy(m)
            files.update(fs)
            warnings += w
        elif f in ("gazebo", "gz"):
            from aliv3_ident.export.gazebo import export_gazebo
            try:
                fs, w = export_gazebo(f, m, settings)
            except ValueError as e:
                raise InputError(str(e), file="bench.yaml", column="settings.export.rotor_mass_kg") from None
            files.update(fs)
            warnings += w
        elif f == "urdf":
            from aliv3_ident.export.urdf import export_urdf
            fs, w = export_urdf(m)
            files.update(fs)
            warnings += w
        elif f == "px4":
            from aliv3_ident.export.px4 import export_px4
            fs, w = export_px4(m)
            files.update(fs)
            warnings += w
    return files, m, warnings


def export_stage(inp):
    """Stage ``export``: the parsed params.yaml (``inp.params``) -> files under exports/.

    The requested format is ``inp.options['format']`` (default 'all').  Returns the files
    (written atomically by the runner), a listing in ``results`` and checks: the JSON export against
    the package's schema, and every exported core value against params.yaml.

    Parameters
    ----------
    inp : StageInput
        The runner's input (``params``, ``params_sha256``, ``options``, ``settings``).
    """
    import json

    from aliv3_ident.core.errors import InputError
    from aliv3_ident.core.results import Check, StageResult

    if inp.params is None:
        raise InputError("no params.yaml given to the export stage; run 'python pipeline.py params' first")
    params = inp.params
    fmt = inp.options.get("format", "all")
    sha = inp.params_sha256
    files, m, warnings = build_exports(params, fmt, inp.settings, sha256=sha)
    checks = []
    json_file = f"{m.stem}.json"
    if json_file in files:
        from aliv3_ident.model.params import validate_params
        try:
            validate_params(json.loads(files[json_file]))
            checks.append(Check("exports.json.schema", "valid", None, status="info",
                                reason="the JSON export satisfies params.schema.json (no thesis number)"))
        except ValueError as e:
            checks.append(Check("exports.json.schema", str(e), None, status="differs",
                                reason="the JSON export does not satisfy params.schema.json"))
    for key, unit in (("mass", "kg"), ("K_T", "N*s^2/rad^2"), ("K_Q", "N*m*s^2/rad^2"), ("tau", "s")):
        if key in m.vals:
            checks.append(Check(f"exports.{key}", m.v(key), None, unit, "info",
                                f"the value the exports carry (no thesis number): {m.vals[key].status}: "
                                f"{m.vals[key].source}"))
    for r in m.rotors:
        if r.omega_max is not None:
            checks.append(Check(f"exports.motors.{r.id}.omega_max", r.omega_max.value, None, "rad/s", "info",
                                r.omega_max.source))
    skipped = sorted(set(FORMATS if fmt == "all" else (fmt,)) - {_fmt_of(p) for p in files})
    out = {f"exports/{p}": t for p, t in files.items()}
    results = {"exports": {"format": fmt, "files": sorted(out), "skipped_formats": skipped,
                           "params_sha256": sha, "missing_keys": m.missing, "status": m.status_table()}}
    manifest = {"params_sha256": sha, "params": "params.yaml", "format": fmt, "files": sorted(files),
                "skipped_formats": skipped, "warnings": warnings, "status": m.status_table()}
    out["exports/manifest.json"] = json.dumps(manifest, indent=1) + "\n"
    return StageResult(results=results, checks=checks, warnings=warnings, files=out)


def _fmt_of(path: str) -> str:
    if path.endswith(".json"):
        return "json"
    if path.endswith(".m"):
        return "matlab"
    if path.startswith("rotorpy_") and path.endswith(".py"):
        return "rotorpy"
    if path.startswith("gazebo/"):
        return "gazebo"
    if path.startswith("gz/"):
        return "gz"
    if path.startswith("urdf/"):
        return "urdf"
    if path.startswith("px4/"):
        return "px4"
    return path
