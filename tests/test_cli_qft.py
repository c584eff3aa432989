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


def test_qft_analyze_json_is_the_result_objects_json(capsys):
    from hydroqft.qft.design import analyze

    assert main(["qft", "analyze", "position", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    res = analyze("position")
    assert out == {**json.loads(json.dumps(res.to_json(), allow_nan=False)), "files": []}
    assert out["specs"][0]["worst_margin_db"] == res.checks[0].worst_margin_db


def test_qft_analyze_with_another_controller(capsys):
    assert main(["qft", "analyze", "position", "--controller", "G_5.20", "--prefilter",
                 "F_5.21", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"]["num"][-1] == 470.0


def test_qft_bad_file(capsys):
    assert main(["qft", "analyze", "nope"]) == 2
    assert "not found" in capsys.readouterr().err


def test_qft_design_writes_side_by_side_report_and_figures(tmp_path, capsys):
    """On the cheaper position problem of tests/design_support.py (it meets every spec, the
    thesis pair fails three): the report, the table and the figures; the shipped design
    itself is tests/test_qft_design.py's."""
    from design_support import small_position_file

    out_dir = tmp_path / "out"
    src = small_position_file(tmp_path)
    assert main(["qft", "design", str(src), "--json", "--out", str(out_dir)]) == 0
    out = json.loads(capsys.readouterr().out)
    # the automatic design meets every spec; the thesis pair is reported as verified
    assert out["satisfied"] is True and out["nominal_stable"] is True
    assert set(out["controller"]) >= {"num", "den"} and set(out["prefilter"]) >= {"num", "den"}
    assert out["thesis"]["controller"]["num"][-1] == 470.0
    assert {r["spec"] for r in out["table"]} == {s["name"] for s in out["specs"]}
    assert any(r["thesis_satisfied"] is False for r in out["table"])
    for name in ("position_design.json", "position_table.txt", "position_templates.png",
                 "position_family_bode.png",
                 "position_thesis_nichols.png", "position_hydroqft_nichols.png",
                 "position_hydroqft_closed_loop.png", "position_hydroqft_time_responses.png"):
        assert (out_dir / name).stat().st_size > 0, name
    table = (out_dir / "position_table.txt").read_text()
    assert "FAIL" in table and "hydroqft G =" in table
    assert not list(out_dir.glob(".*"))          # no staging leftovers


def test_qft_design_bad_file_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[plant]\nmodel = "nope"\n[[specs]]\nkind = "stability"\nM = 1.4\n'
                   '[design]\nfrequencies = [1.0]\n')
    out = tmp_path / "out"
    assert main(["qft", "design", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "model" in err and "force_linear" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    for argv in (["qft", "design", "position", "--out", str(f / "sub")],
                 ["qft", "design", "position", "--out", str(f)],
                 ["equivalent", "force", "--out", str(f)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "not a folder" in err and len(err.strip().splitlines()) == 1
    assert f.read_text() == "x"
