"""Where the verification looks (:mod:`hydroqft.qft.verify_grid`): every frequency where a
spec can fail, against brute-force closed loops on dense grids far beyond the default
1e-3..1e3 rad/s; and the sampled route never standing in the continuous result."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.qft.analysis import default_verification_grid, verify
from hydroqft.qft.design import analyze, as_run, load_design
from hydroqft.qft.sampled import SampledVerification
from hydroqft.qft.specs import ControlEffort, RobustStability, Sensitivity
from hydroqft.qft.verify_grid import Lattice


def _second_order_loops(wn: float, zeta: float = 0.3, gains=(0.9, 1.0, 1.1)):
    """``L_k = g wn^2 / (s (s + 2 zeta wn))``: a sensitivity peak near ``wn`` (rad/s)."""
    return [TransferFunction([g * wn * wn], [1.0, 2.0 * zeta * wn, 0.0]) for g in gains]


def _brute_sensitivity_margin(plants, G, M, w):
    """min over plants and ``w`` of ``20 log10(M |1 + L|)`` (dB) and where (rad/s)."""
    m = np.full(w.size, np.inf)
    for P in plants:
        s = 1j * w
        L = (np.polyval(P.num_coeffs, s) / np.polyval(P.den_coeffs, s)
             * np.polyval(G.num_coeffs, s) / np.polyval(G.den_coeffs, s))
        m = np.minimum(m, 20.0 * np.log10(M * np.abs(1.0 + L)))
    i = int(np.argmin(m))
    return float(m[i]), float(w[i])


def test_lattice_continues_the_default_grid_bit_for_bit():
    lat = Lattice(1e-3, 1e3, 400)
    w = lat.points(-70, 470)
    np.testing.assert_array_equal(w[70:470], default_verification_grid())
    ratio = w[1:] / w[:-1]
    np.testing.assert_allclose(ratio, ratio[100], rtol=1e-9)
    assert lat.at(-70) == w[0] and lat.at(470) == w[-1] and lat.at(12) == w[82]
    assert lat.below(1e-4) == -67 and w[70 + lat.below(1e-4)] <= 1e-4 < w[71 + lat.below(1e-4)]


def test_sensitivity_peak_at_1400_rad_s_is_reported_at_its_true_margin():
    """The peak lies beyond the default grid's 1000 rad/s: the old grid passes the loop,
    the verifier finds the violation where a 200001-point grid to 1e6 rad/s finds it."""
    plants, G = _second_order_loops(1400.0), TransferFunction([1.0], [1.0])
    want, w_want = _brute_sensitivity_margin(plants, G, 2.0, np.geomspace(1.0, 1e6, 200001))
    assert want < -0.2 and 1300.0 < w_want < 1700.0
    res = verify(plants, G, None, [Sensitivity(M=2.0), RobustStability(M=1.4)])
    c = res["sensitivity"]
    assert not c.satisfied and not res.satisfied
    # the grid's own spacing (66.5 points per decade) is the only difference
    assert c.worst_margin_db == pytest.approx(want, abs=0.02)
    assert c.worst_frequency == pytest.approx(w_want, rel=0.02)
    assert c.omega[-1] >= 1e5 and c.omega[0] <= 1e-3
    # on the grid as it was (given, so used as it is) the peak is not seen
    old = verify(plants, G, None, [Sensitivity(M=2.0)], omega=default_verification_grid())
    assert old.satisfied and old["sensitivity"].worst_frequency == 1e3


def test_a_slow_loop_is_checked_below_the_default_grid():
    """A crossover at 1e-4 rad/s (a slow pole and an integrator) is found at its true
    margin: the grid reaches below the smallest corner."""
    plants, G = _second_order_loops(1e-4), TransferFunction([1.0], [1.0])
    want, w_want = _brute_sensitivity_margin(plants, G, 2.0, np.geomspace(1e-8, 1.0, 200001))
    res = verify(plants, G, None, [Sensitivity(M=2.0)])
    c = res["sensitivity"]
    assert not c.satisfied and c.omega[0] < 1e-5
    assert c.worst_margin_db == pytest.approx(want, abs=0.02)
    assert c.worst_frequency == pytest.approx(w_want, rel=0.02)


def test_a_spec_range_beyond_the_default_grid_is_checked():
    P, G = TransferFunction([1.0], [1.0, 1.0, 0.0]), TransferFunction([1.0], [1.0])
    res = verify([P], G, None, [Sensitivity(M=2.0, w_lo=5e3, w_hi=1e4)])
    c = res["sensitivity"]
    assert c.n_points > 10 and c.omega[0] == 5e3 and c.omega[-1] == 1e4
    want, _ = _brute_sensitivity_margin([P], G, 2.0, c.omega)
    assert c.worst_margin_db == pytest.approx(want, abs=1e-9)


def test_a_margin_still_falling_at_the_top_is_followed_until_it_fails():
    """``|G S| -> 1`` while the weight ``W = 1000/(s/100 + 1)`` falls: the spec fails from
    1e5 rad/s (``|W| = 1``) on; the corners alone would stop the grid at 1e4 rad/s,
    where the margin is still +20 dB."""
    P = TransferFunction([100.0], [1.0, 10.0])
    G = TransferFunction([1.0], [1.0])
    W = TransferFunction([1000.0], [0.01, 1.0])
    res = verify([P], G, None, [ControlEffort(W=W)])
    c = res["control_effort"]
    assert not c.satisfied and c.worst_margin_db < 0 and c.worst_frequency > 1e5
    s = 1j * c.omega
    f = 1.0 / (1.0 + 100.0 / (s + 10.0))
    np.testing.assert_allclose(c.margin_db[:, 0],
                               20 * np.log10(np.abs(1000.0 / (0.01 * s + 1.0)) / np.abs(f)),
                               rtol=1e-9, atol=1e-9)
    short = verify([P], G, None, [ControlEffort(W=W)], omega=np.geomspace(1e-3, 1e4, 400))
    assert short.satisfied


def test_force_nonlinear_continuous_design_is_reported_at_its_true_margin():
    """The continuous design() of force_nonlinear before the grid reached past 1000 rad/s
    (its G/F, from one run): all margins met on the old grid, but its sensitivity margin
    is +0.24 dB at 1410 rad/s (required 0.5), which the verifier now reports."""
    d = load_design("force_nonlinear")
    G = TransferFunction([0.002048316462263721, 0.04705530291317998, 0.17544387983467358],
                         [0.0005114153858813466, 1.0, 0.0])
    F = TransferFunction([1.0], [0.01267059417741381, 0.22512746769583786, 1.0])
    res = verify(d.family, G, F, d.specs)
    c = res["sensitivity"]
    w = np.geomspace(100.0, 1e5, 20001)
    L = d.family.templates(w) * G.freqresp(w)[:, None]
    m = 20.0 * np.log10(c.upper[0] * np.abs(1.0 + L)).min(axis=1)
    want, w_want = float(m.min()), float(w[np.argmin(m)])
    assert want == pytest.approx(0.2415, abs=0.002) and 1350 < w_want < 1450
    assert c.informative_margin_db == pytest.approx(want, abs=0.01)
    assert c.binding_frequency == pytest.approx(w_want, rel=0.02)
    assert not c.required_met and not res.margins_met
    old = verify(d.family, G, F, d.specs, omega=default_verification_grid())
    assert old.margins_met          # what the 1e-3..1e3 grid said


def _position_pair():
    d = load_design("position")
    from hydroqft.controllers.library import get

    return d, get(d.thesis_G), get(d.thesis_F)


def test_as_run_refuses_a_pole_above_nyquist_instead_of_the_continuous_result():
    d, G, F = _position_pair()
    assert d.sample_rate is not None
    wn = np.pi * d.sample_rate
    fast = G * TransferFunction([1.0], [1.0 / (1.6 * wn), 1.0])     # a pole at 1.6 x Nyquist
    res = analyze(d, fast, F)
    assert res.sampled is None and "Nyquist" in res.sampled_error
    with pytest.raises(HydroqftError, match=r"pole at .*Nyquist.*raise the sample rate") as e:
        as_run(res)
    assert "\n" not in str(e.value) and f"{1.6 * wn:.6g}" in str(e.value)
    run = as_run(analyze(d, G, F))
    assert isinstance(run, SampledVerification) and run.sample_rate == d.sample_rate
    assert "sampled loop" in repr(run)


def test_the_sampled_grid_reaches_below_a_slow_pole():
    """force_nonlinear's members have a pole at 0.0025 rad/s: the sampled check starts a
    factor 30 below it (rounded down to a decade), its top stays below Nyquist."""
    d = load_design("force_nonlinear")
    from hydroqft.controllers.library import get

    res = as_run(analyze(d, get(d.thesis_G), get(d.thesis_F)))
    c = res["stability"]
    assert c.omega[0] <= 0.0025 / 30 and c.omega[-1] < np.pi * d.sample_rate
    np.testing.assert_array_equal(
        c.omega[c.omega >= 1e-3][:5], np.geomspace(1e-3, 0.999 * np.pi * d.sample_rate,
                                                   400)[:5])
