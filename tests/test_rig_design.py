"""The QFT design loop closed through the nonlinear rig (design_on_rig)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.ident.equivalent import model_based_family
from hydroqft.ident.experiment import experimental_family
from hydroqft.qft.design import load_design, with_family
from hydroqft.studies.rig_design import design_on_rig, identify_plants, with_controllers
from hydroqft.sweep import PassSpec, run_sweep, sample_metrics

#: rig samples per round: with 24 (seed 0) round 1 fails 5 of them and the worst case,
#: round 2 passes every sample and the worst case (with 40, round 2 passed every sample but
#: not the worst case, and a third, costlier design was needed: the same loop, longer)
SAMPLES = 24


@pytest.fixture(scope="module", autouse=True)
def _each_design_once():
    """Every round-1 design of this module is the same QFT design (the small problem,
    no extra margin, seed and maxiter alike) in four loops: ``hydroqft.qft.design.design``
    (deterministic for a given problem and settings) is computed once per distinct
    (problem, settings), keyed by their pickle with every transfer function as its
    coefficients (its lazily cached poles and zeros left out); the loops, sweeps and worst
    cases around it run in full."""
    import importlib
    import io
    import pickle

    from hydroqft.lti import TransferFunction

    class Key(pickle.Pickler):
        def persistent_id(self, obj):
            if isinstance(obj, TransferFunction):
                return ("tf", obj.num_coeffs.tobytes(), obj.den_coeffs.tobytes())
            return None

    def key_of(*parts) -> bytes:
        buf = io.BytesIO()
        Key(buf).dump(parts)
        return buf.getvalue()

    qd = importlib.import_module("hydroqft.qft.design")   # the module, not hydroqft.qft.design()
    run, seen = qd.design, {}

    def once(*args, **kw):
        key = key_of(args, sorted(kw.items()))
        if key not in seen:
            seen[key] = run(*args, **kw)
        return seen[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(qd, "design", once)
        yield seen


@pytest.fixture(scope="module")
def small_position_problem():
    """The quick reproduce's position problem: 8 model-based + 8 experimental members,
    the position disturbance file family, 30 loop-shaper iterations."""
    fam = model_based_family("position", samples=4, outputs_per_sample=2, seed=0)
    exp = experimental_family(seed=0, kind="position")
    return with_family(load_design("position"), fam.transfer_functions
                       + exp.transfer_functions, name="position@small")


@pytest.fixture(scope="module")
def loop(small_position_problem):
    """One process: the same rounds as with ``workers=2`` (pass rates, worst cases and G
    alike, measured) without starting process pools inside a test worker (about 0.8 s
    of CPU, 8.2 s -> 7.4 s); that workers change no result is tests/test_sweep.py's and
    tests/test_worst_case.py's."""
    return design_on_rig(small_position_problem, "fig5.7", "5.1", rounds=3, samples=SAMPLES,
                         maxiter=30, workers=1)


def test_round_one_fails_on_the_rig_and_a_later_round_passes(loop):
    first, last = loop.rounds[0], loop.rounds[-1]
    assert first.lti_ok and not first.passed and first.pass_rate < 1.0
    assert first.failing and first.identified > 0
    assert last.passed and loop.passed and loop.chosen == len(loop.rounds) - 1
    assert last.family_size == first.family_size + sum(r.identified for r in loop.rounds[:-1])
    # round 1 keeps its required margins, so "auto" stays on the model family
    assert first.margins_met and all(r.surveyed == 0 for r in loop.rounds)
    assert [r.family_source for r in loop.rounds] == \
        ["model"] + ["model + identified"] * (len(loop.rounds) - 1)
    assert loop.model_check is None and loop.to_json()["model_check"] is None
    assert loop.message.startswith(f"round {last.round} of {len(loop.rounds)} passes the rig")
    # an independent sweep of each round's controller gives the recorded figures
    for r in (first, last):
        sc = with_controllers("fig5.7", r.controller, r.prefilter)
        t = run_sweep(sc, "5.1", SAMPLES, "lhs", seed=0, progress=False).to_pandas()
        assert r.pass_rate == t["passed"].mean()
        assert r.worst_overshoot_percent == t["overshoot_percent"].max()
        assert r.mean_settling_time == pytest.approx(t["settling_time"].mean(), rel=1e-12)
        assert r.peak_control_voltage == t["peak_control_voltage"].abs().max()
    # round 1's failing conditions fail when replayed with its controller; round 2's
    # controller passes there
    sc1 = with_controllers("fig5.7", first.controller, first.prefilter)
    sc2 = with_controllers("fig5.7", last.controller, last.prefilter)
    for c in first.failing:
        assert PassSpec().failures(sample_metrics(sc1, c.parameters)) == list(c.failed)
        assert c.failed and c.limit_ratio > 1.0
        assert PassSpec().passes(sample_metrics(sc2, c.parameters))
    # the worst case of the kept design passes, and it is no better than the sweep's worst
    assert last.worst_case.passed and last.worst_case.value <= 1.0
    assert last.worst_case.value >= last.worst_case.sweep_worst


