"""The example campaigns data/raw/xquad_example and data/raw/hexa_example: their synthetic logs are a
round trip of a seeded generator's known truth (make_logs.py ``TRUTH``), so the identified values must
come back within tolerances set by the noise the generator injects."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from campaign_helpers import ROOT

RPM = 2 * math.pi / 60
EXAMPLES = {"xquad_example": 4, "hexa_example": 6}


def _truth(name: str) -> tuple[dict, object]:
    path = ROOT / "data" / "raw" / name / "make_logs.py"
    spec = importlib.util.spec_from_file_location(f"make_logs_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.TRUTH, mod


@pytest.fixture(scope="module", params=sorted(EXAMPLES))
def example(request, tmp_path_factory):
    """(name, TRUTH, params.yaml) of one example after ``pipeline.py params``."""
    from aliv3_ident.pipeline.cli import main

    name = request.param
    out = tmp_path_factory.mktemp(name) / "out"
    assert main(["params", "--campaign", str(ROOT / "data" / "raw" / name), "--out", str(out), "-q", "-j", "1"]) == 0
    return name, _truth(name)[0], yaml.safe_load((out / "params.yaml").read_text())


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_generator_rewrites_the_logs_identically(name, tmp_path):
    """The committed logs are exactly what the seeded generator writes (the truth is the logs' truth)."""
    _, mod = _truth(name)
    mod.main(tmp_path)
    folder = ROOT / "data" / "raw" / name
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written and all((tmp_path / f).read_bytes() == (folder / f).read_bytes() for f in written)
    bench = yaml.safe_load((folder / "bench.yaml").read_text())
    assert bench["compare_thesis"] is False and "tilt" not in bench["vehicle"]
    assert all(log["synthetic"] is True and log["generator"] == "make_logs.py" for log in bench["logs"])
    assert sorted(p.stat().st_size for p in folder.iterdir())[-1] < 10_000      # small logs


def test_mass_properties(example):
    name, t, p = example
    assert p["vehicle"]["mass"]["value"] == t["mass_kg"]
    # periods printed to 1 ms (|dT| <= 0.5 ms), amplitudes to 0.25 deg: I = k T^2 / (4 pi^2 (1 + ...)) gives
    # |dI/I| <= 2 dT/T on each total (<= 1e-3 for the prism's 0.95 s, which scales every total through k,
    # <= 3e-4 for the 3.7-5 s ones); the vehicle's I is a total minus the rig's, so its relative error is at
    # most ~(1e-3 + 2 * 3e-4 * total / I) < 0.5 %; the amplitudes move the decay term gamma^2 (< 1 % of
    # w_d^2) by < 5 %, i.e. < 0.05 %. Tolerance 1 %.
    for ax, key in (("x", "Ixx"), ("y", "Iyy"), ("z", "Izz")):
        q = p["vehicle"]["inertia"][key]
        assert q["unit"] == "kg*m^2"
        assert q["value"] == pytest.approx(t["inertia_kg_m2"][ax], rel=0.01), (name, key)


def test_rpm_per_volt_line_of_every_motor(example):
    name, t, p = example
    assert sorted(p["motors"], key=int) == [str(i) for i in range(1, EXAMPLES[name] + 1)]
    x = np.asarray(t["pwm_us"], float)
    sxx = float(((x - x.mean()) ** 2).sum())
    sd = t["rpmv_sd_rpm_V"]          # the drawn noise; printing to 0.1 rpm/V adds 0.03 (negligible)
    se_slope = sd / math.sqrt(sxx)
    se_icpt = sd * math.sqrt(1 / len(x) + x.mean() ** 2 / sxx)
    for mk, (a, b) in t["lines_rpm"].items():
        line = p["motors"][mk]["rpm_per_volt"]
        assert line["slope"]["unit"] == "rad/s/(V*us)" and line["intercept"]["unit"] == "rad/s/V"
        # OLS of the truth's line plus white noise: 4 standard errors of the known noise
        assert abs(line["slope"]["value"] / RPM - a) < 4 * se_slope, (name, mk)
        assert abs(line["intercept"]["value"] / RPM - b) < 4 * se_icpt, (name, mk)


def test_propeller_coefficients(example):
    name, t, p = example
    # per point: RPM/V noise 1/440 -> 0.23 % on w, so 0.5 % on K_T (w^2) and 0.7 % on K_Q (w^3); the thrust's
    # 1 g and the current's 0.01 A add < 0.1 %; the stage averages >= 16 points of the operating region:
    # sd <= 0.2 %; tolerances 1 % (K_T) and 1.5 % (K_Q) are > 4 sd
    assert p["propeller"]["K_T"]["value"] == pytest.approx(t["K_T"], rel=0.01)
    assert p["propeller"]["K_Q"]["value"] == pytest.approx(t["K_Q"], rel=0.015)
    assert p["propeller"]["C_T"]["value"] == pytest.approx(t["C_T"], rel=0.01)


def test_hover_per_motor(example):
    name, t, p = example
    n = EXAMPLES[name]
    weight = t["mass_kg"] * 9.81
    thrusts = [p["motors"][str(i)]["hover_thrust"] for i in range(1, n + 1)]
    assert all(q["unit"] == "N" and q["synthetic"] is True for q in thrusts)
    # a symmetric layout: the force and moment balance gives the equal share m g / n (params.yaml: 6 digits)
    for q in thrusts:
        assert q["value"] == pytest.approx(weight / n, rel=1e-5)
        assert ("least-norm" if n > 4 else "unique") in q["note"] and "equal share" in q["note"]
    assert sum(q["value"] for q in thrusts) == pytest.approx(weight, rel=1e-5)
    w_true = math.sqrt(weight / n / t["K_T"])
    v0 = 12.0                                           # bench.yaml battery.nominal_voltage
    for mk, (a, b) in t["lines_rpm"].items():
        m = p["motors"][mk]
        assert m["hover_omega"]["unit"] == "rad/s"
        assert m["hover_omega"]["value"] == pytest.approx(w_true, rel=0.005)       # half of K_T's 1 %
        pwm_true = (w_true / v0 / RPM - b) / a
        # the speed's 0.5 % moves the required RPM/V by 0.005 w/V; the line's value near its centre has
        # 4 sd = 4 * 1/sqrt(8) rpm/V
        tol = (0.005 * w_true / v0 / RPM + 4 * t["rpmv_sd_rpm_V"] / math.sqrt(len(t["pwm_us"]))) / a
        assert abs(m["hover_pwm"]["value"] - pwm_true) < tol, (name, mk)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_full_run_flies_every_rotor_and_gives_a_verdict(name, tmp_path):
    """The whole pipeline on the example: N rotors in params.yaml, the linear model and the exports, no tilt."""
    import json

    from aliv3_ident.pipeline.cli import main

    n = EXAMPLES[name]
    out = tmp_path / "out"
    assert main(["run", "--campaign", str(ROOT / "data" / "raw" / name), "--out", str(out), "-q", "-j", "1"]) == 0
    p = yaml.safe_load((out / "params.yaml").read_text())
    assert len(p["motors"]) == n and "tilt" not in p["vehicle"]

    def stage(s):
        return json.loads((out / "stages" / s / "result.json").read_text())

    lin = stage("linearize")["results"]
    assert lin["n_inputs"] == n and lin["controllability_rank"] == 12      # yaw by the spins: no ALIV3 defect
    assert stage("tilt").get("skipped", "").startswith("the vehicle has no tilting rotors")
    assert len(stage("control")["results"]["lqr6"]["K"]) == n
    assert stage("validate")["results"]["verdict"] == "PASS"
    assert not any(c.get("thesis") is not None for s in ("linearize", "control", "scenarios", "realistic")
                   for c in stage(s)["checks"])
    sdf = (out / "exports" / "gz" / name / "model.sdf").read_text()
    assert sdf.count("<joint name=\"rotor_") == n and "tilt_" not in sdf and "swivel" not in sdf
