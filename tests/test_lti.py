import math

import control
import numpy as np
import pytest
from scipy import signal

from hydroqft.lti import (
    DiscreteTransferFunction,
    NormalizedForm,
    TransferFunction,
    normalized,
    tustin,
)


# Thesis controllers (Niksefat 2002)
def thesis_G():  # eq. 4.54
    return normalized(0.04, integrators=1, zeros=(3.8, 38), complex_poles=[(185.0, 1.0)])


def thesis_F():
    return normalized(1.0, poles=(6.5, 6.7))


def thesis_Tl():
    wn = math.sqrt(50.0)
    return normalized(1.0, poles=(4.8, 80.0), complex_poles=[(wn, 9.6 / (2 * wn))])


def _pad_same(x, y):
    n = max(len(x), len(y))
    return np.pad(x, (n - len(x), 0)), np.pad(y, (n - len(y), 0))


# ----------------------------------------------------------------------------- construction
def test_validation_errors():
    with pytest.raises(ValueError, match="denominator"):
        TransferFunction([1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="empty"):
        TransferFunction([1.0], [])
    with pytest.raises(ValueError, match="NaN or inf"):
        TransferFunction([np.nan], [1.0])
    with pytest.raises(ValueError, match="NaN or inf"):
        TransferFunction([1.0], [1.0, np.inf])
    with pytest.raises(ValueError, match="complex"):
        TransferFunction([1.0 + 1j], [1.0])
    with pytest.raises(ValueError, match="1-D"):
        TransferFunction([[1.0]], [1.0])


def test_leading_zeros_stripped_and_readonly():
    g = TransferFunction([0, 0, 2.0], [0, 1.0, 3.0])
    np.testing.assert_array_equal(g.num_coeffs, [2.0])
    np.testing.assert_array_equal(g.den_coeffs, [1.0, 3.0])
    with pytest.raises(ValueError):
        g.num_coeffs[0] = 5.0
    z = TransferFunction([0.0, 0.0], [1.0, 1.0])
    np.testing.assert_array_equal(z.num_coeffs, [0.0])
    assert z.dcgain() == 0.0


def test_normalized_coefficients_thesis_G():
    g = thesis_G()
    # explicit expansion: 0.04 (s/3.8+1)(s/38+1) / (s (s^2/185^2 + 2 s/185 + 1))
    num = 0.04 * np.polymul([1 / 3.8, 1], [1 / 38, 1])
    den = np.polymul([1, 0], [1 / 185**2, 2 / 185, 1])
    np.testing.assert_allclose(g.num_coeffs, num, rtol=1e-14)
    np.testing.assert_allclose(g.den_coeffs, den, rtol=1e-14)
    assert g.dcgain() == math.inf
    # velocity constant: lim s->0 s G(s) = 0.04
    assert (g * TransferFunction([1, 0], [1])).dcgain() == pytest.approx(0.04, rel=1e-14)
    s = 1e-7j
    assert (s * g(s)).real == pytest.approx(0.04, rel=1e-5)
    np.testing.assert_allclose(np.sort(g.poles().real), [-185, -185, 0], atol=1e-4)
    np.testing.assert_allclose(np.sort(g.zeros().real), [-38, -3.8], rtol=1e-12)


def test_normalized_invalid():
    with pytest.raises(ValueError):
        normalized(1.0, zeros=(0.0,))
    with pytest.raises(ValueError):
        normalized(1.0, complex_poles=[(-1.0, 0.5)])
    with pytest.raises(ValueError):
        normalized(1.0, integrators=-1)
    with pytest.raises(ValueError):
        normalized(np.nan)


def _assert_same_tf(a, b, rtol=1e-9):
    na, nb = _pad_same(a.num_coeffs, b.num_coeffs)
    da, db = _pad_same(a.den_coeffs, b.den_coeffs)
    np.testing.assert_allclose(na, nb, rtol=rtol, atol=rtol * np.max(np.abs(nb)))
    np.testing.assert_allclose(da, db, rtol=rtol, atol=rtol * np.max(np.abs(db)))


def test_to_normalized_round_trip_G_zeta_one():
    g = thesis_G()
    nf = g.to_normalized()
    assert isinstance(nf, NormalizedForm)
    assert nf.gain == pytest.approx(0.04, rel=1e-14)
    assert nf.integrators == 1 and nf.differentiators == 0
    np.testing.assert_allclose(nf.zeros, [3.8, 38], rtol=1e-12)
    # documented choice: zeta = 1 pair comes back as a repeated real pole
    assert nf.complex_poles == ()
    np.testing.assert_allclose(nf.poles, [185.0, 185.0], rtol=1e-10)
    _assert_same_tf(normalized(**nf.as_dict()), g, rtol=1e-10)
    _assert_same_tf(nf.to_transfer_function(), g, rtol=1e-10)
    assert str(g) == "0.04 (s/3.8 + 1)(s/38 + 1) / [s (s/185 + 1)^2]"


def test_to_normalized_round_trip_F_and_Tl():
    f = thesis_F()
    nf = f.to_normalized()
    assert nf.gain == pytest.approx(1.0)
    np.testing.assert_allclose(nf.poles, [6.5, 6.7], rtol=1e-12)
    assert str(f) == "1 / [(s/6.5 + 1)(s/6.7 + 1)]"
    _assert_same_tf(normalized(**nf.as_dict()), f)

    tl = thesis_Tl()
    # thesis writes the quadratic as s^2/50 + 9.6 s/50 + 1
    np.testing.assert_allclose(
        tl.den_coeffs,
        np.polymul(np.polymul([1 / 4.8, 1], [1 / 80, 1]), [1 / 50, 9.6 / 50, 1]),
        rtol=1e-14,
    )
    nt = tl.to_normalized()
    np.testing.assert_allclose(nt.poles, [4.8, 80.0], rtol=1e-12)
    assert len(nt.complex_poles) == 1
    wn, zeta = nt.complex_poles[0]
    assert wn == pytest.approx(math.sqrt(50.0), rel=1e-12)
    assert zeta == pytest.approx(9.6 / (2 * math.sqrt(50.0)), rel=1e-12)
    _assert_same_tf(normalized(**nt.as_dict()), tl)
    assert "(s^2/7.07107^2 + 2*0.678823/7.07107 s + 1)" in str(tl)


def test_to_normalized_rhp_origin_and_triple_root():
    g = normalized(
        -3.0,
        zeros=(-2.0,),
        complex_zeros=[(10.0, 0.0), (5.0, -0.2)],
        differentiators=2,
        poles=(1.0, 1.0, 1.0),
        complex_poles=[(30.0, 0.3)],
    )
    nf = g.to_normalized()
    assert nf.gain == pytest.approx(-3.0)
    assert nf.differentiators == 2 and nf.integrators == 0
    np.testing.assert_allclose(nf.zeros, [-2.0], rtol=1e-12)
    np.testing.assert_allclose(nf.poles, [1.0, 1.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(nf.complex_zeros, [(5.0, -0.2), (10.0, 0.0)], atol=1e-12)
    np.testing.assert_allclose(nf.complex_poles, [(30.0, 0.3)], rtol=1e-12)
    _assert_same_tf(normalized(**nf.as_dict()), g)
    s = str(g)
    assert s.startswith("-3 s^2 (-s/2 + 1)")
    assert "(s/1 + 1)^3" in s and "(s^2/5^2 - 2*0.2/5 s + 1)" in s
    # net origin roots: s/s cancels
    assert TransferFunction([1.0, 0.0], [1.0, 0.0, 0.0]).to_normalized().integrators == 1
    assert str(normalized(2.0, integrators=1)) == "2 / s"
    assert str(TransferFunction([0.0], [1.0])) == "0"


# ----------------------------------------------------------------------------- evaluation
def test_evaluate_freqresp_against_control():
    g = thesis_G() * thesis_F()
    w = np.logspace(-2, 4, 200)
    ref = control.frequency_response(g.to_control(), w).complex.ravel()
    np.testing.assert_allclose(g.freqresp(w), ref, rtol=1e-12)
    assert np.iscomplexobj(g(2.0))
    assert g(np.array([1j, 2j])).shape == (2,)


def test_dcgain_and_properness():
    f = thesis_F()
    assert f.dcgain() == pytest.approx(1.0)
    assert f.is_proper and f.is_strictly_proper
    lead = normalized(2.0, zeros=(1.0,), poles=(10.0,))
    assert lead.is_proper and not lead.is_strictly_proper
    pd = TransferFunction([1.0, 1.0], [1.0])
    assert not pd.is_proper
    assert TransferFunction([-1.0], [1.0, 0.0]).dcgain() == -math.inf
    assert TransferFunction([1.0, 0.0], [1.0, 1.0]).dcgain() == 0.0


def test_algebra_and_feedback():
    g = thesis_G()
    f = thesis_F()
    w = np.logspace(-1, 3, 50)
    jw = 1j * w
    np.testing.assert_allclose((g * f)(jw), g(jw) * f(jw), rtol=1e-12)
    np.testing.assert_allclose((g * 3)(jw), 3 * g(jw), rtol=1e-14)
    np.testing.assert_allclose((3 * g)(jw), 3 * g(jw), rtol=1e-14)
    np.testing.assert_allclose((g + f)(jw), g(jw) + f(jw), rtol=1e-12)
    np.testing.assert_allclose((g - 1)(jw), g(jw) - 1, rtol=1e-12)
    np.testing.assert_allclose((g / f)(jw), g(jw) / f(jw), rtol=1e-12)
    np.testing.assert_allclose((1 / f)(jw), 1 / f(jw), rtol=1e-12)
    plant = normalized(50.0, integrators=1, poles=(100.0,))
    loop = g * plant
    cl = loop.feedback()
    np.testing.assert_allclose(cl(jw), loop(jw) / (1 + loop(jw)), rtol=1e-12)
    ref = control.feedback(loop.to_control(), 1)
    np.testing.assert_allclose(
        cl(jw), control.frequency_response(ref, w).complex.ravel(), rtol=1e-10
    )
    h = normalized(1.0, poles=(5.0,))
    cl2 = g.feedback(h)
    np.testing.assert_allclose(cl2(jw), g(jw) / (1 + g(jw) * h(jw)), rtol=1e-12)
    assert cl.dcgain() == pytest.approx(1.0)
    assert g.isclose(TransferFunction(2 * g.num_coeffs, 2 * g.den_coeffs))
    assert not g.isclose(f)


def test_control_round_trip_and_errors():
    g = thesis_G()
    gc = g.to_control()
    assert isinstance(gc, control.TransferFunction)
    back = TransferFunction.from_control(gc)
    _assert_same_tf(back, g, rtol=1e-14)
    back_ss = TransferFunction.from_control(control.ss(thesis_F().to_control()))
    assert back_ss.isclose(thesis_F(), rtol=1e-8)
    with pytest.raises(ValueError, match="SISO"):
        TransferFunction.from_control(control.tf([[[1], [1]]], [[[1, 1], [1, 2]]]))
    with pytest.raises(ValueError, match="discrete"):
        TransferFunction.from_control(control.tf([1], [1, -0.5], 0.1))
    with pytest.raises(TypeError):
        TransferFunction.from_control("nope")


# ----------------------------------------------------------------------------- step
def test_step_first_and_second_order():
    tau = 0.3
    t = np.linspace(0, 3, 3001)
    y = TransferFunction([1.0], [tau, 1.0]).step(t)
    np.testing.assert_allclose(y, 1 - np.exp(-t / tau), atol=1e-12)
    zeta, wn = 0.4, 5.0
    g2 = normalized(1.0, complex_poles=[(wn, zeta)])
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    ref = 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)
    np.testing.assert_allclose(g2.step(t), ref, atol=1e-12)


def test_step_nonuniform_negative_times_and_biproper():
    g = normalized(2.0, zeros=(1.0,), poles=(10.0,))  # 2 (s+1)/(s/10+1)*... biproper
    t = np.array([-1.0, -0.1, 0.0, 0.05, 0.2, 0.21, 1.5])
    y = g.step(t)
    # analytic: 2 * (s/1+1)/(s/10+1) = 20 (s+1)/(s+10); step: 2 + 18 exp(-10 t)
    tp = np.clip(t, 0, None)
    ref = np.where(t >= 0, 2.0 + 18.0 * np.exp(-10.0 * tp), 0.0)
    np.testing.assert_allclose(y, ref, atol=1e-12)
    # uniform grid not starting at zero agrees with the analytic too
    tu = np.linspace(0.5, 1.0, 51)
    np.testing.assert_allclose(g.step(tu), 2.0 + 18.0 * np.exp(-10.0 * tu), atol=1e-12)
    np.testing.assert_allclose(TransferFunction([3.0], [2.0]).step(tu), 1.5)
    with pytest.raises(ValueError, match="improper"):
        TransferFunction([1.0, 0.0], [1.0]).step(tu)
    with pytest.raises(ValueError):
        g.step(np.array([0.0, 1.0, 0.5]))


def test_step_matches_control_for_thesis_closed_loop():
    plant = normalized(50.0, integrators=1, poles=(100.0,))
    t = np.linspace(0, 2, 2001)
    cl = (thesis_G() * plant).feedback() * thesis_F()
    ref = control.step_response(cl.to_control(), t).outputs
    np.testing.assert_allclose(cl.step(t), ref, atol=1e-9)


# ----------------------------------------------------------------------------- Tustin
@pytest.mark.parametrize("fs", [100.0, 1000.0, 5000.0])
@pytest.mark.parametrize("name", ["G", "F", "Tl", "lead"])
def test_tustin_vs_scipy_and_control(fs, name):
    tf = {
        "G": thesis_G(),
        "F": thesis_F(),
        "Tl": thesis_Tl(),
        "lead": normalized(3.0, zeros=(2.0,), poles=(40.0,)),
    }[name]
    d = tustin(tf, fs)
    assert d.a[0] == 1.0 and d.b.size == d.a.size
    assert d.dt == pytest.approx(1.0 / fs)
    nd, dd, _ = signal.cont2discrete((tf.num_coeffs, tf.den_coeffs), 1.0 / fs, method="bilinear")
    nd = np.ravel(nd)
    nd, dd = nd / dd[0], dd / dd[0]
    np.testing.assert_allclose(d.a, dd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.b, nd, rtol=0, atol=1e-12 * max(1, np.max(np.abs(nd))))
    cd = control.sample_system(tf.to_control(), 1.0 / fs, method="tustin")
    num_c, den_c = control.tfdata(cd)
    num_c, den_c = np.ravel(num_c[0][0]), np.ravel(den_c[0][0])
    num_c, den_c = _pad_same(num_c / den_c[0], den_c / den_c[0])
    np.testing.assert_allclose(d.a, den_c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.b, num_c, rtol=0, atol=1e-12 * max(1, np.max(np.abs(num_c))))


@pytest.mark.parametrize("wp", [5.0, 185.0, 1500.0])
def test_tustin_prewarp_vs_control(wp):
    fs = 1000.0
    tf = thesis_G() * thesis_F()
    d = tustin(tf, fs, prewarp=wp)
    cd = control.sample_system(tf.to_control(), 1.0 / fs, method="tustin", prewarp_frequency=wp)
    num_c, den_c = control.tfdata(cd)
    num_c, den_c = np.ravel(num_c[0][0]), np.ravel(den_c[0][0])
    num_c, den_c = _pad_same(num_c / den_c[0], den_c / den_c[0])
    np.testing.assert_allclose(d.a, den_c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.b, num_c, rtol=0, atol=1e-12)
    # exact match at the prewarp frequency (up to coefficient rounding near z = 1)
    np.testing.assert_allclose(d.freqresp([wp]), tf.freqresp([wp]), rtol=1e-7)


def test_tustin_errors():
    with pytest.raises(ValueError, match="proper"):
        tustin(TransferFunction([1.0, 0.0], [1.0]), 100.0)
    with pytest.raises(ValueError, match="prewarp"):
        tustin(thesis_F(), 100.0, prewarp=400.0)
    with pytest.raises(ValueError, match="fs"):
        tustin(thesis_F(), 0.0)


def test_discrete_freqresp_low_frequency_matches_continuous():
    fs = 1000.0
    for tf in (thesis_F(), thesis_Tl(), thesis_G() * thesis_F()):
        d = tustin(tf, fs)
        w = np.logspace(-1, 1, 20)
        np.testing.assert_allclose(d.freqresp(w), tf.freqresp(w), rtol=1e-4)
        # Against python-control's evaluation of the same coefficients.  Far below the
        # poles both evaluate the direct-form polynomials near their roots (poles
        # clustered near z = 1 at 1 kHz) and differ by ~1e-6; mid-band ~1e-8.
        wm = np.logspace(1, 3, 30)
        ref = control.frequency_response(d.to_control(), wm).complex.ravel()
        np.testing.assert_allclose(d.freqresp(wm), ref, rtol=1e-7)
    d = tustin(thesis_F(), fs)
    assert d.dcgain() == pytest.approx(1.0, rel=1e-10)
    assert tustin(thesis_G(), fs).dcgain() == math.inf
    np.testing.assert_allclose(d(np.exp(1j * 0.3 * d.dt)), d.freqresp(0.3), rtol=1e-14)


# ----------------------------------------------------------------------------- discrete TF
def test_discrete_normalisation_and_validation():
    d = DiscreteTransferFunction([2.0, 1.0], [2.0, -1.0, 0.5], 0.01)
    np.testing.assert_array_equal(d.a, [1.0, -0.5, 0.25])
    np.testing.assert_array_equal(d.b, [1.0, 0.5, 0.0])
    assert d.order == 2 and d.sample_rate == pytest.approx(100.0)
    with pytest.raises(ValueError, match="a\\[0\\]"):
        DiscreteTransferFunction([1.0], [0.0, 1.0], 0.01)
    with pytest.raises(ValueError, match="dt"):
        DiscreteTransferFunction([1.0], [1.0], 0.0)
    with pytest.raises(ValueError, match="NaN"):
        DiscreteTransferFunction([np.nan], [1.0], 0.1)
    back = DiscreteTransferFunction.from_control(d.to_control())
    np.testing.assert_allclose(back.b, d.b)
    np.testing.assert_allclose(back.a, d.a)
    assert back.dt == d.dt
    with pytest.raises(ValueError, match="discrete"):
        DiscreteTransferFunction.from_control(control.tf([1], [1, 1]))


def test_simulate_matches_lfilter():
    rng = np.random.default_rng(0)
    e = rng.standard_normal(2000)
    # lfilter sums (z + b e) - a y, the realization (b e - a y) + z: equal to rounding,
    # which the poles near z = 1 amplify.  The 4th-order Tl at 1 kHz (B(1)/A(1) good to
    # ~1e-8, see the class docstring) differs by 7.9e-11 on outputs of 0.067 (1.2e-9
    # relative); the others by < 2e-14.
    for tf, tol in ((thesis_G(), 1e-12), (thesis_F(), 1e-12), (thesis_Tl(), 2e-9),
                    (normalized(2.0, zeros=(3.0,), poles=(9.0,)), 1e-12)):
        d = tustin(tf, 1000.0)
        ref = signal.lfilter(d.b, d.a, e)
        y = d.simulate(e)
        np.testing.assert_allclose(y, ref, rtol=0, atol=tol * max(1, np.max(np.abs(ref))))
        zi = rng.standard_normal(d.order)
        ref2, zf_ref = signal.lfilter(d.b, d.a, e, zi=zi)
        y2, zf = d.simulate(e, zi=zi, return_state=True)
        scale = max(1, np.max(np.abs(ref2)), np.max(np.abs(zf_ref)))
        np.testing.assert_allclose(y2, ref2, rtol=0, atol=10 * tol * scale)
        np.testing.assert_allclose(zf, zf_ref, rtol=0, atol=10 * tol * scale)
    static = DiscreteTransferFunction([3.0], [1.0], 0.1)
    np.testing.assert_allclose(static.simulate([1.0, 2.0]), [3.0, 6.0])
    with pytest.raises(ValueError, match="zi"):
        tustin(thesis_F(), 100.0).simulate(e, zi=[0.0])


def test_df2t_recursion_written_out():
    """The documented recursion, spelled out, against simulate()."""
    d = tustin(thesis_Tl(), 200.0)
    b, a, n = d.b, d.a, d.order
    rng = np.random.default_rng(1)
    e = rng.standard_normal(300)
    z = rng.standard_normal(n)
    y_ref = np.empty_like(e)
    zz = z.copy()
    for k, ek in enumerate(e):
        yk = b[0] * ek + zz[0]
        new = np.empty(n)
        for i in range(1, n):
            new[i - 1] = b[i] * ek - a[i] * yk + zz[i]  # float order of the rig's kernel
        new[n - 1] = b[n] * ek - a[n] * yk
        zz = new
        y_ref[k] = yk
    np.testing.assert_array_equal(d.simulate(e, zi=z), y_ref)


@pytest.mark.parametrize("fs", [500.0, 1000.0, 2000.0, 10000.0])
def test_bumpless_state_holds_output(fs):
    filters = (
        thesis_G(),
        thesis_G() * thesis_F(),
        normalized(2.0, integrators=1),
        normalized(1.5, integrators=2, zeros=(1.0, 2.0), poles=(50.0,)),
    )
    for tf in filters:
        d = tustin(tf, fs)
        assert d.has_unit_pole
        assert np.sum(d.a) == 0.0  # integrator poles stored exactly at z = 1
        for y0 in (0.0, 0.37, -12.5, 1e5 / 3):
            zi = d.bumpless_state(y0)
            e = np.zeros(5000)
            y = d.simulate(e, zi=zi)
            np.testing.assert_allclose(y, y0, rtol=0, atol=1e-12 * max(1.0, abs(y0)))
            # exact fixed point of the float recursion: bit-for-bit constant
            assert np.all(y == y[0])
            # a fixed point of the rig's float order; lfilter's order holds it to rounding
            y_lf, zf = signal.lfilter(d.b, d.a, e, zi=zi)
            np.testing.assert_allclose(y_lf, y, rtol=0, atol=1e-12 * max(1.0, abs(y0)))
            _, zf_own = d.simulate(e, zi=zi, return_state=True)
            np.testing.assert_array_equal(zf_own, zi)
    with pytest.raises(ValueError, match="z = 1"):
        tustin(thesis_F(), fs).bumpless_state(1.0)


def test_bumpless_transfer_continues_smoothly():
    """Switching in a PI controller with bumpless_state keeps the output continuous."""
    d = tustin(normalized(2.0, integrators=1, zeros=(5.0,)), 1000.0)
    u_prev = 0.6
    zi = d.bumpless_state(u_prev)
    y = d.simulate(np.full(10, 1e-3), zi=zi)
    # first output = u_prev + b0 * e  (no jump beyond the proportional part)
    assert y[0] == pytest.approx(u_prev + d.b[0] * 1e-3, abs=1e-15)


def test_dc_state_and_steady_state():
    for tf in (thesis_F(), thesis_Tl(), normalized(2.0, zeros=(3.0,), poles=(9.0,))):
        d = tustin(tf, 1000.0)
        x0 = 0.8
        zi = d.dc_state(x0)
        y = d.simulate(np.full(1000, x0), zi=zi)
        np.testing.assert_allclose(y, d.dcgain() * x0, rtol=0, atol=1e-12)
        # DC gain B(1)/A(1) of the direct form is ill-conditioned for poles near z = 1
        # (A(1) ~ 1e-8 for the 4th-order Tl at 1 kHz), hence the loose tolerance.
        np.testing.assert_allclose(y, tf.dcgain() * x0, rtol=1e-6)
        # consistent with scipy's lfilter_zi (scaled by the input level)
        np.testing.assert_allclose(zi, signal.lfilter_zi(d.b, d.a) * x0, atol=1e-12)
    with pytest.raises(ValueError, match="z = 1"):
        tustin(thesis_G(), 1000.0).dc_state(1.0)
    # a non-integrating filter with A(1) ~ 1e-12 is still not treated as integrating
    d10k = tustin(thesis_Tl(), 10000.0)
    assert 0 < abs(np.sum(d10k.a)) < 1e-10
    assert not d10k.has_unit_pole
    y = d10k.simulate(np.full(200, 0.5), zi=d10k.dc_state(0.5))
    np.testing.assert_allclose(y, 0.5, rtol=1e-3)
    # scipy's (rounded) Tustin of the integrating G is recognised as integrating
    nd, dd, _ = signal.cont2discrete((thesis_G().num_coeffs, thesis_G().den_coeffs), 1e-3,
                                     method="bilinear")
    assert DiscreteTransferFunction(np.ravel(nd), dd, 1e-3).has_unit_pole
    d = tustin(thesis_F(), 1000.0)
    with pytest.raises(ValueError, match="stationary"):
        d.steady_state(1.0, 5.0)
    np.testing.assert_allclose(d.steady_state(1.0, d.dcgain()), d.dc_state(1.0), atol=1e-15)
