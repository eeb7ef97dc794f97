"""Propellers (thesis 3.2.8): C_T, C_P from Table A.5, Table 3.5, K_T, K_Q, R_e, stand fits, catalogue.

Expected values: the thesis's printed numbers (to their printed digits), arithmetic on the printed
Table A.5 done here by hand, or the truth of synthetic data.
"""

import importlib.util
import math
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aliv3_ident.ingest.campaign import load_campaign
from aliv3_ident.core.errors import InputError
from aliv3_ident.identify.propellers import (a5_coefficients, identify_propellers, motor_means, power_coefficient,
                                    select_points, stand_coefficients, thrust_coefficient)
from aliv3_ident.identify.stand import stand_steps
from aliv3_ident.ingest.readers import read_log
from aliv3_ident.core.results import LogSpec, StageInput
from aliv3_ident.pipeline.graph import STAGES
from aliv3_ident.ingest.tables import validate

DATA = Path(__file__).resolve().parents[1] / "data" / "raw" / "aliv3_2013"
STAND = Path(__file__).resolve().parent / "fixtures" / "stand"
RHO, R = 1.225, 0.127
G0 = 9.80665
RPM = 2 * math.pi / 60


def synth():
    spec = importlib.util.spec_from_file_location("stand_synth", STAND / "synth.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def stage_input(settings=None, upstream=None):
    c = load_campaign(DATA)
    sd = {s.name: s for s in STAGES}["propellers"]
    logs = {n: l for n, l in c.logs.items() if l.kind in sd.kinds}
    tables = {n: validate(read_log(l), l.kind) for n, l in logs.items()}
    return StageInput(tables=tables, logs=logs, settings=c.settings("propellers") if settings is None else settings,
                      bench=c.bench, upstream=upstream or {})


@pytest.fixture(scope="module")
def inp():
    return stage_input()


@pytest.fixture(scope="module")
def res(inp):
    return identify_propellers(inp)


def test_coefficient_formulas():
    # motor 1 at 1350 us, Table A.5: RPM/V 354.8, T 297 g, I 3.43 A, V 12.04 V -> printed C_T 0.0145, C_P 0.0036
    w = 354.8 * 12.04 * RPM
    assert round(float(thrust_coefficient(297 * G0 / 1000, w, RHO, R)), 4) == 0.0145
    assert round(float(power_coefficient(3.43 * 12.04, w, RHO, R)), 4) == 0.0036


def test_only_motor3_at_1650_disagrees_beyond_rounding(inp):
    coef = a5_coefficients(inp.tables["pwm_rpm_per_volt"], RHO, R)
    flagged = coef[coef["c_t_flag"] | coef["c_p_flag"]]
    assert [(m, p) for m, p in zip(flagged["motor"], flagged["pwm_us"])] == [("3", 1650.0)]
    row = flagged.iloc[0]
    # thesis erratum E2 (docs/thesis_errata.md): tabulated 0.0148, recomputed from the raw columns 0.0139
    assert row.c_t_tabulated == 0.0148 and round(row.c_t_recomputed, 4) == 0.0139


def test_table_3_5_with_the_thesis_exclusions(res):
    alt = res.results["a5"]["alternatives"]["tabulated/list"]["per_motor"]
    # averages of the printed A.5 values, done by hand:
    assert alt["1"]["C_T"] == pytest.approx((0.0145 + 0.0144 + 0.0142 + 0.0141) / 4)        # Table 3.5: 0.0143
    assert alt["2"]["C_T"] == pytest.approx((0.0142 + 0.0145 + 0.0136) / 3)                 # 1350, 1450, 1750: 0.0141
    assert alt["3"]["C_P"] == pytest.approx((0.0034 + 0.0033 + 0.0031 + 0.0031) / 4)        # 0.0032
    assert alt["4"]["C_T"] == pytest.approx((0.0141 + 0.0139 + 0.0139 + 0.0140) / 4)        # 0.0140
    for m, ct in (("1", 0.0143), ("2", 0.0141), ("4", 0.0140)):
        assert round(alt[m]["C_T"], 4) == ct
    assert round(alt["2"]["C_P"], 4) == 0.0035 and round(alt["3"]["C_P"], 4) == 0.0032
    # where it disagrees: motor 1's C_P (Table 3.5 prints 0.0033)
    assert alt["1"]["C_P"] == pytest.approx(0.00345)
    c = [c for c in res.checks if c.name.startswith("Table 3.5 motor 1 C_P")]
    assert c and all(x.status == "differs" and "0.00345" in x.reason for x in c)


def test_means_k_t_k_q_r_e(res):
    p = res.params["propeller"]
    assert round(p["C_T"]["value"], 4) == 0.0140                       # thesis C_T = 0.0140
    assert round(p["C_P"]["value"], 4) == 0.0034                       # thesis 0.0033; the data give 0.0034
    assert p["K_T"]["unit"] == "N*s^2/rad^2" and p["K_Q"]["unit"] == "N*m*s^2/rad^2"
    assert p["K_T"]["value"] == pytest.approx(1.40e-5, rel=0.005 / 1.40)   # printed 1,40e-5
    assert p["K_T"]["value"] == pytest.approx(RHO * math.pi * R ** 4 * p["C_T"]["value"], rel=1e-5)
    assert p["K_Q"]["value"] == pytest.approx(RHO * math.pi * R ** 5 * p["C_P"]["value"], rel=1e-5)
    assert p["R_e"]["value"] == pytest.approx(R * p["C_P"]["value"] / p["C_T"]["value"], rel=1e-5)
    for k in ("C_T", "C_P", "K_T", "K_Q", "R_e"):
        assert p[k]["stderr"] > 0 and p[k]["stage"] == "propellers"
    # uncertainty = spread of the four motors' means / sqrt(4)
    means = [res.results["a5"]["motor_means"][m]["C_T"]["mean"] for m in "1234"]
    assert p["C_T"]["stderr"] == pytest.approx(np.std(means, ddof=1) / 2, rel=1e-2)
    checks = {c.name: c for c in res.checks}
    assert checks["3.2.8 C_T mean over the motors"].status == "matches"
    assert checks["3.2.8 C_P mean over the motors"].status == "differs"
    assert checks["3.2.8 K_Q with the thesis's C_P = 0.0033"].status == "matches"
    assert checks["3.2.8 unit of K_T and K_Q"].status == "differs"
    assert {"fig3_16_ct", "fig3_17_cp"} <= set(res.figures)


def test_robust_default_rule_finds_motor2_outliers(inp):
    """median +- 3 MAD over all motors' 1350-1650 us values drops motor 2's 1550 and 1650 us C_T."""
    coef = a5_coefficients(inp.tables["pwm_rpm_per_volt"], RHO, R)
    coef["C_T"], coef["C_P"] = coef["c_t_recomputed"], coef["c_p_recomputed"]
    m = select_points(coef, (1350, 1650), "mad", k=3.0)
    dropped = coef[(coef["pwm_us"].between(1350, 1650)) & ~m["C_T"]]
    assert sorted(zip(dropped["motor"], dropped["pwm_us"])) == [("2", 1550.0), ("2", 1650.0)]


def test_outlier_rule_on_synthetic_coefficients():
    rng = np.random.default_rng(0)
    rows = []
    truth = {"1": 0.0140, "2": 0.0130}
    for m, ct in truth.items():
        for p in (1350, 1450, 1550, 1650, 1750):
            rows.append({"motor": m, "pwm_us": float(p), "C_T": ct + rng.normal(0, 2e-5), "C_P": 0.0033})
    rows[2]["C_T"] = 0.0100                                               # motor 1 at 1550 us: a bad point
    coef = pd.DataFrame(rows)
    m = select_points(coef, (1350, 1650), "mad", k=3.0, scope="motor")
    means = motor_means(coef, m)
    assert means["1"]["C_T"]["n"] == 3 and means["1"]["C_T"]["mean"] == pytest.approx(0.0140, abs=1e-4)
    lst = select_points(coef, (1350, 1650), "list", exclude={"1": [1550]}, include={"1": [1750]})
    assert motor_means(coef, lst)["1"]["C_T"]["pwm_us"] == [1350.0, 1450.0, 1650.0, 1750.0]
    with pytest.raises(InputError) as e:
        select_points(coef, (1350, 1650), "median")
    assert e.value.column == "settings.propellers.outliers"


def test_stand_fit_intervals_cover_the_truth():
    """20 synthetic logs: the 95 % intervals of K_T and K_Q (electrical) cover the truth >= 16 times."""
    s = synth()
    from aliv3_ident.ingest.readers.rcbenchmark import read
    hit = {"K_T": 0, "K_Q": 0}
    with tempfile.TemporaryDirectory() as d:
        for seed in range(20):
            p = s.write_rcbenchmark(Path(d) / "x.csv", s.simulate(seed=900 + seed, hold_s=2.0)["measured"])
            steps, _ = stand_steps(read(p), {}, {"plateau_min_samples": 5})
            steps.insert(1, "motor", "1")
            c = stand_coefficients(steps, s.TRUTH["rho"], s.TRUTH["r"])["1"]
            hit["K_T"] += c["K_T_fit"]["slope_ci95"][0] <= s.TRUTH["K_T"] <= c["K_T_fit"]["slope_ci95"][1]
            hit["K_Q"] += c["K_Q_fit"]["slope_ci95"][0] <= s.TRUTH["K_Qe"] <= c["K_Q_fit"]["slope_ci95"][1]
            assert c["C_T"]["value"] == pytest.approx(s.TRUTH["C_T"], rel=0.01)
            assert c["K_Q_shaft_fit"]["slope"] == pytest.approx(s.TRUTH["eta"] * s.TRUTH["K_Qe"], rel=0.02)
    assert hit["K_T"] >= 16 and hit["K_Q"] >= 16, hit


def test_catalogue_comparison_and_stand_only_stage():
    s = synth()
    from aliv3_ident.ingest.readers.rcbenchmark import read
    from aliv3_ident.ingest.readers.uiuc import read as read_uiuc
    stand = STAND / "heinz_kgf_optical.csv"
    cat = STAND / "uiuc_10in_static_lf.txt"
    logs = {"stand": LogSpec("stand", "thrust_stand", "rcbenchmark", stand, {"motor": 2}),
            "apc": LogSpec("apc", "propeller_catalogue", "uiuc", cat, {})}
    tables = {"stand": read(stand), "apc": read_uiuc(cat)}
    bench = {"propeller": {"radius": 0.127}, "conditions": {"air_density": 1.2}}
    res = identify_propellers(StageInput(tables=tables, logs=logs, settings={}, bench=bench))
    assert res.results["params_from"] == "thrust_stand"
    assert abs(res.params["propeller"]["C_T"]["value"] - s.TRUTH["C_T"]) < 0.01 * s.TRUTH["C_T"]
    assert "2" in res.params["motors"]
    assert "catalogue_comparison" in res.figures and "stand_ct_cp" in res.figures
    cs = res.results["catalogue"]["apc"]
    ct_file = np.array([float(l.split()[1]) for l in cat.read_text().splitlines()[1:]])
    assert cs["C_T_mean"] >= ct_file.min() * 4 / math.pi ** 3 and cs["n_used"] >= 1
    assert any(c.name.startswith("C_T measured vs catalogue") for c in res.checks)


def test_skipped_and_bad_input():
    assert identify_propellers(StageInput()).skipped
    inp = stage_input()
    with pytest.raises(InputError) as e:
        identify_propellers(StageInput(tables=inp.tables, logs=inp.logs, settings={},
                                       bench={"conditions": {"air_density": 1.2}}))
    assert e.value.column == "propeller.radius"
    with pytest.raises(InputError) as e:
        identify_propellers(StageInput(tables=inp.tables, logs=inp.logs, settings={"coefficients_from": "printed"},
                                       bench=inp.bench))
    assert e.value.column == "settings.propellers.coefficients_from"


# ---- real-data quirks: idle holds with a tare, negative thrust in N, inches, catalogue alone, ISA --------
def _run(camp_dir, tmp_path, stages=("params",)):
    import yaml
    from aliv3_ident.pipeline.runner import Runner

    out = tmp_path / "out"
    msgs = []
    res = {o.name: o for o in Runner(load_campaign(camp_dir), out, STAGES, echo=msgs.append).run(list(stages))}
    p = yaml.safe_load((out / "params.yaml").read_text())
    return res, p, out


IDLE = Path(__file__).resolve().parent / "fixtures" / "stand_idle"


def test_idle_holds_tare_negative_thrust_inches(tmp_path):
    spec = importlib.util.spec_from_file_location("make_idle", IDLE / "make_idle_log.py")
    mk = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mk)
    res, p, out = _run(IDLE, tmp_path)
    assert res["hover"].status == "ran" and "no vehicle.mass" in res["hover"].message   # skipped with a reason
    assert "vehicle" not in p
    assert p["propeller"]["radius"]["value"] == pytest.approx(0.127)                   # 10 in / 2
    mot = res["motors"].result
    info = mot.results["stand"]["idle"]
    assert info["tare"]["thrust_N"] == pytest.approx(mk.TARE, abs=0.005)                # reported ...
    assert info["idle_holds_excluded"] == 10
    w = " ".join(mot.warnings)
    assert "tare" in w and "thrust is negative" in w and "torque is negative" in w and "time goes backwards" in w
    kt = p["propeller"]["K_T"]["value"]
    assert kt == pytest.approx(mk.KT, rel=0.02)                                           # ... and subtracted
    assert p["propeller"]["K_Q"]["value"] == pytest.approx(mk.KQ, rel=0.03)
    assert p["propeller"]["K_Q"]["power"] == "electrical" and p["propeller"]["K_Q_shaft"]["power"] == "shaft"
    assert p["propeller"]["K_Q_shaft"]["value"] == pytest.approx(mk.KQS, rel=0.03)
    assert not p["propeller"]["C_T"].get("assumed")                                      # rho from degF, inHg
    tab = pd.read_parquet(out / "stages" / "propellers" / "stand_coefficients.parquet")
    assert {"K_T", "C_T", "C_P", "C_P_shaft", "efficiency", "operating"} <= set(tab.columns)
    op = tab[tab["operating"]]
    assert op["pwm_us"].min() >= 1300 and (op["K_T"] > 0).all()
    assert "stand_ct_cp" in res["propellers"].result.figures or (out / "figures").exists()


