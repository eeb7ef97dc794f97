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
# Checks of the identification stages whose "thesis" field is not a printed number (reported, not
# fixed).  The test fails when a new one appears; remove an entry once its stage is fixed.
KNOWN_NOT_PRINTED: dict = {}
KNOWN_PREFIX: dict = {}

# The simulator's stages (thesis chapter 4, Appendix C, the tilt-rotor of 5.2): every number their checks
# may show in the "thesis" field (lists are read element by element), with where the thesis prints it.
SIM_STAGES = ("linearize", "control", "scenarios", "realistic", "montecarlo", "tilt")
PRINTED_SIM = {
    # 4.1.2 ranks and the Kalman decomposition; 4.3.1 X_ref = [0, 0, 0, -1, 0, 0], X0 = [0,0,0,-1,0,2,0.2]
    10.0: "4.1.2 controllability rank / 4.3.1 'reduced over ten times'", 8.0: "4.1.2 observability rank",
    6.0: "4.1.2 'a dimension of 6'", -1.0: "4.3.1 X_ref Z", 0.0: "4.3.1 X0 / Table 4.1 imaginary parts",
    2.0: "4.3.1 X0 (7 entries)", 0.2: "4.3.1 X0",
    # Appendix C: the printed sizes (A 12 x 13, C 11 x 13)
    12.0: "Appendix C A rows", 13.0: "Appendix C A, C columns", 11.0: "Appendix C C rows",
    # Appendix C, 6-state B and D
    -0.00521: "App. C B6", -0.00494: "App. C B6", -0.00512: "App. C B6", -0.00518: "App. C B6",
    0.07685: "App. C B6", -0.08065: "App. C B6", 0.11344: "App. C B6", -0.11146: "App. C B6",
    0.00363: "App. C D6", -0.00357: "App. C D6", -0.00246: "App. C D6", 0.00258: "App. C D6",
    # Appendix C, 12-state B and D
    -0.0052: "App. C B12", -0.0049: "App. C B12", -0.0051: "App. C B12", 0.0769: "App. C B12",
    -0.0806: "App. C B12", 0.1134: "App. C B12", -0.1115: "App. C B12", 0.0059: "App. C B12",
    0.0056: "App. C B12", 0.0058: "App. C B12", -0.0059: "App. C B12",
    0.0036: "App. C D12", -0.0036: "App. C D12", -0.0025: "App. C D12", 0.0026: "App. C D12",
    # Table 4.1 (9.42 as printed; thesis erratum E19 reads it 0.942)
    -15.9: "Table 4.1", -11.1: "Table 4.1", -1.09: "Table 4.1", 9.42: "Table 4.1", -9.42: "Table 4.1",
    0.945: "Table 4.1", -0.945: "Table 4.1", -0.95: "Table 4.1", -0.55: "Table 4.1", 0.5: "Table 4.1",
    -0.5: "Table 4.1", 2.19e-17: "Table 4.1", 1.97e-10: "Table 4.1",
    # Tables 4.2, 4.3
    2.6: "Table 4.2", 3.04: "Table 4.2", 1.52: "Table 4.2", 1.54: "Table 4.2", 2.52: "Table 4.2",
    -15.8: "Table 4.3", -11.0: "Table 4.3", -0.8: "Table 4.3", -1.6: "Table 4.3", -1.59: "Table 4.3",
    # Table 4.4 ('(-)0.0014' read as -0.0014)
    0.0042: "Table 4.4", 0.0002: "Table 4.4", 0.0647: "Table 4.4", 0.0003: "Table 4.4", -0.0014: "Table 4.4",
    0.0029: "Table 4.4", 0.0041: "Table 4.4", 0.0536: "Table 4.4", 0.0043: "Table 4.4", 0.0122: "Table 4.4",
    # Table 4.5, 4.3.2 text, Table 4.6, eq. 4.27
    0.2983: "Table 4.5", 0.1781: "Table 4.5", 0.5386: "Table 4.5", 0.4006: "Table 4.5", -0.0917: "Table 4.5",
    0.133: "Table 4.5", 1.43: "4.3.2 max error phi", 1.25: "4.3.2 max error theta",
    3.5: "Table 4.6", 4.96: "Table 4.6", 6.88: "Table 4.6", 5.0: "Table 4.6",
    0.0212: "eq. 4.27", 0.013: "eq. 4.27", 0.2024: "eq. 4.27", 0.0799: "eq. 4.27",
}
# words the thesis prints where a check compares names (4.1.2: 'not controllable are psi and R', 'unobservable
# are X, Y, U and V')
PRINTED_SIM_TEXT = {"psi", "R", "X", "Y", "U", "V"}
# Checks of the simulator's stages whose "thesis" field is not printed (none; add with a reason, remove when fixed)
KNOWN_SIM: dict = {}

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
    csv.write_text(text.replace(row, "x;33,75;18,25;0,739;3,89;4,90;0,1328;0,1208"))   # Ixx < Iyy + Izz still
    out = tmp_path / "out"
    code, _, err = cli("params", "--campaign", thesis_campaign, "--out", out)
    assert code == 0, err
    ixx = yaml.safe_load((out / "params.yaml").read_text())["vehicle"]["inertia"]["Ixx"]
    expect = _inertia_x({**RAW, "x": (33.75, 18.25, 4.90)})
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


