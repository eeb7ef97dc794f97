"""An infeasible hover trim and an LQR that cannot be designed end in a FAIL criterion, never in an error.

The vehicle: the thesis fixture with rotor 1 moved from x = 0.30 m to 0.27 m (rotor 3 stays at
-0.30 m).  Balancing the pitch moment then leaves rotors 1 and 3 with (numerically) zero thrust, so
their trim PWM is where their RPM/V line gives zero speed, -intercept / slope (about 691 us and
659 us), below the 950 us dead zone; and the 12-state LQR's Riccati solution is rejected.
"""
import numpy as np
import pytest
import yaml

from sim.stages import chapter4
from sim.stages.feasibility import NOT_DESIGNED, NO_TRIM, trim_pwm_range
from sim.stages.verdict import validate_stage


@pytest.fixture(scope="module")
def short_arm(veh):
    pos = np.array(veh.rotor_positions, float)
    assert pos[0, 0] == 0.30 and pos[2, 0] == -0.30
    pos[0, 0] = 0.27
    return veh.replace(rotor_positions=pos)


@pytest.fixture(scope="module")
def lin_short(short_arm):
    return chapter4.linearize_stage(short_arm, compare_thesis=False)


def test_trim_below_the_dead_zone_names_the_rotors_and_their_pwm(short_arm, lin_short):
    trim = lin_short["results"]["trim"]
    zero_speed_pwm = -short_arm.rpmv_intercept / short_arm.rpmv_slope      # [us], omega = 0 on the line
    out = {o["rotor"]: o for o in trim["outside_pwm_range"]}
    assert set(out) == {"1", "3"}
    for rid, k in (("1", 0), ("3", 2)):
        assert out[rid]["pwm_us"] == pytest.approx(zero_speed_pwm[k], abs=0.1)
        assert out[rid]["pwm_us"] < short_arm.dead_zone and "dead zone" in out[rid]["bound"]
    assert trim["pwm_range_us"] == [short_arm.dead_zone, short_arm.pwm_max] == [950.0, 2100.0]


def test_thesis_trim_inside_the_range_and_a_low_pwm_max_caught(veh):
    # the thesis's trim PWMs (sim.plant.model.hover_trim docstring): 1632.4, 1655.1, 1617.0, 1632.9 us
    printed = np.array([1632.4, 1655.1, 1617.0, 1632.9])
    assert trim_pwm_range(veh, printed)["outside_pwm_range"] == []
    low = trim_pwm_range(veh.replace(pwm_max=1640.0), printed)["outside_pwm_range"]
    assert [o["rotor"] for o in low] == ["2"] and "pwm_max" in low[0]["bound"]
    lin = chapter4.linearize_stage(veh, compare_thesis=False)["results"]["trim"]
    assert lin["pwm_us"] == pytest.approx(printed, abs=0.1) and lin["outside_pwm_range"] == []


def test_lqr_that_cannot_be_designed_is_recorded_not_raised(short_arm):
    out = chapter4.control_stage(short_arm, compare_thesis=False)
    assert out["skipped"].startswith(NOT_DESIGNED) and "12-state LQR" in out["skipped"]
    f = out["results"]["design_failure"]
    assert (f["stage"], f["kind"]) == ("control", "LQR") and "CARE" in f["error"]


def test_no_trim_at_all_is_recorded(veh):
    pos = np.array(veh.rotor_positions, float)
    pos[0, 0] = 0.29          # rotors 1 and 3 would need negative thrust (TrimError)
    out = chapter4.linearize_stage(veh.replace(rotor_positions=pos))
    assert out["skipped"].startswith(NO_TRIM)
    assert out["results"]["design_failure"]["kind"] == "trim"


def test_verdict_fails_naming_the_trim_and_the_design(lin_short):
    failure = {"stage": "control", "kind": "LQR", "what": "12-state LQR", "error": "CARE solution rejected"}
    v = validate_stage({"trim": lin_short["results"]["trim"], "design_failures": {"control": failure}}, {},
                       skipped={"control": "could not be designed: 12-state LQR: CARE solution rejected"})
    r = v["results"]
    assert r["verdict"] == "FAIL" and {"hover_trim", "controller_design"} <= set(r["failed"])
    ht = r["criteria"]["hover_trim"]
    assert ht["group"] == "feasibility" and ht["rotors_outside"] == ["1", "3"]
    assert "rotor 1 at 690.8 us" in ht["why"] and "rotor 3 at 658.7 us" in ht["why"]
    cd = r["criteria"]["controller_design"]
    assert cd["group"] == "feasibility" and "control: 12-state LQR" in cd["why"]


def test_feasible_trim_passes(veh):
    trim = chapter4.linearize_stage(veh, compare_thesis=False)["results"]["trim"]
    r = validate_stage({"trim": trim}, {})["results"]
    assert r["criteria"]["hover_trim"]["pass"] is True and "controller_design" not in r["criteria"]


def test_adapter_turns_the_failure_into_a_verdict(params_path):
    """Through the runner's adapters: control records the failure, validate FAILs (no exception)."""
    from aliv3_ident.core.results import StageInput, StageResult
    from aliv3_ident.pipeline import simulator

    tree = yaml.safe_load(params_path.read_text(encoding="utf-8"))
    tree["motors"]["1"]["position"]["value"] = [0.27, 0.0, 0.0]
    up = {n: StageResult.coerce(getattr(simulator, n)(StageInput(params=tree, bench={})))
          for n in ("linearize", "control")}
    assert up["control"].skipped.startswith(NOT_DESIGNED) and not up["linearize"].skipped
    res = StageResult.coerce(simulator.validate(StageInput(params=tree, upstream=up)))
    r = res.results
    assert r["verdict"] == "FAIL" and {"hover_trim", "controller_design"} <= set(r["failed"])
