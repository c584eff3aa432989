"""Tests of the Golubev-Horowitz identification (hydroqft.ident.golubev).

Records are simulated with scipy.signal.lsim from known transfer functions and
the fitted coefficients are compared with the truth.

Achieved accuracy without noise (cumulative trapezoid, O(h^2)):
first and second order ~5e-7 relative, third and fourth order ~4e-5 relative
(all asserted at 1e-4).  With white output noise of standard deviation 1 % / 5 %
of std(y) (seeded), first- and well-conditioned second-order poles are within
2 % / 6 %; for the thesis's force plant the slow pole (0.03) is within 2 % / 5 %
and the fast pole (33, whose transient lasts only ~0.03 s) within 15 % / 40 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hydroqft.errors import HydroqftError
from hydroqft.ident import GolubevEstimator
from hydroqft.ident.golubev import _simulate
from hydroqft.lti import TransferFunction

THESIS_NUM = [1.6e5]
THESIS_DEN = np.polymul([1.0, 0.03], [1.0, 33.0])


def ramp_step(t, t_rise=1.0):
    """The thesis's acceptable input: a smooth ramp-step from rest (C1 smoothstep)."""
    x = np.clip(np.asarray(t) / t_rise, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def rich_input(t, freqs, t_rise=0.5):
    """Ramp-step followed by a smoothly switched-on sum of sines (starts at rest)."""
    u = ramp_step(t, t_rise)
    env = ramp_step(np.asarray(t) - 1.0, 1.0)
    for k, f in enumerate(freqs):
        u = u + env * 0.5 * np.sin(f * t + k)
    return u


def simulate(num, den, u, t):
    _, y, _ = signal.lsim((num, den), u, t)
    return np.asarray(y, dtype=float)


def true_params(num, den):
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    return num / den[0], den / den[0]


def assert_rel(est, true, rtol):
    est = np.asarray(est, dtype=float)
    true = np.asarray(true, dtype=float)
    assert est.shape == true.shape
    rel = np.abs(est - true) / np.abs(true)
    assert np.all(rel <= rtol), f"relative errors {rel} exceed {rtol}"


def pole_errors(den_est, den_true):
    p = np.sort(np.roots(den_est).real)
    pt = np.sort(np.roots(den_true).real)
    return np.abs(p - pt) / np.abs(pt)


# ------------------------------------------------------------------ noise-free
NOISE_FREE_CASES = {
    "first_order": ([5.0], [1.0, 2.0], 0, 1, 5.0, 2000, None),
    "thesis_force_plant": (THESIS_NUM, THESIS_DEN, 0, 2, 20.0, 10000, None),
    "third_order_zero": (
        [1.0, 4.0],
        np.polymul(np.polymul([1.0, 1.0], [1.0, 2.0]), [1.0, 8.0]),
        1,
        3,
        10.0,
        5000,
        (1.3,),
    ),
    "fourth_order": (
        [2.0, 3.0, 40.0],
        np.polymul(np.polymul([1.0, 1.0], [1.0, 3.0]), [1.0, 2.0, 10.0]),
        2,
        4,
        10.0,
        5000,
        (1.3,),
    ),
}


@pytest.mark.parametrize("case", list(NOISE_FREE_CASES))
def test_noise_free_recovery(case):
    num, den, m, n, T, N, freqs = NOISE_FREE_CASES[case]
    t = np.linspace(0.0, T, N)
    u = ramp_step(t, 0.05 * T)
    if freqs is not None:
        u = u + 0.3 * np.sin(freqs[0] * t) * (t > T / 3)
    y = simulate(num, den, u, t)
    est = GolubevEstimator(m, n)
    assert est.fit(t, u, y) is est
    num_t, den_t = true_params(num, den)
    assert est.den_[0] == 1.0
    assert est.num_.shape == (m + 1,) and est.den_.shape == (n + 1,)
    assert_rel(est.den_[1:], den_t[1:], 1e-4)
    assert_rel(est.num_, num_t, 1e-4)
    assert isinstance(est.tf_, TransferFunction)
    np.testing.assert_allclose(est.tf_.num_coeffs, est.num_)
    np.testing.assert_allclose(est.tf_.den_coeffs, est.den_)
    assert est.residual_ < 1e-5
    assert est.fit_percent_ > 99.99
    assert est.n_samples_ == N


def test_init_only_stores_hyperparameters():
    est = GolubevEstimator(3, 1, form="bogus")  # no validation in __init__
    assert (est.num_order, est.den_order, est.form) == (3, 1, "bogus")
    assert not any(k.endswith("_") for k in vars(est))
    assert "GolubevEstimator(num_order=3" in repr(est)


# ----------------------------------------------------------------------- noise
NOISY_CASES = {
    # name: num, den, m, n, freqs, T, N, {pct: per-pole bound (sorted by real part)}
    "first_order": (
        [5.0],
        [1.0, 2.0],
        0,
        1,
        (1.0, 3.0, 7.0),
        20.0,
        10000,
        {0.01: [0.02], 0.05: [0.06]},
    ),
    "second_order": (
        [20.0],
        [1.0, 6.0, 5.0],
        0,
        2,
        (0.5, 2.0, 6.0),
        20.0,
        5000,
        {0.01: [0.02, 0.02], 0.05: [0.06, 0.06]},
    ),
    # poles sorted ascending: -33 (fast, poorly excited: 0.03 s transient) first, then -0.03
    "thesis_force_plant": (
        THESIS_NUM,
        THESIS_DEN,
        0,
        2,
        (0.3, 3.0, 10.0, 30.0, 60.0),
        20.0,
        10000,
        {0.01: [0.15, 0.02], 0.05: [0.40, 0.05]},
    ),
}


@pytest.mark.parametrize("pct", [0.01, 0.05])
@pytest.mark.parametrize("case", list(NOISY_CASES))
def test_noisy_recovery(case, pct):
    num, den, m, n, freqs, T, N, bounds = NOISY_CASES[case]
    t = np.linspace(0.0, T, N)
    u = rich_input(t, freqs)
    y = simulate(num, den, u, t)
    rng = np.random.default_rng(1234)
    for _ in range(5):
        yn = y + pct * np.std(y) * rng.standard_normal(y.size)
        est = GolubevEstimator(m, n).fit(t, u, yn)
        errs = pole_errors(est.den_, den)
        assert np.all(errs <= bounds[pct]), f"pole errors {errs} exceed {bounds[pct]}"
        # white noise of pct * std(y) caps the fit near 100 (1 - pct)
        assert est.fit_percent_ > 100.0 * (1.0 - 1.5 * pct)


def test_uneven_sampling():
    num, den = [1.6e5], THESIS_DEN
    rng = np.random.default_rng(7)
    N, T = 6000, 20.0
    h = T / (N - 1)
    t = np.linspace(0.0, T, N)
    t[1:-1] += rng.uniform(-0.4 * h, 0.4 * h, N - 2)
    assert np.all(np.diff(t) > 0) and np.ptp(np.diff(t)) > 0.5 * h
    u = ramp_step(t, 1.0)
    y = _simulate(num, den, u, t)  # lsim's first-order-hold algorithm, per-step expm
    est = GolubevEstimator(0, 2).fit(t, u, y)
    num_t, den_t = true_params(num, den)
    assert_rel(est.den_[1:], den_t[1:], 1e-4)
    assert_rel(est.num_, num_t, 1e-4)
    assert est.fit_percent_ > 99.99


def test_fit_many_two_records():
    num = [1.0, 4.0]
    den = np.polymul(np.polymul([1.0, 1.0], [1.0, 2.0]), [1.0, 8.0])
    t1 = np.linspace(0.0, 10.0, 6000)
    u1 = ramp_step(t1, 0.5)
    t2 = np.linspace(0.0, 8.0, 5000)
    u2 = -2.0 * ramp_step(t2, 0.3) + 0.5 * np.sin(2.0 * t2) * ramp_step(t2 - 1.0)
    recs = [(t1, u1, simulate(num, den, u1, t1)), (t2, u2, simulate(num, den, u2, t2))]
    est = GolubevEstimator(1, 3)
    assert est.fit_many(recs) is est
    num_t, den_t = true_params(num, den)
    assert_rel(est.den_[1:], den_t[1:], 1e-4)
    assert_rel(est.num_, num_t, 1e-4)
    assert est.n_samples_ == 11000
    assert est.fit_percents_.shape == (2,)
    assert np.all(est.fit_percents_ > 99.99) and est.fit_percent_ > 99.99
    # a single-record fit_many equals fit
    one = GolubevEstimator(1, 3).fit_many(recs[:1])
    ref = GolubevEstimator(1, 3).fit(*recs[0])
    np.testing.assert_allclose(one.den_, ref.den_)
    np.testing.assert_allclose(one.num_, ref.num_)


def test_uneven_simulator_matches_lsim():
    t = np.linspace(0.0, 5.0, 800)
    u = rich_input(t, (2.0, 5.0))
    num, den = [1.0, 4.0], np.polymul([1.0, 1.0], [1.0, 3.0, 9.0])
    ref = simulate(num, den, u, t)
    t2 = t.copy()
    t2[1:-1] += 1e-4 * np.sin(np.arange(1, t.size - 1))  # uneven: lsim refuses it
    with pytest.raises(ValueError, match="equally spaced"):
        signal.lsim((num, den), u, t2)
    np.testing.assert_allclose(_simulate(num, den, u, t), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_simulate(num, den, u, t2), ref, rtol=0, atol=1e-3 * np.ptp(ref))


def test_alpha_form_thesis_plant():
    t = np.linspace(0.0, 20.0, 10000)
    u = ramp_step(t, 1.0)
    y = simulate(THESIS_NUM, THESIS_DEN, u, t)
    est = GolubevEstimator(0, 2, form="alpha").fit(t, u, y)
    a1, a2, a3 = est.alphas_
    assert a2 <= a3
    assert_rel([a1, a2, a3], [1.6e5, 0.03, 33.0], 1e-4)


def test_alpha_form_complex_poles_raises():
    t = np.linspace(0.0, 10.0, 4000)
    u = ramp_step(t, 0.5)
    y = simulate([10.0], [1.0, 2.0, 10.0], u, t)
    with pytest.raises(HydroqftError, match=r'complex.*form="rational"'):
        GolubevEstimator(0, 2, form="alpha").fit(t, u, y)


def test_alpha_form_wrong_orders():
    t = np.linspace(0.0, 5.0, 1000)
    u = ramp_step(t)
    with pytest.raises(HydroqftError, match=r'form="alpha" needs num_order=0 and den_order=2'):
        GolubevEstimator(1, 2, form="alpha").fit(t, u, u)


def test_not_fitted():
    with pytest.raises(HydroqftError, match="not fitted"):
        _ = GolubevEstimator(0, 1).fit_percent_


# -------------------------------------------------------------------- bad data
def _good():
    t = np.linspace(0.0, 5.0, 1000)
    u = ramp_step(t, 0.5)
    return t, u, simulate([5.0], [1.0, 2.0], u, t)


def _with(arr, idx, val):
    a = np.array(arr, dtype=float)
    a[idx] = val
    return a


@pytest.mark.parametrize(
    ("mutate", "pattern"),
    [
        (lambda t, u, y: (_with(t, 5, np.nan), u, y), r"^t contains 1 NaN or inf"),
        (lambda t, u, y: (t, _with(u, 3, np.inf), y), r"^u contains 1 NaN or inf"),
        (lambda t, u, y: (t, u, _with(y, 7, -np.inf)), r"^y contains 1 NaN or inf"),
        (lambda t, u, y: (_with(t, 10, t[9]), u, y), r"t is not strictly increasing"),
        (lambda t, u, y: (t[::-1].copy(), u, y), r"t is not strictly increasing"),
        (lambda t, u, y: (t, u[:-1], y), r"mismatched lengths: len\(t\)=1000, len\(u\)=999"),
        (lambda t, u, y: (t[:15], u[:15], y[:15]), r"too few samples: 15 < 20"),
        (lambda t, u, y: (t, np.full_like(u, 2.0), y), r"input u is flat"),
        (lambda t, u, y: (t, u, np.zeros_like(y)), r"output y is identically zero"),
        (lambda t, u, y: (t, u.reshape(10, 100), y), r"u must be 1-D"),
    ],
)
def test_bad_data_raises(mutate, pattern):
    t, u, y = mutate(*_good())
    with pytest.raises(HydroqftError, match=pattern) as info:
        GolubevEstimator(0, 1).fit(t, u, y)
    assert isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("m", "n", "pattern"),
    [
        (2, 1, r"num_order=2 > den_order=1 gives an improper model"),
        (-1, 2, r"num_order must be >= 0, got -1"),
        (0, -2, r"den_order must be >= 0, got -2"),
        (0, 1.5, r"den_order must be an integer"),
    ],
)
def test_bad_orders_raise(m, n, pattern):
    t, u, y = _good()
    with pytest.raises(HydroqftError, match=pattern):
        GolubevEstimator(m, n).fit(t, u, y)


