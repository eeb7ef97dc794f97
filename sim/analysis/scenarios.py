"""Named simulation scenarios of thesis Chapter 4 (Figures 4.1, 4.4, 4.7-4.12).

Every scenario returns a :class:`ScenarioResult` with the trajectory DataFrame (columns with
units: ``t_s, U_m_s, ..., phi_rad, ..., omega1_rad_s, ..., pwm1_us, ...``), the sensor samples and
JSON-able metrics. Controllers use the true state (the thesis's "ideal" loops); the sensors are
simulated and recorded anyway (motors-on noise).

"Continuous" controllers run at the plant rate (250 Hz, i.e. quasi-continuous, as the thesis's
continuous Simulink model: the fastest closed-loop pole, -15.9 rad/s, moves 0.064 rad per 4 ms
step); "discrete" ones at 50 Hz with the ``lqrd`` gain and a zero-order hold.  Against 500 Hz, on
the default campaign, every check keeps its status at 60 % of the cost: rise and settling times
move by < 0.5 %, the overshoots (all below 1 %) by at most 0.02 percentage points, the final errors
by < 2 %.  What the quantiser's limit cycle sets around hover depends on the rate: hover6's mean and
mse of phi/theta by up to 5 %, and its sub-1e-4 deg attitude std (Table 4.4's "std") from 4e-5 deg
at 500 Hz to 1.2e-4 deg at 250 Hz (the thesis prints 2e-4): it is compared as an order of magnitude only.
The motor chain is the thesis's (saturation, dead zone, quantiser, RPM/V lines, no lag: Figure
2.19 has none) unless a scenario says otherwise; ``hover6_ic_lag`` adds the assumed lag.

Choices the thesis leaves open (documented here and in ``meta``):

- ``lqr12_steps``: Figure 4.2's reference set is only a picture; we use X: 0 -> 1 m at 1 s,
  Y: 0 -> 1 m at 6 s, Z: -1 -> -2 m at 11 s (1 m up), psi: 0 -> 10 deg at 16 s, 25 s in all.
- ``hover6_perturbed`` (second test, Figure 4.9): the perturbation is not given; while hovering
  at Z = -1 m, phi and theta jump by +0.2 rad at t = 2 s (metrics measured from the jump).
- Table 4.4 statistics (mse, std, mean of phi, theta in deg) are taken for t >= 5 s, after the
  initial transient (the thesis's std of 0.0002 deg can only be a steady-state figure).
- ``hover6_ic``: X0 = [0, 0, 0, -2, 0.2, 0.2] (the 7-entry vector printed in 4.3.1 read as in
  thesis erratum E7 (docs/thesis_errata.md)).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from sim.analysis import fastloop
from sim.control.laws import feedback_rows
from sim.control.lqr import (Q6, Q12, STATES6_INDEX, input_weight, LQRController, lqr, lqr_controllable, lqrd,
                      step_metrics)
from sim.control.linearize import linearize, reduce_to_6
from sim.plant.model import MotorOptions, hover_trim
from sim.plant.params import Vehicle
from sim.plant.sensors import SensorOptions
from sim.plant.simulate import OpenLoop, SimResult, simulate

__all__ = ["ScenarioResult", "SCENARIOS", "STANDARD", "run_scenario", "run_scenarios", "attitude_stats", "design"]

PLANT_RATE = 250.0
CTRL_RATE_DISCRETE = 50.0


@dataclass
class ScenarioResult:
    """Outcome of one scenario: ``sim`` (SimResult), ``trajectory`` and ``measurements`` DataFrames,
    ``metrics`` (JSON-able dict) and ``meta`` (description, thesis figure, settings).

    Attributes
    ----------
    name : str
        Scenario name (a key of :data:`SCENARIOS`).
    sim : SimResult
        The run (SI, PWM in us).
    trajectory, measurements : pandas.DataFrame
        Vehicle 0's states and sensor readings (``SimResult.frame(0)``, ``SimResult.meas_frame(0)``).
    metrics : dict
        JSON-able results of the scenario (units in the key names).
    meta : dict
        ``name``, description, thesis figure, settings.
    """

    name: str
    sim: SimResult
    trajectory: object
    measurements: object
    metrics: dict
    meta: dict = field(default_factory=dict)


def design(vehicle: Vehicle, Ts: float = 1.0 / CTRL_RATE_DISCRETE) -> dict:
    """Trim, linear models and the three gains used by the scenarios.

    Parameters
    ----------
    vehicle : Vehicle
        The design vehicle.
    Ts : float
        Period of the discrete 6-state gain ``K6d`` [s].

    Returns
    -------
    dict
        ``trim``, ``lin`` (12 states), ``lin6``, ``K12`` (controllable-subspace LQR), ``K6``
        (continuous) and ``K6d`` (``lqrd``) [us per state unit].
    """
    trim = hover_trim(vehicle)
    lin = linearize(vehicle)
    lin6 = reduce_to_6(lin)
    return {"trim": trim, "lin": lin, "lin6": lin6,
            "K12": lqr_controllable(lin.A, lin.B, Q12, input_weight(lin.B.shape[1])).K,
            "K6": lqr(lin6.A, lin6.B, Q6, input_weight(lin6.B.shape[1])).K,
            "K6d": lqrd(lin6.A, lin6.B, Q6, input_weight(lin6.B.shape[1]), Ts).K}


def attitude_stats(t, x, t_from: float = 0.0) -> dict:
    """Table 4.4 statistics of phi and theta [deg]: mse (about 0), std and mean, for t >= t_from.

    Parameters
    ----------
    t : (K,) array
        Times [s].
    x : (K, 12) array
        States (SI; phi, theta in rad).
    t_from : float
        Start of the window [s].
    """
    sel = np.asarray(t) >= t_from
    out = {}
    for name, i in (("phi", 9), ("theta", 10)):
        a = np.degrees(x[sel, i])
        out[name] = {"mse_deg2": float(np.mean(a ** 2)), "std_deg": float(np.std(a)),
                     "mean_deg": float(np.mean(a))}
    return out


def _drift(t, x) -> dict:
    return {"horizontal_drift_m": float(np.hypot(x[-1, 6], x[-1, 7])),
            "yaw_final_deg": float(np.degrees(x[-1, 11])),
            "z_final_m": float(x[-1, 8])}


def _steps(t, x, names=("Z", "phi", "theta"), ref=None) -> dict:
    idx = {"Z": 8, "phi": 9, "theta": 10}
    ref = ref or {"Z": -1.0, "phi": 0.0, "theta": 0.0}
    out = {}
    for n in names:
        y = x[:, idx[n]]
        if abs(y[0] - ref[n]) < 0.01:  # no step in this state (m or rad)
            continue
        out[n] = step_metrics(t, y, y0=y[0], y_final=ref[n])
    return out


def _x0(Z=-1.0, phi=0.0, theta=0.0):
    x = np.zeros(12)
    x[8], x[9], x[10] = Z, phi, theta
    return x


@dataclass
class _Spec:
    """One scenario as a plant run (initial state, controller, motor chain) and its metrics.

    ``K`` None means open loop at ``pwm0``; otherwise ``u = pwm0 - K (x[states] - ref)`` at
    ``control_rate`` [Hz]. ``post(t, x)`` turns the trajectory (t [s], x (K, 12) SI) into the
    metrics.
    """

    x0: np.ndarray
    duration: float
    motors: MotorOptions
    pwm0: np.ndarray
    K: np.ndarray | None
    states: tuple | None
    ref: object
    control_rate: float
    impulses: tuple
    post: Callable
    meta: dict

    def controller(self):
        """The scenario's controller for a single run."""
        if self.K is None:
            return OpenLoop(self.pwm0)
        return LQRController(self.K, self.pwm0, states=self.states, x_ref=self.ref)


