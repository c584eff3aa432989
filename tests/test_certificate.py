"""Contact-task stability certificate (Sec. 6.2.3): Lyapunov functions per mode, the
dwell time for any contact sequence, the transition per contact event, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.contact import closed_loop_matrix
from hydroqft.contact.certificate.dwell import (
    adversarial_growth,
    cycle_matrix,
    pair_dwell,
    periodic_divergence,
    refine_pair_dwell,
    required_dwell,
    switch_matrix,
)
from hydroqft.contact.certificate.events import bouncing_validation
from hydroqft.contact.certificate.family import configured_dwell_samples
from hydroqft.contact.certificate.modes import (
    common_lyapunov,
    contraction_factor,
    df2t_matrices,
    df2t_steady_state,
    member_lyapunov,
    sampled_mode,
)
from hydroqft.controllers.library import get
from hydroqft.lti import tustin
from hydroqft.qft.design import load_design
from hydroqft.sim.loop import filter_step


def _distinct(tfs):
    out, seen = [], set()
    for tf in tfs:
        key = (tuple(tf.num_coeffs), tuple(tf.den_coeffs))
        if key not in seen:
            seen.add(key)
            out.append(tf)
    return out


@pytest.fixture(scope="module")
def position_mode():
    return sampled_mode("position", get("G_5.20"), get("F_5.21"),
                        load_design("position").family, sample_rate=200.0)


def _rot(theta):
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


# --------------------------------------------------------------------------- realizations
def test_df2t_state_space_is_the_simulator_filter():
    d = tustin(get("G_5.20"), 200.0)
    A, B, C, D = df2t_matrices(d.b, d.a)
    rng = np.random.default_rng(1)
    e = rng.standard_normal(200)
    z_sim = np.zeros(9)
    z = np.zeros(A.shape[0])
    b = np.zeros(9)
    a = np.zeros(9)
    b[: len(d.b)] = d.b
    a[: len(d.a)] = d.a
    for ek in e:
        y_sim = filter_step(b, a, len(d.a) - 1, z_sim, ek)
        y = C @ z + D * ek
        z = A @ z + B * ek
        assert y == pytest.approx(y_sim, rel=1e-12, abs=1e-9)
    # the bumpless hold state outputs the held value with zero error
    hold = df2t_steady_state(d.b, d.a, 0.0, 1.0)
    assert C @ hold == pytest.approx(1.0)
    assert A @ hold == pytest.approx(hold)


def test_mode_poles_equal_contact_closed_loop_matrix(position_mode):
    n = position_mode.n_plant + position_mode.n_controller
    for m in position_mode.members:
        ours = np.sort_complex(np.linalg.eigvals(m.A[:n, :n]))
        ref = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(get("G_5.20"), m.plant,
                                                                   200.0)))
        np.testing.assert_allclose(ours, ref, atol=1e-10)
    # the prefilter block is the Tustin prefilter's poles
    pf = np.sort_complex(np.roots(tustin(get("F_5.21"), 200.0).a))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(
        position_mode.members[0].A[n:, n:])), pf, atol=1e-12)


def test_member_lyapunov_solves_the_equation_and_certifies_rho(position_mode):
    A = position_mode.members[0].A
    P = member_lyapunov(A)
    np.testing.assert_allclose(A.T @ P @ A - P, -np.eye(A.shape[0]), atol=1e-6 * np.abs(P).max())
    r = float(np.max(np.abs(np.linalg.eigvals(A))))
    rho = r + 0.5 * (1 - r)
    P2 = member_lyapunov(A / 1.0, rho)
    assert contraction_factor(A, P2) <= rho + 1e-9


# --------------------------------------------------------------------------- common P
def test_common_p_satisfies_lmi_at_every_member_and_fails_destabilized():
    tfs = [tf for tf in _distinct(load_design("position").family.transfer_functions)
           if tf.num_coeffs[0] < 1.0]                   # the a1 = 0.77 slice (9 members)
    mode = sampled_mode("position", get("G_5.20"), get("F_5.21"), tfs, sample_rate=200.0)
    c = common_lyapunov(mode.matrices)
    assert c.feasible and c.P is not None
    P = c.P
    lam = np.linalg.eigvalsh(P)
    assert lam[0] > 0
    radii = [float(np.max(np.abs(np.linalg.eigvals(A)))) for A in mode.matrices]
    assert max(radii) <= c.rho < 1.0
    for A in mode.matrices:
        worst = np.max(np.linalg.eigvalsh(A.T @ P @ A - c.rho ** 2 * P))
        assert worst <= 1e-9 * lam[-1]
        assert contraction_factor(A, P) <= c.rho + 1e-12
    # a destabilized loop (controller gain x40): no Lyapunov function, and this P grows
    hot = sampled_mode("position", 40.0 * get("G_5.20"), get("F_5.21"), tfs,
                       sample_rate=200.0)
    bad = common_lyapunov(hot.matrices)
    assert not bad.feasible and bad.P is None and "not stable" in bad.reason
    assert max(contraction_factor(A, P) for A in hot.matrices) > 1.0


def test_thesis_position_family_has_no_common_p(position_mode):
    # every member is stable, but the 5x gain range admits no single quadratic V
    assert all(m.spectral_radius < 1 for m in position_mode.members)
    c = common_lyapunov(position_mode.matrices)
    assert not c.feasible and "no common quadratic" in c.reason


# --------------------------------------------------------------------------- dwell time
def test_dwell_tight_on_scaled_rotations_with_amplifying_switch():
    # modes a R(0.3), b R(1.1); a switch amplifies by m: cycle spectral radius
    # m^2 a^tau_a b^tau_b exactly, so with tau_a = 1 periodic switching diverges iff
    # m^2 a b^tau_b > 1: tau_b = 9 diverges (1.087), 10 is the exact dwell
    a, b, m = 0.9, 0.8, 3.0
    Aa, Ab = a * _rot(0.3), b * _rot(1.1)
    Mab, Mba = m * Aa, m * Ab
    pd = pair_dwell(Aa, Ab, Mab, Mba)
    exact = math.floor(math.log(m * m * a) / -math.log(b)) + 1
    assert exact == 10
    assert pd.dwell_b == exact
    assert pd.rho_a == pytest.approx(a) and pd.rho_b == pytest.approx(b)
    grid = periodic_divergence(Aa, Ab, Mab, Mba, max_a=5, max_b=15)
    assert grid[0, exact - 2] > 1.0 > grid[0, exact - 1]
    assert np.all(grid[:, exact - 1:] < 1.0)
    assert adversarial_growth(Aa, Ab, Mab, Mba, dwell_a=1, dwell_b=exact) < 1e-3
    assert refine_pair_dwell(Aa, Ab, Mab, Mba, upper=30) == exact   # the LMI is tight too
    assert adversarial_growth(Aa, Ab, Mab, Mba, dwell_a=1, dwell_b=exact - 1,
                              sequences=1, cycles=400) > 1e6


def test_periodic_divergence_is_the_spectral_radius_of_every_cycle_matrix():
    """The batched grid against cycle_matrix's own product, one sequence at a time."""
    rng = np.random.default_rng(7)
    Aa, Ab = rng.normal(size=(4, 4)), rng.normal(size=(6, 6))
    Aa *= 0.95 / np.max(np.abs(np.linalg.eigvals(Aa)))
    Ab *= 0.97 / np.max(np.abs(np.linalg.eigvals(Ab)))
    Mab, Mba = rng.normal(size=(6, 4)), rng.normal(size=(4, 6))
    grid = periodic_divergence(Aa, Ab, Mab, Mba, max_a=7, max_b=11)
    ref = np.array([[np.max(np.abs(np.linalg.eigvals(cycle_matrix(Aa, Ab, Mab, Mba, ta, tb))))
                     for tb in range(1, 12)] for ta in range(1, 8)])
    np.testing.assert_allclose(grid, ref, rtol=1e-10)
    assert grid.max() > 1.0 > grid.min()        # divergent and contracting cycles both


