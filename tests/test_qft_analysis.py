"""Closed-loop verification of QFT designs, checked against plain-numpy evaluations."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from matplotlib.figure import Figure

from hydroqft.controllers import library
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction, normalized
from hydroqft.qft import (
    ControlEffort,
    InputDisturbance,
    PlantFamily,
    RobustStability,
    Sensitivity,
    Tracking,
    compute_bounds,
    family_stability,
    family_step_responses,
    loop_check,
    nominal_stability,
    verify,
)

GRID = np.geomspace(1e-3, 1e3, 400)


def tf(num, den):
    return TransferFunction(num, den)


# --------------------------------------------------------------------------- stability
@pytest.mark.parametrize("k", [0.01, 1.0, 100.0])
def test_type1_plant_with_positive_gain_is_stable(k):
    r = nominal_stability(tf([1.0], [1.0, 1.0, 0.0]), tf([k], [1.0]))
    assert r.stable and r.ok and not r.rhp_cancellations
    expected = np.roots([1.0, 1.0, k])  # s^2 + s + k
    assert r.max_real_part == pytest.approx(np.max(expected.real))
    assert np.allclose(np.sort_complex(r.poles), np.sort_complex(expected))


def test_negative_gain_is_unstable():
    r = nominal_stability(tf([1.0], [1.0, 1.0, 0.0]), -1.0)
    assert not r.stable and r.max_real_part > 0


def test_rhp_pole_zero_cancellation_is_flagged():
    P = tf([1.0, -1.0], np.polymul([1.0, 1.0], [1.0, 2.0]))  # RHP zero at s = 1
    G = tf([2.0], [1.0, -1.0])  # RHP pole at s = 1 cancels it
    r = nominal_stability(P, G)
    assert len(r.rhp_cancellations) == 1
    assert r.rhp_cancellations[0] == pytest.approx(1.0)
    assert not r.ok
    # the cancelled mode stays in the characteristic polynomial: unstable pole at 1
    assert not r.stable and r.max_real_part == pytest.approx(1.0)
    # and the other way round: RHP plant pole cancelled by a controller zero
    r2 = nominal_stability(tf([1.0], [1.0, -1.0]), tf([1.0, -1.0], [1.0, 3.0]))
    assert r2.rhp_cancellations and not r2.stable and not r2.ok
    assert "cancellation" in str(r2)


def test_lhp_cancellation_is_not_flagged():
    r = nominal_stability(tf([1.0], [1.0, 2.0]), tf([1.0, 2.0], [1.0, 0.0]))
    assert r.stable and not r.rhp_cancellations


def test_family_stability_lists_unstable_members():
    P = tf([1.0], [1.0, 1.0, 0.0])
    fam = [P, -1.0 * P, 3.0 * P]
    rep = family_stability(fam, tf([1.0], [1.0]))
    assert rep.unstable == [1] and not rep.stable
    assert family_stability(PlantFamily.from_transfer_functions([P, 3.0 * P]), 1.0).stable


# --------------------------------------------------------------------------- verify
def _independent(plants, G, F, spec_fun, w):
    """Plain numpy: margins (n_w, n_p) of one spec on frequencies w."""
    s = 1j * w
    g = np.polyval(G.num_coeffs, s) / np.polyval(G.den_coeffs, s)
    f = np.polyval(F.num_coeffs, s) / np.polyval(F.den_coeffs, s)
    out = []
    for P in plants:
        p = np.polyval(P.num_coeffs, s) / np.polyval(P.den_coeffs, s)
        L = p * g
        out.append(spec_fun(p, g, f, L, s))
    return np.array(out).T


def _mag(h, s):
    return np.abs(np.polyval(h.num_coeffs, s) / np.polyval(h.den_coeffs, s))


def _grid_for(w_lo, w_hi):
    extra = [v for v in (w_lo, w_hi) if np.isfinite(v) and 1e-3 <= v <= 1e3]
    w = np.unique(np.concatenate([GRID, extra]))
    return w[(w >= w_lo) & (w <= w_hi)]


def _worst(m, w):
    i, k = np.unravel_index(np.argmin(m), m.shape)
    return m[i, k], w[i], k


def _random_family(seed=3, n=6):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = 10 ** rng.uniform(1.0, 2.0)
        a, b = 10 ** rng.uniform(-0.5, 1.5, size=2)
        out.append(tf([k], np.polymul([1.0, a], [1.0, b])))
    return out


def _specs_and_reference(Tu, Tl, Wd, P2=None):
    def stab(p, g, f, L, s):
        return 20 * np.log10(1.3 / np.abs(L / (1 + L)))

    def sens(p, g, f, L, s):
        return 20 * np.log10(2.0 / np.abs(1 / (1 + L)))

    def dist(p, g, f, L, s):
        p2 = p if P2 is None else np.polyval(P2.num_coeffs, s) / np.polyval(P2.den_coeffs, s)
        return 20 * np.log10(_mag(Wd, s) / np.abs(p2 / (1 + L)))

    def effort(p, g, f, L, s):
        return 20 * np.log10(5.0 / np.abs(g / (1 + L)))

    def track(p, g, f, L, s):
        m = np.abs(f * L / (1 + L))
        return np.minimum(20 * np.log10(_mag(Tu, s) / m), 20 * np.log10(m / _mag(Tl, s)))

    specs = [RobustStability(M=1.3), Sensitivity(M=2.0, w_hi=10.0),
             InputDisturbance(W=Wd, w_hi=50.0, disturbance_plant=P2),
             ControlEffort(W=5.0, w_lo=0.1), Tracking(Tu=Tu, Tl=Tl, w_hi=30.0)]
    return specs, [stab, sens, dist, effort, track]


def test_verify_matches_independent_dense_evaluation():
    plants = _random_family()
    G = normalized(2.0, integrators=1, zeros=(2.0,), poles=(50.0,))
    F = normalized(1.0, poles=(3.0, 8.0))
    Tu, Tl = library.tracking_bounds()
    Wd = tf([2.0, 0.0], [1.0, 20.0])
    specs, refs = _specs_and_reference(Tu, Tl, Wd)
    res = verify(PlantFamily.from_transfer_functions(plants), G, F, specs)
    assert res.names == ["stability", "sensitivity", "input_disturbance", "control_effort",
                         "tracking"]
    for spec, ref, chk in zip(specs, refs, res.checks, strict=True):
        # the grid reaches past every corner and |L| (hydroqft.qft.verify_grid): the
        # default grid's points in range, and more
        assert np.isin(_grid_for(spec.w_lo, spec.w_hi), chk.omega).all()
        w = chk.omega
        m = _independent(plants, G, F, ref, w)
        worst, wf, wk = _worst(m, w)
        np.testing.assert_allclose(chk.margin_db, m, rtol=1e-9, atol=1e-9)
        assert chk.worst_margin_db == pytest.approx(worst, abs=1e-9)
        assert chk.worst_frequency == wf and chk.worst_plant == wk
        assert chk.satisfied == (worst >= 0)
    # a list of TFs works the same and the result serialises
    res2 = verify(plants, G, F, specs)
    assert res2.to_json() == res.to_json()
    js = json.loads(json.dumps(res.to_json()))
    assert set(js) == {"design", "source", "controller", "prefilter", "nominal_stable",
                       "family_stable", "satisfied", "ok", "margins_met", "specs"}
    assert js["controller"]["num"] == list(G.num_coeffs) and js["nominal_stable"] is None
    assert set(js["specs"][0]) == {"name", "satisfied", "worst_margin_db", "worst_frequency",
                                   "required_margin_db", "informative_margin_db",
                                   "binding_frequency", "required_margin_met"}
    df = res.to_pandas()
    assert list(df["name"]) == res.names
    # per spec: the worst plant's margin over frequency, and its plot
    for c in res.checks:
        np.testing.assert_array_equal(c.worst_plant_margin_db, c.margin_db.min(axis=1))
        assert c.worst_margin_db == np.min(c.worst_plant_margin_db)
        assert c.worst_frequency == c.omega[np.argmin(c.worst_plant_margin_db)]
    ax = res.plot().axes[0]
    assert [ln.get_gid() for ln in ax.lines][:len(res.names)] == [f"margin:{n}"
                                                                  for n in res.names]
    assert df["worst_margin_db"].tolist() == [c.worst_margin_db for c in res.checks]


def test_verify_with_disturbance_plant_and_user_grid():
    plants = _random_family(seed=5, n=4)
    G = normalized(1.0, integrators=1, zeros=(1.0,), poles=(40.0,))
    F = normalized(1.0, poles=(4.0, 6.0))
    Tu, Tl = library.tracking_bounds()
    Wd = tf([1.0, 0.0], [1.0, 10.0])
    P2 = tf([5.0], [1.0, 5.0])
    specs, refs = _specs_and_reference(Tu, Tl, Wd, P2=P2)
    w_user = np.geomspace(0.05, 200.0, 57)
    res = verify(plants, G, F, specs, omega=w_user)
    for spec, ref, chk in zip(specs, refs, res.checks, strict=True):
        w = w_user[spec.active(w_user)]
        m = _independent(plants, G, F, ref, w)
        assert chk.worst_margin_db == pytest.approx(np.min(m), abs=1e-9)


def test_verify_never_rounds_a_tiny_violation_away():
    P = tf([1.0], [1.0, 1.0, 0.0])
    G = tf([1.0], [1.0])
    w = np.array([0.9])
    L = P.freqresp(w) * G.freqresp(w)
    peak = float(np.abs(L / (1 + L))[0])
    res = verify([P], G, None, [RobustStability(M=peak * (1 - 1e-12))], omega=w)
    assert not res.satisfied and res.checks[0].worst_margin_db < 0
    assert res.violated == ["stability"]
    res = verify([P], G, None, [RobustStability(M=peak * (1 + 1e-12))], omega=w)
    assert res.satisfied


def test_verify_errors_and_empty_range():
    P = tf([1.0], [1.0, 1.0, 0.0])
    with pytest.raises(HydroqftError):
        verify([P], 1.0, None, [])
    with pytest.raises(HydroqftError, match="omega"):
        verify([P], 1.0, None, [RobustStability(M=np.array([1.2, 1.3]))])
    res = verify([P], 1.0, None, [Sensitivity(M=2.0, w_lo=5e3, w_hi=1e4)], omega=GRID)
    c = res.checks[0]
    assert c.satisfied and c.n_points == 0 and np.isinf(c.worst_margin_db)
    assert res.to_json()["specs"][0]["worst_margin_db"] is None
    assert res["sensitivity"] is c
    with pytest.raises(HydroqftError):
        res["nope"]


# --------------------------------------------------------------------------- thesis design
def thesis_family():
    """Nonlinear-QFT force family (4.46) at the 8 vertices of the parameter box."""
    box = itertools.product([1.7e4, 2.59e5], [-0.0025, 0.048], [17.3, 45.6])
    return [tf([a1], np.polymul([1.0, a2], [1.0, a3])) for a1, a2, a3 in box]


def test_thesis_nonlinear_force_design_against_independent_evaluation():
    plants = thesis_family()
    G, F = library.get("G_4.54"), library.get("F_4.55")
    Tu, Tl = library.tracking_bounds()
    specs = [RobustStability(M=1.4), Sensitivity(M=1.2), Tracking(Tu=Tu, Tl=Tl),
             Tracking(Tu=Tu, Tl=Tl, w_hi=100.0)]
    res = verify(plants, G, F, specs)

    def stab(p, g, f, L, s):
        return 20 * np.log10(1.4 / np.abs(L / (1 + L)))

    def sens(p, g, f, L, s):
        return 20 * np.log10(1.2 * np.abs(1 + L))

    def track(p, g, f, L, s):
        m = np.abs(f * L / (1 + L))
        return np.minimum(20 * np.log10(_mag(Tu, s) / m), 20 * np.log10(m / _mag(Tl, s)))

    for ref, spec, chk in zip([stab, sens, track, track], specs, res.checks, strict=True):
        assert np.isin(_grid_for(spec.w_lo, spec.w_hi), chk.omega).all()
        w = chk.omega
        m = _independent(plants, G, F, ref, w)
        worst, wf, wk = _worst(m, w)
        assert chk.worst_margin_db == pytest.approx(worst, abs=1e-9)
        assert (chk.worst_frequency, chk.worst_plant) == (wf, wk)
        assert chk.satisfied == (worst >= 0)
    # closed loops: independent characteristic-polynomial roots
    for P, rep in zip(plants, res.stability.reports, strict=True):
        char = np.polyadd(np.polymul(P.den_coeffs, G.den_coeffs),
                          np.polymul(P.num_coeffs, G.num_coeffs))
        assert rep.max_real_part == pytest.approx(np.max(np.roots(char).real), rel=1e-9)
    assert res.stability.stable


def test_family_step_responses_match_direct_closed_loops():
    plants = thesis_family()[:3]
    G, F = library.get("G_4.54"), library.get("F_4.55")
    t = np.linspace(0.0, 4.0, 401)
    out = family_step_responses(plants, G, F, t)
    assert out.reference.shape == out.disturbance.shape == (3, t.size)
    for k, P in enumerate(plants):
        L = P * G
        np.testing.assert_allclose(out.reference[k], (F * L.feedback(1)).step(t), atol=1e-9)
        np.testing.assert_allclose(out.disturbance[k], P.feedback(G).step(t), atol=1e-7)
    assert out.reference[0, 0] == 0.0
    assert np.all(np.abs(out.reference[:, -1] - 1) < 0.05)


# --------------------------------------------------------------------------- loop_check
def test_loop_check_uses_bound_margins():
    plants = _random_family(seed=1, n=5)
    fam = PlantFamily.from_transfer_functions(plants)
    w = np.array([0.1, 1.0, 10.0])
    bounds = compute_bounds(fam, [RobustStability(M=1.3), Sensitivity(M=2.0)], w)
    G = normalized(2.0, integrators=1, zeros=(2.0,), poles=(50.0,))
    L0 = plants[0] * G
    m = loop_check(bounds, L0)
    expected = [bounds.margin_db(f, L0.freqresp(x)) for f, x in enumerate(w)]
    np.testing.assert_allclose(m, expected)
    np.testing.assert_allclose(loop_check(bounds, L0.freqresp(w)), m)
    with pytest.raises(HydroqftError):
        loop_check(bounds, L0.freqresp(w[:2]))


# --------------------------------------------------------------------------- plots
def _gids(fig):
    return [ln.get_gid() for ax in fig.axes for ln in ax.get_lines()]


def test_nichols_plot_has_contours_bounds_and_loop():
    from hydroqft.plotting.qft import m_contour, plot_nichols

    plants = _random_family(seed=1, n=5)
    fam = PlantFamily.from_transfer_functions(plants)
    w = np.array([0.1, 1.0, 10.0])
    bounds = compute_bounds(fam, [RobustStability(M=1.3), Sensitivity(M=2.0)], w)
    G = normalized(2.0, integrators=1, zeros=(2.0,), poles=(50.0,))
    fig = plot_nichols(bounds, plants[0] * G, m_contours=(1.0, 3.0, -6.0),
                       family_templates=fam)
    assert isinstance(fig, Figure)
    gids = _gids(fig)
    assert {"m_contour:1", "m_contour:3", "m_contour:-6", "L0"} <= set(gids)
    assert all(f"L0_marker:{x:g}" in gids for x in w)
    assert all(f"template:{x:g}" in gids for x in w)
    assert any(g.startswith("bound:") for g in gids if g)
    ax = fig.axes[0]
    assert ax.get_xlim() == (-360.0, 0.0) and "phase" in ax.get_xlabel().lower()
    # the M contour really is |L/(1+L)| = M
    ph, db = m_contour(3.0)
    L = 10 ** (db / 20) * np.exp(1j * np.radians(ph))
    np.testing.assert_allclose(20 * np.log10(np.abs(L / (1 + L))), 3.0, atol=1e-9)
    ph, db = m_contour(-6.0)
    L = 10 ** (db / 20) * np.exp(1j * np.radians(ph))
    np.testing.assert_allclose(20 * np.log10(np.abs(L / (1 + L))), -6.0, atol=1e-9)
    # complex-array L0 also works
    assert isinstance(plot_nichols(L0=(plants[0] * G).freqresp(w), m_contours=()), Figure)


def test_templates_envelopes_and_time_response_plots(tmp_path):
    from hydroqft.plotting.qft import (
        plot_closed_loop_envelopes,
        plot_family_time_responses,
        plot_templates,
        save_figure,
    )

    plants = thesis_family()
    fam = PlantFamily.from_transfer_functions(plants)
    fig = plot_templates(fam, [1.0, 10.0])
    assert {"template:1", "template:10", "nominal:1"} <= set(_gids(fig))
    G, F = library.get("G_4.54"), library.get("F_4.55")
    Tu, Tl = library.tracking_bounds()
    res = verify(plants, G, F, [Tracking(Tu=Tu, Tl=Tl)])
    fig = plot_closed_loop_envelopes(res)
    gids = _gids(fig)
    assert {"Tu", "Tl"} <= set(gids) and sum(g.startswith("closed_loop") for g in gids) == 8
    w = res.checks[0].omega
    fig2 = plot_closed_loop_envelopes((w, res.checks[0].magnitude), Tu, Tl)
    assert len(fig2.axes[0].get_lines()) == 10
    out = family_step_responses(plants, G, F, np.linspace(0, 2, 201))
    fig3 = plot_family_time_responses(out, reference_step=1000.0, disturbance_step=1000.0,
                                      envelopes=(Tu, Tl))
    assert len(fig3.axes) == 2
    assert sum(g.startswith("reference") for g in _gids(fig3)) == 8
    assert save_figure(fig3, tmp_path / "fig44.png").stat().st_size > 0