class _Scenario:
    """A named scenario: ``build(vehicle, duration, seed, d)`` gives its :class:`_Spec` (``d`` the
    :func:`design`, computed when None); calling it flies it alone and returns (sim, metrics, meta)."""

    def __init__(self, build: Callable):
        self.build = build

    def __call__(self, vehicle, duration=None, seed=0):
        sp = self.build(vehicle, duration, seed, None)
        sim = simulate(vehicle, sp.x0, sp.duration, sp.controller(), seed=seed, plant_rate=PLANT_RATE,
                       control_rate=sp.control_rate, motors=sp.motors, sensors=SensorOptions(),
                       impulses=sp.impulses)
        return sim, sp.post(sim.t, sim.x[0]), sp.meta


#: Table 4.4 statistics are taken after this initial transient [s]
STATS_FROM_S = 5.0
#: hover6_perturbed: attitude jump phi, theta += 0.2 rad at this time [s]
PERTURB_T_S = 2.0
PERTURB_RAD = 0.2

_DEFAULT_REF = _x0()


def _hover_family(x0, default_duration, discrete, motors, figure, description, stats: bool,
                  impulses=()):
    def build(vehicle, duration, seed, d):
        duration = default_duration if duration is None else duration
        d = design(vehicle) if d is None else d

        def post(t, x):
            metrics = {"final": _drift(t, x)}
            if stats:
                metrics["attitude"] = attitude_stats(t, x, STATS_FROM_S)
                metrics["attitude_stats_from_s"] = STATS_FROM_S
            else:
                t_step = impulses[0][0] if impulses else 0.0
                sel = t >= t_step
                metrics["step"] = _steps(t[sel] - t_step, x[sel])
            return metrics

        meta = {"figure": figure, "description": description, "x0": list(map(float, x0)),
                "impulses": [{"t_s": float(ti), "dx": list(map(float, dx))} for ti, dx in impulses],
                "controller": "6-state lqrd @ 50 Hz (ZOH)" if discrete else f"6-state continuous LQR @ {PLANT_RATE:g} Hz",
                "motors": vars(motors).copy(), "duration_s": duration, "seed": seed}
        return _Spec(x0=x0, duration=duration, motors=motors, pwm0=d["trim"].pwm,
                     K=d["K6d"] if discrete else d["K6"], states=tuple(STATES6_INDEX), ref=None,
                     control_rate=CTRL_RATE_DISCRETE if discrete else PLANT_RATE,
                     impulses=tuple(impulses), post=post, meta=meta)
    return _Scenario(build)