def test_dwell_on_stable_modes_whose_fast_switching_diverges():
    # each mode is stable (spectral radius 0.9), A_b^1 A_a^1 has radius 8.8
    lam, k = 0.9, 3.0
    Aa = lam * np.array([[1.0, k], [0.0, 1.0]])
    Ab = lam * np.array([[1.0, 0.0], [k, 1.0]])
    Mab, Mba = Aa, Ab                            # plain switch: the state is kept
    assert max(abs(np.linalg.eigvals(Ab @ Aa))) > 8
    pd = pair_dwell(Aa, Ab, Mab, Mba)
    assert pd.dwell_b is not None
    grid = periodic_divergence(Aa, Ab, Mab, Mba, max_a=40, max_b=pd.dwell_b + 20)
    assert grid[0, 0] > 1.0                      # fast switching diverges
    assert np.all(grid[:, pd.dwell_b - 1:] < 1.0)  # nothing diverges at the dwell
    assert adversarial_growth(Aa, Ab, Mab, Mba, dwell_a=1, dwell_b=pd.dwell_b) < 1.0
    div_b = np.argwhere(grid > 1.0)[:, 1].max() + 1
    assert div_b < pd.dwell_b                    # a divergent sequence below it exists
    lmi = refine_pair_dwell(Aa, Ab, Mab, Mba, upper=pd.dwell_b)
    assert lmi is not None and div_b < lmi <= pd.dwell_b
    assert np.all(grid[:, lmi - 1:] < 1.0)


