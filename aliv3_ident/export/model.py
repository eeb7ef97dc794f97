"""The vehicle as the exporters see it: params.yaml flattened to SI numbers with a status each.

Every exported number carries one of these statuses (stated in every export's header):

``identified``  computed by an identification stage (the leaf has ``stage:``)
``given``       a bench.yaml constant (measured or printed in the thesis)
``assumed``     marked ``assumed: true`` in params.yaml (e.g. the motor time constant)
``derived``     computed here from the values above (e.g. the top speed from an RPM/V line)
``defaulted``   absent from params.yaml: the exporter's default (e.g. drag coefficients = 0)

The numbers come from :mod:`sim.plant.params` (the one reader of params.yaml: unit-checked SI values, K_T
and K_Q derived from C_T and C_P there); :mod:`aliv3_ident.export.reading` (``build_model``) reads only
the status flags (``stage``, ``source``, ``assumed``, ``synthetic``) from the tree.  Consumers that want rpm get it converted in
their exporter (MATLAB ``rpmv_*``, URDF ``kf``/``km``/``max_speed_kmh``).

Frames: params.yaml is body FRD / inertial NED.  Consumers with a z-up world and an FLU body
(RotorPy, Gazebo, PyBullet) get ``C @ v`` and ``C @ I @ C.T`` with ``C = diag(1, -1, -1)``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from typing import TYPE_CHECKING

from aliv3_ident.core.units import RPM  # noqa: F401  rad/s per rpm, for the exporters' rpm edges

if TYPE_CHECKING:
    from sim.plant.params import Vehicle

C_FLU = np.diag([1.0, -1.0, -1.0])    # FRD -> FLU (and NED -> north-west-up)
NOISE_SETS = ("theoretical", "motors_off", "motors_on")
STATUSES = ("identified", "given", "assumed", "derived", "defaulted")
#: Formats written for a campaign without a vehicle (the others describe a vehicle to fly).
NO_VEHICLE_FORMATS = ("json", "matlab")


@dataclass
class Val:
    """One exported number: SI ``value``, its ``unit``, ``status`` and where it came from.

    Attributes
    ----------
    value : float or array-like
        The value, in ``unit`` (SI).
    unit : str
        Its unit.
    status : str
        'identified', 'given', 'assumed', 'derived' or 'defaulted'.
    source : str
        The params.yaml key (or rule) it came from.
    note : str
        Free-text note.
    """

    value: object
    unit: str
    status: str
    source: str
    note: str = ""

    def tag(self) -> str:
        """Short provenance text for a comment: ``identified: propeller.K_T``."""
        t = f"{self.status}: {self.source}"
        return f"{t}; {self.note}" if self.note else t


@dataclass
class Rotor:
    """One rotor, body FRD.  ``spin`` is its sense of rotation seen from above (params.yaml); ``yaw_sign``
    the sign of its reaction torque about body z (down), from :func:`sim.plant.params.spin_yaw_sign` (the one
    definition: 'ccw' +1, 'cw' -1), Mz = sum(yaw_sign_i K_Q w_i^2) (docs/conventions.md "Rotor spin").

    Attributes
    ----------
    id : str
        Motor id ("1".."n").
    position : Val
        Rotor position (3,) [m], body FRD.
    spin : str
        'ccw' or 'cw' seen from above, as in params.yaml.
    yaw_sign : int
        +1 or -1: sign of the reaction torque about body z (down).
    rpmv_slope : Val or None
        Speed per volt per PWM step [rad/s/(V*us)].
    rpmv_intercept : Val or None
        Speed per volt at zero PWM [rad/s/V].
    omega_max : Val or None
        Top speed [rad/s].
    omega_dead_zone : Val or None
        Slowest running speed [rad/s].
    hover_pwm : Val or None
        Hover PWM [us].
    axis : Val or None
        Unit thrust axis (3,) [1], body FRD (``motors.<i>.thrust_axis``); None: the default
        :data:`sim.plant.allocation.UP` = [0, 0, -1] (thrust up).
    """

    id: str
    position: Val                  # (3,) m, FRD
    spin: str                      # label as in params.yaml
    yaw_sign: int
    rpmv_slope: Val | None = None      # rad/s/(V us)
    rpmv_intercept: Val | None = None  # rad/s/V
    omega_max: Val | None = None       # rad/s
    omega_dead_zone: Val | None = None  # rad/s, slowest running speed
    hover_pwm: Val | None = None
    axis: Val | None = None

    @property
    def position_flu(self) -> np.ndarray:
        return C_FLU @ np.asarray(self.position.value, float)

    @property
    def axis_frd(self) -> np.ndarray:
        """Unit thrust axis, body FRD [1] (the default [0, 0, -1] unless params.yaml gives one)."""
        from sim.plant.allocation import UP

        d = np.asarray(UP if self.axis is None else self.axis.value, float)
        return d / np.linalg.norm(d)

    @property
    def axis_flu(self) -> np.ndarray:
        """Unit thrust axis, body FLU [1] (z up: [0, 0, 1] for an untilted rotor)."""
        return C_FLU @ self.axis_frd

    @property
    def default_axis(self) -> bool:
        """True when the thrust axis is the untilted [0, 0, -1] FRD (to 1e-12)."""
        return bool(np.allclose(self.axis_frd, [0.0, 0.0, -1.0], rtol=0, atol=1e-12))

    @property
    def yaw_sign_flu(self) -> int:
        """Sign of the rotor's torque about body z UP (FLU): -yaw_sign."""
        return -self.yaw_sign

    @property
    def spin_axis_flu(self) -> int:
        """Sign of the propeller's angular velocity along body z UP (FLU) = -yaw_sign_flu = yaw_sign:
        +1 for a rotor turning ccw seen from above (its reaction torque on the airframe is opposite)."""
        return self.yaw_sign


