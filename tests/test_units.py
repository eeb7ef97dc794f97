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


def test_si_spelling_is_recognised_without_conversion():
    """Compound spellings of SI symbols have factor 1 (no conversion); anything else is not SI here."""
    from aliv3_ident.core.units import is_si_spelling

    for u in ("N*s^2/rad^2", "(m/s^2)^2/Hz", "rad/s/sqrt(Hz)", "kg*m^2", "Pa^2/Hz", "rad/s/(V*us)", "T"):
        assert is_si_spelling(u), u
    for u in ("mm", "g", "rpm", "t", "in", "ms", "kHz", "degC", "", "lbf", "mN*m", "%"):
        assert not is_si_spelling(u), u


def test_params_tree_keeps_si_units_and_converts_others():
    """to_si_tree leaves an SI leaf untouched and still converts a non-SI one (mm -> m)."""
    from aliv3_ident.model.params import to_si_tree

    tree = {"propeller": {"K_T": {"value": 1.5e-7, "unit": "N*s^2/rad^2", "stderr": 1e-9},
                          "radius": {"value": 127.0, "unit": "mm", "stderr": 1.0}}}
    out = to_si_tree(tree)
    assert out["propeller"]["K_T"] == tree["propeller"]["K_T"]
    assert out["propeller"]["radius"]["unit"] == "m"
    assert abs(out["propeller"]["radius"]["value"] - 0.127) < 1e-15
    assert abs(out["propeller"]["radius"]["stderr"] - 0.001) < 1e-15
