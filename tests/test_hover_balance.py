"""Hover from the balance of forces and moments: unequal arms give unequal thrusts (known from statics),
a symmetric layout the equal share; rotors without bench data are refused unless ``same_as`` names one."""

from __future__ import annotations

import math
import re
import shutil

import pytest
import yaml

from campaign_helpers import ROOT, THESIS_CAMPAIGN

XQUAD = ROOT / "data" / "raw" / "xquad_example"
G = 9.81


def _copy(tmp_path, edit_bench=None, edit_a5=None):
    """The X-quad example without its sensor logs (not needed for the hover), edited."""
    camp = tmp_path / "camp"
    shutil.copytree(XQUAD, camp)
    p = camp / "bench.yaml"
    text = re.sub(r"  - \{name: noise_.*?seed: 11\}\n", "", p.read_text(), flags=re.S)
    assert "noise_" not in text.split("logs:")[1]
    p.write_text(edit_bench(text) if edit_bench else text)
    if edit_a5:
        p = camp / "pwm_rpm_per_volt.csv"
        p.write_text(edit_a5(p.read_text()))
    return camp


def _rotors(text: str, block: str) -> str:
    return re.sub(r"  rotors:.*?\n(?=\n)", "  rotors:\n" + block, text, count=1, flags=re.S)


def _drop_motor(text: str, mk: str) -> str:
    return "".join(line for line in text.splitlines(True) if not line.startswith(f"{mk},"))


PLUS_UNEQUAL = """\
    "1": {position: [0.27, 0.0, 0.0], spin: cw}
    "2": {position: [0.0, 0.25, 0.0], spin: ccw}
    "3": {position: [-0.30, 0.0, 0.0], spin: cw}
    "4": {position: [0.0, -0.25, 0.0], spin: ccw}
"""


def test_plus_quad_with_unequal_arms(tmp_path, cli):
    """Statics: T1 + T3 = T2 + T4 (yaw: 1, 3 turn one way, 2, 4 the other), T2 = T4 (roll),
    0.27 T1 = 0.30 T3 (pitch), sum = m g: T1/T3 = 0.30/0.27."""
    camp = _copy(tmp_path, lambda s: _rotors(s, PLUS_UNEQUAL))
    code, out, err = cli("params", "--campaign", camp, "--out", tmp_path / "out", "-q", "-j", "1")
    assert code == 0, err
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    T = {k: p["motors"][k]["hover_thrust"]["value"] for k in "1234"}
    weight = 1.50 * G
    assert T["1"] / T["3"] == pytest.approx(0.30 / 0.27, rel=1e-5)
    assert T["2"] == pytest.approx(T["4"], rel=1e-6)
    assert sum(T.values()) == pytest.approx(weight, rel=1e-5)
    assert T["1"] == pytest.approx(weight / 2 * 0.30 / 0.57, rel=1e-5)
    assert "unique" in p["motors"]["1"]["hover_thrust"]["note"]
    # each motor's PWM from its OWN line at its own speed: omega = (slope PWM + intercept) V
    K, V = p["propeller"]["K_T"]["value"], p["battery"]["nominal_voltage"]["value"]
    for k in "1234":
        m = p["motors"][k]
        w = math.sqrt(T[k] / K)
        assert m["hover_omega"]["value"] == pytest.approx(w, rel=1e-5)
        line = m["rpm_per_volt"]
        pwm = (w / V - line["intercept"]["value"]) / line["slope"]["value"]
        assert m["hover_pwm"]["value"] == pytest.approx(pwm, abs=0.02)
    assert p["motors"]["1"]["hover_pwm"]["value"] > p["motors"]["3"]["hover_pwm"]["value"] + 10


def test_layout_that_cannot_hover_level_is_refused():
    """Every rotor ahead of the CG: no positive thrusts give My = sum x_i T_i = 0; refused by name."""
    from aliv3_ident.core.errors import InputError
    from aliv3_ident.identify.hover import hover_balance

    bench = {"vehicle": {"rotors": {"1": {"position": [0.30, 0.1, 0], "spin": "cw"},
                                    "2": {"position": [0.30, -0.1, 0], "spin": "ccw"},
                                    "3": {"position": [0.10, -0.1, 0], "spin": "cw"},
                                    "4": {"position": [0.10, 0.1, 0], "spin": "ccw"}}}}
    with pytest.raises(InputError) as e:
        hover_balance(bench, {}, 1.2e-5, 4.6e-7, 15.0)
    assert e.value.column == "vehicle.rotors" and "every rotor pushing" in str(e.value)


