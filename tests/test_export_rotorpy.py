"""The RotorPy export in its real consumer (rotorpy's Multirotor and Imu).

1. Trajectory: RotorPy's Multirotor built from the exported module and our nonlinear model (sim.plant.model)
   driven by the same rotor-speed commands (first-order motor lag, tau = 0.05 s, both) for 2 s from
   hover, through a roll and a pitch doublet that also excites yaw (Mz = Q2 - Q4 during the roll
   doublet).  Tolerance: 1e-6 m in position, 1e-6 rad in attitude, 1e-5 rad/s in rates (RotorPy's own
   RK45 at its default tolerances; observed ~1e-9).  A wrong spin mapping misses by > 1e-2 rad.
2. Noise: RotorPy's Imu with the exported noise_density draws samples whose std is sqrt(Pow*f_s).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rotorpy", reason="rotorpy not installed (pip install -e '.[interop]')")
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
import math  # noqa: E402

from scipy.integrate import solve_ivp  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from aliv3_ident.export import build_exports  # noqa: E402

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "params_thesis.yaml"
C = np.diag([1.0, -1.0, -1.0])
DT, T_END, DELTA = 0.01, 2.0, 6.0


def _load_module(text: str, tmp_path: Path, name="rotorpy_thesis_fixture"):
    p = tmp_path / f"{name}.py"
    p.write_text(text)
    spec = importlib.util.spec_from_file_location(name, p)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def mod(tmp_path_factory):
    files, _, _ = build_exports(yaml.safe_load(FIXTURE.read_text()), "rotorpy")
    return _load_module(files["rotorpy_thesis_fixture.py"], tmp_path_factory.mktemp("rotorpy"))


def _command(t: float, w0: float, n: int = 4) -> np.ndarray:
    """Doublet on rotors 2/4 (the ALIV3's roll), then on rotors 1/3 (its pitch), then hover speeds (rad/s)."""
    d = np.zeros(n)
    if t < 0.25:
        d[[1, 3]] = DELTA, -DELTA
    elif t < 0.5:
        d[[1, 3]] = -DELTA, DELTA
    elif t < 0.75:
        d[[0, 2]] = DELTA, -DELTA
    elif t < 1.0:
        d[[0, 2]] = -DELTA, DELTA
    return w0 + d


def _rotorpy_run(vehicle, w0):
    s = dict(vehicle.initial_state)
    out = []
    for k in range(int(round(T_END / DT))):
        s = vehicle.step(s, {"cmd_motor_speeds": _command(k * DT, w0, vehicle.num_rotors)}, DT)
        out.append((s["x"].copy(), Rotation.from_quat(s["q"]).as_matrix(), s["w"].copy()))
    return out


def _our_run(w0, params_file=FIXTURE, n=4):
    sim_params = pytest.importorskip("sim.plant.params", reason="sim/ not importable")
    sim_model = pytest.importorskip("sim.plant.model", reason="sim/ not importable")
    veh = sim_params.load_params(params_file)
    if len(veh.rotor_positions) != n:
        pytest.skip(f"sim.plant.params.Vehicle reads {len(veh.rotor_positions)} of the {n} rotors")
    x = np.zeros(12 + n)
    x[12:] = w0

    def f(t, x, wc):   # sim's rigid body + the first-order motor lag tau (thesis 2.6.3)
        return np.concatenate([sim_model.dynamics(x[:12], x[12:], veh), (wc - x[12:]) / veh.tau])

    out = []
    for k in range(int(round(T_END / DT))):
        x = solve_ivp(f, (0.0, DT), x, args=(_command(k * DT, w0, n),), rtol=1e-10, atol=1e-10).y[:, -1]
        pos = C @ x[6:9]
        R = C @ sim_model.rotation_matrix(*x[9:12]).T @ C      # body FLU -> world z-up
        out.append((pos, R, C @ x[3:6]))
    return out


def _errors(a, b):
    ep = max(np.abs(pa - pb).max() for (pa, _, _), (pb, _, _) in zip(a, b))
    ea = max(np.abs(Rotation.from_matrix(Ra.T @ Rb).as_rotvec()).max() for (_, Ra, _), (_, Rb, _) in zip(a, b))
    ew = max(np.abs(wa - wb).max() for (_, _, wa), (_, _, wb) in zip(a, b))
    return ep, ea, ew


@pytest.fixture(scope="module")
def ours(mod):
    return _our_run(mod.HOVER_ROTOR_SPEED)


def test_rotorpy_mixer_is_singular_and_make_multirotor_uses_the_pseudo_inverse(mod):
    """Documented limitation: RotorPy inverts its mixer, singular without yaw authority (rank 3).

    The property is tested, not one numpy version's reaction to the singular matrix (older numpy
    raises LinAlgError, newer returns entries of ~1e17): the mixer RotorPy builds from the export
    has rank 3 / an enormous condition number, and ``make_multirotor`` uses the pseudo-inverse.
    """
    try:
        plain = Multirotor(mod.quad_params)
    except np.linalg.LinAlgError:
        plain = None                    # exact zero pivot with the thesis's K_T, K_Q
    if plain is not None:
        assert np.linalg.matrix_rank(plain.f_to_TM) == 3
        assert np.linalg.cond(plain.f_to_TM) > 1e12
    v = mod.make_multirotor()
    assert np.linalg.matrix_rank(v.f_to_TM) == 3
    assert np.allclose(v.TM_to_f, np.linalg.pinv(v.f_to_TM))
    assert list(v.rotor_dir) == [1, -1, -1, 1]


def test_rotorpy_flies_the_same_trajectory_as_our_model(mod, ours):
    rp = _rotorpy_run(mod.make_multirotor(), mod.HOVER_ROTOR_SPEED)
    ep, ea, ew = _errors(rp, ours)
    assert ep < 1e-6 and ea < 1e-6 and ew < 1e-5, (ep, ea, ew)
    # the manoeuvre is not trivial: it tilts, yaws and moves the vehicle
    _, R, _ = ours[-1]
    roll, pitch, yaw = Rotation.from_matrix(R).as_euler("xyz")
    assert abs(roll) > 0.05 and abs(pitch) > 0.05 and abs(yaw) > 5e-3
    assert np.linalg.norm(ours[-1][0]) > 0.5


def test_a_wrong_spin_mapping_is_detected(mod, ours):
    """The comparison can fail: RotorPy with rotor_directions = +yaw_sign (spin direction taken for torque direction)."""
    v = mod.make_multirotor()
    v.rotor_dir = -v.rotor_dir
    _, ea, _ = _errors(_rotorpy_run(v, mod.HOVER_ROTOR_SPEED), ours)
    assert ea > 1e-2


def test_exported_dict_values(mod):
    q = mod.quad_params
    assert q["mass"] == 1.903 and (q["Ixx"], q["Iyy"], q["Izz"]) == (0.0367, 0.0262, 0.0504)
    assert q["k_eta"] == 1.4016e-05 and q["k_m"] == 4.1958e-07 and q["tau_m"] == 0.05
    assert list(q["rotor_directions"]) == [1, -1, -1, 1]   # torque about z up: cw (rotors 1, 4) +1, ccw -1
    assert q["tilt"] is False and mod.TILT_MODELLED is False   # RotorPy flies the untilted model, and says so
    assert "NO TILT" in mod.__doc__
    assert [list(v) for v in q["rotor_pos"].values()] == [[0.3, 0, 0], [0, 0.3, 0], [-0.3, 0, 0], [0, -0.3, 0]]
    for k in ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap"):
        assert q[k] == 0.0
    w = 11.1 * (np.array([0.5272, 0.5003, 0.5180, 0.5250]) * 2100
                 + np.array([-364.17, -331.63, -341.19, -360.84])) * 2 * np.pi / 60
    assert np.allclose(mod.ROTOR_SPEED_MAX_PER_ROTOR, w, rtol=1e-14) and q["rotor_speed_max"] == min(mod.ROTOR_SPEED_MAX_PER_ROTOR)
    assert q["rotor_speed_min"] == 0.0
    assert np.allclose(mod.HOVER_ROTOR_SPEED, np.sqrt(1.903 * 9.81 / (4 * 1.4016e-05)), rtol=1e-15)
    assert list(q["rI"]) == [0.0, 0.0, 0.032]                  # 32 mm ABOVE the CG: -0.032 in FRD


def test_imu_noise_density_reproduces_our_per_sample_sigma(mod):
    """RotorPy draws sigma = noise_density * sqrt(f_s/2); with density sqrt(2 Pow) that is sqrt(Pow f_s)."""
    np.random.seed(3)
    imu = mod.make_imu()
    state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3)}
    acc = {"vdot": np.zeros(3), "wdot": np.zeros(3)}
    n = 10000
    a = np.empty((n, 3))
    g = np.empty((n, 3))
    for i in range(n):
        m = imu.measurement(state, acc)
        a[i], g[i] = m["accel"], m["gyro"]
    pow_acc = np.array([0.0212, 0.013, 0.0186])            # Table 3.12, motors on, (m/s^2)^2/Hz
    pow_gyr = np.array([6.1655e-05, 2.4339e-05, 3.0736e-05])
    # std of a normal sample of n: relative standard error 1/sqrt(2n) = 0.7 %; allow 3 %
    assert np.allclose(a.std(axis=0), np.sqrt(pow_acc * 50), rtol=0.03)
    assert np.allclose(g.std(axis=0), np.sqrt(pow_gyr * 50), rtol=0.03)
    # and RotorPy's accelerometer reads the specific force (+g up at rest)
    assert a.mean(axis=0)[2] == pytest.approx(9.81, abs=0.01)


