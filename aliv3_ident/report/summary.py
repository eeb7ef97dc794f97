"""What a run found, in a few lines: the headline identified numbers with units and uncertainty, the
verdict with each failed criterion (value, limit) and where the outputs are.

:func:`collect_summary` reads an output folder (params.yaml and the stages' result.json) into one
JSON-able mapping; :func:`format_summary` prints it for a terminal.  The same mapping heads the report
(:mod:`aliv3_ident.report.html`) and is what ``run --json`` prints.
"""

from __future__ import annotations

import json
from pathlib import Path

#: params.yaml keys printed as headline numbers (dotted, ``*`` = every rotor / sensor / condition / axis).
HEADLINE = (
    "vehicle.inertia.*",
    "motors.*.rpm_per_volt.slope", "motors.*.rpm_per_volt.intercept",
    "propeller.K_T", "propeller.K_Q", "propeller.K_Q_shaft", "propeller.C_T", "propeller.C_P",
    "propeller.C_P_shaft",
    "sensors.*.spectral_power.motors_off.*", "sensors.*.spectral_power.motors_on.*",
    "motors.*.hover_thrust", "motors.*.hover_omega", "motors.*.hover_pwm",
)


def _is_quantity(node) -> bool:
    return isinstance(node, dict) and "value" in node and "unit" in node


def _match(tree: dict, pattern: str, prefix: str = ""):
    """(dotted key, quantity leaf) of ``tree`` matching ``pattern`` (``*`` matches one key)."""
    head, _, rest = pattern.partition(".")
    keys = sorted(tree, key=lambda k: (len(str(k)), str(k))) if head == "*" else [head]
    for k in keys:
        node = tree.get(k) if isinstance(tree, dict) else None
        key = f"{prefix}{k}"
        if not rest:
            if _is_quantity(node):
                yield key, node
        elif isinstance(node, dict) and not _is_quantity(node):
            yield from _match(node, rest, key + ".")


def _leaves(tree: dict, prefix: str = ""):
    for k, v in tree.items():
        if _is_quantity(v):
            yield f"{prefix}{k}", v
        elif isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")


def _entry(key: str, q: dict) -> dict:
    e = {"key": key, "value": q["value"], "unit": q.get("unit", "")}
    for f in ("stderr", "ci95"):
        if q.get(f) is not None:
            e[f] = q[f]
    flags = [f for f in ("assumed", "derived", "synthetic") if q.get(f)]
    if flags:
        e["flags"] = flags
    if q.get("stage"):
        e["stage"] = q["stage"]
    return e


def _results(out: Path, stage: str) -> dict:
    p = out / "stages" / stage / "result.json"
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def collect_summary(out: Path, stages=None) -> dict:
    """The run's answer, read from its output folder (see :func:`summarise`).

    Parameters
    ----------
    out : Path
        The output folder.
    stages : iterable of str, optional
        Stages whose skips and warnings are counted (default: every ``stages/<name>/result.json``).
    """
    import yaml

    out = Path(out)
    params = {}
    if (out / "params.yaml").exists():
        # libyaml where present (as the runner reads params.yaml): the pure-Python loader took ~0.3 s of a warm run
        params = yaml.load((out / "params.yaml").read_text(encoding="utf-8"),
                           Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}
    names = sorted(p.parent.name for p in (out / "stages").glob("*/result.json")) if stages is None else list(stages)
    results = {n: _results(out, n) for n in names}
    if "validate" not in results:
        results["validate"] = _results(out, "validate")
    s = summarise(params, results, campaign=out.name)
    s["skipped"] = {n: r for n, r in s["skipped"].items() if n in names}
    s["warnings"] = {n: k for n, k in s["warnings"].items() if n in names}
    outputs = {"folder": str(out)}
    for what, rel in (("params", "params.yaml"), ("report", "report.html"), ("exports", "exports"),
                      ("figures", "figures")):
        if (out / rel).exists():
            outputs[what] = str(out / rel)
    s["outputs"] = outputs
    return s


def summarise(params: dict, stages: dict, campaign: str = "") -> dict:
    """The run's answer from params.yaml and the stages' result records (pure).

    Parameters
    ----------
    params : dict
        The parsed params.yaml ({} when there is none).
    stages : dict
        Stage name -> its result.json record (``results``, ``skipped``, ``warnings``).
    campaign : str, optional
        Name used when params.yaml has none.

    Returns
    -------
    dict
        ``campaign``, ``identified`` (headline quantity leaves: key, value, unit, stderr/ci95, flags),
        ``n_identified`` (leaves computed by a stage), ``verdict`` (or None), ``verdict_summary``,
        ``failed`` ([{name, value, limit, unit, group, bench_test}]), ``not_evaluated``, ``skipped`` {stage: reason},
        ``warnings`` {stage: count}.
    """
    params = params or {}
    seen, identified = set(), []
    for pat in HEADLINE:
        for key, q in _match(params, pat):
            if key not in seen and q.get("stage"):
                seen.add(key)
                identified.append(_entry(key, q))
    n_ident = sum(1 for _, q in _leaves(params) if q.get("stage"))
    skipped = {n: r["skipped"] for n, r in stages.items() if (r or {}).get("skipped")}
    warnings = {n: len(r["warnings"]) for n, r in stages.items() if (r or {}).get("warnings")}
    val = (stages.get("validate") or {}).get("results") or {}
    crit = val.get("criteria") or {}
    failed = [{"name": n, "value": crit.get(n, {}).get("value"), "limit": crit.get(n, {}).get("limit"),
               "unit": crit.get(n, {}).get("unit"), "group": crit.get(n, {}).get("group"),
               "bench_test": crit.get(n, {}).get("bench_test")}
              for n in (val.get("failed") or [])]
    return {"campaign": params.get("campaign") or campaign, "identified": identified, "n_identified": n_ident,
            "verdict": val.get("verdict"), "verdict_summary": val.get("verdict_summary"), "failed": failed,
            "not_evaluated": list(val.get("not_evaluated") or []), "skipped": skipped, "warnings": warnings}


