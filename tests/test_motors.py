"""Motors (thesis 3.2.3-3.2.7) and hover: the thesis's printed numbers from the transcribed Appendix A,
synthetic data of known truth, the stand-only campaign, bad input.

Expected values are the thesis's printed numbers (tolerance = their printed digits), values the
the printed tables give by arithmetic, or the truth of synthetic data — never numbers produced by
the code under test.
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from aliv3_ident.ingest.campaign import load_campaign
from aliv3_ident.core.errors import InputError
from aliv3_ident.identify.fitting import ols_fit
from aliv3_ident.identify.hover import identify_hover
from aliv3_ident.identify.motor_analyses import fit_two_regimes
from aliv3_ident.identify.motors import identify_motors, rpm_per_volt_regressions
from aliv3_ident.identify.stand import detect_plateaus, stand_lines, stand_steps
from aliv3_ident.ingest.readers import read_log
from aliv3_ident.core.results import StageInput
from aliv3_ident.pipeline.graph import STAGES
from aliv3_ident.ingest.tables import validate

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "raw" / "aliv3_2013"
STAND = Path(__file__).resolve().parent / "fixtures" / "stand"
RPM = 2 * math.pi / 60


def synth():
    spec = importlib.util.spec_from_file_location("stand_synth", STAND / "synth.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def stage_input(stage, root=DATA, upstream=None, settings=None):
    c = load_campaign(root)
    sd = {s.name: s for s in STAGES}[stage]
    logs = {n: l for n, l in c.logs.items() if l.kind in sd.kinds}
    tables = {n: validate(read_log(l), l.kind) for n, l in logs.items()}
    return StageInput(tables=tables, logs=logs, settings=c.settings(stage) if settings is None else settings,
                      bench=c.bench, upstream=upstream or {})


@pytest.fixture(scope="module")
def motors():
    return identify_motors(stage_input("motors"))


@pytest.fixture(scope="module")
def hover(motors):
    from aliv3_ident.identify.propellers import identify_propellers
    prop = identify_propellers(stage_input("propellers", upstream={"motors": motors}))
    return identify_hover(stage_input("hover", upstream={"motors": motors, "propellers": prop}))


# -------------------------------------------------------------------------- thesis 3.2.5 regressions
THESIS_LINES = {"1": (0.5272, -364.17, 0.9987), "2": (0.5003, -331.63, 0.9976),
                "3": (0.5180, -341.19, 0.9932), "4": (0.5250, -360.84, 0.9986)}


@pytest.mark.parametrize("m", sorted(THESIS_LINES))
def test_rpm_per_volt_lines_reproduce_the_thesis(motors, m):
    slope, icpt, r2 = THESIS_LINES[m]
    p = motors.params["motors"][m]["rpm_per_volt"]
    assert p["slope"]["unit"] == "rpm/(V*us)" and p["intercept"]["unit"] == "rpm/V"
    assert round(p["slope"]["value"], 4) == pytest.approx(slope, abs=1e-9)
    assert round(p["intercept"]["value"], 2) == pytest.approx(icpt, abs=1e-9)
    assert round(p["r2"]["value"], 4) == pytest.approx(r2, abs=1e-9)
    lo, hi = p["slope"]["ci95"]
    assert lo < p["slope"]["value"] < hi and p["slope"]["stderr"] > 0
    assert p["residual_std"]["value"] > 0


def test_fit_range_is_a_setting(motors):
    """Motor 3 reproduces only with 1150-1900 us; thesis erratum E1 (docs/thesis_errata.md)."""
    inp = stage_input("motors")
    a5 = inp.of_kind("pwm_rpm_per_volt")["pwm_rpm_per_volt"]
    reg = rpm_per_volt_regressions(a5, {"fit_range_us": {"3": [1150, 1750]}})
    assert round(reg["lines"]["3"]["slope"] / RPM, 4) != 0.5180
    with pytest.raises(InputError) as e:
        rpm_per_volt_regressions(a5, {"fit_range_us": {"1": [1150]}})
    assert e.value.column == "settings.motors.rpm_per_volt.fit_range_us.1"
    with pytest.raises(InputError, match="fewer than 2 points"):
        rpm_per_volt_regressions(a5, {"fit_range_us": {"2": [1000, 1100]}})


def test_model_validation_figure_3_13(motors):
    s = motors.results["validation"]["summary"]
    assert s["rel_error_tabulated"]["max_near_op_pct"] < 1.0      # "under 1 % around the point of operation"
    assert s["rel_error_tabulated"]["max_single_pct"] <= 4.5      # "never up to 4.5 %"
    assert "fig3_13_relative_error" in motors.figures


def test_thesis_checks_of_the_lines_all_match(motors):
    lines = [c for c in motors.checks if c.name.startswith("3.2.5 motor")]
    assert len(lines) == 12 and all(c.status == "matches" for c in lines)


# ------------------------------------------------------------------------------ PWM-RPM (3.2.3)
def test_pwm_rpm_spline_line_and_spread(motors):
    a = motors.results["pwm_rpm"]
    assert a["operating_region_us"] == [1400.0, 1600.0]
    assert set(a["motors"]) == {"1", "2", "3", "4"}
    # motor 1: points above 1850 us are excluded by the setting (and are '-' in Table A.2)
    assert a["motors"]["1"]["excluded_above_us"] == 1850 and a["motors"]["1"]["pwm_range_us"][1] == 1850
    # the spline passes through the measured points: 4821 rpm for motor 1 at 1450 us (Table A.2)
    line = a["motors"]["1"]["line"]
    assert (line["slope"] * 1450 + line["intercept"]) / RPM == pytest.approx(4821, abs=1e-6)
    # spread between motors near the operating point: thesis "a range of 2.7 %" (not defined); the
    # (max-min)/mean of the printed A.2 values is 3.3 % at 1450 and 3.1 % at 1550 us: 1500 us lies between
    assert 2.5 < a["spread_at_op_pct"] < 3.2
    assert "fig3_7_pwm_rpm" in motors.figures


def test_exclusion_setting_drops_points():
    inp = stage_input("motors")
    from aliv3_ident.identify.motor_analyses import pwm_rpm_analysis
    a = pwm_rpm_analysis(inp.of_kind("pwm_rpm")["pwm_rpm"], {"exclude_above_us": {"2": 1750}})
    assert a["motors"]["2"]["n_excluded"] == 3 and a["motors"]["2"]["pwm_range_us"][1] == 1750


# ----------------------------------------------------------------------------- Time-RPM (3.2.4)
def test_time_rpm_two_regimes_and_outlier(motors):
    tr = motors.results["time_rpm"]
    assert set(tr) == {"1350us", "1450us", "1450us_bis", "1550us", "1650us"}
    for f in tr.values():
        assert f["slope1_rad_s2"] < f["slope2_rad_s2"] < 0           # steep first, then slower
        assert 30 < f["breakpoint_s"] < 700 and f["tau_s"] > 0
    assert tr["1550us"]["outlier_times_s"] == [520.0]                # 5565 rpm among ~5370
    assert {"fig3_8_time_rpm", "fig3_9_battery_vs_supply"} <= set(motors.figures)


def test_battery_vs_power_supply(motors):
    b = motors.results["battery_vs_supply"]
    # Table A.4: supply 4623-4662 rpm, battery 4763-5085 rpm
    assert b["power_supply"]["range_pct"] == pytest.approx((4662 - 4623) / np.mean(
        [4662, 4651, 4647, 4625, 4641, 4636, 4642, 4631, 4644, 4636, 4644, 4640, 4629, 4639, 4627,
         4630, 4631, 4632, 4630, 4633, 4633, 4635, 4637, 4633, 4642, 4638, 4623, 4625, 4629, 4630]) * 100, rel=1e-9)
    assert b["battery"]["drop_pct"] == pytest.approx((5085 - 4765) / 5085 * 100, rel=1e-9)


def test_two_regime_fit_recovers_synthetic_truth():
    rng = np.random.default_rng(3)
    t = np.arange(30.0, 1050.0, 35.0)
    w = 500 - 0.015 * (t - 30) + 20 * np.exp(-(t - 30) / 120.0) + rng.normal(0, 0.3, len(t))
    w[15] += 25                                                      # one outlier
    f = fit_two_regimes(t, w)
    assert f["outliers"] == [15]
    assert f["tau_s"] == pytest.approx(120, rel=0.15)
    assert f["exp_slope_rad_s2"] == pytest.approx(-0.015, rel=0.1)
    w2 = np.where(t < 240, 520 - 0.08 * (t - 30), 520 - 0.08 * 210 - 0.01 * (t - 240)) + rng.normal(0, 0.2, len(t))
    g = fit_two_regimes(t, w2)
    assert g["breakpoint_s"] == pytest.approx(240, abs=20)
    assert g["slope1_rad_s2"] == pytest.approx(-0.08, rel=0.05) and g["slope2_rad_s2"] == pytest.approx(-0.01, rel=0.1)


# --------------------------------------------------------------------- RPM/V over time, BEC (A.6)
def test_rpm_per_volt_over_time(motors):
    rv = motors.results["rpm_per_volt_time"]
    # thesis erratum E11 (docs/thesis_errata.md): the printed Table A.6 gives about 1.72 %, 0.92 %, 0.48 %
    # (thesis 1.74 %, 1.0 %, 0.47 %)
    assert round(rv["spread_pct"], 2) == 1.72
    assert round(rv["rpm_est_max_error_pct"], 2) == 0.92
    assert round(rv["rpm_est_mean_error_pct"], 2) == 0.48
    assert rv["spread_pct"] < 1.74                                    # "lower than 1.74 % for all the time"
    # battery voltage = RPM / (RPM/V): first row 5085 rpm / 412 rpm/V
    assert rv["voltage_range_V"][1] == pytest.approx(5085 / 412, rel=1e-12)
    checks = {c.name: c for c in motors.checks}
    for name, printed, table in (("max relative difference of RPM/V over time", 1.74, "1.72"),
                                 ("max relative error of RPM = mean(RPM/V) * V", 1.0, "0.92"),
                                 ("mean relative error of RPM = mean(RPM/V) * V", 0.47, "0.48")):
        c = checks[f"3.2.4 ii {name}"]
        assert c.thesis == printed and c.status == "differs"
        assert "cannot be reproduced" in c.reason and table in c.reason and "E11" in c.reason
    # no check shows what the code computed as if the thesis printed it
    assert not any(c.thesis in (1.72, 0.92, 0.48, 1.22, 0.79) for c in motors.checks)


def test_bec(motors):
    b = motors.results["bec"]["rpm_per_volt"]
    assert round(b["max_rel_diff_pct"], 2) == 1.22 and round(b["mean_rel_diff_pct"], 2) == 0.79
    checks = {c.name: c for c in motors.checks}
    for label, printed, table in (("max", 1.19, "1.22"), ("mean", 0.82, "0.79")):
        c = checks[f"3.2.6 {label} relative difference of RPM/V with/without BEC"]
        assert c.thesis == printed and c.status == "differs" and table in c.reason and "E11" in c.reason
    assert "fig3_14_bec" in motors.figures


# --------------------------------------------------------------------------- endurance (3.2.7)
def test_endurance(motors):
    e = motors.results["endurance"]
    assert round(e["cap_min_mAh"]) == 3134                           # eq. 3.7
    assert round(e["endurance_assumed_current_s"] / 60, 2) == 15.95   # eq. 3.8
    assert e["gaps_s"] == [210.0, 300.0, 360.0, 630.0, 780.0, 840.0, 870.0]   # the '-' of Table A.7 (min * 60)
    lo, hi = e["knee_bracket_s"]
    assert (lo, hi) == (810.0, 900.0)                                  # between 13.5 and 15 min
    assert lo <= e["knee_s"] <= hi and lo <= 14.5 * 60 <= hi
    # currents of Table A.5 at 1500 us, halfway between 1450 and 1550 us, summed over the four motors
    expect = sum((a + b) / 2 for a, b in ((4.69, 6.2), (4.53, 5.9), (4.74, 6.12), (4.56, 6.0)))
    assert e["predicted_current_A"]["total"] == pytest.approx(expect, rel=1e-12)
    assert "fig3_15_endurance" in motors.figures


# ------------------------------------------------------------------------------------------ hover
def test_hover_pwm(hover):
    r = hover.results
    # the thesis prints no hover PWM or speed: with its rounded C_T = 0.0140 the hover speed is 577.0 rad/s
    # and the printed lines give 1632.4, 1655.1, 1617.0, 1632.9 us (thesis erratum E13, docs/thesis_errata.md);
    # the checks show them in the reason only, never as a thesis value
    checks = {c.name: c for c in hover.checks}
    c = checks["hover rotor speed: identified K_T vs the thesis's printed C_T"]
    assert c.status == "info" and c.thesis is None and "577.04" in c.reason
    for m, pwm in {"1": 1632.4, "2": 1655.1, "3": 1617.0, "4": 1632.9}.items():
        c = checks[f"hover PWM motor {m}: identified model vs the thesis's printed model"]
        assert c.status == "info" and c.thesis is None and f"{pwm:.1f} us" in c.reason
    for m, pwm in {"1": 1632.4, "2": 1655.1, "3": 1617.0, "4": 1632.9}.items():
        p = hover.params["motors"][m]["hover_pwm"]
        assert p["unit"] == "us" and abs(p["value"] - pwm) < 3.0 and p["stderr"] > 0
    assert r["omega_rad_s"] == pytest.approx(577.0, rel=0.003)
    # thrust-to-weight: the largest thrusts of Table A.5 (677, 722, 719, 677 g at 1900 us) over m g
    assert hover.params["vehicle"]["thrust_to_weight"]["value"] == pytest.approx(
        (677 + 722 + 719 + 677) * 9.80665e-3 / (1.903 * 9.81), rel=1e-5)
    assert 1.2 < r["thrust_to_weight_model"] < 2.0


def test_hover_current_exceeds_the_assumed_18_8_A(hover):
    r = hover.results
    # motor 1's current between 1550 (6.2 A) and 1650 us (8.2 A) of Table A.5, linear
    p1 = r["motors"]["1"]["hover_pwm_us"]
    assert r["hover_current_by_pwm_A"]["1"] == pytest.approx(6.2 + (p1 - 1550) / 100 * 2.0, rel=1e-6)
    assert r["hover_current_A"] > 18.805
    c = [c for c in hover.checks if "18.805" in c.name][0]
    assert c.status == "differs" and "sizing estimate" in c.reason


def test_hover_skips_without_upstream():
    res = identify_hover(StageInput(bench={"vehicle": {"mass": 1.0}}))
    assert res.skipped and "K_T" in res.skipped


# --------------------------------------------------------------------------- skipping, stand logs
def test_motors_skipped_without_logs():
    assert identify_motors(StageInput()).skipped


def test_motors_reports_skipped_sub_analyses():
    inp = stage_input("motors")
    keep = {"bec_on_off"}
    part = StageInput(tables={k: v for k, v in inp.tables.items() if k in keep},
                      logs={k: v for k, v in inp.logs.items() if k in keep}, settings=inp.settings, bench=inp.bench)
    res = identify_motors(part)
    assert not res.skipped and "bec" in res.results
    sk = " ".join(res.results["sub_analyses"]["skipped"])
    assert "pwm_rpm" in sk and "endurance" in sk and "thrust_stand" in sk
    assert any(w.startswith("skipped:") for w in res.warnings)
    assert "motors" not in res.params


def test_plateau_detection_rejects_ramps_and_settling():
    pwm = np.r_[[1000.0] * 10, np.linspace(1010, 1190, 10), [1200.0] * 20, np.linspace(1210, 1390, 10), [1400.0] * 20]
    t = np.arange(len(pwm)) * 0.1
    plats, ramp = detect_plateaus(pwm, t, min_samples=5, settle_s=0.5)
    assert [len(p) for p in plats] == [5, 15, 15]
    assert ramp == 20
    assert [pwm[p[0]] for p in plats] == [1000.0, 1200.0, 1400.0]


def test_averaged_steps_pass_through():
    from aliv3_ident.ingest.readers.rcbenchmark import read
    p = STAND / "steps_gf.csv"
    df = read(p)
    steps, info = stand_steps(df, {}, {}, "steps")
    assert info["mode"].startswith("averaged") and len(steps) == len(df) and (steps["n"] == 1).all()
    np.testing.assert_allclose(steps["thrust_N"], df["thrust_N"])


def test_continuous_log_plateaus_and_sign():
    from aliv3_ident.ingest.readers.rcbenchmark import read
    df = read(STAND / "continuous_N_negative.csv")
    steps, info = stand_steps(df, {}, {"plateau_min_samples": 5, "plateau_settle_s": 0.5}, "cont")
    # synth.py: idle at 1000 us, then 1150..1750 us by 100 with 3 s holds at 10 Hz, 1 s ramps
    assert list(steps["pwm_us"]) == [1000.0, 1150, 1250, 1350, 1450, 1550, 1650, 1750]
    assert (steps["n"].iloc[1:] == 25).all()                            # 30 samples - 0.5 s settling
    assert info["thrust_sign"] == -1.0 and any("flipped" in w for w in info["warnings"])
    assert (steps["thrust_N"].iloc[1:] > 0).all() and (steps["thrust_N_std"].iloc[1:] > 0).all()
    assert info["rows_dropped_missing"] == 1                           # the truncated last line
    steps2, info2 = stand_steps(df, {"thrust_sign": 1}, {}, "cont")
    assert (steps2["thrust_N"].iloc[1:] < 0).all()
    with pytest.raises(InputError) as e:
        stand_steps(df, {"thrust_sign": 2}, {}, "cont")
    assert e.value.column == "logs.cont.thrust_sign"


def test_stand_log_without_usable_rows(tmp_path):
    from aliv3_ident.ingest.readers.rcbenchmark import read
    p = tmp_path / "empty_thrust.csv"
    p.write_text("Time (s),ESC signal (\u00b5s),Thrust (N),\n0.1,1200,,\n0.2,1300,,\n", encoding="utf-8")
    with pytest.raises(InputError, match="no row has both") as e:
        stand_steps(read(p), {}, {}, "x")
    assert e.value.file == str(p) and e.value.column == "ESC signal (\u00b5s)"
    # a slow sweep (two rows per command) without any plateau: every row is one step, with a warning
    q = tmp_path / "sweep.csv"
    q.write_text("Time (s),ESC signal (\u00b5s),Thrust (N),\n" +
                 "".join(f"{k / 10},{1100 + 10 * (k // 2)},{0.1 * k},\n" for k in range(20)), encoding="utf-8")
    steps, info = stand_steps(read(q), {}, {}, "sweep")
    assert len(steps) == 20 and info["mode"] == "averaged steps (no plateau found)"
    assert any("every row is taken as one step" in w for w in info["warnings"])


def test_stand_line_confidence_intervals_cover_the_truth():
    """20 synthetic logs: the 95 % intervals of slope and intercept must cover the truth >= 16 times."""
    s = synth()
    from aliv3_ident.ingest.readers.rcbenchmark import read
    import tempfile
    hit = {"slope": 0, "intercept": 0}
    a, b = s.TRUTH["slope_rpm"] * RPM, s.TRUTH["intercept_rpm"] * RPM
    with tempfile.TemporaryDirectory() as d:
        for seed in range(20):
            p = s.write_rcbenchmark(Path(d) / "x.csv", s.simulate(seed=500 + seed, hold_s=2.0)["measured"])
            steps, _ = stand_steps(read(p), {}, {"plateau_min_samples": 5})
            steps.insert(1, "motor", "1")
            f = stand_lines(steps, {})["1"]
            hit["slope"] += f["slope_ci95"][0] <= a <= f["slope_ci95"][1]
            hit["intercept"] += f["intercept_ci95"][0] <= b <= f["intercept_ci95"][1]
    assert hit["slope"] >= 16 and hit["intercept"] >= 16, hit


def test_ols_fit_matches_closed_form():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    y = np.array([2.1, 3.9, 6.2, 7.8, 10.1])
    f = ols_fit(x, y)
    sxx = np.sum((x - x.mean()) ** 2)
    slope = np.sum((x - x.mean()) * (y - y.mean())) / sxx
    resid = y - (y.mean() + slope * (x - x.mean()))
    s = math.sqrt(resid @ resid / 3)
    assert f["slope"] == pytest.approx(slope) and f["slope_stderr"] == pytest.approx(s / math.sqrt(sxx))
    half = 3.182446305284263 * s / math.sqrt(sxx)                        # t(0.975, 3)
    assert f["slope_ci95"] == pytest.approx([slope - half, slope + half])


def test_stand_campaign_runs_end_to_end(tmp_path):
    """One stand log + bench.yaml: inertia/sensors skipped with a message, motors/propellers/hover run."""
    import yaml
    from aliv3_ident.pipeline.runner import Runner

    s = synth()
    camp = load_campaign(Path(__file__).resolve().parent / "fixtures" / "stand_campaign")
    msgs = []
    out = Runner(camp, tmp_path / "out", STAGES, echo=msgs.append).run(["hover", "params"])
    status = {o.name: o for o in out}
    assert status["inertia"].message and "no inertia" in status["inertia"].message
    for n in ("motors", "propellers", "hover", "params"):
        assert status[n].status == "ran" and not status[n].message, n
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    line = p["motors"]["1"]["rpm_per_volt"]
    rpm = 2 * math.pi / 60           # params.yaml is SI: the truth's rpm/V lines in rad/s/V
    assert line["slope"]["unit"] == "rad/s/(V*us)" and line["intercept"]["unit"] == "rad/s/V"
    for key, truth in (("slope", s.TRUTH["slope_rpm"] * rpm), ("intercept", s.TRUTH["intercept_rpm"] * rpm)):
        assert abs(line[key]["value"] - truth) < 4 * line[key]["stderr"], key
    kt = p["propeller"]["K_T"]
    assert kt["unit"] == "N*s^2/rad^2" and abs(kt["value"] - s.TRUTH["K_T"]) < 4 * kt["stderr"]
    assert abs(p["propeller"]["C_T"]["value"] - s.TRUTH["C_T"]) < 4 * p["propeller"]["C_T"]["stderr"]
    assert p["motors"]["1"]["hover_pwm"]["unit"] == "us"
    # hover: m g / 4 per rotor with the truth's K_T and line at 11.1 V
    w0 = math.sqrt(1.2 * 9.81 / (4 * s.TRUTH["K_T"]))
    pwm = (w0 / 11.1 / RPM - s.TRUTH["intercept_rpm"]) / s.TRUTH["slope_rpm"]
    assert p["motors"]["1"]["hover_pwm"]["value"] == pytest.approx(pwm, abs=4 * p["motors"]["1"]["hover_pwm"]["stderr"])
    assert (tmp_path / "out" / "figures" / "motors_stand_stand_motor1_plateaus.png").exists()
