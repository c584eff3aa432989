"""hydroqft reproduce on the user's actuator: boxes about the rig file's values, what a box
or a scenario replaces of the rig said once, a controllers file in place of our designs,
and the report's section on the user's rig. Fast: the pieces, not a whole run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.params.uncertainty import load_box
from hydroqft.reproduce.config import ReproduceConfig, load_config
from hydroqft.reproduce.context import Context

PSI = 6894.757293168361


def _rig(tmp_path, extra: str = "") -> ReproduceConfig:
    path = tmp_path / "my_rig.toml"
    path.write_text('[parameters]\nm_a = "25 kg"\np_s = "2000 psi"\nk_e = "1000 kN/m"\n'
                    + extra)
    return load_config(path)


def _ctx(tmp_path, cfg, **kw) -> Context:
    return Context(out=tmp_path / "out", cfg=cfg, quick=True, progress=kw.pop("progress", True),
                   samples=1, outputs=1, maxiter=5, **kw)


def test_user_rig_without_box_gets_the_tables_relative_ranges_about_it(tmp_path):
    cfg = _rig(tmp_path)
    for kind, table in (("force", "4.2"), ("position", "5.1")):
        box, ref = cfg.box(kind), load_box(table)
        rel = box.relative_ranges()
        assert list(rel) == list(ref.relative_ranges())
        for sym, lohi in ref.relative_ranges().items():
            assert rel[sym] == pytest.approx(lohi, rel=1e-12), sym
        assert box["m_a"].nominal == 25.0 and box["p_s"].nominal == pytest.approx(2000 * PSI)
        assert not box.overrides(cfg.params())
    assert cfg.box("force")["k_e"].as_tuple() == pytest.approx((1e6, 1e6 * 3 / 7, 1e6 / 0.7))
    notes = cfg.notes()
    assert notes[0].startswith("box: table_4_2's relative ranges about my_rig.toml (force "
                               "families and sweeps): k_e x[0.429, 1.43], d x[0.75, 1.25]")
    assert notes[1].startswith("box: table_5_1's relative ranges about my_rig.toml")
    assert len(notes) == 2
    # the built-in rig: the thesis tables, as before, and nothing to say
    assert ReproduceConfig().box("force") is None and ReproduceConfig().notes() == []


def test_a_box_that_replaces_the_rig_is_said_once(tmp_path):
    cfg = _rig(tmp_path, '[uncertainty]\nforce = "4.2"\nposition = "4.2"\n')
    assert cfg.box("force") == load_box("4.2")
    assert cfg.notes() == [
        "k_e: box table_4_2 sweeps [30 kN/m, 100 kN/m] about 70 kN/m, the rig has 1000 kN/m",
        "m_a: box table_4_2 sweeps [9.9 kg, 10.1 kg] about 10 kg, the rig has 25 kg",
        "p_s: box table_4_2 sweeps [500 psi, 1500 psi] about 1000 psi, the rig has 2000 psi"]


def test_scenario_overrides_go_to_stderr_once(tmp_path, capsys):
    ctx = _ctx(tmp_path, _rig(tmp_path))
    for _ in range(3):
        sc = ctx.scenario("table6.1")
    assert sc.runs[0][1].params.to_symbol_dict()["m_a"] == 25.0           # the user's mass stays
    err = capsys.readouterr().err.splitlines()
    assert err.count("k_e: scenario table6.1 35 kN/m overrides rig 1000 kN/m") == 1
    assert ctx.notes == err
    # the built-in rig: the thesis's experiments are the thesis's, nothing to note
    ctx = _ctx(tmp_path, ReproduceConfig())
    ctx.scenario("table6.1")
    assert ctx.notes == [] and capsys.readouterr().err == ""


def test_experimental_route_conditions_come_from_the_box(tmp_path):
    from hydroqft.ident.experiment import SET_POINT_RANGE, default_conditions
    from hydroqft.reproduce.families import experiment_conditions

    cfg = _rig(tmp_path)
    cond = experiment_conditions("force", cfg.box("force"), cfg.params())
    assert len(cond) == 8
    assert sorted({c["p_s"] for c in cond}) == pytest.approx([1000 * PSI, 3000 * PSI])
    assert sorted({c["k_e"] for c in cond}) == pytest.approx([1e6 * 3 / 7, 1e6 / 0.7])
    assert sorted({c["set_point"] for c in cond}) == list(SET_POINT_RANGE)
    pos = experiment_conditions("position", cfg.box("position"), cfg.params())
    assert sorted({c["beta"] for c in pos}) == pytest.approx([0.5e9, 1.5e9])
    assert experiment_conditions("force", None, cfg.params()) is None
    # the thesis tables on the built-in rig give the route's own grid
    from hydroqft.params.actuator import ActuatorParameters

    same = experiment_conditions("force", load_box("4.2"), ActuatorParameters.default())
    ref = default_conditions()
    assert [list(c) for c in same] == [list(c) for c in ref]
    assert np.array([list(c.values()) for c in same]) == pytest.approx(
        np.array([list(c.values()) for c in ref]), rel=1e-12)


def _controllers_file(tmp_path, rate=200.0, modes=("position", "force")):
    data = {"sample_rate_hz": rate, "source": "my design"}
    gains = {"position": ([60.0, 600.0], [1.0, 0.0]), "force": ([4e-4, 4e-3], [1.0, 0.0])}
    for m in modes:
        num, den = gains[m]
        data[m] = {"G": {"num": num, "den": den}, "F": {"num": [20.0], "den": [1.0, 20.0]}}
    path = tmp_path / "ctl.json"
    path.write_text(json.dumps(data))
    return path


def test_controllers_file_at_another_rate_is_refused_in_one_line(tmp_path, capsys):
    ctl = _controllers_file(tmp_path, rate=100.0)
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--controllers", str(ctl), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "100 Hz" in err[0] and "200 Hz" in err[0], err
    assert not out.exists()


def test_controllers_file_replaces_our_designs(tmp_path):
    from hydroqft.controllers.file import read_controllers
    from hydroqft.ident.equivalent import model_based_family
    from hydroqft.reproduce.designs import run_qft
    from hydroqft.reproduce.scenarios import ours_variant

    ctl = read_controllers(_controllers_file(tmp_path))
    ctx = _ctx(tmp_path, ReproduceConfig(controllers="ctl.json"), controller_set=ctl,
               progress=False)
    for kind in ("force", "position"):
        ctx.families[kind] = model_based_family(kind, samples=1, outputs_per_sample=2)
    step = run_qft(ctx)
    assert step.controllers_file == "my design"
    assert step.to_json()["controllers_file"] == "my design"
    for mode in ("force", "position"):
        d = step.designs[mode]
        assert d.rig is None                                            # nothing designed
        # the file's G/F verified over the thesis's family too (the verdict's row)
        np.testing.assert_array_equal(d.ours_on_thesis_family.controller.num[0][0],
                                      ctl.pair(mode).G.num[0][0])
        assert list(d.ours.controller.num[0][0]) == list(ctl.pair(mode).G.num[0][0])
        assert step.coefficients[mode].G.gain == pytest.approx(
            ctl.pair(mode).G.to_normalized().gain)
    written = json.loads((tmp_path / "out" / "qft" / "controllers.json").read_text())
    assert written["force"]["G"]["num"] == [4e-4, 4e-3]
    # the scenarios run the file's controllers, at the rig's rate
    sc = ctx.scenario("fig4.20")
    ours = ours_variant(ctx, sc, "fig4.20")
    assert ours.controllers_source == "my design"
    g = ours.runs[0][1].controllers.force
    np.testing.assert_array_equal(g.num[0][0], [4e-4, 4e-3])
    # a file without the mode a scenario needs: no "ours" run for it (not the thesis's G)
    ctx.controller_set = read_controllers(_controllers_file(tmp_path, modes=("force",)))
    assert ours_variant(ctx, ctx.scenario("fig5.7"), "fig5.7") is None


def test_report_shows_the_users_rig_not_the_calibrated_thesis_rig(tmp_path):
    from hydroqft.reproduce.pipeline import _actuator
    from hydroqft.reproduce.report import SECTIONS, USER_RIG_SECTION, render, sections
    from hydroqft.reproduce.steps import RunInfo, RunSummary

    cfg = _rig(tmp_path)
    ctx = _ctx(tmp_path, cfg, progress=False)
    ctx.note(cfg.notes(ctx.params))
    ctx.scenario("table6.1")
    info = RunInfo(version="0", quick=True, config=cfg.to_json(), samples=1, outputs=1,
                   maxiter=5, seed=0)
    run = RunSummary(info, (), actuator=_actuator(ctx), notes=tuple(ctx.notes))
    html = render(tmp_path, run)
    assert sections(run)[-1] == USER_RIG_SECTION and f">{USER_RIG_SECTION}</h2>" in html
    assert ">Calibrated thesis rig</h2>" not in html and "thesis-calibrated" not in html
    rows = {p["symbol"]: p for p in run.actuator["parameters"]}
    assert [p["symbol"] for p in run.actuator["parameters"][:3]] == ["m_a", "p_s", "k_e"]
    assert rows["m_a"]["value"] == 25.0 and rows["m_a"]["thesis"] == 10.0
    assert "<td>25 kg</td>" in html and "your file" in html
    assert "k_e: scenario table6.1 35 kN/m overrides rig 1000 kN/m" in html
    assert "table_4_2 about the rig" in html
    assert run.to_json()["notes"] == list(ctx.notes)
    # the built-in rig keeps its sections
    assert sections(RunSummary(info, ())) == SECTIONS


def test_the_verdict_note_states_the_rigs_own_rate():
    """The report's verdict note names the run's rate, not the built-in 200 Hz."""
    from types import SimpleNamespace

    from hydroqft.reproduce import report

    user = SimpleNamespace(actuator={"parameters": [{"symbol": "m_a", "value": 25.0},
                                                    {"symbol": "f_samp", "value": 500.0}]})
    assert report._rig_rate_hz(user) == 500.0
    assert report._rig_rate_hz(SimpleNamespace(actuator=None)) == 200.0