#: servo keys of params.yaml vehicle.tilt.servo, SI units
SERVO_KEYS = {"model": "", "rate_limit": "rad/s", "time_constant": "s", "travel": "rad", "quantum": "rad",
              "supply_voltage": "V", "stall_torque": "N*m"}
#: joint effort placeholder when params.yaml has no stall torque: Futaba S3003 datasheet 3.2 kg*cm at 4.8 V
DEFAULT_STALL_TORQUE = 3.2 * 9.80665e-2


@dataclass
class Tilt:
    """The swivel arms (params.yaml ``vehicle.tilt``, else sim.tilt.model's defaults, status 'defaulted').

    ``rotors``: ids of the tilting rotors; ``hub_offset`` (3,) [m] in the rotor frame, FRD, from the
    intersection of the two tilt axes (at the rotor position); ``theta_range``, ``phi_range`` (2,) [rad];
    ``servo``: {key of SERVO_KEYS: Val}.  theta_i turns arm i about body y (FRD; -y in FLU), phi_i the
    motor tube about the turned arm's x; rotor frame R_y(theta_i) R_x(phi_i) (sim/tilt/model.py).

    Attributes
    ----------
    rotors : list of str
        Ids of the tilting rotors.
    hub_offset : Val
        (3,) [m], rotor frame, FRD.
    theta_range, phi_range : Val
        (2,) [rad].
    servo : dict
        Key of ``SERVO_KEYS`` -> :class:`Val` (SI).
    """

    rotors: list
    hub_offset: Val
    theta_range: Val
    phi_range: Val
    servo: dict

    def limits(self, which: str) -> tuple[float, float]:
        """Joint range [rad] of 'theta' or 'phi': the mechanical range within the servo travel +-travel/2."""
        lo, hi = (float(x) for x in (self.theta_range if which == "theta" else self.phi_range).value)
        half = 0.5 * float(self.servo["travel"].value)
        return max(lo, -half), min(hi, half)

    @property
    def velocity(self) -> float:
        """Joint speed limit [rad/s]: the servo's no-load slew rate."""
        return float(self.servo["rate_limit"].value)

    @property
    def effort(self) -> float:
        """Joint torque limit [N*m]: the servo's stall torque (a placeholder when 'defaulted')."""
        return float(self.servo["stall_torque"].value)

    @property
    def hub_offset_flu(self) -> np.ndarray:
        return C_FLU @ np.asarray(self.hub_offset.value, float)

    def status(self) -> dict:
        out = {f"vehicle.tilt.{k}": getattr(self, k).status for k in ("hub_offset", "theta_range", "phi_range")}
        out.update({f"vehicle.tilt.servo.{k}": v.status for k, v in self.servo.items()})
        return out

    def summary(self) -> dict:
        """Plain-JSON description (SI) with the status of every value."""
        def one(v):
            x = v.value
            return {"value": x.tolist() if isinstance(x, np.ndarray) else x, "unit": v.unit, "status": v.status,
                    "source": v.source}
        lo_t, hi_t = self.limits("theta")
        lo_p, hi_p = self.limits("phi")
        return {"tilted_rotors": [int(r) for r in self.rotors], "hub_offset": one(self.hub_offset),
                "theta_range": one(self.theta_range), "phi_range": one(self.phi_range),
                "servo": {k: one(v) for k, v in self.servo.items()},
                "joints": {"theta": {"axis_frd": [0, 1, 0], "lower": lo_t, "upper": hi_t},
                           "phi": {"axis": "arm x after theta", "lower": lo_p, "upper": hi_p},
                           "velocity": self.velocity, "effort": self.effort, "unit": "rad, rad/s, N*m"}}


