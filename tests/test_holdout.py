"""Stage holdout: feasibility and held-out prediction errors of the identified actuator model."""

from __future__ import annotations

import csv
import math
import shutil

import numpy as np
import pandas as pd
import pytest

from aliv3_ident.core.results import LogSpec, StageInput, StageResult
from aliv3_ident.identify.holdout import identify_holdout
from aliv3_ident.identify.holdout_points import loo_line, print_step
from aliv3_ident.ingest.campaign import load_campaign
from campaign_helpers import THESIS_CAMPAIGN

UPSTREAM = ("motors", "propellers", "hover")


def _stage_funcs():
    # the graph is the one authority on which function implements a stage
    from aliv3_ident.pipeline.graph import STAGES

    return {s.name: s for s in STAGES}


def run_campaign(root) -> tuple[StageInput, dict]:
    """The holdout StageInput of a campaign folder, with motors/propellers/hover run in process."""
    import matplotlib

    matplotlib.use("Agg")
    from aliv3_ident.ingest.readers import read_log
    from aliv3_ident.ingest.tables import validate

    c = load_campaign(root)
    defs = _stage_funcs()
    kinds = ("pwm_rpm", "time_rpm", "battery_vs_supply", "bec", "endurance", "pwm_rpm_per_volt", "thrust_stand",
             "propeller_catalogue")
    tables = {n: validate(read_log(l), l.kind) for n, l in c.logs.items() if l.kind in kinds}
    up = {}
    for name in UPSTREAM:
        sd = defs[name]
        logs = {n: l for n, l in c.logs.items() if l.kind in sd.kinds}
        inp = StageInput(tables={n: tables[n] for n in logs}, logs=logs, settings=c.settings(name),
                         bench=dict(c.bench), upstream={a: up[a] for a in sd.after})
        up[name] = StageResult.coerce(sd.func(inp))
        for f in up[name].figures.values():   # not needed here
            f.clear()
    hk = ("pwm_rpm", "time_rpm", "battery_vs_supply", "bec", "endurance", "pwm_rpm_per_volt", "thrust_stand")
    logs = {n: l for n, l in c.logs.items() if l.kind in hk}
    inp = StageInput(tables={n: tables[n] for n in logs}, logs=logs, settings=c.settings("holdout"),
                     bench=dict(c.bench), upstream=up)
    return inp, up


@pytest.fixture(scope="module")
def default_run():
    inp, up = run_campaign(THESIS_CAMPAIGN)
    return inp, up, identify_holdout(inp)


def crit(res):
    return res.results["holdout"]["criteria"]


