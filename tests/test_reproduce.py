"""hydroqft reproduce: one --quick run end to end (module-scoped), config errors, and a
failure injected part-way."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

from hydroqft.cli import main
from hydroqft.reproduce import families, load_config, pipeline
from hydroqft.reproduce.context import Context
from hydroqft.reproduce.designs import RIG_ROUNDS
from hydroqft.reproduce.report import SECTIONS
from hydroqft.reproduce.steps import (
    ContactStep,
    FamiliesStep,
    FamilyEntry,
    RunInfo,
    RunSummary,
    ScenarioEntry,
    StepStatus,
)
from hydroqft.reproduce.thesis import THESIS_VALUES, compare

OPTIONAL_ITEMS = {"force-disturbance", "position-disturbance", "force_linear",
                  "switching and mode poles"}


@pytest.fixture(scope="module")
def quick_run(quick_reproduce):
    return quick_reproduce          # tests/conftest.py: one quick run for the session


def test_quick_run_succeeds(quick_run):
    code, out, summary = quick_run
    assert code == 0
    assert (out / "report.html").is_file()
    # the Nichols charts of the sampled designs (w-plane bounds and loops) are drawn
    for mode in ("force", "position"):
        assert (out / "qft" / f"{mode}_nichols.png").stat().st_size > 10_000
    for step in summary["steps"]:
        assert step["status"] == "ok", step
        for item in step["skipped"]:
            assert item["item"] in OPTIONAL_ITEMS, item


def test_ours_is_the_kept_pair_over_our_family_with_the_files_margins(quick_run):
    """When the rig loop keeps a later round (designed over a grown or the rig's own
    family, asking more margin), "ours" is that G/F verified over our family with the
    design file's own margins, and the round's own verdict is "ours_as_designed"."""
    from hydroqft.qft.design import load_design

    _, out, summary = quick_run
    later = 0
    for mode, file in (("force", "force_nonlinear"), ("position", "position")):
        q = summary["qft"][mode]
        own = {s.kind: s.required_margin_db for s in load_design(file).specs}
        assert {s["name"]: s["required_margin_db"] for s in q["ours"]["specs"]} == own
        kept = next(r for r in q["rig"]["rounds"] if r["round"] == q["rig"]["chosen_round"])
        assert q["ours"]["controller"]["num"] == kept["controller"]["num"]
        if q["rig"]["chosen_round"] == 1:
            assert "ours_as_designed" not in q
            continue
        later += 1
        asked = q["ours_as_designed"]
        assert asked["controller"]["num"] == kept["controller"]["num"]
        assert all(s["required_margin_db"] == own[s["name"]] + kept["extra_margin_db"]
                   for s in asked["specs"])
        assert (out / "qft" / f"{mode}_ours_as_designed.json").is_file()
    assert later >= 1      # the quick run's position loop passes in its second round


def test_report_is_self_contained_with_every_section(quick_run):
    _, out, _ = quick_run
    html = (out / "report.html").read_text()
    for heading in SECTIONS:
        assert f">{heading}</h2>" in html
    assert not re.search(r"https?://", html)
    assert "<link" not in html and "<script" not in html
    assert html.count("data:image/png;base64,") >= 6   # families, Nichols, scenarios


def test_outputs_of_every_step(quick_run):
    _, out, summary = quick_run
    for kind in ("force", "position"):
        assert (out / "families" / f"{kind}_family.json").is_file()
        assert (out / "qft" / f"{kind}_ours.json").is_file()
    assert (out / "qft" / "controllers.json").is_file()
    assert (out / "scenarios" / "metrics.csv").is_file()
    for name in ("fig4.20", "fig5.7", "table6.1"):
        assert name in summary["scenarios"]
        assert summary["scenarios"][name]["ours"] is not None
    assert (out / "thesis_vs_hydroqft.csv").is_file()
    for mode in ("force", "position"):
        rep = summary["qft"][mode]["ours"]
        assert rep["controller"]["num"] and rep["prefilter"]["num"]
        assert isinstance(rep["nominal_stable"], bool)
        assert {s["name"] for s in rep["specs"]} >= {"stability", "tracking"}


def test_contact_task_meets_table_6_1(quick_run):
    _, _, summary = quick_run
    t61 = summary["contact"]["table6.1"]["thesis"]
    steps = t61["steps"]
    assert [s["controlled"] for s in steps] == ["position", "force", "force", "position"]
    for s in steps:
        if s["controlled"] == "force":
            assert abs(s["final_value"] - s["target"]) <= 0.02 * s["target"], s
        else:
            assert abs(s["final_value"] - s["target"]) <= 0.5e-3, s
    assert t61["targets"]["all_met"]
    assert summary["contact"]["total_rebounds"] == 0
    events = [e for n in ("fig6.2", "fig6.3", "table6.1")
              for run in summary["contact"][n]["thesis_runs"].values()
              for e in run["contact_events"]]
    assert events and all("filippov_unique" in e for e in events)


def test_thesis_table_has_every_row(quick_run):
    _, _, summary = quick_run
    rows = summary["thesis_vs_hydroqft"]
    assert len(rows) == len(THESIS_VALUES)
    refs = {r["ref"] for r in rows}
    for ref in ("(4.36)", "(4.46)", "(4.53)", "(5.9)", "(5.15)", "(4.54)", "(4.55)",
                "(5.20)", "(5.21)", "Table 6.1 step 2"):
        assert ref in refs
    by_key = {r["key"]: r for r in rows}
    for key in ("families.force.ranges.alpha_1", "coefficients.force.G.gain",
                "scenarios.fig4.20.thesis.settling_time",
                "contact.table6.1.thesis.steps.1.final_value"):
        assert by_key[key]["hydroqft"] is not None, key
    # each row's key names where the same value sits in summary.json
    for r in rows:
        assert _at(summary, r["key"]) == r["hydroqft"], r["key"]
        if r.get("alt_key"):
            assert _at(summary, r["alt_key"]) == r["hydroqft_designed"], r["alt_key"]


def _at(node, key):
    """The value at a dotted path of summary.json (scenario names hold dots, list indices
    are numbers); raises KeyError when the path does not exist."""
    parts = key.split(".")
    i = 0
    while i < len(parts):
        if isinstance(node, list):
            node, i = node[int(parts[i])], i + 1
            continue
        for j in range(len(parts), i, -1):
            if ".".join(parts[i:j]) in node:
                node, i = node[".".join(parts[i:j])], j
                break
        else:
            raise KeyError(key)
    return node


def test_json_summary_on_stdout(tmp_path, capsys, monkeypatch):
    # --json with a stubbed pipeline: the payload shape only (the real run is above)
    def fake(out_dir, quick, config, box, controllers, progress):
        assert box is None and controllers is None
        return pipeline.ReproduceResult(tmp_path, True, _run_with_table61(), None)
    monkeypatch.setattr("hydroqft.reproduce.reproduce", fake)
    assert main(["reproduce", "--quick", "--json", "--out", str(tmp_path)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["ok"] is True
    assert payload["headline"] == {"table6.1.thesis.targets_met": True}
    assert payload["steps"][0]["name"] == "contact"


_INFO = RunInfo(version="0", quick=True, config={}, samples=2, outputs=1, maxiter=5, seed=0)


def _run_with_table61(**contact) -> RunSummary:
    entry = ScenarioEntry(name="table6.1", title="Table 6.1", figure=None, control="contact",
                          runs=("run",), thesis={"rebounds": 0, "steps": []},
                          thesis_runs={"run": {"rebounds": 0, "approach_velocity": 0.125,
                                               "switches": 1, "contact_events": []}},
                          plot="", files=(),
                          targets={"thesis": {"all_met": True, "steps": [
                              {"step": 1, "controlled": "force", "target": 500.0,
                               "final_value": 499.0, "error": -1.0, "tolerance": 10.0,
                               "met": True}]}})
    step = ContactStep({"table6.1": entry}, total_rebounds=0, filippov_all=True,
                       switching={"status": "pending", "reason": "no module"},
                       mode_poles={"status": "pending", "reason": "no module"}, **contact)
    return RunSummary(_INFO, (StepStatus(4, "contact", "contact task", "ok", None, 1.0),),
                      contact=step)


@pytest.mark.parametrize("text, needle", [
    ('[parameters]\np_s = "-5 psi"\n', "p_s"),
    ('[parameters]\nnot_a_symbol = 3\n', "not_a_symbol"),
    ('[families]\nsamples = 0\n', "samples"),
    ('[frobnicate]\nx = 1\n', "frobnicate"),
    ('[scenarios]\nnames = ["fig99"]\n', "fig99"),
])
def test_bad_config_exits_2_with_one_line(tmp_path, capsys, text, needle):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not out.exists()


def test_config_schema(tmp_path):
    (tmp_path / "box.toml").write_text(
        '[parameters.k_e]\nnominal = 50\nrange = [40, 60]\nunit = "kN/m"\n')
    cfg = tmp_path / "rig.toml"
    cfg.write_text('[parameters]\np_s = "1200 psi"\n'
                   '[uncertainty]\nforce = "box.toml"\n'
                   '[uncertainty.position.d]\nnominal = 400\nrange = [300, 500]\n'
                   'unit = "N*s/m"\n'
                   '[families]\nsamples = 3\noutputs = 2\n[qft]\nmaxiter = 10\n'
                   '[scenarios]\nnames = ["fig5.7"]\n')
    c = load_config(cfg)
    assert c.samples == 3 and c.outputs == 2 and c.maxiter == 10
    assert c.scenarios == ("fig5.7",)
    assert c.boxes["force"]["k_e"].high == pytest.approx(60e3)
    assert c.boxes["position"]["d"].low == pytest.approx(300.0)
    assert c.params().to_symbol_dict()["p_s"] == pytest.approx(1200 * 6894.757, rel=1e-6)


def test_failure_in_a_later_step_keeps_earlier_outputs(tmp_path, capsys, monkeypatch,
                                                      quick_run, quick_reproduce_result):
    """Step 2 fails: step 1's files and the report stay. What a failing step leaves needs
    no families of its own: step 1 here publishes the session quick run's (its result and
    files, written through the step's own staged folder)."""
    import shutil

    from hydroqft._io import staged_directory

    def boom(ctx):
        raise RuntimeError("injected failure")

    def same_families(ctx):
        with staged_directory(ctx.out / "families") as tmp:
            for f in (quick_run[1] / "families").iterdir():
                shutil.copyfile(f, tmp / f.name)
        return quick_reproduce_result.run.families

    steps = {"qft": boom, "families": same_families}
    monkeypatch.setattr(pipeline, "STEPS", tuple(
        dataclasses.replace(s, run=steps[s.name]) if s.name in steps else s
        for s in pipeline.STEPS))
    out = tmp_path / "out"
    code = main(["reproduce", "--quick", "--out", str(out)])
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("hydroqft: error: reproduce step 2 (qft) failed")
    assert "injected failure" in err[-1]
    assert (out / "families" / "force_family.json").is_file()
    assert not (out / "qft").exists()
    summary = json.loads((out / "summary.json").read_text())
    status = {s["name"]: s["status"] for s in summary["steps"]}
    assert status == {"families": "ok", "qft": "failed", "scenarios": "not run",
                      "contact": "not run", "report": "ok"}
    html = (out / "report.html").read_text()
    assert "injected failure" in html and ">Families</h2>" in html


