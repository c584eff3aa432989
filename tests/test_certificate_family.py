"""The family dwell certificate (hydroqft.contact.certificate.family.certify_dwell), the
mode certificates' refusal of unstable loops and the certificate's JSON report, on two
small hand-made families (2 plants per mode, 10 Hz) against independent references:
scipy's own ZOH/bilinear discretization for the closed-loop eigenvalues, the scalar
generalized-eigenvalue jump ratio per pair for the batched Cholesky norms, a linear
scan for the bisection and explicit cycle products for the brute force.

Position mode: plants K/(s (s + 10)), K = 40, 80 (m/V), PI (s + 2)/s, prefilter
1/(0.1 s + 1). Force mode: plants 40 k/(s (s + 10)), k = 3, 8, PI (0.1 s + 0.1)/s,
prefilter 1/(0.2 s + 1). Jump maps at k_e = 3 and 8.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, tf2ss

from hydroqft.contact.certificate.dwell import (
    MARGINS,
    jump_ratio,
    required_dwell,
    switch_matrix,
)
from hydroqft.contact.certificate.family import certify_dwell, configured_dwell_samples
from hydroqft.contact.certificate.modes import (
    certify_mode,
    contraction_factor,
    sampled_mode,
    scaled_member_lyapunov,
    scaling,
)
from hydroqft.contact.certificate.report import ContactCertificate, certificate_html
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction as TF

FS = 10.0
KE = (3.0, 8.0)
POSITION = dict(G=TF([1.0, 2.0], [1.0, 0.0]), F=TF([1.0], [0.1, 1.0]),
                plants=[TF([K], [1.0, 10.0, 0.0]) for K in (40.0, 80.0)])
FORCE = dict(G=TF([0.1, 0.1], [1.0, 0.0]), F=TF([1.0], [0.2, 1.0]),
             plants=[TF([40.0 * k], [1.0, 10.0, 0.0]) for k in KE])


def _mode(name, spec, plants=None):
    return sampled_mode(name, spec["G"], spec["F"], plants or spec["plants"], sample_rate=FS)


@pytest.fixture(scope="module")
def certs():
    return certify_mode(_mode("position", POSITION)), certify_mode(_mode("force", FORCE))


@pytest.fixture(scope="module")
def dwell(certs):
    pos, frc = certs
    return {name: certify_dwell(pos, frc, stiffness=KE, bumpless=b, min_dwell=0.35,
                                hysteresis=2.0, brute_max=20)
            for name, b in (("reset", False), ("bumpless", True))}


# --------------------------------------------------------------------------- references
def _scipy_eigenvalues(P: TF, G: TF, F: TF) -> np.ndarray:
    """Eigenvalues of the sampled loop built with scipy alone: ZOH plant (its own
    coordinates), bilinear controller, e = -y; plus the bilinear prefilter's poles."""
    T = 1.0 / FS
    Ap, Bp, Cp, _, _ = cont2discrete(tf2ss(P.num_coeffs, P.den_coeffs), T, method="zoh")
    Ag, Bg, Cg, Dg, _ = cont2discrete(tf2ss(G.num_coeffs, G.den_coeffs), T,
                                      method="bilinear")
    A = np.block([[Ap - Bp @ Dg @ Cp, Bp @ Cg], [-Bg @ Cp, Ag]])
    Af = cont2discrete(tf2ss(F.num_coeffs, F.den_coeffs), T, method="bilinear")[0]
    return np.concatenate([np.linalg.eigvals(A), np.linalg.eigvals(Af)])


def _lyapunov_choices(cert):
    """Per member, (rho, P) for every margin, by the scalar generalized eigenproblem."""
    mode = cert.mode
    T = scaling(mode.members[mode.nominal].A)
    out = []
    for m in mode.members:
        r = float(np.max(np.abs(np.linalg.eigvals(m.A))))
        Ps = [scaled_member_lyapunov(m.A, T, r + g * (1.0 - r)) for g in MARGINS]
        out.append([(contraction_factor(m.A, P), P) for P in Ps])
    return out


def _switches(cert_a, cert_b, bumpless):
    pm, fm = cert_a.mode, cert_b.mode
    Mpf = [[switch_matrix(pm, i, fm, k, bumpless=bumpless) for k in KE]
           for i in range(len(pm.members))]
    Mfp = [[switch_matrix(fm, j, pm, 1.0 / k, bumpless=bumpless) for k in KE]
           for j in range(len(fm.members))]
    return Mpf, Mfp


