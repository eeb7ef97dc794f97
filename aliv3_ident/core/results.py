"""Stage contract: what a stage gets (`StageInput`) and what it returns (`StageResult`).

Stages are pure functions ``f(StageInput) -> StageResult``; the runner does all reading and writing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class LogSpec:
    """One log of a campaign, as listed in bench.yaml (``path`` resolved inside the campaign).

    Attributes
    ----------
    name : str
        The log's name in bench.yaml.
    kind : str
        What the log measured (a table kind, e.g. ``stand``).
    format : str
        The reader that parses it.
    path : Path
        The file, resolved inside the campaign folder.
    meta : dict
        The log's other bench.yaml keys.
    """

    name: str
    kind: str
    format: str
    path: Path
    meta: dict = field(default_factory=dict)


@dataclass
class Check:
    """One comparison of a computed number with the thesis's printed one.

    Attributes
    ----------
    name : str
        What is compared.
    ours, thesis : Any
        The computed and the printed value (in ``unit``).
    unit : str
        Unit of both values.
    status : str
        'matches', 'differs', 'warning' or 'info'.
    reason : str
        Why the values differ.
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

    Attributes
    ----------
    tables : dict
        Log name -> DataFrame (SI columns).
    logs : dict
        Log name -> :class:`LogSpec`.
    settings : dict
        bench.yaml ``settings.<stage>``.
    bench : dict
        The whole bench.yaml mapping.
    upstream : dict
        Stage name -> :class:`StageResult` of the stages run before.
    params : dict or None
        The parsed params.yaml (model stages).
    params_sha256 : str
        sha256 of params.yaml's bytes.
    options : dict
        Command-line options of this stage.
    campaign : str
        Campaign name.
    figures : dict
        Upstream figure path -> PNG bytes (report).
    manifest : dict
        The run manifest (report).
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
    """What a stage returns.

    Attributes
    ----------
    params : dict
        A partial params.yaml tree with :func:`quantity` leaves.
    results : dict
        Stage results (JSON-able), written to ``results/<stage>.json``.
    tables : dict
        Name -> DataFrame written as tables.
    figures : dict
        Name -> matplotlib Figure, or the PNG bytes of a figure the stage saved itself.
    checks : list of Check
        Comparisons with the thesis.
    warnings : list of str
        Warnings to report.
    skipped : str or None
        Reason, when the stage had no input.
    files : dict
        Path relative to the output folder -> str or bytes.
    """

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
    """A params.yaml leaf ``{value, unit, ...}`` with plain-Python numbers.

    Parameters
    ----------
    value : float or array-like
        The value, in ``unit``.
    unit : str
        Its unit (SI token).
    stage : str, optional
        The stage that computed it.
    stderr : float, optional
        Standard error, in ``unit``.
    ci95 : (float, float), optional
        95 % confidence interval, in ``unit``.
    source : str, optional
        Where the value comes from (a datasheet, bench.yaml key, ...).
    assumed : bool
        Mark the value as assumed rather than measured.
    note : str, optional
        Free-text note.
    synthetic : bool
        Mark the value as coming from synthetic data.
    """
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
    with ``rel`` when the relative difference is at most ``rel``; with neither when equal.

    Parameters
    ----------
    name : str
        What is compared.
    ours, thesis : float
        The computed and the printed value (in ``unit``).
    unit : str
        Unit of both values.
    digits : int, optional
        Decimals printed in the thesis.
    rel : float, optional
        Relative tolerance [1].
    reason_if_differs : str
        The :attr:`Check.reason` when they differ.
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


def flag_synthetic(node, logs) -> list[str]:
    """Flag every quantity leaf of the params tree ``node`` ``synthetic: true`` when a log behind it is.

    Parameters
    ----------
    node : dict
        A stage's partial params tree (quantity leaves ``{value, unit, ...}``), changed in place.
    logs : Mapping
        The stage's ``StageInput.logs`` {name: LogSpec}; a log is synthetic when its bench.yaml entry
        says ``synthetic: true``.

    Returns
    -------
    list of str
        The synthetic logs' names (empty: nothing flagged).
    """
    names = sorted(n for n, spec in logs.items() if (getattr(spec, "meta", None) or {}).get("synthetic"))
    if names:
        _flag_leaves(node)
    return names


def _flag_leaves(node) -> None:
    for v in node.values():
        if isinstance(v, dict) and "value" in v:
            v["synthetic"] = True
        elif isinstance(v, dict):
            _flag_leaves(v)