def test_optional_family_kind_is_skipped_not_fatal():
    from hydroqft.errors import HydroqftError

    def unknown():
        raise HydroqftError("unknown family 'force-disturbance'; use force or position")

    fam, reason = families.optional_family("force-disturbance", unknown)
    assert fam is None and "unknown family" in reason

    def other():
        raise HydroqftError("no input-output pair could be fitted")

    with pytest.raises(HydroqftError):
        families.optional_family("force-disturbance", other)


def test_report_marks_missing_parts_pending(tmp_path):
    from hydroqft.reproduce.report import render

    html = render(tmp_path, _run_with_table61())
    assert "pending: no module" in html
    for heading in SECTIONS:
        assert f">{heading}</h2>" in html


def test_report_renders_from_step_results(tmp_path):
    """The report reads the step results' attributes: a family's ranges and fit, the
    Table 6.1 check and the contact runs appear as computed."""
    import dataclasses

    import numpy as np

    from hydroqft.ident.equivalent import FamilyResult
    from hydroqft.reproduce.report import render

    fam = FamilyResult("force", np.array([[2.0e4, 0.01, 20.0], [3.0e4, 0.02, 40.0]]),
                       np.array([99.25, 97.5]), [{}, {}])
    fams = FamiliesStep({"force": FamilyEntry("force", fam, {"alpha_1": [1.7e4, 2.59e5]}),
                         "position-disturbance": FamilyEntry(
                             "position-disturbance", None, {}, reason="not of the form")})
    run = RunSummary(_INFO, (StepStatus(1, "families", "LTI-equivalent families", "ok"),),
                     families=fams, contact=_run_with_table61().contact)
    html = render(tmp_path, run)
    assert "<td>[2e+04, 3e+04]</td><td>[1.7e+04, 2.59e+05]</td>" in html
    assert "2 models, worst fit 97.5 %" in html
    assert "not of the form" in html
    assert "Table 6.1 targets, thesis G/F: met" in html
    assert '<td class="num">499</td>' in html and '<td class="num">0.125</td>' in html
    # the thesis table reads the same objects: ours next to the thesis's value
    rows = {r["key"]: r for r in compare(run)}
    assert rows["families.force.ranges.alpha_3"]["hydroqft"] == [20.0, 40.0]
    assert rows["families.position-disturbance.ranges.alpha_1"]["hydroqft"] is None
    assert rows["contact.total_rebounds"]["hydroqft"] == 0
    qft_row = rows["qft.force.thesis_on_thesis_family.satisfied"]
    assert qft_row["hydroqft"] is None and qft_row["hydroqft_designed"] is None  # no QFT step
    # a configured run of fig4.20 only: fig5.7's rows are empty, fig4.20's read
    from hydroqft.reproduce.steps import RobustnessStep, ScenariosStep

    head = {"rise_time": 0.3, "settling_time": 0.75, "overshoot_percent": 1.5,
            "steady_state_error": 0.5, "peak_control_voltage": 2.0, "peak_velocity": 0.01}
    sc = ScenarioEntry(name="fig4.20", title="force step", figure="4.20", control="force",
                       runs=("run",), thesis=head, thesis_runs={"run": head},
                       plot="scenarios/fig4.20/fig4.20.png", files=())
    run = dataclasses.replace(run, scenarios=ScenariosStep(
        {"fig4.20": sc}, RobustnessStep(40, "lhs", 0, {}, {})))
    rows = {r["key"]: r for r in compare(run)}
    assert rows["scenarios.fig4.20.thesis.settling_time"]["hydroqft"] == 0.75
    assert rows["scenarios.fig4.20.thesis.settling_time"]["hydroqft_designed"] is None
    assert rows["scenarios.fig5.7.thesis.peak_velocity"]["hydroqft"] is None
    html = render(tmp_path, run)
    # steady-state error in its own unit's column: N for a force scenario, mm left empty
    assert ('<td>fig4.20</td><td>force</td><td>thesis G/F</td><td class="num">0.75</td>'
            '<td class="num">1.5</td><td class="num">0.5</td><td>&ndash;</td>'
            '<td class="num">2</td>') in html
    summary = run.to_json()
    assert summary["scenarios"]["fig4.20"]["thesis"]["settling_time"] == 0.75
    assert summary["families"]["force"]["ranges"]["alpha_1"] == [2.0e4, 3.0e4]
    assert summary["contact"]["table6.1"]["thesis"]["targets"]["all_met"] is True