def _pair_growth(Mab, Mba, A_f, Pa, Pb, tau):
    """max over k_e of mu_ab V_p(M_fp A_f^(tau-1) .)/V_f(.), one Lyapunov choice."""
    Apow = np.linalg.matrix_power(A_f, tau - 1)
    return max(jump_ratio(M1, Pa, Pb) * jump_ratio(M2 @ Apow, Pb, Pa)
               for M1, M2 in zip(Mab, Mba, strict=True))


def _radius(X):
    return float(np.max(np.abs(np.linalg.eigvals(X))))


def _cycle(A_a, A_b, M_ab, M_ba, tau_a, tau_b):
    C = M_ab @ np.linalg.matrix_power(A_a, tau_a - 1)
    return M_ba @ np.linalg.matrix_power(A_b, tau_b - 1) @ C


# --------------------------------------------------------------------------- modes
def test_member_spectral_radii_against_scipy_closed_loops(certs):
    for cert, spec in zip(certs, (POSITION, FORCE), strict=True):
        assert cert.all_stable and cert.common.feasible
        for m, P, r in zip(cert.mode.members, spec["plants"], cert.spectral_radii,
                           strict=True):
            ref = _scipy_eigenvalues(P, spec["G"], spec["F"])
            np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(m.A)),
                                       np.sort_complex(ref), atol=1e-10)
            assert r == pytest.approx(np.max(np.abs(ref)), abs=1e-12)
    # the common P's rho is at least every member's spectral radius
    for cert in certs:
        assert max(cert.spectral_radii) <= cert.common.rho < 1.0


def test_unstable_member_is_refused_with_its_spectral_radius(certs):
    # a gain of 1000 m/V destabilizes the 10 Hz position loop (stable in continuous time)
    hot = TF([1000.0], [1.0, 10.0, 0.0])
    mode = _mode("position", POSITION, [POSITION["plants"][0], hot])
    ref = float(np.max(np.abs(_scipy_eigenvalues(hot, POSITION["G"], POSITION["F"]))))
    assert ref > 1.0
    assert mode.members[1].spectral_radius == pytest.approx(ref, abs=1e-12)
    cert = certify_mode(mode)
    assert not cert.all_stable and cert.spectral_radii[1] == pytest.approx(ref, abs=1e-12)
    assert cert.spectral_radii[0] < 1.0 and math.isfinite(cert.member_rho[0])
    assert math.isinf(cert.member_rho[1])
    assert not cert.common.feasible and cert.common.P is None
    assert "not stable" in cert.common.reason and f"{ref:.6f}" in cert.common.reason
    assert cert.to_json()["all_stable"] is False
    with pytest.raises(HydroqftError, match=f"position member 1 is not stable "
                                            rf"\(spectral radius {ref:.6f}\)"):
        certify_dwell(cert, certs[1], stiffness=KE, bumpless=False, refine=False)


@pytest.mark.parametrize("stiffness", [[], [3.0, 0.0], [-1.0]])
def test_stiffness_must_be_positive(certs, stiffness):
    with pytest.raises(HydroqftError, match="positive environment stiffnesses"):
        certify_dwell(*certs, stiffness=stiffness, bumpless=False)


# --------------------------------------------------------------------------- dwell
@pytest.mark.parametrize("switch", ["reset", "bumpless"])
def test_family_bounds_against_per_pair_scalar_computation(certs, dwell, switch):
    """The batched Cholesky-norm bounds equal the per-pair generalized-eigenvalue ones:
    rate/jump dwell (best choice per pair, worst pair), tau-step dwell by a linear scan,
    the common-P dwell and the certified minimum of the two."""
    pos, frc = certs
    d = dwell[switch]
    Mpf, Mfp = _switches(pos, frc, switch == "bumpless")
    ca, cb = _lyapunov_choices(pos), _lyapunov_choices(frc)
    A_f = [m.A for m in frc.mode.members]
    pairs = [(i, j) for i in range(len(ca)) for j in range(len(cb))]
    rate = {}
    for i, j in pairs:
        rate[i, j] = min(
            required_dwell(ra, rb, _pair_growth(Mpf[i], Mfp[j], A_f[j], Pa, Pb, 1), 1.0)
            or math.inf for ra, Pa in ca[i] for rb, Pb in cb[j])
    assert d.rate_jump_samples == max(rate.values())
    assert d.worst["rate_jump_dwell_samples"] == rate[d.worst["position_member"],
                                                      d.worst["force_member"]]

    def passes(tau):
        return all(any(_pair_growth(Mpf[i], Mfp[j], A_f[j], Pa, Pb, tau) < 1.0
                       for _, Pa in ca[i] for _, Pb in cb[j]) for i, j in pairs)

    tau_step = next(t for t in range(1, d.rate_jump_samples + 1) if passes(t))
    mab = max(jump_ratio(M, pos.common.P, frc.common.P) for row in Mpf for M in row)
    mba = max(jump_ratio(M, frc.common.P, pos.common.P) for row in Mfp for M in row)
    common = required_dwell(pos.common.rho, frc.common.rho, mab, mba)
    assert d.common_samples == common
    assert d.dwell_samples == min(tau_step, common)
    assert d.dwell_samples <= d.rate_jump_samples
    # the pair that sets the bound fails one sample below it
    i, j = d.worst["position_member"], d.worst["force_member"]
    assert not any(_pair_growth(Mpf[i], Mfp[j], A_f[j], Pa, Pb, d.dwell_samples - 1) < 1.0
                   for _, Pa in ca[i] for _, Pb in cb[j])


