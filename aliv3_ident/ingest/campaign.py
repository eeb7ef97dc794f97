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

BENCH_FILE = "bench.yaml"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: its folder, name, the bench.yaml mapping and its logs."""

    root: Path
    name: str
    bench: dict
    logs: dict = field(default_factory=dict)   # name -> LogSpec

    def settings(self, stage: str) -> dict:
        """``settings.<stage>`` of bench.yaml ({} when absent)."""
        return dict((self.bench.get("settings") or {}).get(stage) or {})


def _yaml_load(path: Path):
    import yaml

    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except UnicodeDecodeError as e:
        raise InputError(f"not UTF-8 text ({e.reason} at byte {e.start})", file=path) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        row = mark.line + 1 if mark is not None else None
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        if "tag" in str(e):
            problem = f"YAML tags are not allowed ({problem}); write plain values"
        raise InputError(f"invalid YAML: {problem}", file=path, row=row) from None


def resolve_inside(root: Path, rel: str, *, file: Path, key: str) -> Path:
    """Resolve ``rel`` against ``root``; refuse absolute paths and anything outside ``root``."""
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
    bench = _yaml_load(bench_path)
    if not isinstance(bench, dict):
        raise InputError("bench.yaml must be a mapping (key: value) at the top level", file=bench_path)
    name = str(bench.get("campaign") or root.name)
    if not _NAME.match(name):
        raise InputError(f"campaign name '{name}' may only use letters, digits, '_', '-', '.'",
                         file=bench_path, column="campaign")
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
        meta = {k: v for k, v in entry.items() if k not in ("name", "kind", "format", "path")}
        for mk, mv in list(meta.items()):
            if mk.endswith("_path") or mk == "generator":
                resolve_inside(root, str(mv), file=bench_path, key=f"{key}.{mk}")
        logs[lname] = LogSpec(lname, kind, fmt, path, meta)
    return Campaign(root=root, name=name, bench=bench, logs=logs)


def bench_value(bench: dict, dotted: str, unit: str | None = None, default=None, *, required: bool = False,
                file: str = BENCH_FILE):
    """A number from bench.yaml given as ``x`` or ``{value: x, unit: u}``, converted to ``unit``.

    Conversion uses :mod:`aliv3_ident.core.units` when the written unit differs from the expected one.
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
        return [float(x) for x in node]
    if isinstance(node, str):
        return node
    try:
        val = float(node)
    except (TypeError, ValueError):
        raise InputError(f"'{node}' is not a number", file=file, column=dotted) from None
    if unit is None or given_unit is None or given_unit == unit:
        return val
    try:
        tok_g, fac_g, off_g = to_si(given_unit)
        tok_w, fac_w, off_w = to_si(unit)
    except KeyError as e:
        raise InputError(f"unknown unit '{e.args[0]}'", file=file, column=dotted) from None
    if tok_g != tok_w:
        raise InputError(f"unit '{given_unit}' cannot be converted to '{unit}'", file=file, column=dotted)
    return ((val * fac_g + off_g) - off_w) / fac_w
