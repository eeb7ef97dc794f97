"""Units of log headers, bench.yaml values and datasheets: parsing ``name [unit]`` / ``name (unit)``,
conversion to SI (one table, :func:`to_si`), column names.

Processed tables keep the SI unit in the column name: ``speed motor 1 [rpm]`` becomes
``speed_motor_1_rad_s`` with values multiplied by 2*pi/60.  PWM stays in microseconds (``_us``).
Datasheet units relative to the gravity (``V/g``, ``ug/sqrt(Hz)``) scale with the ``gravity``
given to :func:`to_si` (the datasheet's own g), else with the standard gravity.

:data:`_UNITS` below is the program's one unit table: the spellings bench logs and datasheets print,
with the factor the program has always used (kept bit-identical).  Any other spelling is handed to
the `pint <https://pint.readthedocs.io>`_ unit library (``in``, ``ft``, ``ozf``, ``mN``, ``degF``,
``inHg``, ``psi``, ``Wh``, ``kWh``, ``mph`` ...) and mapped to the same SI tokens by its dimension.
``g`` alone is gram-force in log headers (``thrust [g]``) and gram where a mass is expected
(``to_si(unit, want="kg")``, as :func:`aliv3_ident.ingest.bench_values.bench_value` asks for a mass).
"""

from __future__ import annotations

import math
import re
import unicodedata

G0 = 9.80665  # standard gravity used for gram-force / kilogram-force, m/s^2
RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
DEG = math.pi / 180.0

