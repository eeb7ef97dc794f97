"""Sensor datasheets (thesis 3.3.1): stage ``sensors`` — resolutions (eqs. 3.9-3.11), theoretical noise powers.

The datasheet block of bench.yaml is parsed to SI by :func:`aliv3_ident.ingest.datasheet.parse_datasheet`;
the theoretical powers follow the thesis's ``Pow = sigma**2 / f`` (eq. 3.12) with ``f`` the
theoretical rate (``sensors.sample_rate``, 50 Hz).  ``THESIS`` holds Tables 3.11-3.15 as printed,
also for the measured powers of the ``noise`` stage.
"""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.results import Check, StageInput, StageResult, _jsonable, compare, quantity
from aliv3_ident.core.units import DEG
from aliv3_ident.identify.noise_stats import altitude_sensitivity, white_power
from aliv3_ident.identify.settings import compare_thesis
from aliv3_ident.ingest.bench_values import bench_value
from aliv3_ident.ingest.datasheet import parse_datasheet

AXES = ("x", "y", "z")

# Thesis Tables 3.11-3.15 (and eqs. 3.9-3.11) as printed, in the thesis's units, with printed decimals.
THESIS = {
    "resolution": {"accelerometer": (0.02395, 5, "m/s^2"), "gyroscope": (0.4028, 4, "deg/s")},
    "accelerometer": {"theoretical": ([2.1653e-6, 2.1653e-6, 8.6612e-6], [10, 10, 10]),
                      "motors_off": ([3.3103e-6, 2.7038e-6, 1.0384e-5], [10, 10, 9]),
                      "motors_on": ([0.0212, 0.013, 0.0186], [4, 3, 4]), "unit": "(m/s^2)^2/Hz",
                      "table": "3.11"},
    "gyroscope": {"theoretical": ([3.2e-3, 3.2e-3, 1.25e-3], [4, 4, 5]),
                  "motors_off": ([3.1921e-4, 6.6720e-4, 5.5948e-4], [8, 8, 8]),
                  "motors_on": ([0.2024, 0.0799, 0.1009], [4, 4, 4]), "unit": "(deg/s)^2/Hz", "table": "3.12"},
    "magnetometer": {"motors_off": ([0.0023], [4]), "motors_on": ([0.0500], [4]), "unit": "deg^2/Hz",
                     "table": "3.13"},
    "barometer": {"theoretical": ([0.5], [1]), "motors_off": ([0.1663], [4]), "motors_on": ([0.4269], [4]),
                  "unit": "Pa^2/Hz", "table": "3.14"},
    "barometer_altitude": {"theoretical": ([0.0032], [4]), "motors_off": ([0.0012], [4]),
                           "motors_on": ([0.0030], [4]), "unit": "m^2/Hz", "table": "3.15"},
}

def adc_resolution(reference_voltage: float, bits: int, sensitivity):
    """Resolution of an analog sensor read by an ADC (eqs. 3.9-3.11): ``Vref / (2**bits * S)``.

    ``sensitivity`` in V per SI unit gives the resolution in that SI unit (m/s^2 or rad/s).

    Parameters
    ----------
    reference_voltage : float
        ADC reference voltage Vref [V].
    bits : int
        ADC resolution in bits.
    sensitivity : float or array_like
        Sensor sensitivity S, in V per SI unit (V/(m/s^2), V/(rad/s)).

    Returns
    -------
    numpy.ndarray or float
        The resolution, in the SI unit of ``sensitivity``.
    """
    import numpy as np

    return reference_voltage / (2 ** bits * np.asarray(sensitivity, dtype=float))


# ------------------------------------------------------------------------------------ datasheet stage

