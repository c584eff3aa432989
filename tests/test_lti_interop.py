"""python-control interop of hydroqft.lti.TransferFunction, c2d and the ZOH/FOH helpers.

References are independent: analytic closed-loop poles and first-order sampled
models, scipy.signal's step response and discretization, our own polynomial
evaluation for python-control's Bode data.
"""

from __future__ import annotations

import math
import pickle
import re
from pathlib import Path

import control
import matplotlib
import numpy as np
import pytest
from scipy import signal

from hydroqft.errors import HydroqftError
from hydroqft.lti import (
    DiscreteTransferFunction,
    TransferFunction,
    as_transfer_function,
    c2d,
    foh_matrices,
    is_control_system,
    normalized,
    tustin,
    zoh_matrices,
)

matplotlib.use("Agg")

W = np.logspace(-1, 3, 60)


def thesis_G() -> TransferFunction:
    """Thesis eq. 4.54 controller."""
    return normalized(0.04, integrators=1, zeros=(3.8, 38), complex_poles=[(185, 1.0)])


def plant() -> TransferFunction:
    return TransferFunction([2e5], [1.0, 40.02, 0.8])


# ----------------------------------------------------------------- it is a control system
def test_is_a_python_control_transfer_function():
    G = thesis_G()
    assert isinstance(G, control.TransferFunction)
    assert is_control_system(G) and is_control_system(control.tf([1], [1, 1]))
    assert not is_control_system(3.0)
    assert G.isctime(strict=True) and G.issiso()
    num, den = control.tfdata(G)            # python-control's nested-list convention
    np.testing.assert_array_equal(num[0][0], G.num_coeffs)
    np.testing.assert_array_equal(den[0][0], G.den_coeffs)
    assert str(G) == "0.04 (s/3.8 + 1)(s/38 + 1) / [s (s/185 + 1)^2]"


def test_control_bode_matches_our_evaluation():
    G = thesis_G()
    h = G.freqresp(W)
    # magnitudes and phases python-control computes and plots
    fr = control.frequency_response(G, W)
    np.testing.assert_allclose(fr.magnitude, np.abs(h), rtol=1e-14)
    np.testing.assert_allclose(fr.phase, np.unwrap(np.angle(h)), rtol=1e-12)
    cp = control.bode_plot(G, W)
    mag_line, phase_line = cp.lines[0, 0][0], cp.lines[1, 0][0]
    np.testing.assert_allclose(mag_line.get_xdata(), W)
    np.testing.assert_allclose(mag_line.get_ydata(), np.abs(h), rtol=1e-14)
    np.testing.assert_allclose(phase_line.get_ydata(), np.degrees(np.unwrap(np.angle(h))),
                               rtol=1e-12)
    matplotlib.pyplot.close("all")
    with pytest.warns(FutureWarning):      # python-control's own deprecation, not ours
        mag, phase, omega = control.bode(G, W, plot=False)
    np.testing.assert_allclose(mag, np.abs(h), rtol=1e-14)


def test_control_feedback_closed_loop_poles_are_analytic():
    K, a = 400.0, 10.0
    G = TransferFunction([K], [1.0])
    P = TransferFunction([1.0], [1.0, a, 0.0])             # 1 / (s (s + a))
    T = control.feedback(G * P)
    assert isinstance(T, TransferFunction)
    # s^2 + a s + K = 0  ->  s = -a/2 +- j sqrt(K - a^2/4)
    wd = math.sqrt(K - a * a / 4)
    expected = np.array([-a / 2 + 1j * wd, -a / 2 - 1j * wd])
    np.testing.assert_allclose(np.sort_complex(T.poles()), np.sort_complex(expected), rtol=1e-14)
    np.testing.assert_allclose(np.sort_complex(control.poles(T)), np.sort_complex(expected),
                               rtol=1e-14)
    # feedback with python-control on either side
    T2 = control.feedback(control.tf([K], [1]), P)
    np.testing.assert_allclose(np.sort_complex(control.poles(T2)), np.sort_complex(expected),
                               rtol=1e-14)
    T3 = G.feedback(control.tf([1.0], [1.0, a, 0.0]))       # K s (s + a) / (s^2 + a s + K)
    assert isinstance(T3, TransferFunction)
    assert T3.isclose(TransferFunction([K, K * a, 0.0], [1.0, a, K]))
    assert T.dcgain() == 1.0