def test_default_campaign_is_feasible(default_run):
    _, _, res = default_run
    c = crit(res)
    assert c["thrust_to_weight"]["pass"] is True
    assert c["thrust_to_weight"]["value"] == pytest.approx(2795 * 9.80665e-3 / (1.903 * 9.81), rel=1e-6)
    assert c["thrust_to_weight"]["value"] == pytest.approx(1.47, abs=0.005)
    assert c["hover_pwm_in_measured_range"]["pass"] is True
    assert c["hover_pwm_in_measured_range"]["value"] >= 0.2
    for name, cc in c.items():
        assert set(cc) >= {"value", "limit", "pass", "unit", "why"}, name
        assert cc["pass"] in (True, False, None) and cc["why"], name
    # held-out errors come with their fit errors; none is computed from a printed thesis number
    for name in ("rpm_per_volt_loo", "thrust_K_T", "electrical_power_K_Q"):
        assert c[name]["value"] is not None and c[name]["fit_error"] is not None, name
        assert c[name]["limit"] > 0
    assert c["speed_other_logs"]["logs"] == ["bec_on_off"]
    left = res.results["holdout"]["speed_other_logs_left_out"]
    assert set(left) == {"pwm_rpm", "time_rpm_motor3", "battery_vs_supply"}
    # endurance is counted: capacity 5000 mAh over the model's current at 1500 us vs the knee (14.3 min)
    e = c["endurance"]
    assert e["pass"] is True and abs(e["value"]) <= e["limit"]
    assert e["predicted_s"] == pytest.approx(5.0 * 3600 / e["current_A"], rel=1e-9)
    assert 10 < e["current_A"] < 30 and e["knee_s"] == pytest.approx(857, abs=5)
    assert c["torque_K_Q"]["pass"] is None
    assert "prediction_vs_fit" in res.figures
    # default basis 'model': per motor, limit = stated tolerance + 3 x the resolution uncertainty of that
    # motor's points (never the fit's own scatter, never pooled over motors)
    tol = {"rpm_per_volt_loo": 0.045, "speed_other_logs": 0.045, "thrust_K_T": 0.10, "electrical_power_K_Q": 0.25}
    for name, t in tol.items():
        assert c[name]["pass"] is True, (name, c[name]["value"], c[name]["limit"])
        assert c[name]["resolution_limit"] < c[name]["value"] <= c[name]["limit"], name
        assert c[name]["model_tolerance"] == t and "never pooled" in c[name]["basis"]
        for mk, m in c[name]["motors"].items():
            assert m["limit"] == pytest.approx(t + m["resolution_limit"]), (name, mk)
    assert set(c["rpm_per_volt_loo"]["motors"]) == {"1", "2", "3", "4"}
    assert set(c["speed_other_logs"]["motors"]) == {"3"}          # Table A.6 is motor 3's log


def test_held_out_thrusts_raised_fail_k_t(default_run):
    """The thrusts the propellers stage did not average, raised 30 % (a second regime): FAIL.

    With the measured thrusts the held-out RMS is within each motor's limit; scaling only the held-out
    points' thrusts makes the constant C_T predict them far worse than the thrust tolerance allows.
    """
    inp, up, res = default_run
    rows = res.results["holdout"]["thrust_K_T_points"]
    held = {(r["motor"], r["pwm_us"]) for r in rows if r["held_out"]}
    assert held and not any(r["flagged"] and r["held_out"] for r in rows)
    name = next(n for n, sp in inp.logs.items() if sp.kind == "pwm_rpm_per_volt")
    df = inp.tables[name].copy()
    mask = [(str(int(m)), float(p)) in held for m, p in zip(df["motor"], df["pwm_us"])]
    df.loc[mask, "thrust_N"] *= 1.3
    bad_inp = StageInput(tables={**inp.tables, name: df}, logs=inp.logs, settings=inp.settings, bench=inp.bench,
                         upstream=inp.upstream)
    bad = crit(identify_holdout(bad_inp))["thrust_K_T"]
    assert bad["pass"] is False and bad["value"] > bad["limit"]


def _a5_with(inp, fn):
    """The holdout input with Table A.5 changed by ``fn(df)`` (upstream results unchanged)."""
    name = next(n for n, sp in inp.logs.items() if sp.kind == "pwm_rpm_per_volt")
    df = inp.tables[name].copy()
    fn(df)
    return StageInput(tables={**inp.tables, name: df}, logs=inp.logs, settings=inp.settings, bench=inp.bench,
                      upstream=inp.upstream)


def test_slipped_decimal_in_one_rpm_per_volt_reading_fails_naming_the_motor(tmp_path):
    """Motor 1 at 1450 us printed 401,3 rpm/V; typed 40,13 the leave-one-out of motor 1 must FAIL (a limit made
    of the fit's own scatter grows with the bad point and let it pass)."""
    root = _copy(tmp_path)
    p = root / "pwm_rpm_per_volt.csv"
    text = p.read_text(encoding="utf-8")
    assert text.count("1;1450;401,3;") == 1
    p.write_text(text.replace("1;1450;401,3;", "1;1450;40,13;"), encoding="utf-8")
    inp, _ = run_campaign(root)
    c = crit(identify_holdout(inp))["rpm_per_volt_loo"]
    assert c["pass"] is False and "1" in c["failed_motors"] and c["worst_motor"] == "1"
    assert c["motors"]["1"]["value"] > 10 * c["motors"]["1"]["limit"]
    assert "motor 1" in c["bench_test"]


