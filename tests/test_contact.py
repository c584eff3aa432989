"""Contact-task analysis (hydroqft.contact): closed-loop poles of both modes over
the thesis families against independent references, reset vs bumpless switching on
Table 6.1, and chattering at the threshold (Sec. 6.2)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.signal import cont2discrete

from hydroqft.contact import (
    chattering_demo,
    closed_loop_polynomial,
    compare_switching,
    contact_mode_poles,
    mode_poles,
    thesis_mode_poles,
)
from hydroqft.controllers.library import PAIRS, get
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction, tustin
from hydroqft.qft.design import load_design
from hydroqft.qft.templates import PlantFamily

POS = tuple(get(n) for n in PAIRS["position"])            # G_5.20, F_5.21
FRC = tuple(get(n) for n in PAIRS["force-nonlinear"])     # G_4.54, F_4.55


@pytest.fixture(scope="module")
def families():
    return load_design("position").family, load_design("force_nonlinear").family


@pytest.fixture(scope="module")
def comparison():
    return compare_switching("table6.1")


def _tfs(family):
    return family._tfs


# ---------------------------------------------------------------- mode poles
def test_thesis_controllers_stabilize_both_families_at_200_hz(families):
    pos_fam, frc_fam = families
    r = contact_mode_poles(POS, FRC, pos_fam, frc_fam, sample_rate=200.0)
    assert len(r.position.plants) == 108 and len(r.force.plants) == 216
    assert r.all_stable
    # slowest closed-loop pole: the plant's near-integrator pole against the zero at
    # 2.9 rad/s (position) / 3.8 rad/s (force): |z| = exp(-1.4 rad/s / 200 Hz)
    assert r.position.max_spectral_radius == pytest.approx(0.99300, abs=1e-5)
    assert r.force.max_spectral_radius == pytest.approx(0.99023, abs=1e-5)
    assert r.position.worst.index == 8 and r.force.worst.index == 16
    # sampling at 200 Hz costs damping (continuous force loop: zeta >= 0.35)
    assert r.position.least_damped.damping == pytest.approx(0.301, abs=2e-3)
    assert r.force.least_damped.damping == pytest.approx(0.216, abs=2e-3)
    assert r.force.least_damped.frequency == pytest.approx(77.7, abs=0.5)
    assert thesis_mode_poles().to_json() == r.to_json()
    json.dumps(r.to_json(per_plant=True))


@pytest.mark.parametrize("which", ["position", "force"])
def test_discrete_poles_tend_to_exp_of_continuous_poles(families, which):
    """Independent reference: np.roots of the continuous characteristic polynomial
    den_G den_P + num_G num_P, mapped by z = exp(s T). At 20 kHz every pole of every
    plant agrees within 5e-5 in z and 0.5 % in s (the ZOH/Tustin error is O(T):
    2 % at 2 kHz)."""
    G = POS[0] if which == "position" else FRC[0]
    plants = _tfs(families[0] if which == "position" else families[1])
    fs = 20e3
    r = mode_poles(G, None, plants, sample_rate=fs)
    worst_z = worst_s = 0.0
    for P, pp in zip(plants, r.plants, strict=True):
        sc = np.roots(np.polyadd(np.polymul(G.den_coeffs, P.den_coeffs),
                                 np.polymul(G.num_coeffs, P.num_coeffs)))
        zd = np.array(pp.poles)
        assert zd.size == sc.size
        cost = np.abs(np.exp(sc / fs)[:, None] - zd[None, :])
        i, j = linear_sum_assignment(cost)
        worst_z = max(worst_z, cost[i, j].max())
        worst_s = max(worst_s, np.max(np.abs(np.log(zd[j]) * fs - sc[i]) / np.abs(sc[i])))
        assert pp.stable == bool(np.all(sc.real < 0))
    assert worst_z < 5e-5
    assert worst_s < 5e-3


def test_poles_are_the_roots_of_the_simulators_characteristic_polynomial(families):
    """At 200 Hz the eigenvalues equal the roots of A_G A_P + B_G B_P built from the
    simulator's own Tustin coefficients (hydroqft.lti.tustin) and scipy's ZOH."""
    for G, fam in ((POS[0], families[0]), (FRC[0], families[1])):
        plants = _tfs(fam)[::7]
        r = mode_poles(G, None, plants, sample_rate=200.0)
        for P, pp in zip(plants, r.plants, strict=True):
            zr = np.roots(closed_loop_polynomial(G, P, 200.0))
            cost = np.abs(zr[:, None] - np.array(pp.poles)[None, :])
            i, j = linear_sum_assignment(cost)
            assert cost[i, j].max() < 1e-8


def _impulse(G: TransferFunction, P: TransferFunction, fs: float, n: int) -> np.ndarray:
    """Brute force: the sampled loop run sample by sample, G from the simulator's
    Tustin coefficients, P by ZOH (scipy), both in direct form II transposed."""
    d = tustin(G, fs)
    bg, ag = np.asarray(d.b), np.asarray(d.a)
    num, den, _ = cont2discrete((P.num_coeffs, P.den_coeffs), 1.0 / fs, method="zoh")
    num, den = np.squeeze(num), np.squeeze(den)
    bp, ap = num / den[0], den / den[0]
    assert abs(bp[0]) < 1e-15                  # strictly proper: no algebraic loop
    zg, zp = np.zeros(ag.size - 1), np.zeros(ap.size - 1)
    y = np.zeros(n)
    for k in range(n):
        yk = zp[0]
        e = (1.0 if k == 0 else 0.0) - yk
        u = bg[0] * e + zg[0]
        zg = np.append(zg[1:], 0.0) + bg[1:] * e - ag[1:] * u
        zp = np.append(zp[1:], 0.0) + bp[1:] * u - ap[1:] * yk
        y[k] = yk
    return y


@pytest.mark.parametrize("which", ["position", "force"])
@pytest.mark.parametrize("gain", [1.0, 20.0])
def test_stability_verdict_matches_a_brute_force_impulse_response(families, which, gain):
    """The thesis gain (stable) and 20 times it (beyond the gain margin: unstable for
    the worst plants) on the worst plant and plant 0; the growth rate of the impulse
    response over 450 samples matches the spectral radius."""
    G = (POS[0] if which == "position" else FRC[0]) * gain
    fam = families[0] if which == "position" else families[1]
    worst = mode_poles(G, None, fam, sample_rate=200.0).worst.index
    verdicts = {}
    for k in sorted({worst, 0}):
        P = _tfs(fam)[k]
        pp = mode_poles(G, None, [P], sample_rate=200.0).plants[0]
        y = _impulse(G, P, 200.0, 1000)
        a, b = np.max(np.abs(y[500:550])), np.max(np.abs(y[950:1000]))
        rate = (b / a) ** (1.0 / 450)
        assert pp.stable == (b < a)
        assert rate == pytest.approx(pp.spectral_radius, abs=3e-3)
        verdicts[k] = pp.stable
    assert verdicts[worst] is (gain == 1.0)
    assert mode_poles(G, None, fam, sample_rate=200.0).all_stable is (gain == 1.0)


def test_mode_poles_validates_its_input():
    G = FRC[0]
    with pytest.raises(HydroqftError, match="empty"):
        mode_poles(G, None, [], sample_rate=200.0)
    with pytest.raises(HydroqftError, match="plant 1: .*NaN or inf"):
        mode_poles(G, None, [([1.0], [1.0, 1.0]), ([float("nan")], [1.0, 1.0])],
                   sample_rate=200.0)
    with pytest.raises(HydroqftError, match="non-finite"):       # overflows when sampled
        mode_poles(G, None, [TransferFunction([1.0], [1e-300, 1.0])], sample_rate=200.0)
    # (num, den) pairs are accepted as plants
    fam0 = _tfs(load_design("force_nonlinear").family)[0]
    assert mode_poles(G, None, [(fam0.num_coeffs, fam0.den_coeffs)], sample_rate=200.0
                      ).plants[0].spectral_radius == pytest.approx(0.96676, abs=1e-5)
    with pytest.raises(HydroqftError, match="sample_rate"):
        mode_poles(G, None, [TransferFunction([1.0], [1.0, 1.0])], sample_rate=0.0)
    data = PlantFamily.from_frequency_data([1.0, 2.0], [[1.0 + 1j, 2.0]])
    with pytest.raises(HydroqftError, match="frequency data"):
        mode_poles(G, None, data, sample_rate=200.0)
    with pytest.raises(HydroqftError, match="not proper"):
        mode_poles(G, TransferFunction([1.0, 0.0, 0.0], [1.0, 1.0]), [POS[0]],
                   sample_rate=200.0)


# ---------------------------------------------------------------- switching
def test_table_6_1_targets_are_met_with_either_switch(comparison):
    assert comparison.scenario == "table6.1"
    assert [v.name for v in comparison.variants] == ["reset", "bumpless"]
    for v in comparison.variants:
        assert v.targets_met
        forces = {s["target"]: s["final_value"] for s in v.force_segments}
        assert set(forces) == {500.0, 1000.0}
        for target, final in forces.items():
            assert abs(final - target) <= 0.02 * target
        pos = v.position_segments
        assert [s["target"] for s in pos] == [0.02, 0.02]
        assert all(abs(s["final_value"] - 0.02) <= 0.5e-3 for s in pos)
        assert v.switches == 2 and v.rebounds == 0
        # one contact event; the approach is faster than the prefiltered reference
        # (Filippov uniqueness, Sec. 6.2.2), from the runner's contact_events
        assert len(v.contact_events) == 1 and v.filippov_unique
        ev = v.contact_events[0]
        assert ev["approach_velocity"] > ev["desired_velocity"] > 0
        assert ev == v.metrics["contact_events"][0]
        f500 = v.force_segments[0]
        assert f500["from"] == pytest.approx(4.29)             # switch into force control
        assert f500["overshoot_percent"] < 1.0
        assert 0.5 < f500["settling_time"] < 1.0
    json.dumps(comparison.to_json())


def test_bumpless_transfer_keeps_u_continuous_at_the_switches(comparison):
    reset, bump = comparison.variant("reset"), comparison.variant("bumpless")
    assert [j["to"] for j in reset.u_jumps] == ["force", "position"]
    assert [j["to"] for j in bump.u_jumps] == ["force", "position"]
    # reset: the force controller starts from rest, u drops from ~0.47 V to ~0
    r_in, r_out = (j["u_jump"] for j in reset.u_jumps)
    b_in, b_out = (j["u_jump"] for j in bump.u_jumps)
    assert r_in == pytest.approx(0.468, abs=0.01)
    assert r_out == pytest.approx(0.232, abs=0.01)     # 0.243 before events were located
    assert b_in < 0.005 and b_out < 0.01
    assert b_in < 0.02 * r_in and b_out < 0.05 * r_out
    # the reset jump is the largest step of u (0.464 V; the largest elsewhere 0.235 V)
    assert reset.max_u_jump > 1.5 * reset.max_u_step_elsewhere > bump.max_u_jump
    with pytest.raises(HydroqftError, match="no variant"):
        comparison.variant("smooth")


def test_compare_switching_rejects_non_contact_scenarios_and_bad_fields():
    with pytest.raises(HydroqftError, match="not a contact task"):
        compare_switching("fig4.20")
    with pytest.raises(HydroqftError, match="unknown field"):
        compare_switching("table6.1", switching={"bumpless": True})


def test_hysteresis_or_dwell_remove_chattering_at_a_threshold_setpoint():
    """Builds on tests/test_rig.py::test_hysteresis_and_dwell_prevent_chattering (a 0 N
    set-point inside the spring: a contact limit cycle); here the force set-point is
    the threshold itself with 5 N rms load-cell noise."""
    d = chattering_demo()
    plain = d.switches(0.0, 0.0)
    assert plain > 40                          # 88 measured (150 before the rig located
    #                                            stick-slip events inside the step)
    assert d.switches(20.0, 0.0) == 1          # into force control, and it stays there
    assert d.switches(20.0, 0.5) == 1
    assert 1 < d.switches(0.0, 0.5) <= 2 * int(4.0 / 0.5) + 1     # 15 measured
    hyst = next(c for c in d.cases if c["hysteresis"] == 20.0 and c["min_dwell"] == 0.0)
    assert hyst["final_force_mean"] == pytest.approx(50.0, abs=2.0)
    json.dumps(d.to_json())


def test_compare_switching_runs_on_the_rig_it_is_given(monkeypatch):
    """The reset-vs-bumpless runs use the given rig under the scenario's own values
    (reproduce passes the user's --config rig)."""
    import hydroqft.sim.runner as runner
    from hydroqft.params import ActuatorParameters

    seen = []
    real = runner.run_scenario

    def spy(sc, **kw):
        seen.extend(setup.params for _, setup in sc.runs)
        return real(sc, **kw)

    monkeypatch.setattr(runner, "run_scenario", spy)
    rig = ActuatorParameters.default().with_overrides(m_a=25.0, p_s="2000 psi")
    compare_switching("table6.1", params=rig)
    assert seen and all(p.mass == 25.0 for p in seen)
    assert all(p.supply_pressure == pytest.approx(2000 * 6894.757293168) for p in seen)
    assert all(p.environment_stiffness == 35e3 for p in seen)      # table6.1's own k_e
