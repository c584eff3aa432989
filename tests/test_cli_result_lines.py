"""The lines the CLI prints come from the results' own methods: checked on hand-built
results against text written out by hand."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from hydroqft.reproduce.pipeline import ReproduceResult
from hydroqft.reproduce.status import RunInfo, StepStatus
from hydroqft.reproduce.steps import RunSummary
from hydroqft.sweep.runner import SweepResult


def test_sweep_summary_lines_by_hand():
    table = pd.DataFrame({"sample": [0, 1, 2, 3], "k_e": [1e4, 2e4, 3e4, 4e4],
                          "settling_time": [0.5, 0.9, 0.7, float("nan")],
                          "passed": [True, False, True, False],
                          "failed": ["", "settling_time", "", "settling_time"],
                          "error": ["", "", "", ""]})
    res = SweepResult(table, ("k_e",), files=("out/results.parquet",), wall_time_s=1.26,
                      metric="settling_time")
    lines = res.summary_lines()
    js = res.to_json()
    assert lines[0] == "4 samples, 2 passed (50.0 %) in 1.3 s"
    worst = js["worst"]
    assert lines[1] == (f"worst: sample {worst['sample']} settling_time = {worst['value']}  "
                        f"{worst['parameters']}")
    assert lines[-1] == "wrote out/results.parquet" and len(lines) == 3


def test_reproduce_summary_and_failure_lines_by_hand(tmp_path):
    info = RunInfo(version="0", quick=True, config={}, samples=1, outputs=1, maxiter=1, seed=0)
    steps = (StepStatus(1, "families", "LTI-equivalent families", "ok", seconds=2.04),
             StepStatus(2, "qft", "QFT designs", "failed", error="boom", seconds=0.25),
             StepStatus(3, "report", "report"))
    run = RunSummary(info, steps)
    res = ReproduceResult(Path(tmp_path), False, run, Path(tmp_path) / "report.html",
                          failed_step="qft", error="boom")
    assert res.summary_lines() == ["  1. LTI-equivalent families: ok (2.0 s)",
                                   "  2. QFT designs: failed (0.2 s)",
                                   "  3. report: not run",
                                   f"report: {Path(tmp_path) / 'report.html'}"]
    assert res.failure_line() == "hydroqft: error: reproduce step 2 (qft) failed: boom"
    ok = ReproduceResult(Path(tmp_path), True, RunSummary(info, steps[:1]), None)
    assert ok.failure_line() is None
    assert ok.summary_lines() == ["  1. LTI-equivalent families: ok (2.0 s)"]


def test_qft_analyze_prints_the_verification_s_own_lines(capsys):
    from hydroqft.cli import main
    from hydroqft.qft.design import analyze

    res = analyze("force_linear")
    lines = res.summary_lines()
    js = res.to_json()
    assert lines[0] == f"G(s) = {js['controller']['normalized']}"
    assert lines[2] == f"nominal closed loop stable: {js['nominal_stable']}"
    spec_lines = [ln for ln in lines if ln.startswith("  ")]
    assert len(spec_lines) == len(js["specs"])
    for ln, spec in zip(spec_lines, js["specs"], strict=True):
        assert spec["name"] in ln and (("ok " in ln) == spec["satisfied"])
    assert main(["qft", "analyze", "force_linear"]) == 0
    assert capsys.readouterr().out.splitlines() == lines


def test_equivalent_prints_the_family_s_own_lines(capsys):
    from hydroqft.cli import main
    from hydroqft.ident.equivalent import model_based_family

    fam = model_based_family("force", samples=2, outputs_per_sample=1, seed=0)
    lines = fam.summary_lines()
    assert lines[0] == (f"force family: {len(fam.alphas)} pairs, worst fit "
                        f"{float(min(fam.fit_percent)):.1f} %")
    lo, hi = float(fam.alphas[:, 0].min()), float(fam.alphas[:, 0].max())
    assert lines[1].startswith(f"  alpha_1: [{lo:.4g}, {hi:.4g}]   thesis [")
    assert main(["equivalent", "force", "--samples", "2", "--outputs", "1", "--seed", "0"]) == 0
    assert capsys.readouterr().out.splitlines() == lines