def test_a_renamed_step_attribute_fails_loudly(tmp_path):
    """No silent None: a step result without the attribute the report reads raises."""
    import dataclasses
    from types import SimpleNamespace

    from hydroqft.reproduce.report import render

    run = _run_with_table61()
    broken = dataclasses.replace(run, contact=SimpleNamespace(
        **{k: v for k, v in vars(run.contact).items() if k != "total_rebounds"},
        rebounds_total=0))
    with pytest.raises(AttributeError, match="total_rebounds"):
        compare(broken)
    with pytest.raises(AttributeError, match="total_rebounds"):
        render(tmp_path, broken)


def test_families_step_is_deterministic(tmp_path, quick_run, quick_reproduce_result):
    """Step 1 run again on its own, with the session's quick run's settings, gives that
    run's families and the same bytes in every file (the quick run is the first of the
    two runs compared)."""
    from hydroqft.reproduce.config import ReproduceConfig

    _, out, _ = quick_run
    info = quick_reproduce_result.run.info
    assert info.quick and info.config == ReproduceConfig().to_json()
    ctx = Context(out=tmp_path / "a", cfg=ReproduceConfig(), quick=True, progress=False,
                  samples=info.samples, outputs=info.outputs, maxiter=info.maxiter)
    a = families.run_families(ctx).to_json()["families"]
    assert a == quick_reproduce_result.run.families.to_json()["families"]
    names = sorted(f.name for f in (tmp_path / "a" / "families").iterdir())
    assert names == sorted(f.name for f in (out / "families").iterdir()) and names
    for name in names:
        assert (tmp_path / "a" / "families" / name).read_bytes() == \
            (out / "families" / name).read_bytes(), name