def _theory(ds: dict, rate: float) -> dict:
    """Resolutions and theoretical powers (SI) from a parsed datasheet at rate ``rate`` (Hz)."""
    import numpy as np

    out: dict = {"rate_hz": rate}
    adc = ds.get("adc")
    acc, gyr, baro, mag = (ds.get(k) for k in ("accelerometer", "gyroscope", "barometer", "magnetometer"))
    if adc and acc:
        out["accelerometer_resolution"] = adc_resolution(adc["reference_voltage"], adc["bits"], acc["sensitivity"])
    if adc and gyr:
        out["gyroscope_resolution"] = adc_resolution(adc["reference_voltage"], adc["bits"], gyr["sensitivity"])
    if acc and acc.get("noise_density") is not None:
        # thesis Table 3.11: the datasheet density squared is the power (no rate involved)
        out["accelerometer_power"] = np.asarray(acc["noise_density"]) ** 2
    if gyr and gyr.get("noise_rms") is not None:
        sigma = np.asarray(gyr["noise_rms"]) / np.asarray(gyr["sensitivity"])
        out["gyroscope_sigma"] = sigma
        out["gyroscope_power"] = white_power(sigma, rate)
    if baro:
        if baro.get("noise") is not None:
            out["barometer_power"] = float(white_power(baro["noise"], rate))
        if baro.get("noise_altitude") is not None:
            out["barometer_altitude_power"] = float(white_power(baro["noise_altitude"], rate))
    if mag:
        out["magnetometer_resolution"] = mag.get("resolution")
        out["magnetometer_lsb"] = (1.0 / mag["counts_per_T"]) if mag.get("counts_per_T") else None
    return out


def identify_datasheet(inp: StageInput) -> StageResult:
    """Stage ``sensors`` (thesis 3.3.1): resolutions (eqs. 3.9-3.11) and theoretical powers (Tables 3.11-3.15).

    Reads ``bench.yaml`` ``sensors.datasheet``; ``settings.sensors.theoretical_rate`` (default
    ``sensors.sample_rate``, 50 Hz) is the f of ``Pow = sigma^2/f`` for the rms noises
    (gyroscopes, barometer).  The accelerometer's datasheet density is squared directly (thesis).
    Checks against the thesis only when bench.yaml's top-level ``compare_thesis`` is true.

    Parameters
    ----------
    inp : StageInput
        Reads ``inp.bench`` (``sensors.datasheet``, ``sensors.sample_rate``); ``settings`` = bench.yaml
        ``settings.sensors``.

    Returns
    -------
    StageResult
        Resolutions and theoretical powers in ``params["sensors"]`` and ``results["theoretical_si"]``
        (SI), with the thesis checks; skipped without ``sensors.datasheet``.
    """
    res = StageResult()
    sens = inp.bench.get("sensors") or {}
    if not isinstance(sens.get("datasheet"), dict):
        res.skipped = "no sensors.datasheet in bench.yaml"
        return res
    ds = parse_datasheet(sens["datasheet"])
    st = inp.settings or {}
    if "theoretical_rate" in st:
        rate = bench_value({"settings": {"sensors": st}}, "settings.sensors.theoretical_rate", "Hz")
    else:
        rate = bench_value(inp.bench, "sensors.sample_rate", "Hz", default=50.0)
    if not isinstance(rate, float) or rate <= 0:
        raise InputError("must be a positive rate in Hz", file="bench.yaml", column="settings.sensors.theoretical_rate")
    thesis = compare_thesis(inp)
    th = _theory(ds, rate)
    src = "datasheet in bench.yaml sensors.datasheet"
    conv = f"Pow = sigma^2/f with f = {rate:g} Hz (thesis eq. 3.12 as applied in Tables 3.12-3.15)"
    p: dict = {}
    res.results["theoretical_rate_hz"] = rate
    res.results["datasheet_si"] = _jsonable(ds)
    if "accelerometer_resolution" in th:
        _accelerometer_resolution(res, p, th, ds, src, thesis)
    if "gyroscope_resolution" in th:
        _gyroscope_resolution(res, p, th, src, thesis)
    if "accelerometer_power" in th:
        _accelerometer_power(res, p, th, src, thesis)
    if "gyroscope_power" in th:
        _gyroscope_power(res, p, th, src, conv, thesis)
    if "barometer_power" in th:
        _barometer_power(res, p, th, src, conv, thesis)
    if "barometer_altitude_power" in th:
        _barometer_altitude_power(inp, res, p, th, ds, src, conv, thesis)
    if "magnetometer_lsb" in th or "magnetometer_resolution" in th:
        _magnetometer(res, p, th, src, thesis)
    if "barometer" in ds and ds["barometer"].get("resolution") is not None:
        p.setdefault("barometer", {})["resolution"] = quantity(ds["barometer"]["resolution"], "Pa", stage="sensors",
                                                               source=src, note="datasheet (Table 3.10, 0.01 hPa)")
    res.results["theoretical_si"] = _jsonable(th)
    res.params = {"sensors": p}
    return res


