"""The one reader of ``params.yaml``: quantity leaves -> SI numbers, a :class:`Vehicle`, uncertainties.

The file layout is the contract described in ``docs/ARCHITECTURE.md``; see
``tests/fixtures/params_thesis.yaml``. Every leaf is a quantity mapping ``{value, unit, ...}`` whose
unit must be the SI unit of :data:`SI_UNITS` (PWM in microseconds, the one exception); a wrong unit
is a :class:`ParamsError` naming the key. Nothing is converted here: params.yaml is SI.

- :func:`read_quantities` reads every known leaf of a (possibly incomplete) tree, unit-checked, and
  derives K_T from C_T and K_Q from C_P when the file lacks them (eq. 2.111-2.112, the only place);
- :meth:`Vehicle.from_dict` builds the simulator's vehicle from it (all keys required);
- :func:`sim.plant.uncertainty.uncertainty_sources` gives the relative standard deviations the Monte
  Carlo draws (from the same leaves, with this module's unit checks).

Example
-------
>>> veh = load_params("tests/fixtures/params_thesis.yaml")      # doctest: +SKIP
>>> heavy = veh.replace(mass=veh.mass * 1.05)                   # doctest: +SKIP
"""
from __future__ import annotations

import dataclasses
import fnmatch
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["Vehicle", "ParamsError", "Quantities", "load_params", "read_quantities",
           "si_unit", "SI_UNITS", "NOISE_SETS", "SPINS", "spin_yaw_sign", "motor_ids"]

NOISE_SETS = ("theoretical", "motors_off", "motors_on")

#: Rotor spin labels: the propeller's sense of rotation SEEN FROM ABOVE the vehicle, as a person
#: standing over it sees it (docs/conventions.md, "Rotor spin").
SPINS = ("ccw", "cw")


def spin_yaw_sign(spin: str) -> float:
    """Sign of a rotor's reaction torque on the airframe about body z (DOWN, FRD), from its spin.

    The one place the spin label becomes a torque sign (docs/conventions.md, "Rotor spin"). Seen
    from above, body +z points away from the viewer, so by the right-hand rule a counter-clockwise
    propeller spins about -z; the motor drives it with a torque about -z and the airframe receives
    the reaction, +K_Q w^2 about +z (it is pushed clockwise seen from above, i.e. towards +psi):

        'ccw' -> +1,   'cw' -> -1,   Mz = sum_i spin_yaw_sign(spin_i) K_Q w_i^2

    Parameters
    ----------
    spin : str
        'ccw' or 'cw' seen from above (case and surrounding blanks ignored).

    Raises
    ------
    ParamsError
        ``spin`` is not 'ccw' or 'cw'.
    """
    s = str(spin).strip().lower()
    if s not in SPINS:
        raise ParamsError(f"motor spin must be 'ccw' or 'cw' (seen from above), got {spin!r}")
    return 1.0 if s == "ccw" else -1.0


#: Note the params writer put on ``motors.<i>.spin`` before the spin became physical (labels read so
#: that 'ccw' gave -Q about z down). A file carrying it is refused rather than read with the yaw reversed.
_OLD_SPIN_NOTE = "ccw rotors give yaw moment -Q"

