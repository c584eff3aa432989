"""The sampled tracking check is judged to the realized prefilter's gain resolution.

Near DC the tracking band has zero width (Tu = Tl = 1), and a slow prefilter sampled
fast stores its DC gain only to ``gain_resolution()``: at 2 kHz the force design's
prefilter has ``A(1) = 1.5e-5`` and its stored gain is 1 + 6.5e-12.  The check must
neither fail such a loop on that last digit nor excuse a real violation."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from hydroqft.lti import TransferFunction
from hydroqft.lti.sampled import implementation
from hydroqft.qft import load_design
from hydroqft.qft.frontier import at_rate, parse_structure, relaxed
from hydroqft.qft.sampled import verify_sampled
from hydroqft.qft.sampled_loop import MAX_RESOLUTION_DB, tracking_resolution_db


def _exact_dc(d) -> Fraction:
    """B(1)/A(1) of the stored coefficients in exact rational arithmetic."""
    return sum(map(Fraction, d.b)) / sum(map(Fraction, d.a))


def test_gain_resolution_bounds_the_stored_and_evaluated_dc_gain_of_slow_filters():
    rng = np.random.default_rng(3)
    seen = []
    for _ in range(300):
        n = int(rng.integers(1, 4))
        poles = 10.0 ** rng.uniform(0.0, 1.5, n)            # 1-30 rad/s
        fs = float(rng.choice([500.0, 2000.0, 5000.0]))
        den = np.poly(-poles)
        F = TransferFunction([den[-1]], den)                # DC gain exactly 1
        Fd = implementation(F, fs, what="prefilter")
        rho = Fd.gain_resolution()
        stored = abs(float(_exact_dc(Fd)) - 1.0)
        w = np.array([1e-7 * fs])                           # omega T = 1e-7: warp 1e-15
        evaluated = abs(abs(Fd.freqresp(w)[0]) / abs(F.freqresp(w)[0]) - 1.0)
        assert stored <= rho and evaluated <= rho
        seen.append(max(stored, evaluated) / rho)
    # a bound, not a blanket: the worst case comes within 30x of it
    assert max(seen) > 1.0 / 30.0


def test_an_integrator_has_no_resolution_and_is_judged_at_the_cap():
    Fd = implementation(TransferFunction([1.0], [1.0, 0.0]), 1000.0, what="prefilter")
    assert Fd.gain_resolution() == np.inf
    assert tracking_resolution_db(Fd) == MAX_RESOLUTION_DB
    assert tracking_resolution_db(None) == 0.0


@pytest.fixture(scope="module")
def force_2khz():
    d = load_design("force_nonlinear")
    d = at_rate(d, 2000.0, parse_structure("1/3/1/1", d.structure))
    d = relaxed(relaxed(d, "sensitivity", 1.0), "input_disturbance", 1.0)
    G = TransferFunction([8.648465583648487e-06, 0.0014047024388216204,
                          0.04612375527336031, 0.1884984054370138],
                         [3.1467067022323412e-09, 1.3808900698295069e-05,
                          0.013002011420095182, 1.0, 0.0])
    F = TransferFunction([1.0], [0.016572660900596437, 0.25746969453290813, 1.0])
    return d, G, F


def test_a_loop_outside_the_band_only_by_the_prefilters_last_digits_is_met(force_2khz):
    d, G, F = force_2khz
    v = verify_sampled(d, G, F)
    tr = v.checks[v.names.index("tracking")]
    res = tracking_resolution_db(v.prefilter_d)
    assert -res < tr.worst_margin_db < 0.0                  # the last digits, at DC
    assert tr.worst_frequency < 1e-4
    assert tr.satisfied and v.margins_met
    assert any("within the realized prefilter's resolution" in n for n in v.notes)


def test_a_real_dc_violation_beyond_the_resolution_is_not_excused(force_2khz):
    d, G, F = force_2khz
    high = TransferFunction(
        np.asarray(F.num_coeffs) * (1.0 + 1e-6), F.den_coeffs)   # DC gain 1 + 1e-6
    v = verify_sampled(d, G, high)
    tr = v.checks[v.names.index("tracking")]
    assert tr.worst_margin_db < -MAX_RESOLUTION_DB
    assert not tr.satisfied and not v.margins_met
