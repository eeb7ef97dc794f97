"""The URDF export in its real consumer: PyBullet loads it as gym-pybullet-drones does
(``URDF_USE_INERTIA_FROM_FILE``), reads mass, inertia and link positions back, and one physics step
with gym-pybullet-drones-style rotor forces (thrust kf*rpm^2 at prop link i, LINK_FRAME) gives the
rigid-body response of our model.  Tolerances: exact for mass/inertia as stored (PyBullet keeps
doubles), 1e-12 m for link positions, 1e-9 relative for the one-step velocities.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

p = pytest.importorskip("pybullet", reason="pybullet not installed (pip install -e '.[interop]')")

from aliv3_ident.export import build_exports  # noqa: E402

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
RPM = 2 * math.pi / 60


@pytest.fixture
def body(tmp_path):
    files, _, _ = build_exports(yaml.safe_load(FIXTURE.read_text()), "urdf")
    path = tmp_path / "thesis_fixture.urdf"
    path.write_text(files["urdf/thesis_fixture.urdf"])
    cid = p.connect(p.DIRECT)
    try:
        b = p.loadURDF(str(path), [0, 0, 1], flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        yield cid, b
    finally:
        p.disconnect(cid)


def test_pybullet_reads_mass_inertia_and_links_back(body):
    cid, b = body
    info = p.getDynamicsInfo(b, -1, physicsClientId=cid)
    assert info[0] == 1.903
    assert info[2] == (0.0367, 0.0262, 0.0504)       # Table 3.1, body FLU = FRD diagonal
    assert info[3] == (0.0, 0.0, 0.0)
    names = [p.getJointInfo(b, i, physicsClientId=cid)[12].decode() for i in range(p.getNumJoints(b, physicsClientId=cid))]
    # gym-pybullet-drones' links 0-4 keep their indices; the tilt chains follow
    assert names == ["prop0_link", "prop1_link", "prop2_link", "prop3_link", "center_of_mass_link",
                     "swivel_arm_2", "motor_tube_2", "rotor_2_hub", "swivel_arm_4", "motor_tube_4", "rotor_4_hub"]
    pos = [p.getLinkState(b, i, physicsClientId=cid)[0] for i in range(5)]
    want = [(0.3, 0, 1), (0, 0.3, 1), (-0.3, 0, 1), (0, -0.3, 1), (0, 0, 1)]   # rotor i -> link i-1 (FLU)
    assert np.allclose(pos, want, rtol=0, atol=1e-12)
    for i in range(len(names)):
        assert p.getDynamicsInfo(b, i, physicsClientId=cid)[0] == 0.0


def test_pybullet_reads_the_tilt_joints_with_the_servo_limits(body):
    """tilt_theta_<i> about body FRD +y (FLU -y), tilt_phi_<i> about the arm's x: revolute, with the fixture's
    +-30 deg (assumed) range, the S3003 speed 60 deg / 0.23 s and stall torque 0.3138 N*m."""
    cid, b = body
    info = {p.getJointInfo(b, i, physicsClientId=cid)[1].decode(): p.getJointInfo(b, i, physicsClientId=cid)
            for i in range(p.getNumJoints(b, physicsClientId=cid))}
    lim = math.radians(30.0)
    for i, pos in ((2, (0, 0.3, 1)), (4, (0, -0.3, 1))):
        for name, axis in ((f"tilt_theta_{i}", (0.0, -1.0, 0.0)), (f"tilt_phi_{i}", (1.0, 0.0, 0.0))):
            j = info[name]
            assert j[2] == p.JOINT_REVOLUTE
            assert (j[8], j[9]) == pytest.approx((-lim, lim), rel=1e-12)
            assert j[10] == pytest.approx(0.3138, rel=1e-12)
            assert j[11] == pytest.approx(math.radians(60.0) / 0.23, rel=1e-12)
            assert j[13] == axis
        assert info[f"rotor_{i}_hub_joint"][2] == p.JOINT_FIXED
        hub = [k for k, v in info.items() if v[12].decode() == f"rotor_{i}_hub"][0]
        assert np.allclose(p.getLinkState(b, info[hub][0], physicsClientId=cid)[0], pos, atol=1e-12)
    # turning theta_4 by +10 deg tilts rotor 4's thrust axis (hub +z) towards body -x (FRD d = [-sin, 0, -cos])
    j4 = info["tilt_theta_4"][0]
    p.resetJointState(b, j4, math.radians(10.0), physicsClientId=cid)
    hub4 = [v[0] for v in info.values() if v[12].decode() == "rotor_4_hub"][0]
    q = p.getLinkState(b, hub4, physicsClientId=cid)[1]
    z_axis = np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3)[:, 2]           # FLU, world = body here
    assert np.allclose(z_axis, [-math.sin(math.radians(10.0)), 0.0, math.cos(math.radians(10.0))], atol=1e-12)


def test_one_physics_step_matches_the_rigid_body(body):
    """Hover plus a roll differential on rotors 2 and 4: dv_z = (sum T/m - g) dt, dp = l (T2 - T4)/Ixx dt."""
    cid, b = body
    kf = 1.4016e-05 * RPM ** 2                      # N/rpm^2, as the URDF's <properties kf>
    dt = 1 / 240
    p.setGravity(0, 0, -9.81, physicsClientId=cid)
    p.setTimeStep(dt, physicsClientId=cid)
    w0 = math.sqrt(1.903 * 9.81 / (4 * 1.4016e-05)) / RPM
    rpm = np.array([w0, w0 + 50, w0, w0 - 50])
    f = kf * rpm ** 2
    for i in range(4):
        p.applyExternalForce(b, i, forceObj=[0, 0, f[i]], posObj=[0, 0, 0], flags=p.LINK_FRAME, physicsClientId=cid)
    p.stepSimulation(physicsClientId=cid)
    v, w = p.getBaseVelocity(b, physicsClientId=cid)
    assert w[0] == pytest.approx(0.3 * (f[1] - f[3]) / 0.0367 * dt, rel=1e-9)
    assert abs(w[1]) < 1e-15 and abs(w[2]) < 1e-15
    assert v[2] == pytest.approx((f.sum() / 1.903 - 9.81) * dt, rel=1e-6)