@dataclass
class Model:
    """Everything the exporters need, SI, with provenance.  Build it with :func:`build_model`.

    ``vehicle`` is the simulator's :class:`sim.plant.params.Vehicle` of the same file (None when the file
    is too incomplete for the simulator); ``uncertainty`` the relative standard deviations [1] of
    :func:`sim.plant.uncertainty.uncertainty_sources`.

    Attributes
    ----------
    name : str
        Model (vehicle) name.
    campaign : str
        Campaign name.
    package_version : str
        aliv3-ident version that wrote the export.
    params_sha256 : str
        sha256 of params.yaml's bytes.
    vals : dict
        Key -> :class:`Val` (scalars, vectors, matrices; SI).
    rotors : list of Rotor
        In motor order "1".."n".
    noise : dict
        Sensor -> set -> :class:`Val` (two-sided white-noise power Pow, [unit^2/Hz]).
    missing : list of str
        params.yaml keys that were absent.
    warnings : list of str
        Warnings for the exports.
    noise_set : str
        Noise set given to single-IMU consumers.
    vehicle : sim.plant.params.Vehicle or None
        The simulator's vehicle of the same file.
    uncertainty : dict
        Relative standard deviations [1].
    tilt : Tilt or None
        Swivel arms (None: the tilting rotors are not in motors).
    stand_only : bool
        params.yaml has no ``vehicle`` block (a stand-only or IMU-only campaign): nothing to fly, so
        only the formats of :data:`NO_VEHICLE_FORMATS` are written.
    """

    name: str
    campaign: str
    package_version: str
    params_sha256: str
    vals: dict = field(default_factory=dict)         # key -> Val (scalars, vectors, matrices)
    rotors: list = field(default_factory=list)       # [Rotor] in motor order "1".."n"
    noise: dict = field(default_factory=dict)        # sensor -> set -> Val (Pow, two-sided)
    missing: list = field(default_factory=list)      # params keys that were absent
    warnings: list = field(default_factory=list)
    noise_set: str = "motors_on"                     # set given to single-IMU consumers
    vehicle: Vehicle | None = None
    uncertainty: dict = field(default_factory=dict)
    tilt: Tilt | None = None                         # swivel arms (None: the tilting rotors are not in motors)
    stand_only: bool = False                         # no vehicle block: only NO_VEHICLE_FORMATS are written

    def get(self, key: str) -> Val | None:
        return self.vals.get(key)

    @property
    def stem(self) -> str:
        """File stem of every export: the campaign name made safe (:func:`file_stem`)."""
        return file_stem(self.campaign)

    def effectiveness(self) -> np.ndarray:
        """Effectiveness matrix E (6, N) of the rotors at zero tilt: [Fx, Fy, Fz, Mx, My, Mz] [N, N m] =
        E w^2, body FRD (:func:`sim.plant.allocation.effectiveness`; needs K_T and K_Q)."""
        from sim.plant.allocation import effectiveness

        return effectiveness([r.position.value for r in self.rotors], [r.yaw_sign for r in self.rotors],
                             self.v("K_T"), self.v("K_Q"), [r.axis_frd for r in self.rotors])

    def yaw_authority(self) -> bool:
        """True when the rotors alone control thrust, roll, pitch and yaw independently (rank 4 of the rows
        Fz, Mx, My, Mz of :meth:`effectiveness`, relative tolerance 1e-9)."""
        A = self.effectiveness()[2:]
        sv = np.linalg.svd(A, compute_uv=False)
        return bool(len(sv) >= 4 and sv[3] > 1e-9 * sv[0])

    def axes_text(self, flu: bool) -> str:
        """Which rotor the body x and y axes point to (FRD or FLU), for FRAME lines: e.g.
        'x -> rotor 1, y -> rotor 4'; 'x forward, y right' when no rotor lies on an axis."""
        def on(axis):
            for r in self.rotors:
                p = r.position_flu if flu else np.asarray(r.position.value, float)
                if p[axis] > 0 and np.allclose(np.delete(p[:2], axis), 0.0, atol=1e-9 * abs(p[axis])):
                    return r
            return None
        rx, ry = on(0), on(1)
        x = f"x -> rotor {rx.id}" if rx is not None else "x forward"
        y = (f"y -> rotor {ry.id}" + (" (left)" if flu else "")) if ry is not None else ("y left" if flu else "y right")
        return f"{x}, {y}"

    def v(self, key: str, default=None):
        """The SI value of ``key`` (or ``default`` when absent)."""
        x = self.vals.get(key)
        return default if x is None else x.value

    def has(self, *keys: str) -> bool:
        return all(k in self.vals for k in keys)

    @property
    def inertia_frd(self) -> np.ndarray:
        return np.asarray(self.v("inertia"), float)

    @property
    def inertia_flu(self) -> np.ndarray:
        return C_FLU @ self.inertia_frd @ C_FLU.T

    def status_table(self) -> dict:
        """{key: status} of every exported value (rotor values as ``motors.<id>.<name>``)."""
        out = {k: v.status for k, v in self.vals.items()}
        for r in self.rotors:
            for n in ("position", "rpmv_slope", "rpmv_intercept", "omega_max", "omega_dead_zone", "hover_pwm", "axis"):
                x = getattr(r, n)
                if x is not None:
                    out[f"motors.{r.id}.{n}"] = x.status
        for s, sets in self.noise.items():
            for ns, x in sets.items():
                out[f"sensors.{s}.noise_power.{ns}"] = x.status
        if self.tilt is not None:
            out.update(self.tilt.status())
        return out

    def flagged(self) -> list[str]:
        """Human lines naming every assumed, defaulted or derived value (for headers)."""
        lines = []
        for st in ("assumed", "defaulted", "derived"):
            keys = [k for k, s in self.status_table().items() if s == st]
            if keys:
                lines.append(f"{st.upper()}: " + ", ".join(keys))
        return lines


