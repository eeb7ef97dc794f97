"""Sensor identification (thesis 3.3): datasheet stage, noise statistics, Allan deviation, noise stage.

Expected values are the thesis's printed numbers (eqs. 3.9-3.11, Tables 3.11-3.15) or the known truth of
synthetic data drawn here; tolerances follow from the printed digits or from the sample count.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aliv3_ident.identify import noise as N
from aliv3_ident.identify import noise_stats as NS
from aliv3_ident.identify import sensors as S
from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import LogSpec, StageInput, StageResult

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN = ROOT / "data" / "raw" / "aliv3_2013"
DEG = math.pi / 180

# The datasheet as printed in the thesis (Tables 3.6-3.10), written here independently of bench.yaml.
DATASHEET = {
    "adc": {"bits": 12, "reference_voltage": {"value": 3.3, "unit": "V"}},
    "accelerometer": {"sensitivity": {"value": 0.300, "unit": "V/g"},
                      "sensitivity_supply": {"value": 3.0, "unit": "V"}, "supply": {"value": 3.3, "unit": "V"},
                      "noise_density": {"value": [150, 150, 300], "unit": "ug/sqrt(Hz)"},
                      "g": {"value": 9.81, "unit": "m/s^2"}},
    "gyroscope": {"sensitivity": {"value": 2.0, "unit": "mV/(deg/s)"},
                  "noise_rms": {"value": [0.8, 0.8, 0.5], "unit": "mV"}},
    "magnetometer": {"resolution": {"value": 7, "unit": "mgauss"}, "gain": {"value": 1300, "unit": "counts/gauss"}},
    "barometer": {"noise": {"value": 0.05, "unit": "hPa"}, "noise_altitude": {"value": 0.4, "unit": "m"},
                  "resolution": {"value": 0.01, "unit": "hPa"}},
}


def datasheet_result(ds=DATASHEET, settings=None, compare_thesis=True) -> StageResult:
    bench = {"compare_thesis": compare_thesis, "sensors": {"sample_rate": {"value": 50, "unit": "Hz"}, "datasheet": ds}}
    return S.identify_datasheet(StageInput(bench=bench, settings=settings or {}))


def leaf(tree, dotted):
    node = tree
    for k in dotted.split("."):
        node = node[k]
    return node


# ------------------------------------------------------------------------ datasheet (3.3.1)

def test_resolutions_reproduce_eqs_3_9_to_3_11():
    r = datasheet_result()
    acc = leaf(r.params, "sensors.accelerometer.resolution")
    gyr = leaf(r.params, "sensors.gyroscope.resolution")
    assert acc["unit"] == "m/s^2" and gyr["unit"] == "rad/s"
    assert round(acc["value"], 5) == 0.02395                    # eq. 3.9 as printed
    assert round(gyr["value"] / DEG, 4) == 0.4028               # eqs. 3.10, 3.11 as printed
    assert all(c.status == "matches" for c in r.checks if c.name.startswith("eq. 3.1"))


def test_eq_3_9_printed_operands_do_not_give_its_result():
    # 3.3 V * 9.81 / (4096 * 0.3 V/g) = 0.02635, not 0.02395: the check must say so
    r = datasheet_result()
    c = next(c for c in r.checks if c.name.startswith("eq. 3.9 as printed"))
    assert c.status == "differs" and abs(c.ours - 3.3 * 9.81 / (4096 * 0.3)) < 1e-12
    ds = {k: v for k, v in DATASHEET.items()}
    ds["accelerometer"] = {k: v for k, v in DATASHEET["accelerometer"].items() if k not in ("supply", "sensitivity_supply")}
    r2 = datasheet_result(ds)
    assert abs(leaf(r2.params, "sensors.accelerometer.resolution")["value"] - 0.026345) < 1e-6


def test_thesis_checks_only_when_the_campaign_asks():
    r = datasheet_result(compare_thesis=False)
    assert r.checks == []
    assert leaf(r.params, "sensors.accelerometer.resolution") == leaf(datasheet_result().params,
                                                                     "sensors.accelerometer.resolution")
    assert len(datasheet_result().checks) >= 12


def test_adc_resolution_formula():
    assert S.adc_resolution(3.3, 12, 0.002) == pytest.approx(3.3 / (4096 * 0.002))
    assert S.adc_resolution(3.3, 12, 0.33 / 9.81) == pytest.approx(0.02395, abs=5e-6)


@pytest.mark.parametrize("axis,acc,gyr_deg", [("x", 2.1653e-6, 3.2e-3), ("y", 2.1653e-6, 3.2e-3),
                                              ("z", 8.6612e-6, 1.25e-3)])
def test_theoretical_powers_tables_3_11_3_12(axis, acc, gyr_deg):
    p = datasheet_result().params["sensors"]
    a = p["accelerometer"]["spectral_power"]["theoretical"][axis]
    g = p["gyroscope"]["spectral_power"]["theoretical"][axis]
    assert a["unit"] == "(m/s^2)^2/Hz" and g["unit"] == "(rad/s)^2/Hz"
    assert a["value"] == pytest.approx(acc, abs=0.5e-10)                 # printed to 1e-10
    assert g["value"] / DEG ** 2 == pytest.approx(gyr_deg, abs=0.5e-5)   # printed to 1e-4 / 1e-5


def test_theoretical_barometer_tables_3_14_3_15():
    p = datasheet_result().params["sensors"]["barometer"]
    assert p["spectral_power"]["theoretical"]["value"] == pytest.approx(0.5, abs=0.05)
    assert p["altitude_spectral_power"]["theoretical"]["value"] == pytest.approx(0.0032, abs=0.00005)
    assert p["spectral_power"]["theoretical"]["unit"] == "Pa^2/Hz"


def test_theoretical_rate_is_a_setting():
    # the gyro's 0.4 deg/s rms at 100 Hz gives half the 50 Hz power
    r = datasheet_result(settings={"theoretical_rate": {"value": 100, "unit": "Hz"}})
    g = r.params["sensors"]["gyroscope"]["spectral_power"]["theoretical"]["x"]["value"]
    assert g / DEG ** 2 == pytest.approx(0.16 / 100)


def test_campaign_datasheet_reproduces_the_thesis():
    import yaml

    bench = yaml.safe_load((CAMPAIGN / "bench.yaml").read_text(encoding="utf-8"))
    r = S.identify_datasheet(StageInput(bench=bench, settings=bench["settings"]["sensors"]))
    bad = [c for c in r.checks if c.status == "differs" and not c.name.startswith("eq. 3.9 as printed")]
    assert not bad, bad
    assert len([c for c in r.checks if c.status == "matches"]) >= 12


def test_datasheet_errors_name_the_key():
    bad = {**DATASHEET, "gyroscope": {"sensitivity": {"value": 2.0, "unit": "furlong"}}}
    with pytest.raises(InputError, match="unknown datasheet unit 'furlong'") as e:
        datasheet_result(bad)
    assert e.value.column == "sensors.datasheet.gyroscope.sensitivity"
    with pytest.raises(InputError, match="not a V/\\(rad/s\\) unit"):
        datasheet_result({**DATASHEET, "gyroscope": {"sensitivity": {"value": 2.0, "unit": "mV"}}})
    assert S.identify_datasheet(StageInput(bench={})).skipped


# ------------------------------------------------------------------------ conventions and statistics

def test_white_noise_round_trip_sigma_welch_allan():
    """sigma, Pow = sigma^2/f_s, Welch level 2 sigma^2/f_s and Allan N = sigma/sqrt(f_s) for white noise."""
    rng = np.random.default_rng(11)
    fs, sigma, n = 50.0, 0.3, 20000
    x = sigma * rng.standard_normal(n)
    m = NS.pooled_moments([x])
    se = NS.variance_rel_stderr(n)                       # sqrt(2/n) = 1 %
    assert m["var"] == pytest.approx(sigma ** 2, rel=4 * se)
    assert NS.white_power(m["sigma"], fs) == pytest.approx(sigma ** 2 / fs, rel=4 * se)
    f, psd, nper = NS.welch_psd([x], fs, segment_s=10)
    lvl = NS.white_level(f, psd, fs)
    # each Welch bin averages ~2*n/nper windows; the level averages many bins: error well below 5 %
    assert lvl == pytest.approx(2 * sigma ** 2 / fs, rel=0.05)
    al = NS.allan_parameters(x, fs)
    # the relative error of ADEV(1 s) from its equivalent degrees of freedom
    assert al["N"] == pytest.approx(sigma / math.sqrt(fs), rel=3 * al["N_rel_err"])
    assert al["B"] is None and "record too short" in al["B_reason"]
    assert al["K"] is None and "record too short" in al["K_reason"]


def test_allan_recovers_a_bias_random_walk_from_a_long_record():
    rng = np.random.default_rng(5)
    fs, n = 10.0, 100_000                       # 2.8 h
    N, K = 0.01, 0.002                          # units/sqrt(Hz), units/sqrt(s)
    x = N * math.sqrt(fs) * rng.standard_normal(n) + np.cumsum(rng.standard_normal(n)) * K / math.sqrt(fs)
    al = NS.allan_parameters(x, fs)
    assert al["N"] == pytest.approx(N, rel=0.1)
    assert al["K"] == pytest.approx(K, rel=0.3)
    # white + rate random walk: the flat minimum is sqrt(2 N K / sqrt(3)) at tau = sqrt(3) N / K
    assert al["B"] == pytest.approx(math.sqrt(2 * N * K / math.sqrt(3)) / 0.664, rel=0.3)


def test_pooled_moments_remove_each_segment_mean():
    a = np.array([1.0, -1.0] * 50)
    m = NS.pooled_moments([a + 10, a - 10])
    assert m["var"] == pytest.approx(200 / 198)              # sum of squares / (n - number of segments)
    assert m["n"] == 200 and m["mean"] == pytest.approx(0.0)


def test_variance_stderr_and_quantization_step():
    assert NS.variance_rel_stderr(2000) == pytest.approx(math.sqrt(2 / 2000))
    assert NS.variance_rel_stderr(1000, kurtosis=7.0) == pytest.approx(math.sqrt(6 / 1000))
    step = 0.02395
    x = np.round(np.random.default_rng(1).normal(0, 2, 500)) * step
    assert NS.quantization_step(x) == pytest.approx(step)
    assert NS.quantization_step(np.random.default_rng(1).normal(0, 1, 500)) is None


def test_altitude_through_eq_2_105():
    assert NS.altitude_from_pressure(101325.0) == pytest.approx(0.0)
    # the sketch's 44330*(1-(p/101325)^0.190295) at 100 kPa
    assert NS.altitude_from_pressure(100000.0) == pytest.approx(44330 * (1 - (100000 / 101325) ** 0.190295), rel=1e-4)
    h = 1.0
    num = (NS.altitude_from_pressure(100600 - h) - NS.altitude_from_pressure(100600 + h)) / (2 * h)
    assert NS.altitude_sensitivity(100600.0) == pytest.approx(num, rel=1e-6)


def test_heading_from_level_magnetometer():
    psi = np.radians([10.0, 100.0, -170.0])
    assert np.allclose(NS.heading_from_mag(np.cos(psi), -np.sin(psi)), psi)


# ------------------------------------------------------------------------ time base

def test_time_base_rate_gaps_jitter_and_rate_error():
    t = np.concatenate([np.arange(0, 10, 0.02), 12 + np.arange(0, 5, 0.02)])
    tb = NS.time_base(t, nominal_rate=52.0)
    assert tb["rate_hz"] == pytest.approx(50.0)
    assert tb["rate_error"] == pytest.approx(50 / 52 - 1)
    assert len(tb["gaps"]) == 1 and tb["gaps"][0]["duration_s"] == pytest.approx(2.02)
    assert tb["segments"] == [(0, 500), (500, 750)]
    assert tb["jitter_s"] == pytest.approx(0.0, abs=1e-9)
    rng = np.random.default_rng(0)
    tj = np.cumsum(0.02 + 0.001 * rng.standard_normal(1000))
    assert NS.time_base(tj)["jitter_s"] == pytest.approx(0.001, rel=0.1)
    with pytest.raises(InputError, match="time must increase"):
        NS.time_base([0.0, 0.02, 0.02, 0.04])


# ------------------------------------------------------------------------ noise stage on synthetic tables

def imu_table(sigma_acc, sigma_gyr, fs=50.0, seconds=60.0, seed=0, t0=0.0):
    rng = np.random.default_rng(seed)
    n = int(fs * seconds)
    d = {"time_s": t0 + np.arange(n) / fs}
    for k, ax in enumerate("xyz"):
        d[f"acc_{ax}_m_s2"] = sigma_acc[k] * rng.standard_normal(n) + (9.81 if ax == "z" else 0.0)
        d[f"gyro_{ax}_rad_s"] = sigma_gyr[k] * rng.standard_normal(n) + 0.01
    df = pd.DataFrame(d, index=pd.Index(np.arange(2, n + 2), name="line"))
    df.attrs = {"source": f"synthetic{seed}", "headers": {}}
    return df


def stage_input(tables: dict, conditions: dict, settings=None, kinds=None, meta=None):
    logs = {n: LogSpec(n, (kinds or {}).get(n, "imu_noise"), "csv", Path(f"{n}.csv"),
                       {"condition": conditions[n], **((meta or {}).get(n, {}))}) for n in tables}
    return StageInput(tables=tables, logs=logs, settings=settings or {},
                      bench={"sensors": {"sample_rate": 50}}, upstream={"sensors": datasheet_result()})


def test_noise_stage_recovers_known_powers_and_writes_si_params():
    sa, sg = (0.01, 0.02, 0.03), (0.001, 0.002, 0.003)
    t = {"off": imu_table(sa, sg, seed=1), "on": imu_table([10 * s for s in sa], [10 * s for s in sg], seed=2)}
    r = N.identify_noise(stage_input(t, {"off": "motors_off", "on": "motors_on"}))
    se = 3 * math.sqrt(2 / 3000)
    for cond, f in (("motors_off", 1), ("motors_on", 10)):
        for k, ax in enumerate("xyz"):
            pa = leaf(r.params, f"sensors.accelerometer.spectral_power.{cond}.{ax}")
            pg = leaf(r.params, f"sensors.gyroscope.spectral_power.{cond}.{ax}")
            assert pa["unit"] == "(m/s^2)^2/Hz" and pg["unit"] == "(rad/s)^2/Hz"
            assert pa["value"] == pytest.approx((f * sa[k]) ** 2 / 50, rel=se)
            assert pg["value"] == pytest.approx((f * sg[k]) ** 2 / 50, rel=se)
            dens = leaf(r.params, f"sensors.gyroscope.noise_density.{cond}.{ax}")["value"]
            assert dens == pytest.approx(math.sqrt(pg["value"]), rel=1e-4)
            n_allan = leaf(r.params, f"sensors.gyroscope.allan.{cond}.{ax}.N")
            assert n_allan["value"] == pytest.approx(f * sg[k] / math.sqrt(50), rel=0.25)
            assert "synthetic" not in pa
    assert set(r.figures) == {"psd_accelerometer", "allan_accelerometer", "psd_gyroscope", "allan_gyroscope"}
    # B/K are not identifiable from 60 s: reported explicitly, never NaN, and not in params
    b = r.results["noise"]["gyroscope"]["motors_off"]["x"]["allan"]
    assert b["B"] is None and b["B_reason"].startswith("record too short")
    assert "B" not in leaf(r.params, "sensors.gyroscope.allan.motors_off.x")


def test_rate_convention_thesis_vs_measured():
    t = {"c": imu_table((0.01,) * 3, (0.001,) * 3, fs=10.0, seconds=200)}
    meas = N.identify_noise(stage_input(t, {"c": "motors_off"}))
    thes = N.identify_noise(stage_input(t, {"c": "motors_off"}, settings={"rate": "thesis"}))
    fix = N.identify_noise(stage_input(t, {"c": "motors_off"}, settings={"rate": 25}))
    pm = leaf(meas.params, "sensors.gyroscope.spectral_power.motors_off.x")["value"]
    pt = leaf(thes.params, "sensors.gyroscope.spectral_power.motors_off.x")["value"]
    pf = leaf(fix.params, "sensors.gyroscope.spectral_power.motors_off.x")["value"]
    assert pm / pt == pytest.approx(5.0, rel=1e-6)       # sigma^2/10 Hz vs sigma^2/50 Hz
    assert pm / pf == pytest.approx(2.5, rel=1e-6)
    assert "f = 50 Hz" in thes.results["rate_convention"]
    assert "measured" in meas.results["rate_convention"]
    with pytest.raises(InputError, match="measured.*thesis") as e:
        N.identify_noise(stage_input(t, {"c": "motors_off"}, settings={"rate": "fast"}))
    assert e.value.column == "settings.noise.rate"


def test_gaps_split_the_record_and_short_segments_are_dropped():
    a = imu_table((0.01,) * 3, (0.001,) * 3, seconds=30, seed=3)
    b = imu_table((0.01,) * 3, (0.001,) * 3, seconds=2, seed=4, t0=40.0)          # 2 s: dropped
    c = imu_table((0.01,) * 3, (0.001,) * 3, seconds=30, seed=5, t0=50.0)
    for d, off in ((b, 10.0), (c, -10.0)):                                       # offsets between segments
        d["acc_x_m_s2"] += off
    df = pd.concat([a, b, c])
    df.index = pd.Index(np.arange(2, len(df) + 2), name="line")
    df.attrs = {"source": "gappy", "headers": {}}
    r = N.identify_noise(stage_input({"g": df}, {"g": "motors_off"}, settings={"min_segment_s": 5}))
    info = r.results["logs"]["g"]
    assert info["gaps"] == 2 and info["segments_used"] == 2 and info["segments_dropped"] == 1
    assert any("gap" in w and "nothing interpolated" in w for w in r.warnings)
    e = r.results["noise"]["accelerometer"]["motors_off"]["x"]
    assert e["n"] == 3000                                   # 2 x 30 s at 50 Hz
    assert e["sigma"] == pytest.approx(0.01, rel=0.1)       # the 10 m/s^2 offsets do not leak in


def test_rate_error_and_jitter_warnings():
    df = imu_table((0.01,) * 3, (0.001,) * 3, fs=45.0, seconds=30)
    r = N.identify_noise(stage_input({"x": df}, {"x": "motors_off"}, meta={"x": {"rate_hz": 50}}))
    assert r.results["logs"]["x"]["rate_error"] == pytest.approx(-0.1, abs=1e-9)
    assert any("differs from the declared 50 Hz" in w for w in r.warnings)
    rng = np.random.default_rng(2)
    df2 = imu_table((0.01,) * 3, (0.001,) * 3, seconds=30)
    df2["time_s"] = np.cumsum(0.02 + 0.004 * rng.uniform(-1, 1, len(df2)))
    r2 = N.identify_noise(stage_input({"x": df2}, {"x": "motors_off"}))
    assert any("jitter" in w for w in r2.warnings)


def test_condition_is_required():
    df = imu_table((0.01,) * 3, (0.001,) * 3, seconds=10)
    inp = stage_input({"x": df}, {"x": "motors_off"})
    inp.logs["x"] = LogSpec("x", "imu_noise", "csv", Path("x.csv"), {})
    with pytest.raises(InputError, match="condition") as e:
        N.identify_noise(inp)
    assert e.value.column == "logs.x.condition"


def test_quantized_counts_below_half_an_lsb_are_flagged():
    rng = np.random.default_rng(8)
    lsb = 0.4028 * DEG
    df = imu_table((0.01,) * 3, (0.001,) * 3, seconds=60)
    df["gyro_x_rad_s"] = np.round(0.2 + 0.25 * rng.standard_normal(len(df))) * lsb     # sigma ~0.35 LSB
    df["gyro_y_rad_s"] = np.round(2.0 * rng.standard_normal(len(df))) * lsb            # 2 LSB: fine
    r = N.identify_noise(stage_input({"x": df}, {"x": "motors_off"}))
    q = [c for c in r.checks if c.name.startswith("quantization")]
    assert [c.name for c in q] == ["quantization gyroscope x motors off"]
    assert q[0].status == "warning" and "not identifiable" in q[0].reason
    e = r.results["noise"]["gyroscope"]["motors_off"]
    assert e["x"]["step"] == pytest.approx(lsb) and e["x"]["sigma_lsb"] < 0.58
    # Sheppard: above 0.58 LSB the analog variance is the counts' minus LSB^2/12
    assert e["y"]["pow_analog_sheppard"] * 50 == pytest.approx(4 * lsb ** 2, rel=0.1)


def test_heading_wraps_and_barometer_altitude():
    rng = np.random.default_rng(4)
    n, fs = 3000, 10.0
    heading = np.angle(np.exp(1j * (np.pi + 0.03 * rng.standard_normal(n))))       # around +-180 deg
    comp = pd.DataFrame({"time_s": np.arange(n) / fs, "heading_rad": heading},
                        index=pd.Index(np.arange(n), name="line"))
    p = 100600 + 3.0 * rng.standard_normal(n)
    baro = pd.DataFrame({"time_s": np.arange(n) / fs, "pressure_Pa": p}, index=pd.Index(np.arange(n), name="line"))
    for d in (comp, baro):
        d.attrs = {"source": "s", "headers": {}}
    inp = stage_input({"c": comp, "b": baro}, {"c": "motors_off", "b": "motors_off"},
                      kinds={"c": "compass_noise", "b": "baro_noise"})
    r = N.identify_noise(inp)
    e = r.results["noise"]["magnetometer"]["motors_off"]["heading"]
    assert e["sigma"] == pytest.approx(0.03, rel=0.1)               # unwrapped, not ~3 rad
    assert abs(abs(e["mean"]) - math.pi) < 0.01
    h = leaf(r.params, "sensors.magnetometer.spectral_power.motors_off")
    assert h["unit"] == "rad^2/Hz" and h["value"] == pytest.approx(0.03 ** 2 / 10, rel=0.1)
    pa = leaf(r.params, "sensors.barometer.spectral_power.motors_off")["value"]
    al = leaf(r.params, "sensors.barometer.altitude_spectral_power.motors_off")["value"]
    assert al / pa == pytest.approx(NS.altitude_sensitivity(100600.0) ** 2, rel=1e-3)


# ------------------------------------------------------------------------ the default campaign's synthetic logs

@pytest.fixture(scope="module")
def campaign_noise():
    from aliv3_ident.ingest.campaign import load_campaign
    from aliv3_ident.ingest.readers import read_log
    from aliv3_ident.ingest.tables import validate

    c = load_campaign(CAMPAIGN)
    noise_logs = {n: l for n, l in c.logs.items() if l.kind in ("imu_noise", "compass_noise", "baro_noise")}
    tables = {n: validate(read_log(l), l.kind) for n, l in noise_logs.items()}
    up = S.identify_datasheet(StageInput(bench=c.bench, settings=c.settings("sensors")))
    return N.identify_noise(StageInput(tables=tables, logs=noise_logs, settings=c.settings("noise"), bench=c.bench,
                                       upstream={"sensors": up})), noise_logs


THESIS_MEASURED = [  # (results sensor, axis, condition, thesis value, factor SI -> thesis unit)
    *[("accelerometer", ax, c, v, 1.0) for c, vals in (("motors_off", (3.3103e-6, 2.7038e-6, 1.0384e-5)),
                                                        ("motors_on", (0.0212, 0.013, 0.0186)))
      for ax, v in zip("xyz", vals)],
    *[("gyroscope", ax, c, v, 1 / DEG ** 2) for c, vals in (("motors_off", (3.1921e-4, 6.6720e-4, 5.5948e-4)),
                                                             ("motors_on", (0.2024, 0.0799, 0.1009)))
      for ax, v in zip("xyz", vals)],
    ("magnetometer", "heading", "motors_off", 0.0023, 1 / DEG ** 2),
    ("magnetometer", "heading", "motors_on", 0.0500, 1 / DEG ** 2),
    ("barometer", "pressure", "motors_off", 0.1663, 1.0), ("barometer", "pressure", "motors_on", 0.4269, 1.0),
    ("barometer_altitude", "altitude", "motors_off", 0.0012, 1.0),
    ("barometer_altitude", "altitude", "motors_on", 0.0030, 1.0),
]


@pytest.mark.parametrize("sensor,axis,cond,thesis,fac", THESIS_MEASURED)
def test_campaign_recovers_tables_3_11_to_3_15_within_10_percent(campaign_noise, sensor, axis, cond, thesis, fac):
    """Tolerance: a sample variance has relative standard error sqrt((kurtosis - 1)/n) (sqrt(2/n) for
    Gaussian noise; larger for the near-floor quantized counts).  Every record is long enough that this
    is <= 3.4 %, so 10 % is about 3 standard errors: a correct stage passes for almost any seed, and
    an error in a conversion factor, a rate or a unit (all >= 2x, or 5 % for 20 vs 21 ms) does not."""
    r, _ = campaign_noise
    e = r.results["noise"][sensor][cond][axis]
    se = NS.variance_rel_stderr(e["n"], e["kurtosis"])
    assert 3 * se <= 0.10, f"record too short for a 10 % tolerance: stderr {se:.3f} (n = {e['n']})"
    assert e["rate_used_hz"] == 50.0                    # settings.noise.rate: thesis
    ours = e["pow"] * fac
    assert ours == pytest.approx(thesis, rel=0.10)


def test_campaign_marks_synthetic_and_reports_quantization(campaign_noise):
    r, logs = campaign_noise
    assert all(l.meta.get("synthetic") is True and l.meta.get("generator") == "make_noise_logs.py"
               and isinstance(l.meta.get("seed"), int) for l in logs.values())
    assert any(w.startswith("SYNTHETIC noise logs") for w in r.warnings)
    leafv = leaf(r.params, "sensors.gyroscope.spectral_power.motors_off.x")
    assert leafv["synthetic"] is True and "SYNTHETIC" in leafv["note"]
    flagged = {c.name for c in r.checks if c.name.startswith("quantization")}
    assert {"quantization gyroscope x motors off", "quantization gyroscope y motors off",
            "quantization gyroscope z motors off"} <= flagged
    assert not any(c.name.startswith("quantization") and "motors on" in c.name for c in r.checks)
    # the 18 table checks are a round trip of the generator, never reported as a measurement that "matches"
    table = [c for c in r.checks if c.name.startswith("Table 3.1")]
    assert len(table) == 18
    assert all(c.status == "info" and c.name.endswith("(round trip)") and "not a measurement" in c.reason
               and "make_noise_logs.py" in c.reason for c in table)
    # the echo of the typed PWM command is skipped and its 500 ms passes split the motors-on logs
    info = r.results["logs"]["noise_imu_motors_on"]
    assert info["skipped_lines"] == 9 + 2 and info["gaps"] == 5 and info["time_synthesized"]


def test_generator_rewrites_the_committed_logs_identically(tmp_path):
    subprocess.run([sys.executable, str(CAMPAIGN / "make_noise_logs.py"), "--out", str(tmp_path)], check=True,
                   capture_output=True)
    names = sorted(p.name for p in tmp_path.glob("*.log"))
    assert names == sorted(p.name for p in CAMPAIGN.glob("noise_*.log")) and len(names) == 6
    for n in names:
        assert (tmp_path / n).read_bytes() == (CAMPAIGN / n).read_bytes(), n