def test_control_step_response_matches_scipy():
    L = thesis_G() * plant()
    T = control.feedback(L)
    t = np.linspace(0.0, 0.3, 3001)
    ctrl = control.step_response(T, t)
    _, ref = signal.step((T.num_coeffs, T.den_coeffs), T=t)
    np.testing.assert_allclose(ctrl.outputs, ref, rtol=1e-7, atol=1e-9)
    # our own step() is scipy.signal.step bit for bit on a uniform grid from 0
    assert np.array_equal(T.step(t), ref)


def test_algebra_both_ways_with_control_objects():
    G = thesis_G()
    C = control.tf([1.0, 2.0], [1.0, 5.0])
    s = 1j * W
    c = (s + 2) / (s + 5)
    for res in (G * C, C * G):
        assert isinstance(res, TransferFunction)
        np.testing.assert_allclose(res.freqresp(W), G.freqresp(W) * c, rtol=1e-13)
    for res, ref in ((G + C, G.freqresp(W) + c), (C + G, G.freqresp(W) + c),
                     (G - C, G.freqresp(W) - c), (C - G, c - G.freqresp(W)),
                     (G / C, G.freqresp(W) / c), (C / G, c / G.freqresp(W))):
        assert isinstance(res, TransferFunction)
        np.testing.assert_allclose(res.freqresp(W), ref, rtol=1e-12)
    # state space: python-control's operator and result types
    S = control.ss(C)
    assert isinstance(S * G, control.StateSpace)
    np.testing.assert_allclose(control.frequency_response(S * G, W).complex,
                               G.freqresp(W) * c, rtol=1e-9)
    # discrete python-control systems do not mix with a continuous one
    with pytest.raises(ValueError):
        G * control.tf([1.0], [1.0, -0.5], 0.01)
    # powers and minimal realizations come back as hydroqft transfer functions
    assert isinstance(G**2, TransferFunction) and (G**2).isclose(G * G)
    m = control.minreal(G * TransferFunction([1.0, 7.0], [1.0, 7.0]), verbose=False)
    assert isinstance(m, TransferFunction) and m.isclose(G, rtol=1e-9)


