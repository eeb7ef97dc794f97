"""Every export of a six-rotor vehicle (and an X quadrotor) built from a params tree in the test.

The trees are the thesis fixture with its motors replaced and no ``vehicle.tilt``: a hexacopter with its
rotors at 60 degree steps on a 0.3 m circle and alternating spins, and a PX4-style X quadrotor.  Known
truth: the positions and spins written here, C = diag(1, -1, -1) for the z-up consumers, yaw signs
from the spin rule (docs/conventions.md "Rotor spin": ccw +1, cw -1 about body z down).  Each format
must carry N rotor links or entries with those positions and directions, and no tilt joint or servo.
"""

from __future__ import annotations

import copy
import json
import math
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from aliv3_ident.export import build_exports

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
C = np.diag([1.0, -1.0, -1.0])
HEX_SPINS = ["cw", "ccw", "cw", "ccw", "cw", "ccw"]
X_ANGLES, X_SPINS = [45.0, 225.0, 315.0, 135.0], ["ccw", "ccw", "cw", "cw"]   # PX4's Quad X order


def layout_params(angles_deg, spins, radius=0.3):
    """The fixture with motors "1".."N" at ``radius`` [m] and ``angles_deg`` (from body x towards body y,
    FRD), the given spins, motor i's lines copied from fixture motor ((i-1) mod 4) + 1; no vehicle.tilt."""
    p = yaml.safe_load(FIXTURE.read_text())
    p["vehicle"].pop("tilt")
    old = p["motors"]
    p["motors"] = {}
    for i, (a, s) in enumerate(zip(angles_deg, spins), start=1):
        mo = copy.deepcopy(old[str((i - 1) % 4 + 1)])
        mo["position"] = {"value": [radius * math.cos(math.radians(a)), radius * math.sin(math.radians(a)), 0.0],
                          "unit": "m"}
        mo["spin"] = {"value": s, "unit": ""}
        p["motors"][str(i)] = mo
    p["campaign"] = f"layout {len(spins)} rotors"
    return p


def hexacopter_params():
    """Six rotors at 0, 60, ..., 300 degrees, 0.3 m from the CG, spins alternating from cw."""
    return layout_params([60.0 * k for k in range(6)], HEX_SPINS)


def x_quad_params():
    """An X quadrotor (rotors at +-45 and +-135 degrees, 0.3 m), PX4's Quad X numbering and spins."""
    return layout_params(X_ANGLES, X_SPINS)


def positions_frd(p):
    return np.array([p["motors"][str(i)]["position"]["value"] for i in range(1, len(p["motors"]) + 1)])


def yaw_signs(p):
    """+1 ccw, -1 cw (written out here, independent of the exporter)."""
    return [1 if p["motors"][str(i)]["spin"]["value"] == "ccw" else -1 for i in range(1, len(p["motors"]) + 1)]


@pytest.fixture(scope="module")
def hexa():
    p = hexacopter_params()
    files, m, warnings = build_exports(p, "all", {}, sha256="a" * 64)
    return p, files, warnings


STEM = "layout_6_rotors"   # the campaign 'layout 6 rotors' made a file stem


def test_every_format_is_written_under_the_campaign_stem(hexa):
    _, files, warnings = hexa
    assert set(files) == {f"{STEM}.json", f"{STEM}_params.m", f"rotorpy_{STEM}.py", f"urdf/{STEM}.urdf",
                          f"gazebo/{STEM}/model.sdf", f"gazebo/{STEM}/model.config",
                          f"gazebo/{STEM}_motor_plugins.xml", f"gz/{STEM}/model.sdf", f"gz/{STEM}/model.config",
                          f"gz/{STEM}_motor_plugins.xml", f"px4/{STEM}_airframe"}
    assert not any("skipped" in w for w in warnings)
    for text in files.values():      # no tilt joint, swivel arm or servo anywhere
        assert not re.search(r"tilt_theta|tilt_phi|swivel_arm|motor_tube|S3003|TILT JOINTS", text)


def test_file_stem_of_campaign_names():
    from aliv3_ident.export.model import file_stem

    assert file_stem("aliv3_2013") == "aliv3_2013"
    assert file_stem("my campaign/2024-05") == "my_campaign_2024_05"
    assert file_stem("2024 hexa") == "campaign_2024_hexa"
    assert file_stem("") == "campaign" and file_stem("../..") == "campaign"


def test_json_keeps_six_motors_and_their_yaw_signs(hexa):
    from aliv3_ident.model.params import validate_params

    p, files, _ = hexa
    d = json.loads(files[f"{STEM}.json"])
    validate_params(d)
    exp = d["provenance"].pop("export")
    assert exp["tilt"] is None
    assert exp["spin"]["yaw_sign"] == {str(i): s for i, s in enumerate(yaw_signs(p), start=1)}
    assert d["motors"] == json.loads(json.dumps(p["motors"]))


def _matlab_matrix(text, field):
    """The numeric matrix assigned to ``aliv3.<field>`` (rows separated by ';')."""
    rhs = re.search(rf"^aliv3\.{field} = \[(.*?)\];", text, re.M).group(1)
    return np.array([[float(x) for x in row.split()] for row in rhs.split(";")])