def _open_loop_build(vehicle, duration, seed, d):
    duration = 5.0 if duration is None else duration
    trim = hover_trim(vehicle) if d is None else d["trim"]
    motors = MotorOptions.thesis()

    def post(t, x):
        dev = np.sqrt(np.sum((x[:, 6:9] - trim.x[6:9]) ** 2, axis=1))
        att = np.degrees(np.max(np.abs(x[:, 9:11]), axis=1))
        first = lambda m: float(t[np.argmax(m)]) if np.any(m) else None  # noqa: E731
        return {"final": _drift(t, x), "max_attitude_deg": float(att.max()),
                "position_error_final_m": float(dev[-1]),
                "t_attitude_gt_10deg_s": first(att > 10.0), "t_position_gt_1m_s": first(dev > 1.0),
                "diverges": bool(dev[-1] > 0.5 or att.max() > 10.0)}

    meta = {"figure": "4.1", "description": "open loop from hover, trim PWM through the quantiser",
            "motors": vars(motors).copy(), "duration_s": duration, "seed": seed}
    return _Spec(x0=trim.x, duration=duration, motors=motors, pwm0=trim.pwm, K=None, states=None, ref=None,
                 control_rate=CTRL_RATE_DISCRETE, impulses=(), post=post, meta=meta)


LQR12_STEPS = ((1.0, "X", 1.0), (6.0, "Y", 1.0), (11.0, "Z", -2.0), (16.0, "psi", np.radians(10.0)))
_LQR12_IDX = {"X": 6, "Y": 7, "Z": 8, "psi": 11}


def _lqr12_ref(t):
    """Reference of ``lqr12_steps`` at time t [s]: the steps of ``LQR12_STEPS`` taken so far."""
    r = _x0()
    for ts, n, val in LQR12_STEPS:
        if t >= ts - 1e-12:
            r[_LQR12_IDX[n]] = val
    return r


def _lqr12_build(vehicle, duration, seed, d):
    duration = 25.0 if duration is None else duration
    d = design(vehicle) if d is None else d
    idx = _LQR12_IDX
    motors = MotorOptions.thesis()

    def post(t, x):
        final_ref = _lqr12_ref(duration)
        metrics = {"final_error": {n: float(x[-1, i] - final_ref[i]) for n, i in idx.items()},
                   "follows": {}, "step": {}}
        for k, (ts, n, val) in enumerate(LQR12_STEPS):
            sel = t >= ts
            i = idx[n]
            y = x[sel, i]
            y0 = float(np.interp(ts, t, x[:, i]))
            te = LQR12_STEPS[k + 1][0] if k + 1 < len(LQR12_STEPS) else duration
            seg = t[sel] <= te
            err = abs(float(x[t <= te][-1, i]) - val)
            metrics["follows"][n] = bool(err < 0.1 * abs(val - y0))
            if metrics["follows"][n]:
                metrics["step"][n] = step_metrics(t[sel][seg], y[seg], y0=y0, y_final=val)
        return metrics

    meta = {"figure": "4.4", "description": "12-state ideal LQR following steps in X, Y, Z, psi "
            "(Figure 4.2's reference set is a picture only; steps chosen of similar size)",
            "steps": [{"t_s": ts, "state": n, "value": float(v)} for ts, n, v in LQR12_STEPS],
            "controller": f"12-state LQR on the controllable subspace @ {PLANT_RATE:g} Hz",
            "motors": vars(motors).copy(), "duration_s": duration, "seed": seed}
    return _Spec(x0=_x0(), duration=duration, motors=motors, pwm0=d["trim"].pwm, K=d["K12"], states=None,
                 ref=_lqr12_ref, control_rate=PLANT_RATE, impulses=(), post=post, meta=meta)


