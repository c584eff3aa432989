"""Model inversion (4.37)-(4.52), (5.1)-(5.14): the thesis's forward "uniqueness" check."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.ident.acceptable import (
    FORCE_GAIN_RANGE,
    POSITION_GAIN_RANGE,
    force_acceptable,
    force_disturbance_acceptable,
    position_acceptable,
    position_disturbance_acceptable,
)
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.plant.inverse import (
    inverse_force,
    inverse_force_disturbance,
    inverse_position,
    inverse_position_disturbance,
    voltage_profile,
)
from hydroqft.sim.closed_loop import RigSetup, simulate

PSI = 6894.757293168361
FS = 2000.0
DURATION = 2.0
T = np.linspace(0.0, DURATION, 20001)
# two corners of Table 4.2 (p_s psi, k_e N/m, beta Pa)
PARAM_SETS = [(500.0, 30e3, 0.5e9), (1500.0, 100e3, 1.5e9)]
TOL = 0.005   # achieved: < 0.1 % of the final value (see the report)


def _params(ps, ke, beta):
    return ActuatorParameters.default().with_overrides(
        f_samp=FS, environment_damping=0.0, supply_pressure=ps * PSI,
        environment_stiffness=ke, bulk_modulus=beta)


def _forward(pr, inv, contact):
    setup = RigSetup(pr, DURATION, control="open_loop", voltage=voltage_profile(inv, 1 / FS),
                     contact_model=contact, friction=False,
                     initial_pressures=inv["initial_pressures"])
    return simulate(setup)


@pytest.mark.parametrize("ps,ke,beta", PARAM_SETS)
@pytest.mark.parametrize("k,a", [(500.0, 5.0), (1000.0, 25.0)])
def test_force_inverse_reproduces_acceptable_output(ps, ke, beta, k, a):
    pr = _params(ps, ke, beta)
    y = force_acceptable(k, a, T, order=3)
    inv = inverse_force(pr, T, *y)
    assert np.all(np.abs(inv["u"]) < pr.u_max)
    assert np.all((inv["p_i"] > pr.return_pressure) & (inv["p_i"] < pr.supply_pressure))
    res = _forward(pr, inv, "lumped")
    err = np.max(np.abs(res["f"] - np.interp(res.t, T, y[0]))) / k
    assert err < TOL


@pytest.mark.parametrize("ps,ke,beta", PARAM_SETS)
@pytest.mark.parametrize("k,a", [(0.01, 5.0), (0.05, 25.0)])
def test_position_inverse_reproduces_acceptable_output(ps, ke, beta, k, a):
    pr = _params(ps, ke, beta)
    y = position_acceptable(k, a, T, order=3)
    inv = inverse_position(pr, T, *y)
    res = _forward(pr, inv, "none")
    err = np.max(np.abs(res["x"] - np.interp(res.t, T, y[0]))) / k
    assert err < TOL


def test_third_derivative_may_be_omitted():
    pr = _params(*PARAM_SETS[0])
    y = force_acceptable(800.0, 10.0, T, order=3)
    full = inverse_force(pr, T, *y)
    approx = inverse_force(pr, T, *y[:3])
    assert np.max(np.abs(full["u"] - approx["u"])) < 1e-3 * np.max(np.abs(full["u"]))


@pytest.mark.parametrize("ps,ke,beta", PARAM_SETS)
def test_disturbance_inverses_match_quadrature(ps, ke, beta):
    # (4.52)/(5.14) with the chamber integrals done numerically (signs as in (4.51)/(5.13))
    from scipy.integrate import cumulative_trapezoid

    pr = _params(ps, ke, beta)
    for (y, dy, ddy), stiff, inv in (
            (force_disturbance_acceptable(10.0, 1.0, T), ke, inverse_force_disturbance),
            (position_disturbance_acceptable(0.5, 1.3, T), 0.0, inverse_position_disturbance)):
        scale = ke if stiff else 1.0
        x, dx, ddx = y / scale, dy / scale, ddy / scale
        vi = pr.volume_blind + pr.area_blind * x
        vo = pr.volume_rod - pr.area_rod * x
        integ = cumulative_trapezoid(beta * (pr.area_blind**2 / vi + pr.area_rod**2 / vo) * dx,
                                     T, initial=0.0)
        expect = -(integ + pr.mass * ddx + pr.viscous_damping * dx + stiff * x)
        got = inv(pr, y, dy, ddy)
        assert np.max(np.abs(got - expect)) < 1e-3 * np.max(np.abs(expect))   # trapezoid error


@pytest.mark.parametrize("gen,k,a", [(force_acceptable, FORCE_GAIN_RANGE[1], 25.0),
                                     (position_acceptable, POSITION_GAIN_RANGE[0], 5.0)])
def test_tracking_generators(gen, k, a):
    t = np.linspace(0.0, 10.0, 100001)
    y, dy, ddy, dddy = gen(k, a, t, order=3)
    assert y[0] == pytest.approx(0.0, abs=1e-12 * k)
    assert dy[0] == pytest.approx(0.0, abs=1e-12 * k)
    assert ddy[0] == pytest.approx(0.0, abs=1e-9 * k)
    assert y[-1] == pytest.approx(k, rel=1e-9)
    assert np.max(y) <= 1.06 * k    # thesis: 5 % overshoot; a = 25 actually gives 5.2 %
    assert np.all(np.abs(y[t >= 1.0] - k) <= 0.05 * k)       # 1 s settling (5 % band)
    # derivatives consistent with the value
    assert np.allclose(np.gradient(y, t)[1:-1], dy[1:-1], atol=1e-3 * np.max(np.abs(dy)))
    assert np.allclose(np.gradient(dy, t)[1:-1], ddy[1:-1], atol=1e-3 * np.max(np.abs(ddy)))
    # y''' jumps at 0+ to k * a * 50 (leading coefficient of s^3 T)
    assert dddy[1] == pytest.approx(k * a * 50.0, rel=1e-2)


def test_tracking_closed_form_first_order_limit():
    # for a -> large and the quadratic only, the closed form of a 2nd-order step
    t = np.linspace(0.0, 3.0, 3001)
    y = force_acceptable(1.0, 1e9, t)[0]
    wn, zeta = np.sqrt(50.0), 9.6 / 50.0 * np.sqrt(50.0) / 2.0
    wd = wn * np.sqrt(1 - zeta**2)
    exact = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(y - exact)) < 1e-6


def test_disturbance_generators():
    t = np.linspace(0.0, 1.0, 10001)
    f, df, _ = force_disturbance_acceptable(27.0, 1.0, t)
    assert f[0] == 0.0 and df[0] == pytest.approx(0.0, abs=1e-9)
    assert abs(f[-1]) < 1e-6 * np.max(f)                     # dissipates (final value 0)
    x, dx, _ = position_disturbance_acceptable(-1.6, 1.5, t)
    assert x[0] == 0.0 and abs(x[-1]) < 1e-6 * np.max(np.abs(x))
    assert np.allclose(np.gradient(x, t)[1:-1], dx[1:-1], atol=1e-2 * np.max(np.abs(dx)))
    with pytest.raises(ValueError):
        force_disturbance_acceptable(1.0, 1.0, t, order=3)


def _disturbance_forward(pr, det, t, contact):
    from hydroqft.sim.profiles import Profile

    setup = RigSetup(pr, float(t[-1]), control="open_loop", voltage=Profile.constant(0.0),
                     contact_model=contact, friction=False, external_force=Profile(t, det["f_bar"]),
                     initial_position=det["initial_position"],
                     initial_pressures=det["initial_pressures"])
    return simulate(setup)


T_DIST = np.linspace(0.0, 0.5, 5001)
DIST_TOL = 0.002   # achieved: < 3e-4 of the peak on these cases


@pytest.mark.parametrize("ps,ke,beta", PARAM_SETS)
@pytest.mark.parametrize("k,xi", [(0.2, 1.0), (0.2, 1.3)])
def test_force_disturbance_inverse_reproduces_output_forward(ps, ke, beta, k, xi):
    # f_bar of (4.52) as external_force, valve closed (u = 0, no dead-band needed), started
    # from the pre-disturbance equilibrium: the nonlinear model gives back f_des
    pr = _params(ps, ke, beta).with_overrides(deadband=0.0)
    y = force_disturbance_acceptable(k, xi, T_DIST)
    det = inverse_force_disturbance(pr, *y, details=True)
    assert det["valid"]
    assert np.array_equal(det["f_bar"], inverse_force_disturbance(pr, *y))
    res = _disturbance_forward(pr, det, T_DIST, "lumped")
    peak = np.max(np.abs(y[0]))
    assert peak > 5.0
    assert np.max(np.abs(res["f"] - np.interp(res.t, T_DIST, y[0]))) < DIST_TOL * peak
    # and the chamber pressures agree with the closed-chamber law used by the inverse
    assert np.allclose(res["p_i"], np.interp(res.t, T_DIST, det["p_i"]), rtol=0, atol=2e3)


@pytest.mark.parametrize("ps,ke,beta", PARAM_SETS)
@pytest.mark.parametrize("k,xi", [(0.1, 1.3), (-0.25, 1.7)])
def test_position_disturbance_inverse_reproduces_output_forward(ps, ke, beta, k, xi):
    pr = _params(ps, ke, beta).with_overrides(deadband=0.0)
    y = position_disturbance_acceptable(k, xi, T_DIST)
    det = inverse_position_disturbance(pr, *y, details=True)
    assert det["valid"]
    res = _disturbance_forward(pr, det, T_DIST, "none")
    peak = np.max(np.abs(y[0]))
    assert np.max(np.abs(res["x"] - np.interp(res.t, T_DIST, y[0]))) < DIST_TOL * peak


def test_disturbance_initial_state_matters_and_validity_flag():
    # the simulator's default start balances f_ext(0) = f_bar(0+) = -m x''(0+) statically;
    # the disturbance acts only from 0+, so that start is off (the bug of the first check)
    from hydroqft.sim.profiles import Profile

    pr = ActuatorParameters.default().with_overrides(f_samp=FS, environment_damping=0.0,
                                                     deadband=0.0)
    y = force_disturbance_acceptable(0.465, 1.0, T_DIST)        # 17 N peak, nominal set
    det = inverse_force_disturbance(pr, *y, details=True)
    assert det["f_bar"][0] == pytest.approx(-pr.mass * y[2][0] / pr.environment_stiffness)
    naive = simulate(RigSetup(pr, 0.5, control="open_loop", voltage=Profile.constant(0.0),
                              contact_model="lumped", friction=False,
                              external_force=Profile(T_DIST, det["f_bar"])))
    good = _disturbance_forward(pr, det, T_DIST, "lumped")
    ref = np.interp(good.t, T_DIST, y[0])
    assert np.max(np.abs(naive["f"] - ref)) > 0.2 * 17.0
    assert np.max(np.abs(good["f"] - ref)) < DIST_TOL * 17.0
    # the thesis's largest disturbance output needs chamber pressures below p_cav
    big = inverse_force_disturbance(pr, *force_disturbance_acceptable(27.0, 1.0, T_DIST),
                                    details=True)
    assert not big["valid"] and np.min(big["p_i"]) < pr.cavitation_pressure
