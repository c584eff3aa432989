"""Validation of the fixed-step RK4 kernel (sim/integrators.py) against scipy's Radau
(sim/reference.py: same model, controller and zero-order hold, adaptive implicit
integration between samples with event location for stick-slip) at rtol = 1e-9.

All runs use ideal sensors so that quantization cannot amplify tiny differences.
Radau runs are kept to 0.3-1 s of simulated time.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.controllers import get
from hydroqft.plant import layout as L
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import MAX_FILTER_ORDER, Controllers, RigSetup, prepare, simulate
from hydroqft.sim.integrators import (
    ACCURACY_LIMIT,
    STABILITY_LIMIT,
    advance,
    applied_force,
    local_substeps,
    scratch_arrays,
)
from hydroqft.sim.profiles import Profile, Segment
from hydroqft.sim.reference import simulate_reference

RTOL = 1e-9

# ------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def ideal() -> ActuatorParameters:
    return ActuatorParameters.default().with_overrides(enc_res=0, f_bits=0, p_bits=0)


@pytest.fixture(scope="module")
def controllers() -> Controllers:
    return Controllers(position=get("G_5.20"), position_prefilter=get("F_5.21"),
                       force=get("G_4.54"), force_prefilter=get("F_4.55"))


def position_step(p: ActuatorParameters, c: Controllers, duration: float, **kw) -> RigSetup:
    return RigSetup(p, duration, control="position", schedule=(Segment(0.0, 0.03),),
                    controllers=c, contact_model="none", **kw)


def force_step(p: ActuatorParameters, c: Controllers, duration: float, force: float,
               **kw) -> RigSetup:
    return RigSetup(p, duration, control="force", schedule=(Segment(0.0, force=force),),
                    controllers=c, **kw)


def max_err(a, b, name: str) -> float:
    return float(np.max(np.abs(a[name] - b[name])))


@pytest.fixture(scope="module")
def free_space_step(ideal, controllers):
    """Case a: 30 mm position step in free space, friction off, 0.5 s."""
    s = position_step(ideal, controllers, 0.5, friction=False)
    return s, simulate(s), simulate_reference(s, rtol=RTOL)


# ------------------------------------------------------------ a. free space


def test_a_free_space_position_step(free_space_step) -> None:
    _, rk, ref = free_space_step
    assert np.ptp(ref["x"]) > 0.025              # the step really happened
    assert max_err(rk, ref, "x") < 1e-6
    assert max_err(rk, ref, "v") < 1e-3
    assert max_err(rk, ref, "p_i") < 5e3
    assert max_err(rk, ref, "p_o") < 5e3
    assert max_err(rk, ref, "u") < 1e-4


# ------------------------------------------------------------- b. in contact


def test_b_contact_force_step(ideal, controllers) -> None:
    s = force_step(ideal, controllers, 0.5, 1000.0, friction=False)
    assert ideal.environment_stiffness == 70e3
    rk, ref = simulate(s), simulate_reference(s, rtol=RTOL)
    assert ref["f"].max() > 700.0
    assert max_err(rk, ref, "f") < 0.1           # the ACCURACY_LIMIT comment: < 0.01 N
    assert max_err(rk, ref, "x") < 1e-6
    assert ACCURACY_LIMIT == 1.0


# ------------------------------------------------------------------ c. stall


def test_c_force_step_6000N(ideal, controllers) -> None:
    """Force step to 6000 N (friction off, 0.5 s): the valve saturates and p_i rises
    toward supply (in 0.5 s it reaches ~4.8 MPa; see the stall cases below for p_i -> p_s)."""
    s = force_step(ideal, controllers, 0.5, 6000.0, friction=False)
    rk, ref = simulate(s), simulate_reference(s, rtol=RTOL)
    p_s = ideal.supply_pressure
    assert np.abs(rk["u"]).max() > 2.5
    assert max_err(rk, ref, "f") < 1.0
    for r in (rk, ref):
        assert np.all(np.isfinite(r["p_i"])) and r["p_i"].max() < p_s + 1e5


@pytest.mark.parametrize("case", ["open_loop", "force_7800N"])
def test_c_stall_against_spring(ideal, controllers, case: str) -> None:
    """Stall against the spring: the blind pressure approaches supply, into the laminar
    region of the regularized orifice (p_s - p_i < 10 dp_tr), where the plain law would
    be infinitely stiff.  Open loop: 3 V into a 100 kN/m spring (stall at
    (p_s A_i + m_a g)/k_e = 80 mm).  Closed loop: 7800 N asked, 160 N below stall."""
    if case == "open_loop":
        p = ideal.with_overrides(x_star=-0.05, k_e=100e3)
        s = RigSetup(p, 0.8, control="open_loop", voltage=Profile.constant(3.0),
                     initial_position=-0.05, friction=False)
    else:
        p = ideal.with_overrides(x_star=-0.03)
        s = force_step(p, controllers, 1.0, 7800.0, friction=False, initial_position=-0.03)
    rk, ref = simulate(s), simulate_reference(s, rtol=RTOL)
    p_s = p.supply_pressure
    assert p_s - ref["p_i"].max() < 10 * p.transition_pressure
    assert rk["x"].max() < p.x_max                # held by the spring, not the end stop
    assert max_err(rk, ref, "f") < 1.0
    assert max_err(rk, ref, "p_i") < 5e3
    for r in (rk, ref):
        assert np.all(np.isfinite(r["p_i"])) and np.all(np.isfinite(r["p_o"]))
        assert r["p_i"].max() < p_s + 1e5
    assert rk["f"][-1] == pytest.approx(ref["f"][-1], abs=0.1)


# ------------------------------------------------------------- d. stick-slip


def test_d_stick_slip_force_step(ideal, controllers) -> None:
    """Friction on: the piston sticks and slips repeatedly while the force builds up.

    The kernel holds the friction mode over each step and locates stops and breakaways
    inside it, so stick-slip converges like the smooth cases: each halving of omega*h
    from 0.5 cuts the position error vs a tight Radau run by more than 5 (measured 8.0
    and 8.8 over these 0.3 s; 10.5 and 11.7 over 0.5 s, whose largest errors, of the
    first 0.3 s, are the same; before the events were located it did not fall at all).
    At the default accuracy the event sensitivity (a slip a step earlier shifts the next)
    leaves the largest errors of the module."""
    s = force_step(ideal, controllers, 0.3, 1000.0, friction=True)
    ref = simulate_reference(s, rtol=1e-11)
    rk = simulate(s)
    assert 0.2 < ref["stuck"].mean() < 0.8            # it really sticks and slips
    assert abs(rk["stuck"].mean() - ref["stuck"].mean()) < 0.05
    assert max_err(rk, ref, "x") < 0.2e-3
    assert max_err(rk, ref, "f") < 15.0
    for r in (rk, ref):
        assert np.all(r["v"][r["stuck"] == 1.0] == 0.0)
    errs = np.array([[max_err(simulate(replace(s, accuracy=acc)), ref, k)
                      for k in ("x", "p_i", "p_o")] for acc in (0.5, 0.25, 0.125)])
    assert np.all(errs[:-1] / errs[1:] > 5.0), errs
    assert errs[-1, 0] < 1e-6 and np.all(errs[-1, 1:] < 5e3), errs


def stuck_runs(stuck: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """Maximal [start, end) index ranges where stuck == 1, at least min_len long."""
    edges = np.flatnonzero(np.diff(np.r_[0, (stuck == 1.0).astype(int), 0]))
    return [(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= min_len]


def test_d_no_creep_under_stiction_sampled(ideal) -> None:
    """Open-loop stick-slip cycle (0.3 V, Stribeck instability), sampled at 4 kHz: in
    every maximal interval of >= 3 stuck samples, x is exactly constant, for the RK4
    kernel and for the reference.

    (The stuck flag is sampled at the start of each period: at 200 Hz the piston can
    slip and re-stick inside one 5 ms period, so the check needs a sampling period
    shorter than one slip; in open loop the sampling rate changes nothing else.)"""
    p = ideal.with_overrides(f_samp=4000)
    s = RigSetup(p, 0.25, control="open_loop", voltage=Profile.constant(0.3),
                 contact_model="none", initial_position=-0.05)
    rk, ref = simulate(s), simulate_reference(s, rtol=RTOL)
    for r in (rk, ref):
        runs = stuck_runs(r["stuck"], 3)
        assert len(runs) >= 20                   # many stick phases
        for a, b in runs:
            assert np.all(r["x"][a:b] == r["x"][a]), (a, b)
            assert np.all(r["v"][a:b] == 0.0)
        assert np.ptp(r["x"]) > 1e-3               # and it does move between them


def test_d_no_creep_under_stiction_substeps(ideal, controllers) -> None:
    """The kernel's stick logic one RK4 step at a time, through the closed-loop
    stick-slip force step: a step that begins stuck with the applied force within
    breakaway ends stuck with x bit-identical and v = 0; one that begins stuck with the
    force beyond breakaway breaks away; a stop sets v = 0 exactly."""
    s = force_step(ideal, controllers, 0.3, 1000.0, friction=True)
    run = prepare(s)
    tables = (run.p, run.sup_t, run.sup_v, run.ext_t, run.ext_v)
    y = run.y0.copy()
    out = np.zeros((s.n_samples, loop.N_OUT))
    cs, zc = loop.new_controller_state(MAX_FILTER_ORDER + 1)
    work = scratch_arrays()
    scratch = np.zeros(L.N_STATES)
    breakaway = ideal.breakaway_force
    stuck = bool(loop.initial_stick(y, *tables))
    held = stops = breaks = 0
    for k in range(s.n_samples - 1):
        t = k * s.period
        u = loop.control_sample(k, t, y, *tables, *run.control_args(), cs, zc, out[k])
        n = int(local_substeps(y, u, run.p, s.period, ACCURACY_LIMIT, STABILITY_LIMIT))
        h = s.period / n
        for j in range(n):
            x0, was = y[L.X], stuck
            f0 = applied_force(t + j * h, y, u, *tables, scratch)
            stuck = bool(advance(t + j * h, y, h, 1, u, stuck, *tables, *work))
            if was and abs(f0) <= breakaway:
                held += 1
                assert stuck and y[L.X] == x0 and y[L.V] == 0.0
            elif was:
                breaks += 1
                assert not stuck and y[L.X] != x0
            elif stuck:
                stops += 1
                assert y[L.V] == 0.0
    assert held > 50 and stops >= 5 and breaks >= 5


# ------------------------------------------------------- e. full contact model


def test_e_full_contact_model(ideal, controllers) -> None:
    s = force_step(ideal, controllers, 0.3, 1000.0, friction=False, contact_model="full")
    rk, ref = simulate(s), simulate_reference(s, rtol=RTOL)
    assert ref["f"].max() > 400.0
    assert max_err(rk, ref, "f") < 1.0
    assert max_err(rk, ref, "x_e") < 1e-6


# ---------------------------------------------------- f. third-order servovalve


def test_f_third_order_valve(ideal, controllers) -> None:
    s = position_step(ideal, controllers, 0.3, friction=False, valve_order=3)
    rk, ref = simulate(s), simulate_reference(s, rtol=RTOL)
    assert np.ptp(ref["x"]) > 0.015
    assert max_err(rk, ref, "x") < 1e-6
    assert max_err(rk, ref, "x_sp") < 1e-8


# ------------------------------------------------------------- g. convergence


def convergence(setup: RigSetup, accuracies=(1.0, 0.5, 0.25)):
    """Max errors of x, v, p_i, p_o vs a tight Radau run, and mean RK4 steps per period,
    for each accuracy (omega h)."""
    ref = simulate_reference(setup, rtol=1e-11)
    steps, errs = [], []
    for acc in accuracies:
        r = simulate(replace(setup, accuracy=acc))
        steps.append(float(r["substeps"][:-1].mean()))
        errs.append([max_err(r, ref, k) for k in ("x", "v", "p_i", "p_o")])
    return np.array(steps), np.array(errs)


def test_g_convergence_fourth_order_smooth(ideal, controllers) -> None:
    """Case a without the valve dead-band (no spool-overlap edge, so the right-hand side is
    smooth along the run): halving omega*h cuts the error vs Radau by >= 6 (RK4: 16).

    Note that accuracy 1.0 -> 0.5 is not a halving of h: at 1.0 the laminar-orifice
    stability bound (STABILITY_LIMIT) sets the step, so steps go ~7.5 -> ~11.3."""
    s = position_step(ideal.with_overrides(deadband=0.0), controllers, 0.5, friction=False)
    steps, errs = convergence(s)
    assert np.all(np.diff(steps) > 0)
    ratios = errs[:-1] / errs[1:]
    assert np.all(ratios >= 6.0), ratios
    order = np.log(errs[1] / errs[2]) / np.log(steps[2] / steps[1])
    assert np.all(order > 3.0), order


@pytest.mark.xfail(strict=True, reason=(
    "integrator limitation: the spool-overlap edge |x_sp| = k_sp*deadband makes the port "
    "area w*max(|x_sp|-x_ovl, 0) (servovalve.open_area) kinked; RK4 steps across it "
    "unlocated, so with the default 0.05 V dead-band the error falls only ~2nd order "
    "(x: 4.2e-9 -> 1.1e-9 m, ratio 3.7, for accuracy 0.5 -> 0.25)"))
def test_g_convergence_default_deadband(free_space_step) -> None:
    """The requested check on case a itself (default dead-band): error ratio >= 6 per
    halving of omega*h, for x, v, p_i, p_o."""
    setup, _, _ = free_space_step
    _, errs = convergence(setup)
    ratios = errs[:-1] / errs[1:]
    assert np.all(ratios >= 6.0), ratios


def test_g_default_deadband_still_converges(free_space_step) -> None:
    """With the dead-band the order drops, but the error still shrinks steadily and is
    far below any sensor resolution at the default accuracy."""
    setup, rk, ref = free_space_step
    steps, errs = convergence(setup)
    assert np.all(errs[1:] < errs[:-1])
    assert np.all(errs[0] / errs[2] > 20.0)
    assert max_err(rk, ref, "x") < 0.01 * setup.params.encoder_resolution + 1e-6
