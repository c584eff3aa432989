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