#: SI unit of every quantity leaf of params.yaml (``*`` = a motor id, a noise set or an axis).
SI_UNITS: dict[str, str] = {
    "environment.gravity": "m/s^2", "environment.air_density": "kg/m^3", "environment.temperature": "K",
    "environment.pressure": "Pa", "environment.sea_level_pressure": "Pa",
    "vehicle.mass": "kg", "vehicle.arm_length": "m", "vehicle.cg_height": "m", "vehicle.inertia.*": "kg*m^2",
    "vehicle.drag_coefficients": "N*s/m", "vehicle.thrust_to_weight": "1",
    "battery.nominal_voltage": "V", "battery.capacity": "C",
    "propeller.radius": "m", "propeller.blades": "1", "propeller.C_T": "1", "propeller.C_P": "1",
    "propeller.K_T": "N*s^2/rad^2", "propeller.K_Q": "N*m*s^2/rad^2", "propeller.R_e": "m",
    "actuator.time_constant": "s", "actuator.pwm_min": "us", "actuator.pwm_max": "us",
    "actuator.dead_zone": "us", "actuator.quantization": "us",
    "vehicle.tilt.tilted_rotors": "1", "vehicle.tilt.hub_offset": "m", "vehicle.tilt.theta_range": "rad",
    "vehicle.tilt.phi_range": "rad", "vehicle.tilt.servo.model": "", "vehicle.tilt.servo.rate_limit": "rad/s",
    "vehicle.tilt.servo.time_constant": "s", "vehicle.tilt.servo.travel": "rad", "vehicle.tilt.servo.quantum": "rad",
    "vehicle.tilt.servo.supply_voltage": "V", "vehicle.tilt.servo.stall_torque": "N*m",
    "motors.*.position": "m", "motors.*.spin": "", "motors.*.hover_pwm": "us", "motors.*.thrust_axis": "1",
    "motors.*.hover_thrust": "N", "motors.*.hover_omega": "rad/s",
    "motors.*.rpm_per_volt.slope": "rad/s/(V*us)", "motors.*.rpm_per_volt.intercept": "rad/s/V",
    "motors.*.rpm_per_volt.residual_std": "rad/s/V", "motors.*.rpm_per_volt.r2": "1",
    "motors.*.rpm_per_volt.cov_slope_intercept": "(rad/s/V)^2/us", "motors.*.rpm_per_volt.fit_range": "us",
    "motors.*.propeller.C_T": "1", "motors.*.propeller.C_P": "1",
    "sensors.sample_rate": "Hz",
    "sensors.accelerometer.position": "m", "sensors.accelerometer.resolution": "m/s^2",
    "sensors.accelerometer.spectral_power.*.*": "(m/s^2)^2/Hz",
    "sensors.accelerometer.noise_density.*.*": "m/s^2/sqrt(Hz)", "sensors.accelerometer.std.*.*": "m/s^2",
    "sensors.accelerometer.allan.*.*.N": "m/s^2/sqrt(Hz)",
    "sensors.gyroscope.position": "m", "sensors.gyroscope.resolution": "rad/s",
    "sensors.gyroscope.spectral_power.*.*": "(rad/s)^2/Hz",
    "sensors.gyroscope.noise_density.*.*": "rad/s/sqrt(Hz)", "sensors.gyroscope.std.*.*": "rad/s",
    "sensors.gyroscope.allan.*.*.N": "rad/s/sqrt(Hz)", "sensors.gyroscope.bias_random_walk": "rad/s/sqrt(s)",
    "sensors.magnetometer.resolution": "T", "sensors.magnetometer.spectral_power.*": "rad^2/Hz",
    "sensors.magnetometer.noise_density.*": "rad/sqrt(Hz)", "sensors.magnetometer.std.*": "rad",
    "sensors.magnetometer.allan.*.N": "rad/sqrt(Hz)",
    "sensors.barometer.resolution": "Pa", "sensors.barometer.spectral_power.*": "Pa^2/Hz",
    "sensors.barometer.noise_density.*": "Pa/sqrt(Hz)", "sensors.barometer.std.*": "Pa",
    "sensors.barometer.allan.*.N": "Pa/sqrt(Hz)",
    "sensors.barometer.altitude_spectral_power.*": "m^2/Hz",
    "sensors.barometer.altitude_noise_density.*": "m/sqrt(Hz)", "sensors.barometer.altitude_std.*": "m",
    "sensors.barometer.altitude_allan.*.N": "m/sqrt(Hz)",
    "hover.omega": "rad/s", "hover.current": "A", "hover.endurance": "s",
}


class ParamsError(ValueError):
    """A params.yaml is missing a key or carries a value/unit sim cannot use.

    Parameters
    ----------
    message, key : str
        The error text; the dotted params.yaml key concerned (``''`` for the whole file), kept as ``key``.
    """

    def __init__(self, message: str, key: str = ""):
        super().__init__(message)
        self.key = key


def si_unit(key: str) -> str | None:
    """The SI unit :data:`SI_UNITS` gives the dotted params.yaml ``key`` (None: not a known leaf).

    Parameters
    ----------
    key : str
        Dotted key, e.g. ``vehicle.mass``; matched to the :data:`SI_UNITS` patterns with as many dots.
    """
    for pat, unit in SI_UNITS.items():
        if pat.count(".") == key.count(".") and fnmatch.fnmatchcase(key, pat):
            return unit
    return None


def _canon_unit(u: Any) -> str:
    """Spelling-insensitive form of a unit (``kg m^2`` == ``kg*m^2``)."""
    return str(u).strip().replace("·", "*").replace("**", "^").replace(" ", "*").replace("^", "")