def file_stem(campaign: str) -> str:
    """Safe file stem of a campaign name: letters, digits and '_' only, starting with a letter (so it is
    also a MATLAB identifier and a Python module name); 'campaign' when empty.

    Parameters
    ----------
    campaign : str
        The params tree's ``campaign`` field.
    """
    s = re.sub(r"[^A-Za-z0-9_]+", "_", str(campaign).strip()).strip("_")[:64]
    if not s:
        return "campaign"
    return s if s[0].isalpha() else f"campaign_{s}"


# --------------------------------------------------------------------------- common derived values
def hover_speed(m: Model) -> float:
    """Equal-thrust hover speed sqrt(m g / (n K_T)) [rad/s] (mass [kg], g [m/s^2], K_T [N s^2/rad^2]).

    Parameters
    ----------
    m : Model
        The model (needs mass, gravity, K_T and rotors).
    """
    return math.sqrt(m.v("mass") * m.v("gravity") / (len(m.rotors) * m.v("K_T")))


def hover_speeds(m: Model):
    """Per-rotor hover speeds [rad/s] from the balance of forces and moments (the simulator's trim, any
    layout; equal for a symmetric one), or None when the model has no simulator vehicle or no level trim.

    Parameters
    ----------
    m : Model
        The model (its ``vehicle``).
    """
    if m.vehicle is None:
        return None
    from sim.plant.model import TrimError, hover_trim

    try:
        return [float(w) for w in hover_trim(m.vehicle).omega]
    except TrimError:
        return None


def require(m: Model, fmt: str, *, speeds: bool = True) -> list[str]:
    """Keys a dynamic-simulator export ``fmt`` needs that the model lacks (empty when complete).

    Parameters
    ----------
    m : Model
        The model.
    fmt : str
        The export format (not used by the check itself).
    speeds : bool
        Also require every rotor's top speed.
    """
    keys = {"mass": "vehicle.mass", "inertia": "vehicle.inertia", "K_T": "propeller.K_T", "K_Q": "propeller.K_Q",
            "gravity": "environment.gravity"}
    need = [v for k, v in keys.items() if k not in m.vals]
    if not m.rotors:
        need.append("motors")
    if speeds and any(r.omega_max is None for r in m.rotors):
        need.append("motors.<i>.rpm_per_volt (rotor top speed)")
    return need