# unit as written (normalised: lower-case except where case matters) -> (SI token, factor, offset)
_UNITS: dict[str, tuple[str, float, float]] = {
    "s": ("s", 1.0, 0.0), "sec": ("s", 1.0, 0.0), "ms": ("s", 1e-3, 0.0),
    "min": ("s", 60.0, 0.0), "h": ("s", 3600.0, 0.0),
    "us": ("us", 1.0, 0.0), "µs": ("us", 1.0, 0.0), "μs": ("us", 1.0, 0.0),
    "rpm": ("rad_s", RPM, 0.0), "rad/s": ("rad_s", 1.0, 0.0),
    "deg/s": ("rad_s", DEG, 0.0), "°/s": ("rad_s", DEG, 0.0),
    "rpm/v": ("rad_s_V", RPM, 0.0), "rad/s/v": ("rad_s_V", 1.0, 0.0), "rad/(s*v)": ("rad_s_V", 1.0, 0.0),
    # motor-line slope and the slope/intercept covariance of params.yaml (PWM stays in us)
    "rpm/(v*us)": ("rad_s_V_us", RPM, 0.0), "rad/s/(v*us)": ("rad_s_V_us", 1.0, 0.0),
    "(rpm/v)^2/us": ("rad2_s2_V2_us", RPM ** 2, 0.0), "(rad/s/v)^2/us": ("rad2_s2_V2_us", 1.0, 0.0),
    "v": ("V", 1.0, 0.0), "mv": ("V", 1e-3, 0.0),
    "a": ("A", 1.0, 0.0), "ma": ("A", 1e-3, 0.0),
    "w": ("W", 1.0, 0.0),
    "n": ("N", 1.0, 0.0), "g": ("N", G0 * 1e-3, 0.0), "gr": ("N", G0 * 1e-3, 0.0),
    "gf": ("N", G0 * 1e-3, 0.0), "kgf": ("N", G0, 0.0), "lbf": ("N", 4.4482216152605, 0.0),
    "n*m": ("N_m", 1.0, 0.0), "n·m": ("N_m", 1.0, 0.0), "nm": ("N_m", 1.0, 0.0), "n.m": ("N_m", 1.0, 0.0),
    "deg": ("rad", DEG, 0.0), "°": ("rad", DEG, 0.0), "rad": ("rad", 1.0, 0.0),
    "pa": ("Pa", 1.0, 0.0), "hpa": ("Pa", 100.0, 0.0), "kpa": ("Pa", 1000.0, 0.0), "mbar": ("Pa", 100.0, 0.0),
    "bar": ("Pa", 1e5, 0.0), "inhg": ("Pa", 3386.389, 0.0), "mmhg": ("Pa", 133.322387415, 0.0),
    "m": ("m", 1.0, 0.0), "cm": ("m", 1e-2, 0.0), "mm": ("m", 1e-3, 0.0),
    "in": ("m", 0.0254, 0.0), "inch": ("m", 0.0254, 0.0), "inches": ("m", 0.0254, 0.0), '"': ("m", 0.0254, 0.0),
    "ft": ("m", 0.3048, 0.0),
    "mn": ("N", 1e-3, 0.0), "kn": ("N", 1e3, 0.0), "ozf": ("N", 0.028349523125 * G0, 0.0),
    "1/min": ("rad_s", RPM, 0.0), "u/min": ("rad_s", RPM, 0.0), "rev/min": ("rad_s", RPM, 0.0),
    "r/min": ("rad_s", RPM, 0.0), "min^-1": ("rad_s", RPM, 0.0), "krpm": ("rad_s", 1e3 * RPM, 0.0),
    "rev/s": ("rad_s", 2.0 * math.pi, 0.0), "rps": ("rad_s", 2.0 * math.pi, 0.0),
    "j": ("J", 1.0, 0.0), "kj": ("J", 1e3, 0.0), "wh": ("J", 3600.0, 0.0), "kwh": ("J", 3.6e6, 0.0),
    "kw": ("W", 1e3, 0.0), "mw": ("W", 1e-3, 0.0),
    "degf": ("K", 5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0), "°f": ("K", 5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0),
    "m/s": ("m_s", 1.0, 0.0), "m/s^2": ("m_s2", 1.0, 0.0), "m/s2": ("m_s2", 1.0, 0.0), "m/s²": ("m_s2", 1.0, 0.0),
    "kg*m^2": ("kg_m2", 1.0, 0.0), "kg m^2": ("kg_m2", 1.0, 0.0), "kg×m^2": ("kg_m2", 1.0, 0.0),
    "kg*m2": ("kg_m2", 1.0, 0.0), "kg m2": ("kg_m2", 1.0, 0.0), "kg·m²": ("kg_m2", 1.0, 0.0), "kg·m^2": ("kg_m2", 1.0, 0.0),
    "1/s": ("1_s", 1.0, 0.0), "s^-1": ("1_s", 1.0, 0.0), "hz": ("Hz", 1.0, 0.0),
    "k": ("K", 1.0, 0.0), "°c": ("K", 1.0, 273.15), "ºc": ("K", 1.0, 273.15), "degc": ("K", 1.0, 273.15), "c": ("C", 1.0, 0.0), "a*s": ("C", 1.0, 0.0),
    "gauss": ("T", 1e-4, 0.0), "mgauss": ("T", 1e-7, 0.0), "ut": ("T", 1e-6, 0.0),
    "counts": ("counts", 1.0, 0.0), "count": ("counts", 1.0, 0.0), "lsb": ("counts", 1.0, 0.0),
    "-": ("1", 1.0, 0.0), "1": ("1", 1.0, 0.0), "%": ("1", 0.01, 0.0),
    "kg": ("kg", 1.0, 0.0), "gram": ("kg", 1e-3, 0.0), "grams": ("kg", 1e-3, 0.0), "mg": ("kg", 1e-6, 0.0),
    "lb": ("kg", 0.45359237, 0.0), "oz": ("kg", 0.028349523125, 0.0),
    "kg/m^3": ("kg_m3", 1.0, 0.0), "kg/m3": ("kg_m3", 1.0, 0.0),
    "mah": ("C", 3.6, 0.0), "ah": ("C", 3600.0, 0.0),
    # sensor datasheets (bench.yaml sensors.datasheet)
    "t": ("T", 1.0, 0.0), "milli-gauss": ("T", 1e-7, 0.0),
    "counts/gauss": ("counts_per_T", 1e4, 0.0), "lsb/gauss": ("counts_per_T", 1e4, 0.0),
    "v/(deg/s)": ("V_per_rad_s", 1.0 / DEG, 0.0), "mv/(deg/s)": ("V_per_rad_s", 1e-3 / DEG, 0.0),
    "v/(°/s)": ("V_per_rad_s", 1.0 / DEG, 0.0), "mv/(°/s)": ("V_per_rad_s", 1e-3 / DEG, 0.0),
    "v/(rad/s)": ("V_per_rad_s", 1.0, 0.0), "mv/(rad/s)": ("V_per_rad_s", 1e-3, 0.0),
    "(deg/s)/s": ("rad_s2", DEG, 0.0), "(°/s)/s": ("rad_s2", DEG, 0.0), "rad/s^2": ("rad_s2", 1.0, 0.0),
    "m/s^2/sqrt(hz)": ("m_s2_per_sqrtHz", 1.0, 0.0),
    "db": ("dB", 1.0, 0.0), "bits": ("1", 1.0, 0.0),
    # relative to the gravity: the factor is multiplied (+1) or divided (-1) by g, see _PER_GRAVITY
    "v/g": ("V_per_m_s2", 1.0, 0.0), "mv/g": ("V_per_m_s2", 1e-3, 0.0),
    "g/sqrt(hz)": ("m_s2_per_sqrtHz", 1.0, 0.0), "mg/sqrt(hz)": ("m_s2_per_sqrtHz", 1e-3, 0.0),
    "ug/sqrt(hz)": ("m_s2_per_sqrtHz", 1e-6, 0.0), "µg/sqrt(hz)": ("m_s2_per_sqrtHz", 1e-6, 0.0),
}
# units of _UNITS whose factor scales with the gravity g: exponent of g
_PER_GRAVITY = {"v/g": -1, "mv/g": -1, "g/sqrt(hz)": 1, "mg/sqrt(hz)": 1, "ug/sqrt(hz)": 1, "µg/sqrt(hz)": 1}

