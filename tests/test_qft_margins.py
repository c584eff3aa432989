"""Required margins (issue 12, part 2): bounds tightened by ``required_margin_db``, the
informative margin and its binding frequency, the margin over frequency as data.

References are closed forms: the M-circle of a single plant and the closed loops of pure
integrators ``k/s`` under unit feedback."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.errors import ConfigError, HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.qft import PlantFamily, RobustStability, Tracking, compute_bounds, verify
from hydroqft.qft.design import load_design
from hydroqft.qft.specs import DEFAULT_REQUIRED_MARGIN_DB, TRACKING_INFORMATIVE_DB, Sensitivity


def _m_circle_roots(M: float, phi_deg: float) -> tuple[float, float] | None:
    """|L/(1+L)| = M on the ray L = g e^{j phi}: (M^2-1) g^2 + 2 M^2 cos(phi) g + M^2 = 0."""
    a, b, c = M * M - 1.0, 2.0 * M * M * np.cos(np.radians(phi_deg)), M * M
    disc = b * b - 4 * a * c
    if disc < 0:
        return None
    r = np.sqrt(disc)
    return (-b - r) / (2 * a), (-b + r) / (2 * a)


def test_tightened_stability_bound_is_the_m_circle_of_the_lowered_weight():
    P = TransferFunction([2.0], [1.0, 1.0, 0.0])
    fam = PlantFamily.from_transfer_functions([P])
    spec = RobustStability(M=1.2, required_margin_db=0.5)
    assert spec.tightened().M == pytest.approx(1.2 * 10 ** (-0.5 / 20))
    phases = np.arange(-260.0, -99.0, 10.0)
    b = compute_bounds(fam, [spec.tightened()], [1.0], phases)
    b0 = compute_bounds(fam, [spec], [1.0], phases)
    Mt = 1.2 * 10 ** (-0.025)
    for j, ph in enumerate(phases):
        roots = _m_circle_roots(Mt, ph)
        ivs = b.intervals(0, j)
        if roots is None:
            assert ivs == [(-np.inf, np.inf)]
            continue
        g1, g2 = 20 * np.log10(roots)
        assert ivs[0][0] == -np.inf and ivs[-1][1] == np.inf
        assert ivs[0][1] == pytest.approx(g1, abs=1e-9)
        assert ivs[1][0] == pytest.approx(g2, abs=1e-9)
        # the untightened bound is the circle of M = 1.2, strictly inside the tightened one
        wide = _m_circle_roots(1.2, ph)
        if wide is None:
            assert b0.intervals(0, j) == [(-np.inf, np.inf)]
            continue
        h1, h2 = 20 * np.log10(wide)
        assert b0.intervals(0, j)[0][1] == pytest.approx(h1, abs=1e-9) and g1 < h1 < h2 < g2
    # at -180 deg the circle crosses the ray at M/(M+1) and M/(M-1): -5.496 and 18.615 dB
    j = int(np.flatnonzero(phases == -180.0)[0])
    assert b.intervals(0, j)[0][1] == pytest.approx(20 * np.log10(Mt / (Mt + 1)), abs=1e-9)
    assert b.intervals(0, j)[0][1] == pytest.approx(-5.496, abs=1e-3)
    assert b.intervals(0, j)[1][0] == pytest.approx(18.615, abs=1e-3)


def test_tightened_transfer_function_weight_and_tracking():
    W = TransferFunction([0.5, 1.0], [1.0, 10.0])
    s = Sensitivity(M=W, required_margin_db=2.0).tightened()
    w = np.geomspace(0.1, 100.0, 7)
    np.testing.assert_allclose(s.weight(w), np.abs(W.freqresp(w)) * 10 ** (-0.1), rtol=1e-12)
    assert s.required_margin_db == 0.0
    t = Tracking(Tu=2.0, Tl=1.0, required_margin_db=0.75).tightened()
    assert t.slack_db == 0.75 and t.required_margin_db == 0.0
    # the spread asked for: 6.02 dB allowed, 0.75 dB less
    assert 20 * np.log10(t.delta(np.array([1.0]))[0]) == pytest.approx(
        20 * np.log10(2.0) - 0.75, abs=1e-12)
    assert RobustStability().required_margin_db == DEFAULT_REQUIRED_MARGIN_DB == 0.5
    with pytest.raises(HydroqftError, match="margin_db"):
        RobustStability(required_margin_db=-0.1)


def test_tracking_informative_margin_is_the_analytic_spread_margin():
    """Plants k/s, k in {1, 2}, G = F = 1: T_k = k/(s + k).  With Tu = 1 and
    Tl = 0.9/(s + 1) the allowed spread is 10 log10(1 + w^2) - 20 log10 0.9 and the closed
    loops spread 10 log10(4 (w^2 + 1)/(w^2 + 4)), so the spread margin is
    10 log10((w^2 + 4)/4) - 20 log10 0.9, least at the lowest informative frequency (allowed
    spread >= 1 dB: w >= 0.1405 rad/s); the band's own margin is ~0 at DC."""
    plants = [TransferFunction([k], [1.0, 0.0]) for k in (1.0, 2.0)]
    G = TransferFunction([1.0], [1.0])
    spec = Tracking(Tu=1.0, Tl=TransferFunction([0.9], [1.0, 1.0]), w_hi=10.0)
    w = np.geomspace(1e-3, 10.0, 401)
    res = verify(plants, G, None, [spec], omega=w)
    c = res.checks[0]
    allowed = 10 * np.log10(1 + w ** 2) - 20 * np.log10(0.9)
    np.testing.assert_array_equal(c.informative, allowed >= TRACKING_INFORMATIVE_DB)
    w_inf = np.sqrt(10 ** ((1.0 + 20 * np.log10(0.9)) / 10) - 1)
    assert w_inf == pytest.approx(0.1405, abs=1e-4)
    assert c.omega[c.informative][0] == w[w >= w_inf][0]
    ref = 10 * np.log10((w ** 2 + 4) / 4) - 20 * np.log10(0.9)
    np.testing.assert_allclose(c.frequency_margin_db, ref, rtol=0, atol=1e-12)
    w0 = w[w >= w_inf][0]
    assert c.binding_frequency == w0
    assert c.informative_margin_db == pytest.approx(
        10 * np.log10((w0 ** 2 + 4) / 4) - 20 * np.log10(0.9), abs=1e-12)
    assert c.informative_margin_db == pytest.approx(0.937, abs=1e-3)
    # the band margin binds at the lowest frequency and says ~nothing there
    assert c.worst_frequency == w[0] and abs(c.worst_margin_db) < 0.01
    assert c.satisfied and c.required_met          # 0.94 dB >= the default 0.5 dB
    strict = verify(plants, G, None, [Tracking(Tu=1.0, Tl=TransferFunction([0.9], [1.0, 1.0]),
                                               w_hi=10.0, required_margin_db=1.0)], omega=w)
    assert strict.checks[0].satisfied and not strict.checks[0].required_met
    assert strict.ok and not strict.margins_met and strict.short_of_margin == ["tracking"]
    js = strict.to_json()["specs"][0]
    assert js["required_margin_db"] == 1.0 and js["required_margin_met"] is False
    assert js["binding_frequency"] == w0
    # the distribution over frequency as data
    df = c.to_pandas()
    assert list(df.columns) == ["omega", "worst_plant_margin_db", "frequency_margin_db",
                                "informative", "allowed_spread_db", "spread_db"]
    np.testing.assert_allclose(df["allowed_spread_db"], allowed, atol=1e-12)
    np.testing.assert_allclose(df["spread_db"], 10 * np.log10(4 * (w ** 2 + 1) / (w ** 2 + 4)),
                               atol=1e-12)


