"""Campaign report: one self-contained HTML page (figures embedded as PNG data, no external links).

It starts with the answer: a summary box (verdict, each failed criterion with value and limit, the key
identified values, links to the figures), then a table of contents, the assumptions and warnings, and
a section per group of stages that ran (thesis order: 3.1, 3.2, 3.3, held-out prediction, 4.1,
4.2-4.3, validation, Monte Carlo, tilt, exports); skipped stages are listed once, not as empty sections.
Each section shows its figures, then its checks (with the thesis column only when bench.yaml's
``compare_thesis`` is true); the validation section lists each criterion by group, the Monte Carlo
section the per-controller success rates (Wilson 95 % intervals) and the sensitivity ranking, the
held-out section the prediction error beside the fit error, the exports section the files written.
`build_report` is pure, `report_stage` gathers the files.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

from aliv3_ident import __version__

SECTIONS = [
    ("3.1", "Mass properties", ["inertia"]),
    ("3.2", "Actuators: motors, battery, BEC, endurance, propellers", ["motors", "propellers", "hover"]),
    ("3.3", "Sensors", ["sensors", "noise"]),
    ("H", "Held-out prediction (identification validated on data it did not fit)", ["holdout"]),
    ("4.1", "Control: linearisation, controllability, LQR", ["linearize", "control"]),
    ("4.2-4.3", "Estimation and simulation results", ["scenarios", "realistic"]),
    ("V", "Validation verdict", ["validate"]),
    ("MC", "Monte Carlo robustness", ["montecarlo"]),
    ("T", "Tilt-rotor: tilting rotors, servos and GPS (the thesis's future work, 5.2)", ["tilt"]),
    ("X", "Simulator exports", ["export"]),
]

# figure file (without .png) -> thesis figure it re-draws
CAPTIONS = {
    "inertia_inertia": "Table 3.1 — vehicle moments of inertia (identified, recomputed, thesis)",
    "motors_fig3_7_pwm_rpm": "Figure 3.7 — PWM-RPM per motor with cubic splines",
    "motors_fig3_8_time_rpm": "Figure 3.8 — Time-RPM of motor 3: two regimes",
    "motors_fig3_9_battery_vs_supply": "Figure 3.9 — battery vs 11.1 V power supply",
    "motors_fig3_11_rpm_per_volt_time": "Figure 3.11 — RPM/V vs time, motor 3, 1450 us",
    "motors_fig3_12_rpm_per_volt": "Figure 3.12 — RPM/V vs PWM, all motors, with the regression lines",
    "motors_fig3_13_relative_error": "Figure 3.13 — relative error of the RPM/V model",
    "motors_fig3_14_bec": "Figure 3.14 — BEC vs no BEC",
    "motors_fig3_15_endurance": "Figure 3.15 — endurance: battery voltage over time",
    "propellers_fig3_16_ct": "Figure 3.16 — C_T, all motors",
    "propellers_fig3_17_cp": "Figure 3.17 — C_P, all motors",
    "scenarios_open_loop": "Figure 4.1 — open-loop response from hover (diverges)",
    "scenarios_lqr12_steps": "Figure 4.4 — 12-state LQR following X, Y, Z, psi steps (psi does not follow)",
    "control_fig4_5_poles12": "Figure 4.5 — closed-loop poles, 12-state LQR",
    "scenarios_hover6": "Figure 4.7 — 6-state LQR, first test (hover from rest at -1 m)",
    "scenarios_hover6_ic": "Figure 4.8 — 6-state LQR, third test (X0 = [0, 0, 0, -2, 0.2, 0.2])",
    "scenarios_hover6_perturbed": "Figure 4.9 — 6-state LQR, second test (attitude perturbation)",
    "scenarios_fig4_10_quantiser": "Figure 4.10 — response without the quantiser",
    "scenarios_hover6_discrete": "Figure 4.11 — discrete 6-state LQR, hover",
    "scenarios_hover6_discrete_ic": "Figure 4.12 — discrete 6-state LQR with initial conditions",
    "control_fig4_13_discrete_poles": "Figure 4.13 — discrete closed-loop poles",
    "realistic_fig4_15_attitude_estimation": "Figure 4.15 — attitude stabilisation with estimation feedback",
    "realistic_fig4_16_initial_condition": "Figure 4.16 — estimation feedback with initial conditions",
    "montecarlo_distributions": "Monte Carlo — distributions of the criteria over the drawn vehicles",
    "tilt_tilt_yaw_step": "Tilt-rotor — 30 deg yaw step achieved by tilting the swivel arms",
    "tilt_tilt_forward": "Tilt-rotor — 1 m/s forward flight with a level body",
    "tilt_tilt_position_hold": "Tilt-rotor — position hold with sensor noise (GPS included)",
    "propellers_stand_ct_cp": "Thrust stand — C_T and C_P per step against speed (hollow: steps not used)",
    "propellers_catalogue_comparison": "Propeller catalogue — C_T and C_P against speed (with the stand's steps)",
    "holdout_prediction_vs_fit": "Held-out prediction error beside the fit error, per criterion",
    "hover_hover_point": "Hover point — model thrust against PWM per motor at the nominal voltage, with each "
                         "rotor's hover thrust",
}

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;color:#1d2330;background:#f6f7f9}
header{background:#1d2b4f;color:#fff;padding:18px 28px}
header h1{margin:0 0 6px 0;font-size:22px} header .meta{font-size:13px;opacity:.85}
.verdict{display:inline-block;padding:4px 14px;border-radius:4px;font-weight:700;margin-left:10px}
.PASS{background:#2e9d5b;color:#fff}.FAIL{background:#c0392b;color:#fff}.NONE{background:#888;color:#fff}
main{padding:10px 28px 40px 28px;max-width:1300px}
section{background:#fff;border:1px solid #dde1e7;border-radius:6px;margin:18px 0;padding:6px 20px 16px 20px}
h2{font-size:19px;border-bottom:2px solid #1d2b4f;padding-bottom:4px} h3{font-size:15px;margin:14px 0 6px}
.figs{display:flex;flex-wrap:wrap;gap:12px} figure{margin:0;flex:0 1 560px;max-width:100%}
figure img{width:100%;border:1px solid #e3e6ea} figcaption{font-size:12px;color:#555}
table{border-collapse:collapse;font-size:12.5px;margin:6px 0;width:100%}
th,td{border:1px solid #dde1e7;padding:3px 6px;text-align:left;vertical-align:top}
th{background:#eef1f6} td.num{text-align:right;font-family:ui-monospace,Menlo,monospace}
.matches{color:#1e7d45;font-weight:600}.differs{color:#b9770e;font-weight:600}
.warning{color:#c0392b;font-weight:600}.info{color:#555}
.skipped{color:#777;font-style:italic} ul.warn li{color:#8a4b00;font-size:13px}
.small{font-size:12px;color:#555}
#summary{border:2px solid #1d2b4f} nav#toc{padding:0 20px} nav#toc ol{columns:2;font-size:13px}
ul.figlinks{columns:2;font-size:12.5px}
"""


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, float)):
        if v == 0:
            return "0"
        a = abs(v)
        return f"{v:.6g}" if 1e-3 <= a < 1e6 else f"{v:.4e}"
    if isinstance(v, (list, tuple)):
        if len(v) > 8:
            return f"[{len(v)} values]"
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _diff(ours, thesis) -> str:
    if isinstance(ours, (int, float)) and isinstance(thesis, (int, float)) and not isinstance(ours, bool) \
            and not isinstance(thesis, bool):
        d = ours - thesis
        rel = f" ({100 * d / thesis:+.2f} %)" if thesis else ""
        return _fmt(d) + rel
    return ""