def test_required_dwell_formula():
    # mu^2 rho_b^(2(tau-1)) < 1 with rho_a irrelevant at tau_a = 1
    assert required_dwell(0.9, 0.5, 4.0, 4.0) == 4     # 16 * 0.25^(tau-1) < 1: tau-1 > 2
    assert required_dwell(0.9, 0.5, 3.0, 3.0) == 3     # 9 * 0.25^(tau-1) < 1: tau-1 > 1.58
    assert required_dwell(0.9, 0.5, 0.5, 0.5) == 1
    assert required_dwell(0.9, 1.0, 2.0, 2.0) is None
    assert configured_dwell_samples(0.0, 200.0) == 1
    assert configured_dwell_samples(0.05, 200.0) == 10


def test_switch_matrix_reset_and_bumpless(position_mode):
    force = sampled_mode("force", get("G_4.54"), get("F_4.55"),
                         load_design("force_nonlinear").family, sample_rate=200.0)
    ke = 35e3
    M0 = switch_matrix(position_mode, 0, force, ke, bumpless=False)
    M1 = switch_matrix(position_mode, 0, force, ke, bumpless=True)
    npl, nc = force.n_plant, force.n_controller
    assert np.all(M0[npl:npl + nc] == 0.0)
    mem = position_mode.members[0]
    xi = np.random.default_rng(0).standard_normal(position_mode.n_states)
    # plant: one position-mode step, then (x, x') -> k_e (x, x')
    np.testing.assert_allclose(M1[:npl] @ xi, ke * (mem.A @ xi)[:npl])
    # bumpless: the incoming controller outputs the last position-mode control
    Cg = df2t_matrices(*force.controller)[2]
    assert Cg @ (M1[npl:npl + nc] @ xi) == pytest.approx(mem.K_u @ xi)
    # prefilter: started at its steady state on the measured force
    assert (M1 @ xi)[npl + nc:] == pytest.approx(force.prefilter_state * (M1 @ xi)[0])
    C = cycle_matrix(mem.A, force.members[0].A, M0,
                     switch_matrix(force, 0, position_mode, 1 / ke, bumpless=False), 1, 1)
    assert C.shape == (position_mode.n_states,) * 2


# --------------------------------------------------------------------------- the rig
def test_bouncing_run_respects_the_configured_dwell():
    rows = bouncing_validation({"dwell": 30, "none": 1}, duration=2.5, moving=1.5)
    by = {r["label"]: r for r in rows}
    assert all(r["bounded"] for r in rows)
    assert by["none"]["switches"] > 4            # the environment forces repeated contact
    assert by["dwell"]["shortest_force_segment"] is None or \
        by["dwell"]["shortest_force_segment"] >= 30


@pytest.fixture(scope="module")
def certify_json():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["contact", "certify", "--json"])
    return rc, json.loads(buf.getvalue())


