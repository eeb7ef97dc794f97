"""The sensor datasheet block of bench.yaml (thesis 3.3.1, Tables 3.6-3.10): values as printed -> SI.

Datasheet values live in ``bench.yaml`` ``sensors.datasheet`` as ``{value, unit}`` in the units
the datasheet prints; :func:`parse_datasheet` converts them with :func:`aliv3_ident.core.units.to_si`
(gravity-relative units such as ``V/g`` with the datasheet's own g).  The APM readers use it to
convert ADC counts, the ``sensors`` stage for the resolutions and theoretical noise powers.
"""

from __future__ import annotations

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.units import known_units, to_si

__all__ = ["DATASHEET_KEY", "parse_datasheet"]

DATASHEET_KEY = "sensors.datasheet"

# the quantities a datasheet entry may be asked for -> their SI token in aliv3_ident.core.units
_SI_TOKEN = {
    "V": "V", "V/(m/s^2)": "V_per_m_s2", "V/(rad/s)": "V_per_rad_s", "m/s^2": "m_s2",
    "m/s^2/sqrt(Hz)": "m_s2_per_sqrtHz", "rad/s": "rad_s", "rad/s^2": "rad_s2", "Hz": "Hz", "Pa": "Pa",
    "m": "m", "rad": "rad", "T": "T", "counts/T": "counts_per_T", "dB": "dB", "1": "1",
}


def _ds_value(node, want: str, *, key: str, g: float = 9.81, n: int | None = None, required=True):
    """A datasheet entry ``{value, unit}`` (value scalar or per-axis list) in SI, checked against ``want``.

    ``g`` is the gravity of the gravity-relative units (``g``, ``V/g``, ``ug/sqrt(Hz)``).
    """
    import numpy as np

    if node is None:
        if required:
            raise InputError("missing datasheet value", file="bench.yaml", column=key)
        return None
    if not isinstance(node, dict) or "value" not in node or "unit" not in node:
        raise InputError("expected {value, unit} as printed in the datasheet", file="bench.yaml", column=key)
    unit = str(node["unit"]).strip()
    try:
        token, fac, _ = to_si(unit.replace(" ", ""), gravity=g)
    except KeyError:
        raise InputError(f"unknown datasheet unit '{unit}' (known for {want}: "
                         f"{', '.join(known_units(_SI_TOKEN[want]))})", file="bench.yaml", column=key) from None
    if token != _SI_TOKEN[want]:
        raise InputError(f"unit '{unit}' is not a {want} unit", file="bench.yaml", column=key)
    val = node["value"]
    try:
        arr = np.asarray(val, dtype=float) * fac
    except (TypeError, ValueError):
        raise InputError(f"'{val}' is not a number or a list of numbers", file="bench.yaml", column=key) from None
    if n is not None:
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        if arr.shape != (n,):
            raise InputError(f"expected one value or {n} values (x, y, z)", file="bench.yaml", column=key)
        return arr
    if arr.ndim != 0:
        return arr
    return float(arr)


