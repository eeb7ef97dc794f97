"""Stage contract: what a stage gets (`StageInput`) and what it returns (`StageResult`).

Stages are pure functions ``f(StageInput) -> StageResult``; the runner does all reading and writing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class LogSpec:
    """One log of a campaign, as listed in bench.yaml (``path`` resolved inside the campaign)."""

    name: str
    kind: str
    format: str
    path: Path
    meta: dict = field(default_factory=dict)


@dataclass
class Check:
    """One comparison of a computed number with the thesis's printed one.

    ``status`` is 'matches', 'differs', 'warning' or 'info'; ``reason`` explains a difference.
    """

    name: str
    ours: Any = None
    thesis: Any = None
    unit: str = ""
    status: str = "info"
    reason: str = ""

    def to_dict(self) -> dict:
        return {k: _jsonable(v) for k, v in self.__dict__.items()}


@dataclass
class StageInput:
    """Everything a stage may look at; the runner fills it, the stage never opens a file.

    ``params`` (the parsed params.yaml) and ``params_sha256`` are set for the stages that run
    after ``params``; ``figures`` (output-relative path -> PNG bytes of the upstream stages'
    figures) and ``manifest`` only for the report.
    """

    tables: dict = field(default_factory=dict)      # log name -> DataFrame (SI columns)
    logs: dict = field(default_factory=dict)        # log name -> LogSpec
    settings: dict = field(default_factory=dict)    # bench.yaml settings.<stage>
    bench: dict = field(default_factory=dict)       # the whole bench.yaml mapping
    upstream: dict = field(default_factory=dict)    # stage name -> StageResult
    params: dict | None = None                      # parsed params.yaml (model stages)
    params_sha256: str = ""                         # sha256 of params.yaml's bytes
    options: dict = field(default_factory=dict)     # command-line options of this stage
    campaign: str = ""                              # campaign name
    figures: dict = field(default_factory=dict)     # upstream figure path -> PNG bytes (report)
    manifest: dict = field(default_factory=dict)    # the run manifest (report)

    def of_kind(self, *kinds: str) -> dict:
        """Tables of the logs whose kind is one of ``kinds`` (log name -> DataFrame)."""
        return {n: t for n, t in self.tables.items() if self.logs[n].kind in kinds}


@dataclass
class StageResult:
    """What a stage returns.  ``params`` is a partial params.yaml tree with quantity leaves."""

    params: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    skipped: str | None = None   # reason, when the stage had no input
    files: dict = field(default_factory=dict)   # path relative to the output folder -> str | bytes

    @classmethod
    def coerce(cls, obj) -> "StageResult":
        """Accept a StageResult or the plain dict that ``sim`` stages return."""
        if isinstance(obj, StageResult):
            return obj
        checks = [c if isinstance(c, Check) else Check(**c) for c in obj.get("checks", [])]
        return cls(params=obj.get("params", {}), results=obj.get("results", {}),
                   tables=obj.get("tables", {}), figures=obj.get("figures", {}),
                   checks=checks, warnings=list(obj.get("warnings", [])), skipped=obj.get("skipped"),
                   files=obj.get("files", {}))


def quantity(value, unit: str, *, stage: str | None = None, stderr=None, ci95=None,
             source: str | None = None, assumed: bool = False, note: str | None = None,
             synthetic: bool = False) -> dict:
    """A params.yaml leaf ``{value, unit, ...}`` with plain-Python numbers."""
    q = {"value": _jsonable(value), "unit": unit}
    if stderr is not None:
        q["stderr"] = _jsonable(stderr)
    if ci95 is not None:
        q["ci95"] = [_jsonable(ci95[0]), _jsonable(ci95[1])]
    if stage:
        q["stage"] = stage
    if source:
        q["source"] = source
    if assumed:
        q["assumed"] = True
    if synthetic:
        q["synthetic"] = True
    if note:
        q["note"] = note
    return q


def compare(name: str, ours: float, thesis: float, unit: str = "", *, digits: int | None = None,
            rel: float | None = None, reason_if_differs: str = "") -> Check:
    """Check ``ours`` against a printed thesis value.

    With ``digits`` the numbers match when ``ours`` rounds to the printed value at that many decimals;
    with ``rel`` when the relative difference is at most ``rel``.
    """
    if digits is not None:
        ok = abs(round(float(ours), digits) - float(thesis)) <= 0.5 * 10.0 ** (-digits) + 1e-12
    elif rel is not None:
        ok = abs(float(ours) - float(thesis)) <= rel * abs(float(thesis))
    else:
        ok = float(ours) == float(thesis)
    return Check(name=name, ours=_jsonable(ours), thesis=_jsonable(thesis), unit=unit,
                 status="matches" if ok else "differs", reason="" if ok else reason_if_differs)


def _jsonable(v):
    """numpy scalars/arrays -> plain Python (floats, lists)."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        return v
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return v