def test_default_campaign_layout_gives_the_equal_share_exactly():
    """The ALIV3 '+' layout is symmetric: m g / 4 on each rotor, to the last bit (its hover is unchanged).
    Its spins (1, 4 cw; 2, 3 ccw) make the yaw row Mz = -(T1 - T3) + (T2 - T4) a combination of the pitch and
    roll rows: rank 3, so the least-norm solution."""
    from aliv3_ident.identify.hover import hover_balance

    bench = yaml.safe_load((THESIS_CAMPAIGN / "bench.yaml").read_text())
    w = 1.903 * 9.81
    b = hover_balance(bench, {}, 1.3976e-05, 4.283e-07, w)
    assert b["method"] == "least-norm" and b["rank"] == 3 and b["equal_share"] and b["rotors"] == 4
    assert all(t == w / 4 for t in b["thrust_N"].values())


def test_rotor_without_data_is_refused_by_name(tmp_path, cli):
    camp = _copy(tmp_path, edit_a5=lambda s: _drop_motor(s, "4"))
    code, out, err = cli("motors", "--campaign", camp, "--out", tmp_path / "out", "-q", "-j", "1")
    assert code == 2
    assert "rotor 4 has no PWM-RPM data; give it its own or `same_as: 1`" in err
    assert "bench.yaml" in err and "vehicle.rotors.4" in err
    assert not (tmp_path / "out" / "params.yaml").exists()


def test_same_as_uses_the_named_rotors_line(tmp_path, cli):
    camp = _copy(tmp_path, lambda s: s.replace('"4": {position: [-0.1768, 0.1768, 0.0], spin: cw}',
                                               '"4": {position: [-0.1768, 0.1768, 0.0], spin: cw, same_as: 3}'),
                 lambda s: _drop_motor(s, "4"))
    code, out, err = cli("params", "--campaign", camp, "--out", tmp_path / "out", "-q", "-j", "1")
    assert code == 0, err
    p = yaml.safe_load((tmp_path / "out" / "params.yaml").read_text())
    m3, m4 = p["motors"]["3"], p["motors"]["4"]
    for k in ("slope", "intercept"):
        assert m4["rpm_per_volt"][k]["value"] == m3["rpm_per_volt"][k]["value"]
        assert m4["rpm_per_volt"][k]["assumed"] is True and "same_as" in m4["rpm_per_volt"][k]["source"]
        assert "assumed" not in m3["rpm_per_volt"][k]
    # same thrust (symmetric X), same line: the same hover PWM
    assert m4["hover_pwm"]["value"] == m3["hover_pwm"]["value"]
    assert "same_as" in m4["hover_pwm"]["note"]


@pytest.mark.parametrize("value, why", [(9, "is not a rotor"), (4, "the same as itself")])
def test_same_as_must_name_another_rotor(tmp_path, cli, value, why):
    camp = _copy(tmp_path, lambda s: s.replace('"4": {position: [-0.1768, 0.1768, 0.0], spin: cw}',
                                               f'"4": {{position: [-0.1768, 0.1768, 0.0], spin: cw, same_as: {value}}}'))
    code, out, err = cli("motors", "--campaign", camp, "--out", tmp_path / "out", "-q", "-j", "1")
    assert code == 2 and "vehicle.rotors.4.same_as" in err and why in err


def test_rotor_with_data_and_same_as_is_refused(tmp_path, cli):
    camp = _copy(tmp_path, lambda s: s.replace('"4": {position: [-0.1768, 0.1768, 0.0], spin: cw}',
                                               '"4": {position: [-0.1768, 0.1768, 0.0], spin: cw, same_as: 3}'))
    code, out, err = cli("motors", "--campaign", camp, "--out", tmp_path / "out", "-q", "-j", "1")
    assert code == 2 and "vehicle.rotors.4.same_as" in err and "remove one" in err
