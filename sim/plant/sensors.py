"""Sensor models of the ALIV3 IMU shield (thesis 2.4, 2.6.2).

- gyroscope (eq. 2.98): Omega + white noise + slowly varying bias (random walk);
- accelerometer, two models (``accel_model``):

  * ``'thesis'`` (eq. 2.100 with the sign that reproduces Appendix C's D, thesis erratum E9):
    a = S g^I - (dOmega/dt x r_s + Omega x (Omega x r_s)) + noise: it sees gravity, not the vehicle's
    acceleration;
  * ``'specific_force'`` (physical): a = -f_s + noise with f_s = S (a_s^I - g^I) the specific force at
    the sensor position r_s, i.e. the thesis model minus the CG acceleration dV/dt + Omega x V
    (sign kept as the thesis's: +g along body z at rest, so both models agree at rest; a real IMU
    reports f_s, the opposite sign). With untilted rotors the only horizontal body force is the
    rotor drag, so without it the x/y channels would carry no tilt information at all; this model
    is flown with the rotor drag -k_d (U, V) in body x/y added to the plant (:func:`with_rotor_drag`),
    which the accelerometer then measures. k_d is ASSUMED (:data:`ROTOR_DRAG_NS_M`);
- compass (eq. 2.103): S [1, 0, 0]^T + noise + bias;
- barometer (eqs. 2.105-2.106): p = p0 (1 + Z/44330)^5.255 (NED Z, -Z = altitude), p + noise, and
  the altitude it implies.

Noise: sigma = sqrt(Pow * f_s) per sample, with Pow the two-sided spectral power of params.yaml.
Each vehicle has one ``SeedSequence``; it is spawned into independent
streams per sensor (gyro noise, gyro bias, accelerometer, compass, barometer), so changing one
sensor's settings does not change the others' noise, and the same seed gives the same samples.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sim.plant.model import VehicleStack
from sim.plant.params import NOISE_SETS
from sim.plant.sensor_equations import N_MEAS, baro_altitude, baro_pressure, measure_row

__all__ = ["SensorOptions", "SensorSuite", "measure", "sensor_streams", "barometric_pressure",
           "barometric_altitude", "with_rotor_drag", "STREAMS", "ACCEL_MODELS", "ROTOR_DRAG_NS_M"]

STREAMS = ("gyro", "gyro_bias", "accel", "mag", "baro")
#: columns of :attr:`SensorSuite.noise_rows`: gyro noise, gyro bias, accelerometer, compass (3 each), barometer
NOISE_COLUMNS = ("gyro_x", "gyro_y", "gyro_z", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z", "accel_x", "accel_y",
                 "accel_z", "mag_x", "mag_y", "mag_z", "baro")
NOISE_COLUMNS_OF = {"gyro": slice(0, 3), "gyro_bias": slice(3, 6), "accel": slice(6, 9), "mag": slice(9, 12), "baro": 12}
ACCEL_MODELS = ("thesis", "specific_force")
#: ASSUMED linear rotor drag of the whole vehicle in body x/y [N s/m] (not identified; no bench test of
#: the thesis measures it). Order of magnitude from the rotor-drag model F = -k_d,rotor omega v_perp per
#: rotor with RotorPy's AscTec Hummingbird value k_d,rotor = 1.19e-4 kg/rad: 4 x 1.19e-4 x 577 rad/s
#: (the ALIV3's hover speed) = 0.27 N s/m, rounded to 0.3.
ROTOR_DRAG_NS_M = 0.3


@dataclass(frozen=True)
class SensorOptions:
    """Sensor settings.

    Parameters
    ----------
    ideal : bool
        No noise and no bias (models only).
    noise : {'motors_on', 'motors_off', 'theoretical'}
        Which spectral powers of params.yaml to use (thesis flag of 2.6.2).
    accel_model : {'thesis', 'specific_force'} or tuple of them (one per vehicle)
        'thesis' neglects the CG acceleration (eq. 2.100); 'specific_force' includes it.
    gyro_bias : bool
        Add the random-walk gyro bias (density ``Vehicle.gyro_bias_rw``, assumed).
    gyro_bias0 : float or (3,)
        Initial gyro bias [rad/s].
    mag_bias : (3,)
        Constant compass bias (hard iron) [1].
    """

    ideal: bool = False
    noise: str = "motors_on"
    accel_model: str = "thesis"
    gyro_bias: bool = True
    gyro_bias0: float | tuple = 0.0
    mag_bias: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if self.noise not in NOISE_SETS:
            raise ValueError(f"noise must be one of {NOISE_SETS}, got {self.noise!r}")
        am = (self.accel_model,) if isinstance(self.accel_model, str) else tuple(self.accel_model)
        if not am or any(a not in ACCEL_MODELS for a in am):
            raise ValueError("accel_model must be 'thesis' or 'specific_force' (or a tuple of them per vehicle)")


def with_rotor_drag(vehicle, k_d: float = ROTOR_DRAG_NS_M):
    """Copy of ``vehicle`` with the linear rotor drag -k_d (U, V) in body x/y [N s/m].

    A vehicle whose params already carry a non-zero drag (``vehicle.drag_coefficients``) keeps it.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (returned itself when it has a drag or ``k_d`` is 0).
    k_d : float
        Drag coefficient [N s/m] in body x and y.
    """
    if np.any(np.asarray(vehicle.drag) != 0) or k_d == 0:
        return vehicle
    return vehicle.replace(drag=np.array([float(k_d), float(k_d), 0.0]))


def barometric_pressure(Z, p0=101325.0):
    """Static pressure [Pa] at NED height Z [m] (inverse of eq. 2.105).

    Parameters
    ----------
    Z : array_like
        NED height (negative up) [m].
    p0 : float
        Sea-level pressure [Pa].
    """
    return baro_pressure(np.asarray(Z), p0)


def barometric_altitude(p, p0=101325.0):
    """NED Z [m] from pressure [Pa], eq. 2.105: Z = -44330 (1 - (p/p0)^(1/5.255)).

    Parameters
    ----------
    p : array_like
        Static pressure [Pa].
    p0 : float
        Sea-level pressure [Pa].
    """
    return baro_altitude(np.asarray(p), p0)


def measure(x, xdot, r_s, g, p0=101325.0, accel_model: str = "thesis") -> dict:
    """Noise-free sensor outputs (vectorised over a leading axis, complex-safe).

    Parameters
    ----------
    x, xdot : array_like (..., 12)
        State and its derivative (for dOmega/dt and dV/dt).
    r_s : array_like (..., 3) or (3,)
        Accelerometer position from the CG, body FRD [m].
    g : float or array_like (...)
        Gravity [m/s^2].
    p0 : float
        Sea-level pressure [Pa].
    accel_model : {'thesis', 'specific_force'} or bool array_like (...)
        A boolean array selects 'specific_force' per vehicle.

    Returns
    -------
    dict
        ``gyro`` (..., 3) [rad/s], ``accel`` (..., 3) [m/s^2], ``mag`` (..., 3) [1],
        ``baro_p`` (...) [Pa], ``baro_z`` (...) [m].
    """
    x = np.asarray(x)
    xdot = np.asarray(xdot)
    r_s = np.asarray(r_s)
    sf_rows = accel_model if not isinstance(accel_model, str) else accel_model == "specific_force"
    out = [None] * N_MEAS
    measure_row(np.moveaxis(x, -1, 0), np.moveaxis(xdot, -1, 0), np.moveaxis(r_s, -1, 0), g, p0,
                np.asarray(sf_rows, dtype=float), out)
    P, Q, R, ax, ay, az, m0, m1, m2, bp, bz = out
    return {
        "gyro": np.stack(np.broadcast_arrays(P, Q, R), axis=-1),
        "accel": np.stack(np.broadcast_arrays(ax, ay, az), axis=-1),
        "mag": np.stack(np.broadcast_arrays(m0, m1, m2), axis=-1),
        "baro_p": bp,
        "baro_z": bz,
    }


def _seed_state(seed):
    """What fixes the streams :func:`sensor_streams` makes from ``seed`` (hashable)."""
    if isinstance(seed, np.random.SeedSequence):
        return ("ss", repr(seed.entropy), tuple(seed.spawn_key), seed.pool_size, seed.n_children_spawned)
    return ("int", repr(seed))


def sensor_streams(seed) -> dict:
    """Independent ``numpy.random.Generator`` per sensor stream from one seed.

    Parameters
    ----------
    seed : int or numpy.random.SeedSequence

    Returns
    -------
    dict
        ``{name: Generator}`` for ``STREAMS``.
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, ss.spawn(len(STREAMS)))}


