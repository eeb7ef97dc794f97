"""The one unit table (aliv3_ident.core.units): table spellings bit-identical, pint for the rest."""
import math

import pytest

from aliv3_ident.core.units import G0, RPM, to_si
from aliv3_ident.ingest.bench_values import air_density, bench_value, parse_prop_size, propeller_radius
from aliv3_ident.core.errors import InputError


@pytest.mark.parametrize("unit, token, factor, offset", [
    ("rpm", "rad_s", 2 * math.pi / 60, 0.0), ("g", "N", G0 * 1e-3, 0.0), ("gf", "N", G0 * 1e-3, 0.0),
    ("kgf", "N", G0, 0.0), ("lbf", "N", 4.4482216152605, 0.0), ("degC", "K", 1.0, 273.15),
    ("kPa", "Pa", 1000.0, 0.0), ("hPa", "Pa", 100.0, 0.0), ("mbar", "Pa", 100.0, 0.0), ("mAh", "C", 3.6, 0.0),
    ("µs", "us", 1.0, 0.0), ("N·m", "N_m", 1.0, 0.0), ("mm", "m", 1e-3, 0.0),
])
def test_table_spellings_are_exact(unit, token, factor, offset):
    assert to_si(unit) == (token, factor, offset)


@pytest.mark.parametrize("unit, token, factor", [
    ("in", "m", 0.0254), ("ft", "m", 0.3048), ("ozf", "N", 0.028349523125 * G0), ("mN", "N", 1e-3),
    ("1/min", "rad_s", RPM), ("inHg", "Pa", 3386.389), ("Wh", "J", 3600.0), ("psi", "Pa", 6894.757293168),
    ("ozf*in", "N_m", 0.028349523125 * G0 * 0.0254), ("kgf*cm", "N_m", G0 * 0.01), ("km/h", "m_s", 1 / 3.6),
    ("kHz", "Hz", 1000.0),
])
def test_pint_converts_other_spellings(unit, token, factor):
    tok, fac, off = to_si(unit)
    assert tok == token and fac == pytest.approx(factor, rel=1e-9) and off == 0.0


def test_fahrenheit_and_gram_as_mass():
    tok, fac, off = to_si("degF")
    assert tok == "K" and 68 * fac + off == pytest.approx(293.15)
    assert to_si("g", want="kg") == ("kg", 1e-3, 0.0)
    assert bench_value({"m": {"value": 1903, "unit": "g"}}, "m", "kg") == pytest.approx(1.903)
    with pytest.raises(InputError, match="force"):
        bench_value({"m": {"value": 1903, "unit": "gf"}}, "m", "kg")


@pytest.mark.parametrize("bad", ["stone", "furlong", "oz*in", "blah", "((("])
def test_unknown_or_obscure_units_are_refused(bad):
    with pytest.raises(KeyError):
        to_si(bad)


def test_propeller_diameter_and_size():
    assert parse_prop_size("10x4.7") == pytest.approx((0.254, 4.7 * 0.0254))
    assert propeller_radius({"propeller": {"diameter": {"value": 10, "unit": "in"}}})[0] == pytest.approx(0.127)
    assert propeller_radius({"propeller": {"size": "10x4.7"}})[0] == pytest.approx(0.127)
    with pytest.raises(InputError, match="disagrees"):
        propeller_radius({"propeller": {"radius": 0.1, "size": "10x4.7"}})
    with pytest.raises(InputError, match="propeller size"):
        propeller_radius({"propeller": {"size": "ten by four"}})


def test_air_density_given_computed_or_isa():
    assert air_density({"conditions": {"air_density": 1.2}}) == (1.2, "bench.yaml conditions.air_density", False)
    rho, src, assumed = air_density({"conditions": {"temperature": {"value": 68, "unit": "degF"},
                                                    "pressure": {"value": 29.92, "unit": "inHg"}}})
    assert rho == pytest.approx(1.204, abs=2e-3) and not assumed
    assert air_density({}) [0] == 1.225 and air_density({})[2] is True