def test_synthetic_noise_is_marked_in_the_export(tmp_path):
    """params leaves flagged synthetic -> the module says so (header and IMU_NOISE_SYNTHETIC)."""
    import yaml

    from aliv3_ident.export.reading import build_model
    from aliv3_ident.export.rotorpy import export_rotorpy

    p = yaml.safe_load(FIXTURE.read_text())
    files, _ = export_rotorpy(build_model(p))
    text = next(iter(files.values()))
    assert "IMU_NOISE_SYNTHETIC = False" in text and "NOISE IS SYNTHETIC" not in text

    def flag(node):
        if isinstance(node, dict):
            if "value" in node and "unit" in node:
                node["synthetic"] = True
            for v in node.values():
                flag(v)
    flag(p["sensors"]["accelerometer"])
    flag(p["sensors"]["gyroscope"])
    text = next(iter(export_rotorpy(build_model(p))[0].values()))
    assert "IMU_NOISE_SYNTHETIC = True" in text and "NOISE IS SYNTHETIC" in text


# ----------------------------------------------------------------------------- other layouts
def _layout_module(p, tmp_path_factory, name):
    files, _, _ = build_exports(p, "rotorpy")
    (text,) = files.values()
    d = tmp_path_factory.mktemp(name)
    (d / "params.yaml").write_text(yaml.safe_dump(p))
    return _load_module(text, d, name), d / "params.yaml"


