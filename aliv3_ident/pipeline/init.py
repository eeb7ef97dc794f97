"""``aliv3-ident init DIR``: a commented bench.yaml draft for the logs found in a folder.

Each file is tried with the existing readers (:mod:`aliv3_ident.ingest.readers`) in the order
RCbenchmark/Tyto CSV, UIUC catalogue, sensor CSV, tidy CSV, ULog, DataFlash; what a reader accepts
and :func:`aliv3_ident.ingest.tables.validate` passes becomes a ``logs`` entry of the kind it matched.
A flight log gives one entry per sensor it holds; a sensor the reader refuses (not logged, all zero,
not at rest) is written commented out with the reader's reason, so the draft runs as it is.  The
draft is stand-only, IMU-only or both, with a commented ``vehicle`` block to fill in; its comments
say what was guessed (motor ids, sensor conditions, the propeller).  An existing bench.yaml is never
overwritten.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from aliv3_ident.core.errors import InputError

#: Tidy-CSV kinds init recognises by their columns (the noise kinds go through the sensor CSV reader;
#: inertia_trace and motor_test need keys only the user knows).
TIDY_KINDS = ("inertia_oscillations", "pwm_rpm", "time_rpm", "battery_vs_supply", "pwm_rpm_per_volt", "bec",
              "endurance")
NOISE_KINDS = ("imu_noise", "compass_noise", "baro_noise")
#: File-name words taken to mean the motors were spinning when a sensor log was recorded.
MOTORS_ON_WORDS = re.compile(r"(motors?_?on|spinning|running|idle|hover|flying)", re.I)


class _Spec:
    """The bits of a LogSpec a reader looks at (path, format, kind, meta)."""

    def __init__(self, path: Path, fmt: str, kind: str, name: str = "draft"):
        self.path, self.format, self.kind, self.name, self.meta = path, fmt, kind, name, {}


def _try(path: Path, fmt: str, kind: str):
    """``(table, None)`` when the reader of ``fmt`` reads ``path`` as ``kind`` and the table passes the
    kind's checks, else ``(None, reason)``."""
    from aliv3_ident.ingest.readers import read_log
    from aliv3_ident.ingest.tables import KINDS, validate

    try:
        df = read_log(_Spec(path, fmt, kind))
        if kind in KINDS:
            validate(df, kind)
        if kind in NOISE_KINDS:
            _not_constant(df, kind)
        return df, None
    except InputError as e:
        return None, e.message
    except Exception as e:  # noqa: BLE001 - a reader's crash on a foreign file only means "not this format"
        return None, f"{type(e).__name__}: {e}"


def _not_constant(df, kind: str) -> None:
    """Refuse a sensor record with a sensor column of ``kind`` that holds one value on every row (that
    axis was not logged: the noise stage refuses it)."""
    from aliv3_ident.ingest.tables import KINDS

    pats = [re.compile(p) for p in KINDS[kind].one_of]
    cols = [c for c in df.columns if any(p.match(c) for p in pats)]
    flat = [c for c in cols if df[c].nunique(dropna=True) <= 1]
    if flat and set(flat) <= {"altitude_m", "heading_rad"} and len(flat) < len(cols):
        return          # a constant derived channel beside a logged one: the stage only warns
    if flat:
        heads = df.attrs.get("headers") or {}
        raise InputError(f"{', '.join(repr(heads.get(c, c)) for c in flat)} constant on every row: not logged")


