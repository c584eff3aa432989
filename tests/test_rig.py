"""Virtual-rig features: repeated contact and release, sensors, supply profiles,
the switching controller, user configuration files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.cli import main
from hydroqft.controllers import get
from hydroqft.errors import ScenarioError
from hydroqft.sim.closed_loop import Controllers, RigSetup, SwitchingConfig, simulate
from hydroqft.sim.profiles import Profile, Segment

P = ActuatorParameters.default()
C = Controllers(position=get("G_5.20"), position_prefilter=get("F_5.21"), force=get("G_4.54"),
                force_prefilter=get("F_4.55"))


def _episodes(touching: np.ndarray, min_samples: int = 10) -> int:
    """Contact episodes lasting at least ``min_samples`` (the full model's lightly damped
    environment plate may tap the sensor once more right after a release)."""
    edges = np.diff(np.concatenate([[0], touching.astype(int), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return int(np.sum(ends - starts >= min_samples))


@pytest.mark.parametrize("contact", ["lumped", "full"])
def test_contact_and_release_repeatedly(contact):
    # position control in and out of a spring 10 mm out, three times (20 mm: 350 N)
    params = P.with_overrides(x_star=0.01, k_e=35e3)
    sched = tuple(Segment(2.0 * i + dt, position=x) for i in range(3)
                  for dt, x in ((0.0, 0.02), (1.0, 0.0)))
    s = RigSetup(params, 6.0, control="position", contact_model=contact, schedule=sched,
                 controllers=C)
    r = simulate(s)
    touching = r["f"] > 0
    assert _episodes(touching) == 3
    assert np.all(r["f"][~touching] == 0.0)                # no pulling, no phantom force
    pen = r["x"] - params.environment_position
    assert np.all(r["f"][pen < 0] == 0.0)
    if contact == "lumped":
        k = touching & (np.abs(r["v"]) < 1e-9)             # at rest: f = k_e * penetration
        assert np.allclose(r["f"][k], params.environment_stiffness * pen[k], rtol=1e-9)
    for t_hold in (0.99, 2.99, 4.99):       # end of each push: k_e * 10 mm = 350 N
        assert r["f"][int(round(t_hold * 200))] == pytest.approx(350.0, rel=0.03)


def test_encoder_and_force_adc_quantize_as_specified():
    r = simulate(RigSetup(P, 1.0, control="force", schedule=(Segment(0.0, force=777.0),),
                          controllers=C))
    enc = P.encoder_resolution
    lsb = P.force_range / 2**P.force_bits
    assert enc == pytest.approx(1e-3 / 40)                     # ~40 counts per mm
    assert lsb == pytest.approx(10.986, rel=1e-4)              # 45 kN / 4096
    assert np.allclose(r["x_meas"] / enc, np.rint(r["x_meas"] / enc), atol=1e-9)
    assert np.allclose(r["f_meas"] / lsb, np.rint(r["f_meas"] / lsb), atol=1e-9)
    assert np.max(np.abs(r["f_meas"] - r["f"])) <= lsb / 2 + 1e-9
    assert np.max(np.abs(r["x_meas"] - r["x"])) <= enc / 2 + 1e-12


def test_sensor_noise_is_seeded_and_has_the_set_level():
    params = P.with_overrides(sigma_f=5.0, f_bits=0)
    s = RigSetup(params, 2.0, control="force", schedule=(Segment(0.0, force=500.0),),
                 controllers=C, seed=11)
    a, b = simulate(s), simulate(s)
    assert np.array_equal(a["f_meas"], b["f_meas"])
    err = a["f_meas"] - a["f"]
    assert np.std(err) == pytest.approx(5.0, rel=0.1)
    from dataclasses import replace

    c = simulate(replace(s, seed=12))
    assert not np.array_equal(a["f_meas"], c["f_meas"])


def test_supply_profile_steps_are_followed():
    prof = Profile.steps(6.9e6, [(0.5, 3.45e6)])
    s = RigSetup(P, 1.0, control="force", schedule=(Segment(0.0, force=500.0),),
                 controllers=C, supply="profile", supply_profile=prof)
    r = simulate(s)
    assert r["p_s"][50] == pytest.approx(6.9e6)
    assert r["p_s"][150] == pytest.approx(3.45e6)


def test_switching_hysteresis_and_bumpless_transfer():
    params = P.with_overrides(x_star=0.03, k_e=35e3)
    sched = (Segment(0.0, 0.05, 800.0),)
    reset = simulate(RigSetup(params, 2.0, control="contact", schedule=sched, controllers=C))
    bump = simulate(RigSetup(params, 2.0, control="contact", schedule=sched, controllers=C,
                             switching=SwitchingConfig(bumpless=True)))
    for r in (reset, bump):
        assert r.switches == 1
        k = int(np.argmax(r["mode"] == 2))
        assert r["f_meas"][k] >= 50.0 and r["f_meas"][k - 1] < 50.0
    k = int(np.argmax(bump["mode"] == 2))
    jump_bump = abs(bump["u"][k] - bump["u"][k - 1])
    jump_reset = abs(reset["u"][k] - reset["u"][k - 1])
    assert jump_bump < 0.25 * jump_reset        # the bumpless switch keeps u continuous
    for r in (reset, bump):
        assert abs(r["f"][-1] - 800.0) < 16.0


def test_setup_validation_messages():
    with pytest.raises(ScenarioError, match="needs a force controller"):
        RigSetup(P, 1.0, control="force", schedule=(Segment(0.0, force=1.0),))
    with pytest.raises(ScenarioError, match="duration"):
        RigSetup(P, -1.0, control="open_loop", voltage=Profile.constant(0.0))
    with pytest.raises(ScenarioError, match="outside the stroke"):
        RigSetup(P, 1.0, control="open_loop", voltage=Profile.constant(0.0),
                 initial_position=0.5)
    with pytest.raises(ScenarioError, match="NaN"):
        Profile([0.0, 1.0], [0.0, float("nan")])


def test_user_rig_config_file(tmp_path, capsys):
    rig = tmp_path / "my_rig.toml"
    rig.write_text('[parameters]\nA_i = "1500 mm^2"\np_s = "100 bar"\nk_e = "50 kN/m"\n')
    assert main(["simulate", "fig4.20", "--config", str(rig), "--set", "k_e=60kN/m",
                 "--json", "--no-plot", "--out", str(tmp_path / "o")]) == 0
    payload = json.loads(capsys.readouterr().out)
    par = payload["parameters"]
    assert par["A_i"] == pytest.approx(1.5e-3)
    assert par["p_s"] == pytest.approx(1e7)
    assert par["k_e"] == pytest.approx(6e4)       # --set wins over the file and scenario


def test_hysteresis_and_dwell_prevent_chattering():
    """Provoke chattering: the schedule asks for free space (force 0 N) with a position
    target 20 mm inside the spring and a noisy load cell. The plain threshold switch
    chatters (about 260 switches in 4 s here); hysteresis and a dwell time bound it."""
    params = P.with_overrides(x_star=0.03, k_e=35e3, sigma_f=5.0)
    sched = (Segment(0.0, 0.05, 0.0),)

    def switches(hyst, dwell):
        sw = SwitchingConfig(threshold=50.0, hysteresis=hyst, min_dwell=dwell)
        return simulate(RigSetup(params, 4.0, control="contact", schedule=sched,
                                 controllers=C, switching=sw, seed=2)).switches

    plain, hyst, dwell = switches(0.0, 0.0), switches(20.0, 0.0), switches(0.0, 0.5)
    assert plain > 100
    assert hyst < plain / 5
    assert dwell <= 2 * (4.0 / 0.5) + 1       # at most one switch pair per dwell time