#: SI unit symbols (case as written) a compound spelling of params.yaml is made of; ``us`` is the
#: program's one non-SI unit (PWM), kept as is everywhere
_SI_SYMBOLS = frozenset({"m", "s", "kg", "N", "Pa", "rad", "Hz", "V", "A", "T", "C", "K", "W", "J", "us", "sqrt"})
_SI_SPELL = re.compile(r"^[A-Za-z0-9*/^(). -]+$")


def is_si_spelling(unit: str) -> bool:
    """True when ``unit`` is written in SI symbols only (``N*s^2/rad^2``, ``(m/s^2)^2/Hz``): its factor
    to SI is 1, so no conversion (and no unit library) is needed.

    Parameters
    ----------
    unit : str
        A unit as written (case-sensitive: ``T`` is the tesla, ``t`` is not SI here).
    """
    u = str(unit).strip()
    return bool(u) and bool(_SI_SPELL.match(u)) and set(re.findall(r"[A-Za-z]+", u)) <= _SI_SYMBOLS


_HEADER = re.compile(r"^\s*(?P<name>.*?)\s*(?:\[(?P<u1>[^\]]*)\]|\((?P<u2>[^)]*)\))\s*$")


def split_header(header: str) -> tuple[str, str | None]:
    """Split ``'speed motor 1 [rpm]'`` into ``('speed motor 1', 'rpm')``; no unit gives ``None``.

    Parameters
    ----------
    header : str
        A column header as written in the file.
    """
    m = _HEADER.match(header)
    if not m:
        return header.strip(), None
    unit = m.group("u1") if m.group("u1") is not None else m.group("u2")
    return m.group("name").strip(), unit.strip()


def slug(name: str) -> str:
    """Lower-case identifier made of ``[a-z0-9_]`` from a free-text column name.

    Parameters
    ----------
    name : str
        The column name (without unit).
    """
    name = unicodedata.normalize("NFKD", name)
    name = name.replace("/", " per ").replace("µ", "u").replace("μ", "u")
    s = re.sub(r"[^0-9a-zA-Z]+", "_", name).strip("_").lower()
    return s or "col"


def to_si(unit: str, name: str = "", *, gravity: float | None = None, want: str | None = None
          ) -> tuple[str, float, float]:
    """Return ``(si_token, factor, offset)`` so that ``si = raw * factor + offset``.

    ``g`` is grams(-force), except for acceleration columns (name starting with acc / vib) and when
    ``gravity`` (m/s^2) is given (datasheet values): then it is that gravity (default the standard
    gravity), as in the gravity-relative units ``V/g``, ``ug/sqrt(Hz)``; and where a mass is
    expected (``want="kg"``) it is the gram (``t`` the tonne).  A spelling the table does not hold
    is parsed by pint (:func:`_pint_si`).  Raises ``KeyError`` for an unknown unit.

    Parameters
    ----------
    unit : str
        The unit as written (``rpm``, ``gf``, ``°C``, ...).
    name : str
        The column name (``acc...`` / ``vib...`` makes ``g`` an acceleration).
    gravity : float, optional
        Gravity for gravity-relative units [m/s^2].
    want : str, optional
        The expected SI token (``"kg"``: ``g`` is the gram).
    """
    key = unit.strip().lower().replace("²", "^2").replace("³", "^3").replace("√", "sqrt").replace("μ", "µ")
    g = G0 if gravity is None else gravity
    if want == "kg" and key in ("g", "gr", "t"):
        return ("kg", 1e-3 if key != "t" else 1e3, 0.0)
    if key == "g" and (gravity is not None or re.match(r"\s*(acc|vib)", name.lower())):
        return ("m_s2", g, 0.0)
    for k in (key, key.replace(" ", "")):
        if k in _UNITS:
            token, factor, offset = _UNITS[k]
            if k in _PER_GRAVITY:
                factor = factor * g if _PER_GRAVITY[k] > 0 else factor / g
            return token, factor, offset
    got = _pint_si(unit.strip())
    if got is None:
        raise KeyError(unit)
    return got


