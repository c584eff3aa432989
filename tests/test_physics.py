"""Physics of the Ch. 2 actuator model checked against independent references:
algebraic steady states solved here with scipy (not with the simulator), symmetry,
static equilibria, the chamber mass balance of (2.14), determinism, the Table 6.1
contact task, the thesis's position-step claim and the pump supply model.

Conventions: gauge pressures; x from mid-stroke, + = extension; gravity +g along
extension; f is the compressive contact force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from hydroqft import ActuatorParameters
from hydroqft.controllers import get
from hydroqft.plant import layout as L
from hydroqft.plant.model import derivatives
from hydroqft.sim.closed_loop import Controllers, RigSetup, prepare, simulate
from hydroqft.sim.metrics import step_metrics
from hydroqft.sim.profiles import Profile, Segment

# ------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def ideal() -> ActuatorParameters:
    """Thesis rig with ideal (unquantized) sensors."""
    return ActuatorParameters.default().with_overrides(enc_res=0, f_bits=0, p_bits=0)


@pytest.fixture(scope="module")
def controllers() -> Controllers:
    return Controllers(position=get("G_5.20"), position_prefilter=get("F_5.21"),
                       force=get("G_4.54"), force_prefilter=get("F_4.55"))


def open_loop(params: ActuatorParameters, u: float | Profile, duration: float = 1.0,
              **kw) -> RigSetup:
    voltage = u if isinstance(u, Profile) else Profile.constant(u)
    kw.setdefault("contact_model", "none")
    return RigSetup(params, duration, control="open_loop", voltage=voltage, **kw)


# --------------------------------------------- independent algebraic references


def orifice(k: float, dp: float, dp_tr: float) -> float:
    """Regularized orifice law of plant/orifice.py, q = k dp / (dp^2 + dp_tr^2)^(1/4),
    k = c_d A sqrt(2 / rho); within 0.25 % of (2.12) for |dp| > 10 dp_tr."""
    return k * dp / (dp * dp + dp_tr * dp_tr) ** 0.25


def orifice_drop(k: float, q: float, dp_tr: float) -> float:
    """Pressure drop (>= 0) that passes flow q >= 0: inverse of :func:`orifice`."""
    if q == 0.0:
        return 0.0
    hi = max(10.0 * dp_tr, (q / k) ** 2)
    while orifice(k, hi, dp_tr) < q:
        hi *= 4.0
    return brentq(lambda dp: orifice(k, dp, dp_tr) - q, 0.0, hi, xtol=1e-9, rtol=1e-15)


def port_gain(P: dict, u: float) -> float:
    """k = c_d A sqrt(2/rho) at steady spool position x_sp = k_sp u, with the overlap
    (dead-band) opening A = w (k_sp |u| - k_sp deadband) of (2.13)."""
    area = P["w"] * max(P["k_sp"] * abs(u) - P["k_sp"] * P["deadband"], 0.0)
    return P["c_d"] * area * math.sqrt(2.0 / P["rho"])


def dry(P: dict, v: float, friction: bool) -> float:
    """Tustin dry friction (2.5) opposing motion (+ opposes extension)."""
    if not friction:
        return 0.0
    return math.copysign(P["f_c"] + P["f_s"] * math.exp(-P["C_l"] * abs(v)), v)


def steady_sliding(P: dict, u: float, friction: bool = True, p_s: float | None = None
                   ) -> tuple[float, float, float]:
    """Steady free-space sliding at constant valve voltage u: (v, p_i, p_o).

    Extension (u > 0), (2.12a):  A_i v = Q(p_s - p_i),  A_o v = Q(p_o - p_e)
    retraction (u < 0), (2.12b): A_i |v| = Q(p_i - p_e), A_o |v| = Q(p_s - p_o)
    force balance: p_i A_i - p_o A_o + m_a g - d v - f_dry(v) = 0.
    For given v the pressures follow from the inverted orifice law; the balance is
    then one monotone equation in v, solved by Brent's method.
    """
    p_s = P["p_s"] if p_s is None else p_s
    k = port_gain(P, u)
    dp_tr, p_e = P["dp_tr"], P["p_e"]

    def pressures(v: float) -> tuple[float, float]:
        di = orifice_drop(k, P["A_i"] * abs(v), dp_tr)
        do = orifice_drop(k, P["A_o"] * abs(v), dp_tr)
        return (p_s - di, p_e + do) if v > 0 else (p_e + di, p_s - do)

    def balance(v: float) -> float:
        p_i, p_o = pressures(v)
        return p_i * P["A_i"] - p_o * P["A_o"] + P["m_a"] * P["g"] - P["d"] * v - dry(P, v,
                                                                                        friction)

    lo, hi = (1e-12, 5.0) if u > 0 else (-5.0, -1e-12)
    v = brentq(balance, lo, hi, xtol=1e-16, rtol=1e-14, maxiter=500)
    return (v, *pressures(v))


def sliding_eigenvalues(P: dict, u: float, v: float, p_i: float, p_o: float, x: float,
                        friction: bool = True) -> np.ndarray:
    """Eigenvalues of the (v, p_i, p_o) dynamics linearized about steady sliding at x
    (spool settled), by central differences on the equations written out here."""
    k = port_gain(P, u)
    dp_tr, p_s, p_e = P["dp_tr"], P["p_s"], P["p_e"]
    vi = P["V_i0"] + P["A_i"] * x
    vo = P["V_o0"] - P["A_o"] * x

    def rhs(z: np.ndarray) -> np.ndarray:
        vv, pi, po = z
        if u > 0:
            qi, qo = orifice(k, p_s - pi, dp_tr), orifice(k, po - p_e, dp_tr)
        else:
            qi, qo = -orifice(k, pi - p_e, dp_tr), -orifice(k, p_s - po, dp_tr)
        acc = (pi * P["A_i"] - po * P["A_o"] + P["m_a"] * P["g"] - P["d"] * vv
               - dry(P, vv, friction)) / P["m_a"]
        return np.array([acc, P["beta"] / vi * (qi - P["A_i"] * vv),
                         P["beta"] / vo * (P["A_o"] * vv - qo)])

    z0 = np.array([v, p_i, p_o])
    jac = np.empty((3, 3))
    for j in range(3):
        h = 1e-6 * max(abs(z0[j]), 1e-2 if j == 0 else 1e3)
        e = np.zeros(3)
        e[j] = h
        jac[:, j] = (rhs(z0 + e) - rhs(z0 - e)) / (2 * h)
    return np.linalg.eigvals(jac)


# ---------------------------------------------------- 1. steady free-space velocity


STEADY_CASES = [
    # (u, friction): with friction, only voltages where steady sliding is stable
    (1.5, True), (2.0, True), (3.0, True), (-1.5, True),
    (0.3, False), (0.7, False), (1.5, False), (-0.7, False),
]


@pytest.mark.parametrize(("u", "friction"), STEADY_CASES)
def test_steady_free_space_velocity(ideal: ActuatorParameters, u: float, friction: bool
                                    ) -> None:
    P = ideal.to_symbol_dict()
    v_ref, pi_ref, po_ref = steady_sliding(P, u, friction)
    x0 = -0.09 if u > 0 else 0.09
    # 1 s run (0.6 s where 1 s of travel would reach the end stop); mean of the last 0.2 s
    duration = 1.0 if abs(v_ref) < 0.17 else 0.6
    r = simulate(open_loop(ideal, u, duration, friction=friction, initial_position=x0))
    tail = r.t >= duration - 0.2 - 1e-9
    x_mid = float(np.mean(r["x"][tail]))
    assert ideal.x_min < r["x"].min() and r["x"].max() < ideal.x_max   # no end stop
    # the reference is a stable equilibrium of the sliding dynamics
    assert np.all(sliding_eigenvalues(P, u, v_ref, pi_ref, po_ref, x_mid, friction).real < 0)
    # required: 0.5 %; the simulator reaches the algebraic equilibrium to ~1e-7, and 1e-4
    # still tells the regularized orifice law from the plain one (0.25 % apart at 2 bar)
    v_sim = float(np.mean(r["v"][tail]))
    assert v_sim == pytest.approx(v_ref, rel=1e-4)
    assert float(np.mean(r["p_i"][tail])) == pytest.approx(pi_ref, rel=1e-4)
    assert float(np.mean(r["p_o"][tail])) == pytest.approx(po_ref, rel=1e-4)
    assert not r["stuck"][tail].any()


def test_steady_velocity_matches_plain_turbulent_law(ideal: ActuatorParameters) -> None:
    """Cross-check of the reference itself with the un-regularized law (2.12): the
    drops are >> dp_tr, so both give the same velocity within 0.5 %."""
    P = ideal.to_symbol_dict()
    u = 1.5
    k = port_gain(P, u)

    def balance(v: float) -> float:
        p_i = P["p_s"] - (P["A_i"] * v / k) ** 2
        p_o = P["p_e"] + (P["A_o"] * v / k) ** 2
        return (p_i * P["A_i"] - p_o * P["A_o"] + P["m_a"] * P["g"] - P["d"] * v
                - dry(P, v, True))

    v_plain = brentq(balance, 1e-9, 5.0, xtol=1e-15)
    v_reg, p_i, p_o = steady_sliding(P, u)
    assert min(P["p_s"] - p_i, p_o - P["p_e"]) > 10 * P["dp_tr"]
    assert v_plain == pytest.approx(v_reg, rel=5e-3)


@pytest.mark.parametrize("u", [0.3, -0.7])
def test_stribeck_negative_damping_prevents_steady_sliding(ideal: ActuatorParameters,
                                                          u: float) -> None:
    """At low speed the Stribeck slope f_s C_l exp(-C_l |v|) exceeds the damping and the
    steady-sliding equilibrium of (2.5) is unstable (linearization here): the simulated
    motion is a stick-slip cycle, not the algebraic steady velocity.  (At u = 0.7 V the
    equilibrium is weakly stable, but a stick-slip cycle coexists and is what a start
    from rest reaches; the Radau reference shows the same.)"""
    P = ideal.to_symbol_dict()
    v_ref, pi_ref, po_ref = steady_sliding(P, u, friction=True)
    assert sliding_eigenvalues(P, u, v_ref, pi_ref, po_ref, 0.0).real.max() > 0
    x0 = -0.09 if u > 0 else 0.09
    r = simulate(open_loop(ideal, u, 1.0, initial_position=x0))
    tail = r.t >= 0.8 - 1e-9
    # the sampled velocity's spread about the mean velocity (displacement over time; the
    # samples alias the cycles, often catching the piston stuck)
    t_tail, x_tail = r.t[tail], r["x"][tail]
    mean_v = (x_tail[-1] - x_tail[0]) / (t_tail[-1] - t_tail[0])
    assert np.sqrt(np.mean((r["v"][tail] - mean_v) ** 2)) > 0.05 * abs(v_ref)
    # mean progress is still in the commanded direction
    assert np.sign(r["x"][-1] - x0) == np.sign(u)


# ------------------------------------------------------------ 2. sign symmetry


def test_extension_retraction_symmetry(ideal: ActuatorParameters) -> None:
    """With g = 0, no dry friction, A_o = A_i and V_o0 = V_i0 the model is symmetric
    under x -> -x, v -> -v, p_i <-> p_o, u -> -u (p_e = 0)."""
    p = ideal.with_overrides(g=0.0, f_c=0.0, f_s=0.0, A_o=ideal.area_blind,
                             V_o0=ideal.volume_blind)
    for u in (0.7, 1.5):
        ext = simulate(open_loop(p, u, 0.6))
        ret = simulate(open_loop(p, -u, 0.6))
        assert np.abs(ext["v"]).max() > 0.01
        np.testing.assert_allclose(ext["v"], -ret["v"], rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(ext["x"], -ret["x"], rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(ext["p_i"], ret["p_o"], rtol=1e-6, atol=1e-3)
        np.testing.assert_allclose(ext["p_o"], ret["p_i"], rtol=1e-6, atol=1e-3)
        tail = ext.t >= 0.4
        assert np.mean(ext["v"][tail]) == pytest.approx(-np.mean(ret["v"][tail]), rel=1e-6)


# ----------------------------------------------------------- 3. static equilibria


@pytest.mark.parametrize("u", [0.0, 0.04, -0.04])
def test_stiction_holds_piston_with_valve_closed(ideal: ActuatorParameters, u: float) -> None:
    """Valve closed (|u| inside the 0.05 V dead-band) and an applied force of 250 N
    (< breakaway f_c + f_s = 350 N): the piston never moves, exactly."""
    p_o = 3.0e6
    f_applied = 250.0
    p_i = (f_applied + p_o * ideal.area_rod - ideal.mass * ideal.gravity) / ideal.area_blind
    r = simulate(open_loop(ideal, u, 0.5, initial_position=0.01, initial_pressures=(p_i, p_o)))
    assert np.all(r["stuck"] == 1.0)
    assert np.all(r["x"] == 0.01)
    assert np.all(np.diff(r["x"]) == 0.0)
    assert np.all(r["v"] == 0.0)
    # closed chambers with a still piston keep their pressures
    assert np.all(r["p_i"] == p_i) and np.all(r["p_o"] == p_o)


def test_breakaway_above_stiction(ideal: ActuatorParameters) -> None:
    """Same, with 400 N applied (> 350 N breakaway): the piston starts sliding."""
    p_o = 3.0e6
    p_i = (400.0 + p_o * ideal.area_rod - ideal.mass * ideal.gravity) / ideal.area_blind
    r = simulate(open_loop(ideal, 0.0, 0.2, initial_position=0.01, initial_pressures=(p_i, p_o)))
    assert r["stuck"][0] == 0.0
    assert r["x"][1] > 0.01


def test_force_control_static_balance(ideal: ActuatorParameters,
                                      controllers: Controllers) -> None:
    """Friction off, force control to 1000 N: at rest the pressure force plus weight
    balances the spring force k_e (x - x*) (+ d_e v ~ 0)."""
    r = simulate(RigSetup(ideal, 3.0, control="force", schedule=(Segment(0.0, force=1000.0),),
                          controllers=controllers, friction=False))
    k = -1
    pressure_force = (r["p_i"][k] * ideal.area_blind - r["p_o"][k] * ideal.area_rod
                      + ideal.mass * ideal.gravity)
    spring = (ideal.environment_stiffness * (r["x"][k] - ideal.environment_position)
              + ideal.environment_damping * r["v"][k])
    assert abs(r["v"][k]) < 1e-6
    assert pressure_force == pytest.approx(spring, rel=5e-3)
    assert r["f"][k] == pytest.approx(spring, rel=1e-9)
    assert r["f"][k] == pytest.approx(1000.0, rel=5e-3)
    assert r["x"][k] == pytest.approx(1000.0 / ideal.environment_stiffness, rel=5e-3)


# ---------------------------------------------------------- 4. chamber mass balance


def test_chamber_mass_balance_from_derivatives(ideal: ActuatorParameters) -> None:
    """(2.14): V_i(x)/beta dp_i/dt + A_i v = q_i and V_o(x)/beta dp_o/dt - A_o v = -q_o,
    with q from an independent evaluation of the orifice law, at random states."""
    P = ideal.to_symbol_dict()
    run = prepare(open_loop(ideal, 0.0, 0.1))
    rng = np.random.default_rng(20020101)
    dy = np.zeros(L.N_STATES)
    x_ovl = P["k_sp"] * P["deadband"]
    n_open = 0
    for _ in range(200):
        y = run.y0.copy()
        y[L.X] = rng.uniform(-0.09, 0.09)
        y[L.V] = rng.uniform(-0.3, 0.3)
        y[L.PI] = rng.uniform(0.0, P["p_s"])
        y[L.PO] = rng.uniform(0.0, P["p_s"])
        y[L.XSP] = rng.uniform(-1.2, 1.2) * P["k_sp"] * P["u_max"]
        u = rng.uniform(-P["u_max"], P["u_max"])
        f_app = derivatives(0.0, y, u, False, run.p, run.sup_t, run.sup_v, run.ext_t,
                            run.ext_v, dy)
        x, v, p_i, p_o, x_sp = y[L.X], y[L.V], y[L.PI], y[L.PO], y[L.XSP]
        area = P["w"] * max(abs(x_sp) - x_ovl, 0.0)
        k = P["c_d"] * area * math.sqrt(2.0 / P["rho"])
        if x_sp >= 0:
            q_i = orifice(k, P["p_s"] - p_i, P["dp_tr"])
            q_o = orifice(k, p_o - P["p_e"], P["dp_tr"])
        else:
            q_i = -orifice(k, p_i - P["p_e"], P["dp_tr"])
            q_o = -orifice(k, P["p_s"] - p_o, P["dp_tr"])
        n_open += area > 0
        vi = P["V_i0"] + P["A_i"] * x
        vo = P["V_o0"] - P["A_o"] * x
        scale_i = abs(q_i) + abs(P["A_i"] * v) + 1e-300
        scale_o = abs(q_o) + abs(P["A_o"] * v) + 1e-300
        assert abs(dy[L.PI] * vi / P["beta"] + P["A_i"] * v - q_i) <= 1e-12 * scale_i
        assert abs(dy[L.PO] * vo / P["beta"] - P["A_o"] * v + q_o) <= 1e-12 * scale_o
        # body equation (2.1) with (2.5), free space
        f_expect = p_i * P["A_i"] - p_o * P["A_o"] + P["m_a"] * P["g"]
        assert f_app == pytest.approx(f_expect, rel=1e-12)
        acc = (f_expect - P["d"] * v - dry(P, v, True)) / P["m_a"]
        assert dy[L.V] == pytest.approx(acc, rel=1e-10, abs=1e-9)
        assert dy[L.X] == v
        assert dy[L.XSP] == pytest.approx((P["k_sp"] * u - x_sp) / P["tau"], rel=1e-12)
    assert 50 < n_open < 200   # both open and overlapped spools were sampled


# -------------------------------------------------------------- 5. determinism


def test_determinism_with_noise(controllers: Controllers) -> None:
    p = ActuatorParameters.default().with_overrides(sigma_f=5.0)

    def run(seed: int):
        return simulate(RigSetup(p, 1.0, control="force", schedule=(Segment(0.0, force=1000.0),),
                                 controllers=controllers, seed=seed))

    a, b, c = run(3), run(3), run(4)
    for name in a.signals:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert not np.array_equal(a["f_meas"], c["f_meas"])
    assert not np.array_equal(a["x"], c["x"])
    assert np.std(a["f_meas"][100:] - a["f"][100:]) > 1.0   # the noise is really there


# --------------------------------------------------- 6. contact task (Table 6.1)


def test_contact_task_table_6_1(controllers: Controllers) -> None:
    p = ActuatorParameters.default().with_overrides(x_star=0.03, k_e=35e3)
    schedule = (Segment(0.0, 0.02), Segment(4.0, 0.04, 500.0), Segment(8.0, None, 1000.0),
                Segment(12.0, 0.02, 0.0))
    r = simulate(RigSetup(p, 16.0, control="contact", schedule=schedule,
                          controllers=controllers))

    def at(t: float) -> int:
        k = int(round(t * p.sample_rate))
        assert r.t[k] == pytest.approx(t)
        return k

    k = at(3.9)
    assert abs(r["x"][k] - 0.02) < 0.5e-3 and r["f"][k] == 0.0 and r["mode"][k] == 1
    k = at(7.9)
    assert abs(r["f"][k] - 500.0) < 0.02 * 500.0 and r["mode"][k] == 2
    k = at(11.9)
    assert abs(r["f"][k] - 1000.0) < 0.02 * 1000.0 and r["mode"][k] == 2
    # in contact the spring law holds: f = k_e (x - x*) + d_e v
    assert r["f"][k] == pytest.approx(35e3 * (r["x"][k] - 0.03) + 50.0 * r["v"][k], rel=1e-9)
    k = at(15.9)
    assert abs(r["x"][k] - 0.02) < 0.5e-3 and r["mode"][k] == 1
    assert r["f"][k] == 0.0            # released: exactly no force
    assert r.switches == 2


# ------------------------------------------------------- 7. thesis position step


@pytest.mark.parametrize("quantized", [False, True])
def test_position_step_30mm_settles(controllers: Controllers, quantized: bool) -> None:
    """Ch. 5: the 30 mm step with G_5.20 / F_5.21 settles (2 %) within 1.5 s with at most
    5 % overshoot."""
    p = ActuatorParameters.default()
    if not quantized:
        p = p.with_overrides(enc_res=0, f_bits=0, p_bits=0)
    r = simulate(RigSetup(p, 3.0, control="position", schedule=(Segment(0.0, 0.03),),
                          controllers=controllers, contact_model="none"))
    m = step_metrics(r.t, r["x"], 0.03, y0=0.0)
    assert m["settling_time"] <= 1.5
    assert m["overshoot_percent"] <= 5.0
    assert abs(m["steady_state_error"]) < 0.02 * 0.03


# ------------------------------------------------------------ 8. pump supply


def pump_steady_state(P: dict, u: float) -> tuple[float, float, bool]:
    """Steady extension with the pump + relief supply of plant/supply.py: (v, p_line,
    relief_open).  The line balances Q_p = q_rv(p_line) + q_d with
    q_rv = Q_p max(0, p_line - (p_s - dp_rv)) / dp_rv and q_d = A_i v.

    If the demand at the relief setting is below Q_p the relief stays open and
    p_line = p_s - dp_rv q_d / Q_p; otherwise the relief closes and the line falls
    until the valve passes exactly Q_p, i.e. v = Q_p / A_i."""
    q_p, dp_rv, p_s = P["Q_p"], P["dp_rv"], P["p_s"]

    def mismatch(p_line: float) -> float:   # residual of the line balance
        v, _, _ = steady_sliding(P, u, p_s=p_line)
        q_rv = q_p * max(0.0, p_line - (p_s - dp_rv)) / dp_rv
        return q_p - q_rv - P["A_i"] * v

    p_line = brentq(mismatch, 0.2 * p_s, p_s, xtol=1e-6, rtol=1e-14)
    v, _, _ = steady_sliding(P, u, p_s=p_line)
    return v, p_line, p_line > p_s - dp_rv


@pytest.mark.parametrize("pump_flow", [None, "10 L/min"])
def test_pump_supply_dips_and_recovers(ideal: ActuatorParameters, pump_flow) -> None:
    p = ideal if pump_flow is None else ideal.with_overrides(Q_p=pump_flow)
    P = p.to_symbol_dict()
    p_s = p.supply_pressure
    u = 3.0
    # flow the moving piston would draw at the nominal supply pressure
    v_const, _, _ = steady_sliding(P, u)
    demand = P["A_i"] * v_const
    v_ref, p_line_ref, relief_open = pump_steady_state(P, u)
    assert relief_open == (demand < P["Q_p"])

    r = simulate(open_loop(p, Profile.steps(u, [(0.5, 0.0)]), 1.2, supply="pump",
                           initial_position=-0.09))
    assert r["x"].max() < p.x_max
    assert r["p_s"][0] == pytest.approx(p_s)
    moving = (r.t >= 0.35) & (r.t < 0.5)
    assert float(np.mean(r["p_s"][moving])) == pytest.approx(p_line_ref, rel=5e-3)
    assert float(np.mean(r["v"][moving])) == pytest.approx(v_ref, rel=5e-3)
    if demand > P["Q_p"]:
        # the pump cannot keep up: the line collapses; the valve passes just Q_p
        assert r["p_s"].min() < 0.9 * p_s
        assert float(np.mean(r["v"][moving])) * P["A_i"] == pytest.approx(P["Q_p"], rel=5e-3)
    else:
        # the relief valve gives up flow: a dip of dp_rv * q_d / Q_p only
        assert r["p_s"].min() < p_s - 0.5 * P["dp_rv"] * demand / P["Q_p"]
        assert r["p_s"].min() > p_s - P["dp_rv"]
    # valve closed again: the line recovers to the relief setting
    rest = r.t >= 1.0
    assert np.all(np.abs(r["p_s"][rest] - p_s) < 0.02 * p_s)
    assert np.all(r["v"][rest] == 0.0)
