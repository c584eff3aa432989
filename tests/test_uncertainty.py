"""Uncertainty boxes: the thesis's Tables 4.1, 4.2 and 5.1, box validation, and the samplers
against independent constructions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.errors import HydroqftError
from hydroqft.params.uncertainty import METHODS, Interval, UncertaintyBox, as_box, load_box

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


# ------------------------------------------------------------------ samplers
RANGES = {"k_e": (30e3, 100e3), "tau": (0.02, 0.04), "p_s": (3.5e6, 10.3e6)}


def _rows(samples):
    return [tuple(p.values()) for p in samples]


@pytest.mark.parametrize("name", ["table_4_1", "table_4_2", "table_5_1"])
def test_vertices_are_the_corners_in_product_order(name):
    box = load_box(name)
    ref = list(itertools.product(*[(box[s].low, box[s].high) for s in box.symbols]))
    v = box.vertices()
    assert len(v) == 2 ** len(box)
    assert _rows(v) == ref
    assert v.values.shape == (2 ** len(box), len(box)) and v.names == box.symbols


@pytest.mark.parametrize("n", [2, 3, 5])
def test_grid_is_the_product_of_linspaces(n):
    box = load_box("table_4_2")
    ref = list(itertools.product(*[np.linspace(box[s].low, box[s].high, n)
                                   for s in box.symbols[:4]]))
    sub = box.subset(box.symbols[:4])
    assert _rows(sub.grid(n)) == ref                  # bit-identical, same order
    assert sub.grid(n)[0] == {s: box[s].low for s in sub.symbols}
    assert sub.grid(n)[-1] == {s: box[s].high for s in sub.symbols}


def test_grid_convention_nominal_for_one_point_and_zero_width_axes():
    box = UncertaintyBox({"a": (2.0, 1.0, 4.0), "b": (5.0, 5.0, 5.0), "c": (0.5, 0.0, 1.0)})
    assert box.grid(1).mappings() == [{"a": 2.0, "b": 5.0, "c": 0.5}]
    g = box.grid([1, 4, 3])                           # one count per axis
    assert _rows(g) == [(2.0, 5.0, 0.0), (2.0, 5.0, 0.5), (2.0, 5.0, 1.0)]
    assert len(box.vertices()) == 4                   # the zero-width axis counts once
    assert [a.size for a in box.grid_axes(3)] == [3, 1, 3]
    # a box from ranges has its nominal (and its one-point grid) at the midpoints
    r = UncertaintyBox.from_ranges(RANGES)
    assert r.grid(1).mappings() == [{k: (lo + hi) / 2 for k, (lo, hi) in RANGES.items()}]
    r = UncertaintyBox.from_ranges(RANGES, nominal={"tau": 0.03})
    assert r["tau"].nominal == 0.03 and r["k_e"].nominal == 65e3


def test_edges_against_a_brute_force_construction():
    box = UncertaintyBox.from_ranges(RANGES)
    n = 4
    axes = [np.linspace(lo, hi, n) for lo, hi in RANGES.values()]
    corner = [{lo, hi} for lo, hi in RANGES.values()]
    ref = {p for p in itertools.product(*axes)
           if sum(p[i] not in corner[i] for i in range(3)) <= 1}
    e = box.edges(n)
    assert len(e) == len(set(_rows(e))) == 2 ** 3 + 3 * 2 ** 2 * (n - 2)
    assert set(_rows(e)) == ref
    # first the edges along k_e (in product order), then the new points along tau, p_s
    assert _rows(e)[:4 * n] == list(itertools.product(axes[0], RANGES["tau"], RANGES["p_s"]))
    assert _rows(e)[4 * n:4 * n + 4 * (n - 2)] == [
        (k, t, p) for k in RANGES["k_e"] for t in axes[1][1:-1] for p in RANGES["p_s"]]


def test_random_is_a_seeded_uniform_draw():
    box = UncertaintyBox.from_ranges(RANGES)
    lo, hi = box.low, box.high
    x = box.random(25, seed=7).values
    np.testing.assert_array_equal(x, lo + np.random.default_rng(7).random((25, 3)) * (hi - lo))
    # row-major, the same numbers as scalar rng.uniform(low, high) draws
    rng = np.random.default_rng(7)
    ref = [[rng.uniform(*RANGES[s]) for s in box.symbols] for _ in range(25)]
    np.testing.assert_array_equal(x, ref)
    np.testing.assert_array_equal(box.random(25, seed=7).values, x)
    assert not np.array_equal(box.random(25, seed=8).values, x)
    np.testing.assert_array_equal(box.random(25, seed=np.random.default_rng(7)).values, x)
    assert np.all((x >= lo) & (x <= hi))


@pytest.mark.parametrize("n", [1, 10, 17])
def test_lhs_one_sample_per_stratum_per_dimension(n):
    box = load_box("table_4_2")
    z = box.unscale(box.lhs(n, seed=3).values)
    for j in range(len(box)):
        assert sorted(np.floor(z[:, j] * n).astype(int)) == list(range(n))
    np.testing.assert_array_equal(box.lhs(n, seed=3).values, box.lhs(n, seed=3).values)
    if n > 1:
        assert not np.array_equal(box.lhs(n, seed=3).values, box.lhs(n, seed=4).values)


def test_sobol_balance():
    box = load_box("table_5_1")
    n = 16
    z = box.unscale(box.sobol(n, seed=2).values)
    for j in range(len(box)):                          # 1-D projections: one point per 1/n
        assert sorted(np.floor(z[:, j] * n).astype(int)) == list(range(n))
    cells = {(int(a * 4), int(b * 4)) for a, b in z[:, :2]}
    assert len(cells) == 16                            # (0, 4, 2)-net in the first two axes
    np.testing.assert_array_equal(box.sobol(n, seed=2).values, box.sobol(n, seed=2).values)
    assert not np.array_equal(box.sobol(n, seed=2).values, box.sobol(n, seed=3).values)


def test_sobol_and_lhs_are_scipy_qmc_scaled():
    from scipy.stats import qmc

    box = UncertaintyBox.from_ranges(RANGES)
    ref = qmc.LatinHypercube(3, rng=np.random.default_rng(5)).random(6)
    np.testing.assert_array_equal(box.lhs(6, seed=5).values, box.scale(ref))
    ref = qmc.Sobol(3, rng=np.random.default_rng(5)).random(8)
    np.testing.assert_array_equal(box.sobol(8, seed=5).values, box.scale(ref))


def test_sample_dispatches_to_the_samplers():
    box = UncertaintyBox.from_ranges(RANGES)
    for method, n, ref in (("vertices", None, box.vertices()), ("grid", 3, box.grid(3)),
                           ("edges", 3, box.edges(3)), ("random", 5, box.random(5, seed=1)),
                           ("sobol", 4, box.sobol(4, seed=1)), ("lhs", 5, box.lhs(5, seed=1))):
        np.testing.assert_array_equal(box.sample(method, n, seed=1).values, ref.values)
    assert set(METHODS) == {"vertices", "grid", "edges", "random", "sobol", "lhs"}


def test_box_samples_are_an_array_and_a_sequence_of_mappings():
    s = UncertaintyBox.from_ranges(RANGES).grid(2)
    assert len(s) == 8 and s[1] == {"k_e": 30e3, "tau": 0.02, "p_s": 10.3e6}
    assert all(type(v) is float for v in s[1].values())
    assert len(s[2:5]) == 3 and s[2:5][0] == s[2]
    with pytest.raises(ValueError):
        s.values[0, 0] = 1.0                           # read-only
    assert list(s.to_pandas().columns) == list(RANGES)
    assert s.to_pandas().to_numpy().tolist() == s.values.tolist()


def test_scale_unscale_round_trip_and_unit_box():
    box = load_box("table_4_2")
    z = np.random.default_rng(0).random((50, len(box)))
    np.testing.assert_allclose(box.unscale(box.scale(z)), z, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(box.scale(np.zeros(len(box))), box.low)
    np.testing.assert_array_equal(box.scale(np.ones(len(box))), box.high)
    unit = UncertaintyBox.unit(box.symbols)
    assert unit.grid(1).mappings() == [dict.fromkeys(box.symbols, 0.5)]
    np.testing.assert_array_equal(unit.random(9, seed=4).values,
                                  np.random.default_rng(4).random((9, len(box))))


def test_from_box_template_points_are_the_product_grid():
    from hydroqft.lti import TransferFunction
    from hydroqft.qft import PlantFamily

    box = {"a1": (1.7e4, 2.59e5), "a2": (-0.0025, 0.048), "a3": (17.3, 45.6)}

    def mk(a1, a2, a3):
        return TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3]))

    fam = PlantFamily.from_box(mk, box, n=3)
    ref = itertools.product(*[np.linspace(lo, hi, 3) for lo, hi in box.values()])
    assert [tuple(p.values()) for p in fam.params] == list(ref)
    w = np.array([1.0, 10.0])
    np.testing.assert_array_equal(fam.nominal_response(w),
                                  mk(**{k: 0.5 * (lo + hi) for k, (lo, hi) in box.items()})
                                  .freqresp(w))
    fam = PlantFamily.from_box(mk, box, n=[1, 3, 2])   # a count of 1: the nominal (centre)
    ref = itertools.product([0.5 * (1.7e4 + 2.59e5)], np.linspace(-0.0025, 0.048, 3),
                            [17.3, 45.6])
    assert [tuple(p.values()) for p in fam.params] == list(ref)
    fam = PlantFamily.from_box(mk, UncertaintyBox({k: (lo, lo, hi) for k, (lo, hi)
                                                   in box.items()}), sampling="lhs", n=5,
                               seed=2)
    assert len(fam) == 5
    np.testing.assert_array_equal(fam.nominal_response(w),
                                  mk(**{k: lo for k, (lo, _) in box.items()}).freqresp(w))


def test_as_box():
    b = load_box("4.2")
    assert as_box(b) is b and as_box("4.2") == b
    assert as_box(RANGES).symbols == tuple(RANGES)
    with pytest.raises(HydroqftError, match="must be an UncertaintyBox"):
        as_box([1, 2])


@pytest.mark.parametrize("call, match", [
    (lambda: UncertaintyBox.from_ranges({"k_e": (2.0, 1.0)}), "reversed .*swap"),
    (lambda: UncertaintyBox.from_ranges({"k_e": (math.nan, 1.0)}), "not a finite number"),
    (lambda: UncertaintyBox.from_ranges({"k_e": (0.0, math.inf)}), "not a finite number"),
    (lambda: UncertaintyBox.from_ranges({"k_e": ("0", 1.0)}), "is not a number"),
    (lambda: UncertaintyBox.from_ranges({"k_e": (1.0,)}), "needs \\(low, high\\)"),
    (lambda: UncertaintyBox.from_ranges({}), "no parameters"),
    (lambda: UncertaintyBox.from_ranges(RANGES, nominal={"beta": 1.0}), "no range"),
    (lambda: UncertaintyBox.from_ranges(RANGES, nominal={"tau": 1.0}), "outside its range"),
    (lambda: load_box("4.2")["nope"], "has no parameter 'nope'"),
    (lambda: load_box("4.2").subset(["k_e", "nope"]), "'nope' not in the box"),
    (lambda: load_box("4.2").grid(0), "positive integer"),
    (lambda: load_box("4.2").grid(True), "positive integer"),
    (lambda: load_box("4.2").grid(2.0), "positive integer"),
    (lambda: load_box("4.2").grid([2, 3]), "one point count per parameter"),
    (lambda: load_box("4.2").edges(0), "positive integer"),
    (lambda: load_box("4.2").random(0), "positive integer"),
    (lambda: load_box("4.2").sobol(-1), "positive integer"),
    (lambda: load_box("4.2").lhs(None), "positive integer"),
    (lambda: load_box("4.2").random(3, seed=-1), "seed must be"),
    (lambda: load_box("4.2").random(3, seed=1.5), "seed must be"),
    (lambda: load_box("4.2").sample("halton", 4), "unknown sampling method"),
    (lambda: load_box("4.2").grid(6), "too many"),
])
def test_sampler_bad_input_is_one_line(call, match):
    with pytest.raises(HydroqftError, match=match) as err:
        call()
    assert "\n" not in str(err.value)


# ------------------------------------------------- a box about the user's own rig
def test_centred_on_keeps_relative_ranges_about_the_rig():
    from hydroqft.params import ActuatorParameters

    box = load_box("4.2")
    rig = ActuatorParameters.default().with_overrides(k_e=1.0e6, m_a=25.0,
                                                      p_s=2000 * 6894.757293168)
    moved = box.centred_on(rig)
    assert moved.symbols == box.symbols
    # k_e: Table 4.2 is 70 [30, 100] kN/m, so [30/70, 100/70] x 1000 kN/m
    iv = moved["k_e"]
    assert iv.nominal == 1.0e6
    np.testing.assert_allclose([iv.low, iv.high], [1.0e6 * 30 / 70, 1.0e6 * 100 / 70],
                               rtol=1e-12)
    # p_s: 1000 [500, 1500] psi -> 2000 [1000, 3000] psi
    np.testing.assert_allclose([moved["p_s"].low, moved["p_s"].high],
                               [1000 * 6894.757293168, 3000 * 6894.757293168], rtol=1e-9)
    # untouched symbols sit on the rig's own value with the table's relative width
    d = moved["d"]
    assert d.nominal == rig.viscous_damping
    np.testing.assert_allclose([d.low / d.nominal, d.high / d.nominal], [0.75, 1.25])
    assert moved.overrides(rig) == []
    assert box.relative_ranges()["k_e"] == pytest.approx((30 / 70, 100 / 70))


def test_centred_on_zero_nominal_keeps_absolute_offsets():
    from hydroqft.params import ActuatorParameters

    rig = ActuatorParameters.default().with_overrides(g=-9.81)
    box = UncertaintyBox({"g": (0.0, -1.0, 2.0), "K_s": (0.45, 0.4, 0.5)}, name="b")
    moved = box.centred_on(rig)
    np.testing.assert_allclose(moved["g"].as_tuple(), (-9.81, -10.81, -7.81), rtol=1e-15)
    assert moved["K_s"].as_tuple() == (0.45, 0.4, 0.5)      # not a rig parameter


def test_overrides_name_what_a_thesis_box_replaces():
    from hydroqft.params import ActuatorParameters

    box = load_box("4.2")
    assert box.overrides(ActuatorParameters.default()) == []     # Table 4.2 is the thesis rig
    rig = ActuatorParameters.default().with_overrides(k_e=1.0e6, m_a=25.0)
    lines = box.overrides(rig)
    assert lines == ["k_e: box table_4_2 sweeps [30 kN/m, 100 kN/m] about 70 kN/m, the rig "
                     "has 1000 kN/m",
                     "m_a: box table_4_2 sweeps [9.9 kg, 10.1 kg] about 10 kg, the rig has "
                     "25 kg"]
