"""Honest numbers: identified values come from the measurements, a check's "thesis" field holds only a
number the thesis prints, values chosen to reproduce a printed number are flagged derived, assumptions
are flagged assumed, and the report lists both.

Expected values are the thesis's printed numbers or computed here from the method's formula (thesis
3.1.2) on the raw readings of Table A.1 — never numbers produced by the code under test.
"""

from __future__ import annotations

import json
import math

import pytest
import yaml

# Every number a check of the identification stages may show in its "thesis" field, with where the
# thesis prints it.  A check citing anything else (a computed reference, a value of the code) fails.
PRINTED = {
    # 3.1 / Appendix A.1
    0.0367: "Table 3.1 Ixx", 0.0262: "Table 3.1 Iyy", 0.0504: "Table 3.1 Izz",
    0.0841: "Table A.1 I structure", 0.1208: "Table A.1 I x", 0.1103: "Table A.1 I y", 0.1345: "Table A.1 I z",
    0.5502: "Table A.1 gamma prism", 0.1217: "Table A.1 gamma structure", 0.1328: "Table A.1 gamma x",
    0.1131: "Table A.1 gamma y", 0.0883: "Table A.1 gamma z", 3.86: "Table A.1 T structure",
    # 3.2.3-3.2.7
    2.7: "3.2.3 spread around the operating point", 200.0: "3.2.4 'the first 200 seconds'",
    1.74: "3.2.4 ii RPM/V spread", 1.0: "3.2.4 ii max error / 3.2.5 'under 1%'", 0.47: "3.2.4 ii mean error",
    1.19: "3.2.6 BEC max", 0.82: "3.2.6 BEC mean", 4.5: "3.2.5 'never up to 4,5%'",
    0.5272: "3.2.5 motor 1 slope", -364.17: "3.2.5 motor 1 intercept", 0.9987: "3.2.5 motor 1 R^2",
    0.5003: "3.2.5 motor 2 slope", -331.63: "3.2.5 motor 2 intercept", 0.9976: "3.2.5 motor 2 R^2",
    0.5180: "3.2.5 motor 3 slope", -341.19: "3.2.5 motor 3 intercept", 0.9932: "3.2.5 motor 3 R^2",
    0.5250: "3.2.5 motor 4 slope", -360.84: "3.2.5 motor 4 intercept", 0.9986: "3.2.5 motor 4 R^2",
    3134.0: "eq. 3.7", 15.95: "eq. 3.8", 14.5: "3.2.7 'from minute 14.5'", 18.805: "3.2.7 Fernandes' 18,805 A",
    # 3.2.8, Table 3.5, Table A.5
    0.0143: "Table 3.5", 0.0141: "Table 3.5", 0.0135: "Table 3.5", 0.0140: "Table 3.5 / 3.2.8 C_T",
    0.0033: "Table 3.5 / 3.2.8 C_P", 0.0035: "Table 3.5", 0.0032: "Table 3.5", 1.4e-05: "3.2.8 K_T",
    4.2e-07: "3.2.8 K_Q", 0.0148: "Table A.5 motor 3 1650 us C_T",
    # 3.3 sensors, Tables 3.6-3.15
    0.02395: "eq. 3.9", 0.4028: "eqs. 3.10-3.11", 0.4: "Table 3.10 noise (m)",
    2.1653e-06: "Table 3.11", 8.6612e-06: "Table 3.11", 3.3103e-06: "Table 3.11", 2.7038e-06: "Table 3.11",
    1.0384e-05: "Table 3.11", 0.0212: "Table 3.11", 0.013: "Table 3.11", 0.0186: "Table 3.11",
    0.0032: "Table 3.12 / 3.15", 0.00125: "Table 3.12", 3.1921e-04: "Table 3.12", 6.6720e-04: "Table 3.12",
    5.5948e-04: "Table 3.12", 0.2024: "Table 3.12", 0.0799: "Table 3.12", 0.1009: "Table 3.12",
    0.0023: "Table 3.13", 0.05: "Table 3.13", 0.5: "Table 3.14", 0.1663: "Table 3.14", 0.4269: "Table 3.14",
    0.0012: "Table 3.15", 0.003: "Table 3.15",
}
# Checks of stages owned elsewhere whose "thesis" field is not a printed number (reported, not fixed
# here).  The test fails when a new one appears; remove an entry once its stage is fixed.
KNOWN_NOT_PRINTED = {
    ("propellers", "3.2.8 R_e = r C_P / C_T (thesis values)"): "computed from the printed C_P, C_T and r",
    ("propellers", "Table A.5 other coefficients agree with the raw columns within rounding"): "a count, 0",
    ("propellers", "3.2.8 unit of K_T and K_Q"): "unit text, not a number",
}
KNOWN_PREFIX = {("noise", "quantization "): "0.58 LSB: the program's identifiability setting, not printed"}


