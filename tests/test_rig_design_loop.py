"""The rig-closed design loop's own logic (settings, stopping, family mode, kept pair,
cancel), fast: the LTI design step is a stand-in that hands out given controller pairs,
the rig (sweep, worst case, identification) is the real one at small sample counts."""

from __future__ import annotations

import dataclasses
import importlib
from types import SimpleNamespace

import pytest

from hydroqft.errors import HydroqftError
from hydroqft.qft.design import load_design
from hydroqft.sim.scenario import load_scenario
from hydroqft.studies.rig_design import RigDesignSettings, design_on_rig, with_controllers
from hydroqft.sweep import PassSpec, run_sweep

#: small loop: 6 sweep samples, 1 worst-case generation, a 4-evaluation polish
SMALL = dict(samples=6, generations=1, worst_case_maxiter=4, max_conditions=2, survey=2)


@pytest.fixture(scope="module")
def problem():
    return load_design("position")


@pytest.fixture(scope="module")
def pairs():
    """The thesis's position pair of fig5.7 (passes box 5.1 with limit ratios ~0.5) and
    the same with 0.3 x the controller gain (too slow: every sample fails)."""
    c = load_scenario("fig5.7").runs[0][1].controllers
    return {"good": (c.position, c.position_prefilter),
            "slow": (c.position * 0.3, c.position_prefilter)}


@pytest.fixture
def stand_in(monkeypatch, pairs):
    """Replace the LTI design by one that returns the pairs of ``order`` in turn;
    ``calls`` records the problem each design was asked for."""
    state = SimpleNamespace(order=[], calls=[], ok=True)

    def fake_design(d, seed=None, maxiter=None):
        G, F = pairs[state.order[len(state.calls)]]
        state.calls.append(d)
        return SimpleNamespace(controller=G, prefilter=F, ok=state.ok,
                               verification=SimpleNamespace(checks=[]))

    # the module (hydroqft.qft re-exports its ``design`` function under the same name)
    monkeypatch.setattr(importlib.import_module("hydroqft.qft.design"), "design", fake_design)
    return state


def _timeless(js):
    """A result's JSON without its wall times."""
    js = dict(js, added_seconds=None)
    js["rounds"] = [dict(r, seconds=None, design_seconds=None,
                         worst_case=dict(r["worst_case"], wall_time_s=None))
                    for r in js["rounds"]]
    return js


# --------------------------------------------------------------------- settings
def test_settings_defaults_are_the_documented_ones():
    s = RigDesignSettings()
    assert (s.rounds, s.samples, s.seed, s.near, s.max_conditions) == (4, 400, 0, 0.9, 6)
    assert (s.generations, s.worst_case_maxiter, s.workers) == (10, 100, 1)
    assert (s.margin_step_db, s.max_extra_margin_db, s.family, s.survey) == \
        (0.5, 1.5, "auto", 24)
    assert (s.fit_window, s.min_fit_percent) == (1.5, 50.0)
    assert s.spec == PassSpec() and isinstance(s.spec, PassSpec)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.rounds = 2


@pytest.mark.parametrize("kw, needle", [
    ({"rounds": 0}, "rounds must be a positive integer, got 0"),
    ({"samples": 2.0}, "samples must be a positive integer, got 2.0"),
    ({"workers": True}, "workers must be a positive integer, got True"),
    ({"worst_case_maxiter": -1}, "worst_case_maxiter must be a positive integer"),
    ({"seed": "0"}, "seed must be an integer, got '0'"),
    ({"maxiter": 0}, "maxiter must be a positive integer, got 0"),
    ({"near": 0.0}, "near must be in (0, 1], got 0.0"),
    ({"margin_step_db": float("inf")}, "margin_step_db must be a number of dB >= 0"),
    ({"max_extra_margin_db": -1.0}, "max_extra_margin_db must be a number of dB >= 0"),
    ({"family": "rigs"}, "family must be one of auto, model, rig, got 'rigs'"),
    ({"fit_window": 0.0}, "fit_window must be a number of seconds > 0, got 0.0"),
    ({"min_fit_percent": 101}, "min_fit_percent must be in [0, 100] %, got 101"),
    ({"spec": {"settling_time": 1.0}}, "spec must be a PassSpec, got dict"),
])
def test_bad_settings_are_one_line_errors(kw, needle):
    with pytest.raises(HydroqftError) as e:
        RigDesignSettings(**kw)
    msg = str(e.value)
    assert msg == f"RigDesignSettings: {needle}" or msg.startswith(f"RigDesignSettings: "
                                                                   f"{needle}")
    assert "\n" not in msg


def test_settings_and_keywords_together_or_unknown_are_refused():
    with pytest.raises(HydroqftError, match=r"give settings= or its keywords \(rounds\), "
                                            r"not both") as e:
        design_on_rig("position", "fig5.7", "5.1", settings=RigDesignSettings(), rounds=2)
    assert "\n" not in str(e.value)
    with pytest.raises(TypeError, match="'sample'; did you mean 'samples'"):
        design_on_rig("position", "fig5.7", "5.1", sample=4)
    with pytest.raises(HydroqftError, match="survey must be a positive integer"):
        design_on_rig("position", "fig5.7", "5.1", survey=0)


