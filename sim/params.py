"""Vehicle parameters read from a ``params.yaml`` file (the only input of ``sim``).

The file layout is the contract described in ``docs/ARCHITECTURE.md``; see
``tests/fixtures/params_thesis.yaml``. Every leaf is a quantity mapping
``{value, unit, ...}``. Everything is converted to SI here, except PWM which
stays in microseconds; the motors' RPM/V lines are converted to rad/s.

Example
-------
>>> veh = load_params("tests/fixtures/params_thesis.yaml")      # doctest: +SKIP
>>> heavy = veh.replace(mass=veh.mass * 1.05)                   # doctest: +SKIP
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["Vehicle", "ParamsError", "load_params", "NOISE_SETS"]

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
MOTOR_KEYS = ("1", "2", "3", "4")
NOISE_SETS = ("theoretical", "motors_off", "motors_on")


class ParamsError(ValueError):
    """A params.yaml is missing a key or carries a value/unit sim cannot use."""


def _canon_unit(u: Any) -> str:
    s = str(u).strip().replace("·", "*").replace(" ", "").replace("**", "^").replace("^", "")
    return s


def _get(tree: Mapping, path: str, *, units: tuple[str, ...] | None = None,
         default: Any = dataclasses.MISSING, shape: tuple[int, ...] | None = None,
         with_meta: bool = False):
    """Value of the quantity leaf at dotted ``path``; clear error naming the key."""
    node: Any = tree
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            if default is not dataclasses.MISSING:
                return (default, {}) if with_meta else default
            raise ParamsError(f"params.yaml: missing key '{path}'")
        node = node[part]
    if isinstance(node, Mapping):
        if "value" not in node:
            raise ParamsError(f"params.yaml: key '{path}' has no 'value'")
        value, unit = node["value"], node.get("unit", "")
        meta = dict(node)
    else:  # bare number tolerated (hand-written files)
        value, unit, meta = node, None, {}
    if units is not None and unit is not None and _canon_unit(unit) not in {_canon_unit(x) for x in units}:
        raise ParamsError(f"params.yaml: key '{path}' has unit '{unit}', expected one of {list(units)}")
    if not isinstance(value, str):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParamsError(f"params.yaml: key '{path}' is not numeric: {value!r}") from exc
        if shape is not None and arr.shape != shape:
            raise ParamsError(f"params.yaml: key '{path}' must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ParamsError(f"params.yaml: key '{path}' is not finite: {value!r}")
        value = float(arr) if arr.ndim == 0 else arr
    return (value, meta) if with_meta else value


def _has(tree: Mapping, path: str) -> bool:
    node: Any = tree
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False
        node = node[part]
    return node is not None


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
    gravity : float
        g0 [m/s^2].
    air_density : float
        rho [kg/m^3].
    sea_level_pressure : float
        p0 of the barometric formula (eq. 2.105) [Pa].
    K_T, K_Q : float
        Thrust and rotor-torque constants, T = K_T w^2 [N s^2/rad^2], Q = K_Q w^2 [N m s^2/rad^2].
    tau : float
        First-order motor time constant [s]. ``tau_assumed`` is True when the file marks it assumed
        (the thesis does not identify it).
    rotor_positions : ndarray (4, 3)
        Rotor hubs in body FRD [m].
    spin : tuple of str
        'ccw' or 'cw' seen from above; ``yaw_sign`` is -1 for ccw, +1 for cw (Mz = sum yaw_sign*Q_i,
        i.e. Mz = -Q1 + Q2 + Q3 - Q4 for the ALIV3, DESIGN.md).
    rpmv_slope, rpmv_intercept : ndarray (4,)
        Motor lines w/V = slope*PWM + intercept in rad/s/(V us) and rad/s/V (converted from RPM/V).
    battery_voltage : float
        Constant battery voltage used by the lines [V] (nominal 11.1 V).
    pwm_min, pwm_max, dead_zone, quantization : float
        PWM saturation limits, PWM below which the rotor does not turn, quantiser step [us].
    hover_pwm : ndarray (4,) or None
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

    def __post_init__(self):
        for name in ("inertia", "rotor_positions", "rpmv_slope", "rpmv_intercept",
                     "accel_position", "gyro_position", "drag"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        if self.hover_pwm is not None:
            object.__setattr__(self, "hover_pwm", _ro(self.hover_pwm))
        if self.rotor_positions.shape != (4, 3):
            raise ParamsError("rotor_positions must be (4, 3)")
        for s in self.spin:
            if s not in ("ccw", "cw"):
                raise ParamsError(f"motor spin must be 'ccw' or 'cw', got {s!r}")
        if self.mass <= 0 or np.any(self.inertia <= 0) or self.K_T <= 0 or self.K_Q <= 0:
            raise ParamsError("mass, inertia, K_T and K_Q must be positive")
        if not self.pwm_min < self.pwm_max:
            raise ParamsError("pwm_min must be below pwm_max")
        if self.tau < 0 or self.quantization < 0:
            raise ParamsError("tau and quantization must be >= 0")

    # ------------------------------------------------------------------ helpers
    @property
    def yaw_sign(self) -> np.ndarray:
        """+1 for cw, -1 for ccw: Mz = sum(yaw_sign * K_Q * w^2)."""
        return np.array([-1.0 if s == "ccw" else 1.0 for s in self.spin])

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
        """Build a Vehicle from a parsed params.yaml mapping.

        Raises
        ------
        ParamsError
            Naming the first missing key or wrong unit.
        """
        if not isinstance(d, Mapping):
            raise ParamsError("params.yaml: top level must be a mapping")
        notes: list[str] = []
        g = _get(d, "environment.gravity", units=("m/s^2", "m/s2"))
        rho = _get(d, "environment.air_density", units=("kg/m^3", "kg/m3"))
        p0 = _get(d, "environment.sea_level_pressure", units=("Pa",), default=101325.0)
        mass = _get(d, "vehicle.mass", units=("kg",))
        arm = _get(d, "vehicle.arm_length", units=("m",))
        iu = ("kg*m^2", "kg m^2", "kg*m2", "kgm2")
        inertia = [_get(d, f"vehicle.inertia.{k}", units=iu) for k in ("Ixx", "Iyy", "Izz")]
        drag = _get(d, "vehicle.drag_coefficients", units=("N*s/m", "kg/s"), default=np.zeros(3))
        drag = np.broadcast_to(np.asarray(drag, float), (3,)).copy()
        volt = _get(d, "battery.nominal_voltage", units=("V",))
        K_T = _get(d, "propeller.K_T", units=("N*s^2/rad^2", "N*s^2", "N s^2/rad^2"), default=None)
        K_Q = _get(d, "propeller.K_Q", units=("N*m*s^2/rad^2", "N*m*s^2", "N m s^2/rad^2"), default=None)
        if K_T is None or K_Q is None:  # K = rho*pi*r^4*C_T (eq. 2.111-2.112)
            r = _get(d, "propeller.radius", units=("m",))
            if K_T is None:
                K_T = rho * math.pi * r ** 4 * _get(d, "propeller.C_T")
                notes.append("K_T computed from C_T (eq. 2.111)")
            if K_Q is None:
                K_Q = rho * math.pi * r ** 5 * _get(d, "propeller.C_P")
                notes.append("K_Q computed from C_P (eq. 2.112)")
        tau, tau_meta = _get(d, "actuator.time_constant", units=("s",), with_meta=True)
        tau_assumed = bool(tau_meta.get("assumed", False))
        if tau_assumed:
            notes.append(f"motor time constant tau = {tau} s is ASSUMED (not identified in the thesis)")
        pwm_min = _get(d, "actuator.pwm_min", units=("us",))
        pwm_max = _get(d, "actuator.pwm_max", units=("us",))
        dead = _get(d, "actuator.dead_zone", units=("us",), default=pwm_min)
        quant = _get(d, "actuator.quantization", units=("us",), default=0.0)

        pos, spin, slope, icpt, hover = [], [], [], [], []
        for k in MOTOR_KEYS:
            base = f"motors.{k}"
            pos.append(_get(d, f"{base}.position", units=("m",), shape=(3,)))
            s = _get(d, f"{base}.spin")
            s = str(s).strip().lower()
            if s not in ("ccw", "cw"):
                raise ParamsError(f"params.yaml: key '{base}.spin' must be 'ccw' or 'cw', got {s!r}")
            spin.append(s)
            su = _get(d, f"{base}.rpm_per_volt.slope", with_meta=True)
            iu_ = _get(d, f"{base}.rpm_per_volt.intercept", with_meta=True)
            slope.append(su[0] * _rate_factor(su[1].get("unit", "rpm/(V*us)"), f"{base}.rpm_per_volt.slope"))
            icpt.append(iu_[0] * _rate_factor(iu_[1].get("unit", "rpm/V"), f"{base}.rpm_per_volt.intercept"))
            hover.append(_get(d, f"{base}.hover_pwm", units=("us",), default=np.nan))
        hover_arr = None if np.all(np.isnan(hover)) else np.array(hover)

        fs = _get(d, "sensors.sample_rate", units=("Hz", "1/s"))
        r_acc = _get(d, "sensors.accelerometer.position", units=("m",), shape=(3,))
        r_gyr = _get(d, "sensors.gyroscope.position", units=("m",), default=r_acc)
        psd: dict[str, dict] = {ns: {} for ns in NOISE_SETS}
        for sensor, key, vec in (("accel", "accelerometer", True), ("gyro", "gyroscope", True),
                                 ("mag", "magnetometer", False), ("baro", "barometer", False)):
            for ns in NOISE_SETS:
                p = f"sensors.{key}.spectral_power.{ns}"
                if not _has(d, p):
                    psd[ns][sensor] = None
                elif vec:
                    psd[ns][sensor] = np.array([_psd(d, f"{p}.{ax}") for ax in "xyz"])
                else:
                    psd[ns][sensor] = _psd(d, p)
            have = [ns for ns in ("motors_off", "motors_on", "theoretical") if psd[ns][sensor] is not None]
            if not have:
                raise ParamsError(f"params.yaml: missing key 'sensors.{key}.spectral_power' "
                                  f"(need at least one of {list(NOISE_SETS)})")
            for ns in NOISE_SETS:
                if psd[ns][sensor] is None:
                    psd[ns][sensor] = psd[have[0]][sensor]
                    notes.append(f"no '{ns}' noise power for {key}: '{have[0]}' value used")
        bias_rw = _get(d, "sensors.gyroscope.bias_random_walk", default=None)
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
                   source=source)


def _psd(d: Mapping, path: str) -> float:
    """A spectral power in SI units^2/Hz (degree-based units are converted to rad)."""
    value, meta = _get(d, path, with_meta=True)
    unit = _canon_unit(meta.get("unit", "")).lower()
    if "deg" in unit or "°" in unit:
        value = value * (math.pi / 180.0) ** 2
    if value < 0:
        raise ParamsError(f"params.yaml: key '{path}' must be >= 0")
    return float(value)


def _rate_factor(unit: str, key: str) -> float:
    """Factor converting a motor-line unit to rad/s-based units."""
    u = _canon_unit(unit).lower()
    if u.startswith("rpm"):
        return RPM_TO_RAD_S
    if u.startswith("rad/s") or u.startswith("rad/(s"):
        return 1.0
    raise ParamsError(f"params.yaml: key '{key}' has unit '{unit}', expected rpm/... or rad/s/...")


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
