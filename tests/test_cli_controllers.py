"""A designed controller through the CLI: ``qft design --out`` writes controllers.json,
``simulate``/``sweep``/``worst-case``/``qft analyze --controllers`` run it, and bad
files (another rate, a missing mode) are one-line errors with exit code 2."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from hydroqft.cli import main
from hydroqft.controllers.file import ControllerPair, ControllerSet, read_controllers
from hydroqft.controllers.library import get
from hydroqft.lti import TransferFunction

#: a small position design (4 plants, two specs, 4 frequencies): a few seconds
TINY_DESIGN = """\
name = "tiny_position"
description = "a small position design for the CLI tests"

[plant]
form = "alpha"
sampling = "vertices"
a1 = [0.77, 4.1]
a2 = [0.5, 1.0]
a3 = [16.7, 44.3]

[[specs]]
kind = "stability"
M = 1.4

[[specs]]
kind = "sensitivity"
M = 0.7
w_hi = 1.0

[design]
frequencies = [0.1, 1, 10, 50]
seed = 0
maxiter = 20
output_unit = "m"

[controller]
integrators = 1
real_zeros = 1
real_poles = 1
upper_frequency = 628.3
"""

#: a 0.5 s position step; ``{parameters}`` adds a [parameters] table
STEP = """\
name = "step"
title = "0.5 s position step"
duration = "0.5 s"
control = "position"
controller = "position"
{parameters}
[model]
contact = "none"