def detect(path: Path) -> list[dict]:
    """The log entries ``path`` can feed: ``{kind, format, ok, why, note}`` each (``ok`` False: a
    sensor the reader refused, ``why`` says why); empty when no reader knows the file.

    Parameters
    ----------
    path : Path
        One file of the folder.
    """
    ext = path.suffix.lower()
    head = path.open("rb").read(4096)
    if ext == ".ulg" or head.startswith(b"ULog"):
        return _flight(path, "ulog")
    if ext == ".bin" or head[:2] == b"\xa3\x95":
        return _flight(path, "dataflash")
    if b"\x00" in head:
        return []
    text = head.decode("utf-8", "replace").lstrip("\ufeff")
    first = next((ln for ln in text.splitlines() if ln.strip()), "")
    if [h.upper() for h in first.split()] == ["RPM", "CT", "CP"]:
        df, why = _try(path, "uiuc", "propeller_catalogue")
        return [{"kind": "propeller_catalogue", "format": "uiuc", "ok": df is not None, "why": why, "table": df}]
    if "ESC" in first and "Thrust" in first:
        df, why = _try(path, "rcbenchmark", "thrust_stand")
        return [{"kind": "thrust_stand", "format": "rcbenchmark", "ok": df is not None, "why": why}]
    for kind in TIDY_KINDS:
        df, _ = _try(path, "csv", kind)
        if df is not None:
            return [{"kind": kind, "format": "csv", "ok": True, "why": None}]
    out = []
    for kind in NOISE_KINDS:
        df, why = _try(path, "sensor_csv", kind)
        if df is not None or "not logged" in (why or ""):    # read, but the sensor was not logged: say so
            out.append({"kind": kind, "format": "sensor_csv", "ok": df is not None, "why": why, "table": df})
    return out


def _flight(path: Path, fmt: str) -> list[dict]:
    """One entry per sensor kind of a ULog / DataFlash log, refused sensors kept with their reason."""
    out = []
    for kind in NOISE_KINDS:
        df, why = _try(path, fmt, kind)
        out.append({"kind": kind, "format": fmt, "ok": df is not None, "why": why, "table": df})
    return out


def _name(stem: str, kind: str, used: set) -> str:
    """A unique log name from the file stem (letters, digits, _)."""
    short = {"imu_noise": "imu", "compass_noise": "mag", "baro_noise": "baro"}.get(kind)
    base = re.sub(r"[^A-Za-z0-9_]+", "_", stem).strip("_")[:60] or "log"
    base = f"{base}_{short}" if short else base
    name, k = base, 2
    while name in used:
        name, k = f"{base}_{k}", k + 1
    used.add(name)
    return name


def scan(folder: Path) -> tuple[list[dict], list[str]]:
    """Every log entry found under ``folder`` (sorted by path) and the files no reader knew.

    Parameters
    ----------
    folder : Path
        The campaign folder.
    """
    from aliv3_ident.ingest.readers import MAX_LOG_BYTES

    entries, unknown, used = [], [], set()
    files = sorted(p for p in folder.rglob("*") if p.is_file() and not p.is_symlink()
                   and not any(part.startswith(".") for part in p.relative_to(folder).parts)
                   and p.name != "bench.yaml")
    for p in files:
        rel = p.relative_to(folder).as_posix()
        if p.stat().st_size > MAX_LOG_BYTES or p.stat().st_size == 0:
            unknown.append(f"{rel} (empty or larger than a log may be)")
            continue
        found = detect(p)
        if not found:
            unknown.append(rel)
            continue
        for e in found:
            entries.append(dict(e, path=rel, name=_name(p.stem, e["kind"], used)))
    _conditions(entries)
    for e in entries:
        e.pop("table", None)
    return entries, unknown


def _sensor_matrix(df, kind: str):
    """The samples of the sensor a noise kind is matched on (accelerometer, magnetometer, pressure),
    held repeats dropped; None without such columns."""
    import numpy as np

    pat = {"imu_noise": r"^acc_[xyz]_m_s2$", "compass_noise": r"^mag_[xyz]_(T|counts)$",
           "baro_noise": r"^pressure_Pa$"}[kind]
    cols = [c for c in df.columns if re.match(pat, c)]
    if not cols:
        return None
    V = df[cols].to_numpy(float)
    keep = np.ones(len(V), bool)
    keep[1:] = np.any(V[1:] != V[:-1], axis=1)
    return V[keep]


