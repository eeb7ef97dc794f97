"""The report: self-contained HTML, checked in a real headless Chromium (screenshot + DOM)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-quic", "--hide-scrollbars"]


@pytest.fixture(scope="module")
def report(default_outputs):
    """report.html of the session's one full run of the default campaign."""
    return default_outputs / "report.html"


def test_report_is_self_contained(report):
    text = report.read_text()
    assert text.startswith("<!DOCTYPE html>")
    # no external resources: every src/href is inline data or an in-page anchor
    for m in re.finditer(r'(?:src|href)\s*=\s*["\']?([^"\' >]+)', text):
        assert m.group(1).startswith(("data:", "#")), m.group(1)
    assert "http://" not in text.replace("http://www.w3.org", "") and "https://" not in text
    assert "0.0367" in text                      # Table 3.1 Ixx beside the thesis value
    assert "Assumptions" in text and "ASSUMED" in text   # the motor time constant is flagged


def _chromium(args, tmp_path, timeout=120):
    prof = tmp_path / "profile"
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={prof}", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_report_renders_in_chromium(report, tmp_path):
    from PIL import Image
    import numpy as np

    shot = tmp_path / "shot.png"
    r = _chromium([f"--screenshot={shot}", "--window-size=1280,2400", "--virtual-time-budget=5000",
                   report.as_uri()], tmp_path)
    assert shot.exists(), r.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert img.shape[0] >= 1000 and img.std() > 10        # not blank: text, tables and plots drawn
    assert (img < 128).mean() > 0.01                       # some dark ink on the page
    dom = _chromium(["--dump-dom", "--virtual-time-budget=5000", report.as_uri()], tmp_path).stdout
    n_img = int(re.search(r'data-images="(\d+)"', dom).group(1))
    broken = int(re.search(r'data-broken="(\d+)"', dom).group(1))
    assert n_img >= 1 and broken == 0
    body = re.sub(r"<[^>]+>", " ", dom)
    for number in ("0.0367", "0.0262", "0.0504"):
        assert number in body
    shutil.copy(shot, report.parent / "report_screenshot.png")


def test_every_thesis_figure_with_data_is_in_the_report(report):
    text = report.read_text()
    figures = ["3.7", "3.8", "3.9", "3.11", "3.12", "3.13", "3.14", "3.15", "3.16", "3.17",
               "4.1", "4.4", "4.5", "4.7", "4.8", "4.9", "4.10", "4.11", "4.12", "4.13", "4.15", "4.16"]
    missing = [f for f in figures if f"<figcaption>Figure {f} —" not in text]
    assert not missing
    for sensor in ("accelerometer", "gyroscope", "magnetometer", "barometer"):
        assert f"Welch PSD — {sensor}" in text and f"Allan deviation — {sensor}" in text
    assert "Monte Carlo — distributions" in text
    assert "0.5272" in text                    # motor 1's RPM/V slope beside the thesis value


def test_report_has_the_tilt_section(report):
    """Ranks 10 -> 12 and observability 8 -> 12, the trim table against the thesis's closed forms,
    the three scenarios with their limits and figures."""
    text = report.read_text(encoding="utf-8")
    i = text.index("<section id='sT'>")            # the section, not its line in the contents
    sec = text[i:text.index("</section>", i)]
    ranks = sec[sec.index("tilt_ranks"):sec.index("</table>", sec.index("tilt_ranks"))]
    assert "<td class=num>10</td><td class=num>12</td>" in ranks
    assert "<td class=num>8</td><td class=num>12</td>" in ranks
    assert "tilt_trim" in sec and "2.17" in sec and "2.44" in sec
    for name in ("yaw_step", "forward", "position_hold"):
        assert f"<td>{name}</td>" in sec
    assert sec.count("<img") >= 3


# ---- build_report on hand-made stage records (no run needed) ----------------------------------------

def _stand_only_stages():
    skipped = {n: {"skipped": f"no data for {n}", "checks": [], "warnings": []}
               for n in ("inertia", "hover", "sensors", "noise", "linearize", "control", "scenarios", "realistic",
                         "montecarlo", "tilt", "validate")}
    ran = {"motors": {"results": {}, "checks": [{"name": "slope", "ours": 0.40, "thesis": None, "unit": "rad/s",
                                                 "status": "info", "reason": "no printed value"}], "warnings": []},
           "propellers": {"results": {}, "checks": [], "warnings": ["C_T outside 0.002..0.03"]},
           "export": {"results": {"exports": {"files": ["exports/my_stand.json", "exports/my_stand_params.m"]}},
                      "checks": [], "warnings": []}}
    return {**ran, **skipped}


PNG = b"\x89PNG\r\n\x1a\n" + bytes(8) + (640).to_bytes(4, "big") + bytes(20)
PARAMS = {"campaign": "my_stand", "propeller": {"C_T": {"value": 0.0418, "unit": "1", "stderr": 0.0005,
                                                        "stage": "propellers"}}}


def test_stand_only_report_has_no_empty_sections_and_starts_with_the_answer():
    from aliv3_ident.report.html import build_report

    text = build_report("my_stand", _stand_only_stages(), {"propellers": [("propellers_stand_ct_cp.png", PNG)]}, {},
                        PARAMS, None, compare_thesis=False)
    assert "Skipped —" not in text
    assert re.findall(r"<section id='(s[^']+)'>", text) == ["s3.2", "sX"]   # motors+propellers, exports
    i_summary, i_toc = text.index("<section id=summary>"), text.index("<nav id=toc>")
    assert i_summary < i_toc < text.index("<section id='s")
    box = text[i_summary:i_toc]
    assert "propeller.C_T" in box and "0.0418 ± 0.0005" in box and "no verdict" in box
    for anchor in re.findall(r"href='#([^']+)'", text):
        assert f"id='{anchor}'" in text or f"id={anchor}>" in text, anchor
    assert "<th>thesis</th>" not in text and "ours vs the thesis" not in text
    assert "exports/my_stand.json" in text and "exports/my_stand_params.m" in text
    assert "inertia: no data for inertia" in text     # the skipped stages, listed once


def test_thesis_column_only_when_comparing_with_the_thesis():
    from aliv3_ident.report.html import build_report

    stages = _stand_only_stages()
    assert "<th>thesis</th>" in build_report("c", stages, {}, {}, PARAMS, None, compare_thesis=True)
    assert "<th>thesis</th>" not in build_report("c", stages, {}, {}, PARAMS, None, compare_thesis=False)


def test_summary_box_names_each_failed_criterion():
    from aliv3_ident.report.html import build_report

    stages = _stand_only_stages()
    stages["validate"] = {"results": {"verdict": "FAIL", "failed": ["thrust_to_weight"], "criteria": {
        "thrust_to_weight": {"value": 0.734, "limit": 1.3, "pass": False, "group": "feasibility", "unit": "1"}}},
        "checks": [], "warnings": []}
    text = build_report("c", stages, {}, {}, PARAMS, "FAIL")
    box = text[text.index("<section id=summary>"):text.index("<nav id=toc>")]
    assert "verdict FAIL" in box and "thrust_to_weight: 0.734 (limit 1.3)" in box