def test_stability_margin_over_frequency_is_the_worst_plant():
    plants = [TransferFunction([k], [1.0, 1.0, 0.0]) for k in (1.0, 3.0)]
    G = TransferFunction([1.0, 1.0], [0.01, 1.0])
    w = np.geomspace(0.01, 100.0, 200)
    c = verify(plants, G, None, [RobustStability(M=1.3)], omega=w).checks[0]
    s = 1j * w
    ref = np.min([20 * np.log10(1.3 * np.abs(1 + k * (s + 1) / ((s * s + s) * (0.01 * s + 1)))
                                / np.abs(k * (s + 1) / ((s * s + s) * (0.01 * s + 1))))
                  for k in (1.0, 3.0)], axis=0)
    np.testing.assert_allclose(c.frequency_margin_db, ref, atol=1e-9)
    assert c.informative.all() and c.informative_margin_db == c.worst_margin_db
    assert c.binding_frequency == c.worst_frequency
    assert c.required_met == (c.worst_margin_db >= 0.5)


def test_design_file_margin_db(tmp_path):
    from hydroqft.qft.design_file import DATA_DIR

    text = (DATA_DIR / "position.toml").read_text(encoding="utf-8")
    path = tmp_path / "d.toml"
    path.write_text(text.replace('kind = "stability"', 'kind = "stability"\nmargin_db = 1.5', 1),
                    encoding="utf-8")
    d = load_design(path)
    assert [s.required_margin_db for s in d.specs] == [1.5, 0.5, 0.5, 0.5]
    path.write_text(text.replace('kind = "stability"', 'kind = "stability"\nmargin_db = -1', 1),
                    encoding="utf-8")
    with pytest.raises(ConfigError, match="margin_db"):
        load_design(path)


