"""The Gazebo exports in the parser Gazebo itself uses: libsdformat (``sdf::Root::Load``) loads each
model.sdf without errors and reports the links' masses, inertias and poses, the joints and the plugins.

Needs g++ and the Debian package ``libsdformat-dev`` (SDFormat 12, the parser of gz-sim 6 and able to
read SDF 1.6 for Gazebo Classic); skips with a reason otherwise.  Tolerance: 1e-15 relative (doubles
printed with 17 digits).  Gazebo itself (physics, the plugins' .so) is not run here.
"""

from __future__ import annotations

import glob
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from aliv3_ident.export import build_exports

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
GXX = shutil.which("g++")
SDF_INC = sorted(glob.glob("/usr/include/sdformat-*"))
MATH_INC = sorted(glob.glob("/usr/include/ignition/math*")) + sorted(glob.glob("/usr/include/gz/math*"))
UTILS_INC = sorted(glob.glob("/usr/include/ignition/utils*")) + sorted(glob.glob("/usr/include/gz/utils*"))
pytestmark = pytest.mark.skipif(not (GXX and SDF_INC and MATH_INC),
                                reason="needs g++ and libsdformat-dev (apt-get install libsdformat-dev)")

CHECKER = r"""
#include <iostream>
#include <sdf/Root.hh>
#include <sdf/Model.hh>
#include <sdf/Link.hh>
#include <sdf/Joint.hh>
#include <sdf/JointAxis.hh>
int main(int argc, char **argv) {
  sdf::Root root;
  sdf::Errors errors = root.Load(argv[1]);
  for (auto &e : errors) std::cout << "ERROR " << e.Message() << "\n";
  if (!errors.empty()) return 1;
  const sdf::Model *m = root.Model();
  if (!m) { std::cout << "ERROR no model\n"; return 2; }
  std::cout.precision(17);
  std::cout << "model " << m->Name() << "\n";
  for (uint64_t i = 0; i < m->LinkCount(); ++i) {
    const sdf::Link *l = m->LinkByIndex(i);
    auto mm = l->Inertial().MassMatrix();
    auto pos = l->RawPose().Pos();
    std::cout << "link " << l->Name() << " " << mm.Mass() << " " << mm.Ixx() << " " << mm.Iyy() << " " << mm.Izz()
              << " " << mm.Ixy() << " " << pos.X() << " " << pos.Y() << " " << pos.Z() << "\n";
  }
  for (uint64_t i = 0; i < m->JointCount(); ++i) {
    const sdf::Joint *j = m->JointByIndex(i);
    std::cout << "joint " << j->Name() << " " << j->ParentLinkName() << " " << j->ChildLinkName();
    const sdf::JointAxis *a = j->Axis(0);
    if (a) {
      auto xyz = a->Xyz();
      std::cout << " " << (j->Type() == sdf::JointType::REVOLUTE ? "revolute" : "other") << " " << xyz.X() << " "
                << xyz.Y() << " " << xyz.Z() << " " << a->Lower() << " " << a->Upper() << " " << a->Effort() << " "
                << a->MaxVelocity();
    }
    std::cout << "\n";
  }
  for (auto p = m->Element()->GetElement("plugin"); p; p = p->GetNextElement("plugin"))
    std::cout << "plugin " << p->Get<std::string>("filename") << " " << p->GetElement("motorConstant")->Get<double>()
              << " " << p->GetElement("turningDirection")->Get<std::string>() << "\n";
  return 0;
}
"""


