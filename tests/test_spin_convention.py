"""The rotor spin convention: ``spin`` is the propeller's sense of rotation SEEN FROM ABOVE, its reaction
torque sign is derived in one place (sim.plant.params.spin_yaw_sign), and the default campaign's spins give
the thesis's torque equation Mz = -Q1 + Q2 + Q3 - Q4 (eq. 2.8) exactly as before (docs/conventions.md
"Rotor spin", docs/thesis_errata.md E23).
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim.plant.params import ParamsError, Vehicle, spin_yaw_sign

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "params_thesis.yaml"
BENCH = ROOT / "data" / "raw" / "aliv3_2013" / "bench.yaml"


def test_right_hand_rule_derivation():
    """Seen from above (body FRD, level: x north/up the page, y east/right, z down, away from the viewer),
    a counter-clockwise propeller moves a blade tip at +x towards -y (west). Its angular velocity
    w = r x v / |r|^2 points along -z (up); the motor drives it about -z, so the airframe receives the
    reaction about +z (down): +1. A cw propeller: -1."""
    r, v_ccw = np.array([1.0, 0, 0]), np.array([0, -1.0, 0])
    w = np.cross(r, v_ccw)
    assert list(w) == [0, 0, -1]
    reaction = -np.sign(w[2])
    assert spin_yaw_sign("ccw") == reaction == 1.0
    assert spin_yaw_sign("cw") == -1.0 and spin_yaw_sign(" CW ") == -1.0
    with pytest.raises(ParamsError, match="seen from above"):
        spin_yaw_sign("left")


def _campaign_vehicle():
    """The fixture's vehicle with the default campaign's spins, as the params stage writes them."""
    from aliv3_ident.model.params import base_params

    p = base_params(yaml.safe_load(BENCH.read_text()), "aliv3_2013")
    tree = yaml.safe_load(FIXTURE.read_text())
    for i in "1234":
        tree["motors"][i]["spin"] = p["motors"][i]["spin"]
    return p, Vehicle.from_dict(tree)


def test_default_campaign_spins_reproduce_eq_2_8_exactly():
    p, v = _campaign_vehicle()
    assert [p["motors"][i]["spin"]["value"] for i in "1234"] == ["cw", "ccw", "ccw", "cw"]
    assert "seen from above" in p["motors"]["1"]["spin"]["note"]
    assert list(v.yaw_sign) == [-1.0, 1.0, 1.0, -1.0]            # the simulator's signs, unchanged
    # the model's yaw moment is -Q1 + Q2 + Q3 - Q4, term by term
    from sim.plant.model import dynamics, stack_vehicles

    w = np.array([500.0, 610.0, 550.0, 640.0])
    x = np.zeros(12)
    R_dot = dynamics(x, w, stack_vehicles(v))[5]
    Q = v.K_Q * w ** 2
    assert R_dot * v.inertia[2] == pytest.approx(-Q[0] + Q[1] + Q[2] - Q[3], rel=1e-12)


def test_appendix_c_yaw_row_signs_unchanged():
    """B[R, :] of the 12-state linear model: -, +, +, - (E5: the printed + for motor 1 is a sign error)."""
    from sim.control.linearize import linearize

    _, v = _campaign_vehicle()
    b = linearize(v.replace(K_T=1.40e-5, K_Q=4.2e-7)).B[5]
    assert list(np.sign(b)) == [-1, 1, 1, -1]
    assert np.allclose(np.abs(b), [0.0059, 0.0056, 0.0058, 0.0059], atol=6e-5)


def test_a_user_spin_gives_the_physical_torque():
    """Writing rotor 1 as 'ccw' (as seen) makes its reaction torque +Q about z down (yaw right)."""
    tree = yaml.safe_load(FIXTURE.read_text())
    tree["motors"]["1"]["spin"]["value"] = "ccw"
    v = Vehicle.from_dict(tree)
    assert v.yaw_sign[0] == 1.0


def test_old_spin_labels_are_refused():
    tree = yaml.safe_load(FIXTURE.read_text())
    tree["motors"]["1"]["spin"] = {"value": "ccw", "unit": "", "source": "bench.yaml",
                                   "note": "seen from above; ccw rotors give yaw moment -Q"}
    with pytest.raises(ParamsError, match=r"motors\.1\.spin.*old spin labels"):
        Vehicle.from_dict(tree)


def test_exports_write_each_consumer_convention_from_the_one_definition():
    """Gazebo turningDirection = the physical spin; RotorPy rotor_directions = torque sign about z up =
    -spin_yaw_sign; MATLAB yaw_sign = spin_yaw_sign; the JSON lists the yaw signs. For both the campaign's
    spins and a mirrored set."""
    from aliv3_ident.export import build_exports
    from aliv3_ident.export.reading import build_model

    base = yaml.safe_load(FIXTURE.read_text())
    for spins in (["cw", "ccw", "ccw", "cw"], ["ccw", "cw", "cw", "ccw"]):
        p = copy.deepcopy(base)
        for i, s in zip("1234", spins):
            p["motors"][i]["spin"]["value"] = s
        files, m, _ = build_exports(p, "all")
        ys = [spin_yaw_sign(s) for s in spins]
        assert [r.yaw_sign for r in build_model(p).rotors] == ys
        for kind in ("gazebo", "gz"):
            sdf = ET.fromstring(files[f"{kind}/thesis_fixture/model.sdf"])
            assert [pl.find("turningDirection").text for pl in sdf.iter("plugin")] == spins
        ns: dict = {}
        exec(compile(files["rotorpy_thesis_fixture.py"], "rotorpy_thesis_fixture.py", "exec"), ns)
        assert list(ns["quad_params"]["rotor_directions"]) == [-y for y in ys]
        ml = files["thesis_fixture_params.m"]
        assert "aliv3.yaw_sign = [" + " ".join(f"{int(y)}" for y in ys) + "];" in ml
        assert "aliv3.spin = {" + ", ".join(f"'{s}'" for s in spins) + "};" in ml
        import json
        js = json.loads(files["thesis_fixture.json"])
        assert js["provenance"]["export"]["spin"]["yaw_sign"] == {i: int(y) for i, y in zip("1234", ys)}
        assert "SPINS (seen from above, params.yaml): " + ", ".join(
            f"rotor {i} {s}" for i, s in zip("1234", spins)) in files["urdf/thesis_fixture.urdf"]