class _RowControllers:
    """The controllers of several scenarios as one batch controller (row i = scenario i).

    Called at the plant rate; each group of rows with the same law and rate recomputes only on its
    own clock and holds its output in between (zero-order hold), so row i receives exactly what
    ``specs[i].controller()`` would give at ``specs[i].control_rate``. The state feedback is
    :func:`sim.control.laws.feedback_rows` with one gain per row, the sums of
    :class:`sim.control.lqr.LQRController` in the same order.

    Parameters
    ----------
    specs : sequence of _Spec
    plant_rate : float
        Rate of the calls [Hz].
    """

    #: compiled by :mod:`sim.analysis.fastloop` (per-row clocks, gains and references)
    KERNEL = "row_controllers"

    def __init__(self, specs, plant_rate: float):
        self.plant_rate = float(plant_rate)
        self.out = np.zeros((len(specs), len(np.atleast_1d(specs[0].pwm0))))
        groups: dict = {}
        for i, sp in enumerate(specs):
            every = int(round(plant_rate / sp.control_rate))
            key = ("open", every) if sp.K is None else ("lqr", sp.states, every)
            groups.setdefault(key, []).append(i)
        self.groups = []
        for key, rows in groups.items():
            sps = [specs[i] for i in rows]
            g = {"rows": np.array(rows), "every": key[-1], "open": key[0] == "open",
                 "u0": np.array([np.asarray(sp.pwm0, float) for sp in sps])}
            if not g["open"]:
                idx = np.arange(12) if key[1] is None else np.asarray(key[1], int)
                g["idx"] = idx
                g["ix"] = np.ix_(g["rows"], idx)
                g["psi"] = np.flatnonzero(idx == 11)
                g["K"] = np.stack([np.asarray(sp.K, float) for sp in sps])
                g["refs"] = [_DEFAULT_REF if sp.ref is None else sp.ref for sp in sps]
                g["timed"] = any(callable(r) for r in g["refs"])
                if not g["timed"]:  # fixed references: their controlled entries once
                    g["ref_idx"] = np.array([np.asarray(r, float) for r in g["refs"]])[:, idx]
            self.groups.append(g)

    def __call__(self, t, meas, x):
        j = int(round(t * self.plant_rate))
        for g in self.groups:
            if j % g["every"]:
                continue
            rows = g["rows"]
            if g["open"]:
                self.out[rows] = g["u0"]
                continue
            if g["timed"]:
                ref = np.array([np.asarray(r(t) if callable(r) else r, float) for r in g["refs"]])[:, g["idx"]]
            else:
                ref = g["ref_idx"]
            e = x[g["ix"]] - ref
            if g["psi"].size:
                e[:, g["psi"]] = (e[:, g["psi"]] + np.pi) % (2 * np.pi) - np.pi
            self.out[rows] = feedback_rows(e, g["K"], g["u0"])
        return self.out.copy()