def _accelerometer_resolution(res: StageResult, p: dict, th: dict, ds: dict, src: str, thesis: bool) -> None:
    """Eq. 3.9: the accelerometer's resolution [m/s^2] into ``p``; with ``thesis`` its checks (also of
    the equation's printed operands)."""
    import numpy as np

    v = th["accelerometer_resolution"]
    res.results["accelerometer_resolution_m_s2"] = v.tolist()
    p.setdefault("accelerometer", {})["resolution"] = quantity(
        round(float(v[0]), 8) if np.allclose(v, v[0]) else [round(float(a), 8) for a in v], "m/s^2",
        stage="sensors", source=src, note="eq. 3.9: Vref*g/(2^bits*S)")
    acc = ds["accelerometer"]
    ratio = f" (sensitivity {acc['sensitivity'][0] * acc['g']:.3f} V/g at the {acc['supply']:g} V supply)" \
        if acc.get("supply") else ""
    if thesis:
        res.checks.append(compare(f"eq. 3.9 accelerometer resolution{ratio}", float(v[0]),
                                  THESIS["resolution"]["accelerometer"][0], "m/s^2", digits=5,
                                  reason_if_differs="datasheet values in bench.yaml differ from the thesis's"))
    printed = float(adc_resolution(ds["adc"]["reference_voltage"], ds["adc"]["bits"],
                                   acc["sensitivity_datasheet"][0]))
    if abs(printed - v[0]) > 1e-9:
        res.results["accelerometer_resolution_eq39_as_printed_m_s2"] = printed
        if thesis:
            res.checks.append(Check(
                "eq. 3.9 as printed: 3.3 V * 9.81 / (4096 * 0.3 V/g)", ours=printed,
                thesis=THESIS["resolution"]["accelerometer"][0], unit="m/s^2", status="differs",
                reason=f"the printed operands give {printed:.5f} m/s^2, not the printed result 0.02395; 0.02395 is "
                       f"3.0 V*9.81/(4096*0.3 V/g), i.e. the XL335B's 0.3 V/g specified at 3 V scaled "
                       f"ratiometrically to the 3.3 V supply (0.33 V/g) - used here (bench.yaml "
                       f"sensors.datasheet.accelerometer.supply)"))


def _gyroscope_resolution(res: StageResult, p: dict, th: dict, src: str, thesis: bool) -> None:
    """Eqs. 3.10-3.11: the gyroscopes' resolution [rad/s] into ``p``; with ``thesis`` one check per axis."""
    import numpy as np

    v = th["gyroscope_resolution"]
    res.results["gyroscope_resolution_rad_s"] = v.tolist()
    p.setdefault("gyroscope", {})["resolution"] = quantity(
        round(float(v[0]), 9) if np.allclose(v, v[0]) else [round(float(a), 9) for a in v], "rad/s",
        stage="sensors", source=src, note=f"eqs. 3.10-3.11: Vref/(2^bits*S) = {v[0] / DEG:.4f} deg/s")
    if thesis:
        for ax, vv, eq in zip(AXES, v, ("3.10", "3.10", "3.11")):
            res.checks.append(compare(f"eq. {eq} gyroscope {ax} resolution", vv / DEG, THESIS["resolution"]["gyroscope"][0],
                                      "deg/s", digits=4, reason_if_differs="datasheet values in bench.yaml differ"))


def _accelerometer_power(res: StageResult, p: dict, th: dict, src: str, thesis: bool) -> None:
    """Table 3.11 theoretical: the accelerometer's power [(m/s^2)^2/Hz] and density into ``p``; checks."""
    v = th["accelerometer_power"]
    p.setdefault("accelerometer", {}).setdefault("spectral_power", {})["theoretical"] = {
        ax: quantity(float(f"{vv:.8g}"), "(m/s^2)^2/Hz", stage="sensors", source=src,
                     note="datasheet noise density squared (thesis Table 3.11); no rate involved")
        for ax, vv in zip(AXES, v)}
    p["accelerometer"]["noise_density"] = {"theoretical": {
        ax: quantity(float(f"{math.sqrt(vv):.8g}"), "m/s^2/sqrt(Hz)", stage="sensors", source=src)
        for ax, vv in zip(AXES, v)}}
    if thesis:
        t, d = THESIS["accelerometer"]["theoretical"]
        for ax, vv, tt, dd in zip(AXES, v, t, d):
            res.checks.append(compare(f"Table 3.11 accelerometer {ax} theoretical", vv, tt, "(m/s^2)^2/Hz", digits=dd))


