"""Sampled-data QFT: ZOH plant with delay, w-plane, implemented controller, sampled loop."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from scipy import signal

from hydroqft.errors import ConfigError, HydroqftError
from hydroqft.lti import (
    TransferFunction,
    implementation,
    normalized,
    tustin,
    w_plane,
    zoh,
)
from hydroqft.qft.analysis import verify
from hydroqft.qft.design import Design, analyze, load_design
from hydroqft.qft.design_file import DATA_DIR
from hydroqft.qft.sampled import (
    dewarp,
    realizable_band,
    verify_sampled,
    w_plane_problem,
    warp,
)
from hydroqft.qft.specs import RobustStability, Sensitivity

FS = 200.0
T = 1.0 / FS


# ------------------------------------------------------------------ ZOH and w-plane
def test_zoh_first_order_matches_the_analytic_discrete_pole_and_gain():
    a = 30.0
    d = zoh(TransferFunction([a], [1.0, a]), T)
    e = np.exp(-a * T)
    np.testing.assert_allclose(d.poles(), [e], rtol=1e-14)
    np.testing.assert_allclose(d.b, [0.0, 1.0 - e], atol=1e-15)
    np.testing.assert_allclose(d.a, [1.0, -e], rtol=1e-14)
    assert d.dcgain() == pytest.approx(1.0, rel=1e-12)


def test_zoh_fractional_delay_first_order_analytic():
    # u[k-1] acts for tau, u[k] for T - tau: x+ = e x + (e^{-a(T-tau)} - e) u[k-1]
    # + (1 - e^{-a(T-tau)}) u[k]
    a, tau = 30.0, 0.3 * T
    d = zoh(TransferFunction([a], [1.0, a]), T, delay=tau)
    e, e1 = np.exp(-a * T), np.exp(-a * (T - tau))
    np.testing.assert_allclose(d.b, [0.0, 1.0 - e1, e1 - e], atol=1e-14)
    np.testing.assert_allclose(d.a, [1.0, -e, 0.0], atol=1e-14)
    # a whole number of samples is a factor z^-N
    d2 = zoh(TransferFunction([a], [1.0, a]), T, delay=2 * T)
    np.testing.assert_allclose(d2.b, [0.0, 0.0, 0.0, 1.0 - e], atol=1e-15)


def test_w_plane_is_the_inverse_of_tustin_and_matches_on_the_warped_axis():
    P = TransferFunction([1.7e4], np.polymul([1.0, 0.02], [1.0, 30.0]))
    d = zoh(P, T)
    Pw = w_plane(d)
    back = tustin(Pw, FS)
    np.testing.assert_allclose(back.b, d.b, atol=1e-14)
    np.testing.assert_allclose(back.a, d.a, atol=1e-14)
    w = np.array([0.5, 10.0, 100.0, 400.0, 620.0])
    np.testing.assert_allclose(Pw.freqresp(warp(w, FS)), d.freqresp(w), rtol=1e-9)
    np.testing.assert_allclose(dewarp(warp(w, FS), FS), w, rtol=1e-12)
    # ZOH of a 2nd-order plant: the w-plane zero of the hold at w = 2/T (non-minimum phase)
    assert np.min(np.abs(Pw.zeros() - 2.0 / T)) < 1e-6 * (2.0 / T)


def _brute_force_response(P: TransferFunction, w: float, n_periods: int = 10,
                          delay_steps: int = 0) -> complex:
    """Sampled response of P behind a ZOH to u[k] = cos(w k T), by simulating P finely
    (``delay_steps`` of T/50: the held input reaches the plant that much later).  At least
    8 s, the second half fitted: P's slowest pole (5 rad/s) leaves e^-20 of the transient
    there."""
    n = int(max(n_periods * 2 * np.pi / w, 8.0) / T) + 1       # >= 8 s: transient gone
    k = np.arange(n)
    u = np.cos(w * k * T)
    sub = 50
    t = np.arange(n * sub) * (T / sub)
    held = np.concatenate([np.zeros(delay_steps), np.repeat(u, sub)])[: n * sub]
    y = signal.lsim((P.num_coeffs, P.den_coeffs), held, t, interp=False)[1][::sub]
    tail = k > n // 2           # steady state: fit a cos + b sin
    A = np.column_stack([np.cos(w * k[tail] * T), np.sin(w * k[tail] * T)])
    c, s = np.linalg.lstsq(A, y[tail], rcond=None)[0]
    return complex(c, -s)


def test_sampled_loop_response_matches_a_brute_force_simulation():
    P = TransferFunction([2.5e3], [1.0, 25.0, 100.0])
    G = normalized(2.0, zeros=(20.0,), poles=(150.0,))
    w = np.array([5.0, 40.0, 150.0])
    prob = Design.from_parts([P], [Sensitivity(M=10.0)], [1.0, 10.0], {"real_zeros": 0},
                             sample_rate=FS)
    res = verify_sampled(prob, G, omega=w)
    S = res.checks[0].magnitude[:, 0]
    gd = implementation(G, FS)
    for i, wi in enumerate(w):
        pd = _brute_force_response(P, wi)
        g = complex(gd.freqresp(wi))
        assert S[i] == pytest.approx(abs(1.0 / (1.0 + g * pd)), rel=1e-5)
    # and the discrete controller's response is the continuous G at the warped frequency
    np.testing.assert_allclose(gd.freqresp(w), G.freqresp(warp(w, FS)), rtol=1e-10)


# ------------------------------------------------------------------ implementation
def test_a_pole_beyond_nyquist_is_refused_with_one_line():
    G = normalized(0.05, integrators=1, zeros=(3.8,), poles=(1666.0,))
    with pytest.raises(HydroqftError) as exc:
        implementation(G, FS)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "-1666" in msg and "628.319" in msg and "314.159" in msg
    from hydroqft.controllers.c_export import LoopDesign, discrete_coefficients, export_c

    with pytest.raises(HydroqftError, match="Nyquist"):
        discrete_coefficients(G, FS)
    with pytest.raises(HydroqftError, match="g_force pole at -1666"):
        export_c("/nonexistent/never", position=LoopDesign(normalized(1.0, poles=(10.0,))),
                 force=LoopDesign(G))
    # below Nyquist: plain Tustin
    ok = normalized(0.05, integrators=1, poles=(600.0,))
    d = implementation(ok, FS)
    np.testing.assert_array_equal(d.a, tustin(ok, FS).a)


def test_rig_refuses_a_pole_beyond_nyquist():
    from hydroqft.errors import ScenarioError
    from hydroqft.sim.closed_loop import prepare
    from hydroqft.sim.scenario import load_scenario

    setup = load_scenario("table6.1").runs[0][1]
    bad = normalized(0.05, integrators=1, poles=(1666.0,))
    with pytest.raises(ScenarioError, match="force controller pole at -1666"):
        prepare(dataclasses.replace(setup, controllers=dataclasses.replace(
            setup.controllers, force=bad)))


# ------------------------------------------------------------------ stability
def test_continuous_stable_but_sampled_unstable_loop_is_reported_unstable():
    P = TransferFunction([1.0], [1.0, 1.0, 0.0])            # 1/(s(s+1))
    G = TransferFunction([2000.0], [1.0])                   # high gain
    prob = Design.from_parts([P], [RobustStability(M=1e6)], [1.0], {}, sample_rate=FS)
    cont = verify(prob.family, G, None, prob.specs)
    assert cont.stability.stable                             # 2nd order: always stable
    res = verify_sampled(prob, G)
    assert not res.stability.stable and not res.ok
    assert not res.nominal.stable
    # independent check: z-poles of the ZOH loop from python-control
    import control

    Pd = control.c2d(control.tf([1.0], [1.0, 1.0, 0.0]), T, method="zoh")
    cl = control.feedback(2000.0 * Pd, 1)
    rmax = np.max(np.abs(control.poles(cl)))
    assert rmax > 1.0
    assert np.max(np.abs(res.stability.reports[0].poles)) == pytest.approx(rmax, rel=1e-8)
    assert res.stability.reports[0].max_real_part == pytest.approx(np.log(rmax) / T,
                                                                   rel=1e-8)
    # a low gain is stable in both
    low = verify_sampled(prob, TransferFunction([5.0], [1.0]))
    assert low.stability.stable


# ------------------------------------------------------------------ design files
def _file(tmp_path, loop: str):
    text = (DATA_DIR / "position.toml").read_text()
    text = re.sub(r"\[loop\].*?\n\n", "", text, flags=re.S)   # the shipped [loop] table
    p = tmp_path / "pos.toml"
    p.write_text(text + "\n" + loop)
    return p


def test_loop_table_and_defaults(tmp_path):
    d = load_design("position")
    assert d.sample_rate == 200.0 and d.delay == 0.0        # the rig's f_samp, no delay
    # the rate is the rig's f_samp: a file may state it only to have it checked
    from hydroqft.params import ActuatorParameters

    fast = ActuatorParameters.default().with_overrides(f_samp="1 kHz")
    stated = _file(tmp_path, '[loop]\nsample_rate = "1 kHz"\ndelay = "1 ms"\n')
    d = load_design(stated, rig=fast)
    assert d.sample_rate == 1000.0 and d.delay == pytest.approx(1e-3)
    with pytest.raises(ConfigError, match=r"loop.sample_rate: 1000 Hz differs from the rig's "
                                          r"f_samp 200 Hz"):
        load_design(stated)
    assert load_design("position", rig=fast).sample_rate == 1000.0
    d = load_design(_file(tmp_path, "[loop]\nsample_rate = 0\n"))
    assert d.sample_rate is None and not d.sampled
    with pytest.raises(ConfigError, match="delay needs a sampled loop"):
        load_design(_file(tmp_path, '[loop]\nsample_rate = 0\ndelay = "1 ms"\n'))
    with pytest.raises(ConfigError, match="sample_rate"):
        load_design(_file(tmp_path, '[loop]\nsample_rate = "-5 Hz"\n'))
    # the Python route: continuous by default, "rig" for the rig's f_samp
    P = TransferFunction([1.0], [1.0, 1.0])
    assert Design.from_parts([P], [Sensitivity(M=2.0)], [1.0], {}).sample_rate is None
    with pytest.warns(DeprecationWarning, match="built-in default actuator"):
        assert Design.from_parts([P], [Sensitivity(M=2.0)], [1.0], {},
                                 sample_rate="rig").sample_rate == 200.0
    with pytest.raises(HydroqftError, match="delay"):
        Design.from_parts([P], [Sensitivity(M=2.0)], [1.0], {}, sample_rate=FS, delay=-1.0)


def test_w_plane_problem_drops_frequencies_above_nyquist_with_a_note():
    d = load_design("force_nonlinear")
    dw, notes = w_plane_problem(d)
    assert any("700, 1000 rad/s" in n and "dropped" in n for n in notes)
    assert np.all(dw.extra_omega > 0) and dw.sample_rate is None
    np.testing.assert_allclose(dw.omega, warp(d.omega[d.omega < np.pi * FS], FS))
    assert realizable_band(d) == pytest.approx(0.5 * np.pi * FS)
    lo, hi = dw.structure.corner_limits(dw.omega)
    assert hi == pytest.approx(0.5 * np.pi * FS)
    # weights are read at the true frequency: the w-plane tracking bound equals Tu(j w)
    sp = dw.tracking
    w = np.array([3.0, 37.0, 200.0])
    np.testing.assert_allclose(sp.weight(warp(w, FS)), d.tracking.weight(w), rtol=1e-12)


def test_analyze_keeps_its_keys_and_adds_the_sampled_loop():
    res = analyze("position").to_json()
    for key in ("design", "source", "controller", "prefilter", "nominal_stable",
                "family_stable", "satisfied", "ok", "specs"):
        assert key in res
    s = res["sampled"]
    assert [x["name"] for x in s["specs"]] == [x["name"] for x in res["specs"]]
    lp = s["loop"]
    assert lp["sample_rate_hz"] == 200.0 and lp["nyquist_rad_s"] == pytest.approx(628.3185)
    G = implementation(analyze("position").controller, FS)
    assert lp["controller_d"]["b"] == [float(v) for v in G.b]
    # the thesis's (5.20) on the sampled loop: its stability margin is worse than the
    # continuous one (the hold's phase lag near crossover)
    cont = {x["name"]: x["worst_margin_db"] for x in res["specs"]}
    samp = {x["name"]: x["worst_margin_db"] for x in s["specs"]}
    assert samp["stability"] < cont["stability"] < 0


# ------------------------------------------------------------------ export = verified
def _c_arrays(text: str, name: str) -> tuple[list[float], list[float]]:
    out = []
    for part in ("b", "a"):
        m = re.search(rf"{name}_{part}\[\d+\] = \{{([^}}]*)\}};", text)
        out.append([float(v) for v in m.group(1).split(",")])
    return out[0], out[1]


def test_c_export_coefficients_equal_the_verified_and_the_rig_ones(tmp_path):
    from hydroqft.controllers.c_export import LoopDesign, export_c
    from hydroqft.controllers.library import get
    from hydroqft.sim.closed_loop import Controllers, prepare
    from hydroqft.sim.scenario import load_scenario

    pos, force = load_design("position"), load_design("force_nonlinear")
    vp = verify_sampled(pos, get("G_5.20"), get("F_5.21"))
    vf = verify_sampled(force, get("G_4.54"), get("F_4.55"))
    export_c(tmp_path / "c", position=LoopDesign(vp.controller, vp.prefilter),
             force=LoopDesign(vf.controller, vf.prefilter), sample_rate=FS)
    text = (tmp_path / "c" / "hqft_controllers.c").read_text()
    setup = load_scenario("table6.1").runs[0][1]
    setup = dataclasses.replace(setup, controllers=Controllers(
        position=vp.controller, position_prefilter=vp.prefilter, force=vf.controller,
        force_prefilter=vf.prefilter))
    run = prepare(setup)
    # the rig's slots: position, force, position prefilter, force prefilter
    for slot, (name, d) in enumerate((("g_pos", vp.controller_d), ("g_force", vf.controller_d),
                                      ("f_pos", vp.prefilter_d), ("f_force", vf.prefilter_d))):
        b, a = _c_arrays(text, name)
        assert b == [float(v) for v in d.b] and a == [float(v) for v in d.a], name
        n = int(run.cn[slot])
        assert list(run.cb[slot][: n + 1]) == b and list(run.ca[slot][: n + 1]) == a, name


def test_a_given_controller_beyond_the_band_is_analyzed_but_not_ok():
    # 400 rad/s: below Nyquist (628), beyond the band (314); analysis reports, with a note
    d = load_design("position")
    G = normalized(470.0, integrators=1, zeros=(2.9, 38.0), complex_poles=((400.0, 0.7),))
    res = analyze(d, G=G)
    s = res.sampled
    assert s is not None and not s.in_band and not s.ok
    assert any("pole at 400 rad/s lies beyond the realizable band 314.1" in n for n in s.notes)
    assert res.to_json()["sampled"]["loop"]["in_band"] is False
    # at or above Nyquist: the sampled entry holds the one-line refusal
    bad = analyze(d, G=normalized(470.0, integrators=1, zeros=(2.9,), poles=(700.0,)))
    assert bad.sampled is None and "at or above the Nyquist frequency" in bad.sampled_error
    assert bad.to_json()["sampled"] == {"error": bad.sampled_error}


def test_computation_delay_matches_a_brute_force_simulation_and_costs_phase():
    P = TransferFunction([2.5e3], [1.0, 25.0, 100.0])
    tau = 0.3 * T                                  # 15 of the 50 sub-steps
    d = zoh(P, T, delay=tau)
    for w in (5.0, 40.0, 150.0):
        ref = _brute_force_response(P, w, delay_steps=15)
        assert complex(d.freqresp(w)) == pytest.approx(ref, rel=1e-5)
    # the delay's phase: about -w tau against the undelayed hold, same magnitude trend
    w = 40.0
    extra = np.angle(d.freqresp(w) / zoh(P, T).freqresp(w))
    assert extra == pytest.approx(-w * tau, rel=0.02)
    # on the sampled loop it costs stability margin (measured: -2.75 -> -6.83 dB), and a
    # higher gain that is stable without the delay (k = 5) is unstable with it
    G = normalized(2.0, integrators=1, zeros=(10.0,))
    base = Design.from_parts([P], [RobustStability(M=1.4)], [1.0], {}, sample_rate=FS)
    late = Design.from_parts([P], [RobustStability(M=1.4)], [1.0], {}, sample_rate=FS,
                             delay=2 * T)
    m0 = verify_sampled(base, G).checks[0].worst_margin_db
    m1 = verify_sampled(late, G).checks[0].worst_margin_db
    assert m1 < m0 - 3.0
    hot = normalized(5.0, integrators=1, zeros=(10.0,))
    assert verify_sampled(base, hot).stability.stable
    assert not verify_sampled(late, hot).stability.stable


@pytest.mark.parametrize("k", [1, 2, 3])
def test_a_repeated_corner_at_the_band_top_is_inside_the_band(k):
    """A k-fold pole exactly at the realizable band's top comes back from the polynomial's
    roots scattered by about eps^(1/k); it is inside the band, and one 1 % above is not."""
    from hydroqft.lti import normalized
    from hydroqft.qft.sampled import corner_notes

    band = 0.5 * np.pi * 200.0
    at = normalized(0.03, 1, zeros=(6.0, 30.0), poles=(band,) * k)
    assert corner_notes(at, band) == []
    above = normalized(0.03, 1, zeros=(6.0, 30.0), poles=(1.01 * band,) * k)
    notes = corner_notes(above, band)
    assert len(notes) == k and all("beyond the realizable band 314.2" in n for n in notes)
