"""Exports without external consumers: JSON schema, XML parse-back value by value, headers and
status flags, frame conversion, missing keys, the stage and the CLI.

Expected values are the thesis's printed numbers as they stand in tests/fixtures/params_thesis.yaml
(Tables 3.1, 3.5, 3.11-3.15), or follow from them by the documented formulas (written out here).
"""

from __future__ import annotations

import copy
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from aliv3_ident.core.errors import InputError
from aliv3_ident.export import build_exports, export_stage
from aliv3_ident.core.results import StageInput

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
RPM = 2 * math.pi / 60


@pytest.fixture(scope="module")
def params():
    return yaml.safe_load(FIXTURE.read_text())


@pytest.fixture(scope="module")
def files(params):
    f, _, _ = build_exports(params, "all", {}, sha256="f" * 64)
    return f


def _omega_max(params, i):
    """Top speed from the fixture's motor line (rad/s/V) at PWM max and 11.1 V (rad/s)."""
    mo = params["motors"][str(i)]["rpm_per_volt"]
    assert mo["slope"]["unit"] == "rad/s/(V*us)" and mo["intercept"]["unit"] == "rad/s/V"
    return 11.1 * (mo["slope"]["value"] * 2100.0 + mo["intercept"]["value"])


def _xyz(pose):
    """Position part of an SDF <pose> (0 when absent)."""
    return np.zeros(3) if pose is None else np.array([float(x) for x in pose.text.split()][:3])


def _floats(el, tag):
    return float(el.find(tag).text)


# ----------------------------------------------------------------------------- all formats
def test_every_format_writes_its_files(files):
    assert set(files) == {"thesis_fixture.json", "thesis_fixture_params.m", "rotorpy_thesis_fixture.py", "urdf/thesis_fixture.urdf",
                          "gazebo/thesis_fixture/model.sdf", "gazebo/thesis_fixture/model.config", "gazebo/thesis_fixture_motor_plugins.xml",
                          "gz/thesis_fixture/model.sdf", "gz/thesis_fixture/model.config", "gz/thesis_fixture_motor_plugins.xml",
                          "px4/thesis_fixture_airframe"}


@pytest.mark.parametrize("path", ["thesis_fixture_params.m", "rotorpy_thesis_fixture.py", "urdf/thesis_fixture.urdf", "gazebo/thesis_fixture/model.sdf",
                                  "gz/thesis_fixture/model.sdf", "gazebo/thesis_fixture_motor_plugins.xml",
                                  "px4/thesis_fixture_airframe"])
def test_header_states_frame_units_noise_and_flags(files, path):
    head = files[path][:6000]
    for word in ("FRAME:", "UNITS:", "NOISE:", "STATUS", "sha256 " + "f" * 64):
        assert word in head, (path, word)
    assert "tau = 0.05 s is ASSUMED" in head
    assert "DEFAULTED: drag" in head


def test_a_change_in_params_changes_every_export(params, files):
    p2 = copy.deepcopy(params)
    p2["vehicle"]["mass"]["value"] = 2.0
    f2, _, _ = build_exports(p2, "all", {}, sha256="e" * 64)
    assert set(f2) == set(files)
    for k in files:
        assert f2[k] != files[k], k
    # and a change of the file alone (same numbers) is visible through its hash
    f3, _, _ = build_exports(params, "all", {}, sha256="e" * 64)
    assert all(f3[k] != files[k] for k in files)


def test_unknown_format_and_bad_name_are_input_errors(params):
    with pytest.raises(InputError, match="unknown export format 'sdf'"):
        build_exports(params, "sdf")
    with pytest.raises(InputError, match="settings.export.name"):
        build_exports(params, "json", {"name": "1bad name"})


# ----------------------------------------------------------------------------- JSON
def test_json_is_params_and_valid_against_the_schema(params, files):
    from aliv3_ident.model.params import validate_params

    d = json.loads(files["thesis_fixture.json"])
    validate_params(d)
    exp = d["provenance"].pop("export")
    if not d["provenance"]:
        d.pop("provenance")
    assert d == json.loads(json.dumps(params))
    assert exp["params_sha256"] == "f" * 64
    assert exp["status"]["tau"] == "assumed" and exp["status"]["K_T"] == "identified"
    assert exp["status"]["drag"] == "defaulted" and exp["status"]["motors.2.omega_max"] == "derived"