@pytest.fixture(scope="module")
def xquad(tmp_path_factory):
    from test_export_nrotor import x_quad_params

    return _layout_module(x_quad_params(), tmp_path_factory, "rotorpy_xquad")


@pytest.fixture(scope="module")
def hexa(tmp_path_factory):
    from test_export_nrotor import hexacopter_params

    return _layout_module(hexacopter_params(), tmp_path_factory, "rotorpy_hexa")


def _se3_hover(vehicle, ctrl, w0, target, t_end=5.0):
    """RotorPy's SE3Control holding ``target`` [m] from a 0.2 m offset and a 5 degree roll: positions, angles."""
    from rotorpy.trajectories.hover_traj import HoverTraj

    n = vehicle.num_rotors
    s = {"x": target + np.array([0.2, -0.1, -0.15]), "v": np.zeros(3),
         "q": Rotation.from_euler("x", 5.0, degrees=True).as_quat(), "w": np.zeros(3), "wind": np.zeros(3),
         "rotor_speeds": np.full(n, w0)}
    traj = HoverTraj(x0=target)
    err, ang = [], []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        s = vehicle.step(s, ctrl.update(t, s, traj.update(t)), DT)
        err.append(np.linalg.norm(s["x"] - target))
        ang.append(Rotation.from_quat(s["q"]).magnitude())
    return np.array(err), np.array(ang)