def _gyroscope_power(res: StageResult, p: dict, th: dict, src: str, conv: str, thesis: bool) -> None:
    """Table 3.12 theoretical: the gyroscopes' power [(rad/s)^2/Hz] and density into ``p``; checks."""
    v = th["gyroscope_power"]
    p.setdefault("gyroscope", {}).setdefault("spectral_power", {})["theoretical"] = {
        ax: quantity(float(f"{vv:.8g}"), "(rad/s)^2/Hz", stage="sensors", source=src,
                     note=f"(noise_rms/sensitivity)^2/f, {conv}") for ax, vv in zip(AXES, v)}
    p["gyroscope"]["noise_density"] = {"theoretical": {
        ax: quantity(float(f"{math.sqrt(vv):.8g}"), "rad/s/sqrt(Hz)", stage="sensors", source=src)
        for ax, vv in zip(AXES, v)}}
    if thesis:
        t, d = THESIS["gyroscope"]["theoretical"]
        for ax, vv, tt, dd in zip(AXES, v, t, d):
            res.checks.append(compare(f"Table 3.12 gyroscope {ax} theoretical", vv / DEG ** 2, tt, "(deg/s)^2/Hz",
                                      digits=dd))


def _barometer_power(res: StageResult, p: dict, th: dict, src: str, conv: str, thesis: bool) -> None:
    """Table 3.14 theoretical: the barometer's pressure power [Pa^2/Hz] into ``p``; its check."""
    v = th["barometer_power"]
    p.setdefault("barometer", {}).setdefault("spectral_power", {})["theoretical"] = quantity(
        float(f"{v:.8g}"), "Pa^2/Hz", stage="sensors", source=src, note=f"noise^2/f, {conv}")
    if thesis:
        res.checks.append(compare("Table 3.14 barometer theoretical", v, THESIS["barometer"]["theoretical"][0][0],
                                  "Pa^2/Hz", digits=1))


def _barometer_altitude_power(inp: StageInput, res: StageResult, p: dict, th: dict, ds: dict, src: str, conv: str,
                              thesis: bool) -> None:
    """Table 3.15 theoretical: the barometer's altitude power [m^2/Hz] into ``p``; with ``thesis`` its
    check and the datasheet's pressure noise through eq. 2.105 vs its altitude noise."""
    v = th["barometer_altitude_power"]
    p.setdefault("barometer", {})["altitude_spectral_power"] = {"theoretical": quantity(
        float(f"{v:.8g}"), "m^2/Hz", stage="sensors", source=src, note=f"altitude noise^2/f, {conv}")}
    if not thesis:
        return
    res.checks.append(compare("Table 3.15 barometer altitude theoretical", v,
                              THESIS["barometer_altitude"]["theoretical"][0][0], "m^2/Hz", digits=4))
    b = ds["barometer"]
    if b.get("noise") is not None:
        p0 = bench_value(inp.bench, "conditions.sea_level_pressure", "Pa", default=101325.0)
        k = altitude_sensitivity(p0, p0)
        res.checks.append(Check("Table 3.10: 0.05 hPa noise through eq. 2.105 vs the printed 0.4 m",
                                ours=b["noise"] * k, thesis=b["noise_altitude"], unit="m", status="info",
                                reason=f"|dZ/dp| = {k:.5f} m/Pa at {p0:g} Pa; the datasheet rounds to 0.4 m"))


def _magnetometer(res: StageResult, p: dict, th: dict, src: str, thesis: bool) -> None:
    """The magnetometer's resolution [T] into ``p``; with ``thesis`` the note that Table 3.13 has no
    theoretical heading power."""
    m = p.setdefault("magnetometer", {})
    if th.get("magnetometer_resolution") is not None:
        m["resolution"] = quantity(th["magnetometer_resolution"], "T", stage="sensors", source=src,
                                   note="datasheet resolution (Table 3.9, 7 milli-gauss)")
    if thesis:
        res.checks.append(Check("Table 3.13 magnetometer theoretical heading power", ours=None, thesis=None,
                                unit="deg^2/Hz", status="info",
                                reason="the datasheet gives a 70 dB signal-to-noise ratio, not a heading noise; "
                                       "no theoretical heading power (thesis '-')"))
