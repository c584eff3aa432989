"""The contact certificate of the loop the rig runs: the family is the rig's own
(linearized (4.18) and the free-space model at the scenario's operating points, ZOH at
the rig's sample_rate, closed with the scenario's controllers)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.signal import cont2discrete, tf2ss

from hydroqft.cli import main
from hydroqft.contact.certificate.modes import sampled_mode
from hydroqft.contact.certificate.report import certify_contact
from hydroqft.contact.poles import closed_loop_matrix
from hydroqft.controllers.library import get
from hydroqft.lti import TransferFunction
from hydroqft.lti.realization import df2t_matrices
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.plant import linearized

FS = 200.0
#: Table 6.1's environment (x* = 30 mm) on the built-in actuator
RIG = ActuatorParameters.default().with_overrides(x_star=0.03, k_e=35e3)


def _radius(G: TransferFunction, P: TransferFunction, fs: float) -> float:
    """Spectral radius of ZOH(P) in feedback with Tustin(G), built with scipy alone."""
    Ap, Bp, Cp, _, _ = cont2discrete(tf2ss(P.num_coeffs, P.den_coeffs), 1.0 / fs,
                                     method="zoh")
    Ag, Bg, Cg, Dg, _ = cont2discrete(tf2ss(G.num_coeffs, G.den_coeffs), 1.0 / fs,
                                      method="bilinear")
    # u = Cg z + Dg (r - y), y = Cp x (strictly proper plant)
    A = np.block([[Ap - Bp @ Dg @ Cp, Bp @ Cg], [-Bg @ Cp, Ag]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _free_space(p: ActuatorParameters, x: float) -> TransferFunction:
    """X/U of the free-space linearized model, written out from (4.1)-(4.2)."""
    op = linearized.operating_point(p.with_overrides(x_star=x), 0.0)
    c = linearized.coefficients(p, op)
    a2 = c["A_i"] ** 2 + c["A_o"] ** 2
    den = np.polymul([c["tau"], 1.0], [c["C"] * c["m_a"], c["C"] * c["d"] + c["K_p"] * c["m_a"],
                                       c["K_p"] * c["d"] + a2, 0.0])
    return TransferFunction([c["k_sp"] * c["K_s"] * (c["A_i"] + c["A_o"])], den)


def _member(cert, mode, **match):
    fam = cert.to_json()["family"][mode]
    hits = [m for m in fam if all(m["parameters"].get(k, m["operating_point"].get(k)) == v
                                  for k, v in match.items())]
    assert len(hits) == 1, fam
    return hits[0]


# ------------------------------------------------------------------ the realization
def test_df2t_of_an_order_0_filter_and_no_prefilter():
    A, B, C, D = df2t_matrices([2.0], [1.0])
    assert A.shape == (0, 0) and B.shape == (0,) and C.shape == (0,) and D == 2.0
    P = linearized.force_plant(RIG, linearized.operating_point(RIG, 500.0))
    m = sampled_mode("force", get("G_4.54"), None, [P], sample_rate=FS)
    assert m.n_prefilter == 0 and m.prefilter_state.shape == (0,)
    # no prefilter: the loop's poles are the controller x plant poles alone
    ref = np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(get("G_4.54"), P, FS))))
    assert m.members[0].spectral_radius == pytest.approx(ref, rel=1e-9)
    assert m.members[0].spectral_radius == pytest.approx(_radius(get("G_4.54"), P, FS),
                                                         rel=1e-9)


def test_fs_is_a_deprecated_name_of_sample_rate():
    P = TransferFunction([1e5], [1.0, 30.0, 200.0])
    with pytest.warns(DeprecationWarning, match="sample_rate"):
        old = sampled_mode("force", get("G_4.54"), None, [P], fs=FS)
    new = sampled_mode("force", get("G_4.54"), None, [P], sample_rate=FS)
    assert np.array_equal(old.members[0].A, new.members[0].A)


# ------------------------------------------------------------------ the verdict
@pytest.fixture(scope="module")
def default_cert():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return certify_contact("table6.1", bounce=False)


def test_default_rig_is_certified_over_its_own_family(default_cert):
    cert = default_cert
    j = cert.to_json()
    assert j["certified"] is True and j["reasons"] == []
    assert j["sample_rate_hz"] == FS
    # members: x_d in {0.02, 0.04} m; k_e in {35 (scenario), 70 (rig's own)} kN/m x
    # f_d in {0, 500, 1000} N
    assert len(j["family"]["position"]) == 2 and len(j["family"]["force"]) == 6
    assert cert.family.stiffnesses == [35e3, 70e3]
    m = _member(cert, "force", k_e=35e3, force=500.0)
    P = linearized.force_plant(RIG, linearized.operating_point(RIG, 500.0))
    assert m["spectral_radius"] == pytest.approx(_radius(get("G_4.54"), P, FS), rel=1e-8)
    assert m["spectral_radius"] == pytest.approx(0.97863, abs=1e-5)
    m = _member(cert, "position", position=0.02)
    assert m["spectral_radius"] == pytest.approx(
        _radius(get("G_5.20"), _free_space(RIG, 0.02), FS), rel=1e-8)
    assert j["modes"]["force"]["max_spectral_radius"] < 1.0
    assert j["dwell"] and j["transition"]["table6.1"]


def _unstable_rig_checks(cert, mode, member, G, P, lo, hi):
    j = cert.to_json()
    assert j["certified"] is False and not j["dwell"] and not j["transition"]
    r = _radius(G, P, FS)
    assert lo < r < hi
    assert member["spectral_radius"] == pytest.approx(r, rel=1e-8)
    assert any(f"{mode} mode not certified" in line and f"{r:.4f}" in line
               for line in j["reasons"])


def test_a_stiff_environment_fails_the_certificate():
    rig = ActuatorParameters.default().with_overrides(k_e=1e6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cert = certify_contact("table6.1", params=rig, bounce=False)
    assert "k_e: scenario table6.1 35 kN/m overrides rig 1000 kN/m" in cert.overrides
    member = _member(cert, "force", k_e=1e6, force=500.0)
    p = RIG.with_overrides(k_e=1e6)
    P = linearized.force_plant(p, linearized.operating_point(p, 500.0))
    _unstable_rig_checks(cert, "force", member, get("G_4.54"), P, 1.36, 1.38)
    assert "k_e = 1e+06, force = 500 N" in " ".join(cert.reasons)
    # the 35 kN/m members the scenario runs stay stable
    assert _member(cert, "force", k_e=35e3, force=500.0)["spectral_radius"] < 1.0


def test_a_tenfold_valve_gain_fails_the_certificate_in_both_modes():
    k_sp = 10.0 * ActuatorParameters.default().spool_gain
    rig = ActuatorParameters.default().with_overrides(k_sp=k_sp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cert = certify_contact("table6.1", params=rig, bounce=False)
    p = RIG.with_overrides(k_sp=k_sp)
    member = _member(cert, "position", position=0.02)
    _unstable_rig_checks(cert, "position", member, get("G_5.20"), _free_space(p, 0.02),
                         1.05, 1.15)
    P = linearized.force_plant(p, linearized.operating_point(p, 500.0))
    _unstable_rig_checks(cert, "force", _member(cert, "force", k_e=35e3, force=500.0),
                         get("G_4.54"), P, 1.0, 10.0)


SHORT = """name = "stiff_force"
duration = "1 s"
control = "force"
controller = "force-nonlinear"
[parameters]
x_star = "0 m"
k_e = "{k_e}"
[[schedule]]
start = "0 s"
force = "500 N"
"""


@pytest.mark.parametrize("k_e, unstable", [("35 kN/m", False), ("1000 kN/m", True)])
def test_the_rig_shows_what_the_certificate_says(tmp_path, k_e, unstable):
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    path = tmp_path / "stiff_force.toml"
    path.write_text(SHORT.format(k_e=k_e))
    res = run_scenario(load_scenario(path)).results[0][1]
    tail = res.t >= 0.75
    f, u = res["f"][tail], res["u"][tail]
    u_max = float(res.setup.params.u_max)
    saturated = float(np.mean(np.abs(u) >= 0.999 * u_max))
    if unstable:      # a limit cycle: force scatter of hundreds of N, valve saturated
        assert np.std(f) > 100.0 and saturated > 0.5
    else:
        assert np.std(f) < 5.0 and saturated == 0.0 and abs(np.mean(f) - 500.0) < 10.0


# ------------------------------------------------------------------ the CLI
def test_cli_exit_codes_and_verdict_first(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters]\nk_e = "1000 kN/m"\n')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["contact", "certify", "--config", str(rig), "--no-bounce"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert out.splitlines()[0].startswith("NOT CERTIFIED: 3 of 8 members")
    note = "hydroqft: note: k_e: scenario table6.1 35 kN/m overrides rig 1000 kN/m"
    assert err.splitlines().count(note) == 1
    assert main(["contact", "certify", "--scenario", "fig4.5"]) == 2
    assert main(["contact", "certify", "--controllers", str(tmp_path / "none.json")]) == 2