def test_bad_form_raises():
    t, u, y = _good()
    with pytest.raises(HydroqftError, match="form must be one of"):
        GolubevEstimator(0, 1, form="zpk").fit(t, u, y)


def test_fit_many_bad_records():
    t, u, y = _good()
    with pytest.raises(HydroqftError, match="at least one"):
        GolubevEstimator(0, 1).fit_many([])
    with pytest.raises(HydroqftError, match=r"record 1 must be a \(t, u, y\) triple"):
        GolubevEstimator(0, 1).fit_many([(t, u, y), (t, u)])
    with pytest.raises(HydroqftError, match=r"^record 1: y contains 1 NaN"):
        GolubevEstimator(0, 1).fit_many([(t, u, y), (t, u, _with(y, 0, np.nan))])


# ---------------------------------------------------------------------- predict
def _second_order_step(k, b, c, t):
    """Analytic unit-step response from rest of k / ((s + b)(s + c)), b != c."""
    return k / (b * c) * (1.0 + (b * np.exp(-c * t) - c * np.exp(-b * t)) / (c - b))


def test_predict_matches_the_analytic_step_response_of_the_fitted_model():
    t = np.linspace(0.0, 20.0, 10000)
    u = ramp_step(t, 1.0)
    est = GolubevEstimator(0, 2, form="alpha").fit(t, u, simulate(THESIS_NUM, THESIS_DEN, u, t))
    a1, a2, a3 = est.alphas_
    tq = np.linspace(0.0, 3.0, 601)
    y = est.predict(tq, np.ones_like(tq))
    ref = _second_order_step(a1, a2, a3, tq)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    # and the fitted model is the true plant, so the step is the plant's (1e-4)
    true = _second_order_step(1.6e5, 0.03, 33.0, tq)
    np.testing.assert_allclose(y, true, rtol=0, atol=1e-4 * np.max(np.abs(true)))


