"""Linearized model of Sec. 4.1.1 checked against independent references: closed-form
algebra, np.roots, limits between (4.10)-(4.16), a direct linear state space, and a
finite-difference linearization of the nonlinear right-hand side ``derivatives``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.errors import HydroqftError
from hydroqft.params.uncertainty import load_box
from hydroqft.plant import layout as L
from hydroqft.plant import linearized as lin
from hydroqft.plant.model import derivatives
from hydroqft.plant.servovalve import port_flows

W_MID = np.logspace(0, 2, 41)       # 1-100 rad/s
W_WIDE = np.logspace(-1, 3, 81)     # 0.1-1000 rad/s


@pytest.fixture(scope="module")
def t41() -> dict[str, float]:
    """Table 4.1 nominal values (SI)."""
    return load_box("table_4_1").nominal()


def spring_coeffs(t: dict[str, float]) -> dict[str, float]:
    return {k: t[k] for k in ("K_s", "K_p", "C", "A_i", "A_o", "m_a", "d", "k_e")}


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.abs(b)))


# ---------------------------------------------------------------- algebra at Table 4.1
def test_table_4_1_flow_gain_consistent_with_orifice_law():
    # K_s = c_d w sqrt(2 dp / rho) with c_d = 0.6, w = 1e-2 m, dp = 2.4 MPa, rho = 850
    k_s = 0.6 * 1e-2 * math.sqrt(2 * 2.4e6 / 850.0)
    assert k_s == pytest.approx(0.45, rel=5e-3)
    assert load_box("table_4_1")["K_s"].nominal == pytest.approx(k_s, rel=5e-3)


def test_force_plant_low_frequency_asymptote_with_kp_zero(t41):
    c = {**spring_coeffs(t41), "K_p": 0.0, "k_sp": t41["k_sp"], "tau": t41["tau"]}
    plant = lin.force_plant(**c)
    # independent algebra: with K_p = 0, (4.18) -> k_sp K_s k_e (A_i+A_o) / ((C k_e + A_i^2
    # + A_o^2) s) as s -> 0. (The C k_e term is the compliance of the oil against the spring;
    # at Table 4.1 values it is 60 % of A_i^2 + A_o^2, so it cannot be dropped.)
    hyd = t41["A_i"] ** 2 + t41["A_o"] ** 2
    gain = t41["k_sp"] * t41["K_s"] * t41["k_e"] * (t41["A_i"] + t41["A_o"])
    for w in (1e-4, 1e-3):
        h = plant.freqresp(w)
        expected = gain / ((t41["C"] * t41["k_e"] + hyd) * 1j * w)
        assert abs(h - expected) / abs(expected) < 1e-2 * w / 1e-3
    s_h = 1j * 1e-6 * plant.freqresp(1e-6)
    assert s_h.real == pytest.approx(gain / (t41["C"] * t41["k_e"] + hyd), rel=1e-6)
    # with K_p > 0 the plant is type 0: DC gain K_s (A_i+A_o) k_sp / K_p
    plant_kp = lin.force_plant(**{**c, "K_p": t41["K_p"]})
    assert plant_kp.dcgain() == pytest.approx(
        t41["k_sp"] * t41["K_s"] * (t41["A_i"] + t41["A_o"]) / t41["K_p"], rel=1e-9)


def test_spring_tf_poles_are_roots_of_the_cubic(t41):
    tf = lin.force_tf_spring(**spring_coeffs(t41))
    C, m, d, k, kp = t41["C"], t41["m_a"], t41["d"], t41["k_e"], t41["K_p"]
    hyd = t41["A_i"] ** 2 + t41["A_o"] ** 2
    cubic = [C * m, C * d + kp * m, C * k + kp * d + hyd, kp * k]
    expected = np.sort_complex(np.roots(cubic))
    got = np.sort_complex(tf.poles())
    assert np.allclose(got, expected, rtol=1e-9, atol=0)
    assert np.all(got.real < 0)


def test_force_plant_is_valve_times_spring_and_disturbance_is_minus_4_17(t41):
    c = spring_coeffs(t41)
    p = lin.force_plant(**c, k_sp=t41["k_sp"], tau=t41["tau"])
    ref = t41["k_sp"] / (t41["tau"] * 1j * W_WIDE + 1) * lin.force_tf_spring(**c).freqresp(W_WIDE)
    assert rel_err(p.freqresp(W_WIDE), ref) < 1e-12
    p2 = lin.force_disturbance_plant(**c)
    s = 1j * W_WIDE
    a = t41["C"] * s + t41["K_p"]
    den = a * (t41["m_a"] * s**2 + t41["d"] * s + t41["k_e"]) + (
        t41["A_i"] ** 2 + t41["A_o"] ** 2) * s
    assert rel_err(p2.freqresp(W_WIDE), -t41["k_e"] * a / den) < 1e-12


# ---------------------------------------------------------------- limits (4.10)-(4.16)
def test_rigid_reduces_to_spring_without_environment_dynamics(t41):
    c = spring_coeffs(t41)
    rig = lin.force_tf_rigid(**c, m_e=0.0, d_e=0.0)
    spr = lin.force_tf_spring(**c)
    assert rig.isclose(spr, rtol=1e-12)
    rig_d = lin.force_tf_rigid_disturbance(**c, m_e=0.0, d_e=0.0)
    assert rig_d.isclose(lin.force_tf_spring_disturbance(**c), rtol=1e-12)


def test_simplified_reduces_to_rigid_for_stiff_sensor(t41):
    c = {**spring_coeffs(t41), "m_e": 0.5, "d_e": 50.0, "d_s": 700.0}
    rig = lin.force_tf_rigid(**c)
    rig_d = lin.force_tf_rigid_disturbance(**c)
    for k_s in (1e10, 1e12):
        sim = lin.force_tf_simplified(**c, k_s=k_s)
        sim_d = lin.force_tf_simplified_disturbance(**c, k_s=k_s)
        assert rel_err(sim.freqresp(W_MID), rig.freqresp(W_MID)) < 1e-3
        assert rel_err(sim_d.freqresp(W_MID), rig_d.freqresp(W_MID)) < 1e-3
    # a soft sensor is visibly different (the limit is not trivially satisfied)
    soft = lin.force_tf_simplified(**c, k_s=1e5)
    assert rel_err(soft.freqresp(W_MID), rig.freqresp(W_MID)) > 1e-2


def test_full_with_equal_gains_is_simplified(t41):
    c = {**spring_coeffs(t41), "m_e": 0.5, "d_e": 50.0, "k_s": 1e8, "d_s": 700.0}
    full = lin.force_tf_full(**c)
    sim = lin.force_tf_simplified(**c)
    assert rel_err(full.freqresp(W_WIDE), sim.freqresp(W_WIDE)) < 1e-9
    full_d = lin.force_tf_full_disturbance(**c)
    sim_d = lin.force_tf_simplified_disturbance(**c)
    assert rel_err(full_d.freqresp(W_WIDE), sim_d.freqresp(W_WIDE)) < 1e-9


def direct_rigid_tf(c: dict[str, float], w: np.ndarray) -> np.ndarray:
    """F/X_sp of an independently written linear state space (x, v, p_i, p_o), rigid sensor,
    massless spring-damper environment, common C, separate side gains."""
    C, ai, ao, m = c["C"], c["A_i"], c["A_o"], c["m_a"]
    dt = c["d"] + c["d_e"]
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-c["k_e"] / m, -dt / m, ai / m, -ao / m],
        [0.0, -ai / C, -c["K_p_i"] / C, 0.0],
        [0.0, ao / C, 0.0, -c["K_p_o"] / C],
    ])
    B = np.array([0.0, 0.0, c["K_s_i"] / C, -c["K_s_o"] / C])
    out = np.array([c["k_e"], c["d_e"], 0.0, 0.0])
    return np.array([out @ np.linalg.solve(1j * wk * np.eye(4) - A, B) for wk in w])


def test_rigid_with_separate_gains_matches_direct_state_space(t41):
    c = {**spring_coeffs(t41), "m_e": 0.0, "d_e": 30.0, "K_s_i": 0.40, "K_s_o": 0.52,
         "K_p_i": 1.0e-12, "K_p_o": 3.5e-12}
    tf = lin.force_tf_rigid(**c)
    assert rel_err(tf.freqresp(W_WIDE), direct_rigid_tf(c, W_WIDE)) < 1e-9
    # the full model (4.10) with a very stiff sensor tends to the same
    full = lin.force_tf_full(**c, k_s=1e12, d_s=0.0)
    assert rel_err(full.freqresp(W_MID), direct_rigid_tf(c, W_MID)) < 1e-3


# ---------------------------------------------------------------- valve gains vs the model
@pytest.fixture(scope="module")
def lin_params() -> ActuatorParameters:
    """Thesis rig with no dead-band, a tiny laminar region of the orifice law, no contact
    damping and trapped volumes equal at the operating point of 2 kN (so that (4.2) is exact)."""
    base = ActuatorParameters.default().with_overrides(deadband=0.0, dp_tr=1.0, d_e=0.0,
                                                       x_star=0.0)
    x0 = 2000.0 / base.environment_stiffness
    v_i0 = 1.5e-4
    v_o0 = v_i0 + (base.area_blind + base.area_rod) * x0
    return base.with_overrides(V_i0=v_i0, V_o0=v_o0)


@pytest.mark.parametrize("x_sp", [2e-5, -2e-5])
def test_valve_gains_match_orifice_flows(lin_params, x_sp):
    p = L.pack_parameters(lin_params, contact=L.CONTACT_LUMPED, friction=False)
    ps = lin_params.supply_pressure
    p_i, p_o = 3.9e6, 2.6e6
    g = lin.valve_gains(lin_params, x_sp, p_i, p_o)

    def q(xs, pi, po):
        qi, qo, _ = port_flows(xs, pi, po, ps, p)
        return np.array([qi, qo])

    hx, hp = 1e-8, 10.0
    dq_dx = (q(x_sp + hx, p_i, p_o) - q(x_sp - hx, p_i, p_o)) / (2 * hx)
    dq_dpi = (q(x_sp, p_i + hp, p_o) - q(x_sp, p_i - hp, p_o)) / (2 * hp)
    dq_dpo = (q(x_sp, p_i, p_o + hp) - q(x_sp, p_i, p_o - hp)) / (2 * hp)
    assert dq_dx[0] == pytest.approx(g["K_s_i"], rel=1e-6)
    assert dq_dx[1] == pytest.approx(g["K_s_o"], rel=1e-6)
    assert -dq_dpi[0] == pytest.approx(g["K_p_i"], rel=1e-5)
    assert dq_dpo[1] == pytest.approx(g["K_p_o"], rel=1e-5)
    assert g["K_p_i"] > 0 and g["K_p_o"] > 0


def test_operating_point_force_balance_and_null_pressures(lin_params):
    op = lin.operating_point(lin_params, 2000.0, x_sp=1e-5)
    P = lin_params
    assert op.x == pytest.approx(2000.0 / P.environment_stiffness)
    assert op.p_i * P.area_blind - op.p_o * P.area_rod + P.mass * P.gravity == \
        pytest.approx(2000.0, rel=1e-12)
    assert P.supply_pressure - op.p_i == pytest.approx(op.p_o - P.return_pressure, rel=1e-12)
    assert op.gains["K_s_i"] == pytest.approx(op.gains["K_s_o"], rel=1e-12)
    assert op.C == pytest.approx(P.volume_blind_at(op.x) / P.bulk_modulus, rel=1e-12)
    with pytest.raises(HydroqftError, match="cannot hold"):
        lin.operating_point(lin_params, 1e6)


# ----------------------------------------------- finite-difference linearization of (2.x)
STATES = (L.X, L.V, L.PI, L.PO, L.XSP)


def fd_linearization(params: ActuatorParameters, y0: np.ndarray, u0: float):
    """A (5x5) and B (5) over (x, v, p_i, p_o, x_sp) and u, by finite differences of the
    nonlinear ``derivatives`` (friction off, lumped contact). The spool column is a one-sided
    (extension-side) difference: at the closed critically lapped valve the flow has a kink."""
    p = L.pack_parameters(params, contact=L.CONTACT_LUMPED, friction=False)
    empty = np.zeros(0)

    def f(y, u):
        dy = np.zeros(L.N_STATES)
        derivatives(0.0, y, u, False, p, empty, empty, empty, empty, dy)
        return dy[list(STATES)]

    f0 = f(y0, u0)
    steps = {L.X: 1e-7, L.V: 1e-6, L.PI: 10.0, L.PO: 10.0, L.XSP: 1e-8}
    A = np.zeros((5, 5))
    for j, idx in enumerate(STATES):
        h = steps[idx]
        yp, ym = y0.copy(), y0.copy()
        yp[idx] += h
        ym[idx] -= h
        if idx == L.XSP:
            A[:, j] = (f(yp, u0) - f0) / h
        else:
            A[:, j] = (f(yp, u0) - f(ym, u0)) / (2 * h)
    hu = 1e-2
    B = (f(y0, u0 + hu) - f(y0, u0 - hu)) / (2 * hu)
    return A, B, f0


def ss_freqresp(A, B, out, w):
    n = A.shape[0]
    return np.array([out @ np.linalg.solve(1j * wk * np.eye(n) - A, B) for wk in w])


@pytest.mark.parametrize("p_i_choice", ["null", "asymmetric"])
def test_linearized_tf_matches_fd_linearization_of_nonlinear_model(lin_params, p_i_choice):
    P = lin_params
    force = 2000.0
    p_i = None if p_i_choice == "null" else 5.0e6
    op = lin.operating_point(P, force, x_sp=0.0, p_i=p_i)
    y0 = op.state(P)
    A, B, f0 = fd_linearization(P, y0, 0.0)
    # the closed-valve operating point is a true equilibrium of the nonlinear model
    assert np.allclose(f0, 0.0, atol=1e-6)
    out = np.zeros(5)
    out[0] = P.environment_stiffness         # contact force k_e (x - x*), d_e = 0
    h_fd = ss_freqresp(A, B, out, W_WIDE)

    # (4.18)-style plant from physical parameters: valve lag times the rigid limit of (4.10)
    # with separate side gains (K_p = 0: the valve is closed); the lumped contact of the
    # nonlinear model is a massless spring, so m_e = 0 (params' m_e is for the full model)
    tf = lin.force_tf_rigid(P, op, m_e=0.0)
    valve = P.spool_gain / (P.valve_time_constant * 1j * W_WIDE + 1)
    h_lin = valve * tf.freqresp(W_WIDE)
    assert rel_err(h_lin, h_fd) < 1e-3

    if p_i_choice == "null":
        # equal side gains: the thesis's simplified (4.16)/(4.18) is exact here
        plant = lin.force_plant(P, op)
        assert rel_err(plant.freqresp(W_WIDE), h_fd) < 1e-3
        assert op.K_p == 0.0
    else:
        g = op.gains
        assert abs(g["K_s_i"] - g["K_s_o"]) / g["K_s_o"] > 0.1


def test_fd_jacobian_entries_match_linear_coefficients(lin_params):
    """A and B entries of the FD linearization against the coefficients of (4.1)-(4.6)."""
    P = lin_params
    op = lin.operating_point(P, 2000.0, x_sp=0.0)
    A, B, _ = fd_linearization(P, op.state(P), 0.0)
    g, C = op.gains, op.C
    m = P.mass
    expected = np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [-P.environment_stiffness / m, -P.viscous_damping / m, P.area_blind / m,
         -P.area_rod / m, 0.0],
        [0.0, -P.area_blind / C, -g["K_p_i"] / C, 0.0, g["K_s_i"] / C],
        [0.0, P.area_rod / C, 0.0, -g["K_p_o"] / C, -g["K_s_o"] / C],
        [0.0, 0.0, 0.0, 0.0, -1.0 / P.valve_time_constant],
    ])
    scale = np.maximum(np.abs(expected).max(axis=1, keepdims=True), 1e-300)
    assert np.allclose(A / scale, expected / scale, atol=1e-6)
    assert B == pytest.approx([0, 0, 0, 0, P.spool_gain / P.valve_time_constant], rel=1e-9)


# ---------------------------------------------------------------- API behaviour
def test_coefficient_errors(t41):
    with pytest.raises(HydroqftError, match="missing"):
        lin.force_tf_spring(K_s=0.45)
    with pytest.raises(HydroqftError, match="unknown"):
        lin.force_tf_spring(**spring_coeffs(t41), Ks=1.0)
    with pytest.raises(HydroqftError, match="undefined"):
        lin.valve_gains(ActuatorParameters.default(), 1e-5, 8e6, 1e6)


def test_explicit_coefficients_override_params(lin_params):
    op = lin.operating_point(lin_params, 2000.0, x_sp=2e-5)
    a = lin.force_plant(lin_params, op, K_s=0.45, K_p=2e-12, C=1.5e-11)
    b = lin.force_plant(K_s=0.45, K_p=2e-12, C=1.5e-11, A_i=lin_params.area_blind,
                        A_o=lin_params.area_rod, m_a=lin_params.mass,
                        d=lin_params.viscous_damping, k_e=lin_params.environment_stiffness,
                        k_sp=lin_params.spool_gain, tau=lin_params.valve_time_constant)
    assert a.isclose(b, rtol=1e-12)
    assert op.K_p > 0