class SensorSuite:
    """All sensors of N vehicles, sampled ``n_samples`` times at ``rate`` Hz.

    The noise of the whole run is drawn at construction (one call per vehicle and stream), so a
    batch of N vehicles costs no more Python calls per sample than one vehicle. It is stored per
    vehicle in ``noise_rows`` (N, n_samples, 13) (columns :data:`NOISE_COLUMNS`, the layout the
    compiled loop reads); ``noise`` holds (n_samples, N, ...) views of it by sensor.

    Parameters
    ----------
    stack : VehicleStack
    options : SensorOptions
    seeds : sequence of int or SeedSequence, one per vehicle
    n_samples : int
    rate : float
        Sample rate [Hz] (sets sigma = sqrt(Pow * rate) and the bias random-walk step).
    """

    def __init__(self, stack: VehicleStack, options: SensorOptions, seeds: Sequence, n_samples: int,
                 rate: float):
        self.options = options
        self.n = stack.n
        self.rate = float(rate)
        vs = stack.vehicles
        self.r_s = np.array([v.accel_position for v in vs])          # (N, 3)
        self.g = stack.g                                               # (N,)
        self.p0 = np.array([v.sea_level_pressure for v in vs])        # (N,)
        K, N = int(n_samples), self.n
        self.noise = None
        self.noise_rows = None
        if not options.ideal:
            if len(seeds) != N:
                raise ValueError(f"need one seed per vehicle ({N}), got {len(seeds)}")
            rows = np.empty((N, K, len(NOISE_COLUMNS)))     # one contiguous block per vehicle
            out = {k: np.swapaxes(rows[:, :, c], 0, 1) for k, c in NOISE_COLUMNS_OF.items()}
            bias = out["gyro_bias"]
            dt = 1.0 / self.rate
            b0 = np.broadcast_to(np.asarray(options.gyro_bias0, float), (3,))
            # rows with the same vehicle and the same seed state draw the same noise (the Monte
            # Carlo flies every vehicle with every controller and test on one noise): drawn once
            done: dict = {}
            for i, (v, sd) in enumerate(zip(vs, seeds)):
                key = (id(v), _seed_state(sd))
                j = done.get(key)
                if j is not None:
                    if isinstance(sd, np.random.SeedSequence):
                        sd.spawn(len(STREAMS))       # advanced as if drawn (as sensor_streams does)
                    rows[i] = rows[j]
                    continue
                done[key] = i
                rng = sensor_streams(sd)
                psd = v.noise_psd[options.noise]
                sig = {k: np.sqrt(np.asarray(psd[k]) * self.rate) for k in ("gyro", "accel", "mag", "baro")}
                out["gyro"][:, i] = rng["gyro"].standard_normal((K, 3)) * sig["gyro"]
                out["accel"][:, i] = rng["accel"].standard_normal((K, 3)) * sig["accel"]
                out["mag"][:, i] = rng["mag"].standard_normal((K, 3)) * sig["mag"]
                out["baro"][:, i] = rng["baro"].standard_normal(K) * sig["baro"]
                if options.gyro_bias:
                    steps = rng["gyro_bias"].standard_normal((K, 3)) * (v.gyro_bias_rw * np.sqrt(dt))
                    steps[0] = 0.0
                    bias[:, i] = b0 + np.cumsum(steps, axis=0)
                else:
                    bias[:, i] = b0
            self.noise = out
            self.noise_rows = rows
        self.mag_bias = np.asarray(options.mag_bias, float)
        am = options.accel_model
        if isinstance(am, str):
            self.accel_rows = am
        else:
            if len(am) != self.n:
                raise ValueError(f"accel_model has {len(am)} entries for {self.n} vehicles")
            self.accel_rows = np.array([a == "specific_force" for a in am])

    def sample(self, k: int, x: np.ndarray, xdot: np.ndarray) -> dict:
        """Measurements of sample ``k`` for states ``x`` (N, 12) with derivatives ``xdot`` (N, 12).

        Returns ``gyro``, ``accel``, ``mag`` (N, 3), ``baro_p``, ``baro_z`` (N,) and, when not
        ideal, ``gyro_bias`` (N, 3) (the true bias, for estimator diagnostics).
        """
        m = measure(x, xdot, self.r_s, self.g, self.p0, self.accel_rows)
        if self.noise is not None:
            nz = self.noise
            m["gyro"] = m["gyro"] + nz["gyro"][k] + nz["gyro_bias"][k]
            m["accel"] = m["accel"] + nz["accel"][k]
            m["mag"] = m["mag"] + nz["mag"][k] + self.mag_bias
            m["baro_p"] = m["baro_p"] + nz["baro"][k]
            m["baro_z"] = barometric_altitude(m["baro_p"], self.p0)
            m["gyro_bias"] = nz["gyro_bias"][k]
        return m