def test_predict_on_an_uneven_grid_is_exact_for_a_step():
    t = np.linspace(0.0, 10.0, 3000)
    u = ramp_step(t, 0.5)
    est = GolubevEstimator(0, 2, form="alpha").fit(t, u, simulate([8.0], [1.0, 5.0, 4.0], u, t))
    a1, a2, a3 = est.alphas_
    tq = np.sort(np.random.default_rng(3).uniform(0.0, 4.0, 400))
    tq[0] = 0.0
    y = est.predict(tq, np.ones_like(tq))
    ref = _second_order_step(a1, a2, a3, tq)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    assert_rel([a1, a2, a3], [8.0, 1.0, 4.0], 1e-4)


def test_predict_reproduces_the_fit_percent():
    t = np.linspace(0.0, 5.0, 2000)
    u = ramp_step(t, 0.5)
    y = simulate([3.0], [1.0, 2.0], u, t)
    est = GolubevEstimator(0, 1).fit(t, u, y + 1e-3 * np.sin(40 * t))
    ysim = est.predict(t, u)
    yy = y + 1e-3 * np.sin(40 * t)
    expect = 100 * (1 - np.linalg.norm(yy - ysim) / np.linalg.norm(yy - yy.mean()))
    assert est.fit_percent_ == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("t, u, pattern", [
    (np.linspace(0, 1, 10), np.ones(9), "mismatched lengths"),
    (np.array([0.0, 0.2, 0.2, 0.3]), np.ones(4), "not strictly increasing"),
    (np.linspace(0, 1, 5), np.array([0, 1, np.nan, 1, 1.0]), "NaN or inf"),
    (np.zeros((3, 2)), np.ones(3), "must be 1-D"),
    (np.array([0.0]), np.array([1.0]), "at least 2 samples"),
])
def test_predict_bad_input(t, u, pattern):
    tt = np.linspace(0.0, 5.0, 1000)
    est = GolubevEstimator(0, 1).fit(tt, ramp_step(tt), simulate([1.0], [1.0, 1.0],
                                                                  ramp_step(tt), tt))
    with pytest.raises(HydroqftError, match=pattern):
        est.predict(t, u)


def test_predict_not_fitted_is_one_line():
    with pytest.raises(HydroqftError, match="not fitted yet; call fit") as info:
        GolubevEstimator(0, 1).predict(np.linspace(0, 1, 5), np.ones(5))
    assert "\n" not in str(info.value)
