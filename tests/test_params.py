"""Tests for hydroqft.params: the thesis rig's values, unit-aware overrides, validation
with messages that name the offending parameter, and TOML files."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from hydroqft import ActuatorParameters, ParameterError
from hydroqft.params.actuator import field_by_key, parameter_table

PSI = 6894.757293168361  # Pa per psi, independent of hydroqft.units

#: thesis values (Ch. 2, Table 4.2) and the documented choices of thesis_rig.toml, SI
THESIS = {
    "A_i": 1.14e-3,
    "A_o": 0.63e-3,
    "m_a": 10.0,
    "d": 400.0,
    "f_c": 23.0,
    "f_s": 327.0,
    "C_l": 60.0,
    "k_sp": 1.45e-4,
    "tau": 0.030,
    "p_s": 6894757.29,          # 1000 psi
    "p_e": 0.0,
    "w": 1.0e-2,
    "beta": 1.0e9,
    "c_d": 0.6,
    "rho": 850.0,
    "k_e": 70e3,
    "deadband": 0.05,
    "u_max": 3.0,
}


@pytest.fixture(scope="module")
def default() -> ActuatorParameters:
    return ActuatorParameters.default()


# ------------------------------------------------------------------ defaults


def test_defaults_load_and_are_finite(default: ActuatorParameters) -> None:
    d = default.to_symbol_dict()
    assert len(d) == len(fields(ActuatorParameters))
    assert all(isinstance(v, float) and math.isfinite(v) for v in d.values())


@pytest.mark.parametrize("symbol", sorted(THESIS))
def test_to_symbol_dict_thesis_values(default: ActuatorParameters, symbol: str) -> None:
    d = default.to_symbol_dict()
    assert symbol in d
    assert d[symbol] == pytest.approx(THESIS[symbol], rel=1e-9, abs=1e-12)


def test_supply_pressure_is_1000_psi(default: ActuatorParameters) -> None:
    assert default.supply_pressure == pytest.approx(1000 * PSI, rel=1e-12)
    assert default.supply_pressure == pytest.approx(6894757.29, abs=0.01)


def test_other_defaults_in_si(default: ActuatorParameters) -> None:
    d = default.to_symbol_dict()
    assert d["Q_p"] == pytest.approx(19e-3 / 60, rel=1e-12)     # 19 L/min
    assert d["enc_res"] == pytest.approx(25e-6, rel=1e-12)      # 0.025 mm
    assert d["f_range"] == pytest.approx(45e3, rel=1e-12)
    assert d["p_range"] == pytest.approx(3000 * PSI, rel=1e-12)
    assert d["f_samp"] == 200.0
    assert d["f_bits"] == 12 and d["p_bits"] == 12
    assert d["x_min"] == -0.1 and d["x_max"] == 0.1
    assert default.breakaway_force == pytest.approx(350.0)


def test_design_note_orifice_gain(default: ActuatorParameters) -> None:
    """DESIGN note of thesis_rig.toml: c_d w sqrt(2 * 2.4 MPa / rho) is Table 4.1's K_s = 0.45."""
    k_s = default.discharge_coefficient * default.area_gradient * math.sqrt(
        2 * 2.4e6 / default.density)
    assert k_s == pytest.approx(0.45, rel=0.01)


def test_volumes_and_breakaway(default: ActuatorParameters) -> None:
    assert default.volume_blind_at(0.1) == pytest.approx(1.54e-4 + 1.14e-4)
    assert default.volume_rod_at(0.1) == pytest.approx(1.03e-4 - 0.63e-4)
    assert default.volume_rod_at(default.x_max) > 0
    assert default.volume_blind_at(default.x_min) > 0


def test_parameter_table_metadata() -> None:
    rows = parameter_table()
    assert {r["symbol"] for r in rows} >= set(THESIS)
    row = next(r for r in rows if r["symbol"] == "p_s")
    assert row["unit"] == "Pa" and row["name"] == "supply_pressure"
    assert field_by_key("A_i").name == field_by_key("area_blind").name == "area_blind"


# ------------------------------------------------------------------ overrides


def test_overrides_with_units(default: ActuatorParameters) -> None:
    p = default.with_overrides(p_s="1500 psi", k_e="35 kN/m", Q_p="10 L/min", A_i="1140 mm^2")
    assert p.supply_pressure == pytest.approx(1500 * PSI, rel=1e-12)
    assert p.environment_stiffness == pytest.approx(35e3, rel=1e-12)
    assert p.pump_flow == pytest.approx(10e-3 / 60, rel=1e-12)
    assert p.area_blind == pytest.approx(1.14e-3, rel=1e-12)
    # the original is unchanged (frozen, copy-on-override)
    assert default.supply_pressure == pytest.approx(1000 * PSI)
    assert default.environment_stiffness == 70e3


def test_overrides_by_field_name_and_plain_numbers(default: ActuatorParameters) -> None:
    p = default.with_overrides(environment_stiffness=50e3, m_a=12, beta="1.2 GPa")
    assert p.environment_stiffness == 50e3
    assert p.mass == 12.0
    assert p.bulk_modulus == pytest.approx(1.2e9)


def test_override_with_wrong_dimension_is_rejected(default: ActuatorParameters) -> None:
    with pytest.raises(ParameterError, match="k_e"):
        default.with_overrides(k_e="1500 psi")