def test_one_motors_thrust_scale_error_fails_per_motor(default_run):
    """Motor 2's thrusts read 30 % high: one K_T for all motors predicts motor 2's held-out points 20 % low."""
    inp, _, _ = default_run

    def f(df):
        df.loc[df["motor"] == 2, "thrust_N"] *= 1.3

    c = crit(identify_holdout(_a5_with(inp, f)))["thrust_K_T"]
    assert c["pass"] is False and c["failed_motors"] == ["2"], c["motors"]


def test_tripled_currents_fail_the_endurance(default_run):
    """Every current of Table A.5 x3 (K_Q x3): the model's current predicts a third of the measured endurance."""
    inp, up, _ = default_run
    assert crit(identify_holdout(inp))["endurance"]["pass"] is True
    kq = up["propellers"].results["K_Q"]["value"]
    prop = StageResult(results={**up["propellers"].results, "K_Q": {**up["propellers"].results["K_Q"], "value": 3 * kq}})
    bad = StageInput(tables=inp.tables, logs=inp.logs, settings=inp.settings, bench=inp.bench,
                     upstream={**inp.upstream, "propellers": prop})
    e = crit(identify_holdout(bad))["endurance"]
    assert e["pass"] is False and e["value"] == pytest.approx((1 + crit(identify_holdout(inp))["endurance"]["value"]) / 3 - 1,
                                                              rel=1e-6)


def _copy(tmp_path):
    dst = tmp_path / "aliv3_2013"
    shutil.copytree(THESIS_CAMPAIGN, dst)
    return dst


def test_doubled_mass_fails_thrust_to_weight(tmp_path):
    root = _copy(tmp_path)
    p = root / "bench.yaml"
    text = p.read_text(encoding="utf-8")
    assert "mass: {value: 1.903, unit: kg" in text
    p.write_text(text.replace("mass: {value: 1.903, unit: kg", "mass: {value: 3.806, unit: kg"), encoding="utf-8")
    inp, _ = run_campaign(root)
    c = crit(identify_holdout(inp))
    assert c["thrust_to_weight"]["pass"] is False
    assert c["thrust_to_weight"]["value"] == pytest.approx(0.734, abs=0.005)
    assert c["hover_pwm_in_measured_range"]["pass"] is False


def test_halved_thrusts_fail_thrust_to_weight(tmp_path):
    root = _copy(tmp_path)
    p = root / "pwm_rpm_per_volt.csv"
    with open(p, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f, delimiter=";"))
    col = rows[0].index("thrust [g]")
    for r in rows[1:]:
        if r[col].strip():
            r[col] = f"{float(r[col].replace(',', '.')) / 2:g}".replace(".", ",")
    with open(p, "w", newline="", encoding="utf-8") as f:
        csv.writer(f, delimiter=";", lineterminator="\n").writerows(rows)
    inp, _ = run_campaign(root)
    c = crit(identify_holdout(inp))
    assert c["thrust_to_weight"]["pass"] is False
    assert c["thrust_to_weight"]["value"] == pytest.approx(0.734, abs=0.005)


