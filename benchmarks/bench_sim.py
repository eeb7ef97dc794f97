"""Speed benchmark of the simulator (a script, not a test).

    python benchmarks/bench_sim.py [--params PATH] [--repeat 3] [--no-rotorpy]

1. A 10 s closed-loop hover of the ALIV3: plant RK4 at 500 Hz, 6-state lqrd controller at 50 Hz
   (zero-order hold), full motor chain (saturation, dead zone, quantiser, RPM/V lines, assumed lag),
   all sensors on (motors-on noise): in the compiled closed loop (``sim.analysis.fastloop``) and in the
   event loop of ``sim.plant.simulate`` (Python controller between compiled plant steps).
2. The same 10 s hover in RotorPy (``pip install rotorpy``, the project's optional ``interop``
   extra), when it imports: the same vehicle (mass, inertia, rotor layout and spin, K_T, K_Q,
   tau), ``aero=False`` (the thesis has no drag), sim_rate 500 Hz, its default IMU, and the same
   LQR + motor chain wrapped as a RotorPy controller (held at 50 Hz). RotorPy's own SE3Control
   cannot fly this vehicle (yaw is not controllable by rotor speeds: its mixer is singular). The
   ratio RotorPy time / our (compiled) time is measured in the same run: target >= 500x, PASS/FAIL.
3. Throughput of ``simulate_batch`` in vehicle-steps per second (plant steps x vehicles / wall
   time) for N = 1, 100, 1000.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.control.lqr import Q6, R6, STATES6_INDEX, LQRController, lqrd  # noqa: E402
from sim.control.linearize import linearize, reduce_to_6  # noqa: E402
from sim.plant.model import MotorOptions, hover_trim, motor_command  # noqa: E402
from sim.plant.params import load_params  # noqa: E402
from sim.plant.sensors import SensorOptions  # noqa: E402
from sim.analysis import fastloop  # noqa: E402
from sim.plant.simulate import simulate_batch  # noqa: E402

PLANT_HZ, CTRL_HZ, DURATION = 500.0, 50.0, 10.0
TARGET_RATIO = 500.0


def _controller(veh):
    lin6 = reduce_to_6(linearize(veh))
    K = lqrd(lin6.A, lin6.B, Q6, R6, 1.0 / CTRL_HZ).K
    return LQRController(K, hover_trim(veh).pwm, states=STATES6_INDEX)


def _best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def bench_ours(veh, repeat, compiled: bool = True):
    """Best time [s] of the 10 s hover: the compiled closed loop (``compiled``) or the event loop."""
    ctrl = _controller(veh)
    x0 = hover_trim(veh).x
    fly = fastloop.simulate_batch if compiled else simulate_batch
    kw = dict(seed=[1], plant_rate=PLANT_HZ, control_rate=CTRL_HZ, motors=MotorOptions(), sensors=SensorOptions())

    def run():
        return fly([veh], x0[None], DURATION, ctrl, **kw)
    run()                                   # compile / load once, outside the timing
    t, res = _best(run, repeat)
    x = res.x[0, -1]
    return t, float(np.linalg.norm(x[6:9] - x0[6:9])), float(np.degrees(np.abs(x[9:11]).max())), res.info["engine"]


def bench_rotorpy(veh, repeat):
    try:
        from rotorpy.environments import Environment
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.multirotor import Multirotor
    except Exception as exc:  # noqa: BLE001 - any import problem means "skip"
        return None, f"skipped: rotorpy not importable ({type(exc).__name__}: {exc})"
    M = np.diag([1.0, -1.0, -1.0])  # FRD/NED <-> FLU/z-up world (180 deg about x)
    pos = veh.rotor_positions @ M
    params = {
        "mass": veh.mass, "Ixx": veh.inertia[0], "Iyy": veh.inertia[1], "Izz": veh.inertia[2],
        "Ixy": 0.0, "Iyz": 0.0, "Ixz": 0.0, "num_rotors": 4, "rotor_radius": 0.127,
        "rotor_pos": {f"r{i + 1}": pos[i] for i in range(4)},
        "rotor_directions": -veh.yaw_sign,          # RotorPy's M_yaw is about z-up
        "rI": np.zeros(3), "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0,
        "k_eta": veh.K_T, "k_m": veh.K_Q, "k_d": 0.0, "k_z": 0.0, "k_h": 0.0, "k_flap": 0.0,
        "tau_m": veh.tau, "rotor_speed_min": 0.0, "rotor_speed_max": 2000.0, "motor_noise_std": 0.0,
    }
    trim = hover_trim(veh)
    init = {"x": np.array([0.0, 0.0, 1.0]), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]),
            "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": trim.omega.copy()}
    ctrl = _controller(veh)
    motors = MotorOptions()

    class Wrapped:
        """Our LQR + motor chain as a RotorPy controller, held at 50 Hz."""

        def __init__(self):
            self.k = 0
            self.cmd = None

        def update(self, t, state, flat):
            if self.k % int(PLANT_HZ / CTRL_HZ) == 0:
                from scipy.spatial.transform import Rotation
                R = M @ Rotation.from_quat(state["q"]).as_matrix() @ M   # body FRD -> NED
                S = R.T
                x = np.zeros(12)
                x[0:3] = S @ (M @ state["v"])
                x[3:6] = M @ state["w"]
                x[6:9] = M @ state["x"]
                x[9] = np.arctan2(S[1, 2], S[2, 2])
                x[10] = -np.arcsin(np.clip(S[0, 2], -1, 1))
                x[11] = np.arctan2(S[0, 1], S[0, 0])
                pwm = ctrl(t, None, x[None, :])
                self.cmd = motor_command(pwm, veh, motors)[0]
            self.k += 1
            return {"cmd_motor_speeds": self.cmd, "cmd_thrust": 0.0, "cmd_moment": np.zeros(3),
                    "cmd_q": np.array([0, 0, 0, 1.0]), "cmd_w": np.zeros(3), "cmd_v": np.zeros(3),
                    "cmd_acc": np.zeros(3)}

    def make_vehicle():
        try:
            return Multirotor(params, initial_state=init, control_abstraction="cmd_motor_speeds", aero=False)
        except np.linalg.LinAlgError:
            # RotorPy inverts its thrust/moment allocation matrix at construction. For this layout
            # it is singular (Mz is a combination of Mx, My): numpy usually returns ~1e17 entries
            # silently (condition number ~6e17), but may raise. The allocator is not used with
            # cmd_motor_speeds: build with a regular spin pattern and restore the true one.
            p = dict(params, rotor_directions=np.array([1.0, -1.0, 1.0, -1.0]))
            v = Multirotor(p, initial_state=init, control_abstraction="cmd_motor_speeds", aero=False)
            v.rotor_dir = params["rotor_directions"]
            return v

    def run():
        env = Environment(vehicle=make_vehicle(), controller=Wrapped(), trajectory=HoverTraj(x0=np.array([0, 0, 1.0])),
                          sim_rate=PLANT_HZ)
        return env.run(t_final=DURATION, use_mocap=False, terminate=False, plot=False, animate_bool=False,
                       verbose=False)
    t, res = _best(run, repeat)
    xf = res["state"]["x"][-1]
    return t, f"final position error {np.linalg.norm(xf - [0, 0, 1.0]):.3f} m"


def bench_batch(veh, Ns, duration):
    ctrl = _controller(veh)
    out = {}
    x0 = hover_trim(veh).x
    for N in Ns:
        vs = [veh] * N
        X0 = np.repeat(x0[None], N, axis=0)
        X0[:, 9] = np.linspace(-0.05, 0.05, N)
        t0 = time.perf_counter()
        fastloop.simulate_batch(vs, X0, duration, ctrl, seed=list(range(N)), plant_rate=PLANT_HZ, control_rate=CTRL_HZ,
                       motors=MotorOptions(), sensors=SensorOptions(), record_rate=CTRL_HZ)
        dt = time.perf_counter() - t0
        out[N] = N * duration * PLANT_HZ / dt
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default=str(ROOT / "tests" / "fixtures" / "params_thesis.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-rotorpy", action="store_true")
    a = ap.parse_args(argv)
    veh = load_params(a.params)
    print(f"params: {a.params}")
    t_ev, *_ = bench_ours(veh, a.repeat, compiled=False)
    t_ours, dpos, datt, eng = bench_ours(veh, max(a.repeat, 5))
    print(f"event loop 10 s closed-loop hover (500 Hz plant, 50 Hz LQR, sensors on): {t_ev:.4f} s (best of {a.repeat})")
    print(f"ours [{eng}] 10 s closed-loop hover, same: {t_ours:.4f} s; final position error {dpos:.3f} m, "
          f"attitude {datt:.3f} deg; {t_ev / t_ours:.0f}x the event loop")
    rc = 0
    if a.no_rotorpy:
        print("rotorpy skipped (--no-rotorpy)")
    else:
        t_rp, msg = bench_rotorpy(veh, max(1, min(a.repeat, 2)))
        if t_rp is None:
            print(f"rotorpy {msg}")
        else:
            ratio = t_rp / t_ours
            ok = ratio >= TARGET_RATIO
            rc = 0 if ok else 1
            print(f"rotorpy 10 s hover, same vehicle and controller, sim_rate 500 Hz: {t_rp:.3f} s; {msg}")
            print(f"ratio rotorpy / ours = {ratio:.0f}x (target >= {TARGET_RATIO:g}x): {'PASS' if ok else 'FAIL'}")
    rates = bench_batch(veh, (1, 100, 1000), duration=2.0)
    for N, r in rates.items():
        print(f"simulate_batch N = {N:5d}: {r:,.0f} vehicle-steps/s ({r / PLANT_HZ:,.1f} vehicle-seconds/s)")
    return rc


if __name__ == "__main__":
    sys.exit(main())
