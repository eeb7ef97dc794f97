"""Tilt-rotor closed loop (LQR over rotor speeds and tilt, Kalman filter with GPS) and the stage result."""
import dataclasses

import pytest
from matplotlib.figure import Figure

from sim.tilt.model import TiltModel
from sim.tilt.control import design_tilt, run_tilt_scenario
from sim.stages.tilt import LIMITS, scenario_metrics, tilt_stage


@pytest.fixture(scope="module")
def stage(veh):
    return tilt_stage(veh)


def test_stage_shape(stage):
    assert set(stage) == {"results", "checks", "figures", "tables", "warnings"}
    r = stage["results"]["tilt"]
    assert (r["controllability_rank"], r["observability_rank"]) == (12, 12)
    assert (r["rotor_only_controllability_rank"], r["rotor_only_observability_rank"]) == (10, 8)
    assert set(r["scenarios"]) == {"yaw_step", "forward", "position_hold"}
    assert len(stage["figures"]) == 3 and all(isinstance(f, Figure) for f in stage["figures"].values())
    for c in stage["checks"]:
        assert c["status"] in ("matches", "differs", "warning", "info")
        assert c["thesis"] is None or isinstance(c["thesis"], (int, float))
    # the thesis prints the trim formulas, not numbers: the evaluated closed form is in the reason only
    trims = [c for c in stage["checks"] if c["name"].startswith("trim ")]
    assert trims and all(c["thesis"] is None for c in trims)
    assert all("closed form" in c["reason"] for c in trims if c["status"] != "info")
    assert any("assumed" in w for w in stage["warnings"])


@pytest.mark.parametrize("name", ["yaw_step", "forward", "position_hold"])
def test_scenario_meets_its_limit(stage, name):
    m = stage["results"]["tilt"]["scenarios"][name]
    for k, lim in LIMITS[name].items():
        assert m[k] < lim, (k, m[k])
    assert m["pass"]


def test_yaw_is_done_by_tilting(stage):
    m = stage["results"]["tilt"]["scenarios"]["yaw_step"]
    assert abs(m["final_yaw_deg"] - 30.0) < 2.0


def test_plant_with_flipped_tilt_fails_the_forward_limit(veh):
    """A controller designed on the right model, flown on a plant whose tilt sign is flipped, fails."""
    d = design_tilt(veh)
    wrong = dataclasses.replace(d, model=TiltModel(veh, sign=-1.0))
    m = scenario_metrics(run_tilt_scenario(wrong, "forward", duration=6.0))
    assert not m["pass"]


def test_no_tilt_block_skips_the_stage(veh):
    """Without vehicle.tilt (Vehicle.tilt None) there is nothing to tilt: skipped, not default geometry."""
    from sim.stages.tilt import NO_TILT

    assert veh.tilt is not None                       # the ALIV3 fixture has its swivel arms
    out = tilt_stage(veh.replace(tilt=None))
    assert out == {"skipped": NO_TILT} and "no vehicle.tilt" in NO_TILT


def test_rank_checks_without_compare_thesis(veh, stage):
    off = tilt_stage(veh, settings={"scenarios": ["forward"]}, compare_thesis=False)
    assert [c["name"] for c in stage["checks"] if c["thesis"] is not None] == [
        "controllability rank, rotor speeds only", "observability rank, thesis outputs"]
    assert all(c["thesis"] is None for c in off["checks"])
    by = {c["name"]: c for c in off["checks"]}
    assert by["controllability rank, rotor speeds only"]["ours"] == 10      # 4.1.2: rank 10 without tilting
