"""bench.yaml's JSON Schema: unknown settings keys name the closest valid key, every error at once,
and docs/bench_yaml.md documents exactly the settings keys of the schema."""
import re
import shutil
import time
from pathlib import Path

import pytest

from aliv3_ident.core.errors import InputError
from aliv3_ident.ingest.campaign import check_schema, load_bench_schema, load_campaign

ROOT = Path(__file__).resolve().parent.parent
STAND = ROOT / "tests" / "fixtures" / "stand_campaign"


def _settings_keys(schema) -> set[str]:
    out = set()

    def walk(node, prefix):
        for k, v in (node.get("properties") or {}).items():
            key = f"{prefix}.{k}"
            out.add(key)
            if v.get("type") == "object" and v.get("properties"):
                walk(v, key)
    walk(schema["properties"]["settings"], "settings")
    return out


def test_every_schema_setting_is_documented_and_vice_versa():
    keys = _settings_keys(load_bench_schema())
    doc = (ROOT / "docs" / "bench_yaml.md").read_text(encoding="utf-8")
    section = doc[doc.index("## Settings reference"):]
    documented = set(re.findall(r"^\| `(settings\.[A-Za-z0-9_.]+)`", section, flags=re.M))
    assert keys - documented == set(), "in the schema, not in docs/bench_yaml.md"
    assert documented - keys == set(), "in docs/bench_yaml.md, not in the schema"


def test_unknown_settings_key_suggests_the_closest(tmp_path):
    camp = tmp_path / "c"
    shutil.copytree(STAND, camp)
    p = camp / "bench.yaml"
    p.write_text(p.read_text().replace("plateau_settle_s: 0.5", "plateau_setle_s: 0.5"))
    with pytest.raises(InputError) as e:
        load_campaign(camp)
    assert e.value.column == "settings.motors.stand.plateau_setle_s"
    assert "did you mean 'plateau_settle_s'" in str(e.value)


def test_all_errors_in_one_message_fast():
    bench = {"settings": {"propelers": {}, "hover": {"rotors": "four"}, "motors": {"stand": {"tare": "auto", "zzz": 1}},
                          "propellers": {"mad_kk": 3, "outliers": "sometimes"}}}
    t0 = time.perf_counter()
    with pytest.raises(InputError) as e:
        check_schema(bench, "bench.yaml")
    assert time.perf_counter() - t0 < 1.0
    lines = str(e.value).splitlines()
    assert lines[0].startswith("bench.yaml: 5 errors in bench.yaml")
    assert len(lines) == 6
    text = str(e.value)
    assert "did you mean 'propellers'" in text and "did you mean 'mad_k'" in text and "'four'" in text
    assert "settings.motors.stand.zzz" in text and "'sometimes' is not one of" in text


def test_default_campaign_passes_the_schema():
    load_campaign(ROOT / "data" / "raw" / "aliv3_2013")


BLOCK_TYPOS = [
    ({"propeler": {}}, "propeler", "propeller"),
    ({"propeller": {"diamter": {"value": 10, "unit": "in"}}}, "propeller.diamter", "diameter"),
    ({"vehicle": {"mas": 1.0}}, "vehicle.mas", "mass"),
    ({"conditions": {"temprature": 290}}, "conditions.temprature", "temperature"),
    ({"battery": {"capacty": 5000}}, "battery.capacty", "capacity"),
    ({"actuator": {"pwm_mn": 900}}, "actuator.pwm_mn", "pwm_min"),
    ({"sensors": {"sample_rat": 50}}, "sensors.sample_rat", "sample_rate"),
    ({"assumptions": {"motor_time_constnt": 0.05}}, "assumptions.motor_time_constnt", "motor_time_constant"),
    ({"logs": [{"name": "a", "kind": "pwm_rpm", "format": "csv", "path": "a.csv", "motr": 1}]}, "logs[0].motr",
     "motor"),
]


@pytest.mark.parametrize("bench, key, closest", BLOCK_TYPOS, ids=[k for _, k, _ in BLOCK_TYPOS])
def test_every_block_is_closed_and_names_the_closest_key(bench, key, closest):
    with pytest.raises(InputError) as e:
        check_schema(bench, "bench.yaml")
    assert e.value.column == key
    assert f"did you mean '{closest}'" in str(e.value)


def test_free_form_metadata_goes_under_meta():
    check_schema({"meta": {"operator": "A. N. Other", "notes": [1, 2]}, "propeller": {"meta": {"brand": "APC"}},
                  "logs": [{"name": "a", "kind": "pwm_rpm", "format": "csv", "path": "a.csv",
                            "meta": {"bench": "left"}}]}, "bench.yaml")
    with pytest.raises(InputError):
        check_schema({"operator": "A. N. Other"}, "bench.yaml")


@pytest.mark.parametrize("bench_yaml", sorted({*ROOT.glob("data/raw/*/bench.yaml"), *ROOT.glob("tests/fixtures/**/bench.yaml")}),
                         ids=lambda p: str(p.parent.relative_to(ROOT)))
def test_every_campaign_of_the_repository_loads(bench_yaml):
    load_campaign(bench_yaml.parent)


def test_schema_file_keeps_its_format():
    import json

    path = ROOT / "aliv3_ident" / "ingest" / "bench_schema.json"
    text = path.read_text(encoding="utf-8")
    assert text == json.dumps(json.loads(text), indent=1) + "\n"
