"""The verdict can fail for a wrong model, and no perturbed model crashes the simulator stages.

End to end (slow): copies of the default campaign with the vehicle mass doubled, or with every
thrust reading halved, give FAIL under ``validate --strict`` (exit 3) naming thrust_to_weight; one
with rotor 1's arm shortened gives FAIL naming the infeasible hover trim and the LQR that could not
be designed (never exit 2, which is for bad input).
Property test: random perturbations of the identified parameters (mass, K_T, K_Q, inertias
+-30 %, motor lines, spins, rotor positions) always end in a verdict or a bad-input error.
"""

from __future__ import annotations

import copy
import csv
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

from campaign_helpers import ROOT, THESIS_CAMPAIGN

FAST = {"montecarlo": {"n": 8, "duration_s": 12.0},
        "realistic": {"n_seeds": 1, "compare_variants": False, "compare_height": False, "duration_s": 8.0,
                      "ic_duration_s": 12.0}}


def _fast_copy(tmp_path, name="camp"):
    """A copy of the default campaign whose Monte Carlo and realistic loop are small (same checks)."""
    camp = tmp_path / name
    shutil.copytree(THESIS_CAMPAIGN, camp)
    bench = yaml.safe_load((camp / "bench.yaml").read_text(encoding="utf-8"))
    for stage, kv in FAST.items():
        bench.setdefault("settings", {}).setdefault(stage, {}).update(kv)
    (camp / "bench.yaml").write_text(yaml.safe_dump(bench, sort_keys=False), encoding="utf-8")
    return camp


def _validate(camp, out):
    p = subprocess.run([sys.executable, str(ROOT / "pipeline.py"), "validate", "--strict", "--campaign", str(camp),
                        "--out", str(out), "-q"], capture_output=True, text=True, cwd=ROOT)
    res = json.loads((out / "stages" / "validate" / "result.json").read_text())["results"] if p.returncode in (0, 3) \
        else None
    return p, res


@pytest.mark.slow
def test_doubled_mass_fails_naming_thrust_to_weight(tmp_path):
    camp = _fast_copy(tmp_path)
    bench = yaml.safe_load((camp / "bench.yaml").read_text(encoding="utf-8"))
    assert bench["vehicle"]["mass"]["value"] == 1.903
    bench["vehicle"]["mass"]["value"] = 3.806
    (camp / "bench.yaml").write_text(yaml.safe_dump(bench, sort_keys=False), encoding="utf-8")
    p, res = _validate(camp, tmp_path / "out")
    assert p.returncode == 3, p.stderr
    assert res["verdict"] == "FAIL" and "thrust_to_weight" in res["failed"]
    assert res["criteria"]["thrust_to_weight"]["value"] == pytest.approx(0.734, abs=0.005)


@pytest.mark.slow
def test_halved_thrust_readings_fail_naming_thrust_to_weight(tmp_path):
    camp = _fast_copy(tmp_path)
    path = camp / "pwm_rpm_per_volt.csv"
    rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines(), delimiter=";"))
    col = next(i for i, h in enumerate(rows[0]) if h.lower().startswith("thrust"))
    for r in rows[1:]:
        if r[col].strip() not in ("", "-"):
            r[col] = f"{float(r[col].replace(',', '.')) / 2:.4f}".replace(".", ",")
    path.write_text("\n".join(";".join(r) for r in rows) + "\n", encoding="utf-8")
    p, res = _validate(camp, tmp_path / "out")
    assert p.returncode == 3, p.stderr
    assert res["verdict"] == "FAIL" and "thrust_to_weight" in res["failed"]


@pytest.mark.slow
def test_shortened_arm_fails_naming_the_trim_and_the_lqr_never_exit_2(tmp_path):
    """Rotor 1 at x = 0.27 m (rotor 3 at -0.30 m): rotors 1 and 3 hover at zero thrust, below the dead zone,
    and the 12-state LQR cannot be designed; the verdict FAILs (exit 3) naming both, not exit 2."""
    camp = _fast_copy(tmp_path)
    bench = yaml.safe_load((camp / "bench.yaml").read_text(encoding="utf-8"))
    assert bench["vehicle"]["rotors"]["1"]["position"] == [0.30, 0.0, 0.0]
    assert bench["vehicle"]["rotors"]["3"]["position"] == [-0.30, 0.0, 0.0]
    bench["vehicle"]["rotors"]["1"]["position"] = [0.27, 0.0, 0.0]
    (camp / "bench.yaml").write_text(yaml.safe_dump(bench, sort_keys=False), encoding="utf-8")
    p, res = _validate(camp, tmp_path / "out")
    assert p.returncode == 3, p.stderr
    assert res["verdict"] == "FAIL" and {"hover_trim", "controller_design"} <= set(res["failed"])
    ht = res["criteria"]["hover_trim"]
    assert ht["group"] == "feasibility" and ht["rotors_outside"] == ["1", "3"]
    assert all(v < 950 for k, v in enumerate(ht["value"]) if k in (0, 2))        # the dead zone (bench.yaml)
    assert "control: 12-state LQR" in res["criteria"]["controller_design"]["why"]


# ------------------------------------------------------------------------- property test
@pytest.fixture(scope="module")
def nominal_tree(default_outputs):
    return yaml.safe_load((default_outputs / "params.yaml").read_text())