def test_cli_contact_certify_json(certify_json):
    rc, j = certify_json
    assert rc == 0
    assert set(j) >= {"certified", "reasons", "overrides", "sample_rate_hz", "family", "modes",
                      "dwell", "configured", "transition", "bouncing", "seconds"}
    assert j["certified"] is True and j["reasons"] == [] and j["sample_rate_hz"] == 200.0
    assert set(j["modes"]) == {"position", "force"}
    for m in j["modes"].values():
        assert m["all_stable"] and m["rho"] < 1
        assert {"feasible", "rho", "reason"} <= set(m["common"])
    for d in j["dwell"].values():
        assert d["dwell_samples"] >= 1
        bf = d["brute_force"]
        assert bf["max_cycle_spectral_radius_at_or_above_dwell"] < 1.0
        if bf["longest_divergent_force_samples"] is not None:
            assert bf["longest_divergent_force_samples"] < d["dwell_samples"]
    cfg = j["configured"]
    assert cfg["configured_samples"] == 1 and cfg["covered"] is False   # table6.1: 0 s
    evs = j["transition"]["table6.1"]
    assert len(evs) == 1
    e = evs[0]
    assert e["replay_error"] < 1e-9              # the controller states are the rig's
    assert e["filippov_unique"] == e["runner_filippov_unique"]
    assert e["hull_negative"] and e["Vdot_1"] < 0 and e["Vdot_2"] < 0
    assert e["nu"] == pytest.approx(e["V_f_plus"] - e["V_p_minus"])
    assert e["jump_ratio"] == pytest.approx(e["V_f_plus"] / e["V_p_minus"])
    by = {r["label"]: r for r in j["bouncing"]}
    assert by["certified"]["dwell_samples"] == cfg["certified_samples"]
    assert by["certified"]["shortest_force_segment"] >= cfg["certified_samples"]
    assert all(r["bounded"] for r in j["bouncing"])
    # the environment coming to the actuator gives events with x' < x'_d (Filippov's
    # Theorem 14 not applicable); each still has a negative hull and a unique solution
    fast = by["below (1 sample)"]
    assert fast["filippov_violations"] > 0
    assert all(ev["hull_negative"] and ev["replay_error"] < 1e-9 for ev in fast["transition"])
    assert all("note" in ev for ev in fast["transition"] if not ev["filippov_unique"])


def test_thesis_dwell_against_adversarial_switching(certify_json):
    # the certificate's own family: the rig's linearized members at table6.1's points
    from hydroqft.contact.certificate.rig_family import rig_family
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.sim.scenario import load_scenario

    _, j = certify_json
    fam = rig_family(load_scenario("table6.1"), ActuatorParameters.default())
    position_mode = sampled_mode("position", get("G_5.20"), get("F_5.21"),
                                 [m.plant for m in fam.position], sample_rate=200.0)
    force = sampled_mode("force", get("G_4.54"), get("F_4.55"),
                         [m.plant for m in fam.force], sample_rate=200.0)
    assert len(j["family"]["force"]) == len(force.members)
    for d in j["dwell"].values():
        i, jf = d["worst_pair"]["position_member"], d["worst_pair"]["force_member"]
        bumpless = d["switch"] == "bumpless"
        Ap, Af = position_mode.members[i].A, force.members[jf].A
        for ke in d["stiffness"]:
            Mpf = switch_matrix(position_mode, i, force, ke, bumpless=bumpless)
            Mfp = switch_matrix(force, jf, position_mode, 1.0 / ke, bumpless=bumpless)
            growth = adversarial_growth(Ap, Af, Mpf, Mfp, dwell_a=1,
                                        dwell_b=d["dwell_samples"], cycles=20,
                                        sequences=10, spread=50)
            assert growth < 1.0
        # below the dwell a divergent periodic sequence exists for bumpless switching
        if bumpless:
            n = d["brute_force"]["longest_divergent_force_samples"]
            assert n is not None and n < d["dwell_samples"]
            Mpf = switch_matrix(position_mode, i, force, max(d["stiffness"]), bumpless=True)
            Mfp = switch_matrix(force, jf, position_mode, 1 / max(d["stiffness"]),
                                bumpless=True)
            grid = periodic_divergence(Ap, Af, Mpf, Mfp, max_a=40, max_b=n)
            ia, ib = np.unravel_index(np.argmax(grid), grid.shape)
            C = cycle_matrix(Ap, Af, Mpf, Mfp, int(ia) + 1, int(ib) + 1)
            assert np.max(np.abs(np.linalg.eigvals(C))) > 1.0     # the cycle diverges


def test_certificate_html_section():
    from hydroqft.contact.certificate.report import certificate_html, certify_contact

    cert = certify_contact(bounce=False)
    frag = certificate_html(cert)
    assert frag.startswith("<section") and frag.endswith("</section>")
    for text in ("CERTIFIED: both modes stable", "common P", "certified force-mode dwell",
                 "NOT covered", "Filippov unique", str(cert.configured.dwell_samples)):
        assert text in frag


def test_cli_contact_certify_bad_config(tmp_path, capsys):
    bad = tmp_path / "rig.toml"
    bad.write_text("[parameters]\nnot_a_parameter = 3\n")
    assert main(["contact", "certify", "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hydroqft: error:")
    assert main(["contact", "certify", "--scenario", "fig4.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a contact task" in err[0]