def _printed(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and any(
        math.isclose(float(v), p, rel_tol=1e-9, abs_tol=1e-15) for p in PRINTED)


@pytest.fixture(scope="module")
def run(default_outputs):
    out = default_outputs
    identify = {"inertia", "motors", "propellers", "hover", "holdout", "sensors", "noise", "params"}
    stages = {p.parent.name: json.loads(p.read_text()) for p in (out / "stages").glob("*/result.json")
              if p.parent.name in identify}
    return {"stages": stages, "params": yaml.safe_load((out / "params.yaml").read_text())}


def _inertia_x(meas, i_prism=0.0051):
    """Thesis 3.1.2: k from the prism, I = k / (omega_d^2 + gamma^2), vehicle = total - rig."""
    def g(a0, a1, t):
        return math.log(a0 / a1) / t

    a0, a1, t = meas["prism"]
    k = i_prism * ((2 * math.pi / t) ** 2 + g(a0, a1, t) ** 2)

    def tot(m):
        return k / ((2 * math.pi / m[2]) ** 2 + g(*m) ** 2)

    return tot(meas["x"]) - tot(meas["structure"])


RAW = {"prism": (33.75, 20, 0.95), "structure": (40, 25, 3.86), "x": (33.75, 18.25, 4.63)}   # Table A.1


def test_changing_a_measured_period_changes_the_inertia(thesis_campaign, tmp_path, cli):
    csv = thesis_campaign / "inertia_oscillations.csv"
    text = csv.read_text()
    row = "x;33,75;18,25;0,739;3,89;4,63;0,1328;0,1208"
    assert row in text
    csv.write_text(text.replace(row, "x;33,75;18,25;0,739;3,89;8,93;0,1328;0,1208"))
    out = tmp_path / "out"
    code, _, err = cli("params", "--campaign", thesis_campaign, "--out", out)
    assert code == 0, err
    ixx = yaml.safe_load((out / "params.yaml").read_text())["vehicle"]["inertia"]["Ixx"]
    expect = _inertia_x({**RAW, "x": (33.75, 18.25, 8.93)})
    assert ixx["value"] == pytest.approx(expect, abs=1e-6)
    assert abs(ixx["value"] - 0.0367) > 0.01 and not ixx.get("derived")


def test_default_inertia_is_computed_from_the_readings(run):
    ixx = run["params"]["vehicle"]["inertia"]["Ixx"]
    assert ixx["value"] == pytest.approx(_inertia_x(RAW), abs=1e-6)
    assert ixx["value"] == pytest.approx(0.03651, abs=5e-6) and not ixx.get("derived")


def test_every_check_cites_only_printed_numbers(run):
    bad = []
    for stage, r in run["stages"].items():
        for c in r.get("checks", []):
            t = c.get("thesis")
            if t is None or _printed(t):
                continue
            if (stage, c["name"]) in KNOWN_NOT_PRINTED:
                continue
            if any(stage == s and c["name"].startswith(p) for s, p in KNOWN_PREFIX):
                continue
            bad.append((stage, c["name"], t))
    assert not bad, bad
    # a known entry that no longer exists is stale: the list must follow the code
    names = {(s, c["name"]) for s, r in run["stages"].items() for c in r.get("checks", [])}
    assert set(KNOWN_NOT_PRINTED) <= names


def test_table_values_are_never_shown_as_thesis_values(run):
    for c in run["stages"]["motors"]["checks"]:
        assert c["thesis"] not in (1.72, 0.92, 0.48, 1.22, 0.79), c["name"]


def test_matches_state_their_basis(run):
    """A 'matches' that is not a rounding to the printed digits states its basis in the reason."""
    for c in run["stages"]["inertia"]["checks"]:
        if c["name"].startswith(("Table 3.1", "A.1 I total")):
            assert "standard error" in c["reason"], c["name"]
    for c in run["stages"]["motors"]["checks"]:
        assert "+-50 %" not in c["name"]
        if "first regime" in c["name"]:
            assert c["status"] == "info"


def test_derived_and_assumed_flags(run):
    p = run["params"]
    arm = p["vehicle"]["arm_length"]
    assert arm["derived"] is True and "0.2998" in arm["note"]
    sens = p["sensors"]["accelerometer"]["sensitivity"]
    assert sens["derived"] is True and "0.02395" in sens["note"] and "0.33 V/g" in sens["note"]
    assert sens["value"] == pytest.approx(0.33 / 9.81, rel=1e-6)
    assert p["actuator"]["time_constant"]["assumed"] is True
    assert p["actuator"]["dead_zone"]["assumed"] is True
    rw = p["sensors"]["gyroscope"]["bias_random_walk"]
    assert rw["assumed"] is True and rw["value"] == pytest.approx(1e-4)


def test_default_gravity_is_flagged_assumed():
    from aliv3_ident.model.params import base_params

    p = base_params({"vehicle": {"mass": 1.0, "arm_length": 0.3}}, "c")
    assert p["environment"]["gravity"]["assumed"] is True


def test_report_lists_derived_and_assumed_leaves(run):
    from aliv3_ident.report.html import build_report

    text = build_report("c", run["stages"], {}, {}, run["params"], None)
    sec = text[text.index("<section id=assumptions>"):text.index("</section>", text.index("<section id=assumptions>"))]
    for key, flag in (("vehicle.arm_length", "DERIVED"), ("sensors.accelerometer.sensitivity", "DERIVED"),
                      ("actuator.time_constant", "ASSUMED"), ("actuator.dead_zone", "ASSUMED"),
                      ("sensors.gyroscope.bias_random_walk", "ASSUMED")):
        li = [x for x in sec.split("<li>") if x.startswith(f"<b>{key}</b>")]
        assert li and flag in li[0], key


def test_report_shows_criteria_montecarlo_and_holdout():
    from aliv3_ident.report.html import build_report

    stages = {
        "validate": {"results": {"verdict": "FAIL", "groups": {"feasibility": "Can the vehicle hover at all."},
                                 "criteria": {"hover_margin": {"value": 1.46, "limit": 1.3, "pass": True,
                                                               "group": "feasibility", "why": "Thrust exceeds weight."},
                                              "mc_lqr": {"value": 0.81, "limit": 0.9, "pass": False,
                                                         "group": "robustness", "why": "Wilson lower bound."}},
                                 "failed": ["mc_lqr"], "not_evaluated": []}, "checks": []},
        "montecarlo": {"results": {"montecarlo": {
            "controllers": {"thesis_lqr": {"n": 200, "n_success": 170, "success_rate": 0.85, "ci95": [0.79, 0.89]}},
            "sensitivity": {"thesis_lqr": [{"parameter": "K_T", "score": 0.42, "direction": "+",
                                            "bench_test": "thrust stand"}]}}}, "checks": []},
        "holdout": {"results": {"holdout": {"criteria": {"rpm_per_volt_loo": {
            "value": 0.0123, "fit_error": 0.0071, "limit": 0.0213, "resolution_limit": 0.002, "pass": True,
            "unit": "1", "why": "Leave-one-out."}}}}, "checks": []},
    }
    text = build_report("c", stages, {}, {}, None, "FAIL")
    for s in ("feasibility", "Can the vehicle hover at all.", "Thrust exceeds weight.", "Wilson lower bound.",
              "hover_margin", "1.46", "FAIL", "thesis_lqr", "0.85", "[0.79, 0.89]", "K_T", "thrust stand",
              "rpm_per_volt_loo", "0.0123", "0.0071", "0.0213"):
        assert s in text, s
    # without the optional blocks nothing is rendered and nothing breaks
    plain = build_report("c", {"montecarlo": {"results": {"montecarlo": {"n": 3}}, "checks": []}}, {}, {}, None, None)
    assert "Success rate per controller" not in plain and "Sensitivity ranking" not in plain
