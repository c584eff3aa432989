"""Contact confirmation (issue 25 item 4): the rebound of our kept pair on fig6.2's full
sensor + environment model is the switch landing on an impact spike, not the force loop;
hydroqft's contact confirmation removes it, the thesis's pair keeps the thesis's switch.

The kept controllers are those of a full reproduce run (tests/data/
kept_pair_full_reproduce.json, a copy of benchmarks/reference/full/controllers.json as
recorded at b7ef847; a copy, so that re-recording the reference does not move the test)."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hydroqft.contact import HYDROQFT_CONFIRM, with_contact_confirmation
from hydroqft.errors import ScenarioError
from hydroqft.sim.closed_loop import SwitchingConfig
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario

KEPT = Path(__file__).resolve().parent / "data" / "kept_pair_full_reproduce.json"
FULL = 1        # fig6.2's run with the full sensor + environment model
#: an environment position where our pair, with the thesis's switch, rebounds (the sample
#: phase of the impact decides where: over 29.0-31.0 mm in 0.1 mm steps ours rebounds at
#: 29.0 and 29.3 mm, the thesis's pair at 29.5, 30.1, 30.8 and 31.0 mm)
X_REBOUND = 0.0290


@pytest.fixture(scope="module")
def fig62():
    thesis = load_scenario("fig6.2")
    ours = load_scenario("fig6.2", controllers=KEPT)
    return thesis, ours


def _one(sc, i, **changes):
    label, setup = sc.runs[i]
    if "x_star" in changes:
        changes["params"] = dataclasses.replace(setup.params,
                                                environment_position=changes.pop("x_star"))
    r = run_scenario(dataclasses.replace(sc, runs=((label, dataclasses.replace(
        setup, **changes)),)))
    return r.metrics["runs"][label], r.results[0][1]


def test_the_rebound_is_the_switch_on_an_impact_spike(fig62):
    """Thesis's switch: our pair switches on a sample of the impact (about 560 N measured
    one sample after free space) and the next sample is in flight: one rebound; the
    thesis's pair at the same x* switches after the bouncing, its mass also flew off the
    sensor (x_e ahead of x) before its switch."""
    thesis, ours = fig62
    m, res = _one(ours, FULL, x_star=X_REBOUND)
    assert m["rebounds"] == 1
    k = int(np.argmax(res["mode"] == 2))
    fm = res["f_meas"]
    assert fm[k - 1] == 0.0 and fm[k] > 500.0 and res["f"][k + 1] == 0.0
    m_t, res_t = _one(thesis, FULL, x_star=X_REBOUND)
    assert m_t["rebounds"] == 0
    kt = int(np.argmax(res_t["mode"] == 2))
    gap = res_t["x"][:kt] - res_t["x_e"][:kt]
    assert np.any((gap < -1e-6) & (res_t["x_e"][:kt] > 0.030 + 1e-6))   # flew off first


def test_the_force_loop_does_not_decide_the_rebound(fig62):
    """Over 7 environment positions: our force pair behind the thesis's position loop
    rebounds exactly where the thesis's pair does (the approach sets the sample phase),
    and bumpless transfer leaves our pair's rebounds where they are."""
    thesis, ours = fig62
    ct, co = thesis.runs[FULL][1].controllers, ours.runs[FULL][1].controllers
    mixed = dataclasses.replace(ct, force=co.force, force_prefilter=co.force_prefilter)
    xs = 0.0290 + 1e-4 * np.array([0, 3, 5, 7, 10, 11, 20])    # includes rebounds of both
    pattern = {name: [_one(thesis, FULL, controllers=c, x_star=x)[0]["rebounds"] for x in xs]
               for name, c in (("thesis", ct), ("mixed", mixed))}
    assert pattern["mixed"] == pattern["thesis"] and sum(pattern["thesis"]) >= 2
    bump = dataclasses.replace(ours.runs[FULL][1].switching, bumpless=True)
    ours_reset = [_one(ours, FULL, x_star=x)[0]["rebounds"] for x in xs]
    ours_bump = [_one(ours, FULL, x_star=x, switching=bump)[0]["rebounds"] for x in xs]
    assert ours_bump == ours_reset and sum(ours_reset) >= 2