def test_result_conventions(loop):
    js = loop.to_json()
    assert json.loads(json.dumps(js)) == js
    assert [r["round"] for r in js["rounds"]] == [r.round for r in loop.rounds]
    assert js["passed"] is True and js["chosen_round"] == loop.rounds[-1].round
    assert js["tradeoff"][0]["pass_rate"] == loop.rounds[0].pass_rate
    df = loop.to_pandas()
    assert list(df["round"]) == [r.round for r in loop.rounds]
    assert list(df["pass_rate"]) == [r.pass_rate for r in loop.rounds]
    fig = loop.plot()
    ax = fig.axes[0]
    assert ax.get_xlabel() == "mean 2 % settling time [s]" and ax.get_ylabel() == "pass rate [%]"


def test_identified_plants_reproduce_their_records(loop):
    """Golubev's fit at a failing condition: the fitted plant, driven by the recorded
    valve voltage, follows the recorded position (fit recomputed here with lsim)."""
    import dataclasses

    from scipy.signal import lsim

    from hydroqft.sim.closed_loop import simulate
    from hydroqft.studies.rig_design import FIT_WINDOW

    first = loop.rounds[0]
    sc = with_controllers("fig5.7", first.controller, first.prefilter)
    cond = first.failing[0].parameters
    fam, skipped = identify_plants(sc, [cond])
    assert fam is not None and not skipped and fam.kind == "position-experiment"
    setup = sc.runs[0][1]
    res = simulate(dataclasses.replace(setup, params=setup.params.with_overrides(**cond)))
    keep = res.t <= FIT_WINDOW + 1e-9
    t, u, y = res.t[keep], np.asarray(res["u"])[keep], np.asarray(res["x_meas"])[keep]
    tf = fam.transfer_functions[0]
    _, yhat, _ = lsim((tf.num_coeffs, tf.den_coeffs), u, t)
    fit = 100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean()))
    assert fit == pytest.approx(float(fam.fit_percent[0]), abs=0.5) and fit > 50.0


def test_no_controller_message_names_the_failing_conditions_and_the_tradeoff(
        small_position_problem):
    r = design_on_rig(small_position_problem, "fig5.7", "5.1", rounds=1, samples=SAMPLES,
                      maxiter=30, generations=2)
    assert not r.passed and len(r.rounds) == 1
    msg = r.message
    assert msg.startswith("no position controller of the structure")
    assert "the round limit (1) was reached" in msg
    assert f"round 1: {100 * r.rounds[0].pass_rate:.1f} %" in msg
    assert r.rounds[0].failing[0].source in msg


