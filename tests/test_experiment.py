"""Experimental route to the LTI-equivalent force family (thesis Sec. 4.2.2, (4.36))."""

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.ident.equivalent import THESIS_RANGES
from hydroqft.ident.experiment import (
    ExperimentalFamily,
    default_conditions,
    default_prefilter_pole,
    experimental_family,
    prefilter,
    tune_proportional,
)
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.sim.metrics import step_metrics


@pytest.fixture(scope="module")
def family() -> ExperimentalFamily:
    return experimental_family(n_per_axis=2)


def test_prefilter_settles_in_target_time():
    pole = default_prefilter_pole(1.0)
    tf = prefilter(pole)
    assert tf.dcgain() == pytest.approx(1.0)
    t = np.linspace(0.0, 3.0, 30001)
    x = pole * t
    y = 1.0 - (1.0 + x) * np.exp(-x)              # step response of 1/(s/p+1)^2
    assert step_metrics(t, y, 1.0, y0=0.0)["settling_time"] == pytest.approx(1.0, abs=2e-3)
    with pytest.raises(HydroqftError):
        prefilter(-1.0)


def test_tuned_loop_meets_thesis_spec_at_nominal():
    tuned = tune_proportional(ActuatorParameters.default(), 1000.0)
    assert tuned.meets_spec
    assert tuned.overshoot_percent < 5.0
    assert 0.5 < tuned.settling_time <= 1.5
    assert tuned.kp > 0 and tuned.evaluations < 40
    assert tuned.u_peak < ActuatorParameters.default().u_max
    # the P loop's steady-state error (friction, dead-band) is small but reported
    assert abs(tuned.steady_state_error) < 0.05 * 1000.0
    # recheck on the true force of the recorded run
    res = tuned.result
    m = step_metrics(res.t, res["f"], 1000.0, y0=0.0)
    assert m["overshoot_percent"] < 5.0


def test_the_batched_gain_search_is_the_run_by_run_one():
    """The candidate gains run in one batched kernel call per stage: the kept gain's
    record is simulate()'s of the same run, bit for bit, and every tried gain's figures
    are those of its own single run."""
    from hydroqft.ident.experiment import _figures, _setup
    from hydroqft.sim.closed_loop import simulate

    pr = ActuatorParameters.default().with_overrides(environment_stiffness=2.0e5)
    tuned = tune_proportional(pr, 600.0, seed=5)
    pole = default_prefilter_pole(1.0)
    one = simulate(_setup(pr, 600.0, tuned.kp, pole, 4.0, 5))
    for ch in ("f", "u", "x"):
        assert np.array_equal(tuned.result[ch], one[ch]), ch
    assert _figures(one, 600.0)["settling_time"] == tuned.settling_time


def test_default_conditions_are_the_vertices():
    conds = default_conditions(2)
    assert len(conds) == 8
    assert {c["set_point"] for c in conds} == {500.0, 1000.0}
    assert len(default_conditions(3)) == 27
    with pytest.raises(HydroqftError):
        default_conditions(1)


def test_family_matches_thesis_scale(family):
    assert family.kind == "force-experiment"
    assert len(family.alphas) + len(family.skipped) == 8
    assert len(family.alphas) >= 6
    assert np.all(np.isfinite(family.alphas))
    assert np.all(family.fit_percent > 80.0)
    thesis = THESIS_RANGES["force-experiment"]
    lo = thesis["alpha_1"][0] / thesis["alpha_3"][1]
    hi = thesis["alpha_1"][1] / thesis["alpha_3"][0]
    ratio = family.alphas[:, 0] / family.alphas[:, 2]     # force rate per volt, N/(V s)
    assert np.all(ratio > lo / 10) and np.all(ratio < hi * 10)
    assert np.all(family.alphas[:, 2] > 0)
    assert all(c["overshoot_percent"] < 5.0 for c in family.conditions)
    js = family.to_json()
    assert js["pairs"] == len(family.alphas) and js["skipped"] == len(family.skipped)
    assert [row["coefficient"] for row in family.comparison()] == ["alpha_1", "alpha_2",
                                                                    "alpha_3"]


def test_family_is_deterministic(family):
    again = experimental_family(n_per_axis=2)
    np.testing.assert_array_equal(family.alphas, again.alphas)
    np.testing.assert_array_equal(family.fit_percent, again.fit_percent)


def test_explicit_condition_list():
    fam = experimental_family([{"k_e": 65e3, "p_s": 1000 * 6894.757, "set_point": 750.0}])
    assert len(fam.alphas) == 1 and fam.conditions[0]["k_e"] == 65e3


def test_position_experimental_route():
    """The experimental route in free space: P position loops tuned per condition, fitted on
    the measured position; every member in the thesis's form with a good fit."""
    from hydroqft.ident.experiment import default_position_conditions

    conds = default_position_conditions(2)
    assert len(conds) == 8 and {c["set_point"] for c in conds} == {0.01, 0.05}
    fam = experimental_family(conds[:2], kind="position")
    assert fam.kind == "position-experiment" and len(fam.alphas) == 2
    assert fam.fit_percent.min() > 95.0
    a1, a2, a3 = fam.alphas.T
    assert np.all(a1 > 0) and np.all(a3 > 10) and np.all(a3 < 60)
    for c in fam.conditions:
        assert c["overshoot_percent"] < 5.0 and c["settling_time"] < 1.5
    # the valve-and-area gain of the rig: alpha_1/alpha_3 ~ k_sp K_s / A in m/(V s)
    assert np.all((a1 / a3 > 0.01) & (a1 / a3 < 1.0))