def _node(tree: Mapping, path: str):
    node: Any = tree
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _value(node: Any, path: str, unit: str | None):
    """SI value of the quantity leaf ``node`` at ``path``, its unit checked against ``unit``."""
    if not isinstance(node, Mapping) or "value" not in node:
        raise ParamsError(f"params.yaml: key '{path}' is not a quantity {{value, unit}}", path)
    value, got = node["value"], node.get("unit")
    if unit is not None and (got is None or _canon_unit(got) != _canon_unit(unit)):
        raise ParamsError(f"params.yaml: key '{path}' has unit '{got}', expected '{unit}'", path)
    if isinstance(value, str):
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParamsError(f"params.yaml: key '{path}' is not numeric: {value!r}", path) from exc
    if not np.all(np.isfinite(arr)):
        raise ParamsError(f"params.yaml: key '{path}' is not finite: {value!r}", path)
    return float(arr) if arr.ndim == 0 else arr


@dataclass(frozen=True)
class Quantities:
    """Every known quantity of one params.yaml, SI (PWM in us), keyed by its dotted key.

    Attributes
    ----------
    values : dict
        ``{key: float | ndarray | str}`` for the leaves present, plus ``propeller.K_T`` /
        ``propeller.K_Q`` when derived.
    derived : dict
        ``{key: how}`` of the values computed here rather than read (K_T, K_Q from C_T, C_P).
    assumed : frozenset
        Keys whose leaf says ``assumed: true``.
    notes : dict
        ``{key: note}`` of the leaves that carry a ``note``.
    """

    values: dict
    derived: dict
    assumed: frozenset = frozenset()
    notes: dict = field(default_factory=dict)

    def __contains__(self, key: str) -> bool:
        return key in self.values

    def get(self, key: str, default=None):
        """SI value of ``key`` (``default`` when absent)."""
        return self.values.get(key, default)

    def need(self, key: str, shape: tuple[int, ...] | None = None):
        """SI value of ``key``; ParamsError naming it when absent or not of ``shape``."""
        if key not in self.values:
            raise ParamsError(f"params.yaml: missing key '{key}'", key)
        v = self.values[key]
        if shape is not None and np.shape(v) != shape:
            raise ParamsError(f"params.yaml: key '{key}' must have shape {shape}, got {np.shape(v)}", key)
        return v


def motor_ids(keys) -> tuple[str, ...]:
    """The rotor ids ``<i>`` of the dotted keys ``motors.<i>.*`` in ``keys``, numeric ones in numeric order.

    Parameters
    ----------
    keys : iterable of str
        Dotted params.yaml keys (e.g. ``Quantities.values``).
    """
    ids = {k.split(".")[1] for k in keys if k.startswith("motors.") and k.count(".") >= 2}
    return tuple(sorted(ids, key=lambda s: (0, int(s), "") if s.isdigit() else (1, 0, s)))