THESIS = MotorOptions.thesis()
SCENARIOS: dict[str, Callable] = {
    "open_loop": _Scenario(_open_loop_build),
    "lqr12_steps": _Scenario(_lqr12_build),
    "hover6": _hover_family(_x0(), 20.0, False, THESIS, "4.7",
                            "6-state continuous LQR, hover at -1 m from rest", stats=True),
    "hover6_perturbed": _hover_family(_x0(), 12.0, False, THESIS, "4.9",
                                      "6-state continuous LQR hovering at -1 m, attitude perturbation "
                                      "phi, theta += 0.2 rad at t = 2 s", stats=False,
                                      impulses=((PERTURB_T_S, _x0(Z=0.0, phi=PERTURB_RAD, theta=PERTURB_RAD)),)),
    "hover6_ic": _hover_family(_x0(Z=-2.0, phi=0.2, theta=0.2), 10.0, False, THESIS, "4.8",
                               "6-state continuous LQR from X0=[0,0,0,-2,0.2,0.2]", stats=False),
    "hover6_noquant": _hover_family(_x0(), 20.0, False, MotorOptions.thesis(quantizer=False), "4.10",
                                    "6-state continuous LQR from rest, without the quantiser", stats=True),
    "hover6_discrete": _hover_family(_x0(), 20.0, True, THESIS, "4.11",
                                     "6-state lqrd at 50 Hz, hover at -1 m from rest", stats=True),
    "hover6_discrete_ic": _hover_family(_x0(Z=-2.0, phi=0.2, theta=0.2), 10.0, True, THESIS, "4.12",
                                        "6-state lqrd at 50 Hz from X0=[0,0,0,-2,0.2,0.2]", stats=False),
    "hover6_ic_lag": _hover_family(_x0(Z=-2.0, phi=0.2, theta=0.2), 10.0, False, MotorOptions(), "-",
                                   "as hover6_ic with the ASSUMED first-order motor lag tau", stats=False),
}
#: scenarios run by ``pipeline.py run``
STANDARD = tuple(SCENARIOS)


def run_scenario(name: str, vehicle: Vehicle, duration: float | None = None, seed: int = 0) -> ScenarioResult:
    """Run scenario ``name`` (see ``SCENARIOS``) for ``vehicle``.

    Parameters
    ----------
    name : str
    vehicle : Vehicle
    duration : float, optional
        Override of the scenario's duration [s].
    seed : int
        Sensor-noise seed.

    Raises
    ------
    KeyError
        Unknown scenario (the message lists the known ones).
    """
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    sim, metrics, meta = SCENARIOS[name](vehicle, duration=duration, seed=seed)
    meta = {"name": name, **meta}
    return ScenarioResult(name=name, sim=sim, trajectory=sim.frame(0), measurements=sim.meas_frame(0),
                          metrics=metrics, meta=meta)


def run_scenarios(names, vehicle: Vehicle, seed: int = 0, duration: float | None = None,
                  measure: bool = True) -> dict:
    """Run several scenarios at once: one batch (one row per scenario), the same results as
    :func:`run_scenario` one by one.

    The gains are designed once; the rows are integrated together, each for its own duration,
    by :func:`sim.analysis.fastloop.simulate_batch` (compiled whole when the sensors are off, else
    the event loop), each with its own motor chain, controller, clock and reference.

    Parameters
    ----------
    names : sequence of str
        Scenario names (see ``SCENARIOS``).
    vehicle : Vehicle
    seed : int
        Sensor-noise seed (the same for every scenario, as in :func:`run_scenario`).
    duration : float, optional
        Override of every scenario's duration [s].
    measure : bool
        Simulate and record the sensors (the controllers use the true state either way; False
        leaves ``measurements`` empty and saves ~10 % of the time).

    Returns
    -------
    dict
        ``{name: ScenarioResult}`` in the order of ``names``.

    Raises
    ------
    KeyError
        Unknown scenario.
    """
    names = list(names)
    for name in names:
        if name not in SCENARIOS:
            raise KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    if not names:
        return {}
    d = design(vehicle)
    specs = [SCENARIOS[n].build(vehicle, duration, seed, d) for n in names]
    N = len(specs)
    impulses = []
    for i, sp in enumerate(specs):
        for ti, dx in sp.impulses:
            D = np.zeros((N, 12))
            D[i] = dx
            impulses.append((ti, D))
    sim = fastloop.simulate_batch([vehicle] * N, np.array([sp.x0 for sp in specs]), [sp.duration for sp in specs],
                                  _RowControllers(specs, PLANT_RATE), seed=[seed] * N, plant_rate=PLANT_RATE,
                                  control_rate=PLANT_RATE, motors=[sp.motors for sp in specs],
                                  sensors=SensorOptions(), impulses=impulses, measure=measure)
    out = {}
    for i, (name, sp) in enumerate(zip(names, specs)):
        r = sim.select(i, sp.duration)
        out[name] = ScenarioResult(name=name, sim=r, trajectory=r.frame(0), measurements=r.meas_frame(0),
                                   metrics=sp.post(r.t, r.x[0]), meta={"name": name, **sp.meta})
    return out
