"""`hydroqft qft analyze` on the shipped thesis design files."""

from __future__ import annotations

import json

from hydroqft.cli import main


def test_qft_analyze_json_reports_every_spec(tmp_path, capsys):
    assert main(["qft", "analyze", "force_nonlinear", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"]["num"] and out["controller"]["den"][-1] == 0.0   # integrator
    assert out["nominal_stable"] is True
    names = {s["name"] for s in out["specs"]}
    assert {"stability", "tracking", "sensitivity", "input_disturbance"} <= names
    for s in out["specs"]:
        assert isinstance(s["satisfied"], bool)
        assert (s["worst_margin_db"] < 0) == (not s["satisfied"])
    assert (tmp_path / "force_nonlinear_analyze.json").exists()


def test_qft_analyze_with_another_controller(capsys):
    assert main(["qft", "analyze", "position", "--controller", "G_5.20", "--prefilter",
                 "F_5.21", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"]["num"][-1] == 470.0


def test_qft_bad_file(capsys):
    assert main(["qft", "analyze", "nope"]) == 2
    assert "not found" in capsys.readouterr().err