def test_our_designs_meet_their_specs_and_ship_as_c(quick_run):
    from hydroqft.controllers.c_export import discrete_coefficients
    from hydroqft.lti import TransferFunction

    _, out, summary = quick_run
    for mode in ("force", "position"):
        q, rig = summary["qft"][mode], summary["qft"][mode]["rig"]
        ours = q["ours"]
        kept = rig["rounds"][rig["chosen_round"] - 1]
        # the kept round's own verdict, over the family it was designed on
        asked = q.get("ours_as_designed", ours)
        assert kept["lti_ok"] is asked["ok"]
        if not kept["lti_ok"]:
            # the rig-closed loop kept a design that holds on the rig but misses its LTI
            # specs over the family it was designed on: it must say so
            assert rig["passed"] and kept["passed"], rig["message"]
            assert "misses its LTI specs over the family it was designed on" in rig["message"]
    ce = summary["contact"]["c_export"]
    src = (out / "contact" / "c" / "hqft_controllers.c").read_text()
    assert {"contact/c/hqft_controllers.h", "contact/c/hqft_controllers.c",
            "contact/c/example.c"} == set(ce["files"])
    ctrl = json.loads((out / "qft" / "controllers.json").read_text())
    for mode in ("force", "position"):
        g = ctrl[mode]["G"]
        b, a = discrete_coefficients(TransferFunction(g["num"], g["den"]),
                                     ce["sample_rate_hz"])
        for v in list(b) + list(a)[1:]:
            assert repr(float(v)) in src, (mode, v)