def test_json_of_an_invalid_params_is_reported_by_the_stage(tmp_path, params):
    p = copy.deepcopy(params)
    p["vehicle"]["mass"]["value"] = -1.0
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(p))
    res = export_stage(StageInput(params=yaml.safe_load(path.read_text()), options={"format": "json"}))
    chk = {c.name: c for c in res.checks}
    assert chk["exports.json.schema"].status == "differs"
    assert "vehicle.mass" in chk["exports.json.schema"].ours


# ----------------------------------------------------------------------------- frames
def test_frame_conversion_of_inertia_positions_and_spins():
    """C = diag(1, -1, -1): I_FLU = C I C^T flips Ixy, Ixz and keeps Iyz; positions flip y, z."""
    from aliv3_ident.export.reading import build_model

    p = yaml.safe_load(FIXTURE.read_text())
    p["vehicle"]["inertia"].update({"Ixy": {"value": 0.001, "unit": "kg*m^2"},
                                    "Ixz": {"value": 0.002, "unit": "kg*m^2"},
                                    "Iyz": {"value": 0.003, "unit": "kg*m^2"}})
    m = build_model(p)
    I = m.inertia_flu
    assert I[0, 1] == -0.001 and I[0, 2] == -0.002 and I[1, 2] == 0.003 and I[1, 0] == -0.001
    assert np.allclose(np.diag(I), [0.0367, 0.0262, 0.0504], rtol=0, atol=0)
    assert list(m.rotors[1].position_flu) == [0.0, 0.3, 0.0]      # rotor 2: FRD y = -0.3 -> left
    assert list(m.rotors[3].position_flu) == [0.0, -0.3, 0.0]
    # thesis eq. 2.8 (docs/conventions.md): Mz(FRD) = -Q1 + Q2 + Q3 - Q4  ->  about z up: +Q1 - Q2 - Q3 + Q4
    assert [r.yaw_sign for r in m.rotors] == [-1, 1, 1, -1]
    assert [r.yaw_sign_flu for r in m.rotors] == [1, -1, -1, 1]


# ----------------------------------------------------------------------------- Gazebo
@pytest.mark.parametrize("kind", ["gazebo", "gz"])
def test_gazebo_plugins_parse_back_value_by_value(params, files, kind):
    root = ET.fromstring(files[f"{kind}/thesis_fixture/model.sdf"])
    assert root.tag == "sdf" and root.get("version") == ("1.6" if kind == "gazebo" else "1.9")
    model = root.find("model")
    plugins = model.findall("plugin")
    assert len(plugins) == 4
    K_T, K_Q = 1.4016e-05, 4.1958e-07
    # the model's torque about z up is +Q for rotors 1, 4; Gazebo's 'cw' (-1) gives -(-1)*Q = +Q
    want_dir = {"1": "cw", "2": "ccw", "3": "ccw", "4": "cw"}
    for i, pl in enumerate(plugins, start=1):
        assert pl.get("filename") == ("libgazebo_motor_model.so" if kind == "gazebo"
                                      else "gz-sim-multicopter-motor-model-system")
        if kind == "gz":
            assert pl.get("name") == "gz::sim::systems::MulticopterMotorModel"
            assert pl.find("motorType").text == "velocity"
            assert int(pl.find("actuator_number").text) == i - 1
        assert pl.find("jointName").text == f"rotor_{i}_joint" and pl.find("linkName").text == f"rotor_{i}"
        assert int(pl.find("motorNumber").text) == i - 1
        assert _floats(pl, "motorConstant") == K_T
        assert _floats(pl, "momentConstant") == pytest.approx(K_Q / K_T, rel=1e-15)
        assert _floats(pl, "timeConstantUp") == 0.05 and _floats(pl, "timeConstantDown") == 0.05
        assert _floats(pl, "maxRotVelocity") == pytest.approx(_omega_max(params, i), rel=1e-12)
        assert pl.find("turningDirection").text == want_dir[str(i)]
        assert _floats(pl, "rotorDragCoefficient") == 0 and _floats(pl, "rollingMomentCoefficient") == 0
        assert _floats(pl, "rotorVelocitySlowdownSim") == 10
    # every plugin names a joint and link that exist; joints connect base_link to the rotors
    links = {l.get("name"): l for l in model.findall("link")}
    joints = {j.get("name"): j for j in model.findall("joint")}
    for pl in plugins:
        assert pl.find("linkName").text in links and pl.find("jointName").text in joints
    for name, j in joints.items():
        assert j.get("type") == "revolute"
        if name.startswith("rotor_"):
            i = name.split("_")[1]
            assert j.find("parent").text == ("motor_tube_" + i if i in "24" else "base_link")
            assert j.find("axis/xyz").text == "0 0 1"
    # the tilt joints: theta_i about body FRD +y (FLU -y), phi_i about the arm's x, with the servo limits
    lim = math.radians(30.0)
    for i in (2, 4):
        for jn, parent, child, axis in ((f"tilt_theta_{i}", "base_link", f"swivel_arm_{i}", "0 -1 0"),
                                        (f"tilt_phi_{i}", f"swivel_arm_{i}", f"motor_tube_{i}", "1 0 0")):
            j = joints[jn]
            assert (j.find("parent").text, j.find("child").text, j.find("axis/xyz").text) == (parent, child, axis)
            assert [_floats(j, f"axis/limit/{t}") for t in ("lower", "upper", "effort", "velocity")] == \
                [-lim, lim, 0.3138, math.radians(60.0) / 0.23]


