"""Inertia (thesis 3.1.2): Table 3.1 from Table A.1, the method on synthetic truth, the trace fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from aliv3_ident.identify import inertia as mp
from campaign_helpers import write_campaign


def test_table_3_1_from_the_raw_table(thesis_campaign, tmp_path, cli):
    out = tmp_path / "out"
    code, stdout, err = cli("inertia", "--campaign", thesis_campaign, "--out", out)
    assert code == 0, err
    r = __import__("json").loads((out / "stages" / "inertia" / "result.json").read_text())
    veh = r["results"]["vehicle_kg_m2"]
    # computed from Table A.1's A0, A1, T (not its printed I row): docs/thesis_errata.md E4
    assert r["results"]["total_from"] == "recomputed"
    assert veh["x"] == pytest.approx(0.03651, abs=5e-6)
    assert veh["y"] == pytest.approx(0.02634, abs=5e-6)
    assert veh["z"] == pytest.approx(0.05063, abs=5e-6)
    # the printed totals and Table 3.1 are comparisons, matched within the propagated stderr
    by = {c["name"]: c for c in r["checks"]}
    for ax, printed in (("x", 0.0367), ("y", 0.0262), ("z", 0.0504)):
        c = by[f"Table 3.1 I{ax}{ax} computed from A0, A1, T"]
        assert c["thesis"] == printed and c["status"] == "matches" and "standard error" in c["reason"]
    for setup, printed in (("structure", 0.0841), ("x", 0.1208), ("y", 0.1103), ("z", 0.1345)):
        c = by[f"A.1 I total ({setup}) from its own A0, A1, T"]
        assert c["thesis"] == printed and c["status"] == "matches" and "standard error" in c["reason"]
    # the rig inconsistency of Table A.1 is reported, not silent
    assert any("dT1 + dT2" in w and "3.86" in w for w in r["warnings"])
    # the recomputed inertias differ from Table 3.1 by less than their propagated standard error
    rec, se = r["results"]["vehicle_recomputed_kg_m2"], r["results"]["stderr_kg_m2"]
    for ax, thesis in (("x", 0.0367), ("y", 0.0262), ("z", 0.0504)):
        assert abs(rec[ax] - thesis) < se[ax]
        assert 1e-4 < se[ax] < 1e-3


def test_show_inertia_keys(default_outputs, cli):
    out = default_outputs                    # the session's full run of the default campaign (read only)
    from campaign_helpers import THESIS_CAMPAIGN

    for key, computed in (("Ixx", 0.03651), ("Iyy", 0.02634), ("Izz", 0.05063)):
        code, s, _ = cli("show", f"vehicle.inertia.{key}", "--campaign", THESIS_CAMPAIGN, "--out", out)
        assert code == 0 and float(s) == pytest.approx(computed, abs=5e-6)
    p = yaml.safe_load((out / "params.yaml").read_text())
    assert p["vehicle"]["mass"]["value"] == 1.903
    assert p["vehicle"]["mass"]["stderr"] == pytest.approx(0.0003)   # passed through from bench.yaml
    assert p["vehicle"]["inertia"]["Ixx"]["stage"] == "inertia" and p["vehicle"]["inertia"]["Ixx"]["stderr"] > 0
    assert not p["vehicle"]["inertia"]["Ixx"].get("derived")


def test_printed_totals_option_is_flagged_derived(thesis_campaign, tmp_path, cli):
    bench = thesis_campaign / "bench.yaml"
    text = bench.read_text()
    assert "    prism_inertia_kg_m2: 0.0051\n" in text
    bench.write_text(text.replace("    prism_inertia_kg_m2: 0.0051\n",
                                  "    prism_inertia_kg_m2: 0.0051\n    total_from: printed\n"))
    out = tmp_path / "out"
    assert cli("params", "--campaign", thesis_campaign, "--out", out)[0] == 0
    ixx = yaml.safe_load((out / "params.yaml").read_text())["vehicle"]["inertia"]["Ixx"]
    assert ixx["value"] == pytest.approx(0.0367, abs=1e-9)
    assert ixx["derived"] is True and "0.0367" in ixx["note"]


def _synthetic_measurements(k, inertias, zeta=0.02):
    """Free-oscillation (A0, A1, T) of bodies of known inertia on a rig of stiffness k."""
    meas = {}
    for name, i in inertias.items():
        wn = math.sqrt(k / i)
        gamma = zeta * wn
        wd = math.sqrt(wn ** 2 - gamma ** 2)
        T = 2 * math.pi / wd
        meas[name] = (0.6, 0.6 * math.exp(-gamma * T), T)
    return meas


def test_method_recovers_known_inertias():
    k, rig = 0.25, 0.09
    truth = {"x": 0.04, "y": 0.03, "z": 0.055}
    meas = _synthetic_measurements(k, {"prism": 0.0051, "rig": rig, **{a: rig + v for a, v in truth.items()}})
    out = mp.vehicle_inertias(meas, 0.0051)
    assert out["k"] == pytest.approx(k, rel=1e-12)
    for a, v in truth.items():
        assert out["vehicle"][a] == pytest.approx(v, rel=1e-10)


def test_propagated_stderr_matches_monte_carlo():
    meas = {"prism": (0.589, 0.349, 0.95), "rig": (0.698, 0.436, 3.86), "x": (0.589, 0.3185, 4.63)}
    sd = {"A": math.radians(1) / math.sqrt(12), "T": 0.01 / math.sqrt(12)}
    se = mp.propagate(meas, 0.0051, sd)["x"]
    rng = np.random.default_rng(0)
    draws = []
    for _ in range(4000):
        m = {s: (a0 + rng.normal(0, sd["A"]), a1 + rng.normal(0, sd["A"]), t + rng.normal(0, sd["T"]))
             for s, (a0, a1, t) in meas.items()}
        draws.append(mp.vehicle_inertias(m, 0.0051)["vehicle"]["x"])
    assert np.std(draws) == pytest.approx(se, rel=0.08)  # 4000 draws: std of std ~1.1 %


def _trace_csv(i_total, k, zeta, fs=100.0, dur=30.0, noise_deg=0.05, seed=1):
    wn = math.sqrt(k / i_total)
    gamma = zeta * wn
    wd = math.sqrt(wn ** 2 - gamma ** 2)
    t = np.arange(0, dur, 1 / fs)
    rng = np.random.default_rng(seed)
    ang = 30 * np.exp(-gamma * t) * np.cos(wd * t + 0.3) + rng.normal(0, noise_deg, t.size)
    return "time [s],angle [deg]\n" + "\n".join(f"{a:.3f},{b:.4f}" for a, b in zip(t, ang)) + "\n", 2 * math.pi / wd, gamma


def test_damped_sinusoid_fit_recovers_period_and_decay():
    text, T, g = _trace_csv(0.12, 0.2246, 0.03)
    rows = [l.split(",") for l in text.splitlines()[1:]]
    t = np.array([float(r[0]) for r in rows])
    a = np.radians([float(r[1]) for r in rows])
    fit = mp.fit_damped_oscillation(t, a)
    assert fit["T"] == pytest.approx(T, rel=1e-3)
    assert fit["gamma"] == pytest.approx(g, rel=2e-2)


def test_trace_campaign_gives_known_inertia(tmp_path, cli):
    """Prism, rig and an x-axis trace as raw angle-vs-time logs: the stage recovers the known Ixx."""
    k = 0.2246
    files, logs = {}, []
    for setup, i_total in (("prism", 0.0051), ("structure", 0.0841), ("x", 0.0841 + 0.0367)):
        text, _, _ = _trace_csv(i_total, k, 0.03, fs=400.0 if setup == "prism" else 100.0,
                                dur=8.0 if setup == "prism" else 30.0)
        files[f"{setup}.csv"] = text
        logs.append({"name": setup, "kind": "inertia_trace", "format": "csv", "path": f"{setup}.csv", "setup": setup})
    camp = write_campaign(tmp_path / "camp", logs, files)
    out = tmp_path / "out"
    code, _, err = cli("params", "--campaign", camp, "--out", out)
    assert code == 0, err
    p = yaml.safe_load((out / "params.yaml").read_text())
    ixx = p["vehicle"]["inertia"]["Ixx"]
    assert ixx["value"] == pytest.approx(0.0367, abs=max(3 * ixx["stderr"], 2e-4))
    assert "Iyy" not in p["vehicle"]["inertia"]
    assert (out / "figures" / "inertia_trace_x.png").exists()


def test_trace_without_setup_is_refused(tmp_path, cli):
    text, _, _ = _trace_csv(0.1, 0.2, 0.03, dur=5.0)
    camp = write_campaign(tmp_path / "camp", [{"name": "t", "kind": "inertia_trace", "format": "csv", "path": "t.csv"}],
                          {"t.csv": text})
    code, _, err = cli("run", "--campaign", camp, "--out", tmp_path / "out")
    assert code == 2 and "logs.t.setup" in err
