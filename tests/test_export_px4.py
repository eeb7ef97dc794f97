"""The PX4 airframe export read back as PX4 reads it.

The ``param set-default`` lines are parsed, and the effectiveness matrix is rebuilt from the parsed
positions, axes and moment ratios with PX4's own formula (``ActuatorEffectivenessRotors``: thrust = CT a,
moment = CT (p x a) - CT KM a, axis default [0, 0, -1], CT = K_T here), then compared with
``sim.plant.allocation.effectiveness`` of the params tree (positions, spins through spin_yaw_sign,
K_T, K_Q).  A wrong KM sign, a swapped rotor index or a wrong position fails it.  Trees: the ALIV3
fixture and a hexacopter (tests/test_export_nrotor.py), and the hexacopter with one tilted thrust axis.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from aliv3_ident.export import build_exports
from sim.plant.allocation import effectiveness
from sim.plant.params import spin_yaw_sign
from test_export_nrotor import hexacopter_params

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
LINE = re.compile(r"param set-default ([A-Z0-9_]+) (\S+)")


def parse(text: str) -> dict:
    """{NAME: float} of every ``param set-default`` line; any other non-comment line must be PX4 boilerplate."""
    out = {}
    for line in text.splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        mt = LINE.fullmatch(line.strip())
        if mt is None:
            assert line == ". ${R}etc/init.d/rc.mc_defaults", line
            continue
        assert mt.group(1) not in out, f"{mt.group(1)} set twice"
        out[mt.group(1)] = float(mt.group(2))
    return out


def px4_effectiveness(par: dict, K_T: float) -> np.ndarray:
    """E (6, N) in our row order [F; M] from parsed PX4 parameters, PX4's formula, CT = K_T."""
    n = int(par["CA_ROTOR_COUNT"])
    E = np.empty((6, n))
    for i in range(n):
        p = np.array([par[f"CA_ROTOR{i}_P{c}"] for c in "XYZ"])
        a = np.array([par.get(f"CA_ROTOR{i}_A{c}", d) for c, d in zip("XYZ", (0.0, 0.0, -1.0))])
        a = a / np.linalg.norm(a)
        km = par[f"CA_ROTOR{i}_KM"]
        E[:3, i] = K_T * a
        E[3:, i] = K_T * np.cross(p, a) - K_T * km * a
    return E


def tree_effectiveness(p: dict) -> np.ndarray:
    """sim.plant.allocation.effectiveness of the params tree itself (motors in id order)."""
    ids = sorted(p["motors"], key=int)
    pos = [p["motors"][i]["position"]["value"] for i in ids]
    ys = [spin_yaw_sign(p["motors"][i]["spin"]["value"]) for i in ids]
    axes = [p["motors"][i].get("thrust_axis", {"value": [0.0, 0.0, -1.0]})["value"] for i in ids]
    return effectiveness(pos, ys, p["propeller"]["K_T"]["value"], p["propeller"]["K_Q"]["value"], axes)


def _export(p):
    files, _, warnings = build_exports(p, "px4", {}, sha256="b" * 64)
    (name, text), = files.items()
    return name, text, warnings


def _hexa_tilted():
    p = hexacopter_params()
    tilt = math.radians(10.0)
    p["motors"]["2"]["thrust_axis"] = {"value": [0.0, math.sin(tilt), -math.cos(tilt)], "unit": "1"}
    return p


CASES = {"aliv3": lambda: yaml.safe_load(FIXTURE.read_text()), "hexacopter": hexacopter_params,
         "hexacopter_tilted_axis": _hexa_tilted}