def parse_datasheet(ds: dict, *, key: str = DATASHEET_KEY) -> dict:
    """Convert the ``sensors.datasheet`` block of bench.yaml to SI.

    Returns a dict with ``adc`` (bits, reference_voltage V, lsb V), ``accelerometer`` (sensitivity
    V/(m/s^2) per axis, noise_density m/s^2/sqrt(Hz) per axis, g m/s^2, range m/s^2),
    ``gyroscope`` (sensitivity V/(rad/s), noise_rms V, range rad/s, parts), ``magnetometer``
    (counts_per_T, resolution T, snr dB) and ``barometer`` (noise Pa, noise_altitude m, resolution Pa,
    resolution_altitude m).  Sensors missing from the block are missing from the result.

    Parameters
    ----------
    ds : dict
        The ``sensors.datasheet`` mapping, with units as written in bench.yaml.
    key : str
        Its bench.yaml key, for errors.
    """
    if not isinstance(ds, dict):
        raise InputError("sensors.datasheet must be a mapping", file="bench.yaml", column=key)
    out: dict = {}
    adc = ds.get("adc")
    if adc is not None:
        try:
            bits = int(adc.get("bits"))
        except (TypeError, ValueError, AttributeError):
            raise InputError("adc.bits must be an integer", file="bench.yaml", column=f"{key}.adc.bits") from None
        vref = _ds_value(adc.get("reference_voltage"), "V", key=f"{key}.adc.reference_voltage")
        out["adc"] = {"bits": bits, "reference_voltage": vref, "lsb": vref / 2 ** bits,
                      "source": adc.get("source", "")}
    acc = ds.get("accelerometer")
    if acc is not None:
        g = _ds_value(acc.get("g"), "m/s^2", key=f"{key}.accelerometer.g", required=False)
        g = 9.80665 if g is None else g
        k = f"{key}.accelerometer"
        sens = _ds_value(acc.get("sensitivity"), "V/(m/s^2)", key=f"{k}.sensitivity", g=g, n=3)
        v_spec = _ds_value(acc.get("sensitivity_supply"), "V", key=f"{k}.sensitivity_supply", required=False)
        v_sup = _ds_value(acc.get("supply"), "V", key=f"{k}.supply", required=False)
        if (v_spec is None) != (v_sup is None):
            raise InputError("give both sensitivity_supply (the supply of the datasheet's sensitivity) and supply "
                             "(the board's), or neither", file="bench.yaml", column=f"{k}.supply")
        out["accelerometer"] = {
            "part": str(acc.get("part", "")), "g": g,
            "sensitivity_datasheet": sens,
            # a ratiometric sensor's sensitivity scales with its supply
            "sensitivity": sens * (v_sup / v_spec) if v_spec else sens,
            "supply": v_sup, "sensitivity_supply": v_spec,
            "noise_density": _ds_value(acc.get("noise_density"), "m/s^2/sqrt(Hz)", key=f"{k}.noise_density",
                                       g=g, n=3, required=False),
            "range": _ds_value(acc.get("range"), "m/s^2", key=f"{k}.range", g=g, required=False),
            "zero_output": _ds_value(acc.get("zero_output"), "V", key=f"{k}.zero_output", n=3, required=False),
            "source": str(acc.get("source", "")),
        }
    gyr = ds.get("gyroscope")
    if gyr is not None:
        k = f"{key}.gyroscope"
        parts = gyr.get("part", "")
        out["gyroscope"] = {
            "part": [str(p) for p in parts] if isinstance(parts, list) else [str(parts)] * 3,
            "sensitivity": _ds_value(gyr.get("sensitivity"), "V/(rad/s)", key=f"{k}.sensitivity", n=3),
            "noise_rms": _ds_value(gyr.get("noise_rms"), "V", key=f"{k}.noise_rms", n=3, required=False),
            "range": _ds_value(gyr.get("range"), "rad/s", key=f"{k}.range", required=False),
            "zero_output": _ds_value(gyr.get("zero_output"), "V", key=f"{k}.zero_output", n=3, required=False),
            "source": str(gyr.get("source", "")),
        }
    mag = ds.get("magnetometer")
    if mag is not None:
        k = f"{key}.magnetometer"
        out["magnetometer"] = {
            "part": str(mag.get("part", "")),
            "counts_per_T": _ds_value(mag.get("gain"), "counts/T", key=f"{k}.gain", required=False),
            "resolution": _ds_value(mag.get("resolution"), "T", key=f"{k}.resolution", required=False),
            "snr_dB": _ds_value(mag.get("signal_to_noise"), "dB", key=f"{k}.signal_to_noise", required=False),
            "source": str(mag.get("source", "")),
        }
    baro = ds.get("barometer")
    if baro is not None:
        k = f"{key}.barometer"
        out["barometer"] = {
            "part": str(baro.get("part", "")),
            "noise": _ds_value(baro.get("noise"), "Pa", key=f"{k}.noise", required=False),
            "noise_altitude": _ds_value(baro.get("noise_altitude"), "m", key=f"{k}.noise_altitude", required=False),
            "resolution": _ds_value(baro.get("resolution"), "Pa", key=f"{k}.resolution", required=False),
            "resolution_altitude": _ds_value(baro.get("resolution_altitude"), "m",
                                             key=f"{k}.resolution_altitude", required=False),
            "source": str(baro.get("source", "")),
        }
    return out