def test_catalogue_alone_writes_coefficients_with_isa_flag(tmp_path):
    from aliv3_ident.ingest.readers.uiuc import CP_FACTOR, CT_FACTOR

    camp = Path(__file__).resolve().parent / "fixtures" / "catalogue_campaign"
    res, p, _ = _run(camp, tmp_path)
    cat = np.loadtxt(camp / "apc_10x4.7_static_lf.txt", skiprows=1)
    pr = p["propeller"]
    assert pr["C_T"]["value"] == pytest.approx(cat[:, 1].mean() * CT_FACTOR, rel=1e-5)
    assert pr["C_P_shaft"]["value"] == pytest.approx(cat[:, 2].mean() * CP_FACTOR, rel=1e-5)
    assert "C_P" not in pr                                   # the catalogue's power is shaft power, not V*I
    assert pr["K_Q"]["power"] == "shaft" and pr["C_P_shaft"]["power"] == "shaft"
    assert all(pr[k]["provenance"] == "catalogue" for k in ("C_T", "K_T", "K_Q", "C_P_shaft"))
    rho, r = 1.225, 0.127
    assert pr["K_T"]["value"] == pytest.approx(rho * math.pi * r ** 4 * pr["C_T"]["value"], rel=1e-5)
    assert pr["K_T"]["assumed"] and "assumed ISA density" in pr["K_T"]["note"]
    assert not pr["C_T"].get("assumed")                      # a catalogue's C_T does not depend on rho
    assert any("ISA" in w for w in res["propellers"].result.warnings)
