"""Leakage physics (cross-piston C_ip, servovalve null leakage K_p0) against independent
references: the analytic steady state of a piston stalled against the spring, the
steady velocity under a constant valve opening, a finite-difference linearization of the
nonlinear right-hand side, and the default (zero) leakage leaving the model unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import fsolve

from hydroqft import ActuatorParameters
from hydroqft.plant import layout as L
from hydroqft.plant import linearized as lin
from hydroqft.plant.model import derivatives
from hydroqft.sim.closed_loop import RigSetup, simulate
from hydroqft.sim.profiles import Profile

C_IP = 2e-12     # m^3/(Pa s)
K_P0 = 1e-12     # m^3/(Pa s)


def orifice(k: float, dp: float, dp_tr: float) -> float:
    """Regularized orifice law q = k dp / (dp^2 + dp_tr^2)^(1/4) (written out here)."""
    return k * dp / (dp * dp + dp_tr * dp_tr) ** 0.25


@pytest.fixture(scope="module")
def leaky() -> ActuatorParameters:
    """Thesis rig, no dead-band, no friction scatter, ideal sensors, with both leakages."""
    return ActuatorParameters.default().with_overrides(
        deadband=0.0, C_ip=C_IP, K_p0=K_P0, f_bits=0, sigma_x=0.0, sigma_f=0.0, enc_res=0.0)


def open_loop(params: ActuatorParameters, volts: float, duration: float, **kw):
    t = np.array([0.0, duration])
    return simulate(RigSetup(params, duration, control="open_loop", friction=False,
                             voltage=Profile(t, np.array([volts, volts])), **kw))


def test_stalled_against_spring_pressure_flow_balance(leaky):
    """Valve slightly open, piston stalled on the spring: the flow in through the supply
    orifice and the null leakage equals the cross-piston leakage equals the flow out."""
    P = leaky.with_overrides(k_e=1e6)
    u = 0.2
    res = open_loop(P, u, 3.0)
    k = P.discharge_coefficient * P.area_gradient * P.spool_gain * u * (2 / P.density) ** 0.5
    ps, pe, tr = P.supply_pressure, P.return_pressure, P.transition_pressure
    mid = 0.5 * (ps + pe)

    def balance(z):
        pi, po = z * 1e6
        q_l = C_IP * (pi - po)
        q_in = orifice(k, ps - pi, tr) + K_P0 * (mid - pi)
        q_out = orifice(k, po - pe, tr) + K_P0 * (po - mid)
        return [(q_in - q_l) * 1e9, (q_out - q_l) * 1e9]

    pi, po = fsolve(balance, [ps * 0.9e-6, pe * 1e-6 + 0.1], xtol=1e-13) * 1e6
    assert np.allclose(balance(np.array([pi, po]) * 1e-6), 0.0, atol=1e-9)
    force = pi * P.area_blind - po * P.area_rod + P.mass * P.gravity
    x = P.environment_position + force / P.environment_stiffness
    assert res["p_i"][-1] == pytest.approx(pi, rel=1e-4)
    assert res["p_o"][-1] == pytest.approx(po, rel=1e-4, abs=50.0)
    assert res["x"][-1] == pytest.approx(x, rel=1e-4)
    assert abs(res["v"][-1]) < 1e-7


def test_closed_valve_null_leakage_settles_at_mid_pressure(leaky):
    """Valve at null: the land leakage pulls both chambers to (p_s + p_e)/2, whatever the
    cross-piston leakage, and the spring carries the net pressure force."""
    P = leaky.with_overrides(k_e=1e6, K_p0=1e-11)    # time constant ~0.15 s
    res = open_loop(P, 0.0, 3.0)
    mid = 0.5 * (P.supply_pressure + P.return_pressure)
    assert res["p_i"][-1] == pytest.approx(mid, rel=1e-5)
    assert res["p_o"][-1] == pytest.approx(mid, rel=1e-5)
    force = mid * (P.area_blind - P.area_rod) + P.mass * P.gravity
    assert res["x"][-1] == pytest.approx(P.environment_position + force
                                      / P.environment_stiffness, rel=1e-4)


@pytest.mark.parametrize("c_ip", [0.0, 5e-12])
def test_steady_velocity_with_cross_leakage(c_ip):
    """Free space, constant opening: q_i = A_i v + q_l, q_o = A_o v + q_l and the force
    balance p_i A_i - p_o A_o + m g = d v fix (v, p_i, p_o).  Extending with p_o > p_i, the
    leak runs rod -> blind and makes the asymmetric cylinder faster (regeneration)."""
    P = ActuatorParameters.default().with_overrides(deadband=0.0, C_ip=c_ip, x_min=-0.3,
                                                    x_max=0.3, V_i0=5e-4, V_o0=3e-4)
    u = 0.3
    res = open_loop(P, u, 1.5, contact_model="none", initial_position=-0.25)
    k = P.discharge_coefficient * P.area_gradient * P.spool_gain * u * (2 / P.density) ** 0.5
    ps, pe, tr = P.supply_pressure, P.return_pressure, P.transition_pressure

    def eqs(z, leak):
        v, pi, po = z[0], z[1] * 1e6, z[2] * 1e6
        q_l = leak * (pi - po)
        return [(orifice(k, ps - pi, tr) - P.area_blind * v - q_l) * 1e6,
                (orifice(k, po - pe, tr) - P.area_rod * v - q_l) * 1e6,
                (pi * P.area_blind - po * P.area_rod + P.mass * P.gravity
                 - P.viscous_damping * v) * 1e-3]

    sol = fsolve(eqs, [0.05, 5.0, 3.0], args=(c_ip,), xtol=1e-13)
    assert np.allclose(eqs(sol, c_ip), 0.0, atol=1e-9)
    v, pi, po = sol * np.array([1.0, 1e6, 1e6])
    assert res["v"][-1] == pytest.approx(v, rel=1e-4)
    assert res["p_i"][-1] == pytest.approx(pi, rel=1e-4)
    assert res["p_o"][-1] == pytest.approx(po, rel=1e-4)
    if c_ip > 0:
        assert po > pi
        v_tight = fsolve(eqs, [0.05, 5.0, 3.0], args=(0.0,), xtol=1e-13)[0]
        assert v > 1.05 * v_tight


# ------------------------------------------------- linearized (4.10)-(4.20) with leakage
STATES = (L.X, L.V, L.PI, L.PO, L.XSP)


def fd_state_space(params: ActuatorParameters, y0: np.ndarray):
    p = L.pack_parameters(params, contact=L.CONTACT_LUMPED, friction=False)
    empty = np.zeros(0)

    def f(y, u):
        dy = np.zeros(L.N_STATES)
        derivatives(0.0, y, u, False, p, empty, empty, empty, empty, dy)
        return dy[list(STATES)]

    steps = {L.X: 1e-7, L.V: 1e-6, L.PI: 10.0, L.PO: 10.0, L.XSP: 1e-8}
    A = np.zeros((5, 5))
    for j, idx in enumerate(STATES):
        yp, ym = y0.copy(), y0.copy()
        yp[idx] += steps[idx]
        ym[idx] -= steps[idx]
        if idx == L.XSP:    # one-sided at the kink of the closed critically lapped valve
            A[:, j] = (f(yp, 0.0) - f(y0, 0.0)) / steps[idx]
        else:
            A[:, j] = (f(yp, 0.0) - f(ym, 0.0)) / (2 * steps[idx])
    B = (f(y0, 1e-2) - f(y0, -1e-2)) / 2e-2
    return A, B


@pytest.mark.parametrize("point", ["equilibrium", "asymmetric"])
def test_linearized_with_leakage_matches_fd_linearization(point):
    """(4.10), (4.14), (4.16) with leakage against the FD Jacobian of ``derivatives``.

    With the valve closed and leakage, the only equilibrium has p_i = p_o = (p_s + p_e)/2
    (force (p_s + p_e)/2 (A_i - A_o) + m_a g).  Elsewhere ("asymmetric": p_i = 5 MPa, unequal
    side gains) the chambers fill at a constant rate, and the FD Jacobian holds the terms
    dp/dx = -beta A / V^2 (net flow) of the volume change that (4.10) (constant C) leaves
    out; they are zeroed before the comparison."""
    base = ActuatorParameters.default().with_overrides(deadband=0.0, dp_tr=1.0, d_e=0.0,
                                                       x_star=0.0, C_ip=C_IP, K_p0=K_P0)
    mid = 0.5 * (base.supply_pressure + base.return_pressure)
    force = (mid * (base.area_blind - base.area_rod) + base.mass * base.gravity
             if point == "equilibrium" else 2000.0)
    x0 = force / base.environment_stiffness
    P = base.with_overrides(V_i0=1.5e-4, V_o0=1.5e-4 + (base.area_blind + base.area_rod) * x0)
    op = lin.operating_point(P, force, x_sp=0.0, p_i=mid if point == "equilibrium" else 5e6)
    assert op.gains["K_p_i"] == pytest.approx(K_P0, rel=1e-12)   # closed valve: leakage only
    A, B = fd_state_space(P, op.state(P))
    if point == "equilibrium":
        assert abs(A[2, 0]) < 1e-6 * abs(A[2, 1]) and abs(A[3, 0]) < 1e-6 * abs(A[3, 1])
    else:
        A[2, 0] = A[3, 0] = 0.0
    w = np.logspace(-1, 3, 81)
    out = np.zeros(5)
    out[0] = P.environment_stiffness
    h_fd = np.array([out @ np.linalg.solve(1j * wk * np.eye(5) - A, B) for wk in w])
    valve = P.spool_gain / (P.valve_time_constant * 1j * w + 1)
    h_rigid = valve * lin.force_tf_rigid(P, op, m_e=0.0).freqresp(w)
    assert np.max(np.abs(h_rigid - h_fd) / np.abs(h_fd)) < 1e-3
    full = lin.force_tf_full(P, op, m_e=0.0, k_s=1e12, d_s=0.0)
    assert np.max(np.abs(valve * full.freqresp(w) - h_fd) / np.abs(h_fd)) < 1e-3
    if point == "equilibrium":
        plant = lin.force_plant(P, op)
        assert np.max(np.abs(plant.freqresp(w) - h_fd) / np.abs(h_fd)) < 1e-3
        # leakage makes the force plant type 0: finite DC gain
        assert np.isfinite(abs(plant.freqresp(1e-6)))
    # the disturbance path: zero spool input, force on the piston
    dist = lin.force_tf_rigid_disturbance(P, op, m_e=0.0)
    Bd = np.zeros(5)
    Bd[1] = -1.0 / P.mass
    h_d = np.array([out @ np.linalg.solve(1j * wk * np.eye(5) - A, Bd) for wk in w])
    assert np.max(np.abs(-dist.freqresp(w) - h_d) / np.abs(h_d)) < 1e-3


def test_zero_leakage_is_the_thesis_model():
    """Explicit zeros give the very same arrays and transfer functions as the default."""
    P = ActuatorParameters.default()
    Z = P.with_overrides(C_ip=0.0, K_p0=0.0)
    assert P == Z
    assert P.internal_leakage == 0.0 and P.valve_null_leakage == 0.0
    op = lin.operating_point(P, 500.0, x_sp=1e-5)
    tf = lin.force_plant(P, op)
    assert tf.den_coeffs.shape == (5,)    # valve lag x (4.16): the factor K_p + Cs cancels
    a = open_loop(P, 0.2, 0.2)
    b = open_loop(Z, 0.2, 0.2)
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["p_i"], b["p_i"])
    leaky = lin.force_plant(P.with_overrides(C_ip=1e-12), op)
    assert leaky.den_coeffs.shape == (6,)  # with C_ip it does not


def test_compiled_loop_matches_radau_reference_with_leakage(leaky):
    """The compiled fixed-step rig against scipy's Radau on the same equations, with both
    leakages, the valve opening and closing (friction off: no events)."""
    from hydroqft.sim.reference import simulate_reference

    P = leaky.with_overrides(k_e=1e6, C_ip=5e-12, K_p0=3e-12)
    t = np.array([0.0, 0.1, 0.1001, 0.3])
    setup = RigSetup(P, 0.3, control="open_loop", friction=False,
                     voltage=Profile(t, np.array([0.3, 0.3, 0.0, 0.0])))
    a = simulate(setup)
    b = simulate_reference(setup)
    assert np.max(np.abs(a["x"] - b["x"])) < 1e-6      # 1 um, 1/25 of an encoder step
    assert np.max(np.abs(a["p_i"] - b["p_i"])) < 5e3   # one pressure ADC step (5 kPa)
    assert np.max(np.abs(a["p_o"] - b["p_o"])) < 5e3
    assert abs(b["p_i"][-1] - b["p_i"][20]) > 1e4      # the leakage moved the pressures


def test_small_signal_step_matches_linearized_force_plant():
    """A small valve step from the leaky equilibrium (valve closed, p_i = p_o = (p_s+p_e)/2,
    piston on the spring): the simulated contact force follows the step response of
    (4.18) with K_p = K_p0 and the cross-piston term, within 2 % of its final value."""
    from scipy.signal import lti, step

    P = ActuatorParameters.default().with_overrides(deadband=0.0, d_e=0.0, x_star=0.0,
                                                    C_ip=C_IP, K_p0=K_P0)
    mid = 0.5 * (P.supply_pressure + P.return_pressure)
    force = mid * (P.area_blind - P.area_rod) + P.mass * P.gravity
    op = lin.operating_point(P, force, x_sp=0.0, p_i=mid)
    u = 0.002
    t = np.array([0.0, 1.0])
    res = simulate(RigSetup(P, 0.6, control="open_loop", friction=False,
                            voltage=Profile(t, np.array([u, u])), initial_position=op.x,
                            initial_pressures=(mid, mid)))
    plant = lin.force_plant(P, op)          # N/V, includes the valve lag
    _, y = step(lti(np.asarray(plant.num_coeffs), np.asarray(plant.den_coeffs)), T=res.t)
    df = P.environment_stiffness * (res["x"] - op.x)
    final = u * y[-1]
    assert abs(final) > 2.0
    assert np.max(np.abs(df - u * y)) < 0.02 * abs(final)
