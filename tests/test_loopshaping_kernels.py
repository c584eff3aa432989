"""The loop shaper's compiled candidate evaluation against plain numpy references."""

import numpy as np
import pytest

from hydroqft.qft import _kernels as K
from hydroqft.qft.loopshaping import ControllerStructure


def _reference_routh(c):
    """Stability of a real polynomial from its roots (open left half plane)."""
    return bool(np.all(np.roots(c).real < 0))


def test_routh_code_agrees_with_the_roots_on_random_polynomials():
    rng = np.random.default_rng(3)
    disagree = undecided = 0
    for _ in range(20000):
        deg = int(rng.integers(1, 9))
        if rng.random() < 0.5:          # stable by construction half of the time
            roots = -np.abs(rng.normal(size=deg)) * 10.0 ** rng.uniform(-1, 3, deg)
            roots = roots.astype(complex)
            if deg >= 2 and rng.random() < 0.5:
                roots[1] = np.conj(roots[0]) + 0.0j
                roots[0] = roots[0] + 1j * abs(roots[0])
                roots[1] = np.conj(roots[0])
            c = np.real(np.poly(roots)) * rng.uniform(0.1, 10.0)
        else:
            c = rng.normal(size=deg + 1)
        code = K.routh_code(np.ascontiguousarray(c, dtype=float))
        if code == -1:
            undecided += 1
            continue
        if bool(code) != _reference_routh(c):
            # a root within round-off of the imaginary axis may go either way
            if np.min(np.abs(np.roots(c).real)) > 1e-9 * np.max(np.abs(np.roots(c))):
                disagree += 1
    assert disagree == 0
    assert undecided < 20


def test_routh_code_simple_cases():
    assert K.routh_code(np.array([1.0, 3.0, 2.0])) == 1          # (s+1)(s+2)
    assert K.routh_code(np.array([-1.0, -3.0, -2.0])) == 1       # sign of the polynomial
    assert K.routh_code(np.array([1.0, -1.0, 2.0])) == 0
    assert K.routh_code(np.array([1.0, 0.0, 4.0])) == 0          # roots on the axis
    # s^3 + s^2 + 4 s + 4 = (s + 1)(s^2 + 4): a zero pivot, left undecided
    assert K.routh_code(np.array([1.0, 1.0, 4.0, 4.0])) == -1
    # s^3 + 6 s^2 + k s + 6: stable iff k > 1 (Routh)
    assert K.routh_code(np.array([1.0, 6.0, 1.5, 6.0])) == 1
    assert K.routh_code(np.array([1.0, 6.0, 0.5, 6.0])) == 0


@pytest.mark.parametrize("shape", [dict(integrators=1, real_zeros=2, real_poles=1,
                                        complex_poles=1),
                                   dict(integrators=0, real_zeros=1, complex_poles=2),
                                   dict(integrators=2, real_zeros=0, real_poles=2)])
def test_controller_coefficients_equal_the_structure(shape):
    st = ControllerStructure(**shape)
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = np.concatenate([rng.uniform(-2, 3, 1 + st.real_zeros + st.real_poles
                                        + st.complex_poles),
                            rng.uniform(0.2, 1.5, st.complex_poles)])
        num, den = K.controller_coefficients(x, st.real_zeros, st.real_poles,
                                             st.complex_poles, st.integrators)
        rn, rd = st.coefficients(x)
        np.testing.assert_allclose(num, rn, rtol=1e-14, atol=0)
        np.testing.assert_allclose(den, rd, rtol=1e-14, atol=0)
        G = st.build(x)
        s = 1j * np.array([0.3, 7.0, 90.0])
        np.testing.assert_allclose(np.polyval(num, s) / np.polyval(den, s), G.freqresp(
            np.imag(s)), rtol=1e-9)


