"""Tests for hydroqft.units."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.units import (
    BAR,
    G0,
    GPM,
    KPA,
    L_PER_MIN,
    MM,
    MM2,
    MPA,
    PSI,
    UnitError,
    format_quantity,
    parse_quantity,
)


def test_constants() -> None:
    assert PSI == 6894.757293168361
    assert BAR == 1e5
    assert MPA == 1e6
    assert KPA == 1e3
    assert L_PER_MIN == pytest.approx(1.0e-3 / 60.0, rel=1e-15)
    assert GPM == pytest.approx(6.30901964e-5, rel=1e-9)
    assert MM == 1e-3
    assert MM2 == 1e-6
    assert G0 == 9.80665


@pytest.mark.parametrize(
    ("text", "unit", "expected"),
    [
        ("1000 psi", "Pa", 6894757.293168361),
        ("1500psi", "Pa", 1500 * 6894.757293168361),
        ("1500 psi", "Pa", 1500 * 6894.757293168361),
        ("10.3 MPa", "Pa", 10.3e6),
        ("100 bar", "Pa", 1e7),
        ("250 kPa", "Pa", 2.5e5),
        ("1e9 Pa", "Pa", 1e9),
        ("3 ksi", "Pa", 3000 * 6894.757293168361),
        ("19 L/min", "m^3/s", 19e-3 / 60),
        ("5 gpm", "m^3/s", 5 * 3.785411784e-3 / 60),
        ("35 kN/m", "N/m", 35000.0),
        ("35kN/m", "N/m", 35000.0),
        ("400 N/(m/s)", "N*s/m", 400.0),
        ("400 N*s/m", "N*s/m", 400.0),
        ("400 N.s/m", "N*s/m", 400.0),
        ("400 N s/m", "N*s/m", 400.0),
        ("30 ms", "s", 0.03),
        ("2 min", "s", 120.0),
        ("1.14e-3 m^2", "m^2", 1.14e-3),
        ("1140 mm^2", "m^2", 1.14e-3),
        ("1140 mm**2", "m^2", 1.14e-3),
        ("630mm2", "m^2", 6.3e-4),
        ("630 mm²", "m^2", 6.3e-4),
        ("0.05 V", "V", 0.05),
        ("50 mV", "V", 0.05),
        ("12 mm", "m", 0.012),
        ("2 in", "m", 0.0508),
        ("200 Hz", "Hz", 200.0),
        ("200 Hz", "rad/s", 200.0),  # same dimension (1/s); no 2*pi is implied
        ("60 rpm", "rad/s", 2 * math.pi),
        ("9.81 m/s^2", "m/s^2", 9.81),
        ("1 lbf", "N", 4.4482216152605),
        ("850 kg/m^3", "kg/m^3", 850.0),
        ("0.85 g/cm^3", "kg/m^3", 850.0),
        ("60 s/m", "s/m", 60.0),
        ("10 kg", "kg", 10.0),
        ("500 g", "kg", 0.5),
        ("1000 N", "N", 1000.0),
        ("5 kN", "N", 5000.0),
        ("2 mm/V", "m/V", 2e-3),
        ("0.5 L", "m^3", 5e-4),
        ("250 mL", "m^3", 2.5e-4),
        ("1e-12 m^3/(s*Pa)", "m^3/(s*Pa)", 1e-12),
        ("6e-8 L/(min*bar)", "m^3/(s*Pa)", 6e-11 / 60 / 1e5),
        ("20 us", "s", 2e-5),
        ("20 µs", "s", 2e-5),
        ("3 1/s", "Hz", 3.0),
        ("4 m^-1", "1/m", 4.0),
        ("0.5 rad", "1", 0.5),
        ("  -7.5e+2   mm  ", "m", -0.75),
        (".5 m", "m", 0.5),
    ],
)
def test_parse_with_expected_unit(text: str, unit: str, expected: float) -> None:
    assert parse_quantity(text, unit) == pytest.approx(expected, rel=1e-12)


def test_psi_exact() -> None:
    value = parse_quantity("1000 psi", "Pa")
    assert abs(value - 6894757.293168361) <= 1e-9 * 6894757.293168361


def test_flow_value() -> None:
    assert parse_quantity("19 L/min", "m^3/s") == pytest.approx(3.1666e-4, rel=1e-4)
    assert parse_quantity("19 L/min") == pytest.approx(3.16666666e-4, rel=1e-8)


def test_without_expected_unit_returns_si() -> None:
    assert parse_quantity("35 kN/m") == 35000.0
    assert parse_quantity("100 bar") == 1e7
    assert parse_quantity("30 ms") == pytest.approx(0.03)


@pytest.mark.parametrize(
    "value", [1500, 1500.0, np.float64(1500.0), np.int64(1500), "1500", " 1500 "]
)
def test_bare_numbers_are_returned_as_is(value: object) -> None:
    result = parse_quantity(value, "Pa")  # type: ignore[arg-type]
    assert result == 1500.0
    assert type(result) is float


def test_result_expressed_in_non_si_expected_unit() -> None:
    assert parse_quantity("1 MPa", "kPa") == pytest.approx(1000.0)
    assert parse_quantity("1000", "kPa") == 1000.0


def test_incompatible_unit_message() -> None:
    with pytest.raises(UnitError) as info:
        parse_quantity("1500 kg", "Pa")
    message = str(info.value)
    assert message.startswith("cannot read '1500 kg' as Pa (pressure):")
    assert "'1500 psi'" in message and "'10 MPa'" in message and "a number in Pa" in message
    assert "mass" in message
    assert "\n" not in message


@pytest.mark.parametrize(
    ("text", "unit"),
    [
        ("35 kN", "N/m"),
        ("400 N/m", "N*s/m"),
        ("12 mm", "m^2"),
        ("200 Hz", "s"),
        ("5 gpm", "m^3"),
        ("0.05 V", "m/V"),
    ],
)
def test_incompatible_units_raise(text: str, unit: str) -> None:
    with pytest.raises(UnitError, match=f"as {unit.replace('*', '[*]').replace('^', '[*^]')}"):
        parse_quantity(text, unit)


def test_unit_error_is_value_error() -> None:
    assert issubclass(UnitError, ValueError)
    assert issubclass(UnitError, HydroqftError)
    with pytest.raises(ValueError):
        parse_quantity("1 parsec", "m")


@pytest.mark.parametrize(
    "text", ["nan psi", "NaN", "inf Pa", "-inf", "Infinity bar", float("nan"), float("inf")]
)
def test_non_finite_rejected(text: object) -> None:
    with pytest.raises(UnitError, match="not finite"):
        parse_quantity(text, "Pa")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "text",
    [
        "",
        "psi",
        "12 foo",
        "10 MPA",  # case-sensitive: not megapascal
        "2 %",
        "1 W/m*K",  # ambiguous after '/'
        "1 N/(m",
        "1 m^",
        "1 m^x",
        "1 /s",
        "1 m)",
        "1 kg 2 3",
        "1 $",
        "1,5 bar",
    ],
)
def test_malformed_rejected(text: str) -> None:
    with pytest.raises(UnitError, match="cannot read"):
        parse_quantity(text)


def test_unknown_unit_message_names_symbol_and_expected_unit() -> None:
    with pytest.raises(UnitError) as info:
        parse_quantity("12 foo", "m")
    message = str(info.value)
    assert "'foo'" in message and "as m (length)" in message and "'12 mm'" in message


def test_ambiguity_message_suggests_parentheses() -> None:
    with pytest.raises(UnitError, match="parentheses"):
        parse_quantity("1 m^3/s*Pa", "m^3/(s*Pa)")


def test_dimensionless_message() -> None:
    pattern = r"as 1 \(dimensionless\): 'm/s' is velocity; .*plain number"
    with pytest.raises(UnitError, match=pattern):
        parse_quantity("1 m/s", "1")


def test_unlisted_expected_unit_still_checked() -> None:
    assert parse_quantity("3 N*m", "J") == 3.0
    with pytest.raises(UnitError, match="as N\\*m\\^2: .*compatible"):
        parse_quantity("3 N", "N*m^2")


def test_invalid_expected_unit_is_a_programming_error() -> None:
    with pytest.raises(ValueError, match="invalid expected unit"):
        parse_quantity("3", "furlong")


@pytest.mark.parametrize("value", [None, True, [1.0], b"1 Pa"])
def test_wrong_type(value: object) -> None:
    with pytest.raises(TypeError):
        parse_quantity(value)  # type: ignore[arg-type]


def test_format_quantity() -> None:
    assert format_quantity(6894757.29, "Pa") == "6.895e+06 Pa"
    assert format_quantity(0.03, "s") == "0.03 s"
    assert format_quantity(0.5, "1") == "0.5"
    assert format_quantity(3.16666e-4, "m^3/s", precision=3) == "0.000317 m^3/s"


def test_round_trip_of_formatted_output() -> None:
    for value, unit in [(6894757.29, "Pa"), (3.1666e-4, "m^3/s"), (400.0, "N*s/m")]:
        text = format_quantity(value, unit, precision=12)
        assert parse_quantity(text, unit) == pytest.approx(value, rel=1e-11)