@pytest.fixture(scope="module")
def checker(tmp_path_factory):
    d = tmp_path_factory.mktemp("sdfcheck")
    (d / "check.cc").write_text(CHECKER)
    lib = "sdformat" + SDF_INC[-1].split("-")[-1].split(".")[0]
    cmd = [GXX, "-std=c++17", "-O0", "check.cc", f"-I{SDF_INC[-1]}", f"-I{MATH_INC[-1]}"] + \
          [f"-I{u}" for u in UTILS_INC[-1:]] + [f"-l{lib}", "-o", "check"]
    r = subprocess.run(cmd, cwd=d, capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        pytest.skip(f"could not build the libsdformat checker: {r.stderr[-400:]}")
    return d / "check"


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    files, _, _ = build_exports(yaml.safe_load(FIXTURE.read_text()), "all")
    d = tmp_path_factory.mktemp("models")
    out = {}
    for kind in ("gazebo", "gz"):
        path = d / kind / "model.sdf"
        path.parent.mkdir()
        path.write_text(files[f"{kind}/thesis_fixture/model.sdf"])
        out[kind] = path
    return out


@pytest.mark.parametrize("kind", ["gazebo", "gz"])
def test_libsdformat_loads_the_model(checker, models, kind):
    r = subprocess.run([str(checker), str(models[kind])], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [l.split() for l in r.stdout.splitlines()]
    links = {l[1]: [float(x) for x in l[2:]] for l in lines if l[0] == "link"}
    joints = {l[1]: l[2:4] for l in lines if l[0] == "joint"}
    axes = {l[1]: [l[4]] + [float(x) for x in l[5:]] for l in lines if l[0] == "joint"}
    plugins = [l[1:] for l in lines if l[0] == "plugin"]
    tilt_links = {f"{n}_{i}" for n in ("swivel_arm", "motor_tube") for i in (2, 4)}
    assert set(links) == {"base_link", "rotor_1", "rotor_2", "rotor_3", "rotor_4"} | tilt_links
    total = sum(v[0] for v in links.values())
    assert total == pytest.approx(1.903, rel=1e-15)
    # assembled inertia about the CG (links on the axes, base CoM at the origin to rounding): Table 3.1, FLU
    I = np.array(links["base_link"][1:4])
    for name in links:
        if name != "base_link":
            m, ixx, iyy, izz, _, x, y, z = links[name]
            I += [ixx + m * (y * y + z * z), iyy + m * (x * x + z * z), izz + m * (x * x + y * y)]
    assert np.allclose(I, [0.0367, 0.0262, 0.0504], rtol=1e-14, atol=0)
    assert [links[f"rotor_{i}"][5:8] for i in (1, 2, 3, 4)] == [[0.3, 0, 0], [0, 0.3, 0], [-0.3, 0, 0], [0, -0.3, 0]]
    parents = {"1": "base_link", "2": "motor_tube_2", "3": "base_link", "4": "motor_tube_4"}
    want = {f"rotor_{i}_joint": [parents[i], f"rotor_{i}"] for i in "1234"}
    for i in (2, 4):
        want[f"tilt_theta_{i}"] = ["base_link", f"swivel_arm_{i}"]
        want[f"tilt_phi_{i}"] = [f"swivel_arm_{i}", f"motor_tube_{i}"]
    assert joints == want
    # the tilt joints with the servo limits (fixture: +-30 deg assumed, S3003 60 deg / 0.23 s, 0.3138 N*m)
    lim = math.radians(30.0)
    for i in (2, 4):
        assert axes[f"tilt_theta_{i}"] == ["revolute", 0, -1, 0, -lim, lim, 0.3138, math.radians(60.0) / 0.23]
        assert axes[f"tilt_phi_{i}"] == ["revolute", 1, 0, 0, -lim, lim, 0.3138, math.radians(60.0) / 0.23]
    assert len(plugins) == 4 and all(float(pl[1]) == 1.4016e-05 for pl in plugins)
    # Gazebo's turningDirection is the physical spin seen from above: params.yaml's own labels
    assert [pl[2] for pl in plugins] == ["cw", "ccw", "ccw", "cw"]


@pytest.mark.parametrize("kind", ["gazebo", "gz"])
def test_libsdformat_loads_a_hexacopter(checker, tmp_path, kind):
    """Six rotor links at the tree's positions (FLU), six plugins with the physical spins, no tilt joints."""
    from test_export_nrotor import HEX_SPINS, hexacopter_params, positions_frd

    p = hexacopter_params()
    files, _, _ = build_exports(p, kind)
    path = tmp_path / kind / "model.sdf"
    path.parent.mkdir()
    path.write_text(files[f"{kind}/layout_6_rotors/model.sdf"])
    r = subprocess.run([str(checker), str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [l.split() for l in r.stdout.splitlines()]
    links = {l[1]: [float(x) for x in l[2:]] for l in lines if l[0] == "link"}
    joints = {l[1]: l[2:4] for l in lines if l[0] == "joint"}
    plugins = [l[1:] for l in lines if l[0] == "plugin"]
    assert set(links) == {"base_link"} | {f"rotor_{i}" for i in range(1, 7)}
    assert sum(v[0] for v in links.values()) == pytest.approx(1.903, rel=1e-15)
    want = positions_frd(p) * np.array([1.0, -1.0, -1.0])
    assert np.allclose([links[f"rotor_{i}"][5:8] for i in range(1, 7)], want, rtol=0, atol=1e-15)
    assert joints == {f"rotor_{i}_joint": ["base_link", f"rotor_{i}"] for i in range(1, 7)}
    assert [pl[2] for pl in plugins] == HEX_SPINS