def test_x_quad_is_taken_by_rotorpy_as_it_is(xquad):
    """An X quadrotor has independent yaw: RotorPy's own Multirotor and SE3Control invert its mixer."""
    from rotorpy.controllers.quadrotor_control import SE3Control

    mod, _ = xquad
    assert mod.MIXER_RANK == 4 and mod.MIXER_INVERTIBLE is True
    v = Multirotor(mod.quad_params)
    assert np.allclose(v.TM_to_f @ v.f_to_TM, np.eye(4), rtol=0, atol=1e-12)
    assert list(v.rotor_dir) == [-1, -1, 1, 1]            # ccw, ccw, cw, cw: torque about z up
    assert np.allclose(SE3Control(mod.quad_params).TM_to_f, v.TM_to_f, rtol=1e-15)


def test_x_quad_hover_holds_in_rotorpy(xquad):
    """Open loop at the exported hover speed it stays put; RotorPy's SE3Control holds a hover point."""
    from rotorpy.controllers.quadrotor_control import SE3Control

    mod, _ = xquad
    v = mod.make_multirotor()
    s = dict(v.initial_state)
    for _ in range(200):
        s = v.step(s, {"cmd_motor_speeds": np.full(4, mod.HOVER_ROTOR_SPEED)}, DT)
    assert np.abs(s["x"]).max() < 1e-9 and np.abs(s["w"]).max() < 1e-9
    err, ang = _se3_hover(Multirotor(mod.quad_params), SE3Control(mod.quad_params), mod.HOVER_ROTOR_SPEED,
                          np.array([0.0, 0.0, 1.0]))
    assert err[0] > 0.2 and err[-100:].max() < 0.01 and ang[-100:].max() < math.radians(1.0), (err[-1], ang[-1])


def test_x_quad_flies_the_same_trajectory_as_our_model(xquad):
    mod, path = xquad
    ours = _our_run(mod.HOVER_ROTOR_SPEED, path)
    ep, ea, ew = _errors(_rotorpy_run(mod.make_multirotor(), mod.HOVER_ROTOR_SPEED), ours)
    assert ep < 1e-6 and ea < 1e-6 and ew < 1e-5, (ep, ea, ew)
    assert np.linalg.norm(ours[-1][0]) > 0.1           # the doublets moved it


def test_hexacopter_needs_the_helpers_and_then_hovers(hexa):
    """RotorPy's Multirotor cannot build six rotors (it inverts a 4 x 6 mixer); make_multirotor can, its hover
    speed holds, and make_se3_control's pseudo-inverse allocation holds a hover point."""
    mod, _ = hexa
    with pytest.raises(np.linalg.LinAlgError):
        Multirotor(mod.quad_params)
    v = mod.make_multirotor()
    assert v.num_rotors == 6 and np.linalg.matrix_rank(v.f_to_TM) == 4
    assert np.allclose(v.f_to_TM @ v.TM_to_f, np.eye(4), rtol=0, atol=1e-12)
    s = dict(v.initial_state)
    for _ in range(200):
        s = v.step(s, {"cmd_motor_speeds": np.full(6, mod.HOVER_ROTOR_SPEED)}, DT)
    assert len(s["rotor_speeds"]) == 6
    assert np.abs(s["x"]).max() < 1e-9 and np.abs(s["w"]).max() < 1e-9
    err, ang = _se3_hover(v, mod.make_se3_control(), mod.HOVER_ROTOR_SPEED, np.array([0.0, 0.0, 1.0]))
    assert err[0] > 0.2 and err[-100:].max() < 0.01 and ang[-100:].max() < math.radians(1.0), (err[-1], ang[-1])


def test_hexacopter_flies_the_same_trajectory_as_our_model(hexa):
    mod, path = hexa
    ours = _our_run(mod.HOVER_ROTOR_SPEED, path, n=6)
    ep, ea, ew = _errors(_rotorpy_run(mod.make_multirotor(), mod.HOVER_ROTOR_SPEED), ours)
    assert ep < 1e-6 and ea < 1e-6 and ew < 1e-5, (ep, ea, ew)


def test_aliv3_has_no_se3_control(mod):
    with pytest.raises(ValueError, match="rank 3"):
        mod.make_se3_control()