def _conditions(entries: list[dict]) -> None:
    """``condition`` of every noise entry: guessed from its file name (:data:`MOTORS_ON_WORDS`), then one
    condition for entries that hold the same record (a .BIN and its CSV extract: motors_on when either
    name says so), as the noise stage refuses one record under two conditions."""
    from aliv3_ident.identify.noise_stats import duplicate_rows

    noise = [e for e in entries if e["kind"] in NOISE_KINDS]
    for e in noise:
        e["condition"] = "motors_on" if MOTORS_ON_WORDS.search(e["path"]) else "motors_off"
    mats = {id(e): _sensor_matrix(e["table"], e["kind"]) if e.get("table") is not None else None for e in noise}
    for j, b in enumerate(noise):
        for a in noise[:j]:
            va, vb = mats[id(a)], mats[id(b)]
            if a["kind"] != b["kind"] or a["path"] == b["path"] or va is None or vb is None:
                continue
            if duplicate_rows(va, vb) is not None:
                cond = "motors_on" if "motors_on" in (a["condition"], b["condition"]) else "motors_off"
                for e in (a, b):
                    e["condition"] = cond
                b["same_as"] = a["path"]


def _entry_line(e: dict, motor: int | None) -> str:
    """One ``logs`` line (flow mapping; the path JSON-quoted)."""
    items = [f"name: {e['name']}", f"kind: {e['kind']}", f"format: {e['format']}", f"path: {json.dumps(e['path'])}"]
    if motor is not None:
        items.append(f"motor: {motor}")
    if e["kind"] in NOISE_KINDS:
        items.append(f"condition: {e.get('condition', 'motors_off')}")
    line = "  - {" + ", ".join(items) + "}"
    if e.get("same_as"):
        line += f"   # the same record as {e['same_as']}: counted once, one condition"
    return line


def draft(folder: Path, entries: list[dict], unknown: list[str]) -> str:
    """The bench.yaml text for ``entries`` (see :func:`scan`), with comments on every guess.

    Parameters
    ----------
    folder : Path
        The campaign folder (its name is the campaign's).
    entries : list of dict
        The detected log entries.
    unknown : list of str
        Files no reader knew (listed in a comment).
    """
    ok = [e for e in entries if e["ok"]]
    kinds = {e["kind"] for e in ok}
    stand = [e for e in ok if e["kind"] == "thrust_stand"]
    noise = [e for e in ok if e["kind"] in NOISE_KINDS]
    bench_kinds = kinds - set(NOISE_KINDS)
    what = ("stand-only" if bench_kinds and not noise else "IMU-only" if noise and not bench_kinds
            else "bench and sensor logs" if ok else "no usable log")
    camp = re.sub(r"[^A-Za-z0-9_.-]+", "_", folder.resolve().name).strip("_.") or "campaign"
    L = ["# bench.yaml draft written by 'aliv3-ident init': check every line marked GUESS.",
         "# Keys: docs/bench_yaml.md; worked examples: docs/examples.md.",
         f"# What init found: {len(ok)} log entr{'y' if len(ok) == 1 else 'ies'} ({what}).",
         "schema: aliv3-ident/bench/1", f"campaign: {camp}",
         f"description: {json.dumps('Draft from aliv3-ident init (' + what + ').')}", ""]
    L += _vehicle_comment(len(stand))
    L += _propeller_lines(ok, stand)
    L += ["logs:"] if ok else ["logs: []"]
    for i, e in enumerate(stand):
        if i == 0:
            L.append("  # GUESS: one motor per thrust-stand log (motor 1, 2, ...); give logs of ONE motor "
                     "(e.g. on 2S and 3S) the same id")
        L.append(_entry_line(e, i + 1))
    for e in ok:
        if e["kind"] != "thrust_stand":
            if e["kind"] in NOISE_KINDS and e is noise[0]:
                L.append("  # GUESS: condition from the file name (motors_on if it says on/spinning/idle/hover, "
                         "else motors_off); one record in two files gets one condition")
            L.append(_entry_line(e, None))
    for e in entries:
        if not e["ok"]:
            L.append(f"  # left out, the reader refused it: {e['why']}")
            L.append("  # " + _entry_line(e, 1 if e["kind"] == "thrust_stand" else None).strip())
    if unknown:
        L += ["", "# Files no reader recognised (not RCbenchmark/Tyto CSV, UIUC .txt, sensor or tidy CSV, "
              "ULog, DataFlash .BIN):"]
        L += [f"#   {u}" for u in unknown]
    return "\n".join(L) + "\n"