# ------------------------------------------------------------------------- loop
def test_the_loop_stops_at_the_first_passing_round(problem, stand_in, pairs):
    stand_in.order = ["slow", "good", "good"]
    r = design_on_rig(problem, "fig5.7", "5.1", rounds=3, **SMALL)
    assert len(stand_in.calls) == 2 and len(r.rounds) == 2      # round 3 never designed
    first, second = r.rounds
    assert not first.passed and second.passed and r.passed and r.chosen == 1
    assert r.message.startswith("round 2 of 2 passes the rig")
    # round 1 learned from its failures: round 2 designs over the model family plus the
    # plants identified, asking 0.5 dB more of every spec
    assert first.identified > 0 and second.family_source == "model + identified"
    assert second.family_size == first.family_size + first.identified
    assert [s.required_margin_db for s in stand_in.calls[1].specs] == \
        [s.required_margin_db + 0.5 for s in problem.specs]
    # the recorded pass rates are those of an independent sweep of each round's pair
    for q, name in zip(r.rounds, ("slow", "good"), strict=True):
        t = run_sweep(with_controllers("fig5.7", *pairs[name]), "5.1", 6, "lhs", seed=0,
                      progress=False).to_pandas()
        assert q.pass_rate == t["passed"].mean()
    assert first.pass_rate == 0.0 and second.pass_rate == 1.0


def test_the_kept_pair_is_the_one_reported(problem, stand_in, pairs):
    stand_in.order = ["good"]
    r = design_on_rig(problem, "fig5.7", "5.1", rounds=2, **SMALL)
    G, F = pairs["good"]
    assert len(r.rounds) == 1 and r.chosen == 0
    assert r.controller is r.rounds[0].controller and r.controller is G
    assert r.prefilter is F
    js = r.to_json()
    assert js["controller"] == G.to_json() == js["rounds"][0]["controller"]
    assert js["prefilter"] == F.to_json() and js["chosen_round"] == 1


def test_when_no_round_passes_the_best_round_is_kept(problem, stand_in):
    stand_in.order = ["slow", "slow"]
    r = design_on_rig(problem, "fig5.7", "5.1", rounds=2, margin_step_db=0.0, **SMALL)
    assert not r.passed and len(r.rounds) == 2
    key = [(-q.pass_rate, q.worst_case.value, q.mean_settling_time or float("inf"), i)
           for i, q in enumerate(r.rounds)]
    assert r.chosen == min(key)[3]
    assert r.controller is r.rounds[r.chosen].controller
    assert r.message.startswith("no position controller of the structure")


@pytest.mark.parametrize("family, surveys", [("model", False), ("auto", True)])
def test_family_model_never_surveys(problem, stand_in, family, surveys):
    """Round 1 misses its margins (the stand-in design does not verify): "auto" then
    surveys the rig, "model" never does."""
    stand_in.order = ["slow", "good"]
    stand_in.ok = False
    r = design_on_rig(problem, "fig5.7", "5.1", rounds=2, family=family, **SMALL)
    first, second = r.rounds
    assert first.margins_met is False
    assert (first.surveyed > 0) is surveys
    assert second.family_source == ("rig" if surveys else "model + identified")
    if not surveys:
        assert [q.surveyed for q in r.rounds] == [0, 0]
        assert second.family_size == first.family_size + first.identified


def test_settings_object_and_keywords_give_identical_results(problem, stand_in):
    stand_in.order = ["slow", "good", "slow", "good"]
    kw = dict(rounds=2, seed=3, **SMALL)
    by_kw = design_on_rig(problem, "fig5.7", "5.1", **kw)
    by_settings = design_on_rig(problem, "fig5.7", "5.1", settings=RigDesignSettings(**kw))
    assert len(stand_in.calls) == 4
    assert _timeless(by_kw.to_json()) == _timeless(by_settings.to_json())
    assert by_kw.seed == 3 and by_kw.limits == dataclasses.asdict(PassSpec())


def test_a_cancel_callback_stops_the_loop(problem, stand_in):
    class Cancelled(Exception):
        pass

    seen = []

    def cancel(rnd):
        seen.append(rnd.round)
        raise Cancelled

    stand_in.order = ["slow", "slow", "slow"]
    with pytest.raises(Cancelled):
        design_on_rig(problem, "fig5.7", "5.1", rounds=3, callback=cancel, **SMALL)
    assert seen == [1] and len(stand_in.calls) == 1


def test_pinned_plants_are_in_every_rounds_family(problem, stand_in):
    """``pinned`` plants (a contact certificate's linearized members) stay in the family
    of every round, also in a rig round that designs over the rig's own plants."""
    from hydroqft.lti import TransferFunction
    from hydroqft.studies.rig_design import _base_plants

    pins = [TransferFunction([1.0e-3 * k], [1.0, 30.0 + k, 0.0]) for k in (1, 2)]
    stand_in.order = ["slow", "good"]
    stand_in.ok = False                         # round 1 misses: "auto" goes to the rig
    r = design_on_rig(problem, "fig5.7", "5.1", rounds=2, pinned=pins, **SMALL)
    first, second = stand_in.calls
    assert r.rounds[1].family_source == "rig + pinned"
    assert r.rounds[0].family_source == "model + pinned"

    def coeffs(tfs):
        return [(tuple(t.num_coeffs), tuple(t.den_coeffs)) for t in tfs]

    own = _base_plants(problem)
    assert coeffs(_base_plants(first)) == coeffs(own + pins)
    assert coeffs(_base_plants(second)[-2:]) == coeffs(pins)
    assert len(_base_plants(second)) == r.rounds[0].surveyed + r.rounds[0].identified + 2
    # without pins round 1 is the problem itself
    stand_in.calls.clear()
    stand_in.order = ["good"]
    design_on_rig(problem, "fig5.7", "5.1", rounds=1, **SMALL)
    assert stand_in.calls[0] is problem