def test_matlab_has_six_columns_and_no_tilt(hexa):
    p, files, _ = hexa
    text = files[f"{STEM}_params.m"]
    assert np.array_equal(_matlab_matrix(text, "rotor_position"), positions_frd(p).T)
    assert np.array_equal(_matlab_matrix(text, "yaw_sign"), [yaw_signs(p)])
    assert "aliv3.spin = {" + ", ".join(f"'{s}'" for s in HEX_SPINS) + "};" in text
    assert _matlab_matrix(text, "omega_max").shape == (1, 6)
    assert "aliv3.tilt" not in text and "thrust_axis" not in text
    assert f"run('{STEM}_params.m')" in text


@pytest.mark.skipif(shutil.which("octave-cli") is None, reason="octave-cli not installed (Debian package 'octave')")
def test_octave_reads_the_six_rotors(hexa, tmp_path):
    p, files, _ = hexa
    (tmp_path / f"{STEM}_params.m").write_text(files[f"{STEM}_params.m"])
    prog = (f"run('{STEM}_params.m'); printf('%.17g ', aliv3.rotor_position); printf('\\n'); "
            "printf('%.17g ', aliv3.yaw_sign); printf('\\n'); printf('%d\\n', isfield(aliv3, 'tilt'))")
    r = subprocess.run(["octave-cli", "--no-gui", "--norc", "--quiet", "--eval", prog], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    pos, ys, tilt = r.stdout.splitlines()
    assert np.array_equal(np.array([float(x) for x in pos.split()]).reshape(6, 3), positions_frd(p))  # column-major
    assert [float(x) for x in ys.split()] == yaw_signs(p)
    assert tilt.strip() == "0"


@pytest.mark.parametrize("kind", ["gazebo", "gz"])
def test_sdf_has_six_rotor_links_plugins_and_the_vehicle_mass(hexa, kind):
    p, files, _ = hexa
    model = ET.fromstring(files[f"{kind}/{STEM}/model.sdf"]).find("model")
    links = {l.get("name"): l for l in model.findall("link")}
    assert set(links) == {"base_link"} | {f"rotor_{i}" for i in range(1, 7)}
    want = positions_frd(p) @ C.T
    for i in range(1, 7):
        pose = [float(x) for x in links[f"rotor_{i}"].find("pose").text.split()]
        assert np.allclose(pose[:3], want[i - 1], rtol=0, atol=1e-15) and pose[3:] == [0, 0, 0]
    joints = {j.get("name"): j for j in model.findall("joint")}
    assert set(joints) == {f"rotor_{i}_joint" for i in range(1, 7)}
    assert all(j.find("parent").text == "base_link" and j.find("axis/xyz").text == "0 0 1" for j in joints.values())
    plugins = model.findall("plugin")
    assert [int(pl.find("motorNumber").text) for pl in plugins] == list(range(6))
    assert [pl.find("turningDirection").text for pl in plugins] == HEX_SPINS   # the physical spin, as params.yaml
    # the assembly (parallel-axis theorem) has the vehicle's mass and inertia about the CG (fixture, FLU = FRD diag)
    M, I = 0.0, np.zeros((3, 3))
    for link in links.values():
        inr = link.find("inertial")
        mass = float(inr.find("mass").text)
        t = {k: float(inr.find(f"inertia/{k}").text) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        Ic = np.array([[t["ixx"], t["ixy"], t["ixz"]], [t["ixy"], t["iyy"], t["iyz"]], [t["ixz"], t["iyz"], t["izz"]]])
        pose = link.find("pose")
        com = (np.zeros(3) if pose is None else np.array([float(x) for x in pose.text.split()[:3]]))
        if inr.find("pose") is not None:
            com = com + np.array([float(x) for x in inr.find("pose").text.split()[:3]])
        M += mass
        I += Ic + mass * (com @ com * np.eye(3) - np.outer(com, com))
    assert M == pytest.approx(1.903, rel=1e-14)
    assert np.allclose(I, np.diag([0.0367, 0.0262, 0.0504]), rtol=0, atol=1e-15)


def test_urdf_has_six_prop_links_and_pybullet_loads_them(hexa, tmp_path):
    p, files, warnings = hexa
    root = ET.fromstring(files[f"urdf/{STEM}.urdf"])
    names = [l.get("name") for l in root.findall("link")]
    assert names == ["base_link"] + [f"prop{i}_link" for i in range(6)] + ["center_of_mass_link"]
    want = positions_frd(p) @ C.T
    xyz = [[float(x) for x in root.find(f"link[@name='prop{i}_link']/inertial/origin").get("xyz").split()]
           for i in range(6)]
    assert np.allclose(xyz, want, rtol=0, atol=1e-15)
    assert any("quadrotor-only" in w for w in warnings)
    pb = pytest.importorskip("pybullet", reason="pybullet not installed (pip install -e '.[interop]')")
    path = tmp_path / "hexa.urdf"
    path.write_text(files[f"urdf/{STEM}.urdf"])
    cid = pb.connect(pb.DIRECT)
    try:
        b = pb.loadURDF(str(path), [0, 0, 1], flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        n = pb.getNumJoints(b, physicsClientId=cid)
        assert [pb.getJointInfo(b, i, physicsClientId=cid)[12].decode() for i in range(n)] == names[1:]
        pos = [pb.getLinkState(b, i, physicsClientId=cid)[0] for i in range(6)]
        assert np.allclose(pos, want + [0, 0, 1], rtol=0, atol=1e-12)
        assert pb.getDynamicsInfo(b, -1, physicsClientId=cid)[0] == 1.903
    finally:
        pb.disconnect(cid)


def _module(text, tmp_path, name):
    import importlib.util

    f = tmp_path / f"{name}.py"
    f.write_text(text)
    spec = importlib.util.spec_from_file_location(name, f)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_rotorpy_quad_params_has_six_rotors(hexa, tmp_path):
    p, files, _ = hexa
    mod = _module(files[f"rotorpy_{STEM}.py"], tmp_path, "rotorpy_hexa_params")
    q = mod.quad_params
    assert q["num_rotors"] == 6 and list(q["rotor_pos"]) == [f"r{i}" for i in range(1, 7)]
    assert np.allclose(list(q["rotor_pos"].values()), positions_frd(p) @ C.T, rtol=0, atol=1e-15)
    assert list(q["rotor_directions"]) == [-s for s in yaw_signs(p)]   # torque about body z UP
    assert "tilt" not in q and not hasattr(mod, "TILT_MODELLED") and "NO TILT" not in mod.__doc__
    assert mod.MIXER_RANK == 4 and mod.MIXER_INVERTIBLE is False
    assert mod.HOVER_ROTOR_SPEED == pytest.approx(math.sqrt(1.903 * 9.81 / (6 * 1.4016e-05)), rel=1e-15)


def test_a_tilted_thrust_axis_turns_the_rotor_frames(tmp_path):
    """motors.2.thrust_axis (FRD) = [0, sin 10deg, -cos 10deg]: the SDF rotor link and URDF prop link get a +z
    along C @ axis; RotorPy (thrust along body z only) is skipped, saying why."""
    from scipy.spatial.transform import Rotation

    p = hexacopter_params()
    a = math.radians(10.0)
    p["motors"]["2"]["thrust_axis"] = {"value": [0.0, math.sin(a), -math.cos(a)], "unit": "1"}
    files, _, warnings = build_exports(p, "all")
    want = C @ np.array([0.0, math.sin(a), -math.cos(a)])
    for kind in ("gazebo", "gz"):
        model = ET.fromstring(files[f"{kind}/{STEM}/model.sdf"]).find("model")
        pose = [float(x) for x in model.find("link[@name='rotor_2']/pose").text.split()]
        assert np.allclose(Rotation.from_euler("xyz", pose[3:]).as_matrix()[:, 2], want, atol=1e-15)
        assert model.find("link[@name='rotor_1']/pose").text.split()[3:] == ["0", "0", "0"]
    root = ET.fromstring(files[f"urdf/{STEM}.urdf"])
    rpy = [float(x) for x in root.find("link[@name='prop1_link']/inertial/origin").get("rpy").split()]
    assert np.allclose(Rotation.from_euler("xyz", rpy).as_matrix()[:, 2], want, atol=1e-15)
    assert f"rotorpy_{STEM}.py" not in files
    assert any(w.startswith("rotorpy export skipped: rotor(s) 2 have a thrust axis off body z") for w in warnings)
    assert np.allclose(_matlab_matrix(files[f"{STEM}_params.m"], "thrust_axis")[:, 1],
                       [0.0, math.sin(a), -math.cos(a)], rtol=1e-15, atol=0)   # normalised: to rounding


def test_per_rotor_hover_speeds_follow_the_moment_balance(tmp_path):
    """A '+' quad with rotor 1 at 0.27 m (rotor 3 at 0.30 m): MATLAB and RotorPy get per-rotor hover speeds
    with w1^2 / w3^2 = 0.30 / 0.27 (the moment balance), beside the equal-thrust scalar."""
    p = layout_params([0.0, 90.0, 180.0, 270.0], ["cw", "ccw", "cw", "ccw"])
    p["motors"]["1"]["position"]["value"] = [0.27, 0.0, 0.0]
    files, m, _ = build_exports(p, "all")
    ns: dict = {}
    name = next(f for f in files if f.startswith("rotorpy_") and f.endswith(".py"))
    exec(compile(files[name], name, "exec"), ns)
    w = np.array(ns["HOVER_ROTOR_SPEEDS"])
    assert (w[0] / w[2]) ** 2 == pytest.approx(0.30 / 0.27, rel=1e-9) and w[1] == pytest.approx(w[3], rel=1e-9)
    kt = m.v("K_T")
    assert kt * (w ** 2).sum() == pytest.approx(m.v("mass") * m.v("gravity"), rel=1e-9)
    ml = files[next(f for f in files if f.endswith("_params.m"))]
    row = re.search(r"omega_hover_rotors = \[([^\]]*)\]", ml).group(1)
    np.testing.assert_allclose([float(x) for x in row.replace(",", " ").split()], w, rtol=1e-6)