def test_design_falls_back_to_the_specs_when_the_margin_cannot_be_kept():
    """|T| <= 1.4 with 20 dB to spare is |T| <= 0.14: no loop with an integrator meets it at
    low frequency, so design() designs to the specs as given and reports the margin missed."""
    import dataclasses

    from hydroqft.qft.design import design, with_family
    from hydroqft.qft.refine import RefinementSettings

    base = load_design("position")
    base = dataclasses.replace(base, structure=dataclasses.replace(   # the thesis's (5.20)
        base.structure, real_zeros=2, real_poles=0))
    small = with_family(base, base.family.transfer_functions[:8])
    specs = tuple(dataclasses.replace(s, required_margin_db=20.0) if s.kind == "stability"
                  else s for s in small.specs)
    # the continuous design's fallback (the shipped file is sampled at 200 Hz); the
    # prefilter held to the file's structure on a 200-point band (the fallback is the
    # loop's: the same rounds and verdicts as with the default fallbacks)
    r = design(dataclasses.replace(small, specs=specs, sample_rate=None),
               settings=RefinementSettings(maxiter=20, refine_rounds=1, prefilter_fallback=(),
                                           prefilter_band_points=200))
    rounds = r.optimizer.rounds
    assert rounds[0].bounds_tightened and not rounds[0].loop_feasible
    assert not rounds[-1].bounds_tightened
    assert r.ok and not r.verification.margins_met
    assert "stability" in r.verification.short_of_margin     # (the others lose theirs too)
    stab = r.verification["stability"]
    assert 0.0 <= stab.informative_margin_db < 20.0 and not stab.required_met
    assert r.to_json()["optimizer"]["rounds"][-1]["bounds_tightened"] is False


def test_w_plane_verification_equals_the_sampled_one_on_the_same_frequencies():
    """The margins design() sees in the w-plane are the sampled loop's: verify() of the
    w-plane problem at nu = warp(omega) and verify_sampled() at omega (ZOH members in z,
    Tustin G/F) agree to rounding, for a G/F at the band's limit."""
    from hydroqft.qft.sampled import verify_sampled, w_plane_problem, warp

    d = load_design("position")
    dw, _ = w_plane_problem(d)
    wn = 314.15
    G = TransferFunction([3650.0 / (4.77 * 36.6), 3650.0 * (1 / 4.77 + 1 / 36.6), 3650.0],
                         [1 / wn**2, 2 * 0.45 / wn, 1.0, 0.0])
    F = TransferFunction([1 / wn, 1.0], [1 / 7.66**2, 2 / 7.66, 1.0])
    omega = np.geomspace(1e-2, 0.99 * np.pi * 200.0, 300)
    a = verify(dw.family, G, F, dw.specs, omega=warp(omega, 200.0))
    b = verify_sampled(d, G, F, omega=omega)
    for ca, cb in zip(a.checks, b.checks, strict=True):
        assert ca.name == cb.name
        assert abs(ca.informative_margin_db - cb.informative_margin_db) < 1e-6, ca.name
    assert 0.40 < b["stability"].informative_margin_db < 0.5     # short of 0.5 dB


def test_margin_shortfall_reports_each_spec_short_of_its_margin():
    """When no loop of the structure keeps every required margin, the result says which
    specs fall short and by how much (the same numbers as the sampled verification); the
    fallback polishes the tightened loop against exact checks of the margins, which keeps
    the stability margin and leaves the tracking spread less than 0.03 dB short (the loop
    designed to the tightened bounds alone: stability 0.434 dB, 0.066 dB short).  The
    problem: the shipped position file with the thesis's structure (5.20), which at 200 Hz
    keeps about 0.48 dB of tracking spread (the shipped file adds a real zero/pole pair)."""
    import dataclasses

    from hydroqft.qft.design import design
    from hydroqft.qft.sampled import verify_sampled

    d = load_design("position")
    d = dataclasses.replace(d, structure=dataclasses.replace(d.structure, real_zeros=2,
                                                             real_poles=0))
    r = design(d)
    assert r.ok
    v = verify_sampled(r.problem, r.controller, r.prefilter)
    want = {c.name: 0.5 - c.informative_margin_db for c in v.checks
            if c.informative_margin_db < 0.5}
    got = {x["spec"]: x["short_db"] for x in r.margin_shortfall}
    assert got.keys() == want.keys()
    for k in got:
        assert abs(got[k] - want[k]) < 1e-12
    assert r.to_json()["margin_shortfall"] == r.margin_shortfall
    assert v["stability"].informative_margin_db >= 0.5
    assert max(got.values(), default=0.0) < 0.03
    rounds = r.optimizer.rounds
    assert rounds[0].bounds_tightened and not rounds[0].loop_feasible
    assert rounds[1].direct_frequencies > 0
