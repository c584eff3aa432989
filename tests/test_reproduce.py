"""hydroqft reproduce: one --quick run end to end (module-scoped), config errors, and a
failure injected part-way."""

from __future__ import annotations

import json
import re

import pytest

from hydroqft.cli import main
from hydroqft.reproduce import load_config, pipeline
from hydroqft.reproduce.report import SECTIONS
from hydroqft.reproduce.thesis import THESIS_VALUES, ours

OPTIONAL_ITEMS = {"force-disturbance", "position-disturbance", "force_linear",
                  "switching and mode poles", "force Nichols chart",
                  "position Nichols chart"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    code = main(["reproduce", "--quick", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    return code, out, summary


def test_quick_run_succeeds(quick_run):
    code, out, summary = quick_run
    assert code == 0
    assert (out / "report.html").is_file()
    for step in summary["steps"]:
        assert step["status"] == "ok", step
        for item in step["skipped"]:
            assert item["item"] in OPTIONAL_ITEMS, item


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
    for key in ("families.force.ranges.alpha_1", "coefficients.force.G.gain",
                "scenarios.fig4.20.thesis.settling_time",
                "contact.table6.1.thesis.steps.1.final_value"):
        assert ours(summary, key) is not None, key


def test_json_summary_on_stdout(tmp_path, capsys, monkeypatch):
    # --json with a stubbed pipeline: the payload shape only (the real run is above)
    def fake(out_dir, quick, config, progress):
        return pipeline.ReproduceResult(tmp_path, True, [], {"headline": {"x": 1}},
                                        None)
    monkeypatch.setattr("hydroqft.reproduce.reproduce", fake)
    assert main(["reproduce", "--quick", "--json", "--out", str(tmp_path)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["ok"] is True and payload["headline"] == {"x": 1}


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


def test_failure_in_a_later_step_keeps_earlier_outputs(tmp_path, capsys, monkeypatch):
    def boom(ctx):
        raise RuntimeError("injected failure")
    monkeypatch.setattr(pipeline, "_step_qft", boom)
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

    fam, reason = pipeline._optional_family("force-disturbance", unknown)
    assert fam is None and "unknown family" in reason

    def other():
        raise HydroqftError("no input-output pair could be fitted")

    with pytest.raises(HydroqftError):
        pipeline._optional_family("force-disturbance", other)


def test_report_marks_missing_parts_pending(tmp_path):
    from hydroqft.reproduce.report import render

    summary = {"steps": [{"index": 4, "name": "contact", "title": "contact task",
                          "status": "ok", "error": None, "seconds": 1.0, "skipped": []}],
               "contact": {"switching": {"status": "pending", "reason": "no module"},
                           "mode_poles": {"status": "pending", "reason": "no module"}}}
    html = render(tmp_path, summary)
    assert "pending: no module" in html
    for heading in SECTIONS:
        assert f">{heading}</h2>" in html


def test_families_step_is_deterministic(tmp_path):
    from hydroqft.reproduce.config import ReproduceConfig

    def run(name):
        ctx = pipeline._Ctx(out=tmp_path / name, cfg=ReproduceConfig(), quick=True,
                            progress=False, samples=2, outputs=1, maxiter=5, summary={})
        return pipeline._step_families(ctx)["families"]

    a, b = run("a"), run("b")
    assert a == b
    for f in (tmp_path / "a" / "families").iterdir():
        assert f.read_bytes() == (tmp_path / "b" / "families" / f.name).read_bytes(), f.name


def test_our_designs_meet_their_specs_and_ship_as_c(quick_run):
    from hydroqft.control.c_export import discrete_coefficients
    from hydroqft.lti import TransferFunction

    _, out, summary = quick_run
    for mode in ("force", "position"):
        assert summary["qft"][mode]["ours"]["satisfied"], summary["qft"][mode]["ours"]["specs"]
    ce = summary["contact"]["c_export"]
    src = (out / "contact" / "c" / "hqft_controllers.c").read_text()
    assert {"contact/c/hqft_controllers.h", "contact/c/hqft_controllers.c",
            "contact/c/example.c"} == set(ce["files"])
    ctrl = json.loads((out / "qft" / "controllers.json").read_text())
    for mode in ("force", "position"):
        g = ctrl[mode]["G"]
        b, a = discrete_coefficients(TransferFunction(g["num"], g["den"]),
                                     ce["sampling_rate_hz"])
        for v in list(b) + list(a)[1:]:
            assert repr(float(v)) in src, (mode, v)


def test_user_rig_config_end_to_end(tmp_path, quick_run):
    """The same command designs for another actuator: a lower supply and a stiffer, narrower
    environment range give other families and their own verified designs."""
    _, _, default = quick_run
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