def _first_switch_by_rule(fm, sw, confirm):
    """Brute force: the first sample at f_sw whose confirm - 1 predecessors are at or
    above the release level f_sw - hysteresis."""
    release = sw.threshold - max(sw.hysteresis, 0.0)
    for k in range(len(fm)):
        if fm[k] >= sw.threshold and k + 1 >= confirm and \
                all(fm[k - j] >= release for j in range(1, confirm)):
            return k
    return None


def test_confirmation_removes_it_and_switches_by_its_rule(fig62):
    """With hydroqft's confirmation every contact run of reproduce with our kept pair
    has no rebound, Filippov holds at the switch, and each switch sample is the one the
    rule gives on the recorded force; the thesis's pair keeps confirm = 1."""
    _, ours = fig62
    assert HYDROQFT_CONFIRM == 3
    for name in ("fig6.2", "fig6.3", "table6.1"):
        sc = load_scenario(name, controllers=KEPT)
        assert all(s.switching.confirm == 1 for _, s in sc.runs)
        conf = with_contact_confirmation(sc)
        assert all(s.switching.confirm == HYDROQFT_CONFIRM for _, s in conf.runs)
        result = run_scenario(conf)
        for label, res in result.results:
            m = result.metrics["runs"][label]
            assert m["rebounds"] == 0, (name, label)
            assert all(e["filippov_unique"] for e in m["contact_events"]), (name, label)
            k = int(np.argmax(res["mode"] == 2))
            assert k == _first_switch_by_rule(res["f_meas"], res.setup.switching,
                                              HYDROQFT_CONFIRM), (name, label)
    m, res = _one(with_contact_confirmation(ours), FULL)
    assert res["u"].max() < 2.5            # no longer saturated (3 V) after the switch


def test_confirm_is_validated_and_read_from_a_scenario_file(tmp_path):
    for bad in (0, 2.5, True, 1001):
        with pytest.raises(ScenarioError, match="confirm"):
            SwitchingConfig(confirm=bad)
    text = Path(load_scenario("fig6.2").source).read_text() if load_scenario(
        "fig6.2").source else None
    assert text is not None
    f = tmp_path / "c.toml"
    f.write_text(text.replace("bumpless = false", "bumpless = false\nconfirm = 2"))
    assert all(s.switching.confirm == 2 for _, s in load_scenario(f).runs)
    f.write_text(text.replace("bumpless = false", "bumpless = false\nconfirm = 0"))
    with pytest.raises(ScenarioError, match="confirm"):
        load_scenario(f)


CC = shutil.which("cc") or shutil.which("gcc")


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_c_export_confirms_contact_as_the_rig(tmp_path, fig62):
    """The exported C contact controller with confirm = 3, fed the recorded measurements
    of the confirmed full-model run, gives the simulator's u to 1e-12."""
    from test_c_export import DRIVER, _feed, _rows

    from hydroqft.controllers.c_export import LoopDesign, export_c

    _, ours = fig62
    m, run = _one(with_contact_confirmation(ours), FULL)
    c = run.setup.controllers
    src = tmp_path / "gen"
    export_c(src, position=LoopDesign(c.position, c.position_prefilter),
             force=LoopDesign(c.force, c.force_prefilter), confirm=HYDROQFT_CONFIRM)
    (src / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    subprocess.run([CC, "-std=c99", "-O2", "-ffp-contract=off", str(src / "driver.c"),
                    str(src / "hqft_controllers.c"), "-o", str(exe), "-lm"], check=True)
    rows = _rows(run)
    u_c = _feed(exe, rows)
    assert np.max(np.abs(u_c - run["u"]) / np.maximum(np.abs(run["u"]), 1e-3)) <= 1e-12
    # and without the confirmation the C switches one sample earlier (a different u)
    export_c(src, position=LoopDesign(c.position, c.position_prefilter),
             force=LoopDesign(c.force, c.force_prefilter))
    subprocess.run([CC, "-std=c99", "-O2", str(src / "driver.c"),
                    str(src / "hqft_controllers.c"), "-o", str(exe), "-lm"], check=True)
    assert np.max(np.abs(_feed(exe, rows) - run["u"])) > 0.1