[[schedule]]
start = "0 s"
position = "5 mm"
"""


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hydroqft: error:"), err
    return err[0]


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """(folder, design file, the design's JSON) of ``qft design tiny --out``."""
    root = tmp_path_factory.mktemp("designed")
    design = root / "tiny.toml"
    design.write_text(TINY_DESIGN)
    out = root / "d"
    assert main(["qft", "design", str(design), "--out", str(out), "--no-plot", "--json"]) == 0
    report = json.loads((out / "tiny_position_design.json").read_text())
    return out, design, report


@pytest.fixture
def step(tmp_path):
    path = tmp_path / "step.toml"
    path.write_text(STEP.format(parameters=""))
    return path


def test_qft_design_out_writes_the_designed_pair(designed, capsys):
    out, design, report = designed
    ctl = read_controllers(out / "controllers.json")
    assert set(ctl.pairs) == {"position"}             # output_unit = "m"
    assert ctl.sample_rate == 200.0                   # the default rig's f_samp
    assert ctl.source == f"qft design {design}"
    G = ctl.pair("position").G
    ours = report["hydroqft"]
    np.testing.assert_array_equal(G.num_coeffs, ours["controller"]["num"])
    np.testing.assert_array_equal(G.den_coeffs, ours["controller"]["den"])
    assert ctl.pair("position").F is None and ours["prefilter"] is None


def test_simulate_controllers_runs_exactly_the_same_g_as_the_api(designed, step, tmp_path,
                                                                 capsys):
    """simulate --controllers == the scenario with the design JSON's G put in by hand
    (bit-identical CSV); and not the scenario's own library pair."""
    from hydroqft.sim.closed_loop import Controllers
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import Scenario, load_scenario

    out, _, report = designed
    assert main(["simulate", str(step), "--controllers", str(out / "controllers.json"),
                 "--out", str(tmp_path / "cli"), "--no-plot", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["controllers"].startswith("qft design ")
    g = report["hydroqft"]["controller"]
    sc = load_scenario(step)
    mine = Controllers(position=TransferFunction(g["num"], g["den"]))
    by_hand = Scenario(**{**{f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)},
                          "runs": tuple((label, dataclasses.replace(setup, controllers=mine))
                                        for label, setup in sc.runs)})
    run_scenario(by_hand, progress=False).save(tmp_path / "api", plot=False)
    cli_csv = (tmp_path / "cli" / "step.csv").read_text()
    assert cli_csv == (tmp_path / "api" / "step.csv").read_text()
    run_scenario(sc, progress=False).save(tmp_path / "lib", plot=False)
    u_lib = pd.read_csv(tmp_path / "lib" / "step.csv")["u [V]"]
    u_cli = pd.read_csv(tmp_path / "cli" / "step.csv")["u [V]"]
    assert np.max(np.abs(u_cli - u_lib)) > 1e-3       # G_5.20 is not the designed G


def test_a_file_for_another_rate_is_refused_everywhere(step, tmp_path, capsys):
    bad = ControllerSet({"position": ControllerPair(get("G_5.20"), get("F_5.21"))},
                        sample_rate=500.0, source="a 500 Hz design").write(tmp_path / "c.json")
    for argv in (["simulate", str(step)], ["sweep", str(step), "--samples", "4"],
                 ["worst-case", str(step), "--metric", "overshoot_percent"],
                 ["export-c", "--out", str(tmp_path / "c")],
                 ["qft", "analyze", "position"]):
        assert main([*argv, "--controllers", str(bad)]) == 2, argv
        line = _one_error_line(capsys)
        assert "500 Hz" in line and "200 Hz" in line and "a 500 Hz design" in line, line
    assert not (tmp_path / "c").exists()


def test_a_file_without_the_mode_is_refused(step, tmp_path, capsys):
    force_only = ControllerSet({"force": ControllerPair(get("G_4.54"), get("F_4.55"))},
                               source="force only").write(tmp_path / "f.json")
    for argv in (["simulate", str(step)], ["sweep", str(step), "--samples", "4"],
                 ["worst-case", str(step), "--metric", "overshoot_percent"],
                 ["export-c", "--out", str(tmp_path / "c")]):
        assert main([*argv, "--controllers", str(force_only)]) == 2, argv
        line = _one_error_line(capsys)
        assert "force only" in line and "no position controller" in line, line
    # export-c: the missing loop from a library pair, named explicitly
    assert main(["export-c", "--out", str(tmp_path / "c"), "--controllers", str(force_only),
                 "--position", "position"]) == 0
    capsys.readouterr()
    assert main(["export-c", "--out", str(tmp_path / "c2"), "--controllers", str(force_only),
                 "--position", "position", "--force", "force-linear"]) == 2
    assert "give it once" in _one_error_line(capsys)         # the force loop twice
    assert not (tmp_path / "c2").exists()


def test_the_rig_rate_reaches_the_design_and_the_runs(tmp_path, capsys):
    """qft design --config (a 500 Hz rig): controllers.json states 500 Hz; the default
    rig refuses it, the 500 Hz rig runs it; qft analyze --config verifies at 500 Hz."""
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters]\nf_samp = "500 Hz"\n')
    design = tmp_path / "tiny.toml"
    design.write_text(TINY_DESIGN.replace("upper_frequency = 628.3", "upper_frequency = 1570"))
    out = tmp_path / "d"
    assert main(["qft", "design", str(design), "--config", str(rig), "--out", str(out),
                 "--no-plot", "--json"]) == 0
    capsys.readouterr()
    ctl = read_controllers(out / "controllers.json")
    assert ctl.sample_rate == 500.0 and f"--config {rig}" in ctl.source
    step = tmp_path / "step.toml"
    step.write_text(STEP.format(parameters=""))
    assert main(["simulate", str(step), "--controllers", str(out / "controllers.json")]) == 2
    assert "500 Hz" in _one_error_line(capsys)
    assert main(["simulate", str(step), "--controllers", str(out / "controllers.json"),
                 "--config", str(rig), "--out", str(tmp_path / "s"), "--no-plot",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parameters"]["f_samp"] == 500.0
    t = pd.read_csv(tmp_path / "s" / "step.csv")["t [s]"].to_numpy()
    assert np.diff(t[:3]) == pytest.approx([1 / 500] * 2)
    assert main(["qft", "analyze", str(design), "--config", str(rig), "--controllers",
                 str(out / "controllers.json"), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["sampled"]["loop"]["sample_rate_hz"] == 500.0
    assert js["controller"]["num"] == list(ctl.pair("position").G.num_coeffs)


def test_qft_analyze_controllers_is_analyze_of_the_files_pair(designed, capsys):
    from hydroqft.qft import analyze

    out, design, _ = designed
    assert main(["qft", "analyze", str(design), "--controllers", str(out / "controllers.json"),
                 "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    pair = read_controllers(out / "controllers.json").pair("position")
    ref = json.loads(json.dumps(analyze(design, G=pair.G, F=pair.F).to_json()))
    assert js["specs"] == ref["specs"] and js["controller"] == ref["controller"]
    assert js["controllers"].endswith("(position)")
    assert main(["qft", "analyze", str(design), "--controllers", str(out / "controllers.json"),
                 "--controller", "G_5.20"]) == 2
    assert "not both" in _one_error_line(capsys)


def test_qft_design_mode_that_contradicts_the_file_is_refused(designed, tmp_path, capsys):
    _, design, _ = designed
    assert main(["qft", "design", str(design), "--out", str(tmp_path / "o"), "--mode",
                 "force"]) == 2
    assert "position design" in _one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_sweep_and_worst_case_run_the_file_and_name_what_replaces_the_rig(designed, tmp_path,
                                                                         capsys):
    """--config + --controllers: the scenario's and the box's values that replace the
    rig are each one note on stderr, once; the sweep runs the file's G (its metrics differ
    from the library pair's on the same samples); worst-case's replay line names both."""
    out, _, _ = designed
    ctl = str(out / "controllers.json")
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters]\nc_d = 0.45\nbeta = "0.8 GPa"\n')
    step = tmp_path / "step.toml"
    step.write_text(STEP.format(parameters="[parameters]\nc_d = 0.61\n"))
    args = ["--box", "5.1", "--config", str(rig)]
    assert main(["sweep", str(step), "--samples", "4", "--controllers", ctl,
                 "--metric", "steady_state_error", *args, "--json"]) == 0
    cap = capsys.readouterr()
    mine = json.loads(cap.out)
    notes = [ln for ln in cap.err.splitlines() if ln.startswith("hydroqft: note:")]
    assert sum("c_d: scenario step 0.61 overrides rig 0.45" in ln for ln in notes) == 1
    beta = [ln for ln in notes if ln.startswith("hydroqft: note: beta: box")]
    assert len(beta) == 1 and beta[0].endswith("the rig has 8e+08 Pa"), notes
    assert main(["sweep", str(step), "--samples", "4", "--metric", "steady_state_error",
                 *args, "--json"]) == 0
    lib = json.loads(capsys.readouterr().out)
    assert mine["worst"]["value"] != lib["worst"]["value"]
    # centred on the rig: no box note
    assert main(["sweep", str(step), "--samples", "4", "--controllers", ctl, *args,
                 "--box-about-rig", "--json"]) == 0
    assert "beta: box" not in capsys.readouterr().err
    assert main(["worst-case", str(step), "--metric", "steady_state_error", "--controllers",
                 ctl, *args, "--method", "multistart", "--seed-samples", "4", "--starts",
                 "1", "--maxiter", "3", "--workers", "1"]) == 0
    cap = capsys.readouterr()
    assert f"--config {rig} --controllers {ctl}" in cap.out
    assert sum("c_d: scenario step" in ln for ln in cap.err.splitlines()) == 1