def density_from_power(pow_two_sided):
    """White-noise density N = sqrt(Pow) [unit/sqrt(Hz)] from the two-sided spectral power Pow [unit^2/Hz].

    Parameters
    ----------
    pow_two_sided : float or array-like
        Pow [unit^2/Hz].
    """
    return np.sqrt(np.asarray(pow_two_sided, float))


def rotorpy_density(pow_two_sided):
    """RotorPy's IMU ``noise_density``: it draws sigma = density*sqrt(f_s/2) per sample, and our
    sigma = sqrt(Pow*f_s), so its density is sqrt(2*Pow) (docs/numerics.md).

    Parameters
    ----------
    pow_two_sided : float or array-like
        Two-sided spectral power Pow [unit^2/Hz].
    """
    return np.sqrt(2.0 * np.asarray(pow_two_sided, float))


def header_lines(m: Model, fmt: str, frame: str, extra: list[str] | None = None) -> list[str]:
    """The common header of every export (plain lines, no comment markers).

    Parameters
    ----------
    m : Model
        The model.
    fmt : str
        Format name shown in the first line (e.g. 'MATLAB').
    frame : str
        The FRAME line's text.
    extra : list of str, optional
        Lines appended at the end.
    """
    lines = [
        f"{m.name} - {fmt} export of campaign '{m.campaign}', written by aliv3-ident {m.package_version}",
        f"from params.yaml sha256 {m.params_sha256 or '(unknown)'}; do not edit: regenerate with "
        f"python pipeline.py export (format {FORMAT_KEYS.get(fmt, 'all')}).",
        f"FRAME: {frame}",
        "UNITS: SI (kg, m, s, rad, N, N*m, V) unless a line says otherwise; PWM in microseconds.",
        "NOISE: Pow = sigma^2/f_s is the two-sided white-noise spectral power of params.yaml (thesis 3.3.2);"
        " density N = sqrt(Pow) per sqrt(Hz) = Allan deviation at 1 s; per-sample sigma = sqrt(Pow*f_s).",
        "STATUS of each value: identified (identification stage) | given (bench.yaml constant) | "
        "assumed (params.yaml says assumed) | derived (computed by the exporter) | defaulted (absent: "
        "exporter default).",
    ]
    lines += m.flagged()
    if "tau" in m.vals:
        lines.append(f"MOTOR TIME CONSTANT tau = {m.v('tau'):g} s is {m.vals['tau'].status.upper()} "
                     "(the thesis does not identify it).")
    lines.append("SPIN: params.yaml's spin is the propeller's sense of rotation SEEN FROM ABOVE; its reaction torque "
                 "on the airframe about body z (down) is yaw_sign*K_Q*w^2, yaw_sign = +1 for 'ccw', -1 for 'cw' "
                 "(sim.plant.params.spin_yaw_sign; docs/conventions.md). Here: "
                 + ", ".join(f"rotor {r.id} {r.spin} ({r.yaw_sign:+d})" for r in m.rotors)
                 + ("; Mz = " + " ".join(f"{'+' if r.yaw_sign > 0 else '-'}Q{r.id}" for r in m.rotors)
                    if m.rotors else "") + ". This export keeps those torque signs.")
    if m.tilt is not None:
        t = m.tilt
        lt, lp = t.limits("theta"), t.limits("phi")
        lines.append(f"TILT: rotors {', '.join(t.rotors)} on swivel arms, theta_i about body y in "
                     f"[{lt[0]:.6g}, {lt[1]:.6g}] rad, phi_i about the arm in [{lp[0]:.6g}, {lp[1]:.6g}] rad "
                     f"({t.theta_range.status}/{t.phi_range.status}); servo {t.servo['model'].value}: "
                     f"{t.velocity:.6g} rad/s ({t.servo['rate_limit'].status}), stall torque {t.effort:.6g} N*m "
                     f"({t.servo['stall_torque'].status}), tau {float(t.servo['time_constant'].value):g} s "
                     f"({t.servo['time_constant'].status}).")
    return lines + list(extra or [])


FORMAT_KEYS = {"JSON": "json", "MATLAB": "matlab", "RotorPy": "rotorpy", "Gazebo Classic": "gazebo",
               "Gazebo (gz-sim)": "gz", "URDF (gym-pybullet-drones)": "urdf", "PX4 airframe": "px4"}