@pytest.mark.parametrize("kwargs, needle", [
    ({"rounds": 0}, "rounds must be a positive integer"),
    ({"near": 1.5}, "near must be in (0, 1]"),
    ({"survey": 0}, "survey must be a positive integer"),
    ({"family": "models"}, "family must be one of auto, model, rig, got 'models'"),
])
def test_bad_arguments(kwargs, needle):
    with pytest.raises(HydroqftError, match=needle.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        design_on_rig("position", "fig5.7", "5.1", **kwargs)


@pytest.mark.parametrize("argv, needle", [
    (["--rig", "fig5.7"], "--rig and --box go together"),
    (["--box", "5.1"], "--rig and --box go together"),
    (["--config", "thesis", "--box", "5.1"], "--rig and --box go together"),
    (["--rig", "fig5.7", "--box", "5.1", "--config", "no_such_rig.toml"], "no_such_rig.toml"),
    (["--rig", "fig4.20", "--box", "4.2"], "pick a position scenario"),
    (["--rig", "nope", "--box", "5.1"], "unknown scenario 'nope'"),
    (["--rig", "fig5.7", "--box", "no_such_box.toml"], "no_such_box.toml"),
    (["--rig", "fig5.7", "--box", "5.1", "--rounds", "0"], "--rounds 0 must be >= 1"),
    (["--rig", "fig5.7", "--box", "5.1", "--samples", "0"], "--samples 0 must be >= 2"),
])
def test_cli_bad_input_is_one_line(argv, needle, capsys):
    assert main(["qft", "design", "position", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hydroqft: error:") and needle in err[0], err


def test_cli_json_and_atomic_outputs(tmp_path, capsys):
    """On the cheaper position file of tests/design_support.py (its name, and so the
    output names, stay ``position``): the property is the command's JSON and files."""
    from design_support import small_position_file

    out = tmp_path / "rig"
    src = small_position_file(tmp_path)
    assert main(["qft", "design", str(src), "--rig", "fig5.7", "--box", "5.1",
                 "--rounds", "1", "--samples", "8", "--workers", "1", "--out", str(out),
                 "--no-plot", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["scenario"] == "fig5.7" and js["box"] == "5.1" and len(js["rounds"]) == 1
    assert js["rounds"][0]["samples"] == 8
    assert sorted(p.name for p in out.iterdir()) == ["controllers.json", "position_rig.json",
                                                     "position_rig_rounds.csv"]
    on_disk = json.loads((out / "position_rig.json").read_text())
    assert on_disk["rounds"] == js["rounds"] and on_disk["files"] == js["files"]


def test_cli_config_is_the_rig_swept(monkeypatch, capsys):
    """``--config`` makes the rig the design loop sweeps: the scenario handed to
    design_on_rig carries the calibrated rig's parameters, not the built-in ones."""
    import hydroqft.studies.rig_design as rd
    from hydroqft.params.actuator import ActuatorParameters

    seen = {}

    def fake(problem, scenario, box, **kw):
        seen["scenario"] = scenario
        raise HydroqftError("stop here")

    monkeypatch.setattr(rd, "design_on_rig", fake)
    assert main(["qft", "design", "position", "--rig", "fig5.7", "--box", "5.1",
                 "--config", "thesis-calibrated"]) == 2
    cal = ActuatorParameters.from_toml("thesis-calibrated")
    assert cal.bulk_modulus != ActuatorParameters.from_toml("thesis").bulk_modulus
    setups = [setup for _, setup in seen["scenario"].runs]
    assert setups and all(s.params.bulk_modulus == cal.bulk_modulus for s in setups)


def test_each_failing_round_asks_the_next_design_for_more_margin(loop):
    """Round 1 fails on the rig, so round 2 designs with every spec's required margin
    raised by 0.5 dB (the position file's 0.5 dB -> 1.0 dB); margins_met judges each round
    by the file's own 0.5 dB."""
    first, second = loop.rounds[0], loop.rounds[1]
    assert first.extra_margin_db == 0.0 and second.extra_margin_db == 0.5
    assert [c.required_margin_db for c in first.design.verification.checks] == [0.5] * 4
    assert [c.required_margin_db for c in second.design.verification.checks] == [1.0] * 4
    for r in (first, second):
        want = r.design.ok and all(c.informative_margin_db >= 0.5 - 1e-9
                                   for c in r.design.verification.checks)
        assert r.margins_met is want
        js = r.to_json()
        assert js["extra_margin_db"] == r.extra_margin_db and js["margins_met"] is want


@pytest.mark.parametrize("kw, word", [({"margin_step_db": -0.5}, "margin_step_db"),
                                      ({"margin_step_db": float("nan")}, "margin_step_db"),
                                      ({"max_extra_margin_db": "1 dB"}, "max_extra_margin_db")])
def test_bad_margin_step_is_one_line(kw, word):
    with pytest.raises(HydroqftError, match=word) as e:
        design_on_rig("position", "fig5.7", "5.1", rounds=2, samples=4, **kw)
    assert "\n" not in str(e.value)


def test_auto_switches_to_the_rig_family_when_round_one_misses_its_margins(
        small_position_problem, monkeypatch):
    """When round 1 misses its required margins over the model family (forced here: the
    small problem keeps them), "auto" designs round 2 over the rig's own plants: the
    survey's (identified with round 1's controller at LHS points of the box, seed + 1)
    and those of round 1's failing conditions. The kept controller is checked over the
    model family too."""
    from hydroqft.qft.design import analyze
    from hydroqft.studies import rig_design
    from hydroqft.sweep import sweep_box

    monkeypatch.setattr(rig_design, "_margins_met", lambda res, d: False)
    # 40 samples: round 2 over the rig's plants is a cheaper design than with SAMPLES
    r = design_on_rig(small_position_problem, "fig5.7", "5.1", rounds=2, samples=40,
                      maxiter=30, survey=6, generations=2)
    first, second = r.rounds
    assert not first.margins_met and first.family_source == "model"
    assert 0 < first.surveyed <= 6 and first.identified > 0
    assert second.family_source == "rig"
    assert second.family_size == first.surveyed + first.identified
    # the survey is the box's LHS (seed + 1) identified with round 1's controller
    sc = with_controllers("fig5.7", first.controller, first.prefilter)
    fam, _ = identify_plants(sc, list(sweep_box("5.1").lhs(6, seed=1)))
    assert len(fam.transfer_functions) == first.surveyed
    # the model check is an independent verification of the kept pair over the model family
    kept = r.rounds[r.chosen]
    if kept.family_source == "rig":
        res = analyze(small_position_problem, kept.controller, kept.prefilter)
        checks = res.sampled.checks if getattr(res, "sampled", None) is not None \
            else res.checks
        assert r.model_check == {c.name: c.informative_margin_db for c in checks}
        assert "over the model family:" in r.message
        assert r.to_json()["model_check"] == r.model_check
        assert r.to_pandas()["family_source"].tolist() == ["model", "rig"]
    else:
        assert r.model_check is None
