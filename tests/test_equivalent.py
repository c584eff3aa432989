"""Model-based LTI-equivalent families (Sec. 4.2.2): inverse model + Golubev fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.ident.equivalent import THESIS_RANGES, model_based_family


def test_force_family_has_the_thesis_form_and_sane_ranges():
    fam = model_based_family("force", samples=4, outputs_per_sample=2, seed=1)
    assert fam.alphas.shape[1] == 3 and len(fam.alphas) >= 6
    r = fam.ranges()
    assert set(r) == {"alpha_1", "alpha_2", "alpha_3"}
    # alpha_1 / alpha_3 is the force rate per volt: same order as the thesis's (4.46)
    ratio = fam.alphas[:, 0] / fam.alphas[:, 2]
    thesis = THESIS_RANGES["force"]
    assert thesis["alpha_1"][0] / thesis["alpha_3"][1] / 10 < ratio.min()
    assert ratio.max() < thesis["alpha_1"][1] / thesis["alpha_3"][0] * 10
    assert np.all(fam.fit_percent > 95.0)       # the thesis's model: no dead-band
    # the valve pole dominates alpha_3, as in the thesis (1/tau over tau = 20-40 ms)
    assert 15.0 < r["alpha_3"][0] and r["alpha_3"][1] < 55.0
    for tf in fam.transfer_functions:
        assert tf.is_strictly_proper


def test_family_is_deterministic():
    a = model_based_family("position", samples=2, outputs_per_sample=2, seed=3)
    b = model_based_family("position", samples=2, outputs_per_sample=2, seed=3)
    assert np.array_equal(a.alphas, b.alphas)


def test_cli_equivalent_json(tmp_path, capsys):
    assert main(["equivalent", "force", "--samples", "2", "--outputs", "2", "--json",
                 "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["ranges"]) == {"alpha_1", "alpha_2", "alpha_3"}
    assert out["pairs"] >= 3 and out["worst_fit_percent"] > 0
    assert (tmp_path / "force_family.json").exists()
    assert main(["equivalent", "force", "--samples", "0"]) == 2
    assert main(["equivalent", "position-disturbance", "--method", "experiment"]) == 2


@pytest.mark.parametrize("kind", ["bogus"])
def test_unknown_family(kind):
    from hydroqft.errors import HydroqftError

    with pytest.raises(HydroqftError, match="unknown family"):
        model_based_family(kind)


def _true_disturbance_coefficients(pr):
    # linearization of the closed-valve model about mid-stroke: m x'' + d x' + (k_e + k_h) x
    # = disturbance, k_h = beta (A_i^2/V_i + A_o^2/V_o) (the 1/m_a of (5.15), k_e/m_a of (4.53))
    kh = pr.bulk_modulus * (pr.area_blind**2 / pr.volume_blind + pr.area_rod**2 / pr.volume_rod)
    return kh


def test_disturbance_families_match_the_linearized_closed_chamber_model():
    from hydroqft.params.actuator import ActuatorParameters

    pr = ActuatorParameters.default()
    kh = _true_disturbance_coefficients(pr)
    fam = model_based_family("force-disturbance", samples=1, outputs_per_sample=2, seed=2)
    assert fam.form == "quadratic"
    a1, a2, a3 = fam.alphas[0]            # first set is the nominal one
    m, ke, d = pr.mass, pr.environment_stiffness, pr.viscous_damping
    assert a1 == pytest.approx(ke / m, rel=0.01)
    # the hydraulic mode is very lightly damped (zeta ~ 0.02): its damping is the least
    # well-determined coefficient (trapezoid integration on 0.2 ms), a few %
    assert a2 == pytest.approx(d / m, rel=0.05)
    assert a3 == pytest.approx((ke + kh) / m, rel=0.01)
    assert np.all(fam.fit_percent > 99.0)
    tf = fam.transfer_functions[0]
    np.testing.assert_allclose(tf.den_coeffs, [1.0, a2, a3])
    np.testing.assert_allclose(tf.num_coeffs, [a1])
    pos = model_based_family("position-disturbance", samples=1, outputs_per_sample=2, seed=2)
    b1, b2, b3 = pos.alphas[0]
    assert b1 == pytest.approx(1.0 / m, rel=0.01)     # the 0.1 of (5.15)
    assert b2 == pytest.approx(d / m, rel=0.05)
    assert b3 == pytest.approx(kh / m, rel=0.01)


def test_disturbance_family_ranges_against_thesis():
    fam = model_based_family("force-disturbance", samples=3, outputs_per_sample=2, seed=0)
    r = fam.ranges()
    thesis = THESIS_RANGES["force-disturbance"]
    assert set(r) == {"alpha_1", "alpha_2", "alpha_3"}
    # alpha_1 = k_e/m and alpha_2 = d/m inside the thesis's (4.53) ranges (same Table 4.2)
    assert thesis["alpha_1"][0] * 0.95 <= r["alpha_1"][0]
    assert r["alpha_1"][1] <= thesis["alpha_1"][1] * 1.05
    assert thesis["alpha_2"][0] * 0.9 <= r["alpha_2"][0] and r["alpha_2"][1] <= 55.0
    # alpha_3: our chambers are ~100x stiffer than the thesis's
    assert 20 * thesis["alpha_3"][1] < r["alpha_3"][0]
    js = fam.to_json()
    assert js["form"] == "quadratic" and js["pairs"] == len(fam.alphas)
    rows = fam.comparison()
    assert [row["coefficient"] for row in rows] == ["alpha_1", "alpha_2", "alpha_3"]
    assert rows[2]["thesis"] == [8.7e3, 27.2e3]


def test_force_family_form_and_examples():
    fam = model_based_family("force", samples=2, outputs_per_sample=2, seed=1)
    assert fam.form == "alpha" and 1 <= len(fam.examples) <= 6
    ex = fam.examples[0]
    assert ex["t"].shape == ex["u"].shape == ex["y"].shape
    a1, a2, a3 = fam.alphas[0]
    tf = fam.transfer_functions[0]
    np.testing.assert_allclose(tf.den_coeffs, np.polymul([1, a2], [1, a3]))


def test_bad_disturbance_gain_scale():
    from hydroqft.errors import HydroqftError

    with pytest.raises(HydroqftError, match="disturbance_gain_scale"):
        model_based_family("force-disturbance", samples=1, outputs_per_sample=1,
                           disturbance_gain_scale=0.0)


def test_family_result_is_frozen_with_a_row_per_member():
    import dataclasses

    from hydroqft.ident.equivalent import FamilyResult

    fam = model_based_family("force", samples=2, outputs_per_sample=2, seed=1)
    assert isinstance(fam, FamilyResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fam.kind = "position"
    df = fam.to_pandas()
    assert len(df) == len(fam.alphas) == len(fam.conditions)
    np.testing.assert_array_equal(df[["alpha_1", "alpha_2", "alpha_3"]].to_numpy(), fam.alphas)
    np.testing.assert_array_equal(df["fit_percent"].to_numpy(), fam.fit_percent)
    for i, cond in enumerate(fam.conditions):           # the conditions of each member
        for key, value in cond.items():
            assert df[key].iloc[i] == value
    assert df["k_e"].iloc[0] == fam.conditions[0]["k_e"]
    # to_json: the --json payload (ranges from the members)
    js = fam.to_json()
    assert js["ranges"]["alpha_3"] == [df["alpha_3"].min(), df["alpha_3"].max()]
    assert js["worst_fit_percent"] == df["fit_percent"].min()


def test_family_result_transfer_functions_plant_family_and_bode():
    from hydroqft.qft.templates import PlantFamily

    fam = model_based_family("position", samples=2, outputs_per_sample=1, seed=2)
    pf = PlantFamily.from_transfer_functions(fam.transfer_functions)
    assert isinstance(pf, PlantFamily) and len(pf) == len(fam.alphas)
    w, h = fam.frequency_response([1.0, 10.0])
    a1, a2, a3 = fam.alphas[0]
    s = 1j * np.array([1.0, 10.0])
    np.testing.assert_allclose(h[0], a1 / ((s + a2) * (s + a3)), rtol=1e-12)
    fig = fam.plot()
    ax_m = fig.axes[0]
    lines = [ln for ln in ax_m.get_lines() if (ln.get_gid() or "").startswith("member:")]
    assert len(lines) == len(fam.alphas)
    w, h = fam.frequency_response()
    np.testing.assert_allclose(lines[0].get_ydata(), 20 * np.log10(np.abs(h[0])))
    # into given axes
    from matplotlib.figure import Figure

    f2 = Figure()
    axes = f2.subplots(2, 1)
    assert fam.plot(ax=axes) is f2 and len(axes[1].get_lines()) == len(fam.alphas)


# ------------------------------------------------------------ the user's actuator
def _hash(a):
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]


def test_default_rig_families_are_unchanged():
    """The built-in rig without a box draws from Tables 4.2 / 5.1 as they are: the
    members are bit-identical to the ones recorded before the default box moved onto the
    rig (sha256 of the alphas' bytes)."""
    assert _hash(model_based_family("force", samples=2, outputs_per_sample=1).alphas) \
        == "4d053834d036078d"
    assert _hash(model_based_family("position", samples=2, outputs_per_sample=1).alphas) \
        == "14d002dd57bca69e"


def test_default_box_about_a_user_rig_keeps_the_tables_relative_ranges():
    from hydroqft.ident.equivalent import default_box
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.params.uncertainty import load_box

    rig = ActuatorParameters.default().with_overrides(m_a="25 kg", p_s="2000 psi",
                                                      k_e="200 kN/m")
    for kind, table in (("force", "4.2"), ("position", "5.1")):
        ref, box = load_box(table), default_box(kind, rig)
        assert box.symbols == ref.symbols
        rel, ref_rel = box.relative_ranges(), ref.relative_ranges()
        for sym, (lo, hi) in ref_rel.items():
            assert rel[sym] == pytest.approx((lo, hi), rel=1e-12), sym
        assert box["m_a"].as_tuple() == pytest.approx((25.0, 24.75, 25.25))
        p = 2000 * 6894.757293168361
        assert box["p_s"].as_tuple() == pytest.approx((p, 0.5 * p, 1.5 * p))
        assert not box.overrides(rig)          # centred: replaces nothing of the rig
        assert ref.overrides(rig)              # the thesis table would
    assert default_box("force", rig)["k_e"].as_tuple() == pytest.approx(
        (200e3, 200e3 * 30 / 70, 200e3 * 100 / 70))
    # the built-in rig: the tables themselves
    assert default_box("force", ActuatorParameters.default()) == load_box("4.2")
    assert default_box("position") == load_box("5.1")


def test_user_rig_family_follows_the_piston_area_as_the_linearized_model_says():
    """Doubling A_i and A_o of the user's rig (no box given: Table 4.2 about that rig)
    changes alpha_1 as (4.16)-(4.19) predict. With K_p = 0 the linearized plant has an
    integrator and alpha_1 = alpha_3 lim_{s->0} s P(s) (alpha_3 ~ 1/tau, the same on both
    rigs): k_sp K_s k_e (A_i + A_o) / (A_i^2 + A_o^2 + C k_e), ~0.5x for 2x area. Under
    the thesis's box the area would be overridden and the ratio would be 1.0."""
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.plant import linearized

    one = ActuatorParameters.default().with_overrides(x_min=-0.05, x_max=0.05)
    two = one.with_overrides(A_i=2 * one.area_blind, A_o=2 * one.area_rod)
    f1 = model_based_family("force", samples=1, outputs_per_sample=1, params=one)
    f2 = model_based_family("force", samples=1, outputs_per_sample=1, params=two)
    assert f2.conditions[0]["A_i"] == 2 * one.area_blind        # the user's area is used
    force = 0.5 * f1.conditions[0]["k"]       # the middle of the acceptable force step

    def velocity_gain(p):                     # lim_{s->0} s P(s), N/(V s)
        P = linearized.force_plant(p, linearized.operating_point(p, force))
        w = 1e-5
        return abs(1j * w * P.freqresp([w])[0])

    expected = velocity_gain(two) / velocity_gain(one)
    assert 0.45 < expected < 0.55
    (a1, _, a3), (b1, _, b3) = f1.alphas[0], f2.alphas[0]
    # measured: alpha_1 ratio 0.480 against 0.507 (the two-pole fit trades alpha_1 with
    # alpha_3); the mid-band gain alpha_1/alpha_3 (the plant's force rate per volt) 0.506
    assert b1 / a1 == pytest.approx(expected, rel=0.06)
    assert (b1 / b3) / (a1 / a3) == pytest.approx(expected, rel=0.02)