# SI token of the table above -> a pint spelling of its dimension (matched by dimensionality)
_PINT_TOKENS = {
    "m": "m", "kg": "kg", "s": "s", "A": "A", "K": "K", "N": "N", "N_m": "N*m", "Pa": "Pa", "W": "W",
    "V": "V", "C": "C", "kg_m3": "kg/m**3", "m_s": "m/s", "m_s2": "m/s**2", "kg_m2": "kg*m**2",
    "1_s": "1/s", "T": "T", "1": "dimensionless",
}
#: pint units (before any SI prefix) accepted in a spelling the table does not hold: the units bench
#: logs, datasheets and propeller makers print.  Anything else ("stone", "furlong", "parsec") is refused
#: as a typo rather than converted.
_PINT_ALLOWED = {
    "meter", "inch", "foot", "gram", "pound", "ounce", "second", "minute", "hour", "ampere", "volt", "watt",
    "newton", "force_pound", "force_ounce", "force_gram", "force_kilogram", "gram_force", "kilogram_force",
    "pound_force", "ounce_force", "pascal", "bar", "psi", "inch_Hg", "millimeter_Hg", "torr", "atmosphere",
    "kelvin", "degree_Celsius", "degree_Fahrenheit", "joule", "watt_hour", "coulomb", "ampere_hour", "hertz",
    "revolution", "revolutions_per_minute", "revolutions_per_second", "radian", "degree", "tesla", "gauss",
    "mile_per_hour", "knot", "kilometer_per_hour", "percent", "standard_gravity", "liter",
    "pound_force_per_square_inch", "standard_atmosphere", "technical_atmosphere",
}
_PINT = None


def _registry():
    """The pint registry (created on first use: it takes a fraction of a second)."""
    global _PINT
    if _PINT is None:
        import pint

        _PINT = pint.UnitRegistry(autoconvert_offset_to_baseunit=True)
    return _PINT


def _pint_si(unit: str) -> tuple[str, float, float] | None:
    """``(token, factor, offset)`` of a unit spelling pint understands, else None."""
    if not unit or len(unit) > 60 or not re.match(r"^[\w°µ/*^.·() \-]+$", unit):
        return None
    try:
        ureg = _registry()
        u = ureg.parse_units(unit.replace("·", "*").replace("^", "**"))
    except Exception:   # noqa: BLE001 - pint raises many kinds of errors for a non-unit
        return None
    for name in u._units:      # noqa: SLF001 - pint keeps the unit names of a parsed spelling here
        parsed = ureg.parse_unit_name(name)
        if not parsed or not any(p[1] in _PINT_ALLOWED for p in parsed):
            return None
    dim = u.dimensionality
    base = (1.0 * u).to_base_units().units
    if "radian" in str(base):
        token = next((t for t, ref in (("rad", "rad"), ("rad_s", "rad/s"), ("rad_s2", "rad/s**2"))
                      if base == ureg.parse_units(ref)), None)
    elif "hertz" in str(u) and dim == ureg.parse_units("Hz").dimensionality:
        token = "Hz"
    else:
        token = next((t for t, ref in _PINT_TOKENS.items() if dim == ureg.parse_units(ref).dimensionality), None)
    if token is None:
        return None
    try:
        q0 = ureg.Quantity(0.0, u).to_base_units().magnitude
        q1 = ureg.Quantity(1.0, u).to_base_units().magnitude
    except Exception:   # noqa: BLE001
        return None
    offset = float(q0)
    factor = float(q1) if offset == 0.0 else float(q1) - offset
    return token, factor, offset


def column_name(name: str, si_token: str | None) -> str:
    """SI column name: ``slug(name) + '_' + token`` (just the slug for text columns).

    Parameters
    ----------
    name : str
        The column name (without unit).
    si_token : str or None
        The SI token from :func:`to_si` (None for text columns).
    """
    s = slug(name)
    return s if si_token is None else f"{s}_{si_token}"


#: how params.yaml spells each SI token of the table above
SI_SPELLING = {"s": "s", "us": "us", "rad_s": "rad/s", "rad_s_V": "rad/s/V", "rad_s_V_us": "rad/s/(V*us)",
               "rad2_s2_V2_us": "(rad/s/V)^2/us", "V": "V", "A": "A", "W": "W", "N": "N", "N_m": "N*m",
               "rad": "rad", "Pa": "Pa", "m": "m", "m_s": "m/s", "m_s2": "m/s^2", "kg_m2": "kg*m^2",
               "1_s": "1/s", "Hz": "Hz", "K": "K", "C": "C", "T": "T", "counts": "counts", "1": "1",
               "kg": "kg", "kg_m3": "kg/m^3", "J": "J", "rad_s2": "rad/s^2"}


def known_units(si_token: str | None = None) -> list[str]:
    """The unit spellings :func:`to_si` understands (only those converting to ``si_token`` if given).

    Parameters
    ----------
    si_token : str, optional
        Keep only the spellings converting to this SI token.
    """
    if si_token is None:
        return sorted(_UNITS)
    return sorted({k for k, v in _UNITS.items() if v[0] == si_token} | ({"g"} if si_token == "m_s2" else set()))