# ----------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("overrides", "symbol"),
    [
        ({"A_i": -1e-3}, "A_i"),                       # negative area
        ({"A_o": 0.0}, "A_o"),                         # zero area (open bound)
        ({"p_e": 7e6}, "p_s"),                         # p_s <= p_e
        ({"p_s": "0.5 MPa", "p_e": "0.5 MPa"}, "p_s"), # p_s == p_e
        ({"deadband": 3.0}, "deadband"),               # deadband >= u_max
        ({"deadband": 3.5}, "deadband"),
        ({"f_samp": 0.0}, "f_samp"),                   # f_samp <= 0
        ({"f_samp": -200.0}, "f_samp"),
        ({"V_o0": 5e-5}, "V_o0"),                      # < A_o x_max = 6.3e-5 m^3
        ({"V_i0": 1e-4}, "V_i0"),                      # < -A_i x_min = 1.14e-4 m^3
        ({"beta": math.nan}, "beta"),                  # NaN
        ({"m_a": math.inf}, "m_a"),                    # inf
        ({"c_d": 1.5}, "c_d"),                         # above upper bound
        ({"f_bits": 10.5}, "f_bits"),                  # not an integer
        ({"x_min": 0.2}, "x_min"),                     # x_min >= x_max
        ({"p_cav": 1e5}, "p_cav"),                     # above return pressure
    ],
)
def test_invalid_values_raise_naming_the_parameter(default: ActuatorParameters,
                                                    overrides: dict, symbol: str) -> None:
    with pytest.raises(ParameterError) as info:
        default.with_overrides(**overrides)
    assert f"parameter {symbol}" in str(info.value)


def test_unknown_symbol(default: ActuatorParameters) -> None:
    with pytest.raises(ParameterError, match="unknown parameter 'A_x'") as info:
        default.with_overrides(A_x=1.0)
    assert "A_i" in str(info.value)  # close-match hint


def test_non_numeric_values(default: ActuatorParameters) -> None:
    with pytest.raises(ParameterError, match="m_a"):
        default.with_overrides(m_a=True)
    with pytest.raises(ParameterError, match="m_a"):
        default.with_overrides(m_a="heavy")


def test_errors_are_value_errors(default: ActuatorParameters) -> None:
    with pytest.raises(ValueError):
        default.with_overrides(A_i=-1.0)


def test_from_mapping_reports_missing(default: ActuatorParameters) -> None:
    values = default.to_symbol_dict()
    del values["beta"]
    with pytest.raises(ParameterError, match="missing parameters: beta"):
        ActuatorParameters.from_mapping(values)
    assert ActuatorParameters.from_mapping(default.to_symbol_dict()) == default


# ----------------------------------------------------------------------- TOML


def test_from_toml_parameters_table(tmp_path, default: ActuatorParameters) -> None:
    path = tmp_path / "rig.toml"
    path.write_text('[parameters]\np_s = "1500 psi"\nk_e = "35 kN/m"\nm_a = 12\n'
                    'beta = { value = "1.5e9 Pa", source = "test" }\n')
    p = ActuatorParameters.from_toml(path)
    assert p.supply_pressure == pytest.approx(1500 * PSI, rel=1e-12)
    assert p.environment_stiffness == pytest.approx(35e3)
    assert p.mass == 12.0
    assert p.bulk_modulus == pytest.approx(1.5e9)
    # everything else from the default rig
    assert p.area_blind == default.area_blind
    assert p.stiction == default.stiction


def test_from_toml_actuator_table_and_base(tmp_path, default: ActuatorParameters) -> None:
    path = tmp_path / "rig.toml"
    path.write_text('[actuator]\nk_e = "100 kN/m"\n')
    base = default.with_overrides(m_a=20)
    p = ActuatorParameters.from_toml(path, base=base)
    assert p.environment_stiffness == pytest.approx(1e5)
    assert p.mass == 20.0


def test_from_toml_errors(tmp_path) -> None:
    with pytest.raises(ParameterError, match="not found"):
        ActuatorParameters.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters\np_s = 1\n")
    with pytest.raises(ParameterError, match="malformed TOML"):
        ActuatorParameters.from_toml(bad)
    empty = tmp_path / "empty.toml"
    empty.write_text("[other]\nx = 1\n")
    with pytest.raises(ParameterError, match="no \\[parameters\\]"):
        ActuatorParameters.from_toml(empty)
    invalid = tmp_path / "invalid.toml"
    invalid.write_text('[parameters]\np_s = "-5 bar"\n')
    with pytest.raises(ParameterError, match="parameter p_s"):
        ActuatorParameters.from_toml(invalid)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[parameters]\nfoo = 1\n")
    with pytest.raises(ParameterError, match="unknown parameter 'foo'"):
        ActuatorParameters.from_toml(unknown)


def test_sample_rate_is_the_one_name_and_the_old_one_still_reads():
    p = ActuatorParameters.default()
    assert p.sample_rate == 200.0
    assert p.with_overrides(f_samp="500 Hz").sample_rate == 500.0
    with pytest.warns(DeprecationWarning, match="sample_rate"):
        assert p.sampling_rate == 200.0
    assert p.with_overrides(sampling_rate=1000.0).sample_rate == 1000.0