def _scale(tree, dotted, f):
    node = tree
    for part in dotted.split(".")[:-1]:
        node = node[part]
    leaf = node[dotted.split(".")[-1]]
    if isinstance(leaf, dict) and isinstance(leaf.get("value"), (int, float)):
        leaf["value"] = float(leaf["value"]) * f


def _perturb(tree, rng):
    t = copy.deepcopy(tree)
    for key in ("vehicle.mass", "vehicle.inertia.Ixx", "vehicle.inertia.Iyy", "vehicle.inertia.Izz",
                "propeller.C_T", "propeller.C_P", "propeller.K_T", "propeller.K_Q"):
        try:
            _scale(t, key, float(rng.uniform(0.7, 1.3)))
        except (KeyError, TypeError):
            pass
    for m, mot in (t.get("motors") or {}).items():
        line = mot.get("rpm_per_volt") or {}
        for k in ("slope", "intercept"):
            if isinstance(line.get(k), dict):
                line[k]["value"] = float(line[k]["value"]) * float(rng.uniform(0.9, 1.1))
        sp = mot.get("spin")
        if isinstance(sp, dict) and rng.random() < 0.3:
            sp["value"] = {"cw": "ccw", "ccw": "cw"}.get(sp.get("value"), sp.get("value"))
        pos = mot.get("position")
        if isinstance(pos, dict) and isinstance(pos.get("value"), list):
            pos["value"] = [float(v) * float(rng.uniform(0.7, 1.3)) for v in pos["value"]]
    return t


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_perturbed_parameters_end_in_a_verdict_or_a_bad_input_error(nominal_tree, seed):
    from aliv3_ident.core.errors import InputError
    from aliv3_ident.core.results import StageInput, StageResult
    from aliv3_ident.pipeline import simulator

    tree = _perturb(nominal_tree, np.random.default_rng(seed))
    fast = {"realistic": {"n_seeds": 1, "compare_variants": False, "compare_height": False, "duration_s": 8.0,
                          "ic_duration_s": 12.0},
            "montecarlo": {"n": 6, "duration_s": 12.0, "progress": False}}
    up = {}
    try:
        for name in ("linearize", "control", "realistic", "montecarlo"):
            inp = StageInput(params=tree, settings=dict(fast.get(name, {})), upstream=dict(up))
            up[name] = StageResult.coerce(getattr(simulator, name)(inp))
        res = StageResult.coerce(simulator.validate(StageInput(upstream=up)))
    except InputError:
        return                                    # a clear bad-input error is an allowed ending
    assert res.skipped or res.results["verdict"] in ("PASS", "FAIL")


# ------------------------------------------------------------- corruptions the fit cannot see
def _swap_rotor_key(key, a, b):
    def f(bench):
        r = bench["vehicle"]["rotors"]
        assert r[a][key] != r[b][key]
        r[a][key], r[b][key] = r[b][key], r[a][key]
    return f


def _scale_a5(column, factor):
    def f(camp):
        path = camp / "pwm_rpm_per_volt.csv"
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines(), delimiter=";"))
        col = next(i for i, h in enumerate(rows[0]) if h.lower().startswith(column))
        for r in rows[1:]:
            if r[col].strip() not in ("", "-"):
                r[col] = f"{float(r[col].replace(',', '.')) * factor:.4f}".replace(".", ",")
        path.write_text("\n".join(";".join(r) for r in rows) + "\n", encoding="utf-8")
    return f


@pytest.mark.slow
@pytest.mark.parametrize("case, bench_edit, file_edit, criterion, motors", [
    ("rotors 2 and 4 mirrored", _swap_rotor_key("position", "2", "4"), None, "motor_test_position", ["2", "4"]),
    ("spins of 1 and 2 exchanged", _swap_rotor_key("spin", "1", "2"), None, "motor_test_spin", ["1", "2"]),
    ("every current x3 (K_Q x3)", None, _scale_a5("current", 3.0), "endurance", None),
    ("every thrust x1.3 (K_T x1.3)", None, _scale_a5("thrust", 1.3), "motor_test_magnitude", ["1", "2", "3", "4"]),
])
def test_corruption_fails_naming_the_criterion_and_its_bench_test(tmp_path, case, bench_edit, file_edit, criterion,
                                                                   motors):
    camp = _fast_copy(tmp_path)
    if bench_edit:
        bench = yaml.safe_load((camp / "bench.yaml").read_text(encoding="utf-8"))
        bench_edit(bench)
        (camp / "bench.yaml").write_text(yaml.safe_dump(bench, sort_keys=False), encoding="utf-8")
    if file_edit:
        file_edit(camp)
    p, res = _validate(camp, tmp_path / "out")
    assert p.returncode == 3, p.stderr
    assert res["verdict"] == "FAIL" and criterion in res["failed"], (case, res["verdict_summary"])
    c = res["criteria"][criterion]
    assert c["bench_test"] and abs(c["value"]) > c["limit"]
    if motors:
        assert c["failed_motors"] == motors and "motor " + ", ".join(motors) in c["bench_test"]
    assert any(line.startswith(f"failed {criterion}:") and "repeat:" in line for line in res["failed_lines"])
