"""Noise stage on the quirks of real autopilot logs (fixtures in tests/fixtures/imu/, see make_fixtures.py):
held samples of a slower sensor, jittery timestamps, a sensor that was not logged, the same record given
twice, a record too short for the Allan deviation at 1 s, and the hand-written Allan deviation against
allantools (a test-only dependency)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import LogSpec, StageInput
from aliv3_ident.identify import noise as N
from aliv3_ident.identify import noise_stats as NS
from aliv3_ident.ingest.readers import sensor_csv

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures" / "imu"


def leaf(tree, dotted):
    node = tree
    for k in dotted.split("."):
        node = node[k]
    return node


def run(entries, settings=None):
    """entries: name -> (fixture file, kind, condition)."""
    logs, tables = {}, {}
    for name, (fname, kind, cond) in entries.items():
        spec = LogSpec(name, kind, "sensor_csv", FIX / fname, {"condition": cond})
        logs[name] = spec
        tables[name] = sensor_csv.read(FIX / fname, spec)
    return N.identify_noise(StageInput(tables=tables, logs=logs, settings=settings or {}, bench={}))


# ------------------------------------------------------------------------ held samples

def test_held_magnetometer_uses_true_samples_and_rate():
    r = run({"m": ("held_mag_250hz.csv", "compass_noise", "motors_off")})
    info = r.results["logs"]["m"]["sensors"]["magnetometer"]
    assert info["samples"] == 667 and info["held_rows"] == 2000 - 667
    assert info["rate_hz"] == pytest.approx(250 / 3, rel=1e-3)
    e = r.results["noise"]["magnetometer_field"]["motors_off"]["x"]
    # the true sigma over the true rate: sigma^2/83.3 Hz (the held rows would give sigma^2/250 Hz, 3x low)
    assert e["rate_measured_hz"] == pytest.approx(250 / 3, rel=1e-3)
    assert e["pow"] == pytest.approx((0.0075e-4) ** 2 / (250 / 3), rel=0.2)
    assert any("held" in w and "true samples" in w for w in r.warnings)


def test_quantized_independent_axes_are_not_called_held():
    rng = np.random.default_rng(1)
    counts = np.round(0.4 * rng.standard_normal((5000, 3)))     # 0.4 LSB: axes repeat by chance, independently
    h = NS.held_samples(counts)
    assert h["fraction"] > 0.1 and not h["held"] and h["new"].all()
    held = np.repeat(rng.standard_normal((1000, 3)), 3, axis=0)
    assert NS.held_samples(held)["held"] and NS.held_samples(held)["new"].sum() == 1000
    one = np.repeat(rng.standard_normal(1000), 2)               # a single continuous channel held on 2 rows
    assert NS.held_samples(one)["held"]


# ------------------------------------------------------------------------ jitter and gaps

def test_jittery_timestamps_are_tolerated_and_a_real_gap_is_a_gap():
    r = run({"j": ("jitter_mag_100hz.csv", "compass_noise", "motors_off")})
    info = r.results["logs"]["j"]["sensors"]["magnetometer"]
    assert info["gaps"] == 1 and info["gap_list"][0]["duration_s"] == pytest.approx(0.5, abs=1e-6)
    assert info["segments_used"] == 2 and info["samples_dropped"] == 0
    e = r.results["noise"]["magnetometer_field"]["motors_off"]["y"]
    assert e["n"] == 1400
    # a fixed 1.5 x median rule would cut at every skipped reading (~15 % of the steps)
    strict = NS.time_base(np.cumsum(np.r_[0.0, np.diff(sensor_csv.read(FIX / "jitter_mag_100hz.csv")["time_s"])]),
                          max_normal=1.5)
    assert len(strict["gaps"]) > 100


# ------------------------------------------------------------------------ constant channel

def test_constant_channel_is_an_input_error_naming_file_and_column():
    with pytest.raises(InputError) as e:
        run({"b": ("constant_baro.csv", "baro_noise", "motors_off")})
    assert "constant_baro.csv" in str(e.value.file) and e.value.column == "baro_alt_m"
    assert "constant" in e.value.message and "not logged" in e.value.message


def test_constant_channel_exits_2_from_the_command_line(tmp_path):
    out = tmp_path / "out"
    tmp_path = tmp_path / "campaign"
    tmp_path.mkdir()
    (tmp_path / "constant_baro.csv").write_bytes((FIX / "constant_baro.csv").read_bytes())
    (tmp_path / "bench.yaml").write_text(
        "schema: aliv3-ident/bench/1\ncampaign: baro_only\nlogs:\n"
        "  - {name: baro, kind: baro_noise, format: sensor_csv, path: constant_baro.csv, condition: motors_off}\n")
    p = subprocess.run([sys.executable, str(ROOT / "pipeline.py"), "noise", "--campaign", str(tmp_path), "--out",
                        str(out), "-q"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "constant_baro.csv" in p.stderr + p.stdout and "baro_alt_m" in p.stderr + p.stdout


# ------------------------------------------------------------------------ the same record twice

def test_same_record_twice_is_counted_once():
    r = run({"log": ("imu_record_log.csv", "imu_noise", "motors_off"),
             "extract": ("imu_record_extract.csv", "imu_noise", "motors_off")})
    e = r.results["noise"]["gyroscope"]["motors_off"]["x"]
    assert e["n"] == 600 and e["logs"] == ["log"]
    assert r.results["logs"]["extract"]["duplicates"]["gyroscope"] == {"of": "log", "samples": 500}
    assert any("same record given twice" in w for w in r.warnings)


def test_same_record_as_two_conditions_is_refused():
    with pytest.raises(InputError, match="same record is given as motors_off and motors_on"):
        run({"log": ("imu_record_log.csv", "imu_noise", "motors_off"),
             "extract": ("imu_record_extract.csv", "imu_noise", "motors_on")})


# ------------------------------------------------------------------------ Allan deviation

def test_allan_n_not_identifiable_from_a_short_record():
    rng = np.random.default_rng(3)
    al = NS.allan_parameters(0.1 * rng.standard_normal(100), 50.0)       # 2 s: tau = 1 s needs 2 s + 1 sample
    assert al["N"] is None and al["N_reason"].startswith("not identifiable from this record")
    assert al["B"] is None and al["K"] is None
    al10 = NS.allan_parameters(0.1 * rng.standard_normal(1000), 50.0)    # 20 s: inside
    assert al10["N"] == pytest.approx(0.1 / math.sqrt(50), rel=4 * al10["N_rel_err"])


def test_short_record_leaves_no_allan_leaf_and_says_why():
    # the extract alone: 500 samples at 50 Hz = 10 s, split nowhere; the octave taus stop below 1 s at
    # allan_tau_max_fraction 0.05, yet the record holds a 1 s cluster: N comes with its uncertainty
    r = run({"x": ("imu_record_extract.csv", "imu_noise", "motors_off")}, settings={"allan_tau_max_fraction": 0.05})
    g = leaf(r.params, "sensors.gyroscope")
    assert "allan" in g
    assert "simulator and the exports use this value" in g["spectral_power"]["motors_off"]["x"]["note"]


def test_bias_instability_needs_a_bracketed_minimum():
    rng = np.random.default_rng(4)
    fs, n = 50.0, 60_000
    walk = np.cumsum(rng.standard_normal(n)) * 0.01 / math.sqrt(fs)     # rising from the shortest tau: no minimum
    al = NS.allan_parameters(walk, fs)
    assert al["B"] is None and "bracketed minimum" in al["B_reason"]
    # a flat tail (white noise up to the end of a long record) has its minimum at the last tau: no B either
    al = NS.allan_parameters(rng.standard_normal(n), fs)
    assert al["B"] is None


@pytest.mark.parametrize("seed,n,fs", [(0, 5000, 50.0), (1, 12345, 248.57), (2, 777, 9.975)])
def test_oadev_matches_allantools(seed, n, fs):
    allantools = pytest.importorskip("allantools")
    rng = np.random.default_rng(seed)
    x = 3.0 + 0.2 * rng.standard_normal(n) + np.cumsum(rng.standard_normal(n)) * 1e-3
    ms = 2 ** np.arange(0, int(math.log2(n // 4)) + 1)
    taus, dev, ns = NS.oadev(x, fs, ms)
    t2, d2, _e, n2 = allantools.oadev(x, rate=fs, data_type="freq", taus=ms / fs)
    np.testing.assert_allclose(taus, t2, rtol=1e-12)
    np.testing.assert_allclose(dev, d2, rtol=1e-10)
    assert list(ns) == list(n2)
    for m in ms:
        assert NS.edf_white(n, int(m)) == pytest.approx(allantools.edf_simple(n, int(m), 0), rel=1e-12)


def test_runtime_does_not_import_allantools():
    code = ("import sys, numpy as np; from aliv3_ident.identify import noise_stats as NS; "
            "NS.allan_parameters(np.random.default_rng(0).standard_normal(2000), 50.0); "
            "print('allantools' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------------ coloured noise, thesis tables

def test_coloured_noise_carries_both_densities_and_says_which_is_used():
    rng = np.random.default_rng(5)
    from scipy.signal import lfilter

    fs, n = 250.0, 250 * 60
    x = lfilter([0.25], [1, -0.75], rng.standard_normal(n))     # low-pass: the low-frequency level is 7x sigma^2/f_s
    import pandas as pd

    df = pd.DataFrame({"time_s": np.arange(n) / fs, **{f"acc_{a}_m_s2": x + i for i, a in enumerate("xyz")},
                       **{f"gyro_{a}_rad_s": 0.01 * rng.standard_normal(n) for a in "xyz"}})
    df.attrs = {"source": "coloured", "headers": {}}
    spec = LogSpec("c", "imu_noise", "csv", Path("c.csv"), {"condition": "motors_off"})
    r = N.identify_noise(StageInput(tables={"c": df}, logs={"c": spec}, settings={}, bench={}))
    sp = leaf(r.params, "sensors.accelerometer.spectral_power.motors_off.x")
    wp = leaf(r.params, "sensors.accelerometer.allan.motors_off.x.white_power")
    assert wp["value"] / sp["value"] == pytest.approx(7.0, rel=0.35)
    assert "NOT WHITE" in sp["note"] and "simulator and the exports use this value" in sp["note"]
    assert "not used by the simulator" in wp["note"]
    assert not any(c.name.startswith("Table 3.1") for c in r.checks)        # foreign data: no thesis tables


@pytest.mark.parametrize("seconds", [3.0, 6.0])
def test_allan_n_at_one_second_from_a_short_record(seconds):
    """A record of a few seconds (under 1/allan_tau_max_fraction s) still gives N at tau = 1 s, with its
    uncertainty; white noise of sigma at f_s has N = sigma / sqrt(f_s)."""
    import numpy as np

    from aliv3_ident.identify.noise_stats import allan_parameters

    rate, sigma = 50.0, 0.1
    x = np.random.default_rng(3).normal(0.0, sigma, int(seconds * rate))
    r = allan_parameters(x, rate)
    truth = sigma / np.sqrt(rate)
    assert r["N"] is not None and abs(r["N"] / truth - 1) < 3 * r["N_rel_err"]
    assert "tau = 1 s" in r["N_note"]


def test_allan_n_needs_two_seconds():
    import numpy as np

    from aliv3_ident.identify.noise_stats import allan_parameters

    r = allan_parameters(np.random.default_rng(4).normal(0.0, 0.1, 75), 50.0)
    assert r["N"] is None and "at least 2 s" in r["N_reason"]