@pytest.mark.parametrize("switch", ["reset", "bumpless"])
def test_brute_force_numbers_against_explicit_cycles(certs, dwell, switch):
    pos, frc = certs
    d = dwell[switch]
    bf = d.brute_force
    i, j = bf["position_member"], bf["force_member"]
    Mpf, Mfp = _switches(pos, frc, switch == "bumpless")
    A_p, A_f = pos.mode.members[i].A, frc.mode.members[j].A
    nb = bf["max_force_samples"]
    assert bf["max_position_samples"] == 20 and nb == max(20, d.dwell_samples + 5)
    grid = np.array([[max(_radius(_cycle(A_p, A_f, Mpf[i][k], Mfp[j][k], ta, tb))
                          for k in range(len(KE)))
                      for tb in range(1, nb + 1)] for ta in range(1, 21)])
    assert bf["max_cycle_spectral_radius_at_or_above_dwell"] == pytest.approx(
        grid[:, d.dwell_samples - 1:].max(), rel=1e-9)
    assert grid[:, d.dwell_samples - 1:].max() < 1.0
    div = np.argwhere(grid > 1.0)
    assert bf["divergent_cycles"] == div.shape[0]
    longest = int(div[:, 1].max()) + 1 if div.size else None
    assert bf["longest_divergent_force_samples"] == longest


def test_bumpless_switching_below_the_dwell_diverges(certs, dwell):
    """The bumpless certificate is not vacuous: a periodic sequence with fewer force
    samples than certified diverges (found by explicit cycle products), while random
    sequences at the certified dwell converge for every pair and k_e."""
    pos, frc = certs
    d = dwell["bumpless"]
    n = d.brute_force["longest_divergent_force_samples"]
    assert n is not None and n < d.dwell_samples
    i, j = d.brute_force["position_member"], d.brute_force["force_member"]
    Mpf, Mfp = _switches(pos, frc, True)
    A_p, A_f = pos.mode.members[i].A, frc.mode.members[j].A
    k, ta = max(((k, ta) for k in range(len(KE)) for ta in range(1, 21)),
                key=lambda kt: _radius(_cycle(A_p, A_f, Mpf[i][kt[0]], Mfp[j][kt[0]],
                                              kt[1], n)))
    C = _cycle(A_p, A_f, Mpf[i][k], Mfp[j][k], ta, n)
    x = np.linalg.svd(C)[2][0]
    for _ in range(300):
        x = C @ x
    assert np.linalg.norm(x) > 1e3


@pytest.mark.parametrize("switch", ["reset", "bumpless"])
def test_random_switching_at_the_certified_dwell_converges(certs, dwell, switch):
    pos, frc = certs
    d = dwell[switch]
    Mpf, Mfp = _switches(pos, frc, switch == "bumpless")
    rng = np.random.default_rng(3)
    worst = 0.0
    for i, mp in enumerate(pos.mode.members):
        for j, mf in enumerate(frc.mode.members):
            for k in range(len(KE)):
                for _ in range(4):
                    x = rng.standard_normal(pos.mode.n_states)
                    x0 = np.linalg.norm(x)
                    for _ in range(40):
                        ta = int(rng.integers(1, 8))
                        tb = d.dwell_samples + int(rng.integers(0, 8))
                        x = _cycle(mp.A, mf.A, Mpf[i][k], Mfp[j][k], ta, tb) @ x
                    worst = max(worst, np.linalg.norm(x) / x0)
    assert worst < 1e-3