def _sim_printed(v) -> bool:
    if isinstance(v, list):
        return all(_sim_printed(x) for x in v)
    if isinstance(v, str):
        return v in PRINTED_SIM_TEXT
    return isinstance(v, (int, float)) and not isinstance(v, bool) and any(
        math.isclose(float(v), p, rel_tol=1e-9, abs_tol=1e-15) for p in PRINTED_SIM)


@pytest.fixture(scope="module")
def sim_run(default_outputs):
    stages = {p.parent.name: json.loads(p.read_text()) for p in (default_outputs / "stages").glob("*/result.json")
              if p.parent.name in SIM_STAGES}
    assert set(stages) == set(SIM_STAGES)
    return stages


def test_sim_checks_cite_only_printed_numbers(sim_run):
    bad = [(s, c["name"], c["thesis"]) for s, r in sim_run.items() for c in r.get("checks", [])
           if c.get("thesis") is not None and not _sim_printed(c["thesis"]) and (s, c["name"]) not in KNOWN_SIM]
    assert not bad, bad
    names = {(s, c["name"]) for s, r in sim_run.items() for c in r.get("checks", [])}
    assert set(KNOWN_SIM) <= names


def test_sim_matches_state_their_basis(sim_run):
    """No 'matches' by order of magnitude, factor 10 or an unexplained band."""
    for s, r in sim_run.items():
        for c in r.get("checks", []):
            if c["status"] != "matches":
                continue
            text = c["reason"].lower()
            assert "order of magnitude" not in text and "within a factor 10 only" not in text, (s, c["name"])
            assert not c["name"].startswith("Table 4.4"), c["name"]
    sc = {c["name"]: c for c in sim_run["scenarios"]["checks"]}
    for n, c in sc.items():
        if "stabilised at Z = -1 m" in n:
            assert "2 % settling band" in c["reason"], n
    for c in sim_run["tilt"]["checks"]:
        if c["name"].startswith("trim "):
            assert c["thesis"] is None and (c["status"] == "info" or "closed form" in c["reason"]), c["name"]
    for c in sim_run["realistic"]["checks"]:
        if c["status"] == "matches" and "noise realisations" in c["reason"]:
            assert "within mean +/- 2 sd" in c["reason"], c["name"]


def test_identify_checks_without_printed_numbers_say_so(run):
    pr = {c["name"]: c for c in run["stages"]["propellers"]["checks"]}
    r_e = pr["3.2.8 R_e = r C_P / C_T (thesis values)"]
    assert r_e["thesis"] is None and r_e["status"] == "info" and "prints no value" in r_e["reason"]
    unit = pr["3.2.8 unit of K_T and K_Q"]
    assert unit["thesis"] is None and "gr*s^2" in unit["reason"]
    a5 = pr["Table A.5 other coefficients agree with the raw columns within rounding"]
    assert a5["thesis"] is None and a5["status"] != "matches"
    q = [c for c in run["stages"]["noise"]["checks"] if c["name"].startswith("quantization ")]
    assert all(c["thesis"] is None and "not a thesis value" in c["reason"] for c in q)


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