def _synthetic_input(noise_rad_s_V, step_rpm_V, seed=3):
    """ROUND TRIP (synthetic, not bench data): RPM/V lines drawn from a known slope/intercept + noise."""
    rng = np.random.default_rng(seed)
    pwm = np.arange(1150.0, 1775.1, 12.5)
    rows, lines = [], {}
    for m in (1, 2, 3, 4):
        k = 0.055 * pwm - 38.0 + rng.normal(0.0, noise_rad_s_V, len(pwm))
        for p, kk in zip(pwm, k):
            rows.append({"motor": m, "pwm_us": p, "rpm_per_v_rad_s_V": kk, "voltage_V": 12.0})
        lines[str(m)] = {"slope": 0.055, "intercept": -38.0, "fit_range_us": [1150.0, 1775.0]}
    df = pd.DataFrame(rows)
    df.index = pd.RangeIndex(2, 2 + len(df), name="line")
    mot = StageResult(results={"rpm_per_volt": {"lines": lines}})
    bench = {"vehicle": {"mass": 1.0}}
    st = {"rpm_per_volt_step_rpm_V": step_rpm_V, "speed_resolution_rpm": 0.0, "speed_accuracy_rel": 0.0,
          "voltage_resolution_V": 0.0, "pwm_resolution_us": 0.0, "basis": "resolution"}
    return StageInput(tables={"a5": df}, logs={"a5": LogSpec("a5", "pwm_rpm_per_volt", "csv", THESIS_CAMPAIGN)},
                      settings=st, bench=bench, upstream={"motors": mot}), pwm


def test_leave_one_out_round_trip_recovers_the_noise():
    # exact identity on a line: y - loo = (y - fit) / (1 - h)
    x = np.array([0.0, 1.0, 2.0, 4.0])
    y = np.array([0.1, 0.9, 2.2, 3.9])
    L = loo_line(x, y)
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        a, b = np.polyfit(x[keep], y[keep], 1)
        assert L["loo"][i] == pytest.approx(a * x[i] + b, abs=1e-12)
    assert print_step([237.1, 452.0, 556.7]) == pytest.approx(0.1)
    # ROUND TRIP: noise sigma = 0.3 rad/s/V on RPM/V ~ 25-60 rad/s/V; the resolution step is set so that its
    # uniform standard uncertainty equals sigma: the leave-one-out RMS must come out near sigma (ratio ~1/k)
    sigma = 0.3
    inp, pwm = _synthetic_input(sigma, sigma * math.sqrt(12) / (2 * math.pi / 60))
    c = crit(identify_holdout(inp))["rpm_per_volt_loo"]
    truth = 0.055 * pwm - 38.0
    expected = sigma * math.sqrt(np.mean(1 / truth ** 2)) * math.sqrt(1 + 2 / len(pwm))
    assert c["value"] == pytest.approx(expected, rel=0.2)
    assert c["fit_error"] < c["value"]
    assert c["pass"] is True and c["value"] / c["limit"] == pytest.approx(1 / 3, rel=0.3)
    # ten times the noise the resolution allows fails
    inp, _ = _synthetic_input(10 * sigma, sigma * math.sqrt(12) / (2 * math.pi / 60))
    assert crit(identify_holdout(inp))["rpm_per_volt_loo"]["pass"] is False


def test_missing_upstream_gives_pass_none(default_run):
    inp0, up, _ = default_run
    for drop in (("hover",), ("motors", "propellers", "hover")):
        ups = {k: v for k, v in up.items() if k not in drop}
        if "motors" in drop:
            ups["motors"] = StageResult(skipped="no log")
        inp = StageInput(tables=inp0.tables, logs=inp0.logs, settings={}, bench=inp0.bench, upstream=ups)
        res = identify_holdout(inp)
        c = crit(res)
        assert c["hover_pwm_in_measured_range"]["pass"] is None
        assert "Not evaluated" in c["hover_pwm_in_measured_range"]["why"]
        assert c["thrust_to_weight"]["pass"] is True       # needs only the tables and bench.yaml
        if "motors" in drop:
            for name in ("rpm_per_volt_loo", "speed_other_logs", "thrust_K_T", "electrical_power_K_Q", "endurance"):
                assert c[name]["pass"] is None and "Not evaluated" in c[name]["why"], name
        assert any("upstream not available" in w for w in res.warnings)
    # no table at all: still no exception
    res = identify_holdout(StageInput(bench=inp0.bench))
    assert all(cc["pass"] is None for cc in crit(res).values())