def fmt_number(v, digits: int = 4) -> str:
    """A number in ``digits`` significant digits (lists element-wise).

    Parameters
    ----------
    v : float, int, list or None
        The value.
    digits : int
        Significant digits.
    """
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt_number(x, digits) for x in v) + "]"
    if isinstance(v, (int, float)):
        return f"{v:.{digits}g}"
    return str(v)


def fmt_entry(e: dict, unit: bool = True) -> str:
    """``value ± stderr unit`` (or ``value (95 % [lo, hi])``), with its flags.

    Parameters
    ----------
    e : dict
        An ``identified`` entry of :func:`collect_summary` (value, stderr or ci95, unit, flags).
    unit : bool
        Append the unit.
    """
    text = fmt_number(e["value"])
    if e.get("stderr") is not None:
        text += f" ± {fmt_number(e['stderr'], 2)}"
    elif e.get("ci95") is not None:
        text += f" (95 % {fmt_number(e['ci95'], 3)})"
    if unit and e.get("unit") and e["unit"] != "1":
        text += f" {e['unit']}"
    if e.get("flags"):
        text += f" [{', '.join(e['flags'])}]"
    return text


def fmt_failed(f: dict) -> str:
    """``name: value (limit L unit); repeat: bench test`` of a failed criterion.

    Parameters
    ----------
    f : dict
        An entry of :func:`collect_summary`'s ``failed`` (name, value, limit, unit, bench_test).
    """
    unit = f" {f['unit']}" if f.get("unit") and f["unit"] != "1" else ""
    text = f"{f['name']}: {fmt_number(f.get('value'))}{unit} (limit {fmt_number(f.get('limit'))}{unit})"
    return text + (f"; repeat: {f['bench_test']}" if f.get("bench_test") else "")


def _grouped(identified: list) -> list:
    """Terminal lines of the headline numbers: inertia on one line, one line per motor (RPM/V line,
    hover point), the propeller coefficients, one line per sensor and condition."""
    by = {e["key"]: e for e in identified}
    lines = []
    inert = [e for k, e in by.items() if k.startswith("vehicle.inertia.")]
    if inert:
        lines.append("inertia: " + ", ".join(f"{e['key'].rsplit('.', 1)[1]} {fmt_entry(e, False)}" for e in inert)
                     + f" {inert[0]['unit']}")
    motors = sorted({k.split(".")[1] for k in by if k.startswith("motors.")}, key=lambda m: (len(m), m))
    for m in motors:
        parts = []
        sl, ic = by.get(f"motors.{m}.rpm_per_volt.slope"), by.get(f"motors.{m}.rpm_per_volt.intercept")
        if sl and ic:
            parts.append(f"omega/V = ({fmt_entry(sl)}) * PWM + ({fmt_entry(ic)})")
        hov = [by[f"motors.{m}.hover_{q}"] for q in ("thrust", "omega", "pwm") if f"motors.{m}.hover_{q}" in by]
        if hov:
            parts.append("hover " + ", ".join(fmt_entry(e) for e in hov))
        if parts:
            lines.append(f"motor {m}: " + "; ".join(parts))
    lines += [f"{k.split('.', 1)[1]} = {fmt_entry(e)}" for k, e in by.items() if k.startswith("propeller.")]
    groups: dict = {}
    for k, e in by.items():
        if k.startswith("sensors.") and ".spectral_power." in k:
            sensor, _, cond, axis = k.split(".")[1:5]
            groups.setdefault((sensor, cond), []).append((axis, e))
    for (sensor, cond), es in groups.items():
        flags = sorted({f for _, e in es for f in e.get("flags", [])})
        lines.append(f"{sensor} noise power {cond}: "
                     + ", ".join(f"{a} {fmt_entry(dict(e, flags=None), False)}" for a, e in es)
                     + f" {es[0][1]['unit']}" + (f" [{', '.join(flags)}]" if flags else ""))
    return lines


def format_summary(s: dict) -> str:
    """The summary as terminal lines.

    Parameters
    ----------
    s : dict
        :func:`collect_summary`'s result.
    """
    lines = [f"summary of {s['campaign']}:"]
    if s["identified"]:
        lines.append("  identified (value ± stderr, or its 95 % interval):")
        lines += [f"    {line}" for line in _grouped(s["identified"])]
        rest = s["n_identified"] - len(s["identified"])
        if rest > 0:
            lines.append(f"    ({rest} more identified values in params.yaml)")
    else:
        lines.append("  nothing was identified: no stage produced a number (see the skipped stages)")
    if s["verdict"]:
        lines.append(f"  validation verdict: {s['verdict']}"
                     + (f" ({s['verdict_summary']})" if s.get("verdict_summary") else ""))
        lines += [f"    failed {fmt_failed(f)}" for f in s["failed"]]
    else:
        why = s["skipped"].get("validate")
        lines.append("  validation verdict: none" + (f" (validate skipped: {why})" if why else ""))
    if s["skipped"]:
        lines.append(f"  skipped stages: {', '.join(s['skipped'])} (reasons: report.html, or list)")
    if s["warnings"]:
        lines.append(f"  warnings: {sum(s['warnings'].values())} ("
                     + ", ".join(f"{n} {k}" for n, k in s["warnings"].items()) + "; in report.html)")
    o = s["outputs"]
    lines.append(f"  outputs in {o['folder']}" + (f"; report {o['report']}" if "report" in o else ""))
    return "\n".join(lines)