def read_quantities(tree: Mapping) -> Quantities:
    """Read every quantity leaf of :data:`SI_UNITS` from a parsed params.yaml, unit-checked.

    Missing leaves are simply absent (an incomplete file is fine here; :meth:`Vehicle.from_dict`
    requires what it needs). Leaves :data:`SI_UNITS` does not know are not read.
    When ``propeller.K_T`` (``K_Q``) is absent it is derived, K_T = rho pi r^4 C_T [N s^2/rad^2],
    K_Q = rho pi r^5 C_P [N m s^2/rad^2] (eq. 2.111-2.112), from ``environment.air_density``
    [kg/m^3], ``propeller.radius`` [m] and ``propeller.C_T`` / ``C_P`` [1].

    Parameters
    ----------
    tree : Mapping
        params.yaml as parsed by ``yaml.safe_load``.

    Returns
    -------
    Quantities

    Raises
    ------
    ParamsError
        A leaf with a wrong unit, a non-numeric or non-finite value, or not a ``{value, unit}`` mapping.
    """
    if not isinstance(tree, Mapping):
        raise ParamsError("params.yaml: top level must be a mapping")
    values: dict = {}
    assumed: set = set()
    leaf_notes: dict = {}

    def walk(node, path):
        if not isinstance(node, Mapping):
            unit = si_unit(path)
            if unit is not None:
                _value(node, path, unit)   # raises: a known key must be a quantity
            return
        if "value" in node:
            unit = si_unit(path)
            if unit is not None:
                values[path] = _value(node, path, unit)
                if node.get("assumed") is True:
                    assumed.add(path)
                if node.get("note") is not None:
                    leaf_notes[path] = str(node["note"])
            return
        for k, v in node.items():
            walk(v, f"{path}.{k}" if path else str(k))

    for k, v in tree.items():
        if k not in ("schema_version", "campaign", "package_version", "provenance"):
            walk(v, str(k))
    derived: dict = {}
    rho, r = values.get("environment.air_density"), values.get("propeller.radius")
    for key, coef, power, eq in (("propeller.K_T", "propeller.C_T", 4, "2.111"),
                                 ("propeller.K_Q", "propeller.C_P", 5, "2.112")):
        if key not in values and coef in values and rho is not None and r is not None:
            values[key] = rho * math.pi * r ** power * values[coef]
            derived[key] = f"rho*pi*r^{power}*{coef.split('.')[1]} (eq. {eq}) from {coef}"
    return Quantities(values, derived, frozenset(assumed), leaf_notes)


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Vehicle:
    """Physical parameters of one vehicle, SI units (PWM in microseconds).

    Attributes
    ----------
    mass : float
        Total mass [kg].
    inertia : ndarray (3,)
        Principal moments of inertia Ixx, Iyy, Izz [kg m^2] (diagonal tensor).
    arm_length : float
        Distance rotor hub - CG [m] (informative; dynamics use ``rotor_positions``).
    gravity, air_density, sea_level_pressure : float
        g0 [m/s^2], rho [kg/m^3], p0 of the barometric formula (eq. 2.105) [Pa].
    K_T, K_Q : float
        Thrust and rotor-torque constants, T = K_T w^2 [N s^2/rad^2], Q = K_Q w^2 [N m s^2/rad^2].
    tau, tau_assumed : float, bool
        First-order motor time constant [s]; ``tau_assumed`` is True when the file marks it assumed
        (the thesis does not identify it).
    rotor_positions : ndarray (N, 3)
        Rotor hubs in body FRD [m], one row per rotor of ``rotor_ids``.
    spin : tuple of str
        'ccw' or 'cw' SEEN FROM ABOVE (the physical sense of rotation); ``yaw_sign`` is the sign of the
        reaction torque about body z down, +1 for ccw, -1 for cw (:func:`spin_yaw_sign`;
        Mz = sum yaw_sign*Q_i). The ALIV3's rotors 1, 4 turn cw and 2, 3 ccw, which gives the thesis's
        Mz = -Q1 + Q2 + Q3 - Q4 (eq. 2.8; its labels are the other way, docs/thesis_errata.md E23).
    rpmv_slope, rpmv_intercept : ndarray (N,)
        Motor lines w/V = slope*PWM + intercept in rad/s/(V us) and rad/s/V (params.yaml's
        ``motors.<i>.rpm_per_volt``, stored in these units).
    battery_voltage : float
        Constant battery voltage used by the lines [V] (nominal 11.1 V).
    pwm_min, pwm_max, dead_zone, quantization : float
        PWM saturation limits, PWM below which the rotor does not turn, quantiser step [us].
    hover_pwm : ndarray (N,) or None
        Identified hover PWM from the file [us] (informative; the trim is recomputed by the model).
    sample_rate : float
        Sensor sample rate [Hz].
    accel_position, gyro_position : ndarray (3,)
        Sensor positions r_s from the CG, body FRD [m].
    noise_psd : dict
        ``{set: {"accel": (3,), "gyro": (3,), "mag": float, "baro": float}}`` two-sided spectral
        powers Pow [unit^2/Hz] for the sets 'theoretical', 'motors_off', 'motors_on'
        (sigma = sqrt(Pow * f_s)). A set the file lacks falls back to 'motors_off' (see ``notes``).
    gyro_bias_rw : float
        Gyro bias random-walk density [rad/s/sqrt(s)] (assumed unless given in the file).
    drag : ndarray (3,)
        Optional linear body-axis drag coefficients [N s/m]; zero = thesis assumption.
    notes : tuple of str
        Assumptions and fallbacks taken while reading the file.
    source : str
        Path of the file, or '<dict>'.
    rotor_ids : tuple of str
        params.yaml's motor ids in the order of the rotor arrays (``("1", "2", "3", "4")`` by default).
    thrust_axes : ndarray (N, 3) or None
        Unit thrust axes of the untilted rotors in body FRD (None: every rotor pushes along -z).
    tilt : sim.plant.swivel.TiltGeometry or None
        Swivel-arm geometry from params.yaml ``vehicle.tilt`` (None: the vehicle has no tilting rotors).
    servo : sim.plant.servo.ServoModel or None
        Tilt servo from ``vehicle.tilt.servo`` (None: :data:`sim.plant.servo.FUTABA_S3003` is used).
    tilt_assumed : tuple of str
        ``vehicle.tilt`` keys the file marks ``assumed: true``.
    rotor_thrust_scale, rotor_torque_scale : ndarray (N,) or None
        Per-rotor factors [1] on K_T and K_Q in :attr:`effectiveness` (None: every rotor has K_T, K_Q).
    """

    mass: float
    inertia: np.ndarray
    arm_length: float
    gravity: float
    air_density: float
    sea_level_pressure: float
    K_T: float
    K_Q: float
    tau: float
    tau_assumed: bool
    rotor_positions: np.ndarray
    spin: tuple
    rpmv_slope: np.ndarray
    rpmv_intercept: np.ndarray
    battery_voltage: float
    pwm_min: float
    pwm_max: float
    dead_zone: float
    quantization: float
    hover_pwm: np.ndarray | None
    sample_rate: float
    accel_position: np.ndarray
    gyro_position: np.ndarray
    noise_psd: dict
    gyro_bias_rw: float = 1.0e-4
    drag: np.ndarray = field(default_factory=lambda: _ro(np.zeros(3)))
    notes: tuple = ()
    source: str = "<dict>"
    tilt: Any = None
    servo: Any = None
    tilt_assumed: tuple = ()
    rotor_ids: tuple = ()
    thrust_axes: Any = None
    rotor_thrust_scale: Any = None
    rotor_torque_scale: Any = None

    def __post_init__(self):
        for name in ("inertia", "rotor_positions", "rpmv_slope", "rpmv_intercept",
                     "accel_position", "gyro_position", "drag"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        for name in ("hover_pwm", "rotor_thrust_scale", "rotor_torque_scale"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _ro(getattr(self, name)))
        n = self.rotor_positions.shape[0] if self.rotor_positions.ndim == 2 else 0
        if n < 1 or self.rotor_positions.shape != (n, 3):
            raise ParamsError(f"rotor_positions must be (N, 3), got {self.rotor_positions.shape}")
        if not self.rotor_ids:
            object.__setattr__(self, "rotor_ids", tuple(str(i + 1) for i in range(n)))
        opt = [(k, getattr(self, k)) for k in ("hover_pwm", "rotor_thrust_scale", "rotor_torque_scale")]
        for name, arr in [("spin", self.spin), ("rotor_ids", self.rotor_ids), ("rpmv_slope", self.rpmv_slope),
                          ("rpmv_intercept", self.rpmv_intercept)] + [(k, a) for k, a in opt if a is not None]:
            if len(arr) != n:
                raise ParamsError(f"{name} has {len(arr)} entries for {n} rotors")
        if self.thrust_axes is not None:
            ax = np.array(self.thrust_axes, dtype=float)
            norm = np.linalg.norm(ax, axis=1) if ax.shape == (n, 3) else np.zeros(1)
            if ax.shape != (n, 3) or np.any(norm <= 0):
                raise ParamsError(f"thrust_axes must be (N, 3) non-zero vectors, got {ax.shape}")
            object.__setattr__(self, "thrust_axes", _ro(ax / norm[:, None]))
        for s in self.spin:
            spin_yaw_sign(s)                                   # raises on anything but ccw / cw
        if self.mass <= 0 or np.any(self.inertia <= 0) or min([self.K_T, self.K_Q] + [
                a.min() for _, a in opt[1:] if a is not None]) <= 0:
            raise ParamsError("mass, inertia, K_T, K_Q and their per-rotor scales must be positive")
        if not self.pwm_min < self.pwm_max:
            raise ParamsError("pwm_min must be below pwm_max")
        if self.tau < 0 or self.quantization < 0:
            raise ParamsError("tau and quantization must be >= 0")

    # ------------------------------------------------------------------ helpers
    @property
    def yaw_sign(self) -> np.ndarray:
        """Reaction-torque sign about body z down per rotor (:func:`spin_yaw_sign`: +1 ccw, -1 cw seen
        from above): Mz = sum(yaw_sign * K_Q * w^2)."""
        return np.array([spin_yaw_sign(s) for s in self.spin])

    @property
    def n_rotors(self) -> int:
        """Number of rotors N."""
        return int(self.rotor_positions.shape[0])

    @property
    def axes(self) -> np.ndarray:
        """Unit thrust axes (N, 3) in body FRD (``thrust_axes``, else every rotor along -z)."""
        if self.thrust_axes is not None:
            return self.thrust_axes
        return np.tile(np.array([0.0, 0.0, -1.0]), (self.n_rotors, 1))

    @functools.cached_property
    def effectiveness(self) -> np.ndarray:
        """Effectiveness matrix E (6, N): body wrench [N, N m] = E @ omega^2 (:mod:`sim.plant.allocation`).

        Computed once per Vehicle (read-only; :meth:`replace` makes a new one).
        """
        from sim.plant.allocation import effectiveness

        kt, kq = (1.0 if f is None else f for f in (self.rotor_thrust_scale, self.rotor_torque_scale))
        return _ro(effectiveness(self.rotor_positions, self.yaw_sign, self.K_T * kt, self.K_Q * kq, self.thrust_axes))

    @property
    def omega_per_pwm(self) -> np.ndarray:
        """d(omega)/d(PWM) of each motor line at the battery voltage [rad/s/us]."""
        return self.rpmv_slope * self.battery_voltage

    def replace(self, **changes) -> "Vehicle":
        """Copy with some fields changed (``dataclasses.replace``), e.g. for Monte Carlo."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ reading
    @classmethod
    def from_dict(cls, d: Mapping, source: str = "<dict>") -> "Vehicle":
        """Build a Vehicle from a parsed params.yaml mapping (via :func:`read_quantities`).

        Parameters
        ----------
        d : Mapping
            params.yaml as parsed by ``yaml.safe_load`` (SI units, see :data:`SI_UNITS`).
        source : str
            Where ``d`` came from (kept in ``Vehicle.source``).

        Raises
        ------
        ParamsError
            Naming the first missing key or wrong unit.
        """
        q = read_quantities(d)
        return cls.from_quantities(q, source=source)

    @classmethod
    def from_quantities(cls, q: Quantities, source: str = "<dict>") -> "Vehicle":
        """Build a Vehicle from :func:`read_quantities`' output (all SI; see :meth:`from_dict`)."""
        notes: list[str] = [f"{k.split('.')[-1]} computed as {how}" for k, how in q.derived.items()]
        g = q.need("environment.gravity")
        rho = q.need("environment.air_density")
        p0 = q.get("environment.sea_level_pressure", 101325.0)
        mass = q.need("vehicle.mass")
        arm = q.need("vehicle.arm_length")
        inertia = [q.need(f"vehicle.inertia.{k}") for k in ("Ixx", "Iyy", "Izz")]
        drag = np.broadcast_to(np.asarray(q.get("vehicle.drag_coefficients", np.zeros(3)), float), (3,)).copy()
        volt = q.need("battery.nominal_voltage")
        for k, coef in (("K_T", "C_T"), ("K_Q", "C_P")):
            if f"propeller.{k}" not in q:
                q.need("propeller.radius")
                q.need(f"propeller.{coef}")
        K_T, K_Q = q.need("propeller.K_T"), q.need("propeller.K_Q")
        tau = q.need("actuator.time_constant")
        tau_assumed = "actuator.time_constant" in q.assumed
        if tau_assumed:
            notes.append(f"motor time constant tau = {tau} s is ASSUMED (not identified in the thesis)")
        pwm_min = q.need("actuator.pwm_min")
        pwm_max = q.need("actuator.pwm_max")
        dead = q.get("actuator.dead_zone", pwm_min)
        quant = q.get("actuator.quantization", 0.0)

        pos, spin, slope, icpt, hover, axes = [], [], [], [], [], []
        ids = motor_ids(q.values)
        if not ids:
            raise ParamsError("params.yaml: missing key 'motors' (no rotor)", "motors")
        for k in ids:
            base = f"motors.{k}"
            pos.append(q.need(f"{base}.position", shape=(3,)))
            s = str(q.need(f"{base}.spin")).strip().lower()
            if s not in SPINS:
                raise ParamsError(f"params.yaml: key '{base}.spin' must be 'ccw' or 'cw' (seen from above), "
                                  f"got {s!r}", f"{base}.spin")
            if _OLD_SPIN_NOTE in str(q.notes.get(f"{base}.spin", "")):
                raise ParamsError(f"params.yaml: key '{base}.spin' was written with the old spin labels (ccw gave "
                                  "-Q about z down); the labels are now the physical sense seen from above: "
                                  "regenerate params.yaml (python pipeline.py params)", f"{base}.spin")
            spin.append(s)
            slope.append(q.need(f"{base}.rpm_per_volt.slope"))
            icpt.append(q.need(f"{base}.rpm_per_volt.intercept"))
            hover.append(q.get(f"{base}.hover_pwm", np.nan))
            axes.append(q.get(f"{base}.thrust_axis", None))
        hover_arr = None if np.all(np.isnan(hover)) else np.array(hover)
        thrust_axes = _thrust_axes(q, ids, axes)

        fs = q.need("sensors.sample_rate")
        r_acc = q.need("sensors.accelerometer.position", shape=(3,))
        r_gyr = q.get("sensors.gyroscope.position", r_acc)
        psd: dict[str, dict] = {ns: {} for ns in NOISE_SETS}
        for sensor, key, vec in (("accel", "accelerometer", True), ("gyro", "gyroscope", True),
                                 ("mag", "magnetometer", False), ("baro", "barometer", False)):
            for ns in NOISE_SETS:
                psd[ns][sensor] = noise_power(q, key, ns) if vec or f"sensors.{key}.spectral_power.{ns}" in q \
                    else None
            have = [ns for ns in ("motors_off", "motors_on", "theoretical") if psd[ns][sensor] is not None]
            if not have:
                raise ParamsError(f"params.yaml: missing key 'sensors.{key}.spectral_power' "
                                  f"(need at least one of {list(NOISE_SETS)})", f"sensors.{key}.spectral_power")
            for ns in NOISE_SETS:
                if psd[ns][sensor] is None:
                    psd[ns][sensor] = psd[have[0]][sensor]
                    notes.append(f"no '{ns}' noise power for {key}: '{have[0]}' value used")
        tilt, servo, tilt_assumed = _tilt_from(q, notes, ids)
        bias_rw = q.get("sensors.gyroscope.bias_random_walk")
        if bias_rw is None:
            bias_rw = 1.0e-4
            notes.append("gyro bias random walk 1e-4 rad/s/sqrt(s) ASSUMED (not in params.yaml)")
        return cls(mass=mass, inertia=np.array(inertia), arm_length=arm, gravity=g, air_density=rho,
                   sea_level_pressure=p0, K_T=float(K_T), K_Q=float(K_Q), tau=tau,
                   tau_assumed=tau_assumed, rotor_positions=np.array(pos), spin=tuple(spin),
                   rpmv_slope=np.array(slope), rpmv_intercept=np.array(icpt), battery_voltage=volt,
                   pwm_min=pwm_min, pwm_max=pwm_max, dead_zone=dead, quantization=quant,
                   hover_pwm=hover_arr, sample_rate=fs, accel_position=r_acc, gyro_position=r_gyr,
                   noise_psd=psd, gyro_bias_rw=float(bias_rw), drag=drag, notes=tuple(notes),
                   source=source, tilt=tilt, servo=servo, tilt_assumed=tilt_assumed, rotor_ids=ids,
                   thrust_axes=thrust_axes)


def _thrust_axes(q: Quantities, ids, axes: list):
    """(N, 3) unit thrust axes from ``motors.<i>.thrust_axis`` (None when no rotor has one; -z for the rest)."""
    if all(a is None for a in axes):
        return None
    out = []
    for k, a in zip(ids, axes):
        key = f"motors.{k}.thrust_axis"
        v = np.array([0.0, 0.0, -1.0]) if a is None else np.asarray(q.need(key, shape=(3,)), float)
        if not np.linalg.norm(v) > 0:
            raise ParamsError(f"params.yaml: key '{key}' is the zero vector", key)
        out.append(v)
    return np.array(out)


TILT_KEYS = ("tilted_rotors", "hub_offset", "theta_range", "phi_range")
SERVO_KEYS = ("model", "rate_limit", "time_constant", "travel", "quantum", "supply_voltage", "stall_torque")


def _tilt_from(q: Quantities, notes: list, ids=("1", "2", "3", "4")):
    """``(TiltGeometry | None, ServoModel | None, assumed keys)`` from ``vehicle.tilt`` (SI).

    Keys the block lacks keep :class:`sim.plant.swivel.TiltGeometry`'s and :data:`sim.plant.servo.FUTABA_S3003`'s
    values (named in ``notes``). No ``vehicle.tilt`` at all: ``(None, None, ())``.
    """
    have = [k for k in q.values if k.startswith("vehicle.tilt.")]
    if not have:
        return None, None, ()
    from sim.plant.servo import FUTABA_S3003, ServoModel
    from sim.plant.swivel import TiltGeometry

    assumed = tuple(sorted(k for k in have if k in q.assumed))
    base = TiltGeometry()
    kw: dict = {"sources": dict(base.sources)}
    for k in TILT_KEYS:
        key = f"vehicle.tilt.{k}"
        if key not in q:
            notes.append(f"no '{key}': the default {getattr(base, 'tilted' if k == 'tilted_rotors' else k)} used")
            continue
        want = (2,) if k != "hub_offset" else (3,)
        v = q.need(key, shape=None if k == "tilted_rotors" else want)
        if k == "tilted_rotors":
            tilted = [str(int(round(float(x)))) for x in np.atleast_1d(v)]
            if len(tilted) != 2 or any(i not in ids for i in tilted):
                raise ParamsError(f"params.yaml: key '{key}' must list two rotor ids of {', '.join(ids)}, "
                                  f"got {tilted}", key)
            kw["tilted"] = tuple(ids.index(i) for i in tilted)
        elif k == "hub_offset":
            kw[k] = tuple(float(x) for x in v)
        else:
            lo, hi = (float(x) for x in v)
            if not lo < hi:
                raise ParamsError(f"params.yaml: key '{key}' must be [lower, upper] with lower < upper", key)
            kw[k] = (lo, hi)
        name = "tilted" if k == "tilted_rotors" else k
        kw["sources"][name] = ("assumed: " if key in q.assumed else "") + f"params.yaml {key}"
    geom = TiltGeometry(**kw)
    sv = {}
    srcs = dict(FUTABA_S3003.sources)
    fields = {"rate_limit": "rate_limit", "time_constant": "tau", "travel": "travel", "quantum": "quantum",
              "supply_voltage": "supply_voltage"}
    for k, f in fields.items():
        key = f"vehicle.tilt.servo.{k}"
        if key in q:
            v = float(q.need(key))
            if v < 0 or (k in ("rate_limit", "travel") and v <= 0):
                raise ParamsError(f"params.yaml: key '{key}' must be positive", key)
            sv[f] = v
            srcs[f] = ("assumed: " if key in q.assumed else "") + f"params.yaml {key}"
    servo = None
    if sv or "vehicle.tilt.servo.model" in q:
        name = str(q.get("vehicle.tilt.servo.model", FUTABA_S3003.name))
        servo = ServoModel(name=name, sources=srcs,
                           **{f: sv.get(f, getattr(FUTABA_S3003, f)) for f in fields.values()})
        missing = [k for k, f in fields.items() if f not in sv]
        if missing:
            notes.append(f"tilt servo: {', '.join(missing)} not in params.yaml, the S3003 defaults used")
    if assumed:
        notes.append("tilt geometry/servo values ASSUMED (not in the thesis): " + ", ".join(assumed))
    return geom, servo, assumed


def noise_power(q: Quantities, sensor: str, noise_set: str):
    """Two-sided white-noise power Pow [unit^2/Hz] of ``sensors.<sensor>.spectral_power.<noise_set>``.

    ``(3,)`` array (x, y, z) for the accelerometer and gyroscope, float for the magnetometer and
    barometer, None when the file lacks it.

    Parameters
    ----------
    q : Quantities
        The unit-checked params.yaml.
    sensor, noise_set : str
        'accelerometer', 'gyroscope', 'magnetometer' or 'barometer'; one of :data:`NOISE_SETS`.

    Raises
    ------
    ParamsError
        An axis is missing, or a power is negative (naming the key).
    """
    key = f"sensors.{sensor}.spectral_power.{noise_set}"
    if sensor in ("accelerometer", "gyroscope"):
        have = [f"{key}.{ax}" in q for ax in "xyz"]
        if not any(have):
            return None
        v = np.array([float(q.need(f"{key}.{ax}")) for ax in "xyz"])
    else:
        if key not in q:
            return None
        v = float(q.need(key))
    if np.any(np.asarray(v) < 0):
        raise ParamsError(f"params.yaml: key '{key}' must be >= 0", key)
    return v


def load_params(path: str | Path) -> Vehicle:
    """Read a params.yaml file into a :class:`Vehicle`.

    Parameters
    ----------
    path : str or Path
        The params.yaml file (safe YAML).

    Raises
    ------
    ParamsError
        Missing key or unusable value, naming the key.
    FileNotFoundError
        If the file does not exist.
    """
    import yaml

    path = Path(path)
    with open(path, encoding="utf-8") as fh:
        d = yaml.safe_load(fh)
    return Vehicle.from_dict(d, source=str(path))