def test_margins_ss_and_c2d_of_python_control_accept_it():
    L = thesis_G() * plant()
    gm, pm, wcg, wcp = control.margin(L)
    h = L.freqresp(np.array([wcp]))[0]
    assert abs(h) == pytest.approx(1.0, rel=1e-6)
    assert pm == pytest.approx(180 + math.degrees(np.angle(h)), rel=1e-6)
    S = control.ss(thesis_G())
    np.testing.assert_allclose(control.frequency_response(S, W).complex, thesis_G().freqresp(W),
                               rtol=1e-9)
    d = control.c2d(thesis_G(), 1 / 200, "tustin")
    ours = tustin(thesis_G(), 200.0)
    num, den = control.tfdata(d)
    np.testing.assert_allclose(num[0][0] / den[0][0][0], ours.b, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(den[0][0] / den[0][0][0], ours.a, rtol=1e-10)


def test_conversions_and_pickle():
    G = thesis_G()
    plain = G.to_control()
    assert type(plain) is control.TransferFunction
    back = TransferFunction.from_control(plain)
    np.testing.assert_array_equal(back.num_coeffs, G.num_coeffs)
    assert as_transfer_function(control.ss(plant()), "P").isclose(plant(), rtol=1e-9)
    with pytest.raises(HydroqftError, match="P"):
        as_transfer_function("1/s", "P")
    g2 = pickle.loads(pickle.dumps(G))
    assert isinstance(g2, TransferFunction) and np.array_equal(g2.den_coeffs, G.den_coeffs)
    with pytest.raises(ValueError):
        g2.num_coeffs[0] = 1.0                 # still read-only after a round trip


# ----------------------------------------------------------------- c2d
def test_c2d_tustin_is_the_simulator_tustin():
    G = thesis_G()
    d, ref = c2d(G, 1 / 200), tustin(G, 200.0)
    assert isinstance(d, DiscreteTransferFunction) and d.dt == 1 / 200
    assert np.array_equal(d.b, ref.b) and np.array_equal(d.a, ref.a)
    p = c2d(G, 1 / 200, prewarp=100.0)
    q = tustin(G, 200.0, prewarp=100.0)
    assert np.array_equal(p.b, q.b) and np.array_equal(p.a, q.a)
    # a python-control system is accepted as well
    assert np.array_equal(c2d(G.to_control(), 1 / 200).b, ref.b)


def test_c2d_zoh_first_order_is_analytic_and_matches_scipy():
    a, T = 10.0, 0.01
    d = c2d(TransferFunction([a], [1.0, a]), T, method="zoh")
    e = math.exp(-a * T)
    np.testing.assert_allclose(d.a, [1.0, -e], rtol=1e-15)
    np.testing.assert_allclose(d.b, [0.0, 1.0 - e], rtol=1e-13, atol=1e-17)
    P = TransferFunction([2e5], [1.0, 40.02, 0.8, 0.0])
    dz = c2d(P, 0.005, method="zoh")
    nd, dd, _ = signal.cont2discrete((P.num_coeffs, P.den_coeffs), 0.005, method="zoh")
    assert np.array_equal(dz.b, nd[0]) and np.array_equal(dz.a, dd)
    static = c2d(3.0, 0.1, method="zoh")
    assert np.array_equal(static.b, [3.0]) and np.array_equal(static.a, [1.0])


@pytest.mark.parametrize("kwargs, match", [
    ({"method": "bilinear"}, "unknown method 'bilinear'; use one of tustin, zoh, foh, matched"),
    ({"method": "zoh", "prewarp": 10.0}, "prewarp applies to method='tustin' only"),
    ({"prewarp": 1e4}, "prewarp must be in"),
])
def test_c2d_refuses_bad_options(kwargs, match):
    with pytest.raises(HydroqftError, match=match):
        c2d(thesis_G(), 1 / 200, **kwargs)


def test_c2d_refuses_bad_systems_and_periods():
    with pytest.raises(HydroqftError, match="improper"):
        c2d(TransferFunction([1.0, 0.0], [1.0]), 0.01)
    for dt in (0.0, -1.0, math.nan, True, "0.01"):
        with pytest.raises(HydroqftError, match="dt"):
            c2d(thesis_G(), dt)


# ----------------------------------------------------------------- the block-expm helpers
def test_zoh_matrices_first_order_analytic():
    a, T = 3.0, 0.2
    Ad, Bd = zoh_matrices([[-a]], [[a]], T)
    assert Ad.shape == (1, 1) and Bd.shape == (1, 1)
    assert Ad[0, 0] == pytest.approx(math.exp(-a * T), rel=1e-15)
    assert Bd[0, 0] == pytest.approx(1 - math.exp(-a * T), rel=1e-14)
    # a stack of intervals gives one pair per interval
    Ts = np.array([0.1, 0.2, 0.5])
    Ads, Bds = zoh_matrices([[-a]], [a], Ts)
    np.testing.assert_allclose(Ads[:, 0, 0], np.exp(-a * Ts), rtol=1e-14)
    np.testing.assert_allclose(Bds[:, 0, 0], 1 - np.exp(-a * Ts), rtol=1e-14)


def test_foh_matrices_first_order_analytic():
    # x' = -a x + a u with u linear between samples:
    # B1 = 1 - (1 - e)/(aT), B0 = (1 - e)/(aT) - e, e = exp(-aT)
    a, T = 3.0, 0.2
    e = math.exp(-a * T)
    Ad, B0, B1 = foh_matrices([[-a]], [[a]], T)
    assert Ad[0, 0] == pytest.approx(e, rel=1e-15)
    assert B1[0, 0] == pytest.approx(1 - (1 - e) / (a * T), rel=1e-13)
    assert B0[0, 0] == pytest.approx((1 - e) / (a * T) - e, rel=1e-13)
    # exact for a ramp input: x(t) = t - (1 - exp(-a t))/a from rest
    t = np.linspace(0.0, 1.0, 6)
    x = 0.0
    for k in range(t.size - 1):
        x = Ad[0, 0] * x + B0[0, 0] * t[k] + B1[0, 0] * t[k + 1]
    assert x == pytest.approx(1.0 - (1 - math.exp(-a)) / a, rel=1e-13)


def test_hold_helpers_refuse_bad_shapes():
    with pytest.raises(ValueError, match="square"):
        zoh_matrices([[1.0, 2.0]], [[1.0]], 0.1)
    with pytest.raises(ValueError, match="rows"):
        zoh_matrices([[1.0]], [[1.0], [2.0]], 0.1)
    with pytest.raises(ValueError, match=">= 0"):
        foh_matrices([[1.0]], [[1.0]], -0.1)


def test_docs_lti_examples_run():
    text = (Path(__file__).resolve().parents[1] / "docs" / "lti.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2
    for block in blocks:
        namespace: dict = {}
        exec(block, namespace)  # noqa: S102 - the documentation's own examples
    assert isinstance(namespace["Ad"], np.ndarray)
    matplotlib.pyplot.close("all")


# --------------------------------------------------------------------------- discretize
def _same(d1, d2):
    np.testing.assert_array_equal(d1.b, d2.b)
    np.testing.assert_array_equal(d1.a, d2.a)
    assert d1.dt == d2.dt


def test_discretize_is_the_old_entry_points_bit_for_bit():
    from hydroqft.lti import discretize, implementation, tustin, zoh

    G, P = thesis_G(), TransferFunction([3.0e4], [1.0, 40.0, 900.0])
    for fs in (200.0, 1000.0, 333.0):
        _same(discretize(G, fs), tustin(G, fs))
        _same(discretize(G, fs), implementation(G, fs))
        _same(discretize(G, fs, prewarp=50.0), tustin(G, fs, prewarp=50.0))
        _same(discretize(P, fs, "zoh"), c2d(P, 1.0 / fs, method="zoh"))
        for tau in (0.0, 0.3 / fs, 1.0 / fs, 2.4 / fs):
            _same(discretize(P, fs, "zoh", delay=tau), zoh(P, 1.0 / fs, tau))
    # and the hold is scipy's
    nd, dd, _ = signal.cont2discrete((P.num_coeffs, P.den_coeffs), 1 / 200.0, method="zoh")
    d = discretize(P, 200.0, "zoh")
    np.testing.assert_array_equal(d.b, np.ravel(nd))
    np.testing.assert_array_equal(d.a, dd)


@pytest.mark.parametrize("tf", [TransferFunction([3.0e4], [1.0, 40.0, 900.0]),
                                TransferFunction([2.0, 5.0], [1.0, 3.0, 0.0]),
                                TransferFunction([1.0, 2.0, 7.0], [1.0, 9.0, 20.0])])
def test_discretize_foh_against_scipy(tf):
    from hydroqft.lti import discretize

    dt = 1 / 200.0
    nd, dd, _ = signal.cont2discrete((tf.num_coeffs, tf.den_coeffs), dt, method="foh")
    d = discretize(tf, 200.0, "foh")
    nd = np.ravel(nd) / dd[0]
    np.testing.assert_allclose(d.a, dd / dd[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(d.b, nd[: d.b.size], rtol=0, atol=1e-13 * np.max(np.abs(nd)))
    # a ramp input is reproduced exactly at the samples (the hold is linear in between)
    t = np.arange(60) * dt
    y_c = control.forced_response(tf.to_control(), t, 0.5 * t).outputs
    y_d = d.simulate(0.5 * t)
    np.testing.assert_allclose(y_d, y_c, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(y_c))))


def test_discretize_matched():
    from hydroqft.lti import discretize

    fs, dt = 200.0, 1 / 200.0
    # no zeros at infinity, no origin roots: python-control's matched map, to rounding
    bip = TransferFunction([2.0, 6.0], [1.0, 9.0])
    ref = control.sample_system(bip.to_control(), dt, method="matched")
    num_c, den_c = (np.ravel(v[0][0]) for v in control.tfdata(ref))
    d = discretize(bip, fs, "matched")
    np.testing.assert_allclose(d.a, den_c / den_c[0], rtol=1e-14)
    np.testing.assert_allclose(d.b, num_c / den_c[0], rtol=1e-13)
    # strictly proper with an integrator: poles e^{pT}, z = 1 exactly, infinite zeros
    # to z = -1, and the rest's DC gain kept: H_d(z) (z-1)/T -> k at z = 1
    tf = TransferFunction([500.0], [1.0, 30.0, 0.0])          # 500 / (s (s + 30))
    d = discretize(tf, fs, "matched")
    np.testing.assert_allclose(np.sort(d.poles().real), np.sort([math.exp(-30 * dt), 1.0]),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.zeros(), [-1.0, -1.0], atol=1e-6)   # a double root
    z1 = 1.0 + 1e-7
    np.testing.assert_allclose(d(z1) * (z1 - 1.0) / dt, 500.0 / 30.0, rtol=1e-6)
    # low frequencies follow the continuous system
    w = np.array([0.5, 2.0, 5.0])
    np.testing.assert_allclose(d.freqresp(w), tf.freqresp(w), rtol=3e-2)


def test_discretize_refuses_bad_options():
    from hydroqft.lti import discretize

    with pytest.raises(HydroqftError, match="delay applies to method='zoh' only"):
        discretize(thesis_G(), 200.0, delay=0.001)
    with pytest.raises(HydroqftError, match="prewarp applies to method='tustin' only"):
        discretize(thesis_G(), 200.0, "foh", prewarp=10.0)
    with pytest.raises(HydroqftError, match="unknown method 'euler'"):
        discretize(thesis_G(), 200.0, "euler")
    for fs in (0.0, -5.0, math.nan, True, "200"):
        with pytest.raises(HydroqftError, match="sample rate"):
            discretize(thesis_G(), fs)