def _caption(fname: str) -> str:
    stem = fname[:-4] if fname.endswith(".png") else fname
    if stem in CAPTIONS:
        return CAPTIONS[stem]
    m = re.fullmatch(r"motors_stand_(.+)_plateaus", stem)
    if m:
        return f"Thrust-stand log {m.group(1)} — ESC command, speed and thrust with the plateaus found"
    if "_psd_" in stem or "_allan_" in stem:
        kind, sensor = stem.split("_", 2)[1:]
        return f"{'Welch PSD' if kind == 'psd' else 'Allan deviation'} — {sensor}, motors off vs on, datasheet level"
    return stem.replace("_", " ")


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _display_width(png: bytes) -> int:
    """On-page width in px: 80 % of the PNG's pixel width (read from its IHDR), so that a wide
    multi-panel figure gets a whole row and a single plot half of one, at the same text size."""
    width = int.from_bytes(png[16:20], "big") if png[:8] == b"\x89PNG\r\n\x1a\n" else 700
    return max(300, int(width * 0.8))


def checks_table(checks: list, thesis: bool = True) -> str:
    """HTML table of a stage's checks (name, ours, thesis, unit, difference, status, reason).

    Parameters
    ----------
    checks : list of dict
        :meth:`Check.to_dict` records.
    thesis : bool, optional
        Show the thesis and difference columns (False when the campaign does not compare with the thesis).
    """
    if not checks:
        return ""
    head = ["quantity", "ours"] + (["thesis"] if thesis else []) + ["unit"] + (["difference"] if thesis else []) \
        + ["status", "reason"]
    rows = ["<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for c in checks:
        st = c.get("status", "info")
        th = f"<td class=num>{html.escape(_fmt(c.get('thesis')))}</td>" if thesis else ""
        diff = f"<td class=num>{html.escape(_diff(c.get('ours'), c.get('thesis')))}</td>" if thesis else ""
        rows.append("<tr>" + f"<td>{html.escape(str(c.get('name', '')))}</td>"
                    f"<td class=num>{html.escape(_fmt(c.get('ours')))}</td>{th}"
                    f"<td>{html.escape(str(c.get('unit', '')))}</td>{diff}"
                    f"<td class='{html.escape(st)}'>{html.escape(st)}</td>"
                    f"<td>{html.escape(str(c.get('reason', '')))}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def summary_html(summary: dict, figure_links: list) -> str:
    """The answer first: verdict, each failed criterion (value, limit), the key identified values and
    links to the figures.

    Parameters
    ----------
    summary : dict
        :func:`aliv3_ident.report.summary.summarise` of the run.
    figure_links : list of (anchor, caption)
        The report's figures, in page order.
    """
    from aliv3_ident.report.summary import fmt_entry, fmt_failed

    v = summary.get("verdict")
    parts = ["<section id=summary><h2>Summary</h2>",
             f"<p>Verdict: <span class='verdict {html.escape(v or 'NONE')}'>{html.escape(v or 'no verdict')}</span> "
             + html.escape(summary.get("verdict_summary") or (
                 f"validate skipped: {summary['skipped']['validate']}" if "validate" in summary.get("skipped", {})
                 else "")) + "</p>"]
    if summary.get("failed"):
        parts.append("<p class=warning>Failed criteria:</p><ul class=failed>" + "".join(
            f"<li>{html.escape(fmt_failed(f))}</li>" for f in summary["failed"]) + "</ul>")
    ident = summary.get("identified") or []
    if ident:
        parts.append("<h3>Key identified values</h3><table class=key_values><tr><th>key</th><th>value ± stderr "
                     "(or 95 % interval), unit</th></tr>" + "".join(
                         f"<tr><td>{html.escape(e['key'])}</td><td class=num>{html.escape(fmt_entry(e))}</td></tr>"
                         for e in ident) + "</table>")
        more = summary.get("n_identified", 0) - len(ident)
        if more > 0:
            parts.append(f"<p class=small>{more} more identified values in <a href='#params'>the parameter "
                         "table</a>.</p>")
    else:
        parts.append("<p class=warning>Nothing was identified: every identification stage was skipped or found "
                     "no data (see the skipped stages below).</p>")
    if figure_links:
        parts.append("<h3>Figures</h3><ul class=figlinks>" + "".join(
            f"<li><a href='#{html.escape(a)}'>{html.escape(c)}</a></li>" for a, c in figure_links) + "</ul>")
    parts.append("</section>")
    return "".join(parts)


def exports_html(res: dict) -> str:
    """The export files written (named after the campaign).

    Parameters
    ----------
    res : dict
        The export stage's results (``exports``).
    """
    files = (res.get("exports") or {}).get("files") or []
    skipped = (res.get("exports") or {}).get("skipped_formats") or []
    if not files and not skipped:
        return ""
    return ("<h3>Files written</h3><ul class=exports>" + "".join(f"<li>{html.escape(str(f))}</li>" for f in files)
            + "</ul>" + (f"<p class=small>Formats not written (see the warnings): {html.escape(', '.join(skipped))}"
                         "</p>" if skipped else ""))


def _flat_quantities(p: dict, prefix=""):
    for k, v in p.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and "value" in v and "unit" in v:
            yield key, v
        elif isinstance(v, dict):
            yield from _flat_quantities(v, key + ".")


def params_table(params: dict) -> str:
    """HTML table of every quantity leaf of params.yaml with unit, uncertainty, provenance and flags.

    Parameters
    ----------
    params : dict
        The parsed params.yaml.
    """
    rows = ["<tr><th>key</th><th>value</th><th>unit</th><th>stderr / ci95</th><th>from</th><th>flags</th></tr>"]
    for key, q in _flat_quantities(params):
        unc = _fmt(q.get("stderr")) if "stderr" in q else (_fmt(q.get("ci95")) if "ci95" in q else "")
        flags = " ".join(f for f in ("assumed", "derived", "synthetic") if q.get(f))
        src = q.get("stage") and f"stage {q['stage']}" or q.get("source", "")
        rows.append(f"<tr><td>{html.escape(key)}</td><td class=num>{html.escape(_fmt(q['value']))}</td>"
                    f"<td>{html.escape(q.get('unit', ''))}</td><td class=num>{html.escape(unc)}</td>"
                    f"<td>{html.escape(str(src))}</td><td class=warning>{html.escape(flags)}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def _passcell(ok) -> str:
    if ok is None:
        return "<td class=info>not evaluated</td>"
    return "<td class=matches>pass</td>" if ok else "<td class=warning>FAIL</td>"


def validation_html(res: dict) -> str:
    """The verdict's criteria grouped: value, limit, pass/fail and the one-sentence why of each.

    Parameters
    ----------
    res : dict
        The validate stage's results (``criteria``, ``groups``, ``failed``, ``not_evaluated``).
    """
    crit = res.get("criteria") or {}
    if not crit:
        return ""
    groups = res.get("groups") or {}
    order = list(groups) + sorted({str(c.get("group") or "other") for c in crit.values()} - set(groups))
    parts = ["<h3>Criteria of the verdict</h3>"]
    failed, not_eval = res.get("failed") or [], res.get("not_evaluated") or []
    if failed:
        parts.append("<p class=warning>Failed: " + html.escape(", ".join(map(str, failed))) + "</p>")
    if not_eval:
        parts.append("<p class=info>Not evaluated: " + html.escape(", ".join(map(str, not_eval))) + "</p>")
    for g in order:
        rows = [(n, c) for n, c in crit.items() if str(c.get("group") or "other") == g]
        if not rows:
            continue
        parts.append(f"<h3 class=vgroup>{html.escape(g)}</h3>")
        if groups.get(g):
            parts.append(f"<p class=small>{html.escape(str(groups[g]))}</p>")
        parts.append("<table class=criteria><tr><th>criterion</th><th>group</th><th>value</th><th>limit</th>"
                     "<th>result</th><th>why</th></tr>" + "".join(
                         f"<tr><td>{html.escape(str(n))}</td><td>{html.escape(g)}</td>"
                         f"<td class=num>{html.escape(_fmt(c.get('value')))}</td>"
                         f"<td class=num>{html.escape(_fmt(c.get('limit')))}</td>{_passcell(c.get('pass'))}"
                         f"<td>{html.escape(str(c.get('why', '')))}</td></tr>" for n, c in rows) + "</table>")
    return "".join(parts)


def montecarlo_html(res: dict) -> str:
    """Per-controller success rates with their Wilson 95 % intervals and the sensitivity ranking,
    when the Monte Carlo stage produced them.

    Parameters
    ----------
    res : dict
        The montecarlo stage's results (``montecarlo``).
    """
    mc = res.get("montecarlo") or {}
    parts = []
    ctl = mc.get("controllers")
    if isinstance(ctl, dict) and ctl:
        parts.append("<h3>Success rate per controller</h3><table class=mc_controllers><tr><th>controller</th>"
                     "<th>vehicles</th><th>successes</th><th>success rate</th><th>Wilson 95 % interval</th></tr>")
        for name, c in ctl.items():
            c = c or {}
            parts.append(f"<tr><td>{html.escape(str(name))}</td><td class=num>{html.escape(_fmt(c.get('n')))}</td>"
                         f"<td class=num>{html.escape(_fmt(c.get('n_success')))}</td>"
                         f"<td class=num>{html.escape(_fmt(c.get('success_rate')))}</td>"
                         f"<td class=num>{html.escape(_fmt(c.get('ci95')))}</td></tr>")
        parts.append("</table>")
    parts.append(_uncertainty_table(mc.get("uncertainty")))
    sens = mc.get("sensitivity")
    if isinstance(sens, dict) and sens:
        parts.append("<h3>Sensitivity ranking</h3>")
        for name, rank in sens.items():
            if not isinstance(rank, list) or not rank:
                continue
            parts.append(f"<p class=small>{html.escape(str(name))}</p><table class=mc_sensitivity><tr><th>rank</th>"
                         "<th>parameter</th><th>score</th><th>direction</th><th>bench test</th></tr>" + "".join(
                             f"<tr><td class=num>{i}</td><td>{html.escape(str(e.get('parameter', '')))}</td>"
                             f"<td class=num>{html.escape(_fmt(e.get('score')))}</td>"
                             f"<td>{html.escape(_fmt(e.get('direction')))}</td>"
                             f"<td>{html.escape(_fmt(e.get('bench_test')))}</td></tr>"
                             for i, e in enumerate(rank, 1) if isinstance(e, dict)) + "</table>")
    return "".join(parts)


def _uncertainty_table(unc) -> str:
    """The drawn quantities of the Monte Carlo (``montecarlo.uncertainty``): distribution, parameters, source."""
    if not isinstance(unc, dict) or not unc:
        return ""
    def par(v):
        if isinstance(v, dict):
            return ", ".join(f"{k} {par(x)}" for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(par(x) for x in v) + "]"
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    rows = [(k, e) for k, e in unc.items() if k != "not_drawn" and isinstance(e, dict)]
    out = ("<h3>Drawn uncertainty</h3><table class=mc_uncertainty><tr><th>name</th><th>kind</th><th>quantity</th>"
           "<th>distribution</th><th>parameters</th><th>source</th><th>basis</th></tr>" + "".join(
               f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(e.get('kind', '')))}</td>"
               f"<td>{html.escape(str(e.get('quantity', '')))}</td><td>{html.escape(str(e.get('distribution', '')))}</td>"
               f"<td class=small>{html.escape(par(e.get('parameters')))}</td><td>{html.escape(str(e.get('source', '')))}</td>"
               f"<td class=small>{html.escape(str(e.get('basis', '')))}</td></tr>" for k, e in rows) + "</table>")
    skipped = unc.get("not_drawn") or {}
    if skipped:
        out += "<p class=small>Not drawn: " + "; ".join(
            f"{html.escape(str(k))} ({html.escape(str(v))})" for k, v in skipped.items()) + "</p>"
    return out


def holdout_html(res: dict) -> str:
    """Prediction error on held-out data next to the fit error, per criterion.

    Parameters
    ----------
    res : dict
        The holdout stage's results (``holdout.criteria``).
    """
    crit = (res.get("holdout") or {}).get("criteria") or {}
    if not crit:
        return ""
    return ("<h3>Prediction error vs fit error</h3><table class=holdout><tr><th>criterion</th>"
            "<th>prediction error (held out)</th><th>fit error</th><th>limit</th><th>resolution limit</th>"
            "<th>unit</th><th>result</th><th>why</th></tr>" + "".join(
                f"<tr><td>{html.escape(str(n))}</td><td class=num>{html.escape(_fmt(c.get('value')))}</td>"
                f"<td class=num>{html.escape(_fmt(c.get('fit_error')))}</td>"
                f"<td class=num>{html.escape(_fmt(c.get('limit')))}</td>"
                f"<td class=num>{html.escape(_fmt(c.get('resolution_limit')))}</td>"
                f"<td>{html.escape(str(c.get('unit', '')))}</td>{_passcell(c.get('pass'))}"
                f"<td>{html.escape(str(c.get('why', '')))}</td></tr>" for n, c in crit.items()) + "</table>")


def tilt_html(res: dict) -> str:
    """Rank comparison (rotor speeds only vs tilt + GPS), the levelled trims against the thesis's
    closed forms, and the tilt scenarios against their limits.

    Parameters
    ----------
    res : dict
        The tilt stage's results (``tilt``).
    """
    t = res.get("tilt") or {}
    if not t:
        return ""
    rows = [("controllability rank", t.get("rotor_only_controllability_rank"), t.get("controllability_rank")),
            ("observability rank", t.get("rotor_only_observability_rank"), t.get("observability_rank"))]
    parts = ["<h3>Ranks: rotor speeds only (thesis) vs tilting rotors with GPS</h3><table class=tilt_ranks>"
             "<tr><th></th><th>rotor speeds, no GPS</th><th>tilt + GPS</th></tr>" + "".join(
                 f"<tr><td>{n}</td><td class=num>{html.escape(_fmt(a))}</td><td class=num>{html.escape(_fmt(b))}"
                 "</td></tr>" for n, a, b in rows) + "</table>"]
    trim = t.get("trim") or []
    if trim:
        parts.append("<h3>Levelled trims: numerical trim of the full model vs the thesis's closed forms</h3>"
                     "<table class=tilt_trim><tr><th>motion</th><th>quantity</th><th>ours</th><th>thesis</th>"
                     "<th>unit</th><th>eq.</th><th>status</th><th>note</th></tr>" + "".join(
                         f"<tr><td>{html.escape(str(r.get('motion', '')))}</td>"
                         f"<td>{html.escape(str(r.get('quantity', '')))}</td>"
                         f"<td class=num>{html.escape(_fmt(r.get('ours')))}</td>"
                         f"<td class=num>{html.escape(_fmt(r.get('thesis')))}</td>"
                         f"<td>{html.escape(str(r.get('unit', '')))}</td><td>{html.escape(str(r.get('equation', '')))}"
                         f"</td><td>{html.escape(str(r.get('status', '')))}</td>"
                         f"<td class=small>{html.escape(str(r.get('note', '')))}</td></tr>" for r in trim) + "</table>")
    sc = t.get("scenarios") or {}
    if sc:
        parts.append("<h3>Tilt scenarios</h3><table class=tilt_scenarios><tr><th>scenario</th><th>metric</th>"
                     "<th>value</th><th>limit</th><th>result</th></tr>")
        for name, m in sc.items():
            lim = (m or {}).get("limits") or {}
            for k, v in lim.items():
                parts.append(f"<tr><td>{html.escape(name)}</td><td>{html.escape(k)}</td>"
                             f"<td class=num>{html.escape(_fmt(m.get(k)))}</td><td class=num>&lt; {html.escape(_fmt(v))}"
                             f"</td>{_passcell(m.get('pass'))}</tr>")
        parts.append("</table>")
    return "".join(parts)


_EXTRA = {"validate": validation_html, "montecarlo": montecarlo_html, "holdout": holdout_html, "tilt": tilt_html,
          "export": exports_html}


def _assumptions_html(stages: dict, params: dict | None) -> str:
    """Assumed, derived and synthetic values, the stages' warnings and the skipped stages (one line each)."""
    assumed = [(k, q) for k, q in _flat_quantities(params or {}) if q.get("assumed") or q.get("synthetic")]
    derived = [(k, q) for k, q in _flat_quantities(params or {}) if q.get("derived")]
    warn = [(n, w) for n, r in stages.items() for w in (r.get("warnings") or [])]
    skipped = [(n, r.get("skipped")) for n, r in stages.items() if r.get("skipped")]
    parts = ["<section id=assumptions><h2>Assumptions, synthetic inputs and warnings</h2>"]
    only_assumed = [(k, q) for k, q in assumed if q.get("assumed")]
    synthetic = [k for k, q in assumed if q.get("synthetic") and not q.get("assumed")]
    if only_assumed:
        parts.append("<ul>" + "".join(
            f"<li><b>{html.escape(k)}</b> = {html.escape(_fmt(q['value']))} {html.escape(q.get('unit', ''))}: "
            f"ASSUMED — {html.escape(q.get('note', '') or q.get('source', ''))}</li>" for k, q in only_assumed) + "</ul>")
    if derived:
        parts.append("<p>Chosen so that a printed thesis number comes out (not measured):</p><ul>" + "".join(
            f"<li><b>{html.escape(k)}</b> = {html.escape(_fmt(q['value']))} {html.escape(q.get('unit', ''))}: "
            f"DERIVED — {html.escape(q.get('note', '') or q.get('source', ''))}</li>" for k, q in derived) + "</ul>")
    if synthetic:
        groups: dict = {}
        for k in synthetic:
            g = ".".join(k.split(".")[:2])
            groups[g] = groups.get(g, 0) + 1
        parts.append("<p><b>SYNTHETIC</b> — " + str(len(synthetic)) + " values come from synthetic logs (made by a "
                     "seeded generator from the thesis's printed tables, not measured): " + ", ".join(
                         f"{html.escape(g)}.* ({n})" for g, n in groups.items()) + ". The parameter table below "
                     "flags each one.</p>")
    if warn:
        parts.append("<h3>Warnings from the stages</h3><ul class=warn>" + "".join(
            f"<li>[{html.escape(n)}] {html.escape(w)}</li>" for n, w in warn) + "</ul>")
    if skipped:
        parts.append("<h3>Skipped stages</h3><ul>" + "".join(
            f"<li class=skipped>{html.escape(n)}: {html.escape(str(s))}</li>" for n, s in skipped) + "</ul>")
    return "".join(parts) + "</section>"


def _fig_id(fname: str) -> str:
    return "fig-" + re.sub(r"[^A-Za-z0-9_-]", "_", fname[:-4] if fname.endswith(".png") else fname)


def _stage_sections(stages: dict, figures: dict, thesis: bool) -> tuple[list, list, list]:
    """(HTML of each section that has a stage which ran, its (anchor, title) for the contents, the
    figures' (anchor, caption))."""
    parts, toc, figlinks = [], [], []
    for num, title, names in SECTIONS:
        present = [n for n in names if n in stages and not stages[n].get("skipped")]
        if not present:
            continue                          # listed under "Skipped stages", no empty section
        anchor = f"s{num}"
        toc.append((anchor, f"{num} {title}"))
        parts.append(f"<section id='{html.escape(anchor)}'><h2>{html.escape(num)} {html.escape(title)}</h2>")
        for n in present:
            r = stages[n]
            figs = sorted(figures.get(n, []), key=lambda f: _natural(f[0]))
            if figs:
                figlinks += [(_fig_id(f), _caption(f)) for f, _ in figs]
                parts.append("<div class=figs>" + "".join(
                    f"<figure id='{_fig_id(fname)}' style='flex-basis:{_display_width(png)}px'>{_img(png, fname)}"
                    f"<figcaption>{html.escape(_caption(fname))}</figcaption></figure>"
                    for fname, png in figs) + "</div>")
            if n in _EXTRA:
                parts.append(_EXTRA[n](r.get("results") or {}))
            if r.get("checks"):
                head = f"{n}: ours vs the thesis" if thesis else f"{n}: checks"
                parts.append(f"<h3>{html.escape(head)}</h3>" + checks_table(r["checks"], thesis))
        parts.append("</section>")
    return parts, toc, figlinks


def build_report(campaign: str, stages: dict, figures: dict, manifest: dict, params: dict | None,
                 verdict: str | None, compare_thesis: bool = True) -> str:
    """The HTML text of report.html: the answer first (summary box), contents, then a section per
    group of stages that ran.

    Parameters
    ----------
    campaign : str
        Campaign name.
    stages : dict
        Stage name -> its result.json dict.
    figures : dict
        Stage name -> ``[(file name, PNG bytes)]``.
    manifest : dict
        The run manifest (inputs and their sha256).
    params : dict or None
        The parsed params.yaml.
    verdict : str or None
        The validate stage's verdict (None: no verdict).
    compare_thesis : bool, optional
        bench.yaml's top-level ``compare_thesis``: without it the checks show no thesis column.
    """
    from aliv3_ident.report.summary import summarise

    v = verdict or "NONE"
    inputs = manifest.get("ingest", {})
    hashes = "".join(f"<tr><td>{html.escape(n)}</td><td>{html.escape(Path(m.get('raw', '')).name)}</td>"
                     f"<td>{html.escape(m.get('kind', ''))}</td><td class=num>{m.get('rows', '')}</td>"
                     f"<td class=small>{html.escape(m.get('sha256', ''))}</td></tr>" for n, m in sorted(inputs.items()))
    parts = [f"<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>aliv3-ident report — "
             f"{html.escape(campaign)}</title><style>{CSS}</style></head><body>",
             f"<header><h1>aliv3-ident report: {html.escape(campaign)} <span class='verdict {v}' id=verdict>"
             f"{html.escape(verdict or 'no verdict')}</span></h1>"
             f"<div class=meta>package version {html.escape(__version__)} · code "
             f"{html.escape(str(manifest.get('code_hash', ''))[:12])} · campaign folder "
             f"{html.escape(str(manifest.get('campaign_dir', '')))}</div></header><main>"]
    sections, toc, figlinks = _stage_sections(stages, figures, compare_thesis)
    summary = summarise(params or {}, stages, campaign)
    parts.append(summary_html(summary, figlinks))
    toc = [("assumptions", "Assumptions, synthetic inputs and warnings")] + toc
    if params:
        toc.append(("params", "The identified model (params.yaml)"))
    toc.append(("inputs", "Inputs"))
    parts.append("<nav id=toc><h2>Contents</h2><ol>" + "".join(
        f"<li><a href='#{html.escape(a)}'>{html.escape(t)}</a></li>" for a, t in toc) + "</ol></nav>")
    parts.append(_assumptions_html(stages, params))
    parts += sections
    if params:
        parts.append("<section id=params><h2>The identified model (params.yaml)</h2>" + params_table(params) + "</section>")
    parts.append(f"<section id=inputs><h2>Inputs</h2><table><tr><th>log</th><th>file</th><th>kind</th><th>rows</th>"
                 f"<th>sha256</th></tr>{hashes}</table></section>")
    parts.append("</main><script>window.addEventListener('load',function(){var b=0;"
                 "document.querySelectorAll('img').forEach(function(i){if(!i.complete||i.naturalWidth==0)b++;});"
                 "document.body.setAttribute('data-images',document.images.length);"
                 "document.body.setAttribute('data-broken',b);});</script></body></html>")
    return "".join(parts)


def report_stage(inp):
    """Stage: every upstream stage's result and figures (handed in by the runner) -> report.html.

    Parameters
    ----------
    inp : StageInput
        The runner's input (``upstream``, ``figures``, ``manifest``, ``params``).
    """
    from aliv3_ident.core.results import StageResult, _jsonable

    stages, figures = {}, {}
    for name, r in inp.upstream.items():
        d = {"stage": name, "params": r.params, "results": _jsonable(r.results),
             "checks": [c.to_dict() for c in r.checks], "warnings": r.warnings, "skipped": r.skipped,
             "tables": list(r.tables)}
        figs = sorted(f for f in inp.figures if Path(f).name.startswith(f"{name}_"))
        d["figures"] = figs
        stages[name] = d
        figures[name] = [(Path(f).name, inp.figures[f]) for f in figs]
    verdict = (stages.get("validate", {}).get("results") or {}).get("verdict")
    thesis = bool((inp.bench or {}).get("compare_thesis", False))
    text = build_report(inp.campaign, stages, figures, inp.manifest, inp.params, verdict, compare_thesis=thesis)
    return StageResult(files={"report.html": text}, results={"report": {"path": "report.html", "bytes": len(text)}})
