"""Uncertainty boxes: the thesis's Tables 4.1, 4.2 and 5.1 and box validation."""

from __future__ import annotations

import math

import pytest

from hydroqft import ActuatorParameters
from hydroqft.errors import HydroqftError
from hydroqft.params.uncertainty import Interval, UncertaintyBox, load_box

PSI = 6894.757293168361


def test_table_4_1_values():
    box = load_box("table_4_1")
    assert box.symbols == ("k_e", "d", "m_a", "A_i", "A_o", "k_sp", "tau", "K_s", "K_p", "C")
    assert box["K_s"].as_tuple() == pytest.approx((0.45, 0.3, 0.5))
    assert box["K_s"].unit == "m^2/s"           # printed swapped with K_p's in the thesis
    assert box["K_p"].as_tuple() == pytest.approx((2e-12, 0.0, 4e-12))
    assert box["C"].as_tuple() == pytest.approx((1.5e-11, 1e-11, 3e-11))
    assert box["k_e"].as_tuple() == pytest.approx((70e3, 30e3, 100e3))
    assert box["tau"].as_tuple() == pytest.approx((0.030, 0.020, 0.040))
    assert box["A_i"].as_tuple() == pytest.approx((1.14e-3, 1.11e-3, 1.17e-3))


def test_table_4_2_and_5_1_values():
    b42 = load_box("table_4_2")
    assert b42.symbols == ("k_e", "d", "m_a", "A_i", "A_o", "k_sp", "tau", "p_s", "w", "beta")
    assert b42["p_s"].as_tuple() == pytest.approx((1000 * PSI, 500 * PSI, 1500 * PSI))
    assert b42["w"].as_tuple() == pytest.approx((1e-2, 0.95e-2, 1.05e-2))
    assert b42["beta"].as_tuple() == pytest.approx((1e9, 0.5e9, 1.5e9))
    b51 = load_box("5.1")
    assert b51.symbols == ("d", "m_a", "A_i", "A_o", "k_sp", "tau", "p_s", "w", "beta")
    assert b51["w"].as_tuple() == pytest.approx((1e-2, 0.9e-2, 1.1e-2))
    assert b51["p_s"].nominal == pytest.approx(1000 * PSI)


def test_nominal_matches_default_rig():
    rig = ActuatorParameters.default().to_symbol_dict()
    for sym, val in load_box("table_4_2").nominal().items():
        assert rig[sym] == pytest.approx(val, rel=1e-12), sym


@pytest.mark.parametrize("name, n", [("table_4_1", 10), ("table_4_2", 10), ("table_5_1", 9)])
def test_vertices_count(name, n):
    box = load_box(name)
    verts = box.vertices()
    assert len(box) == n
    assert len(verts) == 2**n
    assert len({tuple(v.values()) for v in verts}) == 2**n
    assert all(box.contains(v) for v in verts)


def test_grid():
    box = load_box("table_5_1")
    assert box.grid(1).mappings() == [box.nominal()]
    assert len(box.grid(3)) == 3 ** len(box)
    g2 = box.grid(2)
    assert sorted(map(tuple, (v.values() for v in g2))) == \
        sorted(map(tuple, (v.values() for v in box.vertices())))
    with pytest.raises(HydroqftError, match="positive integer"):
        box.grid(0)


def test_apply_overrides_physical_symbols_only():
    box = load_box("table_4_1")
    base = ActuatorParameters.default()
    v = box.vertices()[-1]                         # all highs
    p = box.apply(base, v)
    assert p.environment_stiffness == pytest.approx(100e3)
    assert p.valve_time_constant == pytest.approx(0.040)
    assert p.area_rod == pytest.approx(0.65e-3)
    # K_s, K_p, C are lumped coefficients: skipped, the rest of params untouched
    assert p.bulk_modulus == base.bulk_modulus
    p42 = load_box("table_4_2").apply(base, {"p_s": 1500 * PSI, "beta": 0.5e9})
    assert p42.supply_pressure == pytest.approx(1500 * PSI)
    with pytest.raises(HydroqftError, match="cannot apply"):
        box.apply(base, {"nonsense": 1.0})


@pytest.mark.parametrize("entry, match", [
    ((1.0, 2.0, 3.0), "outside its range"),
    ((1.0, 3.0, 0.0), "reversed"),
    ((math.nan, 0.0, 1.0), "not a finite"),
    ((1.0, -math.inf, 2.0), "not a finite"),
])
def test_bad_ranges_rejected(entry, match):
    with pytest.raises(HydroqftError, match=match):
        UncertaintyBox({"k_e": entry}, name="bad")
    with pytest.raises(HydroqftError, match=match):
        UncertaintyBox({"k_e": Interval(*entry)}, name="bad")


def test_bad_files_rejected(tmp_path):
    f = tmp_path / "box.toml"
    f.write_text('[parameters.k_e]\nnominal = 70\nrange = [80, 100]\nunit = "kN/m"\n')
    with pytest.raises(HydroqftError, match="outside its range"):
        load_box(f)
    f.write_text('[parameters.k_e]\nnominal = 70\nrange = [30, 100]\nunit = "kPa"\n')
    with pytest.raises(HydroqftError, match="k_e"):
        load_box(f)
    f.write_text('[parameters.k_e]\nnominal = 70\n')
    with pytest.raises(HydroqftError, match="range"):
        load_box(f)
    with pytest.raises(HydroqftError, match="unknown uncertainty box"):
        load_box("table_9_9")
    with pytest.raises(HydroqftError, match="not found"):
        load_box(tmp_path / "missing.toml")
    f.write_text('[parameters.k_e]\nnominal = 70\nrange = [30, 100]\nunit = "kN/m"\n')
    assert load_box(f)["k_e"].nominal == pytest.approx(70e3)