def _no_drawing_no_certificate(mp):
    """For a second end-to-end run whose property is the config's numbers: the figures
    are built but not rendered to PNG (the session's quick run renders and checks them),
    and the stability certificate is left out as the step leaves it out when it cannot
    be computed (a skipped item; certificates of other rigs are
    tests/test_certificate_rig.py's). About a quarter of the run's CPU time."""
    import hydroqft.contact.certificate.report as certificate
    import hydroqft.plotting.reproduce as figures
    from hydroqft.errors import HydroqftError

    def no_certificate(*args, **kwargs):
        raise HydroqftError("left out by the test")

    mp.setattr(figures, "png_bytes", lambda fig, dpi=100: b"")
    mp.setattr(certificate, "certify_contact", no_certificate)


def test_user_rig_config_end_to_end(tmp_path, quick_run, monkeypatch):
    """The same command designs for another actuator: a lower supply and a stiffer, narrower
    environment range give other families and their own verified designs."""
    _, _, default = quick_run
    # one design round through the rig per mode: the verdicts asserted here are the LTI
    # designs' over the user's families (the rig loop's later rounds are
    # test_designs_are_closed_through_the_rig's and test_rig_design.py's)
    monkeypatch.setitem(RIG_ROUNDS, True, 1)
    _no_drawing_no_certificate(monkeypatch)
    (tmp_path / "box.toml").write_text(
        '[parameters.k_e]\nnominal = 80\nrange = [60, 100]\nunit = "kN/m"\n')
    cfg = tmp_path / "rig.toml"
    cfg.write_text('[parameters]\np_s = "1000 psi"\n[uncertainty]\nforce = "box.toml"\n'
                   '[scenarios]\nnames = ["fig4.20"]\n[contact]\nscenarios = ["table6.1"]\n')
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--config", str(cfg), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert all(step["status"] == "ok" for step in s["steps"])
    assert s["config"]["parameters"]["p_s"] == "1000 psi"
    ours, theirs = (x["families"]["force"]["ranges"]["alpha_1"] for x in (s, default))
    assert ours != theirs
    assert s["qft"]["force"]["ours"]["satisfied"] and s["qft"]["position"]["ours"]["satisfied"]
    assert list(s["scenarios"]) == ["fig4.20"]
    assert s["contact"]["table6.1"]["thesis"]["targets"]["all_met"]
    contact = next(step for step in s["steps"] if step["name"] == "contact")
    assert {"item": "stability certificate", "reason": "left out by the test"} in \
        contact["skipped"]


