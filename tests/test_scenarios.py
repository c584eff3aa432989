"""Built-in scenarios: they load, run, reproduce the thesis's claims on the virtual rig,
and match stored reference curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydroqft.errors import ParameterError, ScenarioError
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import builtin_names, load_scenario

REFERENCE = Path(__file__).parent / "data" / "reference"
EXPECTED = {"fig2.4", "fig4.5", "fig4.7", "fig4.8", "fig4.20", "fig4.23", "fig4.24", "fig4.26",
            "fig4.28", "fig5.7", "fig5.11", "fig5.12", "fig5.14", "fig6.2", "fig6.3",
            "table6.1"}


@pytest.fixture(scope="module")
def results():
    return {name: run_scenario(load_scenario(name)) for name in builtin_names()}


def test_every_thesis_experiment_is_shipped():
    assert set(builtin_names()) == EXPECTED


def test_all_scenarios_run_with_finite_signals(results):
    for name, res in results.items():
        for _label, run in res.results:
            for channel in ("x", "v", "p_i", "p_o", "f", "u"):
                assert np.all(np.isfinite(run[channel])), (name, channel)


@pytest.mark.parametrize("name", ["fig4.5", "fig4.7", "fig4.8", "fig4.20", "fig4.23",
                                  "fig4.24", "fig4.26"])
def test_force_steps_settle_without_overshoot_beyond_5_percent(results, name):
    for label, m in results[name].metrics["runs"].items():
        assert m["settling_time"] is not None and m["settling_time"] < 1.5, (label, m)
        assert m["overshoot_percent"] <= 5.0, (label, m)
        assert abs(m["steady_state_error"]) < 0.02 * m["final_value"], (label, m)


@pytest.mark.parametrize("name", ["fig4.20", "fig4.23", "fig4.24"])
def test_nonlinear_design_force_steps_stay_inside_tu_tl(results, name):
    # Tu/Tl of (4.22) scaled to the step; allow one ADC count (11 N) for quantization
    for label, m in results[name].metrics["runs"].items():
        step = m["target"]
        assert m["envelope_above"] <= 11.0 + 1e-9, (label, m["envelope_above"])
        assert m["envelope_below"] <= 0.02 * step, (label, m["envelope_below"])


def test_position_step_30mm_settles_in_about_1s_with_low_overshoot(results):
    m = results["fig5.7"].metrics["runs"]["fig5.7"]
    assert 0.5 < m["settling_time"] < 1.5
    assert m["overshoot_percent"] <= 5.0
    # stiction holds the piston 0.137 mm (5.5 encoder counts) short: the converged value
    # (accuracy 0.25 and 0.125 agree to 0.3 um); the default step gives 0.122 mm
    assert abs(m["steady_state_error"]) < 0.15e-3
    # our rig overshoots 0.6 % late in the response, when Tu has already come back to the
    # set-point: 0.16 mm above Tu (0.5 % of the step); 0.02 mm below Tl (early delay)
    assert m["envelope_above"] < 0.01 * 0.03 and m["envelope_below"] < 0.002 * 0.03


def test_pump_pressure_dips_during_the_position_step(results):
    run = results["fig5.7"].results[0][1]
    p_s = run["p_s"]
    assert p_s.min() < p_s[0] - 1e4          # flow demand lowers the line pressure
    assert abs(p_s[-1] - p_s[0]) < 0.02 * p_s[0]


@pytest.mark.parametrize("name", ["fig6.2", "fig6.3"])
def test_contact_is_stable_and_reaches_1000N(results, name):
    # fig6.2 also runs the full contact model and the third-order valve
    runs = results[name].metrics["runs"]
    assert len(runs) == (3 if name == "fig6.2" else 1)
    for label, m in runs.items():
        assert m["rebounds"] == 0, label
        assert m["switches"] == 1, label
        assert 0.08 < m["approach_velocity"] < 0.16, label     # thesis: about 0.12 m/s
        step = m["steps"][0]
        assert step["controlled"] == "force"
        assert abs(step["final_value"] - 1000.0) < 20.0, label


def test_friction_from_steady_runs_follows_tustin(results):
    """Fig. 2.5: friction from (2.4) at steady velocity equals the Tustin law (2.5)."""
    pr = results["fig2.4"].results[0][1].setup.params
    runs = list(results["fig2.4"].metrics["runs"].values())
    steady = 0
    for (v, friction), m in zip(results["fig2.4"].metrics["steady_friction"], runs,
                                strict=True):
        if m["velocity_std"] > 0.01 * abs(v):
            # stick-slip below ~60 mm/s: the Tustin slope f_s*C_l = 2e4 N s/m beats the damping
            assert abs(v) < 0.07
            continue
        steady += 1
        tustin = (pr.coulomb_friction + pr.stiction * np.exp(-pr.lubrication_coefficient
                                                              * abs(v))) * np.sign(v) \
            + pr.viscous_damping * v
        assert friction == pytest.approx(tustin, abs=3.0), v
    assert steady >= 4


def test_supply_ramp_does_not_change_the_position_response(results):
    runs = results["fig5.12"].metrics["runs"]
    assert len(runs) == 3
    times = [m["settling_time"] for m in runs.values()]
    assert max(times) - min(times) < 0.2
    ramp = results["fig5.12"].results[2][1]
    assert ramp["p_s"][0] == pytest.approx(1500 * 6894.757293168361)
    assert ramp["p_s"][-1] == pytest.approx(750 * 6894.757293168361)


def test_table_6_1_reaches_each_set_point(results):
    m = results["table6.1"].metrics["runs"]["table6.1"]
    steps = m["steps"]
    assert [s["controlled"] for s in steps] == ["position", "force", "force", "position"]
    assert abs(steps[0]["final_value"] - 0.02) < 0.5e-3
    assert abs(steps[1]["final_value"] - 500.0) < 0.02 * 500.0
    assert abs(steps[2]["final_value"] - 1000.0) < 0.02 * 1000.0
    assert abs(steps[3]["final_value"] - 0.02) < 0.5e-3
    assert m["switches"] == 2 and m["rebounds"] == 0
    assert 4.0 < m["contact_time"] < 5.0


def test_steady_velocity_is_monotonic_with_a_deadband(results):
    pairs = np.array(results["fig2.4"].metrics["steady_velocity"])
    u, v = pairs[:, 0], pairs[:, 1]
    assert np.all(np.diff(v) > 0)
    assert np.all(np.sign(v) == np.sign(u))
    # about 0.07 m/s per volt near 1 V at 1000 psi (thesis (5.9): alpha_1/alpha_3 ~ 0.07)
    assert 0.05 < v[u == 1.0][0] < 0.1


@pytest.mark.parametrize("name", ["fig4.20", "fig5.7", "fig5.14", "table6.1"])
def test_regression_against_stored_reference_curves(results, name):
    """Tolerance: position 0.1 mm, force 10 N + 1 %, at 20 Hz. Stick-slip makes the exact
    trajectory sensitive to floating-point details, hence not bit-exactness across
    machines; a change of the model moves these curves by much more."""
    ref = np.genfromtxt(REFERENCE / f"{name}.csv", delimiter=",", names=True)
    run = results[name].results[0][1]
    idx = np.rint(ref["t"] * run.setup.params.sample_rate).astype(int)
    assert np.allclose(run.t[idx], ref["t"])
    assert np.max(np.abs(run["x"][idx] - ref["x"])) < 0.1e-3
    assert np.all(np.abs(run["f"][idx] - ref["f"]) < 10.0 + 0.01 * np.abs(ref["f"]))


def test_runs_are_deterministic():
    a = run_scenario(load_scenario("fig4.20", overrides={"sigma_f": 5.0}))
    b = run_scenario(load_scenario("fig4.20", overrides={"sigma_f": 5.0}))
    for (_, ra), (_, rb) in zip(a.results, b.results, strict=True):
        for k in ra.signals:
            assert np.array_equal(ra[k], rb[k], equal_nan=True), k


def test_scenario_errors_are_clear(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = [")
    with pytest.raises(ScenarioError, match="malformed TOML"):
        load_scenario(bad)
    bad.write_text('duration = "1 s"\ncontrol = "force"\nbogus = 1\n')
    with pytest.raises(ScenarioError, match="bogus"):
        load_scenario(bad)
    bad.write_text('duration = "1 s"\ncontrol = "force"\ncontroller = "force-linear"\n')
    with pytest.raises(ScenarioError, match="schedule"):
        load_scenario(bad)
    bad.write_text('duration = "1 kg"\n')
    with pytest.raises(ScenarioError, match="duration"):
        load_scenario(bad)
    with pytest.raises(ParameterError, match="k_e"):
        load_scenario("fig4.20", overrides={"k_e": "-3 N/m"})


def test_user_copy_of_a_scenario_runs(tmp_path):
    src = Path(load_scenario("fig4.20").source).read_text()
    mine = tmp_path / "mine.toml"
    mine.write_text(src.replace('force = "1000 N"', 'force = "600 N"'))
    res = run_scenario(load_scenario(mine))
    for m in res.metrics["runs"].values():
        assert abs(m["final_value"] - 600.0) < 12.0


def test_filippov_condition_is_reported_per_contact_event(results):
    for name in ("fig6.2", "table6.1"):
        for label, m in results[name].metrics["runs"].items():
            events = m["contact_events"]
            assert len(events) == 1, (name, label)
            ev = events[0]
            assert ev["filippov_unique"] == (ev["approach_velocity"] > ev["desired_velocity"])
            assert ev["approach_velocity"] > 0.0


# ------------------------------------------------ controllers files and the user's rig
def _write_controllers(path, G, F, rate=None):
    from hydroqft.controllers.file import ControllerPair, ControllerSet

    return ControllerSet({"force": ControllerPair(G, F)}, sample_rate=rate,
                         source="test").write(path)


def test_a_controllers_file_runs_exactly_as_the_same_library_controllers(tmp_path):
    from hydroqft.controllers.library import get

    ctl = _write_controllers(tmp_path / "c.json", get("G_4.54"), get("F_4.55"), rate=200.0)
    src = Path(load_scenario("fig4.20").source).read_text()
    mine = tmp_path / "mine.toml"
    mine.write_text(src.replace('controller = "force-nonlinear"', 'controllers_file = "c.json"')
                    .replace('duration = "5 s"', 'duration = "0.5 s"'))
    lib = tmp_path / "lib.toml"
    lib.write_text(src.replace('duration = "5 s"', 'duration = "0.5 s"'))
    a, b = run_scenario(load_scenario(mine)), run_scenario(load_scenario(lib))
    assert load_scenario(mine).controllers_source == "test"
    for (_, ra), (_, rb) in zip(a.results, b.results, strict=True):
        for k in ra.signals:
            assert np.array_equal(ra[k], rb[k], equal_nan=True), k
    # the same file given from outside replaces the scenario's library pair
    c = run_scenario(load_scenario(lib, controllers=ctl))
    for (_, ra), (_, rc) in zip(a.results, c.results, strict=True):
        assert np.array_equal(ra["u"], rc["u"])


def test_a_controllers_file_for_another_rate_is_refused(tmp_path):
    from hydroqft.controllers.library import get
    from hydroqft.errors import HydroqftError

    ctl = _write_controllers(tmp_path / "c.json", get("G_4.54"), get("F_4.55"), rate=500.0)
    with pytest.raises(HydroqftError, match="designed for 500 Hz but run 'k_e = 35 kN/m' "
                                            "runs at 200 Hz"):
        load_scenario("fig4.20", controllers=ctl)
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = "1 s"\ncontroller = "force-linear"\ncontrollers_file = "c.json"\n')
    with pytest.raises(ScenarioError, match="controllers_file"):
        load_scenario(bad)


def test_scenario_values_that_replace_the_users_rig_are_listed():
    from hydroqft.params import ActuatorParameters

    rig = ActuatorParameters.default().with_overrides(k_e=1.0e6)
    s = load_scenario("table6.1", base=rig)
    assert "k_e: scenario table6.1 35 kN/m overrides rig 1000 kN/m" in s.overrides
    assert load_scenario("table6.1").overrides == ()        # the thesis rig, no base given
    assert all(r.params.environment_stiffness == 35e3 for _, r in s.runs)


def test_duplicate_run_labels_are_refused(tmp_path):
    src = Path(load_scenario("fig4.20").source).read_text()
    mine = tmp_path / "dup.toml"
    mine.write_text(src.replace('label = "k_e = 100 kN/m"', 'label = "k_e = 35 kN/m"'))
    with pytest.raises(ScenarioError, match="two runs are labelled 'k_e = 35 kN/m'"):
        load_scenario(mine)