def test_configured_dwell_and_coverage(certs, dwell):
    # min_dwell 0.35 s at 10 Hz: the logic checks t - t_switch >= 0.35 every sample
    assert configured_dwell_samples(0.35, FS) == 4
    assert configured_dwell_samples(0.3, FS) == 3       # 3 samples, not 4 (rounding)
    for d in dwell.values():
        assert d.configured_samples == 4 and d.hysteresis == 2.0
        assert d.covered is (4 >= d.dwell_samples)
    long = certify_dwell(*certs, stiffness=KE, bumpless=False, min_dwell=10.0,
                         refine=False, brute_max=5)
    assert long.configured_samples == 100
    assert long.covered and long.dwell_samples == dwell["reset"].dwell_samples


# --------------------------------------------------------------------------- report
@pytest.fixture(scope="module")
def contact_certificate(certs, dwell):
    from hydroqft.contact.certificate.rig_family import FamilyMember, RigFamily

    pos, frc = certs
    fam = RigFamily(
        tuple(FamilyMember("position", {}, {"position": 0.0}, "small", m.plant)
              for m in pos.mode.members),
        tuple(FamilyMember("force", {"k_e": KE[0]}, {"force": 0.0}, "small", m.plant)
              for m in frc.mode.members), FS, "test")
    return ContactCertificate(
        sample_rate=FS, position=pos, force=frc, family=fam, dwell=dwell, switch="bumpless",
        scenario="small",
        switching={"threshold": 5.0, "hysteresis": 2.0, "min_dwell": 0.35,
                   "bumpless": True},
        events={"small": []}, bouncing=[], seconds={"total": 1.0})


def test_report_json_round_trips_and_matches_its_objects(contact_certificate):
    cert = contact_certificate
    j = cert.to_json()
    text = json.dumps(j, allow_nan=False)
    assert json.loads(text) == j
    assert j["sample_rate_hz"] == FS
    assert j["certified"] is True and j["reasons"] == [] and j["overrides"] == []
    assert len(j["family"]["force"]) == 2
    for name, mc in (("position", cert.position), ("force", cert.force)):
        m = j["modes"][name]
        assert m["n_members"] == 2
        assert m["states"] == {"plant": 2, "controller": 1, "prefilter": 1}
        assert m["max_spectral_radius"] == float(np.max(mc.spectral_radii))
        assert m["common"]["feasible"] and m["common"]["rho"] == mc.common.rho
        assert m["rho"] == mc.common.rho
        assert m["decay_rate"] == pytest.approx(-math.log(mc.common.rho) * FS, rel=1e-15)
        assert 0.5 == pytest.approx(mc.common.rho ** m["halving_samples"], rel=1e-12)
    for name, dc in cert.dwell.items():
        d = j["dwell"][name]
        assert d["switch"] == name and d["stiffness"] == list(KE)
        assert d["dwell_samples"] == dc.dwell_samples
        assert d["dwell_seconds"] == pytest.approx(dc.dwell_samples / FS, rel=1e-15)
        assert d["rate_jump_dwell_samples"] == dc.rate_jump_samples
        assert d["common_p_dwell_samples"] == dc.common_samples
        assert d["worst_pair_lmi_dwell_samples"] == dc.refined_samples
        assert d["worst_pair"] == dc.worst and d["brute_force"] == dc.brute_force
        assert d["covered"] is dc.covered
    cfg = j["configured"]
    assert cfg["switch"] == "bumpless" and cfg["scenario"] == "small"
    assert cfg["certified_samples"] == cert.dwell["bumpless"].dwell_samples
    assert cfg["configured_samples"] == 4 and cfg["covered"] is False
    assert cfg["threshold"] == 5.0 and cfg["min_dwell"] == 0.35


def test_report_html_shows_the_certificate_numbers(contact_certificate):
    cert = contact_certificate
    frag = certificate_html(cert)
    assert frag.startswith("<section") and frag.endswith("</section>")
    assert "NOT covered" in frag and "No position-to-force switch" in frag
    for d in cert.dwell.values():
        assert f"<td>{d.dwell_samples}</td>" in frag
        assert f"<td>{d.dwell_samples / FS:.4g}</td>" in frag
    assert f"<td>{float(np.max(cert.position.spectral_radii)):.4g}</td>" in frag
