"""Export of a campaign without a vehicle (stand-only): one warning saying so, not one per missing key."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from aliv3_ident.export import build_exports

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"


@pytest.fixture(scope="module")
def params():
    return yaml.safe_load(FIXTURE.read_text())


def _stand_only(params):
    """What a stand-only campaign's params.yaml holds: propeller, motors' RPM/V lines, no vehicle."""
    p = copy.deepcopy(params)
    for k in ("vehicle", "actuator", "sensors", "battery"):
        p.pop(k, None)
    for mo in p["motors"].values():
        for k in ("position", "spin", "hover_pwm", "hover_thrust", "hover_omega"):
            mo.pop(k, None)
    return p


def test_stand_only_export_says_once_there_is_no_vehicle(params):
    files, m, warnings = build_exports(_stand_only(params), "all")
    assert sorted(files) == ["thesis_fixture.json", "thesis_fixture_params.m"]
    assert len(warnings) == 1, warnings
    assert "no vehicle to export" in warnings[0]
    assert not any("has no '" in w or "lacks" in w or "skipped" in w for w in warnings)
    assert m.stand_only and m.rotors == []
    assert "K_T" in m.vals                            # what was identified is still exported


def test_a_vehicle_campaign_still_names_what_it_lacks(params):
    p = copy.deepcopy(params)
    del p["vehicle"]["mass"]
    files, m, warnings = build_exports(p, "all")
    assert not m.stand_only
    assert "params.yaml has no 'vehicle.mass'" in warnings
    assert not any("no vehicle to export" in w for w in warnings)


def test_stand_only_single_format_request_writes_nothing_but_says_why(params):
    files, _, warnings = build_exports(_stand_only(params), "rotorpy")
    assert files == {} and len(warnings) == 1 and "no vehicle to export" in warnings[0]
