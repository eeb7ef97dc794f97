"""bench.yaml's compare_thesis reaches the simulator stages through the runner's adapters."""
import yaml

from aliv3_ident.core.results import StageInput, StageResult
from aliv3_ident.pipeline import simulator


def test_adapters_pass_compare_thesis(params_path):
    tree = yaml.safe_load(params_path.read_text(encoding="utf-8"))
    for name in ("linearize", "control"):
        on = StageResult.coerce(getattr(simulator, name)(StageInput(params=tree, bench={"compare_thesis": True})))
        off = StageResult.coerce(getattr(simulator, name)(StageInput(params=tree, bench={})))
        assert any(c.thesis is not None for c in on.checks), name
        assert off.checks and all(c.thesis is None for c in off.checks), name


def test_tilt_skipped_without_vehicle_tilt(params_path):
    tree = yaml.safe_load(params_path.read_text(encoding="utf-8"))
    assert "tilt" in tree["vehicle"]
    del tree["vehicle"]["tilt"]
    res = StageResult.coerce(simulator.tilt(StageInput(params=tree, bench={"compare_thesis": True})))
    assert res.skipped == "the vehicle has no tilting rotors (no vehicle.tilt in bench.yaml)"