@pytest.mark.parametrize("case", sorted(CASES))
def test_parsed_airframe_rebuilds_the_effectiveness_matrix(case):
    p = CASES[case]()
    name, text, _ = _export(p)
    par = parse(text)
    n = len(p["motors"])
    assert par["CA_AIRFRAME"] == 0 and par["CA_ROTOR_COUNT"] == n
    K_T = p["propeller"]["K_T"]["value"]
    E_ref = tree_effectiveness(p)
    E_px4 = px4_effectiveness(par, K_T)
    assert np.allclose(E_px4, E_ref, rtol=1e-14, atol=1e-18), (E_px4, E_ref)
    # the independent check is sensitive: the opposite KM convention or rotors 1 and 2 swapped miss it
    flipped = {k: (-v if k.endswith("_KM") else v) for k, v in par.items()}
    assert not np.allclose(px4_effectiveness(flipped, K_T), E_ref, rtol=1e-6, atol=1e-12)
    swapped = dict(par)
    for c in ("PX", "PY", "PZ", "KM"):
        swapped[f"CA_ROTOR0_{c}"], swapped[f"CA_ROTOR1_{c}"] = par[f"CA_ROTOR1_{c}"], par[f"CA_ROTOR0_{c}"]
    assert not np.allclose(px4_effectiveness(swapped, K_T), E_ref, rtol=1e-6, atol=1e-12)
    # axes only where they are not PX4's default
    has_axis = {int(k[8:-3]) for k in par if re.fullmatch(r"CA_ROTOR\d+_AX", k)}
    assert has_axis == ({1} if case == "hexacopter_tilted_axis" else set())


def test_km_sign_is_px4s_ccw_positive():
    """PX4's parameter reference: KM positive for a ccw rotor; the ALIV3's rotors 1, 4 turn cw, 2, 3 ccw."""
    _, text, _ = _export(yaml.safe_load(FIXTURE.read_text()))
    par = parse(text)
    ratio = 4.1958e-07 / 1.4016e-05
    assert [par[f"CA_ROTOR{i}_KM"] for i in range(4)] == pytest.approx([-ratio, ratio, ratio, -ratio], rel=1e-15)
    assert [(par[f"CA_ROTOR{i}_PX"], par[f"CA_ROTOR{i}_PY"]) for i in range(4)] == \
        [(0.3, 0.0), (0.0, -0.3), (-0.3, 0.0), (0.0, 0.3)]       # FRD metres, rotor 1 = CA_ROTOR0


def test_hover_thrust_is_weight_over_thrust_at_pwm_max():
    """MPC_THR_HOVER = m g / sum K_T w_max,i^2 for untilted rotors, w_max,i = V (slope_i pwm_max + intercept_i)."""
    p = yaml.safe_load(FIXTURE.read_text())
    name, text, _ = _export(p)
    assert name == "px4/thesis_fixture_airframe"
    w = [11.1 * (p["motors"][str(i)]["rpm_per_volt"]["slope"]["value"] * 2100.0
                 + p["motors"][str(i)]["rpm_per_volt"]["intercept"]["value"]) for i in range(1, 5)]
    want = 1.903 * 9.81 / sum(1.4016e-05 * x ** 2 for x in w)
    assert parse(text)["MPC_THR_HOVER"] == pytest.approx(want, abs=5e-5)     # written to 4 decimals
    assert 0.1 < want < 0.8


def test_header_states_campaign_units_and_the_yaw_limitation():
    _, text, warnings = _export(yaml.safe_load(FIXTURE.read_text()))
    head = "\n".join(l for l in text.splitlines() if l.startswith("#"))
    for word in ("campaign 'thesis_fixture'", "UNITS:", "FRAME:", "body FRD", "sha256 " + "b" * 64,
                 "KM > 0 for a rotor turning ccw", "CA_ROTOR<n>_CT NOT written", "TILT: not written"):
        assert word in head, word
    assert any("no independent yaw" in w for w in warnings)     # adjacent equal spins: no yaw authority
    _, text6, warnings6 = _export(hexacopter_params())
    assert not any("no independent yaw" in w for w in warnings6) and "TILT" not in text6


def test_missing_constants_skip_the_format():
    p = yaml.safe_load(FIXTURE.read_text())
    del p["propeller"]["K_T"], p["propeller"]["C_T"]
    files, _, warnings = build_exports(p, "px4")
    assert files == {} and any(w.startswith("px4 export skipped") and "K_T" in w for w in warnings)