@pytest.mark.parametrize("kind", ["gazebo", "gz"])
def test_gazebo_assembly_has_the_vehicle_mass_and_inertia(files, kind):
    """Base link + 4 rotor links + 4 tilt links (parallel axis theorem) = params.yaml's 1.903 kg and Table 3.1 (FLU)."""
    model = ET.fromstring(files[f"{kind}/thesis_fixture/model.sdf"]).find("model")
    M, I = 0.0, np.zeros((3, 3))
    want_pos = {"rotor_1": [0.3, 0, 0], "rotor_2": [0, 0.3, 0], "rotor_3": [-0.3, 0, 0], "rotor_4": [0, -0.3, 0]}
    for link in model.findall("link"):
        name = link.get("name")
        inr = link.find("inertial")
        mass = float(inr.find("mass").text)
        t = {k: float(inr.find(f"inertia/{k}").text) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        Ic = np.array([[t["ixx"], t["ixy"], t["ixz"]], [t["ixy"], t["iyy"], t["iyz"]], [t["ixz"], t["iyz"], t["izz"]]])
        link_pose = _xyz(link.find("pose"))
        com = link_pose + _xyz(inr.find("pose"))
        if name in want_pos:
            assert list(link_pose) == want_pos[name]
            assert mass == 0.01
        elif name != "base_link":
            assert name in {f"{n}_{i}" for n in ("swivel_arm", "motor_tube") for i in (2, 4)} and mass == 0.005
        M += mass
        I += Ic + mass * (com @ com * np.eye(3) - np.outer(com, com))
    assert M == pytest.approx(1.903, rel=1e-14)
    assert np.allclose(I, np.diag([0.0367, 0.0262, 0.0504]), rtol=0, atol=1e-15)


def test_gazebo_rotor_mass_that_eats_the_vehicle_is_refused(params):
    with pytest.raises(InputError, match="rotor_mass_kg"):
        build_exports(params, "gazebo", {"rotor_mass_kg": 0.6})


def test_plugin_snippet_matches_the_model(files):
    snip = ET.fromstring(files["gazebo/thesis_fixture_motor_plugins.xml"])
    model = ET.fromstring(files["gazebo/thesis_fixture/model.sdf"]).find("model")
    def values(p):
        return p.attrib, [(c.tag, (c.text or "").strip()) for c in p]

    assert [values(p) for p in snip.findall("plugin")] == [values(p) for p in model.findall("plugin")]
    cfg = ET.fromstring(files["gz/thesis_fixture/model.config"])
    assert cfg.find("sdf").text == "model.sdf" and cfg.find("sdf").get("version") == "1.9"


# ----------------------------------------------------------------------------- URDF
def test_urdf_element_order_and_properties(params, files):
    """gym-pybullet-drones reads root[0] properties, root[1] base_link [0] inertial ([1] mass, [2] inertia),
    [2] collision ([0] origin, [1][0] cylinder) by position; links 0-3 are props, 4 the CoM link."""
    root = ET.fromstring(files["urdf/thesis_fixture.urdf"])
    assert root[0].tag == "properties"
    pr = {k: float(v) for k, v in root[0].attrib.items()}
    assert pr["arm"] == 0.3 and pr["prop_radius"] == 0.127
    assert pr["kf"] == pytest.approx(1.4016e-05 * RPM ** 2, rel=1e-15)
    assert pr["km"] == pytest.approx(4.1958e-07 * RPM ** 2, rel=1e-15)
    w_min = min(_omega_max(params, i) for i in range(1, 5))
    assert pr["thrust2weight"] == pytest.approx(4 * 1.4016e-05 * w_min ** 2 / (9.8 * 1.903), rel=1e-12)
    assert pr["drag_coeff_xy"] == 0 and pr["drag_coeff_z"] == 0
    for k in ("max_speed_kmh", "gnd_eff_coeff", "dw_coeff_1", "dw_coeff_2", "dw_coeff_3"):
        assert k in pr
    base = root[1]
    assert base.get("name") == "base_link"
    assert [c.tag for c in base] == ["inertial", "visual", "collision"]
    assert float(base[0][1].get("value")) == 1.903
    assert {k: float(base[0][2].get(k)) for k in ("ixx", "iyy", "izz")} == {"ixx": 0.0367, "iyy": 0.0262, "izz": 0.0504}
    assert base[2][0].tag == "origin" and base[2][1][0].tag == "cylinder"
    assert float(base[2][1][0].get("length")) > 0 and float(base[2][1][0].get("radius")) > 0.3
    links = root.findall("link")
    assert [l.get("name") for l in links] == ["base_link", "prop0_link", "prop1_link", "prop2_link", "prop3_link",
                                             "center_of_mass_link", "swivel_arm_2", "motor_tube_2", "rotor_2_hub",
                                             "swivel_arm_4", "motor_tube_4", "rotor_4_hub"]
    joints = {j.get("name"): j for j in root.findall("joint")}
    lim = math.radians(30.0)
    for i, y in ((2, 0.3), (4, -0.3)):
        th, ph = joints[f"tilt_theta_{i}"], joints[f"tilt_phi_{i}"]
        assert th.get("type") == ph.get("type") == "revolute"
        assert th.find("axis").get("xyz") == "0 -1 0" and ph.find("axis").get("xyz") == "1 0 0"
        assert th.find("origin").get("xyz") == f"0 {y!r} 0"
        for j in (th, ph):
            assert [float(j.find("limit").get(k)) for k in ("lower", "upper", "effort", "velocity")] == \
                [-lim, lim, 0.3138, math.radians(60.0) / 0.23]
    xyz = [[float(x) for x in l.find("inertial/origin").get("xyz").split()] for l in links[1:5]]
    assert xyz == [[0.3, 0, 0], [0, 0.3, 0], [-0.3, 0, 0], [0, -0.3, 0]]   # rotor i -> prop(i-1), cf2p '+' layout


def test_urdf_documents_the_yaw_torque_it_cannot_represent(files):
    from aliv3_ident.export.reading import build_model
    from aliv3_ident.export.urdf import GPD_YAW_SIGNS, yaw_mismatch

    m = build_model(yaml.safe_load(FIXTURE.read_text()))
    # gym-pybullet-drones: -Q0 + Q1 - Q2 + Q3; ours about z up: +Q1 - Q2 - Q3 + Q4 -> rotors 1 and 2 differ
    assert GPD_YAW_SIGNS == (-1, 1, -1, 1)
    assert yaw_mismatch(m) == ["1", "2"]
    assert "WRONG for rotor(s) 1, 2" in files["urdf/thesis_fixture.urdf"]


# ----------------------------------------------------------------------------- missing keys
def _foundation_params(params):
    """What the campaign's params.yaml holds before the motor/propeller/sensor stages land."""
    p = copy.deepcopy(params)
    for k in ("C_T", "C_P", "K_T", "K_Q", "R_e"):
        p["propeller"].pop(k)
    for mo in p["motors"].values():
        mo.pop("rpm_per_volt")
        mo.pop("hover_pwm")
    p["sensors"] = {"sample_rate": p["sensors"]["sample_rate"],
                    "accelerometer": {"position": p["sensors"]["accelerometer"]["position"]}}
    return p


def test_missing_keys_export_what_exists_and_skip_the_rest(params, tmp_path):
    p = _foundation_params(params)
    files, m, warnings = build_exports(p, "all")
    assert set(files) == {"thesis_fixture.json", "thesis_fixture_params.m"}
    for f in ("rotorpy", "gazebo", "gz", "urdf", "px4"):
        assert any(w.startswith(f"{f} export skipped: params.yaml lacks") and "K_T" in w for w in warnings), f
    assert "aliv3.K_T = NaN;  % [N*s^2/rad^2] thrust constant -- MISSING in params.yaml" in files["thesis_fixture_params.m"]
    assert "propeller.K_T" in m.missing


def test_K_from_C_T_and_C_P_is_derived(params):
    """eq. 2.111-2.112: K_T = rho pi r^4 C_T, K_Q = rho pi r^5 C_P."""
    p = copy.deepcopy(params)
    del p["propeller"]["K_T"], p["propeller"]["K_Q"]
    files, m, _ = build_exports(p, "matlab")
    assert m.vals["K_T"].status == "derived"
    assert m.v("K_T") == pytest.approx(1.225 * math.pi * 0.127 ** 4 * 0.0140, rel=1e-15)
    assert m.v("K_Q") == pytest.approx(1.225 * math.pi * 0.127 ** 5 * 0.0033, rel=1e-15)


def test_malformed_params_are_input_errors(params):
    p = copy.deepcopy(params)
    p["motors"]["2"]["spin"]["value"] = "left"
    with pytest.raises(InputError, match="motors.2"):
        build_exports(p, "json")
    p = copy.deepcopy(params)
    p["vehicle"]["mass"] = 1.9
    with pytest.raises(InputError, match="vehicle.mass"):
        build_exports(p, "json")


# ----------------------------------------------------------------------------- stage and CLI
def test_stage_takes_the_parsed_params_and_returns_files(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_bytes(FIXTURE.read_bytes())
    import hashlib

    sha = hashlib.sha256(FIXTURE.read_bytes()).hexdigest()
    res = export_stage(StageInput(params=yaml.safe_load(path.read_text()), params_sha256=sha, options={"format": "all"}))
    assert set(res.files) >= {"exports/thesis_fixture.json", "exports/rotorpy_thesis_fixture.py", "exports/manifest.json"}
    assert all(sha in t for k, t in res.files.items() if not k.endswith(("model.config", "manifest.json")))
    assert res.results["exports"]["skipped_formats"] == []
    man = json.loads(res.files["exports/manifest.json"])
    assert man["params_sha256"] == sha and len(man["files"]) == 11
    with pytest.raises(InputError, match="run 'python pipeline.py params' first"):
        export_stage(StageInput())


def test_cli_export_writes_the_exports_folder(tmp_path, cli):
    """A campaign with only the foundation's constants: JSON and MATLAB written, the rest skipped."""
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "inertia.csv").write_text("setup;A0 [deg];A1 [deg];T [s];I [kg*m^2]\nprism;33,75;20;0,95;0,0051\n"
                                      "structure;40;25;3,86;0,0841\nx;33,75;18,25;4,63;0,1208\n")
    (camp / "bench.yaml").write_text(
        "campaign: camp\nvehicle:\n  mass: {value: 1.903, unit: kg}\n  arm_length: {value: 0.3, unit: m}\n"
        "propeller:\n  radius: {value: 0.127, unit: m}\nconditions:\n  air_density: {value: 1.225, unit: kg/m^3}\n"
        "battery:\n  nominal_voltage: {value: 11.1, unit: V}\n"
        "logs:\n  - {name: inertia, kind: inertia_oscillations, format: csv, path: inertia.csv}\n")
    out = tmp_path / "out"
    code, s, e = cli("export", "--format", "json", "--campaign", camp, "--out", out)
    assert code == 0, e
    d = json.loads((out / "exports" / "camp.json").read_text())      # named after the campaign
    assert d["vehicle"]["mass"]["value"] == 1.903
    code, s, e = cli("export", "--format", "all", "--campaign", camp, "--out", out)
    assert code == 0, e
    man = json.loads((out / "exports" / "manifest.json").read_text())
    assert man["files"] == ["camp.json", "camp_params.m"]
    assert man["skipped_formats"] == ["gazebo", "gz", "px4", "rotorpy", "urdf"]
    assert any("rotorpy export skipped" in w for w in man["warnings"])
    for f in man["files"]:
        assert man["params_sha256"] in (out / "exports" / f).read_text()
    code, s, e = cli("export", "--format", "all", "--campaign", camp, "--out", out)
    assert "export         up to date" in s


# ----------------------------------------------------------------------------- one reader, SI file
def test_export_numbers_are_the_simulators(params):
    """build_model takes its numbers from sim.plant.params: the same K_T, gravity, lines as the Vehicle."""
    from aliv3_ident.export.reading import build_model
    from sim.plant.params import Vehicle

    m = build_model(params)
    veh = Vehicle.from_dict(params)
    assert m.vehicle is not None
    assert m.v("gravity") == veh.gravity and m.v("K_T") == veh.K_T and m.v("K_Q") == veh.K_Q
    assert m.v("mass") == veh.mass and list(np.diag(m.inertia_frd)) == list(veh.inertia)
    assert [r.rpmv_slope.value for r in m.rotors] == list(veh.rpmv_slope)
    assert [r.rpmv_intercept.value for r in m.rotors] == list(veh.rpmv_intercept)
    assert list(m.noise["gyroscope"]["motors_on"].value) == list(veh.noise_psd["motors_on"]["gyro"])
    assert m.uncertainty["K_T"] == pytest.approx(2.0e-7 / 1.4016e-05)


def test_gravity_is_not_defaulted_by_the_export(params):
    p = copy.deepcopy(params)
    del p["environment"]["gravity"]
    files, m, warnings = build_exports(p, "all")
    assert "gravity" not in m.vals and "environment.gravity" in m.missing
    assert any("no 'environment.gravity'" in w for w in warnings)
    assert any("rotorpy export skipped" in w and "environment.gravity" in w for w in warnings)
    assert "aliv3.g = NaN;" in files["thesis_fixture_params.m"]


def test_rpm_motor_lines_are_refused_naming_the_key(params):
    p = copy.deepcopy(params)
    p["motors"]["2"]["rpm_per_volt"]["slope"] = {"value": 0.5003, "unit": "rpm/(V*us)"}
    with pytest.raises(InputError, match=r"motors\.2\.rpm_per_volt\.slope.*rad/s/\(V\*us\)"):
        build_exports(p, "json")


def test_matlab_rpm_lines_are_converted_at_the_edge(params, files):
    text = files["thesis_fixture_params.m"]
    assert "aliv3.rpmv_slope = [" in text and "% [rpm/(V*us)]" in text
    assert "aliv3.omega_per_pwm_slope = [" in text and "% [rad/s/(V*us)]" in text


def test_schema_pins_the_units_sim_params_expects():
    """The JSON Schema and sim.plant.params.SI_UNITS are the same table of SI units."""
    from aliv3_ident.model.params import load_schema

    from sim.plant.params import SI_UNITS

    schema = load_schema()

    def at(node, part):
        if part == "*":
            pp = node.get("patternProperties")
            return next(iter(pp.values())) if pp else node["additionalProperties"]
        return node["properties"][part]

    for pat, unit in SI_UNITS.items():
        node = schema
        for part in pat.split("."):
            node = at(node, part)
        assert node["allOf"][1]["properties"]["unit"] == {"const": unit}, pat


def test_params_tree_is_normalised_to_si_exactly():
    """rpm-based leaves become rad/s-based (value, ci95, stderr) without rounding; SI leaves are kept."""
    from aliv3_ident.model.params import to_si_tree, validate_params

    p = {"motors": {"1": {"rpm_per_volt": {
        "slope": {"value": 0.527157, "unit": "rpm/(V*us)", "stderr": 0.0094587, "ci95": [0.500896, 0.553419]},
        "intercept": {"value": -364.166, "unit": "rpm/V", "stderr": 14.1539},
        "cov_slope_intercept": {"value": -0.132709, "unit": "(rpm/V)^2/us"},
        "r2": {"value": 0.998714, "unit": "1"}}}},
        "vehicle": {"mass": {"value": 1.903, "unit": "kg"}, "arm_length": {"value": 0.3, "unit": "m"}}}
    q = to_si_tree(p)
    rv = q["motors"]["1"]["rpm_per_volt"]
    assert rv["slope"] == {"value": 0.527157 * RPM, "unit": "rad/s/(V*us)", "stderr": 0.0094587 * RPM,
                           "ci95": [0.500896 * RPM, 0.553419 * RPM]}
    assert rv["intercept"]["value"] == -364.166 * RPM and rv["intercept"]["unit"] == "rad/s/V"
    assert rv["cov_slope_intercept"]["value"] == -0.132709 * RPM ** 2
    assert rv["cov_slope_intercept"]["unit"] == "(rad/s/V)^2/us"
    assert rv["r2"] == p["motors"]["1"]["rpm_per_volt"]["r2"] and q["vehicle"] == p["vehicle"]
    assert p["motors"]["1"]["rpm_per_volt"]["slope"]["unit"] == "rpm/(V*us)"   # input untouched
    validate_params({"schema_version": 1, "campaign": "c", "package_version": "0", **q})
    with pytest.raises(ValueError, match=r"motors\.1\.rpm_per_volt\.\w+\.unit: .* was expected"):
        validate_params({"schema_version": 1, "campaign": "c", "package_version": "0", **p})