def test_robustness_sweeps_on_the_rig(quick_run):
    import pandas as pd

    _, out, summary = quick_run
    rb = summary["robustness"]
    assert set(rb["runs"]) == {"fig4.20", "fig5.7"} and rb["samples"] == 40
    for name, e in rb["runs"].items():
        for v in ("thesis", "ours"):
            table = pd.read_csv(out / e[v]["file"])
            assert len(table) == 40 and (table["error"].isna() | (table["error"] == "")).all()
            assert e[v]["pass_rate"] == pytest.approx(table["passed"].mean())
            assert e[v]["worst_overshoot_percent"] == pytest.approx(
                table["overshoot_percent"].max())
        # the thesis's controllers on the nonlinear rig over Table 4.2 / 5.1
        assert e["thesis"]["pass_rate"] >= 0.9, (name, e["thesis"])
    html = (out / "report.html").read_text()
    assert "Robustness on the nonlinear rig" in html


def test_designs_are_closed_through_the_rig(quick_run):
    """Step 2 designs both modes through the rig; its rounds are in the summary, the qft/
    folder and the report, and the kept round's sweep is the robustness sweep of ours
    (same samples, seed, limits and controllers)."""
    import pandas as pd

    _, out, summary = quick_run
    html = (out / "report.html").read_text()
    assert html.count("Design loop through the nonlinear rig") == 2
    for mode, name in (("force", "fig4.20"), ("position", "fig5.7")):
        rig = summary["qft"][mode]["rig"]
        assert rig["scenario"] == name and rig["rounds"]
        assert len(rig["rounds"]) <= RIG_ROUNDS[True]
        kept = next(r for r in rig["rounds"] if r["round"] == rig["chosen_round"])
        ours = summary["robustness"]["runs"][name]["ours"]
        assert kept["pass_rate"] == ours["pass_rate"]
        assert kept["worst_overshoot_percent"] == ours["worst_overshoot_percent"]
        assert kept["controller"]["num"] == summary["qft"][mode]["ours"]["controller"]["num"]
        assert kept["worst_case"]["value"] >= kept["worst_case"]["sweep_worst"]
        rounds = pd.read_csv(out / "qft" / f"{mode}_rig_rounds.csv")
        assert list(rounds["pass_rate"]) == [r["pass_rate"] for r in rig["rounds"]]
        assert (out / "qft" / f"{mode}_rig.json").is_file()
    # the quick run's small-family position design failed part of the rig sweep before
    # the loop; now a later round passes every sample and the worst case
    pos = summary["qft"]["position"]["rig"]
    assert pos["passed"] and pos["rounds"][0]["pass_rate"] < 1.0
    assert summary["robustness"]["runs"]["fig5.7"]["ours"]["pass_rate"] == 1.0


def test_steps_are_typed_callables_in_order():
    """STEPS names the five steps with their titles and holds the functions themselves
    (no lookup by name); the output folders a run owns are the steps' names."""
    from hydroqft.reproduce import STEPS
    from hydroqft.reproduce.contact_task import run_contact
    from hydroqft.reproduce.designs import run_qft
    from hydroqft.reproduce.scenarios import run_scenarios

    assert [(s.name, s.title) for s in STEPS] == [
        ("families", "LTI-equivalent families"), ("qft", "QFT designs"),
        ("scenarios", "thesis scenarios"), ("contact", "contact task"), ("report", "report")]
    assert [s.run for s in STEPS[:4]] == [families.run_families, run_qft, run_scenarios,
                                          run_contact]
    assert STEPS[4].run is pipeline.run_report
    assert isinstance(STEPS[0], pipeline.Step)
    with pytest.raises(dataclasses.FrozenInstanceError):
        STEPS[0].name = "other"
    assert pipeline.OWNED[:4] == ("families", "qft", "scenarios", "contact")