def _vehicle_comment(n_stand: int) -> list[str]:
    """The commented vehicle block to fill in (one rotor per stand log, at least 4)."""
    n = max(n_stand, 4)
    L = ["# Without a vehicle block the campaign is stand-only / IMU-only: hover, feasibility and the",
         "# simulator are skipped. To fly the model, fill in and uncomment (docs/bench_yaml.md",
         "# 'Describing a vehicle'); every rotor needs a stand log of its own or same_as: <id>.",
         "# vehicle:", "#   mass: {value: 1.5, unit: kg}          # FILL IN",
         "#   arm_length: {value: 0.25, unit: m}     # FILL IN", "#   rotors:"]
    for i in range(1, n + 1):
        same = "" if i <= max(n_stand, 1) else ", same_as: 1"
        L.append(f'#     "{i}": {{position: [x, y, 0.0], spin: {"ccw" if i % 2 else "cw"}{same}}}   # FILL IN (m, body FRD)')
    return L + ["# battery: {nominal_voltage: {value: 11.1, unit: V}}   # FILL IN for the hover PWM", ""]


def _propeller_lines(ok: list[dict], stand: list[dict]) -> list[str]:
    """The propeller block (commented when nothing says the size) and the conditions comment."""
    from aliv3_ident.ingest.bench_values import size_from_file_name

    cats = [e for e in ok if e["kind"] == "propeller_catalogue"]
    L = []
    got = next((size_from_file_name(e["path"]) for e in cats if size_from_file_name(e["path"])), None)
    if got is not None:
        L += [f"# GUESS: propeller diameter {got[0]:.4g} m from the catalogue's file name ({got[1]});",
              "# give propeller.diameter (or size) to override it."]
    if stand or cats:
        L += ["# propeller:                               # FILL IN: C_T, C_P need the radius (K_T, K_Q do not)",
              '#   size: "10x4.7"                        # diameter x pitch, inches (or diameter: {value: 254, unit: mm})',
              "#   blades: 2",
              "# conditions: {temperature: {value: 20, unit: degC}, pressure: {value: 1013, unit: hPa}}",
              "#   # without them C_T, C_P use the ISA density 1.225 kg/m^3, flagged assumed", ""]
    return L


def init_command(args, run_hint: str = "aliv3-ident") -> int:
    """``init DIR``: write DIR/bench.yaml from the logs found in DIR; refuse to overwrite one (exit 2).

    Parameters
    ----------
    args : argparse.Namespace
        ``args.folder``: the folder holding the logs.
    run_hint : str
        How the program is started (``python pipeline.py``, ``aliv3-ident``), for the closing line.
    """
    folder = Path(args.folder)
    if not folder.is_dir():
        raise InputError("is not a folder (init DIR looks at the logs in DIR)", file=folder)
    target = folder / "bench.yaml"
    if target.exists() or target.is_symlink():
        raise InputError("already exists; init never overwrites it (edit it, or move it away and run init again)",
                         file=target)
    entries, unknown = scan(folder)
    text = draft(folder, entries, unknown)
    try:
        with open(target, "x", encoding="utf-8") as f:
            f.write(text)
    except FileExistsError:
        raise InputError("already exists; init never overwrites it", file=target) from None
    for e in entries:
        state = "" if e["ok"] else f" (left out, commented: {e['why']})"
        print(f"  {e['path']}: {e['kind']} ({e['format']}){state}")
    for u in unknown:
        print(f"  {u}: not recognised")
    n = sum(e["ok"] for e in entries)
    print(f"wrote {target} ({n} log entr{'y' if n == 1 else 'ies'}); check the lines marked GUESS, then: "
          f"{run_hint} run --campaign {folder}")
    return 0
