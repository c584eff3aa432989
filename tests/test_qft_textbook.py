"""A classic published QFT problem designed automatically and checked by brute force.

QFT Toolbox for MATLAB (Borghesani, Chait, Yaniv), Example 2 (``qftex2``):
``P = k a/(s (s + a))``, ``k, a in [1, 10]``; ``|T| <= 1.2`` for all ``w``;
``|Tl| <= |F T| <= |Tu|`` for ``w <= 15`` rad/s.  The published controller and prefilter
are stated in docs/qft.md.  The check below is plain numpy: closed loops of a 41 x 41
family on 3000 frequencies and the closed-loop poles of every member.
"""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.lti import TransferFunction
from hydroqft.qft.bounds import compute_bounds
from hydroqft.qft.design import design
from hydroqft.qft.loopshaping import ControllerStructure, shape_loop
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.specs import RobustStability, Tracking
from hydroqft.qft.templates import PlantFamily

TU = TransferFunction([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = TransferFunction([120.0], [1.0, 17.0, 82.0, 120.0])
G_PUBLISHED = TransferFunction([3.0787e6, 3.5365e8, 3.8529e8],
                               [1.0, 1.5288e3, 1.0636e6, 4.2810e7])
F_PUBLISHED = TransferFunction([1.0], [1.0 / 16.0, 1.4 / 4.0, 1.0])
FREQUENCIES = [0.1, 0.5, 1.0, 2.0, 5.0, 15.0, 100.0]
UPPER = 1000.0
STRUCTURE = {"real_zeros": 2, "real_poles": 1, "complex_poles": 1, "upper_frequency": UPPER}


def _plant(k, a):
    return TransferFunction([k * a], [1.0, a, 0.0])


def _family(n):
    return PlantFamily.from_box(_plant, {"k": (1.0, 10.0), "a": (1.0, 10.0)}, n=n,
                                nominal={"k": 1.0, "a": 1.0})


def _specs():
    # the textbook's specs as published: no margin required beyond them (with the default
    # 0.5 dB no controller with corners below 500 rad/s meets |T| <= 1.2 - 0.5 dB)
    return [RobustStability(M=1.2, required_margin_db=0.0),
            Tracking(Tu=TU, Tl=TL, w_hi=15.0, required_margin_db=0.0)]


def _resp(tf, s):
    return np.polyval(tf.num_coeffs, s) / np.polyval(tf.den_coeffs, s)


def _brute_force(G, F, n=41):
    """(stability margin dB, tracking margin dB, max closed-loop pole real part)."""
    w = np.geomspace(1e-2, 1e4, 3000)
    s = 1j * w
    g, f = _resp(G, s), _resp(F, s)
    tu, tl = np.abs(_resp(TU, s)), np.abs(_resp(TL, s))
    trk = w <= 15.0
    m_stab = m_trk = np.inf
    max_re = -np.inf
    for k in np.linspace(1.0, 10.0, n):
        for a in np.linspace(1.0, 10.0, n):
            L = k * a / (s * (s + a)) * g
            T = L / (1.0 + L)
            m_stab = min(m_stab, float(np.min(20 * np.log10(1.2 / np.abs(T)))))
            ft = np.abs(f * T)[trk]
            m_trk = min(m_trk, float(np.min(20 * np.log10(np.minimum(tu[trk] / ft,
                                                                      ft / tl[trk])))))
            char = np.polyadd(np.polymul([1.0, a, 0.0], G.den_coeffs),
                              k * a * np.asarray(G.num_coeffs))
            max_re = max(max_re, float(np.max(np.roots(char).real)))
    return m_stab, m_trk, max_re


def _hf_gain_db(G):
    """Peak |G| (dB) from the nominal loop's last crossover to UPPER."""
    w = np.geomspace(1e-2, UPPER, 4000)
    g = np.abs(_resp(G, 1j * w))
    L = np.abs(_resp(_plant(1.0, 1.0), 1j * w)) * g
    return float(20 * np.log10(g[int(np.flatnonzero(L >= 1.0)[-1]):].max()))


def test_published_pair_meets_the_specs_by_brute_force():
    m_stab, m_trk, max_re = _brute_force(G_PUBLISHED, F_PUBLISHED)
    assert m_stab > 0.1 and m_trk > -1e-3 and max_re < 0
    assert _hf_gain_db(G_PUBLISHED) == pytest.approx(66.375, abs=0.01)


def test_automatic_design_meets_every_spec_and_costs_less_than_the_published():
    problem = DesignProblem.from_parts(_family(9), _specs(), FREQUENCIES, STRUCTURE,
                                       prefilter_structure="complex poles", dense_ratio=1.25)
    r = design(problem, seed=0)
    assert r.ok and r.infeasibility is None
    assert r.to_json()["infeasibility"] is None
    m_stab, m_trk, max_re = _brute_force(r.controller, r.prefilter)
    assert m_stab >= 0.0 and m_trk >= -1e-4 and max_re < 0
    hf = _hf_gain_db(r.controller)
    assert hf <= _hf_gain_db(G_PUBLISHED) - 6.0           # at most half the published gain
    assert r.optimizer.loop.hf_gain_db == pytest.approx(hf, abs=0.05)
    # every corner (zeros, real pole, natural frequency of the pair) inside the realizable
    # range: at most half the upper frequency
    corners = 10.0 ** r.optimizer.loop.x[1:5]
    assert np.all(corners <= 0.5 * UPPER * (1 + 1e-9))


def test_sparse_template_design_is_refined_until_it_holds_for_the_family():
    """On a 5 x 5 template the design met its specs on those 25 plants but missed robust
    stability on the family by 0.03-0.06 dB (41 x 41 brute force): the template was too
    sparse.  design() now verifies on the twice denser template, continues on it where that
    fails, and says how dense the template had to be."""
    problem = DesignProblem.from_parts(_family(5), _specs(), FREQUENCIES, STRUCTURE,
                                       prefilter_structure="complex poles", dense_ratio=1.25)
    r = design(problem, seed=0)
    assert r.ok and r.verification.margins_met
    m_stab, m_trk, max_re = _brute_force(r.controller, r.prefilter)
    assert m_stab >= 0.0 and m_trk >= -1e-4 and max_re < 0
    a = r.adequacy
    assert a["refinable"] and a["adequate"] and a["refinements"] >= 1
    assert a["designed_on"]["n_plants"] >= 81
    assert a["verified_on"]["n_per_axis"] == {k: 2 * v - 1 for k, v in
                                              a["designed_on"]["n_per_axis"].items()}
    assert len(r.verification.stability.reports) == a["verified_on"]["n_plants"]
    assert _hf_gain_db(r.controller) <= _hf_gain_db(G_PUBLISHED) - 6.0


def test_same_cost_for_every_seed_and_template_density():
    gains = []
    for n in (7, 9):
        specs = [s.with_tracking_slack(0.05) for s in _specs()]
        w = np.unique(np.concatenate([FREQUENCIES, np.geomspace(1.0, 1000.0, 32)]))
        b = compute_bounds(_family(n), specs, w)
        for seed in (0, 1):
            r = shape_loop(b, _plant(1.0, 1.0), ControllerStructure(**STRUCTURE), seed=seed)
            assert r.feasible
            gains.append(r.hf_gain_db)
    assert max(gains) - min(gains) < 0.5                   # within 6 % of gain


def test_upper_frequency_and_realizable_corner_range():
    from hydroqft.errors import HydroqftError

    sampled = ControllerStructure(integrators=1, upper_frequency=np.pi * 200.0)
    assert sampled.upper([1.0, 100.0]) == pytest.approx(628.3185, rel=1e-6)
    assert sampled.corner_limits([1.0, 100.0]) == pytest.approx((0.1, 314.159), rel=1e-5)
    continuous = ControllerStructure(integrators=1)               # corner_range (0.1, 1000)
    assert continuous.upper([1.0, 50.0]) == 2000.0                # 1000 / 0.5 > 20 x 50
    assert continuous.upper([1.0, 500.0]) == 10000.0              # 20 x 500
    assert continuous.corner_limits([1.0, 50.0]) == (0.1, 1000.0)
    with pytest.raises(HydroqftError, match="upper_frequency"):
        ControllerStructure(upper_frequency=-1.0)
    with pytest.raises(HydroqftError, match="corner_fraction"):
        ControllerStructure(corner_fraction=0.0)
    with pytest.raises(HydroqftError, match="no corner fits"):
        ControllerStructure(corner_range=(400.0, 1000.0), upper_frequency=628.3).corner_limits(
            [1.0])
    # the coefficients of the fast path are those of the built controller
    st = ControllerStructure(integrators=1, real_zeros=2, real_poles=1, complex_poles=1)
    x = np.array([0.3, 0.5, 1.5, 2.2, 2.6, 0.6])
    num, den = st.coefficients(x)
    G = st.build(x)
    s = 1j * np.geomspace(0.1, 1e3, 7)
    assert np.allclose(np.polyval(num, s) / np.polyval(den, s), G.freqresp(s.imag), rtol=1e-12)



def test_every_controller_pole_lies_within_the_corner_limit():
    """An overdamped complex pair (zeta > 1) splits into two real poles; the faster one,
    wn (zeta + sqrt(zeta^2 - 1)), must also stay below the realizable corner limit.  The
    thesis's position problem sampled at 200 Hz (limit 0.5 x 628 rad/s) shaped without that
    check parks it at 648 rad/s, beyond the loop's Nyquist frequency."""
    from hydroqft.qft.design import load_design

    base = load_design("position")
    st = base.structure
    _, c_hi = st.corner_limits(base.omega)
    assert c_hi == pytest.approx(0.5 * 628.3)
    bounds = compute_bounds(base.family, list(base.specs), base.omega)
    res = shape_loop(bounds, base.nominal, st, seed=0, maxiter=60,
                     upper_frequency=st.upper(base.omega))
    poles = res.G.poles()
    poles = poles[np.abs(poles) > 1e-9]                      # the integrator is not a corner
    assert res.feasible and np.max(np.abs(poles)) <= c_hi * (1.0 + 1e-9)


# qftex1 (QFT Toolbox Example 1, docs/qft.md): P = k/((s + a)(s + b)), k in [1, 10],
# a in [1, 5], b in [20, 30]; |T| <= 1.2; |S| <= 0.02 |W_OUT| for w <= 10; |P S| <= 0.01
# for w <= 50; published G = 379 (s/42 + 1)/(s^2/247^2 + s/247 + 1)
W_OUT = TransferFunction([0.02, 0.02 * 64.0, 0.02 * 748.0, 0.02 * 2400.0], [1.0, 14.4, 169.0])
G_EX1 = TransferFunction([379.0 / 42.0, 379.0], [1.0 / 247.0 ** 2, 1.0 / 247.0, 1.0])


def _ex1_plant(k, a, b):
    return TransferFunction([k], [1.0, a + b, a * b])


def _ex1_problem(n):
    from hydroqft.qft.specs import InputDisturbance, Sensitivity

    family = PlantFamily.from_box(_ex1_plant, {"k": (1.0, 10.0), "a": (1.0, 5.0),
                                               "b": (20.0, 30.0)}, n=n,
                                  nominal={"k": 1.0, "a": 1.0, "b": 20.0})
    specs = [RobustStability(M=1.2, required_margin_db=0.0),
             Sensitivity(M=W_OUT, w_hi=10.0, required_margin_db=0.0),
             InputDisturbance(W=0.01, w_hi=50.0, required_margin_db=0.0)]
    return DesignProblem.from_parts(family, specs, [0.1, 0.5, 1.0, 2.0, 10.0, 15.0, 50.0,
                                                    100.0],
                                    {"real_zeros": 1, "complex_poles": 1,
                                     "upper_frequency": UPPER},
                                    prefilter_structure="2 real poles", dense_ratio=1.25)


def _ex1_brute_force(G, n=11):
    """Worst margin (dB) of the three specs over an n^3 family on 3000 frequencies and the
    largest closed-loop pole real part, plain numpy."""
    w = np.geomspace(1e-2, 1e4, 3000)
    s = 1j * w
    g, wo = _resp(G, s), np.abs(_resp(W_OUT, s))
    worst, max_re = np.inf, -np.inf
    for k in np.linspace(1.0, 10.0, n):
        for a in np.linspace(1.0, 5.0, n):
            for b in np.linspace(20.0, 30.0, n):
                p = k / ((s + a) * (s + b))
                S = 1.0 / (1.0 + p * g)
                m = [1.2 / np.abs(p * g * S), np.where(w <= 10.0, wo / np.abs(S), np.inf),
                     np.where(w <= 50.0, 0.01 / np.abs(p * S), np.inf)]
                worst = min(worst, min(float(np.min(20 * np.log10(x))) for x in m))
                char = np.polyadd(np.polymul([1.0, a + b, a * b], G.den_coeffs),
                                  k * np.asarray(G.num_coeffs))
                max_re = max(max_re, float(np.max(np.roots(char).real)))
    return worst, max_re


def test_qftex1_costs_no_more_than_the_published_for_every_template_and_seed():
    """Issue 25's target (HF gain ratio to the published controller <= 1.00): qftex1 on a
    5^3 template with two seeds and a 10^3 one; each design meets the specs by the brute
    force above (the published pair itself keeps 0.014 dB) and costs at most the published
    controller's high-frequency gain, the three within 1 % of each other."""
    worst_pub, re_pub = _ex1_brute_force(G_EX1)
    assert worst_pub > 0 and re_pub < 0
    w = np.geomspace(1e-2, UPPER, 4000)

    def hf(G):       # peak |G| from the nominal crossover to UPPER, dB
        g = np.abs(_resp(G, 1j * w))
        L = np.abs(_resp(_ex1_plant(1.0, 1.0, 20.0), 1j * w)) * g
        return float(20 * np.log10(g[int(np.flatnonzero(L >= 1.0)[-1]):].max()))

    gains = []
    for n, seed in ((5, 0), (5, 1), (10, 0)):
        r = design(_ex1_problem(n), seed=seed)
        worst, max_re = _ex1_brute_force(r.controller)
        assert r.ok and worst >= -1e-3 and max_re < 0
        gains.append(hf(r.controller))
    assert max(gains) <= hf(G_EX1)
    assert max(gains) - min(gains) < 20 * np.log10(1.01)


def test_a_family_too_large_for_a_denser_check_is_designed_on_half_its_grid():
    """More plants than max_adequacy_plants (here 200 for a 17 x 17 family): designed on
    the 9 x 9 half grid, every round verified on the 289 plants themselves, which give
    the verdict; the result meets the specs by brute force and costs at least 6 dB less
    than the published controller, as the full-grid designs do.  A 9 x 9 family (81
    plants, 50 allowed) whose 5 x 5 half grid proves too sparse continues on itself."""
    from hydroqft.qft.refine import RefinementSettings

    assert _family(9).coarsened().grid_counts == {"k": 5, "a": 5}
    assert _family(2).coarsened() is None

    def run(n, most):
        problem = DesignProblem.from_parts(_family(n), _specs(), FREQUENCIES, STRUCTURE,
                                           prefilter_structure="complex poles",
                                           dense_ratio=1.25)
        return design(problem, seed=0, settings=RefinementSettings(max_adequacy_plants=most))

    r = run(17, 200)
    a = r.adequacy
    assert a["designed_on"]["n_per_axis"] == {"k": 9, "a": 9} and a["refinements"] == 0
    assert a["verified_on"]["n_per_axis"] == {"k": 17, "a": 17} and a["adequate"]
    assert len(r.verification.stability.reports) == 289 and r.ok
    m_stab, m_trk, max_re = _brute_force(r.controller, r.prefilter)
    assert m_stab >= 0.0 and m_trk >= -1e-4 and max_re < 0
    assert _hf_gain_db(r.controller) <= _hf_gain_db(G_PUBLISHED) - 6.0
    sparse = run(9, 50).adequacy
    assert sparse["designed_on"]["n_per_axis"] == {"k": 9, "a": 9}
    assert sparse["refinements"] == 1