def _frozen(a):
    """``a`` read-only, as the loop shaper hands the plant, bounds and phases to
    :func:`~hydroqft.qft._kernels.loop_population` (so the call below has the signature
    that the design compiles, found in numba's cache, instead of compiling another)."""
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def test_loop_candidate_cost_band_and_polynomial_against_numpy():
    """:func:`~hydroqft.qft._kernels.loop_candidate` through the compiled population loop
    the loop shaper calls (a stable candidate and an unstable one): the exact-check points
    are every point again, so ``G`` is compared everywhere; the characteristic polynomial
    through Routh's verdict and, for the unstable one, its largest root."""
    x_bad = np.array([1.2, 0.5, 1.7, 1.4, 2.7, 0.6])      # an unstable loop
    x = x_bad.copy()
    x[0] = 0.3                            # 10^-0.9 times the gain: stable
    pn, pd = np.array([20.0]), np.array([1.0, 4.0, 0.0])      # P0 = 20/(s (s + 4))
    w_om = np.array([0.5, 2.0, 10.0])
    w_band = np.geomspace(1.0, 1000.0, 160)
    s_all = 1j * np.concatenate([w_om, w_band])
    p0 = np.polyval(pn, 1j * w_om) / np.polyval(pd, 1j * w_om)
    p0_band = np.abs(np.polyval(pn, 1j * w_band) / np.polyval(pd, 1j * w_band))
    # a bound set that allows everything above -100 dB at every phase: margin = x + 100
    phases = np.linspace(-360.0, 0.0, 73)
    lo = np.full((3, 73, 1), -100.0)
    hi = np.full((3, 73, 1), np.inf)
    cnt = np.ones((3, 73), dtype=np.int64)
    m, max_re, hf, rms, last, g_all = K.loop_population(
        np.ascontiguousarray(np.stack([x, x_bad], axis=1)), 2, 1, 1, 1, _frozen(pn),
        _frozen(pd), np.concatenate([s_all, s_all]), 3, 160, p0, _frozen(lo), _frozen(hi),
        _frozen(cnt), _frozen(phases), np.arange(3, dtype=np.int64), p0_band, -200.0)
    for c, xc in enumerate((x, x_bad)):
        num, den = K.controller_coefficients(xc, 2, 1, 1, 1)
        ref_char = np.polyadd(np.convolve(pd, den), np.convolve(pn, num))
        stable = _reference_routh(ref_char)
        assert stable is (c == 0)
        if stable:
            assert max_re[c] == -1.0                  # Routh: stable
        else:
            assert max_re[c] == pytest.approx(np.roots(ref_char).real.max(), rel=1e-9)
        gr = np.polyval(num, s_all) / np.polyval(den, s_all)
        np.testing.assert_allclose(g_all[c], gr, rtol=1e-13)
        L = p0 * gr[:3]
        np.testing.assert_allclose(m[c], 20 * np.log10(np.abs(L)) + 100.0, rtol=1e-12)
        gb = np.abs(gr[3:])
        i = int(np.flatnonzero(p0_band * gb >= 1.0)[-1])
        assert last[c] == i
        assert hf[c] == pytest.approx(20 * np.log10(gb[i:].max()), rel=1e-12)
        assert rms[c] == pytest.approx(10 * np.log10(np.mean(gb[i:] ** 2)), rel=1e-12)


@pytest.mark.parametrize("nz, npole, nc", [(0, 2, 0), (1, 2, 0), (0, 0, 1), (1, 2, 1)])
def test_prefilter_score_equals_the_numpy_score(nz, npole, nc):
    from hydroqft.qft.prefilter import CENTERING_WEIGHT, _fdb

    rng = np.random.default_rng(nz + 3 * npole + 7 * nc)
    w = np.geomspace(0.01, 300.0, 800)
    for _ in range(40):
        x = np.concatenate([rng.uniform(-1.0, 2.5, nz + npole + nc),
                            rng.uniform(0.4, 1.2, nc)])
        lo = rng.uniform(-20.0, 0.0, w.size)
        hi = lo + rng.uniform(0.0, 10.0, w.size)
        wide = (hi - lo) > 3.0
        f = _fdb(w, x, nz, nc)
        m = np.minimum(f - lo, hi - f)
        ref = np.min(m) + (CENTERING_WEIGHT * np.min(m[wide]) if wide.any() else 0.0)
        got = K.prefilter_score(w, x, nz, nc, lo, hi, wide, CENTERING_WEIGHT)
        assert got == pytest.approx(ref, rel=1e-10, abs=1e-10)


def test_overdamped_pair_is_damped_down_into_the_band():
    from hydroqft.qft.loopshaping import _pairs_in_band

    st = ControllerStructure(integrators=1, real_zeros=1, complex_poles=2)
    c_hi = 314.159
    # pair 1: wn = 200, zeta 1.5 -> fast pole 524 > c_hi: cut; pair 2: wn = 50, zeta 0.7
    x = np.array([0.0, 1.0, np.log10(200.0), np.log10(50.0), 1.5, 0.7])
    y = _pairs_in_band(x, 2, 2, c_hi)
    assert y[5] == 0.7 and np.array_equal(y[:4], x[:4])
    r = c_hi / 200.0
    assert y[4] == pytest.approx(0.5 * (r + 1 / r))
    poles = st.build(y).poles()
    assert np.max(np.abs(poles)) == pytest.approx(c_hi, rel=1e-6)   # right at the limit
    # already inside: unchanged
    np.testing.assert_array_equal(_pairs_in_band(y, 2, 2, c_hi), y)
